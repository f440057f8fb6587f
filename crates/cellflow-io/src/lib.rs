//! # cellflow-io
//!
//! Everything that touches files or text formats: case files (TOML, physical units),
//! VTK and CSV writers, checkpoints, mesh readers and writers. Built on [`cellflow_core`], which does no I/O.

pub mod cell_output;
pub mod cells;
pub mod checkpoint;
pub mod config;
pub mod health;
pub mod mesh_format;
pub mod packing;
pub mod run_output;
pub mod solver;
pub mod units;
pub mod vtk;
