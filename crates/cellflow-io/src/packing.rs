//! Packing many copies of one cell shape into a box without overlap: random sequential
//! addition with seeded, deterministic positions and orientations.
//!
//! Each new cell gets a uniformly random orientation (a uniform unit quaternion; or the
//! template's own, [`PackRequest::random_orientation`]) and a
//! uniformly random centre among those that keep every vertex at least `clearance[a]` from
//! the walls of each bounded axis `a` (the placement rule of `[[cells]]`: the delta kernel's
//! half-width). It is accepted when no vertex comes closer than the gap `g` to a vertex of
//! an already placed cell (minimum image on periodic axes). Candidates are found through
//! two uniform grids: one of cell centres (bins ≥ 2R + g, `R` the template's bounding
//! radius) that skips the vertex test for cells with no neighbour in reach, and one of
//! placed vertices (bins ≥ g) for the vertex-distance test, so an attempt costs
//! `O(vertices per cell)` whatever the number of cells. Two surfaces that cross have vertices
//! within about 1.15 mean edge lengths of each other, so the vertex test uses
//! `g = max(min_gap, 1.2 × mean edge length)`; it is a sufficient no-overlap test for
//! closed meshes of one shape.
//!
//! Units: whatever the caller uses for the template and the box (the case file: µm).
//! The random numbers come from SplitMix64 seeded with `seed`: the same request gives the
//! same packing on every machine.

use std::collections::HashMap;

use cellflow_core::{Real, Vec3};

/// What to pack.
#[derive(Debug, Clone, PartialEq)]
pub struct PackRequest {
    /// Box origin.
    pub origin: [Real; 3],
    /// Box lengths.
    pub lengths: [Real; 3],
    /// Periodic axes (the others are bounded by walls).
    pub periodic: [bool; 3],
    /// Smallest vertex distance to a wall of each bounded axis.
    pub clearance: [Real; 3],
    /// Number of cells to place.
    pub count: usize,
    /// Smallest vertex distance between different cells (≥ 0).
    pub min_gap: Real,
    /// Seed of the random numbers.
    pub seed: u64,
    /// Placement attempts allowed per cell before giving up.
    pub attempts_per_cell: usize,
    /// Random orientations (otherwise every cell keeps the template's orientation, which
    /// packs denser: random sequential addition of randomly oriented discs jams early).
    pub random_orientation: bool,
}

/// A packing: centres (of the template's centroid) and rotations.
#[derive(Debug, Clone, PartialEq)]
pub struct Packing {
    /// Cell centres.
    pub centers: Vec<Vec3>,
    /// Rotations in degrees about x, then y, then z (the `[[cells]]` convention).
    pub rotations: Vec<[Real; 3]>,
    /// Vertex positions of each placed cell.
    pub positions: Vec<Vec<Vec3>>,
    /// Attempts used in all.
    pub attempts: usize,
    /// The vertex gap enforced (`max(min_gap, 1.2 × mean edge)`).
    pub gap: Real,
}

/// Why a packing failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PackError {
    /// Not every cell found a place.
    #[error(
        "could only place {placed} of {requested} cells ({attempts} attempts): {why}; lower the \
         count or volume fraction, reduce min_gap, or enlarge the domain"
    )]
    Jammed {
        /// Cells asked for.
        requested: usize,
        /// Cells placed.
        placed: usize,
        /// Attempts made.
        attempts: usize,
        /// Why (e.g. the fractions).
        why: String,
    },
    /// The request itself is impossible.
    #[error("{0}")]
    Invalid(String),
}

/// SplitMix64.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> Real {
        (self.next_u64() >> 11) as Real / (1u64 << 53) as Real
    }
}

/// Rotation matrix rows of a uniformly random orientation, and its x-y-z Euler angles in
/// degrees (`R = R_z R_y R_x`).
fn random_rotation(rng: &mut SplitMix64) -> ([Vec3; 3], [Real; 3]) {
    // Shoemake's uniform quaternion.
    let (u1, u2, u3) = (rng.uniform(), rng.uniform(), rng.uniform());
    let tau = 2.0 * std::f64::consts::PI;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (w, x, y, z) = (
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
        b * (tau * u3).cos(),
    );
    let r = [
        Vec3::new(
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ),
        Vec3::new(
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ),
        Vec3::new(
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ),
    ];
    // R = Rz(γ) Ry(β) Rx(α): R20 = −sin β, R21 = cos β sin α, R22 = cos β cos α,
    // R10 = sin γ cos β, R00 = cos γ cos β.
    let beta = (-r[2].x).clamp(-1.0, 1.0).asin();
    let (alpha, gamma) = if beta.cos() > 1e-9 {
        (r[2].y.atan2(r[2].z), r[1].x.atan2(r[0].x))
    } else {
        // Gimbal lock: put the whole rotation about z.
        ((-r[1].z).atan2(r[1].y), 0.0)
    };
    let deg = [alpha.to_degrees(), beta.to_degrees(), gamma.to_degrees()];
    // Rebuild the matrix from the angles so that positions match the `[[cells]]` rotation
    // exactly (the case file stores the angles).
    let [ax, ay, az] = [alpha, beta, gamma];
    let (sa, ca) = ax.sin_cos();
    let (sb, cb) = ay.sin_cos();
    let (sg, cg) = az.sin_cos();
    let rows = [
        Vec3::new(cg * cb, cg * sb * sa - sg * ca, cg * sb * ca + sg * sa),
        Vec3::new(sg * cb, sg * sb * sa + cg * ca, sg * sb * ca - cg * sa),
        Vec3::new(-sb, cb * sa, cb * ca),
    ];
    (rows, deg)
}

fn key(p: Vec3, origin: [Real; 3], bin: [Real; 3], nb: [i64; 3], periodic: [bool; 3]) -> [i64; 3] {
    let q = p.to_array();
    let mut k = [0i64; 3];
    for a in 0..3 {
        let t = ((q[a] - origin[a]) / bin[a]).floor() as i64;
        k[a] = if periodic[a] { t.rem_euclid(nb[a]) } else { t };
    }
    k
}

fn bins_for(lengths: [Real; 3], side: Real, periodic: [bool; 3]) -> ([Real; 3], [i64; 3]) {
    let mut bin = [side; 3];
    let mut nb = [0i64; 3];
    for a in 0..3 {
        let n = ((lengths[a] / side).floor() as i64).max(1);
        nb[a] = n;
        if periodic[a] {
            bin[a] = lengths[a] / n as Real;
        }
    }
    (bin, nb)
}

/// Neighbour keys along one axis (each once).
fn axis_neighbours(k: i64, nb: i64, periodic: bool) -> ([i64; 3], usize) {
    let mut out = [0i64; 3];
    let mut m = 0;
    for d in [-1, 0, 1] {
        let c = if periodic {
            (k + d).rem_euclid(nb)
        } else {
            k + d
        };
        if !out[..m].contains(&c) {
            out[m] = c;
            m += 1;
        }
    }
    (out, m)
}

/// Packs `request.count` copies of `template` (vertex positions of one cell, any origin;
/// `edges` its mean edge length). The cells of `fixed` (already placed, e.g. explicit
/// `[[cells]]`) are avoided too. Deterministic in `request.seed`. Errors: an invalid
/// request, or fewer cells placed than asked within the attempts.
pub fn pack(
    template: &[Vec3],
    mean_edge: Real,
    fixed: &[Vec<Vec3>],
    request: &PackRequest,
) -> Result<Packing, PackError> {
    let r = request;
    if template.is_empty() {
        return Err(PackError::Invalid(
            "the template cell has no vertices".into(),
        ));
    }
    if !(r.min_gap.is_finite() && r.min_gap >= 0.0) {
        return Err(PackError::Invalid(format!(
            "min_gap must be finite and ≥ 0, got {}",
            r.min_gap
        )));
    }
    if !(mean_edge.is_finite() && mean_edge > 0.0) {
        return Err(PackError::Invalid(format!(
            "mean edge length must be positive, got {mean_edge}"
        )));
    }
    let c0: Vec3 = template.iter().copied().sum::<Vec3>() / template.len() as Real;
    let local: Vec<Vec3> = template.iter().map(|p| *p - c0).collect();
    let radius = local.iter().map(|p| p.length()).fold(0.0, Real::max);
    let gap = r.min_gap.max(1.2 * mean_edge);
    let gap2 = gap * gap;
    for a in 0..3 {
        if r.periodic[a] && r.lengths[a] < 2.0 * (2.0 * radius + gap) {
            // The centre grid's 27-bin search needs at least 3 bins of 2R + g; fine for
            // small boxes too, but a cell must not meet its own image.
            if r.lengths[a] < 2.0 * radius + gap {
                return Err(PackError::Invalid(format!(
                    "the periodic length {} along {} is shorter than a cell's diameter plus the gap ({})",
                    r.lengths[a],
                    ["x", "y", "z"][a],
                    2.0 * radius + gap
                )));
            }
        }
    }
    let wrap = |d: Vec3| -> Vec3 {
        let mut s = d.to_array();
        for a in 0..3 {
            if r.periodic[a] {
                let l = r.lengths[a];
                s[a] -= l * (s[a] / l).round();
            }
        }
        Vec3::from_array(s)
    };
    // Centre grid (bins ≥ 2R + g) and vertex grid (bins ≥ g).
    let (cbin, cnb) = bins_for(r.lengths, 2.0 * radius + gap, r.periodic);
    let (vbin, vnb) = bins_for(r.lengths, gap, r.periodic);
    let mut centres: HashMap<[i64; 3], Vec<Vec3>> = HashMap::new();
    let mut verts: HashMap<[i64; 3], Vec<Vec3>> = HashMap::new();
    let add = |x: &[Vec3],
               c: Vec3,
               centres: &mut HashMap<[i64; 3], Vec<Vec3>>,
               verts: &mut HashMap<[i64; 3], Vec<Vec3>>| {
        centres
            .entry(key(c, r.origin, cbin, cnb, r.periodic))
            .or_default()
            .push(c);
        for p in x {
            verts
                .entry(key(*p, r.origin, vbin, vnb, r.periodic))
                .or_default()
                .push(*p);
        }
    };
    let mut has_fixed_far = false;
    for x in fixed {
        if x.is_empty() {
            continue;
        }
        let c = x.iter().copied().sum::<Vec3>() / x.len() as Real;
        let rf = x.iter().map(|p| (*p - c).length()).fold(0.0, Real::max);
        if rf > radius {
            // A larger fixed cell: the centre-grid shortcut would miss it.
            has_fixed_far = true;
        }
        add(x, c, &mut centres, &mut verts);
    }
    let mut rng = SplitMix64(r.seed);
    let mut out = Packing {
        centers: Vec::with_capacity(r.count),
        rotations: Vec::with_capacity(r.count),
        positions: Vec::with_capacity(r.count),
        attempts: 0,
        gap,
    };
    let mut cand = vec![Vec3::ZERO; local.len()];
    let mut no_room = 0usize;
    for _ in 0..r.count {
        let mut placed = false;
        for _ in 0..r.attempts_per_cell.max(1) {
            out.attempts += 1;
            let (rows, deg) = if r.random_orientation {
                random_rotation(&mut rng)
            } else {
                ([Vec3::X, Vec3::Y, Vec3::Z], [0.0; 3])
            };
            let mut lo = [Real::INFINITY; 3];
            let mut hi = [Real::NEG_INFINITY; 3];
            for (q, p) in cand.iter_mut().zip(&local) {
                *q = Vec3::new(rows[0].dot(*p), rows[1].dot(*p), rows[2].dot(*p));
                for a in 0..3 {
                    lo[a] = lo[a].min(q[a]);
                    hi[a] = hi[a].max(q[a]);
                }
            }
            let mut c = [0.0; 3];
            let mut fits = true;
            for a in 0..3 {
                let u = rng.uniform();
                if r.periodic[a] {
                    c[a] = r.origin[a] + u * r.lengths[a];
                } else {
                    let a0 = r.origin[a] + r.clearance[a] - lo[a];
                    let a1 = r.origin[a] + r.lengths[a] - r.clearance[a] - hi[a];
                    if a1 < a0 {
                        fits = false;
                    }
                    c[a] = a0 + u * (a1 - a0);
                }
            }
            if !fits {
                no_room += 1;
                continue;
            }
            let c = Vec3::from_array(c);
            for q in cand.iter_mut() {
                *q += c;
            }
            // Any placed cell within reach of the bounding sphere?
            let near =
                has_fixed_far || centre_near(&centres, c, r, cbin, cnb, 2.0 * radius + gap, &wrap);
            if near && !vertices_clear(&cand, &verts, r, vbin, vnb, gap2, &wrap) {
                continue;
            }
            add(&cand, c, &mut centres, &mut verts);
            out.centers.push(c);
            out.rotations.push(deg);
            out.positions.push(cand.clone());
            placed = true;
            break;
        }
        if !placed {
            let why = if no_room == out.attempts {
                "the cell does not fit between the walls with the kernel clearance".to_string()
            } else {
                "no free place found (jammed)".to_string()
            };
            return Err(PackError::Jammed {
                requested: r.count,
                placed: out.centers.len(),
                attempts: out.attempts,
                why,
            });
        }
    }
    Ok(out)
}

fn centre_near(
    centres: &HashMap<[i64; 3], Vec<Vec3>>,
    c: Vec3,
    r: &PackRequest,
    cbin: [Real; 3],
    cnb: [i64; 3],
    reach: Real,
    wrap: &dyn Fn(Vec3) -> Vec3,
) -> bool {
    let ck = key(c, r.origin, cbin, cnb, r.periodic);
    let (xs, mx) = axis_neighbours(ck[0], cnb[0], r.periodic[0]);
    let (ys, my) = axis_neighbours(ck[1], cnb[1], r.periodic[1]);
    let (zs, mz) = axis_neighbours(ck[2], cnb[2], r.periodic[2]);
    for &z in &zs[..mz] {
        for &y in &ys[..my] {
            for &x in &xs[..mx] {
                if let Some(list) = centres.get(&[x, y, z]) {
                    if list.iter().any(|o| wrap(*o - c).length() < reach) {
                        return true;
                    }
                }
            }
        }
    }
    false
}

fn vertices_clear(
    cand: &[Vec3],
    verts: &HashMap<[i64; 3], Vec<Vec3>>,
    r: &PackRequest,
    vbin: [Real; 3],
    vnb: [i64; 3],
    gap2: Real,
    wrap: &dyn Fn(Vec3) -> Vec3,
) -> bool {
    for p in cand {
        let k = key(*p, r.origin, vbin, vnb, r.periodic);
        let (xs, mx) = axis_neighbours(k[0], vnb[0], r.periodic[0]);
        let (ys, my) = axis_neighbours(k[1], vnb[1], r.periodic[1]);
        let (zs, mz) = axis_neighbours(k[2], vnb[2], r.periodic[2]);
        for &z in &zs[..mz] {
            for &y in &ys[..my] {
                for &x in &xs[..mx] {
                    if let Some(list) = verts.get(&[x, y, z]) {
                        if list.iter().any(|q| wrap(*q - *p).length_squared() < gap2) {
                            return false;
                        }
                    }
                }
            }
        }
    }
    true
}

/// Smallest vertex distance between different cells (minimum image on periodic axes),
/// by a vertex grid of bin `≥ reach`; `+∞` if no two cells come within `reach`.
pub fn min_cell_distance(
    cells: &[Vec<Vec3>],
    origin: [Real; 3],
    lengths: [Real; 3],
    periodic: [bool; 3],
    reach: Real,
) -> Real {
    let (bin, nb) = bins_for(lengths, reach, periodic);
    let mut grid: HashMap<[i64; 3], Vec<(usize, Vec3)>> = HashMap::new();
    for (c, x) in cells.iter().enumerate() {
        for p in x {
            grid.entry(key(*p, origin, bin, nb, periodic))
                .or_default()
                .push((c, *p));
        }
    }
    let wrap = |d: Vec3| -> Vec3 {
        let mut s = d.to_array();
        for a in 0..3 {
            if periodic[a] {
                s[a] -= lengths[a] * (s[a] / lengths[a]).round();
            }
        }
        Vec3::from_array(s)
    };
    let mut best = Real::INFINITY;
    for (c, x) in cells.iter().enumerate() {
        for p in x {
            let k = key(*p, origin, bin, nb, periodic);
            let (xs, mx) = axis_neighbours(k[0], nb[0], periodic[0]);
            let (ys, my) = axis_neighbours(k[1], nb[1], periodic[1]);
            let (zs, mz) = axis_neighbours(k[2], nb[2], periodic[2]);
            for &z in &zs[..mz] {
                for &y in &ys[..my] {
                    for &xx in &xs[..mx] {
                        if let Some(list) = grid.get(&[xx, y, z]) {
                            for (d, q) in list {
                                if *d != c {
                                    let s = wrap(*q - *p).length();
                                    if s < reach {
                                        best = best.min(s);
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    best
}
