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
//! The rotor speed command is held over the control step (zero-order hold). Two integrators
//! ([`Integrator`]); after every substep q is renormalised:
//! - `Rk4` (default): one classical RK4 step per substep, fourth order.
//! - `SemiImplicitEuler`: v and w step first with the forces at the start of the substep, then p
//!   and q step with the new v and w (symplectic Euler, first order); the linear motor lag is
//!   stepped exactly, O <- O + (1 - exp(-h / tau_m)) (O_cmd - O). About 3x cheaper per substep.
//!
//! Rotor inertia, gyroscopic rotor torques and ground contact are not modelled.

use crate::blocks::{Lane, PlantBlock, StateBlock};
use crate::math::{body_z, cross, mul, mul_t, rotation};
use crate::simd::F;

/// Length of the per-lane state vector x.
pub(crate) const STATE_DIM: usize = 17;
/// The state of every lane of a block.
type X = [F; STATE_DIM];

/// `$body` for each listed state index, written out: a `for` loop over the state index would
/// invite LLVM to vectorise across the index (with gathers of stride one lane vector) instead of
/// across the lanes.
macro_rules! unrolled {
    ($i:ident in [$($n:literal),*] $body:block) => {
        $( { let $i = $n; $body } )*
    };
}

/// How each physics substep is integrated (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Integrator {
    /// Classical fourth-order Runge-Kutta.
    #[default]
    Rk4,
    /// Semi-implicit (symplectic) Euler with an exact motor lag.
    SemiImplicitEuler,
}

/// Values every lane shares: geometry and gravity.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PlantShared {
    pub arm_length: f32,
    pub gravity: f32,
}

/// The plant of a block's lanes as lane vectors.
#[derive(Clone, Copy)]
struct Plant {
    inv_mass: F,
    inertia: [F; 3],
    inv_inertia: [F; 3],
    kf: F,
    arm_kf: F,
    km: F,
    inv_tau: F,
    drag: [F; 3],
    cq: F,
    has_quadratic: bool,
    /// Every lane's linear drag is the same on the three axes.
    isotropic: bool,
    gravity: f32,
}

#[inline(always)]
fn plant_of(b: &PlantBlock, s: &PlantShared) -> Plant {
    let kf = F(b.thrust_coefficient);
    Plant {
        inv_mass: F(b.inv_mass),
        inertia: b.inertia.map(F),
        inv_inertia: b.inv_inertia.map(F),
        kf,
        arm_kf: kf * s.arm_length,
        km: F(b.moment_coefficient),
        inv_tau: F(b.inv_motor_time_constant),
        drag: b.drag_linear.map(F),
        cq: F(b.drag_quadratic),
        has_quadratic: b.drag_quadratic.iter().any(|&c| c != 0.0),
        isotropic: (0..crate::blocks::LANES).all(|l| {
            b.drag_linear[0][l] == b.drag_linear[1][l] && b.drag_linear[0][l] == b.drag_linear[2][l]
        }),
        gravity: s.gravity,
    }
}

/// dx/dt for every lane under the rotor speed command `cmd` (rad/s).
#[inline(always)]
fn derivative(x: &X, p: &Plant, cmd: &[F; 4]) -> X {
    let o2 = [x[13] * x[13], x[14] * x[14], x[15] * x[15], x[16] * x[16]];
    let thrust = p.kf * (o2[0] + o2[1] + o2[2] + o2[3]);
    let tau = [
        p.arm_kf * (o2[1] - o2[3]),
        p.arm_kf * (o2[2] - o2[0]),
        p.km * (o2[0] - o2[1] + o2[2] - o2[3]),
    ];
    let v = [x[3], x[4], x[5]];
    let q = [x[6], x[7], x[8], x[9]];
    let fw = if p.isotropic {
        // R (T e3 - d R^T v) = T b3 - d v: only the body z axis is needed.
        let b3 = body_z(q);
        [
            b3[0] * thrust - p.drag[0] * v[0],
            b3[1] * thrust - p.drag[0] * v[1],
            b3[2] * thrust - p.drag[0] * v[2],
        ]
    } else {
        let r = rotation(q);
        let vb = mul_t(&r, v);
        let fb = [
            -(p.drag[0] * vb[0]),
            -(p.drag[1] * vb[1]),
            thrust - p.drag[2] * vb[2],
        ];
        mul(&r, fb)
    };
    // |v| costs a square root per stage; skipped (exactly) when no lane has quadratic drag.
    let cqs = if p.has_quadratic {
        p.cq * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
    } else {
        F::splat(0.0)
    };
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
        (qx * w[0] + qy * w[1] + qz * w[2]) * -0.5,
        (qw * w[0] + qy * w[2] - qz * w[1]) * 0.5,
        (qw * w[1] + qz * w[0] - qx * w[2]) * 0.5,
        (qw * w[2] + qx * w[1] - qy * w[0]) * 0.5,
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
    unrolled!(i in [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16] {
        out[i] += k[i] * h;
    });
    out
}

/// |q| = 1 for the quaternion at x[6..10].
#[inline(always)]
fn normalize_quaternion(x: &mut X) {
    let n2 = x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9];
    let inv = 1.0 / n2.sqrt();
    x[6] = x[6] * inv;
    x[7] = x[7] * inv;
    x[8] = x[8] * inv;
    x[9] = x[9] * inv;
}

/// One classical RK4 step of length `h`, then |q| = 1.
#[inline(always)]
fn rk4(x: &X, p: &Plant, cmd: &[F; 4], h: f32) -> X {
    let k1 = derivative(x, p, cmd);
    let k2 = derivative(&axpy(x, 0.5 * h, &k1), p, cmd);
    let k3 = derivative(&axpy(x, 0.5 * h, &k2), p, cmd);
    let k4 = derivative(&axpy(x, h, &k3), p, cmd);
    let h6 = h / 6.0;
    let mut out = *x;
    unrolled!(i in [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16] {
        out[i] += (k1[i] + (k2[i] + k3[i]) * 2.0 + k4[i]) * h6;
    });
    normalize_quaternion(&mut out);
    out
}

#[inline(always)]
fn load(s: &StateBlock) -> X {
    let [p0, p1, p2] = s.position.map(F);
    let [v0, v1, v2] = s.velocity.map(F);
    let [q0, q1, q2, q3] = s.quaternion.map(F);
    let [w0, w1, w2] = s.angular_velocity.map(F);
    let [o0, o1, o2, o3] = s.rotor_speed.map(F);
    [
        p0, p1, p2, v0, v1, v2, q0, q1, q2, q3, w0, w1, w2, o0, o1, o2, o3,
    ]
}

#[inline(always)]
fn store(s: &mut StateBlock, x: &X) {
    for k in 0..3 {
        s.position[k] = x[k].0;
        s.velocity[k] = x[3 + k].0;
        s.angular_velocity[k] = x[10 + k].0;
    }
    for k in 0..4 {
        s.quaternion[k] = x[6 + k].0;
        s.rotor_speed[k] = x[13 + k].0;
    }
}

/// One semi-implicit Euler step of length `h` (`lag` = 1 - exp(-h / tau_m) per lane), then
/// |q| = 1.
#[inline(always)]
fn semi_implicit(x: &X, p: &Plant, cmd: &[F; 4], lag: F, h: f32) -> X {
    let k = derivative(x, p, cmd);
    let mut out = *x;
    unrolled!(i in [3, 4, 5, 10, 11, 12] {
        out[i] += k[i] * h;
    });
    unrolled!(i in [0, 1, 2] {
        out[i] += out[3 + i] * h;
    });
    let (qw, qx, qy, qz) = (x[6], x[7], x[8], x[9]);
    let (wx, wy, wz) = (out[10], out[11], out[12]);
    let hh = 0.5 * h;
    out[6] = qw - (qx * wx + qy * wy + qz * wz) * hh;
    out[7] = qx + (qw * wx + qy * wz - qz * wy) * hh;
    out[8] = qy + (qw * wy + qz * wx - qx * wz) * hh;
    out[9] = qz + (qw * wz + qx * wy - qy * wx) * hh;
    normalize_quaternion(&mut out);
    unrolled!(i in [0, 1, 2, 3] {
        out[13 + i] += (cmd[i] - x[13 + i]) * lag;
    });
    out
}

/// Advance every lane of a block by `substeps` steps of `h` seconds under the held rotor
/// speed command `cmd` (rad/s), with `integrator`. The semi-implicit path reads
/// `plant.motor_lag_factor`, which must have been computed for `h`.
#[inline(always)]
pub(crate) fn integrate_block(
    state: &mut StateBlock,
    plant: &PlantBlock,
    shared: &PlantShared,
    cmd: &[Lane; 4],
    h: f32,
    substeps: usize,
    integrator: Integrator,
) {
    let p = plant_of(plant, shared);
    let c = cmd.map(F);
    let mut x = load(state);
    match integrator {
        Integrator::Rk4 => {
            for _ in 0..substeps {
                x = rk4(&x, &p, &c, h);
            }
        }
        Integrator::SemiImplicitEuler => {
            let lag = F(plant.motor_lag_factor);
            for _ in 0..substeps {
                x = semi_implicit(&x, &p, &c, lag, h);
            }
        }
    }
    store(state, &x);
}
