//! Discrete identities of the direct elliptic solver, for every boundary combination.
//!
//! * it inverts `(a I + b L)` to round-off on random vectors (Poisson and Helmholtz), for
//!   every topology in {periodic, bounded}³ and flat-z, and every staggered location;
//! * it recovers discrete eigenfunctions (tensor products of the closed-form 1D modes).

use cellflow_core::grid::{Center, FaceX, FaceY, FaceZ, Grid, Location, Topology};
use cellflow_core::ops::axis::{AxisKind, OperatorSpec};
use cellflow_core::poisson::direct::DirectSolver;
use cellflow_core::poisson::EllipticSolver;

fn topologies() -> Vec<[Topology; 3]> {
    use Topology::*;
    let mut v = vec![];
    for tx in [Periodic, Bounded] {
        for ty in [Periodic, Bounded] {
            for tz in [Periodic, Bounded, Flat] {
                v.push([tx, ty, tz]);
            }
        }
    }
    v
}

fn grid(t: [Topology; 3]) -> Grid {
    let nz = if t[2] == Topology::Flat { 1 } else { 6 };
    Grid::new([8, 7, nz], [1.0, 1.3, 0.8], [0.0; 3], t).unwrap()
}

fn pseudo_random(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        })
        .collect()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

fn check_inverse<L: Location>(t: [Topology; 3]) {
    let g = grid(t);
    let spec = OperatorSpec::for_location::<L>(&g);
    let mut solver = DirectSolver::new(spec).unwrap();
    for (a, b) in [(0.0, 1.0), (1.0, -0.01), (1.0, -3.0)] {
        let mut x = pseudo_random(spec.len(), 7);
        if a == 0.0 && spec.has_constant_nullspace() {
            let mean = x.iter().sum::<f64>() / x.len() as f64;
            x.iter_mut().for_each(|v| *v -= mean);
        }
        let mut r = vec![0.0; x.len()];
        spec.apply(a, b, &x, &mut r);
        let mut y = vec![0.0; x.len()];
        solver.solve(a, b, &r, &mut y).unwrap();
        let err: f64 = x
            .iter()
            .zip(&y)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(
            err <= 1e-11 * max_abs(&x),
            "{} {:?} a={a} b={b}: max error {err:.3e} (line axis {:?})",
            L::NAME,
            t,
            solver.line_axis()
        );
    }
}

#[test]
fn direct_solver_inverts_operator_all_topologies_all_locations() {
    for t in topologies() {
        check_inverse::<Center>(t);
        check_inverse::<FaceX>(t);
        check_inverse::<FaceY>(t);
        if t[2] != Topology::Flat {
            check_inverse::<FaceZ>(t);
        }
    }
}

/// Closed-form 1D mode `k` at unknown `r` for the kinds that have one.
fn mode(kind: AxisKind, m: usize, k: usize, r: usize) -> f64 {
    use std::f64::consts::PI;
    let (m, k, r) = (m as f64, k as f64, r as f64);
    match kind {
        AxisKind::Periodic => (2.0 * PI * k * r / m + 0.3).cos(),
        AxisKind::NeumannCell => (PI * k * (r + 0.5) / m).cos(),
        AxisKind::DirichletNode => (PI * (k + 1.0) * (r + 1.0) / (m + 1.0)).sin(),
        AxisKind::DirichletCell => unreachable!(),
    }
}

#[test]
fn direct_solver_recovers_discrete_eigenfunctions_all_topologies() {
    for t in topologies() {
        let g = grid(t);
        // Centres and the normal-velocity component along x have closed-form modes.
        for spec in [OperatorSpec::for_location::<Center>(&g)] {
            let mut solver = DirectSolver::new(spec).unwrap();
            let dims = spec.dims();
            for kk in [[1usize, 2, 1], [3, 1, 2], [0, 3, 1]] {
                let k = [kk[0] % dims[0], kk[1] % dims[1], kk[2] % dims[2]];
                if spec.has_constant_nullspace() && k == [0, 0, 0] {
                    continue;
                }
                let lam: f64 = (0..3)
                    .map(|a| {
                        let op = spec.axes[a];
                        op.eigenvalue(k[a]).unwrap()
                    })
                    .sum();
                let mut f = vec![0.0; spec.len()];
                for z in 0..dims[2] {
                    for y in 0..dims[1] {
                        for x in 0..dims[0] {
                            f[x + dims[0] * (y + dims[1] * z)] =
                                mode(spec.axes[0].kind, dims[0], k[0], x)
                                    * mode(spec.axes[1].kind, dims[1], k[1], y)
                                    * mode(spec.axes[2].kind, dims[2], k[2], z);
                        }
                    }
                }
                // L f = λ f, checked by the reference operator …
                let mut lf = vec![0.0; f.len()];
                spec.apply(0.0, 1.0, &f, &mut lf);
                let e1 = f
                    .iter()
                    .zip(&lf)
                    .map(|(a, b)| (lam * a - b).abs())
                    .fold(0.0, f64::max);
                assert!(
                    e1 < 1e-10 * lam.abs().max(1.0),
                    "{t:?} k={k:?}: not an eigenfunction ({e1:.2e})"
                );
                // … and the solver returns f from λ f.
                let rhs: Vec<f64> = f.iter().map(|v| lam * v).collect();
                let mut y = vec![0.0; f.len()];
                solver.solve(0.0, 1.0, &rhs, &mut y).unwrap();
                let e2 = f
                    .iter()
                    .zip(&y)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(
                    e2 < 1e-12 * max_abs(&f) * 10.0,
                    "{t:?} k={k:?}: eigenfunction error {e2:.2e}"
                );
            }
        }
    }
}
