//! Wavefront OBJ reader and writer (geometry only).
//!
//! Read: `v x y z`, `v x y z w` (`w` ignored) and `v x y z r g b` (colour ignored);
//! `f` with corners `a`, `a/b`, `a//c` or `a/b/c`, where the vertex index `a` is 1-based
//! or negative (relative to the vertices defined so far) and must refer to a vertex
//! defined **earlier** in the file; texture and normal indices are checked to be integers
//! and then ignored. A face with more than three corners is an error (no
//! fan-triangulation, see the [parent module](super)).
//!
//! Accepted and ignored: `vt vn vp g o s mg usemtl mtllib l p` and the free-form geometry
//! statements (`cstype deg bmat step curv curv2 surf parm trim hole scrv sp end con lod
//! usemap maplib shadow_obj trace_obj bevel c_interp d_interp ctech stech`). Any other
//! statement is an error, so a file that is not OBJ at all is not read as an empty mesh.
//! `#` starts a comment; `\` line continuation is not supported.

use std::io::{self, Read, Write};

use super::{
    check_mesh, parse_f64, parse_i64, quote, tokens, write_f64, LineReader, MeshFormatError,
    ParseErrorKind, Position, RawMesh,
};

const IGNORED: &[&[u8]] = &[
    b"vt",
    b"vn",
    b"vp",
    b"g",
    b"o",
    b"s",
    b"mg",
    b"usemtl",
    b"mtllib",
    b"l",
    b"p",
    b"cstype",
    b"deg",
    b"bmat",
    b"step",
    b"curv",
    b"curv2",
    b"surf",
    b"parm",
    b"trim",
    b"hole",
    b"scrv",
    b"sp",
    b"end",
    b"con",
    b"lod",
    b"usemap",
    b"maplib",
    b"shadow_obj",
    b"trace_obj",
    b"bevel",
    b"c_interp",
    b"d_interp",
    b"ctech",
    b"stech",
];

fn err(line: usize, kind: ParseErrorKind) -> MeshFormatError {
    MeshFormatError::parse(Position::Line(line), kind)
}

/// Read an OBJ mesh. See the [module documentation](self) for the accepted syntax.
pub fn read_obj(reader: impl Read) -> Result<RawMesh, MeshFormatError> {
    let mut lr = LineReader::new(reader);
    let mut vertices: Vec<[f64; 3]> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    while let Some(line) = lr.next_content()? {
        let toks: Vec<&[u8]> = tokens(lr.content()).collect();
        match toks[0] {
            b"v" => {
                let vertex = vertices.len();
                let n = toks.len() - 1;
                if !matches!(n, 3 | 4 | 6) {
                    return Err(err(
                        line,
                        ParseErrorKind::WrongFieldCount {
                            what: format!("vertex {vertex}"),
                            expected: "'v x y z', 'v x y z w' or 'v x y z r g b'".into(),
                            found: n,
                        },
                    ));
                }
                let mut v = [0.0; 3];
                for (j, tok) in toks[1..].iter().enumerate() {
                    let x = parse_f64(tok).ok_or_else(|| {
                        err(
                            line,
                            ParseErrorKind::InvalidNumber {
                                expected: format!("a number in vertex {vertex}"),
                                found: quote(tok),
                            },
                        )
                    })?;
                    if j < 3 {
                        if !x.is_finite() {
                            return Err(err(line, ParseErrorKind::NonFinite { vertex, value: x }));
                        }
                        v[j] = x;
                    }
                }
                if vertices.len() as u64 >= super::MAX_ELEMENTS {
                    return Err(err(
                        line,
                        ParseErrorKind::CountTooLarge {
                            what: "vertices",
                            count: vertices.len() as u64 + 1,
                            limit: super::MAX_ELEMENTS,
                        },
                    ));
                }
                vertices.push(v);
            }
            b"f" => {
                let face = triangles.len();
                let corners = toks.len() - 1;
                if corners != 3 {
                    return Err(err(
                        line,
                        ParseErrorKind::NotATriangle {
                            face,
                            corners: corners as u64,
                        },
                    ));
                }
                let mut t = [0u32; 3];
                for (slot, tok) in t.iter_mut().zip(&toks[1..]) {
                    *slot = corner(line, face, tok, vertices.len())?;
                }
                triangles.push(t);
            }
            kw if IGNORED.contains(&kw) => {}
            kw => return Err(err(line, ParseErrorKind::UnknownStatement(quote(kw)))),
        }
    }
    Ok(RawMesh {
        vertices,
        triangles,
    })
}

/// Parse one face corner `a`, `a/b`, `a//c` or `a/b/c`; return the 0-based vertex index.
fn corner(line: usize, face: usize, tok: &[u8], defined: usize) -> Result<u32, MeshFormatError> {
    let bad = || {
        err(
            line,
            ParseErrorKind::InvalidNumber {
                expected: format!("a face corner 'v', 'v/vt', 'v//vn' or 'v/vt/vn' of face {face}"),
                found: quote(tok),
            },
        )
    };
    let mut parts = tok.split(|&b| b == b'/');
    let v = parts.next().and_then(parse_i64).ok_or_else(bad)?;
    let rest: Vec<&[u8]> = parts.collect();
    if rest.len() > 2 {
        return Err(bad());
    }
    for (k, part) in rest.iter().enumerate() {
        // `a/b` needs b; `a//c` has an empty texture index; `a/` is malformed.
        let allow_empty = k == 0 && rest.len() == 2;
        if part.is_empty() && allow_empty {
            continue;
        }
        if !matches!(parse_i64(part), Some(i) if i != 0) {
            return Err(bad());
        }
    }
    let resolved = if v > 0 {
        (v as u64 - 1) as usize
    } else if v < 0 {
        // -1 is the last vertex defined so far.
        match (defined as i64).checked_add(v) {
            Some(i) if i >= 0 => i as usize,
            _ => usize::MAX,
        }
    } else {
        usize::MAX
    };
    if resolved >= defined {
        return Err(err(
            line,
            ParseErrorKind::ObjIndexOutOfRange {
                face,
                index: v,
                defined,
            },
        ));
    }
    Ok(resolved as u32)
}

/// Write an OBJ mesh (`v` and `f` lines, 1-based indices, shortest round-trip floats).
///
/// Fails with [`MeshFormatError::InvalidMesh`] (before writing anything) on non-finite
/// coordinates or out-of-range indices.
pub fn write_obj(mut writer: impl Write, mesh: &RawMesh) -> Result<(), MeshFormatError> {
    check_mesh(mesh)?;
    write_obj_unchecked(&mut writer, mesh).map_err(MeshFormatError::io)
}

fn write_obj_unchecked(w: &mut impl Write, mesh: &RawMesh) -> io::Result<()> {
    writeln!(
        w,
        "# written by cellflow: {} vertices, {} triangles",
        mesh.vertices.len(),
        mesh.triangles.len()
    )?;
    for v in &mesh.vertices {
        w.write_all(b"v ")?;
        write_f64(w, v[0])?;
        w.write_all(b" ")?;
        write_f64(w, v[1])?;
        w.write_all(b" ")?;
        write_f64(w, v[2])?;
        w.write_all(b"\n")?;
    }
    for t in &mesh.triangles {
        writeln!(
            w,
            "f {} {} {}",
            u64::from(t[0]) + 1,
            u64::from(t[1]) + 1,
            u64::from(t[2]) + 1
        )?;
    }
    w.flush()
}
