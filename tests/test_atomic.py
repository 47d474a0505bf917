"""Tests of fapa.atomic: a target is the old file or the complete new one, never a partial one."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import pytest

from fapa import atomic
from fapa.atomic import AtomicPath


def test_the_temporary_is_removed_when_the_writer_raises(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError, match="disk on fire"):
        with AtomicPath(target) as tmp:
            tmp.write_text("half of it")
            assert tmp.exists() and tmp.parent == tmp_path
            raise RuntimeError("disk on fire")
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_close_commits_when_ok_and_discards_otherwise(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    kept = AtomicPath(target)
    kept.tmp.write_text("kept")
    assert kept.close(ok=True) == target and target.read_text() == "kept"
    dropped = AtomicPath(target)
    dropped.tmp.write_text("dropped")
    assert dropped.close(ok=False) is None and target.read_text() == "kept"
    assert not atomic.temporaries(tmp_path)


def test_an_existing_file_is_replaced_only_when_the_new_one_is_complete(tmp_path: Path) -> None:
    target = tmp_path / "summary.json"
    target.write_text("old")
    with AtomicPath(target) as tmp:
        tmp.write_text("new, first half")
        assert target.read_text() == "old"  # a reader still sees the complete old file
        with tmp.open("a") as f:
            f.write(", second half")
        assert target.read_text() == "old"
    assert target.read_text() == "new, first half, second half"
    assert not atomic.temporaries(tmp_path)

    with pytest.raises(KeyboardInterrupt):
        with AtomicPath(target) as tmp:
            tmp.write_text("interrupted")
            raise KeyboardInterrupt
    assert target.read_text() == "new, first half, second half"
    assert not atomic.temporaries(tmp_path)


def test_a_failed_rename_removes_the_temporary_and_keeps_the_target(tmp_path: Path) -> None:
    target = tmp_path / "taken"
    target.mkdir()  # a file cannot replace a directory
    with pytest.raises(OSError):
        atomic.write_text(target, "text")
    assert target.is_dir() and not atomic.temporaries(tmp_path)


def test_two_writers_of_one_path_do_not_share_a_temporary(tmp_path: Path) -> None:
    target = tmp_path / "run.rrd"
    here = {AtomicPath(target).tmp for _ in range(100)}
    assert len(here) == 100
    code = "import sys; from fapa.atomic import AtomicPath; print(AtomicPath(sys.argv[1]).tmp)"
    other = subprocess.run(
        [sys.executable, "-c", code, str(target)], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert Path(other) not in here and Path(other).parent == tmp_path


def test_concurrent_writers_leave_one_complete_file(tmp_path: Path) -> None:
    target = tmp_path / "part.bin"
    contents = [bytes([k]) * 1_000_000 for k in range(4)]
    errors: list[BaseException] = []

    def write(data: bytes) -> None:
        try:
            for _ in range(10):
                atomic.write_bytes(target, data)
        except BaseException as exc:  # pragma: no cover (reported below)
            errors.append(exc)

    threads = [threading.Thread(target=write, args=(c,)) for c in contents]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert target.read_bytes() in contents
    assert not atomic.temporaries(tmp_path)


def test_temporaries_lists_what_a_killed_writer_left(tmp_path: Path) -> None:
    left = AtomicPath(tmp_path / "part-abc.parquet")
    left.tmp.write_bytes(b"partial")  # killed before the rename
    (tmp_path / "part-abc.parquet.notes").write_text("not a temporary")
    assert atomic.temporaries(tmp_path, "part-*.parquet") == [left.tmp]
    assert atomic.temporaries(tmp_path, "other.txt") == []
    left.discard()
    assert not left.tmp.exists()


def test_discard_pending_removes_every_temporary_not_committed(tmp_path: Path) -> None:
    done, open_ = AtomicPath(tmp_path / "a.txt"), AtomicPath(tmp_path / "b.txt")
    done.tmp.write_text("a")
    done.commit()
    open_.tmp.write_text("half")
    assert atomic.discard_pending() == [open_.tmp]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    assert atomic.discard_pending() == []


def test_a_commit_removes_the_temporaries_of_killed_writers_of_its_target(tmp_path: Path) -> None:
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    pid = int(dead.stdout)  # a process that has exited
    stale = tmp_path / f".r.rrd.{pid}.deadbeef.part"
    stale.write_text("left by a SIGKILL")
    live = AtomicPath(tmp_path / "r.rrd")  # a writer of this (live) process: kept
    live.tmp.write_text("in progress")
    other = tmp_path / ".other.rrd.1.cafe.part"  # another target: not touched
    other.write_text("x")
    with AtomicPath(tmp_path / "r.rrd") as tmp:
        tmp.write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [".other.rrd.1.cafe.part", live.tmp.name, "r.rrd"]
    )
    live.discard()
