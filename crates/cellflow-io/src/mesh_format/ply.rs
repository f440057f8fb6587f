//! PLY (Polygon File Format) reader and writer.
//!
//! Accepted: `format ascii 1.0`, `binary_little_endian 1.0` and `binary_big_endian 1.0`;
//! scalar types `char uchar short ushort int uint float double` and their sized aliases
//! (`int8` … `float64`); `comment` and `obj_info` lines.
//!
//! Required: an element `vertex` with scalar properties `x`, `y`, `z` (any numeric type;
//! `float` values are widened exactly to `f64`) and an element `face` with a list property
//! `vertex_indices` (or `vertex_index`) whose count type and item type are integers
//! (typically `list uchar int` or `list uchar uint`). Every face must have 3 indices.
//! Other properties and elements, in any order, are read and discarded.
//!
//! ASCII data must have one element record per line (as every PLY writer produces), which
//! lets the reader report a record with too many or too few values at its own line. In
//! binary files, errors give the byte offset of the offending value. Data after the last
//! element is an error in both encodings.
//!
//! The writer emits `double` coordinates and `list uchar int` faces (`uint` when a mesh has
//! more than 2³¹ vertices), so the binary encodings round-trip bit for bit and the ASCII one
//! through shortest round-trip formatting.

use std::io::{self, BufRead, BufReader, Read, Write};

use super::{
    capped_capacity, check_mesh, parse_f64, parse_i64, quote, tokens, write_f64, LineReader,
    MeshFormatError, ParseErrorKind, Position, RawMesh, MAX_ELEMENTS,
};

/// Encoding of the data section of a PLY file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    /// `format ascii 1.0`.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
    /// `format binary_big_endian 1.0`.
    BinaryBigEndian,
}

/// Header lines beyond this are rejected (real headers have a dozen or two).
const MAX_HEADER_LINES: usize = 10_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &[u8]) -> Option<Scalar> {
        Some(match name {
            b"char" | b"int8" => Scalar::I8,
            b"uchar" | b"uint8" => Scalar::U8,
            b"short" | b"int16" => Scalar::I16,
            b"ushort" | b"uint16" => Scalar::U16,
            b"int" | b"int32" => Scalar::I32,
            b"uint" | b"uint32" => Scalar::U32,
            b"float" | b"float32" => Scalar::F32,
            b"double" | b"float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    fn name(self) -> &'static str {
        match self {
            Scalar::I8 => "char",
            Scalar::U8 => "uchar",
            Scalar::I16 => "short",
            Scalar::U16 => "ushort",
            Scalar::I32 => "int",
            Scalar::U32 => "uint",
            Scalar::F32 => "float",
            Scalar::F64 => "double",
        }
    }

    fn range(self) -> (i64, i64) {
        match self {
            Scalar::I8 => (i8::MIN.into(), i8::MAX.into()),
            Scalar::U8 => (0, u8::MAX.into()),
            Scalar::I16 => (i16::MIN.into(), i16::MAX.into()),
            Scalar::U16 => (0, u16::MAX.into()),
            Scalar::I32 => (i32::MIN.into(), i32::MAX.into()),
            Scalar::U32 => (0, u32::MAX.into()),
            Scalar::F32 | Scalar::F64 => (i64::MIN, i64::MAX),
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Num {
    Int(i64),
    Float(f64),
}

impl Num {
    fn as_f64(self) -> f64 {
        match self {
            Num::Int(i) => i as f64,
            Num::Float(x) => x,
        }
    }

    /// The integer value. Integer PLY types always read as [`Num::Int`]; the header
    /// parser only calls this for those (a float would saturate, never panic).
    fn as_i64(self) -> i64 {
        match self {
            Num::Int(i) => i,
            Num::Float(x) => x as i64,
        }
    }
}

#[derive(Debug, Clone)]
enum PropKind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
struct Property {
    name: Vec<u8>,
    kind: PropKind,
}

#[derive(Debug, Clone)]
struct Element {
    name: Vec<u8>,
    count: u64,
    props: Vec<Property>,
}

fn header_err(line: usize, msg: String) -> MeshFormatError {
    MeshFormatError::parse(Position::Line(line), ParseErrorKind::Header(msg))
}

struct Header {
    encoding: PlyEncoding,
    elements: Vec<Element>,
}

fn parse_header<R: Read>(lr: &mut LineReader<R>) -> Result<Header, MeshFormatError> {
    match lr.next_line()? {
        Some((_, b"ply")) => {}
        Some((line, _)) => {
            return Err(header_err(
                line,
                "not a PLY file: the first line must be 'ply'".into(),
            ))
        }
        None => {
            return Err(MeshFormatError::parse(
                Position::Line(1),
                ParseErrorKind::UnexpectedEof {
                    expected: "the PLY magic line 'ply'".into(),
                },
            ))
        }
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some((line, _)) = lr.next_line()? else {
            return Err(MeshFormatError::parse(
                Position::Line(lr.line_no() + 1),
                ParseErrorKind::UnexpectedEof {
                    expected: "'end_header'".into(),
                },
            ));
        };
        if line > MAX_HEADER_LINES {
            return Err(header_err(
                line,
                format!("header longer than {MAX_HEADER_LINES} lines"),
            ));
        }
        let toks: Vec<&[u8]> = tokens(lr.current()).collect();
        let Some(&keyword) = toks.first() else {
            continue;
        };
        match keyword {
            b"comment" | b"obj_info" => {}
            b"format" => {
                if encoding.is_some() {
                    return Err(header_err(line, "a second 'format' line".into()));
                }
                if toks.len() != 3 || !toks[2].starts_with(b"1.") {
                    return Err(header_err(
                        line,
                        "expected 'format ascii|binary_little_endian|binary_big_endian 1.0'".into(),
                    ));
                }
                encoding = Some(match toks[1] {
                    b"ascii" => PlyEncoding::Ascii,
                    b"binary_little_endian" => PlyEncoding::BinaryLittleEndian,
                    b"binary_big_endian" => PlyEncoding::BinaryBigEndian,
                    other => {
                        return Err(header_err(
                            line,
                            format!("unknown PLY format {}", quote(other)),
                        ))
                    }
                });
            }
            b"element" => {
                if toks.len() != 3 {
                    return Err(header_err(line, "expected 'element NAME COUNT'".into()));
                }
                let count = parse_i64(toks[2])
                    .and_then(|n| u64::try_from(n).ok())
                    .ok_or_else(|| {
                        MeshFormatError::parse(
                            Position::Line(line),
                            ParseErrorKind::InvalidNumber {
                                expected: "an element count (a non-negative integer)".into(),
                                found: quote(toks[2]),
                            },
                        )
                    })?;
                if count > MAX_ELEMENTS {
                    return Err(MeshFormatError::parse(
                        Position::Line(line),
                        ParseErrorKind::CountTooLarge {
                            what: if toks[1] == b"vertex" {
                                "vertices"
                            } else {
                                "elements"
                            },
                            count,
                            limit: MAX_ELEMENTS,
                        },
                    ));
                }
                if elements.iter().any(|e| e.name == toks[1]) {
                    return Err(header_err(
                        line,
                        format!("element {} declared twice", quote(toks[1])),
                    ));
                }
                elements.push(Element {
                    name: toks[1].to_vec(),
                    count,
                    props: Vec::new(),
                });
            }
            b"property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(header_err(line, "'property' before any 'element'".into()));
                };
                let bad_type =
                    |t: &[u8]| header_err(line, format!("unknown property type {}", quote(t)));
                let (name, kind) = if toks.get(1) == Some(&&b"list"[..]) {
                    if toks.len() != 5 {
                        return Err(header_err(
                            line,
                            "expected 'property list COUNT_TYPE ITEM_TYPE NAME'".into(),
                        ));
                    }
                    let count = Scalar::parse(toks[2]).ok_or_else(|| bad_type(toks[2]))?;
                    let item = Scalar::parse(toks[3]).ok_or_else(|| bad_type(toks[3]))?;
                    if !count.is_integer() {
                        return Err(header_err(
                            line,
                            format!(
                                "list count type must be an integer type, not {}",
                                count.name()
                            ),
                        ));
                    }
                    (toks[4], PropKind::List { count, item })
                } else {
                    if toks.len() != 3 {
                        return Err(header_err(line, "expected 'property TYPE NAME'".into()));
                    }
                    let ty = Scalar::parse(toks[1]).ok_or_else(|| bad_type(toks[1]))?;
                    (toks[2], PropKind::Scalar(ty))
                };
                if element.props.iter().any(|p| p.name == name) {
                    return Err(header_err(
                        line,
                        format!("property {} declared twice", quote(name)),
                    ));
                }
                element.props.push(Property {
                    name: name.to_vec(),
                    kind,
                });
            }
            b"end_header" => {
                if toks.len() != 1 {
                    return Err(header_err(
                        line,
                        "unexpected text after 'end_header'".into(),
                    ));
                }
                let Some(encoding) = encoding else {
                    return Err(header_err(
                        line,
                        "no 'format' line before 'end_header'".into(),
                    ));
                };
                return Ok(Header { encoding, elements });
            }
            other => {
                return Err(header_err(
                    line,
                    format!("unknown header keyword {}", quote(other)),
                ))
            }
        }
    }
}

/// Source of element values: one line per record (ASCII) or a byte stream (binary).
enum Body<R> {
    Ascii {
        lr: LineReader<R>,
        line: Vec<u8>,
        ranges: Vec<(usize, usize)>,
        next: usize,
    },
    Binary {
        reader: BufReader<R>,
        offset: u64,
        little: bool,
    },
}

impl<R: Read> Body<R> {
    fn position(&self) -> Position {
        match self {
            Body::Ascii { lr, .. } => Position::Line(lr.line_no()),
            Body::Binary { offset, .. } => Position::Byte(*offset),
        }
    }

    /// Start a record (ASCII: load its line).
    fn begin(&mut self, what: &dyn Fn() -> String) -> Result<(), MeshFormatError> {
        if let Body::Ascii {
            lr,
            line,
            ranges,
            next,
        } = self
        {
            loop {
                let Some((_, l)) = lr.next_line()? else {
                    return Err(MeshFormatError::parse(
                        Position::Line(lr.line_no() + 1),
                        ParseErrorKind::UnexpectedEof { expected: what() },
                    ));
                };
                line.clear();
                line.extend_from_slice(l);
                ranges.clear();
                let mut start = None;
                for (i, b) in line.iter().enumerate() {
                    match (b.is_ascii_whitespace(), start) {
                        (false, None) => start = Some(i),
                        (true, Some(s)) => {
                            ranges.push((s, i));
                            start = None;
                        }
                        _ => {}
                    }
                }
                if let Some(s) = start {
                    ranges.push((s, line.len()));
                }
                *next = 0;
                if !ranges.is_empty() {
                    return Ok(());
                }
            }
        }
        Ok(())
    }

    /// End a record (ASCII: it must have no values left).
    fn end(&mut self, what: &dyn Fn() -> String, expected: usize) -> Result<(), MeshFormatError> {
        if let Body::Ascii {
            lr, ranges, next, ..
        } = self
        {
            if *next != ranges.len() {
                return Err(MeshFormatError::parse(
                    Position::Line(lr.line_no()),
                    ParseErrorKind::WrongFieldCount {
                        what: what(),
                        expected: format!("{expected} values as declared in the header"),
                        found: ranges.len(),
                    },
                ));
            }
        }
        Ok(())
    }

    fn value(&mut self, ty: Scalar, what: &dyn Fn() -> String) -> Result<Num, MeshFormatError> {
        match self {
            Body::Ascii {
                lr,
                line,
                ranges,
                next,
            } => {
                let pos = Position::Line(lr.line_no());
                let Some(&(s, e)) = ranges.get(*next) else {
                    return Err(MeshFormatError::parse(
                        pos,
                        ParseErrorKind::WrongFieldCount {
                            what: what(),
                            expected: "more values, as declared in the header".into(),
                            found: ranges.len(),
                        },
                    ));
                };
                *next += 1;
                let tok = &line[s..e];
                let bad = || {
                    MeshFormatError::parse(
                        pos,
                        ParseErrorKind::InvalidNumber {
                            expected: format!("{} ({})", what(), ty.name()),
                            found: quote(tok),
                        },
                    )
                };
                if ty.is_integer() {
                    let v = parse_i64(tok).ok_or_else(bad)?;
                    let (lo, hi) = ty.range();
                    if v < lo || v > hi {
                        return Err(bad());
                    }
                    Ok(Num::Int(v))
                } else {
                    Ok(Num::Float(parse_f64(tok).ok_or_else(bad)?))
                }
            }
            Body::Binary {
                reader,
                offset,
                little,
            } => {
                let mut b = [0u8; 8];
                let n = ty.size();
                if let Err(e) = reader.read_exact(&mut b[..n]) {
                    return Err(if e.kind() == io::ErrorKind::UnexpectedEof {
                        MeshFormatError::parse(
                            Position::Byte(*offset),
                            ParseErrorKind::UnexpectedEof {
                                expected: format!("{} ({})", what(), ty.name()),
                            },
                        )
                    } else {
                        MeshFormatError::io(e)
                    });
                }
                *offset += n as u64;
                if !*little {
                    b[..n].reverse();
                }
                Ok(match ty {
                    Scalar::I8 => Num::Int(i8::from_le_bytes([b[0]]).into()),
                    Scalar::U8 => Num::Int(b[0].into()),
                    Scalar::I16 => Num::Int(i16::from_le_bytes([b[0], b[1]]).into()),
                    Scalar::U16 => Num::Int(u16::from_le_bytes([b[0], b[1]]).into()),
                    Scalar::I32 => Num::Int(i32::from_le_bytes([b[0], b[1], b[2], b[3]]).into()),
                    Scalar::U32 => Num::Int(u32::from_le_bytes([b[0], b[1], b[2], b[3]]).into()),
                    Scalar::F32 => Num::Float(f32::from_le_bytes([b[0], b[1], b[2], b[3]]).into()),
                    Scalar::F64 => Num::Float(f64::from_le_bytes(b)),
                })
            }
        }
    }

    /// After the last element: nothing but blank lines (ASCII) or nothing (binary).
    fn finish(&mut self) -> Result<(), MeshFormatError> {
        let expected = "the last element declared in the header".to_string();
        match self {
            Body::Ascii { lr, .. } => {
                while let Some((line, l)) = lr.next_line()? {
                    let t = l.trim_ascii();
                    if !t.is_empty() {
                        let found = quote(t);
                        return Err(MeshFormatError::parse(
                            Position::Line(line),
                            ParseErrorKind::TrailingData { expected, found },
                        ));
                    }
                }
                Ok(())
            }
            Body::Binary { reader, offset, .. } => {
                let rest = reader.fill_buf().map_err(MeshFormatError::io)?;
                if rest.is_empty() {
                    Ok(())
                } else {
                    let found = format!("{} or more bytes", rest.len());
                    Err(MeshFormatError::parse(
                        Position::Byte(*offset),
                        ParseErrorKind::TrailingData { expected, found },
                    ))
                }
            }
        }
    }
}

/// Read a PLY mesh (ASCII or binary). See the [module documentation](self).
pub fn read_ply(reader: impl Read) -> Result<RawMesh, MeshFormatError> {
    let mut lr = LineReader::new(reader);
    let header = parse_header(&mut lr)?;

    let find = |name: &[u8]| header.elements.iter().position(|e| e.name == name);
    let Some(vi) = find(b"vertex") else {
        return Err(header_err(
            lr.line_no(),
            "no 'vertex' element in the header".into(),
        ));
    };
    let Some(fi) = find(b"face") else {
        return Err(header_err(
            lr.line_no(),
            "no 'face' element in the header".into(),
        ));
    };
    let vertex = &header.elements[vi];
    let mut xyz = [0usize; 3];
    for (slot, axis) in xyz.iter_mut().zip([&b"x"[..], b"y", b"z"]) {
        match vertex.props.iter().position(|p| p.name == axis) {
            Some(i) if matches!(vertex.props[i].kind, PropKind::Scalar(_)) => *slot = i,
            Some(_) => {
                return Err(header_err(
                    lr.line_no(),
                    format!(
                        "vertex property {} must be a scalar, not a list",
                        quote(axis)
                    ),
                ))
            }
            None => {
                return Err(header_err(
                    lr.line_no(),
                    format!("the vertex element has no property {}", quote(axis)),
                ))
            }
        }
    }
    let face = &header.elements[fi];
    let Some(index_prop) = face
        .props
        .iter()
        .position(|p| p.name == b"vertex_indices" || p.name == b"vertex_index")
    else {
        return Err(header_err(
            lr.line_no(),
            "the face element has no list property 'vertex_indices'".into(),
        ));
    };
    match face.props[index_prop].kind {
        PropKind::List { item, .. } if item.is_integer() => {}
        _ => {
            return Err(header_err(
                lr.line_no(),
                "face property 'vertex_indices' must be a list of an integer type".into(),
            ))
        }
    }
    let nv = vertex.count;

    let header_bytes = lr.consumed();
    let mut body = match header.encoding {
        PlyEncoding::Ascii => Body::Ascii {
            lr,
            line: Vec::new(),
            ranges: Vec::new(),
            next: 0,
        },
        enc => Body::Binary {
            reader: lr.into_inner(),
            offset: header_bytes,
            little: enc == PlyEncoding::BinaryLittleEndian,
        },
    };

    let mut vertices = Vec::with_capacity(capped_capacity(nv));
    let mut triangles = Vec::with_capacity(capped_capacity(face.count));
    for (ei, element) in header.elements.iter().enumerate() {
        if element.props.is_empty() {
            continue;
        }
        let ename = String::from_utf8_lossy(&element.name);
        let total = element.count;
        for k in 0..total as usize {
            let record = || format!("{ename} {k} of {total}");
            body.begin(&record)?;
            let mut v = [0.0f64; 3];
            let mut tri = [0u32; 3];
            let mut values = 0usize;
            for (pi, prop) in element.props.iter().enumerate() {
                let pname = String::from_utf8_lossy(&prop.name);
                match prop.kind {
                    PropKind::Scalar(ty) => {
                        let what = || format!("property {pname} of {ename} {k} of {total}");
                        let pos = body.position();
                        let x = body.value(ty, &what)?.as_f64();
                        values += 1;
                        if ei == vi {
                            if let Some(axis) = xyz.iter().position(|&i| i == pi) {
                                if !x.is_finite() {
                                    return Err(MeshFormatError::parse(
                                        pos,
                                        ParseErrorKind::NonFinite {
                                            vertex: k,
                                            value: x,
                                        },
                                    ));
                                }
                                v[axis] = x;
                            }
                        }
                    }
                    PropKind::List { count, item } => {
                        let what =
                            || format!("the length of list {pname} of {ename} {k} of {total}");
                        let pos = body.position();
                        let n = body.value(count, &what)?.as_i64();
                        values += 1;
                        let is_indices = ei == fi && pi == index_prop;
                        if n < 0 || (is_indices && n != 3) {
                            return Err(MeshFormatError::parse(
                                pos,
                                if is_indices {
                                    ParseErrorKind::NotATriangle {
                                        face: k,
                                        corners: n.max(0) as u64,
                                    }
                                } else {
                                    ParseErrorKind::InvalidNumber {
                                        expected: format!(
                                            "a non-negative list length for {pname} of {ename} {k}"
                                        ),
                                        found: n.to_string(),
                                    }
                                },
                            ));
                        }
                        for j in 0..n as u64 {
                            let what =
                                || format!("item {j} of list {pname} of {ename} {k} of {total}");
                            let pos = body.position();
                            let x = body.value(item, &what)?;
                            values += 1;
                            if is_indices {
                                let index = x.as_i64();
                                if index < 0 || index as u64 >= nv {
                                    return Err(MeshFormatError::parse(
                                        pos,
                                        ParseErrorKind::IndexOutOfRange {
                                            face: k,
                                            index,
                                            vertex_count: nv as usize,
                                        },
                                    ));
                                }
                                tri[j as usize] = index as u32;
                            }
                        }
                    }
                }
            }
            body.end(&record, values)?;
            if ei == vi {
                vertices.push(v);
            } else if ei == fi {
                triangles.push(tri);
            }
        }
    }
    body.finish()?;
    Ok(RawMesh {
        vertices,
        triangles,
    })
}

/// Write a PLY mesh in the given encoding.
///
/// Fails with [`MeshFormatError::InvalidMesh`] (before writing anything) on non-finite
/// coordinates or out-of-range indices.
pub fn write_ply(
    mut writer: impl Write,
    mesh: &RawMesh,
    encoding: PlyEncoding,
) -> Result<(), MeshFormatError> {
    check_mesh(mesh)?;
    write_ply_unchecked(&mut writer, mesh, encoding).map_err(MeshFormatError::io)
}

fn write_ply_unchecked(
    w: &mut impl Write,
    mesh: &RawMesh,
    encoding: PlyEncoding,
) -> io::Result<()> {
    let format = match encoding {
        PlyEncoding::Ascii => "ascii",
        PlyEncoding::BinaryLittleEndian => "binary_little_endian",
        PlyEncoding::BinaryBigEndian => "binary_big_endian",
    };
    let index_type = if mesh.vertices.len() as u64 > i32::MAX as u64 + 1 {
        "uint"
    } else {
        "int"
    };
    write!(
        w,
        "ply\nformat {format} 1.0\ncomment written by cellflow\n\
         element vertex {}\nproperty double x\nproperty double y\nproperty double z\n\
         element face {}\nproperty list uchar {index_type} vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.triangles.len()
    )?;
    match encoding {
        PlyEncoding::Ascii => {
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
        }
        PlyEncoding::BinaryLittleEndian | PlyEncoding::BinaryBigEndian => {
            let le = encoding == PlyEncoding::BinaryLittleEndian;
            for v in &mesh.vertices {
                for &c in v {
                    w.write_all(&if le { c.to_le_bytes() } else { c.to_be_bytes() })?;
                }
            }
            for t in &mesh.triangles {
                w.write_all(&[3])?;
                for &i in t {
                    w.write_all(&if le { i.to_le_bytes() } else { i.to_be_bytes() })?;
                }
            }
        }
    }
    w.flush()
}
