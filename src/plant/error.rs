//! Why a plant option was rejected, and the checks the options share.

/// Why a plant option was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    #[error("plant parameter {name} must be finite, got {value}")]
    NonFinite {
        name: &'static str,
        axis: Option<usize>,
        value: f64,
    },
    #[error("plant parameter {name} must be >= 0, got {value}")]
    Negative {
        name: &'static str,
        axis: Option<usize>,
        value: f64,
    },
    #[error("plant parameter {name} must be > 0, got {value}")]
    NotPositive { name: &'static str, value: f64 },
    #[error("plant parameter {name}[{axis}] must be > 0, got {value}")]
    NotPositiveAxis {
        name: &'static str,
        axis: usize,
        value: f64,
    },
    #[error("friction breakaway[{axis}] = {breakaway} must be >= coulomb[{axis}] = {coulomb}")]
    BreakawayBelowCoulomb {
        axis: usize,
        breakaway: f64,
        coulomb: f64,
    },
}

pub(crate) fn check_finite2(name: &'static str, v: [f64; 2]) -> Result<(), PlantError> {
    for (i, &value) in v.iter().enumerate() {
        if !value.is_finite() {
            return Err(PlantError::NonFinite {
                name,
                axis: Some(i),
                value,
            });
        }
    }
    Ok(())
}

pub(crate) fn check_nonneg2(name: &'static str, v: [f64; 2]) -> Result<(), PlantError> {
    check_finite2(name, v)?;
    for (i, &value) in v.iter().enumerate() {
        if value < 0.0 {
            return Err(PlantError::Negative {
                name,
                axis: Some(i),
                value,
            });
        }
    }
    Ok(())
}
