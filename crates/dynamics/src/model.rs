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
//! The rotor speed command is held over the control step (zero-order hold), so the motor lag is a
//! linear ODE with a constant input, and both integrators step it exactly:
//! O(t + s) = O_cmd + (O(t) - O_cmd) exp(-s / tau_m). Two integrators ([`Integrator`]) for the
//! 13 rigid-body states; after every substep q is renormalised:
//! - `Rk4` (default): one classical RK4 step per substep, fourth order, with the rotor speeds of
//!   each stage taken from the exact lag at the stage's time (t, t + h/2 for stages 2 and 3,
//!   t + h). The rotor speeds are not RK4 states: RK4's polynomial in h / tau_m = 0.3 would be
//!   off the exponential by ~(h / tau_m)^5 / 120 = 2e-5 of the lag's remaining gap per step,
//!   the exact step by nothing, and the rigid body's RK4 sees the same stage inputs up to that
//!   difference. Stepping them exactly also takes 4 of the 17 states out of every stage and
//!   evaluates the rotor wrench 3 times instead of 4.
//! - `SemiImplicitEuler`: v and w step first with the forces at the start of the substep, then p
//!   and q step with the new v and w (symplectic Euler, first order); the motor lag is stepped
//!   exactly, O <- O + (1 - exp(-h / tau_m)) (O_cmd - O). About 3x cheaper per substep.
//!
//! The right-hand side is evaluated with per-env constants folded in when the batch is built
//! (`crate::blocks::PlantBlock`): k_f / m, the rotors' angular accelerations per (rad/s)^2
//! (l k_f / J_x, l k_f / J_y, k_m / J_z), D / m, c_q / m, and Euler's equations for the diagonal
//! inertia, J^-1 (w x J w) = -((J_y - J_z) / J_x w_y w_z, (J_z - J_x) / J_y w_z w_x,
//! (J_x - J_y) / J_z w_x w_y): the same equations as above, fewer operations per stage.
//!
//! Rotor inertia, gyroscopic rotor torques and ground contact are not modelled.

use crate::blocks::{Lane, PlantBlock, StateBlock};
use crate::math::{body_z, mul, mul_t, rotation};
use crate::simd::{F, Isa};

/// Number of rigid-body states x = (p, v, q, w) that the integrators step (the rotor speeds are
/// stepped exactly, outside).
pub(crate) const STATE_DIM: usize = 13;
/// The rigid-body state of every lane of a block.
type X<I> = [F<I>; STATE_DIM];
/// The four rotor speeds of every lane, rad/s.
type Rotors<I> = [F<I>; 4];

/// `$body` for each listed state index, written out: the state is an array of vector registers,
/// and a loop over it could stay a loop over memory.
macro_rules! unrolled {
    ($i:ident in [$($n:literal),*] $body:block) => {
        $( { let $i = $n; $body } )*
    };
}

/// How each physics substep is integrated (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Integrator {
    /// Classical fourth-order Runge-Kutta (rigid body) with the exact motor lag.
    #[default]
    Rk4,
    /// Semi-implicit (symplectic) Euler with the exact motor lag.
    SemiImplicitEuler,
}

/// Values every lane shares.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PlantShared {
    pub gravity: f32,
}

/// The plant of a block's lanes as lane vectors (see `PlantBlock` for the folded constants).
#[derive(Clone, Copy)]
struct Plant<I: Isa> {
    thrust_over_mass: F<I>,
    rotor_accel: [F<I>; 3],
    euler: [F<I>; 3],
    drag_over_mass: [F<I>; 3],
    quadratic_over_mass: F<I>,
    has_quadratic: bool,
    /// Every lane's linear drag is the same on the three axes.
    isotropic: bool,
    gravity: f32,
}

#[inline(always)]
fn plant_of<I: Isa>(isa: I, b: &PlantBlock, s: &PlantShared) -> Plant<I> {
    let lanes3 = |a: &[Lane; 3]| a.each_ref().map(|l| F::load(isa, l));
    Plant {
        thrust_over_mass: F::load(isa, &b.thrust_over_mass),
        rotor_accel: lanes3(&b.rotor_accel),
        euler: lanes3(&b.euler),
        drag_over_mass: lanes3(&b.drag_over_mass),
        quadratic_over_mass: F::load(isa, &b.quadratic_over_mass),
        has_quadratic: b.drag_quadratic.iter().any(|&c| c != 0.0),
        isotropic: (0..crate::blocks::LANES).all(|l| {
            b.drag_linear[0][l] == b.drag_linear[1][l] && b.drag_linear[0][l] == b.drag_linear[2][l]
        }),
        gravity: s.gravity,
    }
}

/// What the rotors at speeds O do to the body: thrust / m and the angular accelerations of the
/// rotor torques, J^-1 tau.
#[derive(Clone, Copy)]
struct Wrench<I: Isa> {
    thrust_accel: F<I>,
    angular_accel: [F<I>; 3],
}

#[inline(always)]
fn wrench<I: Isa>(o: &Rotors<I>, p: &Plant<I>) -> Wrench<I> {
    let o2 = [o[0] * o[0], o[1] * o[1], o[2] * o[2], o[3] * o[3]];
    // Squared speeds of the clockwise pair (rotors 0, 2) and the counter-clockwise pair (1, 3).
    let (cw, ccw) = (o2[0] + o2[2], o2[1] + o2[3]);
    Wrench {
        thrust_accel: p.thrust_over_mass * (cw + ccw),
        angular_accel: [
            p.rotor_accel[0] * (o2[1] - o2[3]),
            p.rotor_accel[1] * (o2[2] - o2[0]),
            p.rotor_accel[2] * (cw - ccw),
        ],
    }
}

/// dx/dt of the rigid body for every lane under rotor wrench `u`.
#[inline(always)]
fn derivative<I: Isa>(x: &X<I>, p: &Plant<I>, u: &Wrench<I>) -> X<I> {
    let v = [x[3], x[4], x[5]];
    let q = [x[6], x[7], x[8], x[9]];
    let w = [x[10], x[11], x[12]];
    let d = &p.drag_over_mass;
    // a = (R (T e3 - D R^T v) - c_q |v| v) / m - g e3.
    let mut a = if p.isotropic {
        // R (T e3 - d R^T v) = T b3 - d v: only the body z axis is needed.
        let b3 = body_z(q);
        [
            d[0].neg_mul_add(v[0], b3[0] * u.thrust_accel),
            d[0].neg_mul_add(v[1], b3[1] * u.thrust_accel),
            d[0].neg_mul_add(v[2], b3[2].mul_sub(u.thrust_accel, p.gravity)),
        ]
    } else {
        let r = rotation(q);
        let vb = mul_t(&r, v);
        let fb = [
            -(d[0] * vb[0]),
            -(d[1] * vb[1]),
            d[2].neg_mul_add(vb[2], u.thrust_accel),
        ];
        let f = mul(&r, fb);
        [f[0], f[1], f[2] - p.gravity]
    };
    // |v| costs a square root per stage; skipped when no lane has quadratic drag.
    if p.has_quadratic {
        let cqs =
            p.quadratic_over_mass * (v[2].mul_add(v[2], v[1].mul_add(v[1], v[0] * v[0]))).sqrt();
        for k in 0..3 {
            a[k] = cqs.neg_mul_add(v[k], a[k]);
        }
    }
    // q' = 1/2 q (x) (0, w).
    let (qw, qx, qy, qz) = (q[0], q[1], q[2], q[3]);
    let h = [w[0] * 0.5, w[1] * 0.5, w[2] * 0.5];
    let e = &p.euler;
    [
        v[0],
        v[1],
        v[2],
        a[0],
        a[1],
        a[2],
        qx.neg_mul_sub(h[0], qy.mul_add(h[1], qz * h[2])),
        qw.mul_add(h[0], qy.mul_sub(h[2], qz * h[1])),
        qw.mul_add(h[1], qz.mul_sub(h[0], qx * h[2])),
        qw.mul_add(h[2], qx.mul_sub(h[1], qy * h[0])),
        // w' = J^-1 tau - J^-1 (w x J w), Euler's equations.
        e[0].mul_add(w[1] * w[2], u.angular_accel[0]),
        e[1].mul_add(w[2] * w[0], u.angular_accel[1]),
        e[2].mul_add(w[0] * w[1], u.angular_accel[2]),
    ]
}

/// x + h k for the states a stage reads (the position is read by no stage: left as is).
#[inline(always)]
fn stage<I: Isa>(x: &X<I>, h: f32, k: &X<I>) -> X<I> {
    let mut out = *x;
    unrolled!(i in [3, 4, 5, 6, 7, 8, 9, 10, 11, 12] {
        out[i] = k[i].mul_add(h, x[i]);
    });
    out
}

/// |q| = 1 for the quaternion at x[6..10].
#[inline(always)]
fn normalize_quaternion<I: Isa>(x: &mut X<I>) {
    let n2 = x[9].mul_add(x[9], x[8].mul_add(x[8], x[7].mul_add(x[7], x[6] * x[6])));
    let inv = n2.rsqrt();
    x[6] = x[6] * inv;
    x[7] = x[7] * inv;
    x[8] = x[8] * inv;
    x[9] = x[9] * inv;
}

/// The per-lane exact motor lag over a substep: exp(-h / (2 tau_m)), exp(-h / tau_m) and
/// 1 - exp(-h / tau_m).
#[derive(Clone, Copy)]
struct Lag<I: Isa> {
    decay_half: F<I>,
    decay: F<I>,
    gain: F<I>,
}

/// One classical RK4 step of length `h` of the rigid body, the rotor speeds `o` following their
/// command exactly; then |q| = 1. `u0` is the wrench of `o`; returns the new state, the new rotor
/// speeds and their wrench.
#[inline(always)]
fn rk4<I: Isa>(
    x: &X<I>,
    o: &Rotors<I>,
    u0: &Wrench<I>,
    p: &Plant<I>,
    cmd: &Rotors<I>,
    lag: &Lag<I>,
    h: f32,
) -> (X<I>, Rotors<I>, Wrench<I>) {
    let gap = [o[0] - cmd[0], o[1] - cmd[1], o[2] - cmd[2], o[3] - cmd[3]];
    let at = |decay: F<I>| -> Rotors<I> {
        [
            gap[0].mul_add(decay, cmd[0]),
            gap[1].mul_add(decay, cmd[1]),
            gap[2].mul_add(decay, cmd[2]),
            gap[3].mul_add(decay, cmd[3]),
        ]
    };
    // sum = k1 + 2 k2 + 2 k3 + k4, accumulated as the stages come (fewer live registers).
    let k1 = derivative(x, p, u0);
    let mut sum = k1;
    let u_mid = wrench(&at(lag.decay_half), p);
    let k2 = derivative(&stage(x, 0.5 * h, &k1), p, &u_mid);
    unrolled!(i in [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12] {
        sum[i] = k2[i].mul_add(2.0, sum[i]);
    });
    let k3 = derivative(&stage(x, 0.5 * h, &k2), p, &u_mid);
    unrolled!(i in [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12] {
        sum[i] = k3[i].mul_add(2.0, sum[i]);
    });
    let o_end = at(lag.decay);
    let u_end = wrench(&o_end, p);
    let k4 = derivative(&stage(x, h, &k3), p, &u_end);
    let h6 = h / 6.0;
    let mut out = *x;
    unrolled!(i in [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12] {
        out[i] = (sum[i] + k4[i]).mul_add(h6, x[i]);
    });
    normalize_quaternion(&mut out);
    (out, o_end, u_end)
}

#[inline(always)]
fn load<I: Isa>(isa: I, s: &StateBlock) -> (X<I>, Rotors<I>) {
    let load = |l: &Lane| F::load(isa, l);
    let [p0, p1, p2] = s.position.each_ref().map(load);
    let [v0, v1, v2] = s.velocity.each_ref().map(load);
    let [q0, q1, q2, q3] = s.quaternion.each_ref().map(load);
    let [w0, w1, w2] = s.angular_velocity.each_ref().map(load);
    (
        [p0, p1, p2, v0, v1, v2, q0, q1, q2, q3, w0, w1, w2],
        s.rotor_speed.each_ref().map(load),
    )
}

#[inline(always)]
fn store<I: Isa>(s: &mut StateBlock, x: &X<I>, o: &Rotors<I>) {
    for k in 0..3 {
        s.position[k] = x[k].lanes();
        s.velocity[k] = x[3 + k].lanes();
        s.angular_velocity[k] = x[10 + k].lanes();
    }
    for k in 0..4 {
        s.quaternion[k] = x[6 + k].lanes();
        s.rotor_speed[k] = o[k].lanes();
    }
}

/// One semi-implicit Euler step of length `h`, then |q| = 1; the rotors follow exactly.
#[inline(always)]
fn semi_implicit<I: Isa>(
    x: &X<I>,
    o: &Rotors<I>,
    p: &Plant<I>,
    cmd: &Rotors<I>,
    lag: &Lag<I>,
    h: f32,
) -> (X<I>, Rotors<I>) {
    let k = derivative(x, p, &wrench(o, p));
    let mut out = *x;
    unrolled!(i in [3, 4, 5, 10, 11, 12] {
        out[i] = k[i].mul_add(h, x[i]);
    });
    unrolled!(i in [0, 1, 2] {
        out[i] = out[3 + i].mul_add(h, x[i]);
    });
    let (qw, qx, qy, qz) = (x[6], x[7], x[8], x[9]);
    let hh = 0.5 * h;
    let (wx, wy, wz) = (out[10] * hh, out[11] * hh, out[12] * hh);
    out[6] = qx.neg_mul_add(wx, qy.neg_mul_add(wy, qz.neg_mul_add(wz, qw)));
    out[7] = qw.mul_add(wx, qy.mul_add(wz, qz.neg_mul_add(wy, qx)));
    out[8] = qw.mul_add(wy, qz.mul_add(wx, qx.neg_mul_add(wz, qy)));
    out[9] = qw.mul_add(wz, qx.mul_add(wy, qy.neg_mul_add(wx, qz)));
    normalize_quaternion(&mut out);
    let mut o_next = *o;
    for i in 0..4 {
        o_next[i] = (cmd[i] - o[i]).mul_add(lag.gain, o[i]);
    }
    (out, o_next)
}

/// Advance every lane of a block by `substeps` steps of `h` seconds under the held rotor
/// speed command `cmd` (rad/s), with `integrator`. Reads the motor-lag factors of `plant`,
/// which must have been computed for `h` (`PlantBlock::set_substep`). `isa` is the build.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn integrate_block<I: Isa>(
    isa: I,
    state: &mut StateBlock,
    plant: &PlantBlock,
    shared: &PlantShared,
    cmd: &[Lane; 4],
    h: f32,
    substeps: usize,
    integrator: Integrator,
) {
    let p = plant_of(isa, plant, shared);
    let load_lanes = |l: &Lane| F::load(isa, l);
    let c = cmd.each_ref().map(load_lanes);
    let lag = Lag {
        decay_half: load_lanes(&plant.motor_decay_half),
        decay: load_lanes(&plant.motor_decay),
        gain: load_lanes(&plant.motor_lag_gain),
    };
    let (mut x, mut o) = load(isa, state);
    match integrator {
        Integrator::Rk4 => {
            let mut u = wrench(&o, &p);
            for _ in 0..substeps {
                (x, o, u) = rk4(&x, &o, &u, &p, &c, &lag, h);
            }
        }
        Integrator::SemiImplicitEuler => {
            for _ in 0..substeps {
                (x, o) = semi_implicit(&x, &o, &p, &c, &lag, h);
            }
        }
    }
    store(state, &x, &o);
}
