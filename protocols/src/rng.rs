//! The random streams behind every schedule: portable, named, derived from the study seed.
//!
//! Generator: ChaCha20 (`rand_chacha::ChaCha20Rng`), whose output for a key and stream is fixed
//! by the cipher's definition. The key is SHA-256 of a domain tag, the study id and the seed, so
//! two studies with the same seed do not share orders. Each participant's order and each
//! assignment block use their own ChaCha stream, so any one can be regenerated alone.
//!
//! Integer draws and shuffles are written here rather than taken from `rand`'s `gen_range` /
//! `shuffle`, because `rand` reserves the right to change those algorithms between versions,
//! and a pinned schedule must not change when a dependency is upgraded.

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha20Rng;
use sha2::{Digest, Sha256};

/// Name of the generator, recorded in every schedule.
pub const GENERATOR: &str = "chacha20";
/// Version of the derivation and sampling algorithms below; bump on any change to them.
pub const ALGORITHM_VERSION: u32 = 1;

const DOMAIN: &[u8] = b"mien/schedule/v1";

/// Which purpose a stream serves; part of the stream number so purposes never collide.
#[derive(Debug, Clone, Copy)]
pub enum Purpose {
    /// The trial order of participant `index`.
    Order(u32),
    /// The condition order inside assignment block `index`.
    AssignmentBlock(u32),
    /// The on-screen order of shuffled choice options for participant `index`.
    OptionOrder(u32),
    /// Which member of each randomly positioned pair participant `index` sees in place `a`.
    PairPositions(u32),
    /// The participants a report's bootstrap resamples, for its analysis `index`.
    Bootstrap(u32),
}

impl Purpose {
    fn stream(self) -> u64 {
        match self {
            Self::Order(i) => u64::from(i) << 1,
            Self::AssignmentBlock(b) => (u64::from(b) << 1) | 1,
            // Orders and blocks use stream numbers below 2^33; this range is disjoint.
            Self::OptionOrder(i) => (1 << 62) | u64::from(i),
            Self::PairPositions(i) => (1 << 62) | (1 << 61) | u64::from(i),
            Self::Bootstrap(i) => (1 << 61) | u64::from(i),
        }
    }
}

/// The ChaCha20 key for a study: SHA-256(domain ‖ 0 ‖ study id ‖ 0 ‖ seed as little-endian u64).
pub fn study_key(study_id: &str, seed: u64) -> [u8; 32] {
    let mut hasher = Sha256::new();
    hasher.update(DOMAIN);
    hasher.update([0]);
    hasher.update(study_id.as_bytes());
    hasher.update([0]);
    hasher.update(seed.to_le_bytes());
    hasher.finalize().into()
}

/// The seed of simulated study `replicate` at sample size `sample_size` of a power analysis
/// with `seed`: the first 8 bytes (little-endian) of SHA-256("mien/power/v1" ‖ 0 ‖ seed ‖
/// sample size ‖ replicate, each little-endian). Each simulated study is then run as
/// `study-app simulate --seed` would run it with that seed, so any one can be regenerated
/// alone, in any order, on any number of threads.
pub fn power_replicate_seed(seed: u64, sample_size: u32, replicate: u32) -> u64 {
    let mut hasher = Sha256::new();
    hasher.update(b"mien/power/v1");
    hasher.update([0]);
    hasher.update(seed.to_le_bytes());
    hasher.update(sample_size.to_le_bytes());
    hasher.update(replicate.to_le_bytes());
    let digest: [u8; 32] = hasher.finalize().into();
    let mut first = [0u8; 8];
    first.copy_from_slice(&digest[..8]);
    u64::from_le_bytes(first)
}

/// A stream of random numbers for one purpose within one study.
#[derive(Debug)]
pub struct Stream {
    rng: ChaCha20Rng,
}

impl Stream {
    pub fn new(study_id: &str, seed: u64, purpose: Purpose) -> Self {
        let mut rng = ChaCha20Rng::from_seed(study_key(study_id, seed));
        rng.set_stream(purpose.stream());
        Self { rng }
    }

    /// The stream of simulated participant `index` (`study-app simulate`): ChaCha20 keyed by
    /// the 32 bytes that rand_core 0.9's `seed_from_u64` makes from `seed ⊕ index·2³² ⊕
    /// "SIMU"` (PCG32 output, written out here). Kept from the first simulator so that its
    /// simulated studies reproduce byte for byte.
    pub fn simulated_participant(seed: u64, index: u32) -> Self {
        let mut state = seed ^ (u64::from(index) << 32) ^ 0x5349_4d55;
        let mut key = [0u8; 32];
        for chunk in key.chunks_exact_mut(4) {
            const MUL: u64 = 6_364_136_223_846_793_005;
            const INC: u64 = 11_634_580_027_462_260_723;
            state = state.wrapping_mul(MUL).wrapping_add(INC);
            let xorshifted = (((state >> 18) ^ state) >> 27) as u32;
            let rotated = xorshifted.rotate_right((state >> 59) as u32);
            chunk.copy_from_slice(&rotated.to_le_bytes());
        }
        Self {
            rng: ChaCha20Rng::from_seed(key),
        }
    }

    /// Uniform in `[0, 1)` with 53 random bits: the top 53 bits of a 64-bit word × 2⁻⁵³.
    pub fn unit(&mut self) -> f64 {
        (self.rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[low, high)`: 52 random bits as a float in `[1, 2)`, minus 1, times
    /// `high − low`, plus `low` (one word; rand 0.9's `UniformFloat::sample_single`).
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        let one_to_two = f64::from_bits((self.rng.next_u64() >> 12) | 0x3ff0_0000_0000_0000);
        (one_to_two - 1.0) * (high - low) + low
    }

    /// Normal with mean 0 and standard deviation `sd`, by Box–Muller on two [`Stream::unit`]
    /// draws (the cosine branch; the sine is not kept, so each call takes two words).
    pub fn normal(&mut self, sd: f64) -> f64 {
        let u1 = 1.0 - self.unit(); // (0, 1]: ln is finite
        let u2 = self.unit();
        sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// An index in `0..count` (`0 < count ≤ 2³²`) by widening multiplication of a 32-bit word
    /// with one correction word when the low half falls in the biased zone (Canon's method, as
    /// rand 0.9's `random_range` for `usize`). Used by simulated participants; schedules use
    /// the exactly unbiased [`Stream::below`].
    pub fn pick(&mut self, count: usize) -> usize {
        let range = u32::try_from(count.max(1)).unwrap_or(u32::MAX);
        let product = u64::from(self.rng.next_u32()) * u64::from(range);
        let (mut high, low) = ((product >> 32) as u32, product as u32);
        if low > range.wrapping_neg() {
            let correction = ((u64::from(self.rng.next_u32()) * u64::from(range)) >> 32) as u32;
            high += u32::from(low.checked_add(correction).is_none());
        }
        high as usize
    }

    /// Uniform integer in `0..bound` (`bound > 0`), by rejection sampling of 64-bit words:
    /// words at or above the largest multiple of `bound` are redrawn, so there is no modulo
    /// bias.
    pub fn below(&mut self, bound: usize) -> usize {
        let bound = bound.max(1) as u64;
        let zone = u64::MAX - (u64::MAX % bound);
        loop {
            let word = self.rng.next_u64();
            if word < zone {
                // The result is < bound, which came from a usize.
                return (word % bound) as usize;
            }
        }
    }

    /// Fisher–Yates shuffle (Durstenfeld's in-place form, from the back).
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.below(i + 1);
            items.swap(i, j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_by_purpose_study_and_seed() {
        let first = |id: &str, seed, purpose| Stream::new(id, seed, purpose).rng.next_u64();
        let base = first("miencap", 7, Purpose::Order(0));
        assert_eq!(base, first("miencap", 7, Purpose::Order(0)));
        assert_ne!(base, first("miencap", 7, Purpose::Order(1)));
        assert_ne!(base, first("miencap", 7, Purpose::AssignmentBlock(0)));
        assert_ne!(base, first("miencap", 8, Purpose::Order(0)));
        assert_ne!(base, first("other", 7, Purpose::Order(0)));
    }

    /// The hand-written draws equal rand 0.9's for the same generator state (rand is a
    /// dev-dependency here only for this comparison).
    #[test]
    fn simulation_draws_equal_the_rand_algorithms_they_replace() {
        use rand::Rng;
        for (seed, index) in [(20240501, 0), (7, 3), (u64::MAX, 23)] {
            let mut ours = Stream::simulated_participant(seed, index);
            let mut theirs =
                ChaCha20Rng::seed_from_u64(seed ^ (u64::from(index) << 32) ^ 0x5349_4d55);
            for n in 1..200usize {
                assert_eq!(ours.unit().to_bits(), theirs.random::<f64>().to_bits());
                assert_eq!(
                    ours.uniform(-1.5, 1.5).to_bits(),
                    theirs.random_range(-1.5..1.5_f64).to_bits()
                );
                assert_eq!(ours.pick(n), theirs.random_range(0..n));
                assert_eq!(ours.pick(7), theirs.random_range(0..7usize));
            }
        }
    }

    #[test]
    fn normal_draws_have_the_asked_spread() {
        let mut stream = Stream::new("t", 2, Purpose::OptionOrder(0));
        let draws: Vec<f64> = (0..20_000).map(|_| stream.normal(2.0)).collect();
        let mean = draws.iter().sum::<f64>() / draws.len() as f64;
        let sd =
            (draws.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / draws.len() as f64).sqrt();
        // Standard errors: 2/sqrt(20000) = 0.014 for the mean, about 0.01 for the SD.
        assert!(mean.abs() < 0.07 && (sd - 2.0).abs() < 0.05, "{mean} {sd}");
    }

    #[test]
    fn below_is_in_range_and_roughly_uniform() {
        let mut stream = Stream::new("t", 1, Purpose::Order(0));
        let mut counts = [0usize; 7];
        for _ in 0..70_000 {
            counts[stream.below(7)] += 1;
        }
        // Each bin expects 10,000; 5 standard deviations is about ±470.
        assert!(
            counts.iter().all(|&c| (9_500..10_500).contains(&c)),
            "{counts:?}"
        );
    }
}
