//! # cellflow-core
//!
//! The numerical core of cellflow: incompressible Navier–Stokes on a staggered (MAC) grid
//! with fast elliptic solvers, and the mechanics of triangulated cell membranes, after Hao,
//! Xu, Liu & Lin, J. Comput. Phys. (2014), doi:10.1016/j.jcp.2014.09.020.
//!
//! The fluid solved, in dimensionless form:
//!
//! ```text
//! ∂u/∂t + u·∇u + ∇p − (1/Re) ∇²u = λ,      ∇·u = 0
//! ```
//!
//! Module map:
//! * [`grid`]: the grid, its per-axis [`grid::Topology`], staggered [`grid::Location`]s;
//! * [`field`]: [`field::Field`] with a ghost layer, [`field::MacVector`];
//! * [`ops`]: second differences ([`ops::axis`]), divergence, gradient, advection;
//! * [`poisson`]: `(aI + bL)x = r` by direct transforms or multigrid;
//! * [`fluid`]: boundary conditions and the projection time step;
//! * [`levelset`]: narrow-band signed distance to a membrane mesh (BVH, pseudonormal sign);
//! * [`membrane`]: triangle meshes, membrane energies and nodal forces;
//! * [`coupling`]: delta kernels, spreading/interpolation, and the coupled DLM / IB step.
//!
//! The core does no file I/O and prints nothing; writers and the command line live in
//! `cellflow-io` and `cellflow-cli`.

pub mod coupling;
pub mod error;
pub mod field;
pub mod fluid;
pub mod grid;
pub mod levelset;
pub mod membrane;
pub mod ops;
pub mod poisson;
pub mod real;

pub use error::{BuildError, SolveError};
pub use real::{Real, Vec3};
