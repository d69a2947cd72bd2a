"""Exercises of notebook 04 (the model: adaLN-Zero) and 05 (training: chunks, latent commands)."""

from __future__ import annotations

import numpy as np
import torch

from ..learning.model import DecoderLayer, modulate
from ..learning.train import level_medians
from .checker import Case, Exercise, a_number, compare_cases

_G = torch.Generator().manual_seed(5)


def _t(*shape) -> torch.Tensor:
    return torch.randn(*shape, generator=_G)


# --- 4.1 modulate ---------------------------------------------------------------------------------
def _modulate_reference(x, shift, scale):
    return modulate(torch.as_tensor(x), torch.as_tensor(shift), torch.as_tensor(scale)).numpy()


MODULATE_CASES = [
    Case((_t(2, 3, 4), torch.zeros(2, 4), torch.zeros(2, 4)), "zero shift and scale: x itself"),
    Case((_t(2, 3, 4), _t(2, 4), torch.zeros(2, 4)), "a shift only"),
    Case((_t(2, 3, 4), _t(2, 4), _t(2, 4)), "shift and scale, one per sample, over 3 tokens"),
    Case((_t(3, 3, 4), _t(3, 4), _t(3, 4)), "as many samples as tokens (B = k = 3)"),
    Case((_t(1, 5, 2), _t(1, 2), _t(1, 2)), "one sample (B = 1) of 5 tokens"),
]


def _tensor(rng, *shape) -> torch.Tensor:
    return torch.as_tensor(rng.standard_normal(shape).astype(np.float32))


def _token_draws(rng):
    """Three (x or h (B, k, D), and two (B, D)) cases; half of them with B = k, where a missing
    token axis broadcasts without an error."""
    cases = []
    for _ in range(3):
        b, k, d = (int(v) for v in rng.integers(1, 6, 3))
        if rng.random() < 0.5:
            k = b
        args = (_tensor(rng, b, k, d), _tensor(rng, b, d), _tensor(rng, b, d))
        cases.append(Case(args, f"B = {b} samples, k = {k} tokens, D = {d}"))
    return cases


MODULATE_RETURNS = ("modulated tokens (B, k, D)",)
MODULATE = Exercise(
    id="4.1",
    title="adaLN's modulate",
    kind="implement",
    teaches="(1 + scale) LN(h) + shift, per sample, broadcast over the chunk's tokens",
    check_answer=lambda fn: compare_cases(
        fn,
        _modulate_reference,
        MODULATE_CASES,
        names=MODULATE_RETURNS,
        draw=_token_draws,
        key="4.1",
    ),
    hint="shift and scale have no token axis: give them one, so that they broadcast over the k "
    "tokens; and at initialisation scale is 0, yet x must come out unchanged: what multiplies x?",
    reference=_modulate_reference,
    returns=MODULATE_RETURNS,
)


# --- 4.2 predict: the identity at initialisation --------------------------------------------------
def _identity_check(answer, measured=None):
    if measured is None:
        raise NotImplementedError
    got = a_number(answer, "the largest difference of the outputs")
    if abs(got - float(measured)) > 1e-6:
        return "the largest |modulated - plain| output at initialisation", float(measured), got
    return None


IDENTITY_PREDICTION = Exercise(
    id="4.2",
    title="adaLN-Zero at initialisation",
    kind="predict",
    teaches="a zero-initialised conditioning MLP makes the modulated decoder the plain one",
    check_answer=_identity_check,
    hint="with the MLP's output layer at zero, what are every shift, scale and alpha? Put those "
    "into modulate and into the residual gate",
    reference=0.0,
)


# --- 4.3 the gated residual -----------------------------------------------------------------------
def _residual_reference(h, branch, alpha):
    layer = DecoderLayer(4, 1, 8, 0.0, "one_plus_alpha")
    h, branch, alpha = (torch.as_tensor(v) for v in (h, branch, alpha))
    return (h + layer._gate(alpha) * branch).numpy()


RESIDUAL_CASES = [
    Case((_t(2, 3, 4), _t(2, 3, 4), torch.zeros(2, 4)), "gate 0 (at initialisation)"),
    Case((_t(2, 3, 4), _t(2, 3, 4), _t(2, 4)), "a gate per sample"),
    Case((_t(3, 3, 4), _t(3, 3, 4), _t(3, 4)), "as many samples as tokens (B = k = 3)"),
    Case((_t(2, 3, 4), _t(2, 3, 4), -torch.ones(2, 4)), "alpha = -1: the branch shut"),
]


def _residual_draws(rng):
    """As 4.1's, with the branch (B, k, D) in the middle."""
    return [
        Case((c.args[0], _tensor(rng, *c.args[0].shape), c.args[2]), c.what)
        for c in _token_draws(rng)
    ]


RESIDUAL_RETURNS = ("residual stream (B, k, D)",)
GATED_RESIDUAL = Exercise(
    id="4.3",
    title="the residual gate",
    kind="implement",
    teaches="why the gate is 1 + alpha: the DETR decoder's stream must not start closed",
    check_answer=lambda fn: compare_cases(
        fn,
        _residual_reference,
        RESIDUAL_CASES,
        names=RESIDUAL_RETURNS,
        draw=_residual_draws,
        key="4.3",
    ),
    hint="as in 4.1, alpha needs a token axis; and the gate must be OPEN when alpha starts at 0: "
    "DiT's gate would shut every branch at initialisation, leaving only the query embeddings",
    reference=_residual_reference,
    returns=RESIDUAL_RETURNS,
)


# --- 5.1 the latent commands ----------------------------------------------------------------------
def _commands_reference(z, labels):
    return level_medians(torch.as_tensor(z), torch.as_tensor(labels)).numpy()


def _posterior(n: int, skew: bool, seed: int = 2, levels=None):
    """n samples (n / 3 per level, a multiple of 3 unless ``levels`` gives each sample's level)
    with labels on both axes."""
    rng = np.random.default_rng(seed)
    levels = np.repeat([0.0, 0.5, 1.0], n // 3) if levels is None else np.asarray(levels)
    labels = np.stack([rng.permutation(levels), rng.permutation(levels)], axis=1)
    z = 2.0 * labels - 1.0 + 0.1 * rng.standard_normal((len(levels), 2))
    if skew:  # a few far-off samples: the median ignores them, the mean does not
        z[:5] += 25.0
    return z.astype(np.float32), labels.astype(np.float32)


def _missing_level():
    """Axis 1 never at 0.5 (no demonstration had it): its command there is NaN."""
    z, labels = _posterior(30, False, seed=4)
    labels = labels.copy()
    labels[labels[:, 1] == 0.5, 1] = 1.0
    return z, labels


COMMAND_CASES = [
    Case(_posterior(45, False), "45 samples, both axes"),
    Case(_posterior(63, True), "63 samples with five outliers"),
    Case(_posterior(48, True, seed=3), "48 samples, 16 per level: an even count"),
    Case(_missing_level(), "no sample of level 0.5 on axis 1"),
    Case(
        _posterior(0, False, seed=5, levels=[0.0] * 4 + [0.5] * 7 + [1.0] * 2),
        "13 samples, 4, 7 and 2 per level",
    ),
]


def _command_draws(rng):
    cases = []
    for _ in range(3):
        n = int(rng.integers(6, 60))
        labels = rng.choice([0.0, 0.5, 1.0], (n, 2))
        if rng.random() < 0.3:  # one level missing on one axis
            axis, level = int(rng.integers(2)), float(rng.choice([0.0, 0.5, 1.0]))
            labels[labels[:, axis] == level, axis] = 1.0 if level != 1.0 else 0.0
        z = 2.0 * labels - 1.0 + 0.2 * rng.standard_normal((n, 2))
        z[rng.random((n, 2)) < 0.1] += 20.0  # outliers
        what = f"{n} samples"
        cases.append(Case((z.astype(np.float32), labels.astype(np.float32)), what))
    return cases


COMMAND_RETURNS = ("latent commands z_c (2 axes by 3 levels)",)
LATENT_COMMANDS = Exercise(
    id="5.1",
    title="the latent commands",
    kind="implement",
    teaches="a level's command is the median posterior-mean z_c of its training samples",
    check_answer=lambda fn: compare_cases(
        fn,
        _commands_reference,
        COMMAND_CASES,
        names=COMMAND_RETURNS,
        draw=_command_draws,
        key="5.1",
    ),
    hint="each axis on its own: choose the samples by their label on THAT axis, level by level, "
    "and take a median of that axis's z over them (a few far-off samples would move a mean); "
    "rows are axes, columns the levels 0, 0.5, 1",
    reference=_commands_reference,
    returns=COMMAND_RETURNS,
)


# --- 5.2 the target chunk -------------------------------------------------------------------------
def _chunk_reference(leader, t, k):
    """What ChunkDataset gives for step t: the leader's states t+1 .. t+k, padded past the end."""
    n = len(leader)
    ahead = t + 1 + np.arange(k)
    pad = ahead >= n
    rows = np.minimum(ahead, n - 1)
    chunk = np.asarray(leader)[rows]
    return chunk, pad


def _leader(n: int):
    return np.arange(n * 15, dtype=float).reshape(n, 15)


CHUNK_CASES = [
    Case((_leader(30), 0, 5), "the first step"),
    Case((_leader(30), 10, 5), "a step in the middle"),
    Case((_leader(30), 27, 5), "near the end: two steps padded"),
    Case((_leader(30), 29, 5), "the last step: every row padded"),
    Case((_leader(30), 24, 5), "exactly five steps left: none padded"),
    Case((_leader(30), 3, 10), "k = 10"),
    Case((_leader(30), 0, 40), "a chunk longer than the episode (k = 40 of 30 steps)"),
    Case((_leader(30), 12, 1), "k = 1"),
]


def _chunk_draws(rng):
    cases = []
    for _ in range(3):
        n, k = int(rng.integers(5, 60)), int(rng.integers(1, 20))
        t = int(rng.integers(max(n - k - 2, 0), n)) if rng.random() < 0.5 else int(rng.integers(n))
        leader = rng.standard_normal((n, 15))
        cases.append(Case((leader, t, k), f"step {t} of {n}, k = {k}"))
    return cases


def _chunk_check(fn):
    def padded_only(leader, t, k):  # what is under the padding does not matter
        ref_chunk, _ = _chunk_reference(leader, t, k)  # first: fn may change leader
        got = fn(leader, t, k)
        if not isinstance(got, (tuple, list)) or len(got) != 2:
            return got
        chunk, pad = got
        c, p = _plain(chunk), _plain(pad)
        if c is not None and p is not None and c.shape == ref_chunk.shape and p.shape == (k,):
            if c.dtype.kind in "iuf" and p.dtype.kind in "biu" and np.isin(p, (0, 1)).all():
                chunk = np.where(p.astype(bool)[:, None], ref_chunk.astype(c.dtype), c)
        return chunk, pad

    return compare_cases(
        padded_only,
        _chunk_reference,
        CHUNK_CASES,
        names=CHUNK_RETURNS,
        draw=_chunk_draws,
        key="5.2",
    )


def _plain(value) -> np.ndarray | None:
    """An array, a tensor or a list of numbers as a numpy array (what the mask may be laid
    over); None for anything else (text, ragged lists), which the comparison then names."""
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    if not isinstance(value, (np.ndarray, list, tuple)):
        return None
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):
        return None
    return a if a.dtype.kind in "biuf" else None


CHUNK_RETURNS = ("target chunk (k, 15)", "padding mask pad (k,)")


TARGET_CHUNK = Exercise(
    id="5.2",
    title="the target chunk of one step",
    kind="implement",
    teaches="the policy at step t predicts the leader's NEXT k states, padded past the end",
    check_answer=_chunk_check,
    hint="the state at step t is the policy's input, and its target is that state's future: "
    "which k rows come after t? Rows past the episode's last are padding: mark them, and fill "
    "them with anything of the right shape",
    reference=_chunk_reference,
    returns=CHUNK_RETURNS,
)

EXERCISES = [MODULATE, IDENTITY_PREDICTION, GATED_RESIDUAL, LATENT_COMMANDS, TARGET_CHUNK]
