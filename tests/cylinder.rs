//! Foltin's cylinder (docs/cylinder.md): deterministic rates against eq. 24,
//! stochastic rates and spectra against eq. 24 and kT/(A eps) by chi-square, every
//! stability boundary, `--allow-unstable` growth and Table I.
use crate::common::BIN;

use flicker::io::h5::read_f64;
use std::path::PathBuf;
use std::process::{Command, Output};

fn config(name: &str) -> String {
    format!("{}/configs/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn out(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flicker-cylinder-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(format!("{tag}.h5"))
}

fn flicker(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn run(scene: &str, tag: &str, set: &[&str]) -> (Output, PathBuf) {
    let o = out(tag);
    let mut a = vec!["run", scene, "--out", o.to_str().unwrap(), "--force"];
    for s in set {
        a.push("--set");
        a.push(s);
    }
    (flicker(&a), o)
}

fn data(p: &std::path::Path, name: &str) -> Vec<f64> {
    read_f64(p, &format!("modes/{name}")).unwrap().0
}

/// Wilson-Hilferty: the chi-square with k degrees of freedom exceeds this 4 sigma above its median.
fn chi2_limit(k: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + 4.0 * a.sqrt()).powi(3)
}

/// Deterministic relaxation: rates within 1 % of eq. 24, with and without
/// conservation, at a radius and kappa that are not 1 and dp inside the band.
#[test]
fn deterministic_rates_match_eq24() {
    let relax = config("cylinder-relax.toml");
    for (tag, set) in [
        ("relax", vec![]),
        ("relax-free", vec!["membrane.area_conservation=false"]),
        (
            "relax-scaled",
            vec![
                "cylinder.radius=2.5",
                "membrane.kappa=3.0",
                "membrane.pressure=-0.35",
            ],
        ),
    ] {
        let (o, p) = run(&relax, tag, &set);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (r, t) = (data(&p, "rate"), data(&p, "rate_theory"));
        assert!(r.len() > 30);
        for (a, b) in r.iter().zip(&t) {
            assert!((a / b - 1.0).abs() < 0.01, "{tag}: {a} vs {b}");
        }
    }
}

/// Stochastic ensemble: spectra and rates against theory, chi-square at 4 sigma.
/// Checked while developing: a noise variance 10 % too large gives spectrum
/// chi^2 = 1.7e4 for 18 modes (limit 53), and the mobility without the
/// conservation factor (K = 0 in eq. 12) gives rate chi^2 = 1.9e4.
#[test]
fn stochastic_spectra_and_rates() {
    for (tag, scene) in [
        ("stoch", "cylinder.toml"),
        ("stoch-free", "cylinder-free.toml"),
    ] {
        let (o, p) = run(&config(scene), tag, &["run.replicas=32", "run.steps=10000"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        for (m, e, t) in [
            ("S", "S_err", "S_theory"),
            ("rate", "rate_err", "rate_theory"),
        ] {
            let (m, e, t) = (data(&p, m), data(&p, e), data(&p, t));
            let chi: f64 = (0..m.len()).map(|j| ((m[j] - t[j]) / e[j]).powi(2)).sum();
            let lim = chi2_limit(m.len() as f64);
            assert!(
                chi < lim,
                "{tag}: chi^2 {chi} > {lim} for {} modes",
                m.len()
            );
        }
    }
}

fn pressure_run(dp: f64) -> Output {
    let o = out(&format!("dp{dp}"));
    flicker(&[
        "run",
        &config("cylinder-relax.toml"),
        "--set",
        &format!("membrane.pressure={dp}"),
        "--out",
        o.to_str().unwrap(),
        "--force",
        "--quiet",
    ])
}

/// Every boundary of the stable interval (-2, 1): inside runs, on it or beyond
/// refused (exit 2) naming the band and the fastest growing mode.
#[test]
fn stability_boundaries_refused_before_running() {
    for dp in [0.999, -1.999, 0.0] {
        let o = pressure_run(dp);
        assert!(
            o.status.success(),
            "dp {dp}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    for (dp, band) in [
        (1.0, "n = 0"),
        (1.5, "n = 0"),
        (-2.0, "n = +-1"),
        (-2.5, "n = +-1"),
        (-3.0, "|n| = 2"),
        (-8.0, "|n| = 3"),
    ] {
        let o = pressure_run(dp);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "dp {dp}: {err}");
        assert!(
            err.contains(band) && err.contains("membrane.pressure"),
            "{err}"
        );
        assert!(
            err.contains("fastest growing mode")
                || err.contains("no mode of this finite cylinder grows"),
            "{err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
    // On the boundary dp = 1 nothing of the finite cylinder grows (rate q^4 > 0), past it (0, 1) does.
    let o = pressure_run(1.0);
    assert!(String::from_utf8_lossy(&o.stderr).contains("no mode of this finite cylinder grows"));
}

/// `--allow-unstable`: deterministic growth, measured growth rate = eq. 24 to 1 %.
#[test]
fn allow_unstable_measures_growth() {
    let o = out("unstable");
    let r = flicker(&[
        "run",
        &config("cylinder-unstable.toml"),
        "--allow-unstable",
        "--out",
        o.to_str().unwrap(),
        "--force",
    ]);
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(text.contains("growth rates (measured vs eq. 24)"), "{text}");
    let (m, t) = (data(&o, "rate"), data(&o, "rate_theory"));
    assert!(t.iter().any(|x| *x < 0.0));
    for (a, b) in m.iter().zip(&t) {
        assert!((a / b - 1.0).abs() < 0.01, "{a} vs {b}");
    }
}

/// `flicker theory` prints Table I (dp = 0: 1, q^2; 2 q^2, q^2; 9, 4/5 x 9).
#[test]
fn theory_prints_table_i() {
    let o = out("theory");
    let r = flicker(&[
        "theory",
        &config("cylinder.toml"),
        "--out",
        o.to_str().unwrap(),
        "--force",
    ]);
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success());
    for row in [
        "0 peristaltic  1 + ...",
        "+-1 kink       2 q^2 + ...",
        "4/5 x 9 + ...",
    ] {
        assert!(text.contains(row), "{text}");
    }
    assert!(!data(&o, "rate_theory").is_empty());
}

/// A long deterministic run (fuzz D4: 20000 steps, where 28 of 43 amplitudes
/// would underflow): every rate is finite and equals eq. 24, each measured over
/// the steps before its amplitude left [1e-290, 1e290] (/modes/lag, reported).
#[test]
fn long_deterministic_run_measures_before_underflow() {
    let (o, p) = run(
        &config("cylinder-relax.toml"),
        "relax-long",
        &["run.steps=20000"],
    );
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!text.contains(" inf") && !text.contains("NaN"), "{text}");
    assert!(
        text.contains("measured over fewer than run.steps = 20000"),
        "{text}"
    );
    let (r, t) = (data(&p, "rate"), data(&p, "rate_theory"));
    for (a, b) in r.iter().zip(&t) {
        assert!(a.is_finite() && (a / b - 1.0).abs() < 1e-9, "{a} vs {b}");
    }
}

/// A deterministic dt at which a mode's amplitude underflows in one step is
/// refused before running (exit 2, one line naming dynamics.dt and the limit).
#[test]
fn deterministic_dt_beyond_floating_range_refused() {
    for cmd in ["run", "check"] {
        let o = out("relax-dt");
        let mut a = vec![
            cmd,
            "--set",
            "cylinder.max_n=64",
            "--set",
            "dynamics.dt=1e-4",
        ];
        let scene = config("cylinder-relax.toml");
        a.insert(1, &scene);
        if cmd == "run" {
            a.extend(["--out", o.to_str().unwrap(), "--force"]);
        }
        let r = flicker(&a);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{cmd}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(
            err.contains("dynamics.dt = 1e-4: must be < ln(1e290)/|rate|")
                && err.contains("(64, 8)")
                && err.contains("cylinder-relax.toml"),
            "{err}"
        );
    }
}

/// A stochastic run whose fastest modes relax in much less than one step (rate x
/// dt up to ~85 at dt = 1) has no measurable lagged correlation: exit 1 naming the
/// mode, no result file, instead of NaN rates.
#[test]
fn unmeasurable_rate_fails_without_result() {
    let o = out("stoch-coarse");
    let _ = std::fs::remove_file(&o);
    let r = flicker(&[
        "run",
        &config("cylinder.toml"),
        "--set",
        "dynamics.dt=1.0",
        "--set",
        "run.steps=200",
        "--out",
        o.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("rate not measurable") && err.contains("mode (n, m) = ("),
        "{err}"
    );
    assert!(!o.exists());
}
