//! Plan: what a validated scene requires — fields, integrator and how it steps,
//! observers with their theory — and why. `flicker check` prints it.

use crate::error::{Error, Result};
use crate::grid::{Binning, ModeSet};
use crate::integrate::exact::{AffineMaps, Exact};
use crate::integrate::explicit::{Explicit, Scheme};
use crate::integrate::nonlinear::{NlScheme, NonlinearForce, NonlinearIntegrator, Slaved};
use crate::integrate::slaved::SlavedDraw;
use crate::integrate::{BlockOps, Gap, Integrator, block_ops};
use crate::kinetics::Kinetics;
use crate::model::{self, Model};
use crate::observe::ObserverSpec;
use crate::observe::blocks::SeriesShape;
use crate::observe::correlation::CorrelationSpec;
use crate::observe::spectrum::SpectrumSpec;
use crate::scene::{Bins, Initial, IntegratorKind, Scene};
use std::collections::BTreeSet;
use std::sync::Arc;

/// How the integrator moves between observations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stepping {
    /// Static observables only, exact integrator: every observation is an
    /// independent draw of the equilibrium distribution.
    Independent,
    /// Exact integrator: one exact update from one observation time to the next.
    Jump,
    /// Explicit scheme: every dt.
    EveryDt,
}

impl Stepping {
    pub fn describe(self) -> &'static str {
        match self {
            Stepping::Independent => {
                "independent equilibrium draws (only static observables; the exact update of infinite length)"
            }
            Stepping::Jump => {
                "exact jumps from one observation time to the next (exact for any interval)"
            }
            Stepping::EveryDt => "every dt (an explicit scheme's bias is what it is run for)",
        }
    }
}

/// The range of a mode's thermal variance a plan accepts: the spectra square the
/// samples and their errors square the spectra.
const VARIANCE_RANGE: (f64, f64) = (1e-100, 1e100);

pub struct Plan {
    pub scene: Scene,
    pub model: Box<dyn Model>,
    pub kinetics: Kinetics,
    pub modes: ModeSet,
    pub ops: Vec<BlockOps>,
    pub integrator: Box<dyn Integrator>,
    /// `run.presample`: the HMC chain run from the start draw before the equilibration.
    pub presampler: Option<Box<dyn Integrator>>,
    /// Exact draw of the equilibrium distribution (the start state).
    pub equilibrium: AffineMaps,
    /// Adiabatically eliminated components, drawn at each observation.
    pub slaved: Option<SlavedDraw>,
    /// Per component and mode, 1/(equilibrium variance of x_q) (empty for slaved
    /// components), and the bound on |x_q|^2 / variance past which a run is stopped.
    pub inv_var: Vec<Vec<f64>>,
    pub growth_limit: f64,
    /// Largest stable dt of the scene's explicit scheme (infinite for exact).
    pub dt_limit: f64,
    pub stepping: Stepping,
    pub observers: Vec<Box<dyn ObserverSpec>>,
    /// Slowest and fastest relaxation rates with their packed mode.
    pub slowest: (f64, usize),
    pub stiffest: (f64, usize),
    pub notes: Vec<String>,
}

/// Observation times: the union of the observers' multiples of `every` in 1..=steps.
#[derive(Clone, Debug)]
pub struct Schedule {
    everys: Vec<u64>,
    steps: u64,
    cur: u64,
}

impl Schedule {
    pub fn new(everys: Vec<u64>, steps: u64) -> Self {
        Schedule {
            everys,
            steps,
            cur: 0,
        }
    }
}

impl Iterator for Schedule {
    /// (step, which observers observe there as a bit mask)
    type Item = (u64, u64);
    fn next(&mut self) -> Option<(u64, u64)> {
        let next = self.everys.iter().map(|&e| (self.cur / e + 1) * e).min()?;
        if next > self.steps {
            return None;
        }
        self.cur = next;
        let mask = self
            .everys
            .iter()
            .enumerate()
            .filter(|(_, e)| next % **e == 0)
            .fold(0u64, |m, (i, _)| m | (1 << i));
        Some((next, mask))
    }
}

/// A scheme that steps the height alone (ops[0]) with the force `f` and draws
/// the phonons (ops[1..]) exactly given h with the full force `full`.
fn height_only(
    sch: NlScheme,
    f: Arc<dyn NonlinearForce>,
    full: Arc<dyn NonlinearForce>,
    ops: &[BlockOps],
    ms: &ModeSet,
    kt: f64,
    dt: f64,
) -> NonlinearIntegrator {
    NonlinearIntegrator::new(sch, f, &ops[..1], ms, kt, dt).with_slaved(Slaved::new(
        full,
        &ops[1..],
        ms,
        kt,
    ))
}

/// The `run.presample` chain: the scene's sheet sampled by Fourier-accelerated
/// HMC on h alone (phonons drawn exactly given h after each advance), the
/// statics sampler, so the Langevin run starts in the nonlinear equilibrium
/// instead of relaxing its slowest modes from the harmonic draw.
fn presampler(scene: &Scene, ms: &ModeSet) -> Result<(Box<dyn Integrator>, String)> {
    let mut s = scene.clone();
    s.dynamics.integrator = IntegratorKind::Hmc;
    s.dynamics.dt = scene.run.presample_dt;
    s.dynamics.hmc_steps = scene.run.presample_steps;
    s.dynamics.phonons_integrated = true;
    let model = model::from_scene(&s);
    let ops = block_ops(model.as_ref(), &Kinetics::from_scene(&s.dynamics), ms)
        .map_err(|e| Error::input(format!("{}: run.presample: {e}", scene.file)))?;
    let (Some(f), Some(full)) = (model.nonlinear(ms), model.slaved_given_height(ms)) else {
        unreachable!("scene validation allows run.presample only for the tethered model")
    };
    let kt = model.kt();
    let hmc = NlScheme::Hmc {
        steps: s.dynamics.hmc_steps,
    };
    let p = height_only(hmc, f, full, &ops, ms, kt, s.dynamics.dt);
    let note = format!(
        "start: the flat sheet, then {} hmc trajectories of {} x dt = {:.4e} (Fourier-accelerated, h alone, u drawn given h; exact at any step: tune the step by the acceptance of a statics run with dynamics.integrator = \"hmc\" and run.initial = \"flat\"), then the equilibration (run.initial is not used)",
        scene.run.presample, s.dynamics.hmc_steps, s.dynamics.dt
    );
    Ok((Box::new(p), note))
}

fn bins_doc(b: Bins, ms: &ModeSet) -> String {
    match b {
        Bins::Distinct => "one bin per distinct |q| of the grid".into(),
        Bins::Shells(k) => format!(
            "{k} equal-width shells in |q| on (0, {:.4e}], empty shells dropped",
            ms.q_corner()
        ),
    }
}

impl Plan {
    pub fn new(scene: Scene) -> Result<Plan> {
        let model = model::from_scene(&scene);
        let kinetics = Kinetics::from_scene(&scene.dynamics);
        // Memory first: nothing large is allocated before the scene is known to fit.
        let mem = memory_estimate(
            &scene,
            model.components().len(),
            rayon::current_num_threads(),
        );
        let avail = available_memory();
        if mem as f64 > 0.8 * avail as f64 {
            return Err(Error::input(format!(
                "{}: box.n = {} needs about {:.1} GiB (fields, coefficients, correlation history), more than 80% of this machine's {:.1} GiB: lower box.n or the observers' max_lag",
                scene.file,
                scene.box_.n,
                mem as f64 / 2f64.powi(30),
                avail as f64 / 2f64.powi(30)
            )));
        }
        let budget = MemoryBudget {
            base: mem,
            avail,
            in_flight: replicas_in_flight(&scene, rayon::current_num_threads()),
        };
        let ms = ModeSet::new(scene.box_.n, scene.box_.length);
        let ops = block_ops(model.as_ref(), &kinetics, &ms).map_err(|e| {
            Error::input(format!(
                "{}: {e}: membrane.kappa, membrane.tension, box.length and dynamics.viscosity/friction together leave floating-point range",
                scene.file
            ))
        })?;
        let kt = model.kt();
        let dt = scene.dynamics.dt;
        let mut inv_var = vec![Vec::new(); model.components().len()];
        for op in &ops {
            let dim = op.energy.dim;
            for (i, &c) in op.comps.iter().enumerate() {
                inv_var[c] = (0..ms.len())
                    .map(|m| {
                        let s = op
                            .energy
                            .get(m)
                            .spd_inverse()
                            .expect("checked in block_ops");
                        1.0 / (kt * ms.area * s.a[i][i])
                    })
                    .collect();
            }
            debug_assert!(dim == op.comps.len());
        }
        // Spectra square the samples and their errors square the spectra: every
        // mode's thermal variance must leave room for both.
        for (c, iv) in inv_var.iter().enumerate() {
            if let Some(m) = iv
                .iter()
                .position(|&x| !(VARIANCE_RANGE.0..=VARIANCE_RANGE.1).contains(&(1.0 / x)))
            {
                return Err(Error::input(format!(
                    "{}: the thermal variance of {} at k = {:?} (|q| = {:.4e}) is {:.3e}, outside [{:e}, {:e}]: its squares would leave floating-point range; choose units in which membrane.kT, membrane.kappa and box.length are nearer 1",
                    scene.file,
                    model.components()[c],
                    ms.k[m],
                    ms.q[m],
                    1.0 / iv[m],
                    VARIANCE_RANGE.0,
                    VARIANCE_RANGE.1
                )));
            }
        }
        let (mut slowest, mut stiffest) = ((f64::INFINITY, 0), (0.0, 0));
        for op in &ops {
            let dim = op.energy.dim;
            for m in 0..ms.len() {
                let r = &op.rates[m * dim..(m + 1) * dim];
                if r[0] < slowest.0 {
                    slowest = (r[0], m);
                }
                if r[dim - 1] > stiffest.0 {
                    stiffest = (r[dim - 1], m);
                }
            }
        }
        let mut notes = Vec::new();
        let dynamic = scene.observe.dynamic();
        let kind = scene.dynamics.integrator;
        let nonlinear = model.nonlinear(&ms);
        let stepping = match kind {
            IntegratorKind::Exact if dynamic => Stepping::Jump,
            IntegratorKind::Exact => Stepping::Independent,
            _ => Stepping::EveryDt,
        };
        if let Some(f) = &nonlinear {
            notes.extend(f.describe());
        }
        let dt_max = explicit_dt_max(&ops, kind, stiffest.0);
        if kind.is_explicit() {
            let x = stiffest.0 * dt;
            if dt >= dt_max && !scene.dynamics.allow_unstable {
                return Err(Error::input(format!(
                    "{}: dynamics.dt = {dt:e} is beyond the stability limit of {}: the stiffest mode k = {:?} (|q| = {:.4e}) has rate*dt = {x:.4e}; the largest stable dt is {dt_max:.6e} (or use integrator = \"{}\", or set dynamics.allow_unstable = true to see it blow up)",
                    scene.file,
                    kind.name(),
                    ms.k[stiffest.1],
                    ms.q[stiffest.1],
                    // The exponential integrators are exact for the harmonic part.
                    if nonlinear.is_some() { "etd2" } else { "exact" }
                )));
            }
            if dt >= dt_max {
                notes.push(format!(
                    "dynamics.allow_unstable = true: dt = {dt:.3e} >= the stability limit {dt_max:.3e}, this run will blow up"
                ));
            }
        }
        let mut gaps = BTreeSet::new();
        let everys = observer_everys(&scene);
        if stepping == Stepping::Jump {
            let mut prev = 0;
            // The gap pattern repeats with the least common multiple of the cadences.
            let horizon = everys
                .iter()
                .fold(1u64, |l, &e| lcm_capped(l, e, 1 << 20))
                .saturating_mul(2)
                .min(scene.run.steps);
            for (t, _) in Schedule::new(everys.clone(), horizon) {
                gaps.insert(Gap::Steps(t - prev));
                prev = t;
            }
            if scene.run.equilibration > 0 {
                gaps.insert(Gap::Steps(scene.run.equilibration));
            }
        }
        let gaps: Vec<Gap> = gaps.into_iter().collect();
        let nl_scheme = match kind {
            IntegratorKind::Etd1 => Some(NlScheme::Etd1),
            IntegratorKind::Etd2 => Some(NlScheme::Etd2),
            IntegratorKind::Heun if nonlinear.is_some() => Some(NlScheme::Heun),
            IntegratorKind::Mala => Some(NlScheme::Mala),
            IntegratorKind::Hmc => Some(NlScheme::Hmc {
                steps: scene.dynamics.hmc_steps,
            }),
            _ => None,
        };
        let integrator: Box<dyn Integrator> = match (nl_scheme, &nonlinear) {
            (Some(sch), Some(f)) => match model.slaved_given_height(&ms) {
                // Phonons integrated out: step the height alone, draw u given h.
                Some(full) => Box::new(height_only(sch, f.clone(), full, &ops, &ms, kt, dt)),
                None => Box::new(NonlinearIntegrator::new(sch, f.clone(), &ops, &ms, kt, dt)),
            },
            (Some(sch), None) => {
                unreachable!(
                    "scene validation allows {} only for nonlinear models",
                    sch.name()
                )
            }
            (None, Some(_)) => unreachable!("scene validation allows only nonlinear schemes here"),
            (None, None) => match kind {
                IntegratorKind::Exact => {
                    Box::new(Exact::new(ops.clone(), ms.clone(), kt, dt, &gaps))
                }
                IntegratorKind::EulerMaruyama => {
                    Box::new(Explicit::new(Scheme::EulerMaruyama, &ops, &ms, kt, dt))
                }
                IntegratorKind::Heun => Box::new(Explicit::new(Scheme::Heun, &ops, &ms, kt, dt)),
                _ => unreachable!("nonlinear schemes handled above"),
            },
        };
        let presampler = if scene.run.presample > 0 {
            let (p, note) = presampler(&scene, &ms)?;
            notes.push(note);
            Some(p)
        } else {
            None
        };
        let equilibrium = AffineMaps::exact(&ops, &ms, kt, f64::INFINITY);
        if scene.run.initial == Initial::Flat && stepping == Stepping::Independent {
            notes.push("run.initial = \"flat\" has no effect: static samples are independent equilibrium draws".into());
        }
        if scene.run.equilibration > 0 && stepping == Stepping::Independent {
            notes.push(
                "run.equilibration is skipped: static samples are independent equilibrium draws"
                    .into(),
            );
        }
        if scene.run.initial == Initial::Flat && stepping != Stepping::Independent {
            let need = 5.0 / slowest.0;
            let have = scene.run.equilibration as f64 * dt;
            if have < need {
                notes.push(format!(
                    "run.initial = \"flat\" with equilibration time {have:.3e} < 5/slowest rate = {need:.3e}: early samples are not in equilibrium"
                ));
            }
        }

        // Per-observation amplitude factor of each mode's slowest eigen-rate: sets block lengths.
        let slow_rate: Vec<f64> = (0..ms.len())
            .map(|m| {
                ops.iter()
                    .map(|o| o.rates[m * o.energy.dim])
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let factor_for = |every: u64| {
            let integ = integrator.as_ref();
            let slow = &slow_rate;
            move |m: usize| -> f64 {
                if stepping == Stepping::Independent {
                    return 0.0;
                }
                integ.step_factor(slow[m]).powf(every as f64)
            }
        };
        // Lambda(q) of a one-component block (tethered: h, u_L, u_T), as evolved.
        let mobility_of = |b: usize| {
            let (m, kin) = (model.as_ref(), &kinetics);
            move |q: f64| m.mobility(b, q, 0.0, kin).get(0, 0)
        };
        let c = 0usize; // the height: every model's first component
        let cname = model.components()[c];
        let mut observers: Vec<Box<dyn ObserverSpec>> = Vec::new();
        let two_sheet = scene.membrane.two_sheet.is_some();
        if two_sheet {
            // Block lengths from each mode's own block: a slow thickness must not
            // stretch the blocks of a fast centre.
            let integ = integrator.as_ref();
            let factor = |block: usize, every: u64| {
                let op = &ops[block];
                let dim = op.energy.dim;
                move |m: usize| -> f64 {
                    if stepping == Stepping::Independent {
                        return 0.0;
                    }
                    integ.step_factor(op.rates[m * dim]).powf(every as f64)
                }
            };
            observers.extend(two_sheet_observers(
                &scene,
                model.as_ref(),
                &kinetics,
                &ms,
                &factor,
                &budget,
            )?);
            if let Some(fl) = &scene.observe.flicker {
                let m = model.as_ref();
                // Segments decorrelate with the modes that fluctuate within one: modes
                // slower than the lowest frequency 2 pi/(N Delta) leak only a linear
                // trend (relative size sqrt(rate N Delta)), so they do not set blocks.
                let f = factor(0, fl.every);
                let w1 = 2.0 * std::f64::consts::PI / (fl.segment as f64 * fl.every as f64 * dt);
                let slowest_factor = (0..ms.len())
                    .filter(|&k| ops[0].rates[k * ops[0].energy.dim] >= w1)
                    .map(&f)
                    .fold(0.0, f64::max);
                observers.push(Box::new(crate::observe::flicker::FlickerSpec::new(
                    c,
                    cname,
                    fl.every,
                    fl.segment as usize,
                    dt,
                    &ms,
                    |k, t| m.correlation_theory(c, c, ms.q[k], t, &kinetics),
                    (fl.fit_omega_min, fl.fit_omega_max),
                    slowest_factor,
                    scene.run.steps / fl.every,
                )));
            }
        }
        if let Some(sp) = scene.observe.spectrum.as_ref().filter(|_| !two_sheet) {
            let bins = Binning::new(&ms, sp.bins);
            let n_obs = scene.run.steps / sp.every;
            let m = model.as_ref();
            let th = |comp: usize, k: usize| m.spectrum_theory(comp, ms.q[k]);
            let mut channels = m.spectra();
            // `observe.spectrum.director` switches the director model's extra channels.
            if !sp.director && scene.membrane.model == crate::scene::ModelKind::Director {
                channels.truncate(1);
            }
            let kappa_r = m.height_self_energy(&ms, 0).map(|_| {
                let doc = if ms.n <= 96 {
                    "lattice sum of the discrete model (first order in kT, docs/tethered.md)"
                } else {
                    "continuum kappa + 3 kT Y/(16 pi kappa q^2) inside the nonlinear disc"
                };
                crate::observe::spectrum::KappaR::new(
                    &bins,
                    &ms,
                    kt,
                    |k| ops[0].energy.data[k],
                    |k| m.height_self_energy(&ms, k).unwrap_or(0.0),
                    doc.into(),
                )
            });
            let mut spec = SpectrumSpec::new(
                channels,
                cname,
                sp.every,
                bins,
                &ms,
                th,
                &factor_for(sp.every),
                n_obs,
                bins_doc(sp.bins, &ms),
            );
            spec.kappa_r = kappa_r;
            observers.push(Box::new(spec));
            if let Some(t) = scene
                .membrane
                .tethered
                .filter(|_| scene.membrane.model == crate::scene::ModelKind::Tethered)
            {
                let q_th =
                    crate::model::tethered::q_thermal(scene.membrane.kappa, t.mu, t.lambda, kt);
                match crate::observe::anomalous::AnomalousSpec::new(&ms, kt, q_th, sp.every, n_obs)
                {
                    Some(a) => observers.push(Box::new(a)),
                    None => notes.push(format!(
                        "no anomalous-exponent fit: fewer than 3 distinct |q| between 2 (2 pi/L) = {:.4e} and min(q_th, q_disc)/2 = {:.4e} (the anomalous range q << q_th needs q_th L >> 2 pi)",
                        4.0 * std::f64::consts::PI / ms.length,
                        0.5 * q_th.min(ms.n as f64 / 3.0 * 2.0 * std::f64::consts::PI / ms.length)
                    )),
                }
            }
        }
        if let Some(cs) = scene.observe.correlation.as_ref().filter(|_| !two_sheet) {
            let bins = Binning::new(&ms, cs.bins);
            let n_obs = scene.run.steps / cs.every;
            let m = model.as_ref();
            let th = |a: usize, b: usize, k: usize, t: f64| {
                m.correlation_theory(a, b, ms.q[k], t, &kinetics)
            };
            // The height is in block 0 of every model.
            let rate = |k: usize| m.rates_theory(0, ms.q[k], &kinetics)[0];
            let mut channels = m.correlations();
            let director_model = scene.membrane.model == crate::scene::ModelKind::Director;
            let eigen_rates = |k: usize| {
                let r = m.rates_theory(0, ms.q[k], &kinetics);
                [r[0], r[1]]
            };
            let eigen = m.eigen_pair().filter(|_| cs.director);
            if !cs.director && director_model {
                channels.truncate(1);
            }
            let mut spec = CorrelationSpec::new(
                channels,
                eigen.map(|p| (p, &eigen_rates as &dyn Fn(usize) -> [f64; 2])),
                cname,
                cs.every,
                cs.max_lag as usize,
                dt,
                bins,
                &ms,
                th,
                rate,
                &factor_for(cs.every),
                n_obs,
                bins_doc(cs.bins, &ms),
                &budget.fits(&scene, cs.every),
            )?;
            use crate::observe::correlation::Scaling;
            let statics = match &cs.statics {
                Some(path) => {
                    let key = "observe.correlation.statics";
                    let st = crate::observe::first_cumulant::StaticSpectra::read(
                        path,
                        &scene,
                        &ms,
                        &scene.file,
                        key,
                    )?;
                    let an = st.anomalous;
                    let range = match (
                        cs.z_q_min.or(an.map(|a| a.q_min)),
                        cs.z_q_max.or(an.map(|a| a.q_max)),
                    ) {
                        (Some(a), Some(b)) if a < b => (a, b),
                        (Some(a), Some(b)) => {
                            return Err(Error::input(format!(
                                "{}: observe.correlation.z_q_max = {b:e} must be > z_q_min = {a:e} (one of them from the statics file's /anomalous fit)",
                                scene.file
                            )));
                        }
                        _ => {
                            return Err(Error::input(format!(
                                "{}: {key} = {path:?} has no /anomalous fit: give observe.correlation.z_q_min and z_q_max (the |q| range of the dynamic-exponent fit)",
                                scene.file
                            )));
                        }
                    };
                    Some((st, range))
                }
                None => None,
            };
            let y = crate::model::frey_nelson::mobility_exponent(&kinetics);
            let eta = |st: &crate::observe::first_cumulant::StaticSpectra| {
                st.anomalous.map(|a| (a.eta, a.eta_err))
            };
            let height = statics
                .as_ref()
                .map(|(st, _)| st.channel(0, 1.0, &ms, &mobility_of(0), kt));
            if let (Some((st, range)), Some(ch)) = (&statics, &height) {
                spec.set_prediction(
                    &ms,
                    &ch.s,
                    &ch.s_rel_err(),
                    &ch.gamma,
                    &ch.gamma,
                    n_obs,
                    st.origin.clone(),
                    *range,
                    Scaling::Height { eta: eta(st) },
                    y,
                );
                if cs.twin {
                    if integrator.height_normals().is_none() {
                        return Err(Error::input(format!(
                            "{}: observe.correlation.twin = true: the integrator {} does not draw the height's normals step by step (use etd1, etd2 or heun)",
                            scene.file,
                            integrator.name()
                        )));
                    }
                    spec.set_twin(&ms, &ch.s, &ch.gamma, dt);
                }
            }
            observers.push(Box::new(spec));
            // The phonons' own correlations (tethered, observe.correlation.phonons).
            let phonons = [
                (1usize, "correlation/phonon_L"),
                (2, "correlation/phonon_T"),
            ];
            for (comp, section) in phonons.into_iter().filter(|_| cs.phonons) {
                let doc = format!(
                    "<{u}_q(t) {u}_q*(0)>/A; harmonic theory kT/E e^(-Lambda E t) with the phonon's own mobility",
                    u = m.components()[comp]
                );
                let channel = crate::model::Channel {
                    doc,
                    ..crate::model::Channel::single("C", comp)
                };
                let mut spec = CorrelationSpec::new(
                    vec![channel],
                    None,
                    m.components()[comp],
                    cs.every,
                    cs.max_lag as usize,
                    dt,
                    Binning::new(&ms, cs.bins),
                    &ms,
                    th,
                    |k: usize| m.rates_theory(comp, ms.q[k], &kinetics)[0],
                    &factor_for(cs.every),
                    n_obs,
                    bins_doc(cs.bins, &ms),
                    &budget.fits(&scene, cs.every),
                )?;
                spec.section = section;
                if let (Some((st, range)), Some(h)) = (&statics, &height) {
                    let ch = st.channel(comp, 1.0, &ms, &mobility_of(comp), kt);
                    spec.set_prediction(
                        &ms,
                        &ch.s,
                        &ch.s_rel_err(),
                        &ch.gamma,
                        &h.gamma,
                        n_obs,
                        st.origin.clone(),
                        *range,
                        Scaling::InPlane {
                            spectrum: st.power_law(comp, *range),
                            eta: eta(st),
                        },
                        y,
                    );
                }
                observers.push(Box::new(spec));
            }
        }
        if let Some(md) = &scene.observe.msd {
            let n_obs = scene.run.steps / md.every;
            let m = model.as_ref();
            let corr = |k: usize, t: f64| m.correlation_theory(c, c, ms.q[k], t, &kinetics);
            let f = factor_for(md.every);
            let slowest_factor = (0..ms.len()).map(&f).fold(0.0, f64::max);
            observers.push(Box::new(crate::observe::msd::MsdSpec::new(
                c,
                cname,
                md.every,
                md.max_lag as usize,
                dt,
                &ms,
                corr,
                m.msd_asymptote(&kinetics),
                slowest_factor,
                n_obs,
                &budget.fits(&scene, md.every),
            )?));
        }
        if let Some(sc) = &scene.observe.scattering {
            let n_obs = scene.run.steps / sc.every;
            let m = model.as_ref();
            let corr = |k: usize, t: f64| m.correlation_theory(c, c, ms.q[k], t, &kinetics);
            let f = factor_for(sc.every);
            let slowest_factor = (0..ms.len()).map(&f).fold(0.0, f64::max);
            use crate::model::frey_nelson;
            use crate::observe::scattering::{FreyNelson, Projection, ScatteringSpec};
            let tethered = scene.membrane.model == crate::scene::ModelKind::Tethered;
            // The rate range of the probed fields sets the default fit window.
            let range = |comps: &[usize]| {
                let mut r = (f64::INFINITY, 0.0f64);
                for op in ops.iter().filter(|o| comps.contains(&o.comps[0])) {
                    for (m, &g) in op.rates.iter().enumerate() {
                        if ms.q[m] > 0.0 {
                            r = (r.0.min(g), r.1.max(g));
                        }
                    }
                }
                r
            };
            let fn_exponents = |inplane: bool, ks: &[f64]| {
                let y = frey_nelson::mobility_exponent(&kinetics)?;
                let (harmonic, anomalous) =
                    frey_nelson::exponents(inplane, y, frey_nelson::ETA_B_SCSA);
                let t = scene.membrane.tethered?;
                Some(FreyNelson {
                    harmonic,
                    anomalous,
                    eta_b: frey_nelson::ETA_B_SCSA,
                    power: inplane.then(|| {
                        ks.iter()
                            .map(|&k| frey_nelson::inplane_power(k, kt, t.mu, t.lambda, y))
                            .collect()
                    }),
                })
            };
            let mut normal = ScatteringSpec::new(
                Projection::Normal(c),
                sc.k.clone(),
                sc.every,
                sc.max_lag as usize,
                dt,
                &ms,
                corr,
                m.msd_asymptote(&kinetics),
                if tethered {
                    range(&[c])
                } else {
                    (slowest.0, stiffest.0)
                },
                (sc.fit_t_min, sc.fit_t_max),
                slowest_factor,
                n_obs,
                &budget.fits(&scene, sc.every),
            )?;
            if tethered {
                normal.frey_nelson = fn_exponents(false, &sc.k);
            }
            // The first-cumulant prediction from an independent statics run.
            let statics = match &sc.statics {
                Some(path) => Some(crate::observe::first_cumulant::StaticSpectra::read(
                    path,
                    &scene,
                    &ms,
                    &scene.file,
                    "observe.scattering.statics",
                )?),
                None => None,
            };
            let predict = |spec: &mut ScatteringSpec, comps: &[(usize, f64)]| {
                if let Some(st) = &statics {
                    let chans: Vec<_> = comps
                        .iter()
                        .map(|&(c, w)| st.channel(c, w, &ms, &mobility_of(c), kt))
                        .collect();
                    let (msd, pert) = crate::observe::first_cumulant::msd_and_perturbations(
                        &ms,
                        &chans,
                        spec.max_lag,
                        spec.dt_lag,
                    );
                    spec.set_prediction(st.origin.clone(), msd, &pert);
                }
            };
            predict(&mut normal, &[(c, 1.0)]);
            observers.push(Box::new(normal));
            if let Some(ki) = &sc.k_inplane {
                // Components 1, 2 of the tethered model are u_L, u_T; the in-plane
                // MSD is half the sum of their displacements (averaged over k along x, y).
                let corr = |k: usize, t: f64| {
                    0.5 * (m.correlation_theory(1, 1, ms.q[k], t, &kinetics)
                        + m.correlation_theory(2, 2, ms.q[k], t, &kinetics))
                };
                let mut inplane = ScatteringSpec::new(
                    Projection::InPlane(1, 2),
                    ki.clone(),
                    sc.every,
                    sc.max_lag as usize,
                    dt,
                    &ms,
                    corr,
                    None,
                    range(&[1, 2]),
                    (sc.fit_t_min, sc.fit_t_max),
                    slowest_factor,
                    n_obs,
                    &budget.fits(&scene, sc.every),
                )?;
                inplane.frey_nelson = fn_exponents(true, ki);
                predict(&mut inplane, &[(1, 0.5), (2, 0.5)]);
                observers.push(Box::new(inplane));
            }
        }
        if let Some(rs) = &scene.observe.response {
            let bins_kind = scene
                .observe
                .correlation
                .as_ref()
                .map(|c| c.bins)
                .or(scene.observe.spectrum.as_ref().map(|s| s.bins))
                .unwrap_or(Bins::Distinct);
            let bins = Binning::new(&ms, bins_kind);
            if !bins.q.iter().any(|&q| q >= rs.q_min && q <= rs.q_max) {
                return Err(Error::input(format!(
                    "{}: observe.response.q_min/q_max = [{:e}, {:e}] holds no bin (bins from {:.4e} to {:.4e})",
                    scene.file,
                    rs.q_min,
                    rs.q_max,
                    bins.q[0],
                    bins.q[bins.len() - 1]
                )));
            }
            let n_obs = scene.run.steps / rs.every;
            let m = model.as_ref();
            let corr = |k: usize, t: f64| m.correlation_theory(c, c, ms.q[k], t, &kinetics);
            let f = factor_for(rs.every);
            let slowest_factor = (0..ms.len()).map(&f).fold(0.0, f64::max);
            // The height is component 0 of block 0: a unit force on it shifts block 0's
            // components by the first column of E^{-1}.
            let blk = &ops[0];
            let inv_col = |k: usize| -> Vec<f64> {
                let e = blk.energy.get(k);
                let l = e.cholesky().expect("checked in block_ops").lower_inverse();
                let inv = l.transpose().mul(&l);
                let mut v = vec![0.0; model.components().len()];
                for (i, &comp) in blk.comps.iter().enumerate() {
                    v[comp] = inv.a[i][0];
                }
                v
            };
            observers.push(Box::new(crate::observe::response::ResponseSpec::new(
                c,
                model.components().len(),
                rs.every,
                rs.max_lag as usize,
                dt,
                kt,
                bins,
                (rs.q_min, rs.q_max),
                rs.amplitude,
                |k| 1.0 / inv_col(k)[c],
                inv_col,
                corr,
                slowest_factor,
                n_obs,
                ms.area,
            )));
        }
        if kind.is_monte_carlo() {
            // Acceptance on the spectrum's cadence (the only static observer).
            let every = scene
                .observe
                .spectrum
                .as_ref()
                .map_or(scene.run.steps.max(1), |sp| sp.every);
            observers.push(Box::new(crate::observe::sampler::SamplerSpec {
                every,
                sampler: kind.name(),
                steps_per_move: scene.dynamics.hmc_steps.max(1),
            }));
        }
        if scene.run.presample > 0 {
            observers.push(Box::new(crate::observe::sampler::PresampleSpec {
                every: scene.run.steps.max(1),
                trajectories: scene.run.presample,
                dt: scene.run.presample_dt,
                steps: scene.run.presample_steps,
            }));
        }
        let slaved = SlavedDraw::new(&model.slaved(), &ms);
        // An explicit scheme's stationary variance exceeds the exact one by at most
        // 1/(1 - x/2) (EM) at the stiffest mode; a million times that is no fluctuation.
        let bias = if kind.is_explicit() && stiffest.0 * dt < 2.0 {
            1.0 / (1.0 - 0.5 * stiffest.0 * dt)
        } else {
            1.0
        };
        let growth_limit = 1e6 * bias.max(1.0);
        // Now the observers are known: their histories and blocks too.
        budget.check(
            &scene,
            memory_with_observers(
                &scene,
                model.components().len(),
                rayon::current_num_threads(),
                &observers,
            ),
            "about",
        )?;
        Ok(Plan {
            presampler,
            slaved,
            inv_var,
            growth_limit,
            dt_limit: if kind.is_explicit() {
                dt_max
            } else {
                f64::INFINITY
            },
            scene,
            model,
            kinetics,
            modes: ms,
            ops,
            integrator,
            equilibrium,
            stepping,
            observers,
            slowest,
            stiffest,
            notes,
        })
    }

    pub fn schedule(&self) -> Schedule {
        self.schedule_from(0)
    }

    /// The observation times after step `from`.
    pub fn schedule_from(&self, from: u64) -> Schedule {
        let mut s = Schedule::new(
            self.observers.iter().map(|o| o.every()).collect(),
            self.scene.run.steps,
        );
        s.cur = from;
        s
    }

    /// Number of observation times: multiples of any observer's `every` in
    /// 1..=steps, by inclusion–exclusion (no walk over the schedule).
    pub fn n_observation_times(&self) -> u64 {
        let everys: Vec<u64> = self.observers.iter().map(|o| o.every()).collect();
        let steps = self.scene.run.steps;
        let mut total: i128 = 0;
        for subset in 1u32..(1 << everys.len()) {
            let l = everys
                .iter()
                .enumerate()
                .filter(|(i, _)| subset & (1 << i) != 0)
                .fold(1u64, |l, (_, &e)| lcm_capped(l, e, u64::MAX));
            let sign = if subset.count_ones() % 2 == 1 { 1 } else { -1 };
            total += sign * (steps / l) as i128;
        }
        total.max(0) as u64
    }

    /// Complex-mode updates one replica performs (the benchmark's unit).
    pub fn mode_updates_per_replica(&self) -> u64 {
        let comps = self.model.components().len() as u64;
        let m = self.modes.len() as u64;
        let updates = match self.stepping {
            Stepping::Independent | Stepping::Jump => {
                self.n_observation_times() + u64::from(self.scene.run.equilibration > 0)
            }
            Stepping::EveryDt => self
                .scene
                .run
                .steps
                .saturating_add(self.scene.run.equilibration),
        };
        comps.saturating_mul(m).saturating_mul(updates)
    }

    /// For a model with a nonlinear force: its evaluations per step (per move
    /// for mala, per trajectory for hmc), which set the cost; None otherwise.
    /// With the FFTs of one evaluation.
    fn force_evals_per_step(&self) -> Option<(u64, usize)> {
        let ffts = self.model.nonlinear(&self.modes)?.ffts_per_eval();
        let d = &self.scene.dynamics;
        let evals = match d.integrator {
            IntegratorKind::Etd1 => 1,
            IntegratorKind::Hmc => d.hmc_steps + 1,
            _ => 2,
        };
        Some((evals, ffts))
    }

    /// Estimated CPU seconds of one replica of a nonlinear scene: per force
    /// evaluation 1.2x its 10 FFTs, per step another 0.25x for the map and the
    /// normals (README, "Time per step vs its FFTs"); one evaluation of 128^2
    /// took 0.38 - 0.40 ms on the Zen 3 host of 2026-12-22 (`cargo bench --bench
    /// tethered -- fft`), scaled as n^2 log n, and an evaluation of `ffts` FFTs
    /// as ffts/10 of that (the h-only force takes 8). The observers are not
    /// counted. Against runs on that host, one thread, with 10 FFTs for every
    /// force: configs/tethered-anomalous.toml (hmc) 1.15x the estimate, the
    /// 128^2 Rouse rates 0.8 - 0.9x, the 64^2 Zimm phonon rates 2.2x,
    /// tethered-harmonic 1.9x, tethered-zimm-dynamics 2.1x and
    /// tethered-rouse-dynamics (S(k,t) at every step) 3.6x; the h-only force
    /// with 8 FFTs took 15 % less for the Rouse rates, which puts them at
    /// 0.85 - 0.95x the estimate with 8. (Until then the constant was 10 FFTs of 256^2 in
    /// 4.5 ms, from a loaded Intel host, and the estimate 2 - 2.5x too high for
    /// the hmc and Rouse-rate runs.)
    fn nonlinear_seconds_per_replica(&self, evals: u64, ffts: usize) -> f64 {
        let n = self.scene.box_.n as f64;
        // One evaluation (10 FFTs) at 128x128 on a Zen 3 host (2026-12-22).
        let ten_ffts = 0.40e-3 * n * n * n.log2() / (128.0 * 128.0 * 7.0);
        let eval = ten_ffts * ffts as f64 / 10.0;
        let run = &self.scene.run;
        let steps = (run.steps + run.equilibration) as f64;
        let presample = (run.presample * (run.presample_steps + 1)) as f64;
        eval * (steps * 1.2 * evals as f64 + presample * 1.2) + ten_ffts * steps * 0.25
    }

    /// The plan, as `flicker check` prints it.
    pub fn describe(&self, threads: usize) -> String {
        let s = &self.scene;
        let ms = &self.modes;
        let mut out = String::new();
        out += &format!("scene {} ({})\n", s.name, s.file);
        for o in &s.overrides {
            out += &format!("  override: --set {o}\n");
        }
        out += "model:\n";
        for l in self.model.describe() {
            out += &format!("  {l}\n");
        }
        out += &format!("  kinetics: {}\n", self.kinetics.describe());
        let names = self.model.components();
        // Phonons integrated out: the integrator steps the first block (h) alone.
        let stepped = if self.scene.dynamics.phonons_integrated {
            1
        } else {
            self.ops.len()
        };
        let comps = |ops: &[BlockOps]| -> Vec<&str> {
            ops.iter()
                .flat_map(|o| o.comps.iter().map(|&c| names[c]))
                .collect()
        };
        let evolved = comps(&self.ops[..stepped]);
        let drawn_given_h = comps(&self.ops[stepped..]);
        let slaved: Vec<&str> = self
            .model
            .slaved()
            .iter()
            .map(|sl| names[sl.component])
            .collect();
        out += &format!(
            "fields evolved: {}{}{} on a {}x{} grid, L = {:.4e}: {} independent Fourier modes ({} complex, {} real Nyquist), q = 0 pinned\n",
            evolved.join(", "),
            if slaved.is_empty() {
                String::new()
            } else {
                format!(" (slaved, drawn at observations: {})", slaved.join(", "))
            },
            if drawn_given_h.is_empty() {
                String::new()
            } else {
                format!(
                    " (integrated out, drawn given h at every observation: {})",
                    drawn_given_h.join(", ")
                )
            },
            ms.n,
            ms.n,
            ms.length,
            ms.len(),
            ms.n_complex,
            ms.len() - ms.n_complex
        );
        out += &format!(
            "  q from {:.4e} to {:.4e} (corner)\n",
            2.0 * std::f64::consts::PI / ms.length,
            ms.q_corner()
        );
        out += &format!(
            "integrator: {}, stepping {}\n",
            self.integrator.name(),
            self.stepping.describe()
        );
        let why = match (s.dynamics.integrator, self.stepping) {
            (IntegratorKind::Exact, Stepping::Independent) => {
                "the scene observes only static quantities, so nothing needs the trajectory"
            }
            (IntegratorKind::Exact, _) => {
                "time correlations need the trajectory, and the exact update is unbiased at any interval"
            }
            (IntegratorKind::Etd1 | IntegratorKind::Etd2, _) => {
                "the model has a nonlinear force: its harmonic part is exact per step (exponential integrator), the nonlinear force explicit"
            }
            (IntegratorKind::Mala | IntegratorKind::Hmc, _) => {
                "static observables only: a Metropolis-adjusted sampler is unbiased at any step (Fourier-accelerated mobility; no physical time)"
            }
            _ => "the scene asks for an explicit scheme",
        };
        out += &format!("  why: {why}\n");
        let dt = s.dynamics.dt;
        out += &format!(
            "  slowest mode: rate {:.4e} (1/rate = {:.4e}) at |q| = {:.4e}; stiffest: rate {:.4e} at |q| = {:.4e}, rate*dt = {:.4e}\n",
            self.slowest.0,
            1.0 / self.slowest.0,
            ms.q[self.slowest.1],
            self.stiffest.0,
            ms.q[self.stiffest.1],
            self.stiffest.0 * dt
        );
        // Stiffness: what a fast component (a director much faster than the height)
        // costs each integrator.
        let ratio = self.stiffest.0 / self.slowest.0;
        let (em, heun) = (
            explicit_dt_max(&self.ops, IntegratorKind::EulerMaruyama, self.stiffest.0),
            explicit_dt_max(&self.ops, IntegratorKind::Heun, self.stiffest.0),
        );
        out += &format!(
            "  stiffness: fastest/slowest rate = {ratio:.3e}; exact jumps cost the same for any ratio, while euler-maruyama needs dt < {em:.4e} and heun dt < {heun:.4e}, i.e. at least {:.3e} and {:.3e} steps per slowest relaxation time\n",
            1.0 / (self.slowest.0 * em),
            1.0 / (self.slowest.0 * heun)
        );
        if s.dynamics.integrator.is_explicit() {
            let scheme = if s.dynamics.integrator == IntegratorKind::Heun {
                Scheme::Heun
            } else {
                Scheme::EulerMaruyama
            };
            let x = self.stiffest.0 * dt;
            let underdamped = self.ops.iter().any(|o| !o.symmetric());
            out += &format!(
                "  largest stable dt {:.6e}; stationary variance bias of the stiffest mode: x{:.6}{}\n",
                explicit_dt_max(&self.ops, s.dynamics.integrator, self.stiffest.0),
                if x < 2.0 {
                    crate::integrate::explicit::variance_ratio(scheme, x)
                } else {
                    f64::INFINITY
                },
                if underdamped {
                    " (overdamped closed form; underdamped blocks differ)"
                } else {
                    ""
                }
            );
        }
        let run = &s.run;
        out += &format!(
            "run: {} replicas x {} steps (dt = {:.4e}, time {:.4e} = {:.3e} slowest relaxation times), equilibration {} steps, seed {}\n",
            run.replicas,
            run.steps,
            dt,
            run.steps as f64 * dt,
            run.steps as f64 * dt * self.slowest.0,
            run.equilibration,
            run.seed
        );
        out += "observers:\n";
        for o in &self.observers {
            out += &format!("  {}\n", o.describe());
        }
        let cadence = match run.checkpoint_every {
            Some(e) => format!("{} and on SIGINT/SIGTERM", e.describe()),
            None => "on SIGINT/SIGTERM only (run.checkpoint_every sets a cadence)".into(),
        };
        out += &format!(
            "checkpoints: {cadence}, to <output>.checkpoint unless --checkpoint; replicas pause only between observations\n"
        );
        for n in &self.notes {
            out += &format!("note: {n}\n");
        }
        let mem = memory_with_observers(s, self.model.components().len(), threads, &self.observers);
        let updates = self.mode_updates_per_replica() as f64 * run.replicas as f64;
        let time = match self.force_evals_per_step() {
            None => format!(
                "about {:.1} s at 1e8 per second per thread on {threads} threads",
                updates / 1e8 / threads as f64
            ),
            Some((k, ffts)) => format!(
                "about {:.1} s on {threads} threads for the force alone: {k} force evaluation(s) per step of {ffts} FFTs each, 10 taken as 0.40 ms at 128x128 (a Zen 3 host) scaled as n^2 log n; observers not counted: measured runs took 0.8 - 3.6x that, the most with S(k,t) at every step",
                self.nonlinear_seconds_per_replica(k, ffts) * run.replicas as f64
                    / threads.min(run.replicas as usize).max(1) as f64
            ),
        };
        out += &format!(
            "cost: {updates:.3e} mode-updates in all ({time}); memory about {:.1} MiB\n",
            mem as f64 / 2f64.powi(20)
        );
        out += &format!(
            "normals: {} generator ({}; every level gives the same bits)\n",
            crate::noise::Level::best().name(),
            if std::env::var_os("FLICKER_SIMD").is_some() {
                "FLICKER_SIMD"
            } else {
                "the fastest here, timed at start-up"
            }
        );
        out
    }
}

/// The two-sheet model's thickness and centre modes, each one group with its
/// spectrum (observe.spectrum) and relaxation rate (observe.correlation).
fn two_sheet_observers<F: Fn(usize) -> f64>(
    scene: &Scene,
    m: &dyn Model,
    kinetics: &Kinetics,
    ms: &ModeSet,
    factor_for: &dyn Fn(usize, u64) -> F,
    budget: &MemoryBudget,
) -> Result<Vec<Box<dyn ObserverSpec>>> {
    let dt = scene.dynamics.dt;
    let mut out: Vec<Box<dyn ObserverSpec>> = Vec::new();
    let blocks = m.blocks();
    for (group, comp) in [("thickness", 0usize), ("centre", 1usize)] {
        let cname = m.components()[comp];
        let block = blocks
            .iter()
            .position(|b| b.components.contains(&comp))
            .expect("every component is in a block");
        let mut parts: Vec<Box<dyn ObserverSpec>> = Vec::new();
        if let Some(sp) = &scene.observe.spectrum {
            let bins = Binning::new(ms, sp.bins);
            let n_obs = scene.run.steps / sp.every;
            parts.push(Box::new(SpectrumSpec::new(
                vec![model::Channel::single("S", comp)],
                cname,
                sp.every,
                bins,
                ms,
                |c, k| m.spectrum_theory(c, ms.q[k]),
                &factor_for(block, sp.every),
                n_obs,
                bins_doc(sp.bins, ms),
            )));
        }
        if let Some(cs) = &scene.observe.correlation {
            let bins = Binning::new(ms, cs.bins);
            let n_obs = scene.run.steps / cs.every;
            let rate = |k: usize| m.rates_theory(block, ms.q[k], kinetics)[0];
            parts.push(Box::new(CorrelationSpec::new(
                vec![model::Channel::single("C", comp)],
                None,
                cname,
                cs.every,
                cs.max_lag as usize,
                dt,
                bins,
                ms,
                |a, b, k, t| m.correlation_theory(a, b, ms.q[k], t, kinetics),
                rate,
                &factor_for(block, cs.every),
                n_obs,
                bins_doc(cs.bins, ms),
                &budget.fits(scene, cs.every),
            )?));
        }
        if !parts.is_empty() {
            out.push(Box::new(crate::observe::modes::ModeSpec::new(group, parts)));
        }
    }
    Ok(out)
}

/// Largest stable dt of an explicit scheme over all modes (2/stiffest rate when
/// every block is overdamped; the complex-rate limit for underdamped ones).
pub fn explicit_dt_max(ops: &[BlockOps], kind: IntegratorKind, stiffest: f64) -> f64 {
    let scheme = match kind {
        IntegratorKind::Heun => Scheme::Heun,
        _ => Scheme::EulerMaruyama,
    };
    let mut dt_max = 2.0 / stiffest;
    for op in ops {
        if let Some(c) = &op.complex_rates {
            for &l in c {
                dt_max = dt_max.min(crate::integrate::explicit::dt_limit(scheme, l));
            }
        }
    }
    dt_max
}

fn observer_everys(s: &Scene) -> Vec<u64> {
    let mut v = Vec::new();
    if let Some(sp) = &s.observe.spectrum {
        v.push(sp.every);
    }
    if let Some(c) = &s.observe.correlation {
        v.push(c.every);
    }
    if let Some(f) = &s.observe.flicker {
        v.push(f.every);
    }
    if let Some(m) = &s.observe.msd {
        v.push(m.every);
    }
    if let Some(sc) = &s.observe.scattering {
        v.push(sc.every);
    }
    if let Some(r) = &s.observe.response {
        v.push(r.every);
    }
    v
}

fn lcm_capped(a: u64, b: u64, cap: u64) -> u64 {
    fn gcd(a: u64, b: u64) -> u64 {
        if b == 0 { a } else { gcd(b, a % b) }
    }
    (a / gcd(a, b).max(1)).saturating_mul(b).min(cap)
}

/// Replicas that run at once on `threads` threads.
fn replicas_in_flight(s: &Scene, threads: usize) -> u64 {
    (threads as u64).min(s.run.replicas).max(1)
}

/// The memory check while observers are planned: the bound without them
/// ([`memory_estimate`]), the machine's memory, and the replicas run at once.
struct MemoryBudget {
    base: u64,
    avail: u64,
    in_flight: u64,
}

impl MemoryBudget {
    /// Refuses a run whose bound `mem` exceeds 80 % of the machine's memory;
    /// `how` ("about", "at least") says whether `mem` is the whole bound.
    fn check(&self, scene: &Scene, mem: u64, how: &str) -> Result<()> {
        if mem as f64 > 0.8 * self.avail as f64 {
            return Err(Error::input(format!(
                "{}: this run needs {how} {:.1} GiB (fields, coefficients, and the observers' histories and blocks over {} replicas), more than 80% of this machine's {:.1} GiB: lower box.n, the observers' max_lag or bins, observe less often (every), or run fewer replicas per job (--replicas, then flicker merge)",
                scene.file,
                mem as f64 / 2f64.powi(30),
                scene.run.replicas,
                self.avail as f64 / 2f64.powi(30)
            )));
        }
        Ok(())
    }

    /// The early check of one observer sampled every `every` steps, given its
    /// blocks' shape: refuses before the observer builds large tables.
    fn fits<'a>(
        &'a self,
        scene: &'a Scene,
        every: u64,
    ) -> impl Fn(&SeriesShape) -> Result<()> + 'a {
        move |shape| {
            let samples = scene.run.steps / every.max(1);
            let blocks = shape.bytes_bound(samples, scene.run.replicas, self.in_flight);
            self.check(scene, self.base.saturating_add(blocks), "at least")
        }
    }
}

/// Bytes a run needs: per-mode operators and coefficient tables, and per replica
/// in flight the fields and correlation history (the correlation observer keeps
/// max_lag + 1 past states; the MSD and S(k,t) keep only their window's origin).
pub fn memory_estimate(s: &Scene, components: usize, threads: usize) -> u64 {
    let n = s.box_.n as u64;
    let modes = n * n / 2 + 2;
    let comps = components as u64;
    let tables = 8 * modes * comps * comps * 6;
    let history = s
        .observe
        .correlation
        .as_ref()
        .map(|c| c.max_lag.saturating_add(1).saturating_mul(modes * 16))
        .unwrap_or(0);
    let in_flight = replicas_in_flight(s, threads);
    tables + in_flight * (comps * modes * 16 + history)
}

/// [`memory_estimate`] plus what the observers hold at once: their buffers and
/// blocks, accumulating and pooled.
pub fn memory_with_observers(
    s: &Scene,
    components: usize,
    threads: usize,
    observers: &[Box<dyn ObserverSpec>],
) -> u64 {
    let in_flight = replicas_in_flight(s, threads);
    memory_estimate(s, components, threads)
        + observers
            .iter()
            .map(|o| o.run_bytes(s.run.steps, s.run.replicas, in_flight))
            .sum::<u64>()
}

/// Physical memory in bytes (from /proc/meminfo; 16 GiB if unknown).
pub fn available_memory() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|k| k.parse::<u64>().ok())
        })
        .map(|kb| kb * 1024)
        .unwrap_or(16 << 30)
}
