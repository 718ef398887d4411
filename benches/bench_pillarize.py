"""Pillarize throughput: asyncnav beside the best numpy and torch implementations, one run.

    python benches/bench_pillarize.py

Prints ns/point at N = 1k, 20k (one 10 Hz Mid-360 frame) and 200k for asyncnav.pillarize (one
thread), numpy (np.minimum.at with ignored points sent to a spare bin: the fastest numpy we
know) and torch scatter_reduce(amin) (one thread), their ratios; the 1k-point call time with
Python overhead; and pillarize_batch on one and two threads. Medians of many repeats.
"""

from __future__ import annotations

import datetime
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
import asyncnav  # noqa: E402

from _timing import machine, median_seconds  # noqa: E402

PAPER_MS_PER_FRAME = 0.54  # the paper's pillarization time per frame on its onboard NUC


def numpy_pillarize(p: np.ndarray, g: asyncnav.PillarGrid) -> np.ndarray:
    """The same image in float32 numpy; ignored points go to a spare bin of np.minimum.at."""
    n_phi, n_theta = g.shape
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    with np.errstate(all="ignore"):
        r = np.sqrt(x * x + y * y + z * z)
        col = np.floor((np.arctan2(y, x) - g.theta_min) / g.dtheta)
        row = np.floor((np.arccos(z / r) - g.phi_min) / g.dphi)
        ok = (r >= g.r_min) & (col >= 0) & (col < n_theta) & (row >= 0) & (row < n_phi)
    idx = np.where(ok, row * n_theta + col, n_phi * n_theta).astype(np.intp)
    img = np.full(n_phi * n_theta + 1, g.r_max, np.float32)
    np.minimum.at(img, idx, r)
    return img[:-1].reshape(n_phi, n_theta)


def torch_pillarize(p: torch.Tensor, g: asyncnav.PillarGrid) -> torch.Tensor:
    """The same image with torch.scatter_reduce(amin), ignored points in a spare bin."""
    n_phi, n_theta = g.shape
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    r = torch.sqrt(x * x + y * y + z * z)
    col = torch.floor((torch.atan2(y, x) - g.theta_min) / g.dtheta)
    row = torch.floor((torch.acos(z / r) - g.phi_min) / g.dphi)
    ok = (r >= g.r_min) & (col >= 0) & (col < n_theta) & (row >= 0) & (row < n_phi)
    idx = torch.where(ok, row * n_theta + col, torch.full_like(col, n_phi * n_theta)).long()
    img = torch.full((n_phi * n_theta + 1,), g.r_max, dtype=torch.float32)
    img = img.scatter_reduce(0, idx, r, reduce="amin", include_self=True)
    return img[:-1].reshape(n_phi, n_theta)


def cloud(n: int, seed: int = 0) -> np.ndarray:
    """Points around the sensor, directions uniform on the sphere, ranges 0.2..20 m."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return (d * rng.uniform(0.2, 20.0, (n, 1))).astype(np.float32)


def main() -> None:
    torch.set_num_threads(1)
    grid = asyncnav.PillarGrid()
    print(f"# pillarize benchmark, {datetime.date.today()}, {machine()}")
    print(f"# asyncnav {asyncnav.__version__}, numpy {np.__version__}, torch {torch.__version__}")
    asyncnav.set_num_threads(1)
    print("| N | asyncnav ns/pt | numpy ns/pt | torch ns/pt | vs numpy | vs torch |")
    print("|---|---|---|---|---|---|")
    for n in (1_000, 20_000, 200_000):
        pts = cloud(n)
        tp = torch.from_numpy(pts)
        assert np.allclose(numpy_pillarize(pts, grid), asyncnav.pillarize(pts, grid), rtol=1e-6)
        ours = median_seconds(lambda p=pts: asyncnav.pillarize(p, grid))
        ref_np = median_seconds(lambda p=pts: numpy_pillarize(p, grid), repeats=11)
        ref_t = median_seconds(lambda p=tp: torch_pillarize(p, grid), repeats=11)
        print(
            f"| {n} | {ours / n * 1e9:.2f} | {ref_np / n * 1e9:.2f} | {ref_t / n * 1e9:.2f} "
            f"| {ref_np / ours:.1f}x | {ref_t / ours:.1f}x |"
        )
        if n == 1_000:
            call_us = ours * 1e6
        if n == 20_000:
            frame_ms = ours * 1e3
    print(f"\n1k-point call, Python overhead included: {call_us:.2f} us (target < 5 us)")
    print(
        f"20k-point frame: {frame_ms:.3f} ms, {PAPER_MS_PER_FRAME / frame_ms:.1f}x under the "
        f"paper's {PAPER_MS_PER_FRAME} ms"
    )

    clouds = [cloud(20_000, seed) for seed in range(64)]
    times = {}
    for threads in (1, 2):
        asyncnav.set_num_threads(threads)
        times[threads] = median_seconds(lambda: grid.pillarize_batch(clouds), repeats=15)
        per_pt = times[threads] / (64 * 20_000) * 1e9
        print(
            f"pillarize_batch 64 x 20k, {threads} thread(s): {times[threads] * 1e3:.2f} ms "
            f"({per_pt:.2f} ns/pt)"
        )
    print(f"two threads / one: {times[1] / times[2]:.2f}x (target >= 1.7x)")


if __name__ == "__main__":
    main()
