//! Foltin's incompressible fluid membrane on a cylinder (seed 001, PHYSICS.md §9,
//! docs/cylinder.md): `flicker run | theory | check` for `membrane.model = "cylinder"`.

pub mod sim;
pub mod theory;

use crate::error::{Error, Result};
use crate::io::h5::{self, Meta};
use crate::observe::{Data, Section};
use crate::scene::cylinder::{CylinderScene, load_cylinder};
use sim::Mode;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Rate unit lambda kappa / R^4 (Foltin's alpha/lambda on the unit cylinder).
fn rate_unit(s: &CylinderScene) -> f64 {
    s.kappa / (s.friction * s.radius.powi(4))
}

/// eq. 24 in physical units for mode (n, q).
pub fn rate_theory(s: &CylinderScene, n: u64, q: f64) -> f64 {
    rate_unit(s)
        * theory::rate_eq24(
            n as f64,
            q * s.radius,
            s.reduced_pressure(),
            s.area_conservation,
        )
}

/// kT over the mode energy: <|xi_nm|^2> = kT / (2 pi R L eps), eps = kappa/R^4 x
/// the bracket of eq. 24 (written here from eq. 24, not from the simulation's operator).
pub fn spectrum_theory(s: &CylinderScene, n: u64, q: f64) -> f64 {
    let nf = n as f64;
    let qr = q * s.radius;
    let k2 = nf * nf + qr * qr;
    let dp = s.reduced_pressure();
    let bracket = (nf * nf - 1.0).powi(2) + 2.0 * nf * nf * qr * qr + qr.powi(4) + dp * (k2 - 1.0);
    let eps = s.kappa / s.radius.powi(4) * bracket;
    if eps > 0.0 {
        s.kt / (s.area() * eps)
    } else {
        f64::NAN
    }
}

/// Refuse a physically unstable scene before running (exit 2), naming the band
/// and the fastest growing mode; with `allow` say what will be run instead.
pub fn stability(s: &CylinderScene, modes: &[Mode], allow: bool) -> Result<Option<String>> {
    let p = s.reduced_pressure();
    let bands = theory::unstable_bands(p);
    if bands.is_empty() {
        return Ok(None);
    }
    let fastest = modes
        .iter()
        .min_by(|a, b| a.rate.total_cmp(&b.rate))
        .filter(|m| m.rate < 0.0);
    let fast = match fastest {
        Some(m) => format!(
            "fastest growing mode (n, m) = ({}, {}), q = {:.6e}, growth rate {:.6e}",
            m.n, m.m, m.q, -m.rate
        ),
        None => format!(
            "no mode of this finite cylinder grows (q >= 2 pi / cylinder.length = {:.6e}, |n| <= cylinder.max_n): the band is unstable at longer wavelengths",
            2.0 * std::f64::consts::PI / s.length
        ),
    };
    let msg = format!(
        "{}: membrane.pressure = {}: physically unstable cylinder (dp R^3/kappa = {:.6} outside the stable interval (-2, 1)): unstable band {}; {fast}",
        s.file,
        s.pressure,
        p,
        bands.join(", ")
    );
    if allow {
        Ok(Some(msg))
    } else {
        Err(Error::input(format!(
            "{msg}; refused before running (--allow-unstable runs the deterministic linear growth)"
        )))
    }
}

/// A deterministic run measures each mode's rate from its amplitude while that
/// stays in [FLOOR, 1/FLOOR]; refuse (exit 2) a dt at which a mode leaves it in the
/// first step (|rate dt| > ln(1/FLOOR) = 667.7), naming the fastest mode.
pub fn deterministic_range(s: &CylinderScene, modes: &[Mode]) -> Result<()> {
    if !s.deterministic {
        return Ok(());
    }
    let Some(m) = modes
        .iter()
        .max_by(|a, b| a.rate.abs().total_cmp(&b.rate.abs()))
    else {
        return Ok(());
    };
    let step = (-m.rate * s.dt).exp();
    if (sim::FLOOR..=1.0 / sim::FLOOR).contains(&step) {
        return Ok(());
    }
    let limit = (1.0 / sim::FLOOR).ln();
    Err(Error::input(format!(
        "{}: dynamics.dt = {:e}: must be < ln(1e290)/|rate| = {:.6e} for a deterministic run (run.initial = \"perturbed\"): mode (n, m) = ({}, {}) with rate {:.6e} changes its amplitude by exp(-rate dt) = {:e} in one step, outside the range {} over which rates are measured at full floating-point precision",
        s.file,
        s.dt,
        limit / m.rate.abs(),
        m.n,
        m.m,
        m.rate,
        step,
        sim::RANGE
    )))
}

/// `flicker check` for a cylinder scene.
pub fn check(path: &Path, set: &[String]) -> Result<()> {
    let s = load_cylinder(path, set)?;
    let modes = sim::modes(&s);
    stability(&s, &modes, false)?;
    deterministic_range(&s, &modes)?;
    print!("{}", describe(&s, &modes));
    Ok(())
}

fn describe(s: &CylinderScene, modes: &[Mode]) -> String {
    format!(
        "scene {} ({}): model cylinder, Rouse mobility lambda = {:e}, local area conservation {}\n  radius {:e}, length {:e}, dp R^3/kappa = {}\n  {} modes (n = 0..{}, m = 0..{}; (1, 0) translation{} left out), exact OU per mode, {}\n  {} replicas x {} steps of dt = {:e}\n",
        s.name,
        s.file,
        1.0 / s.friction,
        s.area_conservation,
        s.radius,
        s.length,
        s.reduced_pressure(),
        modes.len(),
        s.max_n,
        s.max_m,
        if s.area_conservation {
            " and (0, 0) frozen by conservation"
        } else {
            ""
        },
        if s.deterministic {
            "deterministic (noise off, amplitude 1 at t = 0)"
        } else {
            "noise with detailed balance (variance kT / (A eps))"
        },
        if s.deterministic { 1 } else { s.replicas },
        s.steps,
        s.dt
    )
}

fn meta(s: &CylinderScene) -> Meta {
    Meta {
        strings: [
            Meta::identity(&s.resolved, &s.name, "cylinder"),
            vec![
                ("kinetics".into(), "rouse".into()),
                ("integrator".into(), "exact".into()),
                ("overrides".into(), s.overrides.join("\n")),
            ],
        ]
        .concat(),
        numbers: vec![
            ("dt".into(), s.dt),
            ("kT".into(), s.kt),
            ("radius".into(), s.radius),
            ("length".into(), s.length),
            ("pressure".into(), s.pressure),
        ],
        integers: vec![
            ("seed".into(), s.seed),
            ("replicas".into(), s.replicas),
            ("area_conservation".into(), s.area_conservation as u64),
            ("deterministic".into(), s.deterministic as u64),
        ],
    }
}

fn theory_section(s: &CylinderScene, modes: &[Mode]) -> Section {
    let mut sec = Section::new("modes");
    sec.datasets
        .push(("n".into(), Data::U64(modes.iter().map(|m| m.n).collect())));
    sec.datasets
        .push(("m".into(), Data::U64(modes.iter().map(|m| m.m).collect())));
    sec.datasets
        .push(("q".into(), Data::F64(modes.iter().map(|m| m.q).collect())));
    sec.datasets.push((
        "rate_theory".into(),
        Data::F64(modes.iter().map(|m| rate_theory(s, m.n, m.q)).collect()),
    ));
    sec.datasets.push((
        "S_theory".into(),
        Data::F64(modes.iter().map(|m| spectrum_theory(s, m.n, m.q)).collect()),
    ));
    sec
}

/// Foltin's Table I at the scene's pressure, with the exact eq. 24 at the scene's
/// smallest q and, when given, the measured rates: (n, m, rate, err) per mode.
pub fn table_i(s: &CylinderScene, measured: Option<(&[Mode], &[f64], &[f64])>) -> String {
    let p = s.reduced_pressure();
    let q1 = 2.0 * std::f64::consts::PI / s.length;
    let mut t = format!(
        "Table I (Foltin): alpha/lambda to lowest order in q, dp R^3/kappa = {p}; rates in units lambda kappa/R^4, q in 1/R\n  n              no local area conservation   local area conservation\n"
    );
    for row in theory::table_i(p) {
        let _ = writeln!(t, "  {:<14} {:<28} {}", row.band, row.without.0, row.with.0);
    }
    let _ = writeln!(
        t,
        "this scene ({}): coefficient of the leading term, from the mode at m = 1 (q R = {:.4}) for q^2 terms, m = 0 otherwise",
        if s.area_conservation {
            "local area conservation"
        } else {
            "no local area conservation"
        },
        q1 * s.radius
    );
    let _ = writeln!(
        t,
        "  n   m   Table I      eq. 24 exact{}",
        if measured.is_some() {
            "   measured               z vs eq. 24"
        } else {
            ""
        }
    );
    for row in theory::table_i(p) {
        let (_, coef, q2) = if s.area_conservation {
            row.with
        } else {
            row.without
        };
        let m = if q2 { 1 } else { 0 };
        if row.n > s.max_n || (q2 && s.max_m < 1) {
            continue;
        }
        let qr = m as f64 * q1 * s.radius;
        let norm = rate_unit(s) * if q2 { qr * qr } else { 1.0 };
        let exact = rate_theory(s, row.n, m as f64 * q1) / norm;
        let _ = write!(t, "  {:<3} {:<3} {:<12.6} {:<14.6}", row.n, m, coef, exact);
        if let Some((modes, rate, err)) = measured
            && let Some(j) = modes.iter().position(|md| md.n == row.n && md.m == m)
        {
            let z = if err[j] > 0.0 {
                format!("{:+.2}", (rate[j] / norm - exact) / (err[j] / norm))
            } else {
                format!("rel. {:+.1e}", rate[j] / norm / exact - 1.0)
            };
            let _ = write!(
                t,
                " {:<10.6} +- {:<9.2e} {z}",
                rate[j] / norm,
                err[j] / norm
            );
        }
        t.push('\n');
    }
    t
}

/// `flicker theory` for a cylinder scene: Table I printed, /modes theory written.
pub fn theory_command(
    path: &Path,
    set: &[String],
    out: Option<PathBuf>,
    force: bool,
) -> Result<()> {
    let s = load_cylinder(path, set)?;
    let modes = sim::modes(&s);
    let out = out.unwrap_or_else(|| Path::new("results").join(format!("{}-theory.h5", s.name)));
    crate::io::prepare_output(&out, force)?;
    h5::write(&out, &meta(&s), &[theory_section(&s, &modes)], force)?;
    print!("{}", table_i(&s, None));
    if let Some(w) = stability(&s, &modes, true)? {
        println!("warning: {w}");
    }
    println!("theory written to {}", out.display());
    Ok(())
}

/// `flicker run` for a cylinder scene.
pub fn run(
    path: &Path,
    set: &[String],
    out: Option<PathBuf>,
    force: bool,
    quiet: bool,
    allow_unstable: bool,
) -> Result<()> {
    let mut s = load_cylinder(path, set)?;
    let modes = sim::modes(&s);
    let unstable = stability(&s, &modes, allow_unstable)?;
    if unstable.is_some() {
        // Noise would only add a random start to the exponential growth.
        s.deterministic = true;
    }
    deterministic_range(&s, &modes)?;
    let out = out.unwrap_or_else(|| Path::new("results").join(format!("{}.h5", s.name)));
    crate::io::prepare_output(&out, force)?;
    let start = std::time::Instant::now();
    let mut sec = theory_section(&s, &modes);
    let th: Vec<f64> = modes.iter().map(|m| rate_theory(&s, m.n, m.q)).collect();
    let sth: Vec<f64> = modes
        .iter()
        .map(|m| spectrum_theory(&s, m.n, m.q))
        .collect();
    // Deterministic: /modes/lag holds the steps each rate was measured over.
    let mut lags: Vec<u64> = modes.iter().map(|m| m.lag as u64).collect();
    let (rate, rate_err, sp, sp_err) = if s.deterministic {
        let mut rate = Vec::with_capacity(modes.len());
        for (j, m) in modes.iter().enumerate() {
            let (x, k) = sim::deterministic(&s, m);
            if k == 0 {
                // deterministic_range refuses such a scene; never divide by zero steps.
                return Err(Error::runtime(format!(
                    "mode (n, m) = ({}, {}): its amplitude leaves {} in the first step; no rate measured",
                    m.n,
                    m.m,
                    sim::RANGE
                )));
            }
            lags[j] = k;
            rate.push(-x.ln() / (k as f64 * s.dt));
        }
        let n = modes.len();
        (rate, vec![0.0; n], vec![f64::NAN; n], vec![f64::NAN; n])
    } else {
        let reps = sim::ensemble(&s, &modes);
        let m = sim::measure(&s, &modes, &reps)?;
        (m.rate, m.rate_err, m.s, m.s_err)
    };
    let mut report = String::new();
    if s.deterministic {
        let worst = rate
            .iter()
            .zip(&th)
            .map(|(a, b)| ((a - b) / b).abs())
            .fold(0.0, f64::max);
        let _ = writeln!(
            report,
            "deterministic: largest relative difference of measured and eq. 24 rates {worst:.2e}"
        );
        sec.attrs.push(("rate_max_rel_diff".into(), worst));
        let short = lags.iter().filter(|&&k| k < s.steps).count();
        if short > 0 {
            let _ = writeln!(
                report,
                "deterministic: {short} of {} modes measured over fewer than run.steps = {} steps (down to {}; /modes/lag): their amplitude would have left {}, where floating point keeps full precision",
                modes.len(),
                s.steps,
                lags.iter().min().copied().unwrap_or(0),
                sim::RANGE
            );
        }
    } else {
        let zr: Vec<f64> = (0..modes.len())
            .map(|j| (rate[j] - th[j]) / rate_err[j])
            .collect();
        let zs: Vec<f64> = (0..modes.len())
            .map(|j| (sp[j] - sth[j]) / sp_err[j])
            .collect();
        let chi = |z: &[f64]| z.iter().map(|x| x * x).sum::<f64>();
        let _ = writeln!(
            report,
            "spectrum chi^2 = {:.1} for {} modes; rate chi^2 = {:.1} for {} modes",
            chi(&zs),
            zs.len(),
            chi(&zr),
            zr.len()
        );
        sec.attrs.push(("S_chi2".into(), chi(&zs)));
        sec.attrs.push(("rate_chi2".into(), chi(&zr)));
        sec.z.push(("S".into(), zs));
        sec.z.push(("rate".into(), zr));
    }
    if let Some(w) = &unstable {
        let _ = writeln!(report, "--allow-unstable: {w}");
        let _ = writeln!(
            report,
            "deterministic linear growth over t = {:e}; growth rates (measured vs eq. 24):",
            s.steps as f64 * s.dt
        );
        for (j, m) in modes.iter().enumerate() {
            if th[j] < 0.0 {
                let _ = writeln!(
                    report,
                    "  (n, m) = ({}, {}) q = {:.4e}: measured {:.6e}, theory {:.6e}",
                    m.n, m.m, m.q, -rate[j], -th[j]
                );
            }
        }
    }
    report += &table_i(&s, Some((&modes, &rate, &rate_err)));
    sec.datasets.push(("rate".into(), Data::F64(rate)));
    sec.datasets.push(("rate_err".into(), Data::F64(rate_err)));
    sec.datasets.push(("S".into(), Data::F64(sp)));
    sec.datasets.push(("S_err".into(), Data::F64(sp_err)));
    sec.datasets.push(("lag".into(), Data::U64(lags)));
    sec.report = report.clone();
    let mut m = meta(&s);
    m.numbers
        .push(("wall_seconds".into(), start.elapsed().as_secs_f64()));
    h5::write(&out, &m, &[sec], force)?;
    if quiet {
        println!("{}", out.display());
    } else {
        println!(
            "{}{report}results written to {}",
            describe(&s, &modes),
            out.display()
        );
    }
    Ok(())
}
