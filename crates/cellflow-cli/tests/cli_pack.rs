//! `cellflow pack`: packs the `[packing]` of a small case by compression, writes the cells
//! as `[[cells]]` entries that `cellflow check` accepts in place of the section, and refuses
//! to overwrite its output without `--force`.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cellflow"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellflow-pack-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn case_text() -> String {
    std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../cases/many-cells.toml"),
    )
    .unwrap()
}

#[test]
fn pack_writes_cells_that_a_case_can_use() {
    let d = tmp("write");
    // 12 RBCs of 100 vertices in the shipped (20 µm)³ channel, by compression.
    let text = case_text().replace(
        "count = 8\n",
        "count = 12\nmethod = \"compress\"\nvertices = 100\n",
    );
    let text = text.replace("vertices = 400\n", "");
    let case = d.join("case.toml");
    std::fs::write(&case, &text).unwrap();
    let out = d.join("cells.toml");
    let o = bin()
        .arg("pack")
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    eprintln!("{stdout}");
    assert!(
        stdout.contains("packed 12 cells (compress): volume fraction 0."),
        "{stdout}"
    );
    assert!(stdout.contains("gap") && stdout.contains(" s"), "{stdout}");
    let cells = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        cells.lines().filter(|l| *l == "[[cells]]").count(),
        12,
        "{cells}"
    );
    assert!(cells.contains("rotation = ["), "{cells}");
    // Refused without --force, accepted with it.
    let o = bin()
        .arg("pack")
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--force"), "{err}");
    let o = bin()
        .arg("pack")
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .arg("--force")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        cells,
        "same seed, other cells"
    );
    // The case with the written cells instead of [packing].
    let explicit = format!("{}{cells}", &text[..text.find("[packing]").unwrap()]);
    let case2 = d.join("explicit.toml");
    std::fs::write(&case2, explicit).unwrap();
    let o = bin().arg("check").arg(&case2).output().unwrap();
    let shown = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{shown}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(shown.contains("# cell 11 "), "{shown}");
    // A case without [packing] has nothing to pack.
    let o = bin()
        .arg("pack")
        .arg(&case2)
        .arg("--out")
        .arg(d.join("none.toml"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("[packing]"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}
