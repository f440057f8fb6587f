//! Criterion benches of the fluid solver: one projection step and one Poisson / Helmholtz
//! solve of the direct solver at 64³ (periodic × walls × periodic). `cellflow bench fluid`
//! runs the same measurements at 64³ and 128³ on 1 and 2 threads and prints a table.

use cellflow_core::fluid::{FluidBoundaries, FluidParams, FluidSolver, FluidState};
use cellflow_core::grid::{Axis, Center, FaceX, Grid, Side, Topology};
use cellflow_core::ops::axis::OperatorSpec;
use cellflow_core::poisson::direct::DirectSolver;
use cellflow_core::poisson::EllipticSolver;
use cellflow_core::Vec3;
use criterion::{criterion_group, criterion_main, Criterion};

fn grid(n: usize) -> Grid {
    Grid::new(
        [n; 3],
        [1.0; 3],
        [0.0; 3],
        [Topology::Periodic, Topology::Bounded, Topology::Periodic],
    )
    .unwrap()
}

fn bench(c: &mut Criterion) {
    let n = 64;
    let g = grid(n);
    let mut bc = FluidBoundaries::no_slip(&g);
    bc.set_wall_velocity(Axis::Y, Side::Low, Vec3::new(-1.0, 0.0, 0.0))
        .unwrap();
    bc.set_wall_velocity(Axis::Y, Side::High, Vec3::new(1.0, 0.0, 0.0))
        .unwrap();
    let mut solver = FluidSolver::new(g.clone(), bc, FluidParams::default()).unwrap();
    let mut s = FluidState::at_rest(&g);
    s.u.x.fill_with(&g, |p| {
        2.0 * p.y - 1.0 + 0.1 * (std::f64::consts::TAU * p.z).sin()
    });
    solver.prepare(&mut s);
    c.bench_function("fluid step 64^3", |b| {
        b.iter(|| solver.step(&mut s, None, 1e-3).unwrap())
    });

    let ps = OperatorSpec::for_location::<Center>(&g);
    let mut p = DirectSolver::new(ps).unwrap();
    let r: Vec<f64> = (0..ps.len()).map(|i| ((i * 7) % 11) as f64 - 5.0).collect();
    let mut x = vec![0.0; ps.len()];
    c.bench_function("direct Poisson 64^3", |b| {
        b.iter(|| p.solve(0.0, 1.0, &r, &mut x).unwrap())
    });

    let us = OperatorSpec::for_location::<FaceX>(&g);
    let mut h = DirectSolver::new(us).unwrap();
    let ru: Vec<f64> = (0..us.len()).map(|i| ((i * 7) % 11) as f64 - 5.0).collect();
    let mut xu = vec![0.0; us.len()];
    c.bench_function("direct Helmholtz 64^3", |b| {
        b.iter(|| h.solve(1.0, -1e-3, &ru, &mut xu).unwrap())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
