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
//! 5. Rotor thrusts from `mixer::allocate`; rotor speed commands sqrt(T / k_f,nom).
//!
//! The controller knows only the nominal vehicle (mass, inertia, motor constants): under
//! randomisation the integral term absorbs the model error, as a real flight stack's would.

use crate::blocks::{ControlBlock, GainBlock, Lane, StateBlock};
use crate::math::{V3, cross, dot, mul, mul_t, rotation};
use crate::mixer::{MixerGeometry, allocate};
use crate::simd::{F, Isa};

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

#[inline(always)]
fn normalized<I: Isa>(v: V3<F<I>>) -> V3<F<I>> {
    let inv = dot(v, v).rsqrt();
    [v[0] * inv, v[1] * inv, v[2] * inv]
}

#[inline(always)]
fn lanes3<I: Isa>(isa: I, a: &[Lane; 3]) -> [F<I>; 3] {
    a.each_ref().map(|l| F::load(isa, l))
}

/// Run the controller for every lane of a block: update its memory and write the rotor speed
/// commands (rad/s) into `rotor_cmd`. `dt` is the control period, s; `isa` the build.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn control_block<I: Isa>(
    isa: I,
    state: &StateBlock,
    memory: &mut ControlBlock,
    gains: &GainBlock,
    model: &ControllerModel,
    cmd: &CommandBlock,
    dt: f32,
    rotor_cmd: &mut [Lane; 4],
) {
    let splat = |v: f32| F::splat(isa, v);
    let load = |l: &Lane| F::load(isa, l);
    let q = state.quaternion.each_ref().map(load);
    let r = rotation(q);
    let v = lanes3(isa, &state.velocity);
    let w = lanes3(isa, &state.angular_velocity);
    let [hx, hy] = memory.heading.each_ref().map(load);
    let kv = lanes3(isa, &gains.velocity);

    // Heading frame of the command: the body x axis projected on the ground (the desired heading
    // when the body x axis is vertical).
    let (bx, by) = (r[0][0], r[1][0]);
    // |(bx, by)| > 1e-3, compared squared.
    let bn2 = by.mul_add(by, bx * bx);
    let inv_bn = bn2.max(splat(1e-6)).rsqrt();
    let cx = bn2.gt_select(splat(1e-6), bx * inv_bn, hx);
    let cy = bn2.gt_select(splat(1e-6), by * inv_bn, hy);
    let vc = lanes3(isa, &cmd.velocity);
    let v_des = [
        cx.mul_sub(vc[0], cy * vc[1]),
        cy.mul_add(vc[0], cx * vc[1]),
        vc[2],
    ];

    // 1. Commanded acceleration with drag compensation, under the vertical and tilt limits.
    let integral = lanes3(isa, &memory.integral);
    let d = model.drag_linear;
    let inv_m = 1.0 / model.mass;
    // drag / m at the measured velocity.
    let mut drag = if d[0] == d[1] && d[0] == d[2] {
        let dm = d[0] * inv_m;
        [v[0] * dm, v[1] * dm, v[2] * dm]
    } else {
        let vb = mul_t(&r, v);
        mul(
            &r,
            [
                vb[0] * (d[0] * inv_m),
                vb[1] * (d[1] * inv_m),
                vb[2] * (d[2] * inv_m),
            ],
        )
    };
    if model.drag_quadratic != 0.0 {
        let cq = dot(v, v).sqrt() * (model.drag_quadratic * inv_m);
        for k in 0..3 {
            drag[k] = cq.mul_add(v[k], drag[k]);
        }
    }
    // a = drag / m - K_v (v - v_des) - I.
    let mut a = [splat(0.0); 3];
    for k in 0..3 {
        a[k] = kv[k].mul_add(v_des[k] - v[k], drag[k]) - integral[k];
    }
    let az_raw = a[2] + model.gravity;
    let az = az_raw.clamp(
        splat(model.min_vertical_accel),
        splat(model.max_vertical_accel),
    );
    // The horizontal part's norm and its bound (> 0: az >= min_vertical_accel > 0), compared
    // and divided as squares and a reciprocal square root.
    let horiz2 = a[1].mul_add(a[1], a[0] * a[0]);
    let horiz_max = az * model.tan_max_tilt;
    let shrink = (horiz_max * horiz2.max(splat(1e-24)).rsqrt()).min(splat(1.0));
    let acc = [a[0] * shrink, a[1] * shrink, az];

    // 2. Reference model and integral (clamped, conditional). `limited` is 1 where step 1 cut
    // the command on that axis.
    let xy_limited = horiz2.gt_select(horiz_max * horiz_max, splat(1.0), splat(0.0));
    let z_limited = az_raw.ne_select(az, splat(1.0), splat(0.0));
    let limited = [xy_limited, xy_limited, z_limited];
    let vm = lanes3(isa, &memory.reference_velocity);
    let am = [
        kv[0] * (v_des[0] - vm[0]),
        kv[1] * (v_des[1] - vm[1]),
        kv[2] * (v_des[2] - vm[2]),
    ];
    let amz = am[2].clamp(
        splat(0.9 * model.min_vertical_accel - model.gravity),
        splat(0.9 * model.max_vertical_accel - model.gravity),
    );
    let am_h2 = am[1].mul_add(am[1], am[0] * am[0]);
    let am_h_max = (amz + model.gravity) * (0.9 * model.tan_max_tilt);
    let am_shrink = (am_h_max * am_h2.max(splat(1e-24)).rsqrt()).min(splat(1.0));
    let am = [am[0] * am_shrink, am[1] * am_shrink, amz];
    let lim = splat(model.integral_limit);
    let ki = lanes3(isa, &gains.integral);
    for k in 0..3 {
        let di = (ki[k] * dt) * (v[k] - vm[k]);
        let next = (integral[k] + di).clamp(-lim, lim);
        // Integrate unless limited, or when integrating shrinks the term (di * I < 0).
        let freeze = splat(0.0).gt_select(di * integral[k], splat(0.0), limited[k]);
        let updated = freeze.gt_select(splat(0.5), integral[k], next);
        memory.integral[k] = updated.lanes();
        memory.reference_velocity[k] = am[k].mul_add(dt, vm[k]).lanes();
    }

    // 3. Desired attitude (Lee): b3d along the force, b1d from the desired heading.
    let force = acc.map(|x| x * model.mass);
    let b3 = [r[0][2], r[1][2], r[2][2]];
    let collective = dot(force, b3);
    let b3d = normalized(force);
    // b3d x h normalised is (force x h) normalised: the two normalisations run side by side.
    let b2d = normalized(cross(force, [hx, hy, splat(0.0)]));
    let b1d = cross(b2d, b3d);
    // Columns of Rd are b1d, b2d, b3d; M = Rd^T R has M[i][j] = b_id . (column j of R).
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
    let e_r = [(m21 - m12) * 0.5, (m02 - m20) * 0.5, (m10 - m01) * 0.5];

    // 4. Rate reference (rate limits) and torque.
    let max_yaw = splat(model.max_rate[2]);
    let yaw_rate = load(&cmd.yaw_rate).clamp(-max_yaw, max_yaw);
    let ff = [r[2][0] * yaw_rate, r[2][1] * yaw_rate, r[2][2] * yaw_rate];
    let jw = [
        w[0] * model.inertia[0],
        w[1] * model.inertia[1],
        w[2] * model.inertia[2],
    ];
    let gyro = cross(w, jw);
    let mut tau = [splat(0.0); 3];
    for k in 0..3 {
        let kw = load(&gains.rate[k]);
        let max = splat(model.max_rate[k]);
        let w_ref = load(&gains.attitude_over_rate[k])
            .neg_mul_add(e_r[k], ff[k])
            .clamp(-max, max);
        tau[k] = kw.mul_add(w_ref - w[k], gyro[k]);
    }

    // 5. Allocation and rotor speed commands.
    let thrusts = allocate(collective, tau, &model.mixer);
    for i in 0..4 {
        rotor_cmd[i] = (thrusts[i] * model.inv_thrust_coefficient).sqrt().lanes();
    }

    // Turn the desired heading by the yaw-rate input (rotation by y = rate dt; the truncated
    // series' error is ~ y^5 / 120).
    // Skipped (exactly: a zero rotation) when no lane turns.
    if cmd.yaw_rate.iter().any(|&r| r != 0.0) {
        let ang = yaw_rate * dt;
        let ang2 = ang * ang;
        let cos_a = 1.0 - ang2 * 0.5 + ang2 * ang2 * (1.0 / 24.0);
        let sin_a = ang * (1.0 - ang2 * (1.0 / 6.0));
        let (nx, ny) = (cos_a.mul_sub(hx, sin_a * hy), sin_a.mul_add(hx, cos_a * hy));
        let inv_h = ny.mul_add(ny, nx * nx).rsqrt();
        memory.heading = [(nx * inv_h).lanes(), (ny * inv_h).lanes()];
    }
}
