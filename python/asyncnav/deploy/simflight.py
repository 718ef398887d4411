"""A ForestNav episode as a vehicle's raw streams: odometry every control tick, LiDAR point
clouds at the sensor's rate after their processing latency, and velocity commands in.

:class:`SimulatedFlight` is what a real drone gives the flight runtime, made by the
simulator: trial ``trial`` of ``seed`` is the world an evaluation's trial meets
(:mod:`asyncnav.evaluation.trials`); the vehicle, its collisions and the episode's outcome are
the env's (a one-env :class:`~asyncnav.envs.nav.ForestNavVectorEnv`), and the clouds are scans
of the same forest by :class:`asyncnav.Lidar` (Mid-360-like by default) at the vehicle's pose
at each frame's measurement time, body-frame points, delivered at the first tick at or after
measurement + latency (uniform in the env's latency range). :func:`fly_in_process` flies it
with a :class:`~asyncnav.deploy.runtime.FlightRuntime` directly, the reference for the same
flight over ROS 2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from asyncnav import _core
from asyncnav.deploy.runtime import Decision, FlightRuntime, Odometry
from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.evaluation.evaluate import eval_env_kwargs
from asyncnav.spec import NAV_DEFAULTS, STATE, TABLE_I_SPEED, V_MAX, Outcome


@dataclass(frozen=True)
class Cloud:
    """A LiDAR frame: ``points`` (N, 3) float32 m in the sensor (body) frame, measured at
    ``stamp`` s, usable from ``delivery`` s."""

    stamp: float
    delivery: float
    points: np.ndarray


@dataclass(frozen=True)
class FlightResult:
    """How a flight ended: ``outcome`` (an :class:`~asyncnav.spec.Outcome` name, lower
    case), its ``duration`` (s), ``mean_speed`` (m/s) and the decisions made."""

    outcome: str
    duration: float
    mean_speed: float
    decisions: int


class SimulatedFlight:
    """Trial ``trial`` of the worlds of ``seed`` at ``density`` (prisms per m^2), asked to
    fly ``speed`` (m/s), with a ``lidar`` ("mid360" or "grid") at ``perception_hz``.
    ``env_kwargs`` go to the env (ForestNav keywords)."""

    def __init__(
        self,
        *,
        seed: int = 0,
        trial: int = 0,
        density: float = float(NAV_DEFAULTS["density"]),
        speed: float = TABLE_I_SPEED,
        lidar: str = "mid360",
        perception_hz: float = float(NAV_DEFAULTS["perception_hz"]),
        **env_kwargs: Any,
    ):
        kwargs = eval_env_kwargs(
            timing="async",
            perception_hz=perception_hz,
            density=density,
            speed=speed,
            lidar=lidar,
            **env_kwargs,
        )
        self.env = ForestNavVectorEnv(1, seed=seed, trial_streams=(trial, trial + 1), **kwargs)
        self.obs, self.info = self.env.reset(seed=seed)
        self.dt = float(self.env.batch.control_dt)
        self.frame_period = 1.0 / perception_hz
        latency = env_kwargs.get("latency", NAV_DEFAULTS["latency"])
        self._latency = (float(latency[0]), float(latency[1]))
        # The env's sensor: a native frame's rays at every rate (NavConfig::fitted_lidar).
        native = _core.Lidar(lidar).rays_per_frame
        self.lidar = _core.Lidar(
            lidar, rate_hz=perception_hz, points_per_second=native * perception_hz, seed=seed
        )
        self.world = _core.World.from_boxes(self.env.batch.boxes(0))
        self.start, self.goal = (np.asarray(p, float) for p in self.env.batch.start_goal(0))
        self._rng = np.random.default_rng([seed, trial])
        self.time = 0.0
        self.ticks = 0
        self._next_frame = 0.0
        self._in_flight: list[Cloud] = []
        self.done = False
        self.result: FlightResult | None = None

    @property
    def desired_speed(self) -> float:
        return float(self.obs["state"][0, STATE.desired_speed][0])

    def odometry(self) -> Odometry:
        """The vehicle's odometry now (stamp :attr:`time`)."""
        s = self.obs["state"][0]
        return Odometry.checked(
            self.time,
            self.info["position"][0],
            s[STATE.quaternion],
            s[STATE.velocity],
            s[STATE.angular_velocity],
        )

    def clouds(self) -> list[Cloud]:
        """The frames measured up to now (scanned at their measurement time) whose delivery
        is due by now, oldest first."""
        while self._next_frame <= self.time + 1e-9:
            odom = self.odometry()
            points = self.lidar.scan(self.world, odom.position, odom.quaternion, self.time)
            latency = self._rng.uniform(*self._latency)
            self._in_flight.append(Cloud(self.time, self.time + latency, points))
            self._next_frame += self.frame_period
        due = [c for c in self._in_flight if c.delivery <= self.time + 1e-9]
        self._in_flight = [c for c in self._in_flight if c.delivery > self.time + 1e-9]
        return due

    def step(self, velocity_heading) -> bool:
        """Fly one control tick with the command (3,) m/s in the heading frame; True once the
        episode has ended (:attr:`result` then says how)."""
        if self.done:
            raise RuntimeError("the flight has ended")
        command = np.asarray(velocity_heading, dtype=np.float32).reshape(1, 3)
        if not np.isfinite(command).all():
            raise ValueError(f"velocity command must be finite, got {velocity_heading!r}")
        action = np.clip(command / np.asarray(V_MAX, np.float32), -1.0, 1.0)
        self.obs, _, terminated, truncated, self.info = self.env.step(action)
        self.time += self.dt
        self.ticks += 1
        if terminated[0] or truncated[0]:
            self.done = True
            self.result = FlightResult(
                outcome=Outcome(int(self.info["outcome"][0])).name.lower(),
                duration=float(self.info["duration"][0]),
                mean_speed=float(self.info["mean_speed"][0]),
                decisions=self.ticks,
            )
        return self.done


def fly_in_process(
    runtime: FlightRuntime, flight: SimulatedFlight, on_decision=None
) -> FlightResult:
    """Fly ``flight`` to its end with ``runtime`` called directly: each tick, the clouds due
    go to :meth:`~FlightRuntime.on_cloud`, then the odometry, then the decision's
    heading-frame command flies the tick. ``on_decision(decision)`` sees every decision."""
    runtime.set_goal(flight.goal)
    while not flight.done:
        for cloud in flight.clouds():
            runtime.on_cloud(cloud.points, cloud.stamp, flight.time)
        runtime.on_odometry(flight.odometry())
        decision: Decision = runtime.step(flight.time)
        if on_decision is not None:
            on_decision(decision)
        flight.step(decision.velocity_heading)
    assert flight.result is not None
    return flight.result
