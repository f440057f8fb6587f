//! The optimised level-set bending path against a straightforward reference kept here.
//!
//! `LevelSetBending::evaluate` and `SurfaceCurvature::compute` evaluate the signed distance
//! only at the nodes the stencils reach (nearest triangles from per-node candidate lists),
//! cache `d`, its first derivatives, `(n, H, K)` and the first derivatives of `H` per node,
//! and run the one-dimensional ENO reconstruction on stored samples. The reference below is
//! the algorithm before those changes, written for clarity: the whole narrow band built with
//! the bounding-volume hierarchy ([`NarrowBand::build_smooth_at`] / [`NarrowBand::build_at`]),
//! the ENO interpolant with lazily fetched samples and divided differences from the binomial
//! recurrence, mixed derivatives as ENO derivatives of freshly recomputed ENO derivatives,
//! and the `H` field on every node of the three coordinate planes around each interpolation
//! node, in hash maps. Both must give the same nodal forces to round-off (in fact they are
//! equal bit for bit: the same floating-point operations in the same order).

use std::collections::{HashMap, HashSet};

use cellflow_core::levelset::eno::NodeValues;
use cellflow_core::levelset::patch::PatchDegree;
use cellflow_core::levelset::{
    force_density, geometry_from_derivatives, surface_laplacian, BandLookup, CurvatureParams,
    Curvatures, Interpolation, LevelSetBending, LevelSetBendingParams, LevelSetSurface, NarrowBand,
    NarrowBandParams, Stencil, SurfaceCurvature,
};
use cellflow_core::membrane::generate::{ellipsoid, evans_fung_rbc, sphere};
use cellflow_core::membrane::geometry::vertex_areas_barycentric;
use cellflow_core::membrane::{EvansFung, TriMesh};
use cellflow_core::{Real, Vec3};

/// The reference algorithm.
mod reference {
    use super::*;

    /// ENO derivatives along one axis (unit spacing, then scaled): Newton interpolant grown
    /// from `{0}` towards the smaller divided difference; first derivative of the degree-`p`
    /// and second of the degree-`p + 1` interpolant.
    pub fn eno_axis(
        g: impl Fn(isize) -> Option<Real>,
        h: Real,
        order: usize,
        second: bool,
    ) -> Option<[Real; 2]> {
        if !(1..=8).contains(&order) {
            return None;
        }
        let levels = order + usize::from(second);
        let reach = levels as isize;
        let mut cache: [Option<Option<Real>>; 19] = [None; 19];
        let mut sample = |m: isize| -> Option<Real> {
            let slot = &mut cache[(m + reach) as usize];
            *slot.get_or_insert_with(|| g(m).filter(|v| v.is_finite()))
        };
        sample(0)?;
        let divided = |sample: &mut dyn FnMut(isize) -> Option<Real>, a: isize, k: usize| {
            let mut acc = 0.0;
            let mut binom = 1.0;
            for j in 0..=k {
                let v = sample(a + j as isize)?;
                let sign = if (k - j) % 2 == 0 { 1.0 } else { -1.0 };
                acc += sign * binom * v;
                binom = binom * (k - j) as Real / (j + 1) as Real;
            }
            let kf: Real = (1..=k).map(|i| i as Real).product();
            Some(acc / kf)
        };
        let (mut l, mut r) = (0isize, 0isize);
        let mut w = [0.0, 1.0, 0.0];
        let (mut d1, mut d2) = (0.0, 0.0);
        let mut degree = 0;
        for k in 1..=levels {
            let left = divided(&mut sample, l - 1, k);
            let right = divided(&mut sample, l, k);
            let (ck, xnew) = match (left, right) {
                (Some(a), Some(b)) => {
                    if a.abs() < b.abs() || (a.abs() == b.abs() && -l < r) {
                        (a, l - 1)
                    } else {
                        (b, r + 1)
                    }
                }
                (Some(a), None) => (a, l - 1),
                (None, Some(b)) => (b, r + 1),
                (None, None) => break,
            };
            if k <= order {
                d1 += ck * w[1];
            }
            d2 += ck * 2.0 * w[2];
            degree = k;
            if xnew < l {
                l = xnew;
            } else {
                r = xnew;
            }
            let x = xnew as Real;
            w = [-x * w[0], w[0] - x * w[1], w[1] - x * w[2]];
        }
        if degree < 1 || (second && degree < 2) {
            return None;
        }
        Some([d1 / h, if second { d2 / (h * h) } else { Real::NAN }])
    }

    fn along<F: NodeValues + ?Sized>(
        f: &F,
        node: [isize; 3],
        axis: usize,
        m: isize,
    ) -> Option<Real> {
        let mut p = node;
        p[axis] += m;
        f.value(p[0], p[1], p[2])
    }

    fn eno_first<F: NodeValues + ?Sized>(
        f: &F,
        node: [isize; 3],
        axis: usize,
        h: Real,
        order: usize,
    ) -> Option<Real> {
        eno_axis(|m| along(f, node, axis, m), h, order, false).map(|d| d[0])
    }

    /// Gradient and Hessian; `f_ab = ½(D_a[D_b f] + D_b[D_a f])` with the inner derivatives
    /// recomputed for every outer sample.
    pub fn eno_gradient_hessian<F: NodeValues + ?Sized>(
        f: &F,
        node: [isize; 3],
        h: Real,
        order: usize,
    ) -> Option<(Vec3, [[Real; 3]; 3])> {
        let mut g = [0.0; 3];
        let mut hess = [[0.0; 3]; 3];
        for a in 0..3 {
            let [d1, d2] = eno_axis(|m| along(f, node, a, m), h, order, true)?;
            g[a] = d1;
            hess[a][a] = d2;
        }
        for (a, b) in [(0, 1), (0, 2), (1, 2)] {
            let nested = |outer: usize, inner: usize| {
                eno_axis(
                    |m| {
                        let mut p = node;
                        p[outer] += m;
                        eno_first(f, p, inner, h, order)
                    },
                    h,
                    order,
                    false,
                )
                .map(|d| d[0])
            };
            let m = 0.5 * (nested(a, b)? + nested(b, a)?);
            hess[a][b] = m;
            hess[b][a] = m;
        }
        Some((Vec3::from_array(g), hess))
    }

    fn cell_of(origin: Vec3, h: Real, p: Vec3) -> Option<[isize; 3]> {
        let s = (p - origin) / h;
        s.is_finite().then(|| {
            [
                s.x.floor() as isize,
                s.y.floor() as isize,
                s.z.floor() as isize,
            ]
        })
    }

    /// `n, H, K, Δ_Σ H` at the interpolation nodes of `points`.
    pub fn nodes<F: NodeValues + ?Sized>(
        d: &F,
        origin: Vec3,
        h: Real,
        points: &[Vec3],
        params: &CurvatureParams,
    ) -> HashMap<[isize; 3], Curvatures> {
        let (lo, hi) = match params.interpolation {
            Interpolation::Trilinear => (0isize, 1isize),
            Interpolation::Tricubic => (-1, 2),
        };
        let mut targets = HashSet::new();
        for c in points.iter().filter_map(|&p| cell_of(origin, h, p)) {
            for k in lo..=hi {
                for j in lo..=hi {
                    for i in lo..=hi {
                        targets.insert([c[0] + i, c[1] + j, c[2] + k]);
                    }
                }
            }
        }
        let reach = params.laplacian_order as isize + 1;
        let mut hnodes = HashSet::new();
        for t in &targets {
            for a in -reach..=reach {
                for b in -reach..=reach {
                    hnodes.insert([t[0] + a, t[1] + b, t[2]]);
                    hnodes.insert([t[0] + a, t[1], t[2] + b]);
                    hnodes.insert([t[0], t[1] + a, t[2] + b]);
                }
            }
        }
        let mut geometry: HashMap<[isize; 3], (Vec3, Real, Real)> = HashMap::new();
        for &p in &hnodes {
            let Some((g, m)) = eno_gradient_hessian(d, p, h, params.order) else {
                continue;
            };
            let Some((n, hd, kd)) = geometry_from_derivatives(g, &m) else {
                continue;
            };
            let mut out = (n, hd, kd);
            if params.extend_along_normals {
                let Some(dist) = d.value(p[0], p[1], p[2]) else {
                    continue;
                };
                let disc = (hd * hd - kd).max(0.0).sqrt();
                let mut kappa = [hd + disc, hd - disc];
                let mut ok = true;
                for k in &mut kappa {
                    let den = 1.0 - dist * *k;
                    if !(den > 0.05) {
                        ok = false;
                        break;
                    }
                    *k /= den;
                }
                if ok {
                    out = (n, 0.5 * (kappa[0] + kappa[1]), kappa[0] * kappa[1]);
                }
            }
            geometry.insert(p, out);
        }
        let hfield = |i: isize, j: isize, k: isize| geometry.get(&[i, j, k]).map(|g| g.1);
        let mut nodes = HashMap::new();
        for &p in &targets {
            let Some(&(normal, mean, gauss)) = geometry.get(&p) else {
                continue;
            };
            let Some((gh, mh)) = eno_gradient_hessian(&hfield, p, h, params.laplacian_order) else {
                continue;
            };
            nodes.insert(
                p,
                Curvatures {
                    normal,
                    mean,
                    gauss,
                    lap_mean: surface_laplacian(gh, &mh, normal, mean),
                },
            );
        }
        nodes
    }

    /// Trilinear or tricubic interpolation of the nodal values to `p`.
    pub fn interpolate(
        nodes: &HashMap<[isize; 3], Curvatures>,
        origin: Vec3,
        h: Real,
        interpolation: Interpolation,
        p: Vec3,
    ) -> Option<Curvatures> {
        let c = cell_of(origin, h, p)?;
        let t = (p - origin) / h - Vec3::new(c[0] as Real, c[1] as Real, c[2] as Real);
        let (lo, n, weights): (isize, usize, [[Real; 4]; 3]) = match interpolation {
            Interpolation::Trilinear => (0, 2, [t.x, t.y, t.z].map(|s| [1.0 - s, s, 0.0, 0.0])),
            Interpolation::Tricubic => (
                -1,
                4,
                [t.x, t.y, t.z].map(|s| {
                    [
                        -s * (s - 1.0) * (s - 2.0) / 6.0,
                        (s + 1.0) * (s - 1.0) * (s - 2.0) / 2.0,
                        -(s + 1.0) * s * (s - 2.0) / 2.0,
                        (s + 1.0) * s * (s - 1.0) / 6.0,
                    ]
                }),
            ),
        };
        let mut out = Curvatures {
            normal: Vec3::ZERO,
            mean: 0.0,
            gauss: 0.0,
            lap_mean: 0.0,
        };
        for b in 0..n * n * n {
            let (bx, by, bz) = (b % n, (b / n) % n, b / (n * n));
            let w = weights[0][bx] * weights[1][by] * weights[2][bz];
            let q = nodes.get(&[
                c[0] + lo + bx as isize,
                c[1] + lo + by as isize,
                c[2] + lo + bz as isize,
            ])?;
            out.normal += w * q.normal;
            out.mean += w * q.mean;
            out.gauss += w * q.gauss;
            out.lap_mean += w * q.lap_mean;
        }
        out.normal = out.normal.normalize_or_zero();
        Some(out)
    }

    /// Nodal bending forces `2k_c[Δ_Σ H + 2(H − H₀)(H² − K + H H₀)] A_i n_i` from the whole
    /// band built with the hierarchy.
    pub fn forces(
        mesh: &TriMesh,
        x: &[Vec3],
        modulus: Real,
        h0: Real,
        params: &LevelSetBendingParams,
    ) -> Vec<Vec3> {
        let c = params.curvature;
        let bp = NarrowBandParams {
            spacing: params.spacing,
            band: LevelSetBending::required_band(&c),
            extra_margin: 2 + usize::from(c.interpolation == Interpolation::Tricubic),
        };
        let band = match params.surface {
            LevelSetSurface::Smooth => NarrowBand::build_smooth_at(mesh, x, &bp),
            LevelSetSurface::SmoothSextic => {
                NarrowBand::build_smooth_degree_at(mesh, x, &bp, PatchDegree::Sextic)
            }
            LevelSetSurface::Mesh => NarrowBand::build_at(mesh, x, &bp),
        }
        .unwrap();
        let lookup = BandLookup::new(&band);
        let nodes = nodes(&lookup, band.origin(), band.spacing(), x, &c);
        let areas = vertex_areas_barycentric(mesh, x);
        x.iter()
            .zip(&areas)
            .map(|(&p, &a)| {
                let cv = interpolate(&nodes, band.origin(), band.spacing(), c.interpolation, p)
                    .expect("every vertex interpolates");
                force_density(&cv, modulus, h0) * a * cv.normal
            })
            .collect()
    }
}

/// `max |ΔF| / max |F|` over components, and the number of vertices whose force differs at
/// all.
fn compare(fast: &[Vec3], reference: &[Vec3]) -> (Real, usize) {
    let scale = reference
        .iter()
        .map(|f| f.abs().max_element())
        .fold(0.0, Real::max);
    let diff = fast
        .iter()
        .zip(reference)
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0.0, Real::max);
    let differing = fast.iter().zip(reference).filter(|(a, b)| a != b).count();
    (diff / scale, differing)
}

/// A smooth, non-symmetric deformation of the positions (a moving membrane).
fn perturbed(mesh: &TriMesh, amplitude: Real) -> Vec<Vec3> {
    mesh.vertices()
        .iter()
        .map(|&p| {
            p + amplitude
                * Vec3::new(
                    (1.3 * p.y).sin(),
                    (0.7 * p.z + p.x).cos(),
                    0.5 * (0.9 * p.x).sin(),
                )
        })
        .collect()
}

#[test]
fn fast_bending_forces_equal_the_reference() {
    let sph = sphere(300, 1.0).unwrap();
    let ell = ellipsoid(400, 1.0, 1.4, 1.9).unwrap();
    let rbc = evans_fung_rbc(300, EvansFung::default()).unwrap();
    let base = LevelSetBendingParams::default();
    let cases: Vec<(&str, &TriMesh, Vec<Vec3>, Real, LevelSetBendingParams)> = vec![
        (
            "sphere N = 300, h = 0.25, smooth patches",
            &sph,
            sph.vertices().to_vec(),
            0.0,
            LevelSetBendingParams {
                spacing: Some(0.25),
                ..base
            },
        ),
        (
            "sphere N = 300, h = 0.25, flat triangles",
            &sph,
            sph.vertices().to_vec(),
            0.0,
            LevelSetBendingParams {
                spacing: Some(0.25),
                surface: LevelSetSurface::Mesh,
                ..base
            },
        ),
        (
            "perturbed ellipsoid N = 400, mean-edge h, tricubic, extension, H0 = 0.3",
            &ell,
            perturbed(&ell, 0.04),
            0.3,
            LevelSetBendingParams {
                curvature: CurvatureParams {
                    interpolation: Interpolation::Tricubic,
                    extend_along_normals: true,
                    ..CurvatureParams::default()
                },
                ..base
            },
        ),
        (
            "perturbed RBC N = 300, h = 0.4, sextic patches",
            &rbc,
            perturbed(&rbc, 0.05),
            0.0,
            LevelSetBendingParams {
                spacing: Some(0.4),
                surface: LevelSetSurface::SmoothSextic,
                ..base
            },
        ),
        (
            "perturbed RBC N = 300, h = 0.4",
            &rbc,
            perturbed(&rbc, 0.05),
            0.0,
            LevelSetBendingParams {
                spacing: Some(0.4),
                ..base
            },
        ),
    ];
    for (name, mesh, x, h0, params) in cases {
        let params = LevelSetBendingParams {
            spacing: Some(
                params
                    .spacing
                    .unwrap_or_else(|| cellflow_core::levelset::mean_edge_length(mesh)),
            ),
            ..params
        };
        let model = LevelSetBending::new(mesh, 0.24, h0, &params).unwrap();
        let e = model.evaluate(&x).unwrap();
        let fast: Vec<Vec3> = (0..x.len()).map(|i| e.force(i)).collect();
        // Twice: the reused caches must not leak between evaluations.
        let again = model.evaluate(&x).unwrap();
        let fast2: Vec<Vec3> = (0..x.len()).map(|i| again.force(i)).collect();
        let reference = reference::forces(mesh, &x, 0.24, h0, &params);
        let (rel, differing) = compare(&fast, &reference);
        println!(
            "{name}: max|ΔF|/max|F| = {rel:.2e}, {differing} of {} forces differ; {} band \
             nodes evaluated",
            x.len(),
            e.band_nodes
        );
        assert!(rel <= 1e-10, "{name}: {rel:e}");
        assert_eq!(fast, fast2, "{name}: second evaluation differs");
    }
}

#[test]
fn fast_curvatures_equal_the_reference_on_an_implicit_level_set() {
    // The paper's implicit ellipsoid (not a distance), points on and near the surface.
    let phi_at = |origin: Vec3, h: Real| {
        move |i: isize, j: isize, k: isize| {
            let x = origin + h * Vec3::new(i as Real, j as Real, k as Real);
            Some((x.x.powi(2) + (x.y / 2.0).powi(2) + (x.z / 3.0).powi(2)).sqrt() - 1.0)
        }
    };
    let pts: Vec<Vec3> = (0..60)
        .map(|i| {
            let (u, v) = (0.37 * i as Real, 0.23 * i as Real + 0.1);
            let s = 1.0 + 0.02 * ((i % 5) as Real - 2.0);
            s * Vec3::new(u.cos() * v.sin(), 2.0 * u.sin() * v.sin(), 3.0 * v.cos())
        })
        .collect();
    for interpolation in [Interpolation::Trilinear, Interpolation::Tricubic] {
        for (order, laplacian_order) in [(5, 3), (3, 2)] {
            let params = CurvatureParams {
                order,
                laplacian_order,
                interpolation,
                extend_along_normals: false,
                // The reference implements the adaptive rule.
                stencil: Stencil::Adaptive,
            };
            let h = 0.15;
            let origin = Vec3::new(-2.0, -3.0, -4.0) - h * Vec3::new(0.37, 0.23, 0.11);
            let phi = phi_at(origin, h);
            let sc = SurfaceCurvature::compute(&phi, origin, h, &pts, &params).unwrap();
            let nodes = reference::nodes(&phi, origin, h, &pts, &params);
            assert_eq!(sc.node_count(), nodes.len());
            for (ijk, c) in &nodes {
                assert_eq!(sc.node(*ijk), Some(c), "node {ijk:?}");
            }
            for &p in &pts {
                let want = reference::interpolate(&nodes, origin, h, interpolation, p);
                assert_eq!(
                    sc.interpolate(p),
                    want,
                    "{interpolation:?} {order}/{laplacian_order}"
                );
            }
        }
    }
}

#[test]
fn eno_axis_equals_the_reference_with_gaps() {
    // Irregular data with unavailable samples: stencils forced to one side and truncated.
    let data = |m: isize| -> Option<Real> {
        let x = m as Real * 0.31;
        match m {
            -3 | 5 => None,
            7 => Some(Real::NAN),
            _ => Some((1.7 * x).sin() + 0.3 * x * x * x - (m % 3) as Real * 1e-3),
        }
    };
    for order in 1..=8 {
        for second in [false, true] {
            for shift in -6..=6isize {
                let g = |m: isize| data(m + shift);
                let want = reference::eno_axis(g, 0.31, order, second);
                let got = cellflow_core::levelset::eno::eno_axis(g, 0.31, order, second);
                let same = match (want, got) {
                    (Some(a), Some(b)) => {
                        a[0].to_bits() == b[0].to_bits()
                            && (a[1].to_bits() == b[1].to_bits()
                                || (a[1].is_nan() && b[1].is_nan()))
                    }
                    (None, None) => true,
                    _ => false,
                };
                assert!(
                    same,
                    "order {order} second {second} shift {shift}: {want:?} vs {got:?}"
                );
            }
        }
    }
}
