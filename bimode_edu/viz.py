"""Meshcat views of a MuJoCo scene: live in JupyterLab, and recorded as self-contained HTML.

Every visible geom of the model becomes a meshcat object placed in world coordinates from
``geom_xpos``/``geom_xmat``, so whatever the MJCF holds is what the viewer shows. No GL is needed:
meshcat draws in the browser. ``Visualizer()`` starts a local server on localhost (offline).
"""

from __future__ import annotations

import contextlib
import html
import io
import os
from pathlib import Path

import meshcat
import meshcat.animation
import meshcat.geometry as mg
import meshcat.transformations as mt
import mujoco
import numpy as np

from .files import atomic_write

_ROOT = "/bimode"
#: Geom groups drawn: 0 (environment), 1 (arm collision) and 2 (arm visual); 3 holds sites.
VISIBLE_GROUPS = (0, 1, 2)
#: Camera position (m) in meshcat's y-up camera frame: in front, to the side and above the pair.
DEFAULT_CAMERA = (0.55, 0.4, 0.45)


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
    ) -> None:
        self.model = model
        self._data = mujoco.MjData(model)
        if vis is None:
            with contextlib.redirect_stdout(io.StringIO()):  # it prints its URL; url() gives it
                vis = meshcat.Visualizer()
        self.vis = vis
        self.vis[_ROOT].delete()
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
    def _path(self, g: int) -> str:
        name = self.model.geom(g).name or f"geom{g}"
        body = self.model.body(self.model.geom_bodyid[g]).name or "world"
        return f"{_ROOT}/{body}/{name}_{g}".replace("//", "/")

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

    def animate(self, frames: np.ndarray, fps: float = 30.0, loop: bool = True) -> None:
        """Record frames (F, nq) of qpos as a meshcat animation (played in the viewer and HTML)."""
        frames = np.asarray(frames, dtype=float)
        if frames.ndim != 2 or frames.shape[1] != self.model.nq:
            raise ValueError(f"frames have shape {frames.shape}: expected (F, {self.model.nq})")
        anim = meshcat.animation.Animation(default_framerate=fps)
        for i, qpos in enumerate(frames):
            with anim.at_frame(self.vis, i) as frame:
                for g, pose in zip(self.geoms, self._poses(qpos), strict=True):
                    frame[self._path(g)].set_transform(pose)
        self.draw(frames[0])
        self.vis.set_animation(anim, play=True, repetitions=0 if loop else 1)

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
        return HTML(
            f'<iframe srcdoc="{doc}" style="width:100%;height:{height}px;border:none"></iframe>'
        )

    def close(self) -> None:
        """Stop the local meshcat server, if this scene started it."""
        window = getattr(self.vis, "window", None)
        proc = getattr(window, "server_proc", None)
        if proc is not None:
            proc.kill()
            proc.wait()


def recording_scene(recording, model: mujoco.MjModel, env: int = 0, **kwargs) -> MeshcatScene:
    """A :class:`MeshcatScene` animating environment ``env`` of a ``sim.Recording``."""
    scene = MeshcatScene(model, **kwargs)
    times = recording.frame_time
    fps = 1.0 / float(np.median(np.diff(times))) if len(times) > 1 else 30.0
    scene.animate(recording.frames[:, env], fps=fps)
    return scene
