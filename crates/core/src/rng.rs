//! One small seeded random stream per environment, derived from (seed, env index).
//!
//! SplitMix64 (Steele, Lea and Flood, OOPSLA 2014): one u64 of state, passes BigCrush, and any
//! (seed, env) pair gives an independent-looking stream. Never a global RNG: every env owns one,
//! so results do not depend on the number of threads or on the order envs are stepped in.

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// The SplitMix64 finaliser: a bijection of u64 that mixes every input bit into every output.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A SplitMix64 stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EnvRng {
    state: u64,
}

impl EnvRng {
    /// The stream of env `env_index` under `seed`; the same pair always gives the same stream.
    pub fn for_env(seed: u64, env_index: u64) -> Self {
        Self {
            state: mix(seed ^ GOLDEN) ^ mix(env_index.wrapping_add(1).wrapping_mul(GOLDEN)),
        }
    }

    /// The stream of episode `episode` of env `env_index` under `seed`: a simulator that draws
    /// each episode from its own stream gives every episode the same world whatever happened in
    /// the episodes before it (how many random draws their length consumed).
    pub fn for_episode(seed: u64, env_index: u64, episode: u64) -> Self {
        let mut r = Self::for_env(seed, env_index);
        r.state ^= mix(episode.wrapping_add(1).wrapping_mul(0xD1B5_4A32_D192_ED03));
        r
    }

    /// The stream's whole state: [`EnvRng::from_state`] continues the stream from it.
    pub fn state(&self) -> u64 {
        self.state
    }

    /// The stream whose [`EnvRng::state`] was `state`.
    pub fn from_state(state: u64) -> Self {
        Self { state }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        mix(self.state)
    }

    /// Uniform in [-1, 1) with 24 bits of resolution (the dynamics' randomisation draws).
    pub fn symmetric(&mut self) -> f32 {
        let u = (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        2.0 * u - 1.0
    }

    /// Uniform in [0, 1) with 53 bits of resolution.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi) (lo when lo == hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// True with probability `p` (clamped to [0, 1]).
    pub fn bernoulli(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// A standard normal draw (Box-Muller; one of the pair is discarded for simplicity).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.unit(); // in (0, 1]: ln is finite
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// A uniform integer in [0, n) (n >= 1), by rejection so that it has no modulo bias.
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0, "below(0) has no value");
        let zone = u64::MAX - u64::MAX % n;
        loop {
            let v = self.next_u64();
            if v < zone {
                return v % n;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(EnvRng::for_env(7, 3), |r, _| Some(r.next_u64()))
            .collect();
        let b: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(EnvRng::for_env(7, 3), |r, _| Some(r.next_u64()))
            .collect();
        let c: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(EnvRng::for_env(7, 4), |r, _| Some(r.next_u64()))
            .collect();
        let d: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(EnvRng::for_env(8, 3), |r, _| Some(r.next_u64()))
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
        let e0 = EnvRng::for_episode(7, 3, 0).next_u64();
        assert_eq!(e0, EnvRng::for_episode(7, 3, 0).next_u64());
        assert_ne!(e0, EnvRng::for_episode(7, 3, 1).next_u64());
        assert_ne!(e0, EnvRng::for_episode(7, 4, 0).next_u64());
    }

    #[test]
    fn moments_are_right() {
        let mut r = EnvRng::for_env(1, 0);
        let n = 200_000;
        let u: Vec<f64> = (0..n).map(|_| r.unit()).collect();
        let mean = u.iter().sum::<f64>() / n as f64;
        let var = u.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.005 && (var - 1.0 / 12.0).abs() < 0.002);
        assert!(u.iter().all(|&x| (0.0..1.0).contains(&x)));
        let g: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let gm = g.iter().sum::<f64>() / n as f64;
        let gv = g.iter().map(|x| (x - gm).powi(2)).sum::<f64>() / n as f64;
        assert!(gm.abs() < 0.01 && (gv - 1.0).abs() < 0.02);
        let s: Vec<f32> = (0..n).map(|_| r.symmetric()).collect();
        assert!(s.iter().all(|&d| (-1.0..1.0).contains(&d)));
        assert!((s.iter().sum::<f32>() / n as f32).abs() < 0.01);
        let hits = (0..n).filter(|_| r.bernoulli(0.25)).count() as f64 / n as f64;
        assert!((hits - 0.25).abs() < 0.005);
        let mut counts = [0usize; 7];
        for _ in 0..70_000 {
            counts[r.below(7) as usize] += 1;
        }
        assert!(
            counts.iter().all(|&c| (9_400..10_600).contains(&c)),
            "{counts:?}"
        );
    }
}
