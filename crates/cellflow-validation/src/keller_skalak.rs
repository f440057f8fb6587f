//! Keller & Skalak (1982) theory of a fluid ellipsoid in simple shear, and Jeffery's (1922)
//! orbit of a rigid spheroid — the closed-form references of the flow cases.
//!
//! Keller–Skalak (formulas and checks: `../shared/reference/formulas.md` §3). Semi-axes
//! `a1` (major, in the shear plane), `a2` (minor, in the shear plane), `a3` (along the
//! vorticity); shear flow `u1 = κ ξ2`; `θ` = angle of `a1` from the flow direction,
//! counter-clockwise; `λ = μ_inner/μ_outer`. With `r2 = a2/a1`, `αi = ai/(a1a2a3)^{1/3}`,
//!
//! ```text
//! g3' = ∫₀^∞ ds / [(α1²+s)(α2²+s) Δ],  Δ² = (α1²+s)(α2²+s)(α3²+s)
//! z1 = ½(1/r2 − r2),  z2 = g3'(α1² + α2²)
//! f1 = (r2 − 1/r2)²,  f2 = 4 z1²(1 − 2/z2),  f3 = −4 z1/z2
//! ν  = −f3 (f2 − λ f1)⁻¹ κ cos 2θ                     (tank-treading frequency, rad/s)
//! dθ/dt = A + B cos 2θ,  A = −κ/2,  B = 2κ {½ + f3/(z1 (f2 − λ f1))} z1/(1/r2 + r2)
//! ```
//!
//! Steady tank-treading exists when `B ≥ −A`: `θ* = ½ arccos(−A/B)`, `ν* = ν(θ*)`;
//! otherwise the ellipsoid flips with half-period `π/√(A² − B²)`.
//!
//! Jeffery: a spheroid with semi-axes `S1 > S2` (`r = S1/S2`), symmetry axis in the shear
//! plane: `tan θ = −(S2/S1) tan(γ̇t/(r + 1/r))`, period `T = 2π(r + 1/r)/γ̇`.

/// `g3'` by the substitution `s = e^x` and the composite Simpson rule on x ∈ [−40, 40].
fn g3_prime(al1: f64, al2: f64, al3: f64) -> f64 {
    let f = |s: f64| {
        let (p, q, r) = (al1 * al1 + s, al2 * al2 + s, al3 * al3 + s);
        1.0 / (p * q * (p * q * r).sqrt())
    };
    let (lo, hi, n) = (-40.0_f64, 40.0_f64, 8000usize);
    let dx = (hi - lo) / n as f64;
    let mut sum = 0.0;
    for i in 0..=n {
        let x = lo + i as f64 * dx;
        let s = x.exp();
        let w = if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        sum += w * f(s) * s;
    }
    sum * dx / 3.0
}

/// The Keller–Skalak shape functions of one ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KsShape {
    /// Semi-axes (a1, a2, a3).
    pub axes: [f64; 3],
    /// f1, f2, f3.
    pub f: [f64; 3],
    /// z1, z2.
    pub z: [f64; 2],
}

impl KsShape {
    /// Shape functions for `a1 ≥ a2` in the shear plane and `a3` along the vorticity.
    pub fn new(a1: f64, a2: f64, a3: f64) -> Self {
        let a0 = (a1 * a2 * a3).cbrt();
        let (al1, al2, al3) = (a1 / a0, a2 / a0, a3 / a0);
        let g = g3_prime(al1, al2, al3);
        let r2 = a2 / a1;
        let z1 = 0.5 * (1.0 / r2 - r2);
        let z2 = g * (al1 * al1 + al2 * al2);
        let f1 = (r2 - 1.0 / r2).powi(2);
        let f2 = 4.0 * z1 * z1 * (1.0 - 2.0 / z2);
        let f3 = -4.0 * z1 / z2;
        KsShape {
            axes: [a1, a2, a3],
            f: [f1, f2, f3],
            z: [z1, z2],
        }
    }

    /// `(A, B)` of `dθ/dt = A + B cos 2θ` at shear rate `kappa` and viscosity ratio `lambda`.
    pub fn ab(&self, kappa: f64, lambda: f64) -> (f64, f64) {
        let [a1, a2, _] = self.axes;
        let [f1, f2, f3] = self.f;
        let z1 = self.z[0];
        let r2 = a2 / a1;
        let b = 2.0 * kappa * (0.5 + f3 / (z1 * (f2 - lambda * f1))) * z1 / (1.0 / r2 + r2);
        (-0.5 * kappa, b)
    }

    /// Tank-treading frequency ν (rad/s, negative = clockwise) at inclination `theta`.
    pub fn nu(&self, theta: f64, kappa: f64, lambda: f64) -> f64 {
        let [f1, f2, f3] = self.f;
        -f3 / (f2 - lambda * f1) * kappa * (2.0 * theta).cos()
    }

    /// Steady tank-treading `(θ*, ν*)`, or `None` if the ellipsoid flips.
    pub fn steady(&self, kappa: f64, lambda: f64) -> Option<(f64, f64)> {
        let (a, b) = self.ab(kappa, lambda);
        if b.abs() < a.abs() {
            return None;
        }
        let theta = 0.5 * (-a / b).acos();
        Some((theta, self.nu(theta, kappa, lambda)))
    }
}

/// Jeffery's period `2π(r + 1/r)/γ̇` of a spheroid with aspect ratio `r = S1/S2`.
pub fn jeffery_period(r: f64, shear_rate: f64) -> f64 {
    2.0 * std::f64::consts::PI * (r + 1.0 / r) / shear_rate
}

/// Jeffery's angle `θ(t)` (from the flow direction, starting at 0, decreasing), unwrapped.
pub fn jeffery_angle(t: f64, r: f64, shear_rate: f64) -> f64 {
    let phase = shear_rate * t / (r + 1.0 / r);
    // tan θ = −(1/r) tan φ, continued through the branches.
    let two_pi = 2.0 * std::f64::consts::PI;
    let (s, c) = phase.sin_cos();
    // The same branch as atan2(s, c), whose winding number is that of φ.
    let n = ((phase - s.atan2(c)) / two_pi).round();
    -s.atan2(r * c) - two_pi * n
}

/// The rotation rates of a measured `θ(t)` fitted to Jeffery's law.
///
/// Jeffery's orbit of a spheroid with aspect ratio `r = S1/S2` (symmetry axis in the shear
/// plane) obeys `−dθ/dt = ω_f sin²θ + ω_s cos²θ` with `ω_s = γ̇/(1 + r²)` (major axis along
/// the flow, the slow phase) and `ω_f = γ̇ r²/(1 + r²)` (across it, the fast phase). A
/// linear least-squares fit of the sampled rates (central differences) on `sin²θ`, `cos²θ`
/// gives `ω_s`, `ω_f`; from them the **hydrodynamic** aspect ratio `1/r_h = (ω_s/ω_f)^{1/2}`
/// (the spheroid the flow sees) and the shear rate `ω_s + ω_f` that reaches the particle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JefferyRates {
    /// Slow-phase rate `ω_s` (rad/s).
    pub slow: f64,
    /// Fast-phase rate `ω_f` (rad/s).
    pub fast: f64,
    /// RMS residual of the fit (rad/s).
    pub rms: f64,
    /// Samples used.
    pub samples: usize,
}

impl JefferyRates {
    /// The hydrodynamic aspect ratio `S2/S1 = (ω_s/ω_f)^{1/2}`.
    pub fn aspect(&self) -> f64 {
        (self.slow / self.fast).sqrt()
    }
    /// The shear rate that turns the particle, `ω_s + ω_f`.
    pub fn shear_rate(&self) -> f64 {
        self.slow + self.fast
    }
    /// Jeffery's period of the fitted spheroid at the fitted shear rate.
    pub fn period(&self) -> f64 {
        jeffery_period(1.0 / self.aspect(), self.shear_rate())
    }
}

/// Fits [`JefferyRates`] to samples `θ(t)` (unwrapped, decreasing); `None` with fewer than
/// 8 samples or a degenerate fit (rates not positive).
pub fn fit_jeffery_rates(t: &[f64], theta: &[f64]) -> Option<JefferyRates> {
    let n = t.len().min(theta.len());
    if n < 8 {
        return None;
    }
    let mut rows = Vec::with_capacity(n - 2);
    for i in 1..n - 1 {
        let dt = t[i + 1] - t[i - 1];
        if dt <= 0.0 {
            continue;
        }
        let rate = -(theta[i + 1] - theta[i - 1]) / dt;
        let (s, c) = theta[i].sin_cos();
        rows.push((s * s, c * c, rate));
    }
    let (mut ss, mut sc, mut cc, mut bs, mut bc) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(s2, c2, r) in &rows {
        ss += s2 * s2;
        sc += s2 * c2;
        cc += c2 * c2;
        bs += s2 * r;
        bc += c2 * r;
    }
    let det = ss * cc - sc * sc;
    if det.abs() <= 1e-12 * (ss * cc).max(f64::MIN_POSITIVE) {
        return None;
    }
    let fast = (bs * cc - bc * sc) / det;
    let slow = (ss * bc - sc * bs) / det;
    if !(fast > 0.0 && slow > 0.0) {
        return None;
    }
    let rms = (rows
        .iter()
        .map(|&(s2, c2, r)| (fast * s2 + slow * c2 - r).powi(2))
        .sum::<f64>()
        / rows.len() as f64)
        .sqrt();
    Some(JefferyRates {
        slow,
        fast,
        rms,
        samples: rows.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Jeffery's own orbit gives back its aspect ratio and shear rate.
    #[test]
    fn jeffery_rate_fit_recovers_the_aspect_and_the_shear_rate() {
        for (aspect, gd) in [(0.47, 2000.0), (0.7, 2000.0), (0.3, 10.0)] {
            let r = 1.0 / aspect;
            let tj = jeffery_period(r, gd);
            let t: Vec<f64> = (0..=800).map(|i| i as f64 * tj / 800.0).collect();
            let th: Vec<f64> = t.iter().map(|&t| jeffery_angle(t, r, gd)).collect();
            let f = fit_jeffery_rates(&t, &th).expect("fit");
            assert!((f.aspect() / aspect - 1.0).abs() < 2e-3, "{aspect}: {f:?}");
            assert!((f.shear_rate() / gd - 1.0).abs() < 2e-3, "{aspect}: {f:?}");
            assert!((f.period() / tj - 1.0).abs() < 2e-3, "{aspect}: {f:?}");
            assert!(f.rms < 5e-3 * gd, "{aspect}: {f:?}");
        }
        // A thinner spheroid turned by a weaker shear is told apart.
        let (r, gd) = (1.0 / 0.43, 1950.0);
        let tj = jeffery_period(r, gd);
        let t: Vec<f64> = (0..=400).map(|i| i as f64 * tj / 800.0).collect();
        let th: Vec<f64> = t.iter().map(|&t| jeffery_angle(t, r, gd)).collect();
        let f = fit_jeffery_rates(&t, &th).unwrap();
        assert!((f.aspect() - 0.43).abs() < 2e-3 && (f.shear_rate() - gd).abs() < 5.0);
        assert!(fit_jeffery_rates(&t[..5], &th[..5]).is_none());
    }

    const TST_KS: &str =
        include_str!("../../../validation/data/keller_skalak_predictions_tst1984_geometry.csv");

    /// The derived table of `../shared/data`: KS (d = 0, λ = 10/35) for the five
    /// Tran-Son-Tay 1984 young-cell ellipsoids — θ to 0.01°, ν to 0.01 rad/s.
    #[test]
    fn reproduces_the_keller_skalak_table_for_tran_son_tay_geometry() {
        let mut rows = 0;
        for line in TST_KS
            .lines()
            .filter(|l| !l.starts_with('#') && !l.starts_with("shear"))
        {
            let v: Vec<f64> = line.split(',').map(|x| x.trim().parse().unwrap()).collect();
            let (gd, a, b, c) = (v[0], v[1], v[2], v[3]);
            let shape = KsShape::new(a, b, c);
            let (theta, nu) = shape.steady(gd, 10.0 / 35.0).expect("tank-treads");
            assert!(
                (theta.to_degrees() - v[6]).abs() < 0.01,
                "γ̇ = {gd}: θ = {} vs {}",
                theta.to_degrees(),
                v[6]
            );
            assert!(
                (nu.abs() - v[7]).abs() < 0.01,
                "γ̇ = {gd}: ν = {nu} vs {}",
                v[7]
            );
            rows += 1;
        }
        assert_eq!(rows, 5);
    }

    /// KS's own checks: the oblate spheroid r2 = 0.245 changes from tank-treading to
    /// flipping at λ ≈ 2.78; the rigid limit flips with κT = 13.59 (half Jeffery period).
    #[test]
    fn transition_and_rigid_limit_match_keller_skalak() {
        let s = KsShape::new(1.0, 0.245, 1.0);
        assert!(s.steady(1.0, 2.77).is_some());
        assert!(s.steady(1.0, 2.79).is_none());
        let (a, b) = s.ab(1.0, 1e9);
        let half = std::f64::consts::PI / (a * a - b * b).sqrt();
        assert!((half - 13.5925).abs() < 2e-3, "{half}");
        assert!((2.0 * half - jeffery_period(1.0 / 0.245, 1.0)).abs() < 1e-3);
    }

    #[test]
    fn jeffery_angle_is_continuous_and_has_the_period() {
        let (r, g) = (1.0 / 0.47, 2000.0);
        let t = jeffery_period(r, g);
        assert!((t - 8.16e-3).abs() < 5e-5, "{t}");
        let mut prev = jeffery_angle(0.0, r, g);
        for i in 1..=1000 {
            let th = jeffery_angle(i as f64 * t / 1000.0, r, g);
            assert!(
                th <= prev + 1e-12 && prev - th < 0.1,
                "step {i}: {prev} → {th}"
            );
            prev = th;
        }
        assert!((prev + 2.0 * std::f64::consts::PI).abs() < 1e-9, "{prev}");
    }
}
