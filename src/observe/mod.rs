//! Observers: what a run measures. Each observer has a plan-level spec (bins,
//! theory, cadence, block length) that starts one accumulator per replica; the
//! accumulators' [`BlockedSeries`] are merged in replica order and reduced to a
//! [`Section`]: datasets for HDF5 plus the summary table.

pub mod anomalous;
pub mod blocks;
pub mod correlation;
pub mod first_cumulant;
pub mod flicker;
pub mod modes;
pub mod msd;
pub mod phase;
pub mod response;
pub mod sampler;
pub mod scattering;
pub mod spectrum;

use crate::checkpoint::codec::{Dec, Enc};
use crate::error::Result;
use crate::integrate::Fields;
pub use blocks::{BlockedSeries, Pool, PoolItem, SeriesSet, SeriesShape};

/// A dataset's values.
#[derive(Clone, Debug, PartialEq)]
pub enum Data {
    F64(Vec<f64>),
    /// Row-major [rows, cols].
    F64x2(Vec<f64>, usize, usize),
    U64(Vec<u64>),
    /// Row-major, any rank: the values and the shape.
    F64xN(Vec<f64>, Vec<usize>),
    /// Variable-length UTF-8 strings (1-D).
    Strings(Vec<String>),
}

/// One observer's results: an HDF5 group, its attributes, and the summary text.
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    pub group: String,
    pub datasets: Vec<(String, Data)>,
    pub attrs: Vec<(String, f64)>,
    pub string_attrs: Vec<(String, String)>,
    pub report: String,
    /// Named sets of z-scores (measured - theory)/error, for the summary and tests.
    pub z: Vec<(String, Vec<f64>)>,
}

impl Section {
    pub fn new(group: &str) -> Self {
        Section {
            group: group.into(),
            datasets: vec![],
            attrs: vec![],
            string_attrs: vec![],
            report: String::new(),
            z: vec![],
        }
    }
    pub fn f64(&self, name: &str) -> Option<&[f64]> {
        self.datasets
            .iter()
            .find(|(n, _)| n == name)
            .and_then(|(_, d)| match d {
                Data::F64(v) | Data::F64x2(v, _, _) | Data::F64xN(v, _) => Some(v.as_slice()),
                _ => None,
            })
    }
}

/// Per-replica accumulator.
pub trait Accumulator: Send {
    /// Called before every update of the free trajectory with the integrator, the
    /// interval and the noise that update will use, so an observer can evolve a
    /// twin with common random numbers. Most observers ignore it.
    fn before_advance(
        &mut self,
        _integrator: &dyn crate::integrate::Integrator,
        _gap: crate::integrate::Gap,
        _noise: &crate::noise::Noise,
    ) {
    }
    /// Called after every update of the free trajectory with the Monte Carlo
    /// moves it accepted and proposed (zeros for a dynamics).
    fn after_advance(&mut self, _accepted: u64, _proposed: u64) {}
    /// Called once, after `run.presample`, with the trajectories it accepted
    /// and proposed.
    fn after_presample(&mut self, _accepted: u64, _proposed: u64) {}
    fn observe(&mut self, x: &Fields);
    fn finish(self: Box<Self>) -> SeriesSet;
    /// Write the state a checkpoint keeps (not scratch space).
    fn save(&self, w: &mut Enc);
    /// Restore a [`Accumulator::save`]d state into a freshly started accumulator.
    fn load(&mut self, r: &mut Dec) -> Result<()>;
}

pub trait ObserverSpec: Send + Sync {
    fn name(&self) -> &'static str;
    /// Observation interval in steps.
    fn every(&self) -> u64;
    /// Whether samples must follow the dynamics (time correlations) rather than
    /// being independent equilibrium draws.
    fn needs_dynamics(&self) -> bool;
    fn start(&self) -> Box<dyn Accumulator + '_>;
    /// The shape of this observer's series set, part by part.
    fn shapes(&self) -> Vec<SeriesShape>;
    /// An empty series set of that shape, to merge replicas into.
    fn empty(&self) -> SeriesSet {
        SeriesSet::from_shapes(&self.shapes())
    }
    fn reduce(&self, series: &SeriesSet) -> Section;
    /// Theory curves alone (`flicker theory`).
    fn theory(&self) -> Section;
    /// Bytes one accumulator holds besides its blocks.
    fn memory_bytes(&self) -> usize;
    /// Bytes this observer can hold at once in a run of `replicas` replicas of
    /// `steps` steps, `in_flight` of them at a time: the accumulators' own
    /// buffers and every block, accumulating or pooled.
    fn run_bytes(&self, steps: u64, replicas: u64, in_flight: u64) -> u64 {
        let observations = steps / self.every().max(1);
        in_flight * self.memory_bytes() as u64
            + self
                .shapes()
                .iter()
                .map(|s| s.bytes_bound(observations, replicas, in_flight))
                .sum::<u64>()
    }
    fn describe(&self) -> String;
}

/// Summary statistics of a set of z-scores: (count, chi^2, rms).
pub fn z_stats(z: &[f64]) -> (usize, f64, f64) {
    let good: Vec<f64> = z.iter().copied().filter(|x| x.is_finite()).collect();
    let chi2: f64 = good.iter().map(|x| x * x).sum();
    let n = good.len();
    (
        n,
        chi2,
        if n > 0 {
            (chi2 / n as f64).sqrt()
        } else {
            f64::NAN
        },
    )
}

/// Rows to print of a long table: all if few, else evenly spaced ones.
pub fn rows_to_show(n: usize, most: usize) -> Vec<usize> {
    if n <= most {
        return (0..n).collect();
    }
    let mut v: Vec<usize> = (0..most).map(|i| i * (n - 1) / (most - 1)).collect();
    v.dedup();
    v
}

/// Block length (in observations) so that a block spans 20 correlation times of
/// the slowest quantity in a bin. `factor` is that quantity's per-observation
/// correlation (|x|^2 of a mode decorrelates as the square of its amplitude
/// factor). At most `per_replica_cap` blocks per replica.
pub fn block_len_for(factor: f64, n_obs: u64, per_replica_cap: u64) -> u64 {
    let tau = if factor <= 0.0 {
        0.0
    } else if factor >= 1.0 {
        f64::INFINITY
    } else {
        -1.0 / factor.ln()
    };
    let want = (20.0 * tau).ceil().max(1.0);
    let cap_len = n_obs.div_ceil(per_replica_cap.max(1)).max(1);
    let len = if want.is_finite() {
        (want as u64).max(cap_len)
    } else {
        n_obs.max(1)
    };
    len.min(n_obs.max(1))
}

/// Per-bin worst (largest) per-observation amplitude factor of the member modes.
pub fn bin_factors(bins: &crate::grid::Binning, factor_of_mode: &dyn Fn(usize) -> f64) -> Vec<f64> {
    bins.members
        .iter()
        .map(|mm| {
            mm.iter()
                .map(|&m| factor_of_mode(m as usize))
                .fold(0.0, f64::max)
        })
        .collect()
}

/// Weighted least-squares slope of y on x with errors sy, weights 1/sy²:
/// (slope, its error, chi^2, degrees of freedom).
pub fn weighted_line(pts: &[(f64, f64, f64)]) -> (f64, f64, f64, usize) {
    let w: Vec<f64> = pts.iter().map(|p| 1.0 / (p.2 * p.2)).collect();
    fixed_weight_line(pts, &w)
}

/// Least-squares line through (x, y, e) with weights `w` fixed in advance (not
/// 1/e², which would be drawn from the same data): slope, its error propagated
/// from the e, chi² of the residuals in units of e, and the degrees of freedom.
/// With noisy e (a jackknife over few blocks), weights 1/e² favour points whose
/// error came out small, which biases the slope where the e correlate with the y;
/// fixed weights keep the slope a linear function of the y.
pub fn fixed_weight_line(pts: &[(f64, f64, f64)], w: &[f64]) -> (f64, f64, f64, usize) {
    let sw: f64 = w.iter().sum();
    let xb = pts.iter().zip(w).map(|(p, w)| w * p.0).sum::<f64>() / sw;
    let yb = pts.iter().zip(w).map(|(p, w)| w * p.1).sum::<f64>() / sw;
    let sxx: f64 = pts.iter().zip(w).map(|(p, w)| w * (p.0 - xb).powi(2)).sum();
    let b = pts
        .iter()
        .zip(w)
        .map(|(p, w)| w * (p.0 - xb) * (p.1 - yb))
        .sum::<f64>()
        / sxx;
    let var: f64 = pts
        .iter()
        .zip(w)
        .map(|(p, w)| (w * (p.0 - xb) / sxx * p.2).powi(2))
        .sum();
    let a = yb - b * xb;
    let chi2 = pts
        .iter()
        .map(|&(x, y, e)| ((y - a - b * x) / e).powi(2))
        .sum();
    (b, var.sqrt(), chi2, pts.len().saturating_sub(2))
}

/// Numbers all of one observer's stored blocks may hold (about 128 MiB).
pub const BLOCK_BUDGET: usize = 16 << 20;

/// The decay rate of a correlation c(l) (l = 0, 1, ... in steps of dt_lag) over the
/// window t in [0, end * dt_lag], `end` a fractional number of lags: minus the
/// least-squares slope of ln c(t)/c(0) over that interval, taken continuously in t
/// on the piecewise-quadratic interpolant of the lags (each segment [l, l+1] from
/// lags l, l+1, l+2, or the last three available). The continuous window is what
/// keeps a bin's rate a function of the decay alone: a slope over the lags
/// 0..floor(end) would shrink the window by up to one lag, which for a non-
/// exponential decay (a convex ln c) raises the rate as the lag spacing grows
/// relative to 1/rate (docs/tethered-measurements.md, "The fit window"). The
/// interpolant is exact for an exponential and for a quadratic ln c.
/// Lags from the first non-positive value on are dropped (the window ends at the
/// last positive lag); NaN if fewer than two remain. The logarithms are of
/// c(l)/c(0), through ln_1p: a mode that barely decays over the window
/// (rate * lag ~ 1e-14) keeps its rate instead of drowning in the rounding of ln c(0).
pub fn fit_rate(c: &[f64], dt_lag: f64, end: f64) -> f64 {
    let c0 = c.first().copied().unwrap_or(f64::NAN);
    // Lags up to the one after the window's last segment (for its quadratic).
    let need = (end.ceil() as usize + 1).min(c.len().saturating_sub(1));
    let mut ys = Vec::with_capacity(need + 1);
    for &v in c.iter().take(need + 1) {
        if !(v > 0.0) {
            break;
        }
        ys.push((v / c0 - 1.0).ln_1p());
    }
    if ys.len() < 2 || !(end > 0.0) {
        return f64::NAN;
    }
    let end = end.min((ys.len() - 1) as f64);
    // Gauss–Legendre, 3 points: exact for the cubic x * quadratic.
    const GX: [f64; 3] = [-0.774_596_669_241_483_4, 0.0, 0.774_596_669_241_483_4];
    const GW: [f64; 3] = [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0];
    let (mut iy, mut ixy) = (0.0, 0.0);
    let mut l = 0usize;
    while (l as f64) < end {
        let (a, b) = (l as f64, (l as f64 + 1.0).min(end));
        let k = l.min(ys.len().saturating_sub(3));
        let value = |x: f64| -> f64 {
            if ys.len() < 3 {
                return ys[0] + x * (ys[1] - ys[0]);
            }
            let s = x - k as f64;
            ys[k] * (s - 1.0) * (s - 2.0) / 2.0 - ys[k + 1] * s * (s - 2.0)
                + ys[k + 2] * s * (s - 1.0) / 2.0
        };
        for (gx, gw) in GX.iter().zip(&GW) {
            let x = 0.5 * (a + b) + 0.5 * (b - a) * gx;
            let v = value(x);
            iy += 0.5 * (b - a) * gw * v;
            ixy += 0.5 * (b - a) * gw * v * x;
        }
        l += 1;
    }
    // slope = (int x y - (end/2) int y) / int (x - end/2)^2, the last end^3/12.
    -(ixy - 0.5 * end * iy) / (end.powi(3) / 12.0) / dt_lag
}

#[cfg(test)]
mod tests {
    use super::{fit_rate, fixed_weight_line, weighted_line};
    use crate::noise::Noise;

    /// The fixed-weight line: exact on a line; with weights 1/e² (the weighted
    /// line) its error is the textbook one; and its propagated error is the spread of
    /// its slope over noisy data with unequal errors (40 000 draws: the spread's
    /// own relative error is 0.4 %, so an error 5 % wrong fails, as checked).
    #[test]
    fn fixed_weight_line_is_unbiased_with_the_propagated_error() {
        let xs: Vec<f64> = (0..12).map(|i| 0.1 * i as f64).collect();
        let es: Vec<f64> = (0..12).map(|i| 0.02 + 0.01 * (i % 4) as f64).collect();
        let w: Vec<f64> = (0..12).map(|i| 1.0 + i as f64).collect();
        let exact: Vec<(f64, f64, f64)> = xs
            .iter()
            .zip(&es)
            .map(|(&x, &e)| (x, 0.3 - 2.5 * x, e))
            .collect();
        let (b, err, chi2, dof) = fixed_weight_line(&exact, &w);
        assert!((b + 2.5).abs() < 1e-12 && chi2 < 1e-20 && dof == 10);
        // Weights 1/e²: the propagated error is the weighted fit's 1/sqrt(sum w (x - x̄)²).
        let inv: Vec<f64> = es.iter().map(|e| 1.0 / (e * e)).collect();
        let sw: f64 = inv.iter().sum();
        let xb = xs.iter().zip(&inv).map(|(x, w)| w * x).sum::<f64>() / sw;
        let sxx: f64 = xs.iter().zip(&inv).map(|(x, w)| w * (x - xb).powi(2)).sum();
        let (b2, e2, _, _) = weighted_line(&exact);
        assert!((b2 + 2.5).abs() < 1e-12 && (e2 * sxx.sqrt() - 1.0).abs() < 1e-12);
        let mut noise = Noise::for_replica(3, 0);
        let n = 40_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let pts: Vec<(f64, f64, f64)> = exact
                .iter()
                .map(|&(x, y, e)| (x, y + e * noise.normal(), e))
                .collect();
            let b = fixed_weight_line(&pts, &w).0 + 2.5;
            s1 += b;
            s2 += b * b;
        }
        let (mean, sd) = (
            s1 / n as f64,
            (s2 / n as f64 - (s1 / n as f64).powi(2)).sqrt(),
        );
        assert!(mean.abs() < 4.0 * err / (n as f64).sqrt(), "bias {mean}");
        assert!(
            (sd / err - 1.0).abs() < 4.0 * 0.0036,
            "spread {sd} vs error {err}"
        );
    }

    /// A correlation that barely decays over its window (rate * lag = 1.6e-16, a
    /// variance of 1e20: the slowest mode of a sheet with kappa = 1e-12): the
    /// fitted rate stays within a few per cent (the old plain logarithm: 56 %).
    #[test]
    fn fit_rate_resolves_a_barely_decaying_mode() {
        let (s, rate, lag) = (1e20, 3.2e-14, 5e-3);
        let c: Vec<f64> = (0..21)
            .map(|l| s * (-rate * l as f64 * lag).exp())
            .collect();
        let fitted = fit_rate(&c, lag, 20.0);
        assert!((fitted / rate - 1.0).abs() < 5e-2, "{fitted:e}");
        let plain = [2.0f64, 2.0 * (-0.5f64).exp(), 2.0 * (-1.0f64).exp()];
        assert!((fit_rate(&plain, 1.0, 2.0) - 0.5).abs() < 1e-14);
        // A window ending inside a segment, and one within the first lag.
        assert!((fit_rate(&plain, 1.0, 1.37) - 0.5).abs() < 1e-14);
        assert!((fit_rate(&plain, 1.0, 0.6) - 0.5).abs() < 1e-14);
    }

    /// The rate over a continuous window does not depend on the lag spacing: a decay
    /// of two exponentials (ln c convex, as an anomalous mode's; mean rate 1.22), its
    /// window t <= 2 sampled at spacings from 0.02 to 0.9, against the continuous
    /// least-squares slope of ln c by dense Simpson quadrature (computed here
    /// independently). The interpolant's error is third order in the spacing (about
    /// 0.004 dt^3 here); the bound is 0.01 dt^3. The plain slope over the lags inside
    /// the window, the former estimator, is off by 0.8 to 8 % at dt >= 0.13 and fails
    /// the same bound at every one of them: the test can fail.
    #[test]
    fn fit_rate_does_not_depend_on_the_lag_spacing() {
        let c = |t: f64| 0.6 * (-0.7 * t).exp() + 0.4 * (-2.0 * t).exp();
        let tw = 2.0;
        let n = 20_000;
        let h = tw / n as f64;
        let (mut iy, mut ixy) = (0.0, 0.0);
        for i in 0..=n {
            let t = i as f64 * h;
            let w = if i == 0 || i == n {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            let y = (c(t) / c(0.0)).ln();
            iy += w * h / 3.0 * y;
            ixy += w * h / 3.0 * t * y;
        }
        let exact = -(ixy - 0.5 * tw * iy) / (tw.powi(3) / 12.0);
        for dt in [0.02, 0.13, 0.37, 0.55, 0.7, 0.9] {
            let bound = 0.01 * dt * dt * dt + 1e-7;
            let row: Vec<f64> = (0..(tw / dt) as usize + 3)
                .map(|l| c(l as f64 * dt))
                .collect();
            let fitted = fit_rate(&row, dt, tw / dt);
            assert!(
                (fitted / exact - 1.0).abs() < bound,
                "dt {dt}: {fitted} against {exact}"
            );
            let last = (tw / dt).floor() as usize;
            let xs: Vec<f64> = (0..=last).map(|l| l as f64 * dt).collect();
            let ys: Vec<f64> = xs.iter().map(|&t| (c(t) / c(0.0)).ln()).collect();
            let (mx, my) = (
                xs.iter().sum::<f64>() / xs.len() as f64,
                ys.iter().sum::<f64>() / ys.len() as f64,
            );
            let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
            let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
            let plain = -sxy / sxx;
            if dt > 0.1 {
                assert!(
                    (plain / exact - 1.0).abs() > bound,
                    "dt {dt}: the plain slope {plain} meets the bound"
                );
            }
        }
    }
}
