//! The fluid: boundary conditions and the projection time step.

pub mod bc;
pub mod stepper;
pub mod tiles;
pub mod viscosity;

pub use bc::FluidBoundaries;
pub use stepper::{
    AdvectionScheme, FluidParams, FluidSolver, FluidState, PressureUpdate, SolverKind, StepStats,
    ViscousScheme,
};
