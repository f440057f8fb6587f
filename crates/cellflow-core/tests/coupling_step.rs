//! The coupled step on a 3D capsule relaxing in a periodic box: energy, volume, momentum,
//! slip; DLM-IE against explicit IB; the literal scheme's added-mass instability.

use cellflow_core::coupling::cell::enclosed_volume;
use cellflow_core::coupling::{
    CellMechanics, CoupledSolver, CouplingError, CouplingParams, CouplingScheme, ScaledMembrane,
};
use cellflow_core::fluid::stepper::FluidState;
use cellflow_core::membrane::{generate, MembraneModel, MembraneParameters};
use cellflow_core::{Real, Vec3};

mod coupling_common;
use coupling_common::{capsule, periodic_box, Setup};

fn aspect(x: &[Vec3]) -> Real {
    let xmax = x.iter().map(|p| p.x.abs()).fold(0.0, Real::max);
    let ymax = x.iter().map(|p| p.y.abs()).fold(0.0, Real::max);
    xmax / ymax
}

struct Trace {
    energy: Vec<Real>,
    aspect: Vec<Real>,
    volume: Vec<Real>,
    momentum: Vec<Vec3>,
    slip: Vec<Real>,
    newton: Vec<usize>,
    evals: Vec<usize>,
}

fn run(s: &mut Setup, dt: Real, steps: usize) -> Result<Trace, CouplingError> {
    let mut t = Trace {
        energy: vec![],
        aspect: vec![],
        volume: vec![],
        momentum: vec![],
        slip: vec![],
        newton: vec![],
        evals: vec![],
    };
    let record = |s: &Setup, t: &mut Trace| {
        t.energy
            .push(s.solver.elastic_energy(&s.state) + s.solver.kinetic_energy(&s.state));
        t.aspect.push(aspect(&s.state.cells[0].x));
        t.volume
            .push(enclosed_volume(&s.triangles, &s.state.cells[0].x));
        t.momentum.push(s.solver.momentum(&s.state));
    };
    record(s, &mut t);
    for _ in 0..steps {
        let st = s.solver.step(&mut s.state, dt)?;
        t.slip.push(st.slip);
        t.newton.push(st.newton_iterations);
        t.evals.push(st.residual_evaluations);
        record(s, &mut t);
    }
    Ok(t)
}

#[test]
fn capsule_relaxes_with_monotone_energy_conserved_volume_and_momentum() {
    let steps = 60;
    let mut aspects = Vec::new();
    for params in [CouplingParams::dlm(), CouplingParams::ib()] {
        let mut s = capsule(params, 32, 1000, 10.0);
        let t = run(&mut s, 0.01, steps).unwrap();
        let e0 = t.energy[0];
        let worst_rise = t
            .energy
            .windows(2)
            .map(|w| (w[1] - w[0]) / e0)
            .fold(Real::NEG_INFINITY, Real::max);
        let v0 = t.volume[0];
        let dv = t
            .volume
            .iter()
            .map(|v| (v / v0 - 1.0).abs())
            .fold(0.0, Real::max);
        let pmax = t.momentum.iter().map(|p| p.length()).fold(0.0, Real::max);
        let mean_evals = t.evals.iter().sum::<usize>() as Real / steps as Real;
        println!(
            "{:?}: E {e0:.5} -> {:.5}, worst rise {worst_rise:.2e}, aspect {:.4} -> {:.4}, |ΔV/V| {dv:.2e}, |P| {pmax:.2e}, Newton {:?}, residual evals/step {mean_evals:.1}",
            params.scheme,
            t.energy[steps],
            t.aspect[0],
            t.aspect[steps],
            &t.newton[..5]
        );
        assert!(
            worst_rise <= 0.0,
            "{:?}: energy rose by {worst_rise:e} E0",
            params.scheme
        );
        assert!(
            t.energy[steps] < 0.6 * e0,
            "{:?}: did not relax",
            params.scheme
        );
        assert!(dv < 1e-3, "{:?}: volume drift {dv:e}", params.scheme);
        // Fluid + membrane momentum: zero initially, conserved to the Newton tolerance.
        assert!(pmax < 1e-6, "{:?}: momentum {pmax:e}", params.scheme);
        if params.scheme == CouplingScheme::DlmIe {
            assert!(
                mean_evals <= 20.0,
                "residual evaluations per step {mean_evals}"
            );
        }
        aspects.push(t.aspect);
    }
    // DLM-IE and IB agree at equal Δt: shape error relative to the initial deformation.
    let shape = aspects[0]
        .iter()
        .zip(&aspects[1])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, Real::max)
        / (aspects[0][0] - 1.0);
    println!("shape error DLM vs IB: {shape:.3e}");
    assert!(shape < 0.02, "DLM vs IB shape error {shape}");
}

#[test]
fn literal_scheme_blows_up_at_the_papers_density_ratio_and_is_stable_at_1_5() {
    // The paper's scheme as printed (lagged multiplier, c = 1): added-mass unstable below
    // ρr ≈ 1.35 whatever Δt (reference/coupling.md §3); the 1-DOF model puts the threshold
    // between 1.18 and 1.5.
    let mut outcome = Vec::new();
    for rho in [1.18, 1.5] {
        let params = CouplingParams {
            density_ratio: rho,
            ..CouplingParams::dlm_paper()
        };
        let mut s = capsule(params, 24, 500, 1.0);
        let r = run(&mut s, 2e-3, 150);
        let summary = match &r {
            Ok(t) => format!(
                "stable: E {:.4} -> {:.4}, slip max {:.2e}",
                t.energy[0],
                t.energy.last().unwrap(),
                t.slip.iter().cloned().fold(0.0, Real::max)
            ),
            Err(e) => format!("failed: {e}"),
        };
        println!("ρr = {rho}: {summary}");
        outcome.push(r.is_ok());
    }
    assert_eq!(outcome, vec![false, true]);
}

/// A sphere of radius 1 pre-tensioned by rest lengths of a sphere of radius `r0`, at rest in
/// a periodic box; returns (measured pressure jump, expected jump Σ(−F·n)/A).
fn laplace(n: usize, params: CouplingParams) -> (Real, Real) {
    let (grid, fluid) = periodic_box(n);
    let h = 4.0 / n as Real;
    // Edge length ≈ h/2 … h.
    let area = 4.0 * std::f64::consts::PI;
    let nv = ((area / (0.433 * (0.7 * h).powi(2))) / 2.0) as usize;
    let mesh = generate::sphere(nv, 1.0).unwrap();
    let reference = generate::sphere(nv, 0.9).unwrap();
    let p = MembraneParameters {
        shear_modulus: 1.0,
        bending_modulus: 0.0,
        local_area_modulus: 0.0,
        global_area_modulus: 0.0,
        volume_modulus: 0.0,
        ..Default::default()
    };
    let model = MembraneModel::new(
        &mesh,
        cellflow_core::membrane::ReferenceState::from_mesh(&reference),
        &p,
    )
    .unwrap();
    let cell = ScaledMembrane::new(model, &mesh, 1.0, 1.0).unwrap();
    let x0 = mesh.vertices().to_vec();
    let cells: Vec<Box<dyn CellMechanics>> = vec![Box::new(cell)];
    let mut solver = CoupledSolver::new(fluid, cells, params).unwrap();
    let mut state = solver
        .initial_state(FluidState::at_rest(&grid), vec![x0])
        .unwrap();
    for _ in 0..20 {
        solver.step(&mut state, 0.01).unwrap();
    }
    let x = &state.cells[0].x;
    let mut f = vec![Vec3::ZERO; x.len()];
    solver.cells()[0].add_forces(x, &mut f);
    let c: Vec3 = x.iter().copied().sum::<Vec3>() / x.len() as Real;
    let expected = -f
        .iter()
        .zip(x)
        .map(|(a, b)| a.dot((*b - c).normalize()))
        .sum::<Real>()
        / cellflow_core::coupling::cell::surface_area(mesh.triangles(), x);
    let vol =
        enclosed_volume(mesh.triangles(), x) / enclosed_volume(mesh.triangles(), mesh.vertices());
    assert!((vol - 1.0).abs() < 1e-4, "volume ratio {vol}");
    let p = &state.fluid.p;
    let (mut pin, mut nin, mut pout, mut nout) = (0.0, 0, 0.0, 0);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let x = grid.position::<cellflow_core::grid::Center>(i, j, k);
                let r = x.length();
                if r < 1.0 - 3.0 * h {
                    pin += p.get(i, j, k);
                    nin += 1;
                } else if r > 1.0 + 3.0 * h && x.abs().max_element() < 1.8 {
                    pout += p.get(i, j, k);
                    nout += 1;
                }
            }
        }
    }
    (pin / nin as Real - pout / nout as Real, expected)
}

#[test]
fn laplace_law_pressure_jump() {
    for params in [CouplingParams::dlm(), CouplingParams::ib()] {
        let mut errors = Vec::new();
        for n in [24, 32, 48] {
            let (jump, expected) = laplace(n, params);
            let ratio = jump / expected;
            println!(
                "{:?} n = {n}: [p] = {jump:.5}, 2T/R = {expected:.5}, ratio {ratio:.4}",
                params.scheme
            );
            assert!(
                (ratio - 1.0).abs() < 0.03,
                "{:?} n = {n}: ratio {ratio}",
                params.scheme
            );
            errors.push((ratio - 1.0).abs());
        }
        assert!(
            errors[2] < errors[0],
            "{:?}: no convergence {errors:?}",
            params.scheme
        );
    }
}

#[test]
fn shape_descriptors_recover_a_rotated_ellipsoid() {
    use cellflow_core::coupling::cell::shape_descriptors;
    let (a, b, c) = (2.0, 1.0, 0.6);
    let mesh = generate::ellipsoid(6000, a, b, c).unwrap();
    let th: Real = 25.0_f64.to_radians();
    let shift = Vec3::new(0.3, -1.2, 4.0);
    let x: Vec<Vec3> = mesh
        .vertices()
        .iter()
        .map(|p| {
            Vec3::new(
                th.cos() * p.x - th.sin() * p.y,
                th.sin() * p.x + th.cos() * p.y,
                p.z,
            ) + shift
        })
        .collect();
    let s = shape_descriptors(mesh.triangles(), &x);
    println!("{s:?}");
    let exact_v = 4.0 / 3.0 * std::f64::consts::PI * a * b * c;
    assert!(
        (s.volume / exact_v - 1.0).abs() < 2e-3,
        "volume {}",
        s.volume
    );
    assert!(
        (s.centroid - shift).length() < 1e-3,
        "centroid {}",
        s.centroid
    );
    for (m, e) in s.semi_axes.iter().zip([a, b, c]) {
        assert!((m / e - 1.0).abs() < 2e-3, "semi-axes {:?}", s.semi_axes);
    }
    assert!(
        (s.inclination - th).abs() < 1e-3,
        "inclination {}",
        s.inclination
    );
    let d = (a - b) / (a + b);
    assert!(
        (s.taylor_deformation - d).abs() < 2e-3,
        "D {}",
        s.taylor_deformation
    );
}

#[test]
fn a_solid_solve_that_does_not_converge_names_cell_vertex_and_history() {
    let params = CouplingParams {
        newton: cellflow_core::coupling::NewtonOptions {
            max_newton: 1,
            ..Default::default()
        },
        ..CouplingParams::dlm()
    };
    let mut s = capsule(params, 24, 500, 10.0);
    let e = s.solver.step(&mut s.state, 0.01).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, CouplingError::Newton { cell: 0, vertex, .. } if vertex < 500),
        "{msg}"
    );
    assert!(
        msg.contains("history") && msg.contains("largest residual at vertex"),
        "{msg}"
    );
}

#[test]
fn kept_stencils_give_the_step_of_a_fresh_solver() {
    // A step reuses the weights located at the last step's Xⁿ⁺¹ when the positions are
    // unchanged: it must give the bits of a solver that locates afresh, and a state moved
    // between steps must be located again.
    for params in [CouplingParams::ib(), CouplingParams::dlm()] {
        let dt = 2e-3;
        let mut a = capsule(params, 16, 162, 1.0);
        for step in 0..4 {
            if step == 2 {
                for p in &mut a.state.cells[0].x {
                    p.x += 0.01;
                }
            }
            let mut fresh = capsule(params, 16, 162, 1.0);
            fresh.state = a.state.clone();
            let sa = a.solver.step(&mut a.state, dt).unwrap();
            let sf = fresh.solver.step(&mut fresh.state, dt).unwrap();
            assert_eq!(a.state, fresh.state, "{:?} step {step}", params.scheme);
            assert_eq!(sa.slip.to_bits(), sf.slip.to_bits());
        }
    }
}
