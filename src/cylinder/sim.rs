//! The cylinder's modes as independent exact Ornstein-Uhlenbeck processes (one
//! complex amplitude per (n >= 0, m >= 0), real for (0, 0)), or their deterministic
//! relaxation / growth. A compact path of its own: the planar engine's grid,
//! observers and checkpoints assume a square box of q vectors.

use super::theory::{is_kept, mobility, stiffness};
use crate::error::{Error, Result};
use crate::noise::Noise;
use crate::scene::cylinder::CylinderScene;
use rayon::prelude::*;

/// One mode of the run: indices, physical q, the simulation's rate and variance.
#[derive(Clone, Debug)]
pub struct Mode {
    pub n: u64,
    pub m: u64,
    pub q: f64,
    /// Rate from the composed operator (mobility x stiffness), 1/time.
    pub rate: f64,
    /// Equilibrium <|xi|^2> = kT / (A eps), length^2 (NaN when eps <= 0).
    pub variance: f64,
    /// Real components: 1 for (0, 0), else 2.
    pub comps: usize,
    /// Lag of the rate estimator, steps.
    pub lag: usize,
}

/// The modes of a scene, in output order (n outer, m inner).
pub fn modes(s: &CylinderScene) -> Vec<Mode> {
    let r = s.radius;
    let dp = s.reduced_pressure();
    let scale = s.kappa / r.powi(4);
    let mut out = vec![];
    for n in 0..=s.max_n {
        for m in 0..=s.max_m {
            if !is_kept(n, m, s.area_conservation) {
                continue;
            }
            let q = 2.0 * std::f64::consts::PI * m as f64 / s.length;
            let (nf, qr) = (n as f64, q * r);
            let eps = scale * stiffness(nf, qr, dp);
            let rate = mobility(nf, qr, s.area_conservation) * eps / s.friction;
            let variance = if eps > 0.0 {
                s.kt / (s.area() * eps)
            } else {
                f64::NAN
            };
            // About one relaxation time, so the lagged correlation is near 1/e.
            let lag = (1.0 / (rate.abs() * s.dt)).round().clamp(1.0, 10_000.0) as usize;
            // Stochastic runs have steps >= 4 (MIN_STEPS), so this is >= 1 there.
            let lag = lag.min((s.steps as usize / 4).max(1));
            out.push(Mode {
                n,
                m,
                q,
                rate,
                variance,
                comps: if n == 0 && m == 0 { 1 } else { 2 },
                lag,
            });
        }
    }
    out
}

/// One replica's sums per mode: time mean of |xi|^2, and the lagged products.
#[derive(Clone, Debug, Default)]
pub struct Sums {
    pub sq: f64,
    pub count: f64,
    pub lag_num: f64,
    pub lag_den: f64,
}

/// Run replica `rep` of the stochastic ensemble: exact OU update per component.
pub fn replica(s: &CylinderScene, modes: &[Mode], rep: u64) -> Vec<Sums> {
    let mut noise = Noise::for_replica(s.seed, rep);
    let mut out = Vec::with_capacity(modes.len());
    // Modes in a fixed order from one stream: the bits do not depend on threads.
    for md in modes {
        let decay = (-md.rate * s.dt).exp();
        let var_c = md.variance / md.comps as f64;
        let kick = (var_c * (1.0 - decay * decay)).sqrt();
        let mut x: Vec<f64> = (0..md.comps)
            .map(|_| var_c.sqrt() * noise.normal())
            .collect();
        for _ in 0..s.equilibration {
            for xi in x.iter_mut() {
                *xi = decay * *xi + kick * noise.normal();
            }
        }
        let ring_len = md.lag + 1;
        let mut ring = vec![0.0; ring_len * md.comps];
        let mut sums = Sums::default();
        for t in 0..s.steps as usize {
            for xi in x.iter_mut() {
                *xi = decay * *xi + kick * noise.normal();
            }
            let slot = t % ring_len;
            let mut sq = 0.0;
            for (c, xi) in x.iter().enumerate() {
                sq += xi * xi;
                ring[slot * md.comps + c] = *xi;
            }
            sums.sq += sq;
            sums.count += 1.0;
            if t >= md.lag {
                let old = (t - md.lag) % ring_len;
                for (c, xi) in x.iter().enumerate() {
                    let x0 = ring[old * md.comps + c];
                    sums.lag_num += x0 * xi;
                    sums.lag_den += x0 * x0;
                }
            }
        }
        out.push(sums);
    }
    out
}

/// The whole stochastic ensemble, replica by replica in order.
pub fn ensemble(s: &CylinderScene, modes: &[Mode]) -> Vec<Vec<Sums>> {
    (0..s.replicas)
        .into_par_iter()
        .map(|r| replica(s, modes, r))
        .collect()
}

/// A deterministic amplitude is used only while it stays in [FLOOR, 1/FLOOR]:
/// normal floats (down to 2.2e-308) carry full precision, and 1e-290 leaves a
/// margin of 1e18 above the subnormal range (where precision is lost, then the
/// amplitude underflows to 0) and below overflow.
pub const FLOOR: f64 = 1e-290;
/// [FLOOR, 1/FLOOR] as printed in messages.
pub const RANGE: &str = "[1e-290, 1e290]";

/// Deterministic run from amplitude 1: the amplitude after each step, for
/// `run.steps` steps or, for a mode that would leave [FLOOR, 1/FLOOR] earlier,
/// up to the last step inside it. Returns (amplitude, steps taken).
pub fn deterministic(s: &CylinderScene, md: &Mode) -> (f64, u64) {
    let decay = (-md.rate * s.dt).exp();
    let mut x = 1.0f64;
    let mut k = 0;
    while k < s.steps {
        let next = x * decay;
        if !(FLOOR..=1.0 / FLOOR).contains(&next) {
            break;
        }
        x = next;
        k += 1;
    }
    (x, k)
}

/// Measured rate and spectrum of each mode with their errors (jackknife over
/// replicas for the rate, replica spread for the spectrum).
pub struct Measured {
    pub rate: Vec<f64>,
    pub rate_err: Vec<f64>,
    pub s: Vec<f64>,
    pub s_err: Vec<f64>,
}

/// Fails (exit 1) when a mode's lagged correlation, in the whole ensemble or with
/// one replica left out, is not positive: its rate cannot be measured (the lag is
/// many relaxation times, so the correlation is all noise).
pub fn measure(s: &CylinderScene, modes: &[Mode], reps: &[Vec<Sums>]) -> Result<Measured> {
    let nr = reps.len() as f64;
    let mut m = Measured {
        rate: vec![],
        rate_err: vec![],
        s: vec![],
        s_err: vec![],
    };
    for (j, md) in modes.iter().enumerate() {
        let tau = md.lag as f64 * s.dt;
        let per: Vec<f64> = reps.iter().map(|r| r[j].sq / r[j].count).collect();
        let mean = per.iter().sum::<f64>() / nr;
        let var = per.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (nr - 1.0);
        m.s.push(mean);
        m.s_err.push((var / nr).sqrt());
        let num: f64 = reps.iter().map(|r| r[j].lag_num).sum();
        let den: f64 = reps.iter().map(|r| r[j].lag_den).sum();
        let est = |a: f64, b: f64| -(a / b).ln() / tau;
        let full = est(num, den);
        let jk: Vec<f64> = reps
            .iter()
            .map(|r| est(num - r[j].lag_num, den - r[j].lag_den))
            .collect();
        let jm = jk.iter().sum::<f64>() / nr;
        let jv = (nr - 1.0) / nr * jk.iter().map(|x| (x - jm).powi(2)).sum::<f64>();
        if !full.is_finite() || !jv.is_finite() {
            return Err(Error::runtime(format!(
                "mode (n, m) = ({}, {}): rate not measurable: the correlation of amplitudes {} step(s) apart is {:.3e} of its lag-0 value over the ensemble (or with one replica left out it is <= 0), rate x dt = {:.3e}; take a smaller dynamics.dt, or more run.steps or run.replicas",
                md.n,
                md.m,
                md.lag,
                num / den,
                md.rate * s.dt
            )));
        }
        m.rate.push(full);
        m.rate_err.push(jv.sqrt());
    }
    Ok(m)
}
