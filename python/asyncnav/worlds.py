"""Worlds a user brings: shapes given as dicts, triangle meshes read from files, and world
files (TOML or JSON) that list both with the route to fly.

A shape is a dict with a ``type`` and its sizes, in metres, world frame (x forward, y left,
z up); ``center`` is where its own frame sits, and ``rotation`` (a unit quaternion (w, x, y, z))
or ``yaw`` (rad about +z) turns it (upright by default; axial shapes have their axis along
their own z)::

    {"type": "box", "center": [4, 0, 1], "size": [1, 2, 2], "yaw": 0.3}
    {"type": "cylinder", "center": [6, 1, 2], "radius": 0.3, "height": 4}
    {"type": "sphere", "center": [8, 0, 1.5], "radius": 0.5}
    {"type": "capsule", "a": [9, -1, 1], "b": [9, 1, 2], "radius": 0.2}   # or center/height
    {"type": "mesh", "path": "room.obj", "scale": 1, "translation": [0, 0, 0], "yaw": 0}

Boxes turned about z only are upright prisms and go to the prism kernels; every other shape
is solid and goes to parry3d's BVH; meshes are surfaces (the vehicle may fly inside a room),
cast through obvhs's wide BVH.
A shape with a ``motion`` is a mover, a rapier body placed where the dict says at time 0::

    {"type": "capsule", "center": [10, -4, 0.85], "radius": 0.25, "height": 1.2,
     "motion": {"type": "straight", "velocity": [0, 1.2, 0]}}
    {"type": "sphere", "center": [8, 0, 2], "radius": 0.3,
     "motion": {"type": "back_and_forth", "to": [8, 3, 2], "speed": 1.0}}
    {"type": "cylinder", "center": [12, 0, 2.5], "radius": 0.05, "height": 1.0,
     "yaw": 0, "motion": {"type": "hanging", "anchor": [12, 0, 3.5]}}
    {"type": "box", "center": [5, 1, 3], "size": [0.3, 0.3, 0.3], "motion": {"type": "falling"}}

A world file holds the route and the shapes::

    start = [0, 0, 1.5]
    goal = [20, 0, 1.5]
    [[obstacles]]
    type = "cylinder"
    center = [6, 1, 2]
    radius = 0.3
    height = 4

Mesh paths are relative to the file. The route runs along +x as in the forest task: the
flight area is the task's (``area_margin`` before the start and beyond the goal, within
``flight_half_width`` of the goal across y, below the ceiling).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from asyncnav._core import World
from asyncnav.geometry import quaternion_matrix

#: The shape types of a dict and the size keys each takes.
SHAPE_TYPES: Mapping[str, tuple[str, ...]] = {
    "box": ("size",),
    "cylinder": ("radius", "height"),
    "sphere": ("radius",),
    "capsule": ("radius", "height"),
    "mesh": ("path",),
}

#: The motion types of a mover and the keys each takes.
MOTION_TYPES: Mapping[str, tuple[str, ...]] = {
    "straight": ("velocity",),
    "back_and_forth": ("to", "speed"),
    "hanging": ("anchor",),
    "falling": (),
}

#: A quaternion turned by less than this about x or y counts as upright (a box goes to the
#: prism kernels).
_UPRIGHT_TOLERANCE = 1e-6


class WorldFileError(ValueError):
    """A shape dict or world file that does not say what it must; the message names the
    entry and what was expected."""


@dataclass(frozen=True)
class WorldFile:
    """A world with the route to fly through it: ``start`` and ``goal`` (3,) m, world frame;
    ``path``, the file it was read from (None when built in code)."""

    world: World
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    path: Path | None = None

    def keywords(self) -> dict[str, Any]:
        """The ForestNav keywords that fly this world (``world``, ``start``, ``goal``)."""
        return {"world": self.world, "start": self.start, "goal": self.goal}


def _vector(d: Mapping[str, Any], key: str, n: int, where: str, default=None) -> list[float]:
    value = d.get(key, default)
    if value is None:
        raise WorldFileError(f"{where}: {key!r} is missing (expected {n} numbers)")
    try:
        out = [float(v) for v in value]
    except (TypeError, ValueError):
        raise WorldFileError(f"{where}: {key!r} must be {n} numbers, got {value!r}") from None
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise WorldFileError(f"{where}: {key!r} must be {n} finite numbers, got {value!r}")
    return out


def _number(d: Mapping[str, Any], key: str, where: str) -> float:
    if key not in d:
        raise WorldFileError(f"{where}: {key!r} is missing")
    try:
        value = float(d[key])
    except (TypeError, ValueError):
        raise WorldFileError(f"{where}: {key!r} must be a number, got {d[key]!r}") from None
    if not math.isfinite(value):
        raise WorldFileError(f"{where}: {key!r} must be a finite number, got {d[key]!r}")
    return value


def _scale(scale: Any, where: str) -> list[float]:
    """A mesh's scale as three factors > 0 (one number is all three), or WorldFileError."""
    factors = _vector({"scale": [scale] * 3 if np.ndim(scale) == 0 else scale}, "scale", 3, where)
    if min(factors) <= 0:
        raise WorldFileError(f"{where}: 'scale' must be > 0 (one factor or three), got {scale!r}")
    return factors


def _check_keys(d: Mapping[str, Any], allowed: Iterable[str], where: str) -> None:
    """WorldFileError naming the keys of ``d`` outside ``allowed``: a misspelt key would
    otherwise be left out without a word (an upright box for a "rotaton")."""
    allowed = set(allowed)
    unknown = set(d) - allowed
    if unknown:
        raise WorldFileError(
            f"{where}: unknown keys {sorted(unknown)} (this shape takes {sorted(allowed)})"
        )


def _rotation(d: Mapping[str, Any], where: str) -> list[float]:
    """The quaternion (w, x, y, z) of ``rotation`` or ``yaw`` (identity when neither)."""
    if "rotation" in d and "yaw" in d:
        raise WorldFileError(f"{where}: give 'rotation' or 'yaw', not both")
    if "yaw" in d:
        half = 0.5 * _number(d, "yaw", where)
        return [math.cos(half), 0.0, 0.0, math.sin(half)]
    q = _vector(d, "rotation", 4, where, default=(1.0, 0.0, 0.0, 0.0))
    n = math.sqrt(sum(c * c for c in q))
    if abs(n - 1.0) > 1e-3:
        raise WorldFileError(f"{where}: 'rotation' must be a unit quaternion (w, x, y, z), got {q}")
    return [c / n for c in q]


def _capsule_from_ends(d: Mapping[str, Any], where: str) -> tuple[list[float], list[float], float]:
    """(centre, rotation taking +z onto b - a, height) of a capsule given by its ends."""
    a = np.asarray(_vector(d, "a", 3, where))
    b = np.asarray(_vector(d, "b", 3, where))
    axis = b - a
    height = float(np.linalg.norm(axis))
    z = np.array([0.0, 0.0, 1.0])
    if height < 1e-9:
        q = [1.0, 0.0, 0.0, 0.0]
    else:
        u = axis / height
        w = 1.0 + float(u @ z)
        if w < 1e-9:  # pointing down: half a turn about x
            q = [0.0, 1.0, 0.0, 0.0]
        else:
            v = np.cross(z, u)
            n = math.sqrt(w * w + float(v @ v))
            q = [w / n, *(v / n).tolist()]
    return (0.5 * (a + b)).tolist(), q, height


def shape_from_dict(d: Mapping[str, Any], index: int = 0) -> tuple:
    """The shape tuple ``World(shapes=...)`` takes, ``("prism", row (7,))`` for a box turned
    about z only, or ``("mesh", path, transform)``; ``index`` names the entry in errors."""
    if not isinstance(d, Mapping):
        raise WorldFileError(f"shape {index}: expected a dict with a 'type', got {d!r}")
    kind = d.get("type")
    where = f"shape {index} ({kind})"
    if kind not in SHAPE_TYPES:
        raise WorldFileError(
            f"shape {index}: 'type' must be one of {sorted(SHAPE_TYPES)}, got {kind!r}"
        )
    placed = {"type", "rotation", "yaw"}
    if kind == "mesh":
        _check_keys(d, placed | {"path", "scale", "translation"}, where)
        if not isinstance(d.get("path"), str | Path):
            raise WorldFileError(f"{where}: 'path' must be a file name, got {d.get('path')!r}")
        transform = {
            "scale": _scale(d.get("scale", 1.0), where),
            "translation": _vector(d, "translation", 3, where, default=(0.0, 0.0, 0.0)),
            "rotation": _rotation(d, where),
        }  # fmt: skip
        return ("mesh", d["path"], transform)
    if kind == "capsule" and ("a" in d or "b" in d):
        _check_keys(d, {"type", "a", "b", "radius"}, where)
        center, rotation, height = _capsule_from_ends(d, where)
        return ("capsule", center, rotation, [_number(d, "radius", where), height])
    _check_keys(d, placed | {"center", *SHAPE_TYPES[kind]}, where)
    center = _vector(d, "center", 3, where)
    rotation = _rotation(d, where)
    if kind == "box":
        size = _vector(d, "size", 3, where)
        w, x, y, z = rotation
        if abs(x) < _UPRIGHT_TOLERANCE and abs(y) < _UPRIGHT_TOLERANCE:
            return ("prism", [*center, *size, 2.0 * math.atan2(z, w)])
        return ("box", center, rotation, size)
    dims = [_number(d, key, where) for key in SHAPE_TYPES[kind]]
    return (kind, center, rotation, dims)


def mover_from_dict(d: Mapping[str, Any], index: int = 0) -> tuple:
    """The (shape tuple, motion, values) ``World.add_mover`` takes, from a shape dict with a
    ``motion``; ``index`` names the entry in errors."""
    motion = d.get("motion")
    where = f"mover {index}"
    if not isinstance(motion, Mapping) or motion.get("type") not in MOTION_TYPES:
        raise WorldFileError(
            f"{where}: 'motion' must be a table with a 'type' of {sorted(MOTION_TYPES)}, "
            f"got {motion!r}"
        )
    shape = shape_from_dict({k: v for k, v in d.items() if k != "motion"}, index)
    if shape[0] == "mesh":
        raise WorldFileError(f"{where}: a mesh cannot move; movers are solid shapes")
    if shape[0] == "prism":  # a mover stays a shape whatever its turn
        cx, cy, cz, sx, sy, sz, yaw = shape[1]
        shape = ("box", [cx, cy, cz], [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)],
                 [sx, sy, sz])  # fmt: skip
    kind = motion["type"]
    where = f"{where} ({kind})"
    values: list[float] = []
    for key in MOTION_TYPES[kind]:
        values += (
            [_number(motion, key, where)] if key == "speed" else _vector(motion, key, 3, where)
        )
    return shape, kind, values


def read_mesh(
    path: str | Path,
    *,
    scale: float | Sequence[float] = 1.0,
    translation: Sequence[float] = (0.0, 0.0, 0.0),
    rotation: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float32 m and triangles (T, 3) int64 of the mesh file at ``path`` (OBJ,
    PLY, STL or any format trimesh reads; a scene's meshes are merged), scaled, turned by the
    quaternion (w, x, y, z), then moved by ``translation``."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise WorldFileError(f"mesh file {str(path)!r} does not exist")
    where = f"mesh file {str(path)!r}"
    scale = _scale(scale, where)
    translation = _vector({"translation": translation}, "translation", 3, where)
    rotation = _rotation({"rotation": rotation}, where)
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many kinds for unreadable files
        raise WorldFileError(f"mesh file {str(path)!r} could not be read: {e}") from e
    vertices = np.asarray(mesh.vertices, np.float64)
    triangles = np.asarray(mesh.faces, np.int64)
    if len(triangles) == 0:
        raise WorldFileError(f"mesh file {str(path)!r} holds no triangle")
    r = quaternion_matrix(np.asarray(rotation, np.float64))
    placed = (vertices * np.asarray(scale, np.float64)) @ r.T
    placed += np.asarray(translation, np.float64)
    return placed.astype(np.float32), triangles


def world_from_shapes(
    shapes: Iterable[Mapping[str, Any]],
    boxes: Any = None,
    *,
    base_dir: str | Path | None = None,
) -> World:
    """A world of shape dicts (see the module docs) beside static ``boxes`` (M, 7); mesh
    paths are relative to ``base_dir`` (the working directory when None)."""
    rows = [] if boxes is None else _box_rows(boxes)
    solids, meshes, movers = [], [], []
    for k, d in enumerate(shapes):
        if isinstance(d, Mapping) and "motion" in d:
            movers.append(mover_from_dict(d, k))
            continue
        shape = shape_from_dict(d, k)
        if shape[0] == "prism":
            rows.append(shape[1])
        elif shape[0] == "mesh":
            path = Path(shape[1])
            if base_dir is not None and not path.is_absolute():
                path = Path(base_dir) / path
            meshes.append(read_mesh(path, **shape[2]))
        else:
            solids.append(shape)
    world = World(np.asarray(rows, np.float32).reshape(-1, 7), shapes=solids, meshes=meshes)
    for mover in movers:
        world.add_mover(*mover)
    return world


def _box_rows(boxes: Any) -> list[list[float]]:
    """The rows (cx, cy, cz, sx, sy, sz, yaw) of ``boxes`` (M, 7), or WorldFileError: another
    shape would be cut into rows of seven of other meaning."""
    try:
        rows = np.asarray(boxes, np.float64)
    except (TypeError, ValueError):
        raise WorldFileError(f"'boxes' must be rows of 7 numbers, got {boxes!r}") from None
    if rows.size == 0:
        return []
    if rows.ndim != 2 or rows.shape[1] != 7 or not np.isfinite(rows).all():
        raise WorldFileError(
            "'boxes' must be rows of 7 finite numbers (cx, cy, cz, sx, sy, sz, yaw), got an "
            f"array of shape {rows.shape}"
        )
    return rows.tolist()


def world_from_mesh(path: str | Path, **transform: Any) -> World:
    """A world of the mesh file at ``path`` (see :func:`read_mesh` for ``transform``) and
    the ground."""
    return World(meshes=[read_mesh(path, **transform)])


def shipped_worlds() -> dict[str, Path]:
    """The world files shipped with asyncnav, by name (``asyncnav/data/worlds``):
    ``indoor-dynamic``, the counterpart of the paper's Fig. 5(b) (a cluttered room and a
    person walking across the route)."""
    folder = resources.files("asyncnav") / "data" / "worlds"
    return {Path(f.name).stem: Path(str(f)) for f in folder.iterdir() if f.name.endswith(".toml")}


def load_world(path: str | Path) -> WorldFile:
    """The world file at ``path`` (``.toml`` or ``.json``), or the shipped world of that name
    (:func:`shipped_worlds`): ``start`` and ``goal`` (3 numbers each, m) and ``obstacles``,
    a list of shape dicts; optional ``boxes``, rows (cx, cy, cz, sx, sy, sz, yaw)."""
    path = Path(path)
    if not path.is_file() and str(path) in shipped_worlds():
        path = shipped_worlds()[str(path)]
    if not path.is_file():
        raise WorldFileError(
            f"world file {str(path)!r} does not exist (shipped worlds: "
            f"{', '.join(sorted(shipped_worlds()))})"
        )
    suffix = path.suffix.lower()
    try:
        if suffix == ".toml":
            data = tomllib.loads(path.read_text())
        elif suffix == ".json":
            data = json.loads(path.read_text())
        else:
            raise WorldFileError(
                f"world file {str(path)!r}: expected a .toml or .json file, got {suffix!r}"
            )
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise WorldFileError(f"world file {str(path)!r} is not valid {suffix[1:]}: {e}") from e
    if not isinstance(data, Mapping):
        raise WorldFileError(f"world file {str(path)!r}: expected a table at the top")
    unknown = set(data) - {"start", "goal", "obstacles", "boxes"}
    if unknown:
        raise WorldFileError(
            f"world file {str(path)!r}: unknown keys {sorted(unknown)} (expected start, goal, "
            "obstacles, boxes)"
        )
    where = f"world file {str(path)!r}"
    start = tuple(_vector(data, "start", 3, where))
    goal = tuple(_vector(data, "goal", 3, where))
    obstacles = data.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise WorldFileError(f"{where}: 'obstacles' must be a list of shape tables")
    try:
        world = world_from_shapes(obstacles, data.get("boxes"), base_dir=path.parent)
    except ValueError as e:  # ours, and the world's own refusals (a radius <= 0, ...)
        raise WorldFileError(f"{where}: {e}") from e
    return WorldFile(world, start, goal, path)  # type: ignore[arg-type]


def as_world_file(world: Any) -> WorldFile:
    """``world`` as a WorldFile: a WorldFile as it is, a path read by :func:`load_world`."""
    if isinstance(world, WorldFile):
        return world
    if isinstance(world, str | Path):
        return load_world(world)
    raise WorldFileError(
        f"world must be a world file's path or an asyncnav.worlds.WorldFile, got {world!r}"
    )
