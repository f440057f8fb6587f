//! Rigid cells: a closed triangulated surface that moves as a rigid body, coupled to the
//! fluid by the fictitious-domain rigid-body constraint (Glowinski, Pan, Hesla & Joseph,
//! Int. J. Multiphase Flow 25, 1999; in the immersed-boundary form of Kallemov, Bhalla,
//! Griffith & Donev, CAMCoS 11, 2016).
//!
//! **Kinematics.** Body frame: the reference vertices `r_k` about the reference volume
//! centroid. Lab frame: `X_k = g + R r_k` (centroid `g`, rotation `R`), rigid velocity
//! `V_k = U + ω × (X_k − g)`, written `V = K Y` with `Y = (U, ω)`. The pose is not stored:
//! [`RigidBody::pose`] recovers it from the positions (`R` is the orthogonal polar factor of
//! the least-squares linear map `A C⁻¹`, `A = Σ(X_k − X̄)(r_k − r̄)ᵀ`, `C = Σ(r_k − r̄)(r_k − r̄)ᵀ`,
//! exact for rigid positions), so a checkpoint of the positions is a checkpoint of the body.
//! Update over a step: `gⁿ⁺¹ = gⁿ + Δt U`, `Rⁿ⁺¹ = exp(Δt [ω]×) Rⁿ` (Rodrigues), positions
//! rebuilt from the reference, so the body never deforms.
//!
//! **Constraint** (solved in the coupled step, `stepper/rigid_constraint.rs`) at points
//! `P_k = g + R p_k` on the surface ([`RigidBody::surface_points`], about one grid spacing
//! apart, independent of the mesh's vertices): the point forces `Λ_k` the body exerts on
//! the fluid are such that, with `A` the linear response of one fluid step to a face force
//! ([`crate::fluid::FluidSolver::linear_response`]),
//!
//! ```text
//! I(Pⁿ) [u* + A S(Pⁿ) Λ] = K Y                      (no slip at every constraint point)
//! Σ_k Λ_k = F_ext − M_ex (U − Uⁿ)/Δt                 (force balance)
//! Σ_k (P_k − g) × Λ_k = T_ext − J_ex (ω − ωⁿ)/Δt     (torque balance)
//! ```
//!
//! with `u*` the fluid step without the body's force, `M_ex = (ρ_r − 1)V`
//! and `J_ex = (ρ_r − 1)J` the excess mass and inertia tensor of the body over the fluid it
//! displaces (the fictitious domain fills the body with fluid), and `F_ext`, `T_ext` the
//! external force and torque (about `g`; contact and active nodal forces add to them). A
//! body with prescribed motion replaces the two balances by `Y = Y_prescribed`. The fluid
//! step is affine in its force, so `uⁿ⁺¹ = u* + A S ΔΛ` is exactly the step with `S Λ`
//! spread, divergence-free, and the constraint holds to the Krylov tolerance whatever the
//! time step: the viscous response (`νΔt/h²` large in the Stokes regime) is inside the
//! solve, not lagged.
//!
//! **Volume and inertia** of the closed surface by the divergence theorem over the
//! tetrahedra (0, a, b, c) of its triangles: `V = Σ a·(b × c)/6`, first moment
//! `Σ V_t (a + b + c)/4`, second moment `∫ x xᵀ dV = Σ V_t/20 (a aᵀ + b bᵀ + c cᵀ + s sᵀ)`,
//! `s = a + b + c`; about the centroid `C = ∫ x xᵀ dV − V g gᵀ`, `J = tr(C) I − C` (unit
//! density).
//!
//! Units: solver units (lengths `L`, forces `ρ U² L²`), like [`super::cell`].

use glam::{DMat3, DQuat};

use super::cell::CellMechanics;
use crate::error::BuildError;
use crate::real::{Real, Vec3};

/// How a rigid cell moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RigidMotion {
    /// Free: moved by the fluid, with an external force and torque (about the centroid,
    /// solver units; zero for a force- and torque-free body).
    Free {
        /// External force.
        force: Vec3,
        /// External torque about the centroid.
        torque: Vec3,
    },
    /// Prescribed centroid velocity and angular velocity (solver units).
    Prescribed {
        /// Centroid velocity `U`.
        velocity: Vec3,
        /// Angular velocity `ω`.
        angular_velocity: Vec3,
    },
}

impl RigidMotion {
    /// A force- and torque-free body.
    pub const FREE: RigidMotion = RigidMotion::Free {
        force: Vec3::ZERO,
        torque: Vec3::ZERO,
    };
}

/// The centroid and rotation of a rigid body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Volume centroid `g`.
    pub centre: Vec3,
    /// Rotation `R` from the body frame to the lab frame.
    pub rotation: DMat3,
}

impl Pose {
    /// The pose after moving with `(U, ω)` for `dt`.
    pub fn advanced(&self, velocity: Vec3, angular_velocity: Vec3, dt: Real) -> Pose {
        let q = DQuat::from_scaled_axis(angular_velocity * dt);
        Pose {
            centre: self.centre + dt * velocity,
            rotation: DMat3::from_quat(q) * self.rotation,
        }
    }
}

/// A rigid cell: its reference shape, volume, inertia and motion.
#[derive(Debug, Clone)]
pub struct RigidBody {
    reference: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    vertex_areas: Vec<Real>,
    volume: Real,
    inertia: DMat3,
    motion: RigidMotion,
    mean: Vec3,
    cov_inv: DMat3,
    radius: Real,
}

fn outer(a: Vec3, b: Vec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

impl RigidBody {
    /// A rigid body of the closed surface `(vertices, triangles)` (outward orientation; the
    /// vertices in any frame: the body frame is theirs, moved to the volume centroid).
    ///
    /// Errors: fewer than four vertices, a triangle index out of range, a non-positive
    /// enclosed volume (open or inward surface), vertices on a plane, non-finite motion.
    pub fn new(
        vertices: &[Vec3],
        triangles: Vec<[u32; 3]>,
        motion: RigidMotion,
    ) -> Result<RigidBody, BuildError> {
        let n = vertices.len();
        if n < 4 || triangles.is_empty() {
            return Err(BuildError::invalid(
                "rigid cell",
                format!("needs a closed surface of ≥ 4 vertices, got {n}"),
            ));
        }
        if let Some(t) = triangles
            .iter()
            .find(|t| t.iter().any(|&v| v as usize >= n))
        {
            return Err(BuildError::invalid(
                "rigid cell",
                format!("triangle {t:?} names a vertex beyond the {n} given"),
            ));
        }
        let finite = match motion {
            RigidMotion::Free { force, torque } => force.is_finite() && torque.is_finite(),
            RigidMotion::Prescribed {
                velocity,
                angular_velocity,
            } => velocity.is_finite() && angular_velocity.is_finite(),
        };
        if !finite || vertices.iter().any(|v| !v.is_finite()) {
            return Err(BuildError::invalid(
                "rigid cell",
                "non-finite vertex or motion",
            ));
        }
        let (mut vol, mut first, mut second) = (0.0, Vec3::ZERO, DMat3::ZERO);
        let mut vertex_areas = vec![0.0; n];
        for t in &triangles {
            let [a, b, c] = t.map(|v| vertices[v as usize]);
            let vt = a.dot(b.cross(c)) / 6.0;
            let s = a + b + c;
            vol += vt;
            first += vt * s / 4.0;
            second += (outer(a, a) + outer(b, b) + outer(c, c) + outer(s, s)) * (vt / 20.0);
            let area = 0.5 * (b - a).cross(c - a).length();
            for &v in t {
                vertex_areas[v as usize] += area / 3.0;
            }
        }
        if !(vol > 0.0) {
            return Err(BuildError::invalid(
                "rigid cell",
                format!(
                    "encloses volume {vol:.3e}: the surface must be closed and oriented outward"
                ),
            ));
        }
        let g = first / vol;
        let c = second - outer(g, g) * vol;
        let inertia = DMat3::from_diagonal(Vec3::splat(c.x_axis.x + c.y_axis.y + c.z_axis.z)) - c;
        let reference: Vec<Vec3> = vertices.iter().map(|v| *v - g).collect();
        let mean = reference.iter().copied().sum::<Vec3>() / n as Real;
        let cov = reference
            .iter()
            .fold(DMat3::ZERO, |m, r| m + outer(*r - mean, *r - mean));
        let scale = cov.x_axis.x + cov.y_axis.y + cov.z_axis.z;
        if !(cov.determinant() > 1e-12 * scale * scale * scale) {
            return Err(BuildError::invalid(
                "rigid cell",
                "its vertices lie on a plane or a line",
            ));
        }
        let radius = reference.iter().map(|r| r.length()).fold(0.0, Real::max);
        Ok(RigidBody {
            cov_inv: cov.inverse(),
            mean,
            reference,
            triangles,
            vertex_areas,
            volume: vol,
            inertia,
            motion,
            radius,
        })
    }

    /// The reference vertices `r_k` about the centroid (body frame).
    pub fn reference(&self) -> &[Vec3] {
        &self.reference
    }
    /// The enclosed volume.
    pub fn volume(&self) -> Real {
        self.volume
    }
    /// The volume inertia tensor about the centroid, body frame, unit density.
    pub fn inertia(&self) -> DMat3 {
        self.inertia
    }
    /// The motion.
    pub fn motion(&self) -> RigidMotion {
        self.motion
    }
    /// The largest vertex distance from the centroid.
    pub fn radius(&self) -> Real {
        self.radius
    }

    /// The pose of positions `x` (exact when `x` is a rigid image of the reference; the
    /// best rotation of the least-squares linear fit otherwise).
    pub fn pose(&self, x: &[Vec3]) -> Pose {
        let n = x.len().max(1) as Real;
        let xm = x.iter().copied().sum::<Vec3>() / n;
        let a = x
            .iter()
            .zip(&self.reference)
            .fold(DMat3::ZERO, |m, (p, r)| m + outer(*p - xm, *r - self.mean));
        let mut rot = a * self.cov_inv;
        // Orthogonal polar factor by Newton's iteration R ← (R + R⁻ᵀ)/2 (quadratic).
        for _ in 0..30 {
            let next = (rot + rot.inverse().transpose()) * 0.5;
            let d = (next - rot)
                .abs()
                .to_cols_array()
                .iter()
                .fold(0.0, |m: Real, v| m.max(*v));
            rot = next;
            if d <= 1e-15 {
                break;
            }
        }
        Pose {
            centre: xm - rot * self.mean,
            rotation: rot,
        }
    }

    /// **Overwrites** `x` with the vertices at `pose`.
    pub fn place(&self, pose: &Pose, x: &mut [Vec3]) {
        for (p, r) in x.iter_mut().zip(&self.reference) {
            *p = pose.centre + pose.rotation * *r;
        }
    }

    /// Points on the surface (body frame) no two closer than `spacing`, spread uniformly
    /// and independently of the mesh's vertex density: the constraint points of the rigid
    /// coupling. Random sequential addition (a fixed-seed permutation, so the set is the same
    /// on every run) over dense candidates: on each triangle the barycentric lattice of
    /// step ≤ spacing/4 (vertices and edges included). Its jamming density on a plane is
    /// about 0.55 disk coverage, i.e. ≈ 0.70 area/spacing² points (mean nearest-neighbour
    /// distance ≈ 1.2 spacing). A cell list on `spacing` keeps it linear in the candidates.
    pub fn surface_points(&self, spacing: Real) -> Vec<Vec3> {
        use std::collections::HashMap;
        let r = &self.reference;
        let mut cand: Vec<Vec3> = Vec::new();
        for t in &self.triangles {
            let [a, b, c] = t.map(|v| r[v as usize]);
            let longest = (b - a).length().max((c - b).length()).max((a - c).length());
            let k = ((4.0 * longest / spacing).ceil() as usize).clamp(1, 64);
            for i in 0..=k {
                for j in 0..=(k - i) {
                    let (u, v) = (i as Real / k as Real, j as Real / k as Real);
                    cand.push(a + u * (b - a) + v * (c - a));
                }
            }
        }
        // A fixed permutation: order by a hash of the candidate index (splitmix64).
        let mut order: Vec<(u64, u32)> = (0..cand.len() as u64)
            .map(|i| {
                let mut z = i.wrapping_add(0x9E37_79B9_7F4A_7C15);
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                (z ^ (z >> 31), i as u32)
            })
            .collect();
        order.sort_unstable();
        let key = |p: Vec3| {
            let q = (p / spacing).floor();
            (q.x as i64, q.y as i64, q.z as i64)
        };
        let mut cells: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
        let mut out: Vec<Vec3> = Vec::new();
        let s2 = spacing * spacing;
        for &(_, i) in &order {
            let p = cand[i as usize];
            let (x, y, z) = key(p);
            let mut near = false;
            'search: for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(v) = cells.get(&(x + dx, y + dy, z + dz)) {
                            if v.iter()
                                .any(|&m| (out[m as usize] - p).length_squared() < s2)
                            {
                                near = true;
                                break 'search;
                            }
                        }
                    }
                }
            }
            if !near {
                cells.entry((x, y, z)).or_default().push(out.len() as u32);
                out.push(p);
            }
        }
        out
    }

    /// Points inside the body (body frame) for a constraint over its volume: the cubic
    /// lattice `spacing · (i, j, k)` about the centroid, kept where the closed surface's
    /// winding number exceeds ½ and no point of `surface` is closer than `spacing`. Winding
    /// number `w(p) = Σ_t Ω_t(p) / 4π` with the solid angle of triangle `(a, b, c)` seen
    /// from `p` (Van Oosterom & Strackee, IEEE Trans. Biomed. Eng. 30, 1983):
    /// `tan(Ω/2) = a·(b × c) / (|a||b||c| + (a·b)|c| + (b·c)|a| + (c·a)|b|)`, with `a, b, c`
    /// relative to `p` (1 inside a closed outward surface, 0 outside, for any shape). Cost
    /// O(lattice × triangles), once per shape; the distance test uses a cell list.
    pub fn interior_points(&self, spacing: Real, surface: &[Vec3]) -> Vec<Vec3> {
        use std::collections::HashMap;
        if !(spacing > 0.0) {
            return Vec::new();
        }
        let r = &self.reference;
        let lo = r.iter().fold(Vec3::splat(Real::INFINITY), |m, p| m.min(*p));
        let hi = r
            .iter()
            .fold(Vec3::splat(Real::NEG_INFINITY), |m, p| m.max(*p));
        let key = |p: Vec3| {
            let q = (p / spacing).floor();
            (q.x as i64, q.y as i64, q.z as i64)
        };
        let mut cells: HashMap<(i64, i64, i64), Vec<Vec3>> = HashMap::new();
        for q in surface {
            cells.entry(key(*q)).or_default().push(*q);
        }
        let near_surface = |p: Vec3| {
            let (x, y, z) = key(p);
            (-1..=1).any(|dx| {
                (-1..=1).any(|dy| {
                    (-1..=1).any(|dz| {
                        cells.get(&(x + dx, y + dy, z + dz)).is_some_and(|v| {
                            v.iter()
                                .any(|q| (*q - p).length_squared() < spacing * spacing)
                        })
                    })
                })
            })
        };
        let winding = |p: Vec3| {
            let mut w = 0.0;
            for t in &self.triangles {
                let [a, b, c] = t.map(|v| r[v as usize] - p);
                let (la, lb, lc) = (a.length(), b.length(), c.length());
                let num = a.dot(b.cross(c));
                let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
                w += 2.0 * num.atan2(den);
            }
            w / (4.0 * std::f64::consts::PI)
        };
        let range = |l: Real, h: Real| (l / spacing).ceil() as i64..=(h / spacing).floor() as i64;
        let mut out = Vec::new();
        for k in range(lo.z, hi.z) {
            for j in range(lo.y, hi.y) {
                for i in range(lo.x, hi.x) {
                    let p = spacing * Vec3::new(i as Real, j as Real, k as Real);
                    if !near_surface(p) && winding(p) > 0.5 {
                        out.push(p);
                    }
                }
            }
        }
        out
    }

    /// The largest distance of a position from the rigid image of the reference at the
    /// pose of `x` (zero for a rigid motion of the reference).
    pub fn rigidity_error(&self, x: &[Vec3]) -> Real {
        let pose = self.pose(x);
        x.iter()
            .zip(&self.reference)
            .map(|(p, r)| (*p - pose.centre - pose.rotation * *r).length())
            .fold(0.0, Real::max)
    }

    /// The rigid velocity `(U, ω)` that took the body from `before` to `after` in `dt`
    /// (zero if `dt` is not positive).
    pub fn velocity_between(&self, before: &Pose, after: &Pose, dt: Real) -> (Vec3, Vec3) {
        if !(dt > 0.0) {
            return (Vec3::ZERO, Vec3::ZERO);
        }
        let q = DQuat::from_mat3(&(after.rotation * before.rotation.transpose())).normalize();
        ((after.centre - before.centre) / dt, q.to_scaled_axis() / dt)
    }
}

impl CellMechanics for RigidBody {
    fn vertex_count(&self) -> usize {
        self.reference.len()
    }
    /// A rigid body has no elastic force.
    fn add_forces(&self, _x: &[Vec3], _f: &mut [Vec3]) {}
    fn energy(&self, _x: &[Vec3]) -> Real {
        0.0
    }
    fn reference_vertex_areas(&self) -> &[Real] {
        &self.vertex_areas
    }
    fn triangles(&self) -> Option<&[[u32; 3]]> {
        Some(&self.triangles)
    }
    fn rigid(&self) -> Option<&RigidBody> {
        Some(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::membrane::generate;

    /// Volume and inertia of a unit sphere mesh approach 4π/3 and (8π/15) I; an ellipsoid
    /// (a, b, c) gives V(b² + c²)/5 on the first axis.
    #[test]
    fn volume_and_inertia_of_sphere_and_ellipsoid() {
        let m = generate::sphere(2000, 1.0).unwrap();
        let b = RigidBody::new(m.vertices(), m.triangles().to_vec(), RigidMotion::FREE).unwrap();
        let v = 4.0 * std::f64::consts::PI / 3.0;
        assert!((b.volume() - v).abs() < 5e-3 * v, "V = {}", b.volume());
        let j = b.inertia();
        for d in [j.x_axis.x, j.y_axis.y, j.z_axis.z] {
            assert!((d - 0.4 * v).abs() < 1e-2 * 0.4 * v, "J = {j:?}");
        }
        assert!(j.x_axis.y.abs() < 1e-3 && j.y_axis.z.abs() < 1e-3);
        let s = [2.0, 1.0, 0.5];
        let x: Vec<Vec3> = m
            .vertices()
            .iter()
            .map(|p| Vec3::new(s[0] * p.x, s[1] * p.y, s[2] * p.z) + Vec3::new(3.0, -1.0, 0.5))
            .collect();
        let e = RigidBody::new(&x, m.triangles().to_vec(), RigidMotion::FREE).unwrap();
        let ve = v * s[0] * s[1] * s[2];
        assert!((e.volume() - ve).abs() < 5e-3 * ve);
        let jx = ve * (s[1] * s[1] + s[2] * s[2]) / 5.0;
        assert!(
            (e.inertia().x_axis.x - jx).abs() < 1e-2 * jx,
            "{:?}",
            e.inertia()
        );
        // The reference is about the centroid.
        let c: Vec3 = e.reference().iter().copied().sum::<Vec3>() / x.len() as Real;
        assert!(c.length() < 1e-2, "centroid offset {c:?}");
    }

    /// The pose of a rotated, translated copy is recovered to round-off, placing at it
    /// reproduces the positions, and the velocity between two poses is the one used.
    #[test]
    fn pose_round_trip_and_velocity() {
        let m = generate::sphere(300, 1.0).unwrap();
        let x: Vec<Vec3> = m
            .vertices()
            .iter()
            .map(|p| Vec3::new(1.5 * p.x, p.y, 0.6 * p.z))
            .collect();
        let b = RigidBody::new(&x, m.triangles().to_vec(), RigidMotion::FREE).unwrap();
        let pose = Pose {
            centre: Vec3::new(0.3, -0.2, 1.0),
            rotation: DMat3::from_quat(DQuat::from_scaled_axis(Vec3::new(0.4, -1.1, 0.7))),
        };
        let mut y = vec![Vec3::ZERO; x.len()];
        b.place(&pose, &mut y);
        let p = b.pose(&y);
        assert!((p.centre - pose.centre).length() < 1e-13);
        let d = (p.rotation - pose.rotation).abs().to_cols_array();
        assert!(d.iter().all(|v| *v < 1e-13), "{d:?}");
        assert!(b.rigidity_error(&y) < 1e-13);
        let (u, w) = (Vec3::new(0.1, 0.2, -0.3), Vec3::new(-0.5, 0.25, 2.0));
        let q = p.advanced(u, w, 0.01);
        let (u2, w2) = b.velocity_between(&p, &q, 0.01);
        assert!(
            (u2 - u).length() < 1e-12 && (w2 - w).length() < 1e-10,
            "{u2} {w2}"
        );
        // A deformed copy is not rigid.
        let z: Vec<Vec3> = y.iter().map(|p| Vec3::new(1.01 * p.x, p.y, p.z)).collect();
        assert!(b.rigidity_error(&z) > 1e-3);
    }

    /// Surface points: none closer than the spacing, none farther than a spacing from the
    /// surface's vertices (coverage), their count near 0.70 area/spacing², and the same for
    /// a mesh of the same surface with four times the vertices.
    /// The interior lattice is exactly the lattice points inside the sphere (an independent
    /// inside test, |p| < 1) that lie at least one spacing from every surface point; a
    /// shape with no room inside gets none.
    #[test]
    fn interior_points_are_the_lattice_inside_the_body_clear_of_the_surface() {
        let m = generate::sphere(800, 1.0).unwrap();
        let b = RigidBody::new(m.vertices(), m.triangles().to_vec(), RigidMotion::FREE).unwrap();
        let s = 0.3;
        let surface = b.surface_points(s);
        let inside = b.interior_points(s, &surface);
        let mut expect = Vec::new();
        for k in -4i32..=4 {
            for j in -4i32..=4 {
                for i in -4i32..=4 {
                    let p = s * Vec3::new(i as Real, j as Real, k as Real);
                    let clear = surface.iter().all(|q| (*q - p).length() >= s);
                    if p.length() < 1.0 && clear {
                        expect.push(p);
                    }
                }
            }
        }
        assert!(!expect.is_empty());
        assert_eq!(inside, expect);
        // No room: spacing larger than the body.
        assert!(b.interior_points(2.5, &b.surface_points(2.5)).is_empty());
    }

    #[test]
    fn surface_points_cover_the_surface_uniformly_whatever_the_mesh() {
        let area = 4.0 * std::f64::consts::PI;
        let mut counts = Vec::new();
        for nv in [200, 800] {
            let m = generate::sphere(nv, 1.0).unwrap();
            let b =
                RigidBody::new(m.vertices(), m.triangles().to_vec(), RigidMotion::FREE).unwrap();
            let s = 0.3;
            let p = b.surface_points(s);
            for (i, a) in p.iter().enumerate() {
                for c in &p[..i] {
                    assert!((*a - *c).length() >= s * (1.0 - 1e-12));
                }
            }
            for v in b.reference() {
                let d = p
                    .iter()
                    .map(|q| (*q - *v).length())
                    .fold(f64::INFINITY, f64::min);
                assert!(d < s, "vertex {v} is {d} from the nearest point");
            }
            let expect = 0.70 * area / (s * s);
            assert!(
                (p.len() as f64 / expect - 1.0).abs() < 0.2,
                "{} points, expected about {expect:.0}",
                p.len()
            );
            counts.push(p.len() as f64);
        }
        assert!((counts[1] / counts[0] - 1.0).abs() < 0.05, "{counts:?}");
    }

    /// Bad shapes are refused with a message.
    #[test]
    fn open_flat_and_inward_surfaces_are_refused() {
        let m = generate::sphere(100, 1.0).unwrap();
        let inward: Vec<[u32; 3]> = m.triangles().iter().map(|t| [t[0], t[2], t[1]]).collect();
        let e = RigidBody::new(m.vertices(), inward, RigidMotion::FREE).unwrap_err();
        assert!(e.to_string().contains("oriented outward"), "{e}");
        let e = RigidBody::new(&m.vertices()[..3], vec![[0, 1, 2]], RigidMotion::FREE).unwrap_err();
        assert!(e.to_string().contains("≥ 4 vertices"), "{e}");
        let e = RigidBody::new(m.vertices(), vec![[0, 1, 500]], RigidMotion::FREE).unwrap_err();
        assert!(e.to_string().contains("beyond"), "{e}");
    }
}
