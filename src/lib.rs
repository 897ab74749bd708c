//! gimbald: simulation, control and exact geometry of the double-gimbal mechanism.

pub mod analysis;
pub mod auth;
pub mod cli;
pub mod control;
pub mod geometry;
pub mod http;
pub mod log_sink;
pub mod model;
pub mod ode;
pub mod plant;
pub mod reference;
pub mod server;
pub mod session;
pub mod sim;
pub mod store;
pub mod sweep;
pub mod torus;
