//! `flicker fit`: weighted least-squares fit of kappa, tension and (director
//! model) the tilt modulus to a measured height spectrum, optionally jointly
//! with the director spectrum. Method, bounds and the JSON schema: docs/fit.md.

pub mod gamma;
pub mod input;
pub mod lm;
pub mod model;
pub mod output;
pub mod table;
pub mod uncertainty;

pub use model::{FitModel, Series};
pub use uncertainty::ParamFit;

use crate::error::{Error, Result};
use std::path::PathBuf;

#[derive(clap::Args, Debug, Clone)]
pub struct FitArgs {
    /// Spectrum to fit: a flicker HDF5 output, or a text table with columns
    /// q S S_err (and D D_err for --director), whitespace or comma separated, # comments.
    pub input: PathBuf,
    /// Theory to fit.
    #[arg(long, value_enum, default_value = "elastic-surface")]
    pub model: FitModel,
    /// Fit only rows with q >= A.
    #[arg(long = "q-min", value_name = "A", allow_negative_numbers = true)]
    pub q_min: Option<f64>,
    /// Fit only rows with q <= B.
    #[arg(long = "q-max", value_name = "B", allow_negative_numbers = true)]
    pub q_max: Option<f64>,
    /// Also write the result as JSON to FILE (replaced if it exists).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Thermal energy (default: the HDF5 file's kT attribute; 1 for a table).
    #[arg(long = "kT", value_name = "X", allow_negative_numbers = true)]
    pub kt: Option<f64>,
    /// Fit the total director spectrum jointly with the height spectrum (--model director).
    #[arg(long)]
    pub director: bool,
}

/// The derived tilt modulus k2 = 1/u of the director model. None values are
/// infinite (k2 = infinity is the Helfrich limit).
#[derive(Clone, Debug, PartialEq)]
pub struct Tilt {
    pub value: Option<f64>,
    /// Delta-method error sigma_u / u^2, only when 1/k2 is resolved.
    pub error: Option<f64>,
    /// The Delta chi^2 = 1 range of k2 from the profile of 1/k2 (upper None: infinite).
    pub lower_limit: Option<f64>,
    pub upper_limit: Option<f64>,
    pub resolved: bool,
    pub at_bound: bool,
}

/// A finished fit.
#[derive(Clone, Debug)]
pub struct Fit {
    pub model: FitModel,
    pub kt: f64,
    /// In the order of `model.param_names()`.
    pub params: Vec<ParamFit>,
    pub tilt: Option<Tilt>,
    /// (J^T W J)^-1 in the parameters' order; None = infinite or undefined.
    pub covariance: Vec<Vec<Option<f64>>>,
    pub chi2: f64,
    pub dof: usize,
    pub q_value: f64,
    pub n_height: usize,
    pub n_director: usize,
    pub q_min: f64,
    pub q_max: f64,
    pub converged: bool,
    pub warnings: Vec<String>,
}

impl Fit {
    pub fn param(&self, name: &str) -> Option<&ParamFit> {
        self.params.iter().find(|p| p.name == name)
    }
    pub fn chi2_per_dof(&self) -> f64 {
        self.chi2 / self.dof as f64
    }
}

fn check_series(s: &Series, what: &str) -> Result<()> {
    if s.y.len() != s.q.len() || s.err.len() != s.q.len() {
        return Err(Error::input(format!(
            "{what}: q, values and errors differ in length"
        )));
    }
    let ok = |x: &f64| x.is_finite() && *x > 0.0;
    if !(s.q.iter().all(ok) && s.y.iter().all(ok) && s.err.iter().all(ok)) {
        return Err(Error::input(format!(
            "{what}: every q, value and error must be finite and > 0"
        )));
    }
    Ok(())
}

/// Fit `model` to the height spectrum and, if given, jointly the director spectrum.
pub fn fit(model: FitModel, kt: f64, height: &Series, director: Option<&Series>) -> Result<Fit> {
    if !(kt.is_finite() && kt > 0.0) {
        return Err(Error::input(format!("kT = {kt}: must be finite and > 0")));
    }
    check_series(height, "height spectrum")?;
    if let Some(d) = director {
        if model != FitModel::Director {
            return Err(Error::input(
                "a joint fit of the director spectrum needs the director model",
            ));
        }
        check_series(d, "director spectrum")?;
        if d.q != height.q {
            return Err(Error::input(
                "a joint fit needs the director spectrum at the height spectrum's q, row by row",
            ));
        }
    }
    let mut prob = model::FitProblem::new(model, kt, height, director);
    let n = prob.n_points();
    let k = model.n_params();
    if n < k + 1 {
        return Err(Error::input(format!(
            "{n} points for {k} parameters: a fit needs at least {}",
            k + 1
        )));
    }
    let free = vec![false; k];
    let mut best = prob
        .starts()
        .iter()
        .filter_map(|s| lm::minimize(&prob, s, &free))
        .min_by(|a, b| a.chi2.total_cmp(&b.chi2))
        .ok_or_else(|| {
            Error::input(
                "no starting point where the theory is finite at every q (extreme q or S values?)",
            )
        })?;
    // Joint fit: the height-director correlation at the optimum, and refit,
    // until the parameters settle (a few rounds: rho depends on them weakly).
    if director.is_some() {
        for _ in 0..10 {
            prob.rho = prob.correlation(&best.p);
            let Some(next) = lm::minimize(&prob, &best.p, &free) else {
                break;
            };
            let settled = (0..k)
                .all(|i| (next.p[i] - best.p[i]).abs() <= 1e-9 * (best.p[i].abs() + prob.scale[i]));
            best = next;
            if settled {
                break;
            }
        }
    }
    let covariance = uncertainty::covariance(&prob, &best.p);
    let params = uncertainty::assess(&prob, &best, &covariance);
    let dof = n - k;
    let tilt = (model == FitModel::Director).then(|| tilt_of(&params[2]));
    let mut fit = Fit {
        model,
        kt,
        params,
        tilt,
        covariance,
        chi2: best.chi2,
        dof,
        q_value: gamma::chi2_q(best.chi2, dof),
        n_height: height.q.len(),
        n_director: director.map_or(0, |d| d.q.len()),
        q_min: height.q.iter().copied().fold(f64::INFINITY, f64::min),
        q_max: height.q.iter().copied().fold(0.0, f64::max),
        converged: best.converged,
        warnings: vec![],
    };
    if let Some(d) = director {
        fit.q_min = d.q.iter().copied().fold(fit.q_min, f64::min);
        fit.q_max = d.q.iter().copied().fold(fit.q_max, f64::max);
    }
    fit.warnings = warnings(&fit);
    Ok(fit)
}

fn tilt_of(u: &ParamFit) -> Tilt {
    let (lo, hi) = u.interval;
    let lower_limit = Some(hi.map_or(0.0, |h| 1.0 / h));
    let upper_limit = lo.filter(|l| *l > 0.0).map(|l| 1.0 / l);
    Tilt {
        value: (u.value > 0.0).then(|| 1.0 / u.value),
        error: if u.resolved {
            u.curvature_error.map(|e| e / (u.value * u.value))
        } else {
            None
        },
        lower_limit,
        upper_limit,
        resolved: u.resolved,
        at_bound: u.at_bound,
    }
}

/// A number for messages: 5 significant digits, trailing zeros dropped.
pub fn g(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{}", x + 0.0);
    }
    let e = x.abs().log10().floor() as i32;
    if (-3..5).contains(&e) {
        let s = format!("{:.*}", (4 - e).max(0) as usize, x);
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{x:.4e}");
        let (m, ex) = s.split_once('e').unwrap_or((&s, "0"));
        let m = if m.contains('.') {
            m.trim_end_matches('0').trim_end_matches('.')
        } else {
            m
        };
        format!("{m}e{ex}")
    }
}

/// "[lo, hi]" with unbounded ends spelled out.
pub fn interval_text(iv: (Option<f64>, Option<f64>)) -> String {
    format!(
        "[{}, {}]",
        iv.0.map_or("-infinity".into(), g),
        iv.1.map_or("+infinity".into(), g)
    )
}

fn warnings(fit: &Fit) -> Vec<String> {
    let mut w = Vec::new();
    for p in &fit.params {
        if p.resolved {
            continue;
        }
        let hi = p.interval.1;
        let err = p.error.map_or("infinity".into(), g);
        let iv = interval_text(p.interval);
        let text = match (p.name, p.at_bound) {
            ("kappa", true) => format!(
                "kappa is at its bound 0 (the data prefer kappa < 0): {}",
                hi.map_or("the data give no upper limit".into(), |h| format!(
                    "one-sided Delta chi^2 = 1 upper limit kappa < {}",
                    g(h)
                ))
            ),
            ("inverse_tilt_modulus", true) => format!(
                "tilt_modulus is at the Helfrich limit k2 = infinity (1/k2 at its bound 0): {}",
                hi.map_or("the data give no lower limit on k2".into(), |h| format!(
                    "one-sided Delta chi^2 = 1 limit 1/k2 < {}, k2 > {}",
                    g(h),
                    g(1.0 / h)
                ))
            ),
            ("kappa", false) => format!(
                "kappa is not resolved: kappa = {} +- {err}, Delta chi^2 = 1 interval {iv} (bound 0)",
                g(p.value)
            ),
            ("tension", _) => format!(
                "tension is not resolved: tension = {} +- {err}, Delta chi^2 = 1 interval {iv} (stability floor at q_min: {})",
                g(p.value),
                g(p.bound)
            ),
            _ => format!(
                "tilt_modulus is not resolved: 1/k2 = {} +- {err}, Delta chi^2 = 1 interval {iv} (0 is the Helfrich limit k2 = infinity)",
                g(p.value)
            ),
        };
        w.push(text);
    }
    if fit.q_value < 1e-3 {
        w.push(format!(
            "chi^2/dof = {:.3}, Q = {:.2e}: the model does not describe the data within their errors; the parameter errors assume that it does",
            fit.chi2_per_dof(),
            fit.q_value
        ));
    }
    if !fit.converged {
        w.push(
            "the minimizer stopped at its iteration limit: the result may not be the optimum"
                .into(),
        );
    }
    w
}

/// `flicker fit`.
pub fn run(a: &FitArgs) -> Result<()> {
    let file = a.input.display().to_string();
    if a.director && a.model != FitModel::Director {
        return Err(Error::input(
            "--director fits the director spectrum jointly: it needs --model director",
        ));
    }
    for (flag, v) in [("--q-min", a.q_min), ("--q-max", a.q_max)] {
        if let Some(x) = v.filter(|x| !x.is_finite()) {
            return Err(Error::input(format!("{flag} {x}: must be a finite number")));
        }
    }
    if let (Some(lo), Some(hi)) = (a.q_min, a.q_max)
        && lo > hi
    {
        return Err(Error::input(format!(
            "--q-min {lo} > --q-max {hi}: an empty q range"
        )));
    }
    if let Some(k) = a.kt.filter(|k| !(k.is_finite() && *k > 0.0)) {
        return Err(Error::input(format!("--kT {k}: must be finite and > 0")));
    }
    let inp = input::load(&a.input, a.kt, a.director)?;
    let mut warnings = inp.warnings.clone();
    if inp.has_director && !a.director {
        warnings.push(
            "the director columns are not fitted (pass --model director --director for a joint fit)"
                .into(),
        );
    }
    let lo = a.q_min.unwrap_or(f64::NEG_INFINITY);
    let hi = a.q_max.unwrap_or(f64::INFINITY);
    let rows: Vec<_> = inp.rows.iter().filter(|r| r.q >= lo && r.q <= hi).collect();
    if rows.is_empty() {
        let flags: Vec<String> = [("--q-min", a.q_min), ("--q-max", a.q_max)]
            .iter()
            .filter_map(|(f, v)| v.map(|x| format!("{f} {x}")))
            .collect();
        let (dlo, dhi) = inp.rows.iter().fold((f64::INFINITY, 0.0_f64), |(l, h), r| {
            (l.min(r.q), h.max(r.q))
        });
        return Err(Error::input(format!(
            "{}: no rows in the q range; {file} has q from {} to {}",
            flags.join(" "),
            g(dlo),
            g(dhi)
        )));
    }
    // As in scenes: magnitudes within [1e-150, 1e150], so that products of two
    // (the residuals' weights, kT/(kappa q^4)) stay in floating-point range.
    let in_range = |x: f64| (1e-150..=1e150).contains(&x.abs());
    if !in_range(inp.kt) {
        return Err(Error::input(format!(
            "{file}: kT = {:e}: must be within [1e-150, 1e150] (rescale the energy unit)",
            inp.kt
        )));
    }
    for r in &rows {
        let d = r.d.map_or([1.0, 1.0], |(d, e)| [d, e]);
        let cols = [
            ("q", r.q),
            ("S", r.s),
            ("S_err", r.s_err),
            ("D", d[0]),
            ("D_err", d[1]),
        ];
        if let Some((name, x)) = cols.iter().find(|(_, x)| !in_range(*x)) {
            return Err(Error::input(format!(
                "{file}:{}: {name} = {x:e}: must be within [1e-150, 1e150] (rescale the table's units)",
                r.line
            )));
        }
    }
    let height = Series {
        q: rows.iter().map(|r| r.q).collect(),
        y: rows.iter().map(|r| r.s).collect(),
        err: rows.iter().map(|r| r.s_err).collect(),
    };
    let director = a.director.then(|| Series {
        q: height.q.clone(),
        y: rows.iter().map(|r| r.d.map_or(f64::NAN, |d| d.0)).collect(),
        err: rows.iter().map(|r| r.d.map_or(f64::NAN, |d| d.1)).collect(),
    });
    let k = a.model.n_params();
    let n = height.q.len() + director.as_ref().map_or(0, |d| d.q.len());
    if n < k + 1 {
        return Err(Error::input(format!(
            "{file}: {n} points in the fitted q range for {k} parameters: a fit needs at least {}",
            k + 1
        )));
    }
    let mut fit = fit(a.model, inp.kt, &height, director.as_ref())
        .map_err(|e| e.map_message(|m| format!("{file}: {m}")))?;
    warnings.append(&mut fit.warnings);
    fit.warnings = warnings;
    let src = output::Source {
        input: file.clone(),
        kind: inp.kind,
        rows_read: inp.rows_read,
        rows_kept: inp.rows.len(),
    };
    if let Some(out) = &a.out {
        crate::io::refuse_input_as_output(out, "--out", &[(&a.input, "the input table")])?;
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| {
                Error::runtime(format!("{}: cannot create the folder: {e}", dir.display()))
            })?;
        }
        crate::io::write_text(out, &output::json_text(&fit, &src))?;
    }
    print!("{}", output::table(&fit, &src));
    if let Some(out) = &a.out {
        println!("wrote {}", out.display());
    }
    Ok(())
}
