//! The geodesic types shared by the geometry solvers: a [`Geodesic`] with its [`Family`], the
//! result of a minimal-geodesic search ([`MinimalGeodesics`]) and the tolerances that decide
//! ties between geodesics. A leaf: it imports nothing from the rest of the module, so that
//! [`super::families`], [`super::minimal`], [`super::log`] and [`super::cut_locus`] can share
//! these without importing each other.

/// Relative tolerance within which two geodesic lengths count as equal (ties).
pub const TIE_TOLERANCE: f64 = 1e-9;
/// Two unit initial directions (in the orthonormal frame) closer than this are the same.
pub const DIRECTION_TOLERANCE: f64 = 1e-7;

/// Targets within this phi-distance of p's critical parallel are joined by the parallel.
pub const PARALLEL_SNAP: f64 = 1e-12;

/// Which family a geodesic belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// p = r: the constant curve.
    Zero,
    /// A straight line of a flat inertia.
    Flat,
    /// theta constant (c = 0).
    Meridian,
    /// phi constant on a critical parallel.
    Parallel,
    /// phi strictly monotone (crossing, or a bound arc without turning point).
    Monotone,
    /// A bound path (trapped between two turning parallels of one band) with `turns` >= 1
    /// turning points, leaving upward (`up`: phi increasing at p) or downward.
    Bound { turns: u32, up: bool },
}

impl Family {
    /// Stable lower-case tag of the variant: "zero", "flat", "meridian", "parallel",
    /// "monotone" or "bound" (the data of [`Family::Bound`] is not part of it).
    pub fn name(self) -> &'static str {
        match self {
            Family::Zero => "zero",
            Family::Flat => "flat",
            Family::Meridian => "meridian",
            Family::Parallel => "parallel",
            Family::Monotone => "monotone",
            Family::Bound { .. } => "bound",
        }
    }

    /// Number of turning points (where phi_dot changes sign): `turns` for a bound path, else 0.
    pub fn turning_points(self) -> u32 {
        match self {
            Family::Bound { turns, .. } => turns,
            _ => 0,
        }
    }
}

/// One geodesic from p to a lift of r, parametrized by arc length.
#[derive(Debug, Clone, PartialEq)]
pub struct Geodesic {
    /// Unit-speed initial velocity [theta_dot, phi_dot] (metric norm 1; zero for [`Family::Zero`]).
    pub initial_velocity: [f64; 2],
    /// Unit-speed velocity on arrival at r.
    pub final_velocity: [f64; 2],
    /// Length (= arrival time).
    pub length: f64,
    /// Winding numbers [k_theta, k_phi]: the end lift is p + (wrap_pi(dtheta) + 2 pi k_theta,
    /// wrap_pi(dphi) + 2 pi k_phi).
    pub winding: [i64; 2],
    /// Unwrapped displacement [dtheta, dphi] from p to the end lift.
    pub displacement: [f64; 2],
    /// Clairaut constant c = a(phi) theta_dot of the unit-speed geodesic.
    pub clairaut: f64,
    /// Geodesic family.
    pub family: Family,
}

/// All minimal geodesics from p to r.
#[derive(Debug, Clone, PartialEq)]
pub struct MinimalGeodesics {
    /// dist(p, r).
    pub distance: f64,
    /// Every minimal geodesic (within [`TIE_TOLERANCE`]), with distinct initial directions,
    /// sorted by length.
    pub geodesics: Vec<Geodesic>,
    /// True when two or more minimal geodesics with distinct directions were found.
    pub on_cut_locus: bool,
    /// Length of the best competing geodesic (or pruning bound) minus the distance; 0 on the
    /// cut locus. Roots skipped in the dip of a family past p's reflected parallel, never
    /// minimal, are not counted (docs/theory.md 10.2a).
    pub margin: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn family_tags_and_turning_points() {
        let b = Family::Bound {
            turns: 3,
            up: false,
        };
        assert_eq!((b.name(), b.turning_points()), ("bound", 3));
        for (f, tag) in [
            (Family::Zero, "zero"),
            (Family::Flat, "flat"),
            (Family::Meridian, "meridian"),
            (Family::Parallel, "parallel"),
            (Family::Monotone, "monotone"),
        ] {
            assert_eq!((f.name(), f.turning_points()), (tag, 0));
        }
    }
}
