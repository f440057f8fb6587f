//! The incremental pressure-correction projection step (paper eqs. 3.37–3.39, SPEC §1).
//!
//! Dimensionless Navier–Stokes with `ν = 1/Re`:
//! `∂u/∂t + ∇·(u u) + ∇p − ν ∇²u = g + λ`, `∇·u = 0`,
//! with a uniform body force `g` (pressure-gradient-driven flow) and a face force `λ`
//! (the fictitious-domain multiplier, supplied per step by the coupling).
//!
//! One step `n → n+1` of size `Δt`:
//! 1. Predictor, Crank–Nicolson viscosity (default), explicit advection `A`:
//!    `(I − Δtν/2 L) u# = uⁿ + Δt [−A + ν/2 L uⁿ − G pⁿ + g + λ]`, `u# = u_Γ` on walls;
//!    or backward-Euler viscosity ([`ViscousScheme::BackwardEuler`]):
//!    `(I − Δtν L) u# = uⁿ + Δt [−A − G pⁿ + g + λ]`.
//!    Crank–Nicolson is second order but not L-stable: a grid mode of `L` with eigenvalue
//!    `−k²` is multiplied by `(1 − a)/(1 + a)`, `a = Δtν k²/2`, which tends to −1 when the
//!    viscous number `νΔt/h²` is large (physically small Reynolds numbers), so grid-scale
//!    velocity oscillations are hardly damped and an explicit membrane force coupled to them
//!    can push the mode past −1 (measured with `coupling::stability::probe`). Backward Euler
//!    multiplies it by `1/(1 + 2a) → 0`: first order in time, but its quasi-static limit is
//!    the exact Stokes response.
//!    `A = Nⁿ` (the paper: explicit at level n, first order in time) or
//!    `A = 3/2 Nⁿ − 1/2 Nⁿ⁻¹` (Adams–Bashforth 2; its first step uses `Nⁿ`).
//!    Each component is one Helmholtz solve; the wall values enter as the lift
//!    `(Δtν/2)(8/3) U_w / h²` at the cells next to the wall (see [`crate::ops::axis`]).
//!    With a viscosity field ([`FluidSolver::set_viscosity`], `m = μ/μ_out`) the term is
//!    `ν ∇·[m(∇u + ∇uᵀ)]` in both places and the solve is one preconditioned GMRES over the
//!    three coupled components ([`crate::fluid::viscosity`]); the walls enter through the
//!    ghosts of the operator instead of the lift. Without one the step is unchanged bit for bit.
//! 2. Pressure increment: `L φ = D u# / Δt` at cell centres, homogeneous Neumann at walls
//!    (the Neumann `L` equals `D G` exactly, so step 3 leaves `D u* = 0` to round-off).
//! 3. Correction: `u* = u# − Δt G φ` and `pⁿ⁺¹ = pⁿ + φ` (standard) or
//!    `pⁿ⁺¹ = pⁿ + φ − (ν/2) D u#` (rotational, Brown, Cortez & Minion, JCP 168, 2001;
//!    `− ν D u#` with backward Euler;
//!    `(ν/2) D u# = (Δtν/2) L φ`. SPEC §1 writes `Δt/(2Re) ∇·u#` for φ scaled without the
//!    `1/Δt`; with φ as defined here the factor is `ν/2`).
//!
//! Locations: `u` on faces, `p`, `φ`, `D u` at centres, `λ` and `g` on faces. Units:
//! dimensionless (the I/O layer converts from physical units with `L_c`, `U_c`).
//! The returned [`StepStats`] carries `max |D u*|`, the kinetic energy and solver counts.

use crate::error::{BuildError, SolveError};
use crate::field::{Field, MacVector};
use crate::fluid::bc::{fill_ghosts_center, fill_ghosts_velocity, FluidBoundaries};
use crate::fluid::viscosity::{ContrastScheme, ViscosityField, ViscousSolve, ViscousSolveOptions};
use crate::grid::{Axis, Center, Grid, Location, Side, Topology};
use crate::ops::axis::{OperatorSpec, DIRICHLET_CELL_WALL_WEIGHT};
use crate::ops::stencil::{add_gradient, advection, divergence, par_rows};
use crate::poisson::direct::DirectSolver;
use crate::poisson::multigrid::{Multigrid, MultigridOptions};
use crate::poisson::EllipticSolver;
use crate::real::{Real, Vec3};
use rayon::prelude::*;

/// Treatment of the advection term.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum AdvectionScheme {
    /// Explicit at level n (forward Euler), as in the paper; first order in time.
    Euler,
    /// Adams–Bashforth 2 (`3/2 Nⁿ − 1/2 Nⁿ⁻¹`); second order in time.
    #[default]
    AdamsBashforth2,
    /// No advection (Stokes flow).
    Stokes,
}

/// Pressure update after the projection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum PressureUpdate {
    /// `pⁿ⁺¹ = pⁿ + φ`.
    #[default]
    Standard,
    /// `pⁿ⁺¹ = pⁿ + φ − (ν/2) D u#`.
    Rotational,
}

/// Time discretisation of the viscous term.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum ViscousScheme {
    /// Crank–Nicolson: second order; grid modes barely damped at large `νΔt/h²`.
    #[default]
    CrankNicolson,
    /// Backward Euler: first order, L-stable (grid modes damped by `1/(1 + Δtν k²)`).
    BackwardEuler,
}

/// Which elliptic solver back-end to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum SolverKind {
    /// FFT / DCT / DST with a tridiagonal line solve ([`DirectSolver`]).
    #[default]
    Direct,
    /// Geometric multigrid ([`Multigrid`]).
    Multigrid,
}

/// Dimensionless parameters of the fluid step.
#[derive(Debug, Clone, PartialEq)]
pub struct FluidParams {
    /// Reynolds number `Re = ρ U_c L_c / μ` (`ν = 1/Re`).
    pub reynolds: Real,
    /// Advection scheme.
    pub advection: AdvectionScheme,
    /// Viscous time discretisation.
    pub viscous: ViscousScheme,
    /// Pressure update.
    pub pressure: PressureUpdate,
    /// Uniform body force `g` (dimensionless), e.g. a mean pressure gradient.
    pub body_force: Vec3,
    /// Elliptic solver back-end.
    pub solver: SolverKind,
}

impl Default for FluidParams {
    fn default() -> Self {
        FluidParams {
            reynolds: 1.0,
            advection: AdvectionScheme::default(),
            viscous: ViscousScheme::default(),
            pressure: PressureUpdate::default(),
            body_force: Vec3::ZERO,
            solver: SolverKind::default(),
        }
    }
}

/// The fluid state: velocity, pressure, time, and the history the step needs.
#[derive(Debug, Clone, PartialEq)]
pub struct FluidState {
    /// Velocity on the faces (ghosts filled after every step).
    pub u: MacVector,
    /// Pressure at cell centres.
    pub p: Field<Center>,
    /// Dimensionless time.
    pub time: Real,
    /// Steps taken.
    pub step: u64,
    /// Advection term of the previous step (Adams–Bashforth 2).
    pub advection_prev: MacVector,
    /// Whether `advection_prev` holds a value.
    pub has_prev: bool,
}

impl FluidState {
    /// Fluid at rest at `t = 0`.
    pub fn at_rest(grid: &Grid) -> Self {
        FluidState {
            u: MacVector::zeros(grid),
            p: Field::zeros(grid),
            time: 0.0,
            step: 0,
            advection_prev: MacVector::zeros(grid),
            has_prev: false,
        }
    }
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepStats {
    /// Time step used.
    pub dt: Real,
    /// `max |D u|` after the projection.
    pub max_divergence: Real,
    /// `max |u|` over all faces.
    pub max_velocity: Real,
    /// Kinetic energy `½ Σ |u|² h³` (per unit density).
    pub kinetic_energy: Real,
    /// Iterations of the three Helmholtz solves (summed), or of the variable-viscosity
    /// GMRES when a viscosity field is set ([`FluidSolver::set_viscosity`]).
    pub helmholtz_iterations: usize,
    /// Iterations of the Poisson solve.
    pub poisson_iterations: usize,
}

/// The projection-method fluid integrator (owns solvers and scratch; no allocation per step).
pub struct FluidSolver {
    grid: Grid,
    bc: FluidBoundaries,
    params: FluidParams,
    specs: [OperatorSpec; 3],
    pspec: OperatorSpec,
    helmholtz: [Box<dyn EllipticSolver>; 3],
    poisson: Box<dyn EllipticSolver>,
    rhs: MacVector,
    nonlin: MacVector,
    phi: Field<Center>,
    div: Field<Center>,
    buf_r: Vec<Real>,
    buf_x: Vec<Real>,
    /// The same walls at rest: the boundary conditions of [`FluidSolver::linear_response`].
    bc_rest: FluidBoundaries,
    /// A viscosity field: the viscous stage is then the variable-coefficient solve of
    /// [`crate::fluid::viscosity`] instead of the three Helmholtz solves.
    viscosity: Option<Box<VariableViscosity>>,
    /// The scheme a viscosity field is solved by.
    contrast_scheme: ContrastScheme,
}

/// The variable-viscosity stage's data: the field, the GMRES workspace and the scheme.
struct VariableViscosity {
    field: ViscosityField,
    solve: ViscousSolve,
    scheme: ContrastScheme,
}

impl std::fmt::Debug for FluidSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FluidSolver")
            .field("grid", &self.grid)
            .field("params", &self.params)
            .finish()
    }
}

fn make_solver(
    spec: OperatorSpec,
    kind: SolverKind,
) -> Result<Box<dyn EllipticSolver>, BuildError> {
    Ok(match kind {
        SolverKind::Direct => Box::new(DirectSolver::new(spec)?),
        SolverKind::Multigrid => Box::new(Multigrid::new(spec, MultigridOptions::default())?),
    })
}

impl FluidSolver {
    /// Builds the integrator: plans the three Helmholtz and the Poisson solvers.
    ///
    /// Errors: a non-positive or non-finite Reynolds number or body force, boundaries built
    /// for another grid.
    pub fn new(
        grid: Grid,
        bc: FluidBoundaries,
        params: FluidParams,
    ) -> Result<FluidSolver, BuildError> {
        if !(params.reynolds.is_finite() && params.reynolds > 0.0) {
            return Err(BuildError::invalid(
                "reynolds",
                format!("must be positive and finite, got {}", params.reynolds),
            ));
        }
        if !params.body_force.is_finite() {
            return Err(BuildError::invalid("body_force", "must be finite"));
        }
        if bc.topology() != grid.topology() {
            return Err(BuildError::invalid(
                "boundaries",
                format!(
                    "built for a grid with topology {:?}, but this grid has {:?}",
                    bc.topology(),
                    grid.topology()
                ),
            ));
        }
        let specs = [
            OperatorSpec::for_location::<crate::grid::FaceX>(&grid),
            OperatorSpec::for_location::<crate::grid::FaceY>(&grid),
            OperatorSpec::for_location::<crate::grid::FaceZ>(&grid),
        ];
        let pspec = OperatorSpec::for_location::<Center>(&grid);
        let helmholtz = [
            make_solver(specs[0], params.solver)?,
            make_solver(specs[1], params.solver)?,
            make_solver(specs[2], params.solver)?,
        ];
        let poisson = make_solver(pspec, params.solver)?;
        let maxlen = specs
            .iter()
            .map(|s| s.len())
            .max()
            .unwrap_or(0)
            .max(pspec.len());
        Ok(FluidSolver {
            rhs: MacVector::zeros(&grid),
            nonlin: MacVector::zeros(&grid),
            phi: Field::zeros(&grid),
            div: Field::zeros(&grid),
            buf_r: vec![0.0; maxlen],
            buf_x: vec![0.0; maxlen],
            bc_rest: FluidBoundaries::no_slip(&grid),
            viscosity: None,
            contrast_scheme: ContrastScheme::default(),
            grid,
            bc,
            params,
            specs,
            pspec,
            helmholtz,
            poisson,
        })
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    /// The boundary conditions.
    pub fn boundaries(&self) -> &FluidBoundaries {
        &self.bc
    }
    /// The parameters.
    pub fn params(&self) -> &FluidParams {
        &self.params
    }

    /// Sets (or, with `None`, removes) the viscosity field `m = μ/μ_out`: the viscous term
    /// becomes `ν ∇·[m(∇u + ∇uᵀ)]`, solved by preconditioned GMRES
    /// ([`crate::fluid::viscosity`]); without a field it is `ν ∇²u` and three direct
    /// Helmholtz solves, bit for bit as before. Call again whenever the field changes
    /// (cells move); the workspace is kept.
    ///
    /// Errors: a field built for another grid, or the rotational pressure update (its
    /// `−ν D u#` correction holds only for a uniform viscosity).
    pub fn set_viscosity(&mut self, field: Option<ViscosityField>) -> Result<(), BuildError> {
        let Some(field) = field else {
            self.viscosity = None;
            return Ok(());
        };
        if !field.fits(&self.grid) {
            return Err(BuildError::invalid(
                "viscosity",
                "the viscosity field was built for another grid",
            ));
        }
        if self.params.pressure == PressureUpdate::Rotational {
            return Err(BuildError::invalid(
                "fluid.pressure",
                "the rotational pressure update assumes a uniform viscosity; use the standard one with a viscosity contrast",
            ));
        }
        match &mut self.viscosity {
            Some(v) => v.field = field,
            None => {
                self.viscosity = Some(Box::new(VariableViscosity {
                    field,
                    solve: ViscousSolve::new(&self.grid, ViscousSolveOptions::default()),
                    scheme: self.contrast_scheme,
                }))
            }
        }
        Ok(())
    }

    /// How a viscosity field is solved ([`ContrastScheme`]; default GMRES). Kept for
    /// fields set later.
    pub fn set_contrast_scheme(&mut self, scheme: ContrastScheme) {
        self.contrast_scheme = scheme;
        if let Some(v) = &mut self.viscosity {
            v.scheme = scheme;
        }
    }

    /// The viscosity field, if one is set.
    pub fn viscosity(&self) -> Option<&ViscosityField> {
        self.viscosity.as_ref().map(|v| &v.field)
    }

    /// The viscosity field for an update in place ([`ViscosityField::set_centres`]).
    pub fn viscosity_mut(&mut self) -> Option<&mut ViscosityField> {
        self.viscosity.as_mut().map(|v| &mut v.field)
    }

    /// Fills the ghosts of `state.u` and `state.p` (call after setting an initial condition).
    pub fn prepare(&self, state: &mut FluidState) {
        fill_ghosts_velocity(&self.grid, &self.bc, &mut state.u);
        fill_ghosts_center(&self.grid, &mut state.p);
    }

    /// Advances `state` by `dt` with the face force `forcing` (`λ`, dimensionless force per
    /// unit volume on the faces; `None` = 0). See the module docs for the scheme.
    ///
    /// Errors: a solver failure, or a non-finite velocity after the step (the error names
    /// the component, face index and position). On error `state` holds the partial step and
    /// should be discarded.
    pub fn step(
        &mut self,
        state: &mut FluidState,
        forcing: Option<&MacVector>,
        dt: Real,
    ) -> Result<StepStats, SolveError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SolveError::NonFinite {
                quantity: "time step".into(),
                location: "step".into(),
                value: dt,
            });
        }
        let grid = &self.grid;
        let nu = 1.0 / self.params.reynolds;
        // Explicit and implicit weights of ν L: Δtν/2 each (CN) or 0 and Δtν (BE).
        let (alpha_e, alpha) = match self.params.viscous {
            ViscousScheme::CrankNicolson => (0.5 * dt * nu, 0.5 * dt * nu),
            ViscousScheme::BackwardEuler => (0.0, dt * nu),
        };
        self.prepare(state);

        // Advection term A into `rhs` scratch? Keep Nⁿ in `nonlin`.
        let adv = self.params.advection;
        if adv != AdvectionScheme::Stokes {
            advection(grid, &state.u, &mut self.nonlin);
        }
        let (wn, wp) = match (adv, state.has_prev) {
            (AdvectionScheme::Stokes, _) => (0.0, 0.0),
            (AdvectionScheme::Euler, _) | (AdvectionScheme::AdamsBashforth2, false) => (1.0, 0.0),
            (AdvectionScheme::AdamsBashforth2, true) => (1.5, -0.5),
        };

        // Predictor right-hand side: u + w_L L u − Δt A − Δt G p + Δt (g + λ), then
        // + w_E ∇·[(m − 1)(∇u + ∇uᵀ)] with a viscosity field (the weights of `ViscousPlan`).
        let plan = self.viscous_plan(alpha_e, alpha);
        let alpha_e_lap = plan.lap;
        let g = self.params.body_force;
        predictor_rhs(
            grid,
            &mut self.rhs.x,
            &state.u.x,
            &self.nonlin.x,
            &state.advection_prev.x,
            forcing.map(|f| &f.x),
            (&state.p, 0),
            [alpha_e_lap, dt, wn, wp, g.x],
        );
        predictor_rhs(
            grid,
            &mut self.rhs.y,
            &state.u.y,
            &self.nonlin.y,
            &state.advection_prev.y,
            forcing.map(|f| &f.y),
            (&state.p, 1),
            [alpha_e_lap, dt, wn, wp, g.y],
        );
        predictor_rhs(
            grid,
            &mut self.rhs.z,
            &state.u.z,
            &self.nonlin.z,
            &state.advection_prev.z,
            forcing.map(|f| &f.z),
            (&state.p, 2),
            [alpha_e_lap, dt, wn, wp, g.z],
        );
        if plan.excess != 0.0 {
            if let Some(v) = &self.viscosity {
                v.field
                    .add_excess_divergence(grid, &state.u, plan.excess, &mut self.rhs);
            }
        }
        // The viscous stage: the implicit solve of the plan into u#.
        let hit = self.viscous_solve(plan.implicit, false, &mut state.u)?;
        let grid = &self.grid;
        fill_ghosts_velocity(grid, &self.bc, &mut state.u);

        // Pressure increment: L φ = D u# / Δt.
        let pstats = pressure_increment(
            grid,
            &mut *self.poisson,
            &self.pspec,
            &state.u,
            dt,
            &mut self.div,
            &mut self.phi,
            &mut self.buf_r,
            &mut self.buf_x,
        )?;

        // Correction and pressure update.
        add_gradient(grid, &self.phi, -dt, &mut state.u);
        let rot = if self.params.pressure == PressureUpdate::Rotational {
            -alpha / dt
        } else {
            0.0
        };
        {
            let phi = &self.phi;
            let div = &self.div;
            par_rows(grid, &mut state.p, |j, k, i0, row| {
                let b = phi.idx(i0, j, k);
                for (q, v) in row.iter_mut().enumerate() {
                    *v += phi.data()[b + q] + rot * div.data()[b + q];
                }
            });
        }
        fill_ghosts_velocity(grid, &self.bc, &mut state.u);
        fill_ghosts_center(grid, &mut state.p);
        if adv != AdvectionScheme::Stokes {
            std::mem::swap(&mut state.advection_prev, &mut self.nonlin);
            state.has_prev = true;
        }
        state.time += dt;
        state.step += 1;

        let (sx, mx, fx) = state.u.x.interior_stats();
        let (sy, my, fy) = state.u.y.interior_stats();
        let (sz, mz, fz) = state.u.z.interior_stats();
        if !(fx && fy && fz) {
            check_finite(grid, &state.u)?;
        }
        divergence(grid, &state.u, &mut self.div);
        Ok(StepStats {
            dt,
            max_divergence: self.div.max_abs(),
            max_velocity: mx.max(my).max(mz),
            kinetic_energy: 0.5 * (sx + sy + sz) * grid.cell_volume(),
            helmholtz_iterations: hit,
            poisson_iterations: pstats.iterations,
        })
    }
}

impl FluidSolver {
    /// The linear part of [`FluidSolver::step`]: the velocity and pressure changes
    /// `(δu, δp)` that adding the face force `f` to a step of size `dt` makes, from any
    /// state (the step is affine in its force, and the advection term is explicit):
    ///
    /// ```text
    /// (I − αL) δu# = Δt f          (walls at rest, α = Δtν/2 or Δtν as in the step)
    /// L δφ = D δu# / Δt,  δu = δu# − Δt G δφ,  δp = δφ (− (α/Δt) D δu# rotational)
    /// ```
    ///
    /// so `step(s, f₀ + f) = step(s, f₀) + (δu, δp)` to round-off (tested in
    /// `tests/analytic_fluid_steady.rs`), and `D δu = 0`. **Overwrites** `du` (ghosts
    /// filled, walls at rest) and `dp` (ghosts filled). One Helmholtz solve per component
    /// and one Poisson solve: the rigid-body constraint of the coupling applies it once per
    /// Krylov iteration.
    pub fn linear_response(
        &mut self,
        f: &MacVector,
        dt: Real,
        du: &mut MacVector,
        dp: &mut Field<Center>,
    ) -> Result<(), SolveError> {
        let nu = 1.0 / self.params.reynolds;
        let alpha = match self.params.viscous {
            ViscousScheme::CrankNicolson => 0.5 * dt * nu,
            ViscousScheme::BackwardEuler => dt * nu,
        };
        for (r, s) in [
            (self.rhs.x.data_mut(), f.x.data()),
            (self.rhs.y.data_mut(), f.y.data()),
            (self.rhs.z.data_mut(), f.z.data()),
        ] {
            r.par_iter_mut()
                .zip(s.par_iter())
                .for_each(|(r, s)| *r = dt * s);
        }
        du.clear();
        // The force enters only through the plan's implicit part (the explicit terms act
        // on uⁿ), with the walls at rest.
        let plan = self.viscous_plan(0.0, alpha);
        self.viscous_solve(plan.implicit, true, du)?;
        let grid = &self.grid;
        fill_ghosts_velocity(grid, &self.bc_rest, du);
        pressure_increment(
            grid,
            &mut *self.poisson,
            &self.pspec,
            du,
            dt,
            &mut self.div,
            &mut self.phi,
            &mut self.buf_r,
            &mut self.buf_x,
        )?;
        add_gradient(grid, &self.phi, -dt, du);
        let rot = if self.params.pressure == PressureUpdate::Rotational {
            -alpha / dt
        } else {
            0.0
        };
        {
            let phi = &self.phi;
            let div = &self.div;
            par_rows(grid, dp, |j, k, i0, row| {
                let b = phi.idx(i0, j, k);
                for (q, v) in row.iter_mut().enumerate() {
                    *v = phi.data()[b + q] + rot * div.data()[b + q];
                }
            });
        }
        fill_ghosts_velocity(grid, &self.bc_rest, du);
        fill_ghosts_center(grid, dp);
        Ok(())
    }
}

/// `rhs = u + α L u + Δt (g + f − w_n Nⁿ − w_p Nⁿ⁻¹ − (G p)_c)` on the unknowns of
/// component `c` (`coef = [α, Δt, w_n, w_p, g]`), fused into one pass. Needs the ghosts of
/// `u` and `p`.
#[allow(clippy::too_many_arguments)]
fn predictor_rhs<L: Location>(
    grid: &Grid,
    rhs: &mut Field<L>,
    u: &Field<L>,
    n_now: &Field<L>,
    n_prev: &Field<L>,
    forcing: Option<&Field<L>>,
    (p, c): (&Field<Center>, usize),
    coef: [Real; 5],
) {
    let [alpha, dt, wn, wp, g] = coef;
    let (pd, ps) = (p.data(), p.stride()[c]);
    let inv_hc = 1.0 / grid.h()[c];
    let h = grid.h();
    let w = [
        alpha / (h[0] * h[0]),
        alpha / (h[1] * h[1]),
        alpha / (h[2] * h[2]),
    ];
    let diag = 1.0 - 2.0 * (w[0] + w[1] + w[2]);
    let st = u.stride();
    let (d, nn, np) = (u.data(), n_now.data(), n_prev.data());
    par_rows(grid, rhs, |j, k, i0, row| {
        let base = u.idx(i0, j, k);
        let len = row.len();
        let ff = forcing.map(|f| &f.data()[base..base + len]);
        let pb = p.idx(i0, j, k);
        let p0 = &pd[pb..pb + len];
        let pm = &pd[pb - ps..pb - ps + len];
        for (q, v) in row.iter_mut().enumerate() {
            let n = base + q;
            let lap = diag * d[n]
                + w[0] * (d[n - 1] + d[n + 1])
                + w[1] * (d[n - st[1]] + d[n + st[1]])
                + w[2] * (d[n - st[2]] + d[n + st[2]]);
            let mut t = g - wn * nn[n] - wp * np[n] - (p0[q] - pm[q]) * inv_hc;
            if let Some(f) = ff {
                t += f[q];
            }
            *v = lap + dt * t;
        }
    });
}

/// Adds the implicit half of the wall-value lift, `α (8/3) U_w / h_a²`, at the cells next
/// to each moving wall for the tangential component `c`.
fn add_wall_lift<L: Location>(
    grid: &Grid,
    bc: &FluidBoundaries,
    c: usize,
    alpha: Real,
    rhs: &mut Field<L>,
) {
    let h = grid.h();
    for a in 0..3 {
        if a == c || grid.topology()[a] != Topology::Bounded {
            continue;
        }
        let ax = Axis::from_index(a);
        for side in [Side::Low, Side::High] {
            let uw = bc.wall_velocity(ax, side)[c];
            if uw == 0.0 {
                continue;
            }
            let lift = alpha * DIRICHLET_CELL_WALL_WEIGHT * uw / (h[a] * h[a]);
            let n = rhs.shape();
            let layer = if side == Side::Low { 0 } else { n[a] - 1 };
            let (mut start, mut count) = crate::ops::stencil::unknown_box::<L>(grid);
            start[a] = layer;
            count[a] = 1;
            for k in start[2]..start[2] + count[2] {
                for j in start[1]..start[1] + count[1] {
                    for i in start[0]..start[0] + count[0] {
                        let idx = rhs.idx(i, j, k);
                        rhs.data_mut()[idx] += lift;
                    }
                }
            }
        }
    }
}

/// How one step's viscous stage is carried out, derived once from the viscosity field and
/// its scheme: the weights of `L uⁿ` (`lap`) and of the excess `E uⁿ = ∇·[(m − 1)(∇uⁿ +
/// ∇uⁿᵀ)]` (`excess`, [`ViscosityField::add_excess_divergence`]) on the right-hand side,
/// and the implicit solve. `A = L + G D + E` and `D uⁿ = 0` (the previous projection), so
/// `A uⁿ = L uⁿ + E uⁿ`: the explicit terms cost one Laplacian (which the constant step
/// has anyway) and the excess on the tiles the cells occupy. That holds after every step and
/// after a restart; an initial velocity that is not divergence-free loses `w G D u⁰` (`w` =
/// `excess`) on the first step only (its gradient part is projected out there anyway).
#[derive(Debug, Clone, Copy)]
struct ViscousPlan {
    lap: Real,
    excess: Real,
    implicit: Implicit,
}

/// The implicit part of the viscous stage.
#[derive(Debug, Clone, Copy)]
enum Implicit {
    /// `(I − c L) u = rhs + lift`: the three direct (or multigrid) Helmholtz solves.
    Helmholtz(Real),
    /// `(I − α A) u = rhs + α A(walls)`: the variable-viscosity GMRES.
    Gmres(Real),
}

impl FluidSolver {
    /// The plan for explicit and implicit weights `α_e`, `α` of the viscous term:
    /// constant viscosity `(α_e, 0, Helmholtz(α))`; GMRES `α_e A uⁿ` explicit:
    /// `(α_e, α_e, Gmres(α))`; semi-implicit, `α_e A uⁿ + α (A − m_max L) uⁿ` explicit:
    /// `(α_e + α(1 − m_max), α_e + α, Helmholtz(α m_max))`.
    fn viscous_plan(&self, alpha_e: Real, alpha: Real) -> ViscousPlan {
        match self
            .viscosity
            .as_ref()
            .map(|v| (v.scheme, v.field.range().1))
        {
            None => ViscousPlan {
                lap: alpha_e,
                excess: 0.0,
                implicit: Implicit::Helmholtz(alpha),
            },
            Some((ContrastScheme::Gmres, _)) => ViscousPlan {
                lap: alpha_e,
                excess: alpha_e,
                implicit: Implicit::Gmres(alpha),
            },
            Some((ContrastScheme::SemiImplicit, m_max)) => ViscousPlan {
                lap: alpha_e + alpha * (1.0 - m_max),
                excess: alpha_e + alpha,
                implicit: Implicit::Helmholtz(alpha * m_max),
            },
        }
    }

    /// The implicit solve of the viscous stage from `self.rhs` into the unknowns of `u`
    /// (its ghosts are not filled), with the walls of the step or, `at_rest`, of
    /// [`FluidSolver::linear_response`]. Returns the solver iterations.
    fn viscous_solve(
        &mut self,
        implicit: Implicit,
        at_rest: bool,
        u: &mut MacVector,
    ) -> Result<usize, SolveError> {
        let bc = if at_rest { &self.bc_rest } else { &self.bc };
        match (implicit, &mut self.viscosity) {
            (Implicit::Gmres(alpha), Some(v)) => Ok(v
                .solve
                .solve(
                    &self.grid,
                    bc,
                    &v.field,
                    alpha,
                    &mut self.helmholtz,
                    &self.rhs,
                    u,
                )?
                .iterations),
            (Implicit::Helmholtz(c), _) | (Implicit::Gmres(c), None) => {
                add_wall_lift(&self.grid, bc, 0, c, &mut self.rhs.x);
                add_wall_lift(&self.grid, bc, 1, c, &mut self.rhs.y);
                add_wall_lift(&self.grid, bc, 2, c, &mut self.rhs.z);
                solve_helmholtz(
                    &mut self.helmholtz,
                    &self.specs,
                    c,
                    &self.rhs,
                    u,
                    &mut self.buf_r,
                    &mut self.buf_x,
                )
            }
        }
    }
}

/// `(I − αL) u_c = rhs_c` for the three components into `u` (interior unknowns; ghosts
/// untouched). Returns the solvers' iteration count.
fn solve_helmholtz(
    helmholtz: &mut [Box<dyn EllipticSolver>; 3],
    specs: &[OperatorSpec; 3],
    alpha: Real,
    rhs: &MacVector,
    u: &mut MacVector,
    buf_r: &mut [Real],
    buf_x: &mut [Real],
) -> Result<usize, SolveError> {
    let [hx, hy, hz] = helmholtz;
    Ok(solve_into(
        &mut **hx, &specs[0], 1.0, -alpha, &rhs.x, &mut u.x, buf_r, buf_x,
    )? + solve_into(
        &mut **hy, &specs[1], 1.0, -alpha, &rhs.y, &mut u.y, buf_r, buf_x,
    )? + solve_into(
        &mut **hz, &specs[2], 1.0, -alpha, &rhs.z, &mut u.z, buf_r, buf_x,
    )?)
}

/// The pressure increment `L φ = D u / Δt` (Neumann, zero-mean gauge): `div` ← `D u`,
/// `phi` ← φ with its ghosts filled. `u` needs its ghosts.
#[allow(clippy::too_many_arguments)]
fn pressure_increment(
    grid: &Grid,
    poisson: &mut dyn EllipticSolver,
    pspec: &OperatorSpec,
    u: &MacVector,
    dt: Real,
    div: &mut Field<Center>,
    phi: &mut Field<Center>,
    buf_r: &mut [Real],
    buf_x: &mut [Real],
) -> Result<crate::poisson::SolveStats, SolveError> {
    divergence(grid, u, div);
    let inv_dt = 1.0 / dt;
    let n = pspec.len();
    div.gather_box([0; 3], pspec.dims(), &mut buf_r[..n]);
    buf_r[..n].par_iter_mut().for_each(|v| *v *= inv_dt);
    let st = if poisson.prefers_in_place() {
        let st = poisson.solve_in_place(0.0, 1.0, &mut buf_r[..n])?;
        phi.scatter_box([0; 3], pspec.dims(), &buf_r[..n]);
        st
    } else {
        buf_x[..n].iter_mut().for_each(|v| *v = 0.0);
        let st = poisson.solve(0.0, 1.0, &buf_r[..n], &mut buf_x[..n])?;
        phi.scatter_box([0; 3], pspec.dims(), &buf_x[..n]);
        st
    };
    fill_ghosts_center(grid, phi);
    Ok(st)
}

#[allow(clippy::too_many_arguments)]
fn solve_into<L: Location>(
    solver: &mut dyn EllipticSolver,
    spec: &OperatorSpec,
    a: Real,
    b: Real,
    rhs: &Field<L>,
    out: &mut Field<L>,
    buf_r: &mut [Real],
    buf_x: &mut [Real],
) -> Result<usize, SolveError> {
    let n = spec.len();
    let (r, x) = (&mut buf_r[..n], &mut buf_x[..n]);
    rhs.gather_box(spec.start(), spec.dims(), r);
    let stats = if solver.prefers_in_place() {
        let stats = solver.solve_in_place(a, b, r)?;
        out.scatter_box(spec.start(), spec.dims(), r);
        stats
    } else {
        out.gather_box(spec.start(), spec.dims(), x); // initial guess uⁿ for iterative solvers
        let stats = solver.solve(a, b, r, x)?;
        out.scatter_box(spec.start(), spec.dims(), x);
        stats
    };
    Ok(stats.iterations)
}

/// Kinetic energy `½ Σ_faces u_c² h³` (per unit density; wall faces carry 0).
pub fn kinetic_energy(grid: &Grid, u: &MacVector) -> Real {
    0.5 * (u.x.interior_stats().0 + u.y.interior_stats().0 + u.z.interior_stats().0)
        * grid.cell_volume()
}

/// Finds the first non-finite velocity value and reports it.
pub fn check_finite(grid: &Grid, u: &MacVector) -> Result<(), SolveError> {
    fn scan<L: Location>(grid: &Grid, name: &str, f: &Field<L>) -> Result<(), SolveError> {
        let mut bad = None;
        f.for_each_interior(|i, j, k, v| {
            if bad.is_none() && !v.is_finite() {
                bad = Some((i, j, k, v));
            }
        });
        if let Some((i, j, k, v)) = bad {
            let p = grid.position::<L>(i, j, k);
            return Err(SolveError::NonFinite {
                quantity: format!("velocity {name}"),
                location: format!(
                    "face ({i}, {j}, {k}) at ({:.4}, {:.4}, {:.4})",
                    p.x, p.y, p.z
                ),
                value: v,
            });
        }
        Ok(())
    }
    scan(grid, "x", &u.x)?;
    scan(grid, "y", &u.y)?;
    scan(grid, "z", &u.z)
}

/// Where `|u|` is largest: `(component name, face index, position, value)`.
pub fn locate_max_velocity(grid: &Grid, u: &MacVector) -> (&'static str, [usize; 3], Vec3, Real) {
    fn scan<L: Location>(f: &Field<L>, best: &mut ([usize; 3], Real, bool)) {
        f.for_each_interior(|i, j, k, v| {
            let a = if v.is_finite() {
                v.abs()
            } else {
                Real::INFINITY
            };
            if a > best.1 || !best.2 {
                *best = ([i, j, k], a, true);
            }
        });
    }
    let mut bx = ([0; 3], -1.0, false);
    let mut by = ([0; 3], -1.0, false);
    let mut bz = ([0; 3], -1.0, false);
    scan(&u.x, &mut bx);
    scan(&u.y, &mut by);
    scan(&u.z, &mut bz);
    let [i, j, k] = bx.0;
    let mut out = (
        "x",
        bx.0,
        grid.position::<crate::grid::FaceX>(i, j, k),
        bx.1,
    );
    if by.1 > out.3 {
        let [i, j, k] = by.0;
        out = (
            "y",
            by.0,
            grid.position::<crate::grid::FaceY>(i, j, k),
            by.1,
        );
    }
    if bz.1 > out.3 {
        let [i, j, k] = bz.0;
        out = (
            "z",
            bz.0,
            grid.position::<crate::grid::FaceZ>(i, j, k),
            bz.1,
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: the solver only checked wall *velocities* against the grid, so no-slip
    /// boundaries built for a walled grid were accepted on a periodic one (and the ghost
    /// filling then applied wall closures to a periodic axis). The topology must match.
    #[test]
    fn boundaries_built_for_another_grid_are_rejected() {
        use Topology::*;
        let walled = Grid::new([8, 8, 1], [1.0; 3], [0.0; 3], [Periodic, Bounded, Flat]).unwrap();
        let periodic =
            Grid::new([8, 8, 1], [1.0; 3], [0.0; 3], [Periodic, Periodic, Flat]).unwrap();
        let e = FluidSolver::new(
            periodic.clone(),
            FluidBoundaries::no_slip(&walled),
            FluidParams::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("boundaries"), "{e}");
        assert!(FluidSolver::new(
            periodic.clone(),
            FluidBoundaries::no_slip(&periodic),
            FluidParams::default()
        )
        .is_ok());
    }
}
