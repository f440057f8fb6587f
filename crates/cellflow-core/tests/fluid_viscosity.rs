//! The variable-viscosity operator `∇·[m(∇u + ∇uᵀ)]` and its implicit solve
//! (`fluid::viscosity`): its identity at uniform viscosity, symmetry and dissipation, the
//! exact two-viscosity Couette layer, and the preconditioned iteration counts (the
//! second-order convergence of manufactured solutions in 2D and 3D with walls and periodic
//! axes is the viscosity-contrast validation's, asserted by its quick run).

use cellflow_core::field::{Field, MacVector};
use cellflow_core::fluid::bc::{fill_ghosts_center, fill_ghosts_velocity, FluidBoundaries};
use cellflow_core::fluid::viscosity::{
    face_specs, stress_divergence, EdgeAverage, ViscosityField, ViscousSolve, ViscousSolveOptions,
};
use cellflow_core::grid::{Axis, Center, Grid, Location, Side, Topology};
use cellflow_core::ops::stencil::divergence;
use cellflow_core::poisson::direct::DirectSolver;
use cellflow_core::poisson::EllipticSolver;
use cellflow_core::real::{Real, Vec3};

use Topology::{Bounded as B, Flat as F, Periodic as P};

fn grid(n: usize, topo: [Topology; 3]) -> Grid {
    let nn = std::array::from_fn(|a| if topo[a] == F { 1 } else { n });
    Grid::new(nn, [1.0; 3], [0.0; 3], topo).unwrap()
}

/// A deterministic pseudo-random number in [−1, 1).
fn noise(seed: u64) -> Real {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    (x >> 11) as Real / (1u64 << 52) as Real - 1.0
}

fn random_field<L: Location>(f: &mut Field<L>, seed: u64) {
    let s = f.shape();
    for k in 0..s[2] {
        for j in 0..s[1] {
            for i in 0..s[0] {
                f.set(i, j, k, noise(seed + (i + 97 * j + 9973 * k) as u64));
            }
        }
    }
}

fn random_velocity(g: &Grid, bc: &FluidBoundaries, seed: u64) -> MacVector {
    let mut u = MacVector::zeros(g);
    random_field(&mut u.x, seed);
    random_field(&mut u.y, seed + 1_000_003);
    random_field(&mut u.z, seed + 2_000_003);
    fill_ghosts_velocity(g, bc, &mut u);
    u
}

/// Walls moving tangentially on every bounded axis (so the wall closure is exercised).
fn moving_walls(g: &Grid) -> FluidBoundaries {
    let mut bc = FluidBoundaries::no_slip(g);
    for a in 0..3 {
        if g.topology()[a] == B {
            let mut v = Vec3::new(0.3, -0.2, 0.5);
            v[a] = 0.0;
            bc.set_wall_velocity(Axis::from_index(a), Side::High, v)
                .unwrap();
            bc.set_wall_velocity(Axis::from_index(a), Side::Low, -0.5 * v)
                .unwrap();
        }
    }
    bc
}

/// `⟨a, b⟩` over the unknown faces.
fn dot(g: &Grid, a: &MacVector, b: &MacVector) -> Real {
    let specs = face_specs(g);
    let mut s = 0.0;
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for (c, spec) in specs.iter().enumerate() {
        x.resize(spec.len(), 0.0);
        y.resize(spec.len(), 0.0);
        match c {
            0 => {
                a.x.gather_box(spec.start(), spec.dims(), &mut x);
                b.x.gather_box(spec.start(), spec.dims(), &mut y);
            }
            1 => {
                a.y.gather_box(spec.start(), spec.dims(), &mut x);
                b.y.gather_box(spec.start(), spec.dims(), &mut y);
            }
            _ => {
                a.z.gather_box(spec.start(), spec.dims(), &mut x);
                b.z.gather_box(spec.start(), spec.dims(), &mut y);
            }
        }
        s += x.iter().zip(&y).map(|(p, q)| p * q).sum::<Real>();
    }
    s
}

/// The seven-point Laplacian through the ghosts plus the gradient of the divergence, at
/// the unknown faces of component `c`: the reference of the uniform-viscosity identity.
fn laplacian_plus_grad_div<L: Location>(
    g: &Grid,
    f: &Field<L>,
    div: &Field<Center>,
    c: usize,
    out: &mut Field<L>,
) {
    let spec = face_specs(g)[c];
    let (st, dims) = (spec.start(), spec.dims());
    let h = g.h();
    let d = f.data();
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = [
                    (i + st[0]) as isize,
                    (j + st[1]) as isize,
                    (k + st[2]) as isize,
                ];
                let at = |q: [isize; 3]| d[f.index(q[0], q[1], q[2])];
                let mut lap = 0.0;
                for a in 0..3 {
                    let (mut lo, mut hi) = (p, p);
                    lo[a] -= 1;
                    hi[a] += 1;
                    lap += (at(hi) - 2.0 * at(p) + at(lo)) / (h[a] * h[a]);
                }
                let mut lo = p;
                lo[c] -= 1;
                let dv = |q: [isize; 3]| div.data()[div.index(q[0], q[1], q[2])];
                let gd = (dv(p) - dv(lo)) / h[c];
                let idx = out.index(p[0], p[1], p[2]);
                out.data_mut()[idx] = lap + gd;
            }
        }
    }
}

/// With `m ≡ 1` the stress divergence is `L u + G D u` exactly, on every topology, walls
/// moving: the operator reduces to the constant-coefficient one and its wall closure.
#[test]
fn uniform_viscosity_stress_divergence_is_the_laplacian_plus_grad_div() {
    for topo in [[P, P, P], [P, B, P], [B, B, F], [B, B, B], [B, P, F]] {
        let g = grid(6, topo);
        let bc = moving_walls(&g);
        let u = random_velocity(&g, &bc, 11);
        let m = ViscosityField::uniform(&g, 1.0).unwrap();
        let mut a = MacVector::zeros(&g);
        stress_divergence(&g, &m, &u, &mut a);
        let mut div = Field::<Center>::zeros(&g);
        divergence(&g, &u, &mut div);
        fill_ghosts_center(&g, &mut div);
        let mut r = MacVector::zeros(&g);
        laplacian_plus_grad_div(&g, &u.x, &div, 0, &mut r.x);
        laplacian_plus_grad_div(&g, &u.y, &div, 1, &mut r.y);
        laplacian_plus_grad_div(&g, &u.z, &div, 2, &mut r.z);
        let scale = r.max_abs();
        let mut diff = r.clone();
        for (d, x) in [
            (diff.x.data_mut(), a.x.data()),
            (diff.y.data_mut(), a.y.data()),
            (diff.z.data_mut(), a.z.data()),
        ] {
            d.iter_mut().zip(x).for_each(|(d, x)| *d -= x);
        }
        assert!(
            diff.max_abs() <= 1e-12 * scale,
            "{topo:?}: |A u − (L + GD) u| = {:.2e} of {scale:.2e}",
            diff.max_abs()
        );
    }
}

/// On a periodic box the operator with any positive viscosity is symmetric and
/// dissipative: `⟨A u, v⟩ = ⟨u, A v⟩`, `⟨A u, u⟩ < 0` (the discrete `−Σ τ : ∇u h³`).
#[test]
fn periodic_stress_operator_is_symmetric_and_dissipative() {
    for topo in [[P, P, P], [P, P, F]] {
        let g = grid(8, topo);
        let bc = FluidBoundaries::no_slip(&g);
        let mut mc = Field::<Center>::zeros(&g);
        random_field(&mut mc, 5);
        mc.data_mut().iter_mut().for_each(|v| *v += 1.2); // in (0.2, 2.2)
        for avg in [EdgeAverage::Arithmetic, EdgeAverage::Harmonic] {
            let m = ViscosityField::from_centres(&g, &mc, avg).unwrap();
            let u = random_velocity(&g, &bc, 21);
            let v = random_velocity(&g, &bc, 31);
            let (mut au, mut av) = (MacVector::zeros(&g), MacVector::zeros(&g));
            stress_divergence(&g, &m, &u, &mut au);
            stress_divergence(&g, &m, &v, &mut av);
            let (l, r) = (dot(&g, &au, &v), dot(&g, &u, &av));
            assert!(
                (l - r).abs() <= 1e-12 * l.abs().max(r.abs()),
                "{topo:?} {avg:?}: ⟨Au,v⟩ = {l}, ⟨u,Av⟩ = {r}"
            );
            assert!(dot(&g, &au, &u) < 0.0, "{topo:?} {avg:?}: not dissipative");
        }
    }
}

/// A smooth 3:1 viscosity ratio, periodic on the unit box (the manufactured solutions'
/// one; their second-order convergence is asserted by the viscosity-contrast validation's
/// quick run, `cellflow-validation`).
fn exact_m(x: Vec3) -> Real {
    use std::f64::consts::PI;
    1.0 + 0.5
        * (2.0 * PI * x[0] + 0.3).sin()
        * (2.0 * PI * x[1] + 0.7).sin()
        * (1.0 + 0.3 * (2.0 * PI * x[2]).sin())
}

fn direct_solvers(g: &Grid) -> [Box<dyn EllipticSolver>; 3] {
    face_specs(g).map(|s| Box::new(DirectSolver::new(s).unwrap()) as Box<dyn EllipticSolver>)
}

/// Plane Couette flow through two layers of viscosity `m₁` (y < ½) and `m₂` (y > ½), the
/// interface on an edge row and the edges harmonically averaged: the discrete steady
/// profile is the exact piecewise-linear one to round-off (the shear stress is continuous).
#[test]
fn two_viscosity_couette_layer_is_exact_with_harmonic_edges() {
    let (m1, m2) = (5.0, 0.2);
    let (g, m, bc) = layered_couette(m1, m2, [P, B, F], EdgeAverage::Harmonic);
    // (I − αA)u = 0 with α huge: the steady Stokes profile, up to 1/α.
    let alpha = 1e10;
    let rhs = MacVector::zeros(&g);
    let mut u = MacVector::zeros(&g);
    let mut solve = ViscousSolve::new(
        &g,
        ViscousSolveOptions {
            rtol: 1e-13,
            ..Default::default()
        },
    );
    let mut hz = direct_solvers(&g);
    solve
        .solve(&g, &bc, &m, alpha, &mut hz, &rhs, &mut u)
        .unwrap();
    let worst = layered_profile_error(&g, m1, m2, &u);
    assert!(
        worst < 1e-8,
        "largest deviation from the exact profile {worst:.2e}"
    );
    // The arithmetic mean at the interface edge is not exact (an O(1) error in the
    // interface cell's slope): the harmonic mean is what the exactness rests on.
    let (_, ma, _) = layered_couette(m1, m2, [P, B, F], EdgeAverage::Arithmetic);
    let mut ua = MacVector::zeros(&g);
    solve
        .solve(&g, &bc, &ma, alpha, &mut hz, &rhs, &mut ua)
        .unwrap();
    let worst_a = layered_profile_error(&g, m1, m2, &ua);
    assert!(worst_a > 1e-3, "arithmetic edges {worst_a:.2e}");
}

/// The preconditioned solve's iterations depend on the contrast, not on the grid: a cell
/// of ratio λ (a ball of radius 0.25, smoothed over two cells) in the Stokes regime (large
/// α) at two resolutions.
#[test]
fn viscous_solve_iterations_follow_the_contrast_not_the_grid() {
    for lambda in [0.1, 5.0] {
        let mut its = Vec::new();
        for n in [16, 32] {
            let g = grid(n, [P, B, P]);
            let h = 1.0 / n as Real;
            let m = ViscosityField::from_fn(&g, |x| {
                let r = (x - Vec3::splat(0.5)).length();
                let s = 0.5 * (1.0 - ((r - 0.25) / h).tanh());
                1.0 + (lambda - 1.0) * s
            })
            .unwrap();
            let mut bc = FluidBoundaries::no_slip(&g);
            bc.set_wall_velocity(Axis::Y, Side::High, Vec3::new(1.0, 0.0, 0.0))
                .unwrap();
            let alpha = 1e3 * h * h; // viscous number 1000, as the tank-treading case
            let rhs = MacVector::zeros(&g);
            let mut u = MacVector::zeros(&g);
            let mut solve = ViscousSolve::new(&g, ViscousSolveOptions::default());
            let mut hz = direct_solvers(&g);
            let st = solve
                .solve(&g, &bc, &m, alpha, &mut hz, &rhs, &mut u)
                .unwrap();
            its.push(st.iterations);
        }
        eprintln!("λ = {lambda}: iterations {its:?}");
        assert!(its.iter().all(|&i| i <= 60), "λ = {lambda}: {its:?}");
        assert!(
            its[1] <= its[0] + its[0] / 2 + 2,
            "λ = {lambda}: iterations grow with the grid {its:?}"
        );
    }
}

/// A viscosity that is not positive is refused, naming where.
#[test]
fn non_positive_viscosity_is_refused() {
    let g = grid(4, [P, P, P]);
    let e = ViscosityField::from_fn(&g, |x| if x[0] > 0.5 { -1.0 } else { 1.0 }).unwrap_err();
    assert!(e.to_string().contains("positive"), "{e}");
    let mut mc = Field::<Center>::zeros(&g);
    mc.fill(1.0);
    mc.set(1, 2, 3, Real::NAN);
    let e = ViscosityField::from_centres(&g, &mc, EdgeAverage::Harmonic).unwrap_err();
    assert!(e.to_string().contains("cell (1, 2, 3)"), "{e}");
}

use cellflow_core::fluid::{
    AdvectionScheme, FluidParams, FluidSolver, FluidState, PressureUpdate, ViscousScheme,
};

/// Stokes Taylor–Green on a periodic box: a uniform field `m = 2` at Reynolds number `Re`
/// is the constant-viscosity step at `Re/2` (the divergence-free mode never sees the
/// `∇uᵀ` part), to the GMRES tolerance, for both viscous schemes.
#[test]
fn a_uniform_viscosity_ratio_is_a_viscosity_in_the_fluid_step() {
    use std::f64::consts::PI;
    for viscous in [ViscousScheme::CrankNicolson, ViscousScheme::BackwardEuler] {
        let g = grid(16, [P, P, F]);
        let params = |re: Real| FluidParams {
            reynolds: re,
            viscous,
            advection: AdvectionScheme::Stokes,
            ..Default::default()
        };
        let bc = FluidBoundaries::no_slip(&g);
        let mut var = FluidSolver::new(g.clone(), bc.clone(), params(10.0)).unwrap();
        var.set_viscosity(Some(ViscosityField::uniform(&g, 2.0).unwrap()))
            .unwrap();
        let mut cst = FluidSolver::new(g.clone(), bc, params(5.0)).unwrap();
        let mut s = FluidState::at_rest(&g);
        s.u.x
            .fill_with(&g, |p| (2.0 * PI * p.x).sin() * (2.0 * PI * p.y).cos());
        s.u.y
            .fill_with(&g, |p| -(2.0 * PI * p.x).cos() * (2.0 * PI * p.y).sin());
        let (mut a, mut b) = (s.clone(), s);
        var.prepare(&mut a);
        cst.prepare(&mut b);
        for _ in 0..5 {
            var.step(&mut a, None, 0.01).unwrap();
            cst.step(&mut b, None, 0.01).unwrap();
        }
        let mut d: Real = 0.0;
        for (x, y) in a.u.x.data().iter().zip(b.u.x.data()) {
            d = d.max((x - y).abs());
        }
        let decay = b.u.x.max_abs();
        assert!(decay < 0.9, "{viscous:?}: the mode did not decay ({decay})");
        assert!(
            d < 1e-9,
            "{viscous:?}: variable m = 2 vs constant at Re/2: {d:.2e}"
        );
    }
}

/// Plane Couette flow through two layers, `m₁` below y = ½ and `m₂` above (edges by
/// `average`), 16 cells a side on `topo` (y bounded), the upper wall moving at 1.
fn layered_couette(
    m1: Real,
    m2: Real,
    topo: [Topology; 3],
    average: EdgeAverage,
) -> (Grid, ViscosityField, FluidBoundaries) {
    let g = grid(16, topo);
    let mut mc = Field::<Center>::zeros(&g);
    mc.fill_with(&g, |x| if x[1] < 0.5 { m1 } else { m2 });
    let field = ViscosityField::from_centres(&g, &mc, average).unwrap();
    let mut bc = FluidBoundaries::no_slip(&g);
    bc.set_wall_velocity(Axis::Y, Side::High, Vec3::new(1.0, 0.0, 0.0))
        .unwrap();
    (g, field, bc)
}

/// The largest deviation of `u`'s x-component from the exact two-layer profile
/// (`τ = m u'` continuous, `u(0) = 0`, `u(1) = 1`).
fn layered_profile_error(g: &Grid, m1: Real, m2: Real, u: &MacVector) -> Real {
    let tau = 1.0 / (0.5 / m1 + 0.5 / m2);
    let exact = |y: Real| {
        if y < 0.5 {
            tau * y / m1
        } else {
            tau * 0.5 / m1 + tau * (y - 0.5) / m2
        }
    };
    let mut worst: Real = 0.0;
    u.x.for_each_interior(|i, j, k, v| {
        let y = g.position::<cellflow_core::grid::FaceX>(i, j, k)[1];
        worst = worst.max((v - exact(y)).abs());
    });
    worst
}

/// The full fluid step (projection included) carries a two-layer Couette flow to its exact
/// piecewise-linear profile.
#[test]
fn two_layer_couette_flow_is_exact_through_the_fluid_step() {
    let (m1, m2) = (0.2, 5.0);
    let (g, field, bc) = layered_couette(m1, m2, [P, B, P], EdgeAverage::Harmonic);
    let mut solver = FluidSolver::new(
        g.clone(),
        bc,
        FluidParams {
            reynolds: 1.0,
            viscous: ViscousScheme::BackwardEuler,
            advection: AdvectionScheme::AdamsBashforth2,
            ..Default::default()
        },
    )
    .unwrap();
    // The fully implicit scheme (the default semi-implicit one converges to the same
    // profile more slowly: its remainder contracts by 1 − m_min/m_max = 0.96 a step here).
    solver.set_contrast_scheme(cellflow_core::fluid::viscosity::ContrastScheme::Gmres);
    solver.set_viscosity(Some(field.clone())).unwrap();
    let mut s = FluidState::at_rest(&g);
    solver.prepare(&mut s);
    for _ in 0..20 {
        solver.step(&mut s, None, 10.0).unwrap();
    }
    let worst = layered_profile_error(&g, m1, m2, &s.u);
    // Exact to the solve's tolerance (the step's GMRES stops at rtol 1e-8: 2e-6 measured;
    // the standalone solve above, at 1e-13, is exact to 1e-8); the arithmetic edge mean
    // would be off by ~1e-2.
    assert!(worst < 1e-5, "largest deviation {worst:.2e}");
    assert!(s.u.y.max_abs() < 1e-10 && s.u.z.max_abs() < 1e-10);
}

/// With a viscosity field the step stays affine in its force:
/// `step(s, f₀ + f) − step(s, f₀) = linear_response(f)` (what the rigid constraint and the
/// monolithic coupling rely on), walls moving, both viscous schemes.
#[test]
fn linear_response_with_a_viscosity_field_is_the_steps_dependence_on_its_force() {
    use cellflow_core::fluid::viscosity::ContrastScheme;
    for (topo, viscous, scheme) in [
        (
            [P, B, P],
            ViscousScheme::BackwardEuler,
            ContrastScheme::Gmres,
        ),
        (
            [B, B, P],
            ViscousScheme::CrankNicolson,
            ContrastScheme::Gmres,
        ),
        (
            [P, B, P],
            ViscousScheme::BackwardEuler,
            ContrastScheme::SemiImplicit,
        ),
        (
            [B, B, P],
            ViscousScheme::CrankNicolson,
            ContrastScheme::SemiImplicit,
        ),
    ] {
        let g = grid(10, topo);
        let bc = moving_walls(&g);
        let mut solver = FluidSolver::new(
            g.clone(),
            bc.clone(),
            FluidParams {
                reynolds: 5.0,
                viscous,
                ..Default::default()
            },
        )
        .unwrap();
        solver.set_contrast_scheme(scheme);
        solver
            .set_viscosity(Some(ViscosityField::from_fn(&g, exact_m).unwrap()))
            .unwrap();
        let mut s = FluidState::at_rest(&g);
        s.u = random_velocity(&g, &bc, 41);
        solver.prepare(&mut s);
        let f0 = random_velocity(&g, &FluidBoundaries::no_slip(&g), 51);
        let f = random_velocity(&g, &FluidBoundaries::no_slip(&g), 61);
        let mut sum = f0.clone();
        for (a, b) in [
            (sum.x.data_mut(), f.x.data()),
            (sum.y.data_mut(), f.y.data()),
            (sum.z.data_mut(), f.z.data()),
        ] {
            a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
        }
        let (mut a, mut b) = (s.clone(), s);
        solver.step(&mut a, Some(&f0), 0.02).unwrap();
        solver.step(&mut b, Some(&sum), 0.02).unwrap();
        let mut du = MacVector::zeros(&g);
        let mut dp = Field::<Center>::zeros(&g);
        solver.linear_response(&f, 0.02, &mut du, &mut dp).unwrap();
        let (mut err, mut scale) = (0.0_f64, 0.0_f64);
        for (x, (y, z)) in [
            (a.u.x.data(), (b.u.x.data(), du.x.data())),
            (a.u.y.data(), (b.u.y.data(), du.y.data())),
            (a.u.z.data(), (b.u.z.data(), du.z.data())),
        ] {
            for ((x, y), z) in x.iter().zip(y).zip(z) {
                err = err.max((y - x - z).abs());
                scale = scale.max(z.abs());
            }
        }
        assert!(scale > 1e-4, "{topo:?}: no response");
        // GMRES: the two steps' solves each stop at rtol 1e-8 (1.1e-8 of the scale
        // measured); semi-implicit: direct solves only, the difference is round-off.
        let tol = match scheme {
            ContrastScheme::Gmres => 1e-7,
            ContrastScheme::SemiImplicit => 1e-11,
        };
        assert!(
            err <= tol * scale,
            "{topo:?} {viscous:?} {scheme:?}: |step difference − response| = {err:.2e} of {scale:.2e}"
        );
    }
}

/// A viscosity field for another grid, or with the rotational pressure update, is refused.
#[test]
fn a_viscosity_field_the_step_cannot_use_is_refused() {
    let g = grid(8, [P, B, P]);
    let other = grid(6, [P, B, P]);
    let mut solver = FluidSolver::new(
        g.clone(),
        FluidBoundaries::no_slip(&g),
        FluidParams::default(),
    )
    .unwrap();
    let e = solver
        .set_viscosity(Some(ViscosityField::uniform(&other, 2.0).unwrap()))
        .unwrap_err();
    assert!(e.to_string().contains("another grid"), "{e}");
    let mut rot = FluidSolver::new(
        g.clone(),
        FluidBoundaries::no_slip(&g),
        FluidParams {
            pressure: PressureUpdate::Rotational,
            ..Default::default()
        },
    )
    .unwrap();
    let e = rot
        .set_viscosity(Some(ViscosityField::uniform(&g, 2.0).unwrap()))
        .unwrap_err();
    assert!(e.to_string().contains("rotational"), "{e}");
    assert!(solver.viscosity().is_none() && rot.viscosity().is_none());
}

/// The semi-implicit contrast scheme (`ContrastScheme::SemiImplicit`): its fixed point is
/// the exact two-layer Couette profile, and in the Stokes regime (viscous number 1000) a
/// viscous or thin ball neither grows nor oscillates: the kinetic energy of a free decay
/// falls every step.
#[test]
fn semi_implicit_contrast_is_exact_at_steady_state_and_stable_in_the_stokes_regime() {
    use cellflow_core::fluid::viscosity::ContrastScheme;
    let (m1, m2) = (0.5, 2.0);
    let (g, field, bc) = layered_couette(m1, m2, [P, B, P], EdgeAverage::Harmonic);
    let params = FluidParams {
        reynolds: 1.0,
        viscous: ViscousScheme::BackwardEuler,
        advection: AdvectionScheme::Stokes,
        ..Default::default()
    };
    let mut solver = FluidSolver::new(g.clone(), bc, params.clone()).unwrap();
    solver.set_contrast_scheme(ContrastScheme::SemiImplicit);
    solver.set_viscosity(Some(field.clone())).unwrap();
    let mut s = FluidState::at_rest(&g);
    solver.prepare(&mut s);
    // Contraction 1 − m_min/m_max = 0.75 a step in the Stokes limit.
    for _ in 0..120 {
        solver.step(&mut s, None, 10.0).unwrap();
    }
    let worst = layered_profile_error(&g, m1, m2, &s.u);
    assert!(
        worst < 1e-9,
        "semi-implicit steady profile off by {worst:.2e}"
    );

    for lambda in [0.1, 10.0] {
        let g = grid(16, [P, B, P]);
        let h = 1.0 / 16.0;
        let m = ViscosityField::from_fn(&g, |x| {
            let r = (x - Vec3::splat(0.5)).length();
            1.0 + (lambda - 1.0) * 0.5 * (1.0 - ((r - 0.25) / h).tanh())
        })
        .unwrap();
        for viscous in [ViscousScheme::BackwardEuler, ViscousScheme::CrankNicolson] {
            let bc = FluidBoundaries::no_slip(&g);
            let mut solver = FluidSolver::new(
                g.clone(),
                bc.clone(),
                FluidParams {
                    viscous,
                    ..params.clone()
                },
            )
            .unwrap();
            solver.set_contrast_scheme(ContrastScheme::SemiImplicit);
            solver.set_viscosity(Some(m.clone())).unwrap();
            let mut s = FluidState::at_rest(&g);
            s.u = random_velocity(&g, &bc, 77);
            solver.prepare(&mut s);
            let dt = 1000.0 * h * h; // viscous number 1000 at Re = 1
            let mut e_prev = Real::INFINITY;
            for n in 0..60 {
                let st = solver.step(&mut s, None, dt).unwrap();
                assert!(
                    st.kinetic_energy <= e_prev * (1.0 + 1e-12),
                    "λ = {lambda} {viscous:?}: energy rose at step {n}: {e_prev:.3e} → {:.3e}",
                    st.kinetic_energy
                );
                e_prev = st.kinetic_energy;
            }
            assert!(e_prev.is_finite());
        }
    }
}

/// A blob of ratio `r` of radius 0.2 at `c` in the unit box (smooth, compact): `m = 1`
/// exactly farther than 0.2 from `c` (periodic images on periodic axes), so the field
/// differs from 1 on a few tiles only.
fn blob_centres(g: &Grid, c: Vec3, r: Real) -> Field<Center> {
    let mut f = Field::<Center>::zeros(g);
    let topo = g.topology();
    f.fill_with(g, |x| {
        let mut d2 = 0.0;
        for a in 0..3 {
            if topo[a] == F {
                continue;
            }
            let mut d = x[a] - c[a];
            if topo[a] == P {
                d -= d.round();
            }
            d2 += d * d;
        }
        let s = (1.0 - d2 / 0.04).max(0.0);
        1.0 + (r - 1.0) * s * s
    });
    fill_ghosts_center(g, &mut f);
    f
}

/// The excess operator `E u = ∇·[(m − 1)(∇u + ∇uᵀ)]` on the excess tiles is the full
/// operator less its uniform part, `A(m) u − A(1) u`, at every unknown face (it is linear
/// in `m`, and exactly zero where `m ≡ 1`), with walls and periodic axes, in 2D and 3D;
/// and the excess tiles are a small part of the grid.
#[test]
fn excess_divergence_is_the_operator_less_its_uniform_part() {
    for topo in [[P, B, P], [B, B, F], [P, P, P], [B, P, B]] {
        let g = grid(32, topo);
        let bc = moving_walls(&g);
        let u = random_velocity(&g, &bc, 5);
        for (c, r) in [
            (Vec3::new(0.5, 0.45, 0.5), 0.3),
            (Vec3::new(0.05, 0.5, 0.9), 5.0),
        ] {
            let m =
                ViscosityField::from_centres(&g, &blob_centres(&g, c, r), EdgeAverage::Harmonic)
                    .unwrap();
            let one = ViscosityField::uniform(&g, 1.0).unwrap();
            let (mut am, mut a1) = (MacVector::zeros(&g), MacVector::zeros(&g));
            stress_divergence(&g, &m, &u, &mut am);
            stress_divergence(&g, &one, &u, &mut a1);
            let mut e = MacVector::zeros(&g);
            m.add_excess_divergence(&g, &u, 2.0, &mut e);
            let scale = am.max_abs();
            let mut worst: Real = 0.0;
            for (e, am, a1) in [
                (e.x.data(), am.x.data(), a1.x.data()),
                (e.y.data(), am.y.data(), a1.y.data()),
                (e.z.data(), am.z.data(), a1.z.data()),
            ] {
                for ((e, am), a1) in e.iter().zip(am).zip(a1) {
                    worst = worst.max((e - 2.0 * (am - a1)).abs());
                }
            }
            assert!(
                worst <= 1e-12 * scale,
                "{topo:?}, ratio {r}: |E u − (A(m) − A(1)) u| = {worst:.2e} of {scale:.2e}"
            );
            let tiles = m.excess_tiles();
            let t = tiles.tiles();
            let share = tiles.iter().count() as Real / (t[0] * t[1] * t[2]) as Real;
            assert!(share < 0.35, "{topo:?}: excess on {share:.2} of the tiles");
        }
    }
}

/// Refreshing the field on the tiles where its centres changed gives the field rebuilt
/// from scratch: the same operator bit for bit, the same range and excess tiles.
#[test]
fn a_refresh_on_changed_tiles_is_a_full_rebuild() {
    use cellflow_core::fluid::tiles::TileMask;
    for topo in [[P, B, P], [B, B, F]] {
        let g = grid(32, topo);
        let bc = moving_walls(&g);
        let u = random_velocity(&g, &bc, 9);
        let (c1, c2) = (Vec3::new(0.5, 0.5, 0.5), Vec3::new(0.58, 0.47, 0.5));
        let mut m =
            ViscosityField::from_centres(&g, &blob_centres(&g, c1, 0.3), EdgeAverage::Harmonic)
                .unwrap();
        // The blobs' supports: centres within 0.2 of c1 or c2, i.e. within 7 cells.
        let mut changed = TileMask::none(&g);
        for c in [c1, c2] {
            let lo = std::array::from_fn(|a| {
                if topo[a] == F {
                    0
                } else {
                    ((c[a] - 0.2) * 32.0).floor() as isize - 1
                }
            });
            let ext = std::array::from_fn(|a| if topo[a] == F { 1 } else { 16 });
            changed.add_box(lo, ext);
        }
        let new = blob_centres(&g, c2, 0.3);
        m.set_centres_in(&g, &new, EdgeAverage::Harmonic, &changed)
            .unwrap();
        let full = ViscosityField::from_centres(&g, &new, EdgeAverage::Harmonic).unwrap();
        let (mut a, mut b) = (MacVector::zeros(&g), MacVector::zeros(&g));
        stress_divergence(&g, &m, &u, &mut a);
        stress_divergence(&g, &full, &u, &mut b);
        assert_eq!(a, b, "{topo:?}: the refreshed operator differs");
        assert_eq!(m.range(), full.range());
        assert_eq!(m.excess_tiles(), full.excess_tiles());
        let (mut ea, mut eb) = (MacVector::zeros(&g), MacVector::zeros(&g));
        m.add_excess_divergence(&g, &u, 1.0, &mut ea);
        full.add_excess_divergence(&g, &u, 1.0, &mut eb);
        assert_eq!(ea, eb);
    }
}
