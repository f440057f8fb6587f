//! The `cellflow` command line.

fn main() {}
