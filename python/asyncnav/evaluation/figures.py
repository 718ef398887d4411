"""Figures of recorded flights (:class:`~asyncnav.evaluation.flights.FlightRecord`), drawn on
matplotlib's Agg canvas (no display and no pyplot state, so they work on a headless machine).

- :func:`flight_figure`: the top-down view (prisms, flight band, start, goal, the path coloured
  by speed, the last frame's LiDAR hits) over two panels in time: speed against v_des, and the
  AoI sawtooth with a marker at each frame's arrival; the title states the outcome;
- :func:`flights_figure`: several flights' top-down views tiled, each titled with its outcome;
- :func:`write_flight_gif`: the flight frame by frame, with the clock, speed and AoI written on
  the view and a marker lit when a LiDAR frame arrived. The world and the axes are drawn once;
  each frame redraws only what moves (blitting), so a frame costs milliseconds;
- :func:`figure_rgb`: a figure as an (H, W, 3) uint8 picture.

World frame, metres: x along the path to the right, y (left) up; equal aspect.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from asyncnav.evaluation.flights import FlightRecord
from asyncnav.geometry import quaternion_matrix

PRISM = "#5b6470"
BAND = "#b0409a"
GOAL = "#2e9e48"
MOVER = "#e07b1a"
VEHICLE = "#d62728"
LIDAR = "#ff7f0e"  # LiDAR hits and frame arrivals share a colour
GROUND_HIT = "#d9c7a3"
SPEED = "#1f4e9c"
AOI = "#6a3d9a"
CMAP = "viridis"
#: Title colour of each outcome.
OUTCOME_COLOURS = {"goal": "#1b7a35", "collision": "#c0392b", "limit": "#b9770e", "timeout": "#555"}
#: What each outcome means, for the titles.
OUTCOME_WORDS = {
    "goal": "reached",
    "collision": "hit a prism or the ground",
    "limit": "left the flight area",
    "timeout": "ran out of time",
}
#: LiDAR hits lower than this (m, world z) are drawn as ground, not as prism, returns.
GROUND_HIT_HEIGHT = 0.5
#: Where the GIF's frame-arrival lamp sits, in the map's axes coordinates (above its right end).
LAMP_XY = (0.985, 1.04)
#: Metres of margin round the flight band (and the path) in the top-down views.
Y_MARGIN = 1.5


def box_corners(boxes: np.ndarray) -> np.ndarray:
    """Footprints (M, 4, 2), m, counter-clockwise, of prisms (M, 7) = (cx, cy, cz, sx, sy,
    sz, yaw): each rectangle sx by sy turned by yaw about its centre."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    unit = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
    u = unit[None, :, 0] * b[:, 3:4]  # along the prism's own x, (M, 4)
    v = unit[None, :, 1] * b[:, 4:5]
    c, s = np.cos(b[:, 6:7]), np.sin(b[:, 6:7])
    return np.stack([b[:, 0:1] + c * u - s * v, b[:, 1:2] + s * u + c * v], axis=-1)


def speed_norm(records: Sequence[FlightRecord]):
    """One colour scale of speed (m/s) for the given flights: 0 to the fastest speed flown
    or desired, rounded up to 0.5 m/s."""
    from matplotlib.colors import Normalize

    top = max(max(float(r.speed.max()), float(r.v_des.max())) for r in records)
    return Normalize(0.0, max(0.5, math.ceil(top * 2.0) / 2.0))


def title_lines(record: FlightRecord) -> tuple[str, str]:
    """The two title lines of a flight: its outcome and duration; its mean speed against the
    desired speed and its mean AoI (the env's episode figures)."""
    words = OUTCOME_WORDS.get(record.outcome, record.outcome)
    first = (
        f"Outcome: {record.outcome} ({words}) after {record.duration:.2f} s"
        f"   [seed {record.seed}, {record.timing} perception]"
    )
    second = (
        f"mean speed {record.mean_speed:.2f} m/s vs desired {float(record.v_des[-1]):.2f} m/s"
        f"   mean AoI {record.mean_aoi * 1e3:.0f} ms"
    )
    return first, second


def _map_limits(record: FlightRecord) -> tuple[tuple[float, float], tuple[float, float]]:
    """(x limits, y limits) of a top-down view: the flight band and the path, with margin."""
    y = record.position[:, 1]
    lo = min(record.band[0], float(y.min())) - Y_MARGIN
    hi = max(record.band[1], float(y.max())) + Y_MARGIN
    x0 = min(record.x_range[0], float(record.position[:, 0].min()) - 0.5)
    x1 = max(record.x_range[1], float(record.position[:, 0].max()) + 0.5)
    return (x0, x1), (lo, hi)


def _draw_world(ax, record: FlightRecord) -> list:
    """Prisms, flight band, start and goal on ``ax`` (fixed limits, equal aspect); returns
    the legend handles."""
    from matplotlib.collections import PolyCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch

    outlines = list(box_corners(record.boxes)) + list(record.footprints)
    ax.add_collection(PolyCollection(outlines, facecolors=PRISM, edgecolors="none", zorder=1))
    handles = []
    if record.movers.shape[1]:
        # Each mover's track, and where it was when the vehicle came nearest.
        nearest = np.argmin(
            np.linalg.norm(record.movers - record.position[:, None, :2], axis=2), axis=0
        )
        for k, radius in enumerate(record.mover_radius):
            ax.plot(*record.movers[:, k].T, color=MOVER, lw=1.0, ls=":", zorder=3)
            at = record.movers[nearest[k], k]
            ax.add_patch(Circle(at, radius, fc=MOVER, ec="none", alpha=0.6, zorder=3))
        handles.append(Patch(color=MOVER, alpha=0.6, label="mover at closest approach, track"))
    for y in record.band:
        ax.axhline(y, color=BAND, lw=1.2, ls="--", zorder=2)
    ax.add_patch(
        Circle(record.goal[:2], record.goal_radius, fc=GOAL, ec=GOAL, alpha=0.35, lw=1.5, zorder=2)
    )
    ax.plot(*record.start[:2], marker="o", ms=7, mfc="white", mec="black", ls="none", zorder=6)
    (x0, x1), (y0, y1) = _map_limits(record)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_facecolor("#f7f7f2")
    return [
        Patch(color=PRISM, label="prism"),
        Line2D([], [], color=BAND, ls="--", label="flight band edge"),
        Line2D([], [], marker="o", mfc="white", mec="black", ls="none", label="start"),
        Patch(fc=GOAL, alpha=0.35, ec=GOAL, label=f"goal (r {record.goal_radius:g} m)"),
        Line2D([], [], color=VEHICLE, marker="o", ls="-", label="vehicle, heading"),
        Line2D([], [], color=LIDAR, marker=".", ls="none", label="LiDAR hits, latest frame"),
        Line2D([], [], color=GROUND_HIT, marker=".", ls="none", label="LiDAR hits, ground"),
        *handles,
    ]


class _FlightOnMap:
    """The artists of a flight on a top-down view that change with the step shown: the path
    (coloured by speed), the vehicle and its heading, the LiDAR hits of the frame the pilot
    sees (those below :data:`GROUND_HIT_HEIGHT` drawn pale: the ground, not a prism)."""

    def __init__(self, ax, record: FlightRecord, norm, animated: bool = False):
        from matplotlib.collections import LineCollection
        from matplotlib.patches import Circle

        self.record = record
        xy = record.position[:, :2]
        self._segments = np.stack([xy[:-1], xy[1:]], axis=1)  # (T, 2, 2), step i to i + 1
        self._segment_speed = 0.5 * (record.speed[:-1] + record.speed[1:])
        self.path = LineCollection(
            [], cmap=CMAP, norm=norm, linewidths=2.4, capstyle="round", zorder=3
        )
        ax.add_collection(self.path)
        self.ground = ax.scatter(np.empty(0), np.empty(0), s=4, color=GROUND_HIT, zorder=3, lw=0)
        self.hits = ax.scatter(np.empty(0), np.empty(0), s=7, color=LIDAR, zorder=4, lw=0)
        self.body = Circle((0.0, 0.0), record.vehicle_radius, fc=VEHICLE, ec="white", zorder=5)
        ax.add_patch(self.body)
        (self.nose,) = ax.plot([], [], color=VEHICLE, lw=2.0, solid_capstyle="round", zorder=5)
        for artist in (self.path, *self.moment):
            artist.set_animated(animated)

    @property
    def moment(self) -> list:
        """The artists of one instant (redrawn in every animation frame)."""
        return [self.ground, self.hits, self.body, self.nose]

    def show_path(self, lo: int, k: int) -> None:
        """The path from step ``lo`` to step ``k``."""
        self.path.set_segments(self._segments[lo:k])
        self.path.set_array(self._segment_speed[lo:k])

    def show_moment(self, k: int) -> None:
        """The vehicle at step ``k`` and the hits of the image it sees then."""
        r = self.record
        hits = r.scan(k)
        low = hits[:, 2] < GROUND_HIT_HEIGHT
        self.ground.set_offsets(hits[low, :2].reshape(-1, 2))
        self.hits.set_offsets(hits[~low, :2].reshape(-1, 2))
        p = r.position[k, :2]
        self.body.center = (float(p[0]), float(p[1]))
        heading = quaternion_matrix(r.quaternion[k])[:2, 0]
        tip = p + 2.5 * r.vehicle_radius * heading / max(float(np.linalg.norm(heading)), 1e-9)
        self.nose.set_data([p[0], tip[0]], [p[1], tip[1]])


class _Series:
    """Speed against v_des and the AoI sawtooth over time, on two axes sharing the time axis,
    for the animation, traces cut at a step and a cursor."""

    def __init__(self, ax_speed, ax_aoi, record: FlightRecord, animated: bool = False):
        r = self.record = record
        t, aoi_ms = r.time, r.aoi * 1e3
        arrived = np.flatnonzero(r.new_frame)
        ax_speed.plot(t, r.v_des, color="black", ls="--", lw=1.2, label="desired\nspeed v_des")
        (self.speed,) = ax_speed.plot([], [], color=SPEED, lw=1.5, label="speed |v|")
        top = max(float(r.speed.max()), float(r.v_des.max()), 0.5)
        ax_speed.set_ylim(0.0, 1.15 * top)
        ax_speed.set_ylabel("speed (m/s)")
        (self.aoi,) = ax_aoi.plot([], [], color=AOI, lw=1.0, label="AoI of the\nlatest frame")
        (self.arrivals,) = ax_aoi.plot(
            [],
            [],
            ls="none",
            marker="v",
            ms=3.5,
            color=LIDAR,
            label=f"new LiDAR\nframe arrived\n({len(arrived)} in all)",
        )
        ax_aoi.axhline(
            r.mean_aoi * 1e3, color="black", ls=":", lw=1.0, label=f"mean {r.mean_aoi * 1e3:.0f} ms"
        )
        ax_aoi.set_ylim(0.0, max(10.0, 1.1 * float(aoi_ms.max())))
        ax_aoi.set_ylabel("AoI (ms)")
        ax_aoi.set_xlabel("time (s)")
        for ax in (ax_speed, ax_aoi):
            ax.set_xlim(0.0, float(t[-1]) if len(t) > 1 else 1.0)
            ax.grid(alpha=0.3)
        self._arrived = arrived
        self.cursors = []
        if animated:
            self.cursors = [ax.axvline(0.0, color="0.3", lw=0.8) for ax in (ax_speed, ax_aoi)]
            for artist in (*self.traces, *self.cursors):
                artist.set_animated(True)

    @property
    def traces(self) -> list:
        """The artists that grow with time (drawn once, cumulatively, in an animation)."""
        return [self.speed, self.aoi, self.arrivals]

    def show_traces(self, lo: int, k: int) -> None:
        """The traces from step ``lo`` to step ``k``; arrivals after ``lo`` (at ``lo`` too when
        it is 0)."""
        r = self.record
        self.speed.set_data(r.time[lo : k + 1], r.speed[lo : k + 1])
        self.aoi.set_data(r.time[lo : k + 1], r.aoi[lo : k + 1] * 1e3)
        a = self._arrived
        shown = a[((a > lo) | (a == 0)) & (a <= k)]
        self.arrivals.set_data(r.time[shown], r.aoi[shown] * 1e3)

    def show_cursor(self, k: int) -> None:
        for cursor in self.cursors:
            cursor.set_xdata([self.record.time[k]] * 2)


def _flight_layout(record: FlightRecord, figsize, dpi: float, animated: bool):
    """The figure of one flight: the top-down view with its speed colour bar below it, over
    the speed and AoI panels; each one's legend in a column at the right. Returns (figure,
    the map's flight artists, the series)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    grid = fig.add_gridspec(3, 2, height_ratios=[3.4, 1.0, 1.0], width_ratios=[4.0, 1.0])
    ax_map = fig.add_subplot(grid[0, 0])
    ax_speed = fig.add_subplot(grid[1, 0])
    ax_aoi = fig.add_subplot(grid[2, 0], sharex=ax_speed)
    ax_speed.tick_params(labelbottom=False)
    handles = _draw_world(ax_map, record)
    flight = _FlightOnMap(ax_map, record, speed_norm([record]), animated=animated)
    fig.colorbar(
        flight.path,
        ax=ax_map,
        location="bottom",
        label="speed along the path (m/s)",
        shrink=0.6,
        aspect=40,
        pad=0.02,
    )
    series = _Series(ax_speed, ax_aoi, record, animated=animated)
    for row, entries in enumerate(
        [handles, ax_speed.get_legend_handles_labels()[0], ax_aoi.get_legend_handles_labels()[0]]
    ):
        key = fig.add_subplot(grid[row, 1])
        key.set_axis_off()
        key.legend(handles=entries, loc="center left", fontsize=8, frameon=False)
    first, second = title_lines(record)
    fig.suptitle(
        f"{first}\n{second}", color=OUTCOME_COLOURS.get(record.outcome, "black"), fontsize=11
    )
    return fig, flight, series


def flight_figure(record: FlightRecord, figsize=(9.0, 8.0), dpi: float = 100.0):
    """The figure of one flight at its end (a matplotlib Figure on an Agg canvas): the
    top-down view with the path coloured by speed and the last frame's LiDAR hits, speed
    against v_des over time, the AoI sawtooth with a marker where each frame arrived; the
    title states the outcome, the mean speed against the desired speed, the mean AoI and the
    duration."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig, flight, series = _flight_layout(record, figsize, dpi, animated=False)
    flight.show_path(0, record.steps)
    flight.show_moment(record.steps)
    series.show_traces(0, record.steps)
    FigureCanvasAgg(fig)
    return fig


def flights_figure(
    records: Sequence[FlightRecord], columns: int = 2, tile_size=(5.6, 3.7), dpi: float = 100.0
):
    """Top-down views of several flights at their ends, in rows of ``columns``, each titled
    with its seed, outcome, duration, mean speed against v_des and mean AoI; one speed colour
    bar and one legend for all. ``tile_size`` (width, height), inches, per view."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    records = list(records)
    if not records:
        raise ValueError("flights_figure needs at least one flight")
    if columns < 1:
        raise ValueError(f"columns must be >= 1, got {columns}")
    columns = min(columns, len(records))
    rows = math.ceil(len(records) / columns)
    fig = Figure(
        figsize=(tile_size[0] * columns + 1.0, tile_size[1] * rows + 0.8),
        dpi=dpi,
        layout="constrained",
    )
    axes = np.atleast_1d(fig.subplots(rows, columns, squeeze=False)).ravel()
    norm = speed_norm(records)
    handles, flight = [], None
    for ax, record in zip(axes, records, strict=False):
        handles = _draw_world(ax, record)
        flight = _FlightOnMap(ax, record, norm)
        flight.show_path(0, record.steps)
        flight.show_moment(record.steps)
        ax.set_title(
            f"seed {record.seed}: {record.outcome} after {record.duration:.1f} s\n"
            f"{record.mean_speed:.2f} of {float(record.v_des[-1]):.2f} m/s, "
            f"mean AoI {record.mean_aoi * 1e3:.0f} ms",
            color=OUTCOME_COLOURS.get(record.outcome, "black"),
            fontsize=10,
        )
    for ax in axes[len(records) :]:
        ax.set_axis_off()
    fig.colorbar(flight.path, ax=list(axes), label="speed (m/s)", shrink=0.8, pad=0.01)
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8)
    fig.suptitle(
        f"{len(records)} flights, {records[0].timing} perception", fontsize=12, weight="bold"
    )
    FigureCanvasAgg(fig)
    return fig


def figure_rgb(fig) -> np.ndarray:
    """The (H, W, 3) uint8 picture of a matplotlib figure, drawn on an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def gif_steps(steps: int, every: int) -> np.ndarray:
    """The steps an animation of a ``steps``-step flight shows: 0, every, 2 every, ... and
    the last step, (ceil(steps / every) + 1,) int."""
    if every < 1:
        raise ValueError(f"every must be >= 1 step, got {every}")
    shown = np.arange(0, steps + 1, every)
    return shown if shown[-1] == steps else np.append(shown, steps)


class _Animation:
    """The figure of :func:`flight_frames` with its overlay: the clock above the map's left
    end, the frame-arrival lamp above its right end."""

    def __init__(self, record: FlightRecord, figsize, dpi: float):
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.record = record
        self.fig, self.flight, self.series = _flight_layout(record, figsize, dpi, animated=True)
        ax = self.ax_map = self.flight.body.axes
        above = {"transform": ax.transAxes, "va": "bottom"}
        # Written first with the widest text, so that the layout keeps room above the map.
        self.clock = ax.text(
            0.0,
            1.015,
            _clock(99.99, 9.99, 999),
            ha="left",
            family="monospace",
            fontsize=10,
            **above,
        )
        ax.text(LAMP_XY[0] - 0.02, 1.015, "new LiDAR frame", ha="right", fontsize=9, **above)
        (self.lamp,) = ax.plot(*LAMP_XY, transform=ax.transAxes, marker="o", ms=11, clip_on=False)
        self.clock.set_animated(True)
        self.lamp.set_animated(True)
        self.canvas = FigureCanvasAgg(self.fig)
        self.canvas.draw()  # everything that stays: world, axes, labels, titles

    def lamp_pixel(self) -> tuple[int, int]:
        """(row, column) of the lamp's centre in the pictures."""
        x, y = self.ax_map.transAxes.transform(LAMP_XY)
        return int(self.canvas.get_width_height()[1] - y), int(x)

    def frames(self, every: int) -> list[np.ndarray]:
        r, fig, canvas = self.record, self.fig, self.canvas
        flight, series, clock, lamp = self.flight, self.series, self.clock, self.lamp
        background = canvas.copy_from_bbox(fig.bbox)
        growing = [flight.path, *series.traces]
        moving = [*flight.moment, *series.cursors, clock, lamp]
        shown = gif_steps(r.steps, every)
        frames, before = [], 0
        for k, lit in zip(shown, lamp_lit(r.new_frame, shown), strict=True):
            canvas.restore_region(background)
            flight.show_path(before, k)
            series.show_traces(before, k)
            for artist in growing:
                fig.draw_artist(artist)
            background = canvas.copy_from_bbox(fig.bbox)
            flight.show_moment(k)
            series.show_cursor(k)
            clock.set_text(_clock(r.time[k], r.speed[k], r.aoi[k] * 1e3))
            lamp.set(mfc=LIDAR if lit else "white", mec=LIDAR if lit else "0.6")
            for artist in moving:
                fig.draw_artist(artist)
            frames.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
            before = k
        return frames


def flight_frames(
    record: FlightRecord, every: int = 5, figsize=(7.4, 7.2), dpi: float = 80.0
) -> list[np.ndarray]:
    """The animation of a flight as (H, W, 3) uint8 pictures, one per step of
    :func:`gif_steps`: the figure of :func:`flight_figure` at that step, with the clock
    (s), speed (m/s) and AoI (ms) written over the top-down view and a lamp lit when a
    LiDAR frame arrived since the picture before (:func:`lamp_lit`).

    Drawn by blitting: the world, axes and titles once; what only grows (the path, the
    traces) is drawn piece by piece onto a kept background; what moves (the vehicle, the
    hits, the cursors, the overlay) is drawn anew in every picture."""
    gif_steps(record.steps, every)  # checks every
    return _Animation(record, figsize, dpi).frames(every)


def lamp_lit(new_frame: np.ndarray, shown: np.ndarray) -> np.ndarray:
    """(len(shown),) bool: whether a LiDAR frame arrived (``new_frame`` (T + 1,) bool, per
    step) at a shown step or at a step since the shown step before; the first shown step
    counts only itself."""
    new_frame = np.asarray(new_frame, dtype=bool)
    count = np.concatenate([[0], np.cumsum(new_frame)])  # count[k] = arrivals before step k
    shown = np.asarray(shown, dtype=np.int64)
    since = np.concatenate([[shown[0]], shown[:-1] + 1])
    return count[shown + 1] > count[since]


def _clock(t: float, speed: float, aoi_ms: float) -> str:
    return f"t {t:5.2f} s   speed {speed:4.2f} m/s   AoI {aoi_ms:3.0f} ms"


def write_flight_gif(
    record: FlightRecord, path: str | Path, every: int = 5, hold_last_s: float = 2.0
) -> Path:
    """Write :func:`flight_frames` (a picture every ``every`` steps) as a looping GIF at
    ``path`` played in real time, the last picture held ``hold_last_s`` seconds; returns
    the path."""
    from asyncnav.envs.render import write_gif

    frames = flight_frames(record, every=every)
    return write_gif(frames, path, fps=1.0 / (every * record.step_dt), hold_last_s=hold_last_s)
