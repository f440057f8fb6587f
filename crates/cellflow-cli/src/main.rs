//! The `cellflow` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "cellflow",
    version,
    about = "Deformable cells in incompressible flow (Hao, Xu, Liu & Lin 2014)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a case file.
    Run {
        /// The case file (TOML).
        case: PathBuf,
        /// Output directory (default runs/<case.name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a case-file value: --set time.steps=10 --set 'fluid.viscosity="2e-3 Pa*s"'.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Replace an existing run directory.
        #[arg(long)]
        force: bool,
    },
    /// Parse and resolve a case file, print it with its derived numbers; run nothing.
    Check {
        /// The case file (TOML).
        case: PathBuf,
        /// Override a case-file value.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Timing runs: `fluid` (projection step and solvers).
    Bench {
        /// What to time: fluid.
        name: String,
        /// Grid sizes (cells per side) for `fluid`.
        #[arg(long, value_delimiter = ',', default_value = "64,128")]
        sizes: Vec<usize>,
        /// Timed repetitions per measurement (median reported).
        #[arg(long, default_value_t = 10)]
        reps: usize,
    },
    /// Run a named validation and write NAME.json, NAME.md and NAME.png.
    Validate {
        /// Validation name (see --list).
        name: Option<String>,
        /// Reduced variant (the one CI runs).
        #[arg(long)]
        quick: bool,
        /// Output directory.
        #[arg(long, default_value = "docs/validation")]
        out: PathBuf,
        /// List the validations.
        #[arg(long)]
        list: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode, String> {
    match cli.command {
        Command::Run {
            case,
            out,
            set,
            force,
        } => run_case(&case, out, &set, force),
        Command::Check { case, set } => {
            let rc = cellflow_io::config::load_case(&case, &set).map_err(|e| e.to_string())?;
            print!("{}", cellflow_io::config::resolved_toml(&rc));
            print_derived(&rc);
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench { name, sizes, reps } => match name.as_str() {
            "fluid" => {
                let (table, _) = cellflow_validation::bench_fluid::bench_fluid(&sizes, reps)?;
                print_table(&table);
                Ok(ExitCode::SUCCESS)
            }
            other => Err(format!("unknown benchmark '{other}' (known: fluid)")),
        },
        Command::Validate {
            name,
            quick,
            out,
            list,
        } => {
            let reg = cellflow_validation::registry();
            if list || name.is_none() {
                for (n, d, _) in &reg {
                    println!("{n:<24} {d}");
                }
                return Ok(ExitCode::SUCCESS);
            }
            let name = name.unwrap_or_default();
            let (_, _, f) = reg.iter().find(|(n, _, _)| *n == name).ok_or_else(|| {
                format!(
                    "unknown validation '{name}'; `cellflow validate --list` shows the known ones"
                )
            })?;
            let rep = f(quick)?;
            let files = rep.write(&out)?;
            println!("{}", rep.markdown());
            for f in files {
                println!("wrote {}", f.display());
            }
            Ok(if rep.passed() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(2)
            })
        }
    }
}

fn print_table(t: &cellflow_validation::report::Table) {
    println!("{}\n", t.title);
    println!("| {} |", t.header.join(" | "));
    println!("|{}|", vec!["---"; t.header.len()].join("|"));
    for r in &t.rows {
        println!("| {} |", r.join(" | "));
    }
}

fn print_derived(rc: &cellflow_io::config::ResolvedCase) {
    let d = rc.derived;
    println!("\n# derived");
    println!(
        "# grid             {:?} cells, h = {:?} (solver units)",
        rc.grid.n(),
        rc.grid.h()
    );
    if rc.file.case.units == cellflow_io::config::UnitSystem::Dimensionless {
        println!("# scales           dimensionless case: solver units throughout");
    } else {
        println!("# scales           L_c = {:.4e} m, U_c = {:.4e} m/s, t_c = L_c/U_c = {:.4e} s, rho = {:.4e} kg/m^3", rc.length_scale, rc.velocity_scale, d.time_scale, rc.density);
    }
    println!("# Reynolds         {:.4e}", d.reynolds);
    println!(
        "# time step        {:.4e} (solver units) = {:.4e} s, {} steps to t = {:.4e}",
        rc.dt,
        rc.dt * d.time_scale,
        rc.steps,
        d.end_time
    );
    println!(
        "# CFL              {:.4} (limit time.max_cfl = {})",
        d.cfl, rc.file.time.max_cfl
    );
    println!(
        "# viscous number   {:.4e} (nu dt / h^2; Crank-Nicolson: no stability limit)",
        d.viscous_number
    );
    for w in &rc.warnings {
        println!("# warning: {w}");
    }
}

fn run_case(
    path: &std::path::Path,
    out: Option<PathBuf>,
    set: &[String],
    force: bool,
) -> Result<ExitCode, String> {
    use cellflow_core::fluid::FluidSolver;
    use cellflow_io::run_output::{OutputScales, RunDir};
    let rc = cellflow_io::config::load_case(path, set).map_err(|e| e.to_string())?;
    for w in &rc.warnings {
        eprintln!("warning: {w}");
    }
    let mut solver = FluidSolver::new(rc.grid.clone(), rc.boundaries.clone(), rc.params.clone())
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut state = rc.initial_state().map_err(|e| e.to_string())?;
    solver.prepare(&mut state);
    let dimless = rc.file.case.units == cellflow_io::config::UnitSystem::Dimensionless;
    let scales = if dimless {
        OutputScales::identity()
    } else {
        OutputScales {
            length: rc.length_scale * 1e6,
            velocity: rc.velocity_scale * 1e6,
            pressure: rc.density * rc.velocity_scale * rc.velocity_scale,
            time: rc.derived.time_scale,
        }
    };
    let dir = out.unwrap_or_else(|| PathBuf::from("runs").join(&rc.file.case.name));
    let mut run = RunDir::create(
        &dir,
        force,
        &cellflow_io::config::resolved_toml(&rc),
        scales,
    )?;
    println!(
        "cellflow run {}: {} steps of dt = {:.4e}, Re = {:.4e}, CFL = {:.3}, output in {}",
        path.display(),
        rc.steps,
        rc.dt,
        rc.derived.reynolds,
        rc.derived.cfl,
        dir.display()
    );
    run.fields(&solver, &state)?;
    let bar = indicatif::ProgressBar::new(rc.steps);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} steps  {per_sec}  ETA {eta}  {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let start = std::time::Instant::now();
    let hmin = rc
        .grid
        .h()
        .iter()
        .zip(rc.grid.topology())
        .filter(|(_, t)| *t != cellflow_core::grid::Topology::Flat)
        .map(|(h, _)| *h)
        .fold(f64::INFINITY, f64::min);
    let every_f = rc.file.output.fields_every;
    let every_d = rc.file.output.diagnostics_every.max(1);
    for n in 1..=rc.steps {
        let stats = match solver.step(&mut state, None, rc.dt) {
            Ok(s) => s,
            Err(e) => {
                bar.abandon();
                return Err(format!("step {n} (t = {:.6e}): {e}; the run stopped, outputs up to the previous step are in {}", state.time, dir.display()));
            }
        };
        let cfl = stats.max_velocity * rc.dt / hmin;
        if cfl > 2.0 * rc.file.time.max_cfl {
            bar.abandon();
            let (c, idx, pos, v) =
                cellflow_core::fluid::stepper::locate_max_velocity(&rc.grid, &state.u);
            return Err(format!(
                "step {n} (t = {:.6e}): unstable, CFL {cfl:.3} > 2 x time.max_cfl; largest velocity {c} = {v:.4e} at face {idx:?}, position ({:.4}, {:.4}, {:.4}); outputs up to the previous step are in {}",
                state.time, pos.x, pos.y, pos.z, dir.display()
            ));
        }
        if n % every_d == 0 || n == rc.steps {
            run.diagnostics(&state, &stats, start.elapsed().as_secs_f64())?;
        }
        if (every_f > 0 && n % every_f == 0) || n == rc.steps {
            run.fields(&solver, &state)?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    println!(
        "done: {} steps in {:.2} s ({:.1} steps/s)",
        rc.steps,
        start.elapsed().as_secs_f64(),
        rc.steps as f64 / start.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}
