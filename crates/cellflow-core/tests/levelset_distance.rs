//! The signed distance of `cellflow_core::levelset`: point–triangle distance against
//! sampling, the hierarchy against brute force, and the narrow band of sphere and
//! ellipsoid meshes against the exact distance of the smooth surface.

use std::f64::consts::PI;
use std::time::Instant;

use cellflow_core::levelset::{
    closest_point_triangle, mean_edge_length, MeshFeature, NarrowBand, NarrowBandParams,
    SignedDistance, TriangleFeature,
};
use cellflow_core::membrane::generate::{ellipsoid, sphere};
use cellflow_core::membrane::{geometry, TriMesh};
use cellflow_core::{Real, Vec3};

/// A small deterministic generator (SplitMix64) for reproducible random points.
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn uniform(&mut self) -> Real {
        (self.next_u64() >> 11) as Real / (1u64 << 53) as Real
    }
    fn range(&mut self, lo: Real, hi: Real) -> Real {
        lo + (hi - lo) * self.uniform()
    }
    fn vec(&mut self, lo: Real, hi: Real) -> Vec3 {
        Vec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }
}

/// Generalised winding number of the closed mesh at `p` (Van Oosterom & Strackee solid
/// angles): ≈ 1 inside, ≈ 0 outside. Independent of the pseudonormal sign.
fn winding_number(mesh: &TriMesh, p: Vec3) -> Real {
    let x = mesh.vertices();
    let mut omega = 0.0;
    for t in mesh.triangles() {
        let [a, b, c] = t.map(|v| x[v as usize] - p);
        let (la, lb, lc) = (a.length(), b.length(), c.length());
        let num = a.dot(b.cross(c));
        let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
        omega += 2.0 * num.atan2(den);
    }
    omega / (4.0 * PI)
}

fn brute_force_distance(mesh: &TriMesh, p: Vec3) -> Real {
    let x = mesh.vertices();
    mesh.triangles()
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| x[v as usize]);
            closest_point_triangle(p, a, b, c).distance
        })
        .fold(Real::INFINITY, Real::min)
}

#[test]
fn point_triangle_distance_matches_sampling() {
    let mut rng = Rng(7);
    let n = 60usize; // barycentric sampling resolution
    let mut worst_gap: Real = 0.0;
    let mut seen = [0usize; 3]; // face, edge, vertex
    for tri in 0..200 {
        let a = rng.vec(-1.0, 1.0);
        let mut b = rng.vec(-1.0, 1.0);
        let mut c = rng.vec(-1.0, 1.0);
        if tri % 10 == 0 {
            // Skinny and obtuse triangles.
            b = a + 2.0 * (b - a);
            c = a + 0.5 * (b - a) + 0.05 * (c - a);
        }
        let max_edge = (b - a).length().max((c - b).length()).max((a - c).length());
        for _ in 0..20 {
            let p = rng.vec(-2.0, 2.0);
            let r = closest_point_triangle(p, a, b, c);
            assert!((r.distance - (p - r.point).length()).abs() < 1e-14);
            // The closest point lies on the triangle, in the region it names.
            match r.feature {
                TriangleFeature::Vertex(i) => {
                    seen[2] += 1;
                    assert_eq!(r.point, [a, b, c][i as usize]);
                }
                TriangleFeature::Edge(i) => {
                    seen[1] += 1;
                    let (s, e) = ([a, b, c][i as usize], [a, b, c][(i as usize + 1) % 3]);
                    let off = (r.point - s).cross(e - s).length() / (e - s).length();
                    assert!(off < 1e-12, "edge point off its edge by {off}");
                    // p − q is perpendicular to the edge.
                    assert!((p - r.point).dot(e - s).abs() < 1e-12);
                }
                TriangleFeature::Face => {
                    seen[0] += 1;
                    let nrm = (b - a).cross(c - a).normalize();
                    assert!((r.point - a).dot(nrm).abs() < 1e-12);
                    assert!((p - r.point).cross(nrm).length() < 1e-12);
                }
            }
            let mut sampled = Real::INFINITY;
            for i in 0..=n {
                for j in 0..=n - i {
                    let (u, v) = (i as Real / n as Real, j as Real / n as Real);
                    let q = a + u * (b - a) + v * (c - a);
                    sampled = sampled.min((p - q).length());
                }
            }
            // Exact is a lower bound; sampling is within one sample spacing of it.
            assert!(
                r.distance <= sampled + 1e-12,
                "exact {} > sampled {sampled}",
                r.distance
            );
            let gap = sampled - r.distance;
            assert!(gap <= max_edge / n as Real, "gap {gap} > spacing");
            worst_gap = worst_gap.max(gap / max_edge);
        }
    }
    assert!(seen.iter().all(|&s| s > 100), "regions exercised: {seen:?}");
    eprintln!("point–triangle: worst (sampled − exact)/max edge = {worst_gap:.2e} (spacing 1/{n}); regions face/edge/vertex = {seen:?}");
}

#[test]
fn bvh_nearest_equals_brute_force_and_signs_match_winding() {
    for mesh in [
        sphere(300, 1.0).unwrap(),
        ellipsoid(300, 1.0, 2.0, 3.0).unwrap(),
    ] {
        let sd = SignedDistance::new(&mesh);
        let mut rng = Rng(11);
        for k in 0..3000 {
            let p = if k % 2 == 0 {
                rng.vec(-4.0, 4.0)
            } else {
                // Near the surface: a vertex pushed along a random direction.
                let v = mesh.vertices()[(rng.next_u64() % mesh.vertex_count() as u64) as usize];
                v + 0.2 * rng.vec(-1.0, 1.0)
            };
            let brute = brute_force_distance(&mesh, p);
            let c = sd.closest(p);
            assert!(
                (c.signed_distance.abs() - brute).abs() <= 1e-13,
                "bvh {} vs brute {brute}",
                c.signed_distance
            );
            assert!(((p - c.point).length() - brute).abs() <= 1e-13);
            // Pruned query: found exactly when the surface is within the radius.
            let radius = 0.3;
            match sd.closest_within(p, radius) {
                Some(w) => assert!(
                    w.signed_distance.abs() <= radius
                        && (w.signed_distance - c.signed_distance).abs() < 1e-13
                ),
                None => assert!(brute > radius),
            }
            // The feature names the closest point.
            match c.feature {
                MeshFeature::Vertex(v) => assert_eq!(c.point, mesh.vertices()[v as usize]),
                MeshFeature::Edge(e) => {
                    let [u, v] = mesh.edges()[e as usize];
                    let (s, t) = (mesh.vertices()[u as usize], mesh.vertices()[v as usize]);
                    assert!((c.point - s).cross(t - s).length() < 1e-12);
                }
                MeshFeature::Face(t) => assert_eq!(t, c.triangle),
            }
            if brute > 1e-9 {
                let w = winding_number(&mesh, p);
                let inside = w > 0.5;
                assert!(w.abs() < 1e-9 || (w - 1.0).abs() < 1e-9, "winding {w}");
                assert_eq!(
                    c.signed_distance < 0.0,
                    inside,
                    "sign at {p:?}: d = {}",
                    c.signed_distance
                );
            }
        }
    }
}

/// Maximum over the triangles of the sphere mesh of `R − dist(0, T)`: the exact Hausdorff
/// distance between an inscribed convex sphere mesh and the sphere (its sagitta).
fn sphere_max_sagitta(mesh: &TriMesh, r: Real) -> Real {
    let x = mesh.vertices();
    mesh.triangles()
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| x[v as usize]);
            r - closest_point_triangle(Vec3::ZERO, a, b, c).distance
        })
        .fold(0.0, Real::max)
}

/// Checks that the band holds exactly the nodes with `|d| ≤ band·h`, on random box nodes.
fn check_band_membership(mesh: &TriMesh, nb: &NarrowBand, samples: usize) {
    let sd = SignedDistance::new(mesh);
    let dims = nb.dims();
    let mut rng = Rng(5);
    let mut hits = 0;
    for _ in 0..samples {
        let ijk: [usize; 3] = std::array::from_fn(|a| (rng.next_u64() % dims[a] as u64) as usize);
        let d = sd.signed_distance(nb.node_position(ijk));
        match nb.get(ijk) {
            Some(v) => {
                hits += 1;
                assert_eq!(v, d);
                assert!(d.abs() <= nb.half_width());
            }
            None => assert!(
                d.abs() > nb.half_width(),
                "node {ijk:?} with d = {d} missing"
            ),
        }
    }
    assert!(hits > 0);
}

/// Band nodes expected: a shell of thickness `2·band·h` over the area, `2·band·A/h²`.
fn check_band_count(mesh: &TriMesh, nb: &NarrowBand) -> Real {
    let area = geometry::area(mesh, mesh.vertices());
    let h = nb.spacing();
    let expected = 2.0 * nb.band() as Real * area / (h * h);
    let ratio = nb.len() as Real / expected;
    assert!(
        (0.85..1.2).contains(&ratio),
        "band nodes {} vs 2·band·A/h² = {expected:.0}",
        nb.len()
    );
    assert!(
        (nb.len() as u64) * 3 < nb.box_node_count(),
        "band {} not far below the box {}",
        nb.len(),
        nb.box_node_count()
    );
    ratio
}

#[test]
fn sphere_band_matches_exact_distance_and_converges() {
    let mut errors = Vec::new();
    for n in [2000usize, 8000] {
        let mesh = sphere(n, 1.0).unwrap();
        let params = NarrowBandParams::default();
        let t0 = Instant::now();
        let nb = NarrowBand::build(&mesh, &params).unwrap();
        let build = t0.elapsed();
        assert_eq!(nb.spacing(), mean_edge_length(&mesh));
        let sag = sphere_max_sagitta(&mesh, 1.0);
        let mut max_err: Real = 0.0;
        let mut shell = 0usize;
        for (ijk, d) in nb.iter() {
            let p = nb.node_position(ijk);
            let exact = p.length() - 1.0;
            let err = d - exact;
            // The mesh is inscribed in the sphere: 0 ≤ d_mesh − d_sphere ≤ sagitta.
            assert!(
                err >= -1e-12 && err <= 1.5 * sag,
                "N = {n}: d = {d}, |x| − 1 = {exact}, sagitta {sag}"
            );
            max_err = max_err.max(err.abs());
            // Sign: by the sphere away from the sagitta shell, by the winding number in it.
            let inside = if exact > 1e-12 {
                false
            } else if exact < -sag - 1e-12 {
                true
            } else {
                shell += 1;
                winding_number(&mesh, p) > 0.5
            };
            assert_eq!(d < 0.0, inside, "N = {n}: sign at {p:?}, d = {d}");
        }
        let ratio = check_band_count(&mesh, &nb);
        check_band_membership(&mesh, &nb, 20_000);
        eprintln!(
            "sphere N = {n}: h = {:.4}, band nodes {} (box {}, {:.2} × 2·band·A/h²), max |d − (|x| − 1)| = {max_err:.3e}, max sagitta = {sag:.3e} (ratio {:.3}), shell nodes {shell}, build {:.1} ms",
            nb.spacing(),
            nb.len(),
            nb.box_node_count(),
            ratio,
            max_err / sag,
            build.as_secs_f64() * 1e3
        );
        errors.push(max_err);
    }
    // Second order in the edge length: 4× the vertices → ≈ 4× smaller.
    assert!(
        errors[1] < 0.4 * errors[0],
        "errors {errors:?} do not fall with N"
    );
}

/// Exact signed distance to the ellipsoid `Σ (xᵢ/aᵢ)² = 1` (negative inside), from the
/// Lagrange condition `yᵢ = aᵢ² xᵢ / (aᵢ² + t)`, `F(t) = Σ (aᵢ xᵢ / (aᵢ² + t))² − 1 = 0`
/// solved by bisection on the branch `t > −min aᵢ²` (Eberly, "Distance from a point to an
/// ellipse, an ellipsoid, or a hyperellipsoid"). Axes must be sorted increasingly.
fn ellipsoid_signed_distance(p: Vec3, ax: [Real; 3]) -> Real {
    let x = p.to_array();
    let g: Real = (0..3).map(|i| (x[i] / ax[i]).powi(2)).sum();
    let f = |t: Real| -> Real {
        (0..3)
            .map(|i| (ax[i] * x[i] / (ax[i] * ax[i] + t)).powi(2))
            .sum::<Real>()
            - 1.0
    };
    let a0 = ax[0] * ax[0];
    let closest = |t: Real| -> Vec3 {
        Vec3::from_array(std::array::from_fn(|i| {
            ax[i] * ax[i] * x[i] / (ax[i] * ax[i] + t)
        }))
    };
    let (mut lo, mut hi) = if g >= 1.0 {
        (0.0, ax[2] * p.length() + 1.0)
    } else {
        (-a0, 0.0)
    };
    let y = if g < 1.0 && f(-a0 * (1.0 - 1e-13)) <= 0.0 {
        // Degenerate interior case (x₀ ≈ 0): the root sits at t = −a₀².
        let mut y = [0.0; 3];
        for i in 1..3 {
            y[i] = ax[i] * ax[i] * x[i] / (ax[i] * ax[i] - a0);
        }
        let rest = 1.0 - (y[1] / ax[1]).powi(2) - (y[2] / ax[2]).powi(2);
        y[0] = ax[0] * rest.max(0.0).sqrt() * if x[0] < 0.0 { -1.0 } else { 1.0 };
        Vec3::from_array(y)
    } else {
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if f(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        closest(0.5 * (lo + hi))
    };
    let d = (p - y).length();
    if g < 1.0 {
        -d
    } else {
        d
    }
}

#[test]
fn ellipsoid_reference_distance_is_exact() {
    let ax = [1.0, 2.0, 3.0];
    // Points on the axes and a check that the closest point is on the surface and normal.
    assert!((ellipsoid_signed_distance(Vec3::new(2.0, 0.0, 0.0), ax) - 1.0).abs() < 1e-12);
    assert!((ellipsoid_signed_distance(Vec3::new(0.0, 0.0, 4.0), ax) - 1.0).abs() < 1e-12);

    assert!((ellipsoid_signed_distance(Vec3::new(0.5, 0.0, 0.0), ax) + 0.5).abs() < 1e-12);
    // Against dense sampling of the surface.
    let mut rng = Rng(3);
    for _ in 0..20 {
        let p = rng.vec(-3.5, 3.5);
        let d = ellipsoid_signed_distance(p, ax);
        let mut best = Real::INFINITY;
        let m = 400;
        for i in 0..=m {
            let th = PI * i as Real / m as Real;
            for j in 0..2 * m {
                let ph = PI * j as Real / m as Real;
                let y = Vec3::new(
                    ax[0] * th.sin() * ph.cos(),
                    ax[1] * th.sin() * ph.sin(),
                    ax[2] * th.cos(),
                );
                best = best.min((p - y).length());
            }
        }
        assert!(
            d.abs() <= best + 1e-12 && best - d.abs() < 2e-3,
            "d = {d}, sampled {best}"
        );
    }
}

#[test]
fn ellipsoid_band_matches_exact_distance() {
    let ax = [1.0, 2.0, 3.0];
    let mut errors = Vec::new();
    for n in [2000usize, 8000] {
        let mesh = ellipsoid(n, ax[0], ax[1], ax[2]).unwrap();
        let t0 = Instant::now();
        let nb = NarrowBand::build(&mesh, &NarrowBandParams::default()).unwrap();
        let build = t0.elapsed();
        let sd = SignedDistance::new(&mesh);
        // Hausdorff distance mesh ↔ ellipsoid, estimated both ways: mesh → surface on 10
        // barycentric samples per triangle; surface → mesh on the vertices of a finer mesh
        // of the same ellipsoid (which lie on the surface).
        let x = mesh.vertices();
        let bary = [
            [1.0 / 3.0, 1.0 / 3.0],
            [0.5, 0.0],
            [0.0, 0.5],
            [0.5, 0.5],
            [0.25, 0.25],
            [0.5, 0.25],
            [0.25, 0.5],
            [0.125, 0.125],
            [0.75, 0.125],
            [0.125, 0.75],
        ];
        let mut to_surface: Real = 0.0;
        for t in mesh.triangles() {
            let [a, b, c] = t.map(|v| x[v as usize]);
            for [u, v] in bary {
                let q = a + u * (b - a) + v * (c - a);
                to_surface = to_surface.max(ellipsoid_signed_distance(q, ax).abs());
            }
        }
        let fine = ellipsoid(4 * n, ax[0], ax[1], ax[2]).unwrap();
        let to_mesh = fine
            .vertices()
            .iter()
            .map(|&y| sd.signed_distance(y).abs())
            .fold(0.0, Real::max);
        let hausdorff = to_surface.max(to_mesh);
        let tol = 1.5 * hausdorff;
        let mut max_err: Real = 0.0;
        let mut shell = 0usize;
        for (ijk, d) in nb.iter() {
            let p = nb.node_position(ijk);
            let exact = ellipsoid_signed_distance(p, ax);
            let err = (d - exact).abs();
            assert!(
                err <= tol,
                "N = {n}: d = {d}, exact {exact}, tolerance {tol}"
            );
            max_err = max_err.max(err);
            let inside = if exact.abs() > tol {
                exact < 0.0
            } else {
                shell += 1;
                winding_number(&mesh, p) > 0.5
            };
            assert_eq!(
                d < 0.0,
                inside,
                "N = {n}: sign at {p:?}, d = {d}, exact {exact}"
            );
        }
        let ratio = check_band_count(&mesh, &nb);
        check_band_membership(&mesh, &nb, 20_000);
        eprintln!(
            "ellipsoid 1,2,3 N = {n}: h = {:.4}, band nodes {} (box {}, {:.2} × 2·band·A/h²), max |d − d_exact| = {max_err:.3e}, Hausdorff ≈ {hausdorff:.3e} (mesh→surface {to_surface:.3e}, surface→mesh {to_mesh:.3e}; ratio {:.3}), shell nodes {shell}, build {:.1} ms",
            nb.spacing(),
            nb.len(),
            nb.box_node_count(),
            ratio,
            max_err / hausdorff,
            build.as_secs_f64() * 1e3
        );
        errors.push(max_err);
    }
    assert!(
        errors[1] < 0.5 * errors[0],
        "errors {errors:?} do not fall with N"
    );
}

#[test]
fn bad_parameters_are_rejected() {
    let mesh = sphere(100, 1.0).unwrap();
    for params in [
        NarrowBandParams {
            spacing: Some(0.0),
            ..Default::default()
        },
        NarrowBandParams {
            spacing: Some(Real::NAN),
            ..Default::default()
        },
        NarrowBandParams {
            band: 0,
            ..Default::default()
        },
        NarrowBandParams {
            spacing: Some(1e-9),
            ..Default::default()
        },
    ] {
        assert!(
            NarrowBand::build(&mesh, &params).is_err(),
            "{params:?} accepted"
        );
    }
    // A coarse grid still gives a valid band.
    let nb = NarrowBand::build(
        &mesh,
        &NarrowBandParams {
            spacing: Some(0.5),
            band: 1,
            extra_margin: 0,
        },
    )
    .unwrap();
    assert!(!nb.is_empty());
    for (_, d) in nb.iter() {
        assert!(d.abs() <= 0.5);
    }
}

#[test]
fn band_is_sparse_at_fine_spacing() {
    // h = 0.02 on the unit sphere: the band is a thin shell, a small fraction of the box.
    let mesh = sphere(2000, 1.0).unwrap();
    let params = NarrowBandParams {
        spacing: Some(0.02),
        ..Default::default()
    };
    let t0 = Instant::now();
    let nb = NarrowBand::build(&mesh, &params).unwrap();
    let build = t0.elapsed();
    let ratio = check_band_count(&mesh, &nb);
    assert!(nb.len() as u64 * 5 < nb.box_node_count());
    let sag = sphere_max_sagitta(&mesh, 1.0);
    for (ijk, d) in nb.iter() {
        let err = d - (nb.node_position(ijk).length() - 1.0);
        assert!(err >= -1e-12 && err <= 1.5 * sag);
    }
    check_band_membership(&mesh, &nb, 20_000);
    eprintln!(
        "sphere N = 2000, h = 0.02: band nodes {} ({ratio:.2} × 2·band·A/h²), box {} ({:.1}×), build {:.1} ms",
        nb.len(),
        nb.box_node_count(),
        nb.box_node_count() as Real / nb.len() as Real,
        build.as_secs_f64() * 1e3
    );
}

/// The distance to the smooth surface of vertex patches through a sphere mesh's vertices
/// converges to the exact `|p| − 1` at the order of the patches' fit: a height function
/// of degree `p` fits the surface to `O(e^(p+1))`, so the RMS error over points within
/// 0.05 of the sphere falls at order ≥ 5 (quartic) and ≥ 7 (sextic) in the mean edge `e`.
/// Measured (release): 6.53, 5.81 and 8.52, 8.02 (the sphere's symmetric meshes do better
/// than the general bound). Asserted: order ≥ 4 and ≥ 6 over N = 500, 2000, 8000, and the
/// sextic more accurate than the quartic at every N.
#[test]
fn smooth_surface_distance_converges_at_the_patch_degree() {
    use cellflow_core::levelset::patch::{PatchDegree, SmoothSurface};
    let mut rng = Rng(7);
    let points: Vec<Vec3> = (0..4000)
        .map(|_| {
            let d = loop {
                let v = rng.vec(-1.0, 1.0);
                if v.length() > 0.1 && v.length() <= 1.0 {
                    break v.normalize();
                }
            };
            d * (1.0 + rng.range(-0.05, 0.05))
        })
        .collect();
    let ns = [500usize, 2000, 8000];
    let mut table = vec![];
    for degree in [PatchDegree::Quartic, PatchDegree::Sextic] {
        let (mut es, mut errs) = (vec![], vec![]);
        for &n in &ns {
            let mesh = sphere(n, 1.0).unwrap();
            let s = SmoothSurface::with_degree(&mesh, mesh.vertices(), degree);
            let e2: Real = points
                .iter()
                .map(|&p| (s.signed_distance_within(p, 1.0).unwrap() - (p.length() - 1.0)).powi(2))
                .sum();
            es.push(mean_edge_length(&mesh));
            errs.push((e2 / points.len() as Real).sqrt());
        }
        let orders: Vec<Real> = (0..2)
            .map(|k| (errs[k] / errs[k + 1]).ln() / (es[k] / es[k + 1]).ln())
            .collect();
        table.push((degree, es, errs, orders));
    }
    let msg: String = table
        .iter()
        .map(|(d, es, errs, o)| {
            let errs: Vec<String> = errs.iter().map(|e| format!("{e:.2e}")).collect();
            format!("{d:?}: mean edges {es:.3?}, RMS errors {errs:?}, orders {o:.2?}\n")
        })
        .collect();
    println!("{msg}");
    for (degree, _, _, orders) in &table {
        let min = if *degree == PatchDegree::Quartic {
            4.0
        } else {
            6.0
        };
        assert!(orders.iter().all(|&o| o >= min), "{degree:?}: {msg}");
    }
    for k in 0..ns.len() {
        assert!(table[1].2[k] < table[0].2[k], "{msg}");
    }
}

/// A patch's Newton iteration can converge to a stationary point of the polynomial far from
/// the vertex (inside thin or strongly deformed cells): before the closest point of a patch
/// was required to lie within 2s of the mesh's, the smooth distance reached 1.5e8 on
/// these thin spheroids where the mesh distance is below 0.6 (and 7237 µm against −1.04 µm
/// inside a stretched RBC, which stopped the level-set bending with "too few band nodes").
/// Now the difference is bounded by the patch scale and a possible sign flip (measured
/// 1.23–1.39 on a 40³ grid of points); asserted < 2 for both patch degrees.
#[test]
fn smooth_distance_ignores_far_stationary_points_of_the_patches() {
    use cellflow_core::levelset::patch::{PatchDegree, SmoothSurface};
    for (n, c) in [(500usize, 0.15), (2000, 0.1)] {
        let mesh = ellipsoid(n, 1.0, 1.0, c).unwrap();
        let sd = SignedDistance::new(&mesh);
        for degree in [PatchDegree::Quartic, PatchDegree::Sextic] {
            let s = SmoothSurface::with_degree(&mesh, mesh.vertices(), degree);
            let m = 40;
            let mut worst: Real = 0.0;
            for k in 0..m {
                for j in 0..m {
                    for i in 0..m {
                        let f = |q: usize, lo: Real, len: Real| lo + len * q as Real / m as Real;
                        let p = Vec3::new(f(i, -1.5, 3.0), f(j, -1.5, 3.0), f(k, -0.6, 1.2));
                        if let (Some(a), Some(b)) =
                            (s.signed_distance_within(p, 0.6), sd.closest_within(p, 0.6))
                        {
                            worst = worst.max((a - b.signed_distance).abs());
                        }
                    }
                }
            }
            println!("N = {n}, c = {c}, {degree:?}: max |d_smooth − d_mesh| = {worst:.3e}");
            assert!(worst < 2.0, "N = {n}, c = {c}, {degree:?}: {worst}");
        }
    }
}
