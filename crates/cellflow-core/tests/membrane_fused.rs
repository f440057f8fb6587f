//! The fused force kernel (`membrane::forces`) against a straightforward reference
//! evaluation of every term (separate loops, libm `atan2`, the formulas of the term modules'
//! headers), its `atan2` against `f64::atan2`, and its parallel path against its serial path
//! (bitwise, for several thread counts, run to run).

mod membrane_common;

use cellflow_core::membrane::forces::{atan2, blocked_sum};
use cellflow_core::membrane::generate::{self, EvansFung};
use cellflow_core::membrane::model::Term;
use cellflow_core::membrane::params::Terms;
use cellflow_core::membrane::{MembraneModel, ReferenceState, TriMesh};
use cellflow_core::{Real, Vec3};
use membrane_common::*;

/// The old, term-by-term evaluation of all nodal forces and the total energy.
fn reference_forces(model: &MembraneModel, mesh: &TriMesh, x: &[Vec3]) -> (Vec<Vec3>, Real) {
    let p = model.parameters();
    let r = model.reference();
    let t = p.terms;
    let mut f = vec![Vec3::ZERO; x.len()];
    let mut energy = 0.0;
    if t.springs {
        let sp = model.spring_parameters();
        let (kbt, pl, x0, m) = (sp.thermal_energy, sp.persistence_length, sp.x0, sp.exponent);
        for (&[a, b], &l0) in mesh.edges().iter().zip(&r.rest_lengths) {
            let lmax = l0 / x0;
            let kp = (kbt / pl) * (1.0 / (4.0 * (1.0 - x0).powi(2)) - 0.25 + x0) * l0.powf(m);
            let u = |l: Real| {
                let xr = l / lmax;
                kbt * lmax / (4.0 * pl) * xr * xr * (3.0 - 2.0 * xr) / (1.0 - xr)
                    + kp / ((m - 1.0) * l.powf(m - 1.0))
            };
            let d = x[b as usize] - x[a as usize];
            let l = d.length();
            let xr = l / lmax;
            let tension = (kbt / pl) * (0.25 / (1.0 - xr).powi(2) - 0.25 + xr) - kp / l.powf(m);
            energy += u(l) - u(l0);
            f[a as usize] += d * (tension / l);
            f[b as usize] -= d * (tension / l);
        }
    }
    let tris = mesh.triangles();
    let normal =
        |[a, b, c]: [u32; 3]| (x[b as usize] - x[a as usize]).cross(x[c as usize] - x[a as usize]);
    // ∂S_t/∂(a, b, c) = ½ n̂ × (c − b), ½ n̂ × (a − c), ½ n̂ × (b − a).
    let add_area_gradient = |f: &mut [Vec3], tri: [u32; 3], scale: Real| {
        let [a, b, c] = tri;
        let nh = normal(tri).normalize() * (0.5 * scale);
        let (pa, pb, pc) = (x[a as usize], x[b as usize], x[c as usize]);
        f[a as usize] += nh.cross(pc - pb);
        f[b as usize] += nh.cross(pa - pc);
        f[c as usize] += nh.cross(pb - pa);
    };
    if t.area {
        let (kt, ks) = (p.local_area_modulus, p.global_area_modulus);
        // The global sums S and V use the kernel's (fixed, blocked) summation order: S − S₀ and
        // V − V₀ are ill-conditioned (a 1e-16 V change of order is a 1e-11 relative change of
        // the force for a 1e-5 relative volume change).
        let s = blocked_sum(tris.iter().map(|&t| 0.5 * normal(t).length()));
        let global = ks * (s - r.area) / r.area;
        energy += ks * (s - r.area).powi(2) / (2.0 * r.area);
        for (&tri, &s0) in tris.iter().zip(&r.rest_areas) {
            let sj = 0.5 * normal(tri).length();
            energy += kt * (sj - s0).powi(2) / (2.0 * s0);
            add_area_gradient(&mut f, tri, -(kt * (sj - s0) / s0 + global));
        }
    }
    if t.volume {
        let kv = p.volume_modulus;
        let v = blocked_sum(
            tris.iter()
                .map(|&[a, b, c]| x[a as usize].dot(x[b as usize].cross(x[c as usize]))),
        ) / 6.0;
        energy += kv * (v - r.volume).powi(2) / (2.0 * r.volume);
        let coef = -kv * (v - r.volume) / r.volume / 6.0;
        for &[a, b, c] in tris {
            let (pa, pb, pc) = (x[a as usize], x[b as usize], x[c as usize]);
            f[a as usize] += coef * pb.cross(pc);
            f[b as usize] += coef * pc.cross(pa);
            f[c as usize] += coef * pa.cross(pb);
        }
    }
    if t.bending {
        let (kc, h0) = (p.bending_modulus, p.spontaneous_curvature);
        let n = x.len();
        let mut area = vec![0.0; n];
        let mut moment = vec![0.0; n];
        for &tri in tris {
            let s = normal(tri).length() / 6.0;
            for v in tri {
                area[v as usize] += s;
            }
        }
        let dihedral = |[a, b, c, d]: [u32; 4]| {
            let (pa, pb, pc, pd) = (x[a as usize], x[b as usize], x[c as usize], x[d as usize]);
            let e = pb - pa;
            let n1 = e.cross(pc - pa);
            let n2 = (pa - pb).cross(pd - pb);
            (n1.cross(n2).dot(e) / e.length()).atan2(n1.dot(n2))
        };
        for &w in mesh.edge_wings() {
            let l = (x[w[1] as usize] - x[w[0] as usize]).length();
            let q = 0.25 * l * dihedral(w);
            moment[w[0] as usize] += q;
            moment[w[1] as usize] += q;
        }
        let eps: Vec<Real> = (0..n).map(|i| moment[i] / area[i] - h0).collect();
        for i in 0..n {
            energy += 2.0 * kc * (moment[i] - h0 * area[i]).powi(2) / area[i];
        }
        for &w in mesh.edge_wings() {
            let [a, b, c, d] = w;
            let (pa, pb, pc, pd) = (x[a as usize], x[b as usize], x[c as usize], x[d as usize]);
            let e = pb - pa;
            let l = e.length();
            let theta = dihedral(w);
            let n1 = e.cross(pc - pa);
            let n2 = (pa - pb).cross(pd - pb);
            let gc = n1 * (-l / n1.length_squared());
            let gd = n2 * (-l / n2.length_squared());
            let tc = (pc - pa).dot(e) / (l * l);
            let td = (pd - pa).dot(e) / (l * l);
            let ga = -(1.0 - tc) * gc - (1.0 - td) * gd;
            let gb = -tc * gc - td * gd;
            let wgt = kc * (eps[a as usize] + eps[b as usize]);
            // F = −w (θ ∂l + l ∂θ), ∂l/∂a = −ê, ∂l/∂b = ê.
            let eh = e / l;
            f[a as usize] -= wgt * (theta * -eh + l * ga);
            f[b as usize] -= wgt * (theta * eh + l * gb);
            f[c as usize] -= wgt * l * gc;
            f[d as usize] -= wgt * l * gd;
        }
        for &tri in tris {
            let cs: Real = tri
                .iter()
                .map(|&v| eps[v as usize].powi(2) + 2.0 * h0 * eps[v as usize])
                .sum();
            add_area_gradient(&mut f, tri, 2.0 * kc / 3.0 * cs);
        }
    }
    (f, energy)
}

fn rbc(n: usize) -> TriMesh {
    generate::evans_fung_rbc(n, EvansFung::default()).expect("rbc")
}

fn all_cases() -> Vec<(&'static str, Terms, Real)> {
    vec![
        ("springs", ONLY_SPRINGS, 0.0),
        ("area", ONLY_AREA, 0.0),
        ("volume", ONLY_VOLUME, 0.0),
        ("bending H0=0", ONLY_BENDING, 0.0),
        ("bending H0=0.7", ONLY_BENDING, 0.7),
        ("all", ALL, 0.0),
        ("all H0=-0.4", ALL, -0.4),
    ]
}

#[test]
fn atan2_matches_libm_to_one_ulp_of_pi() {
    let mut rng = Rng(99);
    let mut worst: Real = 0.0;
    let mut check = |y: Real, x: Real| {
        let (a, b) = (atan2(y, x), y.atan2(x));
        let err = (a - b).abs();
        assert!(err <= 4.5e-16, "atan2({y:e}, {x:e}) = {a:e}, libm {b:e}");
        worst = worst.max(err / b.abs().max(Real::MIN_POSITIVE).max(1e-300));
        if b != 0.0 {
            assert!(
                err <= 2.5e-16 * b.abs(),
                "atan2({y:e}, {x:e}): relative error {:e}",
                err / b.abs()
            );
        }
    };
    for _ in 0..200_000 {
        let (y, x) = (rng.uniform() - 0.5, rng.uniform() - 0.5);
        check(y, x);
        // Small angles (the dihedral angles of fine meshes) and large ratios.
        let s = (10.0 as Real).powf(-12.0 * rng.uniform());
        check(y * s, x);
        check(y, x * s);
    }
    for (y, x) in [
        (0.0, 1.0),
        (-0.0, 1.0),
        (0.0, -1.0),
        (-0.0, -1.0),
        (1.0, 0.0),
        (-1.0, 0.0),
        (1.0, 1.0),
        (-1.0, -1.0),
        (0.66, 1.0),
        (0.6600000000000001, 1.0),
        (1e-300, 1.0),
        (1.0, 1e-300),
    ] {
        check(y, x);
    }
    for (y, x) in [
        (0.0, 1.0),
        (-0.0, 1.0),
        (0.0, -1.0),
        (-0.0, -1.0),
        (1.0, 0.0),
        (-1.0, 0.0),
    ] {
        assert_eq!(
            atan2(y, x).to_bits(),
            y.atan2(x).to_bits(),
            "atan2({y}, {x})"
        );
    }
    assert_eq!(atan2(0.0, 0.0), 0.0);
    assert!(atan2(Real::NAN, 1.0).is_nan() && atan2(1.0, Real::NAN).is_nan());
    eprintln!("atan2: max relative error {worst:.2e}");
}

#[test]
fn fused_kernel_equals_the_reference_evaluation() {
    for (n, seed) in [(150usize, 1u64), (700, 2), (2500, 3)] {
        let mesh = rbc(n);
        let l0 = ReferenceState::from_mesh(&mesh).mean_rest_length();
        let x = perturbed(mesh.vertices(), 0.1 * l0, seed);
        for (name, terms, h0) in all_cases() {
            let model = MembraneModel::from_mesh(&mesh, &single_term(terms, h0)).unwrap();
            let (f_ref, e_ref) = reference_forces(&model, &mesh, &x);
            let mut f = vec![Vec3::ZERO; n];
            let e = model.add_forces_and_energy(&x, &mut f);
            let err = max_rel_diff(&f, &f_ref);
            let e_err = (e - e_ref).abs() / e_ref.abs();
            eprintln!("N = {n} {name}: forces {err:.2e}, energy {e_err:.2e}");
            assert!(err <= 1e-12, "N = {n} {name}: forces differ by {err:e}");
            assert!(e_err <= 1e-12, "N = {n} {name}: energy {e} vs {e_ref}");
            // The sum of the separate term evaluations is the same.
            let mut g = vec![Vec3::ZERO; n];
            for term in Term::ALL {
                model.add_term_forces(term, &x, &mut g);
            }
            assert!(
                max_rel_diff(&g, &f_ref) <= 1e-12,
                "N = {n} {name}: per term"
            );
            // Energies without forces: identical to the fused evaluation.
            assert_eq!(model.energy(&x).to_bits(), e.to_bits(), "{name}: energy()");
        }
    }
}

fn forces_in_pool(model: &MembraneModel, x: &[Vec3], threads: usize) -> (Vec<Vec3>, Real) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut f = vec![Vec3::new(0.25, -1.0, 3.0); x.len()];
        let e = model.add_forces_and_energy(x, &mut f);
        (f, e)
    })
}

fn bits(f: &[Vec3]) -> Vec<[u64; 3]> {
    f.iter()
        .map(|v| [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()])
        .collect()
}

#[test]
fn parallel_path_is_bitwise_identical_to_the_serial_path() {
    for (n, seed) in [(300usize, 4u64), (6000, 5)] {
        let mesh = rbc(n);
        let l0 = ReferenceState::from_mesh(&mesh).mean_rest_length();
        let x = perturbed(mesh.vertices(), 0.1 * l0, seed);
        for (name, terms, h0) in all_cases() {
            let params = single_term(terms, h0);
            let serial = MembraneModel::from_mesh(&mesh, &params)
                .unwrap()
                .with_parallel_min_vertices(usize::MAX);
            let parallel = MembraneModel::from_mesh(&mesh, &params)
                .unwrap()
                .with_parallel_min_vertices(0);
            let (fs, es) = forces_in_pool(&serial, &x, 2);
            for threads in [2, 3, 2, 4] {
                let (fp, ep) = forces_in_pool(&parallel, &x, threads);
                assert_eq!(
                    ep.to_bits(),
                    es.to_bits(),
                    "N = {n} {name}, {threads} threads"
                );
                assert!(
                    bits(&fp) == bits(&fs),
                    "N = {n} {name}, {threads} threads: forces differ by {:e}",
                    max_rel_diff(&fp, &fs)
                );
            }
        }
    }
}

/// The AVX2 instance of the kernel (taken where the CPU has AVX2) and the portable one
/// give the same bits, serial and parallel, for every term combination.
#[test]
fn avx2_instance_is_bitwise_identical_to_the_portable_kernel() {
    let probe = MembraneModel::from_mesh(&rbc(300), &single_term(all_cases()[0].1, 0.0)).unwrap();
    if !probe.uses_wide_vectors() {
        eprintln!("this CPU has no AVX2: only the portable instance exists here");
        return;
    }
    for (n, seed, min_par) in [(300usize, 6u64, usize::MAX), (6000, 7, 0)] {
        let mesh = rbc(n);
        let l0 = ReferenceState::from_mesh(&mesh).mean_rest_length();
        let x = perturbed(mesh.vertices(), 0.1 * l0, seed);
        for (name, terms, h0) in all_cases() {
            let params = single_term(terms, h0);
            let wide = MembraneModel::from_mesh(&mesh, &params)
                .unwrap()
                .with_parallel_min_vertices(min_par);
            let portable = MembraneModel::from_mesh(&mesh, &params)
                .unwrap()
                .with_parallel_min_vertices(min_par)
                .with_wide_vectors(false);
            assert!(wide.uses_wide_vectors() && !portable.uses_wide_vectors());
            let (fw, ew) = forces_in_pool(&wide, &x, 2);
            let (fp, ep) = forces_in_pool(&portable, &x, 2);
            assert_eq!(
                ew.to_bits(),
                ep.to_bits(),
                "N = {n} {name}: energies differ"
            );
            assert!(
                bits(&fw) == bits(&fp),
                "N = {n} {name}: forces differ by {:e}",
                max_rel_diff(&fw, &fp)
            );
        }
    }
}

#[test]
fn blocked_sum_is_the_fixed_block_order() {
    let v: Vec<Real> = (0..1000).map(|i| 1.0 / (1.0 + i as Real)).collect();
    let mut total = 0.0;
    for c in v.chunks(cellflow_core::membrane::forces::SUM_BLOCK) {
        total += c.iter().sum::<Real>();
    }
    assert_eq!(blocked_sum(v.iter().copied()).to_bits(), total.to_bits());
    assert_eq!(blocked_sum(std::iter::empty()), 0.0);
}

/// Development timing (not a test of correctness):
/// `MEMBRANE_N=5000 cargo test --release -p cellflow-core --test membrane_fused -- --ignored --nocapture`.
#[test]
#[ignore]
fn time_fused_kernel() {
    let n: usize = std::env::var("MEMBRANE_N")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5000);
    let threads: usize = std::env::var("MEMBRANE_THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let mesh = rbc(n);
    let model = MembraneModel::from_mesh(
        &mesh,
        &cellflow_core::membrane::MembraneParameters::default(),
    )
    .unwrap();
    let x: Vec<Vec3> = mesh
        .vertices()
        .iter()
        .map(|p| *p * Vec3::new(1.02, 0.99, 1.01))
        .collect();
    let mut f = vec![Vec3::ZERO; n];
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut time = |label: &str, run: &mut dyn FnMut(&mut [Vec3])| {
            let mut best = Real::INFINITY;
            for _ in 0..300 {
                let t0 = std::time::Instant::now();
                run(&mut f);
                run(&mut f);
                best = best.min(t0.elapsed().as_secs_f64() / 2.0);
            }
            eprintln!(
                "N = {n} {threads} thr {label}: {:.4} ms (best of 300 batches of 2)",
                best * 1e3
            );
        };
        for term in Term::ALL {
            time(term.name(), &mut |f| {
                model.add_term_forces(term, std::hint::black_box(&x), f);
            });
        }
        time("total", &mut |f| model.forces(std::hint::black_box(&x), f));
        let portable = MembraneModel::from_mesh(
            &mesh,
            &cellflow_core::membrane::MembraneParameters::default(),
        )
        .unwrap()
        .with_wide_vectors(false);
        for _ in 0..3 {
            time("total", &mut |f| model.forces(std::hint::black_box(&x), f));
            time("total without AVX2", &mut |f| {
                portable.forces(std::hint::black_box(&x), f)
            });
        }
    });
}
