//! Exact signed distance to a closed triangle mesh.
//!
//! Three layers:
//!
//! 1. [`closest_point_triangle`]: the exact closest point of a triangle `(a, b, c)` to a
//!    point `p`, with the Voronoi region (vertex, edge or face) it lies in — Ericson,
//!    *Real-Time Collision Detection* (2005), §5.1.5. The barycentric tests
//!
//!    ```text
//!    d1 = ab·ap, d2 = ac·ap, d3 = ab·bp, d4 = ac·bp, d5 = ab·cp, d6 = ac·cp
//!    vc = d1 d4 − d3 d2,  vb = d5 d2 − d1 d6,  va = d3 d6 − d5 d4
//!    ```
//!
//!    select vertex `a` (`d1 ≤ 0, d2 ≤ 0`), vertex `b` (`d3 ≥ 0, d4 ≤ d3`), edge `ab`
//!    (`vc ≤ 0, d1 ≥ 0, d3 ≤ 0`), vertex `c` (`d6 ≥ 0, d5 ≤ d6`), edge `ca`
//!    (`vb ≤ 0, d2 ≥ 0, d6 ≤ 0`), edge `bc` (`va ≤ 0, d4 ≥ d3, d5 ≥ d6`), else the face with
//!    barycentrics `(va, vb, vc)/(va + vb + vc)`.
//! 2. [`TriangleBvh`]: a bounding-volume hierarchy of axis-aligned boxes over the
//!    triangles (median split along the longest axis of the centroids, ≤ 4 triangles per
//!    leaf, depth ⌈log₂(Nt/4)⌉ + 1). A nearest-triangle query descends the nearer child
//!    first and prunes every box farther than the best distance found so far (or than a
//!    given search radius): O(log Nt) per query for points near the surface. Among equally
//!    near triangles a query returns the first it reaches: the nearer child (first on a
//!    tie) of their lowest common ancestor, `TriangleBvh::visits_first`, so that another
//!    search that finds all of them can return the same one.
//! 3. [`SignedDistance`]: the sign from the angle-weighted pseudonormal of the closest
//!    feature (Bærentzen & Aanæs, *Signed distance computation using the angle weighted
//!    pseudonormal*, IEEE TVCG 11 (2005) 243–253):
//!
//!    ```text
//!    N_face   = n_t
//!    N_edge   = n_t1 + n_t2                     (the two faces sharing the edge)
//!    N_vertex = Σ_t α_t n_t                     (α_t: the angle of t at the vertex)
//!    d(p)     = sign((p − q)·N) |p − q|,        q the closest point on the mesh
//!    ```
//!
//!    For a closed, consistently outward-oriented mesh (every [`TriMesh`]) the sign is
//!    exact: `d < 0` inside, `d > 0` outside, `d = 0` on the surface.

use crate::membrane::TriMesh;
use crate::real::{Real, Vec3};

/// The Voronoi region of a triangle `(a, b, c)` that holds a closest point.
///
/// Local edge `i` joins local vertices `i` and `(i + 1) mod 3`: edge 0 is `ab`, edge 1 is
/// `bc`, edge 2 is `ca`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TriangleFeature {
    /// The interior of the triangle.
    Face,
    /// The interior of local edge `0..3` (`ab`, `bc`, `ca`).
    Edge(u8),
    /// Local vertex `0..3` (`a`, `b`, `c`).
    Vertex(u8),
}

/// The closest point of a triangle to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangleClosest {
    /// The Euclidean distance `|p − q|` (unsigned).
    pub distance: Real,
    /// The closest point `q` on the triangle.
    pub point: Vec3,
    /// The region of the triangle that holds `q`.
    pub feature: TriangleFeature,
}

/// The closest point `q` and its feature, without the distance.
#[inline]
pub(crate) fn closest_point_feature(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> (Vec3, TriangleFeature) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, TriangleFeature::Vertex(0));
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, TriangleFeature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + v * ab, TriangleFeature::Edge(0));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, TriangleFeature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + w * ac, TriangleFeature::Edge(2));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + w * (c - b), TriangleFeature::Edge(1));
    }
    let sum = va + vb + vc;
    if !(sum > 0.0) {
        // Degenerate (zero-area) triangle: the closest point lies on one of its edges.
        return degenerate_closest(p, a, b, c);
    }
    let v = vb / sum;
    let w = vc / sum;
    (a + v * ab + w * ac, TriangleFeature::Face)
}

/// Closest point of a zero-area triangle: the best of its three edges as segments.
#[cold]
fn degenerate_closest(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> (Vec3, TriangleFeature) {
    let verts = [a, b, c];
    let mut best = (a, TriangleFeature::Vertex(0));
    let mut best_d2 = Real::INFINITY;
    for i in 0..3 {
        let (s, e) = (verts[i], verts[(i + 1) % 3]);
        let se = e - s;
        let l2 = se.length_squared();
        let t = if l2 > 0.0 {
            ((p - s).dot(se) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = s + t * se;
        let feature = if t <= 0.0 {
            TriangleFeature::Vertex(i as u8)
        } else if t >= 1.0 {
            TriangleFeature::Vertex(((i + 1) % 3) as u8)
        } else {
            TriangleFeature::Edge(i as u8)
        };
        let d2 = (p - q).length_squared();
        if d2 < best_d2 {
            best_d2 = d2;
            best = (q, feature);
        }
    }
    best
}

/// The exact closest point of the triangle `(a, b, c)` to `p` (Ericson 2005, §5.1.5), its
/// distance and its Voronoi region. A zero-area triangle is treated as its three edges.
pub fn closest_point_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> TriangleClosest {
    let (point, feature) = closest_point_feature(p, a, b, c);
    TriangleClosest {
        distance: (p - point).length(),
        point,
        feature,
    }
}

/// One node of the flattened hierarchy: a leaf when `count > 0` (triangles
/// `first..first + count` of the leaf order), else an internal node with children
/// `first` and `first + 1`, the second holding the leaf-order positions from `split` on.
#[derive(Debug, Clone, Copy)]
struct BvhNode {
    lo: Vec3,
    hi: Vec3,
    first: u32,
    count: u32,
    split: u32,
}

/// Squared distance from `p` to the axis-aligned box `[lo, hi]` (zero inside).
#[inline]
fn box_distance_squared(p: Vec3, lo: Vec3, hi: Vec3) -> Real {
    let d = (lo - p).max(Vec3::ZERO).max(p - hi);
    d.length_squared()
}

/// Most triangles in a leaf.
const LEAF_SIZE: usize = 4;
/// Traversal stack size; the median split keeps the depth far below it.
const STACK: usize = 64;

/// A bounding-volume hierarchy (axis-aligned boxes) over triangles, for nearest-triangle
/// queries in O(log Nt).
///
/// Built by recursive median split of the triangle centroids along the longest axis of
/// their bounding box, down to leaves of at most 4 triangles; the triangle corners are
/// copied into leaf order for locality. Memory O(Nt).
#[derive(Debug, Clone)]
pub struct TriangleBvh {
    nodes: Vec<BvhNode>,
    /// Triangle ids in leaf order.
    order: Vec<u32>,
    /// Corners of `order[i]`.
    corners: Vec<[Vec3; 3]>,
    /// Leaf-order position of each triangle (the inverse of `order`).
    position: Vec<u32>,
}

impl TriangleBvh {
    /// Builds the hierarchy over the triangles `triangles` (vertex-index triples into
    /// `vertices`). Cost O(Nt log Nt).
    ///
    /// # Panics
    /// If a triangle refers to a vertex outside `vertices`.
    pub fn new(vertices: &[Vec3], triangles: &[[u32; 3]]) -> TriangleBvh {
        let nt = triangles.len();
        let tri_corners: Vec<[Vec3; 3]> = triangles
            .iter()
            .map(|t| t.map(|v| vertices[v as usize]))
            .collect();
        let centroids: Vec<Vec3> = tri_corners
            .iter()
            .map(|c| (c[0] + c[1] + c[2]) / 3.0)
            .collect();
        let mut order: Vec<u32> = (0..nt as u32).collect();
        let mut nodes = Vec::with_capacity(2 * nt.div_ceil(LEAF_SIZE).max(1));
        if nt > 0 {
            nodes.push(BvhNode {
                lo: Vec3::ZERO,
                hi: Vec3::ZERO,
                first: 0,
                count: 0,
                split: 0,
            });
            Self::build_node(&mut nodes, 0, &mut order, 0, &tri_corners, &centroids, 1);
        }
        let corners = order.iter().map(|&t| tri_corners[t as usize]).collect();
        let mut position = vec![0u32; nt];
        for (i, &t) in order.iter().enumerate() {
            position[t as usize] = i as u32;
        }
        TriangleBvh {
            nodes,
            order,
            corners,
            position,
        }
    }

    /// Fills node `node` with the triangles `order` (which start at `offset` in the full
    /// order) and recurses.
    fn build_node(
        nodes: &mut Vec<BvhNode>,
        node: usize,
        order: &mut [u32],
        offset: usize,
        corners: &[[Vec3; 3]],
        centroids: &[Vec3],
        depth: usize,
    ) {
        let mut lo = Vec3::splat(Real::INFINITY);
        let mut hi = Vec3::splat(Real::NEG_INFINITY);
        let mut clo = lo;
        let mut chi = hi;
        for &t in order.iter() {
            for q in corners[t as usize] {
                lo = lo.min(q);
                hi = hi.max(q);
            }
            clo = clo.min(centroids[t as usize]);
            chi = chi.max(centroids[t as usize]);
        }
        nodes[node].lo = lo;
        nodes[node].hi = hi;
        if order.len() <= LEAF_SIZE || depth + 1 >= STACK {
            nodes[node].first = offset as u32;
            nodes[node].count = order.len() as u32;
            return;
        }
        let ext = chi - clo;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        let mid = order.len() / 2;
        order.select_nth_unstable_by(mid, |&s, &t| {
            centroids[s as usize][axis].total_cmp(&centroids[t as usize][axis])
        });
        let left = nodes.len();
        let empty = BvhNode {
            lo: Vec3::ZERO,
            hi: Vec3::ZERO,
            first: 0,
            count: 0,
            split: 0,
        };
        nodes.push(empty);
        nodes.push(empty);
        nodes[node].first = left as u32;
        nodes[node].count = 0;
        nodes[node].split = (offset + mid) as u32;
        let (l, r) = order.split_at_mut(mid);
        Self::build_node(nodes, left, l, offset, corners, centroids, depth + 1);
        Self::build_node(
            nodes,
            left + 1,
            r,
            offset + mid,
            corners,
            centroids,
            depth + 1,
        );
    }

    /// Whether a query at `p` reaches triangle `a` before triangle `b` (`a ≠ b`) when both
    /// are reached: the traversal visits the nearer child (by box distance, the first on a
    /// tie) of their lowest common ancestor first, and a leaf in leaf order. Both are
    /// reached when both attain the smallest distance found, so this decides which one
    /// [`TriangleBvh::nearest_within`] returns among equally near triangles.
    pub(crate) fn visits_first(&self, p: Vec3, a: u32, b: u32) -> bool {
        let (pa, pb) = (self.position[a as usize], self.position[b as usize]);
        let mut node = 0usize;
        loop {
            let n = &self.nodes[node];
            if n.count > 0 {
                return pa < pb;
            }
            let (ra, rb) = (pa >= n.split, pb >= n.split);
            let l = n.first as usize;
            if ra == rb {
                node = l + usize::from(ra);
                continue;
            }
            let dl = box_distance_squared(p, self.nodes[l].lo, self.nodes[l].hi);
            let dr = box_distance_squared(p, self.nodes[l + 1].lo, self.nodes[l + 1].hi);
            let left_first = dl <= dr;
            return if ra { !left_first } else { left_first };
        }
    }

    /// Number of triangles indexed.
    pub fn triangle_count(&self) -> usize {
        self.order.len()
    }

    /// The nearest triangle to `p` and its closest point; `None` only for an empty
    /// hierarchy. Ties are broken by traversal order.
    pub fn nearest(&self, p: Vec3) -> Option<(u32, TriangleClosest)> {
        self.nearest_within(p, Real::INFINITY)
    }

    /// The nearest triangle to `p` among those at distance `≤ radius`, or `None` when no
    /// triangle is that close. A finite radius prunes the search: a point far from the
    /// surface costs only the boxes near it.
    pub fn nearest_within(&self, p: Vec3, radius: Real) -> Option<(u32, TriangleClosest)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best2 = radius * radius;
        let mut best: Option<(usize, Vec3, TriangleFeature)> = None;
        let mut stack = [0u32; STACK];
        let mut top = 0usize;
        if box_distance_squared(p, self.nodes[0].lo, self.nodes[0].hi) <= best2 {
            stack[0] = 0;
            top = 1;
        }
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            if box_distance_squared(p, node.lo, node.hi) > best2 {
                continue;
            }
            if node.count > 0 {
                let s = node.first as usize;
                for i in s..s + node.count as usize {
                    let [a, b, c] = self.corners[i];
                    let (q, f) = closest_point_feature(p, a, b, c);
                    let d2 = (p - q).length_squared();
                    if d2 < best2 || (best.is_none() && d2 <= best2) {
                        best2 = d2;
                        best = Some((i, q, f));
                    }
                }
            } else {
                let l = node.first as usize;
                let dl = box_distance_squared(p, self.nodes[l].lo, self.nodes[l].hi);
                let dr = box_distance_squared(p, self.nodes[l + 1].lo, self.nodes[l + 1].hi);
                // Push the farther child first so the nearer one is popped first.
                let (near, far, dn, df) = if dl <= dr {
                    (l, l + 1, dl, dr)
                } else {
                    (l + 1, l, dr, dl)
                };
                if df <= best2 {
                    stack[top] = far as u32;
                    top += 1;
                }
                if dn <= best2 {
                    stack[top] = near as u32;
                    top += 1;
                }
            }
        }
        best.map(|(i, point, feature)| {
            (
                self.order[i],
                TriangleClosest {
                    distance: (p - point).length(),
                    point,
                    feature,
                },
            )
        })
    }
}

/// A feature of the mesh, by global index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFeature {
    /// The interior of triangle `t`.
    Face(u32),
    /// The interior of edge `e` (an index into [`TriMesh::edges`]).
    Edge(u32),
    /// Vertex `v`.
    Vertex(u32),
}

/// The closest point of the mesh to a query point, with its signed distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshClosest {
    /// Signed distance: negative inside the closed mesh, positive outside.
    pub signed_distance: Real,
    /// The closest point on the mesh.
    pub point: Vec3,
    /// The triangle that holds the closest point (one of them, on an edge or a vertex).
    pub triangle: u32,
    /// The feature (face, edge, vertex) that holds the closest point.
    pub feature: MeshFeature,
}

/// Exact signed distance to a closed, outward-oriented triangle mesh: a [`TriangleBvh`]
/// for the closest point and angle-weighted pseudonormals (Bærentzen & Aanæs 2005) for
/// the sign; negative inside.
///
/// Holds a copy of the geometry: after the membrane moves, build a new one (cost
/// O(Nt log Nt)).
#[derive(Debug, Clone)]
pub struct SignedDistance {
    bvh: TriangleBvh,
    triangles: Vec<[u32; 3]>,
    /// Per triangle, the global edge of local edge `i` (vertices `i`, `i + 1`).
    triangle_edges: Vec<[u32; 3]>,
    face_normals: Vec<Vec3>,
    edge_normals: Vec<Vec3>,
    vertex_normals: Vec<Vec3>,
}

impl SignedDistance {
    /// Builds the hierarchy and the pseudonormals of `mesh` at its own positions
    /// ([`TriMesh::vertices`]).
    pub fn new(mesh: &TriMesh) -> SignedDistance {
        Self::with_positions(mesh, mesh.vertices())
    }

    /// As [`SignedDistance::new`], with the vertex positions `x` (the mesh's topology).
    ///
    /// # Panics
    /// If `x.len()` differs from the vertex count.
    pub fn with_positions(mesh: &TriMesh, x: &[Vec3]) -> SignedDistance {
        assert_eq!(x.len(), mesh.vertex_count(), "one position per vertex");
        let triangles = mesh.triangles().to_vec();
        let face_normals: Vec<Vec3> = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| x[v as usize]);
                (b - a).cross(c - a).normalize_or_zero()
            })
            .collect();
        let mut triangle_edges = vec![[u32::MAX; 3]; triangles.len()];
        let mut edge_normals = Vec::with_capacity(mesh.edge_count());
        for (e, (&[u, v], faces)) in mesh.edges().iter().zip(mesh.edge_faces()).enumerate() {
            for &t in faces {
                let tri = triangles[t as usize];
                for i in 0..3 {
                    let (p, q) = (tri[i], tri[(i + 1) % 3]);
                    if (p == u && q == v) || (p == v && q == u) {
                        triangle_edges[t as usize][i] = e as u32;
                    }
                }
            }
            edge_normals.push(face_normals[faces[0] as usize] + face_normals[faces[1] as usize]);
        }
        let mut vertex_normals = vec![Vec3::ZERO; x.len()];
        for (t, tri) in triangles.iter().enumerate() {
            for i in 0..3 {
                let o = x[tri[i] as usize];
                let e1 = x[tri[(i + 1) % 3] as usize] - o;
                let e2 = x[tri[(i + 2) % 3] as usize] - o;
                let angle = e1.angle_between(e2);
                if angle.is_finite() {
                    vertex_normals[tri[i] as usize] += angle * face_normals[t];
                }
            }
        }
        SignedDistance {
            bvh: TriangleBvh::new(x, &triangles),
            triangles,
            triangle_edges,
            face_normals,
            edge_normals,
            vertex_normals,
        }
    }

    /// The hierarchy used for the closest-point queries.
    pub fn bvh(&self) -> &TriangleBvh {
        &self.bvh
    }

    /// The closest point of the mesh to `p` with the signed distance (negative inside).
    pub fn closest(&self, p: Vec3) -> MeshClosest {
        self.closest_within(p, Real::INFINITY)
            .expect("a TriMesh has at least 4 triangles")
    }

    /// As [`SignedDistance::closest`], but `None` when the surface is farther than
    /// `radius` from `p` (the search is pruned to that radius).
    pub fn closest_within(&self, p: Vec3, radius: Real) -> Option<MeshClosest> {
        let (t, c) = self.bvh.nearest_within(p, radius)?;
        Some(self.mesh_closest(p, t, c))
    }

    /// The [`MeshClosest`] of `p` whose nearest triangle is `t` with closest point `c`:
    /// the global feature and the sign from its pseudonormal.
    pub(crate) fn mesh_closest(&self, p: Vec3, t: u32, c: TriangleClosest) -> MeshClosest {
        let tu = t as usize;
        let (feature, normal) = match c.feature {
            TriangleFeature::Face => (MeshFeature::Face(t), self.face_normals[tu]),
            TriangleFeature::Edge(i) => {
                let e = self.triangle_edges[tu][i as usize];
                (MeshFeature::Edge(e), self.edge_normals[e as usize])
            }
            TriangleFeature::Vertex(i) => {
                let v = self.triangles[tu][i as usize];
                (MeshFeature::Vertex(v), self.vertex_normals[v as usize])
            }
        };
        let signed_distance = if (p - c.point).dot(normal) < 0.0 {
            -c.distance
        } else {
            c.distance
        };
        MeshClosest {
            signed_distance,
            point: c.point,
            triangle: t,
            feature,
        }
    }

    /// The signed distance from `p` to the mesh: negative inside, positive outside.
    pub fn signed_distance(&self, p: Vec3) -> Real {
        self.closest(p).signed_distance
    }

    /// The angle-weighted pseudonormal of a feature (not normalised): the face normal, the
    /// sum of the two face normals of an edge, or the angle-weighted sum of the normals of
    /// the faces around a vertex.
    pub fn pseudonormal(&self, feature: MeshFeature) -> Vec3 {
        match feature {
            MeshFeature::Face(t) => self.face_normals[t as usize],
            MeshFeature::Edge(e) => self.edge_normals[e as usize],
            MeshFeature::Vertex(v) => self.vertex_normals[v as usize],
        }
    }
}
