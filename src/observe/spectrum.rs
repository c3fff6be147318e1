//! Radially binned static spectrum S(q) = <|x_q|^2>/A of one component.

use super::{
    Accumulator, BLOCK_BUDGET, Data, ObserverSpec, Section, SeriesSet, bin_factors, block_len_for,
    rows_to_show, z_stats,
};
use crate::grid::{Binning, ModeSet};
use crate::integrate::Fields;

pub struct SpectrumSpec {
    pub component: usize,
    pub component_name: String,
    pub every: u64,
    pub bins: Binning,
    pub area: f64,
    pub theory: Vec<f64>,
    /// Block length per bin, in observations.
    pub block_len: Vec<u64>,
    /// How the bins were made, for the file and the summary.
    pub bins_doc: String,
}

impl SpectrumSpec {
    /// `theory(m)` is the closed-form spectrum of packed mode m; `factor(m)` its
    /// per-observation amplitude factor; `n_obs` observations per replica.
    pub fn new(
        component: usize,
        component_name: &str,
        every: u64,
        bins: Binning,
        ms: &ModeSet,
        theory: impl Fn(usize) -> f64,
        factor: &dyn Fn(usize) -> f64,
        n_obs: u64,
        bins_doc: String,
    ) -> Self {
        let th = bins.average(theory);
        let block_len = bin_factors(&bins, factor)
            .iter()
            .map(|f| block_len_for(f * f, n_obs, 256))
            .collect();
        SpectrumSpec {
            component,
            component_name: component_name.into(),
            every,
            bins,
            area: ms.area,
            theory: th,
            block_len,
            bins_doc,
        }
    }
}

struct SpectrumAcc<'a> {
    spec: &'a SpectrumSpec,
    series: SeriesSet,
    buf: Vec<f64>,
}

impl Accumulator for SpectrumAcc<'_> {
    fn observe(&mut self, x: &Fields) {
        let f = &x.c[self.spec.component];
        self.buf.iter_mut().for_each(|b| *b = 0.0);
        for (z, &b) in f.iter().zip(&self.spec.bins.bin_of) {
            self.buf[b as usize] += z.norm_sqr();
        }
        for ((v, &np), part) in self
            .buf
            .iter()
            .zip(&self.spec.bins.packed)
            .zip(&mut self.series.parts)
        {
            part.push(&[v / (np as f64 * self.spec.area)]);
        }
    }
    fn finish(self: Box<Self>) -> SeriesSet {
        let mut s = self.series;
        s.finish();
        s
    }
}

impl ObserverSpec for SpectrumSpec {
    fn name(&self) -> &'static str {
        "spectrum"
    }
    fn every(&self) -> u64 {
        self.every
    }
    fn needs_dynamics(&self) -> bool {
        false
    }
    fn start(&self) -> Box<dyn Accumulator + '_> {
        Box::new(SpectrumAcc {
            spec: self,
            series: self.empty(),
            buf: vec![0.0; self.bins.len()],
        })
    }
    fn empty(&self) -> SeriesSet {
        SeriesSet::new(1, &self.block_len, BLOCK_BUDGET)
    }
    fn reduce(&self, series: &SeriesSet) -> Section {
        let (s, err): (Vec<f64>, Vec<f64>) = series
            .parts
            .iter()
            .map(|p| {
                let (m, e) = p.mean_err();
                (m[0], e[0])
            })
            .unzip();
        let (bmin, bmax) = series.block_range();
        let z: Vec<f64> = s
            .iter()
            .zip(&err)
            .zip(&self.theory)
            .map(|((m, e), t)| (m - t) / e)
            .collect();
        let mut sec = self.theory();
        sec.datasets.push(("S".into(), Data::F64(s.clone())));
        sec.datasets.push(("S_err".into(), Data::F64(err.clone())));
        sec.datasets.push(("z".into(), Data::F64(z.clone())));
        sec.datasets.push((
            "blocks".into(),
            Data::U64(series.parts.iter().map(|p| p.n_blocks() as u64).collect()),
        ));
        sec.datasets
            .push(("block_len".into(), Data::U64(self.block_len.clone())));
        sec.attrs
            .push(("samples_per_bin".into(), series.n_samples() as f64));
        let (nz, chi2, rms) = z_stats(&z);
        sec.attrs.push(("chi2".into(), chi2));
        sec.attrs.push(("z_rms".into(), rms));
        let mut r = format!(
            "Static spectrum S(q) = <|{c}_q|^2>/A ({}; {} samples per bin, in {bmin} to {bmax} blocks per bin)\n",
            self.bins_doc,
            series.n_samples(),
            c = self.component_name
        );
        r += &format!(
            "{:>12} {:>6} {:>12} {:>11} {:>12} {:>7}\n",
            "q", "modes", "S", "S_err", "S_theory", "z"
        );
        for i in rows_to_show(s.len(), 24) {
            r += &format!(
                "{:>12.5e} {:>6} {:>12.5e} {:>11.3e} {:>12.5e} {:>7.2}\n",
                self.bins.q[i], self.bins.modes[i], s[i], err[i], self.theory[i], z[i]
            );
        }
        if s.len() > 24 {
            r += &format!(
                "  ({} of {} bins shown; all in the HDF5 file)\n",
                rows_to_show(s.len(), 24).len(),
                s.len()
            );
        }
        r += &format!(
            "  chi^2 = {chi2:.1} for {nz} bins (chi^2/bin = {:.3}), rms z = {rms:.3}\n",
            chi2 / nz as f64
        );
        if bmin < 30 {
            r += &format!(
                "  warning: the slowest bins' error bars rest on only {bmin} blocks (20 correlation times each); run longer or more replicas\n"
            );
        }
        sec.report = r;
        sec.z.push(("S".into(), z));
        sec
    }
    fn theory(&self) -> Section {
        let mut sec = Section::new("spectrum");
        sec.datasets
            .push(("q".into(), Data::F64(self.bins.q.clone())));
        sec.datasets
            .push(("modes".into(), Data::U64(self.bins.modes.clone())));
        sec.datasets
            .push(("S_theory".into(), Data::F64(self.theory.clone())));
        sec.string_attrs
            .push(("bins".into(), self.bins_doc.clone()));
        sec.string_attrs
            .push(("component".into(), self.component_name.clone()));
        sec
    }
    fn memory_bytes(&self) -> usize {
        self.bins.len() * 8 * 2 + self.bins.bin_of.len() * 4
    }
    fn describe(&self) -> String {
        format!(
            "spectrum of {}: every {} steps, {} ({} bins), block lengths {} to {} observations",
            self.component_name,
            self.every,
            self.bins_doc,
            self.bins.len(),
            self.block_len.iter().min().unwrap_or(&0),
            self.block_len.iter().max().unwrap_or(&0)
        )
    }
}
