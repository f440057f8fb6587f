//! Closed, oriented, genus-0 triangle meshes: [`TriMesh`] and its validation.
//!
//! A membrane is a closed triangulated surface with `N` vertices `xᵢ`, `Ns` edges and `Nt`
//! triangles (SPEC §2). [`TriMesh::new`] accepts a vertex list and a triangle list and
//! either returns a mesh that satisfies every invariant the energies rely on, or a
//! [`MeshError`] naming the first offending vertex, edge or triangle:
//!
//! * every index is in range, every coordinate is finite, every vertex is used;
//! * no triangle is degenerate (repeated vertex, or `2·area < 1e-10·(longest edge)²`);
//! * every undirected edge belongs to exactly two triangles (closed and edge-manifold), and
//!   the two triangles traverse it in opposite directions (consistent orientation);
//! * the triangles around every vertex form a single fan (vertex-manifold);
//! * one connected component with Euler characteristic `V − E + F = 2` (genus 0);
//! * the signed volume `V = (1/6) Σ_t a·(b×c)` is positive (outward orientation: the
//!   triangle `(a, b, c)` is counter-clockwise seen from outside, normal `(b−a)×(c−a)`).
//!
//! Topology stored (all computed once, O(N log N) by sorting half-edges):
//! * `edges[e] = [a, b]` with `a → b` the direction in which the edge's *first* triangle
//!   `(a, b, c)` traverses it, and `edge_wings[e] = [a, b, c, d]` where the second triangle
//!   is `(b, a, d)`. `c`, `d` are the vertices opposite the edge (used by the dihedral angle);
//! * `edge_faces[e] = [t1, t2]`;
//! * vertex → incident triangles and vertex → incident edges, in compressed (CSR) form.
//!
//! The mesh stores one set of positions (the ones it was built with); every geometric
//! routine in [`super::geometry`] also takes an arbitrary position array of the same length,
//! so the same topology serves deformed states.

use thiserror::Error;

use crate::real::{Real, Vec3};

/// Why a vertex/triangle list is not an admissible membrane mesh.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MeshError {
    /// No vertices or no triangles.
    #[error("the mesh is empty ({vertices} vertices, {triangles} triangles)")]
    Empty {
        /// Number of vertices given.
        vertices: usize,
        /// Number of triangles given.
        triangles: usize,
    },
    /// A triangle refers to a vertex that does not exist.
    #[error(
        "triangle {triangle} refers to vertex {index}, but the mesh has only {count} vertices"
    )]
    IndexOutOfRange {
        /// Offending triangle.
        triangle: usize,
        /// The index found.
        index: u32,
        /// Number of vertices.
        count: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate {position:?}")]
    NonFiniteCoordinate {
        /// Offending vertex.
        vertex: usize,
        /// Its coordinates.
        position: [Real; 3],
    },
    /// A vertex belongs to no triangle.
    #[error("vertex {vertex} belongs to no triangle")]
    IsolatedVertex {
        /// Offending vertex.
        vertex: usize,
    },
    /// A triangle repeats a vertex or has (numerically) zero area.
    #[error("triangle {triangle} {vertices:?} is degenerate: {reason}")]
    DegenerateTriangle {
        /// Offending triangle.
        triangle: usize,
        /// Its vertices.
        vertices: [u32; 3],
        /// What is wrong.
        reason: String,
    },
    /// An edge belongs to only one triangle: the surface has a hole.
    #[error("edge ({a}, {b}) is open: it belongs only to triangle {triangle}")]
    OpenEdge {
        /// First vertex.
        a: u32,
        /// Second vertex.
        b: u32,
        /// The one triangle containing it.
        triangle: usize,
    },
    /// An edge belongs to three or more triangles.
    #[error("edge ({a}, {b}) is non-manifold: it belongs to {count} triangles")]
    NonManifoldEdge {
        /// First vertex.
        a: u32,
        /// Second vertex.
        b: u32,
        /// How many triangles contain it.
        count: usize,
    },
    /// Two triangles traverse their shared edge in the same direction.
    #[error("triangles {t1} and {t2} are inconsistently oriented across edge ({a}, {b})")]
    InconsistentOrientation {
        /// First vertex.
        a: u32,
        /// Second vertex.
        b: u32,
        /// First triangle.
        t1: usize,
        /// Second triangle.
        t2: usize,
    },
    /// The triangles around a vertex form more than one fan (a pinch point).
    #[error("vertex {vertex} is non-manifold: its {triangles} triangles do not form a single fan (the fan of its first triangle has {fan})")]
    NonManifoldVertex {
        /// Offending vertex.
        vertex: usize,
        /// Triangles around the vertex.
        triangles: usize,
        /// Triangles in the fan reached from the first one.
        fan: usize,
    },
    /// More than one connected component.
    #[error("the mesh has {components} connected components, expected 1")]
    Disconnected {
        /// Number of components.
        components: usize,
    },
    /// Closed and manifold, but not a topological sphere.
    #[error("the mesh has genus {genus} (Euler characteristic {euler}), expected genus 0 (a topological sphere)")]
    NotGenusZero {
        /// `(2 − χ)/2`.
        genus: i64,
        /// `V − E + F`.
        euler: i64,
    },
    /// A position array does not have one entry per vertex.
    #[error("expected {expected} positions (one per vertex), got {found}")]
    LengthMismatch {
        /// Number of vertices of the mesh.
        expected: usize,
        /// Number of positions given.
        found: usize,
    },
    /// Consistently oriented, but the normals point inward.
    #[error(
        "the mesh is oriented inward (signed volume {volume:.6e} ≤ 0); reverse every triangle"
    )]
    InvertedOrientation {
        /// The signed volume found.
        volume: Real,
    },
}

/// A closed, consistently outward-oriented, genus-0 triangle mesh with its topology.
///
/// Built only by [`TriMesh::new`], so every instance satisfies the invariants listed in the
/// module documentation.
#[derive(Debug, Clone)]
pub struct TriMesh {
    vertices: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    edges: Vec<[u32; 2]>,
    edge_wings: Vec<[u32; 4]>,
    edge_faces: Vec<[u32; 2]>,
    vertex_face_offsets: Vec<u32>,
    vertex_faces: Vec<u32>,
    vertex_edge_offsets: Vec<u32>,
    vertex_edges: Vec<u32>,
}

impl TriMesh {
    /// Validates and builds a mesh. Triangles are vertex-index triples, counter-clockwise
    /// seen from outside. Cost O((N + Nt) log Nt).
    pub fn new(vertices: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Result<TriMesh, MeshError> {
        let nv = vertices.len();
        let nt = triangles.len();
        if nv == 0 || nt == 0 {
            return Err(MeshError::Empty {
                vertices: nv,
                triangles: nt,
            });
        }
        for (t, tri) in triangles.iter().enumerate() {
            for &i in tri {
                if i as usize >= nv {
                    return Err(MeshError::IndexOutOfRange {
                        triangle: t,
                        index: i,
                        count: nv,
                    });
                }
            }
        }
        for (i, v) in vertices.iter().enumerate() {
            if !v.is_finite() {
                return Err(MeshError::NonFiniteCoordinate {
                    vertex: i,
                    position: v.to_array(),
                });
            }
        }
        for (t, &[a, b, c]) in triangles.iter().enumerate() {
            if a == b || b == c || a == c {
                return Err(MeshError::DegenerateTriangle {
                    triangle: t,
                    vertices: [a, b, c],
                    reason: "a vertex is repeated".into(),
                });
            }
            let (pa, pb, pc) = (
                vertices[a as usize],
                vertices[b as usize],
                vertices[c as usize],
            );
            let twice_area = (pb - pa).cross(pc - pa).length();
            let longest = (pb - pa)
                .length_squared()
                .max((pc - pb).length_squared())
                .max((pa - pc).length_squared());
            if !(twice_area > 1e-10 * longest) {
                return Err(MeshError::DegenerateTriangle {
                    triangle: t,
                    vertices: [a, b, c],
                    reason: format!(
                        "zero or near-zero area (2·area = {twice_area:.3e}, longest edge² = {longest:.3e})"
                    ),
                });
            }
        }
        // Vertex -> faces (CSR); detects isolated vertices.
        let mut counts = vec![0u32; nv + 1];
        for tri in &triangles {
            for &i in tri {
                counts[i as usize + 1] += 1;
            }
        }
        for (i, &c) in counts[1..].iter().enumerate() {
            if c == 0 {
                return Err(MeshError::IsolatedVertex { vertex: i });
            }
        }
        for i in 0..nv {
            counts[i + 1] += counts[i];
        }
        let vertex_face_offsets = counts.clone();
        let mut fill = counts;
        let mut vertex_faces = vec![0u32; 3 * nt];
        for (t, tri) in triangles.iter().enumerate() {
            for &i in tri {
                vertex_faces[fill[i as usize] as usize] = t as u32;
                fill[i as usize] += 1;
            }
        }
        // Half-edges keyed by (min, max), sorted; each group must have exactly two members
        // with opposite directions.
        let mut half: Vec<(u32, u32, u32, u8)> = Vec::with_capacity(3 * nt);
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                half.push((a.min(b), a.max(b), t as u32, k as u8));
            }
        }
        half.sort_unstable();
        let mut edges = Vec::with_capacity(3 * nt / 2);
        let mut edge_wings = Vec::with_capacity(3 * nt / 2);
        let mut edge_faces = Vec::with_capacity(3 * nt / 2);
        let mut i = 0;
        while i < half.len() {
            let (lo, hi) = (half[i].0, half[i].1);
            let mut j = i + 1;
            while j < half.len() && half[j].0 == lo && half[j].1 == hi {
                j += 1;
            }
            match j - i {
                1 => {
                    return Err(MeshError::OpenEdge {
                        a: lo,
                        b: hi,
                        triangle: half[i].2 as usize,
                    })
                }
                2 => {}
                count => {
                    return Err(MeshError::NonManifoldEdge {
                        a: lo,
                        b: hi,
                        count,
                    });
                }
            }
            let (t1, k1) = (half[i].2 as usize, half[i].3 as usize);
            let (t2, k2) = (half[i + 1].2 as usize, half[i + 1].3 as usize);
            let a1 = triangles[t1][k1];
            let a2 = triangles[t2][k2];
            if a1 == a2 {
                return Err(MeshError::InconsistentOrientation {
                    a: lo,
                    b: hi,
                    t1,
                    t2,
                });
            }
            let (a, b) = (a1, triangles[t1][(k1 + 1) % 3]);
            let c = triangles[t1][(k1 + 2) % 3];
            let d = triangles[t2][(k2 + 2) % 3];
            edges.push([a, b]);
            edge_wings.push([a, b, c, d]);
            edge_faces.push([t1 as u32, t2 as u32]);
            i = j;
        }
        // Vertex -> edges (CSR).
        let mut ecounts = vec![0u32; nv + 1];
        for e in &edges {
            ecounts[e[0] as usize + 1] += 1;
            ecounts[e[1] as usize + 1] += 1;
        }
        for i in 0..nv {
            ecounts[i + 1] += ecounts[i];
        }
        let vertex_edge_offsets = ecounts.clone();
        let mut efill = ecounts;
        let mut vertex_edges = vec![0u32; 2 * edges.len()];
        for (e, &[a, b]) in edges.iter().enumerate() {
            for v in [a, b] {
                vertex_edges[efill[v as usize] as usize] = e as u32;
                efill[v as usize] += 1;
            }
        }
        let mesh = TriMesh {
            vertices,
            triangles,
            edges,
            edge_wings,
            edge_faces,
            vertex_face_offsets,
            vertex_faces,
            vertex_edge_offsets,
            vertex_edges,
        };
        mesh.check_vertex_fans()?;
        mesh.check_connected_genus_zero()?;
        let volume = super::geometry::volume(&mesh, &mesh.vertices);
        if !(volume > 0.0) {
            return Err(MeshError::InvertedOrientation { volume });
        }
        Ok(mesh)
    }

    /// Every vertex's triangles must form one closed fan.
    fn check_vertex_fans(&self) -> Result<(), MeshError> {
        let mut next: Vec<(u32, u32)> = Vec::new();
        for v in 0..self.vertices.len() {
            next.clear();
            for &t in self.vertex_faces(v) {
                let tri = self.triangles[t as usize];
                let k = tri.iter().position(|&i| i as usize == v).unwrap_or(0);
                next.push((tri[(k + 1) % 3], tri[(k + 2) % 3]));
            }
            // Follow the fan from the first triangle; count triangles reached.
            let start = next[0].0;
            let mut cur = start;
            let mut steps = 0usize;
            while let Some(&(_, b)) = next.iter().find(|&&(a, _)| a == cur) {
                cur = b;
                steps += 1;
                if cur == start || steps > next.len() {
                    break;
                }
            }
            if steps != next.len() {
                return Err(MeshError::NonManifoldVertex {
                    vertex: v,
                    triangles: next.len(),
                    fan: steps,
                });
            }
        }
        Ok(())
    }

    fn check_connected_genus_zero(&self) -> Result<(), MeshError> {
        let nt = self.triangles.len();
        let mut seen = vec![false; nt];
        let mut stack = Vec::new();
        let mut components = 0;
        // Triangle adjacency through edges.
        let mut adjacency = vec![[0u32; 3]; nt];
        let mut fillk = vec![0u8; nt];
        for &[t1, t2] in &self.edge_faces {
            adjacency[t1 as usize][fillk[t1 as usize] as usize] = t2;
            fillk[t1 as usize] += 1;
            adjacency[t2 as usize][fillk[t2 as usize] as usize] = t1;
            fillk[t2 as usize] += 1;
        }
        for s in 0..nt {
            if seen[s] {
                continue;
            }
            components += 1;
            seen[s] = true;
            stack.push(s);
            while let Some(t) = stack.pop() {
                for &u in &adjacency[t] {
                    if !seen[u as usize] {
                        seen[u as usize] = true;
                        stack.push(u as usize);
                    }
                }
            }
        }
        if components != 1 {
            return Err(MeshError::Disconnected { components });
        }
        let euler =
            self.vertices.len() as i64 - self.edges.len() as i64 + self.triangles.len() as i64;
        if euler != 2 {
            return Err(MeshError::NotGenusZero {
                genus: (2 - euler) / 2,
                euler,
            });
        }
        Ok(())
    }

    /// Number of vertices `N`.
    pub fn vertex_count(&self) -> usize {
        self.vertices.len()
    }
    /// Number of triangles `Nt = 2N − 4`.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }
    /// Number of edges `Ns = 3N − 6`.
    pub fn edge_count(&self) -> usize {
        self.edges.len()
    }
    /// The positions the mesh was built with.
    pub fn vertices(&self) -> &[Vec3] {
        &self.vertices
    }
    /// Triangles, counter-clockwise seen from outside.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }
    /// Edges `[a, b]`, oriented as in their first triangle.
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }
    /// Per edge `[a, b, c, d]`: the triangles `(a, b, c)` and `(b, a, d)` share it.
    pub fn edge_wings(&self) -> &[[u32; 4]] {
        &self.edge_wings
    }
    /// Per edge, its two triangles `[t1, t2]` (`t1 = (a, b, c)`, `t2 = (b, a, d)`).
    pub fn edge_faces(&self) -> &[[u32; 2]] {
        &self.edge_faces
    }
    /// The triangles incident to vertex `v`.
    pub fn vertex_faces(&self, v: usize) -> &[u32] {
        let (s, e) = (self.vertex_face_offsets[v], self.vertex_face_offsets[v + 1]);
        &self.vertex_faces[s as usize..e as usize]
    }
    /// The edges incident to vertex `v`.
    pub fn vertex_edges(&self, v: usize) -> &[u32] {
        let (s, e) = (self.vertex_edge_offsets[v], self.vertex_edge_offsets[v + 1]);
        &self.vertex_edges[s as usize..e as usize]
    }
    /// Valence (number of incident edges) of vertex `v`.
    pub fn valence(&self, v: usize) -> usize {
        self.vertex_edges(v).len()
    }
    /// The neighbours of vertex `v` (other ends of its edges), in no particular order.
    pub fn neighbours(&self, v: usize) -> impl Iterator<Item = u32> + '_ {
        self.vertex_edges(v).iter().map(move |&e| {
            let [a, b] = self.edges[e as usize];
            if a as usize == v {
                b
            } else {
                a
            }
        })
    }

    /// The same topology with new positions (validated again: the new positions must keep
    /// every triangle non-degenerate and the orientation outward).
    pub fn with_positions(&self, positions: Vec<Vec3>) -> Result<TriMesh, MeshError> {
        if positions.len() != self.vertices.len() {
            return Err(MeshError::LengthMismatch {
                expected: self.vertices.len(),
                found: positions.len(),
            });
        }
        TriMesh::new(positions, self.triangles.clone())
    }

    /// Consumes the mesh and returns its vertex and triangle lists.
    pub fn into_parts(self) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        (self.vertices, self.triangles)
    }
}
