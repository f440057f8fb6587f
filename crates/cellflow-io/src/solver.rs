//! Building the coupled solver and its initial state from a resolved case with cells: the
//! membrane model of each `[[cells]]` entry (with the level-set bending model where asked),
//! scaled to solver units, the fluid solver, the coupling, and each swimming cell's
//! propulsion ([`cellflow_core::coupling::Propulsion`]), the cells' interior viscosities
//! ([`CoupledSolver::set_interior_viscosity`]), and the `[contact]` repulsion
//! ([`cellflow_core::coupling::Contact`]). Shared by `cellflow run` and
//! the flow-case validations, so both run exactly what a case file says.

use cellflow_core::coupling::{
    CellMechanics, Contact, CoupledSolver, CoupledState, Propulsion, RigidBody, ScaledMembrane,
};
use cellflow_core::fluid::FluidSolver;
use cellflow_core::levelset::bending::{LevelSetBending, LevelSetBendingParams};
use cellflow_core::levelset::CurvatureParams;
use cellflow_core::membrane::MembraneModel;

use crate::cells::BendingName;
use crate::config::ResolvedCase;

/// Builds the coupled solver of a resolved case. Errors name the `cells[i]` entry; the
/// caller prefixes the case file.
pub fn build_coupled_solver(rc: &ResolvedCase) -> Result<CoupledSolver, String> {
    let fluid = FluidSolver::new(rc.grid.clone(), rc.boundaries.clone(), rc.params.clone())
        .map_err(|e| e.to_string())?;
    let mut cells: Vec<Box<dyn CellMechanics>> = Vec::with_capacity(rc.cells.len());
    for (i, c) in rc.cells.iter().enumerate() {
        if let Some(motion) = c.rigid {
            // Body frame: the placed positions (solver units) about their centroid.
            let b = RigidBody::new(&c.positions, c.mesh.triangles().to_vec(), motion)
                .map_err(|e| format!("cells[{i}]: {e}"))?;
            cells.push(Box::new(b));
            continue;
        }
        let mut model = MembraneModel::from_mesh(&c.mesh, &c.parameters)
            .map_err(|e| format!("cells[{i}].membrane: {e}"))?;
        if c.bending == BendingName::LevelSet && c.parameters.bending_modulus > 0.0 {
            let ls = LevelSetBending::new(
                &c.mesh,
                c.parameters.bending_modulus,
                c.parameters.spontaneous_curvature,
                &LevelSetBendingParams {
                    surface: c.level_set_surface.surface(),
                    curvature: CurvatureParams {
                        stencil: c.level_set_stencil.stencil(),
                        ..CurvatureParams::default()
                    },
                    ..LevelSetBendingParams::default()
                },
            )
            .map_err(|e| format!("cells[{i}].membrane.bending: {e}"))?;
            // One evaluation at the initial shape: what the discretisation cannot resolve
            // (too few band nodes, centred stencils across the medial axis) is refused here
            // with its diagnosis, not met later as a non-finite force.
            let e = ls
                .evaluate(c.mesh.vertices())
                .map_err(|e| format!("cells[{i}].membrane.bending: {e}"))?;
            if let Some(why) = e.crossing_error(ls.spacing()) {
                return Err(format!("cells[{i}].membrane.bending: {why}"));
            }
            model = model.with_bending_model(Some(Box::new(ls)));
        }
        let m = ScaledMembrane::new(model, &c.mesh, c.length_unit, c.force_unit)
            .map_err(|e| format!("cells[{i}]: {e}"))?;
        cells.push(Box::new(m));
    }
    let mut solver = CoupledSolver::new(fluid, cells, rc.coupling).map_err(|e| e.to_string())?;
    for (i, c) in rc.cells.iter().enumerate() {
        if let Some(p) = c.propulsion {
            let prop = Propulsion::for_cell(p, &*solver.cells()[i], &c.positions)
                .map_err(|e| format!("cells[{i}].propulsion: {e}"))?;
            solver
                .set_forcing(i, Some(Box::new(prop)))
                .map_err(|e| format!("cells[{i}].propulsion: {e}"))?;
        }
    }
    let ratios: Vec<f64> = rc.cells.iter().map(|c| c.viscosity_ratio).collect();
    if ratios.iter().any(|&r| r != 1.0) {
        solver.set_contrast_scheme(rc.file.fluid.contrast);
        solver
            .set_interior_viscosity(&ratios)
            .map_err(|e| e.to_string())?;
    }
    let viscosities: Vec<_> = rc.cells.iter().map(|c| c.membrane_viscosity).collect();
    if viscosities.iter().any(|v| !v.is_zero()) {
        solver
            .set_membrane_viscosity(&viscosities)
            .map_err(|e| e.to_string())?;
    }
    if let Some(p) = rc.contact {
        let ct = Contact::new(&rc.grid, p).map_err(|e| format!("contact: {e}"))?;
        solver
            .set_contact(Some(ct))
            .map_err(|e| format!("contact: {e}"))?;
    }
    Ok(solver)
}

/// The initial coupled state of a case: the initial fluid field (ghosts filled) and each
/// cell at its placed position.
pub fn initial_coupled_state(
    rc: &ResolvedCase,
    solver: &CoupledSolver,
) -> Result<CoupledState, String> {
    let mut fluid = rc.initial_state().map_err(|e| e.to_string())?;
    solver.fluid().prepare(&mut fluid);
    let positions = rc.cells.iter().map(|c| c.positions.clone()).collect();
    solver
        .initial_state(fluid, positions)
        .map_err(|e| e.to_string())
}
