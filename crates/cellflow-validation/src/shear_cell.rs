//! One cell in linear shear, run from a case file and sampled: the shared driver of the
//! flow-case validations (tank-treading, Jeffery flipping).
//!
//! Observables per sample (physical units: s, µm, rad), from the enclosed solid of the
//! membrane ([`cellflow_core::coupling::cell::shape_descriptors`]): the equivalent-ellipsoid
//! semi-axes and their directions, the inclination θ of the major axis of the x–y (shear
//! plane) section from the flow direction x, unwrapped in time, the relative volume and area
//! drift, and the unwrapped angle `φ_m = atan2(y − c_y, x − c_x)` of marker vertices around
//! the centroid in the shear plane. Markers are chosen on the rim of the central x–y section
//! (|z − c_z| small, largest projected radius), spread in angle, so their angle is
//! well defined.
//!
//! Derived quantities:
//! * revolution period of a marker: the mean spacing of the times where `φ_m` crosses
//!   `φ_m(t₀) − 2πk` (linear interpolation between samples; membrane rotation is clockwise
//!   for `u = γ̇ y e_x`); tank-treading frequency `f = 2π / T_rev` (rad/s, as Tran-Son-Tay
//!   1984 and the paper's Fig. 6);
//! * swinging: mean and half peak-to-peak of θ over the analysis window;
//! * flipping period: the time for θ to decrease by 2π (successive crossings of θ₀ − πk,
//!   times two).

use cellflow_core::coupling::cell::shape_descriptors;
use cellflow_core::coupling::{CoupledSolver, CoupledState};
use cellflow_core::{Real, Vec3};
use cellflow_io::config::{parse_case_in, ResolvedCase};
use cellflow_io::solver::{build_coupled_solver, initial_coupled_state};

/// When to stop a run.
#[derive(Debug, Clone, Copy)]
pub enum StopRule {
    /// After this physical time (s).
    Time(f64),
    /// When every marker has completed this many revolutions, or at the time limit (s).
    Revolutions(f64, f64),
    /// When θ has decreased by this many half-turns (π), or at the time limit (s).
    HalfTurns(f64, f64),
}

/// Sampled time series of one run.
#[derive(Debug, Clone, Default)]
pub struct ShearTrace {
    /// Time (s).
    pub t: Vec<f64>,
    /// Inclination of the shear-plane section's major axis from x (rad, unwrapped).
    pub theta: Vec<f64>,
    /// Semi-axes (µm) in the KS order: a1 ≥ a2 in the shear plane, a3 along z.
    pub ks_axes: Vec<[f64; 3]>,
    /// Relative volume change.
    pub dv: Vec<f64>,
    /// Relative area change.
    pub da: Vec<f64>,
    /// Unwrapped marker angles, one series per marker (rad).
    pub markers: Vec<Vec<f64>>,
    /// The membrane viscosity's dissipation rate at each sample (W; 0 without one).
    pub membrane_power: Vec<f64>,
    /// Largest slip of the run.
    pub max_slip: f64,
    /// Smallest triangle area over its initial area, over the samples (the mesh quality
    /// that `cellflow run`'s health check holds above 0.05).
    pub min_triangle_ratio: f64,
    /// Steps taken.
    pub steps: u64,
    /// Wall time (s).
    pub wall: f64,
}

/// Result of a run: the resolved case and the trace.
pub struct ShearRun {
    /// The case as run (after overrides).
    pub case: ResolvedCase,
    /// The samples.
    pub trace: ShearTrace,
}

fn area(tris: &[[u32; 3]], x: &[Vec3]) -> Real {
    tris.iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| x[v as usize]);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum()
}

fn unwrap(prev: f64, raw: f64, period: f64) -> f64 {
    let mut v = raw;
    while v - prev > 0.5 * period {
        v -= period;
    }
    while v - prev < -0.5 * period {
        v += period;
    }
    v
}

/// Marker vertices: on the rim of the central x–y section, `count` of them spread in angle.
fn pick_markers(x: &[Vec3], count: usize) -> Vec<usize> {
    let c: Vec3 = x.iter().copied().sum::<Vec3>() / x.len() as Real;
    let zext = x.iter().map(|p| (p.z - c.z).abs()).fold(0.0, f64::max);
    let mut best: Vec<Option<(usize, f64)>> = vec![None; count];
    for (k, p) in x.iter().enumerate() {
        let d = *p - c;
        if d.z.abs() > 0.2 * zext {
            continue;
        }
        let r = d.x.hypot(d.y);
        let phi = d.y.atan2(d.x) + std::f64::consts::PI;
        let bin = ((phi / (2.0 * std::f64::consts::PI) * count as f64) as usize).min(count - 1);
        if best[bin].is_none_or(|(_, rb)| r > rb) {
            best[bin] = Some((k, r));
        }
    }
    best.into_iter().flatten().map(|(k, _)| k).collect()
}

struct Sampler {
    tris: Vec<[u32; 3]>,
    tri0: Vec<f64>,
    v0: f64,
    a0: f64,
    markers: Vec<usize>,
    length_um: f64,
}

impl Sampler {
    fn sample(&self, state: &CoupledState, time_s: f64, tr: &mut ShearTrace) {
        let x = &state.cells[0].x;
        let s = shape_descriptors(&self.tris, x);
        // KS axes: a3 = the axis closest to z, a1 ≥ a2 the other two.
        let iz = (0..3)
            .max_by(|&i, &j| s.axes[i].z.abs().total_cmp(&s.axes[j].z.abs()))
            .unwrap_or(2);
        let mut inplane: Vec<f64> = (0..3)
            .filter(|&i| i != iz)
            .map(|i| s.semi_axes[i])
            .collect();
        inplane.sort_by(|a, b| b.total_cmp(a));
        let l = self.length_um;
        tr.ks_axes
            .push([inplane[0] * l, inplane[1] * l, s.semi_axes[iz] * l]);
        let theta = match tr.theta.last() {
            Some(&p) => unwrap(p, s.inclination, std::f64::consts::PI),
            None => s.inclination,
        };
        tr.theta.push(theta);
        tr.dv.push(s.volume / self.v0 - 1.0);
        tr.da.push(area(&self.tris, x) / self.a0 - 1.0);
        for (t, a0) in self.tris.iter().zip(&self.tri0) {
            let r = area(std::slice::from_ref(t), x) / a0;
            tr.min_triangle_ratio = tr.min_triangle_ratio.min(r);
        }
        for (m, &k) in self.markers.iter().enumerate() {
            let d = x[k] - s.centroid;
            let raw = d.y.atan2(d.x);
            let v = match tr.markers[m].last() {
                Some(&p) => unwrap(p, raw, 2.0 * std::f64::consts::PI),
                None => raw,
            };
            tr.markers[m].push(v);
        }
        tr.t.push(time_s);
    }
}

/// Parses `text` (a shipped case file) with `overrides`, runs it with samples every
/// `sample_every` steps until `stop`, and returns the trace. The run fails with the
/// solver's diagnosis if a step fails.
pub fn run_shear_case(
    text: &str,
    file: &str,
    overrides: &[String],
    sample_every: u64,
    stop: StopRule,
) -> Result<ShearRun, String> {
    let rc = parse_case_in(text, file, overrides, None).map_err(|e| e.to_string())?;
    if rc.cells.len() != 1 {
        return Err(format!(
            "{file}: expected one cell, found {}",
            rc.cells.len()
        ));
    }
    let mut solver: CoupledSolver =
        build_coupled_solver(&rc).map_err(|e| format!("{file}: {e}"))?;
    let mut state = initial_coupled_state(&rc, &solver).map_err(|e| format!("{file}: {e}"))?;
    let tris = solver.cells()[0]
        .triangles()
        .ok_or("the cell model has no triangles")?
        .to_vec();
    let x0 = &state.cells[0].x;
    let markers = pick_markers(x0, 8);
    let sampler = Sampler {
        tri0: tris
            .iter()
            .map(|t| area(std::slice::from_ref(t), x0))
            .collect(),
        v0: shape_descriptors(&tris, x0).volume,
        a0: area(&tris, x0),
        tris,
        markers,
        length_um: rc.length_scale * 1e6,
    };
    let ts = rc.derived.time_scale;
    let mut tr = ShearTrace {
        markers: vec![Vec::new(); sampler.markers.len()],
        min_triangle_ratio: f64::INFINITY,
        ..Default::default()
    };
    sampler.sample(&state, 0.0, &mut tr);
    tr.membrane_power.push(0.0);
    // Solver power (force × velocity) in W: the cells' force unit (pN) × the velocity unit.
    let power_unit =
        rc.cells.first().map_or(0.0, |c| c.force_unit) * 1e-12 * (rc.length_scale / ts);
    let start = std::time::Instant::now();
    let t_limit = match stop {
        StopRule::Time(t) | StopRule::Revolutions(_, t) | StopRule::HalfTurns(_, t) => t,
    };
    let mut n = 0u64;
    loop {
        let st = solver.step(&mut state, rc.dt).map_err(|e| {
            format!(
                "{file}: step {} (t = {:.4e} s): {e}",
                n + 1,
                state.fluid.time * ts
            )
        })?;
        n += 1;
        tr.max_slip = tr.max_slip.max(st.slip);
        let t = state.fluid.time * ts;
        if n % sample_every == 0 {
            sampler.sample(&state, t, &mut tr);
            tr.membrane_power.push(st.membrane_dissipation * power_unit);
            let done = match stop {
                StopRule::Time(_) => false,
                StopRule::Revolutions(r, _) => tr
                    .markers
                    .iter()
                    .all(|m| m[0] - m[m.len() - 1] >= r * 2.0 * std::f64::consts::PI),
                StopRule::HalfTurns(k, _) => {
                    tr.theta[0] - tr.theta[tr.theta.len() - 1] >= k * std::f64::consts::PI
                }
            };
            if done {
                break;
            }
        }
        if t >= t_limit * (1.0 - 1e-12) {
            if n % sample_every != 0 {
                sampler.sample(&state, t, &mut tr);
                tr.membrane_power.push(st.membrane_dissipation * power_unit);
            }
            break;
        }
    }
    tr.steps = n;
    tr.wall = start.elapsed().as_secs_f64();
    Ok(ShearRun {
        case: rc,
        trace: tr,
    })
}

/// Times where the decreasing series `y` crosses `y(t_from) − step·k`, k = 1, 2, …,
/// starting at the first sample with `t ≥ t_from` (linear interpolation).
pub fn crossing_times(t: &[f64], y: &[f64], t_from: f64, step: f64) -> Vec<f64> {
    let Some(i0) = t.iter().position(|&s| s >= t_from) else {
        return vec![];
    };
    let y0 = y[i0];
    let mut out = vec![t[i0]];
    let mut k = 1.0;
    for i in i0 + 1..t.len() {
        let level = y0 - k * step;
        if y[i] <= level {
            let f = (y[i - 1] - level) / (y[i - 1] - y[i]);
            out.push(t[i - 1] + f * (t[i] - t[i - 1]));
            k += 1.0;
        }
    }
    out
}

/// Mean period from crossing times (`None` with fewer than two crossings).
pub fn mean_period(times: &[f64]) -> Option<f64> {
    if times.len() < 2 {
        return None;
    }
    Some((times[times.len() - 1] - times[0]) / (times.len() - 1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossing_times_recover_the_period_of_a_nonuniform_rotation() {
        // φ(t) = −(ωt + 0.4 sin 2ωt): non-uniform angular speed, period 2π/ω.
        let w = 3.0;
        let t: Vec<f64> = (0..4000).map(|i| i as f64 * 1e-3).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&s| -(w * s + 0.4 * (2.0 * w * s).sin()))
            .collect();
        let c = crossing_times(&t, &y, 0.5, 2.0 * std::f64::consts::PI);
        let p = mean_period(&c).unwrap();
        assert!((p - 2.0 * std::f64::consts::PI / w).abs() < 1e-5, "{p}");
    }

    #[test]
    fn unwrap_follows_a_rotation_through_the_branch_cut() {
        let mut prev = 3.0;
        for raw in [3.1, -3.1, -3.0] {
            prev = unwrap(prev, raw, 2.0 * std::f64::consts::PI);
        }
        assert!(
            (prev - (-3.0 + 2.0 * std::f64::consts::PI)).abs() < 1e-12,
            "{prev}"
        );
    }
}
