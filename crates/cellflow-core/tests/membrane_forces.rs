//! Every membrane energy term: nodal forces are the exact negative gradient of its energy
//! (against central finite differences), sum to zero net force and torque, are invariant
//! under translation, rotation and vertex relabelling, and vanish in the reference state.

mod membrane_common;

use cellflow_core::membrane::generate::{self, EvansFung};
use cellflow_core::membrane::params::Terms;
use cellflow_core::membrane::{MembraneModel, MembraneParameters, ReferenceState, TriMesh};
use cellflow_core::{Real, Vec3};
use membrane_common::*;

fn rbc(n: usize) -> TriMesh {
    generate::evans_fung_rbc(n, EvansFung::default()).expect("rbc")
}

/// (name, terms, H0)
fn cases() -> Vec<(&'static str, Terms, Real)> {
    vec![
        ("springs", ONLY_SPRINGS, 0.0),
        ("area", ONLY_AREA, 0.0),
        ("volume", ONLY_VOLUME, 0.0),
        ("bending H0=0", ONLY_BENDING, 0.0),
        ("bending H0=0.7", ONLY_BENDING, 0.7),
        ("all", ALL, 0.0),
    ]
}

#[test]
fn forces_are_negative_fd_gradient_of_energy_for_every_term() {
    let mesh = rbc(150);
    let l0 = ReferenceState::from_mesh(&mesh).mean_rest_length();
    for seed in [1u64, 7] {
        let x = perturbed(mesh.vertices(), 0.08 * l0, seed);
        for (name, terms, h0) in cases() {
            let model = MembraneModel::from_mesh(&mesh, &single_term(terms, h0)).unwrap();
            let f = forces(&model, &x);
            let fd = fd_forces(&model, &x, 1e-6 * l0);
            let err = max_rel_diff(&f, &fd);
            eprintln!("{name} seed {seed}: max rel error {err:.3e}");
            assert!(err <= 1e-6, "{name}: forces differ from −∇E by {err:e}");
        }
    }
}

#[test]
fn net_force_and_torque_vanish() {
    let mesh = rbc(300);
    let l0 = ReferenceState::from_mesh(&mesh).mean_rest_length();
    let x = perturbed(mesh.vertices(), 0.1 * l0, 3);
    for (name, terms, h0) in cases() {
        let model = MembraneModel::from_mesh(&mesh, &single_term(terms, h0)).unwrap();
        let f = forces(&model, &x);
        let scale: Real = f.iter().map(|v| v.length()).sum();
        let net: Vec3 = f.iter().copied().sum();
        let torque: Vec3 = x.iter().zip(&f).map(|(p, q)| p.cross(*q)).sum();
        let radius = 3.91;
        eprintln!(
            "{name}: |ΣF|/Σ|F| = {:.2e}, |Σx×F|/(RΣ|F|) = {:.2e}",
            net.length() / scale,
            torque.length() / (radius * scale)
        );
        assert!(net.length() <= 1e-12 * scale, "{name}: net force {net}");
        assert!(
            torque.length() <= 1e-12 * radius * scale,
            "{name}: net torque {torque}"
        );
    }
}

#[test]
fn forces_are_invariant_under_translation_and_rotation() {
    let mesh = rbc(300);
    let l0 = ReferenceState::from_mesh(&mesh).mean_rest_length();
    let x = perturbed(mesh.vertices(), 0.1 * l0, 5);
    let rot = glam::DQuat::from_axis_angle(Vec3::new(1.0, 2.0, -0.5).normalize(), 0.83);
    let shift = Vec3::new(10.0, -3.0, 7.5);
    for (name, terms, h0) in cases() {
        let model = MembraneModel::from_mesh(&mesh, &single_term(terms, h0)).unwrap();
        let f = forces(&model, &x);
        let xt: Vec<Vec3> = x.iter().map(|p| *p + shift).collect();
        let ft = forces(&model, &xt);
        let xr: Vec<Vec3> = x.iter().map(|p| rot * *p + shift).collect();
        let fr = forces(&model, &xr);
        let fr_back: Vec<Vec3> = fr.iter().map(|v| rot.inverse() * *v).collect();
        let (et, er) = (max_rel_diff(&ft, &f), max_rel_diff(&fr_back, &f));
        let (e0, e1) = (model.energy(&x), model.energy(&xr));
        eprintln!("{name}: translation {et:.2e}, rotation {er:.2e}, energy {e0:.6e} vs {e1:.6e}");
        assert!(
            et <= 1e-9 && er <= 1e-9,
            "{name}: not invariant ({et:e}, {er:e})"
        );
        assert!(
            (e0 - e1).abs() <= 1e-10 * e0.abs().max(1e-300),
            "{name}: energy changed"
        );
    }
}

#[test]
fn forces_are_invariant_under_vertex_relabelling() {
    let mesh = rbc(200);
    let l0 = ReferenceState::from_mesh(&mesh).mean_rest_length();
    let n = mesh.vertex_count();
    // A random permutation (Fisher–Yates) and rotated triangle vertex order.
    let mut rng = Rng(11);
    let mut perm: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = (rng.uniform() * (i + 1) as Real) as usize;
        perm.swap(i, j.min(i));
    }
    let mut verts = vec![Vec3::ZERO; n];
    for (old, &new) in perm.iter().enumerate() {
        verts[new] = mesh.vertices()[old];
    }
    let mut tris: Vec<[u32; 3]> = mesh
        .triangles()
        .iter()
        .enumerate()
        .map(|(t, &[a, b, c])| {
            let [a, b, c] = [a, b, c].map(|i| perm[i as usize] as u32);
            match t % 3 {
                0 => [a, b, c],
                1 => [b, c, a],
                _ => [c, a, b],
            }
        })
        .collect();
    tris.reverse();
    let relabelled = TriMesh::new(verts, tris).unwrap();
    let x = perturbed(mesh.vertices(), 0.1 * l0, 9);
    let mut xp = vec![Vec3::ZERO; n];
    for (old, &new) in perm.iter().enumerate() {
        xp[new] = x[old];
    }
    for (name, terms, h0) in cases() {
        let p = single_term(terms, h0);
        let f = forces(&MembraneModel::from_mesh(&mesh, &p).unwrap(), &x);
        let fp = forces(&MembraneModel::from_mesh(&relabelled, &p).unwrap(), &xp);
        let back: Vec<Vec3> = perm.iter().map(|&new| fp[new]).collect();
        let err = max_rel_diff(&back, &f);
        eprintln!("{name}: relabelling difference {err:.2e}");
        assert!(
            err <= 1e-10,
            "{name}: relabelling changed the forces by {err:e}"
        );
    }
}

#[test]
fn reference_state_is_force_free() {
    let mesh = rbc(500);
    let terms = Terms {
        springs: true,
        area: true,
        volume: true,
        bending: false,
    };
    let model = MembraneModel::from_mesh(&mesh, &single_term(terms, 0.0)).unwrap();
    let f = forces(&model, mesh.vertices());
    let fmax = f.iter().map(|v| v.length()).fold(0.0, Real::max);
    // Scale: the force a 1 % strain of one spring would produce.
    let sp = model.spring_parameters();
    let scale = sp.shear_modulus() * sp.rest_length * 0.01;
    eprintln!("reference state: max |F| = {fmax:.3e} pN (1 % strain force {scale:.3e} pN)");
    assert!(
        fmax <= 1e-9 * scale,
        "reference state not force free: {fmax:e}"
    );
    assert!(model.energy(mesh.vertices()).abs() <= 1e-9 * scale * sp.rest_length);
}

#[test]
fn fused_forces_and_energy_equal_the_separate_evaluations() {
    let mesh = rbc(300);
    let l0 = ReferenceState::from_mesh(&mesh).mean_rest_length();
    let x = perturbed(mesh.vertices(), 0.1 * l0, 13);
    for (name, terms, h0) in cases() {
        let model = MembraneModel::from_mesh(&mesh, &single_term(terms, h0)).unwrap();
        let f = forces(&model, &x);
        let mut g = vec![Vec3::ZERO; x.len()];
        let e = model.add_forces_and_energy(&x, &mut g);
        let e_ref = model.energy(&x);
        assert!(
            (e - e_ref).abs() <= 1e-12 * e_ref.abs().max(1e-300),
            "{name}: {e} vs {e_ref}"
        );
        assert!(max_rel_diff(&g, &f) <= 1e-13, "{name}");
    }
}

/// Shape-memory bending (`reference_curvature = true`): each vertex bends about its own
/// reference curvature. The forces are still the exact negative gradient of the energy, sum
/// to zero force and torque, and vanish in the reference shape — where the plain Helfrich
/// bending of the same oblate spheroid does not.
#[test]
fn shape_memory_bending_is_an_exact_gradient_and_free_in_the_reference_shape() {
    let mesh = generate::oblate_spheroid(300, 1.0, 0.47).expect("platelet");
    let l0 = ReferenceState::from_mesh(&mesh).mean_rest_length();
    for h0 in [0.0, 0.7] {
        let params = MembraneParameters {
            reference_curvature: true,
            ..single_term(ONLY_BENDING, h0)
        };
        let model = MembraneModel::from_mesh(&mesh, &params).unwrap();
        let plain = MembraneModel::from_mesh(&mesh, &single_term(ONLY_BENDING, 0.0)).unwrap();
        for seed in [2u64, 9] {
            let x = perturbed(mesh.vertices(), 0.08 * l0, seed);
            let f = forces(&model, &x);
            let fd = fd_forces(&model, &x, 1e-6 * l0);
            let err = max_rel_diff(&f, &fd);
            eprintln!("shape memory H0 = {h0}, seed {seed}: max rel error {err:.3e}");
            assert!(err <= 1e-6, "forces differ from −∇E by {err:e}");
            let scale: Real = f.iter().map(|v| v.length()).sum();
            let net: Vec3 = f.iter().copied().sum();
            let torque: Vec3 = x.iter().zip(&f).map(|(p, q)| p.cross(*q)).sum();
            assert!(net.length() <= 1e-12 * scale && torque.length() <= 1e-12 * scale);
        }
        let f_ref = forces(&model, mesh.vertices());
        let f_plain = forces(&plain, mesh.vertices());
        let max = |f: &[Vec3]| f.iter().map(|v| v.length()).fold(0.0, Real::max);
        eprintln!(
            "reference shape: max |F| = {:.3e} (shape memory, H0 = {h0}) vs {:.3e} (plain Helfrich)",
            max(&f_ref),
            max(&f_plain)
        );
        if h0 == 0.0 {
            assert!(max(&f_ref) <= 1e-12 * max(&f_plain), "not stress free");
            assert!(model.energy(mesh.vertices()).abs() <= 1e-20);
        } else {
            assert!(max(&f_ref) > 1e-3 * max(&f_plain), "H0 must still act");
        }
    }
}
