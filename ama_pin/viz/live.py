"""Watch a run live: the meshcat scene and the plot page, streamed while the loop runs.

Three processes, so that the control loop never waits on a viewer:

- the command (the control loop): its observer (:class:`~ama_pin.viz.live_feed.FeedWriter`)
  writes one record per control step into a non-blocking pipe and drops the record when the
  pipe is full;
- the live viewer (``python -m ama_pin.viz.live``, a child in its own session): builds the scene
  before the loop starts, reads the pipe, and at :data:`FRAME_RATE_HZ` frames per wall-clock
  second places the drone, the arm, the branch halo and the heads-up nodes at the newest
  sample, grows the wrist trace with every sample received and sends the new samples to the
  plot page; at the end of the run it loads the received samples as the replay animation;
- the meshcat server (:mod:`ama_pin.viz.meshcat_server`, the viewer's child): serves the scene
  page and the plot page on 127.0.0.1 only.

:class:`LiveViewer` is the command's side. The viewer ends when the command closes the pipe
(normal end, fault, Ctrl-C, SIGTERM: :meth:`LiveViewer.close` on every exit path) and by itself
when the command dies (the pipe's end of file; its parent's pid changes); the server ends with
the viewer (it watches its parent too).

    with LiveViewer(setup_for_run(run_setup)) as live:   # the run's assemble()d RunSetup
        live.wait_ready()                       # prints the two URLs
        result = run_scenario(..., observer=live.observer)
        live.finish(result.log)
        ...                                     # print the summary
        live.hold(close_after_s)                # until Ctrl-C or the time is up
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ama_pin.core.errors import RunFailed
from ama_pin.core.interrupts import sigterm_as_interrupt
from ama_pin.core.protocols import JointReference
from ama_pin.model.aerial import load_aerial_model
from ama_pin.model.kinematics import branch_of, wrist_position_closed_form
from ama_pin.model.robot import load_arm
from ama_pin.experiment.setup import RunSetup
from ama_pin.viz.live_feed import FeedReader, FeedWriter, Records
from ama_pin.viz.meshcat_server import MeshcatServer
from ama_pin.viz.run_view import RunView, control_points_of
from ama_pin.viz.scene import (ANIMATION_FPS, OFF_BRANCH_COLOR, ROOT, TRACE_COLOR, RunScene,
                               Shown, _draw_path, build_view_scene)

__all__ = ["FRAME_RATE_HZ", "LiveSetup", "LiveViewer", "LiveError", "setup_for_run", "main"]

FRAME_RATE_HZ = 30.0
"""Scene frames per wall-clock second (the newest sample at each frame)."""
TRACE_SEGMENT_POINTS = 300   # a trace piece is re-sent whole each frame: keep pieces short
REPLAY_MAX_S = 600.0         # longer runs get no replay animation (its size grows with them)
START_TIMEOUT_S = 90.0
FRAME_BEGIN = f"{ROOT}/live/frame_begin"


class LiveError(RunFailed):
    """The live viewer did not start (the run is not started: exit status 1)."""


@dataclass(frozen=True)
class LiveSetup:
    """What the viewer process needs before the run (pickled to it).

    Attributes:
        title: the run's name (scenario · controller · backend).
        reference: the joint reference the loop tracks.
        control_points_m: (K, 3) Bézier control points [m], or None.
        base_motion: the drone base motion (``at_many(t).q``), or None (hover pose).
        description_path: the arm description (None: the package's).
        torque_limit_nm, slew_limit_nm: (3,) the loop's limits [N·m] (for the plots).
        http_port: port of the pages (None: the first free one from 7000).
        wait_for_browser_s: before the loop starts, wait up to this long for a browser to open
            the scene page [s] (0: do not wait).
    """

    title: str
    reference: JointReference
    control_points_m: np.ndarray | None
    base_motion: Any
    description_path: str | None
    torque_limit_nm: np.ndarray
    slew_limit_nm: np.ndarray
    http_port: int | None = None
    wait_for_browser_s: float = 0.0


def setup_for_run(run: RunSetup, title: str = "", http_port: int | None = None,
                  wait_for_browser_s: float = 0.0, draw_path: bool = True) -> LiveSetup:
    """The live setup of the resolved run ``run``: its arm tracking its reference, the base
    motion of its plant (the simulated or emulated arm; none on real motors) and the loop's
    limits (the run's settings: the smaller of the controllers' and the backend's). With
    ``draw_path`` the Bézier control points of the scenario's path are drawn (not for an
    excitation, whose reference is not that path)."""
    limits = run.settings.limits
    return LiveSetup(title or run.scenario.name, run.reference,
                     control_points_of(run.scenario) if draw_path else None,
                     getattr(run.plant, "base_motion", None),
                     None if run.arm is load_arm() else run.arm.description.source,
                     np.full(3, limits.torque_limit_nm), np.full(3, limits.slew_limit_nm),
                     http_port, float(wait_for_browser_s))


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


class LiveViewer:
    """The command's side of the live viewer (a context manager; see the module docstring).

    Args:
        setup: what the viewer shows.
        out: where messages go (default: stderr).

    Attributes (after :meth:`wait_ready`): ``scene_url``, ``plots_url``, ``server_pid``.
    """

    def __init__(self, setup: LiveSetup, out: Callable[[str], None] | None = None):
        self.setup = setup
        self.say = out or _say
        self.process: subprocess.Popen | None = None
        self.writer: FeedWriter | None = None
        self.scene_url = self.plots_url = ""
        self.server_pid: int | None = None

    def __enter__(self) -> "LiveViewer":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        """Start the viewer process (it builds the scene while the command goes on)."""
        read_fd, write_fd = os.pipe()
        try:
            self.process = subprocess.Popen(
                [sys.executable, "-u", "-m", "ama_pin.viz.live", "--feed-fd", str(read_fd),
                 "--parent-pid", str(os.getpid())],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, pass_fds=(read_fd,),
                start_new_session=True)  # Ctrl-C reaches the command only: it closes the viewer
        except BaseException:
            os.close(write_fd)
            raise
        finally:
            os.close(read_fd)
        self.writer = FeedWriter(write_fd)
        try:
            self.process.stdin.write(pickle.dumps(self.setup))
            self.process.stdin.close()
        except BrokenPipeError:
            pass  # it died at once: wait_ready reports it

    def wait_ready(self, timeout_s: float = START_TIMEOUT_S) -> None:
        """Wait until the scene is loaded and the pages are served (and, if the setup asks, a
        browser opened the scene); print the URLs as soon as they are known.

        Raises:
            LiveError: the viewer exited or did not get ready in ``timeout_s`` [s].
        """
        deadline = time.monotonic() + timeout_s + self.setup.wait_for_browser_s
        fd = self.process.stdout.fileno()  # raw reads: select() does not see Python's buffer
        text = ""
        printed = False
        while "ready=" not in text:
            if not printed and "server_pid=" in text:
                self._take_urls(text)
                printed = True
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise LiveError(f"the live viewer was not ready within {timeout_s:.0f} s")
            if not select.select([fd], [], [], remaining)[0]:
                continue
            data = os.read(fd, 4096)
            if not data:
                raise LiveError(f"the live viewer exited (status {self.process.wait()}) "
                                "before it was ready")
            text += data.decode("utf-8")
        if not printed:
            self._take_urls(text)
        if "browser=0" in text:
            self.say(f"no browser opened the scene within {self.setup.wait_for_browser_s:g} s; "
                     "starting anyway")

    def _take_urls(self, text: str) -> None:
        values = dict(line.partition("=")[::2] for line in text.splitlines() if "=" in line)
        self.scene_url, self.plots_url = values["scene_url"], values["plots_url"]
        self.server_pid = int(values["server_pid"])
        self.say(f"meshcat viewer (local only): {self.scene_url}")
        self.say(f"live plots (local only):     {self.plots_url}")

    @property
    def observer(self) -> FeedWriter:
        """The loop's observer (``run_closed_loop(..., observer=...)``)."""
        return self.writer

    def finish(self, log) -> None:
        """Tell the viewer the run is over (it loads the replay animation)."""
        if self.writer is not None:
            self.writer.end(len(log), getattr(log, "status", "completed") == "completed")

    def alive(self) -> bool:
        """Whether the viewer process is running."""
        return self.process is not None and self.process.poll() is None

    def hold(self, close_after_s: float | None) -> str:
        """Keep the viewer up until Ctrl-C / SIGTERM, ``close_after_s`` [s] or its exit.

        Returns:
            Why it returned: "closed after S s", "interrupted" or "viewer exited".
        """
        if close_after_s is None:
            self.say("viewer stays open: Ctrl-C to close it")
        deadline = None if close_after_s is None else time.monotonic() + close_after_s
        try:
            with sigterm_as_interrupt():
                while self.alive():
                    left = None if deadline is None else deadline - time.monotonic()
                    if left is not None and left <= 0:
                        return f"closed after {close_after_s:g} s"
                    try:
                        self.process.wait(timeout=0.2 if left is None else min(0.2, left))
                    except subprocess.TimeoutExpired:
                        pass
        except KeyboardInterrupt:
            return "interrupted"
        return "viewer exited"

    def info(self) -> dict:
        """URLs, pids and the feed's counts (JSON-able)."""
        writer = self.writer
        return {"scene_url": self.scene_url, "plots_url": self.plots_url,
                "viewer_pid": None if self.process is None else self.process.pid,
                "server_pid": self.server_pid,
                "records_sent": 0 if writer is None else writer.sent,
                "records_dropped": 0 if writer is None else writer.dropped}

    def close(self, timeout_s: float = 5.0) -> None:
        """End the viewer and its server (idempotent, never raises): close the feed (the viewer
        exits at its end), then SIGTERM, then SIGKILL."""
        if self.writer is not None:
            self.writer.close()
        proc, self.process = self.process, None
        if proc is None:
            return
        for sig in (None, signal.SIGTERM, signal.SIGKILL):
            if sig is not None and proc.poll() is None:
                try:
                    os.killpg(proc.pid, sig)  # the viewer's session: it and its server
                except (ProcessLookupError, PermissionError):
                    pass
            try:
                proc.wait(timeout=timeout_s if sig is None else 3.0)
                break
            except subprocess.TimeoutExpired:
                continue
        if proc.stdout is not None:
            proc.stdout.close()


# ----------------------------------------------------------------- the viewer process's side


class _Trace:
    """The growing wrist trace: pieces of at most :data:`TRACE_SEGMENT_POINTS` samples on one
    branch (named ``trace/<BR>_<j>`` as in the offline scene); only changed pieces are sent."""

    def __init__(self, vis, base: str, reference_branch: str):
        self.vis, self.base, self.reference_branch = vis, f"{base}/trace", reference_branch
        self.pieces: list[tuple[str, list[np.ndarray]]] = []
        self.dirty: set[int] = set()

    def add(self, points_m: np.ndarray, branches: np.ndarray) -> None:
        for p, branch in zip(points_m, branches):
            if (not self.pieces or self.pieces[-1][0] != branch
                    or len(self.pieces[-1][1]) >= TRACE_SEGMENT_POINTS):
                joint = [self.pieces[-1][1][-1]] if self.pieces else []
                self.pieces.append((str(branch), joint))
            self.pieces[-1][1].append(np.asarray(p, float))
            self.dirty.add(len(self.pieces) - 1)

    def draw(self) -> None:
        for j in sorted(self.dirty):
            branch, points = self.pieces[j]
            if len(points) >= 2:
                color = TRACE_COLOR if branch == self.reference_branch else OFF_BRANCH_COLOR
                _draw_path(self.vis, f"{self.base}/{branch}_{j}", np.array(points), color)
        self.dirty = {j for j in self.dirty if len(self.pieces[j][1]) < 2}


def _plot_values(x: np.ndarray) -> list:
    """Rounded values for JSON (non-finite ones as null)."""
    return [[None if not np.isfinite(v) else round(float(v), 9) for v in row] if np.ndim(row)
            else (None if not np.isfinite(row) else round(float(row), 9)) for row in x]


class _Stream:
    """The viewer process: the scene and the plots, fed by the records read from the pipe."""

    def __init__(self, server: MeshcatServer, setup: LiveSetup):
        self.server, self.setup = server, setup
        self.aerial = load_aerial_model(setup.description_path)
        self.geom = self.aerial.arm.geometry
        ref = setup.reference
        self.ref = ref
        start = self._view(np.array([0]), np.array([0.0]), ref.q_rad[:1],
                           wrist_position_closed_form(self.geom, ref.q_rad[:1]))
        self.scene: RunScene = build_view_scene(server.visualizer, start, self.aerial,
                                                np.asarray(ref.wrist_m, float), trace=False)
        self.trace = _Trace(server.visualizer, self.scene.names.arm_base, ref.branch)
        self.samples: list[Records] = []
        self.batch: list[dict] = []
        self.latest: Shown | None = None
        self.shown_k = -1
        self.tau_prev: tuple[int, np.ndarray] | None = None
        server.send_plot({"type": "setup", "title": setup.title,
                          "torque_limit_nm": _plot_values(setup.torque_limit_nm[None])[0],
                          "slew_limit_nm": _plot_values(setup.slew_limit_nm[None])[0],
                          "duration_s": float(ref.t_s[-1])})

    def _base(self, t_s: np.ndarray) -> np.ndarray | None:
        motion = self.setup.base_motion
        return None if motion is None else np.asarray(motion.at_many(np.asarray(t_s)).q, float)

    def _view(self, k, t_s, q, wrist) -> RunView:
        """A :class:`RunView` of received samples (for the scene builder and the replay)."""
        ref = self.ref
        kk = np.clip(k, 0, len(ref) - 1)
        tau = np.zeros((len(k), 3))
        return RunView(self.setup.title, np.asarray(t_s, float), ref.q_rad[kk], ref.dq_rad_s[kk],
                       q, np.zeros_like(q), ref.wrist_m[kk], wrist, tau, tau, ref.branch,
                       np.asarray(branch_of(self.geom, q)).reshape(-1), self._base(t_s),
                       self.setup.control_points_m, self.setup.torque_limit_nm)

    def ingest(self, rec: Records) -> None:
        """Take in the records read: trace, plot samples, the newest sample to show."""
        wrist = rec.wrist_m.copy()
        missing = ~np.all(np.isfinite(wrist), axis=1)
        if np.any(missing):  # real motors report no wrist: the arm's closed-form FK
            wrist[missing] = wrist_position_closed_form(self.geom, rec.q_rad[missing])
        rec = Records(rec.k, rec.t_s, rec.q_rad, wrist, rec.tau_sent_nm)
        self.samples.append(rec)
        branches = np.asarray(branch_of(self.geom, rec.q_rad)).reshape(-1)
        self.trace.add(wrist, branches)
        kk = np.clip(rec.k, 0, len(self.ref) - 1)
        du = np.full((len(rec), 3), np.nan)
        prev = self.tau_prev
        for i, k in enumerate(rec.k):  # |Δu| only between consecutive steps (none across a drop)
            if prev is not None and prev[0] == k - 1:
                du[i] = np.abs(rec.tau_sent_nm[i] - prev[1])
            prev = (int(k), rec.tau_sent_nm[i])
        self.tau_prev = prev
        self.batch.append({"k": rec.k.tolist(), "t": _plot_values(rec.t_s),
                           "e_q": _plot_values(self.ref.q_rad[kk] - rec.q_rad),
                           "tau": _plot_values(rec.tau_sent_nm), "du": _plot_values(du),
                           "e_w": _plot_values(np.linalg.norm(self.ref.wrist_m[kk] - wrist,
                                                              axis=1))})
        base = self._base(rec.t_s[-1:])
        self.latest = Shown(int(rec.k[-1]), float(rec.t_s[-1]), None if base is None else base[0],
                            rec.q_rad[-1], wrist[-1], str(branches[-1]))

    def frame(self) -> None:
        """One scene frame (the newest sample) and one plot batch."""
        vis = self.server.visualizer
        if self.latest is not None and self.latest.k != self.shown_k:
            vis[FRAME_BEGIN].set_transform(_translation_k(self.latest.k))
            self.trace.draw()
            self.scene.show(self.latest)  # ends with the heads-up node: the frame is complete
            self.shown_k = self.latest.k
        if self.batch:
            merged = {key: sum((b[key] for b in self.batch), []) for key in self.batch[0]}
            self.server.send_plot({"type": "samples", **merged})
            self.batch = []

    def finish(self, steps: int, completed: bool) -> None:
        """The run is over: last frame, the replay animation of what was received, and the end
        message to the plot pages."""
        self.frame()
        if self.samples:
            k = np.concatenate([r.k for r in self.samples])
            t = np.concatenate([r.t_s for r in self.samples])
            if t[-1] - t[0] <= REPLAY_MAX_S and len(k) > 1:
                view = self._view(k, t, np.concatenate([r.q_rad for r in self.samples]),
                                  np.concatenate([r.wrist_m for r in self.samples]))
                self.scene.view = view
                self.server.visualizer.set_animation(self.scene.animation(ANIMATION_FPS),
                                                     play=False, repetitions=1)
                self.scene.show_sample(len(view) - 1)  # loading the animation may rewind
        self.server.send_plot({"type": "end", "steps": steps,
                               "status": "completed" if completed else "stopped"})

    def run(self, reader: FeedReader, parent_pid: int) -> None:
        """Stream until the feed ends (the command closed it or died)."""
        period = 1.0 / FRAME_RATE_HZ
        next_frame = time.monotonic()
        finished = False
        while not reader.closed and os.getppid() == parent_pid:
            reader.wait(next_frame - time.monotonic() if not finished else 0.5)
            records = reader.read()
            if len(records):
                self.ingest(records)
            if reader.end is not None and not finished:
                self.finish(*reader.end)
                finished = True
            now = time.monotonic()
            if now >= next_frame:
                self.frame()
                next_frame = max(next_frame + period, now)


def _translation_k(k: int) -> np.ndarray:
    matrix = np.eye(4)
    matrix[0, 3] = k
    return matrix


def main(argv: list[str] | None = None) -> int:
    """Entry point of the viewer process (reads its :class:`LiveSetup` from stdin)."""
    import argparse

    parser = argparse.ArgumentParser(description="ama-pin live viewer (started by the command)")
    parser.add_argument("--feed-fd", type=int, required=True)
    parser.add_argument("--parent-pid", type=int, required=True)
    args = parser.parse_args(argv)
    setup: LiveSetup = pickle.load(sys.stdin.buffer)
    reader = FeedReader(args.feed_fd)
    try:
        with sigterm_as_interrupt(), MeshcatServer(http_port=setup.http_port) as server:
            stream = _Stream(server, setup)
            print(f"scene_url={server.web_url}", flush=True)
            print(f"plots_url={server.plots_url}", flush=True)
            print(f"server_pid={server.process.pid}", flush=True)
            if setup.wait_for_browser_s > 0:
                seen = server.wait_for_browser(setup.wait_for_browser_s)
                print(f"browser={int(seen)}", flush=True)
            print("ready=1", flush=True)
            stream.run(reader, args.parent_pid)
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
