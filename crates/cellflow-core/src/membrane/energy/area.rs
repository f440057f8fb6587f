//! Local and global area constraints, SPEC §2 eq. 2.5.
//!
//! ```text
//! E = Σ_j k_t (S_j − S₀,j)² / (2 S₀,j)  +  k_s (S − S₀)² / (2 S₀),      S = Σ_j S_j
//! ∂E/∂S_j = k_t (S_j − S₀,j)/S₀,j + k_s (S − S₀)/S₀ =: c_j
//! ∂S_j/∂a = ½ n̂_j × (c − b)   for triangle j = (a, b, c), n̂_j its unit outward normal
//! F_a = −Σ_{j∋a} c_j ∂S_j/∂a
//! ```
//!
//! `F = −∂E/∂x` exactly. Units: `k_t`, `k_s` in pN/µm (area moduli), areas µm², energy
//! pN·µm. Paper values `k_s = k_t = 6000 k_B T/l₀²`. Two passes over the triangles (the
//! global term needs `S` first); the per-triangle areas go to a preallocated scratch. `S` is
//! summed in the fixed blocked order of [`crate::membrane::forces::blocked_sum`] (the fused
//! kernel's order). [`crate::membrane::MembraneModel`] evaluates this term inside the fused
//! kernel ([`crate::membrane::forces`]); this standalone implementation serves other
//! triangle lists.

use std::sync::Mutex;

use super::EnergyTerm;
use crate::membrane::forces::{blocked_sum, AreaData};
use crate::membrane::geometry::triangle_area;
use crate::real::{Real, Vec3};

/// Local (`k_t`) and global (`k_s`) area constraints over a fixed triangle list.
#[derive(Debug)]
pub struct AreaConstraint {
    triangles: Vec<[u32; 3]>,
    /// `k_t / S₀,j` per triangle.
    local_stiffness: Vec<Real>,
    rest_areas: Vec<Real>,
    local_modulus: Real,
    global_modulus: Real,
    target: Real,
    /// Per triangle: unnormalised normal `(b−a)×(c−a)` and area.
    scratch: Mutex<Vec<(Vec3, Real)>>,
}

impl AreaConstraint {
    /// Constraint with local modulus `k_t`, global modulus `k_s` (pN/µm; either may be 0),
    /// rest areas per triangle and total target `S₀` (µm²).
    pub fn new(
        triangles: &[[u32; 3]],
        rest_areas: &[Real],
        local_modulus: Real,
        global_modulus: Real,
        target: Real,
    ) -> AreaConstraint {
        AreaConstraint {
            triangles: triangles.to_vec(),
            local_stiffness: rest_areas.iter().map(|&s| local_modulus / s).collect(),
            rest_areas: rest_areas.to_vec(),
            local_modulus,
            global_modulus,
            target,
            scratch: Mutex::new(vec![(Vec3::ZERO, 0.0); triangles.len()]),
        }
    }

    /// Total area at `x` (summed in the fixed blocked order of
    /// [`crate::membrane::forces::blocked_sum`]).
    pub fn area(&self, x: &[Vec3]) -> Real {
        blocked_sum(
            self.triangles
                .iter()
                .map(|&[a, b, c]| triangle_area(x[a as usize], x[b as usize], x[c as usize])),
        )
    }

    /// The data the fused kernel reads (triangle `j` of the triangle list given).
    pub(crate) fn kernel_data(&self) -> AreaData<'_> {
        AreaData {
            local_stiffness: &self.local_stiffness,
            rest_areas: &self.rest_areas,
            global_modulus: self.global_modulus,
            target: self.target,
        }
    }

    /// The local modulus `k_t` (pN/µm).
    pub fn local_modulus(&self) -> Real {
        self.local_modulus
    }

    /// The global modulus `k_s` (pN/µm).
    pub fn global_modulus(&self) -> Real {
        self.global_modulus
    }
}

impl EnergyTerm for AreaConstraint {
    fn name(&self) -> &'static str {
        "area"
    }

    fn energy(&self, x: &[Vec3]) -> Real {
        let total = self.area(x);
        let local = blocked_sum(self.triangles.iter().enumerate().map(|(j, &[a, b, c])| {
            let ds =
                triangle_area(x[a as usize], x[b as usize], x[c as usize]) - self.rest_areas[j];
            0.5 * self.local_stiffness[j] * ds * ds
        }));
        let dg = total - self.target;
        local + self.global_modulus * dg * dg / (2.0 * self.target)
    }

    fn add_forces(&self, x: &[Vec3], f: &mut [Vec3]) {
        self.add_forces_and_energy(x, f);
    }

    fn add_forces_and_energy(&self, x: &[Vec3], f: &mut [Vec3]) -> Real {
        let mut guard = match self.scratch.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        };
        let cache = &mut *guard;
        let total = blocked_sum(
            cache
                .iter_mut()
                .zip(&self.triangles)
                .map(|(s, &[a, b, c])| {
                    let pa = x[a as usize];
                    let n = (x[b as usize] - pa).cross(x[c as usize] - pa);
                    let area = 0.5 * n.length();
                    *s = (n, area);
                    area
                }),
        );
        let global = self.global_modulus * (total - self.target) / self.target;
        let mut local = 0.0;
        for (j, &[a, b, c]) in self.triangles.iter().enumerate() {
            let (n, area) = cache[j];
            let ds = area - self.rest_areas[j];
            local += 0.5 * self.local_stiffness[j] * ds * ds;
            let coef = self.local_stiffness[j] * ds + global;
            // −coef ∂S/∂a = −coef ½ n̂ × (c − b), n̂ = n/(2S)
            let m = n * (-0.25 * coef / area);
            let (pa, pb, pc) = (x[a as usize], x[b as usize], x[c as usize]);
            f[a as usize] += m.cross(pc - pb);
            f[b as usize] += m.cross(pa - pc);
            f[c as usize] += m.cross(pb - pa);
        }
        let dg = total - self.target;
        local + self.global_modulus * dg * dg / (2.0 * self.target)
    }
}
