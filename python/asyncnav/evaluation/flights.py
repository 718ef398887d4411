"""Fly single ForestNav episodes with a pilot, keep what happened step by step, picture it.

:func:`record_flight` flies one episode and returns a :class:`FlightRecord`: the world, and per
control step the pose, speed, desired speed, AoI, whether a LiDAR frame arrived and the image
the pilot saw. :func:`fly` writes its figure and animation (:mod:`asyncnav.evaluation.figures`);
:func:`flights_picture` tiles several flights into one figure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from asyncnav.envs.nav import ForestNavEnv, scan_points_world
from asyncnav.pilots import Pilot, as_pilot
from asyncnav.spec import DESIRED_SPEED, NAV_DEFAULTS, OUTCOME_NAMES, STATE

#: Margin (m) drawn round the start and the goal along x, as the env's own picture does.
X_MARGIN = 2.0


@dataclass(frozen=True)
class FlightRecord:
    """One episode, step by step. Index 0 is the state after reset, index k the state after
    the k-th step: arrays over steps have T + 1 rows for T = ``steps``. World frame, metres,
    seconds, m/s.

    World: ``boxes`` (M, 7) prisms (cx, cy, cz, sx, sy, sz, yaw); ``footprints``, the (K, 2)
    outlines of the world's other shapes seen from above (the hull of their xy projection);
    ``movers`` (T + 1, N, 2) the xy of every mover's centre at each step and
    ``mover_radius`` (N,) m, the radius of its outline from above; ``start``, ``goal`` (3,);
    ``band`` (y_low, y_high), the flight area's edges (beyond them is a limit violation);
    ``x_range`` (x_min, x_max) of the pictures; ``vehicle_radius``, ``goal_radius``.

    Per step: ``time`` (T + 1,) s, k ``step_dt`` and ``duration`` at the end (the last step
    stops when the episode does); ``step_dt`` is the control period in ideal and async timing,
    the perception period in sync timing (a step holds its action until the next frame; one
    that waits past a dropped frame is drawn at that nominal period); ``position``
    (T + 1, 3); ``quaternion`` (T + 1, 4) w x y z; ``speed`` (T + 1,) |v|, m/s; ``v_des``
    (T + 1,) m/s; ``aoi`` (T + 1,) s, the age of the newest LiDAR frame the pilot sees;
    ``new_frame`` (T + 1,) bool, a frame arrived at that step (the env's
    ``info["new_frame"]``); ``image`` (T + 1, 1, n_phi, n_theta) float32, the pseudo-image
    the pilot sees (m).

    Episode, as the env reported it at its end: ``outcome`` (name, see
    :data:`asyncnav.spec.OUTCOME_NAMES`), ``steps``, ``episode_return`` (the sum of the step
    rewards), ``path_length`` (m), ``mean_speed`` (m/s), ``mean_aoi`` (s), ``duration`` (s).
    """

    seed: int
    timing: str
    boxes: np.ndarray
    footprints: list[np.ndarray]
    movers: np.ndarray
    mover_radius: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    band: tuple[float, float]
    x_range: tuple[float, float]
    vehicle_radius: float
    goal_radius: float
    time: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    speed: np.ndarray
    v_des: np.ndarray
    aoi: np.ndarray
    new_frame: np.ndarray
    image: np.ndarray
    outcome: str
    steps: int
    episode_return: float
    path_length: float
    mean_speed: float
    mean_aoi: float
    duration: float
    step_dt: float

    def capture_index(self, k: int) -> int:
        """The recorded step nearest to when the image of step ``k`` was measured
        (``aoi[k]`` seconds before step k): the pose its LiDAR hits belong to."""
        return max(0, k - round(float(self.aoi[k]) / self.step_dt))

    def scan(self, k: int) -> np.ndarray:
        """World points (K, 3), m, of the LiDAR returns in the image of step ``k``, placed
        with the pose at which that frame was measured (an older pose than step k's when
        the frame has aged)."""
        c = self.capture_index(k)
        return scan_points_world(self.image[k, 0], self.position[c], self.quaternion[c])

    def summary(self) -> dict:
        """outcome, steps, return, path_length (m), mean_speed (m/s), mean_aoi (s), duration
        (s): the episode as the env reported it."""
        return {
            "outcome": self.outcome,
            "steps": self.steps,
            "return": self.episode_return,
            "path_length": self.path_length,
            "mean_speed": self.mean_speed,
            "mean_aoi": self.mean_aoi,
            "duration": self.duration,
        }


def record_flight(pilot: Pilot | Any, seed: int = 0, **env_kwargs: Any) -> FlightRecord:
    """Fly one episode of a :class:`~asyncnav.envs.nav.ForestNavEnv` (``env_kwargs``) with
    ``pilot`` (a Pilot, or what :func:`~asyncnav.pilots.as_pilot` adapts), world ``seed``;
    returns the :class:`FlightRecord` of every step."""
    pilot = as_pilot(pilot)
    env = ForestNavEnv(**env_kwargs)
    try:
        obs, info = env.reset(seed=seed)
        pilot.reset()
        batch_env = env.vector.batch
        world = batch_env.world(0)
        moving = bool(world.movers)
        rows = [_row(obs, info, world if moving else None)]
        total = 0.0
        while True:
            batch = {k: v[None] for k, v in obs.items()}
            obs, reward, terminated, truncated, info = env.step(pilot.act(batch, env.vector)[0])
            total += reward
            # The step that ends the episode shows its world, not the next episode's.
            rows.append(_row(obs, info, batch_env.world(0) if moving else None))
            if terminated or truncated:
                break
        start, goal = (np.asarray(p, dtype=np.float64) for p in batch_env.start_goal(0))
        half = batch_env.flight_half_width
        boxes = np.asarray(batch_env.boxes(0), dtype=np.float64).reshape(-1, 7)
        # A sync step waits for the next frame: the perception period, snapped to control ticks.
        step_dt = env.vector.step_dt
        vehicle_radius, goal_radius = env.vector.radii
    finally:
        env.close()
    timing = str(env_kwargs.get("timing") or NAV_DEFAULTS["timing"])
    steps = len(rows) - 1
    duration = float(info["duration"])
    cols = {k: np.stack([r[k] for r in rows]) for k in rows[0]}
    cols.setdefault("movers", np.zeros((steps + 1, 0, 2)))
    return FlightRecord(
        seed=int(seed),
        timing=timing,
        boxes=boxes,
        footprints=[shape_footprint(s) for s in world.shapes],
        mover_radius=np.array([_outline_radius(m[0]) for m in world.movers], np.float64),
        start=start,
        goal=goal,
        band=(float(goal[1] - half), float(goal[1] + half)),
        x_range=(
            float(min(start[0], goal[0]) - X_MARGIN),
            float(max(start[0], goal[0]) + X_MARGIN),
        ),
        vehicle_radius=vehicle_radius,
        goal_radius=goal_radius,
        time=np.minimum(np.arange(steps + 1) * step_dt, duration),
        outcome=OUTCOME_NAMES[int(info["outcome"])],
        steps=steps,
        episode_return=float(total),
        path_length=float(info["path_length"]),
        mean_speed=float(info["mean_speed"]),
        mean_aoi=float(info["mean_aoi"]),
        duration=duration,
        step_dt=step_dt,
        **cols,
    )


def _row(
    obs: dict[str, np.ndarray], info: dict[str, Any], world: Any = None
) -> dict[str, np.ndarray]:
    """The per-step columns of a :class:`FlightRecord` from one observation and info, and
    with the env's ``world`` its movers' positions."""
    state = obs["state"]
    movers = {} if world is None else {"movers": np.array([m[0][1][:2] for m in world.movers])}
    return {
        **movers,
        "position": np.asarray(info["position"], dtype=np.float64),
        "quaternion": state[STATE.quaternion].astype(np.float64),
        # |v| is the same in the body frame the state holds and in the world frame.
        "speed": np.float64(np.linalg.norm(state[STATE.velocity].astype(np.float64))),
        "v_des": np.float64(state[DESIRED_SPEED]),
        "aoi": np.float64(obs["aoi"][0]),
        "new_frame": np.bool_(info["new_frame"]),
        "image": obs["image"].copy(),
    }


def _shape_points(shape: tuple) -> np.ndarray:
    """Points (P, 3) world m on the outline of a shape tuple (kind, centre, rotation, dims):
    its corners, or circles of 24 points round its axis at its ends."""
    from asyncnav.geometry import rotate_vectors

    kind, centre, rotation, dims = shape
    if kind == "box":
        half = 0.5 * np.asarray(dims, np.float64)
        local = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * half
    else:
        radius = dims[0]
        half_axis = 0.5 * dims[1] if kind in ("cylinder", "capsule") else 0.0
        angle = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
        c, s, o = np.cos(angle), np.sin(angle), np.zeros_like(angle)
        # A cylinder's outline is its end circles; a ball's (a capsule's caps) is round
        # whichever way it is turned: circles in its three planes.
        planes = [(c, s, o)] if kind == "cylinder" else [(c, s, o), (c, o, s), (o, c, s)]
        rings = [np.stack(p, 1) * radius for p in planes]
        local = np.concatenate([r + [0.0, 0.0, z] for r in rings for z in {-half_axis, half_axis}])
    q = np.broadcast_to(np.asarray(rotation, np.float64), (len(local), 4))
    return rotate_vectors(q, local) + np.asarray(centre, np.float64)


def shape_footprint(shape: tuple) -> np.ndarray:
    """The (K, 2) outline of a shape tuple seen from above: the convex hull of its xy
    projection."""
    from scipy.spatial import ConvexHull

    xy = _shape_points(shape)[:, :2]
    return xy[ConvexHull(xy).vertices]


def _outline_radius(shape: tuple) -> float:
    """The radius (m) of a disc round a shape's centre holding its outline from above."""
    xy = _shape_points(shape)[:, :2]
    return float(np.linalg.norm(xy - np.asarray(shape[1][:2]), axis=1).max())


def fly(
    pilot: Pilot | Any,
    seed: int = 0,
    out_dir: str | Path | None = ".",
    gif: bool = True,
    gif_every: int = 5,
    **env_kwargs: Any,
) -> dict:
    """Fly one episode (:func:`record_flight`) and unless ``out_dir`` is None write there
    ``flight.png`` (:func:`~asyncnav.evaluation.figures.flight_figure`: the top-down view and
    speed and AoI over time) and, with ``gif``, ``flight.gif`` (a frame every ``gif_every``
    steps, played in real time; :func:`~asyncnav.evaluation.figures.write_flight_gif`).

    Returns outcome (its name), steps, return, path_length (m), mean_speed (m/s), mean_aoi
    (s), duration (s) and the figure as an (H, W, 3) uint8 picture (what flight.png holds) as
    ``"frame"``.
    """
    from asyncnav.envs.render import write_png
    from asyncnav.evaluation.figures import figure_rgb, flight_figure, write_flight_gif

    if gif_every < 1:
        raise ValueError(f"gif_every must be >= 1 step, got {gif_every}")
    record = record_flight(pilot, seed=seed, **env_kwargs)
    frame = figure_rgb(flight_figure(record))
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_png(frame, out_dir / "flight.png")
        if gif:
            write_flight_gif(record, out_dir / "flight.gif", every=gif_every)
    return {**record.summary(), "frame": frame}


def flights_picture(
    pilot: Pilot | Any,
    seeds: Sequence[int],
    out: str | Path,
    columns: int = 2,
    **env_kwargs: Any,
) -> list[dict]:
    """Fly one episode per seed (:func:`record_flight`) and write their top-down views, each
    titled with its outcome, as one PNG at ``out`` (rows of ``columns``;
    :func:`~asyncnav.evaluation.figures.flights_figure`); returns the flights' summaries
    (:meth:`FlightRecord.summary`)."""
    from asyncnav.envs.render import write_png
    from asyncnav.evaluation.figures import figure_rgb, flights_figure

    seeds = list(seeds)
    if not seeds:
        raise ValueError("flights_picture needs at least one seed")
    if columns < 1:
        raise ValueError(f"columns must be >= 1, got {columns}")
    pilot = as_pilot(pilot)
    records = [record_flight(pilot, seed=s, **env_kwargs) for s in seeds]
    write_png(figure_rgb(flights_figure(records, columns=columns)), out)
    return [r.summary() for r in records]
