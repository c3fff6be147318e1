//! Memory per replica for linear models: at most 6 half-spectrum complex arrays
//! (n^2/2 + 2 complex numbers each) beyond the plan's shared tables, measured
//! with a counting allocator around one replica's run.

mod common;
use common::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

struct Counting;
static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let now = CURRENT.fetch_add(l.size(), Relaxed) + l.size();
        PEAK.fetch_max(now, Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        CURRENT.fetch_sub(l.size(), Relaxed);
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

/// The counters are global: the tests take turns.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Peak bytes allocated while one replica runs, above what was allocated before.
fn replica_peak(text: &str) -> (usize, usize) {
    let p = plan(text, &[]);
    let array = p.modes.len() * 16;
    let base = CURRENT.load(Relaxed);
    PEAK.store(base, Relaxed);
    let series = flicker::ensemble::run_replica(&p, 0, &indicatif::ProgressBar::hidden()).unwrap();
    let peak = PEAK.load(Relaxed) - base;
    drop(series);
    (peak, array)
}

#[test]
fn a_replica_holds_at_most_six_half_spectrum_arrays() {
    // One test function: the counters are global, so the cases run one after another.
    let _one_at_a_time = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // `history`: arrays an observer keeps by design (the FDT window holds max_lag + 1
    // snapshots of the forced modes), on top of the state's budget of 6.
    for (label, dynamics, observe, history) in [
        (
            "static draws",
            "integrator = \"exact\"\ndt = 0.01",
            "[observe.spectrum]\nevery = 1\nbins = 32",
            0.0,
        ),
        (
            "exact jumps",
            "integrator = \"exact\"\ndt = 0.01",
            "[observe.spectrum]\nevery = 1\nbins = 32\n\n[observe.msd]\nevery = 1\nmax_lag = 4",
            0.0,
        ),
        (
            "heun every dt",
            "integrator = \"heun\"\ndt = 0.001",
            "[observe.spectrum]\nevery = 10\nbins = 32",
            0.0,
        ),
        (
            "fdt twin",
            "integrator = \"exact\"\ndt = 0.01",
            "[observe.response]\nevery = 1\nmax_lag = 4",
            5.0,
        ),
    ] {
        let text = helfrich(
            256,
            256.0,
            1.0,
            0.0,
            &format!("kinetics = \"rouse\"\nfriction = 1.0\n{dynamics}"),
            "steps = 200\nreplicas = 1\nseed = 3",
            observe,
        );
        let (peak, array) = replica_peak(&text);
        let arrays = peak as f64 / array as f64;
        eprintln!(
            "{label}: peak {peak} bytes during one replica = {arrays:.2} half-spectrum complex arrays"
        );
        assert!(
            arrays <= 6.0 + history,
            "{label}: {arrays:.2} arrays per replica"
        );
    }
}

/// `flicker check`'s memory figure counts what the observers hold (their
/// histories and every block): measured on one replica of a correlation scene
/// whose blocks are most of its memory, the figure is an upper bound and not a
/// loose one. (It once counted the fields and the height's history only, and
/// printed 14 MiB for a run that took 900 MB.)
#[test]
fn the_memory_figure_bounds_the_observers_blocks() {
    let _one_at_a_time = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let text = helfrich(
        128,
        128.0,
        1.0,
        0.0,
        "kinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"exact\"\ndt = 0.01",
        "steps = 3000\nreplicas = 1\nseed = 3",
        "[observe.correlation]\nevery = 1\nmax_lag = 40\nbins = \"distinct\"",
    );
    let p = plan(&text, &[]);
    let comps = p.model.components().len();
    let without = flicker::plan::memory_estimate(&p.scene, comps, 1);
    let with = flicker::plan::memory_with_observers(&p.scene, comps, 1, &p.observers);
    let (peak, _) = replica_peak(&text);
    eprintln!("peak {peak} bytes; estimate {with} bytes, {without} without the observers");
    assert!(peak as u64 <= with, "peak {peak} above the estimate {with}");
    assert!(
        peak as u64 > 3 * without,
        "peak {peak}: the observers' blocks should dominate this scene (estimate without them {without})"
    );
    assert!(
        with < 3 * peak as u64,
        "estimate {with} more than 3x the peak {peak}"
    );
}
