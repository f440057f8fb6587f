//! Level sets of triangulated membranes: the signed distance on a narrow band of a
//! Cartesian grid (SPEC §2, "How the paper computes the bending force", step 1), ENO
//! derivatives on node grids ([`eno`]) and the curvatures and surface Laplacian of the mean
//! curvature from them ([`curvature`], steps 2–3).
//!
//! The membrane `Σ` is a closed, outward-oriented [`TriMesh`]. Its signed distance
//!
//! ```text
//! d(x) = ± min_t dist(x, T_t),     d < 0 inside Σ, d > 0 outside, d = 0 on Σ
//! ```
//!
//! is evaluated exactly (no approximation beyond floating point) at the nodes of a
//! Cartesian level-set grid that lie within `band` cells of `Σ`:
//!
//! * the closest point of each triangle by Ericson's Voronoi-region test (*Real-Time
//!   Collision Detection*, 2005, §5.1.5), [`distance::closest_point_triangle`];
//! * the nearest triangle through a bounding-volume hierarchy with pruning,
//!   [`distance::TriangleBvh`], O(log Nt) per query — never the paper's
//!   "all grid points × all triangles" loop;
//! * the sign from the angle-weighted pseudonormal of the closest feature (Bærentzen &
//!   Aanæs, IEEE TVCG 11 (2005) 243–253), [`distance::SignedDistance`]: face normal,
//!   the sum of the two face normals for an edge, `Σ α_t n_t` for a vertex.
//!
//! # The grid ([`NarrowBand`])
//!
//! Nodes `x_ijk = origin + h (i, j, k)`, `0 ≤ i < nx`, … — a node-centred grid independent
//! of the fluid grid. The box covers the mesh's bounding box enlarged by
//! `(band + extra_margin)·h` on every side, rounded outwards to the fixed lattice `h ℤ³`
//! (`origin` is a multiple of `h` on every axis): the nodes do not move when the mesh does,
//! so a node's value depends on the surface alone. A box anchored at the bounding box
//! itself would shift every node whenever an extreme vertex moves, coupling the force at
//! every vertex to the extreme ones (2000-vertex RBC, h = 0.2 µm, k_c = 1: moving the
//! vertex of smallest x by 1.2e-3 µm changed the forces more than 3 µm away by 0.27, 37 %
//! of the largest nodal force; on the fixed lattice by 8e-11, test
//! `level_set_force_does_not_follow_the_extreme_vertex_through_the_grid`). The default
//! spacing `h` is the mesh's mean edge length ([`mean_edge_length`]). A node belongs to the
//! band when `|d(x_ijk)| ≤ band·h` (Euclidean distance, in units of `h`); only those
//! nodes are stored, as a sorted list of linear indices `i + nx (j + ny k)` with their
//! values: memory O(band nodes) ≈ O(2·band·area/h²), independent of the box volume.
//!
//! # Construction, O(band nodes · log Nt)
//!
//! 1. Each triangle's bounding box inflated by `band·h` seeds the 4×4×4 bricks of grid
//!    nodes it overlaps (parallel over triangles, marked in a dense table over the box's
//!    bricks, `BandGrid::seed`).
//! 2. Every node of a seeded brick is queried with the hierarchy, pruned to the radius
//!    `band·h` (parallel over bricks with rayon); nodes with a triangle that close keep
//!    their exact signed distance. Every band node lies in a seeded brick, since its
//!    nearest triangle's inflated box contains it.
//!
//! The nodes evaluated outnumber the band nodes by about `(4 + 2·band)/(2·band)`.
//! Transient memory: one byte per brick of the box (`box nodes / 64`) and the
//! `(index, value)` pairs of the band — O(box/64 + band nodes); nothing scales with
//! grid × triangles.
//!
//! # The band on demand ([`bending`])
//!
//! The bending force does not build the band: the same values — a node is in the band
//! when it lies in a seeded brick and `|d| ≤ band·h` — are computed lazily at the nodes the
//! ENO stencils reach (`BandSource`, `lazy`), about 80 % of the band for the default
//! orders. The nearest triangle of such a node comes from the candidate lists of `cpt`
//! (scan conversion of the faces', edges' and vertices' characteristic regions, the
//! closest-point transform), which return exactly the triangle the hierarchy returns, at a
//! fraction of the cost of a traversal.

pub mod bending;
mod cpt;
pub mod curvature;
pub mod distance;
pub mod eno;
mod lazy;
pub mod patch;

pub use bending::{
    force_density, LevelSetBending, LevelSetBendingParams, LevelSetEvaluation, LevelSetSurface,
};

pub use curvature::{
    geometry_from_derivatives, surface_laplacian, CurvatureParams, Curvatures, Interpolation,
    SurfaceCurvature,
};
pub use distance::{
    closest_point_triangle, MeshClosest, MeshFeature, SignedDistance, TriangleBvh, TriangleClosest,
    TriangleFeature,
};
pub use eno::Stencil;

use std::sync::atomic::{AtomicU8, Ordering};

use rayon::prelude::*;

use crate::error::BuildError;
use crate::membrane::TriMesh;
use crate::real::{Real, Vec3};

/// Nodes per brick edge in the seeding of [`NarrowBand::build`].
const BRICK: usize = 4;
/// Largest number of nodes along one axis of the level-set grid.
const MAX_AXIS_NODES: usize = 1 << 20;

/// The mean edge length of `mesh` at its own positions: the default level-set spacing.
pub fn mean_edge_length(mesh: &TriMesh) -> Real {
    mean_edge_length_at(mesh, mesh.vertices())
}

/// The mean edge length of `mesh`'s topology at the positions `x`.
///
/// # Panics
/// If an edge refers to a vertex outside `x`.
pub fn mean_edge_length_at(mesh: &TriMesh, x: &[Vec3]) -> Real {
    let sum: Real = mesh
        .edges()
        .iter()
        .map(|&[a, b]| (x[a as usize] - x[b as usize]).length())
        .sum();
    sum / mesh.edge_count() as Real
}

/// Parameters of a [`NarrowBand`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NarrowBandParams {
    /// Grid spacing `h`; `None` (the default) takes the mesh's mean edge length.
    pub spacing: Option<Real>,
    /// Half-width of the band in cells: nodes with `|d| ≤ band·h` are stored. Default 3.
    pub band: usize,
    /// Cells of the box beyond the band on each side of the mesh's bounding box (room for
    /// stencils reaching past the band). Default 2.
    pub extra_margin: usize,
}

impl Default for NarrowBandParams {
    fn default() -> Self {
        NarrowBandParams {
            spacing: None,
            band: 3,
            extra_margin: 2,
        }
    }
}

/// The signed distance to a closed mesh (negative inside) stored at the nodes of a
/// Cartesian grid within `band` cells of the surface; see the [module
/// documentation](self) for the grid, the band and the construction.
#[derive(Debug, Clone)]
pub struct NarrowBand {
    origin: Vec3,
    h: Real,
    dims: [usize; 3],
    band: usize,
    /// Sorted linear indices `i + nx (j + ny k)` of the band nodes.
    indices: Vec<u64>,
    /// Signed distance at `indices[n]`.
    values: Vec<Real>,
}

impl NarrowBand {
    /// Builds the band of `mesh` at its own positions.
    ///
    /// # Errors
    /// [`BuildError::Invalid`] for a spacing that is not finite and positive, `band = 0`,
    /// or a grid with more than 2²⁰ nodes along an axis.
    pub fn build(mesh: &TriMesh, params: &NarrowBandParams) -> Result<NarrowBand, BuildError> {
        NarrowBand::build_at(mesh, mesh.vertices(), params)
    }

    /// As [`NarrowBand::build`], with the vertex positions `x` on `mesh`'s topology (a
    /// moving membrane); the default spacing is the mean edge length at `x`.
    ///
    /// # Errors
    /// As [`NarrowBand::build`], and [`BuildError::Invalid`] when `x.len()` differs from the
    /// vertex count.
    pub fn build_at(
        mesh: &TriMesh,
        x: &[Vec3],
        params: &NarrowBandParams,
    ) -> Result<NarrowBand, BuildError> {
        check_position_count(mesh, x)?;
        let sd = SignedDistance::with_positions(mesh, x);
        Self::build_with(mesh, x, params, |p, r| {
            sd.closest_within(p, r).map(|c| c.signed_distance)
        })
    }

    /// As [`NarrowBand::build_at`], with the signed distance to the smooth surface of
    /// quartic vertex patches through the vertices ([`patch::SmoothSurface`]) instead of the
    /// distance to the flat triangles: the level set whose derivatives converge when the
    /// spacing is comparable to the edge length.
    ///
    /// # Errors
    /// As [`NarrowBand::build_at`].
    pub fn build_smooth_at(
        mesh: &TriMesh,
        x: &[Vec3],
        params: &NarrowBandParams,
    ) -> Result<NarrowBand, BuildError> {
        Self::build_smooth_degree_at(mesh, x, params, patch::PatchDegree::Quartic)
    }

    /// As [`NarrowBand::build_smooth_at`], with vertex patches of the given degree.
    ///
    /// # Errors
    /// As [`NarrowBand::build_at`].
    pub fn build_smooth_degree_at(
        mesh: &TriMesh,
        x: &[Vec3],
        params: &NarrowBandParams,
        degree: patch::PatchDegree,
    ) -> Result<NarrowBand, BuildError> {
        check_position_count(mesh, x)?;
        let surface = patch::SmoothSurface::with_degree(mesh, x, degree);
        Self::build_with(mesh, x, params, |p, r| surface.signed_distance_within(p, r))
    }

    /// The band of the signed distance `dist(p, radius)` (`None` when the surface is
    /// farther than `radius`), seeded from `mesh`'s triangles at `x`.
    fn build_with(
        mesh: &TriMesh,
        x: &[Vec3],
        params: &NarrowBandParams,
        dist: impl Fn(Vec3, Real) -> Option<Real> + Sync,
    ) -> Result<NarrowBand, BuildError> {
        let grid = BandGrid::new(mesh, x, params)?;
        let BandGrid {
            origin,
            h,
            dims,
            radius,
            ..
        } = grid;

        // 1. Seed the bricks overlapped by each triangle's inflated bounding box.
        let mut mask = Vec::new();
        grid.seed(mesh, x, &mut mask);
        let bricks: Vec<u64> = mask
            .iter()
            .enumerate()
            .filter(|(_, m)| m.load(Ordering::Relaxed) != 0)
            .map(|(b, _)| b as u64)
            .collect();

        // 2. Evaluate every node of the seeded bricks, keep those within the band.
        let bdims = grid.brick_dims();
        let mut band_nodes: Vec<(u64, Real)> = bricks
            .par_iter()
            .flat_map_iter(|&bid| {
                let bid = bid as usize;
                let bi = bid % bdims[0];
                let bj = (bid / bdims[0]) % bdims[1];
                let bk = bid / (bdims[0] * bdims[1]);
                let mut out = Vec::new();
                for k in bk * BRICK..((bk + 1) * BRICK).min(dims[2]) {
                    for j in bj * BRICK..((bj + 1) * BRICK).min(dims[1]) {
                        for i in bi * BRICK..((bi + 1) * BRICK).min(dims[0]) {
                            let p = origin + h * Vec3::new(i as Real, j as Real, k as Real);
                            if let Some(d) = dist(p, radius).filter(|d| d.abs() <= radius) {
                                out.push(((i + dims[0] * (j + dims[1] * k)) as u64, d));
                            }
                        }
                    }
                }
                out
            })
            .collect();
        band_nodes.par_sort_unstable_by_key(|&(i, _)| i);
        let (indices, values) = band_nodes.into_iter().unzip();
        Ok(NarrowBand {
            origin,
            h,
            dims,
            band: params.band,
            indices,
            values,
        })
    }

    /// Position of node `(0, 0, 0)`.
    pub fn origin(&self) -> Vec3 {
        self.origin
    }
    /// Grid spacing `h` (the same along every axis).
    pub fn spacing(&self) -> Real {
        self.h
    }
    /// Nodes along each axis of the box, `[nx, ny, nz]`.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }
    /// Half-width of the band in cells.
    pub fn band(&self) -> usize {
        self.band
    }
    /// Half-width of the band in length, `band·h`: stored nodes have `|d| ≤ band·h`.
    pub fn half_width(&self) -> Real {
        self.band as Real * self.h
    }
    /// Number of nodes of the whole box, `nx·ny·nz` (not stored).
    pub fn box_node_count(&self) -> u64 {
        self.dims.iter().map(|&n| n as u64).product()
    }
    /// Number of band nodes stored.
    pub fn len(&self) -> usize {
        self.indices.len()
    }
    /// Whether no node is within the band (never for a mesh inside the box).
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
    /// Position of node `[i, j, k]`: `origin + h (i, j, k)`.
    pub fn node_position(&self, ijk: [usize; 3]) -> Vec3 {
        self.origin + self.h * Vec3::new(ijk[0] as Real, ijk[1] as Real, ijk[2] as Real)
    }
    /// Linear index `i + nx (j + ny k)` of node `[i, j, k]`.
    pub fn linear_index(&self, ijk: [usize; 3]) -> u64 {
        (ijk[0] + self.dims[0] * (ijk[1] + self.dims[1] * ijk[2])) as u64
    }
    /// Node `[i, j, k]` of a linear index.
    pub fn node_of(&self, index: u64) -> [usize; 3] {
        let n = index as usize;
        [
            n % self.dims[0],
            (n / self.dims[0]) % self.dims[1],
            n / (self.dims[0] * self.dims[1]),
        ]
    }
    /// The signed distance at node `[i, j, k]`, or `None` when the node is outside the box
    /// or not in the band. Cost O(log band nodes).
    pub fn get(&self, ijk: [usize; 3]) -> Option<Real> {
        if (0..3).any(|a| ijk[a] >= self.dims[a]) {
            return None;
        }
        let idx = self.linear_index(ijk);
        self.indices
            .binary_search(&idx)
            .ok()
            .map(|n| self.values[n])
    }
    /// Sorted linear indices of the band nodes.
    pub fn indices(&self) -> &[u64] {
        &self.indices
    }
    /// Signed distances at [`NarrowBand::indices`], in the same order.
    pub fn values(&self) -> &[Real] {
        &self.values
    }
    /// Band nodes `([i, j, k], d)` in increasing linear index.
    pub fn iter(&self) -> impl Iterator<Item = ([usize; 3], Real)> + '_ {
        self.indices
            .iter()
            .zip(&self.values)
            .map(|(&i, &d)| (self.node_of(i), d))
    }
}

/// The box, spacing and radius of a [`NarrowBand`] (construction step 1's geometry),
/// shared by the band builders and the lazily evaluated band of the bending force.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BandGrid {
    /// Position of node `(0, 0, 0)`.
    pub(crate) origin: Vec3,
    /// Spacing.
    pub(crate) h: Real,
    /// Nodes per axis.
    pub(crate) dims: [usize; 3],
    /// `band·h`.
    pub(crate) radius: Real,
}

impl BandGrid {
    /// The box of the band of `mesh` at `x` with `params` (see [`NarrowBand`]).
    ///
    /// # Errors
    /// As [`NarrowBand::build`].
    pub(crate) fn new(
        mesh: &TriMesh,
        x: &[Vec3],
        params: &NarrowBandParams,
    ) -> Result<BandGrid, BuildError> {
        let h = params
            .spacing
            .unwrap_or_else(|| mean_edge_length_at(mesh, x));
        if !(h > 0.0) || !h.is_finite() {
            return Err(BuildError::invalid(
                "levelset.spacing",
                format!("must be finite and positive, got {h}"),
            ));
        }
        if params.band == 0 {
            return Err(BuildError::invalid(
                "levelset.band",
                "must be at least 1 cell",
            ));
        }
        let (lo, hi) = x.iter().fold(
            (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        let margin = (params.band + params.extra_margin) as Real * h;
        // Nodes on the fixed lattice h·ℤ³: a node's value depends on the surface only,
        // not on where the extreme vertices are.
        let origin = ((lo - Vec3::splat(margin)) / h).floor() * h;
        let mut dims = [0usize; 3];
        for a in 0..3 {
            let n = ((hi[a] + margin - origin[a]) / h).ceil() + 1.0;
            if !(n <= MAX_AXIS_NODES as Real) {
                return Err(BuildError::invalid(
                    "levelset.spacing",
                    format!(
                        "h = {h:.3e} gives {n} nodes along axis {a} (at most {MAX_AXIS_NODES}); \
                         increase the spacing"
                    ),
                ));
            }
            dims[a] = n as usize;
        }
        Ok(BandGrid {
            origin,
            h,
            dims,
            radius: params.band as Real * h,
        })
    }

    /// Bricks of 4³ nodes per axis.
    pub(crate) fn brick_dims(&self) -> [usize; 3] {
        self.dims.map(|n| n.div_ceil(BRICK))
    }

    /// Nodes of the box.
    pub(crate) fn box_node_count(&self) -> u64 {
        self.dims.iter().map(|&n| n as u64).product()
    }

    /// Whether brick `b` (brick indices `floor(node / 4)`) is marked in `seeded`
    /// (`BandGrid::seed`).
    #[inline]
    pub(crate) fn brick_seeded(&self, seeded: &[AtomicU8], b: [isize; 3]) -> bool {
        let bd = self.brick_dims();
        if (0..3).any(|a| b[a] < 0 || b[a] as usize >= bd[a]) {
            return false;
        }
        let idx = b[0] as usize + bd[0] * (b[1] as usize + bd[1] * b[2] as usize);
        seeded[idx].load(Ordering::Relaxed) != 0
    }

    /// Marks in `mask` (one entry per brick, `i + bx (j + by k)`) the bricks overlapped
    /// by the bounding box of some triangle of `mesh` at `x` inflated by the radius
    /// (parallel over triangles).
    pub(crate) fn seed(&self, mesh: &TriMesh, x: &[Vec3], mask: &mut Vec<AtomicU8>) {
        let BandGrid {
            origin,
            h,
            dims,
            radius,
        } = *self;
        let bdims = self.brick_dims();
        let n = bdims[0] * bdims[1] * bdims[2];
        mask.truncate(n);
        mask.par_iter_mut()
            .with_min_len(1 << 14)
            .for_each(|m| *m.get_mut() = 0);
        mask.resize_with(n, || AtomicU8::new(0));
        let node_range = |lo: Real, hi: Real, a: usize| -> (usize, usize) {
            let i0 = ((lo - origin[a]) / h).ceil().max(0.0) as usize;
            let i1 = (((hi - origin[a]) / h).floor().max(0.0) as usize).min(dims[a] - 1);
            (i0.min(dims[a] - 1), i1)
        };
        let mask = &*mask;
        mesh.triangles().par_iter().for_each(|t| {
            let [a, b, c] = t.map(|v| x[v as usize]);
            let tlo = a.min(b).min(c) - Vec3::splat(radius);
            let thi = a.max(b).max(c) + Vec3::splat(radius);
            let r: [(usize, usize); 3] = std::array::from_fn(|ax| node_range(tlo[ax], thi[ax], ax));
            for k in r[2].0 / BRICK..=r[2].1 / BRICK {
                for j in r[1].0 / BRICK..=r[1].1 / BRICK {
                    for i in r[0].0 / BRICK..=r[0].1 / BRICK {
                        mask[i + bdims[0] * (j + bdims[1] * k)].store(1, Ordering::Relaxed);
                    }
                }
            }
        });
    }
}

/// The band of a signed distance as [`eno::NodeValues`], evaluated on demand:
/// `dist(node, p, r)` at a node of a seeded brick (position `p`), kept when `|d| ≤ r` — the
/// values a [`NarrowBand`] built with the same grid and distance stores, without building
/// it.
pub(crate) struct BandSource<'a, F> {
    pub(crate) grid: BandGrid,
    /// Seeded bricks (`BandGrid::seed`).
    pub(crate) seeded: &'a [AtomicU8],
    pub(crate) dist: F,
}

impl<F> BandSource<'_, F> {
    /// Whether brick `b` (brick indices of the box) is seeded.
    #[inline]
    pub(crate) fn brick_seeded(&self, b: [isize; 3]) -> bool {
        self.grid.brick_seeded(self.seeded, b)
    }
}

impl<F: Fn([isize; 3], Vec3, Real) -> Option<Real> + Sync> eno::NodeValues for BandSource<'_, F> {
    #[inline]
    fn value(&self, i: isize, j: isize, k: isize) -> Option<Real> {
        let BandGrid {
            origin,
            h,
            dims,
            radius,
        } = self.grid;
        if i < 0
            || j < 0
            || k < 0
            || i as usize >= dims[0]
            || j as usize >= dims[1]
            || k as usize >= dims[2]
        {
            return None;
        }
        let b = BRICK as isize;
        if !self.brick_seeded([i / b, j / b, k / b]) {
            return None;
        }
        let p = origin + h * Vec3::new(i as Real, j as Real, k as Real);
        (self.dist)([i, j, k], p, radius).filter(|d| d.abs() <= radius)
    }
}

/// O(1) random access to the values of a [`NarrowBand`]: the box is split into bricks of
/// 4×4×4 nodes; a dense table over the bricks holds, for each brick with a band node, the
/// index of a dense 64-value block (`NaN` for the brick's nodes outside the band). Memory:
/// 4 bytes per brick of the box plus 512 bytes per occupied brick (O(band nodes)).
#[derive(Debug, Clone)]
pub struct BandLookup {
    dims: [usize; 3],
    bdims: [usize; 3],
    table: Vec<u32>,
    blocks: Vec<[Real; BRICK * BRICK * BRICK]>,
}

impl BandLookup {
    /// Builds the lookup of `band`. Cost O(band nodes + box nodes / 64).
    pub fn new(band: &NarrowBand) -> BandLookup {
        let dims = band.dims();
        let bdims = dims.map(|n| n.div_ceil(BRICK));
        let mut table = vec![u32::MAX; bdims[0] * bdims[1] * bdims[2]];
        let mut blocks: Vec<[Real; BRICK * BRICK * BRICK]> = Vec::new();
        for (ijk, d) in band.iter() {
            let b = ijk[0] / BRICK + bdims[0] * (ijk[1] / BRICK + bdims[1] * (ijk[2] / BRICK));
            if table[b] == u32::MAX {
                table[b] = blocks.len() as u32;
                blocks.push([Real::NAN; BRICK * BRICK * BRICK]);
            }
            let l = ijk[0] % BRICK + BRICK * (ijk[1] % BRICK + BRICK * (ijk[2] % BRICK));
            blocks[table[b] as usize][l] = d;
        }
        BandLookup {
            dims,
            bdims,
            table,
            blocks,
        }
    }

    /// The value at node `(i, j, k)`, `None` off the box or outside the band.
    #[inline]
    pub fn get(&self, i: isize, j: isize, k: isize) -> Option<Real> {
        if i < 0
            || j < 0
            || k < 0
            || i as usize >= self.dims[0]
            || j as usize >= self.dims[1]
            || k as usize >= self.dims[2]
        {
            return None;
        }
        let (i, j, k) = (i as usize, j as usize, k as usize);
        let b = self.table[i / BRICK + self.bdims[0] * (j / BRICK + self.bdims[1] * (k / BRICK))];
        if b == u32::MAX {
            return None;
        }
        let v = self.blocks[b as usize][i % BRICK + BRICK * (j % BRICK + BRICK * (k % BRICK))];
        v.is_finite().then_some(v)
    }
}

impl eno::NodeValues for BandLookup {
    #[inline]
    fn value(&self, i: isize, j: isize, k: isize) -> Option<Real> {
        self.get(i, j, k)
    }
}

/// `x` must hold one position per vertex of `mesh`.
fn check_position_count(mesh: &TriMesh, x: &[Vec3]) -> Result<(), BuildError> {
    if x.len() != mesh.vertex_count() {
        return Err(BuildError::invalid(
            "levelset.positions",
            format!(
                "{} positions for a mesh of {} vertices",
                x.len(),
                mesh.vertex_count()
            ),
        ));
    }
    Ok(())
}
