//! The measured time-step bound (`coupling::stability::probe`) against what a run does:
//! a stiff capsule (k_s = 300 and 3000, Re = 1, 16³ grid in a periodic 4³ box, 162
//! vertices) relaxing from a slightly prolate, noisy shape under explicit IB, on a √2
//! ladder of time steps spanning the bound. Where the probe says stable, 400 steps run;
//! where it says unstable, the run fails within 400 steps (or its vertex speed grows 100×).
//! At k_s = 3000 the amplification near the bound follows the overdamped membrane mode,
//! `1 − μ_min ∝ Δt`.
//! The marginal regime, where the probe's amplification crosses −1 before anything fails
//! within its steps, is exercised on the shipped platelet case by `cellflow check`
//! (crates/cellflow-cli/tests/cli_check.rs).

use cellflow_core::coupling::stability::{probe, ProbeOptions};
use cellflow_core::coupling::{
    CellMechanics, CoupledSolver, CoupledState, CouplingParams, ScaledMembrane,
};
use cellflow_core::fluid::bc::FluidBoundaries;
use cellflow_core::fluid::stepper::{FluidParams, FluidSolver, FluidState};
use cellflow_core::grid::{Grid, Topology};
use cellflow_core::membrane::{generate, MembraneModel, MembraneParameters};
use cellflow_core::Vec3;

fn setup(ks: f64) -> (CoupledSolver, CoupledState) {
    let grid = Grid::new([16; 3], [4.0; 3], [-2.0; 3], [Topology::Periodic; 3]).unwrap();
    let fluid = FluidSolver::new(
        grid.clone(),
        FluidBoundaries::no_slip(&grid),
        FluidParams {
            reynolds: 1.0,
            ..Default::default()
        },
    )
    .unwrap();
    let mesh = generate::sphere(162, 1.0).unwrap();
    let p = MembraneParameters {
        shear_modulus: ks,
        bending_modulus: 0.02 * ks,
        local_area_modulus: 0.0,
        global_area_modulus: 10.0 * ks,
        volume_modulus: 100.0 * ks,
        ..Default::default()
    };
    let model = MembraneModel::from_mesh(&mesh, &p).unwrap();
    let cell = ScaledMembrane::new(model, &mesh, 1.0, 1.0).unwrap();
    let cells: Vec<Box<dyn CellMechanics>> = vec![Box::new(cell)];
    let solver = CoupledSolver::new(fluid, cells, CouplingParams::ib()).unwrap();
    // Volume-preserving prolate start (1.05, 1/√1.05, 1/√1.05) with a seeded vertex noise
    // of 1e-3 h that seeds every mode of the run well above round-off.
    let k: f64 = 1.05;
    let mut seed = 12345u64;
    let mut noise = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.5e-4
    };
    let x: Vec<Vec3> = mesh
        .vertices()
        .iter()
        .map(|p| {
            Vec3::new(
                p.x * k + noise(),
                p.y / k.sqrt() + noise(),
                p.z / k.sqrt() + noise(),
            )
        })
        .collect();
    let state = solver
        .initial_state(FluidState::at_rest(&grid), vec![x])
        .unwrap();
    (solver, state)
}

/// Runs `steps` steps; `Err` with the step if one fails or the largest vertex velocity
/// exceeds 100 × its value after step 5 (a blow-up the displacement guard has not caught yet).
fn run(
    solver: &mut CoupledSolver,
    state: &CoupledState,
    dt: f64,
    steps: usize,
) -> Result<(), String> {
    let mut s = state.clone();
    let mut v5 = f64::INFINITY;
    for n in 1..=steps {
        solver
            .step(&mut s, dt)
            .map_err(|e| format!("step {n}: {e}"))?;
        let c = &s.cells[0];
        let v =
            c.x.iter()
                .zip(&c.x_prev)
                .map(|(a, b)| (*a - *b).length() / dt)
                .fold(0.0, f64::max);
        if n == 5 {
            v5 = v.max(1e-12);
        }
        if n > 5 && v > 100.0 * v5 {
            return Err(format!("step {n}: vertex speed {v:.3e} > 100 x {v5:.3e}"));
        }
    }
    Ok(())
}

#[test]
fn probe_verdict_matches_the_run_on_a_time_step_ladder() {
    let mut table = String::new();
    let mut disagree = vec![];
    let mut spans = vec![];
    for ks in [300.0, 3000.0] {
        let (mut solver, state) = setup(ks);
        let mut verdicts = vec![];
        let mut amplifications = vec![];
        for k in 0..8 {
            let dt = 0.032 / 2f64.powf(k as f64 / 2.0);
            let p = probe(&mut solver, &state, dt, &ProbeOptions::default());
            let r = run(&mut solver, &state, dt, 400);
            table += &format!(
                "k_s = {ks:>5}, dt = {dt:.4e}: probe mu_min = {:>8.4} ({}), run: {}\n",
                p.amplification,
                if p.is_stable() { "stable" } else { "unstable" },
                match &r {
                    Ok(()) => "400 steps".to_string(),
                    Err(e) => e.clone(),
                }
            );
            if p.is_stable() != r.is_ok() {
                disagree.push((ks, dt));
            }
            verdicts.push(p.is_stable());
            amplifications.push((dt, p.amplification));
        }
        if ks == 3000.0 {
            // The measured amplification itself: an overdamped membrane mode has
            // μ = 1 − Δt λ, so 1 − μ_min scales with Δt on the first two stable rungs
            // (a probe reporting a constant, or a fluid mode, fails this).
            let s: Vec<(f64, f64)> = amplifications
                .iter()
                .zip(&verdicts)
                .filter(|(_, v)| **v)
                .map(|(a, _)| *a)
                .take(2)
                .collect();
            let ratio = (1.0 - s[0].1) / (1.0 - s[1].1);
            let expect = s[0].0 / s[1].0;
            assert!(
                (ratio / expect - 1.0).abs() < 0.05 && s[0].1 < -0.3,
                "1 − μ_min ratio {ratio:.4} against the Δt ratio {expect:.4}:\n{table}"
            );
        }
        // The ladder spans the bound: unstable at its top, stable at its bottom.
        spans.push(!verdicts[0] && verdicts[verdicts.len() - 1]);
    }
    println!("{table}");
    assert!(
        disagree.is_empty(),
        "probe and run disagree at {disagree:?}:\n{table}"
    );
    assert!(
        spans.iter().all(|s| *s),
        "a ladder does not span the bound:\n{table}"
    );
}
