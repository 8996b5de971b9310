"""A lock per CAN channel: a run holds its buses, and the bus tools refuse to touch them meanwhile.

The lock is an ``flock`` on ``<user cache>/can-locks/<interface>-<channel>.lock``
(:func:`ama_pin.core.resources.user_cache_dir`; ``$AMA_CACHE_DIR`` overrides it): released by the
kernel when the process dies, so a crashed run never leaves a stale lock. The file holds the pid
of the holder, for the message.
"""

from __future__ import annotations

import fcntl
import os
import re
from pathlib import Path

from ama_pin.core.errors import RunFailed
from ama_pin.core.resources import user_cache_dir

__all__ = ["BusLock", "BusBusy", "lock_path"]


class BusBusy(RunFailed):
    """Another process (a run) holds the bus."""


def lock_path(interface: str, channel: str) -> Path:
    """The lock file of ``interface:channel``."""
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", f"{interface}-{channel}")
    return user_cache_dir() / "can-locks" / f"{safe}.lock"


class BusLock:
    """Exclusive locks on the channels ``channels`` of ``interface`` (``acquire``/``release``,
    or a ``with`` block).

    Raises (``acquire``):
        BusBusy: a channel is held by another process (names it and its pid).
    """

    def __init__(self, interface: str, channels):
        self.interface = interface
        self.channels = [str(c) for c in channels]
        self._files: list = []

    def acquire(self) -> "BusLock":
        try:
            for channel in self.channels:
                path = lock_path(self.interface, channel)
                path.parent.mkdir(parents=True, exist_ok=True)
                f = open(path, "a+")
                try:
                    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    f.seek(0)
                    holder = f.read().strip() or "?"
                    f.close()
                    raise BusBusy(f"CAN bus {self.interface}:{channel} is held by another "
                                  f"process (pid {holder}, a run): wait until it has stopped "
                                  f"(lock {path})") from None
                f.seek(0)
                f.truncate()
                f.write(str(os.getpid()))
                f.flush()
                self._files.append(f)
        except BaseException:
            self.release()
            raise
        return self

    def release(self) -> None:
        """Release every lock held (idempotent)."""
        files, self._files = self._files, []
        for f in files:
            try:
                fcntl.flock(f, fcntl.LOCK_UN)
            finally:
                f.close()

    def __enter__(self) -> "BusLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
