//! Time correlations C(q,t) = <x_a(q,t) x_b^*(q,0)>/A per bin, averaged over
//! modes, time origins and replicas: the height's with a fitted relaxation rate
//! per bin, and the model's other channels (director, cross correlations) with,
//! for a coupled 2x2 block, both of its eigen-rates.

use super::{
    Accumulator, BLOCK_BUDGET, Data, ObserverSpec, Section, SeriesSet, SeriesShape, bin_factors,
    block_len_for, fit_rate, fixed_weight_line, rows_to_show, z_stats,
};
use crate::checkpoint::codec::{Dec, Enc};
use crate::error::Result;
use crate::grid::{Binning, ModeSet};
use crate::integrate::{BlockMap, Fields, Gap, Integrator, PerMode, apply_affine};
use crate::model::Channel;
use crate::model::frey_nelson::ETA_B_SCSA;
use crate::observe::first_cumulant::PowerLaw;
use num_complex::Complex64;

/// The linear twin (`observe.correlation.twin`), a control variate for the
/// height's C(q,t). Each mode of the twin is an exact Ornstein-Uhlenbeck
/// process at the mode's first-cumulant rate Gamma_1 = Lambda kT/S (S from the
/// statics file), with the stationary variance A S, started at the run's h at
/// the first observation and driven by the run's own height normals, step by
/// step. For any start and any law of the run, E[w(s+t) w*(s)] =
/// e^{-Gamma_1 t} E|w(s)|^2 exactly (the noise after s is independent of
/// w(s)), so the accumulated
///   C_cv(t) = Re h(s+t) h*(s) - Re w(s+t) w*(s) + e^{-Gamma_1 t} |w(s)|^2
/// has the mean of C(t) whatever Gamma_1 is; where the sheet moves like its
/// twin (it does to ~98 % in the anomalous regime: the first cumulant is
/// close to the whole decay) the fluctuations cancel, and the rates fitted
/// to C_cv have errors several times smaller (docs/tethered.md, "The linear
/// twin").
pub struct Twin {
    /// One dt step of the twin (component 0 of a one-component field).
    map: BlockMap,
    n_complex: usize,
    modes: usize,
    /// Per tracked mode, the twin's conditional-mean factor over one lag,
    /// e^{-Gamma_1 every dt}.
    decay: Vec<f64>,
}

pub struct CorrelationSpec {
    /// HDF5 group: "correlation" (the height), "correlation/phonon_L", ...
    pub section: &'static str,
    /// Measured channels; the first is the component's own correlation (`C`),
    /// which sets the fit window and the rate.
    pub channels: Vec<Channel>,
    pub component_name: String,
    pub every: u64,
    pub max_lag: usize,
    /// Time between lags, every * dt.
    pub dt_lag: f64,
    pub bins: Binning,
    pub area: f64,
    /// Per channel, row-major [bin, lag].
    pub theory: Vec<Vec<f64>>,
    /// End of the rate fit's window per bin, in lags (fractional; 0 for an
    /// unresolved bin), chosen from theory alone.
    pub window: Vec<f64>,
    pub rate_theory: Vec<f64>,
    /// Block length per bin, in time origins.
    pub block_len: Vec<u64>,
    pub bins_doc: String,
    /// Distinct component pairs (a, b) accumulated as <x_a(t) x_b^*(0)>.
    pairs: Vec<(usize, usize)>,
    /// Per channel, indices into `pairs`.
    channel_pairs: Vec<Vec<usize>>,
    /// Components whose history is kept.
    comps: Vec<usize>,
    /// Packed modes of the resolved bins: the only ones whose history is kept.
    tracked: Vec<u32>,
    eigen: Option<Eigen>,
    prediction: Option<Prediction>,
    twin: Option<Twin>,
}

/// The first-cumulant prediction of the height's C(q,t) from an independent
/// statics run (tethered, `observe.correlation.statics`; docs/tethered.md,
/// "Dynamic exponent"): per mode S e^{-Gamma_1 t}, Gamma_1 = Lambda kT/S exact
/// as the initial decay rate. It sets the rate-fit windows (the harmonic ones are
/// far too long for an anomalously stiffened mode) and the dynamic-exponent fit.
pub struct Prediction {
    source: String,
    /// Row-major [bin, lag].
    c: Vec<f64>,
    /// The rate fit applied to `c` (Gamma_1 itself for a bin of one |q|).
    rate: Vec<f64>,
    /// Its relative error from the statics run's S: the bin's modes' relative
    /// errors averaged (exact for a bin of one |q|, an upper bound otherwise).
    rate_rel_err: Vec<f64>,
    /// Bins whose whole fit window (down to C/C(0) = e^-2) lies within max_lag:
    /// only those enter the exponent fit, so every bin's rate is the same
    /// fraction of its decay.
    full: Vec<bool>,
    z_range: (f64, f64),
    scaling: Scaling,
    /// Mobility exponent y of Lambda ~ q^-y (1 Zimm, 0 Rouse), if the kinetics has one.
    y: Option<f64>,
}

/// What the dynamic exponent z says about S(k,t) of the infinite sheet
/// (docs/tethered.md, "Dynamic exponent").
pub enum Scaling {
    /// Along the normal: alpha = (2 - eta_b)/z, with the statics run's eta_b
    /// and its error; Frey–Nelson's z = 4 - eta_b - y.
    Height { eta: Option<(f64, f64)> },
    /// In the plane: beta = w/z with S_u ~ q^-(2+w) fitted to the statics run's
    /// phonon spectrum over the z range; Frey–Nelson's z = 2 + w - y, and their
    /// w = 2 - 2 eta_b (Ward identity) from the statics run's eta_b.
    InPlane {
        spectrum: Option<PowerLaw>,
        eta: Option<(f64, f64)>,
    },
}

/// The fit window of a correlation row, in lags (fractional): where C(t)/C(0)
/// first falls to e^-2, by log-linear interpolation between the lags around it
/// (exact for one exponential: 2/(rate dt_lag)), or the last lag when it never does;
/// 0 (an unresolved bin) when C falls below e^-3 C(0) within one lag.
fn fit_window(row: &[f64]) -> f64 {
    if !(row[1] >= (-3.0f64).exp() * row[0]) {
        return 0.0;
    }
    let floor = (-2.0f64).exp() * row[0];
    match row.iter().position(|&v| !(v >= floor)) {
        None => (row.len() - 1) as f64,
        Some(k) => {
            let (a, b) = (row[k - 1], row[k]);
            let frac = if b > 0.0 {
                ((a / floor).ln() / (a / b).ln()).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (k - 1) as f64 + frac
        }
    }
}

/// Lags a window spans (`fit_lags`): the last lag it reaches into.
fn lags_spanned(end: f64) -> u64 {
    end.ceil() as u64
}

/// a/b and its error from those of a and b (independent).
fn ratio_with_error((a, ea): (f64, f64), (b, eb): (f64, f64)) -> (f64, f64) {
    (
        a / b,
        ((ea / b).powi(2) + (a * eb / (b * b)).powi(2)).sqrt(),
    )
}

/// Both eigen-rates of a 2x2 block from M(l) = C(l) C(0)^-1, whose eigenvalues are
/// e^{-rate t}: the slow rate at the lag nearest 1/slow, the fast at the lag
/// nearest 1/fast (NaN when even one lag is longer than 3/fast).
struct Eigen {
    /// Indices into `pairs` of (a,a), (a,b), (b,a), (b,b).
    quad: [usize; 4],
    /// Per bin, the lags for (slow, fast); 0 = unresolved.
    lags: Vec<[usize; 2]>,
    theory: Vec<[f64; 2]>,
    closed_form: Vec<[f64; 2]>,
}

impl Eigen {
    /// (slow, fast) rates from the row [pair][lag] of means.
    fn rates(&self, row: &[f64], nl: usize, lags: [usize; 2], dt_lag: f64) -> [f64; 2] {
        let at = |p: usize, l: usize| row[self.quad[p] * nl + l];
        let mut out = [f64::NAN; 2];
        for (k, &l) in lags.iter().enumerate() {
            if l == 0 {
                continue;
            }
            let c0 = [[at(0, 0), at(1, 0)], [at(2, 0), at(3, 0)]];
            let cl = [[at(0, l), at(1, l)], [at(2, l), at(3, l)]];
            let det0 = c0[0][0] * c0[1][1] - c0[0][1] * c0[1][0];
            // M = C(l) C(0)^-1; its trace and determinant.
            let inv = [
                [c0[1][1] / det0, -c0[0][1] / det0],
                [-c0[1][0] / det0, c0[0][0] / det0],
            ];
            let m = |i: usize, j: usize| cl[i][0] * inv[0][j] + cl[i][1] * inv[1][j];
            let tr = m(0, 0) + m(1, 1);
            let det = m(0, 0) * m(1, 1) - m(0, 1) * m(1, 0);
            let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
            let mu = if k == 0 {
                0.5 * tr + disc
            } else {
                0.5 * tr - disc
            };
            out[k] = if mu > 0.0 {
                -mu.ln() / (l as f64 * dt_lag)
            } else {
                f64::NAN
            };
        }
        out
    }
}

impl CorrelationSpec {
    /// `theory(a, b, m, t)` is the closed-form <x_a(t) x_b^*(0)>/A of packed mode m
    /// (a function of |q_m|, as every model's is: it is called once per |q|);
    /// `mode_rate(m)` its slowest relaxation rate (reported for unresolved bins);
    /// with `eigen = Some(((a, b), rates))`, `rates(m)` gives the closed-form
    /// (slow, fast) eigen-rates of the block of a and b. `fits` sees the blocks'
    /// shape before the theory table (bins x lags x pairs) is built, so a run
    /// too large for memory is refused before that table costs time and memory.
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    pub fn new(
        channels: Vec<Channel>,
        eigen: Option<((usize, usize), &dyn Fn(usize) -> [f64; 2])>,
        component_name: &str,
        every: u64,
        max_lag: usize,
        dt: f64,
        bins: Binning,
        ms: &ModeSet,
        theory: impl Fn(usize, usize, usize, f64) -> f64 + Sync,
        mode_rate: impl Fn(usize) -> f64,
        factor: &dyn Fn(usize) -> f64,
        n_obs: u64,
        bins_doc: String,
        fits: &dyn Fn(&SeriesShape) -> Result<()>,
    ) -> Result<Self> {
        let dt_lag = every as f64 * dt;
        let nl = max_lag + 1;
        let nb = bins.len();
        let mut pairs: Vec<(usize, usize)> = Vec::new();
        let index = |p: (usize, usize), pairs: &mut Vec<(usize, usize)>| {
            pairs.iter().position(|&q| q == p).unwrap_or_else(|| {
                pairs.push(p);
                pairs.len() - 1
            })
        };
        let channel_pairs: Vec<Vec<usize>> = channels
            .iter()
            .map(|ch| ch.pairs.iter().map(|&p| index(p, &mut pairs)).collect())
            .collect();
        let quad =
            eigen.map(|((a, b), _)| [(a, a), (a, b), (b, a), (b, b)].map(|p| index(p, &mut pairs)));
        // A block must span many correlation times and many lag windows.
        let samples = n_obs.saturating_sub(max_lag as u64);
        let block_len: Vec<u64> = bin_factors(&bins, factor)
            .iter()
            .map(|f| block_len_for(f * f, samples, 256).max((4 * nl as u64).min(samples.max(1))))
            .collect();
        fits(&SeriesShape::new(
            pairs.len() * nl,
            &block_len,
            BLOCK_BUDGET,
        ))?;
        // Theory of every pair, [pair][bin, lag]: once per distinct |q| of a bin,
        // the lags in parallel.
        let shares = bins.q_shares(ms);
        let pair_theory: Vec<Vec<f64>> = pairs
            .iter()
            .map(|&(a, b)| {
                use rayon::prelude::*;
                let cols: Vec<Vec<f64>> = (0..nl)
                    .into_par_iter()
                    .map(|l| {
                        let t = l as f64 * dt_lag;
                        shares
                            .iter()
                            .map(|sh| sh.iter().map(|&(m, w)| w * theory(a, b, m, t)).sum())
                            .collect()
                    })
                    .collect();
                let mut th = vec![0.0; nb * nl];
                for (l, col) in cols.into_iter().enumerate() {
                    for (bin, v) in col.into_iter().enumerate() {
                        th[bin * nl + l] = v;
                    }
                }
                th
            })
            .collect();
        let th: Vec<Vec<f64>> = channel_pairs
            .iter()
            .map(|idx| {
                (0..nb * nl)
                    .map(|i| idx.iter().map(|&p| pair_theory[p][i]).sum())
                    .collect()
            })
            .collect();
        // Fit window from theory alone: lags while C(t)/C(0) >= e^-2. A bin whose
        // correlation falls below e^-3 within one lag is unresolved (window 0).
        let h = &th[0];
        let window: Vec<f64> = (0..nb)
            .map(|b| {
                let row = &h[b * nl..(b + 1) * nl];
                fit_window(row)
            })
            .collect();
        let closed_form = bins.average(mode_rate);
        let rate_theory = (0..nb)
            .map(|b| {
                if window[b] == 0.0 {
                    closed_form[b]
                } else {
                    fit_rate(&h[b * nl..(b + 1) * nl], dt_lag, window[b])
                }
            })
            .collect();
        let eigen = eigen.zip(quad).map(|((_, rates), quad)| {
            let slow = bins.average(|m| rates(m)[0]);
            let fast = bins.average(|m| rates(m)[1]);
            let closed_form: Vec<[f64; 2]> =
                slow.iter().zip(&fast).map(|(&s, &f)| [s, f]).collect();
            let lags: Vec<[usize; 2]> = closed_form
                .iter()
                .map(|r| {
                    r.map(|g| {
                        let x = g * dt_lag;
                        if !(x <= 3.0) {
                            0
                        } else {
                            ((1.0 / x).round() as usize).clamp(1, max_lag)
                        }
                    })
                })
                .collect();
            let mut e = Eigen {
                quad,
                lags,
                theory: vec![],
                closed_form,
            };
            let np = pairs.len();
            e.theory = (0..nb)
                .map(|b| {
                    let row: Vec<f64> = (0..np)
                        .flat_map(|p| pair_theory[p][b * nl..(b + 1) * nl].to_vec())
                        .collect();
                    e.rates(&row, nl, e.lags[b], dt_lag)
                })
                .collect();
            e
        });
        let tracked = (0..ms.len() as u32)
            .filter(|&m| window[bins.bin_of[m as usize] as usize] > 0.0)
            .collect();
        let mut comps: Vec<usize> = pairs.iter().flat_map(|&(a, b)| [a, b]).collect();
        comps.sort_unstable();
        comps.dedup();
        Ok(CorrelationSpec {
            section: "correlation",
            channels,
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
            pairs,
            channel_pairs,
            comps,
            tracked,
            eigen,
            prediction: None,
            twin: None,
        })
    }

    /// Add the linear twin ([`Twin`]) at the first-cumulant rates `gamma` with
    /// the spectrum `s` (per packed mode, from the statics file); call after
    /// [`Self::set_prediction`], which fixes the tracked modes. `dt` is the
    /// integrator's step.
    pub fn set_twin(&mut self, ms: &ModeSet, s: &[f64], gamma: &[f64], dt: f64) {
        let (mut d, mut b) = (PerMode::new(1, ms.len()), PerMode::new(1, ms.len()));
        for m in 0..ms.len() {
            // q = 0 (S = 0) keeps its start value: d = 1, b = 0.
            let dm = (-gamma[m] * dt).exp();
            let split = if ms.is_real(m) {
                1.0
            } else {
                std::f64::consts::FRAC_1_SQRT_2
            };
            d.data[m] = dm;
            b.data[m] = split * (ms.area * s[m] * (1.0 - dm * dm)).max(0.0).sqrt();
        }
        let decay = self
            .tracked
            .iter()
            .map(|&m| (-gamma[m as usize] * dt * self.every as f64).exp())
            .collect();
        self.twin = Some(Twin {
            map: BlockMap::new(vec![0], d, b, ms.n_complex),
            n_complex: ms.n_complex,
            modes: ms.len(),
            decay,
        });
    }

    /// Rows of a bin's series: one per pair, and the twin's C_cv.
    fn rows(&self) -> usize {
        self.pairs.len() + usize::from(self.twin.is_some())
    }

    /// Compare with the first-cumulant prediction: `s`, `gamma` per packed mode
    /// (S(q) of the statics run and Lambda kT/S). The fit windows become the
    /// prediction's, `rate_theory` (the harmonic fit) is refitted over them, and
    /// the dynamic exponent is fitted over the bins with z_range.0 <= q <= z_range.1.
    /// Blocks span 20 times 1/`block_gamma`: the height's Gamma_1 for every field,
    /// since the phonons follow the slow height modes through the nonlinear strain.
    #[allow(clippy::too_many_arguments)]
    pub fn set_prediction(
        &mut self,
        ms: &ModeSet,
        s: &[f64],
        s_rel_err: &[f64],
        gamma: &[f64],
        block_gamma: &[f64],
        n_obs: u64,
        source: String,
        z_range: (f64, f64),
        scaling: Scaling,
        y: Option<f64>,
    ) {
        let (nb, nl) = (self.bins.len(), self.lags());
        let mut c = vec![0.0; nb * nl];
        for l in 0..nl {
            let t = l as f64 * self.dt_lag;
            let col = self.bins.average(|m| s[m] * (-gamma[m] * t).exp());
            for (b, v) in col.into_iter().enumerate() {
                c[b * nl + l] = v;
            }
        }
        let row = |b: usize| &c[b * nl..(b + 1) * nl];
        // q = 0 (pinned, C = 0) is unresolved.
        self.window = (0..nb)
            .map(|b| {
                if row(b)[0] > 0.0 {
                    fit_window(row(b))
                } else {
                    0.0
                }
            })
            .collect();
        let full = (0..nb)
            .map(|b| self.window[b] > 0.0 && row(b)[nl - 1] < (-2.0f64).exp() * row(b)[0])
            .collect();
        let rate = (0..nb)
            .map(|b| {
                let w = self.window[b];
                if w > 0.0 {
                    fit_rate(row(b), self.dt_lag, w)
                } else {
                    f64::NAN
                }
            })
            .collect();
        for b in 0..nb {
            if self.window[b] > 0.0 {
                let h = &self.theory[0][b * nl..(b + 1) * nl];
                self.rate_theory[b] = fit_rate(h, self.dt_lag, self.window[b]);
            }
        }
        // Blocks of 20 first-cumulant times of |x_q|^2 of `block_gamma` (the true
        // decay is slower, Jensen, so the harmonic blocks would be far longer
        // than needed).
        let samples = n_obs.saturating_sub(self.max_lag as u64);
        let f2 = bin_factors(&self.bins, &|m| (-2.0 * block_gamma[m] * self.dt_lag).exp());
        self.block_len = f2
            .iter()
            .map(|&f| block_len_for(f, samples, 256).max((4 * nl as u64).min(samples.max(1))))
            .collect();
        let window = &self.window;
        let bins = &self.bins;
        self.tracked = (0..ms.len() as u32)
            .filter(|&m| window[bins.bin_of[m as usize] as usize] > 0.0)
            .collect();
        let rate_rel_err = self.bins.average(|m| s_rel_err[m]);
        self.prediction = Some(Prediction {
            source,
            c,
            rate,
            rate_rel_err,
            full,
            z_range,
            scaling,
            y,
        });
    }

    /// Bins in the exponent fit's |q| range whose whole window fits in the lags.
    fn z_bins<'a>(&'a self, p: &'a Prediction) -> impl Iterator<Item = usize> + 'a {
        let (lo, hi) = p.z_range;
        (0..self.bins.len())
            .filter(move |&b| p.full[b] && self.bins.q[b] >= lo && self.bins.q[b] <= hi)
    }

    /// The prediction's datasets and the dynamic-exponent fit; the summary lines.
    fn predicted(
        &self,
        p: &Prediction,
        rate: &[f64],
        rate_err: &[f64],
        sec: &mut Section,
    ) -> String {
        let (nb, nl) = (self.bins.len(), self.lags());
        sec.datasets
            .push(("C_prediction".into(), Data::F64x2(p.c.clone(), nb, nl)));
        sec.datasets
            .push(("rate_prediction".into(), Data::F64(p.rate.clone())));
        sec.string_attrs
            .push(("prediction_source".into(), p.source.clone()));
        let (lo, hi) = p.z_range;
        let used: Vec<usize> = self
            .z_bins(p)
            .filter(|&b| rate[b] > 0.0 && rate_err[b] > 0.0 && rate_err[b].is_finite())
            .collect();
        let mut text = format!(
            "First-cumulant prediction C = S e^(-Gamma_1 t), Gamma_1 = Lambda kT/S, S from {} (the fit windows above are the prediction's)\n",
            p.source
        );
        let ratio: Vec<f64> = used.iter().map(|&b| rate[b] / p.rate[b]).collect();
        if used.len() < 3 {
            text += &format!(
                "  dynamic exponent: not fitted, {} bin(s) in [{lo:.4e}, {hi:.4e}] with a whole fit window (need 3: raise observe.correlation.max_lag or widen z_q_min .. z_q_max)\n",
                used.len()
            );
            return text;
        }
        let pts: Vec<(f64, f64, f64)> = used
            .iter()
            .map(|&b| (self.bins.q[b].ln(), rate[b].ln(), rate_err[b] / rate[b]))
            .collect();
        // Weights fixed by the prediction, not by the bins' own errors: the
        // inverse variance of a bin's ln rate is about (modes) x (decays seen)
        // ~ modes x Gamma_1 (constant within 20 % over the 128^2 Rouse range,
        // while a 4-replica run's jackknife errors scatter by 40 %). Weights 1/e²
        // from those errors moved the slope over q/q_th = 0.1 - 0.25 by 0.027
        // (docs/tethered.md, "The fit's weights"). The error is the bins' errors
        // propagated; chi² (residuals in units of the errors) is reported.
        let w: Vec<f64> = used
            .iter()
            .map(|&b| self.bins.modes[b] as f64 * p.rate[b])
            .collect();
        let (zd, ze, chi2, dof) = fixed_weight_line(&pts, &w);
        // The prediction's exponent with the statics run's errors propagated: the
        // excess z - zp has both errors (they are independent runs).
        let pred: Vec<(f64, f64, f64)> = used
            .iter()
            .zip(&pts)
            .map(|(&b, &(x, _, _))| (x, p.rate[b].ln(), p.rate_rel_err[b]))
            .collect();
        let (zp, zpe, _, _) = fixed_weight_line(&pred, &w);
        sec.string_attrs.push((
            "dynamic_exponent_weights".into(),
            "modes x Gamma_1 (first-cumulant rate) per bin".into(),
        ));
        let scalar = |v: f64| Data::F64(vec![v]);
        sec.datasets.push(("dynamic_exponent".into(), scalar(zd)));
        sec.datasets
            .push(("dynamic_exponent_err".into(), scalar(ze)));
        sec.datasets
            .push(("dynamic_exponent_prediction".into(), scalar(zp)));
        sec.datasets
            .push(("dynamic_exponent_prediction_err".into(), scalar(zpe)));
        sec.datasets
            .push(("dynamic_exponent_chi2".into(), scalar(chi2)));
        sec.datasets.push((
            "dynamic_exponent_bins".into(),
            Data::U64(vec![used.len() as u64]),
        ));
        sec.datasets.push((
            "dynamic_exponent_q_min".into(),
            scalar(self.bins.q[used[0]]),
        ));
        sec.datasets.push((
            "dynamic_exponent_q_max".into(),
            scalar(self.bins.q[*used.last().unwrap()]),
        ));
        let (rmin, rmax) = ratio
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
        text += &format!(
            "  dynamic exponent (rate ~ q^z, fit over {} bins with |q| in [{:.4e}, {:.4e}], weights modes x Gamma_1): z = {zd:.4} +- {ze:.4} (chi^2 = {chi2:.1} for {dof} dof); the prediction's rates give z = {zp:.4} +- {zpe:.4} with the same weights (the statics run's errors of S), so z - z_prediction = {:.4} +- {:.4}; measured/predicted rate {rmin:.3} .. {rmax:.3} (Jensen: <= 1)\n",
            used.len(),
            self.bins.q[used[0]],
            self.bins.q[*used.last().unwrap()],
            zd - zp,
            ze.hypot(zpe),
        );
        match &p.scaling {
            Scaling::Height { eta } => {
                if let Some((eta, eta_err)) = *eta {
                    // MSD ~ t^((2 - eta)/z) for any scaling function of C(q,t)/S = f(q^z t).
                    let (alpha, alpha_err) = ratio_with_error((2.0 - eta, eta_err), (zd, ze));
                    sec.datasets.push(("alpha_scaling".into(), scalar(alpha)));
                    sec.datasets
                        .push(("alpha_scaling_err".into(), scalar(alpha_err)));
                    text += &format!(
                        "  scaling exponent of S(k,t) in the infinite sheet, alpha = (2 - eta_b)/z = {alpha:.4} +- {alpha_err:.4} (eta_b = {eta:.4} +- {eta_err:.4} from the statics run)\n"
                    );
                    if let Some(y) = p.y {
                        let z_fn = |e: f64| 4.0 - e - y;
                        let fn_here = (2.0 - eta) / z_fn(eta);
                        let fn_scsa = (2.0 - ETA_B_SCSA) / z_fn(ETA_B_SCSA);
                        sec.datasets.push((
                            "alpha_frey_nelson".into(),
                            Data::F64(vec![fn_here, fn_scsa]),
                        ));
                        sec.datasets
                            .push(("dynamic_exponent_frey_nelson".into(), scalar(z_fn(eta))));
                        text += &format!(
                            "  Frey–Nelson: z = 4 - eta_b - y = {:.4} (y = {y}), alpha = (2 - eta_b)/z = {fn_here:.4} at this eta_b (z-score {:.2}), {fn_scsa:.4} at eta_b = {ETA_B_SCSA} (z-score {:.2})\n",
                            z_fn(eta),
                            (alpha - fn_here) / alpha_err,
                            (alpha - fn_scsa) / alpha_err
                        );
                    }
                }
            }
            Scaling::InPlane { spectrum, eta } => {
                let z_fn = |w: f64, y: f64| 2.0 + w - y;
                // [at w_statics, at the Ward w of eta_b, at eta_b = 0.821]; NaN where not known.
                let mut fn_betas = [f64::NAN; 3];
                if let Some(sp) = spectrum {
                    // S_u ~ q^-(2+w): the displacement grows as t^(w/z).
                    let (w, w_err) = (-sp.slope - 2.0, sp.err);
                    let (beta, beta_err) = ratio_with_error((w, w_err), (zd, ze));
                    sec.datasets.push(("w_statics".into(), scalar(w)));
                    sec.datasets.push(("w_statics_err".into(), scalar(w_err)));
                    sec.datasets.push(("beta_scaling".into(), scalar(beta)));
                    sec.datasets
                        .push(("beta_scaling_err".into(), scalar(beta_err)));
                    text += &format!(
                        "  in-plane exponent of S(k,t) in the infinite sheet, beta = w/z = {beta:.4} +- {beta_err:.4} (w = {w:.4} +- {w_err:.4} from the statics run's spectrum of this field, S ~ q^-(2+w) over {} bins, chi^2 = {:.1})\n",
                        sp.bins, sp.chi2
                    );
                    if let Some(y) = p.y {
                        sec.datasets
                            .push(("dynamic_exponent_frey_nelson".into(), scalar(z_fn(w, y))));
                        let b = w / z_fn(w, y);
                        fn_betas[0] = b;
                        text += &format!(
                            "  Frey–Nelson at this w: z = 2 + w - y = {:.4} (y = {y}), beta = w/z = {b:.4} (z-score {:.2})\n",
                            z_fn(w, y),
                            (beta - b) / beta_err
                        );
                    }
                }
                if let Some((eta, eta_err)) = *eta {
                    let w = 2.0 - 2.0 * eta;
                    sec.datasets.push(("w_ward".into(), scalar(w)));
                    sec.datasets
                        .push(("w_ward_err".into(), scalar(2.0 * eta_err)));
                    if let Some(y) = p.y {
                        let w_scsa = 2.0 - 2.0 * ETA_B_SCSA;
                        let (b, b_scsa) = (w / z_fn(w, y), w_scsa / z_fn(w_scsa, y));
                        fn_betas[1..].copy_from_slice(&[b, b_scsa]);
                        text += &format!(
                            "  Frey–Nelson with the Ward identity w = 2 - 2 eta_b = {w:.4} +- {:.4}: z = {:.4}, beta = {b:.4}; at eta_b = {ETA_B_SCSA}: beta = {b_scsa:.4}\n",
                            2.0 * eta_err,
                            z_fn(w, y)
                        );
                    }
                }
                if fn_betas.iter().any(|b| b.is_finite()) {
                    sec.datasets
                        .push(("beta_frey_nelson".into(), Data::F64(fn_betas.to_vec())));
                }
            }
        }
        text
    }

    fn lags(&self) -> usize {
        self.max_lag + 1
    }

    fn slot_of(&self, c: usize) -> usize {
        self.comps.iter().position(|&x| x == c).unwrap()
    }
}

struct CorrelationAcc<'a> {
    spec: &'a CorrelationSpec,
    series: SeriesSet,
    /// Ring of the last max_lag+1 snapshots, [comp][tracked mode] each.
    ring: Vec<Vec<Complex64>>,
    /// Per pair, the ring slots of its two components.
    pair_slots: Vec<(usize, usize)>,
    seen: usize,
    buf: Vec<f64>,
    twin: Option<TwinState>,
}

/// A replica's linear twin: its field, the stream it copies before each
/// advance, and the ring of its tracked modes (as `ring`).
struct TwinState {
    x: Fields,
    noise: crate::noise::Noise,
    started: bool,
    ring: Vec<Vec<Complex64>>,
    /// Per tracked mode, decay^lag while the lags are summed.
    pow: Vec<f64>,
}

impl Accumulator for CorrelationAcc<'_> {
    /// The twin takes the same dt steps with the height's normals of each.
    fn before_advance(
        &mut self,
        integrator: &dyn Integrator,
        gap: Gap,
        noise: &crate::noise::Noise,
    ) {
        let (Some(tw), Some(spec)) = (self.twin.as_mut(), self.spec.twin.as_ref()) else {
            return;
        };
        if !tw.started {
            return;
        }
        let (before, after) = integrator
            .height_normals()
            .expect("the plan checks that the integrator draws the height's normals per step");
        let Gap::Steps(k) = gap else {
            unreachable!("the twin needs a dynamics stepped every dt")
        };
        tw.noise.sync_from(noise);
        for _ in 0..k {
            if before > 0 {
                tw.noise.skip(before);
            }
            apply_affine(&mut tw.x, spec.n_complex, &spec.map, &mut tw.noise);
            if after > 0 {
                tw.noise.skip(after);
            }
        }
    }

    fn observe(&mut self, x: &Fields) {
        let spec = self.spec;
        let nl = spec.lags();
        let nt = spec.tracked.len();
        let np = spec.pairs.len();
        let w = spec.rows();
        let slot = self.seen % nl;
        if let Some(tw) = self.twin.as_mut() {
            if !tw.started {
                tw.x.c[0].copy_from_slice(&x.c[0]);
                tw.started = true;
            }
            for (dst, &m) in tw.ring[slot].iter_mut().zip(&spec.tracked) {
                *dst = tw.x.c[0][m as usize];
            }
        }
        for (k, &c) in spec.comps.iter().enumerate() {
            let field = &x.c[c];
            for (dst, &m) in self.ring[slot][k * nt..(k + 1) * nt]
                .iter_mut()
                .zip(&spec.tracked)
            {
                *dst = field[m as usize];
            }
        }
        self.seen += 1;
        if self.seen < nl {
            return;
        }
        self.buf.iter_mut().for_each(|b| *b = 0.0);
        let now = &self.ring[slot];
        for l in 0..nl {
            let past = &self.ring[(slot + nl - l) % nl];
            for (p, &(sa, sb)) in self.pair_slots.iter().enumerate() {
                let a = &now[sa * nt..(sa + 1) * nt];
                let b = &past[sb * nt..(sb + 1) * nt];
                for ((a, b), &m) in a.iter().zip(b).zip(&spec.tracked) {
                    let bin = spec.bins.bin_of[m as usize] as usize;
                    self.buf[(bin * w + p) * nl + l] += a.re * b.re + a.im * b.im;
                }
            }
        }
        if let (Some(tw), Some(twin)) = (self.twin.as_mut(), spec.twin.as_ref()) {
            // C_cv: the height's own pair minus the twin's, plus the twin's exact
            // conditional mean e^{-Gamma_1 t} |w(s)|^2.
            let sh = spec.slot_of(0);
            tw.pow.iter_mut().for_each(|p| *p = 1.0);
            let (hn, wn) = (&now[sh * nt..(sh + 1) * nt], &tw.ring[slot]);
            for l in 0..nl {
                let ps = (slot + nl - l) % nl;
                let (hp, wp) = (&self.ring[ps][sh * nt..(sh + 1) * nt], &tw.ring[ps]);
                for (j, &m) in spec.tracked.iter().enumerate() {
                    let bin = spec.bins.bin_of[m as usize] as usize;
                    let (a, b, c, d) = (hn[j], hp[j], wn[j], wp[j]);
                    self.buf[(bin * w + np) * nl + l] += (a.re * b.re + a.im * b.im)
                        - (c.re * d.re + c.im * d.im)
                        + tw.pow[j] * d.norm_sqr();
                    tw.pow[j] *= twin.decay[j];
                }
            }
        }
        let width = w * nl;
        for (bin, (&npk, part)) in spec
            .bins
            .packed
            .iter()
            .zip(&mut self.series.parts)
            .enumerate()
        {
            let norm = if spec.window[bin] > 0.0 {
                1.0 / (npk as f64 * spec.area)
            } else {
                f64::NAN
            };
            let row = &mut self.buf[bin * width..(bin + 1) * width];
            row.iter_mut().for_each(|v| *v *= norm);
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
        w.usize(self.seen);
        self.ring.iter().for_each(|s| w.c64s(s));
        // The twin's stream is copied from the run's before every advance.
        if let Some(tw) = &self.twin {
            w.bool(tw.started);
            tw.x.save(w);
            tw.ring.iter().for_each(|s| w.c64s(s));
        }
    }
    fn load(&mut self, r: &mut Dec) -> Result<()> {
        self.series.load(r)?;
        self.seen = r.usize()?;
        self.ring
            .iter_mut()
            .try_for_each(|s| r.c64s_into(s, "correlation history"))?;
        if let Some(tw) = self.twin.as_mut() {
            tw.started = r.bool()?;
            tw.x.load(r)?;
            tw.ring
                .iter_mut()
                .try_for_each(|s| r.c64s_into(s, "twin history"))?;
        }
        Ok(())
    }
}

impl ObserverSpec for CorrelationSpec {
    fn name(&self) -> &'static str {
        self.section
    }
    fn every(&self) -> u64 {
        self.every
    }
    fn needs_dynamics(&self) -> bool {
        true
    }
    fn start(&self) -> Box<dyn Accumulator + '_> {
        let nt = self.tracked.len();
        Box::new(CorrelationAcc {
            spec: self,
            series: self.empty(),
            ring: vec![vec![Complex64::new(0.0, 0.0); nt * self.comps.len()]; self.lags()],
            pair_slots: self
                .pairs
                .iter()
                .map(|&(a, b)| (self.slot_of(a), self.slot_of(b)))
                .collect(),
            seen: 0,
            buf: vec![0.0; self.bins.len() * self.rows() * self.lags()],
            twin: self.twin.as_ref().map(|t| TwinState {
                x: Fields::zeros(1, t.modes),
                noise: crate::noise::Noise::for_replica(0, 0),
                started: false,
                ring: vec![vec![Complex64::new(0.0, 0.0); nt]; self.lags()],
                pow: vec![1.0; nt],
            }),
        })
    }
    fn shapes(&self) -> Vec<SeriesShape> {
        vec![SeriesShape::new(
            self.rows() * self.lags(),
            &self.block_len,
            BLOCK_BUDGET,
        )]
    }
    fn reduce(&self, series: &SeriesSet) -> Section {
        let nl = self.lags();
        let nb = self.bins.len();
        let nch = self.channels.len();
        let mut c = vec![Vec::with_capacity(nb * nl); nch];
        let mut c_err = vec![Vec::with_capacity(nb * nl); nch];
        let (mut rate, mut rate_err) = (Vec::with_capacity(nb), Vec::with_capacity(nb));
        let (mut eig, mut eig_err) = (Vec::new(), Vec::new());
        let np = self.pairs.len();
        // With the twin: C_cv per lag and the plain C's rate, after the rest.
        let (mut cv, mut cv_err) = (Vec::new(), Vec::new());
        let (mut plain, mut plain_err) = (Vec::new(), Vec::new());
        let twin_at = nch * nl + 1 + if self.eigen.is_some() { 2 } else { 0 };
        for (b, part) in series.parts.iter().enumerate() {
            // Everything one bin reports, as one function of the mean row, so the
            // jackknife gives errors of sums, fits and eigen-rates alike.
            let f = |m: &[f64]| -> Vec<f64> {
                let mut out = Vec::with_capacity(nch * nl + 3);
                for idx in &self.channel_pairs {
                    for l in 0..nl {
                        out.push(idx.iter().map(|&p| m[p * nl + l]).sum());
                    }
                }
                let fit = |row: &[f64]| {
                    if self.window[b] == 0.0 {
                        f64::NAN
                    } else {
                        fit_rate(row, self.dt_lag, self.window[b])
                    }
                };
                let cv_row = &m[np * nl..(np * nl + nl).min(m.len())];
                out.push(if self.twin.is_some() {
                    fit(cv_row)
                } else {
                    fit(&out[..nl])
                });
                if let Some(e) = &self.eigen {
                    let lags = if self.window[b] == 0.0 {
                        [0, 0]
                    } else {
                        e.lags[b]
                    };
                    out.extend(e.rates(m, nl, lags, self.dt_lag));
                }
                if self.twin.is_some() {
                    let r = fit(&out[..nl]);
                    out.extend_from_slice(cv_row);
                    out.push(r);
                }
                out
            };
            let (est, err) = part.jackknife(f);
            for k in 0..nch {
                c[k].extend_from_slice(&est[k * nl..(k + 1) * nl]);
                c_err[k].extend_from_slice(&err[k * nl..(k + 1) * nl]);
            }
            rate.push(est[nch * nl]);
            rate_err.push(err[nch * nl]);
            if self.eigen.is_some() {
                eig.extend_from_slice(&est[nch * nl + 1..nch * nl + 3]);
                eig_err.extend_from_slice(&err[nch * nl + 1..nch * nl + 3]);
            }
            if self.twin.is_some() {
                cv.extend_from_slice(&est[twin_at..twin_at + nl]);
                cv_err.extend_from_slice(&err[twin_at..twin_at + nl]);
                plain.push(est[twin_at + nl]);
                plain_err.push(err[twin_at + nl]);
            }
        }
        let (bmin, bmax) = series.block_range();
        let z: Vec<f64> = rate
            .iter()
            .zip(&rate_err)
            .zip(&self.rate_theory)
            .map(|((r, e), t)| (r - t) / e)
            .collect();
        let mut sec = self.theory();
        let mut zc_all = Vec::new();
        for (k, ch) in self.channels.iter().enumerate() {
            let zc: Vec<f64> = c[k]
                .iter()
                .zip(&c_err[k])
                .zip(&self.theory[k])
                .map(|((m, e), t)| (m - t) / e)
                .collect();
            sec.datasets
                .push((ch.name.clone(), Data::F64x2(c[k].clone(), nb, nl)));
            sec.datasets.push((
                format!("{}_err", ch.name),
                Data::F64x2(c_err[k].clone(), nb, nl),
            ));
            let (_, chi2c, _) = z_stats(&zc);
            sec.attrs.push((format!("{}_chi2", ch.name), chi2c));
            zc_all.push((ch.name.clone(), zc));
        }
        sec.datasets.push(("rate".into(), Data::F64(rate.clone())));
        sec.datasets
            .push(("rate_err".into(), Data::F64(rate_err.clone())));
        sec.datasets.push(("rate_z".into(), Data::F64(z.clone())));
        let mut twin_line = String::new();
        if self.twin.is_some() {
            sec.datasets
                .push(("C_cv".into(), Data::F64x2(cv.clone(), nb, nl)));
            sec.datasets
                .push(("C_cv_err".into(), Data::F64x2(cv_err, nb, nl)));
            sec.datasets
                .push(("rate_plain".into(), Data::F64(plain.clone())));
            sec.datasets
                .push(("rate_plain_err".into(), Data::F64(plain_err.clone())));
            sec.string_attrs.push((
                "twin".into(),
                "rate and the dynamic exponent come from C_cv = <Re h(s+t) h*(s) - Re w(s+t) w*(s) + exp(-Gamma_1 t) |w(s)|^2>/A, w the linear twin: per mode an exact Ornstein-Uhlenbeck process at the first-cumulant rate Gamma_1 (rate_prediction's per-mode rate) with variance A S of the statics file, started at h at the first observation and driven by the run's own height normals; its mean is C's exactly, for any Gamma_1. rate_plain is the same fit of C itself".into(),
            ));
            // How much the twin bought: (plain error / twin error)^2 over the
            // bins of the exponent fit (else all resolved bins).
            let bins: Vec<usize> = match &self.prediction {
                Some(p) => self.z_bins(p).collect(),
                None => (0..nb).filter(|&b| self.window[b] > 0.0).collect(),
            };
            let mut gain: Vec<f64> = bins
                .iter()
                .map(|&b| (plain_err[b] / rate_err[b]).powi(2))
                .filter(|g| g.is_finite())
                .collect();
            gain.sort_by(f64::total_cmp);
            let dz: Vec<f64> = bins
                .iter()
                .map(|&b| (rate[b] - plain[b]) / plain_err[b])
                .filter(|v| v.is_finite())
                .collect();
            let (ndz, chi2dz, _) = z_stats(&dz);
            if !gain.is_empty() {
                twin_line = format!(
                    "  linear twin (control variate): rate variance {:.1}x smaller than the plain fit's (median over {} bins; {:.1} to {:.1}); twin - plain rates in plain errors: chi^2 = {chi2dz:.1} for {ndz} bins\n",
                    gain[gain.len() / 2],
                    gain.len(),
                    gain[0],
                    gain[gain.len() - 1]
                );
            }
        }
        let exponent = self
            .prediction
            .as_ref()
            .map(|p| self.predicted(p, &rate, &rate_err, &mut sec));
        let mut zr = Vec::new();
        if let Some(e) = &self.eigen {
            let th: Vec<f64> = e.theory.iter().flatten().copied().collect();
            zr = eig
                .iter()
                .zip(&eig_err)
                .zip(&th)
                .map(|((r, s), t)| (r - t) / s)
                .collect();
            sec.datasets
                .push(("rates".into(), Data::F64x2(eig.clone(), nb, 2)));
            sec.datasets
                .push(("rates_err".into(), Data::F64x2(eig_err.clone(), nb, 2)));
            sec.datasets
                .push(("rates_z".into(), Data::F64x2(zr.clone(), nb, 2)));
        }
        sec.datasets.push((
            "blocks".into(),
            Data::U64(series.parts.iter().map(|p| p.n_blocks() as u64).collect()),
        ));
        sec.datasets
            .push(("block_len".into(), Data::U64(self.block_len.clone())));
        let (nz, chi2, rms) = z_stats(&z);
        let (nzc, chi2c, _) = z_stats(&zc_all[0].1);
        sec.attrs.push(("rate_chi2".into(), chi2));
        let mut r = format!(
            "Relaxation C(q,t) = <{c}_q(t) {c}_q*(0)>/A, lags 0..{} x {:.4e} ({}; {} time origins, in {bmin} to {bmax} blocks per bin)\n",
            self.max_lag,
            self.dt_lag,
            self.bins_doc,
            series.n_samples(),
            c = self.component_name
        );
        let resolved: Vec<usize> = (0..nb).filter(|&b| self.window[b] > 0.0).collect();
        r += &format!(
            "{:>12} {:>12} {:>11} {:>12} {:>7} {:>7}\n",
            "q", "rate", "rate_err", "rate_theory", "z", "lags"
        );
        for i in rows_to_show(resolved.len(), 24)
            .into_iter()
            .map(|k| resolved[k])
        {
            r += &format!(
                "{:>12.5e} {:>12.5e} {:>11.3e} {:>12.5e} {:>7.2} {:>7.2}\n",
                self.bins.q[i], rate[i], rate_err[i], self.rate_theory[i], z[i], self.window[i]
            );
        }
        r += &format!(
            "  rates: chi^2 = {chi2:.1} for {nz} bins (chi^2/bin = {:.3}), rms z = {rms:.3}; C(q,t): chi^2/point = {:.3} over {nzc} points\n",
            chi2 / nz as f64,
            chi2c / nzc as f64
        );
        r += &twin_line;
        if let Some(text) = exponent {
            r += &text;
        }
        for (name, zc) in &zc_all[1..] {
            let (n, chi2, _) = z_stats(zc);
            r += &format!(
                "  {name}(q,t): chi^2/point = {:.3} over {n} points\n",
                chi2 / n as f64
            );
        }
        if let Some(e) = &self.eigen {
            r += "Eigen-rates of the coupled block, from the eigenvalues of C(t) C(0)^-1\n";
            r += &format!(
                "{:>12} {:>12} {:>11} {:>12} {:>7} {:>12} {:>11} {:>12} {:>7}\n",
                "q", "slow", "err", "theory", "z", "fast", "err", "theory", "z"
            );
            for i in rows_to_show(resolved.len(), 12)
                .into_iter()
                .map(|k| resolved[k])
            {
                r += &format!(
                    "{:>12.5e} {:>12.5e} {:>11.3e} {:>12.5e} {:>7.2} {:>12.5e} {:>11.3e} {:>12.5e} {:>7.2}\n",
                    self.bins.q[i],
                    eig[2 * i],
                    eig_err[2 * i],
                    e.theory[i][0],
                    zr[2 * i],
                    eig[2 * i + 1],
                    eig_err[2 * i + 1],
                    e.theory[i][1],
                    zr[2 * i + 1]
                );
            }
            let (n, chi2, rms) = z_stats(&zr);
            let unresolved_fast = resolved.iter().filter(|&&b| e.lags[b][1] == 0).count();
            r += &format!(
                "  eigen-rates: chi^2 = {chi2:.1} for {n} rates, rms z = {rms:.3}{}\n",
                if unresolved_fast > 0 {
                    format!(
                        "; the fast rate of {unresolved_fast} bins decays within one lag (NaN): observe more often"
                    )
                } else {
                    String::new()
                }
            );
            sec.z.push(("rates".into(), zr));
        }
        if resolved.len() < nb {
            let first = (0..nb).find(|&b| self.window[b] == 0.0).unwrap();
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
        for (name, zc) in zc_all {
            sec.z.push((name, zc));
        }
        sec
    }
    fn theory(&self) -> Section {
        let nl = self.lags();
        let mut sec = Section::new(self.section);
        sec.datasets.push((
            "t".into(),
            Data::F64((0..nl).map(|l| l as f64 * self.dt_lag).collect()),
        ));
        sec.datasets
            .push(("q".into(), Data::F64(self.bins.q.clone())));
        sec.datasets
            .push(("modes".into(), Data::U64(self.bins.modes.clone())));
        for (ch, th) in self.channels.iter().zip(&self.theory) {
            sec.datasets.push((
                format!("{}_theory", ch.name),
                Data::F64x2(th.clone(), self.bins.len(), nl),
            ));
            if !ch.doc.is_empty() {
                sec.string_attrs
                    .push((format!("{}_doc", ch.name), ch.doc.clone()));
            }
        }
        sec.datasets
            .push(("rate_theory".into(), Data::F64(self.rate_theory.clone())));
        sec.datasets.push((
            "fit_lags".into(),
            Data::U64(self.window.iter().map(|&w| lags_spanned(w)).collect()),
        ));
        sec.datasets.push((
            "fit_window".into(),
            Data::F64(self.window.iter().map(|&w| w * self.dt_lag).collect()),
        ));
        if let Some(e) = &self.eigen {
            let nb = self.bins.len();
            sec.datasets.push((
                "rates_theory".into(),
                Data::F64x2(e.theory.iter().flatten().copied().collect(), nb, 2),
            ));
            sec.datasets.push((
                "rates_closed_form".into(),
                Data::F64x2(e.closed_form.iter().flatten().copied().collect(), nb, 2),
            ));
            sec.datasets.push((
                "rates_lags".into(),
                Data::U64(e.lags.iter().flatten().map(|&l| l as u64).collect()),
            ));
            sec.string_attrs.push((
                "rates_fit".into(),
                "rates[bin, 0|1] = slow|fast eigen-rate of the coupled block: -ln(mu)/t with mu the larger|smaller eigenvalue of C(t) C(0)^-1 (2x2 block correlation matrix) at t = rates_lags x dt_lag, the lag nearest 1/rate; rates_theory is the same estimator applied to the theory matrices, rates_closed_form the bin-averaged closed-form eigenvalues of Lambda E; NaN where 3/rate is shorter than one lag".into(),
            ));
        }
        sec.string_attrs
            .push(("bins".into(), self.bins_doc.clone()));
        sec.string_attrs
            .push(("component".into(), self.component_name.clone()));
        sec.string_attrs.push((
            "rate_fit".into(),
            "least-squares slope of ln C(t) over t in [0, fit_window], taken continuously on the piecewise-quadratic interpolant of the lags (so the window is the same fraction of the decay at any lag spacing); fit_window is where theory C(t)/C(0) falls to exp(-2) (log-linear between lags), fit_lags the last lag it reaches into; rate_theory is the same fit of C_theory; fit_lags = 0 (rate and C NaN, not measured; rate_theory the bin-averaged closed-form rate) where theory falls below exp(-3) within one lag: unresolved, observe more often".into(),
        ));
        sec
    }
    fn memory_bytes(&self) -> usize {
        let twin = self.twin.as_ref().map_or(0, |t| {
            self.lags() * self.tracked.len() * 16 + t.modes * 16 + self.tracked.len() * 8
        });
        self.lags() * self.tracked.len() * self.comps.len() * 16
            + 2 * self.bins.len() * self.rows() * self.lags() * 8
            + twin
    }
    fn describe(&self) -> String {
        format!(
            "correlation of {} ({} in /{}): every {} steps, lags 0..{} ({:.4e} apart), {} ({} bins, {} resolved, {} modes tracked), block lengths {} to {} time origins",
            self.component_name,
            self.channels
                .iter()
                .map(|c| c.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            self.section,
            self.every,
            self.max_lag,
            self.dt_lag,
            self.bins_doc,
            self.bins.len(),
            self.window.iter().filter(|&&w| w > 0.0).count(),
            self.tracked.len(),
            self.block_len.iter().min().unwrap_or(&0),
            self.block_len.iter().max().unwrap_or(&0)
        ) + &self
            .prediction
            .as_ref()
            .map(|p| {
                let fits = self.z_bins(p).count();
                format!(
                    "; rate windows and blocks from the first-cumulant prediction of {}; dynamic exponent over |q| in [{:.4e}, {:.4e}]: {fits} bins whose window fits in the lags{}",
                    p.source,
                    p.z_range.0,
                    p.z_range.1,
                    if self.twin.is_some() {
                        "; rates from the linear twin's control variate (an exact OU process per mode at its first-cumulant rate, driven by the run's height normals: C_cv, rate_plain)"
                    } else {
                        ""
                    }
                )
            })
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::{fit_window, lags_spanned};

    /// The window of one exponential ends at exactly 2/(rate dt): between lags, at a lag,
    /// and within the first lag; a row that never falls to e^-2 gives its last lag, one
    /// that falls below e^-3 within one lag is unresolved (0). An off-by-one in the
    /// crossing (the lag after it, or the one before) fails the first assertion.
    #[test]
    fn fit_window_ends_where_theory_falls_to_e_minus_2() {
        for (rate, dt) in [(0.37, 0.5), (0.5, 1.0), (2.2, 0.5), (0.01, 1.0)] {
            let row: Vec<f64> = (0..40)
                .map(|l| 3.0 * (-rate * dt * l as f64).exp())
                .collect();
            let end = fit_window(&row);
            let exact = (2.0 / (rate * dt)).min(39.0);
            assert!(
                (end - exact).abs() < 1e-12 * exact,
                "{rate} {dt}: {end} vs {exact}"
            );
            assert_eq!(lags_spanned(end), exact.ceil() as u64);
        }
        let fast: Vec<f64> = (0..10).map(|l| (-3.5 * l as f64).exp()).collect();
        assert_eq!(fit_window(&fast), 0.0);
    }
}
