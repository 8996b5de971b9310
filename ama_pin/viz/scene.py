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
        rotor_discs/rotor_<i>          a translucent disc per rotor: the blur of a spinning prop
    hud/sample, hud/singular           empty nodes at (k, t [s], 0) and (β [m], γ [m], 0): the
                                       page's heads-up line reads them (time, step, β, γ)

The propellers (``robot/visuals/iris__rotor_<i>_0``) turn at the hover rate (:func:`hover_rotor_rate`),
counter-clockwise for rotors 0 and 1, clockwise for 2 and 3 (the iris's propeller meshes).
    world/reference, world/trace       the world-fixed path (grey) and the wrist's trace in the
                                       world (orange), when the run has the world truth: they
                                       stay put while the drone sways

``<BR>`` is the branch (LU / LD / RU / RD): the reference's, and for the trace the branch the
actual configuration is on (a trace stretch on another branch than the reference is drawn red).

:func:`export_run_html` writes the animated scene as one self-contained offline HTML file;
:mod:`ama_pin.viz.live` streams the same scene while a run goes on. meshcat is imported inside
the functions only (the library imports without it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ama_pin.core.io import write_text_atomic
from ama_pin.model.aerial import MOUNT_IN_DRONE, AerialModel, load_aerial_model
from ama_pin.model.kinematics import BRANCHES, beta, gamma
from ama_pin.viz.meshcat_server import MeshcatServer, with_page_script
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
GRAVITY_M_S2 = 9.81
IRIS_MOTOR_CONSTANT_N_S2 = 5.84e-6  # thrust per rotor = k·ω² (PX4's simulated iris)
IRIS_MAX_ROTOR_RATE_RAD_S = 1100.0  # the same model's maximum rotor speed
ROTOR_DISC_RADIUS_M = 0.12          # the iris's 10-inch propellers
ROTOR_DISC_COLOR = 0x555555


def hover_rotor_rate(total_mass_kg: float) -> float:
    """Rotor speed [rad/s] at which four iris rotors carry ``total_mass_kg``: 4·k·ω² = m·g, at
    most the rotors' maximum speed."""
    rate = float(np.sqrt(total_mass_kg * GRAVITY_M_S2 / (4.0 * IRIS_MOTOR_CONSTANT_N_S2)))
    return min(rate, IRIS_MAX_ROTOR_RATE_RAD_S)


@dataclass(frozen=True)
class Shown:
    """One displayed instant of a run.

    Attributes:
        k: control step; t_s: its time [s].
        base_pose: drone base pose (7,) xyz [m] + quat xyzw, or None (hover).
        q_rad: arm angles (3,) [rad]; wrist_m: wrist centre in the arm base frame (3,) [m].
        branch: the branch of ``q_rad``.
    """

    k: int
    t_s: float
    base_pose: np.ndarray | None
    q_rad: np.ndarray
    wrist_m: np.ndarray
    branch: str


@dataclass
class _Rotors:
    """The propellers of the display model, turned about their axes (on a copy of the visual
    model: the cached one is not changed)."""

    visual_model: Any
    ids: tuple[int, ...]
    placements: tuple[Any, ...]
    signs: tuple[float, ...]
    rate_rad_s: float

    @classmethod
    def of(cls, aerial: AerialModel) -> "_Rotors":
        visual = aerial.visual_model.copy()
        ids = tuple(i for i, g in enumerate(visual.geometryObjects) if "rotor" in g.name)
        placements = tuple(visual.geometryObjects[i].placement.copy() for i in ids)
        signs = tuple(-1.0 if "_cw" in visual.geometryObjects[i].meshPath else 1.0 for i in ids)
        return cls(visual, ids, placements, signs, hover_rotor_rate(pin.computeTotalMass(
            aerial.model)))

    def turn_to(self, t_s: float) -> None:
        """Place each propeller at its angle at time ``t_s`` [s]."""
        for i, placement, sign in zip(self.ids, self.placements, self.signs):
            angle = (sign * self.rate_rad_s * t_s) % (2 * np.pi)
            turn = pin.SE3(pin.utils.rotate("z", angle), np.zeros(3))
            self.visual_model.geometryObjects[i].placement = placement * turn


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
    hud_sample: str = f"{ROOT}/hud/sample"
    hud_singular: str = f"{ROOT}/hud/singular"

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
        rotors: the propellers it turns.
    """

    view: RunView
    aerial: AerialModel
    names: SceneNames
    visualizer: Any
    pin_viz: Any
    rotors: _Rotors
    _branch_visible: str | None = field(default=None, init=False, repr=False)

    def configuration(self, k: int) -> np.ndarray:
        """Display configuration of sample ``k`` (drone base pose + arm angles)."""
        base = None if self.view.base_poses is None else self.view.base_poses[k]
        return self.aerial.configuration(base, self.view.q_rad[k])

    def sample(self, k: int) -> Shown:
        """Sample ``k`` of the run as a displayed instant."""
        view = self.view
        j = _last_finite_sample(view.q_rad, k)  # a NaN configuration (diverged): hold the last
        if j is None:
            q, wrist = view.q_ref_rad[k], view.wrist_ref_m[k]
        else:
            q, wrist = view.q_rad[j], view.wrist_m[j]
        base = None if view.base_poses is None else view.base_poses[k]
        return Shown(k, float(view.t_s[k]), base, q, wrist, str(view.branch_actual[k]))

    def show_sample(self, k: int, viewer=None) -> None:
        """Place robot, arm-base frame, branch halo and heads-up nodes at sample ``k``.

        Args:
            k: sample index.
            viewer: None for the connected Visualizer, else a meshcat animation frame
                (``Animation.at_frame(...)``), whose ``set_property`` also takes the track type.
        """
        self.show(self.sample(k), viewer)

    def show(self, shown: Shown, viewer=None) -> None:
        """Place robot, arm-base frame, branch halo and heads-up nodes at ``shown`` (see
        :meth:`show_sample`); on the connected Visualizer the halos' visibility is sent only
        when the branch changes."""
        q = self.aerial.configuration(shown.base_pose, shown.q_rad)
        target = self.visualizer if viewer is None else viewer
        self.rotors.turn_to(shown.t_s)
        self.pin_viz.viewer = target
        try:
            self.pin_viz.display(q)
        finally:
            self.pin_viz.viewer = self.visualizer
        arm_base = self.aerial.frame_placements(q, [self.aerial.arm_base_frame_id])[0]
        target[self.names.arm_base].set_transform(arm_base.homogeneous)
        target[self.names.branch_now].set_transform(_translation(shown.wrist_m))
        geom = self.aerial.arm.geometry
        target[self.names.hud_singular].set_transform(_translation(
            [float(beta(geom, shown.q_rad)), float(gamma(geom, shown.q_rad)), 0.0]))
        if viewer is not None or shown.branch != self._branch_visible:
            for branch in BRANCHES:
                node = target[self.names.branch_marker(branch)]
                visible = shown.branch == branch
                if viewer is None:
                    node.set_property("visible", visible)
                else:  # an animation frame: the property's three.js track type is needed
                    node.set_property("visible", "boolean", visible)
            if viewer is None:
                self._branch_visible = shown.branch
        target[self.names.hud_sample].set_transform(_translation([shown.k, shown.t_s, 0.0]))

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


def _last_finite_sample(q_rad: np.ndarray, k: int) -> int | None:
    """The last sample ≤ ``k`` whose joint angles are all finite, or None."""
    finite = np.flatnonzero(np.all(np.isfinite(q_rad[:k + 1]), axis=1))
    return int(finite[-1]) if len(finite) else None


def _draw_path(vis, name: str, points_m: np.ndarray, color: int) -> None:
    """A polyline at ``name`` with its samples as beads at ``name``/samples (samples with a NaN
    left out)."""
    points_m = np.asarray(points_m, float)
    points_m = points_m[np.all(np.isfinite(points_m), axis=1)]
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
        if not np.any(np.all(np.isfinite(view.wrist_m[start:stop]), axis=1)):
            continue  # NaN only (a diverged run): nothing to draw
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


def _draw_rotor_discs(vis, base: str, rotors: _Rotors) -> None:
    """A translucent disc round each propeller (in the arm-base frame, which moves with the
    drone: the rotors sit at fixed places on the iris)."""
    import meshcat.geometry as mg

    material = mg.MeshLambertMaterial(color=ROTOR_DISC_COLOR, transparent=True, opacity=0.18,
                                      depthWrite=False)
    to_z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
    for j, placement in enumerate(rotors.placements):
        name = f"{base}/rotor_discs/rotor_{j}"
        vis[name].set_object(mg.Cylinder(0.004, ROTOR_DISC_RADIUS_M), material)
        vis[name].set_transform((MOUNT_IN_DRONE.inverse() * placement).homogeneous @ to_z)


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
    aerial = aerial if aerial is not None else load_aerial_model()
    view = run_view(result, aerial.arm, control_points_m)
    return build_view_scene(vis, view, aerial, np.asarray(result.reference.wrist_m, float))


def build_view_scene(vis, view: RunView, aerial: AerialModel, reference_m: np.ndarray,
                     trace: bool = True) -> RunScene:
    """Load the scene of ``view`` into the meshcat Visualizer ``vis`` (robot at sample 0).

    Args:
        vis: a connected ``meshcat.Visualizer``.
        view: the run (or, live, its start).
        aerial: the display model.
        reference_m: (M, 3) the whole reference wrist path in the arm base frame [m].
        trace: draw the view's wrist trace (False: the live viewer grows its own).
    """
    from pinocchio.visualize import MeshcatVisualizer

    rotors = _Rotors.of(aerial)
    pin_viz = MeshcatVisualizer(aerial.model, None, rotors.visual_model)
    pin_viz.initViewer(viewer=vis)
    robot = f"{ROOT}/robot"
    pin_viz.loadViewerModel(rootNodeName=robot)
    base = f"{ROOT}/arm_base"
    path, points, polygon = _draw_reference(vis, base, view, reference_m)
    names = SceneNames(robot, base, path, points, polygon,
                       _draw_trace(vis, base, view) if trace else (),
                       _draw_singular_surfaces(vis, base, aerial), _draw_branch_halos(vis, base))
    _draw_rotor_discs(vis, base, rotors)
    if view.world_ref_m is not None:   # fixed in the world: not under the moving arm base
        _draw_path(vis, f"{ROOT}/world/reference", view.world_ref_m, WORLD_REFERENCE_COLOR)
        _draw_path(vis, f"{ROOT}/world/trace", view.wrist_world_m, WORLD_TRACE_COLOR)
    scene = RunScene(view, aerial, names, vis, pin_viz, rotors)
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
        html = with_page_script(vis.static_html())
    return write_text_atomic(path, html)
