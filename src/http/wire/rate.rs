//! A run rate on the wire: a factor of the wall clock, or "max".

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::session::RunRate;

/// A run rate: simulated seconds per wall-clock second (0.01 to 1000), or "max".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RateSpec {
    /// x wall clock.
    Factor(f64),
    /// "max": as fast as possible.
    Word(MaxWord),
}

/// The schema of a [`RateSpec`]: a number in [0.01, 1000] or the string "max".
pub fn rate_schema() -> utoipa::openapi::schema::Schema {
    use utoipa::openapi::schema::{ObjectBuilder, OneOfBuilder, SchemaFormat, Type};
    OneOfBuilder::new()
        .item(
            ObjectBuilder::new()
                .title(Some("RateFactor"))
                .description(Some("Simulated seconds per wall-clock second."))
                .schema_type(Type::Number)
                .format(Some(SchemaFormat::KnownFormat(
                    utoipa::openapi::KnownFormat::Double,
                )))
                .minimum(Some(0.01))
                .maximum(Some(1000.0)),
        )
        .item(
            ObjectBuilder::new()
                .title(Some("RateMax"))
                .description(Some("As fast as possible."))
                .schema_type(Type::String)
                .enum_values(Some(["max"])),
        )
        .build()
        .into()
}

/// The word "max".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum MaxWord {
    /// As fast as possible.
    Max,
}

impl From<RunRate> for RateSpec {
    fn from(r: RunRate) -> Self {
        match r {
            RunRate::Realtime(f) => RateSpec::Factor(f),
            RunRate::Max => RateSpec::Word(MaxWord::Max),
        }
    }
}

impl From<RateSpec> for RunRate {
    fn from(r: RateSpec) -> Self {
        match r {
            RateSpec::Factor(f) => RunRate::Realtime(f),
            RateSpec::Word(_) => RunRate::Max,
        }
    }
}
