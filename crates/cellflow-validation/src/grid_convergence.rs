//! Three-grid convergence: the observed order, the extrapolated limit and its uncertainty,
//! after Celik, Ghia, Roache, Freitas, Coleman & Raad, "Procedure for estimation and
//! reporting of uncertainty due to discretization in CFD applications", J. Fluids Eng. 130,
//! 078001 (2008) — Richardson extrapolation with Roache's grid convergence index (GCI).
//!
//! # The model and its solution
//! A quantity computed on grids of spacing `h₁ < h₂ < h₃` (fine, medium, coarse) is taken to
//! follow `φ(h) = φ∞ + c hᵖ` with three unknowns `φ∞, c, p`. With the refinement ratios
//! `r₂₁ = h₂/h₁`, `r₃₂ = h₃/h₂` (not necessarily equal) and the differences
//! `ε₂₁ = φ₂ − φ₁`, `ε₃₂ = φ₃ − φ₂`, the model gives exactly
//!
//! ```text
//!   ε₃₂ / ε₂₁ = g(p) = r₂₁ᵖ (r₃₂ᵖ − 1) / (r₂₁ᵖ − 1),
//! ```
//!
//! which rises monotonically from `g(0⁺) = ln r₃₂ / ln r₂₁` as `p` grows. The order is the
//! root of that equation, found by bisection on `p ∈ [P_MIN, P_MAX]` (Celik et al. iterate
//! a fixed point of the same relation; the root is the same, and bisection cannot wander).
//! Then
//!
//! ```text
//!   φ∞ = φ₁ − ε₂₁ / (r₂₁ᵖ − 1),
//!   GCI₂₁ = F_s |ε₂₁ / φ₁| / (r₂₁ᵖ − 1),  F_s = 1.25 (three grids),
//! ```
//!
//! the GCI being the relative uncertainty band of the fine-grid value (Roache's safety
//! factor 1.25 for a three-grid study with the order observed).
//!
//! # When it does not apply
//! Three numbers always fit three unknowns, so the procedure says nothing about whether the
//! grids are in the asymptotic range beyond the sign and size of the ratio. It is refused
//! (the result says why, [`Regime`]) when `ε₃₂/ε₂₁ < 0` (oscillatory convergence: Celik et
//! al.'s warning sign), when the ratio lies below `g(P_MIN)` (the differences do not shrink
//! as a positive order would make them: divergent or far from asymptotic), or above
//! `g(P_MAX)` (the fine pair agrees far better than any order up to `P_MAX` explains —
//! usually a lucky cancellation). No limit is then given.
//!
//! # Sensitivity to the order
//! Beside the observed order the result gives the limit at `p ± 0.5` from the two finest
//! grids (`φ∞(q) = φ₁ − ε₂₁ / (r₂₁^q − 1)`), and [`crate::rigid::fixed_order_fit`] gives the
//! least-squares limit at an assumed order over all three grids with its residual and
//! standard error (one degree of freedom), which the exact three-parameter fit cannot.

/// Smallest and largest order the bisection admits.
pub const P_MIN: f64 = 0.05;
/// Largest order the bisection admits.
pub const P_MAX: f64 = 8.0;
/// Roache's safety factor for a three-grid study.
pub const SAFETY: f64 = 1.25;

/// Whether the three values are in the range where the power law can be solved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Regime {
    /// Monotone convergence at a solvable order.
    Monotone,
    /// `ε₃₂/ε₂₁ < 0`: the values oscillate about their limit.
    Oscillatory,
    /// The differences do not shrink as a positive order makes them (ratio below
    /// `g(P_MIN)`): divergent, or far from the asymptotic range.
    NotConverging,
    /// The fine pair agrees better than order `P_MAX` explains (ratio above `g(P_MAX)`).
    BeyondMaxOrder,
    /// The three values are equal: the limit is that value, with no order and no band.
    Constant,
    /// Two grids coincide, a value is not finite, or the two finest values are equal
    /// while the coarse one differs.
    Degenerate,
}

impl Regime {
    /// How the regime reads in a report.
    pub fn describe(self) -> &'static str {
        match self {
            Regime::Monotone => "monotone",
            Regime::Oscillatory => "oscillatory (ε₃₂/ε₂₁ < 0): no order, no limit",
            Regime::NotConverging => "not converging at a positive order: no limit",
            Regime::BeyondMaxOrder => "fine pair closer than order 8 explains: no limit",
            Regime::Constant => "equal on every grid",
            Regime::Degenerate => "degenerate (equal grids or values): no limit",
        }
    }
}

/// The three-grid result (module docs); the grids may be given in any order. The numbers
/// are NaN unless the regime is [`Regime::Monotone`], except for [`Regime::Constant`]
/// (limit the common value, GCI 0).
#[derive(Debug, Clone, Copy)]
pub struct ThreeGrid {
    /// The regime.
    pub regime: Regime,
    /// `ε₃₂ / ε₂₁`.
    pub ratio: f64,
    /// The observed order `p`.
    pub order: f64,
    /// The extrapolated limit `φ∞`.
    pub limit: f64,
    /// GCI of the finest grid, relative to its value.
    pub gci_fine: f64,
    /// The limit at `p − 0.5` and `p + 0.5` from the two finest grids.
    pub limit_at: [f64; 2],
}

/// `g(p) = r₂₁ᵖ (r₃₂ᵖ − 1) / (r₂₁ᵖ − 1)`.
fn ratio_of_order(p: f64, r21: f64, r32: f64) -> f64 {
    let a = r21.powf(p);
    a * (r32.powf(p) - 1.0) / (a - 1.0)
}

/// The three-grid analysis of `(h, φ)` pairs (module docs).
pub fn three_grid(h: [f64; 3], phi: [f64; 3]) -> ThreeGrid {
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| h[a].total_cmp(&h[b]));
    let (h1, h2, h3) = (h[idx[0]], h[idx[1]], h[idx[2]]);
    let (f1, f2, f3) = (phi[idx[0]], phi[idx[1]], phi[idx[2]]);
    let nan = ThreeGrid {
        regime: Regime::Degenerate,
        ratio: f64::NAN,
        order: f64::NAN,
        limit: f64::NAN,
        gci_fine: f64::NAN,
        limit_at: [f64::NAN; 2],
    };
    let finite = [h1, h2, h3, f1, f2, f3].iter().all(|v| v.is_finite());
    if !(finite && h1 > 0.0 && h2 > h1 && h3 > h2) {
        return nan;
    }
    if f1 == f2 && f2 == f3 {
        return ThreeGrid {
            regime: Regime::Constant,
            limit: f1,
            gci_fine: 0.0,
            limit_at: [f1; 2],
            ..nan
        };
    }
    if f2 == f1 {
        return nan;
    }
    let (r21, r32) = (h2 / h1, h3 / h2);
    let (e21, e32) = (f2 - f1, f3 - f2);
    let ratio = e32 / e21;
    let with = |regime| ThreeGrid {
        regime,
        ratio,
        ..nan
    };
    if ratio < 0.0 {
        return with(Regime::Oscillatory);
    }
    let (g_lo, g_hi) = (
        ratio_of_order(P_MIN, r21, r32),
        ratio_of_order(P_MAX, r21, r32),
    );
    if ratio < g_lo {
        return with(Regime::NotConverging);
    }
    if ratio > g_hi {
        return with(Regime::BeyondMaxOrder);
    }
    let (mut lo, mut hi) = (P_MIN, P_MAX);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if ratio_of_order(mid, r21, r32) < ratio {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let p = 0.5 * (lo + hi);
    let at = |q: f64| f1 - e21 / (r21.powf(q) - 1.0);
    ThreeGrid {
        regime: Regime::Monotone,
        ratio,
        order: p,
        limit: at(p),
        gci_fine: SAFETY * (e21 / f1).abs() / (r21.powf(p) - 1.0),
        limit_at: [at((p - 0.5).max(P_MIN)), at(p + 0.5)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An exact power law on unequal refinement ratios (the tank-treading grids 40, 60,
    /// 80 on a 20 µm box) gives back its order and limit.
    #[test]
    fn three_grids_recover_a_power_law_on_unequal_ratios() {
        let h = [0.5, 1.0 / 3.0, 0.25];
        for (p, y0, c) in [(1.0, 4.5, 2.0), (2.0, -1.0, 0.7), (0.6, 10.0, -3.0)] {
            let y = h.map(|v: f64| y0 + c * v.powf(p));
            let g = three_grid(h, y);
            assert_eq!(g.regime, Regime::Monotone, "p = {p}");
            assert!((g.order - p).abs() < 1e-9, "p = {p}: {}", g.order);
            assert!(
                (g.limit - y0).abs() < 1e-9 * y0.abs().max(1.0),
                "{}",
                g.limit
            );
            // The GCI band covers the fine grid's true error with the safety factor.
            let err = ((y[2] - y0) / y[2]).abs();
            assert!((g.gci_fine - SAFETY * err).abs() < 1e-9, "{}", g.gci_fine);
            // A larger assumed order trusts the fine grid more.
            let toward_fine = |v: f64| (v - y[2]).abs();
            assert!(toward_fine(g.limit_at[1]) < toward_fine(g.limit));
            assert!(toward_fine(g.limit_at[0]) > toward_fine(g.limit));
        }
    }

    /// Oscillating, diverging and degenerate sequences give no limit and say why.
    #[test]
    fn three_grids_refuse_what_a_power_law_cannot_explain() {
        let h = [0.5, 1.0 / 3.0, 0.25];
        let osc = three_grid(h, [1.0, 1.2, 1.1]);
        assert_eq!(osc.regime, Regime::Oscillatory);
        assert!(osc.limit.is_nan());
        // Differences that grow as h shrinks.
        let div = three_grid(h, [1.0, 1.1, 1.3]);
        assert_eq!(div.regime, Regime::NotConverging);
        assert!(div.limit.is_nan());
        // The fine pair equal to 1e-12 while the coarse pair differs by 1.
        let beyond = three_grid(h, [0.0, 1.0, 1.0 + 1e-12]);
        assert_eq!(beyond.regime, Regime::BeyondMaxOrder);
        assert_eq!(
            three_grid([0.5, 0.5, 0.25], [1.0, 2.0, 3.0]).regime,
            Regime::Degenerate
        );
        assert_eq!(three_grid(h, [2.0, 1.0, 1.0]).regime, Regime::Degenerate);
        let same = three_grid(h, [1.5; 3]);
        assert_eq!(same.regime, Regime::Constant);
        assert_eq!((same.limit, same.gci_fine), (1.5, 0.0));
        assert_eq!(
            three_grid(h, [1.0, f64::NAN, 3.0]).regime,
            Regime::Degenerate
        );
    }

    /// The order of the input does not matter.
    #[test]
    fn three_grids_sort_their_input() {
        let h = [0.25, 0.5, 1.0 / 3.0];
        let y = h.map(|v: f64| 2.0 + v * v);
        let g = three_grid(h, y);
        assert!((g.order - 2.0).abs() < 1e-9 && (g.limit - 2.0).abs() < 1e-12);
    }
}
