//! Time correlation C(q,t) = <x_q(t) x_q^*(0)>/A per bin, averaged over modes,
//! time origins and replicas, with a fitted relaxation rate per bin.

use super::{
    Accumulator, BLOCK_BUDGET, Data, ObserverSpec, Section, SeriesSet, bin_factors, block_len_for,
    fit_rate, rows_to_show, z_stats,
};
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
    /// Block length per bin, in time origins.
    pub block_len: Vec<u64>,
    pub bins_doc: String,
    /// Packed modes of the resolved bins: the only ones whose history is kept.
    tracked: Vec<u32>,
}

impl CorrelationSpec {
    /// `theory(m, t)` is the closed-form C of packed mode m at time t and
    /// `mode_rate(m)` its slowest relaxation rate (reported for unresolved bins).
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
        mode_rate: impl Fn(usize) -> f64,
        factor: &dyn Fn(usize) -> f64,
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
        // Fit window from theory alone: lags while C(t)/C(0) >= e^-2. A bin whose
        // correlation falls below e^-3 within one lag is unresolved (window 0).
        let window: Vec<usize> = (0..bins.len())
            .map(|b| {
                let row = &th[b * nl..(b + 1) * nl];
                if !(row[1] >= (-3.0f64).exp() * row[0]) {
                    return 0;
                }
                row.iter()
                    .rposition(|&v| v >= (-2.0f64).exp() * row[0])
                    .unwrap_or(0)
                    .max(1)
            })
            .collect();
        let closed_form = bins.average(mode_rate);
        let rate_theory = (0..bins.len())
            .map(|b| {
                if window[b] == 0 {
                    closed_form[b]
                } else {
                    fit_rate(&th[b * nl..(b + 1) * nl], dt_lag, window[b])
                }
            })
            .collect();
        // A block must span many correlation times and many lag windows.
        let samples = n_obs.saturating_sub(max_lag as u64);
        let block_len = bin_factors(&bins, factor)
            .iter()
            .map(|f| block_len_for(f * f, samples, 256).max((4 * nl as u64).min(samples.max(1))))
            .collect();
        let tracked = (0..ms.len() as u32)
            .filter(|&m| window[bins.bin_of[m as usize] as usize] > 0)
            .collect();
        CorrelationSpec {
            tracked,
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
    series: SeriesSet,
    /// Ring of the last max_lag+1 snapshots.
    ring: Vec<Vec<Complex64>>,
    seen: usize,
    buf: Vec<f64>,
}

impl Accumulator for CorrelationAcc<'_> {
    fn observe(&mut self, x: &Fields) {
        let spec = self.spec;
        let nl = spec.lags();
        let slot = self.seen % nl;
        let field = &x.c[spec.component];
        for (dst, &m) in self.ring[slot].iter_mut().zip(&spec.tracked) {
            *dst = field[m as usize];
        }
        self.seen += 1;
        if self.seen < nl {
            return;
        }
        self.buf.iter_mut().for_each(|b| *b = 0.0);
        let now = &self.ring[slot];
        for l in 0..nl {
            let past = &self.ring[(slot + nl - l) % nl];
            for ((a, b), &m) in now.iter().zip(past).zip(&spec.tracked) {
                let bin = spec.bins.bin_of[m as usize] as usize;
                self.buf[bin * nl + l] += a.re * b.re + a.im * b.im;
            }
        }
        for (bin, (&np, part)) in spec
            .bins
            .packed
            .iter()
            .zip(&mut self.series.parts)
            .enumerate()
        {
            let norm = if spec.window[bin] > 0 {
                1.0 / (np as f64 * spec.area)
            } else {
                f64::NAN
            };
            let row = &mut self.buf[bin * nl..(bin + 1) * nl];
            row.iter_mut().for_each(|v| *v *= norm);
            part.push(row);
        }
    }
    fn finish(self: Box<Self>) -> SeriesSet {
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
        Box::new(CorrelationAcc {
            spec: self,
            series: self.empty(),
            ring: vec![vec![Complex64::new(0.0, 0.0); self.tracked.len()]; self.lags()],
            seen: 0,
            buf: vec![0.0; self.bins.len() * self.lags()],
        })
    }
    fn empty(&self) -> SeriesSet {
        SeriesSet::new(self.lags(), &self.block_len, BLOCK_BUDGET)
    }
    fn reduce(&self, series: &SeriesSet) -> Section {
        let nl = self.lags();
        let nb = self.bins.len();
        let (mut c, mut c_err) = (Vec::with_capacity(nb * nl), Vec::with_capacity(nb * nl));
        let (mut rate, mut rate_err) = (Vec::with_capacity(nb), Vec::with_capacity(nb));
        for (b, part) in series.parts.iter().enumerate() {
            let (m, e) = part.mean_err();
            c.extend(m);
            c_err.extend(e);
            if self.window[b] == 0 {
                rate.push(f64::NAN);
                rate_err.push(f64::NAN);
            } else {
                let (r, e) = part.jackknife(|m| vec![fit_rate(m, self.dt_lag, self.window[b])]);
                rate.push(r[0]);
                rate_err.push(e[0]);
            }
        }
        let (bmin, bmax) = series.block_range();
        let z: Vec<f64> = rate
            .iter()
            .zip(&rate_err)
            .zip(&self.rate_theory)
            .map(|((r, e), t)| (r - t) / e)
            .collect();
        let zc: Vec<f64> = c
            .iter()
            .zip(&c_err)
            .zip(&self.theory)
            .map(|((m, e), t)| (m - t) / e)
            .collect();
        let mut sec = self.theory();
        sec.datasets.push(("C".into(), Data::F64x2(c, nb, nl)));
        sec.datasets
            .push(("C_err".into(), Data::F64x2(c_err, nb, nl)));
        sec.datasets.push(("rate".into(), Data::F64(rate.clone())));
        sec.datasets
            .push(("rate_err".into(), Data::F64(rate_err.clone())));
        sec.datasets.push(("rate_z".into(), Data::F64(z.clone())));
        sec.datasets.push((
            "blocks".into(),
            Data::U64(series.parts.iter().map(|p| p.n_blocks() as u64).collect()),
        ));
        sec.datasets
            .push(("block_len".into(), Data::U64(self.block_len.clone())));
        let (nz, chi2, rms) = z_stats(&z);
        let (nzc, chi2c, _) = z_stats(&zc);
        sec.attrs.push(("rate_chi2".into(), chi2));
        sec.attrs.push(("C_chi2".into(), chi2c));
        let mut r = format!(
            "Relaxation C(q,t) = <{c}_q(t) {c}_q*(0)>/A, lags 0..{} x {:.4e} ({}; {} time origins, in {bmin} to {bmax} blocks per bin)\n",
            self.max_lag,
            self.dt_lag,
            self.bins_doc,
            series.n_samples(),
            c = self.component_name
        );
        let resolved: Vec<usize> = (0..nb).filter(|&b| self.window[b] > 0).collect();
        r += &format!(
            "{:>12} {:>12} {:>11} {:>12} {:>7} {:>5}\n",
            "q", "rate", "rate_err", "rate_theory", "z", "lags"
        );
        for i in rows_to_show(resolved.len(), 24)
            .into_iter()
            .map(|k| resolved[k])
        {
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
        if resolved.len() < nb {
            let first = (0..nb).find(|&b| self.window[b] == 0).unwrap();
            r += &format!(
                "  {} of {nb} bins (from q = {:.4e} up) decay within one lag ({:.4e}) and are unresolved: observe more often for them\n",
                nb - resolved.len(),
                self.bins.q[first],
                self.dt_lag
            );
        }
        let bmin_resolved = resolved
            .iter()
            .map(|&b| series.parts[b].n_blocks())
            .min()
            .unwrap_or(0);
        if bmin_resolved < 30 {
            r += &format!(
                "  warning: the slowest bins' error bars rest on only {bmin_resolved} blocks; run longer or more replicas\n"
            );
        }
        sec.report = r;
        sec.z.push(("rate".into(), z));
        sec.z.push(("C".into(), zc));
        sec
    }
    fn theory(&self) -> Section {
        let nl = self.lags();
        let mut sec = Section::new("correlation");
        sec.datasets.push((
            "t".into(),
            Data::F64((0..nl).map(|l| l as f64 * self.dt_lag).collect()),
        ));
        sec.datasets
            .push(("q".into(), Data::F64(self.bins.q.clone())));
        sec.datasets
            .push(("modes".into(), Data::U64(self.bins.modes.clone())));
        sec.datasets.push((
            "C_theory".into(),
            Data::F64x2(self.theory.clone(), self.bins.len(), nl),
        ));
        sec.datasets
            .push(("rate_theory".into(), Data::F64(self.rate_theory.clone())));
        sec.datasets.push((
            "fit_lags".into(),
            Data::U64(self.window.iter().map(|&w| w as u64).collect()),
        ));
        sec.string_attrs
            .push(("bins".into(), self.bins_doc.clone()));
        sec.string_attrs
            .push(("component".into(), self.component_name.clone()));
        sec.string_attrs.push((
            "rate_fit".into(),
            "least-squares slope of ln C over lags 0..fit_lags, the lags where theory C(t)/C(0) >= exp(-2); rate_theory is the same fit of C_theory; fit_lags = 0 (rate and C NaN, not measured; rate_theory the bin-averaged closed-form rate) where theory falls below exp(-3) within one lag: unresolved, observe more often".into(),
        ));
        sec
    }
    fn memory_bytes(&self) -> usize {
        self.lags() * self.tracked.len() * 16 + 2 * self.bins.len() * self.lags() * 8
    }
    fn describe(&self) -> String {
        format!(
            "correlation of {}: every {} steps, lags 0..{} ({:.4e} apart), {} ({} bins, {} resolved, {} modes tracked), block lengths {} to {} time origins",
            self.component_name,
            self.every,
            self.max_lag,
            self.dt_lag,
            self.bins_doc,
            self.bins.len(),
            self.window.iter().filter(|&&w| w > 0).count(),
            self.tracked.len(),
            self.block_len.iter().min().unwrap_or(&0),
            self.block_len.iter().max().unwrap_or(&0)
        )
    }
}
