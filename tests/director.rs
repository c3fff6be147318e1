//! Director (lipid tilt) model, PHYSICS.md §3: spectra against the closed forms,
//! the Helfrich and slaved limits, both eigen-rates of the coupled (h, phi_L)
//! block, and fluctuation–dissipation.

use crate::common::{self, *};
use flicker::model::{director, elastic_surface};

/// A director scene: kappa = 1, k2 as given, box 16 x 16 of side 16 (q from 0.39
/// to 4.4, around q0 = sqrt(k2/kappa)).
fn scene(k2: f64, tension: f64, dynamics: &str, run: &str, observe: &str) -> String {
    format!(
        "[membrane]\nmodel = \"director\"\nkappa = 1.0\ntension = {tension:e}\ntilt_modulus = {k2:e}\n\n[box]\nn = 16\nlength = 16.0\n\n[dynamics]\n{dynamics}\n\n[run]\n{run}\n\n{observe}\n"
    )
}

const ZIMM: &str = "kinetics = \"zimm\"\nviscosity = 1.0\ndt = 0.05";

fn spectrum_z(secs: &[flicker::observe::Section], name: &str) -> Vec<f64> {
    let s = section(secs, "spectrum");
    zscores(
        data(s, name),
        data(s, &format!("{name}_err")),
        data(s, &format!("{name}_theory")),
    )
}

#[test]
fn spectra_match_closed_forms_with_and_without_tension() {
    let obs = "[observe.spectrum]\nevery = 1\ndirector = true";
    let mut all = Vec::new();
    for (seed, tension) in [(3, 0.0), (4, 0.3)] {
        for (label, dynamics) in [
            ("slaved", ZIMM.to_string()),
            ("frictional", format!("{ZIMM}\ndirector_friction = 0.5")),
        ] {
            let secs = run(
                &scene(
                    2.0,
                    tension,
                    &dynamics,
                    &format!("steps = 4000\nreplicas = 4\nseed = {seed}"),
                    obs,
                ),
                &[],
            );
            for name in ["S", "director", "director_L", "director_T"] {
                let z = spectrum_z(&secs, name);
                assert_consistent(&z, &format!("{label}, sigma = {tension}: {name}"));
                all.extend(z);
            }
        }
    }
    assert_calibrated(&all, "all director-model spectra");
    // The closed forms hang together: the seed's total director spectrum is L + T.
    for q in [0.1, 1.0, 10.0] {
        for s in [0.0, 0.3] {
            let total = director::director_spectrum(1.0, s, 2.0, 1.0, q);
            let parts = director::director_l_spectrum(1.0, s, 2.0, 1.0, q)
                + director::director_t_spectrum(1.0, 2.0, 1.0, q);
            assert!(
                (total - parts).abs() < 1e-12 * total,
                "q = {q}: {total} vs {parts}"
            );
        }
    }
}

#[test]
fn a_wrong_tilt_modulus_is_caught() {
    let obs = "[observe.spectrum]\nevery = 1\ndirector = true";
    let text = scene(2.0, 0.0, ZIMM, "steps = 4000\nreplicas = 4\nseed = 3", obs);
    let secs = run(&text, &[]);
    let wrong = theory(&text, &["membrane.tilt_modulus=2.3"]);
    let s = section(&secs, "spectrum");
    let w = section(&wrong, "spectrum");
    for name in ["S", "director"] {
        let z = zscores(
            data(s, name),
            data(s, &format!("{name}_err")),
            data(w, &format!("{name}_theory")),
        );
        assert_inconsistent(&z, &format!("{name} against a 15% wrong k2"));
    }
}

/// k2 -> infinity: the height spectrum tends to Helfrich's, the difference falling
/// as 1/k2. Measured with common random numbers: the same seed drives the director
/// model and the elastic surface, so the difference is resolved far below the
/// statistical error of either spectrum.
#[test]
fn large_tilt_modulus_recovers_helfrich_with_difference_one_over_k2() {
    // No director observed: the director model draws nothing but the height, so
    // both runs consume the same normals.
    let obs = "[observe.spectrum]\nevery = 1";
    let obs_d = "[observe.spectrum]\nevery = 1\ndirector = false";
    let run_s = "steps = 400\nreplicas = 2\nseed = 8";
    let helf = run(&helfrich(16, 16.0, 1.0, 0.0, ZIMM, run_s, obs), &[]);
    let sh = data(section(&helf, "spectrum"), "S").to_vec();
    let k2s = [1e2, 1e3, 1e4, 1e5];
    let mut diffs = Vec::new();
    for &k2 in &k2s {
        let secs = run(&scene(k2, 0.0, ZIMM, run_s, obs_d), &[]);
        let sd = data(section(&secs, "spectrum"), "S");
        let d: f64 = sd.iter().zip(&sh).map(|(a, b)| (a - b) / b).sum::<f64>() / sd.len() as f64;
        eprintln!("k2 = {k2:e}: mean relative difference from Helfrich = {d:.4e}");
        diffs.push(d);
        if k2 == 1e5 {
            let z = spectrum_z(&secs, "S");
            // And against Helfrich's closed form, by chi-square.
            let s = section(&secs, "spectrum");
            let th: Vec<f64> = data(s, "q")
                .iter()
                .map(|&q| elastic_surface::height_spectrum(1.0, 0.0, 1.0, q))
                .collect();
            let zh = zscores(data(s, "S"), data(s, "S_err"), &th);
            assert_consistent(&z, "k2 = 1e5 vs its own closed form");
            assert_consistent(&zh, "k2 = 1e5 vs Helfrich");
        }
    }
    // Least-squares slope of ln(difference) against ln(k2).
    let xs: Vec<f64> = k2s.iter().map(|k: &f64| k.ln()).collect();
    let ys: Vec<f64> = diffs.iter().map(|d: &f64| d.ln()).collect();
    let (mx, my) = (xs.iter().sum::<f64>() / 4.0, ys.iter().sum::<f64>() / 4.0);
    let slope = xs
        .iter()
        .zip(&ys)
        .map(|(x, y)| (x - mx) * (y - my))
        .sum::<f64>()
        / xs.iter().map(|x| (x - mx).powi(2)).sum::<f64>();
    eprintln!("slope of ln(difference) vs ln(k2) = {slope:.4}");
    assert!(
        (slope + 1.0).abs() < 0.02,
        "difference falls as k2^{slope:.3}, not 1/k2"
    );
}

fn frictional(eta1: f64, seed: u64) -> String {
    scene(
        2.0,
        0.2,
        &format!("kinetics = \"zimm\"\nviscosity = 1.0\ndirector_friction = {eta1:e}\ndt = 0.02"),
        &format!("steps = 20000\nreplicas = 4\nseed = {seed}"),
        "[observe.correlation]\nevery = 1\nmax_lag = 40\nbins = 8",
    )
}

#[test]
fn coupled_block_eigen_rates_and_correlations_match_theory() {
    let text = frictional(0.5, 21);
    let secs = run(&text, &[]);
    let c = section(&secs, "correlation");
    let rates = data(c, "rates");
    let z = zscores(rates, data(c, "rates_err"), data(c, "rates_theory"));
    eprintln!("{} of {} eigen-rates resolved", z.len(), rates.len());
    assert!(z.len() >= 10, "too few resolved eigen-rates: {}", z.len());
    assert_consistent(&z, "eigen-rates of (h, phi_L)");
    // The estimator's theory equals the closed-form eigenvalues for these bins to
    // within the bin averaging.
    let mut zc = Vec::new();
    for name in ["C", "C_ho", "C_oh", "C_LL", "C_oo"] {
        let zz = zscores(
            data(c, name),
            data(c, &format!("{name}_err")),
            data(c, &format!("{name}_theory")),
        );
        // Lags within a bin are strongly correlated: judge one (the middle) lag per bin.
        let nl = data(c, "t").len();
        let picked: Vec<f64> = zz.chunks(nl).map(|ch| ch[nl / 2]).collect();
        assert_consistent(&picked, &format!("{name}(q,t)"));
        zc.extend(picked);
    }
    assert_calibrated(&zc, "correlation channels");
    // A wrong director friction (15%) is seen in the fast rates.
    let wrong = theory(&text, &["dynamics.director_friction=0.575"]);
    let zw = zscores(
        rates,
        data(c, "rates_err"),
        data(section(&wrong, "correlation"), "rates_theory"),
    );
    assert_inconsistent(&zw, "eigen-rates against a 15% wrong eta1");
}

/// eta1 -> 0: the frictional model's height dynamics tends to the slaved model's.
#[test]
fn small_director_friction_converges_to_slaved() {
    // Theory: the slow eigen-rate approaches Lambda_h gamma* q^2 linearly in eta1.
    let kin = flicker::kinetics::Kinetics::Zimm { viscosity: 1.0 };
    let slaved_text = scene(
        2.0,
        0.2,
        ZIMM,
        "steps = 1000\nseed = 1",
        "[observe.spectrum]\nevery = 1",
    );
    let slaved = flicker::model::from_scene(&common::scene(&slaved_text, &[]));
    let mut prev = f64::INFINITY;
    for eta1 in [1e-1, 1e-2, 1e-3, 1e-4] {
        let m = flicker::model::from_scene(&common::scene(&frictional(eta1, 1), &[]));
        let q = 1.5;
        let rel = (m.rates_theory(0, q, &kin)[0] / slaved.rates_theory(0, q, &kin)[0] - 1.0).abs();
        eprintln!("eta1 = {eta1:e}: slow rate differs from slaved by {rel:.3e}");
        assert!(rel < prev / 5.0, "no convergence at eta1 = {eta1:e}");
        prev = rel;
    }
    assert!(prev < 1e-3);
    // Simulation: a fast director (eta1 = 1e-3) gives height relaxation rates
    // consistent with the slaved closed form within their errors.
    let secs = run(&frictional(1e-3, 33), &[]);
    let c = section(&secs, "correlation");
    let q = data(c, "q");
    let slaved_secs = theory(
        &slaved_text.replace(
            "[observe.spectrum]\nevery = 1",
            "[observe.correlation]\nevery = 1\nmax_lag = 40\nbins = 8",
        ),
        &["dynamics.dt=0.02"],
    );
    let th = data(section(&slaved_secs, "correlation"), "rate_theory");
    assert_eq!(q.len(), th.len());
    let z = zscores(data(c, "rate"), data(c, "rate_err"), th);
    assert_consistent(&z, "height rates with eta1 = 1e-3 vs the slaved model");
}

fn fdt_z(secs: &[flicker::observe::Section], scale: f64) -> Vec<f64> {
    let r = section(secs, "response");
    let nl = data(r, "t").len();
    let (rr, re, fc, fe) = (
        data(r, "R"),
        data(r, "R_err"),
        data(r, "from_correlation"),
        data(r, "from_correlation_err"),
    );
    // One lag per bin (the middle one): lags within a bin are strongly correlated.
    (0..rr.len())
        .filter(|i| i % nl == nl / 2)
        .map(|i| (rr[i] - scale * fc[i]) / (re[i].powi(2) + (scale * fe[i]).powi(2)).sqrt())
        .collect()
}

#[test]
fn fluctuation_dissipation_holds_for_slaved_and_frictional_directors() {
    let obs = "[observe.response]\namplitude = 0.1\nevery = 2\nmax_lag = 20\nq_max = 2.0";
    for (label, dynamics) in [
        (
            "slaved",
            "kinetics = \"zimm\"\nviscosity = 1.0\ndt = 0.05".to_string(),
        ),
        (
            "frictional",
            "kinetics = \"zimm\"\nviscosity = 1.0\ndirector_friction = 0.5\ndt = 0.05".to_string(),
        ),
    ] {
        let secs = run(
            &scene(
                2.0,
                0.2,
                &dynamics,
                "steps = 8000\nreplicas = 32\nseed = 61",
                obs,
            ),
            &[],
        );
        let r = section(&secs, "response");
        for (a, b) in data(r, "R").iter().zip(data(r, "R_theory")) {
            assert!(
                (a - b).abs() <= 1e-8 * b.abs().max(1e-300),
                "{label}: R = {a} vs {b}"
            );
        }
        assert_consistent(&fdt_z(&secs, 1.0), &format!("FDT, {label} director"));
        assert_inconsistent(
            &fdt_z(&secs, 1.1),
            &format!("FDT, {label}, with kT 10% off"),
        );
    }
}

/// The underdamped director: eta0 d2o/dt2 = -eta1 do/dt - dH/do + noise. The
/// exact integrator's general (non-normal) path is checked by the statics, by the
/// transverse director's damped-oscillator correlation in closed form, and by FDT.
fn inertial(eta0: f64, seed: u64, observe: &str) -> String {
    scene(
        2.0,
        0.2,
        &format!(
            "kinetics = \"zimm\"\nviscosity = 1.0\ndirector_friction = 0.5\ndirector_inertia = {eta0:e}\ndt = 0.05"
        ),
        &format!("steps = 8000\nreplicas = 8\nseed = {seed}"),
        observe,
    )
}

#[test]
fn inertial_director_statics_and_oscillation_match_theory() {
    // Statics from independent draws of the 3x3 and 2x2 underdamped blocks.
    let secs = run(&inertial(0.4, 71, "[observe.spectrum]\nevery = 1"), &[]);
    for name in ["S", "director", "director_L", "director_T"] {
        assert_consistent(&spectrum_z(&secs, name), &format!("inertial: {name}"));
    }
    // eta0 = 0.4: the tilt oscillates at every q (4 k2 eta0 > eta1^2).
    // Lags within a bin are strongly correlated, and few blocks make z heavy-tailed:
    // judge one lag per bin (in the oscillation) with many replicas.
    let text = inertial(
        0.4,
        72,
        "[observe.correlation]\nevery = 1\nmax_lag = 30\nbins = 8",
    )
    .replace("replicas = 8", "replicas = 32");
    let secs = run(&text, &[]);
    let c = section(&secs, "correlation");
    let nl = data(c, "t").len();
    let tt = data(c, "C_TT_theory");
    // The closed form really oscillates: C_TT changes sign within the window.
    assert!(
        tt.chunks(nl).any(|r| r.iter().any(|&v| v < 0.0)),
        "no oscillation in the window"
    );
    let pick = |z: Vec<f64>| -> Vec<f64> { z.chunks(nl).map(|ch| ch[nl / 4]).collect() };
    for name in ["C", "C_ho", "C_LL", "C_TT", "C_oo"] {
        let z = zscores(
            data(c, name),
            data(c, &format!("{name}_err")),
            data(c, &format!("{name}_theory")),
        );
        assert_consistent(&pick(z), &format!("inertial: {name}(q,t)"));
    }
    let wrong = theory(&text, &["dynamics.director_inertia=0.46"]);
    let z = zscores(
        data(c, "C_TT"),
        data(c, "C_TT_err"),
        data(section(&wrong, "correlation"), "C_TT_theory"),
    );
    assert_inconsistent(&pick(z), "C_TT against a 15% wrong eta0");
}

#[test]
fn inertial_director_fdt_and_small_inertia_limit() {
    let obs = "[observe.response]\namplitude = 0.1\nevery = 2\nmax_lag = 20\nq_max = 2.0";
    let secs = run(
        &inertial(0.4, 81, obs).replace("replicas = 8", "replicas = 32"),
        &[],
    );
    assert_consistent(&fdt_z(&secs, 1.0), "FDT, inertial director");
    assert_inconsistent(&fdt_z(&secs, 1.1), "FDT, inertial, with kT 10% off");
    // eta0 -> 0: the height correlation tends to the frictional model's closed form.
    let kin = flicker::kinetics::Kinetics::Zimm { viscosity: 1.0 };
    let fr = flicker::model::from_scene(&common::scene(&frictional(0.5, 1), &[]));
    let mut prev = f64::INFINITY;
    for eta0 in [1e-2, 1e-3, 1e-4] {
        let m = flicker::model::from_scene(&common::scene(
            &inertial(eta0, 1, "[observe.spectrum]\nevery = 1"),
            &[],
        ));
        let (q, t) = (1.2, 0.3);
        let a = m.correlation_theory(0, 0, q, t, &kin);
        let b = fr.correlation_theory(0, 0, q, t, &kin);
        let rel = (a / b - 1.0).abs();
        eprintln!("eta0 = {eta0:e}: C_hh differs from the frictional model by {rel:.3e}");
        assert!(rel < prev / 5.0, "no convergence at eta0 = {eta0:e}");
        prev = rel;
    }
}

#[test]
fn underdamped_explicit_stability_limit_is_refused_with_its_value() {
    let text = inertial(0.4, 1, "[observe.spectrum]\nevery = 1");
    let p = plan(&text, &["dynamics.integrator=heun", "dynamics.dt=1e-4"]);
    let desc = p.describe(1);
    let line = desc
        .lines()
        .find(|l| l.contains("largest stable dt"))
        .expect("explicit plans state their stability limit");
    let limit: f64 = line
        .split_whitespace()
        .nth(3)
        .and_then(|w| w.trim_end_matches(';').parse().ok())
        .unwrap_or_else(|| panic!("no number in {line}"));
    // Above the limit the plan refuses, naming dynamics.dt; below it, it plans.
    let s = common::scene(
        &text,
        &[
            "dynamics.integrator=heun",
            &format!("dynamics.dt={:e}", limit * 1.01),
        ],
    );
    let e = flicker::plan::Plan::new(s)
        .err()
        .expect("beyond the limit must be refused");
    assert!(e.to_string().contains("dynamics.dt"), "{e}");
    let s = common::scene(
        &text,
        &[
            "dynamics.integrator=heun",
            &format!("dynamics.dt={:e}", limit * 0.99),
        ],
    );
    assert!(flicker::plan::Plan::new(s).is_ok());
}

/// Euler–Maruyama and Heun on the coupled (h, phi_L) block: their stationary
/// covariance is that of the recursion x' = A x + G z, Sigma = A Sigma A^T + G G^T,
/// with A = I - M dt (EM) or I - M dt + (M dt)^2/2 and G = (I - M dt/2) G_EM
/// (Heun, the same noise in both stages). The measured spectra follow it, not the
/// exact one, at a dt where the bias is large.
#[test]
fn explicit_schemes_on_the_coupled_block_follow_their_discrete_lyapunov_covariance() {
    use flicker::linalg::Mat;
    let kin = flicker::kinetics::Kinetics::Zimm { viscosity: 1.0 };
    for (scheme, dt) in [("euler-maruyama", 0.02), ("heun", 0.04)] {
        let text = scene(
            2.0,
            0.2,
            &format!(
                "kinetics = \"zimm\"\nviscosity = 1.0\ndirector_friction = 0.5\nintegrator = \"{scheme}\"\ndt = {dt}"
            ),
            "steps = 100000\nreplicas = 4\nseed = 91",
            "[observe.spectrum]\nevery = 5\ndirector = true",
        );
        let p = plan(&text, &[]);
        let m = p.model.as_ref();
        let secs = run_plan(&p);
        let s = section(&secs, "spectrum");
        let q = data(s, "q");
        let predicted: Vec<Mat> = q
            .iter()
            .map(|&q| {
                let e = m.energy(0, q, 0.0);
                let l = m.mobility(0, q, 0.0, &kin);
                let mdt = l.mul(&e).scale(dt);
                let id = Mat::identity(2);
                let qn = l.add(&l.transpose()).scale(dt); // G G^T with kT = 1, per area
                let (a, g) = if scheme == "heun" {
                    let half = id.add(&mdt.scale(-0.5));
                    (
                        id.add(&mdt.scale(-1.0)).add(&mdt.mul(&mdt).scale(0.5)),
                        half.mul(&qn).mul(&half.transpose()),
                    )
                } else {
                    (id.add(&mdt.scale(-1.0)), qn)
                };
                let mut sig = Mat::zeros(2);
                for _ in 0..1_000_000 {
                    let next = a.mul(&sig).mul(&a.transpose()).add(&g);
                    let done =
                        (0..2).all(|i| (next.a[i][i] - sig.a[i][i]).abs() < 1e-15 * next.a[i][i]);
                    sig = next;
                    if done {
                        break;
                    }
                }
                sig
            })
            .collect();
        for (name, i) in [("S", 0), ("director_L", 1)] {
            let (sm, se, sth) = (
                data(s, name),
                data(s, &format!("{name}_err")),
                data(s, &format!("{name}_theory")),
            );
            let pred: Vec<f64> = predicted.iter().map(|p| p.a[i][i]).collect();
            let worst = pred
                .iter()
                .zip(sth)
                .map(|(p, t)| (p / t - 1.0).abs())
                .fold(0.0, f64::max);
            eprintln!(
                "{scheme}, dt = {dt}: largest predicted bias of {name} = {:.1}%",
                100.0 * worst
            );
            assert_consistent(
                &zscores(sm, se, &pred),
                &format!("{scheme}: {name} vs discrete Lyapunov"),
            );
            if name == "director_L" {
                assert_inconsistent(
                    &zscores(sm, se, sth),
                    &format!("{scheme}: {name} vs the exact spectrum"),
                );
            }
        }
    }
}
