//! Statics of the fixed-area ensemble, exp(-H/kT) delta(alpha(h) - alpha_0), next to
//! the fixed-tension one (docs/area-constraint.md).
//!
//! In the fixed-tension ensemble the packed modes are independent and
//! y_j = weight_j q_j^2 |h_j|^2 / A (their share of the excess area alpha) is Gamma
//! distributed with shape k_j = weight_j (1 complex, 1/2 real) and scale
//! theta_j = kT / (kappa q_j^2 + sigma). Conditioning on sum_j y_j = alpha_0 gives a law
//! that no longer depends on sigma; its spectrum is
//! E[y_j | alpha_0] = int du e^{G(iu)} k_j theta_j / (1 + i u theta_j) / int du e^{G(iu)},
//! G(s) = s alpha_0 - sum_k k_k ln(1 + s theta_k), with theta at the saddle tension
//! sigma* where sum_k k_k theta_k = alpha_0 (then s = 0 is the saddle point). The integral
//! is done exactly (trapezoid after u = sinh(v)/sqrt(V), exponentially convergent).
//! To first order in 1/N the relative change from the fixed-tension spectrum at sigma* is
//! -theta_j^2/V + theta_j T3/V^2 with V = sum k theta^2, T3 = sum k theta^3: the modes
//! that carry most of the area's variance (the lowest ones) are suppressed.

use super::step::Sheet;

/// theta_j = kT/(kappa q^2 + sigma): mean share of the excess area per unit shape.
fn theta(sh: &Sheet, sigma: f64) -> Vec<f64> {
    sh.q2
        .iter()
        .map(|q2| sh.kt / (sh.kappa * q2 + sigma))
        .collect()
}

/// Mean excess area at a fixed tension: sum_j k_j theta_j = sum_j weight_j q_j^2 S_j.
pub fn mean_area(sh: &Sheet, sigma: f64) -> f64 {
    theta(sh, sigma)
        .iter()
        .zip(&sh.weight)
        .map(|(t, k)| k * t)
        .sum()
}

/// The saddle tension sigma*: the fixed tension whose mean excess area is alpha_0
/// (mean_area falls monotonically from +inf at -kappa q_min^2 to 0).
pub fn saddle_tension(sh: &Sheet, alpha0: f64) -> f64 {
    let qmin2 = sh.q2.iter().cloned().fold(f64::INFINITY, f64::min);
    let mut lo = -sh.kappa * qmin2;
    let mut hi = sh.kappa * qmin2;
    while mean_area(sh, hi) > alpha0 {
        hi = 2.0 * hi + sh.kappa * qmin2;
    }
    for _ in 0..300 {
        let mid = 0.5 * (lo + hi);
        if mid == lo || mid == hi {
            break;
        }
        if mean_area(sh, mid) > alpha0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Fixed-tension spectrum S_j = kT / (kappa q^4 + sigma q^2) per packed mode.
pub fn fixed_tension_spectrum(sh: &Sheet, sigma: f64) -> Vec<f64> {
    sh.q2
        .iter()
        .map(|q2| sh.kt / (sh.kappa * q2 * q2 + sigma * q2))
        .collect()
}

/// Exact fixed-area spectrum S_j = E[y_j | alpha_0] / (k_j q_j^2) per packed mode.
pub fn fixed_area_spectrum(sh: &Sheet, alpha0: f64) -> Vec<f64> {
    let sigma = saddle_tension(sh, alpha0);
    let th = theta(sh, sigma);
    let k = &sh.weight;
    let v: f64 = th.iter().zip(k).map(|(t, k)| k * t * t).sum();
    let u0 = 1.0 / v.sqrt();
    let n = th.len();
    let mut num = vec![0.0f64; n];
    let mut den = 0.0f64;
    // Step in v: 0.01 where the integrand is smooth (spectral accuracy of the trapezoid
    // rule), and at most 0.01 rad of the phase u alpha_0 in the oscillating power-law
    // tail that few modes leave (trapezoid with the local step's weight).
    let step = |v: f64| 0.01f64.min(0.01 / (u0 * v.cosh() * alpha0));
    let mut vv = 0.0f64;
    let mut h_prev = 0.0f64;
    let mut m = 0usize;
    loop {
        let h_next = step(vv);
        let u = u0 * vv.sinh();
        let jac = u0 * vv.cosh() * 0.5 * (h_prev + h_next);
        // G(iu) = i u alpha0 - sum k ln(1 + i u theta).
        let (mut re, mut im) = (0.0, u * alpha0);
        for j in 0..n {
            let x = u * th[j];
            re -= k[j] * 0.5 * x.ln_1p_sq();
            im -= k[j] * x.atan();
        }
        let mag = re.exp() * jac;
        let (c, s) = (im.cos(), im.sin());
        den += mag * c;
        for j in 0..n {
            // Re[e^{G} k theta / (1 + i u theta)] = k theta (c + x s)/(1 + x^2) |e^G|.
            let x = u * th[j];
            num[j] += mag * k[j] * th[j] * (c + x * s) / (1.0 + x * x);
        }
        if (re < -32.0 && m > 10) || m > 20_000_000 {
            break;
        }
        m += 1;
        vv += h_next;
        h_prev = h_next;
    }
    (0..n).map(|j| num[j] / den / (k[j] * sh.q2[j])).collect()
}

/// The 1/N expansion of [`fixed_area_spectrum`] (for the docs and the summary).
pub fn fixed_area_first_order(sh: &Sheet, alpha0: f64) -> Vec<f64> {
    let sigma = saddle_tension(sh, alpha0);
    let th = theta(sh, sigma);
    let v: f64 = th.iter().zip(&sh.weight).map(|(t, k)| k * t * t).sum();
    let t3: f64 = th.iter().zip(&sh.weight).map(|(t, k)| k * t * t * t).sum();
    fixed_tension_spectrum(sh, sigma)
        .iter()
        .zip(&th)
        .map(|(s, t)| s * (1.0 - t * t / v + t * t3 / (v * v)))
        .collect()
}

trait Ln1pSq {
    fn ln_1p_sq(self) -> f64;
}
impl Ln1pSq for f64 {
    /// ln(1 + x^2) without overflow for large x.
    fn ln_1p_sq(self) -> f64 {
        if self.abs() > 1e150 {
            2.0 * self.abs().ln()
        } else {
            (self * self).ln_1p()
        }
    }
}
