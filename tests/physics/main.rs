//! Physics through the core library (model, sim, control, reference, plant, geometry, torus),
//! each result checked against a closed form or an independent integration.

mod control;
mod figure10;
mod geometry_properties;
mod geometry_regimes;
mod reference_loop;
