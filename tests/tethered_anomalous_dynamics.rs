//! Tethered sheet dynamics in the anomalous regime (seed 002, docs/tethered.md,
//! "Anomalous regime"): the stretched-exponential alpha of S(k,t) along the normal,
//! Zimm kinetics, against the first-cumulant prediction built from an independent
//! HMC statics run, and next to Frey–Nelson's anomalous and harmonic values.
//!
//! Ignored by default (200 s CPU here). Run with
//! `cargo test --test suite tethered_anomalous_dynamics:: -- --ignored --nocapture`.

use crate::common::*;
use std::process::Command;

/// The sheet of configs/tethered-anomalous-*.toml: 32^2, kT = 2, kappa = 1,
/// mu = lambda = 10 (q_th = 1.78 = 0.85 of the disc radius).
pub const SHEET: &str = "[membrane]\nmodel = \"tethered\"\nkappa = 1.0\nlame_mu = 10.0\nlame_lambda = 10.0\nkT = 2.0\n\n[box]\nn = 32\nlength = 32.0\n\n";

pub fn statics_scene() -> String {
    format!(
        "{SHEET}[dynamics]\nkinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"hmc\"\ndt = 0.1\nhmc_steps = 15\n\n[run]\nsteps = 2000\nequilibration = 200\ninitial = \"flat\"\nreplicas = 8\nseed = 12\n\n[observe.spectrum]\nevery = 1\nbins = \"distinct\"\n"
    )
}

/// 8 replicas x 20 windows of t = 25 after 300 time units (4/Gamma(q_min)) from
/// an exact harmonic draw; dt = 0.02 (the spectra chi-square consistent with HMC).
fn dynamics_scene(statics: &str) -> String {
    format!(
        "{SHEET}[dynamics]\nkinetics = \"zimm\"\nviscosity = 1.0\nintegrator = \"etd2\"\ndt = 0.02\n\n[run]\nsteps = 25000\nequilibration = 15000\nreplicas = 8\nseed = 74\n\n[observe.scattering]\nk = [1.5, 2.0, 3.0]\nevery = 10\nmax_lag = 125\nfit_t_min = 1.0\nfit_t_max = 25.0\nstatics = {statics:?}\n"
    )
}

/// Pass: per k, the fitted alpha equals the first-cumulant prediction within 4
/// combined errors (jackknife of the dynamics, propagated bin errors of the
/// statics). The fitted rate is not predicted, it is bounded: a mode's normalised
/// correlation of a reversible overdamped process is a positive mixture of decaying
/// exponentials, so by Jensen C(q,t)/S >= exp(-Gamma_1 t) with Gamma_1 the exact
/// first cumulant; the MSD lies below the prediction's and S(k,t) decays more
/// slowly (measured here: MSD 6-10% low, Gamma 10% low, docs/tethered.md). So Gamma
/// must not exceed the prediction by more than 4 errors. Must fail, and do (numbers
/// in README): alpha against the harmonic finite-box fit (alpha_theory) and
/// Frey–Nelson's harmonic 2/3 at k = 1.5 and 2 (z = -14 to -18); alpha against the prediction with Rouse kinetics
/// (the q dependence of Lambda); the bound against the prediction with a kinetic
/// coefficient 50% off (viscosity 1.5: Gamma_1/1.5 below the measured rate; 25% off
/// is only ~4 errors, not a reliable rejection at this size).
#[test]
#[ignore]
fn anomalous_zimm_alpha_matches_the_first_cumulant_prediction() {
    let dir = std::env::temp_dir().join(format!("flicker-tanom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let st_toml = dir.join("statics.toml");
    let st_h5 = dir.join("statics.h5");
    std::fs::write(&st_toml, statics_scene()).unwrap();
    let out = Command::new(BIN)
        .args([
            "run",
            st_toml.to_str().unwrap(),
            "--quiet",
            "--force",
            "--out",
        ])
        .arg(&st_h5)
        .output()
        .unwrap();
    assert!(out.status.success(), "statics run: {out:?}");
    let text = dynamics_scene(st_h5.to_str().unwrap());
    let secs = run(&text, &[]);
    let s = section(&secs, "scattering");
    let (a, ae) = (data(s, "fit_alpha"), data(s, "fit_alpha_err"));
    let (ap, ape) = (data(s, "alpha_prediction"), data(s, "alpha_prediction_err"));
    let (g, ge) = (data(s, "fit_gamma"), data(s, "fit_gamma_err"));
    let (gp, gpe) = (data(s, "gamma_prediction"), data(s, "gamma_prediction_err"));
    let harmonic = data(s, "alpha_theory");
    let fnl = data(s, "alpha_frey_nelson");
    let z = |x: f64, ex: f64, y: f64, ey: f64| (x - y) / ex.hypot(ey);
    for ik in 0..a.len() {
        let (za, zg) = (
            z(a[ik], ae[ik], ap[ik], ape[ik]),
            z(g[ik], ge[ik], gp[ik], gpe[ik]),
        );
        eprintln!(
            "k #{ik}: alpha {:.4} +- {:.4}, predicted {:.4} +- {:.4} (z = {za:.2}); Gamma {:.4e} +- {:.1e}, predicted {:.4e} +- {:.1e} (z = {zg:.2}); harmonic finite box {:.4}, Frey–Nelson {:.4} / {:.4}",
            a[ik],
            ae[ik],
            ap[ik],
            ape[ik],
            g[ik],
            ge[ik],
            gp[ik],
            gpe[ik],
            harmonic[ik],
            fnl[1],
            fnl[0]
        );
        assert!(za.abs() < 4.0, "k #{ik}: alpha off the prediction");
        assert!(zg < 4.0, "k #{ik}: Gamma above the first-cumulant bound");
        let zh = z(a[ik], ae[ik], harmonic[ik], 0.0);
        let zf = z(a[ik], ae[ik], fnl[0], 0.0);
        eprintln!(
            "k #{ik}: against the harmonic finite box z = {zh:.1}, Frey–Nelson 2/3 z = {zf:.1} (must fail)"
        );
        // The largest k decays within t ~ 5, where the harmonic modes outside the
        // disc weigh most: its alpha sits between (0.598 +- 0.018 against 0.672,
        // z = -4.1, 2/3 at -3.9 with this seed), so the rejection is required at the
        // two smaller k, whose windows are dominated by the anomalous modes.
        if ik < 2 {
            assert!(
                zh.abs() > 4.0 && zf.abs() > 4.0,
                "k #{ik}: harmonic alpha not rejected"
            );
        }
    }
    // Wrong predictions from the same statics file, judged against the same data.
    let zimm = "kinetics = \"zimm\"\nviscosity = 1.0";
    for (wrong, by_alpha) in [
        ("kinetics = \"zimm\"\nviscosity = 1.5", false),
        ("kinetics = \"rouse\"\nfriction = 1.0", true),
    ] {
        let th = theory(&text.replace(zimm, wrong), &[]);
        let t = section(&th, "scattering");
        let (wp, wpe) = if by_alpha {
            (data(t, "alpha_prediction"), data(t, "alpha_prediction_err"))
        } else {
            (data(t, "gamma_prediction"), data(t, "gamma_prediction_err"))
        };
        let (m, me) = if by_alpha { (a, ae) } else { (g, ge) };
        let zs: Vec<f64> = (0..m.len())
            .map(|ik| z(m[ik], me[ik], wp[ik], wpe[ik]))
            .collect();
        eprintln!("prediction with {wrong:?} (must fail): z = {zs:.1?}");
        // alpha: two-sided; Gamma: the one-sided bound Gamma <= Gamma_1.
        let fails = if by_alpha {
            zs.iter().any(|z| z.abs() > 4.0)
        } else {
            zs.iter().any(|z| *z > 4.0)
        };
        assert!(fails, "{wrong:?} went undetected");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
