//! Physical membrane parameters and the WLC–POW spring parameters derived from them
//! (Fedosov, Caswell & Karniadakis, Biophys. J. 98:2215, 2010; formulas.md §5).
//!
//! Given the temperature `T`, the target linear shear modulus `µ₀`, the ratio
//! `x₀ = l₀/l_max` and the POW exponent `m`, and the representative spring length `l₀` of a
//! mesh (`S₀/Nt = (√3/4) l₀²`, so `l₀` grows as N shrinks: coarse-graining):
//!
//! ```text
//! k_p = (k_BT l₀^m / p) · x₀(4x₀² − 9x₀ + 6) / (4(1 − x₀)²)              (zero force at l₀)
//! µ₀  = √3 k_BT/(4 p l_max x₀) [x₀/(2(1−x₀)³) − 1/(4(1−x₀)²) + 1/4] + √3 k_p (m+1)/(4 l₀^{m+1})
//! p   = √3 k_BT/(4 µ₀ l₀) [x₀/(2(1−x₀)³) − 1/(4(1−x₀)²) + 1/4 + (m+1) x₀(4x₀²−9x₀+6)/(4(1−x₀)²)]
//! ```
//!
//! (`k_p` in the first line equals `(k_BT/p)[1/(4(1−x₀)²) − 1/4 + x₀] l₀^m`.) With zero
//! force at `l₀` the formula for µ₀ equals `(√3/4) U''(l₀)`, the exact linear shear modulus
//! of a regular triangular network (checked by `tests/membrane_params.rs`). The paper's
//! `l₀ = 75 nm, l_max = 3.17 l₀, p = 7.5 nm, T = 296 K, m = 2` give µ₀ = 6.31 µN/m (SPEC §5).
//!
//! Units: `k_B = 1.380649e-5 pN·µm/K`, lengths µm, moduli pN/µm (= µN/m), `k_c` pN·µm,
//! `k_v` pN/µm².

use thiserror::Error;

use super::mesh::MeshError;
use crate::real::Real;

/// Boltzmann's constant in pN·µm/K.
pub const BOLTZMANN: Real = 1.380649e-5;

/// Joules to pN·µm (1 pN·µm = 1e-18 J).
pub const JOULE: Real = 1e18;

/// A parameter set that cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParameterError {
    /// A parameter is out of range.
    #[error("{what}: {why}")]
    Invalid {
        /// The parameter.
        what: String,
        /// Why.
        why: String,
    },
    /// `l₀ ≥ l_max`: the springs would start at or beyond full extension.
    #[error("rest length l0 = {rest_length} µm is not below the maximum length lmax = {max_length} µm (need 0 < l0/lmax < 1)")]
    RestLengthNotBelowMaximum {
        /// l₀ (µm).
        rest_length: Real,
        /// l_max (µm).
        max_length: Real,
    },
    /// The reference mesh is unusable.
    #[error("reference mesh: {0}")]
    Mesh(#[from] MeshError),
}

impl ParameterError {
    /// Convenience constructor for [`ParameterError::Invalid`].
    pub fn invalid(what: impl Into<String>, why: impl Into<String>) -> Self {
        ParameterError::Invalid {
            what: what.into(),
            why: why.into(),
        }
    }
}

fn positive(what: &str, v: Real) -> Result<(), ParameterError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ParameterError::invalid(
            what,
            format!("must be positive and finite, got {v}"),
        ))
    }
}

fn non_negative(what: &str, v: Real) -> Result<(), ParameterError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ParameterError::invalid(
            what,
            format!("must be ≥ 0 and finite, got {v}"),
        ))
    }
}

/// WLC–POW spring parameters (per representative spring of length `l₀`).
#[derive(Debug, Clone, PartialEq)]
pub struct SpringParameters {
    /// Temperature T (K).
    pub temperature: Real,
    /// `k_B T` (pN·µm).
    pub thermal_energy: Real,
    /// Representative rest length l₀ (µm).
    pub rest_length: Real,
    /// Maximum length l_max = l₀/x₀ (µm).
    pub max_length: Real,
    /// x₀ = l₀/l_max.
    pub x0: Real,
    /// Persistence length p (µm).
    pub persistence_length: Real,
    /// POW coefficient k_p of the representative spring (pN·µm^m), zero force at l₀.
    pub pow_coefficient: Real,
    /// POW exponent m > 1.
    pub exponent: Real,
}

fn bracket(x0: Real) -> Real {
    x0 / (2.0 * (1.0 - x0).powi(3)) - 1.0 / (4.0 * (1.0 - x0).powi(2)) + 0.25
}

fn zero_force_factor(x0: Real) -> Real {
    // 1/(4(1−x₀)²) − 1/4 + x₀ = x₀(4x₀² − 9x₀ + 6)/(4(1−x₀)²)
    x0 * (4.0 * x0 * x0 - 9.0 * x0 + 6.0) / (4.0 * (1.0 - x0).powi(2))
}

impl SpringParameters {
    /// Spring parameters from explicit lengths (the paper's form): `l₀`, `l_max`, `p` in µm,
    /// `k_p` from zero force at `l₀`. Fails if `l₀ ≥ l_max`.
    pub fn from_lengths(
        temperature: Real,
        rest_length: Real,
        max_length: Real,
        persistence_length: Real,
        exponent: Real,
    ) -> Result<SpringParameters, ParameterError> {
        positive("temperature", temperature)?;
        positive("rest_length", rest_length)?;
        positive("max_length", max_length)?;
        positive("persistence_length", persistence_length)?;
        if rest_length >= max_length {
            return Err(ParameterError::RestLengthNotBelowMaximum {
                rest_length,
                max_length,
            });
        }
        let x0 = rest_length / max_length;
        let kbt = BOLTZMANN * temperature;
        let s = SpringParameters {
            temperature,
            thermal_energy: kbt,
            rest_length,
            max_length,
            x0,
            persistence_length,
            pow_coefficient: kbt * rest_length.powf(exponent) / persistence_length
                * zero_force_factor(x0),
            exponent,
        };
        s.validate()?;
        Ok(s)
    }

    /// Spring parameters realising the linear shear modulus `µ₀` (pN/µm) for springs of
    /// representative length `l₀` (µm) with `x₀ = l₀/l_max` and exponent `m`.
    pub fn from_shear_modulus(
        temperature: Real,
        shear_modulus: Real,
        rest_length: Real,
        x0: Real,
        exponent: Real,
    ) -> Result<SpringParameters, ParameterError> {
        positive("temperature", temperature)?;
        positive("shear_modulus", shear_modulus)?;
        positive("rest_length", rest_length)?;
        if !(x0.is_finite() && x0 > 0.0 && x0 < 1.0) {
            return Err(ParameterError::RestLengthNotBelowMaximum {
                rest_length,
                max_length: rest_length / x0,
            });
        }
        if !(exponent.is_finite() && exponent > 1.0) {
            return Err(ParameterError::invalid(
                "pow_exponent",
                format!("m must be > 1, got {exponent}"),
            ));
        }
        let kbt = BOLTZMANN * temperature;
        let sqrt3 = 3.0_f64.sqrt();
        let p = sqrt3 * kbt / (4.0 * shear_modulus * rest_length)
            * (bracket(x0) + (exponent + 1.0) * zero_force_factor(x0));
        Self::from_lengths(temperature, rest_length, rest_length / x0, p, exponent)
    }

    /// Checks ranges: positive finite lengths and temperature, `0 < x₀ < 1`, `m > 1`.
    pub fn validate(&self) -> Result<(), ParameterError> {
        positive("temperature", self.temperature)?;
        positive("thermal_energy", self.thermal_energy)?;
        positive("rest_length", self.rest_length)?;
        positive("persistence_length", self.persistence_length)?;
        if !(self.x0 > 0.0 && self.x0 < 1.0) || self.rest_length >= self.max_length {
            return Err(ParameterError::RestLengthNotBelowMaximum {
                rest_length: self.rest_length,
                max_length: self.max_length,
            });
        }
        if !(self.exponent.is_finite() && self.exponent > 1.0) {
            return Err(ParameterError::invalid(
                "pow_exponent",
                format!("m must be > 1, got {}", self.exponent),
            ));
        }
        Ok(())
    }

    /// Linear shear modulus of the network by the Fedosov formula (pN/µm).
    pub fn shear_modulus(&self) -> Real {
        let sqrt3 = 3.0_f64.sqrt();
        let (l0, m) = (self.rest_length, self.exponent);
        self.wlc_shear_modulus()
            + sqrt3 * self.pow_coefficient * (m + 1.0) / (4.0 * l0.powf(m + 1.0))
    }

    /// The WLC part of [`Self::shear_modulus`] (pN/µm).
    pub fn wlc_shear_modulus(&self) -> Real {
        3.0_f64.sqrt() * self.thermal_energy
            / (4.0 * self.persistence_length * self.max_length * self.x0)
            * bracket(self.x0)
    }
}

impl std::fmt::Display for SpringParameters {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "WLC-POW springs: T = {:.2} K (kBT = {:.4e} pN·µm), l0 = {:.5} µm, lmax = {:.5} µm (x0 = {:.4}), p = {:.5e} µm, kp = {:.5e} pN·µm^{}, m = {}, mu0 = {:.4} µN/m (WLC part {:.4})",
            self.temperature,
            self.thermal_energy,
            self.rest_length,
            self.max_length,
            self.x0,
            self.persistence_length,
            self.pow_coefficient,
            self.exponent,
            self.exponent,
            self.shear_modulus(),
            self.wlc_shear_modulus()
        )
    }
}

/// Which terms of the membrane energy are switched on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Terms {
    /// WLC–POW springs.
    pub springs: bool,
    /// Local and global area constraints.
    pub area: bool,
    /// Volume constraint.
    pub volume: bool,
    /// Bending.
    pub bending: bool,
}

impl Default for Terms {
    /// All terms on.
    fn default() -> Self {
        Terms {
            springs: true,
            area: true,
            volume: true,
            bending: true,
        }
    }
}

/// The physical parameters of a membrane (units in the module header).
#[derive(Debug, Clone, PartialEq)]
pub struct MembraneParameters {
    /// Temperature (K). Default 296 K (the paper's).
    pub temperature: Real,
    /// Linear shear modulus µ₀ (pN/µm = µN/m). Default 6.3 (Fedosov 2010; the paper's
    /// springs give 6.31).
    pub shear_modulus: Real,
    /// Bending modulus k_c (pN·µm). Default 0.24 = 2.4e-19 J (the paper's number in J; its
    /// "200 k_BT" would be 0.817, SPEC §5).
    pub bending_modulus: Real,
    /// Spontaneous curvature H₀ (1/µm). Default 0.
    pub spontaneous_curvature: Real,
    /// Shape memory of the bending: each vertex bends about `H₀` plus its mean curvature in
    /// the reference mesh, so the reference shape carries no bending stress (Jülicher model
    /// only). Default false (the Helfrich energy about `H₀`).
    pub reference_curvature: bool,
    /// x₀ = l₀/l_max. Default 1/2.2 (Fedosov 2010; the paper's 1/3.17 is the other choice).
    pub x0: Real,
    /// POW exponent m. Default 2 (SPEC §5).
    pub pow_exponent: Real,
    /// Local area modulus k_t (pN/µm). Default 4359 = 6000 k_BT/(75 nm)² at 296 K (paper).
    pub local_area_modulus: Real,
    /// Global area modulus k_s (pN/µm). Default 4359 (paper, as k_t).
    pub global_area_modulus: Real,
    /// Volume modulus k_v (pN/µm²). Default 5.81e4 = 6000 k_BT/(75 nm)³ (paper).
    pub volume_modulus: Real,
    /// Which terms are on.
    pub terms: Terms,
}

impl Default for MembraneParameters {
    fn default() -> Self {
        let kbt = BOLTZMANN * 296.0;
        let l0 = 0.075;
        MembraneParameters {
            temperature: 296.0,
            shear_modulus: 6.3,
            bending_modulus: 2.4e-19 * JOULE,
            spontaneous_curvature: 0.0,
            reference_curvature: false,
            x0: 1.0 / 2.2,
            pow_exponent: 2.0,
            local_area_modulus: 6000.0 * kbt / (l0 * l0),
            global_area_modulus: 6000.0 * kbt / (l0 * l0),
            volume_modulus: 6000.0 * kbt / (l0 * l0 * l0),
            terms: Terms::default(),
        }
    }
}

impl MembraneParameters {
    /// Checks every parameter's range.
    pub fn validate(&self) -> Result<(), ParameterError> {
        positive("temperature", self.temperature)?;
        positive("shear_modulus", self.shear_modulus)?;
        non_negative("bending_modulus", self.bending_modulus)?;
        if !self.spontaneous_curvature.is_finite() {
            return Err(ParameterError::invalid(
                "spontaneous_curvature",
                "must be finite",
            ));
        }
        if !(self.x0.is_finite() && self.x0 > 0.0 && self.x0 < 1.0) {
            return Err(ParameterError::invalid(
                "x0",
                format!(
                    "x0 = l0/lmax must lie in (0, 1) (l0 < lmax), got {}",
                    self.x0
                ),
            ));
        }
        if !(self.pow_exponent.is_finite() && self.pow_exponent > 1.0) {
            return Err(ParameterError::invalid("pow_exponent", "m must be > 1"));
        }
        non_negative("local_area_modulus", self.local_area_modulus)?;
        non_negative("global_area_modulus", self.global_area_modulus)?;
        non_negative("volume_modulus", self.volume_modulus)?;
        Ok(())
    }

    /// `k_B T` (pN·µm).
    pub fn thermal_energy(&self) -> Real {
        BOLTZMANN * self.temperature
    }
}
