//! Cost of the cell part of a coupled step with many red blood cells
//! (`cellflow bench many-cells`).
//!
//! The shipped `cases/many-cells.toml` (explicit IB, contact on, RBCs packed by compression,
//! `packing.method = "compress"`) on an `n³` grid in a cubic box of side `L` (walls in y), for
//! each requested cell count; the packing time is reported on its own. After
//! 2 warm-up steps, `reps` coupled steps are timed (whole step and its fluid part); then, on
//! the same positions, one untimed and then `reps` timed evaluations of each piece of the
//! cell part (the untimed one first touches the output buffers, as the step's persistent
//! buffers are), exactly as the step calls them: membrane forces of every cell, the contact
//! repulsion, locate + spread of the nodal forces (all cells in one slab-coloured parallel
//! pass), and locate + interpolation of the velocity. Cost per vertex-step is the sum of the
//! four over the total vertex count.

use std::time::Instant;

use rayon::prelude::*;

use cellflow_core::coupling::Stencils;
use cellflow_core::field::MacVector;
use cellflow_core::Vec3;
use cellflow_io::config::parse_case_in;
use cellflow_io::solver::{build_coupled_solver, initial_coupled_state};

use crate::report::Table;

const CASE: &str = include_str!("../../../cases/many-cells.toml");

/// One configuration to time: cell count and box side in µm.
#[derive(Debug, Clone, Copy)]
pub struct ManyCellsRun {
    /// RBCs packed.
    pub cells: usize,
    /// Box side (µm).
    pub side_um: f64,
}

/// Times the cell part and the full IB step on an `n³` grid for each run (`vertices` per
/// RBC, interior viscosity ratio `ratio`: with `ratio ≠ 1` the step includes the cells'
/// viscosity field and the contrast stage, `fluid.contrast`'s default).
///
/// Errors: a set-up the case file refuses (e.g. a non-positive ratio), a failed step.
pub fn bench_many_cells(
    runs: &[ManyCellsRun],
    n: usize,
    vertices: usize,
    ratio: f64,
    reps: usize,
) -> Result<Table, String> {
    let reps = reps.max(1);
    let mut rows = Vec::new();
    for run in runs {
        let l = run.side_um;
        let mut overrides = vec![
            format!("domain.cells=[{n}, {n}, {n}]"),
            format!("domain.length=[\"{l} um\", \"{l} um\", \"{l} um\"]"),
            format!(
                "domain.origin=[\"{} um\", \"{} um\", \"{} um\"]",
                -0.5 * l,
                -0.5 * l,
                -0.5 * l
            ),
            format!("packing.count={}", run.cells),
            format!("packing.vertices={vertices}"),
            "packing.attempts=20000".to_string(),
            "packing.method=\"compress\"".to_string(),
        ];
        if ratio != 1.0 {
            overrides.push(format!("packing.viscosity_ratio={ratio}"));
        }
        let rc = parse_case_in(CASE, "cases/many-cells.toml", &overrides, None)
            .map_err(|e| e.to_string())?;
        let pack_s = rc.packing.as_ref().map(|p| p.seconds).unwrap_or(0.0);
        let fraction = rc
            .packing
            .as_ref()
            .map(|p| p.achieved_fraction)
            .unwrap_or(0.0);
        let mut solver = build_coupled_solver(&rc)?;
        let mut state = initial_coupled_state(&rc, &solver)?;
        for _ in 0..2 {
            solver.step(&mut state, rc.dt).map_err(|e| e.to_string())?;
        }
        let mut fluid = 0.0;
        let mut pairs = 0;
        let t0 = Instant::now();
        for _ in 0..reps {
            let st = solver.step(&mut state, rc.dt).map_err(|e| e.to_string())?;
            fluid += st.seconds[0];
            pairs = st.contact.pairs;
        }
        let step = t0.elapsed().as_secs_f64() / reps as f64;
        let fluid = fluid / reps as f64;
        // The pieces, on the current positions.
        let nv: usize = state.cells.iter().map(|c| c.x.len()).sum();
        let mut forces: Vec<Vec<Vec3>> = state
            .cells
            .iter()
            .map(|c| vec![Vec3::ZERO; c.x.len()])
            .collect();
        let mechs = solver.cells();
        // One untimed evaluation first (first touch of the output buffers).
        let mut t = Instant::now();
        for r in 0..=reps {
            if r == 1 {
                t = Instant::now();
            }
            forces
                .par_iter_mut()
                .zip(state.cells.par_iter())
                .zip(mechs.par_iter())
                .for_each(|((f, cs), m)| {
                    f.iter_mut().for_each(|v| *v = Vec3::ZERO);
                    m.add_forces(&cs.x, f);
                });
        }
        let t_forces = t.elapsed().as_secs_f64() / reps as f64;
        let mut contact = solver
            .contact()
            .cloned()
            .ok_or("the case has no [contact] section")?;
        // One untimed evaluation first (first touch of the output buffers).
        let mut t = Instant::now();
        for r in 0..=reps {
            if r == 1 {
                t = Instant::now();
            }
            contact.evaluate(state.cells.iter().map(|c| c.x.as_slice()));
        }
        let t_contact = t.elapsed().as_secs_f64() / reps as f64;
        let transfer = solver.transfer();
        let mut stencils: Vec<Stencils> = state.cells.iter().map(|_| Stencils::default()).collect();
        let mut out = MacVector::zeros(solver.fluid().grid());
        let locate_all = |st: &mut Vec<Stencils>| -> Result<(), String> {
            st.par_iter_mut()
                .zip(state.cells.par_iter())
                .try_for_each(|(s, cs)| transfer.locate(&cs.x, s).map_err(|e| e.to_string()))
        };
        // One untimed evaluation first (first touch of the output buffers).
        let mut t = Instant::now();
        for r in 0..=reps {
            if r == 1 {
                t = Instant::now();
            }
            locate_all(&mut stencils)?;
        }
        let t_locate = t.elapsed().as_secs_f64() / reps as f64;
        // One untimed evaluation first (first touch of the output buffers).
        let mut t = Instant::now();
        for r in 0..=reps {
            if r == 1 {
                t = Instant::now();
            }
            transfer.spread_sets(
                stencils.len(),
                |c| (&stencils[c], forces[c].as_slice()),
                &mut out,
            );
        }
        let t_spread = t.elapsed().as_secs_f64() / reps as f64;
        let u = &state.fluid.u;
        // One untimed evaluation first (first touch of the output buffers).
        let mut t = Instant::now();
        for r in 0..=reps {
            if r == 1 {
                t = Instant::now();
            }
            forces
                .par_iter_mut()
                .zip(stencils.par_iter())
                .for_each(|(f, st)| transfer.interpolate(st, u, f));
        }
        let t_interp = t.elapsed().as_secs_f64() / reps as f64;
        // One step locates twice (Xⁿ for spreading and interpolation, Xⁿ⁺¹ for the slip).
        let cell_part = t_forces + t_contact + t_locate + t_spread + t_interp;
        rows.push(vec![
            run.cells.to_string(),
            nv.to_string(),
            format!("{l}"),
            format!("{fraction:.3}"),
            format!("{pack_s:.1}"),
            pairs.to_string(),
            format!("{:.2}", 1e3 * t_forces),
            format!("{:.2}", 1e3 * t_contact),
            format!("{:.2}", 1e3 * t_locate),
            format!("{:.2}", 1e3 * t_spread),
            format!("{:.2}", 1e3 * t_interp),
            format!("{:.2}", 1e3 * cell_part),
            format!("{:.3}", 1e6 * cell_part / nv as f64),
            format!("{:.1}", 1e3 * step),
            format!("{:.1}", 1e3 * fluid),
        ]);
    }
    Ok(Table {
        title: format!(
            "Many RBCs, {n}³ grid, {vertices} vertices per cell, interior viscosity ratio {ratio}, explicit IB with contact, {} threads (mean of {reps})",
            rayon::current_num_threads()
        ),
        header: vec![
            "cells".into(),
            "vertices".into(),
            "box µm".into(),
            "volume fraction".into(),
            "packing s".into(),
            "contact pairs".into(),
            "membrane ms".into(),
            "contact ms".into(),
            "locate ms".into(),
            "spread ms".into(),
            "interpolate ms".into(),
            "cell part ms".into(),
            "cell part µs / vertex-step".into(),
            "IB step ms".into(),
            "fluid ms".into(),
        ],
        rows,
    })
}
