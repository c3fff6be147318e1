//! Throughput of the exact Ornstein–Uhlenbeck update against its floor, the cost
//! of drawing the standard normals it consumes.
//!
//!     cargo bench --bench throughput
//!
//! Unit: one complex mode-update = one packed mode of one field advanced once
//! (the unit of `Plan::mode_updates_per_replica`). The floor draws 2 normals per
//! mode with rand_distr's StandardNormal on Xoshiro256++: the fastest of
//! flicker's `Noise::normal`, `Noise::fill` and rand_distr's own sampler.

use flicker::integrate::{Fields, Gap};
use flicker::noise::Noise;
use flicker::plan::Plan;
use rayon::prelude::*;
use std::hint::black_box;
use std::time::Instant;

const SCENE: &str = r#"
[membrane]
model = "elastic-surface"
kappa = 20.0
tension = 0.0

[box]
n = 256
length = 1600.0

[dynamics]
kinetics = "rouse"
friction = 1.0e-3
integrator = "exact"
dt = 0.01

[run]
steps = 200000
replicas = 2
seed = 7

[observe.spectrum]
every = 50

[observe.correlation]
every = 50
max_lag = 40
"#;

/// Gap of every exact jump in this scene (precomputed by the plan).
const GAP: u64 = 50;
const SEED: u64 = 12345;

fn secs(t: Instant) -> f64 {
    t.elapsed().as_secs_f64()
}

/// `reps` exact updates of one replica; returns elapsed seconds.
fn run_replica(plan: &Plan, replica: u64, reps: usize) -> f64 {
    let mut fields = Fields::zeros(1, plan.modes.len());
    let mut noise = Noise::for_replica(SEED, replica);
    let t = Instant::now();
    for _ in 0..reps {
        plan.integrator
            .advance(&mut fields, Gap::Steps(GAP), &mut noise);
    }
    let s = secs(t);
    black_box(&fields);
    assert!(fields.all_finite());
    s
}

/// Mode-updates/s of `threads` independent replicas on a pool of that size.
fn rate_threads(plan: &Plan, threads: usize, reps: usize) -> f64 {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let t = Instant::now();
    pool.install(|| {
        (0..threads as u64).into_par_iter().for_each(|r| {
            run_replica(plan, r, reps);
        })
    });
    let s = secs(t);
    (threads * reps * plan.modes.len()) as f64 / s
}

/// Seconds per normal, drawing through `Noise::normal` one at a time.
fn floor_normal(n: usize, reps: usize) -> f64 {
    let mut noise = Noise::for_replica(SEED, 0);
    let t = Instant::now();
    let mut acc = 0.0;
    for _ in 0..reps {
        for _ in 0..n {
            acc += noise.normal();
        }
    }
    let s = secs(t);
    black_box(acc);
    s / (n * reps) as f64
}

/// Seconds per normal, drawing through `Noise::fill` into a reused buffer.
fn floor_fill(n: usize, reps: usize) -> f64 {
    let mut noise = Noise::for_replica(SEED, 0);
    let mut buf = vec![0.0; n];
    let t = Instant::now();
    for _ in 0..reps {
        noise.fill(&mut buf);
        black_box(&mut buf);
    }
    let s = secs(t);
    s / (n * reps) as f64
}

/// Seconds per normal from rand_distr's own `StandardNormal::sample` on
/// rand_xoshiro's generator, called from this crate (the upstream sampler that
/// flicker's `Noise` reproduces bit for bit), for reference.
fn floor_upstream(n: usize, reps: usize) -> f64 {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(SEED);
    let mut buf = vec![0.0; n];
    let t = Instant::now();
    for _ in 0..reps {
        for x in buf.iter_mut() {
            *x = rng.sample(rand_distr::StandardNormal);
        }
        black_box(&mut buf);
    }
    let s = secs(t);
    s / (n * reps) as f64
}

fn main() {
    let scene = flicker::scene::parse(SCENE, "bench", "bench", &[]).expect("bench scene");
    let plan = Plan::new(scene).expect("bench plan");
    let modes = plan.modes.len();
    let n_complex = plan.modes.n_complex;
    let normals = 2 * n_complex + (modes - n_complex);
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);

    // Calibrate repetitions to ~1.5 s per measurement, after a warm-up.
    let warm = run_replica(&plan, 99, 200);
    let per_update = warm / 200.0;
    let reps = ((1.5 / per_update) as usize).max(10);
    let floor_n = 2 * modes;
    let warm_f = floor_fill(floor_n, 200) * (floor_n * 200) as f64;
    let reps_f = ((1.5 / (warm_f / 200.0)) as usize).max(10);

    // Trials rotate through the measurements so that load from elsewhere on the
    // machine hits all of them alike; each reports its best trial.
    let trials = 5;
    let (mut ns_normal, mut ns_fill, mut ns_up, mut one, mut all) =
        (f64::INFINITY, f64::INFINITY, f64::INFINITY, 0.0f64, 0.0f64);
    for _ in 0..trials {
        ns_up = ns_up.min(floor_upstream(floor_n, reps_f) * 1e9);
        ns_normal = ns_normal.min(floor_normal(floor_n, reps_f) * 1e9);
        ns_fill = ns_fill.min(floor_fill(floor_n, reps_f) * 1e9);
        one = one.max(rate_threads(&plan, 1, reps));
        all = all.max(rate_threads(&plan, threads, reps));
    }
    // The floor is the fastest way we have of drawing the same normals.
    let ns_floor = ns_normal.min(ns_fill).min(ns_up);
    let floor_rate = 1e9 / (2.0 * ns_floor);

    println!(
        "exact OU update, n = 256 Helfrich scene: {modes} packed modes ({n_complex} complex), {normals} normals per update"
    );
    println!(
        "{reps} updates per replica per measurement, best of {trials}; floor: {reps_f} x {floor_n} normals"
    );
    println!();
    println!("{:<44} {:>14} {:>12}", "", "mode-upd/s", "vs floor");
    println!(
        "{:<44} {:>14.4e} {:>12}",
        format!("rand_distr sample ({ns_up:.3} ns/normal)"),
        1e9 / (2.0 * ns_up),
        ""
    );
    println!(
        "{:<44} {:>14.4e} {:>12}",
        format!("Noise::normal ({ns_normal:.3} ns/normal)"),
        1e9 / (2.0 * ns_normal),
        ""
    );
    println!(
        "{:<44} {:>14.4e} {:>12}",
        format!("Noise::fill   ({ns_fill:.3} ns/normal)"),
        1e9 / (2.0 * ns_fill),
        ""
    );
    println!(
        "{:<44} {:>14.4e} {:>11.1}%",
        "exact update, 1 thread",
        one,
        100.0 * one / floor_rate
    );
    println!(
        "{:<44} {:>14.4e} {:>11.1}%",
        format!(
            "exact update, {threads} threads ({:.2e}/thread)",
            all / threads as f64
        ),
        all,
        100.0 * all / threads as f64 / floor_rate
    );
    println!();
    println!("floor = {ns_floor:.3} ns/normal = {floor_rate:.4e} mode-updates/s per thread");
    println!("ratio ours (1 thread) / floor = {:.3}", one / floor_rate);
    observer_costs();
}

/// Cost of one observation of the real-space observers at n = 256, next to one
/// exact update and one inverse real FFT of the field: scattering must not
/// dominate a run.
fn observer_costs() {
    use flicker::integrate::Fields;
    let text = SCENE.to_string()
        + "\n[observe.scattering]\nk = [1.0]\nevery = 1\nmax_lag = 10\n\n[observe.msd]\nevery = 1\nmax_lag = 10\n";
    let plan = Plan::new(flicker::scene::parse(&text, "bench", "bench", &[]).expect("scene"))
        .expect("plan");
    let ms = &plan.modes;
    let mut x = Fields::zeros(1, ms.len());
    let mut noise = Noise::for_replica(SEED, 0);
    plan.equilibrium.apply(&mut x, ms.n_complex, &mut noise);
    let reps = 200;
    let time = |f: &mut dyn FnMut()| {
        for _ in 0..5 {
            f();
        }
        let t = Instant::now();
        for _ in 0..reps {
            f();
        }
        secs(t) / reps as f64
    };
    let plans = flicker::realspace::Plans::new(ms.n);
    let mut to_real = flicker::realspace::ToReal::new(&plans);
    let mut h = vec![0.0; ms.n * ms.n];
    let fft = time(&mut || to_real.transform(ms, &x.c[0], &mut h));
    let update = time(&mut || {
        plan.integrator
            .advance(&mut x, flicker::integrate::Gap::Steps(1), &mut noise)
    });
    println!();
    println!(
        "observer cost per observation, n = {} (one k, 11 lags):",
        ms.n
    );
    println!(
        "{:<44} {:>10.3} ms",
        "exact update (for scale)",
        update * 1e3
    );
    println!(
        "{:<44} {:>10.3} ms",
        "inverse real FFT of the field",
        fft * 1e3
    );
    for o in &plan.observers {
        let mut acc = o.start();
        let t = time(&mut || acc.observe(&x));
        println!(
            "{:<44} {:>10.3} ms",
            format!("{} observation", o.name()),
            t * 1e3
        );
    }
}
