//! Error types of the numerical core.
//!
//! Builders return [`BuildError`] when a set-up is impossible; solvers return
//! [`SolveError`] when a solve or a time step cannot be completed. Neither ever carries
//! file names: the I/O layer adds the file and key context.

use thiserror::Error;

/// A set-up that cannot be built (grid, boundary conditions, solver, membrane).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum BuildError {
    /// A parameter is out of its admissible range. `what` names the parameter.
    #[error("{what}: {why}")]
    Invalid {
        /// The parameter or object, e.g. `grid.n[1]`.
        what: String,
        /// Why it is rejected.
        why: String,
    },
}

impl BuildError {
    /// Convenience constructor.
    pub fn invalid(what: impl Into<String>, why: impl Into<String>) -> Self {
        BuildError::Invalid {
            what: what.into(),
            why: why.into(),
        }
    }
}

/// A failure during a solve or a time step.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SolveError {
    /// An iterative solver did not reach its tolerance.
    #[error("{solver} did not converge: relative residual {residual:.3e} after {iterations} iterations (tolerance {tolerance:.1e})")]
    NotConverged {
        /// Which solver.
        solver: &'static str,
        /// Iterations performed.
        iterations: usize,
        /// Final relative residual.
        residual: f64,
        /// Requested tolerance.
        tolerance: f64,
    },
    /// A non-finite or exploding value was found.
    #[error("non-finite or unbounded {quantity} at {location}: {value}")]
    NonFinite {
        /// The quantity, e.g. `velocity x`.
        quantity: String,
        /// Where: grid index and physical position, or vertex index.
        location: String,
        /// The offending value.
        value: f64,
    },
    /// Inputs of mismatched size were passed.
    #[error("size mismatch: {0}")]
    Size(String),
}
