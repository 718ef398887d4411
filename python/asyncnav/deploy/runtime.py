"""The flight runtime: a trained policy on a vehicle's clocks, without middleware.

Two paths meet in :class:`FlightRuntime`, as on the drone:

- perception, whenever a LiDAR frame arrives (:meth:`FlightRuntime.on_cloud`): the points,
  in the LiDAR's frame with their measurement time, are moved by the mount into the frame
  the policy was trained to see (body axes, origin at its training ``lidar_offset``),
  pillarised (paper Eq. 1-2) and encoded into the feature z, which replaces the previous one;
- control, at 100 Hz (:meth:`FlightRuntime.step`): the latest odometry and goal make the
  17-d state, the age of the latest feature is its AoI on the clock the stamps use, and the
  policy's action becomes a velocity command in the heading frame (and in the world frame,
  the setpoint a PX4 or MAVROS bridge takes), yaw held.

Fail-safes, each counted in :attr:`FlightRuntime.counters` and named in the decision's
``override``: no feature yet, or one older than ``max_perception_age_s`` -> brake and hover
(zero velocity); no odometry, or odometry older than ``max_odometry_age_s`` -> hold (zero
velocity: the flight controller's own estimator keeps the vehicle in place); an empty,
NaN-filled or malformed cloud -> skipped; a frame stamped in the future or not after the last
accepted one -> dropped; the clock going back by more than ``clock_jump_s`` (a restarted
simulation, a looped bag) -> everything stamped on the old time line is dropped. Every
decision can be written to a CSV log (:class:`~asyncnav.deploy.log.DecisionLog`).

Every method is safe to call from two threads (a perception thread and a control thread):
the shared state is swapped under a lock, and the networks run outside it.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from asyncnav import _core
from asyncnav.deploy.backends import PolicyBackend, open_backend
from asyncnav.deploy.log import DecisionLog
from asyncnav.geometry import heading_rotation, quaternion_matrix
from asyncnav.spec import DEFAULT_GRID, STATE, STATE_DIM, TABLE_I_SPEED, V_MAX

logger = logging.getLogger(__name__)

#: Names of :attr:`Decision.override`: why the policy's command was replaced ("" when not).
OVERRIDES = (
    "no_perception",
    "stale_perception",
    "no_odometry",
    "stale_odometry",
    "no_goal",
    "goal_reached",
    "shield",
)


@dataclass(frozen=True)
class Mount:
    """Pose of the LiDAR on the body: ``rotation`` (w, x, y, z) body-from-sensor, and
    ``translation`` (m), the sensor's origin in the body frame."""

    rotation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        q, t = np.asarray(self.rotation, float), np.asarray(self.translation, float)
        if q.shape != (4,) or not np.isfinite(q).all() or not np.linalg.norm(q) > 0:
            raise ValueError(f"mount rotation must be a nonzero quaternion (w, x, y, z), got {q}")
        if t.shape != (3,) or not np.isfinite(t).all():
            raise ValueError(f"mount translation must be 3 finite metres, got {t}")


@dataclass(frozen=True)
class RuntimeConfig:
    """The runtime's settings (SI units; times on the stamps' clock)."""

    #: The desired speed the policy is asked to fly, m/s (the state's v_des).
    desired_speed: float = TABLE_I_SPEED
    #: A feature older than this is stale: brake and hover.
    max_perception_age_s: float = 0.3
    #: Odometry older than this is missing: hold.
    max_odometry_age_s: float = 0.05
    #: A stamp later than now by more than this is from the future.
    future_tolerance_s: float = 0.002
    #: The clock moving back by more than this starts a new time line.
    clock_jump_s: float = 0.1
    #: Within this distance of the goal the vehicle hovers, m.
    goal_radius_m: float = 0.5
    #: The LiDAR's pose on this vehicle.
    mount: Mount = field(default_factory=Mount)
    #: Pass the policy's commands through the safety shield (:class:`asyncnav.safety.SafetyShield`).
    shield: bool = False

    def __post_init__(self) -> None:
        positive = ("max_perception_age_s", "max_odometry_age_s", "clock_jump_s")
        bad = [n for n in positive if not getattr(self, n) > 0]
        bad += [
            n
            for n in ("future_tolerance_s", "goal_radius_m", "desired_speed")
            if not getattr(self, n) >= 0
        ]
        if bad:
            raise ValueError(f"RuntimeConfig: {', '.join(bad)} out of range")


@dataclass(frozen=True)
class Odometry:
    """One odometry sample: ``position`` (m, world), ``quaternion`` (w, x, y, z, world from
    body), ``velocity`` (m/s, body frame) and ``angular_velocity`` (rad/s, body frame) at
    ``stamp`` (s). ROS's nav_msgs/Odometry carries the twist in the body (child) frame too."""

    stamp: float
    position: np.ndarray
    quaternion: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray

    @classmethod
    def checked(cls, stamp, position, quaternion, velocity, angular_velocity) -> Odometry:
        """An Odometry of the given values as float64 arrays; ValueError naming the field for
        a wrong shape, a non-finite value or a zero quaternion (normalised otherwise)."""
        fields = {
            "position": (position, 3),
            "quaternion": (quaternion, 4),
            "velocity": (velocity, 3),
            "angular_velocity": (angular_velocity, 3),
        }
        values = {}
        for name, (value, n) in fields.items():
            a = np.asarray(value, dtype=np.float64).reshape(-1)
            if a.shape != (n,) or not np.isfinite(a).all():
                raise ValueError(f"odometry {name} must be {n} finite numbers, got {value!r}")
            values[name] = a
        norm = np.linalg.norm(values["quaternion"])
        if not norm > 1e-6:
            raise ValueError(f"odometry quaternion must be nonzero, got {quaternion!r}")
        values["quaternion"] = values["quaternion"] / norm
        if not np.isfinite(stamp):
            raise ValueError(f"odometry stamp must be finite, got {stamp!r}")
        return cls(stamp=float(stamp), **values)


@dataclass(frozen=True)
class Decision:
    """One control tick: at ``stamp`` (s), the AoI (s; NaN without a feature) of the feature
    measured at ``frame_stamp``, on odometry of ``odometry_stamp``; the policy's ``action``
    (3,) in [-1, 1] (NaN where it was not run); the command sent, m/s, in the heading frame
    (``velocity_heading``) and the world frame (``velocity_world``), yaw held; ``override``
    (one of :data:`OVERRIDES`, "" when the policy's command went out unchanged)."""

    stamp: float
    aoi: float
    frame_stamp: float
    odometry_stamp: float
    action: np.ndarray
    velocity_heading: np.ndarray
    velocity_world: np.ndarray
    override: str


_NAN3 = np.full(3, np.nan)


@dataclass(frozen=True)
class _Feature:
    stamp: float
    z: np.ndarray
    image: np.ndarray


class FlightRuntime:
    """A policy (:func:`~asyncnav.deploy.backends.open_backend`'s sources: an export folder,
    a policy file, a checkpoint, a shipped name or a TEMPolicy) flying on real clocks.

    Call :meth:`set_goal`, feed :meth:`on_odometry` and :meth:`on_cloud` as data arrives, and
    :meth:`step` at the control rate; ``log`` (a path) writes every decision as CSV.
    """

    def __init__(
        self,
        policy,
        config: RuntimeConfig | None = None,
        *,
        log: str | Path | None = None,
        threads: int = 1,
    ):
        self.config = config or RuntimeConfig()
        self.backend: PolicyBackend = open_backend(policy, threads=threads)
        self.grid = DEFAULT_GRID
        mount = self.config.mount
        # Sensor frame -> the frame the policy saw in training: body axes, origin at the
        # training lidar_offset (float32, as the points are).
        rotation = quaternion_matrix(np.asarray(mount.rotation))
        shift = np.asarray(mount.translation) - np.asarray(self.backend.lidar_offset)
        self._mount_rotation = rotation.astype(np.float32)
        self._mount_shift = shift.astype(np.float32)
        self._moves_points = not (np.allclose(rotation, np.eye(3), atol=1e-12) and not shift.any())
        self._shield = None
        if self.config.shield:
            from asyncnav.safety import SafetyShield

            self._shield = SafetyShield(half_width=None)
        self.counters: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._feature: _Feature | None = None
        self._odometry: Odometry | None = None
        self._goal: np.ndarray | None = None
        # The command of the last decision and of the one before, as actions: a decision made
        # again for the same time (a lockstep simulator re-sending a tick) sees the same
        # previous action as the first.
        self._previous_action = np.zeros(3)
        self._action_before = np.zeros(3)
        self._decided_at = -np.inf
        self._last_now = -np.inf
        self._log = DecisionLog(log) if log is not None else None

    # --- inputs --------------------------------------------------------------------------

    def set_goal(self, position) -> None:
        """The goal, 3 finite metres in the world frame (ValueError otherwise)."""
        goal = np.asarray(position, dtype=np.float64).reshape(-1)
        if goal.shape != (3,) or not np.isfinite(goal).all():
            raise ValueError(f"goal must be 3 finite metres (world frame), got {position!r}")
        with self._lock:
            self._goal = goal

    def on_odometry(self, odometry: Odometry) -> bool:
        """Keep ``odometry`` (an :class:`Odometry`, see :meth:`Odometry.checked`) unless it
        is older than the one kept (counted as ``odometry_out_of_order``)."""
        with self._lock:
            if self._odometry is not None and odometry.stamp < self._odometry.stamp:
                self.counters["odometry_out_of_order"] += 1
                return False
            self._odometry = odometry
            return True

    def _skip(self, reason: str, detail: str) -> bool:
        """Count a skipped frame; the first of each reason is logged as a warning, the rest
        at debug level (a driver that repeats a fault would flood the log)."""
        self.counters[reason] += 1
        level = logging.WARNING if self.counters[reason] == 1 else logging.DEBUG
        logger.log(
            level, "LiDAR frame skipped (%s, %d so far): %s", reason, self.counters[reason], detail
        )
        return False

    def on_cloud(self, points, stamp: float, now: float) -> bool:
        """Encode a LiDAR frame: ``points`` (N, C >= 3) x, y, z in m in the LiDAR's frame
        (further columns, such as intensity, are ignored) measured at ``stamp``, arriving at
        ``now`` (both s, on the stamps' clock). Returns whether the frame was kept; a frame
        that cannot be used is skipped with a counted warning, never an exception: malformed
        (``cloud_malformed``), without a finite point (``cloud_empty``), stamped after
        ``now`` (``cloud_from_future``) or not after the last kept frame
        (``cloud_out_of_order``). Points with a non-finite coordinate are left out (Eq. 2
        ignores them)."""
        try:
            cloud = np.asarray(points, dtype=np.float32)
        except (TypeError, ValueError) as e:
            return self._skip("cloud_malformed", f"not a numeric array ({e})")
        if cloud.ndim != 2 or cloud.shape[1] < 3:
            return self._skip("cloud_malformed", f"expected (N, >=3) points, got {cloud.shape}")
        if not (np.isfinite(stamp) and np.isfinite(now)):
            return self._skip("cloud_malformed", f"stamp {stamp} / now {now} not finite")
        # pillarize ignores points with a non-finite coordinate; a frame needs one finite.
        if not np.isfinite(cloud[:, :3]).all(axis=1).any():
            return self._skip("cloud_empty", f"no finite point among {len(cloud)}")
        if stamp > now + self.config.future_tolerance_s:
            return self._skip("cloud_from_future", f"stamp {stamp:.4f} s > now {now:.4f} s")
        with self._lock:
            last = self._feature.stamp if self._feature is not None else -np.inf
        if stamp <= last:
            return self._skip("cloud_out_of_order", f"stamp {stamp:.4f} s <= {last:.4f} s")
        if self._moves_points:
            cloud = cloud[:, :3] @ self._mount_rotation.T + self._mount_shift
        image = _core.pillarize(cloud, self.grid)[None, None]
        z = self.backend.encode(image)[0]
        with self._lock:
            if self._feature is not None and stamp <= self._feature.stamp:
                return self._skip("cloud_out_of_order", "a newer frame was kept meanwhile")
            self._feature = _Feature(float(stamp), z, image[0])
            self.counters["frames"] += 1
        return True

    def latest_image(self) -> np.ndarray | None:
        """The pseudo-image (n_phi, n_theta) of the kept frame, m (None before one)."""
        with self._lock:
            return None if self._feature is None else self._feature.image[0].copy()

    # --- control -------------------------------------------------------------------------

    def _check_clock(self, now: float) -> None:
        """Start a new time line if the clock went back (caller holds the lock)."""
        if now < self._last_now - self.config.clock_jump_s:
            self.counters["clock_jumps"] += 1
            logger.warning(
                "clock went back %.3f s: dropping the old time line's data", self._last_now - now
            )
            self._feature, self._odometry = None, None
            self._previous_action, self._action_before = np.zeros(3), np.zeros(3)
            self._decided_at = -np.inf
        self._last_now = now

    def step(self, now: float) -> Decision:
        """The decision of the control tick at ``now`` (s, the stamps' clock)."""
        if not np.isfinite(now):
            raise ValueError(f"now must be a finite time in s, got {now!r}")
        cfg = self.config
        with self._lock:
            self._check_clock(now)
            feature, odometry, goal = self._feature, self._odometry, self._goal
            again = now == self._decided_at
            previous = (self._action_before if again else self._previous_action).copy()
        aoi = max(now - feature.stamp, 0.0) if feature is not None else np.nan
        override = ""
        if odometry is None:
            override = "no_odometry"
        elif now - odometry.stamp > cfg.max_odometry_age_s:
            override = "stale_odometry"
        elif goal is None:
            override = "no_goal"
        elif feature is None:
            override = "no_perception"
        elif aoi > cfg.max_perception_age_s:
            override = "stale_perception"
        action = _NAN3
        command = np.zeros(3)
        yaw_rotation = np.eye(2)
        if odometry is not None:
            r = quaternion_matrix(odometry.quaternion)
            yaw_rotation = heading_rotation(odometry.quaternion)
        if not override:
            offset_world = goal - odometry.position
            if np.linalg.norm(offset_world) <= cfg.goal_radius_m:
                override = "goal_reached"
            else:
                state = self._state(odometry, r.T @ offset_world, previous)
                action = self.backend.action(feature.z[None], state[None], np.array([aoi]))[0]
                action = np.clip(action.astype(np.float64), -1.0, 1.0)
                sent = action
                if self._shield is not None:
                    safe, changed = self._shield.filter(
                        action[None].astype(np.float32),
                        feature.image[None],
                        state[None],
                        np.array([aoi], np.float32),
                    )
                    if changed[0]:
                        override, sent = "shield", safe[0].astype(np.float64)
                command = sent * np.asarray(V_MAX)
        if override:
            self.counters[override] += 1
        with self._lock:
            if not again:
                self._action_before = self._previous_action
            self._previous_action = command / np.asarray(V_MAX)
            self._decided_at = now
        world = np.array([*(yaw_rotation @ command[:2]), command[2]])
        decision = Decision(
            stamp=float(now),
            aoi=float(aoi),
            frame_stamp=feature.stamp if feature is not None else np.nan,
            odometry_stamp=odometry.stamp if odometry is not None else np.nan,
            action=action,
            velocity_heading=command,
            velocity_world=world,
            override=override,
        )
        self.counters["decisions"] += 1
        if self._log is not None:
            self._log.write(decision)
        return decision

    def _state(self, odometry: Odometry, offset_body: np.ndarray, previous: np.ndarray):
        """The env's 17-d state (:data:`asyncnav.spec.STATE`) of an odometry sample."""
        state = np.zeros(STATE_DIM, dtype=np.float32)
        state[STATE.goal_offset] = offset_body
        state[STATE.quaternion] = odometry.quaternion
        state[STATE.velocity] = odometry.velocity
        state[STATE.angular_velocity] = odometry.angular_velocity
        state[STATE.previous_action] = previous
        state[STATE.desired_speed] = self.config.desired_speed
        return state

    def close(self) -> None:
        """Flush and close the decision log."""
        if self._log is not None:
            self._log.close()

    def __enter__(self) -> FlightRuntime:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
