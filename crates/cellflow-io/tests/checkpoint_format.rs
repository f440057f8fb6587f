//! The checkpoint format: states round-trip bit for bit (NaN payloads, −0 and infinities
//! included); truncated, damaged, foreign and other-version files are errors, never
//! panics; incompatible checkpoints are refused naming what differs; the checkpoint folder
//! keeps the newest K; a run directory continued from step S is cut after S.

use std::path::{Path, PathBuf};

use cellflow_core::coupling::{CellState, CoupledState};
use cellflow_core::fluid::FluidState;
use cellflow_core::grid::{Grid, Topology};
use cellflow_core::Vec3;
use cellflow_io::checkpoint::{self, Checkpoint, CheckpointDir, CheckpointError, Kind};
use cellflow_io::run_output::{OutputScales, RunDir};
use proptest::prelude::*;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cellflow-ckpt-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn grid(n: [usize; 3]) -> Grid {
    Grid::new(
        n,
        [1.0, 2.0, 3.0],
        [0.0; 3],
        [Topology::Periodic, Topology::Bounded, Topology::Periodic],
    )
    .unwrap()
}

/// Awkward values: every bit pattern class a restart must keep.
fn value(i: usize) -> f64 {
    match i % 7 {
        0 => -0.0,
        1 => f64::from_bits(0x7ff8_0000_dead_beef), // NaN with a payload
        2 => f64::INFINITY,
        3 => f64::MIN_POSITIVE / 3.0, // subnormal
        _ => (i as f64).sin() * 1e-3 + 1.0 / 3.0,
    }
}

fn fluid_state(g: &Grid) -> FluidState {
    let mut s = FluidState::at_rest(g);
    let mut i = 0;
    let mut fill = |d: &mut [f64]| {
        for v in d {
            *v = value(i);
            i += 1;
        }
    };
    fill(s.u.x.data_mut());
    fill(s.u.y.data_mut());
    fill(s.u.z.data_mut());
    fill(s.p.data_mut());
    fill(s.advection_prev.x.data_mut());
    fill(s.advection_prev.y.data_mut());
    fill(s.advection_prev.z.data_mut());
    s.time = 0.1 + 0.2;
    s.step = 123;
    s.has_prev = true;
    s
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn same_fluid(a: &FluidState, b: &FluidState) {
    assert_eq!(a.step, b.step);
    assert_eq!(a.has_prev, b.has_prev);
    assert_eq!(a.time.to_bits(), b.time.to_bits());
    for (x, y) in [
        (a.u.x.data(), b.u.x.data()),
        (a.u.y.data(), b.u.y.data()),
        (a.u.z.data(), b.u.z.data()),
        (a.p.data(), b.p.data()),
        (a.advection_prev.x.data(), b.advection_prev.x.data()),
        (a.advection_prev.y.data(), b.advection_prev.y.data()),
        (a.advection_prev.z.data(), b.advection_prev.z.data()),
    ] {
        assert_eq!(bits(x), bits(y));
    }
}

const CASE: &str = r#"[case]
name = "t"
units = "dimensionless"

[domain]
cells = [4, 3, 2]

[time]
dt = 0.1
steps = 10

[output]
fields_every = 5
"#;

fn coupled_state(g: &Grid) -> CoupledState {
    let cell = |n: usize, o: f64| {
        let v: Vec<Vec3> = (0..n)
            .map(|k| Vec3::new(value(k), o + k as f64, -(k as f64)))
            .collect();
        CellState {
            x: v.clone(),
            x_prev: v.iter().map(|p| *p * 2.0).collect(),
            lambda: v.iter().map(|p| *p * 3.0).collect(),
            lambda_prev: v.iter().map(|p| *p * 4.0).collect(),
            constraint: v[..n / 2].iter().map(|p| *p * 5.0).collect(),
            constraint_prev: v[..n / 2].iter().map(|p| *p * 6.0).collect(),
            viscous: v.iter().map(|p| *p * 7.0).collect(),
        }
    };
    CoupledState {
        fluid: fluid_state(g),
        cells: vec![cell(12, 0.5), cell(7, -1.5)],
        dt_prev: 1.0 / 3.0,
    }
}

#[test]
fn fluid_state_round_trips_bit_for_bit() {
    let g = grid([4, 3, 2]);
    let s = fluid_state(&g);
    let c = Checkpoint::of_fluid(&s, &g, 0.1, CASE, Some(Path::new("/cases")));
    let bytes = c.to_bytes();
    let r = Checkpoint::decode(&bytes, "mem").unwrap();
    assert_eq!(r.header, c.header);
    assert_eq!(r.header.kind, Kind::Fluid);
    assert_eq!(r.header.grid_cells, [4, 3, 2]);
    assert_eq!(r.header.case_dir.as_deref(), Some("/cases"));
    same_fluid(&s, &r.fluid_state(&g).unwrap());
    assert_eq!(r.scalar("run.dt").unwrap().to_bits(), 0.1f64.to_bits());
    // Bytes are a function of the content: encoding again gives the same file.
    assert_eq!(r.to_bytes(), bytes);
}

#[test]
fn coupled_state_round_trips_bit_for_bit() {
    let g = grid([4, 3, 2]);
    let s = coupled_state(&g);
    let mut c = Checkpoint::of_coupled(&s, &g, 0.25, CASE, None);
    c.push("output.cells.first", vec![1.0, 2.0, 3.0, 4.0]);
    let d = tmp("coupled");
    let file = d.join("x.ckpt");
    c.write_atomic(&file).unwrap();
    let r = Checkpoint::read(&file).unwrap();
    assert_eq!(r.header.cell_vertices, vec![12, 7]);
    let t = r.coupled_state(&g).unwrap();
    same_fluid(&s.fluid, &t.fluid);
    assert_eq!(s.dt_prev.to_bits(), t.dt_prev.to_bits());
    for (a, b) in s.cells.iter().zip(&t.cells) {
        for (x, y) in [
            (&a.x, &b.x),
            (&a.x_prev, &b.x_prev),
            (&a.lambda, &b.lambda),
            (&a.lambda_prev, &b.lambda_prev),
            (&a.constraint, &b.constraint),
            (&a.constraint_prev, &b.constraint_prev),
        ] {
            let fx: Vec<u64> = x.iter().flat_map(|p| bits(&p.to_array())).collect();
            let fy: Vec<u64> = y.iter().flat_map(|p| bits(&p.to_array())).collect();
            assert_eq!(fx, fy);
        }
    }
    assert_eq!(r.get("output.cells.first"), Some(&[1.0, 2.0, 3.0, 4.0][..]));
    // No temporary file is left behind.
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
    let _ = std::fs::remove_dir_all(&d);
}

/// A rigid cell's constraint-point multiplier has its own length (not the vertex count):
/// an empty history reads back empty, and a length that is not 3 per point is refused
/// naming the array.
#[test]
fn constraint_multiplier_history_reads_back_and_a_bad_length_is_refused() {
    let g = grid([4, 3, 2]);
    let mut s = coupled_state(&g);
    s.cells[1].constraint.clear();
    s.cells[1].constraint_prev.clear();
    let c = Checkpoint::of_coupled(&s, &g, 0.25, CASE, None);
    let t = c.coupled_state(&g).unwrap();
    assert_eq!(t.cells[0].constraint.len(), s.cells[0].constraint.len());
    assert!(t.cells[0].constraint.len() != t.cells[0].x.len());
    assert!(t.cells[1].constraint.is_empty() && t.cells[1].constraint_prev.is_empty());
    let mut bad = c.clone();
    bad.push("cells.0.constraint_prev", vec![1.0, 2.0]);
    let e = bad.coupled_state(&g).unwrap_err().to_string();
    assert!(
        e.contains("cells.0.constraint_prev") && e.contains("3 per point"),
        "{e}"
    );
}

#[test]
fn every_truncation_and_damage_is_an_error() {
    let g = grid([3, 2, 2]);
    let s = coupled_state(&g);
    let bytes = Checkpoint::of_coupled(&s, &g, 0.25, CASE, None).to_bytes();
    for len in 0..bytes.len() {
        match Checkpoint::decode(&bytes[..len], "cut") {
            Err(CheckpointError::NotACheckpoint { .. }) => assert!(len < 8),
            Err(CheckpointError::Corrupt { why, .. }) => assert!(len >= 8, "{len}: {why}"),
            Err(e) => panic!("{len}: {e}"),
            Ok(_) => panic!(
                "a checkpoint cut to {len} of {} bytes was accepted",
                bytes.len()
            ),
        }
    }
    for at in (12..bytes.len()).step_by(7) {
        let mut b = bytes.clone();
        b[at] ^= 0x04;
        let e = Checkpoint::decode(&b, "flipped").unwrap_err();
        assert!(
            matches!(e, CheckpointError::Corrupt { .. }),
            "flipped byte {at}: {e}"
        );
    }
    let mut b = bytes.clone();
    b.push(0);
    assert!(Checkpoint::decode(&b, "long").is_err());
}

#[test]
fn another_version_is_refused_naming_both() {
    let g = grid([3, 2, 2]);
    let mut bytes = Checkpoint::of_fluid(&fluid_state(&g), &g, 0.1, CASE, None).to_bytes();
    bytes[8..12].copy_from_slice(&7u32.to_le_bytes());
    let e = Checkpoint::decode(&bytes, "v7.ckpt")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("v7.ckpt") && e.contains("format version 7") && e.contains("reads version 1"),
        "{e}"
    );
    let e = Checkpoint::decode(b"PK\x03\x04 a zip file", "z").unwrap_err();
    assert!(e.to_string().contains("not a cellflow checkpoint"), "{e}");
}

#[test]
fn incompatible_checkpoints_are_refused_naming_what_differs() {
    let g = grid([4, 3, 2]);
    let c = Checkpoint::of_coupled(&coupled_state(&g), &g, 0.1, CASE, None);
    let ok = |r: Result<(), CheckpointError>| r.unwrap();
    let why = |r: Result<(), CheckpointError>| r.unwrap_err().to_string();
    ok(c.check_compatible(Kind::Coupled, &g, &[12, 7], CASE));
    // Extending the run and changing the outputs is allowed …
    let extended = CASE
        .replace("steps = 10", "steps = 20")
        .replace("fields_every = 5", "fields_every = 1\ncheckpoint_every = 3");
    ok(c.check_compatible(Kind::Coupled, &g, &[12, 7], &extended));
    // … anything else is named.
    let e = why(c.check_compatible(Kind::Fluid, &g, &[], CASE));
    assert!(e.contains("coupled") && e.contains("fluid-only"), "{e}");
    let e = why(c.check_compatible(Kind::Coupled, &grid([4, 3, 4]), &[12, 7], CASE));
    assert!(
        e.contains("grid differs") && e.contains("4x3x2") && e.contains("4x3x4"),
        "{e}"
    );
    let e = why(c.check_compatible(Kind::Coupled, &g, &[12], CASE));
    assert!(e.contains("cell count differs"), "{e}");
    let e = why(c.check_compatible(Kind::Coupled, &g, &[12, 8], CASE));
    assert!(
        e.contains("vertex count of cell 1") && e.contains("7") && e.contains("8"),
        "{e}"
    );
    let e = why(c.check_compatible(Kind::Coupled, &g, &[12, 7], &CASE.replace("0.1", "0.2")));
    assert!(e.contains("time.dt: checkpoint 0.1, this case 0.2"), "{e}");
    let e = why(c.check_compatible(
        Kind::Coupled,
        &g,
        &[12, 7],
        &CASE.replace("[time]", "[fluid]\nreynolds = 3.0\n\n[time]"),
    ));
    assert!(
        e.contains("fluid.reynolds: checkpoint has none, this case 3.0"),
        "{e}"
    );
    // A restored state of the wrong shape is refused, not truncated.
    assert!(c.fluid_state(&grid([4, 3, 3])).is_err());
}

#[test]
fn the_checkpoint_folder_keeps_the_newest_and_finds_them() {
    let d = tmp("dir");
    let g = grid([2, 2, 2]);
    let dir = CheckpointDir::new(&d, 2);
    let mut s = fluid_state(&g);
    for step in [5, 10, 15, 20] {
        s.step = step;
        dir.save(&Checkpoint::of_fluid(&s, &g, 0.1, CASE, None))
            .unwrap();
    }
    let names: Vec<u64> = checkpoint::list(dir.path())
        .unwrap()
        .into_iter()
        .map(|(s, _)| s)
        .collect();
    assert_eq!(names, [15, 20]);
    let newest = checkpoint::locate(&d).unwrap();
    assert_eq!(newest, d.join("checkpoints/step_000000020.ckpt"));
    assert_eq!(checkpoint::locate(dir.path()).unwrap(), newest);
    assert_eq!(checkpoint::locate(&newest).unwrap(), newest);
    assert_eq!(checkpoint::run_dir_of(&newest), Some(d.clone()));
    std::fs::write(dir.path().join(".step_000000025.ckpt.99.tmp"), b"partial").unwrap();
    dir.remove_after(15).unwrap();
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "later checkpoints and temporary files are removed"
    );
    let empty = tmp("empty");
    let e = checkpoint::locate(&empty).unwrap_err();
    assert!(e.contains("no checkpoint"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
    let _ = std::fs::remove_dir_all(&empty);
}

#[test]
fn a_resumed_run_directory_is_cut_after_the_checkpoint_step() {
    let d = tmp("resume");
    let g = grid([2, 2, 2]);
    let solver = cellflow_core::fluid::FluidSolver::new(
        g.clone(),
        cellflow_core::fluid::FluidBoundaries::no_slip(&g),
        Default::default(),
    )
    .unwrap();
    let mut run = RunDir::create(&d, false, "old", OutputScales::identity()).unwrap();
    let mut s = FluidState::at_rest(&g);
    let stats = cellflow_core::fluid::StepStats::default();
    for step in 0..=6 {
        s.step = step;
        s.time = step as f64 * 0.1;
        run.diagnostics(&s, &stats, 0.0).unwrap();
        if step % 2 == 0 {
            run.fields(&solver, &s).unwrap();
        }
    }
    drop(run);
    // A row cut short by a kill.
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(d.join("diagnostics.csv"))
        .unwrap();
    f.write_all(b"7,7.0000").unwrap();
    drop(f);
    let mut run = RunDir::resume(&d, "new", OutputScales::identity(), 3).unwrap();
    assert_eq!(
        std::fs::read_to_string(d.join("case.resolved.toml")).unwrap(),
        "new"
    );
    let csv = std::fs::read_to_string(d.join("diagnostics.csv")).unwrap();
    let steps: Vec<&str> = csv.lines().skip(1).map(|l| &l[..1]).collect();
    assert_eq!(steps, ["0", "1", "2", "3"], "{csv}");
    let mut fields: Vec<String> = std::fs::read_dir(d.join("fields"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    fields.sort();
    assert_eq!(fields, ["fluid_00000000.vtr", "fluid_00000002.vtr"]);
    let pvd = std::fs::read_to_string(d.join("fluid.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 2, "{pvd}");
    assert!(pvd.contains("timestep=\"0.2\""), "{pvd}");
    // Appending continues the cut file.
    s.step = 4;
    run.diagnostics(&s, &stats, 0.0).unwrap();
    let csv = std::fs::read_to_string(d.join("diagnostics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 6);
    assert!(csv.lines().last().unwrap().starts_with("4,"));
    // Only a run directory can be continued.
    let other = tmp("not-a-run");
    assert!(RunDir::resume(&other, "x", OutputScales::identity(), 3)
        .unwrap_err()
        .contains("not a cellflow run directory"));
    let _ = std::fs::remove_dir_all(&d);
    let _ = std::fs::remove_dir_all(&other);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    /// Arbitrary bytes after a valid magic and version never panic the reader.
    #[test]
    fn random_bytes_never_panic(body in proptest::collection::vec(any::<u8>(), 0..400)) {
        let mut b = checkpoint::MAGIC.to_vec();
        b.extend_from_slice(&checkpoint::FORMAT_VERSION.to_le_bytes());
        b.extend_from_slice(&body);
        prop_assert!(Checkpoint::decode(&b, "random").is_err());
    }

    /// Damage anywhere in a valid file is detected.
    #[test]
    fn any_flipped_bit_is_detected(at in 0usize..10_000, bit in 0u8..8) {
        let g = grid([2, 2, 2]);
        let mut b = Checkpoint::of_fluid(&fluid_state(&g), &g, 0.1, CASE, None).to_bytes();
        let at = at % b.len();
        b[at] ^= 1 << bit;
        prop_assert!(Checkpoint::decode(&b, "flipped").is_err());
    }
}
