//! Single-point power spectrum of one component (the two-sheet thickness: the
//! flicker a microscope sees at one spot) and the flicker correlation length at
//! each frequency.
//!
//! Segments of N observations, Delta = every*dt apart: per mode the periodogram
//! I_q(w_k) = (Delta/N) |sum_j x_q(j Delta) e^{-i w_k j Delta}|^2, w_k = 2 pi k/(N Delta).
//! The single-point spectrum is P(w) = (1/A^2) sum over all wave vectors of I_q(w)
//! (x(r) = (1/A) sum_q x_q e^{iqr}); the correlation length is
//! xi(w) = [sum_q I_q(w) / sum_q q^2 I_q(w)]^{1/2}, the curvature length at r = 0 of
//! the spatial correlation at frequency w (C(r,w) = C(0,w)(1 - r^2/(4 xi^2) + ...)).
//! Theory: the exact expectation of the finite, sampled periodogram,
//! Delta sum_{|l|<N} (1 - |l|/N) A C(q, |l| Delta) cos(w_k l Delta), with C(q,t) the
//! model's closed form: no leakage or aliasing bias between the two.

use super::{
    Accumulator, BLOCK_BUDGET, Data, ObserverSpec, Section, SeriesSet, SeriesShape, block_len_for,
};
use crate::checkpoint::codec::{Dec, Enc};
use crate::error::Result;
use crate::grid::ModeSet;
use crate::integrate::Fields;
use num_complex::Complex64;

pub struct FlickerSpec {
    pub component: usize,
    pub component_name: String,
    pub every: u64,
    pub segment: usize,
    pub dt_lag: f64,
    /// Per packed mode: weight (wave vectors it stands for)/A^2 and q^2.
    weight: Vec<f64>,
    q2: Vec<f64>,
    /// cos and sin of w_k j Delta, [k][j].
    cos: Vec<f64>,
    sin: Vec<f64>,
    pub omega: Vec<f64>,
    pub p_theory: Vec<f64>,
    pub xi_theory: Vec<f64>,
    /// Frequency window of the power-law fit of P.
    pub fit: (f64, f64),
    block_len: u64,
}

impl FlickerSpec {
    /// `corr(m, t)` is the closed-form C(q_m, t) per area of the component; `factor`
    /// the slowest mode's per-observation amplitude factor.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        component: usize,
        component_name: &str,
        every: u64,
        segment: usize,
        dt: f64,
        ms: &ModeSet,
        corr: impl Fn(usize, f64) -> f64,
        fit: (Option<f64>, Option<f64>),
        factor: f64,
        n_obs: u64,
    ) -> Self {
        let n = segment;
        let dt_lag = every as f64 * dt;
        let nf = n / 2 + 1;
        let omega: Vec<f64> = (0..nf)
            .map(|k| 2.0 * std::f64::consts::PI * k as f64 / (n as f64 * dt_lag))
            .collect();
        let mut cos = vec![0.0; nf * n];
        let mut sin = vec![0.0; nf * n];
        for k in 0..nf {
            for j in 0..n {
                // Exact phase from the integer product (k j mod n).
                let ph = 2.0 * std::f64::consts::PI * ((k * j) % n) as f64 / n as f64;
                cos[k * n + j] = ph.cos();
                sin[k * n + j] = ph.sin();
            }
        }
        let a2 = ms.area * ms.area;
        let weight: Vec<f64> = (0..ms.len())
            .map(|m| if ms.is_real(m) { 1.0 } else { 2.0 } / a2)
            .collect();
        let q2: Vec<f64> = ms.q.iter().map(|q| q * q).collect();
        // Theory per distinct |q| (exactly equal q give exactly equal C).
        let mut cache: std::collections::HashMap<u64, Vec<f64>> = Default::default();
        let (mut p, mut s2) = (vec![0.0; nf], vec![0.0; nf]);
        for m in 0..ms.len() {
            let e = cache.entry(ms.q[m].to_bits()).or_insert_with(|| {
                let c: Vec<f64> = (0..n).map(|l| corr(m, l as f64 * dt_lag)).collect();
                (0..nf)
                    .map(|k| {
                        let mut s = c[0];
                        for (l, cl) in c.iter().enumerate().skip(1) {
                            s += 2.0 * (1.0 - l as f64 / n as f64) * cl * cos[k * n + (l % n)];
                        }
                        dt_lag * ms.area * s
                    })
                    .collect()
            });
            for k in 0..nf {
                p[k] += weight[m] * e[k];
                s2[k] += weight[m] * q2[m] * e[k];
            }
        }
        let xi_theory = p.iter().zip(&s2).map(|(a, b)| (a / b).sqrt()).collect();
        // A default end that would invert a window the scene bounds on one side
        // falls back to the grid's end.
        let (w_lo, w_hi) = (omega[1.max(nf / 32)], omega[(nf / 4).max(2).min(nf - 1)]);
        let w_lo = if fit.1.is_some_and(|b| b <= w_lo) {
            omega[1]
        } else {
            w_lo
        };
        let w_hi = if fit.0.is_some_and(|a| a >= w_hi) {
            omega[nf - 1]
        } else {
            w_hi
        };
        let windows = n_obs / n as u64;
        FlickerSpec {
            component,
            component_name: component_name.into(),
            every,
            segment,
            dt_lag,
            weight,
            q2,
            cos,
            sin,
            omega,
            p_theory: p,
            xi_theory,
            fit: (fit.0.unwrap_or(w_lo), fit.1.unwrap_or(w_hi)),
            block_len: block_len_for(factor.powf(2.0 * n as f64), windows, 256),
        }
    }

    fn nf(&self) -> usize {
        self.segment / 2 + 1
    }

    /// Weighted least-squares slope of ln P against ln w over the fit window, with
    /// weights from the relative errors `rel`.
    fn slope(&self, p: &[f64], rel: &[f64]) -> f64 {
        let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for k in 1..self.nf() {
            let w = self.omega[k];
            // NaN p or rel fails the comparisons and is skipped.
            let usable = p[k] > 0.0 && rel[k] > 0.0;
            if w < self.fit.0 || w > self.fit.1 || !usable {
                continue;
            }
            let wt = 1.0 / (rel[k] * rel[k]);
            let (x, y) = (w.ln(), p[k].ln());
            sw += wt;
            sx += wt * x;
            sy += wt * y;
            sxx += wt * x * x;
            sxy += wt * x * y;
        }
        (sw * sxy - sx * sy) / (sw * sxx - sx * sx)
    }
}

struct FlickerAcc<'a> {
    spec: &'a FlickerSpec,
    series: SeriesSet,
    /// The current segment, [j][mode].
    buf: Vec<Complex64>,
    filled: usize,
    row: Vec<f64>,
}

impl Accumulator for FlickerAcc<'_> {
    fn observe(&mut self, x: &Fields) {
        let s = self.spec;
        let nm = s.weight.len();
        let field = &x.c[s.component];
        self.buf[self.filled * nm..(self.filled + 1) * nm].copy_from_slice(&field[..nm]);
        self.filled += 1;
        if self.filled < s.segment {
            return;
        }
        self.filled = 0;
        let (n, nf) = (s.segment, s.nf());
        self.row.iter_mut().for_each(|v| *v = 0.0);
        let norm = s.dt_lag / n as f64;
        for m in 0..nm {
            for k in 0..nf {
                let (c, sn) = (&s.cos[k * n..(k + 1) * n], &s.sin[k * n..(k + 1) * n]);
                let (mut re, mut im) = (0.0, 0.0);
                for j in 0..n {
                    let z = self.buf[j * nm + m];
                    // z e^{-i phi} = (re cos + im sin) + i (im cos - re sin)
                    re += z.re * c[j] + z.im * sn[j];
                    im += z.im * c[j] - z.re * sn[j];
                }
                let i = norm * (re * re + im * im) * s.weight[m];
                self.row[k] += i;
                self.row[nf + k] += i * s.q2[m];
            }
        }
        self.series.parts[0].push(&self.row);
    }
    fn finish(self: Box<Self>) -> SeriesSet {
        let mut s = self.series;
        s.finish();
        s
    }
    fn save(&self, w: &mut Enc) {
        self.series.save(w);
        w.usize(self.filled);
        w.c64s(&self.buf);
    }
    fn load(&mut self, r: &mut Dec) -> Result<()> {
        self.series.load(r)?;
        self.filled = r.usize()?;
        r.c64s_into(&mut self.buf, "flicker segment")
    }
}

impl ObserverSpec for FlickerSpec {
    fn name(&self) -> &'static str {
        "flicker"
    }
    fn every(&self) -> u64 {
        self.every
    }
    fn needs_dynamics(&self) -> bool {
        true
    }
    fn start(&self) -> Box<dyn Accumulator + '_> {
        Box::new(FlickerAcc {
            spec: self,
            series: self.empty(),
            buf: vec![Complex64::new(0.0, 0.0); self.segment * self.weight.len()],
            filled: 0,
            row: vec![0.0; 2 * self.nf()],
        })
    }
    fn shapes(&self) -> Vec<SeriesShape> {
        vec![
            SeriesShape::new(2 * self.nf(), &[self.block_len], BLOCK_BUDGET)
                .one_per(self.segment as u64),
        ]
    }
    fn reduce(&self, series: &SeriesSet) -> Section {
        let nf = self.nf();
        let part = &series.parts[0];
        // P, xi and the fitted exponent as functions of the mean row, so the
        // jackknife gives all their errors.
        let (p, p_err) = part.mean_err();
        let rel: Vec<f64> = (0..nf).map(|k| p_err[k] / p[k]).collect();
        let f = |m: &[f64]| -> Vec<f64> {
            let mut out: Vec<f64> = (0..nf).map(|k| (m[k] / m[nf + k]).sqrt()).collect();
            out.push(-self.slope(&m[..nf], &rel));
            out
        };
        let (est, err) = part.jackknife(f);
        let th_rel: Vec<f64> = rel.clone();
        let exp_th = -self.slope(&self.p_theory, &th_rel);
        let mut sec = self.theory();
        sec.datasets.push(("P".into(), Data::F64(p[..nf].to_vec())));
        sec.datasets
            .push(("P_err".into(), Data::F64(p_err[..nf].to_vec())));
        sec.datasets
            .push(("xi".into(), Data::F64(est[..nf].to_vec())));
        sec.datasets
            .push(("xi_err".into(), Data::F64(err[..nf].to_vec())));
        sec.datasets
            .push(("exponent".into(), Data::F64(vec![est[nf]])));
        sec.datasets
            .push(("exponent_err".into(), Data::F64(vec![err[nf]])));
        sec.datasets
            .push(("exponent_fit_theory".into(), Data::F64(vec![exp_th])));
        let z: Vec<f64> = (1..nf)
            .map(|k| (p[k] - self.p_theory[k]) / p_err[k])
            .collect();
        let zx: Vec<f64> = (1..nf)
            .map(|k| (est[k] - self.xi_theory[k]) / err[k])
            .collect();
        let (nz, chi2, _) = super::z_stats(&z);
        let (nx, chi2x, _) = super::z_stats(&zx);
        sec.attrs.push(("P_chi2".into(), chi2));
        sec.attrs.push(("xi_chi2".into(), chi2x));
        sec.report = format!(
            "Single-point {c} power spectrum P(w) = (1/A^2) sum_q I_q(w), segments of {} observations ({} segments, {} blocks): chi^2 = {chi2:.1} for {nz} frequencies; flicker correlation length xi(w): chi^2 = {chi2x:.1} for {nx}; P ~ w^-m over w in [{:.4e}, {:.4e}]: m = {:.4} +- {:.4} (theory, same fit: {exp_th:.4})\n",
            self.segment,
            part.n_samples(),
            part.n_blocks(),
            self.fit.0,
            self.fit.1,
            est[nf],
            err[nf],
            c = self.component_name
        );
        sec.z.push(("P".into(), z));
        sec.z.push(("xi".into(), zx));
        sec
    }
    fn theory(&self) -> Section {
        let mut sec = Section::new("flicker");
        sec.datasets
            .push(("omega".into(), Data::F64(self.omega.clone())));
        sec.datasets
            .push(("P_theory".into(), Data::F64(self.p_theory.clone())));
        sec.datasets
            .push(("xi_theory".into(), Data::F64(self.xi_theory.clone())));
        // Local exponent -d ln P/d ln w of the theory (central differences).
        let nf = self.nf();
        let local: Vec<f64> = (0..nf)
            .map(|k| {
                if k == 0 || k + 1 >= nf {
                    f64::NAN
                } else {
                    -(self.p_theory[k + 1] / self.p_theory[k - 1]).ln()
                        / (self.omega[k + 1] / self.omega[k - 1]).ln()
                }
            })
            .collect();
        sec.datasets
            .push(("exponent_local_theory".into(), Data::F64(local)));
        sec.datasets
            .push(("fit_omega".into(), Data::F64(vec![self.fit.0, self.fit.1])));
        sec.string_attrs
            .push(("component".into(), self.component_name.clone()));
        sec.string_attrs.push((
            "definition".into(),
            "P(w) = (1/A^2) sum_q I_q(w), I_q the segment periodogram (Delta/N)|DFT|^2 of x_q; xi(w) = sqrt(sum_q I_q / sum_q q^2 I_q); theory: exact expectation of the finite sampled periodogram from C(q,t)".into(),
        ));
        sec
    }
    fn memory_bytes(&self) -> usize {
        self.segment * self.weight.len() * 16 + self.cos.len() * 16
    }
    fn describe(&self) -> String {
        format!(
            "flicker of {}: single-point power spectrum and correlation length from periodograms of {}-observation segments, every {} steps (frequencies {:.4e} to {:.4e}), power-law fit over [{:.4e}, {:.4e}]",
            self.component_name,
            self.segment,
            self.every,
            self.omega[1],
            self.omega[self.nf() - 1],
            self.fit.0,
            self.fit.1
        )
    }
}
