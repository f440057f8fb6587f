//! The mechanics of one immersed cell as the coupling sees it, in the fluid solver's units.
//!
//! The fluid step is dimensionless (ρ = 1, lengths in `L`, velocities in `U`, see
//! [`crate::fluid`]); so the coupling needs the cell's nodal forces `F_k = −∂E/∂X_k` in
//! units of `ρ U² L²` at positions in units of `L`. [`CellMechanics`] is that interface;
//! [`ScaledMembrane`] adapts a [`MembraneModel`] (µm, pN) to it:
//!
//! ```text
//! F*(X*) = F_phys(ℓ X*) / f,     E* = E_phys / (f ℓ)
//! ```
//!
//! with `ℓ` the solver length unit in µm and `f = ρ U² L²` the solver force unit in pN.
//! The reference nodal areas `a₀,k` (one third of the adjacent reference triangle areas,
//! units `L²`) set the material effective volumes `ΔV_k = c h a₀,k` of the DLM coupling
//! ([`super::stepper`]).

use std::sync::Mutex;

use super::precond::BlockStiffness;

use crate::membrane::model::MembraneModel;
use crate::membrane::reference::ReferenceState;
use crate::membrane::TriMesh;
use crate::real::{Real, Vec3};

/// One cell's mechanics in solver units.
pub trait CellMechanics: Send + Sync + std::fmt::Debug {
    /// Number of vertices.
    fn vertex_count(&self) -> usize;
    /// **Adds** the nodal forces `−∂E/∂X_k` (solver force units) at positions `x`.
    fn add_forces(&self, x: &[Vec3], f: &mut [Vec3]);
    /// The elastic energy at `x` (solver energy units; `+∞` if inadmissible).
    fn energy(&self, x: &[Vec3]) -> Real;
    /// The energy of each term at `x` — springs, area (local + global), volume, bending —
    /// in solver energy units, `None` for a term that is off or has no energy (level-set
    /// bending); all `None` for cells without a membrane model.
    fn energy_terms(&self, _x: &[Vec3]) -> [Option<Real>; 4] {
        [None; 4]
    }
    /// Reference nodal areas `a₀,k` (solver units), fixed (material).
    fn reference_vertex_areas(&self) -> &[Real];
    /// The triangles, when the cell is a closed triangulated surface (for area/volume
    /// monitoring); `None` for other point sets.
    fn triangles(&self) -> Option<&[[u32; 3]]> {
        None
    }
    /// The vertex pairs of the stiffness pattern (off-diagonal blocks), when [`CellMechanics::add_stiffness`] is provided.
    fn stiffness_pairs(&self) -> Option<&[[u32; 2]]> {
        None
    }
    /// **Adds** a positive semi-definite approximation of the tangent stiffness `−∂F/∂X`
    /// of the local terms at `x` to `k` (pattern of [`CellMechanics::stiffness_pairs`]);
    /// used only to precondition the implicit solid step.
    fn add_stiffness(&self, x: &[Vec3], k: &mut BlockStiffness) {
        let _ = (x, k);
    }
    /// The rigid body, when the cell is rigid ([`super::rigid`]): the coupled step then
    /// moves it by the rigid-body constraint instead of its scheme's solid step.
    fn rigid(&self) -> Option<&super::rigid::RigidBody> {
        None
    }
}

/// A [`MembraneModel`] (µm, pN) seen in solver units.
#[derive(Debug)]
pub struct ScaledMembrane {
    model: MembraneModel,
    triangles: Vec<[u32; 3]>,
    length_unit_um: Real,
    force_unit_pn: Real,
    vertex_areas: Vec<Real>,
    /// The preconditioner's block pattern and the index tables that fill it.
    pattern: StiffnessPattern,
    scratch: Mutex<(Vec<Vec3>, Vec<Vec3>)>,
}

/// The block pattern of the membrane stiffness: the mesh edges (in mesh order, so pair `e`
/// is edge `e` and spring `e`), then the second-neighbour pairs of the closed 1-rings, with
/// the tables that map each 1-ring position pair and each triangle edge to its pair index.
#[derive(Debug, Clone)]
struct StiffnessPattern {
    pairs: Vec<[u32; 2]>,
    edge_count: usize,
    /// Closed 1-rings `[v, neighbours…]` in CSR form.
    ring_start: Vec<usize>,
    ring: Vec<u32>,
    /// For each ring, the pair index of every position pair `(p < q)`, row by row.
    ring_pairs: Vec<u32>,
    ring_pair_start: Vec<usize>,
    /// Pair indices of each triangle's edges (ab, bc, ca).
    triangle_pairs: Vec<[u32; 3]>,
}

impl StiffnessPattern {
    fn new(mesh: &TriMesh) -> Self {
        use std::collections::HashMap;
        let mut pairs: Vec<[u32; 2]> = mesh.edges().to_vec();
        let edge_count = pairs.len();
        let mut index: HashMap<(u32, u32), u32> = pairs
            .iter()
            .enumerate()
            .map(|(e, &[a, b])| ((a.min(b), a.max(b)), e as u32))
            .collect();
        let triangle_pairs = mesh
            .triangles()
            .iter()
            .map(|&[a, b, c]| [(a, b), (b, c), (c, a)].map(|(p, q)| index[&(p.min(q), p.max(q))]))
            .collect();
        let mut ring_start = vec![0];
        let mut ring = Vec::new();
        let mut ring_pairs = Vec::new();
        let mut ring_pair_start = Vec::new();
        for v in 0..mesh.vertex_count() {
            ring_pair_start.push(ring_pairs.len());
            let start = ring.len();
            ring.push(v as u32);
            ring.extend(mesh.neighbours(v));
            ring_start.push(ring.len());
            let r = &ring[start..];
            for p in 0..r.len() {
                for q in (p + 1)..r.len() {
                    let key = (r[p].min(r[q]), r[p].max(r[q]));
                    let next = pairs.len() as u32;
                    let e = *index.entry(key).or_insert_with(|| {
                        pairs.push([key.0, key.1]);
                        next
                    });
                    ring_pairs.push(e);
                }
            }
        }
        StiffnessPattern {
            pairs,
            edge_count,
            ring_start,
            ring,
            ring_pairs,
            ring_pair_start,
            triangle_pairs,
        }
    }
}

impl ScaledMembrane {
    /// Wraps `model` (built on `mesh`'s topology with reference `reference`), with solver
    /// length unit `length_unit_um` (µm) and force unit `force_unit_pn` (pN).
    pub fn new(
        model: MembraneModel,
        mesh: &TriMesh,
        length_unit_um: Real,
        force_unit_pn: Real,
    ) -> Result<ScaledMembrane, crate::BuildError> {
        if !(length_unit_um.is_finite() && length_unit_um > 0.0) {
            return Err(crate::BuildError::invalid(
                "length unit",
                format!("must be positive, got {length_unit_um}"),
            ));
        }
        if !(force_unit_pn.is_finite() && force_unit_pn > 0.0) {
            return Err(crate::BuildError::invalid(
                "force unit",
                format!("must be positive, got {force_unit_pn}"),
            ));
        }
        if model.vertex_count() != mesh.vertex_count() {
            return Err(crate::BuildError::invalid(
                "membrane",
                "model and mesh have different vertex counts",
            ));
        }
        let reference: &ReferenceState = model.reference();
        let mut vertex_areas = vec![0.0; mesh.vertex_count()];
        for (t, tri) in mesh.triangles().iter().enumerate() {
            let a = reference.rest_areas[t] / 3.0 / (length_unit_um * length_unit_um);
            for &v in tri {
                vertex_areas[v as usize] += a;
            }
        }
        let n = mesh.vertex_count();
        Ok(ScaledMembrane {
            model,
            triangles: mesh.triangles().to_vec(),
            length_unit_um,
            force_unit_pn,
            vertex_areas,
            pattern: StiffnessPattern::new(mesh),
            scratch: Mutex::new((vec![Vec3::ZERO; n], vec![Vec3::ZERO; n])),
        })
    }

    /// The wrapped model.
    pub fn model(&self) -> &MembraneModel {
        &self.model
    }

    /// Solver length unit in µm.
    pub fn length_unit_um(&self) -> Real {
        self.length_unit_um
    }

    /// Solver force unit in pN.
    pub fn force_unit_pn(&self) -> Real {
        self.force_unit_pn
    }
}

impl CellMechanics for ScaledMembrane {
    fn vertex_count(&self) -> usize {
        self.model.vertex_count()
    }

    fn add_forces(&self, x: &[Vec3], f: &mut [Vec3]) {
        let mut guard = self.scratch.lock().unwrap_or_else(|e| e.into_inner());
        let (xp, fp) = &mut *guard;
        for (a, b) in xp.iter_mut().zip(x) {
            *a = *b * self.length_unit_um;
        }
        fp.iter_mut().for_each(|v| *v = Vec3::ZERO);
        self.model.add_forces(xp, fp);
        let s = 1.0 / self.force_unit_pn;
        for (a, b) in f.iter_mut().zip(fp.iter()) {
            *a += *b * s;
        }
    }

    fn energy(&self, x: &[Vec3]) -> Real {
        let mut guard = self.scratch.lock().unwrap_or_else(|e| e.into_inner());
        let (xp, _) = &mut *guard;
        for (a, b) in xp.iter_mut().zip(x) {
            *a = *b * self.length_unit_um;
        }
        self.model.energy(xp) / (self.force_unit_pn * self.length_unit_um)
    }

    fn energy_terms(&self, x: &[Vec3]) -> [Option<Real>; 4] {
        let mut guard = self.scratch.lock().unwrap_or_else(|e| e.into_inner());
        let (xp, _) = &mut *guard;
        for (a, b) in xp.iter_mut().zip(x) {
            *a = *b * self.length_unit_um;
        }
        let e = self.model.energy_breakdown(xp);
        let s = 1.0 / (self.force_unit_pn * self.length_unit_um);
        [e.springs, e.area, e.volume, e.bending].map(|t| t.map(|v| v * s))
    }

    fn reference_vertex_areas(&self) -> &[Real] {
        &self.vertex_areas
    }

    fn triangles(&self) -> Option<&[[u32; 3]]> {
        Some(&self.triangles)
    }

    fn stiffness_pairs(&self) -> Option<&[[u32; 2]]> {
        Some(&self.pattern.pairs)
    }

    /// Local area: the Gauss–Newton Hessian `(k_t/A₀,t) ∇A_t ∇A_tᵀ` per triangle.
    /// Springs: the WLC–POW tangent stiffness (exact tension, `dT/dl` by a central
    /// difference of the tension law), negative parts clamped. Bending: the Gauss–Newton
    /// Hessian of `E ≈ Σ_v 2k_c A_v H_v²` with the umbrella estimate
    /// `H_v ≈ n_v · Σ_j (x_j − x_v) / (3 l_v²)` (regular triangular lattice, `l_v` the mean
    /// edge length at `v`): `K_b = Σ_v 4 k_c A_v g_v g_vᵀ`, `g_v = ∂H_v/∂x`, positive
    /// semi-definite and supported on the closed 1-rings. Solver units `K* = (ℓ/f) K`.
    fn add_stiffness(&self, x: &[Vec3], k: &mut BlockStiffness) {
        let (lu, fu) = (self.length_unit_um, self.force_unit_pn);
        let kc = if self.model.parameters().terms.bending {
            self.model.parameters().bending_modulus / (fu * lu)
        } else {
            0.0
        };
        if kc > 0.0 {
            let mut guard = self.scratch.lock().unwrap_or_else(|e| e.into_inner());
            let normals = &mut guard.1;
            normals.iter_mut().for_each(|v| *v = Vec3::ZERO);
            for t in &self.triangles {
                let [a, b, c] = t.map(|v| x[v as usize]);
                let an = (b - a).cross(c - a);
                for &v in t {
                    normals[v as usize] += an;
                }
            }
            for v in 0..x.len() {
                let pat = &self.pattern;
                let r = &pat.ring[pat.ring_start[v]..pat.ring_start[v + 1]];
                let m = r.len() - 1;
                if m == 0 {
                    continue;
                }
                let xv = x[v];
                let mut l2 = 0.0;
                for &j in &r[1..] {
                    l2 += (x[j as usize] - xv).length_squared();
                }
                let l2 = l2 / m as Real;
                let nrm = normals[v];
                if !(nrm.length() > 0.0 && l2 > 0.0) {
                    continue;
                }
                let n = nrm.normalize();
                let nn = glam::DMat3::from_cols(n * n.x, n * n.y, n * n.z);
                let w = 4.0 * kc * self.vertex_areas[v];
                let c_nb = 1.0 / (3.0 * l2);
                let coef = |p: usize| if p == 0 { -(m as Real) * c_nb } else { c_nb };
                let mut idx = pat.ring_pair_start[v];
                for p in 0..r.len() {
                    k.diag[r[p] as usize] += nn * (w * coef(p) * coef(p));
                    for q in (p + 1)..r.len() {
                        let e = pat.ring_pairs[idx] as usize;
                        idx += 1;
                        k.off[e] += nn * (w * coef(p) * coef(q));
                    }
                }
            }
        }
        // Local area: Gauss–Newton `(k_t/A₀) ∇A_t ∇A_tᵀ`, ∂A/∂x_a = ½ n̂ × (x_c − x_b).
        let p = self.model.parameters();
        if p.terms.area && p.local_area_modulus > 0.0 {
            let kt = p.local_area_modulus;
            let rest = &self.model.reference().rest_areas;
            for (t, tri) in self.triangles.iter().enumerate() {
                let [a, b, c] = tri.map(|v| x[v as usize] * lu);
                let nrm = (b - a).cross(c - a);
                if !(nrm.length() > 0.0) {
                    continue;
                }
                let n = nrm.normalize();
                let g = [
                    0.5 * n.cross(c - b),
                    0.5 * n.cross(a - c),
                    0.5 * n.cross(b - a),
                ];
                let w = kt / rest[t] * lu / fu;
                let outer = |u: Vec3, v: Vec3| glam::DMat3::from_cols(u * v.x, u * v.y, u * v.z);
                for i in 0..3 {
                    k.diag[tri[i] as usize] += outer(g[i], g[i]) * w;
                }
                for (m, (i, j)) in [(0usize, 1usize), (1, 2), (2, 0)].into_iter().enumerate() {
                    let e = self.pattern.triangle_pairs[t][m] as usize;
                    // The stored block is K_{pairs[e][0], pairs[e][1]}.
                    let blk = if k.pairs[e][0] == tri[i] {
                        outer(g[i], g[j])
                    } else {
                        outer(g[j], g[i])
                    };
                    k.off[e] += blk * w;
                }
            }
        }
        let Some(springs) = self.model.springs() else {
            return;
        };
        let edges = &self.pattern.pairs[..self.pattern.edge_count];
        for (e, &[a, b]) in edges.iter().enumerate() {
            let d = (x[b as usize] - x[a as usize]) * lu;
            let l = d.length();
            if !(l > 0.0) {
                continue;
            }
            let t = springs.tension(e, l);
            let dl = 1e-6 * l;
            let slope = (springs.tension(e, l + dl) - springs.tension(e, l - dl)) / (2.0 * dl);
            if !(t.is_finite() && slope.is_finite()) {
                continue;
            }
            // Solver units: T* = T/f, l* = l/ℓ, slope* = slope ℓ/f.
            k.add_spring(e, d / l, t / fu, slope * lu / fu, l / lu);
        }
    }
}

/// Enclosed volume `Σ_t X_a · (X_b × X_c)/6` of a closed, outward-oriented triangulation.
pub fn enclosed_volume(triangles: &[[u32; 3]], x: &[Vec3]) -> Real {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| x[v as usize]);
            a.dot(b.cross(c))
        })
        .sum::<Real>()
        / 6.0
}

/// Surface area `Σ_t |(X_b − X_a) × (X_c − X_a)|/2`.
pub fn surface_area(triangles: &[[u32; 3]], x: &[Vec3]) -> Real {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| x[v as usize]);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum()
}

/// Shape of a closed cell from the second moments of the enclosed (uniform) solid.
///
/// With `V = ∫dV`, `c = ∫x dV / V` and `S = ∫(x − c)(x − c)ᵀ dV` (each by the divergence
/// theorem over the tetrahedra (0, a, b, c) of the triangles:
/// `∫x xᵀ dV = (det/120)(a aᵀ + b bᵀ + c cᵀ + s sᵀ)`, `s = a + b + c`, `det = a·(b × c)`),
/// the equivalent ellipsoid has `S = (V/5) diag(A², B², C²)` in its principal frame, so its
/// semi-axes are `√(5λ/V)` for the eigenvalues `λ` of `S`. The shear-plane (x–y) section
/// uses the 2×2 x–y block of `S`: its semi-axes `L ≥ B` give the Taylor deformation
/// `D = (L − B)/(L + B)` and its major axis the inclination `θ` from the x axis, in
/// (−90°, 90°].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeDescriptors {
    /// Enclosed volume.
    pub volume: Real,
    /// Centroid of the enclosed solid.
    pub centroid: Vec3,
    /// Semi-axes of the equivalent ellipsoid, decreasing.
    pub semi_axes: [Real; 3],
    /// Their unit directions.
    pub axes: [Vec3; 3],
    /// Taylor deformation of the x–y section.
    pub taylor_deformation: Real,
    /// Inclination of the x–y section's major axis from x, radians in (−π/2, π/2].
    pub inclination: Real,
}

/// The [`ShapeDescriptors`] of a closed, outward-oriented triangulation.
pub fn shape_descriptors(triangles: &[[u32; 3]], x: &[Vec3]) -> ShapeDescriptors {
    // Shift to the vertex mean first for round-off.
    let o: Vec3 = x.iter().copied().sum::<Vec3>() / x.len().max(1) as Real;
    let mut vol = 0.0;
    let mut first = Vec3::ZERO;
    let mut second = [[0.0; 3]; 3];
    for t in triangles {
        let [a, b, c] = t.map(|v| x[v as usize] - o);
        let det = a.dot(b.cross(c));
        vol += det / 6.0;
        let s = a + b + c;
        first += s * (det / 24.0);
        let (aa, bb, cc, ss) = (a.to_array(), b.to_array(), c.to_array(), s.to_array());
        for i in 0..3 {
            for j in 0..3 {
                second[i][j] +=
                    det / 120.0 * (aa[i] * aa[j] + bb[i] * bb[j] + cc[i] * cc[j] + ss[i] * ss[j]);
            }
        }
    }
    let cm = first / vol;
    let ca = cm.to_array();
    for i in 0..3 {
        for j in 0..3 {
            second[i][j] -= vol * ca[i] * ca[j];
        }
    }
    let (lam, axes) = crate::membrane::geometry::symmetric_eigen3(second);
    let semi_axes = lam.map(|l| (5.0 * l.max(0.0) / vol).sqrt());
    let (sxx, sxy, syy) = (second[0][0], second[0][1], second[1][1]);
    let disc = ((sxx - syy) * (sxx - syy) / 4.0 + sxy * sxy).sqrt();
    let l1 = ((sxx + syy) / 2.0 + disc).max(0.0).sqrt();
    let l2 = ((sxx + syy) / 2.0 - disc).max(0.0).sqrt();
    let mut inclination = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    if inclination <= -std::f64::consts::FRAC_PI_2 {
        inclination += std::f64::consts::PI;
    }
    ShapeDescriptors {
        volume: vol,
        centroid: cm + o,
        semi_axes,
        axes,
        taylor_deformation: (l1 - l2) / (l1 + l2),
        inclination,
    }
}
