//! Frey–Nelson tethered (polymerized) membrane in its flat phase (PHYSICS.md §6,
//! seed 002; derivations in docs/tethered.md).
//!
//! Fields: the height h and the in-plane phonons u, stored in Fourier space as
//! u_L = qhat.u_q and u_T = (zhat x qhat).u_q. Energy
//!   H = int (kappa/2)(lap h)^2 + (sigma/2)|grad h|^2 + mu u_ij u_ij + (lambda/2) u_kk^2,
//!   u_ij = (d_i u_j + d_j u_i)/2 + P[d_i h d_j h]/2 - (its mean).
//! Harmonic part, per mode (three 1x1 blocks):
//!   E_h = kappa q^4 + sigma q^2, E_L = (2 mu + lambda) q^2, E_T = mu q^2.
//!
//! Discretisation of the nonlinear part (Galerkin, 2/3 rule): only the modes of
//! the disc D = {k : 3|k| < n} (k the integer wave vector) enter it, and the
//! nonlinear strain is projected onto D. Products of two fields of D have
//! |k| < 2n/3, which cannot alias back onto D on the n x n grid, so every
//! product is computed exactly pseudo-spectrally: derivatives in Fourier space,
//! products in real space, no padding needed. The force is the exact gradient
//! of this discrete energy (tested against finite differences), so the
//! dynamics samples exp(-H/kT) of the discrete model exactly as dt -> 0, and
//! MALA/HMC at any dt.
//!
//! Frame: the homogeneous strain (k = 0 of u_ij) relaxes: the box is at zero
//! external stress (its shape follows the sheet), the ensemble of Fourier
//! Monte Carlo studies. In the energy this removes the k = 0 component of the
//! nonlinear strain.

use super::{Block, Channel, Model};
use crate::grid::ModeSet;
use crate::integrate::Fields;
use crate::integrate::nonlinear::{ForceWork, NonlinearForce};
use crate::kinetics::{Direction, Kinetics};
use crate::linalg::Mat;
use crate::scene::Scene;
use num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use std::f64::consts::PI;
use std::sync::Arc;

/// 2D Young modulus Y = 4 mu (mu + lambda)/(2 mu + lambda).
pub fn young(mu: f64, lambda: f64) -> f64 {
    4.0 * mu * (mu + lambda) / (2.0 * mu + lambda)
}

/// Thermal wave number q_th = sqrt(3 kT Y/(16 pi kappa^2)).
pub fn q_thermal(kappa: f64, mu: f64, lambda: f64, kt: f64) -> f64 {
    (3.0 * kt * young(mu, lambda) / (16.0 * PI * kappa * kappa)).sqrt()
}

/// One-loop renormalised rigidity of the infinite sheet,
/// kappa_R(q) = kappa + 3 kT Y/(16 pi kappa q^2) (docs/tethered.md).
pub fn kappa_one_loop(kappa: f64, mu: f64, lambda: f64, kt: f64, q: f64) -> f64 {
    kappa + 3.0 * kt * young(mu, lambda) / (16.0 * PI * kappa * q * q)
}

#[derive(Clone, Debug)]
pub struct Tethered {
    pub kappa: f64,
    pub tension: f64,
    pub mu: f64,
    pub lambda: f64,
    pub kt: f64,
    /// Rouse friction of the phonons, if it differs from the height's.
    pub friction_inplane: Option<f64>,
    /// Fourier-accelerated mobility Lambda = 1/E (Monte Carlo samplers, statics).
    pub accelerated: bool,
    /// Phonons integrated out: the samplers step h alone with the effective
    /// quartic energy, and u is drawn from its exact conditional law given h.
    pub phonons_integrated: bool,
}

impl Tethered {
    pub fn from_scene(s: &Scene) -> Self {
        let t = s
            .membrane
            .tethered
            .expect("validated: tethered keys present");
        Tethered {
            kappa: s.membrane.kappa,
            tension: s.membrane.tension,
            mu: t.mu,
            lambda: t.lambda,
            kt: s.membrane.kt,
            friction_inplane: s.dynamics.friction_inplane,
            accelerated: s.dynamics.integrator.is_monte_carlo(),
            phonons_integrated: s.dynamics.phonons_integrated,
        }
    }

    fn e(&self, c: usize, q: f64) -> f64 {
        let q2 = q * q;
        match c {
            0 => self.kappa * q2 * q2 + self.tension * q2,
            1 => (2.0 * self.mu + self.lambda) * q2,
            _ => self.mu * q2,
        }
    }

    fn lam(&self, c: usize, q: f64, kin: &Kinetics) -> f64 {
        if self.accelerated {
            return 1.0 / self.e(c, q);
        }
        let inplane = match (self.friction_inplane, *kin) {
            (Some(f), Kinetics::Rouse { .. }) => Kinetics::Rouse { friction: f },
            (Some(f), Kinetics::Crossover { viscosity, .. }) => Kinetics::Crossover {
                friction: f,
                viscosity,
            },
            _ => *kin,
        };
        match c {
            0 => kin.mobility(Direction::Normal, q),
            1 => inplane.mobility(Direction::Longitudinal, q),
            _ => inplane.mobility(Direction::Transverse, q),
        }
    }

    /// Whether integer wave vector k is in the nonlinear disc of an n-grid: 3|k| < n, k != 0.
    pub fn in_disc(n: usize, k: (i32, i32)) -> bool {
        let k2 = (k.0 as i64).pow(2) + (k.1 as i64).pow(2);
        k2 > 0 && 9 * k2 < (n as i64).pow(2)
    }

    /// One-loop self-energy Sigma(q) of the discrete model at packed mode index
    /// k_q (integer wave vector), from first-order perturbation theory in the
    /// phonon-mediated quartic term (docs/tethered.md):
    ///   Sigma(q) = (Y kT/A) sum_{k in D, k != q} |q x khat|^4 / E_h(k - q),
    /// the sum over strain modes k of the disc with k - q in the disc too.
    /// kappa_R(q) = (E_h(q) + Sigma(q))/q^4 - sigma/q^2.
    pub fn sigma_one_loop_lattice(&self, ms: &ModeSet, kq: (i32, i32)) -> f64 {
        let n = ms.n;
        if !Self::in_disc(n, kq) {
            return 0.0;
        }
        let dq = 2.0 * PI / ms.length;
        let (qx, qy) = (kq.0 as f64 * dq, kq.1 as f64 * dq);
        let r = (n as i32) / 3 + 1;
        let y = young(self.mu, self.lambda);
        let mut s = 0.0;
        for ky in -r..=r {
            for kx in -r..=r {
                let p = (kx - kq.0, ky - kq.1);
                if !Self::in_disc(n, (kx, ky)) || !Self::in_disc(n, p) {
                    continue;
                }
                let (kxf, kyf) = (kx as f64 * dq, ky as f64 * dq);
                let k2 = kxf * kxf + kyf * kyf;
                let cross2 = (qx * kyf - qy * kxf).powi(2) / k2;
                let pq = ((p.0 as f64).powi(2) + (p.1 as f64).powi(2)).sqrt() * dq;
                s += cross2 * cross2 / self.e(0, pq);
            }
        }
        y * self.kt * s / ms.area
    }
}

impl Model for Tethered {
    fn name(&self) -> &'static str {
        "tethered"
    }
    fn components(&self) -> &[&'static str] {
        &["h", "u_L", "u_T"]
    }
    fn blocks(&self) -> Vec<Block> {
        (0..3)
            .map(|c| Block {
                components: vec![c],
            })
            .collect()
    }
    fn kt(&self) -> f64 {
        self.kt
    }
    fn energy(&self, b: usize, qx: f64, qy: f64) -> Mat {
        Mat::scalar(self.e(b, qx.hypot(qy)))
    }
    fn mobility(&self, b: usize, qx: f64, qy: f64, kin: &Kinetics) -> Mat {
        Mat::scalar(self.lam(b, qx.hypot(qy), kin))
    }
    /// Harmonic closed forms: kT/(kappa q^4 + sigma q^2), kT/((2 mu + lambda) q^2), kT/(mu q^2).
    fn spectrum_theory(&self, c: usize, q: f64) -> f64 {
        let q2 = q * q;
        match c {
            0 => self.kt / (self.kappa * q2 * q2 + self.tension * q2),
            1 => self.kt / ((2.0 * self.mu + self.lambda) * q2),
            _ => self.kt / (self.mu * q2),
        }
    }
    fn spectra(&self) -> Vec<Channel> {
        vec![
            Channel::single("S", 0),
            Channel {
                name: "phonon_L".into(),
                pairs: vec![(1, 1)],
                doc: "<|u_L|^2>/A, longitudinal phonon u_L = qhat.u_q; harmonic theory kT/((2 mu + lambda) q^2)".into(),
            },
            Channel {
                name: "phonon_T".into(),
                pairs: vec![(2, 2)],
                doc: "<|u_T|^2>/A, transverse phonon u_T = (zhat x qhat).u_q; harmonic theory kT/(mu q^2)".into(),
            },
        ]
    }
    fn rates_theory(&self, b: usize, q: f64, kin: &Kinetics) -> Vec<f64> {
        // Harmonic rates; the nonlinear coupling renormalises them.
        vec![self.lam(b, q, kin) * self.e(b, q)]
    }
    fn correlation_theory(&self, a: usize, _b: usize, q: f64, t: f64, kin: &Kinetics) -> f64 {
        self.spectrum_theory(a, q) * (-self.rates_theory(a, q, kin)[0] * t).exp()
    }
    /// Harmonic limit (q >> q_th): the tensionless Helfrich height MSD.
    fn msd_asymptote(&self, kin: &Kinetics) -> Option<(f64, f64)> {
        let helfrich = super::elastic_surface::ElasticSurface {
            kappa: self.kappa,
            tension: self.tension,
            kt: self.kt,
        };
        helfrich.msd_asymptote(kin)
    }
    /// Lattice sum of the discrete model up to n = 96 (exact at one loop),
    /// the continuum 3 kT Y q^2/(16 pi kappa) beyond; zero outside the disc.
    fn height_self_energy(&self, ms: &ModeSet, m: usize) -> Option<f64> {
        if !Self::in_disc(ms.n, ms.k[m]) {
            return Some(0.0);
        }
        if ms.n <= 96 {
            Some(self.sigma_one_loop_lattice(ms, ms.k[m]))
        } else {
            let q = ms.q[m];
            Some(3.0 * self.kt * young(self.mu, self.lambda) * q * q / (16.0 * PI * self.kappa))
        }
    }
    fn nonlinear(&self, ms: &ModeSet) -> Option<Arc<dyn NonlinearForce>> {
        let f = TetheredForce::new(self.mu, self.lambda, ms);
        Some(Arc::new(if self.phonons_integrated {
            f.effective()
        } else {
            f
        }))
    }
    fn slaved_given_height(&self, ms: &ModeSet) -> Option<Arc<dyn NonlinearForce>> {
        self.phonons_integrated
            .then(|| Arc::new(TetheredForce::new(self.mu, self.lambda, ms)) as _)
    }
    fn describe(&self) -> Vec<String> {
        let y = young(self.mu, self.lambda);
        vec![
            format!(
                "tethered (Frey–Nelson): kappa = {:.4e}, sigma = {:.4e}, mu = {:.4e}, lambda = {:.4e}, kT = {:.4e}; Young modulus Y = 4 mu (mu + lambda)/(2 mu + lambda) = {y:.4e}",
                self.kappa, self.tension, self.mu, self.lambda, self.kt
            ),
            format!(
                "thermal wave number q_th = sqrt(3 kT Y/(16 pi kappa^2)) = {:.4e} (anomalous elasticity for q << q_th; one loop kappa_R = kappa + 3 kT Y/(16 pi kappa q^2) for q >> q_th)",
                q_thermal(self.kappa, self.mu, self.lambda, self.kt)
            ),
            if self.phonons_integrated && self.accelerated {
                "phonons integrated out exactly (static scene sampled by mala/hmc: given h, u is Gaussian, so h alone samples exp(-H_eff/kT) with H_eff = (kappa/2)(lap h)^2 + (Y/2)(P^T A)^2); u_L, u_T drawn exactly from their conditional law at every observation; zero-stress frame".into()
            } else if self.phonons_integrated {
                "adiabatic phonons (dynamics.phonons = \"integrated\" with a Langevin scheme): h alone evolves with the force of H_eff = (kappa/2)(lap h)^2 + (Y/2)(P^T A)^2, the limit of phonons that relax instantly to their conditional law given h (in-plane friction -> 0); u_L, u_T drawn afresh from that law at every observation; zero-stress frame".into()
            } else {
                "fields h, u_L, u_T all evolved (phonons explicit, not integrated out: the scene's integrator is a dynamics, or dynamics.phonons = \"explicit\"); zero-stress frame (the homogeneous strain relaxes)".into()
            },
            if self.accelerated {
                "mobility: Fourier-accelerated Lambda = 1/E_harmonic(q) for every field (statics only: every harmonic rate is 1, dt in those units)".into()
            } else if self.phonons_integrated {
                "mobility: the scene's kinetics for h (normal); the phonons have none, they follow h instantly".into()
            } else {
                "mobility: the scene's kinetics (h normal, u_L longitudinal, u_T transverse)".into()
            },
        ]
    }
}

/// A packed mode of the nonlinear disc, as its column block sees it.
#[derive(Clone, Copy, Debug)]
struct DiscMode {
    /// Packed mode index.
    m: u32,
    /// Index among the disc modes in packed order (its energy term).
    k: u32,
    /// Offset in the block's column buffer: (kx - j0) n + row, row = ky mod n.
    at: u32,
    /// Offset of -q on column kx = 0 (its conjugate is stored there too), or [`NO_CONJ`].
    conj: u32,
    qx: f64,
    qy: f64,
    /// Unit vector qhat.
    cx: f64,
    cy: f64,
}

const NO_CONJ: u32 = u32::MAX;

/// Columns kx = j0..j0 + width of the half plane, transformed together: their
/// gathers and scatters read and write whole cache lines of the row-major
/// spectra (4 complex numbers are 64 bytes), and their disc modes are visited
/// in packed order, so the packed fields are read line by line too.
#[derive(Debug)]
struct ColBlock {
    j0: usize,
    width: usize,
    /// The disc modes of these columns, in packed order.
    modes: Vec<DiscMode>,
    /// Offsets of the block's buffer that no disc mode writes (zero on the way
    /// into an inverse column transform).
    holes: Vec<std::ops::Range<usize>>,
}

/// Columns per block: one 64-byte cache line of complex numbers.
const BLOCK: usize = 4;

/// The tethered model's nonlinear force on an n x n grid.
#[derive(Clone)]
pub struct TetheredForce {
    n: usize,
    mu: f64,
    lambda: f64,
    /// Some(Y): the h-only effective force of H_eff (phonons integrated out).
    young: Option<f64>,
    area: f64,
    cell: f64,
    /// Disc modes in all.
    disc: usize,
    /// Columns kx = 0..cols of the half plane that meet the disc.
    cols: usize,
    blocks: Arc<[ColBlock]>,
    /// Runs of packed modes outside the disc (their force is zero), and inside it.
    outside: Arc<[std::ops::Range<usize>]>,
    inside: Arc<[std::ops::Range<usize>]>,
    col_fwd: Arc<dyn Fft<f64>>,
    col_inv: Arc<dyn Fft<f64>>,
}

/// Maximal runs of the indices in 0..len where `keep` holds.
fn runs(len: usize, keep: impl Fn(usize) -> bool) -> Vec<std::ops::Range<usize>> {
    let mut out: Vec<std::ops::Range<usize>> = Vec::new();
    for m in (0..len).filter(|&m| keep(m)) {
        match out.last_mut() {
            Some(r) if r.end == m => r.end = m + 1,
            _ => out.push(m..m + 1),
        }
    }
    out
}

impl TetheredForce {
    pub fn new(mu: f64, lambda: f64, ms: &ModeSet) -> Self {
        let n = ms.n;
        let in_disc = |m: usize| Tethered::in_disc(n, ms.k[m]);
        let disc: Vec<usize> = (0..ms.len()).filter(|&m| in_disc(m)).collect();
        let cols = disc
            .iter()
            .map(|&m| ms.rfft_index[m].1 + 1)
            .max()
            .unwrap_or(1);
        let width = BLOCK;
        let blocks: Vec<ColBlock> = (0..cols)
            .step_by(width)
            .map(|j0| {
                let width = width.min(cols - j0);
                let mut written = vec![false; width * n];
                let modes: Vec<DiscMode> = disc
                    .iter()
                    .enumerate()
                    .filter(|&(_, &m)| (j0..j0 + width).contains(&ms.rfft_index[m].1))
                    .map(|(k, &m)| {
                        let (i, j) = ms.rfft_index[m];
                        let at = (j - j0) * n + i;
                        let conj = (j == 0 && i != 0).then(|| (j - j0) * n + (n - i) % n);
                        written[at] = true;
                        if let Some(c) = conj {
                            written[c] = true;
                        }
                        let q = ms.q[m];
                        DiscMode {
                            m: m as u32,
                            k: k as u32,
                            at: at as u32,
                            conj: conj.map_or(NO_CONJ, |c| c as u32),
                            qx: ms.qx[m],
                            qy: ms.qy[m],
                            cx: ms.qx[m] / q,
                            cy: ms.qy[m] / q,
                        }
                    })
                    .collect();
                ColBlock {
                    j0,
                    width,
                    modes,
                    holes: runs(width * n, |o| !written[o]),
                }
            })
            .collect();
        let mut cp = FftPlanner::new();
        TetheredForce {
            n,
            mu,
            lambda,
            young: None,
            area: ms.area,
            cell: ms.area / (n * n) as f64,
            disc: disc.len(),
            cols,
            blocks: blocks.into(),
            outside: runs(ms.len(), |m| !in_disc(m)).into(),
            inside: runs(ms.len(), in_disc).into(),
            col_fwd: cp.plan_fft_forward(n),
            col_inv: cp.plan_fft_inverse(n),
        }
    }

    /// The same sheet with the phonons integrated out: the force on h alone of
    /// V_eff = (Y/2A) sum_k |Phi_k|^2, Phi_k = P^T_ij(k) A_ij(k) (docs/tethered.md).
    /// At the phonons' conditional mean the full force on h equals this one
    /// (envelope theorem; unit test).
    pub fn effective(mut self) -> Self {
        self.young = Some(young(self.mu, self.lambda));
        self
    }

    /// One replica's buffers (what [`NonlinearForce::workspace`] boxes).
    fn work(&self) -> TetheredWork {
        let n = self.n;
        let z = Complex64::new(0.0, 0.0);
        let tiles = self.blocks.len() * BLOCK * n;
        let scratch = self
            .col_fwd
            .get_inplace_scratch_len()
            .max(self.col_inv.get_inplace_scratch_len());
        TetheredWork {
            f: self.clone(),
            t: RowFfts {
                fwd: self.col_fwd.clone(),
                inv: self.col_inv.clone(),
                norm: 1.0 / self.area,
                cell: self.cell,
                buf: vec![z; n],
                spec: vec![z; n],
                scratch: vec![
                    z;
                    self.col_fwd
                        .get_outofplace_scratch_len()
                        .max(self.col_inv.get_outofplace_scratch_len())
                ],
            },
            // Only the buffers the model's passes use (see the fields' docs).
            mid: std::array::from_fn(|a| {
                let unused = self.young.is_some() && a == 4;
                vec![z; if unused { 0 } else { tiles }]
            }),
            grad: std::array::from_fn(|a| {
                let used = self.young.is_some() || a < 2;
                vec![0.0; if used { n * n } else { 0 }]
            }),
            col: std::array::from_fn(|_| vec![z; BLOCK * n]),
            rows: std::array::from_fn(|a| {
                let used = self.young.is_none() || a == 0;
                vec![0.0; if used { 2 * n } else { 0 }]
            }),
            scratch: vec![z; scratch],
            terms: vec![0.0; self.disc],
        }
    }

    /// Packed modes that carry the nonlinear coupling.
    pub fn disc_modes(&self) -> usize {
        self.disc
    }

    /// Columns kx = 0..cols of the half plane that meet the disc: the only ones
    /// whose column transforms the force computes (the others are zero on the
    /// way in and not needed on the way out).
    pub fn disc_columns(&self) -> usize {
        self.cols
    }
}

impl NonlinearForce for TetheredForce {
    fn workspace(&self) -> Box<dyn ForceWork> {
        Box::new(self.work())
    }
    /// Every component's force is exactly zero outside the disc.
    fn support(&self) -> Option<Vec<std::ops::Range<usize>>> {
        Some(self.inside.to_vec())
    }
    fn describe(&self) -> Vec<String> {
        vec![format!(
            "nonlinear force{} pseudo-spectral on the {n}x{n} grid, dealiased by the 2/3 rule: {} packed modes with 3|k| < n = {n} carry the coupling, the nonlinear strain projected onto them (products exact, no aliasing); {} real 2D FFTs of {n}x{n} per force evaluation (column passes only over the {} columns kx that meet the disc; row passes two real rows per complex transform)",
            if self.young.is_some() {
                " (h only: the transverse strain Phi = P^T A = K/q^2 from the Gaussian curvature K = h_xx h_yy - h_xy^2, stress Y P^T(k) Phi_k)"
            } else {
                ""
            },
            self.disc,
            self.ffts_per_eval(),
            self.cols,
            n = self.n
        )]
    }
    fn ffts_per_eval(&self) -> usize {
        if self.young.is_some() { 8 } else { 10 }
    }
}

/// Per-replica buffers of the force. The 2D transforms are split into column
/// passes (complex, over ky, only the `cols` columns kx that meet the disc, in
/// blocks of [`BLOCK`] columns) and row passes (real, over x, two rows per
/// complex transform: [`RowFfts`]), and every
/// per-mode or per-point step is done inside a pass while its columns or row
/// are in cache: the disc modes are gathered into and read out of the block's
/// column buffers, the real-space products are taken two rows at a time. Each
/// number is that of a plain transform of the zero-padded half-plane spectrum
/// to rounding (unit test `row_pair_transforms_are_the_real_row_transforms`).
struct TetheredWork {
    f: TetheredForce,
    t: RowFfts,
    /// Half-plane spectra, columns kx < cols only, in tiles of [`BLOCK`]
    /// columns: (kx, ky = row i) at (kx / BLOCK) BLOCK n + i BLOCK + kx % BLOCK,
    /// so a row pass writes and reads whole cache lines, and a column block is
    /// one contiguous tile. Full model: 0, 1 the height gradient, later V;
    /// 2..5 A_xx, A_yy, A_xy, later the stress. h-only model: 0..3 the height's
    /// Hessian, later its products with w; 3 the curvature K, later w; 4 unused.
    mid: [Vec<Complex64>; 5],
    /// Real-space fields by row pairs: rows i, i + 1 are the 2n values from
    /// i n on, interleaved as the complex row a + i b that their transform
    /// takes and gives (see [`RowFfts`]); every real-space operation is
    /// pointwise, so the order costs nothing. Full model: h_x, h_y
    /// (overwritten by V), 2 unused; h-only model: h_xx, h_yy, h_xy
    /// (overwritten by their products with w).
    grad: [Vec<f64>; 3],
    /// Column-block buffers (BLOCK columns of n, column-major): the height
    /// gradient, the A columns and in place the stress, V.
    col: [Vec<Complex64>; 3],
    /// Real-space row pairs (interleaved as `grad`): A, then the stress
    /// (h-only model: 0 the curvature K, then w; 1, 2 unused).
    rows: [Vec<f64>; 3],
    scratch: Vec<Complex64>,
    /// Energy per disc mode, summed in packed order.
    terms: Vec<f64>,
}

/// The real row transforms, two rows per complex transform of length n
/// (rows i and i + 1 as a + i b). A real transform of one row is a complex one
/// of n/2 plus a scalar twiddle pass (realfft), and that pass took about as
/// long as the transform; a pair needs only sums and differences of Z(k) and
/// Z(n - k), and only for the `cols` columns that meet the disc.
struct RowFfts {
    fwd: Arc<dyn Fft<f64>>,
    inv: Arc<dyn Fft<f64>>,
    /// 1/A (inverse) and the cell area a^2 (forward).
    norm: f64,
    cell: f64,
    /// One complex row of n on the way into an inverse transform (destroyed
    /// by it), and a forward transform's result.
    buf: Vec<Complex64>,
    spec: Vec<Complex64>,
    scratch: Vec<Complex64>,
}

impl RowFfts {
    /// out[2x] <- (1/A) sum_kx mid(kx, i) e^{ikx x} and out[2x + 1] the same
    /// for row i + 1: the real inverse transforms of two Hermitian half rows
    /// of the tiled `mid`, zero beyond the `cols` disc columns (the imaginary
    /// part at kx = 0 is dropped, as a real transform does), interleaved as
    /// the transform leaves them.
    #[inline(always)]
    fn inverse2(&mut self, mid: &[Complex64], i: usize, cols: usize, out: &mut [f64]) {
        let n = self.buf.len();
        let (norm, z) = (self.norm, &mut self.buf[..]);
        z[cols..=n - cols].fill(Complex64::new(0.0, 0.0));
        // Tile by tile: rows i and i + 1 of a tile are BLOCK values each, side by side.
        for (t, tile) in mid.chunks_exact(BLOCK * n).enumerate() {
            let k0 = t * BLOCK;
            if k0 >= cols {
                break;
            }
            let pair: &[Complex64; 2 * BLOCK] = tile[i * BLOCK..(i + 2) * BLOCK]
                .try_into()
                .expect("two rows of a tile");
            if k0 == 0 {
                z[0] = Complex64::new(pair[0].re, pair[BLOCK].re) * norm;
            }
            for c in usize::from(k0 == 0)..BLOCK.min(cols - k0) {
                let (a, b) = (pair[c], pair[BLOCK + c]);
                let k = k0 + c;
                // Z(k) = A(k) + i B(k), Z(n - k) = conj A(k) + i conj B(k).
                z[k] = Complex64::new(a.re - b.im, a.im + b.re) * norm;
                z[n - k] = Complex64::new(a.re + b.im, b.re - a.im) * norm;
            }
        }
        self.inv
            .process_outofplace_with_scratch(z, as_complex(out), &mut self.scratch);
    }

    /// mid(kx, i) <- a^2 sum_x inp[2x] e^{-ikx x} and mid(kx, i + 1) the same
    /// for inp[2x + 1], for kx < cols, in the tiled `mid`. `inp` (two rows
    /// interleaved, as [`Self::inverse2`] writes them) is destroyed.
    #[inline(always)]
    fn forward2(&mut self, inp: &mut [f64], mid: &mut [Complex64], i: usize, cols: usize) {
        let n = self.buf.len();
        let spec = &mut self.spec[..];
        self.fwd
            .process_outofplace_with_scratch(as_complex(inp), spec, &mut self.scratch);
        let (z, half) = (&self.spec[..], 0.5 * self.cell);
        for (t, tile) in mid.chunks_exact_mut(BLOCK * n).enumerate() {
            let k0 = t * BLOCK;
            if k0 >= cols {
                break;
            }
            let pair: &mut [Complex64; 2 * BLOCK] = (&mut tile[i * BLOCK..(i + 2) * BLOCK])
                .try_into()
                .expect("two rows of a tile");
            if k0 == 0 {
                // Z(0) alone: its own partner.
                pair[0] = Complex64::new(z[0].re, 0.0) * self.cell;
                pair[BLOCK] = Complex64::new(z[0].im, 0.0) * self.cell;
            }
            for c in usize::from(k0 == 0)..BLOCK.min(cols - k0) {
                let k = k0 + c;
                let (p, m) = (z[k], z[n - k]);
                // A(k) = (Z(k) + conj Z(n - k)) / 2, B(k) = (Z(k) - conj Z(n - k)) / 2i.
                pair[c] = Complex64::new(p.re + m.re, p.im - m.im) * half;
                pair[BLOCK + c] = Complex64::new(p.im + m.im, m.re - p.re) * half;
            }
        }
    }
}

/// V = (1/A) sum of the disc modes' energy terms, summed in packed order (the
/// same order, so the same bits, for any pass structure).
fn total(terms: &[f64], area: f64) -> f64 {
    let mut en = 0.0;
    for t in terms {
        en += t;
    }
    en / area
}

/// Two rows interleaved, (a_0 b_0 a_1 b_1 ...), seen as the complex row a + i b.
#[inline(always)]
fn as_complex(v: &mut [f64]) -> &mut [Complex64] {
    assert!(v.len().is_multiple_of(2));
    // SAFETY: Complex64 is repr(C) { re: f64, im: f64 }, with f64's alignment;
    // the slice covers the same bytes and borrows `v` mutably for as long.
    unsafe { std::slice::from_raw_parts_mut(v.as_mut_ptr().cast::<Complex64>(), v.len() / 2) }
}

#[inline(always)]
fn i_times(q: f64, z: Complex64) -> Complex64 {
    Complex64::new(-q * z.im, q * z.re)
}

#[inline(always)]
fn put(col: &mut [Complex64], d: &DiscMode, z: Complex64) {
    col[d.at as usize] = z;
    if d.conj != NO_CONJ {
        col[d.conj as usize] = z.conj();
    }
}

#[inline(always)]
fn zero_holes(col: &mut [Complex64], b: &ColBlock) {
    for r in &b.holes {
        col[r.clone()].fill(Complex64::new(0.0, 0.0));
    }
}

/// buf <- the block's tile of `mid`, column-major (one contiguous read).
#[inline(always)]
fn gather(buf: &mut [Complex64], mid: &[Complex64], b: &ColBlock, n: usize) {
    let tile = mid[b.j0 * n..(b.j0 + BLOCK) * n].chunks_exact(BLOCK);
    if b.width == BLOCK {
        let (c01, c23) = buf.split_at_mut(2 * n);
        let (c0, c1) = c01.split_at_mut(n);
        let (c2, c3) = c23.split_at_mut(n);
        for ((((v, a0), a1), a2), a3) in tile.zip(c0).zip(c1).zip(c2).zip(c3) {
            (*a0, *a1, *a2, *a3) = (v[0], v[1], v[2], v[3]);
        }
        return;
    }
    for (i, v) in tile.enumerate() {
        for c in 0..b.width {
            buf[c * n + i] = v[c];
        }
    }
}

/// The block's tile of `mid` <- buf (column-major).
#[inline(always)]
fn scatter(mid: &mut [Complex64], buf: &[Complex64], b: &ColBlock, n: usize) {
    let tile = mid[b.j0 * n..(b.j0 + BLOCK) * n].chunks_exact_mut(BLOCK);
    if b.width == BLOCK {
        let (c0, rest) = buf.split_at(n);
        let (c1, rest) = rest.split_at(n);
        let (c2, c3) = rest.split_at(n);
        for ((((v, a0), a1), a2), a3) in tile.zip(c0).zip(c1).zip(c2).zip(c3) {
            v.copy_from_slice(&[*a0, *a1, *a2, *a3]);
        }
        return;
    }
    for (i, v) in tile.enumerate() {
        for c in 0..b.width {
            v[c] = buf[c * n + i];
        }
    }
}

impl TetheredWork {
    /// Zero the force outside the disc (and on the phonons of the h-only model).
    fn clear(&self, out: &mut Fields) {
        let zero = Complex64::new(0.0, 0.0);
        for (c, o) in out.c.iter_mut().enumerate() {
            if c == 0 || (self.f.young.is_none() && c < 3) {
                for r in self.f.outside.iter() {
                    o[r.clone()].fill(zero);
                }
            } else {
                o.fill(zero);
            }
        }
    }
}

impl TetheredWork {
    /// The h-only force of V_eff = (Y/2) int Phi^2, through the Gaussian
    /// curvature: P^T_ij A_ij(q) = K(q)/q^2 with K = h_xx h_yy - h_xy^2, an
    /// identity of the product rule that holds exactly on the disc, where the
    /// dealiased products are the exact convolutions (docs/tethered.md,
    /// "Statics with the phonons integrated out"). Its variation gives
    /// dV/dh = d_xx(w h_yy) + d_yy(w h_xx) - 2 d_xy(w h_xy) with
    /// w(q) = Y Phi(q)/q^2. 8 real 2D transforms (the Hessian 3 inverse, K
    /// forward, w inverse, the products 3 forward) where the strain route of
    /// the full model takes 10.
    #[inline(always)]
    fn eval_effective(&mut self, x: &Fields, out: &mut Fields, energy: bool, y: f64) -> f64 {
        let TetheredWork {
            f,
            t,
            mid,
            grad,
            col,
            rows,
            scratch,
            terms,
        } = self;
        let (n, cols) = (f.n, f.cols);
        // 1. The Hessian of the disc modes -> column pass (3 inverse).
        for b in f.blocks.iter() {
            let len = b.width * n;
            let [cxx, cyy, cxy] = col;
            let (cxx, cyy, cxy) = (&mut cxx[..len], &mut cyy[..len], &mut cxy[..len]);
            for d in &b.modes {
                let h = x.c[0][d.m as usize];
                put(cxx, d, h * -(d.qx * d.qx));
                put(cyy, d, h * -(d.qy * d.qy));
                put(cxy, d, h * -(d.qx * d.qy));
            }
            for (a, c) in [cxx, cyy, cxy].into_iter().enumerate() {
                zero_holes(c, b);
                f.col_inv.process_with_scratch(c, scratch);
                scatter(&mut mid[a], c, b, n);
            }
        }
        // Row pass: the Hessian in real space, K two rows at a time -> its
        // row pass forward.
        for i in (0..n).step_by(2) {
            let rr = i * n..(i + 2) * n;
            for a in 0..3 {
                t.inverse2(&mid[a], i, cols, &mut grad[a][rr.clone()]);
            }
            let [hxx, hyy, hxy] = &*grad;
            for (((k, a), b), c) in rows[0]
                .iter_mut()
                .zip(&hxx[rr.clone()])
                .zip(&hyy[rr.clone()])
                .zip(&hxy[rr.clone()])
            {
                *k = a * b - c * c;
            }
            t.forward2(&mut rows[0], &mut mid[3], i, cols);
        }
        // 2. Column pass: Phi = K/q^2 on the disc, its energy, and w = Y Phi/q^2
        //    in place of K, straight back through the inverse column transform.
        //    As in the full model, each mode reads only its own offset first.
        for b in f.blocks.iter() {
            let c = &mut col[0][..b.width * n];
            gather(c, &mid[3], b, n);
            f.col_fwd.process_with_scratch(c, scratch);
            for d in &b.modes {
                let q2 = d.qx * d.qx + d.qy * d.qy;
                let phi = c[d.at as usize] / q2;
                put(c, d, phi * (y / q2));
                if energy {
                    // (Y/2)|Phi|^2 for q and -q.
                    terms[d.k as usize] = y * phi.norm_sqr();
                }
            }
            zero_holes(c, b);
            f.col_inv.process_with_scratch(c, scratch);
            scatter(&mut mid[3], c, b, n);
        }
        // 3. Row pass: w in real space, the products w h_ab in place of the
        //    Hessian, their row pass forward.
        for i in (0..n).step_by(2) {
            let rr = i * n..(i + 2) * n;
            t.inverse2(&mid[3], i, cols, &mut rows[0]);
            for a in 0..3 {
                let g = &mut grad[a][rr.clone()];
                for (v, w) in g.iter_mut().zip(&rows[0]) {
                    *v *= w;
                }
                t.forward2(g, &mut mid[a], i, cols);
            }
        }
        // 4. Column pass of the products; dV/dh = -q_x^2 P_yy - q_y^2 P_xx
        //    + 2 q_x q_y P_xy on the disc.
        for b in f.blocks.iter() {
            let len = b.width * n;
            let [pxx, pyy, pxy] = col;
            let (pxx, pyy, pxy) = (&mut pxx[..len], &mut pyy[..len], &mut pxy[..len]);
            for (a, c) in [&mut *pxx, &mut *pyy, &mut *pxy].into_iter().enumerate() {
                gather(c, &mid[a], b, n);
                f.col_fwd.process_with_scratch(c, scratch);
            }
            for d in &b.modes {
                let o = d.at as usize;
                out.c[0][d.m as usize] =
                    pyy[o] * -(d.qx * d.qx) - pxx[o] * (d.qy * d.qy) + pxy[o] * (2.0 * d.qx * d.qy);
            }
        }
        if energy { total(terms, f.area) } else { 0.0 }
    }
}

impl ForceWork for TetheredWork {
    fn eval(&mut self, x: &Fields, out: &mut Fields, energy: bool) -> f64 {
        self.clear(out);
        self.eval_on_support(x, out, energy)
    }

    /// Writes every disc mode of h (and of u_L, u_T in the full model), nothing else.
    fn eval_on_support(&mut self, x: &Fields, out: &mut Fields, energy: bool) -> f64 {
        self.route(x, out, energy, false)
    }

    /// The phonons' force alone (the full model, h not wanted) stops after
    /// the strain's transforms: 5 FFTs (the gradient 2 inverse, A 3 forward).
    /// The phonons' conditional mean given h needs only that.
    fn eval_components(&mut self, x: &Fields, out: &mut Fields, comps: &[usize]) {
        if self.f.young.is_some() || comps.contains(&0) {
            self.eval(x, out, false);
        } else {
            self.clear(out);
            self.route(x, out, false, true);
        }
    }
}

impl TetheredWork {
    /// The AVX2 build where the CPU has it, else the baseline one.
    fn route(&mut self, x: &Fields, out: &mut Fields, energy: bool, phonons_only: bool) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { self.eval_on_support_avx2(x, out, energy, phonons_only) };
        }
        self.eval_on_support_any(x, out, energy, phonons_only)
    }
}

impl TetheredWork {
    /// The whole evaluation but the FFT kernels (rustfft picks its own) compiled
    /// for AVX2: the disc loops, packing, products, gathers and scatters.
    /// Without FMA, so the same operations in the same order: the same bits as
    /// the baseline build (unit test). A 128^2 Rouse run took 2 - 3 % less CPU
    /// (three alternated pairs); the FFT benchmark did not resolve it.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn eval_on_support_avx2(
        &mut self,
        x: &Fields,
        out: &mut Fields,
        energy: bool,
        phonons_only: bool,
    ) -> f64 {
        self.eval_on_support_any(x, out, energy, phonons_only)
    }

    /// Inlined into both builds, with every helper it calls. `phonons_only`
    /// (full model): stop once the phonons' force is written.
    #[inline(always)]
    fn eval_on_support_any(
        &mut self,
        x: &Fields,
        out: &mut Fields,
        energy: bool,
        phonons_only: bool,
    ) -> f64 {
        if let Some(y) = self.f.young {
            return self.eval_effective(x, out, energy, y);
        }
        let TetheredWork {
            f,
            t,
            mid,
            grad,
            col,
            rows,
            scratch,
            terms,
        } = self;
        let (mu, lam) = (f.mu, f.lambda);
        let (n, cols) = (f.n, f.cols);
        // 1. Height gradient of the disc modes -> real space (2 inverse FFTs):
        //    column pass, disc modes put straight into the block's columns.
        for b in f.blocks.iter() {
            let len = b.width * n;
            let [gx, gy, _] = col;
            let (gx, gy) = (&mut gx[..len], &mut gy[..len]);
            for d in &b.modes {
                let h = x.c[0][d.m as usize];
                put(gx, d, i_times(d.qx, h));
                put(gy, d, i_times(d.qy, h));
            }
            for (g, c) in [gx, gy].into_iter().enumerate() {
                zero_holes(c, b);
                f.col_inv.process_with_scratch(c, scratch);
                scatter(&mut mid[g], c, b, n);
            }
        }
        // Row pass, then A_ij = d_i h d_j h / 2 two rows at a time -> row
        // pass of 3 forward FFTs.
        for i in (0..n).step_by(2) {
            let rr = i * n..(i + 2) * n;
            for g in 0..2 {
                t.inverse2(&mid[g], i, cols, &mut grad[g][rr.clone()]);
            }
            let [axx, ayy, axy] = &mut *rows;
            for ((((gx, gy), a), b), c) in grad[0][rr.clone()]
                .iter()
                .zip(&grad[1][rr.clone()])
                .zip(axx.iter_mut())
                .zip(ayy.iter_mut())
                .zip(axy.iter_mut())
            {
                *a = 0.5 * gx * gx;
                *b = 0.5 * gy * gy;
                *c = 0.5 * gx * gy;
            }
            for a in 0..3 {
                t.forward2(&mut rows[a], &mut mid[2 + a], i, cols);
            }
        }
        // 2. Column pass: the disc modes of A are S_ij; per disc mode the linear
        //    strain e_ij, stress, phonon force and energy; the stress replaces
        //    S in the block's columns, which go straight back through the
        //    inverse column transform (3 of them). Each mode reads only its
        //    own offset before writing it (its conjugate offset, on kx = 0,
        //    is ky > n/2, never a mode's own), so in place is safe.
        let re = |a: Complex64, b: Complex64| a.re * b.re + a.im * b.im;
        for b in f.blocks.iter() {
            let len = b.width * n;
            let [sa, sb, sc] = col;
            let (sa, sb, sc) = (&mut sa[..len], &mut sb[..len], &mut sc[..len]);
            for (a, c) in [&mut *sa, &mut *sb, &mut *sc].into_iter().enumerate() {
                gather(c, &mid[2 + a], b, n);
                f.col_fwd.process_with_scratch(c, scratch);
            }
            for d in &b.modes {
                let (o, m) = (d.at as usize, d.m as usize);
                let (sxx, syy, sxy) = (sa[o], sb[o], sc[o]);
                let strs = sxx + syy;
                // Phonon force -d_i tau_ij, tau = 2 mu S + lambda tr(S) 1.
                let txx = 2.0 * mu * sxx + lam * strs;
                let tyy = 2.0 * mu * syy + lam * strs;
                let txy = 2.0 * mu * sxy;
                let fx = -i_times(d.qx, txx) - i_times(d.qy, txy);
                let fy = -i_times(d.qx, txy) - i_times(d.qy, tyy);
                out.c[1][m] = fx * d.cx + fy * d.cy;
                out.c[2][m] = -fx * d.cy + fy * d.cx;
                if phonons_only {
                    continue;
                }
                let (ul, ut) = (x.c[1][m], x.c[2][m]);
                let ux = ul * d.cx - ut * d.cy;
                let uy = ul * d.cy + ut * d.cx;
                let exx = i_times(d.qx, ux);
                let eyy = i_times(d.qy, uy);
                let exy = 0.5 * (i_times(d.qx, uy) + i_times(d.qy, ux));
                // Full stress of the disc: 2 mu (e + S) + lambda tr(e + S) 1.
                let tr = exx + eyy + strs;
                put(sa, d, 2.0 * mu * (exx + sxx) + lam * tr);
                put(sb, d, 2.0 * mu * (eyy + syy) + lam * tr);
                put(sc, d, 2.0 * mu * (exy + sxy));
                if energy {
                    // (1/A) sum over the full plane; each packed disc mode is q and -q.
                    let tre = exx + eyy;
                    terms[d.k as usize] = 2.0
                        * (2.0 * mu * (re(exx, sxx) + re(eyy, syy) + 2.0 * re(exy, sxy))
                            + lam * re(tre, strs)
                            + mu * (sxx.norm_sqr() + syy.norm_sqr() + 2.0 * sxy.norm_sqr())
                            + 0.5 * lam * strs.norm_sqr());
                }
            }
            if phonons_only {
                continue;
            }
            for (a, c) in [sa, sb, sc].into_iter().enumerate() {
                zero_holes(c, b);
                f.col_inv.process_with_scratch(c, scratch);
                scatter(&mut mid[2 + a], c, b, n);
            }
        }
        if phonons_only {
            return 0.0;
        }
        // 3. Row pass: the stress in real space, V_j = sigma_ij d_i h two rows
        //    at a time, its row forward transforms (3 inverse, 2 forward in all).
        for i in (0..n).step_by(2) {
            let rr = i * n..(i + 2) * n;
            for a in 0..3 {
                t.inverse2(&mid[2 + a], i, cols, &mut rows[a]);
            }
            let [sxx, syy, sxy] = &*rows;
            let [hx, hy, _] = &mut *grad;
            for ((((gx, gy), a), b), c) in hx[rr.clone()]
                .iter_mut()
                .zip(hy[rr.clone()].iter_mut())
                .zip(sxx.iter())
                .zip(syy.iter())
                .zip(sxy.iter())
            {
                let vx = a * *gx + c * *gy;
                let vy = c * *gx + b * *gy;
                *gx = vx;
                *gy = vy;
            }
            for g in 0..2 {
                t.forward2(&mut grad[g][rr.clone()], &mut mid[g], i, cols);
            }
        }
        // 4. Column pass of V; F_h = -i q_j V_j on the disc.
        for b in f.blocks.iter() {
            let len = b.width * n;
            let [vx, vy, _] = col;
            let (vx, vy) = (&mut vx[..len], &mut vy[..len]);
            for (g, c) in [&mut *vx, &mut *vy].into_iter().enumerate() {
                gather(c, &mid[g], b, n);
                f.col_fwd.process_with_scratch(c, scratch);
            }
            for d in &b.modes {
                let o = d.at as usize;
                out.c[0][d.m as usize] = -i_times(d.qx, vx[o]) - i_times(d.qy, vy[o]);
            }
        }
        if energy { total(terms, f.area) } else { 0.0 }
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::Noise;

    fn random_fields(ms: &ModeSet, seed: u64, scale: [f64; 3]) -> Fields {
        let mut z = Noise::for_replica(seed, 0);
        let mut x = Fields::zeros(3, ms.len());
        for (c, f) in x.c.iter_mut().enumerate() {
            for (m, v) in f.iter_mut().enumerate() {
                let s = scale[c] / (1.0 + ms.q[m] * ms.q[m]);
                *v = Complex64::new(
                    s * z.normal(),
                    if ms.is_real(m) { 0.0 } else { s * z.normal() },
                );
            }
        }
        x
    }

    /// The two-rows-per-transform passes give the real transforms of each row
    /// (realfft, one row at a time) to rounding, on every disc column.
    #[test]
    fn row_pair_transforms_are_the_real_row_transforms() {
        use realfft::RealFftPlanner;
        // Offset of (kx, row i) in a tiled half-plane spectrum.
        let tiled =
            |kx: usize, i: usize, n: usize| (kx / BLOCK) * BLOCK * n + i * BLOCK + kx % BLOCK;
        for n in [4usize, 6, 12, 64] {
            let cols = n / 3 + 1;
            let mut cp = FftPlanner::new();
            let (fwd, inv) = (cp.plan_fft_forward(n), cp.plan_fft_inverse(n));
            let scratch = fwd
                .get_outofplace_scratch_len()
                .max(inv.get_outofplace_scratch_len());
            let z = Complex64::new(0.0, 0.0);
            let (norm, cell) = (0.37, 1.9);
            let mut t = RowFfts {
                fwd,
                inv,
                norm,
                cell,
                buf: vec![z; n],
                spec: vec![z; n],
                scratch: vec![z; scratch],
            };
            let tiles = cols.div_ceil(BLOCK);
            let mut noise = crate::noise::Noise::for_replica(11, n as u64);
            let mut mid = vec![z; tiles * BLOCK * n];
            for i in 0..n {
                for k in 0..cols {
                    mid[tiled(k, i, n)] = Complex64::new(noise.normal(), noise.normal());
                }
            }
            let mut rp = RealFftPlanner::<f64>::new();
            let (rf, ri) = (rp.plan_fft_forward(n), rp.plan_fft_inverse(n));
            let mut out = vec![0.0; 2 * n];
            let mut back = vec![z; tiles * BLOCK * n];
            for i in (0..n).step_by(2) {
                t.inverse2(&mid, i, cols, &mut out);
                let pair = out.clone();
                t.forward2(&mut out, &mut back, i, cols);
                for r in 0..2 {
                    let mut half = vec![z; n / 2 + 1];
                    for k in 0..cols {
                        half[k] = mid[tiled(k, i + r, n)];
                    }
                    half[0].im = 0.0;
                    let mut real = vec![0.0; n];
                    ri.process(&mut half, &mut real).unwrap();
                    let row = pair.iter().skip(r).step_by(2);
                    for (a, b) in row.zip(&real) {
                        assert!(
                            (a - norm * b).abs() < 1e-13 * n as f64,
                            "n {n} row {} inverse",
                            i + r
                        );
                    }
                    let mut spec = vec![z; n / 2 + 1];
                    rf.process(&mut real.clone(), &mut spec).unwrap();
                    for k in 0..cols {
                        let (a, b) = (back[tiled(k, i + r, n)], spec[k] * (cell * norm));
                        assert!(
                            (a - b).norm() < 1e-13 * n as f64,
                            "n {n} row {} kx {k} forward",
                            i + r
                        );
                    }
                }
            }
        }
    }

    /// dV = sum (2/A) Re(N conj(dx)) over complex packed modes (+ (1/A) N dx for
    /// real ones): the force is the exact gradient of the discrete energy.
    #[test]
    fn force_is_the_gradient_of_the_energy() {
        for (n, l) in [(12usize, 7.0), (16, 10.0)] {
            let ms = ModeSet::new(n, l);
            let f = TetheredForce::new(1.3, 0.7, &ms);
            let mut w = f.workspace();
            let x = random_fields(&ms, 5, [3.0, 0.4, 0.3]);
            let dx = random_fields(&ms, 6, [1.0, 0.2, 0.2]);
            let mut nf = Fields::zeros(3, ms.len());
            let mut scratch = Fields::zeros(3, ms.len());
            w.eval(&x, &mut nf, true);
            let mut predicted = 0.0;
            for c in 0..3 {
                for m in 0..ms.len() {
                    let wgt = if ms.is_real(m) { 1.0 } else { 2.0 };
                    let (a, b) = (nf.c[c][m], dx.c[c][m]);
                    predicted += wgt / ms.area * (a.re * b.re + a.im * b.im);
                }
            }
            let at = |eps: f64, w: &mut Box<dyn ForceWork>, s: &mut Fields| {
                let mut y = x.clone();
                for c in 0..3 {
                    for m in 0..ms.len() {
                        y.c[c][m] += dx.c[c][m] * eps;
                    }
                }
                w.eval(&y, s, true)
            };
            let h = 1e-4;
            // Fourth-order central difference.
            let fd = (-at(2.0 * h, &mut w, &mut scratch) + 8.0 * at(h, &mut w, &mut scratch)
                - 8.0 * at(-h, &mut w, &mut scratch)
                + at(-2.0 * h, &mut w, &mut scratch))
                / (12.0 * h);
            assert!(
                (fd - predicted).abs() < 1e-7 * predicted.abs().max(1e-3),
                "n = {n}: finite difference {fd} vs force {predicted}"
            );
            assert!(
                predicted.abs() > 1e-6,
                "the test direction must see the coupling"
            );
        }
    }

    /// The h-only effective force is the exact gradient of V_eff, and it is the
    /// full model at the phonons' conditional minimum u* = -N_u(h)/E_u:
    /// V_eff(h) = V(h, u*) + (harmonic phonon energy of u*) and F_eff(h) = F_h(h, u*)
    /// (the envelope theorem), to rounding. A wrong Young modulus (the bulk
    /// mu + lambda instead) fails both by O(1).
    #[test]
    fn effective_force_is_the_full_model_at_the_phonon_minimum() {
        let (mu, lam) = (1.3, 0.7);
        for (n, l) in [(12usize, 7.0), (16, 10.0)] {
            let ms = ModeSet::new(n, l);
            let full = TetheredForce::new(mu, lam, &ms);
            let eff = TetheredForce::new(mu, lam, &ms).effective();
            let (mut wf, mut we) = (full.workspace(), eff.workspace());
            let mut x = random_fields(&ms, 5, [3.0, 0.0, 0.0]);
            let mut nf = Fields::zeros(3, ms.len());
            wf.eval(&x, &mut nf, false);
            let mut harm = 0.0;
            for m in 0..ms.len() {
                let q2 = ms.q[m] * ms.q[m];
                let wgt = if ms.is_real(m) { 1.0 } else { 2.0 };
                for (c, e) in [(1, (2.0 * mu + lam) * q2), (2, mu * q2)] {
                    x.c[c][m] = -nf.c[c][m] / e;
                    harm += wgt * e * x.c[c][m].norm_sqr() / (2.0 * ms.area);
                }
            }
            let v_full = wf.eval(&x, &mut nf, true) + harm;
            let mut ne = Fields::zeros(1, ms.len());
            let v_eff = we.eval(&x, &mut ne, true);
            assert!(
                (v_full / v_eff - 1.0).abs() < 1e-10,
                "n = {n}: V(h, u*) = {v_full}, V_eff = {v_eff}"
            );
            let scale = nf.c[0].iter().map(|z| z.norm()).fold(0.0, f64::max);
            for m in 0..ms.len() {
                assert!((nf.c[0][m] - ne.c[0][m]).norm() < 1e-10 * scale);
            }
            // The phonons at u* feel no force: the minimum is stationary.
            let mut with_u = Fields::zeros(3, ms.len());
            wf.eval(&x, &mut with_u, false);
            for m in 0..ms.len() {
                let q2 = ms.q[m] * ms.q[m];
                let r = with_u.c[1][m] + x.c[1][m] * (2.0 * mu + lam) * q2;
                assert!(r.norm() < 1e-10 * scale.max(1.0));
            }
            // Deliberate error: Y replaced by mu + lambda is seen.
            let mut wrong = TetheredForce::new(mu, lam, &ms);
            wrong.young = Some(mu + lam);
            let v_wrong = wrong.workspace().eval(&x, &mut ne, true);
            assert!((v_wrong / v_full - 1.0).abs() > 0.1);
        }
    }

    /// The effective force is the exact gradient of V_eff (fourth-order finite difference).
    #[test]
    fn effective_force_is_the_gradient_of_the_effective_energy() {
        let ms = ModeSet::new(16, 10.0);
        let f = TetheredForce::new(1.3, 0.7, &ms).effective();
        let mut w = f.workspace();
        let x = random_fields(&ms, 7, [3.0, 0.0, 0.0]);
        let dx = random_fields(&ms, 8, [1.0, 0.0, 0.0]);
        let mut nf = Fields::zeros(1, ms.len());
        w.eval(&x, &mut nf, true);
        let mut predicted = 0.0;
        for m in 0..ms.len() {
            let wgt = if ms.is_real(m) { 1.0 } else { 2.0 };
            let (a, b) = (nf.c[0][m], dx.c[0][m]);
            predicted += wgt / ms.area * (a.re * b.re + a.im * b.im);
        }
        let mut at = |eps: f64| {
            let mut y = x.clone();
            for m in 0..ms.len() {
                y.c[0][m] += dx.c[0][m] * eps;
            }
            let mut s = Fields::zeros(1, ms.len());
            w.eval(&y, &mut s, true)
        };
        let h = 1e-4;
        let fd = (-at(2.0 * h) + 8.0 * at(h) - 8.0 * at(-h) + at(-2.0 * h)) / (12.0 * h);
        assert!(
            (fd - predicted).abs() < 1e-7 * predicted.abs().max(1e-3),
            "finite difference {fd} vs force {predicted}"
        );
        assert!(predicted.abs() > 1e-6);
    }

    /// V is quartic in h without phonons and zero without height.
    #[test]
    fn energy_is_quartic_and_vanishes_for_flat_sheets() {
        let ms = ModeSet::new(12, 7.0);
        let f = TetheredForce::new(1.0, 0.5, &ms);
        let mut w = f.workspace();
        let x = random_fields(&ms, 9, [2.0, 0.0, 0.0]);
        let mut out = Fields::zeros(3, ms.len());
        let e1 = w.eval(&x, &mut out, true);
        let mut x2 = x.clone();
        x2.c[0].iter_mut().for_each(|z| *z *= 2.0);
        let e2 = w.eval(&x2, &mut out, true);
        // No phonons: V = quartic in h.
        assert!((e2 / e1 - 16.0).abs() < 1e-9, "{e1} {e2}");
        // No height: V = 0 and no force.
        let u = random_fields(&ms, 10, [0.0, 1.0, 1.0]);
        let e0 = w.eval(&u, &mut out, true);
        assert!(e0.abs() < 1e-14);
        assert!(out.c.iter().flatten().all(|z| z.norm() < 1e-14));
    }

    /// `eval_on_support` into a buffer that only it has written since it was
    /// zeroed gives the bits of `eval` into a dirty buffer, full and h-only,
    /// and `support` is where the force lives: outside it, +0 in every component.
    #[test]
    fn eval_on_support_is_eval_on_a_zeroed_buffer() {
        let ms = ModeSet::new(24, 13.0);
        for f in [
            TetheredForce::new(1.1, 0.6, &ms),
            TetheredForce::new(1.1, 0.6, &ms).effective(),
        ] {
            let mut w = f.workspace();
            let mut kept = Fields::zeros(3, ms.len());
            for seed in 0..3 {
                let x = random_fields(&ms, 20 + seed, [3.0, 0.5, 0.4]);
                let mut dirty = random_fields(&ms, 40 + seed, [1.0, 1.0, 1.0]);
                let e_full = w.eval(&x, &mut dirty, true);
                let e_kept = w.eval_on_support(&x, &mut kept, true);
                assert_eq!(e_full.to_bits(), e_kept.to_bits());
                for (a, b) in dirty.c.iter().flatten().zip(kept.c.iter().flatten()) {
                    assert_eq!(
                        (a.re.to_bits(), a.im.to_bits()),
                        (b.re.to_bits(), b.im.to_bits())
                    );
                }
            }
            let inside = f.support().unwrap();
            let on = |m: usize| inside.iter().any(|r| r.contains(&m));
            assert!(
                kept.c[0]
                    .iter()
                    .enumerate()
                    .any(|(m, z)| on(m) && z.norm() > 0.0)
            );
            for c in &kept.c {
                for (m, z) in c.iter().enumerate() {
                    if !on(m) {
                        assert_eq!((z.re.to_bits(), z.im.to_bits()), (0, 0), "mode {m}");
                    }
                }
            }
        }
    }

    /// The AVX2 build of the evaluation gives the baseline build's bits, full
    /// and h-only (energy, every component and mode).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_evaluation_has_the_bits_of_the_baseline_one() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let ms = ModeSet::new(24, 13.0);
        for f in [
            TetheredForce::new(1.1, 0.6, &ms),
            TetheredForce::new(1.1, 0.6, &ms).effective(),
        ] {
            let mut w = f.work();
            let x = random_fields(&ms, 31, [3.0, 0.5, 0.4]);
            let (mut a, mut b) = (Fields::zeros(3, ms.len()), Fields::zeros(3, ms.len()));
            let ea = w.eval_on_support_any(&x, &mut a, true, false);
            // SAFETY: AVX2 is present (checked above).
            let eb = unsafe { w.eval_on_support_avx2(&x, &mut b, true, false) };
            assert_eq!(ea.to_bits(), eb.to_bits());
            for (p, q) in a.c.iter().flatten().zip(b.c.iter().flatten()) {
                assert_eq!(
                    (p.re.to_bits(), p.im.to_bits()),
                    (q.re.to_bits(), q.im.to_bits())
                );
            }
            assert!(a.c[0].iter().any(|z| z.norm() > 0.0));
        }
    }

    /// The phonons' force alone (5 FFTs) has the bits of the full evaluation's
    /// u_L, u_T (and is not zero); asking for h as well gives the full one.
    #[test]
    fn phonon_force_alone_has_the_full_evaluations_bits() {
        let ms = ModeSet::new(20, 11.0);
        let f = TetheredForce::new(0.9, 0.7, &ms);
        let mut w = f.work();
        let x = random_fields(&ms, 37, [2.5, 0.6, 0.3]);
        let nan = Complex64::new(f64::NAN, f64::NAN);
        let mut full = Fields::zeros(3, ms.len());
        w.eval(&x, &mut full, false);
        let mut part = Fields::zeros(3, ms.len());
        part.c.iter_mut().for_each(|c| c.fill(nan));
        w.eval_components(&x, &mut part, &[1, 2]);
        for c in 1..3 {
            for (p, q) in full.c[c].iter().zip(&part.c[c]) {
                assert_eq!(
                    (p.re.to_bits(), p.im.to_bits()),
                    (q.re.to_bits(), q.im.to_bits())
                );
            }
            assert!(full.c[c].iter().any(|z| z.norm() > 0.0));
        }
        let mut all = Fields::zeros(3, ms.len());
        w.eval_components(&x, &mut all, &[0, 1, 2]);
        assert!(
            full.c
                .iter()
                .flatten()
                .zip(all.c.iter().flatten())
                .all(|(p, q)| p == q)
        );
    }

    /// The lattice one-loop sum tends to the continuum 3 kT Y q^2/(16 pi kappa)
    /// for 1/L << q << the disc radius (corrections ~ (q/q_disc)^2 and lattice
    /// discreteness at small q index).
    #[test]
    fn one_loop_lattice_sum_tends_to_the_continuum() {
        let t = Tethered {
            kappa: 2.0,
            tension: 0.0,
            mu: 1.0,
            lambda: 0.5,
            kt: 1.0,
            friction_inplane: None,
            accelerated: false,
            phonons_integrated: false,
        };
        let ms = ModeSet::new(192, 100.0);
        for k in [(6, 0), (5, 4), (8, 3)] {
            let lat = t.sigma_one_loop_lattice(&ms, k);
            let dq = 2.0 * PI / ms.length;
            let q2 = ((k.0 * k.0 + k.1 * k.1) as f64) * dq * dq;
            let cont = 3.0 * young(1.0, 0.5) * q2 / (16.0 * PI * 2.0);
            assert!(
                (lat / cont - 1.0).abs() < 0.05,
                "k = {k:?}: lattice {lat} vs continuum {cont}"
            );
        }
    }
}
