//! A Gaussian bump on the nearly planar sheet, relaxed deterministically (noise
//! off): its characteristic length L(t) = Q1^{-1/2}, Q1 = M2/M1 (M_n = sum_q q^{2n} |h_q|^2),
//! against the continuum solution of Foltin eqs. 32-33 and the asymptotic law
//! L ~ t^{1/4} ln(t/t0)^{-1/4} (eq. 45; t^{1/4} without the constraint).

use super::step::{Field, Sheet};
use crate::kinetics::{Direction, Kinetics};
use std::f64::consts::PI;

/// h(x) = height exp(-|x|^2/(2 w^2)) centred at the origin: its continuum transform
/// h_q = 2 pi w^2 height exp(-q^2 w^2 / 2) at the grid's q (the periodic sum of
/// images in real space; real, as the bump is even).
pub fn initial(q: &[f64], width: f64, height: f64) -> Field {
    q.iter()
        .map(|&q| {
            (
                2.0 * PI * width * width * height * (-0.5 * q * q * width * width).exp(),
                0.0,
            )
        })
        .collect()
}

/// Smallest value the bump's start moments (and excess area) may have: 1e-200
/// leaves a factor 1e108 above the smallest normal float (2.2e-308) for their decay
/// during the run; below it |h_q|^2 loses digits, then underflows to 0.
pub const MOMENT_FLOOR: f64 = 1e-200;

/// The smallest `run.bump_height` on this sheet: the one at which the least of
/// M1, M2, the kinetics-weighted M2 and M3 and the excess area of the start (each
/// height^2 times its value at a reference height) equals MOMENT_FLOOR. 0 when the
/// reference values say nothing (not finite and positive).
pub fn smallest_height(sh: &Sheet, width: f64) -> f64 {
    let q: Vec<f64> = sh.q2.iter().map(|x| x.sqrt()).collect();
    // Reference height: the transform at q = 0 is 1, so no square overflows.
    let h_ref = 1.0 / (2.0 * PI * width * width);
    let h = initial(&q, width, h_ref);
    let least = [
        moment(sh, &h, 1),
        moment(sh, &h, 2),
        super::step::weighted_moment(sh, &h, 2),
        super::step::weighted_moment(sh, &h, 3),
        super::step::excess_area(sh, &h),
    ]
    .into_iter()
    .fold(f64::INFINITY, f64::min);
    if least.is_finite() && least > 0.0 {
        h_ref * (MOMENT_FLOOR / least).sqrt()
    } else {
        0.0
    }
}

/// Plain moment sum_q q^{2n} |h_q|^2 (packed weights).
pub fn moment(sh: &Sheet, h: &Field, n: i32) -> f64 {
    h.iter()
        .enumerate()
        .map(|(j, (a, b))| sh.weight[j] * sh.q2[j].powi(n) * (a * a + b * b))
        .sum()
}

/// L = (M1/M2)^{1/2}.
pub fn length(sh: &Sheet, h: &Field) -> f64 {
    (moment(sh, h, 1) / moment(sh, h, 2)).sqrt()
}

/// d ln L / d ln t by centred differences (NaN at the two ends).
pub fn exponent(t: &[f64], l: &[f64]) -> Vec<f64> {
    let n = t.len();
    (0..n)
        .map(|i| {
            if i == 0 || i + 1 == n {
                f64::NAN
            } else {
                (l[i + 1] / l[i - 1]).ln() / (t[i + 1] / t[i - 1]).ln()
            }
        })
        .collect()
}

/// The continuum (infinite plane) problem of the same bump, written from Foltin's
/// eq. 32 with the kinetics inside: |h_k(t)|^2 = |h_k(0)|^2 exp(-2 Lambda(k) (kappa k^4 t +
/// k^2 S(t))), S(t) = int_0^t sigma, sigma = -kappa int Lambda k^7 |h|^2 / int Lambda k^5 |h|^2
/// (the radial moments of the kinetics-weighted eq. 31), or S = sigma t at a fixed
/// tension. Radial Simpson quadrature; S(t) by RK4 on the run's own time grid.
pub struct Continuum {
    k: Vec<f64>,
    lam: Vec<f64>,
    base: Vec<f64>,
    kappa: f64,
}

impl Continuum {
    pub fn new(kin: &Kinetics, kappa: f64, width: f64) -> Self {
        let kmax = 7.0 / width;
        let n = 4000;
        let hk = kmax / n as f64;
        let mut k = vec![];
        let mut lam = vec![];
        let mut base = vec![];
        // k = 0 contributes nothing to the moments used (n >= 1): start at 1.
        for i in 1..=n {
            let x = i as f64 * hk;
            let simpson = if i == n {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            } * hk
                / 3.0;
            k.push(x);
            lam.push(kin.mobility(Direction::Normal, x));
            base.push(simpson * (-x * x * width * width).exp());
        }
        Continuum {
            k,
            lam,
            base,
            kappa,
        }
    }

    /// (M1, M2, Lambda-weighted M2, Lambda-weighted M3) at (t, S).
    fn moments(&self, t: f64, s: f64) -> [f64; 4] {
        let mut m = [0.0; 4];
        for i in 0..self.k.len() {
            let k = self.k[i];
            let k2 = k * k;
            let w = self.base[i]
                * (-2.0 * self.lam[i] * (self.kappa * k2 * k2 * t + k2 * s)).exp()
                * k
                * k2;
            m[0] += w;
            m[1] += w * k2;
            m[2] += w * k2 * self.lam[i];
            m[3] += w * k2 * k2 * self.lam[i];
        }
        m
    }

    fn sigma(&self, t: f64, s: f64) -> f64 {
        let m = self.moments(t, s);
        -self.kappa * m[3] / m[2]
    }

    /// L(t) at the given increasing times (from t = 0): with the constraint, or at
    /// the fixed tension `tension` (None: constrained).
    pub fn lengths(&self, times: &[f64], tension: Option<f64>) -> Vec<f64> {
        let mut out = vec![];
        let (mut t, mut s) = (0.0f64, 0.0f64);
        for &t1 in times {
            match tension {
                Some(sig) => s = sig * t1,
                None => {
                    // Substeps of at most 1% of t (and a fixed small one at the start).
                    let sub = (((t1 - t) / (0.01 * t1.max(1e-300))).ceil() as usize).clamp(1, 100);
                    let h = (t1 - t) / sub as f64;
                    for _ in 0..sub {
                        let k1 = self.sigma(t, s);
                        let k2 = self.sigma(t + h / 2.0, s + h / 2.0 * k1);
                        let k3 = self.sigma(t + h / 2.0, s + h / 2.0 * k2);
                        let k4 = self.sigma(t + h, s + h * k3);
                        s += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
                        t += h;
                    }
                }
            }
            t = t1;
            let m = self.moments(t1, s);
            out.push((m[0] / m[1]).sqrt());
        }
        out
    }
}

/// Foltin's asymptotic law for Rouse kinetics (Lambda = 1/zeta): with the constraint
/// 1/B = Lambda kappa t Q1^2 -> ln(t/t0)/2 (eqs. 40-45), i.e.
/// L = (2 Lambda kappa t / ln(t/t0))^{1/4} and d ln L/d ln t = 1/4 - 1/(4 ln(t/t0));
/// without it (sigma = 0) L = (2 Lambda kappa t)^{1/4} / Gamma(3/2)^{1/2} and exponent 1/4.
/// t0 is the law's one free constant, matched to the continuum solution `l_end`
/// at the last time (never to the simulation).
pub fn asymptotic(
    times: &[f64],
    lambda_kappa: f64,
    constrained: bool,
    l_end: f64,
) -> (Vec<f64>, Vec<f64>, f64) {
    let gamma_3_2 = PI.sqrt() / 2.0;
    if constrained {
        let te = *times.last().unwrap();
        let t0 = te * (-2.0 * lambda_kappa * te / l_end.powi(4)).exp();
        let l = times
            .iter()
            .map(|&t| (2.0 * lambda_kappa * t / (t / t0).ln()).powf(0.25))
            .collect();
        let e = times.iter().map(|&t| 0.25 - 0.25 / (t / t0).ln()).collect();
        (l, e, t0)
    } else {
        let l = times
            .iter()
            .map(|&t| (2.0 * lambda_kappa * t).powf(0.25) / gamma_3_2.sqrt())
            .collect();
        (l, vec![0.25; times.len()], f64::NAN)
    }
}
