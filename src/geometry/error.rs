//! Errors of the geometry module and the input check shared by its entry points.

/// Why a geometric computation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// An input coordinate or vector was NaN or infinite.
    #[error("non-finite input: {what}")]
    NonFinite { what: &'static str },
    /// An iteration did not reach its tolerance.
    #[error("{what} did not converge after {iterations} iterations (residual {residual:e})")]
    NotConverged {
        what: &'static str,
        iterations: usize,
        residual: f64,
    },
    /// An argument is outside its documented range.
    #[error("invalid argument: {what}")]
    InvalidArgument { what: &'static str },
}

/// Result alias for this module.
pub type Result<T> = std::result::Result<T, GeometryError>;

pub(crate) fn check_finite(x: &[f64], what: &'static str) -> Result<()> {
    if x.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(GeometryError::NonFinite { what })
    }
}
