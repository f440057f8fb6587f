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
//! Two passes: (1) triangle normals, `Aᵢ`, `l_e`, `θ_e` (one `atan2` per edge), `Mᵢ` into
//! scratch; (2) edge and triangle gradients reusing them.
//! Units: `k_c` in pN·µm (2.4e-19 J = 0.24 pN·µm ≈ 58.7 k_BT at 296 K), `H₀` in 1/µm,
//! forces pN.
//!
//! The paper's level-set/ENO bending force (SPEC §2) is a force-only model; it plugs into the
//! same [`BendingModel`] interface, returning `None` from `energy`.

use std::fmt::Debug;
use std::sync::Mutex;

use super::EnergyTerm;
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

#[derive(Debug)]
struct Scratch {
    moment: Vec<Real>,
    area: Vec<Real>,
    eps: Vec<Real>,
    area_coef: Vec<Real>,
    /// Per triangle: unnormalised normal `(b−a)×(c−a)` (length 2S).
    normal: Vec<Vec3>,
    /// Per edge: length and dihedral angle.
    length_angle: Vec<(Real, Real)>,
}

/// Jülicher's discrete Helfrich energy.
#[derive(Debug)]
pub struct JulicherBending {
    wings: Vec<[u32; 4]>,
    edge_faces: Vec<[u32; 2]>,
    triangles: Vec<[u32; 3]>,
    modulus: Real,
    spontaneous_curvature: Real,
    scratch: Mutex<Scratch>,
}

impl JulicherBending {
    /// Bending with modulus `k_c` (pN·µm) and spontaneous curvature `H₀` (1/µm) on `mesh`'s
    /// topology.
    pub fn new(mesh: &TriMesh, modulus: Real, spontaneous_curvature: Real) -> JulicherBending {
        let n = mesh.vertex_count();
        JulicherBending {
            wings: mesh.edge_wings().to_vec(),
            edge_faces: mesh.edge_faces().to_vec(),
            triangles: mesh.triangles().to_vec(),
            modulus,
            spontaneous_curvature,
            scratch: Mutex::new(Scratch {
                moment: vec![0.0; n],
                area: vec![0.0; n],
                eps: vec![0.0; n],
                area_coef: vec![0.0; n],
                normal: vec![Vec3::ZERO; mesh.triangle_count()],
                length_angle: vec![(0.0, 0.0); mesh.edge_count()],
            }),
        }
    }

    /// The bending modulus `k_c` (pN·µm).
    pub fn modulus(&self) -> Real {
        self.modulus
    }

    /// Discrete mean curvature `Hᵢ = Mᵢ/Aᵢ` and barycentric area `Aᵢ` of every vertex.
    pub fn mean_curvatures(&self, x: &[Vec3]) -> (Vec<Real>, Vec<Real>) {
        let mut s = self.lock();
        self.accumulate(x, &mut s);
        let h = s.moment.iter().zip(&s.area).map(|(m, a)| m / a).collect();
        (h, s.area.clone())
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Scratch> {
        match self.scratch.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        }
    }

    /// Pass 1: triangle normals, vertex areas, edge lengths and angles, vertex moments.
    fn accumulate(&self, x: &[Vec3], s: &mut Scratch) {
        s.moment.iter_mut().for_each(|v| *v = 0.0);
        s.area.iter_mut().for_each(|v| *v = 0.0);
        for (nt, &[a, b, c]) in s.normal.iter_mut().zip(&self.triangles) {
            let pa = x[a as usize];
            let n = (x[b as usize] - pa).cross(x[c as usize] - pa);
            *nt = n;
            let t = n.length() / 6.0;
            s.area[a as usize] += t;
            s.area[b as usize] += t;
            s.area[c as usize] += t;
        }
        for ((la, &[a, b, _, _]), &[t1, t2]) in s
            .length_angle
            .iter_mut()
            .zip(&self.wings)
            .zip(&self.edge_faces)
        {
            let e = x[b as usize] - x[a as usize];
            let l = e.length();
            let (n1, n2) = (s.normal[t1 as usize], s.normal[t2 as usize]);
            let theta = (n1.cross(n2).dot(e) / l).atan2(n1.dot(n2));
            *la = (l, theta);
            let q = 0.25 * l * theta;
            s.moment[a as usize] += q;
            s.moment[b as usize] += q;
        }
    }

    fn energy_from_scratch(&self, s: &Scratch) -> Real {
        let h0 = self.spontaneous_curvature;
        2.0 * self.modulus
            * s.moment
                .iter()
                .zip(&s.area)
                .map(|(m, a)| (m - h0 * a).powi(2) / a)
                .sum::<Real>()
    }

    fn energy_value(&self, x: &[Vec3]) -> Real {
        let mut s = self.lock();
        self.accumulate(x, &mut s);
        self.energy_from_scratch(&s)
    }

    /// Adds the forces and returns the energy (one pass 1 for both).
    fn forces(&self, x: &[Vec3], f: &mut [Vec3]) -> Real {
        let mut guard = self.lock();
        let s = &mut *guard;
        self.accumulate(x, s);
        let h0 = self.spontaneous_curvature;
        let kc = self.modulus;
        for i in 0..s.eps.len() {
            let e = s.moment[i] / s.area[i] - h0;
            s.eps[i] = e;
            s.area_coef[i] = e * e + 2.0 * h0 * e;
        }
        for ((&[a, b, c, d], &[t1, t2]), &(l, theta)) in
            self.wings.iter().zip(&self.edge_faces).zip(&s.length_angle)
        {
            let (pa, pb, pc, pd) = (x[a as usize], x[b as usize], x[c as usize], x[d as usize]);
            let e = pb - pa;
            let inv_l2 = 1.0 / (l * l);
            let (n1, n2) = (s.normal[t1 as usize], s.normal[t2 as usize]);
            let w = kc * (s.eps[a as usize] + s.eps[b as usize]);
            let gc = n1 * (-l / n1.length_squared());
            let gd = n2 * (-l / n2.length_squared());
            let tc = (pc - pa).dot(e) * inv_l2;
            let td = (pd - pa).dot(e) * inv_l2;
            let ga = -(1.0 - tc) * gc - (1.0 - td) * gd;
            let gb = -tc * gc - td * gd;
            let eh = e * (theta / l);
            // F = −w ∂(lθ) = −w (θ ∂l + l ∂θ)
            let wl = w * l;
            f[a as usize] -= wl * ga - w * eh;
            f[b as usize] -= wl * gb + w * eh;
            f[c as usize] -= wl * gc;
            f[d as usize] -= wl * gd;
        }
        let third = 2.0 * kc / 3.0;
        for (&[a, b, c], &n) in self.triangles.iter().zip(&s.normal) {
            let coef = third
                * (s.area_coef[a as usize] + s.area_coef[b as usize] + s.area_coef[c as usize]);
            // ∂S/∂a = ½ n̂ × (c − b) etc.; F = +coef ∂S (the area part of ∂E has a minus sign)
            let nh = n * (0.5 * coef / n.length());
            let (pa, pb, pc) = (x[a as usize], x[b as usize], x[c as usize]);
            f[a as usize] += nh.cross(pc - pb);
            f[b as usize] += nh.cross(pa - pc);
            f[c as usize] += nh.cross(pb - pa);
        }
        self.energy_from_scratch(s)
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
        self.forces(x, f);
    }
    fn add_forces_and_energy(&self, x: &[Vec3], f: &mut [Vec3]) -> Option<Real> {
        Some(self.forces(x, f))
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
        self.forces(x, f);
    }
    fn add_forces_and_energy(&self, x: &[Vec3], f: &mut [Vec3]) -> Real {
        self.forces(x, f)
    }
}
