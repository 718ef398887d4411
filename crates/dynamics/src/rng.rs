//! One small seeded generator per env (SplitMix64), derived from (seed, env index).
//!
//! SplitMix64 (Steele, Lea and Flood, OOPSLA 2014) passes BigCrush and needs one u64 of state.
//! It is used only to draw per-env parameters, never in the step.

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// The SplitMix64 finaliser: a bijection of u64 that mixes every input bit into every output bit.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A SplitMix64 stream.
#[derive(Debug, Clone)]
pub struct EnvRng {
    state: u64,
}

impl EnvRng {
    /// The stream of env `env_index` under `seed`: streams of different envs (or seeds) start at
    /// unrelated points, and the same pair always gives the same stream.
    pub fn for_env(seed: u64, env_index: u64) -> Self {
        Self {
            state: mix(seed ^ GOLDEN) ^ mix(env_index.wrapping_add(1).wrapping_mul(GOLDEN)),
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        mix(self.state)
    }

    /// A uniform draw in [-1, 1) with 24 bits of resolution.
    pub fn symmetric(&mut self) -> f32 {
        let u = (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        2.0 * u - 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_seeded_and_distinct() {
        let a: Vec<u64> = (0..4).map(|_| EnvRng::for_env(7, 3).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let mut x = EnvRng::for_env(7, 3);
        let mut y = EnvRng::for_env(7, 4);
        let mut z = EnvRng::for_env(8, 3);
        let (xs, ys, zs): (Vec<u64>, Vec<u64>, Vec<u64>) = (0..8)
            .map(|_| (x.next_u64(), y.next_u64(), z.next_u64()))
            .fold((vec![], vec![], vec![]), |mut acc, (a, b, c)| {
                acc.0.push(a);
                acc.1.push(b);
                acc.2.push(c);
                acc
            });
        assert_ne!(xs, ys);
        assert_ne!(xs, zs);
    }

    #[test]
    fn symmetric_draws_cover_the_interval() {
        let mut r = EnvRng::for_env(0, 0);
        let draws: Vec<f32> = (0..20_000).map(|_| r.symmetric()).collect();
        assert!(draws.iter().all(|&d| (-1.0..1.0).contains(&d)));
        let mean = draws.iter().sum::<f32>() / draws.len() as f32;
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!(draws.iter().any(|&d| d < -0.99) && draws.iter().any(|&d| d > 0.99));
    }
}
