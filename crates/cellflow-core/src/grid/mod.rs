//! The Cartesian MAC grid: extent, spacing, per-axis topology and staggered locations.
//!
//! The box `[o_a, o_a + L_a]` along each axis `a ∈ {x, y, z}` is cut into `n_a` cells of
//! width `h_a = L_a / n_a`. Quantities live at one of four staggered [`Location`]s
//! (Harlow & Welch 1965):
//!
//! | location | position of index `(i, j, k)` | holds |
//! |---|---|---|
//! | [`Center`] | `o + ((i+½)h_x, (j+½)h_y, (k+½)h_z)` | pressure, φ, divergence |
//! | [`FaceX`]  | `o + (i h_x, (j+½)h_y, (k+½)h_z)` | `u` (x-velocity), `λ_x` |
//! | [`FaceY`]  | `o + ((i+½)h_x, j h_y, (k+½)h_z)` | `v`, `λ_y` |
//! | [`FaceZ`]  | `o + ((i+½)h_x, (j+½)h_y, k h_z)` | `w`, `λ_z` |
//!
//! Each axis has a [`Topology`]:
//! * `Periodic`: index `n_a` is index `0`; faces normal to the axis number `n_a`.
//! * `Bounded`: walls at both ends; faces normal to the axis number `n_a + 1`, the first and
//!   last lying on the walls (their value is prescribed, never solved for).
//! * `Flat`: a single cell (`n_a = 1`) with no variation along the axis. A 2D problem is a
//!   3D grid with `Flat` z; every operator then reduces exactly to its 2D form.

use crate::error::BuildError;
use crate::real::{Real, Vec3};

/// Topology of one grid axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topology {
    /// Periodic: the last cell neighbours the first.
    Periodic,
    /// Walls at both ends of the axis.
    Bounded,
    /// One cell, no variation along the axis (2D problems through the 3D code).
    Flat,
}

/// A grid axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// The x axis (index 0).
    X = 0,
    /// The y axis (index 1).
    Y = 1,
    /// The z axis (index 2).
    Z = 2,
}

impl Axis {
    /// All three axes in order.
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];
    /// The axis index 0, 1 or 2.
    pub fn index(self) -> usize {
        self as usize
    }
    /// The axis of index `a` (panics only on a programming error, `a > 2`).
    pub fn from_index(a: usize) -> Axis {
        Axis::ALL[a]
    }
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self as usize]
    }
}

/// The low or high end of an axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// The end at the origin.
    Low = 0,
    /// The far end.
    High = 1,
}

/// A staggered grid location (a zero-sized marker type).
pub trait Location: Copy + Default + Send + Sync + 'static {
    /// The axis whose faces this location sits on, or `None` for cell centres.
    const FACE_AXIS: Option<usize>;
    /// Human-readable name.
    const NAME: &'static str;
    /// Offset of index `(0,0,0)` from the origin in units of `h`, per axis.
    fn offset() -> [Real; 3] {
        let mut o = [0.5; 3];
        if let Some(a) = Self::FACE_AXIS {
            o[a] = 0.0;
        }
        o
    }
}

macro_rules! location {
    ($name:ident, $axis:expr, $doc:literal) => {
        #[doc = $doc]
        #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
        pub struct $name;
        impl Location for $name {
            const FACE_AXIS: Option<usize> = $axis;
            const NAME: &'static str = stringify!($name);
        }
    };
}
location!(Center, None, "Cell centres (pressure, scalars).");
location!(FaceX, Some(0), "Faces normal to x (x-velocity).");
location!(FaceY, Some(1), "Faces normal to y (y-velocity).");
location!(FaceZ, Some(2), "Faces normal to z (z-velocity).");

/// A uniform Cartesian grid with a per-axis topology.
///
/// Built by [`Grid::new`], which validates every argument; a `Grid` is immutable.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    n: [usize; 3],
    h: [Real; 3],
    origin: [Real; 3],
    topology: [Topology; 3],
}

impl Grid {
    /// A grid of `n` cells over a box of side lengths `lengths` starting at `origin`.
    ///
    /// Errors: a zero cell count, a `Flat` axis with `n != 1`, a `Bounded` axis with
    /// fewer than 2 cells, a non-positive or non-finite length or origin.
    pub fn new(
        n: [usize; 3],
        lengths: [Real; 3],
        origin: [Real; 3],
        topology: [Topology; 3],
    ) -> Result<Grid, BuildError> {
        let mut h = [0.0; 3];
        for a in 0..3 {
            let name = Axis::from_index(a).name();
            if n[a] == 0 {
                return Err(BuildError::invalid(
                    format!("n[{name}]"),
                    "must be at least 1",
                ));
            }
            if topology[a] == Topology::Flat && n[a] != 1 {
                return Err(BuildError::invalid(
                    format!("n[{name}]"),
                    format!("a flat axis has exactly 1 cell, got {}", n[a]),
                ));
            }
            if topology[a] == Topology::Bounded && n[a] < 2 {
                return Err(BuildError::invalid(
                    format!("n[{name}]"),
                    "a bounded axis needs at least 2 cells",
                ));
            }
            if !(lengths[a].is_finite() && lengths[a] > 0.0) {
                return Err(BuildError::invalid(
                    format!("length[{name}]"),
                    format!("must be positive and finite, got {}", lengths[a]),
                ));
            }
            if !origin[a].is_finite() {
                return Err(BuildError::invalid(
                    format!("origin[{name}]"),
                    "must be finite",
                ));
            }
            h[a] = lengths[a] / n[a] as Real;
        }
        Ok(Grid {
            n,
            h,
            origin,
            topology,
        })
    }

    /// Number of cells per axis.
    pub fn n(&self) -> [usize; 3] {
        self.n
    }
    /// Cell size per axis.
    pub fn h(&self) -> [Real; 3] {
        self.h
    }
    /// Box origin.
    pub fn origin(&self) -> [Real; 3] {
        self.origin
    }
    /// Box side lengths.
    pub fn lengths(&self) -> [Real; 3] {
        [
            self.h[0] * self.n[0] as Real,
            self.h[1] * self.n[1] as Real,
            self.h[2] * self.n[2] as Real,
        ]
    }
    /// Topology per axis.
    pub fn topology(&self) -> [Topology; 3] {
        self.topology
    }
    /// Total number of cells.
    pub fn num_cells(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }
    /// Cell volume `h_x h_y h_z`.
    pub fn cell_volume(&self) -> Real {
        self.h[0] * self.h[1] * self.h[2]
    }
    /// Whether axis `a` is periodic or flat (no walls).
    pub fn is_open(&self, a: usize) -> bool {
        self.topology[a] != Topology::Bounded
    }

    /// Number of stored points of location `L` along each axis (wall faces included).
    pub fn shape<L: Location>(&self) -> [usize; 3] {
        let mut s = self.n;
        if let Some(a) = L::FACE_AXIS {
            if self.topology[a] == Topology::Bounded {
                s[a] += 1;
            }
        }
        s
    }

    /// Physical position of index `(i, j, k)` of location `L`.
    pub fn position<L: Location>(&self, i: usize, j: usize, k: usize) -> Vec3 {
        let o = L::offset();
        Vec3::new(
            self.origin[0] + (i as Real + o[0]) * self.h[0],
            self.origin[1] + (j as Real + o[1]) * self.h[1],
            self.origin[2] + (k as Real + o[2]) * self.h[2],
        )
    }

    /// Physical coordinate along axis `a` of index `i` of location `L`.
    pub fn coordinate<L: Location>(&self, a: usize, i: usize) -> Real {
        self.origin[a] + (i as Real + L::offset()[a]) * self.h[a]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_face_shape_includes_both_walls() {
        let g = Grid::new(
            [4, 5, 1],
            [1.0, 1.0, 1.0],
            [0.0; 3],
            [Topology::Periodic, Topology::Bounded, Topology::Flat],
        )
        .unwrap();
        assert_eq!(g.shape::<Center>(), [4, 5, 1]);
        assert_eq!(g.shape::<FaceX>(), [4, 5, 1]);
        assert_eq!(g.shape::<FaceY>(), [4, 6, 1]);
        assert_eq!(g.shape::<FaceZ>(), [4, 5, 1]);
        assert_eq!(g.coordinate::<FaceY>(1, 5), 1.0);
        assert_eq!(g.coordinate::<Center>(0, 0), 0.125);
    }

    #[test]
    fn invalid_grids_are_rejected_with_the_axis_named() {
        let e = Grid::new([4, 0, 1], [1.0; 3], [0.0; 3], [Topology::Periodic; 3]).unwrap_err();
        assert!(e.to_string().contains("n[y]"), "{e}");
        let e = Grid::new(
            [4, 4, 2],
            [1.0; 3],
            [0.0; 3],
            [Topology::Periodic, Topology::Periodic, Topology::Flat],
        )
        .unwrap_err();
        assert!(e.to_string().contains("n[z]"), "{e}");
        let e = Grid::new(
            [4, 4, 4],
            [1.0, -1.0, 1.0],
            [0.0; 3],
            [Topology::Periodic; 3],
        )
        .unwrap_err();
        assert!(e.to_string().contains("length[y]"), "{e}");
    }
}
