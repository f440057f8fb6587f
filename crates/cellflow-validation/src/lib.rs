//! # cellflow-validation
//!
//! The validation scenarios, used three ways: by tests, by `cellflow validate NAME`, and by
//! the committed reports under `docs/validation/`. Each scenario returns a
//! [`report::Report`]: the case it ran, every measured number, the reference values and a
//! pass/fail verdict per criterion, plus the series to plot.

pub mod report;
pub mod bench_membrane;
pub mod stretching;
