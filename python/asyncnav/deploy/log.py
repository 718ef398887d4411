"""The flight runtime's decision log: one CSV row per control tick, read back as arrays."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from asyncnav.deploy.runtime import Decision

#: The log's columns: times in s, the action in [-1, 1], commands in m/s.
COLUMNS = (
    "stamp",
    "aoi",
    "frame_stamp",
    "odometry_stamp",
    "action_x",
    "action_y",
    "action_z",
    "cmd_heading_x",
    "cmd_heading_y",
    "cmd_heading_z",
    "cmd_world_x",
    "cmd_world_y",
    "cmd_world_z",
    "override",
)


class DecisionLog:
    """Appends :class:`~asyncnav.deploy.runtime.Decision` rows to a CSV file (created with
    its header; the folder too), flushed every ``flush_every`` rows and on :meth:`close`."""

    def __init__(self, path: str | Path, *, flush_every: int = 100):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "w", newline="")  # noqa: SIM115 - closed in close()
        self._writer = csv.writer(self._file)
        self._writer.writerow(COLUMNS)
        self._flush_every = int(flush_every)
        self._rows = 0

    def write(self, d: Decision) -> None:
        numbers = [
            d.stamp,
            d.aoi,
            d.frame_stamp,
            d.odometry_stamp,
            *d.action,
            *d.velocity_heading,
            *d.velocity_world,
        ]
        self._writer.writerow(
            [f"{v:.6f}" if k in (0, 2, 3) else f"{v:.6g}" for k, v in enumerate(numbers)]
            + [d.override]
        )
        self._rows += 1
        if self._rows % self._flush_every == 0:
            self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


def read_decision_log(path: str | Path) -> dict[str, np.ndarray]:
    """A decision log as {column: (T,) array}: float64 for the numbers, str for ``override``;
    ValueError unless the file has the log's header."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None or tuple(header) != COLUMNS:
            raise ValueError(f"{path} is not a decision log: expected the header {COLUMNS}")
        rows = list(reader)
    columns = list(zip(*rows, strict=True)) if rows else [()] * len(COLUMNS)
    out = {
        name: np.asarray(col, dtype=np.float64)
        for name, col in zip(COLUMNS[:-1], columns[:-1], strict=True)
    }
    out["override"] = np.asarray(columns[-1], dtype=str)
    return out
