//! Variable viscosity: the stress-divergence operator on the MAC grid and its implicit
//! solve with the constant-coefficient direct solver as preconditioner.
//!
//! # Equation
//!
//! With a viscosity `μ(x) = μ_out m(x)` (`m` the ratio to the suspending fluid's viscosity:
//! 1 outside the cells, `λ` inside), the dimensionless viscous term of the momentum equation
//! is `ν ∇·[m (∇u + ∇uᵀ)]`, `ν = 1/Re` built on `μ_out`. Where `m ≡ 1` and `∇·u = 0` it is
//! `ν ∇²u`, the constant-coefficient term of [`super::stepper`].
//!
//! # Discretisation (MAC, second order)
//!
//! The stress `τ = m (∇u + ∇uᵀ)` lives where its differences are centred:
//!
//! | component | location | value |
//! |---|---|---|
//! | `τ_aa` | cell centres | `2 m_c (u_a(i_a + 1) − u_a(i_a)) / h_a` |
//! | `τ_ab`, `a ≠ b` | edges nodal in `a` and `b`, centred in the third axis `c` | `m_e [(u_a(q) − u_a(q − e_b))/h_b + (u_b(q) − u_b(q − e_a))/h_a]` |
//!
//! and `(A u)_a = (∇·τ)_a` at the `a`-faces is the divergence of the row:
//! `(τ_aa(p) − τ_aa(p − e_a))/h_a + Σ_{b≠a} (τ_ab(p + e_b) − τ_ab(p))/h_b`. Ghost values are
//! those of [`super::bc`]: periodic copies; at a wall the normal component's wall face is 0 and
//! the tangential component's ghost is the quadratic extrapolation through the wall velocity,
//! `u₋₁ = (8U_w − 6u₀ + u₁)/3`, so that the one-sided wall derivative is
//! `(9u₀ − u₁ − 8U_w)/(3h)`, second order. With `m ≡ 1` the operator is exactly
//! `L u + G D u` (the vector Laplacian of [`crate::ops::axis`], walls included, plus the
//! gradient of the divergence), tested; on a periodic box it is symmetric and dissipative,
//! `⟨A u, u⟩ = −Σ τ : ∇u h³ ≤ 0`, tested.
//!
//! Viscosity locations: `m_c` at the cell centres, `m_e` at the three edge families
//! ([`ViscosityField`]), either sampled from a function or averaged from the centres over the
//! four cells around each edge. The harmonic mean is the one that makes a layer with a jump
//! in `m` exact (a shear layer's `τ_xy` is continuous, so the velocity difference across an
//! edge is `τ h (1/m₁ + 1/m₂)/2`), tested on a two-viscosity Couette flow.
//!
//! # The implicit solve
//!
//! The viscous step solves `(I − α A) u = r` (`α = νΔt` backward Euler, `νΔt/2`
//! Crank–Nicolson) on the unknown faces, the walls' contribution `α A(u_walls)` moved to the
//! right-hand side. `A` couples the components and has variable coefficients, so it is solved
//! by flexible GMRES ([`crate::coupling::gmres`]) right-preconditioned by the three
//! constant-coefficient Helmholtz solves `(I − α m̄ L)⁻¹` of the fluid step's own solvers (the
//! FFT/DCT direct solver or multigrid): the approach of Fai, Griffith, Mori & Peskin (SIAM
//! J. Sci. Comput. 35, 2013, "Immersed boundary method for variable viscosity and variable
//! density problems using fast constant-coefficient linear solvers I"). In the Stokes limit
//! `P⁻¹A` has its spectrum in `[m_min/m̄, 2 m_max/m̄]` (divergence-free modes see `m L`,
//! gradient modes `2 m L`), so the iteration count grows with the contrast, not with the
//! grid. `m̄ = √(2 m_min m_max)` is the geometric centre of that interval; GMRES is nearly
//! indifferent to it (measured, `tests/fluid_viscosity.rs`: `m̄` = `m_min`, the geometric or
//! arithmetic mean or `m_max` change the counts by at most two). Measured at the default
//! rtol 1e-8 ([`ViscousSolveOptions`]): 19–25 iterations for the smooth 3:1 manufactured
//! fields on 8³–64³; 29–30 and 25 for a ball of ratio 0.1 and 5 at viscous number 1000 on
//! 16³ and 32³ (independent of the grid); 14–16 for the tank-treading RBC at λ = 0.29.
//! Each iteration is three constant-coefficient solves and one application of `A` (the
//! stresses computed once on centres and edges, then their divergence), so the
//! variable-viscosity stage costs tens of the constant one's (BENCHMARKS.md). The step is as stable as the
//! constant-coefficient one (backward Euler: L-stable; no time-step bound from the
//! viscosity, since the whole operator is implicit).
//!
//! # The excess and the default (semi-implicit) stage
//!
//! `A = L + G D + E` with the excess `E u = ∇·[(m − 1)(∇u + ∇uᵀ)]` (linear in `m`; exactly
//! zero wherever `m ≡ 1` within a face's stencil). After a projection `D uⁿ = 0`, so the
//! explicit part of any viscous stage is `L uⁿ` (the constant step's own) plus `E uⁿ`,
//! evaluated only on the tiles ([`crate::fluid::tiles`]) within one index of a value
//! `≠ 1` ([`ViscosityField::add_excess_divergence`]; tested equal to `A(m)u − A(1)u` at
//! every face). The field keeps, per tile, the range and the index box of its values
//! `≠ 1`, and [`ViscosityField::set_centres_in`] refreshes only the tiles whose centres
//! changed (the cells' boxes before and after) and the edges they reach, so the per-step
//! cost of a contrast follows the cells' volume, not the grid's (`ContrastScheme::
//! SemiImplicit`, the default: the tank-treading RBC at λ = 0.29 on 80³ costs about 1.3×
//! the λ = 1 step, BENCHMARKS.md).
//!
//! Units: dimensionless (lengths in `L_c`, `m` a ratio). Reference for the staggered stress
//! discretisation: Harlow & Welch (1965); for the variable-coefficient form on the MAC grid,
//! e.g. Fai et al. (2013) §2.2.

use rayon::prelude::*;

use crate::coupling::gmres::{Gmres, GmresOptions, GmresStats};
use crate::error::{BuildError, SolveError};
use crate::field::{Field, MacVector};
use crate::fluid::bc::{fill_ghosts_velocity, FluidBoundaries};
use crate::fluid::tiles::TileMask;
use crate::grid::{Center, Grid, Location};
use crate::ops::axis::OperatorSpec;
use crate::poisson::EllipticSolver;
use crate::real::{Real, Vec3};

/// How the fluid step's viscous stage treats a viscosity field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum ContrastScheme {
    /// The whole variable operator implicit: GMRES with the constant-coefficient
    /// preconditioner ([`ViscousSolve`]), to its tolerance every step (15–30 iterations of
    /// three direct solves: about 20× the constant step).
    Gmres,
    /// The default. The constant part `m̄ L` implicit with `m̄ = m_max`, the remainder
    /// `A − m̄ L` explicit at `uⁿ`, as `(1 − m̄) L uⁿ` and the excess `∇·[(m − 1)(∇uⁿ +
    /// ∇uⁿᵀ)]` on the tiles the cells occupy ([`ViscosityField::add_excess_divergence`];
    /// `G D uⁿ = 0` after the previous projection): the three direct solves of the
    /// constant step and a few per cent of a stress evaluation. Exact at steady state;
    /// unconditionally stable for `m̄ ≥ m_max` (a divergence-free mode of ratio `m` is
    /// multiplied by `(1 + α|l|(m̄ − m))/(1 + α|l|m̄) ∈ (0, 1)`); in the Stokes limit the
    /// remainder's error contracts by `1 − m_min/m_max` a step, so the velocity lags the
    /// implicit one by about `(m_max/m_min − 1)` steps of its change (first order in time:
    /// `cellflow validate viscosity-contrast` measures it).
    #[default]
    SemiImplicit,
}

/// How edge values are formed from cell-centred ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeAverage {
    /// The arithmetic mean of the four cells around the edge.
    Arithmetic,
    /// The harmonic mean (exact for a layered jump in viscosity; module docs).
    Harmonic,
}

/// Values on one family of edges: nodal along the two axes other than `centred`, cell-
/// centred along `centred`; `n + 1` nodes along a nodal axis (periodic node `n` repeats
/// node 0), `n` along the centred axis. No ghosts.
#[derive(Debug, Clone, PartialEq)]
struct EdgeArray {
    dims: [usize; 3],
    data: Vec<Real>,
}

impl EdgeArray {
    fn new(grid: &Grid, centred: usize) -> Self {
        let n = grid.n();
        let dims = std::array::from_fn(|d| if d == centred { n[d] } else { n[d] + 1 });
        EdgeArray {
            dims,
            data: vec![0.0; dims[0] * dims[1] * dims[2]],
        }
    }
    #[inline(always)]
    fn at(&self, q: [isize; 3]) -> Real {
        self.data[q[0] as usize + self.dims[0] * (q[1] as usize + self.dims[1] * q[2] as usize)]
    }

    /// Sets every value to `f(q)` of its index `q`, in parallel over the planes of z.
    fn fill(&mut self, f: impl Fn([isize; 3]) -> Real + Sync) {
        let d = self.dims;
        self.data
            .par_chunks_mut(d[0] * d[1])
            .enumerate()
            .for_each(|(k, plane)| {
                for j in 0..d[1] {
                    for i in 0..d[0] {
                        plane[i + d[0] * j] = f([i as isize, j as isize, k as isize]);
                    }
                }
            });
    }
}

impl EdgeArray {
    /// The index range `[lo, hi)` along axis `d` of the edges tile `t` owns: the tile's
    /// centres, and on the last tile of a nodal axis also node `n`.
    #[inline(always)]
    fn span(&self, mask: &TileMask, t: usize, d: usize) -> (usize, usize) {
        let (lo, hi) = mask.span(t, d);
        (
            lo,
            if t + 1 == mask.tiles()[d] {
                self.dims[d]
            } else {
                hi
            },
        )
    }

    /// As [`EdgeArray::fill`] on the edges owned by the tiles of `mask` only.
    fn fill_tiles(&mut self, mask: &TileMask, f: impl Fn([isize; 3]) -> Real + Sync) {
        let d = self.dims;
        let this = EdgeArray {
            dims: d,
            data: Vec::new(),
        };
        self.data
            .par_chunks_mut(d[0] * d[1])
            .enumerate()
            .for_each(|(k, plane)| {
                let tz = mask.tile_of([0, 0, k])[2];
                for (tx, ty) in mask.layer(tz) {
                    let (x0, x1) = this.span(mask, tx, 0);
                    for j in this.span(mask, ty, 1).0..this.span(mask, ty, 1).1 {
                        for i in x0..x1 {
                            plane[i + d[0] * j] = f([i as isize, j as isize, k as isize]);
                        }
                    }
                }
            });
    }

    /// Calls `f(index, value)` on each value owned by tile `t`.
    fn for_tile(&self, mask: &TileMask, t: [usize; 3], mut f: impl FnMut([usize; 3], Real)) {
        let d = self.dims;
        let (x0, x1) = self.span(mask, t[0], 0);
        for k in self.span(mask, t[2], 2).0..self.span(mask, t[2], 2).1 {
            for j in self.span(mask, t[1], 1).0..self.span(mask, t[1], 1).1 {
                let a = x0 + d[0] * (j + d[1] * k);
                for (q, &v) in self.data[a..a + (x1 - x0)].iter().enumerate() {
                    f([x0 + q, j, k], v);
                }
            }
        }
    }
}

/// The two nodal axes `(a, b)`, `a < b`, of the edge family centred along `c`.
fn nodal_axes(c: usize) -> (usize, usize) {
    match c {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

/// The viscosity ratio `m` at the cell centres and the three edge families (module docs),
/// with the range of the values each tile owns ([`crate::fluid::tiles`]): a field that
/// differs from 1 only near the cells is updated, and its excess over 1 applied, on the
/// tiles it occupies.
#[derive(Debug, Clone, PartialEq)]
pub struct ViscosityField {
    centre: Field<Center>,
    /// `edge[c]`: the edges centred along axis `c` (c = 2: the xy-edges of `τ_xy`).
    edge: [EdgeArray; 3],
    range: (Real, Real),
    /// Per tile: what it owns ([`TileStat`]).
    tile_stat: Vec<TileStat>,
    /// The tiles within one index of a value `≠ 1`: the faces where
    /// [`ViscosityField::add_excess_divergence`] can be non-zero.
    excess: TileMask,
    /// Scratch for the changed tiles grown by one (the edges they reach).
    reach: TileMask,
}

/// The centre and edge values a tile owns: their smallest and largest, whether all are
/// positive and finite, and the index box `[lo, hi]` of those that differ from 1 (`None`:
/// all are 1).
#[derive(Debug, Clone, Copy, PartialEq)]
struct TileStat {
    min: Real,
    max: Real,
    ok: bool,
    off_one: Option<([usize; 3], [usize; 3])>,
}

impl TileStat {
    const ONE: TileStat = TileStat {
        min: 1.0,
        max: 1.0,
        ok: true,
        off_one: None,
    };
    const EMPTY: TileStat = TileStat {
        min: Real::INFINITY,
        max: Real::NEG_INFINITY,
        ok: true,
        off_one: None,
    };

    #[inline(always)]
    fn take(&mut self, q: [usize; 3], v: Real) {
        self.min = self.min.min(v);
        self.max = self.max.max(v);
        self.ok &= v.is_finite() && v > 0.0;
        if v != 1.0 {
            self.off_one = Some(match self.off_one {
                None => (q, q),
                Some((lo, hi)) => (
                    std::array::from_fn(|d| lo[d].min(q[d])),
                    std::array::from_fn(|d| hi[d].max(q[d])),
                ),
            });
        }
    }
}

impl ViscosityField {
    fn empty(grid: &Grid) -> Self {
        let tiles = TileMask::none(grid);
        let t = tiles.tiles();
        ViscosityField {
            centre: Field::zeros(grid),
            edge: std::array::from_fn(|c| EdgeArray::new(grid, c)),
            range: (1.0, 1.0),
            tile_stat: vec![TileStat::ONE; t[0] * t[1] * t[2]],
            excess: tiles.clone(),
            reach: tiles,
        }
    }

    /// `m` sampled from `f` at the cell centres and the edges.
    ///
    /// Errors: a value that is not positive and finite (the error names the point).
    pub fn from_fn(grid: &Grid, f: impl Fn(Vec3) -> Real + Sync) -> Result<Self, BuildError> {
        let mut field = Self::empty(grid);
        field.centre.fill_with(grid, &f);
        crate::fluid::bc::fill_ghosts_center(grid, &mut field.centre);
        let (h, o) = (grid.h(), grid.origin());
        for (c, e) in field.edge.iter_mut().enumerate() {
            e.fill(|q| {
                let at = |a: usize| {
                    let off = if a == c { 0.5 } else { 0.0 };
                    o[a] + (q[a] as Real + off) * h[a]
                };
                f(Vec3::new(at(0), at(1), at(2)))
            });
        }
        field.reach.fill();
        field.refresh()?;
        Ok(field)
    }

    /// `m` given at the cell centres (interior values of `centre`), the edges averaged from
    /// the four cells around each (walls: the cell itself, periodic axes: wrapped).
    ///
    /// Errors: a shape that is not `grid`'s, a value that is not positive and finite.
    pub fn from_centres(
        grid: &Grid,
        centre: &Field<Center>,
        average: EdgeAverage,
    ) -> Result<Self, BuildError> {
        let mut f = Self::empty(grid);
        f.set_centres(grid, centre, average)?;
        Ok(f)
    }

    /// Replaces the values by `centre` and its edge averages, in place.
    ///
    /// Errors: as [`ViscosityField::from_centres`]; on error the field is unchanged only in
    /// its shape, and must not be used.
    pub fn set_centres(
        &mut self,
        grid: &Grid,
        centre: &Field<Center>,
        average: EdgeAverage,
    ) -> Result<(), BuildError> {
        self.set_centres_in(grid, centre, average, &TileMask::all(grid))
    }

    /// As [`ViscosityField::set_centres`] where `centre` may differ from the field only on
    /// the tiles of `changed`: the centres of those tiles are copied, the edges they reach
    /// (the tiles grown by one) averaged again, and the ranges of those tiles recomputed.
    /// No allocation; the cost is that of the tiles (the coupled step refreshes the field
    /// every step as the cells move, on the tiles the cells occupied before and after).
    ///
    /// Errors: as [`ViscosityField::from_centres`], or a mask of another grid.
    pub fn set_centres_in(
        &mut self,
        grid: &Grid,
        centre: &Field<Center>,
        average: EdgeAverage,
        changed: &TileMask,
    ) -> Result<(), BuildError> {
        if centre.shape() != grid.shape::<Center>()
            || !self.fits(grid)
            || changed.tiles() != self.excess.tiles()
        {
            return Err(BuildError::invalid(
                "viscosity",
                format!(
                    "a centre field of shape {:?} (tiles {:?}) for a grid of {:?} cells",
                    centre.shape(),
                    changed.tiles(),
                    grid.n()
                ),
            ));
        }
        for t in changed.iter() {
            let (x0, x1) = changed.span(t[0], 0);
            for k in changed.span(t[2], 2).0..changed.span(t[2], 2).1 {
                for j in changed.span(t[1], 1).0..changed.span(t[1], 1).1 {
                    let (a, b) = (centre.idx(x0, j, k), centre.idx(x1 - 1, j, k) + 1);
                    self.centre.data_mut()[a..b].copy_from_slice(&centre.data()[a..b]);
                }
            }
        }
        crate::fluid::bc::fill_ghosts_center(grid, &mut self.centre);
        changed.dilate_into(&mut self.reach);
        let c = View::of(&self.centre);
        for (cax, e) in self.edge.iter_mut().enumerate() {
            let (a, b) = nodal_axes(cax);
            e.fill_tiles(&self.reach, |q| {
                let mut vals = [0.0; 4];
                for (s, v) in vals.iter_mut().enumerate() {
                    let mut p = q;
                    p[a] -= (s & 1) as isize;
                    p[b] -= (s >> 1) as isize;
                    *v = c.at(p);
                }
                match average {
                    EdgeAverage::Arithmetic => 0.25 * vals.iter().sum::<Real>(),
                    EdgeAverage::Harmonic => 4.0 / vals.iter().map(|v| 1.0 / v).sum::<Real>(),
                }
            });
        }
        self.refresh()
    }

    /// Recomputes the statistics of the tiles of `self.reach`, the whole range and the
    /// excess tiles; checks every value is positive and finite (the error names the first
    /// bad one). The range is an exact min/max, so independent of the thread count.
    fn refresh(&mut self) -> Result<(), BuildError> {
        let reach = &self.reach;
        let (centre, edge) = (&self.centre, &self.edge);
        self.tile_stat
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, r)| {
                let t = reach.tile(i);
                if !reach.contains(t) {
                    return;
                }
                let mut acc = TileStat::EMPTY;
                let (x0, x1) = reach.span(t[0], 0);
                for k in reach.span(t[2], 2).0..reach.span(t[2], 2).1 {
                    for j in reach.span(t[1], 1).0..reach.span(t[1], 1).1 {
                        let a = centre.idx(x0, j, k);
                        for (q, &v) in centre.data()[a..a + (x1 - x0)].iter().enumerate() {
                            acc.take([x0 + q, j, k], v);
                        }
                    }
                }
                for e in edge {
                    e.for_tile(reach, t, |q, v| acc.take(q, v));
                }
                *r = acc;
            });
        let mut all = (Real::INFINITY, Real::NEG_INFINITY, true);
        self.excess.clear();
        for r in &self.tile_stat {
            all = (all.0.min(r.min), all.1.max(r.max), all.2 && r.ok);
            // A face reads values at most one index away along each axis.
            if let Some((lo, hi)) = r.off_one {
                self.excess.add_box(
                    std::array::from_fn(|d| lo[d] as isize - 1),
                    std::array::from_fn(|d| hi[d] - lo[d] + 3),
                );
            }
        }
        if all.2 {
            self.range = (all.0, all.1);
            return Ok(());
        }
        let good = |v: Real| v.is_finite() && v > 0.0;
        let mut bad = None;
        self.centre.for_each_interior(|i, j, k, v| {
            if !good(v) && bad.is_none() {
                bad = Some(format!("cell ({i}, {j}, {k}): {v}"));
            }
        });
        for (c, e) in self.edge.iter().enumerate() {
            if let (None, Some(n)) = (&bad, e.data.iter().position(|&v| !good(v))) {
                bad = Some(format!(
                    "edge {n} of the family centred along {c}: {}",
                    e.data[n]
                ));
            }
        }
        // The ghosts copy interior values, so a bad value is always found above.
        let what = bad.unwrap_or_else(|| "a ghost value".into());
        Err(BuildError::invalid(
            "viscosity",
            format!("the viscosity ratio must be positive and finite, got {what}"),
        ))
    }

    /// The uniform ratio `m` (no contrast).
    pub fn uniform(grid: &Grid, m: Real) -> Result<Self, BuildError> {
        Self::from_fn(grid, |_| m)
    }

    /// Smallest and largest value.
    pub fn range(&self) -> (Real, Real) {
        self.range
    }

    /// The preconditioner's constant ratio `m̄ = √(2 m_min m_max)` (module docs).
    pub fn preconditioner_ratio(&self) -> Real {
        (2.0 * self.range.0 * self.range.1).sqrt()
    }

    /// Whether the field was built for `grid`'s shape.
    pub fn fits(&self, grid: &Grid) -> bool {
        self.centre.shape() == grid.shape::<Center>()
    }

    /// The tiles where the excess `m − 1` (or a neighbouring tile's) is non-zero.
    pub fn excess_tiles(&self) -> &TileMask {
        &self.excess
    }

    /// `out += w ∇·[(m − 1)(∇u + ∇uᵀ)]` at the unknown faces of the excess tiles
    /// ([`ViscosityField::excess_tiles`]); everywhere else the term is exactly zero. With
    /// `∇·u = 0` this is `A u − L u` (module docs: `A = L + G D` where `m ≡ 1`), the part
    /// of the operator a fluid step with constant-coefficient solvers must add. `u` needs
    /// its ghosts filled. Each stress is evaluated where its face needs it (six a face),
    /// in parallel over the planes of `out`; no allocation.
    pub fn add_excess_divergence(&self, grid: &Grid, u: &MacVector, w: Real, out: &mut MacVector) {
        let specs = face_specs(grid);
        self.add_excess_component(grid, 0, &specs[0], u, w, &mut out.x);
        self.add_excess_component(grid, 1, &specs[1], u, w, &mut out.y);
        self.add_excess_component(grid, 2, &specs[2], u, w, &mut out.z);
    }

    /// Component `a` of [`ViscosityField::add_excess_divergence`] into `f`: along each row
    /// of faces (x fastest) every array is read at a fixed offset from the row's base, so
    /// the inner loop is a stream.
    fn add_excess_component<L: Location>(
        &self,
        grid: &Grid,
        a: usize,
        spec: &OperatorSpec,
        u: &MacVector,
        w: Real,
        f: &mut Field<L>,
    ) {
        let su = [u.x.stride(), u.y.stride(), u.z.stride()];
        let u = [u.x.data(), u.y.data(), u.z.data()];
        let h = grid.h();
        let mc = self.centre.data();
        let sc = self.centre.stride();
        let ex = &self.excess;
        let (b1, b2) = match a {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        // The edge family nodal in a and b is the one centred along the third axis.
        let fam = |b: usize| 3 - a - b;
        let (e1, e2) = (&self.edge[fam(b1)], &self.edge[fam(b2)]);
        let es = |e: &EdgeArray| [1, e.dims[0], e.dims[0] * e.dims[1]];
        let (es1, es2) = (es(e1), es(e2));
        let (start, dims) = (spec.start(), spec.dims());
        let st = f.stride();
        let (ua, sa) = (u[a], su[a]);
        let ghost =
            |s: [usize; 3], i: usize, j: usize, k: usize| (i + 1) + s[1] * (j + 1) + s[2] * (k + 1);
        let c2a = 2.0 / (h[a] * h[a]);
        f.data_mut()
            .par_chunks_mut(st[2])
            .enumerate()
            .filter(|(kk, _)| *kk > start[2] && *kk <= start[2] + dims[2])
            .for_each(|(kk, plane)| {
                let k = kk - 1;
                let tz = ex.tile_of([0, 0, k])[2];
                for (tx, ty) in ex.layer(tz) {
                    let (y0, y1) = ex.span(ty, 1);
                    let (x0, x1) = ex.span(tx, 0);
                    let (i0, i1) = (x0.max(start[0]), x1.min(start[0] + dims[0]));
                    if i0 >= i1 {
                        continue;
                    }
                    for j in y0.max(start[1])..y1.min(start[1] + dims[1]) {
                        let c0 = ghost(sc, i0, j, k);
                        let u0 = ghost(sa, i0, j, k);
                        let o0 = i0 + 1 + st[1] * (j + 1);
                        let row = &mut plane[o0..o0 + (i1 - i0)];
                        let edge_base = |e: &EdgeArray| i0 + e.dims[0] * (j + e.dims[1] * k);
                        let (eb1, eb2) = (edge_base(e1), edge_base(e2));
                        let (ub1, sb1) = (u[b1], su[b1]);
                        let (ub2, sb2) = (u[b2], su[b2]);
                        let (v1, v2) = (ghost(sb1, i0, j, k), ghost(sb2, i0, j, k));
                        for (q, o) in row.iter_mut().enumerate() {
                            let (c, ui) = (c0 + q, u0 + q);
                            // (τ_aa(p) − τ_aa(p − e_a)) / h_a
                            let mut s = c2a
                                * ((mc[c] - 1.0) * (ua[ui + sa[a]] - ua[ui])
                                    - (mc[c - sc[a]] - 1.0) * (ua[ui] - ua[ui - sa[a]]));
                            // (τ_ab(p + e_b) − τ_ab(p)) / h_b for the two other axes b.
                            for (b, e, es, eb, ub, sb, v) in [
                                (b1, e1, es1, eb1, ub1, sb1, v1),
                                (b2, e2, es2, eb2, ub2, sb2, v2),
                            ] {
                                let (ei, vi) = (eb + q, v + q);
                                let hi = (e.data[ei + es[b]] - 1.0)
                                    * ((ua[ui + sa[b]] - ua[ui]) / h[b]
                                        + (ub[vi + sb[b]] - ub[vi + sb[b] - sb[a]]) / h[a]);
                                let lo = (e.data[ei] - 1.0)
                                    * ((ua[ui] - ua[ui - sa[b]]) / h[b]
                                        + (ub[vi] - ub[vi - sb[a]]) / h[a]);
                                s += (hi - lo) / h[b];
                            }
                            *o += w * s;
                        }
                    }
                }
            });
    }
}

/// Read access to a ghosted field by signed index.
#[derive(Clone, Copy)]
struct View<'a> {
    data: &'a [Real],
    stride: [usize; 3],
}

impl<'a> View<'a> {
    fn of<L: Location>(f: &'a Field<L>) -> Self {
        View {
            data: f.data(),
            stride: f.stride(),
        }
    }
    #[inline(always)]
    fn at(&self, p: [isize; 3]) -> Real {
        self.data[(p[0] + 1) as usize
            + self.stride[1] * (p[1] + 1) as usize
            + self.stride[2] * (p[2] + 1) as usize]
    }
}

#[inline(always)]
fn shift(mut p: [isize; 3], axis: usize, by: isize) -> [isize; 3] {
    p[axis] += by;
    p
}

/// The stress `τ = m(∇u + ∇uᵀ)` where it lives (module docs): `normal[a]` = `τ_aa` at
/// the cell centres (ghosts filled periodically), `shear[c]` = `τ_ab` on the edges centred
/// along `c` (`{a, b, c} = {0, 1, 2}`). Computed once per application of the operator, so
/// each stress is evaluated once and the divergence reads six values a face.
#[derive(Debug, Clone)]
struct Stresses {
    normal: [Field<Center>; 3],
    shear: [EdgeArray; 3],
}

impl Stresses {
    fn new(grid: &Grid) -> Self {
        Stresses {
            normal: std::array::from_fn(|_| Field::zeros(grid)),
            shear: std::array::from_fn(|c| EdgeArray::new(grid, c)),
        }
    }

    /// `τ` of `u` (ghosts filled) with the viscosity `m`.
    fn compute(&mut self, grid: &Grid, m: &ViscosityField, u: [View<'_>; 3]) {
        let h = grid.h();
        let n = grid.shape::<Center>();
        let mc = View::of(&m.centre);
        for (a, f) in self.normal.iter_mut().enumerate() {
            let st = f.stride();
            let ua = u[a];
            f.data_mut()
                .par_chunks_mut(st[2])
                .enumerate()
                .filter(|(kk, _)| *kk >= 1 && *kk <= n[2])
                .for_each(|(kk, plane)| {
                    let k = kk as isize - 1;
                    for j in 0..n[1] as isize {
                        for i in 0..n[0] as isize {
                            let c = [i, j, k];
                            plane[(i + 1) as usize + st[1] * (j + 1) as usize] =
                                2.0 * mc.at(c) * (ua.at(shift(c, a, 1)) - ua.at(c)) / h[a];
                        }
                    }
                });
            crate::fluid::bc::fill_ghosts_center(grid, f);
        }
        for (c, e) in self.shear.iter_mut().enumerate() {
            let (a, b) = nodal_axes(c);
            let me = &m.edge[c];
            let (ua, ub) = (u[a], u[b]);
            e.fill(|q| {
                let dua = (ua.at(q) - ua.at(shift(q, b, -1))) / h[b];
                let dub = (ub.at(q) - ub.at(shift(q, a, -1))) / h[a];
                me.at(q) * (dua + dub)
            });
        }
    }

    /// `(∇·τ)_a` on the unknowns of component `a` (the box of `spec`, x fastest) into `out`.
    fn divergence(&self, grid: &Grid, a: usize, spec: &OperatorSpec, out: &mut [Real]) {
        let h = grid.h();
        let dims = spec.dims();
        let start = spec.start();
        let ny = dims[1].max(1);
        let taa = View::of(&self.normal[a]);
        let others: [(usize, &EdgeArray); 2] = match a {
            0 => [(1, &self.shear[2]), (2, &self.shear[1])],
            1 => [(0, &self.shear[2]), (2, &self.shear[0])],
            _ => [(0, &self.shear[1]), (1, &self.shear[0])],
        };
        out.par_chunks_mut(dims[0].max(1))
            .enumerate()
            .for_each(|(r, line)| {
                let j = (r % ny + start[1]) as isize;
                let k = (r / ny + start[2]) as isize;
                for (i, o) in line.iter_mut().enumerate() {
                    let p = [(i + start[0]) as isize, j, k];
                    let mut s = (taa.at(p) - taa.at(shift(p, a, -1))) / h[a];
                    for (b, e) in others {
                        s += (e.at(shift(p, b, 1)) - e.at(p)) / h[b];
                    }
                    *o = s;
                }
            });
    }
}

/// `out = ∇·[m(∇u + ∇uᵀ)]` at every unknown face (wall faces and ghosts of `out` are left
/// zero). `u` needs its ghosts filled ([`fill_ghosts_velocity`]). Allocates its
/// workspace; [`ViscousSolve`] applies the operator in a kept one inside its iterations.
pub fn stress_divergence(grid: &Grid, m: &ViscosityField, u: &MacVector, out: &mut MacVector) {
    let mut tau = Stresses::new(grid);
    tau.compute(grid, m, [View::of(&u.x), View::of(&u.y), View::of(&u.z)]);
    let specs = face_specs(grid);
    let mut buf = Vec::new();
    out.clear();
    for (a, spec) in specs.iter().enumerate() {
        buf.resize(spec.len(), 0.0);
        tau.divergence(grid, a, spec, &mut buf);
        match a {
            0 => out.x.scatter_box(spec.start(), spec.dims(), &buf),
            1 => out.y.scatter_box(spec.start(), spec.dims(), &buf),
            _ => out.z.scatter_box(spec.start(), spec.dims(), &buf),
        }
    }
}

/// The unknown layouts of the three velocity components.
pub fn face_specs(grid: &Grid) -> [OperatorSpec; 3] {
    [
        OperatorSpec::for_location::<crate::grid::FaceX>(grid),
        OperatorSpec::for_location::<crate::grid::FaceY>(grid),
        OperatorSpec::for_location::<crate::grid::FaceZ>(grid),
    ]
}

/// Options of the implicit viscous solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViscousSolveOptions {
    /// Relative tolerance of GMRES on `‖r − (I − αA)u‖ / ‖r‖`.
    pub rtol: Real,
    /// Iterations between restarts.
    pub restart: usize,
    /// Iterations allowed.
    pub max_iterations: usize,
}

impl Default for ViscousSolveOptions {
    fn default() -> Self {
        ViscousSolveOptions {
            rtol: 1e-8,
            restart: 30,
            max_iterations: 300,
        }
    }
}

/// Workspace of the implicit solve `(I − αA)u = r` (module docs); allocated once.
#[derive(Debug, Clone)]
pub struct ViscousSolve {
    options: ViscousSolveOptions,
    gmres: Gmres,
    specs: [OperatorSpec; 3],
    offsets: [usize; 4],
    x: Vec<Real>,
    b: Vec<Real>,
    work: MacVector,
    rest: FluidBoundaries,
    tau: Stresses,
}

impl ViscousSolve {
    /// The workspace for `grid`.
    pub fn new(grid: &Grid, options: ViscousSolveOptions) -> Self {
        let specs = face_specs(grid);
        let mut offsets = [0; 4];
        for a in 0..3 {
            offsets[a + 1] = offsets[a] + specs[a].len();
        }
        ViscousSolve {
            options,
            gmres: Gmres::default(),
            specs,
            offsets,
            x: vec![0.0; offsets[3]],
            b: vec![0.0; offsets[3]],
            work: MacVector::zeros(grid),
            rest: FluidBoundaries::no_slip(grid),
            tau: Stresses::new(grid),
        }
    }

    /// Solves `(I − α A) u = rhs + α A(walls)` for the unknown faces of `u`, from `u` as the
    /// initial guess: `rhs` holds the right-hand side without the walls' viscous
    /// contribution, which is added from `bc`. `helmholtz` are the fluid step's three
    /// constant-coefficient solvers (for the layouts of [`face_specs`]), used as the
    /// preconditioner `(I − α m̄ L)⁻¹`. On return the unknowns of `u` hold the solution (its
    /// ghosts and wall faces are not filled).
    ///
    /// Errors: a preconditioner failure, or no convergence within the iteration limit.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        grid: &Grid,
        bc: &FluidBoundaries,
        m: &ViscosityField,
        alpha: Real,
        helmholtz: &mut [Box<dyn EllipticSolver>; 3],
        rhs: &MacVector,
        u: &mut MacVector,
    ) -> Result<GmresStats, SolveError> {
        let ViscousSolve {
            options,
            gmres,
            specs,
            offsets,
            x,
            b,
            work,
            rest,
            tau,
        } = self;
        let off = *offsets;
        // b = rhs + α A(walls): the operator on a field that is zero but for its walls.
        work.clear();
        fill_ghosts_velocity(grid, bc, work);
        apply_flat(tau, grid, m, work, specs, &off, b);
        gather(specs, &off, rhs, x);
        b.par_iter_mut()
            .zip(x.par_iter())
            .for_each(|(b, r)| *b = r + alpha * *b);
        gather(specs, &off, u, x);
        let mbar = m.preconditioner_ratio();
        let mut pc_error = None;
        let gopts = GmresOptions {
            rtol: options.rtol,
            atol: 0.0,
            restart: options.restart,
            max_iterations: options.max_iterations,
            verify: true,
        };
        let specs_ref = &*specs;
        let stats = {
            let mut op = |v: &[Real], out: &mut [Real]| -> Result<(), SolveError> {
                scatter(specs_ref, &off, v, work);
                fill_ghosts_velocity(grid, rest, work);
                apply_flat(tau, grid, m, work, specs_ref, &off, out);
                out.par_iter_mut()
                    .zip(v.par_iter())
                    .for_each(|(o, v)| *o = v - alpha * *o);
                Ok(())
            };
            let mut pc = |v: &[Real], out: &mut [Real]| {
                for (a, s) in helmholtz.iter_mut().enumerate() {
                    let (vi, oi) = (&v[off[a]..off[a + 1]], &mut out[off[a]..off[a + 1]]);
                    let r = if s.prefers_in_place() {
                        oi.copy_from_slice(vi);
                        s.solve_in_place(1.0, -alpha * mbar, oi)
                    } else {
                        oi.iter_mut().for_each(|o| *o = 0.0);
                        s.solve(1.0, -alpha * mbar, vi, oi)
                    };
                    if let Err(e) = r {
                        pc_error.get_or_insert(e);
                        oi.copy_from_slice(vi);
                    }
                }
            };
            gmres.solve(&gopts, &mut op, &mut pc, b, None, x)?
        };
        if let Some(e) = pc_error {
            return Err(e);
        }
        if !stats.converged {
            return Err(SolveError::NotConverged {
                solver: "variable-viscosity GMRES",
                iterations: stats.iterations,
                residual: stats.residual / stats.rhs_norm.max(Real::MIN_POSITIVE),
                tolerance: options.rtol,
            });
        }
        scatter(specs, &off, x, u);
        Ok(stats)
    }
}

/// `out = A u` on the unknowns of all three components (the flat layout of `off`).
fn apply_flat(
    tau: &mut Stresses,
    grid: &Grid,
    m: &ViscosityField,
    u: &MacVector,
    specs: &[OperatorSpec; 3],
    off: &[usize; 4],
    out: &mut [Real],
) {
    tau.compute(grid, m, [View::of(&u.x), View::of(&u.y), View::of(&u.z)]);
    for a in 0..3 {
        tau.divergence(grid, a, &specs[a], &mut out[off[a]..off[a + 1]]);
    }
}

fn gather(specs: &[OperatorSpec; 3], off: &[usize; 4], f: &MacVector, out: &mut [Real]) {
    f.x.gather_box(specs[0].start(), specs[0].dims(), &mut out[off[0]..off[1]]);
    f.y.gather_box(specs[1].start(), specs[1].dims(), &mut out[off[1]..off[2]]);
    f.z.gather_box(specs[2].start(), specs[2].dims(), &mut out[off[2]..off[3]]);
}

fn scatter(specs: &[OperatorSpec; 3], off: &[usize; 4], v: &[Real], f: &mut MacVector) {
    f.x.scatter_box(specs[0].start(), specs[0].dims(), &v[off[0]..off[1]]);
    f.y.scatter_box(specs[1].start(), specs[1].dims(), &v[off[1]..off[2]]);
    f.z.scatter_box(specs[2].start(), specs[2].dims(), &v[off[2]..off[3]]);
}
