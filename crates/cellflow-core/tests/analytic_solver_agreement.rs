//! The two elliptic back-ends agree: direct (FFT/DCT/DST + line solve) and geometric
//! multigrid give the same solution to 1e-10 (relative, max norm) on random right-hand
//! sides, for every topology in {periodic, bounded}³ (plus flat z) and every staggered
//! location, for the Poisson (`a = 0, b = 1`) and the Helmholtz (`a = 1, b < 0`) problems.

use cellflow_core::grid::{Center, FaceX, FaceY, FaceZ, Grid, Location, Topology};
use cellflow_core::ops::axis::OperatorSpec;
use cellflow_core::poisson::direct::DirectSolver;
use cellflow_core::poisson::multigrid::{Multigrid, MultigridOptions};
use cellflow_core::poisson::EllipticSolver;

fn rhs(n: usize) -> Vec<f64> {
    let mut s: u64 = 0x9E3779B97F4A7C15;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        })
        .collect()
}

fn agree<L: Location>(g: &Grid) {
    let spec = OperatorSpec::for_location::<L>(g);
    let mut d = DirectSolver::new(spec).unwrap();
    let mut m = Multigrid::new(
        spec,
        MultigridOptions {
            tolerance: 1e-13,
            ..Default::default()
        },
    )
    .unwrap();
    for (a, b) in [(0.0, 1.0), (1.0, -0.05)] {
        let r = rhs(spec.len());
        let mut xd = vec![0.0; r.len()];
        let mut xm = vec![0.0; r.len()];
        d.solve(a, b, &r, &mut xd).unwrap();
        let st = m.solve(a, b, &r, &mut xm).unwrap();
        let scale = xd.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        let diff = xd
            .iter()
            .zip(&xm)
            .fold(0.0f64, |s, (p, q)| s.max((p - q).abs()));
        assert!(
            diff <= 1e-10 * scale,
            "{} {:?} a={a} b={b}: direct and multigrid differ by {:.3e} (relative {:.3e}; {} cycles, factor {:.3})",
            L::NAME,
            g.topology(),
            diff,
            diff / scale,
            st.iterations,
            st.convergence_factor
        );
    }
}

#[test]
fn direct_and_multigrid_agree_all_topologies_all_locations() {
    use Topology::*;
    for tx in [Periodic, Bounded] {
        for ty in [Periodic, Bounded] {
            for tz in [Periodic, Bounded, Flat] {
                let nz = if tz == Flat { 1 } else { 16 };
                let g = Grid::new([16, 16, nz], [1.0, 1.2, 0.9], [0.0; 3], [tx, ty, tz]).unwrap();
                agree::<Center>(&g);
                agree::<FaceX>(&g);
                agree::<FaceY>(&g);
                if tz != Flat {
                    agree::<FaceZ>(&g);
                }
            }
        }
    }
}
