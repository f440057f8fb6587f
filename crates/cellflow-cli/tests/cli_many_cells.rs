//! The shipped many-cells case end to end through the command line: `cellflow check` prints
//! the packing and the contact parameters, a tiny version runs a few steps and writes one
//! membrane file per packed cell, and a packing that cannot be done is refused naming the
//! fraction, writing nothing.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cellflow"))
}

fn case_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../cases/many-cells.toml")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellflow-many-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn check_prints_packing_and_contact() {
    let o = bin().arg("check").arg(case_path()).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        out.contains("# packing          8 cells, volume fraction"),
        "{out}"
    );
    assert!(
        out.contains("# contact          U = ε (1 − r/r_c)²: ε = 1.0000e0 pN*um"),
        "{out}"
    );
    assert!(out.contains("r_c = 0.6000 um"), "{out}");
}

#[test]
fn tiny_many_cells_case_runs_a_few_steps() {
    let d = tmp("run");
    let out = d.join("out");
    let o = bin()
        .arg("run")
        .arg(case_path())
        .arg("--out")
        .arg(&out)
        .args([
            "--set",
            "domain.cells=[24, 24, 24]",
            "--set",
            "time.end=\"4e-4 s\"",
            "--set",
            "packing.vertices=100",
            "--set",
            "packing.count=4",
            "--set",
            "contact.cutoff=\"1.2 um\"",
        ])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    for c in 0..4 {
        let f = out.join(format!("cells/cell{c}_00000004.vtp"));
        assert!(f.is_file(), "missing {}", f.display());
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn impossible_packing_is_refused_naming_the_fraction() {
    let d = tmp("refuse");
    let out = d.join("out");
    let text = std::fs::read_to_string(case_path())
        .unwrap()
        .replace("count = 8\n", "volume_fraction = 0.7\n");
    let case = d.join("many.toml");
    std::fs::write(&case, text).unwrap();
    let o = bin()
        .arg("run")
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .args([
            "--set",
            "packing.vertices=100",
            "--set",
            "packing.attempts=50",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("packing.volume_fraction") && err.contains("requested volume fraction 0.7"),
        "{err}"
    );
    assert!(!out.exists(), "wrote {}", out.display());
    let _ = std::fs::remove_dir_all(&d);
}
