"""A privileged planner: it knows the whole forest and flies the cheapest path to the goal.

It reads the true world of each env (its prism boxes, start and goal) and the vehicle's true
position, which no deployed policy has; that makes it a *teacher* for imitation (the student
learns its actions from the LiDAR image; see :mod:`asyncnav.learning.imitation`), in the manner
of the privileged experts of learned high-speed flight (Loquercio et al., 2021), and an upper
reference for the evaluation tables.

Per episode it rasterises the forest's footprint at flight height into a grid of ``cell`` m,
computes each cell's clearance (2-D distance to the nearest prism; the prisms are vertical and
taller than the flight corridor, so 2-D is exact there) and the cost-to-go of every cell by
Dijkstra from the goal, where a step costs its length times a penalty that grows as the
clearance falls below ``comfort``. Per control step it follows that path ``look_ahead`` m ahead
and commands that direction in the heading frame at the desired speed, slower near prisms.

With ``sensor_range`` set it knows only the prisms in view (the front half-plane within that
range, plus those within ``memory_radius``) and replans every ``replan_s``, so that its choice
of way depends on what the student's image shows; the forest's grid clearance is computed per
box in a window (:func:`grid_clearance`), which makes a replan a few milliseconds.

The grid's half_width is 4.5 m round the goal's y, inside the env's default band of 5 m: set it
to suit another ``flight_half_width`` (and keep ``lateral`` <= half_width / 2, or the start lies
off the grid). Wider margins (``margin``, ``comfort``, ``penalty``) and knowing only what is in
view both cost the planner success; BENCHMARKS.md has the figures.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from asyncnav import _core
from asyncnav.geometry import quaternion_yaw
from asyncnav.spec import DESIRED_SPEED, NAV_DEFAULTS, STATE, V_MAX


def box_clearance(boxes: np.ndarray, points: np.ndarray) -> np.ndarray:
    """2-D distance (P,) from points (P, 2) to the nearest footprint of boxes (M, 7) =
    (cx, cy, cz, sx, sy, sz, yaw), negative inside one; +inf with no boxes."""
    best = np.full(len(points), np.inf)
    for cx, cy, _, sx, sy, _, yaw in np.asarray(boxes, np.float64):
        c, s = np.cos(yaw), np.sin(yaw)
        dx, dy = points[:, 0] - cx, points[:, 1] - cy
        qx = np.abs(c * dx + s * dy) - 0.5 * sx
        qy = np.abs(-s * dx + c * dy) - 0.5 * sy
        outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        inside = np.minimum(np.maximum(qx, qy), 0.0)
        np.minimum(best, outside + inside, out=best)
    return best


def grid_clearance(
    boxes: np.ndarray, origin: np.ndarray, cell: float, shape: tuple[int, int], reach: float
) -> np.ndarray:
    """:func:`box_clearance` at the centres of a grid (H, W) = ``shape`` whose cell (0, 0) is
    centred on ``origin`` (x, y) and row i, column j lie at origin + cell (j, i), computed only
    in each box's window of ``reach`` (m): exact wherever it is below reach, >= reach (or +inf)
    elsewhere. The planner needs no more, and a box touches a few hundred cells, not all."""
    height, width = shape
    best = np.full(shape, np.inf)
    for box in np.asarray(boxes, np.float64):
        extent = 0.5 * np.hypot(box[3], box[4]) + reach
        (j0, i0), (j1, i1) = (
            np.rint((box[:2] + sign * extent - origin) / cell).astype(int) for sign in (-1, 1)
        )
        if j1 < 0 or i1 < 0 or j0 >= width or i0 >= height:
            continue  # the box's window lies outside the grid
        j0, i0, j1, i1 = max(j0, 0), max(i0, 0), min(j1, width - 1), min(i1, height - 1)
        jj, ii = np.meshgrid(np.arange(j0, j1 + 1), np.arange(i0, i1 + 1))
        centres = origin + cell * np.stack([jj.ravel(), ii.ravel()], axis=1)
        window = best[i0 : i1 + 1, j0 : j1 + 1]
        np.minimum(window, box_clearance(box[None], centres).reshape(window.shape), out=window)
    return best


def world_clearance(
    batch: Any, env: int, origin: np.ndarray, cell: float, shape: tuple[int, int], reach: float
) -> np.ndarray:
    """:func:`grid_clearance` of env ``env``'s prisms; where its world also holds shapes or
    meshes, the lesser of that and the world's distance to its obstacles (the ground and the
    movers left out) at the cells' centres at the route's height: the planners plan in the
    plane the route flies in, round what stands still."""
    clearance = grid_clearance(batch.boxes(env), origin, cell, shape, reach)
    world = batch.world(env).without_movers()  # the plan is of the static world
    if world.shapes or world.num_triangles:
        z = float(batch.start_goal(env)[0][2])
        ii, jj = np.indices(shape)
        centres = origin + cell * np.stack([jj.ravel(), ii.ravel()], axis=1)
        points = np.column_stack([centres, np.full(len(centres), z)]).astype(np.float32)
        np.minimum(clearance, world.distance(points, ground=False).reshape(shape), out=clearance)
    return clearance


@dataclass
class _Plan:
    origin: np.ndarray  # (2,) world x, y of cell (0, 0)'s centre
    clearance: np.ndarray  # (H, W) m
    next_cell: np.ndarray  # (H * W,) the neighbour one step nearer the goal (-9999 at it)
    goal: np.ndarray  # (3,)


@dataclass
class GridPathPlanner:
    """The part the grid planners share (m, s): a grid over the start-goal box, a cost-to-go
    field over a clearance grid by Dijkstra from the goal, and the look-ahead tracking of it.
    :class:`ForestPlanner` fills the clearance from the true prisms,
    :class:`~asyncnav.pilots.mapping.MappingPlanner` from a map of the LiDAR frames."""

    cell: float = 0.1
    #: The env's vehicle radius.
    vehicle_radius: float = float(NAV_DEFAULTS["vehicle_radius"])
    #: Cells closer than vehicle_radius + margin to a prism cost ``tight_cost`` per m.
    margin: float = 0.3
    tight_cost: float = 50.0
    #: Cells closer than vehicle_radius + blocked_margin cost ``blocked_cost`` per m: a way
    #: through them is taken only where there is no other (None: no such cells).
    blocked_margin: float | None = None
    blocked_cost: float = 1e4
    #: Below this clearance a step costs up to 1 + penalty times its length.
    comfort: float = 1.5
    penalty: float = 6.0
    #: Distance along the path the pilot aims at: look_ahead_s at the desired speed, >= 1 m.
    look_ahead_s: float = 0.8
    #: Speed falls linearly from v_des at slow_clearance to min_speed_fraction x v_des at
    #: vehicle_radius + margin.
    slow_clearance: float = 0.9
    min_speed_fraction: float = 0.5
    #: The grid covers the start-goal box plus this much in x, and y within half_width of the
    #: goal's: inside ForestNav's flight area (|y - y_goal| <= 5 m), with room for overshoot.
    x_margin: float = 2.0
    half_width: float = 4.5
    height_gain: float = 1.5
    #: Action scale of the env (heading-frame m/s per unit action).
    v_max: tuple[float, float, float] = V_MAX

    def grid_frame(self, start: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, tuple[int, int]]:
        """(origin (2,) world x, y of cell (0, 0)'s centre, shape (H, W)) of the grid of an
        episode from ``start`` to ``goal`` (3,) world: row i, column j lie at origin + cell
        (j, i)."""
        x0 = min(start[0], goal[0]) - self.x_margin
        x1 = max(start[0], goal[0]) + self.x_margin
        width = round((x1 - x0) / self.cell) + 1
        height = round(2 * self.half_width / self.cell) + 1
        return np.array([x0, goal[1] - self.half_width]), (height, width)

    def cost_to_go(self, clearance: np.ndarray, origin: np.ndarray, goal: np.ndarray) -> _Plan:
        """The plan of a clearance grid (H, W) m whose cell (0, 0) is centred on ``origin``
        (2,): every cell's next step towards ``goal`` (3,) by Dijkstra from the goal's cell,
        a step costing its length times 1 + penalty x (shortfall below comfort)^2,
        ``tight_cost`` below vehicle_radius + margin, or ``blocked_cost`` below
        vehicle_radius + blocked_margin (8-connected; the search runs in
        Rust, ``asyncnav._core.grid_cost_to_go``)."""
        height, width = clearance.shape
        clearance = clearance.ravel()
        tight = self.vehicle_radius + self.margin
        short = np.clip((self.comfort - clearance) / self.comfort, 0.0, 1.0)
        cost = np.where(clearance < tight, self.tight_cost, 1.0 + self.penalty * short**2)
        if self.blocked_margin is not None:
            blocked = clearance < self.vehicle_radius + self.blocked_margin
            cost = np.where(blocked, self.blocked_cost, cost)
        goal_cell = self._cell_of(origin, goal[:2], height, width)
        next_cell = _core.grid_cost_to_go(cost.reshape(height, width), self.cell, goal_cell)
        return _Plan(origin, clearance.reshape(height, width), next_cell, np.asarray(goal))

    def _cell_of(self, origin: np.ndarray, xy: np.ndarray, height: int, width: int) -> int:
        j, i = np.clip(np.rint((xy - origin) / self.cell).astype(int), 0, [width - 1, height - 1])
        return int(i * width + j)

    def _action(self, commands: np.ndarray) -> np.ndarray:
        """Heading-frame velocity commands (N, 3) m/s as actions (N, 3) float32 in [-1, 1]."""
        return np.clip(commands / np.asarray(self.v_max), -1.0, 1.0).astype(np.float32)

    def _target_cell(self, plan: _Plan, here: int, steps: int) -> int:
        """The cell the tracker aims at from cell ``here`` (the vehicle's): ``steps`` cells
        along the plan, or the goal's if nearer."""
        cell = here
        for _ in range(steps):
            nxt = plan.next_cell[cell]
            if nxt < 0:
                break
            cell = nxt
        return cell

    def _act_one(self, plan: _Plan, position: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The heading-frame velocity command (3,) m/s from ``position`` (3,) world along
        ``plan``: towards the path look_ahead_s ahead at the state's v_des, slower where the
        clearance of the vehicle's cell is low; height towards the goal's."""
        height, width = plan.clearance.shape
        v_des = state[DESIRED_SPEED]
        here = self._cell_of(plan.origin, position[:2], height, width)
        clearance = plan.clearance.ravel()[here]
        steps = round(max(1.0, self.look_ahead_s * v_des) / self.cell)
        cell = self._target_cell(plan, here, steps)
        target = plan.origin + self.cell * np.array([cell % width, cell // width])
        if cell == here:  # at the goal's cell
            target = plan.goal[:2]
        offset = target - position[:2]
        distance = np.linalg.norm(offset)
        direction = offset / distance if distance > 1e-6 else np.zeros(2)
        tight = self.vehicle_radius + self.margin
        fraction = np.clip((clearance - tight) / (self.slow_clearance - tight), 0.0, 1.0)
        speed = v_des * (self.min_speed_fraction + (1 - self.min_speed_fraction) * fraction)
        yaw = _yaw(state)
        c, s = np.cos(yaw), np.sin(yaw)
        vx, vy = speed * direction
        vz = np.clip(self.height_gain * (plan.goal[2] - position[2]), -1.0, 1.0)
        return np.array([c * vx + s * vy, -s * vx + c * vy, vz])


@dataclass
class ForestPlanner(GridPathPlanner):
    """Parameters (m, s) of :class:`GridPathPlanner` and the ones below. Defaults suit
    ForestNav's default task (20 m, |y - y_goal| <= 5 m)."""

    #: None: the planner knows the whole forest. A range (m): it knows only the prisms that a
    #: sensor of that range looking along the vehicle's heading could see from where the
    #: vehicle is (footprints reaching into the front half-plane within the range; occlusion
    #: ignored), and replans every ``replan_s``: its choice of way then depends on what the
    #: student's image shows, not on prisms beyond its reach.
    sensor_range: float | None = None
    replan_s: float = 0.1
    #: Prisms this close are known in every direction: the ones just passed, which left the
    #: field of view a moment ago (a student remembers them through its velocity and its
    #: previous action; a planner that forgot them would cut corners into them).
    memory_radius: float = 2.0
    #: Per env: (episode key, plan) of the whole forest; and with ``sensor_range`` (episode
    #: key, plan, control steps since it was made).
    _plans: dict[int, tuple] = field(default_factory=dict, repr=False)
    _views: dict[int, tuple] = field(default_factory=dict, repr=False)

    def plan(self, boxes: np.ndarray, start: np.ndarray, goal: np.ndarray) -> _Plan:
        """The cost-to-go field of one episode (boxes (M, 7), start and goal (3,) world)."""
        origin, shape = self.grid_frame(start, goal)
        reach = max(self.comfort, self.slow_clearance, self.vehicle_radius + self.margin)
        clearance = grid_clearance(boxes, origin, self.cell, shape, reach)
        return self.cost_to_go(clearance, origin, goal)

    def _plan_for(self, batch: Any, env: int) -> _Plan:
        boxes = batch.boxes(env)
        start, goal = (np.asarray(p, np.float64) for p in batch.start_goal(env))
        key = boxes.tobytes() + start.tobytes() + goal.tobytes()
        cached = self._plans.get(env)
        if cached is None or cached[0] != key:
            cached = (key, self.plan(boxes, start, goal))
            self._plans[env] = cached
        return cached[1]

    def _local_plan_for(
        self, batch: Any, env: int, position: np.ndarray, state: np.ndarray
    ) -> _Plan:
        """The plan over the prisms in view (``sensor_range``), renewed every ``replan_s`` and
        at each new episode."""
        boxes = batch.boxes(env)
        start, goal = (np.asarray(p, np.float64) for p in batch.start_goal(env))
        key = start.tobytes() + goal.tobytes() + boxes.tobytes()
        cached = self._views.get(env)
        period = max(1, round(self.replan_s / batch.control_dt))
        if cached is not None and cached[0] == key and cached[2] < period:
            self._views[env] = (key, cached[1], cached[2] + 1)
            return cached[1]
        known = visible_boxes(boxes, position, _yaw(state), self.sensor_range, self.memory_radius)
        plan = self.plan(known, start, goal)
        self._views[env] = (key, plan, 1)
        return plan

    def reset(self) -> None:
        """Forget the plans of earlier flights (a plan is also renewed at each new episode)."""
        self._plans.clear()
        self._views.clear()

    def act(self, obs: Mapping[str, np.ndarray], env: Any) -> np.ndarray:
        """Actions (N, 3) float32 in [-1, 1] for the envs of a ForestNavVectorEnv ``env`` whose
        latest observation is ``obs`` (only its state is read: attitude, velocity, desired
        speed; the world, start, goal and true position come from ``env.batch``)."""
        batch = env.batch
        positions = np.asarray(batch.info()["position"], np.float64)
        state = np.asarray(obs["state"], np.float64)
        actions = np.zeros((len(state), 3))
        for n in range(len(state)):
            if self.sensor_range is None:
                plan = self._plan_for(batch, n)
            else:
                plan = self._local_plan_for(batch, n, positions[n], state[n])
            actions[n] = self._act_one(plan, positions[n], state[n])
        return self._action(actions)

    def act_in(self, env: Any, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """Deprecated spelling of :meth:`act` (arguments swapped)."""
        warnings.warn(
            "act_in(env, obs) is deprecated: use act(obs, env) (asyncnav.pilots.ForestPlanner)",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.act(obs, env)


def visible_boxes(
    boxes: np.ndarray, position: np.ndarray, yaw: float, sensor_range: float, nearby: float = 0.0
) -> np.ndarray:
    """The boxes (M', 7) of boxes (M, 7) whose footprint reaches within ``sensor_range`` of
    ``position`` (3,) into the half-plane ahead of heading ``yaw`` (rad), or within ``nearby``
    in any direction; a footprint is taken as the disc round its half-diagonal, so a box is
    kept if any part might be in view."""
    boxes = np.asarray(boxes, np.float64)
    rel = boxes[:, :2] - position[:2]
    reach = 0.5 * np.hypot(boxes[:, 3], boxes[:, 4])
    ahead = rel @ np.array([np.cos(yaw), np.sin(yaw)])
    gap = np.linalg.norm(rel, axis=1) - reach
    return boxes[((gap <= sensor_range) & (ahead >= -reach)) | (gap <= nearby)]


def _yaw(state: np.ndarray) -> float:
    """Heading (rad) of a ForestNav state's attitude quaternion (w x y z)."""
    return float(quaternion_yaw(state[STATE.quaternion]))
