"""The meshcat mirror: every visible geom drawn, animation exported as one self-contained page."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bimode_edu.control.robot import load_model
from bimode_edu.ui import viz
from bimode_edu.ui.viz import MeshcatScene


@pytest.fixture(scope="module")
def scene():
    s = MeshcatScene(load_model())
    yield s
    s.close()


def test_every_visible_geom_is_mirrored(scene):
    m = scene.model
    names = {m.body(m.geom_bodyid[g]).name for g in scene.geoms}
    assert {"leader/link3", "follower/link5", "block"} <= names
    assert len(scene.geoms) >= 20


def test_animation_html_is_self_contained(scene, press_run):
    frames = press_run.recording.frames[:, 0]
    scene.animate(frames[:2])
    short = scene.static_html()
    scene.animate(frames)
    page = scene.static_html()
    assert "<script" in page and 'src="http' not in page, "the viewer must not load from the web"
    assert len(page) > len(short) + 1000 * (len(frames) - 2), "every frame should be in the page"


def test_animate_rejects_wrong_frames(scene):
    with pytest.raises(ValueError, match=r"frames have shape \(3, 2\)"):
        scene.animate(np.zeros((3, 2)))


@pytest.fixture(scope="module")
def wiping_episode():
    from bimode_edu.task.episode import run_episode

    return run_episode(1.0, 1.0, seed=0, fps=10.0)


def test_wiping_scene_mirrors_board_cleaner_ink_and_arrow(wiping_episode):
    from bimode_edu.ui.viz import WipingScene

    scene = WipingScene()
    try:
        names = {scene.model.body(scene.model.geom_bodyid[g]).name for g in scene.geoms}
        assert {"whiteboard", "follower/cleaner", "leader/link5", "follower/link5"} <= names
        scene.show_episode(wiping_episode)
        page = scene.static_html()
        assert 'src="http' not in page
        clips = {path.lower(): clip for path, clip in scene.animation.clips.items()}
        ep = wiping_episode
        for j in range(len(scene.dots)):
            track = clips[f"/bimode/ink/dot{j}"].tracks["visible"]
            wiped = not ep.ink_frames[-1, j]
            # Shown at the start; hidden from the frame where the pad first covered it.
            assert track.values[0] is True and len(track.values) == 1 + wiped
            if wiped:
                assert track.values[1] is False
                assert (
                    not ep.ink_frames[track.frames[1], j] and ep.ink_frames[track.frames[1] - 1, j]
                )
        shaft = clips["/bimode/force/shaft"].tracks["scale"]
        lengths = np.array([v[1] for v in shaft.values])  # m, 0.025 m per N
        normal = ep.contact_normal[np.round(ep.frame_time / ep.dt).astype(int)]
        assert len(lengths) == len(ep.frames)
        assert lengths.max() == pytest.approx(0.025 * normal.max(), rel=0.3)
    finally:
        scene.close()


def test_wiping_scene_rejects_an_episode_from_another_board(wiping_episode):
    from dataclasses import replace

    from bimode_edu.ui.viz import WipingScene

    other = replace(wiping_episode, ink_frames=wiping_episode.ink_frames[:, :5])
    scene = WipingScene()
    try:
        with pytest.raises(ValueError, match="5 ink dots"):
            scene.show_episode(other)
    finally:
        scene.close()


def test_wiping_explorer_sliders_rerun_the_demonstration():
    from bimode_edu.ui.widgets import WipingExplorer

    w = WipingExplorer(y_temp=1.0, y_phys=0.0, view="live")
    try:
        first = w.status.value
        w.force.value = 1.0  # as a user releasing the slider
        assert w.runs == 2
        assert w.last_episode.plan.y_phys == 1.0
        assert w.status.value != first
        # The live 3-D view was re-animated with the new demonstration.
        n_frames = len(w.last_episode.frames)
        clip = w._scene.animation.clips
        assert (
            max(len(c.tracks["position"].frames) for c in clip.values() if "position" in c.tracks)
            == n_frames
        )
    finally:
        w.close()
    with pytest.raises(ValueError, match="view = 'web'"):
        WipingExplorer(view="web")


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has ended


@pytest.mark.skipif(sys.platform != "linux", reason="the server's parent-death signal is Linux's")
def test_a_killed_kernels_meshcat_server_ends_with_it():
    """A kernel killed outright (JupyterLab's shutdown, a test's) takes its viewer server along:
    meshcat's own start leaves it running, holding its ports, for good."""
    code = (
        "from bimode_edu.control.robot import load_model\n"
        "from bimode_edu.ui.viz import MeshcatScene\n"
        "scene = MeshcatScene(load_model())\n"
        "print(scene._server.pid, flush=True)\n"
        "import time; time.sleep(600)\n"
    )
    kernel = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        server = int(kernel.stdout.readline())
        assert _alive(server)
    finally:
        kernel.kill()
        kernel.wait()
    deadline = time.monotonic() + 60
    while _alive(server) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(server), f"meshcat server {server} outlived its killed kernel"


def test_a_server_that_does_not_start_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(viz, "_SERVE", "import sys; sys.exit(3)")
    with pytest.raises(RuntimeError, match=r"meshcat server exited \(code 3\) before it listened"):
        viz.start_server()


def test_closing_a_scene_stops_its_server():
    s = MeshcatScene(load_model())
    proc = s._server
    assert proc.poll() is None
    s.close()
    assert proc.poll() is not None
    s.close()  # twice is harmless
