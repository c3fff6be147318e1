//! Same seed -> same bits, whatever the thread count or the split of the replicas.

mod common;
use common::*;
use flicker::ensemble;
use flicker::observe::{Data, Section, SeriesSet};
use indicatif::ProgressBar;

fn scene() -> String {
    let obs = "[observe.spectrum]\nevery = 3\nbins = 6\n\n[observe.correlation]\nevery = 2\nmax_lag = 10\n";
    helfrich(
        12,
        12.0,
        1.0,
        0.1,
        "kinetics = \"zimm\"\nviscosity = 1.0\ndt = 0.05",
        "steps = 3000\nreplicas = 5\nseed = 99",
        obs,
    )
}

fn bits(secs: &[Section]) -> Vec<(String, Vec<u64>)> {
    let mut out = Vec::new();
    for s in secs {
        for (name, d) in &s.datasets {
            let v = match d {
                Data::F64(v) | Data::F64x2(v, _, _) => v.iter().map(|x| x.to_bits()).collect(),
                Data::U64(v) => v.clone(),
            };
            out.push((format!("{}/{name}", s.group), v));
        }
    }
    out
}

fn run_threads(threads: usize) -> Vec<Section> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| run(&scene(), &[]))
}

#[test]
fn same_seed_same_bits_for_one_and_two_threads() {
    let a = run_threads(1);
    let b = run_threads(2);
    let c = run_threads(2);
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(bits(&b), bits(&c));
}

#[test]
fn another_seed_differs() {
    let a = run(&scene(), &[]);
    let b = run(&scene(), &["run.seed=100"]);
    assert_ne!(bits(&a), bits(&b));
}

#[test]
fn split_replicas_merge_to_the_same_bits() {
    let p = plan(&scene(), &[]);
    let pb = ProgressBar::hidden();
    let whole = ensemble::run(&p, 0..5, &pb).unwrap();
    let parts = [
        ensemble::run(&p, 0..2, &pb).unwrap(),
        ensemble::run(&p, 2..3, &pb).unwrap(),
        ensemble::run(&p, 3..5, &pb).unwrap(),
    ];
    for (k, o) in p.observers.iter().enumerate() {
        let mut merged: SeriesSet = o.empty();
        for part in &parts {
            merged.merge(&part.series[k]);
        }
        assert_eq!(merged, whole.series[k], "observer {}", o.name());
        assert_eq!(
            bits(&[o.reduce(&merged)]),
            bits(&[whole.sections[k].clone()])
        );
    }
}
