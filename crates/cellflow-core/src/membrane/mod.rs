//! Triangulated cell membranes: meshes, the hybrid model's energies and nodal forces.
//!
//! The membrane of SPEC §2 (Hao, Xu, Liu & Lin 2014, eq. 2.1):
//!
//! ```text
//! V = V_in-plane (WLC–POW springs) + H_bend (Helfrich) + V_area (local + global) + V_volume
//! ```
//!
//! Nodal forces are the exact negative gradients `Fᵢ = −∂V/∂xᵢ` (eq. 2.8): forces, not
//! force densities, and every `add_forces` **adds** to the output array.
//!
//! **Units inside the membrane code:** lengths in µm, forces in pN, energies in pN·µm
//! (= 1e-18 J), moduli in pN/µm (= µN/m = mN/m·1e-3), bending modulus in pN·µm, volume
//! modulus in pN/µm², temperature in K (`k_B = 1.380649e-5 pN·µm/K`).
//!
//! Module map:
//! * [`mesh`]: [`TriMesh`], a validated closed genus-0 mesh and its topology;
//! * [`geometry`]: areas, normals, volume, vertex areas, dihedral angles;
//! * [`generate`]: sphere, ellipsoid, oblate spheroid and Evans–Fung RBC at any vertex
//!   count, and the [`generate::MeshQuality`] report;
//! * [`mod@reference`]: the stress-free reference state (rest lengths, areas, volume);
//! * [`energy`]: the energy terms ([`energy::EnergyTerm`]) and the bending interface
//!   ([`energy::BendingModel`]);
//! * [`params`]: physical parameters → spring parameters (Fedosov relations);
//! * [`model`]: [`MembraneModel`], the switchable composition of the terms;
//! * [`forces`]: the fused (serial or rayon-parallel, bitwise-identical) kernel that
//!   evaluates all terms' forces and energies in five passes over precomputed topology;
//! * [`viscosity`]: the membrane's surface viscosity (Boussinesq–Scriven), its dissipation
//!   and nodal forces;
//! * [`equilibrium`]: static equilibrium under external loads (L-BFGS) and the damped
//!   dynamics it replaces.

pub mod energy;
pub mod equilibrium;
pub mod forces;
pub mod generate;
pub mod geometry;
pub mod mesh;
pub mod model;
pub mod params;
pub mod reference;
pub mod viscosity;

pub use generate::{EvansFung, GenerateError, MeshQuality};
pub use mesh::{MeshError, TriMesh};
pub use model::{MembraneModel, Term};
pub use params::{MembraneParameters, ParameterError, SpringParameters};
pub use reference::ReferenceState;
