//! Nearest-triangle candidates for the nodes of a level-set grid, by scan conversion of the
//! characteristic regions of the mesh's faces, edges and vertices (the closest-point
//! transform of S. Mauch, *A fast algorithm for computing the closest point and distance
//! transform*, Caltech ACM Tech. Rep. 077, 2000), as a faster route to exactly the answer
//! of [`TriangleBvh::nearest_within`](super::TriangleBvh::nearest_within).
//!
//! # Regions
//!
//! If `q` is a closest point of the mesh to `p`, then `p − q` lies in the normal cone of
//! the surface at `q`. By the feature holding `q`:
//!
//! ```text
//! face t (unit normal n, corners P_i, in-plane outward edge normals m_i):
//!     (p − P_i)·m_i ≤ π  (i = 1, 2, 3),         |(p − P_1)·n| ≤ R + π          (prism)
//! edge e = (u, v), ê = (v − u)/L, t_j ⊥ ê in face j pointing into it (j = 1, 2):
//!     −π ≤ (p − u)·ê ≤ L + π,   (p − u)·t_j ≤ π,  dist(p, line) ≤ R + π     (wedge)
//! vertex v, unit edge directions ê_i:
//!     (p − v)·ê_i ≤ π  (all i),                  |p − v| ≤ R + π               (cone)
//! ```
//!
//! (`R` the band radius, `π` a padding.) A node's candidates are the triangles of every
//! feature whose region holds it: the face itself, the two faces of an edge, the faces
//! around a vertex.
//!
//! # Why the candidates hold the answer
//!
//! The hierarchy returns, among the triangles whose *computed* squared distance is
//! smallest (and `≤ R²`), the first in its traversal order. Such a triangle `T` is within
//! `δ` (round-off, ≈ 1e-15 of the coordinates' scale) of the true distance `m`. Its true
//! closest point `q` lies in a face, an edge or a vertex of `T`; if `p` violated that
//! feature's region by `σ` along one of the unit directions above, moving from `q` along
//! that direction by `σ` would bring the surface `σ²` (squared) closer, so
//! `σ² ≤ 2mδ + δ²`. The padding `π = 10⁻⁵ × (R + the mesh's extent and position)` is far
//! larger, so every such `T` is a candidate. Among the candidates the smallest computed
//! distance is then the hierarchy's; when exactly one triangle attains it, that triangle
//! *is* the hierarchy's answer (same corners, same [`closest_point_feature`], same bits).
//! When several do, the answer is still the same whenever they all meet at one vertex
//! (closest point and feature identical); otherwise, and for a node with more than
//! [`SLOTS_PER_NODE`] regions, the hierarchy is asked. A mesh with a triangle whose
//! smallest angle is below 10⁻⁴ rad is not scan-converted at all (every query goes to the
//! hierarchy).
//!
//! # Scan conversion
//!
//! Each region is a convex set bounded by the planes above and a ball or cylinder. Its
//! bounding box: the prism's six corners; for a wedge, the cross-section (a square of side
//! `2(R + π)` clipped by the two planes `t_j`) swept along the edge; for a vertex, the
//! smallest box among the bounded tetrahedra of four of its planes and the simplices cut
//! from the simplicial cones of three (any subset of the planes bounds a superset), else
//! the cube of side `2(R + π)`. The box's nodes are swept in lines along its longest axis;
//! on each line the planes and the ball give an interval, and each node in it (one node of
//! slack at both ends) is tested against all the region's inequalities. Parallel over
//! features; each node collects its features in a fixed-size slot list (atomic counter);
//! the order within a list does not matter, so the result is deterministic.
//!
//! Cost: O(faces + edges + vertices) regions of O(band nodes they hold) nodes, a few
//! closest-point tests per query instead of a hierarchy traversal (≈ 80 box tests and 20
//! triangle tests per query for a 1000-vertex cell at `h` = 0.25 µm, band 11).

use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};

use rayon::prelude::*;

use super::distance::{
    closest_point_feature, MeshClosest, SignedDistance, TriangleClosest, TriangleFeature,
};
use super::BandGrid;
use crate::membrane::TriMesh;
use crate::real::{Real, Vec3};

/// Features recorded per node; a node in more regions asks the hierarchy.
pub(crate) const SLOTS_PER_NODE: usize = 12;
/// Feature kinds in the two top bits of a list entry.
const KIND_SHIFT: u32 = 30;
const FACE: u32 = 0;
const EDGE: u32 = 1;
const VERTEX: u32 = 2;
const ID_MASK: u32 = (1 << KIND_SHIFT) - 1;
/// Padding `π` relative to the length scale.
const PAD_REL: Real = 1e-5;
/// Smallest triangle angle (radians) for which the regions are built.
const MIN_ANGLE: Real = 1e-4;
/// Most distinct triangles examined per query before asking the hierarchy.
const MAX_TRIANGLES: usize = 64;
/// Vertices of higher valence use the cube as their box.
const MAX_SUBSET_VALENCE: usize = 10;

/// `n·p ≤ c`.
#[derive(Debug, Clone, Copy)]
struct Half {
    n: Vec3,
    c: Real,
}

/// The round part of a region.
#[derive(Debug, Clone, Copy)]
enum Round {
    /// `|p − centre|² ≤ r²`.
    Ball { centre: Vec3, r2: Real },
    /// `|w|² − (w·e)² ≤ r²`, `w = p − origin`.
    Cylinder { origin: Vec3, e: Vec3, r2: Real },
}

impl Round {
    #[inline]
    fn holds(&self, p: Vec3) -> bool {
        match *self {
            Round::Ball { centre, r2 } => (p - centre).length_squared() <= r2,
            Round::Cylinder { origin, e, r2 } => {
                let w = p - origin;
                let s = w.dot(e);
                w.length_squared() - s * s <= r2
            }
        }
    }
}

/// Per-node candidate features of a level-set grid; see the [module documentation](self).
#[derive(Debug, Default)]
pub(crate) struct Candidates {
    count: Vec<AtomicU32>,
    list: Vec<AtomicU32>,
    normals: Vec<Vec3>,
    enabled: bool,
}

impl Candidates {
    /// Scan-converts the regions of `mesh` at `x` (radius `grid.radius`) into the slots
    /// `slot_of(node)` (`None`: not recorded) of `slots` nodes.
    pub(crate) fn build(
        &mut self,
        mesh: &TriMesh,
        x: &[Vec3],
        grid: &BandGrid,
        slots: usize,
        slot_of: &(impl Fn([isize; 3]) -> Option<usize> + Sync),
    ) {
        self.count.truncate(slots);
        self.count
            .par_iter_mut()
            .with_min_len(1 << 14)
            .for_each(|c| *c.get_mut() = 0);
        self.count.resize_with(slots, || AtomicU32::new(0));
        if self.list.len() < slots * SLOTS_PER_NODE {
            self.list
                .resize_with(slots * SLOTS_PER_NODE, || AtomicU32::new(0));
        }
        // Face normals; a sliver or degenerate triangle disables the regions.
        let degenerate = AtomicBool::new(false);
        let tris = mesh.triangles();
        self.normals.clear();
        self.normals.par_extend(tris.par_iter().map(|t| {
            let [a, b, c] = t.map(|v| x[v as usize]);
            let cr = (b - a).cross(c - a);
            let ok = [(a, b, c), (b, c, a), (c, a, b)].iter().all(|&(p, q, r)| {
                let (u, w) = (q - p, r - p);
                let s = u.cross(w).length() / (u.length() * w.length());
                s >= MIN_ANGLE.sin() && s.is_finite()
            });
            if !ok {
                degenerate.store(true, Ordering::Relaxed);
            }
            cr.normalize_or_zero()
        }));
        self.enabled = !degenerate.load(Ordering::Relaxed) && slots > 0;
        if !self.enabled {
            return;
        }
        let (lo, hi) = x.iter().fold(
            (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        let scale = grid.radius + (hi - lo).length() + lo.abs().max(hi.abs()).max_element();
        let pad = PAD_REL * scale;
        let r = grid.radius + pad;
        let push = |node: [isize; 3], feature: u32| {
            if let Some(s) = slot_of(node) {
                let k = self.count[s].fetch_add(1, Ordering::Relaxed) as usize;
                if k < SLOTS_PER_NODE {
                    self.list[s * SLOTS_PER_NODE + k].store(feature, Ordering::Relaxed);
                }
            }
        };
        let normals = &self.normals;
        // Faces: prisms.
        tris.par_iter().enumerate().for_each(|(t, tri)| {
            let p = tri.map(|v| x[v as usize]);
            let n = normals[t];
            let mut halves = [Half { n, c: 0.0 }; 5];
            let mut min_sin_half = 1.0 as Real;
            for i in 0..3 {
                let (a, b) = (p[i], p[(i + 1) % 3]);
                let m = (b - a).cross(n).normalize();
                halves[i] = Half {
                    n: m,
                    c: m.dot(a) + pad,
                };
                let (u, w) = (p[(i + 1) % 3] - a, p[(i + 2) % 3] - a);
                let cos = (u.dot(w) / (u.length() * w.length())).clamp(-1.0, 1.0);
                min_sin_half = min_sin_half.min(((1.0 - cos) / 2.0).sqrt());
            }
            halves[3] = Half {
                n,
                c: n.dot(p[0]) + r,
            };
            halves[4] = Half {
                n: -n,
                c: -n.dot(p[0]) + r,
            };
            let margin = pad / min_sin_half + pad;
            let mut corners = [Vec3::ZERO; 6];
            for (i, q) in p.into_iter().enumerate() {
                corners[2 * i] = q - r * n;
                corners[2 * i + 1] = q + r * n;
            }
            let round = Round::Ball {
                centre: p[0],
                r2: Real::INFINITY,
            };
            scan(grid, &halves, round, &corners, margin, None, |node| {
                push(node, (FACE << KIND_SHIFT) | t as u32)
            });
        });
        // Edges: wedges.
        let edge_faces = mesh.edge_faces();
        mesh.edges()
            .par_iter()
            .enumerate()
            .for_each(|(e, &[i0, i1])| {
                let (u, v) = (x[i0 as usize], x[i1 as usize]);
                let len = (v - u).length();
                let eh = (v - u) / len;
                let t: [Vec3; 2] = std::array::from_fn(|j| {
                    let tri = tris[edge_faces[e][j] as usize];
                    let apex = tri
                        .into_iter()
                        .find(|&w| w != i0 && w != i1)
                        .map_or(u, |w| x[w as usize]);
                    let w = apex - u;
                    (w - w.dot(eh) * eh).normalize_or_zero()
                });
                let halves = [
                    Half {
                        n: -eh,
                        c: -eh.dot(u) + pad,
                    },
                    Half {
                        n: eh,
                        c: eh.dot(u) + len + pad,
                    },
                    Half {
                        n: t[0],
                        c: t[0].dot(u) + pad,
                    },
                    Half {
                        n: t[1],
                        c: t[1].dot(u) + pad,
                    },
                ];
                // Cross-section: the square [−r, r]² in (b1, b2) clipped by w·t_j ≤ π.
                let b1 = t[0];
                let b2 = eh.cross(b1);
                let square = [[-r, -r], [r, -r], [r, r], [-r, r]];
                let mut once = [[0.0; 2]; MAX_POLY];
                let n1 = clip2(&square, [1.0, 0.0], pad, &mut once);
                let mut poly = [[0.0; 2]; MAX_POLY];
                let npoly = clip2(&once[..n1], [t[1].dot(b1), t[1].dot(b2)], pad, &mut poly);
                let mut corners = [Vec3::ZERO; 2 * MAX_POLY];
                let mut nc = 0;
                for w in &poly[..npoly] {
                    for s in [-pad, len + pad] {
                        corners[nc] = u + s * eh + w[0] * b1 + w[1] * b2;
                        nc += 1;
                    }
                }
                let round = Round::Cylinder {
                    origin: u,
                    e: eh,
                    r2: r * r,
                };
                scan(
                    grid,
                    &halves,
                    round,
                    &corners[..nc],
                    2.0 * pad,
                    None,
                    |node| push(node, (EDGE << KIND_SHIFT) | e as u32),
                );
            });
        // Vertices: cones.
        (0..x.len()).into_par_iter().for_each(|vi| {
            let v = x[vi];
            let dirs: Vec<Vec3> = mesh
                .neighbours(vi)
                .map(|w| (x[w as usize] - v).normalize())
                .collect();
            let halves: Vec<Half> = dirs
                .iter()
                .map(|&d| Half {
                    n: d,
                    c: d.dot(v) + pad,
                })
                .collect();
            let (corners, nc) = cone_corners(&dirs, pad, r);
            let round = Round::Ball {
                centre: v,
                r2: r * r,
            };
            let corners = corners.map(|w| v + w);
            let clip = (v - Vec3::splat(r), v + Vec3::splat(r));
            scan(
                grid,
                &halves,
                round,
                &corners[..nc],
                2.0 * pad,
                Some(clip),
                |node| push(node, (VERTEX << KIND_SHIFT) | vi as u32),
            );
        });
    }

    /// The closest point of the mesh to `p` within `radius` — exactly
    /// [`SignedDistance::closest_within`]`(p, radius)` of `sd` (built from `mesh` at `x`),
    /// from the candidates of the node in slot `slot` at position `p`.
    pub(crate) fn closest(
        &self,
        slot: Option<usize>,
        p: Vec3,
        radius: Real,
        mesh: &TriMesh,
        x: &[Vec3],
        sd: &SignedDistance,
    ) -> Option<MeshClosest> {
        let hierarchy = || sd.closest_within(p, radius);
        let Some(s) = slot.filter(|_| self.enabled) else {
            return hierarchy();
        };
        let n = self.count[s].load(Ordering::Relaxed) as usize;
        if n > SLOTS_PER_NODE {
            return hierarchy();
        }
        let tris = mesh.triangles();
        let edge_faces = mesh.edge_faces();
        let mut seen = [0u32; MAX_TRIANGLES];
        let mut nseen = 0;
        // (triangle, point, feature, squared distance).
        let bvh = sd.bvh();
        let mut best: Option<(u32, Vec3, TriangleFeature, Real)> = None;
        for k in 0..n {
            let entry = self.list[s * SLOTS_PER_NODE + k].load(Ordering::Relaxed);
            let id = (entry & ID_MASK) as usize;
            let ef;
            let faces: &[u32] = match entry >> KIND_SHIFT {
                FACE => {
                    ef = [id as u32, id as u32];
                    &ef[..1]
                }
                EDGE => &edge_faces[id],
                _ => mesh.vertex_faces(id),
            };
            for &t in faces {
                if seen[..nseen].contains(&t) {
                    continue;
                }
                if nseen == MAX_TRIANGLES {
                    return hierarchy();
                }
                seen[nseen] = t;
                nseen += 1;
                let [a, b, c] = tris[t as usize].map(|v| x[v as usize]);
                let (q, f) = closest_point_feature(p, a, b, c);
                let d2 = (p - q).length_squared();
                match best {
                    None => best = Some((t, q, f, d2)),
                    Some((bt, _, _, bd2)) => {
                        // Equally near: the one the hierarchy reaches first.
                        if d2 < bd2 || (d2 == bd2 && bvh.visits_first(p, t, bt)) {
                            best = Some((t, q, f, d2));
                        }
                    }
                }
            }
        }
        let (t, q, f, d2) = best?;
        if !(d2 <= radius * radius) {
            return None;
        }
        Some(sd.mesh_closest(
            p,
            t,
            TriangleClosest {
                distance: (p - q).length(),
                point: q,
                feature: f,
            },
        ))
    }
}

/// Most vertices of a clipped cross-section (a square clipped twice).
const MAX_POLY: usize = 8;

/// Sutherland–Hodgman: the convex polygon `poly` clipped by `a·w ≤ c` into `out`; returns
/// the number of vertices.
fn clip2(poly: &[[Real; 2]], a: [Real; 2], c: Real, out: &mut [[Real; 2]; MAX_POLY]) -> usize {
    let f = |w: &[Real; 2]| a[0] * w[0] + a[1] * w[1] - c;
    let mut n = 0;
    for i in 0..poly.len() {
        let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
        let (fp, fq) = (f(&p), f(&q));
        if fp <= 0.0 && n < MAX_POLY {
            out[n] = p;
            n += 1;
        }
        if ((fp < 0.0 && fq > 0.0) || (fp > 0.0 && fq < 0.0)) && n < MAX_POLY {
            let s = fp / (fp - fq);
            out[n] = [p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1])];
            n += 1;
        }
    }
    n
}

/// `det [a b c]`.
#[inline]
fn det3(a: Vec3, b: Vec3, c: Vec3) -> Real {
    a.dot(b.cross(c))
}

/// The solution `w` of `a·w = b·w = c·w = s`, or `None` when the rows are nearly dependent.
fn solve_equal(a: Vec3, b: Vec3, c: Vec3, s: Real) -> Option<Vec3> {
    let d = det3(a, b, c);
    if !(d.abs() > 1e-3) {
        return None;
    }
    // Cramer: w = s (b×c + c×a + a×b) / det.
    Some(s * (b.cross(c) + c.cross(a) + a.cross(b)) / d)
}

/// Corner points (relative to the vertex; the count is returned) whose convex hull holds
/// `{w : dᵢ·w ≤ π ∀i, |w| ≤ r}`: of the bounded tetrahedra of four of the planes and the
/// simplices cut at height `r + |apex|` from the pointed simplicial cones of three, the one
/// with the smallest bounding box within the cube `[−r, r]³`, else the cube's corners.
fn cone_corners(dirs: &[Vec3], pad: Real, r: Real) -> ([Vec3; 8], usize) {
    let mut cube = [Vec3::ZERO; 8];
    for (i, c) in cube.iter_mut().enumerate() {
        *c = Vec3::new(
            if i & 1 == 0 { -r } else { r },
            if i & 2 == 0 { -r } else { r },
            if i & 4 == 0 { -r } else { r },
        );
    }
    let m = dirs.len();
    if m > MAX_SUBSET_VALENCE {
        return (cube, 8);
    }
    let volume = |pts: &[Vec3]| {
        let (lo, hi) = pts.iter().fold(
            (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        let e = (hi.min(Vec3::splat(r)) - lo.max(Vec3::splat(-r))).max(Vec3::ZERO);
        let v = e.x * e.y * e.z;
        if v.is_finite() {
            v
        } else {
            Real::INFINITY
        }
    };
    let mut best = (cube, 8);
    let mut best_vol = volume(&cube);
    let mut consider = |pts: [Vec3; 4]| {
        let v = volume(&pts);
        if v < best_vol {
            best_vol = v;
            let mut c = [Vec3::ZERO; 8];
            c[..4].copy_from_slice(&pts);
            best = (c, 4);
        }
    };
    for i in 0..m {
        for j in i + 1..m {
            for k in j + 1..m {
                let (a, b, c) = (dirs[i], dirs[j], dirs[k]);
                let d = det3(a, b, c);
                if !(d.abs() > 1e-3) {
                    continue;
                }
                // Bounded tetrahedra: a fourth plane with a, b, c positively spanning.
                for &e in &dirs[k + 1..] {
                    // λ_a a + λ_b b + λ_c c = −e.
                    let lam = [det3(-e, b, c) / d, det3(a, -e, c) / d, det3(a, b, -e) / d];
                    if !lam.iter().all(|&l| l > 1e-3) {
                        continue;
                    }
                    if let (Some(p0), Some(p1), Some(p2), Some(p3)) = (
                        solve_equal(a, b, c, pad),
                        solve_equal(a, b, e, pad),
                        solve_equal(a, c, e, pad),
                        solve_equal(b, c, e, pad),
                    ) {
                        consider([p0, p1, p2, p3]);
                    }
                }
                // The simplicial cone of a, b, c, cut at height r + |apex| along its axis.
                let Some(apex) = solve_equal(a, b, c, pad) else {
                    continue;
                };
                let ray = |p: Vec3, q: Vec3, o: Vec3| {
                    let g = p.cross(q).normalize();
                    if g.dot(o) > 0.0 {
                        -g
                    } else {
                        g
                    }
                };
                let rays = [ray(a, b, c), ray(b, c, a), ray(c, a, b)];
                let axis = (rays[0] + rays[1] + rays[2]).normalize_or_zero();
                let cos: [Real; 3] = rays.map(|g| g.dot(axis));
                if !cos.iter().all(|&c| c > 0.1) {
                    continue;
                }
                let height = r + apex.length();
                consider([
                    apex,
                    apex + height / cos[0] * rays[0],
                    apex + height / cos[1] * rays[1],
                    apex + height / cos[2] * rays[2],
                ]);
            }
        }
    }
    best
}

/// The range of the second coordinate over the part of the convex polygon `hull` (in
/// order; one or two points allowed) with first coordinate in `[ylo, yhi]`.
fn band_extent(hull: &[[Real; 2]], ylo: Real, yhi: Real) -> Option<(Real, Real)> {
    let (mut zlo, mut zhi) = (Real::INFINITY, Real::NEG_INFINITY);
    let n = hull.len();
    for i in 0..n {
        let (p, q) = (hull[i], hull[(i + 1) % n]);
        // The part of the segment p–q with y in [ylo, yhi].
        let (mut t0, mut t1) = (0.0 as Real, 1.0 as Real);
        let dy = q[0] - p[0];
        if dy == 0.0 {
            if p[0] < ylo || p[0] > yhi {
                continue;
            }
        } else {
            let (sa, sb) = ((ylo - p[0]) / dy, (yhi - p[0]) / dy);
            let (sa, sb) = if sa <= sb { (sa, sb) } else { (sb, sa) };
            t0 = t0.max(sa);
            t1 = t1.min(sb);
            if !(t0 <= t1) {
                continue;
            }
        }
        for t in [t0, t1] {
            let z = p[1] + t * (q[1] - p[1]);
            zlo = zlo.min(z);
            zhi = zhi.max(z);
        }
    }
    (zlo <= zhi).then_some((zlo, zhi))
}

/// The convex hull (Andrew's monotone chain) of `pts` into `out`, counter-clockwise; returns
/// the number of hull points (1 or 2 for degenerate sets).
fn hull2(pts: &mut [[Real; 2]], out: &mut [[Real; 2]; 2 * MAX_CORNERS + 1]) -> usize {
    pts.sort_unstable_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: [Real; 2], a: [Real; 2], b: [Real; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut n = 0;
    for &p in pts.iter() {
        while n >= 2 && cross(out[n - 2], out[n - 1], p) <= 0.0 {
            n -= 1;
        }
        out[n] = p;
        n += 1;
    }
    let lower = n + 1;
    for &p in pts.iter().rev().skip(1) {
        while n >= lower && cross(out[n - 2], out[n - 1], p) <= 0.0 {
            n -= 1;
        }
        out[n] = p;
        n += 1;
    }
    if n > 1 {
        n -= 1;
    }
    n.max(usize::from(!pts.is_empty()))
}

/// Most corner points of a region.
const MAX_CORNERS: usize = 2 * MAX_POLY;

/// Calls `emit(node)` for every node of the grid that satisfies all `halves` and `round`,
/// for a region inside the convex hull of `corners` widened by `margin` (and inside the box
/// `clip`): lines along the longest axis of the hull's box; rows across it bounded by the
/// hull projected on the other two axes; on each line an interval from the planes (and a
/// ball), one node of slack, then the exact test.
fn scan(
    grid: &BandGrid,
    halves: &[Half],
    round: Round,
    corners: &[Vec3],
    margin: Real,
    clip: Option<(Vec3, Vec3)>,
    mut emit: impl FnMut([isize; 3]),
) {
    let (mut lo, mut hi) = corners.iter().fold(
        (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    lo -= Vec3::splat(margin);
    hi += Vec3::splat(margin);
    if let Some((clo, chi)) = clip {
        lo = lo.max(clo);
        hi = hi.min(chi);
    }
    if !(lo.is_finite() && hi.is_finite()) || corners.len() > MAX_CORNERS {
        return;
    }
    let (o, h, dims) = (grid.origin, grid.h, grid.dims);
    let mut r0 = [0isize; 3];
    let mut r1 = [0isize; 3];
    for a in 0..3 {
        let i0 = ((lo[a] - o[a]) / h).ceil().max(0.0);
        let i1 = ((hi[a] - o[a]) / h).floor().min((dims[a] - 1) as Real);
        if !(i0 <= i1) {
            return;
        }
        r0[a] = i0 as isize;
        r1[a] = i1 as isize;
    }
    let s = (0..3).max_by_key(|&a| r1[a] - r0[a]).unwrap_or(0);
    let (a1, a2) = ((s + 1) % 3, (s + 2) % 3);
    let mut proj = [[0.0; 2]; MAX_CORNERS];
    for (q, c) in proj.iter_mut().zip(corners) {
        *q = [c[a1], c[a2]];
    }
    let mut hull = [[0.0; 2]; 2 * MAX_CORNERS + 1];
    let nh = hull2(&mut proj[..corners.len()], &mut hull);
    let hull = &hull[..nh];
    let pos =
        |node: [isize; 3]| o + h * Vec3::new(node[0] as Real, node[1] as Real, node[2] as Real);
    for j in r0[a1]..=r1[a1] {
        let y = o[a1] + h * j as Real;
        let Some((zlo, zhi)) = band_extent(hull, y - margin, y + margin) else {
            continue;
        };
        let k0 = (((zlo - margin - o[a2]) / h).ceil()).max(r0[a2] as Real) as isize;
        let k1 = (((zhi + margin - o[a2]) / h).floor()).min(r1[a2] as Real) as isize;
        for k in k0..=k1 {
            let z = o[a2] + h * k as Real;
            let (mut tlo, mut thi) = (Real::NEG_INFINITY, Real::INFINITY);
            let mut empty = false;
            for hf in halves {
                let ns = hf.n[s];
                let rhs = hf.c - hf.n[a1] * y - hf.n[a2] * z;
                if ns > 0.0 {
                    thi = thi.min(rhs / ns);
                } else if ns < 0.0 {
                    tlo = tlo.max(rhs / ns);
                } else if rhs < 0.0 {
                    empty = true;
                }
            }
            if let Round::Ball { centre, r2 } = round {
                let q = r2 - (y - centre[a1]).powi(2) - (z - centre[a2]).powi(2);
                if q < 0.0 {
                    empty = true;
                } else if q.is_finite() {
                    let w = q.sqrt();
                    tlo = tlo.max(centre[s] - w);
                    thi = thi.min(centre[s] + w);
                }
            }
            if empty || !(tlo <= thi) {
                continue;
            }
            let i0 = (((tlo - o[s]) / h).ceil() - 1.0).max(r0[s] as Real) as isize;
            let i1 = (((thi - o[s]) / h).floor() + 1.0).min(r1[s] as Real) as isize;
            for i in i0..=i1 {
                let mut node = [0isize; 3];
                node[s] = i;
                node[a1] = j;
                node[a2] = k;
                let p = pos(node);
                if halves.iter().all(|hf| hf.n.dot(p) <= hf.c) && round.holds(p) {
                    emit(node);
                }
            }
        }
    }
}
