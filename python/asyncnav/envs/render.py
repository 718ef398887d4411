"""Top-down pictures of a flight: prisms, the vehicle, its trajectory, the current scan.

Pure numpy rasterisation (no plotting library); files are written with Pillow. World frame:
x along the path drawn to the right, y (left) drawn up.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from asyncnav.files import write_atomically
from asyncnav.spec import NAV_DEFAULTS

BACKGROUND = (245, 245, 240)
OBSTACLE = (70, 80, 90)
TRAJECTORY = (30, 110, 220)
VEHICLE = (220, 60, 40)
GOAL = (40, 170, 60)
SCAN = (250, 170, 0)
BAND = (190, 70, 170)


class Canvas:
    """An RGB image over the world rectangle ``bounds`` = (x_min, x_max, y_min, y_max), m."""

    def __init__(self, bounds: Sequence[float], pixels_per_meter: float = 20.0):
        x0, x1, y0, y1 = (float(b) for b in bounds)
        if not (x1 > x0 and y1 > y0 and pixels_per_meter > 0):
            raise ValueError(f"bounds must be (x_min < x_max, y_min < y_max), got {bounds}")
        self.x0, self.y1, self.ppm = x0, y1, float(pixels_per_meter)
        self.width = max(1, round((x1 - x0) * self.ppm))
        self.height = max(1, round((y1 - y0) * self.ppm))
        self.image = np.empty((self.height, self.width, 3), np.uint8)
        self.image[:] = BACKGROUND
        cols, rows = np.meshgrid(np.arange(self.width), np.arange(self.height))
        # World coordinates of every pixel centre.
        self.px = self.x0 + (cols + 0.5) / self.ppm
        self.py = self.y1 - (rows + 0.5) / self.ppm

    def to_pixel(self, xy: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) integer pixel indices of world points (K, 2), clipped to the image."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        cols = np.floor((xy[:, 0] - self.x0) * self.ppm).astype(np.int64)
        rows = np.floor((self.y1 - xy[:, 1]) * self.ppm).astype(np.int64)
        inside = (cols >= 0) & (cols < self.width) & (rows >= 0) & (rows < self.height)
        return rows[inside], cols[inside]

    def boxes(self, boxes: npt.ArrayLike, color=OBSTACLE) -> None:
        """Fill yawed rectangles; boxes (M, 7) = (cx, cy, cz, sx, sy, sz, yaw)."""
        for cx, cy, _, sx, sy, _, yaw in np.asarray(boxes, dtype=np.float64).reshape(-1, 7):
            dx, dy = self.px - cx, self.py - cy
            c, s = np.cos(yaw), np.sin(yaw)
            u, v = c * dx + s * dy, -s * dx + c * dy  # pixel centre in the box frame
            self.image[(np.abs(u) <= sx / 2) & (np.abs(v) <= sy / 2)] = color

    def disc(self, center: Sequence[float], radius: float, color, ring: bool = False) -> None:
        """A filled disc, or a one-pixel ring when ``ring``."""
        d = np.hypot(self.px - center[0], self.py - center[1])
        mask = np.abs(d - radius) <= 0.75 / self.ppm if ring else d <= radius
        self.image[mask] = color

    def polyline(self, xy: npt.ArrayLike, color, width_m: float = 0.06) -> None:
        """A line through world points (K, 2), sampled every half pixel."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if len(xy) == 1:
            self.points(xy, color)
        for a, b in zip(xy[:-1], xy[1:], strict=True):
            n = max(2, int(np.ceil(np.hypot(*(b - a)) * self.ppm * 2)))
            pts = a + np.linspace(0, 1, n)[:, None] * (b - a)
            self.points(pts, color, radius_px=max(0, round(width_m * self.ppm / 2)))

    def points(self, xy: npt.ArrayLike, color, radius_px: int = 0) -> None:
        """Square dots of ``2 radius_px + 1`` pixels at world points (K, 2)."""
        rows, cols = self.to_pixel(xy)
        for dr in range(-radius_px, radius_px + 1):
            for dc in range(-radius_px, radius_px + 1):
                r, c = np.clip(rows + dr, 0, self.height - 1), np.clip(cols + dc, 0, self.width - 1)
                self.image[r, c] = color


def render_topdown(
    *,
    boxes: npt.ArrayLike,
    bounds: Sequence[float],
    position: Sequence[float] | None = None,
    yaw: float = 0.0,
    vehicle_radius: float = NAV_DEFAULTS["vehicle_radius"],
    trajectory: npt.ArrayLike | None = None,
    goal: Sequence[float] | None = None,
    goal_radius: float = NAV_DEFAULTS["goal_radius"],
    scan: npt.ArrayLike | None = None,
    band: Sequence[float] | None = None,
    pixels_per_meter: float = 20.0,
) -> npt.NDArray[np.uint8]:
    """A (H, W, 3) uint8 top-down picture.

    boxes (M, 7) prisms; position (>= 2,) and yaw (rad) of the vehicle; trajectory (T, >= 2)
    world positions flown; goal (>= 2,) with its radius; scan (K, >= 2) LiDAR hits in the world
    frame; band (y_low, y_high): the flight area's edges, drawn as lines along x. Lengths in
    metres.
    """
    canvas = Canvas(bounds, pixels_per_meter)
    canvas.boxes(boxes)
    if band is not None:
        x0, x1 = float(bounds[0]), float(bounds[1])
        for y in band:
            canvas.polyline([(x0, y), (x1, y)], BAND, width_m=0.04)
    if goal is not None:
        canvas.disc(goal[:2], goal_radius, GOAL, ring=True)
    if trajectory is not None and len(trajectory):
        canvas.polyline(np.asarray(trajectory)[:, :2], TRAJECTORY)
    if scan is not None and len(scan):
        canvas.points(np.asarray(scan)[:, :2], SCAN, radius_px=1)
    if position is not None:
        canvas.disc(position[:2], vehicle_radius, VEHICLE)
        nose = np.asarray(position[:2]) + 2 * vehicle_radius * np.array([np.cos(yaw), np.sin(yaw)])
        canvas.polyline([position[:2], nose], VEHICLE, width_m=0.05)
    return canvas.image


def _rgb(image: npt.ArrayLike, what: str) -> np.ndarray:
    """``image`` as (H, W, 3) uint8; ValueError naming ``what`` otherwise."""
    array = np.asarray(image)
    if array.ndim != 3 or array.shape[2] != 3 or array.dtype != np.uint8:
        raise ValueError(f"{what} must be (H, W, 3) uint8, got {array.shape} {array.dtype}")
    return array


def write_png(image: npt.ArrayLike, path: str | Path) -> Path:
    """Write one (H, W, 3) uint8 picture as PNG; returns the path."""
    from PIL import Image

    picture = Image.fromarray(_rgb(image, "the picture"))
    return write_atomically(path, lambda f: picture.save(f, format="PNG"))


def write_gif(
    frames: Sequence[npt.ArrayLike],
    path: str | Path,
    fps: float = 20.0,
    hold_last_s: float = 0.0,
) -> Path:
    """Write a sequence of (H, W, 3) uint8 pictures of one size as a looping GIF, ``fps``
    pictures per second, the last one shown ``hold_last_s`` seconds longer; returns the path.

    All pictures share one 256-colour palette, taken from the first and the last (the
    background stays one colour from picture to picture, so the GIF stores only what moves).
    """
    from PIL import Image

    if not len(frames):
        raise ValueError("write_gif needs at least one frame")
    if fps <= 0 or hold_last_s < 0:
        raise ValueError(f"fps must be > 0 and hold_last_s >= 0, got {fps}, {hold_last_s}")
    arrays = [_rgb(f, f"frame {i}") for i, f in enumerate(frames)]
    if len({a.shape for a in arrays}) > 1:
        raise ValueError(f"frames must share one size, got {sorted({a.shape for a in arrays})}")
    sample = Image.fromarray(np.concatenate([arrays[0], arrays[-1]], axis=0))
    palette = sample.quantize(256, method=Image.Quantize.MEDIANCUT)
    images = [
        Image.fromarray(a).quantize(palette=palette, dither=Image.Dither.NONE) for a in arrays
    ]
    # Viewers show frames of under 20 ms for about 100 ms: 20 ms is the shortest that plays
    # at its own pace.
    step_ms = max(20, round(1000 / fps))
    durations = [step_ms] * len(images)
    durations[-1] += round(1000 * hold_last_s)

    def save(f) -> None:
        images[0].save(
            f,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=durations,
            loop=0,
        )

    return write_atomically(path, save)
