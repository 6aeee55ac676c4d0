//! Counter-based seeded randomness (DESIGN.md §3). A draw is addressed by
//! (seed, stream, robot, camera, instant) and does not depend on how many other draws
//! happened, so two strategies run on one seed see the same noise for the same
//! (robot, camera, instant): A/B comparisons are paired (common random numbers).

use rand_chacha::ChaCha8Rng;
use rand_core::{RngCore, SeedableRng};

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
    /// The seeded generator every draw starts from (cloned: seeding is the costly part).
    base: ChaCha8Rng,
}

impl Noise {
    /// A source for one seed.
    pub fn new(seed: u64) -> Self {
        Noise { base: ChaCha8Rng::seed_from_u64(seed) }
    }

    fn generator(&self, key: DrawKey) -> ChaCha8Rng {
        let mut rng = self.base.clone();
        // stream | robot | channel pick the ChaCha stream; the instant picks the block.
        let stream_id =
            ((key.stream as u64) << 56) | ((key.robot as u64 & 0xff_ffff) << 32) | key.channel as u64;
        rng.set_stream(stream_id);
        rng.set_word_pos(key.instant as u128 * 16);
        rng
    }

    /// `N` uniform draws in [0, 1) for one key.
    pub fn uniforms<const N: usize>(&self, key: DrawKey) -> [f64; N] {
        let mut rng = self.generator(key);
        let mut out = [0.0; N];
        for u in &mut out {
            // 53 random bits → [0, 1).
            *u = (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
        }
        out
    }

    /// Three standard normal draws (Box–Muller over libm) for one key.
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
