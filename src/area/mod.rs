//! The nearly planar Helfrich sheet with a global area constraint (Foltin section III,
//! seed 001, PHYSICS.md §9, docs/area-constraint.md): `flicker run | check | theory`
//! for scenes with `membrane.area_constraint` (true, or false for the fixed-tension
//! comparison). Deterministic runs relax a Gaussian bump and track L(t); stochastic
//! runs sample the fixed-area (or fixed-tension) ensemble's spectrum.
//!
//! A compact path of its own, like the cylinder's: the tension is a function of the
//! whole state, chosen anew every step, which the planar engine's precomputed
//! per-interval maps, jumps between observations and checkpoints cannot express.

pub mod bump;
pub mod ensemble;
pub mod step;
pub mod theory;

use crate::error::{Error, Result};
use crate::grid::{Binning, ModeSet};
use crate::io::h5::{self, Meta};
use crate::kinetics::Kinetics;
use crate::observe::{Data, Section};
use crate::scene::area::{AreaScene, Start, load_area};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use step::{Sheet, apply, excess_area, sigma_moments, solve_sigma};

pub fn sheet(s: &AreaScene) -> (ModeSet, Sheet) {
    let ms = ModeSet::new(s.n, s.length);
    let sh = Sheet::new(&ms, &s.kinetics, s.kappa, s.kt);
    (ms, sh)
}

/// Step lengths of a deterministic run: dt_k = max(dt, dt_relative t_k).
pub fn schedule(s: &AreaScene) -> Vec<f64> {
    let mut t = 0.0;
    (0..s.steps)
        .map(|_| {
            let d = s.dt.max(s.dt_relative.unwrap_or(0.0) * t);
            t += d;
            d
        })
        .collect()
}

/// Observation times of a deterministic run.
fn observation_times(s: &AreaScene) -> Vec<f64> {
    let mut t = 0.0;
    let mut out = vec![];
    for (k, d) in schedule(s).iter().enumerate() {
        t += d;
        if (k as u64 + 1).is_multiple_of(s.bump_every) {
            out.push(t);
        }
    }
    out
}

fn rouse_mobility(k: &Kinetics) -> Option<f64> {
    match *k {
        Kinetics::Rouse { friction } => Some(1.0 / friction),
        _ => None,
    }
}

/// Theory of the bump on the run's observation times: continuum L(t) and its
/// exponent; Foltin's asymptotic law where it applies (Rouse, constraint or sigma = 0).
fn bump_theory(s: &AreaScene, sec: &mut Section, times: &[f64]) {
    let Start::Bump { width, .. } = s.start else {
        return;
    };
    let c = bump::Continuum::new(&s.kinetics, s.kappa, width);
    let lt = c.lengths(times, (!s.constraint).then_some(s.tension));
    let et = bump::exponent(times, &lt);
    if let Some(lam) = rouse_mobility(&s.kinetics)
        && (s.constraint || s.tension == 0.0)
    {
        let (la, ea, t0) =
            bump::asymptotic(times, lam * s.kappa, s.constraint, *lt.last().unwrap());
        sec.datasets.push(("L_asymptotic".into(), Data::F64(la)));
        sec.datasets
            .push(("exponent_asymptotic".into(), Data::F64(ea)));
        sec.attrs.push(("t0".into(), t0));
        let inv_b: Vec<f64> = times
            .iter()
            .zip(&lt)
            .map(|(t, l)| lam * s.kappa * t / l.powi(4))
            .collect();
        sec.datasets.push(("inv_B_theory".into(), Data::F64(inv_b)));
    }
    sec.datasets.push(("L_theory".into(), Data::F64(lt)));
    sec.datasets.push(("exponent_theory".into(), Data::F64(et)));
}

/// Deterministic relaxation of the bump: the "bump" section.
pub fn run_bump(s: &AreaScene) -> Section {
    let Start::Bump { width, height } = s.start else {
        unreachable!("a deterministic area scene starts from a bump");
    };
    let ms = ModeSet::new(s.n, s.length);
    let sh = Sheet::radial(&ms, &s.kinetics, s.kappa, s.kt);
    let q: Vec<f64> = sh.q2.iter().map(|x| x.sqrt()).collect();
    let mut h = bump::initial(&q, width, height);
    let alpha0 = excess_area(&sh, &h);
    let l0 = bump::length(&sh, &h);
    let mut sigma = if s.constraint {
        sigma_moments(&sh, &h)
    } else {
        s.tension
    };
    let (mut t, mut dev, mut evals) = (0.0, 0.0f64, 0u64);
    // First recorded time at which M1 or M2 fell below the smallest normal float.
    let mut underflow: Option<f64> = None;
    let mut rec: [Vec<f64>; 5] = Default::default();
    for (k, &dt) in schedule(s).iter().enumerate() {
        if s.constraint {
            let (sg, ev) = solve_sigma(&sh, &h, &[], alpha0, sigma, dt, &[]);
            sigma = sg;
            evals += ev as u64;
        }
        apply(&sh, &mut h, &[], sigma, dt, &[]);
        t += dt;
        let a = excess_area(&sh, &h);
        dev = dev.max((a / alpha0 - 1.0).abs());
        if (k as u64 + 1).is_multiple_of(s.bump_every) {
            rec[0].push(t);
            let least = bump::moment(&sh, &h, 1).min(bump::moment(&sh, &h, 2));
            if underflow.is_none() && least < f64::MIN_POSITIVE {
                underflow = Some(t);
            }
            rec[1].push(bump::length(&sh, &h));
            rec[2].push(sigma);
            rec[3].push(sigma_moments(&sh, &h));
            rec[4].push(a);
        }
    }
    let [times, l, sig, sig0, area] = rec;
    let mut sec = Section::new("bump");
    let e = bump::exponent(&times, &l);
    bump_theory(s, &mut sec, &times);
    let lt = sec.f64("L_theory").unwrap().to_vec();
    let worst_l = l
        .iter()
        .zip(&lt)
        .map(|(a, b)| (a / b - 1.0).abs())
        .fold(0.0, f64::max);
    let mut rep = String::new();
    let _ = writeln!(
        rep,
        "Gaussian bump (width {width:e}, height {height:e}), {}: excess area {alpha0:.6e} at t = 0, L(0) = {l0:.6e}",
        if s.constraint {
            "area constrained (sigma(t) per step by Newton on the exact-step area)"
        } else {
            "fixed tension"
        }
    );
    let _ = writeln!(
        rep,
        "  largest relative change of the excess area over the run: {dev:.3e}{}",
        if s.constraint {
            format!(" ({evals} area evaluations in {} steps)", s.steps)
        } else {
            String::new()
        }
    );
    let _ = writeln!(
        rep,
        "  L(t) vs the continuum solution: largest relative difference {worst_l:.3e}"
    );
    let _ = writeln!(
        rep,
        "           t            L     exponent  exponent_th{}",
        if sec.f64("exponent_asymptotic").is_some() {
            "  exponent_asym"
        } else {
            ""
        }
    );
    let et = sec.f64("exponent_theory").unwrap().to_vec();
    let ea = sec.f64("exponent_asymptotic").map(|x| x.to_vec());
    let nshow = 12usize;
    let nt = times.len();
    for k in 0..nshow.min(nt) {
        let i = if nt <= nshow {
            k
        } else {
            // Log-spaced rows.
            ((nt as f64 - 1.0) * (k as f64 / (nshow as f64 - 1.0))) as usize
        };
        let _ = write!(
            rep,
            "  {:>10.4e}  {:>11.5e}  {:>11.6}  {:>11.6}",
            times[i], l[i], e[i], et[i]
        );
        if let Some(ea) = &ea {
            let _ = write!(rep, "  {:>11.6}", ea[i]);
        }
        rep.push('\n');
    }
    if let Some(t0) = sec.attrs.iter().find(|a| a.0 == "t0").map(|a| a.1)
        && t0.is_finite()
    {
        let _ = writeln!(
            rep,
            "  asymptotic law L = (2 Lambda kappa t / ln(t/t0))^(1/4) with t0 = {t0:.4e} (matched to the continuum solution at the last time)"
        );
    }
    sec.datasets.push(("t".into(), Data::F64(times)));
    sec.datasets.push(("L".into(), Data::F64(l)));
    sec.datasets.push(("exponent".into(), Data::F64(e)));
    sec.datasets.push(("sigma".into(), Data::F64(sig)));
    sec.datasets.push(("sigma_moments".into(), Data::F64(sig0)));
    sec.datasets.push(("area".into(), Data::F64(area)));
    sec.attrs.push(("area0".into(), alpha0));
    sec.attrs.push(("area_max_rel_dev".into(), dev));
    sec.attrs.push(("L0".into(), l0));
    sec.attrs.push(("L_max_rel_diff".into(), worst_l));
    if let Some(t) = underflow {
        // Read by `run`, which then writes no result.
        sec.attrs.push(("underflow_t".into(), t));
    }
    sec.report = rep;
    sec
}

/// Target excess area alpha_0 = fraction x A, and the saddle tension.
fn target(s: &AreaScene, sh: &Sheet) -> Option<(f64, f64)> {
    s.excess_area.map(|f| {
        let a0 = f * s.area();
        (a0, theory::saddle_tension(sh, a0))
    })
}

/// Theory of the spectrum per bin: (binning, own theory, fixed-tension theory at
/// the saddle tension, first-order fixed-area theory).
fn spectrum_theory(
    s: &AreaScene,
    ms: &ModeSet,
    sh: &Sheet,
) -> (Binning, Vec<f64>, Vec<f64>, Vec<f64>) {
    let b = Binning::new(ms, s.bins);
    match target(s, sh) {
        Some((a0, sig)) => {
            let fa = theory::fixed_area_spectrum(sh, a0);
            let ft = theory::fixed_tension_spectrum(sh, sig);
            let fo = theory::fixed_area_first_order(sh, a0);
            (
                b.clone(),
                b.average(|m| fa[m]),
                b.average(|m| ft[m]),
                b.average(|m| fo[m]),
            )
        }
        None => {
            let ft = theory::fixed_tension_spectrum(sh, s.tension);
            let t = b.average(|m| ft[m]);
            (b, t.clone(), t, vec![f64::NAN; 0])
        }
    }
}

/// Stochastic run: the "spectrum" and "area" sections.
pub fn run_stochastic(s: &AreaScene) -> Vec<Section> {
    run_stochastic_with(s, true)
}

/// [`run_stochastic`], optionally without the Fixman term (to show what it corrects).
pub fn run_stochastic_with(s: &AreaScene, fixman: bool) -> Vec<Section> {
    let (ms, sh) = sheet(s);
    let tg = target(s, &sh);
    let setup = ensemble::Setup {
        sheet: &sh,
        alpha0: tg.map(|t| t.0),
        sigma: tg.map(|t| t.1).unwrap_or(s.tension),
        dt: s.dt,
        steps: s.steps,
        equilibration: s.equilibration,
        every: s.spectrum_every,
        seed: s.seed,
        fixman,
    };
    let reps = ensemble::run(&setup, s.replicas);
    let (b, th, ft, fo) = spectrum_theory(s, &ms, &sh);
    let nr = reps.len() as f64;
    let per: Vec<Vec<f64>> = reps.iter().map(|r| b.average(|m| r.s[m])).collect();
    let nb = b.len();
    let mut mean = vec![0.0; nb];
    let mut err = vec![0.0; nb];
    for i in 0..nb {
        let m = per.iter().map(|p| p[i]).sum::<f64>() / nr;
        let v = per.iter().map(|p| (p[i] - m).powi(2)).sum::<f64>() / (nr - 1.0);
        mean[i] = m;
        err[i] = (v / nr).sqrt();
    }
    let z: Vec<f64> = (0..nb).map(|i| (mean[i] - th[i]) / err[i]).collect();
    let zft: Vec<f64> = (0..nb).map(|i| (mean[i] - ft[i]) / err[i]).collect();
    let chi = |z: &[f64]| z.iter().map(|x| x * x).sum::<f64>();
    let mut sec = Section::new("spectrum");
    let mut rep = String::new();
    let fixed_area = tg.is_some();
    let _ = writeln!(
        rep,
        "Spectrum S(q) = <|h_q|^2>/A, {} ({} replicas x {} steps, every {}; errors from the spread over replicas)",
        if fixed_area {
            "fixed-area ensemble (tension = multiplier)"
        } else {
            "fixed tension"
        },
        s.replicas,
        s.steps,
        s.spectrum_every
    );
    let _ = writeln!(
        rep,
        "           q  modes            S       S_err     S_theory       z{}",
        if fixed_area {
            "  S_fixed_tension    z_ft"
        } else {
            ""
        }
    );
    for i in 0..nb {
        let _ = write!(
            rep,
            "  {:>10.5e} {:>6} {:>12.5e} {:>11.3e} {:>12.5e} {:>7.2}",
            b.q[i], b.modes[i], mean[i], err[i], th[i], z[i]
        );
        if fixed_area {
            let _ = write!(rep, "  {:>15.5e} {:>7.2}", ft[i], zft[i]);
        }
        rep.push('\n');
    }
    let _ = writeln!(
        rep,
        "  chi^2 = {:.1} for {nb} bins against {}{}",
        chi(&z),
        if fixed_area {
            "the fixed-area theory"
        } else {
            "kT/(kappa q^4 + sigma q^2)"
        },
        if fixed_area {
            format!(
                "; {:.1} against the fixed-tension spectrum at the saddle tension",
                chi(&zft)
            )
        } else {
            String::new()
        }
    );
    sec.datasets.push(("q".into(), Data::F64(b.q.clone())));
    sec.datasets
        .push(("modes".into(), Data::U64(b.modes.clone())));
    sec.datasets.push(("S".into(), Data::F64(mean)));
    sec.datasets.push(("S_err".into(), Data::F64(err)));
    sec.datasets.push(("S_theory".into(), Data::F64(th)));
    sec.attrs.push(("chi2".into(), chi(&z)));
    sec.z.push(("S".into(), z));
    if fixed_area {
        sec.datasets.push(("S_fixed_tension".into(), Data::F64(ft)));
        sec.datasets.push(("S_first_order".into(), Data::F64(fo)));
        sec.attrs.push(("chi2_fixed_tension".into(), chi(&zft)));
        sec.z.push(("S_fixed_tension".into(), zft));
    }
    sec.report = rep;
    let mut area = Section::new("area");
    let sm: Vec<f64> = reps.iter().map(|r| r.sigma_mean).collect();
    let smean = sm.iter().sum::<f64>() / nr;
    let serr = (sm.iter().map(|x| (x - smean).powi(2)).sum::<f64>() / (nr - 1.0) / nr).sqrt();
    let sstd = (reps.iter().map(|r| r.sigma_sq).sum::<f64>() / nr - smean * smean)
        .max(0.0)
        .sqrt();
    let dev = reps.iter().map(|r| r.area_dev).fold(0.0, f64::max);
    let mut ar = String::new();
    if let Some((a0, sig)) = tg {
        let _ = writeln!(
            ar,
            "Fixed area: excess area alpha_0 = {a0:.6e} ((Delta A)/A = {:e}); largest relative deviation after a step {dev:.2e}\n  saddle tension sigma* = {sig:.6e} (mean area at fixed tension = alpha_0); multiplier per step: mean {smean:.6e} +- {serr:.2e}, standard deviation {sstd:.4e}",
            s.excess_area.unwrap()
        );
        area.attrs.push(("alpha0".into(), a0));
        area.attrs.push(("sigma_saddle".into(), sig));
        area.attrs.push(("area_max_rel_dev".into(), dev));
        area.attrs.push(("sigma_mean".into(), smean));
        area.attrs.push(("sigma_err".into(), serr));
        area.attrs.push(("sigma_std".into(), sstd));
        area.datasets
            .push(("sigma_per_replica".into(), Data::F64(sm)));
    } else {
        let _ = writeln!(
            ar,
            "Fixed tension sigma = {:e}: mean excess area in theory {:.6e}",
            s.tension,
            theory::mean_area(&sh, s.tension)
        );
        area.attrs
            .push(("alpha_theory".into(), theory::mean_area(&sh, s.tension)));
    }
    area.report = ar;
    vec![sec, area]
}

/// Run the scene: its sections.
pub fn run_scene(s: &AreaScene) -> Vec<Section> {
    if s.noise {
        run_stochastic(s)
    } else {
        vec![run_bump(s)]
    }
}

fn describe(s: &AreaScene) -> String {
    let modes = ModeSet::new(s.n, s.length).len();
    format!(
        "scene {} ({}): nearly planar Helfrich sheet, {}; kinetics {}\n  box n = {} (L = {:e}, {} packed modes), exact step per mode{}\n  {}\n  {} replicas x {} steps of dt = {:e}{}\n",
        s.name,
        s.file,
        if s.constraint {
            "area constraint: sigma(t) chosen every step so that the excess area after the exact step equals its target (Newton)"
        } else {
            "fixed tension"
        },
        s.kinetics.describe(),
        s.n,
        s.length,
        modes,
        if s.constraint {
            " at the step's multiplier"
        } else {
            ""
        },
        match s.start {
            Start::Bump { width, height } => format!(
                "deterministic (noise off): Gaussian bump width {width:e}, height {height:e}; L(t) from Q1 = M2/M1 every {} steps",
                s.bump_every
            ),
            Start::Equilibrium => format!(
                "stochastic: exact equilibrium start{}, {} equilibration steps, spectrum every {} steps",
                if s.constraint {
                    " at the saddle tension, rescaled to the target area"
                } else {
                    ""
                },
                s.equilibration,
                s.spectrum_every
            ),
        },
        s.replicas,
        s.steps,
        s.dt,
        match s.dt_relative {
            Some(r) => format!(", growing as dt_k = max(dt, {r} t_k)"),
            None => String::new(),
        }
    )
}

fn meta(s: &AreaScene) -> Meta {
    Meta {
        strings: vec![
            ("flicker_version".into(), crate::VERSION.into()),
            ("scene".into(), s.resolved.clone()),
            ("scene_name".into(), s.name.clone()),
            ("created".into(), crate::io::now_iso8601()),
            ("model".into(), "elastic-surface".into()),
            ("kinetics".into(), s.kinetics_name.into()),
            ("integrator".into(), "exact".into()),
            ("overrides".into(), s.overrides.join("\n")),
        ],
        numbers: vec![
            ("dt".into(), s.dt),
            ("kT".into(), s.kt),
            ("kappa".into(), s.kappa),
            ("length".into(), s.length),
        ],
        integers: vec![
            ("seed".into(), s.seed),
            ("replicas".into(), s.replicas),
            ("area_constraint".into(), s.constraint as u64),
            ("noise".into(), s.noise as u64),
        ],
    }
}

/// `flicker check` for an area-constraint scene.
pub fn check(path: &Path, set: &[String]) -> Result<()> {
    let s = load_area(path, set)?;
    print!("{}", describe(&s));
    Ok(())
}

/// `flicker theory` for an area-constraint scene.
pub fn theory_command(
    path: &Path,
    set: &[String],
    out: Option<PathBuf>,
    force: bool,
) -> Result<()> {
    let s = load_area(path, set)?;
    let out = out.unwrap_or_else(|| Path::new("results").join(format!("{}-theory.h5", s.name)));
    crate::io::prepare_output(&out, force)?;
    let sec = if s.noise {
        let (ms, sh) = sheet(&s);
        let (b, th, ft, _) = spectrum_theory(&s, &ms, &sh);
        let mut sec = Section::new("spectrum");
        sec.datasets.push(("q".into(), Data::F64(b.q.clone())));
        sec.datasets.push(("S_theory".into(), Data::F64(th)));
        if s.constraint {
            sec.datasets.push(("S_fixed_tension".into(), Data::F64(ft)));
        }
        sec
    } else {
        let mut sec = Section::new("bump");
        let times = observation_times(&s);
        bump_theory(&s, &mut sec, &times);
        sec.datasets.push(("t".into(), Data::F64(times)));
        sec
    };
    h5::write(&out, &meta(&s), &[sec], force)?;
    println!("theory written to {}", out.display());
    Ok(())
}

/// `flicker run` for an area-constraint scene.
pub fn run(
    path: &Path,
    set: &[String],
    out: Option<PathBuf>,
    force: bool,
    quiet: bool,
) -> Result<()> {
    let s = load_area(path, set)?;
    let out = out.unwrap_or_else(|| Path::new("results").join(format!("{}.h5", s.name)));
    crate::io::prepare_output(&out, force)?;
    let start = std::time::Instant::now();
    let secs = run_scene(&s);
    if let Some(b) = secs.iter().find(|x| x.group == "bump")
        && let Some(&(_, t)) = b.attrs.iter().find(|a| a.0 == "underflow_t")
    {
        return Err(Error::runtime(format!(
            "{}: the bump's moments of |h_q|^2 underflowed (below the smallest normal float 2.2e-308) by t = {t:.4e}: its modes decayed out of the floating-point range (once L(t) nears box.length every mode decays exponentially), so L(t) is lost; no result written (take fewer run.steps or a larger box.length)",
            s.file
        )));
    }
    if let Some(b) = secs.iter().find(|x| x.group == "bump")
        && let Some(l) = b.f64("L")
        && l.iter().any(|x| !x.is_finite())
    {
        return Err(Error::runtime(format!(
            "{}: the bump's L(t) is not finite (the run left the linear regime); no result written",
            s.file
        )));
    }
    let mut m = meta(&s);
    m.numbers
        .push(("wall_seconds".into(), start.elapsed().as_secs_f64()));
    h5::write(&out, &m, &secs, force)?;
    if quiet {
        println!("{}", out.display());
    } else {
        let mut text = describe(&s);
        for x in &secs {
            text += &x.report;
        }
        println!("{text}results written to {}", out.display());
    }
    Ok(())
}
