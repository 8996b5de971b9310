"""A lock per CAN interface and channel, system-wide: while a run holds a bus, every other
process of any user (``ama can scan`` from a sudo shell, a second run) is refused.

Where the lock lives (:func:`lock_path`):

- a real bus (``socketcan``, ``udp_multicast`` …): an ``flock`` on
  ``/run/lock/ama-pin-<interface>-<channel>.lock`` (the FHS directory for lock files: a tmpfs,
  world-writable and sticky). The file is created readable and writable by everyone, so a
  process of another user can take the same lock; a file another user created without write
  access is locked through a read-only descriptor (``flock`` needs no write access).
  ``$AMA_LOCK_DIR`` names another directory (every user of the bus must use the same one).
- when that directory is not writable (a container without ``/run/lock``, macOS): an abstract
  unix socket ``@ama-pin-<interface>-<channel>`` (Linux), visible to every process in the same
  network namespace, whatever its user; elsewhere the lock falls back to the user's cache
  (``<user cache>/can-locks``), which protects against this user's processes only — the run
  logs which it took (:attr:`BusLock.kinds`).
- the in-process ``virtual`` bus: the user's cache (a virtual bus exists in one process only;
  a system-wide lock would only make unrelated test processes wait on each other).

The kernel releases an ``flock`` and an abstract socket when the process dies, so a crashed run
never leaves a stale lock. A lock file holds the pid of its holder, for the message.
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
import socket
import sys
from pathlib import Path

from ama_pin.core.errors import RunFailed
from ama_pin.core.resources import user_cache_dir

__all__ = ["BusLock", "BusBusy", "lock_path", "SYSTEM_LOCK_DIR"]

SYSTEM_LOCK_DIR = Path("/run/lock")
"""The system-wide lock directory (FHS 3.0 ``/run/lock``)."""

_PROCESS_LOCAL = ("virtual",)


class BusBusy(RunFailed):
    """Another process (a run) holds the bus."""


def _safe(interface: str, channel: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", f"{interface}-{channel}")


def lock_path(interface: str, channel: str) -> Path | None:
    """The lock file of ``interface:channel``; None when the lock is an abstract socket (no
    writable system lock directory, on Linux)."""
    name = _safe(interface, channel)
    if interface in _PROCESS_LOCAL:
        return user_cache_dir() / "can-locks" / f"{name}.lock"
    base = Path(os.environ.get("AMA_LOCK_DIR") or SYSTEM_LOCK_DIR)
    if base.is_dir() and os.access(base, os.W_OK | os.X_OK):
        return base / f"ama-pin-{name}.lock"
    if sys.platform.startswith("linux"):
        return None
    return user_cache_dir() / "can-locks" / f"{name}.lock"


def _open_lock_file(path: Path):
    """The lock file opened for flock: read-write (created 0666) or, if another user created it
    without write access for us, read-only. Returns (file object, writable)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except PermissionError:
        return os.fdopen(os.open(path, os.O_RDONLY), "r"), False
    try:
        if os.fstat(fd).st_uid == os.geteuid():
            os.fchmod(fd, 0o666)  # any user may take (and name itself in) the same lock
    except OSError:
        pass
    return os.fdopen(fd, "r+"), True


class BusLock:
    """Exclusive locks on the channels ``channels`` of ``interface`` (``acquire``/``release``,
    or a ``with`` block).

    Attributes:
        kinds: per channel, how it is held: "file <path>" or "abstract socket @<name>".

    Raises (``acquire``):
        BusBusy: a channel is held by another process (names it, its pid when known, the lock).
    """

    def __init__(self, interface: str, channels):
        self.interface = interface
        self.channels = [str(c) for c in channels]
        self._held: list = []
        self.kinds: dict[str, str] = {}

    def _busy(self, channel: str, holder: str, where: str) -> BusBusy:
        return BusBusy(f"CAN bus {self.interface}:{channel} is held by another process "
                       f"({holder}, a run): wait until it has stopped (lock {where})")

    def _acquire_file(self, channel: str, path: Path) -> None:
        f, writable = _open_lock_file(path)
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            holder = f.read().strip()
            f.close()
            raise self._busy(channel, f"pid {holder}" if holder else "pid unknown",
                             str(path)) from None
        if writable:
            f.seek(0)
            f.truncate()
            f.write(str(os.getpid()))
            f.flush()
        self._held.append(f)
        self.kinds[channel] = f"file {path}"

    def _acquire_socket(self, channel: str) -> None:
        name = f"ama-pin-{_safe(self.interface, channel)}"
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            s.bind("\0" + name)
        except OSError as exc:
            s.close()
            if exc.errno == errno.EADDRINUSE:
                raise self._busy(channel, "pid unknown", f"abstract socket @{name}") from None
            raise
        self._held.append(s)
        self.kinds[channel] = f"abstract socket @{name}"

    def acquire(self) -> "BusLock":
        try:
            for channel in self.channels:
                path = lock_path(self.interface, channel)
                if path is None:
                    self._acquire_socket(channel)
                else:
                    self._acquire_file(channel, path)
        except BaseException:
            self.release()
            raise
        return self

    def release(self) -> None:
        """Release every lock held (idempotent)."""
        held, self._held = self._held, []
        for h in held:
            try:
                if not isinstance(h, socket.socket):
                    fcntl.flock(h, fcntl.LOCK_UN)
            finally:
                h.close()

    def __enter__(self) -> "BusLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
