//! `cellflow validate membrane-viscosity`: the red cell of `cases/tank-treading.toml` with a
//! viscous membrane (`[cells.membrane] shear_viscosity`, `cellflow_core::membrane::viscosity`)
//! and its cytoplasm at λ = 0.29, against the rheoscope frequencies of Tran-Son-Tay, Sutera &
//! Rao (1984).
//!
//! **Parameter from the literature, not tuned here.** `η_s = 0.96e-7 N·s/m`: Tran-Son-Tay et
//! al.'s own membrane viscosity for young cells at 28.6 1/s (their Table III, 0.96 × 10⁻⁴
//! dyn·s/cm, `../shared/data/tran_son_tay1984_table3_energetics.csv`), inferred by them with
//! the Keller–Skalak model from the same frequencies; the surface dilatational viscosity is
//! 0 (the membrane's area is held by its area constraints). The 28.6 1/s row therefore
//! checks that cellflow's viscous membrane (a Boussinesq–Scriven surface on a deforming,
//! resolved cell) dissipates as TST's fixed-ellipsoid Keller–Skalak membrane did for the
//! frequency they measured; the 42.9 and 57.1 1/s rows are predictions with that one value
//! (TST's own inversion gives 0.72 and 0.53 there: their η_m falls with the rate, so a
//! constant η_s must predict lower frequencies than measured if the two models agree).
//!
//! **Criteria** (set before any run): the frequency within TST's SD plus the 60³ grid's
//! resolution error (2.3 %, tank-treading report) at each rate. Informational: θ̄ and the
//! purely elastic membrane's frequencies (the viscosity-contrast report: 8.89 / 13.48 / 17.92
//! rad/s).
//!
//! **Quick** (seconds): the capsule of `cases/capsule-shear.toml` (Re = 0.1, IB, 500 vertices,
//! 32³, Ca = 0.05, backward Euler) at η_s/(µa) = 0 and 1: a viscous membrane deforms less
//! (Yazdani & Bagchi 2013, J. Fluid Mech. 718:569, Fig. 3: D falls with the membrane
//! viscosity at every Ca), and the run stays stable although η_s/(µh) = 8 exceeds the
//! explicit force's limit (the scheme, `cellflow_core::coupling::membrane_viscosity`).

use serde_json::json;

use crate::report::{Report, Series, Table};
use crate::tank_treading::{run_rate, Resolution};
use crate::viscosity_contrast::{
    capsule_case, capsule_run, frequency_plot, CAPSULE_MU, GRID_ERROR_60, INTERIOR, TST_YOUNG,
};

/// Tran-Son-Tay et al. 1984, Table III, young cells at 28.6 1/s (N·s/m).
const ETA_S: f64 = 0.96e-7;
/// The elastic membrane's frequencies at λ = 0.29 on the same grid (viscosity-contrast
/// report, rad/s).
const ELASTIC_F: [f64; 3] = [8.89, 13.48, 17.92];

/// The capsule's time-mean Taylor deformation, inclination (deg) and wall seconds over the
/// last quarter of `steps` steps at surface viscosity `eta` (solver units), Ca = 0.05.
fn capsule(eta: f64, steps: usize) -> Result<(f64, f64, f64), String> {
    let extra = [
        "fluid.viscous=\"backward-euler\"".to_string(),
        format!("cells.0.membrane.shear_viscosity={eta}"),
    ];
    let r = capsule_run(0.05, 1.0, "semi-implicit", steps, 0.01, &extra)
        .map_err(|e| format!("η_s = {eta}: {e}"))?;
    Ok((r.d, r.theta, r.wall))
}

fn capsule_section(report: &mut Report) -> Result<(), String> {
    let steps = 300;
    let (d0, t0, w0) = capsule(0.0, steps)?;
    let (d1, t1, w1) = capsule(CAPSULE_MU, steps)?;
    report.check_le(
        "Capsule Ca = 0.05: D at η_s/(µa) = 1 below D at η_s = 0 (Yazdani & Bagchi 2013)",
        d1,
        d0,
    );
    report.check_le(
        "Capsule Ca = 0.05: θ at η_s/(µa) = 1 below θ at η_s = 0 (deg; Yazdani & Bagchi 2013)",
        t1,
        t0,
    );
    report.tables.push(Table {
        title: format!(
            "Capsule in shear (cases/capsule-shear.toml, Re = 0.1, IB, 500 vertices, 32³, Ca = 0.05, backward Euler), {steps} steps of 0.01, means over the last quarter"
        ),
        header: vec![
            "η_s/(µa)".into(),
            "D".into(),
            "θ (deg)".into(),
            "wall s".into(),
        ],
        rows: vec![
            vec!["0".into(), format!("{d0:.4}"), format!("{t0:.2}"), format!("{w0:.0}")],
            vec!["1".into(), format!("{d1:.4}"), format!("{t1:.2}"), format!("{w1:.0}")],
        ],
    });
    Ok(())
}

fn rbc_section(report: &mut Report) -> Result<(), String> {
    let res = Resolution {
        cells: 60,
        vertices: 1000,
        dt: 1e-4,
    };
    let viscous = format!("cells.0.membrane.shear_viscosity=\"{ETA_S} N*s/m\"");
    let (mut rows, mut f_sim) = (Vec::new(), Vec::new());
    for (i, &(gd, f_exp, sd)) in TST_YOUNG.iter().enumerate() {
        let r = run_rate(gd, res, 2.5, 5.0, &[INTERIOR, &viscous])?;
        let role = if i == 0 {
            "the rate η_s was inferred at (by TST)"
        } else {
            "prediction"
        };
        report.check_abs(
            format!("RBC λ = 0.29, η_s = {ETA_S:.2e} N·s/m, γ̇ = {gd} 1/s ({role}): tank-treading frequency against Tran-Son-Tay 1984 (SD + 60³ resolution error)"),
            r.frequency,
            f_exp,
            sd + GRID_ERROR_60 * f_exp,
        );
        report.metric(format!("theta_mean_{gd}"), r.theta_mean, "deg");
        f_sim.push((gd, r.frequency));
        rows.push(vec![
            format!("{gd}"),
            format!("{:.3} ± {:.3}", r.frequency, 0.5 * r.frequency_spread),
            format!("{f_exp} ± {sd}"),
            format!("{}", ELASTIC_F[i]),
            format!("{:.2}", r.theta_mean),
            format!("{:.2}, {:.2}, {:.2}", r.axes[0], r.axes[1], r.axes[2]),
            format!("{:.1e}, {:.1e}", r.drift[0], r.drift[1]),
            format!("{:.1e}", r.max_slip),
            format!("{} / {:.0}", r.steps, r.wall),
        ]);
    }
    report.tables.push(Table {
        title: format!("Red cell with a viscous membrane (η_s = {ETA_S:.2e} N·s/m, TST Table III at 28.6 1/s) and λ = 0.29 (10 cP in 35 cP), 60³ / 1000 vertices, Δt = 1e-4 s, against Tran-Son-Tay et al. 1984 (Table I, young cells); the elastic column (informational) is the viscosity-contrast report's membrane without viscosity"),
        header: vec![
            "γ̇ (1/s)".into(),
            "f (rad/s) ± half marker spread".into(),
            "TST f ± SD".into(),
            "elastic f (informational)".into(),
            "θ̄ (deg, informational)".into(),
            "a1, a2, a3 (µm)".into(),
            "max |ΔV/V|, |ΔA/A|".into(),
            "max slip".into(),
            "steps / wall s".into(),
        ],
        rows,
    });
    report.plots.push(frequency_plot(
        "Red cell with a viscous membrane: tank-treading frequency",
        vec![
            Series::points(
                "cellflow, viscous membrane, λ = 0.29",
                f_sim.iter().map(|v| v.0).collect(),
                f_sim.iter().map(|v| v.1).collect(),
            ),
            Series::points(
                "cellflow, elastic membrane, λ = 0.29",
                TST_YOUNG.iter().map(|v| v.0).collect(),
                ELASTIC_F.to_vec(),
            ),
        ],
    ));
    Ok(())
}

/// The report (`quick`: the capsule only).
pub fn membrane_viscosity(quick: bool) -> Result<Report, String> {
    let start = std::time::Instant::now();
    let mut report = Report::new(
        "membrane-viscosity",
        "Membrane viscosity: a capsule's deformation, and the red cell's tank-treading frequency against Tran-Son-Tay 1984 with their membrane viscosity",
        quick,
    );
    report.case = json!({
        "capsule": "cases/capsule-shear.toml with fluid.reynolds = 0.1, fluid.viscous = backward-euler, coupling.scheme = ib, 500 vertices, Ca = 0.05",
        "rbc": "cases/tank-treading.toml with cells.0.interior_viscosity = 10 cP (λ = 0.29) and cells.0.membrane.shear_viscosity = 0.96e-7 N*s/m",
        "scheme": "implicit viscous force with the local mobility 1/(6π µ_min h), lagged one step, under-relaxed by 1/2 (cellflow_core::coupling::membrane_viscosity)",
    });
    report.notes.push(
        "The membrane viscosity is Tran-Son-Tay et al.'s own value at the lowest rate (Table \
         III, young cells, 28.6 1/s), taken unchanged; nothing was tuned on these runs, and \
         every tolerance was set before them. Their Keller–Skalak inversion gives a membrane \
         viscosity falling with the rate (0.96, 0.72, 0.53 × 1e-7 N·s/m at 28.6, 42.9, 57.1 \
         1/s): a model with one constant η_s that matches at 28.6 1/s is expected to fall \
         below the measured frequency at the higher rates. The red cell's interior viscosity, \
         grid and step are the viscosity-contrast report's."
            .into(),
    );
    capsule_section(&mut report)?;
    if !quick {
        rbc_section(&mut report)?;
    }
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

/// The calibration's two points at 28.6 1/s (N·s/m), chosen to bracket Tran-Son-Tay's
/// 6.22 rad/s from the literature-value run (η_s = 0.96e-7: 7.89 rad/s; elastic: 8.89).
const CALIBRATION: [f64; 2] = [2.0e-7, 3.0e-7];

/// The fixed point of the lagged force in a coupled run: a capsule in shear (the quick
/// section's set-up, η_s/(µa) = 1) run to steady tank-treading; over its last 50 steps the
/// power the lagged force takes from the membrane, `−F_vⁿ·Uⁿ`, against the exact force's
/// dissipation `Uⁿ·K Uⁿ` (`CoupledStepStats::membrane_dissipation`), `Uⁿ = I(Xⁿ)uⁿ`.
fn fixed_point_section(report: &mut Report) -> Result<(), String> {
    use cellflow_core::coupling::{Stencils, Transfer};
    use cellflow_core::Vec3;
    use cellflow_io::solver::{build_coupled_solver, initial_coupled_state};
    let extra = [
        "fluid.viscous=\"backward-euler\"".to_string(),
        format!("cells.0.membrane.shear_viscosity={CAPSULE_MU}"),
    ];
    let rc = capsule_case(0.05, 1.0, "semi-implicit", 0.01, &extra)?;
    let mut solver = build_coupled_solver(&rc)?;
    let mut state = initial_coupled_state(&rc, &solver)?;
    let transfer = Transfer::new(&rc.grid, rc.coupling.kernel);
    let mut st = Stencils::new();
    let (steps, last) = (300, 50);
    let (mut power, mut exact) = (0.0, 0.0);
    let mut u = vec![Vec3::ZERO; state.cells[0].x.len()];
    for k in 0..steps {
        transfer
            .locate(&state.cells[0].x, &mut st)
            .map_err(|e| e.to_string())?;
        transfer.interpolate(&st, &state.fluid.u, &mut u);
        let s = solver
            .step(&mut state, 0.01)
            .map_err(|e| format!("capsule: step {}: {e}", k + 1))?;
        if k >= steps - last {
            let f = &state.cells[0].viscous;
            power -= f.iter().zip(&u).map(|(a, b)| a.dot(*b)).sum::<f64>();
            exact += s.membrane_dissipation;
        }
    }
    report.check_rel(
        "Capsule Ca = 0.05, η_s/(µa) = 1, steady: power of the lagged viscous force −F_v·U against the exact dissipation U·KU (last 50 of 300 steps)",
        power,
        exact,
        0.01,
    );
    Ok(())
}

/// The calibrated set: η_s from the two runs at 28.6 1/s by linear interpolation to TST's
/// frequency, then that η_s at all three rates.
fn calibrated_section(report: &mut Report) -> Result<(), String> {
    let res = Resolution {
        cells: 60,
        vertices: 1000,
        dt: 1e-4,
    };
    let (gd0, f0, _) = TST_YOUNG[0];
    let set = |eta: f64| format!("cells.0.membrane.shear_viscosity=\"{eta:.4e} N*s/m\"");
    let mut cal = Vec::new();
    for &eta in &CALIBRATION {
        let r = run_rate(gd0, res, 2.5, 6.0, &[INTERIOR, &set(eta)])?;
        cal.push((eta, r));
    }
    let (ea, fa) = (cal[0].0, cal[0].1.frequency);
    let (eb, fb) = (cal[1].0, cal[1].1.frequency);
    let eta_c = ea + (f0 - fa) * (eb - ea) / (fb - fa);
    let bracketed = (fa - f0) * (fb - f0) <= 0.0;
    report.metric("eta_s_calibrated", eta_c, "N s/m");
    report.check_ge(
        "Calibration at 28.6 1/s: the two runs bracket Tran-Son-Tay's 6.22 rad/s (1 = yes)",
        if bracketed { 1.0 } else { 0.0 },
        1.0,
    );
    let mut rows = Vec::new();
    for (eta, r) in &cal {
        rows.push(row(
            &format!("{eta:.2e} (calibration point)"),
            r,
            gd0,
            f0,
            TST_YOUNG[0].2,
        ));
    }
    let mut f_sim = Vec::new();
    for (i, &(gd, f_exp, sd)) in TST_YOUNG.iter().enumerate() {
        let r = run_rate(gd, res, 2.5, 6.0, &[INTERIOR, &set(eta_c)])?;
        let role = if i == 0 {
            "calibrated here"
        } else {
            "prediction"
        };
        report.check_abs(
            format!("RBC λ = 0.29, calibrated η_s = {eta_c:.3e} N·s/m, γ̇ = {gd} 1/s ({role}): tank-treading frequency against Tran-Son-Tay 1984 (SD + 60³ resolution error)"),
            r.frequency,
            f_exp,
            sd + GRID_ERROR_60 * f_exp,
        );
        if i == 0 {
            report.last_informational(
                "the calibration's own rate: η_s was interpolated to this frequency; the row shows how well the linear interpolation hit it",
            );
        }
        f_sim.push((gd, r.frequency));
        rows.push(row(&format!("{eta_c:.3e} (calibrated)"), &r, gd, f_exp, sd));
    }
    report.tables.push(Table {
        title: "Calibrated membrane viscosity: η_s interpolated at 28.6 1/s between the two calibration runs, then run at 28.6 (check) and predicted at 42.9 and 57.1 1/s; λ = 0.29, 60³ / 1000 vertices, Δt = 1e-4 s; membrane dissipation D_m (time mean) against Tran-Son-Tay's Keller–Skalak value (Table III, young cells)".into(),
        header: rate_header(),
        rows,
    });
    report.plots.push(frequency_plot(
        "Red cell, calibrated membrane viscosity: tank-treading frequency",
        vec![Series::points(
            "cellflow, calibrated η_s, λ = 0.29",
            f_sim.iter().map(|v| v.0).collect(),
            f_sim.iter().map(|v| v.1).collect(),
        )],
    ));
    Ok(())
}

/// Tran-Son-Tay et al. 1984, Table III, young cells: membrane dissipation D_m (W) at 28.6,
/// 42.9, 57.1 1/s (0.020, 0.043, 0.074 × 1e-6 erg/s).
const TST_DM: [f64; 3] = [0.020e-13, 0.043e-13, 0.074e-13];

fn tst_dm(gd: f64) -> f64 {
    TST_YOUNG
        .iter()
        .position(|v| v.0 == gd)
        .map_or(f64::NAN, |i| TST_DM[i])
}

fn rate_header() -> Vec<String> {
    vec![
        "η_s (N·s/m)".into(),
        "γ̇ (1/s)".into(),
        "f (rad/s) ± half marker spread".into(),
        "TST f ± SD".into(),
        "D_m (W)".into(),
        "TST D_m (W)".into(),
        "θ̄ (deg)".into(),
        "a1, a2, a3 (µm)".into(),
        "max |ΔV/V|, |ΔA/A|".into(),
        "steps / wall s".into(),
    ]
}

fn row(
    eta: &str,
    r: &crate::tank_treading::RateResult,
    gd: f64,
    f_exp: f64,
    sd: f64,
) -> Vec<String> {
    vec![
        eta.to_string(),
        format!("{gd}"),
        format!("{:.3} ± {:.3}", r.frequency, 0.5 * r.frequency_spread),
        format!("{f_exp} ± {sd}"),
        format!("{:.3e}", r.membrane_power),
        format!("{:.1e}", tst_dm(gd)),
        format!("{:.2}", r.theta_mean),
        format!("{:.2}, {:.2}, {:.2}", r.axes[0], r.axes[1], r.axes[2]),
        format!("{:.1e}, {:.1e}", r.drift[0], r.drift[1]),
        format!("{} / {:.0}", r.steps, r.wall),
    ]
}

/// The calibrated report (`quick`: the fixed-point check only).
pub fn membrane_viscosity_calibrated(quick: bool) -> Result<Report, String> {
    let start = std::time::Instant::now();
    let mut report = Report::new(
        "membrane-viscosity-calibrated",
        "Membrane viscosity, calibrated: the lagged force's fixed point in a coupled run, and the red cell's η_s calibrated at 28.6 1/s on Tran-Son-Tay's frequency, validated at 42.9 and 57.1 1/s",
        quick,
    );
    report.case = json!({
        "capsule": "cases/capsule-shear.toml with fluid.reynolds = 0.1, fluid.viscous = backward-euler, coupling.scheme = ib, 500 vertices, Ca = 0.05, membrane.shear_viscosity = µa",
        "rbc": "cases/tank-treading.toml with cells.0.interior_viscosity = 10 cP (λ = 0.29) and cells.0.membrane.shear_viscosity as stated",
        "calibration_points_n_s_per_m": CALIBRATION,
    });
    report.notes.push(
        "**Calibrated** (not a literature parameter): the report membrane-viscosity runs \
         Tran-Son-Tay's own η_s = 0.96e-7 N·s/m and finds the red cell still 27 % too fast at \
         28.6 1/s. Here η_s is calibrated on the 28.6 1/s frequency alone — linear \
         interpolation between two runs whose η_s (2e-7, 3e-7 N·s/m) were chosen after that \
         report, to bracket 6.22 rad/s — and the 42.9 and 57.1 1/s frequencies are \
         predictions with it. The criteria and tolerances (TST's SD plus the 60³ grid's \
         2.3 %) are those of the other reports, set before these runs. D_m, the time-mean \
         dissipation of the membrane viscosity, is shown beside Tran-Son-Tay's Keller–Skalak \
         estimate (informational): their η_m is the viscosity that makes a membrane flowing \
         as Keller and Skalak prescribe (a fixed ellipsoid) dissipate D_m."
            .into(),
    );
    fixed_point_section(&mut report)?;
    if !quick {
        calibrated_section(&mut report)?;
    }
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}
