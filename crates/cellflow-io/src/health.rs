//! The `[health]` section of a case file, the run directory's `health.csv`, and the
//! diagnostic dump written when a coupled run fails a health check
//! ([`cellflow_core::coupling::health`]).
//!
//! * `health.csv` — one row per event: `step, time, event, level, dt, issue, cell, vertex,
//!   triangle, value, limit` (empty where not applicable); `event` is `rollback` (the step is retried from the last
//!   good state at the next level, `dt` the new sub-step), `restore` (after
//!   `health.restore_after` good steps the level drops by one) or `failure` (the run
//!   stopped); `level` is the number of halvings (`dt = time.dt / 2^level`). Cut at a
//!   checkpoint's step on restart like the other CSV files.
//! * `failure/step_<N>/` (a new folder per failure, never overwritten: `_2`, `_3`, … are
//!   appended when it exists) — `diagnosis.txt` (the message), `cell<C>.vtp` of the failing
//!   cell (every cell when the issue names none) with point data `velocity`,
//!   `elastic_force`, `multiplier`, `flagged` (1 at the named vertex), `finite` (0 where a
//!   coordinate is not finite; such points are written at the origin) and cell data
//!   `area_ratio` (area / rest area), `orientation` (−1 where the triangle turned over
//!   since the last accepted step), `flagged` (1 at the named triangle); `fluid_box.vtr`:
//!   cell-centred `velocity` and `pressure` in a box of the grid around that cell (its
//!   vertices' bounding box plus 4 cells each side, clipped to the grid), or around the
//!   largest velocity when no cell is named. Lengths in µm, velocities in µm/s, pressure in
//!   Pa, forces in pN (dimensionless cases: solver units).

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use cellflow_core::coupling::health::{HealthIssue, HealthLimits, HealthMonitor};
use cellflow_core::coupling::{CoupledSolver, CoupledState};
use cellflow_core::{Real, Vec3};
use serde::{Deserialize, Serialize};

use crate::config::{cerr, ConfigError, Quantity};
use crate::run_output::{reopen_csv, OutputScales};
use crate::units::Dim;
use crate::vtk::{write_vtp, write_vtr, DataArray, RectilinearGrid, TriangleMesh};

/// What a run does when a health check fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnFailure {
    /// Stop with the diagnosis and a dump (default).
    #[default]
    Stop,
    /// Roll back to the last good state and retry the step in two halves.
    HalveDt,
}

/// `[health]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HealthSection {
    /// Largest relative volume change of a cell from its rest volume.
    #[serde(default = "default_volume")]
    pub max_volume_drift: f64,
    /// Largest relative area change of a cell from its rest area.
    #[serde(default = "default_area")]
    pub max_area_drift: f64,
    /// Smallest triangle area as a fraction of its rest area.
    #[serde(default = "default_ratio")]
    pub min_triangle_area_ratio: f64,
    /// Largest angle (degrees) between the normals of two triangles sharing an edge.
    #[serde(default = "default_fold")]
    pub max_fold_angle: f64,
    /// `stop` or `halve-dt`.
    #[serde(default)]
    pub on_failure: OnFailure,
    /// Rollbacks allowed for one step (halve-dt).
    #[serde(default = "default_retries")]
    pub max_retries: u32,
    /// Smallest sub-step (halve-dt); default `time.dt / 1024`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_dt: Option<Quantity>,
    /// Good steps at a level before the sub-step doubles again (0: never).
    #[serde(default = "default_restore")]
    pub restore_after: u64,
}

fn default_volume() -> f64 {
    HealthLimits::default().max_volume_drift
}
fn default_area() -> f64 {
    HealthLimits::default().max_area_drift
}
fn default_ratio() -> f64 {
    HealthLimits::default().min_triangle_area_ratio
}
fn default_fold() -> f64 {
    HealthLimits::default().max_fold_angle
}
fn default_retries() -> u32 {
    5
}
fn default_restore() -> u64 {
    50
}

impl Default for HealthSection {
    fn default() -> Self {
        HealthSection {
            max_volume_drift: default_volume(),
            max_area_drift: default_area(),
            min_triangle_area_ratio: default_ratio(),
            max_fold_angle: default_fold(),
            on_failure: OnFailure::Stop,
            max_retries: default_retries(),
            min_dt: None,
            restore_after: default_restore(),
        }
    }
}

/// The resolved `[health]` section (solver units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HealthSettings {
    /// The check thresholds (`cfl_limit` = 2 × `time.max_cfl`).
    pub limits: HealthLimits,
    /// The reaction.
    pub on_failure: OnFailure,
    /// Rollbacks allowed for one step.
    pub max_retries: u32,
    /// Smallest sub-step (solver units).
    pub min_dt: Real,
    /// Good steps before the sub-step doubles (0: never).
    pub restore_after: u64,
}

/// Resolves and checks `[health]` (`dt` the case's time step, `ts` the time scale in s).
pub(crate) fn resolve_health(
    h: &HealthSection,
    file: &str,
    dimless: bool,
    ts: Real,
    dt: Real,
    max_cfl: Real,
) -> Result<HealthSettings, ConfigError> {
    let limits = HealthLimits {
        cfl_limit: 2.0 * max_cfl,
        max_volume_drift: h.max_volume_drift,
        max_area_drift: h.max_area_drift,
        min_triangle_area_ratio: h.min_triangle_area_ratio,
        max_fold_angle: h.max_fold_angle,
    };
    limits
        .validate()
        .map_err(|e| cerr(file, "", e.to_string()))?;
    let min_dt = match &h.min_dt {
        None => dt / 1024.0,
        Some(q) => {
            let v = q.si(file, "health.min_dt", Dim::TIME, dimless)? / ts;
            if !(v.is_finite() && v > 0.0 && v <= dt) {
                return Err(cerr(
                    file,
                    "health.min_dt",
                    "must be positive and at most time.dt",
                ));
            }
            v
        }
    };
    if h.max_retries > 60 {
        return Err(cerr(
            file,
            "health.max_retries",
            format!(
                "must be at most 60 (each retry halves the step), got {}",
                h.max_retries
            ),
        ));
    }
    Ok(HealthSettings {
        limits,
        on_failure: h.on_failure,
        max_retries: h.max_retries,
        min_dt,
        restore_after: h.restore_after,
    })
}

/// The `[health]` rows of the case-file reference.
pub(crate) fn reference() -> Vec<(&'static str, &'static str, &'static str, &'static str)> {
    vec![
        (
            "health.max_volume_drift",
            "number",
            "0.05",
            "a coupled run fails when a cell's volume differs from its rest volume by more than this fraction",
        ),
        (
            "health.max_area_drift",
            "number",
            "0.1",
            "… or its area from its rest area by more than this fraction",
        ),
        (
            "health.min_triangle_area_ratio",
            "number in (0, 1)",
            "0.05",
            "… or a triangle's area falls below this fraction of its rest area (a triangle turning over within one step fails too; so do CFL > 2 × time.max_cfl, non-finite values and a failed solid step)",
        ),
        (
            "health.max_fold_angle",
            "degrees in (0, 180)",
            "175",
            "… or the normals of two triangles sharing an edge differ by more than this angle: the membrane creased at the mesh scale (refine the mesh, stiffen it, or lower the capillary number)",
        ),
        (
            "health.on_failure",
            "stop | halve-dt",
            "stop",
            "stop: write failure/step_N/ (diagnosis, cell .vtp, fluid box .vtr) and exit 3; halve-dt: restore the last good state and retry the step as two half steps (logged in health.csv)",
        ),
        (
            "health.max_retries",
            "int ≤ 60",
            "5",
            "rollbacks allowed for one step before the run stops (halve-dt)",
        ),
        (
            "health.min_dt",
            "time",
            "time.dt / 1024",
            "smallest sub-step; a rollback below it stops the run (halve-dt)",
        ),
        (
            "health.restore_after",
            "int",
            "50",
            "good steps at a halved step before it doubles again, up to time.dt (0: never)",
        ),
    ]
}

fn io(path: &Path, e: std::io::Error) -> String {
    format!("{}: {e}", path.display())
}

const HEADER: &str = "step,time,event,level,dt,issue,cell,vertex,triangle,value,limit";

/// `health.csv` of a run directory.
pub struct HealthLog {
    path: PathBuf,
    csv: BufWriter<File>,
}

impl std::fmt::Debug for HealthLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HealthLog")
            .field("path", &self.path)
            .finish()
    }
}

fn opt(v: Option<usize>) -> String {
    v.map(|v| v.to_string()).unwrap_or_default()
}

impl HealthLog {
    /// Creates `DIR/health.csv` (header only).
    pub fn create(dir: &Path) -> Result<HealthLog, String> {
        let path = dir.join("health.csv");
        let mut csv = BufWriter::new(File::create(&path).map_err(|e| io(&path, e))?);
        writeln!(csv, "{HEADER}")
            .and_then(|_| csv.flush())
            .map_err(|e| io(&path, e))?;
        Ok(HealthLog { path, csv })
    }

    /// Reopens `DIR/health.csv` cut after the rows of step ≤ `step` (created if missing).
    pub fn resume(dir: &Path, step: u64) -> Result<HealthLog, String> {
        let path = dir.join("health.csv");
        let csv = reopen_csv(&path, HEADER, step)?;
        Ok(HealthLog { path, csv })
    }

    /// Appends an event row for `issue` (`level`, `dt`: after the event) and flushes.
    pub fn event(
        &mut self,
        event: &str,
        issue: &HealthIssue,
        level: u32,
        dt: Real,
    ) -> Result<(), String> {
        let num = |v: Real| {
            if v.is_nan() {
                String::new()
            } else {
                format!("{v:.6e}")
            }
        };
        writeln!(
            self.csv,
            "{},{:.12e},{event},{level},{:.6e},{},{},{},{},{},{}",
            issue.step,
            issue.time,
            dt,
            issue.kind.name(),
            opt(issue.cell),
            opt(issue.vertex),
            opt(issue.triangle),
            num(issue.value),
            num(issue.limit)
        )
        .and_then(|_| self.csv.flush())
        .map_err(|e| io(&self.path, e))
    }

    /// Appends a `restore` row (the level dropped to `level` before step `step`).
    pub fn restore(&mut self, step: u64, time: Real, level: u32, dt: Real) -> Result<(), String> {
        writeln!(
            self.csv,
            "{step},{time:.12e},restore,{level},{dt:.6e},,,,,,"
        )
        .and_then(|_| self.csv.flush())
        .map_err(|e| io(&self.path, e))
    }
}

/// A new folder `DIR/failure/step_<N>` (suffixed `_2`, `_3`, … if it exists).
fn new_dump_dir(run_dir: &Path, step: u64) -> Result<PathBuf, String> {
    let base = run_dir.join("failure");
    fs::create_dir_all(&base).map_err(|e| io(&base, e))?;
    let name = format!("step_{step:08}");
    for i in 1..10_000 {
        let d = if i == 1 {
            base.join(&name)
        } else {
            base.join(format!("{name}_{i}"))
        };
        match fs::create_dir(&d) {
            Ok(()) => return Ok(d),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io(&d, e)),
        }
    }
    Err(format!("{}: too many failure folders", base.display()))
}

/// Writes the diagnostic dump of `issue` for `state` (see the module docs) with the
/// message `diagnosis`; returns the folder. `force_unit` converts solver forces to pN
/// (1 for dimensionless cases).
#[allow(clippy::too_many_arguments)]
pub fn write_dump(
    run_dir: &Path,
    issue: &HealthIssue,
    diagnosis: &str,
    solver: &CoupledSolver,
    monitor: &HealthMonitor,
    state: &CoupledState,
    scales: OutputScales,
    force_unit: Real,
) -> Result<PathBuf, String> {
    let dir = new_dump_dir(run_dir, issue.step)?;
    let p = dir.join("diagnosis.txt");
    fs::write(&p, format!("{diagnosis}\n")).map_err(|e| io(&p, e))?;
    let cells: Vec<usize> = match issue.cell {
        Some(c) if c < state.cells.len() => vec![c],
        _ => (0..state.cells.len()).collect(),
    };
    let l = scales.length;
    for &c in &cells {
        let (cs, mech) = (&state.cells[c], &solver.cells()[c]);
        let Some(tri) = mech.triangles() else {
            continue;
        };
        let n = cs.x.len();
        let mut f = vec![Vec3::ZERO; n];
        mech.add_forces(&cs.x, &mut f);
        let dt = state.dt_prev;
        let fin = |v: Vec3| if v.is_finite() { v } else { Vec3::ZERO };
        let points: Vec<[f64; 3]> = cs.x.iter().map(|x| (fin(*x) * l).to_array()).collect();
        let finite: Vec<f64> =
            cs.x.iter()
                .map(|x| f64::from(u8::from(x.is_finite())))
                .collect();
        let vel: Vec<[f64; 3]> = (0..n)
            .map(|k| {
                let u = if dt > 0.0 {
                    (cs.x[k] - cs.x_prev[k]) / dt
                } else {
                    Vec3::ZERO
                };
                (fin(u) * scales.velocity).to_array()
            })
            .collect();
        let force: Vec<[f64; 3]> = f
            .iter()
            .map(|v| (fin(*v) * force_unit).to_array())
            .collect();
        let lambda: Vec<[f64; 3]> = cs
            .lambda
            .iter()
            .map(|v| (fin(*v) * force_unit).to_array())
            .collect();
        let named = issue.cell == Some(c);
        let flag_v: Vec<f64> = (0..n)
            .map(|k| f64::from(u8::from(named && issue.vertex == Some(k))))
            .collect();
        let mut ratio = vec![];
        monitor.triangle_area_ratios(c, &cs.x, &mut ratio);
        let mut orient = vec![];
        monitor.triangle_orientation(c, &cs.x, &mut orient);
        ratio.iter_mut().for_each(|r| {
            if !r.is_finite() {
                *r = -1.0;
            }
        });
        let flag_t: Vec<f64> = (0..tri.len())
            .map(|t| f64::from(u8::from(named && issue.triangle == Some(t))))
            .collect();
        let file = dir.join(format!("cell{c}.vtp"));
        write_vtp(
            &file,
            &TriangleMesh {
                points: &points,
                triangles: tri,
            },
            &[
                DataArray::vectors3("velocity", &vel),
                DataArray::vectors3("elastic_force", &force),
                DataArray::vectors3("multiplier", &lambda),
                DataArray::scalars("flagged", &flag_v),
                DataArray::scalars("finite", &finite),
            ],
            &[
                DataArray::scalars("area_ratio", &ratio),
                DataArray::scalars("orientation", &orient),
                DataArray::scalars("flagged", &flag_t),
            ],
        )
        .map_err(|e| e.to_string())?;
    }
    write_fluid_box(&dir, solver, state, &cells, issue.cell.is_some(), scales)?;
    Ok(dir)
}

/// `fluid_box.vtr`: the fluid in the box around `cells` (or the largest velocity).
fn write_fluid_box(
    dir: &Path,
    solver: &CoupledSolver,
    state: &CoupledState,
    cells: &[usize],
    around_cells: bool,
    scales: OutputScales,
) -> Result<(), String> {
    let grid = solver.fluid().grid();
    let (n, h, o) = (grid.n(), grid.h(), grid.origin());
    let mut lo = [usize::MAX; 3];
    let mut hi = [0usize; 3];
    let mut mark = |p: Vec3| {
        for a in 0..3 {
            let i = ((p[a] - o[a]) / h[a]).floor();
            let i = if i.is_finite() {
                i.clamp(0.0, (n[a] - 1) as f64) as usize
            } else {
                continue;
            };
            lo[a] = lo[a].min(i);
            hi[a] = hi[a].max(i);
        }
    };
    let mut any = false;
    if around_cells {
        for &c in cells {
            for p in state.cells[c].x.iter().filter(|p| p.is_finite()) {
                mark(*p);
                any = true;
            }
        }
    }
    if !any {
        let (_, _, pos, _) =
            cellflow_core::fluid::stepper::locate_max_velocity(grid, &state.fluid.u);
        mark(pos);
    }
    if lo[0] == usize::MAX {
        lo = [0; 3];
        hi = [n[0] - 1, n[1] - 1, n[2] - 1];
    }
    let pad = 4;
    let start: [usize; 3] = std::array::from_fn(|a| lo[a].saturating_sub(pad));
    let end: [usize; 3] = std::array::from_fn(|a| (hi[a] + pad).min(n[a] - 1));
    let count: [usize; 3] = std::array::from_fn(|a| end[a] - start[a] + 1);
    let total = count[0] * count[1] * count[2];
    let mut vel = Vec::with_capacity(3 * total);
    let mut pre = Vec::with_capacity(total);
    let u = &state.fluid.u;
    let clean = |v: f64| if v.is_finite() { v } else { f64::NAN };
    for k in start[2]..=end[2] {
        for j in start[1]..=end[1] {
            for i in start[0]..=end[0] {
                let (ii, jj, kk) = (i as isize, j as isize, k as isize);
                let ux = 0.5
                    * (u.x.data()[u.x.index(ii, jj, kk)] + u.x.data()[u.x.index(ii + 1, jj, kk)]);
                let uy = 0.5
                    * (u.y.data()[u.y.index(ii, jj, kk)] + u.y.data()[u.y.index(ii, jj + 1, kk)]);
                let uz = 0.5
                    * (u.z.data()[u.z.index(ii, jj, kk)] + u.z.data()[u.z.index(ii, jj, kk + 1)]);
                vel.extend([ux, uy, uz].map(|v| clean(v * scales.velocity)));
                pre.push(clean(state.fluid.p.get(i, j, k) * scales.pressure));
            }
        }
    }
    let coords: Vec<Vec<f64>> = (0..3)
        .map(|a| {
            (start[a]..=end[a] + 1)
                .map(|i| (o[a] + i as f64 * h[a]) * scales.length)
                .collect()
        })
        .collect();
    let file = dir.join("fluid_box.vtr");
    write_vtr(
        &file,
        &RectilinearGrid {
            x: &coords[0],
            y: &coords[1],
            z: &coords[2],
        },
        &[
            DataArray::vectors("velocity", &vel),
            DataArray::scalars("pressure", &pre),
        ],
    )
    .map_err(|e| e.to_string())
}
