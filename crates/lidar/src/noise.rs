//! Range noise and dropout from a counter-based generator: the draw of ray k of frame j of env e
//! is a hash of (seed, e, j, k), so a scan is reproducible whatever order or subset of rays is
//! cast (the image path casts only the rays in view), and parallel envs share no state. This is
//! one seeded stream per env derived from (seed, env index), made stateless.

/// SplitMix64's finaliser: a bijective 64-bit mix.
#[inline(always)]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The key of one (seed, env, frame): every ray's draws derive from it.
pub fn frame_key(seed: u64, env: u64, frame: i64) -> u64 {
    mix(mix(mix(seed ^ 0x9e37_79b9_7f4a_7c15).wrapping_add(env)).wrapping_add(frame as u64))
}

/// Two uniforms in (0, 1) for ray `k` under `key`.
#[inline(always)]
fn uniforms(key: u64, k: u64) -> (f64, f64) {
    let a = mix(key.wrapping_add(k.wrapping_mul(0x9e37_79b9_7f4a_7c15)));
    let b = mix(a ^ 0xd1b5_4a32_d192_ed03);
    let to01 = |v: u64| ((v >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64);
    (to01(a), to01(b))
}

/// How returns are corrupted: Gaussian range noise and independent dropout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// Standard deviation of the additive range noise (metres).
    pub range_std: f32,
    /// Probability that a return is lost.
    pub dropout: f32,
}

impl NoiseModel {
    pub fn is_off(&self) -> bool {
        self.range_std == 0.0 && self.dropout == 0.0
    }

    /// The range `r` of ray `k` (finite: a return) after noise and dropout: +inf if dropped.
    #[inline]
    pub fn apply(&self, key: u64, k: u64, r: f32) -> f32 {
        let (u1, u2) = uniforms(key, k);
        if f64::from(self.dropout) > u1 {
            return f32::INFINITY;
        }
        if self.range_std == 0.0 {
            return r;
        }
        // Box-Muller with a fresh pair: u1 was used only to decide the dropout, so rescale the
        // part of it above the dropout threshold back to (0, 1).
        let p = f64::from(self.dropout);
        let v1 = ((u1 - p) / (1.0 - p)).clamp(f64::MIN_POSITIVE, 1.0);
        let gauss = (-2.0 * v1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        (f64::from(r) + f64::from(self.range_std) * gauss) as f32
    }
}
