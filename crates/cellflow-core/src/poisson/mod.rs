//! Elliptic solvers for the projection method: `(a I + b L) x = r`.
//!
//! `L` is the staggered Laplacian described by an [`OperatorSpec`] (a sum of 1D second
//! differences with the closures of [`crate::ops::axis`]). The fluid step needs
//! * Poisson for the pressure increment: `a = 0`, `b = 1`, cell centres, Neumann walls;
//! * Helmholtz for each velocity component: `a = 1`, `b = −Δt/(2 Re)`.
//!
//! Two interchangeable back-ends implement [`EllipticSolver`]:
//! * [`direct::DirectSolver`]: exact diagonalisation by FFT / DCT / DST (and a tridiagonal
//!   line solve along one bounded axis), planned once, no allocation per solve;
//! * [`multigrid::Multigrid`]: geometric multigrid V-cycles, the general fallback.
//!
//! Gauge: when `a = 0` and the operator has a constant null vector
//! ([`OperatorSpec::has_constant_nullspace`]), the mean of the right-hand side is removed
//! and the returned solution has zero mean.

pub mod direct;
pub mod multigrid;

use crate::error::SolveError;
use crate::ops::axis::OperatorSpec;
use crate::real::Real;

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SolveStats {
    /// Iterations (V-cycles for multigrid; 1 for a direct solve).
    pub iterations: usize,
    /// Final relative residual `‖r − A x‖₂ / ‖r‖₂` when it was measured, else 0.
    pub residual: Real,
    /// Geometric-mean residual reduction per iteration (multigrid), else 0.
    pub convergence_factor: Real,
}

/// A solver for `(a I + b L) x = rhs` on a fixed operator layout.
pub trait EllipticSolver: Send {
    /// The operator layout this solver was built for.
    fn spec(&self) -> &OperatorSpec;

    /// Solves `(a I + b L) x = rhs`. `rhs` and `x` hold the unknowns x fastest
    /// (`spec().len()` values each); `x` is overwritten (for iterative solvers its input is
    /// the initial guess). `rhs` is not modified.
    fn solve(
        &mut self,
        a: Real,
        b: Real,
        rhs: &[Real],
        x: &mut [Real],
    ) -> Result<SolveStats, SolveError>;

    /// Whether [`EllipticSolver::solve_in_place`] is supported and cheaper than
    /// [`EllipticSolver::solve`] (direct solvers: it saves two copies of the data).
    fn prefers_in_place(&self) -> bool {
        false
    }

    /// Solves `(a I + b L) x = r` with `x` holding `r` on entry and the solution on exit.
    /// The default reports that the solver does not support it.
    fn solve_in_place(
        &mut self,
        a: Real,
        b: Real,
        x: &mut [Real],
    ) -> Result<SolveStats, SolveError> {
        let _ = (a, b, x);
        Err(SolveError::Size("this solver has no in-place solve".into()))
    }
}
