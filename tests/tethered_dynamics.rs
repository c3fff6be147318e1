//! Tethered sheet dynamics (PHYSICS.md §5-§6, seed 002): the intermediate
//! scattering function for momentum transfer along the normal and in the plane,
//! its stretched-exponential (and, in the plane, algebraic) fits against
//! Frey–Nelson's exponents, Rouse and Zimm.
//!
//! The anomalous regime (eta_b ~ 0.8) needs boxes far beyond a default test
//! (q_min << q_th with a decade of anomalous modes, and times 1/Gamma(q_min));
//! these tests run in the harmonic limit kT << kappa, mu, where Frey–Nelson's
//! exponents have closed forms (zeta = 1, w = 0: alpha = 1/2 Rouse, 2/3 Zimm; the
//! in-plane decay algebraic, S ~ t^-p with p in closed form). The dynamics scenes
//! in configs/ measure the same observables at larger size.

use crate::common::*;

/// A tethered 32^2 sheet in its harmonic limit (kT = 1e-4, kappa = mu = lambda = 1:
/// the one-loop correction to kappa at q_min is 4e-4).
fn scene(kinetics: &str, dt: f64, every: u64, steps: u64, replicas: u64, seed: u64) -> String {
    format!(
        "[membrane]\nmodel = \"tethered\"\nkappa = 1.0\nlame_mu = 1.0\nlame_lambda = 1.0\nkT = 1e-4\n\n[box]\nn = 32\nlength = 32.0\n\n[dynamics]\n{kinetics}\nintegrator = \"etd2\"\ndt = {dt:e}\n\n[run]\nsteps = {steps}\nequilibration = 0\nreplicas = {replicas}\nseed = {seed}\n\n[observe.scattering]\nk = [100.0, 200.0]\nk_inplane = [150.0, 300.0]\nevery = {every}\nmax_lag = 100\n"
    )
}

const ZIMM: &str = "kinetics = \"zimm\"\nviscosity = 1.0";
const ROUSE: &str = "kinetics = \"rouse\"\nfriction = 1.0";

/// The measured fits against the theory, per k; returns the z-scores.
fn fit_z(s: &flicker::observe::Section, fit: &str, theory: &[f64], label: &str) -> Vec<f64> {
    let (v, e) = (data(s, fit), data(s, &format!("{fit}_err")));
    v.iter()
        .zip(e)
        .zip(theory)
        .enumerate()
        .map(|(ik, ((v, e), t))| {
            let z = (v - t) / e;
            eprintln!("{label}: k #{ik}: {fit} = {v:.4} +- {e:.4}, theory {t:.4}, z = {z:.2}");
            z
        })
        .collect()
}

/// S(k,t) against a theory curve at a few lags per k (lags are strongly
/// correlated: judged one by one, not by chi-square).
fn s_z(s: &flicker::observe::Section, theory: &[f64]) -> Vec<f64> {
    let nl = data(s, "t").len();
    let (sm, se) = (data(s, "S"), data(s, "S_err"));
    let mut z = Vec::new();
    for ik in 0..data(s, "k").len() {
        for l in [5, 20, nl - 1] {
            let i = ik * nl + l;
            z.push((sm[i] - theory[i]) / se[i]);
        }
    }
    z
}

fn max_abs(z: &[f64]) -> f64 {
    z.iter().fold(0.0f64, |a, z| a.max(z.abs()))
}

/// Independent finite-box in-plane theory: S(k,t) = exp(-k^2 <(khat.du)^2>/2),
/// <(khat.du)^2> = (1/A) sum_m mult [S_L (1 - e^{-G_L t}) + S_T (1 - e^{-G_T t})],
/// with the mobilities given here (kappa = mu = lambda = 1, kT = 1e-4, Zimm eta = 1).
fn inplane_theory(p: &flicker::plan::Plan, lam_t: impl Fn(f64) -> f64) -> Vec<f64> {
    let ms = &p.modes;
    let s = p.scene.observe.scattering.as_ref().unwrap();
    let dt_lag = s.every as f64 * p.scene.dynamics.dt;
    let ks = s.k_inplane.as_ref().unwrap();
    let kt = 1e-4;
    let mut out = Vec::new();
    for &k in ks {
        for l in 0..=s.max_lag {
            let t = l as f64 * dt_lag;
            let msd: f64 = (0..ms.len())
                .map(|m| {
                    let q = ms.q[m];
                    let (el, et) = (3.0 * q * q, q * q);
                    let (gl, gt) = (el / (4.0 * q), et * lam_t(q));
                    ms.multiplicity(m) as f64 / ms.area
                        * (kt / el * -(-gl * t).exp_m1() + kt / et * -(-gt * t).exp_m1())
                })
                .sum();
            out.push((-0.5 * k * k * msd).exp());
        }
    }
    out
}

/// Rouse and Zimm in the harmonic limit, k along the normal and in the plane.
/// Pass: every fitted alpha (and in-plane algebraic exponent p) equals the fit of
/// the exact finite-box harmonic S(k,t) over the same window within 4 errors;
/// S(k,t) follows the theory and its Gaussian prediction from the measured
/// displacement. The finite-box fit is Frey–Nelson's harmonic alpha up to the
/// box and window (0.003 Zimm, 0.016 Rouse here; the large-box limit is checked in
/// `finite_box_fits_tend_to_frey_nelson`). Deliberate errors that must be rejected
/// (shown to fail): each kinetics' data judged against the other's alpha (the q
/// dependence of Lambda), S(k,t) against the theory of a kinetic coefficient 20%
/// off, and the in-plane S(k,t) against a transverse Zimm mobility 1/(4 eta q)
/// instead of 1/(2 eta q).
/// Many short replicas: the start is an exact harmonic draw, and the slowest
/// height modes (1/Gamma ~ 500-700) outlast a replica, so a replica is one block.
#[test]
fn rouse_and_zimm_scattering_exponents_match_frey_nelson() {
    for (label, kin, dt, wrong, other_alpha) in [
        ("zimm", ZIMM, 0.15, "dynamics.viscosity=1.25", 0.5),
        ("rouse", ROUSE, 0.1, "dynamics.friction=1.25", 2.0 / 3.0),
    ] {
        let text = scene(kin, dt, 1, 505, 32, 41);
        let p = plan(&text, &[]);
        let secs = run_plan(&p);
        for g in ["scattering", "scattering_inplane"] {
            let s = section(&secs, g);
            let lab = format!("{label} {g}");
            // Measured fit against the finite-box fit of the theory.
            let z = fit_z(s, "fit_alpha", data(s, "alpha_theory"), &lab);
            assert!(max_abs(&z) < 4.0, "{lab}: alpha off the theory");
            let fnl = data(s, "alpha_frey_nelson");
            eprintln!(
                "{lab}: Frey–Nelson harmonic {:.4}, anomalous {:.4}",
                fnl[0], fnl[1]
            );
            if g == "scattering" {
                // Frey–Nelson's harmonic alpha of this kinetics, up to the finite box.
                let want = if label == "zimm" { 2.0 / 3.0 } else { 0.5 };
                assert!((fnl[0] - want).abs() < 1e-12);
                for &a in data(s, "alpha_theory") {
                    assert!(
                        (a - want).abs() < 0.02,
                        "{lab}: finite-box fit {a} vs {want}"
                    );
                }
                // Wrong q dependence of Lambda: the other kinetics' alpha.
                let other = vec![other_alpha; 2];
                let z = fit_z(
                    s,
                    "fit_alpha",
                    &other,
                    &format!("{lab} vs the other kinetics (must fail)"),
                );
                assert!(
                    z.iter().all(|z| z.abs() > 4.0),
                    "{lab}: the other kinetics' alpha went undetected"
                );
            } else {
                let z = fit_z(s, "fit_power", data(s, "power_theory"), &lab);
                assert!(max_abs(&z) < 4.0, "{lab}: p off the theory");
            }
            let z = s_z(s, data(s, "S_theory"));
            eprintln!("{lab}: S vs theory, largest |z| = {:.2}", max_abs(&z));
            assert!(max_abs(&z) < 4.0, "{lab}: S(k,t) off the theory");
            let nl = data(s, "t").len();
            let zg: Vec<f64> = data(s, "S_gauss_z")
                .iter()
                .enumerate()
                .filter(|(i, _)| i % nl != 0)
                .map(|(_, z)| *z)
                .collect();
            eprintln!(
                "{lab}: S vs its Gaussian prediction, largest |z| = {:.2}",
                max_abs(&zg)
            );
            assert!(max_abs(&zg) < 4.0, "{lab}: S(k,t) is not Gaussian");
            // A kinetic coefficient 20% off.
            let ths = theory(&text, &[wrong]);
            let z = s_z(s, data(section(&ths, g), "S_theory"));
            eprintln!(
                "{lab}: S vs the theory with {wrong} (must fail), largest |z| = {:.2}",
                max_abs(&z)
            );
            assert!(max_abs(&z) > 4.0, "{lab}: {wrong} went undetected");
        }
        if label == "zimm" {
            // The in-plane theory recomputed here, with the right and a wrong u_T mobility.
            let s = section(&secs, "scattering_inplane");
            let right = inplane_theory(&p, |q| 1.0 / (2.0 * q));
            for (a, b) in right.iter().zip(data(s, "S_theory")) {
                assert!((a - b).abs() < 1e-10, "in-plane theory {a} vs {b}");
            }
            let z = s_z(s, &inplane_theory(&p, |q| 1.0 / (4.0 * q)));
            eprintln!(
                "zimm in-plane: S vs Lambda_T = 1/(4 eta q) (must fail), largest |z| = {:.2}",
                max_abs(&z)
            );
            assert!(
                max_abs(&z) > 4.0,
                "a wrong transverse mobility went undetected"
            );
        }
    }
}

/// Theory only: in a 256^2 box the finite-box fits over the default windows are
/// Frey–Nelson's harmonic exponents (alpha within 0.01 of 1/2 and 2/3), and the
/// in-plane algebraic exponent approaches the closed form p = k^2 kT (1/(2 mu +
/// lambda) + 1/mu)/(4 pi (2 - y)) from below: the local slope is
/// p <e^{-Gamma_min t} - e^{-Gamma_max t}> (docs/tethered.md), which at the
/// default window end t = 1/(3 Gamma_min) is down to e^{-1/3} = 0.72 of p. Rouse
/// (rates over 4 decades) must be within 5%; Zimm (rates over q_max/q_min only)
/// between 0.8 p and p.
#[test]
fn finite_box_fits_tend_to_frey_nelson() {
    for (label, kin, dt, want) in [("zimm", ZIMM, 0.15, 2.0 / 3.0), ("rouse", ROUSE, 0.1, 0.5)] {
        let text = scene(kin, dt, 5, 20000, 1, 1)
            .replace("n = 32\nlength = 32.0", "n = 256\nlength = 256.0")
            .replace("k = [100.0, 200.0]", "k = [50.0, 100.0]")
            .replace("max_lag = 100", "max_lag = 400");
        let secs = theory(&text, &[]);
        let s = section(&secs, "scattering");
        let a = data(s, "alpha_theory");
        eprintln!("{label} 256^2: alpha fits {a:?} vs {want:.4}");
        for &a in a {
            assert!((a - want).abs() < 0.01, "{label}: {a} vs {want}");
        }
        let s = section(&secs, "scattering_inplane");
        let (p, pa) = (data(s, "power_theory"), data(s, "power_asymptotic"));
        eprintln!("{label} 256^2: in-plane p fits {p:?} vs closed form {pa:?}");
        for (p, pa) in p.iter().zip(pa) {
            let r = p / pa;
            if label == "rouse" {
                assert!((r - 1.0).abs() < 0.05, "{label}: p {p} vs {pa}");
            } else {
                assert!(r > 0.8 && r <= 1.0, "{label}: p {p} vs {pa}");
            }
        }
    }
}
