//! Second-order MAC stencils: divergence, gradient, Laplacian, advection.
//!
//! With `u_a` on the faces normal to axis `a` and scalars at cell centres (see
//! [`crate::grid`]):
//!
//! * divergence at centre `(i,j,k)`: `D u = Σ_a (u_a[p + e_a] − u_a[p]) / h_a`;
//! * gradient at face `p` of axis `a`: `(G φ)_a = (φ[p] − φ[p − e_a]) / h_a`, on the faces
//!   that are unknowns (wall faces are never touched, so `D G` is exactly the Neumann
//!   Laplacian of the pressure Poisson problem);
//! * Laplacian: `Σ_a (f[p + e_a] − 2 f[p] + f[p − e_a]) / h_a²` using the ghosts, which
//!   equals the [`crate::ops::axis`] operator plus the wall-value lift (applied inside the
//!   fused predictor pass of [`crate::fluid::stepper`]);
//! * advection in divergence (flux) form, Harlow & Welch (1965) / Morinishi et al. (1998):
//!   for component `c` at face `p`,
//!   `N_c = Σ_a [F_{ca}(p + e_a) − F_{ca}(p)] / h_a` with, for `a = c`, the centre flux
//!   `F_cc(p + e_c) = ((u_c[p] + u_c[p + e_c]) / 2)²`, and for `a ≠ c` the edge flux
//!   `F_ca(p) = ((u_c[p − e_a] + u_c[p]) / 2) · ((u_a[p − e_c] + u_a[p]) / 2)`.
//!   At a wall the normal velocity is 0, so the wall flux vanishes and `N` conserves
//!   momentum exactly; for a divergence-free `u` on a periodic box it also conserves
//!   kinetic energy up to O(h²).
//!
//! Every function writes only the *unknown* points of its output (for a face component
//! normal to a bounded axis, faces `1..n−1`; see [`OperatorSpec::start`]) and requires the
//! ghosts of its inputs to be filled ([`crate::fluid::bc`]). Parallel over grid rows.

use rayon::prelude::*;

use crate::field::{Field, MacVector};
use crate::grid::{Center, Grid, Location};
use crate::ops::axis::OperatorSpec;
use crate::real::Real;

/// Start and count of the unknown points of location `L` on `grid`.
pub fn unknown_box<L: Location>(grid: &Grid) -> ([usize; 3], [usize; 3]) {
    let spec = OperatorSpec::for_location::<L>(grid);
    (spec.start(), spec.dims())
}

/// Runs `f(j, k, i0, row)` for every row of unknowns of `out`, in parallel; `row[q]` is the
/// point `(i0 + q, j, k)`.
pub fn par_rows<L: Location>(
    grid: &Grid,
    out: &mut Field<L>,
    f: impl Fn(usize, usize, usize, &mut [Real]) + Sync + Send,
) {
    let (start, count) = unknown_box::<L>(grid);
    let shape = out.shape();
    let sx = out.stride()[1];
    let rows_per_plane = shape[1] + 2;
    out.data_mut()
        .par_chunks_mut(sx)
        .enumerate()
        .for_each(|(r, row)| {
            let jj = r % rows_per_plane;
            let kk = r / rows_per_plane;
            if jj < 1 + start[1]
                || jj >= 1 + start[1] + count[1]
                || kk < 1 + start[2]
                || kk >= 1 + start[2] + count[2]
            {
                return;
            }
            f(
                jj - 1,
                kk - 1,
                start[0],
                &mut row[1 + start[0]..1 + start[0] + count[0]],
            );
        });
}

/// `out = D u` at every cell centre (overwrites). Needs the ghosts of `u`.
pub fn divergence(grid: &Grid, u: &MacVector, out: &mut Field<Center>) {
    let h = grid.h();
    let (ix, iy, iz) = (1.0 / h[0], 1.0 / h[1], 1.0 / h[2]);
    par_rows(grid, out, |j, k, i0, row| {
        let bx = u.x.idx(i0, j, k);
        let by = u.y.idx(i0, j, k);
        let bz = u.z.idx(i0, j, k);
        let (sy, sz) = (u.y.stride()[1], u.z.stride()[2]);
        let (ux, uy, uz) = (u.x.data(), u.y.data(), u.z.data());
        for (q, v) in row.iter_mut().enumerate() {
            *v = (ux[bx + q + 1] - ux[bx + q]) * ix
                + (uy[by + q + sy] - uy[by + q]) * iy
                + (uz[bz + q + sz] - uz[bz + q]) * iz;
        }
    });
}

/// `out += scale · G φ` on the unknown faces of each component. Needs the ghosts of `φ`.
pub fn add_gradient(grid: &Grid, phi: &Field<Center>, scale: Real, out: &mut MacVector) {
    let h = grid.h();
    let st = phi.stride();
    let p = phi.data();
    for a in 0..3 {
        let c = scale / h[a];
        let off = st[a];
        let kernel = |j: usize, k: usize, i0: usize, row: &mut [Real]| {
            let b = phi.idx(i0, j, k);
            for (q, v) in row.iter_mut().enumerate() {
                *v += c * (p[b + q] - p[b + q - off]);
            }
        };
        match a {
            0 => par_rows(grid, &mut out.x, kernel),
            1 => par_rows(grid, &mut out.y, kernel),
            _ => par_rows(grid, &mut out.z, kernel),
        }
    }
}

/// `out = N(u)`, the advection term `∇·(u u)` in flux form (overwrites). Needs the ghosts
/// of `u`.
pub fn advection(grid: &Grid, u: &MacVector, out: &mut MacVector) {
    advect_component(grid, u, 0, &mut out.x);
    advect_component(grid, u, 1, &mut out.y);
    advect_component(grid, u, 2, &mut out.z);
}

fn comp(u: &MacVector, c: usize) -> (&[Real], [usize; 3]) {
    match c {
        0 => (u.x.data(), u.x.stride()),
        1 => (u.y.data(), u.y.stride()),
        _ => (u.z.data(), u.z.stride()),
    }
}

fn advect_component<L: Location>(grid: &Grid, u: &MacVector, c: usize, out: &mut Field<L>) {
    let h = grid.h();
    let inv = [1.0 / h[0], 1.0 / h[1], 1.0 / h[2]];
    let (uc, sc) = comp(u, c);
    let [a1, a2] = match c {
        0 => [1, 2],
        1 => [0, 2],
        _ => [0, 1],
    };
    let (ua1, s1) = comp(u, a1);
    let (ua2, s2) = comp(u, a2);
    par_rows(grid, out, move |j, k, i0, row| {
        let n = row.len();
        // Linear index of (i0, j, k) in a field of strides `s` (one ghost layer).
        let lin = |s: [usize; 3]| (i0 + 1) + (j + 1) * s[1] + (k + 1) * s[2];
        let pc = lin(sc);
        let ec = sc[c];
        // Slices of u_c shifted by −e_c, 0, +e_c: the centre flux along c.
        let uc0 = &uc[pc..pc + n];
        let ucm = &uc[pc - ec..pc - ec + n];
        let ucp = &uc[pc + ec..pc + ec + n];
        for q in 0..n {
            let fp = 0.5 * (uc0[q] + ucp[q]);
            let fm = 0.5 * (ucm[q] + uc0[q]);
            row[q] = (fp * fp - fm * fm) * inv[c];
        }
        // Edge fluxes along the two other axes a:
        // F(p) = ū_c^a(p) ū_a^c(p) at the lower edge, F(p + e_a) at the upper one.
        for (ua, sa, a) in [(ua1, s1, a1), (ua2, s2, a2)] {
            let pa = lin(sa);
            let (eca, eaa, ecc) = (sc[a], sa[a], sa[c]);
            let uc_m = &uc[pc - eca..pc - eca + n];
            let uc_p = &uc[pc + eca..pc + eca + n];
            let ua_lo0 = &ua[pa..pa + n];
            let ua_lom = &ua[pa - ecc..pa - ecc + n];
            let ua_hi0 = &ua[pa + eaa..pa + eaa + n];
            let ua_him = &ua[pa + eaa - ecc..pa + eaa - ecc + n];
            let w = 0.25 * inv[a];
            for q in 0..n {
                let lower = (uc_m[q] + uc0[q]) * (ua_lom[q] + ua_lo0[q]);
                let upper = (uc0[q] + uc_p[q]) * (ua_him[q] + ua_hi0[q]);
                row[q] += (upper - lower) * w;
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fluid::bc::{fill_ghosts_center, fill_ghosts_velocity, FluidBoundaries};
    use crate::grid::Topology;

    #[test]
    fn divergence_of_gradient_is_the_neumann_laplacian() {
        use Topology::*;
        let g = Grid::new(
            [6, 5, 4],
            [1.0, 1.2, 0.9],
            [0.0; 3],
            [Periodic, Bounded, Bounded],
        )
        .unwrap();
        let mut phi = Field::<Center>::zeros(&g);
        phi.fill_with(&g, |p| {
            (3.0 * p.x).sin() + p.y * p.y * p.z + (p.z * 2.0).cos()
        });
        fill_ghosts_center(&g, &mut phi);
        let mut gphi = MacVector::zeros(&g);
        add_gradient(&g, &phi, 1.0, &mut gphi);
        let bc = FluidBoundaries::no_slip(&g);
        fill_ghosts_velocity(&g, &bc, &mut gphi);
        let mut dg = Field::<Center>::zeros(&g);
        divergence(&g, &gphi, &mut dg);
        let spec = OperatorSpec::for_location::<Center>(&g);
        let mut x = vec![0.0; spec.len()];
        phi.gather_box([0; 3], spec.dims(), &mut x);
        let mut lx = vec![0.0; spec.len()];
        spec.apply(0.0, 1.0, &x, &mut lx);
        let mut y = vec![0.0; spec.len()];
        dg.gather_box([0; 3], spec.dims(), &mut y);
        let err = lx
            .iter()
            .zip(&y)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-11, "D G != L_neumann: {err:e}");
    }

    /// The flux-form advection of a smooth periodic (non-solenoidal) field converges to
    /// the analytic `∇·(u u)` at second order.
    #[test]
    fn advection_converges_at_second_order() {
        use std::f64::consts::PI;
        let mut errs = vec![];
        let ns = [16usize, 32, 64];
        for &n in &ns {
            let l = 2.0 * PI;
            let g = Grid::new([n, n, n], [l; 3], [0.0; 3], [Topology::Periodic; 3]).unwrap();
            let mut u = MacVector::zeros(&g);
            // u = (sin y, cos z + 0.5 sin x, sin x cos y)
            u.x.fill_with(&g, |p| p.y.sin());
            u.y.fill_with(&g, |p| p.z.cos() + 0.5 * p.x.sin());
            u.z.fill_with(&g, |p| p.x.sin() * p.y.cos());
            let bc = FluidBoundaries::no_slip(&g);
            fill_ghosts_velocity(&g, &bc, &mut u);
            let mut n_u = MacVector::zeros(&g);
            advection(&g, &u, &mut n_u);
            // x-component: ∂(uu)/∂x + ∂(uv)/∂y + ∂(uw)/∂z with u = sin y, v = cos z + ½ sin x,
            // w = sin x cos y: = 0 + cos y (cos z + ½ sin x) + sin y · 0 (∂w/∂z = 0, u indep. of z).
            let mut e: f64 = 0.0;
            n_u.x.for_each_interior(|i, j, k, v| {
                let p = g.position::<crate::grid::FaceX>(i, j, k);
                let exact = p.y.cos() * (p.z.cos() + 0.5 * p.x.sin());
                e = e.max((v - exact).abs());
            });
            errs.push(e);
        }
        let o1 = (errs[0] / errs[1]).log2();
        let o2 = (errs[1] / errs[2]).log2();
        assert!(
            o1 > 1.9 && o2 > 1.9,
            "advection orders {o1:.3}, {o2:.3}; errors {errs:?}"
        );
    }
}
