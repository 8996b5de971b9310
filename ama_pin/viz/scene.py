"""The meshcat scene of a run: drone + arm, reference, wrist trace, singular surfaces.

Scene tree (meshcat paths, all under ``/meshcat/ama``)::

    robot/visuals/<geometry>           iris and arm, placed by Pinocchio's MeshcatVisualizer
    arm_base/                          the arm base frame (moves with the drone)
        reference_<BR>/path            the Bézier reference of the wrist centre (line, and
                                       its samples as points at .../path/samples)
        reference_<BR>/control_points/P<i>, .../polygon   its control points (spheres + polygon)
        trace/<BR>_<j>                 the actual wrist trace, one line per stretch on one branch
        singular/beta0_outer_sphere    β = 0, |p| = reach max (transparent)
        singular/beta0_inner_sphere    β = 0, |p| = reach min (transparent)
        singular/gamma0_cylinder       γ = 0, ρ = d3 around the base axis (transparent)
        branch_now/<LU|LD|RU|RD>       a halo round the wrist per branch; only the branch the arm
                                       is on at the current time is visible
    world/reference, world/trace       the world-fixed path (grey) and the wrist's trace in the
                                       world (orange), when the run has the world truth: they
                                       stay put while the drone sways

``<BR>`` is the branch (LU / LD / RU / RD): the reference's, and for the trace the branch the
actual configuration is on (a trace stretch on another branch than the reference is drawn red).

:func:`export_run_html` writes the animated scene as one self-contained offline HTML file;
:func:`play_live` serves it on 127.0.0.1 and plays the run in real time. meshcat is imported
inside the functions only (the library imports without it).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ama_pin.core.io import write_text_atomic
from ama_pin.model.aerial import AerialModel, load_aerial_model
from ama_pin.model.kinematics import BRANCHES
from ama_pin.viz.meshcat_server import MeshcatServer
from ama_pin.viz.run_view import RunView, run_view

ROOT = "ama"
ANIMATION_FPS = 30
REFERENCE_COLOR = 0x1F77B4   # blue
TRACE_COLOR = 0xFF7F0E       # orange
OFF_BRANCH_COLOR = 0xD62728  # red: the trace left the reference's branch
WORLD_REFERENCE_COLOR = 0x7F7F7F  # grey: the world-fixed path (does not move with the drone)
WORLD_TRACE_COLOR = 0xFF7F0E      # orange: the wrist's trace in the world
CONTROL_POINT_COLOR = 0x2CA02C
SINGULAR_COLOR = {"beta0_outer_sphere": (0x9467BD, 0.08), "beta0_inner_sphere": (0x17BECF, 0.35),
                  "gamma0_cylinder": (0xE377C2, 0.25)}
BRANCH_COLOR = {"LU": 0x1F77B4, "LD": 0x17BECF, "RU": 0xFF7F0E, "RD": 0xD62728}
BRANCH_HALO_RADIUS_M = 0.045
CONTROL_POINT_RADIUS_M = 0.015
BEAD_SIZE_M = 0.006
CAMERA_OFFSET_M = (1.05, -1.3, 0.4)  # camera position relative to its target, world axes [m]


@dataclass(frozen=True)
class SceneNames:
    """The meshcat paths of the scene's parts (relative to the Visualizer root ``/meshcat``)."""

    robot: str
    arm_base: str
    reference_path: str
    control_points: tuple[str, ...]
    control_polygon: str | None
    trace: tuple[str, ...]
    singular: tuple[str, ...]
    branch_now: str

    def branch_marker(self, branch: str) -> str:
        """Path of the halo shown round the wrist while the arm is on ``branch``."""
        return f"{self.branch_now}/{branch}"

    def geometry(self, name: str) -> str:
        """Path of a Pinocchio geometry object (e.g. ``"link4_0"``)."""
        return f"{self.robot}/visuals/{name}"


@dataclass
class RunScene:
    """A run's scene loaded into a meshcat Visualizer (see the module docstring for the tree).

    Attributes:
        view: the run.
        aerial: the display model.
        names: paths of the scene's parts.
        visualizer: the ``meshcat.Visualizer``.
        pin_viz: Pinocchio's ``MeshcatVisualizer`` placing the robot's geometry.
    """

    view: RunView
    aerial: AerialModel
    names: SceneNames
    visualizer: Any
    pin_viz: Any

    def configuration(self, k: int) -> np.ndarray:
        """Display configuration of sample ``k`` (drone base pose + arm angles)."""
        base = None if self.view.base_poses is None else self.view.base_poses[k]
        return self.aerial.configuration(base, self.view.q_rad[k])

    def show_sample(self, k: int, viewer=None) -> None:
        """Place robot, arm-base frame and branch halo at sample ``k``.

        Args:
            k: sample index.
            viewer: None for the connected Visualizer, else a meshcat animation frame
                (``Animation.at_frame(...)``), whose ``set_property`` also takes the track type.
        """
        q = self.configuration(k)
        target = self.visualizer if viewer is None else viewer
        self.pin_viz.viewer = target
        try:
            self.pin_viz.display(q)
        finally:
            self.pin_viz.viewer = self.visualizer
        arm_base = self.aerial.frame_placements(q, [self.aerial.arm_base_frame_id])[0]
        target[self.names.arm_base].set_transform(arm_base.homogeneous)
        target[self.names.branch_now].set_transform(_translation(self.view.wrist_m[k]))
        for branch in BRANCHES:
            node = target[self.names.branch_marker(branch)]
            visible = bool(self.view.branch_actual[k] == branch)
            if viewer is None:
                node.set_property("visible", visible)
            else:  # an animation frame: the property's three.js track type is needed
                node.set_property("visible", "boolean", visible)

    def animation(self, fps: int = ANIMATION_FPS):
        """A ``meshcat.animation.Animation`` of the run: frame j shows sample
        ``view.sample_at(j / fps)``."""
        from meshcat.animation import Animation

        anim = Animation(default_framerate=fps)
        for j, k in enumerate(animation_samples(self.view, fps)):
            with anim.at_frame(self.visualizer, j) as frame:
                self.show_sample(int(k), frame)
        return anim


def animation_samples(view: RunView, fps: int = ANIMATION_FPS) -> np.ndarray:
    """Sample index shown at each animation frame j (time j / fps [s]), to the run's last sample."""
    duration = float(view.t_s[-1] - view.t_s[0])
    n_frames = int(np.floor(duration * fps + 1e-9)) + 1
    samples = [view.sample_at(view.t_s[0] + j / fps) for j in range(n_frames)]
    if samples[-1] != len(view) - 1:
        samples.append(len(view) - 1)
    return np.asarray(samples, dtype=int)


def _line(points_m: np.ndarray, color: int):
    import meshcat.geometry as mg

    geometry = mg.PointsGeometry(np.ascontiguousarray(points_m.T, dtype=np.float32))
    return mg.Line(geometry, mg.LineBasicMaterial(color=color, linewidth=2))


def _beads(points_m: np.ndarray, color: int):
    """The samples as round-ish points of :data:`BEAD_SIZE_M` (WebGL lines are 1 px wide)."""
    import meshcat.geometry as mg

    rgb = np.array([(color >> 16) & 0xFF, (color >> 8) & 0xFF, color & 0xFF], np.float32) / 255
    colors = np.repeat(rgb[:, None], len(points_m), axis=1)  # meshcat's points use vertex colours
    geometry = mg.PointsGeometry(np.ascontiguousarray(points_m.T, dtype=np.float32), colors)
    return mg.Points(geometry, mg.PointsMaterial(size=BEAD_SIZE_M))


def _draw_path(vis, name: str, points_m: np.ndarray, color: int) -> None:
    """A polyline at ``name`` with its samples as beads at ``name``/samples."""
    vis[name].set_object(_line(points_m, color))
    vis[f"{name}/samples"].set_object(_beads(points_m, color))


def _branch_runs(labels: np.ndarray) -> list[tuple[str, int, int]]:
    """Contiguous stretches (label, start, stop) of equal branch labels."""
    runs, start = [], 0
    for k in range(1, len(labels) + 1):
        if k == len(labels) or labels[k] != labels[start]:
            runs.append((str(labels[start]), start, k))
            start = k
    return runs


def _draw_reference(vis, base: str, view: RunView, reference_m: np.ndarray):
    import meshcat.geometry as mg

    group = f"{base}/reference_{view.branch}"
    _draw_path(vis, f"{group}/path", reference_m, REFERENCE_COLOR)
    points, polygon = [], None
    if view.control_points_m is not None:
        material = mg.MeshLambertMaterial(color=CONTROL_POINT_COLOR)
        for i, p in enumerate(view.control_points_m):
            name = f"{group}/control_points/P{i}"
            vis[name].set_object(mg.Sphere(CONTROL_POINT_RADIUS_M), material)
            vis[name].set_transform(_translation(p))
            points.append(name)
        polygon = f"{group}/control_points/polygon"
        vis[polygon].set_object(_line(view.control_points_m, CONTROL_POINT_COLOR))
    return f"{group}/path", tuple(points), polygon


def _draw_trace(vis, base: str, view: RunView) -> tuple[str, ...]:
    names = []
    for j, (label, start, stop) in enumerate(_branch_runs(view.branch_actual)):
        stop = min(stop + 1, len(view))  # join the stretches
        color = TRACE_COLOR if label == view.branch else OFF_BRANCH_COLOR
        name = f"{base}/trace/{label}_{j}"
        _draw_path(vis, name, view.wrist_m[start:stop], color)
        names.append(name)
    return tuple(names)


def _draw_singular_surfaces(vis, base: str, aerial: AerialModel) -> tuple[str, ...]:
    import meshcat.geometry as mg

    geom = aerial.arm.geometry
    inner_m, outer_m = geom.radius_at_beta_zero()
    shapes = {"beta0_outer_sphere": (mg.Sphere(outer_m), np.eye(4)),
              "beta0_inner_sphere": (mg.Sphere(inner_m), np.eye(4)),
              # three.js cylinders run along y: turn the axis onto the base z axis
              "gamma0_cylinder": (mg.Cylinder(2.0 * outer_m, geom.d3),
                                  np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0],
                                            [0, 0, 0, 1]]))}
    names = []
    for key, (shape, transform) in shapes.items():
        color, opacity = SINGULAR_COLOR[key]
        material = mg.MeshPhongMaterial(color=color, transparent=True, opacity=opacity,
                                        depthWrite=False)  # see-through each other
        name = f"{base}/singular/{key}"
        vis[name].set_object(shape, material)
        vis[name].set_transform(transform)
        names.append(name)
    return tuple(names)


def _draw_branch_halos(vis, base: str) -> str:
    """A translucent halo round the wrist per branch; only the current branch's is visible."""
    import meshcat.geometry as mg

    group = f"{base}/branch_now"
    for branch in BRANCHES:
        material = mg.MeshLambertMaterial(color=BRANCH_COLOR[branch], transparent=True,
                                          opacity=0.45, depthWrite=False)
        vis[f"{group}/{branch}"].set_object(mg.Sphere(BRANCH_HALO_RADIUS_M), material)
    return group


def _translation(p) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:3, 3] = p
    return matrix


def _set_view(vis, target_m: np.ndarray) -> None:
    """Centre the view on ``target_m`` (world [m]) and place the camera.

    The viewer's orbit controls always look at the page origin and meshcat 0.3.2 has no camera
    target (Pinocchio's camera helpers raise), so the scene root, the ground grid and the axes
    are shifted by −target instead: page coordinates = world coordinates − target.
    """
    shift = _translation(-np.asarray(target_m, float))
    for node in (ROOT, "/Grid", "/Axes"):
        vis[node].set_transform(shift)
    dx, dy, dz = CAMERA_OFFSET_M
    # the camera sits in "/Cameras/default/rotated" (RotX 90°): world (x, y, z) = local (x, −z, y)
    vis["/Cameras/default/rotated/<object>"].set_property("position", [dx, dz, -dy])


def build_run_scene(vis, result: Any, aerial: AerialModel | None = None,
                    control_points_m=None) -> RunScene:
    """Load the scene of ``result`` into the meshcat Visualizer ``vis`` (robot at sample 0).

    Args:
        vis: a connected ``meshcat.Visualizer``.
        result: a run result (see :mod:`ama_pin.viz.run_view`).
        aerial: the display model (default: the default arm under the iris).
        control_points_m: (K, 3) Bézier control points [m] (default: from the scenario).
    """
    from pinocchio.visualize import MeshcatVisualizer

    aerial = aerial if aerial is not None else load_aerial_model()
    view = run_view(result, aerial.arm, control_points_m)
    pin_viz = MeshcatVisualizer(aerial.model, None, aerial.visual_model)
    pin_viz.initViewer(viewer=vis)
    robot = f"{ROOT}/robot"
    pin_viz.loadViewerModel(rootNodeName=robot)
    base = f"{ROOT}/arm_base"
    reference_m = np.asarray(result.reference.wrist_m, float)
    path, points, polygon = _draw_reference(vis, base, view, reference_m)
    names = SceneNames(robot, base, path, points, polygon, _draw_trace(vis, base, view),
                       _draw_singular_surfaces(vis, base, aerial), _draw_branch_halos(vis, base))
    if view.world_ref_m is not None:   # fixed in the world: not under the moving arm base
        _draw_path(vis, f"{ROOT}/world/reference", view.world_ref_m, WORLD_REFERENCE_COLOR)
        _draw_path(vis, f"{ROOT}/world/trace", view.wrist_world_m, WORLD_TRACE_COLOR)
    scene = RunScene(view, aerial, names, vis, pin_viz)
    scene.show_sample(0)
    q0 = scene.configuration(0)
    arm_base = aerial.frame_placements(q0, [aerial.arm_base_frame_id])[0]
    # look between the arm base and the middle of the path
    _set_view(vis, arm_base.act(0.5 * np.mean(reference_m, axis=0)))
    return scene


def export_run_html(result: Any, path: str | Path, fps: int = ANIMATION_FPS,
                    control_points_m=None) -> Path:
    """Write the animated scene of a run as one self-contained offline HTML file (atomically).

    The file holds meshcat's viewer, every mesh and the animation (meshcat's static export);
    it loads nothing over the network. Open it from disk in any WebGL browser.

    Args:
        result: a run result (see :mod:`ama_pin.viz.run_view`).
        path: the HTML file to write.
        fps: animation frame rate [1/s]; frame j shows the sample at t = j / fps.
        control_points_m: (K, 3) Bézier control points [m] (default: from the scenario).

    Returns:
        The path written.
    """

    with MeshcatServer() as server:
        vis = server.visualizer
        scene = build_run_scene(vis, result, control_points_m=control_points_m)
        vis.set_animation(scene.animation(fps), play=True, repetitions=1)
        html = vis.static_html()
    return write_text_atomic(path, html)


def _hold(hold_s: float | None, played_s: float, say: Callable[[str], None]) -> None:
    """Keep the viewer open after the play; Ctrl-C here just closes it."""
    try:
        if hold_s is None and sys.stdin is not None and sys.stdin.isatty():
            say(f"run played ({played_s:.1f} s); press Enter or Ctrl-C to close the viewer")
            input()
        elif hold_s:
            say(f"run played ({played_s:.1f} s); viewer stays open {hold_s:.0f} s (Ctrl-C ends)")
            time.sleep(hold_s)
    except (KeyboardInterrupt, EOFError):
        say("viewer closed")


def play_live(result: Any, *, realtime: bool = True, wait_for_browser_s: float | None = 60.0,
              hold_s: float | None = None, http_port: int | None = None, fps: int = ANIMATION_FPS,
              control_points_m=None, out: Callable[[str], None] | None = None) -> dict:
    """Serve the run's scene on 127.0.0.1 and play it in real time; stop the server on return.

    Prints the viewer URL, waits for a browser to connect, streams the run at ``fps`` frames per
    second of run time, then loads the animation (paused, for replay from the viewer's controls)
    and keeps the viewer open ``hold_s`` seconds. The server process is ended on every exit
    path (normal end, exception, Ctrl-C), and dies by itself if this process is killed.

    Args:
        result: a run result (see :mod:`ama_pin.viz.run_view`).
        realtime: pace the frames by the run's clock (False: as fast as possible).
        wait_for_browser_s: how long to wait for a browser before playing anyway [s]
            (None: forever).
        hold_s: how long to keep the viewer open after the end of the run [s]; None: until
            Enter or Ctrl-C when stdin is a terminal, else not at all.
        http_port: port of the viewer page (None: the first free one from 7000).
        fps: frames per second of run time [1/s].
        control_points_m: (K, 3) Bézier control points [m] (default: from the scenario).
        out: where messages go (default: print to stderr).

    Returns:
        ``{"url", "server_pid", "browser_connected", "frames", "played_s"}`` (played_s: wall
        time of the play [s]).
    """

    say = out if out is not None else (lambda text: print(text, file=sys.stderr, flush=True))
    with MeshcatServer(http_port=http_port) as server:
        say(f"meshcat viewer (local only): {server.web_url}")
        scene = build_run_scene(server.visualizer, result, control_points_m=control_points_m)
        connected = server.wait_for_browser(wait_for_browser_s)
        if not connected:
            say(f"no browser connected within {wait_for_browser_s} s; playing anyway")
        samples = animation_samples(scene.view, fps)
        t0 = time.monotonic()
        for j, k in enumerate(samples):
            if realtime:
                time.sleep(max(0.0, t0 + j / fps - time.monotonic()))
            scene.show_sample(int(k))
        played_s = time.monotonic() - t0
        scene.visualizer.set_animation(scene.animation(fps), play=False, repetitions=1)
        scene.show_sample(int(samples[-1]))  # loading the animation rewound the robot
        _hold(hold_s, played_s, say)
        return {"url": server.web_url, "server_pid": server.process.pid,
                "browser_connected": connected, "frames": len(samples), "played_s": played_s}
