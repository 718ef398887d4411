"""Ray casting on triangle-mesh scenes: asyncnav's parry3d path against Open3D's
RaycastingScene (Embree), one thread each, on the same triangles and rays.

Scenes of about 1k, 10k and 100k triangles: a closed room 40 x 20 x 8 m (12 triangles) holding
rocks, icospheres of random radius 0.3-1.5 m subdivided to reach the triangle count, scattered
over its floor. The sensor is at (20, 0, 1.5) m; one 20k-ray Mid-360-like frame, 20 m range.
Prints the median rays/s of each path over interleaved repeats (``round_robin`` of
bench_raycast.py), their ratio and how often the two agree.

    python benches/bench_mesh_raycast.py [--repeats 50]

Embree's scene (its BVH) is built once outside the timing, as asyncnav's world is: both
figures are the cast alone plus each library's call overhead.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_raycast import MAX_RANGE, SENSOR, machine, round_robin

import asyncnav
from asyncnav import Lidar, World


def room(lo=(0.0, -10.0, 0.0), hi=(40.0, 10.0, 8.0)) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (8, 3) and triangles (12, 3) of a closed box."""
    v = np.array([[hi[a] if k >> a & 1 else lo[a] for a in range(3)] for k in range(8)])
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    t = np.array([[q[0], q[1], q[2]] for q in quads] + [[q[0], q[2], q[3]] for q in quads])
    return v.astype(np.float32), t.astype(np.int64)


def rock_scene(triangles: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The room and rocks (icospheres of 1280 triangles, 80 for the smallest scene) that
    bring the scene to about ``triangles`` triangles."""
    import trimesh

    rng = np.random.default_rng(seed)
    subdivisions = 1 if triangles <= 2_000 else 3
    unit = trimesh.creation.icosphere(subdivisions=subdivisions)
    count = max(1, round((triangles - 12) / len(unit.faces)))
    verts, tris = [room()[0]], [room()[1]]
    base = 8
    for _ in range(count):
        while True:
            c = rng.uniform([1, -9, 0], [39, 9, 3])
            if np.hypot(*(c[:2] - SENSOR[:2])) > 2.5:  # keep the sensor clear
                break
        r = rng.uniform(0.3, 1.5)
        verts.append((unit.vertices * r + c).astype(np.float32))
        tris.append(unit.faces + base)
        base += len(unit.vertices)
    return np.concatenate(verts), np.concatenate(tris)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument(
        "--triangles", type=int, nargs="+", default=[1_000, 10_000, 100_000], help="scene sizes"
    )
    args = ap.parse_args()
    import open3d as o3d

    dirs = Lidar().directions(0.0)
    n = len(dirs)
    origins = np.repeat(SENSOR[None], n, axis=0)
    rays = o3d.core.Tensor(np.concatenate([origins, dirs], axis=1).astype(np.float32))
    print(f"# machine: {machine()}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    print(f"# {n} rays from {SENSOR}, range {MAX_RANGE} m; one thread each")
    print()
    print("| triangles | asyncnav M rays/s | Embree M rays/s | asyncnav / Embree | agree |")
    print("|---:|---:|---:|---:|---:|")
    asyncnav.set_num_threads(1)
    for target in args.triangles:
        verts, tris = rock_scene(target)
        # The room's floor is the ground: the world's analytic ground is at z = 0 as well.
        world = World(meshes=[(verts, tris)])
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(tris.astype(np.uint32)))
        paths = {
            "asyncnav": (1, lambda w=world: w.cast_rays(SENSOR, dirs, MAX_RANGE)),
            "embree": (1, lambda s=scene: s.cast_rays(rays, nthreads=1)),
        }
        figures = round_robin(paths, args.repeats)
        ours = world.cast_rays(SENSOR, dirs, MAX_RANGE)
        t_hit = scene.cast_rays(rays, nthreads=1)["t_hit"].numpy()
        t_hit = np.where(t_hit < MAX_RANGE, t_hit, np.inf)
        same = np.isinf(t_hit) == np.isinf(ours)
        both = np.isfinite(t_hit) & np.isfinite(ours)
        same[both] &= np.abs(t_hit[both] - ours[both]) < 1e-3
        a, e = figures["asyncnav"][0], figures["embree"][0]
        print(
            f"| {len(tris):,} | {n / a / 1e6:.2f} | {n / e / 1e6:.2f} | {e / a:.2f}x "
            f"| {same.mean():.5f} |"
        )


if __name__ == "__main__":
    main()
