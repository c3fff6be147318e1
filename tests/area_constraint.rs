//! Nearly planar sheet under a global area constraint (issue 9, Foltin section III,
//! docs/area-constraint.md): exact area conservation of the deterministic run, the
//! bump's L(t) against the continuum solution and its effective exponent (below
//! 1/4 and approaching it with the constraint, 1/4 without), the kinetics-weighted
//! multiplier for Zimm, the fixed-area spectrum against fixed tension, and the
//! exact fixed-area theory in cases with closed forms.
use crate::common::*;

use flicker::area::{self, step::Sheet, theory};
use flicker::observe::Section;
use flicker::scene::area::{AreaScene, parse_area};

fn scene(text: &str, set: &[&str]) -> AreaScene {
    let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    parse_area(text, "test.toml", "test", &o).unwrap_or_else(|e| panic!("scene: {e}"))
}

/// w = 1 on a = 0.5 (|h_q|^2 ~ exp(-39) at the grid's edge), box 256 w. The constrained
/// bump sends its excess area far out (the low-q modes grow while sigma < 0), so the
/// box must be much wider than L(t): measured against the continuum solution, L(t)
/// differs by 2e-3 in a 128 w box, 2e-5 at 192 w and 7e-8 at 256 w (t_end = 2.1e3).
const BUMP: &str = r#"[membrane]
kappa = 1.0
area_constraint = true

[box]
n = 512
length = 256.0

[dynamics]
kinetics = "rouse"
friction = 1.0
dt = 0.001
dt_relative = 0.01
noise = false

[run]
steps = 1100
initial = "gaussian-bump"
bump_width = 1.0
bump_height = 0.05

[observe.bump]
every = 10
"#;

fn bump(set: &[&str]) -> Section {
    area::run_bump(&scene(BUMP, set))
}

fn series<'a>(s: &'a Section, name: &str) -> &'a [f64] {
    data(s, name)
}

fn attr(s: &Section, name: &str) -> f64 {
    s.attrs
        .iter()
        .find(|a| a.0 == name)
        .unwrap_or_else(|| panic!("no attribute {name}"))
        .1
}

/// The deterministic run conserves the excess area to 1e-10 relative after every
/// step (Newton on the exact-step area equation to 1e-13), for Rouse and for Zimm,
/// and its multiplier agrees with the lowest-order moment formula (Foltin eq. 31,
/// kinetics-weighted: sigma_0 = -kappa sum Lambda q^6 |h|^2 / sum Lambda q^4 |h|^2) up to the
/// O(dt) of holding sigma over a step. A Zimm run judged by the unweighted Rouse
/// formula -kappa M3/M2 instead fails the same check (shown below).
#[test]
fn deterministic_area_conserved_and_sigma_is_the_weighted_moment_ratio() {
    for kin in ["rouse", "zimm"] {
        let text = if kin == "zimm" {
            BUMP.replace("friction = 1.0\n", "viscosity = 0.25\n")
                .replace("kinetics = \"rouse\"", "kinetics = \"zimm\"")
        } else {
            BUMP.to_string()
        };
        let s = scene(&text, &["run.steps=400"]);
        let b = area::run_bump(&s);
        let dev = attr(&b, "area_max_rel_dev");
        assert!(dev < 1e-10, "{kin}: excess area drifts by {dev:e}");
        let sig = series(&b, "sigma");
        let sig0 = series(&b, "sigma_moments");
        // sigma held over [t, t + dt] vs sigma_0 at t + dt: they differ by about
        // (d sigma/dt) dt/2 ~ sigma dt_relative/2 (sigma ~ t^(-1/2) on the geometric steps).
        for (i, (a, c)) in sig.iter().zip(sig0).enumerate().skip(5) {
            let rel = (a / c - 1.0).abs();
            assert!(
                rel < 0.02,
                "{kin}: step {i}: Newton sigma {a:e} vs moment formula {c:e} (rel {rel:e})"
            );
        }
        if kin == "zimm" {
            // The Rouse formula (plain moments) is not the Zimm multiplier.
            let (ms, sh) = area::sheet(&s);
            let h = flicker::area::bump::initial(&ms.q, 1.0, 0.05);
            let plain =
                -flicker::area::bump::moment(&sh, &h, 3) / flicker::area::bump::moment(&sh, &h, 2);
            let weighted = flicker::area::step::sigma_moments(&sh, &h);
            assert!(
                (plain / weighted - 1.0).abs() > 0.1,
                "the weighted and plain moment ratios should differ for Zimm: {plain:e} vs {weighted:e}"
            );
        }
    }
}

/// L(t) of the constrained bump follows the continuum solution of Foltin's eq. 32
/// (radial quadrature and RK4 for S(t) = int sigma, computed from the scene alone);
/// its effective exponent stays below 1/4 and rises towards it (the log correction
/// of eq. 45), while without the constraint it reaches 1/4 within the derived
/// tolerance. Tolerances:
/// - free bump: exponent = 1/4 - (J2 - J1) tau/4 + O(tau^2), tau = w^2/sqrt(2 Lambda kappa t),
///   J1 = Gamma(3/2), J2 = 1/Gamma(3/2) (moments of exp(-x^4)); so 1/4 - e <= 0.0606 tau
///   (+10 % for the O(tau^2) term and the centred difference).
/// - constrained: 1/4 - e = 1/(4 ln(t/t0)) asymptotically, ~0.03 here; the test asks
///   for a deficit at the last time at least 5 times the free bound, and a rise over
///   the last decade of t.
/// - L against the continuum: the periodic box and the piecewise-constant sigma; the
///   measured worst difference is 7e-8 (constrained) and 3e-4 (free: its exponent ends
///   higher, so its L is wider), the bounds 1e-6 and 1e-3.
#[test]
fn bump_spreads_with_a_log_correction_only_under_the_constraint() {
    let con = bump(&[]);
    let free = bump(&["membrane.area_constraint=false"]);
    for (name, b, tol) in [("constrained", &con, 1e-6), ("free", &free, 1e-3)] {
        let d = attr(b, "L_max_rel_diff");
        assert!(d < tol, "{name}: L(t) differs from the continuum by {d:e}");
    }
    let t = series(&con, "t");
    let n = t.len();
    let te = t[n - 2];
    let tau = 1.0 / (2.0 * te).sqrt();
    let bound = 0.0606 * tau * 1.1;
    let ef = series(&free, "exponent")[n - 2];
    assert!(
        ef <= 0.25 && 0.25 - ef <= bound,
        "free bump: exponent {ef} at t = {te:e}, expected within {bound:e} below 1/4"
    );
    let ec = series(&con, "exponent");
    // From t = 10 on, the constrained exponent stays below 1/4 and below the free one.
    let ef_all = series(&free, "exponent");
    for i in 1..n - 1 {
        if t[i] > 10.0 {
            assert!(
                ec[i] < 0.25 && ec[i] < ef_all[i],
                "t = {:e}: constrained exponent {} vs free {}",
                t[i],
                ec[i],
                ef_all[i]
            );
        }
    }
    assert!(
        0.25 - ec[n - 2] > 5.0 * bound,
        "constrained exponent {} at t = {te:e}: no log correction visible (free bound {bound:e})",
        ec[n - 2]
    );
    // Rising over the last decade of t (approaching 1/4 from below).
    let i_dec = (1..n - 1).find(|&i| t[i] >= te / 10.0).unwrap();
    assert!(
        ec[n - 2] > ec[i_dec] + 1e-3,
        "constrained exponent does not rise: {} at t = {:e}, {} at t = {te:e}",
        ec[i_dec],
        t[i_dec],
        ec[n - 2]
    );
    // Foltin's 1/B = Lambda kappa t Q1^2 grows like ln(t)/2: its slope per ln t over the
    // last decade is near 1/2 (the asymptotic value; corrections ~1/ln t) with the
    // constraint and near 0 without (1/B -> Gamma(3/2)^2/2).
    let slope = |b: &Section| {
        let l = series(b, "L");
        let ib = |i: usize| t[i] / l[i].powi(4);
        (ib(n - 2) - ib(i_dec)) / (t[n - 2] / t[i_dec]).ln()
    };
    let (sc, sf) = (slope(&con), slope(&free));
    assert!(
        sc > 0.3 && sc < 0.7 && sf.abs() < 0.02,
        "d(1/B)/d ln t: constrained {sc}, free {sf}"
    );
}

/// Stochastic fixed area next to fixed tension at the saddle tension sigma*
/// (the tension whose mean area is the target): both spectra are judged against
/// their own theory by chi-square (4-sigma Wilson-Hilferty), and the fixed-area run
/// against the fixed-tension spectrum too, which it must fail: in this 8x8 box the
/// two lowest shells carry most of the area's variance, so the constraint lowers
/// S(q_min) by 6.7 % and raises the next shells by ~4 % (exact theory), ~10 error
/// bars here. Two deliberate errors are caught: the fixed-tension theory, and
/// leaving out the Fixman term (1.6 % too much area in the stiff modes). The step is
/// first order in dt for the fixed-area statics: at dt = 0.01 (stiffest rate x dt =
/// 3.9) the stiff bins sit 0.5 % low and chi^2 = 85 for 14 bins (rejected); at
/// dt = 0.005 the bias is below the errors (chi^2 = 21 with 4x this test's data).
#[test]
fn fixed_area_spectrum_differs_from_fixed_tension_in_the_lowest_modes() {
    let text = r#"[membrane]
kappa = 1.0
kT = 1.0
area_constraint = true
excess_area = 0.15114

[box]
n = 8
length = 8.0

[dynamics]
kinetics = "rouse"
friction = 1.0
dt = 0.005

[run]
steps = 30000
equilibration = 2000
replicas = 16
seed = 7

[observe.spectrum]
every = 10
"#;
    let fa = scene(text, &[]);
    let secs = area::run_stochastic(&fa);
    let sp = section(&secs, "spectrum");
    let ar = section(&secs, "area");
    assert!(
        attr(ar, "area_max_rel_dev") < 1e-10,
        "stochastic fixed area drifts: {:e}",
        attr(ar, "area_max_rel_dev")
    );
    let z = &sp.z.iter().find(|z| z.0 == "S").unwrap().1;
    let zft = &sp.z.iter().find(|z| z.0 == "S_fixed_tension").unwrap().1;
    eprintln!("{}{}", sp.report, ar.report);
    let (k, c, rms, wh) = chi2(z);
    assert!(
        wh.abs() < 4.0,
        "fixed area vs its theory: chi2 {c:.1} for {k} bins (rms z {rms:.2}, WH {wh:.2})"
    );
    let (_, cft, _, whft) = chi2(zft);
    assert!(
        zft[0] < -4.0 && whft > 4.0,
        "fixed area vs fixed tension: lowest bin z {:.2}, chi2 {cft:.1} (WH {whft:.2}): the difference is not resolved",
        zft[0]
    );
    // The deliberate error: without the Fixman term the projection samples the surface
    // measure, which favours area in the stiff modes (~1/(2N) = 1.6 % per mode here).
    let plain = area::run_stochastic_with(&scene(text, &["run.steps=8000"]), false);
    let zp = &section(&plain, "spectrum")
        .z
        .iter()
        .find(|z| z.0 == "S")
        .unwrap()
        .1;
    let (_, cp, _, whp) = chi2(zp);
    assert!(
        whp > 4.0,
        "without the Fixman term the fixed-area theory should fail: chi2 {cp:.1} (WH {whp:.2})"
    );
    // Fixed tension at sigma*: its own theory, and the lowest bins differ from the
    // fixed-area run by more than their combined errors.
    let sigma = attr(ar, "sigma_saddle");
    let ft_text = text.replace(
        "area_constraint = true\nexcess_area = 0.15114\n",
        &format!("area_constraint = false\ntension = {sigma:e}\n"),
    );
    let ft = scene(&ft_text, &[]);
    let fsecs = area::run_stochastic(&ft);
    let fsp = section(&fsecs, "spectrum");
    let fz = &fsp.z.iter().find(|z| z.0 == "S").unwrap().1;
    let (k2, c2, rms2, wh2) = chi2(fz);
    assert!(
        wh2.abs() < 4.0,
        "fixed tension vs kT/E: chi2 {c2:.1} for {k2} bins (rms z {rms2:.2})"
    );
    // Run against run: the measured differences agree with the predicted ones
    // (exact fixed-area minus fixed-tension theory) and are not zero. The lowest bins
    // alone do not resolve it (the fixed-tension run's q_min error is ~3 %); the stiff
    // bins, with 0.1-0.5 % errors in both runs, do.
    let (sa, ea) = (data(sp, "S"), data(sp, "S_err"));
    let (ta, tf) = (data(sp, "S_theory"), data(sp, "S_fixed_tension"));
    let (sb, eb) = (data(fsp, "S"), data(fsp, "S_err"));
    let zd: Vec<f64> = (0..sa.len())
        .map(|i| ((sa[i] - sb[i]) - (ta[i] - tf[i])) / ea[i].hypot(eb[i]))
        .collect();
    let z0: Vec<f64> = (0..sa.len())
        .map(|i| (sa[i] - sb[i]) / ea[i].hypot(eb[i]))
        .collect();
    let (kd, cd, _, whd) = chi2(&zd);
    let (_, c0, _, wh0) = chi2(&z0);
    assert!(
        whd.abs() < 4.0 && wh0 > 4.0,
        "fixed area minus fixed tension: chi2 {cd:.1} for {kd} bins against the predicted difference (WH {whd:.2}), {c0:.1} against none (WH {wh0:.2})"
    );
}

fn sheet_of(q2: Vec<f64>, weight: Vec<f64>) -> Sheet {
    let n = q2.len();
    Sheet {
        mobility: vec![1.0; n],
        n_complex: weight.iter().filter(|w| **w == 1.0).count(),
        q2,
        weight,
        kappa: 1.0,
        kt: 1.0,
        area: 1.0,
    }
}

/// The exact fixed-area theory (contour integral) against closed forms: equal
/// shares (the conditional law is uniform on the simplex: each mean alpha_0/N), two
/// exponential modes (E[y1 | y1 + y2 = a] = 1/c - a/(e^{ca} - 1), c = 1/theta1 - 1/theta2),
/// the sum rule sum_j k_j q_j^2 S_j = alpha_0, and the 1/N expansion for many modes.
#[test]
fn fixed_area_theory_matches_closed_forms() {
    let sh = sheet_of(vec![2.0; 10], vec![1.0; 10]);
    let s = theory::fixed_area_spectrum(&sh, 3.0);
    for x in &s {
        assert!((x * 2.0 / 0.3 - 1.0).abs() < 1e-7, "equal shares: {x}");
    }
    let sh = sheet_of(vec![1.0, 3.0], vec![1.0, 1.0]);
    let a = 0.7;
    let s = theory::fixed_area_spectrum(&sh, a);
    let sig = theory::saddle_tension(&sh, a);
    let (t1, t2) = (1.0 / (1.0 + sig), 1.0 / (3.0 + sig));
    let c = 1.0 / t1 - 1.0 / t2;
    let y1 = 1.0 / c - a / ((c * a).exp() - 1.0);
    // Two modes leave a slowly decaying, oscillating tail (|e^G| ~ 1/u^2) where the
    // trapezoid rule is only second order: 1e-4 here; many modes decay like a Gaussian.
    assert!(
        (s[0] * 1.0 / y1 - 1.0).abs() < 1e-4,
        "two modes: {} vs closed form {y1}",
        s[0]
    );
    assert!((s[0] * 1.0 + s[1] * 3.0 - a).abs() < 1e-4 * a);
    // Many modes: exact and first order agree to O(1/N^2).
    let q2: Vec<f64> = (1..=400).map(|i| 0.05 * i as f64).collect();
    let mut w = vec![1.0; 400];
    w[399] = 0.5;
    let sh = sheet_of(q2, w);
    let a0 = theory::mean_area(&sh, 0.3);
    let ex = theory::fixed_area_spectrum(&sh, a0);
    let fo = theory::fixed_area_first_order(&sh, a0);
    let sum: f64 = ex
        .iter()
        .zip(&sh.q2)
        .zip(&sh.weight)
        .map(|((s, q), k)| s * q * k)
        .sum();
    assert!((sum / a0 - 1.0).abs() < 1e-9, "sum rule: {sum} vs {a0}");
    let ft = theory::fixed_tension_spectrum(&sh, theory::saddle_tension(&sh, a0));
    let corr = (fo[0] / ft[0] - 1.0).abs();
    let miss = (ex[0] / fo[0] - 1.0).abs();
    assert!(
        corr > 1e-3 && miss < 0.2 * corr,
        "first order: correction {corr:e}, exact minus first order {miss:e}"
    );
}

/// The command line: an area scene runs and writes /bump/* (t, L, exponent and the
/// theory); `--replicas` and `--checkpoint` are refused with exit 2, as for cylinder scenes.
#[test]
fn command_line_bump_output_and_refusals() {
    let dir = std::env::temp_dir().join(format!("flicker-area-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene_file = dir.join("bump.toml");
    std::fs::write(
        &scene_file,
        BUMP.replace("n = 256", "n = 64")
            .replace("length = 128.0", "length = 32.0")
            .replace("steps = 1100", "steps = 300"),
    )
    .unwrap();
    let out = dir.join("bump.h5");
    let o = std::process::Command::new(BIN)
        .args([
            "run",
            scene_file.to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.exists());
    let bytes = std::fs::read(&out).unwrap();
    let has = |s: &str| bytes.windows(s.len()).any(|w| w == s.as_bytes());
    for d in ["L_theory", "exponent", "L_asymptotic", "sigma_moments"] {
        assert!(has(d), "no dataset {d} in the output");
    }
    for flag in [vec!["--replicas", "0..1"], vec!["--checkpoint", "x.ck"]] {
        let o = std::process::Command::new(BIN)
            .args([
                "run",
                scene_file.to_str().unwrap(),
                "--force",
                "--out",
                out.to_str().unwrap(),
            ])
            .args(&flag)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag:?}: {err}");
        assert!(
            err.contains(flag[0]) && err.contains("not supported"),
            "{err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The free bump run far past the time where L(t) reaches the box (fuzz U6: t ~ 1.6e7
/// on a 32-wide box): every mode decays out of the floating-point range. The run stops
/// with exit 1 saying underflow (not "left the linear regime") and writes nothing.
#[test]
fn free_bump_underflow_is_named() {
    let dir = std::env::temp_dir().join(format!("flicker-area-uf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("uf.h5");
    let scene = format!("{}/configs/area-bump.toml", env!("CARGO_MANIFEST_DIR"));
    let o = std::process::Command::new(BIN)
        .args(["run", &scene, "--out", out.to_str().unwrap()])
        .args([
            "--set",
            "membrane.area_constraint=false",
            "--set",
            "box.n=64",
        ])
        .args(["--set", "box.length=32", "--set", "run.steps=2000"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("underflowed") && !err.contains("linear regime"),
        "{err}"
    );
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}
