//! Cost of one coupled step with a rigid cell (`cellflow bench rigid`).
//!
//! The rigid platelet of `cases/platelet-rigid.toml` at 40³ and 64³ (mesh edge ≈ 0.7 h,
//! constraint points at the case's spacing), Δt at CFL 0.32, as shipped (the lagged
//! correction) and with the GMRES solve (and Crank–Nicolson viscosity, the case before the
//! lagged correction): after 3 warm-up steps (the first
//! builds the dense preconditioner), `reps` steps are timed: the whole step, its fluid part,
//! the rigid-body constraint (GMRES iterations × one linear fluid solve, plus the final
//! correction) and the GMRES iteration count and linear fluid solves; and, alternating with
//! them, `reps` steps of the fluid alone (from the same fluid state). The target is a step ≤ 1.2 × the fluid step.

use std::time::Instant;

use cellflow_core::fluid::FluidSolver;
use cellflow_io::config::parse_case_in;
use cellflow_io::solver::{build_coupled_solver, initial_coupled_state};

use crate::report::Table;
use crate::rigid::{vertices_for, Body};

const CASE: &str = include_str!("../../../cases/platelet-rigid.toml");

/// Times the rigid step at 40³ and 64³.
pub fn bench_rigid(reps: usize) -> Result<Table, String> {
    let reps = reps.max(1);
    let mut rows = Vec::new();
    // The case as shipped (lagged correction, backward-Euler viscosity), and the GMRES
    // solve with Crank–Nicolson viscosity (the case before the lagged correction).
    let variants: [(&str, &[&str]); 2] = [
        ("lagged", &[]),
        (
            "solve",
            &[
                "coupling.rigid_correction=\"solve\"",
                "fluid.viscous=\"crank-nicolson\"",
            ],
        ),
    ];
    for (n, (correction, extra)) in [40usize, 64]
        .into_iter()
        .flat_map(|n| variants.map(|v| (n, v)))
    {
        let h = 10.0 / n as f64;
        let dt = 0.32 * h * 1e-6 / 1e-2;
        let mut overrides = vec![
            format!("domain.cells=[{n}, {n}, {n}]"),
            format!("cells.0.vertices={}", vertices_for(Body::Oblate(0.47), n)),
            format!("time.dt=\"{dt} s\""),
        ];
        overrides.extend(extra.iter().map(|s| s.to_string()));
        let rc = parse_case_in(CASE, "cases/platelet-rigid.toml", &overrides, None)
            .map_err(|e| e.to_string())?;
        let mut solver = build_coupled_solver(&rc)?;
        let mut state = initial_coupled_state(&rc, &solver)?;
        for _ in 0..3 {
            solver.step(&mut state, rc.dt).map_err(|e| e.to_string())?;
        }
        let mut fs = FluidSolver::new(rc.grid.clone(), rc.boundaries.clone(), rc.params.clone())
            .map_err(|e| e.to_string())?;
        let mut alone = state.fluid.clone();
        // A coupled step and a fluid-alone step in turn, so that both see the machine in the
        // same state (its speed drifts by tens of per cent over a minute here).
        let (mut fluid, mut rigid, mut iters, mut solves) = (0.0, 0.0, 0usize, 0usize);
        let (mut step, mut fluid_alone) = (0.0, 0.0);
        for _ in 0..reps {
            let t0 = Instant::now();
            let st = solver.step(&mut state, rc.dt).map_err(|e| e.to_string())?;
            step += t0.elapsed().as_secs_f64();
            fluid += st.seconds[0];
            rigid += st.rigid_seconds;
            iters += st.rigid_iterations;
            solves += st.rigid_fluid_solves;
            let t1 = Instant::now();
            fs.step(&mut alone, None, rc.dt)
                .map_err(|e| e.to_string())?;
            fluid_alone += t1.elapsed().as_secs_f64();
        }
        let (step, fluid_alone) = (step / reps as f64, fluid_alone / reps as f64);
        let r = reps as f64;
        rows.push(vec![
            format!("{n}³"),
            correction.to_string(),
            solver.cells()[0].vertex_count().to_string(),
            format!("{:.1}", 1e3 * step),
            format!("{:.1}", 1e3 * fluid / r),
            format!("{:.1}", 1e3 * rigid / r),
            format!("{:.1}", iters as f64 / r),
            format!("{:.1}", solves as f64 / r),
            format!("{:.1}", 1e3 * fluid_alone),
            format!("{:.2}", step / fluid_alone),
        ]);
    }
    Ok(Table {
        title: format!(
            "Rigid platelet step (cases/platelet-rigid.toml), {} threads (mean of {reps} steps)",
            rayon::current_num_threads()
        ),
        header: [
            "grid",
            "correction",
            "vertices",
            "step ms",
            "fluid ms",
            "rigid constraint ms",
            "GMRES iterations",
            "linear fluid solves",
            "fluid alone ms",
            "step / fluid alone",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    })
}
