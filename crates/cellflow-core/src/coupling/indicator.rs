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
//! one Poisson solve for all cells together, whatever their number and ratios.
//!
//! # Discretisation
//!
//! `G` on the faces is the spread ([`Transfer::spread_sets`], the coupling's own kernel) of
//! the nodal vectors `−(λ_c − 1) nᵢAᵢ`, `nᵢAᵢ = ⅙ Σ_{t∋i} (x_b − x_a) × (x_c − x_a)` (a
//! third of each triangle's area vector; they sum to zero on a closed surface, so `D G` has
//! zero mean and the periodic or Neumann problem is solvable). `D G` at the centres,
//! the Poisson solve with the fluid step's direct solver for the centre layout (zero-mean
//! gauge), then the mean set from the cells' enclosed volumes (exact for a closed
//! triangulation). The result is clipped to `[min(1, λ), max(1, λ)]` over the ratios
//! present: the spread interface has the kernel's width (about 4h) and the Poisson
//! inversion of a band-limited jump overshoots by a few per cent on either side (Gibbs);
//! clipping removes the overshoot, as in Tryggvason et al. (2001, §3).
//!
//! Cost: one spread (O(vertices)) and one Poisson solve for all cells — not a grid pass per
//! cell. Grid locations: `m` at the cell centres; the edges come from
//! [`crate::fluid::viscosity::ViscosityField::from_centres`]. Units: dimensionless.
//! Cells must keep two kernel widths from a wall (the spread is clipped there), as the
//! coupling already requires.

use crate::coupling::cell::enclosed_volume;
use crate::coupling::transfer::{Stencils, Transfer};
use crate::error::{BuildError, SolveError};
use crate::field::{Field, MacVector};
use crate::fluid::bc::{fill_ghosts_center, fill_ghosts_velocity, FluidBoundaries};
use crate::grid::{Center, Grid};
use crate::ops::axis::OperatorSpec;
use crate::ops::stencil::divergence;
use crate::poisson::direct::DirectSolver;
use crate::poisson::EllipticSolver;
use crate::real::{Real, Vec3};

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

/// Workspace of the indicator construction (module docs); built once per grid.
pub struct Indicator {
    spec: OperatorSpec,
    poisson: DirectSolver,
    stencils: Vec<Stencils>,
    normals: Vec<Vec<Vec3>>,
    g: MacVector,
    div: Field<Center>,
    rhs: Vec<Real>,
    walls: FluidBoundaries,
}

impl std::fmt::Debug for Indicator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Indicator")
            .field("cells", &self.stencils.len())
            .finish()
    }
}

impl Indicator {
    /// The workspace for `grid`.
    ///
    /// Errors: the direct solver cannot be planned for the grid.
    pub fn new(grid: &Grid) -> Result<Self, BuildError> {
        let spec = OperatorSpec::for_location::<Center>(grid);
        Ok(Indicator {
            poisson: DirectSolver::new(spec)?,
            rhs: vec![0.0; spec.len()],
            spec,
            stencils: Vec::new(),
            normals: Vec::new(),
            g: MacVector::zeros(grid),
            div: Field::zeros(grid),
            walls: FluidBoundaries::no_slip(grid),
        })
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
        self.viscosity_ratio_of(transfer, cells.len(), |c| Some(cells[c]), out)
    }

    /// As [`Indicator::viscosity_ratio`] for `count` cells given by `cell(c)` (`None`: a
    /// cell with no interior of its own, skipped), without collecting them.
    pub fn viscosity_ratio_of<'a>(
        &mut self,
        transfer: &Transfer,
        count: usize,
        cell: impl Fn(usize) -> Option<InteriorCell<'a>> + Sync,
        out: &mut Field<Center>,
    ) -> Result<(), SolveError> {
        let grid = transfer.grid();
        self.stencils.resize_with(count, Stencils::default);
        self.normals.resize_with(count, Vec::new);
        let (mut lo, mut hi) = (1.0 as Real, 1.0 as Real);
        let mut mean = 0.0;
        for c in 0..count {
            let Some(cell) = cell(c) else {
                self.stencils[c].clear();
                self.normals[c].clear();
                continue;
            };
            if cell.stencils.is_none() {
                transfer
                    .locate(cell.x, &mut self.stencils[c])
                    .map_err(|e| SolveError::Size(format!("cell {c}: {e}")))?;
            }
            let w = -(cell.ratio - 1.0) / 6.0;
            let n = &mut self.normals[c];
            n.clear();
            n.resize(cell.x.len(), Vec3::ZERO);
            for &[a, b, t] in cell.triangles {
                let (a, b, t) = (a as usize, b as usize, t as usize);
                let s = w * (cell.x[b] - cell.x[a]).cross(cell.x[t] - cell.x[a]);
                n[a] += s;
                n[b] += s;
                n[t] += s;
            }
            mean += (cell.ratio - 1.0) * enclosed_volume(cell.triangles, cell.x);
            lo = lo.min(cell.ratio);
            hi = hi.max(cell.ratio);
        }
        let l = grid.lengths();
        mean /= l[0] * l[1] * l[2];
        self.g.clear();
        let (st, nm) = (&self.stencils, &self.normals);
        let stencils = |c: usize| cell(c).and_then(|ic| ic.stencils).unwrap_or(&st[c]);
        transfer.spread_sets(count, |c| (stencils(c), &nm[c][..]), &mut self.g);
        fill_ghosts_velocity(grid, &self.walls, &mut self.g);
        divergence(grid, &self.g, &mut self.div);
        let n = self.spec.len();
        self.div
            .gather_box([0; 3], self.spec.dims(), &mut self.rhs[..n]);
        // The spread vectors sum to zero per cell, so D G has zero mean up to round-off;
        // remove that round-off for the singular problem.
        let avg = self.rhs.iter().sum::<Real>() / n as Real;
        self.rhs.iter_mut().for_each(|v| *v -= avg);
        self.poisson.solve_in_place(0.0, 1.0, &mut self.rhs)?;
        let zero_mean = self.rhs.iter().sum::<Real>() / n as Real;
        self.rhs
            .iter_mut()
            .for_each(|v| *v = (1.0 + *v - zero_mean + mean).clamp(lo, hi));
        out.scatter_box([0; 3], self.spec.dims(), &self.rhs);
        fill_ghosts_center(grid, out);
        Ok(())
    }
}
