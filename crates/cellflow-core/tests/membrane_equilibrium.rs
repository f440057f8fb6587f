//! The L-BFGS minimiser of `E − Σ Fᵉˣᵗ·x` reaches the same equilibrium as the paper's damped
//! dynamics `m dv/dt = F + Fᵉˣᵗ − γv` (one small stretching case).

use cellflow_core::membrane::equilibrium::{
    damped_dynamics, minimise, DampedDynamicsOptions, MinimiserOptions,
};
use cellflow_core::membrane::generate::{self, EvansFung};
use cellflow_core::membrane::{MembraneModel, MembraneParameters, TriMesh};
use cellflow_core::{Real, Vec3};

/// The tweezers load: `∓force/k` along x on the `k` vertices with the smallest / largest x.
fn stretching_load(mesh: &TriMesh, k: usize, force: Real) -> Vec<Vec3> {
    let n = mesh.vertex_count();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| mesh.vertices()[a].x.total_cmp(&mesh.vertices()[b].x));
    let mut load = vec![Vec3::ZERO; n];
    for &i in &order[..k] {
        load[i].x = -force / k as Real;
    }
    for &i in &order[n - k..] {
        load[i].x = force / k as Real;
    }
    load
}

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
    let load = stretching_load(&mesh, 5, 60.0);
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

/// The frozen-force fixed point with an energy-derived "explicit" force: half of the
/// Jülicher bending is implicit (in the model), the other half is fed in from outside as
/// `G`; the fixed point must reach the minimiser's equilibrium of the model with the whole
/// bending term, with the relaxed Picard update and with Anderson acceleration. The
/// rigid-motion projection removes nothing from a consistent force.
#[test]
fn explicit_force_fixed_point_equals_the_minimiser_with_the_same_force_as_energy() {
    use cellflow_core::membrane::energy::{BendingModel, JulicherBending};
    use cellflow_core::membrane::equilibrium::{
        minimise_with_explicit_force, ExplicitForceOptions,
    };
    let n = 500;
    let mesh = generate::evans_fung_rbc(n, EvansFung::default()).unwrap();
    // Bending made strong (k_c = 0.5 pN·µm, 6× a red cell's) so that the fixed point has
    // something to iterate on.
    let kc = 0.5;
    let params = |kc: Real| MembraneParameters {
        shear_modulus: 6.3,
        bending_modulus: kc,
        local_area_modulus: 3.0,
        global_area_modulus: 50.0,
        volume_modulus: 50.0,
        ..MembraneParameters::default()
    };
    let full = MembraneModel::from_mesh(&mesh, &params(kc)).unwrap();
    let half = MembraneModel::from_mesh(&mesh, &params(0.5 * kc)).unwrap();
    let other_half = JulicherBending::new(&mesh, 0.5 * kc, 0.0);
    let load = stretching_load(&mesh, 25, 100.0);
    let mut xm = mesh.vertices().to_vec();
    let rm = minimise(
        &full,
        &load,
        &mut xm,
        &MinimiserOptions {
            force_tolerance: 1e-8,
            ..Default::default()
        },
    )
    .unwrap();
    // The relaxed Picard update, and the same with Anderson acceleration (measured: 52 and
    // 29 outer iterations).
    let mut outers = vec![];
    for anderson in [0, 4] {
        let mut xp = mesh.vertices().to_vec();
        let rp = minimise_with_explicit_force(
            &half,
            |x: &[Vec3], g: &mut [Vec3]| -> Result<(), std::fmt::Error> {
                g.iter_mut().for_each(|v| *v = Vec3::ZERO);
                BendingModel::add_forces(&other_half, x, g);
                Ok(())
            },
            &load,
            &mut xp,
            &ExplicitForceOptions {
                inner: MinimiserOptions {
                    force_tolerance: 1e-9,
                    ..Default::default()
                },
                force_tolerance: 1e-7,
                max_outer: 100,
                anderson,
                ..Default::default()
            },
        )
        .unwrap();
        eprintln!("minimiser: {rm:?}\nfixed point (Anderson depth {anderson}): {rp:?}");
        assert!(rm.converged && rp.converged, "{rp:?}");
        assert!(rp.outer >= 2, "the fixed point iterated: {rp:?}");
        assert!(
            rp.removed_force < 1e-9 && rp.removed_torque < 1e-9,
            "{rp:?}"
        );
        // Same loads, same start, both converged: compare modulo the rigid motions.
        let cm: Vec3 = xm.iter().copied().sum::<Vec3>() / n as Real;
        let cp: Vec3 = xp.iter().copied().sum::<Vec3>() / n as Real;
        let diff = xm
            .iter()
            .zip(&xp)
            .map(|(a, b)| {
                let (p, q) = (*a - cm, *b - cp);
                (p.x - q.x)
                    .abs()
                    .max(((p.y * p.y + p.z * p.z).sqrt() - (q.y * q.y + q.z * q.z).sqrt()).abs())
            })
            .fold(0.0, Real::max);
        eprintln!("max position difference (modulo rigid motions): {diff:.3e} µm");
        assert!(diff < 1e-6, "{diff}");
        outers.push(rp.outer);
    }
    assert!(
        outers[1] < outers[0],
        "Anderson did not accelerate: {outers:?}"
    );
}
