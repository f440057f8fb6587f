//! The rigid limit of a deformable capsule: a spherical capsule in shear, stiffened from
//! Ca = 1e-1 to 1e-6, against the rigid sphere of the same grid, with the monolithic solid
//! solve (`coupling.scheme = "dlm"`, `fluid_response = "full"`, its default membrane step
//! BDF2).
//!
//! Set-up (solver units, the sphere-in-shear set-up of [`crate::rigid::sphere_spin`]): box 8,
//! walls at y = ±4 moving at ±4γ̇, periodic in x and z, Re = 0.1 (µ = 10), Stokes advection,
//! backward-Euler viscous step, Peskin's 4-point kernel; a capsule of radius a = 1 (120
//! vertices, mean edge ≈ 1.4 h at 32³, the spacing of the rigid sphere's constraint points)
//! with shear modulus k_s, bending 0.02 k_s, the global area and volume moduli of
//! `cases/capsule-shear.toml` (20, 200), massless, started at rest in its own discrete
//! equilibrium (the generated sphere relaxed by [`cellflow_core::membrane::equilibrium::minimise`]
//! to a largest nodal force of 1e-4, a ten-thousandth of the viscous force on a vertex,
//! µγ̇a·4πa²/N ≈ 1: the generated mesh is not one, its discrete bending force is of order
//! k_s, and the first step had to jump to it); Δt = 0.01, 300 steps
//! (t = 3: the flow between the walls settles over L²/ν ≈ 1.6; Ca = 1e-6: 40 steps, cost
//! and failure only), and for Ca ≤ 1e-5 also 40 steps at the Δt = 0.0025, and
//! Ca = 1e-4 at the fluid's own Δt = 0.05 (the walls' CFL 0.8; 60 steps); the quick
//! run: Ca = 1e-3 only, 200 steps. Capillary number `Ca = µγ̇a/k_s`. Measured: the rotation rate ω of the capsule's best-fit rigid
//! motion between steps ([`cellflow_core::coupling::RigidBody::pose`]), averaged over the
//! last third of the run, as ω/(γ̇/2); its largest deviation from a sphere
//! (max |r − 1|); the Krylov iterations and wall seconds per step.
//!
//! Mechanism table (full run, Ca = 1e-4): the earlier set-up, 300 vertices (edge ≈ 0.9 h)
//! started from the generated mesh, then each change alone — a stiff membrane's rigid limit
//! is a rigid body constrained at its vertices, and vertices closer than the kernel's
//! spacing make that constraint ill-conditioned (Kallemov, Bhalla, Griffith & Donev,
//! CAMCoS 11 (2016), §2: rigid-body markers about h apart), so the dense mesh's spin drifts
//! with the stiffness instead of approaching the rigid value.
//!
//! Criteria (the issue's): at Ca = 1e-3, 1e-4, 1e-5, ω/(γ̇/2) within 1 % of the rigid sphere
//! on the same grid ([`crate::rigid::sphere_spin`], constraint points 1.3 h apart); no solver failure
//! at any Ca at this Δt; Stokes linearity at Ca = 1e-4 (quick: 1e-3): ω/γ̇ at γ̇ = 1 and 0.5 (particle
//! Reynolds numbers γ̇a²/ν = 0.1, 0.05) within 0.5 %. The soft end (Ca = 1e-1, 1e-2) is
//! informative (a capsule that deforms need not spin like a sphere), and so is Ca = 1e-6's
//! spin (40 steps: its cost per step is what is measured there). Hold-out (full run, set
//! before any run of it): a capsule of radius 1.25 at Ca = 1e-4 against the rigid sphere of
//! that radius on the same grid, within the same 1 %. Nothing was tuned on these
//! runs: the mesh (300 vertices) and Δt were chosen on Ca = 3.3e-4 runs of
//! `cases/capsule-shear.toml`, where 1000 vertices (edge 0.45 h) gave ω/(γ̇/2) 1.4 % below
//! the rigid value and 300 vertices 0.4 % (that choice is stated in the report). The 120
//! vertices and the relaxed start were chosen after the 300-vertex report had failed at
//! Ca ≤ 1e-4 (stated in the report, with the runs that led to them in the mechanism table).

use cellflow_core::coupling::{
    CellMechanics, CoupledSolver, CouplingParams, FluidResponse, Kernel, MembraneStep, RigidBody,
    RigidMotion, ScaledMembrane,
};
use cellflow_core::fluid::stepper::FluidState;
use cellflow_core::membrane::equilibrium::{minimise, MinimiserOptions};
use cellflow_core::membrane::{generate, MembraneModel, MembraneParameters};
use cellflow_core::Vec3;
use serde_json::json;

use crate::report::{Plot, Report, Series, Table};

/// Fluid viscosity (Re = 0.1 in the box's units) and capsule radius.
const MU: f64 = 10.0;
const RADIUS: f64 = 1.0;
/// Vertices of the capsule: mean edge ≈ 1.4 h at 32³ (the rigid sphere's constraint points
/// are 1.3 h apart).
const VERTICES: usize = 120;
/// The earlier, denser mesh (edge ≈ 0.9 h), in the mechanism table.
const DENSE_VERTICES: usize = 300;
/// The largest nodal force of the relaxed start (solver units; the viscous force on a vertex
/// is µγ̇a·4πa²/N ≈ 1).
const RELAX_FORCE: f64 = 1e-4;
/// The global area and volume moduli of `cases/capsule-shear.toml` (held fixed: the shear
/// modulus sets Ca).
const GLOBAL_AREA: f64 = 20.0;
const VOLUME: f64 = 200.0;
/// The time step and steps per run: t = 3, about two diffusion times L²/ν of the half gap
/// (the flow between the walls settles on that scale).
const DT: f64 = 0.01;
const STEPS: usize = 300;
/// Steps of the quick run (t = 2).
const QUICK_STEPS: usize = 200;
/// The fluid's own time step for this box: the walls' CFL number 4γ̇Δt/h = 0.8 at 32³ and
/// γ̇ = 1, and its steps (t = 3, as the main runs).
const FLUID_DT: f64 = 0.05;
const FLUID_STEPS: usize = 60;
/// The hold-out (full run): a capsule of another size, radius 1.25 (confinement a/H = 0.31
/// against 0.25), at Ca = 1e-4 with the main runs' mesh spacing (188 vertices: 120 × 1.25²),
/// against the rigid sphere of that radius on the same grid. Set before any run of it;
/// nothing was tuned on it.
pub const HOLD_OUT_RADIUS: f64 = 1.25;
const HOLD_OUT_VERTICES: usize = 188;
const HOLD_OUT_CA: f64 = 1e-4;

/// The time step of the capsule runs (`cases/capsule-shear.toml` at Re = 0.1): the
/// stiffest capsules also run 40 steps of it (failure and cost only).
const CASE_DT: f64 = 0.0025;

/// What was chosen after results were seen (in the report's notes).
const NOTE_AFTER_RESULTS: &str = "Chosen after results were seen (quick runs of this validation): Δt = 0.02 with the global area and volume moduli scaled with k_s failed at Ca = 1e-4 (Newton from step 2), so the moduli are the case file's and Δt = 0.01; 200 steps of 0.0025 (t = 0.5) gave ω/(γ̇/2) = 1.008 and 1.039 at the two shear rates (unsettled), so the run is t = 3 averaged over its last third; the quick run was then cut to 200 steps (t = 2: 0.9879 against 0.9903 at t = 3). No tolerance was changed.";

/// What was changed after the 300-vertex report had failed.
const NOTE_MESH: &str = "Changed after the previous report (300 vertices from the generated mesh: Ca = 1e-4 spun 2.3 % above the rigid sphere and not linearly in γ̇, the solve failed on the first step at Ca ≤ 1e-5): the capsule has 120 vertices (mean edge ≈ 1.4 h, the rigid sphere's constraint spacing is 1.3 h) and starts from its discrete equilibrium; the monolithic solve also starts from the better of the fluid-following guess and its rigid part moved rigidly (crates/cellflow-core/src/coupling/stepper/monolithic.rs). The mechanism table shows each change at Ca = 1e-4. Every criterion and tolerance is the previous report's. The membrane step is BDF2, the monolithic solve's default since (with backward Euler the same set-up gave −0.15 % at Ca = 1e-4 and 1e-5). The run at the fluid's Δt = 0.05 was added after a scratch run of it (ω/(γ̇/2) = 0.9865).";

/// Mean edge length of the generated sphere of `vertices` vertices (radius [`RADIUS`]).
fn mean_edge(vertices: usize) -> Result<f64, String> {
    let mesh = generate::sphere(vertices, RADIUS).map_err(|x| x.to_string())?;
    let lengths = cellflow_core::membrane::geometry::edge_lengths(&mesh, mesh.vertices());
    Ok(lengths.iter().sum::<f64>() / lengths.len().max(1) as f64)
}

/// The mechanism table at Ca = 1e-4 (module docs): the dense mesh and the generated start,
/// one change at a time; `main` is the report's own run there when it completed.
fn mechanism_table(
    report: &mut Report,
    n: usize,
    dt: f64,
    rigid: f64,
    main: Option<&CapsuleSpin>,
) -> Result<(), String> {
    let ca = 1e-4;
    let ks = MU * RADIUS / ca;
    let h = 8.0 / n as f64;
    let mut rows = Vec::new();
    for shape in [
        CapsuleMesh {
            vertices: DENSE_VERTICES,
            relaxed: false,
            ..MAIN_MESH
        },
        CapsuleMesh {
            vertices: DENSE_VERTICES,
            relaxed: true,
            ..MAIN_MESH
        },
        CapsuleMesh {
            relaxed: false,
            ..MAIN_MESH
        },
        MAIN_MESH,
    ] {
        let r = match (shape == MAIN_MESH, main) {
            (true, Some(m)) => Ok(m.clone()),
            _ => capsule_spin(n, ks, 1.0, dt, STEPS, shape),
        };
        let mut row = vec![
            format!("{}", shape.vertices),
            format!("{:.2}", mean_edge(shape.vertices)? / h),
            if shape.relaxed {
                "relaxed".to_string()
            } else {
                "generated".to_string()
            },
        ];
        match r {
            Ok(s) => {
                let label = format!(
                    "mechanism, Ca = 1e-4, {} vertices, {} start: ω/(γ̇/2) (informative)",
                    shape.vertices, row[2]
                );
                report.metric(label, s.spin, "-");
                row.extend([
                    format!("{:.4}", s.spin),
                    format!("{:+.2} %", 100.0 * (s.spin / rigid - 1.0)),
                    format!("{:.1e}", s.deformation),
                    format!("{:.1}", s.krylov_per_step),
                ]);
            }
            Err(why) => row.extend([
                format!("failed: {}", why.chars().take(120).collect::<String>()),
                String::new(),
                String::new(),
                String::new(),
            ]),
        }
        rows.push(row);
    }
    report.tables.push(Table {
        title: format!(
            "Mechanism at Ca = 1e-4 ({n}³, γ̇ = 1, Δt = {dt}, {STEPS} steps): vertex spacing and start, one change at a time (informative)"
        ),
        header: vec![
            "vertices".into(),
            "mean edge / h".into(),
            "start".into(),
            "ω/(γ̇/2)".into(),
            "vs rigid".into(),
            "max |r − a|/a".into(),
            "Krylov / step".into(),
        ],
        rows,
    });
    Ok(())
}

/// One capsule run's result.
#[derive(Debug, Clone)]
pub struct CapsuleSpin {
    /// ω/(γ̇/2) averaged over the last third of the run.
    pub spin: f64,
    /// Largest |r − a|/a over the vertices at the end.
    pub deformation: f64,
    /// Krylov iterations per step.
    pub krylov_per_step: f64,
    /// Wall seconds per step.
    pub seconds_per_step: f64,
}

/// The capsule's mesh and start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CapsuleMesh {
    /// Radius `a` of the capsule (the hold-out: [`HOLD_OUT_RADIUS`]).
    pub radius: f64,
    /// Vertices of the generated sphere.
    pub vertices: usize,
    /// Start from the membrane's discrete equilibrium (else from the generated mesh).
    pub relaxed: bool,
}

/// The mesh of the report's main runs.
pub const MAIN_MESH: CapsuleMesh = CapsuleMesh {
    radius: RADIUS,
    vertices: VERTICES,
    relaxed: true,
};

/// The solver and initial state of the capsule in shear (module docs), and the rigid body of
/// its mesh that measures its pose.
pub fn capsule_in_shear(
    n: usize,
    ks: f64,
    gd: f64,
    shape: CapsuleMesh,
) -> Result<
    (
        CoupledSolver,
        cellflow_core::coupling::CoupledState,
        RigidBody,
    ),
    String,
> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    // The box of the rigid sphere it is compared with (µ = 1/Re = MU).
    let (grid, fluid) = crate::rigid::sphere_shear_box(n, gd)?;
    let mesh = generate::sphere(shape.vertices, shape.radius).map_err(|x| e(&x))?;
    let p = MembraneParameters {
        shear_modulus: ks,
        bending_modulus: 0.02 * ks,
        local_area_modulus: 0.0,
        global_area_modulus: GLOBAL_AREA,
        volume_modulus: VOLUME,
        ..Default::default()
    };
    let model = MembraneModel::from_mesh(&mesh, &p).map_err(|x| e(&x))?;
    let mut start_x = mesh.vertices().to_vec();
    if shape.relaxed {
        let opts = MinimiserOptions {
            force_tolerance: RELAX_FORCE,
            initial_step: 1e-4 * shape.radius,
            ..Default::default()
        };
        let load = vec![Vec3::ZERO; start_x.len()];
        let rep = minimise(&model, &load, &mut start_x, &opts).map_err(|x| e(&x))?;
        if !rep.converged {
            return Err(format!(
                "k_s = {ks:e}: the relaxation to equilibrium stopped at a nodal force {:.2e}",
                rep.residual
            ));
        }
    }
    let cell = ScaledMembrane::new(model, &mesh, 1.0, 1.0).map_err(|x| e(&x))?;
    // The best-fit rigid motion of the vertices, for the measurement only.
    let probe = RigidBody::new(
        mesh.vertices(),
        mesh.triangles().to_vec(),
        RigidMotion::FREE,
    )
    .map_err(|x| e(&x))?;
    let cells: Vec<Box<dyn CellMechanics>> = vec![Box::new(cell)];
    let params = CouplingParams {
        kernel: Kernel::Peskin4,
        density_ratio: 1.0,
        fluid_response: FluidResponse::Full,
        membrane_step: MembraneStep::Bdf2,
        ..CouplingParams::dlm()
    };
    let solver = CoupledSolver::new(fluid, cells, params).map_err(|x| e(&x))?;
    let mut fs = FluidState::at_rest(&grid);
    fs.u.x.fill_with(&grid, |q| gd * q.y);
    solver.fluid().prepare(&mut fs);
    let state = solver.initial_state(fs, vec![start_x]).map_err(|x| e(&x))?;
    Ok((solver, state, probe))
}

/// A capsule of shear modulus `ks` in shear `gd` on `n`³, `steps` steps of `dt` (module docs).
pub fn capsule_spin(
    n: usize,
    ks: f64,
    gd: f64,
    dt: f64,
    steps: usize,
    shape: CapsuleMesh,
) -> Result<CapsuleSpin, String> {
    let (mut solver, mut state, probe) = capsule_in_shear(n, ks, gd, shape)?;
    let mut tail = Vec::new();
    let mut krylov = 0usize;
    let start = std::time::Instant::now();
    for step in 0..steps {
        let st = solver
            .step(&mut state, dt)
            .map_err(|x| format!("k_s = {ks:e}, step {}: {x}", step + 1))?;
        krylov += st.krylov_iterations;
        if 3 * step >= 2 * steps {
            let c = &state.cells[0];
            let (a, b) = (probe.pose(&c.x_prev), probe.pose(&c.x));
            let (_, w) = probe.velocity_between(&a, &b, dt);
            tail.push(-w.z / (0.5 * gd));
        }
    }
    let x = &state.cells[0].x;
    let c = x.iter().copied().sum::<Vec3>() / x.len() as f64;
    let deformation = x
        .iter()
        .map(|p| ((*p - c).length() / shape.radius - 1.0).abs())
        .fold(0.0, f64::max);
    Ok(CapsuleSpin {
        spin: tail.iter().sum::<f64>() / tail.len().max(1) as f64,
        deformation,
        krylov_per_step: krylov as f64 / steps as f64,
        seconds_per_step: start.elapsed().as_secs_f64() / steps as f64,
    })
}

/// `cellflow validate stiff-capsule`.
pub fn stiff_capsule(quick: bool) -> Result<Report, String> {
    let start = std::time::Instant::now();
    let mut report = Report::new(
        "stiff-capsule",
        "The rigid limit of a capsule in shear, Ca = 1e-1 … 1e-6, monolithic dlm vs the rigid sphere",
        quick,
    );
    let n = 32;
    let dt = DT;
    let cas: Vec<f64> = if quick {
        vec![1e-3]
    } else {
        vec![1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6]
    };
    let rigid = crate::rigid::sphere_spin(n)?;
    report.metric(format!("rigid sphere, {n}³: ω/(γ̇/2)"), rigid, "-");
    report.case = json!({
        "grid": n, "box": 8.0, "walls": "±4, moving ±4γ̇", "reynolds": 0.1, "radius": RADIUS,
        "vertices": VERTICES, "dt": dt, "steps": STEPS, "kernel": "peskin4",
        "coupling": "dlm, fluid_response = full, membrane_step = bdf2, density_ratio = 1",
        "capillary_numbers": cas,
    });
    let mut rows = Vec::new();
    let mut points = Vec::new();
    // The stiff point of the linearity check (quick: 1e-3).
    let ca_lin = if quick { 1e-3 } else { 1e-4 };
    let mut at_lin = None;
    for &ca in &cas {
        let ks = MU * 1.0 * RADIUS / ca;
        let steps = if ca < 1e-5 {
            40
        } else if quick {
            QUICK_STEPS
        } else {
            STEPS
        };
        let r = capsule_spin(n, ks, 1.0, dt, steps, MAIN_MESH);
        if ca == ca_lin {
            at_lin = r.clone().ok();
        }
        if ca <= 1e-5 {
            let short = capsule_spin(n, ks, 1.0, CASE_DT, 40, MAIN_MESH);
            report.check_ge(
                format!(
                    "Ca = {ca:.0e}: 40 steps of the case's Δt = {CASE_DT} without a solver failure"
                ),
                short.is_ok() as u8 as f64,
                1.0,
            );
            if let Ok(s) = short {
                report.metric(
                    format!("Ca = {ca:.0e}, Δt = {CASE_DT}: Krylov iterations per step"),
                    s.krylov_per_step,
                    "",
                );
                report.metric(
                    format!("Ca = {ca:.0e}, Δt = {CASE_DT}: wall s per step"),
                    s.seconds_per_step,
                    "s",
                );
            }
        }
        report.check_ge(
            format!("Ca = {ca:.0e}: {steps} steps of Δt = {dt} without a solver failure"),
            r.is_ok() as u8 as f64,
            1.0,
        );
        match r {
            Ok(s) => {
                if (1e-5..=1e-3).contains(&ca) {
                    report.check_rel(
                        format!("Ca = {ca:.0e}: ω/(γ̇/2) vs the rigid sphere on the same grid"),
                        s.spin,
                        rigid,
                        0.01,
                    );
                } else {
                    report.metric(format!("Ca = {ca:.0e}: ω/(γ̇/2) (informative)"), s.spin, "-");
                }
                points.push((ca, s.spin));
                rows.push(vec![
                    format!("{ca:.0e}"),
                    format!("{ks:.3e}"),
                    format!("{:.4}", s.spin),
                    format!("{:+.2} %", 100.0 * (s.spin / rigid - 1.0)),
                    format!("{:.1e}", s.deformation),
                    format!("{:.1}", s.krylov_per_step),
                    format!("{:.3}", s.seconds_per_step),
                ]);
            }
            Err(why) => rows.push(vec![
                format!("{ca:.0e}"),
                format!("{ks:.3e}"),
                format!("failed: {}", why.chars().take(160).collect::<String>()),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
            ]),
        }
    }
    // The stiff capsule at the fluid's own Δt (full run).
    if !quick {
        let ca = 1e-4;
        let r = capsule_spin(n, MU * RADIUS / ca, 1.0, FLUID_DT, FLUID_STEPS, MAIN_MESH);
        report.check_ge(
            format!(
                "Ca = {ca:.0e} at the fluid's Δt = {FLUID_DT} (walls' CFL 0.8): {FLUID_STEPS} steps without a solver failure"
            ),
            r.is_ok() as u8 as f64,
            1.0,
        );
        if let Ok(s) = &r {
            report.check_rel(
                format!(
                    "Ca = {ca:.0e}, Δt = {FLUID_DT}: ω/(γ̇/2) vs the rigid sphere on the same grid"
                ),
                s.spin,
                rigid,
                0.01,
            );
            report.metric(
                format!("Ca = {ca:.0e}, Δt = {FLUID_DT}: Krylov iterations per step"),
                s.krylov_per_step,
                "",
            );
            report.metric(
                format!("Ca = {ca:.0e}, Δt = {FLUID_DT}: wall s per step"),
                s.seconds_per_step,
                "s",
            );
        }
    }
    // The hold-out: another size (full run).
    if !quick {
        let shape = CapsuleMesh {
            radius: HOLD_OUT_RADIUS,
            vertices: HOLD_OUT_VERTICES,
            relaxed: true,
        };
        let a = HOLD_OUT_RADIUS;
        let ca = HOLD_OUT_CA;
        let ks = MU * a / ca;
        let rigid_a = crate::rigid::sphere_spin_of(n, a)?;
        report.metric(
            format!("hold-out: rigid sphere of radius {a}, {n}³: ω/(γ̇/2)"),
            rigid_a,
            "-",
        );
        let r = capsule_spin(n, ks, 1.0, dt, STEPS, shape);
        report.check_ge(
            format!("hold-out (radius {a}, Ca = {ca:.0e}): {STEPS} steps without a solver failure"),
            r.is_ok() as u8 as f64,
            1.0,
        );
        if let Ok(s) = &r {
            report.check_rel(
                format!(
                    "hold-out (radius {a}, Ca = {ca:.0e}): ω/(γ̇/2) vs the rigid sphere of its radius on the same grid"
                ),
                s.spin,
                rigid_a,
                0.01,
            );
            report.tables.push(Table {
                title: format!(
                    "Hold-out: a capsule of radius {a} ({HOLD_OUT_VERTICES} vertices, relaxed start) at Ca = {ca:.0e}, {n}³, set before any run of it"
                ),
                header: [
                    "radius",
                    "k_s",
                    "ω/(γ̇/2)",
                    "rigid sphere of that radius",
                    "vs rigid",
                    "max |r − a|/a",
                    "Krylov / step",
                    "wall s / step",
                ]
                .map(String::from)
                .to_vec(),
                rows: vec![vec![
                    format!("{a}"),
                    format!("{ks:.3e}"),
                    format!("{:.4}", s.spin),
                    format!("{rigid_a:.4}"),
                    format!("{:+.2} %", 100.0 * (s.spin / rigid_a - 1.0)),
                    format!("{:.1e}", s.deformation),
                    format!("{:.1}", s.krylov_per_step),
                    format!("{:.3}", s.seconds_per_step),
                ]],
            });
        }
    }
    // Stokes linearity at a stiff point: ω/γ̇ at two shear rates, same k_s.
    let ks = MU * RADIUS / ca_lin;
    let lin = [
        at_lin.ok_or_else(|| "no run at the linearity point".to_string()),
        capsule_spin(
            n,
            ks,
            0.5,
            dt,
            if quick { QUICK_STEPS } else { STEPS },
            MAIN_MESH,
        ),
    ];
    if let [Ok(a), Ok(b)] = &lin {
        report.check_rel(
            format!("Stokes linearity, k_s = {ks:.0e}: ω/γ̇ at γ̇ = 0.5 vs γ̇ = 1 (Re_p 0.05, 0.1)"),
            b.spin,
            a.spin,
            0.005,
        );
    } else {
        report.check_ge(
            format!("Stokes linearity, k_s = {ks:.0e}: both runs completed"),
            0.0,
            1.0,
        );
    }
    let main_table = Table {
        title: format!(
            "Capsule in shear on {n}³ ({VERTICES} vertices, relaxed start; γ̇ = 1, Δt = {dt}, {STEPS} steps; Ca = 1e-6: 40), rigid sphere ω/(γ̇/2) = {rigid:.4}"
        ),
        header: vec![
            "Ca".into(),
            "k_s".into(),
            "ω/(γ̇/2)".into(),
            "vs rigid".into(),
            "max |r − a|/a".into(),
            "Krylov / step".into(),
            "wall s / step".into(),
        ],
        rows,
    };
    report.tables.push(main_table);
    if !quick {
        mechanism_table(&mut report, n, dt, rigid, lin[0].as_ref().ok())?;
    }
    report.plots.push(Plot {
        title: "Capsule spin vs capillary number".into(),
        x_label: "Ca".into(),
        y_label: "ω/(γ̇/2)".into(),
        log_x: true,
        log_y: false,
        series: vec![
            Series::points(
                "capsule (dlm, full response)",
                points.iter().map(|p| p.0).collect(),
                points.iter().map(|p| p.1).collect(),
            ),
            Series::line(
                "rigid sphere, same grid",
                cas.clone(),
                cas.iter().map(|_| rigid).collect(),
            ),
        ],
    });
    report.notes.push(
        "Chosen before these runs, on Ca = 3.3e-4 runs of cases/capsule-shear.toml (Re = 0.1, 32³): the \
         membrane resolution. With 1000 vertices (edge ≈ 0.45 h) the capsule spun 1.4 % below the rigid \
         sphere, with 300 (edge ≈ 0.8 h) 0.4 %: markers much denser than h thicken the immersed \
         surface. Δt is the issue's (0.0025); the global area and volume moduli are the case file's."
            .into(),
    );
    report.notes.push(NOTE_AFTER_RESULTS.into());
    report.notes.push(NOTE_MESH.into());
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What broke: the monolithic solve started from the fluid-following guess alone, whose
    /// shear strain γ̇Δt a membrane of k_s = 1e6 (Ca = 1e-5) resists with forces ∝ k_s:
    /// max|G| = 4.8e4 grid spacings on the first step and 18 Newton iterations with these
    /// 120 vertices (with 300, the line search failed there). With the rigid guess: 1.6 and 5.
    #[test]
    fn stiff_capsule_first_step_starts_near_its_rigid_motion() {
        let shape = CapsuleMesh {
            relaxed: false,
            ..MAIN_MESH
        };
        let (mut solver, mut state, _) = capsule_in_shear(32, 1e6, 1.0, shape).unwrap();
        let st = solver.step(&mut state, DT).unwrap();
        assert!(
            st.newton_history[0] < 5.0,
            "first residual {:?}",
            st.newton_history
        );
        assert!(st.newton_iterations <= 6, "{} Newton", st.newton_iterations);
    }

    /// The relaxed start is the membrane's equilibrium: no nodal force above the tolerance,
    /// and it differs from the generated mesh (which is not one).
    #[test]
    fn relaxed_capsule_starts_in_equilibrium() {
        let (solver, state, _) = capsule_in_shear(16, 1e5, 1.0, MAIN_MESH).unwrap();
        let x = &state.cells[0].x;
        let mut f = vec![Vec3::ZERO; x.len()];
        solver.cells()[0].add_forces(x, &mut f);
        let worst = f.iter().map(|v| v.length()).fold(0.0, f64::max);
        assert!(worst <= RELAX_FORCE, "largest nodal force {worst:e}");
        let generated = generate::sphere(VERTICES, RADIUS).unwrap();
        let moved = x
            .iter()
            .zip(generated.vertices())
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f64::max);
        assert!(
            moved > 1e-4,
            "relaxation moved the vertices by {moved:e} only"
        );
    }
}
