"""Shared fixtures of the viz tests: a synthetic run built from independent pieces.

The reference is a cubic Bézier of the wrist centre solved for the joint angles by Newton steps on
Pinocchio's FK (not the project's IK); the "actual" run lags it through a first-order filter; the
drone base sways in roll. This stands in for ``ama_pin.experiment.episode.RunResult`` (same field names).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.records.run_log import RunLog
from ama_pin.model.kinematics import branch_of, position_jacobian, wrist_position
from ama_pin.model.robot import load_arm
from ama_pin.core.protocols import JointReference

CONTROL_POINTS_M = np.array([[0.30, -0.35, -0.45], [0.45, -0.10, -0.60],
                             [0.35, 0.25, -0.55], [0.15, 0.35, -0.40]])
Q_START_RAD = np.array([-0.6, 0.9, 0.4])  # an LU configuration near P0


@dataclass
class SyntheticPath:
    control_points_m: np.ndarray = field(default_factory=lambda: CONTROL_POINTS_M.copy())


@dataclass
class SyntheticScenario:
    name: str = "synthetic"
    reference: SyntheticPath = field(default_factory=SyntheticPath)


@dataclass
class SyntheticResult:
    scenario: SyntheticScenario
    reference: JointReference
    log: RunLog
    metrics: dict
    base_poses: np.ndarray | None


def bezier(points: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Cubic Bézier (Bernstein form) at s (N,) → (N, 3)."""
    s = s[:, None]
    return ((1 - s) ** 3 * points[0] + 3 * s * (1 - s) ** 2 * points[1]
            + 3 * s**2 * (1 - s) * points[2] + s**3 * points[3])


def solve_ik(arm, targets: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Newton on Pinocchio's FK, warm-started sample to sample."""
    data = arm.model.createData()
    q, out = q0.astype(float), []
    for p in targets:
        for _ in range(20):
            err = p - wrist_position(arm, q, data)
            if np.linalg.norm(err) < 1e-12:
                break
            q = q + np.linalg.solve(position_jacobian(arm, q, data), err)
        out.append(q.copy())
    return np.array(out)


def make_synthetic_result(duration_s: float = 2.0, dt_s: float = 0.01, sway: bool = True,
                          lag_s: float = 0.08,
                          elbow_flip: tuple[int, int] | None = None) -> SyntheticResult:
    """A synthetic run; ``elbow_flip=(k0, k1)`` sets θ3 = 0 on samples k0…k1−1 (sign β flips:
    the actual motion visits another branch there)."""
    arm = load_arm()
    t = np.arange(0.0, duration_s + dt_s / 2, dt_s)
    s = 0.5 - 0.5 * np.cos(np.pi * t / duration_s)
    wrist_ref = bezier(CONTROL_POINTS_M, s)
    q_ref = solve_ik(arm, wrist_ref, Q_START_RAD)
    dq_ref = np.gradient(q_ref, dt_s, axis=0)
    ddq_ref = np.gradient(dq_ref, dt_s, axis=0)
    branch = str(branch_of(arm.geometry, q_ref[0]))
    reference = JointReference(t, q_ref, dq_ref, ddq_ref, wrist_ref, branch)
    q = np.empty_like(q_ref)
    q[0] = q_ref[0] + np.array([0.02, -0.02, 0.03])
    alpha = dt_s / (lag_s + dt_s)
    for k in range(1, len(t)):
        q[k] = q[k - 1] + alpha * (q_ref[k] - q[k - 1])
    if elbow_flip is not None:
        q[elbow_flip[0]:elbow_flip[1], 2] = 0.0
    dq = np.gradient(q, dt_s, axis=0)
    data = arm.model.createData()
    wrist = np.array([wrist_position(arm, qk, data) for qk in q])
    tau = np.clip(np.stack([np.sin(2 * t + i) * (3 + i) for i in range(3)], axis=1), -10, 10)
    n = len(t)
    log = RunLog(t_s=t, q_meas_rad=q, dq_meas_rad_s=dq, q_true_rad=q, dq_true_rad_s=dq,
                 wrist_true_m=wrist, tau_cmd_nm=tau * 1.02, tau_sent_nm=tau,
                 qp_failed=np.zeros(n, bool), violation=np.zeros(n, bool),
                 step_time_s=np.full(n, 1e-3))
    base = None
    if sway:
        base = np.zeros((n, 7))
        base[:, :3] = [0.0, 0.0, 1.5]
        base[:, 0] = 0.05 * np.sin(np.pi * t / duration_s)
        for k, tk in enumerate(t):
            rot = pin.rpy.rpyToMatrix(0.08 * np.sin(2 * np.pi * tk / duration_s), 0.0, 0.3)
            base[k, 3:] = pin.Quaternion(rot).coeffs()
    err = wrist - wrist_ref
    metrics = {"rms_cartesian_m": float(np.sqrt(np.mean(np.sum(err**2, axis=1))))}
    return SyntheticResult(SyntheticScenario(), reference, log, metrics, base)


@pytest.fixture(scope="session")
def synthetic_result() -> SyntheticResult:
    """A 2 s synthetic run with base sway."""
    return make_synthetic_result()


@pytest.fixture(scope="session")
def flipping_result() -> SyntheticResult:
    """The synthetic run with the elbow flipped (another branch) on samples 80…119."""
    return make_synthetic_result(elbow_flip=(80, 120))


def _hex_addr(text: str) -> tuple[str, int]:
    host, port = text.split(":")
    if len(host) == 8:  # IPv4, little-endian
        ip = ".".join(str(int(host[i:i + 2], 16)) for i in (6, 4, 2, 0))
    else:  # IPv6: four little-endian 32-bit words
        words = [host[i:i + 8] for i in range(0, 32, 8)]
        raw = b"".join(bytes.fromhex(w)[::-1] for w in words)
        ip = ":".join(raw[i:i + 2].hex() for i in range(0, 16, 2))
    return ip, int(port, 16)


def listening_sockets(pid: int) -> list[tuple[str, int]]:
    """(address, port) of the TCP sockets process ``pid`` listens on (Linux /proc)."""
    import os
    from pathlib import Path

    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = []
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # 0A = LISTEN
                found.append(_hex_addr(cols[1]))
    return found


def process_alive(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    from pathlib import Path

    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in status


@pytest.fixture(scope="session")
def proc():
    """Process inspection helpers: ``proc.listening(pid)``, ``proc.alive(pid)``."""
    from types import SimpleNamespace

    return SimpleNamespace(listening=listening_sockets, alive=process_alive)


def _missing_browser_reason() -> str | None:
    from ama_pin.viz.snapshot import CHROMIUM

    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright Python package is not installed (pip install playwright)"
    from pathlib import Path

    if not Path(CHROMIUM).exists():
        return f"{CHROMIUM} not found (Debian: apt-get install chromium; or set AMA_CHROMIUM)"
    return None


@pytest.fixture(scope="session")
def browser():
    """Headless Debian Chromium (Playwright); skipped with the reason when missing, unless
    AMA_REQUIRE_BROWSER=1 (CI), where that is a failure."""
    import os

    from ama_pin.viz.snapshot import CHROMIUM, CHROMIUM_FLAGS

    reason = _missing_browser_reason()
    if reason is not None:
        if os.environ.get("AMA_REQUIRE_BROWSER") == "1":
            pytest.fail(f"AMA_REQUIRE_BROWSER=1 but {reason}")
        pytest.skip(reason)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=list(CHROMIUM_FLAGS))
        try:
            yield browser
        finally:
            browser.close()
