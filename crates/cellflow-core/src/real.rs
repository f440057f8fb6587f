//! Scalar and vector types used crate-wide.
//!
//! Everything in the core is double precision. [`Vec3`] is `glam::DVec3`, a plain
//! `(x, y, z)` triple of `f64` with the usual vector algebra.

/// The floating-point type of every field and every membrane quantity.
pub type Real = f64;

/// A 3-vector of [`Real`] (positions, velocities, nodal forces).
pub type Vec3 = glam::DVec3;
