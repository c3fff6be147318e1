//! Integrators for models with a nonlinear force (PHYSICS.md §7): the
//! harmonic part of every 1x1 block exact (the per-q OU maps of
//! [`AffineMaps::exact`](super::exact::AffineMaps::exact)), the nonlinear force N(x) explicit.
//!
//! Convention: dx_q/dt = -Lambda (E x_q + N_q(x)) + xi_q, where N_q is the
//! transform of the functional derivative of the nonlinear energy V (so for a
//! complex packed mode N_q = (A/2)(dV/d Re x_q + i dV/d Im x_q), for a real one
//! N_q = A dV/dx_q), exactly like the harmonic force E x_q.
//!
//! * `etd1` (exponential Euler): x' = D x - c1 N(x) + B z, D = e^{-Gamma dt},
//!   c1 = Lambda (1 - D)/Gamma = (1 - D)/E, B the exact OU noise.
//! * `etd2` (exponential Runge–Kutta 2, Cox–Matthews, same noise in both
//!   stages): a = etd1 step; x' = a - c2 (N(a) - N(x)), c2 = Lambda dt phi2(Gamma dt),
//!   phi2(y) = (e^{-y} - 1 + y)/y^2.
//! * `heun`: stochastic Heun on the whole drift -Lambda (E x + N), same noise in
//!   both stages (explicit also in the harmonic part: stable for Gamma dt < 2).
//! * `mala`: the etd1 step as a proposal, accepted with the Metropolis–Hastings
//!   ratio of the exact target exp(-(H_harm + V)/kT): unbiased at any dt.
//! * `hmc`: hybrid Monte Carlo with mass = harmonic stiffness per mode (Fourier
//!   acceleration: every harmonic frequency is 1), the harmonic flow exact (a
//!   rotation) and the nonlinear kicks split around it; `hmc_steps` steps of dt.
//!
//! A constant extra force on the twin of the response observer is applied as a
//! shift (see [`Integrator::advance_shifted`]): y = x - x_f follows the free
//! harmonic dynamics with N evaluated at y + x_f, which is the forced dynamics
//! exactly, nonlinear force included.

use super::{BlockOps, Fields, Gap, Integrator};
use crate::grid::ModeSet;
use crate::noise::Noise;
use num_complex::Complex64;
use std::sync::{Arc, Mutex};

/// A model's nonlinear force: a factory of per-replica workspaces.
pub trait NonlinearForce: Send + Sync {
    /// Scratch buffers and FFT plans for one replica (allocated once, reused).
    fn workspace(&self) -> Box<dyn ForceWork>;
    /// Lines for `flicker check`.
    fn describe(&self) -> Vec<String>;
    /// Real 2D n x n FFTs per evaluation: the unit of `flicker check`'s cost
    /// estimate.
    fn ffts_per_eval(&self) -> usize;
    /// Ascending runs of packed modes outside which N(x) is exactly +0 for
    /// every component and every x, if the force has such a support (etd2's
    /// correction then skips the modes outside: x - 0 c = x, the same bits).
    fn support(&self) -> Option<Vec<std::ops::Range<usize>>> {
        None
    }
}

/// A per-replica force evaluator.
pub trait ForceWork: Send {
    /// out <- N(x) for every component and packed mode. Returns the nonlinear
    /// energy V(x) when `energy` is true (else any value).
    fn eval(&mut self, x: &Fields, out: &mut Fields, energy: bool) -> f64;
    /// As [`Self::eval`], but writes `out` only on [`NonlinearForce::support`]:
    /// the caller guarantees that `out` is +0 outside it (a buffer zeroed once
    /// and written since only by this method). Saves clearing the buffer,
    /// which at n = 256 is a megabyte of writes per evaluation.
    fn eval_on_support(&mut self, x: &Fields, out: &mut Fields, energy: bool) -> f64 {
        self.eval(x, out, energy)
    }
    /// out <- N(x) for the components `comps` (with the same bits as
    /// [`Self::eval`]); the other components of `out` are left unspecified.
    /// For a force that can skip work when some components are not wanted
    /// (the tethered phonons given h: 5 FFTs instead of 10).
    fn eval_components(&mut self, x: &Fields, out: &mut Fields, comps: &[usize]) {
        let _ = comps;
        self.eval(x, out, false);
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NlScheme {
    Etd1,
    Etd2,
    Heun,
    Mala,
    Hmc { steps: u64 },
}

impl NlScheme {
    pub fn name(self) -> &'static str {
        match self {
            NlScheme::Etd1 => "etd1",
            NlScheme::Etd2 => "etd2",
            NlScheme::Heun => "heun",
            NlScheme::Mala => "mala",
            NlScheme::Hmc { .. } => "hmc",
        }
    }
    pub fn monte_carlo(self) -> bool {
        matches!(self, NlScheme::Mala | NlScheme::Hmc { .. })
    }
}

/// Per component (1x1 blocks only), per packed mode.
struct Coeffs {
    comp: usize,
    /// e^{-Gamma dt}
    d: Vec<f64>,
    /// Exact OU noise amplitude per real normal (1/sqrt 2 split included).
    b: Vec<f64>,
    /// (1 - D)/E
    c1: Vec<f64>,
    /// Lambda dt phi2(Gamma dt)
    c2: Vec<f64>,
    /// Harmonic energy E(q).
    e: Vec<f64>,
    /// Lambda dt (Heun drift factor) and the Heun noise sqrt(2 kT A Lambda dt) * split.
    lam_dt: Vec<f64>,
    g: Vec<f64>,
    /// Equilibrium amplitude per real normal: split * sqrt(A kT / E) (HMC momenta).
    s_eq: Vec<f64>,
}

/// Fields integrated out of the sampled energy (the tethered phonons): Gaussian
/// given the stepped ones, with mean -N_c(x)/E_c from the full force (linear in
/// them, so its value does not depend on theirs) and the harmonic variance.
/// They are drawn exactly after every `advance`, i.e. at every observation.
pub struct Slaved {
    force: Arc<dyn NonlinearForce>,
    /// Per slaved component: (component, E per mode, equilibrium amplitude per real normal).
    comps: Vec<(usize, Vec<f64>, Vec<f64>)>,
    /// The slaved components (the force is needed on these alone).
    ids: Vec<usize>,
}

impl Slaved {
    pub fn new(force: Arc<dyn NonlinearForce>, ops: &[BlockOps], ms: &ModeSet, kt: f64) -> Self {
        let comps = ops
            .iter()
            .map(|op| {
                assert_eq!(op.energy.dim, 1, "slaved fields are 1x1 blocks");
                let e = op.energy.data.clone();
                let s = (0..ms.len())
                    .map(|m| {
                        let split = if ms.is_real(m) {
                            1.0
                        } else {
                            std::f64::consts::FRAC_1_SQRT_2
                        };
                        split * (ms.area * kt / e[m]).sqrt()
                    })
                    .collect();
                (op.comps[0], e, s)
            })
            .collect::<Vec<_>>();
        let ids = comps.iter().map(|c| c.0).collect();
        Slaved { force, comps, ids }
    }
}

struct SlavedWork {
    force: Box<dyn ForceWork>,
    n: Fields,
    z: Vec<f64>,
}

struct Work {
    force: Box<dyn ForceWork>,
    slaved: Option<SlavedWork>,
    n0: Fields,
    n1: Fields,
    x0: Fields,
    xe: Fields,
    v: Fields,
    z: Vec<f64>,
}

pub struct NonlinearIntegrator {
    scheme: NlScheme,
    force: Arc<dyn NonlinearForce>,
    coeffs: Vec<Coeffs>,
    comps: usize,
    modes: usize,
    n_complex: usize,
    area: f64,
    kt: f64,
    dt: f64,
    slaved: Option<Slaved>,
    /// [`NonlinearForce::support`], or all modes.
    support: Vec<std::ops::Range<usize>>,
    /// Where etd1's map reads N and c1: the support when the map's streams
    /// outgrow the cache, else all modes (see [`Self::etd1_draw`]).
    map_runs: Vec<std::ops::Range<usize>>,
    pool: Mutex<Vec<Work>>,
}

/// Above this many bytes of etd1 map streams (x, N, D, c1, B) the map skips
/// N and c1 off the force's support. Measured (A/B, on-CPU, medians of 10 – 20
/// interleaved runs): etd1 / its FFTs 1.575 -> 1.50 at n = 256 (7 MB), a wash
/// at n = 128 (1.8 MB), 1.41 -> 1.50 at n = 32 (0.1 MB).
const MAP_SPLIT_BYTES: usize = 2 << 20;

/// phi2(y) = (e^{-y} - 1 + y)/y^2, by its series for small y.
fn phi2(y: f64) -> f64 {
    if y < 1e-3 {
        0.5 - y / 6.0 + y * y / 24.0
    } else {
        ((-y).exp_m1() + y) / (y * y)
    }
}

/// (1 - e^{-y})/y.
fn phi1(y: f64) -> f64 {
    if y < 1e-8 {
        1.0 - 0.5 * y
    } else {
        -(-y).exp_m1() / y
    }
}

impl NonlinearIntegrator {
    pub fn new(
        scheme: NlScheme,
        force: Arc<dyn NonlinearForce>,
        ops: &[BlockOps],
        ms: &ModeSet,
        kt: f64,
        dt: f64,
    ) -> Self {
        let comps = ops.iter().map(|o| o.comps.len()).sum();
        let coeffs = ops
            .iter()
            .map(|op| {
                assert_eq!(op.energy.dim, 1, "nonlinear integrators take 1x1 blocks");
                let n = ms.len();
                let mut c = Coeffs {
                    comp: op.comps[0],
                    d: vec![0.0; n],
                    b: vec![0.0; n],
                    c1: vec![0.0; n],
                    c2: vec![0.0; n],
                    e: vec![0.0; n],
                    lam_dt: vec![0.0; n],
                    g: vec![0.0; n],
                    s_eq: vec![0.0; n],
                };
                for m in 0..n {
                    let split = if ms.is_real(m) {
                        1.0
                    } else {
                        std::f64::consts::FRAC_1_SQRT_2
                    };
                    let e = op.energy.data[m];
                    let lam = op.mobility.data[m];
                    let y = lam * e * dt;
                    c.e[m] = e;
                    c.d[m] = (-y).exp();
                    c.b[m] = split * (ms.area * kt / e * -(-2.0 * y).exp_m1()).sqrt();
                    c.c1[m] = lam * dt * phi1(y);
                    c.c2[m] = lam * dt * phi2(y);
                    c.lam_dt[m] = lam * dt;
                    c.g[m] = split * (2.0 * kt * ms.area * lam * dt).sqrt();
                    c.s_eq[m] = split * (ms.area * kt / e).sqrt();
                }
                c
            })
            .collect();
        let support = force
            .support()
            .unwrap_or_else(|| std::iter::once(0..ms.len()).collect());
        // x, N, D, c1, B: 72 bytes per mode and component.
        let map_runs = if 72 * comps * ms.len() > MAP_SPLIT_BYTES {
            support.clone()
        } else {
            std::iter::once(0..ms.len()).collect()
        };
        NonlinearIntegrator {
            scheme,
            force,
            coeffs,
            comps,
            modes: ms.len(),
            n_complex: ms.n_complex,
            area: ms.area,
            kt,
            dt,
            slaved: None,
            support,
            map_runs,
            pool: Mutex::new(Vec::new()),
        }
    }

    /// Step only the components of `ops` and draw the `slaved` ones at every
    /// observation from their exact conditional law.
    pub fn with_slaved(mut self, slaved: Slaved) -> Self {
        self.slaved = Some(slaved);
        self
    }

    /// x_c <- -N_c(x)/E_c + sqrt(A kT/E_c) z for every slaved component c.
    fn draw_slaved(&self, x: &mut Fields, w: &mut SlavedWork, noise: &mut Noise) {
        let Some(sl) = &self.slaved else { return };
        w.force.eval_components(x, &mut w.n, &sl.ids);
        noise.fill(&mut w.z);
        let mut k = 0;
        for (c, e, s) in &sl.comps {
            let (f, nf) = (&mut x.c[*c], &w.n.c[*c]);
            for m in 0..self.modes {
                let mean = -nf[m] / e[m];
                f[m] = if m < self.n_complex {
                    k += 2;
                    mean + Complex64::new(s[m] * w.z[k - 2], s[m] * w.z[k - 1])
                } else {
                    k += 1;
                    Complex64::new(mean.re + s[m] * w.z[k - 1], 0.0)
                };
            }
        }
    }

    pub fn scheme(&self) -> NlScheme {
        self.scheme
    }

    fn work(&self) -> Work {
        if let Some(w) = self.pool.lock().unwrap().pop() {
            return w;
        }
        let f = || Fields::zeros(self.comps, self.modes);
        Work {
            force: self.force.workspace(),
            slaved: self.slaved.as_ref().map(|sl| {
                let all = self.comps + sl.comps.len();
                SlavedWork {
                    force: sl.force.workspace(),
                    n: Fields::zeros(all, self.modes),
                    z: vec![
                        0.0;
                        sl.comps.len() * (2 * self.n_complex + (self.modes - self.n_complex))
                    ],
                }
            }),
            n0: f(),
            n1: f(),
            x0: f(),
            xe: f(),
            v: f(),
            z: vec![0.0; self.normals()],
        }
    }

    /// Real normals per step: 2 per complex mode, 1 per real mode, per component.
    fn normals(&self) -> usize {
        self.comps * (2 * self.n_complex + (self.modes - self.n_complex))
    }

    /// Harmonic energy (1/2A) sum_q E |x_q|^2 over the full plane.
    fn harmonic(&self, x: &Fields) -> f64 {
        let mut s = 0.0;
        for c in &self.coeffs {
            for (m, (z, e)) in x.c[c.comp].iter().zip(&c.e).enumerate() {
                let w = if m < self.n_complex { 2.0 } else { 1.0 };
                s += w * e * z.norm_sqr();
            }
        }
        s / (2.0 * self.area)
    }

    /// N at x (+ offset), into `out` (a `Work` buffer: +0 off the support).
    fn eval(
        force: &mut dyn ForceWork,
        x: &Fields,
        offset: Option<&Fields>,
        xe: &mut Fields,
        out: &mut Fields,
        energy: bool,
    ) -> f64 {
        match offset {
            None => force.eval_on_support(x, out, energy),
            Some(o) => {
                for ((e, a), b) in xe.c.iter_mut().zip(&x.c).zip(&o.c) {
                    for ((e, a), b) in e.iter_mut().zip(a).zip(b) {
                        *e = a + b;
                    }
                }
                force.eval_on_support(xe, out, energy)
            }
        }
    }

    /// x <- D x - c1 N + B z (the etd1 map with the normals in `z`).
    fn etd1_map(&self, x: &mut Fields, n: &Fields, z: &[f64]) {
        let mut k = 0;
        for c in &self.coeffs {
            let f = &mut x.c[c.comp];
            let nf = &n.c[c.comp];
            for m in 0..self.modes {
                let (zr, zi) = if m < self.n_complex {
                    k += 2;
                    (z[k - 2], z[k - 1])
                } else {
                    k += 1;
                    (z[k - 1], 0.0)
                };
                let v = f[m] * c.d[m] - nf[m] * c.c1[m] + Complex64::new(c.b[m] * zr, c.b[m] * zi);
                f[m] = if m < self.n_complex {
                    v
                } else {
                    Complex64::new(v.re, 0.0)
                };
            }
        }
    }

    /// The etd1 map with its normals drawn as they are used, in slices that stay
    /// in L1 (the linear engine's streaming, [`super::apply_affine`]): the same
    /// numbers, in the same stream order, as `noise.fill(z)` then
    /// [`Self::etd1_map`], without the 3n^2 buffer or the per-mode branches.
    ///
    ///
    /// Off the force's support N = +0 and c1 >= 0, so x d - N c1 = x d exactly:
    /// there the map may skip reading N and c1 (x' = D x + B z, the same bits).
    /// It does when its streams outgrow the cache ([`MAP_SPLIT_BYTES`]): at
    /// n = 256 that is two thirds of the modes and 24 of 72 bytes each, while
    /// at n = 32 (runs of ~10 modes, all in L2) the split loop costs more.
    fn etd1_draw(&self, x: &mut Fields, n: &Fields, noise: &mut Noise) {
        let nc = self.n_complex;
        let sup = &self.map_runs;
        for c in &self.coeffs {
            let (fc, fr) = x.c[c.comp].split_at_mut(nc);
            let (nfc, nfr) = n.c[c.comp].split_at(nc);
            let (mut k, mut ri) = (0, 0);
            noise.stream(
                2 * nc,
                2 * super::CHUNK,
                #[inline(always)]
                |zn| {
                    let end = k + zn.len() / 2;
                    let mut m = k;
                    while m < end {
                        while ri < sup.len() && sup[ri].end <= m {
                            ri += 1;
                        }
                        let (inside, stop) = match sup.get(ri) {
                            Some(r) if r.start <= m => (true, r.end.min(end)),
                            Some(r) => (false, r.start.min(end)),
                            None => (false, end),
                        };
                        let (r, zs) = (m..stop, &zn[2 * (m - k)..2 * (stop - k)]);
                        if inside {
                            super::forced_affine_1x1(
                                &mut fc[r.clone()],
                                &nfc[r.clone()],
                                &c.d[r.clone()],
                                &c.c1[r.clone()],
                                &c.b[r],
                                zs,
                            );
                        } else {
                            super::affine_1x1(
                                &mut fc[r.clone()],
                                &c.d[r.clone()],
                                &c.b[r],
                                zs,
                                false,
                            );
                        }
                        m = stop;
                    }
                    k = end;
                },
            );
            for (i, (z, nv)) in fr.iter_mut().zip(nfr).enumerate() {
                let m = nc + i;
                let re = z.re * c.d[m] - nv.re * c.c1[m] + c.b[m] * noise.normal();
                *z = Complex64::new(re, 0.0);
            }
        }
    }

    /// One step; true when a Monte Carlo move was accepted (always for a dynamics).
    fn step(
        &self,
        x: &mut Fields,
        w: &mut Work,
        noise: &mut Noise,
        offset: Option<&Fields>,
    ) -> bool {
        let Work {
            force,
            slaved: _,
            n0,
            n1,
            x0,
            xe,
            v,
            z,
        } = w;
        let force = force.as_mut();
        match self.scheme {
            NlScheme::Etd1 => {
                Self::eval(force, x, offset, xe, n0, false);
                self.etd1_draw(x, n0, noise);
            }
            NlScheme::Etd2 => {
                Self::eval(force, x, offset, xe, n0, false);
                self.etd1_draw(x, n0, noise);
                Self::eval(force, x, offset, xe, n1, false);
                // Only on the force's support: elsewhere N(a) - N(x) = 0.
                for c in &self.coeffs {
                    let (f, a, b) = (&mut x.c[c.comp], &n0.c[c.comp], &n1.c[c.comp]);
                    for r in &self.support {
                        for (((f, a), b), c2) in f[r.clone()]
                            .iter_mut()
                            .zip(&a[r.clone()])
                            .zip(&b[r.clone()])
                            .zip(&c.c2[r.clone()])
                        {
                            *f -= (b - a) * c2;
                        }
                    }
                }
            }
            NlScheme::Heun => {
                Self::eval(force, x, offset, xe, n0, false);
                noise.fill(z);
                // x0 <- x; x <- predictor
                let mut k = 0;
                for c in &self.coeffs {
                    let (f, f0, nf) = (&mut x.c[c.comp], &mut x0.c[c.comp], &n0.c[c.comp]);
                    for m in 0..self.modes {
                        let eta = if m < self.n_complex {
                            k += 2;
                            Complex64::new(c.g[m] * z[k - 2], c.g[m] * z[k - 1])
                        } else {
                            k += 1;
                            Complex64::new(c.g[m] * z[k - 1], 0.0)
                        };
                        f0[m] = f[m];
                        let drift = -(f[m] * c.e[m] + nf[m]) * c.lam_dt[m];
                        f[m] += drift + eta;
                        // v keeps the stage-one drift for the corrector.
                        v.c[c.comp][m] = drift;
                    }
                }
                Self::eval(force, x, offset, xe, n1, false);
                for c in &self.coeffs {
                    let (f, f0, nf, st) =
                        (&mut x.c[c.comp], &x0.c[c.comp], &n1.c[c.comp], &v.c[c.comp]);
                    for m in 0..self.modes {
                        let drift1 = -(f[m] * c.e[m] + nf[m]) * c.lam_dt[m];
                        let drift0 = st[m];
                        // The predictor is x0 + drift0 + eta: its eta is reused.
                        let eta = f[m] - f0[m] - drift0;
                        let mut y = f0[m] + 0.5 * (drift0 + drift1) + eta;
                        if m >= self.n_complex {
                            y.im = 0.0;
                        }
                        f[m] = y;
                    }
                }
            }
            NlScheme::Mala => {
                let u0 = self.harmonic(x) + force.eval_on_support(x, n0, true);
                for (a, b) in x0.c.iter_mut().zip(&x.c) {
                    a.copy_from_slice(b);
                }
                noise.fill(z);
                let uni =
                    0.5 * crate::noise::special::erfc(-noise.normal() / std::f64::consts::SQRT_2);
                self.etd1_map(x, n0, z);
                let u1 = self.harmonic(x) + force.eval_on_support(x, n1, true);
                // log q(x'|x) = -|z|^2/2; the reverse move needs
                // z' = (x - D x' + c1 N(x'))/B.
                let fwd: f64 = -0.5 * z.iter().map(|v| v * v).sum::<f64>();
                let mut rev = 0.0;
                for c in &self.coeffs {
                    let (f, f0, nf) = (&x.c[c.comp], &x0.c[c.comp], &n1.c[c.comp]);
                    for m in 0..self.modes {
                        let r = (f0[m] - f[m] * c.d[m] + nf[m] * c.c1[m]) / c.b[m];
                        rev -= 0.5
                            * if m < self.n_complex {
                                r.norm_sqr()
                            } else {
                                r.re * r.re
                            };
                    }
                }
                let log_a = -(u1 - u0) / self.kt + rev - fwd;
                let accept = uni.ln() < log_a;
                if !accept {
                    for (a, b) in x.c.iter_mut().zip(&x0.c) {
                        a.copy_from_slice(b);
                    }
                }
                return accept;
            }
            NlScheme::Hmc { steps } => {
                for (a, b) in x0.c.iter_mut().zip(&x.c) {
                    a.copy_from_slice(b);
                }
                // Momenta as velocities v = p/M, drawn from the harmonic equilibrium.
                noise.fill(z);
                let uni =
                    0.5 * crate::noise::special::erfc(-noise.normal() / std::f64::consts::SQRT_2);
                let mut k = 0;
                for c in &self.coeffs {
                    for (m, f) in v.c[c.comp].iter_mut().enumerate() {
                        *f = if m < self.n_complex {
                            k += 2;
                            Complex64::new(c.s_eq[m] * z[k - 2], c.s_eq[m] * z[k - 1])
                        } else {
                            k += 1;
                            Complex64::new(c.s_eq[m] * z[k - 1], 0.0)
                        };
                    }
                }
                let h0 = self.harmonic(x) + self.harmonic(v) + force.eval_on_support(x, n0, true);
                let (s, co) = self.dt.sin_cos();
                let half = 0.5 * self.dt;
                let mut vnl = 0.0;
                for _ in 0..steps {
                    kick(&self.coeffs, v, n0, half, self.modes);
                    for c in &self.coeffs {
                        let (f, g) = (&mut x.c[c.comp], &mut v.c[c.comp]);
                        for m in 0..self.modes {
                            let (a, b) = (f[m], g[m]);
                            f[m] = a * co + b * s;
                            g[m] = b * co - a * s;
                        }
                    }
                    vnl = force.eval_on_support(x, n0, true);
                    kick(&self.coeffs, v, n0, half, self.modes);
                }
                let h1 = self.harmonic(x) + self.harmonic(v) + vnl;
                let log_a = -(h1 - h0) / self.kt;
                let accept = uni.ln() < log_a;
                if !accept {
                    for (a, b) in x.c.iter_mut().zip(&x0.c) {
                        a.copy_from_slice(b);
                    }
                }
                return accept;
            }
        }
        true
    }

    /// `k` steps; returns the accepted moves.
    fn run(&self, x: &mut Fields, gap: Gap, noise: &mut Noise, offset: Option<&Fields>) -> u64 {
        let Gap::Steps(k) = gap else {
            panic!("nonlinear integrators step every dt: no independent draws");
        };
        let mut w = self.work();
        let mut accepted = 0;
        for _ in 0..k {
            accepted += u64::from(self.step(x, &mut w, noise, offset));
        }
        if let Some(sw) = w.slaved.as_mut() {
            self.draw_slaved(x, sw, noise);
        }
        self.pool.lock().unwrap().push(w);
        accepted
    }
}

/// v <- v - h N/E (a nonlinear kick of HMC in velocity variables: the mass is
/// the harmonic stiffness, so grad V / M = N / E per mode).
fn kick(coeffs: &[Coeffs], v: &mut Fields, n: &Fields, h: f64, modes: usize) {
    for c in coeffs {
        let (g, nf) = (&mut v.c[c.comp], &n.c[c.comp]);
        for m in 0..modes {
            g[m] -= nf[m] * (h / c.e[m]);
        }
    }
}

impl Integrator for NonlinearIntegrator {
    fn name(&self) -> &'static str {
        self.scheme.name()
    }
    /// etd1, etd2 (one draw per step, in `etd1_draw`) and heun (`noise.fill`
    /// of the step's normals) draw component by component in `coeffs` order,
    /// the height first. (The slaved draw after the steps is not a step's.)
    fn height_normals(&self) -> Option<(usize, usize)> {
        let per = 2 * self.n_complex + (self.modes - self.n_complex);
        let stepped = matches!(
            self.scheme,
            NlScheme::Etd1 | NlScheme::Etd2 | NlScheme::Heun
        );
        (stepped && self.coeffs.first().is_some_and(|c| c.comp == 0))
            .then(|| (0, self.normals() - per))
    }
    fn advance(&self, x: &mut Fields, gap: Gap, noise: &mut Noise) {
        self.run(x, gap, noise, None);
    }
    fn advance_counted(&self, x: &mut Fields, gap: Gap, noise: &mut Noise) -> (u64, u64) {
        let accepted = self.run(x, gap, noise, None);
        match (self.scheme.monte_carlo(), gap) {
            (true, Gap::Steps(k)) => (accepted, k),
            _ => (0, 0),
        }
    }
    fn advance_shifted(&self, x: &mut Fields, gap: Gap, noise: &mut Noise, shift: &Fields) {
        assert!(
            !self.scheme.monte_carlo(),
            "Monte Carlo samplers have no forced dynamics"
        );
        for (t, s) in x.c.iter_mut().zip(&shift.c) {
            t.iter_mut().zip(s).for_each(|(a, b)| *a -= b);
        }
        self.run(x, gap, noise, Some(shift));
        for (t, s) in x.c.iter_mut().zip(&shift.c) {
            t.iter_mut().zip(s).for_each(|(a, b)| *a += b);
        }
    }
    fn step_factor(&self, rate: f64) -> f64 {
        match self.scheme {
            NlScheme::Heun => {
                let x = rate * self.dt;
                (1.0 - x + 0.5 * x * x).abs()
            }
            // One trajectory of length L dt rotates a harmonic mode by L dt; the
            // nonlinear coupling keeps the slowest modes correlated beyond that,
            // so the factor is floored at 1/2 (blocks of >= 15 trajectories).
            NlScheme::Hmc { steps } => ((steps as f64 * self.dt).cos().abs()).max(0.5),
            _ => (-rate * self.dt).exp(),
        }
    }
    fn jumps(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::PerMode;
    use crate::model::tethered::TetheredForce;

    /// Three 1x1 blocks (h, u_L, u_T) with Rouse- or Zimm-like rates.
    fn ops(ms: &ModeSet, zimm: bool) -> Vec<BlockOps> {
        (0..3)
            .map(|c| {
                let mut energy = PerMode::new(1, ms.len());
                let mut mobility = PerMode::new(1, ms.len());
                for m in 0..ms.len() {
                    let q = ms.q[m];
                    energy.data[m] = if c == 0 {
                        q.powi(4)
                    } else {
                        (1.0 + c as f64) * q * q
                    };
                    mobility.data[m] = if zimm { 1.0 / (4.0 * q) } else { 1.0 };
                }
                BlockOps {
                    comps: vec![c],
                    energy,
                    mobility,
                    rates: vec![],
                    complex_rates: None,
                }
            })
            .collect()
    }

    /// etd1's streamed map (normals drawn as they are used; N and c1 read
    /// everywhere or only on the force's support) gives the bits of the plain
    /// formula with the normals drawn into a buffer first, step after step,
    /// full and h-only.
    #[test]
    fn streamed_etd1_map_is_the_plain_formula() {
        for (n, zimm, split) in [
            (8usize, false, true),
            (24, true, true),
            (24, true, false),
            (48, false, true),
        ] {
            let ms = ModeSet::new(n, 0.7 * n as f64);
            for force in [
                TetheredForce::new(1.2, 0.8, &ms),
                TetheredForce::new(1.2, 0.8, &ms).effective(),
            ] {
                let force: Arc<dyn NonlinearForce> = Arc::new(force);
                let mut it = NonlinearIntegrator::new(
                    NlScheme::Etd1,
                    force.clone(),
                    &ops(&ms, zimm),
                    &ms,
                    0.3,
                    0.05,
                );
                assert!(it.support.iter().map(|r| r.len()).sum::<usize>() < ms.len());
                assert_eq!(it.map_runs.len(), 1, "small boxes do not split");
                if split {
                    it.map_runs = it.support.clone();
                }
                let mut w = force.workspace();
                let mut x = Fields::zeros(3, ms.len());
                let (mut a, mut b) = (Noise::for_replica(4, 1), Noise::for_replica(4, 1));
                let mut z = vec![0.0; it.normals()];
                a.fill(&mut z);
                it.etd1_map(&mut x, &Fields::zeros(3, ms.len()), &z);
                let mut y = x.clone();
                b.fill(&mut z);
                let mut nf = Fields::zeros(3, ms.len());
                let mut ns = Fields::zeros(3, ms.len());
                for _ in 0..5 {
                    w.eval(&x, &mut nf, false);
                    a.fill(&mut z);
                    it.etd1_map(&mut x, &nf, &z);
                    w.eval_on_support(&y, &mut ns, false);
                    it.etd1_draw(&mut y, &ns, &mut b);
                }
                assert!(x.c[0].iter().any(|v| v.norm() > 0.0));
                for (p, q) in x.c.iter().flatten().zip(y.c.iter().flatten()) {
                    assert_eq!(
                        (p.re.to_bits(), p.im.to_bits()),
                        (q.re.to_bits(), q.im.to_bits())
                    );
                }
            }
        }
    }
}
