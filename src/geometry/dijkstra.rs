//! Fine-grid Dijkstra upper bound on dist (for tests of globality).
//!
//! Nodes: an n x n grid on the torus through p, (theta_p + 2 pi i / n, phi_p + 2 pi j / n).
//! Edges: straight coordinate segments to the nodes (i + di, j + dj) with |di|, |dj| <= 3 and
//! gcd(|di|, |dj|) = 1, weighted by their exact Riemannian length
//! int_0^1 sqrt(a(phi(t)) dtheta^2 + jy dphi^2) dt (16-point Gauss-Legendre, two panels;
//! the integrand is analytic). Every grid path is a curve on the torus, so each grid distance is
//! an upper bound on dist (up to the ~1e-15 quadrature error); its excess over dist is the
//! discretization error, O(h) from the stencil's angular resolution.

use super::quad::integrate;
use crate::model::Inertia;
use crate::torus::Config;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::f64::consts::TAU;

fn gcd(a: i64, b: i64) -> i64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// Stencil offsets (di, dj).
fn stencil() -> Vec<(i64, i64)> {
    let mut v = Vec::new();
    for di in -3i64..=3 {
        for dj in -3i64..=3 {
            if (di, dj) != (0, 0) && gcd(di.abs(), dj.abs()) == 1 {
                v.push((di, dj));
            }
        }
    }
    v
}

/// Grid distances from p to every node; entry [i * n + j] is node (theta_p + 2 pi i/n,
/// phi_p + 2 pi j/n).
pub fn grid_distances(inertia: &Inertia, p: Config, n: usize) -> Vec<f64> {
    let h = TAU / n as f64;
    let st = stencil();
    // edge lengths depend on the start row j and the offset only
    let mut w = vec![0.0; n * st.len()];
    for j in 0..n {
        let phi0 = p.phi + h * j as f64;
        for (k, &(di, dj)) in st.iter().enumerate() {
            let (dt, dp) = (h * di as f64, h * dj as f64);
            w[j * st.len() + k] = integrate(0.0, 1.0, 0.5, |t| {
                (inertia.a(phi0 + t * dp) * dt * dt + inertia.jy() * dp * dp).sqrt()
            });
        }
    }
    let mut dist = vec![f64::INFINITY; n * n];
    let mut heap = BinaryHeap::new();
    dist[0] = 0.0;
    heap.push(Reverse((0u64, 0usize)));
    while let Some(Reverse((dbits, u))) = heap.pop() {
        let d = f64::from_bits(dbits);
        if d > dist[u] {
            continue;
        }
        let (i, j) = ((u / n) as i64, (u % n) as i64);
        for (k, &(di, dj)) in st.iter().enumerate() {
            let (i2, j2) = (
                (i + di).rem_euclid(n as i64) as usize,
                (j + dj).rem_euclid(n as i64) as usize,
            );
            let v = i2 * n + j2;
            let nd = d + w[j as usize * st.len() + k];
            if nd < dist[v] {
                dist[v] = nd;
                // non-negative f64 order = bit order
                heap.push(Reverse((nd.to_bits(), v)));
            }
        }
    }
    dist
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::minimal::distance;
    use crate::geometry::testutil::{Rng, test_inertias};

    #[test]
    fn clairaut_never_exceeds_the_dijkstra_upper_bound_and_is_close_to_it() {
        // Globality: a non-global local minimum would exceed the grid bound. The bound's
        // excess (discretization error: the 7x7 stencil's directions are at most ~10 degrees
        // apart, 1/cos(5 deg) - 1 = 0.4 %, plus the O(h) snapping of curved geodesics) was
        // measured at up to 2.4 % (n = 96); 3 % (n = 96) and 5 % (n = 48) are asserted.
        let n = if cfg!(debug_assertions) { 48 } else { 96 };
        let samples = if cfg!(debug_assertions) { 20 } else { 300 };
        for (name, i) in test_inertias() {
            let mut rng = Rng(3);
            let p = Config::new(rng.uniform(0.0, TAU), rng.uniform(0.0, TAU));
            let g = grid_distances(&i, p, n);
            let h = TAU / n as f64;
            let mut worst_rel: f64 = 0.0;
            for _ in 0..samples {
                let (a, b) = (
                    (rng.next_u64() % n as u64) as usize,
                    (rng.next_u64() % n as u64) as usize,
                );
                let r = Config::new(p.theta + h * a as f64, p.phi + h * b as f64);
                let d = distance(&i, p, r).unwrap();
                let ub = g[a * n + b];
                assert!(
                    d <= ub + 1e-12,
                    "{name}: clairaut {d} beats nothing but exceeds grid bound {ub}"
                );
                if d > 0.0 {
                    worst_rel = worst_rel.max((ub - d) / d);
                }
            }
            assert!(
                worst_rel < if n == 96 { 0.03 } else { 0.05 },
                "{name}: grid error {worst_rel}"
            );
            eprintln!("{name}: worst Dijkstra excess {worst_rel:.4}");
        }
    }
}
