//! Explicit schemes, stepping every dt: Euler–Maruyama and stochastic Heun with
//! the same noise in both stages. They are written as their literal stages (drift
//! evaluations), so their discretisation bias is the textbook one (PHYSICS.md §7):
//! stationary variance 1/(1 - x/2) (EM) and (2 - x)/(2 - x + x^2/2) (Heun) times
//! the exact one, x = rate*dt; both stable for x < 2.

use super::{BlockOps, Fields, Gap, Integrator, PerMode, noise_factor};
use crate::grid::ModeSet;
use crate::linalg::MAX_DIM;
use crate::noise::Noise;
use num_complex::Complex64;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scheme {
    EulerMaruyama,
    Heun,
}

/// Per-mode drift matrix M dt (M = Lambda E) and noise factor G, G G^T = 2 kT A dt Lambda
/// (with the 1/sqrt 2 split for complex modes).
struct BlockCoeffs {
    comps: Vec<usize>,
    mdt: PerMode,
    g: PerMode,
}

pub struct Explicit {
    scheme: Scheme,
    n_complex: usize,
    dt: f64,
    blocks: Vec<BlockCoeffs>,
}

impl Explicit {
    pub fn new(scheme: Scheme, ops: &[BlockOps], ms: &ModeSet, kt: f64, dt: f64) -> Self {
        let blocks = ops
            .iter()
            .map(|op| {
                let dim = op.energy.dim;
                let mut mdt = PerMode::new(dim, ms.len());
                let mut g = PerMode::new(dim, ms.len());
                for m in 0..ms.len() {
                    let split = if ms.is_real(m) {
                        1.0
                    } else {
                        std::f64::consts::FRAC_1_SQRT_2
                    };
                    let e = op.energy.get(m);
                    let l = op.mobility.get(m);
                    mdt.set(m, &l.mul(&e).scale(dt));
                    let c = noise_factor(&l);
                    g.set(m, &c.scale(split * (2.0 * kt * ms.area * dt).sqrt()));
                }
                BlockCoeffs {
                    comps: op.comps.clone(),
                    mdt,
                    g,
                }
            })
            .collect();
        Explicit {
            scheme,
            n_complex: ms.n_complex,
            dt,
            blocks,
        }
    }

    fn step(&self, x: &mut Fields, noise: &mut Noise) {
        for blk in &self.blocks {
            let dim = blk.mdt.dim;
            if dim == 1 {
                self.step_scalar(&mut x.c[blk.comps[0]], &blk.mdt.data, &blk.g.data, noise);
            } else {
                self.step_dense(x, blk, noise);
            }
        }
    }

    /// One step of a 1x1 block: drift f(x) = -M x.
    #[inline]
    fn step_scalar(&self, f: &mut [Complex64], mdt: &[f64], g: &[f64], noise: &mut Noise) {
        for (m, (z, (&a, &s))) in f.iter_mut().zip(mdt.iter().zip(g)).enumerate() {
            let real = m >= self.n_complex;
            let eta = Complex64::new(
                s * noise.normal(),
                if real { 0.0 } else { s * noise.normal() },
            );
            let drift0 = -*z * a; // f(x) dt
            match self.scheme {
                Scheme::EulerMaruyama => *z += drift0 + eta,
                Scheme::Heun => {
                    let pred = *z + drift0 + eta;
                    let drift1 = -pred * a; // f(x~) dt
                    *z += 0.5 * (drift0 + drift1) + eta;
                }
            }
        }
    }

    fn step_dense(&self, x: &mut Fields, blk: &BlockCoeffs, noise: &mut Noise) {
        let dim = blk.mdt.dim;
        let modes = x.c[blk.comps[0]].len();
        let zero = Complex64::new(0.0, 0.0);
        for m in 0..modes {
            let real = m >= self.n_complex;
            let mut x0 = [zero; MAX_DIM];
            let mut eta = [zero; MAX_DIM];
            let mut z = [zero; MAX_DIM];
            for (i, &c) in blk.comps.iter().enumerate() {
                x0[i] = x.c[c][m];
                z[i] = Complex64::new(noise.normal(), if real { 0.0 } else { noise.normal() });
            }
            let a = blk.mdt.get(m);
            let g = blk.g.get(m);
            // Small dense matrix-vector products: indices read like the formula.
            #[allow(clippy::needless_range_loop)]
            for i in 0..dim {
                for j in 0..dim {
                    eta[i] += z[j] * g.a[i][j];
                }
            }
            #[allow(clippy::needless_range_loop)]
            let drift = |v: &[Complex64; MAX_DIM]| {
                let mut r = [zero; MAX_DIM];
                for i in 0..dim {
                    for j in 0..dim {
                        r[i] -= v[j] * a.a[i][j];
                    }
                }
                r
            };
            let d0 = drift(&x0);
            let mut new = [zero; MAX_DIM];
            match self.scheme {
                Scheme::EulerMaruyama => {
                    for i in 0..dim {
                        new[i] = x0[i] + d0[i] + eta[i];
                    }
                }
                Scheme::Heun => {
                    let mut pred = [zero; MAX_DIM];
                    for i in 0..dim {
                        pred[i] = x0[i] + d0[i] + eta[i];
                    }
                    let d1 = drift(&pred);
                    for i in 0..dim {
                        new[i] = x0[i] + 0.5 * (d0[i] + d1[i]) + eta[i];
                    }
                }
            }
            for (i, &c) in blk.comps.iter().enumerate() {
                x.c[c][m] = if real {
                    Complex64::new(new[i].re, 0.0)
                } else {
                    new[i]
                };
            }
        }
    }
}

impl Integrator for Explicit {
    fn name(&self) -> &'static str {
        match self.scheme {
            Scheme::EulerMaruyama => "euler-maruyama",
            Scheme::Heun => "heun",
        }
    }
    fn advance(&self, x: &mut Fields, gap: Gap, noise: &mut Noise) {
        let Gap::Steps(k) = gap else {
            panic!("explicit schemes cannot draw independent samples; the plan never asks them to")
        };
        for _ in 0..k {
            self.step(x, noise);
        }
    }
    fn step_factor(&self, rate: f64) -> f64 {
        let x = rate * self.dt;
        match self.scheme {
            Scheme::EulerMaruyama => (1.0 - x).abs(),
            Scheme::Heun => (1.0 - x + 0.5 * x * x).abs(),
        }
    }
    fn jumps(&self) -> bool {
        false
    }
}

/// Closed-form stationary variance of a scheme relative to the exact one at x = rate*dt.
pub fn variance_ratio(scheme: Scheme, x: f64) -> f64 {
    match scheme {
        Scheme::EulerMaruyama => 1.0 / (1.0 - x / 2.0),
        Scheme::Heun => (2.0 - x) / (2.0 - x + x * x / 2.0),
    }
}

/// Largest stable dt of a scheme for a mode with (complex) rate lambda: the
/// amplification |R(lambda dt)| stays below 1, R(x) = 1 - x (EM) or 1 - x + x^2/2
/// (Heun). 2/lambda for a real rate; smaller for an underdamped one.
pub fn dt_limit(scheme: Scheme, lambda: num_complex::Complex64) -> f64 {
    let amp = |s: f64| {
        let x = lambda * s;
        match scheme {
            Scheme::EulerMaruyama => (1.0 - x).norm(),
            Scheme::Heun => (1.0 - x + x * x * 0.5).norm(),
        }
    };
    // Both regions are convex along the ray from 0: bisect on the first exit.
    let (mut lo, mut hi) = (0.0, 4.0 / lambda.norm());
    if amp(hi) < 1.0 {
        return hi;
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if amp(mid) < 1.0 { lo = mid } else { hi = mid }
    }
    lo
}
