//! Frey–Nelson tethered sheet (PHYSICS.md §6): the harmonic limit of all three
//! spectra against their closed forms, for every integrator that steps the
//! nonlinear model, and fluctuation–dissipation in the nonlinear regime.

use crate::common::*;

/// A small tethered scene: `dynamics` is the [dynamics] body after the kinetics.
fn tethered(kt: f64, mu: f64, dynamics: &str, run: &str, observe: &str) -> String {
    format!(
        "[membrane]\nmodel = \"tethered\"\nkappa = 1.0\nlame_mu = {mu:e}\nlame_lambda = {mu:e}\nkT = {kt:e}\n\n[box]\nn = 16\nlength = 8.0\n\n[dynamics]\nkinetics = \"rouse\"\nfriction = 1.0\n{dynamics}\n\n[run]\n{run}\n\n{observe}\n"
    )
}

fn spectrum_z(secs: &[flicker::observe::Section], name: &str, scale: f64) -> Vec<f64> {
    let s = section(secs, "spectrum");
    let th: Vec<f64> = data(s, &format!("{name}_theory"))
        .iter()
        .map(|t| t * scale)
        .collect();
    zscores(data(s, name), data(s, &format!("{name}_err")), &th)
}

/// kT = 1e-4 << kappa, mu: the nonlinear strain is ~1e-4 of the harmonic energy,
/// far below the errors, so S_hh, S_uL and S_uT follow kT/(kappa q^4),
/// kT/((2 mu + lambda) q^2) and kT/(mu q^2) for etd1 and etd2 (the harmonic part exact). The same data judged
/// against a theory 3% off must fail: the test can see an error of that size
/// (the spectra's errors are ~0.3-1% per bin).
#[test]
fn harmonic_limit_all_three_spectra_follow_the_closed_forms() {
    for (integ, dt) in [("etd2", 0.1), ("etd1", 0.1)] {
        let secs = run(
            &tethered(
                1e-4,
                1.0,
                &format!("integrator = \"{integ}\"\ndt = {dt:e}"),
                "steps = 4000\nequilibration = 0\nreplicas = 4\nseed = 21",
                "[observe.spectrum]\nevery = 4\nbins = 12",
            ),
            &[],
        );
        for name in ["S", "phonon_L", "phonon_T"] {
            assert_consistent(&spectrum_z(&secs, name, 1.0), &format!("{integ}: {name}"));
            if integ == "etd2" {
                assert_inconsistent(
                    &spectrum_z(&secs, name, 1.03),
                    &format!("{integ}: {name} against a theory 3% off"),
                );
            }
        }
        // kappa_R = kT/(q^4 S) is kappa here.
        let s = section(&secs, "spectrum");
        let z = zscores(
            data(s, "kappa_R"),
            data(s, "kappa_R_err"),
            data(s, "kappa_R_theory"),
        );
        assert_consistent(&z, &format!("{integ}: kappa_R"));
    }
}

/// Stochastic Heun is explicit in the harmonic part too: in the harmonic limit
/// each mode's stationary variance is kT/E times (2 - x)/(2 - x + x^2/2),
/// x = Lambda E dt (PHYSICS.md §7). On an 8x8 grid at x_max = 0.78 that bias is up
/// to 20%: all three spectra must follow the biased closed form, and must fail
/// against the unbiased one.
#[test]
fn heun_in_the_harmonic_limit_has_its_closed_form_bias() {
    let text = tethered(
        1e-4,
        1.0,
        "integrator = \"heun\"\ndt = 2e-3",
        "steps = 40000\nequilibration = 0\nreplicas = 4\nseed = 22",
        "[observe.spectrum]\nevery = 40\nbins = 6",
    )
    .replace("n = 16", "n = 8");
    let p = plan(&text, &[]);
    let secs = run_plan(&p);
    let bins =
        flicker::grid::Binning::new(&p.modes, p.scene.observe.spectrum.as_ref().unwrap().bins);
    let s = section(&secs, "spectrum");
    for (c, name) in ["S", "phonon_L", "phonon_T"].iter().enumerate() {
        let op = &p.ops[c];
        let biased = bins.average(|m| {
            let x = op.rates[m] * 2e-3;
            1e-4 / op.energy.data[m] * (2.0 - x) / (2.0 - x + 0.5 * x * x)
        });
        let (v, e) = (data(s, name), data(s, &format!("{name}_err")));
        assert_consistent(
            &zscores(v, e, &biased),
            &format!("heun: {name}, biased closed form"),
        );
        if *name == "S" {
            assert_inconsistent(
                &zscores(v, e, data(s, &format!("{name}_theory"))),
                "heun: S against the unbiased theory",
            );
        }
    }
}

/// Fluctuation–dissipation in the nonlinear regime: kT = 1, mu = lambda = 10 put
/// the thermal wave number q_th = 1.26 above q_min = 0.79 (forced: the four
/// shells |q| <= 4, all inside the nonlinear disc), so the spectrum is far
/// from harmonic (checked: it fails the harmonic closed form), yet the step
/// response measured with common random numbers (the twin carries the full
/// nonlinear force) equals (C(0) - C(t))/kT of the free trajectory. Judged
/// against 1.1 x (C(0) - C(t))/kT, i.e. a kT 10% off, the same data must fail.
/// The step matters: at dt = 0.005 the etd2 step bias of the explicit nonlinear
/// force shows as an FDT violation of 8 errors in the |q| = 4 shell (measured).
#[test]
fn fdt_holds_in_the_nonlinear_regime() {
    let secs = run(
        &tethered(
            1.0,
            10.0,
            "integrator = \"etd2\"\ndt = 0.0025",
            "steps = 12000\nequilibration = 2000\nreplicas = 12\nseed = 23",
            "[observe.spectrum]\nevery = 10\nbins = 8\n\n[observe.response]\namplitude = 0.05\nevery = 8\nmax_lag = 25\nq_max = 4.0",
        ),
        &[],
    );
    let s = section(&secs, "spectrum");
    assert_inconsistent(
        &zscores(data(s, "S"), data(s, "S_err"), data(s, "S_theory")),
        "nonlinear regime: S against the harmonic theory",
    );
    let r = section(&secs, "response");
    let nl = data(r, "t").len();
    let (rr, re, fc, fe) = (
        data(r, "R"),
        data(r, "R_err"),
        data(r, "from_correlation"),
        data(r, "from_correlation_err"),
    );
    let z = |scale: f64| -> Vec<f64> {
        // Lags within a bin are strongly correlated: one mid-window lag per bin.
        (0..rr.len())
            .filter(|i| i % nl == nl / 2)
            .map(|i| (rr[i] - scale * fc[i]) / (re[i].powi(2) + (scale * fe[i]).powi(2)).sqrt())
            .collect()
    };
    assert_consistent(&z(1.0), "nonlinear FDT, mid-window lag per bin");
    let zmax = (0..rr.len())
        .filter(|i| i % nl != 0)
        .map(|i| ((rr[i] - fc[i]) / (re[i].powi(2) + fe[i].powi(2)).sqrt()).abs())
        .fold(0.0f64, f64::max);
    eprintln!("nonlinear FDT: largest |z| over bins and lags = {zmax:.2}");
    assert!(zmax < 4.5, "nonlinear FDT violated by {zmax:.2} errors");
    assert_inconsistent(&z(1.1), "nonlinear FDT against a kT 10% off");
}

/// The two Metropolis-adjusted samplers at large steps (Fourier-accelerated
/// units, every harmonic rate 1): MALA at dt = 0.05 (acceptance ~0.78) and HMC
/// with 4 leapfrog steps of 0.4 (acceptance ~0.93 on h alone, 0.64 with explicit
/// phonons) sample the same exp(-H/kT) in
/// the nonlinear regime: all three spectra agree within errors, while both are
/// far from the harmonic theory (which the same comparison must reject). In
/// README: both also agree with etd2 at dt = 0.0025 within about 2 errors.
#[test]
fn mala_and_hmc_at_large_steps_sample_the_same_nonlinear_statics() {
    let nonlinear = |dynamics: &str, steps: u64, every: u64, seed: u64| {
        run(
            &tethered(
                1.0,
                10.0,
                dynamics,
                &format!("steps = {steps}\nequilibration = 200\nreplicas = 4\nseed = {seed}"),
                &format!("[observe.spectrum]\nevery = {every}\nbins = 8"),
            ),
            &[],
        )
    };
    let mala = nonlinear("integrator = \"mala\"\ndt = 0.05", 10000, 2, 41);
    let hmc = nonlinear("integrator = \"hmc\"\ndt = 0.4\nhmc_steps = 4", 2500, 1, 42);
    for (label, secs) in [("mala", &mala), ("hmc", &hmc)] {
        let s = section(secs, "sampler");
        let a = s.attrs.iter().find(|(n, _)| n == "acceptance").unwrap().1;
        eprintln!("{label}: acceptance {a:.3}");
        assert!(
            a > 0.3,
            "{label}: acceptance {a} (the step is meant to be large, not useless)"
        );
    }
    let (sm, sh) = (section(&mala, "spectrum"), section(&hmc, "spectrum"));
    for name in ["S", "phonon_L", "phonon_T"] {
        let e = format!("{name}_err");
        let z: Vec<f64> = data(sm, name)
            .iter()
            .zip(data(sm, &e))
            .zip(data(sh, name).iter().zip(data(sh, &e)))
            .map(|((a, ea), (b, eb))| (a - b) / (ea * ea + eb * eb).sqrt())
            .collect();
        assert_consistent(&z, &format!("mala vs hmc: {name}"));
        assert_inconsistent(
            &zscores(
                data(sm, name),
                data(sm, &e),
                data(sm, &format!("{name}_theory")),
            ),
            &format!("mala: {name} against the harmonic theory"),
        );
    }
}

/// z-scores of two independent measurements of the same channel.
fn zdiff(a: &flicker::observe::Section, b: &flicker::observe::Section, name: &str) -> Vec<f64> {
    let e = format!("{name}_err");
    data(a, name)
        .iter()
        .zip(data(a, &e))
        .zip(data(b, name).iter().zip(data(b, &e)))
        .map(|((x, ex), (y, ey))| (x - y) / (ex * ex + ey * ey).sqrt())
        .collect()
}

/// Phonons integrated out (the h-only effective quartic model, the default of
/// mala/hmc) against the full three-field model (`dynamics.phonons = "explicit"`)
/// in the nonlinear scene of the test above (q_th = 1.26 > q_min = 0.79): S_hh and
/// both phonon spectra (drawn exactly given h in the effective model) agree within
/// errors, by chi-square over the 8 bins, while both are far from the harmonic
/// theory. (A wrong Young modulus in the effective force is caught at O(1) by the
/// unit test `effective_force_is_the_full_model_at_the_phonon_minimum`; here the
/// errors are 0.7-1% per bin.)
#[test]
fn phonons_integrated_out_match_the_full_model() {
    let nonlinear = |phonons: &str, steps: u64, seed: u64| {
        let p = plan(
            &tethered(
                1.0,
                10.0,
                &format!("integrator = \"hmc\"\ndt = 0.4\nhmc_steps = 4\nphonons = \"{phonons}\""),
                &format!("steps = {steps}\nequilibration = 200\nreplicas = 4\nseed = {seed}"),
                "[observe.spectrum]\nevery = 1\nbins = 8",
            ),
            &[],
        );
        let text = p.describe(1);
        (run_plan(&p), text)
    };
    let (eff, eff_text) = nonlinear("auto", 2500, 51);
    let (full, full_text) = nonlinear("explicit", 3000, 52);
    assert!(
        eff_text.contains("phonons integrated out exactly"),
        "{eff_text}"
    );
    assert!(full_text.contains("phonons explicit"), "{full_text}");
    let (se, sf) = (section(&eff, "spectrum"), section(&full, "spectrum"));
    for name in ["S", "phonon_L", "phonon_T"] {
        assert_consistent(&zdiff(se, sf, name), &format!("h-only vs full: {name}"));
        assert_inconsistent(
            &zscores(
                data(se, name),
                data(se, &format!("{name}_err")),
                data(se, &format!("{name}_theory")),
            ),
            &format!("h-only: {name} against the harmonic theory"),
        );
    }
}

/// One loop (docs/tethered.md): kT = 0.05, mu = lambda = 10 put q_th = 0.28 well
/// below q_min = 0.79, so kappa_R - kappa is small (7% in the first shell, with
/// 0.4% errors) and the second-order terms ((q_th/q)^4 ~ 0.5%) are about one
/// error. kappa_R measured in the shells inside the nonlinear disc must follow
/// kappa + Sigma_lattice(q)/q^4 (the discrete model's one-loop sum, which tends to
/// 3 kT Y/(16 pi kappa q^2)); the prefactor is confirmed because the same data
/// reject 3/(8 pi) (twice the correction), 1/(16 pi) (a third) and the harmonic kappa.
#[test]
fn one_loop_rigidity_has_the_prefactor_3_over_16_pi() {
    let secs = run(
        &tethered(
            0.05,
            10.0,
            "integrator = \"hmc\"\ndt = 0.4\nhmc_steps = 4",
            "steps = 6000\nequilibration = 200\nreplicas = 4\nseed = 53",
            "[observe.spectrum]\nevery = 1\nbins = 8",
        ),
        &[],
    );
    let s = section(&secs, "spectrum");
    let (k, e, one) = (
        data(s, "kappa_R"),
        data(s, "kappa_R_err"),
        data(s, "kappa_R_one_loop"),
    );
    let kappa = data(s, "kappa_R_theory");
    let with_prefactor = |f: f64| -> Vec<f64> {
        one.iter()
            .zip(kappa)
            .map(|(o, k0)| k0 + f * (o - k0))
            .collect()
    };
    // Shells the coupling reaches (the one-loop correction is nonzero there).
    let inside: Vec<usize> = (0..k.len()).filter(|&i| one[i] > kappa[i]).collect();
    assert!(inside.len() >= 3, "{inside:?}");
    let z = |th: &[f64]| -> Vec<f64> { inside.iter().map(|&i| (k[i] - th[i]) / e[i]).collect() };
    assert_consistent(&z(&with_prefactor(1.0)), "kappa_R vs one loop 3/(16 pi)");
    assert_inconsistent(&z(&with_prefactor(2.0)), "kappa_R vs 3/(8 pi)");
    assert_inconsistent(&z(&with_prefactor(1.0 / 3.0)), "kappa_R vs 1/(16 pi)");
    assert_inconsistent(&z(kappa), "kappa_R vs harmonic kappa");
}

/// Anomalous regime, test-sized (48², kT Y/kappa^2 = 80, q_th = 2.18 above the
/// disc radius 2.09): eta_b fitted over the rule's range [2 (2 pi/L), q_disc/2] =
/// [0.26, 1.05] lies within 0.82 +- 0.06 with a jackknife error below 0.03
/// (measured 0.823 +- 0.008; the benchmark config gives the 128² value in README).
/// The test can fail: the same fit at kT = 1 (q_th = 1.26, range up to q_th/2 but
/// starting at only 0.16 q_th) measured 0.762 +- 0.005 on 64², outside the band —
/// the effective exponent approaches eta_b only well below q_th.
#[test]
fn anomalous_exponent_in_a_test_sized_sheet() {
    let text = tethered(
        3.0,
        10.0,
        "integrator = \"hmc\"\ndt = 0.1\nhmc_steps = 15",
        "steps = 800\nequilibration = 200\ninitial = \"flat\"\nreplicas = 4\nseed = 61",
        "[observe.spectrum]\nevery = 1\nbins = 24",
    )
    .replace("n = 16", "n = 48")
    .replace("length = 8.0", "length = 48.0");
    let secs = run(&text, &[]);
    let a = section(&secs, "anomalous");
    let (eta, err) = (data(a, "eta")[0], data(a, "eta_err")[0]);
    let (lo, hi) = (data(a, "q_min")[0], data(a, "q_max")[0]);
    eprintln!("eta_b = {eta:.4} +- {err:.4} over [{lo:.4}, {hi:.4}]");
    assert!((lo - 4.0 * std::f64::consts::PI / 48.0).abs() < 1e-9);
    assert!(hi <= 0.5 * 16.0 * 2.0 * std::f64::consts::PI / 48.0 + 1e-9);
    assert!(err > 0.0 && err < 0.03, "eta_err = {err}");
    assert!((eta - 0.82).abs() < 0.06, "eta_b = {eta} +- {err}");
}

/// `run.presample`: a Langevin run started from HMC-presampled states is in the
/// nonlinear equilibrium from its first step. Sheet: 16^2, grid spacing 1, kT = 2,
/// kappa = 1, mu = lambda = 10 (q_th = 1.78 > q_min = 0.39: every coupled mode
/// anomalous), Zimm, etd2 dt = 0.02 (the step validated against HMC at 32^2);
/// slowest anomalous relaxation 1/Gamma ~ 20. Measured right after the
/// start (t = 0 .. 10, 64 replicas), the three spectra agree with an independent
/// HMC statics run by chi-square. Must fail, and does: the same run from the
/// harmonic draw (no presampling), whose slowest shell is still relaxing from the
/// harmonic amplitude (z > 4 there; over all 8 shells the chi-square is diluted).
#[test]
fn presampled_langevin_start_is_in_the_nonlinear_equilibrium() {
    let sheet = |dynamics: &str, run: &str| {
        format!(
            "[membrane]\nmodel = \"tethered\"\nkappa = 1.0\nlame_mu = 10.0\nlame_lambda = 10.0\nkT = 2.0\n\n[box]\nn = 16\nlength = 16.0\n\n[dynamics]\n{dynamics}\n\n[run]\n{run}\n\n[observe.spectrum]\nevery = 5\nbins = 8\n"
        )
    };
    let statics = run(
        &sheet(
            "kinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"hmc\"\ndt = 0.1\nhmc_steps = 15",
            "steps = 2000\nequilibration = 100\nreplicas = 8\nseed = 61",
        ),
        &[],
    );
    let langevin = |presample: &str, seed: u64| {
        run(
            &sheet(
                "kinetics = \"zimm\"\nviscosity = 1.0\nintegrator = \"etd2\"\ndt = 0.02",
                &format!(
                    "steps = 500\nequilibration = 0\nreplicas = 64\nseed = {seed}\n{presample}"
                ),
            ),
            &[],
        )
    };
    let pre = langevin(
        "presample = 100\npresample_dt = 0.1\npresample_steps = 15",
        62,
    );
    let cold = langevin("", 63);
    // The presampling's acceptance is in the file: one fraction per replica,
    // the error from their spread (100 trajectories each: ~sqrt(a(1-a)/100)/8).
    let acc = data(section(&pre, "presample"), "acceptance");
    assert!(
        acc[0] > 0.5 && acc[0] <= 1.0,
        "presample acceptance {acc:?}"
    );
    assert!(
        acc[1] > 0.0 && acc[1] < 0.05,
        "presample acceptance error {acc:?}"
    );
    assert!(!cold.iter().any(|s| s.group == "presample"));
    let ss = section(&statics, "spectrum");
    for name in ["S", "phonon_L", "phonon_T"] {
        assert_consistent(
            &zdiff(section(&pre, "spectrum"), ss, name),
            &format!("presampled etd2 vs hmc: {name}"),
        );
    }
    // The slowest shell (q_min only) is where a harmonic start is off: its
    // harmonic amplitude kT/(kappa q^4) is kappa_R/kappa times the anomalous one
    // and relaxes over 1/Gamma ~ 20, longer than the measured window.
    let z0 = |secs: &[flicker::observe::Section]| zdiff(section(secs, "spectrum"), ss, "S")[0];
    let (zp, zc) = (z0(&pre), z0(&cold));
    eprintln!("slowest shell: presampled z = {zp:.2}, from the harmonic draw z = {zc:.2}");
    assert!(
        zp.abs() < 4.0,
        "presampled: slowest shell off by {zp:.2} errors"
    );
    assert!(
        zc > 4.0,
        "from the harmonic draw (must fail): slowest shell only {zc:.2} errors high"
    );
}

/// A tethered Langevin run whose explicit nonlinear force is unstable at its
/// step (stiff Lame moduli; the harmonic part is exact, so no harmonic limit
/// applies) stops with exit code 1 naming the file, step, mode and that cause,
/// with the key to change, and leaves no file. Must fail, and did: before the
/// cause was named, the message blamed the floating-point range.
#[test]
fn unstable_nonlinear_step_names_the_cause_and_writes_nothing() {
    let (code, err, left) = run_cli_in_tmp(
        "nl-blowup",
        "stiff.toml",
        "[membrane]\nmodel = \"tethered\"\nkappa = 1.0\nlame_mu = 1e10\nlame_lambda = 1e10\nkT = 1.0\n\n[box]\nn = 16\nlength = 16.0\n\n[dynamics]\nkinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"etd2\"\ndt = 0.02\n\n[run]\nsteps = 2000\nreplicas = 1\nseed = 1\n\n[observe.spectrum]\nevery = 10\n",
    );
    assert_eq!(code, Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    for needle in [
        "stiff.toml",
        "by step",
        "mode k = ",
        "nonlinear force, explicit in etd2",
        "dynamics.dt",
        "hmc",
    ] {
        assert!(err.contains(needle), "missing {needle:?} in: {err}");
    }
    assert!(left.is_empty(), "a result file was written: {left:?}");
}

/// Adiabatic phonons (`dynamics.phonons = "integrated"` with etd2: h alone, with the
/// force of H_eff, u drawn afresh given h at every observation) are the limit of
/// explicit phonons whose in-plane friction goes to zero. In the nonlinear scene
/// above (Rouse, zeta = 1): the adiabatic run samples the statics of hmc in all
/// three spectra, and its fitted height relaxation rates agree bin by bin with an
/// explicit run whose phonons are 20x faster (zeta_u = 0.05, at a quarter of the
/// step: at dt = 0.0025 that run's S_hh is 2-8 % low, 8 errors). Must fail, and
/// does: the same rates against explicit phonons 5x slower (zeta_u = 5, whose
/// slaved strain lags the heights and stretches their decay: rates 5-25 % lower).
#[test]
fn adiabatic_phonons_are_the_limit_of_fast_phonons() {
    let langevin = |dynamics: &str, every: u64, steps: u64, replicas: u64, seed: u64| {
        let text = tethered(
            1.0,
            10.0,
            &format!("integrator = \"etd2\"\n{dynamics}"),
            &format!(
                "steps = {steps}\nequilibration = {}\nreplicas = {replicas}\nseed = {seed}",
                5 * every * 100
            ),
            &format!(
                "[observe.spectrum]\nevery = {every}\nbins = 8\n\n[observe.correlation]\nevery = {every}\nmax_lag = 100"
            ),
        );
        let p = plan(&text, &[]);
        (run_plan(&p), p.describe(1))
    };
    let (adiabatic, text) = langevin("dt = 0.0025\nphonons = \"integrated\"", 4, 40000, 8, 71);
    assert!(text.contains("adiabatic phonons"), "{text}");
    let (fast, _) = langevin("dt = 0.000625\nfriction_inplane = 0.05", 16, 120000, 4, 72);
    let (slow, _) = langevin("dt = 0.0025\nfriction_inplane = 5.0", 4, 40000, 4, 73);
    let hmc = run(
        &tethered(
            1.0,
            10.0,
            "integrator = \"hmc\"\ndt = 0.4\nhmc_steps = 4",
            "steps = 5000\nequilibration = 200\nreplicas = 4\nseed = 74",
            "[observe.spectrum]\nevery = 1\nbins = 8",
        ),
        &[],
    );
    let (sa, sh) = (section(&adiabatic, "spectrum"), section(&hmc, "spectrum"));
    for name in ["S", "phonon_L", "phonon_T"] {
        assert_consistent(
            &zdiff(sa, sh, name),
            &format!("adiabatic etd2 vs hmc: {name}"),
        );
    }
    let ca = section(&adiabatic, "correlation");
    // Bins that decay within one lag have no rate (NaN): compare the fitted ones.
    let rates = |other: &[flicker::observe::Section]| -> Vec<f64> {
        let z = zdiff(ca, section(other, "correlation"), "rate");
        z.into_iter().filter(|z| z.is_finite()).collect()
    };
    assert_consistent(
        &rates(&fast),
        "adiabatic vs explicit fast phonons (zeta_u = 0.05): height rates",
    );
    assert_inconsistent(
        &rates(&slow),
        "adiabatic vs explicit slow phonons (zeta_u = 5): height rates",
    );
}
