"""Quadrotor dynamics and velocity controller against independent references.

References: an analytic free fall, conservation of angular momentum, and scipy's solve_ivp on a
numpy implementation of the same rigid-body equations written here (not derived from the Rust).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import asyncnav
from asyncnav import QuadrotorBatch, QuadrotorParams

G = 9.81


# --- numpy reference of the plant ------------------------------------------------------------


def rotation_matrices(q):
    """(N, 4) quaternions (w, x, y, z), world-from-body -> (N, 3, 3) rotation matrices."""
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


class ReferencePlant:
    """The rigid body of QuadrotorParams in float64: state (N, 17) = p, v, q, w, rotor speeds."""

    def __init__(self, p: QuadrotorParams):
        self.m = p.mass
        self.j = np.array(p.inertia, dtype=np.float64)
        self.arm = p.arm_length
        self.kf = p.thrust_coefficient
        self.km = p.moment_coefficient
        self.tau = p.motor_time_constant
        self.drag = np.array(p.drag_linear, dtype=np.float64)
        self.cq = p.drag_quadratic
        self.g = p.gravity
        self.t_max = p.thrust_coefficient * p.max_rotor_speed**2

    def speed_command(self, thrusts):
        return np.sqrt(np.clip(thrusts, 0.0, self.t_max) / self.kf)

    def derivative(self, x, omega_cmd):
        v, q, w, o = x[:, 3:6], x[:, 6:10], x[:, 10:13], x[:, 13:17]
        qn = q / np.linalg.norm(q, axis=1, keepdims=True)
        r = rotation_matrices(qn)
        t = self.kf * o**2
        body_force = -self.drag * np.einsum("nji,nj->ni", r, v)
        body_force[:, 2] += t.sum(1)
        force = np.einsum("nij,nj->ni", r, body_force)
        force -= self.cq * np.linalg.norm(v, axis=1, keepdims=True) * v
        acc = force / self.m - np.array([0.0, 0.0, self.g])
        torque = np.stack(
            [
                self.arm * (t[:, 1] - t[:, 3]),
                self.arm * (t[:, 2] - t[:, 0]),
                self.km * (o[:, 0] ** 2 - o[:, 1] ** 2 + o[:, 2] ** 2 - o[:, 3] ** 2),
            ],
            -1,
        )
        wdot = (torque - np.cross(w, self.j * w)) / self.j
        qw, qx, qy, qz = q.T
        wx, wy, wz = w.T
        qdot = 0.5 * np.stack(
            [
                -qx * wx - qy * wy - qz * wz,
                qw * wx + qy * wz - qz * wy,
                qw * wy + qz * wx - qx * wz,
                qw * wz + qx * wy - qy * wx,
            ],
            -1,
        )
        odot = (omega_cmd - o) / self.tau
        return np.concatenate([v, acc, qdot, wdot, odot], axis=1)


def batch_state(b):
    """(N, 17) float64 state of a QuadrotorBatch in the reference's order."""
    return np.concatenate(
        [b.position, b.velocity, b.quaternion, b.angular_velocity, b.rotor_speed], axis=1
    ).astype(np.float64)


def yaw_of(q):
    w, x, y, z = q.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def tilt_of(q):
    """Angle between body z and world z, rad."""
    return np.arccos(np.clip(rotation_matrices(q.astype(np.float64))[:, 2, 2], -1, 1))


def fresh(n, params=None, physics_dt=0.01, seed=0, yaw=0.0, **reset):
    b = QuadrotorBatch(n, params=params, physics_dt=physics_dt, seed=seed)
    pos = np.zeros((n, 3), np.float32)
    pos[:, 0] = np.arange(n)
    pos[:, 2] = 2.0
    b.reset(pos, np.full(n, yaw, np.float32), **reset)
    return b


# --- physics ---------------------------------------------------------------------------------


def test_state_arrays_are_float32_with_documented_shapes():
    b = fresh(5)
    for name, cols in [
        ("position", 3),
        ("velocity", 3),
        ("quaternion", 4),
        ("angular_velocity", 3),
        ("rotor_thrust", 4),
        ("rotor_speed", 4),
    ]:
        a = getattr(b, name)
        assert a.dtype == np.float32 and a.shape == (5, cols), name
    np.testing.assert_allclose(b.rotor_thrust, 0.716 * G / 4, rtol=1e-5)
    assert b.substeps(0.01) == 1
    assert QuadrotorBatch(1, physics_dt=0.0025).substeps(0.01) == 4


def test_hover_holds_position():
    rng = np.random.default_rng(0)
    n = 37
    b = QuadrotorBatch(n)
    pos = rng.uniform(-5, 5, (n, 3)).astype(np.float32)
    yaws = rng.uniform(-np.pi, np.pi, n).astype(np.float32)
    b.reset(pos, yaws)
    cmd = np.zeros((n, 3), np.float32)
    for _ in range(1000):  # 10 s
        b.step(cmd)
    assert np.abs(b.position - pos).max() < 1e-3
    assert np.abs(b.velocity).max() < 1e-4
    np.testing.assert_allclose(np.angle(np.exp(1j * (yaw_of(b.quaternion) - yaws))), 0, atol=1e-4)


@pytest.mark.parametrize("physics_dt", [0.01, 0.0025])
def test_free_fall_follows_half_g_t_squared(physics_dt):
    params = QuadrotorParams(drag_linear=(0.0, 0.0, 0.0))
    b = fresh(3, params, physics_dt, rotor_thrusts=np.zeros((3, 4), np.float32))
    z0 = b.position[:, 2].copy()
    off = np.zeros((3, 4), np.float32)
    for k in range(1, 101):
        b.step_rotors(off, 0.01)
        t = 0.01 * k
        # RK4 is exact for constant acceleration; what is left is float32 rounding summed
        # over up to 400 substeps.
        np.testing.assert_allclose(b.position[:, 2], z0 - 0.5 * G * t * t, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(b.velocity[:, 2], -G * t, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(b.position[:, :2], [[0, 0], [1, 0], [2, 0]], atol=1e-6)


@pytest.mark.parametrize("physics_dt, tol", [(0.01, 2e-3), (0.0025, 1e-5)])
def test_torque_free_spin_conserves_angular_momentum(physics_dt, tol):
    j = np.array([0.005, 0.007, 0.012])
    params = QuadrotorParams(inertia=tuple(j), drag_linear=(0.0, 0.0, 0.0))
    w0 = np.array([[3.0, 0.2, 5.0], [0.1, 6.0, 0.3]], np.float32)
    b = fresh(2, params, physics_dt, rotor_thrusts=np.zeros((2, 4)), angular_velocities=w0)

    def momentum():
        r = rotation_matrices(b.quaternion.astype(np.float64))
        return np.einsum("nij,nj->ni", r, j * b.angular_velocity)

    def energy():
        return 0.5 * (j * b.angular_velocity.astype(np.float64) ** 2).sum(1)

    l0, e0 = momentum(), energy()
    off = np.zeros((2, 4), np.float32)
    for _ in range(200):  # 2 s, several tumbling periods
        b.step_rotors(off)
    rel = np.linalg.norm(momentum() - l0, axis=1) / np.linalg.norm(l0, axis=1)
    assert rel.max() < tol, rel
    assert (np.abs(energy() - e0) / e0).max() < tol
    # The intermediate-axis spin must really tumble, or the test would be vacuous.
    assert np.abs(b.angular_velocity[1] - w0[1]).max() > 1.0


def _open_loop_run(physics_dt, seconds=1.0, integrator="rk4"):
    """Random rotor thrusts held 10 ms each, Rust vs solve_ivp (DOP853, rtol 1e-10)."""
    rng = np.random.default_rng(42)
    n = 6
    params = QuadrotorParams(drag_linear=(0.15, 0.12, 0.3), drag_quadratic=0.02)
    ref = ReferencePlant(params)
    b = QuadrotorBatch(n, params=params, physics_dt=physics_dt, integrator=integrator)
    pos = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
    b.reset(
        pos,
        rng.uniform(-3, 3, n).astype(np.float32),
        velocities=rng.uniform(-2, 2, (n, 3)).astype(np.float32),
        angular_velocities=rng.uniform(-2, 2, (n, 3)).astype(np.float32),
        rotor_thrusts=rng.uniform(1.0, 2.5, (n, 4)).astype(np.float32),
    )
    x = batch_state(b)
    worst = dict(position=0.0, velocity=0.0, quaternion=0.0, angular_velocity=0.0)
    hover = params.mass * G / 4
    for _ in range(round(seconds / 0.01)):
        thrusts = (hover + rng.uniform(-0.4, 0.4, (n, 4))).astype(np.float32)
        omega_cmd = ref.speed_command(thrusts.astype(np.float64))
        sol = solve_ivp(
            lambda _t, y, oc=omega_cmd: ref.derivative(y.reshape(n, 17), oc).ravel(),
            (0.0, 0.01),
            x.ravel(),
            method="DOP853",
            rtol=1e-10,
            atol=1e-12,
        )
        x = sol.y[:, -1].reshape(n, 17)
        b.step_rotors(thrusts, 0.01)
        got = batch_state(b)
        q_ref = x[:, 6:10] / np.linalg.norm(x[:, 6:10], axis=1, keepdims=True)
        for name, sl, r in [
            ("position", slice(0, 3), x[:, 0:3]),
            ("velocity", slice(3, 6), x[:, 3:6]),
            ("quaternion", slice(6, 10), q_ref),
            ("angular_velocity", slice(10, 13), x[:, 10:13]),
        ]:
            worst[name] = max(worst[name], float(np.abs(got[:, sl] - r).max()))
    return worst


@pytest.mark.parametrize(
    "physics_dt, bounds",
    [
        # Measured worst errors over 1 s of random thrusts (see BENCHMARKS.md), times ~3.
        (0.01, dict(position=3e-5, velocity=5e-5, quaternion=3e-5, angular_velocity=3e-4)),
        (0.0025, dict(position=3e-5, velocity=5e-5, quaternion=3e-5, angular_velocity=1e-4)),
    ],
)
def test_open_loop_matches_solve_ivp(physics_dt, bounds):
    worst = _open_loop_run(physics_dt)
    print(f"physics_dt={physics_dt}: worst abs error over 1 s {worst}")
    for name, bound in bounds.items():
        assert worst[name] < bound, (name, worst[name], bound)


# --- controller ------------------------------------------------------------------------------


def step_metrics(trace, target, dt=0.01):
    """Rise time 10-90 % (s), overshoot (fraction of the step), 2 % settling time (s), final
    error (m/s) of a response starting at 0."""
    s = np.sign(target)
    y = trace * s
    a = abs(target)
    t10 = np.argmax(y >= 0.1 * a)
    t90 = np.argmax(y >= 0.9 * a)
    outside = np.nonzero(np.abs(y - a) > 0.02 * a)[0]
    settle = (outside[-1] + 1) * dt if len(outside) else 0.0
    return dict(
        rise=(t90 - t10) * dt,
        overshoot=max(0.0, y.max() / a - 1.0),
        settling=settle,
        final_error=abs(trace[-1] - target),
    )


# Documented step responses of the default vehicle (from hover, 100 Hz, one RK4 substep).
# Bounds: measured values (BENCHMARKS.md / the closing note) with margin.
STEP_BOUNDS = {
    # axis, step (m/s): (max rise s, max overshoot, max settling s)
    (0, 2.0): (1.2, 0.03, 2.5),
    (1, -1.0): (1.2, 0.03, 2.5),
    (2, 1.0): (1.2, 0.03, 2.5),
}


@pytest.mark.parametrize("axis, target", list(STEP_BOUNDS))
def test_velocity_step_response(axis, target):
    b = fresh(1)
    cmd = np.zeros((1, 3), np.float32)
    cmd[0, axis] = target
    trace = []
    for _ in range(600):
        b.step(cmd)
        trace.append(b.velocity[0].copy())
    trace = np.array(trace)
    m = step_metrics(trace[:, axis], target)
    print(f"axis {axis} step {target} m/s: {m}")
    rise, overshoot, settling = STEP_BOUNDS[(axis, target)]
    assert m["rise"] < rise and m["overshoot"] < overshoot and m["settling"] < settling, m
    assert m["final_error"] < 1e-3, m
    other = [k for k in range(3) if k != axis]
    assert np.abs(trace[-1, other]).max() < 1e-3


@pytest.mark.parametrize("yaw", [np.pi / 2, -np.pi / 2, 2.5])
def test_commands_follow_the_heading_frame(yaw):
    b = fresh(2, yaw=yaw)
    cmd = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], np.float32)
    for _ in range(400):
        b.step(cmd)
    c, s = math.cos(yaw), math.sin(yaw)
    forward, left = np.array([c, s, 0.0]), np.array([-s, c, 0.0])
    v = b.velocity.astype(np.float64)
    # Speed along the vehicle's own axes (still settling after 4 s: within 1 %) ...
    np.testing.assert_allclose([v[0] @ forward, v[1] @ left], 1.0, atol=1e-2)
    # ... and nothing across them.
    np.testing.assert_allclose([v[0] @ left, v[1] @ forward, v[0, 2], v[1, 2]], 0.0, atol=2e-3)
    np.testing.assert_allclose(yaw_of(b.quaternion), yaw, atol=1e-3)


def test_yaw_rate_input_turns_and_then_holds():
    b = fresh(1)
    for _ in range(300):
        b.step(np.zeros((1, 3)), yaw_rate=np.array([0.5]))
    yaw = yaw_of(b.quaternion)[0]
    assert 1.2 < yaw < 1.55, yaw
    for _ in range(400):
        b.step(np.zeros((1, 3)))
    np.testing.assert_allclose(yaw_of(b.quaternion), 1.5, atol=5e-3)


def test_saturation_respects_tilt_and_rotor_limits():
    params = QuadrotorParams()
    b = fresh(2)
    cmd = np.array([[20.0, 0.0, 0.0], [3.0, -4.0, 6.0]], np.float32)
    max_tilt = 0.0
    for _ in range(300):
        b.step(cmd)
        max_tilt = max(max_tilt, tilt_of(b.quaternion).max())
        t = b.rotor_thrust
        assert t.min() >= 0.0 and t.max() <= params.max_rotor_thrust * (1 + 1e-5)
        np.testing.assert_allclose(np.linalg.norm(b.quaternion, axis=1), 1.0, atol=1e-6)
    # The commanded tilt is limited to max_tilt; the attitude loop overshoots it a little.
    assert max_tilt < params.max_tilt + np.radians(3), np.degrees(max_tilt)
    assert max_tilt > params.max_tilt - np.radians(3)
    assert b.velocity[0, 0] > 8.0


# --- randomisation ---------------------------------------------------------------------------


def test_randomisation_stays_in_its_ranges_and_is_seeded():
    p = QuadrotorParams(randomize=True, drag_range=0.3)
    nominal = QuadrotorParams()
    widths = dict(
        mass=p.mass_range,
        inertia=p.inertia_range,
        thrust_coefficient=p.motor_constants_range,
        moment_coefficient=p.motor_constants_range,
        motor_time_constant=p.motor_time_constant_range,
        drag_linear=0.3,
        velocity_gain=p.gains_range,
        integral_gain=p.gains_range,
        attitude_gain=p.gains_range,
        rate_gain=p.gains_range,
    )
    a = QuadrotorBatch(500, params=p, seed=7).sampled_params()
    for name, width in widths.items():
        nom = np.asarray(getattr(nominal, name), np.float64)
        ratio = a[name] / nom
        assert ratio.min() >= 1 - width - 1e-6 and ratio.max() <= 1 + width + 1e-6, name
        # The draws fill the range (500 uniform draws reach within 2 % of both ends).
        assert ratio.min() < 1 - 0.96 * width and ratio.max() > 1 + 0.96 * width, name
    same = QuadrotorBatch(500, params=p, seed=7).sampled_params()
    other = QuadrotorBatch(500, params=p, seed=8).sampled_params()
    first = QuadrotorBatch(10, params=p, seed=7).sampled_params()
    for name in a:
        np.testing.assert_array_equal(a[name], same[name])
        # Env i's vehicle depends on (seed, i) only, not on the batch size.
        np.testing.assert_array_equal(a[name][:10], first[name])
    assert not np.array_equal(a["mass"], other["mass"])
    off = QuadrotorBatch(20, seed=7).sampled_params()
    np.testing.assert_array_equal(off["mass"], np.float32(nominal.mass))
    assert not QuadrotorParams().randomize and p.randomize


def test_randomised_vehicles_hold_the_commanded_velocity():
    n = 256
    b = fresh(n, QuadrotorParams(randomize=True), seed=3)
    target = np.array([1.5, -0.5, 0.3], np.float32)
    cmd = np.tile(target, (n, 1))
    errors = {}
    for k in range(1, 801):
        b.step(cmd)
        if k in (200, 400, 800):
            errors[k // 100] = np.abs(b.velocity - target).max(axis=1)
    print({t: (float(np.median(e)), float(e.max())) for t, e in errors.items()})
    assert errors[8].max() < 0.01
    assert errors[4].max() < 0.1
    # Without integral action the same fleet keeps a steady-state error (the test can fail).
    b = fresh(n, QuadrotorParams(randomize=True, integral_gain=(0.0, 0.0, 0.0)), seed=3)
    for _ in range(800):
        b.step(cmd)
    assert np.abs(b.velocity - target).max() > 0.05


# --- arguments -------------------------------------------------------------------------------


def test_bad_arguments_raise_value_error():
    b = QuadrotorBatch(4)
    with pytest.raises(ValueError, match=r"velocity_cmd must be \(4, 3\), got \(4, 2\)"):
        b.step(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"velocity_cmd must be \(4, 3\), got \(12,\)"):
        b.step(np.zeros(12))
    bad = np.zeros((4, 3))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="velocity_cmd must be finite"):
        b.step(bad)
    bad[2, 1] = np.inf
    with pytest.raises(ValueError, match="finite"):
        b.step(bad)
    with pytest.raises(ValueError, match="yaw_rate"):
        b.step(np.zeros((4, 3)), yaw_rate=np.zeros(3))
    with pytest.raises(ValueError, match=r"thrusts must be \(4, 4\)"):
        b.step_rotors(np.zeros((4, 3)), 0.01)
    with pytest.raises(ValueError, match="thrusts must be finite"):
        b.step_rotors(np.full((4, 4), np.nan), 0.01)
    with pytest.raises(ValueError, match="dt"):
        b.step(np.zeros((4, 3)), dt=0.0)
    with pytest.raises(ValueError, match=r"positions must be \(4, 3\)"):
        b.reset(np.zeros((3, 3)), np.zeros(4))
    with pytest.raises(ValueError, match="yaws must be finite"):
        b.reset(np.zeros((4, 3)), np.array([0, 0, np.nan, 0]))
    with pytest.raises(TypeError):
        b.step(np.array([["a"] * 3] * 4))
    with pytest.raises(ValueError, match="mass"):
        QuadrotorParams(mass=-1.0)
    with pytest.raises(ValueError, match="randomize=True"):
        QuadrotorParams(mass_range=0.1)
    with pytest.raises(ValueError, match="num_envs"):
        QuadrotorBatch(0)
    with pytest.raises(ValueError, match="physics_dt"):
        QuadrotorBatch(2, physics_dt=-1.0)
    # Lists and float64 are converted.
    b.step([[0.0, 0.0, 0.0]] * 4)
    assert np.isfinite(b.position).all()


def test_version_is_exported():
    assert isinstance(asyncnav.__version__, str)


# --- the cheaper integrator ------------------------------------------------------------------


def test_semi_implicit_euler_is_first_order_and_bounded():
    coarse = _open_loop_run(0.01, integrator="semi_implicit_euler")
    fine = _open_loop_run(0.005, integrator="semi_implicit_euler")
    print(f"semi-implicit Euler, worst abs error over 1 s: {coarse} (h=10 ms), {fine} (h=5 ms)")
    for name in coarse:
        assert 1.7 < coarse[name] / fine[name] < 2.3, name
    # 1 s of open-loop tumbling with random thrusts (the hardest case): measured 0.17 m.
    assert coarse["position"] < 0.25


def test_semi_implicit_euler_closed_loop_tracks_like_rk4():
    traces = {}
    for integrator in ("rk4", "semi_implicit_euler"):
        b = QuadrotorBatch(1, integrator=integrator)
        b.reset(np.zeros((1, 3)), np.zeros(1))
        trace = []
        for k in range(400):
            cmd = np.array([[2.0, -1.0, 0.5]]) if k < 200 else np.array([[-1.0, 1.0, 0.0]])
            b.step(cmd)
            trace.append(b.velocity[0].copy())
        traces[integrator] = np.array(trace)
    diff = np.abs(traces["rk4"] - traces["semi_implicit_euler"]).max()
    print(f"closed loop, RK4 vs semi-implicit Euler (h = 10 ms): max velocity difference {diff}")
    assert diff < 0.05


def test_more_vehicles_than_memory_holds_are_refused_by_count():
    with pytest.raises(ValueError, match=r"num_envs must be in \[1, 1048576\]"):
        QuadrotorBatch(2**50)
    assert QuadrotorBatch(1).substeps(float("nan")) > 1000  # a NaN step is never one substep
