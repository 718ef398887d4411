//! The Lee-type geometric velocity controller (Lee, Leok, McClamroch, CDC 2010, with the velocity
//! loop in place of the position loop), run once per control step for a block of lanes.
//!
//! Command frame: the velocity command (vx, vy, vz) is in the vehicle's *heading frame*: x is the
//! body x axis projected on the world xy plane (forward), y is left, z is world up; i.e. the world
//! frame rotated by the vehicle's current yaw only. Yaw is held at a desired heading, which an
//! optional yaw-rate input (rad/s, about world z) turns.
//!
//! Per lane, with e = v - v_cmd (world), a reference model v_m and the integral term I (an
//! acceleration):
//! 1. a = -K_v e + drag_nom(v) / m_nom - I + g e3 (drag compensation with the nominal drag at the
//!    measured velocity); a_z >= min_vertical_accel_fraction g and <= the thrust that leaves 10 %
//!    headroom; the horizontal part is scaled so that the tilt of a is <= max_tilt.
//! 2. Integral action against a reference model: v_m' = K_v (v_cmd - v_m) (limited to 90 % of the
//!    same acceleration bounds) is what the nominal vehicle would do, and I += K_i (v - v_m) dt.
//!    For the nominal vehicle v follows v_m (up to the attitude lag), so I stays near zero and the
//!    step response keeps the P loop's shape (no PI overshoot); model error (mass, thrust
//!    coefficient, drag, gains) makes v leave v_m, and I removes it; at rest v = v_m = v_cmd.
//!    Anti-windup: I is clamped to +-integral_limit per axis, and not integrated on an axis whose
//!    command was limited in step 1 unless that shrinks I (conditional integration).
//! 3. F = m_nom a; collective f = F . b3; b3d = F/|F|, b1d from the desired heading (Lee's
//!    construction); e_R = 1/2 vee(Rd^T R - R^T Rd).
//! 4. Rate reference w_ref = yaw_rate R^T e3 - (K_R / K_w) e_R, clamped per axis to max_rate;
//!    torque tau = K_w (w_ref - w) + w x J_nom w. (Unclamped this is Lee's
//!    -K_R e_R - K_w e_w + w x J w.)
//! 5. Rotor thrusts from [`crate::mixer::allocate`]; rotor speed commands sqrt(T / k_f,nom).
//!
//! The controller knows only the nominal vehicle (mass, inertia, motor constants): under
//! randomisation the integral term absorbs the model error, as a real flight stack's would.

use crate::blocks::{ControlBlock, GainBlock, LANES, Lane, StateBlock};
use crate::math::{V3, clamp, cross, dot, mul, mul_t, rotation};
use crate::mixer::{MixerGeometry, allocate};

/// What the controller believes about the vehicle, and its shared limits.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ControllerModel {
    pub mass: f32,
    pub inertia: V3,
    pub inv_thrust_coefficient: f32,
    pub gravity: f32,
    pub tan_max_tilt: f32,
    pub min_vertical_accel: f32,
    pub max_vertical_accel: f32,
    pub integral_limit: f32,
    pub max_rate: V3,
    /// Nominal linear drag per body axis (N s/m) and quadratic drag (N s^2/m^2).
    pub drag_linear: V3,
    pub drag_quadratic: f32,
    pub mixer: MixerGeometry,
}

/// The commands of one block: heading-frame velocity (m/s) and yaw rate (rad/s).
pub(crate) struct CommandBlock {
    pub velocity: [Lane; 3],
    pub yaw_rate: Lane,
}

/// Run the controller for every lane of a block: update its memory and write the rotor speed
/// commands (rad/s) into `rotor_cmd`. `dt` is the control period, s.
#[inline(always)]
pub(crate) fn control_block(
    state: &StateBlock,
    memory: &mut ControlBlock,
    gains: &GainBlock,
    model: &ControllerModel,
    cmd: &CommandBlock,
    dt: f32,
    rotor_cmd: &mut [Lane; 4],
) {
    for l in 0..LANES {
        let q = [
            state.quaternion[0][l],
            state.quaternion[1][l],
            state.quaternion[2][l],
            state.quaternion[3][l],
        ];
        let r = rotation(q);
        let v = [
            state.velocity[0][l],
            state.velocity[1][l],
            state.velocity[2][l],
        ];
        let w = [
            state.angular_velocity[0][l],
            state.angular_velocity[1][l],
            state.angular_velocity[2][l],
        ];
        let (mut hx, mut hy) = (memory.heading[0][l], memory.heading[1][l]);

        // Heading frame of the command: the body x axis projected on the ground.
        let (bx, by) = (r[0][0], r[1][0]);
        let bn = (bx * bx + by * by).sqrt();
        let level = bn > 1e-3;
        let inv_bn = 1.0 / bn.max(1e-3);
        let cx = if level { bx * inv_bn } else { hx };
        let cy = if level { by * inv_bn } else { hy };
        let vc = [cmd.velocity[0][l], cmd.velocity[1][l], cmd.velocity[2][l]];
        let v_des = [cx * vc[0] - cy * vc[1], cy * vc[0] + cx * vc[1], vc[2]];
        let e = [v[0] - v_des[0], v[1] - v_des[1], v[2] - v_des[2]];

        // 1. Commanded acceleration under the vertical and tilt limits.
        let mut integral = [
            memory.integral[0][l],
            memory.integral[1][l],
            memory.integral[2][l],
        ];
        let vb = mul_t(&r, v);
        let drag_b = [
            model.drag_linear[0] * vb[0],
            model.drag_linear[1] * vb[1],
            model.drag_linear[2] * vb[2],
        ];
        let drag_w = mul(&r, drag_b);
        let cq = model.drag_quadratic * dot(v, v).sqrt();
        let inv_m = 1.0 / model.mass;
        let mut a = [0.0f32; 3];
        for k in 0..3 {
            a[k] = -gains.velocity[k][l] * e[k] - integral[k] + (drag_w[k] + cq * v[k]) * inv_m;
        }
        let az_raw = a[2] + model.gravity;
        let az = clamp(az_raw, model.min_vertical_accel, model.max_vertical_accel);
        let z_limited = az != az_raw;
        let horiz = (a[0] * a[0] + a[1] * a[1]).sqrt();
        let horiz_max = az * model.tan_max_tilt;
        let xy_limited = horiz > horiz_max;
        let shrink = if xy_limited {
            horiz_max / horiz.max(1e-12)
        } else {
            1.0
        };
        let acc = [a[0] * shrink, a[1] * shrink, az];

        // 2. Reference model and integral (clamped, conditional).
        let mut vm = [
            memory.reference_velocity[0][l],
            memory.reference_velocity[1][l],
            memory.reference_velocity[2][l],
        ];
        let mut am = [0.0f32; 3];
        for k in 0..3 {
            am[k] = gains.velocity[k][l] * (v_des[k] - vm[k]);
        }
        let amz = clamp(
            am[2],
            0.9 * model.min_vertical_accel - model.gravity,
            0.9 * model.max_vertical_accel - model.gravity,
        );
        let am_h = (am[0] * am[0] + am[1] * am[1]).sqrt();
        let am_h_max = 0.9 * (amz + model.gravity) * model.tan_max_tilt;
        let am_shrink = (am_h_max / am_h.max(1e-12)).min(1.0);
        am = [am[0] * am_shrink, am[1] * am_shrink, amz];
        let limited = [xy_limited, xy_limited, z_limited];
        for k in 0..3 {
            let di = gains.integral[k][l] * (v[k] - vm[k]) * dt;
            let shrinks = di * integral[k] < 0.0;
            let next = clamp(
                integral[k] + di,
                -model.integral_limit,
                model.integral_limit,
            );
            integral[k] = if !limited[k] || shrinks {
                next
            } else {
                integral[k]
            };
            memory.integral[k][l] = integral[k];
            vm[k] += am[k] * dt;
            memory.reference_velocity[k][l] = vm[k];
        }

        // 3. Desired attitude (Lee): b3d along the force, b1d from the desired heading.
        let force = [
            model.mass * acc[0],
            model.mass * acc[1],
            model.mass * acc[2],
        ];
        let b3 = [r[0][2], r[1][2], r[2][2]];
        let collective = dot(force, b3);
        let inv_fn = 1.0 / dot(force, force).sqrt();
        let b3d = [force[0] * inv_fn, force[1] * inv_fn, force[2] * inv_fn];
        let b2 = cross(b3d, [hx, hy, 0.0]);
        let inv_b2 = 1.0 / dot(b2, b2).sqrt();
        let b2d = [b2[0] * inv_b2, b2[1] * inv_b2, b2[2] * inv_b2];
        let b1d = cross(b2d, b3d);
        // Columns of Rd are b1d, b2d, b3d. M = Rd^T R: M[i][j] = bid . (column j of R).
        let rc = [
            [r[0][0], r[1][0], r[2][0]],
            [r[0][1], r[1][1], r[2][1]],
            [r[0][2], r[1][2], r[2][2]],
        ];
        let m01 = dot(b1d, rc[1]);
        let m02 = dot(b1d, rc[2]);
        let m10 = dot(b2d, rc[0]);
        let m12 = dot(b2d, rc[2]);
        let m20 = dot(b3d, rc[0]);
        let m21 = dot(b3d, rc[1]);
        let e_r = [0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)];

        // 4. Rate reference (rate limits) and torque.
        let yaw_rate = clamp(cmd.yaw_rate[l], -model.max_rate[2], model.max_rate[2]);
        let ff = mul_t(&r, [0.0, 0.0, yaw_rate]);
        let jw = [
            model.inertia[0] * w[0],
            model.inertia[1] * w[1],
            model.inertia[2] * w[2],
        ];
        let gyro = cross(w, jw);
        let mut tau = [0.0f32; 3];
        for k in 0..3 {
            let kw = gains.rate[k][l];
            let w_ref = clamp(
                ff[k] - gains.attitude[k][l] / kw * e_r[k],
                -model.max_rate[k],
                model.max_rate[k],
            );
            tau[k] = kw * (w_ref - w[k]) + gyro[k];
        }

        // 5. Allocation and rotor speed commands.
        let thrusts = allocate(collective, tau, &model.mixer);
        for i in 0..4 {
            rotor_cmd[i][l] = (thrusts[i] * model.inv_thrust_coefficient).sqrt();
        }

        // Turn the desired heading by the yaw-rate input (rotation by angle y, |error| ~ y^5/5!).
        let ang = yaw_rate * dt;
        let ang2 = ang * ang;
        let cos_a = 1.0 - 0.5 * ang2 + ang2 * ang2 / 24.0;
        let sin_a = ang * (1.0 - ang2 / 6.0);
        let (nx, ny) = (cos_a * hx - sin_a * hy, sin_a * hx + cos_a * hy);
        let inv_h = 1.0 / (nx * nx + ny * ny).sqrt();
        hx = nx * inv_h;
        hy = ny * inv_h;
        memory.heading[0][l] = hx;
        memory.heading[1][l] = hy;
    }
}
