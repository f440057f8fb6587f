//! Triangulated cell membranes (to be written).
