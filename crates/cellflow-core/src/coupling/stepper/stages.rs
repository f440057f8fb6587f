//! The coupled step as a sequence of named stages (`ARCHITECTURE.md`, "Data flow of one
//! coupled step"):
//!
//! | stage | function | what it does |
//! |---|---|---|
//! | 1 | [`CoupledSolver::predict`] | contact at `Xⁿ`; per cell the predictor nodal force (IB: `F(Xⁿ) + F^a + F^c`, plus the lagged implicit membrane-viscosity force `F_vⁿ` from `I(Xⁿ)uⁿ` where a cell has one; DLM: `Λ*`), kernel weights at `Xⁿ`, active point forces; all spread onto the face force |
//! | 1b | [`CoupledSolver::predict_rigid`] | rigid cells: pose and constraint points at `Xⁿ`, their kernel weights; the multiplier's first guess `Λ_g` (extrapolated from the state's `Λⁿ`, `Λⁿ⁻¹`) spread onto the face force |
//! | 1c | [`CoupledSolver::update_viscosity`] | with interior viscosities: the cells' viscosity-ratio field at `Xⁿ` on stage 1's kernel weights (indicator: spread `−(λ − 1) n dA`, one Poisson solve), handed to the fluid's viscous stage |
//! | 2 | [`CoupledSolver::advance_fluid`] | the projection step with that force → `u*`, `pⁿ⁺¹`; the force field cleared where written |
//! | 2b | [`CoupledSolver::constrain_rigid`] | rigid cells: `ΔΛ = Λⁿ⁺¹ − Λ_g`, `(U, ω)` from the rigid-body constraint, `u ← u* + A S ΔΛ`, `Xⁿ⁺¹` rigidly (`rigid_constraint.rs`) |
//! | 3 | [`CoupledSolver::solve_solid`] | `Xⁿ⁺¹` and `Λⁿ⁺¹`: IB moves with `I(Xⁿ)u*`, DLM solves `G(X) = 0` by Newton–Krylov |
//! | 4 | [`CoupledSolver::correct`] | displacement check; DLM: `uⁿ⁺¹ = u* + Δt S(Xⁿ⁺¹)(Λⁿ⁺¹ − Λ*)` |
//! | 5 | [`CoupledSolver::finish`] | slip `‖U − I(Xⁿ⁺¹)uⁿ⁺¹‖/‖U‖`, commit `Xⁿ⁺¹`, `Λⁿ⁺¹` (rigid cells: at their constraint points), stencils |
//!
//! The scheme is dispatched once per stage: the predictor rule ([`Predictor`]) in stage 1,
//! the solid rule in stage 3, the correction in stage 4. The equations are in the parent
//! module's documentation.

use std::time::Instant;

use rayon::prelude::*;

use super::{max_disp, CoupledSolver, CoupledState, CoupledStepStats, CouplingError, Work};
use crate::coupling::newton::{Identity, Preconditioner};
use crate::coupling::{CouplingScheme, FluidResponse};
use crate::real::{Real, Vec3};

/// How stage 1 forms the nodal force spread at `Xⁿ`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Predictor {
    /// Explicit IB: the membrane force `F(Xⁿ)` plus the active and contact forces.
    ElasticForce,
    /// DLM-IE: `Λ* = 2Λⁿ − Λⁿ⁻¹`.
    Extrapolated,
    /// `Λ* = Λⁿ` (the literal scheme, or DLM-IE without extrapolation).
    Lagged,
    /// Nothing at the vertices: a rigid cell's multiplier lives on its constraint points
    /// (its first guess spread in stage 1b, the rest found in stage 2b).
    Zero,
}

impl Predictor {
    fn of(scheme: CouplingScheme, extrapolate: bool) -> Predictor {
        match scheme {
            CouplingScheme::Ib => Predictor::ElasticForce,
            _ if extrapolate => Predictor::Extrapolated,
            _ => Predictor::Lagged,
        }
    }
}

/// How stage 3 finds `Xⁿ⁺¹` of the deformable cells (and stage 4 corrects the fluid).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SolidRule {
    /// Explicit IB: move with `I(Xⁿ)u*`; no correction.
    MoveWithFluid,
    /// DLM with the fictitious-mass response (`lagged`: the literal scheme's multiplier);
    /// stage 4 spreads the correction `Δt S(Xⁿ⁺¹)(Λⁿ⁺¹ − Λ*)`.
    Dlm { lagged: bool },
    /// DLM with the fluid's full linear response inside the solve (`monolithic.rs`), which
    /// writes `uⁿ⁺¹` itself.
    Monolithic,
}

impl SolidRule {
    fn of(params: &crate::coupling::CouplingParams) -> SolidRule {
        match (params.scheme, params.fluid_response) {
            (CouplingScheme::Ib, _) => SolidRule::MoveWithFluid,
            (CouplingScheme::DlmIe, FluidResponse::Full) => SolidRule::Monolithic,
            (CouplingScheme::DlmIe, FluidResponse::Mass) => SolidRule::Dlm { lagged: false },
            (CouplingScheme::DlmPaper, _) => SolidRule::Dlm { lagged: true },
        }
    }
}

impl CoupledSolver {
    /// Advances the state by `dt`. On error the state holds a partial step: keep a copy (or
    /// a checkpoint) to roll back.
    pub fn step(
        &mut self,
        state: &mut CoupledState,
        dt: Real,
    ) -> Result<CoupledStepStats, CouplingError> {
        if state.cells.len() != self.cells.len() {
            return Err(CouplingError::State(
                "cell count differs from the solver".into(),
            ));
        }
        let mut stats = CoupledStepStats::default();
        let t0 = Instant::now();
        self.predict(state, &mut stats)?;
        self.predict_rigid(state, dt)?;
        self.update_viscosity(state)?;
        let t_predict = t0.elapsed().as_secs_f64();
        let t_clear = self.advance_fluid(state, dt, &mut stats)?;
        let t2 = Instant::now();
        self.constrain_rigid(state, dt, &mut stats)?;
        stats.rigid_seconds = t2.elapsed().as_secs_f64();
        self.solve_solid(state, dt, &mut stats)?;
        stats.seconds[1] = t2.elapsed().as_secs_f64();
        let t3 = Instant::now();
        self.correct(state, dt, &mut stats)?;
        self.finish(state, dt, &mut stats)?;
        stats.seconds[2] = t_predict + t_clear + t3.elapsed().as_secs_f64();
        Ok(stats)
    }

    /// Stage 1: the predictor nodal forces at `Xⁿ`, their kernel weights, the active point
    /// forces, all spread onto `self.forcing`; the net force and torque handed to the fluid.
    fn predict(
        &mut self,
        state: &CoupledState,
        stats: &mut CoupledStepStats,
    ) -> Result<(), CouplingError> {
        let rule = Predictor::of(self.params.scheme, self.params.extrapolate);
        let spread_active = rule == Predictor::ElasticForce;
        if self.forcing_dirty {
            self.forcing.clear();
        }
        self.forcing_dirty = true;
        if let Some(ct) = self.contact.as_mut() {
            let tc = Instant::now();
            stats.contact = ct.evaluate(state.cells.iter().map(|c| c.x.as_slice()));
            stats.contact_seconds = tc.elapsed().as_secs_f64();
        }
        // Per-cell work with no shared output, in parallel over the cells (each cell's
        // result is computed by one task, so it does not depend on the thread count): the
        // predictor force, the active forcing, the kernel weights at Xⁿ and the cell's share
        // of the net force and torque.
        {
            let mechs = &self.cells;
            let forcings = &self.forcings;
            let transfer = &self.transfer;
            let contact = self.contact.as_ref();
            let u = &state.fluid.u;
            self.work
                .par_iter_mut()
                .zip(state.cells.par_iter())
                .zip(mechs.par_iter().zip(forcings.par_iter()))
                .enumerate()
                .for_each(|(c, ((w, cs), (mech, forcing)))| {
                    let n = cs.x.len();
                    w.lambda_star.resize(n, Vec3::ZERO);
                    // A rigid cell's forces reach the fluid through the multiplier at its
                    // constraint points (stage 2b); its active forces are loads on it.
                    let (rule, spread_active) = if w.rigid {
                        (Predictor::Zero, false)
                    } else {
                        (rule, spread_active)
                    };
                    match rule {
                        Predictor::ElasticForce => {
                            w.lambda_star.iter_mut().for_each(|v| *v = Vec3::ZERO);
                            mech.add_forces(&cs.x, &mut w.lambda_star);
                        }
                        Predictor::Extrapolated => {
                            for k in 0..n {
                                w.lambda_star[k] = 2.0 * cs.lambda[k] - cs.lambda_prev[k];
                            }
                        }
                        Predictor::Lagged => w.lambda_star.copy_from_slice(&cs.lambda),
                        Predictor::Zero => w.lambda_star.iter_mut().for_each(|v| *v = Vec3::ZERO),
                    }
                    // Active forcing at Xⁿ: IB spreads it with the membrane force; DLM adds
                    // it to the solid equation (stage 3) and its multiplier carries it.
                    w.active.resize(n, Vec3::ZERO);
                    w.active.iter_mut().for_each(|v| *v = Vec3::ZERO);
                    w.forced = false;
                    if let Some(fa) = forcing {
                        fa.evaluate(&cs.x, &mut w.active, &mut w.points, &mut w.point_forces);
                        if spread_active {
                            for (l, a) in w.lambda_star.iter_mut().zip(&w.active) {
                                *l += *a;
                            }
                        }
                        w.forced = true;
                    }
                    // Contact at Xⁿ: the same treatment as the active nodal forces.
                    if let Some(ct) = contact {
                        let fc = ct.forces(c);
                        for (a, f) in w.active.iter_mut().zip(fc) {
                            *a += *f;
                        }
                        if spread_active {
                            for (l, f) in w.lambda_star.iter_mut().zip(fc) {
                                *l += *f;
                            }
                        }
                    }
                    // The last step located Xⁿ⁺¹ = these positions: reuse its stencils if
                    // the state was not changed since (the stencils depend on x alone).
                    let reuse = std::mem::take(&mut w.st_old_is_x_new) && w.x_new == cs.x;
                    w.located = if reuse {
                        None
                    } else {
                        transfer.locate(&cs.x, &mut w.st_old).err()
                    };
                    // The membrane viscosity (IB): F_vⁿ from Uⁿ = I(Xⁿ)uⁿ and F_vⁿ⁻¹,
                    // spread with the elastic force (`membrane_viscosity.rs`).
                    w.viscous_error = None;
                    w.viscous_dissipation = 0.0;
                    if let (Some(vm), Predictor::ElasticForce, None, Some(tris)) =
                        (w.viscous, rule, &w.located, mech.triangles())
                    {
                        w.ju.resize(n, Vec3::ZERO);
                        w.viscous_force.resize(n, Vec3::ZERO);
                        transfer.interpolate(&w.st_old, u, &mut w.ju);
                        match vm.force(
                            tris,
                            &cs.x,
                            &w.ju,
                            &cs.viscous,
                            &mut w.viscous_force,
                            &mut w.viscous_work,
                        ) {
                            Ok(()) => {
                                for (l, f) in w.lambda_star.iter_mut().zip(&w.viscous_force) {
                                    *l += *f;
                                }
                                w.viscous_dissipation =
                                    vm.dissipation(tris, &w.ju, &w.viscous_work);
                            }
                            Err(e) => w.viscous_error = Some(e),
                        }
                    }
                    w.non_finite = w.lambda_star.iter().position(|v| !v.is_finite());
                    let (mut fsum, mut tsum) = (Vec3::ZERO, Vec3::ZERO);
                    for (p, l) in cs.x.iter().zip(&w.lambda_star) {
                        fsum += *l;
                        tsum += p.cross(*l);
                    }
                    w.net = (fsum, tsum);
                });
        }
        // Failures in cell order; the active point forces located; the net force and
        // torque summed in cell order.
        for c in 0..state.cells.len() {
            let w = &mut self.work[c];
            if let Some(k) = w.non_finite {
                return Err(CouplingError::NonFinite {
                    cell: c,
                    vertex: k,
                    quantity: "membrane force",
                });
            }
            if let Some(error) = w.located.take() {
                return Err(CouplingError::Placement { cell: c, error });
            }
            if let Some(error) = w.viscous_error.take() {
                return Err(CouplingError::MembraneViscosity { cell: c, error });
            }
            stats.membrane_dissipation += w.viscous_dissipation;
            stats.net_force += w.net.0;
            stats.net_torque += w.net.1;
            if w.forced {
                if let Some(k) = w.point_forces.iter().position(|v| !v.is_finite()) {
                    return Err(CouplingError::NonFinite {
                        cell: c,
                        vertex: k,
                        quantity: "active point force",
                    });
                }
                self.transfer
                    .locate(&w.points, &mut w.st_points)
                    .map_err(|error| CouplingError::ForcingPlacement { cell: c, error })?;
                for (p, g) in w.points.iter().zip(&w.point_forces) {
                    stats.net_force += *g;
                    stats.net_torque += p.cross(*g);
                }
            } else {
                w.st_points.clear();
            }
        }
        // All cells' nodal forces and point forces onto the grid in one slab-coloured
        // parallel pass (set 2c: cell c's vertices, set 2c + 1: its active points).
        let work = &self.work;
        self.transfer.spread_sets(
            2 * work.len(),
            |i| {
                let w = &work[i / 2];
                if i % 2 == 0 {
                    (&w.st_old, w.lambda_star.as_slice())
                } else {
                    (&w.st_points, &w.point_forces[..w.st_points.len()])
                }
            },
            &mut self.forcing,
        );
        Ok(())
    }

    /// Stage 1b: the rigid cells' constraint points at `Xⁿ` and the first guess of their
    /// multiplier, spread onto `self.forcing` (none: nothing to do).
    fn predict_rigid(&mut self, state: &CoupledState, dt: Real) -> Result<(), CouplingError> {
        let Some(rc) = self.rigid.as_mut() else {
            return Ok(());
        };
        rc.predict(
            &self.cells,
            state,
            &self.transfer,
            &self.work,
            &mut self.forcing,
            dt,
        )
    }

    /// Stage 2: the fluid step with the spread force, then the force field cleared where it
    /// was written. Returns the seconds spent clearing (part of the transfer time).
    fn advance_fluid(
        &mut self,
        state: &mut CoupledState,
        dt: Real,
        stats: &mut CoupledStepStats,
    ) -> Result<Real, CouplingError> {
        let t1 = Instant::now();
        stats.fluid = self.fluid.step(&mut state.fluid, Some(&self.forcing), dt)?;
        stats.seconds[0] = t1.elapsed().as_secs_f64();
        let t_clear = Instant::now();
        // The forcing is written by spreading alone (ghost and wall faces stay zero): zero
        // the faces the stencils touched, or the whole field when that is fewer writes.
        let touched: usize = self
            .work
            .iter()
            .map(|w| w.st_old.len() + w.st_points.len())
            .sum::<usize>()
            .saturating_add(self.rigid.as_ref().map_or(0, |r| r.stencil_count()))
            * 3
            * 64;
        let stored =
            self.forcing.x.data().len() + self.forcing.y.data().len() + self.forcing.z.data().len();
        if touched > stored / 2 {
            for d in [
                self.forcing.x.data_mut(),
                self.forcing.y.data_mut(),
                self.forcing.z.data_mut(),
            ] {
                d.par_chunks_mut(1 << 15).for_each(|c| c.fill(0.0));
            }
        } else {
            let work = &self.work;
            self.transfer.clear_touched_sets(
                2 * work.len(),
                |i| {
                    let w = &work[i / 2];
                    if i % 2 == 0 {
                        &w.st_old
                    } else {
                        &w.st_points
                    }
                },
                &mut self.forcing,
            );
            if let Some(rc) = self.rigid.as_ref() {
                rc.clear_guess(&self.transfer, &mut self.forcing);
            }
        }
        self.forcing_dirty = false;
        Ok(t_clear.elapsed().as_secs_f64())
    }

    /// Stage 2b: the rigid-body constraint of all rigid cells (none: nothing to do).
    fn constrain_rigid(
        &mut self,
        state: &mut CoupledState,
        dt: Real,
        stats: &mut CoupledStepStats,
    ) -> Result<(), CouplingError> {
        let Some(rc) = self.rigid.as_mut() else {
            return Ok(());
        };
        rc.solve(
            &self.cells,
            &mut self.fluid,
            &self.transfer,
            &mut self.work,
            state,
            dt,
            stats,
        )
    }

    /// Stage 3: the new positions `Xⁿ⁺¹` and multipliers `Λⁿ⁺¹` of every deformable cell.
    fn solve_solid(
        &mut self,
        state: &mut CoupledState,
        dt: Real,
        stats: &mut CoupledStepStats,
    ) -> Result<(), CouplingError> {
        match SolidRule::of(&self.params) {
            SolidRule::MoveWithFluid => {
                self.move_with_fluid(state, dt);
                Ok(())
            }
            SolidRule::Dlm { lagged } => self.solve_dlm(state, dt, lagged, stats),
            SolidRule::Monolithic => {
                let Some(mono) = self.monolithic.as_mut() else {
                    return Err(CouplingError::State(
                        "monolithic solid solve without its workspace".into(),
                    ));
                };
                mono.solve(
                    &self.cells,
                    &self.dv,
                    &mut self.fluid,
                    &self.transfer,
                    &mut self.newton,
                    &mut self.work,
                    state,
                    dt,
                    self.h,
                    self.params.density_ratio - 1.0,
                    stats,
                )
            }
        }
    }

    /// Explicit IB: `Xⁿ⁺¹ = Xⁿ + Δt I(Xⁿ)u*`, `Λⁿ⁺¹` = the spread force; parallel over cells.
    fn move_with_fluid(&mut self, state: &CoupledState, dt: Real) {
        let transfer = &self.transfer;
        let u = &state.fluid.u;
        self.work
            .par_iter_mut()
            .zip(state.cells.par_iter())
            .filter(|(w, _)| !w.rigid)
            .for_each(|(w, cs)| {
                let n = cs.x.len();
                w.size_step_buffers(n);
                transfer.interpolate(&w.st_old, u, &mut w.ju);
                for k in 0..n {
                    w.x_new[k] = cs.x[k] + dt * w.ju[k];
                }
                w.lambda_new.copy_from_slice(&w.lambda_star);
            });
    }

    /// DLM: per cell, Newton–Krylov on `G(X) = 0` (implicit multiplier, or the lagged one of
    /// the literal scheme), then `Λⁿ⁺¹ = Λ(Xⁿ⁺¹)` with the stencils at `Xⁿ⁺¹` in `st_trial`.
    fn solve_dlm(
        &mut self,
        state: &CoupledState,
        dt: Real,
        lagged: bool,
        stats: &mut CoupledStepStats,
    ) -> Result<(), CouplingError> {
        let h = self.h;
        for c in 0..self.cells.len() {
            if self.work[c].rigid {
                continue;
            }
            let cs = &state.cells[c];
            let w = &mut self.work[c];
            let n = cs.x.len();
            w.size_step_buffers(n);
            w.trial_x.resize(n, Vec3::ZERO);
            let u = &state.fluid.u;
            let dv = &self.dv[c];
            let rho_excess = self.params.density_ratio - 1.0;
            let mech = &*self.cells[c];
            let transfer = &self.transfer;
            // Initial guess: follow the predicted fluid, y = Δt I(Xⁿ)u*/h.
            transfer.interpolate(&w.st_old, u, &mut w.ju);
            w.y.resize(3 * n, 0.0);
            for k in 0..n {
                let g = dt * w.ju[k] / h;
                w.y[3 * k] = g.x;
                w.y[3 * k + 1] = g.y;
                w.y[3 * k + 2] = g.z;
            }
            // Preconditioner: I + D⁻¹K(Xⁿ), D = (m + M)/Δt² (literal scheme: m/Δt²).
            if let Some(pc) = w.precond.as_mut() {
                pc.stiffness.clear();
                mech.add_stiffness(&cs.x, &mut pc.stiffness);
                for k in 0..n {
                    let m = rho_excess * dv[k];
                    let mass = if lagged { m } else { m + dv[k] };
                    pc.mass[k] = mass / (dt * dt);
                }
                pc.factor();
            }
            let Work {
                st_trial,
                trial_x,
                ju,
                force,
                lambda_star,
                y,
                precond,
                active,
                ..
            } = &mut *w;
            let active: &[Vec3] = active;
            let lambda_star: &[Vec3] = lambda_star;
            let lambda_n = &cs.lambda;
            let residual = |yv: &[Real], g: &mut [Real]| -> Result<(), String> {
                for k in 0..n {
                    trial_x[k] = cs.x[k] + h * Vec3::new(yv[3 * k], yv[3 * k + 1], yv[3 * k + 2]);
                }
                transfer
                    .locate(trial_x, st_trial)
                    .map_err(|e| e.to_string())?;
                transfer.interpolate(st_trial, u, ju);
                force.copy_from_slice(active);
                mech.add_forces(trial_x, force);
                for k in 0..n {
                    let m = rho_excess * dv[k];
                    let big_m = dv[k];
                    let x = trial_x[k];
                    let inertia = m * (x - 2.0 * cs.x[k] + cs.x_prev[k]) / (dt * dt);
                    let gk = if lagged {
                        (inertia - force[k] + lambda_n[k]) * (dt * dt / (m * h))
                    } else {
                        let lam = lambda_star[k] + big_m * ((x - cs.x[k]) / dt - ju[k]) / dt;
                        (inertia - force[k] + lam) * (dt * dt / ((m + big_m) * h))
                    };
                    if !gk.is_finite() {
                        return Err(format!("non-finite residual at vertex {k}"));
                    }
                    g[3 * k] = gk.x;
                    g[3 * k + 1] = gk.y;
                    g[3 * k + 2] = gk.z;
                }
                Ok(())
            };
            let mut identity = Identity;
            let pc: &mut dyn Preconditioner = match precond.as_mut() {
                Some(p) => p,
                None => &mut identity,
            };
            let ns = match self.newton.solve(residual, pc, y) {
                Ok(ns) => ns,
                Err(failure) => {
                    let g = self.newton.last_residual();
                    let (mut vertex, mut residual) = (0, 0.0);
                    for (k, r) in g.chunks(3).enumerate() {
                        let m = r.iter().fold(0.0, |a: Real, b| a.max(b.abs()));
                        if m > residual || !m.is_finite() {
                            (vertex, residual) = (k, m);
                        }
                    }
                    return Err(CouplingError::Newton {
                        cell: c,
                        failure,
                        vertex,
                        residual,
                    });
                }
            };
            if ns.newton_iterations >= stats.newton_iterations {
                stats.newton_iterations = ns.newton_iterations;
                stats.newton_history = ns.history;
            }
            stats.krylov_iterations += ns.krylov_iterations;
            stats.residual_evaluations += ns.residual_evaluations;
            // Final positions and multiplier from the converged y.
            for k in 0..n {
                w.x_new[k] = cs.x[k] + h * Vec3::new(w.y[3 * k], w.y[3 * k + 1], w.y[3 * k + 2]);
            }
            self.transfer
                .locate(&w.x_new, &mut w.st_trial)
                .map_err(|error| CouplingError::Placement { cell: c, error })?;
            self.transfer.interpolate(&w.st_trial, u, &mut w.ju);
            for k in 0..n {
                w.lambda_new[k] =
                    w.lambda_star[k] + dv[k] * ((w.x_new[k] - cs.x[k]) / dt - w.ju[k]) / dt;
            }
        }
        Ok(())
    }

    /// Stage 4: the displacement check (every scheme) and the DLM velocity correction
    /// `uⁿ⁺¹ = u* + Δt S(Xⁿ⁺¹)(Λⁿ⁺¹ − Λ*)`, spread straight into `u` (ρ = 1).
    fn correct(
        &mut self,
        state: &mut CoupledState,
        dt: Real,
        stats: &mut CoupledStepStats,
    ) -> Result<(), CouplingError> {
        let h = self.h;
        for (c, cs) in state.cells.iter().enumerate() {
            let w = &self.work[c];
            let (k, d) = max_disp(&w.x_new, &cs.x, h);
            if !d.is_finite() || d > self.params.max_displacement {
                return Err(if d.is_finite() {
                    CouplingError::Displacement {
                        cell: c,
                        rigid: self.cells[c].rigid().is_some(),
                        vertex: k,
                        moved: d,
                        limit: self.params.max_displacement,
                    }
                } else {
                    CouplingError::NonFinite {
                        cell: c,
                        vertex: k,
                        quantity: "position",
                    }
                });
            }
            stats.max_displacement = stats.max_displacement.max(d);
        }
        match SolidRule::of(&self.params) {
            // IB moved with uⁿ⁺¹ = u*; the monolithic solve wrote uⁿ⁺¹ itself.
            SolidRule::MoveWithFluid | SolidRule::Monolithic => {}
            SolidRule::Dlm { .. } => {
                // st_trial holds the stencils at Xⁿ⁺¹ (located after the solve); all cells
                // in one slab-coloured pass.
                self.work.par_iter_mut().filter(|w| !w.rigid).for_each(|w| {
                    for k in 0..w.lambda_new.len() {
                        w.force[k] = dt * (w.lambda_new[k] - w.lambda_star[k]);
                    }
                });
                // Rigid cells' fluid correction was made in stage 2b.
                let work = &self.work;
                let none = &self.no_stencils;
                self.transfer.spread_sets(
                    work.len(),
                    |c| {
                        if work[c].rigid {
                            (none, &[][..])
                        } else {
                            (&work[c].st_trial, work[c].force.as_slice())
                        }
                    },
                    &mut state.fluid.u,
                );
                self.fluid.prepare(&mut state.fluid);
            }
        }
        Ok(())
    }

    /// Stage 5: the slip (per cell in parallel, summed in cell order) and the commit of
    /// `Xⁿ⁺¹`, `Λⁿ⁺¹` and the stencils at `Xⁿ⁺¹` (the next step's `Xⁿ`).
    fn finish(
        &mut self,
        state: &mut CoupledState,
        dt: Real,
        stats: &mut CoupledStepStats,
    ) -> Result<(), CouplingError> {
        // DLM located Xⁿ⁺¹ after its solve; IB, the monolithic solve and the rigid
        // constraint have not yet.
        let locate_new = !matches!(SolidRule::of(&self.params), SolidRule::Dlm { .. });
        {
            let transfer = &self.transfer;
            let u = &state.fluid.u;
            self.work
                .par_iter_mut()
                .zip(state.cells.par_iter())
                .for_each(|(w, cs)| {
                    if locate_new || w.rigid {
                        w.located = transfer.locate(&w.x_new, &mut w.st_trial).err();
                        if w.located.is_some() {
                            return;
                        }
                    }
                    transfer.interpolate(&w.st_trial, u, &mut w.ju);
                    let (mut num, mut den) = (0.0, 0.0);
                    for k in 0..w.x_new.len() {
                        let uk = (w.x_new[k] - cs.x[k]) / dt;
                        num += (uk - w.ju[k]).length_squared();
                        den += uk.length_squared();
                    }
                    w.slip = (num, den);
                });
        }
        let mut num = 0.0;
        let mut den = 0.0;
        for (c, w) in self.work.iter_mut().enumerate() {
            if let Some(error) = w.located.take() {
                return Err(CouplingError::Placement { cell: c, error });
            }
            num += w.slip.0;
            den += w.slip.1;
        }
        for (c, cs) in state.cells.iter_mut().enumerate() {
            let w = &mut self.work[c];
            std::mem::swap(&mut cs.x_prev, &mut cs.x);
            cs.x.copy_from_slice(&w.x_new);
            std::mem::swap(&mut cs.lambda_prev, &mut cs.lambda);
            cs.lambda.copy_from_slice(&w.lambda_new);
            // The viscous force of this step: the next step's lag.
            cs.viscous.clear();
            if w.viscous.is_some() && !w.rigid {
                cs.viscous.extend_from_slice(&w.viscous_force);
            }
            // st_trial holds the stencils at Xⁿ⁺¹ (both schemes): the next step's Xⁿ.
            std::mem::swap(&mut w.st_old, &mut w.st_trial);
            w.st_old_is_x_new = true;
        }
        if let Some(rc) = self.rigid.as_ref() {
            rc.commit(state);
        }
        let nv: usize = state.cells.iter().map(|c| c.x.len()).sum();
        stats.slip_rms = (num / nv.max(1) as Real).sqrt();
        stats.speed_rms = (den / nv.max(1) as Real).sqrt();
        stats.slip = if den > 0.0 { (num / den).sqrt() } else { 0.0 };
        state.dt_prev = dt;
        Ok(())
    }
}
