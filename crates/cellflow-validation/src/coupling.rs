//! `cellflow validate coupling`: the immersed-boundary transfer and the coupled step
//! (SPEC §3, `reference/coupling.md`).
//!
//! All runs are in solver units (ρ = 1, sphere radius R = 1, µ = 1/Re), with the membrane
//! model's moduli read directly as solver units (length unit 1, force unit 1). Cases:
//!
//! 1. **Transfer**: adjointness `⟨S F, u⟩_h = ⟨F, I u⟩`, total force, exactness on constant
//!    fields, for the three kernels on a periodic × walls × periodic grid.
//! 2. **Capsule relaxation**: a unit-sphere capsule (WLC–POW springs µ₀ = k_s, bending
//!    0.02 k_s, global area 10 k_s, volume 100 k_s) started as the volume-preserving
//!    ellipsoid (1.2, 1/√1.2, 1/√1.2) in a periodic box 4³ at Re = 1; DLM-IE and explicit IB
//!    at equal Δt. Total energy E_el + E_kin must not increase; volume drift, fluid +
//!    membrane momentum, slip and the Newton–Krylov work are reported; the aspect-ratio
//!    histories of the two schemes are compared (shape error `max_t |AR_DLM − AR_IB| /
//!    (AR₀ − 1)`).
//! 3. **Laplace law**: a unit sphere pre-tensioned by the rest lengths of a sphere of radius
//!    0.9 (springs only), at rest; the pressure jump (mean p at r < 1 − 3h minus mean p at
//!    r > 1 + 3h) against the membrane's own normal load `Σ(−F·n)/A` = 2T/R, at three h.
//! 4. **Rigid sphere in shear**: a stiff capsule (k_s = 3000, Re = 0.1, so Ca = µγ̇R/k_s =
//!    3.3e-3) in a box L³ (L = 8; `--full` also 12) with walls y = ±L/2 moving ±L/2
//!    (γ̇ = 1); its angular velocity `Σ(r × U)_z / Σ(x² + y²)` against −γ̇/2.
//! 5. **Soft capsule in shear**: k_s = 2 (capillary number Ca = 0.5 at Re = 1), box 8³: the Taylor deformation D = (L − B)/(L + B) and inclination reach steady
//!    values while a material marker vertex keeps revolving (tank-treading; informational: a
//!    sign test, no rate is predicted for this law at Re = 1).
//! 6. **The literal scheme** (lagged multiplier, c = 1): blows up at ρ_r = 1.18, stable at
//!    ρ_r = 1.5 (the added-mass threshold of `reference/coupling.md` §3 lies at ≈ 1.35).
//! 7. **Stability table** (`--full`; quick: one row): on a √2 ladder from 0.064, the
//!    largest Δt that survives 200 steps of the relaxation without blowing up (a non-finite
//!    value, a vertex jump > 1.5 h, a solid-solve failure, a 20 % area change), and the
//!    largest at which, in addition, the total energy never rises by more than 1e-3 E₀ in a
//!    step, for DLM-IE and IB, versus k_s and h, with the slip at each.

use std::time::Instant;

use cellflow_core::coupling::cell::{enclosed_volume, surface_area};
use cellflow_core::coupling::{
    CellMechanics, CoupledSolver, CoupledState, CouplingParams, CouplingScheme, Kernel,
    ScaledMembrane, Stencils, Transfer,
};
use cellflow_core::field::MacVector;
use cellflow_core::fluid::{FluidBoundaries, FluidParams, FluidSolver, FluidState};
use cellflow_core::grid::{Axis, Center, Grid, Side, Topology};
use cellflow_core::membrane::{generate, MembraneModel, MembraneParameters, ReferenceState};
use cellflow_core::{Real, Vec3};
use serde_json::json;

use crate::report::{Plot, Report, Series, Table};

fn s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Vertex count for mean edge ≈ `edge` on a sphere of radius `r` (triangular lattice).
fn vertices_for_edge(r: Real, edge: Real) -> usize {
    let area = 4.0 * std::f64::consts::PI * r * r;
    ((area / (0.433 * edge * edge)) / 2.0).round() as usize + 2
}

/// Membrane parameters of the relaxation/shear capsules in solver units.
fn capsule_parameters(ks: Real) -> MembraneParameters {
    MembraneParameters {
        shear_modulus: ks,
        bending_modulus: 0.02 * ks,
        local_area_modulus: 0.0,
        global_area_modulus: 10.0 * ks,
        volume_modulus: 100.0 * ks,
        ..Default::default()
    }
}

struct Sim {
    solver: CoupledSolver,
    state: CoupledState,
    triangles: Vec<[u32; 3]>,
}

#[allow(clippy::too_many_arguments)]
fn build(
    grid: Grid,
    bc: FluidBoundaries,
    reynolds: Real,
    params: CouplingParams,
    mesh: &cellflow_core::membrane::TriMesh,
    reference: ReferenceState,
    membrane: &MembraneParameters,
    x0: Vec<Vec3>,
) -> Result<Sim, String> {
    let fluid = FluidSolver::new(
        grid.clone(),
        bc,
        FluidParams {
            reynolds,
            ..Default::default()
        },
    )
    .map_err(s)?;
    let model = MembraneModel::new(mesh, reference, membrane).map_err(s)?;
    let cell = ScaledMembrane::new(model, mesh, 1.0, 1.0).map_err(s)?;
    let cells: Vec<Box<dyn CellMechanics>> = vec![Box::new(cell)];
    let solver = CoupledSolver::new(fluid, cells, params).map_err(s)?;
    let mut fluid_state = FluidState::at_rest(&grid);
    solver.fluid().prepare(&mut fluid_state);
    let state = solver.initial_state(fluid_state, vec![x0]).map_err(s)?;
    Ok(Sim {
        solver,
        state,
        triangles: mesh.triangles().to_vec(),
    })
}

/// The relaxation capsule in a periodic box 4³ with `n` cells per side.
fn relaxation(params: CouplingParams, n: usize, ks: Real) -> Result<Sim, String> {
    let grid = Grid::new([n; 3], [4.0; 3], [-2.0; 3], [Topology::Periodic; 3]).map_err(s)?;
    let h = 4.0 / n as Real;
    let mesh = generate::sphere(vertices_for_edge(1.0, h), 1.0).map_err(s)?;
    let st = 1.2_f64;
    let x0 = mesh
        .vertices()
        .iter()
        .map(|v| Vec3::new(v.x * st, v.y / st.sqrt(), v.z / st.sqrt()))
        .collect();
    build(
        grid.clone(),
        FluidBoundaries::no_slip(&grid),
        1.0,
        params,
        &mesh,
        ReferenceState::from_mesh(&mesh),
        &capsule_parameters(ks),
        x0,
    )
}

fn aspect(x: &[Vec3]) -> Real {
    let c: Vec3 = x.iter().copied().sum::<Vec3>() / x.len() as Real;
    let xmax = x.iter().map(|p| (p.x - c.x).abs()).fold(0.0, Real::max);
    let ymax = x.iter().map(|p| (p.y - c.y).abs()).fold(0.0, Real::max);
    xmax / ymax
}

#[derive(Default)]
struct Trace {
    t: Vec<Real>,
    energy: Vec<Real>,
    aspect: Vec<Real>,
    volume: Vec<Real>,
    area: Vec<Real>,
    momentum: Vec<Real>,
    slip_rms: Vec<Real>,
    speed_rms: Vec<Real>,
    newton: Vec<usize>,
    krylov: Vec<usize>,
    evals: Vec<usize>,
    seconds: [Real; 3],
    failure: Option<(usize, String)>,
    /// First step at which E_el + E_kin rose by more than 1e-3 E₀ (strict runs).
    energy_rise: Option<(usize, Real)>,
}

impl Trace {
    fn record(&mut self, sim: &Sim, t: Real) {
        let x = &sim.state.cells[0].x;
        self.t.push(t);
        self.energy
            .push(sim.solver.elastic_energy(&sim.state) + sim.solver.kinetic_energy(&sim.state));
        self.aspect.push(aspect(x));
        self.volume.push(enclosed_volume(&sim.triangles, x));
        self.area.push(surface_area(&sim.triangles, x));
        self.momentum.push(sim.solver.momentum(&sim.state).length());
    }
    fn mean(v: &[usize]) -> Real {
        v.iter().sum::<usize>() as Real / v.len().max(1) as Real
    }
    /// Largest relative rise of the total energy between consecutive samples.
    fn worst_rise(&self) -> Real {
        let e0 = self.energy[0].abs().max(Real::MIN_POSITIVE);
        self.energy
            .windows(2)
            .map(|w| (w[1] - w[0]) / e0)
            .fold(Real::NEG_INFINITY, Real::max)
    }
    fn max_rel(v: &[Real]) -> Real {
        v.iter()
            .map(|x| (x / v[0] - 1.0).abs())
            .fold(0.0, Real::max)
    }
    /// Slip relative to the largest RMS vertex speed of the run.
    fn slip_over_max_speed(&self) -> (Real, Real) {
        let umax = self.speed_rms.iter().cloned().fold(0.0, Real::max);
        let mut s: Vec<Real> = self.slip_rms.iter().map(|x| x / umax).collect();
        s.sort_by(|a, b| a.total_cmp(b));
        if s.is_empty() {
            return (0.0, 0.0);
        }
        (s[s.len() / 2], s[s.len() - 1])
    }
}

/// Stop criteria of the stability search (see the module docs).
fn run(sim: &mut Sim, dt: Real, steps: usize, strict: bool) -> Trace {
    let mut tr = Trace::default();
    tr.record(sim, 0.0);
    for k in 0..steps {
        match sim.solver.step(&mut sim.state, dt) {
            Ok(st) => {
                tr.slip_rms.push(st.slip_rms);
                tr.speed_rms.push(st.speed_rms);
                tr.newton.push(st.newton_iterations);
                tr.krylov.push(st.krylov_iterations);
                tr.evals.push(st.residual_evaluations);
                for i in 0..3 {
                    tr.seconds[i] += st.seconds[i];
                }
            }
            Err(e) => {
                tr.failure = Some((k + 1, e.to_string()));
                return tr;
            }
        }
        tr.record(sim, (k + 1) as Real * dt);
        if strict {
            let n = tr.energy.len();
            let e0 = tr.energy[0];
            let de = (tr.energy[n - 1] - tr.energy[n - 2]) / e0;
            let da = (tr.area[n - 1] / tr.area[0] - 1.0).abs();
            if !tr.energy[n - 1].is_finite() || da > 0.2 {
                tr.failure = Some((k + 1, format!("area change {da:.2e}")));
                return tr;
            }
            if de > 1e-3 && tr.energy_rise.is_none() {
                tr.energy_rise = Some((k + 1, de));
            }
        }
    }
    tr
}

fn transfer_checks(report: &mut Report) -> Result<(), String> {
    let grid = Grid::new(
        [32, 24, 40],
        [1.0, 0.75, 1.25],
        [0.0; 3],
        [Topology::Periodic, Topology::Bounded, Topology::Periodic],
    )
    .map_err(s)?;
    let mut rows = Vec::new();
    let mut seed: u64 = 17;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as Real / (1u64 << 53) as Real
    };
    for kernel in Kernel::ALL {
        let n = 1000;
        let clear = kernel.half_width() * grid.h()[1] * 1.001;
        let x: Vec<Vec3> = (0..n)
            .map(|_| Vec3::new(rnd(), clear + rnd() * (0.75 - 2.0 * clear), 1.25 * rnd()))
            .collect();
        let f: Vec<Vec3> = (0..n)
            .map(|_| Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5))
            .collect();
        let t = Transfer::new(&grid, kernel);
        let mut st = Stencils::new();
        t.locate(&x, &mut st).map_err(s)?;
        let mut u = MacVector::zeros(&grid);
        u.x.fill_with(&grid, |p| (6.0 * p.x).sin() * (3.0 * p.y).cos());
        u.y.fill_with(&grid, |p| (5.0 * p.z).cos() + p.y);
        u.z.fill_with(&grid, |p| (4.0 * p.x + 2.0 * p.z).sin());
        let mut sf = MacVector::zeros(&grid);
        t.spread(&st, &f, &mut sf);
        let mut iu = vec![Vec3::ZERO; n];
        t.interpolate(&st, &u, &mut iu);
        let vol = grid.cell_volume();
        let lhs: Real = [
            (sf.x.data(), u.x.data()),
            (sf.y.data(), u.y.data()),
            (sf.z.data(), u.z.data()),
        ]
        .iter()
        .map(|(a, b)| a.iter().zip(b.iter()).map(|(p, q)| p * q).sum::<Real>())
        .sum::<Real>()
            * vol;
        let rhs: Real = f.iter().zip(&iu).map(|(a, b)| a.dot(*b)).sum();
        let adj = (lhs - rhs).abs() / rhs.abs().max(1e-300);
        let ftot: Vec3 = f.iter().copied().sum();
        let ferr = (t.total(&sf) - ftot).length() / ftot.length();
        let mut c = MacVector::zeros(&grid);
        c.x.fill(1.0);
        c.y.fill(-2.0);
        c.z.fill(0.5);
        t.interpolate(&st, &c, &mut iu);
        let cerr = iu
            .iter()
            .map(|v| (*v - Vec3::new(1.0, -2.0, 0.5)).length())
            .fold(0.0, Real::max);
        // Timing: spread + interpolate of 1000 vertices on an 80³ grid.
        let g80 = Grid::new(
            [80; 3],
            [1.0; 3],
            [0.0; 3],
            [Topology::Periodic, Topology::Bounded, Topology::Periodic],
        )
        .map_err(s)?;
        let t80 = Transfer::new(&g80, kernel);
        let x80: Vec<Vec3> = x
            .iter()
            .map(|p| Vec3::new(p.x, 0.3 + 0.4 * (p.y / 0.75), p.z / 1.25))
            .collect();
        let mut sf80 = MacVector::zeros(&g80);
        let u80 = MacVector::zeros(&g80);
        let mut st80 = Stencils::new();
        let mut best = Real::INFINITY;
        for _ in 0..20 {
            let t0 = Instant::now();
            t80.locate(&x80, &mut st80).map_err(s)?;
            t80.spread(&st80, &f, &mut sf80);
            t80.interpolate(&st80, &u80, &mut iu);
            best = best.min(t0.elapsed().as_secs_f64());
        }
        report.check_le(
            format!("{}: adjointness |⟨SF,u⟩ − ⟨F,Iu⟩|/|⟨F,Iu⟩|", kernel.name()),
            adj,
            1e-12,
        );
        report.check_le(
            format!("{}: total force spread, relative error", kernel.name()),
            ferr,
            1e-12,
        );
        report.check_le(
            format!("{}: constant field interpolated, max error", kernel.name()),
            cerr,
            1e-13,
        );
        report.metric(
            format!(
                "{}: locate + spread + interpolate, 1000 vertices, 80³",
                kernel.name()
            ),
            best * 1e3,
            "ms",
        );
        rows.push(vec![
            kernel.name().to_string(),
            format!("{adj:.1e}"),
            format!("{ferr:.1e}"),
            format!("{cerr:.1e}"),
            format!("{:.3}", best * 1e3),
        ]);
    }
    report.tables.push(Table {
        title: "Transfer operators (1000 random vertices; timing on an 80³ grid, best of 20)"
            .into(),
        header: vec![
            "kernel".into(),
            "adjointness".into(),
            "total force".into(),
            "constant field".into(),
            "locate+spread+interp ms".into(),
        ],
        rows,
    });
    report.notes.push(
        "Kernel first moments (tests/coupling_transfer.rs): Peskin's 4-point and the 3-point \
         kernel have Σ(r−j)φ = 0 to 1e-14, so they interpolate linear fields and conserve \
         torque exactly; the paper's cosine kernel does not (max |Σ(r−j)φ| = 0.0215 h), so \
         its interpolation of a linear field is off by up to 0.0215 h|∇u| and the torque it \
         spreads by up to 0.0215 h|F| per node."
            .into(),
    );
    Ok(())
}

fn relaxation_study(report: &mut Report, quick: bool) -> Result<(), String> {
    let (n, steps, dt) = if quick {
        (24, 40, 0.01)
    } else {
        (32, 120, 0.01)
    };
    let ks = 10.0;
    let mut traces = Vec::new();
    let mut rows = Vec::new();
    for params in [CouplingParams::dlm(), CouplingParams::ib()] {
        let mut sim = relaxation(params, n, ks)?;
        let nv = sim.state.cells[0].x.len();
        let tr = run(&mut sim, dt, steps, false);
        let name = params.scheme.name();
        if let Some((k, e)) = &tr.failure {
            report.check_le(
                format!("relaxation {name}: completed (failed at step {k}: {e})"),
                1.0,
                0.0,
            );
            return Ok(());
        }
        let rise = tr.worst_rise();
        let dv = Trace::max_rel(&tr.volume);
        let pmax = tr.momentum.iter().cloned().fold(0.0, Real::max);
        // Impulse scale: Σ|F(X⁰)| Δt.
        let mut f0 = vec![Vec3::ZERO; nv];
        let x0 = relaxation(params, n, ks)?.state.cells[0].x.clone();
        sim.solver.cells()[0].add_forces(&x0, &mut f0);
        let impulse: Real = f0.iter().map(|v| v.length()).sum::<Real>() * dt;
        let (slip_med, slip_max) = tr.slip_over_max_speed();
        report.check_le(
            format!("relaxation {name}: largest rise of E_el + E_kin between steps / E0"),
            rise,
            1e-9,
        );
        report.check_le(format!("relaxation {name}: max |ΔV/V0|"), dv, 1e-3);
        report.check_le(
            format!("relaxation {name}: max |fluid + membrane momentum| / (Σ|F0| Δt)"),
            pmax / impulse,
            1e-5,
        );
        report.metric(
            format!("relaxation {name}: slip RMS / max RMS|U|, median"),
            slip_med,
            "",
        );
        report.metric(
            format!("relaxation {name}: slip RMS / max RMS|U|, max"),
            slip_max,
            "",
        );
        if params.scheme != CouplingScheme::Ib {
            report.metric(
                format!("relaxation {name}: Newton iterations per step (mean)"),
                Trace::mean(&tr.newton),
                "",
            );
            report.metric(
                format!("relaxation {name}: Krylov iterations per step (mean)"),
                Trace::mean(&tr.krylov),
                "",
            );
            report.check_le(
                format!("relaxation {name}: residual evaluations per solid solve (mean)"),
                Trace::mean(&tr.evals),
                30.0,
            );
        }
        let tot = tr.seconds.iter().sum::<Real>();
        rows.push(vec![
            name.to_string(),
            format!("{nv}"),
            format!("{:.5} → {:.5}", tr.energy[0], tr.energy[steps]),
            format!("{:.4} → {:.4}", tr.aspect[0], tr.aspect[steps]),
            format!("{dv:.1e}"),
            format!("{:.1e}", pmax / impulse),
            format!("{slip_med:.1e} / {slip_max:.1e}"),
            format!(
                "{:.1} / {:.1} / {:.1}",
                Trace::mean(&tr.newton),
                Trace::mean(&tr.krylov),
                Trace::mean(&tr.evals)
            ),
            format!(
                "{:.1} / {:.1} / {:.1}",
                1e3 * tr.seconds[0] / steps as Real,
                1e3 * tr.seconds[1] / steps as Real,
                1e3 * tr.seconds[2] / steps as Real
            ),
            format!("{:.2}", tot),
        ]);
        traces.push((name, tr));
    }
    let (a, b) = (&traces[0].1, &traces[1].1);
    let shape = a
        .aspect
        .iter()
        .zip(&b.aspect)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, Real::max)
        / (a.aspect[0] - 1.0);
    let de = (a.energy[steps] - b.energy[steps]).abs() / (a.energy[0] - b.energy[steps]).abs();
    report.check_le(
        "relaxation: DLM vs IB shape error max_t |AR_DLM − AR_IB| / (AR0 − 1)",
        shape,
        0.02,
    );
    report.metric(
        "relaxation: DLM vs IB final energy difference / energy released",
        de,
        "",
    );
    report.tables.push(Table {
        title: format!(
            "Capsule relaxation, periodic 4³ box, {n}³ grid (h = {:.4}), k_s = {ks}, Re = 1, Δt = {dt}, {steps} steps",
            4.0 / n as Real
        ),
        header: vec![
            "scheme".into(),
            "N".into(),
            "E_el + E_kin".into(),
            "aspect ratio".into(),
            "max |ΔV/V|".into(),
            "momentum / impulse".into(),
            "slip median / max".into(),
            "Newton / Krylov / residual evals per step".into(),
            "ms per step: fluid / solid / transfer".into(),
            "total s".into(),
        ],
        rows,
    });
    report.plots.push(Plot {
        title: "Capsule relaxation: aspect ratio".into(),
        x_label: "t".into(),
        y_label: "AR = x_max / y_max".into(),
        log_x: false,
        log_y: false,
        series: traces
            .iter()
            .map(|(n, t)| Series::line(*n, t.t.clone(), t.aspect.clone()))
            .collect(),
    });
    report.plots.push(Plot {
        title: "Capsule relaxation: total energy".into(),
        x_label: "t".into(),
        y_label: "E_el + E_kin".into(),
        log_x: false,
        log_y: false,
        series: traces
            .iter()
            .map(|(n, t)| Series::line(*n, t.t.clone(), t.energy.clone()))
            .collect(),
    });
    Ok(())
}

/// Pressure jump and the membrane's normal load for the Laplace case on an n³ grid.
fn laplace(n: usize, params: CouplingParams) -> Result<(Real, Real, usize), String> {
    let grid = Grid::new([n; 3], [4.0; 3], [-2.0; 3], [Topology::Periodic; 3]).map_err(s)?;
    let h = 4.0 / n as Real;
    let nv = vertices_for_edge(1.0, 0.7 * h);
    let mesh = generate::sphere(nv, 1.0).map_err(s)?;
    let reference = generate::sphere(nv, 0.9).map_err(s)?;
    let p = MembraneParameters {
        shear_modulus: 1.0,
        bending_modulus: 0.0,
        local_area_modulus: 0.0,
        global_area_modulus: 0.0,
        volume_modulus: 0.0,
        ..Default::default()
    };
    let mut sim = build(
        grid.clone(),
        FluidBoundaries::no_slip(&grid),
        1.0,
        params,
        &mesh,
        ReferenceState::from_mesh(&reference),
        &p,
        mesh.vertices().to_vec(),
    )?;
    for k in 0..20 {
        sim.solver
            .step(&mut sim.state, 0.01)
            .map_err(|e| format!("Laplace n = {n}, step {}: {e}", k + 1))?;
    }
    let x = &sim.state.cells[0].x;
    let mut f = vec![Vec3::ZERO; x.len()];
    sim.solver.cells()[0].add_forces(x, &mut f);
    let c: Vec3 = x.iter().copied().sum::<Vec3>() / x.len() as Real;
    let load = -f
        .iter()
        .zip(x)
        .map(|(a, b)| a.dot((*b - c).normalize()))
        .sum::<Real>()
        / surface_area(&sim.triangles, x);
    let pr = &sim.state.fluid.p;
    let (mut pin, mut nin, mut pout, mut nout) = (0.0, 0usize, 0.0, 0usize);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let q = grid.position::<Center>(i, j, k) - c;
                let r = q.length();
                if r < 1.0 - 3.0 * h {
                    pin += pr.get(i, j, k);
                    nin += 1;
                } else if r > 1.0 + 3.0 * h {
                    pout += pr.get(i, j, k);
                    nout += 1;
                }
            }
        }
    }
    Ok((pin / nin as Real - pout / nout as Real, load, x.len()))
}

fn laplace_study(report: &mut Report, quick: bool) -> Result<(), String> {
    let ns: &[usize] = if quick { &[24, 32] } else { &[24, 32, 48] };
    let mut rows = Vec::new();
    let mut series = Vec::new();
    for params in [CouplingParams::dlm(), CouplingParams::ib()] {
        let name = params.scheme.name();
        let mut hs = Vec::new();
        let mut errs = Vec::new();
        for &n in ns {
            let (jump, load, nv) = laplace(n, params)?;
            let ratio = jump / load;
            report.check_le(
                format!("Laplace {name}, n = {n}: |[p] / (2T/R) − 1|"),
                (ratio - 1.0).abs(),
                0.03,
            );
            rows.push(vec![
                name.to_string(),
                format!("{n}"),
                format!("{:.4}", 4.0 / n as Real),
                format!("{nv}"),
                format!("{jump:.5}"),
                format!("{load:.5}"),
                format!("{ratio:.4}"),
            ]);
            hs.push(4.0 / n as Real);
            errs.push((ratio - 1.0).abs());
        }
        report.check_le(
            format!("Laplace {name}: error at finest h ≤ error at coarsest h"),
            errs[errs.len() - 1],
            errs[0],
        );
        series.push(Series::points(name, hs, errs));
    }
    report.tables.push(Table {
        title: "Laplace law: pre-tensioned unit sphere at rest (20 steps, Δt = 0.01)".into(),
        header: vec![
            "scheme".into(),
            "n".into(),
            "h".into(),
            "N".into(),
            "[p]".into(),
            "2T/R = Σ(−F·n)/A".into(),
            "ratio".into(),
        ],
        rows,
    });
    report.plots.push(Plot {
        title: "Laplace law: |[p]/(2T/R) − 1|".into(),
        x_label: "h".into(),
        y_label: "relative error".into(),
        log_x: true,
        log_y: true,
        series,
    });
    Ok(())
}

/// A capsule in the shear channel x ∈ [−4, 4] (periodic), y ∈ [−3, 3] (walls at ±3 moving
/// ±3: γ̇ = 1), z ∈ [−2, 2] (periodic).
fn shear(
    params: CouplingParams,
    h: Real,
    ks: Real,
    reynolds: Real,
    box_len: [Real; 3],
) -> Result<Sim, String> {
    let [lx, ly, lz] = box_len;
    let n = [
        (lx / h).round() as usize,
        (ly / h).round() as usize,
        (lz / h).round() as usize,
    ];
    let grid = Grid::new(
        n,
        [lx, ly, lz],
        [-lx / 2.0, -ly / 2.0, -lz / 2.0],
        [Topology::Periodic, Topology::Bounded, Topology::Periodic],
    )
    .map_err(s)?;
    let mut bc = FluidBoundaries::no_slip(&grid);
    bc.set_wall_velocity(Axis::Y, Side::Low, Vec3::new(-ly / 2.0, 0.0, 0.0))
        .map_err(s)?;
    bc.set_wall_velocity(Axis::Y, Side::High, Vec3::new(ly / 2.0, 0.0, 0.0))
        .map_err(s)?;
    let mesh = generate::sphere(vertices_for_edge(1.0, h), 1.0).map_err(s)?;
    let mut sim = build(
        grid.clone(),
        bc,
        reynolds,
        params,
        &mesh,
        ReferenceState::from_mesh(&mesh),
        &capsule_parameters(ks),
        mesh.vertices().to_vec(),
    )?;
    // Start from the linear shear profile (the steady state without the cell).
    let u = &mut sim.state.fluid.u;
    u.x.fill_with(&grid, |p| p.y);
    sim.solver.fluid().prepare(&mut sim.state.fluid);
    Ok(sim)
}

fn rotation_rate(x: &[Vec3], x_prev: &[Vec3], dt: Real) -> Real {
    let c: Vec3 = x.iter().copied().sum::<Vec3>() / x.len() as Real;
    let mut num = 0.0;
    let mut den = 0.0;
    for (p, q) in x.iter().zip(x_prev) {
        let r = *p - c;
        let u = (*p - *q) / dt;
        num += r.x * u.y - r.y * u.x;
        den += r.x * r.x + r.y * r.y;
    }
    num / den
}

fn shear_studies(report: &mut Report, quick: bool) -> Result<(), String> {
    // Nearly rigid sphere: k_s = 3000 at Re = 0.1 (Ca = µγ̇R/k_s = 3.3e-3), box L³ with
    // walls at y = ±L/2 moving ±L/2 (γ̇ = 1).
    let cases: &[(Real, Real)] = if quick {
        &[(0.25, 8.0)]
    } else {
        &[(0.25, 8.0), (0.25, 12.0), (0.125, 8.0)]
    };
    let dt = 0.0025;
    let t_end: Real = 1.0;
    let steps = (t_end / dt).round() as usize;
    let mut rows = Vec::new();
    for &(h, l) in cases {
        for params in [CouplingParams::dlm(), CouplingParams::ib()] {
            let name = params.scheme.name();
            let mut sim = shear(params, h, 3000.0, 0.1, [l; 3])?;
            let mut omega = Vec::new();
            let mut tt = Vec::new();
            let mut evals = 0usize;
            let mut slip: Real = 0.0;
            let mut failed = None;
            for k in 0..steps {
                let st = match sim.solver.step(&mut sim.state, dt) {
                    Ok(st) => st,
                    Err(e) => {
                        failed = Some(format!("step {}: {e}", k + 1));
                        break;
                    }
                };
                evals += st.residual_evaluations;
                slip = slip.max(st.slip);
                let c = &sim.state.cells[0];
                omega.push(rotation_rate(&c.x, &c.x_prev, dt));
                tt.push((k + 1) as Real * dt);
            }
            let label = format!("rigid sphere in shear {name}, h = {h}, box {l}³");
            if let Some(f) = failed {
                if params.scheme == CouplingScheme::Ib {
                    // The explicit baseline has a stability limit; record where it failed.
                    report
                        .notes
                        .push(format!("{label}: explicit IB unstable at Δt = {dt}: {f}"));
                    rows.push(vec![
                        format!("rigid sphere (k_s = 3000, Re = 0.1), {name}, box {l}³"),
                        format!("{h}"),
                        format!("{dt}"),
                        "unstable".into(),
                        f.chars().take(80).collect(),
                        String::new(),
                    ]);
                } else {
                    report.check_le(format!("{label}: completed ({f})"), 1.0, 0.0);
                }
                continue;
            }
            let tail = &omega[omega.len() / 2..];
            let w = tail.iter().sum::<Real>() / tail.len() as Real;
            let ratio = w / -0.5;
            if params.scheme == CouplingScheme::Ib {
                report.metric(format!("{label}: ω / (−γ̇/2)"), ratio, "");
            } else {
                report.check_le(
                    format!("{label}: |ω / (−γ̇/2) − 1|"),
                    (ratio - 1.0).abs(),
                    0.02,
                );
            }
            rows.push(vec![
                format!("rigid sphere (k_s = 3000, Re = 0.1, Ca = 3.3e-3), {name}, box {l}³"),
                format!("{h}"),
                format!("{dt}"),
                format!("ω = {w:.5}"),
                format!("ω/(−γ̇/2) = {ratio:.4}, max slip {slip:.1e}"),
                format!("{:.1}", evals as Real / steps as Real),
            ]);
            if report
                .plots
                .iter()
                .all(|p| !p.title.starts_with("Stiff sphere"))
            {
                report.plots.push(Plot {
                    title: format!(
                        "Stiff sphere in shear ({name}, h = {h}, box {l}³): angular velocity"
                    ),
                    x_label: "γ̇ t".into(),
                    y_label: "ω_z".into(),
                    log_x: false,
                    log_y: false,
                    series: vec![
                        Series::line("measured", tt.clone(), omega),
                        Series::line("−γ̇/2", vec![0.0, t_end], vec![-0.5, -0.5]),
                    ],
                });
            }
        }
    }
    report.notes.push(
        "Rigid sphere: the rotation rate depends on confinement (walls at ±L/2 and periodic \
         images at L): measured with DLM at h = 0.25, Δt = 0.0025 it was 0.927 of γ̇/2 for \
         k_s = 200 in an 8 × 6 × 4 box, 0.963 for k_s = 3000 there, 0.987 in an 8³ box and \
         0.995 in a 12³ box; at Δt = 0.005 and k_s ≥ 3000 the slip grows to 0.4–14 % and the \
         rate overshoots (1.02–1.09): a stiff membrane needs the smaller step (slip monitor)."
            .into(),
    );
    // Soft capsule: steady deformation and tank-treading (DLM-IE).
    let (h, dt, t_end): (Real, Real, Real) = if quick {
        (0.25, 0.01, 3.0)
    } else {
        (0.125, 0.005, 8.0)
    };
    let steps = (t_end / dt).round() as usize;
    let mut sim = shear(CouplingParams::dlm(), h, 2.0, 1.0, [8.0; 3])?;
    let marker = {
        let x = &sim.state.cells[0].x;
        // The vertex nearest (0, 1, 0): in the shear plane, so it revolves about z.
        (0..x.len())
            .min_by(|&a, &b| {
                (x[a] - Vec3::Y)
                    .length()
                    .total_cmp(&(x[b] - Vec3::Y).length())
            })
            .unwrap_or(0)
    };
    let mut tt = Vec::new();
    let mut dd = Vec::new();
    let mut th = Vec::new();
    let mut phase = Vec::new();
    let mut unwrapped = 0.0;
    let mut last: Option<Real> = None;
    for k in 0..steps {
        if let Err(e) = sim.solver.step(&mut sim.state, dt) {
            report.check_le(
                format!("soft capsule in shear: completed (step {}: {e})", k + 1),
                1.0,
                0.0,
            );
            return Ok(());
        }
        let x = &sim.state.cells[0].x;
        let c: Vec3 = x.iter().copied().sum::<Vec3>() / x.len() as Real;
        let (d, theta) = taylor_deformation(x, c);
        let r = x[marker] - c;
        let a = r.y.atan2(r.x);
        if let Some(l) = last {
            let mut da = a - l;
            while da > std::f64::consts::PI {
                da -= 2.0 * std::f64::consts::PI;
            }
            while da < -std::f64::consts::PI {
                da += 2.0 * std::f64::consts::PI;
            }
            unwrapped += da;
        }
        last = Some(a);
        tt.push((k + 1) as Real * dt);
        dd.push(d);
        th.push(theta.to_degrees());
        phase.push(unwrapped);
    }
    let nl = steps / 4;
    let d_last = &dd[steps - nl..];
    let d_mean = d_last.iter().sum::<Real>() / nl as Real;
    let d_spread = d_last.iter().cloned().fold(Real::NEG_INFINITY, Real::max)
        - d_last.iter().cloned().fold(Real::INFINITY, Real::min);
    let th_mean = th[steps - nl..].iter().sum::<Real>() / nl as Real;
    let revolutions = (phase[steps - 1] - phase[steps - nl]).abs() / (2.0 * std::f64::consts::PI);
    let omega_tt = (phase[steps - 1] - phase[steps - nl]) / (tt[steps - 1] - tt[steps - nl]);
    report.check_le(
        "soft capsule in shear: D varies by < 2 % of its mean over the last quarter",
        d_spread / d_mean,
        0.02,
    );
    report.check_le(
        "soft capsule in shear: marker revolves with the vorticity (tank-treading), its angular velocity over the last quarter (γ̇)",
        omega_tt,
        -0.05,
    );
    report.last_informational(
        "a sign test (the marker turns with the vorticity): no rate for this membrane law at \
         Re = 1 in a confined box is predicted here, so it shows tank-treading, it does not \
         validate its frequency (the tank-treading report does, against Keller–Skalak and \
         Tran-Son-Tay)",
    );
    report.metric("soft capsule: steady Taylor deformation D", d_mean, "");
    report.metric("soft capsule: steady inclination θ", th_mean, "deg");
    report.metric("soft capsule: marker angular velocity", omega_tt, "γ̇");
    report.metric(
        "soft capsule: marker revolutions in the last quarter",
        revolutions,
        "",
    );
    rows.push(vec![
        "soft capsule (k_s = 2, Ca = 0.5, Re = 1), dlm".into(),
        format!("{h}"),
        format!("{dt}"),
        format!("D = {d_mean:.4}, θ = {th_mean:.2}°"),
        format!("marker ω = {omega_tt:.4} γ̇"),
        String::new(),
    ]);
    report.tables.push(Table {
        title: "Capsules in shear: box L³, walls at y = ±L/2 moving ±L/2 (γ̇ = 1)".into(),
        header: vec![
            "case".into(),
            "h".into(),
            "Δt".into(),
            "measured".into(),
            "ratio / other".into(),
            "residual evals per step".into(),
        ],
        rows,
    });
    report.plots.push(Plot {
        title: "Soft capsule in shear: Taylor deformation and inclination".into(),
        x_label: "γ̇ t".into(),
        y_label: "D (×100), θ (deg)".into(),
        log_x: false,
        log_y: false,
        series: vec![
            Series::line("100 D", tt.clone(), dd.iter().map(|d| 100.0 * d).collect()),
            Series::line("θ (deg)", tt, th),
        ],
    });
    Ok(())
}

/// Taylor deformation `(L − B)/(L + B)` of the equivalent ellipsoid's in-plane section and
/// the inclination of its major axis in the x–y plane.
pub(crate) fn taylor_deformation(x: &[Vec3], c: Vec3) -> (Real, Real) {
    let mut m = [[0.0; 3]; 3];
    for p in x {
        let r = (*p - c).to_array();
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += r[i] * r[j];
            }
        }
    }
    // In-plane 2×2 second-moment tensor.
    let (a, b, d) = (m[0][0], m[0][1], m[1][1]);
    let tr = a + d;
    let disc = ((a - d) * (a - d) / 4.0 + b * b).sqrt();
    let l1 = tr / 2.0 + disc;
    let l2 = tr / 2.0 - disc;
    let (big, small) = (l1.sqrt(), l2.max(0.0).sqrt());
    let theta = 0.5 * (2.0 * b).atan2(a - d);
    ((big - small) / (big + small), theta)
}

fn literal_study(report: &mut Report) -> Result<(), String> {
    let mut rows = Vec::new();
    for rho in [1.18, 1.5] {
        let params = CouplingParams {
            density_ratio: rho,
            ..CouplingParams::dlm_paper()
        };
        let mut sim = relaxation(params, 24, 1.0)?;
        // Not the strict criteria: a blow-up (jump, non-finite value, solver failure).
        let tr = run(&mut sim, 2e-3, 150, false);
        let (ok, what) = match &tr.failure {
            None => (
                true,
                format!(
                    "stable for 150 steps, E {:.4} → {:.4}",
                    tr.energy[0],
                    tr.energy[tr.energy.len() - 1]
                ),
            ),
            Some((k, e)) => (false, format!("failed at step {k}: {e}")),
        };
        if rho < 1.35 {
            report.check_le(
                format!(
                    "literal scheme at ρr = {rho}: stays stable (expected to fail: 1 = stable)"
                ),
                if ok { 1.0 } else { 0.0 },
                0.0,
            );
        } else {
            report.check_ge(
                format!("literal scheme at ρr = {rho}: stable for 150 steps (1 = stable)"),
                if ok { 1.0 } else { 0.0 },
                1.0,
            );
        }
        rows.push(vec![format!("{rho}"), what]);
    }
    report.tables.push(Table {
        title: "The paper's literal scheme (lagged multiplier, c = 1), relaxation on 24³, k_s = 1, Δt = 2e-3".into(),
        header: vec!["ρr".into(), "outcome".into()],
        rows,
    });
    Ok(())
}

fn stability_study(report: &mut Report, quick: bool) -> Result<(), String> {
    if quick {
        report
            .notes
            .push("The stability table is computed by the full run only.".into());
        return Ok(());
    }
    // The extrapolated predictor and energy monotonicity at a large step.
    for extrapolate in [true, false] {
        let params = CouplingParams {
            extrapolate,
            ..CouplingParams::dlm()
        };
        let mut sim = relaxation(params, 24, 100.0)?;
        let tr = run(&mut sim, 0.032, 200, true);
        let label = if extrapolate {
            "Λ* = 2Λⁿ − Λⁿ⁻¹"
        } else {
            "Λ* = Λⁿ"
        };
        let e = &tr.energy;
        report.notes.push(format!(
            "DLM with {label} at Δt = 0.032, n = 24, k_s = 100: {}, E = {:.3} → {:.3} (min {:.3}), first energy rise > 1e-3 E0: {:?}",
            match &tr.failure { None => "no blow-up".to_string(), Some((k, w)) => format!("failed at step {k}: {w}") },
            e[0],
            e[e.len() - 1],
            e.iter().cloned().fold(Real::INFINITY, Real::min),
            tr.energy_rise
        ));
    }
    let configs: [(usize, Real); 7] = [
        (24, 1.0),
        (24, 10.0),
        (24, 100.0),
        (24, 1000.0),
        (32, 10.0),
        (32, 100.0),
        (32, 1000.0),
    ];
    let steps = 200;
    let mut rows = Vec::new();
    let mut failures = Vec::new();
    for (n, ks) in configs {
        let mut cells = vec![format!("{:.4}", 4.0 / n as Real), format!("{ks}")];
        let mut limits = Vec::new();
        for params in [CouplingParams::ib(), CouplingParams::dlm()] {
            let mut dt = 0.064;
            let mut stable: Option<(Real, Real, Real)> = None;
            let mut monotone: Option<(Real, Real)> = None;
            let mut why = String::from("—");
            while dt > 1e-4 && monotone.is_none() {
                let mut sim = relaxation(params, n, ks)?;
                let tr = run(&mut sim, dt, steps, true);
                match &tr.failure {
                    None => {
                        let (_, smax) = tr.slip_over_max_speed();
                        if stable.is_none() {
                            stable = Some((dt, smax, Trace::mean(&tr.evals)));
                        }
                        if tr.energy_rise.is_none() {
                            monotone = Some((dt, smax));
                        }
                    }
                    Some((k, e)) if stable.is_none() => {
                        let short: String = e.chars().take(90).collect();
                        why = format!("Δt = {dt:.2e}: step {k}: {short}");
                    }
                    Some(_) => {}
                }
                dt /= std::f64::consts::SQRT_2;
            }
            failures.push(format!(
                "{} (n = {n}, k_s = {ks}): {why}",
                params.scheme.name()
            ));
            let fmt_dt = |d: Real| {
                if d >= 0.064 {
                    "≥ 0.064".to_string()
                } else {
                    format!("{d:.2e}")
                }
            };
            match stable {
                Some((d, slip, ev)) => {
                    cells.push(fmt_dt(d));
                    cells.push(format!("{slip:.1e}"));
                    if params.scheme != CouplingScheme::Ib {
                        cells.push(format!("{ev:.1}"));
                    }
                    limits.push(d);
                }
                None => {
                    cells.push("< 1e-4".into());
                    cells.push("—".into());
                    if params.scheme != CouplingScheme::Ib {
                        cells.push("—".into());
                    }
                    limits.push(0.0);
                }
            }
            match monotone {
                Some((d, slip)) => cells.push(format!("{} ({slip:.1e})", fmt_dt(d))),
                None => cells.push("< 1e-4".into()),
            }
        }
        let ratio = if limits[0] > 0.0 {
            limits[1] / limits[0]
        } else {
            Real::NAN
        };
        cells.push(format!("{ratio:.2}"));
        report.metric(
            format!("stability n = {n}, k_s = {ks}: Δt_DLM / Δt_IB"),
            ratio,
            "",
        );
        rows.push(cells);
    }
    report.notes.push(format!(
        "Stability search, the first failure above each limit: {}",
        failures.join("; ")
    ));
    report.notes.push(
        "Against the 2D study (reference/coupling.md §4): there DLM-IE was stable for 1.4–8× \
         the explicit-IB step, the ratio growing with stiffness and 1/h, and beyond IB's limit \
         DLM 'stability' meant slip of several percent. Compare the last column of the table \
         above (no-blow-up ratio; 1 where both pass the top of the ladder) and the slip at the \
         DLM limit; the energy-monotone limits show how much of that gain survives when the \
         total energy may never rise, and the Λ* = Λⁿ run shows that the extrapolated \
         predictor is what makes the energy rise at large Δt. Choose Δt by the slip monitor."
            .into(),
    );
    report.tables.push(Table {
        title: format!(
            "Stability: largest Δt on a √2 ladder from 0.064 surviving {steps} steps of the relaxation (Re = 1, box 4³, membrane of the relaxation case); slip = max RMS slip / max RMS|U|"
        ),
        header: vec![
            "h".into(),
            "k_s".into(),
            "IB Δt (no blow-up)".into(),
            "IB slip".into(),
            "IB Δt, energy monotone (slip)".into(),
            "DLM Δt (no blow-up)".into(),
            "DLM slip".into(),
            "DLM residual evals/step".into(),
            "DLM Δt, energy monotone (slip)".into(),
            "Δt_DLM / Δt_IB (no blow-up)".into(),
        ],
        rows,
    });
    Ok(())
}

/// Runs the coupling validation (`quick`: reduced sizes for CI).
pub fn coupling(quick: bool) -> Result<Report, String> {
    let start = Instant::now();
    let mut report = Report::new(
        "coupling",
        "Coupling: transfer operators, DLM-IE vs explicit IB, Laplace law, shear, the literal scheme, stability",
        quick,
    );
    transfer_checks(&mut report)?;
    relaxation_study(&mut report, quick)?;
    laplace_study(&mut report, quick)?;
    shear_studies(&mut report, quick)?;
    literal_study(&mut report)?;
    stability_study(&mut report, quick)?;
    let d = CouplingParams::dlm();
    report.case = json!({
        "units": "solver units: ρ = 1, capsule radius 1, µ = 1/Re; membrane moduli read as solver units",
        "dlm": {
            "kernel": d.kernel.name(),
            "density_ratio": d.density_ratio,
            "volume_factor": d.volume_factor,
            "extrapolate": d.extrapolate,
            "newton_tolerance_h": d.newton.tolerance,
        },
        "membrane": "WLC–POW springs µ0 = k_s (x0 = 1/2.2, m = 2), Jülicher bending 0.02 k_s, global area 10 k_s, volume 100 k_s (relaxation and shear); springs only for Laplace",
        "mesh": "sphere of radius 1 with mean edge ≈ h (0.7 h for Laplace)",
    });
    report.notes.push(
        "The fictitious-domain method has one viscosity (viscosity ratio 1). Momentum is fluid \
         Σu h³ plus the excess membrane mass Σ(ρr − 1)ΔV U; the impulse scale is Σ|F(X⁰)| Δt."
            .into(),
    );
    report.notes.push(
        "Slip is ‖U − I(Xⁿ⁺¹)uⁿ⁺¹‖ (RMS over vertices) divided by the largest RMS vertex speed of \
         the run, as in reference/coupling.md §5.1."
            .into(),
    );
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

#[cfg(test)]
mod tests {
    #[test]
    fn coupling_quick_passes() {
        let r = super::coupling(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }
}
