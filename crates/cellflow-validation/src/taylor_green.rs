//! Taylor–Green vortex: the fluid solver's accuracy check (paper §4.1, Table 1).
//!
//! On `[0, 2π]²`, periodic, `ν = 1/Re`:
//! `u = −cos x sin y e^{−2t/Re}`, `v = sin x cos y e^{−2t/Re}`,
//! `p = −¼(cos 2x + cos 2y) e^{−4t/Re}`, an exact solution of Navier–Stokes.
//! Each component is initialised at its own staggered faces, the pressure at the centres.
//!
//! Error norm (the paper does not state its own):
//! `E = sqrt( (Σ_{x-faces} (u − u_e)² + Σ_{y-faces} (v − v_e)²) / N_cells )`, i.e. the RMS
//! over cells of the pointwise error vector `|u − u_e|` — `sqrt(mean |u − u_e|²)`.
//!
//! Time step: `Δt = C h / |u|_max(0)` with `C` = 0.5, shortened to land exactly on `t = 2`.

use std::f64::consts::PI;
use std::time::Instant;

use cellflow_core::fluid::{
    AdvectionScheme, FluidBoundaries, FluidParams, FluidSolver, FluidState, PressureUpdate,
};
use cellflow_core::grid::{Center, FaceX, FaceY, Grid, Topology};
use cellflow_core::{Real, SolveError};
use serde::Serialize;

use crate::report::{fitted_order, pairwise_orders, Plot, Report, Series, Table};

/// One Taylor–Green run.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TgCase {
    /// Cells per side.
    pub m: usize,
    /// Reynolds number.
    pub reynolds: Real,
    /// Final time.
    pub t_end: Real,
    /// Number of time steps (`Δt = t_end / steps`).
    pub steps: usize,
    /// Advection scheme.
    pub advection: AdvectionScheme,
    /// Cells along z: 1 = flat (2D), more = periodic z with a uniform field.
    pub nz: usize,
    /// Uniform background velocity `U₀` (Galilean-translated vortex): the exact solution is
    /// `U₀ + u_TG(x − U₀t, t)`, whose advection term is not a gradient.
    pub background: [Real; 2],
    /// Rotational pressure update instead of the standard one.
    pub rotational: bool,
}

impl TgCase {
    /// The case with `Δt = C h / |u|_max` (`C = cfl`), rounded to land on `t_end`.
    pub fn with_cfl(
        m: usize,
        reynolds: Real,
        t_end: Real,
        cfl: Real,
        advection: AdvectionScheme,
    ) -> Self {
        let h = 2.0 * PI / m as Real;
        let steps = (t_end / (cfl * h)).ceil() as usize;
        TgCase {
            m,
            reynolds,
            t_end,
            steps,
            advection,
            nz: 1,
            background: [0.0; 2],
            rotational: false,
        }
    }
}

/// What a run measured.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TgResult {
    /// The case.
    pub case: TgCase,
    /// Grid spacing.
    pub h: Real,
    /// Time step.
    pub dt: Real,
    /// RMS velocity error at `t_end` (see the module docs).
    pub l2_error: Real,
    /// Largest `max |D u|` over the run.
    pub max_divergence: Real,
    /// Kinetic energy at `t_end` relative to the exact value, minus 1.
    pub energy_error: Real,
    /// RMS error of the pressure at `t_end` (both fields with their mean removed).
    pub pressure_error: Real,
    /// Wall time, seconds.
    pub wall_seconds: Real,
}

/// The exact velocity at time `t` (no background flow).
pub fn exact_velocity(x: Real, y: Real, t: Real, re: Real) -> (Real, Real) {
    let d = (-2.0 * t / re).exp();
    (-x.cos() * y.sin() * d, x.sin() * y.cos() * d)
}

/// The exact velocity of the vortex translated by the background velocity `b`.
pub fn exact_translated(x: Real, y: Real, t: Real, re: Real, b: [Real; 2]) -> (Real, Real) {
    let (u, v) = exact_velocity(x - b[0] * t, y - b[1] * t, t, re);
    (u + b[0], v + b[1])
}

/// Builds the grid, the solver and the initial state of a case.
fn setup(case: &TgCase) -> Result<(Grid, FluidSolver, FluidState), SolveError> {
    let m = case.m;
    let l = 2.0 * PI;
    let tz = if case.nz == 1 {
        Topology::Flat
    } else {
        Topology::Periodic
    };
    let lz = if case.nz == 1 {
        1.0
    } else {
        l * case.nz as Real / m as Real
    };
    let grid = Grid::new(
        [m, m, case.nz],
        [l, l, lz],
        [0.0; 3],
        [Topology::Periodic, Topology::Periodic, tz],
    )
    .map_err(|e| SolveError::Size(e.to_string()))?;
    let params = FluidParams {
        reynolds: case.reynolds,
        advection: case.advection,
        pressure: if case.rotational {
            PressureUpdate::Rotational
        } else {
            PressureUpdate::Standard
        },
        ..Default::default()
    };
    let solver = FluidSolver::new(grid.clone(), FluidBoundaries::no_slip(&grid), params)
        .map_err(|e| SolveError::Size(e.to_string()))?;
    let (re, b) = (case.reynolds, case.background);
    let mut s = FluidState::at_rest(&grid);
    s.u.x
        .fill_with(&grid, |p| exact_translated(p.x, p.y, 0.0, re, b).0);
    s.u.y
        .fill_with(&grid, |p| exact_translated(p.x, p.y, 0.0, re, b).1);
    s.p.fill_with(&grid, |p| -0.25 * ((2.0 * p.x).cos() + (2.0 * p.y).cos()));
    solver.prepare(&mut s);
    Ok((grid, solver, s))
}

/// Runs one case.
pub fn run(case: TgCase) -> Result<TgResult, SolveError> {
    let (grid, mut solver, mut s) = setup(&case)?;
    let (re, b) = (case.reynolds, case.background);
    let dt = case.t_end / case.steps as Real;
    let start = Instant::now();
    let mut max_div: Real = 0.0;
    let mut ke = 0.0;
    for _ in 0..case.steps {
        let st = solver.step(&mut s, None, dt)?;
        max_div = max_div.max(st.max_divergence);
        ke = st.kinetic_energy;
    }
    let t = s.time;
    let mut sum = 0.0;
    s.u.x.for_each_interior(|i, j, k, v| {
        let p = grid.position::<FaceX>(i, j, k);
        sum += (v - exact_translated(p.x, p.y, t, re, b).0).powi(2);
    });
    s.u.y.for_each_interior(|i, j, k, v| {
        let p = grid.position::<FaceY>(i, j, k);
        sum += (v - exact_translated(p.x, p.y, t, re, b).1).powi(2);
    });
    let l2 = (sum / grid.num_cells() as Real).sqrt();
    // Pressure at the centres against −¼(cos 2ξ + cos 2η) e^{−4t/Re}, ξ = x − b_x t (mean-free),
    // at t − Δt/2: the incremental projection's pⁿ⁺¹ approximates the pressure at the half step.
    let tp = t - 0.5 * dt;
    let mut pv = vec![];
    s.p.for_each_interior(|i, j, k, v| {
        let q = grid.position::<Center>(i, j, k);
        let (xi, eta) = (q.x - b[0] * tp, q.y - b[1] * tp);
        pv.push((
            v,
            -0.25 * ((2.0 * xi).cos() + (2.0 * eta).cos()) * (-4.0 * tp / re).exp(),
        ));
    });
    let n = pv.len() as Real;
    let (mn, me) = pv
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    let pressure_error = (pv
        .iter()
        .map(|p| ((p.0 - mn) - (p.1 - me)).powi(2))
        .sum::<Real>()
        / n)
        .sqrt();
    // Exact energy: ½ ∫ |u_e|² = ½ V (|U₀|² + ½ e^{−4t/Re}).
    let volume: Real = grid.lengths().iter().product();
    let ke_exact = 0.5 * volume * (b[0] * b[0] + b[1] * b[1] + 0.5 * (-4.0 * t / re).exp());
    Ok(TgResult {
        case,
        h: grid.h()[0],
        dt,
        l2_error: l2,
        max_divergence: max_div,
        energy_error: ke / ke_exact - 1.0,
        pressure_error,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}

/// Paper Table 1 (`validation/data/hao2014_table1_fluid_solver_accuracy.csv`): `(M, Re=10, Re=20)`.
pub const PAPER_TABLE1: [(usize, Real, Real); 5] = [
    (20, 1.09e-1, 1.21e-1),
    (40, 3.39e-2, 3.70e-2),
    (80, 1.01e-2, 1.05e-2),
    (160, 2.75e-3, 2.83e-3),
    (320, 7.11e-4, 7.26e-4),
];

fn err(e: SolveError) -> String {
    format!("Taylor–Green run failed: {e}")
}

/// `cellflow validate taylor-green`.
pub fn taylor_green(quick: bool) -> Result<Report, String> {
    let t0 = Instant::now();
    let mut rep = Report::new(
        "taylor-green",
        "2D Taylor–Green vortex: fluid solver accuracy (paper §4.1, Table 1)",
        quick,
    );
    let ms: Vec<usize> = if quick {
        vec![16, 32, 64]
    } else {
        PAPER_TABLE1.iter().map(|r| r.0).collect()
    };
    let cfl = 0.5;
    let t_end = 2.0;
    rep.notes.push(
        "Error norm: E = sqrt((Σ_x-faces (u−u_e)² + Σ_y-faces (v−v_e)²)/N_cells), the RMS over cells of |u − u_e| at t = 2; \
         each component sampled at its own MAC faces. The paper does not state its norm."
            .into(),
    );
    rep.notes.push(format!(
        "Time step Δt = {cfl} h/|u|_max(0), shortened to land on t = 2; Crank–Nicolson viscosity; initial pressure exact."
    ));
    let mut plots_series = vec![];
    let mut case_json =
        serde_json::json!({"domain": "[0,2π]² periodic", "t_end": t_end, "cfl": cfl, "runs": []});
    for (ri, re) in [10.0, 20.0].into_iter().enumerate() {
        for scheme in [AdvectionScheme::AdamsBashforth2, AdvectionScheme::Euler] {
            let results: Vec<TgResult> = ms
                .iter()
                .map(|&m| run(TgCase::with_cfl(m, re, t_end, cfl, scheme)))
                .collect::<Result<_, _>>()
                .map_err(err)?;
            let h: Vec<Real> = results.iter().map(|r| r.h).collect();
            let e: Vec<Real> = results.iter().map(|r| r.l2_error).collect();
            let orders = pairwise_orders(&h, &e);
            let sname = scheme_name(scheme);
            let mut rows = vec![];
            for (i, r) in results.iter().enumerate() {
                let paper = PAPER_TABLE1.iter().find(|p| p.0 == r.case.m).map(|p| {
                    if ri == 0 {
                        p.1
                    } else {
                        p.2
                    }
                });
                rows.push(vec![
                    r.case.m.to_string(),
                    format!("{:.4e}", r.h),
                    format!("{:.4e}", r.dt),
                    format!("{:.3e}", r.l2_error),
                    if i == 0 {
                        "–".into()
                    } else {
                        format!("{:.3}", orders[i - 1])
                    },
                    paper
                        .map(|p| format!("{p:.2e}"))
                        .unwrap_or_else(|| "–".into()),
                    format!("{:.1e}", r.max_divergence),
                    format!("{:.2}", r.wall_seconds),
                ]);
                rep.metric(format!("E Re={re} {sname} M={}", r.case.m), r.l2_error, "-");
                if scheme == AdvectionScheme::AdamsBashforth2 {
                    if let Some(p) = paper {
                        rep.check_le(format!("E ≤ paper, Re={re}, M={}", r.case.m), r.l2_error, p);
                    }
                }
                rep.check_le(
                    format!("max|div u| Re={re} {sname} M={}", r.case.m),
                    r.max_divergence,
                    1e-10,
                );
                if let Some(a) = case_json["runs"].as_array_mut() {
                    a.push(serde_json::to_value(r).unwrap_or_default());
                }
            }
            let last = *orders.last().unwrap_or(&0.0);
            rep.check_ge(
                format!("order at finest pair, Re={re}, {sname}"),
                last,
                1.95,
            );
            rep.metric(
                format!("fitted order Re={re} {sname}"),
                fitted_order(&h, &e),
                "-",
            );
            rep.tables.push(Table {
                title: format!("Spatial convergence, Re = {re}, advection {sname}"),
                header: [
                    "M",
                    "h",
                    "Δt",
                    "E",
                    "order",
                    "paper E",
                    "max|div u|",
                    "wall s",
                ]
                .map(String::from)
                .to_vec(),
                rows,
            });
            if scheme == AdvectionScheme::AdamsBashforth2 {
                plots_series.push(Series::points(
                    format!("cellflow Re={re}"),
                    h.clone(),
                    e.clone(),
                ));
                let ph: Vec<Real> = PAPER_TABLE1
                    .iter()
                    .map(|p| 2.0 * PI / p.0 as Real)
                    .collect();
                let pe: Vec<Real> = PAPER_TABLE1
                    .iter()
                    .map(|p| if ri == 0 { p.1 } else { p.2 })
                    .collect();
                plots_series.push(Series::line(format!("paper Re={re}"), ph, pe));
            }
        }
    }
    let hh: Vec<Real> = ms.iter().map(|&m| 2.0 * PI / m as Real).collect();
    let c = plots_series[0].y[0] / hh[0].powi(2);
    plots_series.push(Series::line(
        "slope 2",
        hh.clone(),
        hh.iter().map(|h| c * h * h).collect(),
    ));
    rep.plots.push(Plot {
        title: "Spatial convergence (t = 2)".into(),
        x_label: "h".into(),
        y_label: "RMS velocity error".into(),
        log_x: true,
        log_y: true,
        series: plots_series,
    });

    // Time-order study on the translated vortex (U₀ = (1, ½)), whose advection term is not a
    // gradient: fixed grid, Δt halved, error against a run with Δt/16 on the same grid, so that
    // the spatial error cancels.
    let mt = if quick { 32 } else { 128 };
    let nsteps: Vec<usize> = if quick {
        vec![40, 80, 160, 320]
    } else {
        vec![80, 160, 320, 640]
    };
    let bg = [1.0, 0.5];
    let mut tseries = vec![];
    let mut trows = vec![];
    for scheme in [AdvectionScheme::AdamsBashforth2, AdvectionScheme::Euler] {
        let reference = run_steps(
            mt,
            10.0,
            t_end,
            nsteps.last().copied().unwrap_or(80) * 16,
            scheme,
            bg,
        )
        .map_err(err)?;
        let mut dts = vec![];
        let mut es = vec![];
        for &n in &nsteps {
            let r = run_steps(mt, 10.0, t_end, n, scheme, bg).map_err(err)?;
            dts.push(t_end / n as Real);
            es.push(diff_fields(&r, &reference));
        }
        let orders = pairwise_orders(&dts, &es);
        let sname = scheme_name(scheme);
        for (i, (dt, e)) in dts.iter().zip(&es).enumerate() {
            trows.push(vec![
                sname.to_string(),
                format!("{dt:.4e}"),
                format!("{e:.3e}"),
                if i == 0 {
                    "–".into()
                } else {
                    format!("{:.3}", orders[i - 1])
                },
            ]);
        }
        let last = *orders.last().unwrap_or(&0.0);
        rep.metric(
            format!("time order {sname} (translated vortex, M={mt}, Re=10)"),
            last,
            "-",
        );
        match scheme {
            AdvectionScheme::AdamsBashforth2 => {
                rep.check_ge(format!("time order at finest pair, {sname}"), last, 1.8)
            }
            _ => rep.check_abs(
                format!("time order at finest pair, {sname}"),
                last,
                1.0,
                0.15,
            ),
        };
        tseries.push(Series::points(sname.to_string(), dts.clone(), es.clone()));
    }
    rep.tables.push(Table {
        title: format!("Time convergence, translated vortex U₀ = (1, ½), M = {mt}, Re = 10, error against Δt/16 on the same grid"),
        header: ["advection", "Δt", "E(Δt)", "order"].map(String::from).to_vec(),
        rows: trows,
    });
    rep.notes.push(
        "For the plain Taylor–Green vortex u·∇u is a pure gradient balanced by the pressure, so lagging it in time is \
         absorbed by the projection and both advection schemes give identical velocities (see the spatial tables). The time \
         study therefore uses the vortex translated by a uniform U₀ = (1, ½), whose advection term U₀·∇u is not a gradient: \
         there the paper's explicit (Euler) advection is first order and Adams–Bashforth 2 second order; AB2 is the default."
            .into(),
    );
    // Spatial check of the advection discretisation on the translated vortex.
    let mut arows = vec![];
    let (mut ah, mut ae) = (vec![], vec![]);
    for &m in &ms {
        let r = run(TgCase {
            background: bg,
            ..TgCase::with_cfl(m, 10.0, t_end, cfl / 1.5, AdvectionScheme::AdamsBashforth2)
        })
        .map_err(err)?;
        ah.push(r.h);
        ae.push(r.l2_error);
        arows.push(vec![
            m.to_string(),
            format!("{:.4e}", r.dt),
            format!("{:.3e}", r.l2_error),
        ]);
    }
    let ao = *pairwise_orders(&ah, &ae).last().unwrap_or(&0.0);
    rep.check_ge("order at finest pair, translated vortex, AB2", ao, 1.9);
    rep.tables.push(Table {
        title: "Spatial convergence, translated vortex U₀ = (1, ½), Re = 10, AB2".into(),
        header: ["M", "Δt", "E"].map(String::from).to_vec(),
        rows: arows,
    });
    rep.plots.push(Plot {
        title: format!("Time convergence (translated vortex, M = {mt})"),
        x_label: "Δt".into(),
        y_label: "error vs Δt/16 run".into(),
        log_x: true,
        log_y: true,
        series: tseries,
    });

    // Pressure update variants on the translated vortex. On a periodic box the variant
    // changes only the pressure (the extra term −(ν/2)∇(D u#) is a gradient and is projected
    // out of the velocity), so both the velocity and the pressure errors are reported.
    let mut rrows = vec![];
    for rotational in [false, true] {
        let (mut hh, mut eu, mut ep) = (vec![], vec![], vec![]);
        for &m in &ms {
            let r = run(TgCase {
                background: bg,
                rotational,
                ..TgCase::with_cfl(m, 10.0, t_end, cfl / 1.5, AdvectionScheme::AdamsBashforth2)
            })
            .map_err(err)?;
            hh.push(r.h);
            eu.push(r.l2_error);
            ep.push(r.pressure_error);
            rrows.push(vec![
                if rotational { "rotational" } else { "standard" }.to_string(),
                m.to_string(),
                format!("{:.3e}", r.l2_error),
                format!("{:.3e}", r.pressure_error),
            ]);
        }
        let name = if rotational { "rotational" } else { "standard" };
        let ou = *pairwise_orders(&hh, &eu).last().unwrap_or(&0.0);
        let op = *pairwise_orders(&hh, &ep).last().unwrap_or(&0.0);
        rep.check_ge(
            format!("velocity order at finest pair, translated vortex, {name} pressure update"),
            ou,
            1.9,
        );
        rep.metric(
            format!("pressure order at finest pair, translated vortex, {name}"),
            op,
            "-",
        );
        rep.check_ge(
            format!("pressure order at finest pair, translated vortex, {name} pressure update"),
            op,
            1.9,
        );
    }
    rep.tables.push(Table {
        title: "Pressure update variants, translated vortex, Re = 10, AB2 (pressure error: RMS, means removed)".into(),
        header: ["update", "M", "E velocity", "E pressure"].map(String::from).to_vec(),
        rows: rrows,
    });

    // The same field through 3D (uniform in z, periodic, 4 cells).
    let m3 = if quick { 32 } else { 64 };
    let base = TgCase::with_cfl(m3, 10.0, t_end, cfl, AdvectionScheme::AdamsBashforth2);
    let r2 = run(base).map_err(err)?;
    let r3 = run(TgCase { nz: 4, ..base }).map_err(err)?;
    let rel = (r3.l2_error - r2.l2_error).abs() / r2.l2_error;
    rep.metric(format!("E 2D (flat z), M={m3}"), r2.l2_error, "-");
    rep.metric(format!("E 3D (periodic z, nz=4), M={m3}"), r3.l2_error, "-");
    rep.check_le(
        "3D run equals 2D run (relative difference of E)",
        rel,
        1e-10,
    );
    case_json["three_d_check"] =
        serde_json::json!({"m": m3, "nz": 4, "e2d": r2.l2_error, "e3d": r3.l2_error});
    rep.case = case_json;
    rep.wall_seconds = t0.elapsed().as_secs_f64();
    Ok(rep)
}

fn scheme_name(s: AdvectionScheme) -> &'static str {
    match s {
        AdvectionScheme::AdamsBashforth2 => "AB2",
        AdvectionScheme::Euler => "Euler",
        AdvectionScheme::Stokes => "Stokes",
    }
}

/// Final velocity of a run with a given number of steps (for the time-order study).
fn run_steps(
    m: usize,
    re: Real,
    t_end: Real,
    steps: usize,
    scheme: AdvectionScheme,
    b: [Real; 2],
) -> Result<Vec<Real>, SolveError> {
    let case = TgCase {
        m,
        reynolds: re,
        t_end,
        steps,
        advection: scheme,
        nz: 1,
        background: b,
        rotational: false,
    };
    let (_, mut solver, mut s) = setup(&case)?;
    let dt = t_end / steps as Real;
    for _ in 0..steps {
        solver.step(&mut s, None, dt)?;
    }
    let mut v = vec![];
    s.u.x.for_each_interior(|_, _, _, x| v.push(x));
    s.u.y.for_each_interior(|_, _, _, x| v.push(x));
    Ok(v)
}

fn diff_fields(a: &[Real], b: &[Real]) -> Real {
    let n = a.len() as Real / 2.0; // cells
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<Real>() / n).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taylor_green_quick_passes_every_criterion() {
        let rep = taylor_green(true).unwrap();
        let fails: Vec<String> = rep
            .failures()
            .iter()
            .map(|c| format!("{}: {} vs {}", c.name, c.measured, c.reference))
            .collect();
        assert!(
            rep.passed(),
            "failed criteria: {fails:#?}\n{}",
            rep.markdown()
        );
    }

    /// Regression: the rotational run was once built with the standard pressure update, so
    /// the check of the rotational form compared a scheme with itself. The two variants must
    /// give the same velocity on a periodic box but different pressures.
    #[test]
    fn rotational_pressure_update_is_applied() {
        let base = TgCase {
            background: [1.0, 0.5],
            ..TgCase::with_cfl(16, 10.0, 0.5, 0.3, AdvectionScheme::AdamsBashforth2)
        };
        let std_ = run(base).unwrap();
        let rot = run(TgCase {
            rotational: true,
            ..base
        })
        .unwrap();
        assert!(
            (std_.l2_error - rot.l2_error).abs() <= 1e-12 * std_.l2_error,
            "{} vs {}",
            std_.l2_error,
            rot.l2_error
        );
        let d = (std_.pressure_error - rot.pressure_error).abs() / std_.pressure_error;
        assert!(
            d > 1e-3,
            "pressure errors are identical ({} vs {}): the rotational update is not applied",
            std_.pressure_error,
            rot.pressure_error
        );
    }
}
