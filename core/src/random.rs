//! A small seeded generator: xoshiro256** (Blackman and Vigna) seeded by SplitMix64.
//! Its integer stream is the same on every platform; Gaussian values use the
//! Box–Muller transform (std's `ln`, `sqrt`, `sin_cos`).

/// xoshiro256** state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Xoshiro256 {
    s: [u64; 4],
    spare: Option<u64>,
}

/// SplitMix64 (Steele, Lea, Flood 2014): advances `x` and returns the next 64 bits.
pub fn splitmix64(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Xoshiro256 {
    /// The generator seeded with `seed` through SplitMix64.
    pub fn seed_from(seed: u64) -> Self {
        let mut x = seed;
        Xoshiro256 {
            s: [splitmix64(&mut x), splitmix64(&mut x), splitmix64(&mut x), splitmix64(&mut x)],
            spare: None,
        }
    }

    /// The generator with state `s` (not all zero), e.g. from a seeding scheme of
    /// the caller's own.
    pub fn from_state(s: [u64; 4]) -> Self {
        Xoshiro256 { s, spare: None }
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in (0, 1): 53 random bits, never 0.
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// A standard normal value (Box–Muller; the second value of each pair is kept).
    pub fn gaussian(&mut self) -> f64 {
        if let Some(bits) = self.spare.take() {
            return f64::from_bits(bits);
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let (sn, cs) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some((r * sn).to_bits());
        r * cs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_stream() {
        // xoshiro256** with state (1, 2, 3, 4): the reference implementation's first outputs.
        let mut g = Xoshiro256 { s: [1, 2, 3, 4], spare: None };
        assert_eq!(g.next_u64(), 11520);
        assert_eq!(g.next_u64(), 0);
        assert_eq!(g.next_u64(), 1509978240);
        assert_eq!(g.next_u64(), 1215971899390074240);
    }

    #[test]
    fn gaussian_moments() {
        let mut g = Xoshiro256::seed_from(42);
        let xs: Vec<f64> = (0..200_000).map(|_| g.gaussian()).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
        let mut again = Xoshiro256::seed_from(42);
        assert_eq!(again.gaussian().to_bits(), xs[0].to_bits());
    }
}
