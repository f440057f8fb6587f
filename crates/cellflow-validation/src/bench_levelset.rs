//! Level-set bending benchmark: wall time of one evaluation of the level-set/ENO Helfrich
//! forces ([`LevelSetBending`], default ENO 5/3 unless stated, trilinear, default band) for Evans–Fung
//! RBC meshes, on the current rayon pool: the cost versus the spacing `h` and the vertex
//! count `N` with the default quartic-patch surface ([`CASES`]), with the sextic patches
//! ([`SEXTIC_CASES`]), with centred stencils instead of the adaptive ENO ones
//! ([`CENTRED_CASES`]), with ENO 3/3 instead of 5/3 ([`ENO33_CASES`]), and with the
//! distance to the flat triangles ([`MESH_CASES`]).
//!
//! Each case is evaluated once to warm up (the model keeps its caches between
//! evaluations), then repeated until `min_seconds` have passed and at least `min_reps`
//! evaluations were timed; the best and the median time are reported (on a shared machine
//! the best is the number to compare), with the band nodes at which the distance was
//! evaluated and the nodes of the level-set box.

use std::time::Instant;

use cellflow_core::levelset::{LevelSetBending, LevelSetBendingParams, LevelSetSurface, Stencil};
use cellflow_core::membrane::energy::BendingModel;
use cellflow_core::membrane::generate::{self, EvansFung};
use cellflow_core::{Real, Vec3};

use crate::report::Table;

/// `(N, h in µm)` of [`bench_levelset`]: N = 1000 at h = 0.5, 0.395 (its mean edge, the
/// default spacing), 0.25, 0.125; N = 500, 2000, 5000 at h = 0.25; N = 5000 at h = 0.1.
pub const CASES: [(usize, Real); 8] = [
    (1000, 0.5),
    (1000, 0.395),
    (1000, 0.25),
    (1000, 0.125),
    (500, 0.25),
    (2000, 0.25),
    (5000, 0.25),
    (5000, 0.1),
];

/// `(N, h in µm)` run with the sextic patches ([`LevelSetSurface::SmoothSextic`]).
pub const SEXTIC_CASES: [(usize, Real); 3] = [(1000, 0.25), (5000, 0.25), (5000, 0.1)];

/// `(N, h in µm)` run with centred stencils ([`Stencil::Centred`]), quartic patches. At
/// h = 0.25 µm they cross the medial axis of the RBC's dimple (half-thickness 0.40 µm,
/// 1.6 cells) and the case is refused, as a simulation would refuse it; from h ≈ 0.12 µm
/// (3.4 cells) they are valid.
pub const CENTRED_CASES: [(usize, Real); 4] =
    [(1000, 0.25), (1000, 0.12), (2000, 0.12), (5000, 0.1)];

/// `(N, h in µm)` run with ENO 3/3 (third order for the distance too: a band two cells
/// narrower), quartic patches: N = 1000 at the paper's h = 0.25 µm and at its mean edge.
pub const ENO33_CASES: [(usize, Real); 2] = [(1000, 0.25), (1000, 0.395)];

/// `(N, h in µm)` run with the distance to the flat triangles ([`LevelSetSurface::Mesh`],
/// the paper's construction, ENO 5/3): the cheapest distance, so the row bounds what the
/// ENO part alone costs (its forces do not converge, see [`LevelSetSurface::Mesh`]).
pub const MESH_CASES: [(usize, Real); 1] = [(1000, 0.25)];

/// One benchmark case: N, h (µm), surface, stencils, ENO orders (distance, `H`).
pub type LevelSetCase = (usize, Real, LevelSetSurface, Stencil, (usize, usize));

/// Runs [`CASES`] (quartic patches), [`SEXTIC_CASES`], [`CENTRED_CASES`], [`ENO33_CASES`]
/// and [`MESH_CASES`], each for at least 1 s and 5 evaluations.
pub fn bench_levelset() -> Table {
    let paper = (5, 3);
    let mut cases: Vec<LevelSetCase> = CASES
        .iter()
        .map(|&(n, h)| (n, h, LevelSetSurface::Smooth, Stencil::Adaptive, paper))
        .collect();
    cases.extend(SEXTIC_CASES.iter().map(|&(n, h)| {
        (
            n,
            h,
            LevelSetSurface::SmoothSextic,
            Stencil::Adaptive,
            paper,
        )
    }));
    cases.extend(
        CENTRED_CASES
            .iter()
            .map(|&(n, h)| (n, h, LevelSetSurface::Smooth, Stencil::Centred, paper)),
    );
    cases.extend(
        ENO33_CASES
            .iter()
            .map(|&(n, h)| (n, h, LevelSetSurface::Smooth, Stencil::Adaptive, (3, 3))),
    );
    cases.extend(
        MESH_CASES
            .iter()
            .map(|&(n, h)| (n, h, LevelSetSurface::Mesh, Stencil::Adaptive, paper)),
    );
    bench_levelset_cases(&cases, 1.0, 5)
}

/// Runs the cases: per case `surface, stencils, ENO orders, N, h (µm), band nodes
/// evaluated, box nodes, best ms, median ms, evaluations, threads`; a case that cannot be
/// built reports its error.
pub fn bench_levelset_cases(cases: &[LevelSetCase], min_seconds: f64, min_reps: usize) -> Table {
    let threads = rayon::current_num_threads();
    let mut rows = vec![];
    for &(n, h, surface, stencil, orders) in cases {
        let name = match surface {
            LevelSetSurface::Mesh => "flat triangles",
            LevelSetSurface::Smooth => "quartic patches",
            LevelSetSurface::SmoothSextic => "sextic patches",
        };
        let row = (|| -> Result<Vec<String>, String> {
            let mesh =
                generate::evans_fung_rbc(n, EvansFung::default()).map_err(|e| e.to_string())?;
            let mut params = LevelSetBendingParams {
                spacing: Some(h),
                surface,
                ..LevelSetBendingParams::default()
            };
            params.curvature.stencil = stencil;
            params.curvature.order = orders.0;
            params.curvature.laplacian_order = orders.1;
            let model =
                LevelSetBending::new(&mesh, 0.24, 0.0, &params).map_err(|e| e.to_string())?;
            let x = mesh.vertices();
            let e = model.evaluate(x).map_err(|e| e.to_string())?;
            if e.medial_crossing.is_some() {
                return Err("refused: the centred stencils cross the dimple's medial axis".into());
            }
            let mut f = vec![Vec3::ZERO; n];
            model.add_forces(x, &mut f);
            let start = Instant::now();
            let mut times = vec![];
            while times.len() < min_reps || start.elapsed().as_secs_f64() < min_seconds {
                let t = Instant::now();
                model.add_forces(std::hint::black_box(x), &mut f);
                times.push(t.elapsed().as_secs_f64());
            }
            times.sort_by(f64::total_cmp);
            let median = times[times.len() / 2];
            Ok(vec![
                name.to_string(),
                stencil_name(stencil).to_string(),
                format!("{}/{}", orders.0, orders.1),
                n.to_string(),
                format!("{h}"),
                e.band_nodes.to_string(),
                e.box_nodes.to_string(),
                format!("{:.1}", times[0] * 1e3),
                format!("{:.1}", median * 1e3),
                times.len().to_string(),
                threads.to_string(),
            ])
        })();
        rows.push(row.unwrap_or_else(|e| {
            vec![
                name.to_string(),
                stencil_name(stencil).to_string(),
                format!("{}/{}", orders.0, orders.1),
                n.to_string(),
                format!("{h}"),
                e,
            ]
        }));
    }
    Table {
        title: "Level-set bending forces (trilinear)".into(),
        header: [
            "surface",
            "stencils",
            "ENO orders",
            "N",
            "h (µm)",
            "band nodes evaluated",
            "box nodes",
            "best ms",
            "median ms",
            "evaluations",
            "threads",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    }
}

/// The case-file name of a stencil rule.
fn stencil_name(stencil: Stencil) -> &'static str {
    match stencil {
        Stencil::Adaptive => "eno",
        Stencil::Centred => "centred",
    }
}
