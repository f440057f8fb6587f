//! The `cellflow` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod coupled_run;
mod health;
mod mesh_cmd;
mod pack_cmd;
mod restart;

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
        #[arg(long, conflicts_with = "restart")]
        force: bool,
        /// Continue from a checkpoint: a checkpoint file, or a run directory (its newest
        /// checkpoint). Appends to that run directory (or --out), cut after the checkpoint's step.
        #[arg(long, value_name = "DIR_OR_FILE")]
        restart: Option<PathBuf>,
    },
    /// Continue a run directory from its newest checkpoint, with the case stored in it.
    Resume {
        /// The run directory.
        run_dir: PathBuf,
        /// Override a case-file value, e.g. --set time.steps=2000 to run further.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Generate, inspect and convert membrane meshes.
    Mesh {
        #[command(subcommand)]
        command: mesh_cmd::MeshCommand,
    },
    /// Print the case-file reference (every key, its unit, default and meaning) as Markdown.
    Keys,
    /// Parse and resolve a case file, print it with its derived numbers and time-step
    /// bounds; for cases with cells, measure the coupled step's stability bound (a short
    /// probe from the initial state) and refuse a time step beyond it.
    Check {
        /// The case file (TOML).
        case: PathBuf,
        /// Override a case-file value.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Accept a time step beyond the measured bound (print a warning instead).
        #[arg(long)]
        force: bool,
        /// Coupled steps per probed time step (each probe runs twice this many steps).
        #[arg(long, default_value_t = 100)]
        probe_steps: usize,
        /// Skip the stability probe (only parse, resolve and build).
        #[arg(long)]
        no_probe: bool,
    },
    /// Run the `[packing]` of a case and write the placed cells as `[[cells]]` entries
    /// (centre and rotation) that can replace the section; prints the fraction, gap and time.
    Pack {
        /// The case file (TOML) with a `[packing]` section.
        case: PathBuf,
        /// The file to write the `[[cells]]` entries to.
        #[arg(long)]
        out: PathBuf,
        /// Override a case-file value, e.g. --set packing.seed=2.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Overwrite an existing output file.
        #[arg(long)]
        force: bool,
    },
    /// Timing runs: `fluid` (projection step and solvers), `membrane` (membrane forces),
    /// `levelset` (level-set bending), `coupling` (spreading/interpolation, coupled step),
    /// `tank-treading` (one step of the paper's tank-treading case at 80³, its split),
    /// `many-cells` (the cell part of an IB step with many RBCs, split), `rigid` (a rigid
    /// platelet's step at 40³ and 64³ against the fluid step alone).
    Bench {
        /// What to time: fluid, membrane, levelset, coupling, tank-treading, many-cells or rigid.
        name: String,
        /// RBC counts for `many-cells` (each in a 63 µm box, larger where the packing would
        /// exceed about 30 % volume fraction; packed by compression, its time reported apart).
        #[arg(long, value_delimiter = ',', default_value = "1,8,64,400,800")]
        cells: Vec<usize>,
        /// Cells per side of the grid for `many-cells`.
        #[arg(long, default_value_t = 128)]
        grid: usize,
        /// Vertices per RBC for `many-cells`.
        #[arg(long, default_value_t = 500)]
        vertices: usize,
        /// Interior-to-plasma viscosity ratio of every RBC for `many-cells` (1: one fluid;
        /// otherwise the viscosity field and the contrast stage are timed too).
        #[arg(long, default_value_t = 1.0)]
        viscosity_ratio: f64,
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
        /// Render NAME.md again from a stored NAME.json (after a change of the Markdown
        /// format; nothing is rerun and the PNG is kept).
        #[arg(long, value_name = "JSON", conflicts_with_all = ["name", "quick", "list"])]
        render: Option<PathBuf>,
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
            restart,
        } => {
            let rc = cellflow_io::config::load_case(&case, &set).map_err(|e| e.to_string())?;
            run_case(rc, &case, out, force, restart.as_deref())
        }
        Command::Resume { run_dir, set } => {
            let (file, text, case_dir) = restart::resume_case(&run_dir)?;
            let name = file.display().to_string();
            let rc = cellflow_io::config::parse_case_in(&text, &name, &set, case_dir.as_deref())
                .map_err(|e| e.to_string())?;
            run_case(rc, &file, Some(run_dir), false, Some(&file))
        }
        Command::Mesh { command } => {
            mesh_cmd::run(command)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Keys => {
            println!("# Case-file reference\n");
            println!("Generated by `cellflow keys` from the code. Quantities are strings with a unit (\"20 um\", \"1.2e-3 Pa*s\") in physical cases and plain numbers in `units = \"dimensionless\"` cases. Unknown keys are errors.\n");
            println!("| key | unit / type | default | meaning |\n|---|---|---|---|");
            for (k, u, d, m) in cellflow_io::config::reference() {
                println!("| `{k}` | {u} | {d} | {m} |");
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Check {
            case,
            set,
            force,
            probe_steps,
            no_probe,
        } => {
            let rc = cellflow_io::config::load_case(&case, &set).map_err(|e| e.to_string())?;
            print!("{}", cellflow_io::config::resolved_toml(&rc));
            print_derived(&rc);
            coupled_run::print_cells(&rc);
            if let Some(line) = health::describe(&rc) {
                println!("{line}");
            }
            if !rc.cells.is_empty() {
                // Build the coupled solver too: refuses impossible set-ups before a run.
                let mut solver = coupled_run::build_solver(&rc, &case)?;
                if !no_probe {
                    coupled_run::check_stability(&rc, &case, &mut solver, probe_steps, force)?;
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Pack {
            case,
            out,
            set,
            force,
        } => {
            pack_cmd::run(&case, &out, &set, force)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench {
            name,
            sizes,
            reps,
            cells,
            grid,
            vertices,
            viscosity_ratio,
        } => match name.as_str() {
            "fluid" => {
                let (table, _) = cellflow_validation::bench_fluid::bench_fluid(&sizes, reps)?;
                print_table(&table);
                Ok(ExitCode::SUCCESS)
            }
            "membrane" => {
                print_table(&cellflow_validation::bench_membrane::bench_membrane());
                Ok(ExitCode::SUCCESS)
            }
            "levelset" => {
                print_table(&cellflow_validation::bench_levelset::bench_levelset());
                Ok(ExitCode::SUCCESS)
            }
            "coupling" => {
                print_table(&cellflow_validation::bench_coupling::bench_transfer(reps)?);
                print_table(&cellflow_validation::bench_coupling::bench_coupled(reps)?);
                Ok(ExitCode::SUCCESS)
            }
            "tank-treading" => {
                print_table(&cellflow_validation::bench_flowcases::bench_tank_treading(reps)?);
                Ok(ExitCode::SUCCESS)
            }
            "rigid" => {
                print_table(&cellflow_validation::bench_rigid::bench_rigid(reps)?);
                Ok(ExitCode::SUCCESS)
            }
            "many-cells" => {
                use cellflow_validation::bench_many_cells::{bench_many_cells, ManyCellsRun};
                // About 94 µm³ per RBC (92.3 µm³ at 500 vertices); compression packs them to
                // 30 %: 800 cells in 63 µm make 29.5 %.
                let runs: Vec<ManyCellsRun> = cells
                    .iter()
                    .map(|&c| ManyCellsRun {
                        cells: c,
                        side_um: 63.0_f64.max((c as f64 * 94.0 / 0.30).cbrt().floor()),
                    })
                    .collect();
                print_table(&bench_many_cells(
                    &runs,
                    grid,
                    vertices,
                    viscosity_ratio,
                    reps,
                )?);
                Ok(ExitCode::SUCCESS)
            }
            other => Err(format!(
                "unknown benchmark '{other}' (known: fluid, membrane, levelset, coupling, tank-treading, many-cells, rigid)"
            )),
        },
        Command::Validate {
            name,
            quick,
            out,
            list,
            render,
        } => {
            if let Some(json) = render {
                let text = std::fs::read_to_string(&json)
                    .map_err(|e| format!("{}: {e}", json.display()))?;
                let rep =
                    cellflow_validation::report::Report::from_json(&text, &json.display().to_string())?;
                let md = json.with_extension("md");
                std::fs::write(&md, rep.markdown()).map_err(|e| format!("{}: {e}", md.display()))?;
                println!("wrote {}", md.display());
                return Ok(ExitCode::SUCCESS);
            }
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
        "# viscous number   {:.4e} (nu dt / h^2; {}: no stability limit{})",
        d.viscous_number,
        match rc.params.viscous {
            cellflow_core::fluid::ViscousScheme::CrankNicolson => "Crank-Nicolson",
            cellflow_core::fluid::ViscousScheme::BackwardEuler => "backward Euler",
        },
        if rc.params.viscous == cellflow_core::fluid::ViscousScheme::CrankNicolson
            && d.viscous_number > 100.0
        {
            ", but grid-scale velocity modes are damped by only (1 - a)/(1 + a) ~ -1 per step; with explicit membranes consider fluid.viscous = \"backward-euler\""
        } else {
            ""
        }
    );
    for w in &rc.warnings {
        println!("# warning: {w}");
    }
}

fn run_case(
    mut rc: cellflow_io::config::ResolvedCase,
    path: &std::path::Path,
    out: Option<PathBuf>,
    force: bool,
    restart: Option<&std::path::Path>,
) -> Result<ExitCode, String> {
    use cellflow_core::fluid::FluidSolver;
    for w in &rc.warnings {
        eprintln!("warning: {w}");
    }
    let begin = restart::Start::new(&mut rc, restart, out.as_deref())?;
    if begin.is_done() {
        return Ok(ExitCode::SUCCESS);
    }
    restart::install_signal_handler();
    if !rc.cells.is_empty() {
        return coupled_run::run(&rc, path, out, force, &begin);
    }
    let mut solver = FluidSolver::new(rc.grid.clone(), rc.boundaries.clone(), rc.params.clone())
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut state = begin.fluid_state(&rc)?;
    solver.prepare(&mut state);
    let scales = coupled_run::output_scales(&rc);
    let dir = begin.dir(out, &rc);
    let mut run = begin.open_run_dir(&dir, force, &rc, scales)?;
    println!(
        "cellflow run {}: {} steps of dt = {:.4e}, Re = {:.4e}, CFL = {:.3}, output in {}",
        path.display(),
        rc.steps,
        rc.dt,
        rc.derived.reynolds,
        rc.derived.cfl,
        dir.display()
    );
    if let Some(line) = begin.describe() {
        println!("{line}");
    }
    if begin.is_fresh() {
        run.fields(&solver, &state)?;
    }
    let bar = coupled_run::progress_bar(rc.steps);
    bar.set_position(begin.first_step());
    let start = begin.clock();
    let mut checkpoints = begin.checkpoints(&rc, path, &dir)?;
    let hmin = coupled_run::min_spacing(&rc.grid);
    let every_f = rc.file.output.fields_every;
    let every_d = rc.file.output.diagnostics_every.max(1);
    for n in begin.first_step() + 1..=rc.steps {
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
        if let Some(code) =
            checkpoints.after_fluid_step(n, rc.steps, &state, &rc.grid, start, &bar)?
        {
            return Ok(code);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    coupled_run::print_done(rc.steps, start);
    Ok(ExitCode::SUCCESS)
}
