//! Paper §4.6: a swimming bacterium, run from the shipped case `cases/swimming.toml`.
//!
//! Set-up (the case file): a 2 × 1 µm ellipsoidal body in a fully periodic 10 µm box of
//! water, thrust +r d on the body and −r d on a bundle of points behind it
//! ([`cellflow_core::coupling::Propulsion`]), optionally a torque dipole ±T d and a tilt of
//! the propulsion axis d from the body axis τ; explicit IB.
//!
//! Runs (full variant):
//! 1. **force dipole** (T = 0, tilt 0): momentum balance, straight swimming along τ, speed
//!    against the prediction `U = r/ξ` with the axial Stokes drag coefficient of a prolate
//!    spheroid `ξ = 16πηa e³/((1 + e²) ln((1 + e)/(1 − e)) − 2e)`, `e = √(1 − b²/a²)`
//!    (`bacteria_swimming_reference.json`, "derived_thrust_estimate"), and against that
//!    prediction less the bundle's backflow at the body centre: each station carries
//!    `−(r/N) d` at distance `s_j` behind the centre, an axial Stokeslet whose flow at the
//!    centre is `−(r/N) d/(4πη s_j)`, so `U_b = r/ξ − Σ_j r/(4πηN s_j)`. Both are reported;
//!    the window `0.3 ≤ U/(r/ξ) ≤ 1.1` is informational (the periodic images and the
//!    boundary's thickening are not computed, so neither value is a 10 % prediction).
//!
//!    **Hold-out** (full run): the force dipole on a longer body (2.5 × 1 µm) that no
//!    criterion or setting was chosen on, held to the same criteria and reported beside it;
//! 2. **the shipped case** (torque dipole + tilt) over 0.5 s: the centroid trajectory is
//!    fitted by a helix whose axis may turn slowly. ê is the direction of the least-squares
//!    line through the centroids; the centroids projected on the plane normal to ê are
//!    fitted, by linear least squares at each trial rate ω, by a circle of radius R about a
//!    centre that moves quadratically in time (`x = x₀ + x₁τ + x₂τ² + A cos ωt + B sin ωt`,
//!    `y = y₀ + y₁τ + y₂τ² + A sin ωt − B cos ωt`, R = |(A, B)|; the linear term absorbs ê's
//!    misalignment, the quadratic one an axis that turns at a steady rate), ω by least
//!    residual (a scan of ±20 % about the rate of the unwrapped angle about the algebraic
//!    (Kåsa) circle's centre, then golden section). The fit residual is the RMS distance of
//!    the projected centroids from the fitted curve; the axis's turn over the window is
//!    `2|(x₂, y₂)| Δt / U_∥`, reported; so is the radial residual of the Kåsa circle on a
//!    straight axis (the fit before the axis was let turn). The axial coordinate fitted by
//!    a straight line in time gives U_∥, and the pitch is `P = 2π U_∥/|ω|`. The body's spin
//!    rate is the rate of the body-fixed side vector about τ;
//! 3. **Δt stability scan**: the force-dipole case for a short time at Δt, 2Δt and 4Δt
//!    (the largest vertex displacement per step and the shape drift).
//!
//! Momentum balance, every step: the total force and torque handed to the fluid
//! ([`cellflow_core::coupling::CoupledStepStats::net_force`], membrane elastic + thrust +
//! bundle), relative to r and r × (box length), and the fluid momentum `Σ u h³` relative to
//! the impulse `r t` that one half of the dipole alone would have given.

use serde_json::json;

use cellflow_core::coupling::cell::shape_descriptors;
use cellflow_core::coupling::{CoupledSolver, Propulsion};
use cellflow_core::Vec3;
use cellflow_io::config::{parse_case_in, ResolvedCase};
use cellflow_io::solver::{build_coupled_solver, initial_coupled_state};

use crate::report::{Plot, Report, Series, Table};

const CASE: &str = include_str!("../../../cases/swimming.toml");
const CASE_FILE: &str = "cases/swimming.toml";

/// Axial Stokes drag coefficient (force / speed) of a prolate spheroid with semi-axes
/// `a ≥ b` in a fluid of viscosity `eta` (any consistent units).
pub fn prolate_axial_drag(a: f64, b: f64, eta: f64) -> f64 {
    let e = (1.0 - (b * b) / (a * a)).max(0.0).sqrt();
    if e < 1e-6 {
        return 6.0 * std::f64::consts::PI * eta * a;
    }
    16.0 * std::f64::consts::PI * eta * a * e.powi(3)
        / ((1.0 + e * e) * ((1.0 + e) / (1.0 - e)).ln() - 2.0 * e)
}

/// Sampled time series of one swimmer run (physical units: s, µm, pN).
#[derive(Debug, Clone, Default)]
pub struct SwimTrace {
    /// Time (s).
    pub t: Vec<f64>,
    /// Area centroid of the body (µm, unwrapped).
    pub centre: Vec<Vec3>,
    /// Body axis τ.
    pub axis: Vec<Vec3>,
    /// Body-fixed side vector.
    pub side: Vec<Vec3>,
    /// Propulsion axis d.
    pub propulsion: Vec<Vec3>,
    /// Largest |net force on the fluid| over the run / r.
    pub max_net_force: f64,
    /// Largest |net torque on the fluid| / (r · box length).
    pub max_net_torque: f64,
    /// Largest |fluid momentum| / (r t).
    pub max_momentum: f64,
    /// Largest relative change of the equivalent-ellipsoid semi-axes.
    pub max_shape_change: f64,
    /// Largest |ΔV/V₀|.
    pub max_volume_change: f64,
    /// Largest vertex displacement per step (grid spacings).
    pub max_displacement: f64,
    /// Largest slip.
    pub max_slip: f64,
    /// Steps and wall seconds.
    pub steps: u64,
    /// Wall time (s).
    pub wall: f64,
    /// Whether every step succeeded (else the error).
    pub error: Option<String>,
}

/// A run: the resolved case and its trace.
pub struct SwimRun {
    /// The case as run.
    pub case: ResolvedCase,
    /// The samples.
    pub trace: SwimTrace,
    /// Viscosity (Pa·s).
    pub viscosity: f64,
    /// Semi-axes of the initial body (µm).
    pub semi_axes: [f64; 3],
    /// Bundle station distances behind the centre at t = 0 (µm).
    pub stations_um: Vec<f64>,
    /// Thrust (pN) and torque (pN·µm).
    pub thrust_pn: f64,
    /// Torque (pN·µm).
    pub torque_pn_um: f64,
}

/// Runs the shipped case with `overrides`, sampling every `sample_every` steps. A failed
/// step ends the run with `trace.error` set (the samples so far are kept).
pub fn run_swimmer(overrides: &[String], sample_every: u64) -> Result<SwimRun, String> {
    let rc = parse_case_in(CASE, CASE_FILE, overrides, None).map_err(|e| e.to_string())?;
    if rc.cells.len() != 1 {
        return Err(format!("{CASE_FILE}: expected one cell"));
    }
    let cell = &rc.cells[0];
    let pp = cell
        .propulsion
        .ok_or("the case's cell has no [cells.propulsion]")?;
    let mut solver: CoupledSolver =
        build_coupled_solver(&rc).map_err(|e| format!("{CASE_FILE}: {e}"))?;
    let mut state = initial_coupled_state(&rc, &solver).map_err(|e| format!("{CASE_FILE}: {e}"))?;
    let prop = Propulsion::for_cell(pp, &*solver.cells()[0], &state.cells[0].x)
        .map_err(|e| e.to_string())?;
    let tris = solver.cells()[0]
        .triangles()
        .ok_or("no triangles")?
        .to_vec();
    let lu = cell.length_unit; // µm per solver length
    let fu = cell.force_unit; // pN per solver force
    let ts = rc.derived.time_scale;
    let viscosity = rc.density * rc.velocity_scale * rc.length_scale / rc.derived.reynolds;
    let s0 = shape_descriptors(&tris, &state.cells[0].x);
    let box_len = rc.grid.lengths().iter().cloned().fold(0.0, f64::max);
    let fr0 = prop.frame(&state.cells[0].x);
    let stations_um = (0..pp.stations)
        .map(|j| (fr0.rear + pp.gap + pp.length * (j as f64 + 0.5) / pp.stations as f64) * lu)
        .collect();
    let mut tr = SwimTrace::default();
    let sample = |state: &cellflow_core::coupling::CoupledState, tr: &mut SwimTrace| {
        let x = &state.cells[0].x;
        let f = prop.frame(x);
        tr.t.push(state.fluid.time * ts);
        tr.centre.push(f.centre * lu);
        tr.axis.push(f.axis);
        tr.side.push(f.side);
        tr.propulsion.push(f.propulsion);
    };
    sample(&state, &mut tr);
    let start = std::time::Instant::now();
    let thrust = pp.thrust.max(1e-300);
    for n in 1..=rc.steps {
        match solver.step(&mut state, rc.dt) {
            Ok(st) => {
                tr.max_net_force = tr.max_net_force.max(st.net_force.length() / thrust);
                tr.max_net_torque = tr
                    .max_net_torque
                    .max(st.net_torque.length() / (thrust * box_len));
                tr.max_displacement = tr.max_displacement.max(st.max_displacement);
                tr.max_slip = tr.max_slip.max(st.slip);
            }
            Err(e) => {
                tr.error = Some(format!(
                    "step {n} (t = {:.4e} s): {e}",
                    state.fluid.time * ts
                ));
                tr.steps = n - 1;
                break;
            }
        }
        tr.steps = n;
        let t = state.fluid.time;
        let p = solver.momentum(&state);
        tr.max_momentum = tr.max_momentum.max(p.length() / (thrust * t));
        if n % sample_every == 0 || n == rc.steps {
            let s = shape_descriptors(&tris, &state.cells[0].x);
            for a in 0..3 {
                let d = (s.semi_axes[a] / s0.semi_axes[a] - 1.0).abs();
                tr.max_shape_change =
                    tr.max_shape_change
                        .max(if d.is_finite() { d } else { f64::INFINITY });
            }
            tr.max_volume_change = tr.max_volume_change.max((s.volume / s0.volume - 1.0).abs());
            sample(&state, &mut tr);
        }
    }
    tr.wall = start.elapsed().as_secs_f64();
    Ok(SwimRun {
        viscosity,
        semi_axes: s0.semi_axes.map(|v| v * lu),
        stations_um,
        thrust_pn: pp.thrust * fu,
        torque_pn_um: pp.torque * fu * lu,
        case: rc,
        trace: tr,
    })
}

/// Least-squares straight line `y ≈ c₀ + c₁ t`: returns `(c₀, c₁)`.
fn line_fit(t: &[f64], y: &[f64]) -> (f64, f64) {
    let n = t.len() as f64;
    let tm = t.iter().sum::<f64>() / n;
    let ym = y.iter().sum::<f64>() / n;
    let stt: f64 = t.iter().map(|v| (v - tm) * (v - tm)).sum();
    let sty: f64 = t.iter().zip(y).map(|(a, b)| (a - tm) * (b - ym)).sum();
    let c1 = if stt > 0.0 { sty / stt } else { 0.0 };
    (ym - c1 * tm, c1)
}

/// Straight-swimming measures over samples `i0..`: mean velocity (µm/s, vector from line
/// fits), lateral RMS deviation from the fitted line (µm), mean τ.
pub struct Straight {
    /// Velocity vector (µm/s).
    pub velocity: Vec3,
    /// RMS distance of the centroids from the fitted line (µm).
    pub lateral_rms: f64,
    /// Mean body axis.
    pub mean_axis: Vec3,
}

/// Line fit of the centroid positions from sample `i0` on.
pub fn straight(tr: &SwimTrace, i0: usize) -> Straight {
    let t = &tr.t[i0..];
    let c = &tr.centre[i0..];
    let comp =
        |k: usize| -> (f64, f64) { line_fit(t, &c.iter().map(|p| p[k]).collect::<Vec<_>>()) };
    let (fx, fy, fz) = (comp(0), comp(1), comp(2));
    let o = Vec3::new(fx.0, fy.0, fz.0);
    let v = Vec3::new(fx.1, fy.1, fz.1);
    let e = v.normalize_or_zero();
    let mut ss = 0.0;
    for (ti, p) in t.iter().zip(c) {
        let q = o + v * *ti;
        let d = *p - q;
        let perp = d - d.dot(e) * e;
        ss += perp.length_squared();
    }
    let mean_axis = tr.axis[i0..]
        .iter()
        .copied()
        .sum::<Vec3>()
        .normalize_or_zero();
    Straight {
        velocity: v,
        lateral_rms: (ss / t.len() as f64).sqrt(),
        mean_axis,
    }
}

/// A fitted helix.
#[derive(Debug, Clone, Copy, Default)]
pub struct Helix {
    /// Axis direction.
    pub axis: Vec3,
    /// Radius (µm).
    pub radius: f64,
    /// RMS residual of the circle fit (µm).
    pub residual: f64,
    /// Angular rate about the axis (rad/s, signed about `axis`).
    pub omega: f64,
    /// Axial speed (µm/s).
    pub axial_speed: f64,
    /// Pitch 2π U_∥/|ω| (µm).
    pub pitch: f64,
    /// Turns completed in the window.
    pub turns: f64,
    /// The angle (rad) the helix axis turns through over the window: the change of the
    /// circle centre's lateral velocity over the axial speed.
    pub axis_turn: f64,
    /// RMS radial residual of a circle about a fixed centre on the straight-line axis (the
    /// fit before the axis was let turn; for comparison).
    pub straight_axis_residual: f64,
}

/// Fits a helix to the centroids from sample `i0` on (module docs).
pub fn fit_helix(tr: &SwimTrace, i0: usize) -> Helix {
    let st = straight(tr, i0);
    let e = st.velocity.normalize_or_zero();
    if e == Vec3::ZERO {
        return Helix::default();
    }
    let u = e.any_orthonormal_vector();
    let w = e.cross(u);
    let t = &tr.t[i0..];
    let pts: Vec<(f64, f64)> = tr.centre[i0..]
        .iter()
        .map(|p| (p.dot(u), p.dot(w)))
        .collect();
    // Kåsa: x² + y² + D x + E y + F = 0 in least squares; centre (−D/2, −E/2): the start
    // of the angle, whose rate starts the scan of ω.
    let m = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / m,
        pts.iter().map(|p| p.1).sum::<f64>() / m,
    );
    let (mut suu, mut svv, mut suv, mut suuu, mut svvv, mut suvv, mut svuu) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for p in &pts {
        let (a, b) = (p.0 - mx, p.1 - my);
        suu += a * a;
        svv += b * b;
        suv += a * b;
        suuu += a * a * a;
        svvv += b * b * b;
        suvv += a * b * b;
        svuu += b * a * a;
    }
    let det = suu * svv - suv * suv;
    if det.abs() < 1e-300 || t.len() < 10 {
        return Helix {
            axis: e,
            ..Default::default()
        };
    }
    let r1 = 0.5 * (suuu + suvv);
    let r2 = 0.5 * (svvv + svuu);
    let (cx, cy) = (
        (r1 * svv - r2 * suv) / det + mx,
        (r2 * suu - r1 * suv) / det + my,
    );
    let mut ang: Vec<f64> = Vec::with_capacity(pts.len());
    for p in &pts {
        let raw = (p.1 - cy).atan2(p.0 - cx);
        let v = match ang.last() {
            Some(&prev) => {
                let mut v = raw;
                while v - prev > std::f64::consts::PI {
                    v -= 2.0 * std::f64::consts::PI;
                }
                while v - prev < -std::f64::consts::PI {
                    v += 2.0 * std::f64::consts::PI;
                }
                v
            }
            None => raw,
        };
        ang.push(v);
    }
    let (_, omega0) = line_fit(t, &ang);
    // Circle on a slowly turning axis, by least squares over ω: the best ω of 401 on
    // [0.8, 1.2] ω₀, then golden-section refinement.
    let fit = |om: f64| circle_on_drift(t, &pts, om);
    let (mut best, mut best_om) = (f64::INFINITY, omega0);
    for k in 0..=400 {
        let om = omega0 * (0.8 + 0.4 * k as f64 / 400.0);
        if let Some(f) = fit(om) {
            if f.residual < best {
                (best, best_om) = (f.residual, om);
            }
        }
    }
    let (mut lo, mut hi) = (best_om - 1e-3 * omega0.abs(), best_om + 1e-3 * omega0.abs());
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..60 {
        let (a, b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        let (fa, fb) = (
            fit(a).map_or(f64::INFINITY, |f| f.residual),
            fit(b).map_or(f64::INFINITY, |f| f.residual),
        );
        if fa < fb {
            hi = b;
        } else {
            lo = a;
        }
    }
    let omega = 0.5 * (lo + hi);
    let Some(c) = fit(omega) else {
        return Helix {
            axis: e,
            ..Default::default()
        };
    };
    let axial: Vec<f64> = tr.centre[i0..].iter().map(|p| p.dot(e)).collect();
    let (_, axial_speed) = line_fit(t, &axial);
    let span = t[t.len() - 1] - t[0];
    Helix {
        axis: e,
        radius: c.radius,
        residual: c.residual,
        omega,
        axial_speed,
        pitch: 2.0 * std::f64::consts::PI * axial_speed / omega.abs(),
        turns: omega.abs() * span / (2.0 * std::f64::consts::PI),
        axis_turn: c.lateral_acceleration * span / axial_speed.abs(),
        straight_axis_residual: straight_circle_residual(&pts, (cx, cy)),
    }
}

/// What [`circle_on_drift`] fitted.
struct CircleFit {
    radius: f64,
    /// RMS distance of the points from the fitted curve.
    residual: f64,
    /// |2 c₂|: the lateral acceleration of the circle's centre (µm/s²).
    lateral_acceleration: f64,
}

/// Least squares of the projected centroids `(x, y)(t)` by a circle of rate `omega`
/// (signed) about a centre that moves quadratically in time (an axis that turns slowly):
/// `x = x₀ + x₁τ + x₂τ² + A cos ωt + B sin ωt`, `y = y₀ + y₁τ + y₂τ² + A sin ωt − B cos ωt`,
/// `τ = t − t̄` — linear in the eight coefficients, solved by the normal equations.
fn circle_on_drift(t: &[f64], pts: &[(f64, f64)], omega: f64) -> Option<CircleFit> {
    let tm = t.iter().sum::<f64>() / t.len() as f64;
    let mut a = [[0.0; 8]; 8];
    let mut b = [0.0; 8];
    let rows = |ti: f64| {
        let tau = ti - tm;
        let (c, s) = ((omega * ti).cos(), (omega * ti).sin());
        (
            [1.0, tau, tau * tau, 0.0, 0.0, 0.0, c, s],
            [0.0, 0.0, 0.0, 1.0, tau, tau * tau, s, -c],
        )
    };
    for (&ti, &(x, y)) in t.iter().zip(pts) {
        let (rx, ry) = rows(ti);
        for p in 0..8 {
            b[p] += rx[p] * x + ry[p] * y;
            for q in 0..8 {
                a[p][q] += rx[p] * rx[q] + ry[p] * ry[q];
            }
        }
    }
    let z = solve_small(a, b)?;
    let mut ss = 0.0;
    for (&ti, &(x, y)) in t.iter().zip(pts) {
        let (rx, ry) = rows(ti);
        let fx: f64 = rx.iter().zip(&z).map(|(r, c)| r * c).sum();
        let fy: f64 = ry.iter().zip(&z).map(|(r, c)| r * c).sum();
        ss += (x - fx).powi(2) + (y - fy).powi(2);
    }
    Some(CircleFit {
        radius: z[6].hypot(z[7]),
        residual: (ss / t.len() as f64).sqrt(),
        lateral_acceleration: 2.0 * z[2].hypot(z[5]),
    })
}

/// RMS radial residual of the points about the fixed centre `c` with their mean radius:
/// the circle on a straight axis (the fit before the turning axis, kept for comparison).
fn straight_circle_residual(pts: &[(f64, f64)], c: (f64, f64)) -> f64 {
    let r: Vec<f64> = pts.iter().map(|p| (p.0 - c.0).hypot(p.1 - c.1)).collect();
    let rm = r.iter().sum::<f64>() / r.len() as f64;
    (r.iter().map(|v| (v - rm).powi(2)).sum::<f64>() / r.len() as f64).sqrt()
}

/// Gaussian elimination with partial pivoting of the 8 × 8 system `a z = b`; `None` when
/// singular.
fn solve_small(mut a: [[f64; 8]; 8], mut b: [f64; 8]) -> Option<[f64; 8]> {
    for c in 0..8 {
        let piv = (c..8).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if !(a[piv][c].abs() > 1e-300) {
            return None;
        }
        a.swap(c, piv);
        b.swap(c, piv);
        for i in c + 1..8 {
            let f = a[i][c] / a[c][c];
            for j in c..8 {
                a[i][j] -= f * a[c][j];
            }
            b[i] -= f * b[c];
        }
    }
    let mut z = [0.0; 8];
    for c in (0..8).rev() {
        let s: f64 = (c + 1..8).map(|j| a[c][j] * z[j]).sum();
        z[c] = (b[c] - s) / a[c][c];
    }
    z.iter().all(|v| v.is_finite()).then_some(z)
}

/// Spin rate of the body about its axis (rad/s): the rate of the side vector's angle about
/// τ, from sample `i0` on (side vectors are transported between samples).
pub fn spin_rate(tr: &SwimTrace, i0: usize) -> f64 {
    let mut angle = 0.0;
    let mut angles = vec![0.0];
    for i in i0 + 1..tr.t.len() {
        let (a, b, tau) = (tr.side[i - 1], tr.side[i], tr.axis[i]);
        let a = (a - a.dot(tau) * tau).normalize_or_zero();
        angle += a.cross(b).dot(tau).atan2(a.dot(b));
        angles.push(angle);
    }
    line_fit(&tr.t[i0..], &angles).1
}

/// The force-dipole run's criteria, named with `prefix`: straight along its axis, zero net
/// force, torque and fluid momentum, shape kept.
fn dipole_criteria(report: &mut Report, prefix: &str, cos_dir: f64, tr: &SwimTrace) {
    report.check_ge(
        format!("{prefix}swims along its axis: cos(velocity, τ)"),
        cos_dir,
        0.99,
    );
    report.check_le(
        format!("{prefix}zero net force on fluid + swimmer: max |ΣF|/r"),
        tr.max_net_force,
        1e-10,
    );
    report.check_le(
        format!("{prefix}zero net torque: max |ΣX×F|/(r L_box)"),
        tr.max_net_torque,
        1e-10,
    );
    report.check_le(
        format!("{prefix}fluid momentum stays zero: max |P|/(r t)"),
        tr.max_momentum,
        1e-8,
    );
    report.check_le(
        format!("{prefix}body keeps its shape: max relative semi-axis change"),
        tr.max_shape_change,
        0.05,
    );
}

/// A row of the runs table for a force-dipole run.
fn dipole_row(
    name: &str,
    end: f64,
    speed: f64,
    along: f64,
    lateral_rms: f64,
    tr: &SwimTrace,
) -> Vec<String> {
    vec![
        name.into(),
        format!("{end}"),
        format!("{speed:.3}"),
        format!("{along:.3}"),
        format!("{lateral_rms:.2e}"),
        format!(
            "{:.1e} / {:.1e} / {:.1e}",
            tr.max_net_force, tr.max_net_torque, tr.max_momentum
        ),
        format!("{:.1e} / {:.1e}", tr.max_shape_change, tr.max_volume_change),
        format!("{:.2} / {:.1e}", tr.max_displacement, tr.max_slip),
        format!("{} / {:.0}", tr.steps, tr.wall),
    ]
}

/// `cellflow validate swimming`.
pub fn swimming(quick: bool) -> Result<Report, String> {
    let start = std::time::Instant::now();
    let mut report = Report::new(
        "swimming",
        "Bacterial swimming: force- and torque-free swimmer, speed vs Stokes drag, helical path (paper §4.6)",
        quick,
    );
    // Quick: coarse grid (h = 0.4 µm), fewer vertices, 20 ms. Full: the shipped case.
    let coarse: Vec<String> = if quick {
        vec![
            "domain.cells=[20, 20, 20]".into(),
            "domain.length=[\"8 um\", \"8 um\", \"8 um\"]".into(),
            "domain.origin=[\"-4 um\", \"-4 um\", \"-4 um\"]".into(),
            "cells.0.vertices=100".into(),
            "cells.0.propulsion.bundle_length=\"2 um\"".into(),
            "cells.0.propulsion.bundle_points=4".into(),
            "cells.0.propulsion.bundle_gap=\"0.8 um\"".into(),
            "cells.0.propulsion.bundle_radius=\"0.8 um\"".into(),
            "time.dt=\"4e-5 s\"".into(),
        ]
    } else {
        vec![]
    };
    let with = |extra: &[&str]| -> Vec<String> {
        let mut v = coarse.clone();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let dipole_end = if quick { 0.02 } else { 0.06 };
    let dipole_over = with(&[
        "cells.0.propulsion.torque=\"0 pN*um\"",
        "cells.0.propulsion.tilt=0",
        &format!("time.end=\"{dipole_end} s\""),
    ]);
    let every = if quick { 25 } else { 50 };
    let a = run_swimmer(&dipole_over, every)?;
    if let Some(e) = &a.trace.error {
        return Err(format!("force-dipole run failed: {e}"));
    }
    let mu = a.viscosity; // Pa·s = pN·s/µm²
    let [sa, sb, sc] = a.semi_axes;
    let b_eq = (sb * sc).sqrt();
    let xi = prolate_axial_drag(sa, b_eq, mu); // pN·s/µm
    let u_pred = a.thrust_pn / xi; // µm/s
    let backflow: f64 = a
        .stations_um
        .iter()
        .map(|s| a.thrust_pn / a.stations_um.len() as f64 / (4.0 * std::f64::consts::PI * mu * s))
        .sum();
    let u_pred_b = u_pred - backflow;
    let tr = &a.trace;
    let i0 =
        tr.t.iter()
            .position(|&t| t >= 0.2 * dipole_end)
            .unwrap_or(0);
    let s = straight(tr, i0);
    let speed = s.velocity.length();
    let along = s.velocity.dot(s.mean_axis);
    let cos_dir = along / speed.max(1e-300);
    let dt_s = a.case.dt * a.case.derived.time_scale;
    let h_um = a.case.grid.h()[0] * a.case.cells[0].length_unit;

    report.metric("force dipole: swimming speed", speed, "µm/s");
    report.metric("force dipole: speed along the body axis", along, "µm/s");
    report.metric(
        "predicted speed r/ξ (prolate-spheroid axial drag)",
        u_pred,
        "µm/s",
    );
    report.metric("predicted speed less the bundle backflow", u_pred_b, "µm/s");
    report.metric("measured / predicted (r/ξ)", speed / u_pred, "");
    report.metric("measured / predicted less backflow", speed / u_pred_b, "");
    report.metric("axial drag coefficient ξ", xi, "pN·s/µm");
    report.metric(
        "force dipole: lateral RMS deviation from a straight line",
        s.lateral_rms,
        "µm",
    );
    report.metric(
        "force dipole: max |net force on fluid| / r",
        tr.max_net_force,
        "",
    );
    report.metric(
        "force dipole: max |net torque| / (r L_box)",
        tr.max_net_torque,
        "",
    );
    report.metric(
        "force dipole: max |fluid momentum| / (r t)",
        tr.max_momentum,
        "",
    );
    report.metric(
        "force dipole: max shape change (semi-axes)",
        tr.max_shape_change,
        "",
    );
    report.metric("force dipole: max |ΔV/V₀|", tr.max_volume_change, "");
    report.check_ge(
        "swims forward: speed along the body axis (µm/s)",
        along,
        0.1 * u_pred,
    );
    dipole_criteria(&mut report, "", cos_dir, tr);
    if !quick {
        report.check_ge(
            "speed / (r/ξ) ≥ 0.3 (bundle backflow, images and IB thickening slow it)",
            speed / u_pred,
            0.3,
        );
        report.last_informational(
            "a window, not a prediction: the free-space r/ξ omits the bundle's backflow, the \
             periodic images and the immersed boundary's thickening, none of which is computed \
             here to the 10 % a prediction needs (the backflow-corrected r/ξ is reported)",
        );
        report.check_le("speed / (r/ξ) ≤ 1.1", speed / u_pred, 1.1);
        report.last_informational("the upper side of the same window");
        report.check_le(
            "force dipole alone: straight path, lateral RMS (µm)",
            s.lateral_rms,
            0.05 * h_um,
        );
    }
    let mut rows = vec![dipole_row(
        "force dipole (T = 0, tilt 0)",
        dipole_end,
        speed,
        along,
        s.lateral_rms,
        tr,
    )];

    // Hold-out (full run): a longer body that no criterion or setting was chosen on, the
    // force dipole with the same thrust and bundle, held to the same criteria.
    if !quick {
        let mut over = dipole_over.clone();
        over.extend(
            [
                "cells.0.semi_axes=[\"1.25 um\", \"0.5 um\", \"0.5 um\"]",
                "cells.0.center=[\"-1.5 um\", \"0 um\", \"0 um\"]",
                "cells.0.vertices=200",
            ]
            .map(String::from),
        );
        let h = run_swimmer(&over, every)?;
        if let Some(e) = &h.trace.error {
            return Err(format!("hold-out run failed: {e}"));
        }
        let [ha, hb, hc] = h.semi_axes;
        let hxi = prolate_axial_drag(ha, (hb * hc).sqrt(), mu);
        let hpred = h.thrust_pn / hxi;
        let htr = &h.trace;
        let hi0 = htr
            .t
            .iter()
            .position(|&t| t >= 0.2 * dipole_end)
            .unwrap_or(0);
        let hs = straight(htr, hi0);
        let hspeed = hs.velocity.length();
        let halong = hs.velocity.dot(hs.mean_axis);
        let tag = "hold-out, 2.5 × 1 µm body";
        report.metric(format!("{tag}: swimming speed"), hspeed, "µm/s");
        report.metric(format!("{tag}: predicted r/ξ"), hpred, "µm/s");
        report.metric(format!("{tag}: measured / r/ξ"), hspeed / hpred, "");
        dipole_criteria(
            &mut report,
            &format!("{tag}: "),
            halong / hspeed.max(1e-300),
            htr,
        );
        report.check_le(
            format!("{tag}: straight path, lateral RMS (µm)"),
            hs.lateral_rms,
            0.05 * h_um,
        );
        report.check_ge(format!("{tag}: speed / (r/ξ) ≥ 0.3"), hspeed / hpred, 0.3);
        report.last_informational("the main run's window, for comparison");
        rows.push(dipole_row(
            "hold-out: 2.5 × 1 µm body, force dipole",
            dipole_end,
            hspeed,
            halong,
            hs.lateral_rms,
            htr,
        ));
    }

    // The shipped case: torque dipole + tilt, helical path.
    let helix_end = if quick { 0.04 } else { 0.5 };
    let b = run_swimmer(&with(&[&format!("time.end=\"{helix_end} s\"")]), every)?;
    if let Some(e) = &b.trace.error {
        return Err(format!("helix run failed: {e}"));
    }
    let tb = &b.trace;
    let j0 = tb.t.iter().position(|&t| t >= 0.1 * helix_end).unwrap_or(0);
    let hx = fit_helix(tb, j0);
    let spin = spin_rate(tb, j0);
    let sb2 = straight(tb, j0);
    report.metric(
        "helix run: mean speed along the helix axis",
        hx.axial_speed,
        "µm/s",
    );
    report.metric("helix run: helix radius", hx.radius, "µm");
    report.metric("helix run: circle-fit RMS residual", hx.residual, "µm");
    report.metric(
        "helix run: angle the helix axis turns through over the window",
        hx.axis_turn.to_degrees(),
        "deg",
    );
    report.metric(
        "helix run: radial residual of a circle on a straight axis (Kåsa)",
        hx.straight_axis_residual,
        "µm",
    );
    report.metric(
        "helix run: angular rate of the centroid about the axis",
        hx.omega,
        "rad/s",
    );
    report.metric("helix run: pitch", hx.pitch, "µm");
    report.metric("helix run: turns in the window", hx.turns, "");
    report.metric("helix run: body spin rate about τ", spin, "rad/s");
    report.metric("helix run: max |net force| / r", tb.max_net_force, "");
    report.metric(
        "helix run: max |net torque| / (r L_box)",
        tb.max_net_torque,
        "",
    );
    report.metric(
        "helix run: max |fluid momentum| / (r t)",
        tb.max_momentum,
        "",
    );
    report.check_le(
        "torque dipole: zero net force, max |ΣF|/r",
        tb.max_net_force,
        1e-10,
    );
    report.check_le(
        "torque dipole: zero net torque, max |ΣX×F|/(r L_box)",
        tb.max_net_torque,
        1e-10,
    );
    report.check_le(
        "torque dipole: fluid momentum, max |P|/(r t)",
        tb.max_momentum,
        1e-8,
    );
    report.check_ge(
        "torque dipole: swims forward along the helix axis (µm/s)",
        hx.axial_speed,
        0.1 * u_pred,
    );
    report.check_ge(
        "torque dipole: the body spins (rad/s, sign of T)",
        spin * b.torque_pn_um.signum(),
        1.0,
    );
    if !quick {
        report.check_ge("helical path: turns completed in the window", hx.turns, 1.0);
        report.check_ge(
            "helical path: the circle explains the lateral motion, radius (µm) ≥ 5 × fit residual",
            hx.radius,
            5.0 * hx.residual,
        );
    }
    rows.push(vec![
        format!(
            "shipped case (T = {} pN·µm, tilt {}°)",
            b.torque_pn_um,
            b.case.file.cells[0]
                .propulsion
                .as_ref()
                .and_then(|p| p.tilt)
                .unwrap_or(0.0)
        ),
        format!("{helix_end}"),
        format!("{:.3}", sb2.velocity.length()),
        format!("{:.3}", hx.axial_speed),
        format!("{:.2e}", sb2.lateral_rms),
        format!(
            "{:.1e} / {:.1e} / {:.1e}",
            tb.max_net_force, tb.max_net_torque, tb.max_momentum
        ),
        format!("{:.1e} / {:.1e}", tb.max_shape_change, tb.max_volume_change),
        format!("{:.2} / {:.1e}", tb.max_displacement, tb.max_slip),
        format!("{} / {:.0}", tb.steps, tb.wall),
    ]);
    report.tables.push(Table {
        title: "Runs: speed, straightness, momentum balance, shape".into(),
        header: vec![
            "run".into(),
            "t_end (s)".into(),
            "|U| (µm/s)".into(),
            "U along τ / helix axis (µm/s)".into(),
            "lateral RMS from a line (µm)".into(),
            "max |ΣF|/r, |ΣT|/(rL), |P|/(rt)".into(),
            "max semi-axis change, |ΔV/V|".into(),
            "max disp (h) / slip".into(),
            "steps / wall s".into(),
        ],
        rows,
    });
    report.tables.push(Table {
        title: "Fitted helix (shipped case)".into(),
        header: vec![
            "radius (µm)".into(),
            "fit residual (µm)".into(),
            "axis turn (deg)".into(),
            "straight-axis residual (µm)".into(),
            "pitch (µm)".into(),
            "ω about axis (rad/s)".into(),
            "U_∥ (µm/s)".into(),
            "turns".into(),
            "body spin (rad/s)".into(),
        ],
        rows: vec![vec![
            format!("{:.4}", hx.radius),
            format!("{:.1e}", hx.residual),
            format!("{:.2}", hx.axis_turn.to_degrees()),
            format!("{:.1e}", hx.straight_axis_residual),
            format!("{:.3}", hx.pitch),
            format!("{:.2}", hx.omega),
            format!("{:.3}", hx.axial_speed),
            format!("{:.2}", hx.turns),
            format!("{spin:.2}"),
        ]],
    });

    // Δt stability scan (full only): the force-dipole case at Δt, 1.5Δt, 2Δt.
    let mut scan = Vec::new();
    if !quick {
        let mut srows = Vec::new();
        for k in [1.0, 1.5, 2.0] {
            let dtk = dt_s * k;
            let over = with(&[
                "cells.0.propulsion.torque=\"0 pN*um\"",
                "cells.0.propulsion.tilt=0",
                &format!("time.dt=\"{dtk} s\""),
                "time.end=\"0.02 s\"",
            ]);
            let r = run_swimmer(&over, 100)?;
            let ok = r.trace.error.is_none() && r.trace.max_shape_change < 0.05;
            srows.push(vec![
                format!("{dtk:.1e}"),
                format!("{}", r.trace.steps),
                format!("{:.3}", r.trace.max_displacement),
                format!("{:.2e}", r.trace.max_shape_change),
                if ok {
                    "stable".into()
                } else {
                    format!(
                        "unstable: {}",
                        r.trace.error.clone().unwrap_or_else(|| "shape lost".into())
                    )
                },
            ]);
            scan.push(json!({"dt_s": dtk, "steps": r.trace.steps, "max_displacement_h": r.trace.max_displacement, "max_shape_change": r.trace.max_shape_change, "stable": ok, "error": r.trace.error}));
            if k == 1.0 {
                report.check_ge(
                    "Δt stability: the case's Δt runs 0.02 s (1 = yes)",
                    if ok { 1.0 } else { 0.0 },
                    1.0,
                );
            }
        }
        report.tables.push(Table {
            title: "Δt stability (force dipole, 0.02 s, explicit IB)".into(),
            header: vec![
                "Δt (s)".into(),
                "steps".into(),
                "max disp (h)".into(),
                "max semi-axis change".into(),
                "verdict".into(),
            ],
            rows: srows,
        });
    }

    report.case = json!({
        "case_file": CASE_FILE,
        "overrides_common": coarse,
        "grid": b.case.grid.n(),
        "box_um": b.case.grid.lengths().map(|l| l * b.case.cells[0].length_unit),
        "h_um": h_um,
        "topology": "periodic in x, y, z",
        "vertices": b.case.cells[0].positions.len(),
        "body_semi_axes_um": a.semi_axes,
        "viscosity_pa_s": mu,
        "density_kg_m3": b.case.density,
        "reynolds_box": b.case.derived.reynolds,
        "thrust_pn": a.thrust_pn,
        "torque_pn_um": b.torque_pn_um,
        "tilt_deg": b.case.file.cells[0].propulsion.as_ref().and_then(|p| p.tilt).unwrap_or(0.0),
        "bundle_stations_behind_centre_um": a.stations_um,
        "bundle_radius_um": b.case.cells[0].propulsion.map(|p| p.radius * b.case.cells[0].length_unit),
        "dt_s": dt_s,
        "coupling": "ib",
        "force_dipole_run_s": dipole_end,
        "helix_run_s": helix_end,
        "dt_scan": scan,
        "measured": {
            "force_dipole_speed_um_s": speed,
            "force_dipole_velocity_um_s": s.velocity.to_array(),
            "predicted_speed_um_s": u_pred,
            "predicted_speed_less_backflow_um_s": u_pred_b,
            "drag_coefficient_pn_s_um": xi,
            "helix_radius_um": hx.radius,
            "helix_pitch_um": hx.pitch,
            "helix_omega_rad_s": hx.omega,
            "helix_axial_speed_um_s": hx.axial_speed,
            "helix_turns": hx.turns,
            "body_spin_rad_s": spin,
        },
    });
    report.notes.push(format!(
        "Prediction: r/ξ with the axial Stokes drag coefficient of the prolate spheroid with the body's semi-axes a = {sa:.3} µm, b = {b_eq:.3} µm (equivalent ellipsoid of the mesh) in η = {mu} Pa·s, ξ = {xi:.4e} pN·s/µm, so U = {u_pred:.2} µm/s at r = {} pN (the reference file's table: 0.2837 pN at 25 µm/s for 2 × 1 µm). The measured speed differs because (i) the bundle's reaction forces −r d are a few µm behind the body and their flow pushes it back: modelling each station as an axial Stokeslet, the backflow at the body centre is {backflow:.2} µm/s, giving {u_pred_b:.2} µm/s; (ii) the periodic images (box {:.0} µm) and (iii) the immersed boundary spreads the body's surface over the kernel width (±2h, h = {h_um} µm), so its hydrodynamic size is larger than the mesh's and its drag higher.",
        a.thrust_pn,
        b.case.grid.lengths()[0] * b.case.cells[0].length_unit,
    ));
    report.notes.push(
        "Changed after results were seen: the helix fit. It first fitted a circle about a fixed \
         centre on the straight least-squares axis (Kåsa); under Peskin's kernel (the default \
         since the stiff-cell work) that fit left a residual of 8.7e-3 µm against a radius of \
         0.033 µm and the criterion 'radius ≥ 5 × fit residual' failed. The committed path, \
         refitted offline, showed the residual to be a slow, steady turn of the helix axis (a \
         quadratic drift of the circle's centre), so the fit now lets the axis turn at a steady \
         rate and reports that turn and the straight-axis residual beside it. The criterion and \
         its factor 5 were not changed."
            .into(),
    );
    report.notes.push("Straight or helical: the force dipole alone (tilt 0, T = 0) gives a straight path along the body axis: an ellipsoid has no translation–rotation coupling, and the swimmer's forcing is symmetric about τ. The torque dipole alone (tilt 0) only spins the body about the swimming direction, still a straight path. The shipped case therefore tilts the propulsion axis (thrust and motor axis) from the body axis towards a body-fixed side: the spin axis then is not the body's drag axis, the body-frame velocity has a part normal to its angular velocity, and the centroid follows a helix whose axis is the mean swimming direction.".into());
    report.notes.push(format!(
        "Coupling and time step: explicit IB at Δt = {dt_s:.1e} s (the partitioned DLM-IE solid step, coupling.fluid_response = \"mass\", does not converge at this Reynolds number with usable steps, see tank-treading; the monolithic one, which does on the tank-treading and platelet cases (docs/validation/stokes-coupling.md), was not tried on the swimmer). Δt comes from the measured scan in the table 'Δt stability' (full variant). Net force and torque are those handed to the fluid each step (membrane elastic + thrust + bundle), zero to round-off by construction of the propulsion (the elastic forces have zero sum and zero torque by the energy's invariance); the fluid momentum Σu h³ stays at round-off in the fully periodic box, so the swimmer neither drives a mean flow nor accelerates."
    ));
    // Plots: trajectory projections and speed.
    let proj = |tr: &SwimTrace, e: Vec3| -> (Vec<f64>, Vec<f64>) {
        let u = e.any_orthonormal_vector();
        let w = e.cross(u);
        (
            tr.centre.iter().map(|p| p.dot(u)).collect(),
            tr.centre.iter().map(|p| p.dot(w)).collect(),
        )
    };
    let axis = if hx.axis == Vec3::ZERO {
        Vec3::X
    } else {
        hx.axis
    };
    let (pu, pw) = proj(tb, axis);
    let ax: Vec<f64> = tb.centre.iter().map(|p| p.dot(axis)).collect();
    report.plots.push(Plot {
        title: "Helix run: centroid projected on the plane normal to the helix axis".into(),
        x_label: "µm".into(),
        y_label: "µm".into(),
        log_x: false,
        log_y: false,
        series: vec![Series::line("centroid", pu.clone(), pw)],
    });
    report.plots.push(Plot {
        title: "Helix run: lateral vs axial centroid coordinate".into(),
        x_label: "axial (µm)".into(),
        y_label: "lateral (µm)".into(),
        log_x: false,
        log_y: false,
        series: vec![Series::line("centroid", ax, pu)],
    });
    let xs: Vec<f64> = tr.centre.iter().map(|p| p.dot(s.mean_axis)).collect();
    report.plots.push(Plot {
        title: "Force dipole: distance along the body axis vs time".into(),
        x_label: "t (s)".into(),
        y_label: "µm".into(),
        log_x: false,
        log_y: false,
        series: vec![
            Series::line(
                "cellflow",
                tr.t.clone(),
                xs.iter().map(|x| x - xs[0]).collect(),
            ),
            Series::line(
                "r/ξ",
                tr.t.clone(),
                tr.t.iter().map(|t| u_pred * t).collect(),
            ),
            Series::line(
                "r/ξ less backflow",
                tr.t.clone(),
                tr.t.iter().map(|t| u_pred_b * t).collect(),
            ),
        ],
    });
    report.wall_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prolate_drag_matches_the_reference_table() {
        // bacteria_swimming_reference.json, derived_thrust_estimate: 2 × 1 µm at 25 µm/s
        // → 0.2837 pN; 3 × 1 µm at 20 µm/s → 0.2647 pN (η = 1 mPa·s = 1e-3 pN·s/µm²).
        let f = prolate_axial_drag(1.0, 0.5, 1e-3) * 25.0;
        assert!((f - 0.2837).abs() < 5e-4, "{f}");
        let f = prolate_axial_drag(1.5, 0.5, 1e-3) * 20.0;
        assert!((f - 0.2647).abs() < 5e-4, "{f}");
        // Sphere limit: Stokes 6πηa.
        let s = prolate_axial_drag(1.0, 1.0 - 1e-9, 1.0);
        assert!((s / (6.0 * std::f64::consts::PI) - 1.0).abs() < 1e-3, "{s}");
    }

    #[test]
    fn helix_fit_recovers_radius_and_pitch() {
        let (r, w, u) = (0.3, 40.0, 20.0);
        let e = Vec3::new(1.0, 2.0, -0.5).normalize();
        let p = e.any_orthonormal_vector();
        let q = e.cross(p);
        let mut tr = SwimTrace::default();
        for i in 0..400 {
            let t = i as f64 * 1e-3;
            tr.t.push(t);
            tr.centre.push(
                Vec3::new(1.0, -2.0, 3.0)
                    + e * (u * t)
                    + p * (r * (w * t).cos())
                    + q * (r * (w * t).sin()),
            );
            tr.axis.push(e);
            tr.side.push(p);
        }
        let h = fit_helix(&tr, 0);
        assert!((h.radius - r).abs() < 2e-3, "{h:?}");
        assert!(
            (h.pitch - 2.0 * std::f64::consts::PI * u / w).abs() < 0.02,
            "{h:?}"
        );
        assert!(h.turns > 2.4, "{h:?}");
    }

    /// A helix whose axis turns slowly (5° over the window, about an axis normal to it):
    /// the fit recovers its radius and rate with a residual far below the radius, and
    /// measures the turn; a circle on a straight axis leaves a residual of the order of the
    /// radius (the shipped swimmer's path under Peskin's kernel: radius 0.033 µm, Kåsa
    /// residual 8.7e-3 µm, its axis turning by a few degrees).
    #[test]
    fn helix_fit_follows_a_slowly_turning_axis() {
        let (r, w, u, turn) = (0.03, 36.0, 10.0, 5f64.to_radians());
        let e0 = Vec3::new(0.3, 1.0, 0.2).normalize();
        let n = e0.any_orthonormal_vector();
        let t_end = 0.45;
        let mut tr = SwimTrace::default();
        let mut x = Vec3::new(0.5, -1.0, 2.0);
        let steps = 4500;
        let dt = t_end / steps as f64;
        for i in 0..=steps {
            let t = i as f64 * dt;
            let a = turn * t / t_end;
            let e = e0 * a.cos() + n.cross(e0) * a.sin();
            let p = e.cross(n).normalize();
            let q = e.cross(p);
            if i % 9 == 0 {
                tr.t.push(t);
                tr.centre
                    .push(x + p * (r * (w * t).cos()) + q * (r * (w * t).sin()));
                tr.axis.push(e);
                tr.side.push(p);
            }
            x += e * (u * dt);
        }
        let h = fit_helix(&tr, 0);
        assert!((h.radius / r - 1.0).abs() < 0.03, "{h:?}");
        assert!((h.omega.abs() / w - 1.0).abs() < 0.01, "{h:?}");
        assert!(h.residual < 0.05 * r, "{h:?}");
        assert!((h.axis_turn / turn - 1.0).abs() < 0.1, "{h:?}");
        assert!(h.straight_axis_residual > 0.2 * r, "{h:?}");
    }

    #[test]
    fn swimming_quick_passes() {
        let r = swimming(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }
}
