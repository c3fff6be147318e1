//! Radially binned static spectra: the height's S(q) = <|h_q|^2>/A and any other
//! channel the model declares (director spectra), each a sum of <x_a x_b^*>/A.

use super::{
    Accumulator, BLOCK_BUDGET, Data, ObserverSpec, Section, SeriesSet, SeriesShape, bin_factors,
    block_len_for, rows_to_show, z_stats,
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
    /// Renormalised rigidity kappa_R = kT <q^-4>/S per bin (models that declare
    /// a height self-energy).
    pub kappa_r: Option<KappaR>,
}

/// Per bin: kT <q^-4>_bin (kappa_R = this / S, which is kT/(q^4 S) for a
/// distinct-|q| bin and kappa for any bin of a harmonic sheet), and the
/// harmonic and one-loop predictions.
#[derive(Clone, Debug)]
pub struct KappaR {
    pub kt_inv_q4: Vec<f64>,
    pub harmonic: Vec<f64>,
    pub one_loop: Vec<f64>,
    pub one_loop_doc: String,
}

impl KappaR {
    /// `e_h(m)` the harmonic height energy, `sigma(m)` the one-loop self-energy.
    pub fn new(
        bins: &Binning,
        ms: &ModeSet,
        kt: f64,
        e_h: impl Fn(usize) -> f64,
        sigma: impl Fn(usize) -> f64,
        one_loop_doc: String,
    ) -> Self {
        let kt_inv_q4 = bins.average(|m| kt / ms.q[m].powi(4));
        let s_h = bins.average(|m| kt / e_h(m));
        let s_1 = bins.average(|m| kt / (e_h(m) + sigma(m)));
        KappaR {
            harmonic: kt_inv_q4.iter().zip(&s_h).map(|(a, s)| a / s).collect(),
            one_loop: kt_inv_q4.iter().zip(&s_1).map(|(a, s)| a / s).collect(),
            kt_inv_q4,
            one_loop_doc,
        }
    }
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
            kappa_r: None,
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
    fn shapes(&self) -> Vec<SeriesShape> {
        vec![SeriesShape::new(
            self.channels.len(),
            &self.block_len,
            BLOCK_BUDGET,
        )]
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
        if let Some(kr) = &self.kappa_r {
            let (s, err) = (&vals[0], &errs[0]);
            let k: Vec<f64> = kr.kt_inv_q4.iter().zip(s).map(|(a, s)| a / s).collect();
            let ke: Vec<f64> = k
                .iter()
                .zip(s.iter().zip(err))
                .map(|(k, (s, e))| k * e / s)
                .collect();
            let z1: Vec<f64> = k
                .iter()
                .zip(&ke)
                .zip(&kr.one_loop)
                .map(|((k, e), t)| (k - t) / e)
                .collect();
            r += &format!(
                "Renormalised rigidity kappa_R = kT <q^-4>/S (= kT/(q^4 S) per distinct |q|), harmonic kappa_R = kappa; one loop: {}\n",
                kr.one_loop_doc
            );
            r += &format!(
                "{:>12} {:>12} {:>11} {:>12} {:>12} {:>7}\n",
                "q", "kappa_R", "err", "harmonic", "one-loop", "z_1loop"
            );
            for i in rows_to_show(k.len(), 12) {
                r += &format!(
                    "{:>12.5e} {:>12.5e} {:>11.3e} {:>12.5e} {:>12.5e} {:>7.2}\n",
                    self.bins.q[i], k[i], ke[i], kr.harmonic[i], kr.one_loop[i], z1[i]
                );
            }
            sec.datasets.push(("kappa_R".into(), Data::F64(k)));
            sec.datasets.push(("kappa_R_err".into(), Data::F64(ke)));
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
        if let Some(kr) = &self.kappa_r {
            sec.datasets
                .push(("kappa_R_theory".into(), Data::F64(kr.harmonic.clone())));
            sec.datasets
                .push(("kappa_R_one_loop".into(), Data::F64(kr.one_loop.clone())));
            sec.string_attrs
                .push(("kappa_R_one_loop_doc".into(), kr.one_loop_doc.clone()));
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
