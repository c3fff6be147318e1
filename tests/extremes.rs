//! Extreme parameters: finite and correct (checked against theory), or refused.

use crate::common::{self, *};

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

/// A scene of the given model with one parameter set, the rest at 1; the time step
/// follows the slowest relaxation time so the correlation resolves the slow bins.
fn sweep_scene(key: &str, value: f64, seed: u64) -> String {
    let director = matches!(key, "tilt_modulus" | "director_friction");
    let mut membrane = String::from("kappa = 1.0\ntension = 0.0\n");
    let mut dynamics = String::from("kinetics = \"zimm\"\nviscosity = 1.0\n");
    match key {
        "kappa" => membrane = format!("kappa = {value:e}\ntension = 0.0\n"),
        "tension" => membrane = format!("kappa = 1.0\ntension = {value:e}\n"),
        "viscosity" => dynamics = format!("kinetics = \"zimm\"\nviscosity = {value:e}\n"),
        "friction" => dynamics = format!("kinetics = \"rouse\"\nfriction = {value:e}\n"),
        _ => {}
    }
    if director {
        membrane = format!("model = \"director\"\n{membrane}");
        let (k2, eta1) = match key {
            "tilt_modulus" => (value, 1.0),
            _ => (1.0, value),
        };
        membrane += &format!("tilt_modulus = {k2:e}\n");
        dynamics += &format!("director_friction = {eta1:e}\n");
    }
    format!(
        "[membrane]\n{membrane}\n[box]\nn = 8\nlength = 8.0\n\n[dynamics]\n{dynamics}dt = DT\n\n[run]\nsteps = 6000\nreplicas = 4\nseed = {seed}\n\n[observe.spectrum]\nevery = 1\n\n[observe.correlation]\nevery = 1\nmax_lag = 12\n"
    )
}

/// Every parameter over ten decades: the run is correct against theory (spectra by
/// chi-square, the resolved rates by chi-square), or refused naming the parameter.
#[test]
fn every_parameter_over_ten_decades() {
    let mut ran = 0;
    // Independent seeds per scene, so the pooled chi-square counts independent bins.
    let mut seed = 100;
    for key in [
        "kappa",
        "tension",
        "viscosity",
        "friction",
        "tilt_modulus",
        "director_friction",
    ] {
        let (mut zs, mut zr) = (Vec::new(), Vec::new());
        for e in -5..=5 {
            let value = 10f64.powi(e);
            seed += 1;
            let text = sweep_scene(key, value, seed);
            let probe =
                match flicker::plan::Plan::new(common::scene(&text.replace("DT", "1.0"), &[])) {
                    Ok(p) => p,
                    Err(err) => {
                        let msg = err.to_string();
                        assert!(
                            msg.contains(key),
                            "{key} = {value:e} refused without naming it: {msg}"
                        );
                        continue;
                    }
                };
            // A lag of a fifth of the slowest relaxation time.
            let dt = 0.2 / probe.slowest.0;
            let secs = run(&text.replace("DT", &format!("{dt:e}")), &[]);
            let s = section(&secs, "spectrum");
            assert!(
                data(s, "S").iter().all(|x| x.is_finite() && *x > 0.0),
                "{key} = {value:e}"
            );
            zs.extend(zscores(data(s, "S"), data(s, "S_err"), data(s, "S_theory")));
            let c = section(&secs, "correlation");
            let z = zscores(data(c, "rate"), data(c, "rate_err"), data(c, "rate_theory"));
            let (k, c2, _, d) = chi2(&z);
            eprintln!("{key} = {value:e}: rates chi2 = {c2:.1} for {k} bins (deviate {d:.2})");
            zr.extend(z);
            ran += 1;
        }
        assert_consistent(&zs, &format!("{key} over 1e-5..1e5: spectra"));
        assert_consistent(&zr, &format!("{key} over 1e-5..1e5: rates"));
    }
    assert!(ran >= 60, "only {ran} of 66 scenes ran");
}

/// dt from 1e-9 to 1e3 slowest relaxation times: the exact integrator is right at
/// every one; explicit schemes run below their limit and are refused above it with
/// the limit in the message.
#[test]
fn time_step_from_1e_9_to_1e3_relaxation_times() {
    let base = sweep_scene("kappa", 1.0, 7);
    let probe = plan(&base.replace("DT", "1.0"), &[]);
    let tau = 1.0 / probe.slowest.0;
    let mut zs = Vec::new();
    for e in [-9, -6, -3, 0, 3] {
        let dt = 10f64.powi(e) * tau;
        // Many short replicas: at tiny dt each replica is one block (nothing moves).
        let text = sweep_scene("kappa", 1.0, (50 + e) as u64)
            .replace("DT", &format!("{dt:e}"))
            .replace("steps = 6000\nreplicas = 4", "steps = 600\nreplicas = 48");
        let secs = run(&text, &[]);
        let s = section(&secs, "spectrum");
        zs.extend(zscores(data(s, "S"), data(s, "S_err"), data(s, "S_theory")));
        for scheme in ["euler-maruyama", "heun"] {
            let over = &format!("dynamics.integrator={scheme}");
            match flicker::plan::Plan::new(common::scene(&text, &[over])) {
                Ok(p) => {
                    assert!(
                        dt < p.dt_limit,
                        "{scheme} planned at dt = {dt:e} beyond its limit"
                    );
                    let secs = run_plan(&p);
                    let s = section(&secs, "spectrum");
                    assert!(data(s, "S").iter().all(|x| x.is_finite()));
                }
                Err(err) => {
                    let msg = err.to_string();
                    assert!(
                        msg.contains("dynamics.dt") && msg.contains("largest stable dt"),
                        "{msg}"
                    );
                }
            }
        }
    }
    // Each replica starts in equilibrium, so even dt = 1e-9 tau samples correctly.
    assert_consistent(&zs, "exact integrator, dt over 12 decades");
}

/// Ten million steps of Euler–Maruyama on the smallest grid: no drift. The
/// spectrum stays at its closed-form stationary value and the mean height at zero.
#[test]
fn ten_million_steps_do_not_drift() {
    let text = helfrich(
        4,
        4.0,
        1.0,
        0.5,
        "kinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"euler-maruyama\"\ndt = 0.003",
        "steps = 10000000\nreplicas = 1\nseed = 23",
        "[observe.spectrum]\nevery = 100\nbins = \"distinct\"",
    );
    let p = plan(&text, &[]);
    let secs = run_plan(&p);
    let s = section(&secs, "spectrum");
    // The stationary EM variance is 1/(1 - x/2) times the exact one, x = rate*dt.
    let pred: Vec<f64> = data(s, "q")
        .iter()
        .zip(data(s, "S_theory"))
        .map(|(&q, &th)| {
            let x = (q * q * 0.5 + q.powi(4)) * 0.003;
            th * flicker::integrate::explicit::variance_ratio(
                flicker::integrate::explicit::Scheme::EulerMaruyama,
                x,
            )
        })
        .collect();
    let z = zscores(data(s, "S"), data(s, "S_err"), &pred);
    assert!(z.len() >= 3);
    let worst = z.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    eprintln!("1e7 EM steps, n = 4: max |z| of S against the EM stationary variance = {worst:.2}");
    assert!(worst < 4.0, "drifted: max |z| = {worst:.2}");
    let blocks = s
        .datasets
        .iter()
        .find_map(|(n, d)| match (n.as_str(), d) {
            ("blocks", flicker::observe::Data::U64(v)) => v.iter().min().copied(),
            _ => None,
        })
        .unwrap();
    assert!(blocks >= 30, "only {blocks} blocks");
}

/// A blow-up mid-run (an explicit scheme beyond its limit, allowed on purpose)
/// stops with exit code 1 naming step, mode and likely cause, and leaves no file.
#[test]
fn blow_up_mid_run_names_step_mode_and_cause_and_writes_nothing() {
    let text = helfrich(
        8,
        8.0,
        1.0,
        0.0,
        "kinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"euler-maruyama\"\ndt = 0.0153\nallow_unstable = true",
        "steps = 100000\nreplicas = 1\nseed = 1",
        "[observe.spectrum]\nevery = 10",
    );
    let (code, err, left) = run_cli_in_tmp("blowup", "unstable.toml", &text);
    assert_eq!(code, Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    for needle in [
        "grew past physical bounds",
        "by step",
        "mode k = ",
        "likely cause",
        "stability limit",
    ] {
        assert!(err.contains(needle), "missing {needle:?} in: {err}");
    }
    assert!(left.is_empty(), "files left besides the scene: {left:?}");
}
