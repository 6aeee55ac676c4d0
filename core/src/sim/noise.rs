//! Counter-based seeded randomness (docs/RULES.md §3). A draw is addressed by
//! (seed, stream, robot, camera, instant) and does not depend on how many other draws
//! happened, so two strategies run on one seed see the same noise for the same
//! (robot, camera, instant): A/B comparisons are paired (common random numbers).

use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;

/// What a draw is for; each kind has its own independent stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Stream {
    /// Camera pose noise.
    CameraNoise = 1,
    /// Wireless delay and loss of a message.
    Network = 3,
    /// Initial poses of a Monte Carlo run.
    InitialPose = 5,
    /// Faults `formlog emulate` injects (jitter, reordering, duplication, corruption, replay).
    Faults = 7,
}

/// The address of one draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DrawKey {
    /// The kind of draw.
    pub stream: Stream,
    /// Robot (1-based; 0 when not about one robot).
    pub robot: u32,
    /// Camera or message kind (0 when unused).
    pub channel: u32,
    /// The instant (ns) or another counter the draw is for.
    pub instant: u64,
}

/// The seeded source of every random draw of a run.
#[derive(Debug, Clone)]
pub struct Noise {
    /// The ChaCha key of the seed (rand_chacha's `seed_from_u64`), as little-endian words.
    key: [u32; 8],
}

/// "expand 32-byte k", the ChaCha constants.
const SIGMA: [u32; 4] = [0x6170_7865, 0x3320_646e, 0x7962_2d32, 0x6b20_6574];

/// ChaCha's eight rounds (four double rounds) over a block's input, with the input added
/// back: one 128-bit register per row of the state where the target has SSE2 (every
/// x86_64 one but those that turn it off), the four quarter rounds of a column or diagonal
/// round done at once.
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
fn rounds(input: &[u32; 16]) -> [u32; 16] {
    // SAFETY: compiled only where the target enables SSE2 (the cfg above; x86_64's baseline
    // has it), so every processor this code runs on has the instructions.
    unsafe { rounds_sse2(input) }
}

#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
#[target_feature(enable = "sse2")]
fn rounds_sse2(input: &[u32; 16]) -> [u32; 16] {
    use std::arch::x86_64::*;
    macro_rules! row {
        ($r:expr) => {
            _mm_set_epi32(
                input[4 * $r + 3] as i32,
                input[4 * $r + 2] as i32,
                input[4 * $r + 1] as i32,
                input[4 * $r] as i32,
            )
        };
    }
    macro_rules! rotl {
        ($x:expr, $n:literal) => {
            _mm_or_si128(_mm_slli_epi32::<$n>($x), _mm_srli_epi32::<{ 32 - $n }>($x))
        };
    }
    macro_rules! quarters {
        ($a:ident, $b:ident, $c:ident, $d:ident) => {
            $a = _mm_add_epi32($a, $b);
            $d = rotl!(_mm_xor_si128($d, $a), 16);
            $c = _mm_add_epi32($c, $d);
            $b = rotl!(_mm_xor_si128($b, $c), 12);
            $a = _mm_add_epi32($a, $b);
            $d = rotl!(_mm_xor_si128($d, $a), 8);
            $c = _mm_add_epi32($c, $d);
            $b = rotl!(_mm_xor_si128($b, $c), 7);
        };
    }
    let (mut a, mut b, mut c, mut d) = (row!(0), row!(1), row!(2), row!(3));
    for _ in 0..4 {
        quarters!(a, b, c, d);
        // The diagonals (0, 5, 10, 15), (1, 6, 11, 12), … become columns once rows b, c, d
        // are turned by 1, 2 and 3 lanes; then they are turned back.
        b = _mm_shuffle_epi32::<0b00_11_10_01>(b);
        c = _mm_shuffle_epi32::<0b01_00_11_10>(c);
        d = _mm_shuffle_epi32::<0b10_01_00_11>(d);
        quarters!(a, b, c, d);
        b = _mm_shuffle_epi32::<0b10_01_00_11>(b);
        c = _mm_shuffle_epi32::<0b01_00_11_10>(c);
        d = _mm_shuffle_epi32::<0b00_11_10_01>(d);
    }
    macro_rules! lanes {
        ($x:expr) => {
            [
                _mm_cvtsi128_si32($x),
                _mm_cvtsi128_si32(_mm_shuffle_epi32::<1>($x)),
                _mm_cvtsi128_si32(_mm_shuffle_epi32::<2>($x)),
                _mm_cvtsi128_si32(_mm_shuffle_epi32::<3>($x)),
            ]
        };
    }
    let x = [lanes!(a), lanes!(b), lanes!(c), lanes!(d)];
    std::array::from_fn(|i| (x[i / 4][i % 4] as u32).wrapping_add(input[i]))
}

/// The same rounds one quarter round at a time: for other machines, and to check the
/// SSE2 form against.
#[cfg(any(test, not(all(target_arch = "x86_64", target_feature = "sse2"))))]
fn rounds_scalar(input: &[u32; 16]) -> [u32; 16] {
    let mut x = *input;
    for _ in 0..4 {
        // A column round, then a diagonal round.
        quarter(&mut x, 0, 4, 8, 12);
        quarter(&mut x, 1, 5, 9, 13);
        quarter(&mut x, 2, 6, 10, 14);
        quarter(&mut x, 3, 7, 11, 15);
        quarter(&mut x, 0, 5, 10, 15);
        quarter(&mut x, 1, 6, 11, 12);
        quarter(&mut x, 2, 7, 8, 13);
        quarter(&mut x, 3, 4, 9, 14);
    }
    std::array::from_fn(|i| x[i].wrapping_add(input[i]))
}

#[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
fn rounds(input: &[u32; 16]) -> [u32; 16] {
    rounds_scalar(input)
}

#[cfg(any(test, not(all(target_arch = "x86_64", target_feature = "sse2"))))]
fn quarter(x: &mut [u32; 16], a: usize, b: usize, c: usize, d: usize) {
    x[a] = x[a].wrapping_add(x[b]);
    x[d] = (x[d] ^ x[a]).rotate_left(16);
    x[c] = x[c].wrapping_add(x[d]);
    x[b] = (x[b] ^ x[c]).rotate_left(12);
    x[a] = x[a].wrapping_add(x[b]);
    x[d] = (x[d] ^ x[a]).rotate_left(8);
    x[c] = x[c].wrapping_add(x[d]);
    x[b] = (x[b] ^ x[c]).rotate_left(7);
}

impl Noise {
    /// A source for one seed.
    pub fn new(seed: u64) -> Self {
        let bytes = ChaCha8Rng::seed_from_u64(seed).get_seed();
        let key = std::array::from_fn(|i| u32::from_le_bytes(bytes[4 * i..4 * i + 4].try_into().unwrap()));
        Noise { key }
    }

    /// One ChaCha8 block: the 16 words `ChaCha8Rng` yields at block `block` of `stream`
    /// (a draw reads the start of one block, so one block is computed instead of the
    /// generator's four-block buffer, twice: once per repositioning).
    fn block(&self, stream: u64, block: u64) -> [u32; 16] {
        let mut input = [0u32; 16];
        input[..4].copy_from_slice(&SIGMA);
        input[4..12].copy_from_slice(&self.key);
        input[12..].copy_from_slice(&[
            block as u32,
            (block >> 32) as u32,
            stream as u32,
            (stream >> 32) as u32,
        ]);
        rounds(&input)
    }

    /// `N` uniform draws in [0, 1) for one key.
    pub fn uniforms<const N: usize>(&self, key: DrawKey) -> [f64; N] {
        // stream | robot | channel pick the ChaCha stream; the instant picks the block.
        let stream =
            ((key.stream as u64) << 56) | ((key.robot as u64 & 0xff_ffff) << 32) | key.channel as u64;
        let mut words = [0u32; 16];
        let mut block = key.instant;
        let mut out = [0.0; N];
        for (i, u) in out.iter_mut().enumerate() {
            // Each u64 is two words, low first; more than 8 draws run into the next block.
            if 2 * i % 16 == 0 {
                words = self.block(stream, block);
                block = block.wrapping_add(1);
            }
            let w = 2 * i % 16;
            let r = u64::from(words[w]) | (u64::from(words[w + 1]) << 32);
            // 53 random bits → [0, 1).
            *u = (r >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
        }
        out
    }

    /// Three standard normal draws (Box–Muller over libm) for one key.
    #[cfg(test)]
    pub fn normals3(&self, key: DrawKey) -> [f64; 3] {
        let [a, b, c, _] = self.normals3_and_uniform(key);
        [a, b, c]
    }

    /// Three standard normals and one more uniform in [0, 1) for one key.
    pub fn normals3_and_uniform(&self, key: DrawKey) -> [f64; 4] {
        let [u1, u2, u3, u4, u5] = self.uniforms::<5>(key);
        let r1 = libm::sqrt(-2.0 * libm::log(1.0 - u1));
        let r2 = libm::sqrt(-2.0 * libm::log(1.0 - u3));
        let tau = 2.0 * std::f64::consts::PI;
        let (s2, c2) = crate::controller::angle::sin_cos(tau * u2);
        [r1 * c2, r1 * s2, r2 * libm::cos(tau * u4), u5]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(instant: u64) -> DrawKey {
        DrawKey { stream: Stream::CameraNoise, robot: 2, channel: 1, instant }
    }

    #[test]
    fn draws_depend_only_on_their_key() {
        let n = Noise::new(7);
        let a = n.normals3(key(10));
        let _ = n.normals3(key(11));
        assert_eq!(a, Noise::new(7).normals3(key(10)));
        assert_ne!(a, n.normals3(key(11)));
        assert_ne!(a, Noise::new(8).normals3(key(10)));
        let other_stream = DrawKey { stream: Stream::Network, ..key(10) };
        assert_ne!(n.uniforms::<1>(key(10)), n.uniforms::<1>(other_stream));
    }

    /// The draws as rand_chacha's generator makes them (the implementation before the
    /// single-block one): positioned at the key's stream and block, then read.
    fn reference<const N: usize>(seed: u64, key: DrawKey) -> [f64; N] {
        use rand_core::RngCore;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let stream =
            ((key.stream as u64) << 56) | ((key.robot as u64 & 0xff_ffff) << 32) | key.channel as u64;
        rng.set_stream(stream);
        rng.set_word_pos(key.instant as u128 * 16);
        std::array::from_fn(|_| (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64))
    }

    fn same_as_reference<const N: usize>(seed: u64, key: DrawKey) {
        let ours = Noise::new(seed).uniforms::<N>(key);
        let theirs = reference::<N>(seed, key);
        assert_eq!(ours.map(f64::to_bits), theirs.map(f64::to_bits), "seed {seed}, {key:?}");
    }

    #[test]
    fn draws_are_bit_identical_to_rand_chacha() {
        let streams = [Stream::CameraNoise, Stream::Network, Stream::InitialPose, Stream::Faults];
        // Instants from 0 to past 2^32 blocks (the counter's high word), robots past 2^24
        // (masked), channels and seeds at their extremes.
        let instants = [0, 1, 10_000_000, 65_000_000_000, u32::MAX as u64 + 3, u64::MAX - 1];
        for seed in [0, 1, 7, u64::MAX] {
            for (i, &instant) in instants.iter().enumerate() {
                let stream = streams[i % streams.len()];
                let key = DrawKey {
                    stream,
                    robot: [0, 3, 1 << 25][i % 3],
                    channel: [0, 2, u32::MAX][i % 3],
                    instant,
                };
                same_as_reference::<1>(seed, key);
                same_as_reference::<5>(seed, key);
                same_as_reference::<6>(seed, key);
                same_as_reference::<8>(seed, key);
                // More than one block's worth.
                same_as_reference::<12>(seed, key);
            }
        }
    }

    #[test]
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    fn the_sse2_rounds_are_the_scalar_rounds() {
        // Inputs with every bit pattern class: zeros, ones, a counter, and mixed words.
        let mut x = 0x9e37_79b9_u32;
        for case in 0..200 {
            let input: [u32; 16] = std::array::from_fn(|i| match case {
                0 => 0,
                1 => u32::MAX,
                2 => i as u32,
                _ => {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    x
                }
            });
            assert_eq!(rounds(&input), rounds_scalar(&input), "case {case}");
        }
    }

    #[test]
    fn normals_have_unit_variance() {
        let n = Noise::new(3);
        let (mut s, mut s2) = (0.0, 0.0);
        let count = 20_000;
        for i in 0..count {
            for z in n.normals3(key(i)) {
                s += z;
                s2 += z * z;
            }
        }
        let m = s / (3 * count) as f64;
        let var = s2 / (3 * count) as f64 - m * m;
        assert!(m.abs() < 0.02, "mean {m}");
        assert!((var - 1.0).abs() < 0.03, "variance {var}");
    }
}
