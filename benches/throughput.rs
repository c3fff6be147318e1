//! Throughput of the normal generator and of the exact Ornstein–Uhlenbeck
//! update against its floor, the cost of drawing the normals it consumes,
//! side by side with the numpy baseline (`benches/numpy_exact_ou.py`, run by
//! this benchmark when python3 with numpy is there).
//!
//!     cargo bench --bench throughput
//!
//! Unit: one complex mode-update = one packed mode of one field advanced once
//! (the unit of `Plan::mode_updates_per_replica`); it takes 2 normals. The floor
//! of an update is the time `Noise::fill` takes to draw its normals alone, on
//! the instruction set the update runs with. One-thread times are on-CPU
//! times of the measuring thread (the machine is shared). Every measurement is
//! the best of several trials, the trials of a table taking turns, so that load
//! from elsewhere on the machine hits all of them alike.

use flicker::integrate::{Fields, Gap};
use flicker::noise::{Level, Noise};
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
const GAP: Gap = Gap::Steps(50);
const SEED: u64 = 12345;
/// Target duration of one timed trial, seconds.
const TRIAL: f64 = 0.15;
const TRIALS: usize = 7;

fn plan(n: usize) -> Plan {
    let text = SCENE.replace("n = 256", &format!("n = {n}"));
    Plan::new(flicker::scene::parse(&text, "bench", "bench", &[]).expect("bench scene"))
        .expect("bench plan")
}

/// Seconds per call of `f`, with the repetition count calibrated to TRIAL.
/// Time is this thread's on-CPU time where Linux reports it (else wall time):
/// the machine is shared, and wall time would count other jobs' turns on the
/// core as ours.
struct Timer {
    reps: usize,
}

/// This thread's clock: on-CPU seconds (Linux schedstat), else wall seconds.
fn now() -> f64 {
    static START: std::sync::LazyLock<Instant> = std::sync::LazyLock::new(Instant::now);
    cpu_time().unwrap_or_else(|| START.elapsed().as_secs_f64())
}

impl Timer {
    fn calibrate(mut f: impl FnMut()) -> Timer {
        f();
        let t = now();
        let mut k = 0;
        while now() - t < 0.02 {
            f();
            k += 1;
        }
        let per = (now() - t) / k as f64;
        Timer {
            reps: ((TRIAL / per) as usize).max(3),
        }
    }
    fn time(&self, mut f: impl FnMut()) -> f64 {
        let t = now();
        for _ in 0..self.reps {
            f();
        }
        (now() - t) / self.reps as f64
    }
}

/// Best (smallest) value of each column over TRIALS rounds of `round`.
fn best<const K: usize>(mut round: impl FnMut() -> [f64; K]) -> [f64; K] {
    let mut b = [f64::INFINITY; K];
    for _ in 0..TRIALS {
        for (b, v) in b.iter_mut().zip(round()) {
            *b = b.min(v);
        }
    }
    b
}

// ------------------------------------------------------------------ normals

fn normals_table() {
    const N: usize = 1 << 16;
    let mut buf = vec![0.0; N];
    let levels: Vec<Level> = Level::all().into_iter().filter(|l| l.available()).collect();
    let mut gens: Vec<Noise> = levels
        .iter()
        .map(|&l| Noise::with_level(SEED, 0, l))
        .collect();
    use rand::{RngExt, SeedableRng};
    let mut old = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(SEED);
    let mut best_noise = Noise::for_replica(SEED, 0);
    let t_old = Timer::calibrate(|| {
        buf.iter_mut()
            .for_each(|x| *x = old.sample(rand_distr::StandardNormal))
    });
    let t_new = Timer::calibrate(|| best_noise.fill(&mut buf));
    let ns = |s: f64| s / N as f64 * 1e9;
    let mut rows = vec![0.0; levels.len() + 3];
    let r = best::<8>(|| {
        let mut out = [f64::INFINITY; 8];
        out[0] = ns(t_old.time(|| {
            for x in buf.iter_mut() {
                *x = old.sample(rand_distr::StandardNormal);
            }
            black_box(&mut buf);
        }));
        for (i, g) in gens.iter_mut().enumerate() {
            out[1 + i] = ns(t_new.time(|| {
                g.fill(&mut buf);
                black_box(&mut buf);
            }));
        }
        let k = 1 + levels.len();
        out[k] = ns(t_new.time(|| {
            for x in buf.iter_mut() {
                *x = best_noise.normal();
            }
            black_box(&mut buf);
        }));
        out[k + 1] = ns(t_new.time(|| {
            for _ in 0..N / 1024 {
                black_box(best_noise.batch(1024));
            }
        }));
        out
    });
    rows.copy_from_slice(&r[..levels.len() + 3]);
    println!("Normals (one thread), ns per normal:");
    println!("{:<58} {:>8}", "", "ns");
    println!(
        "{:<58} {:>8.3}",
        "old: rand_distr StandardNormal on Xoshiro256++ (scalar)", rows[0]
    );
    for (i, l) in levels.iter().enumerate() {
        println!(
            "{:<58} {:>8.3}   {:.2}x faster",
            format!("new: Noise::fill, {l:?} build"),
            rows[1 + i],
            rows[0] / rows[1 + i]
        );
    }
    let k = 1 + levels.len();
    println!(
        "{:<58} {:>8.3}",
        format!("new: Noise::normal one by one ({:?})", Level::best()),
        rows[k]
    );
    println!(
        "{:<58} {:>8.3}",
        format!("new: Noise::batch(1024) ({:?})", Level::best()),
        rows[k + 1]
    );
    println!();
}

// ---------------------------------------------------------------- exact OU

/// (seconds per update, seconds per equilibrium draw, seconds for the update's
/// normals alone) on one thread.
fn one_thread(p: &Plan, t: &Timer, replica: u64) -> [f64; 3] {
    let ms = &p.modes;
    let normals = 2 * ms.n_complex + (ms.len() - ms.n_complex);
    let mut x = Fields::zeros(1, ms.len());
    let mut noise = Noise::for_replica(SEED, replica);
    let mut buf = vec![0.0; normals];
    let upd = t.time(|| p.integrator.advance(&mut x, GAP, &mut noise));
    let eq = t.time(|| p.equilibrium.apply(&mut x, ms.n_complex, &mut noise));
    let floor = t.time(|| {
        noise.fill(&mut buf);
        black_box(&mut buf);
    });
    assert!(x.all_finite());
    [upd, eq, floor]
}

/// This thread's time on a CPU so far, seconds (Linux CLOCK_THREAD_CPUTIME_ID,
/// exact to the nanosecond; else None). Unlike wall time it does not grow
/// while another job holds the core.
#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
fn cpu_time() -> Option<f64> {
    #[repr(C)]
    struct Timespec {
        sec: i64,
        nsec: i64,
    }
    unsafe extern "C" {
        fn clock_gettime(clock: i32, t: *mut Timespec) -> i32;
    }
    const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
    let mut t = Timespec { sec: 0, nsec: 0 };
    // SAFETY: clock_gettime writes one timespec (two 64-bit fields on 64-bit
    // Linux) into the valid, exclusively borrowed `t`.
    let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut t) };
    (rc == 0).then_some(t.sec as f64 + t.nsec as f64 * 1e-9)
}

#[cfg(not(all(target_os = "linux", target_pointer_width = "64")))]
fn cpu_time() -> Option<f64> {
    None
}

/// (wall seconds, largest on-CPU seconds of one replica) for `replicas`
/// replicas of `reps` updates each on `pool`.
fn wall(p: &Plan, pool: &rayon::ThreadPool, replicas: usize, reps: usize) -> (f64, f64) {
    let t = Instant::now();
    let cpu = pool.install(|| {
        (0..replicas as u64)
            .into_par_iter()
            .map(|r| {
                let mut x = Fields::zeros(1, p.modes.len());
                let mut noise = Noise::for_replica(SEED, r);
                let (c0, t0) = (cpu_time(), Instant::now());
                for _ in 0..reps {
                    p.integrator.advance(&mut x, GAP, &mut noise);
                }
                black_box(&x);
                match (c0, cpu_time()) {
                    (Some(a), Some(b)) => b - a,
                    _ => t0.elapsed().as_secs_f64(),
                }
            })
            .reduce(|| 0.0, f64::max)
    });
    (t.elapsed().as_secs_f64(), cpu)
}

/// The numpy baseline's best rate per core, run now so that both see the same
/// machine (None without python3 and numpy).
fn numpy_rate() -> Option<f64> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/numpy_exact_ou.py");
    let out = std::process::Command::new("python3")
        .arg(script)
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find(|l| l.starts_with("numpy per core (best form):"))?;
    line.rsplit(' ').next()?.parse().ok()
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

fn exact_ou_tables() {
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(2);
    let (p1, p2) = (pool(1), pool(threads));
    println!(
        "Exact OU update ({:?} build), one replica per thread; floor = Noise::fill of the update's normals:",
        Level::best()
    );
    println!(
        "{:>5} {:>8} {:>10} {:>9} {:>12} {:>9} {:>10} {:>11} {:>9} {:>9}",
        "n",
        "modes",
        "us/update",
        "ns/mode",
        "mode-upd/s",
        "vs floor",
        "static/nrm",
        "2 threads",
        "par.eff.",
        "cpu-eff."
    );
    let mut at256 = None;
    for n in [64, 128, 256, 512, 1024] {
        let p = plan(n);
        let modes = p.modes.len();
        let mut x = Fields::zeros(1, modes);
        let mut noise = Noise::for_replica(SEED, 9);
        let t = Timer::calibrate(|| p.integrator.advance(&mut x, GAP, &mut noise));
        let reps = t.reps;
        let [upd, eq, floor, w1, w2, c1, c2] = best::<7>(|| {
            let [u, e, f] = one_thread(&p, &t, 0);
            let (w1, c1) = wall(&p, &p1, 1, reps);
            let (w2, c2) = wall(&p, &p2, threads, reps);
            [u, e, f, w1, w2, c1, c2]
        });
        let rate = modes as f64 / upd;
        let floor_rate = modes as f64 / floor;
        // The same work per thread: ideally the same wall time as one replica on
        // one thread (the faster of the two one-thread measurements).
        let eff = (upd * reps as f64).min(w1) / w2;
        // The same from on-CPU time: what the threads cost each other (memory,
        // caches), without the time other jobs on the machine took.
        let cpu_eff = (upd * reps as f64).min(c1) / c2;
        println!(
            "{:>5} {:>8} {:>10.1} {:>9.3} {:>12.3e} {:>8.1}% {:>10.2} {:>11.3e} {:>8.1}% {:>8.1}%",
            n,
            modes,
            upd * 1e6,
            upd / modes as f64 * 1e9,
            rate,
            100.0 * rate / floor_rate,
            eq / floor,
            threads as f64 * modes as f64 * reps as f64 / w2,
            100.0 * eff,
            100.0 * cpu_eff
        );
        if n == 256 {
            at256 = Some((rate, floor_rate, eq / floor, eff));
        }
    }
    let (rate, floor_rate, st, eff) = at256.expect("n = 256 measured");
    println!(
        "n = 256: {rate:.3e} mode-updates/s per thread = {:.1}% of the floor ({floor_rate:.3e}, {:.3} ns/normal); \
         static draw {st:.2}x its normals; {threads}-thread efficiency {:.1}%",
        100.0 * rate / floor_rate,
        1e9 / (2.0 * floor_rate),
        100.0 * eff
    );
    match numpy_rate() {
        Some(np) => println!(
            "numpy baseline (benches/numpy_exact_ou.py, same run, on-CPU): {np:.3e} mode-updates/s per core; \
             flicker / numpy = {:.1}x per core",
            rate / np
        ),
        None => {
            println!("numpy baseline not run (needs python3 with numpy: benches/numpy_exact_ou.py)")
        }
    }
    println!();

    // Replicas: more replicas than threads share the pool.
    let p = plan(256);
    let modes = p.modes.len();
    let mut x = Fields::zeros(1, modes);
    let mut noise = Noise::for_replica(SEED, 9);
    let reps = Timer::calibrate(|| p.integrator.advance(&mut x, GAP, &mut noise)).reps / 2;
    let counts = [1, 2, 4, 8];
    let w =
        best::<4>(|| std::array::from_fn(|i| wall(&p, &p2, counts[i], reps).0 / counts[i] as f64));
    println!("Replicas on {threads} threads, n = 256:");
    println!(
        "{:>9} {:>16} {:>14}",
        "replicas", "mode-upd/s", "per thread"
    );
    for (r, wr) in counts.iter().zip(w) {
        let agg = modes as f64 * reps as f64 / wr;
        println!(
            "{:>9} {:>16.3e} {:>14.3e}",
            r,
            agg,
            agg / (*r).min(threads) as f64
        );
    }
    println!();
}

// ---------------------------------------------------------------- observers

/// Cost of one observation of the real-space observers at n = 256, next to one
/// exact update and one inverse real FFT of the field: scattering must not
/// dominate a run.
fn observer_costs() {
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
        t.elapsed().as_secs_f64() / reps as f64
    };
    let plans = flicker::realspace::Plans::new(ms.n);
    let mut to_real = flicker::realspace::ToReal::new(&plans);
    let mut h = vec![0.0; ms.n * ms.n];
    let fft = time(&mut || to_real.transform(ms, &x.c[0], &mut h));
    let update = time(&mut || plan.integrator.advance(&mut x, Gap::Steps(1), &mut noise));
    println!(
        "Observer cost per observation, n = {} (one k, 11 lags):",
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

/// `cargo bench --bench throughput [-- normals|ou|observers]`: all sections,
/// or the named ones.
fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let want = |s: &str| args.is_empty() || args.iter().any(|a| a == s);
    if want("normals") {
        normals_table();
    }
    if want("ou") {
        exact_ou_tables();
    }
    if want("observers") {
        observer_costs();
    }
}
