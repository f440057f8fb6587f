//! The health checks of a coupled state, one at a time, on a sphere capsule of 162
//! vertices in a periodic 8³ box: each check passes on the rest shape and after a step,
//! and fails on a state broken in exactly its way, naming the cell, the triangle or vertex,
//! the value, the limit and the history of the accepted steps before.

use cellflow_core::coupling::health::{copy_state, HealthLimits, HealthMonitor, IssueKind};
use cellflow_core::coupling::{
    CellMechanics, CoupledSolver, CoupledState, CoupledStepStats, CouplingParams, ScaledMembrane,
};
use cellflow_core::fluid::bc::FluidBoundaries;
use cellflow_core::fluid::stepper::{FluidParams, FluidSolver, FluidState};
use cellflow_core::grid::{Grid, Topology};
use cellflow_core::membrane::{generate, MembraneModel, MembraneParameters};
use cellflow_core::Vec3;

fn setup() -> (CoupledSolver, CoupledState, Vec<Vec3>, Vec<[u32; 3]>) {
    let grid = Grid::new([8; 3], [4.0; 3], [-2.0; 3], [Topology::Periodic; 3]).unwrap();
    let fluid = FluidSolver::new(
        grid.clone(),
        FluidBoundaries::no_slip(&grid),
        FluidParams {
            reynolds: 1.0,
            ..Default::default()
        },
    )
    .unwrap();
    let mesh = generate::sphere(162, 1.0).unwrap();
    let p = MembraneParameters {
        shear_modulus: 1.0,
        bending_modulus: 0.02,
        local_area_modulus: 0.0,
        global_area_modulus: 10.0,
        volume_modulus: 100.0,
        ..Default::default()
    };
    let model = MembraneModel::from_mesh(&mesh, &p).unwrap();
    let cell = ScaledMembrane::new(model, &mesh, 1.0, 1.0).unwrap();
    let cells: Vec<Box<dyn CellMechanics>> = vec![Box::new(cell)];
    let solver = CoupledSolver::new(fluid, cells, CouplingParams::ib()).unwrap();
    let rest = mesh.vertices().to_vec();
    let state = solver
        .initial_state(FluidState::at_rest(&grid), vec![rest.clone()])
        .unwrap();
    (solver, state, rest, mesh.triangles().to_vec())
}

fn monitor(solver: &CoupledSolver, rest: &[Vec3], state: &CoupledState) -> HealthMonitor {
    HealthMonitor::new(solver, &[rest], state, HealthLimits::default()).unwrap()
}

#[test]
fn rest_shape_and_a_step_pass_and_record_history() {
    let (mut solver, mut state, rest, _) = setup();
    let mut m = monitor(&solver, &rest, &state);
    let stats = CoupledStepStats::default();
    m.check(0, 0.0, 0.01, &state, &stats).unwrap();
    let stats = solver.step(&mut state, 0.01).unwrap();
    m.check(1, 0.0, 0.01, &state, &stats).unwrap();
    // A broken state now reports the two accepted values of the volume drift.
    let mut bad = state.clone();
    for p in &mut bad.cells[0].x {
        *p *= 1.1; // volume +33 %, area +21 %
    }
    let e = m.check(2, 0.01, 0.01, &bad, &stats).unwrap_err();
    assert_eq!(e.kind, IssueKind::VolumeDrift);
    assert_eq!(e.cell, Some(0));
    assert!((e.value - 0.331).abs() < 0.01, "{}", e.value);
    assert_eq!(e.limit, 0.05);
    assert_eq!(e.history.len(), 2);
    assert!(e.history.iter().all(|v| v.abs() < 1e-3), "{:?}", e.history);
    let text = e.to_string();
    assert!(
        text.contains("step 2") && text.contains("cell 0") && text.contains("volume drift"),
        "{text}"
    );
}

#[test]
fn each_check_fails_on_its_own_breakage() {
    let (solver, state, rest, tri) = setup();
    let stats = CoupledStepStats::default();
    // Area drift alone: a volume-preserving stretch (2, 1/√2, 1/√2) adds 16 % area.
    let mut m = monitor(&solver, &rest, &state);
    let mut s = state.clone();
    let k = 2.0_f64;
    for p in &mut s.cells[0].x {
        *p = Vec3::new(p.x * k, p.y / k.sqrt(), p.z / k.sqrt());
    }
    let e = m.check(1, 0.0, 0.01, &s, &stats).unwrap_err();
    assert_eq!(e.kind, IssueKind::AreaDrift, "{e}");
    // Degenerate triangle: move vertex a of triangle 7 onto the midpoint of b and c.
    let mut m = monitor(&solver, &rest, &state);
    let mut s = state.clone();
    let [a, b, c] = tri[7].map(|v| v as usize);
    let mid = 0.5 * (s.cells[0].x[b] + s.cells[0].x[c]);
    s.cells[0].x[a] = 0.99 * mid + 0.01 * s.cells[0].x[a];
    let e = m.check(1, 0.0, 0.01, &s, &stats).unwrap_err();
    assert_eq!(e.kind, IssueKind::DegenerateTriangle, "{e}");
    assert!(e.triangle.is_some() && e.value < 0.05, "{e}");
    // Inverted triangle: push vertex a through the opposite edge (the triangles around it
    // turn over).
    let mut m = monitor(&solver, &rest, &state);
    let mut s = state.clone();
    s.cells[0].x[a] = 2.0 * mid - s.cells[0].x[a];
    let e = m.check(1, 0.0, 0.01, &s, &stats).unwrap_err();
    assert_eq!(e.kind, IssueKind::InvertedTriangle, "{e}");
    let t = e.triangle.unwrap();
    assert!(tri[t].contains(&(a as u32)), "{e}");
    // Non-finite position and pressure.
    let mut m = monitor(&solver, &rest, &state);
    let mut s = state.clone();
    s.cells[0].x[5].y = f64::NAN;
    let e = m.check(1, 0.0, 0.01, &s, &stats).unwrap_err();
    assert_eq!(e.kind, IssueKind::NonFinite("position"));
    assert_eq!((e.cell, e.vertex), (Some(0), Some(5)));
    let mut s = state.clone();
    s.fluid.p.data_mut()[100] = f64::INFINITY;
    let e = m.check(1, 0.0, 0.01, &s, &stats).unwrap_err();
    assert_eq!(e.kind, IssueKind::NonFinite("pressure"));
    // CFL: max|u| = 60 with dt = 0.01, h = 0.5 gives 1.2 < 2; 120 gives 2.4 > 2.
    let mut st = CoupledStepStats::default();
    st.fluid.max_velocity = 60.0;
    m.check(1, 0.0, 0.01, &state, &st).unwrap();
    st.fluid.max_velocity = 120.0;
    let e = m.check(2, 0.01, 0.01, &state, &st).unwrap_err();
    assert_eq!(e.kind, IssueKind::Cfl);
    assert!((e.value - 2.4).abs() < 1e-12);
    assert_eq!(e.history.len(), 1);
    assert!((e.history[0] - 1.2).abs() < 1e-12);
}

#[test]
fn history_keeps_the_last_eight_and_copy_restores_state() {
    let (solver, state, rest, _) = setup();
    let mut m = monitor(&solver, &rest, &state);
    let mut st = CoupledStepStats::default();
    for i in 1..=11 {
        st.fluid.max_velocity = i as f64;
        m.check(i, 0.0, 0.01, &state, &st).unwrap();
    }
    st.fluid.max_velocity = 1e9;
    let e = m.check(12, 0.0, 0.01, &state, &st).unwrap_err();
    let want: Vec<f64> = (4..=11).map(|i| i as f64 * 0.01 / 0.5).collect();
    assert_eq!(e.history.len(), 8);
    for (a, b) in e.history.iter().zip(&want) {
        assert!((a - b).abs() < 1e-12, "{:?}", e.history);
    }
    let mut other = state.clone();
    other.cells[0].x[0] = Vec3::splat(9.0);
    other.fluid.time = 3.0;
    copy_state(&mut other, &state).unwrap();
    assert_eq!(other, state);
}

/// Angle in degrees between the normals of triangles `t` and `u` at `x`.
fn normal_angle(t: [u32; 3], u: [u32; 3], x: &[Vec3]) -> f64 {
    let n = |t: [u32; 3]| {
        let [a, b, c] = t.map(|v| x[v as usize]);
        (b - a).cross(c - a).normalize()
    };
    n(t).dot(n(u)).clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn a_crease_folded_step_by_step_fails_as_a_fold_naming_the_edge() {
    let (solver, state, rest, tri) = setup();
    let stats = CoupledStepStats::default();
    // The rest sphere passes the default 175°, but not a 5° limit (neighbouring
    // triangles of the 162-vertex sphere differ by about 15°).
    let strict = HealthLimits {
        max_fold_angle: 5.0,
        ..HealthLimits::default()
    };
    let mut m = HealthMonitor::new(&solver, &[&rest], &state, strict).unwrap();
    let e = m.check(1, 0.0, 0.01, &state, &stats).unwrap_err();
    assert_eq!(e.kind, IssueKind::Fold, "{e}");
    assert!(e.value > 5.0 && e.value < 30.0, "{e}");
    // Fold triangle u = (b, a, d) about its edge (a, b) shared with t = (a, b, c), 4° per
    // accepted check, so that no triangle turns over within one check: it passes while the
    // normals differ by less than 150° and fails as a fold (not an inversion) once beyond.
    let t = tri[0];
    let [a, b, c] = t;
    let (ui, u) = tri
        .iter()
        .enumerate()
        .skip(1)
        .find(|(_, u)| u.contains(&a) && u.contains(&b))
        .map(|(i, u)| (i, *u))
        .unwrap();
    let d = *u.iter().find(|v| **v != a && **v != b).unwrap();
    assert_ne!(d, c);
    let limits = HealthLimits {
        max_fold_angle: 150.0,
        ..HealthLimits::default()
    };
    let mut m = HealthMonitor::new(&solver, &[&rest], &state, limits).unwrap();
    let mut s = state.clone();
    let xa = s.cells[0].x[a as usize];
    let k = (s.cells[0].x[b as usize] - xa).normalize();
    let rotate = |p: Vec3, th: f64| {
        let r = p - xa;
        xa + r * th.cos() + k.cross(r) * th.sin() + k * k.dot(r) * (1.0 - th.cos())
    };
    // The sense that folds u towards t.
    let before = normal_angle(t, u, &s.cells[0].x);
    let mut probe = s.cells[0].x.clone();
    probe[d as usize] = rotate(probe[d as usize], 0.07);
    let sign = if normal_angle(t, u, &probe) > before {
        1.0
    } else {
        -1.0
    };
    let mut passed = 0;
    for n in 1..=60u64 {
        let x = &mut s.cells[0].x;
        x[d as usize] = rotate(x[d as usize], sign * 4f64.to_radians());
        let angle = normal_angle(t, u, x);
        match m.check(n, 0.0, 0.01, &s, &stats) {
            Ok(()) => {
                assert!(angle <= 150.0, "passed at {angle}°");
                passed += 1;
            }
            Err(e) => {
                assert_eq!(e.kind, IssueKind::Fold, "{e}");
                assert!(
                    angle > 150.0 - 1e-9 && (e.value - angle).abs() < 1e-6,
                    "{e} at {angle}°"
                );
                assert!(e.triangle == Some(0) || e.triangle == Some(ui), "{e}");
                assert!(
                    e.vertex == Some(a as usize) || e.vertex == Some(b as usize),
                    "{e}"
                );
                assert!(e.history.len() == passed.min(8) && e.history.iter().all(|h| *h <= 150.0));
                return;
            }
        }
    }
    panic!("no fold reported after folding by 240°");
}
