//! [`MembraneModel`]: the hybrid cell model's energy `V = V_springs + H_bend + V_area +
//! V_volume` (SPEC §2 eq. 2.1) composed of switchable terms, built from physical parameters.
//!
//! Construction: the reference state gives rest lengths/areas/volume; the representative
//! spring length `l₀ = √(4 S₀/(√3 Nt))` and the physical `µ₀, T, x₀, m` give `p, l_max, k_p`
//! by the Fedosov relations ([`super::params`]); every spring gets its own `l₀,j`,
//! `l_max,j = l₀,j/x₀` and `k_p,j` (zero force at `l₀,j`). The nodal force is the sum of the
//! terms' exact negative gradients (pN; positions µm, energies pN·µm).
//!
//! Evaluation: all built-in terms (springs, area, volume and the built-in Jülicher bending)
//! run together in the fused kernel [`super::forces`] — one pass over the triangles, one over
//! the edges, one over the vertices, then one over the edges and one over the triangles for
//! the forces — serial, or rayon-parallel from
//! [`MembraneModel::parallel_min_vertices`] vertices on (bitwise-identical results either
//! way). A replaced bending model ([`MembraneModel::with_bending_model`]) is evaluated after
//! it on its own.

use super::energy::area::AreaConstraint;
use super::energy::bending::{BendingModel, JulicherBending};
use super::energy::volume::VolumeConstraint;
use super::energy::wlc_pow::WlcPowSprings;
use std::sync::Arc;

use super::energy::EnergyTerm;
use super::forces::{BendingData, ForceKernel, Terms, Topology};
use super::mesh::TriMesh;
use super::params::{MembraneParameters, ParameterError, SpringParameters};
use super::reference::ReferenceState;
use crate::real::{Real, Vec3};

/// One term of the model, to evaluate terms separately.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Term {
    /// WLC–POW springs.
    Springs,
    /// Local + global area.
    Area,
    /// Volume.
    Volume,
    /// Bending.
    Bending,
}

impl Term {
    /// All terms.
    pub const ALL: [Term; 4] = [Term::Springs, Term::Area, Term::Volume, Term::Bending];
    /// Name.
    pub fn name(self) -> &'static str {
        match self {
            Term::Springs => "wlc-pow",
            Term::Area => "area",
            Term::Volume => "volume",
            Term::Bending => "bending",
        }
    }
}

/// Energies of the separate terms (pN·µm); `None` for terms switched off (or a force-only
/// bending model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyBreakdown {
    /// Springs.
    pub springs: Option<Real>,
    /// Area.
    pub area: Option<Real>,
    /// Volume.
    pub volume: Option<Real>,
    /// Bending.
    pub bending: Option<Real>,
}

impl EnergyBreakdown {
    /// Sum of the available terms.
    pub fn total(&self) -> Real {
        [self.springs, self.area, self.volume, self.bending]
            .iter()
            .flatten()
            .sum()
    }
}

/// The membrane model: switchable energy terms over one mesh topology.
#[derive(Debug)]
pub struct MembraneModel {
    springs: Option<WlcPowSprings>,
    area: Option<AreaConstraint>,
    volume: Option<VolumeConstraint>,
    bending: Option<Box<dyn BendingModel>>,
    /// The built-in Jülicher bending, evaluated in the fused kernel (`None` when the bending
    /// is off or replaced).
    fused_bending: Option<FusedBending>,
    kernel: ForceKernel,
    parameters: MembraneParameters,
    spring_parameters: SpringParameters,
    reference: ReferenceState,
    vertex_count: usize,
}

/// The built-in Jülicher bending as the fused kernel evaluates it.
#[derive(Debug, Clone)]
struct FusedBending {
    modulus: Real,
    spontaneous_curvature: Real,
    reference: Option<Vec<Real>>,
}

impl MembraneModel {
    /// The model with the mesh's own positions as stress-free reference.
    pub fn from_mesh(
        mesh: &TriMesh,
        parameters: &MembraneParameters,
    ) -> Result<MembraneModel, ParameterError> {
        Self::new(mesh, ReferenceState::from_mesh(mesh), parameters)
    }

    /// The model with an explicit reference state (of the same topology).
    pub fn new(
        mesh: &TriMesh,
        reference: ReferenceState,
        parameters: &MembraneParameters,
    ) -> Result<MembraneModel, ParameterError> {
        parameters.validate()?;
        if reference.rest_lengths.len() != mesh.edge_count()
            || reference.rest_areas.len() != mesh.triangle_count()
        {
            return Err(ParameterError::invalid(
                "reference",
                "the reference state does not match the mesh topology",
            ));
        }
        let l0 = reference.lattice_rest_length();
        let spring_parameters = SpringParameters::from_shear_modulus(
            parameters.temperature,
            parameters.shear_modulus,
            l0,
            parameters.x0,
            parameters.pow_exponent,
        )?;
        let t = parameters.terms;
        let springs = if t.springs {
            Some(WlcPowSprings::new(
                mesh.edges(),
                &reference.rest_lengths,
                &spring_parameters,
            )?)
        } else {
            None
        };
        let area = if t.area {
            Some(AreaConstraint::new(
                mesh.triangles(),
                &reference.rest_areas,
                parameters.local_area_modulus,
                parameters.global_area_modulus,
                reference.area,
            ))
        } else {
            None
        };
        let volume = if t.volume {
            Some(VolumeConstraint::new(
                mesh.triangles(),
                parameters.volume_modulus,
                reference.volume,
            ))
        } else {
            None
        };
        let topology = Arc::new(Topology::new(mesh));
        let (bending, fused_bending): (Option<Box<dyn BendingModel>>, _) = if t.bending {
            let mut b = JulicherBending::with_topology(
                topology.clone(),
                parameters.bending_modulus,
                parameters.spontaneous_curvature,
            );
            if parameters.reference_curvature {
                b = b.with_reference_shape(mesh.vertices());
            }
            let data = FusedBending {
                modulus: parameters.bending_modulus,
                spontaneous_curvature: parameters.spontaneous_curvature,
                reference: b.reference_curvatures().map(|r| r.to_vec()),
            };
            (Some(Box::new(b)), Some(data))
        } else {
            (None, None)
        };
        Ok(MembraneModel {
            springs,
            area,
            volume,
            bending,
            fused_bending,
            kernel: ForceKernel::new(topology),
            parameters: parameters.clone(),
            spring_parameters,
            reference,
            vertex_count: mesh.vertex_count(),
        })
    }

    /// Replaces the bending model (e.g. by the level-set/ENO force); `None` switches it off.
    pub fn with_bending_model(mut self, bending: Option<Box<dyn BendingModel>>) -> Self {
        self.bending = bending;
        self.fused_bending = None;
        self
    }

    /// Sets the vertex count from which the force evaluation runs rayon-parallel (on the
    /// current pool, when it has ≥ 2 threads; default
    /// [`super::forces::DEFAULT_PARALLEL_MIN_VERTICES`]). The results do not depend on it:
    /// serial and parallel evaluations agree to the last bit. `usize::MAX` keeps it serial.
    pub fn with_parallel_min_vertices(mut self, n: usize) -> Self {
        self.kernel.set_parallel_min_vertices(n);
        self
    }

    /// The vertex count from which the force evaluation runs in parallel.
    pub fn parallel_min_vertices(&self) -> usize {
        self.kernel.parallel_min_vertices()
    }

    /// Allows (default) or forbids the AVX2 instance of the fused kernel, taken on CPUs
    /// that have AVX2. Results do not depend on it (same operations in the same order, no
    /// fused multiply–add): the switch exists for the test of that claim and for timing.
    pub fn with_wide_vectors(mut self, on: bool) -> Self {
        self.kernel.set_wide_vectors(on);
        self
    }

    /// True if force evaluations take the AVX2 instance of the kernel on this CPU.
    pub fn uses_wide_vectors(&self) -> bool {
        self.kernel.uses_wide_vectors()
    }

    /// The fused kernel's terms: all built-in ones that are on, or only `only`.
    fn kernel_terms(&self, only: Option<Term>) -> Terms<'_> {
        let on = |t: Term| only.is_none_or(|o| o == t);
        Terms {
            springs: self
                .springs
                .as_ref()
                .filter(|_| on(Term::Springs))
                .map(|s| s.kernel_data()),
            area: self
                .area
                .as_ref()
                .filter(|_| on(Term::Area))
                .map(|a| a.kernel_data()),
            volume: self
                .volume
                .as_ref()
                .filter(|_| on(Term::Volume))
                .map(|v| v.kernel_data()),
            bending: self
                .fused_bending
                .as_ref()
                .filter(|_| on(Term::Bending))
                .map(|f| BendingData {
                    modulus: f.modulus,
                    spontaneous_curvature: f.spontaneous_curvature,
                    reference: f.reference.as_deref(),
                }),
        }
    }

    /// The bending model evaluated outside the kernel (a replaced one).
    fn separate_bending(&self) -> Option<&dyn BendingModel> {
        if self.fused_bending.is_some() {
            None
        } else {
            self.bending.as_deref()
        }
    }

    /// The spring network, if switched on (spring `j` lies on edge `j` of the mesh).
    pub fn springs(&self) -> Option<&WlcPowSprings> {
        self.springs.as_ref()
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }
    /// The physical parameters.
    pub fn parameters(&self) -> &MembraneParameters {
        &self.parameters
    }
    /// The derived spring parameters.
    pub fn spring_parameters(&self) -> &SpringParameters {
        &self.spring_parameters
    }
    /// The reference state.
    pub fn reference(&self) -> &ReferenceState {
        &self.reference
    }

    /// Total energy (pN·µm; the bending term counts only if it has an energy).
    pub fn energy(&self, x: &[Vec3]) -> Real {
        self.energy_breakdown(x).total()
    }

    /// Energy of every term.
    pub fn energy_breakdown(&self, x: &[Vec3]) -> EnergyBreakdown {
        let terms = self.kernel_terms(None);
        let e = self.kernel.evaluate(&terms, x, None, true);
        EnergyBreakdown {
            springs: terms.springs.map(|_| e.springs),
            area: terms.area.map(|_| e.area),
            volume: terms.volume.map(|_| e.volume),
            bending: match terms.bending {
                Some(_) => Some(e.bending),
                None => self.bending.as_ref().and_then(|t| t.energy(x)),
            },
        }
    }

    /// Energy of one term (`None` if off).
    pub fn term_energy(&self, term: Term, x: &[Vec3]) -> Option<Real> {
        match term {
            Term::Springs => self.springs.as_ref().map(|t| t.energy(x)),
            Term::Area => self.area.as_ref().map(|t| t.energy(x)),
            Term::Volume => self.volume.as_ref().map(|t| t.energy(x)),
            Term::Bending => self.bending.as_ref().and_then(|t| t.energy(x)),
        }
    }

    /// Adds one term's nodal forces to `f`; returns whether the term is on.
    ///
    /// # Panics
    /// If `x` or `f` is shorter than the number of vertices.
    pub fn add_term_forces(&self, term: Term, x: &[Vec3], f: &mut [Vec3]) -> bool {
        // One term alone: the term's own single-pass loop (faster than the five-pass kernel
        // for springs, area or volume alone); the built-in bending runs on the kernel.
        match term {
            Term::Springs => self.springs.as_ref().map(|t| t.add_forces(x, f)).is_some(),
            Term::Area => self.area.as_ref().map(|t| t.add_forces(x, f)).is_some(),
            Term::Volume => self.volume.as_ref().map(|t| t.add_forces(x, f)).is_some(),
            Term::Bending => match self.separate_bending() {
                Some(b) => {
                    b.add_forces(x, f);
                    true
                }
                None => {
                    let terms = self.kernel_terms(Some(Term::Bending));
                    let on = terms.bending.is_some();
                    if on {
                        self.kernel.evaluate(&terms, x, Some(f), false);
                    }
                    on
                }
            },
        }
    }

    /// Adds all nodal forces (pN) to `f`.
    ///
    /// # Panics
    /// If `x` or `f` is shorter than the number of vertices.
    pub fn add_forces(&self, x: &[Vec3], f: &mut [Vec3]) {
        self.kernel
            .evaluate(&self.kernel_terms(None), x, Some(&mut *f), false);
        if let Some(b) = self.separate_bending() {
            b.add_forces(x, f);
        }
    }

    /// Adds all nodal forces (pN) to `f` and returns the total energy (pN·µm), sharing the
    /// work of the two (the minimiser's evaluation).
    ///
    /// # Panics
    /// If `x` or `f` is shorter than the number of vertices.
    pub fn add_forces_and_energy(&self, x: &[Vec3], f: &mut [Vec3]) -> Real {
        let terms = self.kernel_terms(None);
        let e = self.kernel.evaluate(&terms, x, Some(&mut *f), true);
        let b = match self.separate_bending() {
            Some(b) => b.add_forces_and_energy(x, f),
            None => terms.bending.map(|_| e.bending),
        };
        EnergyBreakdown {
            springs: terms.springs.map(|_| e.springs),
            area: terms.area.map(|_| e.area),
            volume: terms.volume.map(|_| e.volume),
            bending: b,
        }
        .total()
    }

    /// Overwrites `f` with all nodal forces (pN).
    pub fn forces(&self, x: &[Vec3], f: &mut [Vec3]) {
        f.iter_mut().for_each(|v| *v = Vec3::ZERO);
        self.add_forces(x, f);
    }

    /// A printable summary of the physical and derived parameters.
    pub fn summary(&self) -> ModelSummary {
        ModelSummary {
            vertices: self.vertex_count,
            parameters: self.parameters.clone(),
            springs: self.spring_parameters.clone(),
            reference_area: self.reference.area,
            reference_volume: self.reference.volume,
            mean_rest_length: self.reference.mean_rest_length(),
            bending_model: self.bending.as_ref().map(|b| b.name()),
        }
    }
}

/// Physical and derived parameters of a [`MembraneModel`], for printing.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSummary {
    /// N.
    pub vertices: usize,
    /// Physical parameters.
    pub parameters: MembraneParameters,
    /// Derived spring parameters.
    pub springs: SpringParameters,
    /// S₀ (µm²).
    pub reference_area: Real,
    /// V₀ (µm³).
    pub reference_volume: Real,
    /// Mean rest edge length (µm).
    pub mean_rest_length: Real,
    /// Name of the bending model, if any.
    pub bending_model: Option<&'static str>,
}

impl std::fmt::Display for ModelSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = &self.parameters;
        writeln!(
            f,
            "membrane: N = {}, S0 = {:.4} µm², V0 = {:.4} µm³, mean edge {:.5} µm",
            self.vertices, self.reference_area, self.reference_volume, self.mean_rest_length
        )?;
        writeln!(
            f,
            "physical: T = {} K, mu0 = {} µN/m, kc = {:.4e} J ({:.2} kBT), H0 = {} 1/µm, kt = {:.4} µN/m, ks = {:.4} µN/m, kv = {:.4e} N/m², terms {:?}",
            p.temperature,
            p.shear_modulus,
            p.bending_modulus * 1e-18,
            p.bending_modulus / p.thermal_energy(),
            p.spontaneous_curvature,
            p.local_area_modulus,
            p.global_area_modulus,
            p.volume_modulus,
            p.terms
        )?;
        writeln!(f, "bending model: {}", self.bending_model.unwrap_or("off"))?;
        write!(f, "{}", self.springs)
    }
}
