//! Coupling benchmark (`cellflow bench coupling`).
//!
//! 1. **Transfer**: locate + spread + interpolate of an Evans–Fung RBC mesh (1000, 10 000 and
//!    100 000 vertices, scaled into the box) on an 80³ periodic × walls × periodic grid, with
//!    each kernel (the paper's cosine kernel has a compact stencil path, the others store
//!    their weights), on the current rayon pool; best and median of `reps`.
//! 2. **Coupled step at the tank-treading size**: an 80³ shear channel (walls in y moving ±,
//!    periodic x and z, box 20 µm, h = 0.25 µm), one 1000-vertex Evans–Fung RBC at the centre
//!    with the default physical membrane (µ₀ = 6.3 µN/m, k_c = 2.4e-19 J, the paper's area
//!    and volume moduli), solver units ℓ = 1 µm and f = 1 pN, Re = 0.01, Δt = 2e-3,
//!    γ̇ = 0.1. Mean cost per step split into fluid / solid solve / transfer, with the Newton,
//!    Krylov and residual-evaluation counts, for DLM-IE and explicit IB (5 warm-up steps,
//!    then `reps` timed steps).

use std::time::Instant;

use cellflow_core::coupling::{
    CellMechanics, CoupledSolver, CouplingParams, Kernel, ScaledMembrane, Stencils, Transfer,
};
use cellflow_core::field::MacVector;
use cellflow_core::fluid::{FluidBoundaries, FluidParams, FluidSolver, FluidState};
use cellflow_core::grid::{Axis, Grid, Side, Topology};
use cellflow_core::membrane::generate::{self, EvansFung};
use cellflow_core::membrane::{MembraneModel, MembraneParameters};
use cellflow_core::{Real, Vec3};

use crate::report::Table;

fn s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

fn channel(n: usize, len: Real) -> Result<(Grid, FluidBoundaries), String> {
    let grid = Grid::new(
        [n; 3],
        [len; 3],
        [-len / 2.0; 3],
        [Topology::Periodic, Topology::Bounded, Topology::Periodic],
    )
    .map_err(s)?;
    let mut bc = FluidBoundaries::no_slip(&grid);
    let uw = 0.05 * len;
    bc.set_wall_velocity(Axis::Y, Side::Low, Vec3::new(-uw, 0.0, 0.0))
        .map_err(s)?;
    bc.set_wall_velocity(Axis::Y, Side::High, Vec3::new(uw, 0.0, 0.0))
        .map_err(s)?;
    Ok((grid, bc))
}

/// The transfer table.
pub fn bench_transfer(reps: usize) -> Result<Table, String> {
    let (grid, _) = channel(80, 1.0)?;
    let mut rows = Vec::new();
    for (kernel, &nv) in Kernel::ALL
        .into_iter()
        .flat_map(|k| [1000usize, 10_000, 100_000].iter().map(move |n| (k, n)))
    {
        let t = Transfer::new(&grid, kernel);
        let mesh = generate::evans_fung_rbc(nv, EvansFung::default()).map_err(s)?;
        // Scale the 7.8 µm cell to 0.4 of the box and centre it.
        let x: Vec<Vec3> = mesh.vertices().iter().map(|v| *v * (0.4 / 7.82)).collect();
        let f: Vec<Vec3> = x.iter().map(|p| Vec3::new(p.y, -p.x, 0.3 * p.z)).collect();
        let mut st = Stencils::new();
        let mut sf = MacVector::zeros(&grid);
        let u = MacVector::zeros(&grid);
        let mut iu = vec![Vec3::ZERO; x.len()];
        let mut times = Vec::new();
        for _ in 0..reps.max(3) + 2 {
            let t0 = Instant::now();
            t.locate(&x, &mut st).map_err(s)?;
            t.spread(&st, &f, &mut sf);
            t.interpolate(&st, &u, &mut iu);
            times.push(t0.elapsed().as_secs_f64());
        }
        times.drain(..2);
        times.sort_by(|a, b| a.total_cmp(b));
        let best = times[0];
        let median = times[times.len() / 2];
        rows.push(vec![
            kernel.name().to_string(),
            format!("{}", x.len()),
            format!("{:.3}", best * 1e3),
            format!("{:.3}", median * 1e3),
            format!("{:.1}", x.len() as Real / median / 1e6),
        ]);
    }
    Ok(Table {
        title: format!(
            "Transfer: locate + spread + interpolate on 80³, {} threads",
            rayon::current_num_threads()
        ),
        header: vec![
            "kernel".into(),
            "vertices".into(),
            "best ms".into(),
            "median ms".into(),
            "M vertices/s".into(),
        ],
        rows,
    })
}

/// The coupled-step table.
pub fn bench_coupled(reps: usize) -> Result<Table, String> {
    let mut rows = Vec::new();
    for params in [CouplingParams::dlm(), CouplingParams::ib()] {
        let (grid, bc) = channel(80, 20.0)?;
        let fluid = FluidSolver::new(
            grid.clone(),
            bc,
            FluidParams {
                reynolds: 0.01,
                ..Default::default()
            },
        )
        .map_err(s)?;
        let mesh = generate::evans_fung_rbc(1000, EvansFung::default()).map_err(s)?;
        let model = MembraneModel::from_mesh(&mesh, &MembraneParameters::default()).map_err(s)?;
        let cell = ScaledMembrane::new(model, &mesh, 1.0, 1.0).map_err(s)?;
        let cells: Vec<Box<dyn CellMechanics>> = vec![Box::new(cell)];
        let mut solver = CoupledSolver::new(fluid, cells, params).map_err(s)?;
        let mut fs = FluidState::at_rest(&grid);
        fs.u.x.fill_with(&grid, |p| 0.1 * p.y);
        solver.fluid().prepare(&mut fs);
        let mut state = solver
            .initial_state(fs, vec![mesh.vertices().to_vec()])
            .map_err(s)?;
        let dt = 2e-3;
        for _ in 0..5 {
            solver.step(&mut state, dt).map_err(s)?;
        }
        let mut sec = [0.0; 3];
        let (mut newton, mut krylov, mut evals) = (0usize, 0usize, 0usize);
        let t0 = Instant::now();
        for _ in 0..reps {
            let st = solver.step(&mut state, dt).map_err(s)?;
            for i in 0..3 {
                sec[i] += st.seconds[i];
            }
            newton += st.newton_iterations;
            krylov += st.krylov_iterations;
            evals += st.residual_evaluations;
        }
        let total = t0.elapsed().as_secs_f64() / reps as Real;
        let r = reps as Real;
        rows.push(vec![
            params.scheme.name().to_string(),
            format!("{:.1}", 1e3 * total),
            format!("{:.1}", 1e3 * sec[0] / r),
            format!("{:.1}", 1e3 * sec[1] / r),
            format!("{:.2}", 1e3 * sec[2] / r),
            format!(
                "{:.1} / {:.1} / {:.1}",
                newton as Real / r,
                krylov as Real / r,
                evals as Real / r
            ),
        ]);
    }
    Ok(Table {
        title: format!(
            "Coupled step, 80³ shear channel, one 1000-vertex RBC, Re = 0.01, Δt = 2e-3, {} threads (mean of {reps} steps)",
            rayon::current_num_threads()
        ),
        header: vec![
            "scheme".into(),
            "step ms".into(),
            "fluid ms".into(),
            "solid ms".into(),
            "transfer ms".into(),
            "Newton / Krylov / residual evals".into(),
        ],
        rows,
    })
}
