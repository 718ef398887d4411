//! The paper's reward (Section III-B): dense terms weighted and summed, plus a terminal term.
//!
//! The paper gives the forms but not the constants; each default below says why it was chosen.
//! They are a starting point for training and live in one struct so that a run's
//! configuration records them.

use crate::error::{SimError, invalid};

/// Constants of the reward. Distances in m, speeds in m/s, angles in rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardConfig {
    /// L_s: distance beyond which a beam is not penalised. 3 m is 0.75 s of flight at the
    /// 4 m/s top training speed, the horizon a velocity command can still react within.
    pub safety_range: f32,
    /// k: steepness of the tanh transition.
    pub safety_steepness: f32,
    /// c: where the transition is centred, as a fraction of L_s (0.25: log p_beam = 0 at
    /// 0.75 m, about twice the 0.3 m vehicle radius plus a margin).
    pub safety_center: f32,
    /// q of the quantile over beams: 0.1 takes a near beam but not the single nearest, which
    /// range noise and dropout make unreliable (the paper's stated reason for Q_q).
    pub safety_quantile: f32,
    /// k_v1, k_v2: the speed band [k_v1 v_des, k_v2 v_des] (0.8, 1.2: +-20 %).
    pub speed_band: (f32, f32),
    /// sigma of the Gaussian bonus inside the band, m/s.
    pub speed_sigma: f32,
    /// [z_min, z_max]: the height corridor (above the ground effect, below the 3 m minimum
    /// prism height so that flying over the forest is not a shortcut).
    pub height_corridor: (f32, f32),
    /// alpha_max: roll and pitch beyond it are penalised (35 deg, well inside the
    /// controller's tilt limit).
    pub attitude_limit: f32,
    /// w_i of (static safety, velocity, height, attitude): 0.1 each. What makes a collision
    /// costly is the discounted future it forfeits: flying at v_des earns about
    /// w (v_des + 1.7) per step, so with gamma 0.995 a crash forfeits about 200 such steps plus
    /// r_collision, against w 50 (0.8 v_des)^2 for a 0.5 s stop. 0.1 keeps the terminal
    /// rewards worth about a second of good flight; at 0.01 (tried) the shaping toward the goal
    /// drowned under the terminal events and a run flew nowhere after 1 M steps.
    pub weights: [f32; 4],
    /// r_goal, r_collision, r_limit: terminal rewards.
    pub goal: f32,
    pub collision: f32,
    pub limit: f32,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            safety_range: 3.0,
            safety_steepness: 5.0,
            safety_center: 0.25,
            safety_quantile: 0.1,
            speed_band: (0.8, 1.2),
            speed_sigma: 0.5,
            height_corridor: (0.5, 3.0),
            attitude_limit: 35f32.to_radians(),
            weights: [0.1, 0.1, 0.1, 0.1],
            goal: 20.0,
            collision: -20.0,
            limit: -10.0,
        }
    }
}

impl RewardConfig {
    /// Check every field; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        let (k1, k2) = self.speed_band;
        let (zmin, zmax) = self.height_corridor;
        let rules = [
            ("safety_range > 0", self.safety_range > 0.0),
            ("safety_steepness > 0", self.safety_steepness > 0.0),
            (
                "0 <= safety_center < 1",
                (0.0..1.0).contains(&self.safety_center),
            ),
            (
                "0 <= safety_quantile <= 1",
                (0.0..=1.0).contains(&self.safety_quantile),
            ),
            ("0 < k_v1 < 1 < k_v2", 0.0 < k1 && k1 < 1.0 && 1.0 < k2),
            ("speed_sigma > 0", self.speed_sigma > 0.0),
            ("z_min < z_max", zmin < zmax),
            ("attitude_limit > 0", self.attitude_limit > 0.0),
            (
                "finite weights and terminal rewards",
                self.weights
                    .iter()
                    .chain([&self.goal, &self.collision, &self.limit])
                    .all(|v| v.is_finite()),
            ),
        ];
        match rules.iter().find(|(_, ok)| !ok) {
            Some((rule, _)) => invalid(format!("reward: {rule} is violated")),
            None => Ok(()),
        }
    }
}

/// Names of the reward terms a batch reports per env, in the order of
/// [`RewardTerms::reported`].
pub const REWARD_TERM_NAMES: [&str; 5] = [
    "static_safety",
    "velocity",
    "height",
    "attitude",
    "terminal",
];
/// Number of reward terms reported per env.
pub const REWARD_TERMS: usize = REWARD_TERM_NAMES.len();

/// Each term of one step's reward, for `info` and for tests.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RewardTerms {
    pub static_safety: f32,
    pub velocity: f32,
    pub height: f32,
    pub attitude: f32,
    pub terminal: f32,
    /// sum_i w_i r_i + r_T.
    pub total: f32,
}

impl RewardTerms {
    /// The terms named by [`REWARD_TERM_NAMES`], in that order (the total is left out).
    pub fn reported(&self) -> [f32; REWARD_TERMS] {
        [
            self.static_safety,
            self.velocity,
            self.height,
            self.attitude,
            self.terminal,
        ]
    }
}

/// The q-quantile of `values` with linear interpolation between order statistics (numpy's
/// default rule); reorders `values`. NaN for an empty slice.
pub fn quantile(values: &mut [f32], q: f32) -> f32 {
    if values.is_empty() {
        return f32::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (values.len() - 1) as f32;
    let lo = pos.floor() as usize;
    let frac = pos - lo as f32;
    let (_, &mut below, upper) = values.select_nth_unstable_by(lo, f32::total_cmp);
    if frac == 0.0 || upper.is_empty() {
        return below;
    }
    let above = upper.iter().copied().fold(f32::INFINITY, f32::min);
    below + frac * (above - below)
}

/// r_static = Q_q(log p_beam), p_beam = tanh(k (min(d, L_s) / L_s - c)) + 1, over the beams'
/// obstacle distances `distances` (m; inf for no return; reordered in place).
pub fn static_safety(distances: &mut [f32], cfg: &RewardConfig) -> f32 {
    let l = cfg.safety_range;
    for d in distances.iter_mut() {
        // A NaN distance counts as no return: it must not poison the quantile.
        let clipped = if d.is_nan() { l } else { d.min(l) };
        *d = ((cfg.safety_steepness * (clipped / l - cfg.safety_center)).tanh() + 1.0).ln();
    }
    quantile(distances, cfg.safety_quantile)
}

/// r_velocity = v . g_hat - max(0, v - k_v2 v_des)^2 - max(0, k_v1 v_des - v)^2 plus
/// 1[k_v1 v_des <= v <= k_v2 v_des] exp(-(v - v_des)^2 / (2 sigma^2)).
///
/// `velocity` and `goal_direction` in the same frame; `goal_direction` unit (or zero at the goal).
pub fn velocity_reward(
    velocity: [f32; 3],
    goal_direction: [f32; 3],
    v_des: f32,
    cfg: &RewardConfig,
) -> f32 {
    let along: f32 = velocity
        .iter()
        .zip(goal_direction)
        .map(|(v, g)| v * g)
        .sum();
    let speed = velocity.iter().map(|v| v * v).sum::<f32>().sqrt();
    let (lo, hi) = (cfg.speed_band.0 * v_des, cfg.speed_band.1 * v_des);
    let over = (speed - hi).max(0.0);
    let under = (lo - speed).max(0.0);
    let in_band = if (lo..=hi).contains(&speed) {
        (-(speed - v_des).powi(2) / (2.0 * cfg.speed_sigma * cfg.speed_sigma)).exp()
    } else {
        0.0
    };
    along - over * over - under * under + in_band
}

/// r_height = -max(0, z - z_max)^2 - max(0, z_min - z)^2.
pub fn height_penalty(z: f32, cfg: &RewardConfig) -> f32 {
    let (zmin, zmax) = cfg.height_corridor;
    -(z - zmax).max(0.0).powi(2) - (zmin - z).max(0.0).powi(2)
}

/// r_attitude = -max(0, |pitch| - alpha_max)^2 - max(0, |roll| - alpha_max)^2.
pub fn attitude_penalty(roll: f32, pitch: f32, cfg: &RewardConfig) -> f32 {
    let a = cfg.attitude_limit;
    -(pitch.abs() - a).max(0.0).powi(2) - (roll.abs() - a).max(0.0).powi(2)
}

/// Roll and pitch (rad, ZYX Euler angles) of a unit quaternion (w, x, y, z), world-from-body:
/// what the attitude penalty reads.
pub fn roll_pitch(q: [f32; 4]) -> (f32, f32) {
    asyncnav_core::geometry::roll_pitch(q)
}

/// How an episode ended, for the terminal reward; the discriminant is the code the batch
/// reports per env (0 while the episode runs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Outcome {
    Running = 0,
    Goal = 1,
    Collision = 2,
    /// Left the flight area or the height limits.
    Limit = 3,
    /// The time limit (truncation: no terminal reward).
    Timeout = 4,
}

impl Outcome {
    /// The ways an episode ends, in code order.
    pub const ENDINGS: [Outcome; 4] = [
        Outcome::Goal,
        Outcome::Collision,
        Outcome::Limit,
        Outcome::Timeout,
    ];

    /// The code reported for this outcome (`Outputs::outcome`).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// Lower-case name: "running", "goal", "collision", "limit" or "timeout".
    pub const fn name(self) -> &'static str {
        match self {
            Outcome::Running => "running",
            Outcome::Goal => "goal",
            Outcome::Collision => "collision",
            Outcome::Limit => "limit",
            Outcome::Timeout => "timeout",
        }
    }
}

/// The weighted sum of the dense terms plus the terminal reward of `outcome`.
pub fn combine(dense: [f32; 4], outcome: Outcome, cfg: &RewardConfig) -> RewardTerms {
    let terminal = match outcome {
        Outcome::Goal => cfg.goal,
        Outcome::Collision => cfg.collision,
        Outcome::Limit => cfg.limit,
        Outcome::Running | Outcome::Timeout => 0.0,
    };
    let weighted: f32 = dense.iter().zip(cfg.weights).map(|(r, w)| r * w).sum();
    RewardTerms {
        static_safety: dense[0],
        velocity: dense[1],
        height: dense[2],
        attitude: dense[3],
        terminal,
        total: weighted + terminal,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted_quantile(v: &[f32], q: f32) -> f32 {
        let mut s = v.to_vec();
        s.sort_by(f32::total_cmp);
        let pos = q * (s.len() - 1) as f32;
        let lo = pos.floor() as usize;
        let hi = (lo + 1).min(s.len() - 1);
        s[lo] + (pos - lo as f32) * (s[hi] - s[lo])
    }

    #[test]
    fn quantile_matches_sorting() {
        let mut rng = asyncnav_core::EnvRng::for_env(0, 0);
        for n in [1usize, 2, 3, 10, 108, 1000] {
            let v: Vec<f32> = (0..n).map(|_| rng.uniform(-5.0, 5.0) as f32).collect();
            for q in [0.0, 0.1, 0.5, 0.93, 1.0] {
                let mut w = v.clone();
                assert!(
                    (quantile(&mut w, q) - sorted_quantile(&v, q)).abs() < 1e-5,
                    "n={n} q={q}"
                );
            }
        }
        assert!(quantile(&mut [], 0.5).is_nan());
    }

    #[test]
    fn safety_is_highest_in_the_clear_and_falls_near_obstacles() {
        let cfg = RewardConfig::default();
        let clear = static_safety(&mut [f32::INFINITY; 36], &cfg);
        let expected = ((cfg.safety_steepness * (1.0 - cfg.safety_center)).tanh() + 1.0).ln();
        assert!((clear - expected).abs() < 1e-6);
        // log p_beam crosses zero at d = c L_s.
        let at_center = static_safety(&mut [cfg.safety_center * cfg.safety_range; 36], &cfg);
        assert!(at_center.abs() < 1e-6);
        let mut near = [f32::INFINITY; 36];
        near[..6].fill(0.4);
        assert!(static_safety(&mut near, &cfg) < at_center);
        // One close beam (noise) does not move the 10 % quantile of 36 beams.
        let mut one = [f32::INFINITY; 36];
        one[0] = 0.1;
        assert!((static_safety(&mut one, &cfg) - clear).abs() < 1e-6);
        let mut nan = [f32::NAN; 4];
        assert!((static_safety(&mut nan, &cfg) - clear).abs() < 1e-6);
    }

    #[test]
    fn velocity_reward_follows_its_formula() {
        let cfg = RewardConfig::default();
        let g = [1.0, 0.0, 0.0];
        // At v_des along the goal: v + the full Gaussian bonus.
        assert!((velocity_reward([2.5, 0.0, 0.0], g, 2.5, &cfg) - 3.5).abs() < 1e-6);
        // Too fast: 4 m/s at v_des 2.5 is 1 m/s over 3.0.
        assert!((velocity_reward([4.0, 0.0, 0.0], g, 2.5, &cfg) - (4.0 - 1.0)).abs() < 1e-6);
        // Too slow: 1 m/s is 1 m/s under 2.0.
        assert!((velocity_reward([1.0, 0.0, 0.0], g, 2.5, &cfg) - (1.0 - 1.0)).abs() < 1e-6);
        // Sideways at v_des: no progress term, full bonus.
        assert!((velocity_reward([0.0, 2.5, 0.0], g, 2.5, &cfg) - 1.0).abs() < 1e-6);
        // Inside the band off v_des: the Gaussian.
        let r = velocity_reward([2.9, 0.0, 0.0], g, 2.5, &cfg);
        assert!((r - (2.9 + (-0.16f32 / 0.5).exp())).abs() < 1e-5);
    }

    #[test]
    fn height_and_attitude_penalties() {
        let cfg = RewardConfig::default();
        assert_eq!(height_penalty(1.5, &cfg), 0.0);
        assert!((height_penalty(4.0, &cfg) + 1.0).abs() < 1e-6);
        assert!((height_penalty(0.0, &cfg) + 0.25).abs() < 1e-6);
        assert_eq!(attitude_penalty(0.3, -0.3, &cfg), 0.0);
        let a = cfg.attitude_limit;
        assert!((attitude_penalty(a + 0.2, -(a + 0.1), &cfg) + 0.05).abs() < 1e-6);
    }

    #[test]
    fn roll_pitch_of_known_rotations() {
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let (r, p) = roll_pitch([1.0, 0.0, 0.0, 0.0]);
        assert!(r.abs() < 1e-7 && p.abs() < 1e-7);
        let (r, p) = roll_pitch([h, h, 0.0, 0.0]); // 90 deg about x
        assert!((r - std::f32::consts::FRAC_PI_2).abs() < 1e-5 && p.abs() < 1e-5);
        let (c, s) = (0.2f32.cos(), 0.2f32.sin()); // 0.4 rad about y
        let (r, p) = roll_pitch([c, 0.0, s, 0.0]);
        assert!(r.abs() < 1e-6 && (p - 0.4).abs() < 1e-5);
    }

    #[test]
    fn combine_weights_and_terminals() {
        let cfg = RewardConfig {
            weights: [2.0, 1.0, 0.5, 1.0],
            ..Default::default()
        };
        let t = combine([1.0, 2.0, -2.0, -1.0], Outcome::Collision, &cfg);
        assert!((t.total - (2.0 + 2.0 - 1.0 - 1.0 - 20.0)).abs() < 1e-6);
        assert_eq!(combine([0.0; 4], Outcome::Timeout, &cfg).terminal, 0.0);
        assert_eq!(combine([0.0; 4], Outcome::Goal, &cfg).terminal, 20.0);
        assert!(RewardConfig::default().validate().is_ok());
        assert!(
            RewardConfig {
                speed_band: (1.1, 1.2),
                ..Default::default()
            }
            .validate()
            .is_err()
        );
    }
}
