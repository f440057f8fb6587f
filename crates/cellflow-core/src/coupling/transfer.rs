//! Interpolation `I` (grid → membrane vertices) and spreading `S` (vertices → grid) on the
//! MAC grid, written as an adjoint pair.
//!
//! Each velocity component is interpolated from, and each force component spread to, its
//! own staggered location (u on x-faces, v on y-faces, w on z-faces; see [`crate::grid`]):
//!
//! ```text
//! (I u)_k,c = Σ_p  u_c(x_p) φ((x_p − X_k)/h_x) φ((y_p − Y_k)/h_y) φ((z_p − Z_k)/h_z)    [velocity]
//! (S F)_c(x_p) = Σ_k F_k,c φ(…) φ(…) φ(…) / (h_x h_y h_z)                                 [force/volume]
//! ```
//!
//! with `p` running over the points of the location of component `c` and `φ` the 1D kernel
//! ([`super::kernel`]). `F_k` is a **nodal force** (force, not a density); `S F` is a force
//! per unit volume on the faces, the `λ` slot of the fluid step. By construction
//!
//! ```text
//! Σ_p (S F)_c(x_p) u_c(x_p) h_x h_y h_z = Σ_k F_k · (I u)_k        (adjointness)
//! Σ_p (S F)_c(x_p) h_x h_y h_z = Σ_k F_k,c                         (Σφ = 1)
//! ```
//!
//! and total torque is conserved exactly when the kernel's first moment vanishes (Peskin's
//! kernels; the paper's cosine kernel shifts the point of action by ≤ 0.0215 h).
//!
//! Boundaries: a periodic axis wraps indices; a flat axis (2D through the 3D code) has one
//! point with weight 1, and the spread density is per unit depth `h_z = L_z`. **Walls:** the
//! kernel is not modified near a wall; instead every vertex must stay at least the kernel
//! half-width (2h for the 4-point kernels, 1.5h for the 3-point kernel) from each wall, so
//! the stencil never reaches a wall face (whose velocity is prescribed) or a ghost point.
//! [`Transfer::locate`] refuses positions closer than that, or outside the box, naming the
//! vertex. The paper's cases keep cells ≥ 5h from the walls.
//!
//! Data flow: [`Transfer::locate`] computes the weights of all vertices once into a
//! [`Stencils`] buffer (reused, no allocation after the first call); [`Transfer::interpolate`]
//! and [`Transfer::spread`] then use them. For the 4-point kernels a vertex is stored compact,
//! 64 bytes (per axis the first index of the face-aligned window, whether the centre-aligned
//! one starts a point lower, and two numbers: for the cosine kernel `sin θ`, `cos θ` of the
//! face-aligned phase, one `sin_cos` per axis giving both alignments, `kernel::cosine_phase`;
//! for Peskin's the two alignments' offsets, one square root each on use,
//! `kernel::peskin_phase`) and expanded to the 24 weights and indices on use; the 3-point
//! kernel stores them (288 bytes). Interpolation sums
//! each stencil's 16 x-rows into four partial sums (4-wide arithmetic, an AVX2 instance
//! chosen at run time: the same operations, the same bits), spreading writes a row whose
//! four points are consecutive and weighted as one slice. Interpolation is a gather and parallelises over
//! vertices (pure reads). Spreading parallelises without data races by colouring:
//! [`Transfer::locate`] also sorts the vertices of its set by slab of [`SLAB`] cells along
//! the outermost non-flat axis (a stable counting sort); slabs of one parity touch disjoint
//! grid rows (the stencil reaches at most 3 cells beyond its slab), so all even slabs run in
//! parallel, then all odd ones. [`Transfer::spread_sets`] spreads many sets (one per cell)
//! in **one** such pass: the task of slab `s` spreads, for every set in index order, that
//! set's vertices of slab `s` in index order. Each face value is therefore summed in an
//! order fixed by the sets and the slabs alone, so the result does not depend on the number
//! of threads (bitwise). It differs from spreading the sets one after the other only in the
//! order of the sum at each face (even-slab terms before odd-slab terms): by at most
//! `γ_K Σ|terms|`, `γ_K ≈ K ε`, for `K` terms at that face. Below [`PARALLEL_THRESHOLD`]
//! vertices in all the sets are spread one after the other (serial, index order).
//! [`Transfer::clear_touched_sets`] zeroes the touched faces with the same colouring.

use rayon::prelude::*;

use super::kernel::{cosine_phase, cosine_weights, peskin_phase, peskin_weights, Kernel};
use crate::field::{Field, MacVector};
use crate::grid::{Grid, Location, Topology};
use crate::real::has_avx2;
use crate::real::{Real, Vec3};

/// Width in cells of the spreading slabs (≥ 7 keeps slabs of equal parity apart).
pub const SLAB: usize = 8;

/// Vertices per parallel task of the interpolation.
const INTERPOLATION_CHUNK: usize = 1024;

/// Vertex count below which interpolation and spreading run serially.
pub const PARALLEL_THRESHOLD: usize = 4096;

/// Why a vertex cannot be transferred.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacementError {
    /// Index of the vertex in the array passed.
    pub vertex: usize,
    /// Its position.
    pub position: Vec3,
    /// What is wrong.
    pub why: String,
}

impl std::fmt::Display for PlacementError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "vertex {} at ({:.6e}, {:.6e}, {:.6e}): {}",
            self.vertex, self.position.x, self.position.y, self.position.z, self.why
        )
    }
}

impl std::error::Error for PlacementError {}

/// Kernel weights of one vertex: per axis, the first index and weights for points aligned
/// with the faces normal to that axis (`node`) and with cell centres (`cell`).
#[derive(Debug, Clone, Copy, Default)]
struct VertexStencil {
    /// Wrapped indices `[axis][alignment][m]`, alignment 0 = face (node), 1 = centre.
    index: [[[u32; 4]; 2]; 3],
    /// Weights `[axis][alignment][m]`.
    weight: [[[Real; 4]; 2]; 3],
}

/// The weights of one vertex for the 4-point kernels, compact (64 bytes instead of the
/// 288 of a [`VertexStencil`]): per axis the first index of the face-aligned window
/// (wrapped into `[0, n)` on a periodic axis, raw on a bounded one), whether the
/// centre-aligned window starts one lower (bit `a` of `down`), and two numbers from which
/// both alignments' weights follow: `(sin θ, cos θ)` of the face-aligned phase for
/// [`Kernel::Cosine4`] (`kernel::cosine_phase`), the face- and centre-aligned offsets for
/// [`Kernel::Peskin4`] (`kernel::peskin_phase`). Expanded on use by [`Transfer::expand`]:
/// the stencil arrays are read once per interpolation and once per spreading, so their size
/// is memory traffic.
#[derive(Debug, Clone, Copy, Default)]
struct CompactStencil {
    first: [i32; 3],
    down: u8,
    phase: [[Real; 2]; 3],
}

/// The kernel weights of a set of vertices on one grid (see [`Transfer::locate`]): compact
/// ones for the 4-point kernels, full ones for the 3-point kernel (one of the two is used).
#[derive(Debug, Clone, Default)]
pub struct Stencils {
    v: Vec<VertexStencil>,
    c: Vec<CompactStencil>,
    /// Vertex order by slab, and the slab boundaries in it (spreading colours).
    order: Vec<u32>,
    slab_start: Vec<usize>,
    counts: Vec<usize>,
}

impl Stencils {
    /// An empty buffer.
    pub fn new() -> Self {
        Self::default()
    }
    /// Number of vertices located.
    pub fn len(&self) -> usize {
        self.v.len().max(self.c.len())
    }
    /// Whether no vertex is located.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Forgets every located vertex (keeps the storage).
    pub fn clear(&mut self) {
        self.v.clear();
        self.c.clear();
        self.order.clear();
        self.slab_start.clear();
        self.counts.clear();
    }
}

/// Interpolation and spreading on one grid with one kernel.
#[derive(Debug, Clone)]
pub struct Transfer {
    grid: Grid,
    kernel: Kernel,
    /// Axis along which spreading slabs are cut (`None`: always serial).
    slab_axis: Option<usize>,
}

impl Transfer {
    /// The transfer operators of `grid` with `kernel`.
    pub fn new(grid: &Grid, kernel: Kernel) -> Transfer {
        let n = grid.n();
        let slab_axis = (0..3)
            .rev()
            .find(|&a| grid.topology()[a] != Topology::Flat && n[a] / SLAB >= 4);
        Transfer {
            grid: grid.clone(),
            kernel,
            slab_axis,
        }
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The kernel.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Smallest distance a vertex may have from a wall (kernel half-width times `h`), per axis.
    pub fn wall_clearance(&self) -> [Real; 3] {
        let h = self.grid.h();
        [0, 1, 2].map(|a| self.kernel.half_width() * h[a])
    }

    /// Checks that every vertex is finite, inside the box along bounded axes and at least
    /// [`Transfer::wall_clearance`] from every wall. Periodic positions may lie anywhere.
    pub fn check_positions(&self, x: &[Vec3]) -> Result<(), PlacementError> {
        let o = self.grid.origin();
        let l = self.grid.lengths();
        let topo = self.grid.topology();
        let clear = self.wall_clearance();
        for (k, p) in x.iter().enumerate() {
            let pa = p.to_array();
            if !pa.iter().all(|c| c.is_finite()) {
                return Err(PlacementError {
                    vertex: k,
                    position: *p,
                    why: "position is not finite".into(),
                });
            }
            for a in 0..3 {
                if topo[a] != Topology::Bounded {
                    continue;
                }
                let d = (pa[a] - o[a]).min(o[a] + l[a] - pa[a]);
                if d < clear[a] {
                    let axis = ["x", "y", "z"][a];
                    let why = if d < 0.0 {
                        format!("outside the domain along {axis}")
                    } else {
                        format!(
                            "{d:.4e} from a wall normal to {axis}, closer than the kernel \
                             half-width {:.4e} ({} h); keep cells at least that far from walls",
                            clear[a],
                            self.kernel.half_width()
                        )
                    };
                    return Err(PlacementError {
                        vertex: k,
                        position: *p,
                        why,
                    });
                }
            }
        }
        Ok(())
    }

    /// Computes the kernel weights of the vertices `x` into `st` (overwrites it; reuses its
    /// storage). Errors as [`Transfer::check_positions`].
    pub fn locate(&self, x: &[Vec3], st: &mut Stencils) -> Result<(), PlacementError> {
        self.check_positions(x)?;
        let n = self.grid.n();
        let h = self.grid.h();
        let o = self.grid.origin();
        let topo = self.grid.topology();
        let kernel = self.kernel;
        if matches!(kernel, Kernel::Cosine4 | Kernel::Peskin4) {
            st.v.clear();
            st.c.resize(x.len(), CompactStencil::default());
            let fill = |p: &Vec3, cs: &mut CompactStencil| {
                let pa = p.to_array();
                cs.down = 0;
                for a in 0..3 {
                    if topo[a] == Topology::Flat {
                        cs.first[a] = 0;
                        cs.phase[a] = [0.0, 1.0];
                        continue;
                    }
                    let s = (pa[a] - o[a]) / h[a];
                    let (first, down, p0, p1) = if kernel == Kernel::Cosine4 {
                        cosine_phase(s)
                    } else {
                        peskin_phase(s)
                    };
                    cs.phase[a] = [p0, p1];
                    if down {
                        cs.down |= 1 << a;
                    }
                    cs.first[a] = if topo[a] == Topology::Periodic {
                        first.rem_euclid(n[a] as i64) as i32
                    } else {
                        first as i32
                    };
                }
            };
            if x.len() >= PARALLEL_THRESHOLD {
                st.c.par_iter_mut()
                    .zip(x.par_iter())
                    .for_each(|(cs, p)| fill(p, cs));
            } else {
                for (cs, p) in st.c.iter_mut().zip(x) {
                    fill(p, cs);
                }
            }
        } else {
            st.c.clear();
            self.locate_full(x, st);
        }
        self.colour(x, st);
        Ok(())
    }

    /// The full weights of every vertex (the 3-point kernel).
    fn locate_full(&self, x: &[Vec3], st: &mut Stencils) {
        let n = self.grid.n();
        let h = self.grid.h();
        let o = self.grid.origin();
        let topo = self.grid.topology();
        let kernel = self.kernel;
        st.v.resize(x.len(), VertexStencil::default());
        let fill = |p: &Vec3, vs: &mut VertexStencil| {
            let pa = p.to_array();
            for a in 0..3 {
                if topo[a] == Topology::Flat {
                    vs.index[a] = [[0; 4]; 2];
                    vs.weight[a] = [[1.0, 0.0, 0.0, 0.0]; 2];
                    continue;
                }
                let s = (pa[a] - o[a]) / h[a];
                for (align, shift) in [(0usize, 0.0), (1usize, 0.5)] {
                    let mut w = [0.0; 4];
                    let first = kernel.weights(s - shift, &mut w);
                    let mut idx = [0u32; 4];
                    let na = n[a] as i64;
                    if topo[a] == Topology::Periodic {
                        // One division per axis, then wrap by subtraction.
                        let j0 = first.rem_euclid(na);
                        for (m, im) in idx.iter_mut().enumerate() {
                            let mut j = j0 + m as i64;
                            while j >= na {
                                j -= na;
                            }
                            *im = j as u32;
                        }
                    } else {
                        // Within bounds by the clearance check (zero-weight points may
                        // touch the ghost layer at −1 or n: stored as n+1 ⇒ clamp).
                        for (m, im) in idx.iter_mut().enumerate() {
                            *im = (first + m as i64).clamp(0, na) as u32;
                        }
                    }
                    vs.index[a][align] = idx;
                    vs.weight[a][align] = w;
                }
            }
        };
        if x.len() >= PARALLEL_THRESHOLD {
            st.v.par_iter_mut()
                .zip(x.par_iter())
                .for_each(|(vs, p)| fill(p, vs));
        } else {
            for (vs, p) in st.v.iter_mut().zip(x) {
                fill(p, vs);
            }
        }
    }

    /// The full stencil of a compact one: the cosine weights from `(sin θ, cos θ)`, the
    /// centre-aligned ones from the phase `θ ∓ π/4` (the formulas of
    /// `kernel::cosine_weights`); Peskin's from the two offsets (`kernel::peskin_weights`,
    /// one square root each); the indices wrapped (periodic) or clamped (bounded, as
    /// [`Transfer::locate_full`]).
    #[inline(always)]
    fn expand(&self, cs: &CompactStencil) -> VertexStencil {
        let n = self.grid.n();
        let topo = self.grid.topology();
        let mut vs = VertexStencil::default();
        for a in 0..3 {
            if topo[a] == Topology::Flat {
                vs.weight[a] = [[1.0, 0.0, 0.0, 0.0]; 2];
                continue;
            }
            let [p0, p1] = cs.phase[a];
            let down = cs.down & (1 << a) != 0;
            vs.weight[a] = if self.kernel == Kernel::Cosine4 {
                cosine_weights(p0, p1, down)
            } else {
                [peskin_weights(p0), peskin_weights(p1)]
            };
            let na = n[a] as i32;
            let f0 = cs.first[a];
            if topo[a] == Topology::Periodic {
                let f1 = if !down {
                    f0
                } else if f0 == 0 {
                    na - 1
                } else {
                    f0 - 1
                };
                for (align, f) in [f0, f1].into_iter().enumerate() {
                    for m in 0..4 {
                        let mut j = f + m as i32;
                        while j >= na {
                            j -= na;
                        }
                        vs.index[a][align][m] = j as u32;
                    }
                }
            } else {
                let f1 = f0 - i32::from(down);
                for (align, f) in [f0, f1].into_iter().enumerate() {
                    for m in 0..4 {
                        vs.index[a][align][m] = (f + m as i32).clamp(0, na) as u32;
                    }
                }
            }
        }
        vs
    }

    /// The full stencil of vertex `k` of `st`.
    #[inline(always)]
    fn stencil(&self, st: &Stencils, k: usize) -> VertexStencil {
        match st.c.get(k) {
            Some(cs) => self.expand(cs),
            None => st.v[k],
        }
    }

    /// Slab colouring of the located vertices `x` (see the module notes).
    fn colour(&self, x: &[Vec3], st: &mut Stencils) {
        let n = self.grid.n();
        let h = self.grid.h();
        let o = self.grid.origin();
        // Slab colouring for the parallel spread: a stable counting sort of the vertices by
        // slab (`counts` doubles as the fill cursor, so nothing is allocated once grown).
        st.order.clear();
        st.slab_start.clear();
        st.counts.clear();
        if let Some(a) = self.slab_axis {
            let nslab = (n[a] / SLAB) & !1; // even, ≥ 4
            let slab_of = |p: &Vec3| -> usize {
                let c = ((p.to_array()[a] - o[a]) / h[a]).floor() as i64;
                let c = c.rem_euclid(n[a] as i64) as usize;
                (c / SLAB).min(nslab - 1)
            };
            st.counts.resize(nslab, 0);
            for p in x {
                st.counts[slab_of(p)] += 1;
            }
            st.slab_start.push(0);
            for s in 0..nslab {
                let last = st.slab_start[s];
                st.slab_start.push(last + st.counts[s]);
                st.counts[s] = last;
            }
            st.order.resize(x.len(), 0);
            for (k, p) in x.iter().enumerate() {
                let s = slab_of(p);
                st.order[st.counts[s]] = k as u32;
                st.counts[s] += 1;
            }
        }
    }

    /// Interpolates the face velocity `u` to the located vertices: **overwrites**
    /// `out[k] = (I u)_k`. `out.len()` must equal the number of located vertices.
    pub fn interpolate(&self, st: &Stencils, u: &MacVector, out: &mut [Vec3]) {
        assert_eq!(out.len(), st.len(), "interpolate: output length");
        let wide = has_avx2();
        let run = |start: usize, o: &mut [Vec3]| {
            #[cfg(target_arch = "x86_64")]
            if wide {
                // SAFETY: `has_avx2` checked at run time that this CPU executes AVX2.
                return unsafe { self.interpolate_range_avx2(st, u, start, o) };
            }
            let _ = wide;
            self.interpolate_range(st, u, start, o)
        };
        if out.len() >= PARALLEL_THRESHOLD {
            out.par_chunks_mut(INTERPOLATION_CHUNK)
                .enumerate()
                .for_each(|(c, o)| run(c * INTERPOLATION_CHUNK, o));
        } else {
            run(0, out);
        }
    }

    /// `out[i] = (I u)_{start + i}`.
    #[inline(always)]
    fn interpolate_range(&self, st: &Stencils, u: &MacVector, start: usize, out: &mut [Vec3]) {
        for (i, o) in out.iter_mut().enumerate() {
            let vs = &self.stencil(st, start + i);
            *o = Vec3::new(
                gather(&u.x, vs, 0),
                gather(&u.y, vs, 1),
                gather(&u.z, vs, 2),
            );
        }
    }

    /// [`Transfer::interpolate_range`] compiled for AVX2: the same operations in the same
    /// order on 4-wide registers (Rust does not contract into FMA), so the same bits.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn interpolate_range_avx2(&self, st: &Stencils, u: &MacVector, start: usize, out: &mut [Vec3]) {
        self.interpolate_range(st, u, start, out)
    }

    /// Spreads the nodal forces `force` (one per located vertex) to the faces: **adds**
    /// `S F` (force per unit volume) to `f`. Ghost and wall-face values are not touched.
    pub fn spread(&self, st: &Stencils, force: &[Vec3], f: &mut MacVector) {
        self.spread_sets(1, |_| (st, force), f);
    }

    /// Spreads `count` sets of located vertices and their nodal forces in one pass (set `i`
    /// is `set(i)`, e.g. one per cell): **adds** `Σ_i S_i F_i` to `f`. With at least
    /// [`PARALLEL_THRESHOLD`] vertices in all, every set's vertices of one slab are spread
    /// by one task (sets in index order, vertices in index order), even slabs in parallel,
    /// then odd ones (see the module notes): the result does not depend on the thread
    /// count. Below the threshold, or on grids too small for slabs, sets and vertices are
    /// spread one after the other in index order.
    pub fn spread_sets<'a, S>(&self, count: usize, set: S, f: &mut MacVector)
    where
        S: Fn(usize) -> (&'a Stencils, &'a [Vec3]) + Sync,
    {
        let inv_vol = 1.0 / self.grid.cell_volume();
        let mut total = 0;
        let mut coloured = self.slab_axis.is_some();
        for i in 0..count {
            let (st, force) = set(i);
            assert_eq!(force.len(), st.len(), "spread: force length of set {i}");
            total += st.len();
            coloured &= st.order.len() == st.len();
        }
        if !coloured || total < PARALLEL_THRESHOLD {
            for i in 0..count {
                let (st, force) = set(i);
                for (k, fk) in force.iter().enumerate() {
                    let vs = &self.stencil(st, k);
                    scatter(&mut f.x, vs, 0, fk.x * inv_vol);
                    scatter(&mut f.y, vs, 1, fk.y * inv_vol);
                    scatter(&mut f.z, vs, 2, fk.z * inv_vol);
                }
            }
            return;
        }
        let nslab = self.slab_count();
        let px = SharedField::new(&mut f.x);
        let py = SharedField::new(&mut f.y);
        let pz = SharedField::new(&mut f.z);
        for parity in 0..2 {
            (0..nslab / 2).into_par_iter().for_each(|half| {
                let s = 2 * half + parity;
                for i in 0..count {
                    let (st, force) = set(i);
                    if st.is_empty() {
                        continue;
                    }
                    for &k in &st.order[st.slab_start[s]..st.slab_start[s + 1]] {
                        let k = k as usize;
                        let vs = &self.stencil(st, k);
                        let fk = force[k];
                        // SAFETY: a vertex in slab s writes only rows [sW − 2, (s+1)W + 2]
                        // of the slab axis (W = SLAB); slab s + 2 starts writing at
                        // (s+2)W − 2 > (s+1)W + 2, and the slab count is even, so tasks of
                        // one parity write disjoint elements (also across the periodic
                        // wrap); the two parities run one after the other.
                        unsafe {
                            px.scatter(vs, 0, fk.x * inv_vol);
                            py.scatter(vs, 1, fk.y * inv_vol);
                            pz.scatter(vs, 2, fk.z * inv_vol);
                        }
                    }
                }
            });
        }
    }

    /// Number of spreading slabs (0 when the grid is too small to cut).
    fn slab_count(&self) -> usize {
        self.slab_axis.map_or(0, |a| (self.grid.n()[a] / SLAB) & !1)
    }

    /// Sets to zero every face value the located vertices' stencils touch (undoes a
    /// [`Transfer::spread`] into a field that was zero, at the cost of one spread).
    pub fn clear_touched(&self, st: &Stencils, f: &mut MacVector) {
        self.clear_touched_sets(1, |_| st, f);
    }

    /// [`Transfer::clear_touched`] for `count` sets at once (set `i` is `set(i)`), slab
    /// coloured and parallel like [`Transfer::spread_sets`]; zeroing does not depend on
    /// the order, so the result is the serial one exactly.
    pub fn clear_touched_sets<'a, S>(&self, count: usize, set: S, f: &mut MacVector)
    where
        S: Fn(usize) -> &'a Stencils + Sync,
    {
        let mut total = 0;
        let mut coloured = self.slab_axis.is_some();
        for i in 0..count {
            let st = set(i);
            total += st.len();
            coloured &= st.order.len() == st.len();
        }
        if !coloured || total < PARALLEL_THRESHOLD {
            for i in 0..count {
                let st = set(i);
                for k in 0..st.len() {
                    let vs = &self.stencil(st, k);
                    scatter_zero(&mut f.x, vs, 0);
                    scatter_zero(&mut f.y, vs, 1);
                    scatter_zero(&mut f.z, vs, 2);
                }
            }
            return;
        }
        let nslab = self.slab_count();
        let px = SharedField::new(&mut f.x);
        let py = SharedField::new(&mut f.y);
        let pz = SharedField::new(&mut f.z);
        for parity in 0..2 {
            (0..nslab / 2).into_par_iter().for_each(|half| {
                let s = 2 * half + parity;
                for i in 0..count {
                    let st = set(i);
                    if st.is_empty() {
                        continue;
                    }
                    for &k in &st.order[st.slab_start[s]..st.slab_start[s + 1]] {
                        let vs = &self.stencil(st, k as usize);
                        // SAFETY: as in `spread_sets` (same slabs, same stencils).
                        unsafe {
                            px.zero(vs, 0);
                            py.zero(vs, 1);
                            pz.zero(vs, 2);
                        }
                    }
                }
            });
        }
    }

    /// Total force `Σ_p (S F)_c h³` held by a face field (for conservation checks), over the
    /// stored points (wall faces included).
    pub fn total(&self, f: &MacVector) -> Vec3 {
        let vol = self.grid.cell_volume();
        Vec3::new(
            interior_sum(&f.x) * vol,
            interior_sum(&f.y) * vol,
            interior_sum(&f.z) * vol,
        )
    }
}

fn interior_sum<L: Location>(f: &Field<L>) -> Real {
    let s = f.shape();
    let mut t = 0.0;
    for k in 0..s[2] {
        for j in 0..s[1] {
            for i in 0..s[0] {
                t += f.get(i, j, k);
            }
        }
    }
    t
}

/// Alignment of axis `a` for component `c`: the face axis is node-aligned.
#[inline(always)]
fn align(a: usize, c: usize) -> usize {
    usize::from(a != c)
}

/// `(I u)_c` of one vertex: the 16 x-rows of its stencil, each row of four values
/// accumulated with the weight `w_z w_y` into four partial sums (one per x point, so the
/// loop works on 4-vectors), then contracted with the x weights.
#[inline(always)]
fn gather<L: Location>(f: &Field<L>, vs: &VertexStencil, c: usize) -> Real {
    let st = f.stride();
    let d = f.data();
    let (ix, wx) = (&vs.index[0][align(0, c)], &vs.weight[0][align(0, c)]);
    let (iy, wy) = (&vs.index[1][align(1, c)], &vs.weight[1][align(1, c)]);
    let (iz, wz) = (&vs.index[2][align(2, c)], &vs.weight[2][align(2, c)]);
    // The x points are consecutive unless the window wraps a periodic axis.
    let contiguous = ix[3] == ix[0] + 3;
    let mut acc = [0.0; 4];
    for m3 in 0..4 {
        if wz[m3] == 0.0 {
            continue;
        }
        let bz = st[2] * (iz[m3] as usize + 1);
        for m2 in 0..4 {
            let w = wz[m3] * wy[m2];
            let b = bz + st[1] * (iy[m2] as usize + 1) + 1;
            let row: [Real; 4] = if contiguous {
                let s = b + ix[0] as usize;
                let r = &d[s..s + 4];
                [r[0], r[1], r[2], r[3]]
            } else {
                ix.map(|i| d[b + i as usize])
            };
            for m in 0..4 {
                acc[m] += w * row[m];
            }
        }
    }
    wx[0] * acc[0] + wx[1] * acc[1] + wx[2] * acc[2] + wx[3] * acc[3]
}

/// Calls `row(first, w₂)` for every x-row of component `c`'s stencil with a non-zero
/// `w₂ = w_z w_y`, in a fixed order (z outer, y inner): `first` is the linear index of the
/// row's point at x offset 0 of the grid, so its points are `first + ix[m]`.
#[inline(always)]
fn for_each_row(
    stride: [usize; 3],
    vs: &VertexStencil,
    c: usize,
    mut row: impl FnMut(usize, Real),
) {
    let (iy, wy) = (&vs.index[1][align(1, c)], &vs.weight[1][align(1, c)]);
    let (iz, wz) = (&vs.index[2][align(2, c)], &vs.weight[2][align(2, c)]);
    for m3 in 0..4 {
        if wz[m3] == 0.0 {
            continue;
        }
        let bz = stride[2] * (iz[m3] as usize + 1);
        for m2 in 0..4 {
            let w2 = wz[m3] * wy[m2];
            if w2 == 0.0 {
                continue;
            }
            row(bz + stride[1] * (iy[m2] as usize + 1) + 1, w2);
        }
    }
}

/// Calls `add(index, value · w)` for every point of component `c`'s stencil with a
/// non-zero weight `w = (w_z w_y) w_x` (the order of [`for_each_point`]), or, for a row
/// whose four x points are consecutive and all weighted, `add4(first index, [value · w; 4])`
/// once.
#[inline(always)]
fn scatter_rows(
    stride: [usize; 3],
    vs: &VertexStencil,
    c: usize,
    value: Real,
    mut add: impl FnMut(usize, Real),
    mut add4: impl FnMut(usize, [Real; 4]),
) {
    let (ix, wx) = (&vs.index[0][align(0, c)], &vs.weight[0][align(0, c)]);
    let dense = ix[3] == ix[0] + 3 && wx.iter().all(|&w| w != 0.0);
    for_each_row(stride, vs, c, |b, w2| {
        if dense {
            add4(b + ix[0] as usize, wx.map(|w| value * (w2 * w)));
        } else {
            for m in 0..4 {
                if wx[m] != 0.0 {
                    add(b + ix[m] as usize, value * (w2 * wx[m]));
                }
            }
        }
    });
}

/// Calls `f(linear index, weight)` for every point of component `c`'s stencil whose weight
/// is non-zero, in a fixed order (z outermost, x innermost); `stride` is the field's.
#[inline(always)]
fn for_each_point(
    stride: [usize; 3],
    vs: &VertexStencil,
    c: usize,
    mut f: impl FnMut(usize, Real),
) {
    let (ix, wx) = (&vs.index[0][align(0, c)], &vs.weight[0][align(0, c)]);
    for_each_row(stride, vs, c, |b, w2| {
        for m1 in 0..4 {
            if wx[m1] != 0.0 {
                f(b + ix[m1] as usize, w2 * wx[m1]);
            }
        }
    });
}

#[inline(always)]
fn scatter<L: Location>(f: &mut Field<L>, vs: &VertexStencil, c: usize, value: Real) {
    let st = f.stride();
    let d = std::cell::Cell::from_mut(f.data_mut()).as_slice_of_cells();
    scatter_rows(
        st,
        vs,
        c,
        value,
        |e, v| d[e].set(d[e].get() + v),
        |e, v| {
            for (x, v) in d[e..e + 4].iter().zip(v) {
                x.set(x.get() + v);
            }
        },
    );
}

/// Zeroes every point a spread of this stencil can have written (non-zero weight).
#[inline(always)]
fn scatter_zero<L: Location>(f: &mut Field<L>, vs: &VertexStencil, c: usize) {
    let st = f.stride();
    let d = f.data_mut();
    for_each_point(st, vs, c, |e, _| d[e] = 0.0);
}

/// A field written from several threads at provably disjoint elements.
struct SharedField {
    ptr: *mut Real,
    len: usize,
    stride: [usize; 3],
}

// SAFETY: only used by `Transfer::spread_sets` and `Transfer::clear_touched_sets`, whose
// colouring guarantees disjoint writes.
unsafe impl Sync for SharedField {}
unsafe impl Send for SharedField {}

impl SharedField {
    fn new<L: Location>(f: &mut Field<L>) -> SharedField {
        let stride = f.stride();
        let d = f.data_mut();
        SharedField {
            ptr: d.as_mut_ptr(),
            len: d.len(),
            stride,
        }
    }

    /// # Safety
    /// No other thread may write the elements this stencil touches concurrently.
    unsafe fn scatter(&self, vs: &VertexStencil, c: usize, value: Real) {
        scatter_rows(
            self.stride,
            vs,
            c,
            value,
            |e, v| {
                assert!(e < self.len);
                // SAFETY: `e` is in bounds (checked) and, by the caller's contract, no other
                // thread touches this element concurrently.
                unsafe {
                    *self.ptr.add(e) += v;
                }
            },
            |e, v| {
                assert!(e + 4 <= self.len);
                // SAFETY: `e..e + 4` is in bounds (checked) and, by the caller's contract,
                // no other thread touches these elements concurrently; the slice lives
                // only for this row.
                let r = unsafe { std::slice::from_raw_parts_mut(self.ptr.add(e), 4) };
                for (x, v) in r.iter_mut().zip(v) {
                    *x += v;
                }
            },
        );
    }

    /// # Safety
    /// As [`SharedField::scatter`].
    unsafe fn zero(&self, vs: &VertexStencil, c: usize) {
        for_each_point(self.stride, vs, c, |e, _| {
            assert!(e < self.len);
            // SAFETY: as in `scatter`.
            unsafe {
                *self.ptr.add(e) = 0.0;
            }
        });
    }
}
