//! The membrane-stiffness preconditioner of the implicit solid step.
//!
//! The solid residual of [`super::stepper`], scaled to grid units, has the Jacobian
//!
//! ```text
//! J = I + D⁻¹ K − (M Δt/(m + M)) ∇(I u*),      D = diag((m + M)/Δt²),  K = −∂F/∂X
//! ```
//!
//! (for the literal scheme `D = diag(m/Δt²)` and no interpolation term). The last term is
//! small (`Δt |∇u| ≪ 1`), so `P = I + D⁻¹ K` with `K` the membrane's tangent stiffness at
//! `Xⁿ` is a good preconditioner (`reference/coupling.md` §2: 14–18 residual evaluations
//! per step instead of 45 with an isotropic one). `K` is stored as symmetric 3×3 blocks on
//! the vertices and on vertex pairs (edges and second neighbours, [`BlockStiffness`]);
//! global rank-one terms (total
//! area, volume) are left to GMRES. Applying `P⁻¹`: `(D + K) z = D v` is symmetric positive
//! definite when `K` is positive semi-definite (the assembly clamps negative spring
//! stiffnesses to zero for this purpose), and is solved by block-Jacobi preconditioned
//! conjugate gradients to a relative residual of [`StiffnessPreconditioner::RTOL`] (at most
//! [`StiffnessPreconditioner::MAX_ITERATIONS`] iterations). The preconditioner therefore
//! varies slightly from one application to the next, which flexible GMRES allows.

use glam::DMat3;

use super::newton::Preconditioner;
use crate::real::{Real, Vec3};

/// Symmetric block-sparse stiffness: one 3×3 block per vertex and per vertex pair of a
/// fixed pattern (the mesh edges first, in mesh order, then any further pairs).
#[derive(Debug, Clone, Default)]
pub struct BlockStiffness {
    /// Diagonal blocks `K_aa`.
    pub diag: Vec<DMat3>,
    /// Pairs `(a, b)`; the off-diagonal block `K_ab` of pair `e` is `off[e]`, `K_ba = K_abᵀ`.
    pub pairs: Vec<[u32; 2]>,
    /// Off-diagonal blocks.
    pub off: Vec<DMat3>,
}

impl BlockStiffness {
    /// Zero stiffness on `n` vertices and the given pairs.
    pub fn new(n: usize, pairs: &[[u32; 2]]) -> Self {
        BlockStiffness {
            diag: vec![DMat3::ZERO; n],
            pairs: pairs.to_vec(),
            off: vec![DMat3::ZERO; pairs.len()],
        }
    }

    /// Sets every block to zero (keeps the pattern).
    pub fn clear(&mut self) {
        self.diag.iter_mut().for_each(|b| *b = DMat3::ZERO);
        self.off.iter_mut().for_each(|b| *b = DMat3::ZERO);
    }

    /// Adds the tangent stiffness of a central spring on edge `e` = (a, b) with unit
    /// direction `t`, tension `tension` (positive = contractile) at length `l` and
    /// `dT/dl = slope`: `k = slope t tᵀ + (T/l)(I − t tᵀ)`, negative parts clamped to 0.
    pub fn add_spring(&mut self, e: usize, t: Vec3, tension: Real, slope: Real, l: Real) {
        let tt = DMat3::from_cols(t * t.x, t * t.y, t * t.z);
        let k = tt * slope.max(0.0) + (DMat3::IDENTITY - tt) * (tension / l).max(0.0);
        let [a, b] = self.pairs[e];
        self.diag[a as usize] += k;
        self.diag[b as usize] += k;
        self.off[e] -= k;
    }

    /// `y ← K x` (x, y as vertex vectors).
    pub fn apply(&self, x: &[Vec3], y: &mut [Vec3]) {
        for (k, (yk, xk)) in y.iter_mut().zip(x).enumerate() {
            *yk = self.diag[k] * *xk;
        }
        for (e, &[a, b]) in self.pairs.iter().enumerate() {
            let (a, b) = (a as usize, b as usize);
            y[a] += self.off[e] * x[b];
            y[b] += self.off[e].transpose() * x[a];
        }
    }
}

/// `P⁻¹ ≈ (I + D⁻¹K)⁻¹` by block-Jacobi PCG on `(D + K) z = D v`.
#[derive(Debug, Clone, Default)]
pub struct StiffnessPreconditioner {
    /// The stiffness `K`.
    pub stiffness: BlockStiffness,
    /// `D_k` per vertex.
    pub mass: Vec<Real>,
    inv_diag: Vec<DMat3>,
    r: Vec<Vec3>,
    z: Vec<Vec3>,
    p: Vec<Vec3>,
    q: Vec<Vec3>,
    x: Vec<Vec3>,
    /// CG iterations of the last application.
    pub last_iterations: usize,
}

impl StiffnessPreconditioner {
    /// Relative residual of the inner CG.
    pub const RTOL: Real = 1e-3;
    /// Iteration cap of the inner CG.
    pub const MAX_ITERATIONS: usize = 200;

    /// A preconditioner for `n` vertices with the stiffness pattern `pairs`.
    pub fn new(n: usize, pairs: &[[u32; 2]]) -> Self {
        StiffnessPreconditioner {
            stiffness: BlockStiffness::new(n, pairs),
            mass: vec![0.0; n],
            ..Default::default()
        }
    }

    /// Prepares the block-Jacobi factors after `stiffness` and `mass` were set.
    pub fn factor(&mut self) {
        let n = self.mass.len();
        self.inv_diag.resize(n, DMat3::IDENTITY);
        for k in 0..n {
            let b = self.stiffness.diag[k] + DMat3::IDENTITY * self.mass[k];
            self.inv_diag[k] = b.inverse();
        }
        for v in [
            &mut self.r,
            &mut self.z,
            &mut self.p,
            &mut self.q,
            &mut self.x,
        ] {
            v.resize(n, Vec3::ZERO);
        }
    }
}

impl Preconditioner for StiffnessPreconditioner {
    fn apply(&mut self, v: &[Real], out: &mut [Real]) {
        let n = self.mass.len();
        // r = D v, x = 0.
        for k in 0..n {
            self.r[k] = self.mass[k] * Vec3::new(v[3 * k], v[3 * k + 1], v[3 * k + 2]);
            self.x[k] = Vec3::ZERO;
        }
        let bnorm: Real = self
            .r
            .iter()
            .map(|a| a.length_squared())
            .sum::<Real>()
            .sqrt();
        self.last_iterations = 0;
        if bnorm > 0.0 {
            for k in 0..n {
                self.z[k] = self.inv_diag[k] * self.r[k];
                self.p[k] = self.z[k];
            }
            let mut rz: Real = self.r.iter().zip(&self.z).map(|(a, b)| a.dot(*b)).sum();
            for it in 0..Self::MAX_ITERATIONS {
                self.stiffness.apply(&self.p, &mut self.q);
                for k in 0..n {
                    self.q[k] += self.mass[k] * self.p[k];
                }
                let pq: Real = self.p.iter().zip(&self.q).map(|(a, b)| a.dot(*b)).sum();
                if pq <= 0.0 || !pq.is_finite() {
                    break;
                }
                let alpha = rz / pq;
                for k in 0..n {
                    self.x[k] += alpha * self.p[k];
                    self.r[k] -= alpha * self.q[k];
                }
                self.last_iterations = it + 1;
                let rnorm: Real = self
                    .r
                    .iter()
                    .map(|a| a.length_squared())
                    .sum::<Real>()
                    .sqrt();
                if rnorm <= Self::RTOL * bnorm {
                    break;
                }
                for k in 0..n {
                    self.z[k] = self.inv_diag[k] * self.r[k];
                }
                let rz_new: Real = self.r.iter().zip(&self.z).map(|(a, b)| a.dot(*b)).sum();
                let beta = rz_new / rz;
                rz = rz_new;
                for k in 0..n {
                    self.p[k] = self.z[k] + beta * self.p[k];
                }
            }
        }
        for k in 0..n {
            out[3 * k] = self.x[k].x;
            out[3 * k + 1] = self.x[k].y;
            out[3 * k + 2] = self.x[k].z;
        }
    }
}
