//! Mesh generators at any vertex count: sphere, ellipsoid, oblate spheroid (platelet),
//! Evans–Fung biconcave red blood cell; and a mesh quality report.
//!
//! Construction, for a target of exactly `n ≥ 4` vertices:
//!
//! 1. **Points on the unit sphere** — a Fibonacci (golden-angle) spiral `φᵢ = i·π(3 − √5)`
//!    whose heights `zᵢ` are chosen so that, after the shape map `u ↦ S(u)` of step 3, every
//!    point carries the same share of the *target* surface area: `zᵢ = A⁻¹((i + ½)/n)`, with
//!    `A(z)` the fraction of the target area mapped from `{u_z > z}` (tabulated by
//!    quadrature, averaged over longitude for non-axisymmetric shapes). For the sphere this is
//!    the classical `zᵢ = 1 − (2i + 1)/n`.
//! 2. **Convex hull** of the points, incremental: for each point, walk from the last new
//!    triangle towards the triangle pierced by the ray from the origin through the point (a
//!    visibility walk: every point of a sphere is a hull vertex, the origin is inside), grow
//!    the visible region by breadth-first search, and replace it by the cone from the point
//!    to its horizon. Consecutive spiral points are O(1) apart, so each walk costs O(√n)
//!    steps of O(1); total O(n^{3/2}) with a tiny constant (measured: n = 5000 in ≈ 2 ms,
//!    n = 50 000 in well under a second). The hull of points on a sphere is their spherical
//!    Delaunay triangulation.
//! 3. **Map** each unit-sphere vertex to the target shape `S(u)`.
//! 4. **Improve** in the target space: rounds of Delaunay edge flips (flip an edge when the
//!    two angles opposite it sum to more than π, keeping valences ≥ 4 and normals
//!    consistent) alternated with tangential umbrella smoothing, each moved vertex
//!    projected back onto the exact surface along the ray from the origin (all shapes here
//!    are star-shaped about their centre).
//! 5. **Validate** with [`TriMesh::new`].
//!
//! Evans–Fung shape (SPEC §2, Fedosov's form), lengths in µm:
//! `z = ± D₀ √(1 − 4ρ²/D₀²) (a₀ + a₁ ρ²/D₀² + a₂ ρ⁴/D₀⁴)`, `ρ² = x² + y²`,
//! `D₀ = 7.82`, `a₀ = 0.0518`, `a₁ = 2.0026`, `a₂ = −4.491` (exact area 134.09 µm², volume
//! 94.09 µm³, formulas.md §5). The unit sphere maps to it by `(x, y) ↦ (D₀/2)(x, y)`,
//! `z ↦ sign(z)·h(ρ)`.

use std::f64::consts::PI;

use thiserror::Error;

use super::geometry;
use super::mesh::{MeshError, TriMesh};
use crate::real::{Real, Vec3};

/// Why a mesh could not be generated.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GenerateError {
    /// Fewer than 4 vertices requested.
    #[error("a closed mesh needs at least 4 vertices, {0} requested")]
    TooFewVertices(usize),
    /// A shape parameter is not positive and finite.
    #[error("invalid shape parameter {name} = {value}: {why}")]
    InvalidShape {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: Real,
        /// Why it is rejected.
        why: &'static str,
    },
    /// The convex hull construction failed (should not happen for the built-in point sets).
    #[error("convex hull construction failed: {0}")]
    Hull(String),
    /// The generated mesh failed validation (a bug if it happens).
    #[error("generated mesh is invalid: {0}")]
    Mesh(#[from] MeshError),
}

/// The Evans–Fung biconcave profile in Fedosov's form (SPEC §2). Lengths in µm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvansFung {
    /// Cell diameter D₀ (µm).
    pub diameter: Real,
    /// a₀.
    pub a0: Real,
    /// a₁.
    pub a1: Real,
    /// a₂.
    pub a2: Real,
}

impl Default for EvansFung {
    /// Fedosov et al. 2010 / Evans & Fung 1972: D₀ = 7.82 µm, a₀ = 0.0518, a₁ = 2.0026,
    /// a₂ = −4.491.
    fn default() -> Self {
        EvansFung {
            diameter: 7.82,
            a0: 0.0518,
            a1: 2.0026,
            a2: -4.491,
        }
    }
}

impl EvansFung {
    /// Half thickness `h(ρ)` at radius `ρ ≤ D₀/2` (0 beyond).
    pub fn half_thickness(&self, rho: Real) -> Real {
        let d = self.diameter;
        let s = 1.0 - 4.0 * rho * rho / (d * d);
        if s <= 0.0 {
            return 0.0;
        }
        let r2 = rho * rho / (d * d);
        d * s.sqrt() * (self.a0 + self.a1 * r2 + self.a2 * r2 * r2)
    }
}

/// A target surface: a map from the unit sphere and a radial projection onto the surface.
#[derive(Debug, Clone, Copy)]
enum Shape {
    Ellipsoid(Vec3),
    Rbc(EvansFung),
}

impl Shape {
    fn map(&self, u: Vec3) -> Vec3 {
        match *self {
            Shape::Ellipsoid(r) => u * r,
            Shape::Rbc(ef) => {
                let r0 = 0.5 * ef.diameter;
                let rho = (u.x * u.x + u.y * u.y).sqrt().min(1.0);
                let h = ef.half_thickness(rho * r0);
                Vec3::new(
                    r0 * u.x,
                    r0 * u.y,
                    h * u.z.signum() * if u.z == 0.0 { 0.0 } else { 1.0 },
                )
            }
        }
    }

    fn inside(&self, p: Vec3) -> bool {
        match *self {
            Shape::Ellipsoid(r) => (p / r).length_squared() < 1.0,
            Shape::Rbc(ef) => {
                let rho = (p.x * p.x + p.y * p.y).sqrt();
                rho < 0.5 * ef.diameter && p.z.abs() < ef.half_thickness(rho)
            }
        }
    }

    /// Point of the surface on the ray from the origin through `p`.
    fn project(&self, p: Vec3) -> Vec3 {
        let len = p.length();
        if len == 0.0 {
            return p;
        }
        let d = p / len;
        match *self {
            Shape::Ellipsoid(r) => d / (d / r).length(),
            Shape::Rbc(ef) => {
                let (mut lo, mut hi) = (0.0, ef.diameter);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if self.inside(d * mid) {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                d * (0.5 * (lo + hi))
            }
        }
    }
}

/// A unit-sphere mesh with exactly `n` vertices (radius 1).
pub fn unit_sphere(n: usize) -> Result<TriMesh, GenerateError> {
    sphere(n, 1.0)
}

/// A sphere of the given radius with exactly `n` vertices.
pub fn sphere(n: usize, radius: Real) -> Result<TriMesh, GenerateError> {
    check_positive("radius", radius)?;
    generate(n, Shape::Ellipsoid(Vec3::splat(radius)))
}

/// An ellipsoid `x²/a² + y²/b² + z²/c² = 1` with exactly `n` vertices.
pub fn ellipsoid(n: usize, a: Real, b: Real, c: Real) -> Result<TriMesh, GenerateError> {
    check_positive("a", a)?;
    check_positive("b", b)?;
    check_positive("c", c)?;
    generate(n, Shape::Ellipsoid(Vec3::new(a, b, c)))
}

/// An oblate spheroid (platelet) with equatorial semi-axis `major` (in x and y) and polar
/// semi-axis `aspect·major` (along z); the paper's platelet has `aspect = S₂/S₁ = 0.47`.
pub fn oblate_spheroid(n: usize, major: Real, aspect: Real) -> Result<TriMesh, GenerateError> {
    check_positive("major", major)?;
    check_positive("aspect", aspect)?;
    if aspect > 1.0 {
        return Err(GenerateError::InvalidShape {
            name: "aspect",
            value: aspect,
            why: "an oblate spheroid has aspect ≤ 1",
        });
    }
    generate(n, Shape::Ellipsoid(Vec3::new(major, major, aspect * major)))
}

/// The Evans–Fung biconcave red blood cell (axis of symmetry z, µm) with exactly `n`
/// vertices.
pub fn evans_fung_rbc(n: usize, shape: EvansFung) -> Result<TriMesh, GenerateError> {
    check_positive("diameter", shape.diameter)?;
    // The profile must be positive on [0, D0/2).
    for k in 0..100 {
        let rho = 0.5 * shape.diameter * k as Real / 100.0;
        if !(shape.half_thickness(rho) > 0.0) {
            return Err(GenerateError::InvalidShape {
                name: "a0/a1/a2",
                value: rho,
                why: "the Evans–Fung half-thickness must be positive for ρ < D₀/2",
            });
        }
    }
    generate(n, Shape::Rbc(shape))
}

fn check_positive(name: &'static str, value: Real) -> Result<(), GenerateError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(GenerateError::InvalidShape {
            name,
            value,
            why: "must be positive and finite",
        })
    }
}

fn generate(n: usize, shape: Shape) -> Result<TriMesh, GenerateError> {
    if n < 4 {
        return Err(GenerateError::TooFewVertices(n));
    }
    let u = area_equalised_spiral(n, &shape);
    let mut tris = convex_hull_sphere(&u)?;
    let mut x: Vec<Vec3> = u.iter().map(|&p| shape.map(p)).collect();
    improve(&mut x, &mut tris, &shape, 8);
    Ok(TriMesh::new(x, tris)?)
}

/// Fibonacci spiral with heights equalising the target-surface area per point.
fn area_equalised_spiral(n: usize, shape: &Shape) -> Vec<Vec3> {
    // Cumulative target area from the north pole as a function of z (u_z from 1 to -1),
    // tabulated with the midpoint rule on `bins` bands and `nphi` longitudes.
    let bins = 4096;
    let nphi = 16;
    let mut cum = vec![0.0; bins + 1];
    let dz = 2.0 / bins as Real;
    for k in 0..bins {
        let z0 = 1.0 - k as Real * dz;
        let z1 = z0 - dz;
        let mut band = 0.0;
        for j in 0..nphi {
            let phi = 2.0 * PI * (j as Real + 0.5) / nphi as Real;
            let p = |z: Real, ph: Real| {
                let r = (1.0 - z * z).max(0.0).sqrt();
                shape.map(Vec3::new(r * ph.cos(), r * ph.sin(), z))
            };
            let dphi = 2.0 * PI / nphi as Real;
            let (a, b) = (p(z0, phi), p(z0, phi + dphi));
            let (c, d) = (p(z1, phi), p(z1, phi + dphi));
            band += geometry::triangle_area(a, c, d) + geometry::triangle_area(a, d, b);
        }
        cum[k + 1] = cum[k] + band;
    }
    let total = cum[bins];
    let golden = PI * (3.0 - 5.0_f64.sqrt());
    let mut k = 0;
    (0..n)
        .map(|i| {
            let target = total * (i as Real + 0.5) / n as Real;
            while k + 1 < bins && cum[k + 1] < target {
                k += 1;
            }
            let t =
                ((target - cum[k]) / (cum[k + 1] - cum[k]).max(Real::MIN_POSITIVE)).clamp(0.0, 1.0);
            let z = 1.0 - (k as Real + t) * dz;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as Real;
            Vec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

/// Incremental convex hull of points on the unit sphere (every point is a hull vertex).
fn convex_hull_sphere(p: &[Vec3]) -> Result<Vec<[u32; 3]>, GenerateError> {
    let n = p.len();
    // Initial tetrahedron: the points nearest to a regular tetrahedron's vertices.
    let dirs = [
        Vec3::new(1.0, 1.0, 1.0),
        Vec3::new(1.0, -1.0, -1.0),
        Vec3::new(-1.0, 1.0, -1.0),
        Vec3::new(-1.0, -1.0, 1.0),
    ];
    let mut init = [0u32; 4];
    for (k, d) in dirs.iter().enumerate() {
        let d = d.normalize();
        let mut best = (Real::NEG_INFINITY, 0usize);
        for (i, q) in p.iter().enumerate() {
            if init[..k].contains(&(i as u32)) {
                continue;
            }
            let s = q.dot(d);
            if s > best.0 {
                best = (s, i);
            }
        }
        init[k] = best.1 as u32;
    }
    let orient = |t: [u32; 3], q: Vec3| -> Real {
        let (a, b, c) = (p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]);
        (b - a).cross(c - a).dot(q - a)
    };
    let [i0, i1, i2, i3] = init;
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(2 * n + 8);
    let mut nbr: Vec<[u32; 3]> = Vec::with_capacity(2 * n + 8);
    let mut alive: Vec<bool> = Vec::with_capacity(2 * n + 8);
    // Orient the tetrahedron outward.
    let base = if orient([i0, i1, i2], p[i3 as usize]) < 0.0 {
        [i0, i1, i2]
    } else {
        [i0, i2, i1]
    };
    let [a, b, c] = base;
    let d = i3;
    // Faces: 0 = (a,b,c), 1 = (b,a,d), 2 = (c,b,d), 3 = (a,c,d).
    faces.extend_from_slice(&[[a, b, c], [b, a, d], [c, b, d], [a, c, d]]);
    // Neighbour across edge k = (f[k], f[k+1]).
    nbr.extend_from_slice(&[[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]]);
    alive.extend_from_slice(&[true; 4]);
    for (f, tri) in faces.iter().enumerate() {
        let other = init.iter().find(|i| !tri.contains(i)).copied().unwrap_or(d);
        if !(orient(*tri, p[other as usize]) < 0.0) {
            return Err(GenerateError::Hull(format!(
                "initial tetrahedron face {f} is degenerate or inward"
            )));
        }
    }
    let mut stamp: Vec<u32> = vec![0; 4];
    let mut visible: Vec<u32> = Vec::new();
    let mut stack: Vec<u32> = Vec::new();
    let mut horizon: Vec<(u32, u32, u32)> = Vec::new();
    let mut last = 0u32;
    for (qi, &q) in p.iter().enumerate() {
        if init.contains(&(qi as u32)) {
            continue;
        }
        let round = qi as u32 + 1;
        // 1. Locate a visible face by walking towards the ray through q.
        let mut f = last;
        let mut steps = 0usize;
        let found = loop {
            let t = faces[f as usize];
            if orient(t, q) > 0.0 {
                break Some(f);
            }
            let mut worst = (0.0, usize::MAX);
            for k in 0..3 {
                let (u, v) = (p[t[k] as usize], p[t[(k + 1) % 3] as usize]);
                let s = q.dot(u.cross(v));
                if s < worst.0 {
                    worst = (s, k);
                }
            }
            if worst.1 == usize::MAX {
                break None;
            }
            f = nbr[f as usize][worst.1];
            steps += 1;
            if steps > faces.len() {
                break None;
            }
        };
        let f0 = match found {
            Some(f) => f,
            None => match (0..faces.len()).find(|&g| alive[g] && orient(faces[g], q) > 0.0) {
                Some(g) => g as u32,
                None => {
                    return Err(GenerateError::Hull(format!(
                        "point {qi} is not outside the current hull (duplicate point?)"
                    )))
                }
            },
        };
        // 2. Visible region by BFS.
        visible.clear();
        stack.clear();
        stack.push(f0);
        stamp[f0 as usize] = round;
        while let Some(g) = stack.pop() {
            visible.push(g);
            for k in 0..3 {
                let h = nbr[g as usize][k];
                if stamp[h as usize] != round && orient(faces[h as usize], q) > 0.0 {
                    stamp[h as usize] = round;
                    stack.push(h);
                }
            }
        }
        // 3. Horizon edges (u, v, outside neighbour), oriented as in the visible face.
        horizon.clear();
        for &g in &visible {
            let t = faces[g as usize];
            for k in 0..3 {
                let h = nbr[g as usize][k];
                if stamp[h as usize] != round {
                    horizon.push((t[k], t[(k + 1) % 3], h));
                }
            }
        }
        let first_new = faces.len() as u32;
        for &(u, v, h) in &horizon {
            let nf = faces.len() as u32;
            faces.push([u, v, qi as u32]);
            nbr.push([h, u32::MAX, u32::MAX]);
            alive.push(true);
            stamp.push(0);
            // Point the outside face's edge (v, u) at the new face.
            let ht = faces[h as usize];
            let k = (0..3)
                .find(|&k| ht[k] == v && ht[(k + 1) % 3] == u)
                .ok_or_else(|| GenerateError::Hull("horizon edge not found".into()))?;
            nbr[h as usize][k] = nf;
        }
        let new_range = first_new as usize..faces.len();
        for f in new_range.clone() {
            let [u, v, _] = faces[f];
            // Edge 1 = (v, q): the new face starting at v. Edge 2 = (q, u): new face ending at u.
            let next = new_range
                .clone()
                .find(|&g| faces[g][0] == v)
                .ok_or_else(|| GenerateError::Hull(format!("open horizon at point {qi}")))?;
            let prev = new_range
                .clone()
                .find(|&g| faces[g][1] == u)
                .ok_or_else(|| GenerateError::Hull(format!("open horizon at point {qi}")))?;
            nbr[f][1] = next as u32;
            nbr[f][2] = prev as u32;
        }
        for &g in &visible {
            alive[g as usize] = false;
        }
        last = first_new;
    }
    Ok(faces
        .iter()
        .zip(&alive)
        .filter(|(_, &a)| a)
        .map(|(f, _)| *f)
        .collect())
}

/// Build per-edge wing lists `[a, b, c, d, t1, t2]` from a triangle list (closed mesh).
fn wings(tris: &[[u32; 3]]) -> Vec<[u32; 6]> {
    let mut half: Vec<(u32, u32, u32, u8)> = Vec::with_capacity(3 * tris.len());
    for (t, tri) in tris.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            half.push((a.min(b), a.max(b), t as u32, k as u8));
        }
    }
    half.sort_unstable();
    half.chunks(2)
        .filter(|c| c.len() == 2 && c[0].0 == c[1].0 && c[0].1 == c[1].1)
        .map(|c| {
            let (t1, k1) = (c[0].2 as usize, c[0].3 as usize);
            let (t2, k2) = (c[1].2 as usize, c[1].3 as usize);
            let a = tris[t1][k1];
            let b = tris[t1][(k1 + 1) % 3];
            let cc = tris[t1][(k1 + 2) % 3];
            let d = tris[t2][(k2 + 2) % 3];
            [a, b, cc, d, t1 as u32, t2 as u32]
        })
        .collect()
}

fn angle_at(p: Vec3, q: Vec3, r: Vec3) -> Real {
    let (u, v) = (q - p, r - p);
    u.cross(v).length().atan2(u.dot(v))
}

/// Delaunay flips and tangential smoothing with projection back onto the shape.
fn improve(x: &mut [Vec3], tris: &mut [[u32; 3]], shape: &Shape, rounds: usize) {
    let n = x.len();
    let mut valence = vec![0u32; n];
    let mut touched = vec![false; tris.len()];
    let mut neighbour_sum = vec![Vec3::ZERO; n];
    let mut neighbour_count = vec![0u32; n];
    for _ in 0..rounds {
        // Flips until none applies (bounded).
        for _ in 0..10 {
            let w = wings(tris);
            valence.iter_mut().for_each(|v| *v = 0);
            for e in &w {
                valence[e[0] as usize] += 1;
                valence[e[1] as usize] += 1;
            }
            let mut edge_set: std::collections::HashSet<(u32, u32)> =
                w.iter().map(|e| (e[0].min(e[1]), e[0].max(e[1]))).collect();
            touched.iter_mut().for_each(|t| *t = false);
            let mut flips = 0;
            for e in &w {
                let [a, b, c, d, t1, t2] = *e;
                if touched[t1 as usize] || touched[t2 as usize] {
                    continue;
                }
                let (pa, pb, pc, pd) = (x[a as usize], x[b as usize], x[c as usize], x[d as usize]);
                let opposite = angle_at(pc, pa, pb) + angle_at(pd, pa, pb);
                if opposite <= PI + 1e-9 {
                    continue;
                }
                if valence[a as usize] <= 4 || valence[b as usize] <= 4 {
                    continue;
                }
                if edge_set.contains(&(c.min(d), c.max(d))) {
                    continue;
                }
                let n_old = (pb - pa).cross(pc - pa) + (pa - pb).cross(pd - pb);
                let n1 = (pa - pc).cross(pd - pc);
                let n2 = (pb - pd).cross(pc - pd);
                if n1.dot(n_old) <= 0.0 || n2.dot(n_old) <= 0.0 {
                    continue;
                }
                tris[t1 as usize] = [c, a, d];
                tris[t2 as usize] = [d, b, c];
                touched[t1 as usize] = true;
                touched[t2 as usize] = true;
                valence[a as usize] -= 1;
                valence[b as usize] -= 1;
                valence[c as usize] += 1;
                valence[d as usize] += 1;
                edge_set.remove(&(a.min(b), a.max(b)));
                edge_set.insert((c.min(d), c.max(d)));
                flips += 1;
            }
            if flips == 0 {
                break;
            }
        }
        // Tangential umbrella smoothing, projected back onto the surface.
        neighbour_sum.iter_mut().for_each(|s| *s = Vec3::ZERO);
        neighbour_count.iter_mut().for_each(|s| *s = 0);
        let mut normal = vec![Vec3::ZERO; n];
        for &[a, b, c] in tris.iter() {
            let nn = (x[b as usize] - x[a as usize]).cross(x[c as usize] - x[a as usize]);
            for (i, j, k) in [(a, b, c), (b, c, a), (c, a, b)] {
                // Each directed edge i -> j appears once per triangle; count each neighbour
                // once per incident triangle (twice per edge overall, uniformly).
                neighbour_sum[i as usize] += x[j as usize] + x[k as usize];
                neighbour_count[i as usize] += 2;
                normal[i as usize] += nn;
            }
        }
        for i in 0..n {
            let centroid = neighbour_sum[i] / neighbour_count[i] as Real;
            let nrm = normal[i].normalize_or_zero();
            let mut d = centroid - x[i];
            d -= nrm * d.dot(nrm);
            let moved = shape.project(x[i] + 0.5 * d);
            if moved.is_finite() {
                x[i] = moved;
            }
        }
    }
}

/// Quality of a mesh: edge-length spread, angles, valences, area and volume.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshQuality {
    /// Number of vertices.
    pub vertices: usize,
    /// Number of edges.
    pub edges: usize,
    /// Number of triangles.
    pub triangles: usize,
    /// Shortest edge.
    pub edge_min: Real,
    /// Longest edge.
    pub edge_max: Real,
    /// Mean edge length.
    pub edge_mean: Real,
    /// Standard deviation of the edge length divided by the mean.
    pub edge_relative_std: Real,
    /// Smallest triangle angle, degrees.
    pub min_angle_deg: Real,
    /// Largest triangle angle, degrees.
    pub max_angle_deg: Real,
    /// `(valence, count)` pairs, increasing valence.
    pub valence_histogram: Vec<(usize, usize)>,
    /// Total area.
    pub area: Real,
    /// Enclosed volume.
    pub volume: Real,
    /// Reduced volume `6√π V / S^{3/2}`.
    pub reduced_volume: Real,
}

impl MeshQuality {
    /// The quality report of `mesh` at its own positions.
    pub fn of(mesh: &TriMesh) -> MeshQuality {
        let x = mesh.vertices();
        let l = geometry::edge_lengths(mesh, x);
        let mean = l.iter().sum::<Real>() / l.len() as Real;
        let var = l.iter().map(|v| (v - mean).powi(2)).sum::<Real>() / l.len() as Real;
        let (mut amin, mut amax) = (Real::INFINITY, 0.0 as Real);
        for &[a, b, c] in mesh.triangles() {
            let (pa, pb, pc) = (x[a as usize], x[b as usize], x[c as usize]);
            for ang in [
                angle_at(pa, pb, pc),
                angle_at(pb, pc, pa),
                angle_at(pc, pa, pb),
            ] {
                amin = amin.min(ang);
                amax = amax.max(ang);
            }
        }
        let mut hist = std::collections::BTreeMap::new();
        for v in 0..mesh.vertex_count() {
            *hist.entry(mesh.valence(v)).or_insert(0usize) += 1;
        }
        MeshQuality {
            vertices: mesh.vertex_count(),
            edges: mesh.edge_count(),
            triangles: mesh.triangle_count(),
            edge_min: l.iter().copied().fold(Real::INFINITY, Real::min),
            edge_max: l.iter().copied().fold(0.0, Real::max),
            edge_mean: mean,
            edge_relative_std: var.sqrt() / mean,
            min_angle_deg: amin.to_degrees(),
            max_angle_deg: amax.to_degrees(),
            valence_histogram: hist.into_iter().collect(),
            area: geometry::area(mesh, x),
            volume: geometry::volume(mesh, x),
            reduced_volume: geometry::reduced_volume(mesh, x),
        }
    }
}

impl std::fmt::Display for MeshQuality {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "vertices {}  edges {}  triangles {}",
            self.vertices, self.edges, self.triangles
        )?;
        writeln!(
            f,
            "edge length: min {:.4}  mean {:.4}  max {:.4}  (max/min {:.3}, std/mean {:.3})",
            self.edge_min,
            self.edge_mean,
            self.edge_max,
            self.edge_max / self.edge_min,
            self.edge_relative_std
        )?;
        writeln!(
            f,
            "angles: min {:.2}°  max {:.2}°",
            self.min_angle_deg, self.max_angle_deg
        )?;
        write!(f, "valence:")?;
        for (v, c) in &self.valence_histogram {
            write!(f, " {v}:{c}")?;
        }
        writeln!(f)?;
        write!(
            f,
            "area {:.6}  volume {:.6}  reduced volume {:.4}",
            self.area, self.volume, self.reduced_volume
        )
    }
}
