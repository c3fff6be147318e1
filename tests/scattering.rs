//! Intermediate scattering function from the real-space field (PHYSICS.md §5):
//! for the linear (Gaussian) model it must equal exp(-k^2 <dh^2>/2), both with the
//! MSD measured in the same samples and with the finite-box theory; the fitted
//! stretched exponent must match the slope theory gives over the same window.

mod common;
use common::*;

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
    let th = plan(&text, &[]);
    let ths: Vec<_> = th.observers.iter().map(|o| o.theory()).collect();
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
