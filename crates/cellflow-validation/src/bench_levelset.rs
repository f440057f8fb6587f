//! Level-set bending benchmark: wall time of one evaluation of the level-set/ENO Helfrich
//! forces ([`LevelSetBending`], default ENO 5/3, trilinear, smooth-patch surface) for an
//! Evans–Fung RBC with N = 1000 vertices at h = 0.25 µm and N = 5000 at h = 0.1 µm, on the
//! current rayon pool, with the band size. Each case is evaluated once to warm up, then
//! repeated until 1 s (and at least 3 evaluations) have passed; the mean is reported.

use std::time::Instant;

use cellflow_core::levelset::{LevelSetBending, LevelSetBendingParams};
use cellflow_core::membrane::energy::BendingModel;
use cellflow_core::membrane::generate::{self, EvansFung};
use cellflow_core::Vec3;

use crate::report::Table;

/// Runs the benchmark: `(N, h, band nodes, ms per evaluation, threads)`.
pub fn bench_levelset() -> Table {
    let threads = rayon::current_num_threads();
    let mut rows = vec![];
    for (n, h) in [(1000usize, 0.25), (5000, 0.1)] {
        let row = (|| -> Result<Vec<String>, String> {
            let mesh =
                generate::evans_fung_rbc(n, EvansFung::default()).map_err(|e| e.to_string())?;
            let params = LevelSetBendingParams {
                spacing: Some(h),
                ..LevelSetBendingParams::default()
            };
            let model =
                LevelSetBending::new(&mesh, 0.24, 0.0, &params).map_err(|e| e.to_string())?;
            let x = mesh.vertices();
            let band = model.evaluate(x).map_err(|e| e.to_string())?.band_nodes;
            let mut f = vec![Vec3::ZERO; n];
            model.add_forces(x, &mut f);
            let start = Instant::now();
            let mut reps = 0usize;
            while reps < 3 || start.elapsed().as_secs_f64() < 1.0 {
                model.add_forces(std::hint::black_box(x), &mut f);
                reps += 1;
            }
            let t = start.elapsed().as_secs_f64() / reps as f64;
            Ok(vec![
                n.to_string(),
                format!("{h}"),
                band.to_string(),
                format!("{:.1}", t * 1e3),
                threads.to_string(),
            ])
        })();
        rows.push(row.unwrap_or_else(|e| vec![n.to_string(), format!("{h}"), e]));
    }
    Table {
        title: "Level-set bending forces (ENO 5/3, trilinear, smooth patches)".into(),
        header: ["N", "h (µm)", "band nodes", "ms / evaluation", "threads"]
            .map(String::from)
            .to_vec(),
        rows,
    }
}
