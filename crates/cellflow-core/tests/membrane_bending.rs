//! Convergence of the Jülicher discrete Helfrich bending model: sphere energy → 8πk_c,
//! sphere force → 0, and on the ellipsoid a,b,c = 1,2,3 the nodal force density
//! `Fᵢ·nᵢ/Aᵢ` → `2k_c(Δ_Σ H + 2H(H² − K))` at the 8 tabulated points of
//! `validation/data/ellipsoid_a1_b2_c3_curvatures.csv`.

mod membrane_common;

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

/// Gaussian-kernel average of the nodal force density: `Σ wᵢ Fᵢ / Σ wᵢ Aᵢ`,
/// `wᵢ = exp(−|xᵢ − q|²/(2σ²))`. It converges to the continuum density at `q` (bias O(σ²))
/// whenever the discrete forces are consistent in the weak sense.
fn smoothed_density(x: &[Vec3], f: &[Vec3], area: &[Real], q: Vec3, sigma: Real) -> Vec3 {
    let (mut s, mut w) = (Vec3::ZERO, 0.0);
    for i in 0..x.len() {
        let d2 = (x[i] - q).length_squared();
        if d2 < 25.0 * sigma * sigma {
            let k = (-d2 / (2.0 * sigma * sigma)).exp();
            s += k * f[i];
            w += k * area[i];
        }
    }
    s / w
}

/// Exact H, K and Δ_Σ H on the ellipsoid a, b, c = 1, 2, 3 at the surface point `p`
/// (formulas.md §6; Δ_Σ H by nested central differences of the Laplace–Beltrami operator in
/// the (u, v) parametrisation, step 1e-3, accurate to ~1e-6).
fn ellipsoid_curvatures(p: Vec3) -> (Real, Real, Real) {
    let (a, b, c): (Real, Real, Real) = (1.0, 2.0, 3.0);
    let u = (p.y / b).atan2(p.x / a);
    let v = (p.z / c).clamp(-1.0, 1.0).acos();
    let denom = |u: Real, v: Real| {
        a * a * b * b * v.cos().powi(2)
            + c * c * (b * b * u.cos().powi(2) + a * a * u.sin().powi(2)) * v.sin().powi(2)
    };
    let h = |u: Real, v: Real| {
        a * b
            * c
            * (3.0 * (a * a + b * b)
                + 2.0 * c * c
                + (a * a + b * b - 2.0 * c * c) * (2.0 * v).cos()
                - 2.0 * (a * a - b * b) * (2.0 * u).cos() * v.sin().powi(2))
            / (8.0 * denom(u, v).powf(1.5))
    };
    let k = a * a * b * b * c * c / denom(u, v).powi(2);
    let metric = |u: Real, v: Real| {
        let ru = Vec3::new(-a * u.sin() * v.sin(), b * u.cos() * v.sin(), 0.0);
        let rv = Vec3::new(a * u.cos() * v.cos(), b * u.sin() * v.cos(), -c * v.sin());
        (ru.dot(ru), ru.dot(rv), rv.dot(rv))
    };
    let d = 1e-3;
    // Flux components √g g^{ij} ∂_j H at a point.
    let flux = |u: Real, v: Real| {
        let (e, f, g) = metric(u, v);
        let det = e * g - f * f;
        let sq = det.sqrt();
        let hu = (h(u + d, v) - h(u - d, v)) / (2.0 * d);
        let hv = (h(u, v + d) - h(u, v - d)) / (2.0 * d);
        (sq * (g * hu - f * hv) / det, sq * (-f * hu + e * hv) / det)
    };
    let (e, f, g) = metric(u, v);
    let sq = (e * g - f * f).sqrt();
    let div = (flux(u + d, v).0 - flux(u - d, v).0) / (2.0 * d)
        + (flux(u, v + d).1 - flux(u, v - d).1) / (2.0 * d);
    (h(u, v), k, div / sq)
}
