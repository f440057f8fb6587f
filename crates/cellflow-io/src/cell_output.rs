//! Outputs of runs with cells, next to the fluid outputs of [`crate::run_output`]:
//!
//! * `cells/cell<C>_<step>.vtp` — each cell's triangulation with point data `velocity`
//!   (`(Xⁿ − Xⁿ⁻¹)/Δt`), `elastic_force` (nodal force `−∂E/∂X`) and `multiplier` (the
//!   nodal force `Λ` handed to the fluid); coordinates in µm, velocity in µm/s, forces in pN
//!   (dimensionless cases: solver units);
//! * `cells.pvd` — the series, one part per cell;
//! * `cells.csv` — per diagnostics step and cell: `step, time, time_s, cell, cx, cy, cz,
//!   volume, area, volume_change, area_change, elastic_energy, energy_springs, energy_area,
//!   energy_volume, energy_bending, semi_a, semi_b, semi_c, inclination_deg, taylor_d,
//!   marker_angle` — centroid of the enclosed solid and the
//!   equivalent-ellipsoid semi-axes in output length units, volume and area relative
//!   changes from the first row, the elastic energy and its terms (WLC–POW springs, local
//!   plus global area, volume, bending; empty where a term is off or has no energy, as the
//!   level-set bending) in solver units, the inclination of the x–y
//!   section's major axis from x and its Taylor deformation `(L − B)/(L + B)`
//!   ([`cellflow_core::coupling::cell::shape_descriptors`]), and the unwrapped angle (rad)
//!   of vertex 0 about the centroid in the x–y plane (a material marker: its rate is the
//!   tank-treading frequency);
//! * `coupling.csv` — per diagnostics step: `step, time, slip, slip_rms, newton, krylov,
//!   residual_evaluations, max_displacement_h, fluid_s, solid_s, transfer_s, rigid_gmres,
//!   rigid_residual, rigid_s` (the last three: the rigid-body constraint's GMRES iterations,
//!   relative residual and seconds, part of `solid_s`; 0 without rigid cells).
//!
//! [`CellOutput::resume`] continues these files after the step of a checkpoint, as
//! [`crate::run_output::RunDir::resume`] does for the fluid files; the writer's own state
//! (first volume and area, unwrapped marker angle) travels in the checkpoint
//! ([`CellOutput::checkpoint_arrays`]).

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use cellflow_core::coupling::cell::{shape_descriptors, surface_area};
use cellflow_core::coupling::{CoupledSolver, CoupledState, CoupledStepStats};
use cellflow_core::{Real, Vec3};

use crate::checkpoint::Checkpoint;
use crate::run_output::{remove_step_files, reopen_csv, reopen_pvd, OutputScales};
use crate::vtk::{write_vtp, DataArray, PvdWriter, TriangleMesh};

/// Cell outputs of a run directory.
pub struct CellOutput {
    dir: PathBuf,
    pvd: PvdWriter,
    cells_csv: BufWriter<File>,
    coupling_csv: BufWriter<File>,
    scales: OutputScales,
    force_unit_pn: Real,
    first: Vec<(Real, Real)>,
    /// Last raw and accumulated marker angle per cell.
    marker: Vec<(Real, Real)>,
    points: Vec<[f64; 3]>,
    vel: Vec<[f64; 3]>,
    force: Vec<[f64; 3]>,
    lambda: Vec<[f64; 3]>,
    fbuf: Vec<Vec3>,
}

impl std::fmt::Debug for CellOutput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CellOutput")
            .field("dir", &self.dir)
            .finish()
    }
}

const CELLS_HEADER: &str = "step,time,time_s,cell,cx,cy,cz,volume,area,volume_change,area_change,elastic_energy,energy_springs,energy_area,energy_volume,energy_bending,semi_a,semi_b,semi_c,inclination_deg,taylor_d,marker_angle";
const COUPLING_HEADER: &str = "step,time,slip,slip_rms,newton,krylov,residual_evaluations,max_displacement_h,fluid_s,solid_s,transfer_s,rigid_gmres,rigid_residual,rigid_s";

fn io(path: &Path, e: std::io::Error) -> String {
    format!("{}: {e}", path.display())
}

impl CellOutput {
    /// Opens the cell outputs in the run directory `dir` (which must exist). `force_unit_pn`
    /// converts solver forces to pN (1 for dimensionless cases).
    pub fn create(dir: &Path, scales: OutputScales, force_unit_pn: Real) -> Result<Self, String> {
        fs::create_dir_all(dir.join("cells")).map_err(|e| io(dir, e))?;
        let p = dir.join("cells.csv");
        let mut cells_csv = BufWriter::new(File::create(&p).map_err(|e| io(&p, e))?);
        writeln!(cells_csv, "{CELLS_HEADER}").map_err(|e| io(&p, e))?;
        let p = dir.join("coupling.csv");
        let mut coupling_csv = BufWriter::new(File::create(&p).map_err(|e| io(&p, e))?);
        writeln!(coupling_csv, "{COUPLING_HEADER}").map_err(|e| io(&p, e))?;
        let pvd = PvdWriter::create(dir.join("cells.pvd")).map_err(|e| e.to_string())?;
        Ok(Self::with(
            dir,
            pvd,
            cells_csv,
            coupling_csv,
            scales,
            force_unit_pn,
        ))
    }

    /// Reopens the cell outputs of run directory `dir` to continue after the step of the
    /// checkpoint `ckpt`: truncates `cells.csv`, `coupling.csv` and `cells.pvd` after that
    /// step, removes later `cells/*.vtp`, and restores the writer's state from `ckpt`.
    pub fn resume(
        dir: &Path,
        scales: OutputScales,
        force_unit_pn: Real,
        ckpt: &Checkpoint,
    ) -> Result<Self, String> {
        let step = ckpt.header.step;
        let pairs = |name: &str| -> Result<Vec<(Real, Real)>, String> {
            let v = ckpt
                .get(name)
                .ok_or_else(|| format!("{}: no '{name}' array", ckpt.source()))?;
            if v.len() % 2 != 0 {
                return Err(format!("{}: '{name}' has an odd length", ckpt.source()));
            }
            Ok(v.chunks_exact(2).map(|p| (p[0], p[1])).collect())
        };
        let (first, marker) = (pairs("output.cells.first")?, pairs("output.cells.marker")?);
        fs::create_dir_all(dir.join("cells")).map_err(|e| io(dir, e))?;
        let cells_csv = reopen_csv(&dir.join("cells.csv"), CELLS_HEADER, step)?;
        let coupling_csv = reopen_csv(&dir.join("coupling.csv"), COUPLING_HEADER, step)?;
        remove_step_files(&dir.join("cells"), "cell", ".vtp", step)?;
        let pvd = reopen_pvd(&dir.join("cells.pvd"), step)?;
        let mut out = Self::with(dir, pvd, cells_csv, coupling_csv, scales, force_unit_pn);
        out.first = first;
        out.marker = marker;
        Ok(out)
    }

    /// The writer state a continued `cells.csv` needs, as named checkpoint arrays.
    pub fn checkpoint_arrays(&self) -> Vec<(&'static str, Vec<f64>)> {
        let flat = |v: &[(Real, Real)]| v.iter().flat_map(|&(a, b)| [a, b]).collect();
        vec![
            ("output.cells.first", flat(&self.first)),
            ("output.cells.marker", flat(&self.marker)),
        ]
    }

    fn with(
        dir: &Path,
        pvd: PvdWriter,
        cells_csv: BufWriter<File>,
        coupling_csv: BufWriter<File>,
        scales: OutputScales,
        force_unit_pn: Real,
    ) -> Self {
        CellOutput {
            dir: dir.to_path_buf(),
            pvd,
            cells_csv,
            coupling_csv,
            scales,
            force_unit_pn,
            first: vec![],
            marker: vec![],
            points: vec![],
            vel: vec![],
            force: vec![],
            lambda: vec![],
            fbuf: vec![],
        }
    }

    /// Appends the per-cell and coupling rows of the current state.
    pub fn diagnostics(
        &mut self,
        solver: &CoupledSolver,
        state: &CoupledState,
        stats: Option<&CoupledStepStats>,
    ) -> Result<(), String> {
        let fs = &state.fluid;
        for (c, cs) in state.cells.iter().enumerate() {
            let mech = &solver.cells()[c];
            let Some(tri) = mech.triangles() else {
                continue;
            };
            let shape = shape_descriptors(tri, &cs.x);
            let (vol, area) = (shape.volume, surface_area(tri, &cs.x));
            if self.first.len() <= c {
                self.first.push((vol, area));
            }
            let (v0, a0) = self.first[c];
            let r = cs.x[0] - shape.centroid;
            let raw = r.y.atan2(r.x);
            if self.marker.len() <= c {
                self.marker.push((raw, raw));
            }
            let (last, acc) = self.marker[c];
            let mut d = raw - last;
            while d > std::f64::consts::PI {
                d -= 2.0 * std::f64::consts::PI;
            }
            while d < -std::f64::consts::PI {
                d += 2.0 * std::f64::consts::PI;
            }
            self.marker[c] = (raw, acc + d);
            let ctr = shape.centroid;
            let l = self.scales.length;
            let p = self.dir.join("cells.csv");
            let terms = mech
                .energy_terms(&cs.x)
                .map(|t| t.map(|v| format!("{v:.9e}")).unwrap_or_default());
            writeln!(
                self.cells_csv,
                "{},{:.12e},{:.12e},{c},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.3e},{:.3e},{:.9e},{},{},{},{},{:.6e},{:.6e},{:.6e},{:.4},{:.6e},{:.6e}",
                fs.step,
                fs.time,
                fs.time * self.scales.time,
                ctr.x * l,
                ctr.y * l,
                ctr.z * l,
                vol * l * l * l,
                area * l * l,
                vol / v0 - 1.0,
                area / a0 - 1.0,
                mech.energy(&cs.x),
                terms[0],
                terms[1],
                terms[2],
                terms[3],
                shape.semi_axes[0] * l,
                shape.semi_axes[1] * l,
                shape.semi_axes[2] * l,
                shape.inclination.to_degrees(),
                shape.taylor_deformation,
                acc + d
            )
            .map_err(|e| io(&p, e))?;
        }
        if let Some(s) = stats {
            let p = self.dir.join("coupling.csv");
            writeln!(
                self.coupling_csv,
                "{},{:.12e},{:.4e},{:.4e},{},{},{},{:.4e},{:.4e},{:.4e},{:.4e},{},{:.4e},{:.4e}",
                fs.step,
                fs.time,
                s.slip,
                s.slip_rms,
                s.newton_iterations,
                s.krylov_iterations,
                s.residual_evaluations,
                s.max_displacement,
                s.seconds[0],
                s.seconds[1],
                s.seconds[2],
                s.rigid_iterations,
                s.rigid_residual,
                s.rigid_seconds
            )
            .map_err(|e| io(&p, e))?;
        }
        self.cells_csv
            .flush()
            .and_then(|_| self.coupling_csv.flush())
            .map_err(|e| io(&self.dir, e))
    }

    /// Writes every cell's mesh with its point data and adds it to `cells.pvd`.
    pub fn write(&mut self, solver: &CoupledSolver, state: &CoupledState) -> Result<(), String> {
        let l = self.scales.length;
        let vs = self.scales.velocity;
        let fu = self.force_unit_pn;
        for (c, cs) in state.cells.iter().enumerate() {
            let mech = &solver.cells()[c];
            let Some(tri) = mech.triangles() else {
                continue;
            };
            let n = cs.x.len();
            self.fbuf.clear();
            self.fbuf.resize(n, Vec3::ZERO);
            mech.add_forces(&cs.x, &mut self.fbuf);
            let dt = state.dt_prev;
            self.points.clear();
            self.vel.clear();
            self.force.clear();
            self.lambda.clear();
            for k in 0..n {
                self.points.push((cs.x[k] * l).to_array());
                let u = if dt > 0.0 {
                    (cs.x[k] - cs.x_prev[k]) / dt
                } else {
                    Vec3::ZERO
                };
                self.vel.push((u * vs).to_array());
                self.force.push((self.fbuf[k] * fu).to_array());
                self.lambda.push((cs.lambda[k] * fu).to_array());
            }
            let name = format!("cell{c}_{:08}.vtp", state.fluid.step);
            let file = self.dir.join("cells").join(&name);
            write_vtp(
                &file,
                &TriangleMesh {
                    points: &self.points,
                    triangles: tri,
                },
                &[
                    DataArray::vectors3("velocity", &self.vel),
                    DataArray::vectors3("elastic_force", &self.force),
                    DataArray::vectors3("multiplier", &self.lambda),
                ],
                &[],
            )
            .map_err(|e| e.to_string())?;
            self.pvd
                .add_part(
                    state.fluid.time * self.scales.time,
                    c as u32,
                    &format!("cells/{name}"),
                )
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }
}
