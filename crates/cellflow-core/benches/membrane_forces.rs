//! Criterion benchmark of the membrane nodal forces (each term alone, and the total through
//! the fused kernel, serial and — on the current rayon pool — parallel) on an Evans–Fung RBC,
//! N = 1000, 5000 and 20 000. Run: `cargo bench -p cellflow-core --bench membrane_forces`.
#![allow(missing_docs)]

use cellflow_core::membrane::generate::{self, EvansFung};
use cellflow_core::membrane::model::Term;
use cellflow_core::membrane::{MembraneModel, MembraneParameters};
use cellflow_core::Vec3;
use criterion::{criterion_group, criterion_main, Criterion};

fn bench(c: &mut Criterion) {
    for n in [1000usize, 5000, 20_000] {
        let mesh = generate::evans_fung_rbc(n, EvansFung::default()).expect("mesh");
        let model = MembraneModel::from_mesh(&mesh, &MembraneParameters::default())
            .expect("model")
            .with_parallel_min_vertices(usize::MAX);
        let parallel = MembraneModel::from_mesh(&mesh, &MembraneParameters::default())
            .expect("model")
            .with_parallel_min_vertices(0);
        // A slightly deformed state (all terms active).
        let x: Vec<Vec3> = mesh
            .vertices()
            .iter()
            .map(|p| *p * Vec3::new(1.02, 0.99, 1.01))
            .collect();
        let mut f = vec![Vec3::ZERO; n];
        let mut group = c.benchmark_group(format!("membrane_forces_n{n}"));
        for term in Term::ALL {
            group.bench_function(term.name(), |b| {
                b.iter(|| {
                    f.iter_mut().for_each(|v| *v = Vec3::ZERO);
                    model.add_term_forces(term, std::hint::black_box(&x), &mut f);
                })
            });
        }
        group.bench_function("total", |b| {
            b.iter(|| model.forces(std::hint::black_box(&x), &mut f))
        });
        group.bench_function("total_and_energy", |b| {
            b.iter(|| {
                f.iter_mut().for_each(|v| *v = Vec3::ZERO);
                model.add_forces_and_energy(std::hint::black_box(&x), &mut f)
            })
        });
        group.bench_function("total_parallel", |b| {
            b.iter(|| parallel.forces(std::hint::black_box(&x), &mut f))
        });
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
