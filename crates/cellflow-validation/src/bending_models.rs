//! The two bending models side by side: the level-set/ENO Helfrich force (paper Algorithm 1,
//! [`LevelSetBending`]) and the discrete Jülicher force ([`JulicherBending`]), on the 3,2,1
//! ellipsoid (exact force density known) and on the Evans–Fung RBC (reference from a fine
//! Jülicher mesh), versus the vertex count N and the level-set spacing h.
//!
//! # What is compared
//!
//! Both models give nodal forces `Fᵢ` (pN for `k_c` in pN·µm). The continuum force is normal,
//! `f n` with density `f = 2k_c[Δ_Σ H + 2H(H² − K)]` (`H₀ = 0`), so the normal parts
//! `sᵢ = Fᵢ·nᵢ` (n the angle-weighted mesh vertex normal) are compared:
//!
//! - *nodal*: `sᵢ/Aᵢ − f(xᵢ)` (Aᵢ the barycentric vertex area), RMS over the vertices,
//!   relative to the RMS of `f(xᵢ)` — ellipsoid only, where `f` is exact;
//! - *weak*: the Gaussian average of the nodal forces around a point `q`,
//!   `S(q) = Σⱼ wⱼ sⱼ / Σⱼ wⱼ Aⱼ` with `wⱼ = exp(−|xⱼ − q|²/2σ²)` (cut at 5σ), the force
//!   density seen by a smooth test function of width σ. Reference: on the ellipsoid the same
//!   average of the exact forces `f(xⱼ)Aⱼ` over the same mesh; on the RBC the average of the
//!   Jülicher forces of an `N_ref`-vertex mesh of the same shape (its own convergence is
//!   reported: the difference between `N_ref/2` and `N_ref`). RMS over the vertices `q`,
//!   relative to the reference's RMS;
//! - *level set − Jülicher* on the same mesh (the relative difference of nodal forces the
//!   issue asks for): `‖F_ls − F_J‖/‖F_J‖` of the whole vectors and of the normal parts,
//!   and the weak difference.
//!
//! Level-set variants: quartic and sextic patches with the paper's ENO orders 5/3, and
//! sextic patches with ENO 3/3 (third order for the distance as well: a band two cells
//! narrower, so fewer distance evaluations). Spacing h = the mean edge length, and on the
//! 1000-vertex RBC also the paper's fluid spacing 0.25 µm.
//!
//! σ = 0.12 on the ellipsoid (semi-axes 3, 2, 1; the x-tips have radius 1/3) and 0.4 µm on
//! the RBC (D₀ = 7.82 µm; the rim's meridional radius is ≈ 1.1 µm).
//!
//! Units: the ellipsoid is dimensionless with `k_c = 1`; the RBC in µm with `k_c = 1`
//! pN·µm (the densities scale with `k_c`, the relative errors do not).

use std::collections::HashMap;
use std::time::Instant;

use cellflow_core::levelset::{
    mean_edge_length, LevelSetBending, LevelSetBendingParams, LevelSetSurface,
};
use cellflow_core::membrane::energy::{BendingModel, JulicherBending};
use cellflow_core::membrane::generate::{self, EvansFung};
use cellflow_core::membrane::{geometry, TriMesh};
use cellflow_core::{Real, Vec3};
use serde_json::json;

use crate::ellipsoid_curvature::{exact_lap_mean, gauss};
use crate::report::{fitted_order, Plot, Report, Series, Table};

/// The paper's ENO orders (distance, `H`), the level set's default.
const DEFAULT_ORDERS: (usize, usize) = (5, 3);

/// The level-set variants compared: quartic and sextic patches with the default orders,
/// and sextic patches with third-order ENO for the distance too (a narrower band).
const VARIANTS: [(LevelSetSurface, (usize, usize)); 3] = [
    (LevelSetSurface::Smooth, DEFAULT_ORDERS),
    (LevelSetSurface::SmoothSextic, DEFAULT_ORDERS),
    (LevelSetSurface::SmoothSextic, (3, 3)),
];

/// Gaussian width of the weak comparison on the 3,2,1 ellipsoid.
const SIGMA_ELLIPSOID: Real = 0.12;
/// Gaussian width of the weak comparison on the RBC (µm).
const SIGMA_RBC: Real = 0.4;

/// Gaussian averages over a point set, with the points binned by the cut-off radius 5σ.
struct Smoother<'a> {
    x: &'a [Vec3],
    sigma: Real,
    bins: HashMap<[i32; 3], Vec<u32>>,
}

impl<'a> Smoother<'a> {
    fn new(x: &'a [Vec3], sigma: Real) -> Self {
        let mut bins: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
        for (i, &p) in x.iter().enumerate() {
            bins.entry(Self::bin(p, sigma)).or_default().push(i as u32);
        }
        Smoother { x, sigma, bins }
    }

    fn bin(p: Vec3, sigma: Real) -> [i32; 3] {
        let b = 5.0 * sigma;
        [
            (p.x / b).floor() as i32,
            (p.y / b).floor() as i32,
            (p.z / b).floor() as i32,
        ]
    }

    /// [`Self::density`] around every point of `at`.
    fn densities(&self, at: &[Vec3], s: &[Real], area: &[Real]) -> Vec<Real> {
        at.iter().map(|&q| self.density(q, s, area)).collect()
    }

    /// `Σⱼ wⱼ sⱼ / Σⱼ wⱼ Aⱼ` around `q`.
    fn density(&self, q: Vec3, s: &[Real], area: &[Real]) -> Real {
        let c = Self::bin(q, self.sigma);
        let cut2 = 25.0 * self.sigma * self.sigma;
        let inv = 1.0 / (2.0 * self.sigma * self.sigma);
        let (mut num, mut den) = (0.0, 0.0);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = self.bins.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                        continue;
                    };
                    for &j in list {
                        let j = j as usize;
                        let d2 = (self.x[j] - q).length_squared();
                        if d2 < cut2 {
                            let w = (-d2 * inv).exp();
                            num += w * s[j];
                            den += w * area[j];
                        }
                    }
                }
            }
        }
        num / den
    }
}

fn rms(v: impl Iterator<Item = Real>) -> Real {
    let (mut s, mut n) = (0.0, 0usize);
    for a in v {
        s += a * a;
        n += 1;
    }
    (s / n.max(1) as Real).sqrt()
}

/// Relative RMS difference `‖a − b‖/‖b‖`.
fn rel_diff(a: &[Real], b: &[Real]) -> Real {
    rms(a.iter().zip(b).map(|(x, y)| x - y)) / rms(b.iter().copied())
}

/// One bending model evaluated on one mesh.
struct Evaluated {
    label: String,
    forces: Vec<Vec3>,
    /// Normal parts `Fᵢ·nᵢ`.
    normal: Vec<Real>,
    seconds: Real,
    /// Level-set spacing, when the model is the level set.
    spacing: Option<Real>,
}

/// A mesh with its normals and areas.
struct Geometry<'a> {
    mesh: &'a TriMesh,
    normals: Vec<Vec3>,
    area: Vec<Real>,
}

impl<'a> Geometry<'a> {
    fn new(mesh: &'a TriMesh) -> Self {
        let x = mesh.vertices();
        Geometry {
            mesh,
            normals: geometry::vertex_normals(mesh, x),
            area: geometry::vertex_areas_barycentric(mesh, x),
        }
    }

    fn normal_parts(&self, f: &[Vec3]) -> Vec<Real> {
        f.iter()
            .zip(&self.normals)
            .map(|(f, n)| f.dot(*n))
            .collect()
    }

    fn julicher(&self) -> Evaluated {
        let t = Instant::now();
        let mut f = vec![Vec3::ZERO; self.mesh.vertex_count()];
        JulicherBending::new(self.mesh, 1.0, 0.0).add_forces(self.mesh.vertices(), &mut f);
        Evaluated {
            label: "Jülicher".into(),
            normal: self.normal_parts(&f),
            forces: f,
            seconds: t.elapsed().as_secs_f64(),
            spacing: None,
        }
    }

    /// The level-set force of `surface` at spacing `h` with ENO orders `orders` (for the
    /// distance and for `H`).
    fn level_set(
        &self,
        surface: LevelSetSurface,
        h: Real,
        orders: (usize, usize),
    ) -> Result<Evaluated, String> {
        let mut params = LevelSetBendingParams {
            spacing: Some(h),
            surface,
            ..LevelSetBendingParams::default()
        };
        params.curvature.order = orders.0;
        params.curvature.laplacian_order = orders.1;
        let model =
            LevelSetBending::new(self.mesh, 1.0, 0.0, &params).map_err(|e| e.to_string())?;
        let mut f = vec![Vec3::ZERO; self.mesh.vertex_count()];
        // The first evaluation fills the model's caches; the second is timed.
        model.add_forces(self.mesh.vertices(), &mut f);
        f.fill(Vec3::ZERO);
        let t = Instant::now();
        model.add_forces(self.mesh.vertices(), &mut f);
        let seconds = t.elapsed().as_secs_f64();
        let name = match surface {
            LevelSetSurface::Mesh => "flat triangles",
            LevelSetSurface::Smooth => "quartic",
            LevelSetSurface::SmoothSextic => "sextic",
        };
        let suffix = if orders == DEFAULT_ORDERS {
            String::new()
        } else {
            format!(", ENO {}/{}", orders.0, orders.1)
        };
        Ok(Evaluated {
            label: format!("level set, {name}{suffix}"),
            normal: self.normal_parts(&f),
            forces: f,
            seconds,
            spacing: Some(h),
        })
    }
}

/// One row of a comparison: model, N, h, errors.
struct Row {
    shape: &'static str,
    n: usize,
    label: String,
    spacing: Option<Real>,
    edge: Real,
    nodal: Option<Real>,
    weak: Real,
    /// `(‖F − F_J‖/‖F_J‖, normal parts, weak)` for the level set.
    vs_julicher: Option<(Real, Real, Real)>,
    seconds: Real,
}

/// The rows of one mesh: its shape, size and mean edge, the smoother of its vertices, the
/// reference weak density at its vertices and, where known, the exact nodal density.
struct MeshRows<'a> {
    shape: &'static str,
    n: usize,
    edge: Real,
    x: &'a [Vec3],
    area: &'a [Real],
    smoother: Smoother<'a>,
    weak_ref: Vec<Real>,
    exact: Option<Vec<Real>>,
}

impl MeshRows<'_> {
    /// The weak (smoothed) normal density of `e` at the vertices.
    fn weak(&self, e: &Evaluated) -> Vec<Real> {
        self.smoother.densities(self.x, &e.normal, self.area)
    }

    /// The row of `e`, whose weak density is `weak`, and for a level set the differences
    /// from Jülicher's `j` (weak density `weak_j`) on the same mesh.
    fn row(&self, e: &Evaluated, weak: &[Real], julicher: Option<(&Evaluated, &[Real])>) -> Row {
        let nodal = self.exact.as_ref().map(|exact| {
            let d: Vec<Real> = e.normal.iter().zip(self.area).map(|(s, a)| s / a).collect();
            rel_diff(&d, exact)
        });
        Row {
            shape: self.shape,
            n: self.n,
            label: e.label.clone(),
            spacing: e.spacing,
            edge: self.edge,
            nodal,
            weak: rel_diff(weak, &self.weak_ref),
            vs_julicher: julicher.map(|(j, weak_j)| versus_julicher(e, j, weak, weak_j)),
            seconds: e.seconds,
        }
    }
}

/// The relative differences of a level-set evaluation from Jülicher's on the same mesh.
fn versus_julicher(
    ls: &Evaluated,
    j: &Evaluated,
    weak_ls: &[Real],
    weak_j: &[Real],
) -> (Real, Real, Real) {
    let norm = |f: &[Vec3]| f.iter().map(|v| v.length_squared()).sum::<Real>().sqrt();
    let diff: Vec<Vec3> = ls
        .forces
        .iter()
        .zip(&j.forces)
        .map(|(a, b)| *a - *b)
        .collect();
    (
        norm(&diff) / norm(&j.forces),
        rel_diff(&ls.normal, &j.normal),
        rel_diff(weak_ls, weak_j),
    )
}

/// The 3,2,1 ellipsoid (semi-axes 3, 2, 1 along x, y, z: the 1,2,3 ellipsoid of
/// [`crate::ellipsoid_curvature`] with x and z exchanged, so that the generator's two
/// spiral poles sit at the flattest points): the exact normal density at `p`.
fn exact_density_321(p: Vec3) -> Real {
    let q = Vec3::new(p.z, p.y, p.x);
    let (_, h, lap) = exact_lap_mean(q);
    let u = (q.y / 2.0).atan2(q.x);
    let v = (q.z / 3.0).clamp(-1.0, 1.0).acos();
    let k = gauss(u, v);
    2.0 * (lap + 2.0 * h * (h * h - k))
}

fn ellipsoid_rows(ns: &[usize], rows: &mut Vec<Row>) -> Result<Real, String> {
    const SHAPE: &str = "ellipsoid 3,2,1";
    let mut off_surface: Real = 0.0;
    for &n in ns {
        let mesh = generate::ellipsoid(n, 3.0, 2.0, 1.0).map_err(|e| e.to_string())?;
        let g = Geometry::new(&mesh);
        let x = mesh.vertices();
        // The exact density at the vertices: how far they are from the exact surface is
        // returned (the largest |x²/9 + y²/4 + z² − 1|).
        for p in x {
            off_surface =
                off_surface.max((p.x * p.x / 9.0 + p.y * p.y / 4.0 + p.z * p.z - 1.0).abs());
        }
        let exact: Vec<Real> = x.iter().map(|&p| exact_density_321(p)).collect();
        let exact_forces: Vec<Real> = exact.iter().zip(&g.area).map(|(f, a)| f * a).collect();
        let smoother = Smoother::new(x, SIGMA_ELLIPSOID);
        let m = MeshRows {
            shape: SHAPE,
            n,
            edge: mean_edge_length(&mesh),
            x,
            area: &g.area,
            weak_ref: smoother.densities(x, &exact_forces, &g.area),
            smoother,
            exact: Some(exact),
        };
        let j = g.julicher();
        let weak_j = m.weak(&j);
        rows.push(m.row(&j, &weak_j, None));
        for (surface, orders) in VARIANTS {
            let e = g.level_set(surface, m.edge, orders)?;
            rows.push(m.row(&e, &m.weak(&e), Some((&j, &weak_j))));
        }
    }
    Ok(off_surface)
}

/// A reference force field: vertex positions, normal parts of the nodal forces, vertex
/// areas.
type Reference = (Vec<Vec3>, Vec<Real>, Vec<Real>);

/// The fine-mesh Jülicher reference on the RBC.
fn rbc_reference(n: usize) -> Result<Reference, String> {
    let mesh = generate::evans_fung_rbc(n, EvansFung::default()).map_err(|e| e.to_string())?;
    let g = Geometry::new(&mesh);
    let j = g.julicher();
    Ok((mesh.vertices().to_vec(), j.normal, g.area))
}

fn rbc_rows(
    ns: &[usize],
    paper_h: Option<Real>,
    reference: &Reference,
    rows: &mut Vec<Row>,
) -> Result<(), String> {
    const SHAPE: &str = "RBC";
    let (xr, sr, ar) = reference;
    let smr = Smoother::new(xr, SIGMA_RBC);
    for (k, &n) in ns.iter().enumerate() {
        let mesh = generate::evans_fung_rbc(n, EvansFung::default()).map_err(|e| e.to_string())?;
        let g = Geometry::new(&mesh);
        let x = mesh.vertices();
        let m = MeshRows {
            shape: SHAPE,
            n,
            edge: mean_edge_length(&mesh),
            x,
            area: &g.area,
            smoother: Smoother::new(x, SIGMA_RBC),
            weak_ref: smr.densities(x, sr, ar),
            exact: None,
        };
        let j = g.julicher();
        let weak_j = m.weak(&j);
        rows.push(m.row(&j, &weak_j, None));
        let mut spacings = vec![m.edge];
        if k == 0 {
            spacings.extend(paper_h);
        }
        for &h in &spacings {
            for (surface, orders) in VARIANTS {
                let e = g.level_set(surface, h, orders)?;
                rows.push(m.row(&e, &m.weak(&e), Some((&j, &weak_j))));
            }
        }
    }
    Ok(())
}

fn fmt3(v: Option<Real>) -> String {
    v.map_or("—".into(), |v| format!("{v:.3}"))
}

fn table(rows: &[Row], shape: &str, title: &str) -> Table {
    Table {
        title: title.into(),
        header: [
            "N",
            "model",
            "h",
            "mean edge",
            "nodal error",
            "weak error",
            "‖F − F_J‖/‖F_J‖",
            "normal parts vs J",
            "weak vs J",
            "ms",
        ]
        .map(String::from)
        .to_vec(),
        rows: rows
            .iter()
            .filter(|r| r.shape == shape)
            .map(|r| {
                let vj = r.vs_julicher;
                vec![
                    r.n.to_string(),
                    r.label.clone(),
                    r.spacing.map_or("—".into(), |h| format!("{h:.3}")),
                    format!("{:.3}", r.edge),
                    fmt3(r.nodal),
                    format!("{:.3}", r.weak),
                    fmt3(vj.map(|v| v.0)),
                    fmt3(vj.map(|v| v.1)),
                    fmt3(vj.map(|v| v.2)),
                    format!("{:.1}", r.seconds * 1e3),
                ]
            })
            .collect(),
    }
}

/// The rows of one model at `h` = the mean edge, in increasing N: `(edge, weak, nodal)`.
fn series(rows: &[Row], shape: &str, label: &str) -> Vec<(Real, Real, Option<Real>)> {
    rows.iter()
        .filter(|r| {
            r.shape == shape
                && r.label == label
                && r.spacing.is_none_or(|h| (h - r.edge).abs() < 1e-12)
        })
        .map(|r| (r.edge, r.weak, r.nodal))
        .collect()
}

const LABELS: [&str; 3] = ["Jülicher", "level set, quartic", "level set, sextic"];

/// The scenario. `quick`: ellipsoid N = 1000, 2000; RBC N = 1000, 2000 against a
/// 10 000-vertex reference.
pub fn bending_models(quick: bool) -> Result<Report, String> {
    let start = Instant::now();
    let mut report = Report::new(
        "bending-models",
        "Level-set and Jülicher bending forces on the 3,2,1 ellipsoid and the Evans–Fung RBC",
        quick,
    );
    let (ell_n, rbc_n, n_ref): (Vec<usize>, Vec<usize>, usize) = if quick {
        (vec![1000, 2000], vec![1000, 2000], 10000)
    } else {
        (
            vec![1000, 2000, 8000, 32000],
            vec![1000, 2000, 5000, 10000],
            40000,
        )
    };
    let paper_h = 0.25;
    let mut rows = vec![];
    let off_surface = ellipsoid_rows(&ell_n, &mut rows)?;
    report.metric(
        "ellipsoid 3,2,1: largest deviation of x²/9 + y²/4 + z² from 1 at the mesh vertices (where the exact density is taken)",
        off_surface,
        "",
    );
    let reference = rbc_reference(n_ref)?;
    // The reference's own convergence: the half-size mesh against it.
    {
        let half = rbc_reference(n_ref / 2)?;
        let smr = Smoother::new(&reference.0, SIGMA_RBC);
        let smh = Smoother::new(&half.0, SIGMA_RBC);
        let a = smh.densities(&half.0, &half.1, &half.2);
        let b = smr.densities(&half.0, &reference.1, &reference.2);
        let d = rel_diff(&a, &b);
        report.metric(
            format!(
                "RBC reference: weak difference of Jülicher N = {} from N = {n_ref}",
                n_ref / 2
            ),
            d,
            "",
        );
        report.check_le(
            format!(
                "RBC reference converged: Jülicher N = {} vs N = {n_ref}, weak",
                n_ref / 2
            ),
            d,
            0.02,
        );
    }
    rbc_rows(&rbc_n, Some(paper_h), &reference, &mut rows)?;

    report.tables.push(table(
        &rows,
        "ellipsoid 3,2,1",
        "Ellipsoid 3,2,1 (k_c = 1): errors against the exact density, level set at h = mean edge, ENO 5/3 trilinear unless stated",
    ));
    report.tables.push(table(
        &rows,
        "RBC",
        &format!(
            "Evans–Fung RBC (k_c = 1 pN·µm, lengths µm): weak errors against Jülicher at N = {n_ref}, level set ENO 5/3 trilinear unless stated"
        ),
    ));

    let mut plots = vec![];
    for (shape, title) in [
        (
            "ellipsoid 3,2,1",
            "ellipsoid 3,2,1: weak error vs mean edge",
        ),
        ("RBC", "RBC: weak error vs mean edge (µm)"),
    ] {
        let mut plot = Plot {
            title: title.into(),
            x_label: "mean edge".into(),
            y_label: "relative weak error".into(),
            log_x: true,
            log_y: true,
            series: vec![],
        };
        for label in LABELS {
            let s = series(&rows, shape, label);
            let e: Vec<Real> = s.iter().map(|r| r.0).collect();
            let w: Vec<Real> = s.iter().map(|r| r.1).collect();
            plot.series.push(Series::line(label, e, w));
        }
        plots.push(plot);
    }
    report.plots = plots;

    // Criteria: every model converges in the weak sense on both shapes; the level set
    // also pointwise on the ellipsoid; at the finest N (full run) the two models agree.
    for shape in ["ellipsoid 3,2,1", "RBC"] {
        for label in LABELS {
            let s = series(&rows, shape, label);
            let e: Vec<Real> = s.iter().map(|r| r.0).collect();
            let w: Vec<Real> = s.iter().map(|r| r.1).collect();
            report.check_ge(
                format!("{shape}, {label}: weak-error order in the edge length"),
                fitted_order(&e, &w),
                1.0,
            );
            let nodal: Vec<Real> = s.iter().filter_map(|r| r.2).collect();
            if label != "Jülicher" && nodal.len() == e.len() {
                report.check_ge(
                    format!("{shape}, {label}: nodal-error order in the edge length"),
                    fitted_order(&e, &nodal),
                    1.0,
                );
            }
        }
        if !quick {
            let finest = rows
                .iter()
                .filter(|r| r.shape == shape && r.label == "level set, sextic")
                .max_by_key(|r| r.n)
                .and_then(|r| r.vs_julicher.map(|v| (r.n, v.2)));
            if let Some((n, weak)) = finest {
                report.check_le(
                    format!("{shape}, N = {n}: level set (sextic) − Jülicher, weak"),
                    weak,
                    0.05,
                );
            }
        }
    }
    let jn: Vec<Real> = series(&rows, "ellipsoid 3,2,1", "Jülicher")
        .iter()
        .filter_map(|r| r.2)
        .collect();
    report.metric(
        "ellipsoid 3,2,1, Jülicher: nodal error at the finest N / at the coarsest",
        jn[jn.len() - 1] / jn[0],
        "",
    );
    if let Some(r) = rows
        .iter()
        .find(|r| r.shape == "RBC" && r.label == "level set, quartic" && r.spacing == Some(paper_h))
    {
        report.metric(
            format!(
                "RBC, N = {}, h = {paper_h} µm: level set (quartic) weak error",
                r.n
            ),
            r.weak,
            "",
        );
    }
    report.notes.push(format!(
        "Weak error: Gaussian average (σ = {SIGMA_ELLIPSOID} on the ellipsoid, {SIGMA_RBC} µm on the RBC) of the normal nodal forces per area around every vertex, RMS difference from the reference's average relative to its RMS. Nodal error (ellipsoid): RMS of Fᵢ·nᵢ/Aᵢ − f(xᵢ) relative to the RMS of the exact f. Level set at h = the mean edge length unless h is given; times: one evaluation after a warm-up, on {} threads.",
        rayon::current_num_threads()
    ));
    let span = |v: &[Real]| {
        v.iter()
            .fold((Real::INFINITY, Real::NEG_INFINITY), |(lo, hi), &x| {
                (lo.min(x), hi.max(x))
            })
    };
    // Level set against Jülicher at the same N (h = the mean edge): weak-error ratios.
    let ratio_span = |label: &str, coarse: bool| {
        let mut v = vec![];
        for shape in ["ellipsoid 3,2,1", "RBC"] {
            let j = series(&rows, shape, "Jülicher");
            let l = series(&rows, shape, label);
            let ns: Vec<usize> = rows
                .iter()
                .filter(|r| r.shape == shape && r.label == "Jülicher")
                .map(|r| r.n)
                .collect();
            for ((a, b), &n) in l.iter().zip(&j).zip(&ns) {
                if !coarse || n <= 2000 {
                    v.push(a.1 / b.1);
                }
            }
        }
        span(&v)
    };
    let (q, sx) = (
        ratio_span("level set, quartic", false),
        ratio_span("level set, sextic", true),
    );
    report.notes.push(format!(
        "Reading the tables: both models converge in the weak sense (orders in the criteria); at the same N the level set's weak error is {:.1}–{:.1}× Jülicher's with quartic patches and {:.1}–{:.1}× with sextic patches up to N = 2000 (the finest rows compare directly in the tables). Pointwise only the level set converges: Jülicher's nodal density grows as the mesh is refined on these irregular meshes (Measured: finest / coarsest), which is also why the nodal level set − Jülicher difference stays near 1 while the weak one falls. On the RBC the reference (Jülicher on a fine mesh) is good to about its N/2 → N difference (Measured), so weak errors below that are not resolved.",
        q.0, q.1, sx.0, sx.1
    ));
    report.notes.push(format!(
        "Level-set spacing: h should stay near the mean edge length. On the 1000-vertex RBC at h = {paper_h} µm (the paper's fluid spacing, below the 0.395 µm edge) the level-set force is off by more than its own size in the weak sense (rows at h = {paper_h}): Δ_Σ H differentiates the slope kinks of the patch blend (size O(e⁴) quartic, O(e⁶) sextic) four times, so the error grows as h falls at a fixed mesh (guide §5)."
    ));
    // ENO 3/3 against 5/3 (sextic patches, h = the mean edge): error and time ratios.
    let (mut err_ratio, mut time_ratio) = (vec![], vec![]);
    for a in rows
        .iter()
        .filter(|r| r.label == "level set, sextic, ENO 3/3")
    {
        if let Some(b) = rows.iter().find(|b| {
            b.shape == a.shape
                && b.n == a.n
                && b.spacing == a.spacing
                && b.label == "level set, sextic"
        }) {
            err_ratio.push(a.weak / b.weak);
            time_ratio.push(a.seconds / b.seconds);
        }
    }
    let (e, t) = (span(&err_ratio), span(&time_ratio));
    report.notes.push(format!(
        "ENO orders: with sextic patches, ENO 3/3 (third order for the distance too) against the paper's 5/3, over all rows: weak error × {:.2} … {:.2}, evaluation time × {:.2} … {:.2}. The narrower band saves time at a similar weak accuracy; 5/3 stays the default (it is fourth order on a smooth distance, docs/validation/ellipsoid-curvature.md).",
        e.0, e.1, t.0, t.1
    ));
    report.case = json!({
        "bending modulus k_c": 1.0,
        "ellipsoid": {"semi-axes": [3.0, 2.0, 1.0], "N": ell_n, "sigma": SIGMA_ELLIPSOID},
        "rbc": {"shape": "Evans–Fung, D0 = 7.82 um", "N": rbc_n, "reference N": n_ref,
                "sigma_um": SIGMA_RBC, "paper spacing_um (N = first)": paper_h},
        "level set": "trilinear, adaptive stencils, default band; ENO 5/3 (quartic, sextic) and 3/3 (sextic)",
        "threads": rayon::current_num_threads(),
    });
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}
