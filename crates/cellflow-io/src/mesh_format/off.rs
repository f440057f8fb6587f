//! OFF (Object File Format) reader and writer.
//!
//! ```text
//! OFF
//! # comment
//! nv nf ne
//! x y z            (nv lines)
//! 3 a b c [colour] (nf lines; colour = 1, 3 or 4 numbers, ignored)
//! ```
//!
//! The counts may follow `OFF` on the same line. `ne` (edge count) is optional and
//! ignored. `#` starts a comment anywhere; blank lines are skipped. Records are
//! line-based: one vertex or face per line. Data after the last face is an error, so a
//! header whose counts disagree with the data is always caught. Variants with extra
//! per-vertex data (`COFF`, `NOFF`, `STOFF`, `4OFF`, `nOFF`) and binary OFF are rejected.

use std::io::{self, Read, Write};

use super::{
    capped_capacity, check_mesh, parse_f64, parse_i64, quote, tokens, write_f64, LineReader,
    MeshFormatError, ParseErrorKind, Position, RawMesh, MAX_ELEMENTS,
};

fn err(line: usize, kind: ParseErrorKind) -> MeshFormatError {
    MeshFormatError::parse(Position::Line(line), kind)
}

fn eof(line: usize, expected: String) -> MeshFormatError {
    err(line + 1, ParseErrorKind::UnexpectedEof { expected })
}

fn count(line: usize, token: &[u8], what: &'static str) -> Result<u64, MeshFormatError> {
    let n = parse_i64(token)
        .and_then(|n| u64::try_from(n).ok())
        .ok_or_else(|| {
            err(
                line,
                ParseErrorKind::InvalidNumber {
                    expected: format!("the number of {what} (a non-negative integer)"),
                    found: quote(token),
                },
            )
        })?;
    if n > MAX_ELEMENTS {
        return Err(err(
            line,
            ParseErrorKind::CountTooLarge {
                what,
                count: n,
                limit: MAX_ELEMENTS,
            },
        ));
    }
    Ok(n)
}

/// Read an OFF mesh. See the [module documentation](self) for the accepted syntax.
pub fn read_off(reader: impl Read) -> Result<RawMesh, MeshFormatError> {
    let mut lr = LineReader::new(reader);

    // Keyword line, possibly with the counts.
    let Some(line) = lr.next_content()? else {
        return Err(eof(0, "the OFF keyword".into()));
    };
    let first: Vec<&[u8]> = tokens(lr.content()).collect();
    if first[0] != b"OFF" {
        let kw = first[0];
        let msg = if kw.ends_with(b"OFF") && kw.len() <= 6 {
            format!(
                "OFF variant {} is not supported (only plain OFF: x y z per vertex)",
                quote(kw)
            )
        } else {
            format!(
                "not an OFF file: expected the keyword OFF, found {}",
                quote(kw)
            )
        };
        return Err(err(line, ParseErrorKind::Header(msg)));
    }
    let mut count_line = line;
    let mut counts: Vec<Vec<u8>> = first[1..].iter().map(|t| t.to_vec()).collect();
    if counts.is_empty() {
        let Some(line) = lr.next_content()? else {
            return Err(eof(lr.line_no(), "the counts line 'nv nf ne'".into()));
        };
        count_line = line;
        counts = tokens(lr.content()).map(|t| t.to_vec()).collect();
    }
    if !(2..=3).contains(&counts.len()) {
        return Err(err(
            count_line,
            ParseErrorKind::WrongFieldCount {
                what: "the counts line".into(),
                expected: "'nv nf' or 'nv nf ne'".into(),
                found: counts.len(),
            },
        ));
    }
    let nv = count(count_line, &counts[0], "vertices")?;
    let nf = count(count_line, &counts[1], "faces")?;
    if let Some(ne) = counts.get(2) {
        count(count_line, ne, "edges")?;
    }

    let mut vertices = Vec::with_capacity(capped_capacity(nv));
    for i in 0..nv as usize {
        let Some(line) = lr.next_content()? else {
            return Err(eof(lr.line_no(), format!("vertex {i} of {nv}")));
        };
        let toks: Vec<&[u8]> = tokens(lr.content()).collect();
        if toks.len() != 3 {
            return Err(err(
                line,
                ParseErrorKind::WrongFieldCount {
                    what: format!("vertex {i}"),
                    expected: "3 coordinates 'x y z'".into(),
                    found: toks.len(),
                },
            ));
        }
        let mut v = [0.0; 3];
        for (c, t) in v.iter_mut().zip(&toks) {
            *c = parse_f64(t).ok_or_else(|| {
                err(
                    line,
                    ParseErrorKind::InvalidNumber {
                        expected: format!("a coordinate of vertex {i}"),
                        found: quote(t),
                    },
                )
            })?;
            if !c.is_finite() {
                return Err(err(
                    line,
                    ParseErrorKind::NonFinite {
                        vertex: i,
                        value: *c,
                    },
                ));
            }
        }
        vertices.push(v);
    }

    let mut triangles = Vec::with_capacity(capped_capacity(nf));
    for face in 0..nf as usize {
        let Some(line) = lr.next_content()? else {
            return Err(eof(lr.line_no(), format!("face {face} of {nf}")));
        };
        let toks: Vec<&[u8]> = tokens(lr.content()).collect();
        let corners = parse_i64(toks[0])
            .and_then(|n| u64::try_from(n).ok())
            .ok_or_else(|| {
                err(
                    line,
                    ParseErrorKind::InvalidNumber {
                        expected: format!("the vertex count of face {face}"),
                        found: quote(toks[0]),
                    },
                )
            })?;
        if corners != 3 {
            return Err(err(line, ParseErrorKind::NotATriangle { face, corners }));
        }
        let extra = toks.len().saturating_sub(4);
        if toks.len() < 4 || !matches!(extra, 0 | 1 | 3 | 4) {
            return Err(err(
                line,
                ParseErrorKind::WrongFieldCount {
                    what: format!("face {face}"),
                    expected: "'3 a b c' and an optional colour of 1, 3 or 4 numbers".into(),
                    found: toks.len(),
                },
            ));
        }
        let mut t = [0u32; 3];
        for (slot, tok) in t.iter_mut().zip(&toks[1..4]) {
            let index = parse_i64(tok).ok_or_else(|| {
                err(
                    line,
                    ParseErrorKind::InvalidNumber {
                        expected: format!("a vertex index of face {face}"),
                        found: quote(tok),
                    },
                )
            })?;
            if index < 0 || index as u64 >= nv {
                return Err(err(
                    line,
                    ParseErrorKind::IndexOutOfRange {
                        face,
                        index,
                        vertex_count: nv as usize,
                    },
                ));
            }
            *slot = index as u32;
        }
        for tok in &toks[4..] {
            if parse_f64(tok).is_none() {
                return Err(err(
                    line,
                    ParseErrorKind::InvalidNumber {
                        expected: format!("a colour component of face {face}"),
                        found: quote(tok),
                    },
                ));
            }
        }
        triangles.push(t);
    }

    if let Some(line) = lr.next_content()? {
        let found = quote(lr.content().trim_ascii());
        return Err(err(
            line,
            ParseErrorKind::TrailingData {
                expected: format!("the {nf} faces declared in the header"),
                found,
            },
        ));
    }
    Ok(RawMesh {
        vertices,
        triangles,
    })
}

/// Write an OFF mesh with shortest round-trip float formatting.
///
/// Fails with [`MeshFormatError::InvalidMesh`] (before writing anything) on non-finite
/// coordinates or out-of-range indices.
pub fn write_off(mut writer: impl Write, mesh: &RawMesh) -> Result<(), MeshFormatError> {
    check_mesh(mesh)?;
    write_off_unchecked(&mut writer, mesh).map_err(MeshFormatError::io)
}

fn write_off_unchecked(w: &mut impl Write, mesh: &RawMesh) -> io::Result<()> {
    writeln!(w, "OFF")?;
    writeln!(w, "{} {} 0", mesh.vertices.len(), mesh.triangles.len())?;
    for v in &mesh.vertices {
        write_f64(w, v[0])?;
        w.write_all(b" ")?;
        write_f64(w, v[1])?;
        w.write_all(b" ")?;
        write_f64(w, v[2])?;
        w.write_all(b"\n")?;
    }
    for t in &mesh.triangles {
        writeln!(w, "3 {} {} {}", t[0], t[1], t[2])?;
    }
    w.flush()
}
