//! The grid's mobility seen by Lagrangian points: the response of one fluid step to a point
//! force, tabulated once per time step size and sampled as a dense matrix.
//!
//! With `A` the step's linear response to a face force ([`FluidSolver::linear_response`],
//! walls at rest) and `S`, `I` the spreading and interpolation at a point, the response at
//! `x` to a unit force `e_d` spread at the site `x_s` (the domain centre) is the field
//! `g_d = A S(x_s) e_d` (three linear solves). The grid operator is nearly translation
//! invariant and isotropic (the kernels' grid dependence is a few per cent; walls are not in
//! it), so the mobility between points `r_i`, `r_j` is approximated by
//!
//! ```text
//! Ñ_ij = G(r_i − r_j),   G(r)_{:,d} = I(x_s + r) g_d,   symmetrised  Ñ ← (Ñ + Ñᵀ)/2,
//! ```
//!
//! with `x_s + r` clamped into the admissible region of bounded axes. The diagonal mean of
//! `Ñ` is the self-mobility `n₀` of a point. Used by the preconditioners of the rigid-body
//! constraint (`rigid_constraint.rs`) and of the monolithic solid solve (`monolithic.rs`).

use faer::Mat;
use rayon::prelude::*;

use super::CouplingError;
use crate::coupling::transfer::{Stencils, Transfer};
use crate::field::{Field, MacVector};
use crate::fluid::stepper::FluidSolver;
use crate::grid::{Center, Grid, Topology};
use crate::real::{Real, Vec3};

/// The three response fields `g_d` of one time step size.
#[derive(Debug)]
pub(super) struct GridResponse {
    g: [MacVector; 3],
    site: Vec3,
    dt_bits: Option<u64>,
    probe: Stencils,
}

impl GridResponse {
    /// Empty (not yet built) on `grid`.
    pub(super) fn new(grid: &Grid) -> Self {
        let (o, l) = (grid.origin(), grid.lengths());
        GridResponse {
            g: [
                MacVector::zeros(grid),
                MacVector::zeros(grid),
                MacVector::zeros(grid),
            ],
            site: Vec3::new(o[0] + 0.5 * l[0], o[1] + 0.5 * l[1], o[2] + 0.5 * l[2]),
            dt_bits: None,
            probe: Stencils::new(),
        }
    }

    /// Whether the fields are those of `dt`.
    pub(super) fn is_for(&self, dt: Real) -> bool {
        self.dt_bits == Some(dt.to_bits())
    }

    /// Builds the fields for `dt` (`force` must be zero on entry and is zero on return).
    pub(super) fn build(
        &mut self,
        fluid: &mut FluidSolver,
        transfer: &Transfer,
        force: &mut MacVector,
        dp: &mut Field<Center>,
        dt: Real,
    ) -> Result<(), CouplingError> {
        transfer
            .locate(&[self.site], &mut self.probe)
            .map_err(|error| CouplingError::Placement { cell: 0, error })?;
        for (d, gd) in self.g.iter_mut().enumerate() {
            force.clear();
            let mut e = Vec3::ZERO;
            e[d] = 1.0;
            transfer.spread(&self.probe, &[e], force);
            fluid.linear_response(force, dt, gd, dp)?;
        }
        force.clear();
        self.dt_bits = Some(dt.to_bits());
        Ok(())
    }

    /// The self-mobility `e_d · G(0) e_d`, averaged over `d`.
    pub(super) fn self_mobility(&self, transfer: &Transfer) -> Real {
        let mut out = [Vec3::ZERO];
        let mut sum = 0.0;
        for (d, gd) in self.g.iter().enumerate() {
            transfer.interpolate(&self.probe, gd, &mut out);
            sum += out[0][d];
        }
        sum / 3.0
    }

    /// The symmetrised dense mobility `Ñ` (3n × 3n, rows and columns `3i + d`) of the
    /// points `r` (any frame: only differences enter).
    pub(super) fn dense(&self, transfer: &Transfer, r: &[Vec3]) -> Mat<Real> {
        let grid = transfer.grid();
        let (o, l, topo) = (grid.origin(), grid.lengths(), grid.topology());
        let clear = transfer.wall_clearance();
        let site = self.site;
        let clamp = |mut p: Vec3| {
            for a in 0..3 {
                if topo[a] == Topology::Bounded {
                    let eps = 1e-9 * l[a];
                    p[a] = p[a].clamp(o[a] + clear[a] + eps, o[a] + l[a] - clear[a] - eps);
                }
            }
            p
        };
        let n = r.len();
        let g = &self.g;
        // Rows of Ñ in parallel: row block i from the responses at site + r_i − r_j.
        let rows: Vec<Vec<[Vec3; 3]>> = (0..n)
            .into_par_iter()
            .map(|i| {
                let pts: Vec<Vec3> = r.iter().map(|rj| clamp(site + r[i] - *rj)).collect();
                let mut st = Stencils::new();
                let mut out = vec![[Vec3::ZERO; 3]; n];
                if transfer.locate(&pts, &mut st).is_ok() {
                    let mut v = vec![Vec3::ZERO; n];
                    for (d, gd) in g.iter().enumerate() {
                        transfer.interpolate(&st, gd, &mut v);
                        for j in 0..n {
                            out[j][d] = v[j];
                        }
                    }
                }
                out
            })
            .collect();
        let m = 3 * n;
        let mut nm = Mat::<Real>::from_fn(m, m, |p, q| rows[p / 3][q / 3][q % 3][p % 3]);
        for p in 0..m {
            for q in 0..p {
                let s = 0.5 * (nm[(p, q)] + nm[(q, p)]);
                nm[(p, q)] = s;
                nm[(q, p)] = s;
            }
        }
        nm
    }
}
