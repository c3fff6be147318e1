//! `flicker tradeoff`: speed versus accuracy of the integrators on one scene.
//!
//! Every (integrator, dt) runs the scene with its own seed and replicas over the
//! same simulated time (the scene's steps x dt), each observer at the same
//! physical interval where dt allows (`every` scaled by dt0/dt, at least 1). Each
//! run is judged by its own error bars against theory: the relative S(q) error
//! next to the run's noise floor (its largest S_err/S), the relaxation-rate and
//! stretched-exponent errors, and for the explicit schemes the closed-form
//! stationary bias of PHYSICS.md §7 next to the measured one. A dt beyond an
//! explicit scheme's stability limit is refused by `Plan::new` and recorded as
//! unstable, as is a run that blows up. Outputs: `tradeoff.csv`, `tradeoff.h5`
//! (group `tradeoff`) and the Pareto figure `tradeoff.svg`.

// The doc comments on the clap structs here are the `--help` text, written for
// the terminal: brackets and angle brackets in them are literal, not rustdoc.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

use crate::cli::SceneArgs;
use crate::ensemble;
use crate::error::{Error, Result};
use crate::grid::Binning;
use crate::integrate::explicit::{Scheme, variance_ratio};
use crate::io::h5;
use crate::observe::{Data, Section};
use crate::plan::{Plan, explicit_dt_max};
use crate::scene::{self, IntegratorKind, ModelKind, Scene};
use clap::Args;
use indicatif::ProgressBar;
use std::path::{Path, PathBuf};

/// `flicker tradeoff SCENE [...]`.
#[derive(Args, Debug, Clone)]
pub struct TradeoffArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Integrators to compare, comma-separated.
    #[arg(long, value_name = "LIST", default_value = "exact,euler-maruyama,heun")]
    pub integrators: String,
    /// Time steps, comma-separated. Default: log-spaced, 3 per decade (at least 5), from
    /// min(scene dt, hi/100) to hi = 0.9 x the explicit schemes' stability limit, plus the
    /// scene's dt and one point at 1.25 x the limit.
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    pub dt: Option<String>,
    /// N log-spaced time steps from A to B (instead of --dt).
    #[arg(
        long = "dt-range",
        num_args = 3,
        value_names = ["A", "B", "N"],
        allow_hyphen_values = true
    )]
    pub dt_range: Option<Vec<String>>,
    /// Output folder (default results/<scene name>-tradeoff/).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Overwrite existing tradeoff.csv, tradeoff.h5 and tradeoff.svg.
    #[arg(long)]
    pub force: bool,
}

/// The CSV's columns, in order; the first nine are the contract.
pub const COLUMNS: [&str; 23] = [
    "integrator",
    "dt",
    "wall_s",
    "mode_updates_per_s",
    "s_err_max",
    "s_err_rms",
    "noise_floor",
    "rate_err",
    "stable",
    "steps",
    "every",
    "obs_interval",
    "mode_updates",
    "s_bias_closed_form",
    "s_bias_measured",
    "s_bias_measured_err",
    "alpha_err",
    "rate_noise_floor",
    "dt_limit",
    "rate_dt_max",
    "dt_bias_at_floor",
    "min_blocks",
    "note",
];

/// What each column means (stored in the HDF5 file).
const COLUMNS_DOC: &str = "integrator; dt; wall_s: wall time of the run; mode_updates_per_s: mode-updates / wall_s; \
s_err_max, s_err_rms: largest and rms |S - S_theory|/S_theory over the spectrum bins; \
noise_floor: largest S_err/S over the same bins; rate_err: largest |rate - rate_theory|/rate_theory over resolved correlation bins (NaN without [observe.correlation]); \
stable: the run was allowed and finished (false: refused beyond the stability limit, or blew up); steps; \
every, obs_interval: the most frequent observer's interval in steps and in time; mode_updates: complex-mode updates of the run (refused runs: what it would have needed); \
s_bias_closed_form: closed-form relative bias of S, avg(S r(rate dt))/avg(S) - 1 per bin, at the bin where it is largest (0 for exact, NaN if the height is in a coupled block); \
s_bias_measured, s_bias_measured_err: (S - S_theory)/S_theory and S_err/S_theory in that bin; \
alpha_err: largest |fit_alpha - alpha_theory|/alpha_theory over k (NaN without [observe.scattering]); rate_noise_floor: largest rate_err/rate over resolved bins; \
dt_limit: the scheme's stability limit (inf for exact); rate_dt_max: stiffest rate x dt; \
dt_bias_at_floor: the scheme's dt where the closed-form bias equals the noise floor (log-interpolated; NaN if not bracketed); min_blocks: fewest blocks behind a spectrum bin's error";

/// One (integrator, dt) run.
#[derive(Clone, Debug)]
pub struct Row {
    pub integrator: IntegratorKind,
    pub dt: f64,
    pub wall_s: f64,
    pub mode_updates_per_s: f64,
    pub s_err_max: f64,
    pub s_err_rms: f64,
    pub noise_floor: f64,
    pub rate_err: f64,
    pub stable: bool,
    pub steps: u64,
    pub every: u64,
    pub obs_interval: f64,
    pub mode_updates: u64,
    pub s_bias_closed_form: f64,
    pub s_bias_measured: f64,
    pub s_bias_measured_err: f64,
    pub alpha_err: f64,
    pub rate_noise_floor: f64,
    pub dt_limit: f64,
    pub rate_dt_max: f64,
    pub dt_bias_at_floor: f64,
    pub min_blocks: u64,
    pub note: String,
}

/// Per integrator: its stability limit and where its bias reaches the noise floor.
#[derive(Clone, Debug)]
pub struct SchemeSummary {
    pub integrator: IntegratorKind,
    pub dt_limit: f64,
    pub dt_bias_at_floor: f64,
    /// (wall_s, noise floor) interpolated at `dt_bias_at_floor`, for the figure.
    pub at_floor: Option<(f64, f64)>,
    pub note: String,
}

pub struct Sweep {
    pub rows: Vec<Row>,
    pub summaries: Vec<SchemeSummary>,
}

/// A row before it runs: its overrides and what was adapted to keep physical time.
struct RowSpec {
    kind: IntegratorKind,
    dt: f64,
    overrides: Vec<String>,
    steps: u64,
    equilibration: u64,
    every: u64,
    notes: Vec<String>,
    /// Plan::new refused it (beyond the stability limit).
    refused: Option<String>,
}

/// The scene as given (with the user's --set) and what every row shares.
pub struct Base {
    pub path: PathBuf,
    pub sets: Vec<String>,
    pub scene: Scene,
    /// The scene's plan with the exact integrator: modes, rates, model.
    pub probe: Plan,
    limit_em: f64,
    limit_heun: f64,
    bins: Option<Binning>,
    /// Per packed mode: the height's closed-form S.
    s_mode: Vec<f64>,
    /// Per packed mode: the height's rate, if its block is 1x1.
    height_rates: Option<Vec<f64>>,
    /// Why the closed-form bias is not available, if it is not.
    pub closed_form_note: Option<String>,
}

fn shown(s: &str) -> String {
    let t: String = s.chars().flat_map(|c| c.escape_debug()).collect();
    if t.chars().count() > 80 {
        format!("{}...", t.chars().take(77).collect::<String>())
    } else {
        t
    }
}

/// `--integrators exact,heun`.
pub fn parse_integrators(list: &str) -> Result<Vec<IntegratorKind>> {
    let mut v = Vec::new();
    for raw in list.split(',') {
        let name = raw.trim();
        let kind = match name {
            "exact" => IntegratorKind::Exact,
            "euler-maruyama" => IntegratorKind::EulerMaruyama,
            "heun" => IntegratorKind::Heun,
            _ => {
                return Err(Error::input(format!(
                    "--integrators {}: unknown integrator \"{}\"; choose from exact, euler-maruyama, heun",
                    shown(list),
                    shown(name)
                )));
            }
        };
        if v.contains(&kind) {
            return Err(Error::input(format!(
                "--integrators {}: {name} given twice",
                shown(list)
            )));
        }
        v.push(kind);
    }
    Ok(v)
}

fn parse_positive(t: &str) -> std::result::Result<f64, String> {
    let x: f64 = t
        .trim()
        .parse()
        .map_err(|_| format!("\"{}\" is not a number", shown(t.trim())))?;
    if !(x.is_finite() && x > 0.0) {
        return Err(format!("{} must be a finite number > 0", shown(t.trim())));
    }
    Ok(x)
}

/// `--dt 1e-3,2e-3`.
pub fn parse_dt_list(list: &str) -> Result<Vec<f64>> {
    let mut v: Vec<f64> = Vec::new();
    for raw in list.split(',') {
        let dt = parse_positive(raw)
            .map_err(|why| Error::input(format!("--dt {}: {why}", shown(list))))?;
        if v.contains(&dt) {
            return Err(Error::input(format!(
                "--dt {}: {} given twice",
                shown(list),
                raw.trim()
            )));
        }
        v.push(dt);
    }
    Ok(v)
}

/// `--dt-range A B N`: N log-spaced values from A to B.
pub fn parse_dt_range(v: &[String]) -> Result<Vec<f64>> {
    let ctx = format!("--dt-range {}", shown(&v.join(" ")));
    if v.len() != 3 {
        return Err(Error::input(format!("{ctx}: expected three values A B N")));
    }
    let a = parse_positive(&v[0]).map_err(|w| Error::input(format!("{ctx}: A = {w}")))?;
    let b = parse_positive(&v[1]).map_err(|w| Error::input(format!("{ctx}: B = {w}")))?;
    if a >= b {
        return Err(Error::input(format!(
            "{ctx}: A = {a:e} must be less than B = {b:e}"
        )));
    }
    let n = match v[2].trim().parse::<usize>() {
        Ok(n) if (2..=1000).contains(&n) => n,
        _ => {
            return Err(Error::input(format!(
                "{ctx}: N = \"{}\" must be an integer from 2 to 1000",
                shown(v[2].trim())
            )));
        }
    };
    Ok(log_spaced(a, b, n))
}

/// n values from a to b (both exact), equally spaced in log.
pub fn log_spaced(a: f64, b: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            if i == 0 {
                a
            } else if i == n - 1 {
                b
            } else {
                a * (b / a).powf(i as f64 / (n - 1) as f64)
            }
        })
        .collect()
}

/// Observers present in the scene: (table, every, max_lag of a lagged one).
fn observers(s: &Scene) -> Vec<(&'static str, u64, Option<u64>)> {
    let o = &s.observe;
    let mut v = Vec::new();
    if let Some(x) = &o.spectrum {
        v.push(("observe.spectrum", x.every, None));
    }
    if let Some(x) = &o.correlation {
        v.push(("observe.correlation", x.every, Some(x.max_lag)));
    }
    if let Some(x) = &o.msd {
        v.push(("observe.msd", x.every, Some(x.max_lag)));
    }
    if let Some(x) = &o.scattering {
        v.push(("observe.scattering", x.every, Some(x.max_lag)));
    }
    if let Some(x) = &o.response {
        v.push(("observe.response", x.every, Some(x.max_lag)));
    }
    v
}

/// What tradeoff runs on, for its refusals.
const SUPPORTED: &str = "supported: membrane.model = \"elastic-surface\" or \"director\" (planar, linear) with [observe.spectrum] and [observe.correlation]";

/// The scene, if tradeoff can measure it; otherwise exit 2 saying what it needs.
/// Tradeoff compares the linear integrators exact, euler-maruyama and heun against
/// the closed-form spectrum and rates of a planar linear model.
fn supported(path: &Path, sets: &[String]) -> Result<Scene> {
    let file = path.display();
    let why = "it compares the linear integrators exact, euler-maruyama and heun on a planar linear model";
    if crate::scene::cylinder::is_cylinder(path, sets)? {
        return Err(Error::input(format!(
            "tradeoff: {file}: membrane.model = \"cylinder\" is not supported by tradeoff ({why}; the cylinder runs its own exact update per mode); {SUPPORTED}"
        )));
    }
    if crate::scene::area::is_area(path, sets)? {
        return Err(Error::input(format!(
            "tradeoff: {file}: membrane.area_constraint is not supported by tradeoff ({why}; the area constraint is nonlinear, with its own update); {SUPPORTED}"
        )));
    }
    let scene = scene::load(path, sets)?;
    let refuse = |what: &str| {
        Err(Error::input(format!(
            "tradeoff: {file}: {what}; {SUPPORTED}"
        )))
    };
    match scene.membrane.model {
        ModelKind::ElasticSurface | ModelKind::Director => {}
        ModelKind::Tethered => {
            return refuse(&format!(
                "membrane.model = \"tethered\" is not supported by tradeoff ({why}; the tethered model is nonlinear and runs etd1, etd2, mala or hmc, which have no closed-form bias to compare with)"
            ));
        }
        ModelKind::TwoSheet => {
            return refuse(&format!(
                "membrane.model = \"two-sheet\" is not supported by tradeoff ({why}; the two-sheet spectra and rates are those of its thickness and centre modes, /thickness and /centre, not the single height spectrum it measures)"
            ));
        }
    }
    let mut missing = vec![];
    if scene.observe.spectrum.is_none() {
        missing.push("[observe.spectrum] (for s_err_max, s_err_rms, noise_floor and the bias)");
    }
    if scene.observe.correlation.is_none() {
        missing.push("[observe.correlation] (for rate_err)");
    }
    if !missing.is_empty() {
        return refuse(&format!(
            "tradeoff needs {} in the scene",
            missing.join(" and ")
        ));
    }
    Ok(scene)
}

impl Base {
    /// Load the scene with the user's overrides and plan it once with the exact
    /// integrator (which any dt allows) for its modes, rates and limits.
    pub fn load(path: &Path, sets: &[String]) -> Result<Base> {
        for s in sets {
            let key = s.split_once('=').map(|(k, _)| k.trim()).unwrap_or("");
            if key == "dynamics.integrator" {
                return Err(Error::input(format!(
                    "--set {}: flicker tradeoff chooses each run's integrator; use --integrators",
                    shown(s)
                )));
            }
        }
        let scene = supported(path, sets)?;
        let mut probe_sets = sets.to_vec();
        probe_sets.push("dynamics.integrator=exact".into());
        let probe = Plan::new(scene::load(path, &probe_sets)?)?;
        let limit_em = explicit_dt_max(&probe.ops, IntegratorKind::EulerMaruyama, probe.stiffest.0);
        let limit_heun = explicit_dt_max(&probe.ops, IntegratorKind::Heun, probe.stiffest.0);
        let ms = &probe.modes;
        let bins = scene
            .observe
            .spectrum
            .as_ref()
            .map(|sp| Binning::new(ms, sp.bins));
        let s_mode = (0..ms.len())
            .map(|m| probe.model.spectrum_theory(0, ms.q[m]))
            .collect();
        let names = probe.model.components();
        let (height_rates, closed_form_note) = match probe.ops.iter().find(|o| o.comps.contains(&0))
        {
            Some(o) if o.energy.dim == 1 => (Some(o.rates.clone()), None),
            Some(o) => (
                None,
                Some(format!(
                    "closed-form bias not available: the height is in a coupled {}-component block ({}), where the 1x1 variance ratio does not apply; only the measured bias is reported",
                    o.energy.dim,
                    o.comps
                        .iter()
                        .map(|&c| names[c])
                        .collect::<Vec<_>>()
                        .join(", ")
                )),
            ),
            None => (
                None,
                Some("closed-form bias not available: the height is not evolved".into()),
            ),
        };
        Ok(Base {
            path: path.to_path_buf(),
            sets: sets.to_vec(),
            scene,
            probe,
            limit_em,
            limit_heun,
            bins,
            s_mode,
            height_rates,
            closed_form_note,
        })
    }

    /// Largest stable dt of a scheme (infinite for exact).
    pub fn dt_limit(&self, kind: IntegratorKind) -> f64 {
        match kind {
            IntegratorKind::Exact => f64::INFINITY,
            IntegratorKind::EulerMaruyama => self.limit_em,
            IntegratorKind::Heun => self.limit_heun,
            _ => f64::INFINITY,
        }
    }

    /// Simulated time of every run: the scene's steps x dt.
    pub fn duration(&self) -> f64 {
        self.scene.run.steps as f64 * self.scene.dynamics.dt
    }

    /// The default dt list: log-spaced, 3 per decade (at least 5 points), from
    /// min(scene dt, hi/100) to hi = 0.9 x the explicit schemes' stability limit
    /// (stiffest rate x dt = 1.8 for overdamped blocks), plus the scene's own dt
    /// and one point at 1.25 x the limit (refused for the explicit schemes).
    pub fn default_dts(&self) -> Vec<f64> {
        let dt0 = self.scene.dynamics.dt;
        let limit = self.limit_em.min(self.limit_heun);
        let hi = 0.9 * limit;
        let lo = (hi / 100.0).min(dt0);
        let n = ((3.0 * (hi / lo).log10()).ceil() as usize + 1).clamp(5, 31);
        let mut v = log_spaced(lo, hi, n);
        let near = |v: &[f64], x: f64| v.iter().any(|&y| (y / x - 1.0).abs() < 0.02);
        if !near(&v, dt0) {
            v.push(dt0);
        }
        let beyond = 1.25 * limit;
        if !near(&v, beyond) && dt0 < beyond {
            v.push(beyond);
        }
        v.sort_by(f64::total_cmp);
        v
    }

    /// The overrides of one row (the user's `--set`, then the row's own, which win:
    /// the base scene already holds the user's values they were scaled from): same
    /// simulated time and, where dt allows, the same
    /// observation times in physical time.
    fn row_spec(&self, kind: IntegratorKind, dt: f64) -> Result<RowSpec> {
        let s = &self.scene;
        let dt0 = s.dynamics.dt;
        let ratio = dt0 / dt;
        let scaled = |n: u64, what: &str| -> Result<u64> {
            let x = (n as f64 * ratio).round();
            if x.is_nan() || x >= 1e15 {
                return Err(Error::input(format!(
                    "--dt {dt:e}: {what} would need {x:.3e} steps to cover the scene's time {:.4e}; choose a larger dt",
                    self.duration()
                )));
            }
            Ok(x as u64)
        };
        let steps = scaled(s.run.steps, "run.steps")?.max(1);
        let mut o = self.sets.clone();
        o.push(format!("dynamics.integrator={}", kind.name()));
        o.push(format!("dynamics.dt={dt:e}"));
        o.push(format!("run.steps={steps}"));
        let mut equilibration = 0;
        if s.run.equilibration > 0 {
            equilibration = scaled(s.run.equilibration, "run.equilibration")?;
            o.push(format!("run.equilibration={equilibration}"));
        }
        let mut notes = Vec::new();
        if (steps as f64 * dt / self.duration() - 1.0).abs() > 0.01 {
            notes.push(format!(
                "simulated time {:.4e} (steps rounded; scene {:.4e})",
                steps as f64 * dt,
                self.duration()
            ));
        }
        let mut fastest = u64::MAX;
        // Interval notes, grouped by observers sharing one (every0, every).
        let mut intervals: Vec<(u64, u64, Vec<&str>)> = Vec::new();
        for (table, every0, max_lag0) in observers(s) {
            let raw = every0 as f64 * ratio;
            let every = (raw.round().max(1.0) as u64).min(steps);
            fastest = fastest.min(every);
            o.push(format!("{table}.every={every}"));
            let short = table.trim_start_matches("observe.");
            match intervals
                .iter_mut()
                .find(|(e0, e, _)| *e0 == every0 && *e == every)
            {
                Some((_, _, names)) => names.push(short),
                None => intervals.push((every0, every, vec![short])),
            }
            if let Some(ml) = max_lag0 {
                let fit = steps / every;
                if ml + 1 > fit {
                    if fit < 2 {
                        return Err(Error::input(format!(
                            "--dt {dt:e}: the scene's time {:.4e} holds fewer than two {short} intervals at this dt; choose a smaller dt",
                            self.duration()
                        )));
                    }
                    o.push(format!("{table}.max_lag={}", fit - 1));
                    notes.push(format!(
                        "{short}.max_lag lowered from {ml} to {} to fit the run",
                        fit - 1
                    ));
                }
            }
        }
        for (every0, every, names) in intervals {
            let raw = every0 as f64 * ratio;
            let (scene_iv, iv) = (every0 as f64 * dt0, every as f64 * dt);
            let names = names.join(", ");
            if raw < 1.0 - 1e-9 {
                notes.push(format!(
                    "dt exceeds the scene's {names} interval {scene_iv:.3e}: observed every step, {iv:.3e} apart (fewer samples, coarser lags; bins decaying within one lag are unresolved)"
                ));
            } else if (every as f64 / raw - 1.0).abs() > 0.1 {
                notes.push(format!(
                    "{names} interval {iv:.3e} (every rounded to {every}; scene {scene_iv:.3e})"
                ));
            }
        }
        Ok(RowSpec {
            kind,
            dt,
            overrides: last_of_each_key(o),
            steps,
            equilibration,
            every: if fastest == u64::MAX { 0 } else { fastest },
            notes,
            refused: None,
        })
    }

    /// Plan every row first (cheap), so bad input fails before anything runs.
    fn plan_rows(&self, integrators: &[IntegratorKind], dts: &[f64]) -> Result<Vec<RowSpec>> {
        let mut specs = Vec::new();
        for &kind in integrators {
            for &dt in dts {
                let mut spec = self.row_spec(kind, dt)?;
                let ctx =
                    |e: Error| e.map_message(|m| format!("--dt {dt:e} with {}: {m}", kind.name()));
                let scene = scene::load(&self.path, &spec.overrides).map_err(ctx)?;
                let limit = self.dt_limit(kind);
                match Plan::new(scene) {
                    Ok(_) => {}
                    Err(_) if dt >= limit && !self.scene.dynamics.allow_unstable => {
                        spec.refused = Some(format!(
                            "refused: dt = {dt:.4e} is beyond the stability limit {limit:.4e} of {} (stiffest rate x dt = {:.3})",
                            kind.name(),
                            self.probe.stiffest.0 * dt
                        ));
                    }
                    Err(e) => return Err(ctx(e)),
                }
                specs.push(spec);
            }
        }
        Ok(specs)
    }

    /// Per spectrum bin: the closed-form relative bias of S at dt, avg(S r)/avg(S) - 1
    /// with r = variance_ratio(scheme, rate dt) per mode and the measurement's weights.
    pub fn closed_form_bias(&self, kind: IntegratorKind, dt: f64) -> Option<Vec<f64>> {
        let bins = self.bins.as_ref()?;
        let scheme = match kind {
            IntegratorKind::Exact => return Some(vec![0.0; bins.len()]),
            IntegratorKind::EulerMaruyama => Scheme::EulerMaruyama,
            IntegratorKind::Heun => Scheme::Heun,
            _ => return None,
        };
        let rates = self.height_rates.as_ref()?;
        let s = &self.s_mode;
        let num = bins.average(|m| {
            let x = rates[m] * dt;
            if x < 2.0 {
                s[m] * variance_ratio(scheme, x)
            } else {
                f64::NAN
            }
        });
        let den = bins.average(|m| s[m]);
        Some(num.iter().zip(&den).map(|(n, d)| n / d - 1.0).collect())
    }

    /// Complex-mode updates of a row (every dt for explicit schemes; about one per
    /// observation time for exact).
    fn planned_updates(&self, spec: &RowSpec) -> u64 {
        let comps = self.probe.model.components().len() as u64;
        let per = if spec.kind.is_explicit() {
            spec.steps + spec.equilibration
        } else {
            self.probe.n_observation_times() + u64::from(spec.equilibration > 0)
        };
        comps * self.probe.modes.len() as u64 * per * self.scene.run.replicas
    }

    /// Run every row. `log` receives one line per run.
    pub fn sweep(
        &self,
        integrators: &[IntegratorKind],
        dts: &[f64],
        log: &mut dyn FnMut(&str),
    ) -> Result<Sweep> {
        let specs = self.plan_rows(integrators, dts)?;
        self.run_rows(specs, log)
    }

    fn run_rows(&self, specs: Vec<RowSpec>, log: &mut dyn FnMut(&str)) -> Result<Sweep> {
        let total = specs.len();
        let mut rows = Vec::with_capacity(total);
        for (i, spec) in specs.into_iter().enumerate() {
            let row = self.run_row(spec)?;
            log(&format!(
                "[{}/{total}] {} dt = {:.4e}: {}",
                i + 1,
                row.integrator.name(),
                row.dt,
                if row.stable {
                    format!(
                        "{} steps, {:.2} s, s_err_max {:.3e}, noise floor {:.3e}",
                        row.steps, row.wall_s, row.s_err_max, row.noise_floor
                    )
                } else {
                    row.note.clone()
                }
            ));
            rows.push(row);
        }
        let mut kinds: Vec<IntegratorKind> = Vec::new();
        for r in &rows {
            if !kinds.contains(&r.integrator) {
                kinds.push(r.integrator);
            }
        }
        let summaries: Vec<SchemeSummary> = kinds
            .iter()
            .map(|&k| {
                let mine: Vec<&Row> = rows.iter().filter(|r| r.integrator == k).collect();
                let (dt_at, at_floor, note) = crossing(k, &mine, self.closed_form_note.as_deref());
                SchemeSummary {
                    integrator: k,
                    dt_limit: self.dt_limit(k),
                    dt_bias_at_floor: dt_at,
                    at_floor,
                    note,
                }
            })
            .collect();
        for r in rows.iter_mut() {
            if let Some(s) = summaries.iter().find(|s| s.integrator == r.integrator) {
                r.dt_bias_at_floor = s.dt_bias_at_floor;
            }
        }
        Ok(Sweep { rows, summaries })
    }

    fn run_row(&self, spec: RowSpec) -> Result<Row> {
        let kind = spec.kind;
        let dt = spec.dt;
        let mut row = Row {
            integrator: kind,
            dt,
            wall_s: f64::NAN,
            mode_updates_per_s: f64::NAN,
            s_err_max: f64::NAN,
            s_err_rms: f64::NAN,
            noise_floor: f64::NAN,
            rate_err: f64::NAN,
            stable: false,
            steps: spec.steps,
            every: spec.every,
            obs_interval: spec.every as f64 * dt,
            mode_updates: self.planned_updates(&spec),
            s_bias_closed_form: f64::NAN,
            s_bias_measured: f64::NAN,
            s_bias_measured_err: f64::NAN,
            alpha_err: f64::NAN,
            rate_noise_floor: f64::NAN,
            dt_limit: self.dt_limit(kind),
            rate_dt_max: self.probe.stiffest.0 * dt,
            dt_bias_at_floor: f64::NAN,
            min_blocks: 0,
            note: String::new(),
        };
        let mut notes = spec.notes;
        if let Some(why) = spec.refused {
            row.note = why;
            return Ok(row);
        }
        let scene = scene::load(&self.path, &spec.overrides)?;
        let plan = Plan::new(scene)?;
        row.mode_updates = plan.mode_updates_per_replica() * self.scene.run.replicas;
        let start = std::time::Instant::now();
        let outcome = match ensemble::run(&plan, 0..self.scene.run.replicas, &ProgressBar::hidden())
        {
            Ok(o) => o,
            Err(Error::Runtime(msg)) => {
                row.wall_s = start.elapsed().as_secs_f64();
                let short: String = msg.split(';').next().unwrap_or(&msg).into();
                notes.insert(0, format!("blew up: {short}"));
                row.note = notes.join("; ");
                return Ok(row);
            }
            Err(e) => return Err(e),
        };
        row.stable = true;
        row.wall_s = outcome.wall_seconds;
        row.mode_updates = outcome.mode_updates;
        row.mode_updates_per_s = outcome.mode_updates as f64 / outcome.wall_seconds.max(1e-9);
        let cf = self.closed_form_bias(kind, dt);
        self.measure(&mut row, &outcome.sections, cf.as_deref());
        if let Some(n) = &self.closed_form_note
            && kind.is_explicit()
        {
            notes.push(n.clone());
        }
        row.note = notes.join("; ");
        Ok(row)
    }

    fn measure(&self, row: &mut Row, sections: &[Section], cf: Option<&[f64]>) {
        let find = |g: &str| sections.iter().find(|s| s.group == g);
        if let Some(sec) = find("spectrum")
            && let (Some(s), Some(e), Some(th)) =
                (sec.f64("S"), sec.f64("S_err"), sec.f64("S_theory"))
        {
            let rel: Vec<f64> = s.iter().zip(th).map(|(s, t)| (s - t) / t).collect();
            let good: Vec<f64> = rel.iter().copied().filter(|x| x.is_finite()).collect();
            row.s_err_max = good.iter().map(|x| x.abs()).fold(f64::NAN, f64::max);
            row.s_err_rms = if good.is_empty() {
                f64::NAN
            } else {
                (good.iter().map(|x| x * x).sum::<f64>() / good.len() as f64).sqrt()
            };
            row.noise_floor = s
                .iter()
                .zip(e)
                .map(|(s, e)| e / s)
                .filter(|x| x.is_finite())
                .fold(f64::NAN, f64::max);
            row.min_blocks = u64s(sec, "blocks")
                .and_then(|b| b.iter().copied().min())
                .unwrap_or(0);
            // The comparison bin: where the closed-form bias is largest (ties,
            // e.g. the exact integrator's zeros, go to the largest q).
            let q = sec.f64("q").unwrap_or(&[]);
            let key = |b: usize| {
                (
                    cf.map(|c| c[b].abs())
                        .filter(|x| x.is_finite())
                        .unwrap_or(0.0),
                    q.get(b).copied().unwrap_or(0.0),
                )
            };
            if let Some(j) = (0..s.len()).max_by(|&a, &b| {
                key(a)
                    .partial_cmp(&key(b))
                    .unwrap_or(std::cmp::Ordering::Equal)
            }) {
                row.s_bias_closed_form = cf.map(|c| c[j]).unwrap_or(f64::NAN);
                row.s_bias_measured = rel[j];
                row.s_bias_measured_err = e[j] / th[j];
            }
        }
        if let Some(sec) = find("correlation")
            && let (Some(r), Some(re), Some(th)) =
                (sec.f64("rate"), sec.f64("rate_err"), sec.f64("rate_theory"))
        {
            let ok = |i: &usize| r[*i].is_finite() && th[*i].is_finite() && th[*i] > 0.0;
            let idx: Vec<usize> = (0..r.len()).filter(ok).collect();
            row.rate_err = idx
                .iter()
                .map(|&i| ((r[i] - th[i]) / th[i]).abs())
                .fold(f64::NAN, f64::max);
            row.rate_noise_floor = idx
                .iter()
                .map(|&i| (re[i] / r[i]).abs())
                .filter(|x| x.is_finite())
                .fold(f64::NAN, f64::max);
        }
        if let Some(sec) = find("scattering")
            && let (Some(a), Some(th)) = (sec.f64("fit_alpha"), sec.f64("alpha_theory"))
        {
            row.alpha_err = a
                .iter()
                .zip(th)
                .map(|(a, t)| ((a - t) / t).abs())
                .filter(|x| x.is_finite())
                .fold(f64::NAN, f64::max);
        }
    }
}

fn u64s<'a>(sec: &'a Section, name: &str) -> Option<&'a [u64]> {
    sec.datasets
        .iter()
        .find(|(n, _)| n == name)
        .and_then(|(_, d)| match d {
            Data::U64(v) => Some(v.as_slice()),
            _ => None,
        })
}

/// Where a scheme's closed-form bias crosses its noise floor: the first pair of
/// stable runs (in dt) with bias below the floor and then above it, interpolated
/// in log dt on log(bias/floor). Returns (dt, (wall_s, floor) there, note).
fn crossing(
    kind: IntegratorKind,
    rows: &[&Row],
    unavailable: Option<&str>,
) -> (f64, Option<(f64, f64)>, String) {
    if kind == IntegratorKind::Exact {
        return (f64::NAN, None, "unbiased at every dt".into());
    }
    if unavailable.is_some() {
        return (f64::NAN, None, "closed-form bias not available".into());
    }
    let mut pts: Vec<&Row> = rows
        .iter()
        .copied()
        .filter(|r| r.stable && r.s_bias_closed_form.is_finite() && r.noise_floor > 0.0)
        .collect();
    pts.sort_by(|a, b| a.dt.total_cmp(&b.dt));
    if pts.is_empty() {
        return (f64::NAN, None, "no stable run with a spectrum".into());
    }
    let g = |r: &Row| (r.s_bias_closed_form.abs() / r.noise_floor).ln();
    for w in pts.windows(2) {
        let (g0, g1) = (g(w[0]), g(w[1]));
        if g0.is_finite() && g0 <= 0.0 && g1 > 0.0 {
            let f = g0 / (g0 - g1);
            let lerp = |a: f64, b: f64| (a.ln() + f * (b.ln() - a.ln())).exp();
            let dt = lerp(w[0].dt, w[1].dt);
            return (
                dt,
                Some((
                    lerp(w[0].wall_s, w[1].wall_s),
                    lerp(w[0].noise_floor, w[1].noise_floor),
                )),
                format!(
                    "bias = noise floor at dt = {dt:.4e} (stiffest rate x dt = {:.3e}), between the runs at {:.4e} and {:.4e}",
                    w[0].rate_dt_max * dt / w[0].dt,
                    w[0].dt,
                    w[1].dt
                ),
            );
        }
    }
    let (first, last) = (pts[0], pts[pts.len() - 1]);
    if g(first) > 0.0 {
        (
            f64::NAN,
            None,
            format!(
                "bias above the noise floor already at the smallest stable dt {:.4e}: not bracketed",
                first.dt
            ),
        )
    } else {
        (
            f64::NAN,
            None,
            format!(
                "bias below the noise floor at every stable dt up to {:.4e}: not bracketed",
                last.dt
            ),
        )
    }
}

fn num(x: f64) -> String {
    if x.is_nan() {
        "NaN".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{x:.6e}")
    }
}

/// The CSV text: header `COLUMNS`, one row per (integrator, dt).
pub fn csv(rows: &[Row]) -> String {
    let mut out = COLUMNS.join(",");
    out.push('\n');
    for r in rows {
        let f = [
            r.integrator.name().to_string(),
            format!("{:e}", r.dt),
            num(r.wall_s),
            num(r.mode_updates_per_s),
            num(r.s_err_max),
            num(r.s_err_rms),
            num(r.noise_floor),
            num(r.rate_err),
            r.stable.to_string(),
            r.steps.to_string(),
            r.every.to_string(),
            num(r.obs_interval),
            r.mode_updates.to_string(),
            num(r.s_bias_closed_form),
            num(r.s_bias_measured),
            num(r.s_bias_measured_err),
            num(r.alpha_err),
            num(r.rate_noise_floor),
            num(r.dt_limit),
            num(r.rate_dt_max),
            num(r.dt_bias_at_floor),
            r.min_blocks.to_string(),
            format!("\"{}\"", r.note.replace('"', "\"\"")),
        ];
        out += &f.join(",");
        out.push('\n');
    }
    out
}

/// The `tradeoff` group: one dataset per column, names and notes as string attributes.
pub fn section(base: &Base, sweep: &Sweep) -> Section {
    let rows = &sweep.rows;
    let mut sec = Section::new("tradeoff");
    let f = |g: fn(&Row) -> f64| Data::F64(rows.iter().map(g).collect());
    let u = |g: fn(&Row) -> u64| Data::U64(rows.iter().map(g).collect());
    let cols: Vec<(&str, Data)> = vec![
        ("dt", f(|r| r.dt)),
        ("wall_s", f(|r| r.wall_s)),
        ("mode_updates_per_s", f(|r| r.mode_updates_per_s)),
        ("s_err_max", f(|r| r.s_err_max)),
        ("s_err_rms", f(|r| r.s_err_rms)),
        ("noise_floor", f(|r| r.noise_floor)),
        ("rate_err", f(|r| r.rate_err)),
        ("stable", u(|r| u64::from(r.stable))),
        ("steps", u(|r| r.steps)),
        ("every", u(|r| r.every)),
        ("obs_interval", f(|r| r.obs_interval)),
        ("mode_updates", u(|r| r.mode_updates)),
        ("s_bias_closed_form", f(|r| r.s_bias_closed_form)),
        ("s_bias_measured", f(|r| r.s_bias_measured)),
        ("s_bias_measured_err", f(|r| r.s_bias_measured_err)),
        ("alpha_err", f(|r| r.alpha_err)),
        ("rate_noise_floor", f(|r| r.rate_noise_floor)),
        ("dt_limit", f(|r| r.dt_limit)),
        ("rate_dt_max", f(|r| r.rate_dt_max)),
        ("dt_bias_at_floor", f(|r| r.dt_bias_at_floor)),
        ("min_blocks", u(|r| r.min_blocks)),
    ];
    for (n, d) in cols {
        sec.datasets.push((n.into(), d));
    }
    let names: Vec<&str> = rows.iter().map(|r| r.integrator.name()).collect();
    sec.string_attrs
        .push(("integrator".into(), names.join(",")));
    let notes: Vec<String> = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| !r.note.is_empty())
        .map(|(i, r)| format!("row {i}: {}", r.note))
        .collect();
    sec.string_attrs.push(("notes".into(), notes.join("\n")));
    sec.string_attrs
        .push(("columns".into(), COLUMNS_DOC.into()));
    sec.string_attrs.push((
        "method".into(),
        "each run: the scene's seed and replicas over the scene's simulated time (steps x dt), observers' every scaled by dt0/dt (at least 1)".into(),
    ));
    for s in &sweep.summaries {
        sec.attrs
            .push((format!("dt_limit_{}", s.integrator.name()), s.dt_limit));
        sec.attrs.push((
            format!("dt_bias_at_floor_{}", s.integrator.name()),
            s.dt_bias_at_floor,
        ));
        sec.string_attrs
            .push((format!("summary_{}", s.integrator.name()), s.note.clone()));
    }
    sec.attrs.push(("simulated_time".into(), base.duration()));
    sec.attrs
        .push(("stiffest_rate".into(), base.probe.stiffest.0));
    sec.attrs
        .push(("slowest_rate".into(), base.probe.slowest.0));
    sec
}

/// Root attributes: the run's usual meta, with what varies per row said so.
pub fn meta(base: &Base, integrators: &[IntegratorKind]) -> h5::Meta {
    let mut m = crate::cli::meta(&base.probe, 0..base.scene.run.replicas);
    let list: Vec<&str> = integrators.iter().map(|k| k.name()).collect();
    for (k, v) in m.strings.iter_mut() {
        match k.as_str() {
            "scene" => *v = base.scene.resolved.clone(),
            "overrides" => *v = base.scene.overrides.join("\n"),
            "integrator" => *v = list.join(","),
            "stepping" => {
                *v = "per run: exact jumps between observation times (independent draws for static-only scenes) for exact, every dt for explicit schemes".into()
            }
            _ => {}
        }
    }
    for (k, _) in m.numbers.iter_mut() {
        if k == "dt" {
            *k = "scene_dt".into();
        }
    }
    m.strings.push(("command".into(), "tradeoff".into()));
    m
}

/// The printed table and the per-scheme summary.
pub fn table(base: &Base, sweep: &Sweep) -> String {
    let s = &base.scene;
    let mut r = format!(
        "flicker {} tradeoff: scene {} ({}), {}x{} grid, {} kinetics; {} replicas, seed {}, simulated time {:.4e} per replica (scene: {} steps x dt {:.4e}); stiffest rate {:.4e}, slowest {:.4e}\n",
        crate::VERSION,
        s.name,
        base.path.display(),
        s.box_.n,
        s.box_.n,
        s.dynamics.kinetics.name(),
        s.run.replicas,
        s.run.seed,
        base.duration(),
        s.run.steps,
        s.dynamics.dt,
        base.probe.stiffest.0,
        base.probe.slowest.0
    );
    let has_alpha = sweep.rows.iter().any(|r| r.alpha_err.is_finite());
    r += &format!(
        "{:<15} {:>10} {:>7} {:>9} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>19} {:>9}{} {:>6}\n",
        "integrator",
        "dt",
        "rate*dt",
        "steps",
        "wall_s",
        "updates/s",
        "s_err_max",
        "s_err_rms",
        "floor",
        "bias_cf",
        "bias_measured",
        "rate_err",
        if has_alpha {
            format!(" {:>9}", "alpha_err")
        } else {
            String::new()
        },
        "stable"
    );
    let mut notes = Vec::new();
    for (i, row) in sweep.rows.iter().enumerate() {
        let pct = |x: f64| {
            if x.is_finite() {
                format!("{:.3}%", 100.0 * x)
            } else {
                "-".into()
            }
        };
        let measured = if row.s_bias_measured.is_finite() {
            format!(
                "{:+.3}±{:.3}%",
                100.0 * row.s_bias_measured,
                100.0 * row.s_bias_measured_err
            )
        } else {
            "-".into()
        };
        let cf = if row.s_bias_closed_form.is_finite() {
            format!("{:+.3}%", 100.0 * row.s_bias_closed_form)
        } else {
            "-".into()
        };
        let mark = if row.note.is_empty() {
            String::new()
        } else {
            notes.push(format!("  [{}] {}", i + 1, row.note));
            format!(" [{}]", i + 1)
        };
        r += &format!(
            "{:<15} {:>10.4e} {:>7.3} {:>9} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>19} {:>9}{} {:>6}{mark}\n",
            row.integrator.name(),
            row.dt,
            row.rate_dt_max,
            row.steps,
            if row.wall_s.is_finite() {
                format!("{:.3}", row.wall_s)
            } else {
                "-".into()
            },
            if row.mode_updates_per_s.is_finite() {
                format!("{:.3e}", row.mode_updates_per_s)
            } else {
                "-".into()
            },
            pct(row.s_err_max),
            pct(row.s_err_rms),
            pct(row.noise_floor),
            cf,
            measured,
            pct(row.rate_err),
            if has_alpha {
                format!(" {:>9}", pct(row.alpha_err))
            } else {
                String::new()
            },
            if row.stable { "yes" } else { "NO" }
        );
    }
    r += "  rate*dt: stiffest rate x dt; floor: largest S_err/S (the run's noise floor); bias_cf: closed-form relative bias of S in the bin where it is largest; bias_measured: (S - S_theory)/S_theory there ± S_err/S_theory\n";
    for s in &sweep.summaries {
        r += &format!(
            "{}: stability limit dt < {}; {}\n",
            s.integrator.name(),
            if s.dt_limit.is_finite() {
                format!("{:.4e}", s.dt_limit)
            } else {
                "inf (any dt)".into()
            },
            s.note
        );
    }
    if !notes.is_empty() {
        r += "notes:\n";
        r += &notes.join("\n");
        r += "\n";
    }
    r
}

/// Default output folder: `results/<scene name>-tradeoff/`.
pub fn default_dir(scene: &Scene) -> PathBuf {
    Path::new("results").join(format!("{}-tradeoff", scene.name))
}

/// `flicker tradeoff` from parsed arguments (inside the thread pool).
pub fn command(a: &TradeoffArgs) -> Result<()> {
    let integrators = parse_integrators(&a.integrators)?;
    let dts = match (&a.dt, &a.dt_range) {
        (Some(_), Some(_)) => {
            return Err(Error::input(
                "--dt and --dt-range: give one or the other, not both",
            ));
        }
        (Some(l), None) => Some(parse_dt_list(l)?),
        (None, Some(r)) => Some(parse_dt_range(r)?),
        (None, None) => None,
    };
    let base = Base::load(&a.scene.scene, &a.scene.set)?;
    let dts = dts.unwrap_or_else(|| base.default_dts());
    let specs = base.plan_rows(&integrators, &dts)?;
    let dir = a.out.clone().unwrap_or_else(|| default_dir(&base.scene));
    let (csv_path, h5_path, svg_path) = (
        dir.join("tradeoff.csv"),
        dir.join("tradeoff.h5"),
        dir.join("tradeoff.svg"),
    );
    for p in [&csv_path, &h5_path, &svg_path] {
        crate::io::prepare_output(p, a.force)?;
    }
    let updates: u64 = specs
        .iter()
        .filter(|s| s.refused.is_none())
        .map(|s| base.planned_updates(s))
        .sum();
    eprintln!(
        "flicker tradeoff: {} runs ({} integrators x {} dt), about {:.3e} mode-updates ({:.0} s at 1e8 per second per thread on {} threads)",
        specs.len(),
        integrators.len(),
        dts.len(),
        updates as f64,
        updates as f64 / 1e8 / rayon::current_num_threads() as f64,
        rayon::current_num_threads()
    );
    let sweep = base.run_rows(specs, &mut |m| eprintln!("tradeoff {m}"))?;
    h5::write(
        &h5_path,
        &meta(&base, &integrators),
        &[section(&base, &sweep)],
        a.force,
    )?;
    crate::io::write_text(&csv_path, &csv(&sweep.rows))?;
    crate::io::write_text(&svg_path, &figure(&base, &sweep))?;
    print!("{}", table(&base, &sweep));
    println!(
        "Wrote {}, {} and {}",
        csv_path.display(),
        h5_path.display(),
        svg_path.display()
    );
    Ok(())
}

// ---------------------------------------------------------------- figure

const PW: f64 = 540.0;
const PH: f64 = 440.0;
const MARGIN: (f64, f64, f64, f64) = (70.0, 20.0, 40.0, 50.0); // left, right, top, bottom

fn color(k: IntegratorKind) -> &'static str {
    match k {
        IntegratorKind::Exact => "#1f77b4",
        IntegratorKind::EulerMaruyama => "#d62728",
        IntegratorKind::Heun => "#2ca02c",
        _ => "#9467bd",
    }
}

fn esc(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A log10 axis mapped onto pixels [a, b].
struct Axis {
    lo: f64,
    hi: f64,
    a: f64,
    b: f64,
}

impl Axis {
    fn new(vals: impl Iterator<Item = f64>, a: f64, b: f64) -> Axis {
        let (mut lo, mut hi) = vals
            .filter(|v| v.is_finite() && *v > 0.0)
            .fold((f64::INFINITY, 0.0f64), |(l, h), v| (l.min(v), h.max(v)));
        if hi <= 0.0 {
            (lo, hi) = (1.0, 10.0);
        }
        let (l, mut h) = (lo.log10().floor(), hi.log10().ceil());
        if h <= l {
            h = l + 1.0;
        }
        Axis { lo: l, hi: h, a, b }
    }
    fn px(&self, v: f64) -> f64 {
        let t = ((v.log10() - self.lo) / (self.hi - self.lo)).clamp(-0.02, 1.02);
        self.a + t * (self.b - self.a)
    }
}

/// Frame, decade grid, tick labels and axis titles of one panel.
fn frame(s: &mut String, title: &str, xlabel: &str, ylabel: &str, xa: &Axis, ya: &Axis) {
    let (x0, x1, y0, y1) = (xa.a, xa.b, ya.b, ya.a); // y0 top, y1 bottom
    *s += &format!(
        "<rect x='{x0}' y='{y0}' width='{}' height='{}' fill='none' stroke='#333'/>\n",
        x1 - x0,
        y1 - y0
    );
    *s += &format!(
        "<text x='{}' y='24' font-size='14' text-anchor='middle'>{}</text>\n",
        (x0 + x1) / 2.0,
        esc(title)
    );
    for d in xa.lo as i32..=xa.hi as i32 {
        let x = xa.px(10f64.powi(d));
        *s += &format!("<line x1='{x:.1}' y1='{y0}' x2='{x:.1}' y2='{y1}' stroke='#ddd'/>\n");
        *s += &format!(
            "<text x='{x:.1}' y='{}' font-size='11' text-anchor='middle'>1e{d}</text>\n",
            y1 + 16.0
        );
    }
    for d in ya.lo as i32..=ya.hi as i32 {
        let y = ya.px(10f64.powi(d));
        *s += &format!("<line x1='{x0}' y1='{y:.1}' x2='{x1}' y2='{y:.1}' stroke='#ddd'/>\n");
        *s += &format!(
            "<text x='{}' y='{:.1}' font-size='11' text-anchor='end'>1e{d}</text>\n",
            x0 - 4.0,
            y + 4.0
        );
    }
    *s += &format!(
        "<text x='{}' y='{}' font-size='12' text-anchor='middle'>{}</text>\n",
        (x0 + x1) / 2.0,
        y1 + 36.0,
        esc(xlabel)
    );
    let (lx, ly) = (x0 - 52.0, (y0 + y1) / 2.0);
    *s += &format!(
        "<text x='{lx}' y='{ly}' font-size='12' text-anchor='middle' transform='rotate(-90 {lx} {ly})'>{}</text>\n",
        esc(ylabel)
    );
}

fn polyline(pts: &[(f64, f64)], stroke: &str, dash: Option<&str>, width: f64) -> String {
    if pts.len() < 2 {
        return String::new();
    }
    let p: Vec<String> = pts.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
    format!(
        "<polyline points='{}' fill='none' stroke='{stroke}' stroke-width='{width}'{}/>\n",
        p.join(" "),
        dash.map(|d| format!(" stroke-dasharray='{d}'"))
            .unwrap_or_default()
    )
}

fn cross(x: f64, y: f64, c: &str) -> String {
    format!(
        "<path d='M{:.1},{:.1} L{:.1},{:.1} M{:.1},{:.1} L{:.1},{:.1}' stroke='{c}' stroke-width='2'/>\n",
        x - 5.0,
        y - 5.0,
        x + 5.0,
        y + 5.0,
        x - 5.0,
        y + 5.0,
        x + 5.0,
        y - 5.0
    )
}

fn diamond(x: f64, y: f64, c: &str) -> String {
    format!(
        "<path d='M{x:.1},{:.1} L{:.1},{y:.1} L{x:.1},{:.1} L{:.1},{y:.1} Z' fill='white' stroke='{c}' stroke-width='2'/>\n",
        y - 7.0,
        x + 7.0,
        y + 7.0,
        x - 7.0
    )
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The Pareto figure (error vs cost) and, beside it, error vs dt with the closed-form
/// bias, the noise floor and the stability limit; legend and caption underneath.
pub fn figure(base: &Base, sweep: &Sweep) -> String {
    let rows = &sweep.rows;
    let kinds: Vec<IntegratorKind> = sweep.summaries.iter().map(|s| s.integrator).collect();
    // Cost of runs that did not run: their mode-updates at the scheme's median speed.
    let speed = |k: IntegratorKind| {
        median(
            rows.iter()
                .filter(|r| r.integrator == k && r.stable)
                .map(|r| r.mode_updates_per_s)
                .collect(),
        )
    };
    let cost = |r: &Row| {
        if r.wall_s.is_finite() {
            r.wall_s
        } else {
            r.mode_updates as f64 / speed(r.integrator)
        }
    };
    let floor = median(
        rows.iter()
            .filter(|r| r.stable)
            .map(|r| r.noise_floor)
            .collect(),
    );
    let stable = |r: &&Row| r.stable && r.s_err_max.is_finite() && r.s_err_max > 0.0;
    let measured: Vec<f64> = rows
        .iter()
        .filter(stable)
        .flat_map(|r| [r.s_err_max, r.noise_floor])
        .chain(std::iter::once(floor))
        .collect();
    let closed: Vec<f64> = rows
        .iter()
        .filter(stable)
        .map(|r| r.s_bias_closed_form.abs())
        .filter(|v| *v > 0.0)
        .collect();
    let (l, r_, t, b) = MARGIN;
    let ya1 = Axis::new(measured.iter().copied(), PH - b, t);
    let ya2 = Axis::new(measured.iter().chain(&closed).copied(), PH - b, t);
    let xa1 = Axis::new(rows.iter().map(cost), l, PW - r_);
    let xa2 = Axis::new(rows.iter().map(|r| r.dt), PW + l, 2.0 * PW - r_);
    let height = PH + 60.0;
    let mut s = format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{}' height='{height}' font-family='sans-serif'>\n<rect width='100%' height='100%' fill='white'/>\n",
        2.0 * PW
    );
    frame(
        &mut s,
        "error vs cost (Pareto)",
        "wall time per run [s]",
        "s_err_max = max |S - S_theory|/S_theory",
        &xa1,
        &ya1,
    );
    frame(
        &mut s,
        "error vs time step",
        "dt",
        "s_err_max (solid), closed-form |bias| (dashed)",
        &xa2,
        &ya2,
    );
    if floor.is_finite() {
        for (xa, ya) in [(&xa1, &ya1), (&xa2, &ya2)] {
            let y = ya.px(floor);
            s += &polyline(&[(xa.a, y), (xa.b, y)], "#777", Some("6,4"), 1.2);
        }
        s += &format!(
            "<text x='{:.1}' y='{:.1}' font-size='11' fill='#555'>noise floor {:.2}%</text>\n",
            xa1.a + 4.0,
            ya1.px(floor) - 5.0,
            100.0 * floor
        );
    }
    let limit = base.limit_em.min(base.limit_heun);
    if kinds.iter().any(|k| k.is_explicit()) && limit.is_finite() {
        let x = xa2.px(limit);
        let y = ya2.a - 6.0;
        s += &polyline(&[(x, ya2.a), (x, ya2.b)], "#444", Some("2,3"), 1.2);
        s += &format!(
            "<text x='{:.1}' y='{y:.1}' font-size='11' fill='#444' transform='rotate(-90 {:.1} {y:.1})'>stability limit {:.3e}</text>\n",
            x - 4.0,
            x - 4.0,
            limit
        );
    }
    for &k in &kinds {
        let c = color(k);
        let mut mine: Vec<&Row> = rows.iter().filter(|r| r.integrator == k).collect();
        mine.sort_by(|a, b| a.dt.total_cmp(&b.dt));
        let ok: Vec<&Row> = mine.iter().copied().filter(stable).collect();
        let p1: Vec<(f64, f64)> = ok
            .iter()
            .map(|r| (xa1.px(r.wall_s), ya1.px(r.s_err_max)))
            .collect();
        let p2: Vec<(f64, f64)> = ok
            .iter()
            .map(|r| (xa2.px(r.dt), ya2.px(r.s_err_max)))
            .collect();
        s += &polyline(&p1, c, None, 1.5);
        s += &polyline(&p2, c, None, 1.5);
        for &(x, y) in p1.iter().chain(&p2) {
            s += &format!("<circle cx='{x:.1}' cy='{y:.1}' r='3' fill='{c}'/>\n");
        }
        if k.is_explicit() {
            let cf: Vec<(f64, f64)> = ok
                .iter()
                .filter(|r| r.s_bias_closed_form.abs() > 0.0)
                .map(|r| (xa2.px(r.dt), ya2.px(r.s_bias_closed_form.abs())))
                .collect();
            s += &polyline(&cf, c, Some("5,3"), 1.2);
        }
        for r in mine.iter().filter(|r| !r.stable) {
            // No stable run of this scheme to estimate a cost from: the right edge.
            let x = if cost(r).is_finite() {
                xa1.px(cost(r))
            } else {
                xa1.b - 8.0
            };
            s += &cross(x, ya1.b + 8.0, c);
            s += &cross(xa2.px(r.dt), ya2.b + 8.0, c);
        }
        if let Some(sum) = sweep.summaries.iter().find(|x| x.integrator == k)
            && let Some((w, f)) = sum.at_floor
        {
            s += &diamond(xa1.px(w), ya1.px(f), c);
            s += &diamond(xa2.px(sum.dt_bias_at_floor), ya2.px(f), c);
            s += &format!(
                "<text x='{:.1}' y='{:.1}' font-size='10' fill='{c}'>dt {:.2e}</text>\n",
                xa2.px(sum.dt_bias_at_floor) + 9.0,
                ya2.px(f) + 16.0,
                sum.dt_bias_at_floor
            );
        }
    }
    // Legend strip under the panels.
    let (mut lx, ly) = (l, PH + 16.0);
    for &k in &kinds {
        s += &polyline(
            &[(lx, ly - 4.0), (lx + 22.0, ly - 4.0)],
            color(k),
            None,
            2.0,
        );
        s += &format!(
            "<circle cx='{:.1}' cy='{:.1}' r='3' fill='{}'/>\n",
            lx + 11.0,
            ly - 4.0,
            color(k)
        );
        s += &format!(
            "<text x='{:.1}' y='{ly:.1}' font-size='11'>{}</text>\n",
            lx + 28.0,
            k.name()
        );
        lx += 40.0 + 7.0 * k.name().len() as f64;
    }
    let items: [(&str, &str); 3] = [
        ("cross", "unstable (cost: estimated)"),
        ("diamond", "closed-form bias = noise floor"),
        ("dash", "noise floor (median of max S_err/S)"),
    ];
    for (what, text) in items {
        match what {
            "cross" => s += &cross(lx + 11.0, ly - 4.0, "#333"),
            "diamond" => s += &diamond(lx + 11.0, ly - 4.0, "#333"),
            _ => {
                s += &polyline(
                    &[(lx, ly - 4.0), (lx + 22.0, ly - 4.0)],
                    "#777",
                    Some("6,4"),
                    1.2,
                )
            }
        }
        s += &format!(
            "<text x='{:.1}' y='{ly:.1}' font-size='11'>{}</text>\n",
            lx + 28.0,
            esc(text)
        );
        lx += 40.0 + 5.6 * text.len() as f64;
    }
    let sc = &base.scene;
    s += &format!(
        "<text x='10' y='{}' font-size='11' fill='#555'>{}</text>\n</svg>\n",
        PH + 40.0,
        esc(&format!(
            "flicker tradeoff: scene {} ({}x{}, {} kinetics), {} replicas, seed {} (the same for every run), simulated time {:.3e} per replica, stiffest rate {:.3e}",
            sc.name,
            sc.box_.n,
            sc.box_.n,
            sc.dynamics.kinetics.name(),
            sc.run.replicas,
            sc.run.seed,
            base.duration(),
            base.probe.stiffest.0
        ))
    );
    s
}

/// `--set` list with only the last entry of each key (scenes refuse a key set twice).
fn last_of_each_key(sets: Vec<String>) -> Vec<String> {
    let key = |o: &str| o.split_once('=').map_or(o, |(k, _)| k).trim().to_string();
    let mut out: Vec<String> = Vec::with_capacity(sets.len());
    for o in sets {
        let k = key(&o);
        out.retain(|e| key(e) != k);
        out.push(o);
    }
    out
}

#[cfg(test)]
mod tests {
    /// The row's own settings replace the user's for the same key, in place of
    /// a list the scene would refuse.
    #[test]
    fn later_sets_replace_earlier_ones_of_the_same_key() {
        let sets = [
            "run.steps=4000",
            "box.n=32",
            "run.steps = 8000",
            "dynamics.dt=0.1",
        ]
        .map(String::from)
        .to_vec();
        assert_eq!(
            super::last_of_each_key(sets),
            ["box.n=32", "run.steps = 8000", "dynamics.dt=0.1"]
        );
    }
}
