"""The gymnasium environments of the paper's task: ``asyncnav/ForestNav-v0``.

A policy flies 20 m through a prism forest at 100 Hz on LiDAR pseudo-images that, with
``timing="async"``, arrive at 10 Hz and are already old; the observation carries their age.
The simulation is the Rust ``NavBatch`` (one call per batch step); these classes give it the
gymnasium API: :class:`ForestNavVectorEnv` (native batch) and :class:`ForestNavEnv` (one env).

Observation (Dict): ``image`` (1, n_phi, n_theta) = (1, 13, 60) float32 min-range
pseudo-image (m, :data:`asyncnav.spec.DEFAULT_GRID`), ``state`` (17,) = [p_rel (3, body frame),
q (4, w x y z), v (3, body), omega (3, body), a_prev (3), v_des (1)] (named slices:
:data:`asyncnav.spec.STATE`), ``aoi`` (1,) age of information of the image, seconds.
Action: Box([-1, 1]^3), times ``v_max`` (default :data:`asyncnav.spec.V_MAX`, m/s): the
velocity command in the heading frame (x forward, y left, rotated by yaw only; z up).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from asyncnav import _core
from asyncnav.envs.keywords import check_keywords, explain, world_keywords
from asyncnav.envs.render import render_topdown
from asyncnav.geometry import quaternion_matrix
from asyncnav.spec import (
    CONTROL_DT,
    DEFAULT_GRID,
    NAV_DEFAULTS,
    OUTCOME_CODES,
    OUTCOME_NAMES,
    REWARD_TERM_NAMES,
    STATE,
    STATE_DIM,
    Outcome,
)

#: {outcome code: name} (:data:`asyncnav.spec.OUTCOME_NAMES`).
OUTCOMES = OUTCOME_NAMES
__all__ = [
    "OUTCOMES",
    "REWARD_TERM_NAMES",
    "STATE_DIM",
    "ForestNavEnv",
    "ForestNavVectorEnv",
    "scan_points_world",
]


def _spaces(batch: Any) -> tuple[spaces.Dict, spaces.Box]:
    image_shape = batch.image_shape
    obs = spaces.Dict(
        {
            "image": spaces.Box(0.0, 1e3, image_shape, np.float32),
            # Finite bounds far outside any reachable value (positions within tens of metres,
            # speeds of m/s, rates of rad/s; an AoI of seconds only with many dropped frames).
            "state": spaces.Box(-1e4, 1e4, (STATE_DIM,), np.float32),
            "aoi": spaces.Box(0.0, 1e4, (1,), np.float32),
        }
    )
    return obs, spaces.Box(-1.0, 1.0, (3,), np.float32)


def _info(batch: Any) -> dict[str, np.ndarray]:
    raw = batch.info()
    outcome = raw["outcome"]
    ended = np.isin(outcome, OUTCOME_CODES)
    keys = ("reward_terms", "outcome", "new_frame", "v_des", "position", "episode_id")
    info = {k: raw[k] for k in keys}
    info["success"] = outcome == Outcome.GOAL
    info["collision"] = outcome == Outcome.COLLISION
    info["limit"] = outcome == Outcome.LIMIT
    info["timeout"] = outcome == Outcome.TIMEOUT
    for k in ("path_length", "mean_speed", "mean_aoi", "duration", "episode_return"):
        info[k] = raw[k]
        info[f"_{k}"] = ended  # gymnasium's vector-info mask: valid where an episode ended
    return info


def _check_real(actions: np.ndarray, name: str) -> None:
    """TypeError unless ``actions`` holds real numbers (bools, integers or floats): a string
    or complex array would otherwise be cast, or lose its imaginary part, without a word."""
    if actions.dtype.kind not in "biuf":
        raise TypeError(
            f"{name} must be real numbers in [-1, 1] (the heading-frame velocity command / "
            f"v_max), got an array of dtype {actions.dtype}"
        )


def _check_finite(actions: np.ndarray, name: str) -> None:
    """ValueError, naming the envs and their rows, unless every entry of ``actions`` (N, 3)
    is finite; raised before anything is stepped."""
    finite = np.isfinite(actions)
    if finite.all():
        return
    bad = np.flatnonzero(~finite.all(axis=1))
    expected = (
        f"{name} must be finite numbers in [-1, 1] (the heading-frame velocity command / "
        "v_max; larger ones are clipped)"
    )
    if name == "action":
        raise ValueError(f"{expected}, got {actions[0].tolist()}; the env is unchanged")
    rows = "; ".join(f"env {i}: {actions[i].tolist()}" for i in bad[:4])
    more = f" and {bad.size - 4} more" if bad.size > 4 else ""
    raise ValueError(f"{expected}, got NaN or inf in {rows}{more}; the envs are unchanged")


class _Trace:
    """Positions flown by env 0, for the top-down picture."""

    def __init__(self) -> None:
        self.points: list[np.ndarray] = []

    def restart(self, position: np.ndarray) -> None:
        self.points = [position.copy()]

    def add(self, position: np.ndarray) -> None:
        self.points.append(position.copy())


def scan_points_world(
    image: np.ndarray,
    position: np.ndarray,
    quaternion: np.ndarray,
    r_max: float = DEFAULT_GRID.r_max,
) -> np.ndarray:
    """World points (K, 3) of the returns of a pseudo-image (n_phi, n_theta) of the default
    grid (:data:`asyncnav.spec.DEFAULT_GRID`), each at its pixel's centre direction: what the
    policy's image shows. ``position`` (3,) m and ``quaternion`` (4,) w x y z: the vehicle's
    pose in the world."""
    n_phi, n_theta = image.shape
    grid = DEFAULT_GRID
    theta = grid.theta_min + (np.arange(n_theta) + 0.5) * grid.dtheta
    phi = grid.phi_min + (np.arange(n_phi) + 0.5) * grid.dphi
    th, ph = np.meshgrid(theta, phi)
    d = np.stack([np.sin(ph) * np.cos(th), np.sin(ph) * np.sin(th), np.cos(ph)], -1)
    hit = image < r_max
    body = d[hit] * image[hit][:, None]
    return body @ quaternion_matrix(quaternion).T + np.asarray(position)


def _render(
    batch: Any,
    trace: _Trace,
    obs: dict[str, np.ndarray] | None,
    radii: tuple[float, float],
    env: int = 0,
):
    """The top-down picture of env ``env``; ``radii`` (vehicle, goal), m, as the env flies."""
    start, goal = batch.start_goal(env)
    position = trace.points[-1] if trace.points else np.asarray(start)
    scan = None
    if obs is not None:
        scan = scan_points_world(
            obs["image"][env, 0], position, obs["state"][env, STATE.quaternion]
        )
    half = batch.forest_width / 2 + 1.0  # every prism, which may stand on the forest's edge
    return render_topdown(
        boxes=batch.boxes(env),
        bounds=(-2.0, goal[0] + 2.0, -half, half),
        position=position,
        trajectory=np.asarray(trace.points) if trace.points else None,
        goal=goal,
        vehicle_radius=radii[0],
        goal_radius=radii[1],
        scan=scan,
        band=(goal[1] - batch.flight_half_width, goal[1] + batch.flight_half_width),
    )


class ForestNavVectorEnv(VectorEnv):
    """N envs in one Rust batch; autoreset in gymnasium's NEXT_STEP mode.

    Keyword arguments configure the task and timing (see ``asyncnav._core.NavBatch``; every
    default is in :data:`asyncnav.spec.NAV_DEFAULTS`):
    ``timing`` ("ideal" | "async" | "sync"), ``perception_hz``, ``control_hz``, ``latency``
    (min, max) s, ``latency_distribution`` ("uniform" | "normal": truncated to the range),
    ``drop_prob``, ``density`` (prisms per m^2: one, or a range (lo, hi) drawn per episode),
    ``path_length``, ``width`` (of the forest, 16 m),
    ``flight_half_width`` (|y - y_goal| beyond it, 5 m, is a limit violation: the forest is
    wider than the flight area, so no route runs round it), ``side``, ``height``,
    ``v_des`` (lo, hi) m/s or a fixed float, ``lidar`` ("mid360", the default, | "grid": one
    noise-free ray through each pillar's centre), ``range_noise_std``, ``dropout``,
    ``lidar_offset`` (the sensor's position on the body, m, axes parallel to the body's; the
    pseudo-image is centred on the sensor), ``physics_dt``, ``v_max``, ``goal_radius``,
    ``vehicle_radius``, ``lateral``
    (start and goal y drawn in [-lateral, lateral] m; 2 lateral < flight_half_width, and
    lateral + flight_half_width <= width / 2 keeps prisms all over the band),
    ``reward_weights`` (static safety, velocity, height, attitude), ``terminal_rewards``
    (goal, collision, limit), ``randomize_vehicle``, ``seed``, ``vehicle`` (the dynamics and
    controller limits: an :class:`~asyncnav.QuadrotorParams` or a mapping of its keywords),
    ``vehicle_body`` (x, y, z full sides, m: the collision shape is this box at the vehicle's
    attitude instead of the sphere of ``vehicle_radius``; :mod:`asyncnav.vehicle`).
    """

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs: Any):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        given = kwargs
        kwargs = check_keywords(num_envs, world_keywords(given))
        try:
            self._batch = _core.NavBatch(num_envs, **kwargs)
        except ValueError as e:
            # The simulator names its own fields and rules; say it in the keywords' terms.
            raise ValueError(explain(str(e), given)) from e
        # (vehicle, goal) radius, m, for the pictures.
        goal_radius = kwargs.get("goal_radius")
        self._radii = (
            float(self._batch.vehicle_radius),
            float(NAV_DEFAULTS["goal_radius"] if goal_radius is None else goal_radius),
        )
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.single_observation_space, self.single_action_space = _spaces(self._batch)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self._batch.control_dt)}
        self._trace = _Trace()
        self._last_obs: dict[str, np.ndarray] | None = None
        self._new_frame = np.ones(num_envs, dtype=bool)
        self._episode_id = np.zeros(num_envs, dtype=np.int64)
        self._step_dt = _nominal_step_dt(self._batch.control_dt, kwargs)

    def _observation(self) -> dict[str, np.ndarray]:
        image, state, aoi = self._batch.observation()
        self._last_obs = {"image": image, "state": state}
        return {"image": image, "state": state, "aoi": aoi}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._batch.reset(seed)
        info = _info(self._batch)
        self._new_frame = info["new_frame"]  # all True: every env shows its first frame
        self._episode_id = np.asarray(info["episode_id"], dtype=np.int64)
        self._trace.restart(info["position"][0])
        return self._observation(), info

    def step(self, actions):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, 3):
            raise ValueError(f"actions must be ({self.num_envs}, 3), got {actions.shape}")
        _check_real(actions, "actions")
        if actions.dtype != np.float32:
            actions = actions.astype(np.float64)
        _check_finite(actions, "actions")
        if actions.dtype != np.float32:
            # Clipped here as the simulator would, so that a huge finite command does not
            # become inf in float32.
            actions = np.clip(actions, -1.0, 1.0).astype(np.float32)
        self._batch.step(actions)
        reward, terminated, truncated = self._batch.transition()
        info = _info(self._batch)
        self._new_frame = info["new_frame"]
        self._episode_id = np.asarray(info["episode_id"], dtype=np.int64)
        self._trace.add(info["position"][0])
        return self._observation(), reward, terminated, truncated, info

    def snapshot(self) -> dict[str, Any]:
        """Everything this vector env needs to continue exactly where it is: the simulator's
        state (bytes) and the last step's frame flags and episode numbers (lists), plain
        values a checkpoint holds. :meth:`restore` puts it back."""
        return {
            "simulator": self._batch.snapshot(),
            "new_frame": self._new_frame.tolist(),
            "episode_id": self._episode_id.tolist(),
        }

    def restore(self, snapshot: dict[str, Any]) -> dict[str, np.ndarray]:
        """Continue from a :meth:`snapshot` of a vector env made with the same arguments (its
        seed among them); returns the observation it had. ValueError, changing nothing,
        for a snapshot of anything else."""
        new_frame = np.asarray(snapshot["new_frame"], dtype=bool)
        episode_id = np.asarray(snapshot["episode_id"], dtype=np.int64)
        if new_frame.shape != (self.num_envs,) or episode_id.shape != (self.num_envs,):
            raise ValueError(f"the snapshot is of {len(new_frame)} envs, this env {self.num_envs}")
        self._batch.restore(snapshot["simulator"])
        self._new_frame, self._episode_id = new_frame, episode_id
        self._trace.restart(_info(self._batch)["position"][0])
        return self._observation()

    def render(self):
        if self.render_mode == "rgb_array":
            return _render(self._batch, self._trace, self._last_obs, self._radii)
        return None

    @property
    def vehicle(self) -> Any:
        """The :class:`~asyncnav.QuadrotorParams` the envs fly (a copy)."""
        return self._batch.vehicle

    @property
    def batch(self) -> Any:
        """The Rust batch underneath (boxes, start and goal of each env)."""
        return self._batch

    @property
    def new_frame(self) -> np.ndarray:
        """(N,) bool, a copy: which envs' latest observation holds a perception frame the
        observation before did not. All True after :meth:`reset`; after :meth:`step`, that
        step's ``info["new_frame"]``. A pilot that keeps a feature per frame
        (:class:`~asyncnav.pilots.LearnedPilot`) re-computes it only for these envs."""
        return self._new_frame.copy()

    @property
    def episode_id(self) -> np.ndarray:
        """(N,) int64, a copy: the id of each env's current episode (``info["episode_id"]``
        of the latest reset or step: the trial it flies with ``trial_streams``, else the
        env's episode count). A pilot that keeps state per episode sees a new one here."""
        return self._episode_id.copy()

    @property
    def step_dt(self) -> float:
        """Seconds one :meth:`step` advances an env, nominally: the control period in ideal
        and async timing; in sync timing the perception period rounded to control ticks (a
        step that waits past a dropped frame lasts one period longer)."""
        return self._step_dt

    @property
    def radii(self) -> tuple[float, float]:
        """(vehicle, goal) radius, m."""
        return self._radii


def control_ticks_per_step(kwargs: Mapping[str, Any]) -> int:
    """Control ticks one :meth:`ForestNavVectorEnv.step` of a batch built from the keywords
    ``kwargs`` advances an env, nominally: 1 in ideal and async timing, the perception period
    in ticks in sync timing (10 at 10 Hz). For counting env steps in control ticks, the unit
    that compares the timings' budgets."""
    timing = kwargs.get("timing") or NAV_DEFAULTS["timing"]
    if timing != "sync":
        return 1
    control_hz = float(kwargs.get("control_hz") or NAV_DEFAULTS["control_hz"])
    hz = float(kwargs.get("perception_hz") or NAV_DEFAULTS["perception_hz"])
    return max(1, round(control_hz / hz))


def _nominal_step_dt(control_dt: float, kwargs: Mapping[str, Any]) -> float:
    """:attr:`ForestNavVectorEnv.step_dt` of a batch built from ``kwargs``."""
    return float(control_dt) * control_ticks_per_step(kwargs)


class ForestNavEnv(gym.Env):
    """One env of the task (a batch of one); same keyword arguments as the vector env."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1.0 / CONTROL_DT)}

    def __init__(self, render_mode: str | None = None, **kwargs: Any):
        self._vec = ForestNavVectorEnv(1, render_mode=render_mode, **kwargs)
        self.render_mode = render_mode
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space

    @staticmethod
    def _first(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {k: v[0] for k, v in obs.items()}

    @staticmethod
    def _first_info(info: dict[str, np.ndarray]) -> dict[str, Any]:
        return {k: v[0] for k, v in info.items() if not k.startswith("_")}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self._vec.reset(seed=seed)
        return self._first(obs), self._first_info(info)

    def step(self, action):
        action = np.asarray(action)
        if action.shape != (3,):
            raise ValueError(f"action must be (3,), got {action.shape}")
        _check_real(action, "action")
        if action.dtype != np.float32:
            action = action.astype(np.float64)
        _check_finite(action[None], "action")
        obs, reward, terminated, truncated, info = self._vec.step(action[None])
        return (
            self._first(obs),
            float(reward[0]),
            bool(terminated[0]),
            bool(truncated[0]),
            self._first_info(info),
        )

    def render(self):
        return self._vec.render()

    @property
    def vector(self) -> ForestNavVectorEnv:
        """The batch-of-one vector env underneath (scripted pilots read its world)."""
        return self._vec
