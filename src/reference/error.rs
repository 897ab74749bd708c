//! Why a reference was rejected, and the checks every kind shares.

/// Why a reference was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// A parameter is NaN or infinite.
    #[error("{reference}: {name} must be finite, got {value}")]
    NonFinite {
        reference: &'static str,
        name: &'static str,
        value: f64,
    },
    /// A parameter that must be >= 0 (amplitude, frequency) is negative.
    #[error("{reference}: {name} must be >= 0, got {value}")]
    Negative {
        reference: &'static str,
        name: &'static str,
        value: f64,
    },
    /// A hold time is not > 0.
    #[error("{reference}: {name} must be > 0, got {value}")]
    NotPositive {
        reference: &'static str,
        name: &'static str,
        value: f64,
    },
    /// A list is empty or too short.
    #[error("{reference}: {name} needs at least {min} entries, got {len}")]
    TooShort {
        reference: &'static str,
        name: &'static str,
        min: usize,
        len: usize,
    },
    /// Parallel arrays differ in length.
    #[error("{reference}: arrays differ in length: t has {t}, theta has {theta}, phi has {phi}")]
    LengthMismatch {
        reference: &'static str,
        t: usize,
        theta: usize,
        phi: usize,
    },
    /// Sample times must increase strictly.
    #[error(
        "{reference}: sample times must increase strictly (t[{index}] = {value} is not above the previous)"
    )]
    NotIncreasing {
        reference: &'static str,
        index: usize,
        value: f64,
    },
    /// A list is longer than [`MAX_REFERENCE_POINTS`].
    #[error("{reference}: {name} has {len} entries; at most {max}")]
    TooLong {
        reference: &'static str,
        name: &'static str,
        max: usize,
        len: usize,
    },
    /// A parameter is outside its closed range.
    #[error("{reference}: {name} must be in [{min}, {max}], got {value}")]
    OutOfRange {
        reference: &'static str,
        name: &'static str,
        min: f64,
        max: f64,
        value: f64,
    },
}

/// Most points a samples or waypoints reference may have.
pub const MAX_REFERENCE_POINTS: usize = 10_000;

pub(crate) fn at_most(
    reference: &'static str,
    name: &'static str,
    len: usize,
) -> Result<(), ReferenceError> {
    if len > MAX_REFERENCE_POINTS {
        return Err(ReferenceError::TooLong {
            reference,
            name,
            max: MAX_REFERENCE_POINTS,
            len,
        });
    }
    Ok(())
}

pub(crate) fn finite(
    reference: &'static str,
    name: &'static str,
    value: f64,
) -> Result<(), ReferenceError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ReferenceError::NonFinite {
            reference,
            name,
            value,
        })
    }
}

pub(crate) fn nonneg(
    reference: &'static str,
    name: &'static str,
    value: f64,
) -> Result<(), ReferenceError> {
    finite(reference, name, value)?;
    if value < 0.0 {
        Err(ReferenceError::Negative {
            reference,
            name,
            value,
        })
    } else {
        Ok(())
    }
}
