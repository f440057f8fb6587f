//! Volume constraint, SPEC §2 eq. 2.6.
//!
//! ```text
//! E = k_v (V − V₀)² / (2 V₀),      V = (1/6) Σ_t a·(b × c)   (divergence theorem)
//! ∂V/∂a = (b × c)/6  for each triangle (a, b, c) containing a (cyclically)
//! F_a = −k_v (V − V₀)/V₀ · Σ_{t∋a} ∂V_t/∂a
//! ```
//!
//! `F = −∂E/∂x` exactly: a volume below `V₀` pushes every vertex outward. Units: `k_v` in
//! pN/µm² (= N/m²), volumes µm³, energy pN·µm. Paper value `k_v = 6000 k_B T/l₀³`. `V` is
//! summed in the fixed blocked order of [`crate::membrane::forces::blocked_sum`] (the fused
//! kernel's order, so both give the same `V` to the last bit).

use super::EnergyTerm;
use crate::membrane::forces::{blocked_sum, VolumeData};
use crate::real::{Real, Vec3};

/// `k_v (V − V₀)²/(2V₀)` over a fixed triangle list.
#[derive(Debug, Clone)]
pub struct VolumeConstraint {
    triangles: Vec<[u32; 3]>,
    modulus: Real,
    target: Real,
}

impl VolumeConstraint {
    /// Constraint with modulus `k_v` (pN/µm²) and target volume `V₀` (µm³, > 0).
    pub fn new(triangles: &[[u32; 3]], modulus: Real, target: Real) -> VolumeConstraint {
        VolumeConstraint {
            triangles: triangles.to_vec(),
            modulus,
            target,
        }
    }

    /// Enclosed volume at `x` (summed in the fixed blocked order of
    /// [`crate::membrane::forces::blocked_sum`]).
    pub fn volume(&self, x: &[Vec3]) -> Real {
        blocked_sum(
            self.triangles
                .iter()
                .map(|&[a, b, c]| x[a as usize].dot(x[b as usize].cross(x[c as usize]))),
        ) / 6.0
    }

    /// The data the fused kernel reads.
    pub(crate) fn kernel_data(&self) -> VolumeData {
        VolumeData {
            modulus: self.modulus,
            target: self.target,
        }
    }
}

impl EnergyTerm for VolumeConstraint {
    fn name(&self) -> &'static str {
        "volume"
    }

    fn energy(&self, x: &[Vec3]) -> Real {
        let dv = self.volume(x) - self.target;
        self.modulus * dv * dv / (2.0 * self.target)
    }

    fn add_forces(&self, x: &[Vec3], f: &mut [Vec3]) {
        self.add_forces_and_energy(x, f);
    }

    fn add_forces_and_energy(&self, x: &[Vec3], f: &mut [Vec3]) -> Real {
        let dv = self.volume(x) - self.target;
        let coef = -self.modulus * dv / self.target / 6.0;
        for &[a, b, c] in &self.triangles {
            let (pa, pb, pc) = (x[a as usize], x[b as usize], x[c as usize]);
            f[a as usize] += coef * pb.cross(pc);
            f[b as usize] += coef * pc.cross(pa);
            f[c as usize] += coef * pa.cross(pb);
        }
        self.modulus * dv * dv / (2.0 * self.target)
    }
}
