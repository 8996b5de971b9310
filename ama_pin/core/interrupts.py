"""One interrupt mechanism for the whole process: SIGTERM behaves as Ctrl-C, and critical
sections (the disable frames of a safe stop) are not cut short by either.

- :func:`sigterm_as_interrupt` — within the block, SIGTERM raises :class:`KeyboardInterrupt`,
  so every layer (the loop's safe stop, the CLI's exit status 130) handles one signal path.
  Nested uses are harmless; outside the main thread it does nothing. Within it, every SIGINT and
  SIGTERM is also counted (:func:`interrupts_received`): a KeyboardInterrupt that lands in a
  finalizer or weakref callback is swallowed by Python ("Exception ignored in …"), and the count
  lets the caller notice it at the end of a phase.
- :func:`signals_deferred` — within the block, SIGINT and SIGTERM are held and re-delivered
  (as KeyboardInterrupt) when it ends: a second Ctrl-C cannot interrupt the critical section,
  and is not lost either.
- :func:`signals_ignored` — within the block, SIGINT and SIGTERM are ignored (plain masking,
  nothing is re-delivered): for a sequence that must never raise, such as a backend's safe
  stop (zero torque, disable, close), which is itself the answer to the interrupt.

Outside the main thread each of them does nothing (Python handles signals in the main thread
only).
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["sigterm_as_interrupt", "signals_deferred", "signals_ignored", "INTERRUPT_EXIT_STATUS",
           "interrupts_received"]

INTERRUPT_EXIT_STATUS = 130
"""Exit status of a command stopped by Ctrl-C or SIGTERM, whatever phase it was in."""


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


_RECEIVED: list[int] = []


def interrupts_received() -> int:
    """How many SIGINT/SIGTERM arrived within :func:`sigterm_as_interrupt` blocks so far."""
    return len(_RECEIVED)


def _raise_interrupt(signum, frame):
    _RECEIVED.append(signum)
    raise KeyboardInterrupt(signal.Signals(signum).name)


@contextmanager
def sigterm_as_interrupt():
    """Within the block, SIGINT and SIGTERM raise KeyboardInterrupt, counted by
    :func:`interrupts_received` (main thread only)."""
    if not _main_thread():
        yield
        return
    previous = {}
    try:  # a signal that comes while the handlers go in still finds every one put back
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, _raise_interrupt)
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextmanager
def signals_deferred():
    """Hold SIGINT/SIGTERM during the block; one that arrived is raised when it ends."""
    if not _main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum, frame):
        pending.append(signum)

    previous = {sig: signal.signal(sig, hold) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if pending:
            raise KeyboardInterrupt(signal.Signals(pending[0]).name)


@contextmanager
def signals_ignored():
    """Ignore SIGINT/SIGTERM during the block (main thread only); never raises on its own."""
    if not _main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
