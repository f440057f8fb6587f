//! A run directory: the resolved case, `diagnostics.csv`, VTK fields and their `.pvd` series.
//!
//! Layout of `DIR/`:
//! * `case.resolved.toml` — the case with every default filled in (and the overrides);
//! * `diagnostics.csv` — one row per diagnostics step: `step, time, time_s, dt,
//!   kinetic_energy, max_div, max_velocity, helmholtz_iterations, poisson_iterations,
//!   wall_s` (dimensionless unless the name says otherwise); flushed every row, so a run
//!   that stops keeps what it wrote;
//! * `fields/fluid_NNNNNNNN.vtr` — cell-centred `velocity` (vector, face values averaged to
//!   the centre), `pressure`, `divergence`; coordinates in µm and velocity in µm/s,
//!   pressure in Pa (dimensionless cases: solver units);
//! * `fluid.pvd` — the time series (time in s; solver units for dimensionless cases).
//!
//! [`RunDir::create`] never overwrites: an existing directory is refused unless `force`
//! is set, and even then only a directory that holds a previous run (it has
//! `case.resolved.toml`) is replaced.
//!
//! [`RunDir::resume`] continues a run directory from a checkpoint of step `S`
//! ([`crate::checkpoint`]): it rewrites `case.resolved.toml` with the continuing case, cuts
//! `diagnostics.csv` after the last row of step ≤ `S`, drops the `.pvd` entries and field
//! files of later steps, and appends from there. So a run stopped (or killed) anywhere
//! after the checkpoint and continued from it leaves the same files as a run that never
//! stopped.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use cellflow_core::field::{Field, MacVector};
use cellflow_core::fluid::{FluidSolver, FluidState, StepStats};
use cellflow_core::grid::{Center, Grid};
use cellflow_core::ops::stencil::divergence;
use cellflow_core::Real;

use crate::vtk::{write_vtr, DataArray, PvdWriter, RectilinearGrid};

/// Scales that turn solver units into output units.
#[derive(Debug, Clone, Copy)]
pub struct OutputScales {
    /// Length unit of the output coordinates, in solver units per output unit (1 for dimensionless).
    pub length: Real,
    /// Velocity multiplier.
    pub velocity: Real,
    /// Pressure multiplier.
    pub pressure: Real,
    /// Time multiplier (to s).
    pub time: Real,
}

impl OutputScales {
    /// Identity scales (dimensionless cases).
    pub fn identity() -> Self {
        OutputScales {
            length: 1.0,
            velocity: 1.0,
            pressure: 1.0,
            time: 1.0,
        }
    }
}

/// An open run directory.
pub struct RunDir {
    path: PathBuf,
    pvd: PvdWriter,
    csv: BufWriter<File>,
    scales: OutputScales,
    buf_u: Vec<Real>,
    buf_p: Vec<Real>,
    buf_d: Vec<Real>,
    div: Option<Field<Center>>,
}

impl std::fmt::Debug for RunDir {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunDir").field("path", &self.path).finish()
    }
}

fn io(path: &Path, e: std::io::Error) -> String {
    format!("{}: {e}", path.display())
}

impl RunDir {
    /// Creates `path` and writes the resolved case. Refuses an existing directory unless
    /// `force`, and with `force` replaces only a previous run directory.
    pub fn create(
        path: &Path,
        force: bool,
        resolved_case: &str,
        scales: OutputScales,
    ) -> Result<RunDir, String> {
        if path.exists() {
            let is_run = path.join("case.resolved.toml").is_file();
            let empty = path
                .read_dir()
                .map(|mut d| d.next().is_none())
                .unwrap_or(false);
            if !empty {
                if !force {
                    return Err(format!("{} exists; use --force to replace it, or --out to choose another directory", path.display()));
                }
                if !is_run {
                    return Err(format!(
                        "{} exists and is not a cellflow run directory (no case.resolved.toml); refusing to replace it even with --force",
                        path.display()
                    ));
                }
                fs::remove_dir_all(path).map_err(|e| io(path, e))?;
            }
        }
        fs::create_dir_all(path.join("fields")).map_err(|e| io(path, e))?;
        let case_path = path.join("case.resolved.toml");
        fs::write(&case_path, resolved_case).map_err(|e| io(&case_path, e))?;
        let csv_path = path.join("diagnostics.csv");
        let mut csv = BufWriter::new(File::create(&csv_path).map_err(|e| io(&csv_path, e))?);
        writeln!(csv, "{DIAGNOSTICS_HEADER}").map_err(|e| io(&csv_path, e))?;
        let pvd = PvdWriter::create(path.join("fluid.pvd")).map_err(|e| e.to_string())?;
        Ok(RunDir {
            path: path.to_path_buf(),
            pvd,
            csv,
            scales,
            buf_u: vec![],
            buf_p: vec![],
            buf_d: vec![],
            div: None,
        })
    }

    /// Reopens the existing run directory `path` to continue it after step `step` (see
    /// the module docs): writes `resolved_case`, truncates `diagnostics.csv` and
    /// `fluid.pvd` after `step`, removes `fields/fluid_*.vtr` of later steps.
    pub fn resume(
        path: &Path,
        resolved_case: &str,
        scales: OutputScales,
        step: u64,
    ) -> Result<RunDir, String> {
        if !path.join("case.resolved.toml").is_file() {
            return Err(format!(
                "{} is not a cellflow run directory (no case.resolved.toml); a restart continues an existing run directory",
                path.display()
            ));
        }
        let case_path = path.join("case.resolved.toml");
        crate::vtk::write_atomically(&case_path, |w| w.write_all(resolved_case.as_bytes()))
            .map_err(|e| io(&case_path, e))?;
        fs::create_dir_all(path.join("fields")).map_err(|e| io(path, e))?;
        let csv = reopen_csv(&path.join("diagnostics.csv"), DIAGNOSTICS_HEADER, step)?;
        remove_step_files(&path.join("fields"), "fluid_", ".vtr", step)?;
        let pvd = reopen_pvd(&path.join("fluid.pvd"), step)?;
        Ok(RunDir {
            path: path.to_path_buf(),
            pvd,
            csv,
            scales,
            buf_u: vec![],
            buf_p: vec![],
            buf_d: vec![],
            div: None,
        })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one diagnostics row and flushes it.
    pub fn diagnostics(
        &mut self,
        state: &FluidState,
        stats: &StepStats,
        wall_s: f64,
    ) -> Result<(), String> {
        let p = self.path.join("diagnostics.csv");
        writeln!(
            self.csv,
            "{},{:.12e},{:.12e},{:.6e},{:.12e},{:.3e},{:.6e},{},{},{:.4}",
            state.step,
            state.time,
            state.time * self.scales.time,
            stats.dt,
            stats.kinetic_energy,
            stats.max_divergence,
            stats.max_velocity,
            stats.helmholtz_iterations,
            stats.poisson_iterations,
            wall_s
        )
        .and_then(|_| self.csv.flush())
        .map_err(|e| io(&p, e))
    }

    /// Writes the fields of `state` as `fields/fluid_<step>.vtr` and adds it to the series.
    pub fn fields(&mut self, solver: &FluidSolver, state: &FluidState) -> Result<(), String> {
        let grid = solver.grid();
        let n = grid.n();
        let cells = grid.num_cells();
        self.buf_u.resize(3 * cells, 0.0);
        self.buf_p.resize(cells, 0.0);
        self.buf_d.resize(cells, 0.0);
        let div = self.div.get_or_insert_with(|| Field::zeros(grid));
        divergence(grid, &state.u, div);
        cell_centred_velocity(grid, &state.u, self.scales.velocity, &mut self.buf_u);
        let mut c = 0;
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    self.buf_p[c] = state.p.get(i, j, k) * self.scales.pressure;
                    self.buf_d[c] = div.get(i, j, k);
                    c += 1;
                }
            }
        }
        let coords: Vec<Vec<Real>> = (0..3)
            .map(|a| {
                (0..=n[a])
                    .map(|i| (grid.origin()[a] + i as Real * grid.h()[a]) * self.scales.length)
                    .collect()
            })
            .collect();
        let name = format!("fluid_{:08}.vtr", state.step);
        let file = self.path.join("fields").join(&name);
        write_vtr(
            &file,
            &RectilinearGrid {
                x: &coords[0],
                y: &coords[1],
                z: &coords[2],
            },
            &[
                DataArray::vectors("velocity", &self.buf_u),
                DataArray::scalars("pressure", &self.buf_p),
                DataArray::scalars("divergence", &self.buf_d),
            ],
        )
        .map_err(|e| e.to_string())?;
        self.pvd
            .add(state.time * self.scales.time, &format!("fields/{name}"))
            .map_err(|e| e.to_string())
    }
}

const DIAGNOSTICS_HEADER: &str = "step,time,time_s,dt,kinetic_energy,max_div,max_velocity,helmholtz_iterations,poisson_iterations,wall_s";

/// The step of a CSV row (its first field), if it is a number.
fn row_step(line: &str) -> Option<u64> {
    line.split(',').next()?.trim().parse().ok()
}

/// Cuts the CSV file `path` after its last row of step ≤ `step` (the header and rows whose
/// first field is a step ≤ `step` are kept, atomically), then opens it for appending. A
/// missing file is created with `header`. Rows are written in step order, so everything
/// after the first row of a later step goes, a partly written last line included.
pub(crate) fn reopen_csv(path: &Path, header: &str, step: u64) -> Result<BufWriter<File>, String> {
    let text = match fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => return Err(io(path, e)),
    };
    let mut kept = String::with_capacity(text.len());
    kept.push_str(header);
    kept.push('\n');
    for (i, line) in text.split_inclusive('\n').enumerate() {
        if i == 0 {
            continue; // the header
        }
        match row_step(line) {
            Some(s) if s <= step && line.ends_with('\n') => kept.push_str(line),
            _ => break,
        }
    }
    crate::vtk::write_atomically(path, |w| w.write_all(kept.as_bytes()))
        .map_err(|e| io(path, e))?;
    let f = fs::OpenOptions::new()
        .append(true)
        .open(path)
        .map_err(|e| io(path, e))?;
    Ok(BufWriter::new(f))
}

/// The step of a dataset file of a series (`fields/fluid_00000010.vtr`,
/// `cells/cell0_00000010.vtp`: the digits after the last `_`).
fn step_of_dataset(file: &str) -> Option<u64> {
    let stem = file.rsplit('/').next()?;
    let stem = stem.rsplit_once('.')?.0;
    stem.rsplit_once('_')?.1.parse().ok()
}

/// Removes the files `<prefix>…_<step><suffix>` of folder `dir` with a step after `step`.
pub(crate) fn remove_step_files(
    dir: &Path,
    prefix: &str,
    suffix: &str,
    step: u64,
) -> Result<(), String> {
    if !dir.is_dir() {
        return Ok(());
    }
    for e in fs::read_dir(dir).map_err(|e| io(dir, e))?.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let later = name.starts_with(prefix)
            && name.ends_with(suffix)
            && step_of_dataset(&name).is_some_and(|s| s > step);
        if later {
            fs::remove_file(e.path()).map_err(|er| io(&e.path(), er))?;
        }
    }
    Ok(())
}

fn xml_unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

fn attr<'a>(line: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let start = line.find(&key)? + key.len();
    let len = line[start..].find('"')?;
    Some(&line[start..start + len])
}

/// Reads the `.pvd` collection at `path` (as [`PvdWriter`] writes it) and rewrites it with
/// the entries of steps ≤ `step` only; entries whose file name carries no step are kept.
/// A missing file gives an empty collection.
pub(crate) fn reopen_pvd(path: &Path, step: u64) -> Result<PvdWriter, String> {
    let text = match fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => return Err(io(path, e)),
    };
    let mut entries = vec![];
    for line in text.lines().filter(|l| l.contains("<DataSet ")) {
        let bad = || format!("{}: cannot read the entry {line:?}", path.display());
        let time: f64 = attr(line, "timestep")
            .and_then(|t| t.parse().ok())
            .ok_or_else(bad)?;
        let part: u32 = attr(line, "part")
            .and_then(|t| t.parse().ok())
            .ok_or_else(bad)?;
        let file = xml_unescape(attr(line, "file").ok_or_else(bad)?);
        if step_of_dataset(&file).is_none_or(|s| s <= step) {
            entries.push((time, part, file));
        }
    }
    let mut pvd = PvdWriter::create(path).map_err(|e| e.to_string())?;
    for (time, part, file) in entries {
        pvd.add_part(time, part, &file).map_err(|e| e.to_string())?;
    }
    Ok(pvd)
}

/// Averages each face component to the cell centres: `out[3 c + a]` for cell `c`
/// (x fastest), times `scale`. Needs the ghosts of `u` (periodic wrap).
pub fn cell_centred_velocity(grid: &Grid, u: &MacVector, scale: Real, out: &mut [Real]) {
    let n = grid.n();
    let mut c = 0;
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let (ii, jj, kk) = (i as isize, j as isize, k as isize);
                let ux = 0.5
                    * (u.x.data()[u.x.index(ii, jj, kk)] + u.x.data()[u.x.index(ii + 1, jj, kk)]);
                let uy = 0.5
                    * (u.y.data()[u.y.index(ii, jj, kk)] + u.y.data()[u.y.index(ii, jj + 1, kk)]);
                let uz = 0.5
                    * (u.z.data()[u.z.index(ii, jj, kk)] + u.z.data()[u.z.index(ii, jj, kk + 1)]);
                out[3 * c] = ux * scale;
                out[3 * c + 1] = uy * scale;
                out[3 * c + 2] = uz * scale;
                c += 1;
            }
        }
    }
}
