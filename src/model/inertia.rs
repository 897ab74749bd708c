//! Validated inertia parameters (docs/theory.md section 2).

use std::fmt;

/// Why an inertia set was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InertiaError {
    /// A parameter is NaN or infinite.
    #[error("inertia parameter {name} must be finite, got {value}")]
    NonFinite { name: &'static str, value: f64 },
    /// A parameter is zero or negative.
    #[error("inertia parameter {name} must be > 0, got {value}")]
    NonPositive { name: &'static str, value: f64 },
}

/// A physically questionable but accepted inertia set.
#[derive(Debug, Clone, PartialEq)]
pub enum InertiaWarning {
    /// A rigid-body triangle inequality of the inner gimbal fails (e.g. jy > jx + jz).
    NotPhysicallyRealizable { violated: &'static str },
}

impl fmt::Display for InertiaWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InertiaWarning::NotPhysicallyRealizable { violated } => write!(
                f,
                "inertia is not physically realizable by a rigid inner gimbal: {violated} fails \
                 (accepted; the article's Figure 10 set is such a case)"
            ),
        }
    }
}

/// Inertia parameters {iz, jx, jy, jz}, all finite and > 0 (kg m^2).
///
/// * `iz`: outer gimbal about the outer axis;
/// * `jx`: inner gimbal about the line-of-sight axis; `jy`: about its own rotation axis;
///   `jz`: about the remaining principal axis.
///
/// a(phi) = iz + jz cos^2 phi + jx sin^2 phi = A + D cos^2 phi with A = iz + jx, D = jz - jx.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    iz: f64,
    jx: f64,
    jy: f64,
    jz: f64,
    cap_a: f64,
    cap_d: f64,
}

/// Relative size of |jz - jx| below which the torus is treated as flat.
pub const FLAT_RELATIVE_TOLERANCE: f64 = 1e-12;

impl Inertia {
    /// Validate and build. Errors on non-finite or non-positive parameters.
    pub fn new(iz: f64, jx: f64, jy: f64, jz: f64) -> Result<Self, InertiaError> {
        for (name, value) in [("iz", iz), ("jx", jx), ("jy", jy), ("jz", jz)] {
            if !value.is_finite() {
                return Err(InertiaError::NonFinite { name, value });
            }
            if value <= 0.0 {
                return Err(InertiaError::NonPositive { name, value });
            }
        }
        Ok(Self {
            iz,
            jx,
            jy,
            jz,
            cap_a: iz + jx,
            cap_d: jz - jx,
        })
    }

    /// The article's Figure 10 set: iz = 2, jz = 2, jx = 1, jy = 4.
    pub fn figure10() -> Self {
        Self::new(2.0, 1.0, 4.0, 2.0).expect("valid constants")
    }

    /// Warnings for accepted but questionable sets (the inner gimbal's triangle inequalities).
    pub fn warnings(&self) -> Vec<InertiaWarning> {
        let mut w = Vec::new();
        let (jx, jy, jz) = (self.jx, self.jy, self.jz);
        for (ok, violated) in [
            (jx <= jy + jz, "jx <= jy + jz"),
            (jy <= jx + jz, "jy <= jx + jz"),
            (jz <= jx + jy, "jz <= jx + jy"),
        ] {
            if !ok {
                w.push(InertiaWarning::NotPhysicallyRealizable { violated });
            }
        }
        w
    }

    /// Outer gimbal inertia about the outer axis.
    #[inline]
    pub fn iz(&self) -> f64 {
        self.iz
    }
    /// Inner gimbal inertia about the LOS axis.
    #[inline]
    pub fn jx(&self) -> f64 {
        self.jx
    }
    /// Inner gimbal inertia about its rotation axis (the phi entry of M).
    #[inline]
    pub fn jy(&self) -> f64 {
        self.jy
    }
    /// Inner gimbal inertia about the remaining principal axis.
    #[inline]
    pub fn jz(&self) -> f64 {
        self.jz
    }
    /// A = iz + jx.
    #[inline]
    pub fn cap_a(&self) -> f64 {
        self.cap_a
    }
    /// D = jz - jx.
    #[inline]
    pub fn cap_d(&self) -> f64 {
        self.cap_d
    }
    /// a(phi) = A + D cos^2 phi.
    #[inline]
    pub fn a(&self, phi: f64) -> f64 {
        self.a_of_cos(phi.cos())
    }
    /// a(phi) from c = cos phi (for a caller that has it): A + D c^2, the bits of [`Inertia::a`].
    #[inline]
    pub fn a_of_cos(&self, c: f64) -> f64 {
        self.cap_a + self.cap_d * c * c
    }
    /// a'(phi) = -D sin 2phi.
    #[inline]
    pub fn da(&self, phi: f64) -> f64 {
        -self.cap_d * (2.0 * phi).sin()
    }
    /// a''(phi) = -2 D cos 2phi.
    #[inline]
    pub fn dda(&self, phi: f64) -> f64 {
        -2.0 * self.cap_d * (2.0 * phi).cos()
    }
    /// min over phi of a = iz + min(jx, jz).
    #[inline]
    pub fn a_min(&self) -> f64 {
        self.iz + self.jx.min(self.jz)
    }
    /// max over phi of a = iz + max(jx, jz).
    #[inline]
    pub fn a_max(&self) -> f64 {
        self.iz + self.jx.max(self.jz)
    }
    /// Flat exactly when jz = jx (16); numerically when |jz - jx| <= 1e-12 max(jx, jz).
    #[inline]
    pub fn is_flat(&self) -> bool {
        self.cap_d.abs() <= FLAT_RELATIVE_TOLERANCE * self.jx.max(self.jz)
    }
    /// The phi of the a_max parallels in [0, pi): 0 when D > 0, pi/2 when D < 0 (0 when flat).
    #[inline]
    pub fn a_max_parallel(&self) -> f64 {
        if self.cap_d >= 0.0 {
            0.0
        } else {
            std::f64::consts::FRAC_PI_2
        }
    }
    /// The phi of the a_min parallels in [0, pi): pi/2 when D > 0, 0 when D < 0.
    #[inline]
    pub fn a_min_parallel(&self) -> f64 {
        if self.cap_d >= 0.0 {
            std::f64::consts::FRAC_PI_2
        } else {
            0.0
        }
    }
    /// K_max = (1 - a_min / a_max) / jy, the largest Gaussian curvature (>= 0).
    #[inline]
    pub fn k_max(&self) -> f64 {
        (1.0 - self.a_min() / self.a_max()) / self.jy
    }
    /// Length of the shortest closed geodesic, l = 2 pi min(sqrt(a_min), sqrt(jy)): the a_min
    /// parallel or a meridian (docs/theory.md section 7; the argument is in the docs of
    /// [`crate::geometry::injectivity`]). Both the injectivity radius (i <= l / 2) and the
    /// cut-locus search (Klingenberg's bound) use it.
    #[inline]
    pub fn shortest_closed_geodesic_length(&self) -> f64 {
        std::f64::consts::TAU * self.a_min().sqrt().min(self.jy.sqrt())
    }
}
