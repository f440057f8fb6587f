//! The membrane viscosity in the explicit immersed-boundary step: an implicit viscous force
//! with a local mobility, lagged one step.
//!
//! **The problem.** The membrane's viscous force `F_v = −K(Xⁿ) U` ([`crate::membrane::viscosity`])
//! acts on the velocity `U` the membrane *gets* in this step, which depends on `F_v` itself:
//! for the quasi-static fluid of these flows `U = U_f + M F_v`, `U_f` the velocity without
//! the viscous force and `M = I P A⁻¹ S` the step's mobility (interpolation after the
//! viscous solve and the projection of a spread force; symmetric positive semi-definite).
//! The exact implicit force solves `(I + M K) U = U_f`: one fluid solve per Krylov
//! iteration. An explicit force (`F_v = −K Uⁿ`, `Uⁿ = I(Xⁿ)uⁿ`) iterates `F_n = −K (U_f + M
//! F_{n−1})`, whose amplification `−K M` exceeds 1 in size once `η_s` is comparable with `µ h`
//! (grid-scale modes: `|M| ≈ 1/(6π µ h)`, `|K| ≈ η_s`): for a red cell at 60³ cells
//! (`η_s ≈ 0.7e-7 N·s/m`, `µ h ≈ 1e-8 N·s/m`) it is about 10 — unconditionally unstable
//! (measured in `tests/coupling_membrane_viscosity.rs`).
//!
//! **The scheme.** Keep the membrane implicit against a *local* mobility `m` (a scalar),
//! correct with the force the fluid received in the last step, and under-relax:
//!
//! ```text
//! U_f ≈ Uⁿ − m F_vⁿ⁻¹            (Uⁿ = I(Xⁿ)uⁿ already answers F_vⁿ⁻¹)
//! (I + m K(Xⁿ)) Ũ = U_f           (conjugate gradients: I + mK is SPD)
//! F_vⁿ = ω (−K(Xⁿ) Ũ) + (1 − ω) F_vⁿ⁻¹,   ω = 1/2   (spread with the elastic force)
//! ```
//!
//! At a fixed point (`Uⁿ` and `F_v` steady) `Ũ = Uⁿ` and `F_v = −K Uⁿ`: the exact viscous
//! force of the membrane's velocity, whatever `m` and `ω`; they only set how the lag relaxes.
//! Linear stability (frozen geometry, quasi-static fluid): without relaxation
//! `F_n = −K̃ (U_f + (M − m) F_{n−1})` with `K̃ = K (I + m K)⁻¹`, amplification
//! `G = −K̃ (M − m)`, similar to
//! the symmetric `−K̃^½ (M − m) K̃^½`, so its eigenvalues `g` are real and below
//! `m λ_max(K̃) < 1`. Relaxed, the amplification is `ω G + (1 − ω) I`, stable for
//! `g > 1 − 2/ω = −3`. On grid-scale modes (`K̃ ≈ 1/m`, `M ≈ μ_self`) `g ≈ 1 − μ_self/m`,
//! inside the bound whenever `m > μ_self/4`; on cell-scale modes (`K̃ ≈ K`) `g ≈ −K M`,
//! which asks the membrane's viscous resistance to stay below about three times the fluid's,
//! `η_s ≲ 3 (µ_in + µ_out) a` (a red cell in Tran-Son-Tay's fluids: `η_s/((µ_in + µ_out) a)
//! ≈ 0.4`). Measured (`tests/coupling_membrane_viscosity.rs`, a capsule at Re = 0.01 on 24³,
//! 300 steps): the explicit force with `ω = 1/2` fails at `η_s/(µ h) = 27`, the lagged
//! implicit one runs there and at 36 (`η_s/(2µa) = 3`); without relaxation both fail from
//! `η_s/(2µa) = 1`. The fluid's viscous step must be backward Euler: Crank–Nicolson's
//! grid-scale modes ring (amplification → −1 at large `νΔt/h²`), so `Uⁿ` is not `U_f + M
//! F_vⁿ⁻¹` and the lag diverges (measured: the same capsule fails from `η_s/(µ h) = 1.5`);
//! [`super::CoupledSolver::set_membrane_viscosity`] refuses it.
//!
//! **The local mobility** `m = 1/(6π µ_min h)`: the Stokes mobility of a sphere of radius
//! `h` (the geometric-mean grid spacing) in the least viscosity next to the membrane,
//! `µ_min = µ min(1, λ)`. The self-mobility of a kernel-regularised point force is close to
//! it: hydrodynamic radius 1.25 h for the cosine and Peskin 4-point kernels, 0.9 h for the
//! 3-point kernel (measured in `tests/coupling_membrane_viscosity.rs`, which asserts
//! `μ_self < 2m`), so `m > μ_self/4` with room.
//!
//! **Cost**: one CG solve per cell and step on the membrane (`~10` products with `K` at
//! a red cell's `m λ_max(K) ≈ 1`), no fluid solve.
//!
//! **State**: `F_vⁿ⁻¹` is part of the step's state ([`super::CellState::viscous`]): a
//! checkpoint carries it, so a restart is bit-identical.

use crate::membrane::viscosity::{DegenerateTriangle, MembraneViscosity, TriangleFrames};
use crate::real::{Real, Vec3};

/// Relative residual of the conjugate-gradient solve for `Ũ`.
pub const CG_TOLERANCE: Real = 1e-10;
/// Iteration limit of that solve.
pub const CG_MAX_ITERATIONS: usize = 500;
/// The under-relaxation `ω` of the lagged force (see the module docs).
pub const RELAXATION: Real = 0.5;

/// A cell's membrane viscosity and the local mobility of its implicit part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViscousMembrane {
    /// The surface viscosities (solver units: force × time / length).
    pub viscosity: MembraneViscosity,
    /// The local mobility `m` (velocity per force; 0: the explicit force).
    pub mobility: Real,
}

/// Why the viscous force could not be formed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ViscousError {
    /// A triangle of zero area.
    #[error("{0}")]
    Degenerate(#[from] DegenerateTriangle),
    /// The conjugate-gradient solve did not reach its tolerance.
    #[error(
        "the implicit membrane-viscosity solve did not converge: relative residual \
         {residual:.3e} after {iterations} iterations"
    )]
    NotConverged {
        /// Iterations done.
        iterations: usize,
        /// Relative residual reached.
        residual: Real,
    },
}

/// Scratch of one cell's viscous force (reused every step).
#[derive(Debug, Clone, Default)]
pub struct ViscousWork {
    frames: TriangleFrames,
    b: Vec<Vec3>,
    u: Vec<Vec3>,
    r: Vec<Vec3>,
    p: Vec<Vec3>,
    q: Vec<Vec3>,
    /// CG iterations of the last solve.
    pub iterations: usize,
}

fn dot(a: &[Vec3], b: &[Vec3]) -> Real {
    a.iter().zip(b).map(|(x, y)| x.dot(*y)).sum()
}

impl ViscousMembrane {
    /// `q = (I + m K) p` on the frames of `work`.
    fn apply(&self, triangles: &[[u32; 3]], frames: &TriangleFrames, p: &[Vec3], q: &mut [Vec3]) {
        q.iter_mut().for_each(|v| *v = Vec3::ZERO);
        // add_forces adds −K p; scale by −m and add p.
        self.viscosity.add_forces(triangles, frames, p, q);
        for (qk, pk) in q.iter_mut().zip(p) {
            *qk = *pk - self.mobility * *qk;
        }
    }

    /// The dissipation rate `vᵀ K v` of velocities `v` on the configuration of the last
    /// [`ViscousMembrane::force`] call with `work`.
    pub fn dissipation(&self, triangles: &[[u32; 3]], v: &[Vec3], work: &ViscousWork) -> Real {
        self.viscosity.dissipation(triangles, &work.frames, v)
    }

    /// The viscous force `F_vⁿ` of the scheme above into `out` (overwritten): positions `x`
    /// (`Xⁿ`), membrane velocity `velocity` (`Uⁿ = I(Xⁿ)uⁿ`) and the last step's viscous
    /// force `previous` (`F_vⁿ⁻¹`; empty or of another length: none). Deterministic (fixed
    /// summation order).
    pub fn force(
        &self,
        triangles: &[[u32; 3]],
        x: &[Vec3],
        velocity: &[Vec3],
        previous: &[Vec3],
        out: &mut [Vec3],
        work: &mut ViscousWork,
    ) -> Result<(), ViscousError> {
        let n = x.len();
        work.frames.update(triangles, x)?;
        for v in [
            &mut work.b,
            &mut work.u,
            &mut work.r,
            &mut work.p,
            &mut work.q,
        ] {
            v.resize(n, Vec3::ZERO);
        }
        let m = self.mobility;
        let lagged = previous.len() == n;
        for k in 0..n {
            work.b[k] = if lagged {
                velocity[k] - m * previous[k]
            } else {
                velocity[k]
            };
        }
        work.iterations = 0;
        if m > 0.0 {
            // CG on (I + mK) u = b from u = b.
            let ViscousWork {
                frames,
                b,
                u,
                r,
                p,
                q,
                iterations,
            } = work;
            u.copy_from_slice(b);
            self.apply(triangles, frames, u, q);
            for k in 0..n {
                r[k] = b[k] - q[k];
            }
            let bnorm = dot(b, b).sqrt();
            let mut rr = dot(r, r);
            p.copy_from_slice(r);
            let target = CG_TOLERANCE * bnorm;
            while rr.sqrt() > target {
                if *iterations == CG_MAX_ITERATIONS {
                    return Err(ViscousError::NotConverged {
                        iterations: *iterations,
                        residual: rr.sqrt() / bnorm,
                    });
                }
                self.apply(triangles, frames, p, q);
                let alpha = rr / dot(p, q);
                for k in 0..n {
                    u[k] += alpha * p[k];
                    r[k] -= alpha * q[k];
                }
                let rr_new = dot(r, r);
                let beta = rr_new / rr;
                rr = rr_new;
                for k in 0..n {
                    p[k] = r[k] + beta * p[k];
                }
                *iterations += 1;
            }
        } else {
            work.u.copy_from_slice(&work.b);
        }
        out.iter_mut().for_each(|v| *v = Vec3::ZERO);
        self.viscosity
            .add_forces(triangles, &work.frames, &work.u, out);
        if lagged {
            let w = RELAXATION;
            for (o, p) in out.iter_mut().zip(previous) {
                *o = w * *o + (1.0 - w) * *p;
            }
        }
        Ok(())
    }
}
