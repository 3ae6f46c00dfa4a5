"""Output files are never left half-written, and replacing one leaves nothing beside it."""

from __future__ import annotations

import pytest

from upes_twin.files import atomic_write, move_into_place


def test_move_into_place_replaces_or_keeps_the_old_file(tmp_path):
    """The finished file replaces the old one with nothing left beside it; if the move fails the
    old file is back where it was."""
    path, tmp = tmp_path / "run.rrd", tmp_path / ".run.rrd.1.tmp"
    path.write_bytes(b"old")
    tmp.write_bytes(b"new")
    move_into_place(tmp, path)
    assert path.read_bytes() == b"new"
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]
    with pytest.raises(FileNotFoundError):  # no finished file to move
        move_into_place(tmp, path)
    assert path.read_bytes() == b"new"
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]
    fresh = tmp_path / "fresh.rrd"
    tmp.write_bytes(b"first")
    move_into_place(tmp, fresh)
    assert fresh.read_bytes() == b"first"


def test_atomic_write_replaces_a_file_and_leaves_nothing_beside_it(tmp_path):
    path = tmp_path / "out" / "report.json"
    atomic_write(path, "first\n")
    atomic_write(path, "second\n")
    assert path.read_text() == "second\n"
    assert [p.name for p in path.parent.iterdir()] == ["report.json"]
