//! The geometry's ODE entry point: the crate's adaptive Dormand-Prince ([`crate::ode`]), in
//! either time direction, with errors in this module's terms.

use super::error::{GeometryError, Result};

/// Integrate y' = f(t, y) from t0 to t1 (either direction) with tolerances rtol, atol.
/// Returns y(t1) or NotConverged after `max_steps` steps.
pub fn dopri5<const N: usize>(
    f: impl Fn(f64, &[f64; N]) -> [f64; N],
    t0: f64,
    t1: f64,
    y0: [f64; N],
    rtol: f64,
    atol: f64,
    max_steps: usize,
) -> Result<[f64; N]> {
    use crate::ode::OdeError;
    crate::ode::integrate(f, t0, t1, y0, rtol, atol, max_steps as u64).map_err(|e| match e {
        OdeError::NonFinite { .. } => GeometryError::NonFinite { what: "ODE state" },
        OdeError::StepSizeUnderflow { h, .. } => GeometryError::NotConverged {
            what: "dopri5 (step size underflow)",
            iterations: max_steps,
            residual: h,
        },
        OdeError::WorkLimit { steps } => GeometryError::NotConverged {
            what: "dopri5",
            iterations: steps as usize,
            residual: (t1 - t0).abs(),
        },
        // The geometry installs no interrupt: kept total rather than unreachable.
        OdeError::Interrupted { t } => GeometryError::NotConverged {
            what: "dopri5 (interrupted)",
            iterations: 0,
            residual: (t1 - t).abs(),
        },
        OdeError::NotConverged {
            iterations,
            residual,
        } => GeometryError::NotConverged {
            what: "dopri5",
            iterations: iterations as usize,
            residual,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn harmonic_oscillator_to_1e12_forward_and_backward() {
        let f = |_: f64, y: &[f64; 2]| [y[1], -y[0]];
        let y = dopri5(f, 0.0, 10.0, [1.0, 0.0], 1e-13, 1e-13, 100_000).unwrap();
        assert!((y[0] - 10f64.cos()).abs() < 1e-11);
        assert!((y[1] + 10f64.sin()).abs() < 1e-11);
        let back = dopri5(f, 10.0, 0.0, y, 1e-13, 1e-13, 100_000).unwrap();
        assert!((back[0] - 1.0).abs() < 1e-11 && back[1].abs() < 1e-11);
    }
}
