//! Fluid boundary conditions and the projection time step (to be written).
