//! Geometric multigrid (to be written).
