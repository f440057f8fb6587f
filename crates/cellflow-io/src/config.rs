//! Case files: TOML in physical (or explicitly dimensionless) units → a validated,
//! dimensionless fluid set-up.
//!
//! Every table rejects unknown keys; every value is checked, and errors name the dotted key
//! (`fluid.viscosity: must be positive, got -1e-3 Pa*s`). `--set key=value` overrides are
//! applied to the TOML tree before it is read, so they obey the same rules.
//!
//! Non-dimensionalisation (SPEC, top): with length scale `L_c`, velocity scale `U_c` and the
//! fluid density `ρ`, time is `L_c/U_c`, pressure `ρ U_c²`, body force `ρ U_c²/L_c`, and
//! `Re = ρ U_c L_c / μ`. Defaults: `L_c` = the smallest bounded box length (else the smallest
//! length); `U_c` = the largest wall speed, else the Poiseuille centre-line speed of the
//! body force `|G| L_c²/(8μ)`; a case with neither must give `scales.velocity`.
//! In `units = "dimensionless"` cases, numbers are used as they are and `fluid.reynolds`
//! is given directly.
//!
//! The reference of every key, with units and defaults, is [`reference()`]; `docs/case-files.md`
//! prints it.

use std::path::Path;

use cellflow_core::fluid::{
    AdvectionScheme, FluidBoundaries, FluidParams, PressureUpdate, SolverKind, ViscousScheme,
};
use cellflow_core::grid::{Axis, Grid, Side, Topology};
use cellflow_core::{Real, Vec3};
use serde::{Deserialize, Serialize};

use crate::units::{parse_quantity, Dim};

/// An error in a case file: the file, the dotted key (if known) and what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {key}{msg}")]
pub struct ConfigError {
    /// File name (or `<overrides>`).
    pub file: String,
    /// The dotted key, with a `: ` suffix, or empty.
    pub key: String,
    /// The message.
    pub msg: String,
}

pub(crate) fn cerr(file: &str, key: &str, msg: impl Into<String>) -> ConfigError {
    ConfigError {
        file: file.into(),
        key: if key.is_empty() {
            String::new()
        } else {
            format!("{key}: ")
        },
        msg: msg.into(),
    }
}

/// A number, or a string with a unit (`"20 um"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Quantity {
    /// A bare number (dimensionless cases, or pure numbers).
    Number(f64),
    /// `"<number> <unit>"`.
    Text(String),
}

impl Quantity {
    pub(crate) fn si(
        &self,
        file: &str,
        key: &str,
        dim: Dim,
        dimensionless: bool,
    ) -> Result<f64, ConfigError> {
        match self {
            Quantity::Number(v) => {
                if !v.is_finite() {
                    return Err(cerr(file, key, "must be finite"));
                }
                if dimensionless || dim == Dim::NONE {
                    Ok(*v)
                } else {
                    Err(cerr(
                        file,
                        key,
                        format!(
                            "needs a unit in a physical case, e.g. \"{v} {}\"",
                            dim.example()
                        ),
                    ))
                }
            }
            Quantity::Text(t) => {
                if dimensionless && dim != Dim::NONE {
                    return Err(cerr(
                        file,
                        key,
                        format!(
                            "'{t}': this case is dimensionless (case.units), give a plain number"
                        ),
                    ));
                }
                parse_quantity(t, dim).map_err(|e| cerr(file, key, e))
            }
        }
    }
}

/// `[case]`: identification and the unit system.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseSection {
    /// Short name (default run directory `runs/<name>`).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// `"physical"` (values carry units) or `"dimensionless"`.
    #[serde(default)]
    pub units: UnitSystem,
}

/// Unit system of a case file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UnitSystem {
    /// Values carry units (`"20 um"`).
    #[default]
    Physical,
    /// Plain numbers in the solver's own units.
    Dimensionless,
}

/// Axis topology in a case file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TopologyName {
    /// Periodic.
    Periodic,
    /// Walls at both ends.
    Bounded,
    /// One cell, no variation (2D).
    Flat,
}

/// `[domain]`: the box and its grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSection {
    /// Cells per axis.
    pub cells: [usize; 3],
    /// Box side lengths.
    pub length: [Quantity; 3],
    /// Box origin (default 0).
    #[serde(default)]
    pub origin: Option<[Quantity; 3]>,
    /// Topology per axis.
    pub topology: [TopologyName; 3],
    /// Optional grid spacing per axis; if given it must equal `length / cells` (a check
    /// that the grid fits the box).
    #[serde(default)]
    pub spacing: Option<[Quantity; 3]>,
}

/// `[fluid]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidSection {
    /// Density (physical cases; default 1000 kg/m^3... must be given for physical cases).
    #[serde(default)]
    pub density: Option<Quantity>,
    /// Dynamic viscosity (physical cases).
    #[serde(default)]
    pub viscosity: Option<Quantity>,
    /// Reynolds number (dimensionless cases only).
    #[serde(default)]
    pub reynolds: Option<f64>,
    /// Uniform body force per volume, e.g. a mean pressure gradient −∇p (physical: Pa/m).
    #[serde(default)]
    pub body_force: Option<[Quantity; 3]>,
    /// Advection scheme: `adams-bashforth2` (default), `euler` (the paper), `stokes`.
    #[serde(default)]
    pub advection: AdvectionScheme,
    /// Viscous term: `crank-nicolson` (default) or `backward-euler`.
    #[serde(default)]
    pub viscous: ViscousScheme,
    /// Pressure update: `standard` (default) or `rotational`.
    #[serde(default)]
    pub pressure_update: PressureUpdate,
    /// Elliptic solver: `direct` (default) or `multigrid`.
    #[serde(default)]
    pub solver: SolverKind,
    /// How the viscous stage solves the cells' interior viscosities: `semi-implicit`
    /// (default: the constant part implicit, the rest explicit, ≈ 1.3× the λ = 1 step) or
    /// `gmres` (the whole operator implicit, ≈ 20×).
    #[serde(default)]
    pub contrast: cellflow_core::fluid::viscosity::ContrastScheme,
}

/// `[walls]`: velocity of each wall of a bounded axis, e.g. `y_low = ["-1 mm/s", "0 mm/s", "0 mm/s"]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallsSection {
    /// Wall at x = origin.
    pub x_low: Option<[Quantity; 3]>,
    /// Wall at the far x end.
    pub x_high: Option<[Quantity; 3]>,
    /// Wall at y = origin.
    pub y_low: Option<[Quantity; 3]>,
    /// Wall at the far y end.
    pub y_high: Option<[Quantity; 3]>,
    /// Wall at z = origin.
    pub z_low: Option<[Quantity; 3]>,
    /// Wall at the far z end.
    pub z_high: Option<[Quantity; 3]>,
}

/// Initial velocity field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InitialKind {
    /// Fluid at rest.
    #[default]
    Rest,
    /// The steady profile between the walls (linear for moving walls, plus the
    /// parabola of the body force).
    Steady,
    /// 2D Taylor–Green vortex `(−cos x sin y, sin x cos y)·U` on the box scaled to `[0, 2π]²`.
    TaylorGreen,
    /// Arnold–Beltrami–Childress flow `(sin z + cos y, sin x + cos z, sin y + cos x)·U` on the box scaled to `[0, 2π]³`.
    Abc,
}

/// `[initial]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSection {
    /// The field.
    #[serde(default)]
    pub velocity: InitialKind,
    /// Amplitude `U` for `taylor-green` and `abc` (default: the velocity scale).
    #[serde(default)]
    pub amplitude: Option<Quantity>,
}

/// `[time]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSection {
    /// Time step (or give `cfl`).
    #[serde(default)]
    pub dt: Option<Quantity>,
    /// Target advective CFL number `U_c Δt / h_min` used to choose Δt when `dt` is not given.
    #[serde(default)]
    pub cfl: Option<f64>,
    /// End time.
    #[serde(default)]
    pub end: Option<Quantity>,
    /// Number of steps (instead of `end`).
    #[serde(default)]
    pub steps: Option<u64>,
    /// Largest admissible CFL number (default 1.0); the run stops if exceeded by 2×.
    #[serde(default = "default_max_cfl")]
    pub max_cfl: f64,
}

fn default_max_cfl() -> f64 {
    1.0
}

/// `[scales]`: non-dimensionalisation (physical cases).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScalesSection {
    /// Length scale `L_c`.
    pub length: Option<Quantity>,
    /// Velocity scale `U_c`.
    pub velocity: Option<Quantity>,
}

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Write the fields every this many steps (0 = only the first and last).
    #[serde(default = "default_every")]
    pub fields_every: u64,
    /// Write a diagnostics row every this many steps.
    #[serde(default = "default_diag")]
    pub diagnostics_every: u64,
    /// Write a checkpoint (`checkpoints/step_NNNNNNNNN.ckpt`, see
    /// [`crate::checkpoint`]) every this many steps; 0 = none on a schedule. With
    /// checkpoints on (this or `checkpoint_interval`), the last step also writes one, so a
    /// finished run can be extended. Ctrl-C / SIGTERM always writes one.
    #[serde(default)]
    pub checkpoint_every: u64,
    /// Also write a checkpoint whenever the simulated time passes a multiple of this
    /// interval (a time: `"1 ms"`; a plain number in dimensionless cases).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint_interval: Option<Quantity>,
    /// Keep the newest this many checkpoints (older ones are removed), at least 1.
    #[serde(default = "default_keep")]
    pub checkpoint_keep: u64,
}

fn default_every() -> u64 {
    100
}
fn default_diag() -> u64 {
    1
}
fn default_keep() -> u64 {
    2
}

impl Default for OutputSection {
    fn default() -> Self {
        OutputSection {
            fields_every: default_every(),
            diagnostics_every: default_diag(),
            checkpoint_every: 0,
            checkpoint_interval: None,
            checkpoint_keep: default_keep(),
        }
    }
}

/// `output.checkpoint_interval` in solver time units (`ts`: the time scale in s).
fn checkpoint_interval_of(
    out: &OutputSection,
    file: &str,
    dimless: bool,
    ts: Real,
) -> Result<Option<Real>, ConfigError> {
    let key = "output.checkpoint_interval";
    match &out.checkpoint_interval {
        None => Ok(None),
        Some(q) => {
            let v = q.si(file, key, Dim::TIME, dimless)? / ts;
            if !(v.is_finite() && v > 0.0) {
                return Err(cerr(file, key, "must be positive"));
            }
            Ok(Some(v))
        }
    }
}

/// A whole case file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseFile {
    /// `[case]`.
    pub case: CaseSection,
    /// `[domain]`.
    pub domain: DomainSection,
    /// `[fluid]`.
    pub fluid: FluidSection,
    /// `[walls]`.
    #[serde(default)]
    pub walls: WallsSection,
    /// `[initial]`.
    #[serde(default)]
    pub initial: InitialSection,
    /// `[time]`.
    pub time: TimeSection,
    /// `[scales]`.
    #[serde(default)]
    pub scales: ScalesSection,
    /// `[output]`.
    #[serde(default)]
    pub output: OutputSection,
    /// `[coupling]` (used when there are cells).
    #[serde(default)]
    pub coupling: crate::cells::CouplingSection,
    /// `[[cells]]`.
    #[serde(default)]
    pub cells: Vec<crate::cells::CellSpec>,
    /// `[health]` (checks of coupled runs, see [`crate::health`]).
    #[serde(default)]
    pub health: crate::health::HealthSection,
    /// `[contact]`: cell–cell and cell–wall repulsion (none without the section).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact: Option<crate::cells::ContactSection>,
    /// `[packing]`: many cells placed at random without overlap, after `[[cells]]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub packing: Option<crate::cells::PackingSection>,
}

/// The resolved, dimensionless set-up of a case, ready to build a solver.
#[derive(Debug, Clone)]
pub struct ResolvedCase {
    /// The parsed file (with overrides applied).
    pub file: CaseFile,
    /// The dimensionless grid.
    pub grid: Grid,
    /// Dimensionless wall velocities.
    pub boundaries: FluidBoundaries,
    /// Dimensionless fluid parameters.
    pub params: FluidParams,
    /// Dimensionless time step.
    pub dt: Real,
    /// Number of steps.
    pub steps: u64,
    /// Initial field and its dimensionless amplitude.
    pub initial: (InitialKind, Real),
    /// Length scale in m (1 for dimensionless cases).
    pub length_scale: Real,
    /// Velocity scale in m/s (1 for dimensionless cases).
    pub velocity_scale: Real,
    /// Density in kg/m³ (1 for dimensionless cases).
    pub density: Real,
    /// Derived numbers.
    pub derived: Derived,
    /// Warnings for the user.
    pub warnings: Vec<String>,
    /// Coupling parameters (meaningful when `cells` is not empty).
    pub coupling: cellflow_core::coupling::CouplingParams,
    /// The cells, built and placed (`[[cells]]`, then the packed ones).
    pub cells: Vec<crate::cells::ResolvedCell>,
    /// Health checks of a coupled run (`[health]`).
    pub health: crate::health::HealthSettings,
    /// The repulsion in solver units, if `[contact]` is given.
    pub contact: Option<cellflow_core::coupling::ContactParams>,
    /// What `[packing]` placed, if given.
    pub packing: Option<crate::cells::PackingReport>,
}

/// Dimensionless numbers of a case.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Derived {
    /// Reynolds number.
    pub reynolds: Real,
    /// Advective CFL `U_ref Δt / h_min` with `U_ref` the larger of 1 (the velocity scale) and the initial amplitude.
    pub cfl: Real,
    /// Viscous number `ν Δt / h_min²` (CN is unconditionally stable; large values damp high modes slowly).
    pub viscous_number: Real,
    /// Dimensionless end time.
    pub end_time: Real,
    /// Time scale `L_c/U_c` in s.
    pub time_scale: Real,
}

/// Reads a case file, applies `key=value` overrides, and resolves it.
pub fn load_case(path: &Path, overrides: &[String]) -> Result<ResolvedCase, ConfigError> {
    let name = path.display().to_string();
    let text =
        std::fs::read_to_string(path).map_err(|e| cerr(&name, "", format!("cannot read: {e}")))?;
    parse_case_in(&text, &name, overrides, path.parent())
}

/// Parses case-file text (`file` names it in errors), applies overrides, resolves.
pub fn parse_case(
    text: &str,
    file: &str,
    overrides: &[String],
) -> Result<ResolvedCase, ConfigError> {
    parse_case_in(text, file, overrides, None)
}

/// As [`parse_case`], with mesh files of `[[cells]]` relative to `case_dir`.
pub fn parse_case_in(
    text: &str,
    file: &str,
    overrides: &[String],
    case_dir: Option<&Path>,
) -> Result<ResolvedCase, ConfigError> {
    let mut value: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| cerr(file, "", e.to_string()))?;
    for o in overrides {
        apply_override(&mut value, o).map_err(|e| cerr(file, "--set", e))?;
    }
    let case: CaseFile = CaseFile::deserialize(toml::Value::Table(value))
        .map_err(|e: toml::de::Error| cerr(file, "", e.to_string()))?;
    resolve(case, file, case_dir)
}

/// Applies one `dotted.key=value` override to a TOML tree. The value is read as TOML
/// (`3`, `"20 um"`, `[1, 2, 3]`); if it does not parse, it is taken as a string.
pub fn apply_override(root: &mut toml::Table, spec: &str) -> Result<(), String> {
    let (key, raw) = spec
        .split_once('=')
        .ok_or_else(|| format!("'{spec}' is not key=value"))?;
    let key = key.trim();
    let parsed: toml::Value = match format!("v = {}", raw.trim()).parse::<toml::Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or(toml::Value::String(raw.trim().into())),
        Err(_) => toml::Value::String(raw.trim().into()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("'{key}' is not a dotted key"));
    }
    // Walk tables by name and arrays (e.g. `cells.0.vertices`) by index.
    let mut whole = toml::Value::Table(std::mem::take(root));
    let result = (|| {
        let mut node = &mut whole;
        for p in &parts[..parts.len() - 1] {
            node = match node {
                toml::Value::Table(t) => t
                    .entry(p.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new())),
                toml::Value::Array(a) => {
                    let n = a.len();
                    let i: usize = p
                        .parse()
                        .map_err(|_| format!("'{p}' in '{key}' must be an index into an array"))?;
                    a.get_mut(i).ok_or_else(|| {
                        format!("'{key}': index {i} is out of range (the array has {n} entries)")
                    })?
                }
                _ => return Err(format!("'{p}' in '{key}' is not a table")),
            };
        }
        let last = parts[parts.len() - 1];
        match node {
            toml::Value::Table(t) => {
                t.insert(last.to_string(), parsed);
                Ok(())
            }
            toml::Value::Array(a) => {
                let n = a.len();
                let i: usize = last
                    .parse()
                    .map_err(|_| format!("'{last}' in '{key}' must be an index into an array"))?;
                let slot = a.get_mut(i).ok_or_else(|| {
                    format!("'{key}': index {i} is out of range (the array has {n} entries)")
                })?;
                *slot = parsed;
                Ok(())
            }
            _ => Err(format!("the parent of '{last}' in '{key}' is not a table")),
        }
    })();
    if let toml::Value::Table(t) = whole {
        *root = t;
    }
    result
}

fn vec3(
    q: &Option<[Quantity; 3]>,
    file: &str,
    key: &str,
    dim: Dim,
    dimensionless: bool,
) -> Result<Option<[f64; 3]>, ConfigError> {
    match q {
        None => Ok(None),
        Some(v) => {
            let mut out = [0.0; 3];
            for a in 0..3 {
                out[a] = v[a].si(file, &format!("{key}[{a}]"), dim, dimensionless)?;
            }
            Ok(Some(out))
        }
    }
}

fn resolve(
    case: CaseFile,
    file: &str,
    case_dir: Option<&Path>,
) -> Result<ResolvedCase, ConfigError> {
    let dimless = case.case.units == UnitSystem::Dimensionless;
    let mut warnings = vec![];
    if case.case.name.trim().is_empty() || case.case.name.contains(['/', '\\']) {
        return Err(cerr(
            file,
            "case.name",
            "must be a non-empty name without path separators",
        ));
    }
    // Domain.
    let d = &case.domain;
    let mut len = [0.0; 3];
    for a in 0..3 {
        len[a] = d.length[a].si(file, &format!("domain.length[{a}]"), Dim::LENGTH, dimless)?;
        if len[a] <= 0.0 {
            return Err(cerr(
                file,
                &format!("domain.length[{a}]"),
                "must be positive",
            ));
        }
    }
    let origin = vec3(&d.origin, file, "domain.origin", Dim::LENGTH, dimless)?.unwrap_or([0.0; 3]);
    let topo: [Topology; 3] = d.topology.map(|t| match t {
        TopologyName::Periodic => Topology::Periodic,
        TopologyName::Bounded => Topology::Bounded,
        TopologyName::Flat => Topology::Flat,
    });
    for a in 0..3 {
        if d.cells[a] == 0 || d.cells[a] > 4096 {
            return Err(cerr(
                file,
                &format!("domain.cells[{a}]"),
                format!("must be in 1..=4096, got {}", d.cells[a]),
            ));
        }
        if topo[a] == Topology::Flat && d.cells[a] != 1 {
            return Err(cerr(
                file,
                &format!("domain.cells[{a}]"),
                "a flat axis has exactly 1 cell",
            ));
        }
    }
    let total: u128 = d.cells.iter().map(|&c| c as u128).product();
    if total > 1u128 << 30 {
        return Err(cerr(
            file,
            "domain.cells",
            format!("{total} cells is more than this build handles (2^30)"),
        ));
    }
    let h: Vec<f64> = (0..3).map(|a| len[a] / d.cells[a] as f64).collect();
    if let Some(sp) = vec3(&d.spacing, file, "domain.spacing", Dim::LENGTH, dimless)? {
        for a in 0..3 {
            if topo[a] != Topology::Flat && (sp[a] - h[a]).abs() > 1e-9 * h[a] {
                return Err(cerr(
                    file,
                    &format!("domain.spacing[{a}]"),
                    format!(
                        "the grid does not fit the box: {} cells of {} do not make length {} (they make {}); change domain.cells or domain.length",
                        d.cells[a],
                        sp[a],
                        len[a],
                        sp[a] * d.cells[a] as f64
                    ),
                ));
            }
        }
    }
    let active: Vec<usize> = (0..3).filter(|&a| topo[a] != Topology::Flat).collect();
    let hmin_phys = active.iter().map(|&a| h[a]).fold(f64::INFINITY, f64::min);
    if active.len() >= 2 {
        let hmax = active.iter().map(|&a| h[a]).fold(0.0, f64::max);
        if hmax > 4.0 * hmin_phys {
            warnings.push(format!(
                "grid spacing differs by {:.1}× between axes (cells do not fit the box evenly)",
                hmax / hmin_phys
            ));
        }
    }

    // Fluid and scales.
    let f = &case.fluid;
    let (density, viscosity) = if dimless {
        if f.density.is_some() || f.viscosity.is_some() {
            return Err(cerr(
                file,
                "fluid",
                "dimensionless cases give fluid.reynolds, not density/viscosity",
            ));
        }
        let re = f
            .reynolds
            .ok_or_else(|| cerr(file, "fluid.reynolds", "required in a dimensionless case"))?;
        if !(re.is_finite() && re > 0.0) {
            return Err(cerr(
                file,
                "fluid.reynolds",
                format!("must be positive, got {re}"),
            ));
        }
        (1.0, 1.0 / re)
    } else {
        if f.reynolds.is_some() {
            return Err(cerr(
                file,
                "fluid.reynolds",
                "physical cases give density and viscosity; Re is derived",
            ));
        }
        let rho = f
            .density
            .as_ref()
            .ok_or_else(|| cerr(file, "fluid.density", "required (e.g. \"1000 kg/m^3\")"))?
            .si(file, "fluid.density", Dim::DENSITY, false)?;
        let mu = f
            .viscosity
            .as_ref()
            .ok_or_else(|| cerr(file, "fluid.viscosity", "required (e.g. \"1.2e-3 Pa*s\")"))?
            .si(file, "fluid.viscosity", Dim::VISCOSITY, false)?;
        if rho <= 0.0 {
            return Err(cerr(
                file,
                "fluid.density",
                format!("must be positive, got {rho} kg/m^3"),
            ));
        }
        if mu <= 0.0 {
            return Err(cerr(
                file,
                "fluid.viscosity",
                format!("must be positive, got {mu} Pa*s"),
            ));
        }
        (rho, mu)
    };
    let body = vec3(
        &f.body_force,
        file,
        "fluid.body_force",
        Dim::PRESSURE_GRADIENT,
        dimless,
    )?
    .unwrap_or([0.0; 3]);
    let walls = [
        (Axis::X, Side::Low, "walls.x_low", &case.walls.x_low),
        (Axis::X, Side::High, "walls.x_high", &case.walls.x_high),
        (Axis::Y, Side::Low, "walls.y_low", &case.walls.y_low),
        (Axis::Y, Side::High, "walls.y_high", &case.walls.y_high),
        (Axis::Z, Side::Low, "walls.z_low", &case.walls.z_low),
        (Axis::Z, Side::High, "walls.z_high", &case.walls.z_high),
    ];
    let mut wall_si = vec![];
    for (axis, side, key, q) in walls {
        if let Some(v) = vec3(q, file, key, Dim::VELOCITY, dimless)? {
            if topo[axis.index()] != Topology::Bounded {
                return Err(cerr(
                    file,
                    key,
                    format!("axis {} is not bounded, so it has no walls", axis.name()),
                ));
            }
            wall_si.push((axis, side, key, v));
        }
    }
    let lc = if dimless {
        1.0
    } else if let Some(q) = &case.scales.length {
        let v = q.si(file, "scales.length", Dim::LENGTH, false)?;
        if v <= 0.0 {
            return Err(cerr(file, "scales.length", "must be positive"));
        }
        v
    } else {
        let bounded: Vec<f64> = (0..3)
            .filter(|&a| topo[a] == Topology::Bounded)
            .map(|a| len[a])
            .collect();
        if bounded.is_empty() {
            active.iter().map(|&a| len[a]).fold(f64::INFINITY, f64::min)
        } else {
            bounded.into_iter().fold(f64::INFINITY, f64::min)
        }
    };
    let uc = if dimless {
        1.0
    } else if let Some(q) = &case.scales.velocity {
        let v = q.si(file, "scales.velocity", Dim::VELOCITY, false)?;
        if v <= 0.0 {
            return Err(cerr(file, "scales.velocity", "must be positive"));
        }
        v
    } else {
        let wall_speed = wall_si
            .iter()
            .map(|w| Vec3::from(w.3).length())
            .fold(0.0, f64::max);
        let g = Vec3::from(body).length();
        if wall_speed > 0.0 {
            wall_speed
        } else if g > 0.0 {
            g * lc * lc / (8.0 * viscosity)
        } else {
            return Err(cerr(
                file,
                "scales.velocity",
                "required: the case has neither moving walls nor a body force",
            ));
        }
    };
    let reynolds = density * uc * lc / viscosity;
    let ts = lc / uc;

    // Grid (dimensionless).
    let grid = Grid::new(d.cells, len.map(|l| l / lc), origin.map(|o| o / lc), topo)
        .map_err(|e| cerr(file, "domain", e.to_string()))?;
    let mut bc = FluidBoundaries::no_slip(&grid);
    for (axis, side, key, v) in &wall_si {
        bc.set_wall_velocity(*axis, *side, Vec3::from(*v) / uc)
            .map_err(|e| cerr(file, key, e.to_string()))?;
    }
    let force_scale = density * uc * uc / lc;
    let params = FluidParams {
        reynolds,
        advection: f.advection,
        viscous: f.viscous,
        pressure: f.pressure_update,
        body_force: Vec3::from(body) / force_scale,
        solver: f.solver,
    };

    // Initial field.
    let amp = match &case.initial.amplitude {
        Some(q) => q.si(file, "initial.amplitude", Dim::VELOCITY, dimless)? / uc,
        None => 1.0,
    };

    // Time.
    let t = &case.time;
    let hmin = hmin_phys / lc;
    if !(t.max_cfl.is_finite() && t.max_cfl > 0.0) {
        return Err(cerr(file, "time.max_cfl", "must be positive"));
    }
    let uref = 1.0_f64.max(amp.abs()).max(bc.max_wall_speed());
    let dt = match (&t.dt, t.cfl) {
        (Some(_), Some(_)) => {
            return Err(cerr(
                file,
                "time",
                "give either time.dt or time.cfl, not both",
            ))
        }
        (Some(q), None) => {
            let v = q.si(file, "time.dt", Dim::TIME, dimless)? / ts;
            if v <= 0.0 {
                return Err(cerr(file, "time.dt", "must be positive"));
            }
            v
        }
        (None, Some(c)) => {
            if !(c.is_finite() && c > 0.0) {
                return Err(cerr(file, "time.cfl", "must be positive"));
            }
            c * hmin / uref
        }
        (None, None) => return Err(cerr(file, "time", "give time.dt or time.cfl")),
    };
    let (steps, end_time) = match (&t.end, t.steps) {
        (Some(_), Some(_)) => {
            return Err(cerr(
                file,
                "time",
                "give either time.end or time.steps, not both",
            ))
        }
        (Some(q), None) => {
            let e = q.si(file, "time.end", Dim::TIME, dimless)? / ts;
            if e <= 0.0 {
                return Err(cerr(file, "time.end", "must be positive"));
            }
            let n = (e / dt - 1e-9).ceil().max(1.0) as u64;
            (n, e)
        }
        (None, Some(n)) => {
            if n == 0 {
                return Err(cerr(file, "time.steps", "must be at least 1"));
            }
            (n, n as f64 * dt)
        }
        (None, None) => return Err(cerr(file, "time", "give time.end or time.steps")),
    };
    // Land exactly on the end time.
    let dt = end_time / steps as f64;
    let cfl = uref * dt / hmin;
    if cfl > t.max_cfl {
        return Err(cerr(
            file,
            if t.dt.is_some() {
                "time.dt"
            } else {
                "time.cfl"
            },
            format!(
                "CFL number {cfl:.3} exceeds the limit time.max_cfl = {} (reduce the time step)",
                t.max_cfl
            ),
        ));
    }
    if f.advection == AdvectionScheme::AdamsBashforth2 && cfl > 0.5 {
        warnings.push(format!("CFL {cfl:.2} > 0.5: Adams–Bashforth 2 advection may be weakly unstable without viscous damping"));
    }
    if steps > 50_000_000 {
        return Err(cerr(
            file,
            "time",
            format!("{steps} steps is more than a run should take; check time.end and time.dt"),
        ));
    }
    let viscous_number = dt / reynolds / (hmin * hmin);
    if !dimless && reynolds > 1e4 {
        warnings.push(format!(
            "Re = {reynolds:.3e}: the grid likely under-resolves this flow"
        ));
    }
    if case.output.checkpoint_keep == 0 {
        return Err(cerr(file, "output.checkpoint_keep", "must be at least 1"));
    }
    checkpoint_interval_of(&case.output, file, dimless, ts)?;
    let health = crate::health::resolve_health(&case.health, file, dimless, ts, dt, t.max_cfl)?;
    let derived = Derived {
        reynolds,
        cfl,
        viscous_number,
        end_time,
        time_scale: ts,
    };
    let coupling = crate::cells::resolve_coupling(&case.coupling, file)?;
    let force_scale_n = density * uc * uc * lc * lc;
    let mut cells = crate::cells::resolve_cells(
        &case.cells,
        file,
        case_dir,
        dimless,
        lc,
        uc,
        force_scale_n,
        &grid,
        &coupling,
        viscosity,
    )?;
    let contact = match &case.contact {
        Some(c) => Some(crate::cells::resolve_contact(
            c,
            file,
            dimless,
            lc,
            force_scale_n,
            &grid,
        )?),
        None => None,
    };
    let packing = match &case.packing {
        Some(p) => {
            if grid.topology().contains(&Topology::Flat) {
                return Err(cerr(
                    file,
                    "packing",
                    "cells need a 3D domain (no flat axis)",
                ));
            }
            let (specs, report) = crate::cells::expand_packing(
                p,
                file,
                case_dir,
                dimless,
                lc,
                &grid,
                &coupling,
                contact.as_ref(),
                &cells,
            )?;
            let packed = crate::cells::resolve_cells(
                &specs,
                file,
                case_dir,
                dimless,
                lc,
                uc,
                force_scale_n,
                &grid,
                &coupling,
                viscosity,
            )
            .map_err(|e| cerr(file, "packing", format!("{}{}", e.key, e.msg)))?;
            cells.extend(packed);
            Some(report)
        }
        None => None,
    };
    if params.viscous != cellflow_core::fluid::stepper::ViscousScheme::BackwardEuler {
        if let Some(c) = cells.iter().position(|c| !c.membrane_viscosity.is_zero()) {
            let k = if cells[c].membrane_viscosity.shear != 0.0 {
                "shear_viscosity"
            } else {
                "dilatational_viscosity"
            };
            return Err(cerr(
                file,
                &format!("cells[{c}].membrane.{k}"),
                "a membrane viscosity needs fluid.viscous = \"backward-euler\" (Crank–Nicolson's \
                 ringing grid modes make its lagged force diverge)",
            ));
        }
    }
    if let Some(why) = coupling.rigid_correction.refusal(
        params.viscous,
        cells.len(),
        cells.first().is_some_and(|c| c.rigid.is_some()),
    ) {
        return Err(cerr(file, "coupling.rigid_correction", why));
    }
    if coupling.rigid_correction == cellflow_core::coupling::RigidCorrection::Lagged
        && coupling.rigid_spacing > 0.0
        && coupling.rigid_spacing < LAGGED_MIN_SPACING
        && cells.iter().any(|c| c.rigid.is_some())
    {
        warnings.push(format!(
            "coupling.rigid_correction = \"lagged\" with coupling.rigid_spacing = {} < \
             {LAGGED_MIN_SPACING}: the constraint points are nearly singular there, and the \
             lagged step, which applies the body's dense mobility once per step, departs from \
             the GMRES solve (the rigid platelet's half period by 3.7e-3 at 0.9 h, 1.5e-4 at \
             1.0 h; docs/validation/rigid.md); keep the default 1.3 or use \
             rigid_correction = \"solve\"",
            coupling.rigid_spacing
        ));
    }
    if cells
        .iter()
        .any(|c| c.bending == crate::cells::BendingName::LevelSet)
    {
        warnings.push(
            "cells use the level-set bending force: about 55 ms per force evaluation for a \
             1000-vertex RBC at the default spacing, and \
             its nodal forces differ from the Jülicher model's (see \
             docs/validation/ellipsoid-curvature.md); intended for experiments, not production runs"
                .into(),
        );
    }
    if coupling.kernel == cellflow_core::coupling::Kernel::Cosine4
        && cells.iter().any(|c| c.rigid.is_some())
    {
        warnings.push(
            "rigid cells with coupling.kernel = \"cosine4\": the cosine kernel lacks the \
             first-moment condition and gives a rigid body a spurious torque (off-axis spin and \
             rate fluctuations several times those of peskin4, \
             crates/cellflow-core/tests/coupling_rigid.rs); use kernel = \"peskin4\""
                .into(),
        );
    }
    if coupling.kernel == cellflow_core::coupling::Kernel::Cosine4 {
        if let Some((c, ca)) = stiffest_membrane(&cells, &grid, &bc, &params) {
            if ca < COSINE_STIFF_CAPILLARY {
                warnings.push(format!(
                    "cell {c}: capillary number µγ̇a/k_s ≈ {ca:.2e} with coupling.kernel = \
                     \"cosine4\": below {COSINE_STIFF_CAPILLARY:.0e} the cosine kernel's \
                     first-moment error turns a stiff membrane's large nodal forces into a \
                     spurious torque (a near-rigid capsule spins 5–20 % too slowly at \
                     Ca ≈ 1e-3 against 1 % with peskin4, and the platelet's period moves by \
                     2.5 % at Ca ≈ 2e-2; docs/guide.md §5); use kernel = \"peskin4\""
                ));
            }
        }
    }
    if let Some((c, ca)) = stiffest_membrane(&cells, &grid, &bc, &params) {
        let h = grid.h().into_iter().fold(Real::INFINITY, Real::min);
        let edge = mean_edge(&cells[c]);
        if ca < DENSE_STIFF_CAPILLARY && edge < DENSE_STIFF_EDGE * h {
            warnings.push(format!(
                "cell {c}: capillary number µγ̇a/k_s ≈ {ca:.2e} with a mean edge of {:.2} h:                  a membrane this stiff moves nearly rigidly, and vertices closer than about                  {DENSE_STIFF_EDGE} h make that motion ill-conditioned (a spherical capsule at                  Ca = 1e-4 with edges of 0.9 h spins 1.4 % above the rigid sphere, with 1.4 h                  within 1 %; docs/validation/stiff-capsule.md); use fewer vertices, or                  model = \"rigid\" for a cell that should not deform",
                edge / h
            ));
        }
    }
    if !cells.is_empty() && grid.topology().contains(&Topology::Flat) {
        return Err(cerr(file, "cells", "cells need a 3D domain (no flat axis)"));
    }
    Ok(ResolvedCase {
        health,
        coupling,
        cells,
        contact,
        packing,
        grid,
        boundaries: bc,
        params,
        dt,
        steps,
        initial: (case.initial.velocity, amp),
        length_scale: lc,
        velocity_scale: uc,
        density,
        derived,
        warnings,
        file: case,
    })
}

/// Below this `coupling.rigid_spacing` (grid spacings) `check` warns about the lagged rigid
/// correction: the rigid report's dense-point table (the shipped platelet h/2 off the grid)
/// has the lagged half period within 1.5e-4 of the solve's at 1.0 h and 3.7e-3 at 0.9 h.
pub const LAGGED_MIN_SPACING: Real = 1.0;

/// The capillary number below which `cellflow check` warns about the cosine kernel on a
/// deformable cell. Measured (the stiff-cell issue): a spherical capsule in shear (radius
/// 1, 8³ box, Re = 0.1, 1000 vertices, Δt = 0.0025) with cosine4 spins at ω/(γ̇/2) = 0.99
/// at Ca = 6.7e-3, 0.975 at 3.3e-3, 0.95 at 2.2e-3 and 0.79–0.93 at 1.1e-3, with peskin4
/// 0.99 at 1.1e-3; the shipped platelet (`cases/platelet-flipping.toml`, Ca = 1.9e-2 at
/// 2000 1/s and 9.6e-3 at 1000 1/s) has a (T/2)·γ̇ ratio between the two shear rates of
/// 1.035 with cosine4 and 1.013 with peskin4, and its 40³ half period moves by 2.5 %. So
/// up to Ca ≈ 2e-2 the kernel changes a stiff cell's answer by per cents.
pub const COSINE_STIFF_CAPILLARY: Real = 2e-2;

/// The capillary number below which `cellflow check` warns about a membrane whose vertices
/// are closer than [`DENSE_STIFF_EDGE`] grid spacings. Measured (docs/validation/stiff-capsule.md,
/// spherical capsule in shear, 32³, peskin4, monolithic dlm): with edges of 0.9 h the spin is
/// within 0.2 % of the rigid sphere's at Ca = 1e-3 and 1.4 % above it at 1e-4; with 1.4 h
/// within 1 % down to 1e-6.
pub const DENSE_STIFF_CAPILLARY: Real = 1e-3;

/// The mean edge, in grid spacings, below which a stiff membrane is warned about
/// ([`DENSE_STIFF_CAPILLARY`]); between the measured 0.9 h (too dense) and 1.4 h.
pub const DENSE_STIFF_EDGE: Real = 1.2;

/// The mean edge length of a cell's mesh at its initial positions (solver units).
fn mean_edge(cell: &crate::cells::ResolvedCell) -> Real {
    if cell.positions.len() != cell.mesh.vertices().len() {
        return Real::INFINITY;
    }
    let lengths = cellflow_core::membrane::geometry::edge_lengths(&cell.mesh, &cell.positions);
    if lengths.is_empty() {
        Real::INFINITY
    } else {
        lengths.iter().sum::<Real>() / lengths.len() as Real
    }
}

/// The shear rate the case imposes (solver units): the largest over the bounded axes of
/// the walls' tangential velocity difference over the gap, and of the Poiseuille wall shear
/// rate `|g| L Re / 2` of a body force `g` along a wall; `None` without either.
pub fn imposed_shear_rate(grid: &Grid, bc: &FluidBoundaries, params: &FluidParams) -> Option<Real> {
    let mut best: Real = 0.0;
    let lengths = grid.lengths();
    for (a, axis) in [Axis::X, Axis::Y, Axis::Z].into_iter().enumerate() {
        if grid.topology()[a] != Topology::Bounded {
            continue;
        }
        let du = bc.wall_velocity(axis, Side::High) - bc.wall_velocity(axis, Side::Low);
        for d in (0..3).filter(|&d| d != a) {
            best = best.max(du[d].abs() / lengths[a]);
            best = best.max(params.body_force[d].abs() * lengths[a] * params.reynolds / 2.0);
        }
    }
    (best > 0.0 && best.is_finite()).then_some(best)
}

/// The mean distance of `positions` from their centroid (solver units; 0 for none).
pub fn mean_radius(positions: &[Vec3]) -> Real {
    let n = positions.len().max(1) as Real;
    let g = positions.iter().copied().sum::<Vec3>() / n;
    positions.iter().map(|p| (*p - g).length()).sum::<Real>() / n
}

/// The deformable cell of smallest capillary number `Ca = µ γ̇ a / k_s` (solver units:
/// `µ = 1/Re`, `γ̇` [`imposed_shear_rate`], `a` the mean distance of the vertices from
/// their centroid, `k_s` the shear modulus) and that number; `None` without an imposed
/// shear or a deformable cell.
pub fn stiffest_membrane(
    cells: &[crate::cells::ResolvedCell],
    grid: &Grid,
    bc: &FluidBoundaries,
    params: &FluidParams,
) -> Option<(usize, Real)> {
    let gd = imposed_shear_rate(grid, bc, params)?;
    let mut best: Option<(usize, Real)> = None;
    for (i, c) in cells.iter().enumerate() {
        if c.rigid.is_some() || c.positions.is_empty() {
            continue;
        }
        let a = mean_radius(&c.positions);
        let ks = c.parameters.shear_modulus * c.length_unit / c.force_unit;
        if !(ks > 0.0) {
            continue;
        }
        let ca = gd * a / (params.reynolds * ks);
        if ca.is_finite() && best.is_none_or(|(_, b)| ca < b) {
            best = Some((i, ca));
        }
    }
    best
}

/// The case file with every default filled in, as TOML text.
pub fn resolved_toml(case: &ResolvedCase) -> String {
    toml::to_string_pretty(&case.file).unwrap_or_else(|e| format!("# could not serialise: {e}\n"))
}

/// The case-file reference: `(key, unit or type, default, meaning)` for every key.
pub fn reference() -> Vec<(&'static str, &'static str, &'static str, &'static str)> {
    let mut rows = core_reference();
    rows.extend(crate::health::reference());
    rows
}

fn core_reference() -> Vec<(&'static str, &'static str, &'static str, &'static str)> {
    vec![
        (
            "case.name",
            "string",
            "required",
            "run name; default output directory runs/<name>",
        ),
        ("case.description", "string", "\"\"", "free text"),
        (
            "case.units",
            "physical | dimensionless",
            "physical",
            "whether values carry units",
        ),
        (
            "domain.cells",
            "[int; 3]",
            "required",
            "cells per axis (1 for a flat axis)",
        ),
        (
            "domain.length",
            "[length; 3]",
            "required",
            "box side lengths",
        ),
        ("domain.origin", "[length; 3]", "[0, 0, 0]", "box origin"),
        (
            "domain.topology",
            "[periodic | bounded | flat; 3]",
            "required",
            "per-axis topology; bounded = walls at both ends",
        ),
        (
            "domain.spacing",
            "[length; 3]",
            "—",
            "optional check: must equal length / cells on every non-flat axis",
        ),
        (
            "fluid.density",
            "density",
            "required (physical)",
            "fluid density ρ",
        ),
        (
            "fluid.viscosity",
            "dynamic viscosity",
            "required (physical)",
            "fluid viscosity μ (cells share it: viscosity ratio 1)",
        ),
        (
            "fluid.reynolds",
            "number",
            "required (dimensionless)",
            "Re = ρ U_c L_c / μ",
        ),
        (
            "fluid.body_force",
            "[pressure gradient; 3]",
            "[0, 0, 0]",
            "uniform force per volume, e.g. −dp/dx for Poiseuille flow",
        ),
        (
            "fluid.advection",
            "adams-bashforth2 | euler | stokes",
            "adams-bashforth2",
            "explicit advection; euler is the paper's first-order choice",
        ),
        (
            "fluid.contrast",
            "semi-implicit | gmres",
            "semi-implicit",
            "with cells of viscosity_ratio ≠ 1: semi-implicit keeps m_max ∇² implicit and the rest explicit on the tiles the cells occupy (about 1.3× the λ = 1 step; exact at steady state, unconditionally stable, first order in time: lags by about m_max/m_min − 1 steps of the flow's change in the Stokes limit); gmres solves the whole variable-viscosity stage to rtol 1e-8 (15–30 iterations of three Helmholtz solves a step, about 20×; keeps the viscous step's order)",
        ),
        (
            "fluid.viscous",
            "crank-nicolson | backward-euler",
            "crank-nicolson",
            "viscous time discretisation: crank-nicolson is second order but barely damps grid-scale velocity modes at large viscous numbers; backward-euler (first order, L-stable) is for physically small Reynolds numbers with explicit membranes (guide §5)",
        ),
        (
            "fluid.pressure_update",
            "standard | rotational",
            "standard",
            "incremental pressure-correction variant",
        ),
        (
            "fluid.solver",
            "direct | multigrid",
            "direct",
            "elliptic solver back-end",
        ),
        (
            "walls.{x,y,z}_{low,high}",
            "[velocity; 3]",
            "[0, 0, 0]",
            "tangential velocity of a wall of a bounded axis (normal component must be 0)",
        ),
        (
            "initial.velocity",
            "rest | steady | taylor-green | abc",
            "rest",
            "initial velocity field",
        ),
        (
            "initial.amplitude",
            "velocity",
            "U_c",
            "amplitude of taylor-green / abc",
        ),
        ("time.dt", "time", "—", "time step (or time.cfl)"),
        ("time.cfl", "number", "—", "choose Δt = cfl · h_min / U_ref"),
        ("time.end", "time", "—", "end time (or time.steps)"),
        ("time.steps", "int", "—", "number of steps"),
        (
            "time.max_cfl",
            "number",
            "1.0",
            "largest admissible CFL; the case is refused above it, a run stops above 2×",
        ),
        ("scales.length", "length", "smallest bounded length", "L_c"),
        (
            "scales.velocity",
            "velocity",
            "largest wall speed, else Poiseuille speed",
            "U_c",
        ),
        (
            "output.fields_every",
            "int",
            "100",
            "steps between VTK field files (0: first and last only)",
        ),
        (
            "output.diagnostics_every",
            "int",
            "1",
            "steps between diagnostics.csv rows",
        ),
        (
            "output.checkpoint_every",
            "int",
            "0",
            "steps between checkpoints (checkpoints/step_N.ckpt; 0: none on a schedule). With checkpoints on, the last step writes one too; Ctrl-C / SIGTERM always does",
        ),
        (
            "output.checkpoint_interval",
            "time",
            "—",
            "also checkpoint whenever the simulated time passes a multiple of this",
        ),
        (
            "output.checkpoint_keep",
            "int",
            "2",
            "newest checkpoints kept (older ones are removed)",
        ),
        (
            "coupling.scheme",
            "dlm | dlm-paper | ib",
            "dlm",
            "cell–fluid coupling: consistent DLM (implicit multiplier), the paper's literal scheme, explicit immersed boundary",
        ),
        (
            "coupling.kernel",
            "cosine4 | peskin4 | roma3",
            "peskin4",
            "regularised delta kernel: peskin4 (Peskin 2002) has the first-moment condition; cosine4 is the paper's, which lacks it (`check` warns for stiff and rigid cells)",
        ),
        (
            "coupling.density_ratio",
            "number ≥ 1",
            "1.18 (ib: 1)",
            "membrane/fluid density ratio ρr (enters only the excess nodal mass)",
        ),
        (
            "coupling.volume_factor",
            "number",
            "8/3 (dlm-paper: 1)",
            "c of the effective nodal volume ΔV = c h a0",
        ),
        (
            "coupling.extrapolate",
            "bool",
            "true (dlm)",
            "predictor multiplier Λ* = 2Λⁿ − Λⁿ⁻¹ instead of Λⁿ",
        ),
        (
            "coupling.newton_tolerance",
            "number",
            "1e-7",
            "solid-step Newton tolerance, in grid spacings",
        ),
        (
            "coupling.max_newton",
            "int",
            "30",
            "Newton iterations allowed per step",
        ),
        (
            "coupling.max_displacement",
            "number",
            "1.5",
            "largest vertex displacement per step (grid spacings); beyond it the run stops",
        ),
        (
            "coupling.rigid_tolerance",
            "number in (0, 1)",
            "1e-4",
            "relative GMRES tolerance of the rigid-body constraint (rigid cells): the slip at the constraint points over the fluid velocity there; 1e-4 moves a sphere's spin by 1e-7 relative against 1e-10",
        ),
        (
            "coupling.max_rigid_iterations",
            "int",
            "300",
            "GMRES iterations allowed per step for the rigid-body constraint",
        ),
        (
            "coupling.rigid_spacing",
            "number ≥ 0",
            "1.3",
            "smallest distance between a rigid cell's constraint points on its surface, in grid spacings (random sequential addition, independent of the mesh's vertices; 0 = at the vertices); a body only a few h thick is seen by the flow a few per cent larger or smaller as it changes (docs/validation/rigid.md, \"Mechanisms\"); denser points need more GMRES iterations, and below about 1.0 the constraint is nearly singular and the lagged correction departs from the solve by a few 1e-3 (docs/guide.md §5)",
        ),
        (
            "coupling.rigid_interior",
            "bool",
            "false",
            "rigid cells: constrain a lattice of points inside the body as well as its surface (at coupling.rigid_spacing), so the enclosed fluid moves rigidly by construction; it changes a thin body's flipping period by a few per cent at S/h ≈ 4, in the opposite sense to the surface-only constraint (docs/validation/rigid.md, \"Mechanisms\")",
        ),
        (
            "coupling.rigid_correction",
            "solve | lagged",
            "solve",
            "rigid cells: GMRES on the constraint with the fluid's linear response inside (the field ends each step rigid at the constraint points to coupling.rigid_tolerance; one linear fluid solve per iteration), or the body's motion from the dense body-mobility solve alone with the field's share of the correction lagged to the next step (no linear fluid solve; needs fluid.viscous = \"backward-euler\" and one rigid cell alone; a step whose guess slips by more than 25 % of the velocity, such as the first, is solved; the field then keeps the guess's slip, 0.7–0.8 % on the rigid platelet, 3 % in its first steps; docs/guide.md §5)",
        ),
        (
            "coupling.fluid_response",
            "mass | full",
            "mass",
            "how the fluid answers the multiplier inside the dlm solid solve: its fictitious mass alone (partitioned, one fluid solve per step), or its full linear response (monolithic: one linear fluid solve per Newton–Krylov residual; converges in the Stokes regime and at stiff membranes, docs/guide.md §5)",
        ),
        (
            "coupling.membrane_step",
            "bdf2 | backward-euler",
            "bdf2 (with fluid_response = \"full\"; refused without)",
            "the membrane's time scheme in the monolithic solve: BDF2 with the kernel at the step's end (second order, and damps stiff modes as backward Euler does; a cell's first step, with no previous motion, is backward Euler), or backward Euler with the kernel at the step's midpoint (first order); docs/guide.md §5",
        ),
        (
            "cells[].model",
            "membrane | rigid",
            "membrane",
            "a deformable membrane ([cells.membrane]), or a rigid body moved by the implicit rigid-body constraint (no [cells.membrane], no propulsion; use coupling.kernel = \"peskin4\")",
        ),
        (
            "cells[].motion.kind",
            "free | prescribed",
            "free",
            "rigid cells: moved by the fluid, or with prescribed velocity and angular velocity",
        ),
        (
            "cells[].motion.force",
            "[force; 3]",
            "[0, 0, 0]",
            "free rigid cell: external force on the body",
        ),
        (
            "cells[].motion.torque",
            "[energy; 3]",
            "[0, 0, 0]",
            "free rigid cell: external torque about the centroid",
        ),
        (
            "cells[].motion.velocity",
            "[velocity; 3]",
            "required if prescribed",
            "prescribed centroid velocity (all three components: a component left out would be a free axis)",
        ),
        (
            "cells[].motion.angular_velocity",
            "[1/time; 3]",
            "required if prescribed",
            "prescribed angular velocity",
        ),
        (
            "cells[].shape",
            "rbc | sphere | ellipsoid | oblate-spheroid | mesh",
            "required",
            "cell shape",
        ),
        (
            "cells[].vertices",
            "int",
            "1000",
            "vertex count of a generated shape (any count ≥ 12)",
        ),
        (
            "cells[].diameter",
            "length",
            "7.82 um (rbc)",
            "diameter of rbc, sphere, oblate-spheroid",
        ),
        ("cells[].semi_axes", "[length; 3]", "—", "ellipsoid semi-axes"),
        (
            "cells[].aspect",
            "number in (0, 1]",
            "—",
            "oblate-spheroid minor/major axis ratio",
        ),
        (
            "cells[].mesh",
            "path",
            "—",
            "OFF/PLY/OBJ file for shape = mesh, relative to the case file (µm)",
        ),
        ("cells[].center", "[length; 3]", "required", "cell centroid"),
        (
            "cells[].rotation",
            "[degrees; 3]",
            "[0, 0, 0]",
            "rotation about x, then y, then z",
        ),
        (
            "cells[].viscosity_ratio",
            "number > 0",
            "1",
            "interior-to-exterior viscosity ratio λ (membrane cells): the viscous stage becomes a variable-viscosity GMRES solve preconditioned by the direct solver, tens of Helmholtz solves a step (docs/guide.md)",
        ),
        (
            "cells[].interior_viscosity",
            "viscosity",
            "—",
            "interior viscosity (physical cases; λ = this / fluid.viscosity); give it or viscosity_ratio",
        ),
        (
            "cells[].membrane.shear_modulus",
            "tension (N/m)",
            "6.3 uN/m",
            "linear shear modulus µ0; WLC–POW spring parameters follow by the Fedosov relations",
        ),
        (
            "cells[].membrane.bending_modulus",
            "energy",
            "2.4e-19 J",
            "bending modulus k_c",
        ),
        (
            "cells[].membrane.spontaneous_curvature",
            "1/length",
            "0",
            "spontaneous curvature H0",
        ),
        (
            "cells[].membrane.reference_curvature",
            "bool",
            "false",
            "shape memory: each vertex bends about H0 plus its curvature in the generated shape, so that shape is bending-stress-free (julicher only; for stiff non-spherical cells such as platelets)",
        ),
        (
            "cells[].membrane.temperature",
            "temperature",
            "296 K",
            "temperature of the WLC springs",
        ),
        ("cells[].membrane.x0", "number", "1/2.2", "l0 / l_max"),
        ("cells[].membrane.pow_exponent", "number", "2", "POW exponent m"),
        (
            "cells[].membrane.local_area_modulus",
            "tension",
            "4.36e-3 N/m",
            "local area modulus k_t",
        ),
        (
            "cells[].membrane.global_area_modulus",
            "tension",
            "4.36e-3 N/m",
            "global area modulus k_s",
        ),
        (
            "cells[].membrane.volume_modulus",
            "pressure",
            "5.81e4 Pa",
            "volume modulus k_v",
        ),
        (
            "cells[].membrane.shear_viscosity",
            "surface viscosity",
            "0",
            "surface shear viscosity η_s of a Boussinesq–Scriven viscous membrane (e.g. \"0.96e-7 N*s/m\", Tran-Son-Tay 1984's red cell); coupling.scheme = ib and fluid.viscous = backward-euler only; implicit at the grid scale, stable while (η_s + η_d) ≲ 3 (µ_in + µ_out) a (`cellflow check` prints both ratios)",
        ),
        (
            "cells[].membrane.dilatational_viscosity",
            "surface viscosity",
            "0",
            "surface dilatational viscosity η_d (N*s/m); the area constraints already hold the area, so it rarely matters",
        ),
        (
            "cells[].membrane.bending",
            "julicher | level-set | off",
            "julicher",
            "bending model: Jülicher's discrete energy, or the paper's level-set/ENO force (≈ 55 ms per evaluation for a 1000-vertex RBC at h = 0.25 µm; needs the membrane's sheets several level-set spacings apart, see docs/guide.md §5)",
        ),
        (
            "cells[].membrane.level_set_surface",
            "quartic-patches | sextic-patches | triangles",
            "quartic-patches",
            "with bending = \"level-set\": the surface whose signed distance is the level set; sextic patches give Δ_Σ H to third order in the edge length (first for quartic) at ≈ 1.3× the cost; the flat triangles (the paper) do not converge",
        ),
        (
            "cells[].membrane.level_set_stencil",
            "eno | centred",
            "eno",
            "with bending = \"level-set\": the stencils of the derivatives; eno (the paper) adapts them to the data, so the force jumps where a stencil switches; centred keeps them fixed (same order and accuracy on smooth data), so the force is smooth in the positions, as a static equilibrium solver needs, and costs about half (BENCHMARKS.md), but needs the cell at least about 6 level-set cells thick: across the medial axis of a thinner part (an RBC's dimple below h ≈ 0.13 µm) its Δ_Σ H is wrong, and the case is refused with that diagnosis",
        ),
        (
            "cells[].propulsion.thrust",
            "force",
            "required",
            "swimmer thrust r: +r d spread over the body vertices (by area), −r d over the bundle points behind it; zero net force (SPEC §4.6)",
        ),
        (
            "cells[].propulsion.bundle_length",
            "length",
            "required",
            "length of the flagellar-bundle region along −d behind the body's rear",
        ),
        (
            "cells[].propulsion.bundle_points",
            "int",
            "8",
            "bundle stations (each an equal share of −r d; a ring of 4 points if bundle_radius > 0)",
        ),
        (
            "cells[].propulsion.bundle_gap",
            "length",
            "2 h",
            "gap between the body's rear extent along d and the first bundle station",
        ),
        (
            "cells[].propulsion.bundle_radius",
            "length",
            "0 (2 h with torque)",
            "ring radius of the bundle points, where the counter-torque acts",
        ),
        (
            "cells[].propulsion.torque",
            "energy (pN*um)",
            "0",
            "torque dipole: T about d on the body, −T on the bundle (counter-rotation); zero net torque",
        ),
        (
            "cells[].propulsion.tilt",
            "degrees in (−90, 90)",
            "0",
            "tilt of the propulsion axis d from the body's major axis τ (towards a body-fixed side vertex)",
        ),
        (
            "contact.strength",
            "energy",
            "required (with [contact])",
            "repulsion strength ε of U(r) = ε (1 − r/r_c)² between vertices of different cells (and from walls) closer than r_c; largest force 2ε/r_c",
        ),
        (
            "contact.cutoff",
            "length",
            "1 h",
            "repulsion range r_c (at least the mean membrane edge length; see docs/guide.md)",
        ),
        (
            "contact.walls",
            "bool",
            "true",
            "also repel vertices from the walls of bounded axes",
        ),
        (
            "packing.count",
            "int",
            "— (or volume_fraction)",
            "number of cells placed at random without overlap (after the [[cells]] entries)",
        ),
        (
            "packing.volume_fraction",
            "number in (0, 1)",
            "— (or count)",
            "target volume fraction of the box; the count is the nearest integer; fails naming the fraction reached if it cannot pack",
        ),
        (
            "packing.shape",
            "rbc | sphere | ellipsoid | oblate-spheroid | mesh",
            "rbc",
            "shape of every packed cell",
        ),
        ("packing.vertices", "int", "1000", "vertex count per packed cell"),
        (
            "packing.diameter / semi_axes / aspect / mesh",
            "as cells[]",
            "as cells[]",
            "shape parameters, as in [[cells]]",
        ),
        (
            "packing.seed",
            "int",
            "1",
            "seed of the random positions and orientations (same seed, same packing)",
        ),
        (
            "packing.min_gap",
            "length",
            "contact.cutoff, else 1 h",
            "smallest vertex distance between packed cells (raised to 1.2 mean edge lengths so surfaces cannot cross between vertices)",
        ),
        (
            "packing.attempts",
            "int",
            "2000",
            "random placement attempts per cell before the packing is refused (compress: in its dilute start)",
        ),
        (
            "packing.orientation",
            "random | aligned",
            "random",
            "uniformly random orientations, or every cell as generated (random sequential addition packs these denser: random discs jam near 16 %)",
        ),
        (
            "packing.method",
            "rsa | compress",
            "rsa",
            "rsa: random sequential addition at full size (RBCs jam near 16 %); compress: random addition of shrunk cells, then growth to full size in small steps with rigid-body overlap relaxation (RBCs to 30 % and more); both end with a check that no vertex pair is closer than the gap and no vertex lies inside another cell",
        ),
        (
            "packing.membrane.*",
            "as cells[].membrane",
            "as cells[].membrane",
            "membrane parameters of every packed cell",
        ),
        (
            "packing.model",
            "membrane | rigid",
            "membrane",
            "the model of every packed cell (rigid: free, force- and torque-free)",
        ),
        (
            "packing.viscosity_ratio",
            "number > 0",
            "1",
            "interior-to-exterior viscosity ratio of every packed cell",
        ),
        (
            "packing.interior_viscosity",
            "viscosity",
            "—",
            "interior viscosity of every packed cell (physical cases)",
        ),
    ]
}

impl ResolvedCase {
    /// `output.checkpoint_interval` in solver time units (`None` if not given).
    pub fn checkpoint_interval(&self) -> Result<Option<Real>, ConfigError> {
        checkpoint_interval_of(
            &self.file.output,
            "case",
            self.file.case.units == UnitSystem::Dimensionless,
            self.derived.time_scale,
        )
    }

    /// The initial fluid state of the case (ghosts not yet filled; call
    /// [`cellflow_core::fluid::FluidSolver::prepare`]).
    pub fn initial_state(&self) -> Result<cellflow_core::fluid::FluidState, ConfigError> {
        use cellflow_core::fluid::FluidState;
        use std::f64::consts::PI;
        let g = &self.grid;
        let mut s = FluidState::at_rest(g);
        let (kind, amp) = self.initial;
        let l = g.lengths();
        let o = g.origin();
        // Scaled coordinates on [0, 2π] per axis.
        let sc = move |p: Vec3| {
            Vec3::new(
                2.0 * PI * (p.x - o[0]) / l[0],
                2.0 * PI * (p.y - o[1]) / l[1],
                2.0 * PI * (p.z - o[2]) / l[2],
            )
        };
        match kind {
            InitialKind::Rest => {}
            InitialKind::TaylorGreen => {
                s.u.x.fill_with(g, |p| {
                    let q = sc(p);
                    -amp * q.x.cos() * q.y.sin()
                });
                s.u.y.fill_with(g, |p| {
                    let q = sc(p);
                    amp * q.x.sin() * q.y.cos()
                });
            }
            InitialKind::Abc => {
                s.u.x.fill_with(g, |p| {
                    let q = sc(p);
                    amp * (q.z.sin() + q.y.cos())
                });
                s.u.y.fill_with(g, |p| {
                    let q = sc(p);
                    amp * (q.x.sin() + q.z.cos())
                });
                s.u.z.fill_with(g, |p| {
                    let q = sc(p);
                    amp * (q.y.sin() + q.x.cos())
                });
            }
            InitialKind::Steady => {
                let bounded: Vec<usize> = (0..3).filter(|&a| !g.is_open(a)).collect();
                if bounded.len() != 1 {
                    return Err(cerr(
                        "case",
                        "initial.velocity",
                        "'steady' needs exactly one bounded axis (a channel between two walls)",
                    ));
                }
                let a = bounded[0];
                let ax = Axis::from_index(a);
                let lo = self.boundaries.wall_velocity(ax, Side::Low);
                let hi = self.boundaries.wall_velocity(ax, Side::High);
                let gforce = self.params.body_force;
                let re = self.params.reynolds;
                let la = l[a];
                let prof = move |c: usize, p: Vec3| {
                    let y = p[a] - o[a];
                    lo[c] + (hi[c] - lo[c]) * y / la + 0.5 * re * gforce[c] * y * (la - y)
                };
                if a != 0 {
                    s.u.x.fill_with(g, |p| prof(0, p));
                }
                if a != 1 {
                    s.u.y.fill_with(g, |p| prof(1, p));
                }
                if a != 2 {
                    s.u.z.fill_with(g, |p| prof(2, p));
                }
            }
        }
        Ok(s)
    }
}
