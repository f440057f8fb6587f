//! VTK XML writers for ParaView: rectilinear grids (`.vtr`), triangle meshes (`.vtp`) and
//! time series (`.pvd`). Written by hand; no VTK library is needed.
//!
//! # Files
//!
//! * [`write_vtr`]: a `RectilinearGrid` with node coordinate arrays `x`, `y`, `z` (the
//!   cell faces; `n + 1` values for `n` cells along an axis) and `CellData` arrays.
//! * [`write_vtp`]: a `PolyData` triangle mesh (`Points`, `Polys` as `connectivity` and
//!   `offsets`), with `PointData` (per vertex: force, curvature, velocity, …) and optional
//!   `CellData` (per triangle).
//! * [`PvdWriter`]: a `Collection` of `(time, file)` entries, rewritten after each entry.
//!
//! # Encoding
//!
//! `.vtr` and `.vtp` files use `version="1.0"`, `byte_order="LittleEndian"`,
//! `header_type="UInt64"` and one `<AppendedData encoding="raw">` section: after the `_`
//! marker, every array is a little-endian `u64` byte count followed by its raw
//! little-endian values; each `DataArray` element's `offset` attribute is the position
//! of its byte count relative to the byte after `_`. Data arrays and coordinates are
//! `Float64`; `connectivity` and `offsets` are `Int64`. This is the layout ParaView
//! reads fastest, and it is exact: values are written bit for bit.
//!
//! Array values are interleaved by component (`v0.x v0.y v0.z v1.x …`). For grid cell
//! data the cell order is VTK's: `i` (x) fastest, then `j`, then `k`, i.e. cell `(i, j, k)`
//! is tuple `i + nx * (j + ny * k)`.
//!
//! # Atomic writes
//!
//! Every file is written through a [`BufWriter`] to a temporary file in the target's
//! directory and renamed over the target when complete, so a reader (or a run that
//! crashes mid-write) never leaves a partial file under the real name. Files are not
//! `fsync`ed: this protects against a crashed process, not against a power cut.
//!
//! Inputs are validated before anything is written (array lengths, index ranges,
//! coordinate monotonicity, names); non-finite *data values* are allowed and written
//! as they are, so a blown-up field can still be inspected.

use std::fmt;
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use thiserror::Error;

mod poly_data;
mod rectilinear;
mod series;

pub use poly_data::{write_vtp, write_vtp_to, TriangleMesh};
pub use rectilinear::{write_vtr, write_vtr_to, RectilinearGrid};
pub use series::{PvdEntry, PvdWriter};

/// A named data array: `components` values per tuple, interleaved, `f64`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DataArray<'a> {
    /// Array name shown in ParaView (escaped for XML; control characters are rejected).
    pub name: &'a str,
    /// Values per tuple: 1 for scalars, 3 for vectors (any positive number is allowed).
    pub components: usize,
    /// `components × tuples` values, components interleaved.
    pub values: &'a [f64],
}

impl<'a> DataArray<'a> {
    /// A scalar array (one value per tuple).
    pub fn scalars(name: &'a str, values: &'a [f64]) -> Self {
        DataArray {
            name,
            components: 1,
            values,
        }
    }

    /// A 3-component vector array from already interleaved values.
    pub fn vectors(name: &'a str, values: &'a [f64]) -> Self {
        DataArray {
            name,
            components: 3,
            values,
        }
    }

    /// A 3-component vector array from `[x, y, z]` tuples (no copy).
    pub fn vectors3(name: &'a str, values: &'a [[f64; 3]]) -> Self {
        DataArray {
            name,
            components: 3,
            values: values.as_flattened(),
        }
    }
}

/// Error of the VTK writers.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum VtkError {
    /// The file could not be written or renamed into place.
    #[error("{}: {source}", DisplayPath(.path))]
    Io {
        /// The target file, when known.
        path: Option<PathBuf>,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
    /// The input cannot be written as a valid file; nothing was written.
    #[error("{}: {what}", DisplayPath(.path))]
    Invalid {
        /// The target file, when known.
        path: Option<PathBuf>,
        /// What is wrong, e.g. `cell data array "pressure" has 999 values, expected 1000`.
        what: String,
    },
}

impl VtkError {
    pub(crate) fn invalid(what: impl Into<String>) -> Self {
        VtkError::Invalid {
            path: None,
            what: what.into(),
        }
    }

    /// Attach the target file path.
    pub fn with_path(mut self, file: &Path) -> Self {
        match &mut self {
            VtkError::Io { path, .. } | VtkError::Invalid { path, .. } => {
                *path = Some(file.to_path_buf())
            }
        }
        self
    }
}

impl From<io::Error> for VtkError {
    fn from(source: io::Error) -> Self {
        VtkError::Io { path: None, source }
    }
}

struct DisplayPath<'a>(&'a Option<PathBuf>);

impl fmt::Display for DisplayPath<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(p) => write!(f, "{}", p.display()),
            None => write!(f, "<output>"),
        }
    }
}

/// Write `path` atomically: `fill` writes into a buffered temporary file in the same
/// directory, which is then renamed over `path`. On any error the temporary file is
/// removed and `path` is untouched.
pub(crate) fn write_atomically(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> io::Result<()> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "the path has no file name"))?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let tmp = dir.join(format!(
        ".{}.{}-{}.tmp",
        name.to_string_lossy(),
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let file = OpenOptions::new().write(true).create_new(true).open(&tmp)?;
    let mut w = BufWriter::with_capacity(1 << 20, file);
    let result = fill(&mut w)
        .and_then(|()| w.flush())
        .and_then(|()| fs::rename(&tmp, path));
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Escape a string for an XML attribute value; reject control characters.
pub(crate) fn xml_attr(s: &str, what: &str) -> Result<String, VtkError> {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if c.is_control() => {
                return Err(VtkError::invalid(format!(
                    "{what} {s:?} contains a control character"
                )))
            }
            c => out.push(c),
        }
    }
    Ok(out)
}

/// One block of the appended section.
pub(crate) enum Block<'a> {
    /// `f64` values.
    F64(&'a [f64]),
    /// Triangle corner indices as `Int64`.
    Connectivity(&'a [[u32; 3]]),
    /// Polygon offsets `3, 6, 9, …` as `Int64`, for this many triangles.
    TriangleOffsets(usize),
}

impl Block<'_> {
    fn byte_len(&self) -> u64 {
        8 * match self {
            Block::F64(v) => v.len() as u64,
            Block::Connectivity(t) => 3 * t.len() as u64,
            Block::TriangleOffsets(n) => *n as u64,
        }
    }

    fn write(&self, w: &mut dyn Write) -> io::Result<()> {
        w.write_all(&self.byte_len().to_le_bytes())?;
        match self {
            Block::F64(v) => write_le(w, v.iter().map(|x| x.to_le_bytes())),
            Block::Connectivity(t) => write_le(
                w,
                t.iter()
                    .flat_map(|t| t.iter().map(|&i| i64::from(i).to_le_bytes())),
            ),
            Block::TriangleOffsets(n) => {
                write_le(w, (1..=*n as i64).map(|k| (3 * k).to_le_bytes()))
            }
        }
    }
}

/// Write 8-byte items through a staging buffer (fast for large arrays).
fn write_le(w: &mut dyn Write, items: impl Iterator<Item = [u8; 8]>) -> io::Result<()> {
    const CHUNK: usize = 8192;
    let mut buf = Vec::with_capacity(8 * CHUNK);
    for item in items {
        buf.extend_from_slice(&item);
        if buf.len() == 8 * CHUNK {
            w.write_all(&buf)?;
            buf.clear();
        }
    }
    w.write_all(&buf)
}

/// Builds the XML of a file with appended raw data: `DataArray` elements get increasing
/// offsets and their data is queued as [`Block`]s.
pub(crate) struct AppendedFile<'a> {
    xml: String,
    blocks: Vec<Block<'a>>,
    offset: u64,
}

impl<'a> AppendedFile<'a> {
    pub(crate) fn new(kind: &str) -> Self {
        let mut xml = String::new();
        xml.push_str("<?xml version=\"1.0\"?>\n");
        xml.push_str(&format!(
            "<VTKFile type=\"{kind}\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
        ));
        AppendedFile {
            xml,
            blocks: Vec::new(),
            offset: 0,
        }
    }

    /// Append a line of XML.
    pub(crate) fn line(&mut self, s: &str) {
        self.xml.push_str(s);
        self.xml.push('\n');
    }

    /// Append a `<DataArray …/>` element referring to `block`. `name` must be escaped.
    pub(crate) fn array(
        &mut self,
        indent: &str,
        ty: &str,
        name: Option<&str>,
        components: usize,
        block: Block<'a>,
    ) {
        let name = name.map(|n| format!(" Name=\"{n}\"")).unwrap_or_default();
        self.xml.push_str(&format!(
            "{indent}<DataArray type=\"{ty}\"{name} NumberOfComponents=\"{components}\" format=\"appended\" offset=\"{}\"/>\n",
            self.offset
        ));
        self.offset += 8 + block.byte_len();
        self.blocks.push(block);
    }

    /// Append a `<CellData>` / `<PointData>` section with the given arrays, all of
    /// `tuples` tuples, after validating them.
    pub(crate) fn data_section(
        &mut self,
        tag: &str,
        what: &str,
        arrays: &[DataArray<'a>],
        tuples: usize,
    ) -> Result<(), VtkError> {
        let mut names: Vec<&str> = Vec::with_capacity(arrays.len());
        for a in arrays {
            if a.name.is_empty() {
                return Err(VtkError::invalid(format!(
                    "a {what} array has an empty name"
                )));
            }
            if names.contains(&a.name) {
                return Err(VtkError::invalid(format!(
                    "two {what} arrays are named {:?}",
                    a.name
                )));
            }
            names.push(a.name);
            if a.components == 0 {
                return Err(VtkError::invalid(format!(
                    "{what} array {:?} has 0 components",
                    a.name
                )));
            }
            let expected = a.components.checked_mul(tuples);
            if expected != Some(a.values.len()) {
                return Err(VtkError::invalid(format!(
                    "{what} array {:?} has {} values, expected {} ({} components × {tuples} tuples)",
                    a.name,
                    a.values.len(),
                    expected.map_or("too many".to_string(), |e| e.to_string()),
                    a.components
                )));
            }
        }
        self.line(&format!("      <{tag}>"));
        for a in arrays {
            let name = xml_attr(a.name, &format!("{what} array name"))?;
            self.array(
                "        ",
                "Float64",
                Some(&name),
                a.components,
                Block::F64(a.values),
            );
        }
        self.line(&format!("      </{tag}>"));
        Ok(())
    }

    /// Write the XML, the appended data and the closing tags.
    pub(crate) fn finish(mut self, w: &mut dyn Write) -> io::Result<()> {
        self.xml.push_str("  <AppendedData encoding=\"raw\">\n   _");
        w.write_all(self.xml.as_bytes())?;
        for b in &self.blocks {
            b.write(w)?;
        }
        w.write_all(b"\n  </AppendedData>\n</VTKFile>\n")?;
        w.flush()
    }
}
