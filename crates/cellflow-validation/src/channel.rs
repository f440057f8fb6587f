//! Exact steady channel flows and the 3D ABC decay.
//!
//! * `channel-flows`: plane Couette flow (walls at y = 0, 1 moving at ∓U) and plane
//!   Poiseuille flow (body force g between fixed walls) started from rest on a
//!   periodic × bounded × periodic grid. The steady solutions `u = U(2y − 1)` and
//!   `u = (g Re / 2) y (1 − y)` are exact on the MAC grid with the quadratic wall closure,
//!   so the final error must be at round-off level (criterion: ≤ 1e-8 of the peak).
//! * `abc-flow`: the Arnold–Beltrami–Childress flow `(sin z + cos y, sin x + cos z,
//!   sin y + cos x)` on `[0, 2π]³` is a Beltrami field (`u·∇u` is a gradient), so it decays
//!   as `e^{−t/Re}` exactly. The RMS velocity error at t = 1 must converge at second order,
//!   and the kinetic energy must follow `E₀ e^{−2t/Re}`.

use std::f64::consts::PI;
use std::time::Instant;

use cellflow_core::fluid::{FluidBoundaries, FluidParams, FluidSolver, FluidState};
use cellflow_core::grid::{Axis, FaceX, FaceY, FaceZ, Grid, Side, Topology};
use cellflow_core::{Real, Vec3};

use crate::report::{pairwise_orders, Plot, Report, Series, Table};

fn s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// `(y, u)` of the final profile, max error, peak velocity, steps.
type ChannelRun = (Vec<Real>, Vec<Real>, Real, Real, usize);

/// Runs one channel flow to steady state.
fn channel(couette: bool, ny: usize, quick: bool) -> Result<ChannelRun, String> {
    let g = Grid::new(
        [4, ny, 4],
        [1.0, 1.0, 1.0],
        [0.0; 3],
        [Topology::Periodic, Topology::Bounded, Topology::Periodic],
    )
    .map_err(s)?;
    let mut bc = FluidBoundaries::no_slip(&g);
    let re = 1.0;
    let (uw, gx) = if couette { (1.0, 0.0) } else { (0.0, 8.0) };
    if couette {
        bc.set_wall_velocity(Axis::Y, Side::Low, Vec3::new(-uw, 0.0, 0.0))
            .map_err(s)?;
        bc.set_wall_velocity(Axis::Y, Side::High, Vec3::new(uw, 0.0, 0.0))
            .map_err(s)?;
    }
    let params = FluidParams {
        reynolds: re,
        body_force: Vec3::new(gx, 0.0, 0.0),
        ..Default::default()
    };
    let mut solver = FluidSolver::new(g.clone(), bc, params).map_err(s)?;
    let mut st = FluidState::at_rest(&g);
    solver.prepare(&mut st);
    let dt = 0.01;
    // The slowest mode decays like exp(−π² t / Re); t = 4 gives e^{−39}.
    let steps = if quick { 400 } else { 800 };
    for _ in 0..steps {
        solver.step(&mut st, None, dt).map_err(s)?;
    }
    let exact = |y: Real| {
        if couette {
            uw * (2.0 * y - 1.0)
        } else {
            0.5 * gx * re * y * (1.0 - y)
        }
    };
    let mut err: Real = 0.0;
    st.u.x.for_each_interior(|i, j, k, v| {
        let p = g.position::<FaceX>(i, j, k);
        err = err.max((v - exact(p.y)).abs());
    });
    let ys: Vec<Real> = (0..ny).map(|j| g.position::<FaceX>(0, j, 0).y).collect();
    let us: Vec<Real> = (0..ny).map(|j| st.u.x.get(0, j, 0)).collect();
    let peak = if couette { uw } else { gx * re / 8.0 };
    Ok((ys, us, err, peak, steps))
}

/// `cellflow validate channel-flows`.
pub fn channel_flows(quick: bool) -> Result<Report, String> {
    let t0 = Instant::now();
    let mut rep = Report::new(
        "channel-flows",
        "Plane Couette and Poiseuille flow: exact steady profiles on the MAC grid",
        quick,
    );
    rep.notes.push(
        "Grid 4 × ny × 4, periodic × walls × periodic, Re = 1, Δt = 0.01, started from rest. Tangential walls use the quadratic \
         ghost u₋₁ = (8U_w − 6u₀ + u₁)/3, which makes linear and quadratic profiles exact discrete steady states."
            .into(),
    );
    let mut rows = vec![];
    let mut series = vec![];
    for couette in [true, false] {
        let name = if couette { "Couette" } else { "Poiseuille" };
        for ny in [8usize, 16, 32] {
            let (ys, us, err, peak, steps) = channel(couette, ny, quick)?;
            rows.push(vec![
                name.into(),
                ny.to_string(),
                steps.to_string(),
                format!("{err:.3e}"),
                format!("{:.3e}", err / peak),
            ]);
            rep.check_le(
                format!("{name} ny={ny}: max error / peak"),
                err / peak,
                1e-8,
            );
            if ny == 16 {
                series.push(Series::points(
                    format!("{name} (cellflow, ny = 16)"),
                    us.clone(),
                    ys.clone(),
                ));
                let yy: Vec<Real> = (0..=50).map(|i| i as Real / 50.0).collect();
                let ue: Vec<Real> = yy
                    .iter()
                    .map(|&y| {
                        if couette {
                            2.0 * y - 1.0
                        } else {
                            4.0 * y * (1.0 - y)
                        }
                    })
                    .collect();
                series.push(Series::line(format!("{name} exact"), ue, yy));
            }
        }
    }
    rep.tables.push(Table {
        title: "Final error against the exact profile".into(),
        header: [
            "flow",
            "ny",
            "steps",
            "max |u − u_exact|",
            "relative to peak",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    });
    rep.plots.push(Plot {
        title: "Steady profiles".into(),
        x_label: "u".into(),
        y_label: "y".into(),
        log_x: false,
        log_y: false,
        series,
    });
    rep.case = serde_json::json!({"grid": "4 x ny x 4, periodic/bounded/periodic", "reynolds": 1.0, "dt": 0.01,
        "couette_wall_speed": 1.0, "poiseuille_body_force": 8.0});
    rep.wall_seconds = t0.elapsed().as_secs_f64();
    Ok(rep)
}

/// RMS error, energy error, energy history `(t, E/E₀)`.
type AbcRun = (Real, Real, Vec<(Real, Real)>);

fn abc_run(m: usize, re: Real, t_end: Real) -> Result<AbcRun, String> {
    let l = 2.0 * PI;
    let g = Grid::new([m; 3], [l; 3], [0.0; 3], [Topology::Periodic; 3]).map_err(s)?;
    let mut solver = FluidSolver::new(
        g.clone(),
        FluidBoundaries::no_slip(&g),
        FluidParams {
            reynolds: re,
            ..Default::default()
        },
    )
    .map_err(s)?;
    let mut st = FluidState::at_rest(&g);
    st.u.x.fill_with(&g, |p| p.z.sin() + p.y.cos());
    st.u.y.fill_with(&g, |p| p.x.sin() + p.z.cos());
    st.u.z.fill_with(&g, |p| p.y.sin() + p.x.cos());
    solver.prepare(&mut st);
    let h = l / m as Real;
    let steps = (t_end / (0.25 * h / 2.0)).ceil() as usize;
    let dt = t_end / steps as Real;
    let vol = l * l * l;
    let e0 = 0.5 * vol * 3.0; // ½ ∫|u|² = ½ V · 3 (each component has mean square 1)
    let mut hist = vec![(0.0, 1.0)];
    for _ in 0..steps {
        let stats = solver.step(&mut st, None, dt).map_err(s)?;
        hist.push((st.time, stats.kinetic_energy / e0));
    }
    let t = st.time;
    let d = (-t / re).exp();
    let mut sum = 0.0;
    st.u.x.for_each_interior(|i, j, k, v| {
        let p = g.position::<FaceX>(i, j, k);
        sum += (v - d * (p.z.sin() + p.y.cos())).powi(2);
    });
    st.u.y.for_each_interior(|i, j, k, v| {
        let p = g.position::<FaceY>(i, j, k);
        sum += (v - d * (p.x.sin() + p.z.cos())).powi(2);
    });
    st.u.z.for_each_interior(|i, j, k, v| {
        let p = g.position::<FaceZ>(i, j, k);
        sum += (v - d * (p.y.sin() + p.x.cos())).powi(2);
    });
    let rms = (sum / g.num_cells() as Real).sqrt();
    let energy_err = hist.last().map(|x| x.1).unwrap_or(0.0) / (-2.0 * t / re).exp() - 1.0;
    Ok((rms, energy_err, hist))
}

/// `cellflow validate abc-flow`.
pub fn abc_flow(quick: bool) -> Result<Report, String> {
    let t0 = Instant::now();
    let mut rep = Report::new(
        "abc-flow",
        "3D Arnold–Beltrami–Childress flow: exact viscous decay",
        quick,
    );
    let re = 10.0;
    let t_end = 1.0;
    let ms: Vec<usize> = if quick {
        vec![8, 16, 32]
    } else {
        vec![16, 32, 64]
    };
    rep.notes.push(format!(
        "[0, 2π]³ periodic, A = B = C = 1, Re = {re}, t = {t_end}, Δt = 0.125 h / |u|, AB2 advection. Exact: u(t) = u(0) e^(−t/Re), \
         energy E₀ e^(−2t/Re). Error: RMS over cells of |u − u_exact|."
    ));
    let mut rows = vec![];
    let (mut hs, mut es) = (vec![], vec![]);
    let mut series = vec![];
    for &m in &ms {
        let (rms, eerr, hist) = abc_run(m, re, t_end)?;
        hs.push(2.0 * PI / m as Real);
        es.push(rms);
        rows.push(vec![
            m.to_string(),
            format!("{rms:.3e}"),
            format!("{eerr:.3e}"),
        ]);
        rep.metric(format!("RMS error M={m}"), rms, "-");
        rep.metric(format!("energy error M={m}"), eerr, "-");
        if m == *ms.last().unwrap_or(&m) {
            rep.check_le(format!("|E/E_exact − 1| at t = 1, M={m}"), eerr.abs(), 5e-3);
            series.push(Series::points(
                format!("cellflow M = {m}"),
                hist.iter().map(|x| x.0).step_by(4).collect(),
                hist.iter().map(|x| x.1).step_by(4).collect(),
            ));
            let tt: Vec<Real> = (0..=40).map(|i| t_end * i as Real / 40.0).collect();
            series.push(Series::line(
                "exact e^(−2t/Re)",
                tt.clone(),
                tt.iter().map(|t| (-2.0 * t / re).exp()).collect(),
            ));
        }
    }
    let orders = pairwise_orders(&hs, &es);
    for (i, o) in orders.iter().enumerate() {
        rows[i + 1].push(format!("{o:.3}"));
    }
    rows[0].push("–".into());
    rep.check_ge(
        "order of the RMS error at the finest pair",
        *orders.last().unwrap_or(&0.0),
        1.9,
    );
    rep.tables.push(Table {
        title: "Convergence at t = 1".into(),
        header: ["M", "RMS error", "E/E_exact − 1", "order"]
            .map(String::from)
            .to_vec(),
        rows,
    });
    rep.plots.push(Plot {
        title: "Kinetic energy".into(),
        x_label: "t".into(),
        y_label: "E / E₀".into(),
        log_x: false,
        log_y: false,
        series,
    });
    rep.plots.push(Plot {
        title: "Convergence".into(),
        x_label: "h".into(),
        y_label: "RMS error at t = 1".into(),
        log_x: true,
        log_y: true,
        series: vec![
            Series::points("cellflow", hs.clone(), es.clone()),
            Series::line(
                "slope 2",
                hs.clone(),
                hs.iter().map(|h| es[0] * (h / hs[0]).powi(2)).collect(),
            ),
        ],
    });
    rep.case =
        serde_json::json!({"domain": "[0,2π]^3 periodic", "reynolds": re, "t_end": t_end, "m": ms});
    rep.wall_seconds = t0.elapsed().as_secs_f64();
    Ok(rep)
}
