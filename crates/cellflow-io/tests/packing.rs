//! `[packing]` and [`cellflow_io::packing::pack`]: packed cells keep the gap, the fraction
//! reached is reported, a seed gives one packing, and an impossible fraction is refused with
//! the fractions named.

use cellflow_core::{Real, Vec3};
use cellflow_io::config::{parse_case, ResolvedCase};
use cellflow_io::packing::{min_cell_distance, pack, PackError, PackRequest};

const CASE: &str = include_str!("../../../cases/many-cells.toml");

fn load(sets: &[&str]) -> Result<ResolvedCase, String> {
    load_text(CASE, sets)
}

/// The shipped case with its `count` line removed (to ask for a fraction instead).
fn load_fraction(sets: &[&str]) -> Result<ResolvedCase, String> {
    load_text(&CASE.replace("count = 8\n", ""), sets)
}

fn load_text(text: &str, sets: &[&str]) -> Result<ResolvedCase, String> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    parse_case(text, "cases/many-cells.toml", &sets).map_err(|e| e.to_string())
}

/// All-pairs smallest vertex distance between different cells, minimum image in x and z.
fn brute_min_distance(rc: &ResolvedCase) -> Real {
    let l = rc.grid.lengths();
    let mut best = Real::INFINITY;
    for (i, a) in rc.cells.iter().enumerate() {
        for b in &rc.cells[i + 1..] {
            for p in &a.positions {
                for q in &b.positions {
                    let mut d = (*p - *q).to_array();
                    for ax in [0, 2] {
                        d[ax] -= l[ax] * (d[ax] / l[ax]).round();
                    }
                    best = best.min(Vec3::from_array(d).length());
                }
            }
        }
    }
    best * rc.cells[0].length_unit
}

#[test]
fn packed_cells_keep_the_gap_and_report_the_fraction() {
    let rc = load(&[
        "packing.count=12",
        "packing.vertices=200",
        "packing.min_gap=\"0.8 um\"",
    ])
    .unwrap();
    let p = rc.packing.as_ref().unwrap();
    assert_eq!(rc.cells.len(), 12);
    let d = brute_min_distance(&rc);
    eprintln!(
        "12 RBCs: fraction {:.4}, min distance {d:.4} um (reported {:.4}, gap {:.4}), {} attempts",
        p.achieved_fraction, p.min_distance, p.gap, p.attempts
    );
    assert!(d >= 0.8, "cells {d} um apart, min_gap 0.8 um");
    assert!(d >= p.gap);
    assert!(
        (d - p.min_distance).abs() <= 1e-9 * d,
        "reported {} vs {d}",
        p.min_distance
    );
    // Fraction: 12 × cell volume / box volume (20 µm)³.
    let v =
        12.0 * cellflow_core::coupling::cell::enclosed_volume(
            rc.cells[0].mesh.triangles(),
            rc.cells[0].mesh.vertices(),
        ) / 8000.0;
    assert!(
        (p.achieved_fraction - v).abs() < 1e-12,
        "{} vs {v}",
        p.achieved_fraction
    );
    // A fraction request lands on the nearest count.
    let rc = load_fraction(&["packing.volume_fraction=0.12", "packing.vertices=200"]).unwrap();
    let p = rc.packing.as_ref().unwrap();
    let per_cell = p.achieved_fraction / p.count as Real;
    eprintln!(
        "asked 0.12: {} cells, fraction {:.4}",
        p.count, p.achieved_fraction
    );
    assert_eq!(p.requested_fraction, Some(0.12));
    assert!((p.achieved_fraction - 0.12).abs() <= 0.5 * per_cell + 1e-12);
}

#[test]
fn the_same_seed_gives_the_same_packing() {
    let a = load(&["packing.vertices=200"]).unwrap();
    let b = load(&["packing.vertices=200"]).unwrap();
    let c = load(&["packing.vertices=200", "packing.seed=2"]).unwrap();
    let pos = |r: &ResolvedCase| -> Vec<Vec3> {
        r.cells.iter().flat_map(|c| c.positions.clone()).collect()
    };
    assert_eq!(pos(&a), pos(&b), "same seed, different packing");
    assert_ne!(pos(&a), pos(&c), "another seed gave the same packing");
}

#[test]
fn an_impossible_fraction_is_refused_naming_the_fractions() {
    let e = load_fraction(&[
        "packing.volume_fraction=0.6",
        "packing.vertices=100",
        "packing.attempts=100",
    ])
    .unwrap_err();
    eprintln!("{e}");
    assert!(e.contains("packing.volume_fraction"), "{e}");
    assert!(e.contains("requested volume fraction 0.6"), "{e}");
    assert!(e.contains("reached 0."), "{e}");
    assert!(e.contains("could only place"), "{e}");
    // A cell larger than the channel: refused, not a panic.
    let e = load(&["packing.diameter=\"25 um\"", "packing.vertices=100"]).unwrap_err();
    assert!(e.contains("packing"), "{e}");
    // Both a count and a fraction.
    let e = load(&["packing.volume_fraction=0.1"]).unwrap_err();
    assert!(e.contains("not both"), "{e}");
    // Unknown keys are errors.
    let e = load(&["packing.colour=1"]).unwrap_err();
    assert!(e.contains("colour"), "{e}");
    let e = load(&["contact.range=1"]).unwrap_err();
    assert!(e.contains("range"), "{e}");
}

#[test]
fn pack_places_spheres_in_a_periodic_box_without_overlap() {
    // A unit icosahedral-ish sphere cloud: 200 points on the unit sphere (Fibonacci).
    let n = 200;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let template: Vec<Vec3> = (0..n)
        .map(|i| {
            let y = 1.0 - 2.0 * (i as Real + 0.5) / n as Real;
            let r = (1.0 - y * y).sqrt();
            let t = golden * i as Real;
            Vec3::new(r * t.cos(), y, r * t.sin())
        })
        .collect();
    let req = PackRequest {
        origin: [0.0; 3],
        lengths: [10.0; 3],
        periodic: [true; 3],
        clearance: [0.0; 3],
        count: 40,
        min_gap: 0.2,
        seed: 5,
        attempts_per_cell: 5000,
        random_orientation: true,
    };
    let p = pack(&template, 0.25, &[], &req).unwrap();
    let d = min_cell_distance(&p.positions, req.origin, req.lengths, req.periodic, 2.0);
    eprintln!(
        "40 spheres (fraction {:.3}): min distance {d:.4}, gap {}",
        40.0 * 4.19 / 1000.0,
        p.gap
    );
    assert!(d >= p.gap && p.gap >= 0.3);
    assert_eq!(p, pack(&template, 0.25, &[], &req).unwrap());
    // 300 unit spheres in 10³ (fraction 1.26) cannot fit.
    let e = pack(
        &template,
        0.25,
        &[],
        &PackRequest {
            count: 300,
            attempts_per_cell: 50,
            ..req
        },
    )
    .unwrap_err();
    assert!(matches!(e, PackError::Jammed { requested: 300, .. }), "{e}");
}
