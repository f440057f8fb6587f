//! `cellflow check` measures the coupled step's stability bound of a case and refuses a
//! time step beyond it (unless `--force`), printing the bound and a step that is stable.
//!
//! The shipped platelet case (`cases/platelet-flipping.toml`, explicit IB, k_c = 1000 k_BT)
//! is the marginal regime: at Δt = 2e-6 s its runs blow up (the Jeffery scan in
//! docs/validation/jeffery.md and the guide), while the probe's unperturbed 100 steps
//! still complete; only the amplification of the tangent map (below −1) shows it.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cellflow"))
}

fn case(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../cases/{name}.toml"))
}

#[test]
fn check_refuses_a_time_step_beyond_the_measured_bound_and_names_a_stable_one() {
    let o = bin()
        .arg("check")
        .arg(case("platelet-flipping"))
        .args(["--set", "time.dt=\"2e-6 s\""])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{out}{err}");
    assert!(
        err.contains("platelet-flipping.toml")
            && err.contains("beyond the measured stability bound")
            && err.contains("most negative amplification per step")
            && err.contains("the largest stable probed step is 1.0000e-6 s")
            && err.contains("--force"),
        "{err}"
    );
    // The amplification, not a failed step, decided: the probe at 2e-6 s ran its steps.
    assert!(
        out.contains("#   dt   = 2.0000e-6 s: unstable, most negative amplification"),
        "{out}"
    );
    // --force accepts it with a warning.
    let o = bin()
        .arg("check")
        .arg(case("platelet-flipping"))
        .args([
            "--set",
            "time.dt=\"2e-6 s\"",
            "--force",
            "--probe-steps",
            "60",
        ])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}");
    assert!(
        out.contains("# warning: ") && out.contains("beyond the measured stability bound"),
        "{out}"
    );
}

#[test]
fn shipped_tank_treading_case_passes_with_its_margin_printed() {
    let o = bin()
        .arg("check")
        .arg(case("tank-treading"))
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        out.contains("# advective bound  dt <= time.max_cfl h_min / U"),
        "{out}"
    );
    assert!(
        out.contains("#   dt   = ") && out.contains("#   2 dt = "),
        "{out}"
    );
    assert!(!out.contains("# warning: the bound lies between"), "{out}");
    // --no-probe skips the measurement.
    let o = bin()
        .arg("check")
        .arg(case("tank-treading"))
        .arg("--no-probe")
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && !out.contains("coupled bound"),
        "{out}"
    );
}
