//! Stage 3, monolithic rule (`coupling.fluid_response = "full"`): the solid solve of every
//! deformable cell with the fluid's own response to the multiplier inside its residual.
//!
//! **Why.** The partitioned DLM-IE rule ([`super::stages`], stage 3) lets the fluid answer a
//! change of multiplier `ΔΛ` with its fictitious mass alone, `Δu = Δt S ΔΛ` (`I S ≈ 1/ΔV`):
//! no viscous diffusion, no pressure. In the Stokes regime (`νΔt/h² ≫ 1`) the fluid resists
//! a nodal force far more than that mass does, so the solid solve looks for an elastic
//! equilibrium with only a tiny inertial penalty: its Jacobian is indefinite where springs
//! are compressed and Newton stalls (the flow cases at Re = 0.01). Here the response is the
//! fluid step's exact linear dependence on its force, [`FluidSolver::linear_response`]
//! (`A`: one Helmholtz solve per component and one Poisson solve, walls at rest).
//!
//! **Equations** (solver units, ρ_f = 1; per vertex `k` of the deformable cells; `u*`,
//! `pⁿ⁺¹` the fluid step of stage 2 with the predictor force `S(Xⁿ)Λ*`):
//!
//! ```text
//! Λ(X)   = F(X) + F^a + F^c − m (X − 2Xⁿ + Xⁿ⁻¹)/Δt²            (force on the fluid)
//! X̃      = Xⁿ + θ (X − Xⁿ)                                       (where it acts)
//! u(X)   = u* + A [S(X̃) Λ(X) − S(Xⁿ) Λ*]                         (D u = 0 exactly)
//! G(y)   = y − α (Xⁿ − Xⁿ⁻¹)/h − β (Δt/h) I(X̃) u(Xⁿ + h y) = 0,    y = (X − Xⁿ)/h
//! ```
//!
//! with the membrane's time scheme ([`MembraneStep`], `coupling.membrane_step`):
//! backward Euler `α = 0, β = 1, θ = ½` (first order, the default), or BDF2 `α = ⅓,
//! β = ⅔, θ = 1` (second order: `X − (4Xⁿ − Xⁿ⁻¹)/3 = ⅔Δt I u`; L-stable like backward
//! Euler, so the stiff elastic modes are damped, not reflected as by the trapezoidal rule;
//! its force is spread where it is evaluated, so the internal forces exert no torque on the
//! fluid). BDF2 takes the previous step's motion: on a variable step (`ω = Δt/Δtⁿ⁻¹`, e.g.
//! after a health rollback) `α = ω²/(1 + 2ω)`, `β = (1 + ω)/(1 + 2ω)`; with no previous
//! step (the initial state) the step is backward Euler with the kernel at the end.
//! The rest of these docs write backward Euler; BDF2 replaces `Δt` by `βΔt` in the guess,
//! the Jacobian and the preconditioner, and adds `α(Xⁿ − Xⁿ⁻¹)` to the guess.
//!
//! `m = (ρ_r − 1)ΔV` is the excess mass (zero at density ratio 1: then this is a
//! backward-Euler implicit immersed-boundary step in the force, cf. Newren, Fogelson, Guy &
//! Kirby, J. Comput. Phys. 222 (2007), with the kernel at the midpoint of the step). The
//! step's fluid force is `S(X̃)Λ(X)` alone: the predictor's `S(Xⁿ)Λ*` only makes `u*` a good
//! starting point and is taken back by the linear response. `uⁿ⁺¹ = u(Xⁿ⁺¹)`, `pⁿ⁺¹ += δp`,
//! `Λⁿ⁺¹ = Λ(Xⁿ⁺¹)`. Why the midpoint: with the kernel held at `Xⁿ`, a tank-treading
//! membrane (vertices moving 0.3 h per step at 10× the shipped Δt of
//! `cases/tank-treading.toml`) gets its force spread 0.3 h behind where it acts; measured at
//! 32³, 300 vertices, γ̇ = 45 1/s, Δt = 1e-3 s: θ̄ = 21.8° against explicit IB's 17.2° at
//! 1e-4 s and a triangle degenerating (area 5 % of its rest value at step 491); at the
//! midpoint θ̄ = 18.8° (IB 18.4° in the same 1.5 s window) and the mesh holds. Momentum:
//! the fluid receives `Δt ΣΛ(Xⁿ⁺¹)` (`ΣF = 0`). All deformable cells are one system (they
//! interact through `A`). Rigid cells were moved in stage 2b with `u*`.
//!
//! **Solve.** Jacobian-free Newton–Krylov ([`crate::coupling::newton`]), tolerance
//! `max|G| ≤ newton_tolerance` (grid spacings), from the better of two guesses per cell
//! (the smaller block `max|G|`; each guess costs one residual, and the chosen one's residual
//! is Newton's first):
//!
//! ```text
//! y_a = Δt I(Xⁿ)u*/h                                  (fluid-following: the explicit IB step)
//! X_b = c + U + R(φ)(Xⁿ − c),   y_b = (X_b − Xⁿ)/h     (its rigid part, moved rigidly)
//! (U, φ) = argmin Σ_k a_k |h y_a,k − U − φ × (X_k − c)|²,   c = Σ a_k X_k / Σ a_k
//! ```
//!
//! (`a_k` the vertices' reference areas, `R(φ)` the finite rotation of angle `|φ|` about
//! `φ`). Why two: a stiff membrane resists the strain that `y_a` imposes (the shear's
//! `γ̇Δt`, and the stretch of a linearised rotation) with forces `∝ k_s`, so `G(y_a)` grows
//! with the stiffness — measured on a capsule in shear at `Ca = µγ̇a/k_s = 1e-5` (32³, 120
//! vertices, Δt = 0.01): `max|G(y_a)| = 4.8e4` grid spacings on the first step, 18 Newton
//! iterations; with 300 vertices Newton's line search failed there
//! (docs/validation/stiff-capsule.md). `X_b` keeps the shape of `Xⁿ`, where the membrane
//! was in equilibrium, so only the change of its rigid motion is left to Newton. A soft
//! membrane tank-treads (its vertices move along a nearly fixed shape), which `y_a` follows
//! and `X_b` does not, so the choice falls on `y_a` there. When the membrane force is not
//! defined at either guess (a spring stretched past its limit), Newton starts from `y = 0`.
//! One residual is one membrane-force evaluation and one kernel location (at
//! `X̃`) per cell, two spreadings, one linear fluid solve and two interpolations. Neglecting
//! the kernel's motion, the Jacobian is
//!
//! ```text
//! J = I + Δt N (K + m/Δt²),      N = I(X̃) A S(X̃) (the grid mobility),  K = −∂F/∂X.
//! ```
//!
//! **Preconditioner:** `N ≈ n₀ I`, `n₀` the self-mobility of one vertex (the grid's
//! response at a point to a unit force spread there, `e_d · I A S e_d` averaged over `d`, at
//! the domain centre; three linear solves per time step size), so
//! `P = n₀Δt (D + K)`, `D = 1/(n₀Δt) + m/Δt²` per vertex, applied per cell by the
//! membrane-stiffness solve of [`crate::coupling::precond`] (`K` at `Xⁿ`, compressed springs
//! clamped to zero stiffness: a positive definite, Gauss–Newton-like `P` while the exact
//! Jacobian is used in the Krylov products). The smooth, collective modes of `N` (larger than
//! `n₀` by up to the cell radius over `h`) and the global area and volume terms are left to
//! GMRES; the preconditioner loses its grip as `Δt n₀ K` grows (measured in
//! docs/validation/stiff-capsule.md: Krylov iterations per step against Ca). After
//! convergence one more residual at `Xⁿ⁺¹` gives `(δu, δp)` exactly.

use rayon::prelude::*;

use super::mobility::GridResponse;
use super::{CoupledState, CoupledStepStats, CouplingError, MembraneStep, Work};
use crate::coupling::cell::CellMechanics;
use crate::coupling::newton::{NewtonFailure, NewtonKrylov, Preconditioner};
use crate::coupling::precond::StiffnessPreconditioner;
use crate::coupling::transfer::Transfer;
use crate::field::{Field, MacVector};
use crate::fluid::stepper::FluidSolver;
use crate::grid::{Center, Grid};
use crate::real::{Real, Vec3};

/// The coefficients `(α, β, θ)` of the membrane's time scheme (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Kinematics {
    alpha: Real,
    beta: Real,
    theta: Real,
}

impl Kinematics {
    /// The coefficients of `step` for a step `dt` after one of `dt_prev` (0: none). BDF2 on
    /// a variable step, `ω = Δt/Δtⁿ⁻¹`: `α = ω²/(1 + 2ω)`, `β = (1 + ω)/(1 + 2ω)` (⅓, ⅔ at a
    /// constant step); with no previous step (the initial state) backward Euler with BDF2's
    /// kernel place.
    fn of(step: MembraneStep, dt: Real, dt_prev: Real) -> Self {
        match step {
            MembraneStep::BackwardEuler => Kinematics {
                alpha: 0.0,
                beta: 1.0,
                theta: 0.5,
            },
            MembraneStep::Bdf2 if !(dt_prev > 0.0 && (dt / dt_prev).is_finite()) => Kinematics {
                alpha: 0.0,
                beta: 1.0,
                theta: 1.0,
            },
            MembraneStep::Bdf2 => {
                let w = dt / dt_prev;
                Kinematics {
                    alpha: w * w / (1.0 + 2.0 * w),
                    beta: (1.0 + w) / (1.0 + 2.0 * w),
                    theta: 1.0,
                }
            }
        }
    }
}

/// The workspace of the monolithic solid solve.
#[derive(Debug)]
pub(super) struct Monolithic {
    step: MembraneStep,
    force: MacVector,
    du: MacVector,
    dp: Field<Center>,
    y: Vec<Real>,
    g: Vec<Real>,
    /// The second guess `y_b` and its residual (module docs, "Solve").
    y_alt: Vec<Real>,
    g_alt: Vec<Real>,
    /// `(cell, offset in y)` of the deformable cells.
    blocks: Vec<(usize, usize)>,
    /// The offset in `y` of every cell (rigid cells: unused), so a residual finds a cell's
    /// block without a search.
    offset_of: Vec<usize>,
    /// The grid's point-force response of the current time step size.
    response: GridResponse,
    /// Self-mobility `n₀` of a vertex.
    n0: Real,
    /// The cells' preconditioners while the solve holds them (empty otherwise).
    pcs: Vec<Option<StiffnessPreconditioner>>,
}

/// Block-diagonal preconditioner: one membrane-stiffness solve per deformable cell.
struct BlockPc<'a> {
    blocks: &'a [(usize, usize)],
    local: &'a mut [Option<StiffnessPreconditioner>],
}

impl Preconditioner for BlockPc<'_> {
    fn apply(&mut self, v: &[Real], z: &mut [Real]) {
        for (b, &(_, o)) in self.blocks.iter().enumerate() {
            let end = block_end(self.blocks, b, v.len());
            match self.local[b].as_mut() {
                Some(pc) => pc.apply(&v[o..end], &mut z[o..end]),
                None => z[o..end].copy_from_slice(&v[o..end]),
            }
        }
    }
}

impl Monolithic {
    /// The workspace on `grid` for the deformable cells of `work`.
    pub(super) fn new(
        grid: &Grid,
        work: &[Work],
        cells: &[Box<dyn CellMechanics>],
        step: MembraneStep,
    ) -> Self {
        let mut blocks = Vec::new();
        let mut offset_of = vec![0; work.len()];
        let mut offset = 0;
        for (c, w) in work.iter().enumerate() {
            if !w.rigid {
                offset_of[c] = offset;
                blocks.push((c, offset));
                offset += 3 * cells[c].vertex_count();
            }
        }
        Monolithic {
            step,
            force: MacVector::zeros(grid),
            du: MacVector::zeros(grid),
            dp: Field::zeros(grid),
            y: vec![0.0; offset],
            g: vec![0.0; offset],
            y_alt: vec![0.0; offset],
            g_alt: vec![0.0; offset],
            blocks,
            offset_of,
            response: GridResponse::new(grid),
            n0: 0.0,
            pcs: Vec::new(),
        }
    }

    /// The self-mobility `n₀` of a vertex for `dt` (three linear solves per time step
    /// size).
    fn self_mobility(
        &mut self,
        fluid: &mut FluidSolver,
        transfer: &Transfer,
        dt: Real,
    ) -> Result<Real, CouplingError> {
        if !self.response.is_for(dt) {
            self.response
                .build(fluid, transfer, &mut self.force, &mut self.dp, dt)?;
            self.n0 = self.response.self_mobility(transfer);
            if !(self.n0 > 0.0 && self.n0.is_finite()) {
                return Err(CouplingError::State(format!(
                    "monolithic solid solve: vertex self-mobility {:.3e} is not positive",
                    self.n0
                )));
            }
        }
        Ok(self.n0)
    }

    /// Stage 3 for the deformable cells: `Xⁿ⁺¹`, `Λⁿ⁺¹` into `x_new`, `lambda_new`, and
    /// `uⁿ⁺¹`, `pⁿ⁺¹` into the state (module docs).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn solve(
        &mut self,
        cells: &[Box<dyn CellMechanics>],
        dv: &[Vec<Real>],
        fluid: &mut FluidSolver,
        transfer: &Transfer,
        newton: &mut NewtonKrylov,
        work: &mut [Work],
        state: &mut CoupledState,
        dt: Real,
        h: Real,
        rho_excess: Real,
        stats: &mut CoupledStepStats,
    ) -> Result<(), CouplingError> {
        if self.blocks.is_empty() {
            return Ok(());
        }
        let n0 = self.self_mobility(fluid, transfer, dt)?;
        let kin = Kinematics::of(self.step, dt, state.dt_prev);
        // Initial guess, I(Xⁿ)u* (kept) and the preconditioner per cell.
        for &(c, o) in &self.blocks {
            let cs = &state.cells[c];
            let w = &mut work[c];
            let n = cs.x.len();
            w.size_step_buffers(n);
            w.trial_x.resize(n, Vec3::ZERO);
            w.ju_star.resize(n, Vec3::ZERO);
            transfer.interpolate(&w.st_old, &state.fluid.u, &mut w.ju_star);
            for k in 0..n {
                // (Written so that backward Euler's `α = 0, β = 1` rounds as `Δt I u*/h`.)
                let g =
                    (kin.beta * dt) * w.ju_star[k] / h + (kin.alpha / h) * (cs.x[k] - cs.x_prev[k]);
                self.y[o + 3 * k] = g.x;
                self.y[o + 3 * k + 1] = g.y;
                self.y[o + 3 * k + 2] = g.z;
            }
            if let Some(pc) = w.precond.as_mut() {
                pc.stiffness.clear();
                cells[c].add_stiffness(&cs.x, &mut pc.stiffness);
                for k in 0..n {
                    pc.mass[k] = 1.0 / (n0 * kin.beta * dt) + rho_excess * dv[c][k] / (dt * dt);
                }
                pc.factor();
            }
        }
        let mut pcs = std::mem::take(&mut self.pcs);
        pcs.clear();
        pcs.extend(self.blocks.iter().map(|&(c, _)| work[c].precond.take()));
        let mut y = std::mem::take(&mut self.y);
        let blocks = &self.blocks;
        let offset_of = &self.offset_of;
        let (force, du, dp) = (&mut self.force, &mut self.du, &mut self.dp);
        let cstate: &CoupledState = state;
        let mut eval = |yv: &[Real], g: &mut [Real], work: &mut [Work]| -> Result<(), String> {
            residual(
                cells, dv, fluid, transfer, work, blocks, offset_of, cstate, force, du, dp, dt, h,
                rho_excess, kin, yv, g,
            )
        };
        // The second guess per cell, then the better of the two per cell.
        let mut y_alt = std::mem::take(&mut self.y_alt);
        let mut g0 = std::mem::take(&mut self.g);
        let mut g_alt = std::mem::take(&mut self.g_alt);
        for (b, &(c, o)) in blocks.iter().enumerate() {
            let end = block_end(blocks, b, y.len());
            if !rigid_guess(
                &cstate.cells[c].x,
                cells[c].reference_vertex_areas(),
                &y[o..end],
                h,
                &mut y_alt[o..end],
            ) {
                y_alt[o..end].copy_from_slice(&y[o..end]);
            }
        }
        let ok_a = eval(&y, &mut g0, work).is_ok();
        let ok_b = eval(&y_alt, &mut g_alt, work).is_ok();
        let mut chose = [false; 2];
        for (b, &(_, o)) in blocks.iter().enumerate() {
            let end = block_end(blocks, b, y.len());
            let worst = |g: &[Real], ok: bool| {
                let m = max_abs(g);
                if ok && m.is_finite() {
                    m
                } else {
                    Real::INFINITY
                }
            };
            let take_b = worst(&g_alt[o..end], ok_b) < worst(&g0[o..end], ok_a);
            if take_b {
                y[o..end].copy_from_slice(&y_alt[o..end]);
                g0[o..end].copy_from_slice(&g_alt[o..end]);
            }
            chose[take_b as usize] = true;
        }
        stats.residual_evaluations += 2;
        // Newton may start from the known residual when it is that of the whole guess.
        let known = (ok_a || ok_b) && !(chose[0] && chose[1]) && (!chose[0] || ok_a);
        let solved = {
            let mut pc = BlockPc {
                blocks,
                local: &mut pcs,
            };
            let first = if known {
                newton.solve_from(|yv, g| eval(yv, g, work), &mut pc, &mut y, &g0)
            } else {
                newton.solve(|yv, g| eval(yv, g, work), &mut pc, &mut y)
            };
            match first {
                // The fluid-following guess (the explicit IB step) can overshoot so far
                // that the membrane force is not defined there (a spring past its maximal
                // extension): start again from Xⁿ, where it is.
                Err(NewtonFailure::InitialResidual(_)) => {
                    y.iter_mut().for_each(|v| *v = 0.0);
                    newton.solve(|yv, g| eval(yv, g, work), &mut pc, &mut y)
                }
                other => other,
            }
        };
        for (&(c, _), pc) in blocks.iter().zip(pcs.iter_mut()) {
            work[c].precond = pc.take();
        }
        self.pcs = pcs;
        self.y_alt = y_alt;
        self.g = g0;
        self.g_alt = g_alt;
        let ns = match solved {
            Ok(ns) => ns,
            Err(failure) => {
                self.y = y;
                // The cell and vertex with the largest residual at the last iterate.
                let g = newton.last_residual();
                let (mut cell, mut vertex, mut res) = (blocks[0].0, 0, 0.0);
                for (b, &(c, o)) in blocks.iter().enumerate() {
                    let end = block_end(blocks, b, g.len());
                    for (k, r) in g[o..end].chunks(3).enumerate() {
                        let m = r.iter().fold(0.0, |a: Real, b| a.max(b.abs()));
                        if m > res || !m.is_finite() {
                            (cell, vertex, res) = (c, k, m);
                        }
                    }
                }
                return Err(CouplingError::Newton {
                    cell,
                    failure,
                    vertex,
                    residual: res,
                });
            }
        };
        // The response at the solution: uⁿ⁺¹ = u* + δu, pⁿ⁺¹ += δp, Λⁿ⁺¹ = Λ(Xⁿ⁺¹).
        let last = residual(
            cells,
            dv,
            fluid,
            transfer,
            work,
            blocks,
            offset_of,
            state,
            &mut self.force,
            &mut self.du,
            &mut self.dp,
            dt,
            h,
            rho_excess,
            kin,
            &y,
            &mut self.g,
        );
        self.y = y;
        last.map_err(|e| CouplingError::State(format!("monolithic solid step: {e}")))?;
        add_into(&mut state.fluid.u, &self.du);
        add_data(state.fluid.p.data_mut(), self.dp.data());
        fluid.prepare(&mut state.fluid);
        for &(c, o) in &self.blocks {
            let cs = &state.cells[c];
            let w = &mut work[c];
            for k in 0..cs.x.len() {
                w.x_new[k] = cs.x[k]
                    + h * Vec3::new(
                        self.y[o + 3 * k],
                        self.y[o + 3 * k + 1],
                        self.y[o + 3 * k + 2],
                    );
            }
        }
        stats.newton_iterations = ns.newton_iterations;
        stats.newton_history = ns.history;
        stats.krylov_iterations += ns.krylov_iterations;
        stats.residual_evaluations += ns.residual_evaluations + 1;
        Ok(())
    }
}

/// The end in `y` (of length `len`) of block `b` of `blocks` (`(cell, offset)`, by offset).
fn block_end(blocks: &[(usize, usize)], b: usize, len: usize) -> usize {
    blocks.get(b + 1).map(|&(_, o)| o).unwrap_or(len)
}

/// `max_i |g_i|` (NaN counts as infinite).
fn max_abs(g: &[Real]) -> Real {
    g.iter().fold(0.0, |m: Real, v| {
        if v.is_nan() {
            Real::INFINITY
        } else {
            m.max(v.abs())
        }
    })
}

/// The second guess `y_b` of the module docs for one cell into `yb`: the rigid motion
/// fitted to the displacement `h ya` of the vertices `x` (weights `area`), applied as a
/// finite motion. `false` (and `yb` untouched) when the fit is singular.
fn rigid_guess(x: &[Vec3], area: &[Real], ya: &[Real], h: Real, yb: &mut [Real]) -> bool {
    use glam::{DMat3, DQuat};
    let n = x.len();
    if n < 3 || ya.len() != 3 * n || yb.len() != 3 * n {
        return false;
    }
    let w = |k: usize| area.get(k).copied().filter(|a| *a > 0.0).unwrap_or(1.0);
    let d = |k: usize| h * Vec3::new(ya[3 * k], ya[3 * k + 1], ya[3 * k + 2]);
    let (mut wsum, mut c, mut u) = (0.0, Vec3::ZERO, Vec3::ZERO);
    for k in 0..n {
        wsum += w(k);
        c += w(k) * x[k];
        u += w(k) * d(k);
    }
    c /= wsum;
    u /= wsum;
    let (mut m, mut l) = (DMat3::ZERO, Vec3::ZERO);
    for k in 0..n {
        let r = x[k] - c;
        m += w(k)
            * (DMat3::from_diagonal(Vec3::splat(r.length_squared()))
                - DMat3::from_cols(r * r.x, r * r.y, r * r.z));
        l += w(k) * r.cross(d(k) - u);
    }
    let scale = m.x_axis.x + m.y_axis.y + m.z_axis.z;
    if !(m.determinant() > 1e-9 * scale.powi(3)) {
        return false;
    }
    let phi = m.inverse() * l;
    if !phi.is_finite() {
        return false;
    }
    let rot = DMat3::from_quat(DQuat::from_scaled_axis(phi));
    for k in 0..n {
        let dk = (c + u + rot * (x[k] - c) - x[k]) / h;
        yb[3 * k] = dk.x;
        yb[3 * k + 1] = dk.y;
        yb[3 * k + 2] = dk.z;
    }
    true
}

/// `u += δu` over the stored faces (ghosts included: both have theirs filled).
fn add_into(u: &mut MacVector, du: &MacVector) {
    add_data(u.x.data_mut(), du.x.data());
    add_data(u.y.data_mut(), du.y.data());
    add_data(u.z.data_mut(), du.z.data());
}

/// `a += b` element-wise (same layout), in parallel chunks.
fn add_data(a: &mut [Real], b: &[Real]) {
    a.par_chunks_mut(1 << 14)
        .zip(b.par_chunks(1 << 14))
        .for_each(|(p, q)| p.iter_mut().zip(q).for_each(|(x, y)| *x += *y));
}

/// `G(y)` of the module docs into `g`; leaves `Λ(X)` in `lambda_new`, `δu`, `δp` of this
/// `y` in `du`, `dp`.
#[allow(clippy::too_many_arguments)]
fn residual(
    cells: &[Box<dyn CellMechanics>],
    dv: &[Vec<Real>],
    fluid: &mut FluidSolver,
    transfer: &Transfer,
    work: &mut [Work],
    blocks: &[(usize, usize)],
    offset_of: &[usize],
    state: &CoupledState,
    force: &mut MacVector,
    du: &mut MacVector,
    dp: &mut Field<Center>,
    dt: Real,
    h: Real,
    rho_excess: Real,
    kin: Kinematics,
    y: &[Real],
    g: &mut [Real],
) -> Result<(), String> {
    // Per cell in parallel: X = Xⁿ + h y, the kernel's place X̃ = Xⁿ + θ h y (in `x_new`) and its
    // kernel weights (in `st_trial`), Λ(X) (in `lambda_new`) and −Λ* (in `force`).
    let bad: Option<(usize, String)> = work
        .par_iter_mut()
        .enumerate()
        .filter(|(_, w)| !w.rigid)
        .filter_map(|(c, w)| {
            let o = offset_of[c];
            let cs = &state.cells[c];
            let n = cs.x.len();
            for k in 0..n {
                let d = h * Vec3::new(y[o + 3 * k], y[o + 3 * k + 1], y[o + 3 * k + 2]);
                w.trial_x[k] = cs.x[k] + d;
                w.x_new[k] = cs.x[k] + kin.theta * d;
            }
            if let Err(e) = transfer.locate(&w.x_new, &mut w.st_trial) {
                return Some((c, format!("midpoint: {e}")));
            }
            w.lambda_new.copy_from_slice(&w.active);
            cells[c].add_forces(&w.trial_x, &mut w.lambda_new);
            for k in 0..n {
                let m = rho_excess * dv[c][k];
                let inertia = m * (w.trial_x[k] - 2.0 * cs.x[k] + cs.x_prev[k]) / (dt * dt);
                w.lambda_new[k] -= inertia;
                w.force[k] = -w.lambda_star[k];
            }
            w.lambda_new
                .iter()
                .position(|v| !v.is_finite())
                .map(|k| (c, format!("non-finite membrane force at vertex {k}")))
        })
        .min_by_key(|(c, _)| *c);
    if let Some((c, why)) = bad {
        return Err(format!("cell {c}: {why}"));
    }
    // The force of the step is S(X̃)Λ(X); the fluid step already carried S(Xⁿ)Λ*.
    {
        let work: &[Work] = work;
        transfer.spread_sets(
            2 * blocks.len(),
            |i| {
                let w = &work[blocks[i / 2].0];
                if i % 2 == 0 {
                    (&w.st_trial, w.lambda_new.as_slice())
                } else {
                    (&w.st_old, w.force.as_slice())
                }
            },
            force,
        );
    }
    let solved = fluid.linear_response(force, dt, du, dp);
    {
        let work: &[Work] = work;
        transfer.clear_touched_sets(
            2 * blocks.len(),
            |i| {
                let w = &work[blocks[i / 2].0];
                if i % 2 == 0 {
                    &w.st_trial
                } else {
                    &w.st_old
                }
            },
            force,
        );
    }
    solved.map_err(|e| format!("linear fluid response: {e}"))?;
    for &(c, o) in blocks {
        let w = &mut work[c];
        transfer.interpolate(&w.st_trial, &state.fluid.u, &mut w.ju_star);
        transfer.interpolate(&w.st_trial, du, &mut w.ju);
        let xs = &state.cells[c];
        for k in 0..w.ju.len() {
            let r = (kin.beta * dt / h) * (w.ju_star[k] + w.ju[k])
                + (kin.alpha / h) * (xs.x[k] - xs.x_prev[k]);
            g[o + 3 * k] = y[o + 3 * k] - r.x;
            g[o + 3 * k + 1] = y[o + 3 * k + 1] - r.y;
            g[o + 3 * k + 2] = y[o + 3 * k + 2] - r.z;
        }
    }
    Ok(())
}
