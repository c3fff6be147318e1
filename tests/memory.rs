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

/// A 128² Rouse sheet stepped exactly (dt = 0.01), with `run` and `observe`.
fn rouse_128(run: &str, observe: &str) -> String {
    helfrich(
        128,
        128.0,
        1.0,
        0.0,
        "kinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"exact\"\ndt = 0.01",
        run,
        observe,
    )
}

/// `flicker check`'s memory figure counts what the observers hold (their
/// histories and every block): measured on one replica of a correlation scene
/// whose blocks are most of its memory, the figure is an upper bound and not a
/// loose one. (It once counted the fields and the height's history only, and
/// printed 14 MiB for a run that took 900 MB.)
#[test]
fn the_memory_figure_bounds_the_observers_blocks() {
    let _one_at_a_time = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let text = rouse_128(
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

/// An observer too large for memory is refused before it builds its theory
/// table: planning the refused scene allocates little. (The correlation
/// observer once built its bins x lags table first: 0.5 GB and seconds of
/// work for this scene, before the refusal.)
#[test]
fn an_oversized_observer_is_refused_before_its_tables() {
    let _one_at_a_time = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let text = rouse_128(
        "steps = 1000000000\nreplicas = 2\nseed = 1",
        "[observe.correlation]\nevery = 1\nmax_lag = 20000\nbins = \"distinct\"",
    );
    let s = scene(&text, &[]);
    let base = CURRENT.load(Relaxed);
    PEAK.store(base, Relaxed);
    let refused = flicker::plan::Plan::new(s).err().map(|e| e.to_string());
    let peak = PEAK.load(Relaxed) - base;
    eprintln!("peak {peak} bytes while refusing: {refused:?}");
    let msg = refused.expect("planned, not refused");
    assert!(msg.contains("GiB"), "{msg}");
    assert!(peak < 32 << 20, "{peak} bytes allocated before the refusal");
}

/// The MSD keeps one window origin, not max_lag + 1 past states, and stores
/// one sample per window: its max_lag adds nothing to the figure's per-replica
/// history, the figure bounds a replica's peak, and a long run with many lags
/// fits. (The figure once counted max_lag + 1 states and one sample per
/// observation: it refused a 1024² MSD with 3000 lags as needing 47 GiB, and
/// the 20000-lag scene below as needing 69 GiB.)
#[test]
fn the_msd_max_lag_adds_no_history_to_the_memory_figure() {
    let _one_at_a_time = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let text = |max_lag: u32, steps: u64| {
        rouse_128(
            &format!("steps = {steps}\nreplicas = 1\nseed = 3"),
            &format!("[observe.msd]\nevery = 1\nmax_lag = {max_lag}"),
        )
    };
    let (short, long) = (plan(&text(2, 3000), &[]), plan(&text(1000, 3000), &[]));
    let comps = long.model.components().len();
    let estimate = |p: &flicker::plan::Plan| flicker::plan::memory_estimate(&p.scene, comps, 1);
    assert_eq!(estimate(&short), estimate(&long));
    let with = flicker::plan::memory_with_observers(&long.scene, comps, 1, &long.observers);
    let (peak, array) = replica_peak(&text(1000, 3000));
    eprintln!("msd, 1000 lags: peak {peak} bytes, figure {with}");
    assert!(peak as u64 <= with, "peak {peak} above the figure {with}");
    assert!(
        (peak as f64) < 8.0 * array as f64,
        "peak {peak}: more than 8 half-spectrum arrays ({array} bytes each)"
    );
    // 1e9 steps, 20000 lags: 50000 windows in at most a few hundred blocks of
    // 20001 numbers.
    let huge = plan(&text(20000, 1_000_000_000), &[]);
    let figure = flicker::plan::memory_with_observers(&huge.scene, comps, 1, &huge.observers);
    let blocks = 2 * 1024 * 20002 * 8;
    eprintln!("msd, 20000 lags over 1e9 steps: figure {figure} bytes");
    assert!(
        figure < estimate(&huge) + blocks,
        "figure {figure}: more than the fields and {blocks} bytes of blocks"
    );
}
