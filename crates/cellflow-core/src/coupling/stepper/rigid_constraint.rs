//! Stage 2b of the coupled step: the rigid-body constraint of every rigid cell, solved
//! together (their hydrodynamic interaction is inside the fluid response).
//!
//! Unknowns, stacked per rigid cell `b`: the multiplier increment `ΔΛ_b` at its constraint
//! points `P` (3 per point) and `Y_b = (U_b, ω_b)`. The multiplier is `Λ = Λ_g + ΔΛ`, where
//! the first guess `Λ_g` was spread in stage 1b ([`RigidConstraint::predict`]), so that
//! `u*` already holds its response: `Λ_g = Λⁿ + r (Λⁿ − Λⁿ⁻¹)`, `r = Δt/Δtⁿ⁻¹`, from the
//! history kept in the state (`CellState::constraint`, lab frame), less the rigid
//! distribution that makes its force and torque the body's load exactly. With
//! `N = I(Pⁿ) A S(Pⁿ)` (interpolated linear fluid response to spread point forces,
//! [`crate::fluid::FluidSolver::linear_response`]), `K` the rigid velocity map,
//! `D = diag(M_ex, J_ex)/Δt` (see [`crate::coupling::rigid`]):
//!
//! ```text
//! [  N   −K ] [ΔΛ]   [ −I u*                               ]
//! [ −Kᵀ  −D ] [Y ] = [ −(F_ext, T_ext) − D Yⁿ + Kᵀ Λ_g     ]     (free body)
//!              Y     =   Y_prescribed                             (prescribed body)
//! ```
//!
//! The force and torque rows are scaled by `n₀` and `n₀/r_b` (`n₀` the mean self-mobility of
//! a vertex, `r_b` the body radius) so that every row is a velocity. Solved by restarted
//! flexible GMRES ([`crate::coupling::gmres`]); one iteration is one spreading, one linear
//! fluid solve and one interpolation. From the initial guess `(0, Yⁿ)` (free) its residual
//! is known without a solve. **Tolerance:** `‖r‖₂ ≤ rtol · max(‖b‖₂, ‖K Y₀‖₂, n₀‖Λ_g‖₂)`:
//! the slip at the constraint points relative to the velocity scale there (the body's own
//! velocity, or the velocity its multiplier imposes, `‖b‖` alone being small once the guess
//! is good). The default `rtol = 1e-4` moves a free sphere's spin by ~1e-7 relative against
//! 1e-10 (`tests/coupling_rigid.rs`). **Cost:** the fluid responses of GMRES's first
//! [`KEPT`] applications are kept; when it converges within them on its first cycle's
//! (Givens) estimate, the iterate's response `uⁿ⁺¹ − u*` is their combination with the
//! cycle's coefficients — one linear solve per iteration and none more (the rigid platelet
//! needs one); otherwise GMRES ends on the true residual of its iterate and keeps that
//! response; a guess within the tolerance costs no solve at all.
//!
//! **Lagged correction** ([`RigidCorrection::Lagged`]). GMRES's first iteration scales the
//! preconditioned slip `P⁻¹r₀` by 0.998–1.0002 and removes 99.5–99.9 % of it on the rigid
//! platelet (measured), so `P⁻¹r₀` alone gives the step's `ΔΛ` and `Y` as well as the
//! iteration does; what the iteration's linear solve adds is the field's share
//! `A S ΔΛ`. The lagged correction takes `z = z₀ + P⁻¹r₀` and leaves the field at `u*`:
//! the next step's guess (`Λⁿ`, see below) spreads the corrected multiplier, and its slip
//! holds what the field lacked. No linear fluid solve. Its error is the field's memory of
//! the missing `δu = A S ΔΛ`: the next step's velocity keeps a factor `a_k` of each mode of
//! it, `a_k = 1/(1 + νΔt k²)` for backward-Euler viscosity (for Crank–Nicolson
//! `(1 − νΔtk²/2)/(1 + νΔtk²/2) → −1` at the grid scale). With the guess `Λ_g = Λⁿ` a mode's
//! error obeys `d_{n+1} = a(d_n − d_{n−1})`, roots `|z|² = a < 1`: stable at every `a` of
//! backward Euler and unstable at Crank–Nicolson's `a = −1` (refused when building); with the
//! linear extrapolation it obeys `z³ = a(z − 1)²`, unstable for `a > ½` — the strain modes
//! at the box scale (`a → 1`), measured: the slip grew ×1.3 per step — so the lagged mode
//! keeps `Λⁿ`. The field ends the step with the slip its guess had (6.7e-3 … 7.9e-3 of the
//! velocity scale on the shipped rigid platelet after its first steps, 3.2e-2 at most,
//! reported as `rigid_residual`); the body's motion is
//! that of the solved step: the 0.47 platelet's half period at 40³ differs from the solved
//! one by 4e-5 relative (`cellflow validate rigid`; before the regularisation floor below,
//! 7e-6 at 40³ and 2e-6 at 64³, and 2e-5 and 1e-4 at 10× and 100× the Reynolds number,
//! viscous memory 0.5 and 0.9 at the body scale; BENCHMARKS.md). The difference is
//! first order in Δt and below the solve's own time error (a sphere translating 0.5 h per
//! step: 0.6 % against 1.6 %, `tests/coupling_rigid.rs`); walls are not in `Ñ`, so a body
//! near one lags more (3.2 h from a wall: spin 0.27 %, velocity 1 %). A step whose guess
//! slips by more than [`RIGID_LAG_SLIP`] (the first, with no history) is solved.
//!
//! **Preconditioner** (after Kallemov et al. 2016, §4): per body, the exact solve of the
//! system above with `N` replaced by a dense approximation `Ñ` built once per shape and time
//! step: the response of the grid to a unit point force at the domain centre `x_s`,
//! `G(r)_{:,d} = I(x_s + r) A S(x_s) e_d` (three linear solves), gives
//! `Ñ_ij = G(r_i − r_j)` over the body-frame vertices, symmetrised and Cholesky-factored
//! (faer). The grid operator is nearly translation invariant and nearly isotropic (the
//! kernels' grid dependence is a few per cent), so `Ñ` serves the body at any position and
//! orientation (residuals are rotated into the body frame). The Schur complement
//! `KᵀÑ⁻¹K + D` (6 × 6) is factored with it. Walls are not in `Ñ`; GMRES supplies them.
//! `Ñ` depends only on the grid, kernel, time step and shape, and the initial guess
//! `(Λ_g, Yⁿ)` only on the state, so a restart rebuilds the same solve (restarts stay
//! bit-identical).
//!
//! **Regularisation.** `Ñ` is factored as `Ñ + ε n₀ I` with `ε =` [`REGULARISATION`]
//! (5 × 10⁻²). Constraint points closer than the kernel's width make `Ñ` nearly singular
//! (its smallest eigenvalues → 0 as the spacing falls below ~1.3 h), and in those modes
//! the grid's true response `N` at the body's position differs from `Ñ` (built at the
//! domain centre; the kernel's dependence on a point's offset from the grid, a few per cent
//! of `n₀`) by far more than `Ñ` itself: a mode with eigenvalues `λ` of `N` and `λ̃` of `Ñ`
//! is corrected by `μ = λ / λ̃` of what it needs. GMRES absorbs any `μ`; the lagged
//! correction, which applies `P⁻¹` once per step and lets the field carry the rest, does
//! not: a mode with `μ > 2` overshoots by more than it corrects and grows every step.
//! Measured (this commit, the shipped rigid platelet at 40³, Δt = 1e-5 s): unregularised,
//! `coupling.rigid_spacing = 1.2` and `1.1` blew up in 20–40 steps (CFL 0.39 → 2 at
//! ×2 a step), `0.9` in 7. With the floor, `μ = λ/(λ̃ + ε n₀) ≤ 1 + δ/ε` for a mismatch
//! `|λ − λ̃| ≤ δ n₀`, below 2 for `δ < ε`; the lagged half period then agrees with the
//! solve's within 1.5e-4 from 1.0 h up and 3.7e-3 at 0.9 h (`docs/validation/rigid.md`,
//! "The lagged correction at dense constraint points"; `ε = 2e-2` held as well, `1e-2`
//! did not at 0.9 h). At the default 1.3 h the floor moves the shipped case's lagged half
//! period by 4e-5 relative and the solved one by 5e-6, and the solve's GMRES takes about
//! as many iterations (the shipped case solved, 100 steps: 1.10 a step against 1.04
//! unregularised; 1.36 against 1.32 at 1.0 h).

use faer::linalg::solvers::Solve;
use faer::{Mat, MatMut, Side};
use glam::DMat3;
use rayon::prelude::*;

use super::mobility::GridResponse;
use super::{CoupledState, CoupledStepStats, CouplingError, RigidCorrection, Work, RIGID_LAG_SLIP};
use crate::coupling::cell::CellMechanics;
use crate::coupling::gmres::{Gmres, GmresOptions};
use crate::coupling::rigid::{Pose, RigidBody, RigidMotion};
use crate::coupling::transfer::{Stencils, Transfer};
use crate::error::SolveError;
use crate::field::{Field, MacVector};
use crate::fluid::stepper::FluidSolver;
use crate::grid::Center;
use crate::real::{Real, Vec3};

/// The floor of the preconditioner's regularisation, `Ñ + ε n₀ I`, as a fraction of the
/// mean self-mobility `n₀` (module docs, "Regularisation"); raised once, ×100, if the
/// Cholesky factorisation fails.
pub const REGULARISATION: Real = 5e-2;

/// One rigid cell in the stacked system.
#[derive(Debug)]
struct Entry {
    cell: usize,
    offset: usize,
    /// The number of constraint points (body frame: the shape's `reference`).
    n: usize,
    /// Their positions and kernel weights at Xⁿ.
    xm: Vec<Vec3>,
    st: Stencils,
    shape: usize,
    motion: RigidMotion,
    /// Pose at Xⁿ, lever arms X_k − g, the rigid velocity of the last step, the external
    /// force and torque of this step, the lab-frame excess inertia J_ex/Δt.
    pose: Pose,
    arm: Vec<Vec3>,
    y_prev: (Vec3, Vec3),
    ext: (Vec3, Vec3),
    j_lab: DMat3,
    /// The first guess `Λ_g` at the constraint points (spread in stage 1b).
    guess: Vec<Vec3>,
    /// The multiplier of the last step at the constraint points, and its force and torque
    /// about the centroid (what the body exerts on the fluid).
    lambda: Vec<Vec3>,
    load: (Vec3, Vec3),
}

/// The dense preconditioner of one shape.
struct Shape {
    /// The constraint points: the surface's (the first `surface`, which identify a
    /// shape), then the interior's when the volume is constrained.
    surface: usize,
    reference: Vec<Vec3>,
    radius: Real,
    m_ex: Real,
    j_ex: DMat3,
    /// Built for this time step (bits).
    dt_bits: Option<u64>,
    llt: Option<faer::linalg::solvers::Llt<Real>>,
    /// Ñ⁻¹K, 3n × 6, column-major.
    c: Vec<Real>,
    schur: Option<faer::linalg::solvers::Llt<Real>>,
    /// Mean diagonal of Ñ (vertex self-mobility).
    n0: Real,
}

impl std::fmt::Debug for Shape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Shape")
            .field("vertices", &self.reference.len())
            .field("n0", &self.n0)
            .finish()
    }
}

/// Scratch of the operator (one per entry).
#[derive(Debug, Default)]
struct Scratch {
    dl: Vec<Vec3>,
    iu: Vec<Vec3>,
}

/// The rigid cells of a coupled solver and the workspace of their constraint.
#[derive(Debug)]
pub(super) struct RigidConstraint {
    entries: Vec<Entry>,
    shapes: Vec<Shape>,
    scratch: Vec<Scratch>,
    pc_buf: Vec<Real>,
    options: GmresOptions,
    gmres: Gmres,
    force: MacVector,
    du: MacVector,
    dp: Field<Center>,
    z: Vec<Real>,
    b: Vec<Real>,
    r0: Vec<Real>,
    /// The lagged correction `P⁻¹ r₀`.
    dz: Vec<Real>,
    correction: RigidCorrection,
    response: GridResponse,
    /// The fluid responses `(δu, δp)` of GMRES's first [`KEPT`] operator applications
    /// (allocated at the first solve): the iterate's response is their combination.
    kept: Vec<(MacVector, Field<Center>)>,
}

/// How many Krylov vectors' fluid responses the constraint keeps (each is four grid
/// fields); the rigid platelet needs about one GMRES iteration per step.
const KEPT: usize = 2;

fn body(cells: &[Box<dyn CellMechanics>], c: usize) -> &RigidBody {
    cells[c]
        .rigid()
        .expect("rigid constraint entries are rigid cells")
}

/// `K Y` at vertex arm `r`.
#[inline]
fn rigid_velocity(y: &[Real], r: Vec3) -> Vec3 {
    let u = Vec3::new(y[0], y[1], y[2]);
    let w = Vec3::new(y[3], y[4], y[5]);
    u + w.cross(r)
}

impl RigidConstraint {
    /// The constraint of the rigid cells among `cells` (`None` if there are none).
    pub(super) fn new(
        cells: &[Box<dyn CellMechanics>],
        grid: &crate::grid::Grid,
        density_ratio: Real,
        options: GmresOptions,
        spacing: Real,
        interior: bool,
        correction: RigidCorrection,
    ) -> Option<RigidConstraint> {
        let h = grid.h().iter().copied().fold(Real::INFINITY, Real::min);
        let mut entries = Vec::new();
        let mut shapes: Vec<Shape> = Vec::new();
        let mut offset = 0;
        for (c, cell) in cells.iter().enumerate() {
            let Some(b) = cell.rigid() else { continue };
            let surface = if spacing > 0.0 {
                b.surface_points(spacing * h)
            } else {
                b.reference().to_vec()
            };
            let shape = match shapes
                .iter()
                .position(|s| s.reference[..s.surface] == surface[..])
            {
                Some(s) => s,
                None => {
                    let inside = if interior {
                        // At the vertices' spacing when the surface points are the vertices.
                        let s = if spacing > 0.0 { spacing * h } else { h };
                        b.interior_points(s, &surface)
                    } else {
                        Vec::new()
                    };
                    let n_surface = surface.len();
                    let mut reference = surface;
                    reference.extend(inside);
                    shapes.push(Shape {
                        surface: n_surface,
                        reference,
                        radius: b.radius(),
                        m_ex: (density_ratio - 1.0) * b.volume(),
                        j_ex: b.inertia() * (density_ratio - 1.0),
                        dt_bits: None,
                        llt: None,
                        c: Vec::new(),
                        schur: None,
                        n0: 1.0,
                    });
                    shapes.len() - 1
                }
            };
            let n = shapes[shape].reference.len();
            entries.push(Entry {
                cell: c,
                offset,
                n,
                xm: vec![Vec3::ZERO; n],
                st: Stencils::new(),
                shape,
                motion: b.motion(),
                pose: b.pose(b.reference()),
                arm: vec![Vec3::ZERO; n],
                y_prev: (Vec3::ZERO, Vec3::ZERO),
                ext: (Vec3::ZERO, Vec3::ZERO),
                j_lab: DMat3::ZERO,
                guess: vec![Vec3::ZERO; n],
                lambda: vec![Vec3::ZERO; n],
                load: (Vec3::ZERO, Vec3::ZERO),
            });
            offset += 3 * n + 6;
        }
        if entries.is_empty() {
            return None;
        }
        let max_n = entries.iter().map(|e| e.n).max().unwrap_or(0);
        Some(RigidConstraint {
            scratch: entries
                .iter()
                .map(|e| Scratch {
                    dl: vec![Vec3::ZERO; e.n],
                    iu: vec![Vec3::ZERO; e.n],
                })
                .collect(),
            pc_buf: vec![0.0; 3 * max_n + 6],
            entries,
            shapes,
            options,
            gmres: Gmres::default(),
            force: MacVector::zeros(grid),
            du: MacVector::zeros(grid),
            dp: Field::zeros(grid),
            z: vec![0.0; offset],
            b: vec![0.0; offset],
            r0: vec![0.0; offset],
            dz: vec![0.0; offset],
            correction,
            response: GridResponse::new(grid),
            kept: Vec::new(),
        })
    }

    /// The force and torque (about the centroid) rigid cell `c` exerted on the fluid in the
    /// last step, and its constraint points' multiplier; `None` if `c` is not rigid.
    pub(super) fn load(&self, c: usize) -> Option<((Vec3, Vec3), &[Vec3])> {
        self.entries
            .iter()
            .find(|e| e.cell == c)
            .map(|e| (e.load, e.lambda.as_slice()))
    }

    /// Stage 1b: each rigid cell's pose, velocity and constraint points at `Xⁿ`, their kernel
    /// weights, and the first guess `Λ_g = Λⁿ + r (Λⁿ − Λⁿ⁻¹)` (`r = Δt/Δtⁿ⁻¹`; `Λⁿ`
    /// alone, or zero, without that history in the state) spread onto `forcing`, so that
    /// the fluid step's `u*` already holds its response.
    pub(super) fn predict(
        &mut self,
        cells: &[Box<dyn CellMechanics>],
        state: &CoupledState,
        transfer: &Transfer,
        work: &[Work],
        forcing: &mut MacVector,
        dt: Real,
    ) -> Result<(), CouplingError> {
        for e in self.entries.iter_mut() {
            let b = body(cells, e.cell);
            let cs = &state.cells[e.cell];
            let w = &work[e.cell];
            let shape = &self.shapes[e.shape];
            e.pose = b.pose(&cs.x);
            let prev = b.pose(&cs.x_prev);
            e.y_prev = b.velocity_between(&prev, &e.pose, state.dt_prev);
            for k in 0..e.n {
                e.arm[k] = e.pose.rotation * shape.reference[k];
                e.xm[k] = e.pose.centre + e.arm[k];
            }
            transfer
                .locate(&e.xm, &mut e.st)
                .map_err(|error| CouplingError::Placement {
                    cell: e.cell,
                    error,
                })?;
            let (l, lp) = (&cs.constraint, &cs.constraint_prev);
            if l.len() != e.n {
                e.guess.iter_mut().for_each(|g| *g = Vec3::ZERO);
            } else if lp.len() != e.n || !(state.dt_prev > 0.0) {
                e.guess.copy_from_slice(l);
            } else {
                // The lagged correction keeps `Λⁿ` (module docs: the linear extrapolation
                // makes its lag unstable).
                let r = match self.correction {
                    RigidCorrection::Solve => dt / state.dt_prev,
                    RigidCorrection::Lagged => 0.0,
                };
                for k in 0..e.n {
                    e.guess[k] = l[k] + r * (l[k] - lp[k]);
                }
            }
            // The external load of this step: the motion's plus the active and contact nodal
            // forces at Xⁿ (stage 1).
            let (mut f, mut t) = match e.motion {
                RigidMotion::Free { force, torque } => (force, torque),
                RigidMotion::Prescribed { .. } => (Vec3::ZERO, Vec3::ZERO),
            };
            for (x, fa) in cs.x.iter().zip(&w.active) {
                f += *fa;
                t += (*x - e.pose.centre).cross(*fa);
            }
            e.ext = (f, t);
            // A free body's guess carries exactly its load: the multiplier of the last
            // step balanced its load about the last step's lever arms, so the difference
            // (δF, δT) is removed by subtracting the rigid distribution a + ω' × (r − c̄)
            // (c̄ the points' centroid, a = δF/n, J' ω' = δT − c̄ × δF with
            // J' = Σ(|r − c̄|²𝟙 − (r − c̄)(r − c̄)ᵀ)); the constraint's force and torque rows
            // then start, and stay, satisfied to round-off, and `ΔΛ` carries the rest.
            if matches!(e.motion, RigidMotion::Free { .. }) && e.n > 0 {
                let n = e.n as Real;
                let c = e.arm.iter().copied().sum::<Vec3>() / n;
                let (mut gf, mut gt) = (Vec3::ZERO, Vec3::ZERO);
                let mut j = DMat3::ZERO;
                for (g, r) in e.guess.iter().zip(&e.arm) {
                    gf += *g;
                    gt += r.cross(*g);
                    let q = *r - c;
                    j += DMat3::from_diagonal(Vec3::splat(q.length_squared()))
                        - DMat3::from_cols(q * q.x, q * q.y, q * q.z);
                }
                let (df, dt_) = (gf - e.ext.0, gt - e.ext.1);
                let a = df / n;
                let w = dt_ - c.cross(df);
                let dw = if j.determinant().abs() > 0.0 {
                    j.inverse() * w
                } else {
                    Vec3::ZERO
                };
                for (g, r) in e.guess.iter_mut().zip(&e.arm) {
                    *g -= a + dw.cross(*r - c);
                }
            }
            if let Some(k) = e.guess.iter().position(|g| !g.is_finite()) {
                return Err(CouplingError::NonFinite {
                    cell: e.cell,
                    vertex: k,
                    quantity: "rigid multiplier (constraint point)",
                });
            }
        }
        let entries = &self.entries;
        transfer.spread_sets(
            entries.len(),
            |i| (&entries[i].st, entries[i].guess.as_slice()),
            forcing,
        );
        Ok(())
    }

    /// Zeroes the faces of `forcing` that [`RigidConstraint::predict`] wrote.
    pub(super) fn clear_guess(&self, transfer: &Transfer, forcing: &mut MacVector) {
        clear_increment(&self.entries, transfer, forcing);
    }

    /// The number of stencils [`RigidConstraint::predict`] spread (for the forcing's clear).
    pub(super) fn stencil_count(&self) -> usize {
        self.entries.iter().map(|e| e.st.len()).sum()
    }

    /// Stage 5: each rigid cell's multiplier history in the state, `Λⁿ⁻¹ ← Λⁿ ← Λⁿ⁺¹`.
    pub(super) fn commit(&self, state: &mut CoupledState) {
        for e in &self.entries {
            let cs = &mut state.cells[e.cell];
            std::mem::swap(&mut cs.constraint_prev, &mut cs.constraint);
            cs.constraint.clear();
            cs.constraint.extend_from_slice(&e.lambda);
        }
    }

    /// Builds the dense preconditioner of every shape for `dt` (when not built for it).
    fn build(
        &mut self,
        fluid: &mut FluidSolver,
        transfer: &Transfer,
        dt: Real,
    ) -> Result<(), CouplingError> {
        if self.shapes.iter().all(|s| s.dt_bits == Some(dt.to_bits())) {
            return Ok(());
        }
        // The grid's response to a unit point force at the domain centre, per direction;
        // the constraint's spreadings start from a zero field.
        self.response
            .build(fluid, transfer, &mut self.force, &mut self.dp, dt)?;
        for shape in &mut self.shapes {
            let n = shape.reference.len();
            let r = &shape.reference;
            let m = 3 * n;
            let nm = self.response.dense(transfer, r);
            let n0 = (0..m).map(|p| nm[(p, p)]).sum::<Real>() / m as Real;
            if !(n0 > 0.0 && n0.is_finite()) {
                return Err(CouplingError::State(format!(
                    "rigid preconditioner: vertex self-mobility {n0:.3e} is not positive"
                )));
            }
            let mut eps = REGULARISATION;
            let llt = loop {
                let mut a = nm.clone();
                for p in 0..m {
                    a[(p, p)] += eps * n0;
                }
                match a.llt(Side::Lower) {
                    Ok(f) => break f,
                    Err(_) if eps < 1.0 => eps *= 100.0,
                    Err(_) => {
                        return Err(CouplingError::State(
                            "rigid preconditioner: the dense mobility is not positive definite"
                                .into(),
                        ))
                    }
                }
            };
            // C = Ñ⁻¹K and the Schur complement KᵀC + D.
            let mut c = Mat::<Real>::from_fn(m, 6, |p, q| {
                let k = p / 3;
                let mut e = Vec3::ZERO;
                e[q % 3] = 1.0;
                let col = if q < 3 { e } else { e.cross(r[k]) };
                col[p % 3]
            });
            llt.solve_in_place(c.as_mut());
            let mut s = Mat::<Real>::zeros(6, 6);
            for q in 0..6 {
                let (mut f, mut t) = (Vec3::ZERO, Vec3::ZERO);
                for k in 0..n {
                    let v = Vec3::new(c[(3 * k, q)], c[(3 * k + 1, q)], c[(3 * k + 2, q)]);
                    f += v;
                    t += r[k].cross(v);
                }
                for a in 0..3 {
                    s[(a, q)] = f[a];
                    s[(3 + a, q)] = t[a];
                }
            }
            for a in 0..3 {
                s[(a, a)] += shape.m_ex / dt;
                for b in 0..3 {
                    s[(3 + a, 3 + b)] += shape.j_ex.col(b)[a] / dt;
                }
            }
            for p in 0..6 {
                for q in 0..p {
                    let v = 0.5 * (s[(p, q)] + s[(q, p)]);
                    s[(p, q)] = v;
                    s[(q, p)] = v;
                }
            }
            shape.schur = s.llt(Side::Lower).ok();
            shape.c = (0..6)
                .flat_map(|q| (0..m).map(move |p| (p, q)))
                .map(|(p, q)| c[(p, q)])
                .collect();
            shape.llt = Some(llt);
            shape.n0 = n0;
            shape.dt_bits = Some(dt.to_bits());
        }
        Ok(())
    }

    /// Solves the constraint after the fluid step: corrects `state.fluid` to `uⁿ⁺¹`, `pⁿ⁺¹`
    /// and writes each rigid cell's `Xⁿ⁺¹` and `Λⁿ⁺¹` into its work (`x_new`, `lambda_new`).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn solve(
        &mut self,
        cells: &[Box<dyn CellMechanics>],
        fluid: &mut FluidSolver,
        transfer: &Transfer,
        work: &mut [Work],
        state: &mut CoupledState,
        dt: Real,
        stats: &mut CoupledStepStats,
    ) -> Result<(), CouplingError> {
        self.build(fluid, transfer, dt)?;
        let u = &state.fluid.u;
        // The slip scale of the tolerance besides ‖b‖ (module docs): the initial guess's
        // rigid velocity and multiplier at the constraint points.
        let mut scale: (Real, Real) = (0.0, 0.0);
        // External loads; right-hand side; initial guess.
        for (e, sc) in self.entries.iter_mut().zip(&mut self.scratch) {
            let shape = &self.shapes[e.shape];
            let rot = e.pose.rotation;
            e.j_lab = rot * shape.j_ex * rot.transpose() * (1.0 / dt);
            transfer.interpolate(&e.st, u, &mut sc.iu);
            let o = e.offset;
            let (s_f, s_t) = (shape.n0, shape.n0 / shape.radius);
            let y0 = match e.motion {
                RigidMotion::Free { .. } => e.y_prev,
                RigidMotion::Prescribed {
                    velocity,
                    angular_velocity,
                } => (velocity, angular_velocity),
            };
            let y0a = [y0.0.x, y0.0.y, y0.0.z, y0.1.x, y0.1.y, y0.1.z];
            // The guess's force and torque are the body's already (`ΔΛ` adds to them).
            let (mut gf, mut gt) = (Vec3::ZERO, Vec3::ZERO);
            for k in 0..e.n {
                let ky = rigid_velocity(&y0a, e.arm[k]);
                scale.0 += ky.length_squared();
                scale.1 += shape.n0 * shape.n0 * e.guess[k].length_squared();
                gf += e.guess[k];
                gt += e.arm[k].cross(e.guess[k]);
                let b1 = -sc.iu[k];
                let r1 = b1 + ky;
                for a in 0..3 {
                    self.b[o + 3 * k + a] = b1[a];
                    self.r0[o + 3 * k + a] = r1[a];
                    self.z[o + 3 * k + a] = 0.0;
                }
            }
            let q = o + 3 * e.n;
            match e.motion {
                RigidMotion::Free { .. } => {
                    let du = shape.m_ex / dt * y0.0;
                    let dw = e.j_lab * y0.1;
                    let bf = (-e.ext.0 - shape.m_ex / dt * e.y_prev.0 + gf) * s_f;
                    let bt = (-e.ext.1 - e.j_lab * e.y_prev.1 + gt) * s_t;
                    for a in 0..3 {
                        self.b[q + a] = bf[a];
                        self.b[q + 3 + a] = bt[a];
                        self.r0[q + a] = bf[a] + s_f * du[a];
                        self.r0[q + 3 + a] = bt[a] + s_t * dw[a];
                    }
                }
                RigidMotion::Prescribed { .. } => {
                    for a in 0..6 {
                        self.b[q + a] = y0a[a];
                        self.r0[q + a] = 0.0;
                    }
                }
            }
            self.z[q..q + 6].copy_from_slice(&y0a);
        }
        if self.lagged(scale) {
            return self.lagged_correction(cells, work, state, dt, scale, stats);
        }
        if self.kept.is_empty() {
            let g = fluid.grid();
            self.kept = (0..KEPT)
                .map(|_| (MacVector::zeros(g), Field::zeros(g)))
                .collect();
        }
        let RigidConstraint {
            entries,
            shapes,
            scratch,
            pc_buf,
            options,
            gmres,
            force,
            du,
            dp,
            z,
            b,
            r0,
            kept,
            ..
        } = self;
        let gs = {
            let entries_ro: &[Entry] = entries;
            let shapes_ro: &[Shape] = shapes;
            // The j-th application's response goes to kept[j] (j < KEPT), later ones to
            // du, dp.
            let mut applied = 0usize;
            let mut op = |v: &[Real], out: &mut [Real]| -> Result<(), SolveError> {
                let (du, dp) = match kept.get_mut(applied) {
                    Some((u, p)) => (u, p),
                    None => (&mut *du, &mut *dp),
                };
                applied += 1;
                apply(
                    entries_ro, shapes_ro, scratch, transfer, fluid, force, du, dp, dt, v, out,
                )
            };
            let mut pc =
                |v: &[Real], out: &mut [Real]| precondition(entries_ro, shapes_ro, pc_buf, v, out);
            let opts = GmresOptions {
                atol: options.atol.max(options.rtol * scale.0.max(scale.1).sqrt()),
                verify: false,
                ..*options
            };
            gmres.solve(&opts, &mut op, &mut pc, b, Some(r0), z)?
        };
        stats.rigid_iterations = gs.iterations;
        // Relative to the tolerance's scale (module docs), so that it is ≤ rtol when met.
        let norm = gs.rhs_norm.max(scale.0.max(scale.1).sqrt());
        stats.rigid_residual = if norm > 0.0 { gs.residual / norm } else { 0.0 };
        if !gs.converged {
            return Err(CouplingError::Rigid {
                cell: entries.first().map(|e| e.cell).unwrap_or(0),
                iterations: gs.iterations,
                residual: stats.rigid_residual,
            });
        }
        // uⁿ⁺¹ = u* + A S ΔΛ, pⁿ⁺¹ = p* + δp, without a further solve where GMRES's own
        // applications of the operator hold it (the same spreading of the same multiplier
        // and the same solve give the same bits; the solve is linear):
        // - nothing applied: the guess met the tolerance as it was, ΔΛ = 0, u* is uⁿ⁺¹;
        // - converged on its first cycle's estimate within the kept applications: the
        //   iterate is Σ_j y_j Z_j (its initial ΔΛ is zero), so its response is
        //   Σ_j y_j (response of application j);
        // - ended on the true residual of its iterate: that application's response;
        // - otherwise one linear solve here.
        let apps = gs.operator_applications;
        let mut solves = apps;
        if apps > 0 {
            if gs.estimated && apps <= kept.len() {
                for (yj, (u, p)) in gmres.coefficients().iter().zip(kept.iter()) {
                    add_response(&mut state.fluid, *yj, u, p);
                }
            } else if gs.last_applied_to_iterate {
                let (u, p) = match kept.get(apps - 1) {
                    Some((u, p)) => (u, p),
                    None => (&*du, &*dp),
                };
                add_response(&mut state.fluid, 1.0, u, p);
            } else {
                spread_increment(entries, scratch, transfer, force, z);
                let solved = fluid.linear_response(force, dt, du, dp);
                clear_increment(entries, transfer, force);
                solved?;
                solves += 1;
                add_response(&mut state.fluid, 1.0, du, dp);
            }
            fluid.prepare(&mut state.fluid);
        }
        stats.rigid_fluid_solves = solves;
        finish(entries, cells, work, state, z, dt);
        Ok(())
    }

    /// Whether this step takes the lagged correction ([`RigidCorrection::Lagged`]): the
    /// guess's slip `‖r₀‖` at most [`RIGID_LAG_SLIP`] of the tolerance's scale.
    fn lagged(&self, scale: (Real, Real)) -> bool {
        if self.correction != RigidCorrection::Lagged {
            return false;
        }
        let norm = norm2(&self.b).max(scale.0.max(scale.1).sqrt());
        norm > 0.0 && norm2(&self.r0) <= RIGID_LAG_SLIP * norm
    }

    /// The lagged correction: `z = z₀ + P⁻¹ r₀` (the dense body-mobility solve of the
    /// preconditioner, no fluid solve), the field left as `u*`. `rigid_residual` is then
    /// the slip the field keeps, `‖I u* − K Y‖` over the scale.
    fn lagged_correction(
        &mut self,
        cells: &[Box<dyn CellMechanics>],
        work: &mut [Work],
        state: &mut CoupledState,
        dt: Real,
        scale: (Real, Real),
        stats: &mut CoupledStepStats,
    ) -> Result<(), CouplingError> {
        let RigidConstraint {
            entries,
            shapes,
            scratch,
            pc_buf,
            z,
            b,
            r0,
            dz,
            ..
        } = self;
        precondition(entries, shapes, pc_buf, r0, dz);
        z.iter_mut().zip(dz.iter()).for_each(|(z, d)| *z += d);
        let mut slip = 0.0;
        for (e, sc) in entries.iter().zip(scratch.iter()) {
            let y = &z[e.offset + 3 * e.n..e.offset + 3 * e.n + 6];
            for k in 0..e.n {
                slip += (sc.iu[k] - rigid_velocity(y, e.arm[k])).length_squared();
            }
        }
        let norm = norm2(b).max(scale.0.max(scale.1).sqrt());
        stats.rigid_iterations = 0;
        stats.rigid_fluid_solves = 0;
        stats.rigid_residual = if norm > 0.0 { slip.sqrt() / norm } else { 0.0 };
        finish(entries, cells, work, state, z, dt);
        Ok(())
    }
}

fn norm2(v: &[Real]) -> Real {
    v.iter().map(|x| x * x).sum::<Real>().sqrt()
}

/// Each rigid cell's `Λⁿ⁺¹ = Λ_g + ΔΛ`, its load, and `Xⁿ⁺¹` from the solved rigid velocity
/// (read from `z`).
fn finish(
    entries: &mut [Entry],
    cells: &[Box<dyn CellMechanics>],
    work: &mut [Work],
    state: &CoupledState,
    z: &[Real],
    dt: Real,
) {
    for e in entries.iter_mut() {
        let b = body(cells, e.cell);
        let o = e.offset;
        let (mut f, mut t) = (Vec3::ZERO, Vec3::ZERO);
        for k in 0..e.n {
            let l = e.guess[k] + Vec3::new(z[o + 3 * k], z[o + 3 * k + 1], z[o + 3 * k + 2]);
            e.lambda[k] = l;
            f += l;
            t += e.arm[k].cross(l);
        }
        e.load = (f, t);
        let w = &mut work[e.cell];
        let nv = state.cells[e.cell].x.len();
        let n = e.n;
        w.size_step_buffers(nv);
        // The cell's vertices carry no multiplier: it lives on the constraint points.
        w.lambda_new.iter_mut().for_each(|v| *v = Vec3::ZERO);
        let y = &z[o + 3 * n..o + 3 * n + 6];
        let next = e
            .pose
            .advanced(Vec3::new(y[0], y[1], y[2]), Vec3::new(y[3], y[4], y[5]), dt);
        b.place(&next, &mut w.x_new);
    }
}

/// `u += w δu`, `p += w δp` (w = 1 is bitwise a plain sum).
fn add_response(fs: &mut crate::fluid::FluidState, w: Real, du: &MacVector, dp: &Field<Center>) {
    for (a, d) in [
        (fs.u.x.data_mut(), du.x.data()),
        (fs.u.y.data_mut(), du.y.data()),
        (fs.u.z.data_mut(), du.z.data()),
        (fs.p.data_mut(), dp.data()),
    ] {
        a.par_iter_mut()
            .zip(d.par_iter())
            .for_each(|(a, d)| *a += w * d);
    }
}

/// `force += Σ_b S_b Λ_b` (`force` zero on entry), the multipliers read from `v`.
fn spread_increment(
    entries: &[Entry],
    scratch: &mut [Scratch],
    transfer: &Transfer,
    force: &mut MacVector,
    v: &[Real],
) {
    for (e, sc) in entries.iter().zip(scratch.iter_mut()) {
        let o = e.offset;
        for (k, d) in sc.dl.iter_mut().enumerate() {
            *d = Vec3::new(v[o + 3 * k], v[o + 3 * k + 1], v[o + 3 * k + 2]);
        }
    }
    let scratch: &[Scratch] = scratch;
    transfer.spread_sets(
        entries.len(),
        |i| (&entries[i].st, scratch[i].dl.as_slice()),
        force,
    );
}

/// Zeroes the faces of `force` that [`spread_increment`] wrote (it must be zero before the
/// next spreading; clearing the touched faces only keeps an iteration off O(grid) writes).
fn clear_increment(entries: &[Entry], transfer: &Transfer, force: &mut MacVector) {
    transfer.clear_touched_sets(entries.len(), |i| &entries[i].st, force);
}

/// `out = A v` of the stacked system (module docs).
#[allow(clippy::too_many_arguments)]
fn apply(
    entries: &[Entry],
    shapes: &[Shape],
    scratch: &mut [Scratch],
    transfer: &Transfer,
    fluid: &mut FluidSolver,
    force: &mut MacVector,
    du: &mut MacVector,
    dp: &mut Field<Center>,
    dt: Real,
    v: &[Real],
    out: &mut [Real],
) -> Result<(), SolveError> {
    spread_increment(entries, scratch, transfer, force, v);
    let solved = fluid.linear_response(force, dt, du, dp);
    clear_increment(entries, transfer, force);
    solved?;
    for (e, sc) in entries.iter().zip(scratch.iter_mut()) {
        let o = e.offset;
        let n = e.n;
        transfer.interpolate(&e.st, du, &mut sc.iu);
        let y = &v[o + 3 * n..o + 3 * n + 6];
        for k in 0..n {
            let r = sc.iu[k] - rigid_velocity(y, e.arm[k]);
            out[o + 3 * k] = r.x;
            out[o + 3 * k + 1] = r.y;
            out[o + 3 * k + 2] = r.z;
        }
        let q = o + 3 * n;
        match e.motion {
            RigidMotion::Free { .. } => {
                let shape = &shapes[e.shape];
                let (mut f, mut t) = (Vec3::ZERO, Vec3::ZERO);
                for (a, d) in e.arm.iter().zip(&sc.dl) {
                    f += *d;
                    t += a.cross(*d);
                }
                let uu = Vec3::new(y[0], y[1], y[2]);
                let w = Vec3::new(y[3], y[4], y[5]);
                let f = -(f + shape.m_ex / dt * uu) * shape.n0;
                let t = -(t + e.j_lab * w) * (shape.n0 / shape.radius);
                for a in 0..3 {
                    out[q + a] = f[a];
                    out[q + 3 + a] = t[a];
                }
            }
            RigidMotion::Prescribed { .. } => out[q..q + 6].copy_from_slice(y),
        }
    }
    Ok(())
}

/// `out = P⁻¹ v`: per body the exact solve with the dense `Ñ` in the body frame.
fn precondition(
    entries: &[Entry],
    shapes: &[Shape],
    buf: &mut [Real],
    v: &[Real],
    out: &mut [Real],
) {
    for e in entries {
        let shape = &shapes[e.shape];
        let (o, n) = (e.offset, e.n);
        let m = 3 * n;
        let rot = e.pose.rotation;
        let rt = rot.transpose();
        let (Some(llt), r) = (shape.llt.as_ref(), &shape.reference) else {
            out[o..o + m + 6].copy_from_slice(&v[o..o + m + 6]);
            continue;
        };
        let x1 = &mut buf[..m];
        for k in 0..n {
            let vb = rt * Vec3::new(v[o + 3 * k], v[o + 3 * k + 1], v[o + 3 * k + 2]);
            x1[3 * k] = vb.x;
            x1[3 * k + 1] = vb.y;
            x1[3 * k + 2] = vb.z;
        }
        let q = o + m;
        let y: [Real; 6];
        match e.motion {
            RigidMotion::Free { .. } => {
                // w = Ñ⁻¹ v₁; (KᵀÑ⁻¹K + D) x₂ = −f − Kᵀw; x₁ = w + C x₂.
                llt.solve_in_place(MatMut::from_column_major_slice_mut(x1, m, 1));
                let fb = rt * (Vec3::new(v[q], v[q + 1], v[q + 2]) / shape.n0);
                let tb = rt * (Vec3::new(v[q + 3], v[q + 4], v[q + 5]) * (shape.radius / shape.n0));
                let (mut kf, mut kt) = (Vec3::ZERO, Vec3::ZERO);
                for k in 0..n {
                    let wk = Vec3::new(x1[3 * k], x1[3 * k + 1], x1[3 * k + 2]);
                    kf += wk;
                    kt += r[k].cross(wk);
                }
                let rhs = -(fb + kf);
                let rhs_t = -(tb + kt);
                let mut ys = [rhs.x, rhs.y, rhs.z, rhs_t.x, rhs_t.y, rhs_t.z];
                if let Some(s) = shape.schur.as_ref() {
                    s.solve_in_place(MatMut::from_column_major_slice_mut(&mut ys, 6, 1));
                }
                y = ys;
                for (qq, yq) in y.iter().enumerate() {
                    let col = &shape.c[qq * m..(qq + 1) * m];
                    x1.iter_mut().zip(col).for_each(|(x, c)| *x += yq * c);
                }
            }
            RigidMotion::Prescribed { .. } => {
                // x₂ = v₂; x₁ = Ñ⁻¹(v₁ + K x₂).
                let ub = rt * Vec3::new(v[q], v[q + 1], v[q + 2]);
                let wb = rt * Vec3::new(v[q + 3], v[q + 4], v[q + 5]);
                for k in 0..n {
                    let kv = ub + wb.cross(r[k]);
                    x1[3 * k] += kv.x;
                    x1[3 * k + 1] += kv.y;
                    x1[3 * k + 2] += kv.z;
                }
                llt.solve_in_place(MatMut::from_column_major_slice_mut(x1, m, 1));
                let (ul, wl) = (rot * ub, rot * wb);
                let yp = [ul.x, ul.y, ul.z, wl.x, wl.y, wl.z];
                for k in 0..n {
                    let xb = Vec3::new(x1[3 * k], x1[3 * k + 1], x1[3 * k + 2]);
                    let xl = rot * xb;
                    out[o + 3 * k] = xl.x;
                    out[o + 3 * k + 1] = xl.y;
                    out[o + 3 * k + 2] = xl.z;
                }
                out[q..q + 6].copy_from_slice(&yp);
                continue;
            }
        }
        for k in 0..n {
            let xl = rot * Vec3::new(x1[3 * k], x1[3 * k + 1], x1[3 * k + 2]);
            out[o + 3 * k] = xl.x;
            out[o + 3 * k + 1] = xl.y;
            out[o + 3 * k + 2] = xl.z;
        }
        let (ul, wl) = (
            rot * Vec3::new(y[0], y[1], y[2]),
            rot * Vec3::new(y[3], y[4], y[5]),
        );
        out[q..q + 6].copy_from_slice(&[ul.x, ul.y, ul.z, wl.x, wl.y, wl.z]);
    }
}
