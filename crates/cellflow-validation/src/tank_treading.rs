//! Paper §4.4: a red blood cell tank-treading in linear shear, run from the shipped case
//! `cases/tank-treading.toml`, against Keller–Skalak theory and the rheoscope experiments of
//! Tran-Son-Tay et al. (1984) and Fischer (1980).
//!
//! Set-up (the case file): Evans–Fung RBC, disc initially in the flow–vorticity plane, box of
//! 20 µm, walls at y = ±10 µm moving at ±U (γ̇ = 2U/L), periodic in x and z, outer viscosity
//! 35 cP (Tran-Son-Tay's dextran medium), Re = ρUL/μ = 0.01 at γ̇ = 30 1/s as in the paper
//! (the same fluid at every shear rate, so Re ∝ γ̇), stretching-calibrated membrane (μ₀ = 4.5 µN/m,
//! k_c = 8e-20 J, k_t = 3 µN/m) with the paper's global area and volume moduli and the
//! backward-Euler viscous step that carries them at Δt = 1e-4 s. The fictitious-domain method
//! has one viscosity: λ = μ_in/μ_out = 1, while the experiments had λ ≈ 0.29 (10 cP cytoplasm in 35 cP dextran). Keller–Skalak predicts
//! `ν ∝ 1/(f₂ − λ f₁)`, so a λ = 1 cell tank-treads slower than a λ = 0.29 one of the same
//! shape; the report gives both KS predictions for the simulated shape next to the data.
//!
//! Measured (module [`crate::shear_cell`]): the tank-treading frequency from the revolution
//! period of 8 marker vertices after the first half revolution (transient), the mean and
//! half peak-to-peak of the inclination θ over the same window, the time-mean semi-axes of the
//! equivalent ellipsoid (KS order a1, a2 in the shear plane, a3 along the vorticity), and the
//! volume and area drift. Criteria: every marker completes a full revolution after the
//! transient, θ̄ within 2° of KS θ* (λ = 1) for the simulated ellipsoid, the frequency within
//! 20 % of KS ν* (λ = 1), drifts below 2 % (5 % on the coarse quick grid); `--quick` also
//! asserts its frequency within 25 % of the full run's at the same shear rate.
//!
//! Resolution: the full run uses 60³ (h = 1/3 µm) with the paper's 1000-vertex membrane at
//! Δt = 1e-4 s, and reruns γ̇ = 20 1/s on the shipped case's 40³ grid with 500 vertices and on
//! 80³ with 1800 ([`LADDER`]: the membrane's mean edge stays 1.1–1.2 h). The three grids give
//! the observed order, the grid-converged f, θ̄ and shape with their uncertainty (Roache's
//! GCI, [`crate::grid_convergence`]), and the per-grid KS criteria are applied to the
//! converged values too. On the coarse grid the cell stays thicker and lies about 3.6° flatter
//! than KS predicts for it. The quick run uses 32³ with 300 vertices.
//!
//! Beside the main points: a hold-out shear rate ([`HOLDOUT_RATE`], same criteria, nothing
//! tuned on it) and the paper's level-set bending force at γ̇ = 30 1/s ([`LEVEL_SET`]), its
//! difference from Jülicher's stated against the validation grid's resolution error
//! (informational).
//!
//! The full run adds a physically-small-Reynolds-number variant at γ̇ = 30 1/s
//! ([`PHYSICAL_RE`]): the medium's real density (Re = 1.7e-4), with the shipped case's
//! backward-Euler viscous step (Crank–Nicolson's grid modes near −1 make explicit membranes
//! marginal there) and the paper's global area and volume moduli, with the same criteria.

use serde_json::json;

use crate::grid_convergence::{three_grid, Regime};
use crate::keller_skalak::KsShape;
use crate::report::{Plot, Report, Series, Table};
use crate::rigid::fixed_order_fit;
use crate::shear_cell::{crossing_times, mean_period, run_shear_case, ShearTrace, StopRule};

const CASE: &str = include_str!("../../../cases/tank-treading.toml");
const CASE_FILE: &str = "cases/tank-treading.toml";
const TST: &str = include_str!("../../../validation/data/tran_son_tay1984_table1_ttf.csv");
const FISCHER: &str = include_str!("../../../validation/data/fischer1980_table1_single_cell.csv");

/// Outer viscosity of the case (Pa·s) and the bounded length (m).
const MU: f64 = 35e-3;
const LENGTH: f64 = 20e-6;
/// Viscosity ratio of the experiments (10 cP cytoplasm / 35 cP dextran).
const LAMBDA_EXP: f64 = 10.0 / 35.0;
/// f/γ̇ of the full run at γ̇ = 45 s⁻¹ (docs/validation/tank-treading.json), the reference
/// of the quick run.
const FULL_F_OVER_GD_45: f64 = 0.2517;

/// Resolution and time step of one variant.
#[derive(Debug, Clone, Copy)]
pub struct Resolution {
    /// Grid cells per axis.
    pub cells: usize,
    /// Membrane vertices.
    pub vertices: usize,
    /// Time step (s).
    pub dt: f64,
}

/// One shear rate's result.
#[derive(Debug, Clone)]
pub struct RateResult {
    /// Shear rate (1/s).
    pub shear_rate: f64,
    /// Tank-treading frequency 2π/T_rev (rad/s).
    pub frequency: f64,
    /// Spread of the markers' frequencies (max − min, rad/s).
    pub frequency_spread: f64,
    /// Fewest revolutions a marker completed after the transient.
    pub revolutions: f64,
    /// Mean inclination (deg) and swinging amplitude (deg, half peak-to-peak).
    pub theta_mean: f64,
    /// Half peak-to-peak of θ (deg).
    pub theta_amplitude: f64,
    /// Time-mean semi-axes a1, a2, a3 (µm).
    pub axes: [f64; 3],
    /// KS (θ*, |ν*|) for λ = 1 and λ = 0.29, degrees and rad/s (NaN if flipping).
    pub ks: [(f64, f64); 2],
    /// Largest |ΔV/V₀| and |ΔA/A₀|.
    pub drift: [f64; 2],
    /// Time-mean membrane-viscosity dissipation over the analysis window (W).
    pub membrane_power: f64,
    /// Largest slip.
    pub max_slip: f64,
    /// Steps and wall seconds.
    pub steps: u64,
    /// Wall time (s).
    pub wall: f64,
    /// Analysis window start (s).
    pub t_from: f64,
    /// Reynolds number ρUL/μ of the run.
    pub reynolds: f64,
    /// The trace.
    pub trace: ShearTrace,
}

/// Overrides of the physically-small-Reynolds-number variant (full run, γ̇ = 30 1/s): the
/// real density of the medium (Re = 1.7e-4 instead of the paper's 0.01). The L-stable
/// backward-Euler viscous step and the paper's global area and volume moduli are the
/// shipped case's own (restated so that the variant does not depend on them); `cellflow
/// check` measures this set-up stable at 1e-4 and 2e-4 s.
pub const PHYSICAL_RE: [&str; 4] = [
    "fluid.density=\"1000 kg/m^3\"",
    "fluid.viscous=\"backward-euler\"",
    "cells.0.membrane.global_area_modulus=\"4359 uN/m\"",
    "cells.0.membrane.volume_modulus=\"5.81e4 Pa\"",
];

/// Why the bending-model comparison rows are informational.
const BENDING_ROWS: &str =
    "the paper's bending model stated against the resolution error; the two \
                            models share the limit, not their discretisation errors";

/// The paper's own bending model, run beside Jülicher's at the main point (γ̇ = 30 1/s on
/// the validation grid) with everything else the same.
pub const LEVEL_SET: [&str; 1] = ["cells.0.membrane.bending=\"level-set\""];

/// Shear rate of the hold-out point (1/s): run on the validation grid with the same
/// criteria, after the grid, the membrane and the criteria were fixed on 20, 30 and 45 1/s.
pub const HOLDOUT_RATE: f64 = 60.0;

/// The grid ladder at γ̇ = 20 1/s, coarse to fine: the shipped case's grid, the validation
/// grid and a third, the membrane refined with the grid so that its mean edge stays
/// 1.1–1.2 h (0.55, 0.39, 0.30 µm against h = 0.5, 0.333, 0.25 µm).
pub const LADDER: [Resolution; 3] = [
    Resolution {
        cells: 40,
        vertices: 500,
        dt: 1e-4,
    },
    Resolution {
        cells: 60,
        vertices: 1000,
        dt: 1e-4,
    },
    Resolution {
        cells: 80,
        vertices: 1800,
        dt: 1e-4,
    },
];

/// Runs one shear rate, with `extra` case-file overrides after the rate's own.
pub fn run_rate(
    gd: f64,
    res: Resolution,
    revolutions: f64,
    t_max: f64,
    extra: &[&str],
) -> Result<RateResult, String> {
    let u = 0.5 * gd * LENGTH; // m/s
    let um_s = u * 1e6;
    let overrides = vec![
        format!("walls.y_low=[\"{} um/s\", \"0 um/s\", \"0 um/s\"]", -um_s),
        format!("walls.y_high=[\"{um_s} um/s\", \"0 um/s\", \"0 um/s\"]"),
        format!("domain.cells=[{0}, {0}, {0}]", res.cells),
        format!("cells.0.vertices={}", res.vertices),
        format!("time.dt=\"{} s\"", res.dt),
        format!("time.end=\"{t_max} s\""),
    ]
    .into_iter()
    .chain(extra.iter().map(|s| s.to_string()))
    .collect::<Vec<_>>();
    let every = ((2.5e-3 / res.dt).round() as u64).max(1);
    let run = run_shear_case(
        CASE,
        CASE_FILE,
        &overrides,
        every,
        StopRule::Revolutions(revolutions, t_max),
    )?;
    let reynolds = run.case.derived.reynolds;
    let tr = run.trace;
    // Transient: until the markers' mean angle has turned by π.
    let mean_angle: Vec<f64> = (0..tr.t.len())
        .map(|i| tr.markers.iter().map(|m| m[i]).sum::<f64>() / tr.markers.len() as f64)
        .collect();
    let t_from =
        tr.t.iter()
            .zip(&mean_angle)
            .find(|(_, &a)| mean_angle[0] - a >= std::f64::consts::PI)
            .map(|(&t, _)| t)
            .unwrap_or(f64::INFINITY);
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut freqs = Vec::new();
    let mut revs = f64::INFINITY;
    for m in &tr.markers {
        let c = crossing_times(&tr.t, m, t_from, two_pi);
        revs = revs.min(c.len().saturating_sub(1) as f64);
        if let Some(p) = mean_period(&c) {
            freqs.push(two_pi / p);
        }
    }
    let frequency = if freqs.len() == tr.markers.len() && !freqs.is_empty() {
        freqs.iter().sum::<f64>() / freqs.len() as f64
    } else {
        f64::NAN
    };
    let spread = freqs.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - freqs.iter().cloned().fold(f64::INFINITY, f64::min);
    let window: Vec<usize> = (0..tr.t.len()).filter(|&i| tr.t[i] >= t_from).collect();
    let (mut th_sum, mut th_min, mut th_max) = (0.0, f64::INFINITY, f64::NEG_INFINITY);
    let mut axes = [0.0; 3];
    for &i in &window {
        let th = tr.theta[i].to_degrees();
        th_sum += th;
        th_min = th_min.min(th);
        th_max = th_max.max(th);
        for (a, v) in axes.iter_mut().zip(tr.ks_axes[i]) {
            *a += v;
        }
    }
    let nw = window.len().max(1) as f64;
    axes.iter_mut().for_each(|a| *a /= nw);
    let shape = KsShape::new(axes[0], axes[1], axes[2]);
    let ks = [1.0, LAMBDA_EXP].map(|lam| {
        shape
            .steady(gd, lam)
            .map(|(t, n)| (t.to_degrees(), n.abs()))
            .unwrap_or((f64::NAN, f64::NAN))
    });
    let drift = [
        tr.dv.iter().fold(0.0, |a: f64, v| a.max(v.abs())),
        tr.da.iter().fold(0.0, |a: f64, v| a.max(v.abs())),
    ];
    Ok(RateResult {
        shear_rate: gd,
        frequency,
        frequency_spread: spread,
        revolutions: if revs.is_finite() { revs } else { 0.0 },
        theta_mean: th_sum / nw,
        theta_amplitude: 0.5 * (th_max - th_min),
        axes,
        ks,
        drift,
        membrane_power: window.iter().map(|&i| tr.membrane_power[i]).sum::<f64>()
            / window.len().max(1) as f64,
        max_slip: tr.max_slip,
        steps: tr.steps,
        wall: tr.wall,
        t_from,
        reynolds,
        trace: tr,
    })
}

/// The metrics and criteria of one rate's run on the validation grid, and its row of the
/// main table.
fn rate_checks(
    report: &mut Report,
    tag: &str,
    label: String,
    r: &RateResult,
    drift_bound: f64,
) -> Vec<String> {
    report.metric(format!("{tag}: TT frequency"), r.frequency, "rad/s");
    report.metric(format!("{tag}: f/γ̇"), r.frequency / r.shear_rate, "");
    report.metric(format!("{tag}: mean inclination"), r.theta_mean, "deg");
    report.metric(
        format!("{tag}: swinging amplitude"),
        r.theta_amplitude,
        "deg",
    );
    report.metric(format!("{tag}: KS θ* (λ = 1)"), r.ks[0].0, "deg");
    report.metric(format!("{tag}: KS ν* (λ = 1)"), r.ks[0].1, "rad/s");
    report.metric(format!("{tag}: KS ν* (λ = 0.29)"), r.ks[1].1, "rad/s");
    report.check_ge(
        format!("{tag}: revolutions after the transient (every marker)"),
        r.revolutions,
        1.0,
    );
    ks_and_drift_checks(report, tag, r, drift_bound);
    vec![
        label,
        format!("{:.3} ± {:.3}", r.frequency, 0.5 * r.frequency_spread),
        format!("{:.4}", r.frequency / r.shear_rate),
        format!("{:.2}", r.theta_mean),
        format!("{:.2}", r.theta_amplitude),
        format!("{:.2}, {:.2}, {:.2}", r.axes[0], r.axes[1], r.axes[2]),
        format!("{:.2} / {:.3}", r.ks[0].0, r.ks[0].1),
        format!("{:.2} / {:.3}", r.ks[1].0, r.ks[1].1),
        format!("{:.1e} / {:.1e}", r.drift[0], r.drift[1]),
        format!("{:.1e}", r.max_slip),
        format!("{} / {:.0}", r.steps, r.wall),
    ]
}

/// A run's cells in the side tables: f ± half marker spread, θ̄, swing, semi-axes, KS at
/// λ = 1 (θ*, ν*), drifts, steps / wall seconds.
fn run_cells(r: &RateResult) -> Vec<String> {
    vec![
        format!("{:.3} ± {:.3}", r.frequency, 0.5 * r.frequency_spread),
        format!("{:.2}", r.theta_mean),
        format!("{:.2}", r.theta_amplitude),
        format!("{:.2}, {:.2}, {:.2}", r.axes[0], r.axes[1], r.axes[2]),
        format!("{:.2} / {:.3}", r.ks[0].0, r.ks[0].1),
        format!("{:.1e} / {:.1e}", r.drift[0], r.drift[1]),
        format!("{} / {:.0}", r.steps, r.wall),
    ]
}

/// A run that stopped with an error: a failed criterion naming it, the error in a note.
fn failed_run(report: &mut Report, tag: &str, error: &str) {
    report.check_ge(format!("{tag}: the run completes"), 0.0, 1.0);
    report
        .notes
        .push(format!("{tag}: the run stopped: {error}"));
}

/// KS (θ* in degrees, |ν*|) at λ = 1 for semi-axes `a`, NaN where they are not a shape
/// or the ellipsoid tumbles.
fn ks_at(a: [f64; 3], gd: f64) -> (f64, f64) {
    if !a.iter().all(|v| v.is_finite() && *v > 0.0) {
        return (f64::NAN, f64::NAN);
    }
    KsShape::new(a[0], a[1], a[2])
        .steady(gd, 1.0)
        .map(|(t, n)| (t.to_degrees(), n.abs()))
        .unwrap_or((f64::NAN, f64::NAN))
}

/// The three-grid study of the γ̇ = 20 ladder (coarse to fine, [`LADDER`]): a table of
/// every observable's observed order, limit, GCI and sensitivity to the order
/// ([`crate::grid_convergence`]), the per-grid KS criteria applied to the grid-converged
/// values, and the validation grid's resolution error `(|Δf/f|, |Δθ̄| in degrees)` that
/// other comparisons are stated against: its distance from the limit where the ladder
/// converges monotonically, otherwise its distance from the finest grid.
fn grid_study(report: &mut Report, runs: [&RateResult; 3]) -> (f64, f64) {
    let h = LADDER.map(|r| 20.0 / r.cells as f64);
    type Get = fn(&RateResult) -> f64;
    let quantities: [(&str, &str, Get); 7] = [
        ("f", "rad/s", |r| r.frequency),
        ("θ̄", "deg", |r| r.theta_mean),
        ("a1", "µm", |r| r.axes[0]),
        ("a2", "µm", |r| r.axes[1]),
        ("a3", "µm", |r| r.axes[2]),
        ("KS θ* (λ = 1) of each grid's ellipsoid", "deg", |r| {
            r.ks[0].0
        }),
        ("KS ν* (λ = 1) of each grid's ellipsoid", "rad/s", |r| {
            r.ks[0].1
        }),
    ];
    let mut rows = Vec::new();
    let mut studies = Vec::new();
    for (name, unit, get) in quantities {
        let y = runs.map(get);
        let g = three_grid(h, y);
        let lsq = fixed_order_fit(&h, &y, 1.0);
        let tag = format!("γ̇ = 20 grid study, {name}");
        report.metric(format!("{tag}: observed order"), g.order, "");
        report.metric(format!("{tag}: extrapolated"), g.limit, unit);
        report.metric(format!("{tag}: GCI of 80³"), g.gci_fine, "of the 80³ value");
        rows.push(vec![
            format!("{name} ({unit})"),
            format!("{:.4}, {:.4}, {:.4}", y[0], y[1], y[2]),
            format!("{:.3}", g.ratio),
            match g.regime {
                Regime::Monotone => format!("{:.2}", g.order),
                other => other.describe().into(),
            },
            format!("{:.4}", g.limit),
            format!("{:.2} %", 100.0 * g.gci_fine),
            format!("{:.4} / {:.4}", g.limit_at[0], g.limit_at[1]),
            lsq.map(|(y0, _, se, worst)| format!("{y0:.4} ± {se:.4} ({worst:.1e})"))
                .unwrap_or_else(|| "—".into()),
            format!("{:+.4}", y[1] - g.limit),
        ]);
        studies.push((y, g));
    }
    let limit = |i: usize| studies[i].1.limit;
    let (theta_ks, nu_ks) = ks_at([limit(2), limit(3), limit(4)], 20.0);
    report.metric(
        "γ̇ = 20 grid study: KS θ* (λ = 1) of the extrapolated ellipsoid",
        theta_ks,
        "deg",
    );
    report.metric(
        "γ̇ = 20 grid study: KS ν* (λ = 1) of the extrapolated ellipsoid",
        nu_ks,
        "rad/s",
    );
    report.check_abs(
        "grid-converged γ̇ = 20: θ̄∞ vs KS θ* (λ = 1) of the extrapolated ellipsoid, deg",
        limit(1),
        theta_ks,
        2.0,
    );
    report.check_rel(
        "grid-converged γ̇ = 20: f∞ vs KS ν* (λ = 1) of the extrapolated ellipsoid",
        limit(0),
        nu_ks,
        0.2,
    );
    report.tables.push(Table {
        title: "Grid convergence at γ̇ = 20 1/s: y = y∞ + c hᵖ through 40³, 60³, 80³ \
                (Celik et al. 2008)"
            .into(),
        header: vec![
            "quantity".into(),
            "40³, 60³, 80³".into(),
            "ε₃₂/ε₂₁".into(),
            "observed order p".into(),
            "limit y∞".into(),
            "GCI of 80³ (F_s = 1.25)".into(),
            "limit at p − 0.5 / p + 0.5".into(),
            "first-order least squares: limit ± s.e. (largest residual)".into(),
            "60³ − limit".into(),
        ],
        rows,
    });
    let rel_err = |i: usize| {
        let (y, g) = &studies[i];
        if g.regime == Regime::Monotone {
            (y[1] - g.limit).abs()
        } else {
            (y[1] - y[2]).abs()
        }
    };
    let f_err = rel_err(0) / studies[0].0[1].abs();
    let theta_err = rel_err(1);
    report.metric(
        "60³ resolution error of f at γ̇ = 20 (|f₆₀ − f∞| / f₆₀)",
        f_err,
        "",
    );
    report.metric(
        "60³ resolution error of θ̄ at γ̇ = 20 (|θ̄₆₀ − θ̄∞|)",
        theta_err,
        "deg",
    );
    report.notes.push(format!(
        "Grid convergence (table 'Grid convergence'): the three grids of γ̇ = 20 1/s, the \
         membrane refined with the grid, fit y = y∞ + c hᵖ exactly (three values, three \
         unknowns: no residual and no standard error of its own). The order is the root of \
         ε₃₂/ε₂₁ = r₂₁ᵖ(r₃₂ᵖ − 1)/(r₂₁ᵖ − 1) (r₂₁ = 4/3, r₃₂ = 3/2), refused when the ratio is \
         negative (oscillating) or outside orders 0.05–8; the limit's uncertainty is Roache's \
         GCI of the finest grid with the three-grid safety factor 1.25 (Celik et al., J. Fluids \
         Eng. 130, 078001, 2008). Its sensitivity to the order: the limit at p ± 0.5 from the \
         two finest grids, and a first-order least-squares fit over all three (one degree of \
         freedom), with its standard error and largest residual. The two grid-converged \
         criteria apply the per-grid Keller–Skalak rules (2°, 20 %) to the extrapolated θ̄ and \
         f against KS for the extrapolated ellipsoid; they and the 80³ grid were added before \
         the 80³ result was seen. The validation grid's resolution error used below: |Δf/f| \
         = {:.2} %, |Δθ̄| = {:.2}° (its distance from the limit, or from 80³ where the ladder \
         does not converge monotonically).",
        100.0 * f_err,
        theta_err
    ));
    (f_err, theta_err)
}

/// The level-set bending run beside the Jülicher one at γ̇ = 30 on the validation grid:
/// a table, and their differences stated against the validation grid's resolution error
/// (informational criteria: the models share the limit but not their errors).
fn bending_comparison(
    report: &mut Report,
    jul: &RateResult,
    ls: &RateResult,
    res: Resolution,
    resolution_error: Option<(f64, f64)>,
) {
    let (f_err, theta_err) = resolution_error.unwrap_or((f64::NAN, f64::NAN));
    let tag = format!("γ̇ = 30, {}³, level-set bending", res.cells);
    report.metric(format!("{tag}: TT frequency"), ls.frequency, "rad/s");
    report.metric(format!("{tag}: mean inclination"), ls.theta_mean, "deg");
    report.metric(format!("{tag}: KS θ* (λ = 1)"), ls.ks[0].0, "deg");
    report.metric(format!("{tag}: KS ν* (λ = 1)"), ls.ks[0].1, "rad/s");
    report.metric(
        format!("{tag}: f vs Jülicher's"),
        (ls.frequency - jul.frequency) / jul.frequency,
        "",
    );
    report.check_rel(
        format!("{tag}: f vs Jülicher's (bound: the 60³ resolution error of f)"),
        ls.frequency,
        jul.frequency,
        f_err,
    );
    report.last_informational(BENDING_ROWS);
    report.check_abs(
        format!("{tag}: θ̄ vs Jülicher's, deg (bound: the 60³ resolution error of θ̄)"),
        ls.theta_mean,
        jul.theta_mean,
        theta_err,
    );
    report.last_informational(BENDING_ROWS);
    let row = |name: &str, r: &RateResult| {
        let mut cells = vec![name.to_string()];
        cells.extend(run_cells(r));
        cells
    };
    report.tables.push(Table {
        title: format!(
            "Bending model at the main point (γ̇ = 30 1/s, {}³, {} vertices, explicit IB, Δt = \
             {:.0e} s): Jülicher's energy (the case's) and the paper's level-set force",
            res.cells, res.vertices, res.dt
        ),
        header: vec![
            "bending".into(),
            "f (rad/s) ± half marker spread".into(),
            "θ̄ (deg)".into(),
            "swing ± (deg)".into(),
            "a1, a2, a3 (µm)".into(),
            "KS λ=1: θ* / ν*".into(),
            "max |ΔV/V|, |ΔA/A|".into(),
            "steps / wall s".into(),
        ],
        rows: vec![row("julicher", jul), row("level-set", ls)],
    });
    report.notes.push(format!(
        "Bending model (table 'Bending model'): the paper's level-set/ENO bending force \
         (quartic patches, the default surface) at the main point, everything else as the \
         Jülicher run, on the explicit IB coupling this report uses throughout (the monolithic \
         dlm solve agrees with it within the resolution error, docs/validation/stokes-coupling.md). \
         f differs by {:+.2} % and θ̄ by {:+.2}° against the validation grid's resolution error \
         of {:.2} % and {:.2}° (grid study at γ̇ = 20).",
        100.0 * (ls.frequency - jul.frequency) / jul.frequency,
        ls.theta_mean - jul.theta_mean,
        100.0 * f_err,
        theta_err
    ));
}

fn csv_rows(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .skip(1)
        .map(|l| l.split(',').map(|s| s.trim().to_string()).collect())
        .collect()
}

/// The criteria of one run against Keller–Skalak for its own ellipsoid (θ̄ within 2° of θ*,
/// frequency within 20 % of ν*, both at λ = 1) and the drift bound.
fn ks_and_drift_checks(report: &mut Report, tag: &str, r: &RateResult, drift_bound: f64) {
    report.check_abs(
        format!("{tag}: θ̄ vs KS θ* (λ = 1), deg"),
        r.theta_mean,
        r.ks[0].0,
        2.0,
    );
    report.check_rel(
        format!("{tag}: frequency vs KS ν* (λ = 1)"),
        r.frequency,
        r.ks[0].1,
        0.2,
    );
    report.check_le(format!("{tag}: max |ΔV/V₀|"), r.drift[0], drift_bound);
    report.check_le(format!("{tag}: max |ΔA/A₀|"), r.drift[1], drift_bound);
}

/// `cellflow validate tank-treading`.
pub fn tank_treading(quick: bool) -> Result<Report, String> {
    let start = std::time::Instant::now();
    let mut report = Report::new(
        "tank-treading",
        "RBC tank-treading in shear vs Keller–Skalak and rheoscope data (paper §4.4)",
        quick,
    );
    let (res, rates, revolutions, t_max) = if quick {
        (
            Resolution {
                cells: 32,
                vertices: 300,
                dt: 1e-4,
            },
            vec![45.0],
            1.6,
            2.0,
        )
    } else {
        (
            Resolution {
                cells: 60,
                vertices: 1000,
                dt: 1e-4,
            },
            vec![20.0, 30.0, 45.0],
            2.5,
            5.0,
        )
    };
    let mut results = Vec::new();
    for &gd in &rates {
        results.push(run_rate(gd, res, revolutions, t_max, &[])?);
    }
    let physical = if quick {
        None
    } else {
        Some(run_rate(30.0, res, revolutions, t_max, &PHYSICAL_RE)?)
    };
    // The shipped case's own resolution at the lowest rate: how θ̄ and the shape move with h.
    // The ladder's other two grids at γ̇ = 20 (the validation grid's run is in `results`),
    // the hold-out rate and the level-set bending model; a failed run is reported, not
    // raised, so that the rest of the report stands.
    let ladder_runs: Vec<(Resolution, Result<RateResult, String>)> = if quick {
        vec![]
    } else {
        [LADDER[0], LADDER[2]]
            .into_iter()
            .map(|r| (r, run_rate(20.0, r, revolutions, t_max, &[])))
            .collect()
    };
    let holdout = (!quick).then(|| run_rate(HOLDOUT_RATE, res, revolutions, t_max, &[]));
    let level_set = (!quick).then(|| run_rate(30.0, res, revolutions, t_max, &LEVEL_SET));
    report.case = json!({
        "case_file": CASE_FILE,
        "grid": [res.cells, res.cells, res.cells],
        "box_um": 20.0,
        "vertices": res.vertices,
        "dt_s": res.dt,
        "outer_viscosity_pa_s": MU,
        "viscosity_ratio": 1.0,
        "reynolds": results.iter().map(|r| r.reynolds).collect::<Vec<_>>(),
        "shear_rates_per_s": rates,
        "t_max_s": t_max,
        "stop_revolutions": revolutions,
        "grid_study": (!quick).then(|| json!({
            "shear_rate_per_s": 20.0,
            "grids": LADDER.map(|r| r.cells),
            "vertices": LADDER.map(|r| r.vertices),
        })),
        "holdout_shear_rate_per_s": (!quick).then_some(HOLDOUT_RATE),
        "level_set_bending": (!quick).then(|| json!({"shear_rate_per_s": 30.0, "overrides": LEVEL_SET})),
    });
    // The coarse quick grid (h = 0.625 µm, 300 vertices) leaks more volume through the
    // immersed boundary than the full one.
    let drift_bound = if quick { 0.05 } else { 0.02 };
    let mut rows = Vec::new();
    for r in &results {
        let tag = format!("γ̇ = {}", r.shear_rate);
        rows.push(rate_checks(
            &mut report,
            &tag,
            format!("{}", r.shear_rate),
            r,
            drift_bound,
        ));
    }
    match &holdout {
        Some(Ok(r)) => rows.push(rate_checks(
            &mut report,
            &format!("hold-out γ̇ = {HOLDOUT_RATE}"),
            format!("{HOLDOUT_RATE} (hold-out)"),
            r,
            drift_bound,
        )),
        Some(Err(e)) => failed_run(&mut report, &format!("hold-out γ̇ = {HOLDOUT_RATE}"), e),
        None => {}
    }
    if holdout.is_some() {
        report.notes.push(format!(
            "Hold-out: γ̇ = {HOLDOUT_RATE} 1/s was added after the grid, the membrane and the \
             criteria had been fixed on 20, 30 and 45 1/s, and is judged by the same criteria; \
             nothing was tuned on it."
        ));
    }
    if quick {
        if let Some(r) = results.iter().find(|r| r.shear_rate == 45.0) {
            report.check_rel(
                "quick f/γ̇ vs the full run's at γ̇ = 45",
                r.frequency / r.shear_rate,
                FULL_F_OVER_GD_45,
                0.25,
            );
        }
    }
    // Resolution: the γ̇ = 20 ladder (table), its three-grid convergence, and the bending
    // model's difference stated against the resolution error it gives.
    let mut resolution_error: Option<(f64, f64)> = None;
    if !quick {
        let at_60 = results
            .iter()
            .find(|r| r.shear_rate == 20.0)
            .ok_or("the validation grid did not run γ̇ = 20");
        let ladder: [(Resolution, Result<&RateResult, &str>); 3] = [
            (LADDER[0], ladder_runs[0].1.as_ref().map_err(|e| e.as_str())),
            (res, at_60),
            (LADDER[2], ladder_runs[1].1.as_ref().map_err(|e| e.as_str())),
        ];
        let mut rrows = Vec::new();
        for (r, run) in &ladder {
            let label = format!(
                "{}³ (h = {:.3} µm), {} vertices, Δt = {:.0e} s",
                r.cells,
                20.0 / r.cells as f64,
                r.vertices,
                r.dt
            );
            match run {
                Ok(x) => rrows.push(vec![
                    label,
                    format!("{:.3}", x.frequency),
                    format!("{:.2}", x.theta_mean),
                    format!("{:.2}", x.ks[0].0),
                    format!("{:+.2}", x.theta_mean - x.ks[0].0),
                    format!("{:.2}, {:.2}, {:.2}", x.axes[0], x.axes[1], x.axes[2]),
                    format!("{} / {:.0}", x.steps, x.wall),
                ]),
                Err(e) => {
                    failed_run(&mut report, &format!("{}³, γ̇ = 20", r.cells), e);
                    let mut row = vec![label, "stopped (note)".into()];
                    row.extend(std::iter::repeat_n("—".to_string(), 5));
                    rrows.push(row);
                }
            }
        }
        for (r, run) in [&ladder[0], &ladder[2]] {
            if let Ok(x) = run {
                let tag = format!("{}³ grid, γ̇ = 20", r.cells);
                report.metric(format!("{tag}: TT frequency"), x.frequency, "rad/s");
                report.metric(format!("{tag}: mean inclination"), x.theta_mean, "deg");
                report.metric(format!("{tag}: KS θ* (λ = 1)"), x.ks[0].0, "deg");
                report.metric(format!("{tag}: KS ν* (λ = 1)"), x.ks[0].1, "rad/s");
            }
        }
        report.tables.push(Table {
            title: "Resolution: γ̇ = 20 1/s on three grids, the membrane refined with the grid \
                    (40³ is the shipped case's, 60³ the validation grid)"
                .into(),
            header: vec![
                "grid, membrane, Δt".into(),
                "f (rad/s)".into(),
                "θ̄ (deg)".into(),
                "KS θ* λ=1 (deg)".into(),
                "θ̄ − θ*".into(),
                "a1, a2, a3 (µm)".into(),
                "steps / wall s".into(),
            ],
            rows: rrows,
        });
        if let (Ok(c), Ok(f)) = (&ladder[0].1, &ladder[1].1) {
            report.notes.push(format!(
                "Resolution: Keller–Skalak's θ* depends on the thickness a2 of the ellipsoid (a \
                 thinner one lies flatter). At γ̇ = 20 1/s, θ̄ − θ* is {:+.2}° with a2 = {:.2} µm on \
                 the shipped case's grid ({}³, {} vertices) and {:+.2}° with a2 = {:.2} µm on the \
                 validation grid ({}³, {} vertices, the paper's membrane); the criteria use the \
                 validation grid (table 'Resolution').",
                c.theta_mean - c.ks[0].0,
                c.axes[1],
                LADDER[0].cells,
                LADDER[0].vertices,
                f.theta_mean - f.ks[0].0,
                f.axes[1],
                res.cells,
                res.vertices
            ));
        }
        if let [(_, Ok(c)), (_, Ok(m)), (_, Ok(f))] = &ladder {
            resolution_error = Some(grid_study(&mut report, [*c, *m, *f]));
        }
    }
    if let Some(run) = &level_set {
        let jul = results.iter().find(|r| r.shear_rate == 30.0);
        match (run, jul) {
            (Ok(l), Some(j)) => bending_comparison(&mut report, j, l, res, resolution_error),
            (Err(e), _) => {
                report.check_ge("level-set bending, γ̇ = 30: the run completes", 0.0, 1.0);
                report.last_informational(
                    "the paper's bending model beside the default; not a verdict",
                );
                report.notes.push(format!(
                    "Bending model: the level-set run at γ̇ = 30 stopped: {e}"
                ));
            }
            (Ok(_), None) => {}
        }
    }
    if let Some(r) = &physical {
        let tag = "physical Re, γ̇ = 30";
        report.metric(format!("{tag}: Reynolds number"), r.reynolds, "");
        report.metric(format!("{tag}: TT frequency"), r.frequency, "rad/s");
        report.metric(format!("{tag}: f/γ̇"), r.frequency / r.shear_rate, "");
        report.metric(format!("{tag}: mean inclination"), r.theta_mean, "deg");
        report.metric(format!("{tag}: KS θ* (λ = 1)"), r.ks[0].0, "deg");
        report.metric(format!("{tag}: KS ν* (λ = 1)"), r.ks[0].1, "rad/s");
        ks_and_drift_checks(&mut report, tag, r, drift_bound);
        report.tables.push(Table {
            title: format!(
                "Physically small Reynolds number (γ̇ = 30 1/s, Re = {:.2e}): {}; Δt = 1e-4 s",
                r.reynolds,
                PHYSICAL_RE.join(", ")
            ),
            header: vec![
                "f (rad/s) ± half marker spread".into(),
                "f/γ̇".into(),
                "θ̄ (deg)".into(),
                "swing ± (deg)".into(),
                "a1, a2, a3 (µm)".into(),
                "KS λ=1: θ* / ν*".into(),
                "max |ΔV/V|, |ΔA/A|".into(),
                "steps / wall s".into(),
            ],
            rows: vec![{
                let mut cells = run_cells(r);
                cells.insert(1, format!("{:.4}", r.frequency / r.shear_rate));
                cells
            }],
        });
    }
    report.tables.push(Table {
        title: "Simulated tank-treading (λ = 1) and Keller–Skalak for the simulated ellipsoid"
            .into(),
        header: vec![
            "γ̇ (1/s)".into(),
            "f (rad/s) ± half marker spread".into(),
            "f/γ̇".into(),
            "θ̄ (deg)".into(),
            "swing ± (deg)".into(),
            "a1, a2, a3 (µm)".into(),
            "KS λ=1: θ* / ν*".into(),
            "KS λ=0.29: θ* / ν*".into(),
            "max |ΔV/V|, |ΔA/A|".into(),
            "max slip".into(),
            "steps / wall s".into(),
        ],
        rows,
    });
    // Experimental data.
    let tst = csv_rows(TST);
    let fis = csv_rows(FISCHER);
    let num = |s: &String| s.parse::<f64>().unwrap_or(f64::NAN);
    let mut erows = Vec::new();
    for r in &tst {
        erows.push(vec![
            "Tran-Son-Tay 1984 (young, 35 cP, λ ≈ 0.29)".into(),
            r[0].clone(),
            format!("{} ± {}", r[5], r[6]),
            format!("{:.4}", num(&r[5]) / num(&r[0])),
            "—".into(),
        ]);
    }
    for r in fis.iter().filter(|r| r[8] == "dextran23cP") {
        erows.push(vec![
            "Fischer 1980 (one cell, 23 cP)".into(),
            r[0].clone(),
            format!("{:.2}", 2.0 * std::f64::consts::PI * num(&r[1])),
            format!(
                "{:.4}",
                2.0 * std::f64::consts::PI * num(&r[1]) / num(&r[0])
            ),
            r[4].clone(),
        ]);
    }
    report.tables.push(Table {
        title: "Rheoscope data (frequency as 2π/T_rev; Fischer's f in rev/s × 2π)".into(),
        header: vec![
            "source".into(),
            "γ̇ (1/s)".into(),
            "f (rad/s)".into(),
            "f/γ̇".into(),
            "θ (deg)".into(),
        ],
        rows: erows,
    });
    report.notes.push(
        "Viscosity ratio: the fictitious-domain method has one viscosity, so the simulated cell has λ = μ_in/μ_out = 1; the experiments had λ ≈ 0.29 (Tran-Son-Tay: 10 cP cytoplasm in 35 cP dextran) or less. Keller–Skalak gives ν ∝ 1/(f₂ − λf₁): for the simulated ellipsoid the columns 'KS λ=1' and 'KS λ=0.29' show how much faster a cell of the same shape would tank-tread at the experimental ratio. The simulated frequency should be compared with KS at λ = 1; the data lie near KS at λ = 0.29 with membrane dissipation (formulas.md §3: with d = 3 KS is within 8 % of Tran-Son-Tay).".into(),
    );
    report.notes.push(format!(
        "Coupling and time step: explicit immersed boundary (coupling.scheme = \"ib\") at Δt = {} s. Measured on this case: the partitioned DLM-IE solid step (scheme \"dlm\" with coupling.fluid_response = \"mass\") does not converge here — at Re = 0.01 and these time steps Δt ≫ √(M/K) (fictitious mass per vertex M = ρ c h a₀), the solid step is quasi-static and its Jacobian becomes indefinite where springs are in compression (Newton line-search stalls at max|G| ≈ 1e-4–1e-2 h after 70–200 steps at 40³, Δt = 1e-4–5e-4 s). The monolithic solve (fluid_response = \"full\"), which sees the fluid's response, runs this case at 10× the step within the resolution error of this report's numbers (docs/validation/stokes-coupling.md); explicit IB is kept here as the reference those comparisons are made against. The case uses the paper's global area and volume moduli (4359 µN/m, 5.81e4 Pa) with the backward-Euler viscous step: `cellflow check` measures it stable at 1e-4 and 2e-4 s (most negative amplification +0.010, −0.234). With Crank–Nicolson the same moduli probe unstable at 1e-4 and 5e-5 s (stable at 2.5e-5 s), and Fedosov's weaker values at this mesh resolution (k_s = 4900 k_BT/l₀² ≈ 130 µN/m, k_v = 5000 k_BT/l₀³ ≈ 336 Pa at l₀ = 0.39 µm), stable with Crank–Nicolson at 1e-4 s, let the cell lose 2.2 % of its volume at 30 1/s (f = 8.09 rad/s against 9.33 rad/s with the paper's moduli, 2 s runs of the case).",
        res.dt
    ));
    // Plots.
    let gd_line: Vec<f64> = (0..=60).map(|i| 5.0 + i as f64 * 1.0).collect();
    let mut series = vec![Series::points(
        "cellflow (λ = 1)",
        results.iter().map(|r| r.shear_rate).collect(),
        results.iter().map(|r| r.frequency).collect(),
    )];
    if let Some(Ok(r)) = &holdout {
        series.push(Series::points(
            "cellflow hold-out (λ = 1)",
            vec![r.shear_rate],
            vec![r.frequency],
        ));
    }
    if let Some(r) = results
        .iter()
        .find(|r| r.shear_rate == 30.0)
        .or(results.first())
    {
        let shape = KsShape::new(r.axes[0], r.axes[1], r.axes[2]);
        for (lam, label) in [
            (1.0, "KS, simulated shape, λ = 1"),
            (LAMBDA_EXP, "KS, simulated shape, λ = 0.29"),
        ] {
            series.push(Series::line(
                label,
                gd_line.clone(),
                gd_line
                    .iter()
                    .map(|&g| {
                        shape
                            .steady(g, lam)
                            .map(|(_, n)| n.abs())
                            .unwrap_or(f64::NAN)
                    })
                    .collect(),
            ));
        }
    }
    series.push(Series::error_bars(
        "Tran-Son-Tay 1984 (young cells)",
        tst.iter().map(|r| num(&r[0])).collect(),
        tst.iter().map(|r| num(&r[5])).collect(),
        tst.iter().map(|r| num(&r[5]) - num(&r[6])).collect(),
        tst.iter().map(|r| num(&r[5]) + num(&r[6])).collect(),
    ));
    let fis_d: Vec<&Vec<String>> = fis.iter().filter(|r| r[8] == "dextran23cP").collect();
    series.push(Series::points(
        "Fischer 1980 (one cell)",
        fis_d.iter().map(|r| num(&r[0])).collect(),
        fis_d
            .iter()
            .map(|r| 2.0 * std::f64::consts::PI * num(&r[1]))
            .collect(),
    ));
    report.plots.push(Plot {
        title: "Tank-treading frequency vs shear rate".into(),
        x_label: "shear rate (1/s)".into(),
        y_label: "f (rad/s)".into(),
        log_x: false,
        log_y: false,
        series,
    });
    report.plots.push(Plot {
        title: "Inclination: mean and swinging range".into(),
        x_label: "shear rate (1/s)".into(),
        y_label: "θ (deg)".into(),
        log_x: false,
        log_y: false,
        series: vec![
            Series::error_bars(
                "cellflow θ̄ and swing",
                results.iter().map(|r| r.shear_rate).collect(),
                results.iter().map(|r| r.theta_mean).collect(),
                results
                    .iter()
                    .map(|r| r.theta_mean - r.theta_amplitude)
                    .collect(),
                results
                    .iter()
                    .map(|r| r.theta_mean + r.theta_amplitude)
                    .collect(),
            ),
            Series::points(
                "KS θ* (λ = 1, simulated shape)",
                results.iter().map(|r| r.shear_rate).collect(),
                results.iter().map(|r| r.ks[0].0).collect(),
            ),
            Series::points(
                "Fischer 1980",
                fis_d.iter().map(|r| num(&r[0])).collect(),
                fis_d.iter().map(|r| num(&r[4])).collect(),
            ),
        ],
    });
    if let Some(r) = results
        .iter()
        .find(|r| r.shear_rate == 30.0)
        .or(results.first())
    {
        let tr = &r.trace;
        report.plots.push(Plot {
            title: format!("γ̇ = {} 1/s: inclination and marker angle", r.shear_rate),
            x_label: "t (s)".into(),
            y_label: "deg".into(),
            log_x: false,
            log_y: false,
            series: vec![
                Series::line(
                    "θ (deg)",
                    tr.t.clone(),
                    tr.theta.iter().map(|v| v.to_degrees()).collect(),
                ),
                Series::line(
                    "marker 0 angle / 10 (deg)",
                    tr.t.clone(),
                    tr.markers[0]
                        .iter()
                        .map(|v| v.to_degrees() / 10.0)
                        .collect(),
                ),
            ],
        });
    }
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run whose observables follow `y∞ + c h` on the ladder's grids.
    fn synthetic(cells: usize, gd: f64) -> RateResult {
        let h = 20.0 / cells as f64;
        let axes = [4.4 - 0.2 * h, 1.2 + 0.3 * h, 4.2];
        let shape = KsShape::new(axes[0], axes[1], axes[2]);
        let ks = [1.0, LAMBDA_EXP].map(|lam| {
            shape
                .steady(gd, lam)
                .map(|(t, n)| (t.to_degrees(), n.abs()))
                .unwrap_or((f64::NAN, f64::NAN))
        });
        RateResult {
            shear_rate: gd,
            frequency: 5.0 * (1.0 + 0.2 * h),
            frequency_spread: 0.01,
            revolutions: 2.0,
            theta_mean: ks_at([4.4, 1.2, 4.2], gd).0 - 1.0 * h,
            theta_amplitude: 2.0,
            axes,
            ks,
            drift: [1e-4, 1e-4],
            membrane_power: 0.0,
            max_slip: 1e-3,
            steps: 1,
            wall: 1.0,
            t_from: 0.0,
            reynolds: 0.01,
            trace: ShearTrace::default(),
        }
    }

    /// The grid study recovers a first-order ladder's limits, states the 60³ error it
    /// implies, and judges the converged values against KS; the bending comparison states
    /// its difference against that error and does not count in the verdict.
    #[test]
    fn grid_study_extrapolates_the_ladder_and_states_the_resolution_error() {
        let runs = LADDER.map(|r| synthetic(r.cells, 20.0));
        let mut report = Report::new("t", "t", false);
        let (f_err, theta_err) = grid_study(&mut report, [&runs[0], &runs[1], &runs[2]]);
        let h60 = 20.0 / 60.0;
        let f60 = 5.0 * (1.0 + 0.2 * h60);
        assert!((f_err - (f60 - 5.0) / f60).abs() < 1e-9, "{f_err}");
        assert!((theta_err - h60).abs() < 1e-9, "{theta_err}");
        let metric = |name: &str| {
            report
                .metrics
                .iter()
                .find(|m| m.name == name)
                .map(|m| m.value)
                .unwrap()
        };
        assert!((metric("γ̇ = 20 grid study, f: observed order") - 1.0).abs() < 1e-6);
        assert!((metric("γ̇ = 20 grid study, f: extrapolated") - 5.0).abs() < 1e-9);
        // θ̄∞ lies on KS θ* of the limit shape (h → 0) by construction, and f∞ = 5 rad/s
        // within 20 % of its ν*: both criteria pass.
        assert!(report.passed(), "{:?}", report.failures());
        // A converged θ̄ 3° off KS fails.
        let mut off = runs.clone();
        off.iter_mut().for_each(|r| r.theta_mean -= 3.0);
        let mut bad = Report::new("t", "t", false);
        grid_study(&mut bad, [&off[0], &off[1], &off[2]]);
        assert!(!bad.passed());

        let jul = synthetic(60, 30.0);
        let mut ls = jul.clone();
        ls.frequency *= 1.0 + 0.5 * f_err;
        ls.theta_mean += 2.0 * theta_err;
        bending_comparison(&mut report, &jul, &ls, LADDER[1], Some((f_err, theta_err)));
        let c: Vec<_> = report.criteria.iter().rev().take(2).collect();
        assert!(c.iter().all(|c| c.informational.is_some()));
        assert!(!c[0].pass && c[1].pass, "θ̄ outside its bound, f inside");
        assert!(report.passed(), "informational rows never fail the report");
    }
}
