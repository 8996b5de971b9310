"""The scene builder: names in the meshcat tree, placements against Pinocchio, the server."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("meshcat")

import umsgpack  # noqa: E402  (meshcat's dependency)

from ama_pin.model.kinematics import wrist_position, wrist_position_closed_form  # noqa: E402
from ama_pin.model.robot import load_arm  # noqa: E402
from ama_pin.model.aerial import MOUNT_IN_DRONE, load_aerial_model  # noqa: E402
from ama_pin.viz.meshcat_server import MeshcatServer  # noqa: E402
from ama_pin.viz.scene import ROOT, animation_samples, build_run_scene  # noqa: E402


class RecordingWindow:
    """Stands in for meshcat's ViewerWindow: keeps every command instead of sending it."""

    def __init__(self):
        self.commands = []

    def send(self, command):
        # round-trip through msgpack like the real window, to catch unpackable data
        self.commands.append(umsgpack.unpackb(umsgpack.packb(command.lower())))


@pytest.fixture(scope="module")
def recorded(synthetic_result):
    import meshcat

    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    scene = build_run_scene(vis, synthetic_result)
    return scene, window.commands, scene.animation(30).lower()


def _objects(commands):
    return {c["path"]: c for c in commands if c["type"] == "set_object"}


def test_scene_holds_every_part(recorded, synthetic_result):
    """The tree holds every iris/arm geometry, the reference, 4 control points, the trace and
    the three singular surfaces, with the reference's branch in the names."""
    scene, commands, _ = recorded
    paths = set(_objects(commands))
    aerial = load_aerial_model()
    for geom in aerial.visual_model.geometryObjects:
        assert f"/meshcat/{ROOT}/robot/visuals/{geom.name}" in paths
    branch = synthetic_result.reference.branch
    base = f"/meshcat/{ROOT}/arm_base"
    assert f"{base}/reference_{branch}/path" in paths
    assert {f"{base}/reference_{branch}/control_points/P{i}" for i in range(4)} <= paths
    assert any(p.startswith(f"{base}/trace/{branch}_") for p in paths)
    for name in ("beta0_outer_sphere", "beta0_inner_sphere", "gamma0_cylinder"):
        assert f"{base}/singular/{name}" in paths


def test_singular_surfaces_match_closed_form_extremes(recorded):
    """Sphere radii are the min/max of |p| over θ3 (|p| depends on θ3 only); the cylinder has
    radius d3, runs along the base z axis and is transparent."""
    _, commands, _ = recorded
    objects = _objects(commands)
    base = f"/meshcat/{ROOT}/arm_base/singular"
    geom = load_arm().geometry
    q = np.zeros((20001, 3))
    q[:, 2] = np.linspace(-np.pi, np.pi, q.shape[0])
    radius = np.linalg.norm(wrist_position_closed_form(geom, q), axis=1)

    def geometry_of(name):
        return objects[f"{base}/{name}"]["object"]["geometries"][0]

    assert geometry_of("beta0_outer_sphere")["radius"] == pytest.approx(radius.max(), abs=1e-6)
    assert geometry_of("beta0_inner_sphere")["radius"] == pytest.approx(radius.min(), abs=1e-6)
    cylinder = geometry_of("gamma0_cylinder")
    assert cylinder["radiusTop"] == cylinder["radiusBottom"] == pytest.approx(geom.d3)
    transforms = {c["path"]: np.array(c["matrix"]).reshape(4, 4, order="F")
                  for c in commands if c["type"] == "set_transform"}
    axis_y_three = transforms[f"{base}/gamma0_cylinder"][:3, 1]  # three.js cylinders run along y
    np.testing.assert_allclose(axis_y_three, [0, 0, 1], atol=1e-12)
    for name in ("beta0_outer_sphere", "beta0_inner_sphere", "gamma0_cylinder"):
        material = objects[f"{base}/{name}"]["object"]["materials"][0]
        assert material["transparent"] and material["opacity"] < 0.5


def test_trace_and_reference_points_are_the_run(recorded, synthetic_result):
    """The reference line holds the reference wrist samples, the trace the actual ones."""
    scene, commands, _ = recorded
    objects = _objects(commands)

    def points(path):
        attr = objects[path]["object"]["geometries"][0]["data"]["attributes"]["position"]
        return np.frombuffer(attr["array"].data, dtype=np.float32).reshape(-1, 3)  # msgpack Ext

    ref = points(f"/meshcat/{scene.names.reference_path}")
    np.testing.assert_allclose(ref, synthetic_result.reference.wrist_m, atol=1e-6)
    trace = np.concatenate([points(f"/meshcat/{p}") for p in scene.names.trace])
    np.testing.assert_allclose(trace[[0, -1]], synthetic_result.log.wrist_true_m[[0, -1]],
                               atol=1e-6)


def _track(animation, path, prop):
    for entry in animation:
        if entry["path"] == path:
            for track in entry["clip"]["tracks"]:
                if track["name"] == "." + prop:
                    return track["keys"]
    raise KeyError(path)


def test_animation_places_wrist_like_pinocchio(recorded, synthetic_result):
    """At every animation frame the wrist geometry and the arm base frame sit where the drone
    base pose ∘ mount ∘ Pinocchio FK of the 3-DOF arm puts them."""
    scene, _, animation = recorded
    arm = load_arm()
    samples = animation_samples(scene.view, 30)
    wrist_keys = _track(animation, f"/meshcat/{scene.names.geometry('link4_0')}", "position")
    base_keys = _track(animation, f"/meshcat/{scene.names.arm_base}", "position")
    assert len(wrist_keys) == len(samples)
    data = arm.model.createData()
    for j, k in enumerate(samples):
        pose = synthetic_result.base_poses[k]
        world_base = pin.XYZQUATToSE3(pose) * MOUNT_IN_DRONE
        expected = world_base.act(wrist_position(arm, synthetic_result.log.q_true_rad[k], data))
        np.testing.assert_allclose(wrist_keys[j]["value"], expected, atol=1e-9)
        np.testing.assert_allclose(base_keys[j]["value"], world_base.translation, atol=1e-9)
        assert wrist_keys[j]["time"] == j


def test_animation_samples_cover_the_run(synthetic_result, recorded):
    """Frame j shows the last sample at or before j/fps; the last frame shows the last sample."""
    scene, _, _ = recorded
    samples = animation_samples(scene.view, 30)
    t = scene.view.t_s
    for j, k in enumerate(samples[:-1]):
        assert t[k] <= j / 30 + 1e-9 and (k == len(t) - 1 or t[k + 1] > j / 30 + 1e-9)
    assert samples[-1] == len(t) - 1


def test_server_listens_on_loopback_only_and_ends(proc):
    """The meshcat server binds only 127.0.0.1 and its process is gone after the context."""
    with MeshcatServer() as server:
        pid = server.process.pid
        sockets = proc.listening(pid)
        assert {port for _, port in sockets} >= {server.http_port_bound}
        assert all(ip == "127.0.0.1" for ip, _ in sockets), sockets
    assert not proc.alive(pid)


def test_server_dies_with_a_killed_parent(proc):
    """A server whose parent is killed with SIGKILL exits by itself within a few seconds."""
    code = ("from ama_pin.viz.meshcat_server import MeshcatServer\n"
            "import time\ns = MeshcatServer(); s.start()\n"
            "print(s.process.pid, flush=True)\ntime.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        server_pid = int(parent.stdout.readline())
        assert proc.alive(server_pid)
    finally:
        parent.kill()
        parent.wait()
    deadline = time.monotonic() + 5.0
    while proc.alive(server_pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not proc.alive(server_pid)


def _record(result):
    import meshcat

    window = RecordingWindow()
    scene = build_run_scene(meshcat.Visualizer(window=window), result)
    return scene, window.commands


def test_trace_leaving_the_branch_is_named_and_red(synthetic_result, flipping_result):
    """A stretch where the elbow flips (sign β changes: the run has β < 0, θ3 = 0 gives
    β = d4 > 0) becomes its own trace piece, named with its branch, in the off-branch colour."""
    from ama_pin.viz.scene import OFF_BRANCH_COLOR, TRACE_COLOR

    g = load_arm().geometry
    q = synthetic_result.log.q_true_rad
    assert np.all(g.d4 * np.cos(q[:, 2]) + g.a3 * np.sin(q[:, 2]) < 0)
    scene, commands = _record(flipping_result)
    names = [p.rsplit("/", 1)[1] for p in scene.names.trace]
    branch = synthetic_result.reference.branch
    assert len(names) == 3 and names[0] == f"{branch}_0" and names[2] == f"{branch}_2"
    assert not names[1].startswith(branch)
    objects = _objects(commands)
    colors = [objects[f"/meshcat/{p}"]["object"]["materials"][0]["color"]
              for p in scene.names.trace]
    assert colors == [TRACE_COLOR, OFF_BRANCH_COLOR, TRACE_COLOR]


def test_branch_halo_shows_the_current_branch(flipping_result):
    """In every animation frame exactly one branch halo is visible: the branch (from sign β,
    sign γ) of the configuration shown; it sits on the wrist centre."""
    q = flipping_result.log.q_true_rad
    scene, _ = _record(flipping_result)
    animation = scene.animation(30).lower()
    g = load_arm().geometry
    samples = animation_samples(scene.view, 30)
    beta = g.d4 * np.cos(q[samples, 2]) + g.a3 * np.sin(q[samples, 2])
    gamma = (g.a2 * np.cos(q[samples, 1]) + g.a3 * np.cos(q[samples, 1] + q[samples, 2])
             - g.d4 * np.sin(q[samples, 1] + q[samples, 2]))
    expected = [("R" if gm > 0 else "L") + ("D" if b * gm > 0 else "U")
                for b, gm in zip(beta, gamma)]
    assert len(set(expected)) == 2
    for branch in ("LU", "LD", "RU", "RD"):
        keys = _track(animation, f"/meshcat/{scene.names.branch_marker(branch)}", "visible")
        assert [key["value"] for key in keys] == [e == branch for e in expected]
    position = _track(animation, f"/meshcat/{scene.names.branch_now}", "position")
    np.testing.assert_allclose([key["value"] for key in position],
                               scene.view.wrist_m[samples], atol=1e-12)


def test_stopped_run_without_base_motion_hovers_and_ends_early(synthetic_result):
    """A run stopped after 40 steps with no base poses: the animation ends at step 39 and the
    arm base sits at the hover pose ∘ mount."""
    import dataclasses

    from ama_pin.model.aerial import DEFAULT_BASE_POSE

    log = synthetic_result.log
    short = dataclasses.replace(log, **{f.name: getattr(log, f.name)[:40]
                                        for f in dataclasses.fields(log)
                                        if isinstance(getattr(log, f.name), np.ndarray)})
    scene, _ = _record(dataclasses.replace(synthetic_result, log=short, base_poses=None))
    animation = scene.animation(30).lower()
    keys = _track(animation, f"/meshcat/{scene.names.arm_base}", "position")
    assert animation_samples(scene.view, 30)[-1] == 39
    expected = (pin.XYZQUATToSE3(DEFAULT_BASE_POSE) * MOUNT_IN_DRONE).translation
    for key in keys:
        np.testing.assert_allclose(key["value"], expected, atol=1e-12)


def test_run_without_ground_truth_or_with_nan_draws_what_it_has(synthetic_result):
    """A CAN-like run: drone pose and true wrist all NaN, and the joint angles NaN from sample
    30 on (a diverged run). The animation is built; the arm base sits at hover; from sample 30
    the wrist is held where Pinocchio's FK of sample 29 puts it; the trace has no NaN point."""
    import dataclasses

    from ama_pin.model.aerial import DEFAULT_BASE_POSE

    log = synthetic_result.log
    q = log.q_true_rad.copy()
    q[30:] = np.nan
    nan_log = dataclasses.replace(log, q_true_rad=q, wrist_true_m=np.full_like(q, np.nan))
    result = dataclasses.replace(synthetic_result, log=nan_log,
                                 base_poses=np.full((len(q), 7), np.nan))
    scene, commands = _record(result)
    animation = scene.animation(30).lower()
    hover = pin.XYZQUATToSE3(DEFAULT_BASE_POSE) * MOUNT_IN_DRONE
    for key in _track(animation, f"/meshcat/{scene.names.arm_base}", "position"):
        np.testing.assert_allclose(key["value"], hover.translation, atol=1e-12)
    arm = load_arm()
    held = hover.act(wrist_position(arm, log.q_true_rad[29]))
    samples = animation_samples(scene.view, 30)
    wrist_keys = _track(animation, f"/meshcat/{scene.names.geometry('link4_0')}", "position")
    late = [j for j, k in enumerate(samples) if k >= 30]
    assert late
    for j in late:
        np.testing.assert_allclose(wrist_keys[j]["value"], held, atol=1e-9)
    trace = [np.frombuffer(_objects(commands)[f"/meshcat/{name}"]["object"]["geometries"][0][
        "data"]["attributes"]["position"]["array"].data, dtype=np.float32).reshape(-1, 3)
        for name in scene.names.trace]
    trace = np.concatenate(trace)
    assert np.all(np.isfinite(trace)) and len(trace) >= 30
    np.testing.assert_allclose(trace[-1], wrist_position(arm, log.q_true_rad[29]), atol=1e-6)
