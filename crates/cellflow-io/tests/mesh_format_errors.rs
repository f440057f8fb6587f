//! One test per error kind of the mesh readers: the kind, the position (line or byte) and
//! the message a user sees.

use std::path::PathBuf;

use cellflow_io::mesh_format::{
    read_mesh, read_obj, read_off, read_ply, MeshFormatError, ParseErrorKind, Position,
    MAX_LINE_BYTES,
};

fn kind(
    r: Result<cellflow_io::mesh_format::RawMesh, MeshFormatError>,
) -> (Position, ParseErrorKind) {
    match r {
        Err(MeshFormatError::Parse { position, kind, .. }) => (position, kind),
        other => panic!("expected a parse error, got {other:?}"),
    }
}

fn off(s: &str) -> (Position, ParseErrorKind) {
    kind(read_off(s.as_bytes()))
}
fn obj(s: &str) -> (Position, ParseErrorKind) {
    kind(read_obj(s.as_bytes()))
}
fn ply(s: &[u8]) -> (Position, ParseErrorKind) {
    kind(read_ply(s))
}

const TET_OFF: &str =
    "OFF\n4 4 6\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 1 2 3\n3 0 3 2\n";

// ---------------------------------------------------------------- OFF

#[test]
fn off_valid_variants_are_read() {
    let m = read_off(TET_OFF.as_bytes()).unwrap();
    assert_eq!(m.vertices.len(), 4);
    assert_eq!(m.triangles[2], [1, 2, 3]);
    // Counts on the keyword line, comments, blank lines, CRLF, face colours, no edge count.
    let s = "# header comment\r\nOFF 3 1\r\n\r\n0 0 0 # origin\r\n1 0 0\r\n0 1 0\r\n3 0 1 2 255 0 0\r\n\n# end\n";
    let m = read_off(s.as_bytes()).unwrap();
    assert_eq!(m.vertices[1], [1.0, 0.0, 0.0]);
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
}

#[test]
fn off_error_message_names_file_line_and_expectation() {
    // 10 vertices; face 3 (on line 16) refers to vertex 12.
    let mut s = String::from("OFF\n10 4 0\n");
    for i in 0..10 {
        s.push_str(&format!("{i} 0 0\n"));
    }
    s.push_str("3 0 1 2\n3 1 2 3\n3 2 3 4\n3 0 1 12\n");
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let p = dir.join("mesh_format_errors_mesh.off");
    std::fs::write(&p, &s).unwrap();
    let e = read_mesh(&p).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "{}:16: face 3 refers to vertex 12 but the file has 10 vertices",
            p.display()
        )
    );
    assert_eq!(e.position(), Some(Position::Line(16)));
    // Without a path, the message still has the line.
    let e = read_off(s.as_bytes()).unwrap_err();
    assert_eq!(
        e.to_string(),
        "line 16: face 3 refers to vertex 12 but the file has 10 vertices"
    );
}

#[test]
fn off_not_an_off_file() {
    let (pos, k) = off("PLY\n1 2 3\n");
    assert_eq!(pos, Position::Line(1));
    assert!(
        matches!(k, ParseErrorKind::Header(ref m) if m.contains("not an OFF file")),
        "{k}"
    );
    let (_, k) = off("COFF\n0 0 0\n");
    assert!(
        matches!(k, ParseErrorKind::Header(ref m) if m.contains("not supported")),
        "{k}"
    );
    let (_, k) = off("");
    assert!(matches!(k, ParseErrorKind::UnexpectedEof { .. }), "{k}");
}

#[test]
fn off_bad_counts() {
    let (pos, k) = off("OFF\n4 x 6\n");
    assert_eq!(pos, Position::Line(2));
    assert!(matches!(k, ParseErrorKind::InvalidNumber { .. }), "{k}");
    let (_, k) = off("OFF\n-4 4 6\n");
    assert!(matches!(k, ParseErrorKind::InvalidNumber { .. }), "{k}");
    let (_, k) = off("OFF\n4\n");
    assert!(
        matches!(k, ParseErrorKind::WrongFieldCount { found: 1, .. }),
        "{k}"
    );
    let (_, k) = off("OFF\n");
    assert!(matches!(k, ParseErrorKind::UnexpectedEof { .. }), "{k}");
}

#[test]
fn off_absurd_count_is_rejected_before_allocating() {
    let (_, k) = off("OFF\n99999999999999 1 0\n");
    assert!(
        matches!(
            k,
            ParseErrorKind::CountTooLarge {
                what: "vertices",
                count: 99999999999999,
                ..
            }
        ),
        "{k}"
    );
    // Under the limit but far more than the data: fails at end of file, without
    // reserving gigabytes (this would abort the test process otherwise).
    let (pos, k) = off("OFF\n4000000000 4000000000 0\n0 0 0\n");
    assert_eq!(pos, Position::Line(4));
    assert!(
        matches!(k, ParseErrorKind::UnexpectedEof { ref expected } if expected == "vertex 1 of 4000000000"),
        "{k}"
    );
}

#[test]
fn off_truncated() {
    let t = &TET_OFF[..TET_OFF.len() - 9]; // drop the last face line
    let (pos, k) = off(t);
    assert_eq!(pos, Position::Line(10));
    assert!(
        matches!(k, ParseErrorKind::UnexpectedEof { ref expected } if expected == "face 3 of 4"),
        "{k}"
    );
}

#[test]
fn off_wrong_vertex_record() {
    let (pos, k) = off("OFF\n3 0 0\n0 0 0\n1 0\n0 1 0\n");
    assert_eq!(pos, Position::Line(4));
    assert!(
        matches!(k, ParseErrorKind::WrongFieldCount { found: 2, .. }),
        "{k}"
    );
    let (_, k) = off("OFF\n1 0 0\n0 zero 0\n");
    assert!(
        matches!(k, ParseErrorKind::InvalidNumber { ref found, .. } if found == "\"zero\""),
        "{k}"
    );
}

#[test]
fn off_non_finite_coordinates() {
    for bad in ["nan", "NaN", "inf", "-infinity", "1e400"] {
        let (pos, k) = off(&format!("OFF\n2 0 0\n0 0 0\n1 {bad} 0\n"));
        assert_eq!(pos, Position::Line(4));
        assert!(
            matches!(k, ParseErrorKind::NonFinite { vertex: 1, .. }),
            "{bad}: {k}"
        );
    }
}

#[test]
fn off_index_out_of_range_and_negative() {
    let (_, k) = off("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n");
    assert_eq!(
        k,
        ParseErrorKind::IndexOutOfRange {
            face: 0,
            index: 3,
            vertex_count: 3
        }
    );
    let (_, k) = off("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n");
    assert_eq!(
        k,
        ParseErrorKind::IndexOutOfRange {
            face: 0,
            index: -1,
            vertex_count: 3
        }
    );
}

#[test]
fn off_polygons_are_rejected() {
    let (pos, k) = off("OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n");
    assert_eq!(pos, Position::Line(7));
    assert_eq!(
        k,
        ParseErrorKind::NotATriangle {
            face: 0,
            corners: 4
        }
    );
    assert!(k.to_string().contains("only triangles"), "{k}");
    // Too few indices for the declared 3, or a malformed colour.
    let (_, k) = off("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n");
    assert!(matches!(k, ParseErrorKind::WrongFieldCount { .. }), "{k}");
    let (_, k) = off("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 1 2\n");
    assert!(matches!(k, ParseErrorKind::WrongFieldCount { .. }), "{k}");
}

#[test]
fn off_more_data_than_declared() {
    let s = format!("{TET_OFF}3 0 1 2\n");
    let (pos, k) = off(&s);
    assert_eq!(pos, Position::Line(11));
    assert!(matches!(k, ParseErrorKind::TrailingData { .. }), "{k}");
}

#[test]
fn off_line_too_long() {
    let mut s = String::from("OFF\n1 0 0\n");
    s.push_str(&"1".repeat(MAX_LINE_BYTES + 10));
    let (pos, k) = off(&s);
    assert_eq!(pos, Position::Line(3));
    assert!(matches!(k, ParseErrorKind::LineTooLong { .. }), "{k}");
}

// ---------------------------------------------------------------- PLY

const PLY_HEAD: &str = "ply\nformat ascii 1.0\ncomment test\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";

fn ply_ascii(body: &str) -> Vec<u8> {
    format!("{PLY_HEAD}{body}").into_bytes()
}

#[test]
fn ply_ascii_valid_with_extra_properties_and_elements() {
    let s = "ply\r\nformat ascii 1.0\r\nobj_info x\r\nelement vertex 3\r\nproperty double x\r\nproperty float nx\r\nproperty double y\r\nproperty double z\r\nproperty list uchar float junk\r\nelement face 1\r\nproperty uchar flags\r\nproperty list uchar uint vertex_index\r\nelement edge 2\r\nproperty int v1\r\nproperty int v2\r\nend_header\r\n\
        0.5 9 1.5 2.5 2 0.1 0.2\r\n1 0 0 0 0\r\n0 0 1 1 1 7.5\r\n7 3 0 1 2\r\n0 1\r\n1 2\r\n";
    let m = read_ply(s.as_bytes()).unwrap();
    assert_eq!(
        m.vertices,
        vec![[0.5, 1.5, 2.5], [1.0, 0.0, 0.0], [0.0, 1.0, 1.0]]
    );
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
}

#[test]
fn ply_header_errors() {
    let cases: &[(&str, &str)] = &[
        ("PLY\n", "first line must be 'ply'"),
        ("ply\nformat binary 1.0\nend_header\n", "unknown PLY format"),
        ("ply\nformat ascii 2.0\nend_header\n", "expected 'format"),
        ("ply\nelement vertex 3\nend_header\n", "no 'format' line"),
        ("ply\nformat ascii 1.0\nproperty float x\nend_header\n", "before any 'element'"),
        ("ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n", "unknown property type"),
        ("ply\nformat ascii 1.0\nelement vertex 1\nproperty list float int x\nend_header\n", "count type must be an integer"),
        ("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float x\nend_header\n", "declared twice"),
        ("ply\nformat ascii 1.0\nfrobnicate\nend_header\n", "unknown header keyword"),
        ("ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n", "no 'vertex' element"),
        ("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n", "no 'face' element"),
        ("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n", "no property \"y\""),
        ("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar float vertex_indices\nend_header\n", "list of an integer type"),
        ("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty int vertex_indices\nend_header\n", "list of an integer type"),
    ];
    for (text, needle) in cases {
        let (_, k) = ply(text.as_bytes());
        assert!(matches!(k, ParseErrorKind::Header(_)), "{text:?}: {k}");
        assert!(k.to_string().contains(needle), "{text:?}: {k}");
    }
    let (pos, k) = ply(b"ply\nformat ascii 1.0\nelement vertex 3\n");
    assert_eq!(pos, Position::Line(4));
    assert!(matches!(k, ParseErrorKind::UnexpectedEof { .. }), "{k}");
    let (pos, k) = ply(b"ply\nformat ascii 1.0\nelement vertex 99999999999\n");
    assert_eq!(pos, Position::Line(3));
    assert!(
        matches!(
            k,
            ParseErrorKind::CountTooLarge {
                what: "vertices",
                ..
            }
        ),
        "{k}"
    );
}

#[test]
fn ply_ascii_data_errors() {
    // Truncated.
    let (pos, k) = ply(&ply_ascii("0 0 0\n1 0 0\n"));
    assert_eq!(pos, Position::Line(13));
    assert!(
        matches!(k, ParseErrorKind::UnexpectedEof { ref expected } if expected.contains("vertex 2 of 3")),
        "{k}"
    );
    // Too many values on a record.
    let (pos, k) = ply(&ply_ascii("0 0 0\n1 0 0 5\n0 1 0\n3 0 1 2\n"));
    assert_eq!(pos, Position::Line(12));
    assert!(
        matches!(k, ParseErrorKind::WrongFieldCount { found: 4, .. }),
        "{k}"
    );
    // Too few.
    let (_, k) = ply(&ply_ascii("0 0 0\n1 0\n0 1 0\n3 0 1 2\n"));
    assert!(matches!(k, ParseErrorKind::WrongFieldCount { .. }), "{k}");
    // Not a number / out of the type's range.
    let (_, k) = ply(&ply_ascii("0 0 0\n1 0 0\n0 1 x\n3 0 1 2\n"));
    assert!(matches!(k, ParseErrorKind::InvalidNumber { .. }), "{k}");
    let (_, k) = ply(&ply_ascii("0 0 0\n1 0 0\n0 1 0\n300 0 1 2\n"));
    assert!(matches!(k, ParseErrorKind::InvalidNumber { .. }), "{k}");
    // NaN.
    let (pos, k) = ply(&ply_ascii("0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n"));
    assert_eq!(pos, Position::Line(12));
    assert!(
        matches!(k, ParseErrorKind::NonFinite { vertex: 1, .. }),
        "{k}"
    );
    // Index out of range; negative.
    let (pos, k) = ply(&ply_ascii("0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"));
    assert_eq!(pos, Position::Line(14));
    assert_eq!(
        k,
        ParseErrorKind::IndexOutOfRange {
            face: 0,
            index: 3,
            vertex_count: 3
        }
    );
    let (_, k) = ply(&ply_ascii("0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n"));
    assert!(
        matches!(k, ParseErrorKind::IndexOutOfRange { index: -1, .. }),
        "{k}"
    );
    // Quad.
    let (_, k) = ply(&ply_ascii("0 0 0\n1 0 0\n0 1 0\n4 0 1 2 0\n"));
    assert_eq!(
        k,
        ParseErrorKind::NotATriangle {
            face: 0,
            corners: 4
        }
    );
    // Trailing data.
    let (pos, k) = ply(&ply_ascii("0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 2\n"));
    assert_eq!(pos, Position::Line(15));
    assert!(matches!(k, ParseErrorKind::TrailingData { .. }), "{k}");
}

fn binary_ply(nv: u64, nf: u64, body: &[u8]) -> Vec<u8> {
    let mut v = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\nproperty float z\nelement face {nf}\nproperty list uchar uint vertex_indices\nend_header\n"
    )
    .into_bytes();
    v.extend_from_slice(body);
    v
}

fn f32s(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn tri(t: [u32; 3]) -> Vec<u8> {
    let mut v = vec![3u8];
    v.extend(t.iter().flat_map(|x| x.to_le_bytes()));
    v
}

#[test]
fn ply_binary_float_uint_is_read() {
    let mut body = f32s(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.1, 0.0]);
    body.extend(tri([0, 1, 2]));
    let m = read_ply(&binary_ply(3, 1, &body)[..]).unwrap();
    assert_eq!(m.vertices[2][1], f64::from(0.1f32));
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
}

#[test]
fn ply_binary_errors_report_byte_offsets() {
    let header_len = binary_ply(3, 1, &[]).len() as u64;
    // Truncated in the middle of vertex 2's y.
    let body = f32s(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    let (pos, k) = ply(&binary_ply(3, 1, &body[..body.len() - 2]));
    assert_eq!(pos, Position::Byte(header_len + 7 * 4));
    assert!(
        matches!(k, ParseErrorKind::UnexpectedEof { ref expected } if expected.contains("property y of vertex 2")),
        "{k}"
    );
    // NaN in vertex 1's x.
    let mut body = f32s(&[0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, 0.0, 1.0, 0.0]);
    body.extend(tri([0, 1, 2]));
    let (pos, k) = ply(&binary_ply(3, 1, &body));
    assert_eq!(pos, Position::Byte(header_len + 12));
    assert!(
        matches!(k, ParseErrorKind::NonFinite { vertex: 1, .. }),
        "{k}"
    );
    // Index out of range: the third index of face 0.
    let mut body = f32s(&[0.0; 9]);
    body.extend(tri([0, 1, 7]));
    let (pos, k) = ply(&binary_ply(3, 1, &body));
    assert_eq!(pos, Position::Byte(header_len + 36 + 1 + 8));
    assert_eq!(
        k,
        ParseErrorKind::IndexOutOfRange {
            face: 0,
            index: 7,
            vertex_count: 3
        }
    );
    let e = read_ply(&binary_ply(3, 1, &body)[..]).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "byte {}: face 0 refers to vertex 7 but the file has 3 vertices",
            header_len + 45
        )
    );
    // Quad.
    let mut body = f32s(&[0.0; 9]);
    body.push(4);
    let (pos, k) = ply(&binary_ply(3, 1, &body));
    assert_eq!(pos, Position::Byte(header_len + 36));
    assert_eq!(
        k,
        ParseErrorKind::NotATriangle {
            face: 0,
            corners: 4
        }
    );
    // Trailing bytes.
    let mut body = f32s(&[0.0; 9]);
    body.extend(tri([0, 1, 2]));
    body.push(0);
    let (pos, k) = ply(&binary_ply(3, 1, &body));
    assert_eq!(pos, Position::Byte(header_len + 36 + 13));
    assert!(matches!(k, ParseErrorKind::TrailingData { .. }), "{k}");
}

#[test]
fn ply_binary_absurd_counts_do_not_allocate() {
    // 4e9 vertices declared, 12 bytes present.
    let (pos, k) = ply(&binary_ply(
        4_000_000_000,
        4_000_000_000,
        &f32s(&[1.0, 2.0, 3.0]),
    ));
    assert!(matches!(pos, Position::Byte(_)));
    assert!(
        matches!(k, ParseErrorKind::UnexpectedEof { ref expected } if expected.contains("vertex 1 of 4000000000")),
        "{k}"
    );
    // An unknown element with no properties and a huge count is skipped in O(1).
    let mut s = binary_ply(0, 0, &[]);
    let at = s.len() - b"end_header\n".len();
    s.splice(at..at, b"element nothing 4294967295\n".iter().copied());
    assert_eq!(read_ply(&s[..]).unwrap().vertices.len(), 0);
}

#[test]
fn ply_big_endian_double_is_read() {
    let mut s = b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
    for x in [0.1f64, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0, 1.0, -0.0] {
        s.extend(x.to_be_bytes());
    }
    s.push(3);
    for i in [2i32, 1, 0] {
        s.extend(i.to_be_bytes());
    }
    let m = read_ply(&s[..]).unwrap();
    assert_eq!(m.vertices[0], [0.1, 0.2, 0.3]);
    assert_eq!(m.triangles, vec![[2, 1, 0]]);
}

// ---------------------------------------------------------------- OBJ

#[test]
fn obj_valid_forms_are_read() {
    let s = "# comment\nmtllib a.mtl\no thing\nv 0 0 0\nv 1 0 0 1.0\nv 0 1 0 0.5 0.5 0.5\nvt 0 0\nvn 0 0 1\ng group\nusemtl red\ns off\n\
             f 1 2 3\nf 1/1 2/1 3/1\nf 1//1 2//1 3//1\nf 1/1/1 2/1/1 3/1/1\nf -3 -2 -1\nf -3/1/1 2 -1//1\nl 1 2\n";
    let m = read_obj(s.as_bytes()).unwrap();
    assert_eq!(m.vertices.len(), 3);
    assert_eq!(m.triangles, vec![[0, 1, 2]; 6]);
}

#[test]
fn obj_negative_indices_are_relative_to_the_current_line() {
    let s = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 0 0 1\nf -4 -1 -2\n";
    let m = read_obj(s.as_bytes()).unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 3, 2]]);
}

#[test]
fn obj_errors() {
    let v3 = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    let (pos, k) = obj(&format!("{v3}f 1 2 3 1\n"));
    assert_eq!(pos, Position::Line(4));
    assert_eq!(
        k,
        ParseErrorKind::NotATriangle {
            face: 0,
            corners: 4
        }
    );
    let (_, k) = obj(&format!("{v3}f 1 2\n"));
    assert_eq!(
        k,
        ParseErrorKind::NotATriangle {
            face: 0,
            corners: 2
        }
    );
    // Forward reference, zero, too negative.
    let (_, k) = obj(&format!("{v3}f 1 2 4\nv 0 0 1\n"));
    assert_eq!(
        k,
        ParseErrorKind::ObjIndexOutOfRange {
            face: 0,
            index: 4,
            defined: 3
        }
    );
    let (_, k) = obj(&format!("{v3}f 0 1 2\n"));
    assert!(
        matches!(k, ParseErrorKind::ObjIndexOutOfRange { index: 0, .. }),
        "{k}"
    );
    let (_, k) = obj(&format!("{v3}f -4 1 2\n"));
    assert!(
        matches!(k, ParseErrorKind::ObjIndexOutOfRange { index: -4, .. }),
        "{k}"
    );
    // Malformed corners.
    for bad in [
        "1/", "1/2/", "1/2/3/4", "a/1", "1/x", "1//0", "/1", "1/0", "+",
    ] {
        let (pos, k) = obj(&format!("{v3}f 1 2 {bad}\n"));
        assert_eq!(pos, Position::Line(4));
        assert!(
            matches!(k, ParseErrorKind::InvalidNumber { .. }),
            "{bad}: {k}"
        );
    }
    // Vertex records.
    let (pos, k) = obj("v 0 0 0\nv 1 0\n");
    assert_eq!(pos, Position::Line(2));
    assert!(
        matches!(k, ParseErrorKind::WrongFieldCount { found: 2, .. }),
        "{k}"
    );
    let (_, k) = obj("v 0 0 0 1 2\n");
    assert!(
        matches!(k, ParseErrorKind::WrongFieldCount { found: 5, .. }),
        "{k}"
    );
    let (_, k) = obj("v 0 x 0\n");
    assert!(matches!(k, ParseErrorKind::InvalidNumber { .. }), "{k}");
    let (_, k) = obj("v 0 0 0\nv 0 inf 0\n");
    assert!(
        matches!(k, ParseErrorKind::NonFinite { vertex: 1, .. }),
        "{k}"
    );
    // Unknown statement: garbage is not read as an empty mesh.
    let (pos, k) = obj("v 0 0 0\nhello world\n");
    assert_eq!(pos, Position::Line(2));
    assert_eq!(k, ParseErrorKind::UnknownStatement("\"hello\"".into()));
}
