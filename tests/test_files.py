"""Files written whole: the old file or the new one, never half; the mode of a plain write; the
wall-time record a resumable run keeps in its work dir."""

from __future__ import annotations

import json
import os

import pytest

from asyncnav.files import write_atomically, write_text_atomically
from asyncnav.learning.work_dir import SittingClock


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "result.json"
    write_text_atomically(path, "old")

    def fails(f):
        f.write(b"half of a new")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_atomically(path, fails)
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]


def test_a_new_file_gets_the_mode_of_a_plain_open(tmp_path):
    umask = os.umask(0o022)
    try:
        plain = tmp_path / "plain.txt"
        plain.write_text("x")
        written = write_text_atomically(tmp_path / "sub" / "atomic.txt", "x")
        assert written.stat().st_mode & 0o777 == plain.stat().st_mode & 0o777 == 0o644
        os.chmod(written, 0o600)
        write_text_atomically(written, "y")  # a rewrite keeps the file's own mode
        assert written.stat().st_mode & 0o777 == 0o600 and written.read_text() == "y"
    finally:
        os.umask(umask)


def test_a_sitting_clock_adds_the_earlier_sittings_recorded_in_the_work_dir(tmp_path):
    first = SittingClock(tmp_path / "run")  # a new run: nothing earlier
    assert first.earlier == 0.0
    first.save()
    recorded = json.loads((tmp_path / "run" / SittingClock.FILE).read_text())["seconds"]
    assert 0.0 <= recorded < 1.0
    (tmp_path / "run" / SittingClock.FILE).write_text(json.dumps({"seconds": 600.0}))
    second = SittingClock(tmp_path / "run")  # a later sitting of the same run
    assert 600.0 <= second.total() < 601.0
    second.save()
    assert 600.0 <= json.loads((tmp_path / "run" / SittingClock.FILE).read_text())["seconds"]
    alone = SittingClock(None)  # no work dir: this sitting only, nothing written
    alone.save()
    assert alone.total() < 1.0
    (tmp_path / "run" / SittingClock.FILE).write_text("{}")
    with pytest.raises(ValueError, match="not a wall-time record"):
        SittingClock(tmp_path / "run")
