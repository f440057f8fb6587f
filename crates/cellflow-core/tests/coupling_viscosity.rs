//! Cells with an interior viscosity (`CoupledSolver::set_interior_viscosity`): a ratio of 1
//! leaves the step bit for bit, the field follows the cell, a viscous interior slows a
//! capsule's relaxation and a thin one speeds it, and set-ups that cannot work are refused.

mod coupling_common;

use cellflow_core::coupling::CouplingParams;
use cellflow_core::real::Real;
use coupling_common::{capsule, deformation, Setup};

fn relax(ratio: Option<Real>, steps: usize) -> (Setup, Real) {
    let mut s = capsule(CouplingParams::ib(), 24, 500, 1.0);
    s.solver
        .set_contrast_scheme(cellflow_core::fluid::viscosity::ContrastScheme::Gmres);
    if let Some(r) = ratio {
        s.solver.set_interior_viscosity(&[r]).unwrap();
    }
    for _ in 0..steps {
        s.solver.step(&mut s.state, 0.01).unwrap();
    }
    let d = deformation(&s);
    (s, d)
}

/// `λ = 1` is the fluid's own viscosity: no field is built and the step is unchanged.
#[test]
fn an_interior_viscosity_ratio_of_one_leaves_the_step_bit_for_bit() {
    let (a, _) = relax(None, 5);
    let (b, _) = relax(Some(1.0), 5);
    assert!(b.solver.interior_viscosity().is_none());
    assert_eq!(a.state.fluid.u, b.state.fluid.u);
    assert_eq!(a.state.cells[0].x, b.state.cells[0].x);
}

/// An ellipsoidal capsule relaxing towards its spherical rest shape: a viscous interior
/// (λ = 10) dissipates more and relaxes slower, a thin one (λ = 0.1) faster, than λ = 1
/// (measured at 24³, radius 6h, after 2 time units: deformation 0.082 / 0.086 / 0.111
/// from 0.136; the interface is spread over the kernel's 4h, so the interior is only
/// partly at λ and the effect is weaker than for a resolved capsule); the fluid's field
/// spans [1, λ] (its largest value 9.91: the spread interface reaches the centre).
#[test]
fn interior_viscosity_sets_how_fast_a_capsule_relaxes() {
    let steps = 200;
    let (_, d1) = relax(None, steps);
    let (thick, d10) = relax(Some(10.0), steps);
    let (_, d01) = relax(Some(0.1), steps);
    eprintln!("deformation after {steps} steps: λ = 0.1: {d01:.4}, 1: {d1:.4}, 10: {d10:.4}");
    assert!(d10 > d1 * 1.1, "λ = 10 relaxes no slower: {d10} vs {d1}");
    assert!(d01 < d1 * 0.98, "λ = 0.1 relaxes no faster: {d01} vs {d1}");
    let (lo, hi) = thick.solver.fluid().viscosity().unwrap().range();
    assert!(
        (lo - 1.0).abs() < 1e-12 && hi > 9.5 && hi <= 10.0,
        "range {lo} … {hi}"
    );
}

/// Set-ups that cannot work are refused, naming the cell and the key.
#[test]
fn interior_viscosities_that_cannot_work_are_refused() {
    let mut s = capsule(CouplingParams::ib(), 8, 162, 1.0);
    let e = s.solver.set_interior_viscosity(&[2.0, 3.0]).unwrap_err();
    assert!(e.to_string().contains("2 ratios for 1 cells"), "{e}");
    let e = s.solver.set_interior_viscosity(&[-1.0]).unwrap_err();
    assert!(e.to_string().contains("cells[0].viscosity_ratio"), "{e}");
    let e = s.solver.set_interior_viscosity(&[Real::NAN]).unwrap_err();
    assert!(e.to_string().contains("positive"), "{e}");
    assert!(s.solver.interior_viscosity().is_none());
}

/// The semi-implicit contrast scheme relaxes the λ = 10 capsule as the GMRES one does: the
/// deformation after 2 time units within 1 % (its lag, about m_max/m_min − 1 steps of the
/// shape's change, is small at this step).
#[test]
fn semi_implicit_contrast_relaxes_a_capsule_as_the_full_solve() {
    use cellflow_core::fluid::viscosity::ContrastScheme;
    let (_, full) = relax(Some(10.0), 200);
    let mut s = capsule(CouplingParams::ib(), 24, 500, 1.0);
    s.solver.set_contrast_scheme(ContrastScheme::SemiImplicit);
    s.solver.set_interior_viscosity(&[10.0]).unwrap();
    for _ in 0..200 {
        s.solver.step(&mut s.state, 0.01).unwrap();
    }
    let semi = deformation(&s);
    eprintln!("λ = 10 after 200 steps: GMRES {full:.5}, semi-implicit {semi:.5}");
    assert!(
        (semi - full).abs() < 0.01 * full,
        "GMRES {full}, semi-implicit {semi}"
    );
}
