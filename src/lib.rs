//! gimbald: simulation, control and exact geometry of the double-gimbal mechanism.

pub mod http;
pub mod model;
pub mod server;
pub mod session;
pub mod sim;
pub mod torus;
