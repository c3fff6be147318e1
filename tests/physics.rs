//! Statistical tests of the Helfrich engine against closed forms (PHYSICS.md §2, 4, 7).
//! Fixed seeds; every verdict is a chi-square of z-scores built from the run's own
//! error bars. Each family of tests also shows that a deliberate error (wrong
//! kinetic coefficient, wrong noise amplitude, unbiased theory for a biased
//! scheme) is rejected by the same criterion.

use crate::common::*;
use flicker::integrate::explicit::{Scheme, variance_ratio};

const OBS: &str =
    "[observe.spectrum]\nevery = 2\n\n[observe.correlation]\nevery = 2\nmax_lag = 30\n";

fn zimm(eta: f64, dt: f64) -> String {
    format!("kinetics = \"zimm\"\nviscosity = {eta:e}\nintegrator = \"exact\"\ndt = {dt:e}")
}
fn rouse(zeta: f64, dt: f64) -> String {
    format!("kinetics = \"rouse\"\nfriction = {zeta:e}\nintegrator = \"exact\"\ndt = {dt:e}")
}

/// Spectrum and rate z-scores of a run.
fn spectrum_z(secs: &[flicker::observe::Section]) -> Vec<f64> {
    let s = section(secs, "spectrum");
    zscores(data(s, "S"), data(s, "S_err"), data(s, "S_theory"))
}
fn fit_lags(c: &flicker::observe::Section) -> Vec<u64> {
    match c
        .datasets
        .iter()
        .find(|(n, _)| n == "fit_lags")
        .map(|(_, d)| d)
    {
        Some(flicker::observe::Data::U64(v)) => v.clone(),
        _ => panic!("no fit_lags"),
    }
}
fn rate_z(secs: &[flicker::observe::Section]) -> Vec<f64> {
    let c = section(secs, "correlation");
    zscores(data(c, "rate"), data(c, "rate_err"), data(c, "rate_theory"))
}

// Scenes: n = 16, L = 16. Time step and lag chosen so the slowest mode relaxes
// within a few hundred lags and a good share of the bins is resolved.
fn zimm_scene(tension: f64) -> String {
    helfrich(
        16,
        16.0,
        1.0,
        tension,
        &zimm(1.0, 0.05),
        "steps = 40000\nreplicas = 4\nseed = 101",
        OBS,
    )
}
fn rouse_scene(tension: f64) -> String {
    helfrich(
        16,
        16.0,
        1.0,
        tension,
        &rouse(1.0, 0.2),
        "steps = 40000\nreplicas = 4\nseed = 202",
        OBS,
    )
}
fn crossover_scene() -> String {
    let d = "kinetics = \"rouse+zimm\"\nviscosity = 1.0\nfriction = 2.0\nintegrator = \"exact\"\ndt = 0.1";
    helfrich(
        16,
        16.0,
        1.0,
        0.0,
        d,
        "steps = 40000\nreplicas = 4\nseed = 303",
        OBS,
    )
}

#[test]
fn spectrum_matches_theory_zimm_and_rouse_with_and_without_tension() {
    let mut all = Vec::new();
    for (label, text) in [
        ("zimm, tensionless", zimm_scene(0.0)),
        ("zimm, tension 0.5", zimm_scene(0.5)),
        ("rouse, tensionless", rouse_scene(0.0)),
        ("rouse, tension 0.5", rouse_scene(0.5)),
    ] {
        let z = spectrum_z(&run(&text, &[]));
        assert_consistent(&z, &format!("S(q) {label}"));
        all.extend(z);
    }
    // Calibrated error bars: the spread of z over all bins is about one.
    assert_calibrated(&all, "S(q), all scenes");
}

#[test]
fn relaxation_rates_match_theory_rouse_zimm_crossover() {
    let mut all = Vec::new();
    for (label, text) in [
        ("zimm", zimm_scene(0.0)),
        ("rouse", rouse_scene(0.0)),
        ("rouse+zimm", crossover_scene()),
        ("zimm, tension", zimm_scene(0.5)),
    ] {
        let secs = run(&text, &[]);
        let z = rate_z(&secs);
        assert_consistent(&z, &format!("rates {label}"));
        // C(q,t) itself, one lag per bin (lags of one bin are strongly correlated,
        // so a pointwise chi-square over all lags would not be chi-square distributed):
        // the middle of each bin's fit window.
        let c = section(&secs, "correlation");
        let nl = data(c, "t").len();
        let lags = fit_lags(c);
        let (cm, ce, ct) = (data(c, "C"), data(c, "C_err"), data(c, "C_theory"));
        let zc: Vec<f64> = lags
            .iter()
            .enumerate()
            .filter(|(_, w)| **w > 0)
            .map(|(b, w)| {
                let i = b * nl + (*w as usize).div_ceil(2);
                (cm[i] - ct[i]) / ce[i]
            })
            .collect();
        assert_consistent(&zc, &format!("C(q, t_mid) {label}"));
        all.extend(z);
    }
    assert_calibrated(&all, "rates, all scenes");
}

#[test]
fn rate_theory_is_lambda_times_energy() {
    // Distinct bins hold one |q|: the fitted theory rate must be Lambda(q) E(q) exactly.
    let secs = theory(&crossover_scene(), &[]);
    let c = section(&secs, "correlation");
    for (q, r) in data(c, "q").iter().zip(data(c, "rate_theory")) {
        if r.is_finite() {
            let lam = 0.5 + 1.0 / (4.0 * q);
            let want = lam * q.powi(4);
            assert!((r / want - 1.0).abs() < 1e-9, "q = {q}: {r} vs {want}");
        }
    }
}

#[test]
fn wrong_kinetic_coefficient_is_detected() {
    // Simulate with the scene's coefficient, compare with the theory of a wrong one.
    for (scene, wrong, label) in [
        (
            rouse_scene(0.0),
            "dynamics.friction=1.25",
            "rates vs a 25% wrong friction",
        ),
        (
            zimm_scene(0.0),
            "dynamics.viscosity=1.2",
            "rates vs a 20% wrong viscosity",
        ),
    ] {
        let measured = run(&scene, &[]);
        let th = theory(&scene, &[wrong]);
        let c = section(&measured, "correlation");
        let z = zscores(
            data(c, "rate"),
            data(c, "rate_err"),
            data(section(&th, "correlation"), "rate_theory"),
        );
        assert_inconsistent(&z, label);
    }
}

#[test]
fn wrong_noise_amplitude_is_detected() {
    // kT sets the noise amplitude: simulate with kT = 1.05 (noise 2.5% too strong)
    // and judge against the kT = 1 theory.
    let measured = run(&zimm_scene(0.0), &["membrane.kT=1.05"]);
    let s = section(&measured, "spectrum");
    let truth = run(&zimm_scene(0.0), &[]);
    let z = zscores(
        data(s, "S"),
        data(s, "S_err"),
        data(section(&truth, "spectrum"), "S_theory"),
    );
    assert_inconsistent(&z, "S(q) with 5% too much noise power");
}

/// Static spectrum of an explicit scheme vs its closed-form stationary bias.
/// Tension-dominated Zimm scene: rates ~ sigma q/(4 eta) span only a factor ~11,
/// so the slowest mode decorrelates in a few hundred steps.
fn explicit_bias(scheme: &str, x_max: f64, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let (n, l, kappa, sigma, eta) = (8usize, 8.0, 1e-3, 1.0, 1.0);
    let probe = helfrich(
        n,
        l,
        kappa,
        sigma,
        &zimm(eta, 1.0),
        "steps = 10",
        "[observe.spectrum]\nevery = 1",
    );
    let p = plan(&probe, &[]);
    let dt = x_max / p.stiffest.0;
    let dynamics =
        format!("kinetics = \"zimm\"\nviscosity = {eta:e}\nintegrator = \"{scheme}\"\ndt = {dt:e}");
    let run_s = format!("steps = 400000\nequilibration = 20000\nreplicas = 2\nseed = {seed}");
    let text = helfrich(
        n,
        l,
        kappa,
        sigma,
        &dynamics,
        &run_s,
        "[observe.spectrum]\nevery = 4",
    );
    let p = plan(&text, &[]);
    let secs = run_plan(&p);
    let s = section(&secs, "spectrum");
    let sch = if scheme == "heun" {
        Scheme::Heun
    } else {
        Scheme::EulerMaruyama
    };
    let q = data(s, "q");
    let biased: Vec<f64> = q
        .iter()
        .zip(data(s, "S_theory"))
        .map(|(q, st)| {
            let rate = (sigma * q * q + kappa * q.powi(4)) / (4.0 * eta * q);
            st * variance_ratio(sch, rate * dt)
        })
        .collect();
    let z_biased = zscores(data(s, "S"), data(s, "S_err"), &biased);
    let z_exact = zscores(data(s, "S"), data(s, "S_err"), data(s, "S_theory"));
    (z_biased, z_exact)
}

#[test]
fn euler_maruyama_has_its_closed_form_bias() {
    for (x, seed) in [(0.5, 11), (1.5, 12)] {
        let (zb, ze) = explicit_bias("euler-maruyama", x, seed);
        assert_consistent(&zb, &format!("EM rate*dt = {x} vs 1/(1 - x/2)"));
        assert_inconsistent(&ze, &format!("EM rate*dt = {x} vs the unbiased spectrum"));
    }
}

#[test]
fn heun_has_its_closed_form_bias() {
    for (x, seed) in [(0.5, 21), (1.5, 22)] {
        let (zb, ze) = explicit_bias("heun", x, seed);
        assert_consistent(&zb, &format!("Heun rate*dt = {x} vs (2-x)/(2-x+x^2/2)"));
        assert_inconsistent(&ze, &format!("Heun rate*dt = {x} vs the unbiased spectrum"));
    }
}
