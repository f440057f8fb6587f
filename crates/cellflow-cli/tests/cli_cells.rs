//! Runs with cells end to end: the shipped capsule case runs and writes cell outputs; bad
//! cell set-ups are refused naming the key (and the vertex), writing nothing.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cellflow"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellflow-cells-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn case_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../cases/capsule-shear.toml")
}

/// `cellflow run` of the shipped capsule case into `out` with `--set` overrides.
fn run_capsule(out: &std::path::Path, sets: &[&str]) -> std::process::Output {
    let mut cmd = bin();
    cmd.arg("run").arg(case_path()).arg("--out").arg(out);
    for s in sets {
        cmd.args(["--set", s]);
    }
    cmd.output().unwrap()
}

#[test]
fn capsule_case_runs_with_each_scheme_and_writes_cell_outputs() {
    for scheme in ["dlm", "ib"] {
        let d = tmp(scheme);
        let out = d.join("out");
        let scheme_set = format!("coupling.scheme=\"{scheme}\"");
        let o = run_capsule(
            &out,
            &["time.end=0.05", "cells.0.vertices=300", &scheme_set],
        );
        assert!(
            o.status.success(),
            "{scheme}: {}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        for f in [
            "cells.pvd",
            "cells.csv",
            "coupling.csv",
            "cells/cell0_00000000.vtp",
            "cells/cell0_00000005.vtp",
        ] {
            assert!(out.join(f).is_file(), "{scheme}: missing {f}");
        }
        let csv = std::fs::read_to_string(out.join("cells.csv")).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let last: Vec<&str> = csv.lines().last().unwrap().split(',').collect();
        let value = |name: &str| -> f64 { last[col(name)].parse().unwrap() };
        assert_eq!(header.len(), last.len());
        // The energy terms add up to the elastic energy.
        let terms: f64 = [
            "energy_springs",
            "energy_area",
            "energy_volume",
            "energy_bending",
        ]
        .iter()
        .map(|t| value(t))
        .sum();
        assert!(
            (terms - value("elastic_energy")).abs()
                <= 1e-8 * value("elastic_energy").abs().max(1e-30),
            "{scheme}: terms {terms} vs total {}",
            value("elastic_energy")
        );
        assert!(
            value("volume_change").abs() < 1e-3,
            "{scheme}: volume change"
        );
        // A sphere of diameter 2 sheared for t = 0.05: still nearly round.
        assert!((value("semi_a") - 1.0).abs() < 0.05, "{scheme}: semi-axis");
        assert!(value("taylor_d") < 0.05, "{scheme}: Taylor deformation");
        let _ = std::fs::remove_dir_all(&d);
    }
}

#[test]
fn bad_cell_setups_are_refused_by_key() {
    let cases = [
        (
            vec!["cells.0.center=[0.0, 3.8, 0.0]"],
            "cells[0].center",
            "kernel half-width",
        ),
        (
            vec![
                "coupling.scheme=\"dlm-paper\"",
                "coupling.density_ratio=1.0",
            ],
            "coupling.density_ratio",
            "singular",
        ),
        (vec!["coupling.schem=\"ib\""], "unknown field", "schem"),
        (
            vec!["cells.0.shape=\"ellipsoid\""],
            "cells[0].semi_axes",
            "required",
        ),
        (
            // An ellipsoid 7.9 long in a periodic box of 8 (h = 0.25): with the kernel's
            // 2 × 0.5 it would overlap its own image along x.
            vec![
                "cells.0.shape=\"ellipsoid\"",
                "cells.0.semi_axes=[3.95, 1.0, 1.0]",
            ],
            "cells[0].shape",
            "overlap its own periodic image",
        ),
        (
            vec!["cells.0.membrane.shear_modulus=-1.0"],
            "cells[0].membrane.shear_modulus",
            "positive",
        ),
    ];
    for (sets, key, what) in cases {
        let d = tmp("bad");
        let out = d.join("out");
        let o = run_capsule(&out, &sets);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{sets:?} was accepted");
        assert!(err.contains(key) && err.contains(what), "{sets:?}: {err}");
        assert!(!out.exists(), "{sets:?}: wrote {}", out.display());
        let _ = std::fs::remove_dir_all(&d);
    }
}

#[test]
fn case_file_reference_doc_matches_the_code() {
    let o = bin().arg("keys").output().unwrap();
    assert!(o.status.success());
    let doc = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/case-files.md"),
    )
    .unwrap();
    assert_eq!(
        String::from_utf8_lossy(&o.stdout),
        doc,
        "docs/case-files.md is stale: regenerate it with `cellflow keys > docs/case-files.md`"
    );
}

#[test]
fn level_set_bending_is_selectable_in_a_case_file() {
    let d = tmp("levelset");
    let out = d.join("out");
    let o = run_capsule(
        &out,
        &[
            "time.end=0.03",
            "cells.0.vertices=300",
            "coupling.scheme=\"ib\"",
            "cells.0.membrane.bending=\"level-set\"",
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("level-set bending"), "no warning: {err}");
    let csv = std::fs::read_to_string(out.join("cells.csv")).unwrap();
    assert!(csv.lines().count() >= 3, "{csv}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_propulsion_keys_and_values_are_refused_by_key() {
    let case = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../cases/swimming.toml");
    let cases = [
        (
            vec!["cells.0.propulsion.thrust=\"-1 pN\""],
            "cells[0].propulsion.thrust",
            "≥ 0",
        ),
        (
            vec!["cells.0.propulsion.thrust=\"1 um\""],
            "cells[0].propulsion.thrust",
            "pN",
        ),
        (
            vec!["cells.0.propulsion.thrus=\"1 pN\""],
            "unknown field",
            "thrus",
        ),
        (
            vec!["cells.0.propulsion.bundle_length=\"0 um\""],
            "cells[0].propulsion.bundle_length",
            "positive",
        ),
        (
            vec!["cells.0.propulsion.bundle_points=0"],
            "cells[0].propulsion.bundle_points",
            "1..=10000",
        ),
        (
            vec!["cells.0.propulsion.tilt=95"],
            "cells[0].propulsion.tilt",
            "(−90, 90)",
        ),
        (
            vec!["cells.0.propulsion.bundle_radius=\"0 um\""],
            "cells[0].propulsion.bundle_radius",
            "torque dipole",
        ),
        (
            // A wall at x = −5 µm: the bundle behind the body (x < −3.5 µm) reaches it (the
            // message says "outside the domain" or "closer than the kernel half-width",
            // depending on where the last bundle point falls).
            vec!["domain.topology=[\"bounded\", \"periodic\", \"periodic\"]"],
            "cells[0].propulsion.bundle_length",
            "shorten the bundle",
        ),
    ];
    for (sets, key, what) in cases {
        let d = tmp("badprop");
        let out = d.join("out");
        let mut cmd = bin();
        cmd.arg("run").arg(&case).arg("--out").arg(&out);
        for s in &sets {
            cmd.args(["--set", s]);
        }
        let o = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{sets:?} was accepted");
        assert!(err.contains(key) && err.contains(what), "{sets:?}: {err}");
        assert!(!out.exists(), "{sets:?}: wrote {}", out.display());
        let _ = std::fs::remove_dir_all(&d);
    }
}

#[test]
fn swimming_case_runs_and_swims_forward() {
    let case = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../cases/swimming.toml");
    let d = tmp("swim");
    let out = d.join("out");
    let o = bin()
        .arg("run")
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .args([
            "--set",
            "time.end=\"0.004 s\"",
            "--set",
            "output.diagnostics_every=50",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("cells.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "cx").unwrap();
    let x = |line: &str| -> f64 { line.split(',').nth(col).unwrap().parse().unwrap() };
    let first = x(csv.lines().nth(1).unwrap());
    let last = x(csv.lines().last().unwrap());
    // The body starts along x, front at +x: it moves towards +x (µm).
    assert!(last - first > 0.01, "{first} → {last}");
    let _ = std::fs::remove_dir_all(&d);
}
