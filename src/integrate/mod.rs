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
    if lam.is_symmetric() {
        if let Some(c) = lam.cholesky() {
            return c;
        }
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
    /// `advance`, returning the Monte Carlo moves (accepted, proposed) it made:
    /// the counts belong to the replica, not to the shared integrator.
    fn advance_counted(&self, x: &mut Fields, gap: Gap, noise: &mut Noise) -> (u64, u64) {
        self.advance(x, gap, noise);
        (0, 0)
    }
}

/// x <- d x + b (z_re + i z_im) for a run of complex modes of a 1x1 block.
/// A run whose d are all zero (an equilibrium draw; modes fully decorrelated
/// over the step) is written as x = b z without reading x: the same numbers for
/// any finite x.
#[inline(always)]
fn affine_1x1(x: &mut [Complex64], d: &[f64], b: &[f64], zn: &[f64]) {
    let zn = zn.chunks_exact(2);
    if d.iter().fold(0u64, |a, &v| a | (v.to_bits() << 1)) == 0 {
        // D = 0 (an independent draw): x = B z, without reading x.
        for ((z, &bb), zn) in x.iter_mut().zip(b).zip(zn) {
            *z = Complex64::new(bb * zn[0], bb * zn[1]);
        }
        return;
    }
    for (((z, &dd), &bb), zn) in x.iter_mut().zip(d).zip(b).zip(zn) {
        // A subnormal decay factor (a ring of fast modes at some n) costs a
        // microcode assist per product: flush it to zero.
        let dd = if dd.abs() >= f64::MIN_POSITIVE {
            dd
        } else {
            0.0
        };
        z.re = z.re * dd + bb * zn[0];
        z.im = z.im * dd + bb * zn[1];
    }
}

/// Apply x <- D x + B z for every mode of one block (the affine map shared by the
/// exact integrator and by equilibrium draws). For complex modes the real and
/// imaginary parts get independent normals and B already carries the 1/sqrt(2).
pub fn apply_affine(
    x: &mut Fields,
    comps: &[usize],
    n_complex: usize,
    d: &PerMode,
    b: &PerMode,
    noise: &mut Noise,
) {
    let dim = d.dim;
    if dim == 1 {
        let f = &mut x.c[comps[0]];
        let (fc, fr) = f.split_at_mut(n_complex);
        let (dc, dr) = d.data.split_at(n_complex);
        let (bc, br) = b.data.split_at(n_complex);
        // Normals in stream order: re, im of each mode in turn. `stream` hands
        // them over in slices of 2*CHUNK (L1-sized), and compiles this loop with
        // the generator for the instruction set in use.
        const CHUNK: usize = 128;
        let mut k = 0;
        noise.stream(
            2 * fc.len(),
            2 * CHUNK,
            #[inline(always)]
            |zn| {
                let len = zn.len() / 2;
                affine_1x1(&mut fc[k..k + len], &dc[k..k + len], &bc[k..k + len], zn);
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
