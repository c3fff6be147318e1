//! Ensembles split across batch jobs: `run --replicas START..END` slices merged by
//! `flicker merge` give the file of one run of all replicas, bit for bit in every
//! dataset and attribute but the timestamps; inconsistent parts are refused.
use crate::common::BIN;

use flicker::io::h5::Reader;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Several observers, 12 replicas of 256 blocks in the fastest bins: the merge
/// groups replicas, so the uneven slices below cut through groups.
const SCENE: &str = r#"[membrane]
kappa = 1.0
tension = 0.2

[box]
n = 16
length = 16.0

[dynamics]
kinetics = "zimm"
viscosity = 1.0
dt = 0.05

[run]
steps = 6000
replicas = 12
seed = 77

[observe.spectrum]
every = 1

[observe.correlation]
every = 2
max_lag = 10

[observe.msd]
every = 5
max_lag = 8

[observe.response]
every = 5
max_lag = 8
q_max = 1.0
"#;

fn dir(tag: &str) -> PathBuf {
    let d =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("split-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn flicker(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn ok(o: Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `run SCENE --replicas RANGE --out DIR/NAME` for each (RANGE, NAME).
fn run_slices(scene: &str, d: &Path, slices: &[(&str, &str)]) {
    for (r, name) in slices {
        let out = d.join(name);
        ok(flicker(&[
            "run",
            scene,
            "--quiet",
            "--replicas",
            r,
            "--out",
            out.to_str().unwrap(),
        ]));
    }
}

fn fingerprint(p: &Path) -> Vec<(String, String)> {
    Reader::open(p)
        .unwrap()
        .fingerprint(&["created", "wall_seconds"])
        .unwrap()
}

/// A tethered sheet with the phonons' correlations: observers whose groups nest
/// (`/correlation/phonon_L`), so their slices' `partial_` groups do too.
const TETHERED: &str = r#"[membrane]
model = "tethered"
kappa = 1.0
lame_mu = 1.0
lame_lambda = 1.0
kT = 0.5

[box]
n = 8
length = 8.0

[dynamics]
kinetics = "zimm"
viscosity = 1.0
dt = 0.05

[run]
steps = 2000
replicas = 12
seed = 78

[observe.correlation]
every = 2
max_lag = 10
phonons = true
"#;

#[test]
fn three_uneven_slices_merge_to_the_whole_run_bit_for_bit() {
    slices_merge_to_the_whole_run("ok", SCENE, "msd/dh2");
}

#[test]
fn nested_observer_groups_merge_bit_for_bit() {
    slices_merge_to_the_whole_run("nested", TETHERED, "correlation/phonon_T/rate");
}

/// The whole run against three uneven slices merged; `must_have` is a dataset
/// the comparison must include.
fn slices_merge_to_the_whole_run(tag: &str, text: &str, must_have: &str) {
    let d = dir(tag);
    let scene = d.join("s.toml");
    std::fs::write(&scene, text).unwrap();
    let s = scene.to_str().unwrap();
    let path = |n: &str| d.join(n).to_str().unwrap().to_string();
    ok(flicker(&["run", s, "--quiet", "--out", &path("all.h5")]));
    run_slices(
        s,
        &d,
        &[("0..2", "a.h5"), ("2..3", "b.h5"), ("3..12", "c.h5")],
    );
    ok(flicker(&[
        "merge",
        &path("c.h5"),
        &path("a.h5"),
        &path("b.h5"),
        "--out",
        &path("merged.h5"),
        "--quiet",
    ]));
    let (a, b) = (
        fingerprint(&d.join("all.h5")),
        fingerprint(&d.join("merged.h5")),
    );
    assert!(a.len() > 40, "only {} entries compared", a.len());
    assert!(
        a.iter().any(|(n, _)| n == must_have),
        "{must_have} not compared"
    );
    let names: Vec<&String> = a.iter().map(|x| &x.0).collect();
    assert_eq!(names, b.iter().map(|x| &x.0).collect::<Vec<_>>());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x, y, "{} differs", x.0);
    }
    // A slice alone is a valid (partial) result file too.
    let part = fingerprint(&d.join("c.h5"));
    assert!(part.iter().any(|(n, _)| n.starts_with("partial_")));
    assert!(!a.iter().any(|(n, _)| n.starts_with("partial_")));
    let _ = std::fs::remove_dir_all(&d);
}

/// `merge --partial`: slices covering replicas 0..5 of 12 merge into the file that
/// `run --replicas 0..5` writes, bit for bit (blocks included), and that file merges
/// with the slice 5..12 into the whole run's file. Parts with a gap are refused
/// naming it, with or without --partial; without it, a partial cover is refused
/// naming --partial.
#[test]
fn partial_merge_is_the_slice_of_the_replicas_covered() {
    let d = dir("partial");
    let scene = d.join("s.toml");
    std::fs::write(&scene, SCENE.replace("steps = 6000", "steps = 2000")).unwrap();
    let s = scene.to_str().unwrap();
    let path = |n: &str| d.join(n).to_str().unwrap().to_string();
    ok(flicker(&["run", s, "--quiet", "--out", &path("all.h5")]));
    run_slices(
        s,
        &d,
        &[
            ("0..2", "a.h5"),
            ("2..5", "b.h5"),
            ("0..5", "direct.h5"),
            ("5..12", "c.h5"),
            ("7..12", "late.h5"),
        ],
    );
    let merge = |parts: &[&str], out: &str, partial: bool| {
        let mut args = vec!["merge".to_string()];
        args.extend(parts.iter().map(|p| path(p)));
        args.extend(["--out".into(), path(out), "--quiet".into()]);
        if partial {
            args.push("--partial".into());
        }
        flicker(&args.iter().map(String::as_str).collect::<Vec<_>>())
    };
    ok(merge(&["b.h5", "a.h5"], "ab.h5", true));
    let (x, y) = (
        fingerprint(&d.join("direct.h5")),
        fingerprint(&d.join("ab.h5")),
    );
    assert!(x.iter().any(|(n, _)| n.starts_with("partial_")));
    assert!(x.len() > 40, "only {} entries compared", x.len());
    assert_eq!(x, y, "merge --partial differs from run --replicas 0..5");
    ok(merge(&["ab.h5", "c.h5"], "whole.h5", false));
    assert_eq!(
        fingerprint(&d.join("all.h5")),
        fingerprint(&d.join("whole.h5")),
        "the partial merge and the rest differ from the whole run"
    );
    refused(
        &merge(&["a.h5", "b.h5"], "m.h5", false),
        &["replicas 5..12", "--partial"],
    );
    refused(
        &merge(&["ab.h5", "late.h5"], "m.h5", true),
        &["replicas 5..7", "in no part", "contiguous"],
    );
    let _ = std::fs::remove_dir_all(&d);
}

fn refused(o: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "{err:?} lacks {n:?}");
    }
}

#[test]
fn inconsistent_parts_are_refused_naming_part_and_reason() {
    let d = dir("bad");
    let scene = d.join("s.toml");
    std::fs::write(&scene, SCENE.replace("steps = 6000", "steps = 400")).unwrap();
    let s = scene.to_str().unwrap();
    let path = |n: &str| d.join(n).to_str().unwrap().to_string();
    ok(flicker(&[
        "run",
        s,
        "--quiet",
        "--replicas",
        "0..3",
        "--out",
        &path("a.h5"),
    ]));
    ok(flicker(&[
        "run",
        s,
        "--quiet",
        "--replicas",
        "2..12",
        "--out",
        &path("b.h5"),
    ]));
    ok(flicker(&[
        "run",
        s,
        "--quiet",
        "--replicas",
        "3..12",
        "--out",
        &path("c.h5"),
    ]));
    ok(flicker(&[
        "run",
        s,
        "--quiet",
        "--replicas",
        "3..12",
        "--set",
        "run.seed=5",
        "--out",
        &path("other.h5"),
    ]));
    let out = path("m.h5");
    refused(
        &flicker(&["merge", &path("a.h5"), &path("b.h5"), "--out", &out]),
        &["b.h5", "overlap", "a.h5"],
    );
    refused(
        &flicker(&["merge", &path("c.h5"), "--out", &out]),
        &["replicas 0..3", "in no part"],
    );
    refused(
        &flicker(&["merge", &path("a.h5"), &path("other.h5"), "--out", &out]),
        &[
            "other.h5",
            "scene differs",
            "run.seed = 77 in the first, 5 in this one",
        ],
    );
    std::fs::write(d.join("empty.h5"), b"").unwrap();
    refused(
        &flicker(&["merge", &path("a.h5"), &path("empty.h5"), "--out", &out]),
        &["empty.h5", "empty"],
    );
    let bytes = std::fs::read(d.join("a.h5")).unwrap();
    std::fs::write(d.join("trunc.h5"), &bytes[..bytes.len() / 3]).unwrap();
    refused(
        &flicker(&["merge", &path("trunc.h5"), &path("c.h5"), "--out", &out]),
        &["trunc.h5"],
    );
    std::fs::write(d.join("text.h5"), b"q S S_err\n1 2 3\n").unwrap();
    refused(
        &flicker(&["merge", &path("text.h5"), &path("c.h5"), "--out", &out]),
        &["text.h5"],
    );
    for (r, why) in [
        ("3..2", "START must be below END"),
        ("0..13", "at most run.replicas = 12"),
        ("a..3", "START"),
        ("5", "START..END"),
    ] {
        refused(
            &flicker(&["run", s, "--replicas", r, "--out", &path("x.h5")]),
            &["--replicas", why],
        );
    }
    assert!(!d.join("m.h5").exists() && !d.join("x.h5").exists());
    let o = flicker(&["merge", &path("missing.h5"), "--out", &out]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&d);
}
