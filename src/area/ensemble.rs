//! The stochastic sheet, at a fixed area (the tension chosen each step by
//! [`solve_sigma`] with that step's noise) or at a fixed tension: replicas in
//! parallel, each an exact equilibrium start, equilibration, then the time mean of
//! |h_j|^2/A per packed mode and of the multiplier.

use super::step::{Field, Sheet, apply, excess_area, fixman, solve_sigma};
use super::theory::fixed_tension_spectrum;
use crate::noise::Noise;
use rayon::prelude::*;

/// What one replica measured.
#[derive(Clone, Debug)]
pub struct Replica {
    /// Time mean of |h_j|^2 / A per packed mode.
    pub s: Vec<f64>,
    pub sigma_mean: f64,
    pub sigma_sq: f64,
    /// Largest |alpha - alpha_0| / alpha_0 after any step (fixed area).
    pub area_dev: f64,
    pub evals: u64,
}

pub struct Setup<'a> {
    pub sheet: &'a Sheet,
    /// Some(alpha_0): fixed area; None: fixed tension.
    pub alpha0: Option<f64>,
    /// The fixed tension, or the saddle tension sigma* for the start of a fixed-area run.
    pub sigma: f64,
    pub dt: f64,
    pub steps: u64,
    pub equilibration: u64,
    pub every: u64,
    pub seed: u64,
    /// Add the Fixman term (fixed area): samples delta(alpha - alpha_0) exp(-H/kT).
    /// Off only to show what it corrects (tests).
    pub fixman: bool,
}

fn draw(noise: &mut Noise, sh: &Sheet) -> Vec<(f64, f64)> {
    (0..sh.len())
        .map(|j| {
            let a = noise.normal();
            let b = if j < sh.n_complex {
                noise.normal()
            } else {
                0.0
            };
            (a, b)
        })
        .collect()
}

pub fn replica(st: &Setup, rep: u64) -> Replica {
    let sh = st.sheet;
    let mut noise = Noise::for_replica(st.seed, rep);
    let var = fixed_tension_spectrum(sh, st.sigma);
    let mut h: Field = draw(&mut noise, sh)
        .into_iter()
        .enumerate()
        .map(|(j, (a, b))| {
            let sd = (var[j] * sh.area * if j < sh.n_complex { 0.5 } else { 1.0 }).sqrt();
            (sd * a, sd * b)
        })
        .collect();
    if let Some(a0) = st.alpha0 {
        let f = (a0 / excess_area(sh, &h)).sqrt();
        h.iter_mut().for_each(|x| *x = (x.0 * f, x.1 * f));
    }
    let mut out = Replica {
        s: vec![0.0; sh.len()],
        sigma_mean: 0.0,
        sigma_sq: 0.0,
        area_dev: 0.0,
        evals: 0,
    };
    let mut sigma = st.sigma;
    let mut count = 0u64;
    for step in 0..st.equilibration + st.steps {
        let z = draw(&mut noise, sh);
        let extra = if st.alpha0.is_some() && st.fixman {
            fixman(sh, &h)
        } else {
            vec![]
        };
        if let Some(a0) = st.alpha0 {
            let (s, ev) = solve_sigma(sh, &h, &z, a0, sigma, st.dt, &extra);
            sigma = s;
            out.evals += ev as u64;
        }
        apply(sh, &mut h, &z, sigma, st.dt, &extra);
        if let Some(a0) = st.alpha0 {
            out.area_dev = out.area_dev.max((excess_area(sh, &h) / a0 - 1.0).abs());
        }
        if step >= st.equilibration && (step - st.equilibration + 1).is_multiple_of(st.every) {
            for (j, x) in h.iter().enumerate() {
                out.s[j] += (x.0 * x.0 + x.1 * x.1) / sh.area;
            }
            out.sigma_mean += sigma;
            out.sigma_sq += sigma * sigma;
            count += 1;
        }
    }
    let c = count as f64;
    out.s.iter_mut().for_each(|x| *x /= c);
    out.sigma_mean /= c;
    out.sigma_sq /= c;
    out
}

/// All replicas, in index order (the bits do not depend on the thread count).
pub fn run(st: &Setup, replicas: u64) -> Vec<Replica> {
    (0..replicas)
        .into_par_iter()
        .map(|r| replica(st, r))
        .collect()
}
