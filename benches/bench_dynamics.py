"""ns per env-step of asyncnav.QuadrotorBatch vs a numpy implementation of the same model.

One env-step is one 100 Hz control step of one env: the Lee velocity controller once, then the
physics substeps. 4096 envs; asyncnav on 1 and 2 worker threads; 1, 2 and 4 substeps; both
integrators. The numpy reference (vectorised over envs, float32, structure of arrays) is
measured in the same run, checked to produce the same trajectories, and timed with RK4.

    python benches/bench_dynamics.py [--envs 4096] [--repeats 30]

Thread counts are set with asyncnav.set_num_threads and alternate repeat by repeat.
"""

import argparse
import os
import platform
import subprocess
import time

import numpy as np

import asyncnav

F32 = np.float32


class NumpyQuadrotors:
    """The asyncnav model (crates/dynamics: model.rs, controller.rs, mixer.rs) in numpy."""

    def __init__(self, n, params, physics_dt=0.01):
        p = params
        self.n = n
        self.physics_dt = physics_dt
        self.m = F32(p.mass)
        self.j = [F32(v) for v in p.inertia]
        self.arm = F32(p.arm_length)
        self.kf = F32(p.thrust_coefficient)
        self.km = F32(p.moment_coefficient)
        self.inv_tau = F32(1.0 / p.motor_time_constant)
        self.drag = [F32(v) for v in p.drag_linear]
        self.cq = F32(p.drag_quadratic)
        self.g = F32(p.gravity)
        self.t_max = F32(p.thrust_coefficient * p.max_rotor_speed**2)
        self.kv = [F32(v) for v in p.velocity_gain]
        self.ki = [F32(v) for v in p.integral_gain]
        self.i_lim = F32(p.integral_limit)
        self.k_ratio = [F32(a / r) for a, r in zip(p.attitude_gain, p.rate_gain, strict=True)]
        self.kw = [F32(v) for v in p.rate_gain]
        self.tan_tilt = F32(np.tan(p.max_tilt))
        self.max_rate = [F32(v) for v in p.max_rate]
        self.az_min = F32(p.min_vertical_accel_fraction * p.gravity)
        self.az_max = F32(0.9 * 4 * self.t_max / p.mass)
        self.yaw_ratio = F32(p.moment_coefficient / p.thrust_coefficient)
        z = np.zeros(n, F32)
        hover = np.sqrt(p.mass * p.gravity / (4 * p.thrust_coefficient)).astype(F32)
        # x: p(3) v(3) q(4) w(3) rotor speed(4), one (n,) array each
        self.x = [z.copy() for _ in range(17)]
        self.x[6][:] = 1.0
        for i in range(13, 17):
            self.x[i][:] = hover
        self.integral = [z.copy() for _ in range(3)]
        self.vm = [z.copy() for _ in range(3)]
        self.heading = [np.ones(n, F32), z.copy()]

    @staticmethod
    def rotation(qw, qx, qy, qz):
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz = qx * qy, qx * qz, qy * qz
        wx, wy, wz = qw * qx, qw * qy, qw * qz
        return (
            (1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)),
            (2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)),
            (2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)),
        )

    def derivative(self, x):
        """d/dt of the 13 rigid-body states (x holds the 17 with the rotor speeds)."""
        v = x[3:6]
        qw, qx, qy, qz = x[6:10]
        w0, w1, w2 = x[10:13]
        o2 = [o * o for o in x[13:17]]
        thrust = self.kf * (o2[0] + o2[1] + o2[2] + o2[3])
        lk = self.arm * self.kf
        tau = (
            lk * (o2[1] - o2[3]),
            lk * (o2[2] - o2[0]),
            self.km * (o2[0] - o2[1] + o2[2] - o2[3]),
        )
        b3 = (2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy))
        d = self.drag[0]  # isotropic default vehicle
        cqs = self.cq * np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) if self.cq else 0
        acc = [(b3[k] * thrust - d * v[k] - cqs * v[k]) / self.m for k in range(3)]
        acc[2] = acc[2] - self.g
        j = self.j
        jw = (j[0] * w0, j[1] * w1, j[2] * w2)
        gyro = (w1 * jw[2] - w2 * jw[1], w2 * jw[0] - w0 * jw[2], w0 * jw[1] - w1 * jw[0])
        return [
            *v,
            *acc,
            -0.5 * (qx * w0 + qy * w1 + qz * w2),
            0.5 * (qw * w0 + qy * w2 - qz * w1),
            0.5 * (qw * w1 + qz * w0 - qx * w2),
            0.5 * (qw * w2 + qx * w1 - qy * w0),
            (tau[0] - gyro[0]) / j[0],
            (tau[1] - gyro[1]) / j[1],
            (tau[2] - gyro[2]) / j[2],
        ]

    def rk4(self, x, cmd, h):
        """RK4 of the rigid body; the rotor speeds follow their held command exactly (as in
        model.rs): O(t + s) = cmd + (O(t) - cmd) exp(-s / tau_m) at each stage's time."""
        decay_half = F32(np.exp(-0.5 * h * self.inv_tau))
        decay = F32(np.exp(-h * self.inv_tau))
        gap = [x[13 + i] - cmd[i] for i in range(4)]
        o_mid = [g * decay_half + c for g, c in zip(gap, cmd, strict=True)]
        o_end = [g * decay + c for g, c in zip(gap, cmd, strict=True)]

        def at(k, c, o):
            return [a + F32(c) * b for a, b in zip(x[:13], k, strict=True)] + o

        k1 = self.derivative(x)
        k2 = self.derivative(at(k1, 0.5 * h, o_mid))
        k3 = self.derivative(at(k2, 0.5 * h, o_mid))
        k4 = self.derivative(at(k3, h, o_end))
        h6 = F32(h / 6)
        out = [
            a + (b + 2 * (c + d) + e) * h6
            for a, b, c, d, e in zip(x[:13], k1, k2, k3, k4, strict=True)
        ] + o_end
        inv = 1 / np.sqrt(out[6] ** 2 + out[7] ** 2 + out[8] ** 2 + out[9] ** 2)
        for i in range(6, 10):
            out[i] = out[i] * inv
        return out

    def control(self, vc, dt):
        x = self.x
        r = self.rotation(*x[6:10])
        v = x[3:6]
        w = x[10:13]
        hx, hy = self.heading
        bx, by = r[0][0], r[1][0]
        bn = np.sqrt(bx * bx + by * by)
        inv = 1 / np.maximum(bn, F32(1e-3))
        level = bn > 1e-3
        cx = np.where(level, bx * inv, hx)
        cy = np.where(level, by * inv, hy)
        v_des = (cx * vc[:, 0] - cy * vc[:, 1], cy * vc[:, 0] + cx * vc[:, 1], vc[:, 2])
        e = [v[k] - v_des[k] for k in range(3)]
        d = self.drag[0]
        a = [(d * v[k]) / self.m - self.kv[k] * e[k] - self.integral[k] for k in range(3)]
        az_raw = a[2] + self.g
        az = np.clip(az_raw, self.az_min, self.az_max)
        horiz = np.sqrt(a[0] * a[0] + a[1] * a[1])
        horiz_max = az * self.tan_tilt
        shrink = np.minimum(horiz_max / np.maximum(horiz, F32(1e-12)), F32(1))
        acc = (a[0] * shrink, a[1] * shrink, az)
        limited = (horiz > horiz_max, horiz > horiz_max, az_raw != az)
        vm = self.vm
        am = [self.kv[k] * (v_des[k] - vm[k]) for k in range(3)]
        amz = np.clip(am[2], F32(0.9) * self.az_min - self.g, F32(0.9) * self.az_max - self.g)
        am_h = np.sqrt(am[0] ** 2 + am[1] ** 2)
        am_shrink = np.minimum(
            (amz + self.g) * (F32(0.9) * self.tan_tilt) / np.maximum(am_h, F32(1e-12)), F32(1)
        )
        am = (am[0] * am_shrink, am[1] * am_shrink, amz)
        for k in range(3):
            di = self.ki[k] * (v[k] - vm[k]) * F32(dt)
            nxt = np.clip(self.integral[k] + di, -self.i_lim, self.i_lim)
            freeze = limited[k] & ~(di * self.integral[k] < 0)
            self.integral[k] = np.where(freeze, self.integral[k], nxt)
            vm[k] = vm[k] + am[k] * F32(dt)
        force = [acc[k] * self.m for k in range(3)]
        collective = force[0] * r[0][2] + force[1] * r[1][2] + force[2] * r[2][2]
        fn = 1 / np.sqrt(force[0] ** 2 + force[1] ** 2 + force[2] ** 2)
        b3d = [f * fn for f in force]
        b2 = (-b3d[2] * hy, b3d[2] * hx, b3d[0] * hy - b3d[1] * hx)
        bn2 = 1 / np.sqrt(b2[0] ** 2 + b2[1] ** 2 + b2[2] ** 2)
        b2d = [c * bn2 for c in b2]
        b1d = (
            b2d[1] * b3d[2] - b2d[2] * b3d[1],
            b2d[2] * b3d[0] - b2d[0] * b3d[2],
            b2d[0] * b3d[1] - b2d[1] * b3d[0],
        )

        def col_dot(b, j):
            return b[0] * r[0][j] + b[1] * r[1][j] + b[2] * r[2][j]

        e_r = (
            0.5 * (col_dot(b3d, 1) - col_dot(b2d, 2)),
            0.5 * (col_dot(b1d, 2) - col_dot(b3d, 0)),
            0.5 * (col_dot(b2d, 0) - col_dot(b1d, 1)),
        )
        jw = [self.j[k] * w[k] for k in range(3)]
        gyro = (
            w[1] * jw[2] - w[2] * jw[1],
            w[2] * jw[0] - w[0] * jw[2],
            w[0] * jw[1] - w[1] * jw[0],
        )
        tau = []
        for k in range(3):
            w_ref = np.clip(-self.k_ratio[k] * e_r[k], -self.max_rate[k], self.max_rate[k])
            tau.append(self.kw[k] * (w_ref - w[k]) + gyro[k])
        t_max = self.t_max
        dx = tau[0] * (0.5 / self.arm)
        dy = tau[1] * (0.5 / self.arm)
        spread = np.maximum(np.abs(dx), np.abs(dy))
        fit = np.minimum((0.5 * t_max) / np.maximum(spread, F32(1e-12)), F32(1))
        dx, dy, a_ = dx * fit, dy * fit, spread * fit
        base = np.minimum(np.maximum(collective * F32(0.25), a_), t_max - a_)
        t = (base - dy, base + dx, base + dy, base - dx)
        up = np.maximum(np.minimum.reduce([t_max - t[0], t_max - t[2], t[1], t[3]]), F32(0))
        down = np.maximum(np.minimum.reduce([t[0], t[2], t_max - t[1], t_max - t[3]]), F32(0))
        y = np.minimum(np.maximum(tau[2] * (0.25 / self.yaw_ratio), -down), up)
        thrusts = (t[0] + y, t[1] - y, t[2] + y, t[3] - y)
        return [np.sqrt(np.clip(ti, 0, t_max) / self.kf) for ti in thrusts]

    def step(self, velocity_cmd, dt=0.01):
        cmd = self.control(velocity_cmd, dt)
        substeps = max(1, round(dt / self.physics_dt))
        h = dt / substeps
        for _ in range(substeps):
            self.x = self.rk4(self.x, cmd, h)

    @property
    def velocity(self):
        return np.stack(self.x[3:6], axis=1)


def commands(n, k):
    rng = np.random.default_rng(k)
    return rng.uniform(-2, 2, (n, 3)).astype(F32)


def time_per_env_step(step, n, repeats, inner, warmup=3):
    cmds = [commands(n, k) for k in range(4)]
    for k in range(warmup):
        step(cmds[k % 4])
    times = []
    for r in range(repeats):
        t0 = time.perf_counter()
        for k in range(inner):
            step(cmds[(r + k) % 4])
        times.append((time.perf_counter() - t0) / inner)
    return [float(np.median(times)) / n * 1e9, float(np.min(times)) / n * 1e9]


def measure_asyncnav(n, repeats, thread_counts=(1, 2)):
    """{threads: {"integrator/substeps": [median, best] ns per env-step}}.

    The thread counts alternate repeat by repeat (each block of 50 steps after 10 warm-up steps
    on a fresh pool, so that its new worker is running), so a drift of this shared machine's
    speed hits both counts alike.
    """
    out = {t: {} for t in thread_counts}
    for integrator in ("rk4", "semi_implicit_euler"):
        for substeps in (1, 2, 4):
            b = asyncnav.QuadrotorBatch(n, physics_dt=0.01 / substeps, integrator=integrator)
            samples = {t: [] for t in thread_counts}
            for _ in range(repeats):
                for t in thread_counts:
                    asyncnav.set_num_threads(t)
                    samples[t].append(time_per_env_step(b.step, n, 1, 50, warmup=10)[0])
            for t in thread_counts:
                out[t][f"{integrator}/{substeps}"] = [
                    float(np.median(samples[t])),
                    float(np.min(samples[t])),
                ]
    return out


def check_same_model(n=64, steps=150):
    """Max |v_asyncnav - v_numpy| after `steps` control steps of random commands."""
    params = asyncnav.QuadrotorParams()
    b = asyncnav.QuadrotorBatch(n, params=params)
    ref = NumpyQuadrotors(n, params)
    worst = 0.0
    for k in range(steps):
        cmd = commands(n, k // 50)
        b.step(cmd)
        ref.step(cmd)
        worst = max(worst, float(np.abs(b.velocity - ref.velocity).max()))
    return worst


def lscpu_model():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        return next(
            line.split(":", 1)[1].strip() for line in out.splitlines() if "Model name" in line
        )
    except (OSError, subprocess.CalledProcessError, StopIteration):
        return platform.processor()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args()

    n = args.envs
    diff = check_same_model()
    print(f"same model: max |v_asyncnav - v_numpy| over 1.5 s of random commands = {diff:.2e} m/s")
    results = measure_asyncnav(n, args.repeats)
    numpy_ns = {}
    for substeps in (1, 2, 4):
        ref = NumpyQuadrotors(n, asyncnav.QuadrotorParams(), physics_dt=0.01 / substeps)
        numpy_ns[substeps] = time_per_env_step(ref.step, n, max(5, args.repeats // 3), 3)

    print(f"machine: {lscpu_model()}, nproc {os.cpu_count()}; {n} envs; ns per env-step")
    print(f"asyncnav.QuadrotorBatch.step vs numpy (RK4 reference), {args.repeats} repeats")
    for stat, col in (("median", 0), ("best", 1)):
        print(f"\n{stat}:")
        print(
            f"{'config':<32}{'numpy':>9}{'1 thread':>10}{'2 threads':>11}"
            f"{'numpy/1t':>10}{'1t/2t':>7}"
        )
        for key in results[1]:
            integrator, substeps = key.split("/")
            one, two = results[1][key][col], results[2][key][col]
            np_ns = numpy_ns[int(substeps)][col]
            print(
                f"{integrator + ', substeps ' + substeps:<32}{np_ns:>9.1f}{one:>10.2f}"
                f"{two:>11.2f}{np_ns / one:>10.1f}{one / two:>7.2f}"
            )
        for integrator in ("rk4", "semi_implicit_euler"):
            base = results[1][f"{integrator}/1"][col]
            rel = ", ".join(
                f"{s}: {results[1][f'{integrator}/{s}'][col] / base:.2f}" for s in (1, 2, 4)
            )
            print(f"{integrator} cost vs substeps, 1 thread, relative to 1 substep: {rel}")


if __name__ == "__main__":
    main()
