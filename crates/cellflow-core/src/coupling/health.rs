//! Health checks of a coupled run: after every step, is the state still one to continue
//! from? Pure checks, no I/O; the command line decides what to do with a failure (stop
//! with a diagnostic dump, or roll back and retry with a smaller time step).
//!
//! Checked after each accepted step (`n` the step, `Δt` its time step, `h_min` the
//! smallest grid spacing), in this order, the first failure reported:
//!
//! 1. the step itself: a [`CouplingError`] (Newton non-convergence naming the vertex,
//!    a vertex moving more than `coupling.max_displacement` grid spacings, a non-finite
//!    force or position, a vertex too close to a wall) becomes [`IssueKind::StepFailed`];
//! 2. non-finite values: pressure (the fluid step already refuses a non-finite velocity),
//!    cell positions `Xⁿ⁺¹` and multiplier forces `Λⁿ⁺¹`;
//! 3. CFL `max|u| Δt / h_min > cfl_limit`;
//! 4. per cell `c` with triangles `t = (a, b, c)`, `n_t = (X_b − X_a) × (X_c − X_a)`:
//!    * inverted triangle: `n_t · n_t' < 0`, with `n_t'` its normal after the previous
//!      accepted step (the reference orientation is carried along the run, so rigid
//!      rotation and tank-treading never trip it, while a triangle folding over within one
//!      step does);
//!    * degenerate triangle: `|n_t|/2 < min_triangle_area_ratio · A₀,t` (rest area `A₀,t`);
//!    * folded edge: two triangles sharing an edge whose normals make an angle
//!      `arccos(n_t · n_s / (|n_t| |n_s|)) > max_fold_angle` (the dihedral's supplement:
//!      0 on a flat sheet, 180° for a sheet folded onto itself). A membrane crease at the
//!      mesh scale — compressive in-plane stress buckling at a wavelength the mesh cannot
//!      resolve — shows here before the springs of the sliver triangles stiffen past the
//!      explicit step's bound and the run blows up (measured on `cases/many-cells.toml` at
//!      γ̇ = 30 1/s: the angle grew from 109° to 180° over 400 steps while the velocity
//!      began to grow, 1000 steps before a force went non-finite); transient creases below
//!      the default limit come and go in healthy tank-treading runs;
//!    * volume drift `|V/V₀ − 1| > max_volume_drift`, `V = Σ_t X_a·(X_b × X_c)/6`;
//!    * area drift `|A/A₀ − 1| > max_area_drift`, `A = Σ_t |n_t|/2`.
//!
//! A [`HealthIssue`] names the step, the time, the cell, the vertex or triangle, the
//! quantity with its value and limit, and the last [`HISTORY`] values of the monitored
//! quantity (per cell: volume drift, area drift, smallest triangle area ratio; global: CFL)
//! from a fixed ring buffer, so a step allocates nothing. Only building a
//! [`HealthIssue`] (once, at a failure) allocates.
//!
//! [`copy_state`] copies a [`CoupledState`] into another of the same shape without
//! allocating: the in-memory last good state of a rollback.

use super::cell::{enclosed_volume, surface_area};
use super::stepper::{CoupledSolver, CoupledState, CoupledStepStats, CouplingError};
use crate::error::BuildError;
use crate::membrane::TriMesh;
use crate::real::{Real, Vec3};

/// Number of past values kept per monitored quantity.
pub const HISTORY: usize = 8;

/// Thresholds of the checks (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HealthLimits {
    /// Largest CFL number `max|u| Δt / h_min` (the command line: 2 × `time.max_cfl`).
    pub cfl_limit: Real,
    /// Largest relative volume change `|V/V₀ − 1|` of a cell.
    pub max_volume_drift: Real,
    /// Largest relative area change `|A/A₀ − 1|` of a cell.
    pub max_area_drift: Real,
    /// Smallest admissible triangle area as a fraction of its rest area.
    pub min_triangle_area_ratio: Real,
    /// Largest angle between the normals of two triangles sharing an edge, in degrees.
    pub max_fold_angle: Real,
}

impl Default for HealthLimits {
    /// 5 % volume, 10 % area: measured on the full shipped runs, `cases/tank-treading.toml`
    /// (20 000 IB steps) peaks at |ΔV/V₀| = 2.2 %, |ΔA/A₀| = 1.3 %, and
    /// `cases/capsule-shear.toml` (300 DLM steps; a capsule deformed at constant volume
    /// gains area) at 0.53 % and 7.8 %. A triangle at 5 % of its rest area is nearly
    /// degenerate; CFL 2 is twice the default `time.max_cfl`. Folds: 175°. Runs that
    /// complete show transient creases: the 500-vertex RBC of `cases/tank-treading.toml`
    /// reaches 124° at 0.4 s, relaxes to 46° by 0.5 s and, as its mesh degrades (smallest
    /// triangle at 17–23 % of its rest area after 1.5 s), 152–168° at 1.7–1.9 s (sampled
    /// every 0.1 s); eight RBCs at γ̇ = 10 1/s stay below 73° over 0.6 s. The runaway crease
    /// of eight RBCs at γ̇ = 30 1/s passed 143° as the velocity began to grow and reached
    /// 180° about 150 steps later, 900 steps before a force went non-finite.
    fn default() -> Self {
        HealthLimits {
            cfl_limit: 2.0,
            max_volume_drift: 0.05,
            max_area_drift: 0.10,
            min_triangle_area_ratio: 0.05,
            max_fold_angle: 175.0,
        }
    }
}

impl HealthLimits {
    /// Errors: a limit that is not finite and positive (the ratio must also be < 1).
    pub fn validate(&self) -> Result<(), BuildError> {
        let pos = |v: Real| v.is_finite() && v > 0.0;
        if !pos(self.cfl_limit) {
            return Err(BuildError::invalid("time.max_cfl", "must be positive"));
        }
        if !pos(self.max_volume_drift) {
            return Err(BuildError::invalid(
                "health.max_volume_drift",
                format!("must be positive, got {}", self.max_volume_drift),
            ));
        }
        if !pos(self.max_area_drift) {
            return Err(BuildError::invalid(
                "health.max_area_drift",
                format!("must be positive, got {}", self.max_area_drift),
            ));
        }
        if !(pos(self.max_fold_angle) && self.max_fold_angle < 180.0) {
            return Err(BuildError::invalid(
                "health.max_fold_angle",
                format!("must be in (0, 180) degrees, got {}", self.max_fold_angle),
            ));
        }
        if !(pos(self.min_triangle_area_ratio) && self.min_triangle_area_ratio < 1.0) {
            return Err(BuildError::invalid(
                "health.min_triangle_area_ratio",
                format!("must be in (0, 1), got {}", self.min_triangle_area_ratio),
            ));
        }
        Ok(())
    }
}

/// A fixed ring buffer of the last [`HISTORY`] values of a quantity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct History {
    values: [Real; HISTORY],
    len: usize,
    head: usize,
}

impl History {
    /// Appends `v`, dropping the oldest value when full.
    pub fn push(&mut self, v: Real) {
        self.values[self.head] = v;
        self.head = (self.head + 1) % HISTORY;
        self.len = (self.len + 1).min(HISTORY);
    }
    /// The values, oldest first.
    pub fn to_vec(&self) -> Vec<Real> {
        let start = (self.head + HISTORY - self.len) % HISTORY;
        (0..self.len)
            .map(|i| self.values[(start + i) % HISTORY])
            .collect()
    }
}

/// What went wrong.
#[derive(Debug, Clone, PartialEq)]
pub enum IssueKind {
    /// The coupled step returned an error (Newton, displacement, placement, fluid).
    StepFailed(CouplingError),
    /// A non-finite value of the named quantity.
    NonFinite(&'static str),
    /// The CFL number exceeds its limit.
    Cfl,
    /// A triangle's normal turned by more than 90° within one step.
    InvertedTriangle,
    /// A triangle's area fell below the fraction of its rest area.
    DegenerateTriangle,
    /// Two triangles sharing an edge folded beyond the angle limit.
    Fold,
    /// A cell's volume drifted beyond the bound.
    VolumeDrift,
    /// A cell's area drifted beyond the bound.
    AreaDrift,
}

impl IssueKind {
    /// Short name (log files, CSV).
    pub fn name(&self) -> &'static str {
        match self {
            IssueKind::StepFailed(CouplingError::Newton { .. }) => "newton",
            IssueKind::StepFailed(CouplingError::Displacement { .. }) => "displacement",
            IssueKind::StepFailed(_) => "step-failed",
            IssueKind::NonFinite(_) => "non-finite",
            IssueKind::Cfl => "cfl",
            IssueKind::InvertedTriangle => "inverted-triangle",
            IssueKind::DegenerateTriangle => "degenerate-triangle",
            IssueKind::Fold => "fold",
            IssueKind::VolumeDrift => "volume-drift",
            IssueKind::AreaDrift => "area-drift",
        }
    }
}

/// A failed health check: where, what, and the recent history of the quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct HealthIssue {
    /// The step that failed (the step being taken, 1-based like the run's step count).
    pub step: u64,
    /// Time at the start of that step (solver units).
    pub time: Real,
    /// The time step it was taken with.
    pub dt: Real,
    /// What.
    pub kind: IssueKind,
    /// The cell, if the issue is a cell's.
    pub cell: Option<usize>,
    /// The vertex, if known.
    pub vertex: Option<usize>,
    /// The triangle, if the issue is a triangle's.
    pub triangle: Option<usize>,
    /// The monitored quantity's name (`volume drift |V/V0 - 1|`, …).
    pub quantity: &'static str,
    /// Its value at the failure (NaN if not measured).
    pub value: Real,
    /// Its limit (NaN if none).
    pub limit: Real,
    /// Its values after the previous accepted steps, oldest first (may be empty).
    pub history: Vec<Real>,
}

impl std::fmt::Display for HealthIssue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "step {} (t = {:.6e}, dt = {:.4e}): {}",
            self.step,
            self.time,
            self.dt,
            self.kind.name()
        )?;
        match &self.kind {
            // The step's error names its cell and vertex itself.
            IssueKind::StepFailed(e) => write!(f, ": {e}")?,
            _ => {
                if let Some(c) = self.cell {
                    write!(f, ", cell {c}")?;
                }
                if let Some(t) = self.triangle {
                    write!(f, ", triangle {t}")?;
                }
                if let Some(v) = self.vertex {
                    write!(f, ", vertex {v}")?;
                }
                write!(f, ": {} = {:.4e}", self.quantity, self.value)?;
                if self.limit.is_finite() {
                    write!(f, " (limit {:.4e})", self.limit)?;
                }
            }
        }
        if !self.history.is_empty() {
            write!(
                f,
                "; {} after the previous steps, oldest first: [",
                self.quantity
            )?;
            for (i, v) in self.history.iter().enumerate() {
                if i > 0 {
                    write!(f, ", ")?;
                }
                write!(f, "{v:.4e}")?;
            }
            write!(f, "]")?;
        }
        Ok(())
    }
}

/// Rest geometry and monitor state of one cell.
#[derive(Debug, Clone)]
struct CellMonitor {
    triangles: Vec<[u32; 3]>,
    /// Per edge: the two triangles sharing it and its first vertex
    /// ([`TriMesh::edge_faces`], [`TriMesh::edges`]).
    edges: Vec<[u32; 3]>,
    rest_areas: Vec<Real>,
    rest_area: Real,
    rest_volume: Real,
    /// Normals `n_t` after the last accepted step (unnormalised).
    normals: Vec<Vec3>,
    /// Normals of the state being checked (swapped in when it is accepted).
    pending: Vec<Vec3>,
    /// Volume drift, area drift, smallest area ratio and largest fold angle (degrees) of
    /// the state being checked.
    measured: [Real; 4],
    volume: History,
    area: History,
    min_ratio: History,
    fold: History,
}

/// The health monitor of a coupled run (see the module docs).
#[derive(Debug, Clone)]
pub struct HealthMonitor {
    limits: HealthLimits,
    h_min: Real,
    cells: Vec<CellMonitor>,
    cfl: History,
}

impl HealthMonitor {
    /// A monitor for `solver`'s cells, with rest shapes `rest[c]` (positions of cell `c` in
    /// its stress-free shape, solver units; any rigid placement) and reference orientation
    /// taken from `state`. Cells without triangles get only the non-finite checks.
    ///
    /// Errors: invalid limits; a rest shape with another vertex count than the cell, or
    /// with a triangle of zero area or a zero volume.
    pub fn new(
        solver: &CoupledSolver,
        rest: &[&[Vec3]],
        state: &CoupledState,
        limits: HealthLimits,
    ) -> Result<HealthMonitor, BuildError> {
        limits.validate()?;
        if rest.len() != solver.cells().len() || state.cells.len() != solver.cells().len() {
            return Err(BuildError::invalid(
                "health",
                format!(
                    "{} rest shapes and {} cell states for {} cells",
                    rest.len(),
                    state.cells.len(),
                    solver.cells().len()
                ),
            ));
        }
        let grid = solver.fluid().grid();
        let h_min = grid
            .h()
            .iter()
            .zip(grid.topology())
            .filter(|(_, t)| *t != crate::grid::Topology::Flat)
            .map(|(h, _)| *h)
            .fold(Real::INFINITY, Real::min);
        let mut cells = Vec::with_capacity(rest.len());
        for (c, mech) in solver.cells().iter().enumerate() {
            let triangles = mech.triangles().map(<[_]>::to_vec).unwrap_or_default();
            let x = rest[c];
            if x.len() != mech.vertex_count() || state.cells[c].x.len() != mech.vertex_count() {
                return Err(BuildError::invalid(
                    "health",
                    format!("cell {c}: rest shape or state has another vertex count"),
                ));
            }
            let rest_areas: Vec<Real> = triangles
                .iter()
                .map(|t| {
                    let [a, b, cc] = t.map(|v| x[v as usize]);
                    0.5 * (b - a).cross(cc - a).length()
                })
                .collect();
            if let Some(t) = rest_areas.iter().position(|a| !(a.is_finite() && *a > 0.0)) {
                return Err(BuildError::invalid(
                    "health",
                    format!("cell {c}: triangle {t} has zero rest area"),
                ));
            }
            let edges = if triangles.is_empty() {
                Vec::new()
            } else {
                let mesh = TriMesh::new(x.to_vec(), triangles.clone()).map_err(|e| {
                    BuildError::invalid("health", format!("cell {c}: rest mesh: {e}"))
                })?;
                mesh.edge_faces()
                    .iter()
                    .zip(mesh.edges())
                    .map(|(f, e)| [f[0], f[1], e[0]])
                    .collect()
            };
            let rest_volume = enclosed_volume(&triangles, x);
            let volume_ok = rest_volume.is_finite() && rest_volume.abs() > 0.0;
            if !triangles.is_empty() && !volume_ok {
                return Err(BuildError::invalid(
                    "health",
                    format!("cell {c}: zero rest volume"),
                ));
            }
            let mut m = CellMonitor {
                rest_area: surface_area(&triangles, x),
                rest_volume,
                normals: vec![Vec3::ZERO; triangles.len()],
                pending: vec![Vec3::ZERO; triangles.len()],
                measured: [0.0; 4],
                edges,
                rest_areas,
                triangles,
                volume: History::default(),
                area: History::default(),
                min_ratio: History::default(),
                fold: History::default(),
            };
            let xs = &state.cells[c].x;
            for (n, t) in m.normals.iter_mut().zip(&m.triangles) {
                *n = normal(t, xs);
            }
            cells.push(m);
        }
        Ok(HealthMonitor {
            limits,
            h_min,
            cells,
            cfl: History::default(),
        })
    }

    /// The limits.
    pub fn limits(&self) -> &HealthLimits {
        &self.limits
    }

    /// Copies `other`'s monitor state (histories, reference orientation) into `self`
    /// without allocating; both must monitor the same cells.
    pub fn copy_from(&mut self, other: &HealthMonitor) {
        self.limits = other.limits;
        self.cfl = other.cfl;
        for (a, b) in self.cells.iter_mut().zip(&other.cells) {
            a.normals.copy_from_slice(&b.normals);
            a.measured = b.measured;
            a.volume = b.volume;
            a.area = b.area;
            a.min_ratio = b.min_ratio;
            a.fold = b.fold;
        }
    }

    /// The issue of a failed step `step` (started at `time`, time step `dt`): the step's
    /// error with the cell and vertex it names.
    pub fn step_failed(
        &self,
        step: u64,
        time: Real,
        dt: Real,
        error: CouplingError,
    ) -> HealthIssue {
        let (cell, vertex) = match &error {
            CouplingError::Newton { cell, vertex, .. }
            | CouplingError::Displacement { cell, vertex, .. }
            | CouplingError::NonFinite { cell, vertex, .. } => (Some(*cell), Some(*vertex)),
            CouplingError::Placement { cell, .. }
            | CouplingError::ForcingPlacement { cell, .. } => (Some(*cell), None),
            _ => (None, None),
        };
        let (quantity, value, history) = match &error {
            CouplingError::Newton { residual, .. } => {
                ("Newton residual (grid spacings)", *residual, vec![])
            }
            CouplingError::Displacement { moved, .. } => {
                ("vertex displacement (grid spacings)", *moved, vec![])
            }
            _ => ("CFL", Real::NAN, self.cfl.to_vec()),
        };
        HealthIssue {
            step,
            time,
            dt,
            kind: IssueKind::StepFailed(error),
            cell,
            vertex,
            triangle: None,
            quantity,
            value,
            limit: Real::NAN,
            history,
        }
    }

    /// Checks the state after step `step` (started at `time`, taken with `dt`, statistics
    /// `stats`). On success records the monitored values and the triangles' orientation
    /// as the new reference; on failure changes nothing and returns the first issue.
    /// Allocation-free unless it fails.
    pub fn check(
        &mut self,
        step: u64,
        time: Real,
        dt: Real,
        state: &CoupledState,
        stats: &CoupledStepStats,
    ) -> Result<(), Box<HealthIssue>> {
        let issue = |kind, cell, vertex, triangle, quantity, value, limit, history| {
            Box::new(HealthIssue {
                step,
                time,
                dt,
                kind,
                cell,
                vertex,
                triangle,
                quantity,
                value,
                limit,
                history,
            })
        };
        let p = state.fluid.p.data();
        if let Some(i) = p.iter().position(|v| !v.is_finite()) {
            return Err(issue(
                IssueKind::NonFinite("pressure"),
                None,
                None,
                None,
                "pressure (storage index)",
                i as Real,
                Real::NAN,
                vec![],
            ));
        }
        for (c, cs) in state.cells.iter().enumerate() {
            for (what, v) in [("position", &cs.x), ("multiplier force", &cs.lambda)] {
                if let Some(k) = v.iter().position(|p| !p.is_finite()) {
                    return Err(issue(
                        IssueKind::NonFinite(what),
                        Some(c),
                        Some(k),
                        None,
                        what,
                        Real::NAN,
                        Real::NAN,
                        vec![],
                    ));
                }
            }
        }
        let cfl = stats.fluid.max_velocity * dt / self.h_min;
        if !(cfl <= self.limits.cfl_limit) {
            return Err(issue(
                IssueKind::Cfl,
                None,
                None,
                None,
                "CFL max|u| dt / h_min",
                cfl,
                self.limits.cfl_limit,
                self.cfl.to_vec(),
            ));
        }
        let l = self.limits;
        for (c, m) in self.cells.iter_mut().enumerate() {
            if m.triangles.is_empty() {
                continue;
            }
            let x = &state.cells[c].x;
            let (mut vol, mut area) = (0.0, 0.0);
            let (mut worst, mut worst_t) = (Real::INFINITY, 0);
            for (t, tri) in m.triangles.iter().enumerate() {
                let n = normal(tri, x);
                m.pending[t] = n;
                if n.dot(m.normals[t]) < 0.0 {
                    return Err(issue(
                        IssueKind::InvertedTriangle,
                        Some(c),
                        Some(tri[0] as usize),
                        Some(t),
                        "normal . previous normal / |previous normal|^2",
                        n.dot(m.normals[t]) / m.normals[t].length_squared(),
                        0.0,
                        vec![],
                    ));
                }
                let a = 0.5 * n.length();
                area += a;
                let [p, q, r] = tri.map(|v| x[v as usize]);
                vol += p.dot(q.cross(r));
                let ratio = a / m.rest_areas[t];
                if ratio < worst {
                    (worst, worst_t) = (ratio, t);
                }
            }
            vol /= 6.0;
            if worst < l.min_triangle_area_ratio {
                let tri = m.triangles[worst_t];
                return Err(issue(
                    IssueKind::DegenerateTriangle,
                    Some(c),
                    Some(tri[0] as usize),
                    Some(worst_t),
                    "smallest triangle area / rest area",
                    worst,
                    l.min_triangle_area_ratio,
                    m.min_ratio.to_vec(),
                ));
            }
            let (mut fold_cos, mut fold_e) = (1.0, 0);
            for (e, [t, u, _]) in m.edges.iter().enumerate() {
                let (a, b) = (m.pending[*t as usize], m.pending[*u as usize]);
                let cos = a.dot(b) / (a.length() * b.length());
                if cos < fold_cos {
                    (fold_cos, fold_e) = (cos, e);
                }
            }
            let fold = fold_cos.clamp(-1.0, 1.0).acos().to_degrees();
            if fold > l.max_fold_angle {
                let [t, _, v] = m.edges[fold_e];
                return Err(issue(
                    IssueKind::Fold,
                    Some(c),
                    Some(v as usize),
                    Some(t as usize),
                    "largest angle between the normals of neighbouring triangles (degrees)",
                    fold,
                    l.max_fold_angle,
                    m.fold.to_vec(),
                ));
            }
            let dv = vol / m.rest_volume - 1.0;
            if !(dv.abs() <= l.max_volume_drift) {
                return Err(issue(
                    IssueKind::VolumeDrift,
                    Some(c),
                    None,
                    None,
                    "volume drift V/V0 - 1",
                    dv,
                    l.max_volume_drift,
                    m.volume.to_vec(),
                ));
            }
            let da = area / m.rest_area - 1.0;
            if !(da.abs() <= l.max_area_drift) {
                return Err(issue(
                    IssueKind::AreaDrift,
                    Some(c),
                    None,
                    None,
                    "area drift A/A0 - 1",
                    da,
                    l.max_area_drift,
                    m.area.to_vec(),
                ));
            }
            m.measured = [dv, da, worst, fold];
        }
        // Accepted: record.
        self.cfl.push(cfl);
        for m in self.cells.iter_mut().filter(|m| !m.triangles.is_empty()) {
            std::mem::swap(&mut m.normals, &mut m.pending);
            let [dv, da, worst, fold] = m.measured;
            m.volume.push(dv);
            m.area.push(da);
            m.min_ratio.push(worst);
            m.fold.push(fold);
        }
        Ok(())
    }

    /// Per-triangle area ratio `|n_t|/(2 A₀,t)` of cell `c` at `x` into `out` (for a
    /// diagnostic dump); empty for a cell without triangles.
    pub fn triangle_area_ratios(&self, c: usize, x: &[Vec3], out: &mut Vec<Real>) {
        out.clear();
        if let Some(m) = self.cells.get(c) {
            out.extend(
                m.triangles
                    .iter()
                    .zip(&m.rest_areas)
                    .map(|(t, a0)| 0.5 * normal(t, x).length() / a0),
            );
        }
    }

    /// Per-triangle `n_t · n_t'` sign (−1 inverted since the last accepted step, +1 not) of
    /// cell `c` at `x` into `out` (for a diagnostic dump).
    pub fn triangle_orientation(&self, c: usize, x: &[Vec3], out: &mut Vec<Real>) {
        out.clear();
        if let Some(m) = self.cells.get(c) {
            out.extend(m.triangles.iter().zip(&m.normals).map(|(t, n0)| {
                if normal(t, x).dot(*n0) < 0.0 {
                    -1.0
                } else {
                    1.0
                }
            }));
        }
    }
}

fn normal(t: &[u32; 3], x: &[Vec3]) -> Vec3 {
    let [a, b, c] = t.map(|v| x[v as usize]);
    (b - a).cross(c - a)
}

/// Copies `src` into `dst` (same grid and vertex counts) without allocating.
///
/// Errors: states of different shapes (nothing is copied then).
pub fn copy_state(dst: &mut CoupledState, src: &CoupledState) -> Result<(), String> {
    if dst.cells.len() != src.cells.len()
        || dst.fluid.p.data().len() != src.fluid.p.data().len()
        || dst
            .cells
            .iter()
            .zip(&src.cells)
            .any(|(a, b)| a.x.len() != b.x.len())
    {
        return Err("copy_state: the states have different shapes".into());
    }
    let (d, s) = (&mut dst.fluid, &src.fluid);
    d.u.copy_from(&s.u);
    d.p.copy_from(&s.p);
    d.advection_prev.copy_from(&s.advection_prev);
    d.time = s.time;
    d.step = s.step;
    d.has_prev = s.has_prev;
    for (a, b) in dst.cells.iter_mut().zip(&src.cells) {
        a.x.copy_from_slice(&b.x);
        a.x_prev.copy_from_slice(&b.x_prev);
        a.lambda.copy_from_slice(&b.lambda);
        a.lambda_prev.copy_from_slice(&b.lambda_prev);
    }
    dst.dt_prev = src.dt_prev;
    Ok(())
}
