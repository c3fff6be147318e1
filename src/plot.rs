//! The run's figure: a self-contained SVG (no fonts or plotting library needed)
//! of S(q) and the relaxation rates, measured with error bars against theory,
//! on log-log axes. Drawn from the reduced sections only.

use crate::observe::Section;

struct Panel<'a> {
    title: String,
    xlabel: &'a str,
    ylabel: &'a str,
    q: &'a [f64],
    y: &'a [f64],
    err: &'a [f64],
    theory: &'a [f64],
    /// A second curve, dashed (the fitted stretched exponential, the MSD power law).
    extra: Option<&'a [f64]>,
}

const W: f64 = 460.0;
const H: f64 = 380.0;
const M: (f64, f64, f64, f64) = (70.0, 20.0, 40.0, 50.0); // left, right, top, bottom

fn esc(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn log_range(v: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = v
        .filter(|x| x.is_finite() && *x > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    if !(hi > 0.0) {
        return None;
    }
    let (lo, hi) = (lo.log10().floor(), hi.log10().ceil());
    Some((lo, if hi > lo { hi } else { lo + 1.0 }))
}

fn panel(p: &Panel, x0: f64) -> String {
    let mut s = String::new();
    let pts =
        p.q.iter()
            .zip(p.y)
            .zip(p.err)
            .filter(|((q, y), _)| **q > 0.0 && y.is_finite() && **y > 0.0);
    let Some((xl, xh)) = log_range(p.q.iter().copied()) else {
        return s;
    };
    let ys = pts
        .clone()
        .flat_map(|((_, y), e)| [*y, (y - e).max(y * 0.5), y + e])
        .chain(p.theory.iter().copied())
        .chain(p.extra.into_iter().flatten().copied());
    let Some((yl, yh)) = log_range(ys) else {
        return s;
    };
    let (pw, ph) = (W - M.0 - M.1, H - M.2 - M.3);
    let fx = |x: f64| x0 + M.0 + (x.log10() - xl) / (xh - xl) * pw;
    let fy = |y: f64| M.2 + ph - (y.log10() - yl) / (yh - yl) * ph;
    s += &format!(
        "<rect x='{}' y='{}' width='{pw}' height='{ph}' fill='none' stroke='#333'/>\n",
        x0 + M.0,
        M.2
    );
    s += &format!(
        "<text x='{}' y='24' font-size='14' text-anchor='middle'>{}</text>\n",
        x0 + M.0 + pw / 2.0,
        esc(&p.title)
    );
    for d in xl as i32..=xh as i32 {
        let x = fx(10f64.powi(d));
        s += &format!(
            "<line x1='{x}' y1='{}' x2='{x}' y2='{}' stroke='#ccc'/>\n",
            M.2,
            M.2 + ph
        );
        s += &format!(
            "<text x='{x}' y='{}' font-size='11' text-anchor='middle'>1e{d}</text>\n",
            M.2 + ph + 16.0
        );
    }
    for d in yl as i32..=yh as i32 {
        let y = fy(10f64.powi(d));
        s += &format!(
            "<line x1='{}' y1='{y}' x2='{}' y2='{y}' stroke='#ccc'/>\n",
            x0 + M.0,
            x0 + M.0 + pw
        );
        s += &format!(
            "<text x='{}' y='{}' font-size='11' text-anchor='end'>1e{d}</text>\n",
            x0 + M.0 - 4.0,
            y + 4.0
        );
    }
    s += &format!(
        "<text x='{}' y='{}' font-size='12' text-anchor='middle'>{}</text>\n",
        x0 + M.0 + pw / 2.0,
        H - 12.0,
        esc(p.xlabel)
    );
    s += &format!(
        "<text x='{}' y='{}' font-size='12' text-anchor='middle' transform='rotate(-90 {} {})'>{}</text>\n",
        x0 + 16.0,
        M.2 + ph / 2.0,
        x0 + 16.0,
        M.2 + ph / 2.0,
        esc(p.ylabel)
    );
    let line: Vec<String> =
        p.q.iter()
            .zip(p.theory)
            .filter(|(q, t)| **q > 0.0 && t.is_finite() && **t > 0.0)
            .map(|(q, t)| format!("{:.2},{:.2}", fx(*q), fy(*t)))
            .collect();
    s += &format!(
        "<polyline points='{}' fill='none' stroke='#d62728' stroke-width='1.5'/>\n",
        line.join(" ")
    );
    if let Some(extra) = p.extra {
        let pts: Vec<String> =
            p.q.iter()
                .zip(extra)
                .filter(|(q, t)| **q > 0.0 && t.is_finite() && **t > 0.0)
                .map(|(q, t)| format!("{:.2},{:.2}", fx(*q), fy(*t)))
                .collect();
        s += &format!(
            "<polyline points='{}' fill='none' stroke='#2ca02c' stroke-width='1.5' stroke-dasharray='5,3'/>\n",
            pts.join(" ")
        );
    }
    for ((q, y), e) in pts {
        let (x, yy) = (fx(*q), fy(*y));
        if e.is_finite() && *e > 0.0 {
            let lo = fy((y - e).max(10f64.powf(yl)));
            s += &format!(
                "<line x1='{x:.2}' y1='{lo:.2}' x2='{x:.2}' y2='{:.2}' stroke='#1f77b4'/>\n",
                fy(y + e)
            );
        }
        s += &format!("<circle cx='{x:.2}' cy='{yy:.2}' r='2.2' fill='#1f77b4'/>\n");
    }
    s
}

/// (group, title, x, y, y error, theory, x label, y label) of one panel.
type PanelSpec = (
    &'static str,
    &'static str,
    &'static str,
    &'static str,
    &'static str,
    &'static str,
    &'static str,
    &'static str,
);

/// What each known section draws.
const PANELS: &[PanelSpec] = &[
    (
        "spectrum",
        "static spectrum",
        "q",
        "S",
        "S_err",
        "S_theory",
        "q",
        "S(q) = <|h_q|^2>/A",
    ),
    (
        "thickness",
        "thickness spectrum",
        "q",
        "S",
        "S_err",
        "S_theory",
        "q",
        "S_t(q) = <|t_q|^2>/A",
    ),
    (
        "thickness",
        "thickness linewidth",
        "q",
        "rate",
        "rate_err",
        "rate_theory",
        "q",
        "Gamma_t(q)",
    ),
    (
        "centre",
        "centre spectrum",
        "q",
        "S",
        "S_err",
        "S_theory",
        "q",
        "S_c(q) = <|c_q|^2>/A",
    ),
    (
        "centre",
        "centre linewidth",
        "q",
        "rate",
        "rate_err",
        "rate_theory",
        "q",
        "Gamma_c(q)",
    ),
    (
        "correlation",
        "relaxation rate",
        "q",
        "rate",
        "rate_err",
        "rate_theory",
        "q",
        "Gamma(q)",
    ),
    (
        "msd",
        "height mean-square displacement",
        "t",
        "dh2",
        "dh2_err",
        "dh2_theory",
        "t",
        "<dh^2(t)>",
    ),
];

/// -ln S(k,t) of the first k against t (so log-log axes show log(-log S) vs
/// log t, whose slope is the stretched exponent), with error and theory.
fn scattering_curves(sec: &Section) -> Option<[Vec<f64>; 5]> {
    let (t, s, e, th) = (
        sec.f64("t")?,
        sec.f64("S")?,
        sec.f64("S_err")?,
        sec.f64("S_theory")?,
    );
    let (alpha, gamma) = (sec.f64("fit_alpha")?[0], sec.f64("fit_gamma")?[0]);
    let (t0, t1) = (sec.f64("fit_t_min")?[0], sec.f64("fit_t_max")?[0]);
    let nl = t.len();
    let y: Vec<f64> = s[..nl].iter().map(|v| -v.ln()).collect();
    let err: Vec<f64> = s[..nl].iter().zip(&e[..nl]).map(|(v, e)| e / v).collect();
    let theory: Vec<f64> = th[..nl].iter().map(|v| -v.ln()).collect();
    // The fitted (Gamma t)^alpha over the fit window.
    let fit: Vec<f64> = t
        .iter()
        .map(|&t| {
            if t >= t0 && t <= t1 {
                (gamma * t).powf(alpha)
            } else {
                f64::NAN
            }
        })
        .collect();
    Some([t.to_vec(), y, err, theory, fit])
}

/// SVG of the spectrum, rate, MSD and scattering sections (whichever are present).
pub fn figure(sections: &[Section], title: &str) -> String {
    let derived: Vec<[Vec<f64>; 5]> = sections
        .iter()
        .filter(|s| s.group == "scattering")
        .filter_map(scattering_curves)
        .collect();
    let mut panels = Vec::new();
    for d in &derived {
        panels.push(Panel {
            title: "scattering, first k: -ln S(k,t)".into(),
            xlabel: "t",
            ylabel: "-ln S(k,t)",
            q: &d[0],
            y: &d[1],
            err: &d[2],
            theory: &d[3],
            extra: Some(&d[4]),
        });
    }
    for sec in sections {
        for &(group, ptitle, x, y, e, t, xlabel, ylabel) in PANELS {
            // Nested observer groups ("correlation/phonon_L") draw as their parent.
            let Some(sub) = sec.group.strip_prefix(group) else {
                continue;
            };
            if !(sub.is_empty() || sub.starts_with('/')) {
                continue;
            }
            if let (Some(q), Some(y), Some(err), Some(theory)) =
                (sec.f64(x), sec.f64(y), sec.f64(e), sec.f64(t))
            {
                let extra = match group {
                    "msd" => sec.f64("dh2_asymptotic"),
                    // The first cumulant of the measured statics (observe.correlation.statics).
                    "correlation" => sec.f64("rate_prediction"),
                    _ => None,
                };
                panels.push(Panel {
                    title: format!("{ptitle}{}", sub.replace('/', " ")),
                    xlabel,
                    ylabel,
                    q,
                    y,
                    err,
                    theory,
                    extra,
                });
            }
        }
    }
    let width = W * panels.len().max(1) as f64;
    let mut s = format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{width}' height='{}' font-family='sans-serif'>\n<rect width='100%' height='100%' fill='white'/>\n",
        H + 20.0
    );
    for (i, p) in panels.iter().enumerate() {
        s += &panel(p, i as f64 * W);
    }
    s += &format!(
        "<text x='10' y='{}' font-size='11' fill='#555'>{title} — blue: measured with error bars; red: theory; green dashed: fitted stretched exponential / infinite-sheet power law / first cumulant kT Lambda/S of the measured statics</text>\n</svg>\n",
        H + 12.0,
        title = esc(title)
    );
    s
}

/// One curve of a [`LinePanel`]: NaN or non-positive values break the line.
pub struct Series<'a> {
    pub label: String,
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub color: &'static str,
    pub dashed: bool,
}

/// A log-log panel of curves with a legend and labelled vertical markers.
pub struct LinePanel<'a> {
    pub title: String,
    pub xlabel: String,
    pub ylabel: String,
    pub series: Vec<Series<'a>>,
    /// (x, label) drawn as grey dotted vertical lines.
    pub marks: Vec<(f64, String)>,
}

/// Colours for successive curves.
pub const PALETTE: [&str; 6] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
];

fn line_panel(p: &LinePanel, x0: f64) -> String {
    let mut s = String::new();
    let ok = |x: f64, y: f64| x.is_finite() && x > 0.0 && y.is_finite() && y > 0.0;
    let pts = || {
        p.series
            .iter()
            .flat_map(|c| c.x.iter().zip(c.y).filter(|(x, y)| ok(**x, **y)))
    };
    let (Some((xl, xh)), Some((yl, yh))) = (
        log_range(pts().map(|(x, _)| *x)),
        log_range(pts().map(|(_, y)| *y)),
    ) else {
        return s;
    };
    let (pw, ph) = (W - M.0 - M.1, H - M.2 - M.3);
    let fx = |x: f64| x0 + M.0 + (x.log10() - xl) / (xh - xl) * pw;
    let fy = |y: f64| M.2 + ph - (y.log10() - yl) / (yh - yl) * ph;
    s += &format!(
        "<rect x='{}' y='{}' width='{pw}' height='{ph}' fill='none' stroke='#333'/>\n",
        x0 + M.0,
        M.2
    );
    s += &format!(
        "<text x='{}' y='24' font-size='14' text-anchor='middle'>{}</text>\n",
        x0 + M.0 + pw / 2.0,
        esc(&p.title)
    );
    // At most about 8 labelled decades per axis.
    let step = |lo: f64, hi: f64| (((hi - lo) / 8.0).ceil() as i32).max(1);
    let sx = step(xl, xh);
    for d in (xl as i32..=xh as i32).step_by(sx as usize) {
        let x = fx(10f64.powi(d));
        s += &format!(
            "<line x1='{x:.2}' y1='{}' x2='{x:.2}' y2='{}' stroke='#ccc'/>\n<text x='{x:.2}' y='{}' font-size='11' text-anchor='middle'>1e{d}</text>\n",
            M.2,
            M.2 + ph,
            M.2 + ph + 16.0
        );
    }
    let sy = step(yl, yh);
    for d in (yl as i32..=yh as i32).step_by(sy as usize) {
        let y = fy(10f64.powi(d));
        s += &format!(
            "<line x1='{}' y1='{y:.2}' x2='{}' y2='{y:.2}' stroke='#ccc'/>\n<text x='{}' y='{:.2}' font-size='11' text-anchor='end'>1e{d}</text>\n",
            x0 + M.0,
            x0 + M.0 + pw,
            x0 + M.0 - 4.0,
            y + 4.0
        );
    }
    s += &format!(
        "<text x='{}' y='{}' font-size='12' text-anchor='middle'>{}</text>\n",
        x0 + M.0 + pw / 2.0,
        H - 12.0,
        esc(&p.xlabel)
    );
    s += &format!(
        "<text x='{}' y='{}' font-size='12' text-anchor='middle' transform='rotate(-90 {} {})'>{}</text>\n",
        x0 + 16.0,
        M.2 + ph / 2.0,
        x0 + 16.0,
        M.2 + ph / 2.0,
        esc(&p.ylabel)
    );
    for (x, label) in &p.marks {
        if !(x.is_finite() && *x > 0.0) || x.log10() < xl || x.log10() > xh {
            continue;
        }
        let xx = fx(*x);
        s += &format!(
            "<line x1='{xx:.2}' y1='{}' x2='{xx:.2}' y2='{}' stroke='#777' stroke-dasharray='2,3'/>\n<text x='{:.2}' y='{}' font-size='10' fill='#555'>{}</text>\n",
            M.2,
            M.2 + ph,
            xx + 3.0,
            M.2 + ph - 6.0,
            esc(label)
        );
    }
    for (k, c) in p.series.iter().enumerate() {
        let dash = if c.dashed {
            " stroke-dasharray='6,3'"
        } else {
            ""
        };
        let mut run: Vec<String> = Vec::new();
        let flush = |run: &mut Vec<String>, s: &mut String| {
            if run.len() > 1 {
                *s += &format!(
                    "<polyline points='{}' fill='none' stroke='{}' stroke-width='1.6'{dash}/>\n",
                    run.join(" "),
                    c.color
                );
            }
            run.clear();
        };
        for (x, y) in c.x.iter().zip(c.y) {
            if ok(*x, *y) {
                run.push(format!("{:.2},{:.2}", fx(*x), fy(*y)));
            } else {
                flush(&mut run, &mut s);
            }
        }
        flush(&mut run, &mut s);
        let ly = M.2 + 14.0 + 14.0 * k as f64;
        s += &format!(
            "<line x1='{:.2}' y1='{ly:.2}' x2='{:.2}' y2='{ly:.2}' stroke='{}' stroke-width='1.6'{dash}/>\n<text x='{:.2}' y='{:.2}' font-size='10'>{}</text>\n",
            x0 + M.0 + 8.0,
            x0 + M.0 + 30.0,
            c.color,
            x0 + M.0 + 34.0,
            ly + 3.5,
            esc(&c.label)
        );
    }
    s
}

/// SVG of log-log line panels side by side, with a caption.
pub fn lines_figure(panels: &[LinePanel], caption: &str) -> String {
    let width = W * panels.len().max(1) as f64;
    let mut s = format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{width}' height='{}' font-family='sans-serif'>\n<rect width='100%' height='100%' fill='white'/>\n",
        H + 20.0
    );
    for (i, p) in panels.iter().enumerate() {
        s += &line_panel(p, i as f64 * W);
    }
    s += &format!(
        "<text x='10' y='{}' font-size='11' fill='#555'>{}</text>\n</svg>\n",
        H + 12.0,
        esc(caption)
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observe::Data;

    fn rates(group: &str, with_prediction: bool) -> Section {
        let mut s = Section::new(group);
        let v = |x: &[f64]| Data::F64(x.to_vec());
        s.datasets.push(("q".into(), v(&[0.2, 0.4, 0.8])));
        s.datasets.push(("rate".into(), v(&[0.01, 0.1, 1.0])));
        s.datasets.push(("rate_err".into(), v(&[0.001, 0.01, 0.1])));
        s.datasets
            .push(("rate_theory".into(), v(&[0.02, 0.2, 2.0])));
        if with_prediction {
            s.datasets
                .push(("rate_prediction".into(), v(&[0.012, 0.11, 1.1])));
        }
        s
    }

    /// Nested correlation groups get their own panel, and the first cumulant
    /// of the statics is drawn (dashed) where the section has it.
    #[test]
    fn correlation_panels_include_the_phonons_and_the_first_cumulant() {
        let svg = figure(
            &[
                rates("correlation", false),
                rates("correlation/phonon_L", true),
                rates("correlations", true),
            ],
            "t",
        );
        assert!(svg.contains(">relaxation rate<"));
        assert!(svg.contains(">relaxation rate phonon_L<"));
        assert_eq!(
            svg.matches("relaxation rate").count(),
            2,
            "no panel for a group that only shares the prefix"
        );
        assert_eq!(svg.matches("stroke-dasharray").count(), 1);
    }
}
