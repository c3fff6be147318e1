//! The ziggurat method (Marsaglia & Tsang, J. Stat. Softw. 5(8), 2000) for the
//! standard normal, with tables computed at first use from their defining
//! equations.
//!
//! Cover the half density f(x) = exp(-x²/2), x >= 0, by [`LAYERS`] horizontal
//! layers of equal area v: layer 0 is the rectangle [0, x₀] x [0, f(r)] with
//! x₀ = v / f(r), standing for the rectangle [0, r] x [0, f(r)] plus the tail
//! x > r (same area); layer i >= 1 is [0, xᵢ] x [f(xᵢ), f(xᵢ₊₁)], with x₁ = r,
//! f(xᵢ₊₁) = f(xᵢ) + v / xᵢ and x_LAYERS = 0. r is the root of "the top layer
//! has area v".
//!
//! One 64-bit word w makes a candidate: bits 0..10 are the layer i, bit 10 the
//! sign, bits 12..64 a uniform u on [0, 1) (52 bits; bit 11 is unused). The
//! candidate ±u·xᵢ is accepted at once if u·xᵢ < xᵢ₊₁ (99.57 % of words). Otherwise [`resolve`] finishes the job with a second stream: in a
//! layer i >= 1 accept if a uniform height in the layer lies below f(u·xᵢ), in
//! layer 0 draw from the tail x > r (Marsaglia 1964), and on rejection start
//! again from a fresh word of that stream.

use super::special::erfc;
use super::xoshiro::Xoshiro;
use std::sync::LazyLock;

/// Number of layers, a power of two: bits 0..10 of a word pick the layer and
/// bit 10 its sign. More layers mean fewer slow draws (256: 1.5 %, 1024:
/// 0.43 %); 2048 no longer pays for the cache the tables take.
pub const LAYERS: usize = 1024;
const LAYER_MASK: u64 = LAYERS as u64 - 1;
/// Bit 10 (the sign) moved to bit 63, the sign bit of an f64.
const SIGN_SHIFT: u32 = 63 - LAYERS.trailing_zeros();
const U_SHIFT: u32 = 12;
const ONE_BITS: u64 = 0x3FF0_0000_0000_0000;

/// exp(-x²/2).
#[inline]
fn f(x: f64) -> f64 {
    (-0.5 * x * x).exp()
}

pub struct Tables {
    /// Layer edges x₀ (= v / f(r)), x₁ = r, ..., x_LAYERS = 0.
    pub x: [f64; LAYERS + 1],
    /// f(xᵢ) (f(x₀) unused).
    pub fx: [f64; LAYERS + 1],
    pub r: f64,
    pub v: f64,
    /// Layer widths `mul[i] = xᵢ` (8 KiB); the sign is applied by flipping the
    /// product's sign bit, which is exact.
    pub mul: [f64; LAYERS],
    /// Word w of layer i is accepted at once iff `w < accept[i]`, i.e.
    /// `w >> 12 < floor(2^52 xᵢ₊₁ / xᵢ)`.
    pub accept: [u64; LAYERS],
    /// The upper 32 bits of `accept` (4 KiB): the hot loops test
    /// `w >> 32 < accept_hi[i]`, which implies `w < accept[i]`; the 2^-32 of
    /// words it wrongly sends to [`resolve`] are accepted there by the exact
    /// test before anything else is drawn, so the bits are those of the exact
    /// test. Small tables: the hot set (12 KiB) leaves room in a 32 KiB L1
    /// shared with a busy sibling hyperthread.
    pub accept_hi: [u32; LAYERS],
    /// `mul` and `accept` side by side, for one 16-byte load per word in
    /// [`transform_packed_avx2`]; the threshold with its top bit flipped, so a
    /// signed comparison tests `w < accept[i]` (16 KiB).
    pub packed: [Packed; LAYERS],
}

/// One layer's width and fast-path threshold (top bit flipped), in one
/// aligned 16-byte pair.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(16))]
pub struct Packed {
    pub mul: f64,
    pub accept_flipped: u64,
}

/// Edges for a trial r: `None` if the layers reach the mode before the top
/// layer, else (edges, v, area of the top layer minus v).
fn edges(r: f64) -> Option<([f64; LAYERS + 1], f64, f64)> {
    let tail = (std::f64::consts::FRAC_PI_2).sqrt() * erfc(r / std::f64::consts::SQRT_2);
    let v = r * f(r) + tail;
    let mut x = [0.0; LAYERS + 1];
    x[0] = v / f(r);
    x[1] = r;
    for i in 1..LAYERS - 1 {
        let y = f(x[i]) + v / x[i];
        if y >= 1.0 {
            return None;
        }
        x[i + 1] = (-2.0 * y.ln()).sqrt();
    }
    x[LAYERS] = 0.0;
    let top = x[LAYERS - 1] * (1.0 - f(x[LAYERS - 1]));
    Some((x, v, top - v))
}

impl Tables {
    fn new() -> Self {
        // A larger r gives a smaller v and more room for the top layer: the
        // excess area grows with r. Bisect to the last bit.
        let (mut lo, mut hi) = (2.0f64, 6.0f64);
        assert!(matches!(edges(hi), Some((_, _, e)) if e > 0.0));
        loop {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            match edges(mid) {
                Some((_, _, excess)) if excess >= 0.0 => hi = mid,
                _ => lo = mid,
            }
        }
        let r = hi;
        let (x, v, _) = edges(r).expect("the upper end of the bisection is valid");
        let fx = std::array::from_fn(|i| f(x[i]));
        let mut mul = [0.0; LAYERS];
        let mut accept = [0u64; LAYERS];
        let mut accept_hi = [0u32; LAYERS];
        for i in 0..LAYERS {
            mul[i] = x[i];
            let k = ((x[i + 1] / x[i]) * (1u64 << 52) as f64) as u64;
            accept[i] = k << U_SHIFT;
            accept_hi[i] = (accept[i] >> 32) as u32;
        }
        let packed = std::array::from_fn(|i| Packed {
            mul: mul[i],
            accept_flipped: accept[i] ^ (1 << 63),
        });
        Tables {
            x,
            fx,
            r,
            v,
            mul,
            accept,
            accept_hi,
            packed,
        }
    }

    /// Fraction of words accepted without [`resolve`].
    pub fn fast_fraction(&self) -> f64 {
        (0..LAYERS).map(|i| self.x[i + 1] / self.x[i]).sum::<f64>() / LAYERS as f64
    }
}

/// Computed once per process, from the formulas above.
pub static TABLES: LazyLock<Tables> = LazyLock::new(Tables::new);

/// The candidate ±u·xᵢ of a word.
#[inline(always)]
fn candidate(t: &Tables, w: u64) -> f64 {
    let u = f64::from_bits(ONE_BITS | (w >> U_SHIFT)) - 1.0;
    let x = u * t.mul[(w & LAYER_MASK) as usize];
    f64::from_bits(x.to_bits() ^ ((w & LAYERS as u64) << SIGN_SHIFT))
}

/// The exact fast-path test.
#[inline(always)]
fn fast(t: &Tables, w: u64) -> bool {
    w < t.accept[(w & LAYER_MASK) as usize]
}

/// The hot loops' test: implies [`fast`], and differs from it for 2^-32 of
/// words only, which [`resolve`] accepts first.
#[inline(always)]
fn fast_hi(t: &Tables, w: u64) -> bool {
    ((w >> 32) as u32) < t.accept_hi[(w & LAYER_MASK) as usize]
}

/// Words to normals, each word that misses the fast path resolved at once.
/// Best for scalar code.
#[inline(always)]
pub fn transform_branchy(t: &Tables, words: &[u64], out: &mut [f64], side: &mut Xoshiro) {
    for (o, &w) in out.iter_mut().zip(words) {
        *o = if fast_hi(t, w) {
            candidate(t, w)
        } else {
            resolve(t, w, side)
        };
    }
}

/// Words to candidates without branches (vectorisable with gathers), marking
/// the words that missed the fast path in `missed`, one bit per word (bit l
/// of `missed[c]` for word 64c + l); returns whether any did.
#[inline(always)]
pub fn transform_marked(t: &Tables, words: &[u64], out: &mut [f64], missed: &mut [u64]) -> bool {
    let mut any = 0u64;
    for ((o, w), m) in out
        .chunks_mut(64)
        .zip(words.chunks(64))
        .zip(missed.iter_mut())
    {
        let mut bits = 0u64;
        for (l, (o, &w)) in o.iter_mut().zip(w).enumerate() {
            *o = candidate(t, w);
            bits |= ((!fast_hi(t, w)) as u64) << l;
        }
        *m = bits;
        any |= bits;
    }
    any != 0
}

/// [`transform_marked`] for AVX2 by hand, with the same products and so the
/// same bits: LLVM emulates the two table gathers with an index extraction,
/// a scalar load and an insert per word and table (AVX2's `vgatherqpd` is
/// slower still on Zen 3). Here the indices come from scalar loads of the
/// words (integer ports, idle otherwise), one 16-byte load per word brings
/// width and threshold together, and two unpacks sort them into vectors. The
/// exact test `w < accept[i]` replaces the 32-bit one, which only changes
/// which words [`resolve`] accepts at once.
///
/// # Safety
/// The CPU must support AVX2; `words.len()` must be a multiple of 4 and
/// `out`, `missed` at least as long as [`transform_marked`] needs.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn transform_packed_avx2(
    t: &Tables,
    words: &[u64],
    out: &mut [f64],
    missed: &mut [u64],
) -> bool {
    use std::arch::x86_64::*;
    let n = words.len();
    assert!(n.is_multiple_of(4) && out.len() >= n && missed.len() >= n.div_ceil(64));
    let table = t.packed.as_ptr() as *const f64;
    let one_bits = _mm256_set1_epi64x(ONE_BITS as i64);
    let one = _mm256_set1_pd(1.0);
    let top = _mm256_set1_epi64x(i64::MIN);
    collect_misses::<4>(n, missed, |j| {
        // SAFETY: j + 3 < n <= words.len(), out.len(); indices < LAYERS, so
        // every entry read is inside `t.packed` (16-byte aligned). The volatile
        // loads keep the indices on the integer side (LLVM otherwise extracts
        // them from the vector of words).
        unsafe {
            let wp = words.as_ptr().add(j);
            let e = |k: usize| {
                table.add(2 * ((std::ptr::read_volatile(wp.add(k)) & LAYER_MASK) as usize))
            };
            let a = _mm256_insertf128_pd(
                _mm256_castpd128_pd256(_mm_load_pd(e(0))),
                _mm_load_pd(e(2)),
                1,
            );
            let b = _mm256_insertf128_pd(
                _mm256_castpd128_pd256(_mm_load_pd(e(1))),
                _mm_load_pd(e(3)),
                1,
            );
            let mul = _mm256_unpacklo_pd(a, b);
            let accept = _mm256_castpd_si256(_mm256_unpackhi_pd(a, b));
            let w = _mm256_loadu_si256(wp as *const __m256i);
            let u = _mm256_sub_pd(
                _mm256_castsi256_pd(_mm256_or_si256(
                    _mm256_srli_epi64(w, U_SHIFT as i32),
                    one_bits,
                )),
                one,
            );
            let sign = _mm256_and_si256(_mm256_slli_epi64(w, SIGN_SHIFT as i32), top);
            let x = _mm256_xor_pd(_mm256_mul_pd(u, mul), _mm256_castsi256_pd(sign));
            _mm256_storeu_pd(out.as_mut_ptr().add(j), x);
            let fast = _mm256_cmpgt_epi64(accept, _mm256_xor_si256(w, top));
            !_mm256_movemask_pd(_mm256_castsi256_pd(fast)) as u64 & 0xF
        }
    })
}

/// [`transform_packed_avx2`] eight words at a time in 512-bit registers: half the
/// vector instructions per word, the fast-path test straight into a mask
/// register, and one 8-bit shift of the miss bits per group. Same products, so
/// the same bits.
///
/// # Safety
/// The CPU must support AVX-512 F; `words.len()` must be a multiple of 8 and
/// `out`, `missed` at least as long as [`transform_marked`] needs.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f")]
#[inline]
pub unsafe fn transform_packed_avx512(
    t: &Tables,
    words: &[u64],
    out: &mut [f64],
    missed: &mut [u64],
) -> bool {
    use std::arch::x86_64::*;
    let n = words.len();
    assert!(n.is_multiple_of(8) && out.len() >= n && missed.len() >= n.div_ceil(64));
    let table = t.packed.as_ptr() as *const f64;
    let one_bits = _mm512_set1_epi64(ONE_BITS as i64);
    let one = _mm512_set1_pd(1.0);
    let top = _mm512_set1_epi64(i64::MIN);
    collect_misses::<8>(n, missed, |j| {
        // SAFETY: j + 7 < n <= words.len(), out.len(); indices < LAYERS, so
        // every entry read is inside `t.packed` (16-byte aligned); volatile
        // loads as in the AVX2 version.
        unsafe {
            let wp = words.as_ptr().add(j);
            let e = |k: usize| {
                _mm_load_pd(
                    table.add(2 * ((std::ptr::read_volatile(wp.add(k)) & LAYER_MASK) as usize)),
                )
            };
            // Entries (width, accept) of words 0, 2, 4, 6 in a, of 1, 3, 5, 7
            // in b: the unpacks then give each word's pair in its own slot.
            let half =
                |p: __m128d, q: __m128d| _mm256_insertf128_pd(_mm256_castpd128_pd256(p), q, 1);
            let a = _mm512_insertf64x4(
                _mm512_castpd256_pd512(half(e(0), e(2))),
                half(e(4), e(6)),
                1,
            );
            let b = _mm512_insertf64x4(
                _mm512_castpd256_pd512(half(e(1), e(3))),
                half(e(5), e(7)),
                1,
            );
            let mul = _mm512_unpacklo_pd(a, b);
            let accept = _mm512_castpd_si512(_mm512_unpackhi_pd(a, b));
            let w = _mm512_loadu_si512(wp as *const __m512i);
            let u = _mm512_sub_pd(
                _mm512_castsi512_pd(_mm512_or_si512(_mm512_srli_epi64(w, U_SHIFT), one_bits)),
                one,
            );
            let sign = _mm512_and_si512(_mm512_slli_epi64(w, SIGN_SHIFT), top);
            let x = _mm512_castsi512_pd(_mm512_xor_si512(
                _mm512_castpd_si512(_mm512_mul_pd(u, mul)),
                sign,
            ));
            // Two 256-bit stores: `out` may be x itself (16-byte aligned), where
            // every 512-bit store would straddle two cache lines.
            let o = out.as_mut_ptr().add(j);
            _mm256_storeu_pd(o, _mm512_castpd512_pd256(x));
            _mm256_storeu_pd(o.add(4), _mm512_extractf64x4_pd(x, 1));
            let fast = _mm512_cmpgt_epi64_mask(accept, _mm512_xor_si512(w, top));
            !fast as u64 & 0xFF
        }
    })
}

/// The chunk loop of the hand-written transforms: `group(j)` transforms words
/// j .. j + G and returns their miss bits (bit k for word j + k); each 64-word
/// chunk's bits are gathered into `missed`, entering at the top and moving down
/// G per group, so that every shift is by a constant. Whether any word missed.
#[inline(always)]
fn collect_misses<const G: usize>(
    n: usize,
    missed: &mut [u64],
    mut group: impl FnMut(usize) -> u64,
) -> bool {
    let mut any = 0u64;
    for (c, m) in missed.iter_mut().enumerate().take(n.div_ceil(64)) {
        let (start, end) = (64 * c, n.min(64 * c + 64));
        let mut bits = 0u64;
        for j in (start..end).step_by(G) {
            bits = (bits >> G) | (group(j) << (64 - G));
        }
        if end - start < 64 {
            bits >>= 64 - (end - start);
        }
        *m = bits;
        any |= bits;
    }
    any != 0
}

/// Resolve the words marked by [`transform_marked`], in order.
#[inline(always)]
pub fn fix_marked(t: &Tables, words: &[u64], out: &mut [f64], missed: &[u64], side: &mut Xoshiro) {
    for (c, &m) in missed.iter().enumerate().take(words.len().div_ceil(64)) {
        let mut bits = m;
        while bits != 0 {
            let j = 64 * c + bits.trailing_zeros() as usize;
            out[j] = resolve(t, words[j], side);
            bits &= bits - 1;
        }
    }
}

/// The normal for a word that may miss the fast path: wedge test or tail,
/// with fresh words from `side` on rejection.
#[cold]
#[inline(never)]
pub fn resolve(t: &Tables, mut w: u64, side: &mut Xoshiro) -> f64 {
    loop {
        if fast(t, w) {
            return candidate(t, w);
        }
        let i = (w as usize) & (LAYERS - 1);
        let x = candidate(t, w);
        if i == 0 {
            let a = tail(t.r, side);
            return if w & LAYERS as u64 != 0 { -a } else { a };
        }
        let y = t.fx[i] + side.uniform() * (t.fx[i + 1] - t.fx[i]);
        if below(t, i, x.abs(), y) {
            return x;
        }
        w = side.next_u64();
    }
}

/// Whether the point (a, y) of layer i's wedge lies below f, the test
/// `y < f(a)`, with `exp` only where [`by_lines`] cannot decide.
#[inline]
fn below(t: &Tables, i: usize, a: f64, y: f64) -> bool {
    by_lines(t, i, a, y).unwrap_or_else(|| y < f(a))
}

/// `y < f(a)` decided by straight lines, where they can: on a convex stretch
/// of f (x >= 1) the chord through the layer's corners lies above f and the
/// tangents at them below; on a concave one (x <= 1) the reverse. A margin of
/// 1e-9 (relative) makes every decision the same as the rounded `exp` test's,
/// so the bits are those of the plain test; points within the margin of a
/// line, and the layer around x = 1, are left to `exp` (`None`).
#[inline]
fn by_lines(t: &Tables, i: usize, a: f64, y: f64) -> Option<bool> {
    const EPS: f64 = 1e-9;
    let (hi, lo) = (t.x[i], t.x[i + 1]);
    let (f_hi, f_lo) = (t.fx[i], t.fx[i + 1]);
    let chord = f_hi + (f_lo - f_hi) * ((hi - a) / (hi - lo));
    let tangent = |p: f64, fp: f64| fp * (1.0 - p * (a - p));
    if lo >= 1.0 {
        if y > chord * (1.0 + EPS) {
            return Some(false);
        }
        if y < tangent(hi, f_hi).max(tangent(lo, f_lo)) * (1.0 - EPS) {
            return Some(true);
        }
    } else if hi <= 1.0 {
        if y < chord * (1.0 - EPS) {
            return Some(true);
        }
        if y > tangent(hi, f_hi).min(tangent(lo, f_lo)) * (1.0 + EPS) {
            return Some(false);
        }
    }
    None
}

/// A draw from the normal tail beyond r: x = r + a with a = -ln(U₁)/r, kept if
/// -2 ln(U₂) > a².
fn tail(r: f64, side: &mut Xoshiro) -> f64 {
    loop {
        let a = -side.uniform_pos().ln() / r;
        let b = -side.uniform_pos().ln();
        if 2.0 * b > a * a {
            return r + a;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_have_equal_areas() {
        let t = &*TABLES;
        // (With 256 layers this construction gives Marsaglia & Tsang's
        // r = 3.6541528853610088; with 1024 layers r = 4.03884984610950...)
        assert!((t.r - 4.038_849_846_109_5).abs() < 1e-9, "r = {}", t.r);
        for i in 1..LAYERS {
            let area = t.x[i] * (t.fx[i + 1] - t.fx[i]);
            assert!(
                (area / t.v - 1.0).abs() < 1e-9,
                "layer {i}: {area} vs {}",
                t.v
            );
        }
        let base = t.x[0] * t.fx[1];
        assert!((base / t.v - 1.0).abs() < 1e-12);
        assert!(t.fast_fraction() > 0.995, "{}", t.fast_fraction());
    }

    /// The hand-written AVX2 transform gives the portable one's normals, bit
    /// for bit, at every length and at the fast path's edges (words just
    /// below, at and above each threshold, where the 32-bit test and the
    /// exact one differ), once the missed words are resolved.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn packed_avx2_transform_matches_the_portable_one() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        packed_transform_matches_the_portable_one(4, |t, w, out, missed| {
            // SAFETY: AVX2 was detected above; callers pass multiples of 4.
            unsafe { transform_packed_avx2(t, w, out, missed) }
        });
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn packed_avx512_transform_matches_the_portable_one() {
        if !std::arch::is_x86_feature_detected!("avx512f") {
            eprintln!("no AVX-512 here: not tested");
            return;
        }
        packed_transform_matches_the_portable_one(8, |t, w, out, missed| {
            // SAFETY: AVX-512 F was detected above; callers pass multiples of 8.
            unsafe { transform_packed_avx512(t, w, out, missed) }
        });
    }

    /// `packed` (taking lengths that are multiples of `step`) against
    /// [`transform_marked`], bit for bit after [`fix_marked`].
    #[cfg(target_arch = "x86_64")]
    fn packed_transform_matches_the_portable_one(
        step: usize,
        packed: impl Fn(&Tables, &[u64], &mut [f64], &mut [u64]) -> bool,
    ) {
        let t = &*TABLES;
        let mut rng = Xoshiro::from_state([1, 2, 3, 4]);
        let mut words: Vec<u64> = (0..4096).map(|_| rng.next_u64()).collect();
        for i in (0..LAYERS).step_by(7) {
            for d in [-1i64, 0, 1, 1 << 20] {
                let w = t.accept[i].wrapping_add_signed(d << U_SHIFT);
                words.push((w & !LAYER_MASK) | i as u64);
            }
        }
        words.truncate(words.len() / 8 * 8);
        let odd_fours: &[usize] = if step == 4 { &[4, 60, 68, 252] } else { &[] };
        for &len in [8, 16, 56, 64, 72, 248, 256, words.len()]
            .iter()
            .chain(odd_fours)
        {
            let w = &words[..len];
            let finish = |packed_one: bool| {
                let mut out = vec![0.0; len];
                let mut missed = vec![0u64; len.div_ceil(64)];
                let mut side = Xoshiro::from_state([9, 8, 7, 6]);
                let any = if packed_one {
                    packed(t, w, &mut out, &mut missed)
                } else {
                    transform_marked(t, w, &mut out, &mut missed)
                };
                if any {
                    fix_marked(t, w, &mut out, &missed, &mut side);
                }
                (out, missed)
            };
            let ((a, ma), (b, mb)) = (finish(false), finish(true));
            for (j, (x, y)) in a.iter().zip(&b).enumerate() {
                assert_eq!(x.to_bits(), y.to_bits(), "length {len}, word {j}");
            }
            // The exact test misses no word the 32-bit one accepts.
            for (x, y) in ma.iter().zip(&mb) {
                assert_eq!(y & !x, 0, "length {len}");
            }
        }
    }

    /// The lines of [`by_lines`] decide as `exp` does, and decide most wedge
    /// points: random points of every layer's wedge, and points on f and one
    /// ulp either side (left to `exp`).
    #[test]
    fn wedge_lines_decide_as_the_exp_test() {
        let t = &*TABLES;
        let mut rng = Xoshiro::from_state([3, 1, 4, 1]);
        let (mut decided, mut all) = (0u64, 0u64);
        for i in 1..LAYERS {
            for _ in 0..200 {
                let a = t.x[i + 1] + rng.uniform() * (t.x[i] - t.x[i + 1]);
                let y = t.fx[i] + rng.uniform() * (t.fx[i + 1] - t.fx[i]);
                all += 1;
                if let Some(d) = by_lines(t, i, a, y) {
                    assert_eq!(d, y < f(a), "layer {i}, a = {a}, y = {y}");
                    decided += 1;
                }
                let fa = f(a).to_bits();
                for y in [fa - 1, fa, fa + 1].map(f64::from_bits) {
                    assert_eq!(by_lines(t, i, a, y), None, "layer {i}, a = {a}, y = {y}");
                }
            }
        }
        eprintln!("lines decide {decided} of {all} wedge points");
        assert!(decided as f64 > 0.95 * all as f64, "{decided} of {all}");
    }

    #[test]
    fn signs_of_the_base_layer_survive_the_tail() {
        let t = &*TABLES;
        let mut side = Xoshiro::from_state([5, 6, 7, 8]);
        // Layer 0, u just below 1: in the tail.
        let top = u64::MAX << U_SHIFT;
        let pos = resolve(t, top, &mut side);
        let neg = resolve(t, top | LAYERS as u64, &mut side);
        assert!(pos > t.r && neg < -t.r, "{pos} {neg}");
    }
}
