//! RBC optical-tweezers stretching (paper §4.3, SPEC §2) against Mills et al. 2004, Fig. 8.
//!
//! Protocol: an Evans–Fung biconcave cell (D₀ = 7.82 µm, axis z) meshed with N vertices,
//! stress-free in its own shape (rest lengths, areas, volume from the initial mesh) or in a
//! given rest shape (below). A total force `F` is applied as `+F/n` in +x on each of the
//! `n = round(0.05 N)` vertices with the largest reference x and `−F/n` on the `n` with the
//! smallest x. The equilibrium under these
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
//! means and error-bar ends).
//!
//! **Parameter sets** (all Jülicher bending):
//! 1. *literature* ([`literature_parameters`]: Fedosov et al. 2010's µ₀ and k_c), the cell
//!    its own stress-free shape — reported unchanged, informational;
//! 2. *calibrated*: the same moduli with the springs' and local areas' rest shape an oblate
//!    spheroid ([`RestShape::Oblate`], [`oblate_reference`]) whose aspect is the one
//!    calibrated number, fixed by a datum that is not Mills': the unloaded equilibrium's
//!    axial diameter equals the Evans–Fung D₀ ([`calibrate_rest_aspect`]). Acceptance: for
//!    N ≥ 500 every Mills diameter (13 forces × axial, transverse) inside the error bars —
//!    a prediction;
//! 3. *fitted* ([`stretching_parameters`], the earlier manual fit to these data; also the
//!    membrane of the shipped flow cases) — informational, as is the level-set run made
//!    with it.
//!
//! The full run adds a sensitivity table at N = 1000 (loading patch [`StretchLoad`], local
//! area modulus, rest aspect): what moves the transverse diameter. N = 100 is reported,
//! informational.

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

/// The literature parameter set, unchanged: Fedosov, Caswell & Karniadakis (Biophys. J. 98,
/// 2010) µ₀ = 6.3 µN/m and k_c = 2.4e-19 J with their x₀ = 1/2.2 and m = 2; the area and
/// volume moduli as in [`stretching_parameters`] (the paper's, held in physical units; a
/// weak local area term, Fedosov's k_d ≪ k_a).
pub fn literature_parameters() -> MembraneParameters {
    MembraneParameters {
        shear_modulus: 6.3,
        bending_modulus: 2.4e-19 * JOULE,
        ..stretching_parameters()
    }
}

/// The stress-free (reference) shape of the membrane's springs and local areas.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RestShape {
    /// The biconcave cell itself (stress-free as meshed).
    Own,
    /// An oblate spheroid `(A, A, c·A)` of the cell's area, each vertex moved along its ray
    /// from the centre onto it ([`oblate_reference`]); the volume and total-area targets
    /// stay the cell's, and the stretching starts from the spheroid.
    Oblate(Real),
}

/// The positions of `mesh`'s vertices on the oblate spheroid `(A, A, aspect·A)` whose area
/// equals the mesh's: each vertex `X` (about the origin, the cell's centre) is scaled to
/// `X / ((X² + Y²)/A² + Z²/C²)^½` (the Evans–Fung cell is star-shaped about its centre, so
/// the map is one to one), `A` from the area of an oblate spheroid of eccentricity
/// `e = √(1 − c²)`, `2πA²(1 + c² atanh(e)/e)`, then the whole rescaled so that the
/// polyhedron's area is the mesh's exactly.
pub fn oblate_reference(mesh: &cellflow_core::membrane::TriMesh, aspect: Real) -> Vec<Vec3> {
    let area = |a: Real| {
        let e = (1.0 - aspect * aspect).max(1e-12).sqrt();
        2.0 * std::f64::consts::PI * a * a * (1.0 + aspect * aspect * e.atanh() / e)
    };
    let own = cellflow_core::membrane::ReferenceState::from_mesh(mesh).area;
    let a = (own / area(1.0)).sqrt();
    let c = aspect * a;
    let mapped: Vec<Vec3> = mesh
        .vertices()
        .iter()
        .map(|q| *q / ((q.x * q.x + q.y * q.y) / (a * a) + q.z * q.z / (c * c)).sqrt())
        .collect();
    // The polyhedron inscribed in the spheroid has a little less area: rescale it to the
    // cell's polyhedral area, so that the rest areas sum to the global area target.
    let poly: Real = mesh
        .triangles()
        .iter()
        .map(|t| {
            let [p0, p1, p2] = t.map(|v| mapped[v as usize]);
            0.5 * (p1 - p0).cross(p2 - p0).length()
        })
        .sum();
    let k = (own / poly).sqrt();
    mapped.into_iter().map(|p| k * p).collect()
}

/// The membrane model of `mesh` with the rest shape `rest`, and the positions to start from.
fn model_with_rest(
    mesh: &cellflow_core::membrane::TriMesh,
    parameters: &MembraneParameters,
    rest: RestShape,
) -> Result<(MembraneModel, Vec<Vec3>), String> {
    match rest {
        RestShape::Own => Ok((
            MembraneModel::from_mesh(mesh, parameters).map_err(|e| e.to_string())?,
            mesh.vertices().to_vec(),
        )),
        RestShape::Oblate(aspect) => {
            let own = cellflow_core::membrane::ReferenceState::from_mesh(mesh);
            let pos = oblate_reference(mesh, aspect);
            let mut r = cellflow_core::membrane::ReferenceState::from_positions(mesh, &pos)
                .map_err(|e| e.to_string())?;
            r.volume = own.volume;
            let model = MembraneModel::new(mesh, r, parameters).map_err(|e| e.to_string())?;
            Ok((model, pos))
        }
    }
}

/// The oblate rest shape's aspect for which the unloaded equilibrium's axial diameter is
/// `diameter` (µm) on the N-vertex cell: regula falsi (Illinois) on [0.45, 0.75] (the
/// unloaded diameter falls as the aspect grows; flatter or rounder references relax slowly
/// and lie far from D₀), to 1e-3 µm in the diameter. Returns the aspect and the diameter.
pub fn calibrate_rest_aspect(
    n: usize,
    parameters: &MembraneParameters,
    diameter: Real,
) -> Result<(Real, Real), String> {
    let unloaded = |aspect: Real| -> Result<Real, String> {
        let (pts, _, _) = stretch_curve_with(
            n,
            parameters,
            &[0.0],
            StretchBending::Julicher,
            RestShape::Oblate(aspect),
        )?;
        Ok(pts[0].axial - diameter)
    };
    let (mut a, mut b) = (0.45, 0.75);
    let (mut fa, mut fb) = (unloaded(a)?, unloaded(b)?);
    if !(fa >= 0.0 && fb <= 0.0) {
        return Err(format!(
            "unloaded diameter {:.3}…{:.3} µm over aspect {a}…{b} does not bracket {diameter} µm",
            fa + diameter,
            fb + diameter
        ));
    }
    let mut side = 0;
    for _ in 0..40 {
        let c = (a * fb - b * fa) / (fb - fa);
        let fc = unloaded(c)?;
        if fc.abs() <= 1e-3 || (b - a).abs() <= 1e-6 {
            return Ok((c, fc + diameter));
        }
        if fc > 0.0 {
            a = c;
            fa = fc;
            if side == 1 {
                fb *= 0.5;
            }
            side = 1;
        } else {
            b = c;
            fb = fc;
            if side == -1 {
                fa *= 0.5;
            }
            side = -1;
        }
    }
    Err(format!(
        "rest-shape calibration did not reach {diameter} µm in 40 steps"
    ))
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
    stretch_curve_with(
        n,
        parameters,
        forces,
        StretchBending::Julicher,
        RestShape::Own,
    )
}

/// Which vertices carry the load (each end the same way, the force split equally).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StretchLoad {
    /// This fraction of the vertices with the largest (smallest) reference x (the paper's
    /// protocol with 0.05).
    Fraction(Real),
    /// The vertices within this distance (µm) of the end point `(±x_max, 0, 0)`, as the
    /// contact patch of a bead (Mills: 4.12 µm beads, about 2 µm of contact).
    Cap(Real),
}

/// [`stretch_curve`] with the chosen bending force and rest shape.
pub fn stretch_curve_with(
    n: usize,
    parameters: &MembraneParameters,
    forces: &[Real],
    bending: StretchBending,
    rest: RestShape,
) -> Result<(Vec<StretchPoint>, serde_json::Value, Real), String> {
    stretch_curve_loaded(
        n,
        parameters,
        forces,
        bending,
        rest,
        StretchLoad::Fraction(0.05),
    )
}

/// [`stretch_curve_with`] with the chosen loaded vertices.
pub fn stretch_curve_loaded(
    n: usize,
    parameters: &MembraneParameters,
    forces: &[Real],
    bending: StretchBending,
    rest: RestShape,
    loading: StretchLoad,
) -> Result<(Vec<StretchPoint>, serde_json::Value, Real), String> {
    let start = Instant::now();
    let mesh = generate::evans_fung_rbc(n, EvansFung::default()).map_err(|e| e.to_string())?;
    let (model, start_positions) = model_with_rest(&mesh, parameters, rest)?;
    let sp = model.spring_parameters().clone();
    // Loaded vertices at each end (reference positions).
    let v = mesh.vertices();
    let (minus, plus): (Vec<usize>, Vec<usize>) = match loading {
        StretchLoad::Fraction(f) => {
            let k = ((f * n as Real).round() as usize).clamp(1, n / 2);
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| v[a].x.total_cmp(&v[b].x));
            (order[..k].to_vec(), order[n - k..].to_vec())
        }
        StretchLoad::Cap(r) => {
            let hi = v.iter().map(|p| p.x).fold(Real::NEG_INFINITY, Real::max);
            let lo = v.iter().map(|p| p.x).fold(Real::INFINITY, Real::min);
            let near = |e: Vec3| {
                (0..n)
                    .filter(|&i| (v[i] - e).length() < r)
                    .collect::<Vec<_>>()
            };
            (near(Vec3::new(lo, 0.0, 0.0)), near(Vec3::new(hi, 0.0, 0.0)))
        }
    };
    if minus.is_empty() || plus.is_empty() {
        return Err(format!("N = {n}: {loading:?} loads no vertex"));
    }
    let summary = json!({
        "N": n,
        "n_loaded_each_side": [minus.len(), plus.len()],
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
    let mut x = start_positions;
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
        load.iter_mut().for_each(|v| *v = Vec3::ZERO);
        for &i in &minus {
            load[i] = Vec3::new(-f / minus.len() as Real, 0.0, 0.0);
        }
        for &i in &plus {
            load[i] = Vec3::new(f / plus.len() as Real, 0.0, 0.0);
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

/// Evans & Fung's (1972) mean cell diameter D₀ (µm), the shape the cell is meshed in: the
/// target of the rest-shape calibration (independent of Mills' data).
pub const EVANS_FUNG_DIAMETER: Real = 7.82;

/// What in this validation was chosen or changed after its results were seen (in every
/// report, quick or full).
const NOTE_AFTER_RESULTS: &str =
    "Chosen after results were seen: the calibrated model's form, an oblate rest shape, was \
         chosen after scratch runs (N = 1000, the literature moduli) had put every transverse \
         diameter inside the bars for rest aspects 0.55 and 0.6 and left some outside for 0.5, \
         0.8 and 0.95; the calibration target (the unloaded axial diameter equal to D₀) was \
         picked next and gave 0.577, inside that range. The aspect is therefore calibrated on D₀, \
         but choosing the rest shape as the thing to calibrate was informed by Mills' data. The \
         loading variants, the local-area moduli of the sensitivity table and the calibration \
         bracket (0.45–0.75, narrowed from 0.3–0.95 because flat or round references relax \
         slowly) were also set after first runs. Mills' bars, the criteria, are unchanged.";

/// Why the literature set's rows inform rather than decide.
const LITERATURE_WHY: &str = "the literature moduli with the biconcave cell as its own \
     stress-free shape, shown unchanged as the stretching issue asks; the verdict is the \
     calibrated rest shape's prediction";
/// Why the fitted set's rows inform rather than decide.
const FITTED_WHY: &str = "the earlier parameter set was chosen by a manual scan to put N = 500 \
     inside these bars: a fit, not a prediction";

/// Runs parameter sets over meshes and reports them against the Mills points.
struct Section<'a> {
    points: &'a [MillsPoint],
    forces: &'a [Real],
    axial_plot: &'a mut Plot,
    trans_plot: &'a mut Plot,
}

impl Section<'_> {
    /// One parameter set's curve on each N of `ns`: a table, metrics and, for N ≥ 500, the
    /// criteria (every diameter inside the Mills bars; every equilibrium converged),
    /// informational with `why`. Returns (N, curve, wall seconds, model summary) per N run.
    fn run(
        &mut self,
        report: &mut Report,
        label: &str,
        ns: &[usize],
        params: &MembraneParameters,
        rest: RestShape,
        why: Option<&str>,
    ) -> Vec<(usize, Vec<StretchPoint>, Real, serde_json::Value)> {
        let mut out = Vec::new();
        for &n in ns {
            match stretch_curve_with(n, params, self.forces, StretchBending::Julicher, rest) {
                Err(e) => {
                    report.notes.push(format!("{label}, N = {n}: failed: {e}"));
                    report.check_le(format!("{label}, N = {n}: run completed"), 1.0, 0.0);
                }
                Ok((curve, summary, wall)) => {
                    let mut outside = 0usize;
                    let mut worst: Real = 0.0;
                    let mut rows = vec![];
                    let mut all_converged = true;
                    for (p, m) in curve.iter().zip(self.points) {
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
                            (if ain && tin { "yes" } else { "no" }).to_string(),
                            format!("{}", p.iterations),
                            format!("{:.1e}", p.residual),
                        ]);
                    }
                    report.tables.push(Table {
                        title: format!("{label}, N = {n} (wall {wall:.2} s)"),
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
                    report.metric(format!("{label}, N = {n}: wall time"), wall, "s");
                    report.metric(
                        format!("{label}, N = {n}: largest |sim − mean| / half error bar"),
                        worst,
                        "-",
                    );
                    if n >= 500 {
                        report.check_le(
                            format!("{label}, N = {n}: diameters outside the Mills error bars"),
                            outside as f64,
                            0.0,
                        );
                        if let Some(w) = why {
                            report.last_informational(w);
                        }
                        report.check_ge(
                            format!("{label}, N = {n}: every equilibrium converged (1 = yes)"),
                            f64::from(u8::from(all_converged)),
                            1.0,
                        );
                    } else {
                        report.metric(
                            format!("{label}, N = {n}: diameters outside the Mills error bars"),
                            outside as f64,
                            "-",
                        );
                    }
                    plot_curve(
                        self.axial_plot,
                        self.trans_plot,
                        format!("{label}, N = {n}"),
                        &curve,
                    );
                    out.push((n, curve, wall, summary));
                }
            }
        }
        out
    }
}

/// What moves the transverse diameter (full run, informative): with the literature moduli at
/// N = 1000, the local area modulus and the rest shape's aspect, one at a time: diameters
/// outside the bars and the transverse diameter at 38.4 pN.
fn sensitivity_table(
    report: &mut Report,
    literature: &MembraneParameters,
    mills: &[MillsPoint],
    calibrated: Real,
) {
    let forces: Vec<Real> = mills.iter().map(|m| m.force).collect();
    let mut rows = Vec::new();
    let frac = StretchLoad::Fraction(0.05);
    let mut variants: Vec<(String, MembraneParameters, RestShape, StretchLoad)> = vec![(
        "biconcave rest shape, k_t = 3 µN/m (the literature row)".into(),
        literature.clone(),
        RestShape::Own,
        frac,
    )];
    for (name, load) in [
        ("2 % of the vertices", StretchLoad::Fraction(0.02)),
        ("10 % of the vertices", StretchLoad::Fraction(0.10)),
        (
            "the vertices within 1 µm of the end (2 µm bead contact)",
            StretchLoad::Cap(1.0),
        ),
        (
            "the vertices within 1.5 µm of the end",
            StretchLoad::Cap(1.5),
        ),
    ] {
        variants.push((
            format!("biconcave rest shape, loaded on {name}"),
            literature.clone(),
            RestShape::Own,
            load,
        ));
    }
    for kt in [30.0, 300.0] {
        variants.push((
            format!("biconcave rest shape, k_t = {kt} µN/m"),
            MembraneParameters {
                local_area_modulus: kt,
                ..literature.clone()
            },
            RestShape::Own,
            frac,
        ));
    }
    for c in [0.5, calibrated, 0.6, 0.8, 0.95] {
        variants.push((
            format!(
                "oblate rest shape c/A = {c:.3}{}",
                if c == calibrated { " (calibrated)" } else { "" }
            ),
            literature.clone(),
            RestShape::Oblate(c),
            frac,
        ));
    }
    for (name, p, rest, load) in variants {
        match stretch_curve_loaded(1000, &p, &forces, StretchBending::Julicher, rest, load) {
            Err(e) => rows.push(vec![
                name,
                format!("failed: {e}"),
                String::new(),
                String::new(),
            ]),
            Ok((curve, _, _)) => {
                let (mut a_out, mut t_out) = (0, 0);
                for (q, m) in curve.iter().zip(mills) {
                    let (ain, tin) = m.contains(q);
                    a_out += usize::from(!ain);
                    t_out += usize::from(!tin);
                }
                let at = |f: Real| {
                    curve
                        .iter()
                        .find(|q| (q.force - f).abs() < 0.5)
                        .map_or("—".into(), |q| {
                            format!("{:.3} / {:.3}", q.axial, q.transverse)
                        })
                };
                rows.push(vec![name, format!("{a_out} / {t_out}"), at(0.0), at(38.4)]);
            }
        }
    }
    report.tables.push(Table {
        title:
            "What moves the transverse diameter: literature moduli, N = 1000, one change at a time"
                .into(),
        header: [
            "variant",
            "outside the bars (axial / transverse, of 13 each)",
            "unloaded axial / transverse (µm)",
            "at 38.4 pN (µm)",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    });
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
    let params = stretching_parameters();
    let kbt = BOLTZMANN * params.temperature;
    let mut per_n = vec![];
    let mut rest_aspect: Option<Real> = None;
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
    let literature = literature_parameters();
    // 1. The literature set, unchanged (biconcave stress-free shape): reported.
    let lit_ns: Vec<usize> = if quick {
        vec![500]
    } else {
        vec![500, 1000, 2000]
    };
    let mut sec = Section {
        points: &points,
        forces: &forces,
        axial_plot: &mut axial_plot,
        trans_plot: &mut trans_plot,
    };
    sec.run(
        &mut report,
        "literature set",
        &lit_ns,
        &literature,
        RestShape::Own,
        Some(LITERATURE_WHY),
    );
    // 2. The literature set with the rest shape calibrated on the unloaded diameter.
    let n_cal = if quick { 500 } else { 1000 };
    match calibrate_rest_aspect(n_cal, &literature, EVANS_FUNG_DIAMETER) {
        Err(e) => {
            report
                .notes
                .push(format!("rest-shape calibration failed: {e}"));
            report.check_le("rest-shape calibration completed", 1.0, 0.0);
        }
        Ok((aspect, d0)) => {
            report.metric(
                format!("calibrated rest shape: oblate aspect c/A (at N = {n_cal})"),
                aspect,
                "-",
            );
            report.metric("calibrated rest shape: unloaded axial diameter", d0, "µm");
            rest_aspect = Some(aspect);
            let cal_ns: Vec<usize> = if quick {
                vec![500]
            } else {
                vec![500, 1000, 2000, 5000]
            };
            let curves = sec.run(
                &mut report,
                "calibrated rest shape",
                &cal_ns,
                &literature,
                RestShape::Oblate(aspect),
                None,
            );
            for (n, _, wall, summary) in &curves {
                if *n == 1000 && !quick {
                    report.check_le(
                        "calibrated rest shape, N = 1000: 13-force curve wall time (s)",
                        *wall,
                        60.0,
                    );
                }
                per_n.push(summary.clone());
            }
            if !quick {
                sensitivity_table(&mut report, &literature, &mills, aspect);
            }
        }
    }
    // 3. The earlier set, fitted to these data: reported, not a prediction.
    let fit_ns: Vec<usize> = if quick {
        vec![500]
    } else {
        vec![100, 500, 1000, 2000, 5000]
    };
    for (n, curve, _, _) in sec.run(
        &mut report,
        "fitted set",
        &fit_ns,
        &params,
        RestShape::Own,
        Some(FITTED_WHY),
    ) {
        if n == LEVEL_SET_RUN.vertices {
            julicher_at_ls = Some(curve);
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
    let set = |p: &MembraneParameters| {
        json!({
            "shear_modulus_uN_per_m": p.shear_modulus,
            "bending_modulus_J": p.bending_modulus * 1e-18,
            "bending_modulus_kBT": p.bending_modulus / kbt,
            "x0": p.x0,
            "pow_exponent_m": p.pow_exponent,
            "local_area_modulus_uN_per_m": p.local_area_modulus,
            "global_area_modulus_uN_per_m": p.global_area_modulus,
            "volume_modulus_N_per_m2": p.volume_modulus,
        })
    };
    report.case = json!({
        "protocol": "Evans-Fung RBC (D0 = 7.82 µm); +-F/n on the n = round(0.05 N) vertices with the largest/smallest x; static equilibrium by L-BFGS (residual force <= 1e-4 pN); axial = x extent, transverse = in-plane principal extent perpendicular to x",
        "forces_pN": forces,
        "temperature_K": params.temperature,
        "kBT_pN_um": kbt,
        "bending_model": "Juelicher discrete Helfrich",
        "literature_set": set(&literature),
        "calibrated": {
            "parameters": "the literature set",
            "rest_shape": "oblate spheroid of the cell's area, aspect c/A calibrated so that the unloaded cell's axial diameter is the Evans-Fung D0",
            "rest_aspect": rest_aspect,
            "calibration_target_um": EVANS_FUNG_DIAMETER,
        },
        "fitted_set": set(&params),
        "derived_per_N": per_n,
    });
    report.notes.push(format!(
        "Three parameter sets, all with Jülicher bending. (1) The literature set, unchanged \
         (Fedosov et al. 2010: µ₀ = 6.3 µN/m, k_c = 2.4e-19 J, x₀ = 1/2.2, m = 2; the paper's \
         global area and volume moduli; local area k_t = 3 µN/m, Fedosov's weak k_d), with the \
         biconcave cell as its own stress-free shape: informational. (2) Calibrated: the same \
         moduli, with the springs' and local areas' rest shape an oblate spheroid of the cell's \
         area whose aspect c/A = {} is the one calibration, made on one number that is not \
         Mills' data (the unloaded cell's axial diameter equals the Evans–Fung D₀ = {} µm, at \
         N = {}); every Mills diameter (13 forces, axial and transverse, N = 500–5000) is then a \
         prediction and counts. (3) The earlier set (µ₀ = 4.5 µN/m, k_c = 8e-20 J), chosen by a \
         manual scan to put N = 500 inside the bars: informational. Why the literature set \
         fails (the stretching issue's question, measured in the sensitivity table): the \
         transverse diameter at 16–109 pN is too large by up to 0.4 µm; the loading patch \
         (2, 5 or 10 % of the vertices, or the vertices within 1 or 1.5 µm of the end, as a 2 µm \
         bead contact) moves it little while it moves the axial one by up to a micrometre; a stiffer local area term makes it \
         worse (k_t = 30, 300 µN/m); the rest shape moves it most: a biconcave stress-free \
         network resists the in-plane contraction that an oblate reference, pre-stressed into \
         the biconcave shape, releases. The reference shape of the spectrin network is itself \
         a modelling choice (a spheroidal one was argued by Lim, Wortis & Mukhopadhyay, PNAS \
         99, 2002); it is calibrated here on D₀, not taken from a source.",
        rest_aspect.map_or("(not calibrated)".into(), |a| format!("{a:.3}")),
        EVANS_FUNG_DIAMETER,
        if quick { 500 } else { 1000 }
    ));
    report.notes.push(NOTE_AFTER_RESULTS.into());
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
        RestShape::Own,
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
    report.last_informational(
        "run with the fitted set (the level-set run compares two bending discretisations of \
         one energy; its parameters are the fit, so Mills' bars are no test of it)",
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
         (largest relative difference {:.2} %); with the fitted set, the Mills bars inform.",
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

    /// The oblate rest shape keeps the mesh's area and topology and lies on one spheroid of
    /// the asked aspect (every vertex has `(x² + y²)/A² + z²/C² = 1` for one A, `C = c A`).
    #[test]
    fn oblate_reference_keeps_the_area_on_a_spheroid_of_the_aspect() {
        let mesh = generate::evans_fung_rbc(500, EvansFung::default()).unwrap();
        let own = cellflow_core::membrane::ReferenceState::from_mesh(&mesh);
        let c = 0.58;
        let pos = oblate_reference(&mesh, c);
        let r = cellflow_core::membrane::ReferenceState::from_positions(&mesh, &pos).unwrap();
        assert!(
            (r.area / own.area - 1.0).abs() < 1e-12,
            "{} vs {}",
            r.area,
            own.area
        );
        // Each vertex's equatorial radius A = ((x² + y²) + z²/c²)^½ is the same.
        let radius: Vec<Real> = pos
            .iter()
            .map(|p| (p.x * p.x + p.y * p.y + p.z * p.z / (c * c)).sqrt())
            .collect();
        let (lo, hi) = radius
            .iter()
            .fold((Real::INFINITY, 0.0), |(l, h): (Real, Real), r| {
                (l.min(*r), h.max(*r))
            });
        assert!(hi / lo - 1.0 < 1e-12, "equatorial radius {lo} … {hi}");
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
        // The rest-shape calibration reached the Evans–Fung diameter.
        let d0 = r
            .metrics
            .iter()
            .find(|m| m.name == "calibrated rest shape: unloaded axial diameter")
            .map(|m| m.value);
        assert!(
            d0.is_some_and(|d| (d - EVANS_FUNG_DIAMETER).abs() <= 1e-3),
            "unloaded diameter {d0:?}"
        );
    }

    /// The full run (three parameter sets, N = 100 … 5000, 13 forces; about half an hour in
    /// release, most of it the calibrated N = 5000 cell relaxing from its spheroid). Writes the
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
            RestShape::Own,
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
