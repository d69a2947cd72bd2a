"""Every exercise's cells: the prompt (markdown), the student's stub, the reference solution and
the check call. The notebooks hold the prompt and the stub with its check (a test keeps them the
same as here); ``bimode-edu exercises solve`` swaps each stub for its solution."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Cells:
    prompt: str  # markdown, after the heading "Exercise N.M"
    stub: str  # the code a student completes
    solution: str  # the reference solution of the same code
    check: str  # the check line(s), unchanged in both versions


CELLS: dict[str, Cells] = {
    "1.1": Cells(
        prompt="Implement one 1 kHz step of the pseudo-derivative $g s/(s+g)$ of the encoder "
        "angle, discretised by backward Euler as in `bimode_edu.control.observers`: it returns "
        "the filter's new state $\\mathrm{lp}$ (rad) and the velocity estimate (rad/s).",
        stub='''def velocity_step(lp, theta, g, dt):
    """New low-pass state (rad) and velocity (rad/s) from the state lp, the angle theta (rad),
    the cutoff g (rad/s) and the period dt (s)."""
    raise NotImplementedError  # your code here''',
        solution='''def velocity_step(lp, theta, g, dt):
    """New low-pass state (rad) and velocity (rad/s) from the state lp, the angle theta (rad),
    the cutoff g (rad/s) and the period dt (s)."""
    a = 1.0 / (1.0 + g * dt)
    lp = a * lp + (1.0 - a) * theta
    return lp, g * (theta - lp)''',
        check='check("1.1", velocity_step)',
    ),
    "1.2": Cells(
        prompt="Implement one step of the torque observer both arms run (the DOB with $u = "
        "\\tau_{ref}$, the RFOB with $u = \\tau_{ref} - G - D\\dot\\theta$): "
        "$\\hat\\tau = \\frac{g}{s+g}[u + J_n g \\dot\\theta] - J_n g \\dot\\theta$.",
        stub='''def observer_step(lp, u, velocity, jn, g, dt):
    """New filter state (Nm) and torque estimate (Nm) from the state lp, the input torque u (Nm),
    the velocity (rad/s), the nominal inertia jn (kg m^2), the cutoff g and the period dt."""
    raise NotImplementedError  # your code here''',
        solution='''def observer_step(lp, u, velocity, jn, g, dt):
    """New filter state (Nm) and torque estimate (Nm) from the state lp, the input torque u (Nm),
    the velocity (rad/s), the nominal inertia jn (kg m^2), the cutoff g and the period dt."""
    a = 1.0 / (1.0 + g * dt)
    momentum = jn * g * velocity
    lp = a * lp + (1.0 - a) * (u + momentum)
    return lp, lp - momentum''',
        check='check("1.2", observer_step)',
    ),
    "1.3": Cells(
        prompt="Write the follower's half of the four-channel law (the gains already hold "
        "$J_n/2$): the torque command from both arms' angles and velocities, both reaction "
        "torques and the follower's disturbance estimate.",
        stub='''def follower_command(kp, kd, kf, th_l, th_f, v_l, v_f, tau_l, tau_f, dis_f):
    """The follower's torque command (Nm) before saturation: angles th (rad), velocities v
    (rad/s), reaction torques tau and the disturbance estimate dis_f (Nm)."""
    raise NotImplementedError  # your code here''',
        solution='''def follower_command(kp, kd, kf, th_l, th_f, v_l, v_f, tau_l, tau_f, dis_f):
    """The follower's torque command (Nm) before saturation: angles th (rad), velocities v
    (rad/s), reaction torques tau and the disturbance estimate dis_f (Nm)."""
    return kp * (th_l - th_f) + kd * (v_l - v_f) - kf * (tau_l + tau_f) + dis_f''',
        check='check("1.3", follower_command)',
    ),
    "1.4": Cells(
        prompt="Before running the sweep below: as the observer cutoff "
        "rises from 20 to 150 rad/s, does the follower's worst tracking RMS **rise** or "
        "**fall**? Write your answer first; the check after the sweep compares it with the "
        "measurement.",
        stub='tracking_prediction = ...  # "rises" or "falls"',
        solution='tracking_prediction = "falls"',
        check='check("1.4", tracking_prediction, sweep=sweep)',
    ),
    "2.1": Cells(
        prompt="Write a stroke counter for a Joint1 trace (rad): a stroke is one end to the "
        "other and back, from whichever end the trace starts at. The swing's ends are the "
        "trace's 1st and 99th percentiles (a glitch cannot move them). Count midline crossings "
        "with hysteresis, so that tremor cannot fake one (the library's `detect_strokes` is the "
        "reference).",
        stub='''def count_strokes(time, joint1):
    """The number of complete strokes in the trace joint1 (T,) rad at times time (T,) s."""
    raise NotImplementedError  # your code here''',
        solution='''def count_strokes(time, joint1):
    """The number of complete strokes in the trace joint1 (T,) rad at times time (T,) s."""
    lo, hi = np.percentile(joint1, [1, 99])  # the ends: a glitch cannot move them
    if (hi - lo) / 2 < 0.05:  # a swing this small is no stroke
        return 0
    mid, h = (hi + lo) / 2, 0.25 * (hi - lo) / 2
    x = joint1 if joint1[0] <= mid else 2 * mid - joint1  # mirrored if it starts at the upper end
    side, returns = -1, 0  # now it starts at the lower end
    for v in x:
        if side < 0 and v > mid + h:
            side = 1  # out
        elif side > 0 and v < mid - h:
            side = -1  # and back: one more stroke
            returns += 1
    return returns''',
        check='check("2.1", count_strokes)',
    ),
    "2.2": Cells(
        prompt="The operator strokes in 6 s at speed 0 and in 2 s at "
        "speed 1. How many seconds does one stroke take at speed 0.25? The cell below then "
        "runs a demonstration there.",
        stub="duration_prediction = ...  # seconds per stroke at y_temp = 0.25",
        solution="duration_prediction = 6.0 + (2.0 - 6.0) * 0.25",
        check='check("2.2", duration_prediction, episode=quarter)',
    ),
    "3.1": Cells(
        prompt="Implement the physical feature: for each stroke, the median of Joint2's and of "
        "Joint3's torque over its samples, then one mean over strokes and joints.",
        stub='''def physical_feature(time, press_torques, boundaries):
    """Nm, from the follower's Joint2/3 torques (T, 2) at times (T,) s and the strokes'
    boundaries (n + 1,) s."""
    raise NotImplementedError  # your code here''',
        solution='''def physical_feature(time, press_torques, boundaries):
    """Nm, from the follower's Joint2/3 torques (T, 2) at times (T,) s and the strokes'
    boundaries (n + 1,) s."""
    medians = []
    for start, end in zip(boundaries[:-1], boundaries[1:]):
        inside = (time >= start) & (time < end)
        medians.append(np.median(press_torques[inside], axis=0))  # (2,): one per joint
    return float(np.mean(medians))''',
        check='check("3.1", physical_feature)',
    ),
    "3.2": Cells(
        prompt="Implement the reference line of one axis: the least-squares line $y = a x + b$ "
        "through the group means of the commanded levels, and $R$, the range of the individual "
        "trials' features.",
        stub='''def reference_line(levels, features):
    """(a, b, R) from each trial's commanded level (N,) and feature (N,)."""
    raise NotImplementedError  # your code here''',
        solution='''def reference_line(levels, features):
    """(a, b, R) from each trial's commanded level (N,) and feature (N,)."""
    levels, features = np.asarray(levels, float), np.asarray(features, float)
    x = np.unique(levels)
    y = np.array([features[levels == v].mean() for v in x])
    a = np.sum((x - x.mean()) * (y - y.mean())) / np.sum((x - x.mean()) ** 2)
    return a, y.mean() - a * x.mean(), features.max() - features.min()''',
        check='check("3.2", reference_line)',
    ),
    "3.3": Cells(
        prompt="Implement the paper's MDE between the reference line $(a, b)$ and a policy's "
        "line $(c, d)$, normalised by $R$.",
        stub='''def mde(a, b, c, d, R):
    """The modifier deviation error (dimensionless)."""
    raise NotImplementedError  # your code here''',
        solution='''def mde(a, b, c, d, R):
    """The modifier deviation error (dimensionless)."""
    return np.sqrt(((a - c) / R) ** 2 + ((b - d) / R) ** 2)''',
        check='check("3.3", mde)',
    ),
    "4.1": Cells(
        prompt="Implement adaLN's `modulate`: the normalised tokens `x` (B, k, D) scaled and "
        "shifted by one vector per sample, `shift` and `scale` (B, D).",
        stub='''def modulate(x, shift, scale):
    """(1 + scale) x + shift, per sample, over every token."""
    raise NotImplementedError  # your code here''',
        solution='''def modulate(x, shift, scale):
    """(1 + scale) x + shift, per sample, over every token."""
    return x * (1 + scale[:, None]) + shift[:, None]''',
        check='check("4.1", modulate)',
    ),
    "4.2": Cells(
        prompt="The conditioning MLP's output layer starts at zero. At "
        "initialisation, what is the largest difference between the decoder's output with "
        "adaLN-Zero and without it? The cell below measures it.",
        stub="identity_prediction = ...  # a number",
        solution="identity_prediction = 0.0",
        check='check("4.2", identity_prediction, measured=diff)',
    ),
    "4.3": Cells(
        prompt="Implement the decoder's gated residual: the stream `h` (B, k, D) plus the "
        "sub-layer's branch, gated by one `alpha` (B, D) per sample. Our gate is $1 + \\alpha$.",
        stub='''def gated_residual(h, branch, alpha):
    """The residual stream after one modulated sub-layer."""
    raise NotImplementedError  # your code here''',
        solution='''def gated_residual(h, branch, alpha):
    """The residual stream after one modulated sub-layer."""
    return h + (1 + alpha[:, None]) * branch''',
        check='check("4.3", gated_residual)',
    ),
    "5.1": Cells(
        prompt="Implement the latent commands: for each constrained dimension $s$ and each level "
        "(0, 0.5, 1), the median of the posterior means $z_{c,s}$ over the training samples "
        "whose label $y_s$ is that level (NaN where none is). For an even count, the median "
        "is the lower of the two middle values, as `torch.median` takes it.",
        stub='''def latent_commands(z, labels):
    """(2, 3) commands from posterior means z (N, 2) and labels (N, 2)."""
    raise NotImplementedError  # your code here''',
        solution='''def latent_commands(z, labels):
    """(2, 3) commands from posterior means z (N, 2) and labels (N, 2)."""
    z, labels = np.asarray(z, float), np.asarray(labels, float)
    out = np.full((z.shape[1], 3), np.nan)
    for s in range(z.shape[1]):
        for j, level in enumerate((0.0, 0.5, 1.0)):
            chosen = np.sort(z[np.abs(labels[:, s] - level) < 1e-6, s])
            if len(chosen):  # the lower of the two middle values for an even count
                out[s, j] = chosen[(len(chosen) - 1) // 2]
    return out''',
        check='check("5.1", latent_commands)',
    ),
    "5.2": Cells(
        prompt="Write what one training sample's target is: the chunk of the leader's states "
        "the policy at step `t` must predict, and which of its rows lie past the episode's end.",
        stub='''def target_chunk(leader, t, k):
    """(chunk (k, 15), pad (k,) bool) of step t from the leader's states (T, 15)."""
    raise NotImplementedError  # your code here''',
        solution='''def target_chunk(leader, t, k):
    """(chunk (k, 15), pad (k,) bool) of step t from the leader's states (T, 15)."""
    ahead = t + 1 + np.arange(k)  # the next k steps: t+1 .. t+k
    pad = ahead >= len(leader)
    return leader[np.minimum(ahead, len(leader) - 1)], pad''',
        check='check("5.2", target_chunk)',
    ),
    "6.1": Cells(
        prompt="Implement one step of temporal ensembling: the predictions that earlier chunks "
        "made for this step (oldest first), averaged with ACT's weights $w_i = e^{-m i}$, "
        "$i = 0$ for the oldest.",
        stub='''def ensemble_step(predictions, m):
    """The reference (15,) from the predictions (n, 15) for this step, oldest first."""
    raise NotImplementedError  # your code here''',
        solution='''def ensemble_step(predictions, m):
    """The reference (15,) from the predictions (n, 15) for this step, oldest first."""
    w = np.exp(-m * np.arange(len(predictions)))
    return (w[:, None] * predictions).sum(axis=0) / w.sum()''',
        check='check("6.1", ensemble_step)',
    ),
    "6.2": Cells(
        prompt="Implement the latent command of a directive between the levels: linear between "
        "the commands of the levels 0, 0.5 and 1 of one axis.",
        stub='''def command_between(commands, y):
    """z_c of one axis at directive y in [0, 1] from its three level commands."""
    raise NotImplementedError  # your code here''',
        solution='''def command_between(commands, y):
    """z_c of one axis at directive y in [0, 1] from its three level commands."""
    return float(np.interp(y, [0.0, 0.5, 1.0], commands))''',
        check='check("6.2", command_between)',
    ),
    "6.3": Cells(
        prompt="With the directive response of the published Bi-MoDe (measured "
        "above; `responses[0]` is training seed 0's), find the force directive at which the "
        "policy presses 0.30 Nm at moderate speed.",
        stub="force_for_030 = ...  # a directive in [0, 1]",
        solution="""curve = responses[0]["physical"]["curves"]["0.5"]  # training seed 0, speed 0.5
force_for_030 = float(np.interp(0.30, curve["mean"], curve["directive"]))""",
        check='check("6.3", force_for_030, response=responses[0])',
    ),
    "7.1": Cells(
        prompt="Sampling $z_u$ from its prior at inference, instead of "
        "setting it to 0: in which of the four configurations can that move the chunks at all? "
        "Name them (baseline, no-zu, decoder-conditioned, bimode).",
        stub="zu_prediction = ...  # e.g. {'bimode'}",
        solution='zu_prediction = {"baseline", "decoder-conditioned"}',
        check="""mismatch = {r["key"][:-3]: r for r in rows if r["key"].endswith("-s0")}  # seed 0
check("7.1", zu_prediction, mismatch=mismatch)""",
    ),
    "7.2": Cells(
        prompt="Implement a factor's main effect on a metric of the 2 × 2 ablation: its mean "
        "over the two configurations that have it minus the mean over the two that do not.",
        stub='''def main_effect(values, factor):
    """values: configuration -> metric; factor: "decoder_conditioning" or "use_zu"."""
    raise NotImplementedError  # your code here''',
        solution='''def main_effect(values, factor):
    """values: configuration -> metric; factor: "decoder_conditioning" or "use_zu"."""
    has = {"decoder_conditioning": {"decoder-conditioned", "bimode"},
           "use_zu": {"baseline", "decoder-conditioned"}}[factor]
    with_it = [v for k, v in values.items() if k in has]
    without = [v for k, v in values.items() if k not in has]
    return float(np.mean(with_it) - np.mean(without))''',
        check='check("7.2", main_effect)',
    ),
    "8.1": Cells(
        prompt="Implement the original MDE's two terms (Oishi et al.): the slope's and the "
        "intercept's deviation, each relative to the reference line's own value.",
        stub='''def original_terms(a, b, c, d):
    """(slope term, intercept term) of the original MDE."""
    raise NotImplementedError  # your code here''',
        solution='''def original_terms(a, b, c, d):
    """(slope term, intercept term) of the original MDE."""
    return abs(a - c) / abs(a), abs(b - d) / abs(b)''',
        check='check("8.1", original_terms)',
    ),
    "8.2": Cells(
        prompt="Design a level never demonstrated, speed 0.75: predict its stroke "
        "duration from the demonstrations' temporal reference line (`reference`), then compare "
        "with the unseen-level rollouts below.",
        stub="duration_at_075 = ...  # s per stroke",
        solution="""line = reference["temporal"]  # duration = a y + b
duration_at_075 = line.slope * 0.75 + line.intercept""",
        check='check("8.2", duration_at_075, reference=reference)',
    ),
    "8.3": Cells(
        prompt="The paper finds Bi-MoDe's temporal MDE below the "
        "baseline's. Does our Table II (above) show the same ordering of means? Answer yes or "
        "no from `record` (what the table was drawn from); this notebook's last section asks "
        "whether such a difference is resolved.",
        stub='ordering_prediction = ...  # "yes" or "no"',
        solution='''mde = {r["configuration"]: r["temporal"]["mde"]["mean"] for r in record["rows"]}
ordering_prediction = "yes" if mde["bimode"] < mde["baseline"] else "no"''',
        check='check("8.3", ordering_prediction, table=record)',
    ),
    "1.5": Cells(
        prompt="Close the loop on exercise 1.2: the cell runs both teleoperation experiments "
        "above, free motion and pressing on the block, with **your** `observer_step` as every DOB "
        "and RFOB of both arms (the library's pseudo-derivative and law around it), beside "
        "the same runs with the library's observers. The figure shows yours in blue over the "
        "library's in grey. It passes when your pair tracks and balances as the library's "
        "does: per joint, the free-motion tracking RMS, and in steady contact the RMS of "
        "$\\tau_l + \\tau_f$, the follower's reaction torque and the tracking RMS, each within "
        "5 % (and 0.05 mrad, 0.005 Nm) of the library's run. Nothing to write: run it once "
        "1.2 passes.",
        stub="""from bimode_edu.exercises.loops import pair_with

run = pair_with(observer_step=observer_step)  # your 1.2 in both arms' DOB and RFOB
run.figure()
plt.show()""",
        solution="""from bimode_edu.exercises.loops import pair_with

run = pair_with(observer_step=observer_step)  # your 1.2 in both arms' DOB and RFOB
run.figure()
plt.show()""",
        check='check("1.5", observer_step)',
    ),
    "1.6": Cells(
        prompt="Close the loop on exercise 1.3: the same two experiments with **your** "
        "`follower_command` as the follower's law (the library's observers and leader law "
        "around it). It passes when the follower tracks the leader and the contact balances as "
        "under the library's law: the same four measures per joint, within the same tolerance. "
        "A missing or wrong channel shows in the figure: tracking in free motion, the balance "
        "$\\tau_l + \\tau_f$ in contact.",
        stub="""from bimode_edu.exercises.loops import pair_with

run = pair_with(follower_law=follower_command)  # your 1.3 as the follower's law
run.figure()
plt.show()""",
        solution="""from bimode_edu.exercises.loops import pair_with

run = pair_with(follower_law=follower_command)  # your 1.3 as the follower's law
run.figure()
plt.show()""",
        check='check("1.6", follower_command)',
    ),
    "2.3": Cells(
        prompt="Close the loop on exercise 2.1: the cell runs **your** `count_strokes` on every "
        "demonstration of the dataset (the 45 of notebook 03; quick mode: 9), on the follower's"
        " 1 kHz Joint1 as recorded, beside the library's `detect_strokes`. It passes when your "
        "count equals the library's on every trial; the figure shows both counts per trial and "
        "the trace of the first trial where they differ.",
        stub="""from bimode_edu.exercises.loops import count_on_demonstrations

run = count_on_demonstrations(count_strokes)  # your 2.1 on every demonstration
run.figure()
plt.show()""",
        solution="""from bimode_edu.exercises.loops import count_on_demonstrations

run = count_on_demonstrations(count_strokes)  # your 2.1 on every demonstration
run.figure()
plt.show()""",
        check='check("2.3", count_strokes)',
    ),
    "3.4": Cells(
        prompt="Close the loop on exercise 3.1: the cell runs **your** `physical_feature` on every "
        "demonstration (45; quick mode 9), on its recorded torques and the library's first "
        "three strokes, and fits the physical reference line through your features. It passes "
        "when every trial's feature and that line's $a$, $b$ and $R$ equal the library's "
        "(within $10^{-6}$ relative); the figure draws your trials and line beside the "
        "library's.",
        stub="""from bimode_edu.exercises.loops import features_on_demonstrations

run = features_on_demonstrations(physical_feature)  # your 3.1 on every demonstration
run.figure()
plt.show()""",
        solution="""from bimode_edu.exercises.loops import features_on_demonstrations

run = features_on_demonstrations(physical_feature)  # your 3.1 on every demonstration
run.figure()
plt.show()""",
        check='check("3.4", physical_feature)',
    ),
    "3.5": Cells(
        prompt="Close the loop on exercise 3.2: the cell fits **your** `reference_line` to the "
        "demonstrations' features, on both axes (temporal by speed, physical by force), and "
        "draws your lines beside the library's. It passes when $a$, $b$ and $R$ of both axes "
        "equal the library's (within $10^{-6}$ relative): these are the lines every MDE in "
        "notebooks 06–08 is measured against.",
        stub="""from bimode_edu.exercises.loops import lines_of_demonstrations

run = lines_of_demonstrations(reference_line)  # your 3.2 on the demonstrations
run.figure()
plt.show()""",
        solution="""from bimode_edu.exercises.loops import lines_of_demonstrations

run = lines_of_demonstrations(reference_line)  # your 3.2 on the demonstrations
run.figure()
plt.show()""",
        check='check("3.5", reference_line)',
    ),
    "6.4": Cells(
        prompt="Close the loop on exercise 6.1: the cell runs one rollout of the published Bi-MoDe "
        "(fast and strong, seed 0; quick mode: 3 s of the quick preset's policy) with **your** "
        "`ensemble_step` turning the chunks into the leader reference (ACT's ensembling, $m = "
        "0.01$), beside the same rollout with the library's ensembling. It passes when your "
        "rollout completes the library's strokes (and succeeds as it does), the follower stays "
        "within 2 mrad of the library's at every tick, and both features match (0.02 s, 0.005 "
        "Nm).",
        stub="""from bimode_edu.exercises.loops import rollout_with

run = rollout_with(ensemble_step)  # your 6.1 ensembles the policy's chunks
run.figure()
plt.show()""",
        solution="""from bimode_edu.exercises.loops import rollout_with

run = rollout_with(ensemble_step)  # your 6.1 ensembles the policy's chunks
run.figure()
plt.show()""",
        check='check("6.4", ensemble_step)',
    ),
    "7.3": Cells(
        prompt="Close the loop on exercise 7.2: the cell applies **your** `main_effect` to the "
        "committed run's Table II (`book/results/cpu/table.json`, as `load_results` reads it): "
        "both factors on the task success rate, the two MDEs and the two slope ratios, as means"
        " and for each training seed. It passes when every main effect equals the library's; "
        "the figure draws yours beside the library's.",
        stub="""from bimode_edu.exercises.loops import effects_on_table

run = effects_on_table(main_effect)  # your 7.2 on the committed Table II
run.figure()
plt.show()""",
        solution="""from bimode_edu.exercises.loops import effects_on_table

run = effects_on_table(main_effect)  # your 7.2 on the committed Table II
run.figure()
plt.show()""",
        check='check("7.3", main_effect)',
    ),
}
