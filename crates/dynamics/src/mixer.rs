//! Control allocation for the + layout: collective thrust and body torques to four rotor thrusts,
//! under the rotor thrust limits [0, t_max], with priority on roll/pitch and thrust over yaw (roll
//! and pitch may move the collective thrust when that is the only way to produce them).
//!
//! With l the arm and c = k_m / k_f, the layout of [`crate::QuadrotorParams`] gives
//! f = sum T_i, tau_x = l (T1 - T3), tau_y = l (T2 - T0), tau_z = c (T0 - T1 + T2 - T3).
//! Allocation, branch-free so that it vectorises:
//! 1. base = f / 4 clamped to the limits;
//! 2. the roll/pitch differentials d = (-tau_y, tau_x, tau_y, -tau_x) / (2 l) are scaled down
//!    (keeping their direction) until their spread fits in [0, t_max], and base is moved the least
//!    that fits them;
//! 3. the yaw differential tau_z / (4 c) (signs +, -, +, -) is clipped to the headroom left.

use crate::simd::{F, Isa};

/// The nominal geometry the allocation assumes.
#[derive(Debug, Clone, Copy)]
pub(crate) struct MixerGeometry {
    pub arm_length: f32,
    /// k_m / k_f, m.
    pub yaw_ratio: f32,
    /// Largest rotor thrust, N.
    pub max_thrust: f32,
}

/// Rotor thrusts (N) producing collective `f` (N) and body torques `tau` (N m) as closely as the
/// limits allow, for every lane.
#[inline(always)]
pub(crate) fn allocate<I: Isa>(f: F<I>, tau: [F<I>; 3], g: &MixerGeometry) -> [F<I>; 4] {
    let isa = f.isa();
    let zero = F::splat(isa, 0.0);
    let t_max = F::splat(isa, g.max_thrust);
    let half_inv_arm = 0.5 / g.arm_length;
    let dx = tau[0] * half_inv_arm;
    let dy = tau[1] * half_inv_arm;
    let spread = dx.abs().max(dy.abs());
    let fit =
        (spread.max(F::splat(isa, 1e-12)).recip() * (0.5 * g.max_thrust)).min(F::splat(isa, 1.0));
    let (dx, dy) = (dx * fit, dy * fit);
    let a = spread * fit;
    let base = (f * 0.25).clamp(a, t_max - a);
    let t = [base - dy, base + dx, base + dy, base - dx];
    let up = (t_max - t[0])
        .min(t_max - t[2])
        .min(t[1])
        .min(t[3])
        .max(zero);
    let down = t[0].min(t[2]).min(t_max - t[1]).min(t_max - t[3]).max(zero);
    let y = (tau[2] * (0.25 / g.yaw_ratio)).clamp(-down, up);
    [
        (t[0] + y).clamp(zero, t_max),
        (t[1] - y).clamp(zero, t_max),
        (t[2] + y).clamp(zero, t_max),
        (t[3] - y).clamp(zero, t_max),
    ]
}

/// One lane of [`allocate`], for tests.
#[cfg(test)]
fn allocate_one(f: f32, tau: [f32; 3], g: &MixerGeometry) -> [f32; 4] {
    let isa = crate::simd::Scalar;
    allocate(F::splat(isa, f), tau.map(|t| F::splat(isa, t)), g).map(|x| x.lanes()[0])
}

/// The wrench of rotor thrusts `t` under geometry `g`: (f, tau_x, tau_y, tau_z).
#[cfg(test)]
pub(crate) fn wrench(t: [f32; 4], g: &MixerGeometry) -> [f32; 4] {
    let l = g.arm_length;
    [
        t.iter().sum(),
        l * (t[1] - t[3]),
        l * (t[2] - t[0]),
        g.yaw_ratio * (t[0] - t[1] + t[2] - t[3]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry() -> MixerGeometry {
        MixerGeometry {
            arm_length: 0.17,
            yaw_ratio: 1.367_772_9e-7 / 8.54858e-6,
            max_thrust: 6.0,
        }
    }

    #[test]
    fn feasible_wrench_is_reproduced() {
        let g = geometry();
        let want = [7.0, 0.1, -0.2, 0.01];
        let t = allocate_one(want[0], [want[1], want[2], want[3]], &g);
        let got = wrench(t, &g);
        for k in 0..4 {
            assert!((got[k] - want[k]).abs() < 1e-5, "{got:?} vs {want:?}");
        }
    }

    #[test]
    fn yaw_is_dropped_before_roll_pitch_and_thrust() {
        let g = geometry();
        // Roll torque and thrust are feasible, the yaw request is not: yaw is clipped.
        let t = allocate_one(12.0, [0.3, 0.0, 1.0], &g);
        let got = wrench(t, &g);
        assert!((got[0] - 12.0).abs() < 1e-4);
        assert!((got[1] - 0.3).abs() < 1e-5);
        assert!(got[3] > 0.0 && got[3] < 1.0);
        assert!(t.iter().all(|&x| (0.0..=6.0).contains(&x)));
    }

    #[test]
    fn roll_pitch_saturation_keeps_direction_and_limits() {
        let g = geometry();
        let t = allocate_one(20.0, [3.0, 1.5, 0.0], &g);
        assert!(t.iter().all(|&x| (0.0..=6.0).contains(&x)), "{t:?}");
        let w = wrench(t, &g);
        assert!((w[1] / w[2] - 2.0).abs() < 1e-4, "{w:?}");
        // Over-asked collective is cut at 4 t_max.
        let t = allocate_one(100.0, [0.0; 3], &g);
        assert_eq!(t, [6.0; 4]);
        let t = allocate_one(-5.0, [0.0; 3], &g);
        assert_eq!(t, [0.0; 4]);
    }
}
