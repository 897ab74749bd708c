//! Enumeration of the candidate geodesics of a target: every lift within the flat bounds and
//! every family on it (monotone arc, parallel, bound paths), pruned by lower bounds on their
//! lengths, each solved by [`super::monotone`] or [`super::bound`], with warm starts ([`Hints`])
//! for a continuation of nearby targets.

use super::bound::solve_bound;
use super::common::{Cand, FOLD_SLACK, Setup, monotone_smax};
use super::monotone::solve_monotone;
use crate::geometry::clairaut::{Band, Pair, Param};
use crate::geometry::geodesic::{Family, PARALLEL_SNAP, TIE_TOLERANCE};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Families are skipped by their lower bounds ([`monotone_lb`], [`bound_family_lb`]) only when
/// one exceeds the best length so far by this fraction: a skipped family's bound then stands in
/// for its length in the reported margin, which so stays >= 5 % of the distance (most skipped
/// families are far longer; the margin sizes the warm window of
/// [`log_warm`](crate::geometry::log::log_warm)).
const FAMILY_PRUNE_SLACK: f64 = 0.05;

/// Warm starts for a continuation of nearby targets (e.g. the points of a cut-locus branch):
/// the roots found by the previous [`candidates_hinted`] call, by (winding, turns, up):
/// s for monotone arcs (turns = 0), v for bound families. They only seed the solves: each root
/// is still solved to the same tolerance.
#[derive(Debug, Default, Clone)]
pub(crate) struct Hints {
    prev: Vec<(HintKey, Root)>,
    /// The roots of the call before `prev` (kept only for [`Hints::uniform`]).
    before: Vec<(HintKey, Root)>,
    next: Vec<(HintKey, Root)>,
    /// Targets equally spaced along a smooth curve: extrapolate the root linearly from the last
    /// two calls (an error O(h^2) instead of O(h)).
    uniform: bool,
}

type HintKey = (i64, i64, u32, bool);
/// A family solve's root: s (monotone arcs) or v (bound families).
pub(crate) type Root = f64;

impl Hints {
    /// Hints for a continuation over equally spaced targets (see the field `uniform`).
    pub(crate) fn uniform() -> Self {
        Self {
            uniform: true,
            ..Self::default()
        }
    }
    /// The next target starts a new line of the continuation (it is near the last one, but not
    /// along the same line): the next call seeds from the last roots without extrapolating.
    pub(crate) fn restart_line(&mut self) {
        self.before.clear();
    }
    /// The roots recorded by the last call for the family `turns`, `up` on the lift `winding`
    /// (up = true for monotone arcs, turns = 0), and those of the call before when kept.
    pub(crate) fn last(
        &self,
        winding: [i64; 2],
        turns: u32,
        up: bool,
    ) -> Option<(Root, Option<Root>)> {
        let k = (winding[0], winding[1], turns, up || turns == 0);
        let find = |v: &[(HintKey, Root)]| v.iter().find(|(kk, _)| *kk == k).map(|x| x.1);
        Some((find(&self.prev)?, find(&self.before)))
    }
    /// Seed the next call's solve of the family `turns`, `up` on the lift `winding` with
    /// `root` (replacing the last call's root), e.g. from a continuation's own history.
    pub(crate) fn seed(&mut self, winding: [i64; 2], turns: u32, up: bool, root: Root) {
        let k = (winding[0], winding[1], turns, up || turns == 0);
        self.before.retain(|(kk, _)| *kk != k);
        match self.prev.iter_mut().find(|(kk, _)| *kk == k) {
            Some(e) => e.1 = root,
            None => self.prev.push((k, root)),
        }
    }
    fn get(&self, k: HintKey) -> Option<Root> {
        let find = |v: &[(HintKey, Root)]| v.iter().find(|(kk, _)| *kk == k).map(|x| x.1);
        let last = find(&self.prev)?;
        Some(match self.uniform.then(|| find(&self.before)).flatten() {
            Some(b) => extrapolate(last, b),
            None => last,
        })
    }
    fn put(&mut self, k: HintKey, v: Root) {
        self.next.push((k, v));
    }
    fn advance(&mut self) {
        if self.uniform {
            std::mem::swap(&mut self.before, &mut self.prev);
        }
        std::mem::swap(&mut self.prev, &mut self.next);
        self.next.clear();
    }
}

/// The root hint of the next of three equally spaced targets from those of the last two: linear
/// extrapolation, kept where the roots live (v > 0, s > 0) and within a factor 2 of the last.
pub(crate) fn extrapolate(last: Root, before: Root) -> Root {
    let x = 2.0 * last - before;
    if x > 0.5 * last && x < 2.0 * last {
        x
    } else {
        last
    }
}

/// All candidate geodesics from the setup, pruned by the flat bounds, each family solve seeded
/// from `hints` when given (and its root recorded there). Also returns the smallest flat lower
/// bound of a lift that was pruned (infinity if none).
pub(crate) fn candidates_hinted(st: &Setup, mut hints: Option<&mut Hints>) -> (Vec<Cand>, f64) {
    let b = &st.band;
    let (dt0, dp0) = (st.dtheta0, st.dpsi0);
    // An upper bound on the distance: the length of a curve from p to the lift (dt0, dp0). The
    // straight segment gives the flat bound; when jy is small against a (phi cheap, theta
    // dear) a meridian to an a_min parallel, along it, and a meridian to the end is far
    // shorter, and a tight bound keeps the lift ranges below small.
    let flat_upper = (b.a_max * dt0 * dt0 + b.jy * dp0 * dp0).sqrt();
    let psi_t0 = st.psi_p + dp0;
    let via = |psi_v: f64| {
        b.sqrt_jy() * ((psi_v - st.psi_p).abs() + (psi_t0 - psi_v).abs())
            + b.a_min.sqrt() * dt0.abs()
    };
    let upper = flat_upper.min(via(FRAC_PI_2)).min(via(-FRAC_PI_2));
    let kt_max = (upper / b.a_min.sqrt() / TAU + 0.5).ceil() as i64 + 1;
    let kp_max = (upper / b.sqrt_jy() / TAU + 0.5).ceil() as i64 + 1;
    let mut lifts: Vec<(f64, i64, i64)> = Vec::with_capacity(16);
    // Lifts never examined: those excluded here (lb > upper) and those outside the k ranges
    // (lb larger still); their smallest lb bounds every competitor from below.
    let mut pruned = f64::INFINITY;
    for kt in -kt_max..=kt_max {
        let dt = dt0 + TAU * kt as f64;
        for kp in -kp_max..=kp_max {
            let dp = dp0 + TAU * kp as f64;
            let lb = (b.a_min * dt * dt + b.jy * dp * dp).sqrt();
            if lb <= upper * (1.0 + 1e-12) + 1e-300 {
                lifts.push((lb, kt, kp));
            } else {
                pruned = pruned.min(lb);
            }
        }
    }
    lifts.sort_by(|x, y| x.0.total_cmp(&y.0));
    let theta_half_min = 0.5 * PI * (b.jy / b.delta).sqrt();
    let mut best = f64::INFINITY;
    let mut out: Vec<Cand> = Vec::with_capacity(8);
    // Family solves depend on |dtheta| only (the sign of c follows dtheta), and a monotone arc
    // over a psi-interval of length exactly pi gives the same integrals up or down (a has
    // period pi): mirror-image lifts (cut points on the two rings) reuse one solve.
    type Key = (u64, u64, u32, u8);
    type Solved = Option<(Param, f64, f64)>;
    let mut memo: Vec<(Key, Solved)> = Vec::with_capacity(8);
    let mut cached = |key: Key, solve: &dyn Fn() -> Solved| {
        if let Some((_, v)) = memo.iter().find(|(k, _)| *k == key) {
            return *v;
        }
        let v = solve();
        memo.push((key, v));
        v
    };
    for &(lb, kt, kp) in &lifts {
        let lim = best.min(upper);
        if lb > lim * (1.0 + TIE_TOLERANCE) + TIE_TOLERANCE {
            pruned = pruned.min(lb);
            break;
        }
        let dt = dt0 + TAU * kt as f64;
        let dp = dp0 + TAU * kp as f64;
        let adt = dt.abs();
        let psi_t = st.psi_p + dp;
        let winding = [kt, kp];
        let push = |out: &mut Vec<Cand>,
                    best: &mut f64,
                    par: Param,
                    length: f64,
                    up: bool,
                    turns: u32,
                    family: Family| {
            out.push(Cand::on_lift(
                par,
                length,
                (dt, dp, winding),
                (turns, up),
                family,
            ));
            if length < *best {
                *best = length;
            }
        };
        let hopeless =
            |lb: f64, best: f64| lb > best.min(upper) * (1.0 + FAMILY_PRUNE_SLACK) + TIE_TOLERANCE;
        let dp_key = if dp.abs() == PI { PI } else { dp };
        let hkey = (kt, kp, 0, true);
        let seed = hints.as_deref().and_then(|h| h.get(hkey));
        let in_cell = adt > 0.0 && st.psi_p.abs() < FRAC_PI_2 && psi_t.abs() < FRAC_PI_2;
        // The end v = 0 of the lift's bound families, computed once when first needed (the
        // monotone arc's fold test, then the bound families).
        let mut bound_end: Option<BoundEnd> = None;
        // A family whose lower bound is hopeless is not solved; the bound joins `pruned`.
        if dp != 0.0
            && {
                let lb = monotone_lb(b, st.psi_p, psi_t, adt);
                let h = hopeless(lb, best);
                if h {
                    pruned = pruned.min(lb);
                }
                !h
            }
            // Within the cell the arc meets no a_min parallel, and its dtheta grows with s up to
            // the fold with the bound families, where the arc's far end is the turning point:
            // their common end v = 0. Below the target there, the arc has no root (the solve
            // would say so only after its Newton and bracketing stages).
            && (!in_cell
                || !bound_end
                    .get_or_insert_with(|| BoundEnd::new(st, psi_t))
                    .monotone_short(b, dp, adt))
            && let Some((s, l, _)) = cached((adt.to_bits(), dp_key.to_bits(), 0, 2), &|| {
                solve_monotone(b, st.psi_p, snap_twin(st, psi_t), adt, seed)
                    .map(|(p, l)| (p, l, p.s))
            })
        {
            if let Some(h) = hints.as_deref_mut() {
                h.put(hkey, s.s);
            }
            let fam = if adt == 0.0 {
                Family::Meridian
            } else {
                Family::Monotone
            };
            push(&mut out, &mut best, s, l, dp > 0.0, 0, fam);
        }
        if dp.abs() <= PARALLEL_SNAP && (2.0 * st.psi_p).sin().abs() < 1e-12 && adt > 0.0 {
            // On a critical parallel (or within PARALLEL_SNAP of it): the parallel itself, plus
            // the meridian step |dp| (a curve of length <= the geodesic's + O(dp)).
            let par = Param::from_top(b, b.delta * st.psi_p.sin().powi(2));
            push(
                &mut out,
                &mut best,
                par,
                par.s.sqrt() * adt + b.sqrt_jy() * dp.abs(),
                true,
                0,
                Family::Parallel,
            );
        }
        let bound_lb = |n: u32, up: bool| bound_family_lb(b, st.psi_p, psi_t, adt, (n, up));
        if in_cell && {
            let lb = bound_lb(1, true).min(bound_lb(1, false));
            let h = hopeless(lb, best);
            if h {
                pruned = pruned.min(lb);
            }
            !h
        } {
            let nmax = 1 + (adt / theta_half_min).floor() as u32;
            // At the family's end v = 0 (an end is the turning point) the parameter is the same
            // for every (n, up): a family whose dtheta there exceeds adt is rejected at once.
            // For the families that can hold a minimal geodesic (one turn, not past the
            // reflected parallel psi = -psi_p after it) dtheta is smallest there. The others
            // can dip below that value just above v = 0, so this skips roots of theirs; those
            // paths are never minimal: past the reflected parallel each has a twin of the same
            // length (theory.md 10.2a).
            let BoundEnd {
                psi_t,
                twin,
                end,
                parts: (q0, ht0, hp0),
            } = bound_end.unwrap_or_else(|| BoundEnd::new(st, psi_t));
            'turns: for n in 1..=nmax {
                for up in [true, false] {
                    let lb = bound_lb(n, up);
                    if hopeless(lb, best) {
                        pruned = pruned.min(lb);
                        // the bound grows with n: later families are pruned as well
                        if !up || hopeless(bound_lb(n, false), best) {
                            pruned = pruned.min(bound_lb(n, false));
                            if hopeless(bound_lb(n + 1, true).min(bound_lb(n + 1, false)), best) {
                                break 'turns;
                            }
                        }
                        continue;
                    }
                    let i0 = Band::combine_bound(q0, ht0, hp0, n, up);
                    let at_end = b.dtheta_length(end, i0);
                    if at_end.0 - adt > FOLD_SLACK * adt.max(1.0) {
                        continue;
                    }
                    // twins (see above) share one solve
                    let key = (
                        adt.to_bits(),
                        dp.to_bits(),
                        n,
                        if twin { 3 } else { up as u8 },
                    );
                    let hkey = (kt, kp, n, up);
                    let guess = hints.as_deref().and_then(|h| h.get(hkey));
                    if let Some((s, l, v)) = cached(key, &|| {
                        solve_bound(b, st.psi_p, psi_t, adt, (n, up), guess, Some(at_end))
                    }) {
                        if let Some(h) = hints.as_deref_mut() {
                            h.put(hkey, v);
                        }
                        push(
                            &mut out,
                            &mut best,
                            s,
                            l,
                            up,
                            n,
                            Family::Bound { turns: n, up },
                        );
                    }
                }
            }
        }
    }
    if let Some(h) = hints {
        h.advance();
    }
    (out, pruned)
}

/// A lower bound on the length of the monotone arc psi_p -> psi_t advancing |dtheta| = adt: psi
/// stays between psi_p and psi_t, where a is at least its least value a_lo on the arc (a_min when
/// the arc meets an a_min parallel), and L >= sqrt(a_lo adt^2 + jy dpsi^2).
pub(crate) fn monotone_lb(b: &Band, psi_p: f64, psi_t: f64, adt: f64) -> f64 {
    let a_lo = monotone_smax(b, psi_p, psi_t).0;
    (a_lo * adt * adt + b.jy * (psi_t - psi_p).powi(2)).sqrt()
}

/// A lower bound on the length of every bound path (cell 0) from psi_p to psi_t advancing
/// |dtheta| = adt with `turns` = n turning points, leaving `up` or down. Its turning points are
/// at +-psi_T with psi_m <= psi_T < pi/2, psi_m = max(|psi_p|, |psi_t|); along it |psi| <= psi_T,
/// so a >= a(psi_T), and its total phi variation is V = 2 n psi_T - p0 -+ p1 (n odd / even;
/// (p0, p1) = (psi_p, psi_t), negated when leaving down). Any curve has length at least
/// sqrt(a_lo adt^2 + jy V^2), a_lo the least a along it. With y = pi/2 - psi_T, a(psi_T) =
/// a_min + delta sin^2 y is at least a_min + (4 / pi^2) delta y^2 (sin y >= 2 y / pi on
/// [0, pi/2]), so L^2 >= g(y) = a_min adt^2 + al y^2 + jy (w - 2 n y)^2, al = (4 / pi^2) delta
/// adt^2, w = n pi - p0 -+ p1: a convex quadratic, whose least value over [0, pi/2 - psi_m] is
/// the bound. It does not decrease with n (V grows with n for every psi_T), and it is at least
/// the flat bound with a_min and psi_T = psi_m.
pub(crate) fn bound_family_lb(
    b: &Band,
    psi_p: f64,
    psi_t: f64,
    adt: f64,
    (turns, up): (u32, bool),
) -> f64 {
    let psi_m = psi_p.abs().max(psi_t.abs());
    let al = 4.0 / (PI * PI) * b.delta * adt * adt;
    let (p0, p1) = if up { (psi_p, psi_t) } else { (-psi_p, -psi_t) };
    let n = turns as f64;
    let w = n * PI - p0 + if turns.is_multiple_of(2) { p1 } else { -p1 };
    let y = (2.0 * n * b.jy * w / (al + 4.0 * n * n * b.jy)).clamp(0.0, FRAC_PI_2 - psi_m);
    (b.a_min * adt * adt + al * y * y + b.jy * (w - 2.0 * n * y).powi(2)).sqrt()
}

/// The end v = 0 of the bound families of one lift (an end is the turning point: the parameter
/// is the same for every (turns, up)), and the integrals there.
struct BoundEnd {
    /// The target's psi; exactly -psi_p for twins.
    psi_t: f64,
    /// On the reflected parallel (psi_t = -psi_p up to the rounding of the target's phi) the up
    /// and down paths are swapped by the isometry (theta, psi) -> (c - theta, -psi) with
    /// reversal: they are solved at psi_t = -psi_p exactly. Near the family's end v = 0 (the
    /// arc's conjugate point) the integrals to a turning point change like the square root of
    /// the offset, so a 1e-16 asymmetry would split the twins by 5e-8 and drop one of them there.
    twin: bool,
    end: Param,
    /// [`Band::bound_parts`] at `end`.
    parts: (Pair, Pair, Pair),
}

/// psi_t, or exactly -psi_p on the reflected parallel (see [`BoundEnd`]'s `twin`). The monotone
/// arc to the reflected parallel meets the one-turn bound paths at their common end (an end at
/// the turning point), where the integrals change like the square root of the offset: solved at
/// the unsnapped psi_t it would end ~2e-8 (relative, in dtheta) away from them, and just past an
/// arc end neither would reach the target (a 55 % wrong distance was seen there).
fn snap_twin(st: &Setup, psi_t: f64) -> f64 {
    if (psi_t + st.psi_p).abs() <= 4.0 * f64::EPSILON {
        -st.psi_p
    } else {
        psi_t
    }
}

impl BoundEnd {
    /// Whether the monotone arc psi_p -> psi_t (in the cell, dp = psi_t - psi_p) falls short of
    /// |dtheta| = adt even at this end, its fold with the bound families (by more than the
    /// solves' tolerances): then it has no root, its dtheta growing with s up to the fold.
    fn monotone_short(&self, b: &Band, dp: f64, adt: f64) -> bool {
        let (_, ht, hp) = self.parts;
        let i = if dp > 0.0 {
            (ht.0 - hp.0, ht.1 - hp.1)
        } else {
            (hp.0 - ht.0, hp.1 - ht.1)
        };
        b.dtheta_length(self.end, i).0 - adt <= -4.0 * FOLD_SLACK * adt.max(1.0)
    }

    fn new(st: &Setup, psi_t: f64) -> Self {
        let b = &st.band;
        let twin = (psi_t + st.psi_p).abs() <= 4.0 * f64::EPSILON;
        let psi_t = snap_twin(st, psi_t);
        let sin2 = st.psi_p.sin().powi(2).max(psi_t.sin().powi(2));
        let cos2 = st.psi_p.cos().powi(2).min(psi_t.cos().powi(2));
        let end = Param::bound(b, sin2, cos2, 0.0);
        Self {
            psi_t,
            twin,
            end,
            parts: b.bound_parts(end, st.psi_p, psi_t),
        }
    }
}

/// One family on one lift, solved alone (a continuation that follows known geodesics): the
/// monotone arc (`turns` = 0) or the bound path with `turns` turning points leaving `up`, on the
/// lift with `winding`, seeded by the root `guess` as in [`Hints`]. Returns the candidate and
/// its root for the next call; None when the family has no geodesic to this lift (or is not one
/// of these two kinds).
pub(crate) fn solve_family(
    st: &Setup,
    winding: [i64; 2],
    turns: u32,
    up: bool,
    guess: Option<Root>,
) -> Option<(Cand, Root)> {
    let b = &st.band;
    let dt = st.dtheta0 + TAU * winding[0] as f64;
    let dp = st.dpsi0 + TAU * winding[1] as f64;
    let adt = dt.abs();
    let psi_t = st.psi_p + dp;
    let cand = |par: Param, length: f64, family: Family| {
        Cand::on_lift(par, length, (dt, dp, winding), (turns, up), family)
    };
    if turns == 0 {
        if dp == 0.0 || up != (dp > 0.0) {
            return None;
        }
        let (par, l) = solve_monotone(b, st.psi_p, snap_twin(st, psi_t), adt, guess)?;
        let fam = if adt == 0.0 {
            Family::Meridian
        } else {
            Family::Monotone
        };
        return Some((cand(par, l, fam), par.s));
    }
    if adt == 0.0 || st.psi_p.abs() >= FRAC_PI_2 || psi_t.abs() >= FRAC_PI_2 {
        return None;
    }
    // (the family's end v = 0 evaluated only if the solve needs it)
    let psi_t = snap_twin(st, psi_t);
    let (par, l, v) = solve_bound(b, st.psi_p, psi_t, adt, (turns, up), guess, None)?;
    Some((cand(par, l, Family::Bound { turns, up }), v))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::testutil::{Rng, test_inertias};
    use crate::model::Inertia;
    use crate::torus::Config;

    /// Where the fold test says a monotone arc in the cell falls short of the target, the solve
    /// finds no root either; where it does not, the solve finds one (random targets, three inertias).
    #[test]
    fn monotone_arcs_short_at_the_fold_have_no_root() {
        let (mut short, mut solved) = (0, 0);
        for (name, i) in test_inertias() {
            let mut rng = Rng(23);
            for _ in 0..500 {
                let p = Config::new(0.0, rng.uniform(0.0, TAU));
                let r = Config::new(rng.uniform(-PI, PI), rng.uniform(0.0, TAU));
                let st = Setup::new(&i, p, r);
                let (b, adt, dp) = (&st.band, st.dtheta0.abs(), st.dpsi0);
                let psi_t = snap_twin(&st, st.psi_p + dp);
                if adt == 0.0 || dp == 0.0 || psi_t.abs() >= FRAC_PI_2 {
                    continue;
                }
                let is_short = BoundEnd::new(&st, st.psi_p + dp).monotone_short(b, dp, adt);
                let root = solve_monotone(b, st.psi_p, psi_t, adt, None);
                let case = format!("{name} {p:?} {r:?}");
                if is_short {
                    assert!(root.is_none(), "{case}");
                    short += 1;
                } else {
                    assert!(root.is_some(), "{case}");
                    solved += 1;
                }
            }
        }
        assert!(short > 100 && solved > 100, "{short} {solved}");
    }

    /// The families' lower bounds hold for the families' own solves: every solved monotone arc
    /// and bound path (1-3 turns, up and down) is at least as long as its bound, on the test
    /// inertias, a tiny-jy one (jy / a_min ~ 1e-3) and a large-jy one. The bound paths' bound
    /// is never below the flat one (a_min, turning points at psi_m) and is above it by more than
    /// 1 % in about half the cases (2,051 of 3,937): what lets the search skip more of them.
    #[test]
    fn family_lower_bounds_never_exceed_the_solved_lengths() {
        let mut sets = test_inertias();
        sets.push(("tiny_jy", Inertia::new(1.0, 0.5, 0.001, 2.0).unwrap()));
        sets.push(("large_jy", Inertia::new(0.3, 0.2, 50.0, 5.0).unwrap()));
        let (mut mono, mut bound, mut tighter) = (0, 0, 0);
        let mut closest = f64::INFINITY;
        for (name, i) in sets {
            let b = Band::new(&i);
            let mut rng = Rng(17);
            for _ in 0..300 {
                let psi_p = rng.uniform(-1.55, 1.55);
                let adt = rng.uniform(0.01, 12.0);
                // monotone arcs into the next cells too (through an a_min parallel)
                let psi_t = rng.uniform(-4.0, 4.0);
                if let Some((_, l)) = solve_monotone(&b, psi_p, psi_t, adt, None) {
                    let lb = monotone_lb(&b, psi_p, psi_t, adt);
                    assert!(
                        lb <= l * (1.0 + 1e-12),
                        "{name} {psi_p} {psi_t} {adt}: {lb} > {l}"
                    );
                    closest = closest.min(l / lb);
                    mono += 1;
                }
                let psi_t = rng.uniform(-1.55, 1.55);
                for turns in 1..=3 {
                    for up in [true, false] {
                        let Some((_, l, _)) =
                            solve_bound(&b, psi_p, psi_t, adt, (turns, up), None, None)
                        else {
                            continue;
                        };
                        let lb = bound_family_lb(&b, psi_p, psi_t, adt, (turns, up));
                        assert!(
                            lb <= l * (1.0 + 1e-12),
                            "{name} {psi_p} {psi_t} {adt} {turns} {up}: {lb} > {l}"
                        );
                        closest = closest.min(l / lb);
                        // the flat bound: a_min, turning points at psi_m
                        let psi_m = psi_p.abs().max(psi_t.abs());
                        let (p0, p1) = if up { (psi_p, psi_t) } else { (-psi_p, -psi_t) };
                        let sg = if turns % 2 == 0 { 1.0 } else { -1.0 };
                        let var = 2.0 * turns as f64 * psi_m - p0 + sg * p1;
                        let flat = (b.a_min * adt * adt + b.jy * var * var).sqrt();
                        assert!(lb >= flat * (1.0 - 1e-15), "{name}: {lb} < {flat}");
                        tighter += usize::from(lb > 1.01 * flat);
                        bound += 1;
                    }
                }
            }
        }
        eprintln!(
            "{mono} monotone arcs, {bound} bound paths ({tighter} with a bound > 1.01 x the flat one); least length / bound {closest}"
        );
        assert!(
            mono > 500 && bound > 500 && 2 * tighter > bound,
            "{mono} {bound} {tighter}"
        );
    }
}
