//! The `cellflow` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "cellflow", version, about = "Deformable cells in incompressible flow (Hao, Xu, Liu & Lin 2014)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
        Command::Validate { name, quick, out, list } => {
            let reg = cellflow_validation::registry();
            if list || name.is_none() {
                for (n, d, _) in &reg {
                    println!("{n:<24} {d}");
                }
                return Ok(ExitCode::SUCCESS);
            }
            let name = name.unwrap_or_default();
            let (_, _, f) = reg
                .iter()
                .find(|(n, _, _)| *n == name)
                .ok_or_else(|| format!("unknown validation '{name}'; `cellflow validate --list` shows the known ones"))?;
            let rep = f(quick)?;
            let files = rep.write(&out)?;
            println!("{}", rep.markdown());
            for f in files {
                println!("wrote {}", f.display());
            }
            Ok(if rep.passed() { ExitCode::SUCCESS } else { ExitCode::from(2) })
        }
    }
}
