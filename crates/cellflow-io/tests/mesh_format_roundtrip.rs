//! Round trips of the mesh writers and readers: every format must give back the same
//! bits, including awkward floats (subnormals, -0.0, extremes, values with no short
//! decimal form).

use std::path::PathBuf;

use cellflow_io::mesh_format::{
    read_mesh, read_obj, read_off, read_ply, write_mesh, write_obj, write_off, write_ply,
    InvalidMeshKind, MeshFormatError, PlyEncoding, RawMesh,
};

fn tmp_dir(name: &str) -> PathBuf {
    let d =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("mesh_format_roundtrip_{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A tetrahedron with hard-to-print coordinates.
fn awkward_mesh() -> RawMesh {
    RawMesh {
        vertices: vec![
            [0.1, -0.0, 1.0 / 3.0],
            [f64::MAX, f64::MIN_POSITIVE, 5e-324],
            [-1e300, 2.0f64.sqrt(), std::f64::consts::PI],
            [123_456_789.123_456_79, -7.0e-7, 0.0],
            [1e16, 1e15 + 0.5, f64::EPSILON],
        ],
        triangles: vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2], [4, 4, 0]],
    }
}

fn assert_same_bits(a: &RawMesh, b: &RawMesh) {
    assert_eq!(a.triangles, b.triangles);
    assert_eq!(a.vertices.len(), b.vertices.len());
    for (i, (u, v)) in a.vertices.iter().zip(&b.vertices).enumerate() {
        for k in 0..3 {
            assert_eq!(
                u[k].to_bits(),
                v[k].to_bits(),
                "vertex {i} component {k}: {:?} != {:?}",
                u[k],
                v[k]
            );
        }
    }
}

#[test]
fn off_round_trip_is_bit_exact() {
    let m = awkward_mesh();
    let mut buf = Vec::new();
    write_off(&mut buf, &m).unwrap();
    assert_same_bits(&m, &read_off(&buf[..]).unwrap());
}

#[test]
fn obj_round_trip_is_bit_exact() {
    let m = awkward_mesh();
    let mut buf = Vec::new();
    write_obj(&mut buf, &m).unwrap();
    assert_same_bits(&m, &read_obj(&buf[..]).unwrap());
}

#[test]
fn ply_round_trip_is_bit_exact_in_every_encoding() {
    let m = awkward_mesh();
    for enc in [
        PlyEncoding::Ascii,
        PlyEncoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian,
    ] {
        let mut buf = Vec::new();
        write_ply(&mut buf, &m, enc).unwrap();
        assert_same_bits(&m, &read_ply(&buf[..]).unwrap());
    }
}

#[test]
fn write_mesh_and_read_mesh_by_extension() {
    let dir = tmp_dir("by_extension");
    let m = awkward_mesh();
    for name in ["a.off", "b.ply", "c.obj", "D.OFF", "e.Ply"] {
        let p = dir.join(name);
        write_mesh(&p, &m).unwrap();
        assert_same_bits(&m, &read_mesh(&p).unwrap());
    }
    // write_mesh leaves no temporary files behind.
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["D.OFF", "a.off", "b.ply", "c.obj", "e.Ply"]);
    // .ply is written as binary little-endian.
    let head = std::fs::read(dir.join("b.ply")).unwrap();
    assert!(head.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
}

#[test]
fn empty_mesh_round_trips() {
    let m = RawMesh::default();
    let mut b = Vec::new();
    write_off(&mut b, &m).unwrap();
    assert_eq!(read_off(&b[..]).unwrap(), m);
    let mut b = Vec::new();
    write_obj(&mut b, &m).unwrap();
    assert_eq!(read_obj(&b[..]).unwrap(), m);
    let mut b = Vec::new();
    write_ply(&mut b, &m, PlyEncoding::BinaryLittleEndian).unwrap();
    assert_eq!(read_ply(&b[..]).unwrap(), m);
}

#[test]
fn writers_refuse_meshes_a_reader_would_reject() {
    let nan = RawMesh {
        vertices: vec![[0.0, f64::NAN, 0.0]],
        triangles: vec![],
    };
    let bad_index = RawMesh {
        vertices: vec![[0.0; 3]; 3],
        triangles: vec![[0, 1, 3]],
    };
    let mut buf = Vec::new();
    let e = write_off(&mut buf, &nan).unwrap_err();
    assert!(matches!(
        e,
        MeshFormatError::InvalidMesh {
            kind: InvalidMeshKind::NonFinite { vertex: 0, .. },
            ..
        }
    ));
    assert!(buf.is_empty(), "nothing is written for an invalid mesh");
    let e = write_ply(&mut buf, &bad_index, PlyEncoding::Ascii).unwrap_err();
    assert!(matches!(
        e,
        MeshFormatError::InvalidMesh {
            kind: InvalidMeshKind::IndexOutOfRange {
                triangle: 0,
                index: 3,
                vertex_count: 3
            },
            ..
        }
    ));
    let e = write_obj(&mut buf, &bad_index).unwrap_err();
    assert!(
        e.to_string().contains("triangle 0 refers to vertex 3"),
        "{e}"
    );

    // write_mesh: error carries the path and the target is not created.
    let dir = tmp_dir("refuse");
    let p = dir.join("bad.obj");
    let e = write_mesh(&p, &nan).unwrap_err();
    assert!(e.to_string().contains("bad.obj"), "{e}");
    assert!(!p.exists());
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
}

#[test]
fn unknown_extension_is_an_error() {
    let e = read_mesh(std::path::Path::new("mesh.stl")).unwrap_err();
    assert!(matches!(e, MeshFormatError::UnknownFormat { .. }));
    assert!(e.to_string().contains("mesh.stl"), "{e}");
    let e = write_mesh(std::path::Path::new("noext"), &RawMesh::default()).unwrap_err();
    assert!(matches!(e, MeshFormatError::UnknownFormat { .. }));
}

#[test]
fn missing_file_is_an_io_error_with_the_path() {
    let e = read_mesh(std::path::Path::new("/nonexistent/dir/x.off")).unwrap_err();
    assert!(matches!(e, MeshFormatError::Io { .. }));
    assert!(e.to_string().starts_with("/nonexistent/dir/x.off: "), "{e}");
}
