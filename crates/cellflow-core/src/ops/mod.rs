//! Discrete differential operators on the MAC grid.

pub mod axis;
pub mod stencil;
