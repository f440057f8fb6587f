//! WLC–POW spring network: the in-plane (cytoskeleton) elasticity, SPEC §2 eqs. 2.2–2.3.
//!
//! For every edge `j` of length `l = |x_b − x_a|`, with `x = l/l_max,j`:
//!
//! ```text
//! U_WLC(l) = (k_B T l_max / 4p) (3x² − 2x³)/(1 − x)        attractive worm-like chain
//! U_POW(l) = k_p,j / ((m − 1) l^{m−1})                      repulsive power law, m > 1
//! E        = Σ_j [U_WLC(l_j) + U_POW(l_j) − U_j(l₀,j)]
//! ```
//!
//! (the POW term with the corrected **plus** sign, SPEC §5; the constant `U_j(l₀,j)` makes the
//! reference energy zero and changes no force). The spring tension is
//!
//! ```text
//! f(l) = dU/dl = (k_B T/p) [1/(4(1−x)²) − 1/4 + x] − k_p,j / l^m     (> 0: pulls a and b together)
//! ```
//!
//! and the nodal forces are `F_a = +f ê`, `F_b = −f ê`, `ê = (x_b − x_a)/l` — so
//! `F = −∂E/∂x` exactly. Stress-free reference (Fedosov, Caswell & Karniadakis 2010): every
//! spring has its own rest length `l₀,j` (from [`crate::membrane::ReferenceState`]), the
//! same ratio `x₀ = l₀,j/l_max,j`, and `k_p,j = (k_B T/p)[1/(4(1−x₀)²) − 1/4 + x₀] l₀,j^m` so
//! that `f(l₀,j) = 0`. Persistence length `p`, `x₀`, `m` and `k_B T` come from
//! [`crate::membrane::SpringParameters`].
//!
//! Units: lengths µm, `k_B T` pN·µm, forces pN, energies pN·µm. For `l ≥ l_max` the energy
//! is `+∞` and the forces are non-finite (an inadmissible state; the minimiser's line
//! search backs off from it).

use super::EnergyTerm;
use crate::membrane::forces::{blocked_sum, SpringData};
use crate::membrane::params::{ParameterError, SpringParameters};
use crate::real::{Real, Vec3};

/// One spring's constants (also read by the fused kernel, [`crate::membrane::forces`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Spring {
    a: u32,
    b: u32,
    pub(crate) inv_lmax: Real,
    /// `k_B T l_max / (4p)`.
    wlc_energy_scale: Real,
    pub(crate) k_p: Real,
    rest_energy: Real,
}

/// The WLC–POW spring network over a fixed edge list.
#[derive(Debug, Clone)]
pub struct WlcPowSprings {
    springs: Vec<Spring>,
    /// `k_B T / p` (pN).
    force_scale: Real,
    exponent: Real,
    params: SpringParameters,
}

impl WlcPowSprings {
    /// Springs on the given edges with the given rest lengths (µm), same ratio `x₀` for all.
    pub fn new(
        edges: &[[u32; 2]],
        rest_lengths: &[Real],
        params: &SpringParameters,
    ) -> Result<WlcPowSprings, ParameterError> {
        params.validate()?;
        if edges.len() != rest_lengths.len() {
            return Err(ParameterError::invalid(
                "rest_lengths",
                format!(
                    "{} rest lengths for {} edges",
                    rest_lengths.len(),
                    edges.len()
                ),
            ));
        }
        let kbt = params.thermal_energy;
        let p = params.persistence_length;
        let x0 = params.x0;
        let m = params.exponent;
        let mut springs = Vec::with_capacity(edges.len());
        for (j, (&[a, b], &l0)) in edges.iter().zip(rest_lengths).enumerate() {
            if !(l0.is_finite() && l0 > 0.0) {
                return Err(ParameterError::invalid(
                    "rest_lengths",
                    format!("edge {j} has rest length {l0}"),
                ));
            }
            let lmax = l0 / x0;
            let k_p = (kbt / p) * (1.0 / (4.0 * (1.0 - x0).powi(2)) - 0.25 + x0) * l0.powf(m);
            let mut s = Spring {
                a,
                b,
                inv_lmax: 1.0 / lmax,
                wlc_energy_scale: kbt * lmax / (4.0 * p),
                k_p,
                rest_energy: 0.0,
            };
            s.rest_energy = spring_energy(&s, l0, m);
            springs.push(s);
        }
        Ok(WlcPowSprings {
            springs,
            force_scale: kbt / p,
            exponent: m,
            params: params.clone(),
        })
    }

    /// The spring parameters used.
    pub fn parameters(&self) -> &SpringParameters {
        &self.params
    }

    /// Number of springs.
    pub fn len(&self) -> usize {
        self.springs.len()
    }

    /// Whether there are no springs.
    pub fn is_empty(&self) -> bool {
        self.springs.is_empty()
    }

    /// The data the fused kernel reads (spring `j` on edge `j` of the edge list given).
    pub(crate) fn kernel_data(&self) -> SpringData<'_> {
        SpringData {
            springs: &self.springs,
            force_scale: self.force_scale,
            exponent: self.exponent,
        }
    }

    /// Tension `f(l)` of spring `j` at length `l` (pN, positive = contractile).
    pub fn tension(&self, j: usize, l: Real) -> Real {
        spring_tension(&self.springs[j], l, self.force_scale, self.exponent)
    }
}

#[inline(always)]
pub(crate) fn spring_energy(s: &Spring, l: Real, m: Real) -> Real {
    let x = l * s.inv_lmax;
    if x >= 1.0 {
        return Real::INFINITY;
    }
    let wlc = s.wlc_energy_scale * x * x * (3.0 - 2.0 * x) / (1.0 - x);
    let pow = if m == 2.0 {
        s.k_p / l
    } else {
        s.k_p / ((m - 1.0) * l.powf(m - 1.0))
    };
    wlc + pow - s.rest_energy
}

#[inline(always)]
fn spring_tension(s: &Spring, l: Real, force_scale: Real, m: Real) -> Real {
    let x = l * s.inv_lmax;
    if x >= 1.0 {
        return Real::INFINITY;
    }
    let omx = 1.0 - x;
    let wlc = force_scale * (0.25 / (omx * omx) - 0.25 + x);
    let pow = if m == 2.0 {
        s.k_p / (l * l)
    } else {
        s.k_p / l.powf(m)
    };
    wlc - pow
}

impl EnergyTerm for WlcPowSprings {
    fn name(&self) -> &'static str {
        "wlc-pow"
    }

    fn energy(&self, x: &[Vec3]) -> Real {
        let m = self.exponent;
        blocked_sum(
            self.springs
                .iter()
                .map(|s| spring_energy(s, (x[s.b as usize] - x[s.a as usize]).length(), m)),
        )
    }

    fn add_forces_and_energy(&self, x: &[Vec3], f: &mut [Vec3]) -> Real {
        let (fs, m) = (self.force_scale, self.exponent);
        blocked_sum(self.springs.iter().map(|s| {
            let d = x[s.b as usize] - x[s.a as usize];
            let l = d.length();
            let fv = d * (spring_tension(s, l, fs, m) / l);
            f[s.a as usize] += fv;
            f[s.b as usize] -= fv;
            spring_energy(s, l, m)
        }))
    }

    fn add_forces(&self, x: &[Vec3], f: &mut [Vec3]) {
        let (fs, m) = (self.force_scale, self.exponent);
        if m == 2.0 {
            for s in &self.springs {
                let d = x[s.b as usize] - x[s.a as usize];
                let l = d.length();
                let xr = l * s.inv_lmax;
                let t = if xr < 1.0 {
                    let omx = 1.0 - xr;
                    fs * (0.25 / (omx * omx) - 0.25 + xr) - s.k_p / (l * l)
                } else {
                    Real::INFINITY
                };
                let fv = d * (t / l);
                f[s.a as usize] += fv;
                f[s.b as usize] -= fv;
            }
        } else {
            for s in &self.springs {
                let d = x[s.b as usize] - x[s.a as usize];
                let l = d.length();
                let fv = d * (spring_tension(s, l, fs, m) / l);
                f[s.a as usize] += fv;
                f[s.b as usize] -= fv;
            }
        }
    }
}
