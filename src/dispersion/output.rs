//! `flicker dispersion`: the command, its HDF5 sections, printed table and figure.

// The doc comments on the clap structs here are the `--help` text, written for
// the terminal: brackets and angle brackets in them are literal, not rustdoc.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

use super::{Dispersion, Model, Params, compute, critical_mu, critical_y};
use crate::error::Result;
use crate::io::h5::{self, Meta};
use crate::observe::{Data, Section};
use crate::plot::{LinePanel, PALETTE, Series};
use crate::scene::{self, DispersionScene};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug, Clone)]
pub struct DispersionArgs {
    /// Scene file (TOML): [membrane], [fluid], [dispersion] and dynamics.viscosity
    /// (director keys for the director models); no [box], [run] or kinetics.
    pub scene: PathBuf,
    /// Output file (default results/<scene name>-dispersion.h5); the figure goes beside it as .svg.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Overwrite an existing output file.
    #[arg(long)]
    pub force: bool,
    /// Override a scene key before validation (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// Models agree within this relative difference ...
pub const AGREE: f64 = 0.01;
/// ... and their damping "differs" beyond this one.
pub const DIFFER: f64 = 0.10;

pub fn command(a: &DispersionArgs) -> Result<()> {
    let s = scene::load_dispersion(&a.scene, &a.set)?;
    let path = a
        .out
        .clone()
        .unwrap_or_else(|| Path::new("results").join(format!("{}-dispersion.h5", s.name)));
    crate::io::prepare_output(&path, a.force)?;
    let p = Params::from_scene(&s);
    let d = compute(&p, s.q_min, s.q_max, s.points);
    h5::write(&path, &meta(&s), &sections(&d), a.force)?;
    crate::io::write_text(&path.with_extension("svg"), &figure(&d, &s.name))?;
    print!("{}", table(&d, &path.display().to_string()));
    Ok(())
}

fn meta(s: &DispersionScene) -> Meta {
    let p = Params::from_scene(s);
    let mut numbers = vec![
        ("kT".to_string(), s.membrane.kt),
        ("kappa".into(), p.kappa),
        ("tension".into(), p.tension),
        ("density".into(), p.density),
        ("viscosity".into(), p.viscosity),
        ("q_min".into(), s.q_min),
        ("q_max".into(), s.q_max),
    ];
    for (k, v) in [
        ("tilt_modulus", p.k2),
        ("director_friction", p.eta1),
        ("director_inertia", p.eta0),
    ] {
        if let Some(v) = v {
            numbers.push((k.into(), v));
        }
    }
    Meta {
        strings: [
            Meta::identity(&s.resolved, &s.name, s.membrane.model.name()),
            vec![("overrides".into(), s.overrides.join("\n"))],
        ]
        .concat(),
        numbers,
        integers: vec![("points".into(), s.points as u64)],
    }
}

/// Where a model agrees with the elastic surface and where its damping differs,
/// from the q grid: (largest q up to which it is within AGREE of the elastic
/// surface in both f0 and Gamma, relative to |omega|; smallest q where its damping
/// differs by more than DIFFER). None for the elastic surface itself.
pub fn agreement(d: &Dispersion, model: usize) -> (Option<f64>, Option<f64>) {
    if model == 0 || model >= d.curves.len() {
        return (None, None);
    }
    let (e, c) = (&d.curves[0], &d.curves[model]);
    let dg = |i: usize| (c.damping[i] - e.damping[i]).abs() / e.damping[i];
    let df =
        |i: usize| (c.frequency[i] - e.frequency[i]).abs() / e.frequency[i].hypot(e.damping[i]);
    let agree = (0..d.q.len())
        .take_while(|&i| dg(i).max(df(i)) <= AGREE)
        .last()
        .map(|i| d.q[i]);
    let differ = (0..d.q.len()).find(|&i| dg(i) > DIFFER).map(|i| d.q[i]);
    (agree, differ)
}

fn nan_or(x: Option<f64>) -> f64 {
    x.unwrap_or(f64::NAN)
}

pub fn sections(d: &Dispersion) -> Vec<Section> {
    let (nm, nq) = (d.curves.len(), d.q.len());
    let p = &d.params;
    let mut main = Section::new("dispersion");
    let grid = |f: &dyn Fn(&super::Curve, usize) -> f64| -> Data {
        let v = d
            .curves
            .iter()
            .flat_map(|c| (0..nq).map(move |i| f(c, i)))
            .collect();
        Data::F64x2(v, nm, nq)
    };
    main.datasets.push(("q".into(), Data::F64(d.q.clone())));
    main.datasets.push((
        "models".into(),
        Data::Strings(d.curves.iter().map(|c| c.model.name().into()).collect()),
    ));
    main.datasets
        .push(("frequency".into(), grid(&|c, i| c.frequency[i])));
    main.datasets
        .push(("damping".into(), grid(&|c, i| c.damping[i])));
    main.datasets.push(("y".into(), grid(&|c, i| c.y[i])));
    main.datasets
        .push(("effective_tension".into(), grid(&|c, i| c.tension[i].re)));
    main.datasets.push((
        "effective_tension_imag".into(),
        grid(&|c, i| c.tension[i].im),
    ));
    main.datasets.push((
        "viscous_rate".into(),
        Data::F64(d.q.iter().map(|&q| p.viscous_rate(q)).collect()),
    ));
    let tq: Vec<f64> = d
        .curves
        .iter()
        .map(|c| c.transitions.first().copied().unwrap_or(f64::NAN))
        .collect();
    main.datasets
        .push(("transition_q".into(), Data::F64(tq.clone())));
    let at_transition = |f: &dyn Fn(Model, f64, num_complex::Complex64) -> f64| -> Vec<f64> {
        d.curves
            .iter()
            .zip(&tq)
            .map(|(c, &q)| {
                if q.is_finite() {
                    p.membrane_root(c.model, q)
                        .map_or(f64::NAN, |r| f(c.model, q, r.omega))
                } else {
                    f64::NAN
                }
            })
            .collect()
    };
    main.datasets.push((
        "transition_y".into(),
        Data::F64(at_transition(&|m, q, w| p.y(m, q, w))),
    ));
    main.datasets.push((
        "transition_damping".into(),
        Data::F64(at_transition(&|_, _, w| -w.im)),
    ));
    let kmax = d
        .curves
        .iter()
        .map(|c| c.transitions.len())
        .max()
        .unwrap_or(0)
        .max(1);
    main.datasets.push((
        "transitions".into(),
        Data::F64x2(
            d.curves
                .iter()
                .flat_map(|c| {
                    (0..kmax).map(move |k| c.transitions.get(k).copied().unwrap_or(f64::NAN))
                })
                .collect(),
            nm,
            kmax,
        ),
    ));
    if d.curves.iter().any(|c| c.model.is_dynamic()) {
        main.datasets.push((
            "transverse_viscosity".into(),
            grid(&|c, i| c.transverse[i].map_or(f64::NAN, |g| g.re)),
        ));
        main.datasets.push((
            "transverse_viscosity_imag".into(),
            grid(&|c, i| c.transverse[i].map_or(f64::NAN, |g| g.im)),
        ));
        main.datasets.push((
            "transverse_viscosity_static".into(),
            Data::F64(
                d.q.iter()
                    .map(|&q| nan_or(p.transverse_viscosity_static(q)))
                    .collect(),
            ),
        ));
    }
    main.attrs.push(("y_critical".into(), critical_y()));
    main.attrs.push(("mu_critical".into(), critical_mu()));
    if let Some(q0) = p.q0() {
        main.attrs.push(("q0".into(), q0));
    }
    let agreement: Vec<_> = (0..nm).map(|m| agreement(d, m)).collect();
    main.datasets.push((
        "q_agree".into(),
        Data::F64(agreement.iter().map(|a| nan_or(a.0)).collect()),
    ));
    main.datasets.push((
        "q_damping_differs".into(),
        Data::F64(agreement.iter().map(|a| nan_or(a.1)).collect()),
    ));
    main.attrs.push(("agree_tolerance".into(), AGREE));
    main.attrs.push(("differ_tolerance".into(), DIFFER));
    main.string_attrs.push((
        "convention".into(),
        "fields ~ exp(i q x - i omega t), omega = frequency - i damping; frequency >= 0 is the angular frequency, damping > 0 the decay rate; m = sqrt(q^2 - i omega rho/eta), Re m > 0".into(),
    ));
    main.string_attrs.push((
        "relation".into(),
        "2 rho m omega^2 = gamma*(q, omega) q^3 (m - q); membrane mode = least-damped physical root; y = rho Re(gamma*)/(4 eta^2 q), eta each side".into(),
    ));
    main.string_attrs.push((
        "transition".into(),
        "transition_q: lowest overdamped-oscillatory change of the membrane mode in the q range (NaN if none), refined by bisection on the root finder; transitions: all of them".into(),
    ));

    let kr = d
        .curves
        .iter()
        .flat_map(|c| c.roots.iter().map(|r| r.len()))
        .max()
        .unwrap_or(0)
        .max(1);
    let mut roots = Section::new("dispersion/roots");
    let cube = |f: &dyn Fn(&super::Root) -> f64| -> Data {
        let mut v = Vec::with_capacity(nm * nq * kr);
        for c in &d.curves {
            for r in &c.roots {
                for k in 0..kr {
                    v.push(r.get(k).map_or(f64::NAN, f));
                }
            }
        }
        Data::F64xN(v, vec![nm, nq, kr])
    };
    roots
        .datasets
        .push(("frequency".into(), cube(&|r| r.frequency())));
    roots
        .datasets
        .push(("damping".into(), cube(&|r| r.damping())));
    roots
        .datasets
        .push(("count".into(), grid(&|c, i| c.roots[i].len() as f64)));
    roots.string_attrs.push((
        "doc".into(),
        "every physical root (Re m > 0) per [model, q, k], least damped first, NaN-padded; a complex pair (omega, -conj omega) is listed once with frequency > 0".into(),
    ));

    let mut nd = Section::new("dispersion/nondimensional");
    nd.datasets.push(("y".into(), Data::F64(d.y_nd.clone())));
    nd.datasets.push((
        "mu_c".into(),
        Data::F64(d.y_nd.iter().map(|y| 4.0 * y).collect()),
    ));
    let two = |a: &[Vec<f64>; 2]| Data::F64x2(a.concat(), 2, d.y_nd.len());
    nd.datasets.push(("frequency".into(), two(&d.f1)));
    nd.datasets.push(("damping".into(), two(&d.g1)));
    nd.attrs.push(("y_critical".into(), critical_y()));
    nd.attrs.push(("mu_critical".into(), critical_mu()));
    nd.string_attrs.push((
        "doc".into(),
        "seed 000's figure: omega/(eta q^2/rho) = frequency - i damping of the two least-damped roots [branch, y] (branch 1 exists only while overdamped) against y = rho gamma*/(4 eta^2 q) = mu_c/4, for a frequency-independent gamma*".into(),
    ));
    vec![main, roots, nd]
}

fn sci(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.4e}")
    } else {
        "-".into()
    }
}

/// The printed summary: the table of f0 and Gamma, the transitions, where the
/// models agree, and the frictional director's transverse viscosity.
pub fn table(d: &Dispersion, path: &str) -> String {
    let p = &d.params;
    let mut s = format!(
        "Dispersion of a planar membrane between two fluids (rho = {}, eta = {} on each side); fields ~ exp(i q x - i omega t), omega = f0 - i Gamma\n",
        sci(p.density),
        sci(p.viscosity)
    );
    let n = d.q.len();
    let every = n.div_ceil(24).max(1);
    s += &format!(
        "f0 (angular frequency) and Gamma (decay rate) of the membrane mode (least-damped root){}\n",
        if every > 1 {
            format!("; every {every}th of {n} points, all in the file")
        } else {
            String::new()
        }
    );
    s += &format!("{:>12}", "q");
    for c in &d.curves {
        let short = match c.model {
            Model::ElasticSurface => "elastic",
            Model::Director => "director",
            Model::FrictionalDirector => "frictional",
            Model::InertialDirector => "inertial",
        };
        s += &format!(
            "{:>15}{:>15}",
            format!("f0[{short}]"),
            format!("G[{short}]")
        );
    }
    s += "\n";
    for i in (0..n).filter(|i| i % every == 0 || *i == n - 1) {
        s += &format!("{:>12}", sci(d.q[i]));
        for c in &d.curves {
            s += &format!("{:>15}{:>15}", sci(c.frequency[i]), sci(c.damping[i]));
        }
        s += "\n";
    }
    s += &format!(
        "\nOverdamped-oscillatory transition of the membrane mode (refined by bisection on the root finder's verdict; closed form for a frequency-independent gamma*: y_c = {:.5}, i.e. mu_c = rho gamma*/(eta^2 q) = 4 y_c = {:.5})\n",
        critical_y(),
        critical_mu()
    );
    for c in &d.curves {
        if c.transitions.is_empty() {
            let lo = p.oscillatory(c.model, d.q[0]);
            s += &format!(
                "  {:<20} none in range ({} throughout)\n",
                c.model.name(),
                match lo {
                    Some(true) => "oscillatory",
                    Some(false) => "overdamped",
                    None => "no physical root",
                }
            );
            continue;
        }
        for &q in &c.transitions {
            let below = p.oscillatory(c.model, q * (1.0 - 1e-6));
            let r = p.membrane_root(c.model, q);
            let (y, g) = r.map_or((f64::NAN, f64::NAN), |r| {
                (p.y(c.model, q, r.omega), r.damping())
            });
            s += &format!(
                "  {:<20} q_c = {}  ({} below, {} above)  y = rho gamma*/(4 eta^2 q_c) = {:.5}  Gamma_c = {}\n",
                c.model.name(),
                sci(q),
                if below == Some(true) {
                    "oscillatory"
                } else {
                    "overdamped"
                },
                if below == Some(true) {
                    "overdamped"
                } else {
                    "oscillatory"
                },
                y,
                sci(g)
            );
        }
    }
    if d.curves.len() > 1 {
        let rel = |q: Option<f64>| match (q, p.q0()) {
            (Some(q), Some(q0)) => format!("{} = {:.3} q0", sci(q), q / q0),
            (Some(q), None) => sci(q),
            (None, _) => "-".into(),
        };
        s += &format!(
            "\nAgainst the elastic surface (q0 = sqrt(k2/kappa) = {}): within {:.0} % in f0 and Gamma up to q_agree; damping off by more than {:.0} % from q_differ\n",
            sci(nan_or(p.q0())),
            AGREE * 100.0,
            DIFFER * 100.0
        );
        for (m, c) in d.curves.iter().enumerate().skip(1) {
            let (agree, differ) = agreement(d, m);
            s += &format!(
                "  {:<20} q_agree = {:<24} q_differ = {}\n",
                c.model.name(),
                rel(agree),
                rel(differ)
            );
        }
    }
    for c in d.curves.iter().filter(|c| c.model.is_dynamic()) {
        s += &format!(
            "\n{}: gamma* = gamma*_slaved - i omega gamma', transverse viscosity gamma' = (eta1 - i omega eta0) k2^2/((k2 + kappa q^2)(k2 + K(omega))), low-frequency limit eta1 k2^2/(k2 + kappa q^2)^2 (eta1 = {} at q -> 0)\n",
            c.model.name(),
            sci(nan_or(p.eta1))
        );
        s += &format!(
            "{:>12}{:>14}{:>14}{:>16}\n",
            "q", "Re gamma'", "gamma'_static", "gamma' q/(4eta)"
        );
        let mut marks: Vec<(String, f64)> = vec![("q_min".into(), d.q[0])];
        if let Some(&q) = c.transitions.first() {
            marks.push(("q_c".into(), q));
        }
        if let Some(q0) = p.q0().filter(|&q0| q0 <= d.q[n - 1] && q0 >= d.q[0]) {
            marks.push(("q0".into(), q0));
        }
        marks.push(("q_max".into(), d.q[n - 1]));
        for (label, q) in marks {
            let g = p
                .membrane_root(c.model, q)
                .and_then(|r| p.transverse_viscosity(c.model, q, r.omega));
            let re = g.map_or(f64::NAN, |g| g.re);
            s += &format!(
                "{:>12}{:>14}{:>14}{:>16}  ({label})\n",
                sci(q),
                sci(re),
                sci(nan_or(p.transverse_viscosity_static(q))),
                sci(re * q / (4.0 * p.viscosity))
            );
        }
    }
    s += &format!(
        "\nwrote {path} (and {})\n",
        Path::new(path).with_extension("svg").display()
    );
    s
}

/// The figure: f0 and Gamma per model against q; each director model's damping
/// relative to the elastic surface; seed 000's nondimensional figure.
pub fn figure(d: &Dispersion, name: &str) -> String {
    let p = &d.params;
    let mut marks: Vec<(f64, String)> = Vec::new();
    if let Some(q0) = p.q0() {
        marks.push((q0, "q0".into()));
    }
    if let Some(&q) = d.curves.first().and_then(|c| c.transitions.first()) {
        marks.push((q, "q_c".into()));
    }
    let mut main = LinePanel {
        title: "membrane mode: Gamma (solid), f0 (dashed)".into(),
        xlabel: "q".into(),
        ylabel: "f0, Gamma".into(),
        series: vec![],
        marks: marks.clone(),
    };
    for (k, c) in d.curves.iter().enumerate() {
        main.series.push(Series {
            label: format!("{} Gamma", c.model.name()),
            x: &d.q,
            y: &c.damping,
            color: PALETTE[k % PALETTE.len()],
            dashed: false,
        });
        main.series.push(Series {
            label: format!("{} f0", c.model.name()),
            x: &d.q,
            y: &c.frequency,
            color: PALETTE[k % PALETTE.len()],
            dashed: true,
        });
    }
    let ratios: Vec<Vec<f64>> = d.curves[1..]
        .iter()
        .map(|c| {
            c.damping
                .iter()
                .zip(&d.curves[0].damping)
                .map(|(a, b)| a / b)
                .collect()
        })
        .collect();
    let mut rel = LinePanel {
        title: "damping relative to the elastic surface".into(),
        xlabel: "q".into(),
        ylabel: "Gamma / Gamma[elastic-surface]".into(),
        series: vec![],
        marks,
    };
    for (k, (c, r)) in d.curves[1..].iter().zip(&ratios).enumerate() {
        rel.series.push(Series {
            label: c.model.name().into(),
            x: &d.q,
            y: r,
            color: PALETTE[(k + 1) % PALETTE.len()],
            dashed: false,
        });
    }
    let nd = LinePanel {
        title: "seed 000: omega/(eta q^2/rho) = f1 - i Gamma1".into(),
        xlabel: "y = rho gamma*/(4 eta^2 q)".into(),
        ylabel: "f1, Gamma1".into(),
        series: vec![
            Series {
                label: "Gamma1, membrane (lower) branch".into(),
                x: &d.y_nd,
                y: &d.g1[0],
                color: PALETTE[0],
                dashed: false,
            },
            Series {
                label: "Gamma1, fast viscous branch".into(),
                x: &d.y_nd,
                y: &d.g1[1],
                color: PALETTE[1],
                dashed: false,
            },
            Series {
                label: "f1".into(),
                x: &d.y_nd,
                y: &d.f1[0],
                color: PALETTE[2],
                dashed: true,
            },
        ],
        marks: vec![(critical_y(), format!("y_c = {:.4}", critical_y()))],
    };
    let mut panels = vec![main];
    if d.curves.len() > 1 {
        panels.push(rel);
    }
    panels.push(nd);
    crate::plot::lines_figure(
        &panels,
        &format!(
            "{name}: dispersion of a planar membrane between two fluids (fields ~ exp(i q x - i omega t)); y_c = {:.4} = mu_c/4",
            critical_y()
        ),
    )
}
