"""Ray casting on a reference forest scene: asyncnav vs Open3D's RaycastingScene (Embree).

Scene: a forest of 160 prisms over 40 x 20 m (density 0.2, sides 0.4..0.6 m, 10 m tall) on the
ground, the sensor at 1.5 m inside it, one 20k-ray Mid-360-like frame, 20 m range. Prints the
median rays/s of every path over many interleaved repeats, and their ratios, from one run.

    python benches/bench_raycast.py [--repeats 200]

asyncnav's figures include everything a call does (argument conversion, the per-scan azimuth
index built for that origin, the cast); Open3D's scene (its BVH) is built once outside the
timing, which favours it.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import time

import numpy as np

import asyncnav
from asyncnav import Lidar, World

SENSOR = np.array([20.0, 0.0, 1.5], np.float32)
MAX_RANGE = 20.0


def reference_scene():
    world = World.forest(
        length=40.0,
        width=20.0,
        density=0.2,
        side=(0.4, 0.6),
        height=(10.0, 10.0),
        keep_clear=[(float(SENSOR[0]), float(SENSOR[1]), 0.5)],
        seed=0,
    )
    directions = Lidar().directions(0.0)
    return world, directions


def box_triangles(boxes: np.ndarray, ground_half: float = 500.0):
    """Vertices (V, 3) and triangles (T, 3) of every box (12 triangles) and the ground."""
    corners = np.array(
        [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float64
    )
    faces = np.array(
        [
            [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
            [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
        ]
    )  # fmt: skip
    verts, tris = [], []
    for cx, cy, cz, sx, sy, sz, yaw in boxes.astype(np.float64):
        local = corners * 0.5 * np.array([sx, sy, sz])
        c, s = np.cos(yaw), np.sin(yaw)
        world = np.stack(
            [c * local[:, 0] - s * local[:, 1] + cx, s * local[:, 0] + c * local[:, 1] + cy,
             local[:, 2] + cz],
            axis=1,
        )  # fmt: skip
        tris.append(faces + 8 * len(verts))
        verts.append(world)
    g = ground_half
    base = 8 * len(verts)
    verts.append(np.array([[-g, -g, 0], [g, -g, 0], [g, g, 0], [-g, g, 0]], np.float64))
    tris.append(np.array([[base, base + 1, base + 2], [base, base + 2, base + 3]]))
    return np.concatenate(verts).astype(np.float32), np.concatenate(tris).astype(np.uint32)


def round_robin(paths: dict, repeats: int, warm_switch: bool = True) -> dict:
    """Median wall and process-CPU seconds per call of every path, timed in turns (one call of
    each path per round) so that a shared machine's changing load hits all paths alike. A path
    is (threads, fn); the pool is resized outside the timing. Resizing starts new worker
    threads, so with `warm_switch` one untimed call follows each resize: the timed call then
    meets the team as back-to-back calls (a rollout) do, not threads still starting."""
    wall = {name: [] for name in paths}
    cpu = {name: [] for name in paths}
    for threads, fn in paths.values():
        asyncnav.set_num_threads(threads)
        fn()
    for _ in range(repeats):
        for name, (threads, fn) in paths.items():
            if asyncnav.get_num_threads() != threads:
                asyncnav.set_num_threads(threads)
                if warm_switch:
                    fn()
            c0, t0 = time.process_time(), time.perf_counter()
            fn()
            t1, c1 = time.perf_counter(), time.process_time()
            wall[name].append(t1 - t0)
            cpu[name].append(c1 - c0)
    return {
        name: (float(np.median(wall[name])), float(np.median(cpu[name])), float(min(wall[name])))
        for name in paths
    }


def machine() -> str:
    try:
        model = next(
            line.split(":", 1)[1].strip()
            for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.split("\n")
            if line.startswith("Model name")
        )
    except (StopIteration, OSError):
        model = platform.processor()
    nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    return f"{model}, nproc {nproc}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument(
        "--cold-switch",
        action="store_true",
        help="time the first call after each thread-count change too (by default one untimed "
        "call follows each change: the first call meets worker threads that are still starting)",
    )
    args = ap.parse_args()
    world, dirs = reference_scene()
    n = len(dirs)
    boxes = world.boxes
    origins = np.repeat(SENSOR[None], n, axis=0)
    lidar = Lidar(max_range=MAX_RANGE, min_range=0.0)
    ident = np.array([1, 0, 0, 0], np.float32)
    print(f"# machine: {machine()}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    print(f"# scene: {len(boxes)} prisms, {n} rays, range {MAX_RANGE} m, sensor {SENSOR}")

    envs = 16
    pos = np.repeat(SENSOR[None], envs, axis=0)
    quat = np.repeat(ident[None], envs, axis=0)
    paths = {}
    for threads in (1, 2):
        paths[f"asyncnav cast_rays, shared origin, {threads} thread"] = (
            threads,
            lambda: world.cast_rays(SENSOR, dirs, MAX_RANGE),
        )
        paths[f"asyncnav cast_rays, any origin (R, 3), {threads} thread"] = (
            threads,
            lambda: world.cast_rays(origins, dirs, MAX_RANGE),
        )
    paths["asyncnav cast_rays, parry3d BVH backend, 1 thread"] = (
        1,
        lambda: world.cast_rays(SENSOR, dirs, MAX_RANGE, backend="parry"),
    )
    paths["asyncnav Lidar.scan_ranges (attitude + cast), 1 thread"] = (
        1,
        lambda: lidar.scan_ranges(world, SENSOR, ident, 0.0),
    )
    paths["asyncnav Lidar.scan_image (fused, rays in view only), 1 thread"] = (
        1,
        lambda: lidar.scan_image(world, SENSOR, ident, 0.0),
    )
    # A batch of envs (one frame each) shows the env-parallel path; rows are per env.
    batch = {}
    for threads in (1, 2):
        name = f"asyncnav Lidar.scan_ranges_batch, {envs} envs, {threads} thread"
        paths[name] = (threads, lambda: lidar.scan_ranges_batch(world, pos, quat, 0.0))
        batch[name] = envs
    reference = None
    try:
        import open3d as o3d

        verts, tris = box_triangles(boxes)
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(tris))
        rays = o3d.core.Tensor(np.concatenate([origins, dirs], axis=1).astype(np.float32))
        for threads in (1, 2):
            paths[f"Open3D RaycastingScene (Embree), {threads} thread"] = (
                1,
                lambda t=threads: scene.cast_rays(rays, nthreads=t),
            )
        reference = "Open3D RaycastingScene (Embree), 1 thread"
    except ImportError:
        print("# open3d not importable: no Embree reference in this run")

    figures = round_robin(paths, args.repeats, warm_switch=not args.cold_switch)
    print(f"# thread-count switch: {'cold' if args.cold_switch else 'one untimed call after each'}")
    for name, per in batch.items():
        figures[name] = tuple(v / per for v in figures[name])

    ours = world.cast_rays(SENSOR, dirs, MAX_RANGE)
    if reference:
        t_hit = scene.cast_rays(rays, nthreads=1)["t_hit"].numpy()
        t_hit = np.where(t_hit < MAX_RANGE, t_hit, np.inf)
        both = np.isfinite(t_hit) & np.isfinite(ours)
        agree = (np.isinf(t_hit) == np.isinf(ours)).mean()
        err = np.abs(t_hit[both] - ours[both]).max() if both.any() else 0.0
        print(f"# agreement with Embree: hit/miss {agree:.5f}, max |dt| {err:.2e} m")

    print()
    print("(batch rows: per env and frame; scan_image casts only the rays the image sees, so its")
    print(" M rays/s counts the frame's 20k rays per image)")
    print("| path | median wall ms / frame | M rays/s (wall) | M rays/s per CPU-second |")
    print("|---|---:|---:|---:|")
    for name, (sec, cpu, _) in figures.items():
        per_cpu = f"{n / cpu / 1e6:.1f}" if cpu > 0 else "n/a"
        print(f"| {name} | {sec * 1e3:.3f} | {n / sec / 1e6:.1f} | {per_cpu} |")
    print()

    def wall(name):
        return figures[name][0]

    def cpu(name):
        return figures[name][1]

    def fastest(name):
        return figures[name][2]

    one = "asyncnav cast_rays, shared origin, 1 thread"
    two = "asyncnav cast_rays, shared origin, 2 thread"
    any1 = "asyncnav cast_rays, any origin (R, 3), 1 thread"
    any2 = "asyncnav cast_rays, any origin (R, 3), 2 thread"
    b1 = f"asyncnav Lidar.scan_ranges_batch, {envs} envs, 1 thread"
    b2 = f"asyncnav Lidar.scan_ranges_batch, {envs} envs, 2 thread"
    print(
        f"shared origin, 2 threads / 1 thread (wall): {wall(one) / wall(two):.2f}x medians, "
        f"{fastest(one) / fastest(two):.2f}x fastest calls (>= 1.8x)"
    )
    print(f"any origin, 2 threads / 1 thread (wall): {wall(any1) / wall(any2):.2f}x")
    print(f"scan_ranges_batch, 2 threads / 1 thread (wall): {wall(b1) / wall(b2):.2f}x")
    print(
        f"shared origin, 1 thread: {n / wall(one) / 1e6:.1f} M rays/s wall, "
        f"{n / cpu(one) / 1e6:.1f} per CPU-second (target >= 30)"
    )
    print(
        f"any origin, 1 thread: {n / wall(any1) / 1e6:.1f} M rays/s wall, "
        f"{n / cpu(any1) / 1e6:.1f} per CPU-second (target >= 15)"
    )
    if reference:
        emb = reference
        emb2 = "Open3D RaycastingScene (Embree), 2 thread"
        print(
            f"shared origin vs Embree, 1 thread each: {wall(emb) / wall(one):.2f}x wall, "
            f"{cpu(emb) / cpu(one):.2f}x CPU (target >= 4x)"
        )
        print(
            f"any origin vs Embree, 1 thread each: {wall(emb) / wall(any1):.2f}x wall, "
            f"{cpu(emb) / cpu(any1):.2f}x CPU"
        )
        print(
            f"Embree 2 threads / 1 thread (wall, the machine's control): "
            f"{wall(emb) / wall(emb2):.2f}x"
        )


if __name__ == "__main__":
    main()
