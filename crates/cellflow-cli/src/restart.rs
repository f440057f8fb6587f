//! Checkpoints and restarts of `cellflow run`: how a run starts (fresh, or continued from a
//! checkpoint), the checkpoint schedule, and Ctrl-C / SIGTERM.
//!
//! The run loops call this module at three places: [`Start::new`] before anything is
//! built, the `Start` accessors to get the state and the open run directory, and
//! [`Checkpoints::after_fluid_step`] / [`Checkpoints::after_coupled_step`] after the
//! outputs of every step. The file format and the run-directory truncation live in
//! `cellflow_io::checkpoint` and `cellflow_io::run_output`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use cellflow_core::coupling::{CoupledSolver, CoupledState};
use cellflow_core::fluid::FluidState;
use cellflow_io::cell_output::CellOutput;
use cellflow_io::checkpoint::{self, Checkpoint, CheckpointDir, Kind};
use cellflow_io::config::{resolved_toml, ResolvedCase};
use cellflow_io::run_output::{OutputScales, RunDir};

/// Exit status of a run stopped by Ctrl-C / SIGTERM after writing its checkpoint
/// (128 + SIGINT, as shells report an interrupted command).
pub const INTERRUPTED: u8 = 130;

/// Interrupts received (Ctrl-C, SIGTERM, SIGHUP).
static SIGNALS: AtomicUsize = AtomicUsize::new(0);

/// Installs the Ctrl-C / SIGTERM handler (once per process): the first signal lets the
/// current step finish, writes a checkpoint and stops the run; a second one quits at once.
pub fn install_signal_handler() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let r = ctrlc::set_handler(|| {
            if SIGNALS.fetch_add(1, Ordering::SeqCst) == 0 {
                eprintln!(
                    "\ninterrupt: finishing the current step, then writing a checkpoint (interrupt again to quit at once, without one)"
                );
            } else {
                eprintln!("\nsecond interrupt: quitting without a checkpoint");
                std::process::exit(INTERRUPTED as i32);
            }
        });
        if let Err(e) = r {
            eprintln!("warning: cannot install the Ctrl-C / SIGTERM handler ({e}); an interrupt stops the run without a checkpoint");
        }
    });
}

fn stop_requested() -> bool {
    SIGNALS.load(Ordering::SeqCst) > 0
}

/// A run continued from a checkpoint.
pub struct Resumed {
    ckpt: Checkpoint,
    file: PathBuf,
    run_dir: PathBuf,
}

/// How a run starts.
pub enum Start {
    /// From the case's initial condition.
    Fresh,
    /// From a checkpoint.
    Resume(Box<Resumed>),
    /// The checkpoint is already at the case's last step: nothing to run.
    Done,
}

fn case_dir_of(case: &Path) -> Option<PathBuf> {
    let dir = match case.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::canonicalize(dir).ok()
}

/// The case of the newest checkpoint of run directory `run_dir` (`cellflow resume`):
/// `(checkpoint file, resolved case text, directory of the original case file)`.
pub fn resume_case(run_dir: &Path) -> Result<(PathBuf, String, Option<PathBuf>), String> {
    let file = checkpoint::locate(run_dir)?;
    let ckpt = Checkpoint::read(&file).map_err(|e| e.to_string())?;
    Ok((
        file,
        ckpt.header.case.clone(),
        ckpt.header.case_dir.map(PathBuf::from),
    ))
}

impl Start {
    /// `restart`: the `--restart` argument (a checkpoint file, a run directory or its
    /// `checkpoints` folder; the newest checkpoint is taken). Reads and checks the
    /// checkpoint against `rc` (kind of run, grid, vertex counts, case), adopts its time
    /// step into `rc` (so a changed `time.end`/`time.steps` cannot perturb it by an ulp),
    /// and picks the run directory (`out`, else the one holding the checkpoint).
    pub fn new(
        rc: &mut ResolvedCase,
        restart: Option<&Path>,
        out: Option<&Path>,
    ) -> Result<Start, String> {
        let Some(arg) = restart else {
            return Ok(Start::Fresh);
        };
        let file = checkpoint::locate(arg)?;
        let ckpt = Checkpoint::read(&file).map_err(|e| e.to_string())?;
        let (kind, nv): (Kind, Vec<usize>) = if rc.cells.is_empty() {
            (Kind::Fluid, vec![])
        } else {
            (
                Kind::Coupled,
                rc.cells.iter().map(|c| c.positions.len()).collect(),
            )
        };
        ckpt.check_compatible(kind, &rc.grid, &nv, &resolved_toml(rc))
            .map_err(|e| e.to_string())?;
        let dt = ckpt.scalar("run.dt").map_err(|e| e.to_string())?;
        if (dt - rc.dt).abs() > 1e-12 * dt.abs().max(rc.dt.abs()) {
            return Err(format!(
                "{}: the time step differs: the checkpoint ran with dt = {dt:e}, this case gives dt = {:e} (time.end / time.steps = {} changed it; keep time.end a multiple of the step)",
                file.display(),
                rc.dt,
                rc.steps
            ));
        }
        rc.dt = dt;
        let step = ckpt.header.step;
        if step >= rc.steps {
            println!(
                "{}: the checkpoint is at step {step} and the case ends at step {}: nothing to run (raise time.steps or time.end to continue)",
                file.display(),
                rc.steps
            );
            return Ok(Start::Done);
        }
        let run_dir = match out {
            Some(o) => o.to_path_buf(),
            None => checkpoint::run_dir_of(&file).ok_or_else(|| {
                format!(
                    "{}: the checkpoint is not in a run directory's checkpoints/ folder; give the run directory to continue with --out",
                    file.display()
                )
            })?,
        };
        Ok(Start::Resume(Box::new(Resumed {
            ckpt,
            file,
            run_dir,
        })))
    }

    /// Whether nothing is left to run.
    pub fn is_done(&self) -> bool {
        matches!(self, Start::Done)
    }

    /// Whether the run starts from its initial condition (and writes its step-0 outputs).
    pub fn is_fresh(&self) -> bool {
        matches!(self, Start::Fresh)
    }

    /// The step the loop starts after.
    pub fn first_step(&self) -> u64 {
        match self {
            Start::Resume(r) => r.ckpt.header.step,
            _ => 0,
        }
    }

    /// The run directory: the continued one, else `out`, else `runs/<case.name>`.
    pub fn dir(&self, out: Option<PathBuf>, rc: &ResolvedCase) -> PathBuf {
        match self {
            Start::Resume(r) => r.run_dir.clone(),
            _ => out.unwrap_or_else(|| PathBuf::from("runs").join(&rc.file.case.name)),
        }
    }

    /// The fluid state to start from (ghosts filled by the caller's `prepare`).
    pub fn fluid_state(&self, rc: &ResolvedCase) -> Result<FluidState, String> {
        match self {
            Start::Resume(r) => r.ckpt.fluid_state(&rc.grid).map_err(|e| e.to_string()),
            _ => rc.initial_state().map_err(|e| e.to_string()),
        }
    }

    /// The coupled state to start from, ghosts filled.
    pub fn coupled_state(
        &self,
        solver: &CoupledSolver,
        rc: &ResolvedCase,
        case: &Path,
    ) -> Result<CoupledState, String> {
        match self {
            Start::Resume(r) => {
                let mut s = r.ckpt.coupled_state(&rc.grid).map_err(|e| e.to_string())?;
                solver.fluid().prepare(&mut s.fluid);
                Ok(s)
            }
            _ => cellflow_io::solver::initial_coupled_state(rc, solver)
                .map_err(|e| format!("{}: {e}", case.display())),
        }
    }

    /// Creates the run directory (fresh), or reopens it cut after the checkpoint's step
    /// (and drops the checkpoints of later steps).
    pub fn open_run_dir(
        &self,
        dir: &Path,
        force: bool,
        rc: &ResolvedCase,
        scales: OutputScales,
    ) -> Result<RunDir, String> {
        match self {
            Start::Resume(r) => {
                let step = r.ckpt.header.step;
                let run = RunDir::resume(dir, &resolved_toml(rc), scales, step)?;
                CheckpointDir::new(dir, 1)
                    .remove_after(step)
                    .map_err(|e| e.to_string())?;
                Ok(run)
            }
            _ => RunDir::create(dir, force, &resolved_toml(rc), scales),
        }
    }

    /// Creates or reopens the cell outputs.
    pub fn open_cell_output(
        &self,
        dir: &Path,
        scales: OutputScales,
        force_unit_pn: f64,
    ) -> Result<CellOutput, String> {
        match self {
            Start::Resume(r) => CellOutput::resume(dir, scales, force_unit_pn, &r.ckpt),
            _ => CellOutput::create(dir, scales, force_unit_pn),
        }
    }

    /// A named array of the checkpoint the run continues from (`None` for a fresh run or
    /// a checkpoint without it).
    pub fn checkpoint_array(&self, name: &str) -> Option<&[f64]> {
        match self {
            Start::Resume(r) => r.ckpt.get(name),
            _ => None,
        }
    }

    /// The start of the run's wall clock (moved back by the seconds already run).
    pub fn clock(&self) -> Instant {
        let now = Instant::now();
        let past = match self {
            Start::Resume(r) => r.ckpt.scalar("run.wall_s").unwrap_or(0.0),
            _ => 0.0,
        };
        if past.is_finite() && past > 0.0 {
            now.checked_sub(Duration::from_secs_f64(past))
                .unwrap_or(now)
        } else {
            now
        }
    }

    /// The line printed when a run continues (`None` for a fresh run).
    pub fn describe(&self) -> Option<String> {
        match self {
            Start::Resume(r) => Some(format!(
                "continuing from {} (step {}, t = {:.6e})",
                r.file.display(),
                r.ckpt.header.step,
                r.ckpt.scalar("fluid.time").unwrap_or(f64::NAN)
            )),
            _ => None,
        }
    }

    /// The checkpoint schedule of the run.
    pub fn checkpoints(
        &self,
        rc: &ResolvedCase,
        case: &Path,
        dir: &Path,
    ) -> Result<Checkpoints, String> {
        let o = &rc.file.output;
        let interval = rc.checkpoint_interval().map_err(|e| e.to_string())?;
        let (case_dir, time) = match self {
            Start::Resume(r) => (
                r.ckpt.header.case_dir.clone().map(PathBuf::from),
                r.ckpt.scalar("fluid.time").unwrap_or(0.0),
            ),
            _ => (case_dir_of(case), 0.0),
        };
        Ok(Checkpoints {
            dir: CheckpointDir::new(dir, o.checkpoint_keep.max(1) as usize),
            run_dir: dir.to_path_buf(),
            every: o.checkpoint_every,
            interval,
            bucket: interval.map(|t| bucket(time, t)).unwrap_or(0.0),
            case: resolved_toml(rc),
            case_dir,
            dt: rc.dt,
        })
    }
}

fn bucket(time: f64, interval: f64) -> f64 {
    (time / interval + 1e-9).floor()
}

/// When to write checkpoints, and where.
pub struct Checkpoints {
    dir: CheckpointDir,
    run_dir: PathBuf,
    every: u64,
    interval: Option<f64>,
    bucket: f64,
    case: String,
    case_dir: Option<PathBuf>,
    dt: f64,
}

impl Checkpoints {
    fn due(&mut self, n: u64, last: u64, time: f64) -> bool {
        let mut due = self.every > 0 && n % self.every == 0;
        if let Some(t) = self.interval {
            let b = bucket(time, t);
            if b > self.bucket {
                self.bucket = b;
                due = true;
            }
        }
        due || (n == last && (self.every > 0 || self.interval.is_some()))
    }

    /// `(write a checkpoint, stop after it)` after step `n` of `last` at `time`.
    fn decide(&mut self, n: u64, last: u64, time: f64) -> (bool, bool) {
        let due = self.due(n, last, time);
        let stop = stop_requested() && n < last;
        (due || stop, stop)
    }

    fn save(
        &self,
        ckpt: &Checkpoint,
        stop: bool,
        last: u64,
        bar: &indicatif::ProgressBar,
    ) -> Result<Option<ExitCode>, String> {
        let file = self.dir.save(ckpt).map_err(|e| e.to_string())?;
        if !stop {
            return Ok(None);
        }
        bar.abandon();
        eprintln!(
            "interrupted after step {} of {last} (t = {:.6e}): checkpoint written to {}; continue with `cellflow resume {}`",
            ckpt.header.step,
            ckpt.get("fluid.time").map_or(f64::NAN, |t| t[0]),
            file.display(),
            self.run_dir.display()
        );
        Ok(Some(ExitCode::from(INTERRUPTED)))
    }

    /// After step `n` of `last` and its outputs: writes a checkpoint if one is due, or if
    /// an interrupt came (then returns the exit code the run stops with).
    pub fn after_fluid_step(
        &mut self,
        n: u64,
        last: u64,
        state: &FluidState,
        grid: &cellflow_core::grid::Grid,
        clock: Instant,
        bar: &indicatif::ProgressBar,
    ) -> Result<Option<ExitCode>, String> {
        let (write, stop) = self.decide(n, last, state.time);
        if !write {
            return Ok(None);
        }
        let mut c =
            Checkpoint::of_fluid(state, grid, self.dt, &self.case, self.case_dir.as_deref());
        c.push("run.wall_s", vec![clock.elapsed().as_secs_f64()]);
        self.save(&c, stop, last, bar)
    }

    /// As [`Self::after_fluid_step`], for a coupled run (with the cell writer's state and
    /// the `extra` named arrays, e.g. the health guard's).
    #[allow(clippy::too_many_arguments)]
    pub fn after_coupled_step(
        &mut self,
        n: u64,
        last: u64,
        state: &CoupledState,
        grid: &cellflow_core::grid::Grid,
        cells_out: &CellOutput,
        extra: &dyn Fn() -> Vec<(&'static str, Vec<f64>)>,
        clock: Instant,
        bar: &indicatif::ProgressBar,
    ) -> Result<Option<ExitCode>, String> {
        let (write, stop) = self.decide(n, last, state.fluid.time);
        if !write {
            return Ok(None);
        }
        let mut c =
            Checkpoint::of_coupled(state, grid, self.dt, &self.case, self.case_dir.as_deref());
        for (name, v) in cells_out.checkpoint_arrays().into_iter().chain(extra()) {
            c.push(name, v);
        }
        c.push("run.wall_s", vec![clock.elapsed().as_secs_f64()]);
        self.save(&c, stop, last, bar)
    }
}
