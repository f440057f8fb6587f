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
//! Δt = 1e-4 s, and reruns γ̇ = 20 1/s on the shipped case's 40³ grid with 500 vertices to show
//! how the shape and θ̄ move with h (on the coarse grid the cell stays thicker and lies about
//! 3.6° flatter than KS predicts for it); the quick run uses 32³ with 300 vertices.
//!
//! The full run adds a physically-small-Reynolds-number variant at γ̇ = 30 1/s
//! ([`PHYSICAL_RE`]): the medium's real density (Re = 1.7e-4), with the shipped case's
//! backward-Euler viscous step (Crank–Nicolson's grid modes near −1 make explicit membranes
//! marginal there) and the paper's global area and volume moduli, with the same criteria.

use serde_json::json;

use crate::keller_skalak::KsShape;
use crate::report::{Plot, Report, Series, Table};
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
        max_slip: tr.max_slip,
        steps: tr.steps,
        wall: tr.wall,
        t_from,
        reynolds,
        trace: tr,
    })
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
    let coarse = if quick {
        None
    } else {
        let r = Resolution {
            cells: 40,
            vertices: 500,
            dt: 1e-4,
        };
        Some((r, run_rate(20.0, r, revolutions, t_max, &[])?))
    };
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
    });
    // The coarse quick grid (h = 0.625 µm, 300 vertices) leaks more volume through the
    // immersed boundary than the full one.
    let drift_bound = if quick { 0.05 } else { 0.02 };
    let mut rows = Vec::new();
    for r in &results {
        let tag = format!("γ̇ = {}", r.shear_rate);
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
        ks_and_drift_checks(&mut report, &tag, r, drift_bound);
        rows.push(vec![
            format!("{}", r.shear_rate),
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
        ]);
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
    if let Some((cres, c)) = &coarse {
        let mut rrows = Vec::new();
        let fine = results.iter().find(|r| r.shear_rate == c.shear_rate);
        for (label, r) in [
            (
                format!(
                    "{}³ (h = {:.3} µm), {} vertices, Δt = {:.0e} s",
                    cres.cells,
                    20.0 / cres.cells as f64,
                    cres.vertices,
                    cres.dt
                ),
                Some(c),
            ),
            (
                format!(
                    "{}³ (h = {:.3} µm), {} vertices, Δt = {:.0e} s",
                    res.cells,
                    20.0 / res.cells as f64,
                    res.vertices,
                    res.dt
                ),
                fine,
            ),
        ] {
            let Some(r) = r else { continue };
            rrows.push(vec![
                label,
                format!("{:.3}", r.frequency),
                format!("{:.2}", r.theta_mean),
                format!("{:.2}", r.ks[0].0),
                format!("{:+.2}", r.theta_mean - r.ks[0].0),
                format!("{:.2}, {:.2}, {:.2}", r.axes[0], r.axes[1], r.axes[2]),
                format!("{} / {:.0}", r.steps, r.wall),
            ]);
        }
        report.metric(
            format!(
                "coarse grid ({}³), γ̇ = {}: mean inclination",
                cres.cells, c.shear_rate
            ),
            c.theta_mean,
            "deg",
        );
        report.metric(
            format!(
                "coarse grid ({}³), γ̇ = {}: KS θ* (λ = 1)",
                cres.cells, c.shear_rate
            ),
            c.ks[0].0,
            "deg",
        );
        report.tables.push(Table {
            title: format!(
                "Resolution: γ̇ = {} 1/s on the shipped case's grid and on the validation grid",
                c.shear_rate
            ),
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
        if let Some(f) = fine {
            report.notes.push(format!(
                "Resolution: Keller–Skalak's θ* depends on the thickness a2 of the ellipsoid (a \
                 thinner one lies flatter). At γ̇ = {} 1/s, θ̄ − θ* is {:+.2}° with a2 = {:.2} µm on \
                 the shipped case's grid ({}³, {} vertices) and {:+.2}° with a2 = {:.2} µm on the \
                 validation grid ({}³, {} vertices, the paper's membrane); the criteria use the \
                 validation grid (table 'Resolution').",
                c.shear_rate,
                c.theta_mean - c.ks[0].0,
                c.axes[1],
                cres.cells,
                cres.vertices,
                f.theta_mean - f.ks[0].0,
                f.axes[1],
                res.cells,
                res.vertices
            ));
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
            rows: vec![vec![
                format!("{:.3} ± {:.3}", r.frequency, 0.5 * r.frequency_spread),
                format!("{:.4}", r.frequency / r.shear_rate),
                format!("{:.2}", r.theta_mean),
                format!("{:.2}", r.theta_amplitude),
                format!("{:.2}, {:.2}, {:.2}", r.axes[0], r.axes[1], r.axes[2]),
                format!("{:.2} / {:.3}", r.ks[0].0, r.ks[0].1),
                format!("{:.1e} / {:.1e}", r.drift[0], r.drift[1]),
                format!("{} / {:.0}", r.steps, r.wall),
            ]],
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
        "Coupling and time step: explicit immersed boundary (coupling.scheme = \"ib\") at Δt = {} s. Measured on this case: the DLM-IE solid step (scheme \"dlm\") does not converge here — at Re = 0.01 and these time steps Δt ≫ √(M/K) (fictitious mass per vertex M = ρ c h a₀), the solid step is quasi-static and its Jacobian becomes indefinite where springs are in compression (Newton line-search stalls at max|G| ≈ 1e-4–1e-2 h after 70–200 steps at 40³, Δt = 1e-4–5e-4 s). The case uses the paper's global area and volume moduli (4359 µN/m, 5.81e4 Pa) with the backward-Euler viscous step: `cellflow check` measures it stable at 1e-4 and 2e-4 s (most negative amplification +0.010, −0.234). With Crank–Nicolson the same moduli probe unstable at 1e-4 and 5e-5 s (stable at 2.5e-5 s), and Fedosov's weaker values at this mesh resolution (k_s = 4900 k_BT/l₀² ≈ 130 µN/m, k_v = 5000 k_BT/l₀³ ≈ 336 Pa at l₀ = 0.39 µm), stable with Crank–Nicolson at 1e-4 s, let the cell lose 2.2 % of its volume at 30 1/s (f = 8.09 rad/s against 9.33 rad/s with the paper's moduli, 2 s runs of the case).",
        res.dt
    ));
    // Plots.
    let gd_line: Vec<f64> = (0..=40).map(|i| 5.0 + i as f64 * 1.0).collect();
    let mut series = vec![Series::points(
        "cellflow (λ = 1)",
        results.iter().map(|r| r.shear_rate).collect(),
        results.iter().map(|r| r.frequency).collect(),
    )];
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
