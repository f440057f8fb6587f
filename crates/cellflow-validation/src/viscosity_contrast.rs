//! `cellflow validate viscosity-contrast`: the cells' interior viscosity, from the operator to
//! the red cell.
//!
//! **Equations.** With the viscosity `µ = µ_out m(x)` (`m` = 1 outside the cells, `λ`
//! inside) the viscous term is `ν ∇·[m(∇u + ∇uᵀ)]`, discretised on the MAC grid
//! ([`cellflow_core::fluid::viscosity`]); `m` comes from the membranes through the indicator
//! of each cell's interior ([`cellflow_core::coupling::indicator`]).
//!
//! **Sections** (each a prediction that could fail):
//! 1. *Manufactured solutions*, smooth 3:1 `m(x)`: `(I − αA)u = f` with `f` from the
//!    continuous fields (nested fourth-order differences of the analytic `u` and `m`, not the
//!    code's operator), solved by the variable-viscosity GMRES, max-norm error on 3 grids per
//!    topology (2D walls × periodic with a moving wall, 2D walls × walls, 3D periodic × walls
//!    × periodic, 3D periodic): observed order ≥ 1.9 (the discretisation is second order).
//! 2. *Order in time* through the full fluid step (projection included): a 2D box
//!    (periodic × walls), Re = 1, the smooth `m`, a steady body force switched on at t = 0
//!    from rest, to `T = 0.05` (two viscous times of the forcing's scale); each scheme at
//!    `T/16 … T/128` against one reference (GMRES with Crank–Nicolson at `T/1024`): expected
//!    orders backward Euler 1, Crank–Nicolson 2 with GMRES; the semi-implicit scheme (the
//!    default) is first order with either (its explicit remainder lags by a step), asserted
//!    ≥ 0.9.
//! 3. *A sharp two-viscosity Couette layer*: `m = 0.2` below `y_i`, 5 above, sharp at the
//!    cell centres, edges by the harmonic mean, the steady solve (`α = 10⁸`): exact (to the
//!    solve's tolerance) when `y_i` is a grid node (the mean is then the exact series
//!    resistance), and first order when it is not (the centres sample `m` sharply, so the
//!    interface is located to within a cell; `y_i = 0.5 + 0.37h`, four grids).
//! 4. *A spherical capsule in shear* at λ = 0.2, 1, 5 and Ca = µγ̇a/k_s = 0.025, 0.05:
//!    at first order in Ca a capsule's Taylor deformation does not depend on the viscosity
//!    ratio (Barthès-Biesel & Rallison, J. Fluid Mech. 113, 251, 1981; restated by Regazzi
//!    & Leonetti, arXiv:2602.15626, 2026), while its inclination falls with λ (a more
//!    viscous interior turns the capsule towards the flow, the capsule analogue of Chaffey
//!    & Brenner's drop result): at Ca = 0.025, `|D(λ)/D(1) − 1| ≤ 10 %` for λ = 0.2 and 5,
//!    and `θ(0.2) > θ(1) > θ(5)`. The published boundary-integral values of Foessel, Walter,
//!    Salsac & Barthès-Biesel (J. Fluid Mech. 672, 477, 2011) are not in this repository's
//!    reference data (neither text nor figures), so no number of theirs is compared; the
//!    report says so.
//! 5. *The red cell* of `cases/tank-treading.toml` with a 10 cP cytoplasm in the 35 cP
//!    medium (λ = 0.29), on the tank-treading report's validation grid (60³, 1000
//!    vertices): the tank-treading frequency at the rheoscope's 28.6 and 42.9 1/s against
//!    Tran-Son-Tay, Sutera & Rao (1984, Table I, young cells, mean ± SD) within the SD
//!    plus the grid's resolution error at λ = 1 (tank-treading report: 60³ is 2.3 % above
//!    the three-grid limit); θ̄ against Keller–Skalak at λ = 0.29 for the simulated
//!    ellipsoid within the tank-treading report's 2°; and a hold-out rate (57.1 1/s) with
//!    the same criteria, set before any run of it.
//! 6. *The transition to tumbling*: Keller–Skalak's critical ratio λ_c for the ellipsoid of
//!    the λ = 0.29 run at 28.6 1/s (where `|A| = |B|` in `dθ/dt = A + B cos 2θ`); runs at
//!    0.5, 0.8, 1.25 and 2 λ_c on the same grid (60³, 1000 vertices), 1.6 s each:
//!    below λ_c the cell must tank-tread (θ falls by less than π/2), above it tumble (θ
//!    falls by π or more). The
//!    rheoscope thresholds of `tt_tb_threshold_stress.csv` (Fischer & Korzeniewski 2013,
//!    Abkarian et al. 2007) concern the low-stress tumbling of cells whose shape memory
//!    Keller–Skalak lacks, at stresses (≤ 0.9 Pa) a decade below these runs' µγ̇ = 1 Pa;
//!    they do not apply here and are not used (the report says so).
//!
//! The schemes: the default `fluid.contrast = "semi-implicit"` throughout sections 4–6,
//! with one capsule run repeated with GMRES (their difference informs).

use std::f64::consts::PI;

use cellflow_core::field::MacVector;
use cellflow_core::fluid::bc::FluidBoundaries;
use cellflow_core::fluid::stepper::{
    AdvectionScheme, FluidParams, FluidSolver, FluidState, ViscousScheme,
};
use cellflow_core::fluid::viscosity::{
    face_specs, ContrastScheme, EdgeAverage, ViscosityField, ViscousSolve, ViscousSolveOptions,
};
use cellflow_core::grid::{Axis, Center, FaceX, FaceY, FaceZ, Grid, Side, Topology};
use cellflow_core::poisson::direct::DirectSolver;
use cellflow_core::poisson::EllipticSolver;
use cellflow_core::real::{Real, Vec3};
use cellflow_io::config::parse_case_in;
use cellflow_io::solver::{build_coupled_solver, initial_coupled_state};
use serde_json::json;

use crate::keller_skalak::KsShape;
use crate::report::{fitted_order, Plot, Report, Series, Table};
use crate::tank_treading::{run_rate, Resolution};

use Topology::{Bounded as B, Flat as F, Periodic as P};

fn unit_grid(n: [usize; 3], topo: [Topology; 3]) -> Result<Grid, String> {
    let n = std::array::from_fn(|a| if topo[a] == F { 1 } else { n[a] });
    Grid::new(n, [1.0; 3], [0.0; 3], topo).map_err(|e| e.to_string())
}

/// `sin²(πs)`: zero with zero slope at both walls of [0, 1].
fn bump(s: Real) -> Real {
    (PI * s).sin().powi(2)
}

/// The manufactured velocity: zero on the walls of bounded axes, a Couette part `U y`
/// along x when y is bounded and x periodic.
fn exact_u(topo: [Topology; 3], couette: Real) -> impl Fn(Vec3) -> Vec3 {
    move |x: Vec3| {
        let w = |b: usize| match topo[b] {
            B => bump(x[b]),
            P => 1.0 + 0.5 * (2.0 * PI * x[b] + b as Real).cos(),
            F => 1.0,
        };
        let mut u = Vec3::ZERO;
        for a in 0..3 {
            if topo[a] == F {
                continue;
            }
            let mut v = if topo[a] == B {
                (2.0 * PI * x[a]).sin()
            } else {
                (2.0 * PI * x[a] + 0.4).sin()
            };
            for b in 0..3 {
                if b != a {
                    v *= w(b);
                }
            }
            u[a] = v;
        }
        if topo[1] == B && topo[0] == P {
            u[0] += couette * x[1];
        }
        u
    }
}

/// The smooth viscosity ratio of the manufactured solutions, between 0.5 and 1.5 times a
/// factor up to 1.3 (3:1 overall), periodic on the unit box.
pub fn exact_m(x: Vec3) -> Real {
    1.0 + 0.5
        * (2.0 * PI * x[0] + 0.3).sin()
        * (2.0 * PI * x[1] + 0.7).sin()
        * (1.0 + 0.3 * (2.0 * PI * x[2]).sin())
}

/// Fourth-order central difference of `f` along `axis`.
fn d4(f: &dyn Fn(Vec3) -> Real, x: Vec3, axis: usize) -> Real {
    let dl = 1e-3;
    let at = |s: Real| {
        let mut y = x;
        y[axis] += s;
        f(y)
    };
    (-at(2.0 * dl) + 8.0 * at(dl) - 8.0 * at(-dl) + at(-2.0 * dl)) / (12.0 * dl)
}

/// `(∇·[m(∇u + ∇uᵀ)])_a` of the continuous fields by nested differences.
fn exact_stress_div(u: &dyn Fn(Vec3) -> Vec3, m: &dyn Fn(Vec3) -> Real, x: Vec3, a: usize) -> Real {
    (0..3)
        .map(|b| {
            let tau = |y: Vec3| {
                let ua = |z: Vec3| u(z)[a];
                let ub = |z: Vec3| u(z)[b];
                m(y) * (d4(&ua, y, b) + d4(&ub, y, a))
            };
            d4(&tau, x, b)
        })
        .sum()
}

fn direct_solvers(g: &Grid) -> Result<[Box<dyn EllipticSolver>; 3], String> {
    let specs = face_specs(g);
    let mk = |s| {
        DirectSolver::new(s)
            .map(|d| Box::new(d) as Box<dyn EllipticSolver>)
            .map_err(|e| e.to_string())
    };
    Ok([mk(specs[0])?, mk(specs[1])?, mk(specs[2])?])
}

/// The largest deviation of `u` from `exact` over the unknown faces.
fn max_error(g: &Grid, u: &MacVector, exact: &dyn Fn(Vec3) -> Vec3) -> Real {
    let mut err: Real = 0.0;
    for (c, spec) in face_specs(g).iter().enumerate() {
        let (st, d) = (spec.start(), spec.dims());
        for k in 0..d[2] {
            for j in 0..d[1] {
                for i in 0..d[0] {
                    let (ii, jj, kk) = (i + st[0], j + st[1], k + st[2]);
                    let (num, x) = match c {
                        0 => (u.x.get(ii, jj, kk), g.position::<FaceX>(ii, jj, kk)),
                        1 => (u.y.get(ii, jj, kk), g.position::<FaceY>(ii, jj, kk)),
                        _ => (u.z.get(ii, jj, kk), g.position::<FaceZ>(ii, jj, kk)),
                    };
                    err = err.max((num - exact(x)[c]).abs());
                }
            }
        }
    }
    err
}

/// Section 1: `(I − αA)u = f` for the manufactured `u` on `n` cells a side of the unit box
/// with topology `topo`; the max error over the unknown faces and the GMRES iterations.
///
/// Errors: a grid or solver that cannot be built, a solve that does not converge.
pub fn mms_error(n: usize, topo: [Topology; 3], alpha: Real) -> Result<(Real, usize), String> {
    let g = unit_grid([n; 3], topo)?;
    let couette = 0.7;
    let ue = exact_u(topo, couette);
    let mut bc = FluidBoundaries::no_slip(&g);
    if topo[1] == B && topo[0] == P {
        bc.set_wall_velocity(Axis::Y, Side::High, Vec3::new(couette, 0.0, 0.0))
            .map_err(|e| e.to_string())?;
    }
    let m = ViscosityField::from_fn(&g, exact_m).map_err(|e| e.to_string())?;
    let mut rhs = MacVector::zeros(&g);
    let f = |x: Vec3, a: usize| ue(x)[a] - alpha * exact_stress_div(&ue, &exact_m, x, a);
    rhs.x.fill_with(&g, |x| f(x, 0));
    rhs.y.fill_with(&g, |x| f(x, 1));
    rhs.z.fill_with(&g, |x| f(x, 2));
    let mut u = MacVector::zeros(&g);
    let mut solve = ViscousSolve::new(
        &g,
        ViscousSolveOptions {
            rtol: 1e-12,
            ..Default::default()
        },
    );
    let mut hz = direct_solvers(&g)?;
    let stats = solve
        .solve(&g, &bc, &m, alpha, &mut hz, &rhs, &mut u)
        .map_err(|e| e.to_string())?;
    Ok((max_error(&g, &u, &ue), stats.iterations))
}

/// `"a.bcde-x, …"`: a list of errors for a table cell.
fn sci_list(v: &[f64]) -> String {
    v.iter()
        .map(|v| format!("{v:.3e}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn topo_name(t: [Topology; 3]) -> String {
    t.iter()
        .map(|t| match t {
            P => "periodic",
            B => "walls",
            F => "flat",
        })
        .collect::<Vec<_>>()
        .join(" × ")
}

fn mms_section(report: &mut Report, quick: bool) -> Result<(), String> {
    let cases: Vec<([Topology; 3], [usize; 3])> = if quick {
        vec![
            ([P, B, F], [16, 32, 64]),
            ([B, B, F], [16, 32, 64]),
            ([P, B, P], [8, 16, 32]),
            ([P, P, P], [8, 16, 32]),
        ]
    } else {
        vec![
            ([P, B, F], [16, 32, 64]),
            ([B, B, F], [16, 32, 64]),
            ([P, B, P], [12, 24, 48]),
            ([P, P, P], [12, 24, 48]),
        ]
    };
    let mut rows = Vec::new();
    let mut plot = Vec::new();
    for (topo, ns) in cases {
        let mut e = Vec::new();
        let mut its = Vec::new();
        for &n in &ns {
            let (err, it) = mms_error(n, topo, 0.05)?;
            e.push(err);
            its.push(it);
        }
        let h: Vec<f64> = ns.iter().map(|&n| 1.0 / n as f64).collect();
        let p = fitted_order(&h, &e);
        let name = topo_name(topo);
        report.check_ge(
            format!("manufactured solution, {name}: observed order in space (3 grids)"),
            p,
            1.9,
        );
        rows.push(vec![
            name.clone(),
            format!("{ns:?}"),
            sci_list(&e),
            format!("{p:.3}"),
            format!("{its:?}"),
        ]);
        plot.push(Series::points(name, h, e));
    }
    report.tables.push(Table {
        title: "Manufactured solutions, smooth 3:1 viscosity: (I − αA)u = f, α = 0.05, max-norm error over the unknown faces".into(),
        header: vec![
            "topology".into(),
            "cells per side".into(),
            "max error".into(),
            "observed order".into(),
            "GMRES iterations (rtol 1e-12)".into(),
        ],
        rows,
    });
    report.plots.push(Plot {
        title: "Manufactured solutions: error against h".into(),
        x_label: "h".into(),
        y_label: "max error".into(),
        log_x: true,
        log_y: true,
        series: plot,
    });
    Ok(())
}

/// Section 2: the fluid step from rest under a steady force to `t_end`, `steps` steps.
fn forced_run(
    n: usize,
    viscous: ViscousScheme,
    scheme: ContrastScheme,
    t_end: Real,
    steps: usize,
) -> Result<MacVector, String> {
    let g = unit_grid([n, n, 1], [P, B, F])?;
    let bc = FluidBoundaries::no_slip(&g);
    let mut solver = FluidSolver::new(
        g.clone(),
        bc,
        FluidParams {
            reynolds: 1.0,
            viscous,
            advection: AdvectionScheme::Stokes,
            ..Default::default()
        },
    )
    .map_err(|e| e.to_string())?;
    solver.set_contrast_scheme(scheme);
    solver
        .set_viscosity(Some(
            ViscosityField::from_fn(&g, exact_m).map_err(|e| e.to_string())?,
        ))
        .map_err(|e| e.to_string())?;
    let mut force = MacVector::zeros(&g);
    force
        .x
        .fill_with(&g, |x| 4.0 * bump(x[1]) * (2.0 * PI * x[0]).cos());
    force.y.fill_with(&g, |x| {
        2.0 * (2.0 * PI * x[0]).sin() * (PI * x[1]).sin() * (2.0 * PI * x[1]).cos()
    });
    let mut s = FluidState::at_rest(&g);
    solver.prepare(&mut s);
    let dt = t_end / steps as Real;
    for _ in 0..steps {
        solver
            .step(&mut s, Some(&force), dt)
            .map_err(|e| e.to_string())?;
    }
    Ok(s.u)
}

fn diff_max(a: &MacVector, b: &MacVector) -> Real {
    let mut d: Real = 0.0;
    for (x, y) in [
        (a.x.data(), b.x.data()),
        (a.y.data(), b.y.data()),
        (a.z.data(), b.z.data()),
    ] {
        for (p, q) in x.iter().zip(y) {
            d = d.max((p - q).abs());
        }
    }
    d
}

fn time_section(report: &mut Report, quick: bool) -> Result<(), String> {
    let (n, t_end) = (if quick { 16 } else { 32 }, 0.05);
    let reference = forced_run(
        n,
        ViscousScheme::CrankNicolson,
        ContrastScheme::Gmres,
        t_end,
        1024,
    )?;
    let scale = reference.max_abs();
    let counts: Vec<usize> = if quick {
        vec![16, 32, 64]
    } else {
        vec![16, 32, 64, 128]
    };
    let mut rows = Vec::new();
    let mut plot = Vec::new();
    for (viscous, scheme, expected, bound) in [
        (
            ViscousScheme::BackwardEuler,
            ContrastScheme::Gmres,
            1.0,
            0.9,
        ),
        (
            ViscousScheme::CrankNicolson,
            ContrastScheme::Gmres,
            2.0,
            1.8,
        ),
        (
            ViscousScheme::BackwardEuler,
            ContrastScheme::SemiImplicit,
            1.0,
            0.9,
        ),
        (
            ViscousScheme::CrankNicolson,
            ContrastScheme::SemiImplicit,
            1.0,
            0.9,
        ),
    ] {
        let mut e = Vec::new();
        for &k in &counts {
            let u = forced_run(n, viscous, scheme, t_end, k)?;
            e.push(diff_max(&u, &reference) / scale);
        }
        let dts: Vec<f64> = counts.iter().map(|&k| t_end / k as f64).collect();
        let p = fitted_order(&dts, &e);
        let name = format!("{viscous:?}, {scheme:?}");
        report.check_ge(
            format!("order in time, {name} (expected {expected})"),
            p,
            bound,
        );
        rows.push(vec![
            name.clone(),
            sci_list(&e),
            format!("{p:.3}"),
            format!("{expected}"),
        ]);
        plot.push(Series::points(name, dts, e));
    }
    report.tables.push(Table {
        title: format!(
            "Order in time through the fluid step: {n}² (periodic × walls), Re = 1, smooth 3:1 m, steady force from rest to t = {t_end}; relative max error against GMRES + Crank–Nicolson at Δt = t/1024, Δt = t/{counts:?}"
        ),
        header: vec![
            "viscous step, contrast scheme".into(),
            "relative error".into(),
            "observed order".into(),
            "expected".into(),
        ],
        rows,
    });
    report.plots.push(Plot {
        title: "Order in time: error against Δt".into(),
        x_label: "Δt".into(),
        y_label: "relative max error".into(),
        log_x: true,
        log_y: true,
        series: plot,
    });
    Ok(())
}

/// Section 3: the steady two-layer Couette flow on `n` cells across, interface at `yi`;
/// the largest error against the exact piecewise-linear profile.
fn layer_error(n: usize, yi: Real, average: EdgeAverage) -> Result<Real, String> {
    let (m1, m2) = (0.2, 5.0);
    let g = unit_grid([4, n, 1], [P, B, F])?;
    let mut mc = cellflow_core::field::Field::<Center>::zeros(&g);
    mc.fill_with(&g, |x| if x[1] < yi { m1 } else { m2 });
    let m = ViscosityField::from_centres(&g, &mc, average).map_err(|e| e.to_string())?;
    let mut bc = FluidBoundaries::no_slip(&g);
    bc.set_wall_velocity(Axis::Y, Side::High, Vec3::new(1.0, 0.0, 0.0))
        .map_err(|e| e.to_string())?;
    let mut solve = ViscousSolve::new(
        &g,
        ViscousSolveOptions {
            rtol: 1e-13,
            ..Default::default()
        },
    );
    let mut hz = direct_solvers(&g)?;
    let rhs = MacVector::zeros(&g);
    let mut u = MacVector::zeros(&g);
    solve
        .solve(&g, &bc, &m, 1e8, &mut hz, &rhs, &mut u)
        .map_err(|e| e.to_string())?;
    let tau = 1.0 / (yi / m1 + (1.0 - yi) / m2);
    let exact = move |x: Vec3| {
        let y = x[1];
        let ux = if y < yi {
            tau * y / m1
        } else {
            tau * yi / m1 + tau * (y - yi) / m2
        };
        Vec3::new(ux, 0.0, 0.0)
    };
    Ok(max_error(&g, &u, &exact))
}

fn layer_section(report: &mut Report, quick: bool) -> Result<(), String> {
    let ns: Vec<usize> = if quick {
        vec![16, 32, 64]
    } else {
        vec![16, 32, 64, 128]
    };
    let mut rows = Vec::new();
    let on_node = layer_error(ns[0], 0.5, EdgeAverage::Harmonic)?;
    report.check_le(
        "sharp layer on a grid node, harmonic edges: max error (exact up to the solve)",
        on_node,
        1e-8,
    );
    let arith = layer_error(ns[0], 0.5, EdgeAverage::Arithmetic)?;
    rows.push(vec![
        "y_i = 0.5 (a node), harmonic".into(),
        format!("{}", ns[0]),
        format!("{on_node:.2e}"),
        "exact".into(),
    ]);
    rows.push(vec![
        "y_i = 0.5 (a node), arithmetic".into(),
        format!("{}", ns[0]),
        format!("{arith:.2e}"),
        "(informs)".into(),
    ]);
    // The interface a fixed fraction of a cell above the node 0.5 (y_i = 0.5 + 0.37 h): the
    // centres sample m sharply, so the discrete interface is the node above, 0.63 h away.
    let mut e = Vec::new();
    for &n in &ns {
        e.push(layer_error(
            n,
            0.5 + 0.37 / n as Real,
            EdgeAverage::Harmonic,
        )?);
    }
    let h: Vec<f64> = ns.iter().map(|&n| 1.0 / n as f64).collect();
    let p = fitted_order(&h, &e);
    report.check_ge(
        "sharp layer off the nodes (y_i = 0.5 + 0.37 h), harmonic edges: observed order (expected 1)",
        p,
        0.8,
    );
    report.check_le(
        "sharp layer off the nodes: observed order stays first (not a lucky alignment)",
        p,
        1.5,
    );
    rows.push(vec![
        "y_i = 0.5 + 0.37 h, harmonic".into(),
        format!("{ns:?}"),
        e.iter()
            .map(|v| format!("{v:.3e}"))
            .collect::<Vec<_>>()
            .join(", "),
        format!("order {p:.3}"),
    ]);
    report.tables.push(Table {
        title: "Sharp two-viscosity Couette layer (m = 0.2 below y_i, 5 above; upper wall at 1), steady solve, max error against the exact piecewise-linear profile".into(),
        header: vec![
            "interface, edge mean".into(),
            "cells across".into(),
            "max error".into(),
            "verdict".into(),
        ],
        rows,
    });
    Ok(())
}

/// The capsule case file (sphere of radius 1 in an 8³ box, walls at ±4 moving ±4: γ̇ = 1).
const CAPSULE: &str = include_str!("../../../cases/capsule-shear.toml");
/// Fluid viscosity of the capsule runs: Re = 0.1.
pub(crate) const CAPSULE_MU: f64 = 10.0;

/// One capsule run's result.
pub(crate) struct CapsuleRun {
    /// Taylor deformation averaged over the last quarter.
    pub(crate) d: f64,
    /// Inclination (deg) averaged over the last quarter.
    pub(crate) theta: f64,
    /// D's spread over the last quarter, relative to `d`.
    spread: f64,
    /// Wall time (s).
    pub(crate) wall: f64,
    /// Time and D after each step.
    t: Vec<f64>,
    d_t: Vec<f64>,
}

/// The capsule case at `Ca`, `λ`, with the contrast `scheme`, step `dt` and the `extra`
/// overrides (cases/capsule-shear.toml at Re = 0.1, IB, 500 vertices).
pub(crate) fn capsule_case(
    ca: f64,
    lambda: f64,
    scheme: &str,
    dt: f64,
    extra: &[String],
) -> Result<cellflow_io::config::ResolvedCase, String> {
    let mut overrides = vec![
        "fluid.reynolds=0.1".to_string(),
        "coupling.scheme=\"ib\"".to_string(),
        "cells.0.vertices=500".to_string(),
        format!("cells.0.membrane.shear_modulus={}", CAPSULE_MU / ca),
        format!(
            "cells.0.membrane.bending_modulus={}",
            0.02 * CAPSULE_MU / ca
        ),
        format!("cells.0.viscosity_ratio={lambda}"),
        format!("fluid.contrast=\"{scheme}\""),
        format!("time.dt={dt}"),
    ];
    overrides.extend_from_slice(extra);
    parse_case_in(CAPSULE, "cases/capsule-shear.toml", &overrides, None).map_err(|e| e.to_string())
}

/// One capsule run of [`capsule_case`] for `steps` steps.
pub(crate) fn capsule_run(
    ca: f64,
    lambda: f64,
    scheme: &str,
    steps: usize,
    dt: f64,
    extra: &[String],
) -> Result<CapsuleRun, String> {
    let rc = capsule_case(ca, lambda, scheme, dt, extra)?;
    let mut solver = build_coupled_solver(&rc)?;
    let mut state = initial_coupled_state(&rc, &solver)?;
    let start = std::time::Instant::now();
    let (mut t, mut d) = (Vec::new(), Vec::new());
    let mut th = Vec::new();
    for k in 0..steps {
        solver
            .step(&mut state, dt)
            .map_err(|e| format!("capsule Ca = {ca}, λ = {lambda}: step {}: {e}", k + 1))?;
        let x = &state.cells[0].x;
        let c: Vec3 = x.iter().copied().sum::<Vec3>() / x.len() as Real;
        let (dd, theta) = crate::coupling::taylor_deformation(x, c);
        t.push((k + 1) as f64 * dt);
        d.push(dd);
        th.push(theta.to_degrees());
    }
    let nl = steps / 4;
    let dl = &d[steps - nl..];
    let dm = dl.iter().sum::<f64>() / nl as f64;
    let spread = dl.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - dl.iter().cloned().fold(f64::INFINITY, f64::min);
    let thm = th[steps - nl..].iter().sum::<f64>() / nl as f64;
    Ok(CapsuleRun {
        d: dm,
        theta: thm,
        spread: spread / dm,
        wall: start.elapsed().as_secs_f64(),
        t,
        d_t: d,
    })
}

fn capsule_section(report: &mut Report, quick: bool) -> Result<(), String> {
    let (cas, lambdas, steps, dt): (Vec<f64>, Vec<f64>, usize, f64) = if quick {
        (vec![0.05], vec![0.2, 5.0], 300, 0.01)
    } else {
        (vec![0.025, 0.05], vec![0.2, 1.0, 5.0], 1000, 0.008)
    };
    let mut rows = Vec::new();
    let mut plot = Vec::new();
    for &ca in &cas {
        let mut res = Vec::new();
        for &lam in &lambdas {
            let r = capsule_run(ca, lam, "semi-implicit", steps, dt, &[])?;
            rows.push(vec![
                format!("{ca}"),
                format!("{lam}"),
                format!("{:.4}", r.d),
                format!("{:.4}", r.d / ca),
                format!("{:.2}", r.theta),
                format!("{:.1e}", r.spread),
                format!("{:.0}", r.wall),
            ]);
            plot.push(Series::line(
                format!("Ca = {ca}, λ = {lam}"),
                r.t.clone(),
                r.d_t.clone(),
            ));
            res.push((lam, r));
        }
        for (lam, r) in &res {
            report.metric(format!("capsule Ca = {ca}, λ = {lam}: D"), r.d, "");
            report.metric(format!("capsule Ca = {ca}, λ = {lam}: θ"), r.theta, "deg");
            report.check_le(
                format!(
                    "capsule Ca = {ca}, λ = {lam}: steady (D's spread over the last quarter / D)"
                ),
                r.spread,
                0.02,
            );
        }
        if quick {
            continue;
        }
        let get = |l: f64| {
            res.iter()
                .find(|(x, _)| *x == l)
                .map(|(_, r)| (r.d, r.theta))
        };
        let (Some(d02), Some(d1), Some(d5)) = (get(0.2), get(1.0), get(5.0)) else {
            continue;
        };
        for (lam, v) in [(0.2, d02), (5.0, d5)] {
            report.check_rel(
                format!("capsule Ca = {ca}: D(λ = {lam}) against D(λ = 1) (first order in Ca: independent of λ)"),
                v.0,
                d1.0,
                0.10,
            );
            if ca > 0.03 {
                report.last_informational(
                    "at the larger Ca the O(Ca²) dependence on λ is no longer small; shown",
                );
            }
        }
        report.check_ge(
            format!("capsule Ca = {ca}: θ(λ = 0.2) − θ(λ = 1) (inclination falls with λ)"),
            d02.1 - d1.1,
            0.0,
        );
        report.check_ge(
            format!("capsule Ca = {ca}: θ(λ = 1) − θ(λ = 5) (inclination falls with λ)"),
            d1.1 - d5.1,
            0.0,
        );
    }
    if !quick {
        // The default scheme against the full solve over the first 200 steps (the transient,
        // where the semi-implicit lag shows).
        let a = capsule_run(0.05, 5.0, "semi-implicit", 200, dt, &[])?;
        let b = capsule_run(0.05, 5.0, "gmres", 200, dt, &[])?;
        let da = a.d_t.last().copied().unwrap_or(f64::NAN);
        let db = b.d_t.last().copied().unwrap_or(f64::NAN);
        report.check_rel(
            "capsule Ca = 0.05, λ = 5, t = 1.6: D semi-implicit against GMRES",
            da,
            db,
            0.02,
        );
        report
            .last_informational("the default scheme's transient lag against the full solve, shown");
        rows.push(vec![
            "0.05".into(),
            "5 (t = 1.6)".into(),
            format!("semi {da:.4} / GMRES {db:.4}"),
            String::new(),
            String::new(),
            String::new(),
            format!("{:.0} / {:.0}", a.wall, b.wall),
        ]);
    }
    report.tables.push(Table {
        title: format!(
            "Spherical capsule in shear (radius 1, 500 vertices, 32³ in an 8³ box, walls at ±4: γ̇ = 1, Re = 0.1, explicit IB, Δt = {dt}, {steps} steps; k_s = µγ̇a/Ca, bending 0.02 k_s), semi-implicit contrast; D and θ averaged over the last quarter"
        ),
        header: vec![
            "Ca".into(),
            "λ".into(),
            "D".into(),
            "D/Ca".into(),
            "θ (deg)".into(),
            "spread of D / D".into(),
            "wall s".into(),
        ],
        rows,
    });
    report.plots.push(Plot {
        title: "Capsule in shear: Taylor deformation".into(),
        x_label: "γ̇ t".into(),
        y_label: "D".into(),
        log_x: false,
        log_y: false,
        series: plot,
    });
    report.notes.push(
        "Capsule: no published number is compared. The boundary-integral results of Foessel, \
         Walter, Salsac & Barthès-Biesel (J. Fluid Mech. 672, 2011) for λ = 0.2, 1, 5 are not in \
         the repository's reference data (../shared/data), and values quoted from memory would \
         be neither checkable nor citable; the criteria are the small-deformation theory's \
         (Barthès-Biesel & Rallison 1981): D independent of λ at first order in Ca, the \
         inclination falling with λ. The membrane is the spring network of the capsule case \
         (its small-strain Poisson ratio differs from a neo-Hookean sheet's), the box confines \
         the capsule (2a/L = 0.25) and Re = 0.1, so D/Ca is shown, not compared with 25/4."
            .into(),
    );
    Ok(())
}

/// Young cells of Tran-Son-Tay et al. (1984), Table I: (γ̇, f, SD) in 1/s and rad/s.
pub(crate) const TST_YOUNG: [(f64, f64, f64); 3] =
    [(28.6, 6.22, 0.31), (42.9, 9.42, 0.57), (57.1, 12.7, 0.57)];
/// A plot of tank-treading frequency against shear rate with Tran-Son-Tay's young cells.
pub(crate) fn frequency_plot(title: &str, mut series: Vec<Series>) -> Plot {
    series.push(tst_young_series());
    Plot {
        title: title.into(),
        x_label: "γ̇ (1/s)".into(),
        y_label: "f (rad/s)".into(),
        log_x: false,
        log_y: false,
        series,
    }
}

/// Tran-Son-Tay's young cells as a plot series with their SD bars.
pub(crate) fn tst_young_series() -> Series {
    Series::error_bars(
        "Tran-Son-Tay 1984 (young)",
        TST_YOUNG.iter().map(|v| v.0).collect(),
        TST_YOUNG.iter().map(|v| v.1).collect(),
        TST_YOUNG.iter().map(|v| v.1 - v.2).collect(),
        TST_YOUNG.iter().map(|v| v.1 + v.2).collect(),
    )
}

/// The 60³ grid's frequency error at λ = 1 (tank-treading report, γ̇ = 20 1/s: 4.888 on
/// 60³ against the three-grid limit 4.780).
pub(crate) const GRID_ERROR_60: f64 = 0.023;
/// The λ sweep about Keller–Skalak's critical λ_c: (λ/λ_c, whether the cell must tumble).
/// The factor-2 points were the first report's (then on 40³, 1.2 s; both passed); 0.8 and
/// 1.25 were added after it, and the sweep moved to the grid λ_c is computed on, with the
/// criteria set before these runs.
const SWEEP: [(f64, bool); 4] = [(0.5, false), (0.8, false), (1.25, true), (2.0, true)];
/// Length of each sweep run (s): near λ_c the tumbling period grows; by Keller–Skalak's
/// rates for the simulated shape a half-turn takes 1.04 s at 1.25 λ_c and 0.65 s at 2 λ_c.
const SWEEP_TIME: f64 = 1.6;
/// The cytoplasm of the runs in the 35 cP medium.
pub(crate) const INTERIOR: &str = "cells.0.interior_viscosity=\"10 cP\"";
/// λ = 10/35.
const LAMBDA_RBC: f64 = 10.0 / 35.0;

/// KS critical λ for the ellipsoid `a`: the smallest λ at which the steady inclination is
/// lost (bisection on [0.3, 100]).
fn ks_critical_lambda(a: [f64; 3], gd: f64) -> f64 {
    let s = KsShape::new(a[0], a[1], a[2]);
    let tt = |l: f64| s.steady(gd, l).is_some();
    let (mut lo, mut hi) = (LAMBDA_RBC, 100.0);
    if !tt(lo) || tt(hi) {
        return f64::NAN;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if tt(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

fn rbc_section(report: &mut Report) -> Result<(), String> {
    let res = Resolution {
        cells: 60,
        vertices: 1000,
        dt: 1e-4,
    };
    let mut rows = Vec::new();
    let mut main_axes = None;
    let mut f_sim = Vec::new();
    for (i, &(gd, f_exp, sd)) in TST_YOUNG.iter().enumerate() {
        let holdout = i == 2;
        let r = run_rate(gd, res, 2.5, 5.0, &[INTERIOR])?;
        let tag = if holdout {
            format!("hold-out γ̇ = {gd} 1/s")
        } else {
            format!("γ̇ = {gd} 1/s")
        };
        report.check_abs(
            format!("RBC λ = 0.29, {tag}: tank-treading frequency against Tran-Son-Tay 1984 (SD + 60³ resolution error)"),
            r.frequency,
            f_exp,
            sd + GRID_ERROR_60 * f_exp,
        );
        let (ks_theta, ks_nu) = r.ks[1];
        report.check_abs(
            format!("RBC λ = 0.29, {tag}: θ̄ against Keller–Skalak at λ = 0.29 for the simulated ellipsoid (deg)"),
            r.theta_mean,
            ks_theta,
            2.0,
        );
        report.check_rel(
            format!("RBC λ = 0.29, {tag}: f against Keller–Skalak's |ν*| at λ = 0.29 (20 %)"),
            r.frequency,
            ks_nu,
            0.20,
        );
        if i == 0 {
            main_axes = Some(r.axes);
        }
        f_sim.push((gd, r.frequency));
        rows.push(vec![
            format!("{gd}{}", if holdout { " (hold-out)" } else { "" }),
            format!("{:.3} ± {:.3}", r.frequency, 0.5 * r.frequency_spread),
            format!("{f_exp} ± {sd}"),
            format!("{:.2}", r.theta_mean),
            format!("{ks_theta:.2} / {ks_nu:.3}"),
            format!("{:.2}, {:.2}, {:.2}", r.axes[0], r.axes[1], r.axes[2]),
            format!("{:.1e}, {:.1e}", r.drift[0], r.drift[1]),
            format!("{} / {:.0}", r.steps, r.wall),
        ]);
    }
    report.notes.push(
        "Red cell: the model's membrane is purely elastic. Tran-Son-Tay et al. derived a \
         membrane viscosity from these very data: in their Keller–Skalak energy balance (Table \
         III, ../shared/data/tran_son_tay1984_table3_energetics.csv) the membrane dissipates \
         80 % of the outer fluid's work at 28.6 1/s and the 10 cP cytoplasm the other 20 %. \
         A cell without that dissipation must tank-tread faster than the rheoscope cells (the \
         first run of this report: +41–43 %, while within 12–15 % of Keller–Skalak's ν* at \
         λ = 0.29 for its own ellipsoid); matching the frequencies needs a membrane viscosity. \
         This report's red cell keeps the purely elastic membrane; `cellflow validate \
         membrane-viscosity` runs the same cells with a viscous membrane \
         ([cells.membrane] shear_viscosity) at Tran-Son-Tay's own value."
            .into(),
    );
    report.tables.push(Table {
        title: "Red cell at λ = 0.29 (10 cP cytoplasm, 35 cP medium), 60³ / 1000 vertices, Δt = 1e-4 s, semi-implicit contrast, against Tran-Son-Tay et al. 1984 (Table I, young cells) and Keller–Skalak at λ = 0.29".into(),
        header: vec![
            "γ̇ (1/s)".into(),
            "f (rad/s) ± half marker spread".into(),
            "TST f ± SD".into(),
            "θ̄ (deg)".into(),
            "KS λ=0.29: θ* / ν*".into(),
            "a1, a2, a3 (µm)".into(),
            "max |ΔV/V|, |ΔA/A|".into(),
            "steps / wall s".into(),
        ],
        rows,
    });
    report.plots.push(frequency_plot(
        "Red cell at λ = 0.29: tank-treading frequency",
        vec![Series::points(
            "cellflow, λ = 0.29",
            f_sim.iter().map(|v| v.0).collect(),
            f_sim.iter().map(|v| v.1).collect(),
        )],
    ));
    // Section 6: the transition, around KS's λ_c for the simulated ellipsoid at 28.6 1/s.
    let Some(axes) = main_axes else {
        return Ok(());
    };
    let gd = TST_YOUNG[0].0;
    let lc = ks_critical_lambda(axes, gd);
    report.metric(
        "Keller–Skalak critical λ for the simulated ellipsoid (28.6 1/s)",
        lc,
        "",
    );
    if !lc.is_finite() {
        report.check_le(
            "Keller–Skalak critical λ found for the simulated ellipsoid",
            1.0,
            0.0,
        );
        return Ok(());
    }
    let mut sweep_plot = Vec::new();
    let mut rows = Vec::new();
    for (factor, tumbles) in SWEEP {
        let lam = factor * lc;
        let ov = format!("cells.0.viscosity_ratio={lam}");
        let r = run_rate(gd, res, 100.0, SWEEP_TIME, &[ov.as_str()])?;
        let th = &r.trace.theta;
        let fall = th.first().copied().unwrap_or(0.0) - th.last().copied().unwrap_or(0.0);
        let half_turns = fall / PI;
        if tumbles {
            report.check_ge(
                format!("λ = {factor} λ_c = {lam:.2}: the cell tumbles (θ falls by π or more in {SWEEP_TIME} s: half-turns)"),
                half_turns,
                1.0,
            );
        } else {
            report.check_le(
                format!("λ = {factor} λ_c = {lam:.2}: the cell tank-treads (θ falls by less than π/2 in {SWEEP_TIME} s: half-turns)"),
                half_turns,
                0.5,
            );
        }
        rows.push(vec![
            format!("{factor} λ_c = {lam:.3}"),
            format!("{half_turns:.2}"),
            format!("{:.2}", r.theta_mean),
            format!("{:.2}", r.frequency),
            format!("{} / {:.0}", r.steps, r.wall),
        ]);
        sweep_plot.push(Series::line(
            format!("λ = {lam:.2}"),
            r.trace.t.clone(),
            r.trace.theta.iter().map(|v| v.to_degrees()).collect(),
        ));
    }
    report.plots.push(Plot {
        title: "Tank-treading to tumbling: inclination θ(t) about Keller–Skalak's λ_c".into(),
        x_label: "t (s)".into(),
        y_label: "θ (deg)".into(),
        log_x: false,
        log_y: false,
        series: sweep_plot,
    });
    report.tables.push(Table {
        title: format!(
            "Tank-treading to tumbling: Keller–Skalak's λ_c = {lc:.3} for the ellipsoid of the λ = 0.29 run at {gd} 1/s (a1, a2, a3 = {:.2}, {:.2}, {:.2} µm); runs at 0.5, 0.8, 1.25 and 2 λ_c on the same 60³ / 1000 vertices, {SWEEP_TIME} s",
            axes[0], axes[1], axes[2]
        ),
        header: vec![
            "λ".into(),
            "half-turns of θ (θ(0) − θ(end))/π".into(),
            "θ̄ (deg)".into(),
            "marker f (rad/s)".into(),
            "steps / wall s".into(),
        ],
        rows,
    });
    report.notes.push(
        "Transition: the rheoscope thresholds in ../shared/data/tt_tb_threshold_stress.csv \
         (Fischer & Korzeniewski 2013; Abkarian, Faivre & Viallat 2007) are the shear stresses \
         (0.05–0.9 Pa) below which cells of λ ≈ 0.1–0.6 tumble because of their membrane's \
         shape memory, which Keller–Skalak's fixed-shape theory lacks; these runs are at \
         µγ̇ = 1.0 Pa and above, and the transition they locate is Keller–Skalak's in λ. The \
         data do not apply and are not compared."
            .into(),
    );
    Ok(())
}

/// The report (module docs).
pub fn viscosity_contrast(quick: bool) -> Result<Report, String> {
    let start = std::time::Instant::now();
    let mut report = Report::new(
        "viscosity-contrast",
        "Viscosity contrast: manufactured solutions, sharp layer, capsule at λ = 0.2, 1, 5, the red cell at λ = 0.29 vs Tran-Son-Tay, the transition to tumbling",
        quick,
    );
    report.case = json!({
        "capsule": "cases/capsule-shear.toml with fluid.reynolds = 0.1, coupling.scheme = ib, 500 vertices",
        "rbc": "cases/tank-treading.toml with cells.0.interior_viscosity = 10 cP (λ = 0.29)",
        "contrast": "semi-implicit (default) unless stated",
    });
    report.notes.push(
        "Every criterion and tolerance was set before the runs it judges; the capsule and \
         red-cell set-ups are those of the shipped case files with the stated overrides, \
         nothing tuned on these results. Changed after the first quick run (and stated): the \
         sharp layer's off-node interface was a fixed y_i = 0.53, whose distance to the nearest \
         node differs from grid to grid (errors 4.7e-2, 2.1e-3, 2.1e-3 on 16, 32, 64: no order \
         can be read), and is now a fixed fraction of a cell, y_i = 0.5 + 0.37 h; the time-step \
         ladders start at t/16 instead of t/8 (backward Euler was pre-asymptotic there: 0.84). \
         Changed after the first full run (and stated): the transition sweep had two points \
         (λ_c/2 and 2λ_c, on 40³ for 1.2 s; both passed) and now has four (0.5, 0.8, 1.25, \
         2 λ_c) on the 60³ grid whose run gave λ_c, for 1.6 s, the criteria set before these \
         runs; and the red cell's membrane-viscosity note (below) was written after that run. \
         No tolerance was changed."
            .into(),
    );
    mms_section(&mut report, quick)?;
    time_section(&mut report, quick)?;
    layer_section(&mut report, quick)?;
    capsule_section(&mut report, quick)?;
    if !quick {
        rbc_section(&mut report)?;
    }
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}
