//! Measured time-step stability of the coupled step: a tangent-map power iteration.
//!
//! The stability limit of the coupled step (explicit IB above all, but the probe works for
//! every scheme) depends on the membrane stiffness at the grid and mesh scale, on the
//! delta kernel, on how many membrane sheets share a kernel width, on the fluid's inertia
//! at the grid scale (`ρh²/μ` against `Δt`) and on Crank–Nicolson's weak damping of
//! grid-scale velocity modes. The limits measured in `docs/validation/coupling.md` do not
//! collapse to one formula `Δt ≤ C μ h / k`, so this module measures the bound of a given
//! set-up instead of estimating it.
//!
//! Let `Φ_Δt` be one coupled step, acting on the whole state
//! `s = (u, p, a_prev; Xᶜ, Xᶜ_prev, Λᶜ, Λᶜ_prev)` (fluid velocity on the faces, pressure at
//! the centres, the Adams–Bashforth history, and per cell the vertex positions, previous
//! positions and multiplier forces). Linearised about the trajectory `s_n` from the initial
//! state,
//!
//! ```text
//! δs_{n+1} = DΦ_Δt(s_n) δs_n ,
//! ```
//!
//! and a step is unstable when `DΦ_Δt` has an eigenvalue of modulus > 1 that is not
//! physical. Explicit schemes lose stability on the negative real axis: an overdamped
//! membrane mode has amplification `μ = 1 − Δt λ` (λ its relaxation rate through the
//! fluid), a mass–spring pair leaves the unit circle at `μ = −1` as well. The physical and
//! neutral modes sit near `μ = 1` (rigid motion, slow shape relaxation, shear separation,
//! `1 − μ = O(γ̇ Δt)`) and would capture a plain power iteration, so the probe iterates
//! the shifted map `DΦ_Δt − I`, whose eigenvalues `μ − 1` vanish for those modes and have
//! modulus `1 − μ > 2` exactly for the unstable ones (`μ < −1`).
//!
//! The probe runs the real step on two states, `base = s_n` and `pert = s_n + δ_n`, with
//! `δ_0` a seeded random displacement of every vertex (`X` and `X_prev` moved together, so
//! the membrane velocity is unchanged) of RMS size `ε h`. One iteration steps both and
//! subtracts the old difference from the perturbed state, `pert ← Φ(pert) − δ_n`, so that
//! `pert − base = (DΦ − I) δ_n` to first order. The difference is measured by the RMS
//! vertex displacement
//!
//! ```text
//! r_n = ( Σ_c Σ_k |Xᶜ_k,pert − Xᶜ_k,base|² / N )^{1/2} / (ε h)      (N vertices in all)
//! ```
//!
//! and the perturbed state is pulled back to `base + (pert − base)/r_n` on every
//! component of `s` (renormalised power iteration: the difference stays in the linear
//! regime, far above round-off and far below the nonlinear scale). The `r_n` converge to the
//! spectral radius of `DΦ − I` along the trajectory; the geometric mean over the second half
//! of the steps gives the most negative amplification `μ_min ≈ 1 − r`.
//! [`ProbeOutcome::is_stable`] accepts `μ_min ≥ −1.01`: a growth of 1 % per step
//! multiplies a round-off perturbation by 10¹⁶ in ~3700 steps. Modes with `μ` just below
//! −1 converge slowly against stable ones just above it, so near the bound the verdict
//! needs more steps (`ProbeOptions::steps`).
//!
//! The probe measures the bound at the initial state. A run whose membrane later strains
//! (worm-like-chain springs stiffen as they approach their maximum extension) or whose cells
//! come closer than a kernel width needs a margin; the CLI's `check` therefore also probes
//! `2 Δt`.
//!
//! Cost: `2 × steps` coupled steps per probed `Δt` (plus two state copies). Pure: no I/O.

use super::health::copy_state;
use super::stepper::{CoupledSolver, CoupledState};
use crate::field::MacVector;
use crate::real::{Real, Vec3};

/// Most negative amplification per step a stable probe may show (`μ_min ≥ −1.01`).
pub const AMPLIFICATION_LIMIT: Real = -1.01;

/// How to probe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeOptions {
    /// Coupled steps (≥ 4); the growth is averaged over the second half.
    pub steps: usize,
    /// RMS size of the perturbation in grid spacings (`ε`; 1e-6 keeps it linear and far
    /// above round-off).
    pub size: Real,
    /// Seed of the random perturbation.
    pub seed: u64,
}

impl Default for ProbeOptions {
    fn default() -> Self {
        ProbeOptions {
            steps: 100,
            size: 1e-6,
            seed: 0x005e_ed0f_57ab,
        }
    }
}

/// What a probe measured.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbeOutcome {
    /// The probed time step (solver units).
    pub dt: Real,
    /// The most negative amplification `μ_min = 1 − r` of the step, `r` the geometric mean
    /// of the `r_n` over the second half of the steps (−∞ when a step failed or produced
    /// non-finite values).
    pub amplification: Real,
    /// The `r_n = ‖(DΦ − I) δ_n‖ / ‖δ_n‖`, one per completed step.
    pub history: Vec<Real>,
    /// Why a step failed, if one did (the base or the perturbed run).
    pub failure: Option<String>,
}

impl ProbeOutcome {
    /// Whether the step counts as stable: no step failed and
    /// `amplification ≥ AMPLIFICATION_LIMIT`.
    pub fn is_stable(&self) -> bool {
        self.failure.is_none()
            && self.amplification.is_finite()
            && self.amplification >= AMPLIFICATION_LIMIT
    }
}

/// SplitMix64: a seeded, portable stream of uniform numbers in [−1, 1).
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> Real {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        2.0 * ((z >> 11) as Real / (1u64 << 53) as Real) - 1.0
    }
}

/// RMS vertex distance between two states, in units of `h`.
fn rms_distance(a: &CoupledState, b: &CoupledState, h: Real) -> Real {
    let mut sum = 0.0;
    let mut n = 0usize;
    for (ca, cb) in a.cells.iter().zip(&b.cells) {
        for (xa, xb) in ca.x.iter().zip(&cb.x) {
            sum += (*xa - *xb).length_squared();
        }
        n += ca.x.len();
    }
    (sum / n.max(1) as Real).sqrt() / h
}

/// `p ← f(p, a, b)` element-wise on every floating-point array of the state (fluid
/// velocity, pressure and Adams–Bashforth history; per cell positions, previous positions
/// and multipliers), all three states of one shape.
fn map_state(
    p: &mut CoupledState,
    a: &CoupledState,
    b: &CoupledState,
    f: impl Fn(Real, Real, Real) -> Real + Copy,
) {
    let reals = |p: &mut [Real], a: &[Real], b: &[Real]| {
        for ((pi, ai), bi) in p.iter_mut().zip(a).zip(b) {
            *pi = f(*pi, *ai, *bi);
        }
    };
    let vecs = |p: &mut [Vec3], a: &[Vec3], b: &[Vec3]| {
        for ((pi, ai), bi) in p.iter_mut().zip(a).zip(b) {
            *pi = Vec3::new(
                f(pi.x, ai.x, bi.x),
                f(pi.y, ai.y, bi.y),
                f(pi.z, ai.z, bi.z),
            );
        }
    };
    let macs = |p: &mut MacVector, a: &MacVector, b: &MacVector| {
        reals(p.x.data_mut(), a.x.data(), b.x.data());
        reals(p.y.data_mut(), a.y.data(), b.y.data());
        reals(p.z.data_mut(), a.z.data(), b.z.data());
    };
    macs(&mut p.fluid.u, &a.fluid.u, &b.fluid.u);
    reals(p.fluid.p.data_mut(), a.fluid.p.data(), b.fluid.p.data());
    macs(
        &mut p.fluid.advection_prev,
        &a.fluid.advection_prev,
        &b.fluid.advection_prev,
    );
    for ((cp, ca), cb) in p.cells.iter_mut().zip(&a.cells).zip(&b.cells) {
        vecs(&mut cp.x, &ca.x, &cb.x);
        vecs(&mut cp.x_prev, &ca.x_prev, &cb.x_prev);
        vecs(&mut cp.lambda, &ca.lambda, &cb.lambda);
        vecs(&mut cp.lambda_prev, &ca.lambda_prev, &cb.lambda_prev);
    }
}

/// `pert ← base + c (pert − base)` on every component of the state.
fn pull_back(pert: &mut CoupledState, base: &CoupledState, c: Real) {
    map_state(pert, base, base, |p, b, _| b + c * (p - b));
}

/// Probes the stability of `solver`'s step at `dt` from `start` (see the module header).
/// `start` is not modified; the solver's internal work buffers are.
pub fn probe(
    solver: &mut CoupledSolver,
    start: &CoupledState,
    dt: Real,
    options: &ProbeOptions,
) -> ProbeOutcome {
    let steps = options.steps.max(4);
    let h = solver.h();
    let eps = options.size.abs().max(Real::MIN_POSITIVE);
    let mut base = start.clone();
    let mut pert = start.clone();
    let mut rng = SplitMix(options.seed);
    for cell in pert.cells.iter_mut() {
        for (x, xp) in cell.x.iter_mut().zip(cell.x_prev.iter_mut()) {
            let d = Vec3::new(rng.next(), rng.next(), rng.next()) * (eps * h);
            *x += d;
            *xp += d;
        }
    }
    // Normalise the initial perturbation to RMS size ε exactly.
    let d0 = rms_distance(&pert, &base, h);
    if d0 > 0.0 {
        pull_back(&mut pert, &base, eps / d0);
    }
    let mut history = Vec::with_capacity(steps);
    let mut failure = None;
    let mut old_base = start.clone();
    let mut old_pert = start.clone();
    for n in 0..steps {
        // Same shapes by construction: copy_state cannot fail here and allocates nothing.
        let _ = copy_state(&mut old_base, &base);
        let _ = copy_state(&mut old_pert, &pert);
        if let Err(e) = solver.step(&mut base, dt) {
            failure = Some(format!("step {} of the unperturbed run: {e}", n + 1));
            break;
        }
        if let Err(e) = solver.step(&mut pert, dt) {
            failure = Some(format!("step {} of the perturbed run: {e}", n + 1));
            break;
        }
        // pert ← Φ(pert) − (old_pert − old_base): the difference becomes (DΦ − I) δ.
        map_state(&mut pert, &old_pert, &old_base, |p, a, b| p - (a - b));
        let d = rms_distance(&pert, &base, h);
        if !d.is_finite() {
            failure = Some(format!("step {}: non-finite positions", n + 1));
            break;
        }
        history.push(d / eps);
        if d > 0.0 {
            pull_back(&mut pert, &base, eps / d);
        }
    }
    let amplification = if failure.is_some() || history.len() < steps {
        Real::NEG_INFINITY
    } else {
        let tail = &history[steps / 2..];
        let log_mean = tail.iter().map(|g| g.max(1e-300).ln()).sum::<Real>() / tail.len() as Real;
        1.0 - log_mean.exp()
    };
    ProbeOutcome {
        dt,
        amplification,
        history,
        failure,
    }
}
