//! Same seed -> same bits, whatever the thread count or the split of the replicas.

use crate::common::{self, *};
use flicker::ensemble;
use flicker::observe::{Section, SeriesSet};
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
        let mut pool = parts[2].pools[k].clone();
        pool.merge(&parts[0].pools[k]);
        pool.merge(&parts[1].pools[k]);
        let merged: SeriesSet = pool.finish();
        assert_eq!(merged, whole.series[k], "observer {}", o.name());
        assert_eq!(
            bits(&[o.reduce(&merged)]),
            bits(&[whole.sections[k].clone()])
        );
    }
}

/// Twenty replicas of 256 blocks each exceed the block cap, so replicas are
/// summed in groups of four; slices that cut through groups still merge to the
/// same bits as one run.
#[test]
fn uneven_slices_through_replica_groups_merge_to_the_same_bits() {
    let text = common::helfrich(
        16,
        16.0,
        1.0,
        0.1,
        "kinetics = \"zimm\"\nviscosity = 1.0\ndt = 0.1",
        "steps = 2560\nreplicas = 20\nseed = 9",
        "[observe.spectrum]\nevery = 1",
    );
    let p = plan(&text, &[]);
    let pb = ProgressBar::hidden();
    let whole = ensemble::run(&p, 0..20, &pb).unwrap();
    let blocks = whole.series[0].parts[0].n_blocks();
    assert!(blocks < 20 * 256, "no grouping happened ({blocks} blocks)");
    let slices = [0..7, 7..8, 8..20];
    let parts: Vec<_> = slices
        .iter()
        .map(|r| ensemble::run(&p, r.clone(), &pb).unwrap())
        .collect();
    let mut pool = parts[1].pools[0].clone();
    pool.merge(&parts[2].pools[0]);
    pool.merge(&parts[0].pools[0]);
    let merged = pool.finish();
    assert_eq!(merged, whole.series[0]);
    assert_eq!(
        bits(&[p.observers[0].reduce(&merged)]),
        bits(&whole.sections)
    );
}
