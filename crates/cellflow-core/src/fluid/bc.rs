//! Fluid boundary conditions and ghost filling.
//!
//! Boundaries are per axis and follow from the grid [`Topology`]:
//! * `Periodic` / `Flat`: nothing to specify; ghosts are periodic copies.
//! * `Bounded`: a wall at each end. The wall is impermeable (normal velocity 0) and no-slip
//!   with a prescribed tangential velocity `U_w` ([`FluidBoundaries::set_wall_velocity`]);
//!   `U_w = 0` is a fixed no-slip wall, two walls moving in opposite directions give plane
//!   Couette (linear shear) flow.
//!
//! Ghost values (one layer, see [`crate::field`]):
//! * velocity component normal to a wall: the wall face itself is stored and set to 0; the
//!   ghost beyond it is the odd reflection `u₋₁ = −u₁` (not used by the second-order stencils
//!   at unknown faces, kept finite for output);
//! * tangential component: the quadratic extrapolation through the wall value,
//!   `u₋₁ = (8 U_w − 6 u₀ + u₁)/3`, which matches the `DirichletCell` closure of
//!   [`crate::ops::axis`] (exact for quadratic profiles);
//! * cell-centred scalars (pressure, φ): homogeneous Neumann, `φ₋₁ = φ₀`.
//!
//! Ghosts are filled axis by axis over the full ghosted extent of the other axes, so edge and
//! corner ghosts are consistent.

use crate::error::BuildError;
use crate::field::{Field, MacVector};
use crate::grid::{Axis, Grid, Location, Side, Topology};
use crate::real::{Real, Vec3};

/// Wall velocities of the bounded axes.
#[derive(Debug, Clone, PartialEq)]
pub struct FluidBoundaries {
    topology: [Topology; 3],
    /// `wall[axis][side]`: velocity of that wall (normal component always 0).
    wall: [[Vec3; 2]; 3],
}

impl FluidBoundaries {
    /// Fixed no-slip walls on every bounded axis of `grid`.
    pub fn no_slip(grid: &Grid) -> Self {
        FluidBoundaries {
            topology: grid.topology(),
            wall: [[Vec3::ZERO; 2]; 3],
        }
    }

    /// Sets the velocity of the wall at `side` of `axis`.
    ///
    /// Errors: the axis is not bounded, or the velocity has a normal component (walls are
    /// impermeable) or is not finite.
    pub fn set_wall_velocity(
        &mut self,
        axis: Axis,
        side: Side,
        velocity: Vec3,
    ) -> Result<(), BuildError> {
        let a = axis.index();
        let what = format!(
            "wall {}{}",
            axis.name(),
            if side == Side::Low { "-low" } else { "-high" }
        );
        if self.topology[a] != Topology::Bounded {
            return Err(BuildError::invalid(
                what,
                "the axis is not bounded, so it has no wall",
            ));
        }
        if !velocity.is_finite() {
            return Err(BuildError::invalid(what, "velocity must be finite"));
        }
        if velocity[a] != 0.0 {
            return Err(BuildError::invalid(
                what,
                format!(
                    "walls are impermeable: the {}-component of the wall velocity must be 0",
                    axis.name()
                ),
            ));
        }
        self.wall[a][side as usize] = velocity;
        Ok(())
    }

    /// Velocity of the wall at `side` of `axis` (zero for unbounded axes).
    pub fn wall_velocity(&self, axis: Axis, side: Side) -> Vec3 {
        self.wall[axis.index()][side as usize]
    }

    /// The axis topologies of the grid these boundaries were built for.
    pub fn topology(&self) -> [Topology; 3] {
        self.topology
    }

    /// Largest wall speed.
    pub fn max_wall_speed(&self) -> Real {
        self.wall
            .iter()
            .flatten()
            .map(|v| v.length())
            .fold(0.0, Real::max)
    }
}

/// Fills the ghosts of a cell-centred scalar: periodic copies, homogeneous Neumann at walls.
pub fn fill_ghosts_center<L: Location>(grid: &Grid, f: &mut Field<L>) {
    let topo = grid.topology();
    for a in 0..3 {
        let rule = if topo[a] == Topology::Bounded {
            GhostRule::Even
        } else {
            GhostRule::Periodic
        };
        fill_axis(f, a, rule, rule);
    }
}

/// Fills the ghosts (and the wall faces) of the velocity `u`.
pub fn fill_ghosts_velocity(grid: &Grid, bc: &FluidBoundaries, u: &mut MacVector) {
    fill_component(grid, bc, 0, &mut u.x);
    fill_component(grid, bc, 1, &mut u.y);
    fill_component(grid, bc, 2, &mut u.z);
}

/// Fills the ghosts of component `c` (stored in `f`) of a velocity with the walls of `bc`.
pub fn fill_component<L: Location>(grid: &Grid, bc: &FluidBoundaries, c: usize, f: &mut Field<L>) {
    let topo = grid.topology();
    for a in 0..3 {
        if topo[a] != Topology::Bounded {
            fill_axis(f, a, GhostRule::Periodic, GhostRule::Periodic);
        } else if a == c {
            fill_axis(f, a, GhostRule::NormalWall, GhostRule::NormalWall);
        } else {
            fill_axis(
                f,
                a,
                GhostRule::Quadratic(bc.wall[a][0][c]),
                GhostRule::Quadratic(bc.wall[a][1][c]),
            );
        }
    }
}

#[derive(Clone, Copy)]
enum GhostRule {
    Periodic,
    Even,
    NormalWall,
    Quadratic(Real),
}

fn fill_axis<L: Location>(f: &mut Field<L>, a: usize, low: GhostRule, high: GhostRule) {
    let s = f.shape();
    let st = f.stride();
    let n = s[a] as isize;
    let (b1, b2) = match a {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let data = f.data_mut();
    let at = |p: [isize; 3]| {
        ((p[0] + 1) as usize) * st[0]
            + ((p[1] + 1) as usize) * st[1]
            + ((p[2] + 1) as usize) * st[2]
    };
    for q in -1..=(s[b2] as isize) {
        for r in -1..=(s[b1] as isize) {
            let mut p = [0isize; 3];
            p[b1] = r;
            p[b2] = q;
            let idx = |i: isize| {
                let mut pp = p;
                pp[a] = i;
                at(pp)
            };
            match low {
                GhostRule::Periodic => data[idx(-1)] = data[idx(n - 1)],
                GhostRule::Even => data[idx(-1)] = data[idx(0)],
                GhostRule::NormalWall => {
                    data[idx(0)] = 0.0;
                    data[idx(-1)] = -data[idx(1)];
                }
                GhostRule::Quadratic(w) => {
                    data[idx(-1)] = (8.0 * w - 6.0 * data[idx(0)] + data[idx(1)]) / 3.0
                }
            }
            match high {
                GhostRule::Periodic => data[idx(n)] = data[idx(0)],
                GhostRule::Even => data[idx(n)] = data[idx(n - 1)],
                GhostRule::NormalWall => {
                    data[idx(n - 1)] = 0.0;
                    data[idx(n)] = -data[idx(n - 2)];
                }
                GhostRule::Quadratic(w) => {
                    data[idx(n)] = (8.0 * w - 6.0 * data[idx(n - 1)] + data[idx(n - 2)]) / 3.0
                }
            }
        }
    }
}
