//! Scene files: TOML text -> validated [`Scene`].
//!
//! One pass reads every key by its dotted path, checks its type and range, and
//! reports the first problem as one line naming the file, line, key and the allowed
//! range. Unknown keys are errors. Nothing downstream re-validates.

use crate::error::{Error, Result};
use std::collections::{BTreeSet, HashMap};
use std::path::Path;
use toml::{Table, Value};

pub mod area;
pub mod cylinder;

/// Which membrane model the scene asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelKind {
    ElasticSurface,
    Director,
    TwoSheet,
    Tethered,
}

impl ModelKind {
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::ElasticSurface => "elastic-surface",
            ModelKind::Director => "director",
            ModelKind::TwoSheet => "two-sheet",
            ModelKind::Tethered => "tethered",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KineticsKind {
    Rouse,
    Zimm,
    RouseZimm,
}

impl KineticsKind {
    pub fn name(self) -> &'static str {
        match self {
            KineticsKind::Rouse => "rouse",
            KineticsKind::Zimm => "zimm",
            KineticsKind::RouseZimm => "rouse+zimm",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntegratorKind {
    Exact,
    EulerMaruyama,
    Heun,
    /// Exponential Euler: harmonic part exact, nonlinear force explicit (tethered).
    Etd1,
    /// Exponential Runge–Kutta 2 (predictor–corrector, common noise) (tethered).
    Etd2,
    /// Metropolis-adjusted Langevin with the exact harmonic proposal (statics).
    Mala,
    /// Fourier-accelerated hybrid Monte Carlo (statics).
    Hmc,
}

impl IntegratorKind {
    pub fn name(self) -> &'static str {
        match self {
            IntegratorKind::Exact => "exact",
            IntegratorKind::EulerMaruyama => "euler-maruyama",
            IntegratorKind::Heun => "heun",
            IntegratorKind::Etd1 => "etd1",
            IntegratorKind::Etd2 => "etd2",
            IntegratorKind::Mala => "mala",
            IntegratorKind::Hmc => "hmc",
        }
    }
    /// Explicit in the harmonic part too (a stability limit on dt).
    pub fn is_explicit(self) -> bool {
        matches!(self, IntegratorKind::EulerMaruyama | IntegratorKind::Heun)
    }
    /// Metropolis-adjusted samplers: exact statics at any step, no physical dynamics.
    pub fn is_monte_carlo(self) -> bool {
        matches!(self, IntegratorKind::Mala | IntegratorKind::Hmc)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Initial {
    /// An exact draw of the equilibrium distribution (linear models).
    Equilibrium,
    /// h = 0 everywhere.
    Flat,
}

/// How wave vectors are grouped into radial bins.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bins {
    /// One bin per distinct |q| of the grid.
    Distinct,
    /// This many equal-width shells in |q| on (0, q_corner].
    Shells(usize),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Membrane {
    pub model: ModelKind,
    pub kappa: f64,
    pub tension: f64,
    pub kt: f64,
    /// The director model's extra parameters (None for the elastic surface).
    pub director: Option<DirectorSpec>,
    /// The two-sheet model's parameters (None for the one-sheet models).
    pub two_sheet: Option<TwoSheetSpec>,
    /// The tethered model's Lame coefficients (None for the other models).
    pub tethered: Option<TetheredSpec>,
}

/// In-plane elasticity of one sheet of the two-sheet model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SheetKind {
    /// Fluid bilayer: with `stretching` (area compressibility K_a) its longitudinal
    /// in-plane displacement costs K_a q^2; without, the sheet is laterally
    /// incompressible (its in-plane longitudinal velocity is zero).
    Fluid { stretching: Option<f64> },
    /// Harmonic polymerized network with Lame coefficients mu, lambda.
    Tethered { lame_mu: f64, lame_lambda: f64 },
}

/// One sheet of the two-sheet model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SheetSpec {
    pub kappa: f64,
    pub tension: f64,
    pub kind: SheetKind,
    /// Friction zeta = 1/L0 of the bare (permeation) mobility L0; None: impermeable
    /// (except under kinetics "rouse", where it is the free-draining friction).
    pub friction: Option<f64>,
}

impl SheetSpec {
    /// Longitudinal in-plane modulus B (energy B q^2 |u_L|^2), None if incompressible.
    pub fn longitudinal_modulus(&self) -> Option<f64> {
        match self.kind {
            SheetKind::Fluid { stretching } => stretching,
            SheetKind::Tethered {
                lame_mu,
                lame_lambda,
            } => Some(2.0 * lame_mu + lame_lambda),
        }
    }
}

/// Two flat sheets a mean distance `separation` apart (sheet 1 on top).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoSheetSpec {
    pub separation: f64,
    pub sheets: [SheetSpec; 2],
}

/// Lame coefficients of a tethered (polymerized) sheet, energy per area.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TetheredSpec {
    pub mu: f64,
    pub lambda: f64,
}

/// How the director moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DirectorDynamics {
    /// Adiabatically eliminated: always in equilibrium given the height.
    Slaved,
    /// eta1 do/dt = -dH/do + noise.
    Frictional { friction: f64 },
    /// eta0 d2o/dt2 = -eta1 do/dt - dH/do + noise (underdamped director).
    Inertial { friction: f64, inertia: f64 },
}

#[derive(Clone, Debug, PartialEq)]
pub struct DirectorSpec {
    /// k2, energy per area.
    pub tilt_modulus: f64,
    pub dynamics: DirectorDynamics,
}

#[derive(Clone, Debug, PartialEq)]
pub struct BoxSpec {
    pub n: usize,
    pub length: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Dynamics {
    pub kinetics: KineticsKind,
    pub viscosity: Option<f64>,
    pub friction: Option<f64>,
    /// Tethered model: Rouse friction of the in-plane phonons (default: `friction`).
    pub friction_inplane: Option<f64>,
    pub integrator: IntegratorKind,
    /// HMC: leapfrog steps per trajectory.
    pub hmc_steps: u64,
    /// Tethered model: phonons integrated out exactly (the h-only effective
    /// quartic model, `dynamics.phonons`), resolved from "auto".
    pub phonons_integrated: bool,
    pub dt: f64,
    /// Explicit opt-in to run an explicit scheme beyond its stability limit.
    pub allow_unstable: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    pub steps: u64,
    pub equilibration: u64,
    pub replicas: u64,
    pub seed: u64,
    pub initial: Initial,
    /// Tethered Langevin scenes: HMC trajectories (h alone, Fourier-accelerated,
    /// phonons drawn given h) between the start draw and the equilibration, with
    /// their leapfrog step and steps per trajectory. 0: none.
    pub presample: u64,
    pub presample_dt: f64,
    pub presample_steps: u64,
    /// How often to write the checkpoint; `None`: only when stopped by a signal.
    pub checkpoint_every: Option<crate::checkpoint::Every>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct SpectrumSpec {
    pub every: u64,
    pub bins: Bins,
    /// Director spectra too (director model only).
    pub director: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub struct CorrelationSpec {
    pub every: u64,
    pub max_lag: u64,
    pub bins: Bins,
    /// Director correlations too (frictional director model only).
    pub director: bool,
    /// Tethered: an independent statics run's HDF5 file whose height spectrum
    /// gives the first-cumulant rate of every bin (and the rate-fit windows).
    pub statics: Option<String>,
    /// Tethered with `statics`: the |q| range of the dynamic-exponent fit
    /// (None: the statics file's /anomalous/q_min, q_max).
    pub z_q_min: Option<f64>,
    pub z_q_max: Option<f64>,
    /// Tethered: the phonons' own correlations too (`/correlation/phonon_L`,
    /// `/correlation/phonon_T`), with their rates and, with `statics`, their
    /// dynamic exponent.
    pub phonons: bool,
    /// Tethered with `statics`: the height's rates from a control variate, a
    /// linear twin (each mode an exact Ornstein-Uhlenbeck process at its
    /// first-cumulant rate) driven by the run's own normals
    /// (`observe::correlation`, "The linear twin").
    pub twin: bool,
}

/// Height mean-square displacement of a membrane point.
#[derive(Clone, Debug, PartialEq)]
pub struct MsdSpec {
    pub every: u64,
    pub max_lag: u64,
}

/// Intermediate scattering function S(k,t) for momentum transfers k along the normal.
#[derive(Clone, Debug, PartialEq)]
pub struct ScatteringSpec {
    pub k: Vec<f64>,
    /// In-plane momentum transfers (tethered model: phonons u in real space).
    pub k_inplane: Option<Vec<f64>>,
    pub every: u64,
    pub max_lag: u64,
    /// Stretched-exponential fit window; None: chosen from the relaxation rates.
    pub fit_t_min: Option<f64>,
    pub fit_t_max: Option<f64>,
    /// Tethered: an independent statics run's HDF5 file (path as given, relative to
    /// the working directory) whose spectra give the first-cumulant prediction.
    pub statics: Option<String>,
}

/// Step-force response compared with the fluctuation–dissipation theorem.
#[derive(Clone, Debug, PartialEq)]
pub struct ResponseSpec {
    /// Static displacement of a forced mode in units of its thermal rms amplitude.
    pub amplitude: f64,
    pub every: u64,
    pub max_lag: u64,
    /// Bins with q_min <= |q| <= q_max carry the force.
    pub q_min: f64,
    pub q_max: f64,
}

/// Single-point power spectrum and flicker correlation length (two-sheet thickness).
#[derive(Clone, Debug, PartialEq)]
pub struct FlickerSpec {
    pub every: u64,
    /// Observations per periodogram segment.
    pub segment: u64,
    pub fit_omega_min: Option<f64>,
    pub fit_omega_max: Option<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Observe {
    pub flicker: Option<FlickerSpec>,
    pub spectrum: Option<SpectrumSpec>,
    pub correlation: Option<CorrelationSpec>,
    pub msd: Option<MsdSpec>,
    pub scattering: Option<ScatteringSpec>,
    pub response: Option<ResponseSpec>,
}

impl Observe {
    /// Whether any observer needs the trajectory (time correlations).
    pub fn dynamic(&self) -> bool {
        self.correlation.is_some()
            || self.flicker.is_some()
            || self.msd.is_some()
            || self.scattering.is_some()
            || self.response.is_some()
    }
    /// Whether an observer looks at the director field.
    pub fn director_observed(&self) -> bool {
        self.spectrum.as_ref().is_some_and(|s| s.director)
            || self.correlation.as_ref().is_some_and(|c| c.director)
    }
}

/// A validated scene. `resolved` is the TOML text of every key with defaults filled
/// in (and `--set` overrides applied): stored in every output file.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub name: String,
    pub file: String,
    pub membrane: Membrane,
    pub box_: BoxSpec,
    pub dynamics: Dynamics,
    pub run: Run,
    pub observe: Observe,
    pub overrides: Vec<String>,
    pub resolved: String,
}

impl Scene {
    /// Grid spacing a = L/n.
    pub fn spacing(&self) -> f64 {
        self.box_.length / self.box_.n as f64
    }
    pub fn area(&self) -> f64 {
        self.box_.length * self.box_.length
    }
    /// Smallest nonzero wave number 2 pi / L.
    pub fn q_min(&self) -> f64 {
        2.0 * std::f64::consts::PI / self.box_.length
    }
}

/// Read and validate a scene file, applying `--set KEY=VALUE` overrides first.
pub fn load(path: &Path, overrides: &[String]) -> Result<Scene> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => Error::input(format!("{file}: scene file not found")),
        _ => Error::input(format!("{file}: cannot read scene file: {e}")),
    })?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    parse(&text, &file, &name, overrides)
}

/// Parse scene text. `file` names the source in messages, `name` the scene.
pub fn parse(text: &str, file: &str, name: &str, overrides: &[String]) -> Result<Scene> {
    with_reader(text, file, overrides, |r| read_scene(r, name, overrides))
}

/// Parse TOML text, apply the overrides, refuse unknown keys, then hand the
/// key reader to `read`.
fn with_reader<T>(
    text: &str,
    file: &str,
    overrides: &[String],
    read: impl FnOnce(&Reader) -> Result<T>,
) -> Result<T> {
    let mut root: Table = toml::from_str(text).map_err(|e| {
        let line = e.span().map(|s| line_of(text, s.start));
        let msg = e
            .message()
            .lines()
            .next()
            .unwrap_or("invalid TOML")
            .to_string();
        match line {
            Some(l) => Error::input(format!("{file}:{l}: TOML syntax error: {msg}")),
            None => Error::input(format!("{file}: TOML syntax error: {msg}")),
        }
    })?;
    let mut lines = HashMap::new();
    if let Ok(spanned) = toml::de::DeTable::parse(text) {
        collect_lines(text, spanned.get_ref(), "", &mut lines);
    }
    let mut set_paths = BTreeSet::new();
    for o in overrides {
        let (key, _) = apply_override(&mut root, o, file)?;
        lines.remove(&key);
        if !set_paths.insert(key.clone()) {
            // Last-wins would hide a typo in a script's second --set.
            return Err(Error::input(format!(
                "{file}: --set {key} given more than once: give each key once"
            )));
        }
    }
    let r = Reader {
        file,
        root: &root,
        lines: &lines,
        set: &set_paths,
    };
    // Unknown keys first: a typo (`kapa`) is reported as itself, not as the key it hides.
    r.check_unknown()?;
    read(&r)
}

/// Every key a scene may contain, by dotted path. Tables are the prefixes.
const SCHEMA: &[&str] = &[
    "membrane.model",
    "membrane.kappa",
    "membrane.tension",
    "membrane.kT",
    "membrane.tilt_modulus",
    "membrane.separation",
    "membrane.sheet",
    "membrane.stretching",
    "membrane.lame_mu",
    "membrane.lame_lambda",
    "membrane.second.kappa",
    "membrane.second.tension",
    "membrane.second.sheet",
    "membrane.second.stretching",
    "membrane.second.lame_mu",
    "membrane.second.lame_lambda",
    "membrane.second.friction",
    "box.n",
    "box.length",
    "dynamics.kinetics",
    "dynamics.viscosity",
    "dynamics.friction",
    "dynamics.friction_inplane",
    "dynamics.integrator",
    "dynamics.hmc_steps",
    "dynamics.phonons",
    "dynamics.dt",
    "dynamics.allow_unstable",
    "dynamics.director",
    "dynamics.director_friction",
    "dynamics.director_inertia",
    "run.steps",
    "run.equilibration",
    "run.replicas",
    "run.seed",
    "run.initial",
    "run.presample",
    "run.presample_dt",
    "run.presample_steps",
    "run.checkpoint_every",
    "observe.spectrum.every",
    "observe.spectrum.bins",
    "observe.spectrum.director",
    "observe.correlation.every",
    "observe.correlation.max_lag",
    "observe.correlation.bins",
    "observe.correlation.director",
    "observe.correlation.statics",
    "observe.correlation.z_q_min",
    "observe.correlation.z_q_max",
    "observe.correlation.phonons",
    "observe.correlation.twin",
    "observe.flicker.every",
    "observe.flicker.segment",
    "observe.flicker.fit_omega_min",
    "observe.flicker.fit_omega_max",
    "observe.msd.every",
    "observe.msd.max_lag",
    "observe.scattering.k",
    "observe.scattering.k_inplane",
    "observe.scattering.every",
    "observe.scattering.max_lag",
    "observe.scattering.fit_t_min",
    "observe.scattering.fit_t_max",
    "observe.scattering.statics",
    "observe.response.amplitude",
    "observe.response.every",
    "observe.response.max_lag",
    "observe.response.q_min",
    "observe.response.q_max",
    // `flicker dispersion` only (src/dispersion/)
    "fluid.density",
    "dispersion.q_min",
    "dispersion.q_max",
    "dispersion.points",
    // membrane.model = "cylinder" only (src/scene/cylinder.rs)
    "membrane.pressure",
    "membrane.area_conservation",
    "cylinder.radius",
    "cylinder.length",
    "cylinder.max_n",
    "cylinder.max_m",
    // membrane.area_constraint scenes only (src/scene/area.rs)
    "membrane.area_constraint",
    "membrane.excess_area",
    "dynamics.noise",
    "dynamics.dt_relative",
    "run.bump_width",
    "run.bump_height",
    "observe.bump.every",
];

/// A key as it appears in a dotted path: bare if it can be, else quoted and
/// escaped (so a message stays one line and `"a.b"` is not confused with `a.b`).
fn seg(k: &str) -> String {
    if !k.is_empty()
        && k.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        k.to_string()
    } else {
        format!("{k:?}")
    }
}

fn join(prefix: &str, k: &str) -> String {
    if prefix.is_empty() {
        seg(k)
    } else {
        format!("{prefix}.{}", seg(k))
    }
}

/// One line, at most `max` characters, for echoing user text in a message.
fn one_line(s: &str, max: usize) -> String {
    let flat: String = s
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    if flat.chars().count() > max {
        format!("{}...", flat.chars().take(max).collect::<String>())
    } else {
        flat
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

fn collect_lines(
    text: &str,
    t: &toml::de::DeTable,
    prefix: &str,
    out: &mut HashMap<String, usize>,
) {
    for (k, v) in t.iter() {
        let path = join(prefix, k.get_ref());
        out.insert(path.clone(), line_of(text, k.span().start));
        if let toml::de::DeValue::Table(sub) = v.get_ref() {
            collect_lines(text, sub, &path, out);
        }
    }
}

/// Apply one `KEY=VALUE` override. The value is read as a TOML value; if that
/// fails it is taken as a string (so `--set dynamics.integrator=heun` works).
fn apply_override(root: &mut Table, o: &str, file: &str) -> Result<(String, Value)> {
    let Some((key, raw)) = o.split_once('=') else {
        return Err(Error::input(format!(
            "--set {}: expected KEY=VALUE, e.g. --set membrane.kappa=12.5",
            one_line(o, 80)
        )));
    };
    let parts: Vec<&str> = key.trim().split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(Error::input(format!(
            "--set {}: empty key",
            one_line(o, 80)
        )));
    }
    if key.contains(['"', '\'']) {
        return Err(Error::input(format!(
            "--set {}: a key is a plain dotted path such as membrane.kappa, without quotes",
            one_line(o, 80)
        )));
    }
    let key = parts.iter().map(|p| seg(p)).collect::<Vec<_>>().join(".");
    let raw = raw.trim();
    let value = match toml::from_str::<Table>(&format!("v = {raw}")) {
        Ok(mut t) if t.len() == 1 => t
            .remove("v")
            .unwrap_or_else(|| Value::String(raw.to_string())),
        _ => Value::String(raw.to_string()),
    };
    let mut t = &mut *root;
    for (i, p) in parts[..parts.len() - 1].iter().enumerate() {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        match entry {
            Value::Table(sub) => t = sub,
            _ => {
                return Err(Error::input(format!(
                    "{file}: --set {key}: {} is not a table",
                    parts[..=i]
                        .iter()
                        .map(|p| seg(p))
                        .collect::<Vec<_>>()
                        .join(".")
                )));
            }
        }
    }
    t.insert(parts[parts.len() - 1].to_string(), value.clone());
    Ok((key, value))
}

/// Allowed range of a number, printed in messages.
#[derive(Clone, Copy, Debug)]
pub enum Range {
    Positive,
    NonNegative,
    Any,
    /// lo <= x <= hi
    Closed(f64, f64),
    /// lo < x <= hi
    OpenClosed(f64, f64),
}

impl Range {
    fn contains(self, x: f64) -> bool {
        match self {
            Range::Positive => x > 0.0,
            Range::NonNegative => x >= 0.0,
            Range::Any => true,
            Range::Closed(lo, hi) => x >= lo && x <= hi,
            Range::OpenClosed(lo, hi) => x > lo && x <= hi,
        }
    }
    fn describe(self) -> String {
        match self {
            Range::Positive => "a finite number > 0".into(),
            Range::NonNegative => "a finite number >= 0".into(),
            Range::Any => "a finite number".into(),
            Range::Closed(lo, hi) => format!("a number in [{lo}, {hi}]"),
            Range::OpenClosed(lo, hi) => format!("a number in ({lo}, {hi}]"),
        }
    }
}

/// Largest positive float a scene may give (its inverse the smallest nonzero
/// magnitude): leaves room for products of two.
const BIG: f64 = 1e150;

struct Reader<'a> {
    file: &'a str,
    root: &'a Table,
    lines: &'a HashMap<String, usize>,
    set: &'a BTreeSet<String>,
}

impl Reader<'_> {
    fn lookup(&self, path: &str) -> Option<&Value> {
        let mut cur: &Value = self.root.get(path.split('.').next()?)?;
        for p in path.split('.').skip(1) {
            cur = cur.as_table()?.get(p)?;
        }
        Some(cur)
    }

    /// "file:line" for a key, or "file (--set KEY)" for an override of the key,
    /// of a table holding it, or of a key inside it.
    fn at(&self, path: &str) -> String {
        let within =
            |a: &str, b: &str| a == b || a.strip_prefix(b).is_some_and(|r| r.starts_with('.'));
        if let Some(s) = self.set.iter().find(|s| within(path, s) || within(s, path)) {
            format!("{} (--set {s})", self.file)
        } else if let Some(l) = self.lines.get(path) {
            format!("{}:{l}", self.file)
        } else {
            self.file.to_string()
        }
    }

    fn get(&self, path: &str) -> Option<&Value> {
        debug_assert!(
            SCHEMA.contains(&path),
            "{path} is read but missing from SCHEMA"
        );
        self.lookup(path)
    }

    fn missing(&self, path: &str, what: &str) -> Error {
        Error::input(format!("{}: missing key {path} ({what})", self.file))
    }

    /// A fit window over a grid of lags or frequencies (ascending): refused,
    /// naming the end(s) the scene gave, unless at least 2 grid points lie in it.
    fn fit_window(
        &self,
        keys: (&str, &str),
        given: (Option<f64>, Option<f64>),
        grid: &[f64],
        what: &str,
    ) -> Result<()> {
        let lo = given.0.unwrap_or(f64::NEG_INFINITY);
        let hi = given.1.unwrap_or(f64::INFINITY);
        let inside = grid.iter().filter(|&&x| x >= lo && x <= hi).count();
        if inside >= 2 || (given.0.is_none() && given.1.is_none()) {
            return Ok(());
        }
        let key = if given.0.is_some() { keys.0 } else { keys.1 };
        let v = self.lookup(key).expect("a given end");
        Err(self.bad(
            key,
            v,
            &format!(
                "a bound that leaves at least 2 {what} in the fit window ({} of them, {:.4e} .. {:.4e}; {inside} inside)",
                grid.len(),
                grid.first().copied().unwrap_or(f64::NAN),
                grid.last().copied().unwrap_or(f64::NAN),
            ),
        ))
    }

    /// `path` given in a scene whose model does not use it; `users` names the
    /// models that do (quoted), `why` (empty, or starting "; ") says more.
    fn model_only(&self, path: &str, users: &str, model: ModelKind, why: &str) -> Error {
        Error::input(format!(
            "{}: {path} is only used by membrane.model = {users} (this scene's model is \"{}\"{why})",
            self.at(path),
            model.name()
        ))
    }

    fn bad(&self, path: &str, v: &Value, what: &str) -> Error {
        Error::input(format!(
            "{}: {path} = {}: must be {what}",
            self.at(path),
            show(v)
        ))
    }

    fn f64_opt(&self, path: &str, range: Range) -> Result<Option<f64>> {
        let Some(v) = self.get(path) else {
            return Ok(None);
        };
        let x = match v {
            Value::Float(x) => *x,
            Value::Integer(i) => *i as f64,
            _ => return Err(self.bad(path, v, &range.describe())),
        };
        let tiny = x != 0.0 && x.abs() < 1.0 / BIG;
        if !x.is_finite() || x.abs() > BIG || tiny || !range.contains(x) {
            let extra = if x.is_finite() && x.abs() > BIG {
                format!(" with |x| <= {BIG:e}")
            } else if tiny && range.contains(x) {
                let zero = if range.contains(0.0) { "= 0 or " } else { "" };
                format!(" with |x| {zero}>= {:e}", 1.0 / BIG)
            } else {
                String::new()
            };
            return Err(self.bad(path, v, &format!("{}{extra}", range.describe())));
        }
        Ok(Some(x))
    }

    /// A `statics` key: the path of an independent statics run (tethered only).
    fn statics_path(&self, path: &str, model: ModelKind) -> Result<Option<String>> {
        match self.get(path) {
            None => Ok(None),
            Some(_) if model != ModelKind::Tethered => {
                Err(self.model_only(path, "\"tethered\"", model, ""))
            }
            Some(Value::String(s)) if !s.trim().is_empty() => Ok(Some(s.clone())),
            Some(v) => Err(self.bad(
                path,
                v,
                "the path of a statics run's HDF5 file (a non-empty string)",
            )),
        }
    }

    fn f64(&self, path: &str, default: Option<f64>, range: Range, what: &str) -> Result<f64> {
        match self.f64_opt(path, range)? {
            Some(x) => Ok(x),
            None => default.ok_or_else(|| self.missing(path, what)),
        }
    }

    fn u64_opt(&self, path: &str, lo: u64, hi: u64) -> Result<Option<u64>> {
        let Some(v) = self.get(path) else {
            return Ok(None);
        };
        let range = format!("an integer in [{lo}, {hi}]");
        match v {
            Value::Integer(i) if *i >= lo as i64 && (*i as u64) <= hi && *i >= 0 => {
                Ok(Some(*i as u64))
            }
            _ => Err(self.bad(path, v, &range)),
        }
    }

    fn u64(&self, path: &str, default: Option<u64>, lo: u64, hi: u64, what: &str) -> Result<u64> {
        match self.u64_opt(path, lo, hi)? {
            Some(x) => Ok(x),
            None => default.ok_or_else(|| self.missing(path, what)),
        }
    }

    fn choice<'c>(
        &self,
        path: &str,
        allowed: &[&'c str],
        default: Option<&'c str>,
        what: &str,
    ) -> Result<&'c str> {
        let list = allowed
            .iter()
            .map(|a| format!("\"{a}\""))
            .collect::<Vec<_>>()
            .join(", ");
        match self.get(path) {
            None => default.ok_or_else(|| self.missing(path, &format!("{what}: one of {list}"))),
            Some(Value::String(s)) => allowed
                .iter()
                .find(|a| **a == s.as_str())
                .copied()
                .ok_or_else(|| {
                    self.bad(path, &Value::String(s.clone()), &format!("one of {list}"))
                }),
            Some(v) => Err(self.bad(path, v, &format!("one of {list}"))),
        }
    }

    /// A director on/off switch: default `default_on` for the director model (for
    /// correlations only when the director has dynamics), refused elsewhere.
    fn director_flag(
        &self,
        path: &str,
        director: &Option<DirectorSpec>,
        model: ModelKind,
        needs_dynamics: bool,
    ) -> Result<bool> {
        let Some(d) = director else {
            if self.lookup(path).is_some() {
                return Err(self.model_only(path, "\"director\"", model, ""));
            }
            return Ok(false);
        };
        let dynamic = !matches!(d.dynamics, DirectorDynamics::Slaved);
        let on = self.bool(path, !needs_dynamics || dynamic)?;
        if on && needs_dynamics && !dynamic {
            return Err(Error::input(format!(
                "{}: {path} = true needs a director with dynamics (set dynamics.director_friction); a slaved director has no time correlation of its own",
                self.at(path)
            )));
        }
        Ok(on)
    }

    /// Steps (an integer, or "N steps") or wall time ("N s", "N min", "N h").
    fn checkpoint_every(&self, path: &str) -> Result<Option<crate::checkpoint::Every>> {
        use crate::checkpoint::Every;
        let want = "a number of steps >= 1 (an integer or \"N steps\") or a wall time \"N s\", \"N min\" or \"N h\" with N > 0";
        let Some(v) = self.get(path) else {
            return Ok(None);
        };
        let bad = || self.bad(path, v, want);
        match v {
            Value::Integer(i) if *i >= 1 => Ok(Some(Every::Steps(*i as u64))),
            Value::String(s) => {
                let t = s.trim();
                let split = t.find(|c: char| c.is_ascii_alphabetic()).ok_or_else(bad)?;
                let (num, unit) = (t[..split].trim(), t[split..].trim());
                if unit == "steps" || unit == "step" {
                    return match num.parse::<u64>() {
                        Ok(n) if n >= 1 => Ok(Some(Every::Steps(n))),
                        _ => Err(bad()),
                    };
                }
                let scale = match unit {
                    "s" | "sec" | "seconds" => 1.0,
                    "min" | "minutes" => 60.0,
                    "h" | "hours" => 3600.0,
                    _ => return Err(bad()),
                };
                match num.parse::<f64>() {
                    Ok(x) if x.is_finite() && x > 0.0 && x * scale <= 1e9 => {
                        Ok(Some(Every::Seconds(x * scale)))
                    }
                    _ => Err(bad()),
                }
            }
            _ => Err(bad()),
        }
    }

    fn bool(&self, path: &str, default: bool) -> Result<bool> {
        match self.get(path) {
            None => Ok(default),
            Some(Value::Boolean(b)) => Ok(*b),
            Some(v) => Err(self.bad(path, v, "true or false")),
        }
    }

    fn has_table(&self, path: &str) -> Result<bool> {
        match self.lookup(path) {
            None => Ok(false),
            Some(Value::Table(_)) => Ok(true),
            Some(v) => Err(self.bad(path, v, "a table")),
        }
    }

    /// A non-empty list of positive finite numbers, at most `most` long.
    fn positive_list(&self, path: &str, most: usize, what: &str) -> Result<Vec<f64>> {
        let want = format!("a list of 1 to {most} finite numbers > 0");
        let Some(v) = self.get(path) else {
            return Err(self.missing(path, &format!("{what}: {want}")));
        };
        let Value::Array(items) = v else {
            return Err(self.bad(path, v, &want));
        };
        if items.is_empty() || items.len() > most {
            return Err(self.bad(path, v, &want));
        }
        items
            .iter()
            .map(|it| match it {
                Value::Float(x) if x.is_finite() && *x > 0.0 && *x <= BIG => Ok(*x),
                Value::Integer(i) if *i > 0 => Ok(*i as f64),
                _ => Err(self.bad(path, v, &want)),
            })
            .collect()
    }

    /// `TABLE.every` and `TABLE.max_lag` of a lagged observer: at least one time
    /// origin must fit in the run, (max_lag + 1) * every <= run.steps.
    fn lagged(&self, table: &str, steps: u64) -> Result<(u64, u64)> {
        let every = self.u64(&format!("{table}.every"), Some(1), 1, steps, "")?;
        let key = format!("{table}.max_lag");
        let max_lag = self.u64(&key, None, 1, 1_000_000, "number of lags, in observations")?;
        if max_lag.saturating_add(1).saturating_mul(every) > steps {
            let v = self.lookup(&key).unwrap();
            return Err(self.bad(
                &key,
                v,
                &format!(
                    "at most run.steps/every - 1 = {} so that at least one time origin fits",
                    (steps / every).saturating_sub(1)
                ),
            ));
        }
        Ok((every, max_lag))
    }

    fn bins(&self, path: &str, default: Bins) -> Result<Bins> {
        let what = "\"distinct\" or a number of radial shells (integer in [1, 100000])";
        match self.get(path) {
            None => Ok(default),
            Some(Value::String(s)) if s == "distinct" => Ok(Bins::Distinct),
            Some(Value::Integer(i)) if *i >= 1 && *i <= 100_000 => Ok(Bins::Shells(*i as usize)),
            Some(v) => Err(self.bad(path, v, what)),
        }
    }

    /// Every key in the file must be in [`SCHEMA`] (types and ranges are checked later).
    /// Reports the unknown key that comes first in the file.
    fn check_unknown(&self) -> Result<()> {
        let is_table = |p: &str| {
            SCHEMA
                .iter()
                .any(|s| s.strip_prefix(p).is_some_and(|r| r.starts_with('.')))
        };
        let mut unknown: Vec<(String, String)> = Vec::new();
        let mut stack: Vec<(String, &Table)> = vec![(String::new(), self.root)];
        while let Some((prefix, t)) = stack.pop() {
            for (k, v) in t.iter() {
                let path = join(&prefix, k);
                if is_table(&path) {
                    if let Value::Table(sub) = v {
                        stack.push((path, sub));
                    }
                } else if !SCHEMA.contains(&path.as_str()) {
                    unknown.push((path, prefix.clone()));
                }
            }
        }
        // First in the file; overrides (no line) last, then by name.
        let Some((path, parent)) = unknown
            .into_iter()
            .min_by_key(|(p, _)| (self.lines.get(p).copied().unwrap_or(usize::MAX), p.clone()))
        else {
            return Ok(());
        };
        let (prefix, table) = if parent.is_empty() {
            (String::new(), "the top level".to_string())
        } else {
            (format!("{parent}."), format!("[{parent}]"))
        };
        let mut known: Vec<&str> = SCHEMA
            .iter()
            .filter_map(|s| s.strip_prefix(prefix.as_str()))
            .map(|r| r.split('.').next().unwrap_or(r))
            .collect();
        known.sort_unstable();
        known.dedup();
        Err(Error::input(format!(
            "{}: unknown key {} (known in {table}: {})",
            self.at(&path),
            one_line(&path, 80),
            known.join(", ")
        )))
    }
}

/// A value as echoed in a message: one line, short, floats with their point
/// (`8.0`, not `8`) and in exponent form when large (`1e200`).
fn show(v: &Value) -> String {
    match v {
        Value::String(s) => format!("{:?}", one_line(s, 60)),
        Value::Float(x) => format!("{x:?}"),
        other => one_line(&other.to_string(), 60),
    }
}

/// Most steps a run may ask for (about a month at 1e9 steps per second).
pub const MAX_STEPS: u64 = 1_000_000_000_000_000;

/// `run.presample*`: HMC presampling of a tethered Langevin scene's start state.
/// An exact Metropolis chain, so its step only sets how fast the start mixes;
/// leapfrog of the Fourier-accelerated harmonic modes (frequency 1) is unstable
/// from dt = 2.
fn presampling(
    r: &Reader,
    model: ModelKind,
    integrator: IntegratorKind,
) -> Result<(u64, f64, u64)> {
    let n = r.u64("run.presample", Some(0), 0, MAX_STEPS, "")?;
    if n == 0 {
        for k in ["run.presample_dt", "run.presample_steps"] {
            if r.lookup(k).is_some() {
                return Err(Error::input(format!(
                    "{}: {k} is only used with run.presample > 0 (HMC trajectories before the equilibration)",
                    r.at(k)
                )));
            }
        }
        return Ok((0, 0.0, 0));
    }
    let langevin = matches!(
        integrator,
        IntegratorKind::Etd1 | IntegratorKind::Etd2 | IntegratorKind::Heun
    );
    if model != ModelKind::Tethered || !langevin {
        return Err(Error::input(format!(
            "{}: run.presample = {n} is only used by membrane.model = \"tethered\" with a Langevin integrator (etd1, etd2, heun): linear models start in exact equilibrium, and mala/hmc sample it themselves",
            r.at("run.presample")
        )));
    }
    let dt = r.f64(
        "run.presample_dt",
        None,
        Range::Positive,
        "leapfrog step of the presampling HMC trajectories (Fourier-accelerated units; below 2)",
    )?;
    if dt >= 2.0 {
        let v = r.lookup("run.presample_dt").unwrap();
        return Err(r.bad(
            "run.presample_dt",
            v,
            "a finite number in (0, 2): leapfrog of the Fourier-accelerated harmonic modes (frequency 1) is unstable from dt = 2",
        ));
    }
    let default = ((std::f64::consts::FRAC_PI_2 / dt).round() as u64).clamp(1, 100_000);
    let steps = r.u64("run.presample_steps", Some(default), 1, 100_000, "")?;
    Ok((n, dt, steps))
}

/// Smallest step force of the response observer, in thermal rms units.
const MIN_RESPONSE_AMPLITUDE: f64 = 1e-6;

/// Largest grid side accepted before the memory check even starts.
pub const MAX_N: u64 = 1 << 16;

fn read_scene(r: &Reader, name: &str, overrides: &[String]) -> Result<Scene> {
    for t in ["membrane", "box", "dynamics", "run", "observe"] {
        r.has_table(t)?;
    }
    for t in ["fluid", "dispersion"] {
        if r.lookup(t).is_some() {
            return Err(Error::input(format!(
                "{}: [{t}] is only used by `flicker dispersion` (remove it from scenes for run, check and theory)",
                r.at(t)
            )));
        }
    }
    for k in [
        "cylinder",
        "membrane.pressure",
        "membrane.area_conservation",
    ] {
        if r.lookup(k).is_some() {
            return Err(Error::input(format!(
                "{}: {k} is only used by membrane.model = \"cylinder\"",
                r.at(k)
            )));
        }
    }
    // Keys of the area-constraint path (src/scene/area.rs): `flicker run | check |
    // theory` send scenes naming membrane.area_constraint there before this reader.
    if r.lookup("membrane.area_constraint").is_some() {
        return Err(Error::input(format!(
            "{}: membrane.area_constraint scenes are taken by flicker run, check and theory only",
            r.at("membrane.area_constraint")
        )));
    }
    for k in area::KEYS.iter().chain(&["observe.bump"]) {
        if r.lookup(k).is_some() {
            return Err(Error::input(format!(
                "{}: {k} is only used with membrane.area_constraint (true: area constrained, false: fixed tension)",
                r.at(k)
            )));
        }
    }
    if matches!(r.lookup("run.initial"), Some(Value::String(s)) if s == "gaussian-bump") {
        return Err(Error::input(format!(
            "{}: run.initial = \"gaussian-bump\" is only used with membrane.area_constraint (true or false) and dynamics.noise = false",
            r.at("run.initial")
        )));
    }
    // Each model adds its name here and a ModelKind.
    let model = match r.choice(
        "membrane.model",
        &[
            "elastic-surface",
            "director",
            "two-sheet",
            "tethered",
            "cylinder",
        ],
        Some("elastic-surface"),
        "the membrane model",
    )? {
        // Listed so that a typo's message names it; its scenes take their own path.
        "cylinder" => {
            return Err(Error::input(format!(
                "{}: membrane.model = \"cylinder\" is not supported here (flicker run, check and theory take cylinder scenes)",
                r.at("membrane.model")
            )));
        }
        "elastic-surface" => ModelKind::ElasticSurface,
        "director" => ModelKind::Director,
        "two-sheet" => ModelKind::TwoSheet,
        "tethered" => ModelKind::Tethered,
        other => unreachable!("choice() returned {other}, which is not in its list"),
    };
    let (kappa, kt, n, length) = read_sheet_and_box(r, MAX_N)?;
    let q_min = 2.0 * std::f64::consts::PI / length;
    let director_spec = read_director(r, model)?;
    let tethered_spec = read_tethered(r, model)?;
    // Negative tension is allowed while every grid mode stays stable: the effective
    // tension at q_min stays positive (sigma > -kappa q_min^2 for the elastic surface,
    // sigma > -k2 kappa q_min^2/(k2 + kappa q_min^2) with a tilt modulus).
    let tension = r.f64("membrane.tension", Some(0.0), Range::Any, "surface tension")?;
    let kq2 = kappa * q_min * q_min;
    let (sigma_floor, floor_doc) = match &director_spec {
        None => (-kq2, "-kappa*(2 pi/L)^2"),
        Some(d) => (
            -d.tilt_modulus * kq2 / (d.tilt_modulus + kq2),
            "-k2*kappa*q_min^2/(k2 + kappa*q_min^2) (q_min = 2 pi/L)",
        ),
    };
    if tension <= sigma_floor {
        let v = r.lookup("membrane.tension").unwrap();
        let k2 = director_spec.as_ref().map(|d| d.tilt_modulus);
        return Err(r.bad(
            "membrane.tension",
            v,
            &format!(
                "> {floor_doc} = {sigma_floor:.6e}: {}",
                unstable_band(kappa, tension, k2, length, n)
            ),
        ));
    }
    let two_sheet = read_two_sheet(r, model, kappa, tension, length, n)?;
    let mut membrane = Membrane {
        model,
        kappa,
        tension,
        kt,
        director: director_spec.clone(),
        two_sheet,
        tethered: tethered_spec,
    };
    let box_ = BoxSpec {
        n: n as usize,
        length,
    };

    let kinetics = match r.choice(
        "dynamics.kinetics",
        &["rouse", "zimm", "rouse+zimm"],
        None,
        "kinetic coefficient",
    )? {
        "rouse" => KineticsKind::Rouse,
        "zimm" => KineticsKind::Zimm,
        _ => KineticsKind::RouseZimm,
    };
    let viscosity = r.f64_opt("dynamics.viscosity", Range::Positive)?;
    let friction = r.f64_opt("dynamics.friction", Range::Positive)?;
    let needs_visc = matches!(kinetics, KineticsKind::Zimm | KineticsKind::RouseZimm);
    let needs_fric = matches!(kinetics, KineticsKind::Rouse | KineticsKind::RouseZimm);
    if needs_visc && viscosity.is_none() {
        return Err(r.missing(
            "dynamics.viscosity",
            &format!(
                "solvent viscosity eta, needed by kinetics = \"{}\"",
                kinetics.name()
            ),
        ));
    }
    if needs_fric && friction.is_none() {
        return Err(r.missing(
            "dynamics.friction",
            &format!(
                "friction zeta per area, needed by kinetics = \"{}\"",
                kinetics.name()
            ),
        ));
    }
    if !needs_visc && viscosity.is_some() {
        return Err(Error::input(format!(
            "{}: dynamics.viscosity is not used by kinetics = \"rouse\" (use \"zimm\" or \"rouse+zimm\", or remove the key)",
            r.at("dynamics.viscosity")
        )));
    }
    if !needs_fric && friction.is_some() {
        return Err(Error::input(format!(
            "{}: dynamics.friction is not used by kinetics = \"zimm\" (use \"rouse\" or \"rouse+zimm\", or remove the key)",
            r.at("dynamics.friction")
        )));
    }
    let friction_inplane = r.f64_opt("dynamics.friction_inplane", Range::Positive)?;
    if friction_inplane.is_some() && model != ModelKind::Tethered {
        return Err(r.model_only("dynamics.friction_inplane", "\"tethered\"", model, ""));
    }
    if friction_inplane.is_some() && !needs_fric {
        return Err(Error::input(format!(
            "{}: dynamics.friction_inplane is the Rouse friction of the phonons, not used by kinetics = \"zimm\" (use \"rouse\" or \"rouse+zimm\", or remove the key)",
            r.at("dynamics.friction_inplane")
        )));
    }
    // A nonlinear model has no exact update; a linear one needs no nonlinear scheme.
    let (choices, default): (&[&str], &str) = if model == ModelKind::Tethered {
        (&["etd1", "etd2", "heun", "mala", "hmc"], "etd2")
    } else {
        (&["exact", "euler-maruyama", "heun"], "exact")
    };
    let iname = r.choice("dynamics.integrator", choices, Some(default), "integrator")?;
    let integrator = match iname {
        "exact" => IntegratorKind::Exact,
        "euler-maruyama" => IntegratorKind::EulerMaruyama,
        "heun" => IntegratorKind::Heun,
        "etd1" => IntegratorKind::Etd1,
        "etd2" => IntegratorKind::Etd2,
        "mala" => IntegratorKind::Mala,
        _ => IntegratorKind::Hmc,
    };
    let dt = r.f64(
        "dynamics.dt",
        None,
        Range::Positive,
        "time step, time units",
    )?;
    if integrator == IntegratorKind::Hmc && dt >= 2.0 {
        let v = r.lookup("dynamics.dt").unwrap();
        return Err(r.bad(
            "dynamics.dt",
            v,
            "a finite number in (0, 2) for hmc: leapfrog of the Fourier-accelerated harmonic modes (frequency 1) is unstable from dt = 2",
        ));
    }
    let allow_unstable = r.bool("dynamics.allow_unstable", false)?;
    // Leapfrog steps per HMC trajectory: by default a quarter period of the
    // Fourier-accelerated harmonic motion (every mode's frequency is 1).
    let hmc_default = ((std::f64::consts::FRAC_PI_2 / dt).round() as u64).clamp(1, 100_000);
    let hmc_steps = if integrator == IntegratorKind::Hmc {
        r.u64("dynamics.hmc_steps", Some(hmc_default), 1, 100_000, "")?
    } else {
        if r.lookup("dynamics.hmc_steps").is_some() {
            return Err(Error::input(format!(
                "{}: dynamics.hmc_steps is only used by dynamics.integrator = \"hmc\"",
                r.at("dynamics.hmc_steps")
            )));
        }
        0
    };
    // Phonons integrated out (h-only effective model): exact for statics, so by
    // default with the Monte Carlo samplers. With a Langevin scheme it is the
    // adiabatic limit (phonons relax instantly to their conditional law given h,
    // the in-plane friction -> 0), asked for by name only: by default the
    // Langevin schemes keep the physical kinetics of all three fields.
    let phonons_integrated = if model == ModelKind::Tethered {
        let p = r.choice(
            "dynamics.phonons",
            &["auto", "integrated", "explicit"],
            Some("auto"),
            "",
        )?;
        if p == "integrated" && !integrator.is_monte_carlo() && friction_inplane.is_some() {
            return Err(Error::input(format!(
                "{}: dynamics.friction_inplane has no effect with dynamics.phonons = \"integrated\" (adiabatic phonons: they relax instantly, the limit friction_inplane -> 0); remove one of the two keys",
                r.at("dynamics.friction_inplane")
            )));
        }
        p == "integrated" || (p == "auto" && integrator.is_monte_carlo())
    } else {
        if r.lookup("dynamics.phonons").is_some() {
            return Err(r.model_only("dynamics.phonons", "\"tethered\"", model, ""));
        }
        false
    };
    let dynamics = Dynamics {
        kinetics,
        viscosity,
        friction,
        friction_inplane,
        hmc_steps,
        phonons_integrated,
        integrator,
        dt,
        allow_unstable,
    };
    if let Some(ts) = membrane.two_sheet.as_mut() {
        // dynamics.friction (zeta = 1/L0) applies to both sheets unless sheet 2 has its own.
        ts.sheets[0].friction = friction;
        ts.sheets[1].friction = ts.sheets[1].friction.or(friction);
    }

    let steps = r.u64("run.steps", None, 1, MAX_STEPS, "number of time steps")?;
    let equilibration = r.u64("run.equilibration", Some(0), 0, MAX_STEPS, "")?;
    let replicas = r.u64("run.replicas", Some(1), 1, 10_000_000, "")?;
    let seed = r.u64("run.seed", Some(1), 0, i64::MAX as u64, "")?;
    let initial = match r.choice(
        "run.initial",
        &["equilibrium", "flat"],
        Some("equilibrium"),
        "start state",
    )? {
        "flat" => Initial::Flat,
        _ => Initial::Equilibrium,
    };
    let (presample, presample_dt, presample_steps) = presampling(r, model, integrator)?;
    let checkpoint_every = r.checkpoint_every("run.checkpoint_every")?;
    let run = Run {
        steps,
        equilibration,
        replicas,
        seed,
        initial,
        presample,
        presample_dt,
        presample_steps,
        checkpoint_every,
    };

    let spectrum = if r.has_table("observe.spectrum")? {
        let every = r.u64("observe.spectrum.every", Some(1), 1, steps, "")?;
        let bins = r.bins("observe.spectrum.bins", Bins::Distinct)?;
        let director =
            r.director_flag("observe.spectrum.director", &director_spec, model, false)?;
        Some(SpectrumSpec {
            every,
            bins,
            director,
        })
    } else {
        None
    };
    let correlation = if r.has_table("observe.correlation")? {
        let (every, max_lag) = r.lagged("observe.correlation", steps)?;
        let default_bins = spectrum.as_ref().map(|s| s.bins).unwrap_or(Bins::Distinct);
        let bins = r.bins("observe.correlation.bins", default_bins)?;
        let director =
            r.director_flag("observe.correlation.director", &director_spec, model, true)?;
        let statics = r.statics_path("observe.correlation.statics", model)?;
        let z_q_min = r.f64_opt("observe.correlation.z_q_min", Range::Positive)?;
        let z_q_max = r.f64_opt("observe.correlation.z_q_max", Range::Positive)?;
        for key in ["observe.correlation.z_q_min", "observe.correlation.z_q_max"] {
            if statics.is_none()
                && let Some(v) = r.lookup(key)
            {
                return Err(r.bad(
                    key,
                    v,
                    "used only with observe.correlation.statics (the dynamic-exponent fit needs the first-cumulant rates)",
                ));
            }
        }
        if let (Some(a), Some(b)) = (z_q_min, z_q_max)
            && a >= b
        {
            let v = r.lookup("observe.correlation.z_q_max").unwrap();
            return Err(r.bad(
                "observe.correlation.z_q_max",
                v,
                &format!("> observe.correlation.z_q_min = {a:e}"),
            ));
        }
        let phonons = r.bool("observe.correlation.phonons", false)?;
        if phonons && model != ModelKind::Tethered {
            return Err(r.model_only(
                "observe.correlation.phonons",
                "\"tethered\"",
                model,
                "; it has no phonons",
            ));
        }
        let twin = r.bool("observe.correlation.twin", false)?;
        if twin && let Some(v) = r.lookup("observe.correlation.twin") {
            if statics.is_none() {
                return Err(r.bad(
                    "observe.correlation.twin",
                    v,
                    "used only with observe.correlation.statics (the twin's rates are the first-cumulant rates of the statics file)",
                ));
            }
            if !matches!(
                integrator,
                IntegratorKind::Etd1 | IntegratorKind::Etd2 | IntegratorKind::Heun
            ) {
                return Err(r.bad(
                    "observe.correlation.twin",
                    v,
                    "used only with dynamics.integrator = \"etd1\", \"etd2\" or \"heun\" (the twin takes the height's normals of every step)",
                ));
            }
        }
        Some(CorrelationSpec {
            every,
            max_lag,
            bins,
            director,
            statics,
            z_q_min,
            z_q_max,
            phonons,
            twin,
        })
    } else {
        None
    };
    let flicker = if r.has_table("observe.flicker")? {
        if model != ModelKind::TwoSheet {
            return Err(r.model_only("observe.flicker", "\"two-sheet\"", model, ""));
        }
        let every = r.u64("observe.flicker.every", Some(1), 1, steps, "")?;
        let most = (steps / every).min(4096);
        let segment = r.u64(
            "observe.flicker.segment",
            Some(128.min(most)),
            4,
            most.max(4),
            "observations per periodogram segment",
        )?;
        if segment.saturating_mul(every) > steps {
            let v = r.lookup("observe.flicker.segment").unwrap();
            return Err(r.bad(
                "observe.flicker.segment",
                v,
                &format!(
                    "at most run.steps/every = {} so that one segment fits",
                    steps / every
                ),
            ));
        }
        let fit_omega_min = r.f64_opt("observe.flicker.fit_omega_min", Range::Positive)?;
        let fit_omega_max = r.f64_opt("observe.flicker.fit_omega_max", Range::Positive)?;
        if let (Some(a), Some(b)) = (fit_omega_min, fit_omega_max)
            && a >= b
        {
            let v = r.lookup("observe.flicker.fit_omega_max").unwrap();
            return Err(r.bad(
                "observe.flicker.fit_omega_max",
                v,
                &format!("> observe.flicker.fit_omega_min = {a:e}"),
            ));
        }
        let w1 = 2.0 * std::f64::consts::PI / (segment as f64 * every as f64 * dt);
        let omegas: Vec<f64> = (1..=segment / 2).map(|k| k as f64 * w1).collect();
        r.fit_window(
            (
                "observe.flicker.fit_omega_min",
                "observe.flicker.fit_omega_max",
            ),
            (fit_omega_min, fit_omega_max),
            &omegas,
            "frequencies 2 pi k/(segment every dt)",
        )?;
        Some(FlickerSpec {
            every,
            segment,
            fit_omega_min,
            fit_omega_max,
        })
    } else {
        None
    };
    let msd = if r.has_table("observe.msd")? {
        let (every, max_lag) = r.lagged("observe.msd", steps)?;
        Some(MsdSpec { every, max_lag })
    } else {
        None
    };
    let scattering = if r.has_table("observe.scattering")? {
        let k = r.positive_list(
            "observe.scattering.k",
            64,
            "momentum transfers along the normal, 1/length",
        )?;
        let k_inplane = if r.get("observe.scattering.k_inplane").is_some() {
            if model != ModelKind::Tethered {
                return Err(r.model_only(
                    "observe.scattering.k_inplane",
                    "\"tethered\"",
                    model,
                    "; its in-plane motion is not modelled",
                ));
            }
            Some(r.positive_list(
                "observe.scattering.k_inplane",
                64,
                "in-plane momentum transfers, 1/length",
            )?)
        } else {
            None
        };
        let (every, max_lag) = r.lagged("observe.scattering", steps)?;
        let fit_t_min = r.f64_opt("observe.scattering.fit_t_min", Range::Positive)?;
        let fit_t_max = r.f64_opt("observe.scattering.fit_t_max", Range::Positive)?;
        if let (Some(a), Some(b)) = (fit_t_min, fit_t_max)
            && a >= b
        {
            let v = r.lookup("observe.scattering.fit_t_max").unwrap();
            return Err(r.bad(
                "observe.scattering.fit_t_max",
                v,
                &format!("> observe.scattering.fit_t_min = {a:e}"),
            ));
        }
        let lag = every as f64 * dt;
        let lags: Vec<f64> = (1..=max_lag).map(|l| l as f64 * lag).collect();
        r.fit_window(
            (
                "observe.scattering.fit_t_min",
                "observe.scattering.fit_t_max",
            ),
            (fit_t_min, fit_t_max),
            &lags,
            "lags l every dt (l = 1 .. max_lag)",
        )?;
        let statics = r.statics_path("observe.scattering.statics", model)?;
        Some(ScatteringSpec {
            k,
            k_inplane,
            every,
            max_lag,
            fit_t_min,
            fit_t_max,
            statics,
        })
    } else {
        None
    };
    let response = if r.has_table("observe.response")? {
        let amplitude = r.f64("observe.response.amplitude", Some(0.1), Range::Positive, "")?;
        if amplitude < MIN_RESPONSE_AMPLITUDE {
            let v = r.lookup("observe.response.amplitude").unwrap();
            return Err(r.bad(
                "observe.response.amplitude",
                v,
                &format!(
                    ">= {MIN_RESPONSE_AMPLITUDE:e}: the response is the difference of two trajectories sharing their noise, and round-off (~1e-16 of the thermal rms) must stay negligible against it"
                ),
            ));
        }
        let (every, max_lag) = r.lagged("observe.response", steps)?;
        let q_min = r.f64("observe.response.q_min", Some(0.0), Range::NonNegative, "")?;
        let q_max = r.f64(
            "observe.response.q_max",
            Some(f64::MAX),
            Range::Positive,
            "",
        )?;
        if q_min > q_max {
            let v = r.lookup("observe.response.q_max").unwrap();
            return Err(r.bad(
                "observe.response.q_max",
                v,
                &format!(">= observe.response.q_min = {q_min:e}"),
            ));
        }
        Some(ResponseSpec {
            amplitude,
            every,
            max_lag,
            q_min,
            q_max,
        })
    } else {
        None
    };
    if spectrum.is_none()
        && flicker.is_none()
        && correlation.is_none()
        && msd.is_none()
        && scattering.is_none()
        && response.is_none()
    {
        return Err(Error::input(format!(
            "{}: nothing to observe: add [observe.spectrum], [observe.correlation], [observe.msd], [observe.scattering] or [observe.response]",
            r.file
        )));
    }
    let observe = Observe {
        flicker,
        spectrum,
        correlation,
        msd,
        scattering,
        response,
    };
    if dynamics.integrator.is_monte_carlo() && observe.dynamic() {
        return Err(Error::input(format!(
            "{}: dynamics.integrator = \"{}\" samples statics only (its moves are not a physical dynamics): remove the time-correlation observers or use \"etd2\"",
            r.at("dynamics.integrator"),
            dynamics.integrator.name()
        )));
    }

    if dynamics.phonons_integrated
        && !dynamics.integrator.is_monte_carlo()
        && observe.correlation.as_ref().is_some_and(|c| c.phonons)
    {
        return Err(Error::input(format!(
            "{}: observe.correlation.phonons needs phonons with a dynamics of their own: with dynamics.phonons = \"integrated\" they relax instantly (a fresh conditional draw at every observation), so their correlations have no rate to fit; use dynamics.phonons = \"explicit\"",
            r.at("observe.correlation.phonons")
        )));
    }
    let mut scene = Scene {
        name: name.to_string(),
        file: r.file.to_string(),
        membrane,
        box_,
        dynamics,
        run,
        observe,
        overrides: overrides.to_vec(),
        resolved: String::new(),
    };
    scene.resolved = resolved_toml(&scene);
    Ok(scene)
}

/// The grid modes a tension below the stability floor makes physically unstable
/// (E(q) <= 0: sigma q^2 + kappa q^4 for the elastic surface, gamma*(q) q^2 with a
/// tilt modulus), for the error message.
fn unstable_band(kappa: f64, tension: f64, k2: Option<f64>, length: f64, n: u64) -> String {
    let energy = |q2: f64| match k2 {
        None => tension * q2 + kappa * q2 * q2,
        Some(k2) => (tension + k2 * kappa * q2 / (k2 + kappa * q2)) * q2,
    };
    let dq = 2.0 * std::f64::consts::PI / length;
    let half = (n / 2) as i64;
    // E(q)/q^2 grows with q, so the unstable modes are the disc |k|^2 <= kc2 (O(n) to count).
    let unstable = |k2i: i64| energy(k2i as f64 * dq * dq) <= 0.0;
    let (mut lo, mut hi) = (0i64, 2 * half * half + 1); // unstable(lo) or lo = 0; !unstable(hi)
    if unstable(hi - 1) {
        lo = hi - 1;
    } else {
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if unstable(mid) { lo = mid } else { hi = mid }
        }
    }
    let kc2 = lo;
    // Count the disc (O(n)); E is convex in q^2, so the most negative mode lies next
    // to the continuous minimiser t (ternary search), checked on each grid row.
    let mult = |a: i64| if a == 0 { 1u64 } else { 2 };
    let mut count = 0u64;
    for i in 0..=half.min((kc2 as f64).sqrt() as i64) {
        let jmax = (((kc2 - i * i) as f64).sqrt() as i64).min(half);
        count += mult(i) * (1 + 2 * jmax as u64) - u64::from(i == 0);
    }
    let (mut a, mut b) = (0.0, kc2 as f64);
    for _ in 0..200 {
        let (m1, m2) = (a + (b - a) / 3.0, b - (b - a) / 3.0);
        if energy(m1 * dq * dq) < energy(m2 * dq * dq) {
            b = m2
        } else {
            a = m1
        }
    }
    let mut worst = (f64::INFINITY, 0i64, 0i64);
    for i in 0..=half.min((kc2 as f64).sqrt() as i64) {
        let j0 = ((a - (i * i) as f64).max(0.0).sqrt()) as i64;
        for j in [j0, j0 + 1] {
            let k2i = i * i + j * j;
            if k2i == 0 || k2i > kc2 || j > half {
                continue;
            }
            let e = energy(k2i as f64 * dq * dq);
            if e < worst.0 {
                worst = (e, i.max(j), i.min(j));
            }
        }
    }
    format!(
        "physically unstable (not a numerical limit): E(q) <= 0 for the {count} wave vectors with |k|^2 <= {kc2} (|q| <= {:.4e}), most negative at k = ({}, {}); raise the tension or kappa, or shrink box.length",
        (kc2 as f64).sqrt() * dq,
        worst.1,
        worst.2
    )
}

/// Keys only the two-sheet model reads.
const TWO_SHEET_KEYS: &[&str] = &[
    "membrane.separation",
    "membrane.sheet",
    "membrane.stretching",
    "membrane.lame_mu",
    "membrane.lame_lambda",
    "membrane.second",
];

/// The two-sheet model's keys: separation, each sheet's kind and in-plane moduli,
/// and `[membrane.second]` overrides for sheet 2 (every key not given there is
/// sheet 1's). Other models refuse them.
fn read_two_sheet(
    r: &Reader,
    model: ModelKind,
    kappa: f64,
    tension: f64,
    length: f64,
    n: u64,
) -> Result<Option<TwoSheetSpec>> {
    if model != ModelKind::TwoSheet {
        for k in TWO_SHEET_KEYS {
            if model == ModelKind::Tethered && k.starts_with("membrane.lame_") {
                continue; // the tethered model reads them
            }
            if r.lookup(k).is_some() {
                let users = if k.starts_with("membrane.lame_") {
                    "\"tethered\" or \"two-sheet\""
                } else {
                    "\"two-sheet\""
                };
                return Err(r.model_only(k, users, model, ""));
            }
        }
        return Ok(None);
    }
    r.has_table("membrane.second")?;
    let separation = r.f64(
        "membrane.separation",
        None,
        Range::Positive,
        "mean distance d between the two sheets, length units",
    )?;
    let kind = |prefix: &str, default: Option<SheetKind>| -> Result<SheetKind> {
        let key = |k: &str| format!("{prefix}{k}");
        let default_name = match default {
            Some(SheetKind::Tethered { .. }) => "tethered",
            _ => "fluid",
        };
        let name = r.choice(
            &key("sheet"),
            &["fluid", "tethered"],
            Some(default_name),
            "in-plane nature of the sheet",
        )?;
        let refuse = |k: &str, why: &str| -> Result<()> {
            let path = key(k);
            if r.lookup(&path).is_some() {
                return Err(Error::input(format!(
                    "{}: {path} is only used by {why} (this sheet is \"{name}\")",
                    r.at(&path)
                )));
            }
            Ok(())
        };
        if name == "fluid" {
            refuse("lame_mu", "a tethered sheet")?;
            refuse("lame_lambda", "a tethered sheet")?;
            let inherited = match default {
                Some(SheetKind::Fluid { stretching }) => stretching,
                _ => None,
            };
            let stretching = r
                .f64_opt(&key("stretching"), Range::Positive)?
                .or(inherited);
            return Ok(SheetKind::Fluid { stretching });
        }
        refuse("stretching", "a fluid sheet (area compressibility)")?;
        let (mu0, la0) = match default {
            Some(SheetKind::Tethered {
                lame_mu,
                lame_lambda,
            }) => (Some(lame_mu), Some(lame_lambda)),
            _ => (None, None),
        };
        let lame_mu = r.f64(
            &key("lame_mu"),
            mu0,
            Range::Positive,
            "shear modulus mu of the tethered sheet, energy per area",
        )?;
        let lame_lambda = r.f64(
            &key("lame_lambda"),
            la0,
            Range::Any,
            "Lame coefficient lambda of the tethered sheet, energy per area",
        )?;
        if lame_lambda <= -lame_mu {
            let path = key("lame_lambda");
            let v = r.lookup(&path).unwrap();
            return Err(r.bad(
                &path,
                v,
                &format!(
                    "> -lame_mu = {:e} (the 2D bulk modulus mu + lambda must be positive, else the flat sheet is unstable)",
                    -lame_mu
                ),
            ));
        }
        Ok(SheetKind::Tethered {
            lame_mu,
            lame_lambda,
        })
    };
    let first = SheetSpec {
        kappa,
        tension,
        kind: kind("membrane.", None)?,
        friction: None,
    };
    let kappa2 = r.f64(
        "membrane.second.kappa",
        Some(kappa),
        Range::Positive,
        "bending rigidity of sheet 2",
    )?;
    let tension2 = r.f64(
        "membrane.second.tension",
        Some(tension),
        Range::Any,
        "surface tension of sheet 2",
    )?;
    let q_min = 2.0 * std::f64::consts::PI / length;
    if tension2 <= -kappa2 * q_min * q_min {
        let v = r.lookup("membrane.second.tension").unwrap();
        return Err(r.bad(
            "membrane.second.tension",
            v,
            &format!(
                "> -kappa*(2 pi/L)^2 = {:.6e} (sheet 2): {}",
                -kappa2 * q_min * q_min,
                unstable_band(kappa2, tension2, None, length, n)
            ),
        ));
    }
    let second = SheetSpec {
        kappa: kappa2,
        tension: tension2,
        kind: kind("membrane.second.", Some(first.kind))?,
        friction: r.f64_opt("membrane.second.friction", Range::Positive)?,
    };
    if first.longitudinal_modulus().is_some() != second.longitudinal_modulus().is_some() {
        let key = if r.lookup("membrane.second.sheet").is_some() {
            "membrane.second.sheet"
        } else {
            "membrane.sheet"
        };
        return Err(Error::input(format!(
            "{}: {key}: a sheet with in-plane elasticity next to a laterally incompressible fluid sheet is not supported: give the fluid sheet an area compressibility (stretching) or make both sheets incompressible fluids",
            r.at(key)
        )));
    }
    Ok(Some(TwoSheetSpec {
        separation,
        sheets: [first, second],
    }))
}

/// The keys every planar sheet reads alike: membrane.kappa, membrane.kT, box.n
/// (even, at most `max_n`) and box.length.
fn read_sheet_and_box(r: &Reader, max_n: u64) -> Result<(f64, f64, u64, f64)> {
    let kappa = r.f64(
        "membrane.kappa",
        None,
        Range::Positive,
        "bending rigidity, energy units",
    )?;
    let kt = r.f64("membrane.kT", Some(1.0), Range::Positive, "thermal energy")?;
    let n = r.u64("box.n", None, 4, max_n, "points per side, even, >= 4")?;
    if n % 2 != 0 {
        let v = r.lookup("box.n").unwrap();
        return Err(r.bad("box.n", v, &format!("an even integer in [4, {max_n}]")));
    }
    let length = r.f64(
        "box.length",
        None,
        Range::Positive,
        "box side, length units",
    )?;
    Ok((kappa, kt, n, length))
}

/// The tethered model's keys; the other models refuse them.
fn read_tethered(r: &Reader, model: ModelKind) -> Result<Option<TetheredSpec>> {
    if model != ModelKind::Tethered {
        if model == ModelKind::TwoSheet {
            return Ok(None); // its sheets read the Lame keys
        }
        for k in ["membrane.lame_mu", "membrane.lame_lambda"] {
            if r.lookup(k).is_some() {
                return Err(r.model_only(k, "\"tethered\"", model, ""));
            }
        }
        return Ok(None);
    }
    let mu = r.f64(
        "membrane.lame_mu",
        None,
        Range::Positive,
        "shear modulus mu (Lame), energy per area",
    )?;
    let lambda = r.f64(
        "membrane.lame_lambda",
        None,
        Range::Any,
        "Lame coefficient lambda, energy per area, > -mu",
    )?;
    // A stable 2D solid: mu > 0 and bulk modulus mu + lambda > 0.
    if lambda <= -mu {
        let v = r.lookup("membrane.lame_lambda").unwrap();
        return Err(r.bad(
            "membrane.lame_lambda",
            v,
            &format!(
                "> -membrane.lame_mu = {:e} (a stable sheet has bulk modulus mu + lambda > 0)",
                -mu
            ),
        ));
    }
    Ok(Some(TetheredSpec { mu, lambda }))
}

/// The director model's keys; the elastic surface refuses them.
fn read_director(r: &Reader, model: ModelKind) -> Result<Option<DirectorSpec>> {
    if model != ModelKind::Director {
        for k in [
            "membrane.tilt_modulus",
            "dynamics.director",
            "dynamics.director_friction",
            "dynamics.director_inertia",
        ] {
            if r.lookup(k).is_some() {
                return Err(r.model_only(k, "\"director\"", model, ""));
            }
        }
        return Ok(None);
    }
    let tilt_modulus = r.f64(
        "membrane.tilt_modulus",
        None,
        Range::Positive,
        "tilt modulus k2, energy per area",
    )?;
    let friction = r.f64_opt("dynamics.director_friction", Range::Positive)?;
    let inertia = r.f64_opt("dynamics.director_inertia", Range::Positive)?;
    let default = if inertia.is_some() {
        "inertial"
    } else if friction.is_some() {
        "frictional"
    } else {
        "slaved"
    };
    let kind = r.choice(
        "dynamics.director",
        &["slaved", "frictional", "inertial"],
        Some(default),
        "director dynamics",
    )?;
    if kind != "inertial" && inertia.is_some() {
        return Err(Error::input(format!(
            "{}: dynamics.director_inertia is only used by dynamics.director = \"inertial\" (this scene's is \"{kind}\")",
            r.at("dynamics.director_inertia")
        )));
    }
    if kind == "inertial" {
        let Some(friction) = friction else {
            return Err(r.missing(
                "dynamics.director_friction",
                "director friction eta1 (energy time per area), needed by dynamics.director = \"inertial\" as its damping",
            ));
        };
        let Some(inertia) = inertia else {
            return Err(r.missing(
                "dynamics.director_inertia",
                "director inertia eta0 (energy time^2 per area), needed by dynamics.director = \"inertial\"",
            ));
        };
        return Ok(Some(DirectorSpec {
            tilt_modulus,
            dynamics: DirectorDynamics::Inertial { friction, inertia },
        }));
    }
    let dynamics = match (kind, friction) {
        ("slaved", None) => DirectorDynamics::Slaved,
        ("slaved", Some(_)) => {
            return Err(Error::input(format!(
                "{}: dynamics.director_friction is not used by dynamics.director = \"slaved\" (remove one of the two keys)",
                r.at("dynamics.director_friction")
            )));
        }
        (_, Some(friction)) => DirectorDynamics::Frictional { friction },
        (_, None) => {
            return Err(r.missing(
                "dynamics.director_friction",
                "director friction eta1 (energy time per area), needed by dynamics.director = \"frictional\"",
            ));
        }
    };
    Ok(Some(DirectorSpec {
        tilt_modulus,
        dynamics,
    }))
}

/// A scene for `flicker dispersion`: the membrane, the fluid on both sides and the
/// q range. No grid, run, kinetics or integrator.
#[derive(Clone, Debug, PartialEq)]
pub struct DispersionScene {
    pub name: String,
    pub file: String,
    pub membrane: Membrane,
    /// Fluid density rho on each side [mass/length^3 = energy time^2/length^5].
    pub density: f64,
    /// Fluid viscosity eta on each side [energy time/length^3].
    pub viscosity: f64,
    pub q_min: f64,
    pub q_max: f64,
    /// Log-spaced wave numbers from q_min to q_max.
    pub points: usize,
    pub overrides: Vec<String>,
    pub resolved: String,
}

/// Most wave numbers a dispersion scene may ask for.
pub const MAX_DISPERSION_POINTS: u64 = 100_000;

/// Read and validate a `flicker dispersion` scene, applying overrides first.
/// Largest mu = rho gamma*/(eta^2 q) `flicker dispersion` solves: beyond it the
/// dispersion polynomial's coefficients span over 70 decades and spurious roots
/// pass the residual test (measured: clean to mu = 6e34, spurious roots by 6e42).
pub const MAX_DISPERSION_MU: f64 = 1e36;

pub fn load_dispersion(path: &Path, overrides: &[String]) -> Result<DispersionScene> {
    let (text, file, name) = read_text(path)?;
    parse_dispersion(&text, &file, &name, overrides)
}

/// A scene file's text, its displayed path and the scene name (the file stem).
fn read_text(path: &Path) -> Result<(String, String, String)> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => Error::input(format!("{file}: scene file not found")),
        _ => Error::input(format!("{file}: cannot read scene file: {e}")),
    })?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    Ok((text, file, name))
}

/// Parse a dispersion scene's text (see [`load_dispersion`]).
pub fn parse_dispersion(
    text: &str,
    file: &str,
    name: &str,
    overrides: &[String],
) -> Result<DispersionScene> {
    with_reader(text, file, overrides, |r| {
        read_dispersion_scene(r, name, overrides)
    })
}

fn read_dispersion_scene(r: &Reader, name: &str, overrides: &[String]) -> Result<DispersionScene> {
    for t in ["membrane", "fluid", "dynamics", "dispersion"] {
        r.has_table(t)?;
    }
    // Keys of simulation scenes that a dispersion relation has no use for.
    for k in [
        "box",
        "run",
        "observe",
        "dynamics.kinetics",
        "dynamics.friction",
        "dynamics.integrator",
        "dynamics.dt",
        "dynamics.allow_unstable",
    ] {
        if r.lookup(k).is_some() {
            return Err(Error::input(format!(
                "{}: {k} is not used by `flicker dispersion` (it reads [membrane], [fluid], [dispersion], dynamics.viscosity and the director keys)",
                r.at(k)
            )));
        }
    }
    let model = match r.choice(
        "membrane.model",
        &["elastic-surface", "director"],
        Some("elastic-surface"),
        "the membrane model",
    )? {
        "director" => ModelKind::Director,
        _ => ModelKind::ElasticSurface,
    };
    let kappa = r.f64(
        "membrane.kappa",
        None,
        Range::Positive,
        "bending rigidity, energy units",
    )?;
    let kt = r.f64("membrane.kT", Some(1.0), Range::Positive, "thermal energy")?;
    let director = read_director(r, model)?;
    let density = r.f64(
        "fluid.density",
        None,
        Range::Positive,
        "fluid density rho on each side, mass per volume",
    )?;
    let viscosity = r.f64(
        "dynamics.viscosity",
        None,
        Range::Positive,
        "fluid viscosity eta on each side, energy time per volume",
    )?;
    let q_min = r.f64(
        "dispersion.q_min",
        None,
        Range::Positive,
        "smallest wave number, 1/length",
    )?;
    let q_max = r.f64(
        "dispersion.q_max",
        None,
        Range::Positive,
        "largest wave number, 1/length",
    )?;
    if q_max <= q_min {
        let v = r.lookup("dispersion.q_max").unwrap();
        return Err(r.bad(
            "dispersion.q_max",
            v,
            &format!("> dispersion.q_min = {q_min:e}"),
        ));
    }
    let points = r.u64("dispersion.points", Some(200), 2, MAX_DISPERSION_POINTS, "")? as usize;
    // Every wave number in range must be stable: gamma*(q_min) > 0 (gamma* grows with q).
    let tension = r.f64("membrane.tension", Some(0.0), Range::Any, "surface tension")?;
    let kq2 = kappa * q_min * q_min;
    let (floor, doc) = match &director {
        None => (-kq2, "-kappa*q_min^2"),
        Some(d) => (
            -d.tilt_modulus * kq2 / (d.tilt_modulus + kq2),
            "-k2*kappa*q_min^2/(k2 + kappa*q_min^2)",
        ),
    };
    if tension <= floor {
        let v = r.lookup("membrane.tension").unwrap();
        return Err(r.bad(
            "membrane.tension",
            v,
            &format!(
                "> {doc} = {floor:.6e} with q_min = dispersion.q_min: below it the effective tension is negative and the flat membrane unstable"
            ),
        ));
    }
    // The nearly inviscid end: mu = rho gamma*/(eta^2 q) of the elastic surface
    // (always solved; the directors' gamma* is smaller), largest at a range end.
    let mu_at = |q: f64| density * (tension + kappa * q * q) / (viscosity * viscosity * q);
    let mu_max = mu_at(q_min).max(mu_at(q_max));
    if mu_max > MAX_DISPERSION_MU {
        let v = r.lookup("dynamics.viscosity").unwrap();
        let least = viscosity * (mu_max / MAX_DISPERSION_MU).sqrt();
        return Err(r.bad(
            "dynamics.viscosity",
            v,
            &format!(
                ">= {least:.3e} for this fluid.density and q range: mu = rho (tension + kappa q^2)/(eta^2 q) reaches {mu_max:.3e} > {MAX_DISPERSION_MU:e}, where the membrane mode's damping (Gamma/f0 ~ mu^(-1/4)) and the roots lose their digits"
            ),
        ));
    }
    let mut scene = DispersionScene {
        name: name.to_string(),
        file: r.file.to_string(),
        membrane: Membrane {
            model,
            kappa,
            tension,
            kt,
            director,
            two_sheet: None,
            tethered: None,
        },
        density,
        viscosity,
        q_min,
        q_max,
        points,
        overrides: overrides.to_vec(),
        resolved: String::new(),
    };
    scene.resolved = resolved_dispersion_toml(&scene);
    Ok(scene)
}

/// A dispersion scene with every default filled in, as TOML (stored in the output).
pub fn resolved_dispersion_toml(s: &DispersionScene) -> String {
    let f = |x: f64| format!("{x:e}");
    let m = &s.membrane;
    let mut out = format!(
        "# resolved dispersion scene '{}' (from {})\n",
        s.name, s.file
    );
    for o in &s.overrides {
        out += &format!("# --set {o}\n");
    }
    out += &format!(
        "[membrane]\nmodel = \"{}\"\nkappa = {}\ntension = {}\nkT = {}\n",
        m.model.name(),
        f(m.kappa),
        f(m.tension),
        f(m.kt)
    );
    if let Some(d) = &m.director {
        out += &format!("tilt_modulus = {}\n", f(d.tilt_modulus));
    }
    out += &format!("\n[fluid]\ndensity = {}\n", f(s.density));
    out += &format!("\n[dynamics]\nviscosity = {}\n", f(s.viscosity));
    match m.director.as_ref().map(|d| d.dynamics) {
        Some(DirectorDynamics::Slaved) => out += "director = \"slaved\"\n",
        Some(DirectorDynamics::Frictional { friction }) => {
            out += &format!(
                "director = \"frictional\"\ndirector_friction = {}\n",
                f(friction)
            )
        }
        Some(DirectorDynamics::Inertial { friction, inertia }) => {
            out += &format!(
                "director = \"inertial\"\ndirector_friction = {}\ndirector_inertia = {}\n",
                f(friction),
                f(inertia)
            )
        }
        None => {}
    }
    out += &format!(
        "\n[dispersion]\nq_min = {}\nq_max = {}\npoints = {}\n",
        f(s.q_min),
        f(s.q_max),
        s.points
    );
    out
}

/// The `[run]` key that does not change results (left out of scene comparisons).
const CHECKPOINT_KEY: &str = "checkpoint_every";

/// The first key whose value differs between two resolved scenes, as "key = a
/// there, b here"; `None` if they describe the same run. Comments (the file
/// name, the --set lines, whose values are already applied) and
/// `run.checkpoint_every` (which does not change results) are ignored.
pub fn physics_difference(there: &str, here: &str) -> Option<String> {
    fn keyed(text: &str) -> Vec<(String, String)> {
        let mut table = String::new();
        let mut out = Vec::new();
        for line in text.lines().map(str::trim) {
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            if let Some(t) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                table = t.to_string();
                continue;
            }
            let (k, v) = line.split_once('=').unwrap_or((line, ""));
            let k = k.trim();
            if table == "run" && k == CHECKPOINT_KEY {
                continue;
            }
            out.push((format!("{table}.{k}"), v.trim().to_string()));
        }
        out
    }
    let (a, b) = (keyed(there), keyed(here));
    for i in 0..a.len().max(b.len()) {
        match (a.get(i), b.get(i)) {
            (Some((ka, va)), Some((kb, vb))) if ka == kb && va == vb => continue,
            (Some((ka, va)), Some((kb, vb))) if ka == kb => {
                return Some(format!("{ka} = {va} there, {vb} here"));
            }
            (Some((ka, va)), _) if !b.iter().any(|(k, _)| k == ka) => {
                return Some(format!("{ka} = {va} there, not set here"));
            }
            (_, Some((kb, vb))) if !a.iter().any(|(k, _)| k == kb) => {
                return Some(format!("{kb} = {vb} here, not set there"));
            }
            _ => return Some("the keys differ".into()),
        }
    }
    None
}

/// The scene with every default filled in, as TOML.
pub fn resolved_toml(s: &Scene) -> String {
    let mut out = String::new();
    let f = |x: f64| format!("{x:e}");
    let bins = |b: Bins| match b {
        Bins::Distinct => "\"distinct\"".to_string(),
        Bins::Shells(k) => k.to_string(),
    };
    out += &format!("# resolved scene '{}' (from {})\n", s.name, s.file);
    for o in &s.overrides {
        out += &format!("# --set {o}\n");
    }
    out += "[membrane]\n";
    out += &format!(
        "model = \"{}\"\nkappa = {}\ntension = {}\nkT = {}\n",
        s.membrane.model.name(),
        f(s.membrane.kappa),
        f(s.membrane.tension),
        f(s.membrane.kt)
    );
    if let Some(d) = &s.membrane.director {
        out += &format!("tilt_modulus = {}\n", f(d.tilt_modulus));
    }
    if let Some(ts) = &s.membrane.two_sheet {
        let kind = |k: &SheetKind| match *k {
            SheetKind::Fluid { stretching } => format!(
                "sheet = \"fluid\"\n{}",
                stretching.map_or(String::new(), |b| format!("stretching = {}\n", f(b)))
            ),
            SheetKind::Tethered {
                lame_mu,
                lame_lambda,
            } => format!(
                "sheet = \"tethered\"\nlame_mu = {}\nlame_lambda = {}\n",
                f(lame_mu),
                f(lame_lambda)
            ),
        };
        out += &format!("separation = {}\n", f(ts.separation));
        out += &kind(&ts.sheets[0].kind);
        let b = &ts.sheets[1];
        out += &format!(
            "\n[membrane.second]\nkappa = {}\ntension = {}\n{}",
            f(b.kappa),
            f(b.tension),
            kind(&b.kind)
        );
        if let Some(z) = b.friction {
            out += &format!("friction = {}\n", f(z));
        }
    }
    if let Some(t) = &s.membrane.tethered {
        out += &format!("lame_mu = {}\nlame_lambda = {}\n", f(t.mu), f(t.lambda));
    }
    out += &format!("\n[box]\nn = {}\nlength = {}\n", s.box_.n, f(s.box_.length));
    let d = &s.dynamics;
    out += &format!("\n[dynamics]\nkinetics = \"{}\"\n", d.kinetics.name());
    if let Some(v) = d.viscosity {
        out += &format!("viscosity = {}\n", f(v));
    }
    if let Some(z) = d.friction {
        out += &format!("friction = {}\n", f(z));
    }
    if let Some(z) = d.friction_inplane {
        out += &format!("friction_inplane = {}\n", f(z));
    }
    if d.integrator == IntegratorKind::Hmc {
        out += &format!("hmc_steps = {}\n", d.hmc_steps);
    }
    if s.membrane.model == ModelKind::Tethered {
        let p = if d.phonons_integrated {
            "integrated"
        } else {
            "explicit"
        };
        out += &format!("phonons = \"{p}\"\n");
    }
    out += &format!(
        "integrator = \"{}\"\ndt = {}\nallow_unstable = {}\n",
        d.integrator.name(),
        f(d.dt),
        d.allow_unstable
    );
    match s.membrane.director.as_ref().map(|d| d.dynamics) {
        Some(DirectorDynamics::Slaved) => out += "director = \"slaved\"\n",
        Some(DirectorDynamics::Frictional { friction }) => {
            out += &format!(
                "director = \"frictional\"\ndirector_friction = {}\n",
                f(friction)
            )
        }
        Some(DirectorDynamics::Inertial { friction, inertia }) => {
            out += &format!(
                "director = \"inertial\"\ndirector_friction = {}\ndirector_inertia = {}\n",
                f(friction),
                f(inertia)
            )
        }
        None => {}
    }
    let r = &s.run;
    let init = match r.initial {
        Initial::Equilibrium => "equilibrium",
        Initial::Flat => "flat",
    };
    out += &format!(
        "\n[run]\nsteps = {}\nequilibration = {}\nreplicas = {}\nseed = {}\ninitial = \"{init}\"\n",
        r.steps, r.equilibration, r.replicas, r.seed
    );
    if r.presample > 0 {
        out += &format!(
            "presample = {}\npresample_dt = {}\npresample_steps = {}\n",
            r.presample,
            f(r.presample_dt),
            r.presample_steps
        );
    }
    match r.checkpoint_every {
        Some(crate::checkpoint::Every::Steps(n)) => out += &format!("{CHECKPOINT_KEY} = {n}\n"),
        Some(crate::checkpoint::Every::Seconds(x)) => {
            out += &format!("{CHECKPOINT_KEY} = \"{x} s\"\n")
        }
        None => {}
    }
    if let Some(sp) = &s.observe.spectrum {
        out += &format!(
            "\n[observe.spectrum]\nevery = {}\nbins = {}\n",
            sp.every,
            bins(sp.bins)
        );
        if s.membrane.director.is_some() {
            out += &format!("director = {}\n", sp.director);
        }
    }
    if let Some(c) = &s.observe.correlation {
        out += &format!(
            "\n[observe.correlation]\nevery = {}\nmax_lag = {}\nbins = {}\n",
            c.every,
            c.max_lag,
            bins(c.bins)
        );
        if s.membrane.director.is_some() {
            out += &format!("director = {}\n", c.director);
        }
        if let Some(f) = &c.statics {
            out += &format!("statics = {f:?}\n");
        }
        if c.twin {
            out += "twin = true\n";
        }
        if c.phonons {
            out += "phonons = true\n";
        }
        if let Some(v) = c.z_q_min {
            out += &format!("z_q_min = {v:e}\n");
        }
        if let Some(v) = c.z_q_max {
            out += &format!("z_q_max = {v:e}\n");
        }
    }
    if let Some(sc) = &s.observe.scattering {
        let ks: Vec<String> = sc.k.iter().map(|k| format!("{k:e}")).collect();
        out += &format!(
            "\n[observe.scattering]\nk = [{}]\nevery = {}\nmax_lag = {}\n",
            ks.join(", "),
            sc.every,
            sc.max_lag
        );
        if let Some(ki) = &sc.k_inplane {
            let ks: Vec<String> = ki.iter().map(|k| format!("{k:e}")).collect();
            out += &format!("k_inplane = [{}]\n", ks.join(", "));
        }
        if let Some(t) = sc.fit_t_min {
            out += &format!("fit_t_min = {t:e}\n");
        }
        if let Some(t) = sc.fit_t_max {
            out += &format!("fit_t_max = {t:e}\n");
        }
        if let Some(f) = &sc.statics {
            out += &format!("statics = {f:?}\n");
        }
    }
    if let Some(fl) = &s.observe.flicker {
        out += &format!(
            "\n[observe.flicker]\nevery = {}\nsegment = {}\n",
            fl.every, fl.segment
        );
        if let Some(w) = fl.fit_omega_min {
            out += &format!("fit_omega_min = {}\n", f(w));
        }
        if let Some(w) = fl.fit_omega_max {
            out += &format!("fit_omega_max = {}\n", f(w));
        }
    }
    if let Some(m) = &s.observe.msd {
        out += &format!(
            "\n[observe.msd]\nevery = {}\nmax_lag = {}\n",
            m.every, m.max_lag
        );
    }
    if let Some(rs) = &s.observe.response {
        out += &format!(
            "\n[observe.response]\namplitude = {}\nevery = {}\nmax_lag = {}\nq_min = {}\n",
            f(rs.amplitude),
            rs.every,
            rs.max_lag,
            f(rs.q_min)
        );
        if rs.q_max < f64::MAX {
            out += &format!("q_max = {}\n", f(rs.q_max));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = r#"
[membrane]
kappa = 20.0
[box]
n = 16
length = 10.0
[dynamics]
kinetics = "zimm"
viscosity = 1.0
dt = 0.01
[run]
steps = 100
[observe.spectrum]
every = 10
"#;

    #[test]
    fn parses_and_resolves() {
        let s = parse(OK, "t.toml", "t", &[]).unwrap();
        assert_eq!(s.box_.n, 16);
        assert_eq!(s.membrane.kt, 1.0);
        // The resolved text parses back to the same scene.
        let again = parse(&s.resolved, "t.toml", "t", &[]).unwrap();
        assert_eq!(again.membrane, s.membrane);
        assert_eq!(again.dynamics, s.dynamics);
    }

    #[test]
    fn errors_name_key_and_line() {
        let bad = OK.replace("n = 16", "n = 15");
        let e = parse(&bad, "t.toml", "t", &[]).unwrap_err().to_string();
        assert!(e.contains("t.toml:5") && e.contains("box.n"), "{e}");
        let bad = OK.replace("kappa = 20.0", "kappa = 20.0\nkapa = 1");
        let e = parse(&bad, "t.toml", "t", &[]).unwrap_err().to_string();
        assert!(e.contains("unknown key membrane.kapa"), "{e}");
        let e = parse(OK, "t.toml", "t", &["membrane.kappa=-1".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--set membrane.kappa") && e.contains("> 0"),
            "{e}"
        );
        let e = parse(OK, "t.toml", "t", &["membrane.kappa=nan".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("membrane.kappa"), "{e}");
    }

    #[test]
    fn overrides_apply() {
        let s = parse(
            OK,
            "t.toml",
            "t",
            &[
                "dynamics.integrator=heun".into(),
                "membrane.kappa=12.5".into(),
            ],
        )
        .unwrap();
        assert_eq!(s.dynamics.integrator, IntegratorKind::Heun);
        assert_eq!(s.membrane.kappa, 12.5);
        assert!(s.resolved.contains("# --set membrane.kappa=12.5"));
    }

    #[test]
    fn checkpoint_cadence_in_steps_or_wall_time() {
        use crate::checkpoint::Every;
        let every = |v: &str| {
            let t = OK.replace(
                "steps = 100",
                &format!("steps = 100\ncheckpoint_every = {v}"),
            );
            let s = parse(&t, "t.toml", "t", &[]).unwrap();
            // The resolved text keeps it and parses back to it.
            let again = parse(&s.resolved, "t.toml", "t", &[]).unwrap();
            assert_eq!(again.run, s.run);
            s.run.checkpoint_every.unwrap()
        };
        assert_eq!(every("500"), Every::Steps(500));
        assert_eq!(every("\"500 steps\""), Every::Steps(500));
        assert_eq!(every("\"30 s\""), Every::Seconds(30.0));
        assert_eq!(every("\"2.5min\""), Every::Seconds(150.0));
        assert_eq!(every("\"2 h\""), Every::Seconds(7200.0));
    }

    #[test]
    fn physics_difference_ignores_comments_and_cadence() {
        let a = parse(OK, "a.toml", "t", &[]).unwrap().resolved;
        let b = parse(
            OK,
            "other/path.toml",
            "t",
            &["run.checkpoint_every=9".into()],
        )
        .unwrap()
        .resolved;
        assert_eq!(physics_difference(&a, &b), None);
        let c = parse(OK, "a.toml", "t", &["run.seed=3".into()])
            .unwrap()
            .resolved;
        assert_eq!(
            physics_difference(&a, &c).unwrap(),
            "run.seed = 1 there, 3 here"
        );
    }
}
