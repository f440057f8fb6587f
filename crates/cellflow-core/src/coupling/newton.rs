//! Jacobian-free Newton–Krylov (JFNK) for `G(y) = 0`, `y ∈ ℝⁿ`.
//!
//! Newton: `J(y_k) d_k = −G(y_k)`, `y_{k+1} = y_k + s_k d_k`, with
//!
//! * the Jacobian never formed: `J v ≈ (G(y + εv) − G(y))/ε`, `ε = √ε_mach (1 + ‖y‖)/‖v‖`
//!   (Knoll & Keyes 2004, eq. 11);
//! * the linear system solved inexactly by restarted **flexible GMRES** (Saad 1993) with right
//!   preconditioning `J P⁻¹ (P d) = −G`, so the preconditioner may itself be iterative; the
//!   Krylov tolerance is the Eisenstat–Walker "choice 2" forcing term
//!   `η_k = γ (‖G_k‖/‖G_{k−1}‖)²`, `γ = 0.9`, safeguarded and capped at `η_max`;
//! * a backtracking line search on `‖G‖₂`: `s = 1, ½, ¼, …` until
//!   `‖G(y + s d)‖ ≤ (1 − 10⁻⁴ s)‖G(y)‖` (a residual that cannot be evaluated at a trial
//!   point, e.g. a vertex pushed out of the domain, counts as a failed trial).
//!
//! Convergence: `max_i |G_i| ≤ tol` (the caller scales `G` so that this is meaningful, e.g.
//! positions in grid spacings). The solver keeps its Krylov workspace between solves, so a
//! solve of the same size allocates nothing after the first.
//!
//! Tested in `tests/coupling_newton.rs` on nonlinear systems with known roots.

use crate::real::Real;

/// A right preconditioner: `z ≈ P⁻¹ v` for the Jacobian `J ≈ P`.
pub trait Preconditioner {
    /// **Overwrites** `z` with `P⁻¹ v`.
    fn apply(&mut self, v: &[Real], z: &mut [Real]);
}

/// The identity preconditioner.
#[derive(Debug, Clone, Copy, Default)]
pub struct Identity;

impl Preconditioner for Identity {
    fn apply(&mut self, v: &[Real], z: &mut [Real]) {
        z.copy_from_slice(v);
    }
}

/// Options of [`NewtonKrylov`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonOptions {
    /// Converged when `max |G_i| ≤ tolerance`.
    pub tolerance: Real,
    /// Newton iterations allowed.
    pub max_newton: usize,
    /// GMRES restart length.
    pub restart: usize,
    /// Krylov iterations allowed per Newton step.
    pub max_krylov: usize,
    /// Largest forcing term η (relative linear tolerance).
    pub eta_max: Real,
    /// Line-search halvings allowed per Newton step.
    pub max_backtracks: usize,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            tolerance: 1e-7,
            max_newton: 30,
            restart: 30,
            max_krylov: 200,
            eta_max: 0.1,
            max_backtracks: 12,
        }
    }
}

/// What one solve did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NewtonStats {
    /// Newton iterations.
    pub newton_iterations: usize,
    /// Krylov (GMRES) iterations, summed over the Newton steps.
    pub krylov_iterations: usize,
    /// Residual evaluations, including those of the Jacobian-vector products.
    pub residual_evaluations: usize,
    /// `max |G_i|` before each Newton step and at the end.
    pub history: Vec<Real>,
}

/// Why a solve failed.
#[derive(Debug, Clone, PartialEq)]
pub enum NewtonFailure {
    /// The residual cannot be evaluated at the initial guess.
    InitialResidual(String),
    /// No convergence within the iteration limit, or the line search stalled.
    NotConverged {
        /// What stopped it.
        reason: &'static str,
        /// The statistics up to the failure (history included).
        stats: NewtonStats,
    },
}

impl std::fmt::Display for NewtonFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NewtonFailure::InitialResidual(why) => {
                write!(
                    f,
                    "residual cannot be evaluated at the initial guess: {why}"
                )
            }
            NewtonFailure::NotConverged { reason, stats } => {
                write!(
                    f,
                    "Newton–Krylov did not converge ({reason}) after {} Newton / {} Krylov \
                     iterations; max|G| history:",
                    stats.newton_iterations, stats.krylov_iterations
                )?;
                for h in &stats.history {
                    write!(f, " {h:.3e}")?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for NewtonFailure {}

/// A JFNK solver with reusable workspace.
#[derive(Debug, Clone, Default)]
pub struct NewtonKrylov {
    options: NewtonOptions,
    n: usize,
    g: Vec<Real>,
    g_trial: Vec<Real>,
    y_trial: Vec<Real>,
    d: Vec<Real>,
    w: Vec<Real>,
    jv: Vec<Real>,
    v: Vec<Vec<Real>>,
    z: Vec<Vec<Real>>,
    hess: Vec<Real>,
    cs: Vec<Real>,
    sn: Vec<Real>,
    rhs: Vec<Real>,
}

fn dot(a: &[Real], b: &[Real]) -> Real {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
fn norm(a: &[Real]) -> Real {
    dot(a, a).sqrt()
}
fn max_abs(a: &[Real]) -> Real {
    a.iter().fold(0.0, |m, x| m.max(x.abs()))
}

impl NewtonKrylov {
    /// A solver with the given options.
    pub fn new(options: NewtonOptions) -> Self {
        NewtonKrylov {
            options,
            ..Default::default()
        }
    }

    /// The options.
    pub fn options(&self) -> &NewtonOptions {
        &self.options
    }

    /// The residual `G` at the last accepted iterate of the last solve (empty before any).
    pub fn last_residual(&self) -> &[Real] {
        &self.g
    }

    fn resize(&mut self, n: usize) {
        if self.n == n && !self.v.is_empty() {
            return;
        }
        let m = self.options.restart.max(1);
        self.n = n;
        for b in [
            &mut self.g,
            &mut self.g_trial,
            &mut self.y_trial,
            &mut self.d,
            &mut self.w,
            &mut self.jv,
        ] {
            b.resize(n, 0.0);
        }
        self.v = vec![vec![0.0; n]; m + 1];
        self.z = vec![vec![0.0; n]; m];
        self.hess = vec![0.0; (m + 1) * m];
        self.cs = vec![0.0; m];
        self.sn = vec![0.0; m];
        self.rhs = vec![0.0; m + 1];
    }

    /// Solves `G(y) = 0` from the initial guess in `y` (overwritten with the solution).
    ///
    /// `residual(y, g)` **overwrites** `g` with `G(y)` and returns `Err(why)` when `G` cannot
    /// be evaluated at `y`. The preconditioner approximates the inverse Jacobian.
    pub fn solve<F>(
        &mut self,
        residual: F,
        precond: &mut dyn Preconditioner,
        y: &mut [Real],
    ) -> Result<NewtonStats, NewtonFailure>
    where
        F: FnMut(&[Real], &mut [Real]) -> Result<(), String>,
    {
        self.solve_inner(residual, precond, y, None)
    }

    /// [`NewtonKrylov::solve`] with `G(y)` of the initial guess already known (`g0`, the
    /// caller's evaluation, e.g. made to choose between guesses): the same iterates, one
    /// residual evaluation fewer.
    pub fn solve_from<F>(
        &mut self,
        residual: F,
        precond: &mut dyn Preconditioner,
        y: &mut [Real],
        g0: &[Real],
    ) -> Result<NewtonStats, NewtonFailure>
    where
        F: FnMut(&[Real], &mut [Real]) -> Result<(), String>,
    {
        self.solve_inner(residual, precond, y, Some(g0))
    }

    fn solve_inner<F>(
        &mut self,
        mut residual: F,
        precond: &mut dyn Preconditioner,
        y: &mut [Real],
        g0: Option<&[Real]>,
    ) -> Result<NewtonStats, NewtonFailure>
    where
        F: FnMut(&[Real], &mut [Real]) -> Result<(), String>,
    {
        let n = y.len();
        self.resize(n);
        let opt = self.options;
        let mut stats = NewtonStats::default();
        match g0 {
            Some(g0) if g0.len() == n => self.g.copy_from_slice(g0),
            _ => {
                residual(y, &mut self.g).map_err(NewtonFailure::InitialResidual)?;
                stats.residual_evaluations += 1;
            }
        }
        let mut gnorm = norm(&self.g);
        let mut gmax = max_abs(&self.g);
        stats.history.push(gmax);
        if !gnorm.is_finite() {
            return Err(NewtonFailure::InitialResidual(
                "non-finite residual".to_string(),
            ));
        }
        let mut gnorm_prev = gnorm;
        let mut eta = opt.eta_max;
        for it in 0..opt.max_newton {
            if gmax <= opt.tolerance {
                return Ok(stats);
            }
            // Forcing term (Eisenstat–Walker choice 2 with safeguard).
            if it > 0 {
                let ratio = gnorm / gnorm_prev;
                let mut e = 0.9 * ratio * ratio;
                let safeguard = 0.9 * eta * eta;
                if safeguard > 0.1 {
                    e = e.max(safeguard);
                }
                eta = e.min(opt.eta_max).max(1e-6);
            }
            // Do not ask for more linear accuracy than the nonlinear tolerance needs.
            let floor = 0.5 * opt.tolerance * (n as Real).sqrt() / gnorm.max(Real::MIN_POSITIVE);
            let eta_k = eta.max(floor.min(opt.eta_max));
            let kits = self.fgmres(&mut residual, precond, y, eta_k, &mut stats);
            stats.krylov_iterations += kits;
            // Line search.
            let mut s = 1.0;
            let mut accepted = false;
            for _ in 0..=opt.max_backtracks {
                for i in 0..n {
                    self.y_trial[i] = y[i] + s * self.d[i];
                }
                stats.residual_evaluations += 1;
                if residual(&self.y_trial, &mut self.g_trial).is_ok() {
                    let tn = norm(&self.g_trial);
                    if tn.is_finite() && tn <= (1.0 - 1e-4 * s) * gnorm {
                        accepted = true;
                        break;
                    }
                }
                s *= 0.5;
            }
            stats.newton_iterations += 1;
            if !accepted {
                return Err(NewtonFailure::NotConverged {
                    reason: "line search found no decrease",
                    stats,
                });
            }
            y.copy_from_slice(&self.y_trial);
            std::mem::swap(&mut self.g, &mut self.g_trial);
            gnorm_prev = gnorm;
            gnorm = norm(&self.g);
            gmax = max_abs(&self.g);
            stats.history.push(gmax);
        }
        if gmax <= opt.tolerance {
            return Ok(stats);
        }
        Err(NewtonFailure::NotConverged {
            reason: "Newton iteration limit",
            stats,
        })
    }

    /// Restarted FGMRES for `J d = −g` at `y`; leaves `d`; returns the Krylov iterations.
    fn fgmres<F>(
        &mut self,
        residual: &mut F,
        precond: &mut dyn Preconditioner,
        y: &[Real],
        eta: Real,
        stats: &mut NewtonStats,
    ) -> usize
    where
        F: FnMut(&[Real], &mut [Real]) -> Result<(), String>,
    {
        let n = y.len();
        let m = self.options.restart.max(1);
        let ynorm = norm(y);
        let bnorm = norm(&self.g);
        let target = eta * bnorm;
        self.d.iter_mut().for_each(|v| *v = 0.0);
        let mut total = 0;
        // r0 = −g − J d (d = 0 at the start of the first cycle).
        let mut first_cycle = true;
        loop {
            // Residual of the linear system.
            if first_cycle {
                for i in 0..n {
                    self.v[0][i] = -self.g[i];
                }
                first_cycle = false;
            } else {
                let dv = std::mem::take(&mut self.d);
                self.jacobian_vector(residual, y, ynorm, &dv, stats);
                self.d = dv;
                for i in 0..n {
                    self.v[0][i] = -self.g[i] - self.jv[i];
                }
            }
            let beta = norm(&self.v[0]);
            if beta <= target || beta == 0.0 || !beta.is_finite() {
                return total;
            }
            for x in self.v[0].iter_mut() {
                *x /= beta;
            }
            self.rhs.iter_mut().for_each(|v| *v = 0.0);
            self.rhs[0] = beta;
            let mut k_used = 0;
            for j in 0..m {
                precond.apply(&self.v[j], &mut self.z[j]);
                let zj = std::mem::take(&mut self.z[j]);
                self.jacobian_vector(residual, y, ynorm, &zj, stats);
                self.z[j] = zj;
                self.w.copy_from_slice(&self.jv);
                // Modified Gram–Schmidt.
                for i in 0..=j {
                    let hij = dot(&self.w, &self.v[i]);
                    self.hess[i * m + j] = hij;
                    for (wk, vk) in self.w.iter_mut().zip(&self.v[i]) {
                        *wk -= hij * vk;
                    }
                }
                let hnext = norm(&self.w);
                self.hess[(j + 1) * m + j] = hnext;
                if hnext > 0.0 {
                    for (vk, wk) in self.v[j + 1].iter_mut().zip(&self.w) {
                        *vk = wk / hnext;
                    }
                }
                // Apply previous Givens rotations to column j.
                for i in 0..j {
                    let a = self.hess[i * m + j];
                    let b = self.hess[(i + 1) * m + j];
                    self.hess[i * m + j] = self.cs[i] * a + self.sn[i] * b;
                    self.hess[(i + 1) * m + j] = -self.sn[i] * a + self.cs[i] * b;
                }
                let a = self.hess[j * m + j];
                let b = self.hess[(j + 1) * m + j];
                let r = a.hypot(b);
                let (c, s) = if r == 0.0 { (1.0, 0.0) } else { (a / r, b / r) };
                self.cs[j] = c;
                self.sn[j] = s;
                self.hess[j * m + j] = r;
                self.hess[(j + 1) * m + j] = 0.0;
                self.rhs[j + 1] = -s * self.rhs[j];
                self.rhs[j] *= c;
                total += 1;
                k_used = j + 1;
                if self.rhs[j + 1].abs() <= target
                    || hnext == 0.0
                    || total >= self.options.max_krylov
                {
                    break;
                }
            }
            // Back substitution: H y = rhs (upper triangular k_used × k_used).
            for i in (0..k_used).rev() {
                let mut s = self.rhs[i];
                for l in (i + 1)..k_used {
                    s -= self.hess[i * m + l] * self.rhs[l];
                }
                let hii = self.hess[i * m + i];
                self.rhs[i] = if hii != 0.0 { s / hii } else { 0.0 };
            }
            for l in 0..k_used {
                let cl = self.rhs[l];
                for (dk, zk) in self.d.iter_mut().zip(&self.z[l]) {
                    *dk += cl * zk;
                }
            }
            if total >= self.options.max_krylov || k_used < m {
                return total;
            }
        }
    }

    /// `jv ← J(y) v` by a forward difference of the residual.
    fn jacobian_vector<F>(
        &mut self,
        residual: &mut F,
        y: &[Real],
        ynorm: Real,
        v: &[Real],
        stats: &mut NewtonStats,
    ) where
        F: FnMut(&[Real], &mut [Real]) -> Result<(), String>,
    {
        let vnorm = norm(v);
        if vnorm == 0.0 {
            self.jv.iter_mut().for_each(|x| *x = 0.0);
            return;
        }
        let eps = Real::EPSILON.sqrt() * (1.0 + ynorm) / vnorm;
        for i in 0..y.len() {
            self.y_trial[i] = y[i] + eps * v[i];
        }
        stats.residual_evaluations += 1;
        if residual(&self.y_trial, &mut self.jv).is_err() {
            // Try the other side once (a trial point just outside the admissible set).
            for i in 0..y.len() {
                self.y_trial[i] = y[i] - eps * v[i];
            }
            stats.residual_evaluations += 1;
            if residual(&self.y_trial, &mut self.jv).is_err() {
                self.jv.iter_mut().for_each(|x| *x = 0.0);
                return;
            }
            for i in 0..y.len() {
                self.jv[i] = (self.g[i] - self.jv[i]) / eps;
            }
            return;
        }
        for i in 0..y.len() {
            self.jv[i] = (self.jv[i] - self.g[i]) / eps;
        }
    }
}
