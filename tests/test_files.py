"""Atomic writes: a crash while writing leaves the old files, byte for byte, and no temporary file; a killed write's
temporary file is removed by the next write; an output directory that cannot be written is told before any work."""

import os
import time
from pathlib import Path

import pytest

from quad_env import files
from quad_env.files import check_writable_dir, write_atomic, write_atomic_many


def test_write_atomic_replaces_with_the_mode_open_gives(tmp_path):
    path = tmp_path / "a.json"
    write_atomic(path, "old")
    write_atomic(path, b"new")
    assert path.read_bytes() == b"new"
    umask = os.umask(0)
    os.umask(umask)
    assert os.stat(path).st_mode & 0o777 == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def test_a_failing_writer_leaves_every_old_file(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    write_atomic_many([(a, "A0"), (b, "B0")])

    def broken(f):
        f.write("partial")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_atomic_many([(a, "A1"), (b, broken)])
    assert a.read_text() == "A0" and b.read_text() == "B0"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


def test_creates_the_directory(tmp_path):
    path = write_atomic(tmp_path / "x" / "y.txt", lambda f: f.write("hi"))
    assert path.read_text() == "hi"


def test_the_next_write_removes_stale_temporary_files_of_its_name(tmp_path):
    stale = tmp_path / ".a.json.k3x_9qzp.tmp"  # left by a killed write of a.json
    fresh = tmp_path / ".a.json.ab12cd34.tmp"  # a write of a.json in progress elsewhere
    others = [tmp_path / ".b.json.k3x_9qzp.tmp", tmp_path / ".a.json.notmkstemp.tmp", tmp_path / "a.json.tmp"]
    for path in [stale, fresh, *others]:
        path.write_text("partial")
    old = time.time() - files.STALE_AFTER - 5
    for path in [stale, *others]:
        os.utime(path, (old, old))
    write_atomic(tmp_path / "a.json", "new")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["a.json", fresh.name, *(p.name for p in others)])


def test_check_writable_dir_names_the_problem(tmp_path, monkeypatch):
    check_writable_dir(tmp_path)
    check_writable_dir(tmp_path / "new" / "deeper")  # created by the writes
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    with pytest.raises(NotADirectoryError, match=f"^{a_file} is a file, not a directory$"):
        check_writable_dir(a_file)
    with pytest.raises(NotADirectoryError, match=f"^{a_file / 'x'} cannot be created: {a_file} is a file"):
        check_writable_dir(a_file / "x")
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: Path(p) != tmp_path and real_access(p, mode))
    with pytest.raises(PermissionError, match=f"^{tmp_path / 'new'} is not writable \\({tmp_path}, where it would"):
        check_writable_dir(tmp_path / "new")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]  # nothing created


def test_a_file_system_that_refuses_new_files_is_not_writable(tmp_path, monkeypatch):
    if Path("/proc").is_dir():  # procfs takes no new files, from root either
        with pytest.raises(PermissionError, match="^/proc/out is not writable"):
            check_writable_dir("/proc/out")

    def read_only(*args, **kwargs):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(files.tempfile, "TemporaryFile", read_only)
    with pytest.raises(PermissionError, match=f"^{tmp_path} is not writable: Read-only file system$"):
        check_writable_dir(tmp_path)
