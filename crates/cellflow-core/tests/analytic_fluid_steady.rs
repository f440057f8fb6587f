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

/// The coupling's rigid-body constraint relies on the step being affine in its force:
/// `step(s, f₀ + f) − step(s, f₀)` equals `linear_response(f)` (velocity and pressure) to
/// round-off, on every topology, with moving walls, both viscous schemes and both pressure
/// updates, and `D δu = 0`.
#[test]
fn linear_response_is_the_steps_dependence_on_its_force() {
    use cellflow_core::field::Field;
    use cellflow_core::fluid::{PressureUpdate, ViscousScheme};
    use cellflow_core::grid::Center;
    use Topology::*;
    for (topo, viscous, pressure) in [
        (
            [Periodic, Periodic, Periodic],
            ViscousScheme::CrankNicolson,
            PressureUpdate::Standard,
        ),
        (
            [Periodic, Bounded, Periodic],
            ViscousScheme::BackwardEuler,
            PressureUpdate::Rotational,
        ),
        (
            [Bounded, Bounded, Bounded],
            ViscousScheme::CrankNicolson,
            PressureUpdate::Rotational,
        ),
    ] {
        let g = Grid::new([12, 10, 8], [1.0, 1.1, 0.9], [0.0; 3], topo).unwrap();
        let mut bc = FluidBoundaries::no_slip(&g);
        bc.set_wall_velocity(Axis::Y, Side::High, Vec3::new(1.0, 0.0, 0.3))
            .ok();
        let mut solver = FluidSolver::new(
            g.clone(),
            bc,
            FluidParams {
                reynolds: 5.0,
                viscous,
                pressure,
                ..Default::default()
            },
        )
        .unwrap();
        let mut s = FluidState::at_rest(&g);
        s.u.x.fill_with(&g, |p| (7.0 * p.y).sin() + p.z * p.x);
        s.u.y.fill_with(&g, |p| (5.0 * p.x).cos() * p.z);
        s.u.z.fill_with(&g, |p| (3.0 * p.x + p.y).sin());
        solver.prepare(&mut s);
        solver.step(&mut s, None, 0.01).unwrap();
        let mut f0 = MacVector::zeros(&g);
        f0.x.fill_with(&g, |p| (4.0 * p.y).cos());
        let mut f = MacVector::zeros(&g);
        f.x.fill_with(&g, |p| {
            30.0 * (-20.0 * (p - Vec3::splat(0.5)).length_squared()).exp()
        });
        f.y.fill_with(&g, |p| 10.0 * (3.0 * p.z).sin() * p.x);
        f.z.fill_with(&g, |p| {
            -20.0 * (-10.0 * (p - Vec3::splat(0.4)).length_squared()).exp()
        });
        let mut sum = f0.clone();
        for (a, b) in [
            (sum.x.data_mut(), f.x.data()),
            (sum.y.data_mut(), f.y.data()),
            (sum.z.data_mut(), f.z.data()),
        ] {
            a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
        }
        let (mut a, mut b) = (s.clone(), s.clone());
        solver.step(&mut a, Some(&f0), 0.02).unwrap();
        solver.step(&mut b, Some(&sum), 0.02).unwrap();
        let mut du = MacVector::zeros(&g);
        let mut dp: Field<Center> = Field::zeros(&g);
        solver.linear_response(&f, 0.02, &mut du, &mut dp).unwrap();
        let (mut err_u, mut scale_u) = (0.0_f64, 0.0_f64);
        for (x, (y, z)) in [
            (a.u.x.data(), (b.u.x.data(), du.x.data())),
            (a.u.y.data(), (b.u.y.data(), du.y.data())),
            (a.u.z.data(), (b.u.z.data(), du.z.data())),
        ] {
            for ((x, y), z) in x.iter().zip(y).zip(z) {
                err_u = err_u.max((y - x - z).abs());
                scale_u = scale_u.max(z.abs());
            }
        }
        let (mut err_p, mut scale_p) = (0.0_f64, 0.0_f64);
        a.p.for_each_interior(|i, j, k, x| {
            let d = dp.get(i, j, k);
            err_p = err_p.max((b.p.get(i, j, k) - x - d).abs());
            scale_p = scale_p.max(d.abs());
        });
        assert!(scale_u > 1e-3 && scale_p > 1e-3, "{topo:?}: no response");
        assert!(
            err_u <= 1e-11 * scale_u && err_p <= 1e-10 * scale_p,
            "{topo:?} {viscous:?} {pressure:?}: |step difference − response| = {err_u:.2e} \
             (of {scale_u:.2e}) in u, {err_p:.2e} (of {scale_p:.2e}) in p"
        );
        let mut div: Field<Center> = Field::zeros(&g);
        cellflow_core::ops::stencil::divergence(&g, &du, &mut div);
        assert!(
            div.max_abs() <= 1e-11 * scale_u / g.h()[0],
            "{topo:?}: D δu = {:.2e}",
            div.max_abs()
        );
    }
}
