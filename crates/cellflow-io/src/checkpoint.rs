//! Checkpoints: the complete state of a run in one versioned, self-describing binary file,
//! from which a run continues bit for bit as if it had never stopped.
//!
//! # What a checkpoint holds
//!
//! Everything that influences the next step, and the resolved case it belongs to:
//!
//! * fluid ([`FluidState`]): `u` (three face fields), `p`, the Adams–Bashforth history
//!   `advection_prev` (three face fields) and `has_prev`, `time`, `step` — every field
//!   array with its ghost layer, exactly as stored;
//! * coupled runs ([`CoupledState`]): per cell `x`, `x_prev`, `lambda`, `lambda_prev`,
//!   `constraint`, `constraint_prev` (a rigid cell's multiplier at its constraint points;
//!   empty for other cells), `viscous` (the membrane-viscosity force of the last step,
//!   written only for cells with a membrane viscosity), and `dt_prev`;
//! * the run: the time step actually used (`run.dt`, so a run whose `time.end` or
//!   `time.steps` was changed keeps its step bit for bit), the accumulated wall-clock
//!   seconds (`run.wall_s`), and the state of the output writers that a continued file
//!   needs (for `cells.csv`: each cell's first volume and area and its unwrapped marker
//!   angle) under `output.*` names;
//! * the resolved case text (as `cellflow check` prints it, overrides applied), the
//!   directory of the original case file (relative mesh files), the grid dimensions and
//!   the vertex count of every cell.
//!
//! The solvers keep no state between steps that a restart would have to restore:
//! [`cellflow_core::fluid::FluidSolver`] holds only scratch that each step overwrites
//! (the advection history lives in the state), and
//! [`cellflow_core::coupling::CoupledSolver`] holds scratch plus the face-force buffer,
//! which is zero after every successful step; the Newton–Krylov solve starts from the
//! fluid-following guess, not from the previous solution, and the rigid-body constraint
//! starts from the extrapolation of the multiplier kept in the state (`constraint`). So a
//! freshly built solver plus the restored state continues exactly.
//!
//! # Format (version 1, all integers and floats little-endian)
//!
//! ```text
//! offset  size   content
//! 0       8      magic  b"CFLOWCKP"
//! 8       4      u32    format version (1)
//! 12      4      u32    reserved (0)
//! 16      8      u64    header length H
//! 24      H      header: UTF-8 JSON (see Header): program, kind, step, grid, cell vertex
//!                counts, has_prev, case text, case directory
//! 24+H    8      u64    array count A
//!         A ×    u32 name length, name (UTF-8), u64 element count n, n × f64
//! end-8   8      u64    FNV-1a 64 of every byte before it
//! ```
//!
//! Array names: `fluid.time`, `fluid.u.{x,y,z}`, `fluid.p`, `fluid.advection_prev.{x,y,z}`,
//! `coupled.dt_prev`, `cells.<c>.{x,x_prev,lambda,lambda_prev}` (3 per vertex, xyz
//! interleaved), `cells.<c>.{constraint,constraint_prev}` (3 per constraint point; may be
//! empty; optional when read), `cells.<c>.viscous` (3 per vertex; optional), `run.dt`, `run.wall_s`, `output.*`, and for coupled runs the health
//! guard's `health.level` (halvings of the step in use) and `health.streak` (good steps at
//! that level). Readers ignore arrays they do not know.
//!
//! Reading checks, in order: the magic, the version (a different version is refused
//! naming both), the checksum (corruption and truncation), then the structure; every
//! failure is an error, never a panic, and no length read from the file allocates before
//! it is checked against the bytes present. [`Checkpoint::check_compatible`] then refuses
//! a checkpoint of another kind, grid, cell count, vertex count or case, naming what
//! differs.
//!
//! # Files
//!
//! [`CheckpointDir`] keeps `RUN/checkpoints/step_<9 digits>.ckpt`, written atomically
//! (temporary file, fsync, rename, fsync of the directory), and keeps the newest `keep`.

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use cellflow_core::coupling::{CellState, CoupledState};
use cellflow_core::field::MacVector;
use cellflow_core::fluid::FluidState;
use cellflow_core::grid::Grid;
use cellflow_core::{Real, Vec3};
use serde::{Deserialize, Serialize};

/// The first eight bytes of every checkpoint.
pub const MAGIC: [u8; 8] = *b"CFLOWCKP";
/// The format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// Name of the checkpoint folder inside a run directory.
pub const DIR_NAME: &str = "checkpoints";

/// What kind of run a checkpoint belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// Fluid only.
    Fluid,
    /// Fluid with cells.
    Coupled,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Fluid => "fluid-only",
            Kind::Coupled => "coupled (with cells)",
        }
    }
}

/// The self-describing header (JSON in the file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// The program that wrote it (`cellflow <version>`).
    pub program: String,
    /// Fluid-only or coupled.
    pub kind: Kind,
    /// Steps taken.
    pub step: u64,
    /// Grid cells per axis.
    pub grid_cells: [usize; 3],
    /// Vertex count of every cell (empty for fluid-only runs).
    pub cell_vertices: Vec<usize>,
    /// Whether the fluid's Adams–Bashforth history holds a value.
    pub has_prev: bool,
    /// The resolved case (TOML text, overrides applied).
    pub case: String,
    /// Directory of the original case file (relative mesh paths), if known.
    pub case_dir: Option<String>,
}

/// Why a checkpoint cannot be read or used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// A file-system error.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: io::Error,
    },
    /// The file is not a checkpoint at all.
    #[error(
        "{path}: not a cellflow checkpoint (the file does not start with the checkpoint magic)"
    )]
    NotACheckpoint {
        /// The file.
        path: String,
    },
    /// Another format version.
    #[error("{path}: checkpoint format version {found}, but this build of cellflow reads version {expected}; continue the run with the cellflow version that wrote it")]
    Version {
        /// The file.
        path: String,
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        expected: u32,
    },
    /// Damaged or truncated.
    #[error("{path}: corrupt or truncated checkpoint: {why}")]
    Corrupt {
        /// The file.
        path: String,
        /// What is wrong.
        why: String,
    },
    /// Readable, but of another run.
    #[error("{path}: the checkpoint does not fit this case: {why}")]
    Incompatible {
        /// The file.
        path: String,
        /// What differs.
        why: String,
    },
}

fn io_err(path: &Path, source: io::Error) -> CheckpointError {
    CheckpointError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// A checkpoint in memory: the header and the named arrays.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    /// The header.
    pub header: Header,
    arrays: Vec<(String, Vec<f64>)>,
    /// The file it was read from (for messages; empty if built in memory).
    source: String,
}

fn vec3s_to_flat(v: &[Vec3]) -> Vec<f64> {
    let mut out = Vec::with_capacity(3 * v.len());
    for p in v {
        out.extend_from_slice(&[p.x, p.y, p.z]);
    }
    out
}

fn macvector_arrays(prefix: &str, u: &MacVector, out: &mut Vec<(String, Vec<f64>)>) {
    out.push((format!("{prefix}.x"), u.x.data().to_vec()));
    out.push((format!("{prefix}.y"), u.y.data().to_vec()));
    out.push((format!("{prefix}.z"), u.z.data().to_vec()));
}

impl Checkpoint {
    /// A checkpoint of a fluid-only run (`dt`: the step in use).
    pub fn of_fluid(
        state: &FluidState,
        grid: &Grid,
        dt: Real,
        case: &str,
        case_dir: Option<&Path>,
    ) -> Checkpoint {
        let mut c = Checkpoint::empty(Kind::Fluid, state, grid, vec![], case, case_dir);
        c.push_fluid(state);
        c.push("run.dt", vec![dt]);
        c
    }

    /// A checkpoint of a coupled run (`dt`: the step in use).
    pub fn of_coupled(
        state: &CoupledState,
        grid: &Grid,
        dt: Real,
        case: &str,
        case_dir: Option<&Path>,
    ) -> Checkpoint {
        let nv = state.cells.iter().map(|c| c.x.len()).collect();
        let mut c = Checkpoint::empty(Kind::Coupled, &state.fluid, grid, nv, case, case_dir);
        c.push_fluid(&state.fluid);
        c.push("coupled.dt_prev", vec![state.dt_prev]);
        for (i, cs) in state.cells.iter().enumerate() {
            c.push(&format!("cells.{i}.x"), vec3s_to_flat(&cs.x));
            c.push(&format!("cells.{i}.x_prev"), vec3s_to_flat(&cs.x_prev));
            c.push(&format!("cells.{i}.lambda"), vec3s_to_flat(&cs.lambda));
            c.push(
                &format!("cells.{i}.lambda_prev"),
                vec3s_to_flat(&cs.lambda_prev),
            );
            c.push(
                &format!("cells.{i}.constraint"),
                vec3s_to_flat(&cs.constraint),
            );
            c.push(
                &format!("cells.{i}.constraint_prev"),
                vec3s_to_flat(&cs.constraint_prev),
            );
            if !cs.viscous.is_empty() {
                c.push(&format!("cells.{i}.viscous"), vec3s_to_flat(&cs.viscous));
            }
        }
        c.push("run.dt", vec![dt]);
        c
    }

    fn empty(
        kind: Kind,
        fluid: &FluidState,
        grid: &Grid,
        cell_vertices: Vec<usize>,
        case: &str,
        case_dir: Option<&Path>,
    ) -> Checkpoint {
        Checkpoint {
            header: Header {
                program: format!("cellflow {}", env!("CARGO_PKG_VERSION")),
                kind,
                step: fluid.step,
                grid_cells: grid.n(),
                cell_vertices,
                has_prev: fluid.has_prev,
                case: case.to_string(),
                case_dir: case_dir.map(|d| d.display().to_string()),
            },
            arrays: vec![],
            source: String::new(),
        }
    }

    fn push_fluid(&mut self, s: &FluidState) {
        self.push("fluid.time", vec![s.time]);
        let mut a = vec![];
        macvector_arrays("fluid.u", &s.u, &mut a);
        a.push(("fluid.p".into(), s.p.data().to_vec()));
        macvector_arrays("fluid.advection_prev", &s.advection_prev, &mut a);
        self.arrays.extend(a);
    }

    /// Adds (or replaces) a named array.
    pub fn push(&mut self, name: &str, values: Vec<f64>) {
        if let Some(slot) = self.arrays.iter_mut().find(|(n, _)| n == name) {
            slot.1 = values;
        } else {
            self.arrays.push((name.to_string(), values));
        }
    }

    /// The named array, if present.
    pub fn get(&self, name: &str) -> Option<&[f64]> {
        self.arrays
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// The names and values of every array, in file order.
    pub fn arrays(&self) -> impl Iterator<Item = (&str, &[f64])> {
        self.arrays.iter().map(|(n, v)| (n.as_str(), v.as_slice()))
    }

    /// The file this checkpoint was read from (empty if built in memory).
    pub fn source(&self) -> &str {
        &self.source
    }

    fn corrupt(&self, why: impl Into<String>) -> CheckpointError {
        CheckpointError::Corrupt {
            path: self.source.clone(),
            why: why.into(),
        }
    }

    fn incompatible(&self, why: impl Into<String>) -> CheckpointError {
        CheckpointError::Incompatible {
            path: self.source.clone(),
            why: why.into(),
        }
    }

    /// The named array, which must have `len` values.
    pub fn require(&self, name: &str, len: usize) -> Result<&[f64], CheckpointError> {
        let v = self
            .get(name)
            .ok_or_else(|| self.corrupt(format!("array '{name}' is missing")))?;
        if v.len() != len {
            return Err(self.corrupt(format!(
                "array '{name}' has {} values, expected {len}",
                v.len()
            )));
        }
        Ok(v)
    }

    /// The named one-value array.
    pub fn scalar(&self, name: &str) -> Result<f64, CheckpointError> {
        Ok(self.require(name, 1)?[0])
    }

    /// Refuses a checkpoint of another kind of run, grid, cell or vertex count, or case.
    ///
    /// `case` is the resolved case text of the run that wants to continue. The cases may
    /// differ only in `time.end`, `time.steps` (to extend a run), the `[output]` table and
    /// the `[health]` table (to continue a failed run with rollback); any other difference is named with both values.
    pub fn check_compatible(
        &self,
        kind: Kind,
        grid: &Grid,
        cell_vertices: &[usize],
        case: &str,
    ) -> Result<(), CheckpointError> {
        let h = &self.header;
        if h.kind != kind {
            return Err(self.incompatible(format!(
                "it is a checkpoint of a {} run, this case is a {} run",
                h.kind.name(),
                kind.name()
            )));
        }
        let n = grid.n();
        if h.grid_cells != n {
            return Err(self.incompatible(format!(
                "grid differs: the checkpoint has {}x{}x{} cells, this case {}x{}x{}",
                h.grid_cells[0], h.grid_cells[1], h.grid_cells[2], n[0], n[1], n[2]
            )));
        }
        if h.cell_vertices.len() != cell_vertices.len() {
            return Err(self.incompatible(format!(
                "cell count differs: the checkpoint has {} cells, this case {}",
                h.cell_vertices.len(),
                cell_vertices.len()
            )));
        }
        for (c, (a, b)) in h.cell_vertices.iter().zip(cell_vertices).enumerate() {
            if a != b {
                return Err(self.incompatible(format!(
                    "vertex count of cell {c} differs: the checkpoint has {a}, this case {b}"
                )));
            }
        }
        let diffs = case_differences(&h.case, case).map_err(|e| self.corrupt(e))?;
        if !diffs.is_empty() {
            return Err(self.incompatible(format!(
                "the case differs ({}); only time.end, time.steps, [output] and [health] may change on a restart",
                diffs.join("; ")
            )));
        }
        Ok(())
    }

    /// The fluid state (ghost layers as stored).
    pub fn fluid_state(&self, grid: &Grid) -> Result<FluidState, CheckpointError> {
        if self.header.grid_cells != grid.n() {
            return Err(self.incompatible("grid differs"));
        }
        let mut s = FluidState::at_rest(grid);
        s.time = self.scalar("fluid.time")?;
        s.step = self.header.step;
        s.has_prev = self.header.has_prev;
        fn fill(c: &Checkpoint, prefix: &str, u: &mut MacVector) -> Result<(), CheckpointError> {
            let n = u.x.data().len();
            u.x.data_mut()
                .copy_from_slice(c.require(&format!("{prefix}.x"), n)?);
            let n = u.y.data().len();
            u.y.data_mut()
                .copy_from_slice(c.require(&format!("{prefix}.y"), n)?);
            let n = u.z.data().len();
            u.z.data_mut()
                .copy_from_slice(c.require(&format!("{prefix}.z"), n)?);
            Ok(())
        }
        fill(self, "fluid.u", &mut s.u)?;
        fill(self, "fluid.advection_prev", &mut s.advection_prev)?;
        let n = s.p.data().len();
        s.p.data_mut().copy_from_slice(self.require("fluid.p", n)?);
        Ok(s)
    }

    /// The coupled state.
    pub fn coupled_state(&self, grid: &Grid) -> Result<CoupledState, CheckpointError> {
        if self.header.kind != Kind::Coupled {
            return Err(self.incompatible("not a checkpoint of a coupled run"));
        }
        let fluid = self.fluid_state(grid)?;
        let dt_prev = self.scalar("coupled.dt_prev")?;
        let mut cells = Vec::with_capacity(self.header.cell_vertices.len());
        for (c, &nv) in self.header.cell_vertices.iter().enumerate() {
            let get = |what: &str| -> Result<Vec<Vec3>, CheckpointError> {
                let len = nv
                    .checked_mul(3)
                    .ok_or_else(|| self.corrupt("vertex count overflows"))?;
                let v = self.require(&format!("cells.{c}.{what}"), len)?;
                Ok(v.chunks_exact(3)
                    .map(|p| Vec3::new(p[0], p[1], p[2]))
                    .collect())
            };
            // A rigid cell's constraint-point multiplier: any length (the solver's point
            // count), absent in checkpoints written before it was kept (no history); the
            // membrane-viscosity lag, absent for cells without one.
            let optional = |what: &str| -> Result<Vec<Vec3>, CheckpointError> {
                let Some(v) = self.get(&format!("cells.{c}.{what}")) else {
                    return Ok(Vec::new());
                };
                if v.len() % 3 != 0 {
                    return Err(self.corrupt(format!(
                        "array 'cells.{c}.{what}' has {} values, not 3 per point",
                        v.len()
                    )));
                }
                Ok(v.chunks_exact(3)
                    .map(|p| Vec3::new(p[0], p[1], p[2]))
                    .collect())
            };
            cells.push(CellState {
                x: get("x")?,
                x_prev: get("x_prev")?,
                lambda: get("lambda")?,
                lambda_prev: get("lambda_prev")?,
                constraint: optional("constraint")?,
                constraint_prev: optional("constraint_prev")?,
                viscous: optional("viscous")?,
            });
        }
        Ok(CoupledState {
            fluid,
            cells,
            dt_prev,
        })
    }

    /// Encodes the checkpoint (see the module docs) into `w`.
    pub fn encode(&self, w: &mut dyn Write) -> io::Result<()> {
        let mut h = HashWriter::new(w);
        let header = serde_json::to_vec(&self.header).map_err(io::Error::other)?;
        h.put(&MAGIC)?;
        h.put(&FORMAT_VERSION.to_le_bytes())?;
        h.put(&0u32.to_le_bytes())?;
        h.put(&(header.len() as u64).to_le_bytes())?;
        h.put(&header)?;
        h.put(&(self.arrays.len() as u64).to_le_bytes())?;
        let mut buf = Vec::with_capacity(1 << 16);
        for (name, values) in &self.arrays {
            h.put(&(name.len() as u32).to_le_bytes())?;
            h.put(name.as_bytes())?;
            h.put(&(values.len() as u64).to_le_bytes())?;
            for chunk in values.chunks(8192) {
                buf.clear();
                for v in chunk {
                    buf.extend_from_slice(&v.to_le_bytes());
                }
                h.put(&buf)?;
            }
        }
        let sum = h.hash;
        h.w.write_all(&sum.to_le_bytes())
    }

    /// The encoded bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = vec![];
        // Writing to a Vec cannot fail (the header is plain data).
        let _ = self.encode(&mut v);
        v
    }

    /// Decodes a checkpoint; `source` names it in errors.
    pub fn decode(bytes: &[u8], source: &str) -> Result<Checkpoint, CheckpointError> {
        let corrupt = |why: String| CheckpointError::Corrupt {
            path: source.to_string(),
            why,
        };
        if bytes.len() < 8 || bytes[..8] != MAGIC {
            return Err(CheckpointError::NotACheckpoint {
                path: source.to_string(),
            });
        }
        if bytes.len() < 12 {
            return Err(corrupt(format!(
                "{} bytes, too short to hold a version",
                bytes.len()
            )));
        }
        let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
        if version != FORMAT_VERSION {
            return Err(CheckpointError::Version {
                path: source.to_string(),
                found: version,
                expected: FORMAT_VERSION,
            });
        }
        if bytes.len() < 24 + 8 + 8 {
            return Err(corrupt(format!("only {} bytes", bytes.len())));
        }
        let (body, tail) = bytes.split_at(bytes.len() - 8);
        let stored = u64::from_le_bytes(tail.try_into().unwrap_or([0; 8]));
        let actual = fnv1a(FNV_OFFSET, body);
        if stored != actual {
            return Err(corrupt(format!(
                "checksum mismatch (stored {stored:016x}, computed {actual:016x}): the file was damaged or cut short"
            )));
        }
        let mut r = Reader { b: body, at: 12 };
        let err = |why: &str, at: usize| corrupt(format!("{why} at byte {at}"));
        let _reserved = r.u32().ok_or_else(|| err("no reserved word", r.at))?;
        let hlen = r.u64().ok_or_else(|| err("no header length", r.at))?;
        let htext = r
            .bytes(hlen)
            .ok_or_else(|| err("header longer than the file", r.at))?;
        let header: Header = serde_json::from_slice(htext)
            .map_err(|e| corrupt(format!("header is not valid: {e}")))?;
        let count = r.u64().ok_or_else(|| err("no array count", r.at))?;
        let mut arrays = Vec::new();
        for i in 0..count {
            let at = r.at;
            let nlen = r
                .u32()
                .ok_or_else(|| err(&format!("array {i}: no name length"), at))?;
            let name = r
                .bytes(nlen as u64)
                .ok_or_else(|| err(&format!("array {i}: name longer than the file"), at))?;
            let name = std::str::from_utf8(name)
                .map_err(|_| err(&format!("array {i}: name is not UTF-8"), at))?
                .to_string();
            let n = r
                .u64()
                .ok_or_else(|| err(&format!("array '{name}': no length"), at))?;
            let raw = n.checked_mul(8).and_then(|b| r.bytes(b)).ok_or_else(|| {
                err(
                    &format!("array '{name}' ({n} values) longer than the file"),
                    at,
                )
            })?;
            let values = raw
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                .collect();
            arrays.push((name, values));
        }
        if r.at != body.len() {
            return Err(corrupt(format!(
                "{} unexpected bytes after the last array",
                body.len() - r.at
            )));
        }
        Ok(Checkpoint {
            header,
            arrays,
            source: source.to_string(),
        })
    }

    /// Reads and checks a checkpoint file.
    pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
        let mut bytes = vec![];
        File::open(path)
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(|e| io_err(path, e))?;
        Checkpoint::decode(&bytes, &path.display().to_string())
    }

    /// Writes the checkpoint to `path` atomically: a temporary file in the same directory,
    /// fsync, rename over `path`, fsync of the directory. On error `path` is untouched.
    pub fn write_atomic(&self, path: &Path) -> Result<(), CheckpointError> {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "checkpoint".into());
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
        let result = (|| -> io::Result<()> {
            let file = OpenOptions::new()
                .write(true)
                .create(true)
                .truncate(true)
                .open(&tmp)?;
            let mut w = BufWriter::with_capacity(1 << 20, file);
            self.encode(&mut w)?;
            let file = w.into_inner().map_err(|e| e.into_error())?;
            file.sync_all()?;
            drop(file);
            fs::rename(&tmp, path)?;
            sync_dir(&dir);
            Ok(())
        })();
        if let Err(e) = result {
            let _ = fs::remove_file(&tmp);
            return Err(io_err(path, e));
        }
        Ok(())
    }
}

/// Makes a rename durable (best effort; not every platform can open a directory).
fn sync_dir(dir: &Path) {
    #[cfg(unix)]
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    #[cfg(not(unix))]
    let _ = dir;
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

/// FNV-1a (64 bit) of `bytes`, continuing from `h`.
fn fnv1a(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(FNV_PRIME);
    }
    h
}

struct HashWriter<'a> {
    w: &'a mut dyn Write,
    hash: u64,
}

impl<'a> HashWriter<'a> {
    fn new(w: &'a mut dyn Write) -> Self {
        HashWriter {
            w,
            hash: FNV_OFFSET,
        }
    }
    fn put(&mut self, b: &[u8]) -> io::Result<()> {
        self.hash = fnv1a(self.hash, b);
        self.w.write_all(b)
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn bytes(&mut self, n: u64) -> Option<&'a [u8]> {
        let n = usize::try_from(n).ok()?;
        let end = self.at.checked_add(n)?;
        let s = self.b.get(self.at..end)?;
        self.at = end;
        Some(s)
    }
    fn u32(&mut self) -> Option<u32> {
        self.bytes(4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn u64(&mut self) -> Option<u64> {
        self.bytes(8)
            .map(|s| u64::from_le_bytes(s.try_into().unwrap_or([0; 8])))
    }
}

/// Keys that may change between a checkpoint and the run that continues it.
fn may_change(key: &str) -> bool {
    key == "time.end"
        || key == "time.steps"
        || key == "output"
        || key.starts_with("output.")
        || key == "health"
        || key.starts_with("health.")
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, out);
            }
        }
        toml::Value::Array(a) if a.iter().any(|x| x.is_table()) => {
            for (i, v) in a.iter().enumerate() {
                flatten(&format!("{prefix}.{i}"), v, out);
            }
        }
        other => out.push((prefix.to_string(), other.to_string())),
    }
}

/// The dotted keys whose values differ between two resolved case texts (`time.end`,
/// `time.steps`, `output.*` and `health.*` excluded), each as `key: checkpoint V, this case W`.
pub fn case_differences(checkpoint: &str, current: &str) -> Result<Vec<String>, String> {
    let parse = |t: &str, what: &str| -> Result<Vec<(String, String)>, String> {
        let v: toml::Table = t
            .parse()
            .map_err(|e| format!("{what} case text does not parse: {e}"))?;
        let mut out = vec![];
        flatten("", &toml::Value::Table(v), &mut out);
        out.retain(|(k, _)| !may_change(k));
        Ok(out)
    };
    let a = parse(checkpoint, "the checkpoint's")?;
    let b = parse(current, "this")?;
    let mut diffs = vec![];
    for (k, va) in &a {
        match b.iter().find(|(kb, _)| kb == k) {
            Some((_, vb)) if vb == va => {}
            Some((_, vb)) => diffs.push(format!("{k}: checkpoint {va}, this case {vb}")),
            None => diffs.push(format!("{k}: checkpoint {va}, this case has none")),
        }
    }
    for (k, vb) in &b {
        if !a.iter().any(|(ka, _)| ka == k) {
            diffs.push(format!("{k}: checkpoint has none, this case {vb}"));
        }
    }
    Ok(diffs)
}

/// The checkpoint files of a run directory: `RUN/checkpoints/step_<step>.ckpt`.
#[derive(Debug, Clone)]
pub struct CheckpointDir {
    dir: PathBuf,
    keep: usize,
}

impl CheckpointDir {
    /// The checkpoints of run directory `run_dir`, keeping the newest `keep` (at least 1).
    pub fn new(run_dir: &Path, keep: usize) -> Self {
        CheckpointDir {
            dir: run_dir.join(DIR_NAME),
            keep: keep.max(1),
        }
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// The file name of the checkpoint of `step`.
    pub fn file_name(step: u64) -> String {
        format!("step_{step:09}.ckpt")
    }

    /// Writes `ckpt` as the checkpoint of its step (atomically), then removes all but the
    /// newest `keep`. Returns the file.
    pub fn save(&self, ckpt: &Checkpoint) -> Result<PathBuf, CheckpointError> {
        fs::create_dir_all(&self.dir).map_err(|e| io_err(&self.dir, e))?;
        let path = self.dir.join(Self::file_name(ckpt.header.step));
        ckpt.write_atomic(&path)?;
        let all = list(&self.dir)?;
        if all.len() > self.keep {
            for (_, p) in &all[..all.len() - self.keep] {
                fs::remove_file(p).map_err(|e| io_err(p, e))?;
            }
        }
        Ok(path)
    }

    /// Removes the checkpoints of steps after `step` (a run continued from `step` replaces
    /// them) and stale temporary files.
    pub fn remove_after(&self, step: u64) -> Result<(), CheckpointError> {
        if !self.dir.is_dir() {
            return Ok(());
        }
        for (s, p) in list(&self.dir)? {
            if s > step {
                fs::remove_file(&p).map_err(|e| io_err(&p, e))?;
            }
        }
        let entries = fs::read_dir(&self.dir).map_err(|e| io_err(&self.dir, e))?;
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') && name.ends_with(".tmp") {
                let _ = fs::remove_file(e.path());
            }
        }
        Ok(())
    }
}

/// The step of a checkpoint file name `step_<digits>.ckpt`.
pub fn step_of_file_name(name: &str) -> Option<u64> {
    name.strip_prefix("step_")?
        .strip_suffix(".ckpt")?
        .parse()
        .ok()
}

/// The checkpoint files in folder `dir`, by increasing step.
pub fn list(dir: &Path) -> Result<Vec<(u64, PathBuf)>, CheckpointError> {
    let mut out = vec![];
    for e in fs::read_dir(dir).map_err(|e| io_err(dir, e))? {
        let e = e.map_err(|e| io_err(dir, e))?;
        if let Some(s) = step_of_file_name(&e.file_name().to_string_lossy()) {
            out.push((s, e.path()));
        }
    }
    out.sort();
    Ok(out)
}

/// The checkpoint meant by a `--restart` argument: a checkpoint file, or the newest
/// checkpoint of a run directory or of a `checkpoints` folder.
pub fn locate(path: &Path) -> Result<PathBuf, String> {
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    if !path.is_dir() {
        return Err(format!(
            "{}: no such checkpoint file or run directory",
            path.display()
        ));
    }
    let folder = if path.join(DIR_NAME).is_dir() {
        path.join(DIR_NAME)
    } else {
        path.to_path_buf()
    };
    let all = list(&folder).map_err(|e| e.to_string())?;
    all.last().map(|(_, p)| p.clone()).ok_or_else(|| {
        format!(
            "{}: no checkpoint (step_*.ckpt) found; checkpoints are written with output.checkpoint_every or on Ctrl-C / SIGTERM",
            folder.display()
        )
    })
}

/// The run directory a checkpoint file belongs to (`RUN` of `RUN/checkpoints/F`).
pub fn run_dir_of(file: &Path) -> Option<PathBuf> {
    let parent = file.parent()?;
    if parent.file_name()? == DIR_NAME {
        parent.parent().map(Path::to_path_buf)
    } else {
        None
    }
}
