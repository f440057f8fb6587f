//! Mesh generation and validation: the generators hit any vertex count and produce valid
//! meshes of good quality with the right area and volume; geometry is consistent; bad
//! meshes are rejected with an error naming the offending element, never a panic.

use cellflow_core::membrane::generate::{self, EvansFung, MeshQuality};
use cellflow_core::membrane::geometry;
use cellflow_core::membrane::{MeshError, TriMesh};
use cellflow_core::{Real, Vec3};
use std::f64::consts::PI;

#[test]
fn generators_hit_exact_vertex_counts() {
    for n in [4usize, 5, 12, 50, 100, 333, 500, 1000, 1234, 5000] {
        for mesh in [
            generate::sphere(n, 1.0),
            generate::ellipsoid(n, 1.0, 2.0, 3.0),
            generate::oblate_spheroid(n, 1.0, 0.47),
            generate::evans_fung_rbc(n, EvansFung::default()),
        ] {
            let m = mesh.expect("generated");
            assert_eq!(m.vertex_count(), n);
            assert_eq!(m.triangle_count(), 2 * n - 4);
            assert_eq!(m.edge_count(), 3 * n - 6);
        }
    }
    assert!(generate::sphere(3, 1.0).is_err());
    assert!(generate::sphere(100, -1.0).is_err());
    assert!(generate::ellipsoid(100, 1.0, Real::NAN, 1.0).is_err());
    assert!(generate::oblate_spheroid(100, 1.0, 1.5).is_err());
}

#[test]
fn generated_meshes_have_good_quality() {
    for n in [500usize, 2000, 5000] {
        let cases = [
            ("sphere", generate::sphere(n, 1.0).unwrap(), 40.0, 2.0),
            (
                "oblate",
                generate::oblate_spheroid(n, 1.0, 0.47).unwrap(),
                40.0,
                2.0,
            ),
            (
                "rbc",
                generate::evans_fung_rbc(n, EvansFung::default()).unwrap(),
                40.0,
                2.0,
            ),
            (
                "ellipsoid 1,2,3",
                generate::ellipsoid(n, 1.0, 2.0, 3.0).unwrap(),
                30.0,
                3.0,
            ),
        ];
        for (name, m, min_angle, spread) in cases {
            let q = MeshQuality::of(&m);
            eprintln!("{name} N = {n}:\n{q}");
            assert!(
                q.min_angle_deg >= min_angle,
                "{name}: min angle {}",
                q.min_angle_deg
            );
            assert!(q.edge_max / q.edge_min <= spread, "{name}: edge spread");
            assert!(q
                .valence_histogram
                .iter()
                .all(|&(v, _)| (4..=8).contains(&v)));
        }
    }
}

#[test]
fn evans_fung_area_and_volume_converge_to_134_and_94() {
    // Exact values of the Evans–Fung shape (formulas.md §5): 134.09 µm², 94.09 µm³.
    let (a_exact, v_exact) = (134.09, 94.09);
    let mut prev = Real::INFINITY;
    for n in [500usize, 2000, 5000, 20000] {
        let m = generate::evans_fung_rbc(n, EvansFung::default()).unwrap();
        let (a, v) = (
            geometry::area(&m, m.vertices()),
            geometry::volume(&m, m.vertices()),
        );
        let q = MeshQuality::of(&m);
        eprintln!(
            "RBC N = {n}: area {a:.3} µm², volume {v:.3} µm³, reduced volume {:.4}",
            q.reduced_volume
        );
        let err = (a / a_exact - 1.0).abs() + (v / v_exact - 1.0).abs();
        assert!(err < prev, "area/volume error does not decrease");
        prev = err;
        if n >= 5000 {
            assert!((a / a_exact - 1.0).abs() < 0.005 && (v / v_exact - 1.0).abs() < 0.005);
            assert!((134.0..=135.0).contains(&(a + 0.1)), "area {a}");
            assert!((93.5..=94.5).contains(&v), "volume {v}");
        }
    }
}

#[test]
fn sphere_and_spheroid_geometry() {
    let m = generate::sphere(5000, 2.0).unwrap();
    let x = m.vertices();
    let a = geometry::area(&m, x);
    let v = geometry::volume(&m, x);
    assert!((a / (16.0 * PI) - 1.0).abs() < 2e-3, "area {a}");
    assert!((v / (32.0 / 3.0 * PI) - 1.0).abs() < 3e-3, "volume {v}");
    let bary: Real = geometry::vertex_areas_barycentric(&m, x).iter().sum();
    let voronoi: Real = geometry::vertex_areas_mixed_voronoi(&m, x).iter().sum();
    assert!((bary / a - 1.0).abs() < 1e-12 && (voronoi / a - 1.0).abs() < 1e-12);
    let theta = geometry::dihedral_angles(&m, x);
    assert!(
        theta.iter().all(|&t| t > 0.0),
        "a convex mesh has positive dihedral angles"
    );
    let normals = geometry::vertex_normals(&m, x);
    assert!(normals
        .iter()
        .zip(x)
        .all(|(nn, p)| nn.dot(p.normalize()) > 0.99));
    let o = generate::oblate_spheroid(2000, 1.5, 0.47).unwrap();
    let (ext_x, ext_z) = extents(o.vertices());
    assert!(
        (ext_z / ext_x - 0.47).abs() < 0.01,
        "aspect {}",
        ext_z / ext_x
    );
    let rbc = generate::evans_fung_rbc(2000, EvansFung::default()).unwrap();
    let (dx, dz) = extents(rbc.vertices());
    assert!(
        (dx - 7.82).abs() < 0.05 && (dz - 2.566).abs() < 0.05,
        "RBC {dx} × {dz}"
    );
}

fn extents(x: &[Vec3]) -> (Real, Real) {
    let f = |k: usize| {
        let (lo, hi) = x.iter().fold((1e9, -1e9), |(a, b): (Real, Real), p| {
            (a.min(p[k]), b.max(p[k]))
        });
        hi - lo
    };
    (f(0), f(2))
}

#[test]
fn generation_of_5000_vertices_is_fast() {
    let t = std::time::Instant::now();
    let _ = generate::evans_fung_rbc(5000, EvansFung::default()).unwrap();
    let rbc = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let _ = generate::sphere(5000, 1.0).unwrap();
    let sphere = t.elapsed().as_secs_f64();
    eprintln!("N = 5000: RBC {rbc:.3} s, sphere {sphere:.3} s");
    // Generous bound for a shared machine; the release build is faster still.
    assert!(rbc < 2.0 && sphere < 2.0);
}

fn sphere_parts(n: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    generate::sphere(n, 1.0).unwrap().into_parts()
}

#[test]
fn open_mesh_is_rejected() {
    let (v, mut t) = sphere_parts(50);
    t.pop();
    let e = TriMesh::new(v, t).unwrap_err();
    assert!(matches!(e, MeshError::OpenEdge { .. }), "{e}");
    assert!(e.to_string().contains("open"), "{e}");
}

#[test]
fn non_manifold_edge_is_rejected() {
    let (mut v, mut t) = sphere_parts(50);
    let [a, b, _] = t[0];
    v.push(Vec3::new(3.0, 3.0, 3.0));
    t.push([b, a, (v.len() - 1) as u32]);
    let e = TriMesh::new(v, t).unwrap_err();
    assert!(
        matches!(e, MeshError::NonManifoldEdge { count: 3, .. }),
        "{e}"
    );
}

#[test]
fn inconsistent_orientation_is_rejected() {
    let (v, mut t) = sphere_parts(50);
    t[7].swap(0, 1);
    let e = TriMesh::new(v, t).unwrap_err();
    assert!(
        matches!(e, MeshError::InconsistentOrientation { .. }),
        "{e}"
    );
}

#[test]
fn inverted_mesh_is_rejected() {
    let (v, mut t) = sphere_parts(50);
    t.iter_mut().for_each(|tri| tri.swap(0, 1));
    let e = TriMesh::new(v, t).unwrap_err();
    assert!(matches!(e, MeshError::InvertedOrientation { .. }), "{e}");
}

#[test]
fn degenerate_triangles_are_rejected() {
    let (v, mut t) = sphere_parts(50);
    t[3][1] = t[3][0];
    let e = TriMesh::new(v, t).unwrap_err();
    assert!(
        matches!(e, MeshError::DegenerateTriangle { triangle: 3, .. }),
        "{e}"
    );
    // Zero area: move a vertex onto the line through two others of one of its triangles.
    let (mut v, t) = sphere_parts(50);
    let [a, b, c] = t[0];
    v[c as usize] = 0.5 * (v[a as usize] + v[b as usize]);
    let e = TriMesh::new(v, t).unwrap_err();
    assert!(matches!(e, MeshError::DegenerateTriangle { .. }), "{e}");
}

#[test]
fn non_finite_and_out_of_range_input_is_rejected() {
    let (mut v, t) = sphere_parts(50);
    v[17].y = Real::NAN;
    let e = TriMesh::new(v, t).unwrap_err();
    assert_eq!(
        std::mem::discriminant(&e),
        std::mem::discriminant(&MeshError::NonFiniteCoordinate {
            vertex: 0,
            position: [0.0; 3]
        })
    );
    assert!(e.to_string().contains("vertex 17"), "{e}");
    let (mut v, t) = sphere_parts(50);
    v[2].x = Real::INFINITY;
    assert!(matches!(
        TriMesh::new(v, t),
        Err(MeshError::NonFiniteCoordinate { vertex: 2, .. })
    ));
    let (v, mut t) = sphere_parts(50);
    t[5][2] = 999;
    assert!(matches!(
        TriMesh::new(v, t),
        Err(MeshError::IndexOutOfRange {
            triangle: 5,
            index: 999,
            count: 50
        })
    ));
    let (mut v, t) = sphere_parts(50);
    v.push(Vec3::ZERO);
    assert!(matches!(
        TriMesh::new(v, t),
        Err(MeshError::IsolatedVertex { vertex: 50 })
    ));
    assert!(matches!(
        TriMesh::new(vec![], vec![]),
        Err(MeshError::Empty { .. })
    ));
    let m = generate::sphere(50, 1.0).unwrap();
    assert!(matches!(
        m.with_positions(vec![Vec3::ZERO; 3]),
        Err(MeshError::LengthMismatch { .. })
    ));
}

#[test]
fn disconnected_pinched_and_toroidal_meshes_are_rejected() {
    // Two spheres.
    let (mut v, mut t) = sphere_parts(30);
    let (v2, t2) = sphere_parts(30);
    let off = v.len() as u32;
    v.extend(v2.iter().map(|p| *p + Vec3::new(5.0, 0.0, 0.0)));
    t.extend(t2.iter().map(|tri| tri.map(|i| i + off)));
    assert!(matches!(
        TriMesh::new(v, t),
        Err(MeshError::Disconnected { components: 2 })
    ));
    // Two tetrahedra sharing one vertex (a pinch point).
    let v = vec![
        Vec3::ZERO,
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(-1.0, 0.0, 0.0),
        Vec3::new(0.0, -1.0, 0.0),
        Vec3::new(0.0, 0.0, -1.0),
    ];
    let tet = |a: u32, b: u32, c: u32, d: u32| vec![[a, c, b], [a, b, d], [a, d, c], [b, c, d]];
    let mut t = tet(0, 1, 2, 3);
    t.extend(tet(0, 4, 5, 6));
    let e = TriMesh::new(v, t).unwrap_err();
    assert!(
        matches!(e, MeshError::NonManifoldVertex { vertex: 0, .. }),
        "{e}"
    );
    // A torus (genus 1).
    let (nu, nv) = (12usize, 8usize);
    let mut v = vec![];
    for i in 0..nu {
        for j in 0..nv {
            let (u, w) = (
                2.0 * PI * i as Real / nu as Real,
                2.0 * PI * j as Real / nv as Real,
            );
            v.push(Vec3::new(
                (2.0 + 0.7 * w.cos()) * u.cos(),
                (2.0 + 0.7 * w.cos()) * u.sin(),
                0.7 * w.sin(),
            ));
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + (j % nv)) as u32;
    let mut t = vec![];
    for i in 0..nu {
        for j in 0..nv {
            t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    let e = TriMesh::new(v, t).unwrap_err();
    assert!(
        matches!(e, MeshError::NotGenusZero { genus: 1, euler: 0 }),
        "{e}"
    );
}

/// Fedosov's form of the Evans–Fung profile (SPEC §2) equals the tabulated Evans–Fung
/// profile (`validation/data/evans_fung_shape.csv`, R0 = 3.91 µm form of formulas.md §5), and
/// the generated RBC vertices lie on it.
#[test]
fn evans_fung_profile_matches_the_tabulated_shape() {
    const CSV: &str = include_str!("../../../validation/data/evans_fung_shape.csv");
    let ef = EvansFung::default();
    let mut rows = 0;
    for line in CSV
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('r'))
    {
        let v: Vec<Real> = line.split(',').map(|s| s.trim().parse().unwrap()).collect();
        let (r, z) = (v[0], v[1]);
        // The tabulated values are rounded to 6 decimals.
        assert!(
            (ef.half_thickness(r) - z).abs() < 2e-3 * z.max(0.05) + 1e-6,
            "r = {r}: {} vs {z}",
            ef.half_thickness(r)
        );
        rows += 1;
    }
    assert!(rows > 10);
    let m = generate::evans_fung_rbc(2000, ef).unwrap();
    for p in m.vertices() {
        let rho = (p.x * p.x + p.y * p.y).sqrt();
        // Vertices are projected onto the surface by bisection along rays (60 halvings).
        assert!(
            (p.z.abs() - ef.half_thickness(rho)).abs() < 1e-9,
            "vertex {p} off the surface"
        );
    }
}
