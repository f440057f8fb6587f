//! Helpers shared by the membrane tests: a deterministic random generator, perturbations,
//! single-term models and finite-difference gradients.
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
