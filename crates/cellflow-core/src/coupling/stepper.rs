//! The coupled fluid–membrane time step: the consistent DLM/fictitious-domain scheme
//! ("DLM-IE", default), the paper's literal scheme, and explicit immersed boundary.
//!
//! Solver units throughout (ρ_f = 1, see [`crate::fluid`]). Per vertex `k` of a cell:
//! position `X_k` (vertices), nodal elastic force `F_k = −∂E/∂X_k` ([`super::cell`]), nodal
//! multiplier force `Λ_k` (the force the membrane hands to the fluid), reference nodal area
//! `a₀,k`, material effective volume `ΔV_k = c h a₀,k` (`h` = geometric mean grid spacing,
//! `c` = [`CouplingParams::volume_factor`], 8/3 by default), fictitious-fluid mass
//! `M_k = ΔV_k` and excess mass `m_k = (ρ_r − 1) ΔV_k`. `S` and `I` are the spreading and
//! interpolation of [`super::transfer`].
//!
//! **DLM-IE** ([`CouplingScheme::DlmIe`], SPEC §3, `reference/coupling.md` §2), step n → n+1:
//!
//! 1. `Λ* = 2Λⁿ − Λⁿ⁻¹` (or `Λⁿ` without extrapolation); the fluid step of
//!    [`crate::fluid::stepper`] with body force `S(Xⁿ)Λ*` gives `u*`, `pⁿ⁺¹`.
//! 2. Solid step with the multiplier substituted, no fluid-stress term:
//!
//!    ```text
//!    Λ(X) = Λ* + M [ (X − Xⁿ)/Δt − I(X)u* ] / Δt
//!    G(X) = m (X − 2Xⁿ + Xⁿ⁻¹)/Δt² − F(X) + Λ(X) = 0
//!    ```
//!
//!    solved by Jacobian-free Newton–Krylov ([`super::newton`]) for the displacement in grid
//!    units `y = (X − Xⁿ)/h`, residual scaled `G Δt²/((m + M) h)` (so the tolerance is a
//!    position error in grid spacings), from the fluid-following guess `Xⁿ + Δt I(Xⁿ)u*`.
//! 3. `Λⁿ⁺¹ = Λ(Xⁿ⁺¹)`, correction `uⁿ⁺¹ = u* + Δt S(Xⁿ⁺¹)(Λⁿ⁺¹ − Λ*)`, no re-projection.
//!
//! Start: `Λ⁰ = Λ⁻¹ = F(X⁰)`, `X⁻¹ = X⁰`. Momentum: the fluid receives `Δt ΣΛⁿ⁺¹`, the
//! membrane `Δt Σ(F − Λⁿ⁺¹) = −Δt ΣΛⁿ⁺¹` (ΣF = 0), so fluid + membrane momentum is conserved
//! to the Newton tolerance in a periodic box.
//!
//! **Literal** ([`CouplingScheme::DlmPaper`], the paper's eqs. 3.33–3.36 as printed): the
//! same predictor with `Λ* = Λⁿ`, but the solid equation uses the lagged multiplier,
//! `m (X − 2Xⁿ + Xⁿ⁻¹)/Δt² = F(X) − Λⁿ`, then `Λⁿ⁺¹ = Λ(Xⁿ⁺¹)` as above. This is an explicit
//! partitioned coupling of a light shell; it is unstable below `ρ_r ≈ 1.35` (c = 1) and
//! singular at `ρ_r = 1` (kept to demonstrate this, `reference/coupling.md` §3).
//!
//! **Explicit IB** ([`CouplingScheme::Ib`], Peskin 2002): spread `F(Xⁿ)`, fluid step to
//! `uⁿ⁺¹`, move `Xⁿ⁺¹ = Xⁿ + Δt I(Xⁿ)uⁿ⁺¹`. Massless membrane. A viscous membrane
//! ([`CoupledSolver::set_membrane_viscosity`]) adds `F_vⁿ` to the spread force, implicit
//! against a local mobility and lagged one step ([`super::membrane_viscosity`]).
//!
//! **Active forcing** ([`CoupledSolver::set_forcing`], [`super::forcing`]): per cell, extra
//! nodal forces `F^a(Xⁿ)` and fluid point forces `g(Xⁿ)` at points `p(Xⁿ)`, both evaluated
//! at `Xⁿ` once per step. Explicit IB spreads `F(Xⁿ) + F^a` and `g`; the DLM schemes add
//! `F^a` to `F(X)` in the solid equation (held at its `Xⁿ` value during the solve) and spread
//! `g` with the predictor. Fluid + membrane momentum then changes by
//! `Δt (ΣF^a + Σg)` per step: zero for a force-free swimmer. [`CoupledStepStats::net_force`]
//! and [`CoupledStepStats::net_torque`] report the force and torque handed to the fluid.
//!
//! **Contact** ([`CoupledSolver::set_contact`], [`super::contact`]): the cell–cell and
//! cell–wall repulsion `F^c(Xⁿ)` of all cells, evaluated once per step at `Xⁿ` before the
//! spreading and treated exactly like an active nodal force: explicit IB spreads
//! `F(Xⁿ) + F^a + F^c`; the DLM schemes add `F^c` to `F(X)` in the solid equation (held at
//! its `Xⁿ` value). Its cell–cell part adds no net force; the wall part is the walls' push.
//!
//! **Parallel passes.** Per-cell work with per-cell output (membrane forces, predictor
//! multiplier, active forcing, kernel weights, interpolation, slip sums) runs in parallel
//! over the cells, one task per cell. The forces of all cells (and their active point
//! forces) are spread onto the grid in one slab-coloured parallel pass
//! ([`Transfer::spread_sets`]), the touched faces cleared the same way, and the DLM
//! correction impulse likewise: each face sums its terms in an order fixed by the cells and
//! slabs, so a step gives the same bits on any number of threads. Failures found in the
//! parallel passes are reported for the first cell in cell order; net force, torque and slip
//! are summed per cell, then over the cells in order. The kernel weights at `Xⁿ⁺¹` (located
//! for the slip, or after the DLM solve) are kept as the next step's weights at `Xⁿ`, reused
//! when the state's positions still equal them bit for bit (weights depend on `X` alone).
//!
//! **Slip monitor** (every scheme): `‖Uⁿ⁺¹ − I(Xⁿ⁺¹)uⁿ⁺¹‖ / ‖Uⁿ⁺¹‖` (RMS over the vertices
//! of all cells), `U = (Xⁿ⁺¹ − Xⁿ)/Δt`; choose Δt so it stays ≤ 1 %.

mod mobility;
mod monolithic;
mod rigid_constraint;
mod stages;

use monolithic::Monolithic;
use rigid_constraint::RigidConstraint;

use super::cell::CellMechanics;
use super::contact::{Contact, ContactStats};
use super::forcing::ActiveForcing;
use super::gmres::GmresOptions;
use super::indicator::{Indicator, InteriorCell};
use super::kernel::Kernel;
use super::membrane_viscosity::{ViscousError, ViscousMembrane, ViscousWork};
use super::newton::{NewtonFailure, NewtonKrylov, NewtonOptions};
use super::precond::StiffnessPreconditioner;
use super::transfer::{PlacementError, Stencils, Transfer};
use crate::error::{BuildError, SolveError};
use crate::field::MacVector;
use crate::fluid::stepper::{FluidSolver, FluidState, StepStats, ViscousScheme};
use crate::fluid::viscosity::{EdgeAverage, ViscosityField};
use crate::grid::Topology;
use crate::membrane::viscosity::MembraneViscosity;
use crate::real::{Real, Vec3};

/// Which coupling scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum CouplingScheme {
    /// Consistent DLM with implicit multiplier (default).
    #[default]
    DlmIe,
    /// The paper's scheme as printed (lagged multiplier in the solid step).
    DlmPaper,
    /// Explicit immersed boundary (Peskin).
    Ib,
}

impl CouplingScheme {
    /// All schemes.
    pub const ALL: [CouplingScheme; 3] = [
        CouplingScheme::DlmIe,
        CouplingScheme::DlmPaper,
        CouplingScheme::Ib,
    ];
    /// Case-file name.
    pub fn name(self) -> &'static str {
        match self {
            CouplingScheme::DlmIe => "dlm",
            CouplingScheme::DlmPaper => "dlm-paper",
            CouplingScheme::Ib => "ib",
        }
    }
    /// The scheme of a case-file name.
    pub fn from_name(s: &str) -> Option<CouplingScheme> {
        CouplingScheme::ALL.into_iter().find(|c| c.name() == s)
    }
}

/// How the fluid answers a change of the multiplier inside the DLM solid solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum FluidResponse {
    /// Its fictitious-domain mass alone, `Δu = Δt S ΔΛ` (partitioned DLM-IE; stage 4
    /// corrects the velocity by it).
    #[default]
    Mass,
    /// Its full linear response (viscous diffusion and pressure) inside the residual: one
    /// linear fluid solve per residual evaluation (monolithic, `stepper/monolithic.rs`).
    Full,
}

impl FluidResponse {
    /// All responses.
    pub const ALL: [FluidResponse; 2] = [FluidResponse::Mass, FluidResponse::Full];
    /// Case-file name.
    pub fn name(self) -> &'static str {
        match self {
            FluidResponse::Mass => "mass",
            FluidResponse::Full => "full",
        }
    }
    /// The response of a case-file name.
    pub fn from_name(s: &str) -> Option<FluidResponse> {
        FluidResponse::ALL.into_iter().find(|c| c.name() == s)
    }
}

/// How the rigid-body constraint's correction reaches the fluid (`stepper/rigid_constraint.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum RigidCorrection {
    /// GMRES on the coupled constraint with the fluid's linear response inside; the
    /// velocity field ends the step rigid at the constraint points to the tolerance (one
    /// linear fluid solve per iteration).
    #[default]
    Solve,
    /// The body's motion and multiplier from one application of the dense body-mobility
    /// solve to the slip of the guess `Λⁿ`; the field's share of the correction is left to
    /// the next step's guess (no linear fluid solve). Needs backward-Euler viscosity and one
    /// rigid cell alone; a step whose guess slips by more than [`RIGID_LAG_SLIP`] is solved.
    Lagged,
}

/// The largest slip of the guess (relative to the constraint's velocity scale) at which the
/// lagged correction is used: measured, the shipped rigid platelet's lagged guesses slip by
/// 7e-3 … 3e-2 (`coupling.csv`) and a sphere turning 0.4 h per step by 7e-2
/// (`tests/coupling_rigid.rs`), while the first step (no history) slips by 1 and the second
/// of the sphere by 0.15; those above are solved. Chosen after those measurements: first
/// 0.05, which solved every step of the sphere in shear.
pub const RIGID_LAG_SLIP: Real = 0.25;

impl RigidCorrection {
    /// Why this correction cannot hold a set-up with `viscous` viscosity and `cells` cells
    /// (the first rigid when `first_rigid`), or `None`. The lagged one needs backward-Euler
    /// viscosity and one rigid cell alone (module docs of `stepper/rigid_constraint.rs`,
    /// docs/guide.md §5); the case file's check and [`CoupledSolver::new`] both ask it.
    pub fn refusal(
        self,
        viscous: ViscousScheme,
        cells: usize,
        first_rigid: bool,
    ) -> Option<String> {
        if self != RigidCorrection::Lagged {
            return None;
        }
        if viscous != ViscousScheme::BackwardEuler {
            return Some(
                "\"lagged\" needs fluid.viscous = \"backward-euler\": Crank–Nicolson carries \
                 the lagged share of the correction to the next step with a factor → −1 at the \
                 grid scale, and the lag does not decay (docs/guide.md §5)"
                    .into(),
            );
        }
        if !(cells == 1 && first_rigid) {
            return Some(format!(
                "\"lagged\" holds one rigid cell alone, got {cells} cells: other cells would see \
                 the uncorrected field, and between rigid bodies the lag misses most of a close \
                 pair's interaction (docs/guide.md §5); use \"solve\""
            ));
        }
        None
    }
    /// All corrections.
    pub const ALL: [RigidCorrection; 2] = [RigidCorrection::Solve, RigidCorrection::Lagged];
    /// Case-file name.
    pub fn name(self) -> &'static str {
        match self {
            RigidCorrection::Solve => "solve",
            RigidCorrection::Lagged => "lagged",
        }
    }
    /// The correction of a case-file name.
    pub fn from_name(s: &str) -> Option<RigidCorrection> {
        RigidCorrection::ALL.into_iter().find(|c| c.name() == s)
    }
}

/// The membrane's time discretisation inside the monolithic solid solve
/// (`fluid_response = Full`; `stepper/monolithic.rs`):
/// `X = Xⁿ + α(Xⁿ − Xⁿ⁻¹) + βΔt I(X_θ) u(X)`, `X_θ = Xⁿ + θ(X − Xⁿ)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum MembraneStep {
    /// Backward Euler in the force, the kernel at the step's midpoint (`α = 0, β = 1,
    /// θ = ½`): first order.
    #[default]
    BackwardEuler,
    /// The second-order backward differentiation formula, the kernel at the end of the
    /// step (`α = ⅓, β = ⅔, θ = 1`): second order, and like backward Euler it damps the
    /// membrane's stiff modes (L-stable).
    Bdf2,
}

impl MembraneStep {
    /// All schemes.
    pub const ALL: [MembraneStep; 2] = [MembraneStep::BackwardEuler, MembraneStep::Bdf2];
    /// Case-file name.
    pub fn name(self) -> &'static str {
        match self {
            MembraneStep::BackwardEuler => "backward-euler",
            MembraneStep::Bdf2 => "bdf2",
        }
    }
    /// The scheme of a case-file name.
    pub fn from_name(s: &str) -> Option<MembraneStep> {
        MembraneStep::ALL.into_iter().find(|c| c.name() == s)
    }
}

/// Parameters of the coupling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CouplingParams {
    /// The scheme.
    pub scheme: CouplingScheme,
    /// The delta kernel.
    pub kernel: Kernel,
    /// Membrane-to-fluid density ratio `ρ_r ≥ 1` (the paper: 1.18); enters only through
    /// the excess nodal mass `m = (ρ_r − 1)ΔV`.
    pub density_ratio: Real,
    /// `c` in `ΔV = c h a₀` (8/3 makes the smooth-mode correction dead-beat; the paper
    /// implies 1).
    pub volume_factor: Real,
    /// Extrapolated predictor multiplier `Λ* = 2Λⁿ − Λⁿ⁻¹` (DLM-IE); otherwise `Λⁿ`.
    pub extrapolate: bool,
    /// Newton–Krylov options of the solid step.
    pub newton: NewtonOptions,
    /// Largest vertex displacement per step, in grid spacings, before the step is refused.
    pub max_displacement: Real,
    /// GMRES options of the rigid-body constraint (rigid cells only).
    pub rigid: GmresOptions,
    /// Smallest distance between the constraint points of a rigid cell, in grid spacings
    /// (points on its surface, [`super::rigid::RigidBody::surface_points`]; 0: its vertices).
    pub rigid_spacing: Real,
    /// Constrain the rigid cells' interior too: a lattice of points at the same spacing
    /// inside each body ([`super::rigid::RigidBody::interior_points`]), so that the fluid
    /// the surface encloses moves rigidly by construction (Glowinski's DLM over the body's
    /// volume) rather than only through the surface constraint's kernel.
    pub rigid_interior: bool,
    /// How the rigid constraint's correction reaches the fluid.
    pub rigid_correction: RigidCorrection,
    /// The fluid's response inside the solid solve of [`CouplingScheme::DlmIe`]
    /// ([`FluidResponse::Full`] is refused with the other schemes).
    pub fluid_response: FluidResponse,
    /// The membrane's time discretisation in the monolithic solve (anything but the default
    /// is refused unless `fluid_response` is [`FluidResponse::Full`]).
    pub membrane_step: MembraneStep,
}

impl Default for CouplingParams {
    fn default() -> Self {
        CouplingParams::dlm()
    }
}

impl CouplingParams {
    /// DLM-IE with the recommended settings.
    pub fn dlm() -> Self {
        CouplingParams {
            scheme: CouplingScheme::DlmIe,
            // Peskin's kernel, not the paper's cosine kernel: see `kernel`'s module docs.
            kernel: Kernel::Peskin4,
            density_ratio: 1.18,
            volume_factor: 8.0 / 3.0,
            extrapolate: true,
            newton: NewtonOptions::default(),
            max_displacement: 1.5,
            // 1e-4: a free sphere's spin moves by 1e-7 relative against 1e-10, 1e5× below
            // its 32³ discretisation error, at 3.4 linear fluid solves per step against 8.6
            // at 1e-8 (tests/coupling_rigid.rs, `default_rigid_tolerance_is_converged`).
            rigid: GmresOptions {
                rtol: 1e-4,
                atol: 0.0,
                restart: 50,
                max_iterations: 300,
                verify: true,
            },
            rigid_spacing: 1.3,
            rigid_interior: false,
            rigid_correction: RigidCorrection::Solve,
            fluid_response: FluidResponse::Mass,
            membrane_step: MembraneStep::BackwardEuler,
        }
    }
    /// The paper's literal scheme (`c = 1`, `Λ* = Λⁿ`, `ρ_r = 1.18`).
    pub fn dlm_paper() -> Self {
        CouplingParams {
            scheme: CouplingScheme::DlmPaper,
            volume_factor: 1.0,
            extrapolate: false,
            ..CouplingParams::dlm()
        }
    }
    /// Explicit immersed boundary.
    pub fn ib() -> Self {
        CouplingParams {
            scheme: CouplingScheme::Ib,
            density_ratio: 1.0,
            extrapolate: false,
            ..CouplingParams::dlm()
        }
    }

    fn validate(&self) -> Result<(), BuildError> {
        if !(self.density_ratio.is_finite() && self.density_ratio >= 1.0) {
            return Err(BuildError::invalid(
                "coupling.density_ratio",
                format!("must be ≥ 1, got {}", self.density_ratio),
            ));
        }
        if self.scheme == CouplingScheme::DlmPaper && self.density_ratio <= 1.0 {
            return Err(BuildError::invalid(
                "coupling.density_ratio",
                "the literal scheme (dlm-paper) is singular at density ratio 1 (no mass, rigid \
                 motions in the null space of F); use a ratio > 1 or coupling = \"dlm\"",
            ));
        }
        if self.fluid_response == FluidResponse::Full && self.scheme != CouplingScheme::DlmIe {
            return Err(BuildError::invalid(
                "coupling.fluid_response",
                format!(
                    "\"full\" is a solid solve of the \"dlm\" scheme, not of \"{}\"",
                    self.scheme.name()
                ),
            ));
        }
        if self.membrane_step != MembraneStep::BackwardEuler
            && self.fluid_response != FluidResponse::Full
        {
            return Err(BuildError::invalid(
                "coupling.membrane_step",
                format!(
                    "\"{}\" is a time scheme of the monolithic solid solve; it needs \
                     fluid_response = \"full\"",
                    self.membrane_step.name()
                ),
            ));
        }
        if !(self.volume_factor.is_finite() && self.volume_factor > 0.0) {
            return Err(BuildError::invalid(
                "coupling.volume_factor",
                format!("must be positive, got {}", self.volume_factor),
            ));
        }
        if !(self.newton.tolerance.is_finite() && self.newton.tolerance > 0.0) {
            return Err(BuildError::invalid(
                "coupling.newton_tolerance",
                "must be positive",
            ));
        }
        if !(self.rigid.rtol.is_finite() && self.rigid.rtol > 0.0 && self.rigid.rtol < 1.0) {
            return Err(BuildError::invalid(
                "coupling.rigid_tolerance",
                format!("must be in (0, 1), got {}", self.rigid.rtol),
            ));
        }
        if !(self.rigid_spacing.is_finite() && self.rigid_spacing >= 0.0) {
            return Err(BuildError::invalid(
                "coupling.rigid_spacing",
                format!("must be ≥ 0, got {}", self.rigid_spacing),
            ));
        }
        if !(self.max_displacement.is_finite() && self.max_displacement > 0.0) {
            return Err(BuildError::invalid(
                "coupling.max_displacement",
                "must be positive",
            ));
        }
        Ok(())
    }
}

/// The Lagrangian state of one cell.
#[derive(Debug, Clone, PartialEq)]
pub struct CellState {
    /// Positions `Xⁿ`.
    pub x: Vec<Vec3>,
    /// Positions `Xⁿ⁻¹`.
    pub x_prev: Vec<Vec3>,
    /// Multiplier forces `Λⁿ` (for IB: the spread elastic force of the last step).
    pub lambda: Vec<Vec3>,
    /// Multiplier forces `Λⁿ⁻¹`.
    pub lambda_prev: Vec<Vec3>,
    /// A rigid cell's multiplier forces at its constraint points (lab frame) of the last two
    /// steps, `Λⁿ` and `Λⁿ⁻¹` (empty for other cells, and until the first step): the next
    /// step spreads their extrapolation as its first guess (`rigid_constraint.rs`). A
    /// length other than the solver's constraint-point count is taken as no history.
    pub constraint: Vec<Vec3>,
    /// `Λⁿ⁻¹` at the constraint points.
    pub constraint_prev: Vec<Vec3>,
    /// With a membrane viscosity ([`CoupledSolver::set_membrane_viscosity`]): the viscous
    /// force `F_vⁿ⁻¹` the last step spread (its lag, [`super::membrane_viscosity`]); empty
    /// otherwise and before the first step.
    pub viscous: Vec<Vec3>,
}

/// Fluid plus cells.
#[derive(Debug, Clone, PartialEq)]
pub struct CoupledState {
    /// The fluid.
    pub fluid: FluidState,
    /// The cells, in the solver's cell order.
    pub cells: Vec<CellState>,
    /// The time step of the last step (the membrane velocity is `(Xⁿ − Xⁿ⁻¹)/dt_prev`).
    pub dt_prev: Real,
}

/// What one coupled step did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CoupledStepStats {
    /// The fluid step.
    pub fluid: StepStats,
    /// Newton iterations (largest over the cells).
    pub newton_iterations: usize,
    /// Krylov iterations (summed over cells).
    pub krylov_iterations: usize,
    /// Residual evaluations of the solid solves (summed over cells).
    pub residual_evaluations: usize,
    /// `max |G|` (grid units) before each Newton iteration of the cell that needed most.
    pub newton_history: Vec<Real>,
    /// Relative slip `‖U − I u‖/‖U‖` after the step (0 if no vertex moved).
    pub slip: Real,
    /// RMS slip velocity `‖U − I u‖` (solver units).
    pub slip_rms: Real,
    /// RMS vertex velocity `‖U‖` (solver units).
    pub speed_rms: Real,
    /// Largest vertex displacement in grid spacings.
    pub max_displacement: Real,
    /// Wall-clock seconds: fluid step, solid solve (incl. its interpolations), transfer.
    pub seconds: [Real; 3],
    /// Sum of the nodal forces spread at `Xⁿ` (membrane, or the predictor multiplier for
    /// DLM) and of the active point forces (solver units).
    pub net_force: Vec3,
    /// Their torque about the origin (solver units).
    pub net_torque: Vec3,
    /// The contact repulsion at `Xⁿ` (default, all zero, without contact).
    pub contact: ContactStats,
    /// Wall-clock seconds of the contact evaluation (part of `seconds[2]`).
    pub contact_seconds: Real,
    /// GMRES iterations of the rigid-body constraint (0 without rigid cells).
    pub rigid_iterations: usize,
    /// Its final residual relative to the tolerance's scale, `max(‖b‖, ‖K Y₀‖, n₀‖Λ_g‖)`
    /// (`rigid_constraint.rs`): at most `rigid.rtol` when it converged.
    pub rigid_residual: Real,
    /// Linear fluid solves of the rigid-body constraint (operator applications, the final
    /// correction included; 0 without rigid cells).
    pub rigid_fluid_solves: usize,
    /// Wall-clock seconds of the rigid-body constraint (part of `seconds[1]`).
    pub rigid_seconds: Real,
    /// The membranes' viscous dissipation rate `Σ_c Uⁿ·K Uⁿ` at `Uⁿ = I(Xⁿ)uⁿ` (solver units:
    /// force × velocity; 0 without membrane viscosity), summed in cell order.
    pub membrane_dissipation: Real,
}

/// What a too-large step of a vertex says of its cell: a membrane's explicit stiffness
/// limit, or a rigid cell's constraint.
fn displacement_cause(rigid: &bool) -> &'static str {
    if *rigid {
        "a rigid cell moves as its constraint solves: look at coupling.rigid_correction \
         (\"solve\" holds at any time step) and coupling.rigid_spacing (docs/guide.md §5)"
    } else {
        "the time step is too large for this membrane"
    }
}

/// Why a coupled step failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CouplingError {
    /// A vertex left the admissible region (outside the box or too near a wall).
    #[error("cell {cell}: {error}")]
    Placement {
        /// Cell index.
        cell: usize,
        /// The vertex and why.
        error: PlacementError,
    },
    /// The solid solve did not converge.
    #[error(
        "cell {cell}: solid step: {failure}; largest residual at vertex {vertex} \
         ({residual:.3e} grid spacings)"
    )]
    Newton {
        /// Cell index.
        cell: usize,
        /// Iteration history.
        failure: NewtonFailure,
        /// The vertex with the largest residual at the last iterate.
        vertex: usize,
        /// Its residual (grid spacings).
        residual: Real,
    },
    /// A vertex moved too far in one step.
    #[error(
        "cell {cell}, vertex {vertex}: moved {moved:.3} grid spacings in one step (limit {limit}); {}",
        displacement_cause(.rigid)
    )]
    Displacement {
        /// Cell index.
        cell: usize,
        /// Whether the cell is rigid (its motion is the constraint's, not a membrane's).
        rigid: bool,
        /// Vertex index.
        vertex: usize,
        /// Displacement in grid spacings.
        moved: Real,
        /// The limit.
        limit: Real,
    },
    /// A non-finite membrane force or position.
    #[error("cell {cell}, vertex {vertex}: non-finite {quantity}")]
    NonFinite {
        /// Cell index.
        cell: usize,
        /// Vertex index.
        vertex: usize,
        /// What.
        quantity: &'static str,
    },
    /// A point of a cell's active forcing left the admissible region.
    #[error("cell {cell}: active forcing point: {error}")]
    ForcingPlacement {
        /// Cell index.
        cell: usize,
        /// The point and why.
        error: PlacementError,
    },
    /// The membrane-viscosity force could not be formed.
    #[error("cell {cell}: membrane viscosity: {error}")]
    MembraneViscosity {
        /// Cell index.
        cell: usize,
        /// Why.
        error: ViscousError,
    },
    /// The rigid-body constraint did not converge.
    #[error(
        "rigid cells (first: cell {cell}): the rigid-body constraint did not converge: relative \
         residual {residual:.3e} after {iterations} GMRES iterations"
    )]
    Rigid {
        /// The first rigid cell.
        cell: usize,
        /// GMRES iterations.
        iterations: usize,
        /// Relative residual reached.
        residual: Real,
    },
    /// The fluid step failed.
    #[error("fluid step: {0}")]
    Fluid(#[from] SolveError),
    /// The state does not match the solver.
    #[error("state: {0}")]
    State(String),
}

/// Per-cell scratch of the solid solve (reused every step).
#[derive(Debug, Default)]
struct Work {
    st_old: Stencils,
    st_trial: Stencils,
    trial_x: Vec<Vec3>,
    ju: Vec<Vec3>,
    /// `I(Xⁿ)u*` (monolithic solid solve).
    ju_star: Vec<Vec3>,
    force: Vec<Vec3>,
    lambda_star: Vec<Vec3>,
    lambda_new: Vec<Vec3>,
    x_new: Vec<Vec3>,
    y: Vec<Real>,
    precond: Option<StiffnessPreconditioner>,
    /// Active nodal forces `F^a(Xⁿ)`, fluid points and their forces, and their stencils.
    active: Vec<Vec3>,
    points: Vec<Vec3>,
    point_forces: Vec<Vec3>,
    st_points: Stencils,
    /// A placement failure found in the parallel per-cell passes (reported in cell order).
    located: Option<PlacementError>,
    /// The first vertex with a non-finite predictor force, found in the parallel pass.
    non_finite: Option<usize>,
    /// Whether the cell has an active forcing this step.
    forced: bool,
    /// Whether the cell is rigid (moved by the rigid-body constraint, stage 2b).
    rigid: bool,
    /// The cell's share `(ΣΛ*, Σ X × Λ*)` of the net force and torque.
    net: (Vec3, Vec3),
    /// Per-cell slip sums `(Σ|U − Iu|², Σ|U|²)` of the last step.
    slip: (Real, Real),
    /// Whether `st_old` holds the stencils of `x_new` (set when a step commits `x_new`; the
    /// next step then reuses them if the state's positions still equal `x_new`).
    st_old_is_x_new: bool,
    /// The cell's membrane viscosity with its local mobility (`None`: none).
    viscous: Option<ViscousMembrane>,
    /// Its scratch, the force `F_vⁿ` of this step and a failure found in stage 1.
    viscous_work: ViscousWork,
    viscous_force: Vec<Vec3>,
    viscous_error: Option<ViscousError>,
    /// `Uⁿ·K Uⁿ` of this step.
    viscous_dissipation: Real,
}

/// The coupled solver: a fluid solver, the transfer operators and the cells' mechanics.
#[derive(Debug)]
pub struct CoupledSolver {
    fluid: FluidSolver,
    transfer: Transfer,
    params: CouplingParams,
    cells: Vec<Box<dyn CellMechanics>>,
    forcings: Vec<Option<Box<dyn ActiveForcing>>>,
    dv: Vec<Vec<Real>>,
    h: Real,
    newton: NewtonKrylov,
    forcing: MacVector,
    /// Whether `forcing` may hold non-zero values (after a failed step).
    forcing_dirty: bool,
    work: Vec<Work>,
    contact: Option<Contact>,
    /// The rigid cells' constraint (`None` without rigid cells).
    rigid: Option<RigidConstraint>,
    /// An empty stencil set (the rigid cells' share of the DLM correction).
    no_stencils: Stencils,
    /// The monolithic solid solve's workspace (`fluid_response = Full` only).
    monolithic: Option<Monolithic>,
    /// The cells' interior viscosity (`None`: every cell has the fluid's viscosity).
    interior: Option<Box<InteriorViscosity>>,
}

/// The cells' interior viscosity ([`CoupledSolver::set_interior_viscosity`]): one ratio per
/// cell and the indicator's workspace, which keeps the centre field it builds each step
/// (stage 1c).
#[derive(Debug)]
struct InteriorViscosity {
    ratios: Vec<Real>,
    indicator: Indicator,
}

impl Work {
    /// Sizes the per-vertex buffers every solid rule writes (`x_new`, `lambda_new`, `ju`,
    /// `force`) for `n` vertices (no allocation once sized).
    fn size_step_buffers(&mut self, n: usize) {
        for v in [
            &mut self.x_new,
            &mut self.lambda_new,
            &mut self.ju,
            &mut self.force,
        ] {
            v.resize(n, Vec3::ZERO);
        }
    }
}

fn max_disp(a: &[Vec3], b: &[Vec3], h: Real) -> (usize, Real) {
    let mut best = (0, 0.0);
    for (k, (p, q)) in a.iter().zip(b).enumerate() {
        let d = (*p - *q).length() / h;
        if d > best.1 || !d.is_finite() {
            best = (k, d);
            if !d.is_finite() {
                break;
            }
        }
    }
    best
}

impl CoupledSolver {
    /// Couples `cells` to `fluid`. Errors: invalid parameters, a flat (2D) grid axis.
    pub fn new(
        fluid: FluidSolver,
        cells: Vec<Box<dyn CellMechanics>>,
        params: CouplingParams,
    ) -> Result<CoupledSolver, BuildError> {
        params.validate()?;
        if let Some(why) = params.rigid_correction.refusal(
            fluid.params().viscous,
            cells.len(),
            cells.first().is_some_and(|c| c.rigid().is_some()),
        ) {
            return Err(BuildError::invalid("coupling.rigid_correction", why));
        }
        let grid = fluid.grid().clone();
        if grid.topology().contains(&Topology::Flat) {
            return Err(BuildError::invalid(
                "domain.topology",
                "cells need a 3D grid (no flat axis)",
            ));
        }
        let hs = grid.h();
        let h = (hs[0] * hs[1] * hs[2]).cbrt();
        let dv = cells
            .iter()
            .map(|c| {
                c.reference_vertex_areas()
                    .iter()
                    .map(|a| params.volume_factor * h * a)
                    .collect()
            })
            .collect();
        let work: Vec<Work> = cells
            .iter()
            .map(|c| Work {
                precond: c
                    .stiffness_pairs()
                    .filter(|_| c.rigid().is_none())
                    .map(|e| StiffnessPreconditioner::new(c.vertex_count(), e)),
                rigid: c.rigid().is_some(),
                ..Default::default()
            })
            .collect();
        let rigid = RigidConstraint::new(
            &cells,
            &grid,
            params.density_ratio,
            params.rigid,
            params.rigid_spacing,
            params.rigid_interior,
            params.rigid_correction,
        );
        let monolithic = (params.fluid_response == FluidResponse::Full)
            .then(|| Monolithic::new(&grid, &work, &cells, params.membrane_step));
        Ok(CoupledSolver {
            monolithic,
            forcings: cells.iter().map(|_| None).collect(),
            transfer: Transfer::new(&grid, params.kernel),
            forcing: MacVector::zeros(&grid),
            forcing_dirty: false,
            fluid,
            params,
            cells,
            dv,
            h,
            newton: NewtonKrylov::new(params.newton),
            work,
            contact: None,
            rigid,
            no_stencils: Stencils::new(),
            interior: None,
        })
    }

    /// Sets each cell's interior-to-exterior viscosity ratio `λ` (one per cell; 1 is the
    /// fluid's own). With any `λ ≠ 1`, every step, before its fluid stage, builds the viscosity-ratio
    /// field of the cells at `Xⁿ` ([`crate::coupling::indicator`], harmonic edge means) and
    /// the fluid step solves the variable-viscosity viscous stage
    /// ([`FluidSolver::set_viscosity`]); with all `λ = 1` the step is unchanged bit for bit.
    /// The field depends only on the positions, so a restart rebuilds it exactly.
    ///
    /// Errors (naming the cell): a count other than the cells', a ratio that is not
    /// positive and finite, a ratio other than 1 on a rigid cell (it has no interior flow)
    /// or on a cell without triangles, or a fluid set-up that cannot take a viscosity field.
    pub fn set_interior_viscosity(&mut self, ratios: &[Real]) -> Result<(), BuildError> {
        if ratios.len() != self.cells.len() {
            return Err(BuildError::invalid(
                "viscosity_ratio",
                format!("{} ratios for {} cells", ratios.len(), self.cells.len()),
            ));
        }
        for (c, (&r, cell)) in ratios.iter().zip(&self.cells).enumerate() {
            let key = format!("cells[{c}].viscosity_ratio");
            if !(r.is_finite() && r > 0.0) {
                return Err(BuildError::invalid(
                    key,
                    format!("must be positive and finite, got {r}"),
                ));
            }
            if r != 1.0 && cell.rigid().is_some() {
                return Err(BuildError::invalid(
                    key,
                    "a rigid cell has no interior flow, so no interior viscosity",
                ));
            }
            if r != 1.0 && cell.triangles().is_none() {
                return Err(BuildError::invalid(
                    key,
                    "the cell has no closed surface to enclose an interior",
                ));
            }
        }
        if ratios.iter().all(|&r| r == 1.0) {
            self.interior = None;
            self.refresh_viscous_mobility();
            return self.fluid.set_viscosity(None);
        }
        let grid = self.fluid.grid().clone();
        // Checks the fluid set-up before the first step needs it.
        self.fluid
            .set_viscosity(Some(ViscosityField::uniform(&grid, 1.0)?))?;
        self.interior = Some(Box::new(InteriorViscosity {
            ratios: ratios.to_vec(),
            indicator: Indicator::new(&grid)?,
        }));
        self.refresh_viscous_mobility();
        Ok(())
    }

    /// Sets each cell's membrane (surface) viscosity (one per cell; [`MembraneViscosity::NONE`]
    /// for none). With any non-zero viscosity the explicit-IB step adds the membrane's viscous
    /// force `F_v = −K(Xⁿ) U`, implicit against a local mobility and lagged one step
    /// ([`super::membrane_viscosity`]); with none the step is unchanged bit for bit.
    ///
    /// Errors (naming the cell): a count other than the cells', a viscosity that is negative
    /// or not finite, a viscosity on a rigid cell or on a cell without triangles, a coupling
    /// scheme other than `ib` (the DLM schemes' solid solve does not carry it), or a viscous
    /// step other than backward Euler.
    pub fn set_membrane_viscosity(
        &mut self,
        viscosities: &[MembraneViscosity],
    ) -> Result<(), BuildError> {
        if viscosities.len() != self.cells.len() {
            return Err(BuildError::invalid(
                "membrane viscosity",
                format!(
                    "{} viscosities for {} cells",
                    viscosities.len(),
                    self.cells.len()
                ),
            ));
        }
        for (c, (v, cell)) in viscosities.iter().zip(&self.cells).enumerate() {
            for (name, value) in [
                ("shear_viscosity", v.shear),
                ("dilatational_viscosity", v.dilatational),
            ] {
                let key = format!("cells[{c}].membrane.{name}");
                if !(value.is_finite() && value >= 0.0) {
                    return Err(BuildError::invalid(
                        key,
                        format!("must be non-negative and finite, got {value}"),
                    ));
                }
                if value != 0.0 && cell.rigid().is_some() {
                    return Err(BuildError::invalid(
                        key,
                        "a rigid cell has no deforming membrane to dissipate in",
                    ));
                }
                if value != 0.0 && cell.triangles().is_none() {
                    return Err(BuildError::invalid(
                        key,
                        "the cell has no triangulated surface to carry a membrane viscosity",
                    ));
                }
                if value != 0.0 && self.fluid.params().viscous != ViscousScheme::BackwardEuler {
                    return Err(BuildError::invalid(
                        key,
                        "a membrane viscosity needs fluid.viscous = \"backward-euler\" \
                         (Crank–Nicolson's ringing grid modes make its lagged force diverge)",
                    ));
                }
                if value != 0.0 && self.params.scheme != CouplingScheme::Ib {
                    return Err(BuildError::invalid(
                        key,
                        format!(
                            "a membrane viscosity needs coupling.scheme = \"ib\" (the {} \
                             solid solve does not carry it)",
                            self.params.scheme.name()
                        ),
                    ));
                }
            }
        }
        for (w, v) in self.work.iter_mut().zip(viscosities) {
            w.viscous = (!v.is_zero()).then_some(ViscousMembrane {
                viscosity: *v,
                mobility: 0.0,
            });
        }
        self.refresh_viscous_mobility();
        Ok(())
    }

    /// The cells' membrane viscosities with their local mobilities (`None`: a cell without).
    pub fn membrane_viscosity(&self) -> impl Iterator<Item = Option<ViscousMembrane>> + '_ {
        self.work.iter().map(|w| w.viscous)
    }

    /// Overrides the local mobility of cell `c`'s implicit viscous force (0: the explicit
    /// force). For studies of the scheme's stability; the default is
    /// `1/(6π µ min(1, λ) h)`. Nothing happens for a cell without membrane viscosity.
    pub fn set_viscous_mobility(&mut self, c: usize, mobility: Real) {
        if let Some(v) = self.work.get_mut(c).and_then(|w| w.viscous.as_mut()) {
            v.mobility = mobility;
        }
    }

    /// The local mobility `m = 1/(6π µ min(1, λ_c) h)` of every cell with a membrane
    /// viscosity (µ = 1/Re in solver units, λ_c its interior ratio).
    fn refresh_viscous_mobility(&mut self) {
        let mu = 1.0 / self.fluid.params().reynolds;
        let h = self.h;
        let ratios = self.interior.as_ref().map(|i| i.ratios.clone());
        for (c, w) in self.work.iter_mut().enumerate() {
            if let Some(v) = w.viscous.as_mut() {
                let lambda = ratios.as_ref().map_or(1.0, |r| r[c]);
                v.mobility = 1.0 / (6.0 * std::f64::consts::PI * mu * lambda.min(1.0) * h);
            }
        }
    }

    /// How the fluid step solves the interior viscosities' field
    /// ([`crate::fluid::viscosity::ContrastScheme`]).
    pub fn set_contrast_scheme(&mut self, scheme: crate::fluid::viscosity::ContrastScheme) {
        self.fluid.set_contrast_scheme(scheme);
    }

    /// The cells' interior viscosity ratios, if any differs from 1.
    pub fn interior_viscosity(&self) -> Option<&[Real]> {
        self.interior.as_ref().map(|i| &i.ratios[..])
    }

    /// Stage 1c: the viscosity-ratio field of the cells at `Xⁿ` handed to the fluid
    /// (nothing without interior viscosities), on the kernel weights stage 1 located.
    fn update_viscosity(&mut self, state: &CoupledState) -> Result<(), CouplingError> {
        let Some(iv) = self.interior.as_deref_mut() else {
            return Ok(());
        };
        let (cells, ratios, work) = (&self.cells, &iv.ratios, &self.work);
        iv.indicator
            .viscosity_ratio_of(&self.transfer, cells.len(), |c| {
                let triangles = cells[c].triangles()?;
                (ratios[c] != 1.0).then_some(InteriorCell {
                    triangles,
                    x: &state.cells[c].x,
                    ratio: ratios[c],
                    stencils: Some(&work[c].st_old),
                })
            })?;
        let grid = self.fluid.grid().clone();
        match self.fluid.viscosity_mut() {
            Some(field) => field.set_centres_in(
                &grid,
                iv.indicator.ratio(),
                EdgeAverage::Harmonic,
                iv.indicator.changed(),
            ),
            None => Err(BuildError::invalid(
                "viscosity",
                "the fluid lost its viscosity field",
            )),
        }
        .map_err(|e| CouplingError::State(e.to_string()))
    }

    /// The fluid solver.
    pub fn fluid(&self) -> &FluidSolver {
        &self.fluid
    }
    /// The transfer operators.
    pub fn transfer(&self) -> &Transfer {
        &self.transfer
    }
    /// The parameters.
    pub fn params(&self) -> &CouplingParams {
        &self.params
    }
    /// The cells' mechanics.
    pub fn cells(&self) -> &[Box<dyn CellMechanics>] {
        &self.cells
    }
    /// Attaches an active forcing to cell `c` (replacing any earlier one; `None` removes
    /// it). Call before [`CoupledSolver::initial_state`], whose DLM multiplier includes it.
    /// Errors: no such cell, or a forcing built for another vertex count.
    pub fn set_forcing(
        &mut self,
        c: usize,
        forcing: Option<Box<dyn ActiveForcing>>,
    ) -> Result<(), BuildError> {
        let Some(cell) = self.cells.get(c) else {
            return Err(BuildError::invalid("forcing", format!("no cell {c}")));
        };
        if let Some(f) = &forcing {
            if f.vertex_count() != cell.vertex_count() {
                return Err(BuildError::invalid(
                    "forcing",
                    format!(
                        "built for {} vertices, cell {c} has {}",
                        f.vertex_count(),
                        cell.vertex_count()
                    ),
                ));
            }
            let w = &mut self.work[c];
            w.points = vec![Vec3::ZERO; f.point_count()];
            w.point_forces = vec![Vec3::ZERO; f.point_count()];
        }
        self.forcings[c] = forcing;
        Ok(())
    }
    /// Sets the cell–cell and cell–wall repulsion (`None` removes it). Call before
    /// [`CoupledSolver::initial_state`], whose DLM multiplier includes it. Errors: a
    /// repulsion built on a grid box different from the fluid's.
    pub fn set_contact(&mut self, contact: Option<Contact>) -> Result<(), BuildError> {
        if let Some(c) = &contact {
            let g = self.fluid.grid();
            if c.box_of() != (g.origin(), g.lengths()) {
                return Err(BuildError::invalid(
                    "contact",
                    "built for a different domain box than the fluid's",
                ));
            }
        }
        self.contact = contact;
        Ok(())
    }
    /// The repulsion, if any.
    pub fn contact(&self) -> Option<&Contact> {
        self.contact.as_ref()
    }
    /// The active forcing of cell `c`, if any.
    pub fn forcing(&self, c: usize) -> Option<&dyn ActiveForcing> {
        self.forcings.get(c).and_then(|f| f.as_deref())
    }
    /// Effective nodal volumes `ΔV_k` of cell `c`.
    pub fn effective_volumes(&self, c: usize) -> &[Real] {
        &self.dv[c]
    }
    /// The grid spacing `h` used in `ΔV` and in the residual scaling.
    pub fn h(&self) -> Real {
        self.h
    }

    /// The initial coupled state: fluid `fluid`, cells at `positions` at rest, with
    /// `Λ⁰ = Λ⁻¹ = F(X⁰)` (DLM) — not zero, which would give a start-up shock.
    pub fn initial_state(
        &self,
        fluid: FluidState,
        positions: Vec<Vec<Vec3>>,
    ) -> Result<CoupledState, CouplingError> {
        if positions.len() != self.cells.len() {
            return Err(CouplingError::State(format!(
                "{} position sets for {} cells",
                positions.len(),
                self.cells.len()
            )));
        }
        for (c, x) in positions.iter().enumerate() {
            if x.len() != self.cells[c].vertex_count() {
                return Err(CouplingError::State(format!(
                    "cell {c}: {} positions for {} vertices",
                    x.len(),
                    self.cells[c].vertex_count()
                )));
            }
        }
        let mut contact = self.contact.clone();
        if let Some(ct) = contact.as_mut() {
            ct.evaluate(positions.iter().map(|x| x.as_slice()));
        }
        let mut cells = Vec::with_capacity(positions.len());
        for (c, x) in positions.into_iter().enumerate() {
            if x.len() != self.cells[c].vertex_count() {
                return Err(CouplingError::State(format!(
                    "cell {c}: {} positions for {} vertices",
                    x.len(),
                    self.cells[c].vertex_count()
                )));
            }
            self.transfer
                .check_positions(&x)
                .map_err(|error| CouplingError::Placement { cell: c, error })?;
            let mut f = match &contact {
                Some(ct) => ct.forces(c).to_vec(),
                None => vec![Vec3::ZERO; x.len()],
            };
            self.cells[c].add_forces(&x, &mut f);
            if let Some(fa) = &self.forcings[c] {
                let mut pts = vec![Vec3::ZERO; fa.point_count()];
                let mut g = pts.clone();
                fa.evaluate(&x, &mut f, &mut pts, &mut g);
                self.transfer
                    .check_positions(&pts)
                    .map_err(|error| CouplingError::ForcingPlacement { cell: c, error })?;
            }
            if let Some(k) = f.iter().position(|v| !v.is_finite()) {
                return Err(CouplingError::NonFinite {
                    cell: c,
                    vertex: k,
                    quantity: "initial elastic force",
                });
            }
            if let Some(b) = self.cells[c].rigid() {
                // The positions must be a rigid image of the body's shape; its multiplier
                // starts at zero (the constraint determines it in the first step).
                let err = b.rigidity_error(&x);
                if !(err <= 1e-9 * b.radius().max(Real::MIN_POSITIVE)) {
                    return Err(CouplingError::State(format!(
                        "cell {c}: rigid, but its positions are not a rigid motion of its shape \
                         (largest deviation {err:.3e})"
                    )));
                }
                f.iter_mut().for_each(|v| *v = Vec3::ZERO);
            }
            cells.push(CellState {
                x_prev: x.clone(),
                x,
                lambda_prev: f.clone(),
                lambda: f,
                constraint: Vec::new(),
                constraint_prev: Vec::new(),
                viscous: Vec::new(),
            });
        }
        Ok(CoupledState {
            fluid,
            cells,
            dt_prev: 0.0,
        })
    }

    /// For a rigid cell `c`: the force and torque about its centroid that it exerted on the
    /// fluid in the last step (the sum of its constraint points' multiplier, which its
    /// vertices do not carry), and that multiplier; `None` for other cells.
    pub fn rigid_load(&self, c: usize) -> Option<((Vec3, Vec3), &[Vec3])> {
        self.rigid.as_ref().and_then(|r| r.load(c))
    }

    /// Elastic energy of every cell, summed (solver units).
    pub fn elastic_energy(&self, state: &CoupledState) -> Real {
        self.cells
            .iter()
            .zip(&state.cells)
            .map(|(m, s)| m.energy(&s.x))
            .sum()
    }

    /// Kinetic energy: fluid `½Σ|u|²h³` plus the excess membrane mass `½Σ m|U|²`.
    pub fn kinetic_energy(&self, state: &CoupledState) -> Real {
        let mut e = crate::fluid::stepper::kinetic_energy(self.fluid.grid(), &state.fluid.u);
        if state.dt_prev > 0.0 && self.params.scheme != CouplingScheme::Ib {
            let r = self.params.density_ratio - 1.0;
            for (c, s) in state.cells.iter().enumerate() {
                for k in 0..s.x.len() {
                    let u = (s.x[k] - s.x_prev[k]) / state.dt_prev;
                    e += 0.5 * r * self.dv[c][k] * u.length_squared();
                }
            }
        }
        e
    }

    /// Total momentum: fluid `Σ u h³` (each component over its faces) plus `Σ m U`.
    pub fn momentum(&self, state: &CoupledState) -> Vec3 {
        let mut p = self.transfer.total(&state.fluid.u);
        if state.dt_prev > 0.0 && self.params.scheme != CouplingScheme::Ib {
            let r = self.params.density_ratio - 1.0;
            for (c, s) in state.cells.iter().enumerate() {
                for k in 0..s.x.len() {
                    p += r * self.dv[c][k] * (s.x[k] - s.x_prev[k]) / state.dt_prev;
                }
            }
        }
        p
    }
}
