//! Case files: every shipped case parses and resolves; bad input is rejected with the key named.

use std::path::Path;

use cellflow_core::coupling::CouplingParams;
use cellflow_io::config::{load_case, parse_case};

const GOOD: &str = r#"
[case]
name = "t"
[domain]
cells = [8, 16, 1]
length = ["5 um", "20 um", "1 um"]
topology = ["periodic", "bounded", "flat"]
[fluid]
density = "1000 kg/m^3"
viscosity = "1e-3 Pa*s"
[walls]
y_low = ["-0.1 m/s", "0 m/s", "0 m/s"]
y_high = ["0.1 m/s", "0 m/s", "0 m/s"]
[time]
dt = "1e-6 s"
steps = 10
"#;

fn err(text: &str, overrides: &[&str]) -> String {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    match parse_case(text, "case.toml", &o) {
        Ok(_) => panic!("case was accepted: {overrides:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn every_shipped_case_parses_and_resolves() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().and_then(|e| e.to_str()) == Some("toml") {
            let rc = load_case(&p, &[]).unwrap_or_else(|e| panic!("{e}"));
            assert!(
                rc.steps > 0 && rc.dt > 0.0 && rc.derived.reynolds > 0.0,
                "{}",
                p.display()
            );
            rc.initial_state()
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    assert!(n >= 4, "expected the shipped cases, found {n}");
}

#[test]
fn good_case_resolves_with_derived_numbers() {
    let rc = parse_case(GOOD, "case.toml", &[]).unwrap();
    // L_c = 20 µm (the bounded axis), U_c = 0.1 m/s (wall speed): Re = 1000·0.1·2e-5/1e-3 = 2.
    assert!((rc.derived.reynolds - 2.0).abs() < 1e-12);
    assert!((rc.dt - 1e-6 / (2e-5 / 0.1)).abs() < 1e-15);
    assert_eq!(rc.steps, 10);
}

#[test]
fn overrides_apply_by_dotted_key() {
    let o = vec![
        "time.steps=3".to_string(),
        "fluid.viscosity=\"2e-3 Pa*s\"".to_string(),
    ];
    let rc = parse_case(GOOD, "case.toml", &o).unwrap();
    assert_eq!(rc.steps, 3);
    assert!((rc.derived.reynolds - 1.0).abs() < 1e-12);
}

#[test]
fn bad_input_is_rejected_naming_the_key() {
    let cases: &[(&[&str], &str)] = &[
        (&["fluid.viscosity=\"-1e-3 Pa*s\""], "fluid.viscosity"),
        (&["fluid.viscosity=\"1e-3 um\""], "fluid.viscosity"),
        (&["fluid.colour=\"red\""], "colour"),
        (&["domain.cells=[8, 0, 1]"], "domain.cells[1]"),
        (&["domain.cells=[8, 16, 2]"], "domain.cells[2]"),
        (
            &["domain.length=[\"5 um\", \"-20 um\", \"1 um\"]"],
            "domain.length[1]",
        ),
        (&["time.dt=\"1e-3 s\""], "time.dt"),
        (
            &["walls.x_low=[\"1 m/s\", \"0 m/s\", \"0 m/s\"]"],
            "walls.x_low",
        ),
        (
            &["walls.y_low=[\"0 m/s\", \"1 m/s\", \"0 m/s\"]"],
            "walls.y_low",
        ),
        (&["time.steps=0"], "time.steps"),
        (&["case.units=\"furlongs\""], "units"),
        (&["fluid.advection=\"rk4\""], "advection"),
        (
            &["domain.spacing=[\"0.625 um\", \"1 um\", \"1 um\"]"],
            "domain.spacing[1]",
        ),
    ];
    for (o, key) in cases {
        let e = err(GOOD, o);
        assert!(e.contains(key), "{o:?}: message does not name {key}: {e}");
        assert!(e.starts_with("case.toml"), "{e}");
    }
}

#[test]
fn malformed_toml_is_rejected_with_a_position() {
    let e = err("[case\nname = 1", &[]);
    assert!(e.contains("case.toml") && e.contains("line"), "{e}");
    let e = err("", &[]);
    assert!(e.contains("case"), "{e}");
}

#[test]
fn level_set_surface_is_read_and_needs_the_level_set_bending() {
    use cellflow_io::cells::LevelSetSurfaceName;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/tank-treading.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let surface = "cells.0.membrane.level_set_surface=\"sextic-patches\"";
    let e = err(&text, &[surface]);
    assert!(
        e.contains("cells[0].membrane.level_set_surface") && e.contains("level-set"),
        "{e}"
    );
    let o = vec![
        surface.to_string(),
        "cells.0.membrane.bending=\"level-set\"".to_string(),
    ];
    let rc = parse_case(&text, "case.toml", &o).unwrap();
    assert_eq!(
        rc.cells[0].level_set_surface,
        LevelSetSurfaceName::SexticPatches
    );
    let rc = parse_case(&text, "case.toml", &o[1..]).unwrap();
    assert_eq!(
        rc.cells[0].level_set_surface,
        LevelSetSurfaceName::QuarticPatches
    );
    let e = err(
        &text,
        &["cells.0.membrane.level_set_surface=\"cubic\"", &o[1]],
    );
    assert!(
        e.contains("level_set_surface") || e.contains("cubic"),
        "{e}"
    );
}

#[test]
fn level_set_stencil_is_read_and_needs_the_level_set_bending() {
    use cellflow_io::cells::LevelSetStencilName;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/tank-treading.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let stencil = "cells.0.membrane.level_set_stencil=\"centred\"";
    let e = err(&text, &[stencil]);
    assert!(
        e.contains("cells[0].membrane.level_set_stencil") && e.contains("level-set"),
        "{e}"
    );
    let o = vec![
        stencil.to_string(),
        "cells.0.membrane.bending=\"level-set\"".to_string(),
    ];
    let rc = parse_case(&text, "case.toml", &o).unwrap();
    assert_eq!(rc.cells[0].level_set_stencil, LevelSetStencilName::Centred);
    let rc = parse_case(&text, "case.toml", &o[1..]).unwrap();
    assert_eq!(rc.cells[0].level_set_stencil, LevelSetStencilName::Eno);
    let e = err(
        &text,
        &["cells.0.membrane.level_set_stencil=\"weno\"", &o[1]],
    );
    assert!(e.contains("level_set_stencil") || e.contains("weno"), "{e}");
}

/// The tank-treading RBC (500 vertices, level-set spacing = mean edge ≈ 0.5 µm) is far too
/// thin at its dimple for the centred stencils: the solver is not built, and the error
/// names the cell, the medial axis and what to change; with the adaptive stencils it is.
#[test]
fn centred_stencils_across_the_medial_axis_are_refused_when_the_solver_is_built() {
    use cellflow_io::solver::build_coupled_solver;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/tank-treading.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let level_set = "cells.0.membrane.bending=\"level-set\"";
    let centred = "cells.0.membrane.level_set_stencil=\"centred\"";
    let o = [level_set.to_string(), centred.to_string()];
    let rc = parse_case(&text, "case.toml", &o).unwrap();
    let Err(e) = build_coupled_solver(&rc) else {
        panic!("centred stencils across the dimple's medial axis were not refused")
    };
    assert!(
        e.contains("cells[0].membrane.bending") && e.contains("medial axis") && e.contains("eno"),
        "{e}"
    );
    let rc = parse_case(&text, "case.toml", &o[..1]).unwrap();
    assert!(build_coupled_solver(&rc).is_ok());
}

/// The rigid platelet case: a rigid cell, free by default, in solver units; a prescribed
/// motion converts its velocity (velocity scale) and angular velocity (1/time scale).
#[test]
fn rigid_cells_resolve_free_and_prescribed_motion() {
    use cellflow_core::coupling::RigidMotion;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/platelet-rigid.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let rc = parse_case(&text, "case.toml", &[]).unwrap();
    assert_eq!(rc.cells[0].rigid, Some(RigidMotion::FREE));
    let o: Vec<String> = [
        "cells.0.motion.kind=\"prescribed\"",
        "cells.0.motion.velocity=[\"100 um/s\", \"0 um/s\", \"0 um/s\"]",
        "cells.0.motion.angular_velocity=[\"0 1/s\", \"0 1/s\", \"1000 1/s\"]",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let rc = parse_case(&text, "case.toml", &o).unwrap();
    let (l, u) = (rc.length_scale, rc.velocity_scale);
    match rc.cells[0].rigid {
        Some(RigidMotion::Prescribed {
            velocity,
            angular_velocity,
        }) => {
            assert!((velocity.x - 1e-4 / u).abs() < 1e-12 * velocity.x.abs());
            assert!((angular_velocity.z - 1000.0 * l / u).abs() < 1e-9 * angular_velocity.z);
        }
        m => panic!("{m:?}"),
    }
    // The solver builds, with the rigid cell.
    let solver = cellflow_io::solver::build_coupled_solver(&rc).unwrap();
    assert!(solver.cells()[0].rigid().is_some());
    // The paper's kernel on a rigid cell is warned about.
    assert!(!rc.warnings.iter().any(|w| w.contains("cosine4")));
    let rc = parse_case(
        &text,
        "case.toml",
        &["coupling.kernel=\"cosine4\"".to_string()],
    )
    .unwrap();
    assert!(
        rc.warnings
            .iter()
            .any(|w| w.contains("rigid cells") && w.contains("peskin4")),
        "{:?}",
        rc.warnings
    );
}

/// The first warning of `cases/capsule-shear.toml` with the overrides `sets` that contains
/// `needle`.
fn capsule_shear_warning(sets: &[&str], needle: &str) -> Option<String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/capsule-shear.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let o: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let rc = parse_case(&text, "case.toml", &o).unwrap();
    rc.warnings.iter().find(|w| w.contains(needle)).cloned()
}

/// A stiff membrane with the paper's cosine kernel is warned about, naming the cell and its
/// capillary number: the shipped capsule (Re = 1, walls ±4 over 8 → γ̇ = 1, radius 1,
/// k_s = 2: Ca = 0.5) is not; with k_s = 3000 and Re = 0.1 (Ca = 10/3000 = 3.3e-3, the
/// stiff-cell issue's spin 0.975) it is, and not with peskin4 (the default, or named); a
/// Poiseuille body force counts as a shear.
#[test]
fn stiff_membrane_with_the_cosine_kernel_is_warned_about() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/capsule-shear.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let warned = |sets: &[&str]| capsule_shear_warning(sets, "capillary number");
    let shipped = parse_case(&text, "case.toml", &[]).unwrap();
    let (c, ca) = cellflow_io::config::stiffest_membrane(
        &shipped.cells,
        &shipped.grid,
        &shipped.boundaries,
        &shipped.params,
    )
    .unwrap();
    assert_eq!(c, 0);
    assert!((ca - 0.5).abs() < 0.01, "Ca = {ca}");
    assert_eq!(warned(&[]), None);
    let stiff = [
        "fluid.reynolds=0.1",
        "cells.0.membrane.shear_modulus=3000.0",
        "coupling.kernel=\"cosine4\"",
    ];
    let w = warned(&stiff).expect("a warning");
    assert!(
        w.starts_with("cell 0:") && w.contains("3.33e-3") && w.contains("peskin4"),
        "{w}"
    );
    // The default kernel (peskin4) is not warned about, nor peskin4 named.
    assert_eq!(warned(&stiff[..2]), None);
    let mut with_peskin = stiff[..2].to_vec();
    with_peskin.push("coupling.kernel=\"peskin4\"");
    assert_eq!(warned(&with_peskin), None);
    // Walls at rest, a body force along x: Poiseuille wall shear |g| L Re / 2.
    let poiseuille = [
        "fluid.reynolds=0.1",
        "cells.0.membrane.shear_modulus=3000.0",
        "coupling.kernel=\"cosine4\"",
        "walls.y_low=[0.0, 0.0, 0.0]",
        "walls.y_high=[0.0, 0.0, 0.0]",
        "fluid.body_force=[2.5, 0.0, 0.0]",
    ];
    let w = warned(&poiseuille).expect("a warning");
    assert!(w.contains("3.33e-3"), "{w}");
}

/// The lagged rigid correction at constraint points denser than 1.0 h is warned about
/// (the lagged step departs from the solve there); the shipped spacing, the solve, and
/// spacing 0 (the vertices) are not.
#[test]
fn lagged_correction_at_dense_constraint_points_is_warned_about() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/platelet-rigid.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let warned = |sets: &[&str]| {
        let o: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let rc = parse_case(&text, "case.toml", &o).unwrap();
        rc.warnings
            .iter()
            .find(|w| w.contains("coupling.rigid_spacing"))
            .cloned()
    };
    assert_eq!(warned(&[]), None);
    let w = warned(&["coupling.rigid_spacing=0.9"]).expect("a warning");
    assert!(w.contains("0.9 < 1") && w.contains("\"solve\""), "{w}");
    assert_eq!(
        warned(&[
            "coupling.rigid_spacing=0.9",
            "coupling.rigid_correction=\"solve\""
        ]),
        None
    );
    assert_eq!(warned(&["coupling.rigid_spacing=0"]), None);
}

/// What a rigid cell cannot have is refused naming the key: elastic moduli, the lagged
/// correction with Crank–Nicolson viscosity or beside another cell, a prescribed
/// motion with an axis left free, loads on a prescribed body, a prescribed velocity on a
/// free body, motion on a membrane cell, propulsion; and a rigid cell overlapping a wall.
#[test]
fn bad_rigid_cells_are_refused_naming_the_key() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/platelet-rigid.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    for (sets, key, words) in [
        (
            vec!["cells.0.membrane.shear_modulus=\"5 uN/m\""],
            "cells[0].membrane",
            "no elastic moduli",
        ),
        (
            vec!["fluid.viscous=\"crank-nicolson\""],
            "coupling.rigid_correction",
            "backward-euler",
        ),
        (
            vec![
                "packing.count=1",
                "packing.model=\"rigid\"",
                "packing.shape=\"sphere\"",
                "packing.diameter=\"1 um\"",
                "packing.vertices=100",
            ],
            "coupling.rigid_correction",
            "one rigid cell alone",
        ),
        (
            vec![
                "cells.0.motion.kind=\"prescribed\"",
                "cells.0.motion.velocity=[\"0 um/s\", \"0 um/s\", \"0 um/s\"]",
            ],
            "cells[0].motion.angular_velocity",
            "free axis",
        ),
        (
            vec![
                "cells.0.motion.kind=\"prescribed\"",
                "cells.0.motion.velocity=[\"0 um/s\", \"0 um/s\", \"0 um/s\"]",
                "cells.0.motion.angular_velocity=[\"0 1/s\", \"0 1/s\", \"0 1/s\"]",
                "cells.0.motion.force=[\"1 pN\", \"0 pN\", \"0 pN\"]",
            ],
            "cells[0].motion.force",
            "prescribed",
        ),
        (
            vec!["cells.0.motion.velocity=[\"0 um/s\", \"0 um/s\", \"0 um/s\"]"],
            "cells[0].motion.velocity",
            "free body",
        ),
        (
            vec!["cells.0.model=\"membrane\"", "cells.0.motion.kind=\"free\""],
            "cells[0].motion",
            "rigid cells only",
        ),
        (
            vec!["cells.0.center=[\"0 um\", \"4.2 um\", \"0 um\"]"],
            "cells[0].center",
            "wall",
        ),
        (
            vec![
                "cells.0.motion.angular_velocity=[\"0 1/s\", \"0 1/s\", \"1 m/s\"]",
                "cells.0.motion.kind=\"prescribed\"",
                "cells.0.motion.velocity=[\"0 um/s\", \"0 um/s\", \"0 um/s\"]",
            ],
            "cells[0].motion.angular_velocity[2]",
            "",
        ),
    ] {
        let e = err(&text, &sets);
        assert!(e.contains(key) && e.contains(words), "{sets:?}: {e}");
    }
    let e = err(
        &text,
        &["cells.0.propulsion={thrust = \"1 pN\", bundle_length = \"1 um\"}"],
    );
    assert!(
        e.contains("cells[0].propulsion") && e.contains("rigid"),
        "{e}"
    );
}

/// `coupling.fluid_response`: "full" resolves on dlm; with ib or dlm-paper, or an unknown
/// name, it is refused naming the key.
#[test]
fn full_fluid_response_resolves_on_dlm_and_is_refused_elsewhere() {
    use cellflow_core::coupling::FluidResponse;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/platelet-flipping.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let sets: Vec<String> = [
        "coupling.scheme=\"dlm\"",
        "coupling.fluid_response=\"full\"",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let rc = parse_case(&text, "case.toml", &sets).unwrap();
    assert_eq!(rc.coupling.fluid_response, FluidResponse::Full);
    for sets in [
        vec!["coupling.fluid_response=\"full\""],
        vec![
            "coupling.scheme=\"dlm-paper\"",
            "coupling.fluid_response=\"full\"",
        ],
    ] {
        let e = err(&text, &sets);
        assert!(
            e.contains("coupling.fluid_response") && e.contains("dlm"),
            "{sets:?}: {e}"
        );
    }
    let e = err(&text, &["coupling.fluid_response=\"exact\""]);
    assert!(e.contains("fluid_response"), "{e}");
}

/// `coupling.membrane_step`: BDF2 is the default of the full response and backward Euler can
/// be chosen there; without the full response, or with an unknown name, it is refused naming
/// the key; the mass response keeps backward Euler.
#[test]
fn membrane_step_defaults_to_bdf2_with_the_full_response_and_is_refused_without() {
    use cellflow_core::coupling::MembraneStep;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases/platelet-flipping.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let parse = |sets: &[&str]| {
        let o: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        parse_case(&text, "case.toml", &o)
    };
    let full = [
        "coupling.scheme=\"dlm\"",
        "coupling.fluid_response=\"full\"",
    ];
    assert_eq!(
        parse(&full).unwrap().coupling.membrane_step,
        MembraneStep::Bdf2
    );
    let mut be = full.to_vec();
    be.push("coupling.membrane_step=\"backward-euler\"");
    assert_eq!(
        parse(&be).unwrap().coupling.membrane_step,
        MembraneStep::BackwardEuler
    );
    assert_eq!(
        parse(&["coupling.scheme=\"dlm\""])
            .unwrap()
            .coupling
            .membrane_step,
        MembraneStep::BackwardEuler
    );
    for sets in [
        vec!["coupling.scheme=\"dlm\"", "coupling.membrane_step=\"bdf2\""],
        vec![
            "coupling.scheme=\"ib\"",
            "coupling.membrane_step=\"backward-euler\"",
        ],
    ] {
        let e = err(&text, &sets);
        assert!(
            e.contains("coupling.membrane_step") && e.contains("fluid_response"),
            "{sets:?}: {e}"
        );
    }
    let mut bad = full.to_vec();
    bad.push("coupling.membrane_step=\"crank-nicolson\"");
    let e = err(&text, &bad);
    assert!(e.contains("membrane_step"), "{e}");
}

/// `[packing] model = "rigid"`: the packed cells are rigid, free bodies, and a few coupled
/// steps of them with contact run (the constraint of several bodies at once, contact loads
/// on rigid cells); a `[packing.membrane]` beside it is refused naming the packing.
#[test]
fn packed_rigid_cells_resolve_and_step_with_contact() {
    use cellflow_core::coupling::RigidMotion;
    let text = r#"
[case]
name = "rigid-pack"
[domain]
cells = [24, 24, 24]
length = ["12 um", "12 um", "12 um"]
origin = ["-6 um", "-6 um", "-6 um"]
topology = ["periodic", "bounded", "periodic"]
[fluid]
density = "1000 kg/m^3"
viscosity = "1.2e-3 Pa*s"
[walls]
y_low = ["-600 um/s", "0 um/s", "0 um/s"]
y_high = ["600 um/s", "0 um/s", "0 um/s"]
[initial]
velocity = "steady"
[time]
dt = "2e-4 s"
steps = 3
[coupling]
scheme = "ib"
kernel = "peskin4"
[contact]
strength = "1e-18 J"
cutoff = "0.5 um"
[packing]
count = 3
model = "rigid"
shape = "sphere"
diameter = "2 um"
vertices = 200
seed = 3
"#;
    let rc = parse_case(text, "case.toml", &[]).unwrap();
    assert_eq!(rc.cells.len(), 3);
    assert!(rc.cells.iter().all(|c| c.rigid == Some(RigidMotion::FREE)));
    let mut solver = cellflow_io::solver::build_coupled_solver(&rc).unwrap();
    let mut state = cellflow_io::solver::initial_coupled_state(&rc, &solver).unwrap();
    for _ in 0..3 {
        let st = solver.step(&mut state, rc.dt).unwrap();
        assert!(
            st.rigid_iterations > 0 && st.rigid_residual <= CouplingParams::dlm().rigid.rtol,
            "{st:?}"
        );
    }
    for c in 0..3 {
        let b = solver.cells()[c].rigid().unwrap();
        assert!(b.rigidity_error(&state.cells[c].x) < 1e-12);
    }
    let e = err(
        text,
        &["packing.membrane.shear_modulus=\"5 uN/m\""
            .to_string()
            .as_str()],
    );
    assert!(
        e.contains("packing") && e.contains("no elastic moduli"),
        "{e}"
    );
}

/// A stiff membrane whose vertices are denser than the grid is warned about, naming the cell,
/// its capillary number and its mean edge: the shipped capsule (Ca = 0.5) is not; with
/// Re = 0.1 and k_s = 30000 (Ca = 3.3e-4) its 1000 vertices (edge ≈ 0.45 h at 32³) are, and
/// 120 vertices (edge ≈ 1.4 h) are not; at k_s = 3000 (Ca = 3.3e-3) neither.
#[test]
fn stiff_membrane_with_vertices_denser_than_the_grid_is_warned_about() {
    let warned = |sets: &[&str]| capsule_shear_warning(sets, "mean edge");
    assert_eq!(warned(&[]), None);
    let stiff = [
        "fluid.reynolds=0.1",
        "cells.0.membrane.shear_modulus=30000.0",
        "coupling.kernel=\"peskin4\"",
    ];
    let w = warned(&stiff).expect("a warning");
    assert!(
        w.starts_with("cell 0:") && w.contains("3.33e-4") && w.contains("0.4"),
        "{w}"
    );
    let mut coarse = stiff.to_vec();
    coarse.push("cells.0.vertices=120");
    assert_eq!(warned(&coarse), None);
    assert_eq!(
        warned(&[
            "fluid.reynolds=0.1",
            "cells.0.membrane.shear_modulus=3000.0",
            "coupling.kernel=\"peskin4\"",
        ]),
        None
    );
}

/// `viscosity_ratio` and `interior_viscosity` resolve to each cell's λ (the latter over the
/// fluid's viscosity), packed cells inherit `[packing]`'s, the solver gets them, and bad
/// input is refused naming the key.
#[test]
fn interior_viscosity_resolves_to_a_ratio_and_bad_input_is_refused() {
    let case = |name: &str| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../cases/{name}"));
        std::fs::read_to_string(&path).unwrap()
    };
    let tt = case("tank-treading.toml");
    let set = |o: &[&str]| o.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    // The shipped case: λ = 1.
    assert_eq!(
        parse_case(&tt, "case.toml", &[]).unwrap().cells[0].viscosity_ratio,
        1.0
    );
    // 10 cP inside 35 cP dextran: λ = 10/35.
    let rc = parse_case(
        &tt,
        "case.toml",
        &set(&["cells.0.interior_viscosity=\"10 cP\""]),
    )
    .unwrap();
    assert!((rc.cells[0].viscosity_ratio - 10.0 / 35.0).abs() < 1e-12);
    let solver = cellflow_io::solver::build_coupled_solver(&rc).unwrap();
    assert_eq!(solver.interior_viscosity(), Some(&[10.0 / 35.0][..]));
    let rc = parse_case(&tt, "case.toml", &set(&["cells.0.viscosity_ratio=5"])).unwrap();
    assert_eq!(rc.cells[0].viscosity_ratio, 5.0);
    // Refusals, each naming its key.
    for (o, needle) in [
        (
            vec![
                "cells.0.viscosity_ratio=2",
                "cells.0.interior_viscosity=\"6 cP\"",
            ],
            "cells[0].interior_viscosity: give viscosity_ratio or interior_viscosity",
        ),
        (
            vec!["cells.0.viscosity_ratio=-1"],
            "cells[0].viscosity_ratio: must be positive",
        ),
        (
            vec!["cells.0.interior_viscosity=\"6 um\""],
            "cells[0].interior_viscosity",
        ),
        (
            vec!["cells.0.interior_viscosity=\"0 cP\""],
            "cells[0].interior_viscosity: must be positive",
        ),
    ] {
        let e = parse_case(&tt, "case.toml", &set(&o))
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "{o:?}: {e}");
    }
    let rigid = case("platelet-rigid.toml");
    let e = parse_case(&rigid, "case.toml", &set(&["cells.0.viscosity_ratio=2"]))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("cells[0].viscosity_ratio: a rigid cell has no interior flow"),
        "{e}"
    );
    // Dimensionless cases give the ratio, not a viscosity.
    let cap = case("capsule-shear.toml");
    let e = parse_case(&cap, "case.toml", &set(&["cells.0.interior_viscosity=0.5"]))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("dimensionless cases give viscosity_ratio"),
        "{e}"
    );
    // Packed cells take [packing]'s ratio.
    let many = case("many-cells.toml");
    let rc = parse_case(&many, "case.toml", &set(&["packing.viscosity_ratio=0.25"])).unwrap();
    assert!(!rc.cells.is_empty() && rc.cells.iter().all(|c| c.viscosity_ratio == 0.25));
}

/// `[cells.membrane] shear_viscosity` resolves to solver units (checked through the
/// unit-free ratio η_s/(µ L) of the physical values), the solver gets it with its local
/// mobility, and bad input is refused naming the file and key.
#[test]
fn membrane_viscosity_resolves_and_bad_input_is_refused() {
    let case = |name: &str| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../cases/{name}"));
        std::fs::read_to_string(&path).unwrap()
    };
    let tt = case("tank-treading.toml");
    let set = |o: &[&str]| o.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let visc = "cells.0.membrane.shear_viscosity=\"0.96e-7 N*s/m\"";
    let rc = parse_case(&tt, "case.toml", &set(&[visc])).unwrap();
    // Solver units have ρ = 1, µ = 1/Re: η/(µ L) is the same number in both unit systems
    // (the case's outer fluid: 35 cP).
    let eta = rc.cells[0].membrane_viscosity.shear;
    let mu = 1.0 / rc.params.reynolds;
    let physical = 0.96e-7 / (35e-3 * rc.length_scale);
    assert!(
        (eta / mu - physical).abs() < 1e-12 * physical,
        "{} vs {physical}",
        eta / mu
    );
    assert_eq!(rc.cells[0].membrane_viscosity.dilatational, 0.0);
    let solver = cellflow_io::solver::build_coupled_solver(&rc).unwrap();
    let v: Vec<_> = solver.membrane_viscosity().collect();
    assert!(v[0].is_some_and(|m| m.mobility > 0.0));
    let no = parse_case(&tt, "case.toml", &[]).unwrap();
    assert!(no.cells[0].membrane_viscosity.is_zero());
    for (o, needle) in [
        (
            vec!["cells.0.membrane.shear_viscosity=\"-1e-7 N*s/m\""],
            "case.toml: cells[0].membrane.shear_viscosity: must be ≥ 0",
        ),
        (
            vec!["cells.0.membrane.shear_viscosity=\"1e-7 N/m\""],
            "cells[0].membrane.shear_viscosity",
        ),
        (
            vec![visc, "coupling.scheme=\"dlm\""],
            "cells[0].membrane.shear_viscosity: a membrane viscosity needs coupling.scheme = \"ib\"",
        ),
        (
            vec![visc, "fluid.viscous=\"crank-nicolson\""],
            "cells[0].membrane.shear_viscosity: a membrane viscosity needs fluid.viscous = \"backward-euler\"",
        ),
        (
            vec!["cells.0.membrane.dilatational_viscosity=\"1e-7 N*s/m\"", "fluid.viscous=\"crank-nicolson\""],
            "cells[0].membrane.dilatational_viscosity",
        ),
    ] {
        let e = parse_case(&tt, "case.toml", &set(&o))
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "{o:?}: {e}");
    }
    let rigid = case("platelet-rigid.toml");
    let e = parse_case(
        &rigid,
        "case.toml",
        &set(&["cells.0.membrane.shear_viscosity=\"1e-7 N*s/m\""]),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("cells[0].membrane"), "{e}");
}
