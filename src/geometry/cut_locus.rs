//! The cut locus C(p) (docs/theory.md sections 7 and 10.6) and dist(p, C(p)).
//!
//! Branches:
//! * the antipodal meridian theta = theta_p + pi (the reflection theta -> 2 theta_p - theta is
//!   an isometry fixing p, so minimal geodesics to it come in mirror pairs);
//! * the antipodal parallel phi = phi_p + pi (a has period pi: the geodesics leaving up and
//!   down with the same Clairaut constant meet there with equal length);
//! * the reflected-parallel arc on phi = 2 phi* - phi_p (phi* the a_max parallel of p's band):
//!   pairs of bound geodesics swapped by the isometry (theta, psi) -> (2 theta_m - theta, -psi)
//!   have equal length; where they are minimal they form an arc centred on the antipodal
//!   meridian ending at two conjugate points. Its half width is found by scanning and
//!   bisecting the predicate "two minimal geodesics";
//! * any other branch: a grid search flags neighbouring targets whose minimal geodesics leave
//!   p in directions that jump (a cut point lies between), away from the known branches, and
//!   bisects to the jump. Edges within Klingenberg's bound min(pi / sqrt(K_max), l / 2) of p
//!   hold no cut point and are skipped, and so are edges (and, while bisecting, halves) covered
//!   by their ends' margins: a target's minimal geodesic stays the unique one while the target
//!   moves less than half its margin (the gap to the next geodesic), so no tie lies there. A
//!   bisection also stops once the bracketed direction change has shrunk below 1e-4 rad (a fast
//!   but continuous change).
//!
//! Points along a branch (and the samples of the distance minimization and of the grid search)
//! are a continuation: each solve is warm-started from the previous roots, extrapolated along
//! equally spaced targets. Along a branch the tied minimal geodesics are followed: only their
//! families are solved while a lower bound on every other geodesic, from the last full search
//! and decreased by each step's length, stays above them (see `Follow`).
//!
//! The reflection theta -> 2 theta_p - theta is an isometry fixing p: it maps C(p) onto itself,
//! each minimal geodesic to x onto one to x's image with the same length and the direction
//! (theta_dot, phi_dot) -> (-theta_dot, phi_dot). So only half of the antipodal parallel, of the
//! reflected-parallel arc and of the search grid is solved; the other half is the mirror image
//! of what was found (a certified cut point's image is certified by the same isometry). The
//! antipodal meridian is fixed pointwise, and its tied pairs already share one solve.
//!
//! Every returned point is certified: >= 2 minimal geodesics of equal length (within
//! [`TIE_TOLERANCE`](super::geodesic::TIE_TOLERANCE)) with distinct initial directions, found by
//! [`minimal_geodesics`](super::minimal::minimal_geodesics) or by following them with that
//! bound. Points that fail are dropped (counted in `uncertified`).

use super::error::{Result, check_finite};
use super::families::candidates::Hints;
use super::families::candidates::{Root, extrapolate, solve_family};
use super::families::common::{Cand, Setup, reflected_side};
use super::geodesic::{Family, Geodesic, TIE_TOLERANCE};
use super::log::frame_angle;
#[cfg(test)]
use super::minimal::minimal_geodesics;
use super::minimal::{
    distance, distinct, geodesic_of, minimal_geodesics_hinted, minimal_geodesics_ranked,
};
use super::roots::{refine_min, sampled_min};
use crate::model::Inertia;
use crate::torus::{Config, shortest_diff, wrap_2pi, wrap_pi};
use std::f64::consts::{PI, TAU};

/// Which branch of C(p).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BranchKind {
    AntipodalMeridian,
    AntipodalParallel,
    ReflectedParallelArc,
    Other,
}

/// A certified cut point with its minimal geodesics' lengths and unit initial velocities.
#[derive(Debug, Clone, PartialEq)]
pub struct CutPoint {
    /// The point, angles wrapped to [0, 2 pi).
    pub point: Config,
    /// Lengths of the (>= 2) minimal geodesics.
    pub lengths: Vec<f64>,
    /// Their unit initial velocities [theta_dot, phi_dot] at p.
    pub directions: Vec<[f64; 2]>,
}

/// One branch as a polyline of certified points.
#[derive(Debug, Clone, PartialEq)]
pub struct CutBranch {
    pub kind: BranchKind,
    pub points: Vec<CutPoint>,
}

/// C(p) and dist(p, C(p)).
#[derive(Debug, Clone, PartialEq)]
pub struct CutLocus {
    pub branches: Vec<CutBranch>,
    /// dist(p, C(p)).
    pub distance_to_cut_locus: f64,
    /// A point of C(p) at that distance.
    pub closest_point: Config,
    /// Sampled points dropped because they could not be certified.
    pub uncertified: usize,
}

/// Certify `x` as a cut point of `p`: Some when >= 2 minimal geodesics with distinct directions.
pub fn certify(inertia: &Inertia, p: Config, x: Config) -> Result<Option<CutPoint>> {
    let m = minimal_geodesics_hinted(inertia, p, x, None)?;
    if !m.on_cut_locus {
        return Ok(None);
    }
    Ok(Some(cut_point(x, &m.geodesics)))
}

/// The cut point x with its minimal geodesics.
fn cut_point(x: Config, geodesics: &[Geodesic]) -> CutPoint {
    CutPoint {
        point: x.wrapped(),
        lengths: geodesics.iter().map(|g| g.length).collect(),
        directions: geodesics.iter().map(|g| g.initial_velocity).collect(),
    }
}

/// A continuation along a branch that follows the branch's tied minimal geodesics instead of
/// searching all families at every point.
///
/// A full search ([`minimal_geodesics_ranked`]) at a point x0 gives the tied set T, the other
/// candidates, shortest first, and the smallest pruning bound. The nearest few candidates (the
/// set N, often empty) are followed beside T when the gap above the tie would otherwise give
/// out within a step or two (see the constants below); C0 is a lower bound on the length of
/// every geodesic to x0 outside T and N (the next candidate or the pruning bound).
///
/// Along the continuation every geodesic from p moves with its end point (the family solves
/// hand a geodesic on from one family to the next at their common end v = 0, where an end is a
/// turning point; within a family a solve seeded by the last roots finds the root next to
/// them), and its length changes by at most the metric length of the end point's path (first
/// variation, unit speed), which is at most the flat upper bound sqrt(a_max dtheta^2 + jy
/// dphi^2) of each straight step. So after steps of total bound S every geodesic outside T and
/// N is at least C0 - S long. At the next point only the families of T and N are solved; the
/// point is certified when T's are still tied (within the tie tolerance), their directions
/// distinct, and every length of N and C0 - S exceed theirs by more than the tie tolerance:
/// then they are the minimal geodesics the full search would return. A member of N that has
/// moved well above the tie is dropped, its length joining the bound C0. Otherwise (the bound
/// used up, a family gone, the tie broken) the point gets a full search, which restarts the
/// bound. That search is seeded with the followed families' own roots (solved at the point, or
/// extrapolated from the last ones), and a geodesic it finds again keeps its history of roots
/// for the next seeds: the hints' roots are from the last full search, several steps back.
struct Follow {
    /// Hints of the full searches.
    hints: Hints,
    /// The followed geodesics: (displacement, turns, up, their recent roots).
    tied: Vec<Tracked>,
    /// Lower bound on the length of every geodesic to the current target outside `tied`.
    competitor: f64,
    /// The previous target and whether it was certified by following.
    last: Option<Config>,
    followed_last: bool,
    /// The bound on the metric length of the last step.
    step_length: f64,
    /// Whether the roots of `tied` (after a failed follow) are those at the current target
    /// (all solved, the check failed) rather than at the last one (see [`Follow::certify`]).
    tied_at_x: bool,
}

#[derive(Clone, Copy)]
struct Tracked {
    /// One of the tied minimal geodesics, or else a competitor followed beside them.
    tied: bool,
    /// The length at the last point.
    length: f64,
    displacement: [f64; 2],
    turns: u32,
    up: bool,
    /// The roots of the last [`FOLLOWED_ROOTS`] points, newest first; `known` of them are set.
    roots: [Root; FOLLOWED_ROOTS],
    known: usize,
}

impl Tracked {
    /// The seed of the next solve: the polynomial through the last `known` roots (equally
    /// spaced targets), one step on, kept within a factor 2 of the last root (else the linear
    /// extrapolation). It only seeds the solve, which still meets its tolerance from there.
    fn guess(&self) -> Option<Root> {
        let n = self.known;
        if n == 0 {
            return None;
        }
        // next = sum_j (-1)^j C(n, j + 1) r_j (r_0 the newest): the (n - 1)-th difference
        // held constant
        let (mut q, mut c) = (0.0, n as f64);
        for (j, r) in self.roots[..n].iter().enumerate() {
            q += if j % 2 == 0 { c * r } else { -c * r };
            c *= (n - j - 1) as f64 / (j + 2) as f64;
        }
        let r = self.roots;
        Some(if q > 0.5 * r[0] && q < 2.0 * r[0] {
            q
        } else if n >= 2 {
            extrapolate(r[0], r[1])
        } else {
            r[0]
        })
    }
    /// The lift (winding) of the target x that this geodesic ends on: its displacement, at x
    /// when `at_x`, else at the last target and moved by `step`.
    fn winding_at(&self, p: Config, x: Config, step: [f64; 2], at_x: bool) -> Option<[i64; 2]> {
        let want = if at_x {
            self.displacement
        } else {
            [
                self.displacement[0] + step[0],
                self.displacement[1] + step[1],
            ]
        };
        let d0 = [shortest_diff(x.theta, p.theta), shortest_diff(x.phi, p.phi)];
        let k = [(want[0] - d0[0]) / TAU, (want[1] - d0[1]) / TAU];
        k.iter()
            .all(|k| k.is_finite() && (k - k.round()).abs() < 0.25)
            .then(|| [k[0].round() as i64, k[1].round() as i64])
    }
    fn record(&mut self, root: Root) {
        self.roots.copy_within(0..FOLLOWED_ROOTS - 1, 1);
        self.roots[0] = root;
        self.known = (self.known + 1).min(FOLLOWED_ROOTS);
    }
}

impl Follow {
    fn new() -> Self {
        Self {
            hints: Hints::uniform(),
            tied: Vec::new(),
            competitor: f64::NEG_INFINITY,
            last: None,
            followed_last: false,
            step_length: 0.0,
            tied_at_x: false,
        }
    }

    /// Certify x (the next point of the continuation), following when the bound allows.
    fn certify(&mut self, inertia: &Inertia, p: Config, x: Config) -> Result<Option<CutPoint>> {
        check_finite(&[p.theta, p.phi, x.theta, x.phi], "point")?;
        let step = self.last.map_or([0.0; 2], |l| {
            [shortest_diff(x.theta, l.theta), shortest_diff(x.phi, l.phi)]
        });
        self.last = Some(x);
        self.step_length = step_length(inertia, x, step);
        self.tied_at_x = false;
        if let Some(cp) = self.follow(inertia, p, x, step) {
            self.followed_last = true;
            return Ok(Some(cp));
        }
        // The followed geodesics' roots, up to this target or the last one: they seed the full
        // search and carry on as the history of the geodesics it finds again.
        let carried = std::mem::take(&mut self.tied);
        let at_x = self.tied_at_x;
        let after_follow = self.followed_last;
        if after_follow {
            // the full search's hints are from several steps back: no extrapolation from them,
            // but the followed families are seeded from their own roots
            self.hints.restart_line();
            self.followed_last = false;
            for c in &carried {
                let seed = if at_x { Some(c.roots[0]) } else { c.guess() };
                if let (Some(seed), Some(w)) = (seed, c.winding_at(p, x, step, at_x)) {
                    self.hints.seed(w, c.turns, c.up, seed);
                }
            }
        }
        let (m, others, pruned) = minimal_geodesics_ranked(inertia, p, x, Some(&mut self.hints))?;
        if !m.on_cut_locus {
            return Ok(None);
        }
        let followable = |g: &Geodesic| {
            matches!(
                g.family,
                Family::Monotone | Family::Meridian | Family::Bound { .. }
            )
        };
        if m.geodesics.iter().all(followable) && !inertia.is_flat() {
            // The nearest competitors may be followed too (their lengths then known exactly at
            // each point, not bounded), so that the bound on the rest lasts longer: k of them
            // (at most MAX_FOLLOWED_COMPETITORS) when that is cheapest per point. Following
            // costs a family solve per competitor and point; the bound on the rest, with a gap
            // g above the tie, lasts about g / (2 s) steps of length s (each step may lengthen
            // the tie and shorten the others by s), after which a full search costs about
            // FULL_SEARCH_SOLVES solves. None at a branch's first point (s unknown).
            let gap = |k: usize| {
                let rest = others.get(k).map_or(pruned, |g| g.length.min(pruned));
                rest - m.distance
            };
            let cost = |k: usize| {
                let steps = (0.5 * gap(k) / self.step_length).max(1.0);
                k as f64 + FULL_SEARCH_SOLVES / steps
            };
            let mut k = 0;
            if self.step_length > 0.0 {
                for j in 1..=MAX_FOLLOWED_COMPETITORS.min(others.len()) {
                    if !followable(&others[j - 1]) {
                        break;
                    }
                    if cost(j) < cost(k) {
                        k = j;
                    }
                }
            }
            self.competitor = others.get(k).map_or(pruned, |g| g.length.min(pruned));
            // seeded by the roots the full search recorded in its hints
            let tied = m.geodesics.iter().map(|g| (g, true));
            let rivals = others[..k].iter().map(|g| (g, false));
            self.tied = tied
                .chain(rivals)
                .map(|(g, is_tied)| {
                    let turns = g.family.turning_points();
                    let up = match g.family {
                        Family::Bound { up, .. } => up,
                        _ => g.displacement[1] > 0.0,
                    };
                    let mut t = Tracked {
                        tied: is_tied,
                        length: g.length,
                        displacement: g.displacement,
                        turns,
                        up,
                        roots: [f64::NAN; FOLLOWED_ROOTS],
                        known: 0,
                    };
                    let Some((root, before)) = self.hints.last(g.winding, turns, up) else {
                        return t;
                    };
                    // a geodesic followed up to here goes on with its own roots (at this target
                    // the full search's, solved from them)
                    let same = |c: &&Tracked| {
                        c.turns == turns
                            && c.up == up
                            && c.winding_at(p, x, step, at_x) == Some(g.winding)
                    };
                    if let Some(c) = carried.iter().find(same) {
                        t.roots = c.roots;
                        t.known = c.known;
                        if at_x {
                            t.roots[0] = root;
                        } else {
                            t.record(root);
                        }
                        return t;
                    }
                    // (the hints' roots before are from the last full search: several steps
                    // back after a follow)
                    if let Some(b) = before.filter(|_| !after_follow) {
                        t.record(b);
                    }
                    t.record(root);
                    t
                })
                .collect();
        }
        Ok(Some(cut_point(x, &m.geodesics)))
    }

    /// The followed families at x, when they certify it (see the type's docs).
    fn follow(
        &mut self,
        inertia: &Inertia,
        p: Config,
        x: Config,
        step: [f64; 2],
    ) -> Option<CutPoint> {
        if self.tied.is_empty() {
            return None;
        }
        self.competitor -= self.step_length;
        let st = Setup::new(inertia, p, x);
        let mut found: Vec<Geodesic> = Vec::with_capacity(self.tied.len());
        let mut rival = f64::INFINITY;
        let mut next = self.tied.clone();
        // mirror images (the two sides of a ring: same |dtheta| and dphi) share one solve
        type Key = (u64, u64, u32, bool);
        let mut solved: Vec<(Key, (Cand, Root))> = Vec::new();
        for t in next.iter_mut() {
            let want = [t.displacement[0] + step[0], t.displacement[1] + step[1]];
            let winding = [
                ((want[0] - st.dtheta0) / TAU).round() as i64,
                ((want[1] - st.dpsi0) / TAU).round() as i64,
            ];
            let guess = t.guess();
            let dt = st.dtheta0 + TAU * winding[0] as f64;
            let dp = st.dpsi0 + TAU * winding[1] as f64;
            // a followed bound path that crosses p's reflected parallel: a full search
            if t.turns > 0
                && reflected_side(st.psi_p, t.displacement[1]) != reflected_side(st.psi_p, dp)
            {
                return None;
            }
            // (a monotone arc over a psi-interval of length exactly pi has the same integrals up
            // or down: a has period pi)
            let dp_key = if t.turns == 0 && dp.abs() == PI {
                PI
            } else {
                dp
            };
            // (twin bound paths, to the reflected parallel psi_t = -psi_p, are swapped by an
            // isometry: one solve for both directions, as in the full search)
            let twin = (2.0 * st.psi_p + dp).abs() <= 4.0 * f64::EPSILON;
            let key = (
                dt.abs().to_bits(),
                dp_key.to_bits(),
                t.turns,
                t.up || t.turns == 0 || twin,
            );
            let (c, root) = match solved.iter().find(|(k, _)| *k == key) {
                Some(&(_, (c, root))) => {
                    // the same solve with this lift's displacement
                    let mut c = c;
                    c.dtheta = dt;
                    c.dpsi = dp;
                    c.up = t.up;
                    c.winding = winding;
                    (c, root)
                }
                None => {
                    let r = solve_family(&st, winding, t.turns, t.up, guess)?;
                    solved.push((key, r));
                    r
                }
            };
            let g = geodesic_of(&st, &c);
            t.displacement = g.displacement;
            t.length = g.length;
            t.record(root);
            if t.tied {
                found.push(g);
            } else {
                rival = rival.min(g.length);
            }
        }
        found.sort_by(|a, b| a.length.total_cmp(&b.length));
        let d = found[0].length;
        let tol = TIE_TOLERANCE * d.max(1.0);
        let tied = found.last().is_some_and(|g| g.length <= d + tol);
        // every other geodesic: the followed competitors exactly, the rest by the bound
        let alone = d + tol < self.competitor.min(rival);
        let apart = found.iter().enumerate().all(|(k, g)| {
            found[..k]
                .iter()
                .all(|h| distinct(inertia, p.phi, g.initial_velocity, h.initial_velocity))
        });
        if !(tied && alone && apart) {
            // (the roots at x seed the full search)
            self.tied = next;
            self.tied_at_x = true;
            return None;
        }
        // a competitor that has moved far enough above the tie is dropped, its length joining
        // the bound on the rest
        let far = d + DROP_STEPS * self.step_length;
        for t in next.iter().filter(|t| !t.tied && t.length > far) {
            self.competitor = self.competitor.min(t.length);
        }
        next.retain(|t| t.tied || t.length <= far);
        self.tied = next;
        Some(cut_point(x, &found))
    }
}

/// Roots kept per followed geodesic, for its next seed ([`Tracked::guess`]): a degree-6
/// extrapolation. Its error falls with the degree like h^(degree + 1) (h the step): on the
/// benchmark's anisotropic cut locus the followed bound solves' first residual is 1e-7 - 1e-5
/// (relative) at degree 2 and mostly 1e-12 - 1e-8 at degree 6, below the one-step exit of
/// the solves (one quadrature instead of two). Rounding does not limit it: the roots are
/// resolved to ~1e-12 and the coefficients sum to 2^7 - 1 in magnitude.
const FOLLOWED_ROOTS: usize = 7;

/// Competitors followed beside the tied geodesics along a branch, at most (see [`Follow`]).
const MAX_FOLLOWED_COMPETITORS: usize = 2;

/// A followed competitor is dropped once it is longer than the tie by this many step lengths.
const DROP_STEPS: f64 = 8.0;

/// What a full search costs, in followed family solves, for choosing which competitors to
/// follow. Counted in quadratures per full search over those per followed solve, it is about 3
/// along the rings and 6-8 along the anisotropic set's reflected-parallel arc. This value gave
/// the fewest quadratures over the three benchmark sets.
const FULL_SEARCH_SOLVES: f64 = 5.0;

/// The metric length of the straight step `step` ending at x, bounded: a(phi) is constant along
/// a step within a parallel (the rings' and the arc's), else at most a_max.
fn step_length(inertia: &Inertia, x: Config, step: [f64; 2]) -> f64 {
    let a = if step[1] == 0.0 {
        inertia.a(x.phi)
    } else {
        inertia.a_max()
    };
    (a * step[0] * step[0] + inertia.jy() * step[1] * step[1]).sqrt()
}

/// phi of the reflected parallel 2 phi* - phi_p, or None (flat, or it coincides with the
/// antipodal parallel because p is on an a_min parallel).
pub fn reflected_parallel(inertia: &Inertia, p: Config) -> Option<f64> {
    if inertia.is_flat() {
        return None;
    }
    let base = inertia.a_max_parallel();
    let psi = p.phi - base;
    let j = (psi / PI).round();
    let psi_p = psi - j * PI;
    if psi_p.cos().abs() < 1e-12 {
        return None;
    }
    Some(wrap_2pi(base + j * PI - psi_p))
}

/// Half width x_e (in theta, about the antipodal meridian) of the reflected-parallel arc;
/// 0 when there is none, pi when it is the whole parallel.
///
/// The arc's points are joined to p by a pair of bound geodesics swapped by the isometry
/// (theta, psi) -> (2 theta_m - theta, -psi) (with n turning points, leaving up and down).
/// Along the arc the pair's root v decreases towards the arc's end, where v = 0: there p and
/// its mirror image are both turning points, and the two geodesics merge into one half
/// oscillation between them (a conjugate point: the pair's directions close like the square root
/// of the distance to it). So the end is a closed form of the quadrature,
/// |dtheta| = c sqrt(jy) I1 of that family at v = 0 ([`arc_end_at_fold`]), exact to the
/// quadrature's 1e-14 (the bisection on "two minimal geodesics" it replaces could resolve it
/// only as far as the tie test separates the merging directions).
///
/// Certification: a scan of the arc brackets its end between a certified cut point (two
/// minimal geodesics, the full search) and a point with one; the fold must lie in that bracket,
/// be the end of the pair found at the bracket's inner point (same family, same lift), and the
/// point 1e-8 inside it must again be certified with two distinct minimal geodesics. Where the
/// pair stops being minimal before it merges (another geodesic becomes shorter: the arc ends
/// at a triple point instead), one of these fails and the end is bisected on the predicate.
pub fn reflected_arc_half_width(inertia: &Inertia, p: Config) -> Result<f64> {
    let Some(phi_r) = reflected_parallel(inertia, p) else {
        return Ok(0.0);
    };
    let target = |x: f64| Config::new(p.theta + PI + x, phi_r);
    let solve = |x: f64| minimal_geodesics_hinted(inertia, p, target(x), None);
    let is_cut = |x: f64| -> Result<bool> { Ok(solve(x)?.on_cut_locus) };
    // An arc has finite width (it ends at conjugate points); none when already 1e-6 off the
    // antipodal meridian there is a single minimal geodesic.
    if !is_cut(1e-6)? {
        return Ok(0.0);
    }
    const N: usize = 32;
    let (mut lo, mut hi) = (1e-6, PI);
    let mut all = true;
    // the scan's targets are equally spaced: a continuation following the tied pair
    let mut follow = Follow::new();
    for j in 1..=N {
        let x = PI * j as f64 / N as f64;
        if follow.certify(inertia, p, target(x))?.is_none() {
            hi = x;
            all = false;
            break;
        }
        lo = x;
    }
    if all {
        return Ok(PI);
    }
    if let Some(x) = arc_end_at_fold(inertia, p, &solve(lo)?, lo)?
        && x > lo
        && x < hi
        && is_cut(x - 1e-8)?
    {
        return Ok(x);
    }
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if is_cut(mid)? { lo = mid } else { hi = mid }
    }
    // Ties within the tolerance next to the antipodal meridian are not an arc.
    Ok(if lo < 1e-6 { 0.0 } else { lo })
}

/// The x at which the tied pair of bound geodesics of `m` (the minimal geodesics to the arc
/// point at x = `x_in`) reaches its family's end v = 0 (see [`reflected_arc_half_width`]), or
/// None when `m` is not such a pair.
fn arc_end_at_fold(
    inertia: &Inertia,
    p: Config,
    m: &super::geodesic::MinimalGeodesics,
    x_in: f64,
) -> Result<Option<f64>> {
    use super::clairaut::{Band, Param};
    use super::geodesic::Family;
    if inertia.is_flat() || m.geodesics.len() < 2 {
        return Ok(None);
    }
    let (g0, g1) = (&m.geodesics[0], &m.geodesics[1]);
    let (Family::Bound { turns, up }, Family::Bound { turns: t1, up: u1 }) = (g0.family, g1.family)
    else {
        return Ok(None);
    };
    if turns != t1 || up == u1 || g0.winding != g1.winding {
        return Ok(None);
    }
    let b = Band::new(inertia);
    let psi0 = p.phi - b.phi_star;
    let psi_p = psi0 - (psi0 / PI).round() * PI;
    let psi_t = psi_p + g0.displacement[1];
    if (psi_t + psi_p).abs() > 1e-9 || psi_p.cos() == 0.0 {
        return Ok(None);
    }
    // v = 0: both ends are turning points, sin^2 psi_T = sin^2 psi_p
    let end = Param::bound(&b, psi_p.sin().powi(2), psi_p.cos().powi(2), 0.0);
    let (dth0, _) = b.dtheta_length(end, b.bound(end, psi_p, -psi_p, turns, up));
    let dt_in = g0.displacement[0];
    // the target's theta displacement moves with x at rate 1: |dtheta| at rate sign(dtheta)
    let x = x_in + dt_in.signum() * (dth0.abs() - dt_in.abs());
    Ok(x.is_finite().then_some(x))
}

fn ring_points(p: Config, n: usize, meridian: bool) -> Vec<Config> {
    (0..n)
        .map(|k| {
            let u = PI + TAU * k as f64 / n as f64;
            if meridian {
                Config::new(p.theta + PI, p.phi + u)
            } else {
                Config::new(p.theta + u, p.phi + PI)
            }
        })
        .collect()
}

/// dist(p, C(p)) and a closest cut point, given the arc half width.
fn distance_to_branches(inertia: &Inertia, p: Config, x_e: f64) -> Result<(f64, Config)> {
    let mut err = None;
    // the samples of each branch are close: warm-start each solve from the previous one
    let mut hints = Hints::default();
    let mut d = |x: Config| match if inertia.is_flat() {
        distance(inertia, p, x)
    } else {
        minimal_geodesics_hinted(inertia, p, x, Some(&mut hints)).map(|m| m.distance)
    } {
        Ok(v) => v,
        Err(e) => {
            err = Some(e);
            f64::INFINITY
        }
    };
    let (fm, dm) = sampled_min(
        |f| d(Config::new(p.theta + PI, f)),
        p.phi - PI,
        p.phi + PI,
        13,
        1e-8,
    );
    let mut best = (dm, Config::new(p.theta + PI, fm));
    let (xp, dp) = sampled_min(
        |x| d(Config::new(p.theta + x, p.phi + PI)),
        0.0,
        PI,
        9,
        1e-8,
    );
    if dp < best.0 {
        best = (dp, Config::new(p.theta + xp, p.phi + PI));
    }
    if x_e > 0.0
        && let Some(phi_r) = reflected_parallel(inertia, p)
    {
        let (xa, da) = sampled_min(
            |x| d(Config::new(p.theta + PI + x, phi_r)),
            0.0,
            x_e,
            7,
            1e-8,
        );
        if da < best.0 {
            best = (da, Config::new(p.theta + PI + xa, phi_r));
        }
    }
    if let Some(e) = err {
        return Err(e);
    }
    Ok((best.0, best.1.wrapped()))
}

/// [`distance_to_branches`] from the branches just sampled (`n` points each): each branch's
/// least sample (its length is the distance there) is refined between its neighbours, instead
/// of sampling the branch again; a branch without samples is minimized as there.
fn distance_from_samples(
    inertia: &Inertia,
    p: Config,
    x_e: f64,
    branches: &[CutBranch],
    n: usize,
) -> Result<(f64, Config)> {
    let phi_r = reflected_parallel(inertia, p);
    let mut err = None;
    let mut hints = Hints::default();
    let mut best = (f64::INFINITY, p);
    for b in branches {
        let Some(least) = b
            .points
            .iter()
            .min_by(|u, v| u.lengths[0].total_cmp(&v.lengths[0]))
        else {
            if b.kind == BranchKind::Other {
                continue;
            }
            return distance_to_branches(inertia, p, x_e);
        };
        let x = least.point;
        // The branch's parameter t at its least sample, the point at t, the samples' spacing
        // in t and the range of t searched (the parallel and the arc are symmetric under the
        // reflection that fixes p: half of each; the meridian is periodic: the least sample's
        // neighbours).
        type At<'a> = &'a dyn Fn(f64) -> Config;
        let (t, at, h, range): (f64, At, f64, (f64, f64)) = match b.kind {
            BranchKind::AntipodalMeridian => {
                let (t, h) = (p.phi + shortest_diff(x.phi, p.phi), TAU / n as f64);
                (t, &|t| Config::new(p.theta + PI, t), h, (t - h, t + h))
            }
            BranchKind::AntipodalParallel => (
                shortest_diff(x.theta, p.theta).abs(),
                &|t| Config::new(p.theta + t, p.phi + PI),
                TAU / n as f64,
                (0.0, PI),
            ),
            BranchKind::ReflectedParallelArc => {
                let Some(fr) = phi_r else { continue };
                (
                    shortest_diff(x.theta, p.theta + PI).abs(),
                    &move |t| Config::new(p.theta + PI + t, fr),
                    2.0 * x_e / (n - 1) as f64,
                    (0.0, x_e),
                )
            }
            BranchKind::Other => continue,
        };
        // a sample on an end of the range (a symmetry line) is on it exactly
        let t = if (t - range.0).abs() < 1e-12 {
            range.0
        } else if (t - range.1).abs() < 1e-12 {
            range.1
        } else {
            t
        };
        let mut d = |t: f64| match minimal_geodesics_hinted(inertia, p, at(t), Some(&mut hints)) {
            Ok(m) => m.distance,
            Err(e) => {
                err = Some(e);
                f64::INFINITY
            }
        };
        let mut least = (t, least.lengths[0]);
        // (the arc's samples stop just inside its ends, at conjugate points, where the distance
        // along it is often least)
        if b.kind == BranchKind::ReflectedParallelArc && range.1 - t <= h {
            let at_end = d(range.1);
            if at_end <= least.1 {
                least = (range.1, at_end);
            }
        }
        let (tm, dm) = refine_min(d, range, least, h, 1e-8);
        if dm < best.0 {
            best = (dm, at(tm));
        }
    }
    if let Some(e) = err {
        return Err(e);
    }
    Ok((best.0, best.1.wrapped()))
}

/// dist(p, C(p)) and a point where it is attained.
pub fn distance_to_cut_locus(inertia: &Inertia, p: Config) -> Result<(f64, Config)> {
    check_finite(&[p.theta, p.phi], "point")?;
    let x_e = reflected_arc_half_width(inertia, p)?;
    distance_to_branches(inertia, p, x_e)
}

/// The search grid's node (i, j): p + h (i + 1/2, j + 1/2), h = 2 pi / n.
fn grid_point(p: Config, n: usize, i: usize, j: usize) -> Config {
    let h = TAU / n as f64;
    Config::new(p.theta + h * (i as f64 + 0.5), p.phi + h * (j as f64 + 0.5))
}

/// The frame angle of the (first) minimal geodesic from p to x, the distance and the margin.
fn grid_node(
    inertia: &Inertia,
    p: Config,
    x: Config,
    hints: &mut Hints,
) -> Result<(f64, f64, f64)> {
    let m = minimal_geodesics_hinted(inertia, p, x, Some(hints))?;
    Ok((
        frame_angle(inertia, p.phi, m.geodesics[0].initial_velocity),
        m.distance,
        m.margin,
    ))
}

/// [`grid_node`] at every node of the `n` x `n` search grid (n even), indexed i * n + j.
///
/// The nodes are a continuation: along each column of the grid (equally spaced in phi,
/// extrapolated hints), columns in alternate directions so that a column starts next to where
/// the last one ended. Only the columns 0..n/2 are solved: the reflection
/// theta -> 2 theta_p - theta is an isometry fixing p that maps column i onto column n - 1 - i,
/// so a mirrored node has the same distance and margin, and its minimal geodesic leaves p
/// mirrored, (theta_dot, phi_dot) -> (-theta_dot, phi_dot): frame angle pi - angle.
fn grid_nodes(inertia: &Inertia, p: Config, n: usize) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let mut ang = vec![0.0; n * n];
    let mut dist = vec![0.0; n * n];
    let mut margin = vec![0.0; n * n];
    let mut hints = Hints::uniform();
    for i in 0..n / 2 {
        hints.restart_line();
        for jj in 0..n {
            let j = if i % 2 == 0 { jj } else { n - 1 - jj };
            (ang[i * n + j], dist[i * n + j], margin[i * n + j]) =
                grid_node(inertia, p, grid_point(p, n, i, j), &mut hints)?;
        }
    }
    for i in n / 2..n {
        let src = n - 1 - i;
        for j in 0..n {
            ang[i * n + j] = wrap_2pi(PI - ang[src * n + j]);
            dist[i * n + j] = dist[src * n + j];
            margin[i * n + j] = margin[src * n + j];
        }
    }
    Ok((ang, dist, margin))
}

/// Grid search for cut points off the known branches (`grid` x `grid` targets).
pub fn search_extra_branches(
    inertia: &Inertia,
    p: Config,
    grid: usize,
    x_e: f64,
) -> Result<Vec<CutPoint>> {
    let n = grid.max(4) & !1;
    let h = TAU / n as f64;
    let node = |i: usize, j: usize| grid_point(p, n, i, j);
    let dir_dist = |x: Config, hints: &mut Hints| grid_node(inertia, p, x, hints);
    let (ang, dist, margin) = grid_nodes(inertia, p, n)?;
    // the bisections: each a continuation of its own (seeded from the last one)
    let mut hints = Hints::default();
    let mut dir = |x: Config| dir_dist(x, &mut hints).map(|r| (r.0, r.2));
    // Klingenberg: every cut point of p is at least min(pi / sqrt(K_max), l / 2) from p (l the
    // shortest closed geodesic), so an edge whose points are all closer (distance of one end plus
    // the flat upper bound of the edge) holds none: its direction change is continuous.
    let k_max = inertia.k_max();
    let conj = if k_max > 0.0 {
        PI / k_max.sqrt()
    } else {
        f64::INFINITY
    };
    let cut_lb = conj.min(0.5 * inertia.shortest_closed_geodesic_length()) * (1.0 - 1e-9);
    let edge_upper = (inertia.a_max() * h * h).max(inertia.jy() * h * h).sqrt();
    let phi_r = reflected_parallel(inertia, p);
    let near_known = |a: Config, b: Config| {
        let crosses = |x0: f64, x1: f64, c: f64| {
            let (u, v) = (shortest_diff(x0, c), shortest_diff(x1, c));
            u * v <= 0.0 && (u - v).abs() < PI
        };
        if crosses(a.theta, b.theta, p.theta + PI) || crosses(a.phi, b.phi, p.phi + PI) {
            return true;
        }
        if let Some(fr) = phi_r {
            let off = wrap_pi(0.5 * (a.theta + b.theta) - p.theta - PI).abs();
            if crosses(a.phi, b.phi, fr) && off <= x_e + h {
                return true;
            }
        }
        false
    };
    // The edges, up to the same reflection: the edges of columns 0..n/2 (and those from them to
    // the next column), whose cut points are pushed with their mirror images, and the edges
    // from column n - 1 to 0 (across p's meridian, each its own mirror image). The edge from
    // column n/2 - 1 to n/2 (also its own image) crosses the antipodal meridian: a known branch.
    let mut out = Vec::new();
    let edges = (0..n / 2)
        .flat_map(|i| (0..n).flat_map(move |j| [(i, j, (i + 1) % n, j), (i, j, i, (j + 1) % n)]))
        .chain((0..n).map(|j| (n - 1, j, 0, j)));
    for (i, j, i2, j2) in edges {
        let own_image = (i == n - 1 && i2 == 0) || (i == n / 2 - 1 && i2 == n / 2);
        let (a, b) = (node(i, j), node(i2, j2));
        let (a, b) = (
            a,
            Config::new(
                a.theta + shortest_diff(b.theta, a.theta),
                a.phi + shortest_diff(b.phi, a.phi),
            ),
        );
        let jump = wrap_pi(ang[i * n + j] - ang[i2 * n + j2]).abs();
        // Margins: a target's minimal geodesic stays the unique one while the target
        // moves less than half its margin (each length moves at most as far as the end
        // point: see [`Follow`]), so a stretch of the edge whose ends' half margins
        // together exceed its length bound holds no tie.
        let covered = |m0: f64, m1: f64, frac: f64| 0.5 * (m0 + m1) > frac * edge_upper;
        let (ma, mb) = (margin[i * n + j], margin[i2 * n + j2]);
        if jump < 0.5
            || near_known(a, b)
            || dist[i * n + j] + edge_upper < cut_lb
            || covered(ma, mb, 1.0)
        {
            continue;
        }
        let (mut lo, mut hi) = (0.0, 1.0);
        let (da, db) = (ang[i * n + j], ang[i2 * n + j2]);
        let (mut alo, mut ahi) = (da, db);
        let (mut mlo, mut mhi) = (ma, mb);
        let mut continuous = false;
        let at = |t: f64| {
            Config::new(
                a.theta + t * (b.theta - a.theta),
                a.phi + t * (b.phi - a.phi),
            )
        };
        for _ in 0..28 {
            let mid = 0.5 * (lo + hi);
            let (dm, mm) = dir(at(mid))?;
            let (cov_lo, cov_hi) = (covered(mlo, mm, mid - lo), covered(mm, mhi, hi - mid));
            if cov_lo && cov_hi {
                continuous = true;
                break;
            }
            // into the half that may hold a tie; when both may, where the direction jumps
            let upper = if cov_lo != cov_hi {
                cov_lo
            } else {
                wrap_pi(dm - da).abs() < 0.25
            };
            if upper {
                (lo, alo, mlo) = (mid, dm, mm)
            } else {
                (hi, ahi, mhi) = (mid, dm, mm)
            }
            if wrap_pi(ahi - alo).abs() < CONTINUOUS_JUMP {
                continuous = true;
                break;
            }
        }
        if continuous {
            continue;
        }
        if let Some(cp) = certify(inertia, p, at(0.5 * (lo + hi)))? {
            if !own_image {
                out.push(mirror(p, &cp));
            }
            out.push(cp);
        }
    }
    Ok(out)
}

/// The image of a cut point of p under the isometry theta -> 2 theta_p - theta, which fixes p:
/// again a cut point of p, with the same lengths and mirrored directions.
fn mirror(p: Config, c: &CutPoint) -> CutPoint {
    CutPoint {
        point: Config::new(2.0 * p.theta - c.point.theta, c.point.phi).wrapped(),
        lengths: c.lengths.clone(),
        directions: c.directions.iter().map(|d| [-d[0], d[1]]).collect(),
    }
}

/// A bracketed direction jump that has shrunk below this (radians) while bisecting is a fast but
/// continuous change (e.g. targets near p), not a cut point: the bisection stops there. Cut
/// points whose minimal geodesics leave p less than this apart are not searched for (they lie
/// within about the same distance of a conjugate point).
const CONTINUOUS_JUMP: f64 = 1e-4;

/// Grid size of the extra-branch search done by [`cut_locus`].
pub const SEARCH_GRID: usize = 16;

/// C(p) with `points_per_branch` samples per branch, certified, and dist(p, C(p)).
pub fn cut_locus(inertia: &Inertia, p: Config, points_per_branch: usize) -> Result<CutLocus> {
    cut_locus_with_search(inertia, p, points_per_branch, SEARCH_GRID)
}

/// [`cut_locus`] with an explicit search grid (0 disables the extra-branch search).
pub fn cut_locus_with_search(
    inertia: &Inertia,
    p: Config,
    points_per_branch: usize,
    grid: usize,
) -> Result<CutLocus> {
    check_finite(&[p.theta, p.phi], "point")?;
    let n = points_per_branch.max(2);
    let mut uncertified = 0;
    let mut branches = Vec::new();
    // `mirror(k)`: the earlier point whose image under the reflection theta -> 2 theta_p - theta
    // (an isometry fixing p) is point k, when there is one; such points are not solved but
    // mirrored ([`mirror`]).
    let mut push = |kind,
                    pts: Vec<Config>,
                    mirror_of: &dyn Fn(usize) -> Option<usize>,
                    uncertified: &mut usize|
     -> Result<()> {
        let mut points: Vec<Option<CutPoint>> = Vec::with_capacity(pts.len());
        // consecutive points of a branch are a continuation: follow its tied geodesics
        let mut follow = Follow::new();
        for (k, x) in pts.into_iter().enumerate() {
            let c = match mirror_of(k) {
                Some(src) => points[src].as_ref().map(|c| mirror(p, c)),
                None => follow.certify(inertia, p, x)?,
            };
            if c.is_none() {
                *uncertified += 1;
            }
            points.push(c);
        }
        let points = points.into_iter().flatten().collect();
        branches.push(CutBranch { kind, points });
        Ok(())
    };
    // every point of the antipodal meridian is its own image
    push(
        BranchKind::AntipodalMeridian,
        ring_points(p, n, true),
        &|_| None,
        &mut uncertified,
    )?;
    // the antipodal parallel's point k (theta_p + pi + 2 pi k / n) is the image of n - k
    push(
        BranchKind::AntipodalParallel,
        ring_points(p, n, false),
        &|k| (2 * k > n).then(|| n - k),
        &mut uncertified,
    )?;
    let x_e = reflected_arc_half_width(inertia, p)?;
    if x_e > 0.0
        && let Some(fr) = reflected_parallel(inertia, p)
    {
        let w = x_e * (1.0 - 1e-6);
        let pts = (0..n)
            .map(|k| Config::new(p.theta + PI - w + 2.0 * w * k as f64 / (n - 1) as f64, fr))
            .collect();
        // (symmetric about the antipodal meridian: point k is the image of n - 1 - k)
        push(
            BranchKind::ReflectedParallelArc,
            pts,
            &|k| (2 * k > n - 1).then(|| n - 1 - k),
            &mut uncertified,
        )?;
    }
    if grid > 0 && !inertia.is_flat() {
        let extra = search_extra_branches(inertia, p, grid, x_e)?;
        if !extra.is_empty() {
            branches.push(CutBranch {
                kind: BranchKind::Other,
                points: extra,
            });
        }
    }
    let (d, c) = if inertia.is_flat() {
        distance_to_branches(inertia, p, x_e)?
    } else {
        distance_from_samples(inertia, p, x_e, &branches, n)?
    };
    Ok(CutLocus {
        branches,
        distance_to_cut_locus: d,
        closest_point: c,
        uncertified,
    })
}

#[cfg(test)]
mod tests;
