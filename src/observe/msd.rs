//! Height mean-square displacement of a membrane point, <dh^2(t)> =
//! <(h(x,t) - h(x,0))^2> averaged over grid points, time origins and replicas.
//! By Parseval the grid average is exact in mode space: (1/A^2) sum_q |h_q(t) - h_q(0)|^2
//! over the full plane, so no FFT is needed.

use super::{
    Accumulator, BLOCK_BUDGET, Data, ObserverSpec, Section, SeriesSet, SeriesShape, block_len_for,
    rows_to_show,
};
use crate::checkpoint::codec::{Dec, Enc};
use crate::error::Result;
use crate::grid::ModeSet;
use crate::integrate::Fields;
use num_complex::Complex64;

/// Per packed mode, multiplicity / A^2: the grid average of |dh(x)|^2 is
/// sum_m w_m |dh_m|^2 (Parseval over the full plane).
pub fn parseval_weights(ms: &ModeSet) -> Vec<f64> {
    (0..ms.len())
        .map(|m| ms.multiplicity(m) as f64 / (ms.area * ms.area))
        .collect()
}

/// The exact finite-box MSD per lag, (2/A) sum_q (C(q,0) - C(q,t)) over the full
/// plane, from the closed-form correlation `corr(m, t)` of each packed mode.
/// `corr` must depend on m through |q_m| only (every model's theory does): it
/// is called once per distinct |q| and lag, not once per mode and lag, which
/// at n = 1024 is ~5x fewer calls; the lags run in parallel.
pub fn finite_box_msd(
    ms: &ModeSet,
    corr: &(dyn Fn(usize, f64) -> f64 + Sync),
    max_lag: usize,
    dt_lag: f64,
) -> Vec<f64> {
    use rayon::prelude::*;
    let shells = crate::grid::Binning::new(ms, crate::scene::Bins::Distinct);
    // One representative mode per |q|, the shell's weight 2 sum_m mult(m) / A,
    // and its C(q, 0).
    let reps: Vec<(usize, f64, f64)> = shells
        .members
        .iter()
        .zip(&shells.modes)
        .map(|(mm, &modes)| {
            let m = mm[0] as usize;
            (m, 2.0 * modes as f64 / ms.area, corr(m, 0.0))
        })
        .collect();
    (0..=max_lag)
        .into_par_iter()
        .map(|l| {
            let t = l as f64 * dt_lag;
            reps.iter().map(|&(m, w, c0)| w * (c0 - corr(m, t))).sum()
        })
        .collect()
}

/// Grid average of (h(x,t) - h(x,0))^2 from the packed modes now and at the origin.
pub fn displacement(now: &[Complex64], origin: &[Complex64], weights: &[f64]) -> f64 {
    now.iter()
        .zip(origin)
        .zip(weights)
        .map(|((a, b), w)| w * (a - b).norm_sqr())
        .sum()
}

/// Consecutive windows of max_lag+1 observations: the lag the next observation
/// fills, or None when it opens a new window at its own time origin.
#[derive(Clone, Copy, Debug, Default)]
pub struct Window {
    pos: Option<usize>,
}

impl Window {
    /// The lag of this observation (0 opens a window).
    pub fn lag(&self) -> usize {
        self.pos.unwrap_or(0)
    }
    pub fn save(&self, w: &mut Enc) {
        w.opt_usize(self.pos);
    }
    pub fn load(&mut self, r: &mut Dec) -> Result<()> {
        self.pos = r.opt_usize()?;
        Ok(())
    }
    /// Move on after an observation; true when it completed the window.
    pub fn advance(&mut self, max_lag: usize) -> bool {
        let l = self.lag();
        if l == max_lag {
            self.pos = None;
            true
        } else {
            self.pos = Some(l + 1);
            false
        }
    }
}

pub struct MsdSpec {
    pub component: usize,
    pub component_name: String,
    pub every: u64,
    pub max_lag: usize,
    pub dt_lag: f64,
    /// Per packed mode: multiplicity / A^2.
    weights: Vec<f64>,
    /// Exact finite-box mode sum (2/A) sum_q (C(q,0) - C(q,t)) per lag.
    pub theory: Vec<f64>,
    /// Asymptotic power law (prefactor, exponent), if the model knows one.
    pub asymptote: Option<(f64, f64)>,
    pub block_len: u64,
}

impl MsdSpec {
    /// `corr(m, t)` is the closed-form C of packed mode m at time t; `factor` the
    /// slowest per-observation amplitude factor over all modes.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        component: usize,
        component_name: &str,
        every: u64,
        max_lag: usize,
        dt: f64,
        ms: &ModeSet,
        corr: impl Fn(usize, f64) -> f64 + Sync,
        asymptote: Option<(f64, f64)>,
        factor: f64,
        n_obs: u64,
        fits: &dyn Fn(&SeriesShape) -> Result<()>,
    ) -> Result<Self> {
        let dt_lag = every as f64 * dt;
        // One sample per window of max_lag+1 observations.
        let nl = max_lag as u64 + 1;
        let per_window = factor.powf(nl as f64);
        let block_len = block_len_for(per_window * per_window, n_obs / nl, 256);
        fits(&Self::shape(max_lag, block_len))?;
        let weights = parseval_weights(ms);
        let theory = finite_box_msd(ms, &corr, max_lag, dt_lag);
        Ok(MsdSpec {
            component,
            component_name: component_name.into(),
            every,
            max_lag,
            dt_lag,
            weights,
            theory,
            asymptote,
            block_len,
        })
    }

    fn lags(&self) -> usize {
        self.max_lag + 1
    }

    /// One dimension per lag, one sample per window, blocks of `block_len` windows.
    fn shape(max_lag: usize, block_len: u64) -> SeriesShape {
        SeriesShape::new(max_lag + 1, &[block_len], BLOCK_BUDGET).one_per(max_lag as u64 + 1)
    }
}

struct MsdAcc<'a> {
    spec: &'a MsdSpec,
    series: SeriesSet,
    /// The current window's time origin.
    origin: Vec<Complex64>,
    window: Window,
    buf: Vec<f64>,
}

impl Accumulator for MsdAcc<'_> {
    /// Windows of max_lag+1 observations, one after another, each from its own time
    /// origin: O(modes) work per observation whatever max_lag.
    fn observe(&mut self, x: &Fields) {
        let spec = self.spec;
        let field = &x.c[spec.component];
        let l = self.window.lag();
        if l == 0 {
            self.origin.copy_from_slice(field);
        }
        self.buf[l] = displacement(field, &self.origin, &spec.weights);
        if self.window.advance(spec.max_lag) {
            self.series.parts[0].push(&self.buf);
        }
    }
    fn finish(self: Box<Self>) -> SeriesSet {
        let mut s = self.series;
        s.finish();
        s
    }
    fn save(&self, w: &mut Enc) {
        self.series.save(w);
        self.window.save(w);
        w.c64s(&self.origin);
        w.f64s(&self.buf);
    }
    fn load(&mut self, r: &mut Dec) -> Result<()> {
        self.series.load(r)?;
        self.window.load(r)?;
        r.c64s_into(&mut self.origin, "MSD time origin")?;
        r.f64s_into(&mut self.buf, "MSD window")
    }
}

impl ObserverSpec for MsdSpec {
    fn name(&self) -> &'static str {
        "msd"
    }
    fn every(&self) -> u64 {
        self.every
    }
    fn needs_dynamics(&self) -> bool {
        true
    }
    fn start(&self) -> Box<dyn Accumulator + '_> {
        Box::new(MsdAcc {
            spec: self,
            series: self.empty(),
            origin: vec![Complex64::new(0.0, 0.0); self.weights.len()],
            window: Window::default(),
            buf: vec![0.0; self.lags()],
        })
    }
    fn shapes(&self) -> Vec<SeriesShape> {
        vec![Self::shape(self.max_lag, self.block_len)]
    }
    fn reduce(&self, series: &SeriesSet) -> Section {
        let (dh2, err) = series.parts[0].mean_err();
        let z: Vec<f64> = dh2
            .iter()
            .zip(&err)
            .zip(&self.theory)
            .map(|((m, e), t)| (m - t) / e)
            .collect();
        let mut sec = self.theory();
        sec.datasets.push(("dh2".into(), Data::F64(dh2.clone())));
        sec.datasets
            .push(("dh2_err".into(), Data::F64(err.clone())));
        sec.datasets.push(("z".into(), Data::F64(z.clone())));
        sec.attrs
            .push(("blocks".into(), series.parts[0].n_blocks() as f64));
        sec.attrs.push(("block_len".into(), self.block_len as f64));
        let zmax = z.iter().skip(1).fold(0.0f64, |a, b| a.max(b.abs()));
        let t = |l: usize| l as f64 * self.dt_lag;
        let mut r = format!(
            "Height mean-square displacement <dh^2(t)> of a point ({} windows, one time origin each, in {} blocks)\n",
            series.n_samples(),
            series.parts[0].n_blocks()
        );
        r += &format!(
            "{:>12} {:>12} {:>11} {:>12} {:>7} {:>12}\n",
            "t", "dh2", "dh2_err", "dh2_theory", "z", "asymptotic"
        );
        for l in rows_to_show(self.lags(), 12) {
            let asym = self
                .asymptote
                .map(|(p, a)| p * t(l).powf(a))
                .unwrap_or(f64::NAN);
            r += &format!(
                "{:>12.5e} {:>12.5e} {:>11.3e} {:>12.5e} {:>7.2} {:>12.5e}\n",
                t(l),
                dh2[l],
                err[l],
                self.theory[l],
                z[l],
                asym
            );
        }
        r += &format!(
            "  largest |z| over lags 1..{}: {zmax:.2} (lags are correlated; theory is the exact finite-box mode sum)\n",
            self.max_lag
        );
        if let Some((p, a)) = self.asymptote {
            r += &format!("  infinite-sheet asymptote: {p:.4e} t^{a:.4}\n");
        }
        if series.parts[0].n_blocks() < 30 {
            r += &format!(
                "  warning: error bars rest on only {} blocks (a block spans 20 correlation times of the slowest mode); add replicas or run longer\n",
                series.parts[0].n_blocks()
            );
        }
        sec.report = r;
        sec.z.push(("dh2".into(), z));
        sec
    }
    fn theory(&self) -> Section {
        let mut sec = Section::new("msd");
        let t: Vec<f64> = (0..self.lags()).map(|l| l as f64 * self.dt_lag).collect();
        if let Some((p, a)) = self.asymptote {
            sec.datasets.push((
                "dh2_asymptotic".into(),
                Data::F64(t.iter().map(|t| p * t.powf(a)).collect()),
            ));
            sec.attrs.push(("asymptote_prefactor".into(), p));
            sec.attrs.push(("asymptote_exponent".into(), a));
        }
        sec.datasets.push(("t".into(), Data::F64(t)));
        sec.datasets
            .push(("dh2_theory".into(), Data::F64(self.theory.clone())));
        sec.string_attrs
            .push(("component".into(), self.component_name.clone()));
        sec
    }
    fn memory_bytes(&self) -> usize {
        self.weights.len() * 24
    }
    fn describe(&self) -> String {
        format!(
            "msd of {}: every {} steps, windows of lags 0..{} ({:.4e} apart) one after another, block length {} windows",
            self.component_name, self.every, self.max_lag, self.dt_lag, self.block_len
        )
    }
}
