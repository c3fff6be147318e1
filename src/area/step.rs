//! One exact step of the nearly planar Helfrich sheet at a tension sigma held
//! constant over the step, and the choice of sigma that conserves the excess area.
//!
//! Mode j (packed, PHYSICS.md §1) relaxes at g_j(sigma) = Lambda_j (kappa q^4 + sigma q^2);
//! over a step dt the exact Ornstein-Uhlenbeck map is
//! h' = e^{-g dt} h + sqrt(kT A Lambda (1 - e^{-2 g dt}) / g) zeta (zeta a unit normal,
//! complex for complex modes). With the area constraint, sigma is the root of
//! F(sigma) = alpha(h'(sigma)) - alpha_0, alpha = (1/2A) sum_q q^2 |h_q|^2 the excess
//! area. Without noise every term of alpha(h') falls with sigma, so F is convex and
//! strictly decreasing and Newton converges to machine precision; with noise the
//! root is bracketed and Newton falls back to bisection when it leaves the bracket.

use crate::grid::ModeSet;
use crate::kinetics::{Direction, Kinetics};

/// Per-mode constants of the sheet.
#[derive(Clone, Debug)]
pub struct Sheet {
    pub q2: Vec<f64>,
    pub mobility: Vec<f64>,
    /// Weight of |h_j|^2 in the excess area times A: 1 for a complex mode (it
    /// stands for q and -q), 1/2 for a real one.
    pub weight: Vec<f64>,
    pub n_complex: usize,
    pub kappa: f64,
    pub kt: f64,
    pub area: f64,
}

impl Sheet {
    pub fn new(ms: &ModeSet, kin: &Kinetics, kappa: f64, kt: f64) -> Self {
        let q2: Vec<f64> = ms.q.iter().map(|q| q * q).collect();
        Sheet {
            mobility: ms
                .q
                .iter()
                .map(|&q| kin.mobility(Direction::Normal, q))
                .collect(),
            weight: (0..ms.len())
                .map(|j| if ms.is_real(j) { 0.5 } else { 1.0 })
                .collect(),
            q2,
            n_complex: ms.n_complex,
            kappa,
            kt,
            area: ms.area,
        }
    }
    /// One entry per distinct |q| with the summed weights: exact for a field that
    /// depends on |q| only (the deterministic bump stays isotropic), ~4x fewer entries.
    pub fn radial(ms: &ModeSet, kin: &Kinetics, kappa: f64, kt: f64) -> Self {
        let mut groups: std::collections::BTreeMap<i64, f64> = Default::default();
        for j in 0..ms.len() {
            *groups.entry(ms.k2(j)).or_default() += if ms.is_real(j) { 0.5 } else { 1.0 };
        }
        let dq = 2.0 * std::f64::consts::PI / ms.length;
        let q2: Vec<f64> = groups.keys().map(|&k2| dq * dq * k2 as f64).collect();
        Sheet {
            mobility: q2
                .iter()
                .map(|&q2| kin.mobility(Direction::Normal, q2.sqrt()))
                .collect(),
            weight: groups.values().copied().collect(),
            n_complex: 0,
            q2,
            kappa,
            kt,
            area: ms.area,
        }
    }
    pub fn len(&self) -> usize {
        self.q2.len()
    }
    pub fn is_empty(&self) -> bool {
        self.q2.is_empty()
    }
    /// Relaxation rate of mode j at tension sigma.
    pub fn rate(&self, j: usize, sigma: f64) -> f64 {
        self.mobility[j] * self.q2[j] * (self.kappa * self.q2[j] + sigma)
    }
}

/// Packed amplitudes (re, im); im = 0 for the real modes.
pub type Field = Vec<(f64, f64)>;

/// Excess area (1/2A) sum_q q^2 |h_q|^2 [length^2].
pub fn excess_area(sh: &Sheet, h: &Field) -> f64 {
    let s: f64 = h
        .iter()
        .enumerate()
        .map(|(j, (a, b))| sh.weight[j] * sh.q2[j] * (a * a + b * b))
        .sum();
    s / sh.area
}

/// Kinetics-weighted moment sum_q Lambda q^{2n} |h_q|^2 (packed weights).
pub fn weighted_moment(sh: &Sheet, h: &Field, n: i32) -> f64 {
    h.iter()
        .enumerate()
        .map(|(j, (a, b))| sh.weight[j] * sh.mobility[j] * sh.q2[j].powi(n) * (a * a + b * b))
        .sum()
}

/// Lowest-order multiplier (Foltin eq. 31 with the kinetics in the moments):
/// d alpha/dt = -(1/A) sum Lambda q^2 (kappa q^4 + sigma q^2) |h|^2 = 0 gives
/// sigma_0 = -kappa sum Lambda q^6 |h|^2 / sum Lambda q^4 |h|^2 (Rouse: -kappa M3/M2).
pub fn sigma_moments(sh: &Sheet, h: &Field) -> f64 {
    -sh.kappa * weighted_moment(sh, h, 3) / weighted_moment(sh, h, 2)
}

/// phi(g) = (1 - e^{-2 g dt}) / g and d phi / dg, with the series near g = 0.
fn phi(g: f64, dt: f64) -> (f64, f64) {
    let x = g * dt;
    if x.abs() < 1e-5 {
        (
            2.0 * dt * (1.0 - x + 2.0 / 3.0 * x * x),
            2.0 * dt * dt * (-1.0 + 4.0 / 3.0 * x),
        )
    } else {
        let e = (-2.0 * x).exp();
        let p = -(-2.0 * x).exp_m1() / g;
        (p, (2.0 * dt * e - p) / g)
    }
}

/// Fixman stiffness per mode, kT A Lambda_j q_j^4 / (2P), P = sum_k weight_k Lambda_k q_k^4 |h_k|^2:
/// the drift of the potential kT ln|grad alpha|_Lambda, frozen over a step. Without it the
/// projection onto alpha = alpha_0 samples exp(-H/kT) times the surface measure (metric
/// 1/Lambda) instead of exp(-H/kT) delta(alpha - alpha_0) (docs/area-constraint.md).
pub fn fixman(sh: &Sheet, h: &Field) -> Vec<f64> {
    let p = weighted_moment(sh, h, 2);
    (0..sh.len())
        .map(|j| sh.kt * sh.area * sh.mobility[j] * sh.q2[j] * sh.q2[j] / (2.0 * p))
        .collect()
}

/// The step's decay and noise factor of mode j at tension sigma (plus the extra
/// stiffness `extra[j]` if given), with their derivatives in sigma: (d, dd/dsigma, b, db/dsigma).
fn factors(
    sh: &Sheet,
    j: usize,
    sigma: f64,
    dt: f64,
    noise: bool,
    extra: &[f64],
) -> (f64, f64, f64, f64) {
    let lq2 = sh.mobility[j] * sh.q2[j];
    let g = sh.rate(j, sigma) + extra.get(j).map_or(0.0, |e| sh.mobility[j] * e);
    let d = (-g * dt).exp();
    let dd = -lq2 * dt * d;
    if !noise {
        return (d, dd, 0.0, 0.0);
    }
    let (p, dp) = phi(g, dt);
    // Per real component: complex modes split the variance over re and im.
    let c = sh.kt * sh.area * sh.mobility[j] * if j < sh.n_complex { 0.5 } else { 1.0 };
    let b = (c * p).sqrt();
    (d, dd, b, b * dp / (2.0 * p) * lq2)
}

/// Excess area after the step at tension sigma and its derivative in sigma.
fn area_after(
    sh: &Sheet,
    h: &Field,
    z: &[(f64, f64)],
    sigma: f64,
    dt: f64,
    extra: &[f64],
) -> (f64, f64) {
    let noise = !z.is_empty();
    let (mut f, mut df) = (0.0, 0.0);
    for (j, &(a, b)) in h.iter().enumerate() {
        let (d, dd, bn, dbn) = factors(sh, j, sigma, dt, noise, extra);
        let (za, zb) = if noise { z[j] } else { (0.0, 0.0) };
        let (ra, rb) = (d * a + bn * za, d * b + bn * zb);
        let (sa, sb) = (dd * a + dbn * za, dd * b + dbn * zb);
        let w = sh.weight[j] * sh.q2[j];
        f += w * (ra * ra + rb * rb);
        df += 2.0 * w * (ra * sa + rb * sb);
    }
    (f / sh.area, df / sh.area)
}

/// Apply the step at tension sigma (z empty: no noise; extra empty: no extra stiffness).
pub fn apply(sh: &Sheet, h: &mut Field, z: &[(f64, f64)], sigma: f64, dt: f64, extra: &[f64]) {
    let noise = !z.is_empty();
    for (j, x) in h.iter_mut().enumerate() {
        let (d, _, bn, _) = factors(sh, j, sigma, dt, noise, extra);
        let (za, zb) = if noise { z[j] } else { (0.0, 0.0) };
        *x = (d * x.0 + bn * za, d * x.1 + bn * zb);
    }
}

/// The tension that makes the excess area after the step equal to `target`,
/// starting from `guess`: Newton, and bracketed Newton with bisection if plain
/// Newton fails (only possible with noise). Returns (sigma, evaluations).
pub fn solve_sigma(
    sh: &Sheet,
    h: &Field,
    z: &[(f64, f64)],
    target: f64,
    guess: f64,
    dt: f64,
    extra: &[f64],
) -> (f64, usize) {
    // Far below the 1e-10 the tests ask; rounding of the sum is ~1e-16 sqrt(modes).
    let tol = 1e-13 * target;
    let f = |s: f64| {
        let (a, da) = area_after(sh, h, z, s, dt, extra);
        (a - target, da)
    };
    let mut s = guess;
    let mut evals = 0;
    for _ in 0..30 {
        let (fs, dfs) = f(s);
        evals += 1;
        if fs.abs() <= tol {
            return (s, evals);
        }
        let next = s - fs / dfs;
        // Stop where F is not decreasing (or is NaN): only possible with noise.
        if dfs.partial_cmp(&0.0) != Some(std::cmp::Ordering::Less) || !next.is_finite() {
            break;
        }
        if (next - s).abs() <= 1e-15 * s.abs() {
            return (next, evals);
        }
        s = next;
    }
    // Bracket: F(lo) > 0 > F(hi). F -> -target as sigma -> +inf and grows without
    // bound as sigma -> -inf (the modes grow), so the expansion ends.
    let scale = sh.kappa * sh.q2.iter().cloned().fold(f64::INFINITY, f64::min);
    let mut step = guess.abs().max(scale);
    let (mut lo, mut hi) = (guess, guess);
    while f(lo).0 <= 0.0 {
        lo -= step;
        step *= 2.0;
        evals += 1;
        assert!(evals < 4000, "area constraint: no tension bracket below");
    }
    step = guess.abs().max(scale);
    while f(hi).0 >= 0.0 {
        hi += step;
        step *= 2.0;
        evals += 1;
        assert!(evals < 4000, "area constraint: no tension bracket above");
    }
    s = 0.5 * (lo + hi);
    for _ in 0..400 {
        let (fs, dfs) = f(s);
        evals += 1;
        if fs.abs() <= tol {
            break;
        }
        if fs > 0.0 {
            lo = s;
        } else {
            hi = s;
        }
        let newton = s - fs / dfs;
        let next = if dfs < 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if next == s || hi - lo <= 1e-15 * s.abs() {
            break;
        }
        s = next;
    }
    (s, evals)
}
