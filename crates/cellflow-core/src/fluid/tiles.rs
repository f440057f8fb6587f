//! Tiles of the cell-centred grid: blocks of [`TILE`]³ cells (fewer along short or
//! [`Topology::Flat`] axes, and in the last tile of an axis whose count is not a multiple),
//! so that work confined to the cells' neighbourhoods costs the tiles it touches and not
//! the grid (the viscosity field of [`super::viscosity`] and its stresses).
//!
//! Index conventions: tile `t = (tx, ty, tz)` covers the cell centres
//! `[T tx, min(T(tx + 1), n_x))` along x (`T = TILE`), likewise along y and z; a point of a
//! staggered location with index `q` (a face or edge index may equal `n` on a bounded axis)
//! belongs to tile `min(q / T, tiles − 1)`. A box of centres given by its lowest index and
//! its extent wraps around periodic axes and is clipped to bounded ones.

use crate::grid::{Grid, Topology};

/// Cells per tile side.
pub const TILE: usize = 4;

/// A set of tiles of one grid (module docs).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TileMask {
    n: [usize; 3],
    periodic: [bool; 3],
    tiles: [usize; 3],
    on: Vec<bool>,
}

impl TileMask {
    /// No tile of `grid`.
    pub fn none(grid: &Grid) -> Self {
        let n = grid.n();
        let tiles = std::array::from_fn(|d| n[d].div_ceil(TILE));
        TileMask {
            n,
            periodic: grid.topology().map(|t| t == Topology::Periodic),
            tiles,
            on: vec![false; tiles[0] * tiles[1] * tiles[2]],
        }
    }

    /// Every tile of `grid`.
    pub fn all(grid: &Grid) -> Self {
        let mut m = Self::none(grid);
        m.on.iter_mut().for_each(|v| *v = true);
        m
    }

    /// Tiles per axis.
    pub fn tiles(&self) -> [usize; 3] {
        self.tiles
    }

    /// Linear index of tile `t` (x fastest).
    #[inline(always)]
    pub fn index(&self, t: [usize; 3]) -> usize {
        t[0] + self.tiles[0] * (t[1] + self.tiles[1] * t[2])
    }

    /// The tile of linear index `i`.
    #[inline(always)]
    pub fn tile(&self, i: usize) -> [usize; 3] {
        let t = self.tiles;
        [i % t[0], (i / t[0]) % t[1], i / (t[0] * t[1])]
    }

    /// Puts tile `i` (linear index) in the set or takes it out.
    #[inline(always)]
    pub fn set(&mut self, i: usize, on: bool) {
        self.on[i] = on;
    }

    /// Whether tile `t` is in the set.
    #[inline(always)]
    pub fn contains(&self, t: [usize; 3]) -> bool {
        self.on[self.index(t)]
    }

    /// The tile of a point with (non-negative) index `q` (module docs).
    #[inline(always)]
    pub fn tile_of(&self, q: [usize; 3]) -> [usize; 3] {
        std::array::from_fn(|d| (q[d] / TILE).min(self.tiles[d] - 1))
    }

    /// The centre range `[lo, hi)` of tile `t` along axis `d`.
    #[inline(always)]
    pub fn span(&self, t: usize, d: usize) -> (usize, usize) {
        (t * TILE, ((t + 1) * TILE).min(self.n[d]))
    }

    /// Removes every tile.
    pub fn clear(&mut self) {
        self.on.iter_mut().for_each(|v| *v = false);
    }

    /// Adds every tile.
    pub fn fill(&mut self) {
        self.on.iter_mut().for_each(|v| *v = true);
    }

    /// Adds the tiles that hold a centre of the box from `lo` over `extent` centres
    /// (wrapped on periodic axes, clipped to bounded and flat ones).
    pub fn add_box(&mut self, lo: [isize; 3], extent: [usize; 3]) {
        // Per axis at most two tile intervals (a periodic box that wraps), no allocation.
        let ranges: [[(usize, usize); 2]; 3] = std::array::from_fn(|d| {
            let n = self.n[d] as isize;
            let last = self.tiles[d] - 1;
            let tiles =
                |a: isize, b: isize| ((a as usize / TILE).min(last), (b as usize / TILE).min(last));
            const NONE: (usize, usize) = (1, 0);
            if self.periodic[d] && extent[d] as isize >= n {
                [(0, last), NONE]
            } else if self.periodic[d] {
                let start = lo[d].rem_euclid(n);
                let end = start + extent[d] as isize - 1;
                if end < n {
                    [tiles(start, end), NONE]
                } else {
                    [tiles(start, n - 1), tiles(0, end - n)]
                }
            } else {
                let a = lo[d].clamp(0, n - 1);
                let b = (lo[d] + extent[d] as isize - 1).clamp(0, n - 1);
                [tiles(a, b), NONE]
            }
        });
        for &(z0, z1) in &ranges[2] {
            for tz in z0..=z1 {
                for &(y0, y1) in &ranges[1] {
                    for ty in y0..=y1 {
                        for &(x0, x1) in &ranges[0] {
                            for tx in x0..=x1 {
                                let i = self.index([tx, ty, tz]);
                                self.on[i] = true;
                            }
                        }
                    }
                }
            }
        }
    }

    /// Writes the set grown by one tile in every direction into `out` (a mask of the same
    /// grid; no allocation).
    pub fn dilate_into(&self, out: &mut TileMask) {
        debug_assert_eq!(self.tiles, out.tiles);
        out.clear();
        let t = self.tiles;
        let nb = |c: usize, d: usize| -> [Option<usize>; 3] {
            let prev = if c > 0 {
                Some(c - 1)
            } else if self.periodic[d] {
                Some(t[d] - 1)
            } else {
                None
            };
            let next = if c + 1 < t[d] {
                Some(c + 1)
            } else if self.periodic[d] {
                Some(0)
            } else {
                None
            };
            [prev, Some(c), next]
        };
        for tz in 0..t[2] {
            for ty in 0..t[1] {
                for tx in 0..t[0] {
                    if !self.contains([tx, ty, tz]) {
                        continue;
                    }
                    for z in nb(tz, 2).into_iter().flatten() {
                        for y in nb(ty, 1).into_iter().flatten() {
                            for x in nb(tx, 0).into_iter().flatten() {
                                let i = out.index([x, y, z]);
                                out.on[i] = true;
                            }
                        }
                    }
                }
            }
        }
    }

    /// The tiles in the set, in index order.
    pub fn iter(&self) -> impl Iterator<Item = [usize; 3]> + '_ {
        let t = self.tiles;
        (0..self.on.len())
            .filter(|&i| self.on[i])
            .map(move |i| [i % t[0], (i / t[0]) % t[1], i / (t[0] * t[1])])
    }

    /// The tiles of the set in the tile layer `tz`, as `(tx, ty)`.
    pub fn layer(&self, tz: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        let t = self.tiles;
        (0..t[0] * t[1])
            .filter(move |&i| self.on[i + t[0] * t[1] * tz])
            .map(move |i| (i % t[0], i / t[0]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Topology::{Bounded, Flat, Periodic};

    fn grid(n: [usize; 3], topo: [Topology; 3]) -> Grid {
        Grid::new(n, [1.0; 3], [0.0; 3], topo).unwrap()
    }

    #[test]
    fn a_box_marks_the_tiles_it_covers_wrapping_periodic_axes() {
        assert_eq!(TILE, 4, "the expectations below are for tiles of 4");
        let g = grid([20, 16, 1], [Periodic, Bounded, Flat]);
        let mut m = TileMask::none(&g);
        assert_eq!(m.tiles(), [5, 4, 1]);
        m.add_box([-2, 3, 0], [5, 2, 1]);
        let on: Vec<_> = m.iter().collect();
        // x: centres 18, 19, 0, 1, 2 → tiles 4 and 0; y: 3, 4 → tiles 0 and 1.
        assert_eq!(on, vec![[0, 0, 0], [4, 0, 0], [0, 1, 0], [4, 1, 0]]);
        let mut d = TileMask::none(&g);
        m.dilate_into(&mut d);
        // x wraps (tiles 3, 4, 0, 1), y grows to tile 2 and is clipped below; z is flat.
        assert_eq!(d.iter().count(), 12);
        assert!(d.contains([1, 2, 0]) && d.contains([3, 0, 0]));
        assert!(!d.contains([2, 0, 0]) && !d.contains([0, 3, 0]));
    }

    #[test]
    fn a_box_is_clipped_to_walls_and_covers_a_short_periodic_axis() {
        let g = grid([16, 16, 12], [Bounded, Periodic, Periodic]);
        let mut m = TileMask::none(&g);
        m.add_box([-3, 5, 0], [30, 40, 3]);
        assert_eq!(m.tile_of([16, 15, 11]), [3, 3, 2]);
        assert_eq!(m.iter().count(), 16);
        assert!(m.iter().all(|t| t[2] == 0));
        assert_eq!(m.span(1, 2), (4, 8));
        assert_eq!(m.span(2, 2), (8, 12));
    }
}
