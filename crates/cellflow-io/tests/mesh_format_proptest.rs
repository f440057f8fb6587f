//! Property tests: the three mesh readers never panic, whatever the bytes, and whatever
//! they accept is a well-formed `RawMesh` (finite coordinates, indices in range). Inputs
//! are random bytes, random text built from format tokens, and random mutations
//! (overwrite, insert, delete, truncate, splice) of valid files in every encoding.

use cellflow_io::mesh_format::{
    read_obj, read_off, read_ply, write_obj, write_off, write_ply, PlyEncoding, RawMesh,
};
use proptest::prelude::*;

fn check_all_readers(bytes: &[u8]) {
    for m in [read_off(bytes), read_ply(bytes), read_obj(bytes)]
        .into_iter()
        .flatten()
    {
        assert_well_formed(&m);
    }
}

fn assert_well_formed(m: &RawMesh) {
    for v in &m.vertices {
        assert!(v.iter().all(|c| c.is_finite()), "{v:?}");
    }
    for t in &m.triangles {
        assert!(t.iter().all(|&i| (i as usize) < m.vertices.len()), "{t:?}");
    }
}

fn mesh_strategy() -> impl Strategy<Value = RawMesh> {
    (1usize..8).prop_flat_map(|nv| {
        (
            prop::collection::vec(
                prop::array::uniform3(any::<f64>().prop_filter("finite", |x| x.is_finite())),
                nv,
            ),
            prop::collection::vec(prop::array::uniform3(0..nv as u32), 0..8),
        )
            .prop_map(|(vertices, triangles)| RawMesh {
                vertices,
                triangles,
            })
    })
}

/// Serialise in one of five encodings.
fn encode(m: &RawMesh, which: u8) -> Vec<u8> {
    let mut b = Vec::new();
    match which % 5 {
        0 => write_off(&mut b, m).unwrap(),
        1 => write_obj(&mut b, m).unwrap(),
        2 => write_ply(&mut b, m, PlyEncoding::Ascii).unwrap(),
        3 => write_ply(&mut b, m, PlyEncoding::BinaryLittleEndian).unwrap(),
        _ => write_ply(&mut b, m, PlyEncoding::BinaryBigEndian).unwrap(),
    }
    b
}

#[derive(Debug, Clone)]
enum Mutation {
    Overwrite(usize, u8),
    Insert(usize, Vec<u8>),
    Delete(usize, usize),
    Truncate(usize),
    Duplicate(usize, usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let token = prop::sample::select(vec![
        &b"nan"[..],
        b"inf",
        b"-1",
        b"4294967295",
        b"99999999999999999999",
        b"1e999",
        b"\n",
        b" ",
        b"/",
        b"//",
        b"#",
        b"\r",
        b"\0",
        b"\xff\xfe",
        b"3",
        b"4",
        b"0",
        b"-0",
        b"end_header\n",
        b"element vertex 4000000000\n",
        b"property list uint uint vertex_indices\n",
        b"f ",
        b"v ",
        b"OFF\n",
    ]);
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Overwrite(i, b)),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..8))
            .prop_map(|(i, v)| Mutation::Insert(i, v)),
        (any::<usize>(), token).prop_map(|(i, t)| Mutation::Insert(i, t.to_vec())),
        (any::<usize>(), 1usize..16).prop_map(|(i, n)| Mutation::Delete(i, n)),
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), 1usize..32).prop_map(|(i, n)| Mutation::Duplicate(i, n)),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    let len = bytes.len();
    if len == 0 {
        return;
    }
    match m {
        Mutation::Overwrite(i, b) => bytes[i % len] = *b,
        Mutation::Insert(i, v) => {
            let at = i % (len + 1);
            bytes.splice(at..at, v.iter().copied());
        }
        Mutation::Delete(i, n) => {
            let at = i % len;
            let end = (at + n).min(len);
            bytes.drain(at..end);
        }
        Mutation::Truncate(i) => bytes.truncate(i % len),
        Mutation::Duplicate(i, n) => {
            let at = i % len;
            let end = (at + n).min(len);
            let chunk = bytes[at..end].to_vec();
            bytes.splice(at..at, chunk);
        }
    }
}

proptest! {
    // 512 cases by default; `PROPTEST_CASES=100000` for a longer fuzzing run.
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(512),
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..2048)) {
        check_all_readers(&bytes);
    }

    #[test]
    fn random_bytes_after_a_valid_prefix_never_panic(
        prefix in prop::sample::select(vec![
            &b"OFF\n"[..], b"OFF\n3 1 0\n", b"ply\n", b"ply\nformat ascii 1.0\n",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n",
            b"ply\nformat binary_big_endian 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nelement face 2\nproperty list uint uint vertex_indices\nend_header\n",
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", b"f ",
        ]),
        tail in prop::collection::vec(any::<u8>(), 0..512),
    ) {
        let mut bytes = prefix.to_vec();
        bytes.extend(tail);
        check_all_readers(&bytes);
    }

    #[test]
    fn random_token_text_never_panics(
        words in prop::collection::vec(prop::sample::select(vec![
            "OFF", "ply", "format", "ascii", "binary_little_endian", "1.0", "element", "vertex",
            "face", "property", "list", "uchar", "int", "float", "double", "x", "y", "z",
            "vertex_indices", "end_header", "v", "f", "vt", "#", "\n", "\n", "\n", " ", "0",
            "1", "2", "3", "-1", "-2", "4", "0.5", "nan", "1e308", "1/2/3", "1//2", "-1/1",
            "4294967295", "18446744073709551616", "comment",
        ]), 0..200),
    ) {
        let text: String = words.iter().flat_map(|w| [*w, " "]).collect();
        check_all_readers(text.as_bytes());
    }

    #[test]
    fn mutated_valid_files_never_panic(
        mesh in mesh_strategy(),
        which in any::<u8>(),
        mutations in prop::collection::vec(mutation(), 1..6),
    ) {
        let mut bytes = encode(&mesh, which);
        for m in &mutations {
            apply(&mut bytes, m);
        }
        check_all_readers(&bytes);
    }

    #[test]
    fn valid_files_round_trip(mesh in mesh_strategy(), which in any::<u8>()) {
        let bytes = encode(&mesh, which);
        let back = match which % 5 {
            0 => read_off(&bytes[..]),
            1 => read_obj(&bytes[..]),
            _ => read_ply(&bytes[..]),
        }
        .unwrap();
        prop_assert_eq!(back.triangles, mesh.triangles);
        for (a, b) in back.vertices.iter().zip(&mesh.vertices) {
            for k in 0..3 {
                prop_assert_eq!(a[k].to_bits(), b[k].to_bits());
            }
        }
    }
}
