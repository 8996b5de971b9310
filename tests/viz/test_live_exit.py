"""`ama run --viz` ends its viewer and server on every exit path: a fault stop, Ctrl-C while
the viewer starts / during the loop / while the viewer is held, SIGTERM, the command killed.

Each case starts the command (a real-time copy of the standard scenario, long enough to be
interrupted in the phase wanted), finds the viewer process (the command's child) and the
meshcat server (the viewer's child) in /proc, acts, then checks that both are gone and that the
page's port is closed. No browser is needed.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.toml_edit import edited_toml

REPO = Path(__file__).resolve().parents[2]
FAULT_HELPER = Path(__file__).with_name("live_fault.py")

pytestmark = pytest.mark.slow


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def _port_open(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


class _Run:
    def __init__(self, tmp_path: Path, duration_s: float, extra: list[str], fault_step=None):
        # a short path ofmpc tracks in any duration (a run that lost it exits 1, whatever
        # the viewer did)
        scenario = edited_toml("standard", {
            "reference.duration_s": duration_s, "reference.control_points_m": [
                [0.45, 0.20, -0.30], [0.46, 0.20, -0.30], [0.47, 0.21, -0.30]]},
            tmp_path / "s.toml")
        args = ["run", "--scenario", str(scenario), "--controller", "ofmpc", "--out",
                str(tmp_path / "out"), "--no-figures", "--viz", "--realtime", *extra]
        env = dict(os.environ)
        if fault_step is None:
            cmd = [sys.executable, "-m", "ama_pin", *args]
        else:
            env["AMA_TEST_FAULT_STEP"] = str(fault_step)
            cmd = [sys.executable, str(FAULT_HELPER), *args]
        self.proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_line(self, needle: str, timeout_s: float = 120.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self.proc.poll() is None:
            hits = [line for line in self.lines if needle in line]
            if hits:
                return hits[0]
            time.sleep(0.02)
        self.kill()
        pytest.fail(f"no {needle!r} on stderr: {self.lines}")

    def viewer_pids(self, timeout_s: float = 60.0) -> tuple[int, int]:
        """(viewer pid, server pid) once both run."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            viewers = _children(self.proc.pid)
            servers = _children(viewers[0]) if viewers else []
            if viewers and servers:
                return viewers[0], servers[0]
            time.sleep(0.05)
        self.kill()
        pytest.fail("the viewer and its server did not start")

    def port(self) -> int:
        url = self.wait_line("meshcat viewer (local only)").split()[-1]
        return int(url.rsplit(":", 1)[1].split("/")[0])

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def _gone(pids, port: int | None, timeout_s: float = 15.0) -> None:
    deadline = time.monotonic() + timeout_s
    alive = list(pids)
    while time.monotonic() < deadline:
        alive = [p for p in pids if Path(f"/proc/{p}").exists()
                 and "\nState:\tZ" not in Path(f"/proc/{p}/status").read_text()]
        if not alive and (port is None or not _port_open(port)):
            return
        time.sleep(0.1)
    pytest.fail(f"still alive: {alive}; port {port} open: {port and _port_open(port)}")


def test_fault_stop_ends_the_viewer(tmp_path):
    """A safety stop in the loop: exit 1 with the reason; viewer and server gone, port closed."""
    run = _Run(tmp_path, 3.0, [], fault_step=30)
    pids = run.viewer_pids()
    port = run.port()
    assert run.proc.wait(timeout=120) == 1
    time.sleep(0.2)
    assert any("injected fault" in line for line in run.lines), run.lines
    _gone(pids, port)


@pytest.mark.parametrize("phase, sig, status", [
    ("start", signal.SIGINT, 130),   # while the viewer builds the scene
    ("loop", signal.SIGINT, 130),    # the loop stops the arm, then the interrupt status
    ("loop", signal.SIGTERM, 130),
    ("hold", signal.SIGINT, 0),      # Ctrl-C is how the held viewer is closed
])
def test_signal_in_each_phase_ends_the_viewer(tmp_path, phase, sig, status):
    """Ctrl-C / SIGTERM while the viewer starts, during the loop, while it is held: the command
    exits with its status and the viewer and server are gone, the port closed."""
    run = _Run(tmp_path, 1.0 if phase == "hold" else 30.0, [])
    pids = run.viewer_pids()
    port = None
    if phase == "loop":
        port = run.port()
        run.wait_line("running")
    elif phase == "hold":
        port = run.port()
        run.wait_line("viewer stays open")
    run.proc.send_signal(sig)
    assert run.proc.wait(timeout=60) == status, run.lines
    _gone(pids, port)


def test_killed_command_leaves_no_viewer(tmp_path):
    """SIGKILL of the command during the loop: the viewer sees its feed end and exits, its
    server follows, the port closes."""
    run = _Run(tmp_path, 30.0, [])
    pids = run.viewer_pids()
    port = run.port()
    run.wait_line("running")
    run.proc.kill()
    run.proc.wait()
    _gone(pids, port)


def test_excite_viz_shows_the_excitation_live_and_leaves_nothing(tmp_path):
    """`ama excite --viz`: the viewer starts before the loop (its URLs are printed), the log is
    written, and when the command ends no viewer or server is left and the port is closed."""
    proc = subprocess.Popen([sys.executable, "-m", "ama_pin", "excite", "--duration", "2",
                             "--period", "2", "--sweep", "0", "--viz", "--viz-close-after", "0",
                             "--out", str(tmp_path / "exc"), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, stderr = proc.communicate(timeout=240)
    assert proc.returncode == 0, stderr[-2000:]
    urls = [line for line in stderr.splitlines() if "http://127.0.0.1:" in line]
    assert len(urls) == 2, stderr[-2000:]
    port = int(urls[0].split("http://127.0.0.1:")[1].split("/")[0])
    assert (tmp_path / "exc" / "excitation.npz").is_file()
    assert not _port_open(port)
    orphans = [e.name for e in Path("/proc").iterdir() if e.name.isdigit()
               and f"--parent-pid {proc.pid}".encode() in _cmdline(e)]
    assert not orphans, orphans


def _cmdline(entry: Path) -> bytes:
    try:
        return (entry / "cmdline").read_bytes().replace(b"\0", b" ")
    except OSError:
        return b""
