//! Jacobian-free Newton–Krylov on nonlinear systems with known roots.

use cellflow_core::coupling::newton::{Identity, NewtonKrylov, NewtonOptions, Preconditioner};
use cellflow_core::Real;

/// `G(y) = T(y) − T(y*)` with `T(y) = L y + 0.1 y³`, `L = tridiag(−1, diag, −1)`, `diag > 2`: strictly monotone,
/// so `y*` is the unique root.
#[allow(clippy::type_complexity)]
fn cubic_system(
    n: usize,
    diag: Real,
) -> (
    Vec<Real>,
    impl FnMut(&[Real], &mut [Real]) -> Result<(), String>,
) {
    let ystar: Vec<Real> = (0..n).map(|i| ((i as Real) * 0.37).sin() * 2.0).collect();
    let t = move |y: &[Real], out: &mut [Real]| {
        let n = y.len();
        for i in 0..n {
            let l = if i > 0 { y[i - 1] } else { 0.0 };
            let r = if i + 1 < n { y[i + 1] } else { 0.0 };
            out[i] = diag * y[i] - l - r + 0.1 * y[i].powi(3);
        }
    };
    let mut tstar = vec![0.0; n];
    t(&ystar, &mut tstar);
    (ystar, move |y: &[Real], g: &mut [Real]| {
        t(y, g);
        for (gi, ti) in g.iter_mut().zip(&tstar) {
            *gi -= ti;
        }
        Ok(())
    })
}

#[test]
fn converges_to_the_known_root_of_a_monotone_cubic_system() {
    let n = 200;
    let (ystar, residual) = cubic_system(n, 4.0);
    let mut y = vec![0.0; n];
    let mut solver = NewtonKrylov::new(NewtonOptions {
        tolerance: 1e-11,
        ..Default::default()
    });
    let stats = solver.solve(residual, &mut Identity, &mut y).unwrap();
    let err = y
        .iter()
        .zip(&ystar)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, Real::max);
    println!("{stats:?}, error {err:.2e}");
    assert!(err < 1e-10, "error {err}");
    assert!(stats.newton_iterations <= 12, "{stats:?}");
    // Superlinear convergence: the last residual drops faster than the first.
    let h = &stats.history;
    assert!(
        h[h.len() - 1] / h[h.len() - 2] < 0.1 * (h[1] / h[0]).max(1e-3),
        "{h:?}"
    );
}

#[test]
fn rosenbrock_root_needs_the_line_search() {
    // G = (10(y₂ − y₁²), 1 − y₁): root (1, 1); from (−1.2, 1) a full Newton step overshoots.
    let residual = |y: &[Real], g: &mut [Real]| {
        g[0] = 10.0 * (y[1] - y[0] * y[0]);
        g[1] = 1.0 - y[0];
        Ok(())
    };
    let mut y = vec![-1.2, 1.0];
    let mut solver = NewtonKrylov::new(NewtonOptions {
        tolerance: 1e-12,
        ..Default::default()
    });
    let stats = solver.solve(residual, &mut Identity, &mut y).unwrap();
    assert!(
        (y[0] - 1.0).abs() < 1e-10 && (y[1] - 1.0).abs() < 1e-10,
        "{y:?} {stats:?}"
    );
}

/// Exact inverse (Thomas algorithm) of tridiag(−1, d_i, −1): with `d` the Jacobian's
/// diagonal at the root, a good fixed preconditioner.
struct Tridiagonal(Vec<Real>);
impl Preconditioner for Tridiagonal {
    fn apply(&mut self, v: &[Real], z: &mut [Real]) {
        let n = v.len();
        let mut c = vec![0.0; n];
        let mut d = vec![0.0; n];
        c[0] = -1.0 / self.0[0];
        d[0] = v[0] / self.0[0];
        for i in 1..n {
            let m = self.0[i] + c[i - 1];
            c[i] = -1.0 / m;
            d[i] = (v[i] + d[i - 1]) / m;
        }
        z[n - 1] = d[n - 1];
        for i in (0..n - 1).rev() {
            z[i] = d[i] - c[i] * z[i + 1];
        }
    }
}

#[test]
fn a_good_preconditioner_cuts_the_krylov_iterations() {
    let n = 400;
    // An ill-conditioned linear part (condition number ≈ 4/0.01).
    let diag = 2.01;
    let (ystar, mut base) = cubic_system(n, diag);
    let mut y0 = vec![0.0; n];
    let opts = NewtonOptions {
        tolerance: 1e-10,
        ..Default::default()
    };
    let mut s1 = NewtonKrylov::new(opts);
    let a = s1.solve(&mut base, &mut Identity, &mut y0).unwrap();
    let (_, mut base2) = cubic_system(n, diag);
    let mut y1 = vec![0.0; n];
    let mut s2 = NewtonKrylov::new(opts);
    let b = s2
        .solve(
            &mut base2,
            &mut Tridiagonal(ystar.iter().map(|y| diag + 0.3 * y * y).collect()),
            &mut y1,
        )
        .unwrap();
    println!("identity: {a:?}\ntridiagonal: {b:?}");
    for y in [&y0, &y1] {
        let err = y
            .iter()
            .zip(&ystar)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, Real::max);
        assert!(err < 1e-9);
    }
    assert!(
        3 * b.krylov_iterations < a.krylov_iterations,
        "{} vs {}",
        b.krylov_iterations,
        a.krylov_iterations
    );
}

#[test]
fn a_residual_that_fails_on_a_region_is_backtracked() {
    // G(y) = y − 3 with y restricted to y < 3.5: the first step from 0 lands at 3 exactly
    // (linear), fine; from y = -10 with G = exp-like growth the trial may leave the region.
    let residual = |y: &[Real], g: &mut [Real]| {
        if y[0] >= 3.5 {
            return Err("outside the admissible region".into());
        }
        g[0] = (y[0] - 3.0) * (1.0 + (y[0] - 3.0).powi(2));
        Ok(())
    };
    let mut y = vec![-2.0];
    let mut solver = NewtonKrylov::new(NewtonOptions::default());
    solver.solve(residual, &mut Identity, &mut y).unwrap();
    assert!((y[0] - 3.0).abs() < 1e-7);
}

#[test]
fn failure_reports_the_residual_history() {
    // No root: G(y) = y² + 1.
    let residual = |y: &[Real], g: &mut [Real]| {
        g[0] = y[0] * y[0] + 1.0;
        Ok(())
    };
    let mut y = vec![0.5];
    let mut solver = NewtonKrylov::new(NewtonOptions {
        max_newton: 8,
        ..Default::default()
    });
    let e = solver.solve(residual, &mut Identity, &mut y).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("did not converge") && msg.contains("history"),
        "{msg}"
    );
}

/// The preconditioner's stiffness blocks against finite differences of the forces, where
/// they are exact: WLC–POW springs in a uniformly stretched state (every tension and slope
/// positive, so nothing is clamped) and the local-area term at its reference (ΔA = 0, so the
/// Gauss–Newton Hessian is the Hessian).
#[test]
fn stiffness_blocks_match_finite_differences_of_the_forces() {
    use cellflow_core::coupling::cell::{CellMechanics, ScaledMembrane};
    use cellflow_core::coupling::precond::BlockStiffness;
    use cellflow_core::membrane::params::Terms;
    use cellflow_core::membrane::{generate, MembraneModel, MembraneParameters};
    use cellflow_core::Vec3;
    let mesh = generate::sphere(400, 1.0).unwrap();
    for (name, terms, stretch) in [
        (
            "springs",
            Terms {
                springs: true,
                area: false,
                volume: false,
                bending: false,
            },
            1.05,
        ),
        (
            "local area",
            Terms {
                springs: false,
                area: true,
                volume: false,
                bending: false,
            },
            1.0,
        ),
    ] {
        let p = MembraneParameters {
            global_area_modulus: 0.0,
            local_area_modulus: 50.0,
            terms,
            ..Default::default()
        };
        let model = MembraneModel::from_mesh(&mesh, &p).unwrap();
        let cell = ScaledMembrane::new(model, &mesh, 1.0, 1.0).unwrap();
        let x: Vec<Vec3> = mesh.vertices().iter().map(|v| *v * stretch).collect();
        let n = x.len();
        let mut k = BlockStiffness::new(n, cell.stiffness_pairs().unwrap());
        cell.add_stiffness(&x, &mut k);
        let v: Vec<Vec3> = (0..n)
            .map(|i| {
                let t = i as f64;
                Vec3::new((0.7 * t).sin(), (1.3 * t).cos(), (2.1 * t + 0.4).sin())
            })
            .collect();
        let mut kv = vec![Vec3::ZERO; n];
        k.apply(&v, &mut kv);
        let eps = 1e-6;
        let shifted = |s: f64| -> Vec<Vec3> {
            let xs: Vec<Vec3> = x.iter().zip(&v).map(|(a, b)| *a + s * *b).collect();
            let mut f = vec![Vec3::ZERO; n];
            cell.add_forces(&xs, &mut f);
            f
        };
        let (fp, fm) = (shifted(eps), shifted(-eps));
        let mut err: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for i in 0..n {
            let fd = -(fp[i] - fm[i]) / (2.0 * eps);
            err = err.max((kv[i] - fd).length());
            scale = scale.max(fd.length());
        }
        println!("{name}: max |Kv − FD| = {err:.3e} (max |FD| = {scale:.3e})");
        assert!(
            scale > 0.0 && err <= 1e-5 * scale,
            "{name}: {err} vs {scale}"
        );
    }
}
