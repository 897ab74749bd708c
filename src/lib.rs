pub mod model;
pub mod torus;
