//! Static equilibrium of a membrane under fixed external nodal loads.
//!
//! The optical-tweezers experiment (SPEC §2, paper §4.3) relaxes the damped dynamics
//! `dxᵢ/dt = vᵢ`, `m dvᵢ/dt = Fᵢ(x) + Fᵢᵉˣᵗ − γ vᵢ` to rest. Its rest states are exactly the
//! stationary points of the potential
//!
//! ```text
//! Φ(x) = E(x) − Σᵢ Fᵢᵉˣᵗ · xᵢ,        ∇Φ = −(F(x) + Fᵉˣᵗ)
//! ```
//!
//! (the loads are dead loads), and the stable ones are its local minima. [`minimise`] finds
//! them with **L-BFGS** (Nocedal & Wright 2006, Alg. 7.4/7.5): two-loop recursion with
//! memory `m` (default 12), initial inverse-Hessian scaling `γ_k = sᵀy/yᵀy`, a backtracking
//! line search on the Armijo condition `Φ(x + αd) ≤ Φ(x) + 10⁻⁴ α ∇Φᵀd` — or, once the
//! decrease is below round-off, the approximate Wolfe condition of Hager & Zhang 2005
//! (`Φ(x + αd) ≤ Φ(x) + 10⁻¹² |Φ|` and `∇Φ(x + αd)ᵀd ≤ 0.8 |∇Φᵀd|`) — with safeguarded
//! quadratic step reduction, rejecting non-finite energies (a spring at `l ≥ l_max`), and pairs
//! with `sᵀy ≤ 0` skipped. Convergence: the largest residual nodal force
//! `maxᵢ |Fᵢ + Fᵢᵉˣᵗ|` (pN) below the tolerance. Each iteration costs one force evaluation
//! plus O(m N) vector work; no allocation inside the loop.
//!
//! [`damped_dynamics`] integrates the damped equations (semi-implicit Euler:
//! `v ← (v + Δt (F + Fᵉˣᵗ)/m)/(1 + γΔt/m)`, `x ← x + Δt v`) to the same rest state; it is
//! the slow reference the minimiser is checked against (`tests/membrane_equilibrium.rs`).
//!
//! [`minimise_with_explicit_force`] adds a force `G(x)` that is **not** the gradient of an
//! energy (the level-set/ENO bending force of [`crate::levelset`]) and seeks
//! `F(x) + G(x) + Fᵉˣᵗ = 0` by the fixed-point (Picard) iteration on the frozen force
//!
//! ```text
//! x_{k+1} = argmin_x  E(x) − Σᵢ (Fᵢᵉˣᵗ + Ĝᵢ,k)·xᵢ ,      Ĝ_{k+1} = (1 − β) Ĝ_k + β P G(x_{k+1})
//! ```
//!
//! each inner problem by [`minimise`] warm-started from `x_k`. It converges when `G` is soft
//! compared with the elastic terms of `E` (contraction factor ≈ ‖∂G‖/λ_min(∂²E) on the
//! non-rigid modes — true for bending at the moduli of a red cell, where the springs carry
//! the load). Linearised, the relaxed update of the frozen force is
//! `δĜ ← [(1 − β) − β K_G K_E⁻¹] δĜ`, so with `λ` the largest eigenvalue of `K_G K_E⁻¹`
//! (bending stiffness grows like k⁴ at mesh wavenumber k, the springs' like k²) it converges
//! for `β < 2/(1 + λ)`: `β` starts at the given value and is halved whenever an outer
//! iteration increases the residual (down to 1/64; the final value is reported).
//!
//! With `anderson = m > 0` the update is Anderson's (type II, Walker & Ni, SIAM J. Numer.
//! Anal. 49 (2011) 1715) on the residual `r_k = P G(x_{k+1}) − Ĝ_k`, with the differences
//! `ΔĜ`, `ΔR` of the last `m` iterations: `γ = argmin |r_k − ΔR γ|`,
//! `Ĝ_{k+1} = Ĝ_k + β r_k − (ΔĜ + β ΔR) γ` (fixed β, no halving). It solves the linearised
//! fixed point over the stored directions, so modes that relaxation alone cannot damp
//! (`λ` beyond `2/β − 1`) do not stall it; on the half-Jülicher problem of
//! `tests/membrane_equilibrium.rs` it needs 29 outer iterations against Picard's 52. On the
//! level-set stretching of `cellflow validate stretching` (N = 5000, h = 0.12 µm, sextic
//! patches, centred stencils, a force smooth in the positions) depth 5 converges all four
//! loads to 1e-4 pN in 31–66 outer iterations, where Picard left two at 3.9e-3 and 3.1e-4
//! pN after 300. (With the earlier adaptive stencils, whose force jumps, at N = 2000, it
//! had not finished forces 0 and 38.4 pN after 18 min.)
//!
//! `P` removes from `G` its net force and its net
//! torque about the centroid (`Ĝᵢ = Gᵢ − Ḡ − ω × (xᵢ − x̄)` with `I ω = Σ (xᵢ − x̄) × Gᵢ`,
//! `I = Σ (|r|² 1 − r rᵀ)`): `E` has no stiffness against rigid motions, so a discretisation
//! error of `G` with a small net force or torque would otherwise translate or spin the
//! cell without bound; a consistent `G` has neither. Convergence is declared on the true
//! residual `maxᵢ |Fᵢ(x) + Ĝᵢ(x) + Fᵢᵉˣᵗ| ≤ force_tolerance` with `Ĝ` evaluated at the
//! final positions. Checked against [`minimise`] in `tests/membrane_equilibrium.rs`: half of
//! a Jülicher bending term kept in the model, the other half fed in as the explicit `G`,
//! reaches the minimiser's equilibrium of the model with the whole term.
//!
//! Units: µm, pN, pN·µm.

use thiserror::Error;

use super::model::MembraneModel;
use crate::real::{Real, Vec3};

/// Why an equilibrium computation could not start.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EquilibriumError {
    /// Array lengths differ from the model's vertex count.
    #[error(
        "expected {expected} positions and loads, got {positions} positions and {loads} loads"
    )]
    LengthMismatch {
        /// Vertices of the model.
        expected: usize,
        /// Positions given.
        positions: usize,
        /// Loads given.
        loads: usize,
    },
    /// The starting state has a non-finite energy or force.
    #[error("the initial state is inadmissible (energy {energy})")]
    Inadmissible {
        /// The energy found.
        energy: Real,
    },
}

/// Options of [`minimise`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinimiserOptions {
    /// L-BFGS memory (pairs kept).
    pub memory: usize,
    /// Iteration limit.
    pub max_iterations: usize,
    /// Convergence: `maxᵢ |Fᵢ + Fᵢᵉˣᵗ| ≤ force_tolerance` (pN).
    pub force_tolerance: Real,
    /// Largest vertex displacement of the first (steepest-descent) step (µm).
    pub initial_step: Real,
}

impl Default for MinimiserOptions {
    fn default() -> Self {
        MinimiserOptions {
            memory: 12,
            max_iterations: 100_000,
            force_tolerance: 1e-6,
            initial_step: 1e-3,
        }
    }
}

/// What [`minimise`] or [`damped_dynamics`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EquilibriumReport {
    /// Iterations (minimiser) or time steps (dynamics).
    pub iterations: usize,
    /// Force evaluations.
    pub evaluations: usize,
    /// Final `maxᵢ |Fᵢ + Fᵢᵉˣᵗ|` (pN).
    pub residual: Real,
    /// Final `Φ = E − Σ Fᵉˣᵗ·x` (pN·µm).
    pub potential: Real,
    /// Whether the tolerance was reached.
    pub converged: bool,
}

fn dot(a: &[Vec3], b: &[Vec3]) -> Real {
    a.iter().zip(b).map(|(p, q)| p.dot(*q)).sum()
}

fn max_norm(a: &[Vec3]) -> Real {
    a.iter().map(|v| v.length()).fold(0.0, Real::max)
}

/// Φ and ∇Φ at `x` (into `g`).
fn evaluate(model: &MembraneModel, load: &[Vec3], x: &[Vec3], g: &mut [Vec3]) -> Real {
    g.iter_mut().for_each(|v| *v = Vec3::ZERO);
    let energy = model.add_forces_and_energy(x, g);
    let mut work = 0.0;
    for ((gi, li), xi) in g.iter_mut().zip(load).zip(x) {
        *gi = -(*gi + *li);
        work += li.dot(*xi);
    }
    let phi = energy - work;
    if g.iter().all(|v| v.is_finite()) {
        phi
    } else {
        Real::INFINITY
    }
}

fn check(model: &MembraneModel, load: &[Vec3], x: &[Vec3]) -> Result<(), EquilibriumError> {
    let n = model.vertex_count();
    if x.len() != n || load.len() != n {
        return Err(EquilibriumError::LengthMismatch {
            expected: n,
            positions: x.len(),
            loads: load.len(),
        });
    }
    Ok(())
}

/// Minimises `Φ(x) = E(x) − Σ Fᵉˣᵗ·x` from the positions in `x` (overwritten by the result)
/// by L-BFGS. Non-convergence within the iteration limit is reported, not an error.
pub fn minimise(
    model: &MembraneModel,
    load: &[Vec3],
    x: &mut [Vec3],
    options: &MinimiserOptions,
) -> Result<EquilibriumReport, EquilibriumError> {
    check(model, load, x)?;
    let n = x.len();
    let m = options.memory.max(1);
    let mut g = vec![Vec3::ZERO; n];
    let mut g_new = vec![Vec3::ZERO; n];
    let mut x_new = vec![Vec3::ZERO; n];
    let mut d = vec![Vec3::ZERO; n];
    let mut s_hist = vec![vec![Vec3::ZERO; n]; m];
    let mut y_hist = vec![vec![Vec3::ZERO; n]; m];
    let mut rho = vec![0.0; m];
    let mut alpha_k = vec![0.0; m];
    let (mut head, mut stored) = (0usize, 0usize);
    let mut phi = evaluate(model, load, x, &mut g);
    let mut evaluations = 1;
    if !phi.is_finite() {
        return Err(EquilibriumError::Inadmissible { energy: phi });
    }
    let mut residual = max_norm(&g);
    let mut iterations = 0;
    while residual > options.force_tolerance && iterations < options.max_iterations {
        iterations += 1;
        // Search direction d = −H g by the two-loop recursion.
        for (di, gi) in d.iter_mut().zip(&g) {
            *di = -*gi;
        }
        let mut first_step = 1.0;
        if stored == 0 {
            first_step = (options.initial_step / residual).min(1.0);
        } else {
            for k in 0..stored {
                let j = (head + m - 1 - k) % m;
                let a = rho[j] * dot(&s_hist[j], &d);
                alpha_k[j] = a;
                for (di, yi) in d.iter_mut().zip(&y_hist[j]) {
                    *di -= a * *yi;
                }
            }
            let j = (head + m - 1) % m;
            let gamma = dot(&s_hist[j], &y_hist[j]) / dot(&y_hist[j], &y_hist[j]);
            d.iter_mut().for_each(|v| *v *= gamma);
            for k in (0..stored).rev() {
                let j = (head + m - 1 - k) % m;
                let b = rho[j] * dot(&y_hist[j], &d);
                let a = alpha_k[j];
                for (di, si) in d.iter_mut().zip(&s_hist[j]) {
                    *di += (a - b) * *si;
                }
            }
        }
        let mut slope = dot(&g, &d);
        if !(slope < 0.0) {
            // Not a descent direction: restart with steepest descent.
            for (di, gi) in d.iter_mut().zip(&g) {
                *di = -*gi;
            }
            stored = 0;
            first_step = (options.initial_step / residual).min(1.0);
            slope = dot(&g, &d);
        }
        // Backtracking Armijo line search with safeguarded quadratic interpolation.
        let mut alpha = first_step;
        let mut accepted = false;
        for _ in 0..60 {
            for ((xn, xi), di) in x_new.iter_mut().zip(x.iter()).zip(&d) {
                *xn = *xi + alpha * *di;
            }
            let phi_new = evaluate(model, load, &x_new, &mut g_new);
            evaluations += 1;
            let armijo = phi_new <= phi + 1e-4 * alpha * slope;
            // Near convergence the decrease of Φ drops below its round-off; then accept on
            // the approximate Wolfe condition of Hager & Zhang (2005): Φ not increased beyond
            // round-off and the directional derivative reduced, Φ'(α) ≤ 0.8 |Φ'(0)|.
            let approx_wolfe =
                phi_new <= phi + 1e-12 * phi.abs() && dot(&g_new, &d) <= -0.8 * slope;
            if phi_new.is_finite() && (armijo || approx_wolfe) {
                // Accept: update the history.
                let j = head;
                let mut sy = 0.0;
                let mut yy = 0.0;
                for i in 0..n {
                    let s = x_new[i] - x[i];
                    let y = g_new[i] - g[i];
                    s_hist[j][i] = s;
                    y_hist[j][i] = y;
                    sy += s.dot(y);
                    yy += y.dot(y);
                }
                if sy > 1e-300 && yy > 0.0 {
                    rho[j] = 1.0 / sy;
                    head = (head + 1) % m;
                    stored = (stored + 1).min(m);
                }
                x.copy_from_slice(&x_new);
                std::mem::swap(&mut g, &mut g_new);
                phi = phi_new;
                accepted = true;
                break;
            }
            let next = if phi_new.is_finite() {
                // Minimiser of the quadratic through φ(0), φ'(0), φ(α).
                let denom = 2.0 * (phi_new - phi - slope * alpha);
                if denom > 0.0 {
                    -slope * alpha * alpha / denom
                } else {
                    0.5 * alpha
                }
            } else {
                0.25 * alpha
            };
            alpha = next.clamp(0.05 * alpha, 0.5 * alpha);
        }
        residual = max_norm(&g);
        if !accepted {
            if stored == 0 {
                break; // even steepest descent failed: round-off floor reached
            }
            stored = 0; // drop the curvature history and retry with steepest descent
        }
    }
    Ok(EquilibriumReport {
        iterations,
        evaluations,
        residual,
        potential: phi,
        converged: residual <= options.force_tolerance,
    })
}

/// Options of [`minimise_with_explicit_force`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExplicitForceOptions {
    /// Options of each inner [`minimise`] (its `force_tolerance` should be below the outer
    /// one).
    pub inner: MinimiserOptions,
    /// Outer (fixed-point) iteration limit.
    pub max_outer: usize,
    /// Convergence: `maxᵢ |Fᵢ(x) + Ĝᵢ(x) + Fᵢᵉˣᵗ| ≤ force_tolerance` (pN).
    pub force_tolerance: Real,
    /// Relaxation β ∈ (0, 1] of the frozen force.
    pub relaxation: Real,
    /// Anderson acceleration depth `m` of the frozen-force update (0: the relaxed Picard
    /// update with the halving rule; see the module documentation).
    pub anderson: usize,
}

impl Default for ExplicitForceOptions {
    fn default() -> Self {
        ExplicitForceOptions {
            inner: MinimiserOptions {
                force_tolerance: 1e-5,
                ..MinimiserOptions::default()
            },
            max_outer: 200,
            force_tolerance: 1e-4,
            relaxation: 1.0,
            anderson: 0,
        }
    }
}

/// What [`minimise_with_explicit_force`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExplicitForceReport {
    /// Outer iterations (evaluations of `G` minus one).
    pub outer: usize,
    /// Inner L-BFGS iterations, summed.
    pub inner_iterations: usize,
    /// Evaluations of `E` and `F`, summed.
    pub evaluations: usize,
    /// Final `maxᵢ |Fᵢ(x) + Ĝᵢ(x) + Fᵢᵉˣᵗ|` (pN).
    pub residual: Real,
    /// Largest vertex displacement of the last outer iteration (µm).
    pub last_displacement: Real,
    /// Relaxation β in use at the end.
    pub relaxation: Real,
    /// Net force `|ΣG|` removed by the projection at the final state (pN).
    pub removed_force: Real,
    /// Net torque `|Σ r × G|` removed at the final state (pN·µm).
    pub removed_torque: Real,
    /// Whether the tolerance was reached.
    pub converged: bool,
}

/// Why [`minimise_with_explicit_force`] failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ExplicitForceError<E: std::error::Error + 'static> {
    /// The inner minimisation could not start.
    #[error(transparent)]
    Equilibrium(#[from] EquilibriumError),
    /// The explicit force could not be evaluated.
    #[error("the explicit force failed at outer iteration {iteration}: {source}")]
    Force {
        /// Outer iteration.
        iteration: usize,
        /// The force's error.
        source: E,
    },
}

/// `γ = argmin |r − Σ_j γ_j ΔR_j|` (at most 16 columns) by the normal equations with a
/// relative Tikhonov shift of 1e-10; zero for an empty or singular history.
fn anderson_coefficients(dr: &[Vec<Vec3>], r: &[Vec3]) -> [Real; 16] {
    let k = dr.len().min(16);
    let mut a = [[0.0; 16]; 16];
    let mut b = [0.0; 16];
    for p in 0..k {
        b[p] = dr[p].iter().zip(r).map(|(u, v)| u.dot(*v)).sum();
        for q in 0..=p {
            let v: Real = dr[p].iter().zip(&dr[q]).map(|(u, w)| u.dot(*w)).sum();
            a[p][q] = v;
            a[q][p] = v;
        }
    }
    let trace: Real = (0..k).map(|p| a[p][p]).sum();
    for (p, row) in a.iter_mut().enumerate().take(k) {
        row[p] += 1e-10 * trace;
    }
    // Gaussian elimination with partial pivoting.
    for c in 0..k {
        let piv = (c..k)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap_or(c);
        if !(a[piv][c].abs() > 0.0) {
            return [0.0; 16];
        }
        a.swap(c, piv);
        b.swap(c, piv);
        for i in c + 1..k {
            let f = a[i][c] / a[c][c];
            for j in c..k {
                a[i][j] -= f * a[c][j];
            }
            b[i] -= f * b[c];
        }
    }
    let mut gamma = [0.0; 16];
    for c in (0..k).rev() {
        let s: Real = (c + 1..k).map(|j| a[c][j] * gamma[j]).sum();
        gamma[c] = (b[c] - s) / a[c][c];
    }
    if gamma.iter().all(|v| v.is_finite()) {
        gamma
    } else {
        [0.0; 16]
    }
}

/// Removes the net force and the net torque about the centroid from `g` (overwritten) and
/// returns their magnitudes `(|ΣG|, |Σ r × G|)`.
pub fn remove_rigid_components(x: &[Vec3], g: &mut [Vec3]) -> (Real, Real) {
    let n = x.len().max(1) as Real;
    let centre = x.iter().copied().sum::<Vec3>() / n;
    let net: Vec3 = g.iter().copied().sum();
    let mean = net / n;
    let mut torque = Vec3::ZERO;
    let mut inertia = glam::DMat3::ZERO;
    for (xi, gi) in x.iter().zip(g.iter()) {
        let r = *xi - centre;
        torque += r.cross(*gi - mean);
        inertia += glam::DMat3::from_diagonal(Vec3::splat(r.length_squared()))
            - glam::DMat3::from_cols(r * r.x, r * r.y, r * r.z);
    }
    let omega = if inertia.determinant().abs() > 0.0 {
        inertia.inverse() * torque
    } else {
        Vec3::ZERO
    };
    for (xi, gi) in x.iter().zip(g.iter_mut()) {
        *gi -= mean + omega.cross(*xi - centre);
    }
    (net.length(), torque.length())
}

/// Static equilibrium `F(x) + Ĝ(x) + Fᵉˣᵗ = 0` with the explicit (non-variational) force
/// `G`, by the frozen-force fixed-point iteration of the module header, from the positions
/// in `x` (overwritten by the result). `explicit(x, g)` **overwrites** `g` with `G(x)` (pN,
/// nodal). Non-convergence within `max_outer` is reported, not an error.
pub fn minimise_with_explicit_force<E, G>(
    model: &MembraneModel,
    mut explicit: G,
    load: &[Vec3],
    x: &mut [Vec3],
    options: &ExplicitForceOptions,
) -> Result<ExplicitForceReport, ExplicitForceError<E>>
where
    E: std::error::Error + 'static,
    G: FnMut(&[Vec3], &mut [Vec3]) -> Result<(), E>,
{
    check(model, load, x)?;
    let n = x.len();
    let mut beta = options.relaxation.clamp(1.0 / 64.0, 1.0);
    let mut g = vec![Vec3::ZERO; n];
    let mut g_new = vec![Vec3::ZERO; n];
    let mut total = vec![Vec3::ZERO; n];
    let mut f = vec![Vec3::ZERO; n];
    let mut x_prev = x.to_vec();
    // Anderson histories: differences of the inputs Ĝ_k and of the residuals
    // r_k = P G(x(Ĝ_k)) − Ĝ_k over the last `m` outer iterations (ring buffers).
    let m = options.anderson.min(16);
    let mut dg = vec![vec![Vec3::ZERO; n]; m];
    let mut dr = vec![vec![Vec3::ZERO; n]; m];
    let mut r_prev = vec![Vec3::ZERO; n];
    let mut g_prev = vec![Vec3::ZERO; n];
    let mut stored = 0usize;
    explicit(x, &mut g).map_err(|source| ExplicitForceError::Force {
        iteration: 0,
        source,
    })?;
    let (mut removed_force, mut removed_torque) = remove_rigid_components(x, &mut g);
    let mut report = ExplicitForceReport {
        outer: 0,
        inner_iterations: 0,
        evaluations: 0,
        residual: Real::INFINITY,
        last_displacement: 0.0,
        relaxation: beta,
        removed_force,
        removed_torque,
        converged: false,
    };
    let residual = |x: &[Vec3], g: &[Vec3], f: &mut [Vec3]| -> Real {
        model.forces(x, f);
        f.iter()
            .zip(g)
            .zip(load)
            .map(|((fi, gi), li)| (*fi + *gi + *li).length())
            .fold(0.0, Real::max)
    };
    report.residual = residual(x, &g, &mut f);
    while report.residual > options.force_tolerance && report.outer < options.max_outer {
        report.outer += 1;
        for ((t, li), gi) in total.iter_mut().zip(load).zip(&g) {
            *t = *li + *gi;
        }
        x_prev.copy_from_slice(x);
        let inner = minimise(model, &total, x, &options.inner)?;
        report.inner_iterations += inner.iterations;
        report.evaluations += inner.evaluations;
        explicit(x, &mut g_new).map_err(|source| ExplicitForceError::Force {
            iteration: report.outer,
            source,
        })?;
        (removed_force, removed_torque) = remove_rigid_components(x, &mut g_new);
        let previous = report.residual;
        report.residual = residual(x, &g_new, &mut f);
        if m == 0 {
            if report.residual > previous && beta > 1.0 / 64.0 {
                beta *= 0.5;
            }
            for (gi, gn) in g.iter_mut().zip(&g_new) {
                *gi = (1.0 - beta) * *gi + beta * *gn;
            }
        } else {
            // r_k = G_new − Ĝ_k, kept in g_new.
            for (gn, gi) in g_new.iter_mut().zip(&g) {
                *gn -= *gi;
            }
            if report.outer > 1 {
                let slot = (report.outer - 2) % m;
                for i in 0..n {
                    dg[slot][i] = g[i] - g_prev[i];
                    dr[slot][i] = g_new[i] - r_prev[i];
                }
                stored = (stored + 1).min(m);
            }
            g_prev.copy_from_slice(&g);
            r_prev.copy_from_slice(&g_new);
            let gamma = anderson_coefficients(&dr[..stored], &g_new);
            for i in 0..n {
                let mut v = g[i] + beta * g_new[i];
                for (j, c) in gamma.iter().enumerate().take(stored) {
                    v -= *c * (dg[j][i] + beta * dr[j][i]);
                }
                g[i] = v;
            }
        }
        report.relaxation = beta;
        report.last_displacement = x
            .iter()
            .zip(&x_prev)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, Real::max);
        report.removed_force = removed_force;
        report.removed_torque = removed_torque;
        if !report.residual.is_finite() {
            break;
        }
    }
    report.converged = report.residual <= options.force_tolerance;
    Ok(report)
}

/// Options of [`damped_dynamics`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DampedDynamicsOptions {
    /// Nodal mass m (pN·s²/µm).
    pub mass: Real,
    /// Damping γ (pN·s/µm).
    pub damping: Real,
    /// Time step Δt (s).
    pub time_step: Real,
    /// Step limit.
    pub max_steps: usize,
    /// Stop when `maxᵢ |Fᵢ + Fᵢᵉˣᵗ| ≤ force_tolerance` (pN).
    pub force_tolerance: Real,
}

/// Integrates `m dv/dt = F + Fᵉˣᵗ − γv` from rest at `x` (overwritten) until the residual
/// force is below the tolerance.
pub fn damped_dynamics(
    model: &MembraneModel,
    load: &[Vec3],
    x: &mut [Vec3],
    options: &DampedDynamicsOptions,
) -> Result<EquilibriumReport, EquilibriumError> {
    check(model, load, x)?;
    let n = x.len();
    let mut v = vec![Vec3::ZERO; n];
    let mut g = vec![Vec3::ZERO; n];
    let mut phi = evaluate(model, load, x, &mut g);
    if !phi.is_finite() {
        return Err(EquilibriumError::Inadmissible { energy: phi });
    }
    let (dt, mass) = (options.time_step, options.mass);
    let shrink = 1.0 / (1.0 + options.damping * dt / mass);
    let mut residual = max_norm(&g);
    let mut steps = 0;
    while residual > options.force_tolerance && steps < options.max_steps && phi.is_finite() {
        for i in 0..n {
            v[i] = (v[i] - g[i] * (dt / mass)) * shrink;
            x[i] += dt * v[i];
        }
        phi = evaluate(model, load, x, &mut g);
        residual = max_norm(&g);
        steps += 1;
    }
    Ok(EquilibriumReport {
        iterations: steps,
        evaluations: steps + 1,
        residual,
        potential: phi,
        converged: residual <= options.force_tolerance,
    })
}
