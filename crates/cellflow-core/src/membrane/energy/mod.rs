//! Membrane energy terms and their exact nodal forces.
//!
//! Every term implements [`EnergyTerm`]: `energy(x)` in pN·µm for positions `x` in µm, and
//! `add_forces(x, f)` which **adds** the nodal forces `fᵢ = −∂E/∂xᵢ` (pN) — forces, not
//! force densities — computed analytically (checked against central finite differences of
//! `energy` in `tests/membrane_forces.rs`). The force loops allocate nothing: they run over
//! precomputed edge/triangle lists, with per-term scratch buffers held behind a mutex.
//! [`crate::membrane::MembraneModel`] evaluates all of them together in the fused kernel
//! [`crate::membrane::forces`] (same energies and gradients, five passes, optionally
//! rayon-parallel); the Jülicher term always runs on that kernel.
//!
//! Terms (SPEC §2):
//! * [`wlc_pow::WlcPowSprings`]: in-plane shear elasticity, eq. 2.2–2.3;
//! * [`area::AreaConstraint`]: local + global area, eq. 2.5;
//! * [`volume::VolumeConstraint`]: volume, eq. 2.6;
//! * [`bending`]: the [`BendingModel`] interface and the discrete Helfrich energy of
//!   Jülicher ([`bending::JulicherBending`]), eq. 2.4.

pub mod area;
pub mod bending;
pub mod volume;
pub mod wlc_pow;

use crate::real::{Real, Vec3};

pub use bending::{BendingModel, JulicherBending};

/// One energy term of the membrane model.
pub trait EnergyTerm: Send + Sync {
    /// Short name (`"wlc-pow"`, `"area"`, …).
    fn name(&self) -> &'static str;
    /// The energy at positions `x` (pN·µm). `+∞` where the state is inadmissible (a spring
    /// at or beyond its maximum extension).
    fn energy(&self, x: &[Vec3]) -> Real;
    /// Adds the nodal forces `−∂E/∂xᵢ` (pN) to `f`.
    fn add_forces(&self, x: &[Vec3], f: &mut [Vec3]);
    /// Adds the forces and returns the energy, sharing the work where possible.
    fn add_forces_and_energy(&self, x: &[Vec3], f: &mut [Vec3]) -> Real {
        self.add_forces(x, f);
        self.energy(x)
    }
}
