//! Invalid input: every malformed scene in tests/bad_scenes/ is refused with exit
//! code 2 and one line on stderr naming the file and the key; no panic, no output
//! file. Plus the command line's own failures and a mutation (fuzz) test of the
//! scene parser and planner.
//!
//! The binary runs under `ulimit -v` (4 GiB of address space) with two rayon
//! threads, so a scene that slips past the memory check fails here instead of
//! exhausting the machine.
use crate::common::BIN;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// The valid scene every bad scene is one defect away from (configs/dimensionless.toml,
/// shrunk). Each file in tests/bad_scenes/ is `# defect: ...` and then this text, edited.
const BASE: &str = r#"[membrane]
kappa = 1.0
tension = 0.0

[box]
n = 8
length = 8.0

[dynamics]
kinetics = "rouse+zimm"
viscosity = 1.0
friction = 2.0
integrator = "exact"
dt = 0.05

[run]
steps = 100
replicas = 1
seed = 1

[observe.spectrum]
every = 10

[observe.correlation]
every = 10
max_lag = 5
"#;

/// (file in tests/bad_scenes, key the message must name, one more substring: the
/// line `file.toml:LINE`, the allowed range or values, or the reason).
const CASES: &[(&str, &str, &str)] = &[
    // a cylinder key in a planar scene
    (
        "cylinder_key_on_planar.toml",
        "membrane.pressure is only used by membrane.model = \"cylinder\"",
        "cylinder_key_on_planar.toml:5:",
    ),
    // TOML syntax
    (
        "syntax_error.toml",
        "TOML syntax error",
        "syntax_error.toml:7:",
    ),
    (
        "duplicate_key.toml",
        "duplicate key",
        "duplicate_key.toml:5:",
    ),
    // two-sheet model (membrane.model = "two-sheet")
    (
        "two_sheet_negative_separation.toml",
        "membrane.separation = -1.0",
        "must be a finite number > 0",
    ),
    (
        "two_sheet_missing_separation.toml",
        "missing key membrane.separation",
        "mean distance d",
    ),
    (
        "two_sheet_unknown_sheet.toml",
        "membrane.sheet = \"liquid\"",
        "one of \"fluid\", \"tethered\"",
    ),
    (
        "two_sheet_lame_on_fluid.toml",
        "membrane.lame_mu is only used by a tethered sheet",
        "two_sheet_lame_on_fluid.toml:6:",
    ),
    (
        "two_sheet_missing_lame.toml",
        "missing key membrane.lame_mu",
        "shear modulus",
    ),
    (
        "two_sheet_lame_unstable.toml",
        "membrane.lame_lambda = -3.0",
        "2D bulk modulus mu + lambda must be positive",
    ),
    (
        "two_sheet_stretching_zero.toml",
        "membrane.stretching = 0.0",
        "> 0",
    ),
    (
        "two_sheet_stretching_on_tethered.toml",
        "membrane.stretching is only used by a fluid sheet",
        "two_sheet_stretching_on_tethered.toml:8:",
    ),
    (
        "two_sheet_key_on_helfrich.toml",
        "membrane.separation is only used by membrane.model = \"two-sheet\"",
        "two_sheet_key_on_helfrich.toml:3:",
    ),
    (
        "two_sheet_second_typo.toml",
        "unknown key membrane.second.kapa",
        "known in [membrane.second]",
    ),
    (
        "two_sheet_second_unstable.toml",
        "membrane.second.tension = -10.0",
        "physically unstable",
    ),
    (
        "two_sheet_mixed_inplane.toml",
        "membrane.second.sheet",
        "not supported",
    ),
    (
        "two_sheet_second_friction_negative.toml",
        "membrane.second.friction = -1.0",
        "> 0",
    ),
    (
        "flicker_on_helfrich.toml",
        "observe.flicker is only used by membrane.model = \"two-sheet\"",
        "flicker_on_helfrich.toml:29:",
    ),
    (
        "flicker_segment_too_long.toml",
        "observe.flicker.segment = 11",
        "must be an integer in [4, 10]",
    ),
    // checkpoint cadence
    (
        "checkpoint_every_zero.toml",
        "run.checkpoint_every = 0: must be a number of steps >= 1",
        "checkpoint_every_zero.toml:19:",
    ),
    (
        "checkpoint_every_negative.toml",
        "run.checkpoint_every = -5: must be a number of steps >= 1",
        "checkpoint_every_negative.toml:19:",
    ),
    (
        "checkpoint_every_unit.toml",
        "run.checkpoint_every = \"10 parsecs\": must be a number of steps >= 1",
        "checkpoint_every_unit.toml:19:",
    ),
    (
        "checkpoint_every_float.toml",
        "run.checkpoint_every = 2.5: must be a number of steps >= 1",
        "checkpoint_every_float.toml:19:",
    ),
    (
        "checkpoint_every_nan_time.toml",
        "run.checkpoint_every = \"nan s\": must be a number of steps >= 1",
        "checkpoint_every_nan_time.toml:19:",
    ),
    // unknown keys and tables
    (
        "unknown_top_key.toml",
        "unknown key title",
        "unknown_top_key.toml:2:",
    ),
    (
        "unknown_key_typo.toml",
        "unknown key membrane.kapa",
        "known in [membrane]: area_conservation, area_constraint, excess_area, kT, kappa, ",
    ),
    (
        "unknown_key_extra.toml",
        "unknown key dynamics.temperature",
        "unknown_key_extra.toml:16:",
    ),
    (
        "unknown_table.toml",
        "unknown key observe.structure",
        "unknown_table.toml:29:",
    ),
    (
        "unknown_table_top.toml",
        "unknown key solvent",
        "unknown_table_top.toml:29:",
    ),
    (
        "quoted_dotted_key.toml",
        "unknown key \"membrane.kappa\"",
        "quoted_dotted_key.toml:2:",
    ),
    // wrong types
    (
        "kappa_string.toml",
        "membrane.kappa = \"1.0\"",
        "kappa_string.toml:3:",
    ),
    ("kappa_array.toml", "membrane.kappa", "a finite number > 0"),
    ("kappa_table.toml", "membrane.kappa", "a finite number > 0"),
    (
        "kappa_bool.toml",
        "membrane.kappa = true",
        "a finite number > 0",
    ),
    ("n_float.toml", "box.n = 8.0", "an integer in [4, 65536]"),
    ("n_string.toml", "box.n = \"8\"", "an integer in [4, 65536]"),
    ("box_integer.toml", "box = 8", "must be a table"),
    (
        "observe_spectrum_integer.toml",
        "observe.spectrum = 10",
        "must be a table",
    ),
    (
        "kinetics_multiline.toml",
        "dynamics.kinetics",
        "one of \"rouse\", \"zimm\", \"rouse+zimm\"",
    ),
    (
        "allow_unstable_string.toml",
        "dynamics.allow_unstable",
        "true or false",
    ),
    ("steps_float.toml", "run.steps", "an integer in [1, "),
    (
        "bins_float.toml",
        "observe.correlation.bins",
        "\"distinct\" or a number of radial shells",
    ),
    // out of range
    (
        "kappa_negative.toml",
        "membrane.kappa = -1.0",
        "a finite number > 0",
    ),
    ("kappa_zero.toml", "membrane.kappa", "> 0"),
    (
        "kappa_nan.toml",
        "membrane.kappa = NaN",
        "a finite number > 0",
    ),
    (
        "kappa_inf.toml",
        "membrane.kappa = inf",
        "a finite number > 0",
    ),
    ("kappa_huge.toml", "membrane.kappa = 1e200", "|x| <= 1e150"),
    ("kt_zero.toml", "membrane.kT", "> 0"),
    (
        "tension_too_negative.toml",
        "membrane.tension",
        "> -kappa*(2 pi/L)^2 = -6.168503e-1",
    ),
    ("tension_nan.toml", "membrane.tension", "a finite number"),
    (
        "model_unknown.toml",
        "membrane.model = \"vesicle\"",
        "one of \"elastic-surface\", \"director\", \"two-sheet\", \"tethered\", \"cylinder\"",
    ),
    ("n_odd.toml", "box.n = 9", "an even integer in [4, 65536]"),
    ("n_two.toml", "box.n = 2", "[4, 65536]"),
    ("n_negative.toml", "box.n = -8", "[4, 65536]"),
    ("n_huge.toml", "box.n = 1000000000", "[4, 65536]"),
    ("length_zero.toml", "box.length", "a finite number > 0"),
    (
        "length_negative.toml",
        "box.length = -8.0",
        "length_negative.toml:8:",
    ),
    ("viscosity_negative.toml", "dynamics.viscosity", "> 0"),
    ("dt_zero.toml", "dynamics.dt", "dt_zero.toml:15:"),
    (
        "dt_negative.toml",
        "dynamics.dt = -0.05",
        "a finite number > 0",
    ),
    ("steps_zero.toml", "run.steps = 0", "an integer in [1, "),
    ("replicas_zero.toml", "run.replicas = 0", "[1, 10000000]"),
    ("seed_negative.toml", "run.seed = -1", "[0, "),
    ("equilibration_negative.toml", "run.equilibration", "[0, "),
    (
        "initial_unknown.toml",
        "run.initial = \"random\"",
        "one of \"equilibrium\", \"flat\"",
    ),
    ("every_zero.toml", "observe.spectrum.every = 0", "[1, 100]"),
    (
        "every_beyond_steps.toml",
        "observe.spectrum.every = 1000",
        "[1, 100]",
    ),
    (
        "max_lag_too_large.toml",
        "observe.correlation.max_lag = 10",
        "run.steps/every - 1 = 9",
    ),
    (
        "max_lag_overflow.toml",
        "observe.correlation.max_lag",
        "run.steps/every - 1 = 0",
    ),
    ("steps_too_many.toml", "run.steps", "[1, 1000000000000000]"),
    ("bins_zero.toml", "observe.spectrum.bins = 0", "[1, 100000]"),
    (
        "bins_string.toml",
        "observe.spectrum.bins = \"foo\"",
        "\"distinct\"",
    ),
    // missing keys and inconsistent combinations
    (
        "missing_kappa.toml",
        "missing key membrane.kappa",
        "bending rigidity",
    ),
    ("missing_n.toml", "missing key box.n", "even, >= 4"),
    ("missing_length.toml", "missing key box.length", "box side"),
    ("missing_dt.toml", "missing key dynamics.dt", "time step"),
    ("missing_steps.toml", "missing key run.steps", "time steps"),
    (
        "missing_kinetics.toml",
        "missing key dynamics.kinetics",
        "one of \"rouse\", \"zimm\", \"rouse+zimm\"",
    ),
    (
        "missing_max_lag.toml",
        "missing key observe.correlation.max_lag",
        "number of lags",
    ),
    ("empty.toml", "missing key membrane.kappa", "empty.toml: "),
    (
        "zimm_no_viscosity.toml",
        "missing key dynamics.viscosity",
        "kinetics = \"zimm\"",
    ),
    (
        "rouse_no_friction.toml",
        "missing key dynamics.friction",
        "kinetics = \"rouse\"",
    ),
    (
        "rouse_with_viscosity.toml",
        "dynamics.viscosity",
        "not used by kinetics = \"rouse\"",
    ),
    (
        "zimm_with_friction.toml",
        "dynamics.friction",
        "not used by kinetics = \"zimm\"",
    ),
    (
        "kinetics_unknown.toml",
        "dynamics.kinetics = \"stokes\"",
        "one of \"rouse\", \"zimm\", \"rouse+zimm\"",
    ),
    (
        "integrator_unknown.toml",
        "dynamics.integrator = \"rk4\"",
        "one of \"exact\", \"euler-maruyama\", \"heun\"",
    ),
    (
        "no_observers.toml",
        "observe.spectrum",
        "nothing to observe",
    ),
    // the director model's keys
    (
        "director_no_tilt.toml",
        "missing key membrane.tilt_modulus",
        "tilt modulus k2",
    ),
    (
        "director_tilt_on_helfrich.toml",
        "membrane.tilt_modulus is only used by membrane.model = \"director\"",
        "director_tilt_on_helfrich.toml:5:",
    ),
    (
        "director_tilt_negative.toml",
        "membrane.tilt_modulus = -5.0",
        "> 0",
    ),
    (
        "director_slaved_with_friction.toml",
        "dynamics.director_friction",
        "not used by dynamics.director = \"slaved\"",
    ),
    (
        "director_frictional_no_friction.toml",
        "missing key dynamics.director_friction",
        "needed by dynamics.director = \"frictional\"",
    ),
    (
        "director_correlation_slaved.toml",
        "observe.correlation.director = true",
        "needs a director with dynamics",
    ),
    (
        "director_tension_too_negative.toml",
        "membrane.tension = -0.6",
        "-k2*kappa*q_min^2/(k2 + kappa*q_min^2) (q_min = 2 pi/L) = -5.491",
    ),
    (
        "director_key_on_helfrich.toml",
        "observe.spectrum.director",
        "only used by membrane.model = \"director\"",
    ),
    // refused by the plan
    (
        "euler_unstable.toml",
        "dynamics.dt",
        "the stiffest mode k = (4, 4)",
    ),
    (
        "heun_unstable.toml",
        "dynamics.dt",
        "the largest stable dt is 9.227521e-3",
    ),
    (
        "tethered_heun_unstable.toml",
        "dynamics.dt",
        "or use integrator = \"etd2\"",
    ),
    // the tethered model
    (
        "tethered_lambda_unstable.toml",
        "membrane.lame_lambda = -1.5: must be > -membrane.lame_mu",
        "tethered_lambda_unstable.toml:6:",
    ),
    (
        "tethered_mu_zero.toml",
        "membrane.lame_mu = 0.0: must be a finite number > 0",
        "tethered_mu_zero.toml:5:",
    ),
    (
        "tethered_mu_missing.toml",
        "missing key membrane.lame_mu",
        "shear modulus",
    ),
    (
        "lame_mu_elastic_surface.toml",
        "membrane.lame_mu is only used by membrane.model = \"tethered\"",
        "lame_mu_elastic_surface.toml:5:",
    ),
    (
        "tethered_exact.toml",
        "dynamics.integrator = \"exact\": must be one of \"etd1\", \"etd2\", \"heun\", \"mala\", \"hmc\"",
        "tethered_exact.toml:15:",
    ),
    (
        "etd2_elastic_surface.toml",
        "dynamics.integrator = \"etd2\": must be one of \"exact\", \"euler-maruyama\", \"heun\"",
        "etd2_elastic_surface.toml:13:",
    ),
    (
        "scattering_fit_window.toml",
        "observe.scattering.fit_t_min = 1000000.0: must be a bound that leaves at least 2 lags",
        "(100 of them, 5.0000e-1 .. 5.0000e1; 0 inside)",
    ),
    (
        "flicker_fit_window.toml",
        "observe.flicker.fit_omega_min = 1000000000.0: must be a bound that leaves at least 2 frequencies",
        "flicker_fit_window.toml:28:",
    ),
    (
        "response_tiny_amplitude.toml",
        "observe.response.amplitude = 1e-17: must be >= 1e-6",
        "response_tiny_amplitude.toml:17:",
    ),
    (
        "variance_overflow.toml",
        "the thermal variance of h at k = (1, 0) (|q| = 3.1416e-2) is 4.106e160, outside [1e-100, 1e100]",
        "choose units",
    ),
    (
        "kappa_subnormal.toml",
        "membrane.kappa = 5e-324: must be a finite number > 0 with |x| >= 1e-150",
        "kappa_subnormal.toml:4:",
    ),
    (
        "hmc_dt_two.toml",
        "dynamics.dt = 2.0: must be a finite number in (0, 2) for hmc",
        "hmc_dt_two.toml:16:",
    ),
    (
        "hmc_steps_without_hmc.toml",
        "dynamics.hmc_steps is only used by dynamics.integrator = \"hmc\"",
        "hmc_steps_without_hmc.toml:15:",
    ),
    (
        "adiabatic_phonons_friction_inplane.toml",
        "dynamics.friction_inplane has no effect with dynamics.phonons = \"integrated\"",
        "adiabatic_phonons_friction_inplane.toml:15:",
    ),
    (
        "adiabatic_phonons_correlation.toml",
        "observe.correlation.phonons needs phonons with a dynamics of their own",
        "adiabatic_phonons_correlation.toml:26:",
    ),
    (
        "phonons_bad_value.toml",
        "dynamics.phonons = \"none\": must be one of \"auto\", \"integrated\", \"explicit\"",
        "phonons_bad_value.toml:15:",
    ),
    (
        "phonons_elastic_surface.toml",
        "dynamics.phonons is only used by membrane.model = \"tethered\"",
        "phonons_elastic_surface.toml:13:",
    ),
    (
        "hmc_steps_zero.toml",
        "dynamics.hmc_steps = 0: must be an integer in [1, 100000]",
        "hmc_steps_zero.toml:16:",
    ),
    (
        "mala_with_correlation.toml",
        "dynamics.integrator = \"mala\" samples statics only",
        "mala_with_correlation.toml:15:",
    ),
    (
        "friction_inplane_zimm.toml",
        "dynamics.friction_inplane is the Rouse friction of the phonons",
        "friction_inplane_zimm.toml:15:",
    ),
    (
        "k_inplane_on_helfrich.toml",
        "observe.scattering.k_inplane is only used by membrane.model = \"tethered\"",
        "k_inplane_on_helfrich.toml:23:",
    ),
    (
        "k_inplane_negative.toml",
        "observe.scattering.k_inplane",
        "a list of 1 to 64 finite numbers > 0",
    ),
    (
        "presample_on_helfrich.toml",
        "run.presample = 10 is only used by membrane.model = \"tethered\" with a Langevin integrator",
        "presample_on_helfrich.toml:16:",
    ),
    (
        "presample_with_hmc.toml",
        "run.presample = 10 is only used by membrane.model = \"tethered\" with a Langevin integrator",
        "mala/hmc sample it themselves",
    ),
    (
        "presample_dt_missing.toml",
        "missing key run.presample_dt",
        "below 2",
    ),
    (
        "presample_dt_too_large.toml",
        "run.presample_dt = 2.5: must be a finite number in (0, 2)",
        "presample_dt_too_large.toml:21:",
    ),
    (
        "presample_dt_without_presample.toml",
        "run.presample_dt is only used with run.presample > 0",
        "presample_dt_without_presample.toml:20:",
    ),
    (
        "statics_missing_file.toml",
        "observe.scattering.statics = \"no/such/statics.h5\": no such file",
        "run the statics scene first",
    ),
    (
        "correlation_statics_missing_file.toml",
        "observe.correlation.statics = \"no/such/statics.h5\": no such file",
        "run the statics scene first",
    ),
    (
        "correlation_statics_on_helfrich.toml",
        "observe.correlation.statics is only used by membrane.model = \"tethered\"",
        "correlation_statics_on_helfrich.toml:24:",
    ),
    (
        "correlation_phonons_on_helfrich.toml",
        "observe.correlation.phonons is only used by membrane.model = \"tethered\"",
        "correlation_phonons_on_helfrich.toml:24:",
    ),
    (
        "correlation_phonons_not_bool.toml",
        "observe.correlation.phonons = \"yes\": must be true or false",
        "correlation_phonons_not_bool.toml:25:",
    ),
    (
        "correlation_twin_without_statics.toml",
        "observe.correlation.twin = true: must be used only with observe.correlation.statics",
        "correlation_twin_without_statics.toml:25:",
    ),
    (
        "correlation_z_q_min_without_statics.toml",
        "observe.correlation.z_q_min = 0.5: must be used only with observe.correlation.statics",
        "correlation_z_q_min_without_statics.toml:25:",
    ),
    (
        "statics_not_string.toml",
        "observe.scattering.statics = 3: must be the path of a statics run's HDF5 file",
        "statics_not_string.toml:24:",
    ),
    (
        "statics_on_helfrich.toml",
        "observe.scattering.statics is only used by membrane.model = \"tethered\"",
        "statics_on_helfrich.toml:23:",
    ),
    (
        "friction_inplane_negative.toml",
        "dynamics.friction_inplane = -1.0: must be a finite number > 0",
        "friction_inplane_negative.toml:15:",
    ),
    // a `flicker dispersion` table in a simulation scene
    (
        "fluid_in_run_scene.toml",
        "[fluid] is only used by `flicker dispersion`",
        "fluid_in_run_scene.toml:29:",
    ),
];

/// In range, but refused for memory. See `memory_refusal` (ignored for now).
const MEMORY_CASE: (&str, &str, &str) = ("n_memory.toml", "box.n = 60000", "GiB");

/// Fields that fit, but the observers' blocks do not (refused once the observers
/// are planned, before anything runs).
const OBSERVER_MEMORY_CASE: (&str, &str, &str) = (
    "observer_memory.toml",
    "the observers' histories and blocks",
    "GiB",
);

/// Fails with every problem found, one per line.
fn assert_no_problems(failures: &[String]) {
    assert!(
        failures.is_empty(),
        "{} problems:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// The case table `table` lists each .toml file of tests/bad_scenes/`folder`
/// once and nothing else; returns the files, sorted.
fn table_matches_folder(mut listed: Vec<&str>, folder: &str, table: &str) -> Vec<String> {
    listed.sort_unstable();
    let n = listed.len();
    listed.dedup();
    assert_eq!(n, listed.len(), "{table}: a file is listed twice");
    let mut files: Vec<String> = std::fs::read_dir(scene_path(folder))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|f| f.ends_with(".toml"))
        .collect();
    files.sort_unstable();
    assert_eq!(
        files, listed,
        "tests/bad_scenes/{folder} and {table} differ"
    );
    files
}

fn scene_path(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/bad_scenes")
        .join(file)
}

fn config(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name)
        .display()
        .to_string()
}

/// Run the binary under an address-space limit, two threads, backtraces on.
fn flicker(args: &[&str]) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 4194304 2>/dev/null; exec \"$0\" \"$@\"")
        .arg(BIN)
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .env("RAYON_NUM_THREADS", "2")
        .env("MALLOC_ARENA_MAX", "2")
        .stdin(Stdio::null())
        .output()
        .expect("cannot start flicker")
}

/// A fresh, empty folder for one test's output files.
fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flicker-bad-input-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Problems with a failed run: exit code, one line "flicker: ..." on stderr holding
/// every `needles`, empty stdout, no panic. Empty if none.
fn problems(out: &Output, code: i32, needles: &[&str]) -> Vec<String> {
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stderr.strip_suffix('\n').unwrap_or(&stderr);
    let mut p = Vec::new();
    if out.status.code() != Some(code) {
        p.push(format!("exit status {:?}, expected {code}", out.status));
    }
    if line.contains('\n') || line.is_empty() {
        p.push("stderr is not exactly one line".into());
    }
    if !line.starts_with("flicker: ") {
        p.push("stderr does not start with \"flicker: \"".into());
    }
    if stderr.contains("panicked") || stderr.contains("backtrace") {
        p.push("panic".into());
    }
    for n in needles {
        if !line.contains(n) {
            p.push(format!("stderr lacks {n:?}"));
        }
    }
    if !stdout.is_empty() {
        p.push(format!("stdout not empty: {stdout:?}"));
    }
    if !p.is_empty() {
        p.push(format!("stderr was: {stderr:?}"));
    }
    p
}

fn assert_fails(out: &Output, code: i32, needles: &[&str], what: &str) {
    let p = problems(out, code, needles);
    assert!(p.is_empty(), "{what}:\n  {}", p.join("\n  "));
}

/// One bad scene through `check` and `run --out`: problems found, if any.
fn bad_scene_problems((file, key, extra): (&str, &str, &str), dir: &Path) -> Vec<String> {
    let path = scene_path(file);
    let path = path.to_str().unwrap();
    let out_file = dir.join(file.replace(".toml", ".h5"));
    let mut all = Vec::new();
    let runs = [
        ("check", flicker(&["check", path])),
        (
            "run",
            flicker(&["run", path, "--quiet", "--out", out_file.to_str().unwrap()]),
        ),
    ];
    for (cmd, out) in runs {
        let mut p = problems(&out, 2, &[file, key, extra]);
        if out_file.exists() {
            p.push("output file created".into());
        }
        all.extend(p.into_iter().map(|m| format!("{file} ({cmd}): {m}")));
    }
    all
}

#[test]
fn bad_scenes_exit_2_with_one_line() {
    let dir = temp_dir("scenes");
    let failures: Vec<String> = CASES
        .iter()
        .flat_map(|&c| bad_scene_problems(c, &dir))
        .collect();
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    assert_no_problems(&failures);
    assert!(left.is_empty(), "files left in the output folder: {left:?}");
}

/// Needs the memory check in `Plan::new` to run before the mode set is built
/// (today `ModeSet::new(60000, ..)` allocates tens of GiB first and aborts).
#[test]
fn memory_refusal() {
    assert_refused_alone(MEMORY_CASE, "memory");
}

#[test]
fn observer_memory_refusal() {
    assert_refused_alone(OBSERVER_MEMORY_CASE, "observer-memory");
}

/// One bad scene, in its own output folder, refused by `check` and `run`.
fn assert_refused_alone(case: (&str, &str, &str), tag: &str) {
    let dir = temp_dir(tag);
    let p = bad_scene_problems(case, &dir);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(p.is_empty(), "{}", p.join("\n"));
}

#[test]
fn corpus_is_well_formed() {
    // The table and the folder agree.
    let listed = CASES
        .iter()
        .map(|c| c.0)
        .chain([MEMORY_CASE.0, OBSERVER_MEMORY_CASE.0])
        .collect();
    let files = table_matches_folder(listed, "", "CASES");
    for f in &files {
        let text = std::fs::read_to_string(scene_path(f)).unwrap();
        assert!(
            text.starts_with("# defect: "),
            "{f}: first line must say the defect"
        );
    }
    // The base scene is valid, so each file's one edit is its one defect.
    let scene = flicker::scene::parse(BASE, "base.toml", "base", &[]).expect("BASE must be valid");
    flicker::plan::Plan::new(scene)
        .map_err(|e| e.to_string())
        .expect("BASE must plan");
}

#[test]
fn unreadable_scene_files() {
    let out = flicker(&["check", "/nonexistent/flicker/none.toml"]);
    assert_fails(
        &out,
        2,
        &["/nonexistent/flicker/none.toml", "not found"],
        "nonexistent scene",
    );
    let out = flicker(&[
        "run",
        "/nonexistent/flicker/none.toml",
        "--out",
        "/nonexistent/flicker/x.h5",
    ]);
    assert_fails(
        &out,
        2,
        &["none.toml", "not found"],
        "nonexistent scene (run)",
    );

    let dir = temp_dir("unreadable");
    let d = dir.to_str().unwrap();
    let out = flicker(&["check", d]);
    assert_fails(&out, 2, &[d, "cannot read scene file"], "a folder as scene");
    let binary = dir.join("binary.toml");
    std::fs::write(&binary, [0xff, 0xfe, b'\n', 0x00, 0xc3]).unwrap();
    let out = flicker(&["check", binary.to_str().unwrap()]);
    assert_fails(
        &out,
        2,
        &["binary.toml", "cannot read scene file"],
        "a scene that is not UTF-8",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_overrides() {
    let base = config("dimensionless.toml");
    for (set, needles) in [
        (
            "membrane.kappa",
            &["--set membrane.kappa", "expected KEY=VALUE"][..],
        ),
        ("=1", &["--set =1", "empty key"]),
        (
            "membrane..kappa=1",
            &["--set membrane..kappa=1", "empty key"],
        ),
        (
            "membrane.kappa=-1",
            &["--set membrane.kappa", "dimensionless.toml", "> 0"],
        ),
        ("membrane.kappa=nan", &["--set membrane.kappa", "NaN"]),
        ("membrane.kappa=abc", &["--set membrane.kappa", "\"abc\""]),
        (
            "membrane.kapa=1",
            &["--set membrane.kapa", "unknown key membrane.kapa"],
        ),
        (
            "solvent.eta=1",
            &["--set solvent.eta", "unknown key solvent"],
        ),
        (
            "membrane.kappa.x=1",
            &["--set membrane.kappa.x", "membrane.kappa is not a table"],
        ),
        (
            "membrane={kappa=-2}",
            &["--set membrane", "membrane.kappa = -2"],
        ),
        ("box.n=15", &["--set box.n", "an even integer"]),
        (
            "run.steps=1\nrun.seed=2",
            &["--set run.steps", "an integer"],
        ),
    ] {
        let out = flicker(&["check", &base, "--set", set]);
        assert_fails(&out, 2, needles, &format!("--set {set:?}"));
    }
    // TOML-quoted keys and a key set twice (last-wins would hide a typo).
    assert_fails(
        &flicker(&["check", &base, "--set", "\"membrane.kappa\"=5"]),
        2,
        &["without quotes"],
        "--set with quotes",
    );
    assert_fails(
        &flicker(&[
            "check",
            &base,
            "--set",
            "membrane.kappa=5",
            "--set",
            "membrane.kappa = 6",
        ]),
        2,
        &["--set membrane.kappa given more than once"],
        "--set twice",
    );
}

#[test]
fn bad_threads() {
    let base = config("dimensionless.toml");
    assert_fails(
        &flicker(&["check", &base, "--threads", "0"]),
        2,
        &["--threads 0"],
        "--threads 0",
    );
    let dir = temp_dir("threads");
    let x = dir.join("x.h5");
    let out = flicker(&["run", &base, "--threads", "0", "--out", x.to_str().unwrap()]);
    assert_fails(&out, 2, &["--threads 0"], "run --threads 0");
    assert!(!x.exists());
    let cores = std::thread::available_parallelism().unwrap().get();
    let many = (4 * cores + 1).to_string();
    assert_fails(
        &flicker(&["check", &base, "--threads", &many]),
        2,
        &[&format!("--threads {many}: must be in [1, {}]", 4 * cores)],
        "--threads above 4 per core",
    );
    // The parser's own errors are one line too, with what they list.
    assert_fails(
        &flicker(&["check", &base, "--threads", "many"]),
        2,
        &["invalid value 'many' for '--threads"],
        "--threads many",
    );
    assert_fails(
        &flicker(&["check", &base, "--bogus"]),
        2,
        &["unexpected argument '--bogus'"],
        "--bogus",
    );
    assert_fails(
        &flicker(&["check"]),
        2,
        &["not provided: <SCENE>"],
        "no scene",
    );
    assert_fails(
        &flicker(&["merge", "a.h5"]),
        2,
        &["not provided: --out <OUT>"],
        "merge without --out",
    );
    assert_fails(
        &flicker(&["fit", "x.txt", "--model", "foo"]),
        2,
        &[
            "invalid value 'foo'",
            "[possible values: elastic-surface, director]",
        ],
        "fit --model foo",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

const FAST: [&str; 6] = [
    "--set",
    "run.steps=200",
    "--set",
    "observe.correlation.max_lag=5",
    "--set",
    "run.replicas=1",
];

#[test]
fn existing_output_needs_force() {
    let base = config("dimensionless.toml");
    let dir = temp_dir("twice");
    let x = dir.join("x.h5");
    let xs = x.to_str().unwrap();
    let mut args = vec!["run", base.as_str(), "--quiet", "--out", xs];
    args.extend(FAST);
    let first = flicker(&args);
    assert_eq!(
        first.status.code(),
        Some(0),
        "first run failed: {}",
        String::from_utf8_lossy(&first.stderr)
    );
    let before = std::fs::read(&x).expect("first run wrote no file");
    let second = flicker(&args);
    assert_fails(
        &second,
        2,
        &[xs, "output exists", "--force"],
        "second run without --force",
    );
    assert_eq!(
        std::fs::read(&x).unwrap(),
        before,
        "the first file was changed"
    );
    // No temporary file left behind by the refused run.
    let temps: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|f| f.starts_with('.'))
        .collect();
    assert!(temps.is_empty(), "temporary files left: {temps:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// An hmc chain that accepts none of its moves never leaves its start state: exit 1
/// naming the replica and dynamics.dt, and no result file (the step is below the
/// harmonic limit 2, but the start, a harmonic draw of a strongly nonlinear sheet,
/// is rejected by every trajectory).
#[test]
fn a_sampler_that_never_moves_writes_no_result() {
    let dir = temp_dir("frozen");
    let scene = dir.join("frozen.toml");
    let text = std::fs::read_to_string(scene_path("hmc_dt_two.toml"))
        .unwrap()
        .replace("dt = 2.0", "dt = 1.9\nhmc_steps = 3")
        .replace(
            "lame_mu = 1.0\nlame_lambda = 1.0",
            "lame_mu = 100.0\nlame_lambda = 100.0\nkT = 100.0",
        );
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("frozen.h5");
    let o = flicker(&[
        "run",
        scene.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_fails(
        &o,
        1,
        &[
            "replica 0",
            "accepted none of its moves",
            "dynamics.dt = 1.9e0",
            "lower dynamics.dt",
        ],
        "frozen hmc chain",
    );
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unwritable_output_exits_1() {
    let base = config("dimensionless.toml");
    let mut args = vec![
        "run",
        base.as_str(),
        "--quiet",
        "--out",
        "/proc/flicker-test/x.h5",
    ];
    args.extend(FAST);
    let out = flicker(&args);
    assert_fails(&out, 1, &["/proc/flicker-test"], "output under /proc");
}

// ---------------------------------------------------------------- fuzz

/// xorshift64*: deterministic, no crates.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn pick<'a, T>(&mut self, v: &'a [T]) -> &'a T {
        &v[self.below(v.len())]
    }
}

const JUNK: &[&str] = &[
    "-1",
    "1e999",
    "\"x\"",
    "[]",
    "0",
    "-0.0",
    "nan",
    "-inf",
    "inf",
    "1e-320",
    "1e300",
    "1e150",
    "1.5",
    "2.0",
    "3",
    "4",
    "65534",
    "65536",
    "9223372036854775807",
    "-9223372036854775808",
    "4611686018427387903",
    "true",
    "{}",
    "\"\"",
    "[1, 2]",
    "{ a = 1 }",
    "\"distinct\"",
    "\"heun\"",
    "\"euler-maruyama\"",
    "\"flat\"",
    "\"zimm\"",
    "0x10",
    "1_000",
    "\"a\\nb\"",
    "'''a\nb'''",
    "1979-05-27",
];
const CHARS: &[char] = &[
    '=', '[', ']', '"', '\'', '\n', '#', '.', '-', 'e', '0', '9', '\\', '{', '}', ',', ' ',
    '\u{0}', 'é',
];

/// Character offsets of the numbers in `t` (start, end).
fn numbers(t: &[char]) -> Vec<(usize, usize)> {
    let mut v = Vec::new();
    let mut i = 0;
    while i < t.len() {
        if t[i].is_ascii_digit()
            && (i == 0 || !(t[i - 1].is_ascii_alphanumeric() || t[i - 1] == '.'))
        {
            let start = if i > 0 && t[i - 1] == '-' { i - 1 } else { i };
            let mut end = i;
            while end < t.len()
                && (t[end].is_ascii_alphanumeric() || matches!(t[end], '.' | '+' | '-' | '_'))
            {
                end += 1;
            }
            v.push((start, end));
            i = end;
        } else {
            i += 1;
        }
    }
    v
}

fn mutate(text: &str, rng: &mut Rng) -> String {
    let mut t: Vec<char> = text.chars().collect();
    for _ in 0..1 + rng.below(3) {
        let lines: Vec<String> = t
            .iter()
            .collect::<String>()
            .split_inclusive('\n')
            .map(String::from)
            .collect();
        match rng.below(7) {
            0 if !t.is_empty() => {
                t.remove(rng.below(t.len()));
            }
            1 if !lines.is_empty() => {
                let mut l = lines.clone();
                let i = rng.below(l.len());
                l.insert(i, l[i].clone());
                t = l.concat().chars().collect();
            }
            2 if t.len() > 1 => {
                let (a, b) = (rng.below(t.len()), rng.below(t.len()));
                t.swap(a, b);
            }
            3 => {
                let nums = numbers(&t);
                if !nums.is_empty() {
                    let (s, e) = *rng.pick(&nums);
                    t.splice(s..e, rng.pick(JUNK).chars());
                }
            }
            4 => {
                let i = rng.below(t.len() + 1);
                t.insert(i, *rng.pick(CHARS));
            }
            5 if !lines.is_empty() => {
                let mut l = lines.clone();
                l.remove(rng.below(l.len()));
                t = l.concat().chars().collect();
            }
            6 if lines.len() > 1 => {
                let mut l = lines.clone();
                let (a, b) = (rng.below(l.len()), rng.below(l.len()));
                l.swap(a, b);
                t = l.concat().chars().collect();
            }
            _ => {}
        }
    }
    t.into_iter().collect()
}

fn check_error(e: &flicker::error::Error, stage: &str) -> Result<(), String> {
    let m = e.to_string();
    if m.contains('\n') || !m.contains("fuzz.toml") || e.exit_code() != 2 {
        return Err(format!(
            "{stage} error is not one input-error line naming fuzz.toml: {m:?}"
        ));
    }
    Ok(())
}

/// Parse and plan one text. Ok(true) if it planned.
fn fuzz_one(text: &str) -> Result<bool, String> {
    let scene = match flicker::scene::parse(text, "fuzz.toml", "fuzz", &[]) {
        Ok(s) => s,
        Err(e) => return check_error(&e, "parse").map(|_| false),
    };
    // The resolved text stored in every output file reads back to the same scene.
    let again = flicker::scene::parse(&scene.resolved, "fuzz.toml", "fuzz", &[])
        .map_err(|e| format!("resolved text does not parse: {e}\n{}", scene.resolved))?;
    if (
        &again.membrane,
        &again.box_,
        &again.dynamics,
        &again.run,
        &again.observe,
    ) != (
        &scene.membrane,
        &scene.box_,
        &scene.dynamics,
        &scene.run,
        &scene.observe,
    ) {
        return Err(format!(
            "resolved text reads back differently:\n{}",
            scene.resolved
        ));
    }
    // Plan small scenes only: the point is validation, not building big grids.
    if scene.box_.n > 128 || flicker::plan::memory_estimate(&scene, 1, 1) > 256 << 20 {
        return Ok(false);
    }
    match flicker::plan::Plan::new(scene) {
        Ok(_) => Ok(true),
        Err(e) => check_error(&e, "plan").map(|_| false),
    }
}

#[test]
fn fuzz_parse_and_plan() {
    let mut seeds: Vec<String> = vec![BASE.to_string()];
    for c in [
        "dimensionless.toml",
        "helfrich-rouse.toml",
        "helfrich-tension.toml",
        "helfrich-zimm.toml",
        "director.toml",
        "director-frictional.toml",
        "director-tensionless.toml",
    ] {
        seeds.push(std::fs::read_to_string(config(c)).unwrap());
    }
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let (mut planned, mut failures) = (0, Vec::new());
    let start = std::time::Instant::now();
    for i in 0..4000 {
        let seed = &seeds[i % seeds.len()];
        let text = mutate(seed, &mut rng);
        match catch_unwind(AssertUnwindSafe(|| fuzz_one(&text))) {
            Ok(Ok(p)) => planned += usize::from(p),
            Ok(Err(m)) => failures.push(format!("case {i}: {m}\n--- input:\n{text}")),
            Err(_) => failures.push(format!("case {i}: panicked\n--- input:\n{text}")),
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures; first ones:\n{}",
        failures.len(),
        failures[..failures.len().min(3)].join("\n\n")
    );
    // The mutations are mild enough that some scenes stay valid.
    assert!(planned > 100, "only {planned} mutated scenes planned");
    eprintln!(
        "fuzz: {planned} of 4000 mutated scenes planned in {:?}",
        start.elapsed()
    );
}

/// `flicker dispersion` scenes (tests/bad_scenes/dispersion/), each one defect away
/// from configs/bilayer-water.toml with 50 points: (file, key named, one more
/// substring: the line, the allowed range or the reason).
const DISPERSION_CASES: &[(&str, &str, &str)] = &[
    (
        "density_zero.toml",
        "fluid.density = 0.0",
        "a finite number > 0",
    ),
    (
        "density_missing.toml",
        "missing key fluid.density",
        "density",
    ),
    (
        "density_string.toml",
        "fluid.density",
        "a finite number > 0",
    ),
    (
        "viscosity_negative.toml",
        "dynamics.viscosity",
        "a finite number > 0",
    ),
    (
        "viscosity_inviscid.toml",
        "dynamics.viscosity = 1e-40",
        ">= 2.430e-21",
    ),
    (
        "viscosity_missing.toml",
        "missing key dynamics.viscosity",
        "viscosity",
    ),
    (
        "q_min_zero.toml",
        "dispersion.q_min = 0.0",
        "a finite number > 0",
    ),
    (
        "q_max_below_q_min.toml",
        "dispersion.q_max = 1e-6",
        "> dispersion.q_min",
    ),
    ("q_max_infinite.toml", "dispersion.q_max = inf", "finite"),
    (
        "points_one.toml",
        "dispersion.points = 1",
        "an integer in [2, 100000]",
    ),
    (
        "points_float.toml",
        "dispersion.points = 50.5",
        "an integer in [2, 100000]",
    ),
    (
        "points_huge.toml",
        "dispersion.points = 100000000",
        "an integer in [2, 100000]",
    ),
    (
        "unknown_key.toml",
        "fluid.densty",
        "known in [fluid]: density",
    ),
    (
        "box_table.toml",
        "box is not used by `flicker dispersion`",
        "box_table.toml:8:",
    ),
    (
        "integrator.toml",
        "dynamics.integrator is not used",
        "integrator.toml:13:",
    ),
    (
        "unstable_tension.toml",
        "membrane.tension = -1.0",
        "unstable",
    ),
    (
        "no_dispersion_table.toml",
        "missing key dispersion.q_min",
        "wave number",
    ),
];

fn dispersion_scene(file: &str) -> PathBuf {
    scene_path("dispersion").join(file)
}

#[test]
fn bad_dispersion_scenes_exit_2_with_one_line() {
    let dir = temp_dir("dispersion");
    let mut failures = Vec::new();
    for &(file, key, extra) in DISPERSION_CASES {
        let path = dispersion_scene(file);
        let out_file = dir.join(file.replace(".toml", ".h5"));
        let out = flicker(&[
            "dispersion",
            path.to_str().unwrap(),
            "--out",
            out_file.to_str().unwrap(),
        ]);
        let mut p = problems(&out, 2, &[file, key, extra]);
        if out_file.exists() || out_file.with_extension("svg").exists() {
            p.push("output file created".into());
        }
        failures.extend(p.into_iter().map(|m| format!("{file} (dispersion): {m}")));
    }
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    let _ = std::fs::remove_dir_all(&dir);
    assert_no_problems(&failures);
    assert!(left.is_empty(), "files left in the output folder");
}

#[test]
fn dispersion_corpus_is_well_formed() {
    let listed = DISPERSION_CASES.iter().map(|c| c.0).collect();
    let files = table_matches_folder(listed, "dispersion", "DISPERSION_CASES");
    for f in &files {
        let text = std::fs::read_to_string(dispersion_scene(f)).unwrap();
        assert!(
            text.starts_with("# defect: "),
            "{f}: first line must say the defect"
        );
    }
    // The base (the first file with its one defect undone) is valid.
    let base = std::fs::read_to_string(dispersion_scene("density_zero.toml"))
        .unwrap()
        .replace("density = 0.0", "density = 2.43e-10");
    flicker::scene::parse_dispersion(&base, "base.toml", "base", &[]).expect("base must be valid");
}

/// A dispersion scene given to `run`/`check`, and a simulation scene given to
/// `dispersion`: refused with the key that does not belong.
#[test]
fn dispersion_and_simulation_scenes_do_not_mix() {
    let bilayer = config("bilayer-water.toml");
    let out = flicker(&["check", bilayer.as_str()]);
    assert_fails(
        &out,
        2,
        &["bilayer-water.toml"],
        "check on a dispersion scene",
    );
    let dir = temp_dir("mix");
    let x = dir.join("x.h5");
    let sim = config("dimensionless.toml");
    let out = flicker(&["dispersion", sim.as_str(), "--out", x.to_str().unwrap()]);
    assert_fails(
        &out,
        2,
        &["dimensionless.toml", "not used by `flicker dispersion`"],
        "dispersion on a simulation scene",
    );
    assert!(!x.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `membrane.model = "cylinder"` scenes (tests/bad_scenes/cylinder/), each one defect
/// away from a small valid cylinder scene: (file, key named, one more substring).
const CYLINDER_CASES: &[(&str, &str, &str)] = &[
    (
        "length_missing.toml",
        "missing key cylinder.length",
        "length",
    ),
    (
        "radius_zero.toml",
        "cylinder.radius = 0.0",
        "a finite number > 0",
    ),
    (
        "max_n_huge.toml",
        "cylinder.max_n = 1000",
        "an integer in [0, 64]",
    ),
    (
        "max_m_negative.toml",
        "cylinder.max_m = -1",
        "an integer in [0, 256]",
    ),
    (
        "kinetics_zimm.toml",
        "dynamics.kinetics = \"zimm\"",
        "one of \"rouse\"",
    ),
    (
        "friction_missing.toml",
        "missing key dynamics.friction",
        "1/lambda",
    ),
    (
        "area_conservation_string.toml",
        "membrane.area_conservation = \"yes\"",
        "true or false",
    ),
    (
        "pressure_string.toml",
        "membrane.pressure = \"high\"",
        "a finite number",
    ),
    (
        "pressure_nan.toml",
        "membrane.pressure = NaN",
        "a finite number",
    ),
    (
        "tension_key.toml",
        "membrane.tension is not used",
        "tension_key.toml:5:",
    ),
    ("box_table.toml", "box is not used", "box_table.toml:8:"),
    ("one_replica.toml", "run.replicas = 1", "at least 2"),
    (
        "steps_too_few.toml",
        "steps_too_few.toml:20: run.steps = 1: must be at least 4 for a stochastic cylinder run",
        "rate estimator",
    ),
    (
        "no_modes.toml",
        "no_modes.toml:12: cylinder.max_n = 0, cylinder.max_m = 0: no modes to run",
        "raise cylinder.max_m to at least 1 or cylinder.max_n to at least 2",
    ),
    (
        "no_modes_translation.toml",
        "cylinder.max_n = 1, cylinder.max_m = 0: no modes to run",
        "(1, 0) is a rigid translation",
    ),
    (
        "unknown_key.toml",
        "cylinder.lenght",
        "known in [cylinder]: length",
    ),
    (
        "initial_bad.toml",
        "run.initial = \"flat\"",
        "\"perturbed\"",
    ),
    (
        "unstable_high.toml",
        "membrane.pressure = 1.2",
        "unstable band n = 0; fastest growing mode (n, m) = (0, 1)",
    ),
    (
        "unstable_low.toml",
        "membrane.pressure = -2.5",
        "unstable band n = +-1; fastest growing mode (n, m) = (1, 2)",
    ),
];

#[test]
fn bad_cylinder_scenes_exit_2_with_one_line() {
    let dir = temp_dir("cylinder");
    let mut failures = Vec::new();
    for &(file, key, extra) in CYLINDER_CASES {
        let path = scene_path("cylinder").join(file);
        let out_file = dir.join(file.replace(".toml", ".h5"));
        for cmd in ["run", "check"] {
            let out = flicker(&[
                cmd,
                path.to_str().unwrap(),
                "--out",
                out_file.to_str().unwrap(),
            ]);
            let out = if cmd == "check" {
                flicker(&[cmd, path.to_str().unwrap()])
            } else {
                out
            };
            let p = problems(&out, 2, &[file, key, extra]);
            if out_file.exists() {
                failures.push(format!("{file}: output file created"));
            }
            failures.extend(
                p.into_iter()
                    .map(|m| format!("{file} (cylinder {cmd}): {m}")),
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert_no_problems(&failures);
    table_matches_folder(
        CYLINDER_CASES.iter().map(|c| c.0).collect(),
        "cylinder",
        "CYLINDER_CASES",
    );
}

/// Area-constraint scenes (tests/bad_scenes/area/, `membrane.area_constraint`), and
/// planar scenes that borrow their keys: (file, key named, one more substring).
const AREA_CASES: &[(&str, &str, &str)] = &[
    (
        "area_constraint_string.toml",
        "membrane.area_constraint = \"yes\"",
        "true or false",
    ),
    (
        "excess_area_zero.toml",
        "membrane.excess_area = 0.0",
        "a number in (0, 1]",
    ),
    (
        "excess_area_missing.toml",
        "missing key membrane.excess_area",
        "in (0, 1]",
    ),
    (
        "excess_area_deterministic.toml",
        "membrane.excess_area is only used by a stochastic fixed-area run",
        "excess_area_deterministic.toml:5:",
    ),
    (
        "noise_string.toml",
        "dynamics.noise = \"off\"",
        "true or false",
    ),
    (
        "dt_relative_negative.toml",
        "dynamics.dt_relative = -0.01",
        "a number in (0, 0.1]",
    ),
    (
        "dt_relative_with_noise.toml",
        "dynamics.dt_relative is only used with dynamics.noise = false",
        "dt_relative_with_noise.toml:15:",
    ),
    (
        "bump_width_missing.toml",
        "missing key run.bump_width",
        "bump width",
    ),
    (
        "bump_width_too_large.toml",
        "run.bump_width = 5.0",
        "box.length/8",
    ),
    (
        "bump_height_negative.toml",
        "run.bump_height = -0.1",
        "a finite number > 0",
    ),
    (
        "bump_height_tiny.toml",
        "bump_height_tiny.toml:20: run.bump_height = 1e-120: must be >= ",
        "a factor 1e108 above the smallest normal float 2.2e-308",
    ),
    (
        "bump_every_zero.toml",
        "observe.bump.every = 0",
        "an integer in [1, 10]",
    ),
    (
        "tension_with_constraint.toml",
        "membrane.tension is not used with membrane.area_constraint = true",
        "tension_with_constraint.toml:5:",
    ),
    (
        "tension_unstable.toml",
        "membrane.tension = -1.0",
        "physically unstable",
    ),
    (
        "initial_equilibrium_deterministic.toml",
        "run.initial = \"equilibrium\"",
        "\"gaussian-bump\" with dynamics.noise = false",
    ),
    (
        "replicas_deterministic.toml",
        "run.replicas = 4",
        "1 with dynamics.noise = false",
    ),
    (
        "stochastic_no_spectrum.toml",
        "needs [observe.spectrum]",
        "stochastic",
    ),
    (
        "spectrum_on_deterministic.toml",
        "observe.spectrum is only used with dynamics.noise = true",
        "spectrum_on_deterministic.toml:22:",
    ),
    (
        "model_director.toml",
        "membrane.model = \"director\"",
        "one of \"elastic-surface\"",
    ),
    (
        "correlation_on_area.toml",
        "observe.correlation is not used by an area-constraint scene",
        "correlation_on_area.toml:23:",
    ),
    (
        "zimm_no_viscosity.toml",
        "missing key dynamics.viscosity",
        "kinetics = \"zimm\"",
    ),
    (
        "checkpoint_on_area.toml",
        "run.checkpoint_every is not used by an area-constraint scene",
        "checkpoint_on_area.toml:18:",
    ),
    (
        "bump_on_planar.toml",
        "run.initial = \"gaussian-bump\" is only used with membrane.area_constraint",
        "bump_on_planar.toml:16:",
    ),
    (
        "bump_width_on_planar.toml",
        "run.bump_width is only used with membrane.area_constraint",
        "bump_width_on_planar.toml:17:",
    ),
];

#[test]
fn bad_area_scenes_exit_2_with_one_line() {
    let dir = temp_dir("area");
    let mut failures = Vec::new();
    for &(file, key, extra) in AREA_CASES {
        let path = scene_path("area").join(file);
        let out_file = dir.join(file.replace(".toml", ".h5"));
        for cmd in ["run", "check"] {
            let out = if cmd == "check" {
                flicker(&[cmd, path.to_str().unwrap()])
            } else {
                flicker(&[
                    cmd,
                    path.to_str().unwrap(),
                    "--out",
                    out_file.to_str().unwrap(),
                ])
            };
            let p = problems(&out, 2, &[file, key, extra]);
            if out_file.exists() {
                failures.push(format!("{file}: output file created"));
            }
            failures.extend(p.into_iter().map(|m| format!("{file} (area {cmd}): {m}")));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert_no_problems(&failures);
    table_matches_folder(
        AREA_CASES.iter().map(|c| c.0).collect(),
        "area",
        "AREA_CASES",
    );
}
