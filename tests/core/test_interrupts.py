"""The process's one interrupt mechanism: SIGTERM as Ctrl-C, held signals re-raised, ignored
ones dropped, and the handlers put back after each block."""

import os
import signal
import threading

import pytest

from ama_pin.core.interrupts import (interrupts_received, signals_deferred, signals_ignored,
                                     sigterm_as_interrupt)


def _handlers():
    return signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)


def test_sigterm_raises_keyboard_interrupt_and_is_counted():
    """SIGTERM within the block raises KeyboardInterrupt naming it; the count grows by one; the
    previous handlers are back afterwards."""
    before, seen = _handlers(), interrupts_received()
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        with sigterm_as_interrupt():
            os.kill(os.getpid(), signal.SIGTERM)
            signal.sigtimedwait([], 0)  # a bytecode boundary: the handler runs here at latest
    assert interrupts_received() == seen + 1 and _handlers() == before


def test_deferred_signal_is_held_to_the_end_then_raised():
    """A Ctrl-C inside the block does not cut it: the rest of the block runs, and the
    KeyboardInterrupt comes when it ends (the held signal is not dropped)."""
    done = []
    with pytest.raises(KeyboardInterrupt, match="SIGINT"):
        with sigterm_as_interrupt():
            with signals_deferred():
                os.kill(os.getpid(), signal.SIGINT)
                os.kill(os.getpid(), signal.SIGINT)   # a second Ctrl-C: still not cut short
                done.append("rest of the critical section")
    assert done == ["rest of the critical section"]


def test_deferred_block_without_a_signal_raises_nothing_and_restores():
    before = _handlers()
    with signals_deferred():
        pass
    assert _handlers() == before


def test_ignored_signals_are_dropped():
    """Within signals_ignored a SIGTERM neither raises nor is re-delivered at the end."""
    with sigterm_as_interrupt():
        with signals_ignored():
            os.kill(os.getpid(), signal.SIGTERM)
        signal.sigtimedwait([], 0)
    # reaching here: nothing was raised


def test_outside_the_main_thread_they_do_nothing():
    """In a worker thread the blocks neither install handlers nor raise."""
    errors = []

    def work():
        try:
            with sigterm_as_interrupt(), signals_deferred(), signals_ignored():
                pass
        except BaseException as exc:  # noqa: BLE001 - reported to the main thread
            errors.append(exc)

    before = _handlers()
    thread = threading.Thread(target=work)
    thread.start()
    thread.join()
    assert errors == [] and _handlers() == before
