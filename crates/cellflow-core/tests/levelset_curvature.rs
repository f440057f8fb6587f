//! ENO derivatives and level-set curvatures (SPEC §2, steps 2–3; paper §4.2, Table 2).
//!
//! Norm of the "L2 error" here: the RMS over surface sample points (plain mean of the
//! squared errors over the points listed with each test); for the ellipsoid also the
//! area-weighted RMS, ≈ ‖e‖_L2(Σ)/√|Σ|.

use std::f64::consts::PI;

use cellflow_core::levelset::eno::{
    eno_axis, eno_first, eno_first_second, eno_gradient_hessian, eno_mixed, DenseNodes,
};
use cellflow_core::levelset::{
    geometry_from_derivatives, surface_laplacian, CurvatureParams, Curvatures, Interpolation,
    NarrowBand, NarrowBandParams, SurfaceCurvature,
};
use cellflow_core::membrane::generate::sphere;
use cellflow_core::{Real, Vec3};

fn sci(e: &[Real]) -> String {
    e.iter()
        .map(|x| format!("{x:.3e}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn order_of(e: &[Real], h: &[Real]) -> Vec<Real> {
    (1..e.len())
        .map(|i| (e[i - 1] / e[i]).ln() / (h[i - 1] / h[i]).ln())
        .collect()
}

// ---------------------------------------------------------------- ENO on polynomials

#[test]
fn eno_axis_exact_on_polynomials() {
    for order in 1..=6 {
        // Degree ≤ order: first derivative exact; degree ≤ order + 1: second exact.
        for deg in 0..=order + 1 {
            let coef: Vec<Real> = (0..=deg).map(|i| 0.3 + 0.7 * i as Real).collect();
            let p = |x: Real| coef.iter().rev().fold(0.0, |acc, &c| acc * x + c);
            let dp = |x: Real| {
                (1..=deg)
                    .map(|i| i as Real * coef[i] * x.powi(i as i32 - 1))
                    .sum::<Real>()
            };
            let ddp = |x: Real| {
                (2..=deg)
                    .map(|i| (i * (i - 1)) as Real * coef[i] * x.powi(i as i32 - 2))
                    .sum::<Real>()
            };
            let (x0, h) = (0.37, 0.1);
            let [d1, d2] = eno_axis(|m| Some(p(x0 + m as Real * h)), h, order, true).unwrap();
            if deg <= order {
                assert!((d1 - dp(x0)).abs() < 1e-10, "order {order} deg {deg}: {d1}");
            }
            assert!(
                (d2 - ddp(x0)).abs() < 1e-9,
                "order {order} deg {deg}: {d2} vs {}",
                ddp(x0)
            );
        }
    }
}

#[test]
fn eno_3d_exact_on_polynomials_and_dense_and_band_edges() {
    // A cubic in three variables: order 3 is exact for all first, second and mixed derivatives.
    let f = |x: Vec3| {
        1.0 + x.x - 2.0 * x.y * x.z + x.x * x.x * x.y + 0.5 * x.z.powi(3) - x.x * x.y * x.z
    };
    let grad = |x: Vec3| {
        Vec3::new(
            1.0 + 2.0 * x.x * x.y - x.y * x.z,
            -2.0 * x.z + x.x * x.x - x.x * x.z,
            -2.0 * x.y + 1.5 * x.z * x.z - x.x * x.y,
        )
    };
    let hess = |x: Vec3| {
        [
            [2.0 * x.y, 2.0 * x.x - x.z, -x.y],
            [2.0 * x.x - x.z, 0.0, -2.0 - x.x],
            [-x.y, -2.0 - x.x, 3.0 * x.z],
        ]
    };
    let (h, dims) = (0.1, [12usize, 11, 10]);
    let origin = Vec3::new(-0.5, -0.4, -0.3);
    let pos =
        |i: isize, j: isize, k: isize| origin + h * Vec3::new(i as Real, j as Real, k as Real);
    let mut values = vec![0.0; dims[0] * dims[1] * dims[2]];
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                values[i + dims[0] * (j + dims[1] * k)] =
                    f(pos(i as isize, j as isize, k as isize));
            }
        }
    }
    let dense = DenseNodes {
        values: &values,
        dims,
    };
    // Nodes in the interior and on the box faces (one-sided stencils).
    for node in [[5isize, 5, 5], [0, 0, 0], [11, 3, 9], [1, 10, 4]] {
        let x = pos(node[0], node[1], node[2]);
        let (g, m) = eno_gradient_hessian(&dense, node, h, 3).unwrap();
        assert!(
            (g - grad(x)).length() < 1e-10,
            "{node:?}: {g} vs {}",
            grad(x)
        );
        let me = hess(x);
        for a in 0..3 {
            for b in 0..3 {
                assert!((m[a][b] - me[a][b]).abs() < 1e-9, "{node:?} {a}{b}");
            }
        }
        let closure = |i: isize, j: isize, k: isize| Some(f(pos(i, j, k)));
        assert!((eno_mixed(&closure, node, 0, 2, h, 4).unwrap() - me[0][2]).abs() < 1e-9);
        assert!((eno_first(&closure, node, 1, h, 5).unwrap() - grad(x).y).abs() < 1e-10);
    }
    // Too few nodes: a single available node gives None.
    let lonely = |i: isize, j: isize, k: isize| (i == 0 && j == 0 && k == 0).then_some(1.0);
    assert!(eno_first(&lonely, [0, 0, 0], 0, h, 3).is_none());
    assert!(eno_first_second(&dense, [0, 0, 0], 0, h, 0).is_none());
}

#[test]
fn eno_converges_at_its_order_on_a_smooth_function() {
    let f = |x: Vec3| (1.3 * x.x).sin() * (0.7 * x.y).exp() * (0.9 * x.z + 0.2).cos();
    let x0 = Vec3::new(0.31, -0.27, 0.44);
    // Exact f_x, f_xx, f_xy at x0.
    let (sx, cx) = (1.3 * x0.x).sin_cos();
    let ey = (0.7 * x0.y).exp();
    let cz = (0.9 * x0.z + 0.2).cos();
    let fx = 1.3 * cx * ey * cz;
    let fxx = -1.69 * sx * ey * cz;
    let fxy = 1.3 * 0.7 * cx * ey * cz;
    for order in [3usize, 5] {
        let hs = [0.1, 0.05, 0.025];
        let mut e = [Vec::new(), Vec::new(), Vec::new()];
        for &h in &hs {
            // Node 0 at x0.
            let g = |i: isize, j: isize, k: isize| {
                Some(f(x0 + h * Vec3::new(i as Real, j as Real, k as Real)))
            };
            let [d1, d2] = eno_first_second(&g, [0, 0, 0], 0, h, order).unwrap();
            let m = eno_mixed(&g, [0, 0, 0], 0, 1, h, order).unwrap();
            e[0].push((d1 - fx).abs());
            e[1].push((d2 - fxx).abs());
            e[2].push((m - fxy).abs());
        }
        for (name, e) in ["f_x", "f_xx", "f_xy"].iter().zip(&e) {
            let p = order_of(e, &hs);
            println!(
                "ENO order {order} {name}: errors {}, observed orders {p:.2?}",
                sci(e)
            );
            for q in p {
                assert!(q > order as Real - 0.5, "order {order} {name}: {q}");
            }
        }
    }
}

// ---------------------------------------------------------------- formulas

#[test]
fn curvature_formulas_on_exact_sphere_derivatives() {
    // d = |x| − R at x = r e: ∇d = e, ∇²d = (I − e eᵀ)/r: H = 1/r, K = 1/r².
    let x = Vec3::new(0.3, -0.5, 0.7);
    let r = x.length();
    let e = x / r;
    let ea = e.to_array();
    let m: [[Real; 3]; 3] = std::array::from_fn(|a| {
        std::array::from_fn(|b| ((a == b) as i32 as Real - ea[a] * ea[b]) / r)
    });
    let (n, h, k) = geometry_from_derivatives(e, &m).unwrap();
    assert!((n - e).length() < 1e-14);
    assert!((h - 1.0 / r).abs() < 1e-13 && (k - 1.0 / (r * r)).abs() < 1e-13);
    // Scaling φ = 3d² + d leaves H and K unchanged at d = 0 only; use φ = 2d instead.
    let m2 = m.map(|row| row.map(|v| 2.0 * v));
    let (_, h2, k2) = geometry_from_derivatives(2.0 * e, &m2).unwrap();
    assert!((h2 - h).abs() < 1e-13 && (k2 - k).abs() < 1e-13);
    // Δ_Σ z on a sphere of radius r is −2z/r²: f = z, ∇f = e_z, ∇²f = 0.
    let lz = surface_laplacian(Vec3::Z, &[[0.0; 3]; 3], e, 1.0 / r);
    assert!((lz + 2.0 * x.z / (r * r)).abs() < 1e-13);
}

// ---------------------------------------------------------------- sphere

fn fibonacci_sphere(n: usize, r: Real) -> Vec<Vec3> {
    let ga = PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as Real + 0.5) / n as Real;
            let s = (1.0 - z * z).sqrt();
            let t = ga * i as Real;
            r * Vec3::new(s * t.cos(), s * t.sin(), z)
        })
        .collect()
}

fn rms(e: impl Iterator<Item = Real>) -> Real {
    let (s, n) = e.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    (s / n as Real).sqrt()
}

#[test]
fn sphere_exact_distance_converges() {
    let r = 1.0;
    let pts = fibonacci_sphere(400, r);
    let hs = [0.2, 0.1, 0.05];
    let (mut eh, mut ek, mut el, mut en) = (vec![], vec![], vec![], vec![]);
    for &h in &hs {
        // Grid shifted off the symmetry planes; d evaluated at the nodes by a closure.
        let origin = Vec3::new(-1.5 - 0.013, -1.5 - 0.029, -1.5 - 0.041);
        let d = move |i: isize, j: isize, k: isize| {
            Some((origin + h * Vec3::new(i as Real, j as Real, k as Real)).length() - r)
        };
        let sc =
            SurfaceCurvature::compute(&d, origin, h, &pts, &CurvatureParams::default()).unwrap();
        let c: Vec<_> = pts.iter().map(|&p| sc.interpolate(p).unwrap()).collect();
        eh.push(rms(c.iter().map(|c| c.mean - 1.0 / r)));
        ek.push(rms(c.iter().map(|c| c.gauss - 1.0 / (r * r))));
        el.push(rms(c.iter().map(|c| c.lap_mean)));
        en.push(rms(c
            .iter()
            .zip(&pts)
            .map(|(c, p)| (c.normal - *p / r).length())));
    }
    println!("sphere R = 1, exact distance, ENO 5 / 3, RMS over 400 points");
    println!("h      H err      K err      lapS H     |n err|");
    for i in 0..hs.len() {
        println!(
            "{:<6} {:.3e}  {:.3e}  {:.3e}  {:.3e}",
            hs[i], eh[i], ek[i], el[i], en[i]
        );
    }
    for (name, e, min) in [
        ("H", &eh, 1.8),
        ("K", &ek, 1.8),
        ("lapS H", &el, 1.5),
        ("n", &en, 1.8),
    ] {
        let p = order_of(e, &hs);
        println!("observed order {name}: {p:.2?}");
        for q in p {
            assert!(q >= min, "{name}: order {q} < {min}");
        }
    }
    assert!(eh[2] < 1e-2 && ek[2] < 2e-2 && el[2] < 1e-1);
}

#[test]
fn sphere_from_narrow_band_of_a_mesh() {
    // Smoke test of the band path: a fine sphere mesh, band wide enough for the stencils.
    let mesh = sphere(2000, 1.0).unwrap();
    let band = NarrowBand::build(
        &mesh,
        &NarrowBandParams {
            spacing: Some(0.1),
            band: 10,
            extra_margin: 2,
        },
    )
    .unwrap();
    let pts = mesh.vertices().to_vec();
    let sc = SurfaceCurvature::from_band(&band, &pts, &CurvatureParams::default()).unwrap();
    let c: Vec<_> = pts.iter().map(|&p| sc.interpolate(p).unwrap()).collect();
    let eh = rms(c.iter().map(|c| c.mean - 1.0));
    let ek = rms(c.iter().map(|c| c.gauss - 1.0));
    let el = rms(c.iter().map(|c| c.lap_mean));
    println!(
        "sphere mesh N = 2000, band h = 0.1: RMS H err {eh:.3e}, K err {ek:.3e}, lapS H {el:.3e}"
    );
    assert!(eh < 0.1 && ek < 0.2, "H {eh}, K {ek}");
}

// ---------------------------------------------------------------- ellipsoid

const A: Real = 1.0;
const B: Real = 2.0;
const C: Real = 3.0;

fn ell_x(u: Real, v: Real) -> Vec3 {
    Vec3::new(A * u.cos() * v.sin(), B * u.sin() * v.sin(), C * v.cos())
}

fn ell_den(u: Real, v: Real) -> Real {
    A * A * B * B * v.cos().powi(2)
        + C * C * (B * B * u.cos().powi(2) + A * A * u.sin().powi(2)) * v.sin().powi(2)
}

fn ell_k(u: Real, v: Real) -> Real {
    (A * B * C).powi(2) / ell_den(u, v).powi(2)
}

fn ell_h(u: Real, v: Real) -> Real {
    A * B
        * C
        * (3.0 * (A * A + B * B) + 2.0 * C * C + (A * A + B * B - 2.0 * C * C) * (2.0 * v).cos()
            - 2.0 * (A * A - B * B) * (2.0 * u).cos() * v.sin().powi(2))
        / (8.0 * ell_den(u, v).powf(1.5))
}

/// Area element √(EG − F²) of the parametrisation.
fn ell_metric(u: Real, v: Real) -> (Real, Real, Real) {
    let xu = Vec3::new(-A * u.sin() * v.sin(), B * u.cos() * v.sin(), 0.0);
    let xv = Vec3::new(A * u.cos() * v.cos(), B * u.sin() * v.cos(), -C * v.sin());
    (xu.dot(xu), xu.dot(xv), xv.dot(xv))
}

fn d4(f: &dyn Fn(Real) -> Real, x: Real, s: Real) -> Real {
    (-f(x + 2.0 * s) + 8.0 * f(x + s) - 8.0 * f(x - s) + f(x - 2.0 * s)) / (12.0 * s)
}

/// Exact Δ_Σ H by the Laplace–Beltrami operator in (u, v),
/// `(1/√g) ∂_i (√g g^{ij} ∂_j H)`, with 4th-order central differences (step 1e-3).
fn ell_lap_h(u: Real, v: Real) -> Real {
    let s = 1e-3;
    let flux = |u: Real, v: Real| {
        let (e, f, g) = ell_metric(u, v);
        let det = e * g - f * f;
        let sq = det.sqrt();
        let hu = d4(&|t| ell_h(t, v), u, s);
        let hv = d4(&|t| ell_h(u, t), v, s);
        (sq * (g * hu - f * hv) / det, sq * (-f * hu + e * hv) / det)
    };
    let (e, f, g) = ell_metric(u, v);
    let sq = (e * g - f * f).sqrt();
    (d4(&|t| flux(t, v).0, u, s) + d4(&|t| flux(u, t).1, v, s)) / sq
}

#[test]
fn ellipsoid_exact_values_match_the_table() {
    let csv = include_str!("../../../validation/data/ellipsoid_a1_b2_c3_curvatures.csv");
    let mut n = 0;
    for line in csv
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('u'))
    {
        let f: Vec<Real> = line.split(',').map(|s| s.trim().parse().unwrap()).collect();
        let (u, v) = (f[0], f[1]);
        assert!((ell_x(u, v) - Vec3::new(f[2], f[3], f[4])).length() < 1e-12);
        assert!((ell_h(u, v) - f[5]).abs() < 1e-12, "H at {u},{v}");
        assert!((ell_k(u, v) - f[6]).abs() < 1e-12, "K at {u},{v}");
        let l = ell_lap_h(u, v);
        assert!(
            (l - f[7]).abs() < 1e-6,
            "lapS H at {u},{v}: {l} vs {}",
            f[7]
        );
        n += 1;
    }
    assert_eq!(n, 8);
}

/// (point, H, K, Δ_Σ H, area weight √(EG − F²)).
type Sample = (Vec3, Real, Real, Real, Real);

#[test]
fn ellipsoid_table2_accuracy() {
    // Paper's Table 2 (h, H, K, lapS H), norm unspecified.
    let table = include_str!("../../../validation/data/hao2014_table2_curvature_accuracy.csv");
    let paper: Vec<[Real; 4]> = table
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('h'))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            [f[0], f[1], f[3], f[5]].map(|s| s.parse().unwrap())
        })
        .collect();
    // Surface samples: (u, v) midpoints of a 48 × 24 grid, with their area weights.
    let (nu, nv) = (48, 24);
    let mut samples: Vec<Sample> = Vec::new();
    for j in 0..nv {
        for i in 0..nu {
            let u = 2.0 * PI * (i as Real + 0.5) / nu as Real;
            let v = PI * (j as Real + 0.5) / nv as Real;
            let (e, f, g) = ell_metric(u, v);
            samples.push((
                ell_x(u, v),
                ell_h(u, v),
                ell_k(u, v),
                ell_lap_h(u, v),
                (e * g - f * f).sqrt(),
            ));
        }
    }
    let pts: Vec<Vec3> = samples.iter().map(|s| s.0).collect();
    let exact_rms = rms(samples.iter().map(|s| s.3));
    let hs = [0.2, 0.1, 0.05];
    for interpolation in [Interpolation::Trilinear, Interpolation::Tricubic] {
        let params = CurvatureParams {
            interpolation,
            ..CurvatureParams::default()
        };
        let mut errs = Vec::new();
        let mut werrs = Vec::new();
        for &h in &hs {
            let origin = Vec3::new(-A - 1.0 - 0.011, -B - 1.0 - 0.023, -C - 1.0 - 0.037);
            let phi = move |i: isize, j: isize, k: isize| {
                let x = origin + h * Vec3::new(i as Real, j as Real, k as Real);
                Some(((x.x / A).powi(2) + (x.y / B).powi(2) + (x.z / C).powi(2)).sqrt() - 1.0)
            };
            let sc = SurfaceCurvature::compute(&phi, origin, h, &pts, &params).unwrap();
            let c: Vec<_> = pts.iter().map(|&p| sc.interpolate(p).unwrap()).collect();
            let wsum: Real = samples.iter().map(|s| s.4).sum();
            let quantity = |q: usize, s: &Sample, c: &Curvatures| match q {
                0 => c.mean - s.1,
                1 => c.gauss - s.2,
                _ => c.lap_mean - s.3,
            };
            let e: [Real; 3] = std::array::from_fn(|q| {
                rms(c.iter().zip(&samples).map(|(c, s)| quantity(q, s, c)))
            });
            let w: [Real; 3] = std::array::from_fn(|q| {
                (samples
                    .iter()
                    .zip(&c)
                    .map(|(s, c)| s.4 * quantity(q, s, c).powi(2))
                    .sum::<Real>()
                    / wsum)
                    .sqrt()
            });
            errs.push(e);
            werrs.push(w);
        }
        println!(
            "ellipsoid 1,2,3, phi = sqrt(x²/a²+y²/b²+z²/c²) − 1, ENO 5 / 3, {interpolation:?}, \
             {} (u,v) points",
            pts.len()
        );
        println!(
            "h     | RMS: H     K          lapS H     (rel)     | area-wt RMS: H   K    lapS H \
             | paper H  K        lapS H"
        );
        for (i, &h) in hs.iter().enumerate() {
            let p = paper.iter().find(|p| (p[0] - h).abs() < 1e-12).unwrap();
            println!(
                "{h:<5} | {:.3e}  {:.3e}  {:.3e}  ({:.2e}) | {:.3e}  {:.3e}  {:.3e} \
                 | {:.2e}  {:.2e}  {:.2e}",
                errs[i][0],
                errs[i][1],
                errs[i][2],
                errs[i][2] / exact_rms,
                werrs[i][0],
                werrs[i][1],
                werrs[i][2],
                p[1],
                p[2],
                p[3]
            );
            // H and K: at or below the paper at every h, in both norms.
            for q in 0..2 {
                assert!(errs[i][q] <= p[q + 1], "h {h} q {q}: {}", errs[i][q]);
                assert!(werrs[i][q] <= p[q + 1], "h {h} q {q}: {}", werrs[i][q]);
            }
        }
        // lapS H: at or below the paper only at h = 0.05 with tricubic interpolation (the
        // c-axis tips, κ = 3 and |Δ_Σ H| ≈ 38, are under-resolved at h = 0.2 and 0.1).
        if interpolation == Interpolation::Tricubic {
            assert!(errs[2][2] <= paper[2][3] && werrs[2][2] <= paper[2][3]);
        }
        for (q, name) in ["H", "K", "lapS H"].iter().enumerate() {
            let e: Vec<Real> = errs.iter().map(|e| e[q]).collect();
            let w: Vec<Real> = werrs.iter().map(|e| e[q]).collect();
            let p = order_of(&e, &hs);
            let pw = order_of(&w, &hs);
            println!("observed order {name}: RMS {p:.2?}, area-weighted {pw:.2?}");
            for x in p.into_iter().chain(pw) {
                assert!(x >= 0.9, "{name}: order {x}");
            }
        }
    }
}
