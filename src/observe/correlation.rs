//! Time correlation C(q,t) = <x_q(t) x_q^*(0)>/A per bin, averaged over modes,
//! time origins and replicas, with a fitted relaxation rate per bin.

use super::{block_len_for, fit_rate, rows_to_show, z_stats, Accumulator, BlockedSeries, Data, ObserverSpec, Section};
use crate::grid::{Binning, ModeSet};
use crate::integrate::Fields;
use num_complex::Complex64;

pub struct CorrelationSpec {
    pub component: usize,
    pub component_name: String,
    pub every: u64,
    pub max_lag: usize,
    /// Time between lags, every * dt.
    pub dt_lag: f64,
    pub bins: Binning,
    pub area: f64,
    /// Row-major [bin, lag].
    pub theory: Vec<f64>,
    /// Lags used by the rate fit, per bin, chosen from theory alone.
    pub window: Vec<usize>,
    pub rate_theory: Vec<f64>,
    pub block_len: u64,
    pub bins_doc: String,
}

impl CorrelationSpec {
    /// `theory(m, t)` is the closed-form C of packed mode m at time t.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        component: usize,
        component_name: &str,
        every: u64,
        max_lag: usize,
        dt: f64,
        bins: Binning,
        ms: &ModeSet,
        theory: impl Fn(usize, f64) -> f64,
        factor: f64,
        n_obs: u64,
        bins_doc: String,
    ) -> Self {
        let dt_lag = every as f64 * dt;
        let nl = max_lag + 1;
        let mut th = vec![0.0; bins.len() * nl];
        for l in 0..nl {
            let col = bins.average(|m| theory(m, l as f64 * dt_lag));
            for (b, v) in col.into_iter().enumerate() {
                th[b * nl + l] = v;
            }
        }
        let cut = (-2.0f64).exp();
        let window: Vec<usize> = (0..bins.len())
            .map(|b| {
                let row = &th[b * nl..(b + 1) * nl];
                let w = row.iter().rposition(|&v| v >= cut * row[0]).unwrap_or(0);
                w.max(1)
            })
            .collect();
        let rate_theory = (0..bins.len()).map(|b| fit_rate(&th[b * nl..(b + 1) * nl], dt_lag, window[b])).collect();
        // A block must span many correlation times and many lag windows.
        let samples = n_obs.saturating_sub(max_lag as u64);
        let block_len = block_len_for(factor * factor, samples, 256).max((4 * nl as u64).min(samples.max(1)));
        CorrelationSpec {
            component,
            component_name: component_name.into(),
            every,
            max_lag,
            dt_lag,
            bins,
            area: ms.area,
            theory: th,
            window,
            rate_theory,
            block_len,
            bins_doc,
        }
    }

    fn lags(&self) -> usize {
        self.max_lag + 1
    }
}

struct CorrelationAcc<'a> {
    spec: &'a CorrelationSpec,
    series: BlockedSeries,
    /// Ring of the last max_lag+1 snapshots.
    ring: Vec<Vec<Complex64>>,
    seen: usize,
    buf: Vec<f64>,
}

impl Accumulator for CorrelationAcc<'_> {
    fn observe(&mut self, x: &Fields) {
        let nl = self.spec.lags();
        let slot = self.seen % nl;
        self.ring[slot].copy_from_slice(&x.c[self.spec.component]);
        self.seen += 1;
        if self.seen < nl {
            return;
        }
        self.buf.iter_mut().for_each(|b| *b = 0.0);
        let now = &self.ring[slot];
        for l in 0..nl {
            let past = &self.ring[(slot + nl - l) % nl];
            for ((a, b), &bin) in now.iter().zip(past).zip(&self.spec.bins.bin_of) {
                self.buf[bin as usize * nl + l] += a.re * b.re + a.im * b.im;
            }
        }
        for (bin, &np) in self.spec.bins.packed.iter().enumerate() {
            let norm = 1.0 / (np as f64 * self.spec.area);
            for v in &mut self.buf[bin * nl..(bin + 1) * nl] {
                *v *= norm;
            }
        }
        self.series.push(&self.buf);
    }
    fn finish(self: Box<Self>) -> BlockedSeries {
        let mut s = self.series;
        s.finish();
        s
    }
}

impl ObserverSpec for CorrelationSpec {
    fn name(&self) -> &'static str {
        "correlation"
    }
    fn every(&self) -> u64 {
        self.every
    }
    fn needs_dynamics(&self) -> bool {
        true
    }
    fn start(&self) -> Box<dyn Accumulator + '_> {
        let modes = self.bins.bin_of.len();
        Box::new(CorrelationAcc {
            spec: self,
            series: self.empty(),
            ring: vec![vec![Complex64::new(0.0, 0.0); modes]; self.lags()],
            seen: 0,
            buf: vec![0.0; self.bins.len() * self.lags()],
        })
    }
    fn empty(&self) -> BlockedSeries {
        BlockedSeries::new(self.bins.len() * self.lags(), self.block_len)
    }
    fn reduce(&self, series: &BlockedSeries) -> Section {
        let nl = self.lags();
        let nb = self.bins.len();
        let (c, c_err) = series.mean_err();
        let (rate, rate_err) = series.jackknife(|m| (0..nb).map(|b| fit_rate(&m[b * nl..(b + 1) * nl], self.dt_lag, self.window[b])).collect());
        let z: Vec<f64> = rate.iter().zip(&rate_err).zip(&self.rate_theory).map(|((r, e), t)| (r - t) / e).collect();
        let zc: Vec<f64> = c.iter().zip(&c_err).zip(&self.theory).map(|((m, e), t)| (m - t) / e).collect();
        let mut sec = self.theory();
        sec.datasets.push(("C".into(), Data::F64x2(c, nb, nl)));
        sec.datasets.push(("C_err".into(), Data::F64x2(c_err, nb, nl)));
        sec.datasets.push(("rate".into(), Data::F64(rate.clone())));
        sec.datasets.push(("rate_err".into(), Data::F64(rate_err.clone())));
        sec.datasets.push(("rate_z".into(), Data::F64(z.clone())));
        sec.attrs.push(("blocks".into(), series.n_blocks() as f64));
        sec.attrs.push(("block_len".into(), self.block_len as f64));
        let (nz, chi2, rms) = z_stats(&z);
        let (nzc, chi2c, _) = z_stats(&zc);
        sec.attrs.push(("rate_chi2".into(), chi2));
        sec.attrs.push(("C_chi2".into(), chi2c));
        let mut r = format!(
            "Relaxation C(q,t) = <{c}_q(t) {c}_q*(0)>/A, lags 0..{} x {:.4e} ({}; {} time origins in {} blocks)\n",
            self.max_lag,
            self.dt_lag,
            self.bins_doc,
            series.n_samples(),
            series.n_blocks(),
            c = self.component_name
        );
        r += &format!("{:>12} {:>12} {:>11} {:>12} {:>7} {:>5}\n", "q", "rate", "rate_err", "rate_theory", "z", "lags");
        for i in rows_to_show(nb, 24) {
            r += &format!(
                "{:>12.5e} {:>12.5e} {:>11.3e} {:>12.5e} {:>7.2} {:>5}\n",
                self.bins.q[i], rate[i], rate_err[i], self.rate_theory[i], z[i], self.window[i]
            );
        }
        r += &format!(
            "  rates: chi^2 = {chi2:.1} for {nz} bins (chi^2/bin = {:.3}), rms z = {rms:.3}; C(q,t): chi^2/point = {:.3} over {nzc} points\n",
            chi2 / nz as f64,
            chi2c / nzc as f64
        );
        if series.n_blocks() < 30 {
            r += &format!("  warning: error bars rest on only {} blocks; run longer or more replicas\n", series.n_blocks());
        }
        sec.report = r;
        sec.z.push(("rate".into(), z));
        sec.z.push(("C".into(), zc));
        sec
    }
    fn theory(&self) -> Section {
        let nl = self.lags();
        let mut sec = Section::new("correlation");
        sec.datasets.push(("t".into(), Data::F64((0..nl).map(|l| l as f64 * self.dt_lag).collect())));
        sec.datasets.push(("q".into(), Data::F64(self.bins.q.clone())));
        sec.datasets.push(("modes".into(), Data::U64(self.bins.modes.clone())));
        sec.datasets.push(("C_theory".into(), Data::F64x2(self.theory.clone(), self.bins.len(), nl)));
        sec.datasets.push(("rate_theory".into(), Data::F64(self.rate_theory.clone())));
        sec.datasets.push(("fit_lags".into(), Data::U64(self.window.iter().map(|&w| w as u64).collect())));
        sec.string_attrs.push(("bins".into(), self.bins_doc.clone()));
        sec.string_attrs.push(("component".into(), self.component_name.clone()));
        sec.string_attrs.push((
            "rate_fit".into(),
            "least-squares slope of ln C over lags 0..fit_lags, where theory C(t)/C(0) >= exp(-2); rate_theory is the same fit of C_theory".into(),
        ));
        sec
    }
    fn memory_bytes(&self) -> usize {
        self.lags() * self.bins.bin_of.len() * 16 + 2 * self.bins.len() * self.lags() * 8
    }
    fn describe(&self) -> String {
        format!(
            "correlation of {}: every {} steps, lags 0..{} ({:.4e} apart), {} ({} bins), block length {} time origins",
            self.component_name,
            self.every,
            self.max_lag,
            self.dt_lag,
            self.bins_doc,
            self.bins.len(),
            self.block_len
        )
    }
}
