//! Radially binned static spectra: the height's S(q) = <|h_q|^2>/A and any other
//! channel the model declares (director spectra), each a sum of <x_a x_b^*>/A.

use super::{
    Accumulator, BLOCK_BUDGET, Data, ObserverSpec, Section, SeriesSet, bin_factors, block_len_for,
    rows_to_show, z_stats,
};
use crate::checkpoint::codec::{Dec, Enc};
use crate::error::Result;
use crate::grid::{Binning, ModeSet};
use crate::integrate::Fields;
use crate::model::Channel;

pub struct SpectrumSpec {
    /// Measured channels; the first is the height (`S`).
    pub channels: Vec<Channel>,
    pub component_name: String,
    pub every: u64,
    pub bins: Binning,
    pub area: f64,
    /// Per channel, per bin.
    pub theory: Vec<Vec<f64>>,
    /// Block length per bin, in observations.
    pub block_len: Vec<u64>,
    /// How the bins were made, for the file and the summary.
    pub bins_doc: String,
}

impl SpectrumSpec {
    /// `theory(c, m)` is the closed-form spectrum of component c at packed mode m;
    /// `factor(m)` its per-observation amplitude factor; `n_obs` observations per replica.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        channels: Vec<Channel>,
        component_name: &str,
        every: u64,
        bins: Binning,
        ms: &ModeSet,
        theory: impl Fn(usize, usize) -> f64,
        factor: &dyn Fn(usize) -> f64,
        n_obs: u64,
        bins_doc: String,
    ) -> Self {
        // Spectra are equal-time, so only diagonal pairs have a closed form here.
        let th = channels
            .iter()
            .map(|ch| {
                bins.average(|m| {
                    ch.pairs
                        .iter()
                        .map(|&(a, b)| {
                            assert_eq!(a, b, "spectrum channels are sums of |x_c|^2");
                            theory(a, m)
                        })
                        .sum()
                })
            })
            .collect();
        let block_len = bin_factors(&bins, factor)
            .iter()
            .map(|f| block_len_for(f * f, n_obs, 256))
            .collect();
        SpectrumSpec {
            channels,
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
        let nch = self.spec.channels.len();
        self.buf.iter_mut().for_each(|b| *b = 0.0);
        for (k, ch) in self.spec.channels.iter().enumerate() {
            for &(c, _) in &ch.pairs {
                for (z, &b) in x.c[c].iter().zip(&self.spec.bins.bin_of) {
                    self.buf[b as usize * nch + k] += z.norm_sqr();
                }
            }
        }
        for (b, (&np, part)) in self
            .spec
            .bins
            .packed
            .iter()
            .zip(&mut self.series.parts)
            .enumerate()
        {
            let row = &mut self.buf[b * nch..(b + 1) * nch];
            row.iter_mut()
                .for_each(|v| *v /= np as f64 * self.spec.area);
            part.push(row);
        }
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
            buf: vec![0.0; self.bins.len() * self.channels.len()],
        })
    }
    fn empty(&self) -> SeriesSet {
        SeriesSet::new(self.channels.len(), &self.block_len, BLOCK_BUDGET)
    }
    fn reduce(&self, series: &SeriesSet) -> Section {
        let nch = self.channels.len();
        let nb = self.bins.len();
        let mut vals = vec![vec![0.0; nb]; nch];
        let mut errs = vec![vec![0.0; nb]; nch];
        for (b, p) in series.parts.iter().enumerate() {
            let (m, e) = p.mean_err();
            for k in 0..nch {
                vals[k][b] = m[k];
                errs[k][b] = e[k];
            }
        }
        let (bmin, bmax) = series.block_range();
        let mut sec = self.theory();
        sec.datasets.push((
            "blocks".into(),
            Data::U64(series.parts.iter().map(|p| p.n_blocks() as u64).collect()),
        ));
        sec.datasets
            .push(("block_len".into(), Data::U64(self.block_len.clone())));
        sec.attrs
            .push(("samples_per_bin".into(), series.n_samples() as f64));
        let mut r = String::new();
        for (k, ch) in self.channels.iter().enumerate() {
            let (s, err, th) = (&vals[k], &errs[k], &self.theory[k]);
            let z: Vec<f64> = s
                .iter()
                .zip(err)
                .zip(th)
                .map(|((m, e), t)| (m - t) / e)
                .collect();
            let name = &ch.name;
            // The height's z-scores keep their historical name `z`.
            let zname = if k == 0 {
                "z".to_string()
            } else {
                format!("{name}_z")
            };
            sec.datasets.push((name.clone(), Data::F64(s.clone())));
            sec.datasets
                .push((format!("{name}_err"), Data::F64(err.clone())));
            sec.datasets.push((zname, Data::F64(z.clone())));
            let (nz, chi2, rms) = z_stats(&z);
            let prefix = if k == 0 {
                String::new()
            } else {
                format!("{name}_")
            };
            sec.attrs.push((format!("{prefix}chi2"), chi2));
            sec.attrs.push((format!("{prefix}z_rms"), rms));
            if k == 0 {
                r += &format!(
                    "Static spectrum S(q) = <|{c}_q|^2>/A ({}; {} samples per bin, in {bmin} to {bmax} blocks per bin)\n",
                    self.bins_doc,
                    series.n_samples(),
                    c = self.component_name
                );
            } else {
                r += &format!("Spectrum {name} = {}\n", ch.doc);
            }
            let most = if k == 0 { 24 } else { 8 };
            r += &format!(
                "{:>12} {:>6} {:>12} {:>11} {:>12} {:>7}\n",
                "q", "modes", name, "err", "theory", "z"
            );
            for i in rows_to_show(s.len(), most) {
                r += &format!(
                    "{:>12.5e} {:>6} {:>12.5e} {:>11.3e} {:>12.5e} {:>7.2}\n",
                    self.bins.q[i], self.bins.modes[i], s[i], err[i], th[i], z[i]
                );
            }
            if s.len() > most {
                r += &format!(
                    "  ({} of {} bins shown; all in the HDF5 file)\n",
                    rows_to_show(s.len(), most).len(),
                    s.len()
                );
            }
            r += &format!(
                "  {name}: chi^2 = {chi2:.1} for {nz} bins (chi^2/bin = {:.3}), rms z = {rms:.3}\n",
                chi2 / nz as f64
            );
            sec.z.push((name.clone(), z));
        }
        if bmin < 30 {
            r += &format!(
                "  warning: the slowest bins' error bars rest on only {bmin} blocks (20 correlation times each); run longer or more replicas\n"
            );
        }
        sec.report = r;
        sec
    }
    fn theory(&self) -> Section {
        let mut sec = Section::new("spectrum");
        sec.datasets
            .push(("q".into(), Data::F64(self.bins.q.clone())));
        sec.datasets
            .push(("modes".into(), Data::U64(self.bins.modes.clone())));
        for (ch, th) in self.channels.iter().zip(&self.theory) {
            sec.datasets
                .push((format!("{}_theory", ch.name), Data::F64(th.clone())));
            if !ch.doc.is_empty() {
                sec.string_attrs
                    .push((format!("{}_doc", ch.name), ch.doc.clone()));
            }
        }
        sec.string_attrs
            .push(("bins".into(), self.bins_doc.clone()));
        sec.string_attrs
            .push(("component".into(), self.component_name.clone()));
        sec
    }
    fn memory_bytes(&self) -> usize {
        self.bins.len() * 8 * 2 * self.channels.len() + self.bins.bin_of.len() * 4
    }
    fn describe(&self) -> String {
        format!(
            "spectrum of {} ({}): every {} steps, {} ({} bins), block lengths {} to {} observations",
            self.component_name,
            self.channels
                .iter()
                .map(|c| c.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            self.every,
            self.bins_doc,
            self.bins.len(),
            self.block_len.iter().min().unwrap_or(&0),
            self.block_len.iter().max().unwrap_or(&0)
        )
    }
}
