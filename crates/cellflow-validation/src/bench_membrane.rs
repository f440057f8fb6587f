//! Membrane force benchmark: time per evaluation of every term's nodal forces and of the
//! total, for an Evans–Fung RBC with N = 1000, 5000, 20 000, 50 000 vertices, on one thread
//! (a dedicated 1-thread rayon pool) and on the current rayon pool.
//!
//! Each measurement runs batches of evaluations (each batch ≥ 2 ms and ≥ 2 evaluations)
//! until at least 0.3 s have passed and reports the **minimum** over the batches of the wall
//! time per evaluation (best-of-batches: robust against interruptions by other processes on
//! a shared machine; on a loaded machine the numbers can still be too high — record the
//! load with them), and the throughput in vertices per second. The state is the reference mesh stretched by 2 % / 1 % / −1 %
//! along x / z / y, so that every term is active. A term row times that term alone
//! ([`MembraneModel::add_term_forces`]); `total` is all forces through the fused kernel
//! ([`cellflow_core::membrane::forces`]). On the 1-thread pool the kernel runs serially; on
//! the current pool it runs rayon-parallel from
//! [`MembraneModel::parallel_min_vertices`] vertices on (bitwise-identical forces). On a
//! CPU with AVX2 the kernel takes its AVX2 instance; the row `total, without AVX2` times
//! the portable instance ([`MembraneModel::with_wide_vectors`]`(false)`, same results).

use std::time::Instant;

use cellflow_core::membrane::generate::{self, EvansFung};
use cellflow_core::membrane::model::Term;
use cellflow_core::membrane::{MembraneModel, MembraneParameters};
use cellflow_core::Vec3;

use crate::report::Table;

fn time_per_eval(mut f: impl FnMut()) -> f64 {
    f(); // warm-up
    let start = Instant::now();
    let mut batches = vec![];
    while batches.len() < 5 || start.elapsed().as_secs_f64() < 0.3 {
        let t0 = Instant::now();
        let mut reps = 0usize;
        while reps < 2 || t0.elapsed().as_secs_f64() < 0.002 {
            f();
            reps += 1;
        }
        batches.push(t0.elapsed().as_secs_f64() / reps as f64);
    }
    batches.into_iter().fold(f64::INFINITY, f64::min)
}

/// Runs the benchmark and returns the table (N, term, time per evaluation on 1 thread and on
/// the current pool, vertices per second).
pub fn bench_membrane() -> Table {
    let sizes = [1000usize, 5000, 20_000, 50_000];
    let threads = rayon::current_num_threads();
    let single = rayon::ThreadPoolBuilder::new().num_threads(1).build().ok();
    let mut rows = vec![];
    for &n in &sizes {
        let Ok(mesh) = generate::evans_fung_rbc(n, EvansFung::default()) else {
            rows.push(vec![n.to_string(), "mesh generation failed".into()]);
            continue;
        };
        let Ok(model) = MembraneModel::from_mesh(&mesh, &MembraneParameters::default()) else {
            rows.push(vec![n.to_string(), "model construction failed".into()]);
            continue;
        };
        let x: Vec<Vec3> = mesh
            .vertices()
            .iter()
            .map(|p| *p * Vec3::new(1.02, 0.99, 1.01))
            .collect();
        let mut f = vec![Vec3::ZERO; n];
        let mut measure = |term: Option<Term>| {
            let mut run = || match term {
                Some(t) => {
                    model.add_term_forces(t, std::hint::black_box(&x), &mut f);
                }
                None => model.forces(std::hint::black_box(&x), &mut f),
            };
            let t1 = match &single {
                Some(pool) => pool.install(|| time_per_eval(&mut run)),
                None => time_per_eval(&mut run),
            };
            let tp = time_per_eval(&mut run);
            (t1, tp)
        };
        let mut entries: Vec<(&str, Option<Term>)> =
            Term::ALL.iter().map(|t| (t.name(), Some(*t))).collect();
        entries.push(("total", None));
        let mut timings: Vec<(&str, (f64, f64))> = entries
            .into_iter()
            .map(|(name, term)| (name, measure(term)))
            .collect();
        if model.uses_wide_vectors() {
            // The same kernel without its AVX2 instance (the portable x86-64 code).
            if let Ok(portable) = MembraneModel::from_mesh(&mesh, &MembraneParameters::default())
                .map(|m| m.with_wide_vectors(false))
            {
                let mut run = || portable.forces(std::hint::black_box(&x), &mut f);
                let t1 = match &single {
                    Some(pool) => pool.install(|| time_per_eval(&mut run)),
                    None => time_per_eval(&mut run),
                };
                let tp = time_per_eval(&mut run);
                timings.push(("total, without AVX2", (t1, tp)));
            }
        }
        for (name, (t1, tp)) in timings {
            rows.push(vec![
                n.to_string(),
                name.to_string(),
                format!("{:.4}", t1 * 1e3),
                format!("{:.4}", tp * 1e3),
                format!("{:.2e}", n as f64 / t1),
                format!("{:.2e}", n as f64 / tp),
            ]);
        }
    }
    Table {
        title: format!(
            "Membrane nodal forces (Evans–Fung RBC, all terms, Jülicher bending): time per evaluation (best of ≥ 2 ms batches); current pool = {threads} threads"
        ),
        header: [
            "N",
            "term",
            "1 thread (ms)",
            "pool (ms)",
            "1 thread (vertices/s)",
            "pool (vertices/s)",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        rows,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Long (meshes up to 50 000 vertices): `cargo test --release -p cellflow-validation
    /// bench_membrane -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn bench_membrane_prints_table() {
        let t = bench_membrane();
        eprintln!("{}", t.title);
        eprintln!("{}", t.header.join(" | "));
        for r in &t.rows {
            eprintln!("{}", r.join(" | "));
        }
        assert_eq!(t.rows.len(), 4 * 5);
    }
}
