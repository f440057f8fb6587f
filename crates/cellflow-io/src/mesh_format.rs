//! Mesh file formats (to be written).
