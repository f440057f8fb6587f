//! Multigrid (`poisson::multigrid`): convergence to `1e-12` and the convergence factor per
//! V-cycle, for every operator the fluid solver builds.
//!
//! The battery loops over every topology triple in `{Periodic, Bounded}³` plus the four 2D
//! ones with a `Flat` z, and over the four staggered locations (`Center` → `NeumannCell` on
//! bounded axes; a face component → `DirichletNode` along its own bounded axis and
//! `DirichletCell` along the others, via [`OperatorSpec::for_location`]). Each case solves a
//! Poisson (`a = 0, b = 1`) and two Helmholtz problems (`a = 1`, `b = −1` — nearly Poisson,
//! the hard case — and `b = −Δt/(2 Re)` as the fluid step uses it) with a random right-hand
//! side, checks the true relative residual with the reference [`OperatorSpec::apply`], and
//! asserts the geometric-mean residual reduction per V(2,2) cycle. A second test asserts that
//! the factor does not grow with resolution (16³, 32³, 64³). The bigger runs (the printed
//! table, 128³ timings) are `#[ignore]`d.

use cellflow_core::grid::{Center, FaceX, FaceY, FaceZ, Grid, Location, Topology};
use cellflow_core::ops::axis::{AxisKind, AxisOperator, OperatorSpec};
use cellflow_core::poisson::multigrid::{Multigrid, MultigridOptions};
use cellflow_core::poisson::EllipticSolver;
use cellflow_core::{Real, SolveError};

/// Bound on the measured convergence factor per V(2,2) cycle asserted for every case.
const FACTOR_BOUND: Real = 0.2;
/// Bound on the relative residual recomputed with [`OperatorSpec::apply`]: the solver stops
/// at `1e-12` by its own residual; the two evaluations differ only by round-off.
const RESIDUAL_BOUND: Real = 1.5e-12;

fn random(n: usize, seed: u64) -> Vec<Real> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as Real / (1u64 << 53) as Real - 0.5
        })
        .collect()
}

fn norm(v: &[Real]) -> Real {
    v.iter().map(|x| x * x).sum::<Real>().sqrt()
}

/// `‖rhs' − (a I + b L) x‖ / ‖rhs'‖` with `rhs'` the mean-free rhs in the singular case.
fn true_residual(spec: &OperatorSpec, a: Real, b: Real, rhs: &[Real], x: &[Real]) -> Real {
    let mut r = rhs.to_vec();
    if a == 0.0 && spec.has_constant_nullspace() {
        let m = r.iter().sum::<Real>() / r.len() as Real;
        r.iter_mut().for_each(|v| *v -= m);
    }
    let mut ax = vec![0.0; x.len()];
    spec.apply(a, b, x, &mut ax);
    let f = norm(&r);
    r.iter_mut().zip(&ax).for_each(|(ri, ai)| *ri -= ai);
    norm(&r) / f
}

#[derive(Debug, Clone, Copy)]
struct Outcome {
    cycles: usize,
    factor: Real,
    residual: Real,
}

/// Solves `(a + b L) x = random` from `x = 0`, asserting convergence and the true residual.
fn solve_case(spec: OperatorSpec, a: Real, b: Real, seed: u64, what: &str) -> Outcome {
    let mut mg = Multigrid::new(spec, MultigridOptions::default()).expect("multigrid builds");
    let rhs = random(spec.len(), seed);
    let mut x = vec![0.0; spec.len()];
    let stats = mg
        .solve(a, b, &rhs, &mut x)
        .unwrap_or_else(|e| panic!("{what} (a = {a}, b = {b}): {e}"));
    if true_residual(&spec, a, b, &rhs, &rhs).is_nan() {
        // The mean-free rhs is zero (a single unknown of a zero operator): so is x.
        assert!(x.iter().all(|&v| v == 0.0), "{what}: x = 0");
        return Outcome {
            cycles: 0,
            factor: 0.0,
            residual: 0.0,
        };
    }
    assert!(
        stats.residual <= 1e-12,
        "{what}: reported residual {:e}",
        stats.residual
    );
    let residual = true_residual(&spec, a, b, &rhs, &x);
    assert!(
        residual <= RESIDUAL_BOUND,
        "{what} (a = {a}, b = {b}): true residual {residual:e}"
    );
    if a == 0.0 && spec.has_constant_nullspace() {
        let m = x.iter().sum::<Real>() / x.len() as Real;
        assert!(m.abs() <= 1e-13 * norm(&x), "{what}: solution mean {m:e}");
    }
    Outcome {
        cycles: stats.iterations,
        factor: stats.convergence_factor,
        residual,
    }
}

fn topologies() -> Vec<[Topology; 3]> {
    use Topology::{Bounded, Flat, Periodic};
    let mut out = Vec::new();
    for tx in [Periodic, Bounded] {
        for ty in [Periodic, Bounded] {
            for tz in [Periodic, Bounded, Flat] {
                out.push([tx, ty, tz]);
            }
        }
    }
    out
}

fn grid(n: usize, topology: [Topology; 3], lengths: [Real; 3]) -> Grid {
    let nz = if topology[2] == Topology::Flat { 1 } else { n };
    Grid::new([n, n, nz], lengths, [0.0; 3], topology).expect("valid grid")
}

/// The operator of each location on `grid`, with its name.
fn locations(grid: &Grid) -> [(&'static str, OperatorSpec); 4] {
    fn spec<L: Location>(g: &Grid) -> (&'static str, OperatorSpec) {
        (L::NAME, OperatorSpec::for_location::<L>(g))
    }
    [
        spec::<Center>(grid),
        spec::<FaceX>(grid),
        spec::<FaceY>(grid),
        spec::<FaceZ>(grid),
    ]
}

/// The three problems of every case: Poisson, nearly-Poisson Helmholtz, fluid Helmholtz
/// (`Δt = h`, `Re = 100`).
fn problems(h: Real) -> [(&'static str, Real, Real); 3] {
    [
        ("poisson", 0.0, 1.0),
        ("helmholtz b=-1", 1.0, -1.0),
        ("helmholtz fluid", 1.0, -h / 200.0),
    ]
}

#[test]
fn multigrid_converges_for_every_topology_and_location_with_bounded_factor() {
    let n = 32;
    let mut worst: (Real, String) = (0.0, String::new());
    for (t, topo) in topologies().into_iter().enumerate() {
        let g = grid(n, topo, [1.0, 1.0, 1.0]);
        for (l, (name, spec)) in locations(&g).into_iter().enumerate() {
            for (p, (problem, a, b)) in problems(1.0 / n as Real).into_iter().enumerate() {
                let what = format!("{topo:?} {name} {problem}");
                let out = solve_case(spec, a, b, (100 * t + 10 * l + p) as u64, &what);
                if out.factor > worst.0 {
                    worst = (out.factor, what.clone());
                }
                assert!(
                    out.factor <= FACTOR_BOUND,
                    "{what}: factor {:.3} per cycle ({} cycles)",
                    out.factor,
                    out.cycles
                );
            }
        }
    }
    assert!(worst.0 > 0.0, "some case iterated");
}

#[test]
fn multigrid_factor_is_independent_of_resolution() {
    use Topology::{Bounded, Periodic};
    let cases = [[Periodic, Bounded, Periodic], [Bounded, Bounded, Bounded]];
    for topo in cases {
        for loc in 0..4 {
            let mut factors = Vec::new();
            for n in [16, 32, 64] {
                let g = grid(n, topo, [1.0, 1.0, 1.0]);
                let (name, spec) = locations(&g)[loc];
                let out = solve_case(spec, 0.0, 1.0, n as u64, &format!("{topo:?} {name} n={n}"));
                factors.push((n, out.factor));
            }
            let max = factors.iter().map(|f| f.1).fold(0.0, Real::max);
            let min = factors.iter().map(|f| f.1).fold(1.0, Real::min);
            assert!(max <= FACTOR_BOUND, "{topo:?} loc {loc}: {factors:?}");
            assert!(
                factors[2].1 <= factors[0].1 + 0.05 && max - min <= 0.08,
                "{topo:?} loc {loc}: factor grows with resolution: {factors:?}"
            );
        }
    }
}

#[test]
fn multigrid_handles_spacing_ratios_up_to_four() {
    use Topology::{Bounded, Periodic};
    // h_z = 4 h_x, h_z = h_x / 4, and a mixed (1, 2, 4) ratio.
    for (nn, lengths) in [
        ([32, 32, 32], [1.0, 1.0, 4.0]),
        ([32, 32, 32], [4.0, 4.0, 1.0]),
        ([32, 32, 32], [1.0, 2.0, 4.0]),
        ([64, 64, 16], [1.0, 1.0, 1.0]),
    ] {
        for topo in [[Periodic, Bounded, Periodic], [Bounded, Bounded, Bounded]] {
            let g = Grid::new(nn, lengths, [0.0; 3], topo).expect("grid");
            let h = g.h();
            for (name, spec) in locations(&g) {
                for (problem, a, b) in problems(h[0].min(h[1]).min(h[2])) {
                    let what = format!("{nn:?} {lengths:?} {topo:?} {name} {problem}");
                    let out = solve_case(spec, a, b, 17, &what);
                    assert!(
                        out.factor <= FACTOR_BOUND,
                        "{what}: factor {:.3} ({} cycles)",
                        out.factor,
                        out.cycles
                    );
                }
            }
        }
    }
}

#[test]
fn multigrid_solves_every_kind_combination_with_odd_and_unit_sizes() {
    let kinds = [
        AxisKind::Periodic,
        AxisKind::NeumannCell,
        AxisKind::DirichletNode,
        AxisKind::DirichletCell,
    ];
    let sizes = [[20, 15, 12], [63, 20, 1], [80, 1, 9], [1, 1, 1], [5, 7, 3]];
    let mut seed = 1;
    for &kx in &kinds {
        for &ky in &kinds {
            for &kz in &kinds {
                for m in sizes {
                    let axes = [kx, ky, kz];
                    let spec = OperatorSpec {
                        axes: std::array::from_fn(|a| AxisOperator {
                            kind: axes[a],
                            m: m[a],
                            h: [0.05, 0.07, 0.06][a],
                        }),
                    };
                    for (a, b) in [(0.0, 1.0), (0.0, -2.0), (1.0, -0.01)] {
                        seed += 1;
                        let what = format!("{axes:?} m = {m:?}");
                        let out = solve_case(spec, a, b, seed, &what);
                        assert!(out.factor <= 0.3, "{what} a={a} b={b}: {out:?}");
                    }
                }
            }
        }
    }
}

#[test]
fn multigrid_sign_of_b_is_handled() {
    let g = grid(
        16,
        [Topology::Periodic, Topology::Bounded, Topology::Bounded],
        [1.0; 3],
    );
    for (name, spec) in locations(&g) {
        let rhs = random(spec.len(), 3);
        let mut mg = Multigrid::new(spec, MultigridOptions::default()).unwrap();
        let mut x1 = vec![0.0; spec.len()];
        let mut x2 = vec![0.0; spec.len()];
        mg.solve(0.0, 1.0, &rhs, &mut x1).unwrap();
        mg.solve(0.0, -1.0, &rhs, &mut x2).unwrap();
        let d: Vec<Real> = x1.iter().zip(&x2).map(|(p, q)| p + q).collect();
        assert!(norm(&d) <= 1e-11 * norm(&x1), "{name}: x(b=1) = -x(b=-1)");
        // The negated Helmholtz pair (a < 0, b > 0) is definite too.
        mg.solve(1.0, -0.3, &rhs, &mut x1).unwrap();
        mg.solve(-1.0, 0.3, &rhs, &mut x2).unwrap();
        let d: Vec<Real> = x1.iter().zip(&x2).map(|(p, q)| p + q).collect();
        assert!(norm(&d) <= 1e-11 * norm(&x1), "{name}: negated Helmholtz");
    }
}

#[test]
fn multigrid_singular_case_removes_rhs_mean_and_returns_zero_mean() {
    let g = grid(
        16,
        [Topology::Periodic, Topology::Bounded, Topology::Bounded],
        [1.0; 3],
    );
    let spec = OperatorSpec::for_location::<Center>(&g);
    let mut rhs = random(spec.len(), 9);
    rhs.iter_mut().for_each(|v| *v += 3.0);
    let mut mg = Multigrid::new(spec, MultigridOptions::default()).unwrap();
    let mut x = vec![1.0; spec.len()];
    let stats = mg.solve(0.0, 1.0, &rhs, &mut x).unwrap();
    let mean = x.iter().sum::<Real>() / x.len() as Real;
    assert!(
        mean.abs() < 1e-14 * norm(&x),
        "zero-mean solution, got {mean:e}"
    );
    assert!(true_residual(&spec, 0.0, 1.0, &rhs, &x) <= RESIDUAL_BOUND);
    assert!(stats.iterations > 0);
    // A constant right-hand side is entirely in the null space: the answer is zero.
    let ones = vec![2.0; spec.len()];
    let stats = mg.solve(0.0, 1.0, &ones, &mut x).unwrap();
    assert_eq!(stats.iterations, 0);
    assert!(x.iter().all(|&v| v == 0.0));
}

#[test]
fn multigrid_warm_start_and_errors() {
    let g = grid(16, [Topology::Bounded; 3], [1.0; 3]);
    let spec = OperatorSpec::for_location::<FaceY>(&g);
    let rhs = random(spec.len(), 4);
    let mut mg = Multigrid::new(spec, MultigridOptions::default()).unwrap();
    let mut x = vec![0.0; spec.len()];
    mg.solve(1.0, -0.5, &rhs, &mut x).unwrap();
    let again = mg.solve(1.0, -0.5, &rhs, &mut x).unwrap();
    assert_eq!(
        again.iterations, 0,
        "a converged initial guess needs no cycle"
    );

    let tight = MultigridOptions {
        tolerance: 1e-15,
        max_cycles: 2,
        ..MultigridOptions::default()
    };
    let mut mg2 = Multigrid::new(spec, tight).unwrap();
    let mut x = vec![0.0; spec.len()];
    match mg2.solve(0.0, 1.0, &rhs, &mut x) {
        Err(SolveError::NotConverged { iterations: 2, .. }) => {}
        other => panic!("expected NotConverged after 2 cycles, got {other:?}"),
    }
    assert!(matches!(
        mg.solve(1.0, 1.0, &rhs, &mut x),
        Err(SolveError::NotConverged { iterations: 0, .. })
    ));
    assert!(matches!(
        mg.solve(0.0, 0.0, &rhs, &mut x),
        Err(SolveError::NotConverged { .. })
    ));
    assert!(matches!(
        mg.solve(Real::NAN, 1.0, &rhs, &mut x),
        Err(SolveError::NonFinite { .. })
    ));
    assert!(matches!(
        mg.solve(0.0, 1.0, &rhs[1..], &mut x),
        Err(SolveError::Size(_))
    ));
    let mut y = vec![0.0; spec.len()];
    mg.solve(2.0, 0.0, &rhs, &mut y).unwrap();
    assert!(y.iter().zip(&rhs).all(|(p, q)| *p == q / 2.0));

    for bad in [
        MultigridOptions {
            tolerance: 0.0,
            ..MultigridOptions::default()
        },
        MultigridOptions {
            max_cycles: 0,
            ..MultigridOptions::default()
        },
        MultigridOptions {
            pre_sweeps: 0,
            post_sweeps: 0,
            ..MultigridOptions::default()
        },
    ] {
        assert!(Multigrid::new(spec, bad).is_err());
    }
    let mut zero_h = spec;
    zero_h.axes[1].h = 0.0;
    assert!(Multigrid::new(zero_h, MultigridOptions::default()).is_err());
}

/// Prints the factor per cycle for every case at 32³ (and its cycle count):
/// `cargo test --release -p cellflow-core --test multigrid_convergence -- --ignored --nocapture table`.
#[test]
#[ignore]
fn multigrid_convergence_table() {
    let n = 32;
    println!("| topology | location | problem | levels | cycles | factor | true residual |");
    println!("|---|---|---|---|---|---|---|");
    for topo in topologies() {
        let g = grid(n, topo, [1.0, 1.0, 1.0]);
        for (name, spec) in locations(&g) {
            let levels = Multigrid::new(spec, MultigridOptions::default())
                .unwrap()
                .num_levels();
            for (problem, a, b) in problems(1.0 / n as Real) {
                let out = solve_case(spec, a, b, 1, "table");
                println!(
                    "| {topo:?} | {name} | {problem} | {levels} | {} | {:.3} | {:.1e} |",
                    out.cycles, out.factor, out.residual
                );
            }
        }
    }
}

/// Prints the factor per cycle at 16³, 32³, 64³ (Poisson) and for the spacing ratios of
/// [`multigrid_handles_spacing_ratios_up_to_four`]:
/// `cargo test --release -p cellflow-core --test multigrid_convergence -- --ignored --nocapture table`.
#[test]
#[ignore]
fn multigrid_convergence_table_resolution_and_anisotropy() {
    use Topology::{Bounded, Periodic};
    println!("| topology | location | 16³ | 32³ | 64³ |");
    println!("|---|---|---|---|---|");
    for topo in [[Periodic, Bounded, Periodic], [Bounded, Bounded, Bounded]] {
        for loc in 0..4 {
            let mut row = String::new();
            let mut name = "";
            for n in [16, 32, 64] {
                let g = grid(n, topo, [1.0, 1.0, 1.0]);
                let (nm, spec) = locations(&g)[loc];
                name = nm;
                let out = solve_case(spec, 0.0, 1.0, n as u64, "table");
                row += &format!(" {:.3} ({}) |", out.factor, out.cycles);
            }
            println!("| {topo:?} | {name} |{row}");
        }
    }
    println!();
    println!("| n | lengths | topology | location | poisson | helmholtz b=-1 | helmholtz fluid |");
    println!("|---|---|---|---|---|---|---|");
    for (nn, lengths) in [
        ([32, 32, 32], [1.0, 1.0, 4.0]),
        ([32, 32, 32], [4.0, 4.0, 1.0]),
        ([32, 32, 32], [1.0, 2.0, 4.0]),
        ([64, 64, 16], [1.0, 1.0, 1.0]),
    ] {
        for topo in [[Periodic, Bounded, Periodic], [Bounded, Bounded, Bounded]] {
            let g = Grid::new(nn, lengths, [0.0; 3], topo).expect("grid");
            let h = g.h();
            for (name, spec) in locations(&g) {
                let mut row = String::new();
                for (_, a, b) in problems(h[0].min(h[1]).min(h[2])) {
                    let out = solve_case(spec, a, b, 17, "table");
                    row += &format!(" {:.3} ({}) |", out.factor, out.cycles);
                }
                println!("| {nn:?} | {lengths:?} | {topo:?} | {name} |{row}");
            }
        }
    }
}

/// Timings of a Poisson solve (cell centres, periodic × walls × periodic) at 64³ and 128³:
/// `cargo test --release -p cellflow-core --test multigrid_convergence -- --ignored --nocapture timing`.
#[test]
#[ignore]
fn multigrid_timing() {
    use Topology::{Bounded, Periodic};
    for n in [64, 128] {
        let g = grid(n, [Periodic, Bounded, Periodic], [1.0; 3]);
        for (name, spec) in locations(&g) {
            let rhs = random(spec.len(), 2);
            let mut x = vec![0.0; spec.len()];
            let t0 = std::time::Instant::now();
            let mut mg = Multigrid::new(spec, MultigridOptions::default()).unwrap();
            let build = t0.elapsed().as_secs_f64();
            for (problem, a, b) in problems(1.0 / n as Real) {
                let mut best = Real::INFINITY;
                let mut stats = None;
                for _ in 0..3 {
                    x.fill(0.0);
                    let t = std::time::Instant::now();
                    stats = Some(mg.solve(a, b, &rhs, &mut x).unwrap());
                    best = best.min(t.elapsed().as_secs_f64());
                }
                let s = stats.unwrap();
                println!(
                    "{n}^3 {name} {problem}: build {:.1} ms, solve {:.1} ms, {} cycles, {:.1} ms/cycle, factor {:.3}, threads {}",
                    1e3 * build,
                    1e3 * best,
                    s.iterations,
                    1e3 * best / s.iterations.max(1) as Real,
                    s.convergence_factor,
                    rayon::current_num_threads()
                );
            }
        }
    }
}
