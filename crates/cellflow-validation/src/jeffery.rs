//! Paper §4.5: a stiff platelet flipping in shear, run from the shipped case
//! `cases/platelet-flipping.toml`, against Jeffery's (1922) orbit of a rigid spheroid.
//!
//! Set-up (the case file): oblate spheroid, diameter 2 µm, S2/S1 = 0.47, symmetry axis along
//! the velocity gradient at t = 0 (θ = 0), box of 10 µm with walls at y = ±5 µm moving at
//! ±10 mm/s (γ̇ = 2000 1/s), plasma viscosity, springs with the spheroid as rest state,
//! shape-memory bending k_c = 1000 k_BT, capillary number μγ̇S1/μ₀ = 0.024.
//!
//! Jeffery: `tan θ = −(S2/S1) tan(γ̇t/(r + 1/r))`, period `T = 2π(r + 1/r)/γ̇` (8.16 ms here),
//! θ the angle of the major axis of the shear-plane section from the flow direction (module
//! [`crate::keller_skalak`]). Measured (module [`crate::shear_cell`]): θ(t); the time for θ
//! to fall by π (one flip, half a period) and by 2π (a period), by linear interpolation
//! between samples; the largest |θ − θ_Jeffery| over the run; the change of the aspect ratio
//! of the equivalent ellipsoid; and the rotation of a marker vertex against θ (rigid rotation
//! means both turn by the same angle over a period).
//!
//! Criteria: the platelet flips (θ falls by π within the time limit), keeps its shape (aspect
//! ratio within 3 %), rotates rigidly (marker turn within 5 % of θ's), and the period within
//! 3 % of Jeffery's (full) or the half period within 10 % (quick) — the targets.

use serde_json::json;

use crate::keller_skalak::{jeffery_angle, jeffery_period};
use crate::report::{Plot, Report, Series, Table};
use crate::shear_cell::{crossing_times, run_shear_case, ShearTrace, StopRule};

const CASE: &str = include_str!("../../../cases/platelet-flipping.toml");
const CASE_FILE: &str = "cases/platelet-flipping.toml";
const SHEAR_RATE: f64 = 2000.0;

/// One run's set-up.
#[derive(Debug, Clone, Copy)]
pub struct JefferyRun {
    /// S2/S1.
    pub aspect: f64,
    /// Grid cells per axis.
    pub cells: usize,
    /// Membrane vertices.
    pub vertices: usize,
    /// Time step (s).
    pub dt: f64,
    /// Half-turns of θ to run (1 = one flip, 2 = a period).
    pub half_turns: f64,
}

/// One run's result.
#[derive(Debug, Clone)]
pub struct JefferyResult {
    /// The set-up.
    pub run: JefferyRun,
    /// Time for θ to fall by π (s), NaN if it did not.
    pub half_period: f64,
    /// Time for θ to fall by 2π (s), NaN if not reached.
    pub period: f64,
    /// Jeffery's period for the nominal aspect ratio (s).
    pub jeffery: f64,
    /// Largest |θ − θ_J| over the run (deg).
    pub max_angle_error: f64,
    /// Largest relative change of the equivalent ellipsoid's c/a.
    pub aspect_change: f64,
    /// Marker turn / θ turn over the run.
    pub rigid_ratio: f64,
    /// θ's total decrease over the run, in units of π.
    pub half_turns_done: f64,
    /// The trace.
    pub trace: ShearTrace,
}

/// Runs one platelet.
pub fn run_platelet(j: JefferyRun) -> Result<JefferyResult, String> {
    let r = 1.0 / j.aspect;
    let t_j = jeffery_period(r, SHEAR_RATE);
    let t_max = 1.6 * t_j * j.half_turns / 2.0;
    let overrides = vec![
        format!("cells.0.aspect={}", j.aspect),
        format!("domain.cells=[{0}, {0}, {0}]", j.cells),
        format!("cells.0.vertices={}", j.vertices),
        format!("time.dt=\"{} s\"", j.dt),
        format!("time.end=\"{t_max} s\""),
    ];
    let every = ((t_j / 400.0 / j.dt).round() as u64).max(1);
    let run = run_shear_case(
        CASE,
        CASE_FILE,
        &overrides,
        every,
        StopRule::HalfTurns(j.half_turns, t_max),
    )?;
    let tr = run.trace;
    let pi = std::f64::consts::PI;
    let c = crossing_times(&tr.t, &tr.theta, 0.0, pi);
    let half_period = c.get(1).map_or(f64::NAN, |t| t - c[0]);
    let period = c.get(2).map_or(f64::NAN, |t| t - c[0]);
    let max_angle_error =
        tr.t.iter()
            .zip(&tr.theta)
            .map(|(&t, &th)| (th - jeffery_angle(t, r, SHEAR_RATE)).abs().to_degrees())
            .fold(0.0, f64::max);
    let aspect = |a: &[f64; 3]| {
        let lo = a.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = a.iter().cloned().fold(0.0, f64::max);
        lo / hi
    };
    let aspect0 = aspect(&tr.ks_axes[0]);
    let aspect_change = tr
        .ks_axes
        .iter()
        .map(|a| (aspect(a) / aspect0 - 1.0).abs())
        .fold(0.0, f64::max);
    let last = tr.t.len() - 1;
    let dth = tr.theta[0] - tr.theta[last];
    let dm = tr.markers[0][0] - tr.markers[0][last];
    Ok(JefferyResult {
        run: j,
        half_period,
        period,
        jeffery: t_j,
        max_angle_error,
        aspect_change,
        rigid_ratio: if dth.abs() > 0.0 { dm / dth } else { f64::NAN },
        half_turns_done: dth / pi,
        trace: tr,
    })
}

/// `cellflow validate jeffery`.
pub fn jeffery(quick: bool) -> Result<Report, String> {
    let start = std::time::Instant::now();
    let mut report = Report::new(
        "jeffery",
        "Stiff platelet flipping in shear vs Jeffery's orbit (paper §4.5)",
        quick,
    );
    let base = JefferyRun {
        aspect: 0.47,
        cells: 40,
        vertices: 160,
        dt: 1e-6,
        half_turns: 2.0,
    };
    let runs: Vec<JefferyRun> = if quick {
        vec![JefferyRun {
            half_turns: 1.0,
            ..base
        }]
    } else {
        vec![
            base,
            JefferyRun {
                cells: 64,
                vertices: 400,
                dt: 4e-7,
                half_turns: 1.0,
                ..base
            },
            JefferyRun {
                aspect: 0.7,
                ..base
            },
        ]
    };
    let mut results = Vec::new();
    for j in &runs {
        results.push(run_platelet(*j)?);
    }
    report.case = json!({
        "case_file": CASE_FILE,
        "shear_rate_per_s": SHEAR_RATE,
        "runs": runs.iter().map(|j| json!({
            "aspect_S2_over_S1": j.aspect, "grid": j.cells, "h_um": 10.0 / j.cells as f64,
            "vertices": j.vertices, "dt_s": j.dt, "half_turns": j.half_turns,
        })).collect::<Vec<_>>(),
    });
    let mut rows = Vec::new();
    for res in &results {
        let j = res.run;
        let tag = format!("S2/S1 = {}, {}³", j.aspect, j.cells);
        report.metric(format!("{tag}: Jeffery period"), res.jeffery * 1e3, "ms");
        report.metric(
            format!("{tag}: measured half period"),
            res.half_period * 1e3,
            "ms",
        );
        report.metric(format!("{tag}: measured period"), res.period * 1e3, "ms");
        report.check_ge(
            format!("{tag}: flips (θ's decrease / π)"),
            res.half_turns_done,
            1.0,
        );
        report.check_le(
            format!("{tag}: aspect ratio change"),
            res.aspect_change,
            0.03,
        );
        report.check_abs(
            format!("{tag}: marker turn / θ turn"),
            res.rigid_ratio,
            1.0,
            0.05,
        );
        if j.half_turns >= 2.0 {
            report.check_rel(
                format!("{tag}: period vs Jeffery"),
                res.period,
                res.jeffery,
                0.03,
            );
        } else {
            report.check_rel(
                format!("{tag}: half period vs Jeffery"),
                res.half_period,
                0.5 * res.jeffery,
                if quick { 0.10 } else { 0.03 },
            );
        }
        rows.push(vec![
            format!("{}", j.aspect),
            format!(
                "{}³ (h = {:.3} µm, S2/h = {:.1})",
                j.cells,
                10.0 / j.cells as f64,
                j.aspect * 1.0 / (10.0 / j.cells as f64)
            ),
            format!("{} / {:.0e}", j.vertices, j.dt),
            format!("{:.3}", res.jeffery * 1e3),
            format!(
                "{:.3} ({:+.1} %)",
                res.half_period * 1e3,
                (2.0 * res.half_period / res.jeffery - 1.0) * 100.0
            ),
            if res.period.is_finite() {
                format!(
                    "{:.3} ({:+.1} %)",
                    res.period * 1e3,
                    (res.period / res.jeffery - 1.0) * 100.0
                )
            } else {
                "—".into()
            },
            format!("{:.1}", res.max_angle_error),
            format!("{:.2e}", res.aspect_change),
            format!("{:.3}", res.rigid_ratio),
            format!("{} / {:.0}", res.trace.steps, res.trace.wall),
        ]);
    }
    report.tables.push(Table {
        title: "Flipping period against Jeffery".into(),
        header: vec![
            "S2/S1".into(),
            "grid".into(),
            "vertices / Δt (s)".into(),
            "Jeffery T (ms)".into(),
            "T/2 measured (ms)".into(),
            "T measured (ms)".into(),
            "max |θ − θ_J| (deg)".into(),
            "aspect change".into(),
            "marker/θ turn".into(),
            "steps / wall s".into(),
        ],
        rows,
    });
    report.notes.push(
        "Time step: explicit immersed boundary; with k_c = 1000 k_BT the bending modes at the membrane's edge length limit Δt (≈ k_c k³/μ, k = π/edge): 1e-6 s at edge ≈ 0.25 µm. The consistent DLM step (scheme \"dlm\") fails to converge in this regime (low Reynolds number, Δt ≫ √(M/K)), see the tank-treading report.".into(),
    );
    let mut series = Vec::new();
    for res in &results {
        let j = res.run;
        let tr = &res.trace;
        series.push(Series::line(
            format!("cellflow S2/S1 = {}, {}³", j.aspect, j.cells),
            tr.t.iter().map(|t| t * 1e3).collect(),
            tr.theta.iter().map(|v| v.to_degrees()).collect(),
        ));
    }
    for aspect in runs
        .iter()
        .map(|j| j.aspect)
        .fold(Vec::new(), |mut v: Vec<f64>, a| {
            if !v.contains(&a) {
                v.push(a);
            }
            v
        })
    {
        let r = 1.0 / aspect;
        let t_end = 1.6 * jeffery_period(r, SHEAR_RATE);
        let t: Vec<f64> = (0..=400).map(|i| i as f64 * t_end / 400.0).collect();
        series.push(Series::line(
            format!("Jeffery S2/S1 = {aspect}"),
            t.iter().map(|t| t * 1e3).collect(),
            t.iter()
                .map(|&t| jeffery_angle(t, r, SHEAR_RATE).to_degrees())
                .collect(),
        ));
    }
    report.plots.push(Plot {
        title: "Inclination θ(t) against Jeffery".into(),
        x_label: "t (ms)".into(),
        y_label: "θ (deg, unwrapped)".into(),
        log_x: false,
        log_y: false,
        series,
    });
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}
