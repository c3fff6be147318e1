//! Intermediate scattering function from the real-space field (PHYSICS.md §5):
//! for the linear (Gaussian) model it must equal exp(-k^2 <dh^2>/2), both with the
//! MSD measured in the same samples and with the finite-box theory; the fitted
//! stretched exponent must match the slope theory gives over the same window.

use crate::common::*;

fn scene(kinetics: &str, seed: u64) -> String {
    let obs = "[observe.scattering]\nk = [1.0, 2.5]\nevery = 10\nmax_lag = 30\n";
    helfrich(
        32,
        32.0,
        1.0,
        0.0,
        &format!("{kinetics}\ndt = 0.05"),
        &format!("steps = 12000\nreplicas = 40\nseed = {seed}"),
        obs,
    )
}

#[test]
fn scattering_is_gaussian_and_matches_theory() {
    for (label, kin) in [
        ("zimm", "kinetics = \"zimm\"\nviscosity = 1.0"),
        ("rouse", "kinetics = \"rouse\"\nfriction = 1.0"),
    ] {
        let secs = run(&scene(kin, 31), &[]);
        let s = section(&secs, "scattering");
        let nl = data(s, "t").len();
        // Against the Gaussian prediction from the measured MSD (the difference's own error).
        let zg: Vec<f64> = data(s, "S_gauss_z")
            .iter()
            .enumerate()
            .filter(|(i, _)| i % nl != 0)
            .map(|(_, z)| *z)
            .collect();
        let zmax = zg.iter().fold(0.0f64, |a, z| a.max(z.abs()));
        eprintln!("{label}: largest |S - S_gauss| / err = {zmax:.2}");
        assert!(
            zmax < 4.0,
            "{label}: S(k,t) departs from its Gaussian prediction by {zmax:.2} errors"
        );
        // Against the finite-box theory, one lag per k (lags are strongly correlated).
        let (sm, se, st) = (data(s, "S"), data(s, "S_err"), data(s, "S_theory"));
        for (ik, l) in [(0usize, nl / 2), (0, nl - 1), (1, 3), (1, nl / 3)] {
            let i = ik * nl + l;
            let z = (sm[i] - st[i]) / se[i];
            eprintln!(
                "{label}: k #{ik}, lag {l}: S = {:.5} +- {:.1e}, theory {:.5}, z = {z:.2}",
                sm[i], se[i], st[i]
            );
            assert!(
                z.abs() < 4.0,
                "{label}: S off theory by {z:.2} errors at k #{ik}, lag {l}"
            );
        }
        // The fitted exponent against the finite-box slope over the same window.
        let (a, ae, at) = (
            data(s, "fit_alpha"),
            data(s, "fit_alpha_err"),
            data(s, "alpha_theory"),
        );
        for ik in 0..a.len() {
            let z = (a[ik] - at[ik]) / ae[ik];
            eprintln!(
                "{label}: k #{ik}: alpha = {:.4} +- {:.4}, theory slope {:.4}, z = {z:.2}",
                a[ik], ae[ik], at[ik]
            );
            assert!(
                z.abs() < 4.0,
                "{label}: alpha {} vs {} ({z:.2} errors)",
                a[ik],
                at[ik]
            );
        }
    }
}

#[test]
fn wrong_noise_amplitude_breaks_the_scattering_theory() {
    // kT 10% too high in the simulation, judged against the kT = 1 theory.
    let text = scene("kinetics = \"zimm\"\nviscosity = 1.0", 32);
    let secs = run(&text, &["membrane.kT=1.1"]);
    let s = section(&secs, "scattering");
    let ths = theory(&text, &[]);
    let st = data(section(&ths, "scattering"), "S_theory");
    let nl = data(s, "t").len();
    let i = nl / 2;
    let z = (data(s, "S")[i] - st[i]) / data(s, "S_err")[i];
    eprintln!("S with 10% too much noise power vs theory (must fail): z = {z:.2}");
    assert!(
        z.abs() > 4.0,
        "a 10% wrong noise power went undetected (z = {z:.2})"
    );
}

#[test]
fn fitted_exponents_near_the_asymptotic_values() {
    // In the 32^2 test box the fitted alpha is within 0.03 of 2/3 (Zimm) and 1/2 (Rouse).
    for (kin, want) in [
        ("kinetics = \"zimm\"\nviscosity = 1.0", 2.0 / 3.0),
        ("kinetics = \"rouse\"\nfriction = 1.0", 0.5),
    ] {
        let secs = run(&scene(kin, 33), &[]);
        let a = data(section(&secs, "scattering"), "fit_alpha");
        for &x in a {
            assert!((x - want).abs() < 0.03, "alpha {x} vs {want}");
        }
    }
}

#[test]
fn zilman_granek_rate_is_the_large_box_limit() {
    // Theory alone, 512^2 box: the stretched-exponential fit of the finite-box S(k,t)
    // over the default window gives the Zilman–Granek rate (k^2 P/2)^{3/2} within 10%
    // and alpha within 0.03 of 2/3 (the simulated fit matches the finite-box fit:
    // scattering_is_gaussian_and_matches_theory).
    let obs = "[observe.scattering]\nk = [1.0]\nevery = 10\nmax_lag = 100\n";
    let text = helfrich(
        512,
        512.0,
        1.0,
        0.0,
        "kinetics = \"zimm\"\nviscosity = 1.0\ndt = 0.05",
        "steps = 2000",
        obs,
    );
    let secs = theory(&text, &[]);
    let s = section(&secs, "scattering");
    let (g, ga, a) = (
        data(s, "gamma_theory")[0],
        data(s, "gamma_asymptotic")[0],
        data(s, "alpha_theory")[0],
    );
    eprintln!("finite-box fit Gamma = {g:.5}, Zilman–Granek {ga:.5}, alpha {a:.4}");
    assert!(
        (g / ga - 1.0).abs() < 0.10,
        "Gamma {g} vs Zilman–Granek {ga}"
    );
    assert!((a - 2.0 / 3.0).abs() < 0.03);
    // Zilman–Granek's numerical prefactor: Gamma_k = 0.0246 sqrt(kT/kappa) kT k^3 / eta here.
    assert!((ga / 0.0246 - 1.0).abs() < 0.01, "{ga}");
}

#[test]
fn simulated_zimm_sheet_gives_zilman_granek() {
    // 256^2 tensionless Zimm sheet, window 0.5 .. 50 (two decades inside
    // 1/Gamma(q_max) .. 1/Gamma(q_min)): the fitted stretched exponential has alpha
    // within 0.03 of 2/3 and Gamma within 10% of Zilman–Granek (the finite box lowers it ~4%).
    let obs = "[observe.scattering]\nk = [1.0]\nevery = 10\nmax_lag = 100\n";
    let text = helfrich(
        256,
        256.0,
        1.0,
        0.0,
        "kinetics = \"zimm\"\nviscosity = 1.0\ndt = 0.05",
        "steps = 20200\nreplicas = 2\nseed = 5",
        obs,
    );
    let secs = run(&text, &[]);
    let s = section(&secs, "scattering");
    let (a, g, ga) = (
        data(s, "fit_alpha")[0],
        data(s, "fit_gamma")[0],
        data(s, "gamma_asymptotic")[0],
    );
    eprintln!(
        "256^2 Zimm: alpha = {a:.4}, Gamma = {g:.5}, Zilman–Granek {ga:.5} (ratio {:.3})",
        g / ga
    );
    assert!((a - 2.0 / 3.0).abs() < 0.03, "alpha {a}");
    assert!(
        (g / ga - 1.0).abs() < 0.10,
        "Gamma {g} vs Zilman–Granek {ga}"
    );
}

/// S(k,t) stores one sample per window of max_lag + 1 observations, so its
/// blocks are counted in windows: one long replica of a fast (tense) sheet is
/// cut into a couple of hundred blocks. (They were once counted as if every
/// observation were a sample: 8 blocks for this scene, and error bars from a
/// handful of blocks.)
#[test]
fn one_long_replica_is_cut_into_many_scattering_blocks() {
    let windows = 4000u64;
    let (every, max_lag) = (10u64, 30u64);
    let text = helfrich(
        32,
        32.0,
        1.0,
        10.0,
        "kinetics = \"rouse\"\nfriction = 1.0\ndt = 0.05",
        &format!(
            "steps = {}\nreplicas = 1\nseed = 1",
            windows * every * (max_lag + 1)
        ),
        &format!("[observe.scattering]\nk = [1.0]\nevery = {every}\nmax_lag = {max_lag}\n"),
    );
    let len = block_len_of(&text, "scattering");
    let blocks = windows / len;
    eprintln!("blocks of {len} windows: {blocks} blocks");
    assert!(
        blocks >= 128,
        "{blocks} blocks of {len} windows in one replica of {windows} windows"
    );
    // Blocks that short must still be independent: the error bars they give
    // hold against theory (one lag per decade, the lags being correlated).
    let secs = run(&text, &[]);
    let s = section(&secs, "scattering");
    let (sm, se, st) = (data(s, "S"), data(s, "S_err"), data(s, "S_theory"));
    for l in [1usize, 3, 10, 30] {
        let z = (sm[l] - st[l]) / se[l];
        eprintln!(
            "lag {l}: S = {:.6} +- {:.1e}, theory {:.6}, z = {z:.2}",
            sm[l], se[l], st[l]
        );
        assert!(z.abs() < 4.0, "S off theory by {z:.2} errors at lag {l}");
    }
}

/// A k whose S barely decays (or has decayed) inside the user's fit window has no
/// fit: the summary says why and which key to change, next to the NaN.
#[test]
fn an_unfittable_k_is_explained() {
    let text = helfrich(
        32,
        32.0,
        1.0,
        0.0,
        "kinetics = \"zimm\"\nviscosity = 1.0\ndt = 0.05",
        "steps = 400\nreplicas = 2\nseed = 3",
        "[observe.scattering]\nk = [0.1, 1.0, 20.0]\nevery = 10\nmax_lag = 20\nfit_t_min = 0.5\nfit_t_max = 1.0\n",
    );
    let p = plan(&text, &[]);
    let hidden = indicatif::ProgressBar::hidden();
    let out = flicker::ensemble::run(&p, 0..p.scene.run.replicas, &hidden).unwrap();
    let alpha = data(section(&out.sections, "scattering"), "fit_alpha");
    assert!(
        alpha[0].is_nan() && alpha[1].is_finite() && alpha[2].is_nan(),
        "{alpha:?}"
    );
    let text = flicker::report::summary(&p, &out, "x.h5");
    assert!(
        text.contains("k = 1.0000e-1: no fit (NaN): 0 lag(s)")
            && text.contains("decays too little there: raise observe.scattering.fit_t_max"),
        "{text}"
    );
    assert!(
        text.contains("k = 2.0000e1: no fit")
            && text.contains("lower observe.scattering.fit_t_min"),
        "{text}"
    );
    assert!(!text.contains("k = 1.0000e0: no fit"), "{text}");
}
