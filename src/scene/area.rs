//! The scene of a nearly planar Helfrich sheet under a global area constraint
//! (Foltin section III, docs/area-constraint.md): `membrane.area_constraint = true`
//! makes the tension the multiplier that keeps the excess area fixed; `false` runs
//! the same path at a fixed tension for comparison. Read with the shared `Reader`.

use super::{Bins, Error, Range, Reader, Result, read_sheet_and_box, with_reader};
use crate::kinetics::Kinetics;
use std::path::Path;

/// Largest grid side of this path (one complex amplitude per mode and replica).
pub const MAX_N: u64 = 2048;

/// How the sheet starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Start {
    /// h(x) = height exp(-|x|^2 / (2 width^2)) at the box centre; noise off.
    Bump { width: f64, height: f64 },
    /// An exact equilibrium draw (at the saddle tension for a fixed area, rescaled
    /// to the target area; at the fixed tension otherwise).
    Equilibrium,
}

#[derive(Clone, Debug)]
pub struct AreaScene {
    pub name: String,
    pub file: String,
    pub kappa: f64,
    pub kt: f64,
    /// true: sigma(t) is the multiplier conserving the excess area.
    pub constraint: bool,
    /// Target excess area fraction (Delta A)/A of a stochastic fixed-area run.
    pub excess_area: Option<f64>,
    /// Fixed tension (area_constraint = false only).
    pub tension: f64,
    pub n: usize,
    pub length: f64,
    pub kinetics: Kinetics,
    pub kinetics_name: &'static str,
    pub dt: f64,
    /// Step dt_k = max(dt, dt_relative t_k) (deterministic runs).
    pub dt_relative: Option<f64>,
    pub noise: bool,
    pub steps: u64,
    pub equilibration: u64,
    pub replicas: u64,
    pub seed: u64,
    pub start: Start,
    /// Bump observation interval, steps (deterministic runs).
    pub bump_every: u64,
    /// Spectrum observation interval, steps, and bins (stochastic runs).
    pub spectrum_every: u64,
    pub bins: Bins,
    pub overrides: Vec<String>,
    pub resolved: String,
}

impl AreaScene {
    pub fn area(&self) -> f64 {
        self.length * self.length
    }
    pub fn q_min(&self) -> f64 {
        2.0 * std::f64::consts::PI / self.length
    }
}

/// The keys only this path reads: a planar scene naming one of them is refused.
pub const KEYS: &[&str] = &[
    "membrane.area_constraint",
    "membrane.excess_area",
    "dynamics.noise",
    "dynamics.dt_relative",
    "run.bump_width",
    "run.bump_height",
    "observe.bump.every",
];

/// Whether the scene at `path` (after the overrides) is an area-constraint scene:
/// it names `membrane.area_constraint` (true or false) and is not a cylinder.
pub fn is_area(path: &Path, overrides: &[String]) -> Result<bool> {
    let (text, file, _) = super::read_text(path)?;
    with_reader(&text, &file, overrides, |r| {
        let cyl =
            matches!(r.lookup("membrane.model"), Some(toml::Value::String(s)) if s == "cylinder");
        Ok(!cyl && r.lookup("membrane.area_constraint").is_some())
    })
}

pub fn load_area(path: &Path, overrides: &[String]) -> Result<AreaScene> {
    let (text, file, name) = super::read_text(path)?;
    parse_area(&text, &file, &name, overrides)
}

pub fn parse_area(text: &str, file: &str, name: &str, overrides: &[String]) -> Result<AreaScene> {
    with_reader(text, file, overrides, |r| read(r, name, overrides))
}

fn not_used(r: &Reader, k: &str, why: &str) -> Error {
    Error::input(format!(
        "{}: {k} is not used by an area-constraint scene ({why})",
        r.at(k)
    ))
}

fn read(r: &Reader, name: &str, overrides: &[String]) -> Result<AreaScene> {
    for t in ["membrane", "box", "dynamics", "run", "observe"] {
        r.has_table(t)?;
    }
    for k in [
        "fluid",
        "dispersion",
        "cylinder",
        "membrane.pressure",
        "membrane.area_conservation",
        "membrane.tilt_modulus",
        "membrane.separation",
        "membrane.sheet",
        "membrane.stretching",
        "membrane.lame_mu",
        "membrane.lame_lambda",
        "membrane.second",
        "dynamics.integrator",
        "dynamics.hmc_steps",
        "dynamics.friction_inplane",
        "dynamics.director",
        "dynamics.director_friction",
        "dynamics.director_inertia",
        "dynamics.allow_unstable",
        "run.checkpoint_every",
        "observe.correlation",
        "observe.msd",
        "observe.scattering",
        "observe.response",
        "observe.flicker",
        "observe.spectrum.director",
    ] {
        if r.lookup(k).is_some() {
            return Err(not_used(
                r,
                k,
                "it reads membrane.kappa/kT/tension/excess_area, [box], dynamics.kinetics/friction/viscosity/dt/dt_relative/noise, [run] and observe.spectrum or observe.bump; the step is the exact one",
            ));
        }
    }
    r.choice(
        "membrane.model",
        &["elastic-surface"],
        Some("elastic-surface"),
        "the membrane model (the area constraint is for the Helfrich sheet)",
    )?;
    let constraint = r.bool("membrane.area_constraint", false)?;
    let (kappa, kt, n, length) = read_sheet_and_box(r, MAX_N)?;
    let q_min = 2.0 * std::f64::consts::PI / length;
    let noise = r.bool("dynamics.noise", true)?;
    let tension = if constraint {
        if r.lookup("membrane.tension").is_some() {
            return Err(Error::input(format!(
                "{}: membrane.tension is not used with membrane.area_constraint = true (the tension is the multiplier that keeps the excess area fixed)",
                r.at("membrane.tension")
            )));
        }
        0.0
    } else {
        let lo = -kappa * q_min * q_min;
        let t = r.f64("membrane.tension", Some(0.0), Range::Any, "tension")?;
        if t <= lo {
            let v = r.lookup("membrane.tension").unwrap();
            return Err(r.bad(
                "membrane.tension",
                v,
                &format!(
                    "> -kappa (2 pi/L)^2 = {lo:e} (below, the q_min modes are physically unstable)"
                ),
            ));
        }
        t
    };
    let excess_area = r.f64_opt("membrane.excess_area", Range::OpenClosed(0.0, 1.0))?;
    match (constraint && noise, excess_area.is_some()) {
        (true, false) => {
            return Err(r.missing(
                "membrane.excess_area",
                "the excess area fraction (Delta A)/A that a stochastic fixed-area run keeps, in (0, 1]",
            ));
        }
        (false, true) => {
            return Err(Error::input(format!(
                "{}: membrane.excess_area is only used by a stochastic fixed-area run (membrane.area_constraint = true, dynamics.noise = true); a deterministic run keeps its start's area",
                r.at("membrane.excess_area")
            )));
        }
        _ => {}
    }
    let (kinetics, kinetics_name) = read_kinetics(r)?;
    let dt = r.f64("dynamics.dt", None, Range::Positive, "time step")?;
    let dt_relative = r.f64_opt("dynamics.dt_relative", Range::OpenClosed(0.0, 0.1))?;
    if noise && dt_relative.is_some() {
        return Err(Error::input(format!(
            "{}: dynamics.dt_relative is only used with dynamics.noise = false (a stochastic run keeps dt fixed)",
            r.at("dynamics.dt_relative")
        )));
    }
    let steps = r.u64("run.steps", None, 1, 1_000_000_000, "number of steps")?;
    let equilibration = r.u64("run.equilibration", Some(0), 0, 1_000_000_000, "")?;
    let replicas = r.u64(
        "run.replicas",
        Some(if noise { 8 } else { 1 }),
        1,
        100_000,
        "",
    )?;
    let seed = r.u64("run.seed", Some(1), 0, i64::MAX as u64, "")?;
    let initial = r.choice(
        "run.initial",
        &["gaussian-bump", "equilibrium"],
        Some(if noise {
            "equilibrium"
        } else {
            "gaussian-bump"
        }),
        "start state",
    )?;
    let start = match (initial, noise) {
        ("gaussian-bump", false) => {
            let width = r.f64(
                "run.bump_width",
                None,
                Range::Positive,
                "bump width w of h = height exp(-r^2/(2 w^2))",
            )?;
            let height = r.f64("run.bump_height", None, Range::Positive, "bump height")?;
            let sheet = crate::area::step::Sheet::radial(
                &crate::grid::ModeSet::new(n as usize, length),
                &kinetics,
                kappa,
                kt,
            );
            let least = crate::area::bump::smallest_height(&sheet, width);
            if height < least {
                let v = r.lookup("run.bump_height").unwrap();
                return Err(r.bad(
                    "run.bump_height",
                    v,
                    &format!(
                        ">= {least:.3e} for this grid and width (the start's moments of |h_q|^2 and its excess area, ~ height^2, must be >= {:e}, a factor 1e108 above the smallest normal float 2.2e-308, or they underflow during the run; the linear problem does not depend on the height)",
                        crate::area::bump::MOMENT_FLOOR
                    ),
                ));
            }
            let a = length / n as f64;
            if width < a || width > length / 8.0 {
                let v = r.lookup("run.bump_width").unwrap();
                return Err(r.bad(
                    "run.bump_width",
                    v,
                    &format!(
                        "in [box.length/box.n, box.length/8] = [{a:e}, {:e}] (resolved by the grid, far from its periodic images)",
                        length / 8.0
                    ),
                ));
            }
            Start::Bump { width, height }
        }
        ("equilibrium", true) => Start::Equilibrium,
        (i, _) => {
            let v = r.lookup("run.initial").unwrap();
            return Err(r.bad(
                "run.initial",
                v,
                if i == "equilibrium" {
                    "\"gaussian-bump\" with dynamics.noise = false (a deterministic run relaxes a bump)"
                } else {
                    "\"equilibrium\" with dynamics.noise = true (a stochastic run samples the ensemble)"
                },
            ));
        }
    };
    for k in ["run.bump_width", "run.bump_height"] {
        if !matches!(start, Start::Bump { .. }) && r.lookup(k).is_some() {
            return Err(Error::input(format!(
                "{}: {k} is only used with run.initial = \"gaussian-bump\"",
                r.at(k)
            )));
        }
    }
    if noise && replicas < 2 {
        let v = r.lookup("run.replicas").unwrap();
        return Err(r.bad(
            "run.replicas",
            v,
            "at least 2 for a stochastic run (the error bars come from the spread over replicas)",
        ));
    }
    if !noise && replicas != 1 {
        let v = r.lookup("run.replicas").unwrap();
        return Err(r.bad(
            "run.replicas",
            v,
            "1 with dynamics.noise = false (a deterministic run has one trajectory)",
        ));
    }
    let (bump_every, spectrum_every, bins) = if noise {
        if r.lookup("observe.bump").is_some() {
            return Err(Error::input(format!(
                "{}: observe.bump is only used with dynamics.noise = false (the bump's L(t))",
                r.at("observe.bump")
            )));
        }
        if !r.has_table("observe.spectrum")? {
            return Err(Error::input(format!(
                "{}: a stochastic area-constraint run needs [observe.spectrum] (its output is the spectrum)",
                r.file
            )));
        }
        let every = r.u64("observe.spectrum.every", Some(1), 1, steps, "")?;
        let bins = r.bins("observe.spectrum.bins", Bins::Distinct)?;
        (1, every, bins)
    } else {
        if r.lookup("observe.spectrum").is_some() {
            return Err(Error::input(format!(
                "{}: observe.spectrum is only used with dynamics.noise = true (a deterministic run observes the bump: [observe.bump])",
                r.at("observe.spectrum")
            )));
        }
        let every = r.u64("observe.bump.every", Some(1), 1, steps, "")?;
        (every, 1, Bins::Distinct)
    };
    let mut s = AreaScene {
        name: name.to_string(),
        file: r.file.to_string(),
        kappa,
        kt,
        constraint,
        excess_area,
        tension,
        n: n as usize,
        length,
        kinetics,
        kinetics_name,
        dt,
        dt_relative,
        noise,
        steps,
        equilibration,
        replicas,
        seed,
        start,
        bump_every,
        spectrum_every,
        bins,
        overrides: overrides.to_vec(),
        resolved: String::new(),
    };
    s.resolved = resolved(&s, r);
    Ok(s)
}

fn read_kinetics(r: &Reader) -> Result<(Kinetics, &'static str)> {
    let kind = r.choice(
        "dynamics.kinetics",
        &["rouse", "zimm", "rouse+zimm"],
        None,
        "kinetic coefficient",
    )?;
    let viscosity = r.f64_opt("dynamics.viscosity", Range::Positive)?;
    let friction = r.f64_opt("dynamics.friction", Range::Positive)?;
    let needs_visc = kind != "rouse";
    let needs_fric = kind != "zimm";
    if needs_visc && viscosity.is_none() {
        return Err(r.missing(
            "dynamics.viscosity",
            &format!("solvent viscosity eta, needed by kinetics = \"{kind}\""),
        ));
    }
    if needs_fric && friction.is_none() {
        return Err(r.missing(
            "dynamics.friction",
            &format!("friction zeta per area, needed by kinetics = \"{kind}\""),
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
    Ok(match kind {
        "rouse" => (
            Kinetics::Rouse {
                friction: friction.unwrap(),
            },
            "rouse",
        ),
        "zimm" => (
            Kinetics::Zimm {
                viscosity: viscosity.unwrap(),
            },
            "zimm",
        ),
        _ => (
            Kinetics::Crossover {
                friction: friction.unwrap(),
                viscosity: viscosity.unwrap(),
            },
            "rouse+zimm",
        ),
    })
}

/// The scene with every default filled in, as TOML (stored in the output).
fn resolved(s: &AreaScene, r: &Reader) -> String {
    let f = |x: f64| format!("{x:e}");
    let mut t = format!(
        "# resolved area-constraint scene '{}' (from {})\n[membrane]\nmodel = \"elastic-surface\"\nkappa = {}\nkT = {}\narea_constraint = {}\n",
        s.name,
        s.file,
        f(s.kappa),
        f(s.kt),
        s.constraint
    );
    if !s.constraint {
        t += &format!("tension = {}\n", f(s.tension));
    }
    if let Some(x) = s.excess_area {
        t += &format!("excess_area = {}\n", f(x));
    }
    t += &format!(
        "\n[box]\nn = {}\nlength = {}\n\n[dynamics]\nkinetics = \"{}\"\n",
        s.n,
        f(s.length),
        s.kinetics_name
    );
    for k in ["friction", "viscosity"] {
        if let Ok(Some(x)) = r.f64_opt(&format!("dynamics.{k}"), Range::Positive) {
            t += &format!("{k} = {}\n", f(x));
        }
    }
    t += &format!("dt = {}\nnoise = {}\n", f(s.dt), s.noise);
    if let Some(x) = s.dt_relative {
        t += &format!("dt_relative = {}\n", f(x));
    }
    t += &format!(
        "\n[run]\nsteps = {}\nequilibration = {}\nreplicas = {}\nseed = {}\n",
        s.steps, s.equilibration, s.replicas, s.seed
    );
    match s.start {
        Start::Bump { width, height } => {
            t += &format!(
                "initial = \"gaussian-bump\"\nbump_width = {}\nbump_height = {}\n\n[observe.bump]\nevery = {}\n",
                f(width),
                f(height),
                s.bump_every
            );
        }
        Start::Equilibrium => {
            let bins = match s.bins {
                Bins::Distinct => "\"distinct\"".to_string(),
                Bins::Shells(k) => k.to_string(),
            };
            t += &format!(
                "initial = \"equilibrium\"\n\n[observe.spectrum]\nevery = {}\nbins = {bins}\n",
                s.spectrum_every
            );
        }
    }
    t
}
