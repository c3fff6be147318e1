//! The anomalous exponent eta_b of the tethered sheet (`/anomalous`): kappa_R(q)
//! ~ q^-eta for q well below q_th. Per distinct |q| in the fit range, kappa_R =
//! kT <q^-4>/S; eta = -(least-squares slope of ln kappa_R against ln q), with a
//! block-jackknife error over long blocks of every replica (at most 8 per
//! replica, so replica-to-replica spread is in it).
//!
//! Fit range rule (docs/tethered.md): q_min = 2 (2 pi/L), above the box's first
//! two shells (|k| = 1, sqrt 2: four modes each, most affected by the zero-stress
//! frame and the box); q_max = min(q_th, q_disc)/2, well below the thermal wave
//! number and the 2/3-rule disc radius q_disc = (n/3)(2 pi/L) where the coupling
//! stops. Scenes with fewer than 3 distinct |q| in that range get no fit.

use super::{Accumulator, Data, ObserverSpec, Section, SeriesSet, SeriesShape};
use crate::checkpoint::codec::{Dec, Enc};
use crate::error::Result;
use crate::grid::ModeSet;
use crate::integrate::Fields;

pub struct AnomalousSpec {
    pub every: u64,
    area: f64,
    /// Fit range actually used (the outermost |q| fitted).
    pub q_min: f64,
    pub q_max: f64,
    /// Per group of equal |q|: its |q|, kT <q^-4>, and member packed modes.
    q: Vec<f64>,
    kt_inv_q4: Vec<f64>,
    members: Vec<Vec<usize>>,
    group_of: Vec<Option<usize>>,
    block_len: u64,
}

impl AnomalousSpec {
    /// The fit range of the rule above, or None if it holds fewer than 3 distinct |q|.
    pub fn new(ms: &ModeSet, kt: f64, q_th: f64, every: u64, n_obs: u64) -> Option<Self> {
        let dq = 2.0 * std::f64::consts::PI / ms.length;
        let lo = 2.0 * dq;
        let hi = 0.5 * q_th.min(ms.n as f64 / 3.0 * dq);
        let mut keys: Vec<i64> = Vec::new();
        for m in 0..ms.len() {
            let k2 = (ms.k[m].0 as i64).pow(2) + (ms.k[m].1 as i64).pow(2);
            if ms.q[m] >= lo * (1.0 - 1e-12) && ms.q[m] <= hi && !keys.contains(&k2) {
                keys.push(k2);
            }
        }
        keys.sort_unstable();
        if keys.len() < 3 {
            return None;
        }
        let mut members = vec![Vec::new(); keys.len()];
        let mut group_of = vec![None; ms.len()];
        for (m, (k, slot)) in ms.k.iter().zip(group_of.iter_mut()).enumerate() {
            let k2 = (k.0 as i64).pow(2) + (k.1 as i64).pow(2);
            if let Ok(g) = keys.binary_search(&k2) {
                members[g].push(m);
                *slot = Some(g);
            }
        }
        let q: Vec<f64> = keys.iter().map(|&k2| (k2 as f64).sqrt() * dq).collect();
        Some(AnomalousSpec {
            every,
            area: ms.area,
            q_min: q[0],
            q_max: q[q.len() - 1],
            kt_inv_q4: q.iter().map(|q| kt / q.powi(4)).collect(),
            q,
            members,
            group_of,
            block_len: n_obs.div_ceil(8).max(1),
        })
    }

    /// eta = -slope of ln(kT <q^-4>/S) against ln q (ordinary least squares).
    fn eta(&self, s: &[f64]) -> f64 {
        let x: Vec<f64> = self.q.iter().map(|q| q.ln()).collect();
        let y: Vec<f64> = self
            .kt_inv_q4
            .iter()
            .zip(s)
            .map(|(a, s)| (a / s).ln())
            .collect();
        let n = x.len() as f64;
        let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
        let sxy: f64 = x.iter().zip(&y).map(|(a, b)| (a - mx) * (b - my)).sum();
        let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
        -sxy / sxx
    }
}

struct AnomalousAcc<'a> {
    spec: &'a AnomalousSpec,
    series: SeriesSet,
    buf: Vec<f64>,
}

impl Accumulator for AnomalousAcc<'_> {
    fn observe(&mut self, x: &Fields) {
        self.buf.iter_mut().for_each(|b| *b = 0.0);
        for (z, g) in x.c[0].iter().zip(&self.spec.group_of) {
            if let Some(g) = g {
                self.buf[*g] += z.norm_sqr();
            }
        }
        for (b, mm) in self.buf.iter_mut().zip(&self.spec.members) {
            *b /= mm.len() as f64 * self.spec.area;
        }
        self.series.parts[0].push(&self.buf);
    }
    fn finish(self: Box<Self>) -> SeriesSet {
        let mut s = self.series;
        s.finish();
        s
    }
    fn save(&self, w: &mut Enc) {
        self.series.save(w);
    }
    fn load(&mut self, r: &mut Dec) -> Result<()> {
        self.series.load(r)
    }
}

impl ObserverSpec for AnomalousSpec {
    fn name(&self) -> &'static str {
        "anomalous"
    }
    fn every(&self) -> u64 {
        self.every
    }
    fn needs_dynamics(&self) -> bool {
        false
    }
    fn start(&self) -> Box<dyn Accumulator + '_> {
        Box::new(AnomalousAcc {
            spec: self,
            series: self.empty(),
            buf: vec![0.0; self.q.len()],
        })
    }
    fn shapes(&self) -> Vec<SeriesShape> {
        vec![SeriesShape::new(
            self.q.len(),
            &[self.block_len],
            super::BLOCK_BUDGET,
        )]
    }
    fn reduce(&self, series: &SeriesSet) -> Section {
        let p = &series.parts[0];
        let (s, s_err) = p.mean_err();
        let (eta, eta_err) = p.jackknife(|m| vec![self.eta(m)]);
        let mut sec = self.theory();
        let kr: Vec<f64> = self.kt_inv_q4.iter().zip(&s).map(|(a, s)| a / s).collect();
        let kre: Vec<f64> = kr
            .iter()
            .zip(s.iter().zip(&s_err))
            .map(|(k, (s, e))| k * e / s)
            .collect();
        sec.datasets.push(("eta".into(), Data::F64(vec![eta[0]])));
        sec.datasets
            .push(("eta_err".into(), Data::F64(vec![eta_err[0]])));
        sec.datasets.push(("kappa_R".into(), Data::F64(kr)));
        sec.datasets.push(("kappa_R_err".into(), Data::F64(kre)));
        sec.attrs.push(("blocks".into(), p.n_blocks() as f64));
        sec.report = format!(
            "Anomalous exponent: eta_b = {:.4} +- {:.4} (kappa_R ~ q^-eta fitted over {} distinct |q| in [{:.4e}, {:.4e}], block jackknife over {} blocks; published: SCSA 0.821, Fourier Monte Carlo 0.795(10))\n",
            eta[0],
            eta_err[0],
            self.q.len(),
            self.q_min,
            self.q_max,
            p.n_blocks()
        );
        sec
    }
    fn theory(&self) -> Section {
        let mut sec = Section::new("anomalous");
        sec.datasets
            .push(("q_min".into(), Data::F64(vec![self.q_min])));
        sec.datasets
            .push(("q_max".into(), Data::F64(vec![self.q_max])));
        sec.datasets.push(("q".into(), Data::F64(self.q.clone())));
        sec.datasets.push((
            "modes".into(),
            Data::U64(self.members.iter().map(|m| m.len() as u64).collect()),
        ));
        sec.string_attrs.push((
            "fit".into(),
            "eta = -d ln kappa_R/d ln q by least squares over the distinct |q| in [2 (2 pi/L), min(q_th, q_disc)/2]; error: block jackknife (at most 8 blocks per replica)".into(),
        ));
        sec
    }
    fn memory_bytes(&self) -> usize {
        self.group_of.len() * 16 + self.q.len() * 8 * 4
    }
    fn describe(&self) -> String {
        format!(
            "anomalous exponent eta_b: every {} steps, kappa_R ~ q^-eta over {} distinct |q| in [{:.4e}, {:.4e}] (rule: 2 (2 pi/L) to min(q_th, q_disc)/2), block jackknife, {} observations per block",
            self.every,
            self.q.len(),
            self.q_min,
            self.q_max,
            self.block_len
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fit range follows its rule, and a pure power law kappa_R = c q^-eta
    /// gives eta back exactly (a harmonic sheet gives 0).
    #[test]
    fn fit_recovers_a_power_law_and_the_range_rule() {
        let ms = ModeSet::new(48, 48.0);
        let dq = 2.0 * std::f64::consts::PI / 48.0;
        let a = AnomalousSpec::new(&ms, 2.0, 1.0, 1, 100).expect("a fit range");
        assert!((a.q_min - 2.0 * dq).abs() < 1e-12);
        assert!(a.q_max <= 0.5 && a.q_max > 0.5 - dq);
        for eta in [0.0, 0.82] {
            let s: Vec<f64> =
                a.q.iter()
                    .map(|q| 2.0 / (q.powi(4) * 3.0 * q.powf(-eta)))
                    .collect();
            assert!((a.eta(&s) - eta).abs() < 1e-12);
        }
        // q_th below 4 (2 pi/L): no range.
        assert!(AnomalousSpec::new(&ms, 2.0, 3.0 * dq, 1, 100).is_none());
    }
}
