//! Case-file sections for immersed cells: `[coupling]` and `[[cells]]`.
//!
//! ```toml
//! [coupling]
//! scheme = "dlm"            # dlm (default) | dlm-paper | ib
//! kernel = "cosine4"        # cosine4 (the paper) | peskin4 | roma3
//!
//! [[cells]]
//! shape = "rbc"             # rbc | sphere | ellipsoid | oblate-spheroid | mesh
//! vertices = 1000
//! center = ["0 um", "0 um", "0 um"]
//! rotation = [0, 0, 30]     # degrees about x, then y, then z
//! [cells.membrane]
//! shear_modulus = "6.3 uN/m"
//! bending_modulus = "2.4e-19 J"
//!
//! [[cells]]                 # a rigid cell: no [cells.membrane]
//! model = "rigid"           # membrane (default) | rigid
//! shape = "oblate-spheroid"
//! center = ["0 um", "0 um", "0 um"]
//! [cells.motion]            # optional: free (default) or prescribed
//! kind = "free"             # free: force = [...], torque = [...] (external, default 0)
//!                           # prescribed: velocity = [...] and angular_velocity = [...]
//! ```
//!
//! Units (physical cases): the mesh is built in µm, the membrane model works in µm and pN,
//! and the coupling sees it through [`cellflow_core::coupling::ScaledMembrane`] with the
//! solver length unit `L_c` (µm) and force unit `ρ U_c² L_c²` (pN). Conversions: 1 N/m =
//! 10⁶ pN/µm (shear and area moduli), 1 J = 10¹⁸ pN·µm (bending), 1 Pa = 1 pN/µm² (volume
//! modulus), 1/m = 10⁻⁶/µm (spontaneous curvature). Dimensionless cases take every number
//! in solver units (force unit 1, length unit 1); their membrane moduli default to the same
//! numbers as the physical defaults read in µm/pN, so give them explicitly.

use std::path::Path;

use cellflow_core::coupling::{
    ActiveForcing, Contact, ContactParams, CouplingParams, CouplingScheme, FluidResponse, Kernel,
    MembraneStep, Propulsion, PropulsionParams, RigidCorrection, RigidMotion, Transfer,
};
use cellflow_core::grid::{Grid, Topology};
use cellflow_core::membrane::generate::{self, EvansFung};
use cellflow_core::membrane::params::Terms;
use cellflow_core::membrane::viscosity::MembraneViscosity;
use cellflow_core::membrane::{MembraneParameters, TriMesh};
use cellflow_core::{Real, Vec3};
use serde::{Deserialize, Serialize};

use crate::config::{cerr, ConfigError, Quantity};
use crate::packing::{
    check_packing, min_cell_distance, pack, MeshRef, OverlapReport, PackError, PackMethod,
    PackRequest, STALL_ADVICE,
};
use crate::units::Dim;

/// `[coupling]`: how cells are coupled to the fluid.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSection {
    /// `dlm` (consistent DLM, default), `dlm-paper` (the paper's literal scheme), `ib`.
    #[serde(default)]
    pub scheme: SchemeName,
    /// Delta kernel.
    #[serde(default)]
    pub kernel: KernelName,
    /// Membrane/fluid density ratio ρ_r ≥ 1 (default 1.18; 1 for ib).
    #[serde(default)]
    pub density_ratio: Option<f64>,
    /// `c` of the effective nodal volume `ΔV = c h a₀` (default 8/3; dlm-paper 1).
    #[serde(default)]
    pub volume_factor: Option<f64>,
    /// Extrapolated predictor multiplier (default true for dlm).
    #[serde(default)]
    pub extrapolate: Option<bool>,
    /// Newton tolerance of the solid step, in grid spacings (default 1e-7).
    #[serde(default)]
    pub newton_tolerance: Option<f64>,
    /// Newton iterations allowed per step (default 30).
    #[serde(default)]
    pub max_newton: Option<usize>,
    /// Largest vertex displacement per step in grid spacings (default 1.5).
    #[serde(default)]
    pub max_displacement: Option<f64>,
    /// Relative GMRES tolerance of the rigid-body constraint (default 1e-4).
    #[serde(default)]
    pub rigid_tolerance: Option<f64>,
    /// GMRES iterations allowed per step for the rigid-body constraint (default 300).
    #[serde(default)]
    pub max_rigid_iterations: Option<usize>,
    /// Smallest distance between a rigid cell's constraint points, in grid spacings
    /// (default 1.3; 0 = every vertex).
    #[serde(default)]
    pub rigid_spacing: Option<f64>,
    /// Constrain rigid cells over their volume too (default false: the surface only).
    #[serde(default)]
    pub rigid_interior: Option<bool>,
    /// How the rigid constraint's correction reaches the fluid: `solve` (default) or
    /// `lagged`.
    #[serde(default)]
    pub rigid_correction: Option<RigidCorrectionName>,
    /// The fluid's response inside the dlm solid solve: `mass` (default) or `full`.
    #[serde(default)]
    pub fluid_response: Option<ResponseName>,
    /// The membrane's time scheme in the monolithic solve: `bdf2` (the default with
    /// `fluid_response = "full"`) or `backward-euler`; only with `fluid_response = "full"`.
    #[serde(default)]
    pub membrane_step: Option<MembraneStepName>,
}

/// Names of the membrane's time scheme in the monolithic solid solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MembraneStepName {
    /// Backward Euler, kernel at the midpoint (first order).
    BackwardEuler,
    /// BDF2, kernel at the end of the step (second order).
    Bdf2,
}

/// Names of the rigid constraint's correction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RigidCorrectionName {
    /// GMRES with the fluid's linear response inside.
    Solve,
    /// The dense body-mobility solve alone, the field's share lagged to the next step.
    Lagged,
}

/// Names of the fluid's response inside the dlm solid solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ResponseName {
    /// The fictitious-domain mass (partitioned DLM-IE).
    Mass,
    /// The fluid's full linear response (monolithic).
    Full,
}

/// Coupling scheme names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SchemeName {
    /// DLM-IE.
    #[default]
    Dlm,
    /// The paper's literal scheme.
    DlmPaper,
    /// Explicit immersed boundary.
    Ib,
}

/// Kernel names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KernelName {
    /// The paper's cosine kernel.
    Cosine4,
    /// Peskin's 4-point kernel (the default).
    #[default]
    Peskin4,
    /// The 3-point kernel.
    Roma3,
}

/// Shapes of generated cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShapeName {
    /// Evans–Fung biconcave red blood cell (`diameter`, default 7.82 µm).
    Rbc,
    /// Sphere (`diameter`).
    Sphere,
    /// Ellipsoid (`semi_axes`).
    Ellipsoid,
    /// Oblate spheroid, platelet (`diameter` = 2 × major semi-axis, `aspect` = minor/major).
    OblateSpheroid,
    /// A mesh file (`mesh`: OFF, PLY or OBJ, in µm, or solver units if dimensionless).
    Mesh,
}

/// Bending model names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BendingName {
    /// Jülicher's discrete Helfrich energy.
    #[default]
    Julicher,
    /// The paper's level-set/ENO bending force (`cellflow_core::levelset::bending`).
    LevelSet,
    /// No bending.
    Off,
}

/// The surface whose signed distance is the level set of the level-set bending force
/// (`cellflow_core::levelset::LevelSetSurface`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LevelSetSurfaceName {
    /// Quartic vertex patches: `Δ_Σ H` of first order in the edge length.
    #[default]
    QuarticPatches,
    /// Sextic vertex patches: `Δ_Σ H` of third order, about 1.3× the cost per evaluation (N = 1000).
    SexticPatches,
    /// The flat triangles (the paper's construction; `Δ_Σ H` does not converge).
    Triangles,
}

impl LevelSetSurfaceName {
    /// The core's surface.
    pub fn surface(self) -> cellflow_core::levelset::LevelSetSurface {
        use cellflow_core::levelset::LevelSetSurface as S;
        match self {
            LevelSetSurfaceName::QuarticPatches => S::Smooth,
            LevelSetSurfaceName::SexticPatches => S::SmoothSextic,
            LevelSetSurfaceName::Triangles => S::Mesh,
        }
    }
}

/// The stencil rule of the level-set bending force's ENO reconstructions
/// (`cellflow_core::levelset::Stencil`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LevelSetStencilName {
    /// Adaptive ENO stencils (the paper's): the force jumps where a stencil switches.
    #[default]
    Eno,
    /// Fixed central stencils of the same order: a force smooth in the positions.
    Centred,
}

impl LevelSetStencilName {
    /// The core's stencil rule.
    pub fn stencil(self) -> cellflow_core::levelset::Stencil {
        match self {
            LevelSetStencilName::Eno => cellflow_core::levelset::Stencil::Adaptive,
            LevelSetStencilName::Centred => cellflow_core::levelset::Stencil::Centred,
        }
    }
}

/// `[cells.membrane]`: physical membrane parameters (defaults: the RBC of
/// [`MembraneParameters::default`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MembraneSpec {
    /// Linear shear modulus µ₀ (N/m; default 6.3 µN/m).
    pub shear_modulus: Option<Quantity>,
    /// Bending modulus k_c (J; default 2.4e-19 J).
    pub bending_modulus: Option<Quantity>,
    /// Spontaneous curvature H₀ (1/m; default 0).
    pub spontaneous_curvature: Option<Quantity>,
    /// Shape memory: bend about the generated shape's own curvature (default false).
    pub reference_curvature: Option<bool>,
    /// Temperature (K; default 296 K).
    pub temperature: Option<Quantity>,
    /// x₀ = l₀/l_max (default 1/2.2).
    pub x0: Option<f64>,
    /// POW exponent m (default 2).
    pub pow_exponent: Option<f64>,
    /// Local area modulus k_t (N/m).
    pub local_area_modulus: Option<Quantity>,
    /// Global area modulus k_s (N/m).
    pub global_area_modulus: Option<Quantity>,
    /// Volume modulus k_v (Pa).
    pub volume_modulus: Option<Quantity>,
    /// Surface shear viscosity η_s of the membrane (N·s/m, e.g. "0.7e-7 N*s/m"; default 0:
    /// purely elastic). Explicit IB only.
    pub shear_viscosity: Option<Quantity>,
    /// Surface dilatational viscosity η_d of the membrane (N·s/m; default 0).
    pub dilatational_viscosity: Option<Quantity>,
    /// Bending model.
    #[serde(default)]
    pub bending: BendingName,
    /// Surface of the level-set bending force's level set (only with `bending =
    /// "level-set"`; default quartic patches).
    #[serde(default)]
    pub level_set_surface: Option<LevelSetSurfaceName>,
    /// Stencil rule of the level-set bending force (only with `bending = "level-set"`;
    /// default ENO).
    #[serde(default)]
    pub level_set_stencil: Option<LevelSetStencilName>,
}

/// The mechanical model of a `[[cells]]` entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CellModel {
    /// A deformable membrane (`[cells.membrane]`).
    #[default]
    Membrane,
    /// A rigid body ([`cellflow_core::coupling::RigidBody`]), no elastic moduli.
    Rigid,
}

impl CellModel {
    fn is_membrane(&self) -> bool {
        *self == CellModel::Membrane
    }
}

/// How a rigid cell moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotionKind {
    /// Moved by the fluid (force- and torque-free unless `force`/`torque` are given).
    #[default]
    Free,
    /// Velocity and angular velocity prescribed.
    Prescribed,
}

/// `[cells.motion]` of a rigid cell.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionSpec {
    /// `free` (default) or `prescribed`.
    #[serde(default)]
    pub kind: MotionKind,
    /// Centroid velocity (prescribed; all three components).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<[Quantity; 3]>,
    /// Angular velocity (1/s; prescribed; all three components).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angular_velocity: Option<[Quantity; 3]>,
    /// External force on a free body (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force: Option<[Quantity; 3]>,
    /// External torque about the centroid of a free body (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque: Option<[Quantity; 3]>,
}

/// One `[[cells]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellSpec {
    /// `membrane` (default) or `rigid`.
    #[serde(default, skip_serializing_if = "CellModel::is_membrane")]
    pub model: CellModel,
    /// How a rigid cell moves (rigid cells only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<MotionSpec>,
    /// The shape.
    pub shape: ShapeName,
    /// Vertex count of a generated shape (default 1000; any count ≥ 12).
    #[serde(default)]
    pub vertices: Option<usize>,
    /// Diameter (rbc, sphere, oblate-spheroid).
    #[serde(default)]
    pub diameter: Option<Quantity>,
    /// Semi-axes (ellipsoid).
    #[serde(default)]
    pub semi_axes: Option<[Quantity; 3]>,
    /// Minor/major axis ratio (oblate-spheroid).
    #[serde(default)]
    pub aspect: Option<f64>,
    /// Mesh file (shape = "mesh"), relative to the case file.
    #[serde(default)]
    pub mesh: Option<String>,
    /// Centre of the cell.
    pub center: [Quantity; 3],
    /// Rotation in degrees about x, then y, then z (applied about the cell centre).
    #[serde(default)]
    pub rotation: Option<[f64; 3]>,
    /// Membrane parameters.
    #[serde(default)]
    pub membrane: MembraneSpec,
    /// Active propulsion (a swimming bacterium, SPEC §4.6).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub propulsion: Option<PropulsionSpec>,
    /// Interior-to-exterior viscosity ratio λ (default 1: the fluid's own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub viscosity_ratio: Option<f64>,
    /// Interior viscosity (physical cases; the ratio to `fluid.viscosity` is λ).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interior_viscosity: Option<Quantity>,
}

/// `[cells.propulsion]`: the force- and torque-free swimmer of
/// [`cellflow_core::coupling::Propulsion`] — thrust +r d on the body, −r d on a bundle of
/// points behind it, optional torque dipole ±T d.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PropulsionSpec {
    /// Thrust r (force, ≥ 0).
    pub thrust: Quantity,
    /// Bundle length L (length, > 0).
    pub bundle_length: Quantity,
    /// Bundle stations N (default 8).
    #[serde(default)]
    pub bundle_points: Option<usize>,
    /// Gap between the body's rear and the bundle (length ≥ 0; default 2 grid spacings).
    #[serde(default)]
    pub bundle_gap: Option<Quantity>,
    /// Ring radius of the bundle points (length ≥ 0; default 0 without torque, 2 grid
    /// spacings with).
    #[serde(default)]
    pub bundle_radius: Option<Quantity>,
    /// Torque T about the propulsion axis on the body, −T on the bundle (energy units, e.g.
    /// "0.2 pN*um"; default 0).
    #[serde(default)]
    pub torque: Option<Quantity>,
    /// Tilt of the propulsion axis from the body axis, degrees in (−90, 90) (default 0).
    #[serde(default)]
    pub tilt: Option<f64>,
}

/// `[contact]`: short-range repulsion between cells and from the walls
/// ([`cellflow_core::coupling::contact`]): `U(r) = ε (1 − r/r_c)²` for `r < r_c`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSection {
    /// Strength ε (energy, e.g. "1e-19 J" or "0.1 pN*um").
    pub strength: Quantity,
    /// Cutoff r_c (length; default one grid spacing).
    #[serde(default)]
    pub cutoff: Option<Quantity>,
    /// Also repel vertices from the walls of bounded axes (default true).
    #[serde(default)]
    pub walls: Option<bool>,
}

/// `[packing]`: place many copies of one shape at random, without overlap; the packed cells
/// follow the `[[cells]]` entries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PackingSection {
    /// Number of cells (or `volume_fraction`).
    #[serde(default)]
    pub count: Option<usize>,
    /// Target volume fraction of the box, in (0, 1) (or `count`).
    #[serde(default)]
    pub volume_fraction: Option<f64>,
    /// The shape (default rbc).
    #[serde(default)]
    pub shape: Option<ShapeName>,
    /// Vertex count per cell (default 1000).
    #[serde(default)]
    pub vertices: Option<usize>,
    /// Diameter (rbc, sphere, oblate-spheroid).
    #[serde(default)]
    pub diameter: Option<Quantity>,
    /// Semi-axes (ellipsoid).
    #[serde(default)]
    pub semi_axes: Option<[Quantity; 3]>,
    /// Minor/major axis ratio (oblate-spheroid).
    #[serde(default)]
    pub aspect: Option<f64>,
    /// Mesh file (shape = "mesh").
    #[serde(default)]
    pub mesh: Option<String>,
    /// Seed of the random positions and orientations (default 1).
    #[serde(default)]
    pub seed: Option<u64>,
    /// Smallest vertex distance between cells (length; default the contact cutoff, else
    /// one grid spacing).
    #[serde(default)]
    pub min_gap: Option<Quantity>,
    /// Placement attempts per cell before giving up (default 2000).
    #[serde(default)]
    pub attempts: Option<usize>,
    /// `random` (default) or `aligned`: every cell keeps the generated shape's orientation
    /// (denser packings; an RBC's axis is z).
    #[serde(default)]
    pub orientation: Option<Orientation>,
    /// `rsa` (default): random sequential addition; `compress`: random addition of shrunk
    /// cells, then growth to full size with rigid-body overlap relaxation (denser).
    #[serde(default)]
    pub method: Option<PackMethodName>,
    /// Membrane parameters of every packed cell.
    #[serde(default)]
    pub membrane: MembraneSpec,
    /// `membrane` (default) or `rigid` (free, force- and torque-free) for every packed cell.
    #[serde(default)]
    pub model: CellModel,
    /// Interior-to-exterior viscosity ratio of every packed cell (default 1).
    #[serde(default)]
    pub viscosity_ratio: Option<f64>,
    /// Interior viscosity of every packed cell (physical cases).
    #[serde(default)]
    pub interior_viscosity: Option<Quantity>,
}

/// Orientation of packed cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Orientation {
    /// Uniformly random.
    Random,
    /// The generated shape's orientation for every cell.
    Aligned,
}

/// Packing methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PackMethodName {
    /// Random sequential addition (jams near 16 % for randomly oriented RBCs).
    Rsa,
    /// Dilute random addition, then compression with rigid-body relaxation.
    Compress,
}

/// What a `[packing]` section produced.
#[derive(Debug, Clone, PartialEq)]
pub struct PackingReport {
    /// Cells placed.
    pub count: usize,
    /// Requested volume fraction (`None` when a count was asked).
    pub requested_fraction: Option<Real>,
    /// Volume fraction of the packed cells.
    pub achieved_fraction: Real,
    /// Smallest vertex distance between packed cells.
    pub min_distance: Real,
    /// The vertex gap enforced.
    pub gap: Real,
    /// Placement attempts.
    pub attempts: usize,
    /// Seed.
    pub seed: u64,
    /// The method used.
    pub method: PackMethodName,
    /// Cell size (relative) at which the compression started (1 without compression).
    pub initial_scale: Real,
    /// Relaxation sweeps of the compression.
    pub sweeps: usize,
    /// The overlap check of the final packing (passed, or the packing is refused).
    pub check: OverlapReport,
    /// Wall time of the packing and its check, in seconds.
    pub seconds: Real,
    /// The packed cells as `[[cells]]` entries (what the section expands to).
    pub cells: Vec<CellSpec>,
}

/// A cell ready to build: its mesh (membrane units: µm, or solver units if dimensionless),
/// the stress-free reference (the mesh itself), parameters, and the solver-unit positions.
#[derive(Debug, Clone)]
pub struct ResolvedCell {
    /// The mesh in membrane units, centred and rotated.
    pub mesh: TriMesh,
    /// Membrane parameters in µm/pN (solver units for dimensionless cases).
    pub parameters: MembraneParameters,
    /// Initial positions in solver units.
    pub positions: Vec<Vec3>,
    /// Solver length unit in membrane length units.
    pub length_unit: Real,
    /// Solver force unit in membrane force units.
    pub force_unit: Real,
    /// The bending model.
    pub bending: BendingName,
    /// The level set's surface (used with [`BendingName::LevelSet`]).
    pub level_set_surface: LevelSetSurfaceName,
    /// The level-set force's stencil rule (used with [`BendingName::LevelSet`]).
    pub level_set_stencil: LevelSetStencilName,
    /// Propulsion in solver units, if the cell swims.
    pub propulsion: Option<PropulsionParams>,
    /// The motion in solver units, if the cell is rigid.
    pub rigid: Option<RigidMotion>,
    /// Interior-to-exterior viscosity ratio λ (1: the fluid's own).
    pub viscosity_ratio: Real,
    /// The membrane's surface viscosities in solver units (force × time / length).
    pub membrane_viscosity: MembraneViscosity,
}

/// Resolves `[coupling]` into the core's parameters.
pub fn resolve_coupling(c: &CouplingSection, file: &str) -> Result<CouplingParams, ConfigError> {
    let mut p = match c.scheme {
        SchemeName::Dlm => CouplingParams::dlm(),
        SchemeName::DlmPaper => CouplingParams::dlm_paper(),
        SchemeName::Ib => CouplingParams::ib(),
    };
    p.kernel = match c.kernel {
        KernelName::Cosine4 => Kernel::Cosine4,
        KernelName::Peskin4 => Kernel::Peskin4,
        KernelName::Roma3 => Kernel::Roma3,
    };
    if let Some(v) = c.density_ratio {
        if !(v.is_finite() && v >= 1.0) {
            return Err(cerr(
                file,
                "coupling.density_ratio",
                format!("must be ≥ 1, got {v}"),
            ));
        }
        if p.scheme == CouplingScheme::DlmPaper && v <= 1.0 {
            return Err(cerr(
                file,
                "coupling.density_ratio",
                "the literal scheme (dlm-paper) is singular at density ratio 1; use > 1 or scheme = \"dlm\"",
            ));
        }
        p.density_ratio = v;
    }
    if let Some(v) = c.volume_factor {
        if !(v.is_finite() && v > 0.0) {
            return Err(cerr(
                file,
                "coupling.volume_factor",
                format!("must be positive, got {v}"),
            ));
        }
        p.volume_factor = v;
    }
    if let Some(v) = c.extrapolate {
        p.extrapolate = v;
    }
    if let Some(v) = c.newton_tolerance {
        if !(v.is_finite() && v > 0.0 && v < 0.1) {
            return Err(cerr(
                file,
                "coupling.newton_tolerance",
                format!("must lie in (0, 0.1) grid spacings, got {v}"),
            ));
        }
        p.newton.tolerance = v;
    }
    if let Some(v) = c.max_newton {
        if v == 0 || v > 1000 {
            return Err(cerr(file, "coupling.max_newton", "must lie in 1..=1000"));
        }
        p.newton.max_newton = v;
    }
    if let Some(v) = c.max_displacement {
        if !(v.is_finite() && v > 0.0) {
            return Err(cerr(file, "coupling.max_displacement", "must be positive"));
        }
        p.max_displacement = v;
    }
    if let Some(v) = c.rigid_tolerance {
        if !(v.is_finite() && v > 0.0 && v < 1.0) {
            return Err(cerr(
                file,
                "coupling.rigid_tolerance",
                format!("must lie in (0, 1), got {v}"),
            ));
        }
        p.rigid.rtol = v;
    }
    if let Some(v) = c.max_rigid_iterations {
        if v == 0 || v > 10_000 {
            return Err(cerr(
                file,
                "coupling.max_rigid_iterations",
                "must lie in 1..=10000",
            ));
        }
        p.rigid.max_iterations = v;
    }
    if let Some(v) = c.rigid_spacing {
        if !(v.is_finite() && v >= 0.0) {
            return Err(cerr(
                file,
                "coupling.rigid_spacing",
                format!("must be ≥ 0 grid spacings, got {v}"),
            ));
        }
        p.rigid_spacing = v;
    }
    if let Some(v) = c.rigid_interior {
        p.rigid_interior = v;
    }
    if let Some(r) = c.rigid_correction {
        p.rigid_correction = match r {
            RigidCorrectionName::Solve => RigidCorrection::Solve,
            RigidCorrectionName::Lagged => RigidCorrection::Lagged,
        };
    }
    if let Some(r) = c.fluid_response {
        p.fluid_response = match r {
            ResponseName::Mass => FluidResponse::Mass,
            ResponseName::Full => FluidResponse::Full,
        };
        if p.fluid_response == FluidResponse::Full && p.scheme != CouplingScheme::DlmIe {
            return Err(cerr(
                file,
                "coupling.fluid_response",
                format!(
                    "\"full\" is a solid solve of scheme = \"dlm\"; scheme \"{}\" has none (ib moves with the fluid, dlm-paper lags the multiplier)",
                    p.scheme.name()
                ),
            ));
        }
    }
    // The monolithic solve's default time scheme is BDF2 (measured: the tank-treading
    // case at 10× its Δt, θ̄ 0.32° from ib's against backward Euler's 0.98°, guide §5).
    if p.fluid_response == FluidResponse::Full {
        p.membrane_step = MembraneStep::Bdf2;
    }
    if let Some(m) = c.membrane_step {
        p.membrane_step = match m {
            MembraneStepName::BackwardEuler => MembraneStep::BackwardEuler,
            MembraneStepName::Bdf2 => MembraneStep::Bdf2,
        };
        if p.fluid_response != FluidResponse::Full {
            return Err(cerr(
                file,
                "coupling.membrane_step",
                format!(
                    "\"{}\" is a time scheme of the monolithic solid solve: set coupling.fluid_response = \"full\" (and scheme = \"dlm\")",
                    p.membrane_step.name()
                ),
            ));
        }
    }
    Ok(p)
}

fn opt_si(
    q: &Option<Quantity>,
    file: &str,
    key: &str,
    dim: Dim,
    dimless: bool,
) -> Result<Option<f64>, ConfigError> {
    q.as_ref()
        .map(|q| q.si(file, key, dim, dimless))
        .transpose()
}

/// Rotates `p` by `deg` degrees about x, then y, then z.
fn rotate(p: Vec3, deg: [f64; 3]) -> Vec3 {
    let [ax, ay, az] = deg.map(|d| d.to_radians());
    let (s, c) = ax.sin_cos();
    let p = Vec3::new(p.x, c * p.y - s * p.z, s * p.y + c * p.z);
    let (s, c) = ay.sin_cos();
    let p = Vec3::new(c * p.x + s * p.z, p.y, -s * p.x + c * p.z);
    let (s, c) = az.sin_cos();
    Vec3::new(c * p.x - s * p.y, s * p.x + c * p.y, p.z)
}

/// Resolves the `[[cells]]` list: builds every mesh, converts units, and checks that each
/// cell lies inside the domain and clear of the walls by the kernel half-width.
#[allow(clippy::too_many_arguments)]
pub fn resolve_cells(
    cells: &[CellSpec],
    file: &str,
    case_dir: Option<&Path>,
    dimless: bool,
    length_scale: Real,
    velocity_scale: Real,
    force_scale_n: Real,
    grid: &Grid,
    coupling: &CouplingParams,
    fluid_viscosity: Real,
) -> Result<Vec<ResolvedCell>, ConfigError> {
    // Membrane length unit: µm (physical) or solver units.
    let to_membrane_len = if dimless { 1.0 } else { 1e6 };
    let length_unit = if dimless { 1.0 } else { length_scale * 1e6 };
    let force_unit = if dimless { 1.0 } else { force_scale_n * 1e12 };
    let transfer = Transfer::new(grid, coupling.kernel);
    let mut out = Vec::with_capacity(cells.len());
    // The last generated mesh (packed cells share one shape: generate it once).
    let mut cache: Option<(CellSpec, TriMesh)> = None;
    for (ci, c) in cells.iter().enumerate() {
        let key = |k: &str| format!("cells[{ci}].{k}");
        let mesh = match &cache {
            Some((prev, m)) if same_shape(prev, c) => m.clone(),
            _ => {
                let m = generate_mesh(c, ci, file, case_dir, dimless)?;
                cache = Some((c.clone(), m.clone()));
                m
            }
        };
        // Place: rotate about the mesh centroid, then move the centroid to `center`.
        let mut centre = [0.0; 3];
        for a in 0..3 {
            centre[a] =
                c.center[a].si(file, &key(&format!("center[{a}]")), Dim::LENGTH, dimless)?
                    * to_membrane_len;
        }
        let rot = c.rotation.unwrap_or([0.0; 3]);
        if let Some(r) = c.rotation {
            if !r.iter().all(|x| x.is_finite()) {
                return Err(cerr(file, &key("rotation"), "must be finite"));
            }
        }
        let c0: Vec3 = mesh.vertices().iter().copied().sum::<Vec3>() / mesh.vertex_count() as Real;
        let placed: Vec<Vec3> = mesh
            .vertices()
            .iter()
            .map(|p| rotate(*p - c0, rot) + Vec3::from_array(centre))
            .collect();
        let mesh = mesh
            .with_positions(placed)
            .map_err(|e| cerr(file, &key("shape"), e.to_string()))?;
        let rigid = resolve_motion(
            c,
            ci,
            file,
            dimless,
            length_scale,
            velocity_scale,
            force_scale_n,
        )?;
        // Membrane parameters.
        let m = &c.membrane;
        let mut p = MembraneParameters::default();
        let (f_tension, f_energy, f_pressure, f_curv) = if dimless {
            (1.0, 1.0, 1.0, 1.0)
        } else {
            (1e6, 1e18, 1.0, 1e-6)
        };
        let mk = |k: &str| format!("cells[{ci}].membrane.{k}");
        let non_negative = |v: f64, k: &str| -> Result<f64, ConfigError> {
            if v.is_finite() && v >= 0.0 {
                Ok(v)
            } else {
                Err(cerr(file, &mk(k), format!("must be ≥ 0, got {v}")))
            }
        };
        if let Some(v) = opt_si(
            &m.shear_modulus,
            file,
            &mk("shear_modulus"),
            Dim::TENSION,
            dimless,
        )? {
            if !(v.is_finite() && v > 0.0) {
                return Err(cerr(
                    file,
                    &mk("shear_modulus"),
                    format!("must be positive, got {v}"),
                ));
            }
            p.shear_modulus = v * f_tension;
        }
        if let Some(v) = opt_si(
            &m.bending_modulus,
            file,
            &mk("bending_modulus"),
            Dim::ENERGY,
            dimless,
        )? {
            p.bending_modulus = non_negative(v, "bending_modulus")? * f_energy;
        }
        if let Some(v) = opt_si(
            &m.spontaneous_curvature,
            file,
            &mk("spontaneous_curvature"),
            Dim(-1, 0, 0, 0),
            dimless,
        )? {
            p.spontaneous_curvature = v * f_curv;
        }
        if let Some(v) = opt_si(
            &m.temperature,
            file,
            &mk("temperature"),
            Dim::TEMPERATURE,
            dimless,
        )? {
            if !(v > 0.0) {
                return Err(cerr(file, &mk("temperature"), "must be positive"));
            }
            p.temperature = v;
        }
        if let Some(v) = m.x0 {
            p.x0 = v;
        }
        if let Some(v) = m.pow_exponent {
            p.pow_exponent = v;
        }
        if let Some(v) = m.reference_curvature {
            if v && m.bending != BendingName::Julicher {
                return Err(cerr(
                    file,
                    &mk("reference_curvature"),
                    "shape memory needs bending = \"julicher\"",
                ));
            }
            p.reference_curvature = v;
        }
        for (key, given) in [
            ("level_set_surface", m.level_set_surface.is_some()),
            ("level_set_stencil", m.level_set_stencil.is_some()),
        ] {
            if given && m.bending != BendingName::LevelSet {
                return Err(cerr(
                    file,
                    &mk(key),
                    "applies to the level-set bending force only: set bending = \"level-set\" \
                     or remove the key",
                ));
            }
        }
        if let Some(v) = opt_si(
            &m.local_area_modulus,
            file,
            &mk("local_area_modulus"),
            Dim::TENSION,
            dimless,
        )? {
            p.local_area_modulus = non_negative(v, "local_area_modulus")? * f_tension;
        }
        if let Some(v) = opt_si(
            &m.global_area_modulus,
            file,
            &mk("global_area_modulus"),
            Dim::TENSION,
            dimless,
        )? {
            p.global_area_modulus = non_negative(v, "global_area_modulus")? * f_tension;
        }
        if let Some(v) = opt_si(
            &m.volume_modulus,
            file,
            &mk("volume_modulus"),
            Dim(-1, -2, 1, 0),
            dimless,
        )? {
            p.volume_modulus = non_negative(v, "volume_modulus")? * f_pressure;
        }
        p.terms = Terms {
            bending: m.bending != BendingName::Off && p.bending_modulus > 0.0,
            ..Terms::default()
        };
        p.validate()
            .map_err(|e| cerr(file, &format!("cells[{ci}].membrane"), e.to_string()))?;
        let positions: Vec<Vec3> = mesh.vertices().iter().map(|v| *v / length_unit).collect();
        transfer.check_positions(&positions).map_err(|e| {
            cerr(
                file,
                &key("center"),
                format!(
                    "vertex {} would lie {}; move the cell or enlarge the domain",
                    e.vertex, e.why
                ),
            )
        })?;
        // Along a periodic axis the cell, widened by the kernel on both sides, must fit in
        // one period: otherwise it spreads onto and reads from its own periodic image.
        let clearance = transfer.wall_clearance();
        for a in 0..3 {
            if grid.topology()[a] != Topology::Periodic {
                continue;
            }
            let (lo, hi) = positions
                .iter()
                .fold((Real::INFINITY, Real::NEG_INFINITY), |(l, h), p| {
                    (l.min(p[a]), h.max(p[a]))
                });
            let limit = grid.lengths()[a] - 2.0 * clearance[a];
            if hi - lo > limit {
                let axis = ["x", "y", "z"][a];
                let u = if dimless { "" } else { " um" };
                return Err(cerr(
                    file,
                    &key("shape"),
                    format!(
                        "the cell spans {:.4e}{u} along the periodic axis {axis}, more than the period {:.4e}{u} less the kernel width 2 × {:.4e}{u}: it would overlap its own periodic image; enlarge the domain along {axis}, shrink or rotate the cell",
                        (hi - lo) * length_unit,
                        grid.lengths()[a] * length_unit,
                        clearance[a] * length_unit
                    ),
                ));
            }
        }
        let propulsion = match &c.propulsion {
            Some(ps) => Some(resolve_propulsion(
                ps,
                &PropulsionContext {
                    file,
                    ci,
                    dimless,
                    to_membrane_len,
                    length_unit,
                    force_unit,
                    grid,
                    transfer: &transfer,
                },
                &mesh,
                &positions,
            )?),
            None => None,
        };
        let viscosity_ratio =
            interior_viscosity_ratio(c, &key, file, dimless, fluid_viscosity, rigid.is_some())?;
        // Membrane viscosity: N·s/m → solver force × time / length = force · (1/velocity).
        let to_solver_viscosity = if dimless {
            1.0
        } else {
            velocity_scale / force_scale_n
        };
        let mut membrane_viscosity = MembraneViscosity::NONE;
        for (name, q, slot) in [
            (
                "shear_viscosity",
                &m.shear_viscosity,
                &mut membrane_viscosity.shear,
            ),
            (
                "dilatational_viscosity",
                &m.dilatational_viscosity,
                &mut membrane_viscosity.dilatational,
            ),
        ] {
            let Some(v) = opt_si(q, file, &mk(name), Dim::SURFACE_VISCOSITY, dimless)? else {
                continue;
            };
            let v = non_negative(v, name)?;
            if v != 0.0 && rigid.is_some() {
                return Err(cerr(
                    file,
                    &mk(name),
                    "a rigid cell has no deforming membrane to dissipate in",
                ));
            }
            if v != 0.0 && coupling.scheme != CouplingScheme::Ib {
                return Err(cerr(
                    file,
                    &mk(name),
                    format!(
                        "a membrane viscosity needs coupling.scheme = \"ib\" (the {} solid \
                         solve does not carry it)",
                        coupling.scheme.name()
                    ),
                ));
            }
            *slot = v * to_solver_viscosity;
        }
        out.push(ResolvedCell {
            membrane_viscosity,
            viscosity_ratio,
            mesh,
            parameters: p,
            positions,
            length_unit,
            force_unit,
            bending: m.bending,
            level_set_surface: m.level_set_surface.unwrap_or_default(),
            level_set_stencil: m.level_set_stencil.unwrap_or_default(),
            propulsion,
            rigid,
        });
    }
    Ok(out)
}

/// The viscosity ratio λ of entry `c`: `viscosity_ratio`, or `interior_viscosity` over the
/// fluid's (physical cases), or 1.
fn interior_viscosity_ratio(
    c: &CellSpec,
    key: &dyn Fn(&str) -> String,
    file: &str,
    dimless: bool,
    fluid_viscosity: Real,
    rigid: bool,
) -> Result<Real, ConfigError> {
    let ratio = match (c.viscosity_ratio, &c.interior_viscosity) {
        (Some(_), Some(_)) => {
            return Err(cerr(
                file,
                &key("interior_viscosity"),
                "give viscosity_ratio or interior_viscosity, not both",
            ))
        }
        (Some(r), None) => {
            if !(r.is_finite() && r > 0.0) {
                return Err(cerr(
                    file,
                    &key("viscosity_ratio"),
                    format!("must be positive and finite, got {r}"),
                ));
            }
            r
        }
        (None, Some(q)) => {
            if dimless {
                return Err(cerr(
                    file,
                    &key("interior_viscosity"),
                    "dimensionless cases give viscosity_ratio (the fluid's viscosity is 1/Re)",
                ));
            }
            let mu = q.si(file, &key("interior_viscosity"), Dim::VISCOSITY, false)?;
            if !(mu > 0.0) {
                return Err(cerr(
                    file,
                    &key("interior_viscosity"),
                    format!("must be positive, got {mu} Pa*s"),
                ));
            }
            mu / fluid_viscosity
        }
        (None, None) => 1.0,
    };
    if rigid && ratio != 1.0 {
        let k = if c.viscosity_ratio.is_some() {
            "viscosity_ratio"
        } else {
            "interior_viscosity"
        };
        return Err(cerr(
            file,
            &key(k),
            "a rigid cell has no interior flow, so no interior viscosity",
        ));
    }
    Ok(ratio)
}

/// The rigid motion of entry `ci` in solver units (`None` for a membrane cell), with the
/// refusals of what a rigid cell cannot have (moduli, propulsion, a half-prescribed motion).
fn resolve_motion(
    c: &CellSpec,
    ci: usize,
    file: &str,
    dimless: bool,
    length_scale: Real,
    velocity_scale: Real,
    force_scale_n: Real,
) -> Result<Option<RigidMotion>, ConfigError> {
    let key = |k: &str| format!("cells[{ci}].{k}");
    if c.model == CellModel::Membrane {
        if c.motion.is_some() {
            return Err(cerr(
                file,
                &key("motion"),
                "applies to rigid cells only: set model = \"rigid\" or remove [cells.motion]",
            ));
        }
        return Ok(None);
    }
    if c.membrane != MembraneSpec::default() {
        return Err(cerr(
            file,
            &key("membrane"),
            "a rigid cell has no elastic moduli: remove [cells.membrane], or set model = \"membrane\"",
        ));
    }
    if c.propulsion.is_some() {
        return Err(cerr(
            file,
            &key("propulsion"),
            "propulsion is not available for rigid cells",
        ));
    }
    let (lc, uc) = if dimless {
        (1.0, 1.0)
    } else {
        (length_scale, velocity_scale)
    };
    let f_scale = if dimless { 1.0 } else { force_scale_n };
    let vec3 = |q: &Option<[Quantity; 3]>, k: &str, dim: Dim, scale: Real| {
        q.as_ref()
            .map(|q| -> Result<Vec3, ConfigError> {
                let mut v = Vec3::ZERO;
                for a in 0..3 {
                    let x = q[a].si(file, &key(&format!("motion.{k}[{a}]")), dim, dimless)?;
                    if !x.is_finite() {
                        return Err(cerr(
                            file,
                            &key(&format!("motion.{k}[{a}]")),
                            "must be finite",
                        ));
                    }
                    v[a] = x / scale;
                }
                Ok(v)
            })
            .transpose()
    };
    let m = c.motion.clone().unwrap_or_default();
    let velocity = vec3(&m.velocity, "velocity", Dim::VELOCITY, uc)?;
    let angular = vec3(&m.angular_velocity, "angular_velocity", Dim::RATE, uc / lc)?;
    let force = vec3(&m.force, "force", Dim::FORCE, f_scale)?;
    let torque = vec3(&m.torque, "torque", Dim::ENERGY, f_scale * lc)?;
    Ok(Some(match m.kind {
        MotionKind::Free => {
            for (given, k) in [
                (velocity.is_some(), "velocity"),
                (angular.is_some(), "angular_velocity"),
            ] {
                if given {
                    return Err(cerr(
                        file,
                        &key(&format!("motion.{k}")),
                        "a free body's motion is the fluid's answer: set kind = \"prescribed\" \
                         or remove the key",
                    ));
                }
            }
            RigidMotion::Free {
                force: force.unwrap_or(Vec3::ZERO),
                torque: torque.unwrap_or(Vec3::ZERO),
            }
        }
        MotionKind::Prescribed => {
            for (given, k) in [(force.is_some(), "force"), (torque.is_some(), "torque")] {
                if given {
                    return Err(cerr(
                        file,
                        &key(&format!("motion.{k}")),
                        "a prescribed motion takes whatever load it needs: remove the key or \
                         set kind = \"free\"",
                    ));
                }
            }
            match (velocity, angular) {
                (Some(v), Some(w)) => RigidMotion::Prescribed {
                    velocity: v,
                    angular_velocity: w,
                },
                (v, _) => {
                    let missing = if v.is_none() {
                        "velocity"
                    } else {
                        "angular_velocity"
                    };
                    return Err(cerr(
                        file,
                        &key(&format!("motion.{missing}")),
                        "a prescribed motion needs both velocity and angular_velocity (a \
                         component left out would be a free axis; give 0 to hold it)",
                    ));
                }
            }
        }
    }))
}

/// Whether two entries generate the same mesh (before placement).
fn same_shape(a: &CellSpec, b: &CellSpec) -> bool {
    a.shape == b.shape
        && a.vertices == b.vertices
        && a.diameter == b.diameter
        && a.semi_axes == b.semi_axes
        && a.aspect == b.aspect
        && a.mesh == b.mesh
        && a.shape != ShapeName::Mesh
}

/// The unplaced mesh of entry `ci` in membrane units (µm, or solver units if dimensionless).
fn generate_mesh(
    c: &CellSpec,
    ci: usize,
    file: &str,
    case_dir: Option<&Path>,
    dimless: bool,
) -> Result<TriMesh, ConfigError> {
    let to_membrane_len = if dimless { 1.0 } else { 1e6 };
    let key = |k: &str| format!("cells[{ci}].{k}");
    let nv = c.vertices.unwrap_or(1000);
    if c.shape != ShapeName::Mesh && !(12..=2_000_000).contains(&nv) {
        return Err(cerr(
            file,
            &key("vertices"),
            format!("must lie in 12..=2000000, got {nv}"),
        ));
    }
    let len = |q: &Option<Quantity>, k: &str| -> Result<Option<f64>, ConfigError> {
        Ok(opt_si(q, file, &key(k), Dim::LENGTH, dimless)?.map(|v| v * to_membrane_len))
    };
    let positive = |v: f64, k: &str| -> Result<f64, ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(cerr(file, &key(k), format!("must be positive, got {v}")))
        }
    };
    let gen = |r: Result<TriMesh, generate::GenerateError>| {
        r.map_err(|e| cerr(file, &key("shape"), e.to_string()))
    };
    let mesh = match c.shape {
        ShapeName::Rbc => {
            let mut ef = EvansFung::default();
            if let Some(d) = len(&c.diameter, "diameter")? {
                ef.diameter = positive(d, "diameter")?;
            }
            gen(generate::evans_fung_rbc(nv, ef))?
        }
        ShapeName::Sphere => {
            let d = len(&c.diameter, "diameter")?
                .ok_or_else(|| cerr(file, &key("diameter"), "required for a sphere"))?;
            gen(generate::sphere(nv, 0.5 * positive(d, "diameter")?))?
        }
        ShapeName::Ellipsoid => {
            let q = c
                .semi_axes
                .as_ref()
                .ok_or_else(|| cerr(file, &key("semi_axes"), "required for an ellipsoid"))?;
            let mut s = [0.0; 3];
            for a in 0..3 {
                s[a] = positive(
                    q[a].si(file, &key(&format!("semi_axes[{a}]")), Dim::LENGTH, dimless)?
                        * to_membrane_len,
                    "semi_axes",
                )?;
            }
            gen(generate::ellipsoid(nv, s[0], s[1], s[2]))?
        }
        ShapeName::OblateSpheroid => {
            let d = len(&c.diameter, "diameter")?
                .ok_or_else(|| cerr(file, &key("diameter"), "required for an oblate spheroid"))?;
            let aspect = c
                .aspect
                .ok_or_else(|| cerr(file, &key("aspect"), "required for an oblate spheroid"))?;
            if !(aspect > 0.0 && aspect <= 1.0) {
                return Err(cerr(
                    file,
                    &key("aspect"),
                    format!("must lie in (0, 1], got {aspect}"),
                ));
            }
            gen(generate::oblate_spheroid(
                nv,
                0.5 * positive(d, "diameter")?,
                aspect,
            ))?
        }
        ShapeName::Mesh => {
            let name = c
                .mesh
                .as_ref()
                .ok_or_else(|| cerr(file, &key("mesh"), "required for shape = \"mesh\""))?;
            let path = match case_dir {
                Some(d) => d.join(name),
                None => Path::new(name).to_path_buf(),
            };
            let raw = crate::mesh_format::read_mesh(&path)
                .map_err(|e| cerr(file, &key("mesh"), e.to_string()))?;
            let v: Vec<Vec3> = raw.vertices.iter().map(|p| Vec3::from_array(*p)).collect();
            TriMesh::new(v, raw.triangles)
                .map_err(|e| cerr(file, &key("mesh"), format!("{}: {e}", path.display())))?
        }
    };
    Ok(mesh)
}

/// What [`resolve_propulsion`] needs from the cell loop.
struct PropulsionContext<'a> {
    file: &'a str,
    ci: usize,
    dimless: bool,
    to_membrane_len: Real,
    length_unit: Real,
    force_unit: Real,
    grid: &'a Grid,
    transfer: &'a Transfer,
}

/// Reference nodal areas (one third of the adjacent triangles) of `x` on `mesh`'s triangles.
pub fn vertex_areas(mesh: &TriMesh, x: &[Vec3]) -> Vec<Real> {
    let mut a = vec![0.0; x.len()];
    for t in mesh.triangles() {
        let [p, q, r] = t.map(|v| x[v as usize]);
        let at = 0.5 * (q - p).cross(r - p).length() / 3.0;
        for &v in t {
            a[v as usize] += at;
        }
    }
    a
}

/// Resolves `[cells.propulsion]` into solver units and checks that the initial bundle
/// points keep the kernel's wall clearance.
fn resolve_propulsion(
    ps: &PropulsionSpec,
    cx: &PropulsionContext<'_>,
    mesh: &TriMesh,
    positions: &[Vec3],
) -> Result<PropulsionParams, ConfigError> {
    let file = cx.file;
    let key = |k: &str| format!("cells[{}].propulsion.{k}", cx.ci);
    let hs = cx.grid.h();
    let h = (hs[0] * hs[1] * hs[2]).cbrt();
    // Lengths: membrane units (µm) → solver units.
    let len = |q: &Quantity, k: &str, positive: bool| -> Result<Real, ConfigError> {
        let v = q.si(file, &key(k), Dim::LENGTH, cx.dimless)? * cx.to_membrane_len / cx.length_unit;
        if !(v.is_finite() && (v > 0.0 || (!positive && v == 0.0))) {
            let rule = if positive { "positive" } else { "≥ 0" };
            return Err(cerr(file, &key(k), format!("must be {rule}, got {v}")));
        }
        Ok(v)
    };
    let thrust_n = ps.thrust.si(file, &key("thrust"), Dim::FORCE, cx.dimless)?;
    // Forces: membrane units (pN) = 1e12 N physical; solver force unit = force_unit.
    let to_membrane_force = if cx.dimless { 1.0 } else { 1e12 };
    let thrust = thrust_n * to_membrane_force / cx.force_unit;
    if !(thrust.is_finite() && thrust >= 0.0) {
        return Err(cerr(
            file,
            &key("thrust"),
            format!("must be finite and ≥ 0, got {thrust_n}"),
        ));
    }
    let torque = match &ps.torque {
        Some(q) => {
            let v = q.si(file, &key("torque"), Dim::ENERGY, cx.dimless)?;
            let t = v * to_membrane_force * cx.to_membrane_len / (cx.force_unit * cx.length_unit);
            if !t.is_finite() {
                return Err(cerr(file, &key("torque"), "must be finite"));
            }
            t
        }
        None => 0.0,
    };
    let length = len(&ps.bundle_length, "bundle_length", true)?;
    let gap = match &ps.bundle_gap {
        Some(q) => len(q, "bundle_gap", false)?,
        None => 2.0 * h,
    };
    let radius = match &ps.bundle_radius {
        Some(q) => len(q, "bundle_radius", false)?,
        None if torque != 0.0 => 2.0 * h,
        None => 0.0,
    };
    if torque != 0.0 && radius == 0.0 {
        return Err(cerr(
            file,
            &key("bundle_radius"),
            "a torque dipole needs a bundle radius > 0 (its counter-torque acts on rings of points)",
        ));
    }
    let stations = ps.bundle_points.unwrap_or(8);
    if !(1..=10_000).contains(&stations) {
        return Err(cerr(
            file,
            &key("bundle_points"),
            format!("must lie in 1..=10000, got {stations}"),
        ));
    }
    let tilt = ps.tilt.unwrap_or(0.0);
    if !(tilt.is_finite() && tilt.abs() < 90.0) {
        return Err(cerr(
            file,
            &key("tilt"),
            format!("must lie in (−90, 90) degrees, got {tilt}"),
        ));
    }
    let params = PropulsionParams {
        thrust,
        torque,
        tilt: tilt.to_radians(),
        gap,
        length,
        stations,
        radius,
        ring_points: if radius > 0.0 { 4 } else { 1 },
    };
    let areas = vertex_areas(mesh, positions);
    let prop = Propulsion::new(params, positions, &areas)
        .map_err(|e| cerr(file, &format!("cells[{}].propulsion", cx.ci), e.to_string()))?;
    let mut f = vec![Vec3::ZERO; positions.len()];
    let mut pts = vec![Vec3::ZERO; prop.point_count()];
    let mut g = pts.clone();
    prop.evaluate(positions, &mut f, &mut pts, &mut g);
    cx.transfer.check_positions(&pts).map_err(|e| {
        cerr(
            file,
            &key("bundle_length"),
            format!(
                "bundle point {} would lie {}; shorten the bundle, move the cell or use periodic axes",
                e.vertex, e.why
            ),
        )
    })?;
    Ok(params)
}

/// Resolves `[contact]` into solver units: strength in `force_unit · length_unit`
/// (membrane units pN·µm), cutoff in `length_unit` (default one grid spacing).
pub fn resolve_contact(
    c: &ContactSection,
    file: &str,
    dimless: bool,
    length_scale: Real,
    force_scale_n: Real,
    grid: &Grid,
) -> Result<ContactParams, ConfigError> {
    let e = c
        .strength
        .si(file, "contact.strength", Dim::ENERGY, dimless)?;
    let strength = if dimless {
        e
    } else {
        e / (force_scale_n * length_scale)
    };
    if !(strength.is_finite() && strength >= 0.0) {
        return Err(cerr(
            file,
            "contact.strength",
            format!("must be finite and ≥ 0, got {e}"),
        ));
    }
    let hs = grid.h();
    let h = (hs[0] * hs[1] * hs[2]).cbrt();
    let cutoff = match &c.cutoff {
        Some(q) => {
            let v = q.si(file, "contact.cutoff", Dim::LENGTH, dimless)?;
            if dimless {
                v
            } else {
                v / length_scale
            }
        }
        None => h,
    };
    if !(cutoff.is_finite() && cutoff > 0.0) {
        return Err(cerr(
            file,
            "contact.cutoff",
            format!("must be positive, got {cutoff}"),
        ));
    }
    let params = ContactParams {
        strength,
        cutoff,
        walls: c.walls.unwrap_or(true),
    };
    Contact::new(grid, params).map_err(|e| cerr(file, "contact", e.to_string()))?;
    Ok(params)
}

/// Expands `[packing]` into `[[cells]]` entries placed without overlap (after `fixed`, the
/// resolved explicit cells), and reports what it achieved. Errors name `packing.*` keys; a
/// packing that cannot reach its count or fraction says what it reached.
#[allow(clippy::too_many_arguments)]
pub fn expand_packing(
    p: &PackingSection,
    file: &str,
    case_dir: Option<&Path>,
    dimless: bool,
    length_scale: Real,
    grid: &Grid,
    coupling: &CouplingParams,
    contact: Option<&ContactParams>,
    fixed: &[ResolvedCell],
) -> Result<(Vec<CellSpec>, PackingReport), ConfigError> {
    let to_membrane_len = if dimless { 1.0 } else { 1e6 };
    let length_unit = if dimless { 1.0 } else { length_scale * 1e6 };
    let num = |v: Real| -> Quantity {
        if dimless {
            Quantity::Number(v)
        } else {
            // µm, the membrane length unit of physical cases.
            Quantity::Text(format!("{v} um"))
        }
    };
    let spec = CellSpec {
        shape: p.shape.unwrap_or(ShapeName::Rbc),
        vertices: p.vertices,
        diameter: p.diameter.clone(),
        semi_axes: p.semi_axes.clone(),
        aspect: p.aspect,
        mesh: p.mesh.clone(),
        center: [
            Quantity::Number(0.0),
            Quantity::Number(0.0),
            Quantity::Number(0.0),
        ],
        rotation: None,
        membrane: p.membrane.clone(),
        propulsion: None,
        model: p.model,
        motion: None,
        viscosity_ratio: p.viscosity_ratio,
        interior_viscosity: p.interior_viscosity.clone(),
    };
    let mesh = generate_mesh(&spec, fixed.len(), file, case_dir, dimless)
        .map_err(|e| cerr(file, "packing", e.msg))?;
    let x = mesh.vertices();
    // Membrane units from here on (µm or solver units).
    let volume = cellflow_core::coupling::cell::enclosed_volume(mesh.triangles(), x).abs();
    let mut edge_sum = 0.0;
    for t in mesh.triangles() {
        for k in 0..3 {
            edge_sum += (x[t[k] as usize] - x[t[(k + 1) % 3] as usize]).length();
        }
    }
    let mean_edge = edge_sum / (3 * mesh.triangles().len()).max(1) as Real;
    let lengths = grid.lengths().map(|l| l * length_unit);
    let origin = grid.origin().map(|o| o * length_unit);
    let box_volume: Real = lengths.iter().product();
    let (count, requested) = match (p.count, p.volume_fraction) {
        (Some(_), Some(_)) => {
            return Err(cerr(
                file,
                "packing",
                "give either packing.count or packing.volume_fraction, not both",
            ))
        }
        (Some(n), None) => {
            if n == 0 || n > 1_000_000 {
                return Err(cerr(file, "packing.count", "must lie in 1..=1000000"));
            }
            (n, None)
        }
        (None, Some(f)) => {
            if !(f > 0.0 && f < 1.0) {
                return Err(cerr(
                    file,
                    "packing.volume_fraction",
                    format!("must lie in (0, 1), got {f}"),
                ));
            }
            let n = (f * box_volume / volume).round().max(1.0);
            if n > 1e6 {
                return Err(cerr(
                    file,
                    "packing.volume_fraction",
                    format!("{n} cells is more than a packing may place (10⁶)"),
                ));
            }
            (n as usize, Some(f))
        }
        (None, None) => {
            return Err(cerr(
                file,
                "packing",
                "give packing.count or packing.volume_fraction",
            ))
        }
    };
    let method = p.method.unwrap_or(PackMethodName::Rsa);
    let hs = grid.h();
    let h = (hs[0] * hs[1] * hs[2]).cbrt() * length_unit;
    let min_gap = match &p.min_gap {
        Some(q) => q.si(file, "packing.min_gap", Dim::LENGTH, dimless)? * to_membrane_len,
        None => contact.map(|c| c.cutoff * length_unit).unwrap_or(h),
    };
    let transfer = Transfer::new(grid, coupling.kernel);
    let topo = grid.topology();
    let clear = transfer.wall_clearance();
    let request = PackRequest {
        origin,
        lengths,
        periodic: topo.map(|t| t == Topology::Periodic),
        // A hair more than the placement check asks, so rounding never refuses a cell.
        clearance: [0, 1, 2].map(|a| clear[a] * length_unit * (1.0 + 1e-9) + 1e-12),
        count,
        min_gap,
        seed: p.seed.unwrap_or(1),
        attempts_per_cell: p.attempts.unwrap_or(2000),
        random_orientation: p.orientation != Some(Orientation::Aligned),
        method: match method {
            PackMethodName::Rsa => PackMethod::Rsa,
            PackMethodName::Compress => PackMethod::Compress,
        },
    };
    let fixed_x: Vec<Vec<Vec3>> = fixed
        .iter()
        .map(|c| c.positions.iter().map(|v| *v * length_unit).collect())
        .collect();
    let frac = |n: usize| n as Real * volume / box_volume;
    let clock = std::time::Instant::now();
    let asked = match requested {
        Some(f) => format!("{f}"),
        None => format!("{:.4}", frac(count)),
    };
    let packed = pack(x, mean_edge, &fixed_x, &request).map_err(|e| {
        let msg = match &e {
            PackError::Jammed { placed, .. } => format!(
                "{e} (requested volume fraction {}, reached {:.4}){}",
                asked,
                frac(*placed),
                if method == PackMethodName::Rsa {
                    "; packing.method = \"compress\" packs denser (RBCs to above 30 %)"
                } else {
                    ""
                }
            ),
            PackError::Stalled {
                scale,
                volume_ratio,
                sweeps,
                failed_steps,
                ..
            } => format!(
                "compression stalled: requested volume fraction {asked}, reached {:.4}: the \
                 {count} cells could be grown to only {scale:.4} of their size without overlap \
                 ({failed_steps} growth steps failed, {sweeps} relaxation sweeps); {STALL_ADVICE}",
                frac(count) * volume_ratio
            ),
            PackError::Invalid(_) => e.to_string(),
        };
        cerr(
            file,
            if requested.is_some() {
                "packing.volume_fraction"
            } else {
                "packing.count"
            },
            msg,
        )
    })?;
    let min_distance = min_cell_distance(
        &packed.positions,
        origin,
        lengths,
        request.periodic,
        4.0 * packed.gap,
    );
    // The final check: no vertex pair closer than the gap, no vertex inside another cell,
    // none within the wall clearance (explicit cells are not checked against each other).
    let mut meshes: Vec<MeshRef> = fixed
        .iter()
        .zip(&fixed_x)
        .map(|(c, x)| MeshRef {
            positions: x,
            triangles: c.mesh.triangles(),
        })
        .collect();
    meshes.extend(packed.positions.iter().map(|x| MeshRef {
        positions: x,
        triangles: mesh.triangles(),
    }));
    let check = check_packing(
        &meshes,
        fixed.len(),
        origin,
        lengths,
        request.periodic,
        clear.map(|c| c * length_unit),
        packed.gap,
    );
    if !check.passed() {
        return Err(cerr(
            file,
            "packing",
            format!("the packed cells overlap: {check}; try another packing.seed"),
        ));
    }
    let seconds = clock.elapsed().as_secs_f64();
    let cells: Vec<CellSpec> = packed
        .centers
        .iter()
        .zip(&packed.rotations)
        .map(|(c, r)| CellSpec {
            center: [num(c.x), num(c.y), num(c.z)],
            rotation: Some(*r),
            ..spec.clone()
        })
        .collect();
    Ok((
        cells.clone(),
        PackingReport {
            count,
            requested_fraction: requested,
            achieved_fraction: frac(count),
            min_distance,
            gap: packed.gap,
            attempts: packed.attempts,
            seed: request.seed,
            method,
            initial_scale: packed.initial_scale,
            sweeps: packed.sweeps,
            check,
            seconds,
            cells,
        },
    ))
}

/// The cells as `[[cells]]` entries of a case file (TOML), e.g. what a `[packing]` section
/// placed ([`PackingReport::cells`]), to use in place of that section.
pub fn cells_toml(cells: &[CellSpec]) -> Result<String, String> {
    #[derive(Serialize)]
    struct Cells<'a> {
        cells: &'a [CellSpec],
    }
    toml::to_string(&Cells { cells }).map_err(|e| format!("could not write the cells: {e}"))
}
