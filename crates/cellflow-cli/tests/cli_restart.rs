//! Checkpoint and restart end to end: a run of 2N steps and a run of N steps + restart + N
//! steps give bit-identical states (every checkpoint array compared by `f64::to_bits`) and
//! byte-identical diagnostics (wall-clock columns removed), for the fluid alone (3D ABC
//! flow, Adams–Bashforth 2) and for a capsule in shear (dlm and ib); a restart into a run
//! directory whose rows go past the checkpoint cuts them first; incompatible or damaged
//! checkpoints are refused with a message; SIGTERM stops a run with a checkpoint that
//! `cellflow resume` continues.
//!
//! The runs use two rayon threads: every parallel reduction in a step is deterministic
//! (fixed chunks added in order), so the comparison is bitwise with several threads too.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use cellflow_io::checkpoint::Checkpoint;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cellflow"));
    c.env("RAYON_NUM_THREADS", "2");
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellflow-restart-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&std::ffi::OsStr]) -> Output {
    let o = bin().args(args).output().unwrap();
    assert!(
        o.status.success(),
        "cellflow {args:?} failed:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn os(s: &str) -> &std::ffi::OsStr {
    std::ffi::OsStr::new(s)
}

/// `cellflow run CASE --out OUT --set …` (must succeed).
fn run_case(case: &Path, out: &Path, sets: &[&str]) -> Output {
    let mut a = vec![os("run"), case.as_os_str(), os("--out"), out.as_os_str()];
    for s in sets {
        a.push(os("--set"));
        a.push(os(s));
    }
    run(&a)
}

/// `cellflow run CASE --restart FROM --set …` (must succeed).
fn restart(case: &Path, from: &Path, sets: &[&str]) -> Output {
    let mut a = vec![
        os("run"),
        case.as_os_str(),
        os("--restart"),
        from.as_os_str(),
    ];
    for s in sets {
        a.push(os("--set"));
        a.push(os(s));
    }
    run(&a)
}

fn ckpt(dir: &Path, step: u64) -> PathBuf {
    dir.join("checkpoints").join(format!("step_{step:09}.ckpt"))
}

/// Every array of the checkpoint of `step` as bits, the wall clock left out.
fn state_bits(dir: &Path, step: u64) -> Vec<(String, Vec<u64>)> {
    let c = Checkpoint::read(&ckpt(dir, step)).unwrap();
    assert_eq!(c.header.step, step);
    c.arrays()
        .filter(|(n, _)| *n != "run.wall_s")
        .map(|(n, v)| (n.to_string(), v.iter().map(|x| x.to_bits()).collect()))
        .collect()
}

fn assert_same_state(a: &Path, b: &Path, step: u64) {
    let (sa, sb) = (state_bits(a, step), state_bits(b, step));
    let names: Vec<&String> = sa.iter().map(|(n, _)| n).collect();
    assert_eq!(
        names,
        sb.iter().map(|(n, _)| n).collect::<Vec<_>>(),
        "array names"
    );
    for ((n, va), (_, vb)) in sa.iter().zip(&sb) {
        assert_eq!(va.len(), vb.len(), "{n}: length");
        if let Some(i) = (0..va.len()).find(|&i| va[i] != vb[i]) {
            panic!(
                "{} vs {}: array {n} differs first at {i}: {:e} vs {:e}",
                a.display(),
                b.display(),
                f64::from_bits(va[i]),
                f64::from_bits(vb[i])
            );
        }
    }
}

/// A CSV file without the named (wall-clock) columns.
fn csv_without(path: &Path, drop: &[&str]) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !drop.contains(&header[i]))
        .collect();
    assert!(keep.len() + drop.len() == header.len(), "{path:?}: columns");
    let mut out = String::new();
    for line in text.lines() {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), header.len(), "{path:?}: {line}");
        out.push_str(&keep.iter().map(|&i| f[i]).collect::<Vec<_>>().join(","));
        out.push('\n');
    }
    out
}

fn same_csv(a: &Path, b: &Path, file: &str, drop: &[&str]) {
    let (ta, tb) = (
        csv_without(&a.join(file), drop),
        csv_without(&b.join(file), drop),
    );
    if ta != tb {
        let d = ta
            .lines()
            .zip(tb.lines())
            .find(|(x, y)| x != y)
            .map(|(x, y)| format!("first difference:\n{x}\n{y}"))
            .unwrap_or_else(|| format!("{} vs {} lines", ta.lines().count(), tb.lines().count()));
        panic!("{file}: {} vs {}: {d}", a.display(), b.display());
    }
}

fn same_bytes(a: &Path, b: &Path, file: &str) {
    let (x, y) = (
        std::fs::read(a.join(file)).unwrap(),
        std::fs::read(b.join(file)).unwrap(),
    );
    assert!(x == y, "{file}: {} and {} differ", a.display(), b.display());
}

fn file_names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

const FLUID: &str = r#"
[case]
name = "abc-restart"
units = "dimensionless"
[domain]
cells = [16, 16, 16]
length = [6.283185307179586, 6.283185307179586, 6.283185307179586]
topology = ["periodic", "periodic", "periodic"]
[fluid]
reynolds = 10.0
advection = "adams-bashforth2"
[initial]
velocity = "abc"
[time]
dt = 0.03125
steps = 20
[output]
fields_every = 5
checkpoint_every = 10
"#;

#[test]
fn fluid_restart_is_bit_identical() {
    let d = tmp("fluid");
    let case = d.join("abc.toml");
    std::fs::write(&case, FLUID).unwrap();
    let (a, b, c) = (d.join("a"), d.join("b"), d.join("c"));
    // a: 20 steps at once.
    run_case(&case, &a, &[]);
    // b: 10 steps, then the case's 20 from b's last checkpoint (a run extended).
    run_case(&case, &b, &["time.steps=10"]);
    assert_eq!(
        file_names(&b.join("checkpoints")),
        ["step_000000010.ckpt"],
        "a finished run checkpoints its last step"
    );
    let o = restart(&case, &b, &[]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("continuing from"));
    // c: 20 steps, then again from its step-10 checkpoint: the rows, fields and the
    // checkpoint after step 10 are replaced (a run killed after its checkpoint).
    run_case(&case, &c, &[]);
    restart(&case, &ckpt(&c, 10), &[]);
    for other in [&b, &c] {
        assert_same_state(&a, other, 20);
        assert_same_state(&a, other, 10);
        same_csv(&a, other, "diagnostics.csv", &["wall_s"]);
        same_bytes(&a, other, "fluid.pvd");
        same_bytes(&a, other, "case.resolved.toml");
        same_bytes(&a, other, "fields/fluid_00000020.vtr");
        assert_eq!(
            file_names(&a.join("fields")),
            file_names(&other.join("fields"))
        );
        assert_eq!(
            file_names(&a.join("checkpoints")),
            file_names(&other.join("checkpoints"))
        );
    }
    let rows = std::fs::read_to_string(c.join("diagnostics.csv")).unwrap();
    assert_eq!(rows.lines().count(), 21, "{rows}");
    // The wall clock continues across the restart.
    let last: Vec<&str> = rows.lines().last().unwrap().split(',').collect();
    let first: Vec<&str> = rows.lines().nth(11).unwrap().split(',').collect();
    assert!(last[9].parse::<f64>().unwrap() >= first[9].parse::<f64>().unwrap());
    // A checkpoint at the case's last step: nothing to run, and nothing changes.
    let o = restart(&case, &a, &[]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("nothing to run"));
    same_csv(&a, &b, "diagnostics.csv", &["wall_s"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn checkpoint_interval_and_keep() {
    let d = tmp("interval");
    let case = d.join("abc.toml");
    std::fs::write(&case, FLUID).unwrap();
    let out = d.join("out");
    // dt = 1/32: the interval 1/8 is passed every 4 steps; keep the newest 3.
    run_case(
        &case,
        &out,
        &[
            "output.checkpoint_every=0",
            "output.checkpoint_interval=0.125",
            "output.checkpoint_keep=3",
            "domain.cells=[8, 8, 8]",
        ],
    );
    assert_eq!(
        file_names(&out.join("checkpoints")),
        [
            "step_000000012.ckpt",
            "step_000000016.ckpt",
            "step_000000020.ckpt"
        ]
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn incompatible_or_damaged_checkpoints_are_refused_with_a_message() {
    let d = tmp("refuse");
    let case = d.join("abc.toml");
    std::fs::write(&case, FLUID).unwrap();
    let a = d.join("a");
    run_case(&case, &a, &["time.steps=10", "domain.cells=[8, 8, 8]"]);
    let fail = |extra: &[&str], from: &Path| -> String {
        let mut cmd = bin();
        cmd.arg("run").arg(&case).arg("--restart").arg(from);
        cmd.args(["--set", "domain.cells=[8, 8, 8]"]);
        for s in extra {
            cmd.args(["--set", s]);
        }
        let o = cmd.output().unwrap();
        assert!(!o.status.success(), "{extra:?} was accepted");
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(!err.contains("panicked"), "{err}");
        err
    };
    let err = fail(&["fluid.reynolds=20.0"], &a);
    assert!(
        err.contains("fluid.reynolds") && err.contains("checkpoint 10.0"),
        "{err}"
    );
    let mut cmd = bin();
    let o = cmd
        .arg("run")
        .arg(&case)
        .arg("--restart")
        .arg(&a)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("grid differs"), "{err}");
    let err = fail(&["time.dt=0.0625"], &a);
    assert!(err.contains("time.dt"), "{err}");
    // Damaged files.
    let good = std::fs::read(ckpt(&a, 10)).unwrap();
    let bad = d.join("bad.ckpt");
    let mut flipped = good.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x10;
    std::fs::write(&bad, &flipped).unwrap();
    let err = fail(&[], &bad);
    assert!(err.contains("corrupt") && err.contains("checksum"), "{err}");
    std::fs::write(&bad, &good[..good.len() - 100]).unwrap();
    let err = fail(&[], &bad);
    assert!(err.contains("corrupt or truncated"), "{err}");
    let mut v2 = good.clone();
    v2[8] = 2;
    std::fs::write(&bad, &v2).unwrap();
    let err = fail(&[], &bad);
    assert!(err.contains("format version 2"), "{err}");
    std::fs::write(&bad, b"hello").unwrap();
    let err = fail(&[], &bad);
    assert!(err.contains("not a cellflow checkpoint"), "{err}");
    let err = fail(&[], &d.join("nowhere"));
    assert!(err.contains("no such checkpoint"), "{err}");
    // --restart with --force is refused by the argument parser.
    let o = bin()
        .arg("run")
        .arg(&case)
        .arg("--restart")
        .arg(&a)
        .arg("--force")
        .output()
        .unwrap();
    assert!(!o.status.success());
    let _ = std::fs::remove_dir_all(&d);
}

fn capsule_case() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../cases/capsule-shear.toml")
}

#[test]
fn coupled_restart_is_bit_identical_dlm_and_ib() {
    for scheme in ["dlm", "ib"] {
        let d = tmp(&format!("coupled-{scheme}"));
        let case = capsule_case();
        let s = format!("coupling.scheme=\"{scheme}\"");
        // 16³ grid (h = 0.5), a 300-vertex capsule, dt = 1/128, 8 steps, a checkpoint
        // every 4.
        let common = [
            s.as_str(),
            "domain.cells=[16, 16, 16]",
            "cells.0.vertices=300",
            "time.dt=0.0078125",
            "output.diagnostics_every=1",
            "output.fields_every=2",
            "output.checkpoint_every=4",
        ];
        let with = |end: &str| -> Vec<String> {
            let mut v: Vec<String> = common.iter().map(|x| x.to_string()).collect();
            v.push(format!("time.end={end}"));
            v
        };
        let full = with("0.0625");
        let full: Vec<&str> = full.iter().map(String::as_str).collect();
        let half = with("0.03125");
        let half: Vec<&str> = half.iter().map(String::as_str).collect();
        let (a, b, c) = (d.join("a"), d.join("b"), d.join("c"));
        run_case(&case, &a, &full);
        run_case(&case, &b, &half);
        restart(&case, &b, &full);
        run_case(&case, &c, &full);
        restart(&case, &ckpt(&c, 4), &full);
        for other in [&b, &c] {
            assert_same_state(&a, other, 8);
            assert_same_state(&a, other, 4);
            same_csv(&a, other, "diagnostics.csv", &["wall_s"]);
            same_csv(&a, other, "cells.csv", &[]);
            same_csv(
                &a,
                other,
                "coupling.csv",
                &["fluid_s", "solid_s", "transfer_s", "rigid_s"],
            );
            same_bytes(&a, other, "cells.pvd");
            same_bytes(&a, other, "fluid.pvd");
            same_bytes(&a, other, "cells/cell0_00000008.vtp");
            same_bytes(&a, other, "fields/fluid_00000008.vtr");
            assert_eq!(
                file_names(&a.join("cells")),
                file_names(&other.join("cells"))
            );
        }
        let rows = std::fs::read_to_string(c.join("coupling.csv")).unwrap();
        assert_eq!(rows.lines().count(), 9, "{scheme}: {rows}");
        let _ = std::fs::remove_dir_all(&d);
    }
}

/// The rigid platelet (`cases/platelet-rigid.toml` on a 24³ grid): 8 steps, or 4 steps, a
/// restart and 4 more, give the same bits (the rigid constraint's dense preconditioner is
/// rebuilt from the grid, kernel, time step and shape alone) and the same coupling rows,
/// GMRES counts included — as shipped (the lagged correction: no GMRES iteration, the field's
/// slip below 25 %) and with the GMRES solve (and Crank–Nicolson viscosity).
#[test]
fn rigid_cell_restart_is_bit_identical() {
    for (name, extra, gmres_range) in [
        ("rigid-lagged", vec![], 0..=0),
        (
            "rigid-solve",
            vec![
                "coupling.rigid_correction=\"solve\"",
                "fluid.viscous=\"crank-nicolson\"",
            ],
            1..=60,
        ),
    ] {
        let mut sets = vec!["domain.cells=[24, 24, 24]", "time.dt=\"1e-5 s\""];
        sets.extend(extra);
        let a = restart_round_trip(name, "platelet-rigid.toml", &sets, "4e-5 s", "8e-5 s");
        let rows = std::fs::read_to_string(a.join("coupling.csv")).unwrap();
        let last = rows.lines().last().unwrap();
        let gmres: usize = last.split(',').nth(11).unwrap().parse().unwrap();
        let residual: f64 = last.split(',').nth(12).unwrap().parse().unwrap();
        assert!(
            gmres_range.contains(&gmres) && residual <= 0.25,
            "{name}: GMRES iterations {gmres}, residual {residual}: {last}"
        );
        let _ = std::fs::remove_dir_all(a.parent().unwrap());
    }
}

/// The monolithic solid solve (dlm, full fluid response) restarts bit for bit: its state is
/// the positions and multipliers alone (the self-mobility is rebuilt from the grid and Δt).
#[test]
fn full_fluid_response_restart_is_bit_identical() {
    let a = restart_round_trip(
        "full-response",
        "platelet-flipping.toml",
        &[
            "domain.cells=[24, 24, 24]",
            "coupling.scheme=\"dlm\"",
            "coupling.fluid_response=\"full\"",
            "time.dt=\"1e-5 s\"",
        ],
        "4e-5 s",
        "8e-5 s",
    );
    let rows = std::fs::read_to_string(a.join("coupling.csv")).unwrap();
    let newton: usize = rows
        .lines()
        .last()
        .unwrap()
        .split(',')
        .nth(4)
        .unwrap()
        .parse()
        .unwrap();
    assert!(newton >= 1, "the monolithic solve did not iterate: {rows}");
    let _ = std::fs::remove_dir_all(a.parent().unwrap());
}

/// A cell with its own interior viscosity restarts bit for bit with either contrast scheme:
/// the viscosity field is rebuilt from the positions every step, so the checkpoint needs
/// nothing new; the GMRES stage iterates (its count is in diagnostics.csv).
#[test]
fn interior_viscosity_restart_is_bit_identical() {
    for scheme in ["gmres", "semi-implicit"] {
        let contrast = format!("fluid.contrast=\"{scheme}\"");
        let a = restart_round_trip(
            &format!("viscosity-{scheme}"),
            "tank-treading.toml",
            &[
                "domain.cells=[24, 24, 24]",
                "cells.0.vertices=300",
                "cells.0.interior_viscosity=\"10 cP\"",
                &contrast,
            ],
            "4e-4 s",
            "8e-4 s",
        );
        let rows = std::fs::read_to_string(a.join("diagnostics.csv")).unwrap();
        let header: Vec<&str> = rows.lines().next().unwrap().split(',').collect();
        let col = header
            .iter()
            .position(|h| *h == "helmholtz_iterations")
            .unwrap();
        let its: usize = rows
            .lines()
            .last()
            .unwrap()
            .split(',')
            .nth(col)
            .unwrap()
            .parse()
            .unwrap();
        if scheme == "gmres" {
            assert!(its > 3, "{scheme}: {its} iterations: {rows}");
        } else {
            assert_eq!(its, 3, "{scheme}: the three direct solves: {rows}");
        }
        let _ = std::fs::remove_dir_all(a.parent().unwrap());
    }
}

/// A viscous membrane restarts bit for bit: its lagged force `F_vⁿ⁻¹` is part of the state
/// and travels in the checkpoint (`cells.<c>.viscous`); without it the first step after the
/// restart would differ.
#[test]
fn membrane_viscosity_restart_is_bit_identical() {
    let a = restart_round_trip(
        "membrane-viscosity",
        "tank-treading.toml",
        &[
            "domain.cells=[24, 24, 24]",
            "cells.0.vertices=300",
            "cells.0.interior_viscosity=\"10 cP\"",
            "cells.0.membrane.shear_viscosity=\"0.96e-7 N*s/m\"",
        ],
        "4e-4 s",
        "8e-4 s",
    );
    let _ = std::fs::remove_dir_all(a.parent().unwrap());
}

/// Runs shipped case `case` with `sets` (plus diagnostics every step, checkpoints every 4)
/// to `full` in one go and to `half` then restarted to `full`; asserts the same state and
/// the same cells.csv and coupling.csv (timings aside). Returns the one-go run directory.
fn restart_round_trip(tag: &str, case: &str, sets: &[&str], half: &str, full: &str) -> PathBuf {
    let d = tmp(tag);
    let case = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../cases")
        .join(case);
    let with = |end: &str| -> Vec<String> {
        let mut v: Vec<String> = sets.iter().map(|x| x.to_string()).collect();
        v.push("output.diagnostics_every=1".into());
        v.push("output.checkpoint_every=4".into());
        v.push(format!("time.end=\"{end}\""));
        v
    };
    let full_sets = with(full);
    let full_sets: Vec<&str> = full_sets.iter().map(String::as_str).collect();
    let half_sets = with(half);
    let half_sets: Vec<&str> = half_sets.iter().map(String::as_str).collect();
    let (a, b) = (d.join("a"), d.join("b"));
    run_case(&case, &a, &full_sets);
    run_case(&case, &b, &half_sets);
    restart(&case, &b, &full_sets);
    assert_same_state(&a, &b, 8);
    same_csv(&a, &b, "cells.csv", &[]);
    same_csv(
        &a,
        &b,
        "coupling.csv",
        &["fluid_s", "solid_s", "transfer_s", "rigid_s"],
    );
    a
}

/// Sends `signal` to `pid` with the `kill` command.
#[cfg(unix)]
fn kill(pid: u32, signal: &str) {
    let st = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(pid.to_string())
        .status()
        .unwrap();
    assert!(st.success(), "kill -{signal} {pid}");
}

#[cfg(unix)]
#[test]
fn sigterm_writes_a_checkpoint_and_resume_continues_bit_identically() {
    use std::time::{Duration, Instant};
    let d = tmp("sigterm");
    let case = d.join("abc.toml");
    std::fs::write(&case, FLUID).unwrap();
    let out = d.join("out");
    // Far more steps than it gets to run; checkpoints only on the signal.
    let mut child = bin()
        .arg("run")
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .args(["--set", "time.steps=1000000"])
        .args(["--set", "output.checkpoint_every=0"])
        .args(["--set", "output.fields_every=0"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until it has run a few steps (its handler is installed before step 1).
    let t0 = Instant::now();
    loop {
        let rows = std::fs::read_to_string(out.join("diagnostics.csv"))
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if rows > 3 {
            break;
        }
        if let Ok(Some(st)) = child.try_wait() {
            panic!("the run ended early: {st}");
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
    kill(child.id(), "TERM");
    let t1 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t1.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("the run did not stop after SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(
        err.contains("interrupted after step") && err.contains("cellflow resume"),
        "{err}"
    );
    let files = file_names(&out.join("checkpoints"));
    assert_eq!(files.len(), 1, "{files:?}");
    let k = cellflow_io::checkpoint::step_of_file_name(&files[0]).unwrap();
    let rows = std::fs::read_to_string(out.join("diagnostics.csv")).unwrap();
    let last_step: u64 = rows
        .lines()
        .last()
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(last_step, k, "the checkpoint is the last step written");
    // Continue to k + 5 steps (checkpoints on, so the last step writes one), and compare
    // with a run of k + 5 steps at once.
    let end = format!("time.steps={}", k + 5);
    let every = "output.checkpoint_every=1000000";
    run(&[
        os("resume"),
        out.as_os_str(),
        os("--set"),
        os(&end),
        os("--set"),
        os(every),
    ]);
    let reference = d.join("reference");
    run_case(&case, &reference, &[&end, every, "output.fields_every=0"]);
    assert_same_state(&out, &reference, k + 5);
    same_csv(&out, &reference, "diagnostics.csv", &["wall_s"]);
    same_bytes(&out, &reference, "fluid.pvd");
    let _ = std::fs::remove_dir_all(&d);
}
