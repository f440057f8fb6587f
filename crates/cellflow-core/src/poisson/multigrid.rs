//! Geometric multigrid for `(a I + b L) x = r` on the staggered operators of
//! [`crate::ops::axis`].
//!
//! # Equations
//!
//! `L = Σ_axis L_axis` is the sum of the 1D second differences described by an
//! [`OperatorSpec`] (per axis one of `Periodic`, `NeumannCell`, `DirichletNode`,
//! `DirichletCell`, with `m` unknowns of spacing `h`). `L` is negative semi-definite, so the
//! solver works internally with the non-negative operator `K = −L` and writes every system as
//!
//! ```text
//! A' x = f,   A' = a' I + s K,   a' = σ a ≥ 0,   s = −σ b > 0,   f = σ r,   σ = −sign(b).
//! ```
//!
//! This covers the Helmholtz solves of the fluid step (`a = 1`, `b = −Δt/(2 Re)`, σ = 1) and
//! the Poisson solve (`a = 0`, `b = 1`, σ = −1). A pair with `a · b > 0` makes `a I + b L`
//! indefinite and is rejected (see [`Multigrid`]); `b = 0` is the trivial `x = r / a`.
//!
//! # Hierarchy
//!
//! Level 0 is the given operator. A coarser level re-discretises the same closures (the same
//! [`AxisKind`] per axis) on a grid of double spacing along the axes that are coarsened
//! (a geometric, not Galerkin, coarse operator). Per axis:
//! * cell-centred kinds (`Periodic`, `NeumannCell`, `DirichletCell`) coarsen `m → m/2` when
//!   `m` is even (coarse cell `I` is the union of fine cells `2I`, `2I+1`);
//! * `DirichletNode` (the interior faces of `n = m + 1` cells) coarsens `m → (m−1)/2` when
//!   `m ≥ 3` is odd (coarse node `J` is fine node `2J+1`, the walls stay walls).
//!
//! On a bounded axis of `n` cells both rules mean "`n` even, coarse grid `n/2` cells", so the
//! four MAC locations share one cell hierarchy. Coarsening is *selective*
//! (semi-coarsening, Trottenberg et al. §5.1): only the strongly coupled axes are halved,
//! those with `h_a² ≤ 2.5 h_min²` among the axes with at least two unknowns. Anisotropic
//! spacings are thereby equalised level by level (a spacing ratio of 4 takes two levels of
//! semi-coarsening), so that point relaxation stays a good smoother. An axis of one unknown
//! never coarsens. Coarsening stops when the level has at most 512 unknowns, or when a strongly
//! coupled axis cannot be halved (an odd cell count), whichever comes first; that level is the
//! coarsest and is solved exactly (below), whatever its size.
//!
//! # Smoother
//!
//! Red–black point Gauss–Seidel (colour `(i + j + k) mod 2`), `ν₁` sweeps before and `ν₂`
//! after the coarse-grid correction (default V(2,2)), over-relaxed by
//! `ω = 1 + 0.3 q²` where `q = s Σ 4/h² / (a' + s Σ 4/h²)` is the share of the couplings in
//! the diagonal: `ω = 1.3` for Poisson (which cuts the factor per cycle from 0.14 to 0.05 on
//! 32³), plain Gauss–Seidel for a Helmholtz operator dominated by its diagonal. Each half-sweep reads the other colour
//! from one buffer and writes the updated colour into a second one (the two alternate), so
//! the rows are updated in parallel without aliasing; for an even number of points along every
//! periodic axis this is exactly red–black Gauss–Seidel. (A periodic axis of odd length,
//! which can only occur on a level where that axis is weakly coupled, couples its last and
//! first point Jacobi-wise.) The non-symmetric `DirichletCell` closure has a larger diagonal
//! (`4/h²` against off-diagonals `4/3` and `1`), so `A'` stays strictly diagonally dominant
//! along those rows and the smoother converges.
//!
//! # Transfers
//!
//! Tensor products of 1D transfers, the identity along an axis that is not coarsened.
//! Prolongation `P` is linear interpolation: cell-centred `u_{2I} = ¾ U_I + ¼ U_{I−1}`,
//! `u_{2I+1} = ¾ U_I + ¼ U_{I+1}`, with the coarse ghost at a wall taken from the closure
//! (`NeumannCell`: `U_{−1} = U_0`; `DirichletCell`: `U_{−1} = −U_0`, a zero wall value; periodic
//! wraps); vertex-centred `u_{2J+1} = U_J`, `u_{2J} = ½ (U_{J−1} + U_J)`, wall values zero.
//! Restriction is the scaled adjoint `R = ½ Pᵀ` per coarsened axis: the cell-centred
//! `(1, 3, 3, 1)/8` and vertex-centred full weighting `(1, 2, 1)/4` in the interior. The
//! orders of the transfers (2 and 2) sum to more than the order of `L` (2), as required
//! (Trottenberg et al. §2.8.3). Both preserve constants and sums, so a zero-mean residual
//! restricts to a zero-mean coarse right-hand side.
//!
//! # Coarse solve
//!
//! Exact, by fast diagonalisation (Lynch, Rice & Thomas 1964): each 1D operator `K_a` is
//! similar to a symmetric matrix `S_a = E_a K_a E_a⁻¹` with `E_a` diagonal (`E = I` except
//! for `DirichletCell`, whose end rows are rescaled; see [`crate::ops::axis`]), `S_a = Q_a Λ_a
//! Q_aᵀ` is computed once in [`Multigrid::new`] by cyclic Jacobi rotations, and
//! `A'⁻¹ = (⊗ E_a⁻¹ Q_a) (a' + s Σ λ)⁻¹ (⊗ Q_aᵀ E_a)`. This holds for every `(a', s)` without
//! refactorising, and costs `4 N Σ m_a` per solve on the coarsest level.
//!
//! # Gauge
//!
//! When `a = 0` and the operator has a constant null vector
//! ([`OperatorSpec::has_constant_nullspace`]), the mean of the right-hand side is removed
//! first, the null mode is dropped in the coarse solve, and the returned solution has zero
//! mean. The relative residual is then measured against the mean-free right-hand side.
//!
//! # Cost and parallelism
//!
//! All level storage is allocated in [`Multigrid::new`]; `solve` does not allocate. Levels
//! with at least 32³ unknowns run smoothing, residual and transfers row-parallel on the rayon
//! pool. Norms and means are reduced over fixed chunks, so the result does not depend on the
//! number of threads.
//!
//! Reference: U. Trottenberg, C. W. Oosterlee & A. Schüller, *Multigrid*, Academic Press
//! (2001): §2.4–2.5 (V-cycle, transfers), §2.8 (cell-centred transfers and their orders),
//! §5.1–5.2 (anisotropy, semi-coarsening), §4.1 (red–black relaxation).

use rayon::prelude::*;

use crate::error::{BuildError, SolveError};
use crate::ops::axis::{AxisKind, AxisOperator, OperatorSpec};
use crate::poisson::{EllipticSolver, SolveStats};
use crate::real::Real;

/// Levels with at least this many unknowns run their loops on the rayon pool.
const PARALLEL_MIN_POINTS: usize = 32 * 32 * 32;
/// Approximate number of unknowns handled by one rayon task.
const TASK_POINTS: usize = 8192;
/// Coarsening stops once a level has at most this many unknowns.
const COARSEST_MAX_POINTS: usize = 512;
/// An axis is coarsened along with the finest-spaced axis when `h_a² ≤ STRONG_RATIO h_min²`.
const STRONG_RATIO: Real = 2.5;
/// Largest number of unknowns along one axis of the coarsest level (its dense
/// eigen-decomposition costs `O(m³)` in [`Multigrid::new`]).
const MAX_COARSEST_AXIS: usize = 512;
/// Fixed chunk length of the deterministic reductions (norms, means).
const REDUCE_CHUNK: usize = 4096;
/// Over-relaxation factor of the red–black sweeps for a Poisson-dominated level (see the
/// module docs). Measured worst factor per V(2,2) cycle over the 32³ battery of
/// `tests/multigrid_convergence.rs`: 0.145 with 1.0, 0.111 with 1.1, 0.078 with 1.2, 0.045
/// with 1.3 (and failures of the tighter tests with 1.4). On over-relaxed red–black
/// smoothing see I. Yavneh, SIAM J. Sci. Comput. 17 (1996) 180–192.
const OVER_RELAXATION: Real = 1.3;

/// Name used in [`SolveError::NotConverged`].
const SOLVER_NAME: &str = "multigrid";
/// Name used when `(a, b)` make the operator zero or indefinite.
const SOLVER_NAME_INDEFINITE: &str =
    "multigrid (a I + b L is zero or indefinite: need a = 0 or a·b < 0 with b != 0, or b = 0 with a != 0)";

/// Parameters of a [`Multigrid`] solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MultigridOptions {
    /// Stop when `‖f − A x‖₂ ≤ tolerance ‖f‖₂`. Default `1e-12`: enough for agreement with
    /// the direct solver to `1e-10` and above the round-off floor of `f64` residuals
    /// (about `1e-14` for a random right-hand side on 128³).
    pub tolerance: Real,
    /// Most V-cycles before [`SolveError::NotConverged`]. Default 50: the measured factor is
    /// below 0.1 per cycle, so `1e-12` takes about 12–15 cycles; 50 leaves a wide margin.
    pub max_cycles: usize,
    /// Red–black Gauss–Seidel sweeps before the coarse-grid correction. Default 2.
    pub pre_sweeps: usize,
    /// Red–black Gauss–Seidel sweeps after the coarse-grid correction. Default 2
    /// (V(2,2): about half the cycles of V(1,1) at well under twice the cost per cycle).
    pub post_sweeps: usize,
}

impl Default for MultigridOptions {
    fn default() -> Self {
        MultigridOptions {
            tolerance: 1e-12,
            max_cycles: 50,
            pre_sweeps: 2,
            post_sweeps: 2,
        }
    }
}

/// Geometric multigrid V-cycles for `(a I + b L) x = rhs` (see the module docs).
///
/// Admissible coefficients: `b ≠ 0` with `a = 0` or `a · b < 0` (a definite operator, or
/// the semi-definite Poisson operator), or `b = 0` with `a ≠ 0`. Other pairs make the
/// operator zero or indefinite and `solve` returns [`SolveError::NotConverged`] with zero
/// iterations and an infinite residual; non-finite `a`, `b` or right-hand side give
/// [`SolveError::NonFinite`].
#[derive(Debug, Clone)]
pub struct Multigrid {
    spec: OperatorSpec,
    options: MultigridOptions,
    levels: Vec<Level>,
    coarse: FastDiagonal,
    partials: Vec<Real>,
}

/// The operator coefficients of one solve, in the internal form `a' I + s K`.
#[derive(Debug, Clone, Copy)]
struct Coef {
    /// `a' ≥ 0`.
    a: Real,
    /// `s > 0`.
    s: Real,
}

/// One level: its operator, storage and the transfers to the next coarser level.
#[derive(Debug, Clone)]
struct Level {
    op: LevelOp,
    /// The iterate (unused, empty, on level 0, where the caller's `x` is used).
    x: Vec<Real>,
    /// The right-hand side.
    f: Vec<Real>,
    /// The residual.
    r: Vec<Real>,
    /// The second buffer of the red–black half-sweeps.
    tmp: Vec<Real>,
    /// Transfers to level `l + 1` (`None` on the coarsest level).
    transfer: Option<Transfer>,
}

/// The rows of `K = −L` along one axis, as coefficient tables.
#[derive(Debug, Clone)]
struct AxisStencil {
    /// `1/h²`: the interior rows are `(−c, 2c, −c)`.
    c: Real,
    /// Coefficient of the lower neighbour per row.
    lo: Vec<Real>,
    /// Diagonal per row.
    di: Vec<Real>,
    /// Coefficient of the upper neighbour per row.
    up: Vec<Real>,
    /// Index of the lower neighbour (wrapped when periodic; any valid index when `lo = 0`).
    prev: Vec<usize>,
    /// Index of the upper neighbour.
    next: Vec<usize>,
}

impl AxisStencil {
    fn new(op: &AxisOperator) -> AxisStencil {
        let m = op.m;
        let c = 1.0 / (op.h * op.h);
        let periodic = op.kind == AxisKind::Periodic;
        let mut st = AxisStencil {
            c,
            lo: vec![0.0; m],
            di: vec![0.0; m],
            up: vec![0.0; m],
            prev: vec![0; m],
            next: vec![0; m],
        };
        for r in 0..m {
            st.prev[r] = if r > 0 {
                r - 1
            } else if periodic {
                m - 1
            } else {
                0
            };
            st.next[r] = if r + 1 < m {
                r + 1
            } else if periodic {
                0
            } else {
                m - 1
            };
            // A periodic axis of one unknown is the zero operator.
            if periodic && m == 1 {
                continue;
            }
            let (lo, d, up) = op.row(r);
            st.lo[r] = -lo * c;
            st.di[r] = -d * c;
            st.up[r] = -up * c;
        }
        st
    }

    /// `(neighbour sum, diagonal)` of row `i` along x, for the row `xr`.
    #[inline(always)]
    fn x_terms(&self, xr: &[Real], i: usize, mx: usize) -> (Real, Real) {
        if i == 0 || i + 1 == mx {
            (
                self.lo[i] * xr[self.prev[i]] + self.up[i] * xr[self.next[i]],
                self.di[i],
            )
        } else {
            (-self.c * (xr[i - 1] + xr[i + 1]), 2.0 * self.c)
        }
    }
}

/// The operator of one level.
#[derive(Debug, Clone)]
struct LevelOp {
    dims: [usize; 3],
    axes: [AxisOperator; 3],
    st: [AxisStencil; 3],
    /// `Σ 4/h²` over the coupled axes: the largest off-diagonal row sum of `K`.
    coupling: Real,
    parallel: bool,
}

/// Where one row `(j, k)` (all `i`) finds its y and z neighbours, and their coefficients.
#[derive(Debug, Clone, Copy)]
struct RowGeom {
    j: usize,
    k: usize,
    base: usize,
    y_prev: usize,
    y_next: usize,
    z_prev: usize,
    z_next: usize,
    ly: Real,
    uy: Real,
    lz: Real,
    uz: Real,
    dyz: Real,
}

impl LevelOp {
    fn new(axes: [AxisOperator; 3]) -> LevelOp {
        let dims = [axes[0].m, axes[1].m, axes[2].m];
        let n: usize = dims.iter().product();
        LevelOp {
            dims,
            axes,
            st: std::array::from_fn(|a| AxisStencil::new(&axes[a])),
            coupling: axes
                .iter()
                .filter(|a| a.m >= 2)
                .map(|a| 4.0 / (a.h * a.h))
                .sum(),
            parallel: n >= PARALLEL_MIN_POINTS,
        }
    }

    fn len(&self) -> usize {
        self.dims.iter().product()
    }

    fn row(&self, q: usize) -> RowGeom {
        let [mx, my, _] = self.dims;
        let (j, k) = (q % my, q / my);
        let (sy, sz) = (&self.st[1], &self.st[2]);
        RowGeom {
            j,
            k,
            base: q * mx,
            y_prev: mx * (sy.prev[j] + my * k),
            y_next: mx * (sy.next[j] + my * k),
            z_prev: mx * (j + my * sz.prev[k]),
            z_next: mx * (j + my * sz.next[k]),
            ly: sy.lo[j],
            uy: sy.up[j],
            lz: sz.lo[k],
            uz: sz.up[k],
            dyz: sy.di[j] + sz.di[k],
        }
    }

    /// `r = f − A' x`.
    fn residual(&self, c: Coef, x: &[Real], f: &[Real], r: &mut [Real]) {
        let mx = self.dims[0];
        let sx = &self.st[0];
        for_chunks(r, mx, self.parallel, |q, rr| {
            let g = self.row(q);
            let xr = &x[g.base..g.base + mx];
            let yp = &x[g.y_prev..g.y_prev + mx];
            let yn = &x[g.y_next..g.y_next + mx];
            let zp = &x[g.z_prev..g.z_prev + mx];
            let zn = &x[g.z_next..g.z_next + mx];
            let fr = &f[g.base..g.base + mx];
            for i in 0..mx {
                let (nbx, dx) = sx.x_terms(xr, i, mx);
                let nb = nbx + g.ly * yp[i] + g.uy * yn[i] + g.lz * zp[i] + g.uz * zn[i];
                rr[i] = fr[i] - (c.a * xr[i] + c.s * (nb + (dx + g.dyz) * xr[i]));
            }
        });
    }

    /// One red–black half-sweep: `out` = `x` with the points of `colour` relaxed
    /// (over-relaxed by `omega`).
    fn half_sweep(
        &self,
        c: Coef,
        omega: Real,
        colour: usize,
        x: &[Real],
        f: &[Real],
        out: &mut [Real],
    ) {
        let mx = self.dims[0];
        let sx = &self.st[0];
        for_chunks(out, mx, self.parallel, |q, or| {
            let g = self.row(q);
            let xr = &x[g.base..g.base + mx];
            let yp = &x[g.y_prev..g.y_prev + mx];
            let yn = &x[g.y_next..g.y_next + mx];
            let zp = &x[g.z_prev..g.z_prev + mx];
            let zn = &x[g.z_next..g.z_next + mx];
            let fr = &f[g.base..g.base + mx];
            or.copy_from_slice(xr);
            let start = (colour + g.j + g.k) & 1;
            for i in (start..mx).step_by(2) {
                let (nbx, dx) = sx.x_terms(xr, i, mx);
                let nb = nbx + g.ly * yp[i] + g.uy * yn[i] + g.lz * zp[i] + g.uz * zn[i];
                let den = c.a + c.s * (dx + g.dyz);
                or[i] = if den > 0.0 {
                    xr[i] + omega * ((fr[i] - c.s * nb) / den - xr[i])
                } else {
                    0.0
                };
            }
        });
    }

    /// `sweeps` red–black Gauss–Seidel sweeps on `A' x = f`; `tmp` is scratch.
    fn smooth(&self, c: Coef, x: &mut [Real], f: &[Real], tmp: &mut [Real], sweeps: usize) {
        // Over-relax in proportion to how much the couplings dominate the diagonal: the full
        // OVER_RELAXATION for Poisson, plain Gauss–Seidel for a diagonally dominated Helmholtz.
        let stiff = c.s * self.coupling;
        let share = stiff / (c.a + stiff);
        let omega = 1.0 + (OVER_RELAXATION - 1.0) * share * share;
        for _ in 0..sweeps {
            self.half_sweep(c, omega, 0, x, f, tmp);
            self.half_sweep(c, omega, 1, tmp, f, x);
        }
    }
}

/// A 1D transfer row: up to four `(index, weight)` taps.
#[derive(Debug, Clone, Copy, Default)]
struct Taps {
    idx: [usize; 4],
    w: [Real; 4],
    len: usize,
}

impl Taps {
    fn single(i: usize) -> Taps {
        let mut t = Taps::default();
        t.push(i, 1.0);
        t
    }

    /// Adds `w` to the tap of index `i` (merging repeated indices).
    fn push(&mut self, i: usize, w: Real) {
        for p in 0..self.len {
            if self.idx[p] == i {
                self.w[p] += w;
                return;
            }
        }
        assert!(self.len < 4, "a 1D transfer row has at most four taps");
        self.idx[self.len] = i;
        self.w[self.len] = w;
        self.len += 1;
    }

    #[inline(always)]
    fn apply(&self, v: &[Real]) -> Real {
        let mut acc = 0.0;
        for p in 0..self.len {
            acc += self.w[p] * v[self.idx[p]];
        }
        acc
    }

    fn iter(&self) -> impl Iterator<Item = (usize, Real)> + '_ {
        (0..self.len).map(|p| (self.idx[p], self.w[p]))
    }
}

/// Prolongation and restriction between a level and the next coarser one.
#[derive(Debug, Clone)]
struct Transfer {
    fine_dims: [usize; 3],
    coarse_dims: [usize; 3],
    /// Per axis, per fine index: the coarse taps of `P`.
    prolong: [Vec<Taps>; 3],
    /// Per axis, per coarse index: the fine taps of `R = ½ Pᵀ` (identity if not coarsened).
    restrict: [Vec<Taps>; 3],
    parallel: bool,
}

/// The 1D prolongation of `op` (`m` fine unknowns) when the axis is coarsened.
fn prolong_taps_1d(op: &AxisOperator, coarse_m: usize) -> Vec<Taps> {
    let m = op.m;
    let mut out = vec![Taps::default(); m];
    match op.kind {
        AxisKind::DirichletNode => {
            for (i, t) in out.iter_mut().enumerate() {
                if i % 2 == 1 {
                    t.push((i - 1) / 2, 1.0);
                } else {
                    // Between coarse nodes i/2 − 1 and i/2; out of range is a wall (zero).
                    if i >= 2 {
                        t.push(i / 2 - 1, 0.5);
                    }
                    if i / 2 < coarse_m {
                        t.push(i / 2, 0.5);
                    }
                }
            }
        }
        AxisKind::Periodic | AxisKind::NeumannCell | AxisKind::DirichletCell => {
            let big = coarse_m as isize;
            for (i, t) in out.iter_mut().enumerate() {
                let c = i / 2;
                let nb = if i % 2 == 0 {
                    c as isize - 1
                } else {
                    c as isize + 1
                };
                t.push(c, 0.75);
                if (0..big).contains(&nb) {
                    t.push(nb as usize, 0.25);
                } else {
                    match op.kind {
                        AxisKind::Periodic => t.push(nb.rem_euclid(big) as usize, 0.25),
                        AxisKind::NeumannCell => t.push(c, 0.25),
                        // Ghost −U_c: zero at the wall half a fine cell beyond the fine cell.
                        _ => t.push(c, -0.25),
                    }
                }
            }
        }
    }
    out
}

impl Transfer {
    fn new(fine: &LevelOp, coarse: &LevelOp, coarsened: [bool; 3]) -> Transfer {
        let prolong: [Vec<Taps>; 3] = std::array::from_fn(|a| {
            if coarsened[a] {
                prolong_taps_1d(&fine.axes[a], coarse.dims[a])
            } else {
                (0..fine.dims[a]).map(Taps::single).collect()
            }
        });
        let restrict = std::array::from_fn(|a| {
            let scale = if coarsened[a] { 0.5 } else { 1.0 };
            let mut r = vec![Taps::default(); coarse.dims[a]];
            for (i, t) in prolong[a].iter().enumerate() {
                for (c, w) in t.iter() {
                    r[c].push(i, scale * w);
                }
            }
            r
        });
        Transfer {
            fine_dims: fine.dims,
            coarse_dims: coarse.dims,
            prolong,
            restrict,
            parallel: fine.parallel,
        }
    }

    /// `fc = R r` (overwrites `fc`).
    fn restrict(&self, r: &[Real], fc: &mut [Real]) {
        let [mx, my, _] = self.fine_dims;
        let [cx, cy, _] = self.coarse_dims;
        let [rx, ry, rz] = &self.restrict;
        for_chunks(fc, cx, self.parallel, |q, row| {
            let (jc, kc) = (q % cy, q / cy);
            row.fill(0.0);
            for (kf, wz) in rz[kc].iter() {
                for (jf, wy) in ry[jc].iter() {
                    let w = wz * wy;
                    let base = mx * (jf + my * kf);
                    let fr = &r[base..base + mx];
                    for (out, t) in row.iter_mut().zip(rx.iter()) {
                        *out += w * t.apply(fr);
                    }
                }
            }
        });
    }

    /// `x += P e`.
    fn prolong_add(&self, e: &[Real], x: &mut [Real]) {
        let [mx, my, _] = self.fine_dims;
        let [cx, cy, _] = self.coarse_dims;
        let [px, py, pz] = &self.prolong;
        for_chunks(x, mx, self.parallel, |q, row| {
            let (j, k) = (q % my, q / my);
            for (kc, wz) in pz[k].iter() {
                for (jc, wy) in py[j].iter() {
                    let w = wz * wy;
                    let base = cx * (jc + cy * kc);
                    let er = &e[base..base + cx];
                    for (out, t) in row.iter_mut().zip(px.iter()) {
                        *out += w * t.apply(er);
                    }
                }
            }
        });
    }
}

/// The exact coarsest-level solver by fast diagonalisation (see the module docs).
#[derive(Debug, Clone)]
struct FastDiagonal {
    dims: [usize; 3],
    /// Per axis, `W_a = Q_aᵀ E_a` (row-major `m × m`).
    forward: [Vec<Real>; 3],
    /// Per axis, `V_a = E_a⁻¹ Q_a`.
    backward: [Vec<Real>; 3],
    /// Per axis, the eigenvalues of `K_a` (all `≥ 0` up to round-off).
    lambda: [Vec<Real>; 3],
    /// Per axis, the index of the zero eigenvalue of a `Periodic`/`NeumannCell` axis.
    null: [Option<usize>; 3],
    b1: Vec<Real>,
    b2: Vec<Real>,
    parallel: bool,
}

impl FastDiagonal {
    fn new(op: &LevelOp) -> FastDiagonal {
        let mut forward: [Vec<Real>; 3] = Default::default();
        let mut backward: [Vec<Real>; 3] = Default::default();
        let mut lambda: [Vec<Real>; 3] = Default::default();
        let mut null = [None; 3];
        for a in 0..3 {
            let m = op.dims[a];
            let st = &op.st[a];
            // K_a as a dense matrix.
            let mut k = vec![0.0; m * m];
            for r in 0..m {
                k[r * m + r] += st.di[r];
                k[r * m + st.prev[r]] += st.lo[r];
                k[r * m + st.next[r]] += st.up[r];
            }
            // Diagonal similarity E with E K E⁻¹ symmetric.
            let mut e = vec![1.0; m];
            if op.axes[a].kind != AxisKind::Periodic {
                for r in 0..m.saturating_sub(1) {
                    let (upper, lower) = (k[r * m + r + 1], k[(r + 1) * m + r]);
                    e[r + 1] = if upper != 0.0 && lower != 0.0 {
                        e[r] * (upper / lower).sqrt()
                    } else {
                        e[r]
                    };
                }
            }
            let mut s = vec![0.0; m * m];
            for r in 0..m {
                for q in 0..m {
                    s[r * m + q] = 0.5 * (e[r] * k[r * m + q] / e[q] + e[q] * k[q * m + r] / e[r]);
                }
            }
            let mut qm = vec![0.0; m * m];
            symmetric_eigen(&mut s, &mut qm, m);
            let lam: Vec<Real> = (0..m).map(|r| s[r * m + r]).collect();
            let mut w = vec![0.0; m * m];
            let mut v = vec![0.0; m * m];
            for p in 0..m {
                for q in 0..m {
                    w[p * m + q] = qm[q * m + p] * e[q];
                    v[p * m + q] = qm[p * m + q] / e[p];
                }
            }
            if matches!(op.axes[a].kind, AxisKind::Periodic | AxisKind::NeumannCell) {
                null[a] = (0..m).min_by(|&p, &q| lam[p].total_cmp(&lam[q]));
            }
            forward[a] = w;
            backward[a] = v;
            lambda[a] = lam;
        }
        let n = op.len();
        FastDiagonal {
            dims: op.dims,
            forward,
            backward,
            lambda,
            null,
            b1: vec![0.0; n],
            b2: vec![0.0; n],
            parallel: op.parallel,
        }
    }

    /// `out = A'⁻¹ rhs`, dropping the null mode when `a' = 0` and there is one.
    fn solve(&mut self, c: Coef, rhs: &[Real], out: &mut [Real]) {
        let (d, par) = (self.dims, self.parallel);
        apply_axis(d, 0, &self.forward[0], rhs, &mut self.b1, par);
        apply_axis(d, 1, &self.forward[1], &self.b1, &mut self.b2, par);
        apply_axis(d, 2, &self.forward[2], &self.b2, &mut self.b1, par);
        let [mx, my, _] = d;
        let [lx, ly, lz] = &self.lambda;
        let null = if c.a == 0.0 {
            match self.null {
                [Some(p), Some(q), Some(r)] => Some((p, q, r)),
                _ => None,
            }
        } else {
            None
        };
        for_chunks(&mut self.b1, mx, par, |q, row| {
            let (j, k) = (q % my, q / my);
            let lyz = ly[j] + lz[k];
            for (i, v) in row.iter_mut().enumerate() {
                let den = c.a + c.s * (lx[i] + lyz);
                *v = if null == Some((i, j, k)) || den <= 0.0 {
                    0.0
                } else {
                    *v / den
                };
            }
        });
        apply_axis(d, 0, &self.backward[0], &self.b1, &mut self.b2, par);
        apply_axis(d, 1, &self.backward[1], &self.b2, &mut self.b1, par);
        apply_axis(d, 2, &self.backward[2], &self.b1, out, par);
    }
}

/// `out = (M along axis) inp` for a row-major `m_axis × m_axis` matrix `mat`.
fn apply_axis(
    dims: [usize; 3],
    axis: usize,
    mat: &[Real],
    inp: &[Real],
    out: &mut [Real],
    parallel: bool,
) {
    let [mx, my, mz] = dims;
    match axis {
        0 => for_chunks(out, mx, parallel, |q, row| {
            let ir = &inp[q * mx..(q + 1) * mx];
            for (p, o) in row.iter_mut().enumerate() {
                let mr = &mat[p * mx..(p + 1) * mx];
                *o = mr.iter().zip(ir).map(|(a, b)| a * b).sum();
            }
        }),
        1 => for_chunks(out, mx * my, parallel, |k, plane| {
            let ip = &inp[k * mx * my..(k + 1) * mx * my];
            for (p, orow) in plane.chunks_mut(mx).enumerate() {
                orow.fill(0.0);
                for q in 0..my {
                    let w = mat[p * my + q];
                    if w != 0.0 {
                        for (o, v) in orow.iter_mut().zip(&ip[q * mx..(q + 1) * mx]) {
                            *o += w * v;
                        }
                    }
                }
            }
        }),
        _ => for_chunks(out, mx * my, parallel, |p, plane| {
            plane.fill(0.0);
            for q in 0..mz {
                let w = mat[p * mz + q];
                if w != 0.0 {
                    let ip = &inp[q * mx * my..(q + 1) * mx * my];
                    for (o, v) in plane.iter_mut().zip(ip) {
                        *o += w * v;
                    }
                }
            }
        }),
    }
}

/// Eigen-decomposition `S = Q Λ Qᵀ` of a symmetric `m × m` matrix by cyclic Jacobi
/// rotations: on return `s` is diagonal (`Λ`) and `q` holds the eigenvectors as columns.
fn symmetric_eigen(s: &mut [Real], q: &mut [Real], m: usize) {
    q.fill(0.0);
    for i in 0..m {
        q[i * m + i] = 1.0;
    }
    let total: Real = s.iter().map(|v| v * v).sum();
    for _sweep in 0..100 {
        let mut off = 0.0;
        for p in 0..m {
            for r in p + 1..m {
                off += s[p * m + r] * s[p * m + r];
            }
        }
        if off <= 1e-34 * total || off == 0.0 {
            break;
        }
        for p in 0..m {
            for r in p + 1..m {
                let apr = s[p * m + r];
                if apr.abs() <= 1e-300 {
                    continue;
                }
                let theta = (s[r * m + r] - s[p * m + p]) / (2.0 * apr);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let cs = 1.0 / (t * t + 1.0).sqrt();
                let sn = t * cs;
                for k in 0..m {
                    let (kp, kr) = (s[k * m + p], s[k * m + r]);
                    s[k * m + p] = cs * kp - sn * kr;
                    s[k * m + r] = sn * kp + cs * kr;
                }
                for k in 0..m {
                    let (pk, rk) = (s[p * m + k], s[r * m + k]);
                    s[p * m + k] = cs * pk - sn * rk;
                    s[r * m + k] = sn * pk + cs * rk;
                }
                for k in 0..m {
                    let (kp, kr) = (q[k * m + p], q[k * m + r]);
                    q[k * m + p] = cs * kp - sn * kr;
                    q[k * m + r] = sn * kp + cs * kr;
                }
            }
        }
    }
}

/// Runs `f(chunk index, chunk)` over `out.chunks_mut(len)`, on the rayon pool if `parallel`.
fn for_chunks<F>(out: &mut [Real], len: usize, parallel: bool, f: F)
where
    F: Fn(usize, &mut [Real]) + Sync + Send,
{
    if parallel {
        let min = (TASK_POINTS / len.max(1)).max(1);
        out.par_chunks_mut(len)
            .enumerate()
            .with_min_len(min)
            .for_each(|(q, c)| f(q, c));
    } else {
        out.chunks_mut(len).enumerate().for_each(|(q, c)| f(q, c));
    }
}

/// `Σ g(v_i)` reduced over fixed chunks (thread-count independent).
fn reduce(v: &[Real], partials: &mut [Real], parallel: bool, g: fn(Real) -> Real) -> Real {
    let n = v.len().div_ceil(REDUCE_CHUNK);
    let partials = &mut partials[..n];
    if parallel {
        partials
            .par_iter_mut()
            .zip(v.par_chunks(REDUCE_CHUNK))
            .for_each(|(p, c)| *p = c.iter().map(|&x| g(x)).sum());
    } else {
        partials
            .iter_mut()
            .zip(v.chunks(REDUCE_CHUNK))
            .for_each(|(p, c)| *p = c.iter().map(|&x| g(x)).sum());
    }
    partials.iter().sum()
}

fn norm2(v: &[Real], partials: &mut [Real], parallel: bool) -> Real {
    reduce(v, partials, parallel, |x| x * x).sqrt()
}

fn mean(v: &[Real], partials: &mut [Real], parallel: bool) -> Real {
    reduce(v, partials, parallel, |x| x) / v.len() as Real
}

/// Whether axis `op` can be halved (see the module docs).
fn can_coarsen(op: &AxisOperator) -> bool {
    match op.kind {
        AxisKind::DirichletNode => op.m >= 3 && op.m % 2 == 1,
        _ => op.m >= 2 && op.m % 2 == 0,
    }
}

/// The axes to coarsen next, or `None` when `axes` is the coarsest level.
fn coarsening_mask(axes: &[AxisOperator; 3]) -> Option<[bool; 3]> {
    let n: usize = axes.iter().map(|a| a.m).product();
    if n <= COARSEST_MAX_POINTS {
        return None;
    }
    let h_min = axes
        .iter()
        .filter(|a| a.m >= 2)
        .map(|a| a.h)
        .fold(Real::INFINITY, Real::min);
    let strong: [bool; 3] = std::array::from_fn(|a| {
        axes[a].m >= 2 && axes[a].h * axes[a].h <= STRONG_RATIO * h_min * h_min
    });
    if (0..3).any(|a| strong[a] && !can_coarsen(&axes[a])) || !strong.iter().any(|&s| s) {
        return None;
    }
    Some(strong)
}

impl Multigrid {
    /// Builds the level hierarchy, the transfers and the coarse solver for `spec`, and
    /// allocates all storage used by [`EllipticSolver::solve`].
    ///
    /// Errors: an axis with no unknowns or a non-positive or non-finite spacing; a tolerance
    /// that is not in `(0, 1)`; zero `max_cycles`; zero smoothing sweeps; a coarsest level
    /// with more than 512 unknowns along one axis (a size with a large odd factor).
    pub fn new(spec: OperatorSpec, options: MultigridOptions) -> Result<Multigrid, BuildError> {
        for (a, op) in spec.axes.iter().enumerate() {
            if op.m == 0 {
                return Err(BuildError::invalid(
                    format!("multigrid.spec.axes[{a}].m"),
                    "an axis needs at least one unknown",
                ));
            }
            if !(op.h.is_finite() && op.h > 0.0) {
                return Err(BuildError::invalid(
                    format!("multigrid.spec.axes[{a}].h"),
                    format!("must be positive and finite, got {}", op.h),
                ));
            }
        }
        if !(options.tolerance.is_finite() && options.tolerance > 0.0 && options.tolerance < 1.0) {
            return Err(BuildError::invalid(
                "multigrid.tolerance",
                format!("must lie in (0, 1), got {}", options.tolerance),
            ));
        }
        if options.max_cycles == 0 {
            return Err(BuildError::invalid(
                "multigrid.max_cycles",
                "must be at least 1",
            ));
        }
        if options.pre_sweeps + options.post_sweeps == 0 {
            return Err(BuildError::invalid(
                "multigrid.pre_sweeps + post_sweeps",
                "at least one smoothing sweep is needed",
            ));
        }

        let mut ops = vec![LevelOp::new(spec.axes)];
        let mut masks = Vec::new();
        while let Some(mask) = coarsening_mask(&ops[ops.len() - 1].axes) {
            let fine = &ops[ops.len() - 1].axes;
            let axes = std::array::from_fn(|a| {
                let op = fine[a];
                if !mask[a] {
                    op
                } else {
                    let m = match op.kind {
                        AxisKind::DirichletNode => (op.m - 1) / 2,
                        _ => op.m / 2,
                    };
                    AxisOperator {
                        kind: op.kind,
                        m,
                        h: 2.0 * op.h,
                    }
                }
            });
            ops.push(LevelOp::new(axes));
            masks.push(mask);
        }
        let coarsest = &ops[ops.len() - 1];
        for a in 0..3 {
            if coarsest.dims[a] > MAX_COARSEST_AXIS {
                return Err(BuildError::invalid(
                    format!("multigrid.spec.axes[{a}].m"),
                    format!(
                        "coarsening stops at {} unknowns along this axis (more than {}): \
                         choose a cell count with a small odd factor",
                        coarsest.dims[a], MAX_COARSEST_AXIS
                    ),
                ));
            }
        }
        let coarse = FastDiagonal::new(coarsest);
        let nl = ops.len();
        let mut levels = Vec::with_capacity(nl);
        for (l, op) in ops.iter().enumerate() {
            let n = op.len();
            let transfer = (l + 1 < nl).then(|| Transfer::new(op, &ops[l + 1], masks[l]));
            levels.push(Level {
                op: op.clone(),
                x: vec![0.0; if l == 0 { 0 } else { n }],
                f: vec![0.0; n],
                r: vec![0.0; if l + 1 < nl || l == 0 { n } else { 0 }],
                tmp: vec![0.0; if l + 1 < nl || l == 0 { n } else { 0 }],
                transfer,
            });
        }
        Ok(Multigrid {
            spec,
            options,
            levels,
            coarse,
            partials: vec![0.0; spec.len().div_ceil(REDUCE_CHUNK)],
        })
    }

    /// The options this solver was built with.
    pub fn options(&self) -> &MultigridOptions {
        &self.options
    }

    /// Number of levels (1 when the given grid is already the coarsest).
    pub fn num_levels(&self) -> usize {
        self.levels.len()
    }

    /// Unknowns per axis on level `level` (0 is the finest); panics if `level` is out of
    /// range.
    pub fn level_dims(&self, level: usize) -> [usize; 3] {
        self.levels[level].op.dims
    }

    /// One V-cycle on `A' x = f₀`. On entry `levels[0].r` holds `f₀ − A' x` (used when there
    /// is a single level).
    fn cycle(&mut self, c: Coef, x0: &mut [Real]) {
        let nl = self.levels.len();
        let (pre, post) = (self.options.pre_sweeps, self.options.post_sweeps);
        if nl == 1 {
            let lv = &mut self.levels[0];
            self.coarse.solve(c, &lv.r, &mut lv.tmp);
            for (xi, ei) in x0.iter_mut().zip(&lv.tmp) {
                *xi += ei;
            }
            return;
        }
        for l in 0..nl - 1 {
            let (head, tail) = self.levels.split_at_mut(l + 1);
            let (fine, coarse) = (&mut head[l], &mut tail[0]);
            let x: &mut [Real] = if l == 0 { &mut *x0 } else { &mut fine.x };
            fine.op.smooth(c, x, &fine.f, &mut fine.tmp, pre);
            fine.op.residual(c, x, &fine.f, &mut fine.r);
            let transfer = fine
                .transfer
                .as_ref()
                .expect("a finer level has a transfer");
            transfer.restrict(&fine.r, &mut coarse.f);
            if l + 2 < nl {
                coarse.x.fill(0.0);
            }
        }
        let last = &mut self.levels[nl - 1];
        self.coarse.solve(c, &last.f, &mut last.x);
        for l in (0..nl - 1).rev() {
            let (head, tail) = self.levels.split_at_mut(l + 1);
            let (fine, coarse) = (&mut head[l], &tail[0]);
            let x: &mut [Real] = if l == 0 { &mut *x0 } else { &mut fine.x };
            let transfer = fine
                .transfer
                .as_ref()
                .expect("a finer level has a transfer");
            transfer.prolong_add(&coarse.x, x);
            fine.op.smooth(c, x, &fine.f, &mut fine.tmp, post);
        }
    }

    /// `‖f₀ − A' x‖₂`, leaving the residual in `levels[0].r`.
    fn residual_norm(&mut self, c: Coef, x: &[Real]) -> Real {
        let lv = &mut self.levels[0];
        lv.op.residual(c, x, &lv.f, &mut lv.r);
        norm2(&lv.r, &mut self.partials, lv.op.parallel)
    }
}

impl EllipticSolver for Multigrid {
    fn spec(&self) -> &OperatorSpec {
        &self.spec
    }

    /// V-cycles from the initial guess `x` until the relative residual (against the
    /// mean-free right-hand side in the singular case) is at most the tolerance.
    fn solve(
        &mut self,
        a: Real,
        b: Real,
        rhs: &[Real],
        x: &mut [Real],
    ) -> Result<SolveStats, SolveError> {
        let n = self.spec.len();
        if rhs.len() != n || x.len() != n {
            return Err(SolveError::Size(format!(
                "multigrid expects {n} unknowns, got rhs {} and x {}",
                rhs.len(),
                x.len()
            )));
        }
        for (name, v) in [("a", a), ("b", b)] {
            if !v.is_finite() {
                return Err(SolveError::NonFinite {
                    quantity: format!("multigrid coefficient {name}"),
                    location: "operator a I + b L".to_string(),
                    value: v,
                });
            }
        }
        let indefinite = SolveError::NotConverged {
            solver: SOLVER_NAME_INDEFINITE,
            iterations: 0,
            residual: Real::INFINITY,
            tolerance: self.options.tolerance,
        };
        if b == 0.0 {
            if a == 0.0 {
                return Err(indefinite);
            }
            for (xi, ri) in x.iter_mut().zip(rhs) {
                *xi = ri / a;
            }
            return Ok(SolveStats::default());
        }
        let sigma = if b > 0.0 { -1.0 } else { 1.0 };
        let c = Coef {
            a: sigma * a,
            s: -sigma * b,
        };
        if c.a < 0.0 {
            return Err(indefinite);
        }
        let singular = c.a == 0.0 && self.spec.has_constant_nullspace();
        let parallel = self.levels[0].op.parallel;

        let f = &mut self.levels[0].f;
        for (fi, ri) in f.iter_mut().zip(rhs) {
            *fi = sigma * ri;
        }
        if singular {
            let m = mean(f, &mut self.partials, parallel);
            f.iter_mut().for_each(|v| *v -= m);
        }
        let f_norm = norm2(f, &mut self.partials, parallel);
        if !f_norm.is_finite() {
            return Err(SolveError::NonFinite {
                quantity: "multigrid right-hand side".to_string(),
                location: "‖rhs‖₂".to_string(),
                value: f_norm,
            });
        }
        if f_norm == 0.0 {
            x.fill(0.0);
            return Ok(SolveStats::default());
        }

        let mut r_norm = self.residual_norm(c, x);
        if !r_norm.is_finite() {
            return Err(SolveError::NonFinite {
                quantity: "multigrid initial guess".to_string(),
                location: "‖rhs − A x₀‖₂".to_string(),
                value: r_norm,
            });
        }
        let r_start = r_norm;
        let tol = self.options.tolerance;
        let mut cycles = 0;
        while r_norm > tol * f_norm {
            if cycles == self.options.max_cycles || !r_norm.is_finite() {
                return Err(SolveError::NotConverged {
                    solver: SOLVER_NAME,
                    iterations: cycles,
                    residual: r_norm / f_norm,
                    tolerance: tol,
                });
            }
            self.cycle(c, x);
            cycles += 1;
            r_norm = self.residual_norm(c, x);
        }
        if singular {
            // Twice: the first pass leaves a round-off mean of the size ε·|x| of the input.
            for _ in 0..2 {
                let m = mean(x, &mut self.partials, parallel);
                x.iter_mut().for_each(|v| *v -= m);
            }
        }
        let factor = if cycles > 0 && r_start > 0.0 {
            (r_norm / r_start).powf(1.0 / cycles as Real)
        } else {
            0.0
        };
        Ok(SolveStats {
            iterations: cycles,
            residual: r_norm / f_norm,
            convergence_factor: factor,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(kind: AxisKind, m: usize, h: Real) -> AxisOperator {
        AxisOperator { kind, m, h }
    }

    fn lcg(seed: &mut u64) -> Real {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as Real) / ((1u64 << 53) as Real) - 0.5
    }

    const KINDS: [AxisKind; 4] = [
        AxisKind::Periodic,
        AxisKind::NeumannCell,
        AxisKind::DirichletNode,
        AxisKind::DirichletCell,
    ];

    #[test]
    fn jacobi_eigen_reconstructs_symmetric_matrix() {
        let m = 9;
        let mut seed = 3;
        let mut s0 = vec![0.0; m * m];
        for p in 0..m {
            for q in p..m {
                let v = lcg(&mut seed);
                s0[p * m + q] = v;
                s0[q * m + p] = v;
            }
        }
        let mut s = s0.clone();
        let mut q = vec![0.0; m * m];
        symmetric_eigen(&mut s, &mut q, m);
        for p in 0..m {
            for r in 0..m {
                let rec: Real = (0..m)
                    .map(|k| q[p * m + k] * s[k * m + k] * q[r * m + k])
                    .sum();
                assert!((rec - s0[p * m + r]).abs() < 1e-13, "entry ({p},{r})");
            }
        }
    }

    #[test]
    fn level_residual_matches_operator_spec_apply_for_all_kinds() {
        let mut seed = 7;
        for &kx in &KINDS {
            for &ky in &KINDS {
                for (mz, kz) in [
                    (1, AxisKind::Periodic),
                    (2, AxisKind::Periodic),
                    (5, AxisKind::DirichletCell),
                ] {
                    let spec = OperatorSpec {
                        axes: [axis(kx, 6, 0.3), axis(ky, 3, 0.7), axis(kz, mz, 0.5)],
                    };
                    let op = LevelOp::new(spec.axes);
                    let n = spec.len();
                    let x: Vec<Real> = (0..n).map(|_| lcg(&mut seed)).collect();
                    let f: Vec<Real> = (0..n).map(|_| lcg(&mut seed)).collect();
                    let (a, b) = (0.7, -1.3);
                    let mut ax = vec![0.0; n];
                    spec.apply(a, b, &x, &mut ax);
                    let mut r = vec![0.0; n];
                    op.residual(Coef { a, s: -b }, &x, &f, &mut r);
                    for p in 0..n {
                        assert!(
                            (r[p] - (f[p] - ax[p])).abs() < 1e-12,
                            "{kx:?} {ky:?} {kz:?} at {p}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn restriction_is_half_the_adjoint_of_prolongation_and_preserves_constants() {
        for &kind in &KINDS {
            let m = if kind == AxisKind::DirichletNode {
                7
            } else {
                8
            };
            let op = axis(kind, m, 0.1);
            let coarse_m = if kind == AxisKind::DirichletNode {
                3
            } else {
                4
            };
            let p = prolong_taps_1d(&op, coarse_m);
            if matches!(kind, AxisKind::Periodic | AxisKind::NeumannCell) {
                for t in &p {
                    let s: Real = t.iter().map(|(_, w)| w).sum();
                    assert!(
                        (s - 1.0).abs() < 1e-15,
                        "{kind:?}: P maps constants to constants"
                    );
                }
            }
            let fine = LevelOp::new([
                op,
                axis(AxisKind::Periodic, 1, 1.0),
                axis(AxisKind::Periodic, 1, 1.0),
            ]);
            let coarse = LevelOp::new([
                axis(kind, coarse_m, 0.2),
                axis(AxisKind::Periodic, 1, 1.0),
                axis(AxisKind::Periodic, 1, 1.0),
            ]);
            let t = Transfer::new(&fine, &coarse, [true, false, false]);
            let mut seed = 11;
            let u: Vec<Real> = (0..m).map(|_| lcg(&mut seed)).collect();
            let e: Vec<Real> = (0..coarse_m).map(|_| lcg(&mut seed)).collect();
            let mut ru = vec![0.0; coarse_m];
            t.restrict(&u, &mut ru);
            let mut pe = vec![0.0; m];
            t.prolong_add(&e, &mut pe);
            let lhs: Real = ru.iter().zip(&e).map(|(a, b)| a * b).sum();
            let rhs: Real = 0.5 * u.iter().zip(&pe).map(|(a, b)| a * b).sum::<Real>();
            assert!((lhs - rhs).abs() < 1e-14, "{kind:?}: ⟨R u, e⟩ = ½ ⟨u, P e⟩");
        }
    }

    #[test]
    fn coarse_solver_is_exact_for_all_kinds() {
        let mut seed = 5;
        for &kx in &KINDS {
            for &ky in &KINDS {
                let spec = OperatorSpec {
                    axes: [
                        axis(kx, 5, 0.2),
                        axis(ky, 4, 0.3),
                        axis(AxisKind::DirichletCell, 3, 0.25),
                    ],
                };
                let op = LevelOp::new(spec.axes);
                let mut fd = FastDiagonal::new(&op);
                let n = spec.len();
                let f: Vec<Real> = (0..n).map(|_| lcg(&mut seed)).collect();
                let mut x = vec![0.0; n];
                for (a, b) in [(0.0, -1.0), (2.0, -0.1)] {
                    fd.solve(Coef { a, s: -b }, &f, &mut x);
                    let mut ax = vec![0.0; n];
                    spec.apply(a, b, &x, &mut ax);
                    let err: Real = ax
                        .iter()
                        .zip(&f)
                        .map(|(p, q)| (p - q).powi(2))
                        .sum::<Real>()
                        .sqrt();
                    let nf: Real = f.iter().map(|v| v * v).sum::<Real>().sqrt();
                    assert!(err < 1e-12 * nf, "{kx:?} {ky:?} a={a}: {err:e}");
                }
            }
        }
    }

    #[test]
    fn hierarchy_semi_coarsens_anisotropic_spacing_and_stops_at_odd_sizes() {
        let spec = OperatorSpec {
            axes: [
                axis(AxisKind::Periodic, 64, 1.0 / 64.0),
                axis(AxisKind::NeumannCell, 64, 1.0 / 64.0),
                axis(AxisKind::DirichletNode, 15, 1.0 / 16.0),
            ],
        };
        let mg = Multigrid::new(spec, MultigridOptions::default()).expect("builds");
        assert_eq!(mg.level_dims(1), [32, 32, 15]);
        assert_eq!(mg.level_dims(2), [16, 16, 15]);
        assert_eq!(mg.level_dims(3), [8, 8, 7]);
        let odd = OperatorSpec {
            axes: [
                axis(AxisKind::NeumannCell, 80, 0.1),
                axis(AxisKind::DirichletNode, 79, 0.1),
                axis(AxisKind::DirichletCell, 80, 0.1),
            ],
        };
        let mg = Multigrid::new(odd, MultigridOptions::default()).expect("builds");
        assert_eq!(mg.level_dims(mg.num_levels() - 1), [5, 4, 5]);
    }
}
