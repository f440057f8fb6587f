//! Helfrich bending: the [`BendingModel`] interface and Jülicher's discrete energy.
//!
//! Continuum energy (SPEC §2 eq. 2.4, the Gaussian term is constant for a closed genus-0
//! surface and dropped):
//!
//! ```text
//! E = 2 k_c ∮ (H − H₀)² dA,       H = (κ₁ + κ₂)/2 > 0 on a sphere (outward normal)
//! ```
//!
//! whose first variation is the force density (eq. 2.7)
//! `f = 2k_c [Δ_Σ H + 2(H − H₀)(H² − K + H H₀)] n` (0 on a sphere with `H₀ = 0`).
//!
//! **Discretisation (Jülicher 1996; as in Mirheo's "Juelicher" bending and Bian et al. 2020):**
//! with `θ_e` the signed dihedral angle of edge `e` (positive where convex, see
//! [`crate::membrane::geometry::dihedral_angle`]), `l_e` its length and `Aᵢ = ⅓ Σ_{t∋i} S_t`
//! the barycentric vertex area,
//!
//! ```text
//! Mᵢ = ¼ Σ_{e∋i} l_e θ_e,    Hᵢ = Mᵢ / Aᵢ,    E = 2k_c Σᵢ (Mᵢ − H₀ Aᵢ)² / Aᵢ
//! ```
//!
//! On a sphere of radius R, `Hᵢ → 1/R` and `E → 8πk_c` under refinement. Exact gradient,
//! with `εᵢ = Hᵢ − H₀`:
//!
//! ```text
//! ∂E = Σ_e k_c (ε_a + ε_b) ∂(l_e θ_e)  −  Σ_t (2k_c/3)(c_a + c_b + c_c) ∂S_t,   cᵢ = εᵢ² + 2H₀εᵢ
//! ∂(lθ) = θ ∂l + l ∂θ;  ∂l/∂a = −ê, ∂l/∂b = ê;
//! ∂θ/∂c = −l n₁/|n₁|²,  ∂θ/∂d = −l n₂/|n₂|²,
//! ∂θ/∂a = −(1 − t_c) ∂θ/∂c − (1 − t_d) ∂θ/∂d,   ∂θ/∂b = −t_c ∂θ/∂c − t_d ∂θ/∂d,
//! t_c = (c − a)·(b − a)/l², t_d = (d − a)·(b − a)/l²
//! ```
//!
//! for the edge `[a, b, c, d]` (triangles `(a,b,c)`, `(b,a,d)`, normals `n₁ = (b−a)×(c−a)`,
//! `n₂ = (a−b)×(d−b)`), and `∂S_t` as in [`super::area`]. Nodal forces `F = −∂E`, added.
//! Evaluated by the fused kernel [`crate::membrane::forces`] (its layout, with the edge
//! gradient multiplied out): triangle normals and `Aᵢ`; `l_e`, `θ_e` (one `atan2` per edge)
//! and `Mᵢ`; `εᵢ`; then the edge and triangle gradients reusing them — serial, or
//! rayon-parallel with bitwise-identical results.
//! Units: `k_c` in pN·µm (2.4e-19 J = 0.24 pN·µm ≈ 58.7 k_BT at 296 K), `H₀` in 1/µm,
//! forces pN.
//!
//! The paper's level-set/ENO bending force (SPEC §2) is a force-only model; it plugs into the
//! same [`BendingModel`] interface, returning `None` from `energy`.

use std::fmt::Debug;
use std::sync::Arc;

use super::EnergyTerm;
use crate::membrane::forces::{BendingData, ForceKernel, Terms, Topology};
use crate::membrane::mesh::TriMesh;
use crate::real::{Real, Vec3};

/// A bending force model. Energy-based models return their energy; force-only models (the
/// level-set/ENO Helfrich force) return `None`.
pub trait BendingModel: Send + Sync + Debug {
    /// Short name.
    fn name(&self) -> &'static str;
    /// The bending energy (pN·µm), if the model has one.
    fn energy(&self, x: &[Vec3]) -> Option<Real>;
    /// Adds the nodal bending forces (pN) to `f`.
    fn add_forces(&self, x: &[Vec3], f: &mut [Vec3]);
    /// Adds the forces and returns the energy, sharing the work where possible.
    fn add_forces_and_energy(&self, x: &[Vec3], f: &mut [Vec3]) -> Option<Real> {
        self.add_forces(x, f);
        self.energy(x)
    }
}

/// Jülicher's discrete Helfrich energy.
#[derive(Debug)]
pub struct JulicherBending {
    kernel: ForceKernel,
    modulus: Real,
    spontaneous_curvature: Real,
    reference: Option<Vec<Real>>,
}

impl JulicherBending {
    /// Bending with modulus `k_c` (pN·µm) and spontaneous curvature `H₀` (1/µm) on `mesh`'s
    /// topology.
    pub fn new(mesh: &TriMesh, modulus: Real, spontaneous_curvature: Real) -> JulicherBending {
        Self::with_topology(
            Arc::new(Topology::new(mesh)),
            modulus,
            spontaneous_curvature,
        )
    }

    /// The same on a topology shared with the model's fused kernel.
    pub(crate) fn with_topology(
        topology: Arc<Topology>,
        modulus: Real,
        spontaneous_curvature: Real,
    ) -> JulicherBending {
        JulicherBending {
            kernel: ForceKernel::new(topology),
            modulus,
            spontaneous_curvature,
            reference: None,
        }
    }

    /// Shape memory: each vertex bends about `H₀ + Hᵢ(x_ref)`, its discrete mean curvature
    /// in the reference positions `x_ref`, so that the reference shape is bending-stress-free
    /// (`E = Σ 2k_c (Hᵢ − H₀ − Hᵢ^ref)² Aᵢ`; for a stiff non-spherical cell such as a
    /// platelet, whose shape a plain Helfrich energy would round off).
    pub fn with_reference_shape(mut self, x_ref: &[Vec3]) -> JulicherBending {
        let (h, _) = self.kernel.curvatures(
            x_ref,
            BendingData {
                modulus: self.modulus,
                spontaneous_curvature: 0.0,
                reference: None,
            },
        );
        self.reference = Some(h);
        self
    }

    /// The per-vertex reference curvatures of [`Self::with_reference_shape`], if set.
    pub fn reference_curvatures(&self) -> Option<&[Real]> {
        self.reference.as_deref()
    }

    /// The bending modulus `k_c` (pN·µm).
    pub fn modulus(&self) -> Real {
        self.modulus
    }

    /// The spontaneous curvature `H₀` (1/µm).
    pub fn spontaneous_curvature(&self) -> Real {
        self.spontaneous_curvature
    }

    /// The data the fused kernel reads.
    pub(crate) fn kernel_data(&self) -> BendingData<'_> {
        BendingData {
            modulus: self.modulus,
            spontaneous_curvature: self.spontaneous_curvature,
            reference: self.reference.as_deref(),
        }
    }

    /// Discrete mean curvature `Hᵢ = Mᵢ/Aᵢ` and barycentric area `Aᵢ` of every vertex.
    pub fn mean_curvatures(&self, x: &[Vec3]) -> (Vec<Real>, Vec<Real>) {
        self.kernel.curvatures(x, self.kernel_data())
    }

    fn terms(&self) -> Terms<'_> {
        Terms {
            bending: Some(self.kernel_data()),
            ..Terms::default()
        }
    }

    fn energy_value(&self, x: &[Vec3]) -> Real {
        self.kernel.evaluate(&self.terms(), x, None, true).bending
    }

    /// Adds the forces (and returns the energy if `energy`).
    fn forces(&self, x: &[Vec3], f: &mut [Vec3], energy: bool) -> Real {
        self.kernel
            .evaluate(&self.terms(), x, Some(f), energy)
            .bending
    }
}

impl BendingModel for JulicherBending {
    fn name(&self) -> &'static str {
        "julicher"
    }
    fn energy(&self, x: &[Vec3]) -> Option<Real> {
        Some(self.energy_value(x))
    }
    fn add_forces(&self, x: &[Vec3], f: &mut [Vec3]) {
        self.forces(x, f, false);
    }
    fn add_forces_and_energy(&self, x: &[Vec3], f: &mut [Vec3]) -> Option<Real> {
        Some(self.forces(x, f, true))
    }
}

impl EnergyTerm for JulicherBending {
    fn name(&self) -> &'static str {
        "bending"
    }
    fn energy(&self, x: &[Vec3]) -> Real {
        self.energy_value(x)
    }
    fn add_forces(&self, x: &[Vec3], f: &mut [Vec3]) {
        self.forces(x, f, false);
    }
    fn add_forces_and_energy(&self, x: &[Vec3], f: &mut [Vec3]) -> Real {
        self.forces(x, f, true)
    }
}
