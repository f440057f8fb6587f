//! The membrane viscosity in the IB step (`coupling::membrane_viscosity`): no viscosity
//! leaves the step bit for bit; the lagged force converges to the exact viscous force of a
//! fixed velocity; the local mobility bounds the measured self-mobility of a regularised
//! point force for every kernel; the explicit force is unstable where the lagged implicit one
//! is not; a viscous membrane slows a capsule's relaxation; bad set-ups are refused.

mod coupling_common;

use cellflow_core::coupling::membrane_viscosity::{ViscousMembrane, ViscousWork};
use cellflow_core::coupling::{CouplingParams, CouplingScheme, Kernel, Stencils, Transfer};
use cellflow_core::field::MacVector;
use cellflow_core::fluid::bc::FluidBoundaries;
use cellflow_core::fluid::stepper::{FluidParams, FluidSolver, FluidState, ViscousScheme};
use cellflow_core::grid::{Grid, Topology};
use cellflow_core::membrane::generate;
use cellflow_core::membrane::viscosity::{MembraneViscosity, TriangleFrames};
use cellflow_core::real::{Real, Vec3};
use coupling_common::{capsule, capsule_in, deformation, periodic_box_with, Setup};

fn shear(eta: Real) -> MembraneViscosity {
    MembraneViscosity {
        shear: eta,
        dilatational: 0.0,
    }
}

/// The capsule of `coupling_common` (radius 1, started as an ellipsoid) relaxing with
/// surface shear viscosity `eta` (`mobility`: an override of the local mobility) for `steps`
/// steps of 0.01 on 24³ (h = 1/6), in the Stokes regime of the red-cell cases: Re = 0.01
/// (µ = 100; `ρ/Δt = 100` against `µ/h² = 3600`, so the step's response to a grid-scale
/// force is quasi-static), shear modulus 100 (relaxation time µa/k_s = 1).
fn relax(eta: Option<Real>, mobility: Option<Real>, steps: usize) -> (Setup, Result<Real, String>) {
    let fp = FluidParams {
        reynolds: 0.01,
        viscous: ViscousScheme::BackwardEuler,
        ..Default::default()
    };
    let mut s = capsule_in(CouplingParams::ib(), periodic_box_with(24, fp), 500, 100.0);
    if let Some(e) = eta {
        s.solver.set_membrane_viscosity(&[shear(e)]).unwrap();
        if let Some(m) = mobility {
            s.solver.set_viscous_mobility(0, m);
        }
    }
    for k in 0..steps {
        if let Err(e) = s.solver.step(&mut s.state, 0.01) {
            return (s, Err(format!("step {k}: {e}")));
        }
    }
    let d = deformation(&s);
    (s, Ok(d))
}

#[test]
fn no_membrane_viscosity_leaves_the_step_bit_for_bit() {
    let (a, _) = relax(None, None, 5);
    let (b, _) = relax(Some(0.0), None, 5);
    assert!(b.solver.membrane_viscosity().all(|v| v.is_none()));
    assert_eq!(a.state.fluid.u, b.state.fluid.u);
    assert_eq!(a.state.cells[0].x, b.state.cells[0].x);
    assert!(b.state.cells[0].viscous.is_empty());
}

/// With the velocity held fixed (no fluid answering), the lagged force `F_n = −K (I +
/// mK)⁻¹ (U − m F_{n−1})` converges to `−K U`, the exact viscous force, for any `m`.
#[test]
fn the_lagged_force_of_a_fixed_velocity_converges_to_the_exact_force() {
    let m = generate::sphere(162, 1.0).unwrap();
    let x: Vec<Vec3> = m
        .vertices()
        .iter()
        .map(|p| Vec3::new(1.3 * p.x, p.y, 0.8 * p.z))
        .collect();
    let tris = m.triangles().to_vec();
    let v: Vec<Vec3> = x
        .iter()
        .map(|p| Vec3::new(p.y * p.z, -p.x, 0.3 * p.x * p.y))
        .collect();
    let eta = shear(1.0);
    let mut fr = TriangleFrames::default();
    fr.update(&tris, &x).unwrap();
    let mut exact = vec![Vec3::ZERO; x.len()];
    eta.add_forces(&tris, &fr, &v, &mut exact);
    let kmax = eta.diagonal_bound(&tris, &fr, x.len());
    let scale = exact.iter().map(|p| p.length()).fold(0.0, Real::max);
    for mk in [0.3, 1.0, 3.0] {
        let vm = ViscousMembrane {
            viscosity: eta,
            mobility: mk / kmax,
        };
        let mut work = ViscousWork::default();
        let (mut f, mut prev) = (vec![Vec3::ZERO; x.len()], Vec::new());
        let mut err = Real::INFINITY;
        for _ in 0..400 {
            vm.force(&tris, &x, &v, &prev, &mut f, &mut work).unwrap();
            prev.clone_from(&f);
            err = f
                .iter()
                .zip(&exact)
                .map(|(a, b)| (*a - *b).length())
                .fold(0.0, Real::max);
        }
        eprintln!(
            "m K_max = {mk}: lag error {:.2e}, {} CG iterations",
            err / scale,
            work.iterations
        );
        assert!(
            err < 1e-8 * scale,
            "m K_max = {mk}: error {err:.3e} of {scale:.3e}"
        );
    }
}

/// The self-mobility of a kernel-regularised unit point force in Stokes flow (one implicit
/// step from rest with Δt ≫ L²/ν, periodic 32³, mean flow removed, Hasimoto's periodic
/// correction undone) is below the scheme's local mobility `1/(6π µ h)`: every kernel's
/// hydrodynamic radius exceeds `h`.
#[test]
fn the_local_mobility_bounds_the_self_mobility_of_every_kernel() {
    let n = 32;
    let len = 4.0;
    let grid = Grid::new([n; 3], [len; 3], [0.0; 3], [Topology::Periodic; 3]).unwrap();
    let h = len / n as Real;
    for kernel in Kernel::ALL {
        let transfer = Transfer::new(&grid, kernel);
        let mut worst: Real = 0.0;
        for p in [
            Vec3::new(2.0, 2.0, 2.0),
            Vec3::new(2.03, 1.91, 2.0625),
            Vec3::new(1.9375, 2.0625, 2.0),
        ] {
            let mut fluid = FluidSolver::new(
                grid.clone(),
                FluidBoundaries::no_slip(&grid),
                FluidParams {
                    reynolds: 1.0,
                    advection: cellflow_core::fluid::stepper::AdvectionScheme::Stokes,
                    viscous: ViscousScheme::BackwardEuler,
                    ..Default::default()
                },
            )
            .unwrap();
            let mut st = Stencils::new();
            transfer.locate(&[p], &mut st).unwrap();
            let mut f = MacVector::zeros(&grid);
            transfer.spread(&st, &[Vec3::X], &mut f);
            let mut state = FluidState::at_rest(&grid);
            fluid.prepare(&mut state);
            fluid.step(&mut state, Some(&f), 1e4).unwrap();
            let (mut sum, mut count) = (0.0, 0usize);
            state.u.x.for_each_interior(|_, _, _, v| {
                sum += v;
                count += 1;
            });
            let mut out = [Vec3::ZERO];
            transfer.interpolate(&st, &state.u, &mut out);
            let periodic = out[0].x - sum / count as Real;
            // Hasimoto (1959): µ_L = µ_∞ (1 − 2.837 R/L) with R = 1/(6π µ µ_∞), i.e.
            // µ_∞ = µ_L + 2.837/(6π µ L).
            let mu_inf = periodic + 2.837 / (6.0 * std::f64::consts::PI * len);
            let r_h = 1.0 / (6.0 * std::f64::consts::PI * mu_inf) / h;
            eprintln!("{kernel:?} at {p}: self-mobility {mu_inf:.4}, R_h = {r_h:.3} h");
            worst = worst.max(mu_inf);
        }
        // The stability condition m > µ_self/2, with m = 1/(6π µ h).
        let local = 1.0 / (6.0 * std::f64::consts::PI * h);
        assert!(
            worst < 2.0 * local,
            "{kernel:?}: self-mobility {worst} above 2/(6πµh) = {}",
            2.0 * local
        );
        assert!(
            worst > 0.5 * local,
            "{kernel:?}: self-mobility {worst} implausibly small"
        );
    }
}

/// At η_s/(µ h) = 27 (η_s/(2µa) = 2.25): the explicit force (`m = 0`, relaxed as the scheme
/// is) blows up, the lagged implicit one relaxes the capsule.
#[test]
fn the_explicit_force_is_unstable_where_the_lagged_implicit_one_is_not() {
    let eta = 450.0;
    let (_, explicit) = relax(Some(eta), Some(0.0), 300);
    let (s, implicit) = relax(Some(eta), None, 300);
    eprintln!("η_s = {eta}: explicit {explicit:?}, implicit {implicit:?}");
    let d = implicit.expect("the implicit force must run");
    assert!(
        d.is_finite() && d > 0.0 && d < 0.137,
        "implicit deformation {d}"
    );
    match explicit {
        Err(_) => {}
        Ok(d) => assert!(!(d.abs() < 0.3), "the explicit force stayed bounded: {d}"),
    }
    assert_eq!(s.state.cells[0].viscous.len(), s.state.cells[0].x.len());
}

/// A viscous membrane dissipates: the capsule relaxes slower as η_s grows (deformation
/// after 2 time units from 0.136).
#[test]
fn a_viscous_membrane_slows_a_capsules_relaxation() {
    let d: Vec<Real> = [0.0, 25.0, 50.0, 100.0]
        .iter()
        .map(|&e| {
            let r = relax((e > 0.0).then_some(e), None, 200).1;
            eprintln!("η_s = {e}: {r:?}");
            r.unwrap()
        })
        .collect();
    eprintln!("deformation after 200 steps, η_s/(µa) = 0, 0.25, 0.5, 1: {d:?}");
    for w in d.windows(2) {
        assert!(w[1] > w[0] * 1.02, "not slower: {d:?}");
    }
}

#[test]
fn membrane_viscosities_that_cannot_work_are_refused() {
    let mut s = capsule(CouplingParams::ib(), 8, 162, 1.0);
    let e = s
        .solver
        .set_membrane_viscosity(&[shear(1.0), shear(1.0)])
        .unwrap_err();
    assert!(e.to_string().contains("2 viscosities for 1 cells"), "{e}");
    let e = s.solver.set_membrane_viscosity(&[shear(-1.0)]).unwrap_err();
    assert!(
        e.to_string().contains("cells[0].membrane.shear_viscosity"),
        "{e}"
    );
    let e = s
        .solver
        .set_membrane_viscosity(&[MembraneViscosity {
            shear: 0.0,
            dilatational: Real::NAN,
        }])
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("cells[0].membrane.dilatational_viscosity"),
        "{e}"
    );
    // The default Crank–Nicolson viscous step is refused, backward Euler taken.
    let e = s.solver.set_membrane_viscosity(&[shear(1.0)]).unwrap_err();
    assert!(
        e.to_string().contains("fluid.viscous = \"backward-euler\""),
        "{e}"
    );
    let be = FluidParams {
        viscous: ViscousScheme::BackwardEuler,
        ..Default::default()
    };
    let dlm = CouplingParams {
        scheme: CouplingScheme::DlmIe,
        ..CouplingParams::ib()
    };
    let mut d = capsule_in(dlm, periodic_box_with(8, be.clone()), 162, 1.0);
    let e = d.solver.set_membrane_viscosity(&[shear(1.0)]).unwrap_err();
    assert!(e.to_string().contains("coupling.scheme = \"ib\""), "{e}");
    let mut ok = capsule_in(CouplingParams::ib(), periodic_box_with(8, be), 162, 1.0);
    ok.solver.set_membrane_viscosity(&[shear(1.0)]).unwrap();
    assert!(ok.solver.membrane_viscosity().all(|v| v.is_some()));
    assert!(s.solver.membrane_viscosity().all(|v| v.is_none()));
}
