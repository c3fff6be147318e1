//! `flicker tradeoff`: the exact integrator stays within its noise floor at every
//! dt, Euler–Maruyama's measured bias is its closed form, a dt beyond the stability
//! limit is recorded as unstable, the CSV has its columns and rows, bad flags exit 2.
//!
//! Small scene (16^2, Zimm under tension, rates within a factor 64), so every
//! sweep here takes well under a second of simulation.
use crate::common::BIN;

use flicker::scene::IntegratorKind::{self, EulerMaruyama, Exact, Heun};
use flicker::tradeoff::{Base, COLUMNS, Row};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// Rates from 0.41 (slowest) to 26.3 (stiffest); EM and Heun are stable for dt < 0.0760.
/// Per replica 200 time units (about 80 slowest relaxation times), observed every 0.2.
const SCENE: &str = r#"
[membrane]
kappa = 1.0
tension = 4.0

[box]
n = 16
length = 16.0

[dynamics]
kinetics = "zimm"
viscosity = 1.0
integrator = "exact"
dt = 0.01

[run]
steps = 20000
replicas = 8
seed = 42

[observe.spectrum]
every = 20

[observe.correlation]
every = 20
max_lag = 10
"#;

/// A fresh folder holding the scene file.
fn setup(tag: &str) -> (PathBuf, PathBuf) {
    let d = std::env::temp_dir().join(format!("flicker-tradeoff-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let scene = d.join("small.toml");
    std::fs::write(&scene, SCENE).unwrap();
    (d, scene)
}

fn sweep(scene: &Path, sets: &[&str], kinds: &[IntegratorKind], dts: &[f64]) -> (Base, Vec<Row>) {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let base = Base::load(scene, &sets).unwrap_or_else(|e| panic!("load: {e}"));
    let rows = base
        .sweep(kinds, dts, &mut |m| eprintln!("{m}"))
        .unwrap_or_else(|e| panic!("sweep: {e}"))
        .rows;
    (base, rows)
}

/// Upper tail of the standard normal, 1 - Phi(x), from erfc (Numerical Recipes'
/// Chebyshev fit, relative error < 1.2e-7).
fn normal_tail(x: f64) -> f64 {
    let z = x.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.5 * z);
    let erfc = t
        * (-z * z - 1.26551223
            + t * (1.00002368
                + t * (0.37409196
                    + t * (0.09678418
                        + t * (-0.18628806
                            + t * (0.27886807
                                + t * (-1.13520398
                                    + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277)))))))))
            .exp();
    if x >= 0.0 {
        0.5 * erfc
    } else {
        1.0 - 0.5 * erfc
    }
}

/// x with 1 - Phi(x) = p (bisection).
fn normal_quantile_upper(p: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 40.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if normal_tail(mid) > p {
            lo = mid
        } else {
            hi = mid
        }
    }
    lo
}

/// The threshold on s_err_max / noise_floor for the exact integrator, derived.
///
/// In bin b, |S_b - S_th,b| / S_th,b = |z_b| err_b / S_th,b with z_b the bin's z-score,
/// and err_b / S_th,b = (err_b / S_b)(S_b / S_th,b) <= floor (1 + s_err_max). So
/// s_err_max <= c floor / (1 - c floor) whenever every |z_b| <= c. Under the
/// hypothesis (exact integrator, correct theory, calibrated errors) the z_b are
/// standard normal, and over `tests` z-scores a family-wise false-alarm rate of
/// 1e-4 (the 4-sigma level of the other statistical tests) needs, by Bonferroni,
/// 2 (1 - Phi(c)) = 1e-4 / tests. The errors are jackknife estimates from `blocks`
/// blocks, so z is Student-t with blocks - 1 degrees of freedom: c is widened by
/// the Cornish–Fisher expansion of the t quantile.
fn exact_threshold(tests: usize, blocks: u64) -> f64 {
    let z = normal_quantile_upper(1e-4 / (2.0 * tests as f64));
    let nu = (blocks.max(2) - 1) as f64;
    z + (z.powi(3) + z) / (4.0 * nu)
        + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * nu * nu)
}

#[test]
fn exact_stays_within_its_noise_floor_at_every_dt() {
    let (dir, scene) = setup("exact");
    // From 1/8 of the scene's dt, through the stability limit of the explicit
    // schemes (0.076), to 2.5x the observation interval (0.2): at dt = 0.5 each
    // step is an observation.
    let dts = [1.25e-3, 0.01, 0.05, 0.1, 0.5];
    let (base, rows) = sweep(&scene, &[], &[Exact], &dts);
    let bins = base.probe.observers[0].theory().f64("q").unwrap().len();
    let tests = bins * dts.len();
    for r in &rows {
        assert!(r.stable, "exact at dt = {} did not run: {}", r.dt, r.note);
        let c = exact_threshold(tests, r.min_blocks);
        let bound = c * r.noise_floor / (1.0 - c * r.noise_floor);
        eprintln!(
            "exact dt = {:.3e}: s_err_max = {:.4} = {:.2} noise floors ({} blocks; threshold {c:.2} floors -> {bound:.4}), bias_cf = {}",
            r.dt,
            r.s_err_max,
            r.s_err_max / r.noise_floor,
            r.min_blocks,
            r.s_bias_closed_form
        );
        assert!(
            r.min_blocks >= 10,
            "too few blocks at dt = {}: {}",
            r.dt,
            r.min_blocks
        );
        assert!(
            r.s_err_max < bound,
            "exact at dt = {}: s_err_max = {} exceeds {c:.2} noise floors ({})",
            r.dt,
            r.s_err_max,
            r.noise_floor
        );
        assert_eq!(r.s_bias_closed_form, 0.0);
        assert!(
            r.rate_err.is_finite() && r.rate_err < 1.0,
            "rate_err {}",
            r.rate_err
        );
    }
    // dt = 0.5 is longer than the scene's observation interval: said so.
    let last = rows.last().unwrap();
    assert_eq!(last.every, 1);
    assert!(
        last.note
            .contains("dt exceeds the scene's spectrum, correlation interval"),
        "{}",
        last.note
    );
    // The bound is not vacuous: Euler–Maruyama near its limit is far outside it.
    let (_, em) = sweep(&scene, &[], &[EulerMaruyama], &[0.06]);
    let c = exact_threshold(tests, em[0].min_blocks);
    assert!(
        em[0].s_err_max > 3.0 * c * em[0].noise_floor,
        "EM at rate*dt = {:.2}: s_err_max = {} is not far beyond {c:.2} noise floors ({})",
        em[0].rate_dt_max,
        em[0].s_err_max,
        em[0].noise_floor
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn explicit_bias_is_the_closed_form() {
    let (dir, scene) = setup("bias");
    let probe = Base::load(&scene, &[]).unwrap();
    let limit = probe.dt_limit(EulerMaruyama);
    // Stiffest rate x dt = 0.6 and 1.2 (limit = 2).
    let dts = [0.3 * limit, 0.6 * limit];
    let (_, rows) = sweep(&scene, &[], &[EulerMaruyama, Heun], &dts);
    for r in &rows {
        assert!(
            r.stable,
            "{} at dt = {}: {}",
            r.integrator.name(),
            r.dt,
            r.note
        );
        // The measured relative bias in the bin where the closed form is largest,
        // judged by the error of S there.
        let z = (r.s_bias_measured - r.s_bias_closed_form) / r.s_bias_measured_err;
        let z_unbiased = r.s_bias_measured / r.s_bias_measured_err;
        eprintln!(
            "{} rate*dt = {:.2}: measured {:+.4} ± {:.4}, closed form {:+.4}: z = {z:.2} (against no bias: {z_unbiased:.1})",
            r.integrator.name(),
            r.rate_dt_max,
            r.s_bias_measured,
            r.s_bias_measured_err,
            r.s_bias_closed_form
        );
        assert!(
            z.abs() < 4.0,
            "{} at rate*dt = {}: measured bias {} ± {} vs closed form {} (z = {z:.2})",
            r.integrator.name(),
            r.rate_dt_max,
            r.s_bias_measured,
            r.s_bias_measured_err,
            r.s_bias_closed_form
        );
        // ...and the bias is resolved: no bias is rejected.
        assert!(
            z_unbiased.abs() > 4.0,
            "bias not resolved: z against 0 = {z_unbiased:.1}"
        );
        assert_eq!(r.dt_limit, limit);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn beyond_the_limit_is_unstable_not_a_panic() {
    let (dir, scene) = setup("unstable");
    let probe = Base::load(&scene, &[]).unwrap();
    let limit = probe.dt_limit(Heun);
    let dt = 1.2 * limit;
    let (_, rows) = sweep(
        &scene,
        &[],
        &[Exact, EulerMaruyama, Heun],
        &[0.5 * limit, dt],
    );
    assert_eq!(rows.len(), 6);
    for r in &rows {
        let beyond = r.integrator != Exact && r.dt >= limit;
        assert_eq!(
            r.stable,
            !beyond,
            "{} dt = {}: {}",
            r.integrator.name(),
            r.dt,
            r.note
        );
        if beyond {
            assert!(r.note.starts_with("refused"), "{}", r.note);
            assert!(r.note.contains("stability limit"), "{}", r.note);
            assert_eq!(r.dt_limit, limit);
            for v in [
                r.s_err_max,
                r.s_err_rms,
                r.noise_floor,
                r.rate_err,
                r.wall_s,
            ] {
                assert!(v.is_nan(), "a refused run has a number: {v}");
            }
        } else {
            assert!(r.s_err_max.is_finite() && r.wall_s > 0.0);
        }
    }
    // With allow_unstable the scheme runs and blows up: recorded, not fatal.
    let (_, rows) = sweep(
        &scene,
        &["dynamics.allow_unstable=true"],
        &[EulerMaruyama],
        &[dt],
    );
    assert!(!rows[0].stable);
    assert!(rows[0].note.starts_with("blew up"), "{}", rows[0].note);
    assert!(rows[0].s_err_max.is_nan());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn default_dt_list() {
    let (dir, scene) = setup("defaults");
    let base = Base::load(&scene, &[]).unwrap();
    let limit = base.dt_limit(EulerMaruyama);
    let v = base.default_dts();
    assert!(v.windows(2).all(|w| w[0] < w[1]), "{v:?}");
    assert!(v.contains(&0.01), "the scene's dt is in the list: {v:?}");
    assert!((v[0] - 0.009 * limit).abs() < 1e-12 * limit, "{v:?}");
    assert_eq!(*v.last().unwrap(), 1.25 * limit);
    assert!(v.iter().filter(|&&d| d >= limit).count() == 1, "{v:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn flicker(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .env("RAYON_NUM_THREADS", "2")
        .stdin(Stdio::null())
        .output()
        .expect("cannot start flicker")
}

/// Exit 2, one line "flicker: ..." holding every needle, no panic, nothing on stdout.
fn assert_refused(out: &Output, needles: &[&str], what: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    let line = stderr.strip_suffix('\n').unwrap_or(&stderr);
    assert_eq!(out.status.code(), Some(2), "{what}: {stderr}");
    assert!(
        !line.contains('\n') && line.starts_with("flicker: "),
        "{what}: {stderr:?}"
    );
    assert!(!stderr.contains("panicked"), "{what}: {stderr}");
    for n in needles {
        assert!(line.contains(n), "{what}: {line:?} lacks {n:?}");
    }
    assert!(
        out.stdout.is_empty(),
        "{what}: stdout {:?}",
        String::from_utf8_lossy(&out.stdout)
    );
}

#[test]
fn csv_has_its_columns_and_one_row_per_run() {
    let (dir, scene) = setup("csv");
    let out = dir.join("out");
    let (s, o) = (scene.to_str().unwrap(), out.to_str().unwrap());
    let args = [
        "tradeoff",
        s,
        "--integrators",
        "exact,heun",
        "--dt",
        "0.005,0.02,0.1",
        "--out",
        o,
        "--set",
        "run.steps=2000",
        "--set",
        "run.replicas=2",
    ];
    let run = flicker(&args);
    assert_eq!(
        run.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = std::fs::read_to_string(out.join("tradeoff.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..9],
        &[
            "integrator",
            "dt",
            "wall_s",
            "mode_updates_per_s",
            "s_err_max",
            "s_err_rms",
            "noise_floor",
            "rate_err",
            "stable"
        ]
    );
    assert_eq!(header, COLUMNS);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let mut pairs: Vec<(String, f64, bool)> = rows
        .iter()
        .map(|r| (r[0].to_string(), r[1].parse().unwrap(), r[8] == "true"))
        .collect();
    pairs.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    assert_eq!(
        pairs,
        vec![
            ("exact".into(), 0.005, true),
            ("exact".into(), 0.02, true),
            ("exact".into(), 0.1, true),
            ("heun".into(), 0.005, true),
            ("heun".into(), 0.02, true),
            ("heun".into(), 0.1, false),
        ]
    );
    let svg = std::fs::read_to_string(out.join("tradeoff.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    let h5 = out.join("tradeoff.h5");
    let (dt, shape) = flicker::io::h5::read_f64(&h5, "tradeoff/dt").unwrap();
    assert_eq!((dt.len(), shape), (6, vec![6]));
    assert_eq!(
        flicker::io::h5::read_root_string(&h5, "scene_name").unwrap(),
        "small"
    );
    // A second run does not overwrite without --force, and leaves the files alone.
    let again = flicker(&args);
    assert_refused(
        &again,
        &["tradeoff.", "output exists", "--force"],
        "second run",
    );
    assert_eq!(
        std::fs::read_to_string(out.join("tradeoff.csv")).unwrap(),
        text
    );
    let mut forced = args.to_vec();
    forced.push("--force");
    assert_eq!(flicker(&forced).status.code(), Some(0));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_flags_exit_2_with_one_line() {
    let (dir, scene) = setup("flags");
    let s = scene.to_str().unwrap();
    let out = dir.join("never");
    let o = out.to_str().unwrap();
    let cases: &[(&[&str], &[&str])] = &[
        (
            &["--integrators", "exact,rk4"],
            &["--integrators", "\"rk4\"", "euler-maruyama"],
        ),
        (&["--integrators", "heun,heun"], &["--integrators", "twice"]),
        (
            &["--dt", "0.01,0"],
            &["--dt", "0 must be a finite number > 0"],
        ),
        (
            &["--dt", "-0.01"],
            &["--dt", "-0.01 must be a finite number > 0"],
        ),
        (
            &["--dt", "0.01,fast"],
            &["--dt", "\"fast\" is not a number"],
        ),
        (&["--dt", "inf"], &["--dt", "finite"]),
        (
            &["--dt-range", "1e-3", "1e-2", "1"],
            &["--dt-range", "N = \"1\"", "from 2"],
        ),
        (
            &["--dt-range", "1e-3", "1e-2", "many"],
            &["--dt-range", "N = \"many\""],
        ),
        (
            &["--dt-range", "1e-2", "1e-3", "4"],
            &["--dt-range", "must be less than B"],
        ),
        (
            &["--dt-range", "1e-2", "1e-2", "4"],
            &["--dt-range", "must be less than B"],
        ),
        (&["--dt-range", "0", "1e-2", "4"], &["--dt-range", "A = 0"]),
        (
            &["--dt", "0.01", "--dt-range", "1e-3", "1e-2", "3"],
            &["--dt and --dt-range"],
        ),
        (
            &["--set", "membrane.kappa=-1"],
            &["--set membrane.kappa", "> 0"],
        ),
        (&["--set", "kappa"], &["--set kappa", "expected KEY=VALUE"]),
        (
            &["--set", "dynamics.integrator=heun"],
            &["--set dynamics.integrator", "--integrators"],
        ),
        (&["--threads", "0"], &["--threads 0"]),
    ];
    for (extra, needles) in cases {
        let mut args = vec!["tradeoff", s, "--out", o];
        args.extend_from_slice(extra);
        assert_refused(&flicker(&args), needles, &format!("{extra:?}"));
        assert!(!out.exists(), "{extra:?} created the output folder");
    }
    // A missing scene file.
    let missing = dir.join("missing.toml");
    assert_refused(
        &flicker(&["tradeoff", missing.to_str().unwrap(), "--out", o]),
        &["missing.toml", "not found"],
        "missing scene",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Scenes tradeoff cannot measure are refused before running (exit 2, one line
/// saying what it needs), not swept into rows of NaN errors (fuzz D9).
#[test]
fn scenes_without_what_tradeoff_measures_are_refused() {
    let (dir, _) = setup("unsupported");
    let out = dir.join("never");
    let o = out.to_str().unwrap();
    let no_spectrum = dir.join("no-spectrum.toml");
    std::fs::write(
        &no_spectrum,
        SCENE.replace("[observe.spectrum]\nevery = 20\n", ""),
    )
    .unwrap();
    let no_corr = dir.join("no-correlation.toml");
    std::fs::write(
        &no_corr,
        SCENE.replace("[observe.correlation]\nevery = 20\nmax_lag = 10\n", ""),
    )
    .unwrap();
    let response_only = dir.join("response-only.toml");
    std::fs::write(
        &response_only,
        SCENE
            .replace("[observe.spectrum]\nevery = 20\n", "")
            .replace(
                "[observe.correlation]\nevery = 20\nmax_lag = 10\n",
                "[observe.response]\namplitude = 0.1\nevery = 5\nmax_lag = 40\nq_max = 1.0\n",
            ),
    )
    .unwrap();
    let two_sheet = format!("{}/configs/rbc-flicker.toml", env!("CARGO_MANIFEST_DIR"));
    let cases: &[(&str, &[&str])] = &[
        (
            no_spectrum.to_str().unwrap(),
            &[
                "no-spectrum.toml",
                "tradeoff needs [observe.spectrum]",
                "supported: membrane.model",
            ],
        ),
        (
            no_corr.to_str().unwrap(),
            &["tradeoff needs [observe.correlation] (for rate_err)"],
        ),
        (
            response_only.to_str().unwrap(),
            &["[observe.spectrum]", "and [observe.correlation]"],
        ),
        (
            &two_sheet,
            &[
                "rbc-flicker.toml",
                "membrane.model = \"two-sheet\" is not supported by tradeoff",
            ],
        ),
    ];
    for (scene, needles) in cases {
        let args = [
            "tradeoff", scene, "--set", "box.n=8", "--dt", "0.01", "--out", o,
        ];
        assert_refused(&flicker(&args), needles, scene);
        assert!(!out.exists(), "{scene} created the output folder");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Models tradeoff does not compare are refused with what it supports, not with a
/// message about an override the user never gave or a key "of another model"
/// (fuzz U4).
#[test]
fn unsupported_models_say_what_tradeoff_supports() {
    let (dir, _) = setup("models");
    let out = dir.join("never");
    let o = out.to_str().unwrap();
    let config = |n: &str| format!("{}/configs/{n}", env!("CARGO_MANIFEST_DIR"));
    for (scene, needles) in [
        (
            "tethered-harmonic.toml",
            &[
                "membrane.model = \"tethered\" is not supported by tradeoff",
                "etd1",
            ][..],
        ),
        (
            "cylinder.toml",
            &["membrane.model = \"cylinder\" is not supported by tradeoff"][..],
        ),
        (
            "area-bump.toml",
            &["membrane.area_constraint is not supported by tradeoff"][..],
        ),
    ] {
        let path = config(scene);
        let out_of = flicker(&["tradeoff", &path, "--dt", "0.1", "--out", o]);
        let mut all = vec![
            scene,
            "supported: membrane.model = \"elastic-surface\" or \"director\"",
        ];
        all.extend_from_slice(needles);
        assert_refused(&out_of, &all, scene);
        let err = String::from_utf8_lossy(&out_of.stderr);
        assert!(!err.contains("--set"), "{scene}: {err}");
        assert!(!out.exists(), "{scene} created the output folder");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
