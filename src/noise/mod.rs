//! The one place that draws random normals.
//!
//! # Stream layout
//!
//! Replica `r` of a run with seed `s` owns one stream, seeded by
//! σ = [`stream_seed`]`(s, r)`. SplitMix64 started at σ gives 36 words: lane
//! l = 0..8 of an 8-lane Xoshiro256++ generator ([`xoshiro::Lanes`]) starts
//! from words 4l..4l+4, a ninth, scalar Xoshiro256++ (the *side* stream) from
//! words 32..36.
//!
//! * Word k of the replica (k = 0, 1, 2, ...) is output number ⌊k/8⌋ of lane
//!   k mod 8: the lanes are interleaved word by word.
//! * Normal k is the ziggurat transform ([`ziggurat`]) of word k. About 0.43 %
//!   of words miss the ziggurat's fast path; they are finished with draws from
//!   the side stream, in increasing k.
//!
//! So normal k is a function of (s, r, k) alone: it does not depend on which
//! thread runs the replica, on how draws are grouped into [`Noise::normal`],
//! [`Noise::batch`] and [`Noise::fill`] calls, on internal block sizes, or on
//! the instruction set chosen at run time ([`Level`]: the same portable code,
//! compiled for baseline x86-64, AVX2 or AVX-512, gives the same bits; only
//! integer operations, exactly rounded IEEE products and differences, and
//! scalar `exp`/`ln` in the rare slow path are involved). The ziggurat tables
//! are computed at first use with the platform's `exp`, `ln` and `sqrt`.
//!
//! Internally a [`Noise`] keeps a buffer of normals already drawn; `normal()`
//! and `batch()` both consume it in order, and [`Noise::sync_from`] copies it
//! with the generator state, so a twin stream sees exactly the same numbers.

pub mod special;
pub mod xoshiro;
pub mod ziggurat;

use xoshiro::{LANES, Lanes, Xoshiro};
use ziggurat::{TABLES, Tables};

/// SplitMix64 finaliser: a bijective mix of 64 bits.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The 64-bit seed of replica `replica`'s stream: distinct (seed, replica) pairs
/// give distinct, decorrelated streams.
pub fn stream_seed(seed: u64, replica: u64) -> u64 {
    splitmix64(splitmix64(seed) ^ splitmix64(replica.wrapping_add(0x5EED)))
}

/// Word j of the SplitMix64 sequence started at `sigma`.
fn splitmix_word(sigma: u64, j: u64) -> u64 {
    splitmix64(sigma.wrapping_add(j.wrapping_mul(0x9E37_79B9_7F4A_7C15)))
}

/// Instruction set the generator is compiled for, and how its ziggurat
/// transform runs: one branchy scalar pass, or branch-free vector code with
/// table gathers and a second pass over the rare misses. All levels give the
/// same bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Level {
    /// Baseline x86-64 (SSE2) or any other target; branchy transform.
    Baseline,
    /// x86-64 with AVX2; branchy transform.
    Avx2,
    /// x86-64 with AVX2; the branch-free transform written by hand
    /// ([`ziggurat::transform_packed_avx2`]: one 16-byte table load per word).
    /// Measured 1.3 - 1.6x faster than the branchy AVX2 transform on a
    /// contended host (a busy sibling hyperthread hurts the branchy pass's
    /// mispredictions more), and 15 - 20 % faster than LLVM's emulated gathers.
    Avx2Gather,
    /// x86-64 with AVX-512 F, VL, DQ and BW; 8-wide gathers in the transform.
    Avx512,
    /// x86-64 with AVX-512: the lanes in 512-bit registers with native rotates
    /// and the hand-written transform eight words at a time
    /// ([`ziggurat::transform_packed_avx512`]). Measured on a Zen 5 host: 0.76 -
    /// 0.84 ns per normal, against 0.96 - 1.11 for `Avx2Gather` and 1.10 - 1.24
    /// for the gathers of `Avx512`.
    Avx512Packed,
}

impl Level {
    /// Whether this machine can run `self`.
    pub fn available(self) -> bool {
        match self {
            Level::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 | Level::Avx2Gather => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 | Level::Avx512Packed => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                    && std::arch::is_x86_feature_detected!("avx512bw")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The level the generator runs at, chosen once per process: `FLICKER_SIMD`
    /// (any name [`Level::parse`] takes) if set, otherwise the fastest available
    /// level by a short timing at start-up. Timing rather than "the widest"
    /// because on a shared host AVX-512 can lose to AVX2 by 1.4x (its 8-wide
    /// gathers suffer most from a busy sibling hyperthread). Every level gives
    /// the same bits, so the choice never changes a result.
    pub fn best() -> Level {
        static BEST: std::sync::LazyLock<Level> = std::sync::LazyLock::new(|| {
            std::env::var("FLICKER_SIMD")
                .ok()
                .and_then(|v| Level::parse(&v))
                .filter(|l| l.available())
                .unwrap_or_else(Level::fastest)
        });
        *BEST
    }

    /// `baseline`, `avx2`, `avx2-gather`, `avx512` or `avx512-packed` (any case).
    pub fn parse(name: &str) -> Option<Level> {
        match name.to_ascii_lowercase().as_str() {
            "baseline" | "sse2" => Some(Level::Baseline),
            "avx2" => Some(Level::Avx2),
            "avx2-gather" | "avx2gather" => Some(Level::Avx2Gather),
            "avx512" | "avx-512" => Some(Level::Avx512),
            "avx512-packed" | "avx512packed" => Some(Level::Avx512Packed),
            _ => None,
        }
    }

    /// The available level that fills 65536 normals fastest: the median of
    /// seven interleaved trials each (a few ms in all). The median, not the
    /// minimum: a short AVX-512 burst runs before a busy host slows it down, so
    /// the best trial flatters it against sustained use.
    fn fastest() -> Level {
        let levels: Vec<Level> = Level::all().into_iter().filter(|l| l.available()).collect();
        if levels.len() == 1 {
            return levels[0];
        }
        let mut out = vec![0.0; 1 << 16];
        let mut times = vec![Vec::new(); levels.len()];
        let mut noise: Vec<Noise> = levels.iter().map(|&l| Noise::with_level(0, 0, l)).collect();
        for _ in 0..7 {
            for (i, z) in noise.iter_mut().enumerate() {
                let t = std::time::Instant::now();
                z.fill(&mut out);
                std::hint::black_box(&out);
                times[i].push(t.elapsed().as_secs_f64());
            }
        }
        let median = |t: &mut Vec<f64>| {
            t.sort_by(f64::total_cmp);
            t[t.len() / 2]
        };
        let m: Vec<f64> = times.iter_mut().map(median).collect();
        let i = (0..levels.len())
            .min_by(|&a, &b| m[a].total_cmp(&m[b]))
            .unwrap_or(0);
        levels[i]
    }

    pub fn all() -> [Level; 5] {
        [
            Level::Baseline,
            Level::Avx2,
            Level::Avx2Gather,
            Level::Avx512,
            Level::Avx512Packed,
        ]
    }

    /// The name `FLICKER_SIMD` accepts for this level.
    pub fn name(self) -> &'static str {
        match self {
            Level::Baseline => "baseline",
            Level::Avx2 => "avx2",
            Level::Avx2Gather => "avx2-gather",
            Level::Avx512 => "avx512",
            Level::Avx512Packed => "avx512-packed",
        }
    }
}

/// Words generated and transformed per inner block (on the stack).
const BLOCK: usize = 256;

/// The generator proper: lanes, side stream and tables, with scratch space for
/// raw words.
struct Core {
    lanes: Lanes,
    side: Xoshiro,
    tables: &'static Tables,
    level: Level,
    scratch: Box<Scratch>,
}

/// Cache-line aligned: whole-vector stores of raw words never straddle lines.
#[repr(align(64))]
struct Scratch {
    words: [u64; BLOCK],
    missed: [u64; BLOCK / 64],
}

impl Core {
    /// Take over `other`'s position in the stream (not its scratch space).
    fn sync_from(&mut self, other: &Core) {
        self.lanes = other.lanes.clone();
        self.side = other.side.clone();
        self.level = other.level;
    }
}

/// Fill `out` (length a multiple of LANES) with the next normals. MARKED picks
/// the branch-free transform with a second pass over the rare misses (for
/// AVX2 and AVX-512, where gathers make the first pass vector code); else one
/// branchy scalar pass.
/// PACKED: the marked transform written for AVX2 by hand
/// ([`ziggurat::transform_packed_avx2`]); only in callers compiled for AVX2.
/// PACKED512: its AVX-512 form, only in callers compiled for AVX-512.
#[inline(always)]
fn generate_with<const HOW: u8>(c: &mut Core, out: &mut [f64]) {
    let Scratch { words, missed } = &mut *c.scratch;
    for chunk in out.chunks_mut(BLOCK) {
        let n = chunk.len();
        c.lanes.fill(&mut words[..n]);
        let marked = match HOW {
            BRANCHY => {
                ziggurat::transform_branchy(c.tables, &words[..n], chunk, &mut c.side);
                false
            }
            // SAFETY: PACKED is only instantiated in functions compiled for AVX2,
            // which run only where `Level::available` found it; n is a multiple
            // of LANES.
            #[cfg(target_arch = "x86_64")]
            PACKED => unsafe {
                ziggurat::transform_packed_avx2(c.tables, &words[..n], chunk, missed)
            },
            // SAFETY: as for PACKED, in functions compiled for AVX-512.
            #[cfg(target_arch = "x86_64")]
            PACKED512 => unsafe {
                ziggurat::transform_packed_avx512(c.tables, &words[..n], chunk, missed)
            },
            _ => ziggurat::transform_marked(c.tables, &words[..n], chunk, missed),
        };
        if marked {
            ziggurat::fix_marked(c.tables, &words[..n], chunk, missed, &mut c.side);
        }
    }
}

#[inline(never)]
fn generate_baseline(c: &mut Core, out: &mut [f64]) {
    generate_with::<BRANCHY>(c, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline(never)]
fn generate_avx2(c: &mut Core, out: &mut [f64]) {
    generate_with::<BRANCHY>(c, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline(never)]
fn generate_avx2_gather(c: &mut Core, out: &mut [f64]) {
    generate_with::<PACKED>(c, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq,avx512bw")]
#[inline(never)]
fn generate_avx512(c: &mut Core, out: &mut [f64]) {
    generate_with::<MARKED>(c, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq,avx512bw")]
#[inline(never)]
fn generate_avx512_packed(c: &mut Core, out: &mut [f64]) {
    generate_with::<PACKED512>(c, out)
}

const DISPATCH: u8 = 0;
const BRANCHY: u8 = 1;
const MARKED: u8 = 2;
const PACKED: u8 = 3;
const PACKED512: u8 = 4;

#[inline(always)]
fn stream_with<const HOW: u8, F: FnMut(&[f64])>(z: &mut Noise, n: usize, chunk: usize, mut f: F) {
    let mut left = n;
    while left > 0 {
        let m = left.min(chunk);
        f(z.batch_by::<HOW>(m));
        left -= m;
    }
}

/// [`Noise::fill_chunks`] with generator `HOW`. The buffered normals go to the
/// front of `out`; after them whole blocks of `chunk` (rounded down to LANES)
/// are drawn straight into `out`, so every draw but the last is a full block
/// whatever the buffer held. Each slice handed to `f` starts at an even offset
/// and ends where the normals drawn so far end, rounded down to an even
/// count, except the last one, which ends at the end of `out`.
#[inline(always)]
fn fill_chunks_with<const HOW: u8, F: FnMut(usize, &mut [f64])>(
    z: &mut Noise,
    out: &mut [f64],
    chunk: usize,
    mut f: F,
) {
    let n = out.len();
    let block = (chunk / LANES * LANES).max(LANES);
    let mut ready = n.min(z.end - z.pos);
    // Usually a few numbers: a plain loop beats a call to memcpy.
    for (o, &b) in out[..ready].iter_mut().zip(&z.buf[z.pos..z.pos + ready]) {
        *o = b;
    }
    z.pos += ready;
    let mut done = 0;
    while ready < n {
        let m = block.min(n - ready) / LANES * LANES;
        if m > 0 {
            z.core.generate_by::<HOW>(&mut out[ready..ready + m]);
            ready += m;
        } else {
            // Fewer than LANES left: one block of LANES through the buffer,
            // the rest kept for the next call (the buffer is empty here).
            let t = n - ready;
            z.core.generate_by::<HOW>(&mut z.buf[..LANES]);
            out[ready..].copy_from_slice(&z.buf[..t]);
            (z.pos, z.end) = (t, LANES);
            ready = n;
        }
        let upto = if ready == n { n } else { ready & !1 };
        if upto > done {
            f(done, &mut out[done..upto]);
            done = upto;
        }
    }
    if done < n {
        f(done, &mut out[done..]);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fill_chunks_avx2<F: FnMut(usize, &mut [f64])>(
    z: &mut Noise,
    out: &mut [f64],
    chunk: usize,
    f: F,
) {
    fill_chunks_with::<BRANCHY, F>(z, out, chunk, f)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fill_chunks_avx2_gather<F: FnMut(usize, &mut [f64])>(
    z: &mut Noise,
    out: &mut [f64],
    chunk: usize,
    f: F,
) {
    fill_chunks_with::<PACKED, F>(z, out, chunk, f)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq,avx512bw")]
fn fill_chunks_avx512<F: FnMut(usize, &mut [f64])>(
    z: &mut Noise,
    out: &mut [f64],
    chunk: usize,
    f: F,
) {
    fill_chunks_with::<MARKED, F>(z, out, chunk, f)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq,avx512bw")]
fn fill_chunks_avx512_packed<F: FnMut(usize, &mut [f64])>(
    z: &mut Noise,
    out: &mut [f64],
    chunk: usize,
    f: F,
) {
    fill_chunks_with::<PACKED512, F>(z, out, chunk, f)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn stream_avx2<F: FnMut(&[f64])>(z: &mut Noise, n: usize, chunk: usize, f: F) {
    stream_with::<BRANCHY, F>(z, n, chunk, f)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn stream_avx2_gather<F: FnMut(&[f64])>(z: &mut Noise, n: usize, chunk: usize, f: F) {
    stream_with::<PACKED, F>(z, n, chunk, f)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq,avx512bw")]
fn stream_avx512<F: FnMut(&[f64])>(z: &mut Noise, n: usize, chunk: usize, f: F) {
    stream_with::<MARKED, F>(z, n, chunk, f)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq,avx512bw")]
fn stream_avx512_packed<F: FnMut(&[f64])>(z: &mut Noise, n: usize, chunk: usize, f: F) {
    stream_with::<PACKED512, F>(z, n, chunk, f)
}

impl Core {
    /// [`Core::generate`] ([`DISPATCH`]), or the generator for one instruction
    /// set inlined into a caller compiled for it ([`BRANCHY`], [`MARKED`]).
    #[inline(always)]
    fn generate_by<const HOW: u8>(&mut self, out: &mut [f64]) {
        match HOW {
            DISPATCH => self.generate(out),
            BRANCHY => generate_with::<BRANCHY>(self, out),
            MARKED => generate_with::<MARKED>(self, out),
            PACKED => generate_with::<PACKED>(self, out),
            _ => generate_with::<PACKED512>(self, out),
        }
    }

    fn generate(&mut self, out: &mut [f64]) {
        debug_assert_eq!(out.len() % LANES, 0);
        match self.level {
            // SAFETY: a Core only holds a level that `Level::available` confirmed.
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => unsafe { generate_avx2(self, out) },
            #[cfg(target_arch = "x86_64")]
            Level::Avx2Gather => unsafe { generate_avx2_gather(self, out) },
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => unsafe { generate_avx512(self, out) },
            #[cfg(target_arch = "x86_64")]
            Level::Avx512Packed => unsafe { generate_avx512_packed(self, out) },
            _ => generate_baseline(self, out),
        }
    }
}

/// A growable buffer of f64 whose first element sits on a cache line, so that
/// whole-vector loads and stores of it never straddle two lines.
struct AlignedBuf {
    v: Vec<f64>,
    off: usize,
    len: usize,
}

impl AlignedBuf {
    fn new(len: usize) -> Self {
        let mut b = AlignedBuf {
            v: Vec::new(),
            off: 0,
            len: 0,
        };
        b.grow_to(len);
        b
    }

    /// At least `len` elements, keeping the current ones.
    fn grow_to(&mut self, len: usize) {
        if len <= self.len {
            return;
        }
        let mut v = vec![0.0; len + 7];
        let off = (64 - v.as_ptr() as usize % 64) % 64 / 8;
        v[off..off + self.len].copy_from_slice(self);
        (self.v, self.off, self.len) = (v, off, len);
    }
}

impl std::ops::Deref for AlignedBuf {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        &self.v[self.off..self.off + self.len]
    }
}

impl std::ops::DerefMut for AlignedBuf {
    fn deref_mut(&mut self) -> &mut [f64] {
        &mut self.v[self.off..self.off + self.len]
    }
}

pub struct Noise {
    core: Core,
    /// Normals drawn and not yet used are `buf[pos..end]`.
    buf: AlignedBuf,
    pos: usize,
    end: usize,
}

impl Noise {
    /// Replica `replica`'s stream for run seed `seed`, on the fastest instruction set.
    pub fn for_replica(seed: u64, replica: u64) -> Self {
        Self::with_level(seed, replica, Level::best())
    }

    /// The same stream computed with instruction set `level` (the same bits;
    /// for benchmarks and tests). Panics if the machine lacks it.
    pub fn with_level(seed: u64, replica: u64, level: Level) -> Self {
        assert!(level.available(), "instruction set {level:?} not available");
        let sigma = stream_seed(seed, replica);
        let lanes: [[u64; 4]; LANES] = std::array::from_fn(|l| {
            std::array::from_fn(|w| splitmix_word(sigma, (4 * l + w) as u64))
        });
        let side = std::array::from_fn(|w| splitmix_word(sigma, (4 * LANES + w) as u64));
        Noise {
            core: Core {
                lanes: Lanes::from_states(lanes),
                side: Xoshiro::from_state(side),
                tables: &TABLES,
                level,
                scratch: Box::new(Scratch {
                    words: [0; BLOCK],
                    missed: [0; BLOCK / 64],
                }),
            },
            buf: AlignedBuf::new(BLOCK),
            pos: 0,
            end: 0,
        }
    }

    pub fn level(&self) -> Level {
        self.core.level
    }

    /// A stream positioned where `other` is: the same normals from here on
    /// (common random numbers for a twin trajectory), buffered ones included.
    pub fn sync_from(&mut self, other: &Noise) {
        self.core.sync_from(&other.core);
        let left = &other.buf[other.pos..other.end];
        self.buf.grow_to(left.len());
        self.buf[..left.len()].copy_from_slice(left);
        self.pos = 0;
        self.end = left.len();
    }

    /// Checkpoint state: the lanes, the side stream and the normals drawn but not
    /// yet used (the instruction set is not state: every one gives the same bits).
    pub fn save(&self, w: &mut crate::checkpoint::codec::Enc) {
        for l in 0..LANES {
            w.u64s(&self.core.lanes.lane_state(l));
        }
        w.u64s(&self.core.side.state());
        w.f64s(&self.buf[self.pos..self.end]);
    }

    /// Continue the stream a [`Noise::save`] left.
    pub fn load(&mut self, r: &mut crate::checkpoint::codec::Dec) -> crate::error::Result<()> {
        let word4 = |r: &mut crate::checkpoint::codec::Dec| -> crate::error::Result<[u64; 4]> {
            let mut s = [0u64; 4];
            r.u64s_into(&mut s, "generator state")?;
            Ok(s)
        };
        let mut lanes = [[0u64; 4]; LANES];
        for l in lanes.iter_mut() {
            *l = word4(r)?;
        }
        let side = word4(r)?;
        let left = r.f64s()?;
        self.core.lanes = Lanes::from_states(lanes);
        self.core.side = Xoshiro::from_state(side);
        self.buf.grow_to(left.len().max(BLOCK));
        self.buf[..left.len()].copy_from_slice(&left);
        self.pos = 0;
        self.end = left.len();
        Ok(())
    }

    /// Refill the empty buffer with one block.
    #[inline(never)]
    fn refill(&mut self) {
        debug_assert_eq!(self.pos, self.end);
        self.buf.grow_to(BLOCK);
        self.core.generate(&mut self.buf[..BLOCK]);
        self.pos = 0;
        self.end = BLOCK;
    }

    /// The next standard normal.
    #[inline(always)]
    pub fn normal(&mut self) -> f64 {
        if self.pos == self.end {
            self.refill();
        }
        let z = self.buf[self.pos];
        self.pos += 1;
        z
    }

    /// The next `n` normals, in stream order, in a reused buffer.
    pub fn batch(&mut self, n: usize) -> &[f64] {
        self.batch_by::<DISPATCH>(n)
    }

    /// [`Noise::batch`] with generator `HOW`: [`DISPATCH`] through
    /// [`Core::generate`], or [`BRANCHY`] / [`MARKED`] inlined into a caller
    /// compiled for one instruction set.
    #[inline(always)]
    fn batch_by<const HOW: u8>(&mut self, n: usize) -> &[f64] {
        let avail = self.end - self.pos;
        if avail < n {
            // Keep the leftovers in front and draw just enough after them.
            let need = (n - avail).next_multiple_of(LANES);
            // Usually a few numbers: a plain loop beats a call to memmove.
            for i in 0..avail {
                self.buf[i] = self.buf[self.pos + i];
            }
            self.buf.grow_to(avail + need);
            let out = &mut self.buf[avail..avail + need];
            self.core.generate_by::<HOW>(out);
            self.pos = 0;
            self.end = avail + need;
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        s
    }

    /// The next `n` normals in stream order, handed to `f` in consecutive
    /// slices of `chunk` (the last one shorter if `chunk` does not divide `n`):
    /// the same numbers as `f(batch(chunk))` in a loop. `f` is compiled
    /// together with the generator for the instruction set in use, so a
    /// consumer loop written here in portable Rust is vectorised alike.
    pub fn stream<F: FnMut(&[f64])>(&mut self, n: usize, chunk: usize, f: F) {
        assert!(chunk > 0);
        match self.core.level {
            // SAFETY: the level was checked by `Level::available`.
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => unsafe { stream_avx2(self, n, chunk, f) },
            #[cfg(target_arch = "x86_64")]
            Level::Avx2Gather => unsafe { stream_avx2_gather(self, n, chunk, f) },
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => unsafe { stream_avx512(self, n, chunk, f) },
            #[cfg(target_arch = "x86_64")]
            Level::Avx512Packed => unsafe { stream_avx512_packed(self, n, chunk, f) },
            _ => stream_with::<BRANCHY, F>(self, n, chunk, f),
        }
    }

    /// Fill `out` with the next normals, the same as `fill(out)`, and hand them
    /// to `f` in consecutive slices of about `chunk` as soon as they are drawn,
    /// while they are still in the L1 cache, with each slice's offset in
    /// `out`: `f` may transform them in place (scale them, say), so a consumer
    /// that puts its result where the normals go needs no buffer of its own.
    /// Every slice starts at an even offset and has even length, but the last
    /// (pairs of normals stay together: the real and imaginary parts of a
    /// complex mode). `f` is compiled with the generator for the instruction
    /// set in use, as in [`Noise::stream`].
    pub fn fill_chunks<F: FnMut(usize, &mut [f64])>(
        &mut self,
        out: &mut [f64],
        chunk: usize,
        f: F,
    ) {
        assert!(chunk > 0);
        match self.core.level {
            // SAFETY: the level was checked by `Level::available`.
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => unsafe { fill_chunks_avx2(self, out, chunk, f) },
            #[cfg(target_arch = "x86_64")]
            Level::Avx2Gather => unsafe { fill_chunks_avx2_gather(self, out, chunk, f) },
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => unsafe { fill_chunks_avx512(self, out, chunk, f) },
            #[cfg(target_arch = "x86_64")]
            Level::Avx512Packed => unsafe { fill_chunks_avx512_packed(self, out, chunk, f) },
            _ => fill_chunks_with::<BRANCHY, F>(self, out, chunk, f),
        }
    }

    /// Draw the next `n` normals and drop them (a twin stream stepping past
    /// normals its trajectory does not use).
    pub fn skip(&mut self, n: usize) {
        self.stream(n, 512, |_| {});
    }

    /// Fill a buffer with the next normals (drawn straight into it when long).
    pub fn fill(&mut self, out: &mut [f64]) {
        let take = out.len().min(self.end - self.pos);
        out[..take].copy_from_slice(&self.buf[self.pos..self.pos + take]);
        self.pos += take;
        let rest = &mut out[take..];
        let direct = rest.len() - rest.len() % LANES;
        self.core.generate(&mut rest[..direct]);
        let tail = &mut rest[direct..];
        if !tail.is_empty() {
            self.refill();
            tail.copy_from_slice(&self.buf[..tail.len()]);
            self.pos = tail.len();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draws(level: Level, n: usize) -> Vec<f64> {
        let mut z = Noise::with_level(3, 1, level);
        (0..n).map(|_| z.normal()).collect()
    }

    #[test]
    fn streams_differ_and_repeat() {
        let a = draws(Level::Baseline, 4);
        assert_eq!(a, draws(Level::Baseline, 4));
        let mut c = Noise::for_replica(3, 2);
        let c: Vec<f64> = (0..4).map(|_| c.normal()).collect();
        assert_ne!(a, c);
    }

    #[test]
    fn every_level_gives_the_same_bits() {
        let base = draws(Level::Baseline, 100_000);
        for level in Level::all().into_iter().filter(|l| l.available()) {
            let other = draws(level, 100_000);
            assert!(
                base.iter()
                    .zip(&other)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{level:?}"
            );
        }
    }

    #[test]
    fn grouping_does_not_change_the_sequence() {
        let n = 5000;
        let want = draws(Level::best(), n);
        let mut z = Noise::with_level(3, 1, Level::best());
        let mut got = Vec::new();
        // Odd sizes, straddling the internal buffer, in every call.
        let sizes = [1, 3, 255, 1, 1024, 7, 8, 300, 2, 600];
        let mut k = 0;
        while got.len() < n {
            let m = sizes[k % sizes.len()].min(n - got.len());
            match k % 4 {
                0 => got.extend_from_slice(z.batch(m)),
                1 => {
                    let mut b = vec![0.0; m];
                    z.fill(&mut b);
                    got.extend(b);
                }
                2 => {
                    // Slices handed over in order, even-aligned, covering `b`.
                    let mut b = vec![0.0; m];
                    let mut at = 0;
                    z.fill_chunks(&mut b, 10, |o, s| {
                        assert!(o == at && o % 2 == 0);
                        at += s.len();
                        s.iter_mut().for_each(|v| *v = -*v);
                    });
                    assert_eq!(at, m);
                    got.extend(b.iter().map(|v| -v));
                }
                _ => got.extend((0..m).map(|_| z.normal())),
            }
            k += 1;
        }
        assert!(
            want.iter()
                .zip(&got)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
    }

    #[test]
    fn sync_from_copies_the_buffer() {
        let mut a = Noise::for_replica(9, 0);
        let mut twin = Noise::for_replica(1, 1);
        for skip in [0, 1, 5, 255, 256, 257, 1000] {
            for _ in 0..skip {
                a.normal();
            }
            twin.sync_from(&a);
            let x: Vec<f64> = a.batch(700).to_vec();
            let y: Vec<f64> = twin.batch(700).to_vec();
            assert_eq!(x, y, "after {skip}");
        }
    }
}
