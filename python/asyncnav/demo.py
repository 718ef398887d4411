"""A first look at asyncnav: ``asyncnav demo``.

:func:`main` pillarizes a LiDAR frame of a small generated scene. The scene is analytic
(numpy): a ground plane 1.5 m below the sensor and a few vertical poles ahead. Rays follow a
Mid-360-like field of view (360 deg azimuth, -7..+52 deg elevation). :func:`tour` adds a table
of the pretrained policy's rates and pictures of a few of its flights.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import asyncnav
from asyncnav.spec import NAV_DEFAULTS, TABLE_I_SPEED

#: (x, y, radius) of the poles, metres, body frame.
POLES = [(3.0, 0.8, 0.25), (5.0, -1.5, 0.3), (7.5, 2.5, 0.3), (4.0, -4.0, 0.2)]
SENSOR_HEIGHT = 1.5  # m above the ground


def demo_cloud(num_rays: int = 20_000, seed: int = 0) -> np.ndarray:
    """(N, 3) float32 hit points of one 10 Hz frame in the sensor frame, N <= num_rays."""
    rng = np.random.default_rng(seed)
    azimuth = rng.uniform(-np.pi, np.pi, num_rays)
    elevation = np.radians(rng.uniform(-7.0, 52.0, num_rays))
    d = np.stack(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ],
        axis=1,
    )
    t = np.full(num_rays, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        ground = np.where(d[:, 2] < 0, -SENSOR_HEIGHT / d[:, 2], np.inf)
    t = np.minimum(t, ground)
    for cx, cy, radius in POLES:  # ray / infinite vertical cylinder, first hit
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = -2 * (d[:, 0] * cx + d[:, 1] * cy)
        c = cx * cx + cy * cy - radius * radius
        disc = b * b - 4 * a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            hit = (-b - np.sqrt(disc)) / (2 * a)
        t = np.where((disc >= 0) & (hit > 0), np.minimum(t, hit), t)
    t = np.where(t <= 40.0, t, np.inf)  # Mid-360 range
    keep = np.isfinite(t)
    return (d[keep] * t[keep, None]).astype(np.float32)


def ascii_image(image: np.ndarray, r_max: float) -> str:
    """Rows of characters, nearer is darker: '#' < 2 m, '+' < 4 m, '.' < r_max, ' ' empty."""
    chars = np.full(image.shape, " ")
    chars[image < r_max] = "."
    chars[image < 4.0] = "+"
    chars[image < 2.0] = "#"
    # Columns ascend in azimuth (right to left as seen from behind the sensor): flip to draw.
    return "\n".join("|" + "".join(row[::-1]) + "|" for row in chars)


def main(num_rays: int = 20_000, repeats: int = 200) -> None:
    """Pillarize one generated frame; print the image, its shape and the kernel's timing."""
    grid = asyncnav.PillarGrid()
    points = demo_cloud(num_rays)
    image = asyncnav.pillarize(points, grid)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        asyncnav.pillarize(points, grid)
        times.append(time.perf_counter() - t0)
    median = float(np.median(times))
    print(f"asyncnav {asyncnav.__version__}: pillar pseudo-image of one generated LiDAR frame")
    print(f"points: {points.shape}  ->  image {image.shape} {image.dtype} (n_phi x n_theta)")
    print(ascii_image(image, grid.r_max))
    print(
        f"nearest return {image.min():.2f} m; {np.count_nonzero(image < grid.r_max)} of "
        f"{image.size} pixels hit"
    )
    print(
        f"pillarize: {median * 1e6:.1f} us per frame ({median / len(points) * 1e9:.2f} ns/point,"
        f" median of {repeats})"
    )


#: (timing, row label, with the safety shield) of the demo's table.
_TABLE_ROWS = (
    ("async", "async 10 Hz", False),
    ("ideal", "ideal 100 Hz", False),
    ("async", "async 10 Hz + safety shield", True),
    ("ideal", "ideal 100 Hz + safety shield", True),
)


def tour(
    num_rays: int = 20_000, repeats: int = 200, trials: int = 50, out: str | Path = "asyncnav-demo"
) -> None:
    """:func:`main`, then the pretrained policy's rates on ``trials`` worlds (seed 12345) per
    row of a table (async and ideal perception, without and with the safety shield), and
    ``out``/flights.png (four flights' top-down views), ``out``/flight.png (one flight's
    figure: top-down view, speed and AoI over time) and flight.gif (that flight animated).
    The flying runs with one torch thread (:func:`asyncnav.threads.thread_counts`)."""
    from asyncnav.evaluation import flights_picture, fly
    from asyncnav.models.io import load_policy
    from asyncnav.pilots import LearnedPilot
    from asyncnav.threads import thread_counts

    main(num_rays=num_rays, repeats=repeats)
    pilot = LearnedPilot(load_policy("pretrained"))
    print(
        f"\nthe pretrained policy on {trials} new forests per row "
        f"(density {NAV_DEFAULTS['density']} /m^2, {TABLE_I_SPEED} m/s, seed 12345; the paper's "
        "Table I setting):"
    )
    # One torch thread: the policy's batches are small, and more threads only wait on each
    # other and on the simulator (minutes instead of seconds on a busy machine).
    with thread_counts(torch_threads=1):
        _table(pilot, trials)
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        flights = flights_picture(pilot, seeds=range(4), out=out / "flights.png", timing="async")
        outcomes = ", ".join(f["outcome"] for f in flights)
        print(f"\nwrote {out}/flights.png: four async flights ({outcomes})")
        fly(pilot, seed=3, out_dir=out, timing="async")
    print(
        f"wrote {out}/flight.png (the last of them: top-down view, speed and AoI over time) and "
        f"{out}/flight.gif (the same flight in real time, a lamp lit at each LiDAR frame)"
    )


def _table(pilot, trials: int) -> None:
    """Print the demo's table: one row per :data:`_TABLE_ROWS` entry, ``trials`` worlds."""
    from asyncnav.evaluation import evaluate
    from asyncnav.safety import SafetyShield

    print(f"| perception | success | collision | limit | timeout | mean speed m/s |\n|{'---|' * 6}")
    for timing, label, shielded in _TABLE_ROWS:
        shield = SafetyShield() if shielded else None
        r = evaluate(pilot, trials=trials, timing=timing, seed=12345, shield=shield)
        print(
            f"| {label} | {r['success_rate']:.1%} | {r['collision_rate']:.1%} | "
            f"{r['limit_rate']:.1%} | {r['timeout_rate']:.1%} | {r['mean_speed']:.2f} |"
        )
    print(
        f"({trials} worlds move these rates by several points; on 1000 worlds, and beside "
        "the paper's 91.08 / 93.67 %, see BENCHMARKS.md. The safety shield, asyncnav.safety, "
        "is not part of the paper's system: it filters the policy's actions on its own "
        "pseudo-image and state)"
    )
