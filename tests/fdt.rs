//! Fluctuation–dissipation (PHYSICS.md §8): the step response measured with common
//! random numbers equals (C(q,0) - C(q,t))/kT from the free trajectory of the same run.

use crate::common::*;

fn scene(kinetics: &str, seed: u64) -> String {
    let obs = "[observe.response]\namplitude = 0.1\nevery = 4\nmax_lag = 25\nq_max = 1.5\n";
    helfrich(
        16,
        16.0,
        1.0,
        0.2,
        &format!("{kinetics}\ndt = 0.1"),
        &format!("steps = 8000\nreplicas = 48\nseed = {seed}"),
        obs,
    )
}

/// z of R against (C(0)-C(t))/kT * scale over all bins and lags > 0.
fn fdt_z(secs: &[flicker::observe::Section], scale: f64) -> Vec<f64> {
    let r = section(secs, "response");
    let nl = data(r, "t").len();
    let (rr, re, fc, fe) = (
        data(r, "R"),
        data(r, "R_err"),
        data(r, "from_correlation"),
        data(r, "from_correlation_err"),
    );
    (0..rr.len())
        .filter(|i| i % nl != 0)
        .map(|i| (rr[i] - scale * fc[i]) / (re[i].powi(2) + (scale * fe[i]).powi(2)).sqrt())
        .collect()
}

#[test]
fn response_equals_correlation_difference_rouse_and_zimm() {
    for (label, kin) in [
        ("rouse", "kinetics = \"rouse\"\nfriction = 1.0"),
        ("zimm", "kinetics = \"zimm\"\nviscosity = 1.0"),
    ] {
        let secs = run(&scene(kin, 51), &[]);
        let r = section(&secs, "response");
        // The response itself against the closed form (it carries no thermal noise).
        for (a, b) in data(r, "R").iter().zip(data(r, "R_theory")) {
            assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1e-300),
                "{label}: R = {a} vs theory {b}"
            );
        }
        let z = fdt_z(&secs, 1.0);
        let zmax = z.iter().fold(0.0f64, |a, z| a.max(z.abs()));
        // Lags within a bin are strongly correlated: judge one lag per bin by chi-square
        // and bound the largest deviation.
        let nl = data(r, "t").len() - 1;
        let mid: Vec<f64> = z.chunks(nl).map(|c| c[nl / 2]).collect();
        assert_consistent(&mid, &format!("FDT {label}, mid-window lag per bin"));
        eprintln!("{label}: largest |z| over bins and lags = {zmax:.2}");
        assert!(zmax < 4.5, "{label}: FDT violated by {zmax:.2} errors");
    }
}

#[test]
fn noise_that_does_not_match_kt_breaks_the_fdt() {
    // Noise power 10% above kT: judge the correlation side with the nominal kT = 1.
    let secs = run(
        &scene("kinetics = \"rouse\"\nfriction = 1.0", 52),
        &["membrane.kT=1.1"],
    );
    let z = fdt_z(&secs, 1.1);
    let r = section(&secs, "response");
    let nl = data(r, "t").len() - 1;
    let mid: Vec<f64> = z.chunks(nl).map(|c| c[nl / 2]).collect();
    assert_inconsistent(&mid, "FDT with 10% too much noise power");
}

/// The response stores one sample per window of max_lag + 1 observations, and
/// its blocks are counted in windows with the window's correlation factor: one
/// long replica of a tense sheet (slowest mode: 5 observations, a fifth of a
/// window) is cut into many blocks. (They were once sized with the factor of
/// one observation, as if windows were observations: 76 blocks here.)
#[test]
fn one_long_replica_is_cut_into_many_response_blocks() {
    let windows = 4000u64;
    let (every, max_lag) = (4u64, 25u64);
    let text = helfrich(
        16,
        16.0,
        1.0,
        3.0,
        "kinetics = \"rouse\"\nfriction = 1.0\ndt = 0.1",
        &format!(
            "steps = {}\nreplicas = 1\nseed = 1",
            windows * every * (max_lag + 1)
        ),
        &format!(
            "[observe.response]\namplitude = 0.1\nevery = {every}\nmax_lag = {max_lag}\nq_max = 1.5\n"
        ),
    );
    let len = block_len_of(&text, "response");
    eprintln!("response blocks of {len} windows: {} blocks", windows / len);
    assert!(windows / len >= 128, "blocks of {len} windows in {windows}");
    // Blocks that short must still be independent: the FDT holds within the
    // error bars they give (one lag per bin by chi-square, as above).
    let secs = run(&text, &[]);
    let z = fdt_z(&secs, 1.0);
    let nl = data(section(&secs, "response"), "t").len() - 1;
    let mid: Vec<f64> = z.chunks(nl).map(|c| c[nl / 2]).collect();
    assert_consistent(&mid, "FDT of one long replica, mid-window lag per bin");
}
