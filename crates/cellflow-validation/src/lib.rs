//! # cellflow-validation
//!
//! The validation scenarios, used three ways: by tests, by `cellflow validate NAME`, and by
//! the committed reports under `docs/validation/`. Each scenario returns a
//! [`report::Report`]: the case it ran, every measured number, the reference values and a
//! pass/fail verdict per criterion, plus the series to plot.

pub mod bench_coupling;
pub mod bench_flowcases;
pub mod bench_fluid;
pub mod bench_levelset;
pub mod bench_many_cells;
pub mod bench_membrane;
pub mod bench_rigid;
pub mod bending_models;
pub mod channel;
pub mod coupling;
pub mod ellipsoid_curvature;
pub mod grid_convergence;
pub mod jeffery;
pub mod keller_skalak;
pub mod membrane_viscosity;
pub mod report;
pub mod rigid;
pub mod sedimentation;
pub mod shear_cell;
pub mod stiff_capsule;
pub mod stokes_coupling;
pub mod stretching;
pub mod swimming;
pub mod tank_treading;
pub mod taylor_green;
pub mod viscosity_contrast;

/// A named validation: `(name, description, runner)`.
pub type Validation = (
    &'static str,
    &'static str,
    fn(bool) -> Result<report::Report, String>,
);

/// Every validation `cellflow validate` knows, in the order `--list` prints them.
pub fn registry() -> Vec<Validation> {
    vec![
        (
            "taylor-green",
            "2D Taylor–Green vortex, space and time convergence vs paper Table 1 (§4.1)",
            taylor_green::taylor_green,
        ),
        (
            "channel-flows",
            "plane Couette and Poiseuille flow reach their exact profiles",
            channel::channel_flows,
        ),
        (
            "abc-flow",
            "3D ABC flow decays as exp(-t/Re), second-order convergence",
            channel::abc_flow,
        ),
        (
            "coupling",
            "transfer operators, DLM-IE vs IB capsule, Laplace law, shear, literal scheme, stability (§3)",
            coupling::coupling,
        ),
        (
            "ellipsoid-curvature",
            "level-set curvatures and surface Laplacian of the 1,2,3 ellipsoid vs paper Table 2 (§4.2)",
            ellipsoid_curvature::ellipsoid_curvature,
        ),
        (
            "bending-models",
            "level-set vs Jülicher bending forces on the 3,2,1 ellipsoid (exact density) and the Evans–Fung RBC (fine reference), N and h",
            bending_models::bending_models,
        ),
        (
            "stretching",
            "RBC optical-tweezers stretching vs Mills et al. 2004, N = 100..5000 (§4.3)",
            |q| Ok(stretching::stretching(q)),
        ),
        (
            "tank-treading",
            "RBC tank-treading in shear: frequency, inclination, swinging vs Keller–Skalak and rheoscope data (§4.4)",
            tank_treading::tank_treading,
        ),
        (
            "jeffery",
            "stiff platelet flipping in shear: θ(t) and period vs Jeffery's orbit (§4.5)",
            jeffery::jeffery,
        ),
        (
            "rigid",
            "rigid cells: Jeffery orbits of two oblate and one prolate spheroid on five grids, membrane ladder, shear-rate scaling, deformable twin, sphere in shear",
            rigid::rigid,
        ),
        (
            "stiff-capsule",
            "the rigid limit of a capsule in shear, Ca = 1e-1 … 1e-6 (monolithic dlm) vs the rigid sphere on the same grid, Stokes linearity",
            stiff_capsule::stiff_capsule,
        ),
        (
            "sedimentation",
            "a rigid sphere sedimenting in a periodic box: drag vs Hasimoto / Sangani–Acrivos at four volume fractions (hydrodynamic radius calibrated on one), hydrodynamic radius per kernel and h, Stokes linearity",
            sedimentation::sedimentation,
        ),
        (
            "stokes-coupling",
            "monolithic dlm (fluid response inside the solid solve) vs explicit ib on the tank-treading and platelet cases: observables, time-step ladders, cost",
            stokes_coupling::stokes_coupling,
        ),
        (
            "swimming",
            "bacterial swimming: force- and torque-free swimmer, speed vs Stokes drag, helical path (§4.6)",
            swimming::swimming,
        ),
        (
            "viscosity-contrast",
            "interior viscosity: manufactured solutions (space and time orders), a sharp two-viscosity layer, a capsule at λ = 0.2, 1, 5, the red cell at λ = 0.29 vs Tran-Son-Tay and Keller–Skalak, the transition to tumbling",
            viscosity_contrast::viscosity_contrast,
        ),
        (
            "membrane-viscosity",
            "membrane viscosity: a capsule's deformation with and without it, the red cell at λ = 0.29 with Tran-Son-Tay's membrane viscosity vs their tank-treading frequencies",
            membrane_viscosity::membrane_viscosity,
        ),
        (
            "membrane-viscosity-calibrated",
            "membrane viscosity, calibrated: the lagged force's fixed point in a coupled capsule run; the red cell's η_s calibrated at 28.6 1/s on Tran-Son-Tay's frequency, predicted at 42.9 and 57.1 1/s",
            membrane_viscosity::membrane_viscosity_calibrated,
        ),
    ]
}

#[cfg(test)]
mod tests {
    /// The README's table of committed reports states each one's verdict and criteria
    /// count as its `.md` does, and lists every committed report (claims match the
    /// reports).
    #[test]
    fn readme_states_every_committed_report_verdict() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
        let mut seen = 0;
        for entry in std::fs::read_dir(root.join("docs/validation")).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().and_then(|e| e.to_str()) != Some("md") {
                continue;
            }
            let name = path.file_stem().unwrap().to_str().unwrap().to_string();
            let md = std::fs::read_to_string(&path).unwrap();
            let line = md.lines().nth(2).unwrap_or_default();
            let verdict = if line.contains("verdict: **PASS**") {
                "PASS"
            } else {
                "FAIL"
            };
            let counts = line
                .split_once("** (")
                .and_then(|(_, r)| r.split_once(" criteria passed"))
                .map(|(c, _)| c.to_string())
                .unwrap_or_else(|| panic!("{name}.md: no verdict line: {line}"));
            let row = format!("| `{name}` | {verdict} ({counts}) |");
            assert!(
                readme.contains(&row),
                "README.md does not state `{row}` (from docs/validation/{name}.md)"
            );
            seen += 1;
        }
        assert!(seen >= 14, "{seen} reports");
    }

    #[test]
    fn channel_flows_quick_passes() {
        let r = crate::channel::channel_flows(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }

    /// The quick tank-treading run (32³, 300 vertices, γ̇ = 45 1/s, ~1 revolution after the
    /// transient): tank-treads, θ̄ within 2° of Keller–Skalak, frequency within 20 % of KS and
    /// 25 % of the full run's, drifts below 5 %.
    #[test]
    fn tank_treading_quick_passes() {
        let r = crate::tank_treading::tank_treading(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }

    /// The quick Jeffery run (40³, one flip of the S2/S1 = 0.47 platelet): it flips, keeps
    /// its shape, rotates rigidly, and its rotation rates fit a Jeffery orbit that gives back
    /// its half period (2 %), and its half period is within 10 % of the full run's finest grid
    /// (80³): the report's verdict. Its half period against Jeffery's (11 % above for the
    /// nominal shape at this resolution, S2 = 1.9 h) is shown as informational in the
    /// report itself.
    #[test]
    fn jeffery_quick_flips_rigidly_and_tracks_the_period() {
        let r = crate::jeffery::jeffery(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }

    /// The quick bending-model comparison (ellipsoid and RBC at N = 1000, 2000): both
    /// models converge in the weak sense, the level set also pointwise.
    #[test]
    fn bending_models_quick_passes() {
        let r = crate::bending_models::bending_models(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }

    /// The quick rigid run (the 0.47 platelet at 32³ and 40³, within 3 % of Jeffery's half
    /// period; the 32³ membrane ladder's ends within 1 % of each other): the report's
    /// verdict.
    #[test]
    fn rigid_quick_passes() {
        let r = crate::rigid::rigid(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }

    /// The quick monolithic-coupling run (tank-treading at 32³ and the platelet at 40³,
    /// `dlm` with the full fluid response at 10× the shipped Δt against `ib`): no solver
    /// failure, observables within the resolution error, shapes held: the report's verdict.
    #[test]
    fn stokes_coupling_quick_passes() {
        let r = crate::stokes_coupling::stokes_coupling(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }

    /// The quick stiff-capsule run (Ca = 1e-3 at 32³, monolithic dlm): no solver failure,
    /// ω/(γ̇/2) within 1 % of the rigid sphere on the same grid, ω/γ̇ the same at half the
    /// shear rate within 0.5 %: the report's verdict.
    #[test]
    fn stiff_capsule_quick_passes() {
        let r = crate::stiff_capsule::stiff_capsule(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }

    /// The quick sedimentation run (Peskin 4, h = 0.25: the hydrodynamic radius calibrated
    /// in the L = 8 box, the settling speed at L = 5 predicted by Hasimoto's series within
    /// 2 %, steady state, no rotation, U/F the same at F₀ and 2F₀ within 0.5 %): the
    /// report's verdict.
    #[test]
    fn sedimentation_quick_passes() {
        let r = crate::sedimentation::sedimentation(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }

    /// The quick viscosity-contrast run (manufactured solutions at second order in 2D and
    /// 3D, the orders in time of both contrast schemes, the exact and the first-order sharp
    /// layer, a capsule at λ = 0.2 and 5 held steady): the report's verdict.
    #[test]
    fn viscosity_contrast_quick_passes() {
        let r = crate::viscosity_contrast::viscosity_contrast(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }

    /// The quick membrane-viscosity run (a capsule in shear with and without a membrane
    /// viscosity): the report's verdict.
    #[test]
    fn membrane_viscosity_quick_passes() {
        let r = crate::membrane_viscosity::membrane_viscosity(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }

    /// The quick calibrated membrane-viscosity run (the lagged force's fixed point in a
    /// steadily tank-treading capsule): the report's verdict.
    #[test]
    fn membrane_viscosity_calibrated_quick_passes() {
        let r = crate::membrane_viscosity::membrane_viscosity_calibrated(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }

    #[test]
    fn abc_flow_quick_passes() {
        let r = crate::channel::abc_flow(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }
}
