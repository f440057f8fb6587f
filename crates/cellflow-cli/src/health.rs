//! Health checks in the coupled run loop, and what a run does when one fails.
//!
//! [`Guard::step`] takes case step `n` (of size `time.dt`) as `2^level` sub-steps of
//! `time.dt / 2^level` and checks the state after each
//! ([`cellflow_core::coupling::health`]). With `health.on_failure = "stop"` the level is
//! always 0 and the first failure ends the run. With `"halve-dt"` the state before step
//! `n` is kept in memory (copied into preallocated buffers, no allocation per step); on a
//! failure it is restored, the level rises by one (Δt halves) and step `n` is retried —
//! at most `health.max_retries` times for one step and never below `health.min_dt`.
//! After `health.restore_after` good steps at a level, the level drops by one (Δt doubles,
//! up to `time.dt`). Every rollback and restore is a row of `health.csv`; the level and
//! the good-step count travel in checkpoints (`health.level`, `health.streak`), so a
//! continued run is bit-identical. Step numbers, output schedules and the end time are
//! those of the case: a step at level `L` is `2^L` solver steps that end at the same time.
//!
//! [`Guard::fail`] is the reaction to a final failure: it prints the diagnosis, writes
//! `failure/step_N/` ([`cellflow_io::health::write_dump`]), names the newest checkpoint —
//! never touched: checkpoints are only written after good steps — and how to continue
//! from it, and gives exit status [`HEALTH_FAILURE`].

use std::path::Path;
use std::process::ExitCode;

use cellflow_core::coupling::health::{copy_state, HealthIssue, HealthMonitor, IssueKind};
use cellflow_core::coupling::{CoupledSolver, CoupledState, CoupledStepStats};
use cellflow_io::config::ResolvedCase;
use cellflow_io::health::{HealthLog, HealthSettings, OnFailure};
use cellflow_io::run_output::OutputScales;

use crate::restart::Start;

/// Exit status of a run stopped by a failed health check.
pub const HEALTH_FAILURE: u8 = 3;

/// The `cellflow check` line of the health settings of a case with cells.
pub fn describe(rc: &ResolvedCase) -> Option<String> {
    if rc.cells.is_empty() {
        return None;
    }
    let h = &rc.health;
    let l = &h.limits;
    let mut s = format!(
        "# health           a step fails above CFL {}, |V/V0 - 1| > {}, |A/A0 - 1| > {}, a triangle below {} of its rest area or turned over, neighbouring triangles folded beyond {}°, non-finite values, a failed solid step; on failure: ",
        l.cfl_limit, l.max_volume_drift, l.max_area_drift, l.min_triangle_area_ratio, l.max_fold_angle
    );
    match h.on_failure {
        OnFailure::Stop => s.push_str("stop (dump, exit 3)"),
        OnFailure::HalveDt => s.push_str(&format!(
            "halve dt (at most {} rollbacks per step, dt >= {:.4e}, doubled again after {} good steps)",
            h.max_retries, h.min_dt, h.restore_after
        )),
    }
    Some(s)
}

/// The health checks and the rollback state of a coupled run.
pub struct Guard {
    monitor: HealthMonitor,
    saved: Option<(CoupledState, HealthMonitor)>,
    settings: HealthSettings,
    dt: f64,
    level: u32,
    streak: u64,
    rollbacks: u64,
    log: HealthLog,
}

impl Guard {
    /// The guard of a run of `rc` starting (or continuing, `begin`) from `state`, logging
    /// into run directory `dir`.
    pub fn new(
        rc: &ResolvedCase,
        solver: &CoupledSolver,
        state: &CoupledState,
        dir: &Path,
        begin: &Start,
    ) -> Result<Guard, String> {
        let rest: Vec<&[cellflow_core::Vec3]> =
            rc.cells.iter().map(|c| c.positions.as_slice()).collect();
        let monitor = HealthMonitor::new(solver, &rest, state, rc.health.limits)
            .map_err(|e| format!("health checks: {e}"))?;
        let settings = rc.health;
        let saved =
            (settings.on_failure == OnFailure::HalveDt).then(|| (state.clone(), monitor.clone()));
        let scalar = |name: &str| {
            begin
                .checkpoint_array(name)
                .and_then(|v| v.first().copied())
        };
        let level = scalar("health.level").unwrap_or(0.0);
        let streak = scalar("health.streak").unwrap_or(0.0);
        let log = if begin.is_fresh() {
            HealthLog::create(dir)?
        } else {
            HealthLog::resume(dir, begin.first_step())?
        };
        let level = if settings.on_failure == OnFailure::HalveDt && level.is_finite() {
            level.clamp(0.0, 60.0) as u32
        } else {
            0
        };
        Ok(Guard {
            monitor,
            saved,
            settings,
            dt: rc.dt,
            level,
            streak: if streak.is_finite() && streak > 0.0 {
                streak as u64
            } else {
                0
            },
            rollbacks: 0,
            log,
        })
    }

    /// The sub-step in use.
    pub fn dt(&self) -> f64 {
        self.dt / f64::powi(2.0, self.level as i32)
    }

    /// The guard's state for a checkpoint.
    pub fn checkpoint_arrays(&self) -> Vec<(&'static str, Vec<f64>)> {
        vec![
            ("health.level", vec![f64::from(self.level)]),
            ("health.streak", vec![self.streak as f64]),
        ]
    }

    /// One attempt at step `n` at the current level: the statistics of its last sub-step.
    fn attempt(
        &mut self,
        solver: &mut CoupledSolver,
        state: &mut CoupledState,
        n: u64,
    ) -> Result<CoupledStepStats, Box<HealthIssue>> {
        let sub = 1u64 << self.level;
        let dt = self.dt();
        let t_start = state.fluid.time;
        let mut last = None;
        for _ in 0..sub {
            let t0 = state.fluid.time;
            let stats = solver
                .step(state, dt)
                .map_err(|e| Box::new(self.monitor.step_failed(n, t0, dt, e)))?;
            self.monitor.check(n, t0, dt, state, &stats)?;
            last = Some(stats);
        }
        if sub > 1 {
            // The case's step count and time grid: 2^level sub-steps make one step.
            state.fluid.step = n;
            state.fluid.time = t_start + self.dt;
        }
        Ok(last.unwrap_or_default())
    }

    /// Takes step `n` (see the module docs). On `Err` the state is the failed one (for
    /// the dump) and the issue is final.
    pub fn step(
        &mut self,
        solver: &mut CoupledSolver,
        state: &mut CoupledState,
        n: u64,
    ) -> Result<CoupledStepStats, Box<HealthIssue>> {
        let mut retries = 0;
        loop {
            let issue = match self.attempt(solver, state, n) {
                Ok(stats) => {
                    self.accepted(state, n);
                    return Ok(stats);
                }
                Err(issue) => issue,
            };
            let Some((good, good_monitor)) = self.saved.as_ref() else {
                return Err(issue);
            };
            let next = self.dt / f64::powi(2.0, self.level as i32 + 1);
            if retries >= self.settings.max_retries || next < self.settings.min_dt {
                return Err(issue);
            }
            retries += 1;
            self.rollbacks += 1;
            self.level += 1;
            self.streak = 0;
            if copy_state(state, good).is_err() {
                return Err(issue);
            }
            self.monitor.copy_from(good_monitor);
            eprintln!(
                "rollback: {issue}; retrying step {n} with dt = {next:.4e} (level {})",
                self.level
            );
            if let Err(e) = self.log.event("rollback", &issue, self.level, next) {
                eprintln!("warning: {e}");
            }
        }
    }

    fn accepted(&mut self, state: &CoupledState, n: u64) {
        let Some((good, good_monitor)) = self.saved.as_mut() else {
            return;
        };
        // Cannot fail: the saved state was cloned from this run's state.
        let _ = copy_state(good, state);
        good_monitor.copy_from(&self.monitor);
        self.streak += 1;
        let after = self.settings.restore_after;
        if self.level > 0 && after > 0 && self.streak >= after {
            self.level -= 1;
            self.streak = 0;
            if let Err(e) = self.log.restore(n, state.fluid.time, self.level, self.dt()) {
                eprintln!("warning: {e}");
            }
        }
    }

    /// Stops the run after the final failure `issue` (see the module docs); `state` is
    /// the failed state. Returns the exit status ([`HEALTH_FAILURE`]).
    pub fn fail(
        &mut self,
        issue: &HealthIssue,
        solver: &CoupledSolver,
        state: &CoupledState,
        dir: &Path,
        scales: OutputScales,
        force_unit: f64,
    ) -> Result<ExitCode, String> {
        let _ = self.log.event("failure", issue, self.level, self.dt());
        let mut text = format!("health check failed at {issue}");
        if matches!(issue.kind, IssueKind::Cfl) {
            let grid = solver.fluid().grid();
            let (c, idx, pos, v) =
                cellflow_core::fluid::stepper::locate_max_velocity(grid, &state.fluid.u);
            text.push_str(&format!(
                "; largest velocity {c} = {v:.4e} at face {idx:?}, position ({:.4}, {:.4}, {:.4})",
                pos.x, pos.y, pos.z
            ));
        }
        if self.settings.on_failure == OnFailure::HalveDt {
            text.push_str(&format!(
                "; halve-dt gave up after {} rollbacks in this run (health.max_retries = {}, health.min_dt = {:.4e})",
                self.rollbacks, self.settings.max_retries, self.settings.min_dt
            ));
        }
        let dump = cellflow_io::health::write_dump(
            dir,
            issue,
            &text,
            solver,
            &self.monitor,
            state,
            scales,
            force_unit,
        );
        eprintln!("error: {text}");
        match dump {
            Ok(d) => eprintln!(
                "diagnostic dump (cell .vtp, fluid box .vtr, diagnosis.txt): {}",
                d.display()
            ),
            Err(e) => eprintln!("warning: cannot write the diagnostic dump: {e}"),
        }
        let folder = dir.join(cellflow_io::checkpoint::DIR_NAME);
        let last = cellflow_io::checkpoint::list(&folder)
            .ok()
            .and_then(|v| v.last().cloned());
        match last {
            Some((step, file)) => eprintln!(
                "last good checkpoint: {} (step {step}); continue from it with `cellflow resume {}`, e.g. with --set health.on_failure=\"halve-dt\" to retry with smaller steps",
                file.display(),
                dir.display()
            ),
            None => eprintln!(
                "no checkpoint was written (set output.checkpoint_every to continue a run from one); rerun with a smaller time.dt or --set health.on_failure=\"halve-dt\""
            ),
        }
        eprintln!(
            "outputs up to the previous output step are in {}",
            dir.display()
        );
        Ok(ExitCode::from(HEALTH_FAILURE))
    }
}
