//! Height mean-square displacement against the exact finite-box mode sum, and the
//! asymptotic power laws against that sum in a large box (PHYSICS.md §5).

use crate::common::*;

fn msd_scene(kinetics: &str, seed: u64) -> String {
    let obs = "[observe.msd]\nevery = 5\nmax_lag = 40\n";
    helfrich(
        32,
        32.0,
        1.0,
        0.0,
        &format!("{kinetics}\ndt = 0.1"),
        &format!("steps = 4000\nreplicas = 48\nseed = {seed}"),
        obs,
    )
}

fn max_abs_z(secs: &[flicker::observe::Section], theory: &[f64]) -> f64 {
    let m = section(secs, "msd");
    zscores(data(m, "dh2"), data(m, "dh2_err"), theory)
        .iter()
        .fold(0.0, |a, z| a.max(z.abs()))
}

/// The largest |z| of 40 lags: 4, as in the rest of the suite. At 3 a fresh seed
/// would fail now and then without any error (P(max > 3) is a few per cent for 40
/// lags, even correlated ones); a 15 % wrong coefficient gives 20 - 35.
const MAX_Z: f64 = 4.0;

#[test]
fn msd_within_four_errors_of_the_finite_box_sum_at_every_lag() {
    for (label, kin, wrong) in [
        (
            "zimm",
            "kinetics = \"zimm\"\nviscosity = 1.0",
            "dynamics.viscosity=1.15",
        ),
        (
            "rouse",
            "kinetics = \"rouse\"\nfriction = 1.0",
            "dynamics.friction=1.15",
        ),
    ] {
        let text = msd_scene(kin, 17);
        let secs = run(&text, &[]);
        let th = data(section(&secs, "msd"), "dh2_theory").to_vec();
        let zmax = max_abs_z(&secs, &th);
        eprintln!("{label}: largest |z| over lags = {zmax:.2}");
        assert!(
            zmax < MAX_Z,
            "{label}: MSD off the finite-box sum by {zmax:.2} errors"
        );
        // The same data against the theory of a 15% wrong kinetic coefficient must fail.
        let wrong_th = theory(&text, &[wrong]);
        let zw = max_abs_z(&secs, data(section(&wrong_th, "msd"), "dh2_theory"));
        eprintln!("{label} vs 15% wrong coefficient (must fail): largest |z| = {zw:.2}");
        assert!(
            zw > MAX_Z,
            "{label}: a 15% wrong kinetic coefficient went undetected"
        );
    }
}

#[test]
fn finite_box_sum_approaches_the_derived_power_laws() {
    // Large box, tensionless: inside 1/Gamma(q_max) << t << 1/Gamma(q_min) the exact sum
    // approaches kT/(pi kappa) (c t)^{2/m} I_m (prefactors derived in model/elastic_surface.rs),
    // from below, by the missing long-wavelength part ~ t q_min.
    for (kin, t_probe) in [
        ("kinetics = \"zimm\"\nviscosity = 1.0", 30.0),
        ("kinetics = \"rouse\"\nfriction = 1.0", 30.0),
    ] {
        let dt = t_probe / 4.0;
        let text = helfrich(
            512,
            512.0,
            1.0,
            0.0,
            &format!("{kin}\ndt = {dt:e}"),
            "steps = 10",
            "[observe.msd]\nevery = 1\nmax_lag = 4\n",
        );
        let secs = theory(&text, &[]);
        let m = section(&secs, "msd");
        let (exact, asym) = (data(m, "dh2_theory")[4], data(m, "dh2_asymptotic")[4]);
        let ratio = exact / asym;
        eprintln!(
            "{kin}: t = {t_probe}: finite-box {exact:.5} vs asymptote {asym:.5} (ratio {ratio:.4})"
        );
        assert!((ratio - 1.0).abs() < 0.05, "ratio {ratio}");
    }
}
