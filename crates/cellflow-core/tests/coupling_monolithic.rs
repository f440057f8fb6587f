//! The monolithic solid solve (`fluid_response = Full`, `stepper/monolithic.rs`) on a
//! capsule relaxing in a periodic box: the step satisfies its own equations, conserves
//! momentum, dissipates energy, converges to explicit IB at first order in Δt, and stays
//! stable at a Δt where explicit IB blows up; the other schemes refuse it. Its BDF2 membrane
//! step satisfies its own equation and converges at second order.

use cellflow_core::coupling::{
    CouplingParams, CouplingScheme, FluidResponse, MembraneStep, Stencils,
};
use cellflow_core::field::Field;
use cellflow_core::ops::stencil::divergence;
use cellflow_core::{Real, Vec3};

mod coupling_common;
use coupling_common::{capsule, Setup};

/// DLM with the full fluid response and a massless membrane (the equations of explicit IB,
/// backward Euler in the membrane force).
fn full() -> CouplingParams {
    CouplingParams {
        fluid_response: FluidResponse::Full,
        density_ratio: 1.0,
        ..CouplingParams::dlm()
    }
}

/// The same with the second-order membrane step.
fn full_bdf2() -> CouplingParams {
    CouplingParams {
        membrane_step: MembraneStep::Bdf2,
        ..full()
    }
}

/// The least-squares slope of `ln y` against `ln x` (an observed order of convergence).
fn log_slope(x: &[Real], y: &[Real]) -> Real {
    let n = x.len() as Real;
    let lx: Vec<Real> = x.iter().map(|d| d.ln()).collect();
    let ly: Vec<Real> = y.iter().map(|d| d.ln()).collect();
    let (mx, my) = (lx.iter().sum::<Real>() / n, ly.iter().sum::<Real>() / n);
    lx.iter()
        .zip(&ly)
        .map(|(x, y)| (x - mx) * (y - my))
        .sum::<Real>()
        / lx.iter().map(|x| (x - mx) * (x - mx)).sum::<Real>()
}

fn max_dist(a: &[Vec3], b: &[Vec3]) -> Real {
    a.iter()
        .zip(b)
        .map(|(p, q)| (*p - *q).length())
        .fold(0.0, Real::max)
}

#[test]
fn monolithic_step_moves_the_membrane_with_the_divergence_free_velocity_it_produces() {
    let mut s: Setup = capsule(full(), 16, 162, 10.0);
    let grid = s.solver.fluid().grid().clone();
    let h = s.solver.h();
    let dt = 0.01;
    let p0 = s.solver.momentum(&s.state);
    let e0 = s.solver.elastic_energy(&s.state) + s.solver.kinetic_energy(&s.state);
    let mut e_prev = e0;
    for step in 0..10 {
        let xn = s.state.cells[0].x.clone();
        let st = s.solver.step(&mut s.state, dt).unwrap();
        assert!(st.newton_iterations <= 10, "step {step}: {st:?}");
        // Xⁿ⁺¹ = Xⁿ + Δt I(X̃) uⁿ⁺¹, X̃ = (Xⁿ + Xⁿ⁺¹)/2, to the Newton tolerance (1e-7 h).
        let mid: Vec<Vec3> = xn
            .iter()
            .zip(&s.state.cells[0].x)
            .map(|(a, b)| 0.5 * (*a + *b))
            .collect();
        let mut stn = Stencils::new();
        s.solver.transfer().locate(&mid, &mut stn).unwrap();
        let mut iu = vec![Vec3::ZERO; xn.len()];
        s.solver
            .transfer()
            .interpolate(&stn, &s.state.fluid.u, &mut iu);
        let moved: Vec<Vec3> = xn.iter().zip(&iu).map(|(x, u)| *x + dt * *u).collect();
        let kin = max_dist(&moved, &s.state.cells[0].x) / h;
        assert!(kin < 1e-6, "step {step}: kinematic residual {kin:e} h");
        // uⁿ⁺¹ is a projected field.
        let mut div = Field::zeros(&grid);
        divergence(&grid, &s.state.fluid.u, &mut div);
        let umax = s.state.fluid.u.max_abs();
        assert!(
            div.max_abs() * h < 1e-9 * umax.max(1e-30),
            "step {step}: divergence {:e}, |u| {umax:e}",
            div.max_abs()
        );
        // Momentum: the impulse Δt ΣΛ = Δt ΣF = 0 (massless membrane, periodic box).
        let p = s.solver.momentum(&s.state);
        assert!((p - p0).length() < 1e-10, "step {step}: momentum {p:?}");
        // Backward Euler in the force: the relaxation dissipates.
        let e = s.solver.elastic_energy(&s.state) + s.solver.kinetic_energy(&s.state);
        assert!(
            e <= e_prev * (1.0 + 1e-9),
            "step {step}: energy {e} > {e_prev}"
        );
        e_prev = e;
    }
    assert!(
        e_prev < 0.95 * e0,
        "the capsule did not relax: {e0} → {e_prev}"
    );
}

/// Same equations, explicit vs backward-Euler force: the positions after t = 0.2 differ by
/// O(Δt). Fitted over Δt = 0.02, 0.01, 0.005, 0.0025: order 1 ± 0.25.
#[test]
fn monolithic_converges_to_explicit_ib_at_first_order_in_dt() {
    let t_end = 0.2;
    let mut diffs = Vec::new();
    let dts = [0.02, 0.01, 0.005, 0.0025];
    for &dt in &dts {
        let steps = (t_end / dt as Real).round() as usize;
        let mut a = capsule(full(), 16, 162, 10.0);
        let mut b = capsule(CouplingParams::ib(), 16, 162, 10.0);
        for _ in 0..steps {
            a.solver.step(&mut a.state, dt).unwrap();
            b.solver.step(&mut b.state, dt).unwrap();
        }
        diffs.push(max_dist(&a.state.cells[0].x, &b.state.cells[0].x));
    }
    let slope = log_slope(&dts, &diffs);
    assert!(
        (slope - 1.0).abs() < 0.25,
        "order {slope}, differences {diffs:?}"
    );
}

/// A stiff capsule (k_s = 4000, Δt = 0.02) where explicit IB blows up within 15 steps (or
/// is refused by the displacement check or a non-finite force): the monolithic step
/// relaxes it with monotone energy.
#[test]
fn monolithic_is_stable_where_explicit_ib_blows_up() {
    let ks = 4000.0;
    let dt = 0.02;
    let steps = 15;
    let mut ib = capsule(CouplingParams::ib(), 16, 162, ks);
    let e0 = ib.solver.elastic_energy(&ib.state);
    let mut ib_failed = false;
    for _ in 0..steps {
        match ib.solver.step(&mut ib.state, dt) {
            Ok(_) => {
                let e = ib.solver.elastic_energy(&ib.state);
                if !(e.is_finite() && e < 10.0 * e0) {
                    ib_failed = true;
                    break;
                }
            }
            Err(_) => {
                ib_failed = true;
                break;
            }
        }
    }
    assert!(ib_failed, "explicit IB was expected to be unstable here");
    let mut m = capsule(full(), 16, 162, ks);
    let mut e_prev = m.solver.elastic_energy(&m.state) + m.solver.kinetic_energy(&m.state);
    for step in 0..steps {
        m.solver.step(&mut m.state, dt).unwrap();
        let e = m.solver.elastic_energy(&m.state) + m.solver.kinetic_energy(&m.state);
        assert!(
            e <= e_prev * (1.0 + 1e-9),
            "step {step}: energy {e} > {e_prev}"
        );
        e_prev = e;
    }
    assert!(e_prev < 0.8 * e0, "not relaxed: {e0} → {e_prev}");
}

#[test]
fn full_fluid_response_is_refused_by_the_schemes_without_a_solid_solve() {
    for scheme in [CouplingScheme::Ib, CouplingScheme::DlmPaper] {
        let params = CouplingParams {
            scheme,
            fluid_response: FluidResponse::Full,
            density_ratio: 1.5,
            ..CouplingParams::dlm()
        };
        let (_, fluid) = coupling_common::periodic_box(8);
        let e = cellflow_core::coupling::CoupledSolver::new(fluid, vec![], params).unwrap_err();
        assert!(e.to_string().contains("coupling.fluid_response"), "{e}");
    }
}

/// BDF2 (`membrane_step = Bdf2`): the first step, from rest, is backward Euler with the
/// kernel at its end, `X¹ = X⁰ + Δt I(X¹)u¹`; every later one, on a variable step
/// `ω = Δt/Δtⁿ⁻¹`, `Xⁿ⁺¹ − Xⁿ − ω²/(1 + 2ω)(Xⁿ − Xⁿ⁻¹) = (1 + ω)/(1 + 2ω) Δt I(Xⁿ⁺¹)uⁿ⁺¹`
/// (⅓ and ⅔ at a constant step), to the Newton tolerance (1e-7 h), with the momentum kept.
#[test]
fn bdf2_step_satisfies_its_own_equation() {
    let mut s: Setup = capsule(full_bdf2(), 16, 162, 10.0);
    let h = s.solver.h();
    let p0 = s.solver.momentum(&s.state);
    let dts = [0.01, 0.01, 0.005, 0.005, 0.01, 0.01];
    for (step, &dt) in dts.iter().enumerate() {
        let (xn, xp) = (s.state.cells[0].x.clone(), s.state.cells[0].x_prev.clone());
        s.solver.step(&mut s.state, dt).unwrap();
        let x = s.state.cells[0].x.clone();
        let mut stn = Stencils::new();
        s.solver.transfer().locate(&x, &mut stn).unwrap();
        let mut iu = vec![Vec3::ZERO; x.len()];
        s.solver
            .transfer()
            .interpolate(&stn, &s.state.fluid.u, &mut iu);
        let (a, b) = if step == 0 {
            (0.0, 1.0)
        } else {
            let w: Real = dt / dts[step - 1];
            (w * w / (1.0 + 2.0 * w), (1.0 + w) / (1.0 + 2.0 * w))
        };
        let moved: Vec<Vec3> = (0..x.len())
            .map(|k| xn[k] + a * (xn[k] - xp[k]) + b * dt * iu[k])
            .collect();
        let kin = max_dist(&moved, &x) / h;
        assert!(kin < 1e-6, "step {step}: kinematic residual {kin:e} h");
        let p = s.solver.momentum(&s.state);
        assert!((p - p0).length() < 1e-10, "step {step}: momentum {p:?}");
    }
}

/// The order in Δt of `params`' capsule relaxation in the Stokes regime (Re = 1e-3, µ = 1000,
/// Stokes advection, backward-Euler viscosity: the box's diffusion time L²/ν = 0.016 is far
/// below the capsule's relaxation time µa/k_s = 0.1, k_s = 1e4), to t = 0.2 at
/// Δt = 0.02, 0.01, 0.005 against Δt = 0.00125: the fitted slope and the errors.
fn stokes_relaxation_order(params: CouplingParams) -> (Real, Vec<Real>) {
    use cellflow_core::fluid::stepper::{AdvectionScheme, FluidParams, ViscousScheme};
    let t_end = 0.2;
    let run = |dt: Real| {
        let fp = FluidParams {
            reynolds: 1e-3,
            advection: AdvectionScheme::Stokes,
            viscous: ViscousScheme::BackwardEuler,
            ..Default::default()
        };
        let steps = (t_end / dt).round() as usize;
        let mut a = coupling_common::capsule_in(
            params,
            coupling_common::periodic_box_with(16, fp),
            162,
            1e4,
        );
        for _ in 0..steps {
            a.solver.step(&mut a.state, dt).unwrap();
        }
        a.state.cells[0].x.clone()
    };
    let reference = run(0.00125);
    let dts = [0.02, 0.01, 0.005];
    let errors: Vec<Real> = dts
        .iter()
        .map(|&dt| max_dist(&run(dt), &reference))
        .collect();
    (log_slope(&dts, &errors), errors)
}

/// BDF2 converges at second order in Δt where the fluid is slaved to the membrane (the
/// Stokes regime of the paper's flow cases), backward Euler at first order on the same runs.
#[test]
fn bdf2_converges_at_second_order_in_dt_in_the_stokes_regime() {
    let (bdf2, e2) = stokes_relaxation_order(full_bdf2());
    let (be, e1) = stokes_relaxation_order(full());
    eprintln!("BDF2 order {bdf2:.3} ({e2:?}), backward Euler {be:.3} ({e1:?})");
    assert!(bdf2 >= 1.7, "BDF2 order {bdf2}, errors {e2:?}");
    assert!(
        (be - 1.0).abs() < 0.3,
        "backward-Euler order {be}, errors {e1:?}"
    );
}

/// BDF2 without the full fluid response is refused, naming the key.
#[test]
fn bdf2_needs_the_full_fluid_response() {
    let p = CouplingParams {
        membrane_step: MembraneStep::Bdf2,
        ..CouplingParams::dlm()
    };
    let (_, fluid) = coupling_common::periodic_box(8);
    let e = cellflow_core::coupling::CoupledSolver::new(fluid, vec![], p).unwrap_err();
    assert!(e.to_string().contains("coupling.membrane_step"), "{e}");
}
