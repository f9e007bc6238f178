"""Meshcat view of any Pinocchio robot: live, with a server on 127.0.0.1, and as a self-contained replay page.

Usage::

    robot = load_example_robot("talos")                       # wbc_twmm.tasks.robots: model + visual_model + q0
    with RobotView(robot.model, robot.visual_model, markers=("com",), q0=robot.q0) as view:   # see view.url
        view.maybe_display(t, q, markers={"com": com_position})                 # ~30 frames per simulated second
    save_replay_page("out/x/replay.html", robot.model, robot.visual_model, t_log, q_log, markers={"com": com_log})

The robot is drawn by Pinocchio's own ``pinocchio.visualize.MeshcatVisualizer`` from the visual geometry model
(meshes and primitives of the URDF). Markers are small spheres at world positions [m] (e.g. the centre of mass or a
target), one colour each. The live server is the two-wheel viewer's loopback-bound Meshcat server process
(:mod:`wbc_twmm.viewer`: web and ZeroMQ on 127.0.0.1 only, its own process group, stopped on close, at exit, on
SIGTERM, and by itself when orphaned). The replay page is built without any server, in memory, and plays offline.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from pinocchio.visualize import MeshcatVisualizer

from .logs import atomic_write_text
from .viewer import DEFAULT_FPS, _animated_page, _LoopbackView, _OfflineWindow, frame_indices

__all__ = ["MARKER_COLORS", "RobotView", "replay_page", "save_replay_page"]

MARKER_COLORS = ((0.1, 0.75, 0.2, 1.0), (0.85, 0.1, 0.85, 0.6), (0.1, 0.4, 0.9, 0.8), (0.95, 0.55, 0.05, 0.8))
"""RGBA colours of the markers, in the order they are named (then repeated)."""

MARKER_RADIUS = 0.025
"""Radius of a marker sphere [m]."""

_SCENE_NODE = "scene"  # robot and markers, shifted so that the robot's first pose is centred on the origin
_ROBOT_NODE = f"{_SCENE_NODE}/robot"
_MARKER_NODE = f"{_SCENE_NODE}/markers"
_FLOOR_SIZE = 4.0  # [m], a square around the robot, its top face at z = 0
_FLOOR_THICKNESS = 0.01  # [m]
_CAMERA_OFFSET = np.array([0.35, -1.0, 0.3])
"""Camera position relative to the view centre, per unit of viewing distance (from the front-left, -y, above)."""


class _Scene:
    """The robot (Pinocchio's Meshcat visualizer) and the marker spheres, drawn into one meshcat.Visualizer."""

    def __init__(self, model: pin.Model, visual_model: pin.GeometryModel, markers: Sequence[str]) -> None:
        if not isinstance(model, pin.Model):
            raise TypeError(f"model must be a pinocchio.Model, got {type(model).__name__}")
        if not isinstance(visual_model, pin.GeometryModel):
            raise TypeError(f"visual_model must be a pinocchio.GeometryModel, got {type(visual_model).__name__}")
        markers = (markers,) if isinstance(markers, str) else tuple(markers)
        if len(set(markers)) != len(markers) or not all(isinstance(m, str) and m for m in markers):
            raise ValueError(f"markers must be distinct non-empty names, got {markers!r}")
        self.model = model
        self.nq = model.nq
        self.markers = markers
        self._viz = MeshcatVisualizer(model, None, visual_model)

    def load(self, vis: meshcat.Visualizer, q: np.ndarray) -> None:
        """Create the robot and the markers, and aim the camera at the robot in configuration ``q``.

        Meshcat 0.3.2 always aims at the world origin, so the scene is shifted instead (as in
        :mod:`wbc_twmm.viewer`): the centre of the joints' bounding box at ``q`` goes to the origin.
        """
        viz = self._viz
        viz.initViewer(viewer=vis)
        viz.loadViewerModel(rootNodeName=_ROBOT_NODE)
        data = self.model.createData()
        pin.forwardKinematics(self.model, data, q)
        points = np.array([data.oMi[i].translation for i in range(self.model.njoints)])
        lo, hi = points.min(axis=0), points.max(axis=0)
        centre = 0.5 * (lo + hi)
        size = max(float(np.max(hi - lo)), 0.5)  # [m]
        shift = np.eye(4)
        shift[:3, 3] = -centre
        vis[_SCENE_NODE].set_transform(shift)
        # Meshcat's grid and axes stay at the world origin (now the view centre): a floor at z = 0 instead.
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        floor = np.eye(4)
        floor[:3, 3] = [centre[0], centre[1], -0.5 * _FLOOR_THICKNESS]
        vis[f"{_SCENE_NODE}/floor"].set_object(
            mg.Box([_FLOOR_SIZE, _FLOOR_SIZE, _FLOOR_THICKNESS]), mg.MeshLambertMaterial(color=0xC8C8C0)
        )
        vis[f"{_SCENE_NODE}/floor"].set_transform(floor)
        # 75° vertical field of view: the robot fills about half the picture's height.
        distance = size / (0.5 * 2.0 * math.tan(math.radians(37.5)))
        x, y, z = _CAMERA_OFFSET * distance
        # The default camera hangs under /Cameras/default/rotated, rotated +90° about x: world (x, y, z) is (x, z, -y).
        vis["/Cameras/default/rotated/<object>"].set_property("position", [float(x), float(z), float(-y)])
        for k, name in enumerate(self.markers):
            rgba = MARKER_COLORS[k % len(MARKER_COLORS)]
            color = int(255 * rgba[0]) << 16 | int(255 * rgba[1]) << 8 | int(255 * rgba[2])
            material = mg.MeshLambertMaterial(color=color, opacity=rgba[3], transparent=rgba[3] < 1.0)
            vis[f"{_MARKER_NODE}/{name}"].set_object(mg.Sphere(MARKER_RADIUS), material)
            vis[f"{_MARKER_NODE}/{name}"].set_property("visible", False)

    def check(self, q: Any, markers: Mapping[str, Any] | None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be a finite array of shape ({self.nq},), got shape {q.shape}")
        points = {}
        for name, value in (markers or {}).items():
            if name not in self.markers:
                raise ValueError(f"markers: unknown marker {name!r} (declared: {list(self.markers)})")
            p = np.asarray(value, dtype=float)
            if p.shape != (3,) or not np.all(np.isfinite(p)):
                raise ValueError(f"markers[{name!r}] must be a finite world position of shape (3,) [m], got {value!r}")
            points[name] = p
        return q, points

    def draw(self, target: Any, q: np.ndarray, points: Mapping[str, np.ndarray]) -> None:
        """Place the robot at ``q`` and the markers, in ``target`` (a visualizer or an animation frame)."""
        viz = self._viz
        viewer = viz.viewer
        viz.viewer = target  # Pinocchio's placement code (mesh scales included) writes into the target
        try:
            viz.display(q)
        finally:
            viz.viewer = viewer
        for name, p in points.items():
            T = np.eye(4)
            T[:3, 3] = p
            target[f"{_MARKER_NODE}/{name}"].set_transform(T)


def replay_page(
    model: pin.Model,
    visual_model: pin.GeometryModel,
    t: Any,
    q: Any,
    *,
    markers: Mapping[str, Any] | None = None,
    fps: float = DEFAULT_FPS,
) -> str:
    """A self-contained HTML page (Meshcat, plays offline, fetches nothing) that animates a run of any robot.

    Args:
        model: the Pinocchio model.
        visual_model: its visual geometry (e.g. ``load_example_robot(name).visual_model``).
        t: (N,) sample times [s], non-decreasing.
        q: (N, nq) configurations.
        markers: name → (N, 3) world positions [m] drawn as spheres (e.g. the centre of mass and its target).
        fps: at most this many frames per second of run time are kept (samples are not interpolated).

    Returns:
        The HTML document.

    Raises:
        ValueError: naming the field, for mismatched shapes or non-finite values.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError("t must be a non-empty, finite, non-decreasing 1-D array [s]")
    if q.shape != (t.size, model.nq):
        raise ValueError(f"q must have shape ({t.size}, {model.nq}), got {q.shape}")
    tracks = {name: np.asarray(value, dtype=float) for name, value in (markers or {}).items()}
    for name, value in tracks.items():
        if value.shape != (t.size, 3):
            raise ValueError(f"markers[{name!r}] must have shape ({t.size}, 3), got {value.shape}")
    scene = _Scene(model, visual_model, tuple(tracks))
    vis = meshcat.Visualizer(window=_OfflineWindow())
    scene.load(vis, q[0])

    def sample(i: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        return scene.check(q[i], {name: value[i] for name, value in tracks.items()})

    scene.draw(vis, *sample(0))  # the pose before playing (and the meshes' scales, which animations keep)
    for name in tracks:
        vis[f"{_MARKER_NODE}/{name}"].set_property("visible", True)
    return _animated_page(vis, vis, t, frame_indices(t, fps), fps, lambda frame, i: scene.draw(frame, *sample(i)))


def save_replay_page(
    path: str | Path, model: pin.Model, visual_model: pin.GeometryModel, t: Any, q: Any, **kwargs: Any
) -> Path:
    """Write :func:`replay_page` to ``path`` atomically (``wbc_twmm.logs.atomic_write_text``); returns the path."""
    return atomic_write_text(path, replay_page(model, visual_model, t, q, **kwargs))


class RobotView(_LoopbackView):
    """Live Meshcat view of any robot, with its own Meshcat server bound to 127.0.0.1.

    The server, its start, its stop (on :meth:`close`, leaving the ``with`` block, at interpreter exit, on SIGTERM,
    and by itself when orphaned) and the frame throttle of :meth:`maybe_display` are the two-wheel viewer's
    (:class:`wbc_twmm.viewer._LoopbackView`, whose ``url`` and ``server_pid`` it has).

    Args:
        model: the Pinocchio model.
        visual_model: its visual geometry.
        markers: names of the marker spheres that :meth:`display` may place (hidden until given a position).
        fps: frame rate of :meth:`maybe_display`, in simulated time [1/s].
        q0: the configuration shown first and aimed at (the camera stays; default: the neutral configuration).
    """

    _NAME = "robot view"

    def __init__(
        self,
        model: pin.Model,
        visual_model: pin.GeometryModel,
        *,
        markers: Sequence[str] = (),
        fps: float = DEFAULT_FPS,
        q0: Any = None,
    ) -> None:
        super().__init__(fps)
        self._scene = _Scene(model, visual_model, markers)

        def load() -> None:
            start = pin.neutral(model) if q0 is None else self._scene.check(q0, None)[0]
            self._scene.load(self._vis, start)
            self.display(start)

        self._start(load)

    def display(self, q: Any, markers: Mapping[str, Any] | None = None) -> None:
        """Show configuration ``q`` (nq,) and the given markers (name → world position (3,) [m]); others hidden.

        Costs about 1 ms per moving body (a local ZeroMQ round trip each): use :meth:`maybe_display` in a loop.

        Raises:
            ValueError: bad ``q`` or marker; RuntimeError: the view is closed; ViewerError (a RuntimeError): its
            server has stopped or does not answer.
        """
        self._require_open()
        q, points = self._scene.check(q, markers)
        with self._sending():
            self._set_visible({f"{_MARKER_NODE}/{name}": name in points for name in self._scene.markers})
            self._scene.draw(self._vis, q, points)
