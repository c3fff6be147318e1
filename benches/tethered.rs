//! Tethered (Frey–Nelson) sheet, issue 7:
//!
//! 1. `fft`: time per step of etd1/etd2 and per force evaluation against the
//!    cost of the force's FFTs alone (10 real 2D FFTs of n x n per evaluation,
//!    timed here with the same plans and data layout as the force).
//! 2. `samplers`: cost per effectively independent sample of the slowest modes'
//!    |h_q|^2 (the |k| = 1 shell): integrated autocorrelation time x CPU time per
//!    move, for the Metropolis-adjusted Fourier-accelerated samplers (mala, hmc),
//!    the unadjusted Langevin scheme (etd2, Rouse) and, as a baseline, a minimal
//!    single-mode Fourier Monte Carlo sweep as published codes do it (one mode
//!    moved at a time: O(n^2) per move through the nonlinear strain, O(n^4) per
//!    sweep). The FMC energy bookkeeping is checked against the model's force
//!    code after every sweep.
//!
//!     cargo bench --bench tethered [-- fft | samplers]
//!
//! Times are on-CPU seconds of the measuring thread (the machine is shared).

use flicker::grid::ModeSet;
use flicker::integrate::nonlinear::{ForceWork, NonlinearForce};
use flicker::integrate::{Fields, Gap};
use flicker::model::tethered::{Tethered, TetheredForce};
use flicker::noise::Noise;
use flicker::plan::Plan;
use num_complex::Complex64;
use realfft::RealFftPlanner;
use rustfft::FftPlanner;
use std::hint::black_box;

/// This thread's on-CPU seconds (Linux CLOCK_THREAD_CPUTIME_ID).
fn cpu() -> f64 {
    #[repr(C)]
    struct Timespec {
        sec: i64,
        nsec: i64,
    }
    unsafe extern "C" {
        fn clock_gettime(clock: i32, t: *mut Timespec) -> i32;
    }
    let mut t = Timespec { sec: 0, nsec: 0 };
    // SAFETY: clock_gettime writes one timespec into the valid, exclusively borrowed `t`.
    let rc = unsafe { clock_gettime(3, &mut t) };
    assert_eq!(rc, 0);
    t.sec as f64 + t.nsec as f64 * 1e-9
}

fn scene(n: usize, kt: f64, mu: f64, dynamics: &str) -> String {
    format!(
        "[membrane]\nmodel = \"tethered\"\nkappa = 1.0\nlame_mu = {mu:e}\nlame_lambda = {mu:e}\nkT = {kt:e}\n\n[box]\nn = {n}\nlength = {n}.0\n\n[dynamics]\n{dynamics}\n\n[run]\nsteps = 1000\nreplicas = 1\nseed = 3\n\n[observe.spectrum]\nevery = 10\n"
    )
}

fn plan(text: &str) -> Plan {
    Plan::new(flicker::scene::parse(text, "bench", "bench", &[]).expect("bench scene"))
        .expect("bench plan")
}

/// A harmonic equilibrium draw of all three fields.
fn start(p: &Plan, seed: u64) -> (Fields, Noise) {
    let mut noise = Noise::for_replica(seed, 0);
    let mut x = Fields::zeros(3, p.modes.len());
    p.equilibrium.apply(&mut x, p.modes.n_complex, &mut noise);
    (x, noise)
}

// ------------------------------------------------------------------ FFTs

/// The force's 10 transforms, alone: 5 inverse (complex columns, then real rows)
/// and 5 forward, n x n, the same plans, each a plain 2D real transform of the
/// half-plane spectrum (column-major, every row gathered for its row transform).
/// With `cols` < n/2 + 1 only the first `cols` column transforms are taken, the
/// pruning the force does (the other columns are zero on the way in and not
/// needed on the way out).
struct TenFfts {
    n: usize,
    cols: usize,
    spec: Vec<Complex64>,
    real: Vec<f64>,
    row_c: Vec<Complex64>,
    row_r: Vec<f64>,
    scratch: Vec<Complex64>,
    rscratch: Vec<Complex64>,
    col_fwd: std::sync::Arc<dyn rustfft::Fft<f64>>,
    col_inv: std::sync::Arc<dyn rustfft::Fft<f64>>,
    row_fwd: std::sync::Arc<dyn realfft::RealToComplex<f64>>,
    row_inv: std::sync::Arc<dyn realfft::ComplexToReal<f64>>,
}

impl TenFfts {
    fn new(n: usize, cols: usize) -> Self {
        let mut cp = FftPlanner::new();
        let mut rp = RealFftPlanner::<f64>::new();
        let (col_fwd, col_inv) = (cp.plan_fft_forward(n), cp.plan_fft_inverse(n));
        let (row_fwd, row_inv) = (rp.plan_fft_forward(n), rp.plan_fft_inverse(n));
        let z = Complex64::new(0.0, 0.0);
        TenFfts {
            n,
            cols,
            spec: (0..n * (n / 2 + 1))
                .map(|i| Complex64::new((i as f64).sin(), 0.0))
                .collect(),
            real: vec![0.0; n * n],
            row_c: vec![z; n / 2 + 1],
            row_r: vec![0.0; n],
            scratch: vec![
                z;
                col_fwd
                    .get_inplace_scratch_len()
                    .max(col_inv.get_inplace_scratch_len())
            ],
            rscratch: vec![z; row_fwd.get_scratch_len().max(row_inv.get_scratch_len())],
            col_fwd,
            col_inv,
            row_fwd,
            row_inv,
        }
    }
    fn inverse(&mut self) {
        let (n, h) = (self.n, self.n / 2);
        for j in 0..self.cols {
            self.col_inv
                .process_with_scratch(&mut self.spec[j * n..(j + 1) * n], &mut self.scratch);
        }
        let zero = Complex64::new(0.0, 0.0);
        for i in 0..n {
            for j in 0..self.cols {
                self.row_c[j] = self.spec[j * n + i];
            }
            self.row_c[self.cols..].fill(zero);
            self.row_c[0].im = 0.0;
            self.row_c[h].im = 0.0;
            self.row_inv
                .process_with_scratch(&mut self.row_c, &mut self.row_r, &mut self.rscratch)
                .unwrap();
            self.real[i * n..(i + 1) * n].copy_from_slice(&self.row_r);
        }
    }
    fn forward(&mut self) {
        let n = self.n;
        let scale = 1.0 / (n * n) as f64;
        for i in 0..n {
            self.row_r.copy_from_slice(&self.real[i * n..(i + 1) * n]);
            self.row_fwd
                .process_with_scratch(&mut self.row_r, &mut self.row_c, &mut self.rscratch)
                .unwrap();
            for j in 0..self.cols {
                self.spec[j * n + i] = self.row_c[j] * scale;
            }
        }
        for j in 0..self.cols {
            self.col_fwd
                .process_with_scratch(&mut self.spec[j * n..(j + 1) * n], &mut self.scratch);
        }
    }
    fn ten(&mut self) {
        for _ in 0..5 {
            self.inverse();
            self.forward();
        }
        black_box(&mut self.spec);
    }
}

/// Seconds per call of `run(id)` for each slot of `schedule`, timed
/// interleaved: `rounds` rounds, each one short trial (~`trial` on-CPU seconds)
/// of every slot in turn, so that the quantities of one round see the same
/// load of the host. Returns `[slot][round]`.
fn interleaved(
    run: &mut dyn FnMut(usize),
    schedule: &[usize],
    rounds: usize,
    trial: f64,
) -> Vec<Vec<f64>> {
    let ids = schedule.iter().max().map_or(0, |m| m + 1);
    let reps: Vec<usize> = (0..ids)
        .map(|i| {
            run(i);
            let t = cpu();
            let mut k = 0usize;
            while cpu() - t < 0.2 * trial || k < 2 {
                run(i);
                k += 1;
            }
            ((trial / ((cpu() - t) / k as f64)) as usize).max(1)
        })
        .collect();
    let mut out = vec![Vec::with_capacity(rounds); schedule.len()];
    for _ in 0..rounds {
        for (&i, o) in schedule.iter().zip(out.iter_mut()) {
            let t = cpu();
            for _ in 0..reps[i] {
                run(i);
            }
            o.push((cpu() - t) / reps[i] as f64);
        }
    }
    out
}

/// Median, minimum and maximum.
fn spread(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let k = v.len();
    let med = if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    };
    (med, v[0], v[k - 1])
}

/// "median (min–max)" of the per-round ratios a/b.
fn ratio(a: &[f64], b: &[f64]) -> String {
    let (m, lo, hi) = spread(a.iter().zip(b).map(|(a, b)| a / b).collect());
    format!("{m:.2} ({lo:.2}–{hi:.2})")
}

/// Rounds of the interleaved timing, and the on-CPU seconds of one trial.
const ROUNDS: usize = 41;
const TRIAL: f64 = 0.005;

/// The force's transforms and the step's normals, the two floors of a step.
/// Every quantity is timed in short trials interleaved with the FFTs (F E F
/// etd1 F etd2 F pruned normals, `ROUNDS` times), and each ratio is taken per
/// round against the mean of the two FFT trials around it: the host's load
/// changes within seconds, a ratio of two neighbouring trials much less.
/// Sizes: `TETHERED_FFT_N` (default 32,64,128,256).
fn fft_table() {
    println!(
        "## Tethered step vs its FFTs (on-CPU seconds, {ROUNDS} interleaved rounds of ~{:.0} ms trials)\n",
        TRIAL * 1e3
    );
    println!(
        "\"10 FFTs\": 10 full real 2D n x n transforms; \"pruned\": the same with the column passes over the disc columns only, as the force takes them; \"normals\": the 3(n^2 - 1) normals of one step drawn into a buffer; \"h-only eval\": the force of the model with the phonons integrated out (8 FFTs: the Gaussian-curvature route). Absolute columns: medians over the rounds; ratios: median (min–max) over the rounds of the ratio within a round.\n"
    );
    println!(
        "| n | 10 FFTs | 10 pruned | normals | force eval | etd1 step | etd2 step | eval / 10 FFTs | etd1 / 10 FFTs | etd1 / (10 FFTs + normals) | etd2 / 20 FFTs | etd2 / (20 FFTs + normals) | h-only eval | h-only eval / 8 FFTs |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let sizes: Vec<usize> = env_list("TETHERED_FFT_N", vec![32, 64, 128, 256]);
    for n in sizes {
        let ms = ModeSet::new(n, n as f64);
        let force = TetheredForce::new(1.0, 1.0, &ms);
        let mut ffts = TenFfts::new(n, n / 2 + 1);
        let mut pruned = TenFfts::new(n, force.disc_columns());
        let mut z = vec![0.0; 3 * (n * n - 1)];
        let mut zn = Noise::for_replica(7, 0);
        let mut w = force.workspace();
        let mut w_eff = TetheredForce::new(1.0, 1.0, &ms).effective().workspace();
        let p1 = plan(&scene(
            n,
            1.0,
            1.0,
            "kinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"etd1\"\ndt = 0.01",
        ));
        let p2 = plan(&scene(
            n,
            1.0,
            1.0,
            "kinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"etd2\"\ndt = 0.01",
        ));
        let (mut x, mut noise) = start(&p2, 1);
        let mut out = Fields::zeros(3, ms.len());
        let mut out_eff = Fields::zeros(3, ms.len());
        // 0 FFTs, 1 eval, 2 etd1, 3 etd2, 4 pruned, 5 normals, 6 h-only eval.
        let mut run = |i: usize| match i {
            0 => ffts.ten(),
            1 => {
                // As the integrators call it: `out` is +0 off the disc.
                w.eval_on_support(&x, &mut out, false);
                black_box(&mut out);
            }
            2 => p1.integrator.advance(&mut x, Gap::Steps(1), &mut noise),
            3 => p2.integrator.advance(&mut x, Gap::Steps(1), &mut noise),
            4 => pruned.ten(),
            6 => {
                w_eff.eval_on_support(&x, &mut out_eff, false);
                black_box(&mut out_eff);
            }
            _ => {
                zn.fill(&mut z);
                black_box(&mut z);
            }
        };
        let t = interleaved(
            &mut run,
            &[0, 1, 0, 2, 0, 3, 0, 4, 5, 0, 6, 0],
            ROUNDS,
            TRIAL,
        );
        assert!(x.all_finite());
        let around = |a: usize| -> Vec<f64> {
            t[a].iter()
                .zip(&t[a + 2])
                .map(|(p, q)| 0.5 * (p + q))
                .collect()
        };
        let (f_eval, f_1, f_2) = (around(0), around(2), around(4));
        let plus = |f: &[f64], k: f64| -> Vec<f64> {
            f.iter().zip(&t[8]).map(|(f, z)| k * f + z).collect()
        };
        let twice: Vec<f64> = f_2.iter().map(|f| 2.0 * f).collect();
        let eight: Vec<f64> = around(9).iter().map(|f| 0.8 * f).collect();
        let med = |v: &[f64]| spread(v.to_vec()).0;
        let all_f: Vec<f64> = [0, 2, 4, 6].iter().flat_map(|&a| t[a].clone()).collect();
        println!(
            "| {n} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {} | {} | {} | {} | {} | {:.3e} | {} |",
            med(&all_f),
            med(&t[7]),
            med(&t[8]),
            med(&t[1]),
            med(&t[3]),
            med(&t[5]),
            ratio(&t[1], &f_eval),
            ratio(&t[3], &f_1),
            ratio(&t[3], &plus(&f_1, 1.0)),
            ratio(&t[5], &twice),
            ratio(&t[5], &plus(&f_2, 2.0)),
            med(&t[10]),
            ratio(&t[10], &eight),
        );
    }
    println!();
}

// ------------------------------------------------------------------ samplers

/// Integrated autocorrelation time (in moves) with Sokal's automatic window
/// (c = 6), and its error sqrt(2(2W+1)/N) tau.
fn tau_int(x: &[f64]) -> (f64, f64) {
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n as f64;
    let d: Vec<f64> = x.iter().map(|v| v - mean).collect();
    // Autocovariance by FFT, zero-padded to 2n.
    let m = (2 * n).next_power_of_two();
    let mut buf: Vec<Complex64> = (0..m)
        .map(|i| Complex64::new(if i < n { d[i] } else { 0.0 }, 0.0))
        .collect();
    let mut pl = FftPlanner::new();
    pl.plan_fft_forward(m).process(&mut buf);
    buf.iter_mut()
        .for_each(|z| *z = Complex64::new(z.norm_sqr(), 0.0));
    pl.plan_fft_inverse(m).process(&mut buf);
    let c0 = buf[0].re;
    let mut tau = 0.5;
    let mut w = 1;
    while w < n / 2 {
        tau += buf[w].re / c0 * n as f64 / (n - w) as f64;
        if w as f64 >= 6.0 * tau {
            break;
        }
        w += 1;
    }
    (tau, tau * (2.0 * (2 * w + 1) as f64 / n as f64).sqrt())
}

/// Mean |h_q|^2/A over the packed modes of the |k| = 1 shell.
fn slow_obs(ms: &ModeSet, shell: &[usize], h: &[Complex64]) -> f64 {
    shell.iter().map(|&m| h[m].norm_sqr()).sum::<f64>() / (shell.len() as f64 * ms.area)
}

struct Measured {
    label: String,
    acceptance: f64,
    sec_per_move: f64,
    tau: (f64, f64),
    mean: (f64, f64),
    /// Height spectrum per integer |k| shell bin (mean, error from 20 batch means).
    spectrum: Vec<(f64, f64)>,
    /// The chain's last state (an equilibrium start for the next sampler).
    last: Fields,
}

/// Integer |k| bins of the height spectrum: bin b holds b <= |k| < b + 1 (b >= 1).
struct Bins {
    of: Vec<usize>,
    count: Vec<f64>,
}

impl Bins {
    fn new(ms: &ModeSet) -> Self {
        let of: Vec<usize> = (0..ms.len())
            .map(|m| ((ms.k2(m) as f64).sqrt().floor() as usize).min(ms.n / 2))
            .collect();
        let mut count = vec![0.0; ms.n / 2 + 1];
        for &b in &of {
            count[b] += 1.0;
        }
        Bins { of, count }
    }
    fn add(&self, ms: &ModeSet, h: &[Complex64], acc: &mut [f64]) {
        for (m, z) in h.iter().enumerate() {
            acc[self.of[m]] += z.norm_sqr() / (ms.area * self.count[self.of[m]]);
        }
    }
}

/// Per bin (mean, error) from batch sums.
fn batch_stats(batches: &[Vec<f64>], per_batch: usize) -> Vec<(f64, f64)> {
    let nb = batches.len() as f64;
    (0..batches[0].len())
        .map(|b| {
            let v: Vec<f64> = batches.iter().map(|x| x[b] / per_batch as f64).collect();
            let m = v.iter().sum::<f64>() / nb;
            let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (nb - 1.0);
            (m, (var / nb).sqrt())
        })
        .collect()
}

/// Largest relative bias and largest |z| of a spectrum against a reference, over bins 1..
fn bias(a: &[(f64, f64)], r: &[(f64, f64)]) -> (f64, f64) {
    let mut out = (0.0f64, 0.0f64);
    for ((m, e), (rm, re)) in a.iter().zip(r).skip(1) {
        if *rm > 0.0 && e.is_finite() && re.is_finite() {
            out.0 = out.0.max(((m - rm) / rm).abs());
            out.1 = out.1.max(((m - rm) / (e * e + re * re).sqrt()).abs());
        }
    }
    out
}

impl Measured {
    /// A table row; `reference`: the spectrum bias against it.
    fn row(&self, n: usize, reference: Option<&Measured>) {
        let cost = 2.0 * self.tau.0 * self.sec_per_move;
        let b = reference
            .filter(|_| !self.spectrum.is_empty())
            .map(|r| {
                let (rel, z) = bias(&self.spectrum, &r.spectrum);
                format!("{:.2}% ({z:.1} err)", 100.0 * rel)
            })
            .unwrap_or_else(|| {
                if reference.is_some() {
                    "not measured".into()
                } else {
                    "reference".into()
                }
            });
        println!(
            "| {n} | {} | {:.2} | {:.3e} | {:.1} ± {:.1} | {:.3e} | {:.4e} ± {:.1e} | {b} |",
            self.label,
            self.acceptance,
            self.sec_per_move,
            self.tau.0,
            self.tau.1,
            cost,
            self.mean.0,
            self.mean.1
        );
    }
}

/// Run a plan's integrator move by move and measure the slow shell, from a
/// harmonic draw or from `from` (an equilibrated state of another chain).
fn run_plan(
    p: &Plan,
    label: &str,
    moves: usize,
    burn: usize,
    seed: u64,
    from: Option<&Fields>,
) -> Measured {
    let ms = &p.modes;
    let shell: Vec<usize> = (0..ms.len()).filter(|&m| ms.k2(m) == 1).collect();
    let (mut x, mut noise) = start(p, seed);
    if let Some(f) = from {
        x = f.clone();
    }
    for _ in 0..burn {
        p.integrator.advance(&mut x, Gap::Steps(1), &mut noise);
    }
    let mut obs = Vec::with_capacity(moves);
    let (mut acc, mut tried) = (0u64, 0u64);
    let bins = Bins::new(ms);
    let per_batch = (moves / 20).max(1);
    let mut batches = vec![vec![0.0; ms.n / 2 + 1]; 20];
    let mut sec = 0.0;
    for i in 0..per_batch * 20 {
        let t = cpu();
        let (a, k) = p
            .integrator
            .advance_counted(&mut x, Gap::Steps(1), &mut noise);
        sec += cpu() - t;
        acc += a;
        tried += k;
        obs.push(slow_obs(ms, &shell, &x.c[0]));
        bins.add(ms, &x.c[0], &mut batches[i / per_batch]);
    }
    let moves = per_batch * 20;
    let sec = sec / moves as f64;
    assert!(x.all_finite(), "{label} blew up");
    let tau = tau_int(&obs);
    let mean = obs.iter().sum::<f64>() / moves as f64;
    let var = obs.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / moves as f64;
    Measured {
        label: label.into(),
        acceptance: if tried > 0 {
            acc as f64 / tried as f64
        } else {
            1.0
        },
        sec_per_move: sec,
        tau,
        mean: (mean, (var * 2.0 * tau.0 / moves as f64).sqrt()),
        spectrum: batch_stats(&batches, per_batch),
        last: x,
    }
}

/// Acceptance of `moves` moves from the equilibrated state `from`.
fn acceptance(p: &Plan, moves: usize, seed: u64, from: &Fields) -> f64 {
    let mut x = from.clone();
    let mut noise = Noise::for_replica(seed, 0);
    let (a, k) = p
        .integrator
        .advance_counted(&mut x, Gap::Steps(moves as u64), &mut noise);
    a as f64 / k as f64
}

/// Step-size scan of a Metropolis-adjusted sampler: acceptance over a ladder of
/// dt (printed); returns the largest dt whose acceptance reaches `target`
/// (else the smallest dt of the ladder).
fn scan(
    n: usize,
    name: &str,
    ladder: &[f64],
    target: f64,
    moves: usize,
    scene_of: &dyn Fn(f64) -> String,
    from: &Fields,
) -> f64 {
    let mut best = None;
    for (i, &dt) in ladder.iter().enumerate() {
        let p = plan(&scene_of(dt));
        let a = acceptance(&p, moves, 20 + i as u64, from);
        let steps = p.scene.dynamics.hmc_steps;
        let traj = if steps > 0 {
            format!(" x {steps} (trajectory {:.2})", steps as f64 * dt)
        } else {
            String::new()
        };
        println!("| {n} | {name} | {dt:.4}{traj} | {a:.3} | {moves} |");
        if a >= target && best.is_none_or(|b| dt > b) {
            best = Some(dt);
        }
    }
    best.unwrap_or_else(|| ladder.iter().cloned().fold(f64::INFINITY, f64::min))
}

/// Minimal single-mode Fourier Monte Carlo of the full (h, u_L, u_T) model: a
/// sweep proposes, one packed mode at a time, h_q, then u_L and u_T, each with a
/// Gaussian step of the mode's harmonic rms times `step`, accepted by Metropolis.
/// The nonlinear strain S_ij(k) of the disc is kept up to date: moving h_q changes
/// it at every k of the disc (O(n^2) per move); a phonon move changes the energy
/// of its own k only.
struct Fmc {
    ms: ModeSet,
    mu: f64,
    lambda: f64,
    kt: f64,
    step: f64,
    /// Harmonic E per component and packed mode.
    e: [Vec<f64>; 3],
    x: Fields,
    /// Disc modes (packed index), their integer k.
    disc: Vec<usize>,
    in_disc: Vec<bool>,
    /// Full-plane lookup (kx mod n, ky mod n) -> (packed index, conjugated).
    lookup: Vec<Option<(usize, bool)>>,
    /// Nonlinear strain S_xx, S_yy, S_xy at each packed disc mode.
    s: Vec<[Complex64; 3]>,
    /// Nonlinear energy V.
    v: f64,
}

impl Fmc {
    fn new(
        p: &Plan,
        mu: f64,
        lambda: f64,
        step: f64,
        seed: u64,
        from: Option<&Fields>,
    ) -> (Self, Noise) {
        let ms = p.modes.clone();
        let n = ms.n;
        let (mut x, noise) = start(p, seed);
        if let Some(f) = from {
            x = f.clone();
        }
        let e = std::array::from_fn(|c| p.ops[c].energy.data.clone());
        let in_disc: Vec<bool> = (0..ms.len())
            .map(|m| Tethered::in_disc(n, ms.k[m]))
            .collect();
        let disc = (0..ms.len()).filter(|&m| in_disc[m]).collect();
        let mut lookup = vec![None; n * n];
        let wrap = |k: i32| k.rem_euclid(n as i32) as usize;
        for m in 0..ms.len() {
            let (kx, ky) = ms.k[m];
            lookup[wrap(kx) * n + wrap(ky)] = Some((m, false));
            let c = wrap(-kx) * n + wrap(-ky);
            if lookup[c].is_none() {
                lookup[c] = Some((m, true));
            }
        }
        let mut f = Fmc {
            ms,
            mu,
            lambda,
            kt: p.model.kt(),
            step,
            e,
            x,
            disc,
            in_disc,
            lookup,
            s: Vec::new(),
            v: 0.0,
        };
        f.rebuild();
        (f, noise)
    }

    /// h_p of the disc at integer wave vector p (zero outside the disc).
    fn h_at(&self, p: (i32, i32)) -> Complex64 {
        let n = self.ms.n as i32;
        if p.0.abs() > n / 2 || p.1.abs() > n / 2 {
            return Complex64::new(0.0, 0.0);
        }
        match self.lookup[(p.0.rem_euclid(n) as usize) * self.ms.n + p.1.rem_euclid(n) as usize] {
            Some((m, conj))
                if self.in_disc[m] && self.ms.k[m] == (if conj { (-p.0, -p.1) } else { p }) =>
            {
                let h = self.x.c[0][m];
                if conj { h.conj() } else { h }
            }
            _ => Complex64::new(0.0, 0.0),
        }
    }

    /// S_ij(k) = (1/2A) sum_p (i p_i h_p)(i (k-p)_j h_{k-p}) over the disc: O(n^4), setup only.
    fn rebuild(&mut self) {
        let dq = 2.0 * std::f64::consts::PI / self.ms.length;
        let r = self.ms.n as i32 / 3 + 1;
        let mut s = Vec::with_capacity(self.disc.len());
        for &m in &self.disc {
            let k = self.ms.k[m];
            let mut acc = [Complex64::new(0.0, 0.0); 3];
            for py in -r..=r {
                for px in -r..=r {
                    let (a, b) = (self.h_at((px, py)), self.h_at((k.0 - px, k.1 - py)));
                    if a.norm_sqr() == 0.0 || b.norm_sqr() == 0.0 {
                        continue;
                    }
                    let (p, q) = (
                        (px as f64 * dq, py as f64 * dq),
                        ((k.0 - px) as f64 * dq, (k.1 - py) as f64 * dq),
                    );
                    let ab = -(a * b);
                    acc[0] += ab * p.0 * q.0;
                    acc[1] += ab * p.1 * q.1;
                    acc[2] += ab * 0.5 * (p.0 * q.1 + p.1 * q.0);
                }
            }
            let norm = 0.5 / self.ms.area;
            s.push(acc.map(|z| z * norm));
        }
        self.s = s;
        self.v = (0..self.disc.len())
            .map(|i| self.energy_at(i, None, None))
            .sum();
    }

    /// Contribution of packed disc mode i to V, (2/A) f(e, S), with optional
    /// replacement strain or phonons.
    fn energy_at(
        &self,
        i: usize,
        s: Option<&[Complex64; 3]>,
        u: Option<(Complex64, Complex64)>,
    ) -> f64 {
        let m = self.disc[i];
        let s = s.unwrap_or(&self.s[i]);
        let (ul, ut) = u.unwrap_or((self.x.c[1][m], self.x.c[2][m]));
        let q = self.ms.q[m];
        let (qx, qy) = (self.ms.qx[m], self.ms.qy[m]);
        let (cx, cy) = (qx / q, qy / q);
        let ux = ul * cx - ut * cy;
        let uy = ul * cy + ut * cx;
        let it = |q: f64, z: Complex64| Complex64::new(-q * z.im, q * z.re);
        let exx = it(qx, ux);
        let eyy = it(qy, uy);
        let exy = 0.5 * (it(qx, uy) + it(qy, ux));
        let re = |a: Complex64, b: Complex64| a.re * b.re + a.im * b.im;
        let (sxx, syy, sxy) = (s[0], s[1], s[2]);
        let strs = sxx + syy;
        let (mu, lam) = (self.mu, self.lambda);
        2.0 * (2.0 * mu * (re(exx, sxx) + re(eyy, syy) + 2.0 * re(exy, sxy))
            + lam * re(exx + eyy, strs)
            + mu * (sxx.norm_sqr() + syy.norm_sqr() + 2.0 * sxy.norm_sqr())
            + 0.5 * lam * strs.norm_sqr())
            / self.ms.area
    }

    fn harmonic(&self, c: usize, m: usize, z: Complex64) -> f64 {
        self.ms.multiplicity(m) as f64 * self.e[c][m] * z.norm_sqr() / (2.0 * self.ms.area)
    }

    /// Proposal for mode m of component c.
    fn propose(&self, c: usize, m: usize, noise: &mut Noise) -> Complex64 {
        let sd = self.step * (self.ms.area * self.kt / self.e[c][m]).sqrt();
        if self.ms.is_real(m) {
            Complex64::new(sd * noise.normal(), 0.0)
        } else {
            let s = sd * std::f64::consts::FRAC_1_SQRT_2;
            Complex64::new(s * noise.normal(), s * noise.normal())
        }
    }

    fn accept(&self, de: f64, noise: &mut Noise) -> bool {
        de <= 0.0 || {
            let u = 0.5 * flicker::noise::special::erfc(-noise.normal() / std::f64::consts::SQRT_2);
            u.ln() < -de / self.kt
        }
    }

    /// One sweep over all packed modes; returns (accepted, tried).
    fn sweep(&mut self, noise: &mut Noise, new_s: &mut Vec<[Complex64; 3]>) -> (u64, u64) {
        let dq = 2.0 * std::f64::consts::PI / self.ms.length;
        let mut acc = 0;
        let mut tried = 0;
        for m in 0..self.ms.len() {
            // Height move.
            let d = self.propose(0, m, noise);
            let h0 = self.x.c[0][m];
            let dh = self.harmonic(0, m, h0 + d) - self.harmonic(0, m, h0);
            tried += 1;
            if !self.in_disc[m] {
                if self.accept(dh, noise) {
                    self.x.c[0][m] += d;
                    acc += 1;
                }
            } else {
                // Delta S_ij(k) for every disc k: the terms of h_{k-q} (d) and h_{k+q} (d*),
                // and the d^2 term at k = 2q.
                let q = self.ms.k[m];
                let (qx, qy) = (q.0 as f64 * dq, q.1 as f64 * dq);
                let norm = 0.5 / self.ms.area;
                new_s.clear();
                let mut v1 = 0.0;
                for (i, &mk) in self.disc.iter().enumerate() {
                    let k = self.ms.k[mk];
                    let mut ds = [Complex64::new(0.0, 0.0); 3];
                    let a = self.h_at((k.0 - q.0, k.1 - q.1));
                    if a.norm_sqr() > 0.0 {
                        let (px, py) = ((k.0 - q.0) as f64 * dq, (k.1 - q.1) as f64 * dq);
                        let z = -(a * d);
                        ds[0] += z * 2.0 * px * qx;
                        ds[1] += z * 2.0 * py * qy;
                        ds[2] += z * (px * qy + py * qx);
                    }
                    let b = self.h_at((k.0 + q.0, k.1 + q.1));
                    if b.norm_sqr() > 0.0 {
                        let (px, py) = ((k.0 + q.0) as f64 * dq, (k.1 + q.1) as f64 * dq);
                        let z = b * d.conj();
                        ds[0] += z * 2.0 * px * qx;
                        ds[1] += z * 2.0 * py * qy;
                        ds[2] += z * (px * qy + py * qx);
                    }
                    let dd = if k == (2 * q.0, 2 * q.1) {
                        Some(d * d)
                    } else if k == (-2 * q.0, -2 * q.1) {
                        Some((d * d).conj())
                    } else {
                        None
                    };
                    if let Some(dd) = dd {
                        ds[0] -= dd * qx * qx;
                        ds[1] -= dd * qy * qy;
                        ds[2] -= dd * qx * qy;
                    }
                    let s = self.s[i];
                    let ns = [
                        s[0] + ds[0] * norm,
                        s[1] + ds[1] * norm,
                        s[2] + ds[2] * norm,
                    ];
                    v1 += self.energy_at(i, Some(&ns), None);
                    new_s.push(ns);
                }
                if self.accept(dh + v1 - self.v, noise) {
                    self.x.c[0][m] += d;
                    std::mem::swap(&mut self.s, new_s);
                    self.v = v1;
                    acc += 1;
                }
            }
            // Phonon moves: local in k.
            for c in 1..3 {
                let d = self.propose(c, m, noise);
                let u0 = self.x.c[c][m];
                let mut de = self.harmonic(c, m, u0 + d) - self.harmonic(c, m, u0);
                let i = self.disc.binary_search(&m).ok();
                let mut dv = 0.0;
                if let Some(i) = i {
                    let mut u = (self.x.c[1][m], self.x.c[2][m]);
                    if c == 1 {
                        u.0 += d;
                    } else {
                        u.1 += d;
                    }
                    dv = self.energy_at(i, None, Some(u)) - self.energy_at(i, None, None);
                    de += dv;
                }
                tried += 1;
                if self.accept(de, noise) {
                    self.x.c[c][m] += d;
                    self.v += dv;
                    acc += 1;
                }
            }
        }
        (acc, tried)
    }
}

/// Single-mode FMC from `from` (or a harmonic draw): `burn` sweeps, then as many
/// sweeps as fit in `budget` CPU seconds (at least 20, at most `max_sweeps`).
fn run_fmc(
    p: &Plan,
    mu: f64,
    max_sweeps: usize,
    budget: f64,
    burn: usize,
    seed: u64,
    from: Option<&Fields>,
) -> Measured {
    let (mut f, mut noise) = Fmc::new(p, mu, mu, 0.7, seed, from);
    let shell: Vec<usize> = (0..f.ms.len()).filter(|&m| f.ms.k2(m) == 1).collect();
    let force = TetheredForce::new(mu, mu, &f.ms);
    let mut w = force.workspace();
    let mut scratch = Fields::zeros(3, f.ms.len());
    let mut buf = Vec::new();
    let check = |f: &Fmc, w: &mut Box<dyn ForceWork>, s: &mut Fields| {
        let v = w.eval(&f.x, s, true);
        assert!(
            (v - f.v).abs() <= 1e-8 * v.abs().max(1e-12),
            "FMC bookkeeping: tracked V = {} vs force code {v}",
            f.v
        );
    };
    check(&f, &mut w, &mut scratch);
    let t = cpu();
    for _ in 0..burn.max(1) {
        f.sweep(&mut noise, &mut buf);
    }
    let per_sweep = (cpu() - t) / burn.max(1) as f64;
    check(&f, &mut w, &mut scratch);
    let fit = ((budget / per_sweep) as usize).clamp(20, max_sweeps.max(20));
    let mut obs = Vec::with_capacity(fit);
    let (mut acc, mut tried) = (0, 0);
    let mut sec = 0.0;
    let bins = Bins::new(&f.ms);
    let per_batch = fit / 20;
    let sweeps = per_batch * 20;
    let mut batches = vec![vec![0.0; f.ms.n / 2 + 1]; 20];
    for s in 0..sweeps {
        let t = cpu();
        let (a, k) = f.sweep(&mut noise, &mut buf);
        sec += cpu() - t;
        acc += a;
        tried += k;
        obs.push(slow_obs(&f.ms, &shell, &f.x.c[0]));
        bins.add(&f.ms, &f.x.c[0], &mut batches[s / per_batch]);
        if s % 64 == 0 {
            check(&f, &mut w, &mut scratch);
        }
    }
    let tau = tau_int(&obs);
    let mean = obs.iter().sum::<f64>() / sweeps as f64;
    let var = obs.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / sweeps as f64;
    println!(
        "|   | (single-mode FMC: {sweeps} sweeps of {} moves (h, u_L, u_T per packed mode); CPU s per move {:.2e}; {:.0} sweeps per tau_int estimate) | | | | | | |",
        tried / sweeps as u64,
        sec / tried as f64,
        sweeps as f64 / tau.0
    );
    Measured {
        label: "single-mode FMC (sweep)".into(),
        acceptance: acc as f64 / tried as f64,
        sec_per_move: sec / sweeps as f64,
        tau,
        mean: (mean, (var * 2.0 * tau.0 / sweeps as f64).sqrt()),
        spectrum: batch_stats(&batches, per_batch),
        last: f.x.clone(),
    }
}

/// A comma-separated list from the environment, or the default.
fn env_list<T: std::str::FromStr>(name: &str, default: Vec<T>) -> Vec<T> {
    std::env::var(name)
        .map(|s| {
            s.split(',')
                .map(|x| {
                    x.trim()
                        .parse()
                        .unwrap_or_else(|_| panic!("{name}: cannot parse {x:?}"))
                })
                .collect()
        })
        .unwrap_or(default)
}

/// The sampler table, per n in `TETHERED_N` (default 32; e.g. `TETHERED_N=64,128`).
/// Other knobs: `TETHERED_ETD2_DT` (dt ladder of etd2), `TETHERED_ETD2_STEPS`
/// (etd2 steps measured at n = 32), `TETHERED_FMC_SECONDS` (CPU budget of the
/// single-mode FMC sweeps for n > 32, default 120), `TETHERED_FMC_SWEEPS` (at most
/// this many measured FMC sweeps at every n, default 4000), `TETHERED_SAMPLERS` (which of
/// mala, etd2, fmc run beside the hmc reference; default all).
///
/// Step sizes are retuned per n. A Metropolis-adjusted move is accepted with
/// min(1, e^{-dH/kT}); for a volume-preserving reversible map <e^{-dH/kT}> = 1, so
/// <dH/kT> = var(dH/kT)/2 and the acceptance is erfc(sqrt(<dH/kT>)/2) when dH is
/// Gaussian. dH is a sum of nearly independent contributions of the n^2 modes:
/// <dH/kT> ~ n^2 dt^4 for leapfrog over a fixed trajectory length (global error
/// O(dt^2) per mode) and ~ n^2 dt^3 for MALA (Roberts–Rosenthal), so a fixed
/// acceptance needs dt ~ n^(-1/2) (hmc) and dt ~ n^(-2/3) (mala). The ladders are
/// centred on these scalings of the n = 32 steps; the scan picks the largest dt
/// whose acceptance reaches 0.6 (hmc, trajectories of round(pi/(2 dt)) steps: a
/// quarter period of every harmonic mode) or 0.5 (mala, near its optimum 0.574).
fn samplers_table() {
    // kT = kappa = 1, mu = lambda = 1, a = 1: q_th = 0.40 > q_min = 2 pi/n, so the
    // slow shell is in the anomalous regime (the statics the samplers are for).
    let (kt, mu) = (1.0, 1.0);
    let n_list: Vec<usize> = env_list("TETHERED_N", vec![32]);
    let dts: Vec<f64> = env_list("TETHERED_ETD2_DT", vec![0.1, 0.05, 0.025]);
    let fmc_budget: f64 = env_list("TETHERED_FMC_SECONDS", vec![120.0])[0];
    let fmc_sweeps: usize = env_list("TETHERED_FMC_SWEEPS", vec![4000])[0];
    // hmc (the reference) always runs; the others can be left out to rerun a part.
    let others: Vec<String> = env_list(
        "TETHERED_SAMPLERS",
        vec!["mala".into(), "etd2".into(), "fmc".into()],
    );
    let with = |name: &str| others.iter().any(|o| o == name);
    let sampler = |n: usize, name: &str, dt: f64| {
        scene(
            n,
            kt,
            mu,
            &format!("kinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"{name}\"\ndt = {dt:e}"),
        )
    };
    println!(
        "## Cost per independent sample of the |k| = 1 shell's |h_q|^2 (kT = kappa = mu = lambda = 1, a = 1)\n"
    );
    for &n in &n_list {
        let t_n = cpu();
        let r = 32.0 / n as f64;
        let hmc_ladder: Vec<f64> = (-4..=4)
            .map(|k| 0.3 * r.sqrt() * 2f64.powf(-k as f64 / 4.0))
            .collect();
        let mala_ladder: Vec<f64> = (-4..=4)
            .map(|k| 0.1 * r.powf(2.0 / 3.0) * 2f64.powf(-k as f64 / 2.0))
            .collect();
        // Equilibrate once (HMC at the smallest step of its ladder, from a
        // harmonic draw); every scan and run below starts from that state.
        let p0 = plan(&sampler(n, "hmc", hmc_ladder[hmc_ladder.len() - 1]));
        let (mut x0, mut noise) = start(&p0, 12);
        let burn = 200;
        let (a, k) = p0
            .integrator
            .advance_counted(&mut x0, Gap::Steps(burn), &mut noise);
        println!(
            "### n = {n}\n\nBurn-in: {burn} hmc trajectories at dt = {:.4} from a harmonic draw, acceptance {:.3}.\n",
            hmc_ladder[hmc_ladder.len() - 1],
            a as f64 / k as f64
        );
        println!("| n | sampler | dt | acceptance | moves |");
        println!("|---|---|---|---|---|");
        let scan_moves = 300;
        let hmc_dt = scan(
            n,
            "hmc",
            &hmc_ladder,
            0.6,
            scan_moves,
            &|dt| sampler(n, "hmc", dt),
            &x0,
        );
        let mala_dt = scan(
            n,
            "mala",
            &mala_ladder,
            0.5,
            scan_moves,
            &|dt| sampler(n, "mala", dt),
            &x0,
        );
        println!("\nChosen: hmc dt = {hmc_dt:.4}, mala dt = {mala_dt:.4}.\n");
        println!(
            "| n | sampler | acceptance | CPU s per move | tau_int (moves) | CPU s per independent sample (2 tau x move) | <|h_q|^2>/A | S_hh bias vs hmc: max over |k| bins |"
        );
        println!("|---|---|---|---|---|---|---|---|");
        let moves = |base: f64| (base * r).max(2000.0) as usize;
        let hmc = plan(&sampler(n, "hmc", hmc_dt));
        let reference = run_plan(
            &hmc,
            &format!("hmc dt = {hmc_dt:.4} x {}", hmc.scene.dynamics.hmc_steps),
            moves(20000.0),
            0,
            12,
            Some(&x0),
        );
        reference.row(n, None);
        let mala = plan(&sampler(n, "mala", mala_dt));
        if with("mala") {
            run_plan(
                &mala,
                &format!("mala dt = {mala_dt:.4}"),
                moves(60000.0),
                0,
                11,
                Some(&x0),
            )
            .row(n, Some(&reference));
        }
        // etd2 with the physical (Rouse) kinetics: the slow shell relaxes at
        // Lambda kT/S (exact initial rate of any overdamped mode), so tau_int ~
        // S/(2 Lambda kT dt) steps. Measured at n = 32 on a dt ladder (the bias
        // column shows where the step bias reaches the statistical error);
        // beyond, tau from that estimate with the cost per step measured.
        for &dt in dts.iter().filter(|_| with("etd2")) {
            let etd2 = plan(&sampler(n, "etd2", dt));
            let est = |m: &Measured| m.mean.0 / (2.0 * kt * dt);
            if n <= 32 {
                let steps = env_list("TETHERED_ETD2_STEPS", vec![100000usize])[0];
                let m = run_plan(
                    &etd2,
                    &format!("etd2 Rouse dt = {dt}"),
                    steps,
                    2000,
                    13,
                    Some(&x0),
                );
                let e = est(&reference);
                m.row(n, Some(&reference));
                println!(
                    "|   | (etd2 dt = {dt}: tau estimate S/(2 Lambda kT dt) = {e:.0}) | | | | | | |"
                );
            } else {
                let mut m = run_plan(
                    &etd2,
                    &format!("etd2 Rouse dt = {dt}, tau estimated"),
                    (4000.0 * r * r).max(500.0) as usize,
                    0,
                    13,
                    Some(&x0),
                );
                m.tau = (est(&reference), f64::NAN);
                m.mean = (f64::NAN, f64::NAN);
                m.spectrum.clear();
                m.row(n, Some(&reference));
            }
        }
        // From the HMC chain's last state (its phonons are exact draws given h,
        // so all three fields are in equilibrium): a short burn suffices.
        let (max_sweeps, budget) = if n <= 32 {
            (fmc_sweeps, f64::INFINITY)
        } else {
            (fmc_sweeps, fmc_budget)
        };
        if with("fmc") {
            run_fmc(&mala, mu, max_sweeps, budget, 20, 14, Some(&reference.last))
                .row(n, Some(&reference));
        }
        println!("\n(n = {n}: {:.0} CPU s)\n", cpu() - t_n);
    }
}

/// Only steps of one scheme, for a profiler (`perf record ... -- steps`):
/// `TETHERED_FFT_N` (first value, default 256), `TETHERED_STEP_SCHEME`
/// (default etd1), for `TETHERED_STEP_SECONDS` of CPU (default 10).
fn steps_only() {
    let n = env_list("TETHERED_FFT_N", vec![256usize])[0];
    let scheme: String = env_list("TETHERED_STEP_SCHEME", vec!["etd1".to_string()])[0].clone();
    let seconds: f64 = env_list("TETHERED_STEP_SECONDS", vec![10.0])[0];
    let p = plan(&scene(
        n,
        1.0,
        1.0,
        &format!("kinetics = \"rouse\"\nfriction = 1.0\nintegrator = \"{scheme}\"\ndt = 0.01"),
    ));
    let (mut x, mut noise) = start(&p, 1);
    let t0 = cpu();
    let mut steps = 0u64;
    while cpu() - t0 < seconds {
        p.integrator.advance(&mut x, Gap::Steps(100), &mut noise);
        steps += 100;
    }
    assert!(x.all_finite());
    println!(
        "{scheme}, n = {n}: {steps} steps, {:.3e} CPU s per step",
        (cpu() - t0) / steps as f64
    );
}

fn main() {
    let arg = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    match arg.as_deref() {
        Some("fft") => fft_table(),
        Some("steps") => steps_only(),
        Some("samplers") => samplers_table(),
        _ => {
            fft_table();
            samplers_table();
        }
    }
}
