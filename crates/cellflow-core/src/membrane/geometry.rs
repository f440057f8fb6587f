//! Geometry of a triangulated surface: areas, normals, enclosed volume, vertex areas,
//! dihedral angles.
//!
//! Conventions (SPEC §2): a triangle `(a, b, c)` is counter-clockwise seen from outside; its
//! area vector is `½ (b − a) × (c − a)` (outward). The enclosed volume follows from the
//! divergence theorem, `V = ⅓ ∮ x·n dA = (1/6) Σ_t a·(b × c)`, exact for the polyhedron.
//!
//! Vertex areas:
//! * barycentric: `Aᵢ = ⅓ Σ_{t∋i} S_t` (the area the Jülicher bending energy uses);
//! * mixed Voronoi (Meyer, Desbrun, Schröder & Barr 2003): for a non-obtuse triangle the
//!   Voronoi share `⅛ (|x_i − x_j|² cot γ_k + |x_i − x_k|² cot γ_j)`; for an obtuse triangle
//!   `S_t/2` at the obtuse vertex and `S_t/4` at the others. Both partitions sum to the
//!   total area.
//!
//! Dihedral angle of the edge `[a, b, c, d]` (triangles `(a,b,c)` and `(b,a,d)`): the signed
//! angle between the two outward normals `n₁ = (b−a)×(c−a)`, `n₂ = (a−b)×(d−b)`,
//! `θ = atan2((n₁ × n₂)·ê, n₁·n₂)` with `ê = (b−a)/|b−a|`; `θ > 0` where the surface is
//! convex (on a sphere `θ ≈ ℓ_dual/R`), `θ = 0` when flat.
//!
//! Every routine takes the mesh topology and an explicit position array (one `Vec3` per
//! vertex), so it applies to deformed states. Lengths are in whatever unit the positions
//! are (µm in the membrane code).

use super::mesh::TriMesh;
use crate::real::{Real, Vec3};

/// Area of the triangle `(a, b, c)`.
#[inline]
pub fn triangle_area(a: Vec3, b: Vec3, c: Vec3) -> Real {
    0.5 * (b - a).cross(c - a).length()
}

/// Unit outward normal of the triangle `(a, b, c)` (zero for a degenerate triangle).
#[inline]
pub fn triangle_normal(a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    (b - a).cross(c - a).normalize_or_zero()
}

/// Signed dihedral angle at the edge `a → b` between the triangles `(a, b, c)` and
/// `(b, a, d)`; positive where convex.
#[inline]
pub fn dihedral_angle(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> Real {
    let e = b - a;
    let n1 = e.cross(c - a);
    let n2 = (a - b).cross(d - b);
    let s = n1.cross(n2).dot(e) / e.length();
    s.atan2(n1.dot(n2))
}

/// Total area `S = Σ_t S_t`.
pub fn area(mesh: &TriMesh, x: &[Vec3]) -> Real {
    mesh.triangles()
        .iter()
        .map(|&[a, b, c]| triangle_area(x[a as usize], x[b as usize], x[c as usize]))
        .sum()
}

/// Enclosed volume `V = (1/6) Σ_t a·(b × c)` (positive for outward orientation).
pub fn volume(mesh: &TriMesh, x: &[Vec3]) -> Real {
    mesh.triangles()
        .iter()
        .map(|&[a, b, c]| x[a as usize].dot(x[b as usize].cross(x[c as usize])))
        .sum::<Real>()
        / 6.0
}

/// Reduced volume `v = 6√π V / S^{3/2}` (1 for a sphere; ≈ 0.64 for the Evans–Fung RBC).
pub fn reduced_volume(mesh: &TriMesh, x: &[Vec3]) -> Real {
    let s = area(mesh, x);
    6.0 * std::f64::consts::PI.sqrt() * volume(mesh, x) / s.powf(1.5)
}

/// Per-triangle areas.
pub fn triangle_areas(mesh: &TriMesh, x: &[Vec3]) -> Vec<Real> {
    mesh.triangles()
        .iter()
        .map(|&[a, b, c]| triangle_area(x[a as usize], x[b as usize], x[c as usize]))
        .collect()
}

/// Per-triangle unit outward normals.
pub fn triangle_normals(mesh: &TriMesh, x: &[Vec3]) -> Vec<Vec3> {
    mesh.triangles()
        .iter()
        .map(|&[a, b, c]| triangle_normal(x[a as usize], x[b as usize], x[c as usize]))
        .collect()
}

/// Area-weighted unit vertex normals.
pub fn vertex_normals(mesh: &TriMesh, x: &[Vec3]) -> Vec<Vec3> {
    let mut n = vec![Vec3::ZERO; x.len()];
    for &[a, b, c] in mesh.triangles() {
        let w = (x[b as usize] - x[a as usize]).cross(x[c as usize] - x[a as usize]);
        n[a as usize] += w;
        n[b as usize] += w;
        n[c as usize] += w;
    }
    for v in &mut n {
        *v = v.normalize_or_zero();
    }
    n
}

/// Barycentric vertex areas `Aᵢ = ⅓ Σ_{t∋i} S_t`.
pub fn vertex_areas_barycentric(mesh: &TriMesh, x: &[Vec3]) -> Vec<Real> {
    let mut area = vec![0.0; x.len()];
    for &[a, b, c] in mesh.triangles() {
        let s = triangle_area(x[a as usize], x[b as usize], x[c as usize]) / 3.0;
        area[a as usize] += s;
        area[b as usize] += s;
        area[c as usize] += s;
    }
    area
}

/// Mixed Voronoi vertex areas (Meyer et al. 2003).
pub fn vertex_areas_mixed_voronoi(mesh: &TriMesh, x: &[Vec3]) -> Vec<Real> {
    let mut area = vec![0.0; x.len()];
    for tri in mesh.triangles() {
        let p = [x[tri[0] as usize], x[tri[1] as usize], x[tri[2] as usize]];
        let s = triangle_area(p[0], p[1], p[2]);
        let obtuse = (0..3).find(|&k| {
            let (u, v) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
            u.dot(v) < 0.0
        });
        match obtuse {
            Some(k) => {
                for j in 0..3 {
                    area[tri[j] as usize] += if j == k { 0.5 * s } else { 0.25 * s };
                }
            }
            None => {
                for k in 0..3 {
                    // Angle at vertex k, opposite to the edge (k+1, k+2).
                    let (u, v) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
                    let cot = u.dot(v) / u.cross(v).length();
                    let l2 = (p[(k + 2) % 3] - p[(k + 1) % 3]).length_squared();
                    area[tri[(k + 1) % 3] as usize] += 0.125 * l2 * cot;
                    area[tri[(k + 2) % 3] as usize] += 0.125 * l2 * cot;
                }
            }
        }
    }
    area
}

/// Edge lengths, in the order of [`TriMesh::edges`].
pub fn edge_lengths(mesh: &TriMesh, x: &[Vec3]) -> Vec<Real> {
    mesh.edges()
        .iter()
        .map(|&[a, b]| (x[b as usize] - x[a as usize]).length())
        .collect()
}

/// Signed dihedral angles, in the order of [`TriMesh::edges`].
pub fn dihedral_angles(mesh: &TriMesh, x: &[Vec3]) -> Vec<Real> {
    mesh.edge_wings()
        .iter()
        .map(|&[a, b, c, d]| {
            dihedral_angle(x[a as usize], x[b as usize], x[c as usize], x[d as usize])
        })
        .collect()
}

/// Centroid of the vertices.
pub fn vertex_centroid(x: &[Vec3]) -> Vec3 {
    x.iter().copied().sum::<Vec3>() / x.len().max(1) as Real
}

/// Symmetric eigen-decomposition of the vertex covariance (principal axes), eigenvalues in
/// decreasing order with their unit eigenvectors (Jacobi rotations).
pub fn principal_axes(x: &[Vec3]) -> ([Real; 3], [Vec3; 3]) {
    let c = vertex_centroid(x);
    let mut m = [[0.0; 3]; 3];
    for p in x {
        let d = (*p - c).to_array();
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += d[i] * d[j];
            }
        }
    }
    symmetric_eigen3(m)
}

/// Eigenvalues (decreasing) and eigenvectors of a symmetric 3×3 matrix, cyclic Jacobi.
pub fn symmetric_eigen3(mut a: [[Real; 3]; 3]) -> ([Real; 3], [Vec3; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let scale = a[0][0].abs() + a[1][1].abs() + a[2][2].abs();
        if off <= 1e-15 * scale.max(Real::MIN_POSITIVE) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < Real::MIN_POSITIVE {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| a[j][j].total_cmp(&a[i][i]));
    let vals = [a[idx[0]][idx[0]], a[idx[1]][idx[1]], a[idx[2]][idx[2]]];
    let vecs = idx.map(|i| Vec3::new(v[0][i], v[1][i], v[2][i]));
    (vals, vecs)
}
