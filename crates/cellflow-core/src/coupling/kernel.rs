//! Regularised delta kernels of the immersed-boundary transfer.
//!
//! The 3D kernel is a tensor product of a 1D kernel in grid units,
//!
//! ```text
//! δ_h(x) = φ(x/h_x) φ(y/h_y) φ(z/h_z) / (h_x h_y h_z)        [1/length³]
//! ```
//!
//! Kernels provided (r in grid spacings):
//!
//! | kernel | φ(r) | support | Σⱼφ(r−j) | Σⱼ(r−j)φ(r−j) | Σⱼφ²(r−j) |
//! |---|---|---|---|---|---|
//! | [`Kernel::Cosine4`] (the paper, eq. 3.31) | `(1 + cos(πr/2))/4`, `|r| < 2` | 4h | 1 | **not 0**: up to 0.0215 | 3/8 |
//! | [`Kernel::Peskin4`] (Peskin 2002) | `(3 − 2|r| + √(1 + 4|r| − 4r²))/8` for `|r| ≤ 1`, `(5 − 2|r| − √(−7 + 12|r| − 4r²))/8` for `1 ≤ |r| ≤ 2` | 4h | 1 | 0 | 3/8 |
//! | [`Kernel::Roma3`] (Roma, Peskin & Berger 1999) | `(1 + √(1 − 3r²))/3` for `|r| ≤ ½`, `(5 − 3|r| − √(1 − 3(1 − |r|)²))/6` for `½ ≤ |r| ≤ 3/2` | 3h | 1 | 0 | 1/2 |
//!
//! The cosine kernel sums to one for every offset (four samples of a cosine a quarter
//! period apart cancel) and has Σφ² = 3/8, but its first moment vanishes only at offsets
//! 0 and ½: the interpolated value of a linear field is off by at most `0.0215 h |∇u|`, and
//! spreading shifts the point of application by the same amount (a torque error of
//! `0.0215 h |F|` per node). The two Peskin kernels satisfy the first-moment condition
//! exactly, so they interpolate linear fields exactly and conserve torque exactly. The tests
//! in `tests/coupling_transfer.rs` measure all of these on random offsets.
//!
//! **Default: [`Kernel::Peskin4`].** The paper's kernel is kept as an option (`coupling.kernel
//! = "cosine4"`), and `cellflow check` warns when it is used with rigid cells or a membrane
//! stiffer than capillary number 2e-2. The reason is the torque error above. A stiff membrane's
//! nodal forces are large and nearly cancel, so the shifted points of action leave a net
//! torque that the fluid does not balance. Measured at the same grid and time step
//! (`docs/guide.md` §5, `docs/validation/jeffery.md`):
//! - a near-rigid capsule spins at 0.79–0.93 of γ̇/2 at Ca = 1.1e-3 with the cosine kernel and
//!   at 0.99 with Peskin's;
//! - at 3.3e-4 the DLM solve fails with the cosine kernel and runs with Peskin's;
//! - the platelet's (T/2)·γ̇ differs by 3.5 % between its two shear rates with the cosine
//!   kernel and by 1.3 % with Peskin's.
//!
//! Both kernels have the same support and Σφ², so a soft cell's result changes only within
//! its resolution error (the tank-treading and stokes-coupling reports, regenerated under
//! this default). The 3-point kernel is cheaper, but its hydrodynamic radius differs from the
//! 4-point kernels' (`docs/validation/sedimentation.md`).

use crate::real::Real;

/// A 1D regularised delta kernel (see the module table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Kernel {
    /// The paper's cosine kernel, support 4h.
    Cosine4,
    /// Peskin's 4-point kernel, support 4h (the default: see the module docs).
    #[default]
    Peskin4,
    /// The 3-point kernel of Roma, Peskin & Berger, support 3h.
    Roma3,
}

impl Kernel {
    /// All kernels.
    pub const ALL: [Kernel; 3] = [Kernel::Cosine4, Kernel::Peskin4, Kernel::Roma3];

    /// Name used in case files.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Cosine4 => "cosine4",
            Kernel::Peskin4 => "peskin4",
            Kernel::Roma3 => "roma3",
        }
    }

    /// The kernel of a case-file name.
    pub fn from_name(name: &str) -> Option<Kernel> {
        Kernel::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Half-width of the support in grid spacings (φ(r) = 0 for |r| ≥ this).
    pub fn half_width(self) -> Real {
        match self {
            Kernel::Cosine4 | Kernel::Peskin4 => 2.0,
            Kernel::Roma3 => 1.5,
        }
    }

    /// Number of grid points that can carry a non-zero weight along one axis.
    pub fn points(self) -> usize {
        match self {
            Kernel::Cosine4 | Kernel::Peskin4 => 4,
            Kernel::Roma3 => 3,
        }
    }

    /// φ(r), `r` in grid spacings.
    #[inline]
    pub fn phi(self, r: Real) -> Real {
        let a = r.abs();
        match self {
            Kernel::Cosine4 => {
                if a < 2.0 {
                    0.25 * (1.0 + (std::f64::consts::FRAC_PI_2 * a).cos())
                } else {
                    0.0
                }
            }
            Kernel::Peskin4 => {
                if a <= 1.0 {
                    (3.0 - 2.0 * a + (1.0 + 4.0 * a - 4.0 * a * a).max(0.0).sqrt()) / 8.0
                } else if a < 2.0 {
                    (5.0 - 2.0 * a - (-7.0 + 12.0 * a - 4.0 * a * a).max(0.0).sqrt()) / 8.0
                } else {
                    0.0
                }
            }
            Kernel::Roma3 => {
                if a <= 0.5 {
                    (1.0 + (1.0 - 3.0 * a * a).max(0.0).sqrt()) / 3.0
                } else if a < 1.5 {
                    let b = 1.0 - a;
                    (5.0 - 3.0 * a - (1.0 - 3.0 * b * b).max(0.0).sqrt()) / 6.0
                } else {
                    0.0
                }
            }
        }
    }

    /// The first grid index with a possibly non-zero weight, and the weights of the
    /// [`Kernel::points`] consecutive indices from it, for a point at `s` grid spacings from
    /// index 0 (`s` = (x − x₀)/h, `x₀` the coordinate of index 0 of the location).
    ///
    /// Overwrites `w[..points]`; `w[points..]` is set to 0.
    #[inline]
    pub fn weights(self, s: Real, w: &mut [Real; 4]) -> i64 {
        let p = self.points();
        // Lowest index j with |s − j| < half width.
        let first = (s - self.half_width()).floor() as i64 + 1;
        if self == Kernel::Cosine4 {
            // Four samples a quarter period apart: one sin/cos pair gives all weights,
            // cos(θ − π/2) = sin θ, cos(θ − π) = −cos θ, cos(θ − 3π/2) = −sin θ.
            let (sn, cs) = (std::f64::consts::FRAC_PI_2 * (s - first as Real)).sin_cos();
            *w = [
                0.25 * (1.0 + cs),
                0.25 * (1.0 + sn),
                0.25 * (1.0 - cs),
                0.25 * (1.0 - sn),
            ];
            return first;
        }
        if self == Kernel::Peskin4 {
            // One square root gives all four weights (see `peskin_weights`).
            *w = peskin_weights(s - first as Real - 1.0);
            return first;
        }
        for (m, wm) in w.iter_mut().enumerate() {
            *wm = if m < p {
                self.phi(s - (first + m as i64) as Real)
            } else {
                0.0
            };
        }
        first
    }
}

/// The first indices of a 4-point kernel's window at `s` grid spacings, face-aligned (at `s`)
/// and centre-aligned (at `s − ½`), as [`Kernel::weights`] computes them.
#[inline(always)]
fn four_point_windows(s: Real) -> (i64, i64) {
    (
        (s - 2.0).floor() as i64 + 1,
        (s - 0.5 - 2.0).floor() as i64 + 1,
    )
}

/// The cosine kernel at `s` grid spacings: the first index of the face-aligned window, whether
/// the centre-aligned window (at `s − ½`) starts one index lower, and `sin θ`, `cos θ` of the
/// face-aligned phase `θ = π/2 (s − first)`. With [`cosine_weights`], one sine/cosine pair
/// gives the weights of both alignments: the centre-aligned phase is `θ ∓ π/4` (`−` when both
/// windows start at the same index, `+` when the centre window starts one lower), and
/// `sin(θ ∓ π/4) = (sin θ ∓ cos θ)/√2`, `cos(θ ∓ π/4) = (cos θ ± sin θ)/√2`; the weights agree
/// with two calls of [`Kernel::weights`] to rounding.
#[inline]
pub(crate) fn cosine_phase(s: Real) -> (i64, bool, Real, Real) {
    let (first, first_c) = four_point_windows(s);
    let (sn, cs) = (std::f64::consts::FRAC_PI_2 * (s - first as Real)).sin_cos();
    (first, first_c != first, sn, cs)
}

/// The cosine kernel's face- and centre-aligned weights from the phase of [`cosine_phase`]:
/// `φ = (1 + cos(θ − jπ/2))/4` at the four points, the centre-aligned phase `θ + π/4` when
/// its window starts lower (`down`), else `θ − π/4`.
#[inline(always)]
pub(crate) fn cosine_weights(sn: Real, cs: Real, down: bool) -> [[Real; 4]; 2] {
    let r = std::f64::consts::FRAC_1_SQRT_2;
    let (snc, csc) = if down {
        ((sn + cs) * r, (cs - sn) * r)
    } else {
        ((sn - cs) * r, (cs + sn) * r)
    };
    [
        [
            0.25 * (1.0 + cs),
            0.25 * (1.0 + sn),
            0.25 * (1.0 - cs),
            0.25 * (1.0 - sn),
        ],
        [
            0.25 * (1.0 + csc),
            0.25 * (1.0 + snc),
            0.25 * (1.0 - csc),
            0.25 * (1.0 - snc),
        ],
    ]
}

/// Peskin's 4-point kernel at `s` grid spacings: the first index of the face-aligned window,
/// whether the centre-aligned window (at `s − ½`) starts one index lower, and the offsets
/// `x = s − first − 1 ∈ [0, 1)` of the face- and centre-aligned windows (the compact form
/// of a stencil; [`peskin_weights`] expands each).
#[inline]
pub(crate) fn peskin_phase(s: Real) -> (i64, bool, Real, Real) {
    let (first, first_c) = four_point_windows(s);
    (
        first,
        first_c != first,
        s - first as Real - 1.0,
        s - 0.5 - first_c as Real - 1.0,
    )
}

/// Peskin's 4-point weights at the points `first … first + 3` for the offset
/// `x = s − first − 1 ∈ [0, 1)`: the points sit at `r = 1 + x, x, x − 1, x − 2`, and both
/// branches of φ share `q = √(1 + 4x − 4x²)`:
///
/// ```text
/// φ(1 + x) = (3 − 2x − q)/8,  φ(x) = (3 − 2x + q)/8,  φ(1 − x) = (1 + 2x + q)/8,  φ(2 − x) = (1 + 2x − q)/8
/// ```
///
/// (they sum to one, and their first moment vanishes, for every `x`).
#[inline(always)]
pub(crate) fn peskin_weights(x: Real) -> [Real; 4] {
    let q = (1.0 + 4.0 * x * (1.0 - x)).sqrt();
    let a = 3.0 - 2.0 * x;
    let b = 1.0 + 2.0 * x;
    [
        0.125 * (a - q),
        0.125 * (a + q),
        0.125 * (b + q),
        0.125 * (b - q),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_cover_the_support() {
        for k in Kernel::ALL {
            for t in 0..200 {
                let s = 3.0 + t as Real / 200.0;
                let mut w = [0.0; 4];
                let first = k.weights(s, &mut w);
                // Every index outside the window has zero weight.
                for j in (first - 3)..first {
                    assert_eq!(k.phi(s - j as Real), 0.0, "{k:?} s={s} j={j}");
                }
                for j in (first + k.points() as i64)..(first + 6) {
                    assert_eq!(k.phi(s - j as Real), 0.0, "{k:?} s={s} j={j}");
                }
                for (m, wm) in w.iter().enumerate().take(k.points()) {
                    let direct = k.phi(s - (first + m as i64) as Real);
                    assert!((wm - direct).abs() < 1e-15, "{k:?} s={s} m={m}");
                }
                let sum: Real = w.iter().sum();
                assert!((sum - 1.0).abs() < 1e-14, "{k:?} s={s} sum={sum}");
            }
        }
    }

    #[test]
    fn cosine_phase_and_weights_equal_two_single_evaluations() {
        let k = Kernel::Cosine4;
        for t in 0..=400 {
            // Offsets across several cells, both halves of a cell, and the exact integer
            // and half-integer points where the windows change.
            let s = -3.0 + t as Real / 40.0;
            let (first, down, sn, cs) = cosine_phase(s);
            let pair = cosine_weights(sn, cs, down);
            for (align, (shift, start)) in [(0.0, first), (0.5, first - i64::from(down))]
                .into_iter()
                .enumerate()
            {
                let mut w = [0.0; 4];
                let f = k.weights(s - shift, &mut w);
                assert_eq!(start, f, "s={s} alignment {align}");
                for m in 0..4 {
                    assert!(
                        (pair[align][m] - w[m]).abs() <= 1e-15,
                        "s={s} alignment {align} point {m}: {} vs {}",
                        pair[align][m],
                        w[m]
                    );
                }
            }
        }
    }
    #[test]
    fn peskin_phase_and_weights_equal_the_kernel_at_both_alignments() {
        let k = Kernel::Peskin4;
        for t in 0..=400 {
            let s = -3.0 + t as Real / 40.0;
            let (first, down, xf, xc) = peskin_phase(s);
            for (align, (shift, start, x)) in [(0.0, first, xf), (0.5, first - i64::from(down), xc)]
                .into_iter()
                .enumerate()
            {
                assert!((0.0..1.0).contains(&x), "s={s} alignment {align}: x={x}");
                let w = peskin_weights(x);
                for (m, wm) in w.iter().enumerate() {
                    let direct = k.phi(s - shift - (start + m as i64) as Real);
                    assert!(
                        (wm - direct).abs() <= 1e-15,
                        "s={s} alignment {align} point {m}: {wm} vs {direct}"
                    );
                }
                let moment: Real = (0..4)
                    .map(|m| (s - shift - (start + m as i64) as Real) * w[m])
                    .sum();
                assert!(moment.abs() < 1e-14, "s={s} first moment {moment}");
            }
        }
    }
}
