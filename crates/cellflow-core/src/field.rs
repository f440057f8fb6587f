//! Grid fields with one ghost layer, and the MAC velocity triple.
//!
//! A [`Field<L>`] stores the values of one scalar at every stored point of location `L`
//! (see [`crate::grid`]) plus one layer of ghost points on every side. Index `(i, j, k)`
//! with `i ∈ −1..=s_x` (where `s` = [`Grid::shape`]) addresses a point; `−1` and `s_x` are
//! ghosts. Memory order is x fastest: `idx = (i+1) + S_y (j+1) + S_z (k+1)` with
//! `S_y = s_x + 2`, `S_z = (s_x + 2)(s_y + 2)`.
//!
//! Ghosts are filled by the operator that needs them (periodic copy, wall closure), so a
//! field is also the natural unit of a later domain decomposition: a subdomain with a
//! ghost layer exchanged with its neighbours.

use std::marker::PhantomData;

use rayon::prelude::*;

use crate::grid::{Center, FaceX, FaceY, FaceZ, Grid, Location};
use crate::real::Real;

/// Width of the ghost layer.
pub const GHOST: usize = 1;

/// Values of one scalar at location `L`, with a ghost layer.
#[derive(Debug, Clone, PartialEq)]
pub struct Field<L: Location> {
    shape: [usize; 3],
    stride: [usize; 3],
    data: Vec<Real>,
    _location: PhantomData<L>,
}

impl<L: Location> Field<L> {
    /// A zero field of the right shape for `grid`.
    pub fn zeros(grid: &Grid) -> Self {
        Self::with_shape(grid.shape::<L>())
    }

    /// A zero field of an explicit shape (interior points per axis).
    pub fn with_shape(shape: [usize; 3]) -> Self {
        let sx = shape[0] + 2 * GHOST;
        let sy = shape[1] + 2 * GHOST;
        let sz = shape[2] + 2 * GHOST;
        Field {
            shape,
            stride: [1, sx, sx * sy],
            data: vec![0.0; sx * sy * sz],
            _location: PhantomData,
        }
    }

    /// Interior shape (stored points per axis, ghosts excluded).
    pub fn shape(&self) -> [usize; 3] {
        self.shape
    }
    /// Memory strides per axis (in elements).
    pub fn stride(&self) -> [usize; 3] {
        self.stride
    }
    /// Raw storage, ghosts included.
    pub fn data(&self) -> &[Real] {
        &self.data
    }
    /// Raw storage, ghosts included (mutable).
    pub fn data_mut(&mut self) -> &mut [Real] {
        &mut self.data
    }

    /// Linear index of `(i, j, k)`; ghosts are `−1` and `shape[a]`.
    #[inline(always)]
    pub fn index(&self, i: isize, j: isize, k: isize) -> usize {
        ((i + 1) as usize)
            + self.stride[1] * ((j + 1) as usize)
            + self.stride[2] * ((k + 1) as usize)
    }

    /// Linear index of an interior point.
    #[inline(always)]
    pub fn idx(&self, i: usize, j: usize, k: usize) -> usize {
        (i + 1) + self.stride[1] * (j + 1) + self.stride[2] * (k + 1)
    }

    /// Value at an interior point.
    #[inline(always)]
    pub fn get(&self, i: usize, j: usize, k: usize) -> Real {
        self.data[self.idx(i, j, k)]
    }

    /// Sets the value at an interior point.
    #[inline(always)]
    pub fn set(&mut self, i: usize, j: usize, k: usize, v: Real) {
        let n = self.idx(i, j, k);
        self.data[n] = v;
    }

    /// Overwrites every interior point with `f(position)`; ghosts are left alone.
    pub fn fill_with(&mut self, grid: &Grid, f: impl Fn(crate::real::Vec3) -> Real) {
        let s = self.shape;
        for k in 0..s[2] {
            for j in 0..s[1] {
                for i in 0..s[0] {
                    let v = f(grid.position::<L>(i, j, k));
                    self.set(i, j, k, v);
                }
            }
        }
    }

    /// Sets every value (ghosts included) to `v`.
    pub fn fill(&mut self, v: Real) {
        self.data.iter_mut().for_each(|x| *x = v);
    }

    /// Copies all values (ghosts included) from `other`, which must have the same shape.
    pub fn copy_from(&mut self, other: &Self) {
        debug_assert_eq!(self.shape, other.shape);
        self.data.copy_from_slice(&other.data);
    }

    /// Calls `f(i, j, k, value)` for every interior point, x fastest.
    pub fn for_each_interior(&self, mut f: impl FnMut(usize, usize, usize, Real)) {
        let s = self.shape;
        for k in 0..s[2] {
            for j in 0..s[1] {
                let base = self.idx(0, j, k);
                for i in 0..s[0] {
                    f(i, j, k, self.data[base + i]);
                }
            }
        }
    }

    /// Largest absolute interior value (NaN if any interior value is NaN).
    pub fn max_abs(&self) -> Real {
        self.interior_rows()
            .map(|row| {
                row.iter().fold(0.0, |m: Real, v| {
                    if v.is_nan() || m.is_nan() {
                        Real::NAN
                    } else {
                        m.max(v.abs())
                    }
                })
            })
            .reduce(
                || 0.0,
                |a, b| {
                    if a.is_nan() || b.is_nan() {
                        Real::NAN
                    } else {
                        a.max(b)
                    }
                },
            )
    }

    /// `(Σ v², max |v|, all finite)` over the interior, in one parallel pass over the
    /// z-planes. The sum is deterministic: each plane is summed serially and the plane sums
    /// are added in order, so the result does not depend on the thread count or schedule
    /// (a rayon `reduce` would group them differently from run to run).
    pub fn interior_stats(&self) -> (Real, Real, bool) {
        let s = self.shape;
        let row = self.stride[1];
        let plane = self.stride[2];
        let per_plane: Vec<(Real, Real, bool)> = (GHOST..s[2] + GHOST)
            .into_par_iter()
            .map(|kk| {
                let mut acc = (0.0, 0.0 as Real, true);
                for jj in GHOST..s[1] + GHOST {
                    let start = kk * plane + jj * row + GHOST;
                    for &v in &self.data[start..start + s[0]] {
                        acc.0 += v * v;
                        acc.1 = acc.1.max(v.abs());
                        acc.2 &= v.is_finite();
                    }
                }
                acc
            })
            .collect();
        per_plane.into_iter().fold((0.0, 0.0, true), |a, b| {
            (a.0 + b.0, a.1.max(b.1), a.2 && b.2)
        })
    }

    /// The interior rows (x-lines without ghosts), as a parallel iterator.
    pub fn interior_rows(&self) -> impl ParallelIterator<Item = &[Real]> + '_ {
        let s = self.shape;
        let rows_per_plane = s[1] + 2 * GHOST;
        self.data
            .par_chunks(self.stride[1])
            .enumerate()
            .filter_map(move |(r, row)| {
                let (jj, kk) = (r % rows_per_plane, r / rows_per_plane);
                (jj >= GHOST && jj < s[1] + GHOST && kk >= GHOST && kk < s[2] + GHOST)
                    .then(|| &row[GHOST..GHOST + s[0]])
            })
    }

    /// Copies the interior values in the box `start .. start + count` (per axis) into `out`
    /// (x fastest, contiguous). Used to hand unknowns to an elliptic solver. Parallel over
    /// rows.
    pub fn gather_box(&self, start: [usize; 3], count: [usize; 3], out: &mut [Real]) {
        debug_assert_eq!(out.len(), count[0] * count[1] * count[2]);
        out.par_chunks_mut(count[0])
            .enumerate()
            .for_each(|(r, row)| {
                let (j, k) = (r % count[1], r / count[1]);
                let src = self.idx(start[0], start[1] + j, start[2] + k);
                row.copy_from_slice(&self.data[src..src + count[0]]);
            });
    }

    /// Inverse of [`Field::gather_box`]: overwrites the box with `values`. Parallel over
    /// rows.
    pub fn scatter_box(&mut self, start: [usize; 3], count: [usize; 3], values: &[Real]) {
        debug_assert_eq!(values.len(), count[0] * count[1] * count[2]);
        let s = self.shape;
        let sx = self.stride[1];
        let rows_per_plane = s[1] + 2 * GHOST;
        self.data
            .par_chunks_mut(sx)
            .enumerate()
            .for_each(|(r, row)| {
                let (jj, kk) = (r % rows_per_plane, r / rows_per_plane);
                if jj < GHOST + start[1]
                    || jj >= GHOST + start[1] + count[1]
                    || kk < GHOST + start[2]
                    || kk >= GHOST + start[2] + count[2]
                {
                    return;
                }
                let (j, k) = (jj - GHOST - start[1], kk - GHOST - start[2]);
                let src = count[0] * (j + count[1] * k);
                row[GHOST + start[0]..GHOST + start[0] + count[0]]
                    .copy_from_slice(&values[src..src + count[0]]);
            });
    }
}

/// The MAC velocity (or any face vector: body force, multiplier): `x` on x-faces, etc.
#[derive(Debug, Clone, PartialEq)]
pub struct MacVector {
    /// x-component on x-faces.
    pub x: Field<FaceX>,
    /// y-component on y-faces.
    pub y: Field<FaceY>,
    /// z-component on z-faces.
    pub z: Field<FaceZ>,
}

impl MacVector {
    /// A zero face vector for `grid`.
    pub fn zeros(grid: &Grid) -> Self {
        MacVector {
            x: Field::zeros(grid),
            y: Field::zeros(grid),
            z: Field::zeros(grid),
        }
    }
    /// Sets every value to zero.
    pub fn clear(&mut self) {
        self.x.fill(0.0);
        self.y.fill(0.0);
        self.z.fill(0.0);
    }
    /// Copies all three components from `other`.
    pub fn copy_from(&mut self, other: &MacVector) {
        self.x.copy_from(&other.x);
        self.y.copy_from(&other.y);
        self.z.copy_from(&other.z);
    }
    /// Largest absolute component value.
    pub fn max_abs(&self) -> Real {
        self.x.max_abs().max(self.y.max_abs()).max(self.z.max_abs())
    }
}

/// A cell-centred scalar (pressure, φ, divergence).
pub type CenterField = Field<Center>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Topology;

    #[test]
    fn gather_scatter_round_trip() {
        let g = Grid::new([3, 4, 2], [1.0; 3], [0.0; 3], [Topology::Periodic; 3]).unwrap();
        let mut f = Field::<Center>::zeros(&g);
        f.fill_with(&g, |p| p.x + 10.0 * p.y + 100.0 * p.z);
        let mut buf = vec![0.0; 2 * 3 * 2];
        f.gather_box([1, 1, 0], [2, 3, 2], &mut buf);
        assert_eq!(buf[0], f.get(1, 1, 0));
        assert_eq!(buf[11], f.get(2, 3, 1));
        let mut h = Field::<Center>::zeros(&g);
        h.scatter_box([1, 1, 0], [2, 3, 2], &buf);
        assert_eq!(h.get(2, 3, 1), f.get(2, 3, 1));
        assert_eq!(h.get(0, 0, 0), 0.0);
    }
}
