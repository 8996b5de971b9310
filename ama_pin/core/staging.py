"""Hidden temporary sibling folders, each owned by one process: made, and cleaned when stale.

A folder written as a set (a run's outputs) is first written into ``.<name>.<pid>.<random>.tmp``
beside it and then swapped in. A process killed outright (SIGKILL, power loss) leaves its folder
behind; :func:`remove_stale_staging` removes those whose process is gone, and never the folder of
a process still running (two runs into the same parent folder each keep theirs). The same holds
for the ``.old`` folders a swap moves the previous set into.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

__all__ = ["make_staging", "remove_stale_staging"]

_SUFFIXES = (".tmp", ".old")


def make_staging(parent: Path, name: str, suffix: str = ".tmp") -> Path:
    """A new empty folder ``parent/.<name>.<pid>.<random><suffix>`` with ordinary permissions
    (the umask's, not mkdtemp's 0700)."""
    folder = Path(tempfile.mkdtemp(dir=parent, prefix=f".{name}.{os.getpid()}.", suffix=suffix))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(folder, 0o777 & ~umask)
    return folder


def _owner_pid(entry: Path, name: str) -> int | None:
    """The pid in ``.<name>.<pid>.<random>.tmp|.old``, or None if the entry is not one."""
    if not entry.name.startswith(f".{name}.") or not entry.name.endswith(_SUFFIXES):
        return None
    middle = entry.name[len(name) + 2:].split(".", 1)[0]
    return int(middle) if middle.isdigit() else None


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_staging(parent: Path, name: str) -> list[Path]:
    """Remove the staging folders of ``name`` in ``parent`` whose owning process has ended;
    returns those removed. Folders without a pid in their name are left alone."""
    removed = []
    if not parent.is_dir():
        return removed
    for entry in parent.iterdir():
        pid = _owner_pid(entry, name)
        if pid is not None and entry.is_dir() and not _alive(pid):
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed
