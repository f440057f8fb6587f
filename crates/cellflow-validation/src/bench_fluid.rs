//! `cellflow bench fluid`: cost of the fluid step and of its elliptic solves.
//!
//! Set-up: periodic × walls × periodic (the paper's shear channel: walls in y moving ±1),
//! `n³` cells, Re = 1, a smooth 3D initial perturbation so that every term is non-trivial.
//! Timed on a 1-thread and on a 2-thread rayon pool (the machine's cores):
//! * the full projection step (advection, 3 Helmholtz, 1 Poisson, corrections);
//! * one Poisson solve and one Helmholtz solve (direct solver) alone;
//! * the raw transform pair: real FFT forward + inverse along both periodic axes of a
//!   cell-centred array (what any spectral solve must at least do), for the ratio.
//!
//! Each figure is the median of repeated runs after a warm-up.

use std::time::Instant;

use cellflow_core::fluid::{FluidBoundaries, FluidParams, FluidSolver, FluidState};
use cellflow_core::grid::{Axis, Center, FaceX, Grid, Side, Topology};
use cellflow_core::ops::axis::OperatorSpec;
use cellflow_core::poisson::direct::DirectSolver;
use cellflow_core::poisson::multigrid::{Multigrid, MultigridOptions};
use cellflow_core::poisson::EllipticSolver;
use cellflow_core::{Real, Vec3};

use crate::report::Table;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn time_it(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    median(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

/// One row of the fluid benchmark.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FluidBenchRow {
    /// Cells per side.
    pub n: usize,
    /// Rayon threads.
    pub threads: usize,
    /// Median full step, ms.
    pub step_ms: f64,
    /// Median Poisson solve, ms.
    pub poisson_ms: f64,
    /// Median Helmholtz solve (x-velocity), ms.
    pub helmholtz_ms: f64,
    /// Median raw transform pair, ms.
    pub transform_pair_ms: f64,
    /// Cell updates per second of the full step.
    pub cell_updates_per_s: f64,
    /// Median multigrid Poisson solve (to 1e-12), ms.
    pub multigrid_poisson_ms: f64,
    /// Multigrid V-cycles and mean convergence factor per cycle.
    pub multigrid_cycles: usize,
    /// Multigrid convergence factor per cycle.
    pub multigrid_factor: f64,
}

/// Runs the benchmark for the given sizes; `steps` timed steps per size.
pub fn bench_fluid(sizes: &[usize], steps: usize) -> Result<(Table, Vec<FluidBenchRow>), String> {
    let mut rows = vec![];
    let max_threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(2);
    let mut thread_counts = vec![1];
    if max_threads > 1 {
        thread_counts.push(max_threads);
    }
    for &n in sizes {
        for &threads in &thread_counts {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|e| e.to_string())?;
            let row = pool.install(|| bench_one(n, steps, threads))?;
            rows.push(row);
        }
    }
    let table = Table {
        title: "Fluid step cost (periodic × walls × periodic, direct solver)".into(),
        header: [
            "n³",
            "threads",
            "step ms",
            "Poisson ms",
            "Helmholtz ms",
            "FFT pair ms",
            "step / FFT pair",
            "Mcell-updates/s",
            "MG Poisson ms (cycles, factor)",
        ]
        .map(String::from)
        .to_vec(),
        rows: rows
            .iter()
            .map(|r: &FluidBenchRow| {
                vec![
                    format!("{}³", r.n),
                    r.threads.to_string(),
                    format!("{:.1}", r.step_ms),
                    format!("{:.1}", r.poisson_ms),
                    format!("{:.1}", r.helmholtz_ms),
                    format!("{:.1}", r.transform_pair_ms),
                    format!("{:.2}", r.step_ms / r.transform_pair_ms),
                    format!("{:.1}", r.cell_updates_per_s / 1e6),
                    format!(
                        "{:.0} ({}, {:.3})",
                        r.multigrid_poisson_ms, r.multigrid_cycles, r.multigrid_factor
                    ),
                ]
            })
            .collect(),
    };
    Ok((table, rows))
}

fn bench_one(n: usize, steps: usize, threads: usize) -> Result<FluidBenchRow, String> {
    let e = |e: cellflow_core::BuildError| e.to_string();
    let grid = Grid::new(
        [n, n, n],
        [1.0; 3],
        [0.0; 3],
        [Topology::Periodic, Topology::Bounded, Topology::Periodic],
    )
    .map_err(e)?;
    let mut bc = FluidBoundaries::no_slip(&grid);
    bc.set_wall_velocity(Axis::Y, Side::Low, Vec3::new(-1.0, 0.0, 0.0))
        .map_err(e)?;
    bc.set_wall_velocity(Axis::Y, Side::High, Vec3::new(1.0, 0.0, 0.0))
        .map_err(e)?;
    let mut solver = FluidSolver::new(grid.clone(), bc, FluidParams::default()).map_err(e)?;
    let mut s = FluidState::at_rest(&grid);
    s.u.x.fill_with(&grid, |p| {
        2.0 * p.y - 1.0 + 0.1 * (std::f64::consts::TAU * p.z).sin()
    });
    s.u.z
        .fill_with(&grid, |p| 0.1 * (std::f64::consts::TAU * p.x).sin());
    solver.prepare(&mut s);
    let dt = 0.2 / n as Real;
    let mut err = None;
    let step = time_it(steps, || {
        if let Err(x) = solver.step(&mut s, None, dt) {
            err = Some(x.to_string());
        }
    });
    if let Some(x) = err {
        return Err(x);
    }
    // Elliptic solves alone.
    let pspec = OperatorSpec::for_location::<Center>(&grid);
    let mut ps = DirectSolver::new(pspec).map_err(e)?;
    let rhs: Vec<Real> = (0..pspec.len())
        .map(|i| ((i * 7) % 11) as Real - 5.0)
        .collect();
    let mut x = vec![0.0; pspec.len()];
    let poisson = time_it(steps, || {
        let _ = ps.solve(0.0, 1.0, &rhs, &mut x);
    });
    let uspec = OperatorSpec::for_location::<FaceX>(&grid);
    let mut hs = DirectSolver::new(uspec).map_err(e)?;
    let rhs_u: Vec<Real> = (0..uspec.len())
        .map(|i| ((i * 7) % 11) as Real - 5.0)
        .collect();
    let mut xu = vec![0.0; uspec.len()];
    let helm = time_it(steps, || {
        let _ = hs.solve(1.0, -1e-3, &rhs_u, &mut xu);
    });
    let mut data = rhs.clone();
    let pair = time_it(steps, || ps.transform_round_trip(&mut data));
    let mut mg = Multigrid::new(pspec, MultigridOptions::default()).map_err(e)?;
    let mut stats = Default::default();
    let mg_ms = time_it(steps.min(3), || {
        x.iter_mut().for_each(|v| *v = 0.0);
        if let Ok(s) = mg.solve(0.0, 1.0, &rhs, &mut x) {
            stats = s;
        }
    });
    let stats: cellflow_core::poisson::SolveStats = stats;
    Ok(FluidBenchRow {
        n,
        threads,
        step_ms: step * 1e3,
        poisson_ms: poisson * 1e3,
        helmholtz_ms: helm * 1e3,
        transform_pair_ms: pair * 1e3,
        cell_updates_per_s: (n * n * n) as f64 / step,
        multigrid_poisson_ms: mg_ms * 1e3,
        multigrid_cycles: stats.iterations,
        multigrid_factor: stats.convergence_factor,
    })
}
