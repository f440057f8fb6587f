//! Membrane viscosity: the membrane as a two-dimensional Newtonian (Boussinesq–Scriven)
//! viscous surface, its dissipation and its nodal forces on the triangulation.
//!
//! **Continuum** (Scriven 1960, Chem. Eng. Sci. 12:98; the red cell's membrane viscosity of
//! Evans & Hochmuth 1976 and of Tran-Son-Tay, Sutera & Rao 1984 is its shear viscosity
//! `η_s`). On a surface `Σ` with unit normal `n`, tangential projector `P = I − n nᵀ` and
//! velocity `v` (defined on `Σ`):
//!
//! ```text
//! D = ½ (P ∇_Σv + ∇_Σvᵀ P)                 surface rate of deformation (tangential, symmetric)
//! τ = 2 η_s (D − ½ tr D P) + η_d tr D P     viscous surface stress (force per length)
//! Φ = τ : D = 2 η_s (D:D − ½ (tr D)²) + η_d (tr D)² ≥ 0     dissipation per area
//! R(v) = ½ ∫_Σ Φ dA                         Rayleigh dissipation function
//! F = −∂R/∂v                                 the viscous force on the membrane
//! ```
//!
//! `η_s` is the surface shear viscosity, `η_d` the surface dilatational viscosity (both force ×
//! time / length: N·s/m). `D:D − ½(tr D)² = ¼(d₁ − d₂)²` for the principal rates `d₁, d₂`, so
//! `Φ` is a sum of squares and `R ≥ 0`. A rigid motion `v = U + ω × x` has `∇_Σv = W P` with
//! `W` antisymmetric, so `D = sym(P W P) = 0`: no dissipation and no force (frame
//! invariance).
//!
//! **Discretisation** (piecewise-linear velocity on the flat triangles of the current mesh):
//! on triangle `T = (a, b, c)` with edges `e₁ = X_b − X_a`, `e₂ = X_c − X_a`, area `A_T`,
//! metric `g_ij = e_i·e_j` and dual vectors `g¹ = (g₂₂ e₁ − g₁₂ e₂)/det g`,
//! `g² = (g₁₁ e₂ − g₁₂ e₁)/det g` (`gⁱ·e_j = δ_ij`, both in the plane), the surface gradient
//! of the interpolant is constant,
//!
//! ```text
//! ∇_Σv = (v_b − v_a) ⊗ g¹ + (v_c − v_a) ⊗ g²,     D_T = sym(P ∇_Σv),
//! R_h(v) = ½ Σ_T A_T Φ(D_T),    F_b = −A_T τ_T g¹,  F_c = −A_T τ_T g²,  F_a = −F_b − F_c,
//! ```
//!
//! which is the exact gradient `F = −∂R_h/∂v` (`δ(Φ/2) = τ : δD = τ : δ(∇_Σv)`, `τ`
//! symmetric and tangential). `R_h` is a quadratic form, `F = −K(X) v` with `K`
//! symmetric positive semi-definite (`vᵀ K v = 2 R_h ≥ 0`); per triangle `ΣF = 0` and
//! `Σ X × F = −A_T Σ_i e_i × τ gⁱ = −A_T ε : (P τ) = 0` (`Σ_i e_i ⊗ gⁱ = P`, `τ` symmetric):
//! the force is free of net force and torque. Rigid motions give `F = 0` exactly in exact
//! arithmetic. Uniform dilation `v = α (x − c)` gives `D_T = α P` on every flat triangle: no
//! shear dissipation, `Φ = 4 η_d α²`. A planar simple shear `v = (γ̇ y, 0, 0)` on a flat sheet
//! gives `Φ = η_s γ̇²`.
//!
//! **Use.** [`TriangleFrames`] holds the per-triangle geometry of one configuration
//! (`A_T, g¹, g², n`), computed once per configuration; [`MembraneViscosity::add_forces`]
//! then applies `−K v` in one pass over the triangles (matrix-free, so Krylov solves with
//! `K` cost one pass per product). How the coupled step uses it (an implicit force lagged
//! one step) is in [`crate::coupling::membrane_viscosity`].
//!
//! **Units**: whatever the caller's positions, velocities and viscosities are in; the force
//! is viscosity × velocity (N·s/m × m/s = N physically).

use crate::real::{Real, Vec3};
use glam::DMat3;

/// The membrane's surface viscosities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MembraneViscosity {
    /// Surface shear viscosity `η_s` (≥ 0).
    pub shear: Real,
    /// Surface dilatational viscosity `η_d` (≥ 0).
    pub dilatational: Real,
}

/// The per-triangle geometry of one configuration: area, dual vectors and normal.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriangleFrames {
    frames: Vec<Frame>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Frame {
    area: Real,
    g1: Vec3,
    g2: Vec3,
    n: Vec3,
}

/// A triangle of zero area (its dual basis does not exist), found by
/// [`TriangleFrames::update`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("triangle {triangle} has zero area: no surface rate of deformation")]
pub struct DegenerateTriangle {
    /// The triangle's index.
    pub triangle: usize,
}

impl TriangleFrames {
    /// Frames of `triangles` at positions `x`, reusing the storage. Errors: a triangle of
    /// zero (or non-finite) area.
    pub fn update(&mut self, triangles: &[[u32; 3]], x: &[Vec3]) -> Result<(), DegenerateTriangle> {
        self.frames.resize(triangles.len(), Frame::default());
        for (t, (tri, fr)) in triangles.iter().zip(self.frames.iter_mut()).enumerate() {
            let a = x[tri[0] as usize];
            let e1 = x[tri[1] as usize] - a;
            let e2 = x[tri[2] as usize] - a;
            let c = e1.cross(e2);
            let twice_area = c.length();
            let (g11, g12, g22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
            let det = g11 * g22 - g12 * g12;
            if !(twice_area > 0.0 && det > 0.0 && det.is_finite()) {
                return Err(DegenerateTriangle { triangle: t });
            }
            *fr = Frame {
                area: 0.5 * twice_area,
                g1: (g22 * e1 - g12 * e2) / det,
                g2: (g11 * e2 - g12 * e1) / det,
                n: c / twice_area,
            };
        }
        Ok(())
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The total area `Σ A_T`.
    pub fn area(&self) -> Real {
        self.frames.iter().map(|f| f.area).sum()
    }
}

impl Frame {
    /// `(P ∇_Σv)` of the velocities `(v_a, v_b, v_c)` on this triangle.
    #[inline]
    fn rate(&self, va: Vec3, vb: Vec3, vc: Vec3) -> DMat3 {
        let (d1, d2) = (vb - va, vc - va);
        // Tangential part of each velocity difference: P d = d − n (n·d).
        let p1 = d1 - self.n * self.n.dot(d1);
        let p2 = d2 - self.n * self.n.dot(d2);
        // (P ∇v) = p1 ⊗ g¹ + p2 ⊗ g²; column j is p1 g¹_j + p2 g²_j.
        DMat3::from_cols(
            p1 * self.g1.x + p2 * self.g2.x,
            p1 * self.g1.y + p2 * self.g2.y,
            p1 * self.g1.z + p2 * self.g2.z,
        )
    }

    /// The projector `P = I − n nᵀ`.
    #[inline]
    fn projector(&self) -> DMat3 {
        let n = self.n;
        DMat3::IDENTITY - DMat3::from_cols(n * n.x, n * n.y, n * n.z)
    }
}

impl MembraneViscosity {
    /// No membrane viscosity.
    pub const NONE: MembraneViscosity = MembraneViscosity {
        shear: 0.0,
        dilatational: 0.0,
    };

    /// Whether both viscosities are zero.
    pub fn is_zero(&self) -> bool {
        self.shear == 0.0 && self.dilatational == 0.0
    }

    /// The stress `τ` and rate `D` of one triangle.
    #[inline]
    fn stress(&self, fr: &Frame, va: Vec3, vb: Vec3, vc: Vec3) -> (DMat3, DMat3) {
        let pg = fr.rate(va, vb, vc);
        let d = (pg + pg.transpose()) * 0.5;
        let tr = d.x_axis.x + d.y_axis.y + d.z_axis.z;
        let p = fr.projector();
        let tau = (d - p * (0.5 * tr)) * (2.0 * self.shear) + p * (self.dilatational * tr);
        (tau, d)
    }

    /// **Adds** the viscous nodal forces `F = −K(X) v` of the velocities `v` to `f`, on the
    /// configuration of `frames`.
    pub fn add_forces(
        &self,
        triangles: &[[u32; 3]],
        frames: &TriangleFrames,
        v: &[Vec3],
        f: &mut [Vec3],
    ) {
        for (tri, fr) in triangles.iter().zip(&frames.frames) {
            let [a, b, c] = tri.map(|i| i as usize);
            let (tau, _) = self.stress(fr, v[a], v[b], v[c]);
            let fb = -fr.area * (tau * fr.g1);
            let fc = -fr.area * (tau * fr.g2);
            f[b] += fb;
            f[c] += fc;
            f[a] -= fb + fc;
        }
    }

    /// The dissipation rate `∫ Φ dA = vᵀ K v = 2 R_h(v)` (force × velocity: W physically).
    pub fn dissipation(&self, triangles: &[[u32; 3]], frames: &TriangleFrames, v: &[Vec3]) -> Real {
        let mut sum = 0.0;
        for (tri, fr) in triangles.iter().zip(&frames.frames) {
            let [a, b, c] = tri.map(|i| i as usize);
            let (tau, d) = self.stress(fr, v[a], v[b], v[c]);
            let phi =
                tau.x_axis.dot(d.x_axis) + tau.y_axis.dot(d.y_axis) + tau.z_axis.dot(d.z_axis);
            sum += fr.area * phi;
        }
        sum
    }

    /// An upper bound of the diagonal of `K` in any direction over the vertices,
    /// `max_k Σ_{T∋k} 2(η_s + η_d) A_T |gᵏ_T|²` with `gᵏ` the gradient of vertex `k`'s hat
    /// function on `T` (`g¹`, `g²`, `−g¹ − g²`): the scale of `K`, against which a mobility
    /// `m` is measured (`m K_max`). Allocates one value per vertex; not for the step.
    pub fn diagonal_bound(
        &self,
        triangles: &[[u32; 3]],
        frames: &TriangleFrames,
        vertices: usize,
    ) -> Real {
        let mut diag = vec![0.0; vertices];
        let k = 2.0 * (self.shear + self.dilatational);
        for (tri, fr) in triangles.iter().zip(&frames.frames) {
            let g = [-(fr.g1 + fr.g2), fr.g1, fr.g2];
            for (i, &v) in tri.iter().enumerate() {
                diag[v as usize] += k * fr.area * g[i].length_squared();
            }
        }
        diag.into_iter().fold(0.0, Real::max)
    }
}
