"""Run directories that let a stopped job resume: a claimed config, written whole, and the
wall time of all the sittings."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from asyncnav.files import write_text_atomically


def claim_work_dir(work_dir: Path, wanted: dict[str, Any]) -> None:
    """Record the run's settings ``wanted`` (JSON-able) in a new ``work_dir``, or check that
    an existing one holds a run of the same settings; ValueError naming the differences."""
    wanted = json.loads(json.dumps(wanted))
    recorded = work_dir / "config.json"
    if recorded.is_file():
        held = json.loads(recorded.read_text())
        differs = sorted(k for k in set(held) | set(wanted) if held.get(k) != wanted.get(k))
        if differs:
            raise ValueError(
                f"{work_dir} holds a run of another config (it differs in {', '.join(differs)});"
                " resume with the same config or give a new work directory"
            )
        return
    work_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomically(recorded, json.dumps(wanted, indent=1))


class SittingClock:
    """The wall time (s) of a resumable run over all its sittings: the seconds of the earlier
    sittings, kept in ``work_dir/wall_time.json``, plus this one's since the clock was made.
    :meth:`save` records the sum, so a stopped sitting loses only the time since its last
    save. Without a ``work_dir`` it times this sitting alone and saves nothing."""

    FILE = "wall_time.json"

    def __init__(self, work_dir: str | Path | None):
        self.path = None if work_dir is None else Path(work_dir) / self.FILE
        self.earlier = 0.0
        if self.path is not None and self.path.is_file():
            try:
                self.earlier = float(json.loads(self.path.read_text())["seconds"])
            except (ValueError, KeyError, TypeError) as e:
                raise ValueError(
                    f'{self.path} is not a wall-time record ({{"seconds": ...}}): {e}'
                ) from e
        self.started = time.perf_counter()

    def total(self) -> float:
        """Seconds of every sitting so far, this one included."""
        return self.earlier + time.perf_counter() - self.started

    def save(self) -> None:
        """Record :meth:`total` in the work dir (written whole)."""
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            write_text_atomically(self.path, json.dumps({"seconds": self.total()}))
