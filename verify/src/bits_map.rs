//! Hash maps keyed by floats' bits (boxes of s, points, boxes of states): the
//! branch-and-bound memos look a key up for every box they meet.
//!
//! The standard `HashMap` hashes with SipHash, which resists keys chosen to collide;
//! here the keys come from bisections of the user's ranges, and a collision costs
//! time, never a result. [`BitsHasher`] is a multiplicative hash, a few cycles a word.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A hash map with [`BitsHasher`].
pub(crate) type BitsMap<K, V> = HashMap<K, V, BuildHasherDefault<BitsHasher>>;

/// Mixes each word in by a rotation and a multiplication by 2⁶⁴/φ (Fibonacci hashing).
#[derive(Default)]
pub(crate) struct BitsHasher(u64);

impl Hasher for BitsHasher {
    fn finish(&self) -> u64 {
        // The high bits are the mixed ones; hashbrown takes its groups from the top
        // seven and its buckets from the bottom, so fold them down.
        self.0 ^ (self.0 >> 32)
    }
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.write_u64(u64::from_le_bytes(word));
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(29) ^ x).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn write_usize(&mut self, x: usize) {
        self.write_u64(x as u64);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::hash::{BuildHasher, Hash};

    fn hash<T: Hash>(x: &T) -> u64 {
        BuildHasherDefault::<BitsHasher>::default().hash_one(x)
    }

    #[test]
    fn the_boxes_of_a_bisection_spread_over_the_buckets() {
        // The 4,096 leaves of [0, 270] bisected 12 times, as (lo, hi) bits: their
        // hashes' low 12 bits (the buckets of a table of 4,096) should be nearly all
        // distinct, as for a random function (≈ 63 % of the 4,096 values).
        let w = 270.0 / 4096.0;
        let keys: Vec<(u64, u64)> =
            (0..4096).map(|i| ((i as f64 * w).to_bits(), ((i + 1) as f64 * w).to_bits())).collect();
        let mut buckets: Vec<u64> = keys.iter().map(|k| hash(k) & 4095).collect();
        buckets.sort_unstable();
        buckets.dedup();
        assert!(buckets.len() > 2400, "{} buckets", buckets.len());
        let mut tops: Vec<u64> = keys.iter().map(|k| hash(k) >> 57).collect();
        tops.sort_unstable();
        tops.dedup();
        assert_eq!(tops.len(), 128);
    }

    #[test]
    fn a_map_finds_what_it_holds() {
        let mut m: BitsMap<(usize, u64, u64), u32> = BitsMap::default();
        for i in 0..1000u32 {
            m.insert((i as usize % 7, f64::from(i).to_bits(), f64::from(i + 1).to_bits()), i);
        }
        for i in 0..1000u32 {
            assert_eq!(
                m.get(&(i as usize % 7, f64::from(i).to_bits(), f64::from(i + 1).to_bits())),
                Some(&i)
            );
        }
        assert_eq!(m.len(), 1000);
    }
}
