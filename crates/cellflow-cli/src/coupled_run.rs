//! `cellflow run` for cases with `[[cells]]`: the coupled fluid–membrane loop, and the cell
//! part of `cellflow check`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use cellflow_core::coupling::CoupledSolver;
use cellflow_core::membrane::MembraneModel;
use cellflow_io::cells::BendingName;
use cellflow_io::config::{ResolvedCase, UnitSystem};
use cellflow_io::run_output::OutputScales;

use crate::health::Guard;
use crate::restart::Start;

/// Output scales of a case (solver units → µm, µm/s, Pa, s; identity if dimensionless).
pub fn output_scales(rc: &ResolvedCase) -> OutputScales {
    if rc.file.case.units == UnitSystem::Dimensionless {
        OutputScales::identity()
    } else {
        OutputScales {
            length: rc.length_scale * 1e6,
            velocity: rc.velocity_scale * 1e6,
            pressure: rc.density * rc.velocity_scale * rc.velocity_scale,
            time: rc.derived.time_scale,
        }
    }
}

/// The progress bar of a run.
pub fn progress_bar(steps: u64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(steps);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} steps  {per_sec}  ETA {eta}  {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// Prints the closing line of a run.
pub fn print_done(steps: u64, start: std::time::Instant) {
    let s = start.elapsed().as_secs_f64();
    println!(
        "done: {steps} steps in {s:.2} s ({:.1} steps/s)",
        steps as f64 / s
    );
}

/// Smallest grid spacing over the non-flat axes.
pub fn min_spacing(grid: &cellflow_core::grid::Grid) -> f64 {
    grid.h()
        .iter()
        .zip(grid.topology())
        .filter(|(_, t)| *t != cellflow_core::grid::Topology::Flat)
        .map(|(h, _)| *h)
        .fold(f64::INFINITY, f64::min)
}

/// Builds the coupled solver of a resolved case with cells.
pub fn build_solver(rc: &ResolvedCase, case: &Path) -> Result<CoupledSolver, String> {
    cellflow_io::solver::build_coupled_solver(rc).map_err(|e| format!("{}: {e}", case.display()))
}

/// Prints the cells and the coupling of a case (`cellflow check`).
pub fn print_cells(rc: &ResolvedCase) {
    if rc.cells.is_empty() {
        return;
    }
    let c = &rc.coupling;
    println!(
        "# coupling         {} (kernel {}, density ratio {}, ΔV = {:.4} h a0, extrapolated predictor {}, Newton tolerance {:.1e} h)",
        c.scheme.name(),
        c.kernel.name(),
        c.density_ratio,
        c.volume_factor,
        c.extrapolate,
        c.newton.tolerance
    );
    let dimless = rc.file.case.units == UnitSystem::Dimensionless;
    let [lu, au, vu, tu, eu, fu] = if dimless {
        [""; 6]
    } else {
        [" um", " um^2", " um^3", " pN/um", " pN*um", " pN"]
    };
    let explicit = rc.file.cells.len();
    for (i, cell) in rc.cells.iter().enumerate() {
        if i > explicit {
            // Packed cells share one shape and membrane: the first stands for all.
            continue;
        }
        if i == explicit && rc.packing.is_some() {
            println!(
                "# cells {i}..{}      packed (shape and membrane of cell {i}):",
                rc.cells.len() - 1
            );
        }
        if let Some(motion) = cell.rigid {
            println!(
                "# cell {i}           rigid, {} vertices, {}",
                cell.mesh.vertex_count(),
                match motion {
                    cellflow_core::coupling::RigidMotion::Free { force, torque } =>
                        format!("free (external force {force}, torque {torque}, solver units)"),
                    cellflow_core::coupling::RigidMotion::Prescribed {
                        velocity,
                        angular_velocity,
                    } => format!(
                        "prescribed (velocity {velocity}, angular velocity {angular_velocity}, solver units)"
                    ),
                }
            );
            continue;
        }
        match MembraneModel::from_mesh(&cell.mesh, &cell.parameters) {
            Ok(m) => {
                let s = m.summary();
                let p = &s.parameters;
                let sp = &s.springs;
                println!(
                    "# cell {i}           {} vertices, area {:.4}{au}, volume {:.4}{vu}, mean edge {:.4}{lu}",
                    s.vertices, s.reference_area, s.reference_volume, s.mean_rest_length
                );
                println!(
                    "#   moduli         mu0 = {:.4e}{tu}, k_c = {:.4e}{eu}, k_t = {:.4e}{tu}, k_s = {:.4e}{tu}, k_v = {:.4e}{}, bending {}",
                    p.shear_modulus,
                    p.bending_modulus,
                    p.local_area_modulus,
                    p.global_area_modulus,
                    p.volume_modulus,
                    if dimless { "" } else { " pN/um^2" },
                    match cell.bending {
                        BendingName::LevelSet if p.bending_modulus > 0.0 => "level-set",
                        BendingName::Off => "off",
                        _ => s.bending_model.unwrap_or("off"),
                    }
                );
                println!(
                    "#   springs        l0 = {:.4e}{lu}, l_max = {:.4e}{lu} (x0 = {:.4}), p = {:.4e}{lu}, k_p = {:.4e}, m = {}, T = {} K",
                    sp.rest_length,
                    sp.max_length,
                    sp.x0,
                    sp.persistence_length,
                    sp.pow_coefficient,
                    sp.exponent,
                    sp.temperature
                );
                println!(
                    "#   solver units   length unit = {:.4e}{lu}, force unit = {:.4e}{fu}",
                    cell.length_unit, cell.force_unit
                );
                if cell.viscosity_ratio != 1.0 {
                    let how = match rc.file.fluid.contrast {
                        cellflow_core::fluid::viscosity::ContrastScheme::Gmres => "fluid.contrast = gmres: the viscous stage is a GMRES solve preconditioned by the direct solver (15–30 iterations of three Helmholtz solves a step, about 20× the λ = 1 step; no time-step bound of its own)",
                        cellflow_core::fluid::viscosity::ContrastScheme::SemiImplicit => "fluid.contrast = semi-implicit (default): m_max ∇² implicit, the rest explicit (about 1.3× the λ = 1 step; unconditionally stable, no time-step bound; lags by about m_max/m_min − 1 steps of the flow's change)",
                    };
                    println!(
                        "#   interior       viscosity ratio λ = {:.4}; {how}",
                        cell.viscosity_ratio
                    );
                }
                let mv = cell.membrane_viscosity;
                if !mv.is_zero() {
                    // The scheme's bounds (cellflow_core::coupling::membrane_viscosity): the
                    // grid scale is implicit; the cell scale needs η_s ≲ 3 (µ_in + µ_out) a.
                    let mu = 1.0 / rc.params.reynolds;
                    let h = rc.grid.h();
                    let h = (h[0] * h[1] * h[2]).cbrt();
                    let a = cellflow_io::config::mean_radius(&cell.positions);
                    let eta = mv.shear + mv.dilatational;
                    let grid_ratio = eta / (mu * cell.viscosity_ratio.min(1.0) * h);
                    let cell_ratio = eta / (mu * (1.0 + cell.viscosity_ratio) * a);
                    println!(
                        "#   membrane visc. η_s = {:.4e}, η_d = {:.4e} (solver units); (η_s + η_d)/(µ_min h) = {grid_ratio:.3} (implicit at the grid scale: the explicit force fails from about 9), (η_s + η_d)/((µ_in + µ_out) a) = {cell_ratio:.3} (the lagged force's bound: 3{})",
                        mv.shear,
                        mv.dilatational,
                        if cell_ratio > 3.0 { "; EXCEEDED: expect the step to diverge" } else { "" }
                    );
                }
            }
            Err(e) => println!("# cell {i}: cannot build the membrane model: {e}"),
        }
    }
    if let Some((c, ca)) =
        cellflow_io::config::stiffest_membrane(&rc.cells, &rc.grid, &rc.boundaries, &rc.params)
    {
        println!(
            "# capillary        Ca = µγ̇a/k_s = {ca:.3e} (cell {c}, the smallest; γ̇ imposed by the walls or the body force, a the mean vertex distance from the centroid)"
        );
    }
    if let Some(p) = &rc.packing {
        println!(
            "# packing          {} cells, volume fraction {:.4}{}, min vertex distance {:.4}{lu} (gap {:.4}{lu}), seed {}, {} attempts",
            p.count,
            p.achieved_fraction,
            p.requested_fraction
                .map(|f| format!(" (requested {f:.4})"))
                .unwrap_or_default(),
            p.min_distance,
            p.gap,
            p.seed,
            p.attempts
        );
        if p.sweeps > 0 {
            println!(
                "#   compression    from {:.3} of full size, {} relaxation sweeps, {:.2} s; checked: no vertex inside another cell",
                p.initial_scale, p.sweeps, p.seconds
            );
        }
    }
    match &rc.contact {
        Some(c) => {
            let h = rc.grid.h();
            let h = (h[0] * h[1] * h[2]).cbrt();
            let lu_m = if dimless { 1.0 } else { rc.length_scale * 1e6 };
            let e_m = c.strength
                * rc.cells
                    .first()
                    .map(|c| c.force_unit * c.length_unit)
                    .unwrap_or(1.0);
            println!(
                "# contact          U = ε (1 − r/r_c)²: ε = {:.4e}{eu} ({:.4e} solver), r_c = {:.4}{lu} ({:.3} h), largest force 2ε/r_c = {:.4e}{fu}, walls {}",
                e_m,
                c.strength,
                c.cutoff * lu_m,
                c.cutoff / h,
                2.0 * e_m / (c.cutoff * lu_m),
                c.walls
            );
        }
        None if rc.cells.len() > 1 => {
            println!("# contact          none: cells may interpenetrate (add a [contact] section)")
        }
        None => {}
    }
}

/// Runs a case with cells.
pub fn run(
    rc: &ResolvedCase,
    path: &Path,
    out: Option<PathBuf>,
    force: bool,
    begin: &Start,
) -> Result<ExitCode, String> {
    let mut solver = build_solver(rc, path)?;
    let mut state = begin.coupled_state(&solver, rc, path)?;
    let scales = output_scales(rc);
    let force_unit_pn = rc.cells.first().map(|c| c.force_unit).unwrap_or(1.0);
    let dir = begin.dir(out, rc);
    let mut run = begin.open_run_dir(&dir, force, rc, scales)?;
    let mut cells_out = begin.open_cell_output(&dir, scales, force_unit_pn)?;
    let nv: usize = rc.cells.iter().map(|c| c.positions.len()).sum();
    println!(
        "cellflow run {}: {} cells ({nv} vertices), coupling {}, {} steps of dt = {:.4e}, Re = {:.4e}, CFL = {:.3}, output in {}",
        path.display(),
        rc.cells.len(),
        rc.coupling.scheme.name(),
        rc.steps,
        rc.dt,
        rc.derived.reynolds,
        rc.derived.cfl,
        dir.display()
    );
    if let Some(line) = begin.describe() {
        println!("{line}");
    }
    if begin.is_fresh() {
        run.fields(solver.fluid(), &state.fluid)?;
        cells_out.write(&solver, &state)?;
        cells_out.diagnostics(&solver, &state, None)?;
    }
    let bar = progress_bar(rc.steps);
    bar.set_position(begin.first_step());
    let start = begin.clock();
    let mut checkpoints = begin.checkpoints(rc, path, &dir)?;
    let every_f = rc.file.output.fields_every;
    let every_d = rc.file.output.diagnostics_every.max(1);
    // Health checks (failed step, non-finite values, CFL, triangles, volume and area) and
    // the reaction to a failure: crate::health.
    let mut guard = Guard::new(rc, &solver, &state, &dir, begin)?;
    for n in begin.first_step() + 1..=rc.steps {
        let stats = match guard.step(&mut solver, &mut state, n) {
            Ok(s) => s,
            Err(issue) => {
                bar.abandon();
                return guard.fail(&issue, &solver, &state, &dir, scales, force_unit_pn);
            }
        };
        bar.set_message(format!(
            "slip {:.1e}  Newton {}  evals {}",
            stats.slip, stats.newton_iterations, stats.residual_evaluations
        ));
        if n % every_d == 0 || n == rc.steps {
            run.diagnostics(&state.fluid, &stats.fluid, start.elapsed().as_secs_f64())?;
            cells_out.diagnostics(&solver, &state, Some(&stats))?;
        }
        if (every_f > 0 && n % every_f == 0) || n == rc.steps {
            run.fields(solver.fluid(), &state.fluid)?;
            cells_out.write(&solver, &state)?;
        }
        if let Some(code) = checkpoints.after_coupled_step(
            n,
            rc.steps,
            &state,
            &rc.grid,
            &cells_out,
            &|| guard.checkpoint_arrays(),
            start,
            &bar,
        )? {
            return Ok(code);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    print_done(rc.steps, start);
    Ok(ExitCode::SUCCESS)
}

/// The time-step bounds of a coupled case, printed by `cellflow check`: the advective one
/// (already enforced when the case is read) and the measured one of the coupled step
/// ([`cellflow_core::coupling::stability`]), probed from the initial state at Δt and 2 Δt.
/// A case whose Δt probes unstable is refused (unless `force`): the step is halved until a
/// probe is stable (at most 6 times) and that step is suggested. A case stable at Δt but not
/// at 2 Δt passes with a warning, since membranes stiffen as they strain and the probe sees
/// only the initial state (measured: the tank-treading case with Crank–Nicolson and
/// Fedosov's moduli probes neutral at 2e-4 s and blows up there after ~480 steps; 4e-4 s
/// probes unstable).
pub fn check_stability(
    rc: &ResolvedCase,
    case: &Path,
    solver: &mut CoupledSolver,
    steps: usize,
    force: bool,
) -> Result<(), String> {
    use cellflow_core::coupling::stability::{
        probe, ProbeOptions, ProbeOutcome, AMPLIFICATION_LIMIT,
    };
    let state = cellflow_io::solver::initial_coupled_state(rc, solver)
        .map_err(|e| format!("{}: {e}", case.display()))?;
    let ts = rc.derived.time_scale;
    let dimless = rc.file.case.units == UnitSystem::Dimensionless;
    let fmt_dt = |dt: f64| {
        if dimless {
            format!("{dt:.4e}")
        } else {
            format!("{:.4e} s", dt * ts)
        }
    };
    let hmin = min_spacing(&rc.grid);
    let uref = rc.derived.cfl * hmin / rc.dt;
    println!(
        "# advective bound  dt <= time.max_cfl h_min / U = {} (U = {:.4e} in solver units: the larger of the velocity scale and the initial amplitude)",
        fmt_dt(rc.file.time.max_cfl * hmin / uref.max(1e-300)),
        uref
    );
    let options = ProbeOptions {
        steps,
        ..ProbeOptions::default()
    };
    let describe = |o: &ProbeOutcome| -> String {
        match &o.failure {
            Some(why) => format!("unstable ({why})"),
            None if o.is_stable() => format!(
                "stable, most negative amplification per step {:.4}",
                o.amplification
            ),
            None => format!(
                "unstable, most negative amplification per step {:.4} (limit {AMPLIFICATION_LIMIT})",
                o.amplification
            ),
        }
    };
    println!(
        "# coupled bound    probed from the initial state ({steps} steps per probe, power iteration on the tangent map minus identity):"
    );
    let at_dt = probe(solver, &state, rc.dt, &options);
    println!("#   dt   = {}: {}", fmt_dt(rc.dt), describe(&at_dt));
    let twice = probe(solver, &state, 2.0 * rc.dt, &options);
    println!("#   2 dt = {}: {}", fmt_dt(2.0 * rc.dt), describe(&twice));
    if at_dt.is_stable() {
        if !twice.is_stable() {
            println!(
                "# warning: the bound lies between dt and 2 dt; the probe sees the initial state only, and strained membranes stiffen: watch the health checks, or lower time.dt"
            );
        }
        return Ok(());
    }
    let mut largest = None;
    let mut dt = rc.dt;
    for _ in 0..6 {
        dt *= 0.5;
        let o = probe(solver, &state, dt, &options);
        println!("#   dt   = {}: {}", fmt_dt(dt), describe(&o));
        if o.is_stable() {
            largest = Some(dt);
            break;
        }
    }
    let advice = match largest {
        Some(s) => format!(
            "the largest stable probed step is {}: set time.dt to at most that (half of it leaves a margin)",
            fmt_dt(s)
        ),
        None => format!(
            "no probed step down to {} is stable: soften the membrane, refine the grid, or check the set-up",
            fmt_dt(dt)
        ),
    };
    let msg = format!(
        "{}: the time step dt = {} is beyond the measured stability bound of this case ({}); {advice}, or pass --force to run it anyway",
        case.display(),
        fmt_dt(rc.dt),
        describe(&at_dt)
    );
    if force {
        println!("# warning: {msg}");
        Ok(())
    } else {
        Err(msg)
    }
}
