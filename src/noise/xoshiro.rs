//! Xoshiro256++ (Blackman & Vigna, "Scrambled linear pseudorandom number
//! generators", 2021), written out from its definition: one scalar stream, and
//! [`LANES`] independent streams stepped together.

/// Independent Xoshiro256++ streams per replica: one AVX-512 register, two AVX2
/// registers or four SSE2 registers of 64-bit words.
pub const LANES: usize = 8;

const ROT_OUT: u32 = 23;
const SHIFT: u32 = 17;
const ROT_STATE: u32 = 45;

/// One step of one stream: returns the output and advances the state.
#[inline(always)]
fn step(s: &mut [u64; 4]) -> u64 {
    let out = s[0]
        .wrapping_add(s[3])
        .rotate_left(ROT_OUT)
        .wrapping_add(s[0]);
    let t = s[1] << SHIFT;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = s[3].rotate_left(ROT_STATE);
    out
}

/// A state must not be all zero (the generator's one fixed point).
fn nonzero(mut s: [u64; 4]) -> [u64; 4] {
    if s == [0; 4] {
        s[0] = 1;
    }
    s
}

/// Four steps of every lane, outputs of step k to `out[k]`. Separate `&mut`
/// arguments tell LLVM that none of the eight slices overlap, so the lane loop
/// vectorises without run-time overlap checks.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn four_steps(
    s0: &mut [u64],
    s1: &mut [u64],
    s2: &mut [u64],
    s3: &mut [u64],
    o0: &mut [u64],
    o1: &mut [u64],
    o2: &mut [u64],
    o3: &mut [u64],
) {
    let n = s0.len();
    let (s1, s2, s3) = (&mut s1[..n], &mut s2[..n], &mut s3[..n]);
    let (o0, o1, o2, o3) = (&mut o0[..n], &mut o1[..n], &mut o2[..n], &mut o3[..n]);
    for l in 0..n {
        let mut st = [s0[l], s1[l], s2[l], s3[l]];
        o0[l] = step(&mut st);
        o1[l] = step(&mut st);
        o2[l] = step(&mut st);
        o3[l] = step(&mut st);
        [s0[l], s1[l], s2[l], s3[l]] = st;
    }
}

/// One Xoshiro256++ stream.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Xoshiro {
    s: [u64; 4],
}

impl Xoshiro {
    pub fn from_state(s: [u64; 4]) -> Self {
        Xoshiro { s: nonzero(s) }
    }

    pub fn state(&self) -> [u64; 4] {
        self.s
    }

    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        step(&mut self.s)
    }

    /// Uniform on [0, 1), 53 random bits.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform on (0, 1], 53 random bits: safe to take the logarithm of.
    #[inline]
    pub fn uniform_pos(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// [`LANES`] Xoshiro256++ streams. The state is stored word-major
/// (`s[w][lane]`), so one step of all lanes is a few vector instructions;
/// cache-line aligned, so that no vector load or store of it straddles two
/// lines (a split store cannot be forwarded to the next step's load).
#[derive(Clone, Debug, PartialEq, Eq)]
#[repr(align(64))]
pub struct Lanes {
    s: [[u64; LANES]; 4],
    /// Always [`LANES`]. Kept as data so that the lane loop in [`Lanes::fill`]
    /// has a trip count unknown at compile time: LLVM's loop vectoriser then
    /// vectorises it at every target width, whereas a constant trip count is
    /// unrolled first and the SLP vectoriser judges the baseline-SSE2 version
    /// (where a 64-bit rotate costs three instructions) not worth it.
    width: usize,
}

impl Lanes {
    pub fn from_states(states: [[u64; 4]; LANES]) -> Self {
        let mut s = [[0; LANES]; 4];
        for (l, st) in states.iter().enumerate() {
            let st = nonzero(*st);
            for (w, word) in s.iter_mut().enumerate() {
                word[l] = st[w];
            }
        }
        Lanes { s, width: LANES }
    }

    /// The state of lane `l` (for tests and checkpoints).
    pub fn lane_state(&self, l: usize) -> [u64; 4] {
        [self.s[0][l], self.s[1][l], self.s[2][l], self.s[3][l]]
    }

    /// Fill `out` (length a multiple of [`LANES`]) with the interleaved outputs:
    /// `out[j]` is the next `(j / LANES)`-th output of lane `j % LANES`.
    #[inline(always)]
    pub fn fill(&mut self, out: &mut [u64]) {
        debug_assert_eq!(out.len() % LANES, 0);
        // A multiple of LANES as far as LLVM can tell: whole vectors, so no
        // masked stores of the state (which would defeat store forwarding).
        let n = self.width / LANES * LANES;
        let [s0, s1, s2, s3] = &mut self.s;
        let (s0, s1, s2, s3) = (&mut s0[..n], &mut s1[..n], &mut s2[..n], &mut s3[..n]);
        // Four steps per pass over the lanes: the state makes one round trip
        // through memory per four steps instead of every step.
        let mut quads = out.chunks_exact_mut(4 * n);
        for quad in &mut quads {
            let (o0, rest) = quad.split_at_mut(n);
            let (o1, rest) = rest.split_at_mut(n);
            let (o2, o3) = rest.split_at_mut(n);
            four_steps(s0, s1, s2, s3, o0, o1, o2, o3);
        }
        for chunk in quads.into_remainder().chunks_exact_mut(n) {
            for l in 0..n {
                let mut st = [s0[l], s1[l], s2[l], s3[l]];
                chunk[l] = step(&mut st);
                [s0[l], s1[l], s2[l], s3[l]] = st;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_are_independent_scalar_streams() {
        let states: [[u64; 4]; LANES] =
            std::array::from_fn(|l| [l as u64 + 1, 7 * l as u64 + 3, 0xdead_beef ^ l as u64, 42]);
        let mut lanes = Lanes::from_states(states);
        let mut out = vec![0u64; 5 * LANES];
        lanes.fill(&mut out);
        for (l, st) in states.iter().enumerate() {
            let mut x = Xoshiro::from_state(*st);
            for k in 0..5 {
                assert_eq!(out[k * LANES + l], x.next_u64(), "lane {l} step {k}");
            }
            assert_eq!(lanes.lane_state(l), x.s);
        }
    }

    #[test]
    fn reference_output() {
        // Xoshiro256++ from state (1, 2, 3, 4), worked by hand from the
        // definition: s0 + s3 = 5, rotl(5, 23) = 41943040, + s0 = 41943041.
        let mut x = Xoshiro::from_state([1, 2, 3, 4]);
        assert_eq!(x.next_u64(), 41_943_041);
    }

    #[test]
    fn matches_rand_xoshiro() {
        use rand::{Rng, SeedableRng};
        let state: [u64; 4] = [0x0123_4567_89ab_cdef, 0xfedc_ba98_7654_3210, 17, 1 << 63];
        let mut seed = [0u8; 32];
        for (w, c) in state.iter().zip(seed.chunks_exact_mut(8)) {
            c.copy_from_slice(&w.to_le_bytes());
        }
        let mut theirs = rand_xoshiro::Xoshiro256PlusPlus::from_seed(seed);
        let mut ours = Xoshiro::from_state(state);
        for _ in 0..1000 {
            assert_eq!(ours.next_u64(), theirs.next_u64());
        }
    }
}
