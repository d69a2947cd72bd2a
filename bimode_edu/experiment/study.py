"""The ablation that teaches: the training inputs as a third factor, intervals over training
seeds, and a z_u that carries information (``bimode-edu reproduce --study``).

Two studies beside the 2 x 2 ablation of :mod:`~bimode_edu.experiment.reproduce`:

* ``inputs``: the four configurations trained with the paper's inputs (the follower's recorded
  state as it is) and with ours (noise on the torque inputs, a scale on the velocity inputs, a
  shift of the wiping radius: the departures against copycat inputs), on the same code, dataset
  and evaluation protocol, :data:`STUDY_SEEDS` training seeds each;
* ``zu``: the decoder-conditioned configuration (Bi-MoDe's decoder, with z_u) trained with z_u's
  KL weight :data:`ZU_KL_WEIGHTS` (the paper's 0.3, then decades below it, chosen before any
  measurement), its posterior measured, and its rollouts with z_u = 0 (the paper's inference) and
  with z_u drawn from the prior, the mismatch the paper's ablation assumes.

Every number comes from the cache (or the published study) and is reproducible with one command;
the intervals are in :mod:`~bimode_edu.evaluation.stats`.
"""

from __future__ import annotations

from ..learning.model import PolicyConfig

#: Training seeds per cell of the inputs study (the main ablation uses 0..2 of them).
STUDY_SEEDS = 5
#: The two settings of the training inputs: ours (PolicyConfig's defaults) and the paper's.
INPUTS = {
    "ours": {},
    "paper": {"torque_noise": 0.0, "velocity_scale_noise": 0.0, "radius_shift": 0.0},
}
#: z_u's KL weights of the zu study: the paper's (the same as z_c's), then decades below.
ZU_KL_WEIGHTS = (0.3, 0.03, 0.003)
ZU_CONFIGURATION = "decoder-conditioned"
ZU_SEEDS = 3
CONFIGURATIONS = ("baseline", "no-zu", "decoder-conditioned", "bimode")


def inputs_config(name: str, inputs: str, preset: str = "cpu") -> PolicyConfig:
    """One configuration trained with one setting of the training inputs."""
    return PolicyConfig.named(name, preset, **INPUTS[inputs])


def zu_config(w_kl_u: float, preset: str = "cpu") -> PolicyConfig:
    """The zu study's configuration at one z_u KL weight (the paper's 0.3: the default config)."""
    extra = {} if w_kl_u == PolicyConfig.w_kl else {"w_kl_u": w_kl_u}
    return PolicyConfig.named(ZU_CONFIGURATION, preset, **extra)


def study_runs(preset: str = "cpu") -> list[tuple[str, PolicyConfig, int]]:
    """Every training of both studies: (a label, its configuration, its seed), the inputs study
    first (seed-major), then the zu study."""
    runs = []
    for seed in range(STUDY_SEEDS):
        for inputs in INPUTS:
            for name in CONFIGURATIONS:
                runs.append(
                    (
                        f"{name} {inputs} inputs seed {seed}",
                        inputs_config(name, inputs, preset),
                        seed,
                    )
                )
    for w in ZU_KL_WEIGHTS:
        for seed in range(ZU_SEEDS):
            config = zu_config(w, preset)
            if any(c == config and s == seed for _, c, s in runs):
                continue  # w = 0.3 is the inputs study's own decoder-conditioned run
            runs.append((f"{ZU_CONFIGURATION} w_kl_u {w:g} seed {seed}", config, seed))
    return runs


def train_job(config: dict, seed: int, report=None) -> str:
    """Worker: one study training (cached, or trained; published when the policy is)."""
    from ..learning.train import ensure_policy

    return str(ensure_policy(PolicyConfig.from_dict(config), seed, progress=False, report=report))
