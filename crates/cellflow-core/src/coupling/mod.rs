//! Coupling immersed cells to the fluid (SPEC §3).
//!
//! * [`kernel`]: regularised delta kernels (the paper's cosine 4h kernel, Peskin's 4-point,
//!   the 3-point kernel) with their moment properties;
//! * [`transfer`]: interpolation `I` and spreading `S` on the MAC grid, an adjoint pair,
//!   parallel without data races;
//! * [`newton`]: Jacobian-free Newton–Krylov (flexible GMRES, Eisenstat–Walker forcing,
//!   backtracking) for the implicit solid step;
//! * [`precond`]: the membrane-stiffness preconditioner of the solid step;
//! * [`cell`]: the [`cell::CellMechanics`] interface (forces in solver units) and the
//!   adapter of a physical [`crate::membrane::model::MembraneModel`];
//! * [`forcing`]: the active-forcing hook (extra membrane and fluid point forces per step)
//!   and the force- and torque-free bacterial propulsion model;
//! * [`rigid`]: rigid cells (body model, pose, inertia) for the rigid-body constraint;
//! * [`gmres`]: restarted flexible GMRES for linear systems given by their action;
//! * [`contact`]: short-range cell–cell and cell–wall repulsion through cell lists;
//! * [`membrane_viscosity`]: the membrane's viscous force in the IB step (implicit with a
//!   local mobility, lagged one step);
//! * [`stepper`]: the coupled step — DLM-IE (default), the paper's literal scheme, explicit IB.
//! * [`stability`]: the measured time-step bound of a set-up (tangent-map power iteration).

pub mod cell;
pub mod contact;
pub mod forcing;
pub mod gmres;
pub mod health;
pub mod indicator;
pub mod kernel;
pub mod membrane_viscosity;
pub mod newton;
pub mod precond;
pub mod rigid;
pub mod stability;
pub mod stepper;
pub mod transfer;

pub use cell::{CellMechanics, ScaledMembrane};
pub use contact::{Contact, ContactParams, ContactStats};
pub use forcing::{ActiveForcing, BodyFrame, Propulsion, PropulsionParams};
pub use kernel::Kernel;
pub use newton::{NewtonKrylov, NewtonOptions, NewtonStats};
pub use rigid::{Pose, RigidBody, RigidMotion};
pub use stepper::{
    CellState, CoupledSolver, CoupledState, CoupledStepStats, CouplingError, CouplingParams,
    CouplingScheme, FluidResponse, MembraneStep, RigidCorrection,
};
pub use transfer::{PlacementError, Stencils, Transfer};
