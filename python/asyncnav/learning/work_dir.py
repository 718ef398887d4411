"""Run directories that let a stopped job resume: a claimed config, written whole."""

from __future__ import annotations

import json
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
