"""The offline scene in a real browser: headless Debian Chromium driven by Playwright.

Skipped with the reason when Playwright or /usr/bin/chromium is missing, unless
AMA_REQUIRE_BROWSER=1 (CI), where that is a failure. One browser for the session (conftest).
"""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.model.aerial import MOUNT_IN_DRONE, load_aerial_model
from ama_pin.model.kinematics import beta, branch_of, gamma, wrist_position
from ama_pin.model.robot import load_arm
from ama_pin.viz.scene import IRIS_MOTOR_CONSTANT_N_S2, ROOT, export_run_html

pytestmark = pytest.mark.browser

# The browser (conftest): software WebGL that renders (never --use-gl=swiftshader: blank
# canvas), no background traffic, a fresh temporary profile per launch.
FPS = 30
WRIST_GEOMETRY = "link4_0"  # the wrist sphere, centred on the wrist centre (frame link4)

NODE_JS = """(path) => {
    let node = viewer.scene_tree;
    for (const name of path) { node = node.children[name]; if (node === undefined) return null; }
    return node;
}"""
MATRIX_JS = f"""(path) => {{
    const find = {NODE_JS};
    viewer.scene.updateMatrixWorld(true);
    const node = find(path), root = find(["meshcat", "{ROOT}"]);
    if (node === null) return null;
    return {{node: Array.from(node.object.matrixWorld.elements),
             root: Array.from(root.object.matrixWorld.elements)}};
}}"""
TREE_JS = """() => {
    const names = [];
    const walk = (node, prefix) => {
        for (const [name, child] of Object.entries(node.children)) {
            names.push(prefix + "/" + name);
            walk(child, prefix + "/" + name);
        }
    };
    walk(viewer.scene_tree, "");
    return names;
}"""


@pytest.fixture(scope="module")
def run(flipping_result):
    """The synthetic run with an elbow flip (samples 80…119 on another branch)."""
    return flipping_result


@pytest.fixture(scope="module")
def exported(run, tmp_path_factory):
    """The exported HTML file of the synthetic run and how long the export took [s]."""
    path = tmp_path_factory.mktemp("html") / "run.html"
    t0 = time.perf_counter()
    export_run_html(run, path, fps=FPS)
    return path, time.perf_counter() - t0


@pytest.fixture(scope="module")
def html_page(browser, exported):
    """The exported file open from file://, every request it made, once the scene is loaded."""
    path, _ = exported
    page = browser.new_page(viewport={"width": 960, "height": 640})
    requests = []
    page.on("request", lambda request: requests.append(request.url))
    page.goto(path.as_uri())
    page.wait_for_function(f"() => window.viewer && viewer.animator.duration > 0 && "
                           f"({NODE_JS})(['meshcat', '{ROOT}', 'robot', 'visuals', "
                           f"'{WRIST_GEOMETRY}', '<object>']) !== null", timeout=120_000)
    yield page, requests
    page.close()


def _page_pose(page, path: list[str]) -> np.ndarray:
    """4×4 placement of a scene node in the scene root frame (= Pinocchio's world)."""
    m = page.evaluate(MATRIX_JS, path)
    assert m is not None, f"no node {'/'.join(path)}"
    node = np.array(m["node"]).reshape(4, 4, order="F")
    root = np.array(m["root"]).reshape(4, 4, order="F")
    return np.linalg.solve(root, node)


def _expected_wrist(result, k: int) -> np.ndarray:
    """Wrist centre in the world: base pose ∘ mount ∘ Pinocchio FK of the 3-DOF arm."""
    base = (pin.XYZQUATToSE3(result.base_poses[k]) if result.base_poses is not None
            else pin.SE3.Identity())
    return (base * MOUNT_IN_DRONE).act(wrist_position(load_arm(), result.log.q_true_rad[k]))


def _wrist_path():
    return ["meshcat", ROOT, "robot", "visuals", WRIST_GEOMETRY]


def test_html_is_self_contained_and_offline(html_page, exported):
    """Opened from file://, the page loads nothing but itself (no http/https fetch)."""
    page, requests = html_page
    path, export_s = exported
    assert requests and requests[0] == path.as_uri()
    remote = [url for url in requests if not url.startswith(("file:", "data:", "blob:"))]
    assert remote == []
    print(f"HTML {path.stat().st_size / 1e6:.2f} MB, export {export_s:.2f} s")


def _assert_scene_parts(names: set[str], branch: str) -> None:
    robot = f"/meshcat/{ROOT}/robot/visuals"
    for geometry in ("base_link_0", "link2_0", "link3_0", WRIST_GEOMETRY, "iris__base_link_0"):
        assert f"{robot}/{geometry}/<object>" in names
    base = f"/meshcat/{ROOT}/arm_base"
    assert f"{base}/reference_{branch}/path/<object>" in names
    assert f"{base}/reference_{branch}/control_points/P3/<object>" in names
    assert any(n.startswith(f"{base}/trace/{branch}_") and n.endswith("<object>") for n in names)
    for surface in ("beta0_outer_sphere", "beta0_inner_sphere", "gamma0_cylinder"):
        assert f"{base}/singular/{surface}/<object>" in names


def test_scene_holds_arm_reference_trace_and_singular_surfaces(html_page, run):
    """The page's scene tree holds the arm links, the drone, the reference with its branch in the
    name, the control points, the trace and the three singular surfaces."""
    page, _ = html_page
    _assert_scene_parts(set(page.evaluate(TREE_JS)), run.reference.branch)


def _sample_of_frame(result, frame: int) -> int:
    """Frame j shows the last sample at or before t = j / fps."""
    return int(np.searchsorted(result.log.t_s, frame / FPS + 1e-9, side="right")) - 1


@pytest.mark.parametrize("frame", [0, 17, 45])
def test_link_position_in_page_equals_pinocchio(html_page, run, frame):
    """Seeking the animator to frame j puts the wrist and upper-arm link where Pinocchio does."""
    page, _ = html_page
    page.evaluate(f"() => {{ viewer.animator.pause(); viewer.animator.seek({frame} / {FPS}); }}")
    k = _sample_of_frame(run, frame)
    np.testing.assert_allclose(_page_pose(page, _wrist_path())[:3, 3],
                               _expected_wrist(run, k), atol=1e-5)
    # the upper-arm tube's full placement: world ∘ mount ∘ frame link2 ∘ its URDF visual origin
    arm = load_arm()
    data = arm.model.createData()
    pin.framesForwardKinematics(arm.model, data, run.log.q_true_rad[k])
    base = pin.XYZQUATToSE3(run.base_poses[k]) * MOUNT_IN_DRONE
    visual = pin.SE3(pin.rpy.rpyToMatrix(0, np.pi / 2, 0), np.array([0.2159, 0, 0]))
    expected = (base * data.oMf[arm.model.getFrameId("link2")] * visual).homogeneous
    np.testing.assert_allclose(_page_pose(page, ["meshcat", ROOT, "robot", "visuals", "link2_0"]),
                               expected, atol=1e-5)


@pytest.mark.parametrize("frame", [20, 30])  # before / inside the elbow flip
def test_branch_halo_in_page_is_the_current_branch(html_page, run, frame):
    """After seeking, exactly the halo of the shown configuration's branch is visible."""
    page, _ = html_page
    page.evaluate(f"() => {{ viewer.animator.pause(); viewer.animator.seek({frame} / {FPS}); }}")
    visible = page.evaluate(f"""() => {{
        const find = {NODE_JS};
        const group = find(["meshcat", "{ROOT}", "arm_base", "branch_now"]);
        return Object.fromEntries(Object.entries(group.children).map(
            ([name, node]) => [name, node.object.visible]));
    }}""")
    k = _sample_of_frame(run, frame)
    shown = str(branch_of(load_arm().geometry, run.log.q_true_rad[k]))
    assert visible == {b: b == shown for b in ("LU", "LD", "RU", "RD")}
    assert (shown == run.reference.branch) == (frame == 20)


def test_animation_plays_to_its_end(html_page, run):
    """Played from the start, the animation stops by itself at its duration with the wrist at
    the run's last sample."""
    page, _ = html_page
    duration = page.evaluate("() => viewer.animator.duration")
    assert duration == pytest.approx(run.log.t_s[-1], abs=1.0 / FPS)
    page.evaluate("() => { viewer.animator.reset(); viewer.animator.play(); }")
    page.wait_for_function("() => !viewer.animator.playing", timeout=(duration + 120) * 1000)
    assert page.evaluate("() => viewer.animator.time") >= duration - 1.0 / FPS
    np.testing.assert_allclose(_page_pose(page, _wrist_path())[:3, 3],
                               _expected_wrist(run, -1), atol=1e-5)


def _pixel_std(png: bytes) -> float:
    from PIL import Image

    return float(np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float).std())


def test_screenshot_is_not_blank(html_page):
    """The rendered canvas is not one flat colour (WebGL drew the scene)."""
    page, _ = html_page
    canvas = page.locator("canvas").first
    assert _pixel_std(canvas.screenshot()) > 10.0


def test_iris_mesh_is_rendered_from_example_robot_data(html_page):
    """The drone body in the page is example-robot-data's iris.stl: as many vertices as 3 × the
    STL's triangle count; the four propellers (Collada) loaded as meshes too."""
    import struct

    from ama_pin.model.aerial import iris_package_dir

    page, _ = html_page
    stl = iris_package_dir() / "example-robot-data/robots/iris_description/meshes/iris.stl"
    triangles = struct.unpack("<I", stl.read_bytes()[80:84])[0]
    counts = page.evaluate(f"""() => {{
        const find = {NODE_JS};
        const vertices = (path) => {{
            let n = 0;
            find(path).object.traverse((o) => {{
                if (o.isMesh) n += o.geometry.attributes.position.count; }});
            return n;
        }};
        const robot = ["meshcat", "{ROOT}", "robot", "visuals"];
        return [vertices(robot.concat(["iris__base_link_0", "<object>"]))].concat(
            [0, 1, 2, 3].map((i) => vertices(robot.concat([`iris__rotor_${{i}}_0`, "<object>"]))));
    }}""")
    assert counts[0] == 3 * triangles
    assert all(c > 100 for c in counts[1:]), counts


@pytest.mark.parametrize("frame", [12, 40])
def test_heads_up_line_shows_time_branch_beta_gamma(html_page, run, frame):
    """After a seek, the heads-up line shows the sample's time, its branch (and the
    reference's), and β, γ equal to their closed forms d4·c3 + a3·s3 and a2·c2 + a3·c23 − d4·s23
    of the sample's angles."""
    page, _ = html_page
    page.evaluate(f"() => {{ viewer.animator.pause(); viewer.animator.seek({frame} / {FPS}); }}")
    page.wait_for_timeout(100)  # the line updates on the next animation frame
    hud = page.evaluate("() => window.amaHud")
    k = _sample_of_frame(run, frame)
    q = run.log.q_true_rad[k]
    geom = load_arm().geometry
    a2, a3, d4 = geom.a2, geom.a3, geom.d4
    assert hud["beta_m"] == pytest.approx(d4 * np.cos(q[2]) + a3 * np.sin(q[2]), abs=1e-6)
    assert hud["gamma_m"] == pytest.approx(a2 * np.cos(q[1]) + a3 * np.cos(q[1] + q[2])
                                           - d4 * np.sin(q[1] + q[2]), abs=1e-6)
    assert hud["branch"] == str(branch_of(geom, q))
    assert hud["reference_branch"] == run.reference.branch
    assert hud["t_s"] == pytest.approx(run.log.t_s[k], abs=1e-5) and hud["k"] == k
    text = page.locator("#ama-hud").text_content()
    assert f"branch {hud['branch']}" in text and "β =" in text and "γ =" in text


def test_rotors_turn_at_the_hover_rate(html_page, run):
    """Each propeller in the page is turned about its axis by ω·t (t: the shown sample's time)
    relative to the iris body, ω = √(m g / (4 k)) of the display model's mass (ccw for rotors
    0, 1; cw for 2, 3)."""
    page, _ = html_page
    omega = np.sqrt(pin.computeTotalMass(load_aerial_model().model) * 9.81
                    / (4 * IRIS_MOTOR_CONSTANT_N_S2))
    omega = min(omega, 1100.0)
    visuals = ["meshcat", ROOT, "robot", "visuals"]
    for frame in (7, 23):
        page.evaluate(f"() => {{ viewer.animator.pause(); "
                      f"viewer.animator.seek({frame} / {FPS}); }}")
        body = _page_pose(page, visuals + ["iris__base_link_0"])
        for i, sign in enumerate((1, 1, -1, -1)):
            rotor = _page_pose(page, visuals + [f"iris__rotor_{i}_0"])
            relative = np.linalg.solve(body, rotor)[:3, :3]
            t_s = run.log.t_s[_sample_of_frame(run, frame)]
            expected = pin.utils.rotate("z", sign * omega * t_s)
            np.testing.assert_allclose(relative, expected, atol=2e-5)
