//! The equations of motion of one vehicle and their RK4 integration over a block of lanes.
//!
//! State x = (p, v, q, w, Omega): world position (m) and velocity (m/s), attitude quaternion
//! (w, x, y, z) world-from-body, body angular velocity (rad/s), the four rotor speeds (rad/s).
//! With R = R(q), T_i = k_f Omega_i^2, the rotor layout of [`crate::QuadrotorParams`]:
//!
//! ```text
//! p' = v
//! v' = -g e3 + (R (T e3 - D R^T v) - c_q |v| v) / m        T = sum T_i, D = diag(drag_linear)
//! q' = 1/2 q (x) (0, w)
//! w' = J^-1 (tau - w x J w)    tau = (l k_f (O1^2 - O3^2), l k_f (O2^2 - O0^2),
//!                                     k_m (O0^2 - O1^2 + O2^2 - O3^2))
//! O_i' = (O_cmd,i - O_i) / tau_m
//! ```
//!
//! The rotor speed command is held over the control step (zero-order hold). Each substep is one
//! classical RK4 step followed by renormalising q (RK4 does not keep |q| = 1 exactly). Rotor
//! inertia, gyroscopic rotor torques and ground contact are not modelled.

use crate::blocks::{LANES, Lane, PlantBlock, StateBlock};
use crate::math::{V3, cross, mul, mul_t, rotation};

/// Length of the per-lane state vector x.
pub(crate) const STATE_DIM: usize = 17;
type X = [f32; STATE_DIM];

/// Values every lane shares: geometry and gravity.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PlantShared {
    pub arm_length: f32,
    pub gravity: f32,
}

/// The plant of one lane.
#[derive(Clone, Copy)]
struct LanePlant {
    inv_mass: f32,
    inertia: V3,
    inv_inertia: V3,
    kf: f32,
    km: f32,
    inv_tau: f32,
    drag: V3,
    cq: f32,
    arm: f32,
    gravity: f32,
}

#[inline(always)]
fn lane_plant(b: &PlantBlock, s: &PlantShared, l: usize) -> LanePlant {
    LanePlant {
        inv_mass: b.inv_mass[l],
        inertia: [b.inertia[0][l], b.inertia[1][l], b.inertia[2][l]],
        inv_inertia: [
            b.inv_inertia[0][l],
            b.inv_inertia[1][l],
            b.inv_inertia[2][l],
        ],
        kf: b.thrust_coefficient[l],
        km: b.moment_coefficient[l],
        inv_tau: b.inv_motor_time_constant[l],
        drag: [
            b.drag_linear[0][l],
            b.drag_linear[1][l],
            b.drag_linear[2][l],
        ],
        cq: b.drag_quadratic[l],
        arm: s.arm_length,
        gravity: s.gravity,
    }
}

/// dx/dt for one lane under the rotor speed command `cmd`.
#[inline(always)]
fn derivative(x: &X, p: &LanePlant, cmd: [f32; 4]) -> X {
    let r = rotation([x[6], x[7], x[8], x[9]]);
    let o2 = [x[13] * x[13], x[14] * x[14], x[15] * x[15], x[16] * x[16]];
    let thrust = p.kf * (o2[0] + o2[1] + o2[2] + o2[3]);
    let lk = p.arm * p.kf;
    let tau = [
        lk * (o2[1] - o2[3]),
        lk * (o2[2] - o2[0]),
        p.km * (o2[0] - o2[1] + o2[2] - o2[3]),
    ];
    let v = [x[3], x[4], x[5]];
    let vb = mul_t(&r, v);
    let fb = [
        -p.drag[0] * vb[0],
        -p.drag[1] * vb[1],
        thrust - p.drag[2] * vb[2],
    ];
    let fw = mul(&r, fb);
    let cqs = p.cq * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let a = [
        (fw[0] - cqs * v[0]) * p.inv_mass,
        (fw[1] - cqs * v[1]) * p.inv_mass,
        (fw[2] - cqs * v[2]) * p.inv_mass - p.gravity,
    ];
    let (qw, qx, qy, qz) = (x[6], x[7], x[8], x[9]);
    let w = [x[10], x[11], x[12]];
    let jw = [
        p.inertia[0] * w[0],
        p.inertia[1] * w[1],
        p.inertia[2] * w[2],
    ];
    let gyro = cross(w, jw);
    [
        v[0],
        v[1],
        v[2],
        a[0],
        a[1],
        a[2],
        -0.5 * (qx * w[0] + qy * w[1] + qz * w[2]),
        0.5 * (qw * w[0] + qy * w[2] - qz * w[1]),
        0.5 * (qw * w[1] + qz * w[0] - qx * w[2]),
        0.5 * (qw * w[2] + qx * w[1] - qy * w[0]),
        (tau[0] - gyro[0]) * p.inv_inertia[0],
        (tau[1] - gyro[1]) * p.inv_inertia[1],
        (tau[2] - gyro[2]) * p.inv_inertia[2],
        (cmd[0] - x[13]) * p.inv_tau,
        (cmd[1] - x[14]) * p.inv_tau,
        (cmd[2] - x[15]) * p.inv_tau,
        (cmd[3] - x[16]) * p.inv_tau,
    ]
}

#[inline(always)]
fn axpy(x: &X, h: f32, k: &X) -> X {
    let mut out = *x;
    for i in 0..STATE_DIM {
        out[i] += h * k[i];
    }
    out
}

/// One classical RK4 step of length `h`, then |q| = 1.
#[inline(always)]
fn rk4(x: &X, p: &LanePlant, cmd: [f32; 4], h: f32) -> X {
    let k1 = derivative(x, p, cmd);
    let k2 = derivative(&axpy(x, 0.5 * h, &k1), p, cmd);
    let k3 = derivative(&axpy(x, 0.5 * h, &k2), p, cmd);
    let k4 = derivative(&axpy(x, h, &k3), p, cmd);
    let h6 = h / 6.0;
    let mut out = *x;
    for i in 0..STATE_DIM {
        out[i] += h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
    let n2 = out[6] * out[6] + out[7] * out[7] + out[8] * out[8] + out[9] * out[9];
    let inv = 1.0 / n2.sqrt();
    for v in &mut out[6..10] {
        *v *= inv;
    }
    out
}

#[inline(always)]
fn load(s: &StateBlock, l: usize) -> X {
    [
        s.position[0][l],
        s.position[1][l],
        s.position[2][l],
        s.velocity[0][l],
        s.velocity[1][l],
        s.velocity[2][l],
        s.quaternion[0][l],
        s.quaternion[1][l],
        s.quaternion[2][l],
        s.quaternion[3][l],
        s.angular_velocity[0][l],
        s.angular_velocity[1][l],
        s.angular_velocity[2][l],
        s.rotor_speed[0][l],
        s.rotor_speed[1][l],
        s.rotor_speed[2][l],
        s.rotor_speed[3][l],
    ]
}

#[inline(always)]
fn store(s: &mut StateBlock, l: usize, x: &X) {
    for k in 0..3 {
        s.position[k][l] = x[k];
        s.velocity[k][l] = x[3 + k];
        s.angular_velocity[k][l] = x[10 + k];
    }
    for k in 0..4 {
        s.quaternion[k][l] = x[6 + k];
        s.rotor_speed[k][l] = x[13 + k];
    }
}

/// Advance every lane of a block by `substeps` RK4 steps of `h` seconds under the held rotor
/// speed command `cmd` (rad/s).
#[inline(always)]
pub(crate) fn integrate_block(
    state: &mut StateBlock,
    plant: &PlantBlock,
    shared: &PlantShared,
    cmd: &[Lane; 4],
    h: f32,
    substeps: usize,
) {
    for _ in 0..substeps {
        for l in 0..LANES {
            let p = lane_plant(plant, shared, l);
            let x = load(state, l);
            let c = [cmd[0][l], cmd[1][l], cmd[2][l], cmd[3][l]];
            let next = rk4(&x, &p, c, h);
            store(state, l, &next);
        }
    }
}
