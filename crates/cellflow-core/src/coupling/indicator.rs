//! The cells' interiors on the grid: the viscosity ratio field `m(x) = 1 + Σ_c (λ_c − 1) I_c(x)`
//! from the membranes' positions, by the indicator-function construction of Unverdi &
//! Tryggvason (J. Comput. Phys. 100, 1992; Tryggvason et al., J. Comput. Phys. 169, 2001).
//!
//! # Equation
//!
//! The indicator `I_c` of cell `c` (1 inside, 0 outside) has the gradient
//! `∇I_c = −∮ n δ(x − X) dA` (outward normal `n`), a surface distribution. So
//! `G = ∇(m − 1) = −Σ_c (λ_c − 1) ∮_c n δ dA` and, taking the divergence,
//!
//! ```text
//!   L (m − 1) = D G,     mean(m − 1) = Σ_c (λ_c − 1) V_c / V_box,
//! ```
//!
//! one Poisson problem per cell, `L I_c = D G_c`, `∫ I_c = V_c` (its enclosed volume).
//!
//! # Discretisation
//!
//! `G_c` on the faces is the spread ([`Transfer::spread_sets`], the coupling's own kernel) of
//! the nodal vectors `−nᵢAᵢ`, `nᵢAᵢ = ⅙ Σ_{t∋i} (x_b − x_a) × (x_c − x_a)` (a third of each
//! triangle's area vector; they sum to zero on a closed surface, so `D G_c` has zero sum and
//! the Neumann problem is solvable). The exact `I_c` smoothed by the kernel vanishes farther
//! than the kernel's half-width from the membrane, so each cell's problem is posed on the
//! box of cell centres around its vertices grown by the half-width and [`BOX_MARGIN`] more
//! cells, with its extent rounded up to a multiple of [`BOX_ROUND`] (so that a moving cell
//! keeps one box shape and one solver): `D G_c` at the box's centres, the Neumann Poisson
//! solve on the box by the direct solver (DCT; an axis the box spans whole keeps its
//! periodicity, a bounded axis its walls), the constant set by `h³ Σ I_c = V_c` (exact for
//! a closed triangulation). `I_c` is clipped to `[0, 1]`: the spread interface has the
//! kernel's width (about 4h) and the Poisson inversion of a band-limited jump overshoots by
//! a few per cent on either side (Gibbs); clipping removes the overshoot, as in Tryggvason
//! et al. (2001, §3). Outside its box `I_c = 0`. Then `m = 1 + Σ_c (λ_c − 1) I_c`, clipped
//! to `[min(1, λ), max(1, λ)]` over the ratios present (overlapping boxes of touching
//! cells add).
//!
//! Cost: per cell one spread (O(vertices)) and one box solve (O(box log box)); the field
//! outside the boxes is never touched, and the tiles of the boxes before and after are
//! reported ([`Indicator::changed`]) so that the viscosity field's edges are refreshed only
//! there. Measured at 80³ for the tank-treading RBC (`BENCHMARKS.md`, "Viscosity
//! contrast"). Against one Poisson solve on the whole box (the construction before): the
//! whole-box inversion leaves a tail of 2e-3 of the jump beyond two cells from the
//! membrane, which the box solve sets to 0. Grid locations: `m` at the cell centres; the
//! edges come from [`crate::fluid::viscosity::ViscosityField::set_centres_in`]. Units:
//! dimensionless. Cells must keep two kernel widths from a wall (the spread is clipped
//! there), as the coupling already requires.

use crate::coupling::cell::enclosed_volume;
use crate::coupling::transfer::{Stencils, Transfer};
use crate::error::{BuildError, SolveError};
use crate::field::{Field, MacVector};
use crate::fluid::bc::fill_ghosts_center;
use crate::fluid::tiles::TileMask;
use crate::grid::{Center, Grid, Topology};
use crate::ops::axis::OperatorSpec;
use crate::poisson::direct::DirectSolver;
use crate::poisson::EllipticSolver;
use crate::real::{Real, Vec3};

/// Cells beyond the kernel's half-width by which a cell's box exceeds its vertices.
pub const BOX_MARGIN: usize = 2;
/// A box's extent is rounded up to a multiple of this many cells.
pub const BOX_ROUND: usize = 4;

/// One cell as the indicator sees it: its triangles, vertex positions and viscosity ratio.
#[derive(Debug, Clone, Copy)]
pub struct InteriorCell<'a> {
    /// The triangles (outward-oriented, closed surface).
    pub triangles: &'a [[u32; 3]],
    /// Vertex positions (dimensionless).
    pub x: &'a [Vec3],
    /// Interior-to-exterior viscosity ratio `λ`.
    pub ratio: Real,
    /// The kernel weights of `x` when the caller has them (the coupled step located `Xⁿ`
    /// in stage 1); `None`: the indicator locates the vertices itself.
    pub stencils: Option<&'a Stencils>,
}

/// A box of cell centres: the lowest index `lo` (wrapped on periodic axes) and the
/// extent; `topology` is what the box's own Poisson problem sees per axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct CentreBox {
    lo: [isize; 3],
    dims: [usize; 3],
    topology: [Topology; 3],
}

impl CentreBox {
    /// The box of the centres within `margin` cells of the vertices' bounding box, its
    /// extent rounded up to [`BOX_ROUND`]; the whole axis where that reaches the axis'
    /// cell count; shifted inside the walls of a bounded axis.
    fn around(grid: &Grid, x: &[Vec3], margin: Real) -> Self {
        let (n, h, o, topo) = (grid.n(), grid.h(), grid.origin(), grid.topology());
        let mut b = CentreBox {
            lo: [0; 3],
            dims: n,
            topology: topo,
        };
        for d in 0..3 {
            if topo[d] == Topology::Flat {
                continue;
            }
            let (mut lo, mut hi) = (Real::INFINITY, Real::NEG_INFINITY);
            for p in x {
                lo = lo.min(p[d]);
                hi = hi.max(p[d]);
            }
            let l = ((lo - o[d]) / h[d] - 0.5 - margin).floor() as isize;
            let u = ((hi - o[d]) / h[d] - 0.5 + margin).ceil() as isize;
            let want = ((u - l + 1) as usize).div_ceil(BOX_ROUND) * BOX_ROUND;
            if want >= n[d] {
                continue;
            }
            // Centre the rounded box on the cell.
            let lo = l - ((want as isize - (u - l + 1)) / 2);
            b.dims[d] = want;
            b.topology[d] = Topology::Bounded;
            b.lo[d] = if topo[d] == Topology::Bounded {
                lo.clamp(0, (n[d] - want) as isize)
            } else {
                lo
            };
        }
        b
    }

    /// The grid index of the box's local centre index `l` along axis `d`.
    #[inline(always)]
    fn global(&self, grid_n: usize, l: usize, d: usize) -> usize {
        (self.lo[d] + l as isize).rem_euclid(grid_n as isize) as usize
    }
}

/// One box's Poisson solver and its right-hand side.
struct BoxSolve {
    key: ([usize; 3], [Topology; 3]),
    solver: DirectSolver,
    rhs: Vec<Real>,
}

/// Workspace of the indicator construction (module docs); built once per grid, it keeps
/// the field `m` it builds and the boxes it wrote.
pub struct Indicator {
    grid: Grid,
    solves: Vec<BoxSolve>,
    stencils: Vec<Stencils>,
    normals: Vec<Vec<Vec3>>,
    g: MacVector,
    m: Field<Center>,
    boxes: Vec<CentreBox>,
    changed: TileMask,
}

impl std::fmt::Debug for Indicator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Indicator")
            .field("cells", &self.stencils.len())
            .field("boxes", &self.boxes)
            .finish()
    }
}

impl Indicator {
    /// The workspace for `grid` (`m ≡ 1`).
    ///
    /// Errors: none at present (box solvers are planned on first use); kept for solvers
    /// that may fail to plan.
    pub fn new(grid: &Grid) -> Result<Self, BuildError> {
        let mut m = Field::zeros(grid);
        m.data_mut().iter_mut().for_each(|v| *v = 1.0);
        Ok(Indicator {
            grid: grid.clone(),
            solves: Vec::new(),
            stencils: Vec::new(),
            normals: Vec::new(),
            g: MacVector::zeros(grid),
            m,
            boxes: Vec::new(),
            changed: TileMask::all(grid),
        })
    }

    /// The field `m` of the last construction (ghosts filled: periodic copies, even at
    /// walls); 1 everywhere before the first.
    pub fn ratio(&self) -> &Field<Center> {
        &self.m
    }

    /// The tiles where the last construction may have changed `m`: those of the boxes
    /// before and after it (every tile for the first).
    pub fn changed(&self) -> &TileMask {
        &self.changed
    }

    /// `m = 1 + Σ_c (λ_c − 1) I_c` at the cell centres into `out` (interior values; ghosts
    /// filled: periodic copies, even at walls).
    ///
    /// Errors: a vertex the transfer cannot place (outside the box or too close to a
    /// wall), a failed solve.
    pub fn viscosity_ratio(
        &mut self,
        transfer: &Transfer,
        cells: &[InteriorCell<'_>],
        out: &mut Field<Center>,
    ) -> Result<(), SolveError> {
        self.viscosity_ratio_of(transfer, cells.len(), |c| Some(cells[c]))?;
        out.copy_from(&self.m);
        Ok(())
    }

    /// Builds `m` ([`Indicator::ratio`]) for `count` cells given by `cell(c)` (`None`: a
    /// cell with no interior of its own, skipped), without collecting them; the tiles it
    /// touched are [`Indicator::changed`].
    ///
    /// Errors: as [`Indicator::viscosity_ratio`].
    pub fn viscosity_ratio_of<'a>(
        &mut self,
        transfer: &Transfer,
        count: usize,
        cell: impl Fn(usize) -> Option<InteriorCell<'a>> + Sync,
    ) -> Result<(), SolveError> {
        let grid = transfer.grid().clone();
        if grid.n() != self.grid.n() {
            return Err(SolveError::Size(format!(
                "indicator built for {:?} cells, transfer on {:?}",
                self.grid.n(),
                grid.n()
            )));
        }
        let n = grid.n();
        // Forget the previous boxes: m = 1 there, and their tiles change.
        if !self.boxes.is_empty() {
            self.changed.clear();
        }
        let (boxes, changed, m) = (&mut self.boxes, &mut self.changed, &mut self.m);
        for b in boxes.iter() {
            changed.add_box(b.lo, b.dims);
            for_box(b, n, |_, [i, j, k]| m.set(i, j, k, 1.0));
        }
        boxes.clear();
        self.stencils.resize_with(count, Stencils::default);
        self.normals.resize_with(count, Vec::new);
        let margin = transfer.kernel().half_width() + BOX_MARGIN as Real;
        let (mut lo, mut hi) = (1.0 as Real, 1.0 as Real);
        for c in 0..count {
            let Some(ic) = cell(c) else {
                self.stencils[c].clear();
                self.normals[c].clear();
                continue;
            };
            if ic.stencils.is_none() {
                transfer
                    .locate(ic.x, &mut self.stencils[c])
                    .map_err(|e| SolveError::Size(format!("cell {c}: {e}")))?;
            }
            let nm = &mut self.normals[c];
            nm.clear();
            nm.resize(ic.x.len(), Vec3::ZERO);
            for &[a, b, t] in ic.triangles {
                let (a, b, t) = (a as usize, b as usize, t as usize);
                let s = (-1.0 / 6.0) * (ic.x[b] - ic.x[a]).cross(ic.x[t] - ic.x[a]);
                nm[a] += s;
                nm[b] += s;
                nm[t] += s;
            }
            lo = lo.min(ic.ratio);
            hi = hi.max(ic.ratio);
            let bx = CentreBox::around(&grid, ic.x, margin);
            let st = ic.stencils.unwrap_or(&self.stencils[c]);
            transfer.spread_sets(1, |_| (st, &self.normals[c][..]), &mut self.g);
            let volume = enclosed_volume(ic.triangles, ic.x);
            self.solve_box(&grid, &bx, volume, ic.ratio - 1.0)
                .map_err(|e| match e {
                    SolveError::Size(s) => SolveError::Size(format!("cell {c}: {s}")),
                    e => e,
                })?;
            self.changed.add_box(bx.lo, bx.dims);
            self.boxes.push(bx);
        }
        for b in &self.boxes {
            for_box(b, n, |_, [i, j, k]| {
                let v = self.m.get(i, j, k);
                self.m.set(i, j, k, v.clamp(lo, hi));
            });
        }
        fill_ghosts_center(&grid, &mut self.m);
        Ok(())
    }

    /// Solves cell's box problem from the spread `G` in `self.g` (zeroed on the box's faces
    /// afterwards), and adds `w I` to `m` on the box.
    fn solve_box(
        &mut self,
        grid: &Grid,
        bx: &CentreBox,
        volume: Real,
        w: Real,
    ) -> Result<(), SolveError> {
        let (n, h) = (grid.n(), grid.h());
        let key = (bx.dims, bx.topology);
        let slot = match self.solves.iter().position(|s| s.key == key) {
            Some(i) => i,
            None => {
                let lengths = std::array::from_fn(|d| bx.dims[d] as Real * h[d]);
                let sub = Grid::new(bx.dims, lengths, [0.0; 3], bx.topology)
                    .map_err(|e| SolveError::Size(format!("interior box: {e}")))?;
                let spec = OperatorSpec::for_location::<Center>(&sub);
                let solver = DirectSolver::new(spec)
                    .map_err(|e| SolveError::Size(format!("interior box solver: {e}")))?;
                self.solves.push(BoxSolve {
                    key,
                    solver,
                    rhs: vec![0.0; spec.len()],
                });
                self.solves.len() - 1
            }
        };
        let topo = grid.topology();
        let bs = &mut self.solves[slot];
        let g = &mut self.g;
        // D G at the box's centres; the faces along d at index gi + 1 wrap on a periodic
        // axis (face n is face 0) and are the wall face on a bounded one.
        let get = |d: usize, q: [usize; 3]| match d {
            0 => g.x.get(q[0], q[1], q[2]),
            1 => g.y.get(q[0], q[1], q[2]),
            _ => g.z.get(q[0], q[1], q[2]),
        };
        for_box(bx, n, |l, [i, j, k]| {
            let mut s = 0.0;
            for d in 0..3 {
                let mut q = [i, j, k];
                let lo = get(d, q);
                q[d] += 1;
                if q[d] == n[d] && topo[d] != Topology::Bounded {
                    q[d] = 0;
                }
                s += (get(d, q) - lo) / h[d];
            }
            bs.rhs[l] = s;
        });
        // The spread touched only faces within the kernel's reach of the vertices, inside
        // the box: clear them for the next cell.
        let (gx, gy, gz) = (&mut g.x, &mut g.y, &mut g.z);
        for_box(bx, n, |_, [i, j, k]| {
            gx.set(i, j, k, 0.0);
            gy.set(i, j, k, 0.0);
            gz.set(i, j, k, 0.0);
            for (d, q) in [(0, [i + 1, j, k]), (1, [i, j + 1, k]), (2, [i, j, k + 1])] {
                if q[d] == n[d] && topo[d] == Topology::Bounded {
                    match d {
                        0 => gx.set(q[0], q[1], q[2], 0.0),
                        1 => gy.set(q[0], q[1], q[2], 0.0),
                        _ => gz.set(q[0], q[1], q[2], 0.0),
                    }
                }
            }
        });
        let len = bs.rhs.len() as Real;
        // D G sums to zero up to round-off; remove that for the singular problem.
        let avg = bs.rhs.iter().sum::<Real>() / len;
        bs.rhs.iter_mut().for_each(|v| *v -= avg);
        bs.solver.solve_in_place(0.0, 1.0, &mut bs.rhs)?;
        let shift = volume / (len * grid.cell_volume()) - bs.rhs.iter().sum::<Real>() / len;
        let m = &mut self.m;
        let rhs = &bs.rhs;
        for_box(bx, n, |l, [i, j, k]| {
            let v = m.get(i, j, k);
            m.set(i, j, k, v + w * (rhs[l] + shift).clamp(0.0, 1.0));
        });
        Ok(())
    }
}

/// Calls `f(l, [i, j, k])` for each centre of the box: `l` its local index (x fastest),
/// `[i, j, k]` its grid index.
fn for_box(b: &CentreBox, n: [usize; 3], mut f: impl FnMut(usize, [usize; 3])) {
    let mut l = 0;
    for kz in 0..b.dims[2] {
        let k = b.global(n[2], kz, 2);
        for jy in 0..b.dims[1] {
            let j = b.global(n[1], jy, 1);
            for ix in 0..b.dims[0] {
                f(l, [b.global(n[0], ix, 0), j, k]);
                l += 1;
            }
        }
    }
}
