//! RBC optical-tweezers stretching (paper §4.3, SPEC §2) against Mills et al. 2004, Fig. 8.
//!
//! Protocol: an Evans–Fung biconcave cell (D₀ = 7.82 µm, axis z) meshed with N vertices,
//! stress-free in its own shape (rest lengths, areas, volume from the initial mesh). A total
//! force `F` is applied as `+F/n` in +x on each of the `n = round(0.05 N)` vertices with the
//! largest reference x and `−F/n` on the `n` with the smallest x. The equilibrium under these
//! dead loads is the minimum of `E(x) − Σ Fᵉˣᵗ·x`, found by L-BFGS
//! ([`cellflow_core::membrane::equilibrium::minimise`]; the same state as the paper's damped
//! dynamics, shown by `tests/membrane_equilibrium.rs` in the core), continuing from the
//! previous force's equilibrium. Diameters: axial = extent along x (the pulling direction);
//! transverse = extent along the in-plane principal axis perpendicular to x (2-D principal
//! axes of the positions projected on the y–z plane; the smaller one is the thickness and is
//! never picked up), as in tRBC-UQ.
//!
//! With the level-set/ENO bending force (paper Algorithm 1, [`cellflow_core::levelset`]),
//! which is not the gradient of an energy, the equilibrium `F_el + G_ls + Fᵉˣᵗ = 0` is found
//! by [`cellflow_core::membrane::equilibrium::minimise_with_explicit_force`] with the
//! Jülicher bending of the same modulus kept implicit as a surrogate (in the minimised
//! energy) and only the difference `G_ls − F_J` frozen per outer iteration: the two forces
//! agree in the weak sense (`tests/levelset_bending.rs`), so the frozen part is meant to be
//! small and the fixed point to contract ([`stretch_curve_with`],
//! [`StretchBending::LevelSet`]), accelerated by Anderson mixing of depth
//! `LEVEL_SET_ANDERSON`. The full report runs it at N = 5000, h = 0.12 µm, sextic
//! patches and the centred stencils ([`Stencil::Centred`], a force smooth in the positions)
//! at four of the Mills forces, next to the Jülicher curve of the same N, with the final
//! residual of each equilibrium (criterion: inside the Mills bars; the difference from
//! Jülicher's diameters is reported). Each equilibrium shape is checked for centred
//! stencils across the medial axis (refused: `LevelSetEvaluation::medial_crossing`).
//!
//! Why this set-up (measured 2026-12-17): the centred stencils need the dimple's
//! half-thickness (0.40 µm) above about three level-set cells — at h = 0.2 µm they cross
//! its medial axis and the dimple's force is off by about its own size
//! (`tests/levelset_bending.rs`), which voids the earlier runs at N = 2000, h = 0.2 µm —
//! and h should stay near the mean edge length, since Δ_Σ H differentiates the slope kinks
//! of the patch blend four times (guide §5). At N = 2000, h = 0.12 µm (edge 0.28 µm) the
//! fixed point converged at 38.4 pN only and the F = 0 shape drifted (axial extent 5.94
//! µm); at N = 5000, h = 0.12 µm (edge 0.18 µm) the relaxed Picard update converged F = 0
//! and 192.7 pN (54 and 220 evaluations) and left 38.4 and 108.9 pN at 3.9e-3 and 3.1e-4
//! pN after 300, every diameter within 0.55 % of Jülicher's; with Anderson mixing (depth
//! 5) all four converge, in 31, 50, 66 and 41 evaluations. With the adaptive stencils the fixed point
//! does not converge (0.34 pN at F = 0, 3.5 pN at 38.4 pN, N = 2000, h = 0.2 µm). What did
//! not cure the stall under load (38.4 pN, N = 2000, h = 0.2 µm): letting the halved
//! relaxation grow back (0.025 pN), a Jülicher surrogate of twice the modulus (0.010 pN).
//!
//! Reference: `validation/data/mills2004_fig8_korali_digitised.csv` (13 forces, 0–192.7 pN,
//! means and error-bar ends). Acceptance: for N ≥ 500 every simulated diameter within the
//! experimental error bars, with one physical parameter set for all N (N = 100 is reported,
//! informational).

use std::time::Instant;

use cellflow_core::levelset::{
    CurvatureParams, LevelSetBending, LevelSetBendingParams, LevelSetSurface, Stencil,
};
use cellflow_core::membrane::energy::{BendingModel, JulicherBending};
use cellflow_core::membrane::equilibrium::{
    minimise, minimise_with_explicit_force, ExplicitForceOptions, MinimiserOptions,
};
use cellflow_core::membrane::generate::{self, EvansFung};
use cellflow_core::membrane::params::{Terms, BOLTZMANN, JOULE};
use cellflow_core::membrane::{MembraneModel, MembraneParameters};
use cellflow_core::{Real, Vec3};
use serde_json::json;

use crate::report::{Plot, Report, Series, Table};

const MILLS_CSV: &str =
    include_str!("../../../validation/data/mills2004_fig8_korali_digitised.csv");

/// One row of the Mills data: force (pN) and diameters with error-bar ends (µm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MillsPoint {
    /// Total stretching force (pN).
    pub force: Real,
    /// Mean transverse diameter.
    pub transverse: Real,
    /// Mean axial diameter.
    pub axial: Real,
    /// Transverse error bar, low end.
    pub transverse_lo: Real,
    /// Transverse error bar, high end.
    pub transverse_hi: Real,
    /// Axial error bar, low end.
    pub axial_lo: Real,
    /// Axial error bar, high end.
    pub axial_hi: Real,
}

/// The 13 Mills 2004 points.
pub fn mills_data() -> Vec<MillsPoint> {
    MILLS_CSV
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("force"))
        .filter_map(|l| {
            let v: Vec<Real> = l.split(',').filter_map(|s| s.trim().parse().ok()).collect();
            (v.len() == 7).then(|| MillsPoint {
                force: v[0],
                transverse: v[1],
                axial: v[2],
                transverse_lo: v[3],
                transverse_hi: v[4],
                axial_lo: v[5],
                axial_hi: v[6],
            })
        })
        .collect()
}

impl MillsPoint {
    /// Whether `p`'s axial and transverse diameters lie within the error bars.
    pub fn contains(&self, p: &StretchPoint) -> (bool, bool) {
        (
            (self.axial_lo..=self.axial_hi).contains(&p.axial),
            (self.transverse_lo..=self.transverse_hi).contains(&p.transverse),
        )
    }

    /// The axial and transverse means with their bars, `mean [lo, hi]`, for a table.
    fn bars(&self) -> [String; 2] {
        [
            (self.axial, self.axial_lo, self.axial_hi),
            (self.transverse, self.transverse_lo, self.transverse_hi),
        ]
        .map(|(m, lo, hi)| format!("{m:.3} [{lo:.2}, {hi:.2}]"))
    }
}

/// Adds `curve` to the axial and transverse diameter plots under `label`.
fn plot_curve(axial: &mut Plot, transverse: &mut Plot, label: String, curve: &[StretchPoint]) {
    let force: Vec<Real> = curve.iter().map(|p| p.force).collect();
    axial.series.push(Series::line(
        label.clone(),
        force.clone(),
        curve.iter().map(|p| p.axial).collect(),
    ));
    transverse.series.push(Series::line(
        label,
        force,
        curve.iter().map(|p| p.transverse).collect(),
    ));
}

/// The physical parameter set used for every N (see the report notes for how it was chosen).
pub fn stretching_parameters() -> MembraneParameters {
    MembraneParameters {
        temperature: 296.0,
        shear_modulus: 4.5,
        bending_modulus: 8.0e-20 * JOULE,
        spontaneous_curvature: 0.0,
        reference_curvature: false,
        x0: 1.0 / 2.2,
        pow_exponent: 2.0,
        local_area_modulus: 3.0,
        global_area_modulus: 4359.0,
        volume_modulus: 5.81e4,
        terms: Terms::default(),
    }
}

/// Result of one force on one mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StretchPoint {
    /// Total force (pN).
    pub force: Real,
    /// Axial diameter (µm).
    pub axial: Real,
    /// Transverse diameter (µm).
    pub transverse: Real,
    /// L-BFGS iterations.
    pub iterations: usize,
    /// Final residual force (pN).
    pub residual: Real,
    /// Whether the minimiser converged.
    pub converged: bool,
    /// Level-set bending evaluations (0 with Jülicher bending).
    pub level_set_evaluations: usize,
}

/// Vertex counts at which the level-set bending is run: on coarser meshes the force is not
/// usable on the Evans–Fung cell. Measured at the reference shape (k_c = 8e-20 J, largest
/// nodal Jülicher force 0.06–0.07 pN): with the default spacing (mean edge, 0.56 / 0.40 µm
/// at N = 500 / 1000) the ENO stencils at the 0.81 µm thick dimple reach the opposite sheet
/// (largest level-set force 1.66 / 0.81 pN, at the dimple centre); with h = 0.25 µm, finer
/// than the edges, the ENO resolves the blending of the smooth patches instead (5.4 / 0.22
/// pN, at the rim); at N = 2000 (h = mean edge 0.28 µm) the largest is 0.015 pN.
pub const LEVEL_SET_MIN_VERTICES: usize = 2000;

/// The bending force of a stretching run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StretchBending {
    /// Jülicher's discrete Helfrich energy (exact gradient; plain L-BFGS).
    Julicher,
    /// The level-set/ENO force at the given level-set spacing (µm; `None`: the mean edge
    /// length); use N ≥ [`LEVEL_SET_MIN_VERTICES`].
    LevelSet {
        /// Level-set grid spacing (µm).
        spacing: Option<Real>,
        /// The level set's surface.
        surface: LevelSetSurface,
        /// The stencil rule of the reconstructions ([`Stencil::Centred`]: a force smooth in
        /// the positions).
        stencil: Stencil,
    },
}

/// Axial (along x) and transverse (in-plane, perpendicular to x) diameters of `x`.
pub fn diameters(x: &[Vec3]) -> (Real, Real) {
    let (xmin, xmax) = x
        .iter()
        .fold((Real::INFINITY, Real::NEG_INFINITY), |(a, b), p| {
            (a.min(p.x), b.max(p.x))
        });
    // 2-D principal axes of the projection on the y–z plane.
    let n = x.len() as Real;
    let (my, mz) = (
        x.iter().map(|p| p.y).sum::<Real>() / n,
        x.iter().map(|p| p.z).sum::<Real>() / n,
    );
    let (mut syy, mut szz, mut syz) = (0.0, 0.0, 0.0);
    for p in x {
        let (dy, dz) = (p.y - my, p.z - mz);
        syy += dy * dy;
        szz += dz * dz;
        syz += dy * dz;
    }
    let angle = 0.5 * (2.0 * syz).atan2(syy - szz);
    let (c, s) = (angle.cos(), angle.sin());
    let (lo, hi) = x
        .iter()
        .fold((Real::INFINITY, Real::NEG_INFINITY), |(a, b), p| {
            let t = c * p.y + s * p.z;
            (a.min(t), b.max(t))
        });
    (xmax - xmin, hi - lo)
}

/// Runs the force sweep on an N-vertex cell: returns the points, the model summary (as
/// JSON) and the wall time.
pub fn stretch_curve(
    n: usize,
    parameters: &MembraneParameters,
    forces: &[Real],
) -> Result<(Vec<StretchPoint>, serde_json::Value, Real), String> {
    stretch_curve_with(n, parameters, forces, StretchBending::Julicher)
}

/// [`stretch_curve`] with the chosen bending force.
pub fn stretch_curve_with(
    n: usize,
    parameters: &MembraneParameters,
    forces: &[Real],
    bending: StretchBending,
) -> Result<(Vec<StretchPoint>, serde_json::Value, Real), String> {
    let start = Instant::now();
    let mesh = generate::evans_fung_rbc(n, EvansFung::default()).map_err(|e| e.to_string())?;
    let model = MembraneModel::from_mesh(&mesh, parameters).map_err(|e| e.to_string())?;
    let sp = model.spring_parameters().clone();
    let summary = json!({
        "N": n,
        "n_loaded_each_side": loaded_count(n),
        "reference_area_um2": model.reference().area,
        "reference_volume_um3": model.reference().volume,
        "l0_um": sp.rest_length,
        "lmax_um": sp.max_length,
        "x0": sp.x0,
        "p_um": sp.persistence_length,
        "kp_pN_um2": sp.pow_coefficient,
        "m": sp.exponent,
        "mu0_check_uN_per_m": sp.shear_modulus(),
        "summary": model.summary().to_string(),
    });
    // Loaded vertices: the 5 % with the largest and the smallest reference x.
    let k = loaded_count(n);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| mesh.vertices()[a].x.total_cmp(&mesh.vertices()[b].x));
    let mut x = mesh.vertices().to_vec();
    let mut load = vec![Vec3::ZERO; n];
    let mut out = Vec::with_capacity(forces.len());
    let level_set = match bending {
        StretchBending::Julicher => None,
        StretchBending::LevelSet {
            spacing,
            surface,
            stencil,
        } => Some((
            LevelSetBending::new(
                &mesh,
                parameters.bending_modulus,
                parameters.spontaneous_curvature,
                &LevelSetBendingParams {
                    spacing,
                    surface,
                    curvature: CurvatureParams {
                        stencil,
                        ..CurvatureParams::default()
                    },
                    ..LevelSetBendingParams::default()
                },
            )
            .map_err(|e| e.to_string())?,
            JulicherBending::new(
                &mesh,
                parameters.bending_modulus,
                parameters.spontaneous_curvature,
            ),
        )),
    };
    // Jülicher forces subtracted from the level-set force (level-set runs only).
    let mut scratch = vec![Vec3::ZERO; if level_set.is_some() { n } else { 0 }];
    for &f in forces {
        let per = f / k as Real;
        load.iter_mut().for_each(|v| *v = Vec3::ZERO);
        for &i in &order[..k] {
            load[i] = Vec3::new(-per, 0.0, 0.0);
        }
        for &i in &order[n - k..] {
            load[i] = Vec3::new(per, 0.0, 0.0);
        }
        let opts = MinimiserOptions {
            force_tolerance: 1e-4,
            max_iterations: 200_000,
            initial_step: 1e-3,
            memory: 12,
        };
        let point = match &level_set {
            None => {
                let rep = minimise(&model, &load, &mut x, &opts).map_err(|e| e.to_string())?;
                let (axial, transverse) = diameters(&x);
                StretchPoint {
                    force: f,
                    axial,
                    transverse,
                    iterations: rep.iterations,
                    residual: rep.residual,
                    converged: rep.converged,
                    level_set_evaluations: 0,
                }
            }
            Some((ls, julicher)) => {
                // G = F_ls − F_J: the Jülicher part stays implicit in `model`.
                let explicit = |x: &[Vec3], g: &mut [Vec3]| {
                    let ev = ls.evaluate(x)?;
                    for (i, gi) in g.iter_mut().enumerate() {
                        *gi = ev.force(i);
                    }
                    scratch.iter_mut().for_each(|v| *v = Vec3::ZERO);
                    julicher.add_forces(x, &mut scratch);
                    for (gi, fj) in g.iter_mut().zip(&scratch) {
                        *gi -= *fj;
                    }
                    Ok::<(), cellflow_core::SolveError>(())
                };
                let rep = minimise_with_explicit_force(
                    &model,
                    explicit,
                    &load,
                    &mut x,
                    &ExplicitForceOptions {
                        inner: MinimiserOptions {
                            force_tolerance: 1e-5,
                            ..opts
                        },
                        force_tolerance: opts.force_tolerance,
                        max_outer: 300,
                        relaxation: 1.0,
                        anderson: LEVEL_SET_ANDERSON,
                    },
                )
                .map_err(|e| format!("N = {n}, F = {f} pN: {e}"))?;
                // The equilibrium shape must be one the stencils resolve.
                let ev = ls
                    .evaluate(&x)
                    .map_err(|e| format!("N = {n}, F = {f} pN: {e}"))?;
                if let Some(why) = ev.crossing_error(ls.spacing()) {
                    return Err(format!("N = {n}, F = {f} pN: {why}"));
                }
                let (axial, transverse) = diameters(&x);
                StretchPoint {
                    force: f,
                    axial,
                    transverse,
                    iterations: rep.inner_iterations,
                    residual: rep.residual,
                    converged: rep.converged,
                    level_set_evaluations: rep.outer + 1,
                }
            }
        };
        out.push(point);
    }
    Ok((out, summary, start.elapsed().as_secs_f64()))
}

/// Anderson depth of the level-set fixed point ([`ExplicitForceOptions::anderson`]). At
/// N = 5000, h = 0.12 µm (sextic, centred) all four equilibria of the report converge to
/// 1e-4 pN in 31, 50, 66 and 41 evaluations (166 s, one thread); the relaxed Picard update
/// converged two of them (54 and 220 evaluations) and left 38.4 and 108.9 pN at 3.9e-3 and
/// 3.1e-4 pN after 300 (678 s).
const LEVEL_SET_ANDERSON: usize = 5;

fn loaded_count(n: usize) -> usize {
    ((0.05 * n as Real).round() as usize).max(1)
}

/// The stretching validation. `quick`: N = 500 at 4 forces; otherwise N = 100, 500, 1000,
/// 2000, 5000 at all 13 Mills forces.
pub fn stretching(quick: bool) -> Report {
    let start = Instant::now();
    let mut report = Report::new(
        "stretching",
        "RBC optical-tweezers stretching vs Mills et al. 2004 (paper §4.3)",
        quick,
    );
    let mills = mills_data();
    let points: Vec<MillsPoint> = if quick {
        [0usize, 4, 8, 12]
            .iter()
            .filter_map(|&i| mills.get(i).copied())
            .collect()
    } else {
        mills.clone()
    };
    let forces: Vec<Real> = points.iter().map(|p| p.force).collect();
    let ns: Vec<usize> = if quick {
        vec![500]
    } else {
        vec![100, 500, 1000, 2000, 5000]
    };
    let params = stretching_parameters();
    let kbt = BOLTZMANN * params.temperature;
    let mut per_n = vec![];
    // The Jülicher curve at the level-set run's N, for the comparison below.
    let mut julicher_at_ls: Option<Vec<StretchPoint>> = None;
    let mut axial_plot = Plot {
        title: "Axial diameter".into(),
        x_label: "force (pN)".into(),
        y_label: "diameter (µm)".into(),
        log_x: false,
        log_y: false,
        series: vec![Series::error_bars(
            "Mills 2004",
            mills.iter().map(|p| p.force).collect(),
            mills.iter().map(|p| p.axial).collect(),
            mills.iter().map(|p| p.axial_lo).collect(),
            mills.iter().map(|p| p.axial_hi).collect(),
        )],
    };
    let mut trans_plot = Plot {
        title: "Transverse diameter".into(),
        x_label: "force (pN)".into(),
        y_label: "diameter (µm)".into(),
        log_x: false,
        log_y: false,
        series: vec![Series::error_bars(
            "Mills 2004",
            mills.iter().map(|p| p.force).collect(),
            mills.iter().map(|p| p.transverse).collect(),
            mills.iter().map(|p| p.transverse_lo).collect(),
            mills.iter().map(|p| p.transverse_hi).collect(),
        )],
    };
    for &n in &ns {
        match stretch_curve(n, &params, &forces) {
            Err(e) => {
                report.notes.push(format!("N = {n}: failed: {e}"));
                report.check_le(format!("N = {n}: run completed"), 1.0, 0.0);
            }
            Ok((curve, summary, wall)) => {
                let mut outside = 0usize;
                let mut worst: Real = 0.0;
                let mut rows = vec![];
                let mut all_converged = true;
                for (p, m) in curve.iter().zip(&points) {
                    let (ain, tin) = m.contains(p);
                    outside += usize::from(!ain) + usize::from(!tin);
                    // Deviation in units of the error-bar half width.
                    let za = (p.axial - m.axial).abs() / (0.5 * (m.axial_hi - m.axial_lo));
                    let zt = (p.transverse - m.transverse).abs()
                        / (0.5 * (m.transverse_hi - m.transverse_lo));
                    worst = worst.max(za).max(zt);
                    all_converged &= p.converged;
                    let [abar, tbar] = m.bars();
                    rows.push(vec![
                        format!("{:.1}", p.force),
                        format!("{:.3}", p.axial),
                        abar,
                        format!("{:.3}", p.transverse),
                        tbar,
                        format!("{}", if ain && tin { "yes" } else { "no" }),
                        format!("{}", p.iterations),
                        format!("{:.1e}", p.residual),
                    ]);
                }
                report.tables.push(Table {
                    title: format!("N = {n} (wall {wall:.2} s)"),
                    header: [
                        "F (pN)",
                        "axial (µm)",
                        "Mills axial [bar]",
                        "transverse (µm)",
                        "Mills transverse [bar]",
                        "inside",
                        "L-BFGS iterations",
                        "residual (pN)",
                    ]
                    .iter()
                    .map(|s| s.to_string())
                    .collect(),
                    rows,
                });
                report.metric(format!("N = {n}: wall time"), wall, "s");
                report.metric(
                    format!("N = {n}: diameters outside the Mills error bars"),
                    outside as f64,
                    "-",
                );
                report.metric(
                    format!("N = {n}: largest |sim − mean| / half error bar"),
                    worst,
                    "-",
                );
                if let Some(last) = curve.last() {
                    report.metric(
                        format!("N = {n}: axial at {:.1} pN", last.force),
                        last.axial,
                        "µm",
                    );
                    report.metric(
                        format!("N = {n}: transverse at {:.1} pN", last.force),
                        last.transverse,
                        "µm",
                    );
                }
                if n >= 500 {
                    report.check_le(
                        format!("N = {n}: diameters outside the Mills error bars"),
                        outside as f64,
                        0.0,
                    );
                    report.check_ge(
                        format!("N = {n}: every equilibrium converged (1 = yes)"),
                        f64::from(u8::from(all_converged)),
                        1.0,
                    );
                }
                if n == 1000 && !quick {
                    report.check_le("N = 1000: 13-force curve wall time (s)", wall, 60.0);
                }
                plot_curve(&mut axial_plot, &mut trans_plot, format!("N = {n}"), &curve);
                per_n.push(summary);
                if n == LEVEL_SET_RUN.vertices {
                    julicher_at_ls = Some(curve);
                }
            }
        }
    }
    if !quick {
        level_set_section(
            &mut report,
            &params,
            &mills,
            julicher_at_ls.as_deref(),
            &mut axial_plot,
            &mut trans_plot,
        );
    }
    report.plots.push(axial_plot);
    report.plots.push(trans_plot);
    report.case = json!({
        "protocol": "Evans-Fung RBC (D0 = 7.82 µm), stress-free in its own shape; +-F/n on the n = round(0.05 N) vertices with the largest/smallest x; static equilibrium by L-BFGS (residual force <= 1e-4 pN); axial = x extent, transverse = in-plane principal extent perpendicular to x",
        "forces_pN": forces,
        "N": ns,
        "physical_parameters": {
            "temperature_K": params.temperature,
            "kBT_pN_um": kbt,
            "shear_modulus_uN_per_m": params.shear_modulus,
            "bending_modulus_J": params.bending_modulus * 1e-18,
            "bending_modulus_kBT": params.bending_modulus / kbt,
            "x0": params.x0,
            "pow_exponent_m": params.pow_exponent,
            "local_area_modulus_uN_per_m": params.local_area_modulus,
            "global_area_modulus_uN_per_m": params.global_area_modulus,
            "volume_modulus_N_per_m2": params.volume_modulus,
            "bending_model": "Juelicher discrete Helfrich",
        },
        "derived_per_N": per_n,
    });
    report.notes.push(
        "One physical parameter set for every N: mu0 = 4.5 µN/m, kc = 8e-20 J (≈ 19.6 kBT at 296 K), x0 = l0/lmax = 1/2.2 \
         (Fedosov 2010), m = 2, local area kt = 3 µN/m, global area ks = 6000 kBT/(75 nm)² = 4359 µN/m and volume \
         kv = 6000 kBT/(75 nm)³ = 5.81e4 N/m² (the paper's values with its l0 = 75 nm, held fixed in physical units so they \
         do not change with N). How it was chosen (a calibration, as the paper's 'slightly adjusted' parameters): starting \
         from the literature set (mu0 = 6.3, kc = 2.4e-19 J, kt = ks = 4359), the axial diameters were inside the bars but \
         the transverse ones too large (5.28 µm vs the bar top 5.09 at 193 pN with kt = 4359). A strong local area \
         constraint makes it worse; a weak one (Fedosov's kd << ka) helps; the transverse diameter at 16-20 pN was still \
         ~1.05 half-bars high with kc = 2.4e-19 J, and lowering kc to 8e-20 J and mu0 to 4.5 µN/m brought every point \
         inside at N = 500 on a coarse manual scan (mu0 in {4.2, 4.5, 5.0, 5.3, 6.3}, kc in {0.08, 0.15, 0.24} pN·µm, \
         kt in {1, 3, 10, 30, 100, 4359} µN/m, x0 in {1/2.2, 1/3.17}); the same set was then run unchanged for every N. \
         mu0 = 4.5 µN/m is below Mills' FEM range 5.3-11.3 (their model differs: no bending, different constitutive \
         law), and the margins are thin: the largest deviation is ~0.9 of a half error bar, at the transverse diameter \
         at 19 pN and 47 pN. Spring parameters l0, lmax, p, kp per N follow from mu0 by the Fedosov relations \
         (case.derived_per_N)."
            .into(),
    );
    report.notes.push(
        "N = 100 is reported but not held to the acceptance criterion (only 5 loaded vertices per side; the coarse \
         cell is not resolved enough for the local load)."
            .into(),
    );
    report.wall_seconds = start.elapsed().as_secs_f64();
    report
}

/// The level-set run of the full report: N, level-set spacing (µm), the Mills points
/// (indices into [`mills_data`]), sextic patches and centred stencils.
struct LevelSetRun {
    vertices: usize,
    spacing: Real,
    mills_points: [usize; 4],
}

const LEVEL_SET_RUN: LevelSetRun = LevelSetRun {
    vertices: 5000,
    // The centred stencils need the dimple's half-thickness (0.40 µm) above about three
    // level-set cells (at 0.2 µm they cross its medial axis and are refused), and h near
    // the mean edge (0.18 µm here); see the module documentation.
    spacing: 0.12,
    mills_points: [0, 4, 8, 12],
};

/// Runs the level-set bending in the stretching protocol ([`LEVEL_SET_RUN`]) and adds its
/// table, criteria, notes and curves next to the Jülicher ones.
fn level_set_section(
    report: &mut Report,
    params: &MembraneParameters,
    mills: &[MillsPoint],
    julicher: Option<&[StretchPoint]>,
    axial_plot: &mut Plot,
    trans_plot: &mut Plot,
) {
    let run = &LEVEL_SET_RUN;
    let n = run.vertices;
    let points: Vec<MillsPoint> = run.mills_points.iter().map(|&i| mills[i]).collect();
    let forces: Vec<Real> = points.iter().map(|p| p.force).collect();
    let tag = format!("level-set bending, N = {n}");
    let r = stretch_curve_with(
        n,
        params,
        &forces,
        StretchBending::LevelSet {
            spacing: Some(run.spacing),
            surface: LevelSetSurface::SmoothSextic,
            stencil: Stencil::Centred,
        },
    );
    let (curve, wall) = match r {
        Err(e) => {
            report.notes.push(format!("{tag}: failed: {e}"));
            report.check_le(format!("{tag}: run completed"), 1.0, 0.0);
            return;
        }
        Ok((curve, _, wall)) => (curve, wall),
    };
    let jul = |f: Real| julicher.and_then(|c| c.iter().find(|p| p.force == f));
    let mut outside = 0usize;
    let mut worst_vs_j: Real = 0.0;
    let mut worst_residual: Real = 0.0;
    let mut converged = 0usize;
    let mut rows = vec![];
    for (p, m) in curve.iter().zip(&points) {
        let (ain, tin) = m.contains(p);
        outside += usize::from(!ain) + usize::from(!tin);
        worst_residual = worst_residual.max(p.residual);
        converged += usize::from(p.converged);
        let j = jul(p.force);
        if let Some(j) = j {
            worst_vs_j = worst_vs_j
                .max((p.axial / j.axial - 1.0).abs())
                .max((p.transverse / j.transverse - 1.0).abs());
        }
        let [abar, tbar] = m.bars();
        rows.push(vec![
            format!("{:.1}", p.force),
            format!("{:.3}", p.axial),
            j.map_or("—".into(), |j| format!("{:.3}", j.axial)),
            abar,
            format!("{:.3}", p.transverse),
            j.map_or("—".into(), |j| format!("{:.3}", j.transverse)),
            tbar,
            (if ain && tin { "yes" } else { "no" }).to_string(),
            format!("{}", p.level_set_evaluations),
            format!("{:.1e}", p.residual),
            (if p.converged { "yes" } else { "no" }).to_string(),
        ]);
    }
    report.tables.push(Table {
        title: format!(
            "Level-set bending next to Jülicher: N = {n}, level-set h = {} µm, sextic patches, \
             centred stencils (wall {wall:.0} s)",
            run.spacing
        ),
        header: [
            "F (pN)",
            "axial (µm)",
            "Jülicher axial",
            "Mills axial [bar]",
            "transverse (µm)",
            "Jülicher transverse",
            "Mills transverse [bar]",
            "inside",
            "level-set evaluations",
            "residual (pN)",
            "converged (1e-4 pN)",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        rows,
    });
    report.metric(format!("{tag}: wall time"), wall, "s");
    report.metric(
        format!("{tag}: largest final force residual"),
        worst_residual,
        "pN",
    );
    report.check_ge(
        format!("{tag}: equilibria converged to 1e-4 pN"),
        converged as f64,
        curve.len() as f64,
    );
    report.check_le(
        format!("{tag}: diameters outside the Mills error bars"),
        outside as f64,
        0.0,
    );
    if julicher.is_some() {
        // Two discretisations of one energy: reported, not held to a bound.
        report.metric(
            format!("{tag}: largest relative difference of the diameters from Jülicher's"),
            worst_vs_j,
            "-",
        );
    }
    report.notes.push(format!(
        "Level-set bending (paper Algorithm 1) in the same protocol: N = {n}, level-set spacing \
         {} µm, sextic patches, centred stencils (the adaptive ENO stencils make the force jump \
         with the positions and the static solve does not converge, see the guide §5). The \
         level-set force is not the gradient of an energy: the equilibrium is the fixed point of \
         L-BFGS solves with the Jülicher bending implicit and the frozen difference F_ls − F_J \
         updated per outer iteration by Anderson mixing of depth {LEVEL_SET_ANDERSON} (at most \
         300). {converged} of {} equilibria converged to the 1e-4 pN tolerance; the largest \
         final residual is {worst_residual:.1e} pN (the relaxed Picard update left two of \
         these four at 3.9e-3 and 3.1e-4 pN after 300, see the module documentation of \
         stretching.rs). The diameters are compared with the Jülicher curve at the same N \
         (largest relative difference {:.2} %); the criterion is the Mills bars, as for \
         Jülicher's.",
        run.spacing,
        curve.len(),
        worst_vs_j * 100.0
    ));
    plot_curve(
        axial_plot,
        trans_plot,
        format!("N = {n}, level-set bending"),
        &curve,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mills_data_has_13_points() {
        let m = mills_data();
        assert_eq!(m.len(), 13);
        assert!((m[12].force - 192.688).abs() < 1e-9);
    }

    #[test]
    fn quick_stretching_passes() {
        let r = stretching(true);
        for n in &r.notes {
            eprintln!("note: {n}");
        }
        for t in &r.tables {
            eprintln!("{}", t.title);
            for row in &t.rows {
                eprintln!("{}", row.join(" | "));
            }
        }
        assert!(r.passed(), "failures: {:?}", r.failures());
    }

    /// The full run (N = 100 … 5000, 13 forces; about a minute in release). Writes the
    /// report to `$CELLFLOW_REPORT_DIR` if set:
    /// `cargo test --release -p cellflow-validation stretching_full -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn stretching_full() {
        let r = stretching(false);
        for t in &r.tables {
            eprintln!("{}", t.title);
            for row in &t.rows {
                eprintln!("{}", row.join(" | "));
            }
        }
        for m in &r.metrics {
            eprintln!("{}: {} {}", m.name, m.value, m.unit);
        }
        if let Ok(dir) = std::env::var("CELLFLOW_REPORT_DIR") {
            let written = r.write(std::path::Path::new(&dir)).expect("report written");
            eprintln!("wrote {written:?}");
        }
        assert!(r.passed(), "failures: {:?}", r.failures());
    }

    /// The level-set bending with the adaptive (ENO) stencils in the set-up of the full
    /// report's level-set run ([`LEVEL_SET_RUN`], which uses the centred stencils): `cargo
    /// test --release -p cellflow-validation level_set_stretching -- --ignored --nocapture`.
    ///
    /// Measured earlier at N = 2000, h = 0.2 µm (one thread, forces 0 and 38.4 pN only):
    /// the outer fixed point ends at 1.29 and 0.59 pN after 300 outer iterations with the
    /// grid anchored at the bounding box (before the fixed lattice), at 0.34 and 3.53 pN on
    /// the fixed lattice. With Anderson mixing (depth 5) in this set-up (N = 5000, h = 0.12
    /// µm, one thread, 2026-12-17) the four forces had not finished after 25 min, where the
    /// centred stencils take 146 s.
    ///
    /// Asserted: a failure is the level set's, named with the vertex, and a returned curve
    /// lies inside the Mills bars; the convergence is printed, not asserted.
    #[test]
    #[ignore]
    fn level_set_stretching_with_adaptive_stencils() {
        let run = &LEVEL_SET_RUN;
        let mills = mills_data();
        let points: Vec<MillsPoint> = run.mills_points.iter().map(|&i| mills[i]).collect();
        let forces: Vec<Real> = points.iter().map(|p| p.force).collect();
        let r = stretch_curve_with(
            run.vertices,
            &stretching_parameters(),
            &forces,
            StretchBending::LevelSet {
                spacing: Some(run.spacing),
                surface: LevelSetSurface::SmoothSextic,
                stencil: Stencil::Adaptive,
            },
        );
        match r {
            Err(e) => {
                eprintln!("{e}");
                assert!(e.contains("level-set") && e.contains("vertex"), "{e}");
            }
            Ok((curve, _, wall)) => {
                eprintln!("{wall:.0} s");
                for (p, m) in curve.iter().zip(&points) {
                    eprintln!("{p:?}");
                    assert!(m.contains(p) == (true, true), "{p:?} outside {m:?}");
                }
            }
        }
    }
}
