//! Helpers shared by the coupled-step tests: a capsule relaxing in a periodic box.
#![allow(dead_code)]

use cellflow_core::coupling::{
    CellMechanics, CoupledSolver, CoupledState, CouplingParams, ScaledMembrane,
};
use cellflow_core::fluid::bc::FluidBoundaries;
use cellflow_core::fluid::stepper::{FluidParams, FluidSolver, FluidState};
use cellflow_core::grid::{Grid, Topology};
use cellflow_core::membrane::{generate, MembraneModel, MembraneParameters};
use cellflow_core::{Real, Vec3};

pub struct Setup {
    pub solver: CoupledSolver,
    pub state: CoupledState,
    pub triangles: Vec<[u32; 3]>,
}

/// A periodic box 4³ centred on the origin with `n` cells per side, fluid at Re = 1.
pub fn periodic_box(n: usize) -> (Grid, FluidSolver) {
    periodic_box_with(
        n,
        FluidParams {
            reynolds: 1.0,
            ..Default::default()
        },
    )
}

/// The same box with the given fluid parameters.
pub fn periodic_box_with(n: usize, fp: FluidParams) -> (Grid, FluidSolver) {
    let grid = Grid::new([n; 3], [4.0; 3], [-2.0; 3], [Topology::Periodic; 3]).unwrap();
    let fluid = FluidSolver::new(grid.clone(), FluidBoundaries::no_slip(&grid), fp).unwrap();
    (grid, fluid)
}

/// A unit sphere capsule (reference), started as a volume-preserving ellipsoid
/// (1.2, 1/√1.2, 1/√1.2) at the centre of a periodic box 4³ with `n` cells per side.
/// Solver units: ρ = 1, Re = 1 (µ = 1), shear modulus `ks`, bending 0.02 ks, area and
/// volume penalties 10 ks / 100 ks.
pub fn capsule(params: CouplingParams, n: usize, vertices: usize, ks: Real) -> Setup {
    capsule_in(params, periodic_box(n), vertices, ks)
}

/// [`capsule`] in the given box and fluid.
pub fn capsule_in(
    params: CouplingParams,
    (grid, fluid): (Grid, FluidSolver),
    vertices: usize,
    ks: Real,
) -> Setup {
    let mesh = generate::sphere(vertices, 1.0).unwrap();
    // Physical parameters in µm/pN with force unit 1 pN: the solver sees them directly.
    let p = MembraneParameters {
        shear_modulus: ks,
        bending_modulus: 0.02 * ks,
        local_area_modulus: 0.0,
        global_area_modulus: 10.0 * ks,
        volume_modulus: 100.0 * ks,
        ..Default::default()
    };
    let model = MembraneModel::from_mesh(&mesh, &p).unwrap();
    let cell = ScaledMembrane::new(model, &mesh, 1.0, 1.0).unwrap();
    let s = 1.2_f64;
    let x0: Vec<Vec3> = mesh
        .vertices()
        .iter()
        .map(|v| Vec3::new(v.x * s, v.y / s.sqrt(), v.z / s.sqrt()))
        .collect();
    let cells: Vec<Box<dyn CellMechanics>> = vec![Box::new(cell)];
    let solver = CoupledSolver::new(fluid, cells, params).unwrap();
    let state = solver
        .initial_state(FluidState::at_rest(&grid), vec![x0])
        .unwrap();
    Setup {
        solver,
        state,
        triangles: mesh.triangles().to_vec(),
    }
}

/// The capsule's deformation `(L − B)/(L + B)` from its extent along x and y.
pub fn deformation(s: &Setup) -> Real {
    let x = &s.state.cells[0].x;
    let c = x.iter().copied().sum::<Vec3>() / x.len() as Real;
    let (mut lx, mut ly) = (0.0 as Real, 0.0 as Real);
    for p in x {
        lx = lx.max((p.x - c.x).abs());
        ly = ly.max((p.y - c.y).abs());
    }
    (lx - ly) / (lx + ly)
}
