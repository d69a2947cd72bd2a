"""The directive explorer that works without Python: a speed slider and a force slider over a grid
of real rollouts of the published Bi-MoDe policy, drawn by a small self-contained HTML page.

:func:`explorer_data` rolls the policy out at every directive of :data:`GRID` on both axes (5 x 5,
start pose 0) and keeps, per point, what the page shows: the stroke duration and the press beside
the demonstrations' reference lines, the follower's Joint1 angle and its Joint2/3 press over time
beside the nearest condition's demonstration, and a top view of the arm wiping the board (the
arm's joints, the pad, the ink it wipes away) at :data:`FRAME_FPS`. :func:`explorer_html` writes
the page: plain HTML, an inline script and the data inline, no library, no network (it works from
the book opened as files and from any static host). Between grid points the sliders snap: every
shown point is one rollout, never an interpolation.

Why a page of our own: ipywidgets' static embedding (``embed_minimal_html`` with ``jslink``) can
link widget properties to each other but cannot pick a stored figure for a slider value without a
kernel, and the meshcat animations of 25 rollouts would weigh about 50 MB (1.3-3 MB each, measured
in ``book/results/cpu/``); this page's top view keeps the whole grid near 1 MB.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from ..control.robot import load_model
from ..evaluation.rollout import Rollout, run_rollouts
from ..learning.policy import policy_digest
from ..plots.style import smooth
from ..task.directives import nearest_level
from ..task.whiteboard import SCENE, TaskGeometry, ink_layout

#: The directives of the grid, on both axes.
GRID = (0.0, 0.25, 0.5, 0.75, 1.0)
#: The start pose of every grid rollout (the first of the evaluation's draws).
START_SEED = 0
#: Samples per second of the stored traces, and frames per second of the top view.
TRACE_HZ, FRAME_FPS = 25.0, 15.0
#: The follower's bodies the top view draws as the arm, base to wrist, then the pad's site.
ARM_BODIES = ("follower/link1", "follower/link2", "follower/link3", "follower/link4")
EXPLORER_FORMAT = "bimode-edu-explorer/1"


def _round(values, digits: int = 4) -> list:
    return np.round(np.asarray(values, dtype=float), digits).tolist()


def _trace(trial, hz: float = TRACE_HZ) -> dict:
    """Time (s), the follower's Joint1 (rad) and its Joint2/3 press (Nm, smoothed, the two
    joints' mean) of one trial, every 1 / ``hz`` s."""
    every = max(1, int(round(1.0 / (hz * trial.dt))))
    press = smooth(trial.press_torques, trial.dt).mean(axis=1)
    return {
        "t": _round(trial.time[::every], 3),
        "joint1": _round(trial.joint1[::every]),
        "press": _round(press[::every]),
    }


class _TopView:
    """The top view's geometry of a follower posture: the arm's joints and the pad (x, y, m)."""

    def __init__(self) -> None:
        self.model = load_model(SCENE)
        self.data = mujoco.MjData(self.model)
        self.task = TaskGeometry.of(self.model)
        body = mujoco.mjtObj.mjOBJ_BODY
        self.bodies = [mujoco.mj_name2id(self.model, body, name) for name in ARM_BODIES]

    def frame(self, qpos: np.ndarray) -> list[float]:
        """[x, y] of each arm body and of the pad's centre, then the pad's long axis (x, y)."""
        d, g = self.data, self.task
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, d)
        points = [d.xpos[b][:2] for b in self.bodies] + [d.site_xpos[g.pad_site][:2]]
        axis = d.geom_xmat[g.pad_geom].reshape(3, 3)[:2, 2]  # the box's z axis: its long side
        axis = axis / max(float(np.linalg.norm(axis)), 1e-9)
        return _round(np.concatenate([*points, axis]), 4)


def _rollout_entry(r: Rollout, view: _TopView, dots: int) -> dict:
    wiped_at = np.full(dots, -1)
    gone = ~r.ink_frames  # (F, dots): wiped by then
    first = np.argmax(gone, axis=0)
    wiped_at[gone.any(axis=0)] = first[gone.any(axis=0)]
    return {
        "directive": [r.y_temp, r.y_phys],
        "seed": r.seed,
        "features": {k: (float(v) if np.isfinite(v) else None) for k, v in r.features.items()},
        "success": bool(r.success),
        **_trace(r),
        "frames": [view.frame(q) for q in r.frames],
        "frame_time": _round(r.frame_time, 3),
        "wiped_at": wiped_at.tolist(),
    }


def explorer_data(
    policy, demos: Sequence, reference: dict, progress: bool = False, **rollout_options
) -> dict:
    """The grid's rollouts of ``policy`` (a checkpoint or TrainedPolicy) at start pose
    :data:`START_SEED`, the demonstration of each condition (the first of ``demos`` there) and
    the reference lines (per axis a Line or its dict): everything :func:`explorer_html` shows.
    ``rollout_options``: the evaluation's (execution, time limit)."""
    view = _TopView()
    g = view.task
    dots = ink_layout(g)
    rollouts: list[Rollout] = []
    for yt in GRID:  # one batch per speed: its rollouts last about as long
        trials = [(yt, yp, START_SEED) for yp in GRID]
        rollouts += run_rollouts(
            policy, trials, fps=FRAME_FPS, progress=progress, **rollout_options
        )
    demo_by_level = {}
    for d in demos:
        demo_by_level.setdefault(
            f"{d.y_temp:g},{d.y_phys:g}", {"features": d.features, **_trace(d)}
        )
    lines = {
        axis: (line if isinstance(line, dict) else line.to_dict())
        for axis, line in reference.items()
    }
    return {
        "format": EXPLORER_FORMAT,
        "grid": list(GRID),
        "start_seed": START_SEED,
        "policy_digest": policy_digest(getattr(policy, "path", policy)),  # not a machine's path
        "points": {
            f"{r.y_temp:g},{r.y_phys:g}": _rollout_entry(r, view, len(dots)) for r in rollouts
        },
        "demonstrations": demo_by_level,
        "reference": {
            a: {k: lines[a][k] for k in ("a", "b", "R")} for a in ("temporal", "physical")
        },
        "board": {
            "center": _round(g.board_center[:2]),
            "half": _round(g.board_half),
            "pad_half": [g.pad_half_width, g.pad_half_length],
            "dots": _round(dots[:, :2]),
        },
    }


def explorer_key(checkpoint, dataset, settings) -> str:
    """The explorer's evaluation key: the policy, the dataset, the settings and the grid."""
    from ..evaluation.protocol import evaluation_key

    kind = json.dumps([EXPLORER_FORMAT, list(GRID), START_SEED, TRACE_HZ, FRAME_FPS])
    return evaluation_key(checkpoint, dataset, settings, kind)


def ensure_explorer(checkpoint, dataset, settings=None, published: bool = True) -> dict:
    """:func:`explorer_data` of a checkpoint, from the cache, or (``published``) the explorer
    published with this very policy, or rolled out and cached."""
    from ..data.dataset import load_dataset
    from ..evaluation.protocol import EvaluationSettings, _preset, cached_result, dataset_reference
    from ..runtime import cache

    settings = settings or EvaluationSettings()
    path = cache.path("evaluations", f"{explorer_key(checkpoint, dataset, settings)}-explorer.json")

    def compute() -> dict:
        demos = load_dataset(dataset)
        reference = dataset_reference(demos)
        return explorer_data(checkpoint, demos.episodes, reference, **settings.rollout_options())

    data = cached_result(path, compute, _preset(checkpoint), published)
    if "policy" in data:  # cached by an earlier version, with the checkpoint's path on this machine
        data = {k: v for k, v in data.items() if k != "policy"}
        data["policy_digest"] = policy_digest(checkpoint)
    return data


def point_of(data: dict, y_temp: float, y_phys: float) -> dict | None:
    """The grid's rollout at exactly these directives, or None off the grid."""
    return data["points"].get(f"{float(y_temp):g},{float(y_phys):g}")


def nearest_demonstration(data: dict, y_temp: float, y_phys: float) -> dict:
    """The stored demonstration of the condition nearest to a directive."""
    return data["demonstrations"][f"{nearest_level(y_temp):g},{nearest_level(y_phys):g}"]


def explorer_html(data: dict, title: str = "Move the directives") -> str:
    """The explorer as one self-contained HTML page (data and script inline)."""
    if data.get("format") != EXPLORER_FORMAT:
        raise ValueError(
            f"explorer data of format {data.get('format')!r}: expected {EXPLORER_FORMAT}"
        )
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    page = (Path(__file__).with_name("explorer.html")).read_text()  # the page, beside this file
    return page.replace("__TITLE__", title).replace("__DATA__", payload)


#: The explorer's frame takes its content's height, and keeps it as the content reflows (its rows
#: wrap in a narrow column), so that nothing hides in a scroll inside the frame: an ``onload``
#: handler of the ``<iframe>`` (the book's Results page carries the same one). Where the frame's
#: document cannot be reached (a page opened as a file), the frame keeps its own height.
FIT_FRAME_ONLOAD = (
    "const f = this, d = f.contentDocument; if (d) new ResizeObserver(() => { f.style.height = "
    "Math.ceil(d.documentElement.getBoundingClientRect().height) + 'px'; }).observe(d.body);"
)


def explorer_iframe(data: dict, height: int = 900) -> str:
    """The page inside an ``<iframe srcdoc>``: shown as it is in a notebook's output or a book
    page, its ids and script kept apart from the page around it. The frame then takes the
    content's height (:data:`FIT_FRAME_ONLOAD`); ``height`` (px) holds until then, or where the
    handler cannot run: the content is about 880 px tall in a 680 px column."""
    import html

    return (  # in a <div>: IPython warns of an output that starts with a bare <iframe>
        f'<div><iframe class="bimode-explorer" title="directive explorer" style="width: 100%; '
        f'height: {height}px; border: 0" onload="{html.escape(FIT_FRAME_ONLOAD)}" '
        f'srcdoc="{html.escape(explorer_html(data))}"></iframe></div>'
    )
