//! Helpers shared by the membrane tests: a deterministic random generator, perturbations,
//! single-term models, finite-difference gradients, the exact curvatures of the 1,2,3
//! ellipsoid and a Gaussian average of nodal force densities.
#![allow(dead_code)]

use cellflow_core::membrane::params::Terms;
use cellflow_core::membrane::{MembraneModel, MembraneParameters, TriMesh};
use cellflow_core::{Real, Vec3};

/// xorshift64* in [0, 1).
pub struct Rng(pub u64);

impl Rng {
    pub fn uniform(&mut self) -> Real {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as Real / (1u64 << 53) as Real
    }
    pub fn vec3(&mut self) -> Vec3 {
        Vec3::new(
            self.uniform() - 0.5,
            self.uniform() - 0.5,
            self.uniform() - 0.5,
        ) * 2.0
    }
}

/// Positions perturbed by up to `amplitude` in each coordinate.
pub fn perturbed(x: &[Vec3], amplitude: Real, seed: u64) -> Vec<Vec3> {
    let mut rng = Rng(seed);
    x.iter().map(|&p| p + amplitude * rng.vec3()).collect()
}

/// Parameters with only the given terms on; moduli of order one in their natural scale.
pub fn single_term(terms: Terms, spontaneous_curvature: Real) -> MembraneParameters {
    MembraneParameters {
        terms,
        spontaneous_curvature,
        local_area_modulus: 50.0,
        global_area_modulus: 200.0,
        volume_modulus: 300.0,
        ..MembraneParameters::default()
    }
}

pub const ONLY_SPRINGS: Terms = Terms {
    springs: true,
    area: false,
    volume: false,
    bending: false,
};
pub const ONLY_AREA: Terms = Terms {
    springs: false,
    area: true,
    volume: false,
    bending: false,
};
pub const ONLY_VOLUME: Terms = Terms {
    springs: false,
    area: false,
    volume: true,
    bending: false,
};
pub const ONLY_BENDING: Terms = Terms {
    springs: false,
    area: false,
    volume: false,
    bending: true,
};
pub const ALL: Terms = Terms {
    springs: true,
    area: true,
    volume: true,
    bending: true,
};

pub fn forces(model: &MembraneModel, x: &[Vec3]) -> Vec<Vec3> {
    let mut f = vec![Vec3::ZERO; x.len()];
    model.add_forces(x, &mut f);
    f
}

/// Central finite-difference negative gradient of the model energy, step `h`.
pub fn fd_forces(model: &MembraneModel, x: &[Vec3], h: Real) -> Vec<Vec3> {
    let mut y = x.to_vec();
    let mut out = vec![Vec3::ZERO; x.len()];
    for i in 0..x.len() {
        for k in 0..3 {
            let orig = y[i][k];
            y[i][k] = orig + h;
            let ep = model.energy(&y);
            y[i][k] = orig - h;
            let em = model.energy(&y);
            y[i][k] = orig;
            out[i][k] = -(ep - em) / (2.0 * h);
        }
    }
    out
}

/// max |a − b| / max |b|.
pub fn max_rel_diff(a: &[Vec3], b: &[Vec3]) -> Real {
    let scale = b.iter().map(|v| v.length()).fold(0.0, Real::max);
    let diff = a
        .iter()
        .zip(b)
        .map(|(p, q)| (*p - *q).length())
        .fold(0.0, Real::max);
    diff / scale
}

pub fn mesh_with(mesh: &TriMesh, x: Vec<Vec3>) -> TriMesh {
    mesh.with_positions(x).expect("valid positions")
}

/// Gaussian-kernel average of the nodal force density: `Σ wᵢ Fᵢ / Σ wᵢ Aᵢ`,
/// `wᵢ = exp(−|xᵢ − q|²/(2σ²))`. It converges to the continuum density at `q` (bias O(σ²))
/// whenever the discrete forces are consistent in the weak sense.
pub fn smoothed_density(x: &[Vec3], f: &[Vec3], area: &[Real], q: Vec3, sigma: Real) -> Vec3 {
    let (mut s, mut w) = (Vec3::ZERO, 0.0);
    for i in 0..x.len() {
        let d2 = (x[i] - q).length_squared();
        if d2 < 25.0 * sigma * sigma {
            let k = (-d2 / (2.0 * sigma * sigma)).exp();
            s += k * f[i];
            w += k * area[i];
        }
    }
    s / w
}

/// Exact H, K and Δ_Σ H on the ellipsoid a, b, c = 1, 2, 3 at the surface point `p`
/// (formulas.md §6; Δ_Σ H by nested central differences of the Laplace–Beltrami operator in
/// the (u, v) parametrisation, step 1e-3, accurate to ~1e-6).
pub fn ellipsoid_curvatures(p: Vec3) -> (Real, Real, Real) {
    let (a, b, c): (Real, Real, Real) = (1.0, 2.0, 3.0);
    let u = (p.y / b).atan2(p.x / a);
    let v = (p.z / c).clamp(-1.0, 1.0).acos();
    let denom = |u: Real, v: Real| {
        a * a * b * b * v.cos().powi(2)
            + c * c * (b * b * u.cos().powi(2) + a * a * u.sin().powi(2)) * v.sin().powi(2)
    };
    let h = |u: Real, v: Real| {
        a * b
            * c
            * (3.0 * (a * a + b * b)
                + 2.0 * c * c
                + (a * a + b * b - 2.0 * c * c) * (2.0 * v).cos()
                - 2.0 * (a * a - b * b) * (2.0 * u).cos() * v.sin().powi(2))
            / (8.0 * denom(u, v).powf(1.5))
    };
    let k = a * a * b * b * c * c / denom(u, v).powi(2);
    let metric = |u: Real, v: Real| {
        let ru = Vec3::new(-a * u.sin() * v.sin(), b * u.cos() * v.sin(), 0.0);
        let rv = Vec3::new(a * u.cos() * v.cos(), b * u.sin() * v.cos(), -c * v.sin());
        (ru.dot(ru), ru.dot(rv), rv.dot(rv))
    };
    let d = 1e-3;
    // Flux components √g g^{ij} ∂_j H at a point.
    let flux = |u: Real, v: Real| {
        let (e, f, g) = metric(u, v);
        let det = e * g - f * f;
        let sq = det.sqrt();
        let hu = (h(u + d, v) - h(u - d, v)) / (2.0 * d);
        let hv = (h(u, v + d) - h(u, v - d)) / (2.0 * d);
        (sq * (g * hu - f * hv) / det, sq * (-f * hu + e * hv) / det)
    };
    let (e, f, g) = metric(u, v);
    let sq = (e * g - f * f).sqrt();
    let div = (flux(u + d, v).0 - flux(u - d, v).0) / (2.0 * d)
        + (flux(u, v + d).1 - flux(u, v - d).1) / (2.0 * d);
    (h(u, v), k, div / sq)
}
