//! Direct solver for `(a I + b L) x = r` by exact diagonalisation.
//!
//! `L = L_x + L_y + L_z` is a sum of 1D second differences (see [`crate::ops::axis`]), so
//! it is diagonalised by the tensor product of the 1D eigenbases:
//!
//! | axis kind | transform | eigenvalue of mode `k` (`×h²`) |
//! |---|---|---|
//! | `Periodic` | real DFT (realfft), packed half-complex | `−4 sin²(πk/m)` |
//! | `NeumannCell` | DCT-II / DCT-III (rustdct) | `−4 sin²(πk/(2m))` |
//! | `DirichletNode` | DST-I (rustdct) | `−4 sin²(π(k+1)/(2(m+1)))` |
//! | `DirichletCell` | dense eigenbasis `D Q` (below) | eigenvalues of `S` |
//!
//! If one axis is bounded, it is not transformed: after transforming the others, each
//! line along it is the tridiagonal system `((a + b μ) I + b L_t) x̂ = r̂` with
//! `μ = Σ_{a≠t} λ_a`, solved by the Thomas algorithm (diagonally dominant for Helmholtz,
//! weakly so for Poisson). This is the fast path for the paper's walls-in-y channel:
//! two FFTs and one tridiagonal solve per line, O(N log N).
//!
//! The `DirichletCell` closure (quadratic wall ghost) is not symmetric, but with
//! `D = diag(2/√3, 1, …, 1, 2/√3)` the matrix `S = D⁻¹ (h² L) D` is symmetric tridiagonal.
//! Its eigen-decomposition `S = Q Λ Qᵀ` (implicit QL, computed once) gives the transform
//! pair `x̂ = Qᵀ D⁻¹ x`, `x = D Q x̂` — used only when such an axis is not the line axis.
//!
//! Singular case: `a = 0` with every axis periodic or Neumann. The mean of `r` is removed
//! and the zero mode of the solution is set to zero, so the solution has zero mean.
//!
//! Everything (plans, eigenvalues, work array, per-thread line buffers) is allocated in
//! [`DirectSolver::new`]; [`EllipticSolver::solve`] does not allocate (unless it is called
//! from a larger rayon pool than the one it was built in, once).

use std::sync::{Arc, Mutex};

use rayon::prelude::*;
use realfft::num_complex::Complex;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustdct::{Dst1, TransformType2And3};

use super::{EllipticSolver, SolveStats};
use crate::error::{BuildError, SolveError};
use crate::ops::axis::{AxisKind, AxisOperator, OperatorSpec};
use crate::real::Real;

enum Transform {
    Identity,
    Fft {
        fwd: Arc<dyn RealToComplex<Real>>,
        inv: Arc<dyn ComplexToReal<Real>>,
    },
    Dct2(Arc<dyn TransformType2And3<Real>>),
    Dst1(Arc<dyn Dst1<Real>>),
    Dense {
        /// Row-major `m × m`: `x̂ = fwd · x`.
        fwd: Vec<Real>,
        /// Row-major `m × m`: `x = inv · x̂`.
        inv: Vec<Real>,
    },
}

struct AxisPlan {
    transform: Transform,
    /// Eigenvalue of each mode in transform order (already divided by `h²`).
    eig: Vec<Real>,
    /// `inverse(forward(x)) = scale · x`.
    scale: Real,
}

/// Lines solved together by the line solve (SIMD lanes; 8 doubles = one 64-byte cache line).
const BLOCK: usize = 8;
/// Lines gathered together for the transforms along y and z: 32 neighbouring x-lines touch
/// four cache lines per memory page, which keeps TLB misses low for the large z stride.
const TBLOCK: usize = 32;

struct Worker {
    block: Vec<Real>,
    tblock: Vec<Real>,
    /// y–z slab of [`BLOCK`] x-lines (fused path when the line axis is y), and a z-line.
    slab: Vec<Real>,
    zline: Vec<Real>,
    tmp: Vec<Real>,
    cplx: Vec<Complex<Real>>,
    cscratch: Vec<Complex<Real>>,
    rscratch: Vec<Real>,
}

impl Worker {
    fn new(m: usize, clen: usize, cs: usize, rs: usize) -> Self {
        Worker {
            block: vec![0.0; m * BLOCK],
            tblock: vec![0.0; m * TBLOCK],
            slab: vec![],
            zline: vec![],
            tmp: vec![0.0; m * BLOCK],
            cplx: vec![Complex::new(0.0, 0.0); clen],
            cscratch: vec![Complex::new(0.0, 0.0); cs],
            rscratch: vec![0.0; rs],
        }
    }
}

/// The FFT / DCT / DST direct solver. See the module documentation.
pub struct DirectSolver {
    spec: OperatorSpec,
    plans: Vec<AxisPlan>,
    line_axis: Option<usize>,
    total_scale: Real,
    work: Vec<Real>,
    workers: Vec<Mutex<Worker>>,
    worker_dims: (usize, usize, usize, usize),
    /// Partial sums of the gauge-fixing mean, one per fixed chunk (deterministic for any
    /// thread count and schedule).
    partials: Vec<Real>,
}

/// Chunk length of the deterministic parallel mean.
const MEAN_CHUNK: usize = 4096;

/// Removes the mean of `work`: partial sums over fixed chunks, added in order, so the
/// result does not depend on how rayon schedules the chunks (a plain `par_iter().sum()`
/// does, and made two runs of the same case differ in the last bits).
fn remove_mean(work: &mut [Real], partials: &mut [Real]) {
    let n = work.len();
    let parts = &mut partials[..n.div_ceil(MEAN_CHUNK)];
    parts
        .par_iter_mut()
        .zip(work.par_chunks(MEAN_CHUNK))
        .for_each(|(p, c)| *p = c.iter().sum());
    let mean = parts.iter().sum::<Real>() / n as Real;
    work.par_iter_mut().for_each(|w| *w -= mean);
}

impl std::fmt::Debug for DirectSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DirectSolver")
            .field("spec", &self.spec)
            .field("line_axis", &self.line_axis)
            .finish()
    }
}

#[derive(Clone, Copy)]
struct SyncPtr(*mut Real);
// SAFETY: the pointer is only used to access disjoint lines of one array from different
// threads inside `for_each_block`, which guarantees the disjointness.
unsafe impl Send for SyncPtr {}
unsafe impl Sync for SyncPtr {}

impl DirectSolver {
    /// Plans the transforms for `spec`.
    pub fn new(spec: OperatorSpec) -> Result<DirectSolver, BuildError> {
        let dims = spec.dims();
        if dims.contains(&0) {
            return Err(BuildError::invalid(
                "direct solver",
                "an axis has no unknowns",
            ));
        }
        // Line axis: prefer a DirichletCell axis (it has no fast transform), else any
        // bounded axis, the last one found.
        let line_axis = (0..3)
            .rev()
            .find(|&a| spec.axes[a].kind == AxisKind::DirichletCell)
            .or_else(|| {
                (0..3)
                    .rev()
                    .find(|&a| spec.axes[a].kind != AxisKind::Periodic)
            });
        let mut rplanner = RealFftPlanner::<Real>::new();
        let mut dplanner = rustdct::DctPlanner::<Real>::new();
        let mut plans = Vec::with_capacity(3);
        let (mut clen, mut cs, mut rs) = (1, 1, 1);
        for a in 0..3 {
            let op = spec.axes[a];
            let plan = if Some(a) == line_axis {
                AxisPlan {
                    transform: Transform::Identity,
                    eig: vec![0.0; op.m],
                    scale: 1.0,
                }
            } else {
                plan_axis(op, &mut rplanner, &mut dplanner)?
            };
            match &plan.transform {
                Transform::Fft { fwd, inv } => {
                    clen = clen.max(op.m / 2 + 1);
                    cs = cs.max(fwd.get_scratch_len()).max(inv.get_scratch_len());
                }
                Transform::Dct2(t) => rs = rs.max(t.get_scratch_len()),
                Transform::Dst1(t) => rs = rs.max(t.get_scratch_len()),
                _ => {}
            }
            plans.push(plan);
        }
        let mmax = dims.iter().copied().max().unwrap_or(1);
        let nthreads = rayon::current_num_threads().max(1);
        let workers = (0..nthreads)
            .map(|_| Mutex::new(Worker::new(mmax, clen, cs, rs)))
            .collect();
        let mut solver = DirectSolver {
            spec,
            total_scale: 1.0,
            plans,
            line_axis,
            work: vec![0.0; spec.len()],
            partials: vec![0.0; spec.len().div_ceil(MEAN_CHUNK)],
            workers,
            worker_dims: (mmax, clen, cs, rs),
        };
        for a in 0..3 {
            solver.plans[a].scale = solver.measure_scale(a);
        }
        solver.ensure_workers();
        solver.total_scale = solver.plans.iter().map(|p| p.scale).product();
        Ok(solver)
    }

    /// Which axis (if any) is solved by tridiagonal line solves instead of a transform.
    pub fn line_axis(&self) -> Option<usize> {
        self.line_axis
    }

    fn measure_scale(&self, a: usize) -> Real {
        let m = self.spec.axes[a].m;
        let mut w = self.workers[0].lock().unwrap_or_else(|e| e.into_inner());
        let x: Vec<Real> = (0..m).map(|i| 1.0 + ((i * 7919) % 13) as Real).collect();
        let mut y = x.clone();
        forward(&self.plans[a], m, &mut y, &mut w);
        inverse(&self.plans[a], m, &mut y, &mut w);
        let num: Real = y.iter().zip(&x).map(|(y, x)| y * x).sum();
        let den: Real = x.iter().map(|x| x * x).sum();
        num / den
    }

    /// Applies `f(worker, nb, idx0)` to every block of up to [`BLOCK`] neighbouring lines
    /// along `axis`, in parallel. The block is gathered into `worker.block` with layout
    /// `[r * BLOCK + b]` (element `r` of line `b`); line `b` has the indices `idx0` advanced
    /// by `b` along the block axis (y for lines along x, else x). Gathering neighbouring lines
    /// together makes every memory access use a full cache line (a power-of-two stride would
    /// otherwise thrash the cache) and lets the line solve run across lines in SIMD lanes.
    fn for_each_block(
        work: &mut [Real],
        dims: [usize; 3],
        axis: usize,
        workers: &[Mutex<Worker>],
        f: &(dyn Fn(&mut Worker, usize, [usize; 3]) + Sync),
    ) {
        let [mx, my, mz] = dims;
        let m = dims[axis];
        let len = work.len();
        // (element stride, line stride, block-axis extent, outer extent)
        let (stride, bstride, bext, outer) = match axis {
            0 => (1, mx, my, mz),
            1 => (mx, 1, mx, mz),
            _ => (mx * my, 1, mx, my),
        };
        let nblocks = bext.div_ceil(BLOCK);
        let ptr = SyncPtr(work.as_mut_ptr());
        (0..nblocks * outer).into_par_iter().for_each(move |task| {
            let p = ptr;
            let (ib, o) = (task % nblocks, task / nblocks);
            let b0 = ib * BLOCK;
            let nb = BLOCK.min(bext - b0);
            let (base, idx0) = match axis {
                0 => (mx * (b0 + my * o), [0, b0, o]),
                1 => (b0 + mx * my * o, [b0, 0, o]),
                _ => (b0 + mx * o, [b0, o, 0]),
            };
            debug_assert!(base + stride * (m - 1) + bstride * (nb - 1) < len);
            let t = rayon::current_thread_index().unwrap_or(0) % workers.len();
            let mut guard = workers[t].lock().unwrap_or_else(|e| e.into_inner());
            let w = &mut *guard;
            for r in 0..m {
                for b in 0..nb {
                    // SAFETY: tasks address disjoint sets of lines (distinct (block, outer)
                    // pairs), all inside `work` (checked above); no other access is live.
                    w.block[r * BLOCK + b] = unsafe { *p.0.add(base + stride * r + bstride * b) };
                }
                for b in nb..BLOCK {
                    w.block[r * BLOCK + b] = w.block[r * BLOCK];
                }
            }
            f(w, nb, idx0);
            for r in 0..m {
                for b in 0..nb {
                    // SAFETY: as above.
                    unsafe { *p.0.add(base + stride * r + bstride * b) = w.block[r * BLOCK + b] };
                }
            }
        });
    }

    /// Applies the forward or inverse 1D transform of `plan` to every line along `axis`.
    /// Lines along x are contiguous and are transformed where they lie; lines along y and z
    /// are gathered [`TBLOCK`] at a time into `worker.block` (line-major), transformed there,
    /// and scattered back, so every memory access uses a whole cache line.
    fn transform_axis(
        work: &mut [Real],
        dims: [usize; 3],
        axis: usize,
        workers: &[Mutex<Worker>],
        plan: &AxisPlan,
        fwd: bool,
    ) {
        let [mx, my, _] = dims;
        let m = dims[axis];
        let apply = |line: &mut [Real], w: &mut Worker| {
            if fwd {
                forward(plan, m, line, w);
            } else {
                inverse(plan, m, line, w);
            }
        };
        if axis == 0 {
            work.par_chunks_mut(mx * BLOCK.min(my)).for_each(|rows| {
                let t = rayon::current_thread_index().unwrap_or(0) % workers.len();
                let mut guard = workers[t].lock().unwrap_or_else(|e| e.into_inner());
                for line in rows.chunks_mut(mx) {
                    apply(line, &mut guard);
                }
            });
            return;
        }
        let len = work.len();
        let (stride, outer) = if axis == 1 {
            (mx, dims[2])
        } else {
            (mx * my, my)
        };
        let nblocks = mx.div_ceil(TBLOCK);
        let ptr = SyncPtr(work.as_mut_ptr());
        (0..nblocks * outer).into_par_iter().for_each(move |task| {
            let p = ptr;
            let (ib, o) = (task % nblocks, task / nblocks);
            let b0 = ib * TBLOCK;
            let nb = TBLOCK.min(mx - b0);
            let base = b0 + if axis == 1 { mx * my * o } else { mx * o };
            debug_assert!(base + stride * (m - 1) + nb <= len);
            let t = rayon::current_thread_index().unwrap_or(0) % workers.len();
            let mut guard = workers[t].lock().unwrap_or_else(|e| e.into_inner());
            let w = &mut *guard;
            let mut block = std::mem::take(&mut w.tblock);
            for r in 0..m {
                // SAFETY: tasks address disjoint sets of lines (distinct (block, outer)
                // pairs), all inside `work` (checked above); no other access is live.
                let src = unsafe { std::slice::from_raw_parts(p.0.add(base + stride * r), nb) };
                for (b, v) in src.iter().enumerate() {
                    block[b * m + r] = *v;
                }
            }
            for line in block[..nb * m].chunks_mut(m) {
                apply(line, w);
            }
            for r in 0..m {
                // SAFETY: as above.
                let dst = unsafe { std::slice::from_raw_parts_mut(p.0.add(base + stride * r), nb) };
                for (b, v) in dst.iter_mut().enumerate() {
                    *v = block[b * m + r];
                }
            }
            w.tblock = block;
        });
    }

    /// Forward and inverse transforms along every transformed axis of `data` (length
    /// `spec().len()`), without the solve: the raw transform cost, for benchmarks. `data` is
    /// returned scaled by the transform normalisation.
    pub fn transform_round_trip(&mut self, data: &mut [Real]) {
        self.ensure_workers();
        let dims = self.spec.dims();
        let plans = &self.plans;
        for ax in 0..3 {
            if !matches!(plans[ax].transform, Transform::Identity) {
                Self::transform_axis(data, dims, ax, &self.workers, &plans[ax], true);
            }
        }
        for ax in 0..3 {
            if !matches!(plans[ax].transform, Transform::Identity) {
                Self::transform_axis(data, dims, ax, &self.workers, &plans[ax], false);
            }
        }
    }

    fn ensure_workers(&mut self) {
        let n = rayon::current_num_threads();
        if n > self.workers.len() {
            let (m, c, cs, rs) = self.worker_dims;
            while self.workers.len() < n {
                self.workers.push(Mutex::new(Worker::new(m, c, cs, rs)));
            }
        }
        if self.line_axis == Some(1) {
            let [_, my, mz] = self.spec.dims();
            for w in &self.workers {
                let mut w = w.lock().unwrap_or_else(|e| e.into_inner());
                if w.slab.len() < BLOCK * my * mz {
                    w.slab = vec![0.0; BLOCK * my * mz];
                    w.zline = vec![0.0; BLOCK * mz];
                }
            }
        }
    }

    /// The fused y–z pass used when the line axis is y: for each block of [`BLOCK`]
    /// neighbouring x-indices, the whole y–z slab is gathered once (8 contiguous values per
    /// (j, k)), transformed along z, line-solved along y for every k with the 8 lines in
    /// SIMD lanes, transformed back along z, and scattered: two memory passes instead of six.
    #[allow(clippy::too_many_arguments)]
    fn slab_yz(
        work: &mut [Real],
        dims: [usize; 3],
        workers: &[Mutex<Worker>],
        plans: &[AxisPlan],
        op: AxisOperator,
        a: Real,
        b: Real,
        inv_scale: Real,
        singular: bool,
    ) {
        let [mx, my, mz] = dims;
        let nblocks = mx.div_ceil(BLOCK);
        let len = work.len();
        let ptr = SyncPtr(work.as_mut_ptr());
        let zplan = &plans[2];
        let ztrans = !matches!(zplan.transform, Transform::Identity);
        let (ex, ez) = (&plans[0].eig, &plans[2].eig);
        (0..nblocks).into_par_iter().for_each(move |ib| {
            let p = ptr;
            let i0 = ib * BLOCK;
            let nb = BLOCK.min(mx - i0);
            let t = rayon::current_thread_index().unwrap_or(0) % workers.len();
            let mut guard = workers[t].lock().unwrap_or_else(|e| e.into_inner());
            let w = &mut *guard;
            let mut slab = std::mem::take(&mut w.slab);
            let mut zl = std::mem::take(&mut w.zline);
            debug_assert!(i0 + nb - 1 + mx * (my - 1 + my * (mz - 1)) < len);
            for k in 0..mz {
                for j in 0..my {
                    let src = i0 + mx * (j + my * k);
                    let dst = (k * my + j) * BLOCK;
                    for l in 0..BLOCK {
                        // SAFETY: each task reads and writes only the x-indices
                        // i0..i0+nb of every (j, k), disjoint between tasks, inside `work`.
                        slab[dst + l] = unsafe { *p.0.add(src + l.min(nb - 1)) };
                    }
                }
            }
            // z-lines of all lanes of one j are gathered together (one cache line per k),
            // transformed one after another, and written back.
            let zpass = |slab: &mut [Real], zl: &mut [Real], w: &mut Worker, fwd: bool| {
                for j in 0..my {
                    for k in 0..mz {
                        let src = (k * my + j) * BLOCK;
                        for l in 0..nb {
                            zl[l * mz + k] = slab[src + l];
                        }
                    }
                    for line in zl[..nb * mz].chunks_mut(mz) {
                        if fwd {
                            forward(zplan, mz, line, w);
                        } else {
                            inverse(zplan, mz, line, w);
                        }
                    }
                    for k in 0..mz {
                        let dst = (k * my + j) * BLOCK;
                        for l in 0..nb {
                            slab[dst + l] = zl[l * mz + k];
                        }
                    }
                }
            };
            if ztrans {
                zpass(&mut slab, &mut zl, w, true);
            }
            let mut shift = [0.0; BLOCK];
            let mut pin = [false; BLOCK];
            for k in 0..mz {
                for l in 0..BLOCK {
                    let i = i0 + l.min(nb - 1);
                    shift[l] = a + b * (ex[i] + ez[k]);
                    pin[l] = singular && i == 0 && k == 0;
                }
                let rows = &mut slab[k * my * BLOCK..(k + 1) * my * BLOCK];
                thomas_lanes(
                    op,
                    &shift,
                    b,
                    inv_scale,
                    &pin,
                    rows,
                    &mut w.tmp[..my * BLOCK],
                );
            }
            if ztrans {
                zpass(&mut slab, &mut zl, w, false);
            }
            for k in 0..mz {
                for j in 0..my {
                    let dst = i0 + mx * (j + my * k);
                    let src = (k * my + j) * BLOCK;
                    for l in 0..nb {
                        // SAFETY: as above.
                        unsafe { *p.0.add(dst + l) = slab[src + l] };
                    }
                }
            }
            w.slab = slab;
            w.zline = zl;
        });
    }
}

fn plan_axis(
    op: AxisOperator,
    rplanner: &mut RealFftPlanner<Real>,
    dplanner: &mut rustdct::DctPlanner<Real>,
) -> Result<AxisPlan, BuildError> {
    let m = op.m;
    let h2 = op.h * op.h;
    let eig_closed = |perm: &dyn Fn(usize) -> usize| -> Vec<Real> {
        (0..m)
            .map(|p| op.eigenvalue(perm(p)).unwrap_or(0.0))
            .collect()
    };
    Ok(match op.kind {
        AxisKind::Periodic if m == 1 => AxisPlan {
            transform: Transform::Identity,
            eig: vec![0.0],
            scale: 1.0,
        },
        AxisKind::Periodic => AxisPlan {
            transform: Transform::Fft {
                fwd: rplanner.plan_fft_forward(m),
                inv: rplanner.plan_fft_inverse(m),
            },
            // Packed layout: p = 0 → k = 0; p = 2k−1, 2k → mode k; p = m−1 (m even) → m/2.
            eig: eig_closed(&|p| p.div_ceil(2)),
            scale: 1.0,
        },
        AxisKind::NeumannCell => AxisPlan {
            transform: Transform::Dct2(dplanner.plan_dct2(m)),
            eig: eig_closed(&|p| p),
            scale: 1.0,
        },
        AxisKind::DirichletNode => AxisPlan {
            transform: Transform::Dst1(dplanner.plan_dst1(m)),
            eig: eig_closed(&|p| p),
            scale: 1.0,
        },
        AxisKind::DirichletCell => {
            // S = D⁻¹ A D, A = h² L_a, symmetric tridiagonal.
            let d = |r: usize| {
                if r == 0 || r == m - 1 {
                    2.0 / 3.0_f64.sqrt()
                } else {
                    1.0
                }
            };
            let mut diag = vec![0.0; m];
            let mut off = vec![0.0; m];
            for r in 0..m {
                let (_, dd, up) = op.row(r);
                diag[r] = dd;
                if r + 1 < m {
                    off[r] = up * d(r + 1) / d(r);
                }
            }
            let (vals, q) = symmetric_tridiagonal_eigen(&diag, &off[..m - 1])
                .map_err(|e| BuildError::invalid("direct solver (DirichletCell eigenbasis)", e))?;
            // fwd = Qᵀ D⁻¹, inv = D Q ; q is column-major: q[r + m c] = Q[r][c].
            let mut fwd = vec![0.0; m * m];
            let mut inv = vec![0.0; m * m];
            for c in 0..m {
                for r in 0..m {
                    fwd[c * m + r] = q[r + m * c] / d(r);
                    inv[r * m + c] = d(r) * q[r + m * c];
                }
            }
            AxisPlan {
                transform: Transform::Dense { fwd, inv },
                eig: vals.iter().map(|v| v / h2).collect(),
                scale: 1.0,
            }
        }
    })
}

/// Forward transform of one contiguous line (`line.len() == m`) in place.
fn forward(plan: &AxisPlan, m: usize, line: &mut [Real], w: &mut Worker) {
    let Worker {
        tmp,
        cplx,
        cscratch,
        rscratch,
        ..
    } = w;
    match &plan.transform {
        Transform::Identity => {}
        Transform::Fft { fwd, .. } => {
            let out = &mut cplx[..m / 2 + 1];
            // realfft only errors on wrong lengths, which `new` rules out.
            let _ = fwd.process_with_scratch(line, out, &mut cscratch[..fwd.get_scratch_len()]);
            line[0] = out[0].re;
            for k in 1..=(m - 1) / 2 {
                line[2 * k - 1] = out[k].re;
                line[2 * k] = out[k].im;
            }
            if m % 2 == 0 {
                line[m - 1] = out[m / 2].re;
            }
        }
        Transform::Dct2(t) => {
            t.process_dct2_with_scratch(line, &mut rscratch[..t.get_scratch_len()])
        }
        Transform::Dst1(t) => {
            t.process_dst1_with_scratch(line, &mut rscratch[..t.get_scratch_len()])
        }
        Transform::Dense { fwd, .. } => dense_apply(fwd, m, line, &mut tmp[..m]),
    }
}

/// Inverse transform of one contiguous line in place.
fn inverse(plan: &AxisPlan, m: usize, line: &mut [Real], w: &mut Worker) {
    let Worker {
        tmp,
        cplx,
        cscratch,
        rscratch,
        ..
    } = w;
    match &plan.transform {
        Transform::Identity => {}
        Transform::Fft { inv, .. } => {
            let inp = &mut cplx[..m / 2 + 1];
            inp[0] = Complex::new(line[0], 0.0);
            for k in 1..=(m - 1) / 2 {
                inp[k] = Complex::new(line[2 * k - 1], line[2 * k]);
            }
            if m % 2 == 0 {
                inp[m / 2] = Complex::new(line[m - 1], 0.0);
            }
            let _ = inv.process_with_scratch(inp, line, &mut cscratch[..inv.get_scratch_len()]);
        }
        Transform::Dct2(t) => {
            t.process_dct3_with_scratch(line, &mut rscratch[..t.get_scratch_len()])
        }
        Transform::Dst1(t) => {
            t.process_dst1_with_scratch(line, &mut rscratch[..t.get_scratch_len()])
        }
        Transform::Dense { inv, .. } => dense_apply(inv, m, line, &mut tmp[..m]),
    }
}

fn dense_apply(mat: &[Real], m: usize, line: &mut [Real], tmp: &mut [Real]) {
    for (r, t) in tmp.iter_mut().enumerate() {
        let row = &mat[r * m..(r + 1) * m];
        *t = row.iter().zip(line.iter()).map(|(a, b)| a * b).sum();
    }
    line.copy_from_slice(tmp);
}

/// Eigen-decomposition of the symmetric tridiagonal matrix with diagonal `d` and
/// off-diagonal `e` (`e[i]` couples `i` and `i+1`) by the implicit QL algorithm with
/// Wilkinson shifts (EISPACK `tql2`). Returns eigenvalues and the column-major orthonormal
/// eigenvector matrix (`q[r + m c]` = component `r` of eigenvector `c`).
pub fn symmetric_tridiagonal_eigen(
    d: &[Real],
    e: &[Real],
) -> Result<(Vec<Real>, Vec<Real>), String> {
    let n = d.len();
    let mut d = d.to_vec();
    let mut e: Vec<Real> = e.iter().copied().chain(std::iter::once(0.0)).collect();
    e.truncate(n);
    let mut z = vec![0.0; n * n];
    for i in 0..n {
        z[i + n * i] = 1.0;
    }
    for l in 0..n {
        let mut iter = 0;
        loop {
            let mut mm = l;
            while mm + 1 < n {
                let dd = d[mm].abs() + d[mm + 1].abs();
                if e[mm].abs() <= Real::EPSILON * dd {
                    break;
                }
                mm += 1;
            }
            if mm == l {
                break;
            }
            iter += 1;
            if iter > 60 {
                return Err("QL iteration did not converge".into());
            }
            let mut g = (d[l + 1] - d[l]) / (2.0 * e[l]);
            let mut r = g.hypot(1.0);
            g = d[mm] - d[l] + e[l] / (g + r.copysign(g));
            let (mut s, mut c, mut p) = (1.0, 1.0, 0.0);
            let mut i = mm;
            let mut early = false;
            while i > l {
                i -= 1;
                let f = s * e[i];
                let b = c * e[i];
                r = f.hypot(g);
                e[i + 1] = r;
                if r == 0.0 {
                    d[i + 1] -= p;
                    e[mm] = 0.0;
                    early = true;
                    break;
                }
                s = f / r;
                c = g / r;
                g = d[i + 1] - p;
                r = (d[i] - g) * s + 2.0 * c * b;
                p = s * r;
                d[i + 1] = g + p;
                g = c * r - b;
                for k in 0..n {
                    let zf = z[k + n * (i + 1)];
                    z[k + n * (i + 1)] = s * z[k + n * i] + c * zf;
                    z[k + n * i] = c * z[k + n * i] - s * zf;
                }
            }
            if early {
                continue;
            }
            d[l] -= p;
            e[l] = g;
            e[mm] = 0.0;
        }
    }
    Ok((d, z))
}

impl EllipticSolver for DirectSolver {
    fn spec(&self) -> &OperatorSpec {
        &self.spec
    }

    fn solve(
        &mut self,
        a: Real,
        b: Real,
        rhs: &[Real],
        x: &mut [Real],
    ) -> Result<SolveStats, SolveError> {
        let n = self.spec.len();
        if rhs.len() != n || x.len() != n {
            return Err(SolveError::Size(format!(
                "direct solver expects {n} unknowns, got rhs {} and x {}",
                rhs.len(),
                x.len()
            )));
        }
        let mut work = std::mem::take(&mut self.work);
        work.par_iter_mut()
            .zip(rhs.par_iter())
            .for_each(|(w, r)| *w = *r);
        let stats = self.solve_in_place(a, b, &mut work);
        x.par_iter_mut()
            .zip(work.par_iter())
            .for_each(|(x, w)| *x = *w);
        self.work = work;
        stats
    }

    fn prefers_in_place(&self) -> bool {
        true
    }

    fn solve_in_place(
        &mut self,
        a: Real,
        b: Real,
        work: &mut [Real],
    ) -> Result<SolveStats, SolveError> {
        let n = self.spec.len();
        if work.len() != n {
            return Err(SolveError::Size(format!(
                "direct solver expects {n} unknowns, got {}",
                work.len()
            )));
        }
        self.ensure_workers();
        let singular = a == 0.0 && self.spec.has_constant_nullspace();
        let dims = self.spec.dims();
        if singular {
            remove_mean(work, &mut self.partials);
        }
        let plans = &self.plans;
        let workers = &self.workers;
        let inv_scale = 1.0 / self.total_scale;
        if self.line_axis == Some(1) {
            let xt = !matches!(plans[0].transform, Transform::Identity);
            if xt {
                Self::transform_axis(work, dims, 0, workers, &plans[0], true);
            }
            Self::slab_yz(
                work,
                dims,
                workers,
                plans,
                self.spec.axes[1],
                a,
                b,
                inv_scale,
                singular,
            );
            if xt {
                Self::transform_axis(work, dims, 0, workers, &plans[0], false);
            }
            if singular {
                remove_mean(work, &mut self.partials);
            }
            return Ok(SolveStats {
                iterations: 1,
                residual: 0.0,
                convergence_factor: 0.0,
            });
        }
        for ax in 0..3 {
            if Some(ax) != self.line_axis && !matches!(plans[ax].transform, Transform::Identity) {
                Self::transform_axis(work, dims, ax, workers, &plans[ax], true);
            }
        }
        match self.line_axis {
            None => {
                let [mx, my, _] = dims;
                let (ex, ey, ez) = (&plans[0].eig, &plans[1].eig, &plans[2].eig);
                work.par_chunks_mut(mx).enumerate().for_each(|(l, row)| {
                    let (j, k) = (l % my, l / my);
                    for (i, v) in row.iter_mut().enumerate() {
                        let den = a + b * (ex[i] + ey[j] + ez[k]);
                        *v = if singular && i == 0 && j == 0 && k == 0 {
                            0.0
                        } else {
                            *v * inv_scale / den
                        };
                    }
                });
            }
            Some(t) => {
                let op = self.spec.axes[t];
                let bax = if t == 0 { 1 } else { 0 };
                Self::for_each_block(work, dims, t, workers, &|w, nb, idx0| {
                    let mut shift = [0.0; BLOCK];
                    let mut pin = [false; BLOCK];
                    for l in 0..BLOCK {
                        let mut idx = idx0;
                        idx[bax] += l.min(nb - 1);
                        let mu: Real = (0..3)
                            .filter(|&ax| ax != t)
                            .map(|ax| plans[ax].eig[idx[ax]])
                            .sum();
                        shift[l] = a + b * mu;
                        pin[l] = singular && (0..3).filter(|&ax| ax != t).all(|ax| idx[ax] == 0);
                    }
                    thomas_block(op, &shift, b, inv_scale, &pin, w);
                });
            }
        }
        for ax in 0..3 {
            if Some(ax) != self.line_axis && !matches!(plans[ax].transform, Transform::Identity) {
                Self::transform_axis(work, dims, ax, workers, &plans[ax], false);
            }
        }
        if singular {
            remove_mean(work, &mut self.partials);
        }
        Ok(SolveStats {
            iterations: 1,
            residual: 0.0,
            convergence_factor: 0.0,
        })
    }
}

/// Solves `(shift_b I + b L_t) y_b = scale · rhs_b` for the [`BLOCK`] lines of a block in
/// place on `w.block` (layout `[r * BLOCK + b]`), by the Thomas algorithm run across the
/// lines in lock-step so that the divisions of different lines overlap (SIMD lanes); `w.tmp`
/// holds the modified super-diagonals. With `pin[b]`, the singular Neumann zero mode of
/// line `b` is made regular by fixing `y_0 = 0` (the mean is removed afterwards). Lanes
/// beyond the block's real lines solve a harmless copy of line 0 and are not written back.
fn thomas_block(
    op: AxisOperator,
    shift: &[Real; BLOCK],
    b: Real,
    scale: Real,
    pin: &[bool; BLOCK],
    w: &mut Worker,
) {
    let m = op.m;
    let Worker { block, tmp, .. } = w;
    thomas_lanes(
        op,
        shift,
        b,
        scale,
        pin,
        &mut block[..m * BLOCK],
        &mut tmp[..m * BLOCK],
    );
}

/// [`thomas_block`] on explicit storage: `y` holds the lines in lane-major layout
/// `[r * BLOCK + lane]`, `c` is scratch of the same size.
fn thomas_lanes(
    op: AxisOperator,
    shift: &[Real; BLOCK],
    b: Real,
    scale: Real,
    pin: &[bool; BLOCK],
    y: &mut [Real],
    c: &mut [Real],
) {
    let m = op.m;
    let s = b / (op.h * op.h);
    let (_, d0, u0) = op.row(0);
    for l in 0..BLOCK {
        let (dd, uu, yy) = if pin[l] {
            (1.0, 0.0, 0.0)
        } else {
            (shift[l] + s * d0, s * u0, y[l] * scale)
        };
        c[l] = uu / dd;
        y[l] = yy / dd;
    }
    for r in 1..m {
        let (lo, d, up) = op.row(r);
        let (lo, d, up) = (s * lo, s * d, s * up);
        let (prev, cur) = y.split_at_mut(r * BLOCK);
        let (cprev, ccur) = c.split_at_mut(r * BLOCK);
        let yp = &prev[(r - 1) * BLOCK..];
        let cp = &cprev[(r - 1) * BLOCK..];
        for l in 0..BLOCK {
            let inv = 1.0 / (shift[l] + d - lo * cp[l]);
            ccur[l] = up * inv;
            cur[l] = (cur[l] * scale - lo * yp[l]) * inv;
        }
    }
    for r in (0..m - 1).rev() {
        let (cur, next) = y.split_at_mut((r + 1) * BLOCK);
        let cr = &c[r * BLOCK..(r + 1) * BLOCK];
        for l in 0..BLOCK {
            cur[r * BLOCK + l] -= cr[l] * next[l];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tridiagonal_eigen_reconstructs_the_matrix() {
        let n = 9;
        let d: Vec<Real> = (0..n).map(|i| -2.0 - 0.3 * i as Real).collect();
        let e: Vec<Real> = (0..n - 1).map(|i| 1.0 + 0.1 * i as Real).collect();
        let (vals, q) = symmetric_tridiagonal_eigen(&d, &e).unwrap();
        for c in 0..n {
            for r in 0..n {
                let mut av = d[r] * q[r + n * c];
                if r > 0 {
                    av += e[r - 1] * q[r - 1 + n * c];
                }
                if r + 1 < n {
                    av += e[r] * q[r + 1 + n * c];
                }
                assert!(
                    (av - vals[c] * q[r + n * c]).abs() < 1e-12,
                    "A q = λ q fails at ({r},{c})"
                );
            }
            let norm: Real = (0..n).map(|r| q[r + n * c].powi(2)).sum();
            assert!((norm - 1.0).abs() < 1e-12);
        }
    }
}
