"""`ama run --viz --realtime` watched in a real browser (headless Debian Chromium, Playwright).

One short real-time run (a 3 s copy of the standard scenario): during the run the scene page's
arm moves as the run's own log says at the same steps, the wrist trace grows, and the plot page
fills with the log's joint errors and torques; after the run the replay slider works from the
first click; when the command exits its viewer and server processes are gone and the port is
closed.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.model.aerial import MOUNT_IN_DRONE
from ama_pin.model.kinematics import beta, gamma, wrist_position
from ama_pin.model.robot import load_arm
from ama_pin.viz.scene import ROOT
from tests.toml_edit import edited_toml

pytestmark = pytest.mark.browser

REPO = Path(__file__).resolve().parents[2]

READ_JS = f"""() => {{
    const find = (path) => {{
        let node = viewer.scene_tree;
        for (const name of path) {{ node = node.children[name]; if (!node) return null; }}
        return node;
    }};
    const begin = find(["meshcat", "{ROOT}", "live", "frame_begin"]);
    const sample = find(["meshcat", "{ROOT}", "hud", "sample"]);
    const singular = find(["meshcat", "{ROOT}", "hud", "singular"]);
    const wrist = find(["meshcat", "{ROOT}", "robot", "visuals", "link4_0"]);
    const link2 = find(["meshcat", "{ROOT}", "robot", "visuals", "link2_0"]);
    const root = find(["meshcat", "{ROOT}"]);
    const trace = find(["meshcat", "{ROOT}", "arm_base", "trace"]);
    if (!begin || !sample || !wrist || !root) return null;
    viewer.scene.updateMatrixWorld(true);
    let points = 0;
    if (trace) {{
        for (const piece of Object.values(trace.children)) {{
            const line = piece.children["<object>"];
            if (line) points += line.object.geometry.attributes.position.count;
        }}
    }}
    return {{begin: begin.object.position.x, k: sample.object.position.x,
             t: sample.object.position.y, beta: singular.object.position.x,
             gamma: singular.object.position.y, points: points,
             wrist: Array.from(wrist.object.matrixWorld.elements),
             link2: Array.from(link2.object.matrixWorld.elements),
             root: Array.from(root.object.matrixWorld.elements)}};
}}"""


# Record the page's state after every complete live frame (the frame ends with the heads-up
# node's set_transform, after frame_begin, the trace and the robot): what the page would draw.
RECORD_JS = f"""() => {{
    window.amaRecord = [];
    const read = {READ_JS};
    const handle = viewer.handle_command.bind(viewer);
    viewer.handle_command = (cmd) => {{
        handle(cmd);
        if (cmd.type === "set_transform" && cmd.path === "/meshcat/{ROOT}/hud/sample") {{
            const m = read();
            if (m !== null && m.begin === m.k) {{ window.amaRecord.push(m); }}
        }}
    }};
}}"""


# Before the plot page's own script runs: note when each websocket message arrives.
ARRIVALS_JS = """
window.amaArrivals = [];
const PageWebSocket = window.WebSocket;
window.WebSocket = function (url, protocols) {
    const ws = new PageWebSocket(url, protocols);
    ws.addEventListener("message", (event) => {
        const msg = JSON.parse(event.data);
        window.amaArrivals.push([performance.now(), msg.type, msg.k ? msg.k.length : 0]);
    });
    return ws;
};
"""


def _scenario(tmp_path: Path, duration_s: float) -> Path:
    return edited_toml("standard", {"reference.duration_s": duration_s}, tmp_path / "short.toml")


class _Command:
    """``ama run ...`` as a child process, its stderr collected line by line."""

    def __init__(self, args: list[str]):
        self.proc = subprocess.Popen([sys.executable, "-m", "ama_pin", *args], cwd=REPO,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_line(self, needle: str, timeout_s: float = 90.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in self.lines:
                if needle in line:
                    return line
            if self.proc.poll() is not None and not self._thread.is_alive():
                break
            time.sleep(0.02)
        self.kill()
        pytest.fail(f"no {needle!r} on stderr; got {self.lines!r}")

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def _port_open(url: str) -> bool:
    port = int(url.rsplit(":", 1)[1].split("/")[0])
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def _root_frame(m: dict, key: str) -> np.ndarray:
    node = np.array(m[key]).reshape(4, 4, order="F")
    root = np.array(m["root"]).reshape(4, 4, order="F")
    return np.linalg.solve(root, node)


@pytest.mark.slow  # a real-time run watched in the browser (30–90 s on 2 cores)
def test_live_run_moves_the_arm_grows_the_trace_and_fills_the_plots(browser, tmp_path, proc):
    """During `ama run --viz --realtime` the page's wrist and upper-arm link are where the run's
    own log puts them at the step the page shows (base pose ∘ mount ∘ Pinocchio FK), at many
    steps; the trace grows; β and γ are the closed forms of the logged angles; the plot page's
    joint errors and torques are the log's; after the run the replay slider places the arm at
    its first click; at exit the viewer and server are gone and the port closed."""
    out = tmp_path / "out"
    cmd = _Command(["run", "--scenario", str(_scenario(tmp_path, 3.0)), "--out", str(out),
                    "--no-figures", "--viz", "--viz-wait", "60", "--realtime", "--viz-close-after",
                    "4", "--json"])
    try:
        scene_url = cmd.wait_line("meshcat viewer (local only)").split()[-1]
        plots_url = cmd.wait_line("live plots (local only)").split()[-1]
        assert scene_url.startswith("http://127.0.0.1:") and plots_url.startswith(
            "http://127.0.0.1:")
        plots = browser.new_page(viewport={"width": 640, "height": 480})
        plots.add_init_script(ARRIVALS_JS)
        plots.goto(plots_url)  # connected before the scene page: the loop waits for that one
        page = browser.new_page(viewport={"width": 320, "height": 240})
        page.goto(scene_url)
        page.wait_for_function("() => window.viewer !== undefined", timeout=180_000)
        page.evaluate(RECORD_JS)
        plots.wait_for_function("() => window.amaPlots.ended !== null", timeout=180_000)
        # the run is over; the replay animation is loaded while the viewer is held
        page.wait_for_function("() => viewer.animator.duration > 0", timeout=120_000)
        # the slider's step is 1 ms: t = 1 s is both a slider value and animation frame 30
        page.evaluate("() => viewer.animator.time_scrubber.setValue(1.0)")
        replay = page.evaluate(READ_JS)
        readings = page.evaluate("() => window.amaRecord")
        plot_state = plots.evaluate("""() => ({k: window.amaPlots.k, e_q: window.amaPlots.e_q,
            tau: window.amaPlots.tau, ended: window.amaPlots.ended,
            arrivals: window.amaArrivals})""")
        stdout, _ = cmd.proc.communicate(timeout=60)
        page.close()
        plots.close()
    finally:
        cmd.kill()
    assert cmd.proc.returncode == 0, cmd.lines
    report = json.loads(stdout)
    live = report["live"]
    data = np.load(out / "timeseries.npz")
    n = len(data["t_s"])
    arm = load_arm()
    arm_data = arm.model.createData()

    def expected(k):
        base = pin.XYZQUATToSE3(data["base_pose_xyz_quat"][k]) * MOUNT_IN_DRONE
        pin.framesForwardKinematics(arm.model, arm_data, data["q_true_rad"][k])
        link2 = base * arm_data.oMf[arm.model.getFrameId("link2")] * pin.SE3(
            pin.rpy.rpyToMatrix(0, np.pi / 2, 0), np.array([0.2159, 0, 0]))
        return base.act(wrist_position(arm, data["q_true_rad"][k])), link2.homogeneous

    during = readings
    steps = sorted({int(m["k"]) for m in during})
    assert len(steps) >= 5, f"only {steps} seen during the run"
    for m in during:
        k = int(m["k"])
        wrist, link2 = expected(k)
        np.testing.assert_allclose(_root_frame(m, "wrist")[:3, 3], wrist, atol=1e-5)
        np.testing.assert_allclose(_root_frame(m, "link2"), link2, atol=1e-5)
        assert m["t"] == pytest.approx(data["t_s"][k], abs=1e-5)
        q = data["q_true_rad"][k]
        assert m["beta"] == pytest.approx(float(beta(arm.geometry, q)), abs=1e-5)
        assert m["gamma"] == pytest.approx(float(gamma(arm.geometry, q)), abs=1e-5)
    moved = np.ptp([_root_frame(m, "wrist")[:3, 3] for m in during], axis=0)
    assert np.linalg.norm(moved) > 0.01  # the arm moved in the page during the run
    points = [m["points"] for m in during]
    assert points == sorted(points) and points[-1] > points[0]  # the trace grew
    # the plot page updated while the run went on: many sample batches, spread over the run
    arrivals = plot_state["arrivals"]
    batches = [a for a in arrivals if a[1] == "samples"]
    assert arrivals[-1][1] == "end" and len(batches) >= 10
    assert (batches[-1][0] - batches[0][0]) / 1e3 > 1.0  # of a 3 s real-time run
    # plot page: every step, its joint errors and torques from the log
    assert plot_state["k"] == list(range(n)) and plot_state["ended"]["status"] == "completed"
    np.testing.assert_allclose(plot_state["e_q"], data["q_ref_rad"] - data["q_true_rad"],
                               atol=1e-8)
    np.testing.assert_allclose(plot_state["tau"], data["tau_sent_nm"], atol=1e-8)
    # replay: the slider's first use shows the sample at t = 1 s (no play pressed)
    k_replay = int(np.searchsorted(data["t_s"], 1.0 + 1e-9, side="right")) - 1
    np.testing.assert_allclose(_root_frame(replay, "wrist")[:3, 3], expected(k_replay)[0],
                               atol=1e-5)
    assert live["records_dropped"] == 0
    for pid in (live["viewer_pid"], live["server_pid"]):
        assert not proc.alive(pid)
    assert not _port_open(scene_url)
