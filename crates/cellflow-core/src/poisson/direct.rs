//! Direct solver (to be written).
