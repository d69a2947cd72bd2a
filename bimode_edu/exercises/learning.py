"""Exercises of notebook 04 (the model: adaLN-Zero) and 05 (training: chunks, latent commands)."""

from __future__ import annotations

import numpy as np
import torch

from ..learning.model import DecoderLayer, modulate
from ..learning.train import level_medians
from .checker import Case, Exercise, compare_cases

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
]

MODULATE = Exercise(
    id="4.1",
    title="adaLN's modulate",
    kind="implement",
    teaches="(1 + scale) LN(h) + shift, per sample, broadcast over the chunk's tokens",
    check_answer=lambda fn: compare_cases(
        lambda *a: np.asarray(fn(*a)), _modulate_reference, MODULATE_CASES, rtol=1e-5, atol=1e-6
    ),
    hint="x is (B, k, D) and shift, scale are (B, D): give them a token axis (shift[:, None]) "
    "and scale by 1 + scale, not by scale (with the zero-initialised MLP, scale starts at 0)",
    reference=_modulate_reference,
)


# --- 4.2 predict: the identity at initialisation --------------------------------------------------
def _identity_check(answer, measured=None):
    if measured is None:
        raise NotImplementedError
    if abs(float(answer) - float(measured)) > 1e-6:
        return "the largest |modulated - plain| output at initialisation", float(measured), answer
    return None


IDENTITY_PREDICTION = Exercise(
    id="4.2",
    title="adaLN-Zero at initialisation",
    kind="predict",
    teaches="a zero-initialised conditioning MLP makes the modulated decoder the plain one",
    check_answer=_identity_check,
    hint="the MLP's output layer starts at zero, so every shift, scale and gate is 0: "
    "(1 + 0) LN(h) + 0 and a gate of 1 + 0",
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
]

GATED_RESIDUAL = Exercise(
    id="4.3",
    title="the residual gate",
    kind="implement",
    teaches="why the gate is 1 + alpha: the DETR decoder's stream must not start closed",
    check_answer=lambda fn: compare_cases(
        lambda *a: np.asarray(fn(*a)), _residual_reference, RESIDUAL_CASES, rtol=1e-5, atol=1e-6
    ),
    hint="h + (1 + alpha) branch, alpha broadcast over the tokens: DiT's alpha alone would "
    "shut every branch at initialisation and leave only the query embeddings",
    reference=_residual_reference,
)


# --- 5.1 the latent commands ----------------------------------------------------------------------
def _commands_reference(z, labels):
    return level_medians(torch.as_tensor(z), torch.as_tensor(labels)).numpy()


def _posterior(n: int, skew: bool):
    """n samples (a multiple of 3, an odd number per level: the median is one sample, as in
    torch's median) with labels on both axes."""
    rng = np.random.default_rng(2)
    levels = np.repeat([0.0, 0.5, 1.0], n // 3)
    labels = np.stack([rng.permutation(levels), rng.permutation(levels)], axis=1)
    z = 2.0 * labels - 1.0 + 0.1 * rng.standard_normal((n, 2))
    if skew:  # a few far-off samples: the median ignores them, the mean does not
        z[:5] += 25.0
    return z.astype(np.float32), labels.astype(np.float32)


COMMAND_CASES = [
    Case(_posterior(45, False), "45 samples, both axes"),
    Case(_posterior(63, True), "63 samples with five outliers"),
]

LATENT_COMMANDS = Exercise(
    id="5.1",
    title="the latent commands",
    kind="implement",
    teaches="a level's command is the median posterior-mean z_c of its training samples",
    check_answer=lambda fn: compare_cases(
        lambda *a: np.asarray(fn(*a), dtype=float), _commands_reference, COMMAND_CASES, 1e-5, 1e-6
    ),
    hint="for axis s and level v: the samples whose label on THAT axis (labels[:, s]) is v, "
    "then the median of z[:, s] over them (not the mean: a few far-off samples would move it); "
    "return (2, 3): axes by levels 0, 0.5, 1",
    reference=_commands_reference,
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
]


def _chunk_check(fn):
    def padded_only(leader, t, k):  # what is under the padding does not matter
        chunk, pad = fn(leader, t, k)
        chunk, pad = np.asarray(chunk, dtype=float), np.asarray(pad, dtype=bool)
        ref_chunk, _ = _chunk_reference(leader, t, k)
        if chunk.shape == ref_chunk.shape and pad.shape == (k,):
            chunk = np.where(pad[:, None], ref_chunk, chunk)
        return chunk, pad

    return compare_cases(padded_only, _chunk_reference, CHUNK_CASES)


TARGET_CHUNK = Exercise(
    id="5.2",
    title="the target chunk of one step",
    kind="implement",
    teaches="the policy at step t predicts the leader's NEXT k states, padded past the end",
    check_answer=_chunk_check,
    hint="rows t+1 .. t+k (not t .. t+k-1: the state at t is the input, the chunk is its future); "
    "pad marks the rows at or past the episode's length",
    reference=_chunk_reference,
)

EXERCISES = [MODULATE, IDENTITY_PREDICTION, GATED_RESIDUAL, LATENT_COMMANDS, TARGET_CHUNK]
