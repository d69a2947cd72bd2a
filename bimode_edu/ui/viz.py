"""Meshcat views of a MuJoCo scene: live in JupyterLab, and recorded as self-contained HTML.

Every visible geom of the model becomes a meshcat object placed in world coordinates from
``geom_xpos``/``geom_xmat``, so whatever the MJCF holds is what the viewer shows. No GL is needed:
meshcat draws in the browser, served by a local meshcat server on localhost (offline), which
:func:`start_server` starts so that it ends with the process that started it.
"""

from __future__ import annotations

import atexit
import contextlib
import html
import io
import itertools
import os
import subprocess
import sys
import warnings
from collections.abc import Callable
from pathlib import Path

import meshcat
import meshcat.animation
import meshcat.geometry as mg
import meshcat.transformations as mt
import mujoco
import numpy as np

from ..runtime.files import atomic_write

_ROOT = "/bimode"
#: Geom groups drawn: 0 (environment), 1 (arm collision) and 2 (arm visual); 3 holds sites.
VISIBLE_GROUPS = (0, 1, 2)
#: Camera position (m) in meshcat's y-up camera frame: in front, to the side and above the pair.
DEFAULT_CAMERA = (0.55, 0.4, 0.45)

#: The meshcat server's program. ``Visualizer()`` would start it in a session of its own (so that
#: interrupting a cell does not stop it) and nothing ends it when its kernel is killed: killed
#: kernels (a JupyterLab shutdown, a test's) left servers holding ports 6000+/7000+ for good. On
#: Linux it asks the kernel to send it SIGTERM when the kernel ends (``PR_SET_PDEATHSIG``), and
#: leaves at once if the kernel had already gone; elsewhere it runs as meshcat's own would.
_SERVE = """
import os, runpy, signal, sys
parent = int(sys.argv.pop(1))
try:
    import ctypes
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
except (OSError, AttributeError):
    pass
if os.getppid() != parent:
    sys.exit(0)
runpy.run_module("meshcat.servers.zmqserver", run_name="__main__", alter_sys=True)
"""


def start_server() -> tuple[subprocess.Popen, str]:
    """Start a meshcat server that ends with this process; return it and its ZMQ address."""
    proc = subprocess.Popen(
        [sys.executable, "-u", "-c", _SERVE, str(os.getpid())],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,  # its "Port ... in use" and websocket lines; never read
        start_new_session=True,  # an interrupted cell does not stop it
    )
    for raw in proc.stdout:
        line = raw.decode("utf-8", "replace").strip()
        if line.startswith("zmq_url="):
            atexit.register(stop_server, proc)
            return proc, line.partition("=")[2]
    proc.wait()
    raise RuntimeError(f"the meshcat server exited (code {proc.returncode}) before it listened")


def stop_server(proc: subprocess.Popen) -> None:
    """End a server from :func:`start_server` (a no-op when it has ended)."""
    if proc.poll() is None:
        proc.kill()
    proc.wait()


def _colour(rgba: np.ndarray) -> int:
    r, g, b = (int(round(255 * float(c))) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def _material(rgba: np.ndarray, opacity: float = 1.0) -> mg.MeshLambertMaterial:
    alpha = float(rgba[3]) * opacity
    return mg.MeshLambertMaterial(color=_colour(rgba), opacity=alpha, transparent=alpha < 1.0)


def geom_rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    """The colour MuJoCo draws geom ``g`` with: its material's, if it has one, else its own."""
    mat = model.geom_matid[g]
    return model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]


def _z_to_y() -> np.ndarray:
    """meshcat cylinders lie along y; MuJoCo capsules and cylinders along z."""
    return mt.rotation_matrix(np.pi / 2, [1.0, 0.0, 0.0])


class MeshcatScene:
    """A MuJoCo model mirrored in meshcat; ``draw`` a state, ``animate`` a recording, export HTML.

    ``opacity`` maps a body-name prefix (e.g. ``"leader/"``) to an opacity, to ghost an arm.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        vis: meshcat.Visualizer | None = None,
        opacity: dict[str, float] | None = None,
        camera: tuple[float, float, float] = DEFAULT_CAMERA,
        center: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        self.model = model
        self._data = mujoco.MjData(model)
        self._server: subprocess.Popen | None = None
        if vis is None:
            self._server, zmq_url = start_server()
            with contextlib.redirect_stdout(io.StringIO()):  # it prints its URL; url() gives it
                vis = meshcat.Visualizer(zmq_url=zmq_url)
        self.vis = vis
        self.vis[_ROOT].delete()
        # The camera orbits the origin: move the scene so that ``center`` (m, world) sits there.
        self.vis[_ROOT].set_transform(mt.translation_matrix(-np.asarray(center, dtype=float)))
        self.geoms = [
            g
            for g in range(model.ngeom)
            if model.geom_group[g] in VISIBLE_GROUPS and geom_rgba(model, g)[3] > 0
        ]
        opacity = opacity or {}
        for g in self.geoms:
            body = model.body(model.geom_bodyid[g]).name
            alpha = next((a for prefix, a in opacity.items() if body.startswith(prefix)), 1.0)
            self._add_geom(g, alpha)
        self.vis["/Grid"].set_property("visible", False)
        self.vis["/Axes"].set_property("visible", False)
        self.set_camera(camera)

    # --------------------------------------------------------------------------------- objects
    def _relpath(self, g: int) -> str:
        name = self.model.geom(g).name.replace("/", "_") or f"geom{g}"
        body = self.model.body(self.model.geom_bodyid[g]).name or "world"
        return f"{body}/{name}_{g}"

    def _path(self, g: int) -> str:
        return f"{_ROOT}/{self._relpath(g)}"

    def _add_geom(self, g: int, alpha: float) -> None:
        m, node = self.model, self.vis[self._path(g)]
        size, kind = m.geom_size[g], mujoco.mjtGeom(int(m.geom_type[g]))
        mat = _material(geom_rgba(m, g), alpha)
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            node.set_object(mg.Box(2 * size), mat)
        elif kind == mujoco.mjtGeom.mjGEOM_PLANE:
            extent = [2 * s if s > 0 else 2.0 for s in size[:2]]
            node["plane"].set_object(mg.Box([extent[0], extent[1], 0.002]), mat)
            node["plane"].set_transform(mt.translation_matrix([0, 0, -0.001]))
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            node.set_object(mg.Sphere(size[0]), mat)
        elif kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            node.set_object(mg.Ellipsoid(size), mat)
        elif kind in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
            radius, half = size[0], size[1]
            node["body"].set_object(mg.Cylinder(2 * half, radius), mat)
            node["body"].set_transform(_z_to_y())
            if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
                for end, z in (("cap_a", half), ("cap_b", -half)):
                    node[end].set_object(mg.Sphere(radius), mat)
                    node[end].set_transform(mt.translation_matrix([0, 0, z]))
        else:
            raise ValueError(f"geom {self._path(g)}: type {kind} is not drawn by MeshcatScene")

    def set_camera(self, position: tuple[float, float, float]) -> None:
        """Place the camera (m, meshcat's y-up camera frame); it keeps looking at the origin."""
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", list(position))

    # ----------------------------------------------------------------------------------- state
    def _poses(self, qpos: np.ndarray) -> list[np.ndarray]:
        d = self._data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, d)
        poses = []
        for g in self.geoms:
            pose = np.eye(4)
            pose[:3, :3] = d.geom_xmat[g].reshape(3, 3)
            pose[:3, 3] = d.geom_xpos[g]
            poses.append(pose)
        return poses

    def draw(self, qpos: np.ndarray) -> None:
        """Show the scene at generalised coordinates ``qpos`` (nq,)."""
        for g, pose in zip(self.geoms, self._poses(qpos), strict=True):
            self.vis[self._path(g)].set_transform(pose)

    def animate(
        self,
        frames: np.ndarray,
        fps: float = 30.0,
        loop: bool = True,
        overlay: Callable[[meshcat.animation.AnimationFrameVisualizer, int], None] | None = None,
    ) -> None:
        """Record frames (F, nq) of qpos as a meshcat animation (played in the viewer and HTML).

        ``overlay(frame, i)`` may add keyframes of its own objects to frame ``i`` (after the geoms
        are placed, so it can read the frame's kinematics from ``self._data``).
        """
        frames = np.asarray(frames, dtype=float)
        if frames.ndim != 2 or frames.shape[1] != self.model.nq:
            raise ValueError(f"frames have shape {frames.shape}: expected (F, {self.model.nq})")
        anim = meshcat.animation.Animation(default_framerate=fps)
        for i, qpos in enumerate(frames):
            with anim.at_frame(self.vis[_ROOT], i) as frame:
                for g, pose in zip(self.geoms, self._poses(qpos), strict=True):
                    frame[self._relpath(g)].set_transform(pose)
                if overlay is not None:
                    overlay(frame, i)
        self.draw(frames[0])
        self.vis.set_animation(anim, play=True, repetitions=0 if loop else 1)
        self.animation = anim  # the clips sent, per object path (for inspection and tests)

    # --------------------------------------------------------------------------------- outputs
    def url(self) -> str:
        """The live viewer's address on localhost (open it in a browser tab)."""
        return self.vis.url()

    def live(self, height: int = 420):
        """An IPython display object of the live viewer (JupyterLab; needs the kernel running)."""
        return self.vis.jupyter_cell(height=height)

    def static_html(self) -> str:
        """One self-contained HTML page of the current scene and animation (no server needed)."""
        return self.vis.static_html()

    def save_html(self, path: str | os.PathLike) -> Path:
        """Write :meth:`static_html` to ``path`` atomically (temporary file, then rename)."""
        return atomic_write(path, self.static_html())

    def embed(self, height: int = 420):
        """The static HTML inside an iframe, as an IPython object: works live and in the book."""
        from IPython.display import HTML

        doc = html.escape(self.static_html(), quote=True)
        with warnings.catch_warnings():  # IPython suggests IFrame, which cannot hold srcdoc
            warnings.filterwarnings("ignore", message="Consider using IPython.display.IFrame")
            return HTML(
                f'<iframe srcdoc="{doc}" style="width:100%;height:{height}px;border:none"></iframe>'
            )

    def close(self) -> None:
        """Stop the local meshcat server, if this scene started it."""
        if self._server is not None:
            stop_server(self._server)


def recording_scene(recording, model: mujoco.MjModel, env: int = 0, **kwargs) -> MeshcatScene:
    """A :class:`MeshcatScene` animating environment ``env`` of a ``sim.Recording``."""
    scene = MeshcatScene(model, **kwargs)
    times = recording.frame_time
    fps = 1.0 / float(np.median(np.diff(times))) if len(times) > 1 else 30.0
    scene.animate(recording.frames[:, env], fps=fps)
    return scene


#: The wiping scene's view: the camera orbits a point between the board and the leader (m, world),
#: from in front of the pair, on the follower's side and above (meshcat's y-up camera frame).
WIPING_CENTER = (0.17, 0.12, 0.05)
WIPING_CAMERA = (0.36, 0.30, 0.30)
#: Ink colour (a blue board marker) and the force arrow's colour and scale (m per N).
INK_RGBA = np.array([0.1, 0.2, 0.75, 1.0])
ARROW_RGBA = np.array([0.9, 0.1, 0.1, 1.0])
ARROW_M_PER_N = 0.025
_ARROW_HEAD = 0.018  # m


class WipingScene(MeshcatScene):
    """The wiping task in meshcat: both arms (the leader ghosted beside the follower), the board,
    the ink dots that vanish as they are wiped, and an arrow for the pad's force on the board.
    """

    def __init__(
        self,
        model: mujoco.MjModel | None = None,
        vis: meshcat.Visualizer | None = None,
        leader_opacity: float = 0.35,
        camera: tuple[float, float, float] = WIPING_CAMERA,
    ) -> None:
        from ..control.robot import load_model
        from ..task.whiteboard import SCENE, TaskGeometry, ink_layout

        model = load_model(SCENE) if model is None else model
        super().__init__(
            model, vis, opacity={"leader/": leader_opacity}, camera=camera, center=WIPING_CENTER
        )
        self.task = TaskGeometry.of(model)
        self.dots = ink_layout(self.task)
        ink = _material(INK_RGBA)
        for j, p in enumerate(self.dots):
            node = self.vis[f"{_ROOT}/ink/dot{j}"]
            node.set_object(mg.Cylinder(0.0008, 0.003), ink)
            node.set_transform(mt.translation_matrix(p + np.array([0.0, 0.0, 0.0004])) @ _z_to_y())
        red = _material(ARROW_RGBA)
        arrow = self.vis[f"{_ROOT}/force"]
        head = mg.Cylinder(_ARROW_HEAD, 0.008, radiusTop=0.0, radiusBottom=0.008)
        arrow["head"].set_object(head, red)
        arrow["head"].set_transform(mt.translation_matrix([0, _ARROW_HEAD / 2, 0]) @ _flip_y())
        arrow["shaft"].set_object(mg.Cylinder(1.0, 0.003), red)
        self.set_force(np.zeros(3), np.zeros(3))

    # --------------------------------------------------------------------------------- overlays
    def _arrow(self, force: np.ndarray, point: np.ndarray) -> tuple[np.ndarray, list, list, bool]:
        """Pose of the arrow group, shaft scale and position for a force (N) at a point (m).

        The arrow ends on the board just beyond the pad's outer edge, so the cleaner cannot hide it.
        """
        radial = np.array([point[0] - self.task.axis[0], point[1] - self.task.axis[1], 0.0])
        radial /= max(np.linalg.norm(radial), 1e-9)
        point = point + (self.task.pad_half_length + 0.012) * radial
        magnitude = float(np.linalg.norm(force))
        length = ARROW_M_PER_N * magnitude
        up = -force / magnitude if magnitude > 1e-9 else np.array([0.0, 0.0, 1.0])
        pose = _y_towards(up)
        pose[:3, 3] = point
        shaft_scale = [1.0, max(length, 1e-6), 1.0]
        return pose, shaft_scale, [0.0, _ARROW_HEAD + length / 2, 0.0], length > 0.002

    def set_force(self, force: np.ndarray, point: np.ndarray) -> None:
        """Show ``force`` (3,) N, the pad's force on the board, as an arrow near ``point`` (m)."""
        pose, scale, pos, visible = self._arrow(np.asarray(force, float), np.asarray(point, float))
        arrow = self.vis[f"{_ROOT}/force"]
        arrow.set_transform(pose)
        arrow["shaft"].set_property("scale", scale)
        arrow["shaft"].set_property("position", pos)
        arrow.set_property("visible", visible)

    def set_ink(self, remaining: np.ndarray) -> None:
        """Show the dots marked True in ``remaining`` (n_dots,) bool, hide the rest."""
        for j, keep in enumerate(np.asarray(remaining, dtype=bool)):
            self.vis[f"{_ROOT}/ink/dot{j}"].set_property("visible", bool(keep))

    def pad_point(self, qpos: np.ndarray) -> np.ndarray:
        """World position (m) of the pad's face centre at ``qpos``."""
        d = self._data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, d)
        return d.site_xpos[self.task.pad_site].copy()

    def show_episode(self, episode, fps: float | None = None, loop: bool = True) -> None:
        """Animate a recorded wiping trial: arms, ink wiped away, and the contact-force arrow."""
        frames, times = episode.frames, episode.frame_time
        if len(frames) == 0:
            raise ValueError("the episode has no animation frames (recorded with fps = 0?)")
        if episode.ink_frames.shape[1] != len(self.dots):
            raise ValueError(
                f"the episode has {episode.ink_frames.shape[1]} ink dots, the scene "
                f"{len(self.dots)}: record and show with the same board"
            )
        if fps is None:
            fps = 1.0 / float(np.median(np.diff(times))) if len(times) > 1 else 30.0
        ticks = np.clip(np.round(times / episode.dt).astype(int), 0, len(episode.time) - 1)
        edges = np.concatenate([[0], ticks[1:], [len(episode.time)]])
        # Mean force over each frame's interval, so that a short spike does not flicker the arrow.
        force = np.array(
            [episode.contact_force[a : max(b, a + 1)].mean(0) for a, b in itertools.pairwise(edges)]
        )
        wiped_at = np.argmin(episode.ink_frames, axis=0)  # first frame without the dot (0: never)
        never = episode.ink_frames.all(axis=0)

        def overlay(frame, i: int) -> None:
            point = self._data.site_xpos[self.task.pad_site]
            pose, scale, pos, visible = self._arrow(force[i], point)
            frame["force"].set_transform(pose)
            frame["force"].set_property("visible", "boolean", visible)
            frame["force/shaft"].set_property("scale", "vector3", scale)
            frame["force/shaft"].set_property("position", "vector3", pos)
            for j in range(len(self.dots)):
                if i == 0:
                    frame[f"ink/dot{j}"].set_property("visible", "boolean", True)
                elif not never[j] and i == wiped_at[j]:
                    frame[f"ink/dot{j}"].set_property("visible", "boolean", False)

        self.animate(frames, fps=fps, loop=loop, overlay=overlay)
        self.set_ink(episode.ink_frames[0])


def _flip_y() -> np.ndarray:
    """Turn a y-axis cone (tip at +y) to point along -y."""
    return mt.rotation_matrix(np.pi, [1.0, 0.0, 0.0])


def _y_towards(direction: np.ndarray) -> np.ndarray:
    """A 4x4 rotation taking the local +y axis to the unit vector ``direction``."""
    y = np.array([0.0, 1.0, 0.0])
    d = direction / np.linalg.norm(direction)
    axis = np.cross(y, d)
    s, c = np.linalg.norm(axis), float(y @ d)
    if s < 1e-9:
        return np.eye(4) if c > 0 else mt.rotation_matrix(np.pi, [1.0, 0.0, 0.0])
    return mt.rotation_matrix(np.arctan2(s, c), axis / s)


def episode_scene(episode, **kwargs) -> WipingScene:
    """A :class:`WipingScene` animating one recorded wiping trial."""
    scene = WipingScene(**kwargs)
    scene.show_episode(episode)
    return scene
