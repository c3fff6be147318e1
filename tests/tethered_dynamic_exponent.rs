//! The dynamic exponent of the tethered sheet's height modes
//! (`observe.correlation.statics`, docs/tethered.md, "Dynamic exponent"): the
//! per-bin relaxation rates of C(q,t) fitted over the first-cumulant windows of an
//! independent statics run, rate ~ q^z, in the harmonic limit (kT = 1e-4), where
//! z = 3 (Zimm) and 4 (Rouse) exactly and every bin's rate is Lambda kT/S; the
//! phonons' (`observe.correlation.phonons`) likewise with z = 1 and 2.

use crate::common::*;
use flicker::observe::Section;
use std::process::Command;

const SHEET: &str = "[membrane]\nmodel = \"tethered\"\nkappa = 1.0\nlame_mu = 1.0\nlame_lambda = 1.0\nkT = 1e-4\n\n[box]\nn = 16\nlength = 16.0\n\n";

/// HMC statics of the sheet (harmonic limit: S = kT/(kappa q^4) within errors).
fn statics() -> String {
    format!(
        "{SHEET}[dynamics]\nkinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"hmc\"\ndt = 0.3\n\n[run]\nsteps = 4000\nequilibration = 100\nreplicas = 4\nseed = 31\n\n[observe.spectrum]\nevery = 1\nbins = \"distinct\"\n"
    )
}

/// Run the statics scene `text` through the binary into `dir`; its file.
fn run_statics(dir: &std::path::Path, text: &str) -> std::path::PathBuf {
    let toml = dir.join("statics.toml");
    let h5 = dir.join("statics.h5");
    std::fs::write(&toml, text).unwrap();
    let out = Command::new(BIN)
        .args(["run", toml.to_str().unwrap(), "--quiet", "--force", "--out"])
        .arg(&h5)
        .output()
        .unwrap();
    assert!(out.status.success(), "statics run: {out:?}");
    h5
}

/// etd2 dynamics, lag 0.5 up to t = 150 (2/Gamma_1 of the slowest fitted bin);
/// the exponent fitted over 0.39 <= |q| <= 1.6 (rates 1/67 .. 1 for Zimm).
fn dynamics(kinetics: &str, statics: &str) -> String {
    format!(
        "{SHEET}[dynamics]\n{kinetics}\nintegrator = \"etd2\"\ndt = 0.1\n\n[run]\nsteps = 24000\nequilibration = 2000\nreplicas = 8\nseed = 32\n\n[observe.correlation]\nevery = 5\nmax_lag = 300\nstatics = {statics:?}\nz_q_min = 0.39\nz_q_max = 1.6\n"
    )
}

fn one(x: &[f64]) -> f64 {
    assert_eq!(x.len(), 1);
    x[0]
}

/// (z, its error, the prediction's z) of a correlation section.
fn exponents(s: &Section) -> (f64, f64, f64) {
    (
        one(data(s, "dynamic_exponent")),
        one(data(s, "dynamic_exponent_err")),
        one(data(s, "dynamic_exponent_prediction")),
    )
}

/// z-scores of the rates of the bins the exponent fit used against `k` times
/// their first-cumulant rates Lambda kT/S.
fn rates_against_prediction(s: &Section, k: f64) -> Vec<f64> {
    let (lo, hi) = (
        one(data(s, "dynamic_exponent_q_min")),
        one(data(s, "dynamic_exponent_q_max")),
    );
    let (q, rate, err, pred) = (
        data(s, "q"),
        data(s, "rate"),
        data(s, "rate_err"),
        data(s, "rate_prediction"),
    );
    let used: Vec<usize> = (0..q.len())
        .filter(|&b| q[b] >= lo && q[b] <= hi && rate[b].is_finite())
        .collect();
    let pick = |v: &[f64], k: f64| -> Vec<f64> { used.iter().map(|&b| k * v[b]).collect() };
    zscores(&pick(rate, 1.0), &pick(err, 1.0), &pick(pred, k))
}

/// Pass: the prediction's z (from the statics run's S) equals the closed form within 4 of
/// its propagated errors, the fitted z the prediction's within 4 errors,
/// and each bin's rate its first-cumulant rate (chi-square of the z-scores over the
/// fitted bins). Must fail, and do: each run's z against the other kinetics' value
/// (z = 4 for the Zimm run, 3 for the Rouse run), and the Zimm run's rates against
/// a prediction with the viscosity 20 % high.
#[test]
fn harmonic_dynamic_exponent_is_three_for_zimm_and_four_for_rouse() {
    let dir = std::env::temp_dir().join(format!("flicker-tdynz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let st = run_statics(&dir, &statics());
    let st = st.to_str().unwrap();
    for (kin, expect, other) in [
        ("kinetics = \"zimm\"\nviscosity = 1.0", 3.0, 4.0),
        ("kinetics = \"rouse\"\nfriction = 1.0", 4.0, 3.0),
    ] {
        let secs = run(&dynamics(kin, st), &[]);
        let s = section(&secs, "correlation");
        let (z, ze, zp) = exponents(s);
        let zpe = one(data(s, "dynamic_exponent_prediction_err"));
        let (lo, hi) = (
            one(data(s, "dynamic_exponent_q_min")),
            one(data(s, "dynamic_exponent_q_max")),
        );
        eprintln!(
            "{kin:?}: z = {z:.4} +- {ze:.4}, prediction {zp:.4} +- {zpe:.4}, closed form {expect}; chi^2 {:.1}, |q| in [{lo:.3}, {hi:.3}]",
            one(data(s, "dynamic_exponent_chi2"))
        );
        // The statics run's errors of S, propagated: its z is the closed form's.
        assert!(
            ((zp - expect) / zpe).abs() < 4.0,
            "prediction z = {zp} +- {zpe} against the harmonic {expect}"
        );
        assert!(
            ((zp - expect - 0.1) / zpe).abs() > 4.0,
            "must fail: prediction z = {zp} +- {zpe} not distinguished from {expect} + 0.1"
        );
        assert!(
            ((z - zp) / ze).abs() < 4.0,
            "z = {z} +- {ze} against the prediction {zp}"
        );
        assert!(
            ((z - other) / ze).abs() > 4.0,
            "must fail: z = {z} +- {ze} not distinguished from {other}"
        );
        let zs = rates_against_prediction(s, 1.0);
        assert_consistent(&zs, &format!("{kin:?}: rates against Lambda kT/S"));
        if expect == 3.0 {
            // Viscosity 20 % high: every Zimm rate 1/1.2 of the prediction.
            let zs = rates_against_prediction(s, 1.0 / 1.2);
            assert_inconsistent(&zs, "Zimm rates against a viscosity 20 % high");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// z-scores of `rate` (with `err`) against `reference` over the bins the
/// exponent fit used.
fn rates_against(s: &Section, rate: &str, err: &str, reference: &str) -> Vec<f64> {
    let (lo, hi) = (
        one(data(s, "dynamic_exponent_q_min")),
        one(data(s, "dynamic_exponent_q_max")),
    );
    let q = data(s, "q");
    let used: Vec<usize> = (0..q.len()).filter(|&b| q[b] >= lo && q[b] <= hi).collect();
    let pick = |name: &str| -> Vec<f64> { used.iter().map(|&b| data(s, name)[b]).collect() };
    zscores(&pick(rate), &pick(err), &pick(reference))
}

/// The linear twin (`observe.correlation.twin`) in the harmonic limit, Rouse
/// etd2 as in `dynamics`: the full model (h, u_L, u_T stepped, so the twin
/// skips the phonons' normals of every step) and the phonons integrated out
/// (h alone). The twin runs at Lambda kT/S of the statics run, off the true
/// rate by that run's error; its control variate has the mean of C whatever
/// its rate. Pass: the rates chi-square consistent with the closed form's fit
/// (`rate_theory`) over the exponent's bins, the plain fit's rates too, and
/// the median variance gain (rate_plain_err/rate_err)^2 above 10. Must fail,
/// and do: the same rates against the statics run's first-cumulant rates
/// (`rate_prediction`, S off by its errors), which a twin that returned its
/// own rate would match.
#[test]
fn harmonic_twin_rates_are_the_closed_forms_with_smaller_errors() {
    let dir = std::env::temp_dir().join(format!("flicker-ttwin-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let st = run_statics(&dir, &statics());
    let st = st.to_str().unwrap();
    for phonons in ["explicit", "integrated"] {
        let text = dynamics("kinetics = \"rouse\"\nfriction = 1.0", st).replace(
            "integrator = \"etd2\"",
            &format!("integrator = \"etd2\"\nphonons = \"{phonons}\""),
        ) + "twin = true\n";
        let secs = run(&text, &[]);
        let s = section(&secs, "correlation");
        let label = format!("twin, phonons {phonons}");
        assert_consistent(
            &rates_against(s, "rate", "rate_err", "rate_theory"),
            &format!("{label}: rates against the closed form"),
        );
        assert_consistent(
            &rates_against(s, "rate_plain", "rate_plain_err", "rate_theory"),
            &format!("{label}: plain rates against the closed form"),
        );
        let (lo, hi) = (
            one(data(s, "dynamic_exponent_q_min")),
            one(data(s, "dynamic_exponent_q_max")),
        );
        let (q, err, plain) = (data(s, "q"), data(s, "rate_err"), data(s, "rate_plain_err"));
        let mut gain: Vec<f64> = (0..q.len())
            .filter(|&b| q[b] >= lo && q[b] <= hi)
            .map(|b| (plain[b] / err[b]).powi(2))
            .filter(|g| g.is_finite())
            .collect();
        gain.sort_by(f64::total_cmp);
        let median = gain[gain.len() / 2];
        eprintln!(
            "{label}: variance gain median {median:.1} over {} bins",
            gain.len()
        );
        assert!(median > 10.0, "{label}: variance gain {median}");
        assert_inconsistent(
            &rates_against(s, "rate", "rate_err", "rate_prediction"),
            &format!("{label}: rates against the statics run's own Lambda kT/S"),
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Phonon dynamics (`observe.correlation.phonons`): lags of 0.2 up to t = 12,
/// the phonons' first-cumulant windows (Gamma_1 t <= 2) fit from |q| ~ 0.55 up.
fn phonon_dynamics(kinetics: &str, statics: &str) -> String {
    format!(
        "{SHEET}[dynamics]\n{kinetics}\nintegrator = \"etd2\"\ndt = 0.1\n\n[run]\nsteps = 12000\nequilibration = 2000\nreplicas = 8\nseed = 33\n\n[observe.correlation]\nevery = 2\nmax_lag = 60\nstatics = {statics:?}\nz_q_min = 0.39\nz_q_max = 1.6\nphonons = true\n"
    )
}

/// The phonons' dynamic exponent in the harmonic limit: z = 2 - y (Zimm 1,
/// Rouse 2) for u_L and u_T, with Lambda_L = 1/(4 eta q), Lambda_T = 1/(2 eta q)
/// (Zimm) and the Rouse run's `friction_inplane = 2` (half the height's mobility).
/// Pass: z within 4 errors of the prediction's, the prediction's within 0.05 of
/// 2 - y, every fitted bin's rate chi-square consistent with Lambda kT/S, and the
/// statics spectrum's w (S_u ~ q^-(2+w)) zero within 4 errors. Must fail, and do:
/// z against the other kinetics' value, the Zimm u_T rates against the
/// longitudinal mobility 1/(4 eta q), the Rouse rates against the height's friction.
#[test]
fn harmonic_phonon_exponent_is_one_for_zimm_and_two_for_rouse() {
    let dir = std::env::temp_dir().join(format!("flicker-tdynzu-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let st = run_statics(&dir, &statics());
    let st = st.to_str().unwrap();
    for (kin, expect, other) in [
        ("kinetics = \"zimm\"\nviscosity = 1.0", 1.0, 2.0),
        (
            "kinetics = \"rouse\"\nfriction = 1.0\nfriction_inplane = 2.0",
            2.0,
            1.0,
        ),
    ] {
        let secs = run(&phonon_dynamics(kin, st), &[]);
        for field in ["phonon_L", "phonon_T"] {
            let s = section(&secs, &format!("correlation/{field}"));
            let (z, ze, zp) = exponents(s);
            let (w, we) = (one(data(s, "w_statics")), one(data(s, "w_statics_err")));
            eprintln!(
                "{kin:?} {field}: z = {z:.4} +- {ze:.4}, prediction {zp:.4}, closed form {expect}; chi^2 {:.1}; w = {w:.4} +- {we:.4}",
                one(data(s, "dynamic_exponent_chi2"))
            );
            assert!((zp - expect).abs() < 0.05, "{field}: prediction z = {zp}");
            assert!(
                ((z - zp) / ze).abs() < 4.0,
                "{field}: z = {z} +- {ze} against {zp}"
            );
            assert!(
                ((z - other) / ze).abs() > 4.0,
                "must fail: {field} z = {z} +- {ze} not distinguished from {other}"
            );
            assert!((w / we).abs() < 4.0, "{field}: harmonic w = {w} +- {we}");
            let zs = rates_against_prediction(s, 1.0);
            assert_consistent(&zs, &format!("{kin:?} {field}: rates against Lambda kT/S"));
            let wrong = match (expect == 1.0, field) {
                // Zimm u_T with the longitudinal 1/(4 eta q): half the rate.
                (true, "phonon_T") => Some((0.5, "Zimm u_T rates with 1/(4 eta q)")),
                // Rouse phonons with the height's friction 1: twice the rate.
                (false, _) => Some((2.0, "Rouse phonon rates with the height's friction")),
                _ => None,
            };
            if let Some((k, what)) = wrong {
                assert_inconsistent(&rates_against_prediction(s, k), what);
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The anomalous 32^2 sheet (configs/tethered-anomalous-*.toml): an HMC statics
/// run for eta_b and Gamma_1, then 8 replicas x t = 2000 of etd2 from a presampled
/// start. `dynamics` is the [dynamics] body before the integrator; `lags` the
/// correlation cadence and length. Zimm: lags of 1 up to t = 200 cover the q_min
/// bin's window. Ignored by default (about 300 s CPU). Run with
/// `cargo test --test suite tethered_dynamic_exponent:: -- --ignored --nocapture`.
fn anomalous_dynamics_with(
    dynamics: &str,
    dt: f64,
    steps: u64,
    lags: (u64, u64),
    seed: u64,
    statics: &str,
) -> String {
    format!(
        "{}[dynamics]\n{dynamics}\nintegrator = \"etd2\"\ndt = {dt}\n\n[run]\nsteps = {steps}\nequilibration = 100\npresample = 200\npresample_dt = 0.1\npresample_steps = 15\nreplicas = 8\nseed = {seed}\n\n[observe.correlation]\nevery = {}\nmax_lag = {}\nstatics = {statics:?}\nz_q_min = 0.19\nz_q_max = 0.89\n",
        crate::tethered_anomalous_dynamics::SHEET,
        lags.0,
        lags.1
    )
}

fn anomalous_dynamics(statics: &str) -> String {
    anomalous_dynamics_with(
        "kinetics = \"zimm\"\nviscosity = 1.0",
        0.02,
        100000,
        (50, 200),
        77,
        statics,
    )
}

/// z within 4 errors of the first cumulant's and alpha = (2 - eta_b)/z within 4 errors
/// of Frey–Nelson's at the run's own eta_b; must fail: z against the harmonic value
/// `z_harmonic`, alpha against `alpha_harmonic`.
fn assert_frey_nelson_alpha(label: &str, s: &Section, z_harmonic: f64, alpha_harmonic: f64) {
    let (z, ze, zp) = exponents(s);
    let (a, ae) = (
        one(data(s, "alpha_scaling")),
        one(data(s, "alpha_scaling_err")),
    );
    let fnl = data(s, "alpha_frey_nelson");
    eprintln!(
        "{label}: z = {z:.4} +- {ze:.4} (prediction {zp:.4}); alpha = {a:.4} +- {ae:.4}, Frey–Nelson {:.4} at this eta_b, {:.4} at 0.821",
        fnl[0], fnl[1]
    );
    assert!(
        ((z - zp) / ze).abs() < 4.0,
        "{label}: z against the first cumulant's"
    );
    assert!(
        ((a - fnl[0]) / ae).abs() < 4.0,
        "{label}: alpha against Frey–Nelson"
    );
    assert!(
        ((z - z_harmonic) / ze).abs() > 4.0,
        "{label}: must fail: z against harmonic {z_harmonic}"
    );
    assert!(
        ((a - alpha_harmonic) / ae).abs() > 4.0,
        "{label}: must fail: alpha against harmonic {alpha_harmonic}"
    );
}

/// Pass: alpha = (2 - eta_b)/z within 4 errors of Frey–Nelson's (2 - eta_b)/(3 - eta_b)
/// at the run's own eta_b, z within 4 errors of the first cumulant's, and no bin's
/// rate above its Gamma_1 by more than 4 errors (Jensen). Must fail, and does: z
/// against the harmonic Zimm value 3 and alpha against the harmonic 2/3.
#[test]
#[ignore]
fn anomalous_dynamic_exponent_gives_frey_nelson_alpha() {
    let dir = std::env::temp_dir().join(format!("flicker-tdynza-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let h5 = run_statics(&dir, &crate::tethered_anomalous_dynamics::statics_scene());
    let secs = run(&anomalous_dynamics(h5.to_str().unwrap()), &[]);
    let s = section(&secs, "correlation");
    assert_frey_nelson_alpha("Zimm", s, 3.0, 2.0 / 3.0);
    let (rate, err, pred) = (
        data(s, "rate"),
        data(s, "rate_err"),
        data(s, "rate_prediction"),
    );
    let q = data(s, "q");
    for b in 0..q.len() {
        if q[b] >= 0.19 && q[b] <= 0.89 && rate[b].is_finite() {
            assert!(
                rate[b] < pred[b] + 4.0 * err[b],
                "q = {}: rate {} +- {} above Gamma_1 = {}",
                q[b],
                rate[b],
                err[b],
                pred[b]
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Rouse kinetics with adiabatic phonons (`dynamics.phonons = "integrated"`, docs/tethered.md,
/// "Dynamic exponent"): the same 32^2 sheet, dt = 0.005, lags of 0.5 up to t = 180 (the
/// q_min bin's window does not fit; 11 bins from |q| = 0.28 do). With explicit phonons
/// (friction_inplane = friction) z is 0.06-0.08 below 4 - eta_b in every box; with the phonons
/// relaxing instantly it is Frey–Nelson's in this box (at 64^2 it is 0.03 above: README). Pass: alpha = (2 - eta_b)/z within 4 errors of
/// (2 - eta_b)/(4 - eta_b) at the run's own eta_b, z within 4 errors of the first cumulant's.
/// Must fail, and does: z against the harmonic Rouse 4, alpha against the harmonic 1/2.
/// Ignored (about 650 s CPU with the statics).
#[test]
#[ignore]
fn anomalous_rouse_alpha_with_adiabatic_phonons_is_frey_nelsons() {
    let dir = std::env::temp_dir().join(format!("flicker-tdynra-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let h5 = run_statics(&dir, &crate::tethered_anomalous_dynamics::statics_scene());
    let text = anomalous_dynamics_with(
        "kinetics = \"rouse\"\nfriction = 1.0\nphonons = \"integrated\"",
        0.005,
        400000,
        (100, 360),
        78,
        h5.to_str().unwrap(),
    );
    let secs = run(&text, &[]);
    assert_frey_nelson_alpha(
        "Rouse, adiabatic phonons",
        section(&secs, "correlation"),
        4.0,
        0.5,
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The anomalous 32^2 Zimm sheet's phonons (docs/tethered.md, "In the plane"):
/// its own HMC statics, then 8 replicas x t = 2000 of etd2 from a presampled
/// start, lags of 0.1 up to t = 4 (the phonons' first-cumulant windows).
/// Ignored by default (about 300 s CPU with the statics). Run with
/// `cargo test --test suite tethered_dynamic_exponent:: -- --ignored --nocapture`.
fn anomalous_phonon_dynamics(statics: &str) -> String {
    format!(
        "{}[dynamics]\nkinetics = \"zimm\"\nviscosity = 1.0\nintegrator = \"etd2\"\ndt = 0.02\n\n[run]\nsteps = 100000\nequilibration = 100\npresample = 200\npresample_dt = 0.1\npresample_steps = 15\nreplicas = 8\nseed = 81\n\n[observe.correlation]\nevery = 5\nmax_lag = 40\nstatics = {statics:?}\nz_q_min = 0.19\nz_q_max = 0.89\nphonons = true\n",
        crate::tethered_anomalous_dynamics::SHEET
    )
}

/// What must hold for the nonlinear phonon dynamics whatever the box: no fitted
/// rate above its first cumulant Lambda_u kT/S_u by more than 4 errors (Jensen:
/// a reversible overdamped mode's C/S is a mixture of exponentials of mean
/// rate Gamma_1) and the statics spectrum softened (w > 0 by 4 errors; harmonic
/// w = 0). Not asserted: z_u against the harmonic 1 (u_L's 1.15 +- 0.06 at 32^2,
/// its error scaled by chi^2/dof ~ 20, is only 2.4 errors away). Must fail, and
/// does: the same bound at 0.3 Gamma_1.
#[test]
#[ignore]
fn anomalous_phonon_rates_obey_the_first_cumulant_bound() {
    let dir = std::env::temp_dir().join(format!("flicker-tdynzua-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let h5 = run_statics(&dir, &crate::tethered_anomalous_dynamics::statics_scene());
    let secs = run(&anomalous_phonon_dynamics(h5.to_str().unwrap()), &[]);
    for field in ["phonon_L", "phonon_T"] {
        let s = section(&secs, &format!("correlation/{field}"));
        let (z, ze, zp) = exponents(s);
        let (w, we) = (one(data(s, "w_statics")), one(data(s, "w_statics_err")));
        let (b, be) = (
            one(data(s, "beta_scaling")),
            one(data(s, "beta_scaling_err")),
        );
        eprintln!(
            "{field}: z_u = {z:.4} +- {ze:.4} (first cumulant {zp:.4}), w = {w:.4} +- {we:.4}, beta = {b:.4} +- {be:.4}, Frey–Nelson {:?}",
            data(s, "beta_frey_nelson")
        );
        assert!(w > 4.0 * we, "{field}: w = {w} +- {we} not softened");
        // Jensen: rate <= Gamma_1 within 4 errors in every fitted bin.
        let over = |k: f64| -> Vec<f64> {
            rates_against_prediction(s, k)
                .into_iter()
                .filter(|&z| z > 4.0)
                .collect()
        };
        assert!(
            over(1.0).is_empty(),
            "{field}: rates above Gamma_1: {:?}",
            over(1.0)
        );
        assert!(
            !over(0.3).is_empty(),
            "must fail: {field} rates all below 0.3 Gamma_1"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
