"""Staging folders: named after their process; a dead process's are removed, a live one's kept."""

import os
import subprocess
import sys

from ama_pin.core.staging import make_staging, remove_stale_staging


def _dead_pid() -> int:
    """The pid of a process that has ended (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_staging_name_carries_the_pid_and_ordinary_permissions(tmp_path):
    """``.out.<pid>.<random>.tmp``, mode 0777 & ~umask."""
    folder = make_staging(tmp_path, "out")
    assert folder.name.startswith(f".out.{os.getpid()}.") and folder.name.endswith(".tmp")
    umask = os.umask(0)
    os.umask(umask)
    assert folder.stat().st_mode & 0o777 == 0o777 & ~umask


def test_only_folders_of_ended_processes_are_removed(tmp_path):
    """A dead pid's .tmp and .old go; this process's, a live child's, another name's, a file and
    a folder without a pid stay."""
    dead = _dead_pid()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        stale = [tmp_path / f".out.{dead}.abc.tmp", tmp_path / f".out.{dead}.xyz.old"]
        kept = [make_staging(tmp_path, "out"), tmp_path / f".out.{live.pid}.abc.tmp",
                tmp_path / f".other.{dead}.abc.tmp", tmp_path / ".out.nopid.tmp"]
        for folder in stale + kept[1:]:
            folder.mkdir()
            (folder / "metrics.json").write_text("{}")
        (tmp_path / f".out.{dead}.file.tmp").write_text("a file, not a folder")
        removed = remove_stale_staging(tmp_path, "out")
        assert sorted(removed) == sorted(stale)
        assert all(not p.exists() for p in stale) and all(p.is_dir() for p in kept)
        assert (tmp_path / f".out.{dead}.file.tmp").is_file()
    finally:
        live.kill()
        live.wait()
