//! Statistical validation of the normal generator (`flicker::noise`).
//!
//! Every statistic is turned into a z-score (or a p-value) against the standard
//! normal; a verdict rejects at |z| > 5 (p < 5.7e-7, two-sided), which a correct
//! generator passes with near certainty even over the few dozen statistics
//! here (fixed seeds: the outcome is deterministic). Each test function is also
//! fed a deliberately wrong generator, built from the same stream, and must
//! reject it: that shows the test has the power to see the defect it is for.

use flicker::noise::special::{erf, erfc};
use flicker::noise::{Level, Noise};
use std::f64::consts::SQRT_2;

/// Samples per test (10^7); the tail test streams 10^8.
const N: usize = 10_000_000;
const N_TAIL: usize = 100_000_000;
/// Rejection threshold in standard errors.
const Z_REJECT: f64 = 5.0;
/// The same threshold as a two-sided p-value (for KS).
const P_REJECT: f64 = 5.7e-7;
const SEED: u64 = 20_240_613;

fn draws(seed: u64, replica: u64, n: usize) -> Vec<f64> {
    let mut z = Noise::for_replica(seed, replica);
    let mut v = vec![0.0; n];
    z.fill(&mut v);
    v
}

/// The standard normal CDF, accurate in both tails.
fn phi(x: f64) -> f64 {
    0.5 * erfc(-x / SQRT_2)
}

// ---------------------------------------------------------------- erf, erfc

#[test]
#[allow(clippy::excessive_precision)] // reference values as printed, 20 digits
fn erf_and_erfc_match_30_digit_values() {
    // (x, erfc x, erf x) from a 30-digit evaluation.
    let table = [
        (0.1, 0.887_537_083_981_715_1, 0.112_462_916_018_284_89),
        (0.5, 0.479_500_122_186_953_46, 0.520_499_877_813_046_5),
        (1.0, 0.157_299_207_050_285_13, 0.842_700_792_949_714_9),
        (1.5, 0.033_894_853_524_689_273, 0.966_105_146_475_310_7),
        (1.99, 0.004_888_586_800_383_002_8, 0.995_111_413_199_617),
        (2.0, 0.004_677_734_981_047_265_8, 0.995_322_265_018_952_7),
        (2.5, 4.069_520_174_449_589_4e-4, 0.999_593_047_982_555),
        (3.0, 2.209_049_699_858_544_1e-5, 0.999_977_909_503_001_4),
        (4.0, 1.541_725_790_028_001_9e-8, 0.999_999_984_582_742_1),
        (5.0, 1.537_459_794_428_034_9e-12, 0.999_999_999_998_462_5),
        (6.0, 2.151_973_671_249_891_3e-17, 1.0),
        (10.0, 2.088_487_583_762_544_8e-45, 1.0),
    ];
    for (x, c, e) in table {
        let rel = (erfc(x) - c).abs() / c;
        assert!(
            rel < 1e-12,
            "erfc({x}) = {:e}, want {c:e} (rel {rel:e})",
            erfc(x)
        );
        assert!((erf(x) - e).abs() < 1e-15, "erf({x})");
        assert!((erf(-x) + e).abs() < 1e-15 && (erfc(-x) - (2.0 - c)).abs() < 1e-15);
    }
    assert_eq!(erf(0.0), 0.0);
    assert_eq!(erfc(0.0), 1.0);
    // Continuity across the switch from the series to the continued fraction
    // (the function itself changes by 9e-12 relative over this step).
    let (a, b) = (erfc(2.0 - 1e-12), erfc(2.0 + 1e-12));
    assert!((a - b).abs() / a < 2e-11);
}

// ------------------------------------------------------------------ moments

/// z-scores of the sample mean, variance, skewness and excess kurtosis against
/// N(0, 1), with the large-sample standard errors 1, sqrt(2), sqrt(6), sqrt(24)
/// over sqrt(n).
fn moments(x: &[f64]) -> [f64; 4] {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let (mut m2, mut m3, mut m4) = (0.0, 0.0, 0.0);
    for &v in x {
        let d = v - mean;
        let d2 = d * d;
        m2 += d2;
        m3 += d2 * d;
        m4 += d2 * d2;
    }
    let (m2, m3, m4) = (m2 / n, m3 / n, m4 / n);
    let skew = m3 / m2.powf(1.5);
    let kurt = m4 / (m2 * m2) - 3.0;
    let r = n.sqrt();
    [
        mean * r,
        (m2 - 1.0) * r / 2f64.sqrt(),
        skew * r / 6f64.sqrt(),
        kurt * r / 24f64.sqrt(),
    ]
}

fn rejects(z: &[f64]) -> bool {
    z.iter().any(|z| z.abs() > Z_REJECT)
}

#[test]
fn moments_match_and_wrong_moments_are_seen() {
    let x = draws(SEED, 0, N);
    let z = moments(&x);
    eprintln!("moments of 1e7 normals, z = {z:.2?}");
    assert!(!rejects(&z), "mean, var, skew, kurt z = {z:?}");

    // Each defect must push its own statistic past the threshold.
    type Defect = (&'static str, usize, Box<dyn Fn(f64) -> f64>);
    let defects: [Defect; 3] = [
        ("mean 0.002", 0, Box::new(|v| v + 0.002)),
        ("variance 1.02", 1, Box::new(|v| v * 1.02f64.sqrt())),
        ("skewed", 2, Box::new(|v| v + 0.005 * (v * v - 1.0))),
    ];
    for (name, which, f) in defects {
        let bad: Vec<f64> = x.iter().map(|&v| f(v)).collect();
        let zb = moments(&bad);
        eprintln!("  {name} (must fail): z = {zb:.1?}");
        assert!(
            zb[which].abs() > Z_REJECT,
            "{name} not rejected: z = {zb:?}"
        );
    }
    // Heavy tails at unit variance: a scale mixture of 0.95 and 1.05 (renormalised).
    let s = (0.5f64 * (0.95 * 0.95 + 1.05 * 1.05)).sqrt();
    let bad: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(k, &v)| v * if k % 2 == 0 { 0.95 } else { 1.05 } / s)
        .collect();
    let zb = moments(&bad);
    eprintln!("  scale mixture (must fail on kurtosis): z = {zb:.1?}");
    assert!(
        zb[3].abs() > Z_REJECT && zb[1].abs() < Z_REJECT,
        "kurtosis: {zb:?}"
    );
}

// -------------------------------------------------------------------- tails

const TAIL_AT: [f64; 3] = [3.0, 4.0, 5.0];

/// Counts of |z| > 3, 4, 5 over `n` draws of `next` (filled block by block).
fn tail_counts(n: usize, mut next: impl FnMut(&mut [f64])) -> [u64; 3] {
    let mut c = [0u64; 3];
    let mut buf = vec![0.0; 1 << 16];
    let mut left = n;
    while left > 0 {
        let m = left.min(buf.len());
        next(&mut buf[..m]);
        for &v in &buf[..m] {
            let a = v.abs();
            for (cnt, &t) in c.iter_mut().zip(&TAIL_AT) {
                *cnt += (a > t) as u64;
            }
        }
        left -= m;
    }
    c
}

/// z-scores of the counts against the exact P(|z| > t) = erfc(t / sqrt 2),
/// with binomial standard errors.
fn tail_z(c: [u64; 3], n: usize) -> [f64; 3] {
    let n = n as f64;
    std::array::from_fn(|i| {
        let p = erfc(TAIL_AT[i] / SQRT_2);
        (c[i] as f64 - n * p) / (n * p * (1.0 - p)).sqrt()
    })
}

#[test]
fn tail_probabilities_match_and_a_cut_tail_is_seen() {
    // P(|z| > 5) = 5.7e-7: 57 expected in 10^8 draws.
    let mut z = Noise::for_replica(SEED, 1);
    let c = tail_counts(N_TAIL, |b| z.fill(b));
    let t = tail_z(c, N_TAIL);
    eprintln!("|z| > 3, 4, 5 in 1e8: counts {c:?}, z = {t:.2?}");
    assert!(!rejects(&t), "counts {c:?}, z = {t:?}");

    // The same stream with the tail beyond 4.5 folded back inside.
    let mut z = Noise::for_replica(SEED, 1);
    let cut = tail_counts(N_TAIL, |b| {
        z.fill(b);
        for v in b.iter_mut() {
            if v.abs() > 4.5 {
                *v = v.signum() * (9.0 - v.abs()).max(0.0);
            }
        }
    });
    let tb = tail_z(cut, N_TAIL);
    eprintln!("  tail cut at 4.5 (must fail): counts {cut:?}, z = {tb:.1?}");
    assert!(
        tb[2] < -Z_REJECT,
        "cut tail not rejected: counts {cut:?}, z = {tb:?}"
    );
    // A tail stretched by 3 % beyond 3: P(|z| > 4) grows by 60 %.
    let mut z = Noise::for_replica(SEED, 1);
    let heavy = tail_counts(N_TAIL / 10, |b| {
        z.fill(b);
        for v in b.iter_mut() {
            if v.abs() > 3.0 {
                *v *= 1.03;
            }
        }
    });
    let th = tail_z(heavy, N_TAIL / 10);
    eprintln!("  tail stretched 3 % beyond 3 (must fail), 1e7: z = {th:.1?}");
    assert!(th[1] > Z_REJECT, "heavy tail not rejected: z = {th:?}");
}

// -------------------------------------------------------------- KS and chi²

/// Kolmogorov's survival function Q(K) = 2 sum (-1)^{j-1} exp(-2 j² K²).
fn kolmogorov_q(k: f64) -> f64 {
    if k < 0.2 {
        return 1.0;
    }
    let mut s = 0.0;
    for j in 1..=100 {
        let j = j as f64;
        let t = (-2.0 * j * j * k * k).exp();
        s += if j as u64 % 2 == 1 { t } else { -t };
        if t < 1e-18 {
            break;
        }
    }
    (2.0 * s).clamp(0.0, 1.0)
}

/// p-value of the one-sample Kolmogorov–Smirnov test against the normal CDF
/// (Stephens' finite-n correction of the statistic).
fn ks_normal(x: &[f64]) -> f64 {
    let mut s = x.to_vec();
    s.sort_unstable_by(f64::total_cmp);
    let n = s.len() as f64;
    let mut d: f64 = 0.0;
    for (i, &v) in s.iter().enumerate() {
        let f = phi(v);
        d = d.max(f - i as f64 / n).max((i + 1) as f64 / n - f);
    }
    let r = n.sqrt();
    kolmogorov_q(d * (r + 0.12 + 0.11 / r))
}

/// p-value of the two-sample Kolmogorov–Smirnov test.
fn ks_two(a: &[f64], b: &[f64]) -> f64 {
    let mut a = a.to_vec();
    let mut b = b.to_vec();
    a.sort_unstable_by(f64::total_cmp);
    b.sort_unstable_by(f64::total_cmp);
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (mut i, mut j, mut d) = (0, 0, 0.0f64);
    while i < a.len() && j < b.len() {
        let v = a[i].min(b[j]);
        while i < a.len() && a[i] <= v {
            i += 1;
        }
        while j < b.len() && b[j] <= v {
            j += 1;
        }
        d = d.max((i as f64 / na - j as f64 / nb).abs());
    }
    let r = (na * nb / (na + nb)).sqrt();
    kolmogorov_q(d * (r + 0.12 + 0.11 / r))
}

/// Wilson–Hilferty z of the chi-square over `bins` equiprobable bins of the
/// normal (bin = floor(bins * Phi(z))), with bins - 1 degrees of freedom.
fn chi_square_z(x: &[f64], bins: usize) -> f64 {
    let mut count = vec![0u64; bins];
    for &v in x {
        let b = ((phi(v) * bins as f64) as usize).min(bins - 1);
        count[b] += 1;
    }
    let e = x.len() as f64 / bins as f64;
    let chi2: f64 = count.iter().map(|&c| (c as f64 - e).powi(2) / e).sum();
    let k = (bins - 1) as f64;
    ((chi2 / k).cbrt() - (1.0 - 2.0 / (9.0 * k))) / (2.0 / (9.0 * k)).sqrt()
}

#[test]
fn kolmogorov_smirnov_and_chi_square_accept_and_reject() {
    let x = draws(SEED, 2, N);
    let p = ks_normal(&x);
    let c = chi_square_z(&x, 100);
    eprintln!("KS vs Phi on 1e7: p = {p:.3}; chi-square, 100 bins: WH z = {c:.2}");
    assert!(p > P_REJECT, "KS p = {p:e}");
    assert!(c < Z_REJECT, "chi-square z = {c}");

    let wide: Vec<f64> = x.iter().map(|v| v * 1.02f64.sqrt()).collect();
    let pb = ks_normal(&wide);
    let cb = chi_square_z(&wide, 100);
    eprintln!("  variance 1.02 (must fail): KS p = {pb:.1e}, chi-square z = {cb:.1}");
    assert!(pb < P_REJECT, "KS misses variance 1.02: p = {pb:e}");
    assert!(cb > Z_REJECT, "chi-square misses variance 1.02: z = {cb}");
    // A distortion of the shape with mean 0 and nearly unit variance.
    let bent: Vec<f64> = x.iter().map(|&v| v + 0.01 * v * (-v * v).exp()).collect();
    let (pb, cb) = (ks_normal(&bent), chi_square_z(&bent, 100));
    eprintln!(
        "  shape bent by 0.01 z exp(-z^2) (must fail): KS p = {pb:.1e}, chi-square z = {cb:.1}"
    );
    assert!(pb < P_REJECT && cb > Z_REJECT);
}

#[test]
fn two_sample_ks_against_rand_distr() {
    use rand::{RngExt, SeedableRng};
    let n = 4_000_000;
    let ours = draws(SEED, 3, n);
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(SEED);
    let theirs: Vec<f64> = (0..n)
        .map(|_| rng.sample(rand_distr::StandardNormal))
        .collect();
    let p = ks_two(&ours, &theirs);
    let wide: Vec<f64> = ours.iter().map(|v| v * 1.02f64.sqrt()).collect();
    let pb = ks_two(&wide, &theirs);
    eprintln!(
        "two-sample KS, 4e6 vs rand_distr: p = {p:.3}; variance 1.02 (must fail): p = {pb:.1e}"
    );
    assert!(p > P_REJECT, "two-sample KS p = {p:e}");
    assert!(
        pb < P_REJECT,
        "two-sample KS misses variance 1.02: p = {pb:e}"
    );
}

// ------------------------------------------------------------- independence

/// z-scores of the lag-`lag` correlation of x and of x² - 1 (known mean and
/// variance: standard error 1/sqrt(n) for both).
fn lag_z(x: &[f64], lag: usize) -> [f64; 2] {
    cross_z(&x[..x.len() - lag], &x[lag..])
}

/// z-scores of the correlation of a[k] with b[k], and of a[k]² - 1 with b[k]² - 1.
fn cross_z(a: &[f64], b: &[f64]) -> [f64; 2] {
    let n = a.len().min(b.len());
    let (mut s, mut q) = (0.0, 0.0);
    for (&u, &v) in a[..n].iter().zip(&b[..n]) {
        s += u * v;
        q += (u * u - 1.0) * (v * v - 1.0);
    }
    let r = (n as f64).sqrt();
    [s / r, q / 2.0 / r]
}

/// Lags 1..7 pair different lanes, 8 and 16 the same lane (consecutive outputs
/// of one Xoshiro stream); 256 and 1024 straddle internal blocks.
const LAGS: [usize; 13] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 15, 16, 256, 1024];

#[test]
fn consecutive_normals_and_their_squares_are_uncorrelated() {
    let x = draws(SEED, 4, N);
    let mut worst = 0.0f64;
    for lag in LAGS {
        let z = lag_z(&x, lag);
        worst = worst.max(z[0].abs()).max(z[1].abs());
        assert!(!rejects(&z), "lag {lag}: z = {z:?}");
    }
    eprintln!("lags {LAGS:?}: largest |z| of values and squares = {worst:.2}");
    // AR(1) with coefficient 0.003: the linear statistic sees it.
    let a = 0.003;
    let ar: Vec<f64> = (0..x.len())
        .map(|k| (x[k] + if k > 0 { a * x[k - 1] } else { 0.0 }) / (1.0 + a * a).sqrt())
        .collect();
    eprintln!("  AR(1) 0.003 (must fail): lag-1 z = {:.1?}", lag_z(&ar, 1));
    assert!(
        lag_z(&ar, 1)[0] > Z_REJECT,
        "AR(1) missed: {:?}",
        lag_z(&ar, 1)
    );
    // Volatility clustering (uncorrelated values, correlated sizes): only the
    // squares see it.
    let vol: Vec<f64> = (0..x.len())
        .map(|k| {
            x[k] * if k > 0 {
                (0.95 + 0.05 * x[k - 1] * x[k - 1]).sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let zv = lag_z(&vol, 1);
    eprintln!("  volatility clustering (must fail on squares): lag-1 z = {zv:.1?}");
    assert!(
        zv[0].abs() < Z_REJECT && zv[1] > Z_REJECT,
        "clustering: {zv:?}"
    );
    // A lane repeating another lane's numbers one word later.
    let mut rep = x.clone();
    for k in (0..rep.len()).step_by(8).skip(1) {
        rep[k + 3] = rep[k + 3 - 9];
    }
    eprintln!(
        "  one lane in 8 repeating (must fail): lag-9 z = {:.1?}",
        lag_z(&rep, 9)
    );
    assert!(rejects(&lag_z(&rep, 9)), "repeated lane missed");
}

/// The largest |z| of the cross-correlations of a[k + s] with b[k] and of a[k]
/// with b[k + s], s = 0..=3, values and squares.
fn pair_max_z(a: &[f64], b: &[f64]) -> f64 {
    (0..=3)
        .flat_map(|s| cross_z(&a[s..], b).into_iter().chain(cross_z(a, &b[s..])))
        .fold(0.0, |m, z| m.max(z.abs()))
}

fn pair_rejected(a: &[f64], b: &[f64]) -> bool {
    pair_max_z(a, b) > Z_REJECT
}

#[test]
fn replicas_are_uncorrelated() {
    let a = draws(SEED, 0, N);
    let b = draws(SEED, 1, N);
    eprintln!(
        "replicas 0 and 1, shifts 0..3: largest |z| = {:.2}; overlapping streams (must fail): {:.1}",
        pair_max_z(&a, &b),
        pair_max_z(&a, &a[2..])
    );
    assert!(!pair_rejected(&a, &b), "replicas 0 and 1");
    // Another run seed, same replica: also unrelated.
    let c = draws(SEED + 1, 0, N);
    assert!(!pair_rejected(&a, &c), "seeds {SEED} and {}", SEED + 1);
    // Overlapping streams (replica 1 = replica 0 two numbers later) are seen.
    assert!(pair_rejected(&a, &a[2..]), "overlap missed");
}

// ------------------------------------------------------------ reproducibility

#[test]
fn same_bits_on_every_instruction_set_and_thread() {
    let want = draws(SEED, 5, 1 << 20);
    for level in Level::all().into_iter().filter(|l| l.available()) {
        let mut z = Noise::with_level(SEED, 5, level);
        let got: Vec<f64> = (0..want.len()).map(|_| z.normal()).collect();
        assert!(
            want.iter()
                .zip(&got)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{level:?}"
        );
    }
    let from_thread = std::thread::spawn(|| draws(SEED, 5, 1 << 20))
        .join()
        .unwrap();
    assert!(
        want.iter()
            .zip(&from_thread)
            .all(|(a, b)| a.to_bits() == b.to_bits())
    );
}
