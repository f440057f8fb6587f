//! Mesh file formats: OFF, PLY and OBJ readers and writers for triangle meshes.
//!
//! # Contract
//!
//! The readers turn a *file* into a [`RawMesh`]: vertex coordinates and triangles, nothing
//! more. They validate the file, not the surface:
//!
//! * rejected: garbage, truncated data, element counts that disagree with the data (too
//!   few *or* too many records), vertex indices out of range, NaN or infinite coordinates,
//!   faces that are not triangles, and header counts that cannot be true (more than
//!   [`MAX_ELEMENTS`] vertices or faces);
//! * not checked here: whether the surface is closed, manifold, consistently oriented or
//!   free of degenerate triangles. That is the job of the membrane mesh type, which
//!   reports the offending element.
//!
//! Polygons with more than three corners are an **error** in every format (they are not
//! fan-triangulated): a membrane mesh must be a triangulation, and silently splitting a
//! non-convex or non-planar polygon would change the surface. Triangulate such files in a
//! mesh tool first.
//!
//! Readers never panic and never allocate in proportion to a *declared* count: storage
//! grows with the records actually read (the up-front reservation is capped), so a
//! header claiming 4·10⁹ vertices followed by ten bytes fails with "unexpected end of
//! file" after allocating almost nothing. Text lines are limited to [`MAX_LINE_BYTES`].
//!
//! Errors ([`MeshFormatError`]) carry the file path when known (the `read_*` functions on
//! readers do not know it; [`read_mesh`] adds it), the 1-based line number for text data
//! or the byte offset for binary data, and what was expected, e.g.
//! `mesh.off:7: face 3 refers to vertex 12 but the file has 10 vertices`. Vertex and face
//! numbers in messages are 0-based, as in the files' own indexing (OBJ indices are quoted
//! as written in the file, which are 1-based or negative).
//!
//! # Formats
//!
//! * **OFF** ([`off`]): `OFF` keyword (its counts may follow on the same line), then
//!   `nv nf [ne]`, `nv` lines `x y z`, `nf` lines `3 a b c [colour]`; `#` comments and
//!   blank lines anywhere. Variants with per-vertex colours or normals (`COFF`, `NOFF`, …)
//!   are rejected with a message saying so.
//! * **PLY** ([`ply`]): `ascii 1.0`, `binary_little_endian 1.0` and
//!   `binary_big_endian 1.0`. The `vertex` element needs scalar properties `x`, `y`, `z`
//!   (`float`/`double`, integer types are also accepted); the `face` element needs a list
//!   property `vertex_indices` (or `vertex_index`) with an integer count type (`uchar`, …)
//!   and integer item type (`int`/`uint`, …). Other properties and elements are skipped.
//! * **OBJ** ([`obj`]): `v x y z [w]` (or `v x y z r g b`), `f` with corners `a`, `a/b`,
//!   `a//c` or `a/b/c`, positive (1-based) or negative (relative) indices that must refer
//!   to a vertex defined earlier in the file. Texture coordinates, normals, groups,
//!   materials, lines and free-form statements are accepted and ignored; an unknown
//!   statement is an error. Line continuation with `\` is not supported.
//!
//! # Writers
//!
//! [`write_off`], [`write_ply`] and [`write_obj`] write to any [`Write`]; [`write_mesh`]
//! picks the format by extension and writes atomically (temporary file, then rename).
//! Text formats print coordinates with Rust's shortest round-trip formatting (`{:?}`), and
//! binary PLY stores `double`s, so reading a written file gives back bit-identical values.
//! Writers refuse meshes a reader would reject (non-finite coordinates, indices out of
//! range).

use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};

use thiserror::Error;

pub mod obj;
pub mod off;
pub mod ply;

pub use obj::{read_obj, write_obj};
pub use off::{read_off, write_off};
pub use ply::{read_ply, write_ply, PlyEncoding};

/// Largest vertex or face count a file may declare or contain.
///
/// Indices are stored as `u32`, so no valid mesh has more vertices than this; the same
/// bound on faces rejects absurd header counts before any work is done.
pub const MAX_ELEMENTS: u64 = u32::MAX as u64;

/// Longest text line accepted by the text readers, in bytes (1 MiB).
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// At most this many elements are reserved from a declared count before data is read;
/// beyond it, storage grows with the data actually present.
pub(crate) const MAX_PREALLOCATION: usize = 1 << 16;

/// A triangle mesh exactly as read from (or to be written to) a file: no topological
/// validation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RawMesh {
    /// Vertex coordinates. Finite when returned by a reader.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles as 0-based vertex indices, each `< vertices.len()` when returned by a
    /// reader. Orientation is as in the file.
    pub triangles: Vec<[u32; 3]>,
}

/// Mesh file formats known to [`read_mesh`] and [`write_mesh`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFormat {
    /// Object File Format (`.off`).
    Off,
    /// Polygon File Format (`.ply`); [`write_mesh`] writes binary little-endian.
    Ply,
    /// Wavefront OBJ (`.obj`).
    Obj,
}

impl MeshFormat {
    /// The format named by a path's extension (case-insensitive), if any.
    pub fn from_path(path: &Path) -> Option<MeshFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "off" => Some(MeshFormat::Off),
            "ply" => Some(MeshFormat::Ply),
            "obj" => Some(MeshFormat::Obj),
            _ => None,
        }
    }
}

/// Where in a file an error was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Position {
    /// 1-based line number (text formats, and the PLY header).
    Line(usize),
    /// Byte offset from the start of the file (binary PLY data).
    Byte(u64),
    /// Not tied to a place in the file (e.g. a writer error).
    Unknown,
}

/// Why a file is not a valid mesh file.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ParseErrorKind {
    /// The data ended before the expected record.
    #[error("unexpected end of file: expected {expected}")]
    UnexpectedEof {
        /// What was expected, e.g. `vertex 5 of 10`.
        expected: String,
    },
    /// A token is not a number of the expected kind.
    #[error("expected {expected}, found {found}")]
    InvalidNumber {
        /// What was expected, e.g. `an x coordinate`.
        expected: String,
        /// The offending token (quoted, truncated).
        found: String,
    },
    /// A record has the wrong number of values.
    #[error("{what}: expected {expected}, found {found} values")]
    WrongFieldCount {
        /// The record, e.g. `vertex 4`.
        what: String,
        /// The expected count, in words.
        expected: String,
        /// The count found.
        found: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate ({value})")]
    NonFinite {
        /// 0-based vertex number.
        vertex: usize,
        /// The value read.
        value: f64,
    },
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {index} but the file has {vertex_count} vertices")]
    IndexOutOfRange {
        /// 0-based face number.
        face: usize,
        /// The index as written in the file.
        index: i64,
        /// Number of vertices available.
        vertex_count: usize,
    },
    /// An OBJ face refers to a vertex not (yet) defined.
    #[error("face {face} refers to vertex {index} but only {defined} vertices are defined before this line")]
    ObjIndexOutOfRange {
        /// 0-based face number.
        face: usize,
        /// The index as written in the file (1-based or negative).
        index: i64,
        /// Number of vertices defined before the face.
        defined: usize,
    },
    /// A face has other than three corners.
    #[error("face {face} has {corners} vertices; only triangles are supported (triangulate the mesh first)")]
    NotATriangle {
        /// 0-based face number.
        face: usize,
        /// Its number of corners.
        corners: u64,
    },
    /// A declared count exceeds [`MAX_ELEMENTS`].
    #[error("the header declares {count} {what}, more than the limit of {limit}")]
    CountTooLarge {
        /// What is counted, e.g. `vertices`.
        what: &'static str,
        /// The declared count.
        count: u64,
        /// The limit.
        limit: u64,
    },
    /// More data follows the last declared record.
    #[error("unexpected data after {expected}: {found}")]
    TrailingData {
        /// The last record, e.g. `the 12 faces declared in the header`.
        expected: String,
        /// What follows (quoted, truncated).
        found: String,
    },
    /// A text line exceeds [`MAX_LINE_BYTES`].
    #[error("line longer than {limit} bytes")]
    LineTooLong {
        /// The limit in bytes.
        limit: usize,
    },
    /// The header is malformed or describes something unsupported.
    #[error("{0}")]
    Header(String),
    /// An OBJ statement that is not part of the format.
    #[error("unknown OBJ statement {0}")]
    UnknownStatement(String),
}

/// Why a mesh cannot be written.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum InvalidMeshKind {
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate ({value})")]
    NonFinite {
        /// 0-based vertex number.
        vertex: usize,
        /// The value.
        value: f64,
    },
    /// A triangle refers to a vertex that does not exist.
    #[error(
        "triangle {triangle} refers to vertex {index} but the mesh has {vertex_count} vertices"
    )]
    IndexOutOfRange {
        /// 0-based triangle number.
        triangle: usize,
        /// The index.
        index: u32,
        /// Number of vertices.
        vertex_count: usize,
    },
    /// The mesh is too large for the format.
    #[error("{0}")]
    TooLarge(String),
}

/// Error of the mesh readers and writers.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum MeshFormatError {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", Where(.path, Position::Unknown))]
    Io {
        /// The file, when known.
        path: Option<PathBuf>,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
    /// The extension names no supported format.
    #[error("{}: unknown mesh format (expected extension .off, .ply or .obj)", .path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// The file is not a valid mesh file.
    #[error("{}: {kind}", Where(.path, *.position))]
    Parse {
        /// The file, when known.
        path: Option<PathBuf>,
        /// Where the problem is.
        position: Position,
        /// What is wrong.
        kind: ParseErrorKind,
    },
    /// A writer was given a mesh that no reader would accept back.
    #[error("{}: cannot write mesh: {kind}", Where(.path, Position::Unknown))]
    InvalidMesh {
        /// The file, when known.
        path: Option<PathBuf>,
        /// What is wrong.
        kind: InvalidMeshKind,
    },
}

impl MeshFormatError {
    /// The parse error kind, if this is a parse error.
    pub fn parse_kind(&self) -> Option<&ParseErrorKind> {
        match self {
            MeshFormatError::Parse { kind, .. } => Some(kind),
            _ => None,
        }
    }

    /// The position of a parse error, if this is one.
    pub fn position(&self) -> Option<Position> {
        match self {
            MeshFormatError::Parse { position, .. } => Some(*position),
            _ => None,
        }
    }

    /// Attach a file path (used by [`read_mesh`] and [`write_mesh`]).
    pub fn with_path(mut self, file: &Path) -> Self {
        match &mut self {
            MeshFormatError::Io { path, .. }
            | MeshFormatError::Parse { path, .. }
            | MeshFormatError::InvalidMesh { path, .. } => *path = Some(file.to_path_buf()),
            MeshFormatError::UnknownFormat { .. } => {}
        }
        self
    }

    pub(crate) fn parse(position: Position, kind: ParseErrorKind) -> Self {
        MeshFormatError::Parse {
            path: None,
            position,
            kind,
        }
    }

    pub(crate) fn io(source: io::Error) -> Self {
        MeshFormatError::Io { path: None, source }
    }

    pub(crate) fn invalid(kind: InvalidMeshKind) -> Self {
        MeshFormatError::InvalidMesh { path: None, kind }
    }
}

/// Formats `path:line`, `path: byte N`, `line N`, … for error messages.
struct Where<'a>(&'a Option<PathBuf>, Position);

impl fmt::Display for Where<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.0, self.1) {
            (Some(p), Position::Line(n)) => write!(f, "{}:{n}", p.display()),
            (Some(p), Position::Byte(b)) => write!(f, "{}: byte {b}", p.display()),
            (Some(p), Position::Unknown) => write!(f, "{}", p.display()),
            (None, Position::Line(n)) => write!(f, "line {n}"),
            (None, Position::Byte(b)) => write!(f, "byte {b}"),
            (None, Position::Unknown) => write!(f, "<input>"),
        }
    }
}

/// Read a mesh file, choosing the format by extension (`.off`, `.ply`, `.obj`,
/// case-insensitive). Errors carry the path.
pub fn read_mesh(path: &Path) -> Result<RawMesh, MeshFormatError> {
    let format = MeshFormat::from_path(path).ok_or_else(|| MeshFormatError::UnknownFormat {
        path: path.to_path_buf(),
    })?;
    let file = File::open(path).map_err(|e| MeshFormatError::io(e).with_path(path))?;
    let result = match format {
        MeshFormat::Off => read_off(file),
        MeshFormat::Ply => read_ply(file),
        MeshFormat::Obj => read_obj(file),
    };
    result.map_err(|e| e.with_path(path))
}

/// Write a mesh file, choosing the format by extension (`.ply` is written as binary
/// little-endian). The file is written to a temporary file in the same directory and
/// renamed into place, so a reader never sees a partial file.
pub fn write_mesh(path: &Path, mesh: &RawMesh) -> Result<(), MeshFormatError> {
    let format = MeshFormat::from_path(path).ok_or_else(|| MeshFormatError::UnknownFormat {
        path: path.to_path_buf(),
    })?;
    // Validate before touching the file system.
    check_mesh(mesh).map_err(|e| e.with_path(path))?;
    let mut inner: Option<MeshFormatError> = None;
    let result = crate::vtk::write_atomically(path, |w| {
        let r = match format {
            MeshFormat::Off => write_off(&mut *w, mesh),
            MeshFormat::Ply => write_ply(&mut *w, mesh, PlyEncoding::BinaryLittleEndian),
            MeshFormat::Obj => write_obj(&mut *w, mesh),
        };
        r.map_err(|e| match e {
            MeshFormatError::Io { source, .. } => source,
            other => {
                inner = Some(other);
                io::Error::other("invalid mesh")
            }
        })
    });
    match (result, inner) {
        (_, Some(e)) => Err(e.with_path(path)),
        (Err(e), None) => Err(MeshFormatError::io(e).with_path(path)),
        (Ok(()), None) => Ok(()),
    }
}

/// Check that a mesh can be written: finite coordinates, indices in range, and at most
/// [`MAX_ELEMENTS`] vertices and triangles.
pub(crate) fn check_mesh(mesh: &RawMesh) -> Result<(), MeshFormatError> {
    let nv = mesh.vertices.len();
    if nv as u64 > MAX_ELEMENTS || mesh.triangles.len() as u64 > MAX_ELEMENTS {
        return Err(MeshFormatError::invalid(InvalidMeshKind::TooLarge(
            format!(
                "{nv} vertices and {} triangles exceed the limit of {MAX_ELEMENTS}",
                mesh.triangles.len()
            ),
        )));
    }
    for (vertex, v) in mesh.vertices.iter().enumerate() {
        if let Some(&value) = v.iter().find(|c| !c.is_finite()) {
            return Err(MeshFormatError::invalid(InvalidMeshKind::NonFinite {
                vertex,
                value,
            }));
        }
    }
    for (triangle, t) in mesh.triangles.iter().enumerate() {
        if let Some(&index) = t.iter().find(|&&i| i as usize >= nv) {
            return Err(MeshFormatError::invalid(InvalidMeshKind::IndexOutOfRange {
                triangle,
                index,
                vertex_count: nv,
            }));
        }
    }
    Ok(())
}

/// Quote a token for an error message, truncated to a readable length.
pub(crate) fn quote(token: &[u8]) -> String {
    const MAX: usize = 40;
    let s = String::from_utf8_lossy(&token[..token.len().min(MAX)]);
    if token.len() > MAX {
        format!("{:?}…", s)
    } else {
        format!("{:?}", s)
    }
}

/// Reserve capacity from a declared count, capped at [`MAX_PREALLOCATION`].
pub(crate) fn capped_capacity(declared: u64) -> usize {
    declared.min(MAX_PREALLOCATION as u64) as usize
}

/// Parse a finite-or-not `f64` from a token; `None` if it is not a number.
pub(crate) fn parse_f64(token: &[u8]) -> Option<f64> {
    std::str::from_utf8(token).ok()?.parse::<f64>().ok()
}

/// Parse an integer from a token; `None` if it is not an integer.
pub(crate) fn parse_i64(token: &[u8]) -> Option<i64> {
    std::str::from_utf8(token).ok()?.parse::<i64>().ok()
}

/// Split a line into ASCII-whitespace-separated tokens.
pub(crate) fn tokens(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|b| b.is_ascii_whitespace())
        .filter(|t| !t.is_empty())
}

/// The part of a line before a `#` comment.
pub(crate) fn strip_comment(line: &[u8]) -> &[u8] {
    match line.iter().position(|&b| b == b'#') {
        Some(i) => &line[..i],
        None => line,
    }
}

/// Line-by-line reader with line numbers and a line length limit.
pub(crate) struct LineReader<R> {
    inner: BufReader<R>,
    buf: Vec<u8>,
    line_no: usize,
    consumed: u64,
}

impl<R: Read> LineReader<R> {
    pub(crate) fn new(inner: R) -> Self {
        LineReader {
            inner: BufReader::new(inner),
            buf: Vec::new(),
            line_no: 0,
            consumed: 0,
        }
    }

    /// 1-based number of the line last returned (0 before the first).
    pub(crate) fn line_no(&self) -> usize {
        self.line_no
    }

    /// The next line (1-based number, content without its `\n` / `\r\n`), or `None` at
    /// end of file.
    pub(crate) fn next_line(&mut self) -> Result<Option<(usize, &[u8])>, MeshFormatError> {
        self.buf.clear();
        let n = (&mut self.inner)
            .take(MAX_LINE_BYTES as u64 + 1)
            .read_until(b'\n', &mut self.buf)
            .map_err(MeshFormatError::io)?;
        if n == 0 {
            return Ok(None);
        }
        self.consumed += n as u64;
        self.line_no += 1;
        if self.buf.last() == Some(&b'\n') {
            self.buf.pop();
        } else if self.buf.len() > MAX_LINE_BYTES {
            return Err(MeshFormatError::parse(
                Position::Line(self.line_no),
                ParseErrorKind::LineTooLong {
                    limit: MAX_LINE_BYTES,
                },
            ));
        }
        if self.buf.last() == Some(&b'\r') {
            self.buf.pop();
        }
        Ok(Some((self.line_no, &self.buf)))
    }

    /// Advance to the next line that has content outside `#` comments; returns its
    /// 1-based number, or `None` at end of file. Read it with [`Self::content`].
    pub(crate) fn next_content(&mut self) -> Result<Option<usize>, MeshFormatError> {
        loop {
            if self.next_line()?.is_none() {
                return Ok(None);
            }
            if tokens(strip_comment(&self.buf)).next().is_some() {
                return Ok(Some(self.line_no));
            }
        }
    }

    /// Bytes consumed so far, line endings included.
    pub(crate) fn consumed(&self) -> u64 {
        self.consumed
    }

    /// The current line without its `#` comment.
    pub(crate) fn content(&self) -> &[u8] {
        strip_comment(&self.buf)
    }

    /// The current line, complete.
    pub(crate) fn current(&self) -> &[u8] {
        &self.buf
    }

    /// The underlying buffered reader (for binary data after a text header).
    pub(crate) fn into_inner(self) -> BufReader<R> {
        self.inner
    }
}

/// Write a float so that parsing the text gives back the same bits.
pub(crate) fn write_f64(w: &mut impl Write, x: f64) -> io::Result<()> {
    write!(w, "{x:?}")
}
