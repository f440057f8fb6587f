//! Cost of one coupled step of the paper's tank-treading case (`cellflow bench tank-treading`).
//!
//! The shipped `cases/tank-treading.toml` at the paper's resolution (80³ cells, h = 0.25 µm,
//! one 1000-vertex RBC), explicit IB, with each bending model (`julicher`, `level-set`,
//! `off`), and with Jülicher's at the experiments' viscosity ratio (10 cP cytoplasm in the
//! 35 cP medium, λ = 0.29: the interior-viscosity field and the variable-viscosity stage, by
//! GMRES and semi-implicitly). After 3 warm-up steps, `reps` steps are timed: the whole step, its fluid part, and
//! the rest (membrane forces + spreading + interpolation and the vertex update); the membrane
//! forces alone are timed separately on the same positions (`reps` evaluations), so the rest
//! splits into forces and transfer. Bending cost = forces − forces with bending off.

use std::time::Instant;

use cellflow_core::Vec3;
use cellflow_io::config::parse_case_in;
use cellflow_io::solver::{build_coupled_solver, initial_coupled_state};

use crate::report::Table;

const CASE: &str = include_str!("../../../cases/tank-treading.toml");

/// Times the step for each bending model.
pub fn bench_tank_treading(reps: usize) -> Result<Table, String> {
    let reps = reps.max(1);
    let mut rows = Vec::new();
    for (label, bending, interior, membrane_viscosity) in [
        ("julicher", "julicher", None, false),
        ("level-set", "level-set", None, false),
        ("off", "off", None, false),
        (
            "julicher, λ = 0.29, gmres",
            "julicher",
            Some(("10 cP", "gmres")),
            false,
        ),
        (
            "julicher, λ = 0.29, semi-implicit",
            "julicher",
            Some(("10 cP", "semi-implicit")),
            false,
        ),
        (
            "julicher, λ = 0.29, semi-implicit, η_s = 0.96e-7 N·s/m",
            "julicher",
            Some(("10 cP", "semi-implicit")),
            true,
        ),
    ] {
        let mut overrides = vec![
            "domain.cells=[80, 80, 80]".to_string(),
            "cells.0.vertices=1000".to_string(),
            "time.dt=\"5e-5 s\"".to_string(),
            format!("cells.0.membrane.bending=\"{bending}\""),
        ];
        if let Some((mu, scheme)) = interior {
            overrides.push(format!("cells.0.interior_viscosity=\"{mu}\""));
            overrides.push(format!("fluid.contrast=\"{scheme}\""));
        }
        if membrane_viscosity {
            overrides.push("cells.0.membrane.shear_viscosity=\"0.96e-7 N*s/m\"".to_string());
        }
        let rc = parse_case_in(CASE, "cases/tank-treading.toml", &overrides, None)
            .map_err(|e| e.to_string())?;
        let mut solver = build_coupled_solver(&rc)?;
        let mut state = initial_coupled_state(&rc, &solver)?;
        for _ in 0..3 {
            solver.step(&mut state, rc.dt).map_err(|e| e.to_string())?;
        }
        let (mut fluid, mut rest) = (0.0, 0.0);
        let t0 = Instant::now();
        for _ in 0..reps {
            let st = solver.step(&mut state, rc.dt).map_err(|e| e.to_string())?;
            fluid += st.seconds[0];
            rest += st.seconds[1] + st.seconds[2];
        }
        let step = t0.elapsed().as_secs_f64() / reps as f64;
        let x = state.cells[0].x.clone();
        let mut f = vec![Vec3::ZERO; x.len()];
        let t1 = Instant::now();
        for _ in 0..reps {
            f.iter_mut().for_each(|v| *v = Vec3::ZERO);
            solver.cells()[0].add_forces(&x, &mut f);
        }
        let forces = t1.elapsed().as_secs_f64() / reps as f64;
        let (fluid, rest) = (fluid / reps as f64, rest / reps as f64);
        rows.push(vec![
            label.to_string(),
            format!("{:.1}", 1e3 * step),
            format!("{:.1}", 1e3 * fluid),
            format!("{:.2}", 1e3 * forces),
            format!("{:.2}", 1e3 * (rest - forces).max(0.0)),
        ]);
    }
    let off: f64 = rows
        .iter()
        .find(|r| r[0] == "off")
        .and_then(|r| r[3].parse().ok())
        .unwrap_or(0.0);
    for r in rows.iter_mut() {
        let f: f64 = r[3].parse().unwrap_or(0.0);
        r.push(format!("{:.2}", (f - off).max(0.0)));
    }
    Ok(Table {
        title: format!(
            "Tank-treading step, 80³, one 1000-vertex RBC, explicit IB, {} threads (mean of {reps} steps)",
            rayon::current_num_threads()
        ),
        header: vec![
            "bending (interior)".into(),
            "step ms".into(),
            "fluid ms".into(),
            "membrane forces ms".into(),
            "spread + interpolate + move ms".into(),
            "of which bending ms".into(),
        ],
        rows,
    })
}
