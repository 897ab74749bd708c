//! Property test of the distance, minimal geodesics and their paths over log-uniform random
//! inertias (each parameter in [1e-3, 1e3], with the regimes jy << a_min and jy >> a_max drawn
//! on purpose) and random pairs, against checks written here that share no code with gimbald:
//!
//! * an upper bound: a fine-grid Dijkstra on the torus (straight coordinate segments, exact
//!   lengths by Gauss-Legendre) whose path is then shortened as a polyline by vertex-wise Newton
//!   relaxation. It is the length of a curve from p to r, so dist <= bound, whatever the grid's
//!   discretization error; the bound's own error is the quadrature's, ~1e-14 relative;
//! * a lower bound: sqrt(a_min dtheta^2 + jy dphi^2) for the shortest differences (a <= a_min
//!   nowhere);
//! * a shooting cross-check: Newton on (direction, length) with RK4 on the geodesic equations,
//!   seeded at gimbald's initial direction, where the integration converges (RK4 at N and 2N
//!   steps agree) and the end is not too sensitive to the direction; the lengths must agree;
//! * every returned path ends at the target lift to 1e-9, and its polyline length converges to
//!   the reported length (the excess over it shrinks when the samples double).
//!
//! Debug runs 12 cases (well under a minute); release (`cargo test --release --test physics
//! geometry_properties`) 200.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::f64::consts::{PI, TAU};

use gimbald::geometry::minimal;
use gimbald::model::Inertia;
use gimbald::torus::Config;
use proptest::prelude::*;

const GL_X: [f64; 4] = [
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
const GL_W: [f64; 4] = [
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];

/// The model's a(phi) = iz + jz cos^2 phi + jx sin^2 phi, written out here.
#[derive(Clone, Copy, Debug)]
struct Metric {
    iz: f64,
    jx: f64,
    jy: f64,
    jz: f64,
}

impl Metric {
    fn a(&self, phi: f64) -> f64 {
        let (s, c) = phi.sin_cos();
        self.iz + self.jz * c * c + self.jx * s * s
    }
    fn da(&self, phi: f64) -> f64 {
        -(self.jz - self.jx) * (2.0 * phi).sin()
    }
    fn a_min(&self) -> f64 {
        self.iz + self.jx.min(self.jz)
    }
    /// Length of the straight coordinate segment (t0, f0) -> (t1, f1): 8-point Gauss-Legendre on
    /// panels no longer than 0.1 rad in phi (a(phi) has period pi: the integrand is analytic and
    /// the rule's error below 1e-15 relative).
    fn seg(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        let (dt, dp) = (b[0] - a[0], b[1] - a[1]);
        let panels = ((dp.abs() / 0.1).ceil() as usize).max(1);
        let h = 1.0 / panels as f64;
        let mut s = 0.0;
        for k in 0..panels {
            let mid = (k as f64 + 0.5) * h;
            for (x, w) in GL_X.iter().zip(GL_W) {
                for sg in [-1.0, 1.0] {
                    let phi = a[1] + (mid + 0.5 * h * sg * x) * dp;
                    s += 0.5 * h * w * (self.a(phi) * dt * dt + self.jy * dp * dp).sqrt();
                }
            }
        }
        s
    }
    fn polyline(&self, pts: &[[f64; 2]]) -> f64 {
        pts.windows(2).map(|w| self.seg(w[0], w[1])).sum()
    }
}

/// Shortest signed difference b - a in (-pi, pi].
fn diff(b: f64, a: f64) -> f64 {
    let d = (b - a).rem_euclid(TAU);
    if d > PI { d - TAU } else { d }
}

#[derive(PartialEq)]
struct Item(f64, usize);
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0)
    }
}

/// Upper bound on dist(p, r): Dijkstra on an n x n grid through p (stencil |di|, |dj| <= 3
/// coprime, unwrapped lifts tracked), the best node near r joined to r's lift, then the
/// polyline relaxed. Returns (length, the polyline).
fn upper_bound(m: &Metric, p: [f64; 2], r: [f64; 2], n: usize) -> (f64, Vec<[f64; 2]>) {
    let h = TAU / n as f64;
    let mut st = Vec::new();
    for di in -3i64..=3 {
        for dj in -3i64..=3 {
            let g = gcd(di.unsigned_abs(), dj.unsigned_abs());
            if (di, dj) != (0, 0) && g == 1 {
                st.push((di, dj));
            }
        }
    }
    let idx =
        |i: i64, j: i64| (i.rem_euclid(n as i64) as usize) * n + j.rem_euclid(n as i64) as usize;
    let mut dist = vec![f64::INFINITY; n * n];
    // unwrapped position of each node as reached, and its predecessor
    let mut pos = vec![[0.0; 2]; n * n];
    let mut pred = vec![usize::MAX; n * n];
    dist[0] = 0.0;
    pos[0] = p;
    let mut heap = BinaryHeap::new();
    heap.push(Item(0.0, 0));
    while let Some(Item(d, k)) = heap.pop() {
        if d > dist[k] {
            continue;
        }
        let (i, j) = ((k / n) as i64, (k % n) as i64);
        for &(di, dj) in &st {
            let a = pos[k];
            let b = [a[0] + h * di as f64, a[1] + h * dj as f64];
            let nd = d + m.seg(a, b);
            let kk = idx(i + di, j + dj);
            if nd < dist[kk] {
                dist[kk] = nd;
                pos[kk] = b;
                pred[kk] = k;
                heap.push(Item(nd, kk));
            }
        }
    }
    // join: every node within 3 cells of r (nearest lift of r from the node's position)
    let mut best = (f64::INFINITY, 0usize, [0.0; 2]);
    let (ri, rj) = (
        (diff(r[0], p[0]) / h).round() as i64,
        (diff(r[1], p[1]) / h).round() as i64,
    );
    for di in -3..=3 {
        for dj in -3..=3 {
            let k = idx(ri + di, rj + dj);
            let a = pos[k];
            let lift = [a[0] + diff(r[0], a[0]), a[1] + diff(r[1], a[1])];
            let l = dist[k] + m.seg(a, lift);
            if l < best.0 {
                best = (l, k, lift);
            }
        }
    }
    let mut chain = vec![best.2];
    let mut k = best.1;
    while k != usize::MAX {
        chain.push(pos[k]);
        k = pred[k];
    }
    chain.reverse();
    // subdivide each segment in 4 and relax the interior vertices
    let mut pts = vec![chain[0]];
    for w in chain.windows(2) {
        for s in 1..=4 {
            let f = s as f64 / 4.0;
            pts.push([
                w[0][0] + f * (w[1][0] - w[0][0]),
                w[0][1] + f * (w[1][1] - w[0][1]),
            ]);
        }
    }
    relax(m, &mut pts, 40);
    (m.polyline(&pts), pts)
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// Gauss-Seidel sweeps: each interior vertex takes a Newton step (finite-difference gradient and
/// Hessian of the two adjacent segments' length), kept only when it shortens them.
fn relax(m: &Metric, pts: &mut [[f64; 2]], sweeps: usize) {
    let nv = pts.len();
    for _ in 0..sweeps {
        for i in 1..nv - 1 {
            let (a, c) = (pts[i - 1], pts[i + 1]);
            let f = |x: [f64; 2]| m.seg(a, x) + m.seg(x, c);
            let x = pts[i];
            let scale = ((c[0] - a[0]).abs() + (c[1] - a[1]).abs()).max(1e-12);
            let e = 1e-4 * scale;
            let f0 = f(x);
            let fx = |dx: f64, dy: f64| f([x[0] + dx, x[1] + dy]);
            let (fpx, fmx, fpy, fmy) = (fx(e, 0.0), fx(-e, 0.0), fx(0.0, e), fx(0.0, -e));
            let g = [(fpx - fmx) / (2.0 * e), (fpy - fmy) / (2.0 * e)];
            let hxx = (fpx - 2.0 * f0 + fmx) / (e * e);
            let hyy = (fpy - 2.0 * f0 + fmy) / (e * e);
            let hxy = (fx(e, e) - fx(e, -e) - fx(-e, e) + fx(-e, -e)) / (4.0 * e * e);
            let det = hxx * hyy - hxy * hxy;
            let step = if det > 0.0 && hxx > 0.0 {
                [
                    -(hyy * g[0] - hxy * g[1]) / det,
                    -(hxx * g[1] - hxy * g[0]) / det,
                ]
            } else {
                [-g[0] * 1e-3 * scale, -g[1] * 1e-3 * scale]
            };
            let mut t = 1.0;
            for _ in 0..6 {
                let y = [x[0] + t * step[0], x[1] + t * step[1]];
                if f(y) < f0 {
                    pts[i] = y;
                    break;
                }
                t *= 0.5;
            }
        }
    }
}

/// Geodesic equations theta'' = -(a'/a) theta' phi', phi'' = a'/(2 jy) theta'^2, RK4 with `n`
/// steps over [0, t] from (p, v).
fn rk4(m: &Metric, p: [f64; 2], v: [f64; 2], t: f64, n: usize) -> [f64; 2] {
    let f = |y: [f64; 4]| {
        let (a, da) = (m.a(y[1]), m.da(y[1]));
        [
            y[2],
            y[3],
            -da / a * y[2] * y[3],
            0.5 * da / m.jy * y[2] * y[2],
        ]
    };
    let h = t / n as f64;
    let mut y = [p[0], p[1], v[0], v[1]];
    let add = |y: [f64; 4], k: [f64; 4], s: f64| [0, 1, 2, 3].map(|i| y[i] + s * k[i]);
    for _ in 0..n {
        let k1 = f(y);
        let k2 = f(add(y, k1, 0.5 * h));
        let k3 = f(add(y, k2, 0.5 * h));
        let k4 = f(add(y, k3, h));
        y = [0, 1, 2, 3].map(|i| y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    }
    [y[0], y[1]]
}

/// Shooting: Newton on (alpha, T) (alpha the direction angle in the orthonormal frame at p) to
/// hit `tgt`, from gimbald's direction and length. Some(length) when the integration converged
/// (N and 2N steps agree to 1e-10) and Newton did; None otherwise (no verdict).
fn shoot(m: &Metric, p: [f64; 2], tgt: [f64; 2], alpha0: f64, t0: f64) -> Option<f64> {
    let dir = |al: f64| [al.cos() / m.a(p[1]).sqrt(), al.sin() / m.jy.sqrt()];
    // steps: resolve the fastest oscillation, sqrt(max a'' / (2 jy a_min)), and the length
    let n = (400.0 * t0 * (1.0 + ((m.jz - m.jx).abs() / (m.jy * m.a_min())).sqrt())) as usize;
    let n = n.clamp(400, 200_000);
    let end = |al: f64, t: f64| rk4(m, p, dir(al), t, n);
    let (mut al, mut t) = (alpha0, t0);
    for _ in 0..8 {
        let e = end(al, t);
        let r = [e[0] - tgt[0], e[1] - tgt[1]];
        if r[0].hypot(r[1]) < 1e-11 * t0.max(1.0) {
            let e2 = rk4(m, p, dir(al), t, 2 * n);
            return ((e2[0] - e[0]).hypot(e2[1] - e[1]) < 1e-10).then_some(t);
        }
        let da = 1e-7;
        let ea = end(al + da, t);
        let et = end(al, t + da);
        let j = [
            [(ea[0] - e[0]) / da, (et[0] - e[0]) / da],
            [(ea[1] - e[1]) / da, (et[1] - e[1]) / da],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if det.is_nan() || det.abs() <= 1e-12 {
            return None;
        }
        // condition: a direction error of 1e-7 may move the end by at most ~1e-3
        if (j[0][0].hypot(j[1][0])) > 1e4 {
            return None;
        }
        al -= (j[1][1] * r[0] - j[0][1] * r[1]) / det;
        t -= (-j[1][0] * r[0] + j[0][0] * r[1]) / det;
    }
    None
}

fn log_uniform() -> impl Strategy<Value = f64> {
    (-3.0f64..3.0).prop_map(|x| 10f64.powf(x))
}

fn check(m: Metric, p: [f64; 2], r: [f64; 2]) -> Result<(), TestCaseError> {
    let i = Inertia::new(m.iz, m.jx, m.jy, m.jz).unwrap();
    let (pc, rc) = (Config::new(p[0], p[1]), Config::new(r[0], r[1]));
    let res = minimal::minimal_geodesics(&i, pc, rc).unwrap();
    let d = res.distance;
    // lower bound
    let (dt, dp) = (diff(r[0], p[0]), diff(r[1], p[1]));
    let lower = (m.a_min() * dt * dt + m.jy * dp * dp).sqrt();
    prop_assert!(
        d >= lower * (1.0 - 1e-12),
        "{m:?} {p:?} {r:?}: {d} < lower {lower}"
    );
    // upper bound (a curve's length; its error is the quadrature's)
    let (upper, _) = upper_bound(&m, p, r, 40);
    prop_assert!(
        d <= upper * (1.0 + 1e-12),
        "{m:?} {p:?} {r:?}: {d} > upper bound {upper} ({:?})",
        res.geodesics.iter().map(|g| g.winding).collect::<Vec<_>>()
    );
    for g in &res.geodesics {
        let v = g.initial_velocity;
        let norm = m.a(p[1]) * v[0] * v[0] + m.jy * v[1] * v[1];
        prop_assert!((norm - 1.0).abs() < 1e-10);
        let tgt = [p[0] + g.displacement[0], p[1] + g.displacement[1]];
        prop_assert!(diff(tgt[0], r[0]).abs() < 1e-12 && diff(tgt[1], r[1]).abs() < 1e-12);
        // the path: ends at the lift; its polyline length exceeds the distance by O(h^2) (the
        // samples lie on a curve of that length): the excess must shrink ~4x when the samples
        // double, once the path's bends are resolved (up to 12,801 samples)
        let pts = |v: &[Config]| v.iter().map(|c| [c.theta, c.phi]).collect::<Vec<_>>();
        let tol = 1e-10 * d.max(1.0);
        let mut n = 201;
        let path = minimal::sample_path(&i, pc, g, n).unwrap();
        let last = path[n - 1];
        prop_assert!(
            (last.theta - tgt[0]).abs() <= 1e-9 && (last.phi - tgt[1]).abs() <= 1e-9,
            "{m:?} {p:?} {r:?} {g:?}: path ends at {last:?}, target {tgt:?}"
        );
        let mut e1 = m.polyline(&pts(&path)) - d;
        loop {
            let fine = minimal::sample_path(&i, pc, g, 2 * n - 1).unwrap();
            let e2 = m.polyline(&pts(&fine)) - d;
            prop_assert!(
                e1 >= -tol && e2 >= -tol,
                "{m:?} {p:?} {r:?}: polyline shorter than the distance: {e1} {e2}"
            );
            if e2 <= 0.3 * e1 + tol {
                break;
            }
            prop_assert!(
                n < 6401,
                "{m:?} {p:?} {r:?} {g:?}: path length does not converge to the distance: {e1} {e2}"
            );
            (n, e1) = (2 * n - 1, e2);
        }
        // shooting
        let al = (m.jy.sqrt() * v[1]).atan2(m.a(p[1]).sqrt() * v[0]);
        if let Some(ls) = shoot(&m, p, tgt, al, g.length) {
            prop_assert!(
                (ls - g.length).abs() < 1e-8 * g.length.max(1.0),
                "{m:?} {p:?} {r:?}: shooting {ls} vs {}",
                g.length
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(if cfg!(debug_assertions) { 12 } else { 200 }))]

    #[test]
    fn distance_is_bounded_paths_end_at_the_target_and_shooting_agrees(
        iz in log_uniform(), jx in log_uniform(), jy in log_uniform(), jz in log_uniform(),
        regime in 0u8..3, squeeze in 1.0f64..3.0,
        p in (0.0..TAU, 0.0..TAU), r in (0.0..TAU, 0.0..TAU),
    ) {
        // regime 1: jy far below a_min, 2: far above a_max (each clamped to [1e-3, 1e3])
        let (a_min, a_max) = (iz + jx.min(jz), iz + jx.max(jz));
        let jy = match regime {
            1 => (a_min * 10f64.powf(-squeeze)).clamp(1e-3, 1e3),
            2 => (a_max * 10f64.powf(squeeze)).clamp(1e-3, 1e3),
            _ => jy,
        };
        check(Metric { iz, jx, jy, jz }, [p.0, p.1], [r.0, r.1])?;
    }
}

#[test]
fn the_upper_bound_is_tight_enough_to_catch_a_2_percent_error() {
    // The check must be able to fail: on the tiny-jy pair of issue 14 (fault 1) the bound is
    // within 1 % of the true distance 3.8973, well below the 3.9967 once reported.
    let m = Metric {
        iz: 1.0,
        jx: 0.5,
        jy: 0.001,
        jz: 2.0,
    };
    let (u, _) = upper_bound(
        &m,
        [-0.14351893802056148, -2.0806853569509918],
        [2.9980737155692316, 1.0609072966388013],
        40,
    );
    // (3.8973 x 1.01 = 3.936, below the 3.9967 once reported)
    assert!(u < 3.8973 * 1.01, "{u}");
}
