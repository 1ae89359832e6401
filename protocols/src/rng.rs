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
}

impl Purpose {
    fn stream(self) -> u64 {
        match self {
            Self::Order(i) => u64::from(i) << 1,
            Self::AssignmentBlock(b) => (u64::from(b) << 1) | 1,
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
