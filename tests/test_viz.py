"""The meshcat mirror: every visible geom drawn, animation exported as one self-contained page."""

from __future__ import annotations

import numpy as np
import pytest

from bimode_edu.robot import load_model
from bimode_edu.viz import MeshcatScene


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
