//! Intermediate scattering function for momentum transfer k along the normal,
//! S(k,t) = <exp(i k (h(x,t) - h(x,0)))>, averaged over grid points (from the
//! real-space field), time origins and replicas; next to it the Gaussian
//! prediction exp(-k^2 <dh^2(t)>/2) from the MSD measured in the same samples and
//! from theory, and a stretched-exponential fit exp(-(Gamma t)^alpha).
//!
//! For the tethered sheet also k in the plane (`/scattering_inplane`):
//! S(k,t) = <exp(i k.(u(x,t) - u(x,0)))> from the phonons u in real space, k along
//! x and along y averaged (the sheet is isotropic), with a power-law fit t^-p
//! beside the stretched exponential (the harmonic in-plane decay is algebraic).

use super::msd::{Window, displacement};
use super::{
    Accumulator, BLOCK_BUDGET, Data, ObserverSpec, Section, SeriesSet, SeriesShape, block_len_for,
    rows_to_show,
};
use crate::checkpoint::codec::{Dec, Enc};
use crate::error::Result;
use crate::grid::ModeSet;
use crate::integrate::Fields;
use crate::realspace::{Plans, ToReal};
use num_complex::Complex64;

/// Which displacement the momentum transfer probes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Projection {
    /// Along the normal: the height, this component.
    Normal(usize),
    /// In the plane (x and y, averaged): the phonon components (u_L, u_T).
    InPlane(usize, usize),
}

/// Frey–Nelson's stretching exponent next to the fit (model/frey_nelson.rs).
#[derive(Clone, Debug)]
pub struct FreyNelson {
    /// Harmonic sheet (zeta = 1, w = 0).
    pub harmonic: f64,
    /// Anomalous regime at `eta_b`.
    pub anomalous: f64,
    pub eta_b: f64,
    /// In-plane only: the harmonic algebraic exponent p per k (S ~ t^-p).
    pub power: Option<Vec<f64>>,
}

pub struct ScatteringSpec {
    pub projection: Projection,
    pub frey_nelson: Option<FreyNelson>,
    pub k: Vec<f64>,
    pub every: u64,
    pub max_lag: usize,
    pub dt_lag: f64,
    ms: ModeSet,
    plans: Plans,
    /// Per packed mode: multiplicity / A^2 (the grid average of |dh|^2 by Parseval).
    weights: Vec<f64>,
    /// Exact finite-box MSD per lag.
    pub msd_theory: Vec<f64>,
    /// Infinite-sheet MSD power law (prefactor, exponent), if known.
    pub asymptote: Option<(f64, f64)>,
    /// Fit window in time and the lags inside it.
    pub fit_t: (f64, f64),
    pub block_len: u64,
    /// How the window was chosen, for the summary.
    pub window_doc: String,
    /// First-cumulant prediction from an independent statics run, if the scene names one.
    pub prediction: Option<Prediction>,
}

/// The first-cumulant Gaussian S(k,t) (observe/first_cumulant.rs): its MSD per lag,
/// the fits over the window, and their errors propagated from the statics file's
/// bin errors (linear, bins independent).
pub struct Prediction {
    pub source: String,
    pub msd: Vec<f64>,
    pub s_err: Vec<f64>,
    pub alpha: Vec<f64>,
    pub alpha_err: Vec<f64>,
    pub gamma: Vec<f64>,
    pub gamma_err: Vec<f64>,
    pub power: Vec<f64>,
    pub power_err: Vec<f64>,
}

impl ScatteringSpec {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        projection: Projection,
        k: Vec<f64>,
        every: u64,
        max_lag: usize,
        dt: f64,
        ms: &ModeSet,
        corr: impl Fn(usize, f64) -> f64 + Sync,
        asymptote: Option<(f64, f64)>,
        rates: (f64, f64),
        window: (Option<f64>, Option<f64>),
        factor: f64,
        n_obs: u64,
        fits: &dyn Fn(&SeriesShape) -> Result<()>,
    ) -> Result<Self> {
        let dt_lag = every as f64 * dt;
        // One sample per window of max_lag+1 observations (windows one after
        // another, so blocks need not span lag windows as overlapping origins do).
        let nl = max_lag as u64 + 1;
        let per_window = factor.powf(nl as f64);
        let block_len = block_len_for(per_window * per_window, n_obs / nl, 256);
        fits(&Self::shape(k.len(), max_lag, block_len))?;
        let weights = super::msd::parseval_weights(ms);
        let msd_theory = super::msd::finite_box_msd(ms, &corr, max_lag, dt_lag);
        // Default window: well inside 1/Gamma(q_max) .. 1/Gamma(q_min), clipped to the lags.
        let (slow, fast) = rates;
        // A default end that would invert a window the scene bounds on one side
        // falls back to the lags' end.
        let last = max_lag as f64 * dt_lag;
        let auto = (3.0 / fast, 1.0 / (3.0 * slow));
        let auto = (
            if window.1.is_some_and(|b| b <= auto.0) {
                dt_lag
            } else {
                auto.0
            },
            if window.0.is_some_and(|a| a >= auto.1) {
                last
            } else {
                auto.1
            },
        );
        let fit_t = (
            window.0.unwrap_or(auto.0).max(dt_lag),
            window.1.unwrap_or(auto.1).min(last),
        );
        let window_doc = format!(
            "{} .. {} ({}; 1/Gamma(q_max) = {:.3e}, 1/Gamma(q_min) = {:.3e})",
            fmt(fit_t.0),
            fmt(fit_t.1),
            if window.0.is_some() || window.1.is_some() {
                "from the scene"
            } else {
                "3/Gamma(q_max) .. 1/(3 Gamma(q_min)), clipped to the lags"
            },
            1.0 / fast,
            1.0 / slow
        );
        Ok(ScatteringSpec {
            projection,
            frey_nelson: None,
            k,
            every,
            max_lag,
            dt_lag,
            ms: ms.clone(),
            plans: Plans::new(ms.n),
            weights,
            msd_theory,
            asymptote,
            fit_t,
            block_len,
            window_doc,
            prediction: None,
        })
    }

    /// S(k,t) for every k and the MSD, one dimension per (k or MSD, lag), one
    /// sample per window, blocks of `block_len` windows.
    fn shape(nk: usize, max_lag: usize, block_len: u64) -> SeriesShape {
        SeriesShape::new((nk + 1) * (max_lag + 1), &[block_len], BLOCK_BUDGET)
            .one_per(max_lag as u64 + 1)
    }

    /// Attach the first-cumulant prediction (MSD per lag and one perturbed copy
    /// per statics bin); from then on the data's fits use its curve to choose lags.
    pub fn set_prediction(&mut self, source: String, msd: Vec<f64>, perturbed: &[Vec<f64>]) {
        let nk = self.k.len();
        let curve = |d: &[f64], k: f64| -> Vec<f64> {
            d.iter().map(|d| (-0.5 * k * k * d).exp()).collect()
        };
        let base: Vec<Vec<f64>> = self.k.iter().map(|&k| curve(&msd, k)).collect();
        let fits = |c: &[Vec<f64>]| -> Vec<[f64; 3]> {
            (0..nk)
                .map(|ik| {
                    let (a, g) = self.fit(&c[ik], &base[ik]);
                    [a, g, self.fit_power(&c[ik], &base[ik])]
                })
                .collect()
        };
        let f0 = fits(&base);
        let mut var = vec![[0.0f64; 3]; nk];
        let mut s_var = vec![0.0f64; nk * msd.len()];
        for d in perturbed {
            let c: Vec<Vec<f64>> = self.k.iter().map(|&k| curve(d, k)).collect();
            for (ik, f) in fits(&c).iter().enumerate() {
                for j in 0..3 {
                    var[ik][j] += (f[j] - f0[ik][j]).powi(2);
                }
                for (l, v) in c[ik].iter().enumerate() {
                    s_var[ik * msd.len() + l] += (v - base[ik][l]).powi(2);
                }
            }
        }
        let col = |v: &[[f64; 3]], j: usize, sq: bool| -> Vec<f64> {
            v.iter()
                .map(|x| if sq { x[j].sqrt() } else { x[j] })
                .collect()
        };
        self.prediction = Some(Prediction {
            source,
            msd,
            s_err: s_var.iter().map(|v| v.sqrt()).collect(),
            alpha: col(&f0, 0, false),
            alpha_err: col(&var, 0, true),
            gamma: col(&f0, 1, false),
            gamma_err: col(&var, 1, true),
            power: col(&f0, 2, false),
            power_err: col(&var, 2, true),
        });
    }

    /// The curve that picks the fitted lags: the prediction if there is one, else
    /// the harmonic theory.
    fn s_ref(&self, ik: usize) -> Vec<f64> {
        match &self.prediction {
            Some(p) => {
                let k = self.k[ik];
                p.msd.iter().map(|d| (-0.5 * k * k * d).exp()).collect()
            }
            None => self.s_theory(ik),
        }
    }

    fn lags(&self) -> usize {
        self.max_lag + 1
    }

    /// Lags inside the fit window.
    fn fit_lags(&self) -> Vec<usize> {
        (1..self.lags())
            .filter(|&l| {
                let t = l as f64 * self.dt_lag;
                t >= self.fit_t.0 * (1.0 - 1e-12) && t <= self.fit_t.1 * (1.0 + 1e-12)
            })
            .collect()
    }

    /// Fit ln(-ln S) = alpha ln t + alpha ln Gamma over the window lags where
    /// 0.02 <= S_ref <= 0.98 (S_ref: the theory curve, so the lags do not depend
    /// on the data). Returns (alpha, Gamma).
    fn fit(&self, s: &[f64], s_ref: &[f64]) -> (f64, f64) {
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for l in self.fit_lags() {
            if FIT_S_REF.contains(&s_ref[l]) && s[l] > 0.0 && s[l] < 1.0 {
                xs.push((l as f64 * self.dt_lag).ln());
                ys.push((-s[l].ln()).ln());
            }
        }
        if xs.len() < 2 {
            return (f64::NAN, f64::NAN);
        }
        let n = xs.len() as f64;
        let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
        let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
        let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
        let alpha = sxy / sxx;
        let intercept = my - alpha * mx;
        (alpha, (intercept / alpha).exp())
    }

    /// Why k has no fit (NaN alpha): the window holds fewer than two lags where the
    /// theory S is within [0.02, 0.98]; what S does across the window, and what to change.
    fn unfitted_note(&self, ik: usize) -> String {
        let s_ref = self.s_theory(ik);
        let lags = self.fit_lags();
        let (Some(&a), Some(&b)) = (lags.first(), lags.last()) else {
            return format!(
                "  k = {:.4e}: no fit: no lag in the fit window\n",
                self.k[ik]
            );
        };
        let usable = lags
            .iter()
            .filter(|&&l| FIT_S_REF.contains(&s_ref[l]))
            .count();
        let hint = if s_ref[b] > *FIT_S_REF.end() {
            "it decays too little there: raise observe.scattering.fit_t_max (and max_lag) or k"
        } else {
            "it has decayed there: lower observe.scattering.fit_t_min or k"
        };
        format!(
            "  k = {:.4e}: no fit (NaN): {usable} lag(s) of the window where the theory S is within [0.02, 0.98] (S = {:.4} at t = {:.3e}, {:.4} at t = {:.3e}); {hint}\n",
            self.k[ik],
            s_ref[a],
            a as f64 * self.dt_lag,
            s_ref[b],
            b as f64 * self.dt_lag
        )
    }

    /// Fit ln S = -p ln t + c over the same lags as [`Self::fit`]: the exponent p
    /// of an algebraic decay S ~ t^-p.
    fn fit_power(&self, s: &[f64], s_ref: &[f64]) -> f64 {
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for l in self.fit_lags() {
            if FIT_S_REF.contains(&s_ref[l]) && s[l] > 0.0 {
                xs.push((l as f64 * self.dt_lag).ln());
                ys.push(s[l].ln());
            }
        }
        if xs.len() < 2 {
            return f64::NAN;
        }
        let n = xs.len() as f64;
        let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
        let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
        let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
        -sxy / sxx
    }

    fn inplane(&self) -> bool {
        matches!(self.projection, Projection::InPlane(..))
    }

    fn group(&self) -> &'static str {
        if self.inplane() {
            "scattering_inplane"
        } else {
            "scattering"
        }
    }

    /// Grid average of the squared displacement along k (in-plane: averaged over
    /// k along x and y, i.e. half of |du|^2 = |du_L|^2 + |du_T|^2 per mode).
    fn msd_now(&self, x: &Fields, origin: &[Complex64]) -> f64 {
        let n = self.ms.len();
        match self.projection {
            Projection::Normal(c) => displacement(&x.c[c], &origin[..n], &self.weights),
            Projection::InPlane(l, t) => {
                0.5 * (displacement(&x.c[l], &origin[..n], &self.weights)
                    + displacement(&x.c[t], &origin[n..], &self.weights))
            }
        }
    }

    fn s_theory(&self, ik: usize) -> Vec<f64> {
        let k = self.k[ik];
        self.msd_theory
            .iter()
            .map(|d| (-0.5 * k * k * d).exp())
            .collect()
    }
}

/// The theory S a lag must have to enter the fits: where ln(-ln S) is neither
/// dominated by noise near 1 nor by the tail near 0.
const FIT_S_REF: std::ops::RangeInclusive<f64> = 0.02..=0.98;

fn fmt(x: f64) -> String {
    format!("{x:.3e}")
}

struct ScatteringAcc<'a> {
    spec: &'a ScatteringSpec,
    series: SeriesSet,
    fft: ToReal,
    /// The displacement along k in real space (in-plane: u_x then u_y).
    h: Vec<f64>,
    /// In-plane: packed u_x, u_y from u_L, u_T.
    uxy: [Vec<Complex64>; 2],
    /// Phase fields e^{i k h(x)} now, and at the current window's time origin.
    now: Vec<Vec<Complex64>>,
    origin: Vec<Vec<Complex64>>,
    origin_modes: Vec<Complex64>,
    window: Window,
    buf: Vec<f64>,
}

impl Accumulator for ScatteringAcc<'_> {
    /// Windows of max_lag+1 observations, one after another, each opened at its own
    /// time origin: per observation one inverse FFT, n^2 sin/cos and one n^2
    /// product per k (not one per lag).
    fn observe(&mut self, x: &Fields) {
        let spec = self.spec;
        let nl = spec.lags();
        let nk = spec.k.len();
        let npts = spec.ms.n * spec.ms.n;
        match spec.projection {
            Projection::Normal(c) => {
                self.fft.transform(&spec.ms, &x.c[c], &mut self.h);
            }
            Projection::InPlane(lc, tc) => {
                // u_q = u_L qhat + u_T (zhat x qhat) (the q = 0 translation is pinned).
                let [ux, uy] = &mut self.uxy;
                for m in 0..spec.ms.len() {
                    let q = spec.ms.q[m];
                    let (cx, cy) = if q > 0.0 {
                        (spec.ms.qx[m] / q, spec.ms.qy[m] / q)
                    } else {
                        (0.0, 0.0)
                    };
                    let (ul, ut) = (x.c[lc][m], x.c[tc][m]);
                    ux[m] = ul * cx - ut * cy;
                    uy[m] = ul * cy + ut * cx;
                }
                let (hx, hy) = self.h.split_at_mut(npts);
                self.fft.transform(&spec.ms, &self.uxy[0], hx);
                self.fft.transform(&spec.ms, &self.uxy[1], hy);
            }
        }
        for (ik, &k) in spec.k.iter().enumerate() {
            super::phase::phases(k, &self.h, &mut self.now[ik]);
        }
        let l = self.window.lag();
        if l == 0 {
            std::mem::swap(&mut self.origin, &mut self.now);
            let n = spec.ms.len();
            match spec.projection {
                Projection::Normal(c) => self.origin_modes.copy_from_slice(&x.c[c]),
                Projection::InPlane(lc, tc) => {
                    self.origin_modes[..n].copy_from_slice(&x.c[lc]);
                    self.origin_modes[n..].copy_from_slice(&x.c[tc]);
                }
            }
            for ik in 0..nk {
                self.buf[ik * nl] = 1.0;
            }
            self.buf[nk * nl] = 0.0;
        } else {
            let npts = self.h.len() as f64;
            for ik in 0..nk {
                let s: f64 = self.now[ik]
                    .iter()
                    .zip(&self.origin[ik])
                    .map(|(a, b)| a.re * b.re + a.im * b.im)
                    .sum();
                self.buf[ik * nl + l] = s / npts;
            }
            self.buf[nk * nl + l] = spec.msd_now(x, &self.origin_modes);
        }
        if self.window.advance(spec.max_lag) {
            self.series.parts[0].push(&self.buf);
        }
    }
    fn finish(self: Box<Self>) -> SeriesSet {
        let mut s = self.series;
        s.finish();
        s
    }
    /// `now` and `h` are rewritten by every observation: not state.
    fn save(&self, w: &mut Enc) {
        self.series.save(w);
        self.window.save(w);
        self.origin.iter().for_each(|o| w.c64s(o));
        w.c64s(&self.origin_modes);
        w.f64s(&self.buf);
    }
    fn load(&mut self, r: &mut Dec) -> Result<()> {
        self.series.load(r)?;
        self.window.load(r)?;
        for o in self.origin.iter_mut() {
            r.c64s_into(o, "scattering time origin")?;
        }
        r.c64s_into(&mut self.origin_modes, "scattering time origin")?;
        r.f64s_into(&mut self.buf, "scattering window")
    }
}

impl ObserverSpec for ScatteringSpec {
    fn name(&self) -> &'static str {
        self.group()
    }
    fn every(&self) -> u64 {
        self.every
    }
    fn needs_dynamics(&self) -> bool {
        true
    }
    fn start(&self) -> Box<dyn Accumulator + '_> {
        let dirs = if self.inplane() { 2 } else { 1 };
        let npts = dirs * self.ms.n * self.ms.n;
        let nl = self.lags();
        let nk = self.k.len();
        let z = Complex64::new(0.0, 0.0);
        let packed = if self.inplane() { self.ms.len() } else { 0 };
        Box::new(ScatteringAcc {
            spec: self,
            series: self.empty(),
            fft: ToReal::new(&self.plans),
            h: vec![0.0; npts],
            uxy: [vec![z; packed], vec![z; packed]],
            now: vec![vec![z; npts]; nk],
            origin: vec![vec![z; npts]; nk],
            origin_modes: vec![z; dirs * self.ms.len()],
            window: Window::default(),
            buf: vec![0.0; (nk + 1) * nl],
        })
    }
    fn shapes(&self) -> Vec<SeriesShape> {
        vec![Self::shape(self.k.len(), self.max_lag, self.block_len)]
    }
    fn reduce(&self, series: &SeriesSet) -> Section {
        let nl = self.lags();
        let nk = self.k.len();
        let part = &series.parts[0];
        let (mean, err) = part.mean_err();
        let s = mean[..nk * nl].to_vec();
        let s_err = err[..nk * nl].to_vec();
        let gauss = |m: &[f64]| -> Vec<f64> {
            let msd = &m[nk * nl..];
            self.k
                .iter()
                .flat_map(|k| msd.iter().map(move |d| (-0.5 * k * k * d).exp()))
                .collect()
        };
        let (s_gauss, s_gauss_err) = part.jackknife(gauss);
        let theory: Vec<Vec<f64>> = (0..nk).map(|ik| self.s_theory(ik)).collect();
        let s_ref: Vec<Vec<f64>> = (0..nk).map(|ik| self.s_ref(ik)).collect();
        let fit_all = |m: &[f64]| -> Vec<f64> {
            (0..nk)
                .flat_map(|ik| {
                    let (a, g) = self.fit(&m[ik * nl..(ik + 1) * nl], &s_ref[ik]);
                    [a, g]
                })
                .collect()
        };
        let (fit, fit_err) = part.jackknife(fit_all);
        let (alpha, gamma): (Vec<f64>, Vec<f64>) =
            (0..nk).map(|ik| (fit[2 * ik], fit[2 * ik + 1])).unzip();
        let (alpha_err, gamma_err): (Vec<f64>, Vec<f64>) = (0..nk)
            .map(|ik| (fit_err[2 * ik], fit_err[2 * ik + 1]))
            .unzip();
        let power = self.inplane().then(|| {
            part.jackknife(|m: &[f64]| -> Vec<f64> {
                (0..nk)
                    .map(|ik| self.fit_power(&m[ik * nl..(ik + 1) * nl], &s_ref[ik]))
                    .collect()
            })
        });
        let mut sec = self.theory();
        if let Some((p, pe)) = &power {
            sec.datasets
                .push(("fit_power".into(), Data::F64(p.clone())));
            sec.datasets
                .push(("fit_power_err".into(), Data::F64(pe.clone())));
        }
        sec.datasets
            .push(("S".into(), Data::F64x2(s.clone(), nk, nl)));
        sec.datasets
            .push(("S_err".into(), Data::F64x2(s_err.clone(), nk, nl)));
        sec.datasets
            .push(("S_gauss".into(), Data::F64x2(s_gauss.clone(), nk, nl)));
        sec.datasets
            .push(("S_gauss_err".into(), Data::F64x2(s_gauss_err, nk, nl)));
        sec.datasets
            .push(("fit_alpha".into(), Data::F64(alpha.clone())));
        sec.datasets
            .push(("fit_alpha_err".into(), Data::F64(alpha_err.clone())));
        sec.datasets
            .push(("fit_gamma".into(), Data::F64(gamma.clone())));
        sec.datasets
            .push(("fit_gamma_err".into(), Data::F64(gamma_err.clone())));
        sec.attrs.push(("blocks".into(), part.n_blocks() as f64));
        let th = self.theory_fits();

        let mut r = format!(
            "Intermediate scattering S(k,t) = {} ({} windows of {} lags, one time origin each, in {} blocks)\n  fit window t = {}\n",
            if self.inplane() {
                "<exp(i k.(u(x,t) - u(x,0)))>, k in the plane (along x and y, averaged)"
            } else {
                "<exp(i k (h(x,t) - h(x,0)))>"
            },
            part.n_samples(),
            self.max_lag,
            part.n_blocks(),
            self.window_doc
        );
        r += &format!(
            "{:>10} {:>9} {:>9} {:>13} {:>12} {:>11} {:>11} {:>12}\n",
            "k", "alpha", "err", "alpha_theory", "Gamma", "err", "Gamma_fit_th", "Gamma_asym"
        );
        for ik in 0..nk {
            r += &format!(
                "{:>10.4e} {:>9.4} {:>9.4} {:>13.4} {:>12.5e} {:>11.3e} {:>11.5e} {:>12.5e}\n",
                self.k[ik],
                alpha[ik],
                alpha_err[ik],
                th.0[ik],
                gamma[ik],
                gamma_err[ik],
                th.1[ik],
                th.2[ik]
            );
        }
        for ik in (0..nk).filter(|&ik| alpha[ik].is_nan()) {
            r += &self.unfitted_note(ik);
        }
        if let Some((_, a)) = self.asymptote {
            r += &format!(
                "  asymptotic alpha = {a:.4} (infinite tensionless sheet); alpha_theory is the finite-box slope over the same window\n"
            );
        }
        if let Some(fnl) = &self.frey_nelson {
            let name = if self.inplane() { "beta" } else { "alpha" };
            r += &format!(
                "  Frey–Nelson {name} (seed 002 eq. 1.11): harmonic {:.4}, anomalous (eta_b = {}) {:.4}; alpha_theory above is the harmonic finite-box fit\n",
                fnl.harmonic, fnl.eta_b, fnl.anomalous
            );
        }
        if let Some(pr) = &self.prediction {
            r += &format!(
                "  first-cumulant prediction (Gaussian, one exponential per mode at the exact initial rate Lambda(q) kT/S(q)) from the static spectra of {}; its error from the statics' bin errors:\n",
                pr.source
            );
            for ik in 0..nk {
                let z = (alpha[ik] - pr.alpha[ik]) / alpha_err[ik].hypot(pr.alpha_err[ik]);
                r += &format!(
                    "  k = {:.4e}: alpha = {:.4} +- {:.4}, predicted {:.4} +- {:.4} (z = {z:.2}); Gamma = {:.4e}, predicted {:.4e} +- {:.2e}\n",
                    self.k[ik],
                    alpha[ik],
                    alpha_err[ik],
                    pr.alpha[ik],
                    pr.alpha_err[ik],
                    gamma[ik],
                    pr.gamma[ik],
                    pr.gamma_err[ik]
                );
                if let Some((p, pe)) = &power {
                    r += &format!(
                        "  k = {:.4e}: p = {:.5} +- {:.5}, predicted {:.5} +- {:.5}\n",
                        self.k[ik], p[ik], pe[ik], pr.power[ik], pr.power_err[ik]
                    );
                }
            }
        }
        if let (Some((p, pe)), Some(th)) = (
            &power,
            self.frey_nelson.as_ref().and_then(|f| f.power.as_ref()),
        ) {
            let pth = self.power_fits();
            r += "  algebraic fit S ~ t^-p (the harmonic in-plane decay):\n";
            for ik in 0..nk {
                r += &format!(
                    "  k = {:.4e}: p = {:.5} +- {:.5}, finite-box theory {:.5}, infinite sheet {:.5}\n",
                    self.k[ik], p[ik], pe[ik], pth[ik], th[ik]
                );
            }
        }
        // S and its Gaussian prediction come from the same samples: judge their
        // difference by its own (jackknife) error.
        let (diff, diff_err) = part.jackknife(|m| {
            m[..nk * nl]
                .iter()
                .zip(gauss(m))
                .map(|(a, b)| a - b)
                .collect()
        });
        let z_gauss: Vec<f64> = diff.iter().zip(&diff_err).map(|(d, e)| d / e).collect();
        let zmax = z_gauss
            .iter()
            .enumerate()
            .filter(|(i, _)| i % nl != 0)
            .map(|(_, z)| z.abs())
            .filter(|z| z.is_finite())
            .fold(0.0, f64::max);
        r += &format!(
            "  largest |S - S_gauss| over k and lags, in units of the error of the difference: {zmax:.2}\n"
        );
        if part.n_blocks() < 30 {
            r += &format!(
                "  warning: error bars rest on only {} blocks; add replicas or run longer\n",
                part.n_blocks()
            );
        }
        for ik in 0..nk {
            for l in rows_to_show(nl, 6).into_iter().skip(1) {
                let i = ik * nl + l;
                r += &format!(
                    "  k = {:.3e}, t = {:.3e}: S = {:.5} +- {:.1e}, Gaussian (measured MSD) {:.5}, theory {:.5}{}\n",
                    self.k[ik],
                    l as f64 * self.dt_lag,
                    s[i],
                    s_err[i],
                    s_gauss[i],
                    theory[ik][l],
                    if self.prediction.is_some() {
                        format!(", prediction {:.5}", s_ref[ik][l])
                    } else {
                        String::new()
                    }
                );
            }
        }
        let zg_holder = z_gauss;
        sec.datasets
            .push(("S_gauss_z".into(), Data::F64x2(zg_holder.clone(), nk, nl)));
        sec.z.push(("S_gauss".into(), zg_holder));
        sec.report = r;
        sec
    }
    fn theory(&self) -> Section {
        let nl = self.lags();
        let nk = self.k.len();
        let mut sec = Section::new(self.group());
        sec.datasets.push((
            "t".into(),
            Data::F64((0..nl).map(|l| l as f64 * self.dt_lag).collect()),
        ));
        sec.datasets.push(("k".into(), Data::F64(self.k.clone())));
        let th: Vec<f64> = (0..nk).flat_map(|ik| self.s_theory(ik)).collect();
        sec.datasets
            .push(("S_theory".into(), Data::F64x2(th, nk, nl)));
        let (alpha_th, gamma_th, gamma_asym) = self.theory_fits();
        sec.datasets
            .push(("alpha_theory".into(), Data::F64(alpha_th)));
        sec.datasets
            .push(("gamma_theory".into(), Data::F64(gamma_th)));
        sec.datasets
            .push(("gamma_asymptotic".into(), Data::F64(gamma_asym)));
        sec.datasets
            .push(("fit_t_min".into(), Data::F64(vec![self.fit_t.0])));
        sec.datasets
            .push(("fit_t_max".into(), Data::F64(vec![self.fit_t.1])));
        if let Some((_, a)) = self.asymptote {
            sec.attrs.push(("alpha_asymptotic".into(), a));
        }
        if let Some(fnl) = &self.frey_nelson {
            sec.datasets.push((
                "alpha_frey_nelson".into(),
                Data::F64(vec![fnl.harmonic, fnl.anomalous]),
            ));
            sec.attrs.push(("eta_b_frey_nelson".into(), fnl.eta_b));
            if let Some(p) = &fnl.power {
                sec.datasets
                    .push(("power_theory".into(), Data::F64(self.power_fits())));
                sec.datasets
                    .push(("power_asymptotic".into(), Data::F64(p.clone())));
            }
        }
        sec.string_attrs
            .push(("fit_window".into(), self.window_doc.clone()));
        if let Some(pr) = &self.prediction {
            let sp: Vec<f64> = (0..nk).flat_map(|ik| self.s_ref(ik)).collect();
            sec.datasets
                .push(("S_prediction".into(), Data::F64x2(sp, nk, nl)));
            sec.datasets.push((
                "S_prediction_err".into(),
                Data::F64x2(pr.s_err.clone(), nk, nl),
            ));
            for (name, v) in [
                ("alpha_prediction", &pr.alpha),
                ("alpha_prediction_err", &pr.alpha_err),
                ("gamma_prediction", &pr.gamma),
                ("gamma_prediction_err", &pr.gamma_err),
            ] {
                sec.datasets.push((name.into(), Data::F64(v.clone())));
            }
            if self.inplane() {
                sec.datasets
                    .push(("power_prediction".into(), Data::F64(pr.power.clone())));
                sec.datasets.push((
                    "power_prediction_err".into(),
                    Data::F64(pr.power_err.clone()),
                ));
            }
            sec.string_attrs
                .push(("prediction_source".into(), pr.source.clone()));
        }
        sec
    }
    fn memory_bytes(&self) -> usize {
        let dirs = if self.inplane() { 2 } else { 1 };
        dirs * (2 * self.k.len() * self.ms.n * self.ms.n + self.ms.len()) * 16
    }
    fn describe(&self) -> String {
        format!(
            "scattering S(k,t) for k = {:?} {}: every {} steps, windows of lags 0..{} ({:.4e} apart) one after another, block length {} windows, {} per observation, fit window {}",
            self.k,
            if self.inplane() {
                "in the plane (along x and y, from the phonons u in real space)"
            } else {
                "along the normal"
            },
            self.every,
            self.max_lag,
            self.dt_lag,
            self.block_len,
            if self.inplane() {
                "two inverse real FFTs (u_x, u_y) and 2 n^2 products per k"
            } else {
                "one inverse real FFT and one n^2 product per k"
            },
            self.window_doc
        )
    }
}

impl ScatteringSpec {
    /// Per k: the algebraic fit of the theory curve over the window.
    fn power_fits(&self) -> Vec<f64> {
        (0..self.k.len())
            .map(|ik| {
                let th = self.s_theory(ik);
                self.fit_power(&th, &th)
            })
            .collect()
    }

    /// Per k: the fit of the theory curve over the window (alpha, Gamma), and the
    /// infinite-sheet rate (k^2 P / 2)^{1/a} from the MSD asymptote P t^a
    /// (the Zilman–Granek rate for Zimm).
    fn theory_fits(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut a = Vec::new();
        let mut g = Vec::new();
        let mut ga = Vec::new();
        for ik in 0..self.k.len() {
            let th = self.s_theory(ik);
            let (al, gm) = self.fit(&th, &th);
            a.push(al);
            g.push(gm);
            let k = self.k[ik];
            ga.push(
                self.asymptote
                    .map(|(p, e)| (0.5 * k * k * p).powf(1.0 / e))
                    .unwrap_or(f64::NAN),
            );
        }
        (a, g, ga)
    }
}
