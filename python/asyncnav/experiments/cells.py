"""Flying one cell (a model at a condition) and keeping its result on disk.

A cell's file, ``DIR/cells/<model>/<condition>.json``, holds what every trial ended with and
the provenance of the run: the policy file's SHA-256 (a scripted pilot's parameters), the
LiDAR, the seed, the trials, the timing, the env's defaults, the package version and the
code (:func:`code_digest`: the Python package's sources and the Rust ones the extension was
built from). A cell whose file records the same provenance is read back, not flown again, so
a stopped experiment resumes where it stopped; a cell whose policy file, planner parameters,
seed, LiDAR, trial count, env defaults, version or code changed is flown again. Files are
written whole (to a temporary name, then renamed), so a stop never leaves half a result.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import time
from pathlib import Path
from typing import Any

import asyncnav
from asyncnav.evaluation.evaluate import evaluate_trials
from asyncnav.evaluation.trials import TrialResults
from asyncnav.experiments.conditions import Condition, Model
from asyncnav.files import write_text_atomically
from asyncnav.pilots import SCRIPTED, Pilot
from asyncnav.spec import NAV_DEFAULTS


@functools.cache
def code_digest() -> str:
    """SHA-256 (hex) of the code that flies a cell: every Python source of the installed
    package (relative paths and bytes, in sorted order) and the digest of the Rust sources
    its extension was built from (``asyncnav._core.SOURCE_DIGEST``). Any change to either,
    a comment's included, makes the cells of the earlier code stale: nothing tells which
    changes leave a flight as it was."""
    root = Path(asyncnav.__file__).parent
    digest = hashlib.sha256(asyncnav._core.SOURCE_DIGEST.encode())
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def policy_checksum(source: str) -> str | None:
    """SHA-256 (hex) of the policy file behind ``source``; None for a scripted pilot."""
    if source in SCRIPTED:
        return None
    from asyncnav.models.io import policy_file

    digest = hashlib.sha256()
    with open(policy_file(source), "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@dataclasses.dataclass(frozen=True)
class CellRun:
    """How cells are flown: ``trials`` worlds of ``seed`` with the ``lidar`` sensor, spread
    over ``workers`` processes (or Ray tasks at ``ray_address``), with ``num_envs`` envs."""

    trials: int
    seed: int
    lidar: str
    workers: int = 1
    num_envs: int | None = None
    ray_address: str | None = None


def pilot_identity(source: str, pilot: Pilot) -> dict:
    """What a pilot's flights depend on: the SHA-256 of its policy file, or for a scripted
    pilot its parameters (the dataclass's repr), so that a changed default is flown again."""
    if source in SCRIPTED:
        return {"policy_sha256": None, "scripted": repr(pilot)}
    return {"policy_sha256": policy_checksum(source), "scripted": None}


def provenance(model: Model, condition: Condition, run: CellRun, identity: dict) -> dict:
    """What a cell's result depends on; a cached cell is reused only if this matches.
    ``identity``: :func:`pilot_identity`. The env's defaults are part of it (JSON's view of
    them, as the file holds it)."""
    timing, rate = model.timing_at(condition)
    return {
        "model": dataclasses.asdict(model),
        "condition": dataclasses.asdict(condition),
        "timing": timing,
        "perception_hz": rate,
        **identity,
        "env_defaults": json.loads(json.dumps(dict(NAV_DEFAULTS))),
        "seed": run.seed,
        "trials": run.trials,
        "lidar": run.lidar,
        "asyncnav_version": asyncnav.__version__,
        "code_sha256": code_digest(),
    }


def cell_path(out: Path, model: Model, condition: Condition) -> Path:
    return out / "cells" / model.key / f"{condition.key}.json"


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as JSON to ``path`` whole."""
    write_text_atomically(path, json.dumps(data, indent=1))


def cached(path: Path, expected: dict) -> dict | None:
    """The cell stored at ``path`` if its provenance is ``expected``, else None (missing,
    unreadable or from another run)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("provenance") != expected:
        return None
    return data


def fly_cell(
    pilot: Pilot,
    model: Model,
    condition: Condition,
    run: CellRun,
    out: Path,
    identity: dict,
    progress: bool,
) -> tuple[dict, bool]:
    """The cell's record (provenance, summary, per-trial results, wall_s, env_steps), read
    from ``out`` when cached or flown and stored; and whether it was flown. ``identity``:
    :func:`pilot_identity` of ``pilot``."""
    expected = provenance(model, condition, run, identity)
    path = cell_path(out, model, condition)
    hit = cached(path, expected)
    if hit is not None:
        return hit, False
    t0 = time.perf_counter()
    results = evaluate_trials(
        pilot,
        trials=run.trials,
        density=condition.density,
        speed=condition.speed,
        timing=expected["timing"],
        perception_hz=expected["perception_hz"],
        seed=run.seed,
        num_envs=run.num_envs,
        workers=run.workers,
        ray_address=run.ray_address,
        progress=progress,
        description=f"{model.label} @ {condition.key}",
        lidar=run.lidar,
    )
    wall = time.perf_counter() - t0
    record = {
        "provenance": expected,
        "summary": results.summary(shielded=model.shield),
        "wall_s": wall,
        "env_steps": results.env_steps,
        "results": results.to_dict(),
    }
    write_json(path, record)
    return record, True


def results_of(record: dict) -> TrialResults:
    """The per-trial results of a cell's record."""
    return TrialResults.from_dict(record["results"])
