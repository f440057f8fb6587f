//! The stress-free reference state: rest lengths, rest areas, total area and volume.
//!
//! Mirheo/Fedosov "stress-free" model: every spring's rest length `l₀,ⱼ` is its length in a
//! reference mesh, every triangle's rest area `S₀,ⱼ` its area there, and the global targets
//! `S₀`, `V₀` the reference mesh's total area and enclosed volume (SPEC §2, eqs. 2.2–2.6).
//! The reference positions may differ from the initial positions (e.g. a spherical reference
//! for a biconcave cell) as long as the topology is the same. Lengths in µm.

use super::geometry;
use super::mesh::{MeshError, TriMesh};
use crate::real::{Real, Vec3};

/// Rest lengths, areas and volume of a reference configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceState {
    /// Rest length of every edge, in [`TriMesh::edges`] order (µm).
    pub rest_lengths: Vec<Real>,
    /// Rest area of every triangle, in [`TriMesh::triangles`] order (µm²).
    pub rest_areas: Vec<Real>,
    /// Total rest area `S₀` (µm²).
    pub area: Real,
    /// Rest volume `V₀` (µm³).
    pub volume: Real,
}

impl ReferenceState {
    /// The reference state of the mesh at its own positions.
    pub fn from_mesh(mesh: &TriMesh) -> ReferenceState {
        Self::compute(mesh, mesh.vertices())
    }

    /// The reference state of `mesh`'s topology at other positions (validated: finite,
    /// no degenerate triangle, outward orientation).
    pub fn from_positions(mesh: &TriMesh, positions: &[Vec3]) -> Result<ReferenceState, MeshError> {
        let checked = mesh.with_positions(positions.to_vec())?;
        Ok(Self::compute(&checked, checked.vertices()))
    }

    fn compute(mesh: &TriMesh, x: &[Vec3]) -> ReferenceState {
        ReferenceState {
            rest_lengths: geometry::edge_lengths(mesh, x),
            rest_areas: geometry::triangle_areas(mesh, x),
            area: geometry::area(mesh, x),
            volume: geometry::volume(mesh, x),
        }
    }

    /// The lattice-equivalent mean spring length from the area per triangle,
    /// `S₀/Nt = (√3/4) l₀²` (Fedosov 2010), µm.
    pub fn lattice_rest_length(&self) -> Real {
        (4.0 * self.area / (3.0_f64.sqrt() * self.rest_areas.len() as Real)).sqrt()
    }

    /// Mean rest edge length, µm.
    pub fn mean_rest_length(&self) -> Real {
        self.rest_lengths.iter().sum::<Real>() / self.rest_lengths.len() as Real
    }
}
