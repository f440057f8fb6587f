//! Membrane force benchmark (to be written).
