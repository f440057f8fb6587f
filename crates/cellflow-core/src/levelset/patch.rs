//! A smooth surface through the vertices of a triangle mesh, and the signed distance to it.
//!
//! Why: the distance to the piecewise-flat mesh differs from the distance to the smooth
//! membrane by `δ ≈ e²κ/8` (edge length `e`, curvature `κ`), oscillating on the scale `e`.
//! Grid derivatives of spacing `h` amplify it: `H` is off by `O(δ/h²)` and `Δ_Σ H` (fourth
//! derivatives) by `O(δ/h⁴)`, which grows as `h → 0` at a fixed ratio `e/h` (measured on a
//! unit sphere with `e ≈ h`: RMS `Δ_Σ H` 9, 75, 315 at `h` = 0.2, 0.1, 0.05, where the
//! exact value is 0). The level set needs a reconstruction that is accurate to high order.
//!
//! # Construction (per vertex `i`, [`SmoothSurface::new`])
//!
//! A local frame `(t₁, t₂, nᵢ)` at `xᵢ` and a least-squares **quartic height function**
//!
//! ```text
//! w(u, v) = Σ_{1 ≤ a+b ≤ 4} c_ab (u/s)ᵃ (v/s)ᵇ,     X_i(u, v) = xᵢ + u t₁ + v t₂ + w(u, v) nᵢ
//! ```
//!
//! (14 coefficients, `s` the mean neighbour distance, `w(0,0) = 0` so the patch passes
//! through the vertex) fitted to the vertices of the 2-ring (the 3-ring where the 2-ring has
//! fewer than 20 vertices), by Householder QR. `nᵢ` starts as the angle-weighted normal; the
//! fit is repeated once in the frame of the fitted patch normal at `(0,0)`. The fit error is
//! `O(e⁵)` for a smooth membrane.
//!
//! # Distance ([`SmoothSurface::signed_distance_within`])
//!
//! For a point `p`: the closest point `q` of the mesh (BVH, [`SignedDistance`]) with its
//! barycentric coordinates `λ` in the closest triangle `(a, b, c)`; for each corner `k` the
//! closest point of the patch `X_k` by Newton's method on `|p − X_k(u, v)|²` from the
//! projection of `q`, and the signed distance `d_k = ±|p − X_k|` (sign from the patch
//! normal); then
//!
//! ```text
//! d(p) = λ_a d_a + λ_b d_b + λ_c d_c
//! ```
//!
//! The weights are continuous in `p` (across edges and vertices of the mesh the closest
//! point moves continuously), and the `d_k` agree to the fit error, so `d` is continuous
//! with kinks of size `O(e⁴)` in slope. Where Newton fails (a patch too tilted, a point
//! beyond a focal distance) the mesh distance is used for that corner.
//!
//! Cost: O(Nv) fits of 14 unknowns; per query one BVH search and three Newton solves
//! (≤ 8 steps).

use super::distance::{MeshFeature, SignedDistance};
use crate::membrane::TriMesh;
use crate::real::{Real, Vec3};

/// Coefficients of the quartic height function.
const NC: usize = 14;
/// Exponents `(a, b)` of the monomials `uᵃ vᵇ`, `1 ≤ a + b ≤ 4`.
const POWERS: [(u8, u8); NC] = [
    (1, 0),
    (0, 1),
    (2, 0),
    (1, 1),
    (0, 2),
    (3, 0),
    (2, 1),
    (1, 2),
    (0, 3),
    (4, 0),
    (3, 1),
    (2, 2),
    (1, 3),
    (0, 4),
];

/// One vertex's quartic patch.
#[derive(Debug, Clone, Copy)]
struct Patch {
    origin: Vec3,
    t1: Vec3,
    t2: Vec3,
    n: Vec3,
    /// `1/s`.
    inv_scale: Real,
    /// Coefficients in the scaled coordinates.
    c: [Real; NC],
}

impl Patch {
    /// `w`, `w_u`, `w_v`, `w_uu`, `w_uv`, `w_vv` at `(u, v)` (unscaled).
    fn eval(&self, u: Real, v: Real) -> [Real; 6] {
        let (x, y) = (u * self.inv_scale, v * self.inv_scale);
        let mut px = [1.0; 5];
        let mut py = [1.0; 5];
        for k in 1..5 {
            px[k] = px[k - 1] * x;
            py[k] = py[k - 1] * y;
        }
        let mut out = [0.0; 6];
        for (&(a, b), &c) in POWERS.iter().zip(&self.c) {
            let (a, b) = (a as usize, b as usize);
            let af = a as Real;
            let bf = b as Real;
            out[0] += c * px[a] * py[b];
            if a >= 1 {
                out[1] += c * af * px[a - 1] * py[b];
            }
            if b >= 1 {
                out[2] += c * bf * px[a] * py[b - 1];
            }
            if a >= 2 {
                out[3] += c * af * (af - 1.0) * px[a - 2] * py[b];
            }
            if a >= 1 && b >= 1 {
                out[4] += c * af * bf * px[a - 1] * py[b - 1];
            }
            if b >= 2 {
                out[5] += c * bf * (bf - 1.0) * px[a] * py[b - 2];
            }
        }
        let s = self.inv_scale;
        [
            out[0],
            out[1] * s,
            out[2] * s,
            out[3] * s * s,
            out[4] * s * s,
            out[5] * s * s,
        ]
    }

    /// Signed distance from `p` to the patch, Newton from the projection of `start`.
    fn signed_distance(&self, p: Vec3, start: Vec3) -> Option<Real> {
        let r0 = start - self.origin;
        let (mut u, mut v) = (r0.dot(self.t1), r0.dot(self.t2));
        for _ in 0..8 {
            let [w, wu, wv, wuu, wuv, wvv] = self.eval(u, v);
            let x = self.origin + u * self.t1 + v * self.t2 + w * self.n;
            let xu = self.t1 + wu * self.n;
            let xv = self.t2 + wv * self.n;
            let r = x - p;
            // Gradient and Hessian of ½|X − p|².
            let gu = r.dot(xu);
            let gv = r.dot(xv);
            let rn = r.dot(self.n);
            let huu = xu.dot(xu) + rn * wuu;
            let huv = xu.dot(xv) + rn * wuv;
            let hvv = xv.dot(xv) + rn * wvv;
            let det = huu * hvv - huv * huv;
            if !(det > 0.0) {
                return None;
            }
            let du = -(hvv * gu - huv * gv) / det;
            let dv = -(huu * gv - huv * gu) / det;
            u += du;
            v += dv;
            if du * du + dv * dv <= 1e-26 * (1.0 + u * u + v * v) {
                break;
            }
        }
        let [w, wu, wv, ..] = self.eval(u, v);
        let x = self.origin + u * self.t1 + v * self.t2 + w * self.n;
        let normal = self.n - wu * self.t1 - wv * self.t2;
        let d = (p - x).length();
        if !d.is_finite() {
            return None;
        }
        Some(if (p - x).dot(normal) < 0.0 { -d } else { d })
    }
}

/// Least squares `min |A c − b|` by Householder QR; `a` is row-major `m × k`. `None` when
/// `A` is rank deficient (relative pivot below 1e-10).
fn least_squares(a: &mut [Real], b: &mut [Real], m: usize, k: usize) -> Option<Vec<Real>> {
    if m < k {
        return None;
    }
    let mut diag = vec![0.0; k];
    let scale = a.iter().fold(0.0 as Real, |s, v| s.max(v.abs()));
    for j in 0..k {
        let norm = (j..m).map(|i| a[i * k + j].powi(2)).sum::<Real>().sqrt();
        if !(norm > 1e-10 * scale) {
            return None;
        }
        let alpha = if a[j * k + j] > 0.0 { -norm } else { norm };
        a[j * k + j] -= alpha;
        let vnorm2: Real = (j..m).map(|i| a[i * k + j].powi(2)).sum();
        for col in j + 1..k {
            let dot: Real = (j..m).map(|i| a[i * k + j] * a[i * k + col]).sum();
            let f = 2.0 * dot / vnorm2;
            for i in j..m {
                a[i * k + col] -= f * a[i * k + j];
            }
        }
        let dot: Real = (j..m).map(|i| a[i * k + j] * b[i]).sum();
        let f = 2.0 * dot / vnorm2;
        for i in j..m {
            b[i] -= f * a[i * k + j];
        }
        diag[j] = alpha;
    }
    let mut c = vec![0.0; k];
    for j in (0..k).rev() {
        let s: Real = (j + 1..k).map(|col| a[j * k + col] * c[col]).sum();
        c[j] = (b[j] - s) / diag[j];
    }
    Some(c)
}

/// A frame `(t₁, t₂)` perpendicular to the unit vector `n`.
fn frame(n: Vec3) -> (Vec3, Vec3) {
    let a = if n.x.abs() < 0.6 { Vec3::X } else { Vec3::Y };
    let t1 = (a - a.dot(n) * n).normalize();
    (t1, n.cross(t1))
}

/// Fits the patch of a vertex at `o` with normal guess `n` to the points `q`.
fn fit(o: Vec3, n: Vec3, q: &[Vec3]) -> Option<Patch> {
    let (t1, t2) = frame(n);
    let local: Vec<(Real, Real, Real)> = q
        .iter()
        .map(|&p| {
            let r = p - o;
            (r.dot(t1), r.dot(t2), r.dot(n))
        })
        .collect();
    let s = local
        .iter()
        .map(|&(u, v, _)| (u * u + v * v).sqrt())
        .sum::<Real>()
        / local.len() as Real;
    if !(s > 0.0) {
        return None;
    }
    let m = local.len();
    let mut a = vec![0.0; m * NC];
    let mut b = vec![0.0; m];
    for (i, &(u, v, w)) in local.iter().enumerate() {
        let (x, y) = (u / s, v / s);
        for (j, &(pa, pb)) in POWERS.iter().enumerate() {
            a[i * NC + j] = x.powi(pa as i32) * y.powi(pb as i32);
        }
        b[i] = w;
    }
    let c = least_squares(&mut a, &mut b, m, NC)?;
    Some(Patch {
        origin: o,
        t1,
        t2,
        n,
        inv_scale: 1.0 / s,
        c: std::array::from_fn(|j| c[j]),
    })
}

/// The smooth surface of quartic vertex patches blended over the mesh triangles; see the
/// [module documentation](self).
#[derive(Debug, Clone)]
pub struct SmoothSurface {
    sd: SignedDistance,
    triangles: Vec<[u32; 3]>,
    x: Vec<Vec3>,
    patches: Vec<Option<Patch>>,
}

impl SmoothSurface {
    /// Fits the patches of `mesh`'s topology at the positions `x`.
    ///
    /// # Panics
    /// If `x.len()` differs from the vertex count.
    pub fn new(mesh: &TriMesh, x: &[Vec3]) -> SmoothSurface {
        assert_eq!(x.len(), mesh.vertex_count(), "one position per vertex");
        let nv = x.len();
        // Angle-weighted vertex normals.
        let mut normals = vec![Vec3::ZERO; nv];
        for tri in mesh.triangles() {
            let p = tri.map(|v| x[v as usize]);
            let fnormal = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
            for i in 0..3 {
                let angle = (p[(i + 1) % 3] - p[i]).angle_between(p[(i + 2) % 3] - p[i]);
                if angle.is_finite() {
                    normals[tri[i] as usize] += angle * fnormal;
                }
            }
        }
        let mut mark = vec![u32::MAX; nv];
        let patches = (0..nv)
            .map(|i| {
                // Rings around i.
                let mut ring: Vec<u32> = vec![i as u32];
                mark[i] = i as u32;
                let mut start = 0;
                for depth in 0..3 {
                    if depth == 2 && ring.len() >= 21 {
                        break;
                    }
                    let end = ring.len();
                    for r in start..end {
                        let v = ring[r] as usize;
                        for w in mesh.neighbours(v) {
                            if mark[w as usize] != i as u32 {
                                mark[w as usize] = i as u32;
                                ring.push(w);
                            }
                        }
                    }
                    start = end;
                }
                let q: Vec<Vec3> = ring[1..].iter().map(|&v| x[v as usize]).collect();
                let n0 = normals[i].normalize_or_zero();
                if n0 == Vec3::ZERO {
                    return None;
                }
                let p = fit(x[i], n0, &q)?;
                let [_, wu, wv, ..] = p.eval(0.0, 0.0);
                let n1 = (p.n - wu * p.t1 - wv * p.t2).normalize_or_zero();
                fit(x[i], n1, &q).or(Some(p))
            })
            .collect();
        SmoothSurface {
            sd: SignedDistance::with_positions(mesh, x),
            triangles: mesh.triangles().to_vec(),
            x: x.to_vec(),
            patches,
        }
    }

    /// The signed distance from `p` to the smooth surface (negative inside), or `None` when
    /// the mesh is farther than `radius` from `p`.
    pub fn signed_distance_within(&self, p: Vec3, radius: Real) -> Option<Real> {
        let c = self.sd.closest_within(p, radius)?;
        let tri = self.triangles[c.triangle as usize];
        let [a, b, cc] = tri.map(|v| self.x[v as usize]);
        let lambda: [Real; 3] = match c.feature {
            MeshFeature::Vertex(v) => std::array::from_fn(|k| Real::from(tri[k] == v)),
            _ => barycentric(c.point, a, b, cc),
        };
        let mut d = 0.0;
        for k in 0..3 {
            if lambda[k] == 0.0 {
                continue;
            }
            let dk = self.patches[tri[k] as usize]
                .as_ref()
                .and_then(|patch| patch.signed_distance(p, c.point))
                .unwrap_or(c.signed_distance);
            d += lambda[k] * dk;
        }
        Some(d)
    }
}

/// Barycentric coordinates of `p` (in the plane of the triangle) clamped to `[0, 1]` and
/// renormalised.
fn barycentric(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> [Real; 3] {
    let (v0, v1, v2) = (b - a, c - a, p - a);
    let (d00, d01, d11) = (v0.dot(v0), v0.dot(v1), v1.dot(v1));
    let (d20, d21) = (v2.dot(v0), v2.dot(v1));
    let den = d00 * d11 - d01 * d01;
    if !(den > 0.0) {
        return [1.0 / 3.0; 3];
    }
    let lb = ((d11 * d20 - d01 * d21) / den).clamp(0.0, 1.0);
    let lc = ((d00 * d21 - d01 * d20) / den).clamp(0.0, 1.0);
    let la = (1.0 - lb - lc).max(0.0);
    let s = la + lb + lc;
    [la / s, lb / s, lc / s]
}
