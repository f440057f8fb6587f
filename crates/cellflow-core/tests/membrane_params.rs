//! Physical → spring parameter mapping (Fedosov relations) and the measured linear shear
//! modulus of the WLC–POW network; bad parameters give clear errors.
//!
//! The shear modulus is measured on a periodic triangular lattice of springs built with the
//! production [`WlcPowSprings`] term: an L×L periodic cell is represented by the (L+1)²
//! lattice points and exactly the 3L² edges it owns (no boundary edges, so every edge
//! direction appears L² times). A triangular lattice is a Bravais lattice, so every node is
//! a centre of inversion and a homogeneous (affine) deformation is the equilibrium — no
//! internal relaxation; `finite_patch_affine_shear_is_an_equilibrium` checks this on a
//! finite patch. The strain energy density of the affinely deformed network is then
//! `W = E/(L² · (√3/2) l₀²)`, and for pure shear `diag(1+ε, 1/(1+ε))` (any orientation)
//! `W = 2µε² + O(ε⁴)` after symmetrisation in ±ε; for simple shear `W = µγ²/2 + O(γ⁴)`.

use cellflow_core::membrane::energy::wlc_pow::WlcPowSprings;
use cellflow_core::membrane::energy::EnergyTerm;
use cellflow_core::membrane::generate;
use cellflow_core::membrane::params::Terms;
use cellflow_core::membrane::{
    MembraneModel, MembraneParameters, ParameterError, SpringParameters,
};
use cellflow_core::{Real, Vec3};

struct Lattice {
    points: Vec<Vec3>,
    edges: Vec<[u32; 2]>,
    cell_area: Real,
}

fn periodic_lattice(l: usize, l0: Real) -> Lattice {
    let idx = |i: usize, j: usize| (i * (l + 1) + j) as u32;
    let a1 = Vec3::new(l0, 0.0, 0.0);
    let a2 = Vec3::new(0.5 * l0, 0.5 * 3.0_f64.sqrt() * l0, 0.0);
    let mut points = vec![Vec3::ZERO; (l + 1) * (l + 1)];
    for i in 0..=l {
        for j in 0..=l {
            points[idx(i, j) as usize] = i as Real * a1 + j as Real * a2;
        }
    }
    let mut edges = vec![];
    for i in 0..l {
        for j in 0..l {
            edges.push([idx(i, j), idx(i + 1, j)]);
            edges.push([idx(i, j), idx(i, j + 1)]);
            edges.push([idx(i + 1, j), idx(i, j + 1)]);
        }
    }
    Lattice {
        points,
        edges,
        cell_area: (l * l) as Real * 0.5 * 3.0_f64.sqrt() * l0 * l0,
    }
}

fn deform(points: &[Vec3], f: [[Real; 2]; 2]) -> Vec<Vec3> {
    points
        .iter()
        .map(|p| {
            Vec3::new(
                f[0][0] * p.x + f[0][1] * p.y,
                f[1][0] * p.x + f[1][1] * p.y,
                0.0,
            )
        })
        .collect()
}

fn rotated(f: [[Real; 2]; 2], phi: Real) -> [[Real; 2]; 2] {
    let (c, s) = (phi.cos(), phi.sin());
    let r = [[c, -s], [s, c]];
    let rt = [[c, s], [-s, c]];
    let mul = |a: [[Real; 2]; 2], b: [[Real; 2]; 2]| {
        let mut m = [[0.0; 2]; 2];
        for i in 0..2 {
            for j in 0..2 {
                m[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j];
            }
        }
        m
    };
    mul(mul(r, f), rt)
}

/// Measured µ (pure shear at several orientations, and simple shear).
fn measured_shear_moduli(params: &SpringParameters) -> Vec<(String, Real)> {
    let l0 = params.rest_length;
    let lat = periodic_lattice(12, l0);
    let rest = vec![l0; lat.edges.len()];
    let springs = WlcPowSprings::new(&lat.edges, &rest, params).unwrap();
    let w = |f: [[Real; 2]; 2]| springs.energy(&deform(&lat.points, f)) / lat.cell_area;
    let mut out = vec![];
    let eps = 1e-3;
    for phi in [0.0, 0.3, 0.7, 1.1] {
        let fp = rotated([[1.0 + eps, 0.0], [0.0, 1.0 / (1.0 + eps)]], phi);
        let fm = rotated([[1.0 - eps, 0.0], [0.0, 1.0 / (1.0 - eps)]], phi);
        // Green strain of diag(1±ε, 1/(1±ε)): E11 = ±ε + ε²/2, E22 = ∓ε + 3ε²/2 + …; to the
        // accuracy needed (ε² ≈ 1e-6) W(ε)+W(−ε) = 4µε².
        out.push((
            format!("pure shear φ={phi}"),
            (w(fp) + w(fm)) / (4.0 * eps * eps),
        ));
    }
    let g = 1e-3;
    let ws = w([[1.0, g], [0.0, 1.0]]) + w([[1.0, -g], [0.0, 1.0]]);
    out.push(("simple shear".into(), ws / (g * g)));
    out
}

#[test]
fn paper_spring_parameters_give_6_31_un_per_m_by_formula_and_by_measurement() {
    let p = SpringParameters::from_lengths(296.0, 0.075, 3.17 * 0.075, 0.0075, 2.0).unwrap();
    let formula = p.shear_modulus();
    eprintln!("{p}");
    assert!(
        (formula - 6.31).abs() <= 0.02 * 6.31,
        "formula µ0 = {formula}"
    );
    assert!(
        (p.wlc_shear_modulus() - 0.655).abs() < 0.005,
        "WLC part {}",
        p.wlc_shear_modulus()
    );
    // k_p of the SPEC/JSON: 1.8358e-27 N m² = 1.8358e-3 pN µm².
    assert!((p.pow_coefficient / 1.8358463738584695e-3 - 1.0).abs() < 1e-6);
    for (name, mu) in measured_shear_moduli(&p) {
        eprintln!("paper springs, {name}: measured µ = {mu:.5} µN/m (formula {formula:.5})");
        assert!((mu - 6.31).abs() <= 0.02 * 6.31, "{name}: µ = {mu}");
        assert!(
            (mu - formula).abs() <= 1e-4 * formula,
            "{name}: µ = {mu} vs formula {formula}"
        );
    }
}

#[test]
fn fedosov_inversion_realises_the_requested_shear_modulus() {
    for (mu0, l0, x0) in [
        (6.3, 0.3, 1.0 / 2.2),
        (7.3, 0.56, 1.0 / 3.17),
        (4.5, 0.12, 0.6),
    ] {
        let p = SpringParameters::from_shear_modulus(296.0, mu0, l0, x0, 2.0).unwrap();
        assert!((p.shear_modulus() / mu0 - 1.0).abs() < 1e-12);
        // Zero force at l0.
        let springs = WlcPowSprings::new(&[[0, 1]], &[l0], &p).unwrap();
        assert!(springs.tension(0, l0).abs() < 1e-12 * p.thermal_energy / p.persistence_length);
        for (name, mu) in measured_shear_moduli(&p) {
            assert!(
                (mu / mu0 - 1.0).abs() < 1e-4,
                "{name}: measured {mu} vs {mu0}"
            );
        }
    }
}

#[test]
fn finite_patch_affine_shear_is_an_equilibrium() {
    let p = SpringParameters::from_shear_modulus(296.0, 6.3, 0.3, 1.0 / 2.2, 2.0).unwrap();
    let l = 10;
    let lat = periodic_lattice(l, p.rest_length);
    // Add the missing edges of the finite patch so interior nodes have all 6 neighbours.
    let idx = |i: usize, j: usize| (i * (l + 1) + j) as u32;
    let mut edges = lat.edges.clone();
    for k in 0..l {
        edges.push([idx(l, k), idx(l, k + 1)]);
        edges.push([idx(k, l), idx(k + 1, l)]);
    }
    let rest = vec![p.rest_length; edges.len()];
    let springs = WlcPowSprings::new(&edges, &rest, &p).unwrap();
    let x = deform(&lat.points, rotated([[1.02, 0.0], [0.0, 1.0 / 1.02]], 0.4));
    let mut f = vec![Vec3::ZERO; x.len()];
    springs.add_forces(&x, &mut f);
    let scale = f.iter().map(|v| v.length()).fold(0.0, Real::max);
    for i in 1..l {
        for j in 1..l {
            let v = f[idx(i, j) as usize].length();
            assert!(
                v <= 1e-12 * scale.max(1e-300),
                "interior node ({i},{j}) force {v}"
            );
        }
    }
}

#[test]
fn bad_parameters_are_rejected_with_clear_errors() {
    let e = SpringParameters::from_lengths(296.0, 0.2, 0.1, 0.0075, 2.0).unwrap_err();
    assert!(
        matches!(e, ParameterError::RestLengthNotBelowMaximum { .. }),
        "{e}"
    );
    assert!(
        e.to_string().contains("not below the maximum length"),
        "{e}"
    );
    let e = SpringParameters::from_lengths(296.0, 0.1, 0.1, 0.0075, 2.0).unwrap_err();
    assert!(matches!(
        e,
        ParameterError::RestLengthNotBelowMaximum { .. }
    ));
    assert!(SpringParameters::from_shear_modulus(296.0, 6.3, 0.3, 1.0, 2.0).is_err());
    assert!(SpringParameters::from_shear_modulus(296.0, 6.3, 0.3, 1.5, 2.0).is_err());
    assert!(SpringParameters::from_shear_modulus(296.0, -1.0, 0.3, 0.4, 2.0).is_err());
    assert!(SpringParameters::from_shear_modulus(Real::NAN, 6.3, 0.3, 0.4, 2.0).is_err());
    assert!(SpringParameters::from_shear_modulus(296.0, 6.3, 0.3, 0.4, 1.0).is_err());
    let mesh = generate::sphere(100, 1.0).unwrap();
    for bad in [
        MembraneParameters {
            x0: 1.0,
            ..Default::default()
        },
        MembraneParameters {
            x0: 2.0,
            ..Default::default()
        },
        MembraneParameters {
            shear_modulus: 0.0,
            ..Default::default()
        },
        MembraneParameters {
            bending_modulus: -1.0,
            ..Default::default()
        },
        MembraneParameters {
            volume_modulus: Real::NAN,
            ..Default::default()
        },
        MembraneParameters {
            temperature: -3.0,
            ..Default::default()
        },
    ] {
        let e = MembraneModel::from_mesh(&mesh, &bad).unwrap_err();
        eprintln!("rejected: {e}");
    }
    // A valid set builds and its summary prints the derived parameters.
    let m = MembraneModel::from_mesh(
        &mesh,
        &MembraneParameters {
            terms: Terms::default(),
            ..Default::default()
        },
    )
    .unwrap();
    let s = m.summary().to_string();
    assert!(
        s.contains("lmax") && s.contains("kp") && s.contains("mu0"),
        "{s}"
    );
}
