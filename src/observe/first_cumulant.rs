//! First-cumulant prediction of the tethered sheet's S(k,t) from the static
//! spectra of an independent statics run (`observe.scattering.statics`;
//! docs/tethered.md, "Anomalous regime: the first-cumulant prediction").
//!
//! Per mode C(q,t) = S(q) exp(-Gamma(q) t) with Gamma(q) = Lambda(q) kT / S(q):
//! for overdamped dynamics with a state-independent mobility the initial decay
//! rate of every mode is exactly Lambda kT / S whatever the potential, so only the
//! single exponential per mode (the dynamic-scaling hypothesis) and the Gaussian
//! form S(k,t) = exp(-k^2 <d^2(t)>/2) are assumptions. S(q) comes from the
//! statics file's `/spectrum` (one bin per distinct |q|), never from the run it
//! is compared with.

use crate::error::{Error, Result};
use crate::grid::{Binning, ModeSet};
use crate::io::h5::Reader;
use crate::scene::{self, Bins, Scene};

/// The statics run's spectra per distinct |q| of this scene's grid.
pub struct StaticSpectra {
    pub file: String,
    /// Integrator and seed of the statics run, for the summary.
    pub origin: String,
    bin_of: Vec<u32>,
    /// |q| of each bin.
    q: Vec<f64>,
    /// h, u_L, u_T: mean and error per bin.
    s: [Vec<f64>; 3],
    err: [Vec<f64>; 3],
    /// The statics run's `/anomalous` fit, when it has one.
    pub anomalous: Option<AnomalousFit>,
}

/// eta_b of a statics run with its error and the |q| range it was fitted over.
#[derive(Clone, Copy, Debug)]
pub struct AnomalousFit {
    pub eta: f64,
    pub eta_err: f64,
    pub q_min: f64,
    pub q_max: f64,
}

/// S ~ q^slope fitted to a statics spectrum.
#[derive(Clone, Copy, Debug)]
pub struct PowerLaw {
    pub slope: f64,
    pub err: f64,
    pub chi2: f64,
    pub bins: usize,
}

/// One field direction's prediction: per packed mode S and Gamma, and the bin.
pub struct Channel {
    pub weight: f64,
    pub s: Vec<f64>,
    pub gamma: Vec<f64>,
    s_err_bin: Vec<f64>,
    bin_of: Vec<u32>,
    /// Lambda(q) kT per packed mode (Gamma = this / S).
    lkt: Vec<f64>,
}

impl Channel {
    /// The statics run's relative error of S per packed mode (0 at q = 0): the
    /// relative error of that mode's first-cumulant rate Gamma_1 = Lambda kT/S.
    pub fn s_rel_err(&self) -> Vec<f64> {
        self.s
            .iter()
            .zip(&self.bin_of)
            .map(|(&s, &b)| {
                if s > 0.0 {
                    self.s_err_bin[b as usize] / s
                } else {
                    0.0
                }
            })
            .collect()
    }
}

impl StaticSpectra {
    /// Read and check `path`: a tethered run of the same membrane and box with
    /// `observe.spectrum.bins = "distinct"`. `key_at` names the scene file and
    /// `key` the scene key, for errors.
    pub fn read(path: &str, scene: &Scene, ms: &ModeSet, key_at: &str, key: &str) -> Result<Self> {
        let bad = |why: String| Error::input(format!("{key_at}: {key} = {path:?}: {why}"));
        if !std::path::Path::new(path).is_file() {
            return Err(bad(
                "no such file (run the statics scene first; the path is relative to the working directory)".into(),
            ));
        }
        let r = Reader::open(std::path::Path::new(path)).map_err(|e| bad(e.to_string()))?;
        let text = r
            .root_string("scene")
            .ok_or_else(|| bad("not a flicker result (no resolved scene attribute)".into()))?;
        let st = scene::parse(&text, path, "statics", &[]).map_err(|e| {
            bad(format!(
                "its resolved scene does not parse: {}",
                e.to_string().lines().next().unwrap_or("")
            ))
        })?;
        if st.membrane != scene.membrane
            || st.box_.n != scene.box_.n
            || st.box_.length != scene.box_.length
        {
            return Err(bad(
                "must be a run of the same [membrane] and [box] (model, kappa, tension, kT, lame_mu, lame_lambda, n, length)".into(),
            ));
        }
        if st.observe.spectrum.as_ref().map(|s| s.bins) != Some(Bins::Distinct) {
            return Err(bad(
                "needs [observe.spectrum] with bins = \"distinct\" (one bin per |q|)".into(),
            ));
        }
        let bins = Binning::new(ms, Bins::Distinct);
        let get = |name: &str| -> Result<Vec<f64>> {
            let v = r
                .dataset_f64(&format!("spectrum/{name}"))?
                .ok_or_else(|| bad(format!("no dataset /spectrum/{name}")))?
                .0;
            if v.len() != bins.q.len() || v.iter().any(|x| !x.is_finite() || *x < 0.0) {
                return Err(bad(format!(
                    "/spectrum/{name} must hold {} finite values >= 0 (one per distinct |q|), found {}",
                    bins.q.len(),
                    v.len()
                )));
            }
            Ok(v)
        };
        let q = get("q")?;
        if q.iter()
            .zip(&bins.q)
            .any(|(a, b)| (a - b).abs() > 1e-9 * b.max(1.0))
        {
            return Err(bad(
                "its /spectrum/q are not this grid's distinct |q|".into()
            ));
        }
        let s = [get("S")?, get("phonon_L")?, get("phonon_T")?];
        let err = [get("S_err")?, get("phonon_L_err")?, get("phonon_T_err")?];
        // q = 0 is pinned; every other bin needs a positive spectrum.
        for (c, v) in s.iter().enumerate() {
            if let Some(b) = (0..v.len()).find(|&b| bins.q[b] > 0.0 && v[b] <= 0.0) {
                return Err(bad(format!(
                    "spectrum {c} is not positive at |q| = {:.4e}",
                    bins.q[b]
                )));
            }
        }
        let origin = format!(
            "{}, integrator {}, seed {}, {} replicas",
            path,
            st.dynamics.integrator.name(),
            st.run.seed,
            st.run.replicas
        );
        let scalar = |name: &str| -> Result<Option<f64>> {
            Ok(r.dataset_f64(&format!("anomalous/{name}"))?
                .and_then(|(v, _)| v.first().copied())
                .filter(|x| x.is_finite()))
        };
        let anomalous = match (
            scalar("eta")?,
            scalar("eta_err")?,
            scalar("q_min")?,
            scalar("q_max")?,
        ) {
            (Some(eta), Some(eta_err), Some(q_min), Some(q_max)) => Some(AnomalousFit {
                eta,
                eta_err,
                q_min,
                q_max,
            }),
            _ => None,
        };
        Ok(StaticSpectra {
            file: path.to_string(),
            origin,
            bin_of: bins.bin_of,
            q,
            s,
            err,
            anomalous,
        })
    }

    /// Power law S_c ~ q^slope over the bins with lo <= |q| <= hi: weighted
    /// least squares of ln S on ln q with the bins' errors (different modes, so
    /// independent), the error scaled by sqrt(chi^2/dof) when that exceeds 1.
    /// None with fewer than 3 bins.
    pub fn power_law(&self, c: usize, (lo, hi): (f64, f64)) -> Option<PowerLaw> {
        let pts: Vec<(f64, f64, f64)> = (0..self.q.len())
            .filter(|&b| self.q[b] >= lo && self.q[b] <= hi && self.s[c][b] > 0.0)
            .map(|b| {
                (
                    self.q[b].ln(),
                    self.s[c][b].ln(),
                    self.err[c][b] / self.s[c][b],
                )
            })
            .collect();
        if pts.len() < 3 || pts.iter().any(|p| !(p.2 > 0.0)) {
            return None;
        }
        let (slope, err, chi2, dof) = super::weighted_line(&pts);
        let birge = (chi2 / dof.max(1) as f64).max(1.0).sqrt();
        Some(PowerLaw {
            slope,
            err: err * birge,
            chi2,
            bins: pts.len(),
        })
    }

    /// The prediction of field component `c` (0 = h, 1 = u_L, 2 = u_T) with
    /// weight `weight` in the displacement along k; `mobility(q)` is that
    /// component's Lambda(q) as the model evolves it (Zimm's 1/(4 eta q) or
    /// 1/(2 eta q), `dynamics.friction_inplane` for the phonons).
    pub fn channel(
        &self,
        c: usize,
        weight: f64,
        ms: &ModeSet,
        mobility: &dyn Fn(f64) -> f64,
        kt: f64,
    ) -> Channel {
        let (mut s, mut gamma, mut lkt) = (Vec::new(), Vec::new(), Vec::new());
        for m in 0..ms.len() {
            let b = self.bin_of[m] as usize;
            if ms.q[m] > 0.0 {
                let l = mobility(ms.q[m]) * kt;
                s.push(self.s[c][b]);
                gamma.push(l / self.s[c][b]);
                lkt.push(l);
            } else {
                s.push(0.0);
                gamma.push(0.0);
                lkt.push(0.0);
            }
        }
        Channel {
            weight,
            s,
            gamma,
            s_err_bin: self.err[c].clone(),
            bin_of: self.bin_of.clone(),
            lkt,
        }
    }
}

/// The predicted displacement per lag, (2/A) sum_q w S (1 - e^{-Gamma t}) over
/// the full plane, and one perturbed copy per (channel, bin) with that bin's S
/// moved by its error (for the linear error propagation of everything fitted).
pub fn msd_and_perturbations(
    ms: &ModeSet,
    channels: &[Channel],
    max_lag: usize,
    dt_lag: f64,
) -> (Vec<f64>, Vec<Vec<f64>>) {
    let term = |m: usize, w: f64, s: f64, g: f64, t: f64| {
        2.0 * ms.multiplicity(m) as f64 / ms.area * w * s * -(-g * t).exp_m1()
    };
    let lags: Vec<f64> = (0..=max_lag).map(|l| l as f64 * dt_lag).collect();
    let msd: Vec<f64> = lags
        .iter()
        .map(|&t| {
            channels
                .iter()
                .map(|ch| {
                    (0..ms.len())
                        .map(|m| term(m, ch.weight, ch.s[m], ch.gamma[m], t))
                        .sum::<f64>()
                })
                .sum()
        })
        .collect();
    let mut perturbed = Vec::new();
    for ch in channels {
        let nb = ch.s_err_bin.len();
        let mut members = vec![Vec::new(); nb];
        for m in 0..ms.len() {
            if ms.q[m] > 0.0 {
                members[ch.bin_of[m] as usize].push(m);
            }
        }
        for (b, mem) in members.iter().enumerate() {
            let e = ch.s_err_bin[b];
            if mem.is_empty() || e <= 0.0 {
                continue;
            }
            let v: Vec<f64> = lags
                .iter()
                .zip(&msd)
                .map(|(&t, &d)| {
                    d + mem
                        .iter()
                        .map(|&m| {
                            let s1 = ch.s[m] + e;
                            term(m, ch.weight, s1, ch.lkt[m] / s1, t)
                                - term(m, ch.weight, ch.s[m], ch.gamma[m], t)
                        })
                        .sum::<f64>()
                })
                .collect();
            perturbed.push(v);
        }
    }
    (msd, perturbed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinetics::{Direction, Kinetics};

    /// With the harmonic spectrum S = kT/E the prediction is the exact harmonic
    /// finite-box MSD (a single mode's OU correlation is S e^{-Lambda E t}).
    #[test]
    fn harmonic_spectrum_gives_the_harmonic_msd() {
        let ms = ModeSet::new(16, 16.0);
        let kin = Kinetics::Zimm { viscosity: 1.0 };
        let (kt, kappa) = (0.5, 2.0);
        let bins = Binning::new(&ms, Bins::Distinct);
        let s: Vec<f64> = bins
            .q
            .iter()
            .map(|&q| {
                if q > 0.0 {
                    kt / (kappa * q.powi(4))
                } else {
                    0.0
                }
            })
            .collect();
        let err = vec![0.0; s.len()];
        let spectra = StaticSpectra {
            file: String::new(),
            origin: String::new(),
            bin_of: bins.bin_of.clone(),
            q: bins.q.clone(),
            s: [s.clone(), s.clone(), s],
            err: [err.clone(), err.clone(), err],
            anomalous: None,
        };
        let ch = spectra.channel(0, 1.0, &ms, &|q| kin.mobility(Direction::Normal, q), kt);
        let (msd, pert) = msd_and_perturbations(&ms, &[ch], 20, 0.3);
        assert!(pert.is_empty());
        let corr = |m: usize, t: f64| {
            let q = ms.q[m];
            if q == 0.0 {
                return 0.0;
            }
            let e = kappa * q.powi(4);
            kt / e * (-kin.mobility(Direction::Normal, q) * e * t).exp()
        };
        let want = super::super::msd::finite_box_msd(&ms, &corr, 20, 0.3);
        for (a, b) in msd.iter().zip(&want) {
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1e-300), "{a} vs {b}");
        }
    }

    /// An exact power law with 1 % errors: the fitted slope is the exponent,
    /// chi^2 = 0, and the error is the weighted fit's.
    #[test]
    fn power_law_recovers_the_exponent_of_an_exact_spectrum() {
        let ms = ModeSet::new(16, 16.0);
        let bins = Binning::new(&ms, Bins::Distinct);
        let law = |p: f64| -> Vec<f64> {
            bins.q
                .iter()
                .map(|&q| if q > 0.0 { q.powf(p) } else { 0.0 })
                .collect()
        };
        let (h, u) = (law(-4.0), law(-2.36));
        let err = |v: &[f64]| -> Vec<f64> { v.iter().map(|x| 0.01 * x).collect() };
        let spectra = StaticSpectra {
            file: String::new(),
            origin: String::new(),
            bin_of: bins.bin_of.clone(),
            q: bins.q.clone(),
            err: [err(&h), err(&u), err(&u)],
            s: [h, u.clone(), u],
            anomalous: None,
        };
        let fit = spectra.power_law(1, (0.3, 1.0)).unwrap();
        assert!((fit.slope + 2.36).abs() < 1e-10, "{fit:?}");
        assert!(fit.chi2 < 1e-12 && fit.bins >= 3 && fit.err > 0.0 && fit.err < 0.1);
        let h = spectra.power_law(0, (0.3, 1.0)).unwrap();
        assert!((h.slope + 4.0).abs() < 1e-10);
        // Fewer than 3 bins: no fit.
        assert!(spectra.power_law(0, (0.3, 0.4)).is_none());
    }
}
