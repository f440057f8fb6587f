//! The VTK writers' output parsed back by a small independent reader (XML structure plus
//! the raw appended block of every `DataArray`), compared bit for bit with the input.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use cellflow_io::vtk::{
    write_vtp, write_vtp_to, write_vtr, write_vtr_to, DataArray, PvdWriter, RectilinearGrid,
    TriangleMesh, VtkError,
};

fn tmp_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("vtk_roundtrip_{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn dir_names(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

// ------------------------------------------------------------ a tiny VTK XML reader

#[derive(Debug, Clone)]
struct Tag {
    name: String,
    attrs: HashMap<String, String>,
    /// Names of the enclosing elements, outermost first.
    parents: Vec<String>,
}

fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

/// Parse the XML part (everything before the raw data) into tags, checking that
/// elements nest and close properly; returns the tags and the raw appended bytes.
fn parse(file: &[u8]) -> (Vec<Tag>, Option<&[u8]>) {
    let marker = b"<AppendedData encoding=\"raw\">";
    let (xml_end, raw) = match file.windows(marker.len()).position(|w| w == marker) {
        Some(p) => {
            let underscore = p + file[p..].iter().position(|&b| b == b'_').unwrap();
            (p + marker.len(), Some(&file[underscore + 1..]))
        }
        None => (file.len(), None),
    };
    let xml = std::str::from_utf8(&file[..xml_end]).expect("XML header is UTF-8");
    assert!(xml.starts_with("<?xml version=\"1.0\"?>\n"));
    let mut tags = Vec::new();
    let mut stack: Vec<String> = Vec::new();
    let mut rest = &xml[xml.find("?>").unwrap() + 2..];
    while let Some(open) = rest.find('<') {
        assert!(
            rest[..open].trim().is_empty(),
            "text outside tags: {:?}",
            &rest[..open]
        );
        let close = rest[open..].find('>').unwrap() + open;
        let body = &rest[open + 1..close];
        rest = &rest[close + 1..];
        if let Some(name) = body.strip_prefix('/') {
            assert_eq!(stack.pop().as_deref(), Some(name), "mismatched </{name}>");
            continue;
        }
        let self_closing = body.ends_with('/');
        let body = body.trim_end_matches('/');
        let mut parts = body.splitn(2, ' ');
        let name = parts.next().unwrap().to_string();
        let mut attrs = HashMap::new();
        let mut a = parts.next().unwrap_or("").trim();
        while !a.is_empty() {
            let eq = a.find("=\"").unwrap();
            let key = a[..eq].trim().to_string();
            let end = a[eq + 2..].find('"').unwrap() + eq + 2;
            let value = unescape(&a[eq + 2..end]);
            assert!(
                attrs.insert(key.clone(), value).is_none(),
                "duplicate {key}"
            );
            a = a[end + 1..].trim();
        }
        tags.push(Tag {
            name: name.clone(),
            attrs,
            parents: stack.clone(),
        });
        if !self_closing {
            stack.push(name);
        }
    }
    match raw {
        Some(_) => {
            assert_eq!(stack, ["VTKFile", "AppendedData"]);
            assert!(file.ends_with(b"\n  </AppendedData>\n</VTKFile>\n"));
        }
        None => assert!(stack.is_empty(), "unclosed {stack:?}"),
    }
    (tags, raw)
}

/// The raw bytes of a `DataArray`, checking its UInt64 length header.
fn block<'a>(raw: &'a [u8], tag: &Tag) -> &'a [u8] {
    assert_eq!(tag.attrs["format"], "appended");
    let off: usize = tag.attrs["offset"].parse().unwrap();
    let len = u64::from_le_bytes(raw[off..off + 8].try_into().unwrap()) as usize;
    &raw[off + 8..off + 8 + len]
}

fn f64s(b: &[u8]) -> Vec<f64> {
    assert_eq!(b.len() % 8, 0);
    b.chunks(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn i64s(b: &[u8]) -> Vec<i64> {
    b.chunks(8)
        .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn arrays_in<'t>(tags: &'t [Tag], section: &str) -> Vec<&'t Tag> {
    tags.iter()
        .filter(|t| t.name == "DataArray" && t.parents.last().map(String::as_str) == Some(section))
        .collect()
}

/// Raw data must be exactly the blocks, in order, with nothing in between.
fn assert_blocks_tile(raw: &[u8], tags: &[Tag]) {
    let mut offs: Vec<(usize, usize)> = tags
        .iter()
        .filter(|t| t.name == "DataArray")
        .map(|t| {
            let off: usize = t.attrs["offset"].parse().unwrap();
            (off, 8 + block(raw, t).len())
        })
        .collect();
    offs.sort();
    let mut pos = 0;
    for (off, len) in offs {
        assert_eq!(off, pos);
        pos += len;
    }
    assert_eq!(&raw[pos..], b"\n  </AppendedData>\n</VTKFile>\n");
}

// ------------------------------------------------------------ .vtr

#[test]
fn vtr_round_trip_is_exact() {
    let x = [0.0, 0.1, 0.25, 0.3, 1.0 / 3.0];
    let y = [-1.0, 0.0, 1e-300, 2.0];
    let z = [5.0, 6.0, 7.5];
    let (nx, ny, nz) = (4, 3, 2);
    let n = nx * ny * nz;
    // Value encodes (i, j, k) so the cell ordering is checked, not just the bytes.
    let mut pressure = vec![0.0; n];
    let mut velocity = vec![0.0; 3 * n];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let c = i + nx * (j + ny * k);
                pressure[c] = (100 * i + 10 * j + k) as f64 + 0.1;
                velocity[3 * c] = i as f64;
                velocity[3 * c + 1] = -(j as f64);
                velocity[3 * c + 2] = f64::from_bits(0x7ff8_0000_0000_0001 + c as u64);
            }
        }
    }
    let grid = RectilinearGrid {
        x: &x,
        y: &y,
        z: &z,
    };
    let dir = tmp_dir("vtr");
    let path = dir.join("fluid_000000.vtr");
    write_vtr(
        &path,
        &grid,
        &[
            DataArray::scalars("pressure", &pressure),
            DataArray::vectors("velocity", &velocity),
        ],
    )
    .unwrap();
    assert_eq!(
        dir_names(&dir),
        ["fluid_000000.vtr"],
        "no temporary file is left"
    );
    let file = std::fs::read(&path).unwrap();
    let (tags, raw) = parse(&file);
    let raw = raw.unwrap();
    let root = &tags[0];
    assert_eq!(root.name, "VTKFile");
    assert_eq!(root.attrs["type"], "RectilinearGrid");
    assert_eq!(root.attrs["header_type"], "UInt64");
    assert_eq!(root.attrs["byte_order"], "LittleEndian");
    let rg = tags.iter().find(|t| t.name == "RectilinearGrid").unwrap();
    assert_eq!(rg.attrs["WholeExtent"], "0 4 0 3 0 2");
    let piece = tags.iter().find(|t| t.name == "Piece").unwrap();
    assert_eq!(piece.attrs["Extent"], "0 4 0 3 0 2");

    let coords = arrays_in(&tags, "Coordinates");
    assert_eq!(coords.len(), 3);
    for (tag, (name, want)) in coords
        .iter()
        .zip([("x", &x[..]), ("y", &y[..]), ("z", &z[..])])
    {
        assert_eq!(tag.attrs["Name"], name);
        assert_eq!(tag.attrs["type"], "Float64");
        assert_eq!(bits(&f64s(block(raw, tag))), bits(want));
    }
    let cells = arrays_in(&tags, "CellData");
    assert_eq!(cells.len(), 2);
    assert_eq!(cells[0].attrs["Name"], "pressure");
    assert_eq!(cells[0].attrs["NumberOfComponents"], "1");
    assert_eq!(bits(&f64s(block(raw, cells[0]))), bits(&pressure));
    assert_eq!(cells[1].attrs["Name"], "velocity");
    assert_eq!(cells[1].attrs["NumberOfComponents"], "3");
    assert_eq!(
        bits(&f64s(block(raw, cells[1]))),
        bits(&velocity),
        "NaN payloads survive"
    );
    assert!(arrays_in(&tags, "PointData").is_empty());
    assert_blocks_tile(raw, &tags);

    // Writing to memory gives the same bytes.
    let mut mem = Vec::new();
    write_vtr_to(
        &mut mem,
        &grid,
        &[
            DataArray::scalars("pressure", &pressure),
            DataArray::vectors("velocity", &velocity),
        ],
    )
    .unwrap();
    assert_eq!(mem, file);
}

#[test]
fn vtr_array_names_are_escaped() {
    let v = [1.0];
    let mut mem = Vec::new();
    let name = "a<b & \"c\" 'd'>";
    write_vtr_to(
        &mut mem,
        &RectilinearGrid {
            x: &[0.0, 1.0],
            y: &[0.0, 1.0],
            z: &[0.0, 1.0],
        },
        &[
            DataArray::scalars(name, &v),
            DataArray::vectors3("u", &[[1.0, 2.0, 3.0]]),
        ],
    )
    .unwrap();
    let (tags, raw) = parse(&mem);
    let cells = arrays_in(&tags, "CellData");
    assert_eq!(cells[0].attrs["Name"], name);
    assert_eq!(f64s(block(raw.unwrap(), cells[1])), [1.0, 2.0, 3.0]);
}

#[test]
fn vtr_invalid_input_writes_nothing() {
    let dir = tmp_dir("vtr_invalid");
    let path = dir.join("bad.vtr");
    let g = [0.0, 1.0, 2.0];
    let one = [0.0, 1.0];
    let ok = RectilinearGrid {
        x: &g,
        y: &one,
        z: &one,
    };
    let v2 = [0.0; 2];
    let v3 = [0.0; 3];
    let cases: Vec<(RectilinearGrid, Vec<DataArray>, &str)> = vec![
        (
            ok,
            vec![DataArray::scalars("p", &v3)],
            "has 3 values, expected 2",
        ),
        (
            ok,
            vec![DataArray::vectors("u", &v2)],
            "has 2 values, expected 6",
        ),
        (
            ok,
            vec![DataArray {
                name: "p",
                components: 0,
                values: &[],
            }],
            "0 components",
        ),
        (
            ok,
            vec![DataArray::scalars("p", &v2), DataArray::scalars("p", &v2)],
            "two cell data arrays are named \"p\"",
        ),
        (ok, vec![DataArray::scalars("", &v2)], "empty name"),
        (
            ok,
            vec![DataArray::scalars("a\nb", &v2)],
            "control character",
        ),
        (
            RectilinearGrid {
                x: &[0.0],
                y: &one,
                z: &one,
            },
            vec![],
            "x has 1 node coordinates",
        ),
        (
            RectilinearGrid {
                x: &g,
                y: &[1.0, 1.0],
                z: &one,
            },
            vec![],
            "y coordinates must increase strictly",
        ),
        (
            RectilinearGrid {
                x: &g,
                y: &one,
                z: &[0.0, f64::NAN],
            },
            vec![],
            "z[1] = NaN is not finite",
        ),
    ];
    for (grid, arrays, needle) in cases {
        let e = write_vtr(&path, &grid, &arrays).unwrap_err();
        assert!(matches!(e, VtkError::Invalid { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains(needle), "{msg}");
        assert!(msg.starts_with(&path.display().to_string()), "{msg}");
        assert!(dir_names(&dir).is_empty(), "nothing written for {needle}");
    }
}

#[test]
fn vtr_overwrite_is_atomic_and_complete() {
    let dir = tmp_dir("vtr_overwrite");
    let path = dir.join("f.vtr");
    let one = [0.0, 1.0];
    let g = RectilinearGrid {
        x: &one,
        y: &one,
        z: &one,
    };
    write_vtr(&path, &g, &[DataArray::scalars("p", &[1.0])]).unwrap();
    write_vtr(&path, &g, &[DataArray::scalars("p", &[2.0])]).unwrap();
    // An invalid second write leaves the previous file in place.
    assert!(write_vtr(&path, &g, &[DataArray::scalars("p", &[1.0, 2.0])]).is_err());
    let file = std::fs::read(&path).unwrap();
    let (tags, raw) = parse(&file);
    assert_eq!(
        f64s(block(raw.unwrap(), arrays_in(&tags, "CellData")[0])),
        [2.0]
    );
    assert_eq!(dir_names(&dir), ["f.vtr"]);
    // A missing directory is an I/O error naming the file.
    let e = write_vtr(&dir.join("no/such/dir/f.vtr"), &g, &[]).unwrap_err();
    assert!(matches!(e, VtkError::Io { .. }));
    assert!(e.to_string().contains("no/such/dir/f.vtr"), "{e}");
}

// ------------------------------------------------------------ .vtp

#[test]
fn vtp_round_trip_is_exact() {
    let points = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.1],
        [0.0, 0.0, 1.0 / 3.0],
    ];
    let triangles = [[0u32, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]];
    let force = [
        [0.1, 0.2, 0.3],
        [-1.0, 0.0, 1.0],
        [5e-324, -0.0, 1e300],
        [7.0, 8.0, 9.0],
    ];
    let curvature = [1.0, 2.0, 3.0, f64::INFINITY];
    let area = [0.5, 0.25, 0.125, 1.0];
    let dir = tmp_dir("vtp");
    let path = dir.join("cell_0_000001.vtp");
    let mesh = TriangleMesh {
        points: &points,
        triangles: &triangles,
    };
    let point_data = [
        DataArray::vectors3("force", &force),
        DataArray::scalars("curvature", &curvature),
    ];
    let cell_data = [DataArray::scalars("area", &area)];
    write_vtp(&path, &mesh, &point_data, &cell_data).unwrap();
    assert_eq!(dir_names(&dir), ["cell_0_000001.vtp"]);
    let file = std::fs::read(&path).unwrap();
    let (tags, raw) = parse(&file);
    let raw = raw.unwrap();
    assert_eq!(tags[0].attrs["type"], "PolyData");
    let piece = tags.iter().find(|t| t.name == "Piece").unwrap();
    assert_eq!(piece.attrs["NumberOfPoints"], "4");
    assert_eq!(piece.attrs["NumberOfPolys"], "4");
    for k in ["NumberOfVerts", "NumberOfLines", "NumberOfStrips"] {
        assert_eq!(piece.attrs[k], "0");
    }
    let pts = arrays_in(&tags, "Points");
    assert_eq!(pts[0].attrs["NumberOfComponents"], "3");
    assert_eq!(bits(&f64s(block(raw, pts[0]))), bits(points.as_flattened()));
    let polys = arrays_in(&tags, "Polys");
    assert_eq!(polys[0].attrs["Name"], "connectivity");
    assert_eq!(polys[0].attrs["type"], "Int64");
    assert_eq!(
        i64s(block(raw, polys[0])),
        [0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2]
    );
    assert_eq!(polys[1].attrs["Name"], "offsets");
    assert_eq!(i64s(block(raw, polys[1])), [3, 6, 9, 12]);
    let pd = arrays_in(&tags, "PointData");
    assert_eq!(pd[0].attrs["Name"], "force");
    assert_eq!(pd[0].attrs["NumberOfComponents"], "3");
    assert_eq!(bits(&f64s(block(raw, pd[0]))), bits(force.as_flattened()));
    assert_eq!(pd[1].attrs["Name"], "curvature");
    assert_eq!(bits(&f64s(block(raw, pd[1]))), bits(&curvature));
    let cd = arrays_in(&tags, "CellData");
    assert_eq!(cd[0].attrs["Name"], "area");
    assert_eq!(f64s(block(raw, cd[0])), area);
    assert_blocks_tile(raw, &tags);
}

#[test]
fn vtp_empty_mesh_is_valid() {
    let mut mem = Vec::new();
    write_vtp_to(
        &mut mem,
        &TriangleMesh {
            points: &[],
            triangles: &[],
        },
        &[],
        &[],
    )
    .unwrap();
    let (tags, raw) = parse(&mem);
    assert_blocks_tile(raw.unwrap(), &tags);
}

#[test]
fn vtp_invalid_input() {
    let points = [[0.0; 3]; 3];
    let mut mem = Vec::new();
    let e = write_vtp_to(
        &mut mem,
        &TriangleMesh {
            points: &points,
            triangles: &[[0, 1, 3]],
        },
        &[],
        &[],
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("triangle 0 refers to point 3 but the mesh has 3 points"),
        "{e}"
    );
    let bad = [[0.0, f64::NAN, 0.0]];
    let e = write_vtp_to(
        &mut mem,
        &TriangleMesh {
            points: &bad,
            triangles: &[],
        },
        &[],
        &[],
    )
    .unwrap_err();
    assert!(e.to_string().contains("point 0"), "{e}");
    let mesh = TriangleMesh {
        points: &points,
        triangles: &[[0, 1, 2]],
    };
    let e = write_vtp_to(&mut mem, &mesh, &[DataArray::scalars("k", &[1.0])], &[]).unwrap_err();
    assert!(
        e.to_string()
            .contains("point data array \"k\" has 1 values, expected 3"),
        "{e}"
    );
    let e = write_vtp_to(&mut mem, &mesh, &[], &[DataArray::vectors("n", &[1.0])]).unwrap_err();
    assert!(
        e.to_string()
            .contains("cell data array \"n\" has 1 values, expected 3"),
        "{e}"
    );
    assert!(mem.is_empty());
}

// ------------------------------------------------------------ .pvd

fn pvd_entries(path: &Path) -> Vec<(f64, String, String)> {
    let file = std::fs::read(path).unwrap();
    let (tags, raw) = parse(&file);
    assert!(raw.is_none());
    assert_eq!(tags[0].attrs["type"], "Collection");
    assert_eq!(tags[1].name, "Collection");
    tags.iter()
        .filter(|t| t.name == "DataSet")
        .map(|t| {
            assert_eq!(t.parents, ["VTKFile", "Collection"]);
            (
                t.attrs["timestep"].parse().unwrap(),
                t.attrs["part"].clone(),
                t.attrs["file"].clone(),
            )
        })
        .collect()
}

#[test]
fn pvd_is_valid_after_every_entry() {
    let dir = tmp_dir("pvd");
    let path = dir.join("fluid.pvd");
    let mut pvd = PvdWriter::create(&path).unwrap();
    assert!(
        pvd_entries(&path).is_empty(),
        "an empty series is valid at once"
    );
    let times = [0.0, 0.1, 0.1 + 0.2, 1e-17, 12345.678];
    for (k, &t) in times.iter().enumerate() {
        pvd.add(t, &format!("fluid_{k:06}.vtr")).unwrap();
        let e = pvd_entries(&path);
        assert_eq!(e.len(), k + 1);
        assert_eq!(
            e[k].0.to_bits(),
            t.to_bits(),
            "time written with round-trip precision"
        );
        assert_eq!(e[k].1, "0");
        assert_eq!(e[k].2, format!("fluid_{k:06}.vtr"));
        assert_eq!(dir_names(&dir), ["fluid.pvd"], "no temporary file is left");
    }
    pvd.add_part(0.5, 3, "cells/a&b.vtp").unwrap();
    let e = pvd_entries(&path);
    assert_eq!(
        e.last().unwrap(),
        &(0.5, "3".to_string(), "cells/a&b.vtp".to_string())
    );
    assert_eq!(pvd.entries().len(), 6);

    // Rejected entries leave the file and the writer unchanged.
    let before = std::fs::read(&path).unwrap();
    for (t, f, needle) in [
        (f64::NAN, "x.vtr", "not finite"),
        (1.0, "", "non-empty path relative"),
        (1.0, "/abs/x.vtr", "relative"),
        (1.0, "bad\u{1}.vtr", "control character"),
    ] {
        let err = pvd.add(t, f).unwrap_err();
        assert!(err.to_string().contains(needle), "{err}");
        assert!(
            err.to_string().starts_with(&path.display().to_string()),
            "{err}"
        );
    }
    assert_eq!(std::fs::read(&path).unwrap(), before);
    assert_eq!(pvd.entries().len(), 6);
}

/// Not run by default: time a 128³ grid write (`cargo test --release -- --ignored`).
#[test]
#[ignore]
fn vtr_128_cubed_timing() {
    let n = 128;
    let coords: Vec<f64> = (0..=n).map(|i| i as f64 / n as f64).collect();
    let cells = n * n * n;
    let p: Vec<f64> = (0..cells).map(|i| i as f64).collect();
    let u: Vec<f64> = (0..3 * cells).map(|i| i as f64 * 0.5).collect();
    let dir = tmp_dir("timing");
    let g = RectilinearGrid {
        x: &coords,
        y: &coords,
        z: &coords,
    };
    let t = std::time::Instant::now();
    write_vtr(
        &dir.join("big.vtr"),
        &g,
        &[
            DataArray::scalars("pressure", &p),
            DataArray::scalars("divergence", &p),
            DataArray::vectors("velocity", &u),
        ],
    )
    .unwrap();
    let dt = t.elapsed();
    let bytes = std::fs::metadata(dir.join("big.vtr")).unwrap().len();
    println!(
        "128^3 vtr: {bytes} bytes in {dt:?} ({:.0} MB/s)",
        bytes as f64 / dt.as_secs_f64() / 1e6
    );
}

/// Not run by default: writes sample files for a check with real VTK (Python `vtk`
/// package) into `$CELLFLOW_VTK_FIXTURES`. Values follow simple formulas that the
/// checking script recomputes.
#[test]
#[ignore]
fn write_fixtures_for_external_check() {
    let Some(dir) = std::env::var_os("CELLFLOW_VTK_FIXTURES") else {
        return;
    };
    let dir = PathBuf::from(dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (nx, ny, nz) = (5usize, 4usize, 3usize);
    let x: Vec<f64> = (0..=nx).map(|i| (i as f64 * 0.1).powi(2)).collect();
    let y: Vec<f64> = (0..=ny).map(|j| j as f64 / 3.0).collect();
    let z: Vec<f64> = (0..=nz).map(|k| -1.0 + k as f64 * 0.7).collect();
    let mut pvd = PvdWriter::create(dir.join("series.pvd")).unwrap();
    for step in 0..3usize {
        let mut p = Vec::new();
        let mut u = Vec::new();
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    p.push((i + 10 * j + 100 * k) as f64 + step as f64 / 7.0);
                    u.extend([
                        i as f64 + 0.1,
                        j as f64 - 0.2,
                        k as f64 * 1e-3 + step as f64,
                    ]);
                }
            }
        }
        let name = format!("fluid_{step:04}.vtr");
        write_vtr(
            &dir.join(&name),
            &RectilinearGrid {
                x: &x,
                y: &y,
                z: &z,
            },
            &[
                DataArray::scalars("pressure", &p),
                DataArray::vectors("velocity", &u),
            ],
        )
        .unwrap();
        pvd.add_part(0.1 * step as f64, 0, &name).unwrap();
        // Octahedron membrane.
        let s = 1.0 + step as f64 * 0.25;
        let points: Vec<[f64; 3]> = [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ]
        .iter()
        .map(|p| [p[0] * s, p[1] * s, p[2] * s])
        .collect();
        let tris: [[u32; 3]; 8] = [
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        let force: Vec<[f64; 3]> = points.iter().map(|p| [-p[0], -p[1], -p[2]]).collect();
        let curvature: Vec<f64> = (0..6).map(|i| i as f64 * 0.5 + step as f64).collect();
        let area: Vec<f64> = (0..8).map(|t| t as f64 + 0.125).collect();
        let name = format!("cell_{step:04}.vtp");
        write_vtp(
            &dir.join(&name),
            &TriangleMesh {
                points: &points,
                triangles: &tris,
            },
            &[
                DataArray::vectors3("force", &force),
                DataArray::scalars("curvature", &curvature),
            ],
            &[DataArray::scalars("area", &area)],
        )
        .unwrap();
        pvd.add_part(0.1 * step as f64, 1, &name).unwrap();
        if step == 0 {
            let raw = cellflow_io::mesh_format::RawMesh {
                vertices: points.clone(),
                triangles: tris.to_vec(),
            };
            for ext in ["off", "ply", "obj"] {
                cellflow_io::mesh_format::write_mesh(&dir.join(format!("octa.{ext}")), &raw)
                    .unwrap();
            }
            let mut ascii = Vec::new();
            cellflow_io::mesh_format::write_ply(
                &mut ascii,
                &raw,
                cellflow_io::mesh_format::PlyEncoding::Ascii,
            )
            .unwrap();
            std::fs::write(dir.join("octa_ascii.ply"), ascii).unwrap();
        }
    }
}
