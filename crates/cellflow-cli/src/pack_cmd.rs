//! `cellflow pack`: run the `[packing]` section of a case and write the placed cells as
//! explicit `[[cells]]` entries.

use std::path::Path;

use cellflow_io::config::UnitSystem;

/// Packs the case's cells and writes them to `out` (refused if it exists, unless `force`).
pub fn run(case: &Path, out: &Path, set: &[String], force: bool) -> Result<(), String> {
    if out.exists() && !force {
        return Err(format!(
            "{} exists; pass --force to overwrite it",
            out.display()
        ));
    }
    let rc = cellflow_io::config::load_case(case, set).map_err(|e| e.to_string())?;
    let p = rc.packing.as_ref().ok_or_else(|| {
        format!(
            "{}: the case has no [packing] section, so there is nothing to pack",
            case.display()
        )
    })?;
    let lu = if rc.file.case.units == UnitSystem::Dimensionless {
        ""
    } else {
        " um"
    };
    let method = match p.method {
        cellflow_io::cells::PackMethodName::Rsa => "rsa",
        cellflow_io::cells::PackMethodName::Compress => "compress",
    };
    let mut text = format!(
        "# {} cells packed by `cellflow pack {}` (packing.method = \"{method}\", seed {}):\n\
         # volume fraction {:.4}, smallest vertex distance {:.4}{lu} (gap {:.4}{lu}); checked: no\n\
         # vertex pair closer than the gap, no vertex inside another cell. Use these entries in\n\
         # place of the case's [packing] section (after its own [[cells]], if any).\n\n",
        p.count,
        case.display(),
        p.seed,
        p.achieved_fraction,
        p.min_distance,
        p.gap,
    );
    text.push_str(&cellflow_io::cells::cells_toml(&p.cells)?);
    std::fs::write(out, text).map_err(|e| format!("{}: {e}", out.display()))?;
    println!(
        "packed {} cells ({method}): volume fraction {:.4}{}, smallest vertex distance {:.4}{lu}, gap {:.4}{lu}, {:.2} s{}; wrote {}",
        p.count,
        p.achieved_fraction,
        p.requested_fraction
            .map(|f| format!(" (requested {f})"))
            .unwrap_or_default(),
        p.min_distance,
        p.gap,
        p.seconds,
        if p.sweeps > 0 {
            format!(
                " (from {:.3} of full size, {} relaxation sweeps)",
                p.initial_scale, p.sweeps
            )
        } else {
            String::new()
        },
        out.display()
    );
    Ok(())
}
