//! Fluctuation–dissipation check (PHYSICS.md §8). A step force f_q on chosen
//! modes is switched on at the start of each window; a twin trajectory carries it
//! with common random numbers (the same noise as the free trajectory), so
//! R(q,t) = <h_q^forced(t) - h_q^free(t)>/f_q is measured without the thermal
//! noise of either. In the same run the free trajectory gives
//! (C(q,0) - C(q,t))/kT; the two must agree.
//!
//! For a linear model the force shifts the equilibrium to x_f = E^{-1} f, and the
//! forced dynamics of x is the free dynamics of x - x_f, for every integrator
//! (exact, EM and Heun alike): the twin is advanced as x - x_f by the same
//! integrator call ([`Integrator::advance_shifted`]); a nonlinear integrator
//! evaluates its force at the shifted-back state, so the twin carries the full
//! nonlinear force.

use super::{
    Accumulator, BLOCK_BUDGET, Data, ObserverSpec, Section, SeriesSet, SeriesShape, block_len_for,
    rows_to_show,
};
use crate::checkpoint::codec::{Dec, Enc};
use crate::error::Result;
use crate::grid::Binning;
use crate::integrate::{Fields, Gap, Integrator};
use crate::noise::Noise;
use num_complex::Complex64;

pub struct ResponseSpec {
    pub component: usize,
    pub every: u64,
    pub max_lag: usize,
    pub dt_lag: f64,
    pub kt: f64,
    pub bins: Binning,
    /// Bins that carry a force.
    pub forced_bins: Vec<usize>,
    /// Packed modes that carry a force, and the force on each.
    forced: Vec<u32>,
    force: Vec<f64>,
    /// Equilibrium shift x_f = E^{-1} f of every component (nonzero on forced modes).
    shift: Fields,
    /// Theory (C(0) - C(t))/kT per forced bin and lag, row-major.
    pub theory: Vec<f64>,
    pub block_len_r: u64,
    pub block_len_c: u64,
    pub amplitude: f64,
    area: f64,
}

impl ResponseSpec {
    /// `shift_of(m)` gives E^{-1} f for a unit force on packed mode m's component
    /// (one value per model component); `corr(m, t)` the closed-form C.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        component: usize,
        components: usize,
        every: u64,
        max_lag: usize,
        dt: f64,
        kt: f64,
        bins: Binning,
        q_range: (f64, f64),
        amplitude: f64,
        energy_of: impl Fn(usize) -> f64,
        shift_of: impl Fn(usize) -> Vec<f64>,
        corr: impl Fn(usize, f64) -> f64,
        factor: f64,
        n_obs: u64,
        area: f64,
    ) -> Self {
        let dt_lag = every as f64 * dt;
        let nl = max_lag + 1;
        let forced_bins: Vec<usize> = (0..bins.len())
            .filter(|&b| bins.q[b] >= q_range.0 && bins.q[b] <= q_range.1)
            .collect();
        let mut forced = Vec::new();
        let mut force = Vec::new();
        let modes = bins.bin_of.len();
        let mut shift = Fields::zeros(components, modes);
        for &b in &forced_bins {
            for &m in &bins.members[b] {
                // f_q = amplitude * sqrt(A kT E(q)): the static displacement is
                // `amplitude` times the thermal rms amplitude of the mode.
                let f = amplitude * (area * kt * energy_of(m as usize)).sqrt();
                forced.push(m);
                force.push(f);
                for (c, v) in shift_of(m as usize).into_iter().enumerate() {
                    shift.c[c][m as usize] = Complex64::new(v * f, 0.0);
                }
            }
        }
        let mut theory = Vec::with_capacity(forced_bins.len() * nl);
        for &b in &forced_bins {
            for l in 0..nl {
                let t = l as f64 * dt_lag;
                let mm = &bins.members[b];
                theory.push(
                    mm.iter()
                        .map(|&m| corr(m as usize, 0.0) - corr(m as usize, t))
                        .sum::<f64>()
                        / mm.len() as f64
                        / kt,
                );
            }
        }
        // A response window is nl observations: the twin's start, then lags 1..=max_lag.
        let windows = n_obs / nl as u64;
        let samples = n_obs.saturating_sub(max_lag as u64);
        ResponseSpec {
            component,
            every,
            max_lag,
            dt_lag,
            kt,
            bins,
            forced_bins,
            forced,
            force,
            shift,
            theory,
            // One response sample per window: its correlation factor is the
            // observation's to the window's length.
            block_len_r: block_len_for(factor.powf(2.0 * nl as f64), windows, 256),
            block_len_c: block_len_for(factor * factor, samples, 256)
                .max((4 * nl as u64).min(samples.max(1))),
            amplitude,
            area,
        }
    }

    fn lags(&self) -> usize {
        self.max_lag + 1
    }
}

struct ResponseAcc<'a> {
    spec: &'a ResponseSpec,
    /// Series 0: R windows; series 1: correlation of the free trajectory.
    r: SeriesSet,
    c: SeriesSet,
    twin: Fields,
    twin_noise: Noise,
    /// Position in the current window: None before the force is switched on.
    pos: Option<usize>,
    window: Vec<f64>,
    ring: Vec<Vec<Complex64>>,
    seen: usize,
    buf: Vec<f64>,
}

impl ResponseAcc<'_> {
    fn bin_means(&self, values: impl Fn(usize) -> f64, out: &mut [f64], lag: usize) {
        let nl = self.spec.lags();
        let mut k = 0;
        for (i, &b) in self.spec.forced_bins.iter().enumerate() {
            let n = self.spec.bins.members[b].len();
            let s: f64 = (k..k + n).map(&values).sum();
            out[i * nl + lag] = s / n as f64;
            k += n;
        }
    }
}

impl Accumulator for ResponseAcc<'_> {
    fn before_advance(&mut self, integrator: &dyn Integrator, gap: Gap, noise: &Noise) {
        if self.pos.is_none() {
            return;
        }
        // The forced twin: x - x_f follows the free dynamics, with the same noise.
        // A nonlinear integrator evaluates its force at the forced state itself.
        self.twin_noise.sync_from(noise);
        integrator.advance_shifted(&mut self.twin, gap, &mut self.twin_noise, &self.spec.shift);
    }

    fn observe(&mut self, x: &Fields) {
        let spec = self.spec;
        let nl = spec.lags();
        let field = &x.c[spec.component];
        // Response window.
        match self.pos {
            None => {
                for (t, f) in self.twin.c.iter_mut().zip(&x.c) {
                    t.copy_from_slice(f);
                }
                self.pos = Some(1);
            }
            Some(l) => {
                let twin = &self.twin.c[spec.component];
                let mut w = std::mem::take(&mut self.window);
                self.bin_means(
                    |k| {
                        (twin[spec.forced[k] as usize].re - field[spec.forced[k] as usize].re)
                            / spec.force[k]
                    },
                    &mut w,
                    l,
                );
                self.window = w;
                if l == spec.max_lag {
                    self.r.parts[0].push(&self.window);
                    self.pos = None;
                } else {
                    self.pos = Some(l + 1);
                }
            }
        }
        // (C(0) - C(t))/kT from the free trajectory, over the forced modes.
        let slot = self.seen % nl;
        for (dst, &m) in self.ring[slot].iter_mut().zip(&spec.forced) {
            *dst = field[m as usize];
        }
        self.seen += 1;
        if self.seen < nl {
            return;
        }
        let mut buf = std::mem::take(&mut self.buf);
        for l in 0..nl {
            let (now, past) = (&self.ring[slot], &self.ring[(slot + nl - l) % nl]);
            let mut k = 0;
            for (i, &b) in spec.forced_bins.iter().enumerate() {
                let n = spec.bins.members[b].len();
                let s: f64 = (k..k + n)
                    .map(|j| now[j].re * past[j].re + now[j].im * past[j].im)
                    .sum();
                buf[i * nl + l] = s / (n as f64 * spec.area);
                k += n;
            }
        }
        self.c.parts[0].push(&buf);
        self.buf = buf;
    }

    fn finish(self: Box<Self>) -> SeriesSet {
        let mut r = self.r;
        let mut c = self.c;
        r.finish();
        c.finish();
        // Both series travel together: R first, then C.
        SeriesSet {
            parts: r.parts.into_iter().chain(c.parts).collect(),
        }
    }
    /// The twin's noise is re-synchronised from the trajectory's before every
    /// use, and `buf` is rewritten by every observation: neither is state.
    fn save(&self, w: &mut Enc) {
        self.r.save(w);
        self.c.save(w);
        self.twin.save(w);
        w.opt_usize(self.pos);
        w.f64s(&self.window);
        w.usize(self.seen);
        self.ring.iter().for_each(|s| w.c64s(s));
    }
    fn load(&mut self, r: &mut Dec) -> Result<()> {
        self.r.load(r)?;
        self.c.load(r)?;
        self.twin.load(r)?;
        self.pos = r.opt_usize()?;
        r.f64s_into(&mut self.window, "response window")?;
        self.seen = r.usize()?;
        self.ring
            .iter_mut()
            .try_for_each(|s| r.c64s_into(s, "response history"))
    }
}

impl ObserverSpec for ResponseSpec {
    fn name(&self) -> &'static str {
        "response"
    }
    fn every(&self) -> u64 {
        self.every
    }
    fn needs_dynamics(&self) -> bool {
        true
    }
    fn start(&self) -> Box<dyn Accumulator + '_> {
        let dim = self.forced_bins.len() * self.lags();
        let comps = self.shift.c.len();
        let modes = self.bins.bin_of.len();
        let mut sets = self.empty().parts.into_iter();
        Box::new(ResponseAcc {
            spec: self,
            r: SeriesSet {
                parts: vec![sets.next().unwrap()],
            },
            c: SeriesSet {
                parts: vec![sets.next().unwrap()],
            },
            twin: Fields::zeros(comps, modes),
            twin_noise: Noise::for_replica(0, 0),
            pos: None,
            window: vec![0.0; dim],
            ring: vec![vec![Complex64::new(0.0, 0.0); self.forced.len()]; self.lags()],
            seen: 0,
            buf: vec![0.0; dim],
        })
    }
    fn shapes(&self) -> Vec<SeriesShape> {
        let dim = self.forced_bins.len() * self.lags();
        vec![
            SeriesShape::new(dim, &[self.block_len_r], BLOCK_BUDGET / 2)
                .one_per(self.lags() as u64),
            SeriesShape::new(dim, &[self.block_len_c], BLOCK_BUDGET / 2),
        ]
    }
    fn reduce(&self, series: &SeriesSet) -> Section {
        let nl = self.lags();
        let nb = self.forced_bins.len();
        let (r, r_err) = series.parts[0].mean_err();
        let kt = self.kt;
        let (fc, fc_err) = series.parts[1].jackknife(|m| {
            (0..nb * nl)
                .map(|i| (m[(i / nl) * nl] - m[i]) / kt)
                .collect()
        });
        let z: Vec<f64> = (0..nb * nl)
            .filter(|i| i % nl != 0)
            .map(|i| (r[i] - fc[i]) / (r_err[i].powi(2) + fc_err[i].powi(2)).sqrt())
            .collect();
        let zmax = z
            .iter()
            .filter(|z| z.is_finite())
            .fold(0.0f64, |a, z| a.max(z.abs()));
        let mut sec = self.theory();
        sec.datasets
            .push(("R".into(), Data::F64x2(r.clone(), nb, nl)));
        sec.datasets
            .push(("R_err".into(), Data::F64x2(r_err.clone(), nb, nl)));
        sec.datasets
            .push(("from_correlation".into(), Data::F64x2(fc.clone(), nb, nl)));
        sec.datasets.push((
            "from_correlation_err".into(),
            Data::F64x2(fc_err.clone(), nb, nl),
        ));
        sec.attrs
            .push(("windows".into(), series.parts[0].n_samples() as f64));
        sec.attrs.push(("max_abs_z".into(), zmax));
        let mut rep = format!(
            "Fluctuation-dissipation: step force (static displacement {} x thermal rms) on {} bins, common random numbers; {} response windows, {} correlation origins\n",
            self.amplitude,
            nb,
            series.parts[0].n_samples(),
            series.parts[1].n_samples()
        );
        rep += &format!(
            "{:>12} {:>12} {:>12} {:>11} {:>14} {:>11} {:>12}\n",
            "q", "t", "R", "R_err", "(C0-Ct)/kT", "err", "theory"
        );
        for i in rows_to_show(nb, 6) {
            let l = nl - 1;
            let k = i * nl + l;
            rep += &format!(
                "{:>12.5e} {:>12.5e} {:>12.5e} {:>11.3e} {:>14.5e} {:>11.3e} {:>12.5e}\n",
                self.bins.q[self.forced_bins[i]],
                l as f64 * self.dt_lag,
                r[k],
                r_err[k],
                fc[k],
                fc_err[k],
                self.theory[k]
            );
        }
        rep += &format!(
            "  largest |R - (C(0)-C(t))/kT| over bins and lags: {zmax:.2} errors (R carries no thermal noise with common random numbers for a linear model)\n"
        );
        if series.parts[1].n_blocks() < 30 {
            rep += &format!(
                "  warning: error bars rest on only {} blocks; add replicas or run longer\n",
                series.parts[1].n_blocks()
            );
        }
        sec.report = rep;
        sec.z.push(("fdt".into(), z));
        sec
    }
    fn theory(&self) -> Section {
        let nl = self.lags();
        let mut sec = Section::new("response");
        sec.datasets.push((
            "t".into(),
            Data::F64((0..nl).map(|l| l as f64 * self.dt_lag).collect()),
        ));
        sec.datasets.push((
            "q".into(),
            Data::F64(self.forced_bins.iter().map(|&b| self.bins.q[b]).collect()),
        ));
        sec.datasets.push((
            "R_theory".into(),
            Data::F64x2(self.theory.clone(), self.forced_bins.len(), nl),
        ));
        sec.attrs.push(("amplitude".into(), self.amplitude));
        sec.string_attrs.push((
            "force".into(),
            "f_q = amplitude * sqrt(A kT E(q)) on the real part of every mode of the forced bins, switched on at t = 0 of each window; R = <h_forced - h_free>/f_q per unit force".into(),
        ));
        sec
    }
    fn memory_bytes(&self) -> usize {
        self.shift.c.len() * self.bins.bin_of.len() * 32 + self.lags() * self.forced.len() * 16
    }
    fn describe(&self) -> String {
        format!(
            "response (FDT): every {} steps, windows of {} lags ({:.4e} apart), {} forced bins ({} modes), common random numbers",
            self.every,
            self.max_lag,
            self.dt_lag,
            self.forced_bins.len(),
            self.forced.len()
        )
    }
}
