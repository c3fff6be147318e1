//! Integrators for the per-q linear blocks (PHYSICS.md §7), chosen by name.
//!
//! All integrators see the same thing: per mode and per block, the energy matrix
//! E and the mobility Lambda ([`BlockOps`]). The exact one turns them into the
//! affine map of an Ornstein–Uhlenbeck step of any length; the explicit ones take
//! literal Euler–Maruyama or Heun stages of length dt.

pub mod exact;
pub mod explicit;
pub mod nonlinear;
pub mod slaved;

use crate::grid::ModeSet;
use crate::kinetics::Kinetics;
use crate::linalg::Mat;
use crate::model::Model;
use crate::noise::Noise;
use num_complex::Complex64;

/// The evolved state: one packed mode vector per model component.
#[derive(Clone, Debug, PartialEq)]
pub struct Fields {
    pub c: Vec<Vec<Complex64>>,
}

impl Fields {
    pub fn zeros(components: usize, modes: usize) -> Self {
        Fields {
            c: vec![vec![Complex64::new(0.0, 0.0); modes]; components],
        }
    }

    pub fn save(&self, w: &mut crate::checkpoint::codec::Enc) {
        w.usize(self.c.len());
        self.c.iter().for_each(|f| w.c64s(f));
    }

    /// Restore into fields of the plan's shape.
    pub fn load(&mut self, r: &mut crate::checkpoint::codec::Dec) -> crate::error::Result<()> {
        r.expect_u64(self.c.len() as u64, "number of fields")?;
        self.c.iter_mut().try_for_each(|f| r.c64s_into(f, "field"))
    }

    pub fn all_finite(&self) -> bool {
        self.c
            .iter()
            .all(|f| f.iter().all(|z| z.re.is_finite() && z.im.is_finite()))
    }
}

/// How far to advance.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Gap {
    /// This many steps of dt.
    Steps(u64),
    /// Infinitely far: an independent draw of the equilibrium distribution.
    Independent,
}

/// Per-mode matrices of a block, stored flat (`dim*dim` numbers per mode) so a
/// 1x1 block costs one number per mode.
#[derive(Clone, Debug)]
pub struct PerMode {
    pub dim: usize,
    pub data: Vec<f64>,
}

impl PerMode {
    pub fn new(dim: usize, modes: usize) -> Self {
        PerMode {
            dim,
            data: vec![0.0; dim * dim * modes],
        }
    }
    pub fn get(&self, m: usize) -> Mat {
        let d = self.dim;
        let mut r = Mat::zeros(d);
        let s = &self.data[m * d * d..(m + 1) * d * d];
        for i in 0..d {
            r.a[i][..d].copy_from_slice(&s[i * d..(i + 1) * d]);
        }
        r
    }
    pub fn set(&mut self, m: usize, x: &Mat) {
        let d = self.dim;
        let s = &mut self.data[m * d * d..(m + 1) * d * d];
        for i in 0..d {
            s[i * d..(i + 1) * d].copy_from_slice(&x.a[i][..d]);
        }
    }
}

/// E and Lambda of one block at every packed mode, with the block's eigen-rates.
#[derive(Clone, Debug)]
pub struct BlockOps {
    pub comps: Vec<usize>,
    pub energy: PerMode,
    pub mobility: PerMode,
    /// Relaxation rates (real parts of the eigenvalues of Lambda E), ascending, `dim` per mode.
    pub rates: Vec<f64>,
    /// For a non-symmetric mobility (underdamped fields: Lambda = D + J with J
    /// antisymmetric), the complex eigenvalues of Lambda E, `dim` per mode.
    pub complex_rates: Option<Vec<Complex64>>,
}

impl BlockOps {
    pub fn symmetric(&self) -> bool {
        self.complex_rates.is_none()
    }
}

/// G with G G^T = sym(Lambda): the Cholesky factor of a symmetric positive definite
/// mobility, else the square root of the (semidefinite) dissipative part.
pub fn noise_factor(lam: &Mat) -> Mat {
    if lam.is_symmetric()
        && let Some(c) = lam.cholesky()
    {
        return c;
    }
    lam.add(&lam.transpose()).scale(0.5).psd_sqrt()
}

/// Build [`BlockOps`] for every block of a model on a mode set. Errors name the
/// first mode whose operator is not positive definite.
pub fn block_ops(model: &dyn Model, kin: &Kinetics, ms: &ModeSet) -> Result<Vec<BlockOps>, String> {
    let mut out = Vec::new();
    for (b, blk) in model.blocks().iter().enumerate() {
        let dim = blk.components.len();
        let mut energy = PerMode::new(dim, ms.len());
        let mut mobility = PerMode::new(dim, ms.len());
        let mut rates = vec![0.0; dim * ms.len()];
        let mut complex: Vec<Complex64> = Vec::new();
        for m in 0..ms.len() {
            let e = model.energy(b, ms.qx[m], ms.qy[m]);
            let l = model.mobility(b, ms.qx[m], ms.qy[m], kin);
            if !l.is_symmetric() {
                let where_ = || format!("mode k = {:?} (|q| = {:.4e})", ms.k[m], ms.q[m]);
                if e.cholesky().is_none() {
                    return Err(format!(
                        "{}: the energy matrix is not positive definite",
                        where_()
                    ));
                }
                let (w, _) = l.add(&l.transpose()).scale(0.5).sym_eigen();
                if w[0] < -1e-12 * w[dim - 1].abs() {
                    return Err(format!(
                        "{}: the dissipative part of the mobility is not positive semidefinite",
                        where_()
                    ));
                }
                let ev = l.mul(&e).eigenvalues();
                if !ev
                    .iter()
                    .all(|z| z.re > 0.0 && z.re.is_finite() && z.im.is_finite())
                {
                    return Err(format!(
                        "{}: a relaxation rate is not positive and finite",
                        where_()
                    ));
                }
                for (i, z) in ev.iter().enumerate() {
                    rates[m * dim + i] = z.re;
                }
                rates[m * dim..(m + 1) * dim].sort_by(f64::total_cmp);
                complex.extend(ev);
                energy.set(m, &e);
                mobility.set(m, &l);
                continue;
            }
            let k = similar_symmetric(&e, &l).ok_or_else(|| {
                format!("mode k = {:?} (|q| = {:.4e}): the energy or mobility matrix is not positive definite", ms.k[m], ms.q[m])
            })?;
            let (w, _) = k.1.sym_eigen();
            if !(w[0] > 0.0) || !w[dim - 1].is_finite() {
                return Err(format!(
                    "mode k = {:?} (|q| = {:.4e}): relaxation rate {:.4e} is not positive and finite",
                    ms.k[m], ms.q[m], w[0]
                ));
            }
            rates[m * dim..(m + 1) * dim].copy_from_slice(&w[..dim]);
            energy.set(m, &e);
            mobility.set(m, &l);
        }
        out.push(BlockOps {
            comps: blk.components.clone(),
            energy,
            mobility,
            rates,
            complex_rates: if complex.is_empty() {
                None
            } else {
                Some(complex)
            },
        });
    }
    Ok(out)
}

/// Lambda = C C^T, K = C^T E C: Lambda E = C K C^{-1} has the eigenvalues of the
/// symmetric K. Returns (C, K).
pub fn similar_symmetric(e: &Mat, lam: &Mat) -> Option<(Mat, Mat)> {
    let c = lam.cholesky()?;
    let k = c.transpose().mul(e).mul(&c);
    // Symmetrise against rounding.
    let k = k.add(&k.transpose()).scale(0.5);
    Some((c, k))
}

/// Advances the fields of all blocks.
pub trait Integrator: Send + Sync {
    fn name(&self) -> &'static str;
    /// Advance by `gap`. An explicit scheme takes `Gap::Steps(k)` as k steps of dt.
    fn advance(&self, x: &mut Fields, gap: Gap, noise: &mut Noise);
    /// Magnitude of the per-step amplification of a mode with relaxation rate `rate`
    /// (e^{-rate dt} for the exact scheme): sets how fast samples decorrelate.
    fn step_factor(&self, rate: f64) -> f64;
    /// Whether `advance` may jump across a gap in one update.
    fn jumps(&self) -> bool;
    /// Advance under an extra constant force f whose harmonic equilibrium shift
    /// is `shift` = E^{-1} f. For a linear model the forced dynamics of x is the
    /// free dynamics of x - shift (exact, EM and Heun alike); an integrator with
    /// a nonlinear force overrides this to evaluate its force at the true state.
    fn advance_shifted(&self, x: &mut Fields, gap: Gap, noise: &mut Noise, shift: &Fields) {
        for (t, s) in x.c.iter_mut().zip(&shift.c) {
            t.iter_mut().zip(s).for_each(|(a, b)| *a -= b);
        }
        self.advance(x, gap, noise);
        for (t, s) in x.c.iter_mut().zip(&shift.c) {
            t.iter_mut().zip(s).for_each(|(a, b)| *a += b);
        }
    }
    /// If every dt step draws the height's normals (component 0: 2 per
    /// complex mode, then 1 per real mode, in packed order) and nothing else
    /// but `before` normals ahead of them and `after` behind, (before, after):
    /// a twin trajectory driven by the height's noise takes exactly those
    /// (`observe::correlation`'s linear twin). None otherwise (the default).
    fn height_normals(&self) -> Option<(usize, usize)> {
        None
    }
    /// `advance`, returning the Monte Carlo moves (accepted, proposed) it made:
    /// the counts belong to the replica, not to the shared integrator.
    fn advance_counted(&self, x: &mut Fields, gap: Gap, noise: &mut Noise) -> (u64, u64) {
        self.advance(x, gap, noise);
        (0, 0)
    }
}

/// Complex modes per slice of normals handed over by the noise stream (2 normals
/// each): a few KiB of x, D and B, well inside L1.
const CHUNK: usize = 128;

/// Above this many bytes of x, D and B, a 1x1 block's update is memory-bound
/// and asks for the next run's operands ahead ([`prefetch`]). Measured on a
/// Zen 5 host (1 MiB L2): 5 - 20 % faster at n = 1024 (25 MB, from memory),
/// 2 - 3 % slower at n <= 512 (from L2 and L3, where the prefetches only cost
/// instructions).
const MEMORY_BOUND_BYTES: usize = 8 << 20;

/// z[2i] *= b[i], z[2i + 1] *= b[i]: the real and imaginary parts of mode i
/// scaled by its B (an equilibrium draw, in place).
#[inline(always)]
fn scale_pairs(z: &mut [f64], b: &[f64]) {
    // Four modes at a time, b spread to (b0 b0 b1 b1 b2 b2 b3 b3): two
    // permutes instead of the generic interleave LLVM emits pair by pair.
    let mut zs = z.chunks_exact_mut(8);
    let mut bs = b.chunks_exact(4);
    for (z, b) in (&mut zs).zip(&mut bs) {
        // An empty barrier: with AVX-512, LLVM would vectorise this loop across
        // chunks with gathers and scatters (1.5x slower draws).
        std::hint::black_box(());
        for (z, bb) in z.iter_mut().zip(spread4(b)) {
            *z *= bb;
        }
    }
    for (z, &bb) in zs.into_remainder().chunks_exact_mut(2).zip(bs.remainder()) {
        z[0] *= bb;
        z[1] *= bb;
    }
}

/// Ask for the cache lines of `v` to be brought to L1 (a hint: no fault, no
/// effect on results). Not used for the equilibrium draw: there x is written
/// as the normals are drawn, which the hardware prefetcher follows (measured:
/// no gain at n = 1024).
#[inline(always)]
fn prefetch<T>(v: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let p = v.as_ptr() as *const i8;
        for off in (0..std::mem::size_of_val(v)).step_by(64) {
            // SAFETY: a prefetch never faults; the address is inside `v`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.add(off)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = v;
}

/// x <- d x + b (z_re + i z_im) for a run of complex modes of a 1x1 block.
/// A run whose d are all zero (`zero`: an equilibrium draw, or modes fully
/// decorrelated over the step) is written as x = b z without reading x or d:
/// the same numbers for any finite x. Subnormal d were flushed to zero when the
/// map was built ([`BlockMap::new`]).
#[inline(always)]
pub(super) fn affine_1x1(x: &mut [Complex64], d: &[f64], b: &[f64], zn: &[f64], zero: bool) {
    if zero {
        let xp = as_parts(x);
        xp.copy_from_slice(&zn[..xp.len()]);
        scale_pairs(xp, b);
        return;
    }
    // In the stream's layout (re, im of each mode), four modes at a time with
    // d and b spread as in `scale_pairs`: LLVM would otherwise split x into
    // real and imaginary vectors and interleave them again, 14 shuffles per
    // four modes (measured on Zen 3: 1.2 ns per mode, a third of the update).
    let mut xs = as_parts(x).chunks_exact_mut(8);
    let mut zs = zn.chunks_exact(8);
    let mut ds = d.chunks_exact(4);
    let mut bs = b.chunks_exact(4);
    for (((x, z), d), b) in (&mut xs).zip(&mut zs).zip(&mut ds).zip(&mut bs) {
        // The barrier of `scale_pairs`, for the same reason.
        std::hint::black_box(());
        let (dd, bb) = (spread4(d), spread4(b));
        // Copies in registers: x and z as arrays, so that LLVM need not prove
        // the slices disjoint to vectorise (it emits scalar code otherwise).
        let (xv, zv): ([f64; 8], [f64; 8]) = (x.try_into().unwrap(), z.try_into().unwrap());
        let y: [f64; 8] = std::array::from_fn(|i| xv[i] * dd[i] + bb[i] * zv[i]);
        x.copy_from_slice(&y);
    }
    let rest = xs.into_remainder().chunks_exact_mut(2);
    for (((x, z), &dd), &bb) in rest
        .zip(zs.remainder().chunks_exact(2))
        .zip(ds.remainder())
        .zip(bs.remainder())
    {
        x[0] = x[0] * dd + bb * z[0];
        x[1] = x[1] * dd + bb * z[1];
    }
}

/// x <- d x - c1 f + b (z_re + i z_im) for a run of complex modes: the etd1
/// map with a force f, laid out as [`affine_1x1`] for the same reason, with the
/// same operations in the same order as the plain formula (so the same bits).
#[inline(always)]
pub(super) fn forced_affine_1x1(
    x: &mut [Complex64],
    f: &[Complex64],
    d: &[f64],
    c1: &[f64],
    b: &[f64],
    zn: &[f64],
) {
    let mut xs = as_parts(x).chunks_exact_mut(8);
    let mut fs = parts(f).chunks_exact(8);
    let mut zs = zn.chunks_exact(8);
    let (mut ds, mut cs, mut bs) = (d.chunks_exact(4), c1.chunks_exact(4), b.chunks_exact(4));
    for ((((x, f), z), (d, c)), b) in (&mut xs)
        .zip(&mut fs)
        .zip(&mut zs)
        .zip((&mut ds).zip(&mut cs))
        .zip(&mut bs)
    {
        std::hint::black_box(());
        let (dd, cc, bb) = (spread4(d), spread4(c), spread4(b));
        let xv: [f64; 8] = x.try_into().unwrap();
        let fv: [f64; 8] = f.try_into().unwrap();
        let zv: [f64; 8] = z.try_into().unwrap();
        let y: [f64; 8] = std::array::from_fn(|i| xv[i] * dd[i] - fv[i] * cc[i] + bb[i] * zv[i]);
        x.copy_from_slice(&y);
    }
    let rest = xs.into_remainder().chunks_exact_mut(2);
    let tails = fs
        .remainder()
        .chunks_exact(2)
        .zip(zs.remainder().chunks_exact(2));
    let coefs = ds
        .remainder()
        .iter()
        .zip(cs.remainder())
        .zip(bs.remainder());
    for ((x, (f, z)), ((&d, &c), &b)) in rest.zip(tails).zip(coefs) {
        x[0] = x[0] * d - f[0] * c + b * z[0];
        x[1] = x[1] * d - f[1] * c + b * z[1];
    }
}

/// (b0 b0 b1 b1 b2 b2 b3 b3) from four values: one per real and imaginary part.
#[inline(always)]
fn spread4(b: &[f64]) -> [f64; 8] {
    [b[0], b[0], b[1], b[1], b[2], b[2], b[3], b[3]]
}

/// The affine map x <- D x + B z of one block over one interval, with what the
/// update needs to know about D ahead of time.
#[derive(Clone, Debug)]
pub struct BlockMap {
    pub comps: Vec<usize>,
    pub d: PerMode,
    pub b: PerMode,
    /// D is exactly zero at every mode (an equilibrium draw): x is not read.
    pub d_zero: bool,
    /// 1x1 blocks: for each run of [`CHUNK`] complex modes, whether D is exactly
    /// zero throughout (then x = B z there, without reading x or D).
    zero_runs: Vec<bool>,
    /// 1x1 blocks: whether x, D and B are too large for the caches, so that the
    /// update prefetches ([`MEMORY_BOUND_BYTES`]).
    prefetch: bool,
}

impl BlockMap {
    /// The map with D and B as given, except that for 1x1 blocks subnormal
    /// decay factors of complex modes are flushed to zero: in the update each
    /// would cost a microcode assist per product (a ring of fast modes at some
    /// n; +30 % at n = 256), and x * 0 is what the update used for them anyway.
    pub fn new(comps: Vec<usize>, mut d: PerMode, b: PerMode, n_complex: usize) -> Self {
        let d_zero = d.data.iter().all(|&v| v == 0.0);
        let prefetch = d.dim == 1 && n_complex * (16 + 8 + 8) > MEMORY_BOUND_BYTES;
        let mut zero_runs = Vec::new();
        if d.dim == 1 {
            let dc = &mut d.data[..n_complex];
            zero_runs = dc
                .chunks(CHUNK)
                .map(|r| r.iter().all(|&v| v == 0.0))
                .collect();
            for v in dc {
                if v.abs() < f64::MIN_POSITIVE {
                    *v = 0.0;
                }
            }
        }
        BlockMap {
            comps,
            d,
            b,
            d_zero,
            zero_runs,
            prefetch,
        }
    }
}

/// The complex modes as their real and imaginary parts, in that order: the
/// order in which they take normals from the stream.
fn as_parts(x: &mut [Complex64]) -> &mut [f64] {
    // SAFETY: `Complex<f64>` is `repr(C)` with fields `re`, `im`: a slice of n
    // of them is 2n consecutive, aligned f64, borrowed mutably for as long.
    unsafe { std::slice::from_raw_parts_mut(x.as_mut_ptr().cast::<f64>(), 2 * x.len()) }
}

/// [`as_parts`] for a shared borrow.
fn parts(x: &[Complex64]) -> &[f64] {
    // SAFETY: as in `as_parts`, borrowed immutably for as long.
    unsafe { std::slice::from_raw_parts(x.as_ptr().cast::<f64>(), 2 * x.len()) }
}

/// Apply x <- D x + B z for every mode of one block (the affine map shared by the
/// exact integrator and by equilibrium draws). For complex modes the real and
/// imaginary parts get independent normals and B already carries the 1/sqrt(2).
/// Where D is zero, x = B z is written without reading x: the same numbers for
/// any finite x.
pub fn apply_affine(x: &mut Fields, n_complex: usize, map: &BlockMap, noise: &mut Noise) {
    let BlockMap {
        comps,
        d,
        b,
        d_zero,
        ..
    } = map;
    let dim = d.dim;
    if dim == 1 {
        let f = &mut x.c[comps[0]];
        let (fc, fr) = f.split_at_mut(n_complex);
        let (dc, dr) = d.data.split_at(n_complex);
        let (bc, br) = b.data.split_at(n_complex);
        if *d_zero {
            // Normals straight into x, scaled in place while still in L1: no
            // buffer in between, nothing read but B.
            noise.fill_chunks(
                as_parts(fc),
                2 * CHUNK,
                #[inline(always)]
                |at, zn| {
                    let k = at / 2;
                    scale_pairs(zn, &bc[k..k + zn.len() / 2]);
                },
            );
            for (z, &bb) in fr.iter_mut().zip(br) {
                *z = Complex64::new(bb * noise.normal(), 0.0);
            }
            return;
        }
        // Normals in stream order: re, im of each mode in turn. `stream` hands
        // them over in slices of 2*CHUNK (L1-sized), and compiles this loop with
        // the generator for the instruction set in use.
        let mut k = 0;
        let mut runs = map.zero_runs.iter().peekable();
        noise.stream(
            2 * fc.len(),
            2 * CHUNK,
            #[inline(always)]
            |zn| {
                let len = zn.len() / 2;
                let zero = *runs.next().expect("one flag per run");
                if map.prefetch {
                    // The next run's operands, requested now so that they
                    // arrive while its normals are drawn: the hardware
                    // prefetcher sees no access to them then.
                    let next = (k + len).min(fc.len())..(k + 2 * len).min(fc.len());
                    // A run whose D is all zero does not read its D (x is still
                    // fetched: it is written there). Measured at n = 1024:
                    // 2.5 - 5 % less time per update than fetching D as well.
                    prefetch(&fc[next.clone()]);
                    if runs.peek().is_some_and(|&&z| !z) {
                        prefetch(&dc[next.clone()]);
                    }
                    prefetch(&bc[next]);
                }
                affine_1x1(
                    &mut fc[k..k + len],
                    &dc[k..k + len],
                    &bc[k..k + len],
                    zn,
                    zero,
                );
                k += len;
            },
        );
        for ((z, &dd), &bb) in fr.iter_mut().zip(dr).zip(br) {
            z.re = z.re * dd + bb * noise.normal();
            z.im = 0.0;
        }
        return;
    }
    let modes = x.c[comps[0]].len();
    let mut old = [Complex64::new(0.0, 0.0); crate::linalg::MAX_DIM];
    let mut zn = [Complex64::new(0.0, 0.0); crate::linalg::MAX_DIM];
    for m in 0..modes {
        let real = m >= n_complex;
        for (i, &c) in comps.iter().enumerate() {
            old[i] = x.c[c][m];
            let re = noise.normal();
            let im = if real { 0.0 } else { noise.normal() };
            zn[i] = Complex64::new(re, im);
        }
        let dm = &d.data[m * dim * dim..(m + 1) * dim * dim];
        let bm = &b.data[m * dim * dim..(m + 1) * dim * dim];
        for (i, &c) in comps.iter().enumerate() {
            let mut s = Complex64::new(0.0, 0.0);
            for j in 0..dim {
                s += old[j] * dm[i * dim + j] + zn[j] * bm[i * dim + j];
            }
            if real {
                s.im = 0.0;
            }
            x.c[c][m] = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference: x <- d x + b z mode by mode, normals one at a time.
    fn naive(x: &mut [Complex64], n_complex: usize, d: &[f64], b: &[f64], noise: &mut Noise) {
        for (m, z) in x.iter_mut().enumerate() {
            let re = noise.normal();
            if m < n_complex {
                let im = noise.normal();
                // What the update does with a subnormal decay factor.
                let dd = if d[m].abs() < f64::MIN_POSITIVE {
                    0.0
                } else {
                    d[m]
                };
                *z = Complex64::new(z.re * dd + b[m] * re, z.im * dd + b[m] * im);
            } else {
                *z = Complex64::new(z.re * d[m] + b[m] * re, 0.0);
            }
        }
    }

    /// The fused 1x1 paths (all-zero D straight into x, all-zero runs, subnormal
    /// D flushed) give the bits of the plain formula, and leave the stream where
    /// the plain formula leaves it.
    #[test]
    fn fused_1x1_update_matches_the_plain_formula() {
        // 999: the last run's length is not a multiple of four (the scalar
        // tail). 300 000 is above MEMORY_BOUND_BYTES: the prefetching path.
        for n_complex in [999, 1000, 300_000] {
            fused_1x1_case(n_complex);
        }
    }

    fn fused_1x1_case(n_complex: usize) {
        let modes = n_complex + 3;
        assert_eq!(
            n_complex * 32 > MEMORY_BOUND_BYTES,
            n_complex > 1000,
            "sizes on both sides of the prefetch threshold"
        );
        let coef = |i: usize| 0.5 + (i as f64 * 0.37).sin().abs();
        let b: Vec<f64> = (0..modes).map(coef).collect();
        let cases: [Vec<f64>; 3] = [
            vec![0.0; modes],
            (0..modes)
                .map(|i| {
                    if (200..460).contains(&i) || (100_000..140_000).contains(&i) {
                        0.0
                    } else {
                        coef(i + 7) * 0.9
                    }
                })
                .collect(),
            (0..modes)
                .map(|i| {
                    if i % 3 == 0 {
                        1e-310
                    } else {
                        coef(i + 3) * 0.5
                    }
                })
                .collect(),
        ];
        for (c, d) in cases.iter().enumerate() {
            let mut pd = PerMode::new(1, modes);
            pd.data.copy_from_slice(d);
            let mut pb = PerMode::new(1, modes);
            pb.data.copy_from_slice(&b);
            let map = BlockMap::new(vec![0], pd, pb, n_complex);
            let start: Vec<Complex64> = (0..modes)
                .map(|i| Complex64::new(coef(i + 1), if i < n_complex { -coef(i) } else { 0.0 }))
                .collect();
            for skip in [0, 1, 3, 255] {
                let mut z1 = Noise::for_replica(5, c as u64);
                let mut z2 = Noise::for_replica(5, c as u64);
                for _ in 0..skip {
                    z1.normal();
                    z2.normal();
                }
                let mut x = Fields {
                    c: vec![start.clone()],
                };
                let mut want = start.clone();
                for _ in 0..3 {
                    apply_affine(&mut x, n_complex, &map, &mut z1);
                    naive(&mut want, n_complex, d, &b, &mut z2);
                }
                let same = x.c[0].iter().zip(&want).all(|(a, b)| {
                    a.re.to_bits() == b.re.to_bits() && a.im.to_bits() == b.im.to_bits()
                });
                assert!(same, "case {c}, skip {skip}");
                assert_eq!(z1.normal().to_bits(), z2.normal().to_bits());
            }
        }
    }
}
