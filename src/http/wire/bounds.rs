//! The ranges of every number a request carries (see the module docs of [`super`]), the checks
//! that enforce them, and the schemas that state them.

use super::problem::ApiError;
use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, SchemaFormat, Type};
use utoipa::openapi::{Array, KnownFormat};

/// Smallest inertia parameter, kg m^2.
pub const MIN_INERTIA: f64 = 1e-6;
/// Largest inertia parameter, kg m^2.
pub const MAX_INERTIA: f64 = 1e6;
/// Largest |angle|, rad.
pub const MAX_ANGLE: f64 = 1e6;
/// Largest |rate|, rad/s.
pub const MAX_RATE: f64 = 1e6;
/// Largest |gain|, |torque| or disturbance amplitude, in SI units.
pub const MAX_GAIN: f64 = 1e9;
/// Largest frequency, Hz.
pub const MAX_FREQUENCY_HZ: f64 = 1e6;

/// Check `min <= x <= max` (finite), naming the field in the error.
pub fn bounded(field: &str, x: f64, min: f64, max: f64) -> Result<f64, ApiError> {
    if x.is_finite() && (min..=max).contains(&x) {
        Ok(x)
    } else {
        Err(ApiError::invalid(format!(
            "{field} must be finite and in [{min:e}, {max:e}], got {x}"
        )))
    }
}

/// Check both components of a per-axis value.
pub fn bounded2(field: &str, x: [f64; 2], min: f64, max: f64) -> Result<[f64; 2], ApiError> {
    bounded(&format!("{field}[0]"), x[0], min, max)?;
    bounded(&format!("{field}[1]"), x[1], min, max)?;
    Ok(x)
}

/// The schema of a per-axis `[theta, phi]` array with items in [min, max].
pub fn axis_array(min: f64, max: f64) -> Array {
    ArrayBuilder::new()
        .items(
            ObjectBuilder::new()
                .schema_type(Type::Number)
                .format(Some(SchemaFormat::KnownFormat(KnownFormat::Double)))
                .minimum(Some(min))
                .maximum(Some(max)),
        )
        .min_items(Some(2))
        .max_items(Some(2))
        .build()
}

/// `[theta, phi]` gains in [0, MAX_GAIN].
pub fn gains_schema() -> Array {
    axis_array(0.0, MAX_GAIN)
}

/// An optional `[theta, phi]` array (null or absent: none) with items in [min, max].
pub fn opt_axis_array(min: f64, max: f64) -> Array {
    let mut a = axis_array(min, max);
    a.schema_type = utoipa::openapi::schema::SchemaType::from_iter([
        utoipa::openapi::schema::Type::Array,
        utoipa::openapi::schema::Type::Null,
    ]);
    a
}

/// Optional `[theta, phi]` gains in [0, MAX_GAIN].
pub fn opt_gains_schema() -> Array {
    opt_axis_array(0.0, MAX_GAIN)
}

/// Optional `[theta, phi]` limits in (0, MAX_GAIN].
pub fn opt_positive_schema() -> Array {
    ArrayBuilder::new()
        .schema_type(utoipa::openapi::schema::SchemaType::from_iter([
            Type::Array,
            Type::Null,
        ]))
        .items(
            ObjectBuilder::new()
                .schema_type(Type::Number)
                .format(Some(SchemaFormat::KnownFormat(KnownFormat::Double)))
                .exclusive_minimum(Some(0.0))
                .maximum(Some(MAX_GAIN)),
        )
        .min_items(Some(2))
        .max_items(Some(2))
        .build()
}

/// The schema of a [`Pair`] with both components in [min, max].
pub fn pair_in(name: &str, min: f64, max: f64, description: &str) -> utoipa::openapi::Object {
    let number = || {
        ObjectBuilder::new()
            .schema_type(Type::Number)
            .format(Some(SchemaFormat::KnownFormat(KnownFormat::Double)))
            .minimum(Some(min))
            .maximum(Some(max))
    };
    ObjectBuilder::new()
        .title(Some(name))
        .description(Some(description))
        .property("theta", number())
        .property("phi", number())
        .required("theta")
        .required("phi")
        .additional_properties(Some(
            utoipa::openapi::schema::AdditionalProperties::FreeForm(false),
        ))
        .build()
}

/// A configuration pair: angles in [-MAX_ANGLE, MAX_ANGLE] rad.
pub fn angles_schema() -> utoipa::openapi::Object {
    pair_in("Angles", -MAX_ANGLE, MAX_ANGLE, "Angles (theta, phi), rad.")
}

/// A non-negative per-axis pair (amplitudes, frequencies, deviations) up to MAX_GAIN.
pub fn nonneg_pair_schema() -> utoipa::openapi::Object {
    pair_in(
        "NonNegativePair",
        0.0,
        MAX_GAIN,
        "Per-axis values (theta, phi), >= 0.",
    )
}

/// A per-axis phase, rad.
pub fn phase_schema() -> utoipa::openapi::Object {
    pair_in(
        "Phases",
        -MAX_ANGLE,
        MAX_ANGLE,
        "Per-axis phases (theta, phi), rad.",
    )
}

/// Per-axis frequencies, Hz, in [0, MAX_FREQUENCY_HZ].
pub fn frequency_schema() -> utoipa::openapi::Object {
    pair_in(
        "Frequencies",
        0.0,
        MAX_FREQUENCY_HZ,
        "Per-axis frequencies (theta, phi), Hz, >= 0.",
    )
}

/// Smallest inertia parameter of a geometry request, kg m^2.
pub const MIN_GEOMETRY_INERTIA: f64 = 1e-2;
/// Largest inertia parameter of a geometry request, kg m^2.
pub const MAX_GEOMETRY_INERTIA: f64 = 1e2;

/// The schema of a geometry request's inertia: each parameter in [1e-2, 1e2].
pub fn geometry_inertia_schema() -> utoipa::openapi::Object {
    use utoipa::openapi::schema::{ObjectBuilder, SchemaFormat, Type};
    let mut b = ObjectBuilder::new()
        .title(Some("GeometryInertia"))
        .description(Some(
            "Inertia parameters, kg m^2, each in [1e-2, 1e2] for the exact geometry (anisotropy \
             at most 1e4).",
        ))
        .additional_properties(Some(
            utoipa::openapi::schema::AdditionalProperties::FreeForm(false),
        ));
    for name in ["iz", "jx", "jy", "jz"] {
        b = b
            .property(
                name,
                ObjectBuilder::new()
                    .schema_type(Type::Number)
                    .format(Some(SchemaFormat::KnownFormat(
                        utoipa::openapi::KnownFormat::Double,
                    )))
                    .minimum(Some(MIN_GEOMETRY_INERTIA))
                    .maximum(Some(MAX_GEOMETRY_INERTIA)),
            )
            .required(name);
    }
    b.build()
}
