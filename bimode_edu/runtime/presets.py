"""Every size preset in one place: the policy's size and training, the demonstrations a run
collects, how its policies are evaluated, and a training step's time for estimates.

``quick`` runs every stage in seconds (CI: a check, not a result), ``cpu`` is the default
(minutes per training on one core), ``paper`` the paper's scale (a GPU configuration). Why each
number is what it is: the engineering notes.
"""

from __future__ import annotations

#: Per preset, the :class:`~bimode_edu.learning.model.PolicyConfig` fields it sets (the rest
#: keep their defaults).
MODEL = {
    "paper": dict(
        d_model=512,
        n_heads=8,
        ffn=2048,
        cvae_layers=4,
        enc_layers=4,
        dec_layers=4,
        chunk=20,
        batch_size=32,
        steps=20000,
    ),
    "cpu": dict(
        d_model=64,
        n_heads=4,
        ffn=256,
        cvae_layers=2,
        enc_layers=2,
        dec_layers=3,
        chunk=50,
        batch_size=32,
        steps=6000,
        lr=3e-4,  # the paper's 1e-4 suits its 51 M parameters, not these 0.5 M (held-out L1)
    ),
    "quick": dict(
        d_model=32,
        n_heads=2,
        ffn=64,
        cvae_layers=1,
        enc_layers=1,
        dec_layers=2,
        chunk=10,
        batch_size=32,
        steps=60,
    ),
}
#: Demonstrations per condition a preset's run collects (9 conditions).
DEMOS_PER_CONDITION = {"quick": 1, "cpu": 5, "paper": 5}
#: Per preset, the :class:`~bimode_edu.evaluation.protocol.EvaluationSettings` of its runs: the
#: quick preset's untrained policies get one short rollout per condition.
EVALUATION = {
    "quick": dict(seeds=1, time_limit=4.0, batch="all"),
    "cpu": dict(seeds=5),
    "paper": dict(seeds=5),
}
#: A training step's wall time (s, one thread on this project's two-core machine): estimates
#: only, for the line that announces a training.
STEP_S = {"quick": 0.02, "cpu": 0.15}
#: One measurement of one policy (its 45 rollouts, or the unseen levels'), in wall seconds on one
#: core: estimates only (the cpu figure from a full run's evaluate stage on a two-core AMD EPYC,
#: 229 s for 12 policies two at a time).
EVALUATE_S = {"quick": 1.0, "cpu": 40.0}


def check(preset: str) -> str:
    """``preset`` if it is one, else a ValueError naming the presets."""
    if preset not in MODEL:
        raise ValueError(f"preset {preset!r}: expected one of {sorted(MODEL)}")
    return preset
