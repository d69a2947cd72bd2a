"""Teacher-forced checks of what a policy predicts (bimode_edu.learning.fidelity): the measures on
known predictors, and a trained chunk that must move like the recorded future."""

from __future__ import annotations

import numpy as np
import pytest

from bimode_edu.data.dataset import Normalizer, at_policy_rate, load_dataset
from bimode_edu.learning.fidelity import chunk_fidelity, directive_leverage, stroke_phases

K = 50


class Oracle:
    """Predicts the recorded leader chunk of whatever recorded follower state it is given,
    scaled about the chunk's first step by ``gain`` (1: exact; 0: flat). A state that recurs
    exactly (standing still before the first stroke) gets the future of its last occurrence."""

    chunk = K

    def __init__(self, demos, gain: float = 1.0, speed_gain=None) -> None:
        self.gain, self.speed_gain, self.future = gain, speed_gain, {}
        states, actions = [], []
        for ep in demos.episodes:
            _, follower, leader = at_policy_rate(ep)
            for t in range(len(follower) - K):
                self.future[follower[t].tobytes()] = leader[t + 1 : t + 1 + K]
            states.append(follower)
            actions.append(leader)
        self.normalizer = Normalizer.fit(states, actions)

    def latent(self, y_temp, y_phys):
        return np.array([y_temp, y_phys])

    def predict(self, state, z_c):
        out = np.stack([self.future[s.tobytes()] for s in state])  # (B, k, 15)
        gain = self.gain if self.speed_gain is None else self.speed_gain(z_c[:, 0])[:, None, None]
        return out[:, :1] + gain * (out - out[:, :1])


@pytest.fixture(scope="module")
def demos(small):
    return load_dataset(small)


def test_an_exact_chunk_has_ratio_one_and_no_error_a_flat_one_ratio_zero(demos):
    exact = chunk_fidelity(Oracle(demos), demos)
    for group in (*exact["by_speed"].values(), exact["all"]):
        assert group["ratio_0.5s"] == pytest.approx(1.0, abs=1e-3)
        assert group["ratio_0.1s"] == pytest.approx(1.0, abs=1e-3)
        assert group["l1"] < 1e-3
        assert group["joint1_spread_rad"]["predicted"] == pytest.approx(
            group["joint1_spread_rad"]["recorded"], rel=1e-3
        )
    assert set(exact["by_speed"]) == {"0", "0.5", "1"}
    half = chunk_fidelity(Oracle(demos, gain=0.5), demos)
    assert half["all"]["ratio_0.5s"] == pytest.approx(0.5, abs=1e-3)
    assert half["worst_ratio_0.5s"] == pytest.approx(0.5, abs=1e-3)
    flat = chunk_fidelity(Oracle(demos, gain=0.0), demos)
    assert flat["all"]["ratio_0.5s"] == pytest.approx(0.0, abs=1e-12)
    assert flat["all"]["joint1_spread_rad"]["predicted"] == pytest.approx(0.0, abs=1e-12)
    assert flat["all"]["l1"] > half["all"]["l1"] > 0


def test_leverage_compares_each_command_with_its_own_demonstrations(demos):
    # An oracle that always predicts the state's own recorded future ignores the command: at the
    # departure its displacement is its own speed's, so the slow command is over-predicted.
    own = directive_leverage(Oracle(demos), demos)
    dep = own["temporal"]["departure"]["by_command"]
    assert dep["0"]["predicted"] == pytest.approx(dep["0.5"]["predicted"])  # command ignored
    assert dep["0"]["demonstrated"] < dep["0.5"]["demonstrated"] < dep["1"]["demonstrated"]
    assert dep["0"]["ratio"] > 1.2 and dep["1"]["ratio"] < 0.8
    assert own["temporal"]["cruise"]["leverage"] == pytest.approx(1.0)
    assert own["temporal"]["cruise"]["demonstrated_leverage"] > 2.0  # fast cruises far faster
    press = own["physical"]["press"]["by_command"]
    assert press["0"]["demonstrated"] < press["0.5"]["demonstrated"] < press["1"]["demonstrated"]
    assert press["0"]["predicted"] == pytest.approx(press["1"]["predicted"])
    assert own["physical"]["stroke"]["leverage"] == pytest.approx(1.0)
    assert own["physical"]["stroke"]["demonstrated_leverage"] > 5.0  # strong presses far harder
    # Scaling the motion by the commanded speed moves the prediction with the command.
    follows = directive_leverage(Oracle(demos, speed_gain=lambda y: 0.5 + y), demos)
    assert follows["temporal"]["cruise"]["leverage"] == pytest.approx(3.0)


def test_stroke_phases_follow_the_planned_boundaries():
    phases = stroke_phases(np.array([1.0, 3.0, 5.0, 7.0]), settle=0.05)
    assert phases["departure"] == [(t, 1.0) for t in (0.95, 0.96, 0.97, 0.98, 0.99, 1.0)]
    assert phases["reversal"] == [(2.0, -1.0), (3.0, 1.0), (4.0, -1.0), (5.0, 1.0), (6.0, -1.0)]
    assert [t for t, _ in phases["cruise"]] == [1.5, 2.5, 3.5, 4.5, 5.5, 6.5]
    assert phases["stroke"] == phases["cruise"]
    press = stroke_phases(np.array([2.0, 3.0, 5.0, 7.0]), settle=0.3, press_ramp=0.4)["press"]
    assert round(press[0][0], 6) == 1.2 and round(press[-1][0], 6) == 1.3


def test_bad_input_is_named(demos):
    with pytest.raises(ValueError, match="episodes is empty"):
        chunk_fidelity(Oracle(demos), demos, episodes=[])


def test_a_briefly_trained_chunk_moves_like_the_recorded_future(small, tmp_path):
    """Overfitting two demonstrations (fast and slow) for 1000 steps of a small policy: the
    teacher-forced chunk must carry at least half the recorded Joint1 displacement over 0.5 s at
    both speeds. A decoder whose stream starts at zero, with two memory tokens, learns a flat
    chunk here (ratio about 0.05 and 0.2 at this budget): the failure this test exists to catch.
    The learning rate (1e-3) only makes a one-minute budget enough; both decoders get the same.
    The training inputs' noise and radius shift are off: they slow this tiny budget's fit (ratios
    0.06 / 0.14 with the defaults, 0.19 / 0.40 without torque noise, 0.80 / 0.86 without any) and
    are not what this test is about; the cpu preset's chunks with them are in Table II's report."""
    from bimode_edu.learning.model import PolicyConfig
    from bimode_edu.learning.policy import TrainedPolicy, load_checkpoint
    from bimode_edu.learning.train import train

    demos = load_dataset(small)
    labels = [tuple(x) for x in demos.labels]
    episodes = [labels.index((1.0, 0.5)), labels.index((0.0, 0.5))]
    config = PolicyConfig.named(
        "bimode",
        "quick",
        chunk=K,
        steps=1000,
        lr=1e-3,
        torque_noise=0.0,
        velocity_scale_noise=0.0,
        radius_shift=0.0,
    )
    path = train(config, small, tmp_path, seed=0, progress=False, episodes=episodes)
    fidelity = chunk_fidelity(TrainedPolicy(path), demos, episodes)
    ratios = {level: g["ratio_0.5s"] for level, g in fidelity["by_speed"].items()}
    assert set(ratios) == {"0", "1"}
    assert min(ratios.values()) >= 0.5, ratios
    stored = load_checkpoint(path)["teacher_forced"]  # train() records the same check
    assert stored["on"] == "training" and stored["episodes"] == sorted(episodes)
    assert stored["chunk_fidelity"]["all"]["ratio_0.5s"] == pytest.approx(
        fidelity["all"]["ratio_0.5s"]
    )


@pytest.mark.parametrize(
    ("inputs", "bound"),
    [
        ("as trained", lambda frac: frac >= 0.4),  # measured 0.68
        ("copycat", lambda frac: frac <= 0.2),  # measured 0.05
    ],
)
def test_after_a_minute_of_training_the_command_decides_the_press(small, tmp_path, inputs, bound):
    """A switch, caught teacher-forced: mid-stroke, the same follower states under the strong
    and the weak command must predict presses that differ by a good part of what the
    demonstrations show. A small policy (quick preset, 1500 steps on the nine demonstrations)
    with the training inputs every preset uses gets there; the same training without the
    torque noise, the velocity scale and the radius shift (the copycat inputs of the first cpu
    policies, whose force directive was dead below about 0.4) reads its press from the
    follower's own torque and posture instead, and must stay below the bound (measured 0.68 and
    0.05: the second half of this test shows the first half can fail)."""
    from bimode_edu.learning.model import PolicyConfig
    from bimode_edu.learning.policy import load_checkpoint
    from bimode_edu.learning.train import train

    off = {"torque_noise": 0.0, "velocity_scale_noise": 0.0, "radius_shift": 0.0}
    config = PolicyConfig.named(
        "bimode", "quick", steps=1500, **(off if inputs == "copycat" else {})
    )
    path = train(config, small, tmp_path, seed=0, progress=False)
    stroke = load_checkpoint(path)["teacher_forced"]["directive_leverage"]["physical"]["stroke"]
    assert bound(stroke["difference_fraction"]), (inputs, stroke)


class Shaped:
    """A policy whose mid-stroke response to the latent is a known curve: along Joint1 (in the
    follower's direction of motion) a displacement ``pace(z_temp)`` over the chunk, and a press
    ``press(z_phys)`` at its end; the latent command of each level is the level itself."""

    chunk = K
    commands = np.array([[0.0, 0.5, 1.0], [0.0, 0.5, 1.0]])
    levels = (0.0, 0.5, 1.0)

    def __init__(self, demos, pace, press) -> None:
        self.pace, self.press = pace, press
        _, follower, leader = at_policy_rate(demos.episodes[0])
        self.normalizer = Normalizer.fit([follower], [leader])

    def predict(self, state, z_c):
        b, ramp = len(state), np.linspace(0.0, 1.0, K)
        out = np.zeros((b, K, 15))
        out[:, :, 0] = np.sign(state[:, 5:6]) * self.pace(z_c[:, :1]) * ramp  # Joint1
        out[:, -1, 11:13] = -self.press(z_c[:, 1:2])  # the leader's Joint2/3 torque
        return out


def test_the_directive_map_turns_a_convex_response_into_a_line(demos):
    from bimode_edu.learning.fidelity import directive_map
    from bimode_edu.task.directives import interpolate_command

    pace, press = (lambda z: 0.15 + 0.3 * z**2), (lambda z: z**3)
    policy = Shaped(demos, pace, press)
    out = directive_map(policy, demos, range(len(demos)))
    assert out["note"] == {}
    grid = np.asarray(out["grid"])
    for y in (0.25, 0.375, 0.625, 0.75):
        zt, zp = (
            interpolate_command(policy.commands, [np.interp(y, grid, out[a])] * 2, policy.levels)
            for a in ("temporal", "physical")
        )
        lo, hi = (0.0, 0.5) if y < 0.5 else (0.5, 1.0)
        w = (y - lo) / 0.5
        # force: a line between the levels' presses; pace: a line in stroke duration (1 / pace)
        assert press(zp[1]) == pytest.approx((1 - w) * press(lo) + w * press(hi), abs=0.01)
        line = (1 - w) / pace(lo) + w / pace(hi)
        assert 1 / pace(zt[0]) == pytest.approx(line, rel=0.02)
    assert np.interp(0.25, grid, out["physical"]) > 0.35  # z^3: far past the linear 0.25
    for axis in ("temporal", "physical"):  # every level stays where it is
        assert np.interp([0.0, 0.5, 1.0], grid, out[axis]) == pytest.approx([0.0, 0.5, 1.0])


def test_a_response_that_does_not_rise_keeps_the_linear_latent(demos):
    from bimode_edu.learning.fidelity import directive_map

    out = directive_map(Shaped(demos, lambda z: 0.2 + 0 * z, lambda z: z), demos, [0, 1, 2])
    assert out["temporal"] == out["grid"] and "do not rise" in out["note"]["temporal"]
    assert "physical" not in out["note"]


# The quick preset's seed-2 Baseline (issue 43): its pace's level displacements run from backward
# to forward (-0.0276, -0.0266, 0.0011 rad), so 1 / displacement is no line, and the map it wrote
# went down (0.5, 1.0, 0.89, ...); its loader then refused the checkpoint it had just written.
_BACKWARD_TO_FORWARD = [-0.0276, -0.0275, -0.0274, -0.0273, -0.0271, -0.0270, -0.0269, -0.0267]
_BACKWARD_TO_FORWARD += [-0.0266, -0.0275, -0.0282, -0.0284, -0.0275, -0.0228, 0.0046, 0.0066]
_BACKWARD_TO_FORWARD += [0.0011]


def test_a_pace_that_is_not_forward_at_every_level_keeps_the_linear_latent_and_says_why():
    from bimode_edu.learning.fidelity import MAP_GRID, map_from_response

    warp, note = map_from_response("temporal", np.array(_BACKWARD_TO_FORWARD), [0.0, 0.5, 1.0])
    assert np.array_equal(warp, MAP_GRID)
    assert note.startswith("level displacements [-0.0276, -0.0266, 0.0011] are not all forward")


def test_a_response_with_flat_stretches_still_gives_a_map_that_never_decreases():
    """``np.interp`` needs rising points: a response that dips and recovers (flat once made
    monotone) must still map every directive to a path position that never goes down."""
    from bimode_edu.learning.fidelity import map_from_response

    response = np.concatenate([np.linspace(0.1, 0.3, 9), [0.25, 0.2, 0.3, 0.3, 0.3, 0.5, 0.6, 0.9]])
    for axis in ("temporal", "physical"):
        warp, note = map_from_response(axis, response, [0.0, 0.5, 1.0])
        assert note is None and (np.diff(warp) >= 0).all(), (axis, warp)
        assert warp[[0, 8, 16]].tolist() == [0.0, 0.5, 1.0]


def test_every_published_policys_map_is_what_its_stored_responses_give():
    """The map's rule as it stands reproduces, bit for bit, each published policy's map from the
    responses stored beside it: a retraining would write the same map."""
    import json
    from pathlib import Path

    from bimode_edu.learning.fidelity import map_from_response

    folders = sorted((Path(__file__).parents[1] / "book/results/cpu/policies").glob("*-cpu-*"))
    assert len(folders) == 12
    for folder in folders:
        state = json.loads((folder / "config.json").read_text())["checkpoint"]
        dmap = state["directive_map"]
        for axis in ("temporal", "physical"):
            response, grid = np.array(dmap[f"{axis}_response"]), np.array(dmap["grid"])
            warp, _ = map_from_response(axis, response, state.get("levels", [0, 0.5, 1]), grid)
            assert np.array_equal(warp, np.array(dmap[axis])), (folder.name, axis)
