//! Active forcing of a cell: extra nodal forces on its membrane and extra point forces on the
//! fluid, evaluated from the current vertex positions each step (the hook of
//! [`super::stepper::CoupledSolver::set_forcing`]), and the force- and torque-free bacterial
//! propulsion model [`Propulsion`] built on it (SPEC §4.6).
//!
//! **Hook.** An [`ActiveForcing`] is a pure function of the cell's positions `Xⁿ`: it adds
//! active nodal forces `F^a_k` (solver force units) to the membrane and writes
//! [`ActiveForcing::point_count`] fluid points `p_j` with forces `g_j`. The coupled step
//! spreads `g_j` with the same delta kernel as the membrane forces, in the same step
//! (explicit IB: `f = S(Xⁿ)(F(Xⁿ) + F^a) + S(p) g`; DLM: `F^a` enters the solid equation
//! next to `F(X)`, `S(p) g` is spread with the predictor). Being stateless, a forcing
//! restarts bit-identically from a checkpoint.
//!
//! **Propulsion** (Hao et al. 2014 §4.6, after Decoene et al. 2010). With reference nodal
//! areas `a_k`, `w_k = a_k / A`, `A = Σ a_k`, per step:
//!
//! ```text
//! c = Σ w_k X_k                           (area centroid, the thrust's point of action)
//! S = Σ w_k (X_k − c)(X_k − c)ᵀ            τ = major eigenvector of S, signed so that
//!                                          (X_front − c)·τ > 0 (a body-fixed front vertex)
//! n = unit part of (X_marker − c) normal to τ (a body-fixed side vertex)
//! d = cos α τ + sin α n                    (propulsion axis; α = tilt, 0 = the paper's model)
//! body:   F^a_k = r w_k d + w_k Ω × (X_k − c),   J Ω = T d,   J = Σ w_k (|r_k|² I − r_k r_kᵀ)
//! bundle: stations q_j = c − s_j d, s_j = ℓ + gap + L (j + ½)/N, j < N, ℓ = max_k (c − X_k)·d
//!         (the body's rear extent along d); ring points p_jm = q_j + ρ e_m,
//!         e_m = cos φ_m e₁ + sin φ_m e₂, φ_m = 2πm/R, e₁ ∝ n − (n·d)d, e₂ = d × e₁;
//!         g_jm = −r d/(N R) − T (d × e_m)/(N R ρ)     (ρ = 0: R = 1, on the axis, T = 0)
//! ```
//!
//! Balance (exact up to round-off): `Σ_k F^a_k = r d + Ω × Σ w_k r_k = r d` and
//! `Σ g = −r d` (Σ_m e_m = 0), so the swimmer exerts no net force on fluid + swimmer. Torques
//! about the origin: body `c × r d + J Ω = c × r d + T d` (Σ w_k r_k = 0); bundle
//! `Σ_j (c − s_j d) × (−r d/N) − T Σ_m e_m × (d × e_m)/(R) = −c × r d − T d` (the thrust and
//! its reaction act on one line along d; `e × (d × e) = d` for `e ⊥ d`). So the force dipole
//! carries no couple and the torque dipole `±T d` cancels: no net torque either. Elastic
//! membrane forces add neither (translation and rotation invariance of the energy).
//!
//! With `α = 0` and `T = 0` an axisymmetric body swims straight along τ; `T ≠ 0` spins body
//! and bundle in opposite senses about d, and `α ≠ 0` makes the spin axis differ from the
//! body's drag axes, so the body-frame velocity has a part normal to its angular velocity
//! and the centroid follows a helix.

use super::cell::CellMechanics;
use crate::error::BuildError;
use crate::membrane::geometry::symmetric_eigen3;
use crate::real::{Real, Vec3};

/// Extra forces a cell exerts, from its current positions (solver units).
pub trait ActiveForcing: Send + Sync + std::fmt::Debug {
    /// Number of vertices of the cell it is built for.
    fn vertex_count(&self) -> usize;
    /// Number of fluid points it writes (fixed).
    fn point_count(&self) -> usize;
    /// At positions `x` (len [`ActiveForcing::vertex_count`]): **adds** the active nodal
    /// forces to `f` (same length) and **overwrites** `points` and `forces` (len
    /// [`ActiveForcing::point_count`]) with the fluid points and their forces. Allocates
    /// nothing.
    fn evaluate(&self, x: &[Vec3], f: &mut [Vec3], points: &mut [Vec3], forces: &mut [Vec3]);
}

/// Parameters of [`Propulsion`], solver units (lengths in `L`, forces in `ρU²L²`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PropulsionParams {
    /// Thrust `r ≥ 0`: +r d on the body, −r d on the bundle.
    pub thrust: Real,
    /// Torque `T` about d on the body (−T on the bundle; 0 = force dipole only).
    pub torque: Real,
    /// Tilt `α` of the propulsion axis from the body axis τ towards the marker side (rad).
    pub tilt: Real,
    /// Gap between the body's rear extent and the bundle's first station (≥ 0).
    pub gap: Real,
    /// Bundle length `L > 0`.
    pub length: Real,
    /// Bundle stations `N ≥ 1`.
    pub stations: usize,
    /// Bundle radius `ρ ≥ 0` (ring radius of the torque points).
    pub radius: Real,
    /// Points per ring `R` (≥ 2 if `ρ > 0`, 1 if `ρ = 0`).
    pub ring_points: usize,
}

/// The swimmer's body frame at some positions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyFrame {
    /// Area centroid `c`.
    pub centre: Vec3,
    /// Body axis τ (unit, towards the front vertex).
    pub axis: Vec3,
    /// Unit normal to τ towards the marker vertex.
    pub side: Vec3,
    /// Propulsion axis d.
    pub propulsion: Vec3,
    /// Rear extent `ℓ = max_k (c − X_k)·d`.
    pub rear: Real,
}

/// Force- and torque-free propulsion of one cell (module docs).
#[derive(Debug, Clone)]
pub struct Propulsion {
    params: PropulsionParams,
    weights: Vec<Real>,
    front: usize,
    marker: usize,
}

impl Propulsion {
    /// Propulsion of a cell with reference nodal areas `areas`, body-fixed front and marker
    /// vertices picked from the initial positions `x0`: the front vertex has the largest
    /// projection on the initial major axis (its sign: towards +x, then +y, then +z), the
    /// marker the largest distance from that axis (lowest index on ties). Errors: invalid
    /// parameters, mismatched lengths, a degenerate body.
    pub fn new(params: PropulsionParams, x0: &[Vec3], areas: &[Real]) -> Result<Self, BuildError> {
        let p = params;
        let bad = |what: &str, why: String| Err(BuildError::invalid(what, why));
        let fin = |v: Real| v.is_finite();
        if !(fin(p.thrust) && p.thrust >= 0.0) {
            return bad(
                "propulsion.thrust",
                format!("must be ≥ 0, got {}", p.thrust),
            );
        }
        if !fin(p.torque) {
            return bad("propulsion.torque", "must be finite".into());
        }
        if !(fin(p.tilt) && p.tilt.abs() < std::f64::consts::FRAC_PI_2) {
            return bad(
                "propulsion.tilt",
                format!("must lie in (−90°, 90°), got {} rad", p.tilt),
            );
        }
        if !(fin(p.gap) && p.gap >= 0.0) {
            return bad(
                "propulsion.bundle_gap",
                format!("must be ≥ 0, got {}", p.gap),
            );
        }
        if !(fin(p.length) && p.length > 0.0) {
            return bad(
                "propulsion.bundle_length",
                format!("must be positive, got {}", p.length),
            );
        }
        if p.stations == 0 {
            return bad("propulsion.bundle_points", "must be at least 1".into());
        }
        if !(fin(p.radius) && p.radius >= 0.0) {
            return bad(
                "propulsion.bundle_radius",
                format!("must be ≥ 0, got {}", p.radius),
            );
        }
        if p.radius > 0.0 && p.ring_points < 2 {
            return bad(
                "propulsion.ring_points",
                "a ring needs at least 2 points".into(),
            );
        }
        if p.radius == 0.0 && (p.ring_points != 1 || p.torque != 0.0) {
            return bad(
                "propulsion.bundle_radius",
                "a torque dipole needs a bundle radius > 0 (ring of points)".into(),
            );
        }
        if x0.len() != areas.len() || x0.len() < 4 {
            return bad(
                "propulsion",
                format!("{} positions for {} areas", x0.len(), areas.len()),
            );
        }
        let total: Real = areas.iter().sum();
        if !(total > 0.0 && areas.iter().all(|a| a.is_finite() && *a >= 0.0)) {
            return bad(
                "propulsion",
                "reference nodal areas must be ≥ 0 with a positive sum".into(),
            );
        }
        let weights: Vec<Real> = areas.iter().map(|a| a / total).collect();
        let (c, tau) = centre_and_axis(x0, &weights);
        let mut tau = tau;
        let key = [tau.x, tau.y, tau.z]
            .into_iter()
            .find(|v| v.abs() > 1e-9)
            .unwrap_or(1.0);
        if key < 0.0 {
            tau = -tau;
        }
        let mut front = 0;
        let mut marker = 0;
        let (mut best_f, mut best_m) = (Real::NEG_INFINITY, Real::NEG_INFINITY);
        for (k, xk) in x0.iter().enumerate() {
            let r = *xk - c;
            let s = r.dot(tau);
            let perp = (r - s * tau).length_squared();
            if s > best_f * (1.0 + 1e-12) {
                best_f = s;
                front = k;
            }
            if perp > best_m * (1.0 + 1e-12) {
                best_m = perp;
                marker = k;
            }
        }
        if !(best_m > 0.0 && best_f > 0.0) {
            return bad(
                "propulsion",
                "the body is degenerate (no extent along or across its axis)".into(),
            );
        }
        Ok(Propulsion {
            params,
            weights,
            front,
            marker,
        })
    }

    /// Propulsion of `cell` at initial positions `x0` (its reference nodal areas).
    pub fn for_cell(
        params: PropulsionParams,
        cell: &dyn CellMechanics,
        x0: &[Vec3],
    ) -> Result<Self, BuildError> {
        if x0.len() != cell.vertex_count() {
            return Err(BuildError::invalid(
                "propulsion",
                "positions do not match the cell",
            ));
        }
        Propulsion::new(params, x0, cell.reference_vertex_areas())
    }

    /// The parameters.
    pub fn params(&self) -> &PropulsionParams {
        &self.params
    }

    /// The body-fixed front and marker vertex indices.
    pub fn reference_vertices(&self) -> (usize, usize) {
        (self.front, self.marker)
    }

    /// Area weights `w_k = a_k / A`.
    pub fn weights(&self) -> &[Real] {
        &self.weights
    }

    /// The body frame at positions `x`.
    pub fn frame(&self, x: &[Vec3]) -> BodyFrame {
        let (c, mut tau) = centre_and_axis(x, &self.weights);
        if (x[self.front] - c).dot(tau) < 0.0 {
            tau = -tau;
        }
        let rm = x[self.marker] - c;
        let side = (rm - rm.dot(tau) * tau).normalize_or_zero();
        let (s, co) = self.params.tilt.sin_cos();
        let d = (co * tau + s * side).normalize_or_zero();
        let rear = x
            .iter()
            .map(|p| (c - *p).dot(d))
            .fold(Real::NEG_INFINITY, Real::max);
        BodyFrame {
            centre: c,
            axis: tau,
            side,
            propulsion: d,
            rear,
        }
    }
}

/// Weighted centroid and major principal axis (unsigned) of a point set.
fn centre_and_axis(x: &[Vec3], w: &[Real]) -> (Vec3, Vec3) {
    let c: Vec3 = x.iter().zip(w).map(|(p, wk)| *p * *wk).sum();
    let mut s = [[0.0; 3]; 3];
    for (p, wk) in x.iter().zip(w) {
        let r = (*p - c).to_array();
        for i in 0..3 {
            for j in 0..3 {
                s[i][j] += wk * r[i] * r[j];
            }
        }
    }
    let (_, axes) = symmetric_eigen3(s);
    (c, axes[0])
}

impl ActiveForcing for Propulsion {
    fn vertex_count(&self) -> usize {
        self.weights.len()
    }

    fn point_count(&self) -> usize {
        self.params.stations * self.params.ring_points
    }

    fn evaluate(&self, x: &[Vec3], f: &mut [Vec3], points: &mut [Vec3], forces: &mut [Vec3]) {
        let p = &self.params;
        let fr = self.frame(x);
        let (c, d) = (fr.centre, fr.propulsion);
        // Body: thrust r w_k d and the rigid-rotation torque field w_k Ω × r_k, J Ω = T d.
        let omega = if p.torque != 0.0 {
            let mut j = glam::DMat3::ZERO;
            for (xk, wk) in x.iter().zip(&self.weights) {
                let r = *xk - c;
                let rr = glam::DMat3::from_cols(r * r.x, r * r.y, r * r.z);
                j += (glam::DMat3::IDENTITY * r.length_squared() - rr) * *wk;
            }
            j.inverse() * (p.torque * d)
        } else {
            Vec3::ZERO
        };
        for ((fk, xk), wk) in f.iter_mut().zip(x).zip(&self.weights) {
            *fk += *wk * (p.thrust * d + omega.cross(*xk - c));
        }
        // Bundle: rings of R points at N stations behind the body along −d.
        let e1 = (fr.side - fr.side.dot(d) * d).normalize_or_zero();
        let e2 = d.cross(e1);
        let (n, r) = (p.stations, p.ring_points);
        let share = 1.0 / (n * r) as Real;
        let tangential = if p.radius > 0.0 {
            p.torque * share / p.radius
        } else {
            0.0
        };
        for j in 0..n {
            let s = fr.rear + p.gap + p.length * (j as Real + 0.5) / n as Real;
            let q = c - s * d;
            for m in 0..r {
                let phi = 2.0 * std::f64::consts::PI * m as Real / r as Real;
                let (sn, cs) = phi.sin_cos();
                let e = cs * e1 + sn * e2;
                points[j * r + m] = q + p.radius * e;
                forces[j * r + m] = -p.thrust * share * d - tangential * d.cross(e);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::membrane::generate;

    fn body() -> (Vec<Vec3>, Vec<Real>) {
        let mesh = generate::ellipsoid(300, 1.0, 0.5, 0.45).unwrap();
        // Rotate and move it somewhere generic.
        let q = glam::DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 1.1);
        let x: Vec<Vec3> = mesh
            .vertices()
            .iter()
            .map(|p| q * *p + Vec3::new(3.0, -2.0, 5.0))
            .collect();
        let mut a = vec![0.0; x.len()];
        for t in mesh.triangles() {
            let [p0, p1, p2] = t.map(|v| x[v as usize]);
            let ar = 0.5 * (p1 - p0).cross(p2 - p0).length() / 3.0;
            for &v in t {
                a[v as usize] += ar;
            }
        }
        (x, a)
    }

    fn params() -> PropulsionParams {
        PropulsionParams {
            thrust: 0.7,
            torque: 0.3,
            tilt: 0.25,
            gap: 0.4,
            length: 2.0,
            stations: 5,
            radius: 0.4,
            ring_points: 4,
        }
    }

    fn totals(prop: &Propulsion, x: &[Vec3]) -> (Vec3, Vec3, Vec<Vec3>, Vec<Vec3>, Vec<Vec3>) {
        let mut f = vec![Vec3::ZERO; x.len()];
        let np = prop.point_count();
        let mut pts = vec![Vec3::ZERO; np];
        let mut g = vec![Vec3::ZERO; np];
        prop.evaluate(x, &mut f, &mut pts, &mut g);
        let mut force = Vec3::ZERO;
        let mut torque = Vec3::ZERO;
        for (p, v) in x.iter().zip(&f).chain(pts.iter().zip(&g)) {
            force += *v;
            torque += p.cross(*v);
        }
        (force, torque, f, pts, g)
    }

    #[test]
    fn net_force_and_torque_vanish_to_round_off() {
        let (x, a) = body();
        for (torque, tilt) in [(0.0, 0.0), (0.3, 0.0), (0.3, 0.25), (-0.5, -0.4)] {
            let prm = PropulsionParams {
                torque,
                tilt,
                ..params()
            };
            let prop = Propulsion::new(prm, &x, &a).unwrap();
            let (force, tq, f, pts, g) = totals(&prop, &x);
            // Scale: thrust × lever arm ~ 0.7 × 8.
            assert!(force.length() < 1e-14, "{torque} {tilt}: net force {force}");
            assert!(tq.length() < 1e-13, "{torque} {tilt}: net torque {tq}");
            // Body alone: +r d and torque about c equal to T d.
            let fr = prop.frame(&x);
            let fb: Vec3 = f.iter().copied().sum();
            assert!((fb - prm.thrust * fr.propulsion).length() < 1e-14);
            let tb: Vec3 = x
                .iter()
                .zip(&f)
                .map(|(p, v)| (*p - fr.centre).cross(*v))
                .sum();
            assert!((tb - torque * fr.propulsion).length() < 1e-13, "{tb}");
            // Bundle alone: −r d, torque −T d about c.
            let fg: Vec3 = g.iter().copied().sum();
            assert!((fg + prm.thrust * fr.propulsion).length() < 1e-14);
            let tg: Vec3 = pts
                .iter()
                .zip(&g)
                .map(|(p, v)| (*p - fr.centre).cross(*v))
                .sum();
            assert!((tg + torque * fr.propulsion).length() < 1e-13, "{tg}");
        }
    }

    #[test]
    fn forces_sit_where_claimed() {
        let (x, a) = body();
        let prm = params();
        let prop = Propulsion::new(prm, &x, &a).unwrap();
        let fr = prop.frame(&x);
        let (_, _, f, pts, g) = totals(&prop, &x);
        // τ is the long axis: the front vertex lies ~1 ahead of the centroid.
        let (front, marker) = prop.reference_vertices();
        assert!(((x[front] - fr.centre).dot(fr.axis) - 1.0).abs() < 0.02);
        assert!(fr.side.dot(fr.axis).abs() < 1e-12);
        assert!(((x[marker] - fr.centre).length() - 0.5).abs() < 0.02);
        assert!((fr.propulsion.dot(fr.axis) - prm.tilt.cos()).abs() < 1e-12);
        // The rear extent is the largest distance behind c along d; every bundle point lies
        // behind it by at least the gap, within the bundle length, at the bundle radius.
        let behind = |p: Vec3| (fr.centre - p).dot(fr.propulsion);
        let rear = x.iter().map(|p| behind(*p)).fold(f64::MIN, f64::max);
        assert!((rear - fr.rear).abs() < 1e-15);
        for (p, gj) in pts.iter().zip(&g) {
            let s = behind(*p) - rear;
            assert!(s >= prm.gap && s <= prm.gap + prm.length, "{s}");
            let radial = (*p - fr.centre) + behind(*p) * fr.propulsion;
            assert!((radial.length() - prm.radius).abs() < 1e-12);
            // Axial part −r/(NR); tangential part normal to the radius and to d.
            let axial = gj.dot(fr.propulsion);
            assert!((axial + prm.thrust / pts.len() as f64).abs() < 1e-14);
            let t = *gj - axial * fr.propulsion;
            assert!(t.dot(radial).abs() < 1e-14);
        }
        // The thrust on the body is proportional to the vertex areas.
        let total: f64 = a.iter().sum();
        let torque_free = Propulsion::new(PropulsionParams { torque: 0.0, ..prm }, &x, &a).unwrap();
        let mut f0 = vec![Vec3::ZERO; x.len()];
        let mut p0 = vec![Vec3::ZERO; torque_free.point_count()];
        let mut g0 = p0.clone();
        torque_free.evaluate(&x, &mut f0, &mut p0, &mut g0);
        for k in 0..x.len() {
            assert!((f0[k] - prm.thrust * a[k] / total * fr.propulsion).length() < 1e-15);
        }
        assert!(f.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn frame_follows_a_rigid_rotation_with_consistent_signs() {
        let (x, a) = body();
        let prop = Propulsion::new(params(), &x, &a).unwrap();
        let f0 = prop.frame(&x);
        let q = glam::DQuat::from_axis_angle(Vec3::new(0.2, 1.0, -0.4).normalize(), 2.5);
        let c = f0.centre;
        let y: Vec<Vec3> = x.iter().map(|p| c + q * (*p - c)).collect();
        let f1 = prop.frame(&y);
        assert!((f1.axis - q * f0.axis).length() < 1e-10);
        assert!((f1.side - q * f0.side).length() < 1e-10);
        assert!((f1.propulsion - q * f0.propulsion).length() < 1e-10);
    }

    #[test]
    fn invalid_parameters_are_refused_by_name() {
        let (x, a) = body();
        let cases = [
            (
                PropulsionParams {
                    thrust: -1.0,
                    ..params()
                },
                "thrust",
            ),
            (
                PropulsionParams {
                    length: 0.0,
                    ..params()
                },
                "bundle_length",
            ),
            (
                PropulsionParams {
                    stations: 0,
                    ..params()
                },
                "bundle_points",
            ),
            (
                PropulsionParams {
                    radius: 0.0,
                    ..params()
                },
                "bundle_radius",
            ),
            (
                PropulsionParams {
                    tilt: 2.0,
                    ..params()
                },
                "tilt",
            ),
            (
                PropulsionParams {
                    torque: Real::NAN,
                    ..params()
                },
                "torque",
            ),
        ];
        for (p, key) in cases {
            let e = Propulsion::new(p, &x, &a).unwrap_err().to_string();
            assert!(e.contains(key), "{key}: {e}");
        }
    }
}
