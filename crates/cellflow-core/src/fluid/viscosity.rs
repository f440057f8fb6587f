//! Variable viscosity: the stress-divergence operator on the MAC grid and its implicit
//! solve with the constant-coefficient direct solver as preconditioner.
//!
//! # Equation
//!
//! With a viscosity `μ(x) = μ_out m(x)` (`m` the ratio to the suspending fluid's viscosity:
//! 1 outside the cells, `λ` inside), the dimensionless viscous term of the momentum equation
//! is `ν ∇·[m (∇u + ∇uᵀ)]`, `ν = 1/Re` built on `μ_out`. Where `m ≡ 1` and `∇·u = 0` it is
//! `ν ∇²u`, the constant-coefficient term of [`super::stepper`].
//!
//! # Discretisation (MAC, second order)
//!
//! The stress `τ = m (∇u + ∇uᵀ)` lives where its differences are centred:
//!
//! | component | location | value |
//! |---|---|---|
//! | `τ_aa` | cell centres | `2 m_c (u_a(i_a + 1) − u_a(i_a)) / h_a` |
//! | `τ_ab`, `a ≠ b` | edges nodal in `a` and `b`, centred in the third axis `c` | `m_e [(u_a(q) − u_a(q − e_b))/h_b + (u_b(q) − u_b(q − e_a))/h_a]` |
//!
//! and `(A u)_a = (∇·τ)_a` at the `a`-faces is the divergence of the row:
//! `(τ_aa(p) − τ_aa(p − e_a))/h_a + Σ_{b≠a} (τ_ab(p + e_b) − τ_ab(p))/h_b`. Ghost values are
//! those of [`super::bc`]: periodic copies; at a wall the normal component's wall face is 0 and
//! the tangential component's ghost is the quadratic extrapolation through the wall velocity,
//! `u₋₁ = (8U_w − 6u₀ + u₁)/3`, so that the one-sided wall derivative is
//! `(9u₀ − u₁ − 8U_w)/(3h)`, second order. With `m ≡ 1` the operator is exactly
//! `L u + G D u` (the vector Laplacian of [`crate::ops::axis`], walls included, plus the
//! gradient of the divergence), tested; on a periodic box it is symmetric and dissipative,
//! `⟨A u, u⟩ = −Σ τ : ∇u h³ ≤ 0`, tested.
//!
//! Viscosity locations: `m_c` at the cell centres, `m_e` at the three edge families
//! ([`ViscosityField`]), either sampled from a function or averaged from the centres over the
//! four cells around each edge. The harmonic mean is the one that makes a layer with a jump
//! in `m` exact (a shear layer's `τ_xy` is continuous, so the velocity difference across an
//! edge is `τ h (1/m₁ + 1/m₂)/2`), tested on a two-viscosity Couette flow.
//!
//! # The implicit solve
//!
//! The viscous step solves `(I − α A) u = r` (`α = νΔt` backward Euler, `νΔt/2`
//! Crank–Nicolson) on the unknown faces, the walls' contribution `α A(u_walls)` moved to the
//! right-hand side. `A` couples the components and has variable coefficients, so it is solved
//! by flexible GMRES ([`crate::coupling::gmres`]) right-preconditioned by the three
//! constant-coefficient Helmholtz solves `(I − α m̄ L)⁻¹` of the fluid step's own solvers (the
//! FFT/DCT direct solver or multigrid): the approach of Fai, Griffith, Mori & Peskin (SIAM
//! J. Sci. Comput. 35, 2013, "Immersed boundary method for variable viscosity and variable
//! density problems using fast constant-coefficient linear solvers I"). In the Stokes limit
//! `P⁻¹A` has its spectrum in `[m_min/m̄, 2 m_max/m̄]` (divergence-free modes see `m L`,
//! gradient modes `2 m L`), so the iteration count grows with the contrast, not with the
//! grid. `m̄ = √(2 m_min m_max)` is the geometric centre of that interval; GMRES is nearly
//! indifferent to it (measured, `tests/fluid_viscosity.rs`: `m̄` = `m_min`, the geometric or
//! arithmetic mean or `m_max` change the counts by at most two). Measured at the default
//! rtol 1e-8 ([`ViscousSolveOptions`]): 19–25 iterations for the smooth 3:1 manufactured
//! fields on 8³–64³; 29–30 and 25 for a ball of ratio 0.1 and 5 at viscous number 1000 on
//! 16³ and 32³ (independent of the grid); 14–16 for the tank-treading RBC at λ = 0.29.
//! Each iteration is three constant-coefficient solves and one application of `A` (the
//! stresses computed once on centres and edges, then their divergence), so the
//! variable-viscosity stage costs tens of the constant one's (BENCHMARKS.md). The step is as stable as the
//! constant-coefficient one (backward Euler: L-stable; no time-step bound from the
//! viscosity, since the whole operator is implicit).
//!
//! Units: dimensionless (lengths in `L_c`, `m` a ratio). Reference for the staggered stress
//! discretisation: Harlow & Welch (1965); for the variable-coefficient form on the MAC grid,
//! e.g. Fai et al. (2013) §2.2.

use rayon::prelude::*;

use crate::coupling::gmres::{Gmres, GmresOptions, GmresStats};
use crate::error::{BuildError, SolveError};
use crate::field::{Field, MacVector};
use crate::fluid::bc::{fill_ghosts_velocity, FluidBoundaries};
use crate::grid::{Center, Grid, Location};
use crate::ops::axis::OperatorSpec;
use crate::poisson::EllipticSolver;
use crate::real::{Real, Vec3};

/// How the fluid step's viscous stage treats a viscosity field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum ContrastScheme {
    /// The whole variable operator implicit: GMRES with the constant-coefficient
    /// preconditioner ([`ViscousSolve`]), to its tolerance every step.
    #[default]
    Gmres,
    /// The constant part `m̄ L` implicit with `m̄ = m_max`, the remainder `A − m̄ L` explicit
    /// at `uⁿ`: one application of `A` and the three direct solves a step. Exact at steady
    /// state; unconditionally stable for `m̄ ≥ m_max` (a divergence-free mode of ratio `m` is
    /// multiplied by `(1 + α|l|(m̄ − m))/(1 + α|l|m̄) ∈ (0, 1)`, a gradient mode by the same
    /// with `2m`, in `(−1, 1)`); in the Stokes limit the remainder's error contracts by
    /// `1 − m_min/m_max` a step, so the velocity lags the implicit one by about
    /// `(m_max/m_min − 1)` steps of its change.
    SemiImplicit,
}

/// How edge values are formed from cell-centred ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeAverage {
    /// The arithmetic mean of the four cells around the edge.
    Arithmetic,
    /// The harmonic mean (exact for a layered jump in viscosity; module docs).
    Harmonic,
}

/// Values on one family of edges: nodal along the two axes other than `centred`, cell-
/// centred along `centred`; `n + 1` nodes along a nodal axis (periodic node `n` repeats
/// node 0), `n` along the centred axis. No ghosts.
#[derive(Debug, Clone, PartialEq)]
struct EdgeArray {
    dims: [usize; 3],
    data: Vec<Real>,
}

impl EdgeArray {
    fn new(grid: &Grid, centred: usize) -> Self {
        let n = grid.n();
        let dims = std::array::from_fn(|d| if d == centred { n[d] } else { n[d] + 1 });
        EdgeArray {
            dims,
            data: vec![0.0; dims[0] * dims[1] * dims[2]],
        }
    }
    #[inline(always)]
    fn at(&self, q: [isize; 3]) -> Real {
        self.data[q[0] as usize + self.dims[0] * (q[1] as usize + self.dims[1] * q[2] as usize)]
    }

    /// Sets every value to `f(q)` of its index `q`, in parallel over the planes of z.
    fn fill(&mut self, f: impl Fn([isize; 3]) -> Real + Sync) {
        let d = self.dims;
        self.data
            .par_chunks_mut(d[0] * d[1])
            .enumerate()
            .for_each(|(k, plane)| {
                for j in 0..d[1] {
                    for i in 0..d[0] {
                        plane[i + d[0] * j] = f([i as isize, j as isize, k as isize]);
                    }
                }
            });
    }
}

/// The two nodal axes `(a, b)`, `a < b`, of the edge family centred along `c`.
fn nodal_axes(c: usize) -> (usize, usize) {
    match c {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

/// The viscosity ratio `m` at the cell centres and the three edge families (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ViscosityField {
    centre: Field<Center>,
    /// `edge[c]`: the edges centred along axis `c` (c = 2: the xy-edges of `τ_xy`).
    edge: [EdgeArray; 3],
    range: (Real, Real),
}

impl ViscosityField {
    /// `m` sampled from `f` at the cell centres and the edges.
    ///
    /// Errors: a value that is not positive and finite (the error names the point).
    pub fn from_fn(grid: &Grid, f: impl Fn(Vec3) -> Real + Sync) -> Result<Self, BuildError> {
        let mut centre = Field::<Center>::zeros(grid);
        centre.fill_with(grid, &f);
        crate::fluid::bc::fill_ghosts_center(grid, &mut centre);
        let (h, o) = (grid.h(), grid.origin());
        let edge = std::array::from_fn(|c| {
            let mut e = EdgeArray::new(grid, c);
            e.fill(|q| {
                let at = |a: usize| {
                    let off = if a == c { 0.5 } else { 0.0 };
                    o[a] + (q[a] as Real + off) * h[a]
                };
                f(Vec3::new(at(0), at(1), at(2)))
            });
            e
        });
        let mut field = ViscosityField {
            centre,
            edge,
            range: (1.0, 1.0),
        };
        field.validate()?;
        Ok(field)
    }

    /// `m` given at the cell centres (interior values of `centre`), the edges averaged from
    /// the four cells around each (walls: the cell itself, periodic axes: wrapped).
    ///
    /// Errors: a shape that is not `grid`'s, a value that is not positive and finite.
    pub fn from_centres(
        grid: &Grid,
        centre: &Field<Center>,
        average: EdgeAverage,
    ) -> Result<Self, BuildError> {
        let mut f = ViscosityField {
            centre: Field::zeros(grid),
            edge: std::array::from_fn(|c| EdgeArray::new(grid, c)),
            range: (1.0, 1.0),
        };
        f.set_centres(grid, centre, average)?;
        Ok(f)
    }

    /// Replaces the values by `centre` and its edge averages, in place (no allocation: the
    /// coupled step refreshes the field every step as the cells move).
    ///
    /// Errors: as [`ViscosityField::from_centres`]; on error the field is unchanged only in
    /// its shape, and must not be used.
    pub fn set_centres(
        &mut self,
        grid: &Grid,
        centre: &Field<Center>,
        average: EdgeAverage,
    ) -> Result<(), BuildError> {
        if centre.shape() != grid.shape::<Center>() || !self.fits(grid) {
            return Err(BuildError::invalid(
                "viscosity",
                format!(
                    "a centre field of shape {:?} for a grid of {:?} cells",
                    centre.shape(),
                    grid.n()
                ),
            ));
        }
        self.centre.copy_from(centre);
        crate::fluid::bc::fill_ghosts_center(grid, &mut self.centre);
        let c = View::of(&self.centre);
        for (cax, e) in self.edge.iter_mut().enumerate() {
            let (a, b) = nodal_axes(cax);
            e.fill(|q| {
                let mut vals = [0.0; 4];
                for (s, v) in vals.iter_mut().enumerate() {
                    let mut p = q;
                    p[a] -= (s & 1) as isize;
                    p[b] -= (s >> 1) as isize;
                    *v = c.at(p);
                }
                match average {
                    EdgeAverage::Arithmetic => 0.25 * vals.iter().sum::<Real>(),
                    EdgeAverage::Harmonic => 4.0 / vals.iter().map(|v| 1.0 / v).sum::<Real>(),
                }
            });
        }
        self.validate()
    }

    /// Checks every value is positive and finite, and records the range. The range is a
    /// parallel min/max (exact, so independent of the thread count); only a field with a
    /// bad value is scanned again in order, to name the first.
    fn validate(&mut self) -> Result<(), BuildError> {
        let minmax = |d: &[Real]| {
            d.par_chunks(1 << 14)
                .map(|c| {
                    c.iter().fold(
                        (Real::INFINITY, Real::NEG_INFINITY, true),
                        |(lo, hi, ok), &v| (lo.min(v), hi.max(v), ok && v.is_finite() && v > 0.0),
                    )
                })
                .reduce(
                    || (Real::INFINITY, Real::NEG_INFINITY, true),
                    |a, b| (a.0.min(b.0), a.1.max(b.1), a.2 && b.2),
                )
        };
        // The centre field's ghosts are copies of interior values (periodic, even walls), so
        // its whole storage has the interior's range.
        let mut all = minmax(self.centre.data());
        for e in &self.edge {
            let r = minmax(&e.data);
            all = (all.0.min(r.0), all.1.max(r.1), all.2 && r.2);
        }
        if all.2 {
            self.range = (all.0, all.1);
            return Ok(());
        }
        let good = |v: Real| v.is_finite() && v > 0.0;
        let mut bad = None;
        self.centre.for_each_interior(|i, j, k, v| {
            if !good(v) && bad.is_none() {
                bad = Some(format!("cell ({i}, {j}, {k}): {v}"));
            }
        });
        for (c, e) in self.edge.iter().enumerate() {
            if let (None, Some(n)) = (&bad, e.data.iter().position(|&v| !good(v))) {
                bad = Some(format!(
                    "edge {n} of the family centred along {c}: {}",
                    e.data[n]
                ));
            }
        }
        // The ghosts copy interior values, so a bad value is always found above.
        let what = bad.unwrap_or_else(|| "a ghost value".into());
        Err(BuildError::invalid(
            "viscosity",
            format!("the viscosity ratio must be positive and finite, got {what}"),
        ))
    }

    /// The uniform ratio `m` (no contrast).
    pub fn uniform(grid: &Grid, m: Real) -> Result<Self, BuildError> {
        Self::from_fn(grid, |_| m)
    }

    /// Smallest and largest value.
    pub fn range(&self) -> (Real, Real) {
        self.range
    }

    /// The preconditioner's constant ratio `m̄ = √(2 m_min m_max)` (module docs).
    pub fn preconditioner_ratio(&self) -> Real {
        (2.0 * self.range.0 * self.range.1).sqrt()
    }

    /// Whether the field was built for `grid`'s shape.
    pub fn fits(&self, grid: &Grid) -> bool {
        self.centre.shape() == grid.shape::<Center>()
    }
}

/// Read access to a ghosted field by signed index.
#[derive(Clone, Copy)]
struct View<'a> {
    data: &'a [Real],
    stride: [usize; 3],
}

impl<'a> View<'a> {
    fn of<L: Location>(f: &'a Field<L>) -> Self {
        View {
            data: f.data(),
            stride: f.stride(),
        }
    }
    #[inline(always)]
    fn at(&self, p: [isize; 3]) -> Real {
        self.data[(p[0] + 1) as usize
            + self.stride[1] * (p[1] + 1) as usize
            + self.stride[2] * (p[2] + 1) as usize]
    }
}

#[inline(always)]
fn shift(mut p: [isize; 3], axis: usize, by: isize) -> [isize; 3] {
    p[axis] += by;
    p
}

/// The stress `τ = m(∇u + ∇uᵀ)` where it lives (module docs): `normal[a]` = `τ_aa` at
/// the cell centres (ghosts filled periodically), `shear[c]` = `τ_ab` on the edges centred
/// along `c` (`{a, b, c} = {0, 1, 2}`). Computed once per application of the operator, so
/// each stress is evaluated once and the divergence reads six values a face.
#[derive(Debug, Clone)]
struct Stresses {
    normal: [Field<Center>; 3],
    shear: [EdgeArray; 3],
}

impl Stresses {
    fn new(grid: &Grid) -> Self {
        Stresses {
            normal: std::array::from_fn(|_| Field::zeros(grid)),
            shear: std::array::from_fn(|c| EdgeArray::new(grid, c)),
        }
    }

    /// `τ` of `u` (ghosts filled) with the viscosity `m`.
    fn compute(&mut self, grid: &Grid, m: &ViscosityField, u: [View<'_>; 3]) {
        let h = grid.h();
        let n = grid.shape::<Center>();
        let mc = View::of(&m.centre);
        for (a, f) in self.normal.iter_mut().enumerate() {
            let st = f.stride();
            let ua = u[a];
            f.data_mut()
                .par_chunks_mut(st[2])
                .enumerate()
                .filter(|(kk, _)| *kk >= 1 && *kk <= n[2])
                .for_each(|(kk, plane)| {
                    let k = kk as isize - 1;
                    for j in 0..n[1] as isize {
                        for i in 0..n[0] as isize {
                            let c = [i, j, k];
                            plane[(i + 1) as usize + st[1] * (j + 1) as usize] =
                                2.0 * mc.at(c) * (ua.at(shift(c, a, 1)) - ua.at(c)) / h[a];
                        }
                    }
                });
            crate::fluid::bc::fill_ghosts_center(grid, f);
        }
        for (c, e) in self.shear.iter_mut().enumerate() {
            let (a, b) = nodal_axes(c);
            let me = &m.edge[c];
            let (ua, ub) = (u[a], u[b]);
            e.fill(|q| {
                let dua = (ua.at(q) - ua.at(shift(q, b, -1))) / h[b];
                let dub = (ub.at(q) - ub.at(shift(q, a, -1))) / h[a];
                me.at(q) * (dua + dub)
            });
        }
    }

    /// `(∇·τ)_a` on the unknowns of component `a` (the box of `spec`, x fastest) into `out`.
    fn divergence(&self, grid: &Grid, a: usize, spec: &OperatorSpec, out: &mut [Real]) {
        let h = grid.h();
        let dims = spec.dims();
        let start = spec.start();
        let ny = dims[1].max(1);
        let taa = View::of(&self.normal[a]);
        let others: [(usize, &EdgeArray); 2] = match a {
            0 => [(1, &self.shear[2]), (2, &self.shear[1])],
            1 => [(0, &self.shear[2]), (2, &self.shear[0])],
            _ => [(0, &self.shear[1]), (1, &self.shear[0])],
        };
        out.par_chunks_mut(dims[0].max(1))
            .enumerate()
            .for_each(|(r, line)| {
                let j = (r % ny + start[1]) as isize;
                let k = (r / ny + start[2]) as isize;
                for (i, o) in line.iter_mut().enumerate() {
                    let p = [(i + start[0]) as isize, j, k];
                    let mut s = (taa.at(p) - taa.at(shift(p, a, -1))) / h[a];
                    for (b, e) in others {
                        s += (e.at(shift(p, b, 1)) - e.at(p)) / h[b];
                    }
                    *o = s;
                }
            });
    }
}

/// `out = ∇·[m(∇u + ∇uᵀ)]` at every unknown face (wall faces and ghosts of `out` are left
/// zero). `u` needs its ghosts filled ([`fill_ghosts_velocity`]). Allocates its
/// workspace; [`ViscousSolve::apply`] does the same in a kept one.
pub fn stress_divergence(grid: &Grid, m: &ViscosityField, u: &MacVector, out: &mut MacVector) {
    let mut tau = Stresses::new(grid);
    tau.compute(grid, m, [View::of(&u.x), View::of(&u.y), View::of(&u.z)]);
    let specs = face_specs(grid);
    let mut buf = Vec::new();
    out.clear();
    for (a, spec) in specs.iter().enumerate() {
        buf.resize(spec.len(), 0.0);
        tau.divergence(grid, a, spec, &mut buf);
        match a {
            0 => out.x.scatter_box(spec.start(), spec.dims(), &buf),
            1 => out.y.scatter_box(spec.start(), spec.dims(), &buf),
            _ => out.z.scatter_box(spec.start(), spec.dims(), &buf),
        }
    }
}

/// The unknown layouts of the three velocity components.
pub fn face_specs(grid: &Grid) -> [OperatorSpec; 3] {
    [
        OperatorSpec::for_location::<crate::grid::FaceX>(grid),
        OperatorSpec::for_location::<crate::grid::FaceY>(grid),
        OperatorSpec::for_location::<crate::grid::FaceZ>(grid),
    ]
}

/// Options of the implicit viscous solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViscousSolveOptions {
    /// Relative tolerance of GMRES on `‖r − (I − αA)u‖ / ‖r‖`.
    pub rtol: Real,
    /// Iterations between restarts.
    pub restart: usize,
    /// Iterations allowed.
    pub max_iterations: usize,
}

impl Default for ViscousSolveOptions {
    fn default() -> Self {
        ViscousSolveOptions {
            rtol: 1e-8,
            restart: 30,
            max_iterations: 300,
        }
    }
}

impl ViscousSolve {
    /// `out = A u = ∇·[m(∇u + ∇uᵀ)]` at the unknown faces, as [`stress_divergence`] but
    /// in this workspace's buffers (no allocation). `u` needs its ghosts.
    pub fn apply(&mut self, grid: &Grid, m: &ViscosityField, u: &MacVector, out: &mut MacVector) {
        let off = self.offsets;
        apply_flat(&mut self.tau, grid, m, u, &self.specs, &off, &mut self.b);
        out.clear();
        scatter(&self.specs, &off, &self.b, out);
    }
}

/// Workspace of the implicit solve `(I − αA)u = r` (module docs); allocated once.
#[derive(Debug, Clone)]
pub struct ViscousSolve {
    options: ViscousSolveOptions,
    gmres: Gmres,
    specs: [OperatorSpec; 3],
    offsets: [usize; 4],
    x: Vec<Real>,
    b: Vec<Real>,
    work: MacVector,
    rest: FluidBoundaries,
    tau: Stresses,
}

impl ViscousSolve {
    /// The workspace for `grid`.
    pub fn new(grid: &Grid, options: ViscousSolveOptions) -> Self {
        let specs = face_specs(grid);
        let mut offsets = [0; 4];
        for a in 0..3 {
            offsets[a + 1] = offsets[a] + specs[a].len();
        }
        ViscousSolve {
            options,
            gmres: Gmres::default(),
            specs,
            offsets,
            x: vec![0.0; offsets[3]],
            b: vec![0.0; offsets[3]],
            work: MacVector::zeros(grid),
            rest: FluidBoundaries::no_slip(grid),
            tau: Stresses::new(grid),
        }
    }

    /// Solves `(I − α A) u = rhs + α A(walls)` for the unknown faces of `u`, from `u` as the
    /// initial guess: `rhs` holds the right-hand side without the walls' viscous
    /// contribution, which is added from `bc`. `helmholtz` are the fluid step's three
    /// constant-coefficient solvers (for the layouts of [`face_specs`]), used as the
    /// preconditioner `(I − α m̄ L)⁻¹`. On return the unknowns of `u` hold the solution (its
    /// ghosts and wall faces are not filled).
    ///
    /// Errors: a preconditioner failure, or no convergence within the iteration limit.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        grid: &Grid,
        bc: &FluidBoundaries,
        m: &ViscosityField,
        alpha: Real,
        helmholtz: &mut [Box<dyn EllipticSolver>; 3],
        rhs: &MacVector,
        u: &mut MacVector,
    ) -> Result<GmresStats, SolveError> {
        let ViscousSolve {
            options,
            gmres,
            specs,
            offsets,
            x,
            b,
            work,
            rest,
            tau,
        } = self;
        let off = *offsets;
        // b = rhs + α A(walls): the operator on a field that is zero but for its walls.
        work.clear();
        fill_ghosts_velocity(grid, bc, work);
        apply_flat(tau, grid, m, work, specs, &off, b);
        gather(specs, &off, rhs, x);
        b.par_iter_mut()
            .zip(x.par_iter())
            .for_each(|(b, r)| *b = r + alpha * *b);
        gather(specs, &off, u, x);
        let mbar = m.preconditioner_ratio();
        let mut pc_error = None;
        let gopts = GmresOptions {
            rtol: options.rtol,
            atol: 0.0,
            restart: options.restart,
            max_iterations: options.max_iterations,
            verify: true,
        };
        let specs_ref = &*specs;
        let stats = {
            let mut op = |v: &[Real], out: &mut [Real]| -> Result<(), SolveError> {
                scatter(specs_ref, &off, v, work);
                fill_ghosts_velocity(grid, rest, work);
                apply_flat(tau, grid, m, work, specs_ref, &off, out);
                out.par_iter_mut()
                    .zip(v.par_iter())
                    .for_each(|(o, v)| *o = v - alpha * *o);
                Ok(())
            };
            let mut pc = |v: &[Real], out: &mut [Real]| {
                for (a, s) in helmholtz.iter_mut().enumerate() {
                    let (vi, oi) = (&v[off[a]..off[a + 1]], &mut out[off[a]..off[a + 1]]);
                    let r = if s.prefers_in_place() {
                        oi.copy_from_slice(vi);
                        s.solve_in_place(1.0, -alpha * mbar, oi)
                    } else {
                        oi.iter_mut().for_each(|o| *o = 0.0);
                        s.solve(1.0, -alpha * mbar, vi, oi)
                    };
                    if let Err(e) = r {
                        pc_error.get_or_insert(e);
                        oi.copy_from_slice(vi);
                    }
                }
            };
            gmres.solve(&gopts, &mut op, &mut pc, b, None, x)?
        };
        if let Some(e) = pc_error {
            return Err(e);
        }
        if !stats.converged {
            return Err(SolveError::NotConverged {
                solver: "variable-viscosity GMRES",
                iterations: stats.iterations,
                residual: stats.residual / stats.rhs_norm.max(Real::MIN_POSITIVE),
                tolerance: options.rtol,
            });
        }
        scatter(specs, &off, x, u);
        Ok(stats)
    }
}

/// `out = A u` on the unknowns of all three components (the flat layout of `off`).
fn apply_flat(
    tau: &mut Stresses,
    grid: &Grid,
    m: &ViscosityField,
    u: &MacVector,
    specs: &[OperatorSpec; 3],
    off: &[usize; 4],
    out: &mut [Real],
) {
    tau.compute(grid, m, [View::of(&u.x), View::of(&u.y), View::of(&u.z)]);
    for a in 0..3 {
        tau.divergence(grid, a, &specs[a], &mut out[off[a]..off[a + 1]]);
    }
}

fn gather(specs: &[OperatorSpec; 3], off: &[usize; 4], f: &MacVector, out: &mut [Real]) {
    f.x.gather_box(specs[0].start(), specs[0].dims(), &mut out[off[0]..off[1]]);
    f.y.gather_box(specs[1].start(), specs[1].dims(), &mut out[off[1]..off[2]]);
    f.z.gather_box(specs[2].start(), specs[2].dims(), &mut out[off[2]..off[3]]);
}

fn scatter(specs: &[OperatorSpec; 3], off: &[usize; 4], v: &[Real], f: &mut MacVector) {
    f.x.scatter_box(specs[0].start(), specs[0].dims(), &v[off[0]..off[1]]);
    f.y.scatter_box(specs[1].start(), specs[1].dims(), &v[off[1]..off[2]]);
    f.z.scatter_box(specs[2].start(), specs[2].dims(), &v[off[2]..off[3]]);
}
