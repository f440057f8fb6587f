//! # cellflow-validation
//!
//! The validation scenarios, used three ways: by tests, by `cellflow validate NAME`, and by
//! the committed reports under `docs/validation/`. Each scenario returns a
//! [`report::Report`]: the case it ran, every measured number, the reference values and a
//! pass/fail verdict per criterion, plus the series to plot.

pub mod bench_coupling;
pub mod bench_fluid;
pub mod bench_levelset;
pub mod bench_membrane;
pub mod channel;
pub mod coupling;
pub mod ellipsoid_curvature;
pub mod keller_skalak;
pub mod report;
pub mod shear_cell;
pub mod stretching;
pub mod swimming;
pub mod tank_treading;
pub mod taylor_green;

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
            "swimming",
            "bacterial swimming: force- and torque-free swimmer, speed vs Stokes drag, helical path (§4.6)",
            swimming::swimming,
        ),
    ]
}

#[cfg(test)]
mod tests {
    #[test]
    fn channel_flows_quick_passes() {
        let r = crate::channel::channel_flows(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }

    #[test]
    fn abc_flow_quick_passes() {
        let r = crate::channel::abc_flow(true).unwrap();
        assert!(r.passed(), "{}", r.markdown());
    }
}
