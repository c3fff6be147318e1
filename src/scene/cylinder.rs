//! The scene of `membrane.model = "cylinder"` (Foltin's nearly cylindrical
//! membrane, docs/cylinder.md): its own key set, read with the shared `Reader`
//! so that errors look like every other scene's.

use super::{Error, Range, Reader, Result, with_reader};
use std::path::Path;

/// Largest mode indices: the run keeps one state per (n, m) and per replica.
pub const MAX_N: u64 = 64;
pub const MAX_M: u64 = 256;
/// Fewest steps of a stochastic run: the rate estimator's lag is at least 1 step
/// and at most steps/4, so that most of the run gives lagged products.
pub const MIN_STEPS: u64 = 4;

/// A validated cylinder scene (lengths in the units of `cylinder.radius`).
#[derive(Clone, Debug)]
pub struct CylinderScene {
    pub name: String,
    pub file: String,
    pub kappa: f64,
    pub kt: f64,
    /// Pressure difference inside minus outside, energy per volume.
    pub pressure: f64,
    pub area_conservation: bool,
    pub radius: f64,
    pub length: f64,
    pub max_n: u64,
    pub max_m: u64,
    /// 1/lambda of Foltin's Rouse mobility.
    pub friction: f64,
    pub dt: f64,
    pub steps: u64,
    pub equilibration: u64,
    pub replicas: u64,
    pub seed: u64,
    /// `run.initial = "perturbed"`: noise off, every mode starts at amplitude 1.
    pub deterministic: bool,
    pub overrides: Vec<String>,
    pub resolved: String,
}

impl CylinderScene {
    /// Foltin's dimensionless pressure dp R^3 / kappa (the unit cylinder's dp).
    pub fn reduced_pressure(&self) -> f64 {
        self.pressure * self.radius.powi(3) / self.kappa
    }
    /// Surface area 2 pi R L of the reference cylinder.
    pub fn area(&self) -> f64 {
        2.0 * std::f64::consts::PI * self.radius * self.length
    }
}

/// Whether the scene at `path` (after the overrides) is a cylinder scene.
pub fn is_cylinder(path: &Path, overrides: &[String]) -> Result<bool> {
    let (text, file, _) = super::read_text(path)?;
    with_reader(&text, &file, overrides, |r| {
        Ok(matches!(r.lookup("membrane.model"), Some(toml::Value::String(s)) if s == "cylinder"))
    })
}

pub fn load_cylinder(path: &Path, overrides: &[String]) -> Result<CylinderScene> {
    let (text, file, name) = super::read_text(path)?;
    parse_cylinder(&text, &file, &name, overrides)
}

pub fn parse_cylinder(
    text: &str,
    file: &str,
    name: &str,
    overrides: &[String],
) -> Result<CylinderScene> {
    with_reader(text, file, overrides, |r| read(r, name, overrides))
}

fn read(r: &Reader, name: &str, overrides: &[String]) -> Result<CylinderScene> {
    for t in ["membrane", "cylinder", "dynamics", "run"] {
        r.has_table(t)?;
    }
    // Keys of the planar scenes that the cylinder has no use for.
    for k in [
        "box",
        "observe",
        "fluid",
        "dispersion",
        "membrane.tension",
        "membrane.tilt_modulus",
        "dynamics.viscosity",
        "dynamics.integrator",
        "dynamics.director",
        "dynamics.allow_unstable",
        "run.checkpoint_every",
    ] {
        if r.lookup(k).is_some() {
            return Err(Error::input(format!(
                "{}: {k} is not used by membrane.model = \"cylinder\" (it reads [membrane], [cylinder], dynamics.kinetics/friction/dt and [run]; the tension is the multiplier of eq. 16)",
                r.at(k)
            )));
        }
    }
    let kappa = r.f64(
        "membrane.kappa",
        Some(1.0),
        Range::Positive,
        "bending rigidity",
    )?;
    let kt = r.f64("membrane.kT", Some(1.0), Range::Positive, "thermal energy")?;
    let pressure = r.f64(
        "membrane.pressure",
        Some(0.0),
        Range::Any,
        "pressure difference dp",
    )?;
    let area_conservation = r.bool("membrane.area_conservation", true)?;
    let radius = r.f64("cylinder.radius", Some(1.0), Range::Positive, "radius")?;
    let length = r.f64("cylinder.length", None, Range::Positive, "cylinder length")?;
    let max_n = r.u64("cylinder.max_n", Some(3), 0, MAX_N, "")?;
    let max_m = r.u64("cylinder.max_m", Some(4), 0, MAX_M, "")?;
    if max_m == 0 && max_n <= 1 && area_conservation {
        return Err(Error::input(format!(
            "{}: cylinder.max_n = {max_n}, cylinder.max_m = 0: no modes to run (with m = 0 only n = 0..{max_n}: (0, 0) is frozen by membrane.area_conservation = true and (1, 0) is a rigid translation); raise cylinder.max_m to at least 1 or cylinder.max_n to at least 2",
            r.at("cylinder.max_m")
        )));
    }
    r.choice("dynamics.kinetics", &["rouse"], Some("rouse"), "kinetics")?;
    let friction = r.f64(
        "dynamics.friction",
        None,
        Range::Positive,
        "friction 1/lambda",
    )?;
    let dt = r.f64("dynamics.dt", None, Range::Positive, "time step")?;
    let steps = r.u64("run.steps", None, 1, 1_000_000_000, "number of steps")?;
    let equilibration = r.u64("run.equilibration", Some(0), 0, 1_000_000_000, "")?;
    let replicas = r.u64("run.replicas", Some(8), 1, 100_000, "")?;
    let seed = r.u64("run.seed", Some(1), 0, i64::MAX as u64, "")?;
    let deterministic = r.choice(
        "run.initial",
        &["equilibrium", "perturbed"],
        Some("equilibrium"),
        "start state",
    )? == "perturbed";
    if !deterministic && steps < MIN_STEPS {
        let v = r.lookup("run.steps").unwrap();
        return Err(r.bad(
            "run.steps",
            v,
            &format!("at least {MIN_STEPS} for a stochastic cylinder run (the rate estimator correlates amplitudes a lag of 1 to run.steps/4 steps apart)"),
        ));
    }
    if !deterministic && replicas < 2 {
        let v = r.lookup("run.replicas").unwrap();
        return Err(r.bad(
            "run.replicas",
            v,
            "at least 2 for a stochastic cylinder run (the error bars come from the spread over replicas)",
        ));
    }
    let mut s = CylinderScene {
        name: name.to_string(),
        file: r.file.to_string(),
        kappa,
        kt,
        pressure,
        area_conservation,
        radius,
        length,
        max_n,
        max_m,
        friction,
        dt,
        steps,
        equilibration,
        replicas,
        seed,
        deterministic,
        overrides: overrides.to_vec(),
        resolved: String::new(),
    };
    s.resolved = resolved(&s);
    Ok(s)
}

/// The scene with every default filled in, as TOML (stored in the output).
fn resolved(s: &CylinderScene) -> String {
    let f = |x: f64| format!("{x:e}");
    format!(
        "# resolved cylinder scene '{}' (from {})\n[membrane]\nmodel = \"cylinder\"\nkappa = {}\nkT = {}\npressure = {}\narea_conservation = {}\n\n[cylinder]\nradius = {}\nlength = {}\nmax_n = {}\nmax_m = {}\n\n[dynamics]\nkinetics = \"rouse\"\nfriction = {}\ndt = {}\n\n[run]\nsteps = {}\nequilibration = {}\nreplicas = {}\nseed = {}\ninitial = \"{}\"\n",
        s.name,
        s.file,
        f(s.kappa),
        f(s.kt),
        f(s.pressure),
        s.area_conservation,
        f(s.radius),
        f(s.length),
        s.max_n,
        s.max_m,
        f(s.friction),
        f(s.dt),
        s.steps,
        s.equilibration,
        s.replicas,
        s.seed,
        if s.deterministic {
            "perturbed"
        } else {
            "equilibrium"
        }
    )
}
