//! The membrane's surface viscosity (`membrane::viscosity`): the force is the exact negative
//! gradient of the Rayleigh function (central differences, exact for a quadratic), a rigid
//! motion dissipates nothing, the force carries no net force or torque, and the discrete
//! dissipation is the continuum one for a planar shear and a uniform dilation.

use cellflow_core::membrane::generate;
use cellflow_core::membrane::viscosity::{MembraneViscosity, TriangleFrames};
use cellflow_core::real::{Real, Vec3};

const ETA: MembraneViscosity = MembraneViscosity {
    shear: 0.7,
    dilatational: 0.3,
};

/// A deterministic pseudo-random velocity field.
fn velocities(n: usize, seed: u64) -> Vec<Vec3> {
    let mut s = seed;
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as Real / (1u64 << 53) as Real) - 0.5
    };
    (0..n).map(|_| Vec3::new(next(), next(), next())).collect()
}

/// An ellipsoid mesh (not a sphere: the triangles' normals differ from the radial ones).
fn ellipsoid() -> (Vec<[u32; 3]>, Vec<Vec3>) {
    let m = generate::sphere(162, 1.0).unwrap();
    let x = m
        .vertices()
        .iter()
        .map(|p| Vec3::new(1.5 * p.x, p.y, 0.6 * p.z))
        .collect();
    (m.triangles().to_vec(), x)
}

fn forces(tris: &[[u32; 3]], fr: &TriangleFrames, v: &[Vec3]) -> Vec<Vec3> {
    let mut f = vec![Vec3::ZERO; v.len()];
    ETA.add_forces(tris, fr, v, &mut f);
    f
}

#[test]
fn the_force_is_the_negative_gradient_of_the_rayleigh_function() {
    let (tris, x) = ellipsoid();
    let mut fr = TriangleFrames::default();
    fr.update(&tris, &x).unwrap();
    let v = velocities(x.len(), 7);
    let f = forces(&tris, &fr, &v);
    // vᵀKv = 2R = the dissipation, and −v·F = vᵀKv.
    let diss = ETA.dissipation(&tris, &fr, &v);
    let vf: Real = v.iter().zip(&f).map(|(a, b)| a.dot(*b)).sum();
    assert!(diss > 0.0);
    assert!((diss + vf).abs() < 1e-12 * diss, "{diss} vs {}", -vf);
    // F_k = −∂R/∂v_k, R = diss/2, by central differences (exact for a quadratic).
    let step = 1e-3;
    let mut worst: Real = 0.0;
    let scale = f.iter().map(|p| p.length()).fold(0.0, Real::max);
    for k in (0..x.len()).step_by(7) {
        for a in 0..3 {
            let mut vp = v.clone();
            let mut vm = v.clone();
            vp[k][a] += step;
            vm[k][a] -= step;
            let d = (ETA.dissipation(&tris, &fr, &vp) - ETA.dissipation(&tris, &fr, &vm))
                / (2.0 * step)
                / 2.0;
            worst = worst.max((d + f[k][a]).abs());
        }
    }
    assert!(
        worst < 1e-9 * scale,
        "gradient error {worst:.3e} of {scale:.3e}"
    );
}

#[test]
fn a_rigid_motion_dissipates_nothing_and_feels_no_force() {
    let (tris, x) = ellipsoid();
    let mut fr = TriangleFrames::default();
    fr.update(&tris, &x).unwrap();
    let (u, w) = (Vec3::new(0.3, -1.0, 2.0), Vec3::new(-0.7, 0.4, 1.3));
    let v: Vec<Vec3> = x.iter().map(|p| u + w.cross(*p)).collect();
    let f = forces(&tris, &fr, &v);
    let worst = f.iter().map(|p| p.length()).fold(0.0, Real::max);
    // The scale of a force of this velocity: η |v| (the shear of a unit velocity gradient).
    assert!(
        worst < 1e-13 * ETA.shear * 3.0,
        "rigid-motion force {worst:.3e}"
    );
    assert!(ETA.dissipation(&tris, &fr, &v).abs() < 1e-13);
}

#[test]
fn the_viscous_force_has_no_net_force_or_torque() {
    let (tris, x) = ellipsoid();
    let mut fr = TriangleFrames::default();
    fr.update(&tris, &x).unwrap();
    let v = velocities(x.len(), 11);
    let f = forces(&tris, &fr, &v);
    let scale: Real = f.iter().map(|p| p.length()).sum();
    let net: Vec3 = f.iter().copied().sum();
    let torque: Vec3 = x.iter().zip(&f).map(|(p, q)| p.cross(*q)).sum();
    assert!(net.length() < 1e-13 * scale, "net {net}");
    assert!(torque.length() < 1e-13 * scale, "torque {torque}");
}

/// A flat sheet of triangles in z = 0 (irregular: the diagonals alternate and the nodes are
/// shifted) under v = (γ̇ y, 0, 0): Φ = η_s γ̇² per area, exactly, with no dilatation.
#[test]
fn a_planar_shear_dissipates_the_shear_viscosity_times_the_rate_squared() {
    let n = 6;
    let mut x = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let jitter = if (i + j) % 2 == 0 { 0.13 } else { -0.07 };
            let (fi, fj) = (i as Real, j as Real);
            let inner = i > 0 && i < n && j > 0 && j < n;
            let d = if inner { jitter } else { 0.0 };
            x.push(Vec3::new(fi + d, fj - 0.5 * d, 0.0));
        }
    }
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let mut tris = Vec::new();
    for j in 0..n {
        for i in 0..n {
            if (i + j) % 2 == 0 {
                tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            } else {
                tris.push([id(i, j), id(i + 1, j), id(i, j + 1)]);
                tris.push([id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
    }
    let mut fr = TriangleFrames::default();
    fr.update(&tris, &x).unwrap();
    let area = fr.area();
    assert!((area - (n * n) as Real).abs() < 1e-12);
    let g = 1.7;
    let v: Vec<Vec3> = x.iter().map(|p| Vec3::new(g * p.y, 0.0, 0.0)).collect();
    let d = ETA.dissipation(&tris, &fr, &v);
    let exact = ETA.shear * g * g * area;
    assert!((d - exact).abs() < 1e-12 * exact, "{d} vs {exact}");
}

/// A closed sphere mesh under uniform dilation v = α (x − c): D = α P on every flat
/// triangle, so Φ = 4 η_d α² and the shear viscosity dissipates nothing.
#[test]
fn a_uniform_dilation_dissipates_the_dilatational_viscosity_only() {
    let m = generate::sphere(642, 1.3).unwrap();
    let x = m.vertices().to_vec();
    let tris = m.triangles().to_vec();
    let mut fr = TriangleFrames::default();
    fr.update(&tris, &x).unwrap();
    let alpha = 0.4;
    let c = Vec3::new(0.1, -0.2, 0.05);
    let v: Vec<Vec3> = x.iter().map(|p| alpha * (*p - c)).collect();
    let d = ETA.dissipation(&tris, &fr, &v);
    let exact = 4.0 * ETA.dilatational * alpha * alpha * fr.area();
    assert!((d - exact).abs() < 1e-12 * exact, "{d} vs {exact}");
    let shear_only = MembraneViscosity {
        shear: 1.0,
        dilatational: 0.0,
    };
    assert!(shear_only.dissipation(&tris, &fr, &v).abs() < 1e-13);
}

#[test]
fn a_degenerate_triangle_is_named() {
    let tris = vec![[0u32, 1, 2], [0, 2, 3]];
    let x = vec![
        Vec3::ZERO,
        Vec3::X,
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(2.0, 2.0, 0.0),
    ];
    let e = TriangleFrames::default().update(&tris, &x).unwrap_err();
    assert_eq!(e.triangle, 1);
    assert!(e.to_string().contains("triangle 1"), "{e}");
}
