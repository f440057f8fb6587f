//! The L-BFGS minimiser of `E − Σ Fᵉˣᵗ·x` reaches the same equilibrium as the paper's damped
//! dynamics `m dv/dt = F + Fᵉˣᵗ − γv` (one small stretching case).

use cellflow_core::membrane::equilibrium::{
    damped_dynamics, minimise, DampedDynamicsOptions, MinimiserOptions,
};
use cellflow_core::membrane::generate::{self, EvansFung};
use cellflow_core::membrane::{MembraneModel, MembraneParameters};
use cellflow_core::{Real, Vec3};

#[test]
fn minimiser_and_damped_dynamics_reach_the_same_equilibrium() {
    let n = 100;
    let mesh = generate::evans_fung_rbc(n, EvansFung::default()).unwrap();
    let params = MembraneParameters {
        shear_modulus: 6.3,
        bending_modulus: 0.08,
        local_area_modulus: 3.0,
        global_area_modulus: 50.0,
        volume_modulus: 50.0,
        ..MembraneParameters::default()
    };
    let model = MembraneModel::from_mesh(&mesh, &params).unwrap();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| mesh.vertices()[a].x.total_cmp(&mesh.vertices()[b].x));
    let k = 5;
    let force = 60.0;
    let mut load = vec![Vec3::ZERO; n];
    for &i in &order[..k] {
        load[i].x = -force / k as Real;
    }
    for &i in &order[n - k..] {
        load[i].x = force / k as Real;
    }
    let mut xm = mesh.vertices().to_vec();
    let rm = minimise(
        &model,
        &load,
        &mut xm,
        &MinimiserOptions {
            force_tolerance: 1e-8,
            ..Default::default()
        },
    )
    .unwrap();
    let mut xd = mesh.vertices().to_vec();
    let rd = damped_dynamics(
        &model,
        &load,
        &mut xd,
        &DampedDynamicsOptions {
            mass: 1.0,
            damping: 3.0,
            time_step: 0.02,
            max_steps: 3_000_000,
            force_tolerance: 1e-8,
        },
    )
    .unwrap();
    eprintln!("minimiser: {rm:?}\ndynamics: {rd:?}");
    assert!(rm.converged && rd.converged);
    // Compare modulo the free rigid motions of the loaded cell: translation and rotation
    // about the load axis x. Per vertex, (x − x̄, distance from the axis through the centroid)
    // is invariant under both.
    let cm: Vec3 = xm.iter().copied().sum::<Vec3>() / n as Real;
    let cd: Vec3 = xd.iter().copied().sum::<Vec3>() / n as Real;
    let inv = |p: Vec3, c: Vec3| {
        let d = p - c;
        (d.x, (d.y * d.y + d.z * d.z).sqrt())
    };
    let diff = xm
        .iter()
        .zip(&xd)
        .map(|(a, b)| {
            let (p, q) = (inv(*a, cm), inv(*b, cd));
            (p.0 - q.0).abs().max((p.1 - q.1).abs())
        })
        .fold(0.0, Real::max);
    assert!((rm.potential - rd.potential).abs() <= 1e-12 * rm.potential.abs());
    let extent = |x: &[Vec3]| {
        let (lo, hi) = x.iter().fold((1e9, -1e9), |(a, b): (Real, Real), p| {
            (a.min(p.x), b.max(p.x))
        });
        hi - lo
    };
    eprintln!(
        "max position difference {diff:.3e} µm; axial {:.6} vs {:.6} µm; {} vs {} force evaluations",
        extent(&xm),
        extent(&xd),
        rm.evaluations,
        rd.evaluations
    );
    assert!(diff <= 1e-5, "equilibria differ by {diff} µm");
    assert!(extent(&xm) > 9.0, "the cell was not stretched");
    assert!(
        rm.evaluations * 10 < rd.evaluations,
        "the minimiser is not faster"
    );
}
