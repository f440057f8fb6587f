//! Health checks of coupled runs, end to end through the binary.
//!
//! The case: a stiff capsule (µ0 = 5000 in solver units, 300 vertices) in shear on a 16³
//! grid, explicit IB at Δt = 0.03, which blows up within a few steps (the membrane's
//! explicit stability limit is below Δt; Δt = 0.015 runs 80 steps with a volume drift below
//! 1e-3). With `on_failure = "stop"` the run must stop with the diagnosis, exit status 3,
//! a dump and its last good checkpoint intact and resumable; with `"halve-dt"` it must
//! complete after rolling back, on a smaller step. A volume bound below the drift of a
//! stable run must stop it naming the cell; a DLM solid step allowed one Newton iteration
//! must stop it naming the vertex.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use cellflow_io::checkpoint::Checkpoint;

const STIFF: &str = r#"
[case]
name = "stiff-capsule"
units = "dimensionless"
[domain]
cells = [16, 16, 16]
length = [8.0, 8.0, 8.0]
origin = [-4.0, -4.0, -4.0]
topology = ["periodic", "bounded", "periodic"]
[fluid]
reynolds = 1.0
[walls]
y_low = [-4.0, 0.0, 0.0]
y_high = [4.0, 0.0, 0.0]
[initial]
velocity = "steady"
[time]
dt = 0.03
steps = 40
[coupling]
scheme = "ib"
[[cells]]
shape = "sphere"
diameter = 2.0
vertices = 300
center = [0.0, 0.0, 0.0]
[cells.membrane]
shear_modulus = 5000.0
bending_modulus = 0.04
local_area_modulus = 0.0
global_area_modulus = 20.0
volume_modulus = 200.0
[output]
fields_every = 0
diagnostics_every = 1
checkpoint_every = 4
[health]
max_volume_drift = 0.1
"#;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellflow-health-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn cellflow(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cellflow"))
        .env("RAYON_NUM_THREADS", "2")
        .args(args)
        .output()
        .unwrap()
}

fn run(case: &Path, out: &Path, sets: &[&str]) -> Output {
    let mut a = vec![
        "run".to_string(),
        case.display().to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    for s in sets {
        a.push("--set".into());
        a.push(s.to_string());
    }
    cellflow(&a.iter().map(String::as_str).collect::<Vec<_>>())
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Rows of `health.csv` as field lists (header dropped).
fn health_rows(dir: &Path) -> Vec<Vec<String>> {
    let t = std::fs::read_to_string(dir.join("health.csv")).unwrap();
    assert!(t.starts_with("step,time,event,level,dt,issue,cell"), "{t}");
    t.lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// The `dt` column of the last row of `diagnostics.csv`, and its step.
fn last_dt(dir: &Path) -> (u64, f64) {
    let t = std::fs::read_to_string(dir.join("diagnostics.csv")).unwrap();
    let f: Vec<&str> = t.lines().last().unwrap().split(',').collect();
    (f[0].parse().unwrap(), f[3].parse().unwrap())
}

fn ckpt(dir: &Path, step: u64) -> PathBuf {
    dir.join("checkpoints").join(format!("step_{step:09}.ckpt"))
}

#[test]
fn unstable_step_stops_with_diagnosis_dump_and_resumable_checkpoint() {
    let d = tmp("stop");
    let case = d.join("stiff.toml");
    std::fs::write(&case, STIFF).unwrap();
    let out = d.join("run");
    let o = run(&case, &out, &[]);
    let msg = text(&o);
    assert_eq!(o.status.code(), Some(3), "{msg}");
    // The explosion shows first as CFL > 2 at step 6 (CFL 0.22-0.23 for steps 1-3, then
    // 0.40, 0.99, 2.86 with the default kernel, peskin4); the message names step, quantity,
    // limit and the history.
    assert!(msg.contains("health check failed at step 6"), "{msg}");
    assert!(msg.contains("cfl: CFL max|u| dt / h_min = 2.86"), "{msg}");
    assert!(msg.contains("(limit 2.0000e0)"), "{msg}");
    assert!(
        msg.contains("after the previous steps, oldest first: [2.2500e-1"),
        "{msg}"
    );
    assert!(msg.contains("largest velocity"), "{msg}");
    // The dump.
    let dump = out.join("failure").join("step_00000006");
    assert!(msg.contains(&dump.display().to_string()), "{msg}");
    for f in ["diagnosis.txt", "cell0.vtp", "fluid_box.vtr"] {
        let p = dump.join(f);
        assert!(
            std::fs::metadata(&p).map(|m| m.len() > 0).unwrap_or(false),
            "{} missing",
            p.display()
        );
    }
    let vtp = String::from_utf8_lossy(&std::fs::read(dump.join("cell0.vtp")).unwrap()).into_owned();
    for name in ["area_ratio", "orientation", "flagged", "elastic_force"] {
        assert!(
            vtp.contains(&format!("Name=\"{name}\"")),
            "{name} not in the dump"
        );
    }
    // The last good checkpoint (step 4) is named, intact, and nothing of the bad state
    // was checkpointed.
    let good = ckpt(&out, 4);
    assert!(msg.contains(&good.display().to_string()), "{msg}");
    assert!(msg.contains("cellflow resume"), "{msg}");
    let names: Vec<String> = std::fs::read_dir(out.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["step_000000004.ckpt"]);
    let c = Checkpoint::read(&good).unwrap();
    assert_eq!(c.header.step, 4);
    let rows = health_rows(&out);
    assert_eq!(rows.len(), 1, "{rows:?}");
    assert_eq!(rows[0][0], "6");
    assert_eq!(rows[0][2], "failure");
    assert_eq!(rows[0][5], "cfl");
    // The same run with halve-dt reaches the same step-4 state (no rollback before step 6).
    let again = d.join("again");
    let o2 = run(
        &case,
        &again,
        &[
            "health.on_failure=\"halve-dt\"",
            "output.checkpoint_keep=20",
        ],
    );
    assert!(o2.status.success(), "{}", text(&o2));
    let c2 = Checkpoint::read(&ckpt(&again, 4)).unwrap();
    for (name, v) in c
        .arrays()
        .filter(|(n, _)| n.starts_with("cells.") || n.starts_with("fluid."))
    {
        let w = c2.get(name).unwrap();
        assert!(
            v.iter().zip(w).all(|(a, b)| a.to_bits() == b.to_bits()),
            "{name} differs"
        );
    }
    // Resumable: continue from it with rollback on; the run directory is cut at step 4.
    let o3 = cellflow(&[
        "resume",
        &out.display().to_string(),
        "--set",
        "health.on_failure=\"halve-dt\"",
    ]);
    assert!(o3.status.success(), "{}", text(&o3));
    assert!(text(&o3).contains("continuing from"), "{}", text(&o3));
    assert_eq!(last_dt(&out).0, 40);
    let rows = health_rows(&out);
    assert!(rows.iter().all(|r| r[2] != "failure"), "{rows:?}");
    assert!(
        rows.iter().any(|r| r[2] == "rollback" && r[0] == "6"),
        "{rows:?}"
    );
    // The dump of the failure is kept.
    assert!(dump.join("cell0.vtp").is_file());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn halve_dt_rolls_back_and_completes_on_a_smaller_step() {
    let d = tmp("halve");
    let case = d.join("stiff.toml");
    std::fs::write(&case, STIFF).unwrap();
    let out = d.join("run");
    let o = run(&case, &out, &["health.on_failure=\"halve-dt\""]);
    let msg = text(&o);
    assert!(o.status.success(), "{msg}");
    assert!(msg.contains("rollback: step 6"), "{msg}");
    let rows = health_rows(&out);
    let rollbacks: Vec<&Vec<String>> = rows.iter().filter(|r| r[2] == "rollback").collect();
    assert!(!rollbacks.is_empty(), "{rows:?}");
    assert_eq!(rollbacks[0][0], "6");
    assert_eq!(rollbacks[0][3], "1");
    assert!(rows.iter().all(|r| r[2] != "failure"), "{rows:?}");
    // Default restore_after = 50 > 40 steps: the run ends on the halved step, at the
    // case's end time and step count.
    let (step, dt) = last_dt(&out);
    assert_eq!(step, 40);
    assert!(dt < 0.03 * 0.75, "final dt {dt}");
    let t = std::fs::read_to_string(out.join("diagnostics.csv")).unwrap();
    let time: f64 = t
        .lines()
        .last()
        .unwrap()
        .split(',')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    assert!((time - 1.2).abs() < 1e-12, "end time {time}");
    // The final checkpoint carries the level, so a run stopped at step 20 and continued
    // keeps the halved step and ends bit-identical to the uninterrupted one.
    let c = Checkpoint::read(&ckpt(&out, 40)).unwrap();
    assert!(c.get("health.level").unwrap()[0] >= 1.0);
    let half = d.join("half");
    let o = run(
        &case,
        &half,
        &["health.on_failure=\"halve-dt\"", "time.steps=20"],
    );
    assert!(o.status.success(), "{}", text(&o));
    let o = cellflow(&[
        "run",
        &case.display().to_string(),
        "--restart",
        &half.display().to_string(),
        "--set",
        "health.on_failure=\"halve-dt\"",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let c2 = Checkpoint::read(&ckpt(&half, 40)).unwrap();
    for (name, v) in c.arrays().filter(|(n, _)| *n != "run.wall_s") {
        let w = c2.get(name).unwrap_or_else(|| panic!("{name} missing"));
        assert_eq!(v.len(), w.len(), "{name}");
        assert!(
            v.iter().zip(w).all(|(a, b)| a.to_bits() == b.to_bits()),
            "{name} differs after the restart"
        );
    }
    assert_eq!(
        std::fs::read_to_string(out.join("health.csv")).unwrap(),
        std::fs::read_to_string(half.join("health.csv")).unwrap()
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn volume_drift_bound_names_the_cell() {
    let d = tmp("volume");
    let case = d.join("stiff.toml");
    std::fs::write(&case, STIFF).unwrap();
    let out = d.join("run");
    // Stable step (Δt = 0.0075: volume drift 5.5e-5 after 8 steps, 1.4e-4 after 18), bound
    // 1e-4.
    let o = run(
        &case,
        &out,
        &["time.dt=0.0075", "health.max_volume_drift=1e-4"],
    );
    let msg = text(&o);
    assert_eq!(o.status.code(), Some(3), "{msg}");
    assert!(
        msg.contains("volume-drift, cell 0: volume drift V/V0 - 1 ="),
        "{msg}"
    );
    assert!(msg.contains("(limit 1.0000e-4)"), "{msg}");
    let rows = health_rows(&out);
    let last = rows.last().unwrap();
    assert_eq!(last[2], "failure");
    assert_eq!(last[5], "volume-drift");
    assert_eq!(last[6], "0");
    let step: u64 = last[0].parse().unwrap();
    assert!((9..=18).contains(&step), "failed at step {step}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_health_keys_are_refused_by_name() {
    let d = tmp("keys");
    let case = d.join("stiff.toml");
    std::fs::write(&case, STIFF).unwrap();
    for (set, want) in [
        ("health.max_volume_drift=-1", "health.max_volume_drift"),
        (
            "health.min_triangle_area_ratio=1.5",
            "health.min_triangle_area_ratio",
        ),
        ("health.on_failure=\"retry\"", "halve-dt"),
        ("health.max_retry=3", "max_retry"),
        ("health.min_dt=1.0", "health.min_dt"),
    ] {
        let o = cellflow(&["check", &case.display().to_string(), "--set", set]);
        assert!(!o.status.success(), "{set} accepted");
        assert!(text(&o).contains(want), "{set}: {}", text(&o));
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn newton_non_convergence_stops_naming_the_vertex() {
    let d = tmp("newton");
    let case = d.join("stiff.toml");
    std::fs::write(&case, STIFF).unwrap();
    let out = d.join("run");
    // DLM with one Newton iteration allowed: the first solid step cannot reach 1e-7 h.
    let o = run(
        &case,
        &out,
        &[
            "coupling.scheme=\"dlm\"",
            "coupling.max_newton=1",
            "cells.0.membrane.shear_modulus=2.0",
        ],
    );
    let msg = text(&o);
    assert_eq!(o.status.code(), Some(3), "{msg}");
    assert!(msg.contains("health check failed at step 1"), "{msg}");
    assert!(msg.contains("newton: cell 0: solid step"), "{msg}");
    assert!(msg.contains("largest residual at vertex"), "{msg}");
    assert!(msg.contains("no checkpoint was written"), "{msg}");
    let rows = health_rows(&out);
    assert_eq!(rows.len(), 1, "{rows:?}");
    assert_eq!(
        &rows[0][2..7],
        ["failure", "0", "3.000000e-2", "newton", "0"]
    );
    assert!(!rows[0][7].is_empty(), "vertex: {rows:?}");
    assert!(out.join("failure/step_00000001/cell0.vtp").is_file());
    let _ = std::fs::remove_dir_all(&d);
}
