//! `cellflow validate sedimentation`: a free rigid sphere sedimenting in a fully periodic
//! box, i.e. a simple cubic array of spheres, against the drag of Hasimoto (1959) in the
//! form of Sangani & Acrivos (1982).
//!
//! **Equations** (solver units, unit density). The fluid obeys
//! `∂u/∂t + ∇p − ν∇²u = g + λ`, `∇·u = 0` with `ν = 1/Re`
//! ([`cellflow_core::fluid::stepper`]); with unit density the dynamic viscosity is
//! `µ = ν = 1/Re`. The rigid sphere (radius `a`, [`cellflow_core::coupling::RigidBody`],
//! density ratio 1, so massless beyond the fluid it displaces) carries the external force
//! `F = (0, 0, −F₀)` ([`cellflow_core::coupling::RigidMotion::Free`], torque 0). Its
//! constraint points exert `Σ Λ_k = F` on the fluid (force balance of
//! [`cellflow_core::coupling::rigid`]), so the fluid's momentum grows by `F + g L³` per unit
//! time; the uniform body force `g = −F/L³ = (0, 0, +F₀/L³)` (per unit volume, applied on
//! every face of the grid, inside the sphere too) makes the net force on the periodic box
//! zero and keeps the box-mean velocity at zero. In the sphere's frame this is Stokes flow
//! through a fixed simple cubic array driven by the mean pressure gradient `G = F₀/L³`
//! (the part of `g` inside the body acts on the rigid interior and reaches the body, as the
//! mean pressure gradient's force on the sphere does in the real array), with superficial
//! velocity `U` (the sphere's velocity relative to the box mean). The drag coefficient
//!
//! ```text
//! K(φ) = F₀ / (6π µ a U),      φ = (4/3) π a³ / L³
//! ```
//!
//! is that of Hasimoto's periodic array, as a series in `φ^{1/3}` (Hasimoto, J. Fluid Mech.
//! 5, 317, 1959; the higher terms from Sangani & Acrivos, Int. J. Multiphase Flow 8, 343,
//! 1982, simple cubic array):
//!
//! ```text
//! 1/K = 1 − 1.7601 φ^{1/3} + φ − 1.5593 φ² + 3.9799 φ^{8/3} − 3.0734 φ^{10/3} + …
//! ```
//!
//! The coefficients were not found in the stored literature (neither paper's text is
//! there); the series is checked instead (a unit test below) against the exact multipole
//! results of Zick & Homsy (J. Fluid Mech. 115, 13, 1982, Table 2, simple cubic, as
//! reproduced in Basilisk's `src/test/spheres.c`): K = 2.008, 2.810, 4.292 at φ = 0.027,
//! 0.064, 0.125, against the series' 2.0077, 2.8101, 4.2894 (−0.014 %, +0.004 %,
//! −0.06 %). The volume fractions the flow sees here are φ_h ≤ 0.10, inside that range, so
//! the reference is good to better than 0.1 %; the report also states the size of the last
//! term kept at each point (0.34 % of `1/K` at φ_h = 0.09, an overestimate of the
//! truncation error by that comparison). The definitions are Zick & Homsy's (their eq. 4.2
//! as that Basilisk test applies it): K relates the whole-cell force `G L³` (`G` the mean
//! pressure gradient) to the superficial velocity (the interstitial mean times 1 − φ),
//! which in this set-up are `F₀` and the sphere's velocity relative to the box mean.
//!
//! **Hydrodynamic radius.** The grid sees the kernel-spread marker shell as a sphere of a
//! radius `a_h ≠ a`. Hasimoto's formula holds for the sphere the flow sees, so it is used
//! with `a_h` throughout, `φ_h = (4/3)π a_h³/L³`. The prediction that can fail: `a_h` is
//! calibrated on ONE box (the most dilute, L = 8) from its measured U by solving
//! `6π µ a_h U K(φ_h) = F₀` (bisection; the left side grows with `a_h`), then the sphere
//! velocity at the other volume fractions, at the same grid spacing `h` (L and the cell
//! count change together), is PREDICTED as `U = F₀ / (6π µ a_h K(φ_h))` and each measured
//! U must be within 2 % of it (the issue's target: the periodic-array correction at three
//! volume fractions within 2 %). The correction itself is large (K = 1.6 at φ_h = 0.011,
//! 3.4 at φ_h = 0.09), so 2 % tests it.
//!
//! **Set-up.** Box `[−L/2, L/2]³`, periodic on all three axes, Re = 0.1 (µ = 10), Stokes
//! advection ([`cellflow_core::fluid::stepper::AdvectionScheme::Stokes`]), backward-Euler
//! viscous step, Δt = 0.5 (the slowest mode, k = 2π/L, decays by `1/(1 + Δt ν k²)` ≤ 1/4
//! per step at L = 8), 30 steps from rest; sphere of radius 1 at the centre, mesh edge
//! ≈ 0.7 h (as [`crate::rigid::sphere_spin`]), constraint points 1.3 h apart (the default),
//! coupling `dlm` with density ratio 1. F₀ = 6π µ a · 10⁻³ (an isolated sphere would move
//! at 10⁻³: the particle Reynolds number Re·U·a ≤ 10⁻⁴, and the sphere moves less than
//! 0.1 h over the run, so its position relative to the grid does not change). Measured: U
//! from the rigid pose between the last two steps
//! ([`cellflow_core::coupling::RigidBody::pose`]), minus the box-mean fluid velocity; the
//! change of U over the last 5 steps (steady state: ≤ 1e-4 relative); ‖ω‖ a / U and the
//! lateral velocity over U (≤ 1e-3: a sphere has no reason to turn or drift sideways, so
//! these bound the asymmetry of the discrete body); the box-mean velocity over U (≤ 1e-3:
//! the net force is zero; the mean mode is not damped by viscosity, so the mean velocity
//! integrates any force-balance error of the constraint solve over the run, and the report
//! also gives the net force it implies, `⟨w⟩ L³ / (F₀ t)`); the rigidity of the marker
//! positions (≤ 1e-9).
//!
//! **Runs.** Criteria: Peskin's 4-point kernel (the rigid cells' policy) at h = 0.2, L = 8,
//! 6, 4.8, 4 (n = 40, 30, 24, 20; φ = 0.0082, 0.019, 0.038, 0.065) and at h = 0.25, L = 8,
//! 6, 5, 4 (n = 32, 24, 20, 16), L = 8 calibrated in each, the others predicted; Stokes
//! linearity: U/F₀ at 2F₀ equals U/F₀ at F₀ within 0.5 % (L = 4, 20³). Informative only:
//! the same calibration and predictions for the cosine and 3-point kernels at h = 0.2, and
//! `(a_h − a)/h` for the three kernels at a/h = 4, 5, 6, 8 (n = 32, 40, 48, 64 in the
//! L = 8 box). Quick run (`cargo test`): Peskin 4 at h = 0.25, L = 8 (calibration) and
//! L = 5 (φ = 0.034, prediction), linearity at L = 5.

use cellflow_core::coupling::{
    CellMechanics, CoupledSolver, CoupledState, CouplingParams, Kernel, RigidBody, RigidMotion,
};
use cellflow_core::fluid::bc::FluidBoundaries;
use cellflow_core::fluid::stepper::{
    AdvectionScheme, FluidParams, FluidSolver, FluidState, ViscousScheme,
};
use cellflow_core::grid::{Grid, Topology};
use cellflow_core::membrane::generate;
use cellflow_core::Vec3;
use serde_json::json;

use crate::report::{Plot, Report, Series, Table};

const PI: f64 = std::f64::consts::PI;
/// Reynolds number of the box (µ = 1/Re).
pub const REYNOLDS: f64 = 0.1;
/// Sphere radius.
const RADIUS: f64 = 1.0;
/// Time step and steps per run (module docs).
const DT: f64 = 0.5;
const STEPS: usize = 30;
/// Steps over which the steady state is judged.
const TAIL: usize = 5;
/// The isolated-sphere Stokes velocity that sets F₀.
const STOKES_VELOCITY: f64 = 1e-3;

/// What was chosen or changed after results were seen (in every report).
const NOTE_AFTER_RESULTS: &str = "Chosen or changed after results were seen: the quick run \
     (Peskin 4, h = 0.25, L = 8 and 5) was run first and passed; after it the full run was \
     extended by the h = 0.25 series' L = 6 and 4 boxes, the cosine4 and roma3 predictions \
     (informative rows), the a/h = 6 and 8 grids of the radius table, and the GMRES column \
     was read from the rigid constraint's own counter. Δt, the step count, F₀, the boxes of \
     the h = 0.2 series, the calibration on the most dilute box and every threshold (2 % for \
     the predictions, the issue's; 0.5 % for linearity; 1e-4 steady state; 1e-3 rotation, \
     drift and mean flow) were fixed before the first run and not changed.";

/// Hasimoto's / Sangani & Acrivos' simple-cubic series: the terms of `1/K(φ)` (module
/// docs), constant first.
pub fn inverse_drag_terms(phi: f64) -> [f64; 6] {
    let c = phi.cbrt();
    [
        1.0,
        -1.7601 * c,
        phi,
        -1.5593 * phi * phi,
        3.9799 * c.powi(8),
        -3.0734 * c.powi(10),
    ]
}

/// The drag coefficient `K(φ) = F/(6πµaU)` of a simple cubic array (module docs).
pub fn drag_coefficient(phi: f64) -> f64 {
    1.0 / inverse_drag_terms(phi).iter().sum::<f64>()
}

/// Volume fraction of a sphere of radius `a` in a cube of side `l`.
pub fn volume_fraction(a: f64, l: f64) -> f64 {
    4.0 / 3.0 * PI * a.powi(3) / l.powi(3)
}

/// Velocity of a sphere of hydrodynamic radius `a` in the periodic box `l` under force `f`
/// (viscosity `mu`): `f / (6πµ a K(φ))`.
pub fn array_velocity(f: f64, mu: f64, a: f64, l: f64) -> f64 {
    f / (6.0 * PI * mu * a * drag_coefficient(volume_fraction(a, l)))
}

/// The hydrodynamic radius: the `a` with `array_velocity(f, mu, a, l) = u`, by bisection on
/// `[0.3, 3]` (times `RADIUS`, and φ ≤ 0.2); `None` if `u` is not bracketed.
pub fn hydrodynamic_radius(f: f64, mu: f64, u: f64, l: f64) -> Option<f64> {
    // 6πµaUK(φ(a)) − f grows with a.
    let g = |a: f64| 6.0 * PI * mu * a * u * drag_coefficient(volume_fraction(a, l)) - f;
    // The bracket: [0.3 a, 3 a], cut where φ reaches 0.2 (the series' range).
    let mut lo = 0.3 * RADIUS;
    let mut hi = (3.0 * RADIUS).min((0.2 * 3.0 / (4.0 * PI)).cbrt() * l);
    if !(g(lo) < 0.0 && g(hi) > 0.0) {
        return None;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if g(mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// One settled sedimentation run.
#[derive(Debug, Clone)]
pub struct Settled {
    /// Box side.
    pub side: f64,
    /// Cells per axis.
    pub cells: usize,
    /// Kernel.
    pub kernel: Kernel,
    /// Force magnitude F₀.
    pub force: f64,
    /// Settling speed −U_z relative to the box-mean fluid velocity, last step.
    pub speed: f64,
    /// |U(last) − U(last − TAIL)| / U.
    pub change: f64,
    /// ‖ω‖ a / U at the last step.
    pub spin: f64,
    /// |U_lateral| / U at the last step.
    pub lateral: f64,
    /// Box-mean fluid velocity (z) over U.
    pub mean_flow: f64,
    /// The net force on the box over F₀, averaged over the run: `⟨w⟩ L³ / (F₀ t)` (the
    /// box-mean velocity integrates it; unit density).
    pub net_force: f64,
    /// Largest | |X_k − g| − |r_k| | / a at the end (rigidity of the markers).
    pub rigidity: f64,
    /// Vertices.
    pub vertices: usize,
    /// GMRES iterations of the rigid constraint per step.
    pub krylov_per_step: f64,
    /// Largest final relative GMRES residual over the steps.
    pub residual: f64,
    /// Wall seconds.
    pub wall: f64,
}

impl Settled {
    /// Grid spacing.
    pub fn h(&self) -> f64 {
        self.side / self.cells as f64
    }
}

/// The fully periodic box of side `side` on `cells`³ centred on the origin, Re = 0.1
/// (µ = 10), Stokes advection, backward Euler, with the uniform body force `body_force`
/// (the one that cancels a body's load, so the box's net force is zero).
pub fn periodic_box(
    side: f64,
    cells: usize,
    body_force: Vec3,
) -> Result<(Grid, FluidSolver), String> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    let grid = Grid::new(
        [cells; 3],
        [side; 3],
        [-0.5 * side; 3],
        [Topology::Periodic; 3],
    )
    .map_err(|x| e(&x))?;
    let fluid = FluidSolver::new(
        grid.clone(),
        FluidBoundaries::no_slip(&grid),
        FluidParams {
            reynolds: REYNOLDS,
            advection: AdvectionScheme::Stokes,
            viscous: ViscousScheme::BackwardEuler,
            body_force,
            ..Default::default()
        },
    )
    .map_err(|x| e(&x))?;
    Ok((grid, fluid))
}

/// The coupled solver of one massless rigid `body` in `fluid` at rest (kernel `kernel`),
/// started at the positions `x0`.
pub(crate) fn one_rigid_body(
    grid: &Grid,
    fluid: FluidSolver,
    body: &RigidBody,
    x0: &[Vec3],
    kernel: Kernel,
) -> Result<(CoupledSolver, CoupledState), String> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    let cells: Vec<Box<dyn CellMechanics>> = vec![Box::new(body.clone())];
    let params = CouplingParams {
        kernel,
        density_ratio: 1.0,
        ..CouplingParams::dlm()
    };
    let solver = CoupledSolver::new(fluid, cells, params).map_err(|x| e(&x))?;
    let mut fs = FluidState::at_rest(grid);
    solver.fluid().prepare(&mut fs);
    let state = solver
        .initial_state(fs, vec![x0.to_vec()])
        .map_err(|x| e(&x))?;
    Ok((solver, state))
}

/// Runs the sphere in the periodic box of side `side` on `cells`³ under `F = (0,0,−force)`
/// (module docs).
pub fn settle(kernel: Kernel, side: f64, cells: usize, force: f64) -> Result<Settled, String> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    let start = std::time::Instant::now();
    // g = −F/L³ with F = (0, 0, −force).
    let (grid, fluid) = periodic_box(side, cells, Vec3::new(0.0, 0.0, force / side.powi(3)))?;
    let h = side / cells as f64;
    let vertices = (1.15 * 4.0 * PI * RADIUS * RADIUS / (0.7 * h).powi(2)).ceil() as usize;
    let mesh = generate::sphere(vertices, RADIUS).map_err(|x| e(&x))?;
    let body = RigidBody::new(
        mesh.vertices(),
        mesh.triangles().to_vec(),
        RigidMotion::Free {
            force: Vec3::new(0.0, 0.0, -force),
            torque: Vec3::ZERO,
        },
    )
    .map_err(|x| e(&x))?;
    let (mut solver, mut state) = one_rigid_body(&grid, fluid, &body, mesh.vertices(), kernel)?;
    let mut history = Vec::with_capacity(STEPS);
    let mut krylov = 0usize;
    let mut residual: f64 = 0.0;
    let mut last = (Vec3::ZERO, Vec3::ZERO, 0.0);
    for step in 0..STEPS {
        let st = solver
            .step(&mut state, DT)
            .map_err(|x| format!("L = {side}, {cells}³, step {}: {x}", step + 1))?;
        krylov += st.rigid_iterations;
        residual = residual.max(st.rigid_residual);
        let c = &state.cells[0];
        let (a, b) = (body.pose(&c.x_prev), body.pose(&c.x));
        let (u, w) = body.velocity_between(&a, &b, DT);
        let mut sum = 0.0;
        state.fluid.u.z.for_each_interior(|_, _, _, v| sum += v);
        let mean = sum / (cells * cells * cells) as f64;
        history.push(mean - u.z);
        last = (u, w, mean);
    }
    let (u, w, mean) = last;
    let speed = history[STEPS - 1];
    let pose = body.pose(&state.cells[0].x);
    let rigidity = state.cells[0]
        .x
        .iter()
        .zip(body.reference())
        .map(|(x, r)| ((*x - pose.centre).length() - r.length()).abs() / RADIUS)
        .fold(0.0, f64::max);
    Ok(Settled {
        side,
        cells,
        kernel,
        force,
        speed,
        change: (speed - history[STEPS - 1 - TAIL]).abs() / speed.abs(),
        spin: w.length() * RADIUS / speed.abs(),
        lateral: (u.x * u.x + u.y * u.y).sqrt() / speed.abs(),
        mean_flow: mean / speed.abs(),
        net_force: mean * side.powi(3) / (force * DT * STEPS as f64),
        rigidity,
        vertices,
        krylov_per_step: krylov as f64 / STEPS as f64,
        residual,
        wall: start.elapsed().as_secs_f64(),
    })
}

/// One calibration-and-prediction series: a kernel at one `h`, the first box calibrates.
struct Study {
    kernel: Kernel,
    boxes: Vec<(f64, usize)>,
    /// Whether its predictions are criteria (Peskin 4) or only inform (the other kernels).
    checked: bool,
}

/// The runs done so far, so that a (kernel, box, grid) is run once.
struct Runs {
    force: f64,
    done: Vec<Settled>,
}

impl Runs {
    fn get(&mut self, kernel: Kernel, side: f64, cells: usize) -> Result<Settled, String> {
        if let Some(r) = self
            .done
            .iter()
            .find(|r| r.kernel == kernel && r.side == side && r.cells == cells)
        {
            return Ok(r.clone());
        }
        let r = settle(kernel, side, cells, self.force)?;
        self.done.push(r.clone());
        Ok(r)
    }
}

/// `cellflow validate sedimentation`.
pub fn sedimentation(quick: bool) -> Result<Report, String> {
    let start = std::time::Instant::now();
    let mut report = Report::new(
        "sedimentation",
        "A rigid sphere sedimenting in a periodic box: drag vs Hasimoto / Sangani–Acrivos, hydrodynamic radius, Stokes linearity",
        quick,
    );
    let mu = 1.0 / REYNOLDS;
    let f0 = 6.0 * PI * mu * RADIUS * STOKES_VELOCITY;
    let main_boxes = vec![(8.0, 40), (6.0, 30), (4.8, 24), (4.0, 20)];
    let studies: Vec<Study> = if quick {
        vec![Study {
            kernel: Kernel::Peskin4,
            boxes: vec![(8.0, 32), (5.0, 20)],
            checked: true,
        }]
    } else {
        vec![
            Study {
                kernel: Kernel::Peskin4,
                boxes: main_boxes.clone(),
                checked: true,
            },
            Study {
                kernel: Kernel::Peskin4,
                boxes: vec![(8.0, 32), (6.0, 24), (5.0, 20), (4.0, 16)],
                checked: true,
            },
            Study {
                kernel: Kernel::Cosine4,
                boxes: main_boxes.clone(),
                checked: false,
            },
            Study {
                kernel: Kernel::Roma3,
                boxes: main_boxes.clone(),
                checked: false,
            },
        ]
    };
    let ladder: Vec<(f64, usize)> = if quick {
        vec![]
    } else {
        vec![(8.0, 32), (8.0, 40), (8.0, 48), (8.0, 64)]
    };
    report.case = json!({
        "box": "periodic cube [−L/2, L/2]³", "reynolds": REYNOLDS, "viscosity": mu,
        "radius": RADIUS, "advection": "stokes", "viscous": "backward-euler",
        "dt": DT, "steps": STEPS, "force": [0.0, 0.0, -f0],
        "body_force": "g = −F/L³ = (0, 0, F₀/L³)",
        "main_kernel": "peskin4", "coupling": "dlm, density_ratio = 1, rigid_spacing 1.3 h",
        "mesh_edge": "≈ 0.7 h",
        "studies": studies.iter().map(|s| json!({
            "kernel": s.kernel.name(), "criteria": s.checked,
            "boxes": s.boxes.iter().map(|b| json!({"side": b.0, "cells": b.1,
                "h": b.0 / b.1 as f64, "phi": volume_fraction(RADIUS, b.0)})).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "radius_ladder": ladder.iter().map(|b| json!({"side": b.0, "cells": b.1})).collect::<Vec<_>>(),
    });
    let mut runs = Runs {
        force: f0,
        done: Vec::new(),
    };
    let mut rows = Vec::new();
    let mut plots_series = Vec::new();
    let mut error_series = Vec::new();
    for (si, study) in studies.iter().enumerate() {
        let set: Vec<Settled> = study
            .boxes
            .iter()
            .map(|&(l, n)| runs.get(study.kernel, l, n))
            .collect::<Result<_, _>>()?;
        let cal = &set[0];
        let h = cal.h();
        let tag = format!("{}, h = {h}", study.kernel.name());
        let a_h = hydrodynamic_radius(f0, mu, cal.speed, cal.side)
            .ok_or_else(|| format!("{tag}: no hydrodynamic radius for U = {}", cal.speed))?;
        report.metric(
            format!("{tag}: calibrated a_h (L = {})", cal.side),
            a_h,
            "-",
        );
        let (mut px, mut pm, mut pp) = (Vec::new(), Vec::new(), Vec::new());
        for (i, r) in set.iter().enumerate() {
            let phi = volume_fraction(RADIUS, r.side);
            let phi_h = volume_fraction(a_h, r.side);
            let pred = array_velocity(f0, mu, a_h, r.side);
            let nominal = array_velocity(f0, mu, RADIUS, r.side);
            let k_meas = f0 / (6.0 * PI * mu * a_h * r.speed);
            let last_term = inverse_drag_terms(phi_h)[5].abs() * drag_coefficient(phi_h);
            let role = if i == 0 { "calibration" } else { "prediction" };
            if i > 0 {
                let name = format!(
                    "{tag}, L = {} (φ_h = {phi_h:.4}): U vs Hasimoto with the calibrated a_h (prediction)",
                    r.side
                );
                if study.checked {
                    report.check_rel(name, r.speed, pred, 0.02);
                } else {
                    report.metric(format!("{name}, informative"), r.speed / pred - 1.0, "-");
                }
            }
            if study.checked {
                report.check_le(
                    format!(
                        "{tag}, L = {}: steady state, ‖ΔU‖/U over the last {TAIL} steps",
                        r.side
                    ),
                    r.change,
                    1e-4,
                );
                report.check_le(
                    format!("{tag}, L = {}: ‖ω‖ a / U (no rotation)", r.side),
                    r.spin,
                    1e-3,
                );
                report.check_le(
                    format!("{tag}, L = {}: lateral velocity / U", r.side),
                    r.lateral,
                    1e-3,
                );
                report.check_le(
                    format!(
                        "{tag}, L = {}: box-mean fluid velocity / U (net force zero)",
                        r.side
                    ),
                    r.mean_flow.abs(),
                    1e-3,
                );
                report.check_le(
                    format!(
                        "{tag}, L = {}: marker rigidity max ‖X − g‖ − ‖r‖ over a",
                        r.side
                    ),
                    r.rigidity,
                    1e-9,
                );
            }
            if si == 0 {
                report.metric(
                    format!("{tag}, L = {}: particle Reynolds number Re·U·a", r.side),
                    REYNOLDS * r.speed * RADIUS,
                    "-",
                );
                report.metric(
                    format!(
                        "{tag}, L = {}: series' last term kept, relative to 1/K",
                        r.side
                    ),
                    last_term,
                    "-",
                );
            }
            px.push(phi_h);
            pm.push(k_meas);
            pp.push(100.0 * (r.speed / pred - 1.0));
            rows.push(vec![
                study.kernel.name().to_string(),
                format!("{h}"),
                format!("{}", r.side),
                format!("{}³", r.cells),
                format!("{phi:.4}"),
                format!("{phi_h:.4}"),
                role.into(),
                format!("{a_h:.4}"),
                format!("{:.5e}", r.speed),
                format!("{pred:.5e}"),
                format!("{:+.2} %", 100.0 * (r.speed / pred - 1.0)),
                format!("{:+.2} %", 100.0 * (r.speed / nominal - 1.0)),
                format!("{k_meas:.4}"),
                format!("{:.1e}", r.change),
                format!("{:.1e}", r.spin),
                format!("{:.1e}", r.mean_flow),
                format!("{:.1e}", r.net_force),
                format!("{:.1}", r.krylov_per_step),
                format!("{:.1e}", r.residual),
                format!("{:.1}", r.wall),
            ]);
        }
        plots_series.push(Series::points(tag.clone(), px.clone(), pm));
        error_series.push(Series::points(tag, px, pp));
    }
    report.tables.push(Table {
        title: "Settling speed: a_h calibrated on the first box of each kernel and h, the others predicted (criteria: peskin4; cosine4 and roma3 inform)".into(),
        header: [
            "kernel",
            "h",
            "L",
            "grid",
            "φ (a = 1)",
            "φ_h",
            "role",
            "a_h",
            "U measured",
            "U Hasimoto (a_h)",
            "measured vs predicted",
            "vs Hasimoto at a = 1",
            "K measured (a_h)",
            "‖ΔU‖/U last 5",
            "‖ω‖a/U",
            "mean flow / U",
            "net force / F₀",
            "GMRES / step",
            "GMRES residual (max)",
            "wall (s)",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    });
    // Stokes linearity: U/F at 2F₀ vs F₀ in the densest box of the first study.
    let &(ll, ln) = studies[0].boxes.last().ok_or("no boxes")?;
    let base = runs.get(Kernel::Peskin4, ll, ln)?;
    let double = settle(Kernel::Peskin4, ll, ln, 2.0 * f0)?;
    report.check_rel(
        format!("Stokes linearity, peskin4, L = {ll}, {ln}³: U/F at 2F₀ vs at F₀"),
        double.speed / double.force,
        base.speed / base.force,
        0.005,
    );
    report.metric(
        "linearity run: particle Reynolds number Re·U·a at 2F₀",
        REYNOLDS * double.speed * RADIUS,
        "-",
    );
    // Hydrodynamic radius per kernel and h (informative).
    let mut radius_rows = Vec::new();
    let mut radius_series = Vec::new();
    for kernel in Kernel::ALL {
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for &(l, n) in &ladder {
            let r = runs.get(kernel, l, n)?;
            let ah = hydrodynamic_radius(f0, mu, r.speed, l);
            let hh = r.h();
            let rel = ah.map_or(f64::NAN, |v| (v - RADIUS) / hh);
            report.metric(
                format!(
                    "{}, L = {l}, a/h = {:.2}: (a_h − a)/h (informative)",
                    kernel.name(),
                    RADIUS / hh
                ),
                rel,
                "-",
            );
            xs.push(RADIUS / hh);
            ys.push(rel);
            radius_rows.push(vec![
                kernel.name().to_string(),
                format!("{hh:.4}"),
                format!("{:.2}", RADIUS / hh),
                format!("{n}³"),
                r.vertices.to_string(),
                format!("{:.5e}", r.speed),
                ah.map_or("—".into(), |v| format!("{v:.4}")),
                format!("{rel:+.3}"),
                format!("{:.1e}", r.change),
                format!("{:.1}", r.wall),
            ]);
        }
        if !xs.is_empty() {
            radius_series.push(Series::points(kernel.name(), xs, ys));
        }
    }
    if !radius_rows.is_empty() {
        report.tables.push(Table {
            title: "Hydrodynamic radius per kernel and grid, L = 8 (informative: no criterion)"
                .into(),
            header: [
                "kernel",
                "h",
                "a/h",
                "grid",
                "vertices",
                "U measured",
                "a_h",
                "(a_h − a)/h",
                "‖ΔU‖/U last 5",
                "wall (s)",
            ]
            .map(String::from)
            .to_vec(),
            rows: radius_rows,
        });
    }
    let phis: Vec<f64> = (1..=50).map(|i| 0.002 * i as f64).collect();
    plots_series.push(Series::line(
        "Hasimoto / Sangani–Acrivos",
        phis.clone(),
        phis.iter().map(|&p| drag_coefficient(p)).collect(),
    ));
    report.plots.push(Plot {
        title: "Drag coefficient K = F₀/(6πµ a_h U) against φ_h".into(),
        x_label: "φ_h".into(),
        y_label: "K".into(),
        log_x: false,
        log_y: false,
        series: plots_series,
    });
    let ends = vec![0.0, 0.1];
    error_series.push(Series::line("+2 %", ends.clone(), vec![2.0, 2.0]));
    error_series.push(Series::line("−2 %", ends, vec![-2.0, -2.0]));
    report.plots.push(Plot {
        title: "Measured U over predicted U − 1 (first point calibrated)".into(),
        x_label: "φ_h".into(),
        y_label: "%".into(),
        log_x: false,
        log_y: false,
        series: error_series,
    });
    if !radius_series.is_empty() {
        report.plots.push(Plot {
            title: "Hydrodynamic radius (a_h − a)/h, L = 8".into(),
            x_label: "a/h".into(),
            y_label: "(a_h − a)/h".into(),
            log_x: false,
            log_y: false,
            series: radius_series,
        });
    }
    report.notes.push(format!(
        "Reference: 1/K = 1 − 1.7601 φ^(1/3) + φ − 1.5593 φ² + 3.9799 φ^(8/3) − 3.0734 φ^(10/3) \
         (Hasimoto 1959; Sangani & Acrivos 1982, simple cubic), used with the hydrodynamic \
         radius a_h (φ_h). It reproduces Zick & Homsy's (1982) K = 2.008 at φ = 0.027 and 2.810 \
         at φ = 0.064 to 0.02 % and 4.292 at φ = 0.125 to 0.06 %. Calibrated: a_h on the first (L = 8) box of each kernel and h \
         only; every other U is a prediction. Force F = (0, 0, −F₀), F₀ = 6πµa·{STOKES_VELOCITY:e}, \
         µ = 1/Re = {mu}; fluid body force g = −F/L³."
    ));
    report.notes.push(
        "Informative only (no criterion): the cosine4 and roma3 predictions, the \
         hydrodynamic-radius table and plot, the comparison with Hasimoto at the nominal radius \
         a = 1, the particle Reynolds numbers and the series' last term."
            .into(),
    );
    report.notes.push(NOTE_AFTER_RESULTS.into());
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The series against Zick & Homsy's (1982, Table 2) exact simple-cubic drag.
    #[test]
    fn hasimoto_series_matches_zick_homsy() {
        for (phi, k) in [(0.027, 2.008), (0.064, 2.810), (0.125, 4.292)] {
            let rel = drag_coefficient(phi) / k - 1.0;
            assert!(rel.abs() < 1e-3, "φ = {phi}: K = {}", drag_coefficient(phi));
        }
    }

    /// The bisection inverts `array_velocity`.
    #[test]
    fn hydrodynamic_radius_inverts_the_array_velocity() {
        for (a, l) in [(1.1, 8.0), (1.05, 4.0), (0.9, 6.0)] {
            let u = array_velocity(2.0, 10.0, a, l);
            let back = hydrodynamic_radius(2.0, 10.0, u, l).unwrap();
            assert!((back - a).abs() < 1e-10, "{a} {l}: {back}");
        }
    }
}
