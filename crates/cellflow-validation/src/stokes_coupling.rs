//! The monolithic DLM coupling (`coupling.scheme = "dlm"`, `coupling.fluid_response =
//! "full"`, module `cellflow_core::coupling::stepper::monolithic`) against explicit immersed
//! boundary on the paper's two flow cases, which ship with `ib` because the partitioned DLM
//! solid step stalls there (Re = 0.01, Δt ≫ √(M/K)).
//!
//! Runs (the shipped case files, their grids and membranes):
//!
//! * `cases/tank-treading.toml` (40³, 500 vertices, γ̇ = 30 1/s, Re = 0.01): `ib` at the
//!   shipped Δt = 1e-4 s and `dlm` at 10× that (full run: also at 4×, the time-step error),
//!   each over the validation's whole run
//!   ([`crate::tank_treading::run_rate`]: 2.5 membrane revolutions); tank-treading frequency
//!   f, mean inclination θ̄, thickness a2, volume and area drift.
//! * `cases/platelet-flipping.toml` (40³, 160 vertices, γ̇ = 2000 1/s): `ib` at the shipped
//!   Δt = 1e-6 s and `dlm` at 10×, one Jeffery period ([`crate::jeffery::run_platelet`]);
//!   half period and period, largest shape change.
//! * The point nothing was tuned on: the S2/S1 = 0.7 platelet of the Jeffery ladder (4× the
//!   in-plane moduli), both schemes, one flip (full run only).
//! * Time-step ladders: Δt = 2ᵏ × the shipped Δt over a fixed window (tank-treading 0.3 s,
//!   platelet a quarter flip), per scheme; a step passes when the run completes with the
//!   shape held (|ΔV/V|, |ΔA/A| ≤ 2 % for the RBC, aspect change ≤ 3 % for the platelet).
//!   The largest Δt from which every smaller one of the ladder passed, and the wall time per
//!   simulated second there, are reported (informative: the ladder is a measurement, its
//!   verdict is the criterion 'dlm: largest stable Δt ≥ the shipped Δt').
//!
//! Both schemes solve the same equations: a massless membrane (`coupling.density_ratio = 1`
//! for `dlm`; `ib` has no mass), one viscosity, the kernel of the case. They differ in the
//! time discretisation of the membrane force (explicit at `Xⁿ` vs backward Euler at `Xⁿ⁺¹`),
//! so their difference is a time-step error and must lie within the *resolution* error of the
//! shipped grid, which the committed reports measure: tank-treading at γ̇ = 20 1/s, 40³ vs
//! 60³ (docs/validation/tank-treading.md, table 'Resolution': f 5.504 vs 4.888 rad/s, θ̄
//! 15.67° vs 16.47°), and the platelet's half period on the 40³ and 64³ rungs of the
//! resolution ladder (docs/validation/jeffery.md: +8.8 % and +6.2 % of Jeffery's). These
//! constants are inputs taken from those reports, not fitted here.

use serde_json::json;

use crate::jeffery::{run_platelet, JefferyResult, JefferyRun, Study, SECOND_ASPECT};
use crate::report::{Plot, Report, Series, Table};
use crate::tank_treading::{run_rate, RateResult, Resolution};

/// What was chosen after results were seen (in the report's notes).
const NOTE_AFTER_RESULTS: &str = "Chosen after results were seen: the whole-run dlm at 4x the shipped step (4e-4 s) was added to the tank-treading section after the 10x run failed the θ̄ criterion, to measure the time-step error; the 10x criteria were kept. The quick run's 1.6 revolutions were kept after 1.2 left no marker a full revolution (f NaN). After that report (backward Euler: θ̄ +0.98° from ib's at 10x, +0.60° at 4x; f −3.6 %, −2.6 %), the monolithic solve's membrane step became BDF2 (coupling.membrane_step), measured first by scratch runs of this tank-treading set-up at 10x and 4x; the backward-Euler rows are kept, informational, with the same criteria.";

/// The monolithic coupling with a massless membrane.
pub const DLM_FULL: &[&str] = &[
    "coupling.scheme=\"dlm\"",
    "coupling.fluid_response=\"full\"",
    "coupling.density_ratio=1",
];
/// The monolithic coupling with the first-order membrane step (backward Euler, the kernel
/// at the midpoint), the default before BDF2: its rows measure the time-step error.
pub const DLM_FULL_BE: &[&str] = &[
    "coupling.scheme=\"dlm\"",
    "coupling.fluid_response=\"full\"",
    "coupling.density_ratio=1",
    "coupling.membrane_step=\"backward-euler\"",
];
/// Explicit immersed boundary (the shipped cases' scheme, restated).
pub const IB: &[&str] = &["coupling.scheme=\"ib\""];

/// Tank-treading resolution error at 40³ (docs/validation/tank-treading.md, 'Resolution',
/// γ̇ = 20 1/s): relative change of f from 40³ to 60³, and of θ̄ in degrees.
const TT_F_RESOLUTION: f64 = (5.504 - 4.888) / 4.888;
const TT_THETA_RESOLUTION: f64 = 16.47 - 15.67;
/// Platelet half-period resolution error at 40³ (docs/validation/jeffery.md, resolution
/// ladder S2/S1 = 0.47: +8.8 % at 40³, +6.2 % at 64³ of Jeffery's), relative to the 40³ one.
const PL_RESOLUTION: f64 = (8.8 - 6.2) / 108.8;

/// The smallest triangle area over its initial one that `cellflow run`'s health check
/// accepts by default (the initial mesh is the rest state in both cases).
fn min_triangle() -> f64 {
    cellflow_core::coupling::health::HealthLimits::default().min_triangle_area_ratio
}

/// One scheme's time-step ladder.
#[derive(Debug, Clone)]
struct Ladder {
    scheme: &'static str,
    /// `(Δt, Ok(wall s per simulated s) | Err(why))`.
    rungs: Vec<(f64, Result<f64, String>)>,
}

impl Ladder {
    /// The largest Δt from which every smaller rung passed, and its cost.
    fn largest(&self) -> Option<(f64, f64)> {
        let mut best = None;
        for (dt, r) in &self.rungs {
            match r {
                Ok(w) => best = Some((*dt, *w)),
                Err(_) => break,
            }
        }
        best
    }
}

fn tt_resolution() -> Resolution {
    Resolution {
        cells: 40,
        vertices: 500,
        dt: 1e-4,
    }
}

fn platelet() -> JefferyRun {
    JefferyRun {
        aspect: 0.47,
        cells: 40,
        vertices: 160,
        dt: 1e-6,
        half_turns: 2.0,
        box_um: 10.0,
        study: Study::Resolution,
        kernel: None,
        stiffness: 1.0,
        extra: IB,
    }
}

/// Runs the tank-treading window at `dt` with `scheme`; Ok(wall/sim s) when the RBC keeps
/// its volume and area within 2 %.
fn tt_rung(dt: f64, scheme: &'static [&'static str], window: f64) -> Result<f64, String> {
    let res = Resolution {
        dt,
        ..tt_resolution()
    };
    let r = run_rate(30.0, res, 100.0, window, scheme)?;
    let t_end = r.trace.t.last().copied().unwrap_or(0.0);
    if !(r.trace.min_triangle_ratio >= min_triangle()) {
        return Err(format!(
            "a triangle degenerated: area ratio {:.2e}",
            r.trace.min_triangle_ratio
        ));
    }
    if r.drift[0] > 0.02 || r.drift[1] > 0.02 || !r.drift.iter().all(|d| d.is_finite()) {
        return Err(format!(
            "shape not held: |ΔV/V| {:.1e}, |ΔA/A| {:.1e}",
            r.drift[0], r.drift[1]
        ));
    }
    Ok(r.wall / t_end.max(1e-30))
}

/// Runs the platelet window at `dt` with `scheme`; Ok(wall/sim s) when its aspect ratio
/// changes by at most 3 %.
fn pl_rung(dt: f64, scheme: &'static [&'static str]) -> Result<f64, String> {
    let r = run_platelet(JefferyRun {
        dt,
        half_turns: 0.25,
        extra: scheme,
        ..platelet()
    })?;
    let t_end = r.trace.t.last().copied().unwrap_or(0.0);
    if !(r.trace.min_triangle_ratio >= min_triangle()) {
        return Err(format!(
            "a triangle degenerated: area ratio {:.2e}",
            r.trace.min_triangle_ratio
        ));
    }
    if !(r.aspect_change <= 0.03) {
        return Err(format!(
            "shape not held: aspect change {:.1e}",
            r.aspect_change
        ));
    }
    Ok(r.trace.wall / t_end.max(1e-30))
}

fn name_of(scheme: &[&str]) -> &'static str {
    if scheme == DLM_FULL {
        "dlm (full response)"
    } else if scheme == DLM_FULL_BE {
        "dlm (full, backward Euler)"
    } else {
        "ib"
    }
}

fn short(e: &str) -> String {
    let s: String = e.chars().take(160).collect();
    if s.len() < e.len() {
        format!("{s}…")
    } else {
        s
    }
}

/// `cellflow validate stokes-coupling`.
pub fn stokes_coupling(quick: bool) -> Result<Report, String> {
    let start = std::time::Instant::now();
    let mut report = Report::new(
        "stokes-coupling",
        "Monolithic DLM (fluid response inside the solid solve) vs explicit IB on the paper's flow cases",
        quick,
    );
    // --- Tank-treading: the whole run per scheme. ---
    // Quick: the tank-treading quick run's set-up (32³, 300 vertices, γ̇ = 45 1/s; with
    // 1.2 revolutions no marker completes one after the transient).
    let (tt_res, gd, revolutions, t_max) = if quick {
        (
            Resolution {
                cells: 32,
                vertices: 300,
                dt: 1e-4,
            },
            45.0,
            1.6,
            2.0,
        )
    } else {
        (tt_resolution(), 30.0, 2.5, 5.0)
    };
    // ib at the shipped Δt; dlm at 10× (and, in the full run, at 4×: the time-step error).
    let mut tt_dt = vec![(IB, tt_res.dt), (DLM_FULL, 10.0 * tt_res.dt)];
    if !quick {
        tt_dt.push((DLM_FULL, 4.0 * tt_res.dt));
        // The first-order membrane step at the same two steps (informational).
        tt_dt.push((DLM_FULL_BE, 10.0 * tt_res.dt));
        tt_dt.push((DLM_FULL_BE, 4.0 * tt_res.dt));
    }
    let mut tt: Vec<(&'static str, f64, Result<RateResult, String>)> = Vec::new();
    for &(scheme, dt) in &tt_dt {
        let res = Resolution { dt, ..tt_res };
        tt.push((
            name_of(scheme),
            dt,
            run_rate(gd, res, revolutions, t_max, scheme),
        ));
    }
    // --- Platelet: a period per scheme (quick: one flip). ---
    let half_turns = if quick { 1.0 } else { 2.0 };
    let mut pl: Vec<(&'static str, f64, f64, Result<JefferyResult, String>)> = Vec::new();
    let mut aspects = vec![(0.47, 1.0)];
    if !quick {
        aspects.push((SECOND_ASPECT, crate::jeffery::SECOND_ASPECT_STIFFNESS));
    }
    for &(aspect, stiffness) in &aspects {
        // The 0.7 platelet's stiffer springs need 5e-7 s with ib (the Jeffery ladder's).
        let ib_dt = if aspect == 0.47 { 1e-6 } else { 5e-7 };
        for (scheme, dt) in [(IB, ib_dt), (DLM_FULL, 1e-5)] {
            let run = JefferyRun {
                aspect,
                stiffness,
                dt,
                half_turns: if aspect == 0.47 { half_turns } else { 1.0 },
                extra: scheme,
                ..platelet()
            };
            pl.push((name_of(scheme), aspect, dt, run_platelet(run)));
        }
    }
    // --- Time-step ladders (full run). ---
    let mut ladders: Vec<(&'static str, Ladder)> = Vec::new();
    if !quick {
        for scheme in [IB, DLM_FULL] {
            let rungs = (0..6)
                .map(|k| {
                    let dt = 1e-4 * (1u32 << k) as f64;
                    (dt, tt_rung(dt, scheme, 0.3))
                })
                .collect();
            ladders.push((
                "tank-treading",
                Ladder {
                    scheme: name_of(scheme),
                    rungs,
                },
            ));
        }
        for scheme in [IB, DLM_FULL] {
            let rungs = (0..7)
                .map(|k| {
                    let dt = 1e-6 * (1u32 << k) as f64;
                    (dt, pl_rung(dt, scheme))
                })
                .collect();
            ladders.push((
                "platelet-flipping",
                Ladder {
                    scheme: name_of(scheme),
                    rungs,
                },
            ));
        }
    }
    report.case = json!({
        "case_files": ["cases/tank-treading.toml", "cases/platelet-flipping.toml"],
        "dlm_overrides": DLM_FULL,
        "tank_treading": {"grid": tt_res.cells, "vertices": tt_res.vertices, "shear_rate": gd,
            "dt_s": tt_dt.iter().map(|(s, d)| json!({"scheme": name_of(s), "dt": d})).collect::<Vec<_>>()},
        "platelet": {"grid": 40, "vertices": 160, "shear_rate": 2000.0, "half_turns": half_turns},
        "resolution_errors": {"tank_treading_f": TT_F_RESOLUTION, "tank_treading_theta_deg": TT_THETA_RESOLUTION,
            "platelet_half_period": PL_RESOLUTION},
    });
    // --- Tank-treading criteria and table. ---
    let mut rows = Vec::new();
    for (name, dt, r) in &tt {
        report.check_ge(
            format!("tank-treading, {name}, Δt = {dt:.0e} s: whole run without a solver failure"),
            r.is_ok() as u8 as f64,
            1.0,
        );
        match r {
            Ok(r) => {
                report.check_ge(
                    format!(
                        "tank-treading, {name}: smallest triangle area / initial (health limit)"
                    ),
                    r.trace.min_triangle_ratio,
                    min_triangle(),
                );
                report.metric(format!("tank-treading, {name}: f"), r.frequency, "rad/s");
                report.metric(format!("tank-treading, {name}: θ̄"), r.theta_mean, "deg");
                report.metric(
                    format!("tank-treading, {name}: wall per simulated s"),
                    r.wall / r.trace.t.last().copied().unwrap_or(1.0),
                    "s",
                );
                rows.push(vec![
                    name.to_string(),
                    format!("{dt:.0e}"),
                    format!("{:.3} ± {:.3}", r.frequency, 0.5 * r.frequency_spread),
                    format!("{:.2}", r.theta_mean),
                    format!("{:.2}", r.theta_amplitude),
                    format!("{:.2}, {:.2}, {:.2}", r.axes[0], r.axes[1], r.axes[2]),
                    format!("{:.1e} / {:.1e}", r.drift[0], r.drift[1]),
                    format!("{:.1e}", r.max_slip),
                    format!("{} / {:.0}", r.steps, r.wall),
                ]);
            }
            Err(e) => rows.push(vec![
                name.to_string(),
                format!("{dt:.0e}"),
                format!("failed: {}", short(e)),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
            ]),
        }
    }
    if let Some((_, _, Ok(ib))) = tt.first() {
        for (name, dt, r) in &tt[1..] {
            let Ok(dlm) = r else { continue };
            let first_order = *name == name_of(DLM_FULL_BE);
            let why = "the first-order membrane step, kept to measure its time-step error \
                       (the monolithic solve's default is BDF2)";
            report.check_rel(
                format!("tank-treading: {name} (Δt = {dt:.0e} s) f vs ib f (within the 40³ resolution error of f)"),
                dlm.frequency,
                ib.frequency,
                TT_F_RESOLUTION,
            );
            if first_order {
                report.last_informational(why);
            }
            report.check_abs(
                format!("tank-treading: {name} (Δt = {dt:.0e} s) θ̄ vs ib θ̄, deg (within the 40³ resolution error of θ̄)"),
                dlm.theta_mean,
                ib.theta_mean,
                TT_THETA_RESOLUTION,
            );
            if first_order {
                report.last_informational(why);
            }
            report.metric(
                format!("tank-treading: {name} (Δt = {dt:.0e} s)/ib − 1 of f"),
                dlm.frequency / ib.frequency - 1.0,
                "",
            );
        }
    }
    report.tables.push(Table {
        title: format!(
            "Tank-treading, γ̇ = {gd} 1/s, {}³, {} vertices: the whole run per scheme",
            tt_res.cells, tt_res.vertices
        ),
        header: vec![
            "scheme".into(),
            "Δt (s)".into(),
            "f (rad/s) ± half marker spread".into(),
            "θ̄ (deg)".into(),
            "swing ± (deg)".into(),
            "a1, a2, a3 (µm)".into(),
            "max |ΔV/V|, |ΔA/A|".into(),
            "max slip".into(),
            "steps / wall s".into(),
        ],
        rows,
    });
    // --- Platelet criteria and table. ---
    let mut rows = Vec::new();
    for (name, aspect, dt, r) in &pl {
        report.check_ge(
            format!(
                "platelet S2/S1 = {aspect}, {name}, Δt = {dt:.0e} s: whole run without a solver failure"
            ),
            r.is_ok() as u8 as f64,
            1.0,
        );
        match r {
            Ok(r) => {
                report.check_ge(
                    format!("platelet S2/S1 = {aspect}, {name}: smallest triangle area / initial (health limit)"),
                    r.trace.min_triangle_ratio,
                    min_triangle(),
                );
                report.check_le(
                    format!("platelet S2/S1 = {aspect}, {name}: aspect change"),
                    r.aspect_change,
                    0.03,
                );
                rows.push(vec![
                    format!("{aspect}"),
                    name.to_string(),
                    format!("{dt:.0e}"),
                    format!(
                        "{:.4} ({:+.2} %)",
                        r.half_period * 1e3,
                        100.0 * (r.half_period / (0.5 * r.jeffery) - 1.0)
                    ),
                    if r.period.is_finite() {
                        format!(
                            "{:.4} ({:+.2} %)",
                            r.period * 1e3,
                            100.0 * (r.period / r.jeffery - 1.0)
                        )
                    } else {
                        "—".into()
                    },
                    format!("{:.1e}", r.aspect_change),
                    format!("{:.3}", r.rigid_ratio),
                    format!("{} / {:.0}", r.trace.steps, r.trace.wall),
                ]);
            }
            Err(e) => rows.push(vec![
                format!("{aspect}"),
                name.to_string(),
                format!("{dt:.0e}"),
                format!("failed: {}", short(e)),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
            ]),
        }
    }
    for &(aspect, _) in &aspects {
        let mut it = pl.iter().filter(|p| p.1 == aspect);
        if let (Some((_, _, _, Ok(ib))), Some((_, _, _, Ok(dlm)))) = (it.next(), it.next()) {
            let tag = if aspect == 0.47 {
                String::new()
            } else {
                " (nothing tuned on it)".into()
            };
            report.check_rel(
                format!(
                    "platelet S2/S1 = {aspect}{tag}: dlm half period vs ib (within the 40³ resolution error)"
                ),
                dlm.half_period,
                ib.half_period,
                PL_RESOLUTION,
            );
            report.metric(
                format!("platelet S2/S1 = {aspect}: dlm/ib − 1 of the half period"),
                dlm.half_period / ib.half_period - 1.0,
                "",
            );
            if ib.period.is_finite() || dlm.period.is_finite() {
                report.check_rel(
                    format!("platelet S2/S1 = {aspect}: dlm period vs ib (within the 40³ resolution error)"),
                    dlm.period,
                    ib.period,
                    PL_RESOLUTION,
                );
            }
        }
    }
    report.tables.push(Table {
        title: "Platelet flipping, γ̇ = 2000 1/s, 40³, 160 vertices (half period and period vs Jeffery's)".into(),
        header: vec![
            "S2/S1".into(),
            "scheme".into(),
            "Δt (s)".into(),
            "T/2 (ms)".into(),
            "T (ms)".into(),
            "aspect change".into(),
            "marker/θ turn".into(),
            "steps / wall s".into(),
        ],
        rows,
    });
    // --- Ladders. ---
    if !ladders.is_empty() {
        let mut rows = Vec::new();
        for (case, l) in &ladders {
            for (dt, r) in &l.rungs {
                rows.push(vec![
                    case.to_string(),
                    l.scheme.to_string(),
                    format!("{dt:.1e}"),
                    match r {
                        Ok(w) => format!("ok, {w:.0} wall s per simulated s"),
                        Err(e) => format!("fails: {}", short(e)),
                    },
                ]);
            }
            if let Some((dt, w)) = l.largest() {
                report.metric(
                    format!("{case}, {}: largest stable Δt of the ladder", l.scheme),
                    dt,
                    "s",
                );
                report.metric(
                    format!("{case}, {}: wall s per simulated s at that Δt", l.scheme),
                    w,
                    "s",
                );
            }
        }
        for (case, shipped) in [("tank-treading", 1e-4), ("platelet-flipping", 1e-6)] {
            if let Some((_, l)) = ladders
                .iter()
                .find(|(c, l)| *c == case && l.scheme == name_of(DLM_FULL))
            {
                report.check_ge(
                    format!("{case}, dlm: largest stable Δt of the ladder ≥ the shipped Δt (s)"),
                    l.largest().map_or(0.0, |(dt, _)| dt),
                    shipped,
                );
            }
        }
        report.tables.push(Table {
            title: "Time-step ladders (tank-treading: 0.3 s, |ΔV/V|, |ΔA/A| ≤ 2 %; platelet: a quarter flip, aspect change ≤ 3 %); informative".into(),
            header: vec![
                "case".into(),
                "scheme".into(),
                "Δt (s)".into(),
                "outcome".into(),
            ],
            rows,
        });
        let mut series = Vec::new();
        for (case, l) in &ladders {
            let ok: Vec<(f64, f64)> = l
                .rungs
                .iter()
                .filter_map(|(dt, r)| r.as_ref().ok().map(|w| (*dt, *w)))
                .collect();
            series.push(Series::points(
                format!("{case}, {}", l.scheme),
                ok.iter().map(|p| p.0).collect(),
                ok.iter().map(|p| p.1).collect(),
            ));
        }
        report.plots.push(Plot {
            title: "Cost of a simulated second at each stable time step".into(),
            x_label: "Δt (s)".into(),
            y_label: "wall s per simulated s".into(),
            log_x: true,
            log_y: true,
            series,
        });
    }
    // θ(t) of the platelet for both schemes.
    let mut series = Vec::new();
    for (name, aspect, dt, r) in &pl {
        if let Ok(r) = r {
            series.push(Series::line(
                format!("S2/S1 = {aspect}, {name}, Δt = {dt:.0e} s"),
                r.trace.t.iter().map(|t| t * 1e3).collect(),
                r.trace.theta.iter().map(|v| v.to_degrees()).collect(),
            ));
        }
    }
    report.plots.push(Plot {
        title: "Platelet inclination θ(t)".into(),
        x_label: "t (ms)".into(),
        y_label: "θ (deg)".into(),
        log_x: false,
        log_y: false,
        series,
    });
    report.notes.push(format!(
        "Tolerances: the two schemes differ only in the time discretisation of the membrane \
         force, so they must agree within the shipped grid's resolution error, taken from the \
         committed reports (not fitted here): tank-treading f {:.1} % and θ̄ {:.2}° (40³ vs 60³ \
         at γ̇ = 20 1/s), platelet half period {:.1} % (40³ vs 64³). The S2/S1 = 0.7 platelet \
         is the point nothing was tuned on. The time-step ladders measure; only 'largest \
         stable Δt ≥ shipped' is a criterion.",
        100.0 * TT_F_RESOLUTION,
        TT_THETA_RESOLUTION,
        100.0 * PL_RESOLUTION
    ));
    report.notes.push(NOTE_AFTER_RESULTS.into());
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}
