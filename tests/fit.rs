//! `flicker fit`: recovery of exact parameters from noiseless theory, coverage of
//! the quoted errors on simulated spectra (and its failure with deliberately
//! wrong errors), the bad-table corpus and bad HDF5 inputs through the binary,
//! and the Cooke MD spectrum.

use crate::common::*;
use flicker::fit::{self, FitModel, Series};
use flicker::model::{director, elastic_surface};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn qs(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64))
        .collect()
}

/// Noiseless "measurement": the theory itself with 1% errors.
fn exact(q: &[f64], f: impl Fn(f64) -> f64) -> Series {
    let y: Vec<f64> = q.iter().map(|&q| f(q)).collect();
    Series {
        q: q.to_vec(),
        err: y.iter().map(|y| 0.01 * y).collect(),
        y,
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

#[test]
fn recovers_elastic_surface_parameters_from_noiseless_theory() {
    let (kappa, tension, kt) = (12.5, 0.3, 1.7);
    let q = qs(0.05, 2.0, 25);
    let h = exact(&q, |q| {
        elastic_surface::height_spectrum(kappa, tension, kt, q)
    });
    let f = fit::fit(FitModel::ElasticSurface, kt, &h, None).unwrap();
    let k = f.param("kappa").unwrap();
    let s = f.param("tension").unwrap();
    eprintln!(
        "kappa {} +- {:?}, tension {} +- {:?}, chi2 {:e}",
        k.value, k.error, s.value, s.error, f.chi2
    );
    assert!(rel(k.value, kappa) < 1e-8 && rel(s.value, tension) < 1e-8);
    assert!(f.chi2 < 1e-12);
    assert!(k.resolved && s.resolved && !k.at_bound);
    // 1% errors on 25 points: errors of order 1e-3 relative, not zero.
    assert!(k.error.unwrap() > 1e-4 * kappa && k.error.unwrap() < 0.05 * kappa);
    assert!(f.warnings.is_empty(), "{:?}", f.warnings);
    // A negative tension above the stability floor -kappa q_min^2 is recovered too.
    let h = exact(&q, |q| {
        elastic_surface::height_spectrum(kappa, -0.02, kt, q)
    });
    let f = fit::fit(FitModel::ElasticSurface, kt, &h, None).unwrap();
    assert!(
        (f.params[1].value + 0.02).abs() < 1e-9,
        "{}",
        f.params[1].value
    );
}

#[test]
fn recovers_director_parameters_alone_and_jointly() {
    let (kappa, tension, k2, kt) = (10.0, 0.3, 5.0, 1.0);
    // Tilt matters where kappa q^2 ~ k2, q ~ 0.7: the range spans it.
    let q = qs(0.05, 4.0, 30);
    let h = exact(&q, |q| director::height_spectrum(kappa, tension, k2, kt, q));
    let d = exact(&q, |q| {
        director::director_spectrum(kappa, tension, k2, kt, q)
    });
    for joint in [false, true] {
        let f = fit::fit(FitModel::Director, kt, &h, joint.then_some(&d)).unwrap();
        let t = f.tilt.as_ref().unwrap();
        eprintln!(
            "joint {joint}: kappa {} tension {} k2 {:?} +- {:?}",
            f.params[0].value, f.params[1].value, t.value, t.error
        );
        assert!(rel(f.params[0].value, kappa) < 1e-7);
        assert!(rel(f.params[1].value, tension) < 1e-7);
        assert!(rel(t.value.unwrap(), k2) < 1e-7);
        assert!(t.resolved && t.error.unwrap() > 0.0);
        assert!(f.params.iter().all(|p| p.resolved), "{:?}", f.warnings);
        assert_eq!(f.n_director, if joint { 30 } else { 0 });
    }
}

#[test]
fn helfrich_data_put_the_tilt_modulus_at_its_limit_with_a_one_sided_error() {
    let (kappa, tension) = (10.0, 0.3);
    let q = qs(0.05, 4.0, 30);
    let h = exact(&q, |q| {
        elastic_surface::height_spectrum(kappa, tension, 1.0, q)
    });
    let f = fit::fit(FitModel::Director, 1.0, &h, None).unwrap();
    let u = &f.params[2];
    let t = f.tilt.as_ref().unwrap();
    assert!(u.at_bound && !u.resolved && u.value == 0.0);
    assert!(
        t.value.is_none() && t.at_bound,
        "k2 = infinity is reported as such"
    );
    // The one-sided error is the Delta chi^2 = 1 limit: positive, finite.
    let e = u.error.unwrap();
    assert!(e > 0.0 && e.is_finite());
    assert_eq!(u.interval.1, Some(e));
    assert!(t.lower_limit.unwrap() > 0.0 && t.upper_limit.is_none());
    assert!(
        f.warnings.iter().any(|w| w.contains("Helfrich limit")),
        "{:?}",
        f.warnings
    );
    assert!(rel(f.params[0].value, kappa) < 1e-6 && rel(f.params[1].value, tension) < 1e-6);
}

// ---------------------------------------------------------------- coverage

/// One simulated spectrum: a static-only scene (independent equilibrium draws)
/// with one bin per distinct |q|, so each bin's theory is the closed form at its q.
fn elastic_scene(seed: u64) -> String {
    helfrich(
        16,
        16.0,
        1.0,
        0.5,
        "kinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"exact\"\ndt = 0.1",
        &format!("steps = 1024\nreplicas = 1\nseed = {seed}"),
        "[observe.spectrum]\nevery = 1\nbins = \"distinct\"",
    )
}

/// A director-model scene (slaved director; statics do not depend on the
/// kinetics): tilt matters around q0 = sqrt(k2 / kappa) = 1.4, inside the box's
/// q range 0.39 to 4.4.
fn director_scene(seed: u64) -> String {
    format!(
        "[membrane]\nmodel = \"director\"\nkappa = 1.0\ntension = 0.5\ntilt_modulus = 2.0\n\n[box]\nn = 16\nlength = 16.0\n\n[dynamics]\nkinetics = \"zimm\"\nviscosity = 1.0\ndt = 0.05\n\n[run]\nsteps = 1024\nreplicas = 1\nseed = {seed}\n\n[observe.spectrum]\nevery = 1\nbins = \"distinct\"\ndirector = true\n"
    )
}

/// The fitted spectra of a run: the height, and the director spectrum if `joint`;
/// measured errors multiplied by `scale`.
fn measured(s: &flicker::observe::Section, joint: bool, scale: f64) -> (Series, Option<Series>) {
    let series = |name: &str| Series {
        q: data(s, "q").to_vec(),
        y: data(s, name).to_vec(),
        err: data(s, &format!("{name}_err"))
            .iter()
            .map(|e| e * scale)
            .collect(),
    };
    (series("S"), joint.then(|| series("director")))
}

/// Fraction of seeds whose true value lies within one quoted error of the fit,
/// per parameter, for each factor in `err_scales` applied to the measured errors.
fn coverage(
    scene: &dyn Fn(u64) -> String,
    model: FitModel,
    joint: bool,
    truth: &[(&str, f64)],
    seeds: u64,
    err_scales: &[f64],
) -> Vec<Vec<f64>> {
    let mut hits = vec![vec![0u64; truth.len()]; err_scales.len()];
    let mut chi2_sum = 0.0;
    for seed in 0..seeds {
        let secs = run(&scene(1000 + seed), &[]);
        let s = section(&secs, "spectrum");
        for (k, &scale) in err_scales.iter().enumerate() {
            let (h, d) = measured(s, joint, scale);
            let f = fit::fit(model, 1.0, &h, d.as_ref()).unwrap();
            if scale == 1.0 {
                chi2_sum += f.chi2_per_dof();
            }
            for (j, (name, want)) in truth.iter().enumerate() {
                let p = f.param(name).unwrap();
                let e = p.error.unwrap_or(f64::INFINITY);
                if (p.value - want).abs() <= e {
                    hits[k][j] += 1;
                }
            }
        }
    }
    eprintln!(
        "mean chi2/dof over {seeds} seeds = {:.3}",
        chi2_sum / seeds as f64
    );
    hits.iter()
        .map(|h| h.iter().map(|&c| c as f64 / seeds as f64).collect())
        .collect()
}

/// The one-sigma probability of a normal variable and the acceptance interval for
/// the observed fraction over `seeds` independent seeds: 3 binomial standard
/// deviations either side (seeds = 200: sd 3.3%, interval 0.584 to 0.781; a
/// coverage of 38% (errors halved) or 95% (errors doubled) lies more than 6 of
/// their own sd outside it).
fn acceptance(seeds: u64) -> (f64, f64) {
    let p = 0.682_689_492_137_086;
    let sd = (p * (1.0 - p) / seeds as f64).sqrt();
    (p - 3.0 * sd, p + 3.0 * sd)
}

/// Coverage of every parameter in `truth` within the acceptance interval, and
/// outside it when the same errors are halved or doubled.
fn check_coverage(
    scene: &dyn Fn(u64) -> String,
    model: FitModel,
    joint: bool,
    truth: &[(&str, f64)],
) {
    let seeds = 200;
    let (lo, hi) = acceptance(seeds);
    let c = coverage(scene, model, joint, truth, seeds, &[1.0, 0.5, 2.0]);
    for (j, (name, _)) in truth.iter().enumerate() {
        eprintln!(
            "{} {name}{}: coverage {:.3} (errors as measured), {:.3} (halved), {:.3} (doubled); accept [{lo:.3}, {hi:.3}]",
            model.name(),
            if joint { " (joint with director)" } else { "" },
            c[0][j],
            c[1][j],
            c[2][j]
        );
        assert!(
            (lo..=hi).contains(&c[0][j]),
            "{name}: one-sigma coverage {:.3} outside [{lo:.3}, {hi:.3}]",
            c[0][j]
        );
        // The same criterion rejects deliberately wrong error bars.
        assert!(
            c[1][j] < lo,
            "{name}: halved errors went undetected ({:.3})",
            c[1][j]
        );
        assert!(
            c[2][j] > hi,
            "{name}: doubled errors went undetected ({:.3})",
            c[2][j]
        );
    }
}

#[test]
fn quoted_errors_cover_the_truth_in_68_percent_of_seeds_elastic_surface() {
    check_coverage(
        &elastic_scene,
        FitModel::ElasticSurface,
        false,
        &[("kappa", 1.0), ("tension", 0.5)],
    );
}

const DIRECTOR_TRUTH: &[(&str, f64)] = &[
    ("kappa", 1.0),
    ("tension", 0.5),
    ("inverse_tilt_modulus", 0.5),
];

#[test]
fn quoted_errors_cover_the_truth_in_68_percent_of_seeds_director() {
    check_coverage(&director_scene, FitModel::Director, false, DIRECTOR_TRUTH);
}

#[test]
fn quoted_errors_cover_the_truth_in_68_percent_of_seeds_director_joint() {
    check_coverage(&director_scene, FitModel::Director, true, DIRECTOR_TRUTH);
}

// ---------------------------------------------------------------- command line

fn flicker(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .output()
        .expect("cannot start flicker")
}

fn tmp(name: &str) -> PathBuf {
    // Inside target/ (cargo cleans it), one folder per test process.
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("flicker-fit-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Exit code 2 and exactly one stderr line containing every `needles` entry.
fn assert_refused(out: &Output, code: i32, needles: &[&str], label: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{label}: stderr {err}");
    assert_eq!(
        err.lines().count(),
        1,
        "{label}: stderr is not one line: {err}"
    );
    for n in needles {
        assert!(err.contains(n), "{label}: {err:?} lacks {n:?}");
    }
    assert!(
        out.stdout.is_empty(),
        "{label}: printed {:?}",
        String::from_utf8_lossy(&out.stdout)
    );
}

/// (file in tests/bad_tables, line the message must name, cause it must give).
const BAD_TABLES: &[(&str, usize, &str)] = &[
    ("non_numeric.txt", 4, "S = \"0.6x\" is not a number"),
    (
        "header_without_hash.txt",
        1,
        "a header line must start with #",
    ),
    ("negative_s.txt", 3, "S = -0.68"),
    ("zero_s.txt", 2, "S = 0"),
    ("missing_error_column.txt", 2, "2 fields"),
    ("zero_error.txt", 3, "S_err = 0: an error must be > 0"),
    ("negative_error.txt", 2, "S_err = -0.1"),
    ("nan.txt", 3, "S = NaN is not finite"),
    ("inf_error.txt", 2, "S_err = inf is not finite"),
    ("empty.txt", 1, "no data rows: the file is empty"),
    ("only_comments.txt", 4, "no data rows"),
    ("q_zero.txt", 2, "q = 0: q must be > 0"),
    ("q_negative.txt", 3, "q = -0.5"),
    ("wrong_column_count.txt", 5, "4 fields, expected 3"),
    ("six_columns.txt", 2, "6 fields"),
    ("empty_csv_field.txt", 3, "empty field 2"),
    ("binary.txt", 2, "not UTF-8 text"),
    ("director_bad_d.txt", 3, "D = -1"),
    (
        "s_out_of_range.txt",
        3,
        "S = 2e202: must be within [1e-150, 1e150]",
    ),
];

#[test]
fn bad_tables_are_refused_naming_file_and_line() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad_tables");
    let mut listed: Vec<&str> = BAD_TABLES.iter().map(|c| c.0).collect();
    listed.sort();
    let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    on_disk.sort();
    assert_eq!(listed, on_disk, "every file in tests/bad_tables has a case");
    for (file, line, cause) in BAD_TABLES {
        let path = dir.join(file);
        let p = path.to_str().unwrap();
        let out = flicker(&["fit", p]);
        assert_refused(&out, 2, &[&format!("{p}:{line}: "), cause], file);
    }
}

fn write_run(scene: &str, name: &str) -> PathBuf {
    let s = tmp(&format!("{name}.toml"));
    std::fs::write(&s, scene).unwrap();
    let h5 = tmp(&format!("{name}.h5"));
    let out = flicker(&[
        "run",
        s.to_str().unwrap(),
        "--out",
        h5.to_str().unwrap(),
        "--quiet",
        "--force",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    h5
}

#[test]
fn bad_inputs_and_flags_give_one_line_errors() {
    let h5 = write_run(&elastic_scene(7), "good");
    let good = h5.to_str().unwrap();
    // A good file fits, and the HDF5 kT attribute is used.
    let out = flicker(&["fit", good]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("HDF5 file"));

    let missing = tmp("does-not-exist.txt");
    let m = missing.to_str().unwrap();
    assert_refused(
        &flicker(&["fit", m]),
        1,
        &[m, "cannot read"],
        "missing file",
    );

    let empty = tmp("empty.h5");
    std::fs::write(&empty, b"").unwrap();
    let e = empty.to_str().unwrap();
    assert_refused(&flicker(&["fit", e]), 2, &[e, "empty"], "empty .h5");

    // Truncated: the signature survives, the structure does not.
    let bytes = std::fs::read(&h5).unwrap();
    for keep in [8, 64, 512, bytes.len() / 2] {
        let t = tmp(&format!("truncated-{keep}.h5"));
        std::fs::write(&t, &bytes[..keep]).unwrap();
        let ts = t.to_str().unwrap();
        assert_refused(&flicker(&["fit", ts]), 2, &[ts, "HDF5"], "truncated");
    }
    // Detected by content, not by name.
    let renamed = tmp("spectrum.txt");
    std::fs::write(&renamed, &bytes).unwrap();
    let out = flicker(&["fit", renamed.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // A flicker output without /spectrum: a scene observing only the correlation.
    let corr = elastic_scene(7).replace(
        "[observe.spectrum]\nevery = 1\nbins = \"distinct\"",
        "[observe.correlation]\nevery = 1\nmax_lag = 5",
    );
    let c = write_run(&corr, "correlation-only");
    let cs = c.to_str().unwrap();
    assert_refused(
        &flicker(&["fit", cs]),
        2,
        &[cs, "without /spectrum"],
        "no /spectrum",
    );

    // --director on a file without the director datasets.
    assert_refused(
        &flicker(&["fit", good, "--model", "director", "--director"]),
        2,
        &[good, "/spectrum/director"],
        "--director on an elastic-surface file",
    );
    assert_refused(
        &flicker(&["fit", good, "--director"]),
        2,
        &["--director", "--model director"],
        "--director without the director model",
    );
    let cooke = cooke_path();
    let ck = cooke.to_str().unwrap();
    assert_refused(
        &flicker(&["fit", ck, "--model", "director", "--director"]),
        2,
        &[ck, "5 columns"],
        "--director on a 3-column table",
    );
    // Empty q ranges name the flags.
    assert_refused(
        &flicker(&["fit", ck, "--q-min", "10"]),
        2,
        &["--q-min 10", "no rows"],
        "q-min",
    );
    assert_refused(
        &flicker(&["fit", ck, "--q-min", "0.4", "--q-max", "0.45"]),
        2,
        &["--q-min 0.4 --q-max 0.45", "no rows"],
        "empty window",
    );
    assert_refused(
        &flicker(&["fit", ck, "--q-min", "2", "--q-max", "1"]),
        2,
        &["--q-min 2 > --q-max 1"],
        "reversed",
    );
    // Too few points: the two rows at the smallest q for two parameters.
    assert_refused(
        &flicker(&["fit", ck, "--q-max", "0.4"]),
        2,
        &[ck, "2 points", "at least 3"],
        "too few points",
    );
    assert_refused(
        &flicker(&["fit", ck, "--kT", "0"]),
        2,
        &["--kT 0"],
        "kT zero",
    );
    assert_refused(
        &flicker(&["fit", ck, "--kT", "-1"]),
        2,
        &["--kT -1"],
        "kT negative",
    );
}

#[test]
fn director_run_fits_jointly_through_the_binary() {
    let h5 = write_run(&director_scene(11), "director");
    let json = tmp("director.json");
    let out = flicker(&[
        "fit",
        h5.to_str().unwrap(),
        "--model",
        "director",
        "--director",
        "--out",
        json.to_str().unwrap(),
    ]);
    eprintln!("{}", String::from_utf8_lossy(&out.stdout));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["director_fitted"], true);
    assert_eq!(v["n_director"], v["n_height"]);
    assert_eq!(v["model"], "director");
    assert_eq!(
        v["parameters"],
        serde_json::json!(["kappa", "tension", "inverse_tilt_modulus"])
    );
    // kappa = 1, tension = 0.5, k2 = 2 within a generous 5 errors.
    for (name, want) in [("kappa", 1.0), ("tension", 0.5), ("tilt_modulus", 2.0)] {
        let (x, e) = (
            v[name]["value"].as_f64().unwrap(),
            v[name]["error"].as_f64().unwrap(),
        );
        assert!((x - want).abs() < 5.0 * e, "{name} = {x} +- {e}");
    }
}

#[test]
fn shell_binned_files_fit_with_a_warning() {
    let shells = elastic_scene(7).replace("bins = \"distinct\"", "bins = 8");
    let h5 = write_run(&shells, "shells");
    let out = flicker(&["fit", h5.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("warning: the spectrum is binned in shells"),
        "{stdout}"
    );
}

fn cooke_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cooke_spectrum.txt")
}

#[test]
fn cooke_md_spectrum_fits_and_reports_what_it_cannot_resolve() {
    let cooke = cooke_path();
    for model in ["elastic-surface", "director"] {
        let json = tmp(&format!("cooke-{model}.json"));
        let out = flicker(&[
            "fit",
            cooke.to_str().unwrap(),
            "--model",
            model,
            "--out",
            json.to_str().unwrap(),
        ]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        eprintln!("{stdout}");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let mut names = vec!["kappa", "tension"];
        if model == "director" {
            names.push("tilt_modulus");
        }
        for p in &names {
            let o = &v[p];
            assert!(o.is_object(), "{model}: no {p}");
            assert!(o.get("value").is_some() && o.get("error").is_some());
            assert!(o["resolved"].is_boolean() && o["at_bound"].is_boolean());
            // Never a zero error: a number > 0 or null (infinite).
            assert!(
                o["error"].is_null() || o["error"].as_f64().unwrap() > 0.0,
                "{model} {p}"
            );
        }
        let k = v["parameters"].as_array().unwrap().len();
        assert_eq!(k, names.len());
        let cov = v["covariance"].as_array().unwrap();
        assert_eq!(cov.len(), k);
        assert!(cov.iter().all(|r| r.as_array().unwrap().len() == k));
        for f in ["chi2_per_dof", "q_value", "q_min", "q_max"] {
            assert!(v[f].is_number(), "{model}: {f}");
        }
        assert_eq!(v["n_points"], 8, "the duplicated row counts once");
        assert_eq!(v["q_min"].as_f64(), Some(0.37752473));
        assert_eq!(v["q_max"].as_f64(), Some(0.5969190099));
        let q = v["q_value"].as_f64().unwrap();
        assert!(q > 0.0 && q <= 1.0);
        // The short q range cannot pin kappa: it sits at its bound, said so.
        assert_eq!(v["kappa"]["at_bound"], true);
        assert_eq!(v["kappa"]["resolved"], false);
        let warnings = v["warnings"].as_array().unwrap();
        assert!(
            warnings
                .iter()
                .any(|w| w.as_str().unwrap().contains("duplicate"))
        );
        assert!(
            warnings
                .iter()
                .any(|w| w.as_str().unwrap().contains("kappa is at its bound"))
        );
        assert!(stdout.contains("AT BOUND"));
    }
}
