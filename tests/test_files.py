"""Files written whole: the old file or the new one, never half; the mode of a plain write."""

from __future__ import annotations

import os

import pytest

from asyncnav.files import write_atomically, write_text_atomically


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
