//! The wire layer: every external shape of the API (JSON bodies, query strings, stream frames,
//! problem details), one file per concept, and their parsing into validated core values
//! ("parse, don't validate"). Nothing below `http` knows these types.
//!
//! Ranges: every number a request carries has a documented range, stated in the OpenAPI
//! schema (`minimum`, `maximum`, `exclusiveMinimum`, item counts) and enforced when parsing, so
//! a schema-valid request is accepted and no result overflows to a non-finite number:
//! - inertia parameters in [`MIN_INERTIA`, `MAX_INERTIA`] kg m^2 (from a millimetre-scale
//!   mirror to a large radio-telescope mount; outside it products such as a(phi) theta_dot^2
//!   or the curvature's 1/(a^2 jy) overflow or lose every significant digit);
//! - angles |x| <= [`MAX_ANGLE`] rad (unwrapped angles keep their winding; beyond it an f64
//!   angle has lost the precision to resolve a microradian);
//! - rates |x| <= [`MAX_RATE`] rad/s; torques, gains and disturbance amplitudes |x| <=
//!   [`MAX_GAIN`] in their SI units; frequencies <= [`MAX_FREQUENCY_HZ`].

pub mod analysis;
pub mod bounds;
pub mod controller;
pub mod geometry;
pub mod integer;
pub mod operation;
pub mod pair;
pub mod plant;
pub mod problem;
pub mod rate;
pub mod reference;
pub mod session;
pub mod state;
pub mod sweep;

pub use controller::ControllerSpec;
pub use pair::Pair;
pub use plant::PlantSpec;
pub use problem::{ApiError, Problem, ProblemType};
pub use reference::ReferenceSpec;

pub use bounds::{
    MAX_ANGLE, MAX_FREQUENCY_HZ, MAX_GAIN, MAX_INERTIA, MAX_RATE, MIN_INERTIA, angles_schema,
    axis_array, bounded, bounded2, frequency_schema, gains_schema, nonneg_pair_schema, pair_in,
    phase_schema,
};
