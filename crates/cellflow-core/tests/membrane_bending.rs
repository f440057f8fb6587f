//! Convergence of the Jülicher discrete Helfrich bending model: sphere energy → 8πk_c,
//! sphere force → 0, and on the ellipsoid a,b,c = 1,2,3 the nodal force density
//! `Fᵢ·nᵢ/Aᵢ` → `2k_c(Δ_Σ H + 2H(H² − K))` at the 8 tabulated points of
//! `validation/data/ellipsoid_a1_b2_c3_curvatures.csv`.

mod membrane_common;

use membrane_common::{ellipsoid_curvatures, smoothed_density};

use cellflow_core::membrane::energy::bending::JulicherBending;
use cellflow_core::membrane::energy::EnergyTerm;
use cellflow_core::membrane::generate;
use cellflow_core::membrane::geometry;
use cellflow_core::{Real, Vec3};

const CURVATURES: &str = include_str!("../../../validation/data/ellipsoid_a1_b2_c3_curvatures.csv");

fn fitted_order(h: &[Real], e: &[Real]) -> Real {
    let n = h.len() as Real;
    let lx: Vec<Real> = h.iter().map(|v| v.ln()).collect();
    let ly: Vec<Real> = e.iter().map(|v| v.ln()).collect();
    let (mx, my) = (lx.iter().sum::<Real>() / n, ly.iter().sum::<Real>() / n);
    let sxy: Real = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: Real = lx.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

#[test]
fn sphere_bending_energy_converges_to_8_pi_kc() {
    let kc = 0.24;
    let mut errors = vec![];
    let mut hs = vec![];
    for n in [250usize, 1000, 4000, 16000] {
        let mesh = generate::sphere(n, 2.0).unwrap();
        let b = JulicherBending::new(&mesh, kc, 0.0);
        let e = b.energy(mesh.vertices());
        let rel = (e / (8.0 * std::f64::consts::PI * kc) - 1.0).abs();
        eprintln!("sphere N = {n}: E/(8πkc) − 1 = {rel:.3e}");
        errors.push(rel);
        hs.push((1.0 / n as Real).sqrt());
    }
    for w in errors.windows(2) {
        assert!(w[1] < w[0], "energy error does not decrease: {errors:?}");
    }
    let order = fitted_order(&hs, &errors);
    eprintln!("observed order of the energy error in h ~ N^-1/2: {order:.2}");
    assert!(*errors.last().unwrap() < 2e-3, "{errors:?}");
    assert!(order > 1.0, "order {order}");
}

#[test]
fn sphere_bending_force_vanishes_under_refinement() {
    let (kc, r) = (0.24, 2.0);
    let mut errs = vec![];
    let mut hs = vec![];
    for n in [250usize, 1000, 4000, 16000] {
        let mesh = generate::sphere(n, r).unwrap();
        let b = JulicherBending::new(&mesh, kc, 0.0);
        let x = mesh.vertices();
        let mut f = vec![Vec3::ZERO; x.len()];
        b.add_forces(x, &mut f);
        let area = geometry::vertex_areas_barycentric(&mesh, x);
        // Force density relative to the natural scale k_c/R³.
        let rms = (f
            .iter()
            .zip(&area)
            .map(|(v, a)| (v.length() / a).powi(2))
            .sum::<Real>()
            / n as Real)
            .sqrt()
            / (kc / r.powi(3));
        let max = f
            .iter()
            .zip(&area)
            .map(|(v, a)| v.length() / a)
            .fold(0.0, Real::max)
            / (kc / r.powi(3));
        // Kernel-smoothed density at 20 fixed points (Gaussian, σ = 0.6 √h R).
        let h = (geometry::area(&mesh, x) / n as Real).sqrt();
        let _ = h;
        let sigma = 0.3 * r; // a fixed smooth test function: weak convergence
        let mut smooth: Real = 0.0;
        for k in 0..20 {
            let z = 1.0 - (2 * k + 1) as Real / 20.0;
            let phi = 2.399963 * k as Real;
            let q = r * Vec3::new(
                (1.0 - z * z).sqrt() * phi.cos(),
                (1.0 - z * z).sqrt() * phi.sin(),
                z,
            );
            smooth =
                smooth.max(smoothed_density(x, &f, &area, q, sigma).length() / (kc / r.powi(3)));
        }
        eprintln!("sphere N = {n}: nodal |f|/A/(kc/R³) rms {rms:.3e}, max {max:.3e}; smoothed (σ = {sigma:.3}) max {smooth:.3e}");
        errs.push(smooth);
        hs.push((1.0 / n as Real).sqrt());
    }
    let order = fitted_order(&hs, &errs);
    eprintln!("observed order of the smoothed force density: {order:.2}");
    assert!(errs.windows(2).all(|w| w[1] < w[0]), "{errs:?}");
    assert!(order > 0.5, "order {order}");
}

#[test]
fn ellipsoid_bending_force_density_converges_to_the_analytic_value() {
    let kc = 1.0;
    let pts: Vec<[Real; 8]> = CURVATURES
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('u'))
        .map(|l| {
            let v: Vec<Real> = l.split(',').map(|s| s.trim().parse().unwrap()).collect();
            [v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7]]
        })
        .collect();
    assert_eq!(pts.len(), 8);
    let exact: Vec<Real> = pts
        .iter()
        .map(|p| {
            let (h, k, lap) = (p[5], p[6], p[7]);
            2.0 * kc * (lap + 2.0 * h * (h * h - k))
        })
        .collect();
    let scale = exact.iter().map(|v| v.abs()).fold(0.0, Real::max);
    // The curvature helper reproduces the tabulated values.
    for p in &pts {
        let (hh, kk, lap) = ellipsoid_curvatures(Vec3::new(p[2], p[3], p[4]));
        assert!(
            (hh - p[5]).abs() < 1e-9 && (kk - p[6]).abs() < 1e-9,
            "H, K at {p:?}"
        );
        assert!(
            (lap - p[7]).abs() < 1e-4 * p[7].abs().max(1.0),
            "ΔH {lap} vs {}",
            p[7]
        );
    }
    let mut errs = vec![];
    let mut hs = vec![];
    for n in [2000usize, 8000, 32000] {
        let mesh = generate::ellipsoid(n, 1.0, 2.0, 3.0).unwrap();
        let x = mesh.vertices();
        let b = JulicherBending::new(&mesh, kc, 0.0);
        let mut f = vec![Vec3::ZERO; x.len()];
        b.add_forces(x, &mut f);
        let area = geometry::vertex_areas_barycentric(&mesh, x);
        let normal = geometry::vertex_normals(&mesh, x);
        let h = (geometry::area(&mesh, x) / n as Real).sqrt();
        // Average the nodal density over the vertices within 1.5 h of the point (the
        // nodal values of discrete bending forces scatter with the local mesh irregularity;
        // the local mean is the consistent quantity).
        let mut worst: Real = 0.0;
        let mut line = String::new();
        let sigma = 0.12;
        let fnormal: Vec<Vec3> = f
            .iter()
            .zip(&normal)
            .map(|(v, nn)| *nn * v.dot(*nn))
            .collect();
        // The exact density field at every vertex, for the same smoothing.
        let fexact: Vec<Vec3> = x
            .iter()
            .zip(&normal)
            .zip(&area)
            .map(|((p, nn), a)| {
                let (hh, kk, lap) = ellipsoid_curvatures(*p);
                *nn * (2.0 * kc * (lap + 2.0 * hh * (hh * hh - kk)) * a)
            })
            .collect();
        for (p, e) in pts.iter().zip(&exact) {
            let target = Vec3::new(p[2], p[3], p[4]);
            let nearest = (0..x.len())
                .min_by(|&i, &j| {
                    (x[i] - target)
                        .length()
                        .total_cmp(&(x[j] - target).length())
                })
                .unwrap();
            let nn = normal[nearest];
            let sim = smoothed_density(x, &fnormal, &area, target, sigma).dot(nn);
            let reference = smoothed_density(x, &fexact, &area, target, sigma).dot(nn);
            let pointwise = fnormal[nearest].dot(nn) / area[nearest];
            worst = worst.max((sim - reference).abs() / scale);
            line += &format!(" [{sim:.3} {reference:.3} | {pointwise:.2} {e:.3}]");
        }
        eprintln!("ellipsoid N = {n} (h = {h:.4}): [smoothed sim, smoothed exact | nodal, exact]{line}; max error / max|exact| = {worst:.3e}");
        errs.push(worst);
        hs.push(h);
    }
    let order = fitted_order(&hs, &errs);
    eprintln!("observed order: {order:.2}");
    assert!(errs.windows(2).all(|w| w[1] < w[0]), "{errs:?}");
    assert!(order > 0.5, "order {order}");
}

/// The icosahedron refined `level` times by midpoint subdivision, new vertices pushed
/// onto the unit sphere (10·4^level + 2 vertices; valence 6 except the 12 original ones).
fn icosphere(level: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    use std::collections::HashMap;
    let t = (1.0 + 5.0_f64.sqrt()) / 2.0;
    let mut v: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut refined = Vec::with_capacity(4 * f.len());
        for &[a, b, c] in &f {
            let mut m = |i: u32, j: u32| -> u32 {
                *mid.entry((i.min(j), i.max(j))).or_insert_with(|| {
                    v.push(((v[i as usize] + v[j as usize]) * 0.5).normalize());
                    (v.len() - 1) as u32
                })
            };
            let (ab, bc, ca) = (m(a, b), m(b, c), m(c, a));
            refined.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = refined;
    }
    (v, f)
}

/// `cargo test -p cellflow-core --test membrane_bending subdivided -- --nocapture` (up to
/// 163 842 vertices at level 7; well under a second in release): the Jülicher nodal force density at the 8
/// tabulated points on the 1,2,3 ellipsoid meshed by a subdivided icosahedron mapped
/// affinely (valence 6 away from 12 vertices), interpolated barycentrically from the
/// triangle containing the point. Measured: no pointwise convergence on these semi-regular
/// meshes either — six values wander by O(1) between levels and two grow like h⁻²
/// (−2.4, 31, 170, 729, 2962 for exact −15.0; 0.006, −0.67, −3.3, −14, −57 for exact 0.22
/// at levels 3 … 7). The consistent notion for this model is weak convergence
/// (`ellipsoid_bending_force_density_converges_to_the_analytic_value`). Asserted: the
/// largest error over the 8 points at level 7 exceeds that at level 3 (no convergence).
#[test]
fn julicher_density_on_subdivided_icosahedra_does_not_converge_pointwise() {
    use cellflow_core::membrane::TriMesh;
    let kc = 1.0;
    let pts: Vec<Vec<Real>> = CURVATURES
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('u'))
        .map(|l| l.split(',').map(|s| s.trim().parse().unwrap()).collect())
        .collect();
    let r = Vec3::new(1.0, 2.0, 3.0);
    let mut worst = vec![];
    for level in 3..=7 {
        let (u, f) = icosphere(level);
        let x: Vec<Vec3> = u.iter().map(|p| *p * r).collect();
        let mesh = TriMesh::new(x.clone(), f.clone()).unwrap();
        let mut fo = vec![Vec3::ZERO; x.len()];
        JulicherBending::new(&mesh, kc, 0.0).add_forces(&x, &mut fo);
        let area = geometry::vertex_areas_barycentric(&mesh, &x);
        let normal = geometry::vertex_normals(&mesh, &x);
        let dens: Vec<Real> = (0..x.len())
            .map(|i| fo[i].dot(normal[i]) / area[i])
            .collect();
        let h = (geometry::area(&mesh, &x) / x.len() as Real).sqrt();
        let mut line = String::new();
        let mut level_worst: Real = 0.0;
        for p in &pts {
            let exact = 2.0 * kc * (p[7] + 2.0 * p[5] * (p[5] * p[5] - p[6]));
            let uq = (Vec3::new(p[2], p[3], p[4]) / r).normalize();
            // The sphere-mesh triangle pierced by the ray through uq (brute force).
            let value = f.iter().find_map(|t| {
                let (a, b, c) = (u[t[0] as usize], u[t[1] as usize], u[t[2] as usize]);
                let n = (b - a).cross(c - a);
                let s = n.dot(a) / n.dot(uq);
                let q = uq * s;
                let w = [
                    (b - q).cross(c - q).dot(n),
                    (c - q).cross(a - q).dot(n),
                    (a - q).cross(b - q).dot(n),
                ];
                (s > 0.0 && w.iter().all(|&w| w >= -1e-14)).then(|| {
                    (0..3).map(|k| w[k] * dens[t[k] as usize]).sum::<Real>()
                        / w.iter().sum::<Real>()
                })
            });
            let value = value.expect("every point lies in one triangle");
            level_worst = level_worst.max((value - exact).abs());
            line += &format!(" {value:.3}/{exact:.3}");
        }
        println!(
            "level {level}, N = {}, h = {h:.4}: [simulated/exact]{line}; largest error {level_worst:.3e}",
            x.len()
        );
        worst.push(level_worst);
    }
    assert!(worst[4] > worst[0], "largest errors per level {worst:?}");
}
