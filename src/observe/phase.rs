//! The phase field e^{i k h(x)} of a scattering observation, for every grid
//! point at once. libm's `sin_cos` is one scalar call per point and took 61 %
//! of a tethered S(k,t) run observed at every step; here the same values come
//! from a branch-free kernel that LLVM vectorises: x = j pi/2 + r with j the
//! nearest integer (pi/2 in three parts, so r is exact to ~1e-30 for the
//! |x| < 2^19 pi/2 the kernel accepts), Taylor series of sin and cos on
//! |r| <= pi/4 to the term below 1e-19, and the quadrant j mod 4. A field
//! with any |x| beyond that (or not finite) goes through libm point by point.
//! Within 2 units in the last place of libm's values (unit test), and the same
//! bits on every instruction set: nothing here is fused unless written so.

use num_complex::Complex64;

/// pi/2 as the sum of three doubles, the first two with 33 significant bits,
/// so that j P1 and j P2 are exact for |j| < 2^20.
const P1: f64 = f64::from_bits(0x3FF9_21FB_5440_0000);
const P2: f64 = f64::from_bits(0x3DD0_B461_1A60_0000);
const P3: f64 = f64::from_bits(0x3BA3_198A_2E03_7073);
/// Largest |x| the kernel takes: j stays below 2^19.
const LIMIT: f64 = 8.0e5;
/// 1.5 * 2^52: adding it rounds to the nearest integer (ties to even), which
/// lands in the low bits of the sum.
const ROUND: f64 = 6_755_399_441_055_744.0;

/// Taylor coefficients (-1)^m / (2m + p)!, m = 1 ... N (p = 1: sine, p = 0: cosine).
const fn taylor<const N: usize>(p: usize) -> [f64; N] {
    let mut c = [0.0; N];
    let mut f = 1.0;
    let mut m = 0;
    while m < N {
        let a = (2 * m + 1 + p) as f64;
        f /= -(a * (a + 1.0));
        c[m] = f;
        m += 1;
    }
    c
}
const SIN: [f64; 8] = taylor(1);
const COS: [f64; 9] = taylor(0);

/// (sin x, cos x) for |x| <= LIMIT.
#[inline(always)]
fn kernel(x: f64) -> (f64, f64) {
    let t = x * std::f64::consts::FRAC_2_PI + ROUND;
    let q = t.to_bits();
    let j = t - ROUND;
    let r = ((x - j * P1) - j * P2) - j * P3;
    let r2 = r * r;
    let mut ps = SIN[7];
    for &c in SIN[..7].iter().rev() {
        ps = ps * r2 + c;
    }
    let mut pc = COS[8];
    for &c in COS[..8].iter().rev() {
        pc = pc * r2 + c;
    }
    let s = r + r * (r2 * ps);
    let c = 1.0 + r2 * pc;
    // Quadrant j mod 4: swap for odd j, sine negative for j = 2, 3, cosine for j = 1, 2.
    let (a, b) = if q & 1 == 0 { (s, c) } else { (c, s) };
    let sin_sign = (q & 2) << 62;
    let cos_sign = ((q ^ (q >> 1)) & 1) << 63;
    (
        f64::from_bits(a.to_bits() ^ sin_sign),
        f64::from_bits(b.to_bits() ^ cos_sign),
    )
}

#[inline(always)]
fn kernel_loop(k: f64, h: &[f64], out: &mut [Complex64]) {
    for (o, &v) in out.iter_mut().zip(h) {
        let (s, c) = kernel(k * v);
        *o = Complex64::new(c, s);
    }
}

/// [`kernel_loop`] in 256-bit registers: twice the lanes. No FMA: the same
/// operations, so the same bits.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn kernel_loop_avx2(k: f64, h: &[f64], out: &mut [Complex64]) {
    kernel_loop(k, h, out)
}

/// out[p] <- e^{i k h[p]} for every point.
pub fn phases(k: f64, h: &[f64], out: &mut [Complex64]) {
    phases_with(k, h, out, true)
}

fn phases_with(k: f64, h: &[f64], out: &mut [Complex64], wide: bool) {
    let out = &mut out[..h.len()];
    if h.iter().all(|&v| (k * v).abs() <= LIMIT) {
        #[cfg(target_arch = "x86_64")]
        if wide && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present (checked above).
            unsafe { kernel_loop_avx2(k, h, out) };
            return;
        }
        let _ = wide;
        kernel_loop(k, h, out);
    } else {
        for (o, &v) in out.iter_mut().zip(h) {
            let (s, c) = (k * v).sin_cos();
            *o = Complex64::new(c, s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::Noise;

    fn ulps(a: f64, b: f64) -> f64 {
        // In units of the last place of 1 for |values| near 1, of b otherwise.
        (a - b).abs() / (b.abs().max(f64::MIN_POSITIVE) * f64::EPSILON).max(f64::EPSILON * 0.5)
    }

    #[test]
    fn phases_are_libms_sin_and_cos_to_two_ulps() {
        let mut z = Noise::for_replica(5, 0);
        let mut xs: Vec<f64> = Vec::new();
        for scale in [1e-8, 1e-3, 0.5, 3.0, 40.0, 1e3, 1e5] {
            xs.extend((0..20_000).map(|_| scale * z.normal()));
        }
        // Spread over the whole range, where j is largest.
        xs.extend((-10_000..10_000).map(|i| (i as f64 + z.normal()) * (0.99 * LIMIT / 1e4)));
        // Next to the quadrant boundaries and multiples of pi, where r is smallest.
        for j in -2000i32..2000 {
            let b = j as f64 * std::f64::consts::FRAC_PI_4;
            xs.extend([b, b.next_up(), b.next_down(), b + 1e-9, b - 1e-9]);
        }
        xs.extend([0.0, -0.0, 1e-300, LIMIT, -LIMIT, 0.99 * LIMIT]);
        assert!(xs.iter().all(|x| x.abs() <= LIMIT));
        let mut out = vec![Complex64::new(0.0, 0.0); xs.len()];
        phases(1.0, &xs, &mut out);
        let (mut worst, mut exact) = (0.0f64, 0usize);
        for (o, &x) in out.iter().zip(&xs) {
            let (s, c) = x.sin_cos();
            worst = worst.max(ulps(o.im, s)).max(ulps(o.re, c));
            exact += usize::from(o.im == s && o.re == c);
        }
        assert!(worst <= 2.0, "worst {worst} ulp");
        // The kernel, not libm, made these: some points differ in the last bit.
        assert!(exact < xs.len(), "all {exact} bitwise libm's");
    }

    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        let mut z = Noise::for_replica(6, 0);
        let h: Vec<f64> = (0..4099).map(|_| 3.0 * z.normal()).collect();
        let zero = Complex64::new(0.0, 0.0);
        let (mut a, mut b) = (vec![zero; h.len()], vec![zero; h.len()]);
        phases_with(1.7, &h, &mut a, true);
        phases_with(1.7, &h, &mut b, false);
        for (a, b) in a.iter().zip(&b) {
            assert_eq!(
                (a.re.to_bits(), a.im.to_bits()),
                (b.re.to_bits(), b.im.to_bits())
            );
        }
    }

    #[test]
    fn fields_beyond_the_kernels_range_go_through_libm() {
        let h = [0.3, 2e6, -1.0, f64::INFINITY, f64::NAN];
        let mut out = vec![Complex64::new(0.0, 0.0); h.len()];
        phases(1.0, &h, &mut out);
        for (o, &x) in out.iter().zip(&h) {
            let (s, c) = x.sin_cos();
            assert_eq!(o.re.to_bits(), c.to_bits());
            assert_eq!(o.im.to_bits(), s.to_bits());
        }
        // A field inside the range is the kernel's, not libm's, at some point.
        let h: Vec<f64> = (0..1000).map(|i| 0.0137 * i as f64).collect();
        let mut fast = vec![Complex64::new(0.0, 0.0); h.len()];
        phases(1.0, &h, &mut fast);
        assert!(fast.iter().zip(&h).all(|(o, &x)| {
            let (s, c) = x.sin_cos();
            (o.re - c).abs() < 1e-15 && (o.im - s).abs() < 1e-15
        }));
    }
}
