//! Two coupled sheets (docs/two-sheet.md): the crossover scenarios of Frey–Nelson
//! section 5 measured from simulated thickness and centre modes, with exponents
//! fitted to the measured linewidths and their error bars; spectra by chi-square;
//! fluctuation–dissipation; sheets that differ (coupled blocks).
//!
//! Every scene is dimensionless (kappa = kT = eta = 1, tensionless) on a 16 x 16
//! grid; the fit window is |k| in [4, 8] (one octave of q), where each regime is
//! placed by the box length and the separation.
//!
//! Deliberate errors (checked while developing, and kept as must-fail checks):
//! with the one-sheet Zimm mobility 1/(4 eta q) in place of the two-sheet one, the
//! kd << 1 thickness rates give chi^2 of order 1e6 (`thickness_squeeze_flow_k6`);
//! dropping the factor 2 of the centre-mode mobility at kd << 1 moves its ratio
//! 25 sigma from the measurement (`centre_mode_doubles_at_small_kd`).

use crate::common::*;

/// A two-sheet scene: `membrane` extra keys, box length, dt, steps, lags.
fn scene(membrane: &str, dynamics: &str, length: f64, dt: f64, steps: u64, lags: u64) -> String {
    format!(
        r#"[membrane]
model = "two-sheet"
kappa = 1.0
tension = 0.0
{membrane}

[box]
n = 16
length = {length:e}

[dynamics]
{dynamics}
integrator = "exact"
dt = {dt:e}

[run]
steps = {steps}
replicas = 2
seed = 11

[observe.spectrum]
every = 1

[observe.correlation]
every = 1
max_lag = {lags}
"#
    )
}

const ZIMM: &str = "kinetics = \"zimm\"\nviscosity = 1.0";

/// Weighted least-squares slope of ln y against ln q over q in [lo, hi], with
/// weights from the relative errors `rel`: (slope, its standard error).
fn slope(q: &[f64], y: &[f64], rel: &[f64], lo: f64, hi: f64) -> (f64, f64) {
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..q.len() {
        if q[i] < lo * (1.0 - 1e-9)
            || q[i] > hi * (1.0 + 1e-9)
            || y[i].is_nan()
            || y[i] <= 0.0
            || !rel[i].is_finite()
        {
            continue;
        }
        let w = 1.0 / (rel[i] * rel[i]);
        let (x, v) = (q[i].ln(), y[i].ln());
        sw += w;
        sx += w * x;
        sy += w * v;
        sxx += w * x * x;
        sxy += w * x * v;
    }
    let det = sw * sxx - sx * sx;
    ((sw * sxy - sx * sy) / det, (sw / det).sqrt())
}

/// The linewidth exponent of a group over the window [4, 8] q_min: measured with
/// its error, the same fit of rate_theory, and both checked.
fn exponent(
    secs: &[flicker::observe::Section],
    group: &str,
    q_min: f64,
    asymptote: f64,
) -> (f64, f64) {
    let s = section(secs, group);
    let (q, r, e, th) = (
        data(s, "q"),
        data(s, "rate"),
        data(s, "rate_err"),
        data(s, "rate_theory"),
    );
    let rel: Vec<f64> = r.iter().zip(e).map(|(r, e)| e / r).collect();
    let (p, dp) = slope(q, r, &rel, 4.0 * q_min, 8.0 * q_min);
    let (pt, _) = slope(q, th, &rel, 4.0 * q_min, 8.0 * q_min);
    eprintln!(
        "{group}: exponent {p:.4} +- {dp:.4}; theory over the window {pt:.4}; asymptote {asymptote}"
    );
    assert!(dp < 0.04, "{group}: exponent error {dp} too large to test");
    assert!(
        (p - pt).abs() < 4.0 * dp,
        "{group}: measured {p} vs theory {pt} +- {dp}"
    );
    assert!(
        (p - asymptote).abs() < 0.1,
        "{group}: measured {p} vs asymptote {asymptote}"
    );
    assert!(
        (pt - asymptote).abs() < 0.05,
        "{group}: window not in the regime ({pt})"
    );
    assert_consistent(
        &z_resolved(s, "rate", "rate_blocks"),
        &format!("{group} rates"),
    );
    let _ = (e, th);
    (p, dp)
}

/// z-scores of `name` against `name_theory` over the bins whose error bars rest on
/// at least 20 blocks (each 20 correlation times long, or the whole run of a
/// replica): fewer blocks give no calibrated error bar.
fn z_resolved(s: &flicker::observe::Section, name: &str, blocks: &str) -> Vec<f64> {
    let (m, e, t) = (
        data(s, name),
        data(s, &format!("{name}_err")),
        data(s, &format!("{name}_theory")),
    );
    let nb = match flicker::observe::modes::dataset(s, blocks) {
        Some(flicker::observe::Data::U64(v)) => v.clone(),
        _ => panic!("no {blocks} in {}", s.group),
    };
    (0..m.len())
        .filter(|&i| nb[i] >= 20)
        .map(|i| (m[i] - t[i]) / e[i])
        .filter(|z| z.is_finite())
        .collect()
}

fn q_min(length: f64) -> f64 {
    2.0 * std::f64::consts::PI / length
}

/// Impermeable incompressible sheets far apart (kd from 40 to 110): two
/// independent Zimm sheets, Gamma_t = kappa q^3/(4 eta) (k^3); the centre's
/// linewidth equals the one-sheet value.
#[test]
fn thickness_zimm_k3_far_apart() {
    let l = 64.0;
    let text = scene("separation = 400.0", ZIMM, l, 2.5, 12000, 60);
    let secs = run(&text, &[]);
    exponent(&secs, "thickness", q_min(l), 3.0);
    exponent(&secs, "centre", q_min(l), 3.0);
    for g in ["thickness", "centre"] {
        let s = section(&secs, g);
        let z = z_resolved(s, "S", "blocks");
        assert_consistent(&z, &format!("{g} S"));
        assert_calibrated(&z, &format!("{g} S"));
    }
    let c = section(&secs, "centre");
    let ratio = centre_ratio(c, q_min(l));
    assert!(
        (ratio.0 - 1.0).abs() < 4.0 * ratio.1 && (ratio.0 - 1.0).abs() < 0.1,
        "{ratio:?}"
    );
}

/// Impermeable incompressible sheets close together (kd from 0.04 to 0.08): the
/// squeeze-flow (lubrication) law Gamma_t = kappa d^3 q^6/(24 eta), k^6.
#[test]
fn thickness_squeeze_flow_k6() {
    let l = 64.0;
    let d: f64 = 0.1;
    let text = scene(&format!("separation = {d}"), ZIMM, l, 5e4, 16000, 200);
    let secs = run(&text, &[]);
    exponent(&secs, "thickness", q_min(l), 6.0);
    let s = section(&secs, "thickness");
    // Lubrication closed form, independent of the Green's-function assembly.
    let lub: Vec<f64> = data(s, "q")
        .iter()
        .map(|q| d.powi(3) * q.powi(6) / 24.0)
        .collect();
    let (q, r, e, th) = (
        data(s, "q"),
        data(s, "rate"),
        data(s, "rate_err"),
        data(s, "rate_theory"),
    );
    for i in 0..q.len() {
        if q[i] <= 8.0 * q_min(l) && r[i].is_finite() {
            // The window fit of a pure exponential returns the rate itself.
            assert!(
                ((th[i] - lub[i]) / lub[i]).abs() < 0.06,
                "q = {}: {} vs {}",
                q[i],
                th[i],
                lub[i]
            );
        }
    }
    // Deliberate error: one-sheet Zimm theory E/(4 eta q) for the thickness mode.
    let wrong: Vec<f64> = q.iter().map(|q| q.powi(3) / 4.0).collect();
    let sel: Vec<usize> = (0..q.len()).filter(|&i| r[i].is_finite()).collect();
    let zw: Vec<f64> = sel.iter().map(|&i| (r[i] - wrong[i]) / e[i]).collect();
    assert_inconsistent(&zw, "thickness rates vs one-sheet Zimm");
}

/// (mean of Gamma_c / Gamma_one-sheet over the window, its error), with the
/// one-sheet tensionless Zimm linewidth kappa q^3/(4 eta).
fn centre_ratio(s: &flicker::observe::Section, qm: f64) -> (f64, f64) {
    let (q, r, e) = (data(s, "q"), data(s, "rate"), data(s, "rate_err"));
    let (mut sw, mut sr) = (0.0, 0.0);
    for i in 0..q.len() {
        if q[i] < 4.0 * qm * (1.0 - 1e-9) || q[i] > 8.0 * qm * (1.0 + 1e-9) || !r[i].is_finite() {
            continue;
        }
        let one = q[i].powi(3) / 4.0;
        let (x, sx) = (r[i] / one, e[i] / one);
        sw += 1.0 / (sx * sx);
        sr += x / (sx * sx);
    }
    (sr / sw, sw.sqrt().recip())
}

/// The centre mode at kd << 1 (kd from 0.04 to 0.08): the sheets move as one and
/// the centre linewidth doubles against the one-sheet (kd >> 1) value.
#[test]
fn centre_mode_doubles_at_small_kd() {
    let l = 64.0;
    let text = scene("separation = 0.1", ZIMM, l, 2.5, 8000, 60);
    let p = plan(&text, &[]);
    let secs = run_plan(&p);
    let c = section(&secs, "centre");
    let (ratio, err) = centre_ratio(c, q_min(l));
    // Theory over the same window (finite kd: M_c = z0 (1 - x/4 + ...)).
    let th = data(c, "rate_theory");
    let q = data(c, "q");
    let mut tr = Vec::new();
    for i in 0..q.len() {
        if q[i] >= 4.0 * q_min(l) * (1.0 - 1e-9) && q[i] <= 8.0 * q_min(l) * (1.0 + 1e-9) {
            tr.push(th[i] / (q[i].powi(3) / 4.0));
        }
    }
    let tmean = tr.iter().sum::<f64>() / tr.len() as f64;
    eprintln!("centre ratio at small kd: {ratio:.4} +- {err:.4}, theory {tmean:.4}");
    assert!(
        (ratio - tmean).abs() < 4.0 * err,
        "{ratio} vs {tmean} +- {err}"
    );
    assert!((ratio - 2.0).abs() < 0.1);
    // Deliberate error: no doubling (ratio 1) is many sigma away.
    assert!((ratio - 1.0).abs() > 10.0 * err);
    assert_consistent(&z_resolved(c, "rate", "rate_blocks"), "centre rates");
}

/// Highly permeable sheets, L0 = 1e-4 (k_h = 1/(4 eta L0) = 2500), d = 1: Rouse
/// (q >> k_h, exponent 4), Zimm (1/d << q << k_h, exponent 3), and Rouse again
/// for kd << 1 (exponent 4), in three boxes of one physical system.
#[test]
fn permeable_rouse_zimm_rouse() {
    let dynamics = "kinetics = \"rouse+zimm\"\nviscosity = 1.0\nfriction = 1e4";
    // Window [4, 8] q_min placed at q ~ 30-60 k_h, 20-40, and 0.002-0.004.
    let cases = [
        (
            4.0 * 2.0 * std::f64::consts::PI / (30.0 * 2500.0),
            4.0,
            "Rouse, q >> k_h",
        ),
        (
            4.0 * 2.0 * std::f64::consts::PI / 20.0,
            3.0,
            "Zimm, 1/d << q << k_h",
        ),
        (
            4.0 * 2.0 * std::f64::consts::PI / 0.002,
            4.0,
            "Rouse, kd << 1",
        ),
    ];
    for (l, p_asym, label) in cases {
        let qm = q_min(l);
        // Fastest fitted rate (q = 8 q_min) times dt about 0.4.
        let rate = |q: f64| {
            2.0 * q.powi(4) * flicker::model::two_sheet::sectors(q, 1.0, 1.0, 1e-4).t_rigid
        };
        let dt = 0.4 / rate(8.0 * qm);
        let lags = (2.5 * rate(8.0 * qm) / rate(4.0 * qm) / 0.4).ceil() as u64 + 5;
        let steps = 40 * lags * 4;
        eprintln!("{label}: L = {l:e}, dt = {dt:e}, lags {lags}, steps {steps}");
        let text = scene("separation = 1.0", dynamics, l, dt, steps, lags);
        let secs = run(&text, &[]);
        exponent(&secs, "thickness", qm, p_asym);
    }
}

/// Isolated tethered networks (harmonic, with longitudinal phonons in the
/// mirror sectors, 2x2 blocks), and two sheets that differ (one coupled 4x4 block):
/// spectra chi-square consistent and calibrated, rates consistent with theory.
#[test]
fn tethered_and_unequal_sheets_spectra_and_rates() {
    let tethered = "separation = 2.0\nsheet = \"tethered\"\nlame_mu = 5.0\nlame_lambda = 2.0";
    let unequal = "separation = 2.0\nsheet = \"tethered\"\nlame_mu = 5.0\nlame_lambda = 2.0\n\n[membrane.second]\nkappa = 3.0\ntension = 0.5\nlame_mu = 1.0\nlame_lambda = 0.0";
    for (m, label) in [(tethered, "tethered"), (unequal, "unequal sheets")] {
        let text = scene(m, ZIMM, 8.0, 0.5, 8000, 40);
        let secs = run(&text, &[]);
        for g in ["thickness", "centre"] {
            let s = section(&secs, g);
            let z = z_resolved(s, "S", "blocks");
            assert_consistent(&z, &format!("{label} {g} S"));
            assert_calibrated(&z, &format!("{label} {g} S"));
            let zr = z_resolved(s, "rate", "rate_blocks");
            assert_consistent(&zr, &format!("{label} {g} rates"));
        }
    }
}

/// Fluctuation–dissipation for the thickness mode of coupled unequal sheets with
/// in-plane elasticity: the step response (common random numbers) against
/// (C(0) - C(t))/kT.
#[test]
fn thickness_fdt() {
    let text = format!(
        "{}\n[observe.response]\nevery = 1\nmax_lag = 30\namplitude = 0.2\n",
        scene(
            "separation = 1.5\nsheet = \"fluid\"\nstretching = 20.0\n\n[membrane.second]\nkappa = 2.0\nfriction = 10.0",
            ZIMM,
            6.0,
            0.3,
            4000,
            20
        )
    );
    let secs = run(&text, &[]);
    let r = section(&secs, "response");
    let z =
        r.z.iter()
            .find(|(n, _)| n == "fdt")
            .map(|(_, z)| z.clone())
            .unwrap_or_else(|| {
                panic!(
                    "no fdt z-scores: {:?}",
                    r.z.iter().map(|x| &x.0).collect::<Vec<_>>()
                )
            });
    assert_consistent(&z, "thickness FDT");
}

/// The single-point thickness power spectrum and the flicker correlation length
/// in the squeeze-flow regime (impermeable, kd <= 0.22, tensionless: Gamma_t ~ q^6,
/// S_t ~ q^-4), against the exact expectation of the sampled periodogram; the
/// fitted exponent m of P ~ w^-m within 0.1 of Brochard–Lennon's 4/3.
#[test]
fn flicker_power_spectrum_four_thirds() {
    let text = format!(
        "{}\n[observe.flicker]\nevery = 1\nsegment = 128\n",
        scene("separation = 0.1", ZIMM, 64.0, 4e3, 10240, 10)
            .replace("n = 16", "n = 32")
            .replace("[observe.spectrum]\nevery = 1\n", "")
            .replace("[observe.correlation]\nevery = 1\nmax_lag = 10\n", "")
    );
    let secs = run(&text, &[]);
    let f = section(&secs, "flicker");
    for (name, label) in [("P", "P(w)"), ("xi", "xi(w)")] {
        let z = &f.z.iter().find(|(n, _)| n == name).unwrap().1;
        assert_consistent(z, label);
    }
    let (m, dm, mt) = (
        data(f, "exponent")[0],
        data(f, "exponent_err")[0],
        data(f, "exponent_fit_theory")[0],
    );
    eprintln!("P ~ w^-m: m = {m:.4} +- {dm:.4}, theory fit {mt:.4}");
    assert!((m - mt).abs() < 4.0 * dm);
    assert!((m - 4.0 / 3.0).abs() < 0.1, "{m}");
}

/// Checkpoints: the thickness/centre groups (spectrum and correlation at their own
/// cadences inside one observer) and the flicker segments survive repeated stops
/// at any thread count bit for bit. (Checked to fail when the flicker observer's
/// segment position is not saved.)
#[test]
fn two_sheet_checkpoint_resume_is_bit_identical() {
    use flicker::ensemble;
    let text = format!(
        "{}\n[observe.flicker]\nevery = 1\nsegment = 16\n",
        scene(
            "separation = 1.0\nsheet = \"tethered\"\nlame_mu = 2.0\nlame_lambda = 1.0\n\n[membrane.second]\nkappa = 2.0",
            ZIMM,
            8.0,
            0.2,
            1500,
            6
        )
        .replace("[observe.spectrum]\nevery = 1", "[observe.spectrum]\nevery = 3")
        .replace("[observe.correlation]\nevery = 1", "[observe.correlation]\nevery = 2")
        .replace("replicas = 2", "replicas = 4")
    );
    let p = plan(&text, &[]);
    let pb = indicatif::ProgressBar::hidden();
    let want = bits(
        &in_pool(2, || ensemble::run(&p, 0..4, &pb))
            .unwrap()
            .sections,
    );
    let d = std::env::temp_dir().join(format!("flicker-two-sheet-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let ckpt = d.join("c.checkpoint");
    let (got, sessions) = stopped_sessions(&p, 0..4, 4, 200, &ckpt);
    std::fs::remove_dir_all(&d).ok();
    assert_eq!(sessions, 5);
    let got = bits(&got.sections);
    assert!(
        got.iter().any(|(n, _)| n == "flicker/P") && got.iter().any(|(n, _)| n == "centre/rate")
    );
    assert_eq!(got, want);
}
