"""Atomic writes: readers never see half a file, and files get the permissions open() gives."""

from __future__ import annotations

import os
import stat

import pytest

from lidar_nav_envs.io import atomic_write, write_csv_rows, write_json, write_text


@pytest.fixture(params=[0o022, 0o002, 0o077])
def umask(request):
    previous = os.umask(request.param)
    yield request.param
    os.umask(previous)


def mode(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_files_written_by_the_library_get_the_umask_mode(umask, tmp_path):
    with atomic_write(tmp_path / "weights.bin") as handle:
        handle.write(b"\x00\x01")
    write_text(tmp_path / "notes.txt", "text")
    write_json(tmp_path / "summary.json", {"a": 1})
    write_csv_rows(tmp_path / "log.csv", [{"a": 1}], ["a"])
    reference = tmp_path / "opened.txt"
    reference.write_text("made by open()")
    for name in ("weights.bin", "notes.txt", "summary.json", "log.csv"):
        assert mode(tmp_path / name) == 0o666 & ~umask == mode(reference), name


def test_replacing_a_file_keeps_its_permissions(tmp_path):
    path = write_text(tmp_path / "results.md", "old")
    path.chmod(0o640)
    write_text(path, "new")
    assert path.read_text() == "new" and mode(path) == 0o640


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = write_text(tmp_path / "results.md", "old")
    with pytest.raises(RuntimeError), atomic_write(path, "w") as handle:
        handle.write("half")
        raise RuntimeError("killed mid-write")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["results.md"]
