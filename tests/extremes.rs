//! Extreme parameters: finite and correct (checked against theory), or refused.

mod common;
use common::*;

fn static_scene(n: usize, kappa: f64, tension: f64, bins: &str, samples: u64) -> String {
    let obs = format!("[observe.spectrum]\nevery = 1\nbins = {bins}\n");
    helfrich(
        n,
        n as f64,
        kappa,
        tension,
        "kinetics = \"zimm\"\nviscosity = 1.0\ndt = 0.01",
        &format!("steps = {samples}\nreplicas = 2\nseed = 5"),
        &obs,
    )
}

fn check_spectrum(text: &str, label: &str) {
    let secs = run(text, &[]);
    let s = section(&secs, "spectrum");
    assert!(
        data(s, "S").iter().all(|x| x.is_finite() && *x > 0.0),
        "{label}: non-finite spectrum"
    );
    assert_consistent(
        &zscores(data(s, "S"), data(s, "S_err"), data(s, "S_theory")),
        label,
    );
}

#[test]
fn tiny_and_huge_bending_rigidity() {
    check_spectrum(
        &static_scene(16, 1e-4, 0.0, "\"distinct\"", 400),
        "kappa = 1e-4",
    );
    check_spectrum(
        &static_scene(16, 1e6, 0.0, "\"distinct\"", 400),
        "kappa = 1e6",
    );
}

#[test]
fn huge_tension() {
    check_spectrum(
        &static_scene(16, 1.0, 1e8, "\"distinct\"", 400),
        "tension = 1e8",
    );
}

#[test]
fn smallest_grid() {
    // n = 4: 7 packed modes (4 complex, 3 real), 4 distinct |q|.
    check_spectrum(&static_scene(4, 1.0, 0.0, "\"distinct\"", 4000), "n = 4");
}

#[test]
fn large_grid_1024() {
    check_spectrum(
        &static_scene(1024, 1.0, 0.0, "64", 30),
        "n = 1024, 64 shells",
    );
}

#[test]
fn non_power_of_two_grid() {
    check_spectrum(&static_scene(18, 1.0, 0.3, "\"distinct\"", 400), "n = 18");
}

#[test]
fn huge_dt_with_the_exact_integrator() {
    // dt = 1e6 slowest relaxation times: every observation is effectively independent,
    // the spectrum stays exact and every correlation bin is unresolved, not wrong.
    let probe = plan(&static_scene(16, 1.0, 0.0, "\"distinct\"", 10), &[]);
    let dt = 1e6 / probe.slowest.0;
    let obs = "[observe.spectrum]\nevery = 1\n\n[observe.correlation]\nevery = 1\nmax_lag = 5\n";
    let text = helfrich(
        16,
        16.0,
        1.0,
        0.0,
        &format!("kinetics = \"zimm\"\nviscosity = 1.0\ndt = {dt:e}"),
        "steps = 800\nreplicas = 2\nseed = 8",
        obs,
    );
    let secs = run(&text, &[]);
    let s = section(&secs, "spectrum");
    assert_consistent(
        &zscores(data(s, "S"), data(s, "S_err"), data(s, "S_theory")),
        "huge dt",
    );
    let c = section(&secs, "correlation");
    assert!(
        data(c, "rate").iter().all(|r| r.is_nan()),
        "rates beyond one lag must be reported unresolved"
    );
}

#[test]
fn tiny_dt_with_the_exact_integrator_is_finite() {
    // dt = 1e-9 of the slowest relaxation time: nothing moves, everything finite.
    let probe = plan(&static_scene(8, 1.0, 0.0, "\"distinct\"", 10), &[]);
    let dt = 1e-9 / probe.stiffest.0;
    let obs = "[observe.spectrum]\nevery = 1\n\n[observe.correlation]\nevery = 1\nmax_lag = 5\n";
    let text = helfrich(
        8,
        8.0,
        1.0,
        0.0,
        &format!("kinetics = \"zimm\"\nviscosity = 1.0\ndt = {dt:e}"),
        "steps = 200\nreplicas = 40\nseed = 8",
        obs,
    );
    let secs = run(&text, &[]);
    let c = section(&secs, "correlation");
    assert!(data(c, "C").iter().all(|x| x.is_finite()));
    // Each replica is one block (an independent equilibrium start): the rates are
    // noise-dominated but their error bars say so.
    assert_consistent(
        &zscores(data(c, "rate"), data(c, "rate_err"), data(c, "rate_theory")),
        "tiny dt rates",
    );
    let s = section(&secs, "spectrum");
    assert_consistent(
        &zscores(data(s, "S"), data(s, "S_err"), data(s, "S_theory")),
        "tiny dt spectrum",
    );
}
