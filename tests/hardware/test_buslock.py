"""The bus lock is system-wide: while one process holds a CAN channel, another process (of any
user) is refused, and the kernel frees the lock when its holder dies."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from ama_pin.hardware.buslock import SYSTEM_LOCK_DIR, BusBusy, BusLock, lock_path

REPO = Path(__file__).resolve().parents[2]
HOLDER = ("import sys\nfrom ama_pin.hardware.buslock import BusLock\n"
          "lock = BusLock(sys.argv[1], [sys.argv[2]]).acquire()\n"
          "print(lock.kinds[sys.argv[2]], flush=True)\nsys.stdin.read()\n")


def _holder(interface: str, channel: str, env=None):
    """Another process holding the lock until its stdin closes; returns (process, kind)."""
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, interface, channel],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO), **(env or {})})
    kind = proc.stdout.readline().strip()
    assert kind, "the holder process did not take the lock"
    return proc, kind


def _channel() -> str:
    return f"amatest{uuid.uuid4().hex[:10]}"


@pytest.fixture
def system_lock_dir(monkeypatch):
    monkeypatch.delenv("AMA_LOCK_DIR", raising=False)
    if not os.access(SYSTEM_LOCK_DIR, os.W_OK):
        pytest.skip(f"{SYSTEM_LOCK_DIR} is not writable here (the abstract-socket case covers it)")
    created = []
    yield created
    for path in created:
        path.unlink(missing_ok=True)


def test_a_second_process_is_refused_while_the_first_holds_the_bus(system_lock_dir):
    """A holder in another process (socketcan, /run/lock): this process is refused, naming the
    holder's pid and the lock file; once the holder is SIGKILLed the lock is free."""
    channel = _channel()
    path = lock_path("socketcan", channel)
    system_lock_dir.append(path)
    assert path.parent == SYSTEM_LOCK_DIR
    proc, kind = _holder("socketcan", channel)
    try:
        assert kind == f"file {path}"
        with pytest.raises(BusBusy, match=rf"socketcan:{channel} .*pid {proc.pid}.*{path}"):
            BusLock("socketcan", [channel]).acquire()
        assert oct(path.stat().st_mode & 0o777) == oct(0o666)  # any user may lock it too
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    with BusLock("socketcan", [channel]):
        pass


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("setpriv") or not shutil.which("flock"),
                    reason="needs root to act as another user (setpriv) and util-linux flock")
def test_another_user_is_refused_both_ways(system_lock_dir):
    """User nobody (uid 65534), through flock(1) on the same file: refused while this process
    holds the bus; and while nobody holds it, this process (root) is refused."""
    as_nobody = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", "flock"]
    channel = _channel()
    path = lock_path("socketcan", channel)
    system_lock_dir.append(path)
    with BusLock("socketcan", [channel]):
        refused = subprocess.run([*as_nobody, "-n", "-E", "75", str(path), "true"], timeout=30)
        assert refused.returncode == 75
    path.unlink()
    holder = subprocess.Popen([*as_nobody, str(path), "sleep", "60"])
    try:
        for _ in range(200):  # until nobody's flock(1) has created and locked the file
            if path.exists() and subprocess.run(["flock", "-n", "-E", "75", str(path), "true"]
                                                ).returncode == 75:
                break
            subprocess.run(["sleep", "0.05"])
        with pytest.raises(BusBusy, match=channel):
            BusLock("socketcan", [channel]).acquire()
    finally:
        holder.kill()
        holder.wait(30)


def test_without_a_lock_directory_an_abstract_socket_locks_across_processes(tmp_path,
                                                                            monkeypatch):
    """$AMA_LOCK_DIR not writable (as /run/lock missing): the lock is the abstract socket
    @ama-pin-<interface>-<channel>, and a second process is still refused."""
    if not sys.platform.startswith("linux"):
        pytest.skip("abstract unix sockets are Linux-only")
    missing = tmp_path / "no-such-dir"
    monkeypatch.setenv("AMA_LOCK_DIR", str(missing))
    channel = _channel()
    assert lock_path("socketcan", channel) is None
    proc, kind = _holder("socketcan", channel, env={"AMA_LOCK_DIR": str(missing)})
    try:
        assert kind == f"abstract socket @ama-pin-socketcan-{channel}"
        with pytest.raises(BusBusy, match="abstract socket"):
            BusLock("socketcan", [channel]).acquire()
    finally:
        proc.stdin.close()
        proc.wait(30)
    with BusLock("socketcan", [channel]):
        pass


def test_the_virtual_bus_locks_in_the_user_cache(tmp_path, monkeypatch):
    """The in-process virtual bus locks under the user's cache (no system-wide file), and two
    locks on it in one process still exclude each other."""
    monkeypatch.setenv("AMA_CACHE_DIR", str(tmp_path / "cache"))
    assert lock_path("virtual", "x").parent == tmp_path / "cache" / "can-locks"
    with BusLock("virtual", ["x"]):
        with pytest.raises(BusBusy):
            BusLock("virtual", ["x"]).acquire()


def test_every_can_tool_is_refused_while_another_process_holds_the_bus(system_lock_dir, capsys):
    """A run's lock held by another process on socketcan: scan, read-registers, set-timeout and
    clear all exit 1 naming the holder, before any bus is opened (no such interface here)."""
    from ama_pin.cli import main

    channel = _channel()
    system_lock_dir.append(lock_path("socketcan", channel))
    proc, _ = _holder("socketcan", channel)
    try:
        for argv in (["can", "scan"], ["can", "read-registers"],
                     ["can", "set-timeout", "--timeout-s", "0.02", "--yes"],
                     ["can", "clear", "--yes"]):
            assert main([*argv, "--interface", "socketcan", "--channel", channel]) == 1, argv
            err = capsys.readouterr().err
            assert f"pid {proc.pid}" in err and "held by another process" in err, err
    finally:
        proc.stdin.close()
        proc.wait(30)
