"""A privileged kinodynamic planner: it knows the forest and flies a trajectory the vehicle can
follow, slowing only where the path bends or the way is tight.

The oracle of the evaluation tables and a teacher for imitation. Like
:class:`~asyncnav.pilots.ForestPlanner` it reads the true world of each env (prisms, shapes and
meshes at the route's height, start, goal) and the vehicle's true position, and its way is the
same Dijkstra cost-to-go over the world's clearance grid; unlike it, it plans for the vehicle's
response:

- **Path.** The grid path from the vehicle's cell to the goal (the flight band's edges, a
  vehicle radius inside them, count as walls), resampled every ``spacing`` m and
  pulled smooth by an elastic band that keeps ``clearance`` m from every prism where it can
  (:func:`~asyncnav.pilots.trajectory.smooth_path`).
- **Speed.** At each point the speed is capped at the desired speed, at sqrt(a_lat / curvature)
  on bends, and by the clearance (``slow_clearance``); a forward and a backward pass then
  bound the change of speed by a_lon (:func:`~asyncnav.pilots.trajectory.speed_profile`).
  a_lat and a_lon are ``accel_fraction`` of the horizontal acceleration the controller allows,
  g tan(max_tilt), read from the env's vehicle (``env.vehicle``).
- **Tracking.** The controller is a velocity loop of gain K_v (``env.vehicle.velocity_gain``):
  to first order v' = K_v (v_cmd - v). Commanding v_cmd = v_ref + a_ref / K_v therefore makes
  v follow v_ref without the loop's lag of 1 / K_v (0.45 s for the default vehicle); a_ref
  is read ``preview_s`` ahead (the attitude's own lag), and the cross-track error is fed back
  with gain ``cross_gain``. The plan is made again from where the vehicle is when
  it strays more than ``replan_error`` m from it.

A new episode of an env (autoreset included) shows as a new ``env.episode_id``; its plan is
then made afresh.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from asyncnav.geometry import quaternion_yaw, rotate_vectors
from asyncnav.pilots.planner import GridPathPlanner, _Plan, world_clearance
from asyncnav.pilots.trajectory import (
    ClearanceField,
    curvature,
    resample,
    smooth_path,
    speed_profile,
)
from asyncnav.spec import DESIRED_SPEED, STATE


@dataclass
class _Reference:
    """One env's trajectory: points (P, 2) world m, velocities (P, 2) m/s and accelerations
    (P, 2) m/s^2 of the reference at them, and the index the vehicle was last nearest."""

    episode: int
    points: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    plan: _Plan
    index: int = 0


@dataclass
class KinodynamicPlanner(GridPathPlanner):
    """Parameters (m, s, fractions) of the kinodynamic planner; the grid ones are
    :class:`~asyncnav.pilots.planner.GridPathPlanner`'s."""

    #: A way closer than 0.1 m beyond the vehicle's radius to a prism is taken only where
    #: there is no other.
    blocked_margin: float | None = 0.1
    #: Spacing of the trajectory's points, m.
    spacing: float = 0.1
    #: Clearance the elastic band keeps from the prisms where it can, beyond vehicle_radius.
    band_margin: float = 0.35
    #: The band may pull the path no closer than this beyond vehicle_radius to a prism.
    band_floor: float = 0.2
    band_iterations: int = 500
    #: Fraction of the controller's horizontal acceleration g tan(max_tilt) the plan uses on
    #: bends (a_lat) and to speed up and brake (a_lon): the rest is left for tracking.
    accel_fraction: float = 0.6
    #: Points either side of a point through which its curvature is read (3: over 0.6 m).
    curvature_baseline: int = 3
    #: Largest turn rate of the velocity's direction the plan asks for, rad/s (speed <=
    #: max_turn_rate / curvature): the velocity loop answers in about 1 / K_v, and a
    #: sharper turn at low speed is cut short by the lag more than the acceleration shows.
    max_turn_rate: float = 2.0
    #: The plan cruises at this times v_des: above 1 it makes up on straights for the time
    #: lost speeding up from rest and on bends, so that the episode's mean speed comes nearer
    #: v_des (the paper's policy flies 2.54 m/s where 2.5 are asked).
    cruise_factor: float = 1.0
    #: Speed falls linearly from v_des at slow_clearance (beyond vehicle_radius) to
    #: min_speed at the vehicle's radius.
    slow_clearance: float = 0.0
    min_speed: float = 1.0
    #: How far ahead the reference acceleration is read, s: the attitude loop's lag, by which
    #: the acceleration the vehicle gets trails the one its velocity loop asks for.
    preview_s: float = 0.15
    #: Cross-track feedback, 1/s.
    cross_gain: float = 2.0
    #: Plan again from where the vehicle is when it is farther than this from its plan, m.
    replan_error: float = 0.5
    #: Per env: the current trajectory; and all of them laid end to end (:meth:`_packed`;
    #: None after any was made).
    _references: dict[int, _Reference] = field(default_factory=dict, repr=False)
    _pack: tuple | None = field(default=None, repr=False)

    def reset(self) -> None:
        """Forget the trajectories of earlier flights."""
        self._references.clear()
        self._pack = None

    def _forest_plan(self, batch: Any, env: int) -> _Plan:
        """The cost-to-go field of env ``env``'s episode over the true world of ``batch``."""
        start, goal = (np.asarray(p, np.float64) for p in batch.start_goal(env))
        origin, shape = self.grid_frame(start, goal)
        reach = max(self.comfort, self.vehicle_radius + self.margin + self.band_margin) + 0.5
        clearance = world_clearance(batch, env, origin, self.cell, shape, reach)
        # The flight band's edges (|y - y_goal| = flight_half_width ends the flight) count
        # as walls a vehicle radius inside them: the path keeps its clearance from them as
        # from a prism's face, and the centre, which the rule is about, has the radius more.
        y = origin[1] + self.cell * np.arange(shape[0])
        edge = batch.flight_half_width - self.vehicle_radius - np.abs(y - goal[1])
        np.minimum(clearance, edge[:, None], out=clearance)
        return self.cost_to_go(clearance, origin, goal)

    def _grid_path(self, plan: _Plan, position: np.ndarray) -> np.ndarray:
        """The cells' centres (P, 2) from the vehicle's position to the goal along ``plan``,
        the position first and the goal last."""
        height, width = plan.clearance.shape
        cell = self._cell_of(plan.origin, position[:2], height, width)
        cells = [cell]
        while plan.next_cell[cells[-1]] >= 0 and len(cells) < height * width:
            cells.append(int(plan.next_cell[cells[-1]]))
        idx = np.asarray(cells)
        centres = plan.origin + self.cell * np.stack([idx % width, idx // width], axis=1)
        # Cells within two of the vehicle would put a kink (and so a stop) at the start.
        ahead = np.linalg.norm(centres - position[:2], axis=1) > 2 * self.cell
        ahead[np.argmax(ahead) :] = True
        return np.vstack([position[:2], centres[ahead], plan.goal[:2]])

    def trajectory(
        self, plan: _Plan, position: np.ndarray, speed: float, v_des: float, vehicle: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(points (P, 2), velocities (P, 2), accelerations (P, 2)) of the reference from
        ``position`` (3,) world at ``speed`` m/s to the plan's goal at up to ``v_des``, for
        the controller limits of ``vehicle`` (QuadrotorParams)."""
        field_ = ClearanceField(plan.clearance, plan.origin, self.cell)
        path = resample(self._grid_path(plan, position), self.spacing)
        path = smooth_path(
            path,
            field_,
            clearance=self.vehicle_radius + self.band_margin,
            floor=self.vehicle_radius + self.band_floor,
            iterations=self.band_iterations,
        )
        path = resample(path, self.spacing)
        a_max = self.accel_fraction * vehicle.gravity * np.tan(vehicle.max_tilt)
        kappa = curvature(path, self.curvature_baseline)
        kappa = np.maximum(kappa, 1e-9)
        cruise = self.cruise_factor * v_des
        limit = np.minimum.reduce(
            [np.full(len(path), cruise), np.sqrt(a_max / kappa), self.max_turn_rate / kappa]
        )
        if self.slow_clearance > 0:
            room = np.clip((field_.at(path) - self.vehicle_radius) / self.slow_clearance, 0, 1)
            limit = np.minimum(limit, self.min_speed + (cruise - self.min_speed) * room)
        speeds = speed_profile(self.spacing, limit, accel=a_max, start_speed=speed)
        d = np.gradient(path, axis=0)
        tangent = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
        velocity = speeds[:, None] * tangent
        # a = dv/dt between consecutive points, dt = ds / their mean speed (nonzero from a
        # standstill, where dv/ds v would be 0); the last point repeats its predecessor's.
        mean_speed = 0.5 * (speeds[:-1] + speeds[1:])
        acceleration = np.diff(velocity, axis=0) * (mean_speed / self.spacing)[:, None]
        acceleration = np.vstack([acceleration, acceleration[-1:]])
        # The differences of a path of grid cells spike at its kinks: averaged over the
        # curvature's baseline and held to the plan's bound, the feedforward asks for what
        # the vehicle can give.
        width = 2 * self.curvature_baseline + 1
        kernel = np.ones(width) / width
        acceleration = np.stack(
            [
                np.convolve(np.pad(a, width // 2, mode="edge"), kernel, "valid")
                for a in acceleration.T
            ],
            axis=1,
        )
        norm = np.linalg.norm(acceleration, axis=1, keepdims=True)
        acceleration *= np.minimum(1.0, a_max / np.maximum(norm, 1e-9))
        return path, velocity, acceleration

    def _reference_for(
        self, env: Any, n: int, position: np.ndarray, velocity: np.ndarray, v_des: float
    ) -> _Reference:
        episode = int(env.episode_id[n])
        ref = self._references.get(n)
        if ref is None or ref.episode != episode:
            plan = self._forest_plan(env.batch, n)
            ref = _Reference(
                episode, *self._trajectory_from(plan, position, velocity, v_des, env), plan
            )
            self._references[n] = ref
            self._pack = None
        return ref

    def _trajectory_from(
        self, plan: _Plan, position: np.ndarray, velocity: np.ndarray, v_des: float, env: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`trajectory` from ``position`` (3,) at the horizontal speed of ``velocity``
        (3,) world m/s, for ``env``'s vehicle."""
        speed = float(np.linalg.norm(velocity[:2]))
        return self.trajectory(plan, position, speed, v_des, env.vehicle)

    def _packed(self, refs: list[_Reference]) -> tuple[np.ndarray, ...]:
        """(offsets (N,), lengths (N,), points, velocities, accelerations (sum of lengths, 2),
        goals (N, 3)) of the envs' references laid end to end; built again only after a
        trajectory was made (which drops the last one)."""
        if self._pack is None:
            lengths = np.array([len(r.points) for r in refs])
            offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]])
            tracks = (np.concatenate([getattr(r, k) for r in refs]) for k in _TRACKS)
            goals = np.array([r.plan.goal for r in refs])
            self._pack = (offsets, lengths, *tracks, goals)
        return self._pack

    def _nearest(self, refs: list[_Reference], xy: np.ndarray) -> tuple[np.ndarray, ...]:
        """(index (N,) of each env's reference point nearest its position ``xy`` (N, 2) in a
        window from 5 points behind the last one to 80 ahead, its distance (N,) m)."""
        offsets, lengths, points, *_ = self._packed(refs)
        last = np.array([r.index for r in refs])
        window = np.clip(last[:, None] + _WINDOW, 0, lengths[:, None] - 1)
        distance = np.linalg.norm(points[offsets[:, None] + window] - xy[:, None], axis=2)
        k = np.argmin(distance, axis=1)
        rows = np.arange(len(refs))
        return window[rows, k], distance[rows, k]

    def act(self, obs: Mapping[str, np.ndarray], env: Any) -> np.ndarray:
        """Actions (N, 3) float32 in [-1, 1] for the envs of a ForestNavVectorEnv ``env``
        (the state's attitude, velocity and desired speed are read from ``obs``; the world,
        the start, the goal and the true position from ``env.batch``)."""
        positions = np.asarray(env.batch.info()["position"], np.float64)
        state = np.asarray(obs["state"], np.float64)
        quaternions = state[:, STATE.quaternion]
        velocities = rotate_vectors(quaternions, state[:, STATE.velocity])
        v_des = state[:, DESIRED_SPEED]
        refs = [
            self._reference_for(env, n, positions[n], velocities[n], float(v_des[n]))
            for n in range(len(state))
        ]
        index, error = self._nearest(refs, positions[:, :2])
        for n in np.flatnonzero(error > self.replan_error):
            refs[n].points, refs[n].velocity, refs[n].acceleration = self._trajectory_from(
                refs[n].plan, positions[n], velocities[n], float(v_des[n]), env
            )
            index[n] = 0
            self._pack = None
        for ref, i in zip(refs, index, strict=True):
            ref.index = int(i)
        offsets, lengths, points, velocity, acceleration, goals = self._packed(refs)
        here = offsets + index
        speed = np.linalg.norm(velocity[here], axis=1)
        preview = np.maximum(1, np.round(speed * self.preview_s / self.spacing).astype(int))
        ahead = offsets + np.minimum(index + preview, lengths - 1)
        gain = float(env.vehicle.velocity_gain[0])
        world = velocity[here] + acceleration[ahead] / gain
        world += self.cross_gain * (points[here] - positions[:, :2])
        at_end = index == lengths - 1  # at the end: straight at the goal
        cruise = self.cruise_factor * v_des[at_end, None]
        world[at_end] = cruise * _unit(goals[at_end, :2] - positions[at_end, :2])
        yaw = quaternion_yaw(quaternions)
        c, s = np.cos(yaw), np.sin(yaw)
        vz = np.clip(self.height_gain * (goals[:, 2] - positions[:, 2]), -1.0, 1.0)
        heading = [c * world[:, 0] + s * world[:, 1], -s * world[:, 0] + c * world[:, 1], vz]
        return self._action(np.stack(heading, axis=1))


#: The arrays of a reference the tracker reads, in :meth:`KinodynamicPlanner._packed` order.
_TRACKS = ("points", "velocity", "acceleration")
#: The nearest-point search window, from the last index.
_WINDOW = np.arange(-5, 80)


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows of v (M, 2) scaled to unit length (zero rows stay zero)."""
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.where(n > 1e-9, v / np.maximum(n, 1e-300), 0.0)
