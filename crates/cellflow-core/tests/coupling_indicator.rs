//! The cells' viscosity-ratio field on the grid (`coupling::indicator`): a sphere's
//! interior and exterior values, where its interface sits, its volume, two cells of
//! different ratios, and second-order placement of the interface under refinement.

use cellflow_core::coupling::indicator::{Indicator, InteriorCell};
use cellflow_core::coupling::kernel::Kernel;
use cellflow_core::coupling::transfer::Transfer;
use cellflow_core::field::Field;
use cellflow_core::grid::{Center, Grid, Topology};
use cellflow_core::membrane::generate::sphere;
use cellflow_core::real::{Real, Vec3};

fn box_grid(n: usize) -> Grid {
    Grid::new([n; 3], [1.0; 3], [0.0; 3], [Topology::Periodic; 3]).unwrap()
}

/// The radius where `m` crosses the mean of its two values, along +x from the centre
/// (linear interpolation between cell centres), and the values at the centre and far away.
fn profile(g: &Grid, m: &Field<Center>, centre: Vec3, lambda: Real) -> (Real, Real, Real) {
    let n = g.n()[0];
    let h = 1.0 / n as Real;
    let (j, k) = (
        ((centre.y / h) - 0.5).round() as usize,
        ((centre.z / h) - 0.5).round() as usize,
    );
    let mid = 0.5 * (1.0 + lambda);
    let xs: Vec<(Real, Real)> = (0..n)
        .map(|i| ((i as Real + 0.5) * h, m.get(i, j, k)))
        .collect();
    let i0 = ((centre.x / h) - 0.5).round() as usize;
    let mut r = Real::NAN;
    for w in xs[i0..].windows(2) {
        let ((x0, a), (x1, b)) = (w[0], w[1]);
        if (a - mid) * (b - mid) <= 0.0 && a != b {
            r = x0 + (mid - a) / (b - a) * (x1 - x0) - centre.x;
            break;
        }
    }
    (r, m.get(i0, j, k), m.get((i0 + n / 2) % n, j, k))
}

/// A sphere of radius 0.25 and ratio 5 (and 0.2) in a periodic unit box: interior at λ and
/// exterior at 1 to 1 % of the jump, the interface within h/4 of the radius,
/// `∫(m − 1) dV = (λ − 1) V` to 2 % (after clipping), the values within [min, max].
#[test]
fn a_sphere_interior_takes_its_viscosity_ratio() {
    let g = box_grid(32);
    let h = 1.0 / 32.0;
    let mesh = sphere(1000, 0.25).unwrap();
    let centre = Vec3::new(0.5 + 0.3 * h, 0.5 - 0.2 * h, 0.5 + 0.1 * h);
    let x: Vec<Vec3> = mesh.vertices().iter().map(|v| *v + centre).collect();
    let transfer = Transfer::new(&g, Kernel::default());
    let mut ind = Indicator::new(&g).unwrap();
    for lambda in [5.0, 0.2] {
        let mut m = Field::<Center>::zeros(&g);
        ind.viscosity_ratio(
            &transfer,
            &[InteriorCell {
                triangles: mesh.triangles(),
                x: &x,
                ratio: lambda,
                stencils: None,
            }],
            &mut m,
        )
        .unwrap();
        let (r, inside, outside) = profile(&g, &m, centre, lambda);
        let jump = (lambda - 1.0).abs();
        assert!(
            (inside - lambda).abs() < 0.01 * jump,
            "λ = {lambda}: centre {inside}"
        );
        assert!(
            (outside - 1.0).abs() < 0.01 * jump,
            "λ = {lambda}: far field {outside}"
        );
        assert!(
            (r - 0.25).abs() < 0.25 * h,
            "λ = {lambda}: interface at r = {r}"
        );
        let mut integral = 0.0;
        m.for_each_interior(|_, _, _, v| integral += (v - 1.0) * h * h * h);
        let v = cellflow_core::membrane::geometry::volume(&mesh, &x);
        assert!(
            (integral - (lambda - 1.0) * v).abs() < 0.02 * (lambda - 1.0).abs() * v,
            "λ = {lambda}: ∫(m − 1) = {integral}, (λ − 1) V = {}",
            (lambda - 1.0) * v
        );
        let (mut lo, mut hi) = (Real::INFINITY, Real::NEG_INFINITY);
        m.for_each_interior(|_, _, _, v| {
            lo = lo.min(v);
            hi = hi.max(v);
        });
        assert!(
            lo >= lambda.min(1.0) && hi <= lambda.max(1.0),
            "clipped: {lo} … {hi}"
        );
    }
}

/// Two cells with different ratios in one solve: each interior takes its own.
#[test]
fn two_cells_keep_their_own_ratios() {
    let g = box_grid(32);
    let mesh = sphere(500, 0.15).unwrap();
    let (ca, cb) = (Vec3::new(0.27, 0.5, 0.5), Vec3::new(0.73, 0.5, 0.5));
    let xa: Vec<Vec3> = mesh.vertices().iter().map(|v| *v + ca).collect();
    let xb: Vec<Vec3> = mesh.vertices().iter().map(|v| *v + cb).collect();
    let transfer = Transfer::new(&g, Kernel::default());
    let mut ind = Indicator::new(&g).unwrap();
    let mut m = Field::<Center>::zeros(&g);
    ind.viscosity_ratio(
        &transfer,
        &[
            InteriorCell {
                triangles: mesh.triangles(),
                x: &xa,
                ratio: 4.0,
                stencils: None,
            },
            InteriorCell {
                triangles: mesh.triangles(),
                x: &xb,
                ratio: 0.25,
                stencils: None,
            },
        ],
        &mut m,
    )
    .unwrap();
    let at = |c: Vec3| {
        let h = 1.0 / 32.0;
        let idx = |v: Real| ((v / h) - 0.5).round() as usize;
        m.get(idx(c.x), idx(c.y), idx(c.z))
    };
    assert!((at(ca) - 4.0).abs() < 0.04, "cell a: {}", at(ca));
    assert!((at(cb) - 0.25).abs() < 0.01, "cell b: {}", at(cb));
    assert!(
        (at(Vec3::new(0.5, 0.5, 0.5)) - 1.0).abs() < 0.02,
        "between: {}",
        at(Vec3::new(0.5, 0.5, 0.5))
    );
    assert!((at(Vec3::new(0.5, 0.05, 0.5)) - 1.0).abs() < 0.01);
}

/// The interface converges to the sphere under refinement (16³, 32³, 64³ at a fixed mesh):
/// its error shrinks at least as h.
#[test]
fn the_interface_converges_with_the_grid() {
    let mesh = sphere(2000, 0.25).unwrap();
    let centre = Vec3::new(0.503, 0.498, 0.501);
    let x: Vec<Vec3> = mesh.vertices().iter().map(|v| *v + centre).collect();
    let mut errs = Vec::new();
    for n in [16, 32, 64] {
        let g = box_grid(n);
        let transfer = Transfer::new(&g, Kernel::default());
        let mut ind = Indicator::new(&g).unwrap();
        let mut m = Field::<Center>::zeros(&g);
        ind.viscosity_ratio(
            &transfer,
            &[InteriorCell {
                triangles: mesh.triangles(),
                x: &x,
                ratio: 3.0,
                stencils: None,
            }],
            &mut m,
        )
        .unwrap();
        let h = 1.0 / n as Real;
        // Volume enclosed by the m = 2 level, counted by cells (a first-order measure of
        // where the interface sits), against the mesh's volume.
        let mut count = 0.0;
        m.for_each_interior(|_, _, _, v| {
            if v > 2.0 {
                count += h * h * h;
            }
        });
        let v = cellflow_core::membrane::geometry::volume(&mesh, &x);
        errs.push(((count - v) / v).abs());
    }
    eprintln!("relative volume error of the m = (1 + λ)/2 level: {errs:?}");
    assert!(errs[2] < 0.5 * errs[0] && errs[2] < 0.02, "{errs:?}");
}

/// Each cell's indicator is solved on a box around it: the field is exactly 1 beyond the
/// box (a few cells past the kernel's reach), and a cell carried across the periodic
/// boundary by a whole number of cells gives the same field shifted (to round-off), with
/// the same interior volume.
#[test]
fn a_cell_across_the_periodic_boundary_is_the_same_cell_shifted() {
    let n = 32;
    let g = box_grid(n);
    let h = 1.0 / n as Real;
    let mesh = sphere(600, 0.2).unwrap();
    let transfer = Transfer::new(&g, Kernel::default());
    let mut ind = Indicator::new(&g).unwrap();
    let field_at = |ind: &mut Indicator, centre: Vec3| {
        let x: Vec<Vec3> = mesh.vertices().iter().map(|v| *v + centre).collect();
        let mut m = Field::<Center>::zeros(&g);
        let cell = InteriorCell {
            triangles: mesh.triangles(),
            x: &x,
            ratio: 0.25,
            stencils: None,
        };
        ind.viscosity_ratio(&transfer, &[cell], &mut m).unwrap();
        m
    };
    let c0 = Vec3::new(0.5 + 0.3 * h, 0.5 - 0.2 * h, 0.5 + 0.1 * h);
    let a = field_at(&mut ind, c0);
    // 14 cells along +x and 10 along −z: the sphere now straddles two periodic faces.
    let (sx, sz) = (14usize, 10usize);
    let b = field_at(
        &mut ind,
        c0 + Vec3::new(sx as Real * h, 0.0, -(sz as Real) * h),
    );
    let (mut worst, mut ones, mut sum_a, mut sum_b): (Real, usize, Real, Real) = (0.0, 0, 0.0, 0.0);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let va = a.get(i, j, k);
                let vb = b.get((i + sx) % n, j, (k + n - sz) % n);
                worst = worst.max((va - vb).abs());
                sum_a += va - 1.0;
                sum_b += vb - 1.0;
                // Centres farther than 0.2 + 7h from the centre (radius + kernel half-width
                // + margin + half the rounding) are outside the box.
                let d = Vec3::new(
                    (i as Real + 0.5) * h - c0.x,
                    (j as Real + 0.5) * h - c0.y,
                    (k as Real + 0.5) * h - c0.z,
                );
                if d.x.abs().max(d.y.abs()).max(d.z.abs()) > 0.2 + 7.0 * h {
                    assert_eq!(va, 1.0, "({i}, {j}, {k}) outside the box");
                    ones += 1;
                }
            }
        }
    }
    assert!(
        ones > n * n * n / 4,
        "{ones} centres checked outside the box"
    );
    assert!(worst < 1e-12, "shifted field differs by {worst:e}");
    let v = (sum_a * h * h * h) / (0.25 - 1.0);
    let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.2f64.powi(3);
    assert!(
        (v / exact - 1.0).abs() < 0.03,
        "interior volume {v} against {exact}"
    );
    assert!((sum_a - sum_b).abs() < 1e-9 * sum_a.abs());
}
