//! One-dimensional second-difference operators: the building block of every Laplacian.
//!
//! The 3D Laplacian of a staggered quantity is a sum of 1D second differences,
//! `L = Σ_a L_a`, and each `L_a` depends only on where the quantity sits relative to the
//! cells along axis `a` and on the axis topology. There are four kinds ([`AxisKind`]):
//!
//! | kind | unknowns (m) | closure at a wall | used for |
//! |---|---|---|---|
//! | `Periodic` | `n` | wrap-around | any quantity on a periodic or flat axis |
//! | `NeumannCell` | `n` cell centres | ghost `u₋₁ = u₀` (∂u/∂n = 0 at the wall) | pressure, φ |
//! | `DirichletNode` | `n − 1` interior faces | wall faces hold the prescribed value | normal velocity |
//! | `DirichletCell` | `n` cell centres | quadratic ghost `u₋₁ = (8 u_w − 6 u₀ + u₁)/3` | tangential velocity |
//!
//! Row `r` of `L_a` is `(lower u_{r−1} + diag u_r + upper u_{r+1}) / h²`. The interior rows
//! are `(1, −2, 1)`. At the ends:
//! * `NeumannCell`: first row `(·, −1, 1)`, last `(1, −1, ·)`.
//! * `DirichletNode`: the wall neighbour is a prescribed value; with it moved to the right-hand
//!   side the rows are `(·, −2, 1)` and `(1, −2, ·)`.
//! * `DirichletCell`: the quadratic ghost makes the first row `(·, −4, 4/3)` with
//!   `(8/3) u_w / h²` moved to the right-hand side (and mirrored at the high end). It is exact
//!   for quadratic profiles (so plane Poiseuille flow is reproduced to round-off) and
//!   second-order accurate; the matrix is not symmetric but is similar to a symmetric one
//!   (`D⁻¹ L D` with `D = diag(√3/2, 1, …, 1, √3/2)` is symmetric), so its eigenvalues are real and
//!   negative.
//!
//! Periodic with `n = 1` (a `Flat` axis) gives the zero operator, which is what makes 2D
//! runs through the 3D code exact.

use crate::grid::{Grid, Location, Topology};
use crate::real::Real;

/// The kind of 1D second difference along one axis (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AxisKind {
    /// Wrap-around (periodic or flat axis).
    Periodic,
    /// Cell-centred unknowns, homogeneous Neumann walls.
    NeumannCell,
    /// Node (face) unknowns strictly between two Dirichlet wall nodes.
    DirichletNode,
    /// Cell-centred unknowns, Dirichlet walls half a cell away, quadratic ghost closure.
    DirichletCell,
}

/// Coefficient of the wall value in the first/last row of a `DirichletCell` operator
/// (times `1/h²`): `L u` at the first cell is `(−4 u₀ + 4/3 u₁ + 8/3 u_w)/h²`.
pub const DIRICHLET_CELL_WALL_WEIGHT: Real = 8.0 / 3.0;

/// A 1D operator: kind, number of unknowns and spacing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisOperator {
    /// The closure kind.
    pub kind: AxisKind,
    /// Number of unknowns along the axis.
    pub m: usize,
    /// Grid spacing.
    pub h: Real,
}

impl AxisOperator {
    /// Row `r` of `h² L_a` as `(lower, diag, upper)`. For `Periodic` the lower entry of row 0
    /// couples to `m − 1` and the upper entry of row `m − 1` couples to 0.
    /// With `m = 1` and `Periodic`, the row is `(1, −2, 1)` on the same unknown, i.e. zero.
    pub fn row(&self, r: usize) -> (Real, Real, Real) {
        let last = self.m - 1;
        match self.kind {
            AxisKind::Periodic => (1.0, -2.0, 1.0),
            AxisKind::DirichletNode => (
                if r == 0 { 0.0 } else { 1.0 },
                -2.0,
                if r == last { 0.0 } else { 1.0 },
            ),
            AxisKind::NeumannCell => {
                if self.m == 1 {
                    (0.0, 0.0, 0.0)
                } else if r == 0 {
                    (0.0, -1.0, 1.0)
                } else if r == last {
                    (1.0, -1.0, 0.0)
                } else {
                    (1.0, -2.0, 1.0)
                }
            }
            AxisKind::DirichletCell => {
                if self.m == 1 {
                    (0.0, -8.0, 0.0)
                } else if r == 0 {
                    (0.0, -4.0, 4.0 / 3.0)
                } else if r == last {
                    (4.0 / 3.0, -4.0, 0.0)
                } else {
                    (1.0, -2.0, 1.0)
                }
            }
        }
    }

    /// `y = L_a x` for one line (`x`, `y` of length `m`, stride 1), overwriting `y`.
    pub fn apply_line(&self, x: &[Real], y: &mut [Real]) {
        let m = self.m;
        let s = 1.0 / (self.h * self.h);
        for r in 0..m {
            let (lo, d, up) = self.row(r);
            let xl = if r > 0 {
                x[r - 1]
            } else if self.kind == AxisKind::Periodic {
                x[m - 1]
            } else {
                0.0
            };
            let xu = if r + 1 < m {
                x[r + 1]
            } else if self.kind == AxisKind::Periodic {
                x[0]
            } else {
                0.0
            };
            y[r] = s * (lo * xl + d * x[r] + up * xu);
        }
    }

    /// The exact eigenvalues of `L_a` (all `≤ 0`), in the order of the matching transform:
    /// `Periodic`: `−(4/h²) sin²(π k / m)` for the DFT mode `k`; `NeumannCell`:
    /// `−(4/h²) sin²(π k / (2m))`, `k = 0..m` (DCT-II); `DirichletNode`:
    /// `−(4/h²) sin²(π (k+1) / (2(m+1)))` (DST-I). `DirichletCell` has no closed form and
    /// returns `None` (its eigen-decomposition is computed numerically).
    pub fn eigenvalue(&self, k: usize) -> Option<Real> {
        use std::f64::consts::PI;
        let m = self.m as Real;
        let c = -4.0 / (self.h * self.h);
        let s2 = |x: Real| x.sin().powi(2);
        match self.kind {
            AxisKind::Periodic => Some(c * s2(PI * k as Real / m)),
            AxisKind::NeumannCell => Some(c * s2(PI * k as Real / (2.0 * m))),
            AxisKind::DirichletNode => Some(c * s2(PI * (k + 1) as Real / (2.0 * (m + 1.0)))),
            AxisKind::DirichletCell => None,
        }
    }
}

/// The full 3D operator `a I + b Σ_axis L_axis` acting on unknowns laid out x fastest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorSpec {
    /// The 1D operator along each axis.
    pub axes: [AxisOperator; 3],
}

impl OperatorSpec {
    /// The operator for the unknowns of location `L` on `grid`:
    /// centres get `NeumannCell` on bounded axes; a face component gets `DirichletNode`
    /// along its own bounded axis and `DirichletCell` along the other bounded axes.
    pub fn for_location<L: Location>(grid: &Grid) -> OperatorSpec {
        let n = grid.n();
        let h = grid.h();
        let topo = grid.topology();
        let axes = std::array::from_fn(|a| {
            let (kind, m) = match topo[a] {
                Topology::Periodic | Topology::Flat => (AxisKind::Periodic, n[a]),
                Topology::Bounded => match L::FACE_AXIS {
                    None => (AxisKind::NeumannCell, n[a]),
                    Some(fa) if fa == a => (AxisKind::DirichletNode, n[a] - 1),
                    Some(_) => (AxisKind::DirichletCell, n[a]),
                },
            };
            AxisOperator { kind, m, h: h[a] }
        });
        OperatorSpec { axes }
    }

    /// Number of unknowns per axis.
    pub fn dims(&self) -> [usize; 3] {
        [self.axes[0].m, self.axes[1].m, self.axes[2].m]
    }

    /// Total number of unknowns.
    pub fn len(&self) -> usize {
        self.axes.iter().map(|a| a.m).product()
    }

    /// Whether there are no unknowns.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// First stored index of the unknowns per axis (1 for `DirichletNode`, which skips the
    /// wall face, else 0): the unknowns of a [`crate::field::Field`] are the box
    /// `start .. start + dims`.
    pub fn start(&self) -> [usize; 3] {
        std::array::from_fn(|a| usize::from(self.axes[a].kind == AxisKind::DirichletNode))
    }

    /// Whether `b Σ L` has a constant null vector (every axis periodic or Neumann), so that
    /// `a = 0` needs a zero-mean right-hand side and fixes the solution's mean to zero.
    pub fn has_constant_nullspace(&self) -> bool {
        self.axes
            .iter()
            .all(|a| matches!(a.kind, AxisKind::Periodic | AxisKind::NeumannCell))
    }

    /// `y = a x + b L x` (overwrites `y`). Reference implementation used for residuals and
    /// tests; serial, allocation-free.
    pub fn apply(&self, a: Real, b: Real, x: &[Real], y: &mut [Real]) {
        let [mx, my, mz] = self.dims();
        debug_assert_eq!(x.len(), mx * my * mz);
        let idx = |i: usize, j: usize, k: usize| i + mx * (j + my * k);
        for k in 0..mz {
            for j in 0..my {
                for i in 0..mx {
                    let c = x[idx(i, j, k)];
                    let mut lap = 0.0;
                    for (ax, op) in self.axes.iter().enumerate() {
                        let (r, m) = match ax {
                            0 => (i, mx),
                            1 => (j, my),
                            _ => (k, mz),
                        };
                        let (lo, d, up) = op.row(r);
                        let at = |rr: usize| match ax {
                            0 => x[idx(rr, j, k)],
                            1 => x[idx(i, rr, k)],
                            _ => x[idx(i, j, rr)],
                        };
                        let periodic = op.kind == AxisKind::Periodic;
                        let xl = if r > 0 {
                            at(r - 1)
                        } else if periodic {
                            at(m - 1)
                        } else {
                            0.0
                        };
                        let xu = if r + 1 < m {
                            at(r + 1)
                        } else if periodic {
                            at(0)
                        } else {
                            0.0
                        };
                        lap += (lo * xl + d * c + up * xu) / (op.h * op.h);
                    }
                    y[idx(i, j, k)] = a * c + b * lap;
                }
            }
        }
    }
}
