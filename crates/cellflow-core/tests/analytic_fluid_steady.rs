//! Exact discrete steady states and discrete incompressibility of the projection step.
//!
//! * plane Couette flow (two walls moving in opposite directions) converges to the linear
//!   profile, and plane Poiseuille flow (body force between fixed walls) to the parabola;
//!   both profiles are exact on the MAC grid with the quadratic wall closure, so the error
//!   bound is 1e-8 of the peak velocity;
//! * after every projection `max |D u| ≤ 1e-12 |u|_max / h`.

use cellflow_core::field::MacVector;
use cellflow_core::fluid::{
    AdvectionScheme, FluidBoundaries, FluidParams, FluidSolver, FluidState,
};
use cellflow_core::grid::{Axis, FaceX, Grid, Side, Topology};
use cellflow_core::Vec3;

fn channel(nx: usize, ny: usize, nz: usize, tz: Topology) -> Grid {
    Grid::new(
        [nx, ny, nz],
        [2.0, 1.0, 1.5],
        [0.0, 0.0, 0.0],
        [Topology::Periodic, Topology::Bounded, tz],
    )
    .unwrap()
}

fn max_profile_error(grid: &Grid, u: &MacVector, exact: impl Fn(f64) -> f64) -> f64 {
    let mut e: f64 = 0.0;
    u.x.for_each_interior(|i, j, k, v| {
        let p = grid.position::<FaceX>(i, j, k);
        e = e.max((v - exact(p.y)).abs());
    });
    e
}

#[test]
fn couette_reaches_exact_linear_profile() {
    for tz in [Topology::Flat, Topology::Periodic] {
        let nz = if tz == Topology::Flat { 1 } else { 4 };
        let g = channel(8, 16, nz, tz);
        let mut bc = FluidBoundaries::no_slip(&g);
        let uw = 0.5;
        bc.set_wall_velocity(Axis::Y, Side::Low, Vec3::new(-uw, 0.0, 0.0))
            .unwrap();
        bc.set_wall_velocity(Axis::Y, Side::High, Vec3::new(uw, 0.0, 0.0))
            .unwrap();
        let params = FluidParams {
            reynolds: 1.0,
            advection: AdvectionScheme::AdamsBashforth2,
            ..Default::default()
        };
        let mut solver = FluidSolver::new(g.clone(), bc, params).unwrap();
        let mut s = FluidState::at_rest(&g);
        solver.prepare(&mut s);
        for _ in 0..400 {
            let st = solver.step(&mut s, None, 0.01).unwrap();
            assert!(
                st.max_divergence <= 1e-12 * st.max_velocity.max(1e-30) / g.h()[1],
                "div {:e}",
                st.max_divergence
            );
        }
        let err = max_profile_error(&g, &s.u, |y| -uw + 2.0 * uw * y);
        assert!(err <= 1e-8 * uw, "{tz:?}: Couette error {err:.3e}");
        assert!(s.u.y.max_abs() < 1e-12 && s.u.z.max_abs() < 1e-12);
    }
}

#[test]
fn poiseuille_reaches_exact_parabola() {
    let g = channel(8, 12, 1, Topology::Flat);
    let bc = FluidBoundaries::no_slip(&g);
    let re = 2.0;
    let gx = 0.8;
    let params = FluidParams {
        reynolds: re,
        body_force: Vec3::new(gx, 0.0, 0.0),
        ..Default::default()
    };
    let mut solver = FluidSolver::new(g.clone(), bc, params).unwrap();
    let mut s = FluidState::at_rest(&g);
    solver.prepare(&mut s);
    // Slowest mode decays like exp(−π² t / Re): t = 6 gives e^{-29}.
    for _ in 0..600 {
        solver.step(&mut s, None, 0.01).unwrap();
    }
    let nu = 1.0 / re;
    let umax = gx / (8.0 * nu);
    let err = max_profile_error(&g, &s.u, |y| gx / (2.0 * nu) * y * (1.0 - y));
    assert!(
        err <= 1e-8 * umax,
        "Poiseuille error {err:.3e} (peak {umax})"
    );
}

#[test]
fn projection_leaves_discrete_divergence_at_round_off_all_topologies() {
    use Topology::*;
    for topo in [
        [Periodic, Periodic, Periodic],
        [Periodic, Bounded, Periodic],
        [Bounded, Bounded, Bounded],
        [Bounded, Periodic, Flat],
    ] {
        let nz = if topo[2] == Flat { 1 } else { 10 };
        let g = Grid::new([12, 10, nz], [1.0, 1.1, 0.9], [0.0; 3], topo).unwrap();
        let mut bc = FluidBoundaries::no_slip(&g);
        if topo[1] == Bounded {
            bc.set_wall_velocity(Axis::Y, Side::High, Vec3::new(1.0, 0.0, 0.3))
                .unwrap();
        }
        let mut solver = FluidSolver::new(
            g.clone(),
            bc,
            FluidParams {
                reynolds: 50.0,
                ..Default::default()
            },
        )
        .unwrap();
        let mut s = FluidState::at_rest(&g);
        // A rough, non-solenoidal initial field.
        s.u.x.fill_with(&g, |p| (7.0 * p.y).sin() + p.z * p.x);
        s.u.y.fill_with(&g, |p| (5.0 * p.x).cos() * p.z);
        if topo[2] != Flat {
            s.u.z.fill_with(&g, |p| (3.0 * p.x + p.y).sin());
        }
        solver.prepare(&mut s);
        let mut force = MacVector::zeros(&g);
        force.x.fill_with(&g, |p| (4.0 * p.y).cos());
        for _ in 0..5 {
            let st = solver.step(&mut s, Some(&force), 0.01).unwrap();
            let bound =
                1e-12 * st.max_velocity / g.h().iter().cloned().fold(f64::INFINITY, f64::min);
            assert!(
                st.max_divergence <= bound,
                "{topo:?}: max|div u| = {:.3e} > {bound:.3e}",
                st.max_divergence
            );
        }
    }
}
