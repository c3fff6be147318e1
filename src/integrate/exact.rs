//! Exact Ornstein–Uhlenbeck update of linear blocks for any interval (PHYSICS.md §7):
//! x <- e^{-M t} x + B z with B B^T = S - e^{-M t} S e^{-M^T t}, M = Lambda E,
//! S = A kT E^{-1}. Coefficients are computed once per interval and reused.

use super::{
    BlockMap, BlockOps, Fields, Gap, Integrator, PerMode, apply_affine, similar_symmetric,
};
use crate::grid::ModeSet;
use crate::linalg::{Mat, ou_propagators};
use crate::noise::Noise;
use std::collections::BTreeMap;

/// The affine maps (D, B) of every block for one interval.
#[derive(Clone, Debug)]
pub struct AffineMaps {
    pub blocks: Vec<BlockMap>,
}

impl AffineMaps {
    /// Exact maps for interval `t` (infinite for an independent draw).
    pub fn exact(ops: &[BlockOps], ms: &ModeSet, kt: f64, t: f64) -> Self {
        let blocks = ops.iter().map(|op| {
            let dim = op.energy.dim;
            let mut d = PerMode::new(dim, ms.len());
            let mut b = PerMode::new(dim, ms.len());
            for m in 0..ms.len() {
                let split = if ms.is_real(m) {
                    1.0
                } else {
                    std::f64::consts::FRAC_1_SQRT_2
                };
                if dim == 1 {
                    let e = op.energy.data[m];
                    let g = op.rates[m];
                    let x = g * t;
                    let decay = if t.is_infinite() { 0.0 } else { (-x).exp() };
                    let var_frac = if t.is_infinite() {
                        1.0
                    } else {
                        -(-2.0 * x).exp_m1()
                    };
                    d.data[m] = decay;
                    b.data[m] = split * (ms.area * kt / e * var_frac).sqrt();
                    continue;
                }
                if !op.symmetric() {
                    // Underdamped block: general OU propagators (non-normal M).
                    let e = op.energy.get(m);
                    let lam = op.mobility.get(m);
                    let s = e
                        .spd_inverse()
                        .expect("checked in block_ops")
                        .scale(ms.area * kt);
                    let (dm, sigma) = if t.is_infinite() {
                        (Mat::zeros(dim), s)
                    } else {
                        let q = lam.add(&lam.transpose()).scale(ms.area * kt);
                        ou_propagators(&lam.mul(&e), &q, t)
                    };
                    d.set(m, &dm);
                    b.set(m, &sigma.psd_sqrt().scale(split));
                    continue;
                }
                let (c, k) = similar_symmetric(&op.energy.get(m), &op.mobility.get(m))
                    .expect("checked in block_ops");
                let (w, v) = k.sym_eigen();
                let mut ed = [0.0; crate::linalg::MAX_DIM];
                let mut sd = [0.0; crate::linalg::MAX_DIM];
                for i in 0..dim {
                    let x = w[i] * t;
                    ed[i] = if t.is_infinite() { 0.0 } else { (-x).exp() };
                    let var_frac = if t.is_infinite() {
                        1.0
                    } else {
                        -(-2.0 * x).exp_m1()
                    };
                    sd[i] = (ms.area * kt * var_frac / w[i]).sqrt();
                }
                let cv = c.mul(&v);
                let dm = cv
                    .mul(&Mat::diag(&ed[..dim]))
                    .mul(&v.transpose())
                    .mul(&c.lower_inverse());
                let bm = cv.mul(&Mat::diag(&sd[..dim])).scale(split);
                d.set(m, &dm);
                b.set(m, &bm);
            }
            BlockMap::new(op.comps.clone(), d, b, ms.n_complex)
        });
        AffineMaps {
            blocks: blocks.collect(),
        }
    }

    pub fn apply(&self, x: &mut Fields, n_complex: usize, noise: &mut Noise) {
        for map in &self.blocks {
            apply_affine(x, n_complex, map, noise);
        }
    }
}

/// The exact integrator: one affine update per requested interval, whatever its
/// length, with the maps for the intervals a run needs precomputed.
pub struct Exact {
    ops: Vec<BlockOps>,
    ms: ModeSet,
    kt: f64,
    dt: f64,
    maps: BTreeMap<Gap, AffineMaps>,
}

impl Exact {
    pub fn new(ops: Vec<BlockOps>, ms: ModeSet, kt: f64, dt: f64, gaps: &[Gap]) -> Self {
        let mut e = Exact {
            ops,
            ms,
            kt,
            dt,
            maps: BTreeMap::new(),
        };
        for &g in gaps {
            let m = e.build(g);
            e.maps.insert(g, m);
        }
        e
    }

    fn build(&self, g: Gap) -> AffineMaps {
        let t = match g {
            Gap::Steps(k) => k as f64 * self.dt,
            Gap::Independent => f64::INFINITY,
        };
        AffineMaps::exact(&self.ops, &self.ms, self.kt, t)
    }
}

impl Integrator for Exact {
    fn name(&self) -> &'static str {
        "exact"
    }
    fn advance(&self, x: &mut Fields, gap: Gap, noise: &mut Noise) {
        if gap == Gap::Steps(0) {
            return;
        }
        match self.maps.get(&gap) {
            Some(m) => m.apply(x, self.ms.n_complex, noise),
            None => self.build(gap).apply(x, self.ms.n_complex, noise),
        }
    }
    fn step_factor(&self, rate: f64) -> f64 {
        (-rate * self.dt).exp()
    }
    fn jumps(&self) -> bool {
        true
    }
}
