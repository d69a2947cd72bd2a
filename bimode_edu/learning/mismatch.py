"""The train/inference mismatch of z_u (paper, "Ablation Design", Factor B), measured.

In training the decoder sees z_u drawn from the posterior q(z | s, a); at inference z_u is fixed
to the prior mean 0. This module decodes the same training samples both ways and reports how far
the predicted chunks move, beside the reconstruction errors, so the mismatch the paper argues
about becomes a number per configuration.
"""

from __future__ import annotations

import os

import numpy as np
import torch

from ..data.dataset import ChunkDataset, load_dataset
from ..task.directives import commands_at_levels
from .policy import load_policy


def _l1(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> float:
    """Mean |pred - target| over valid steps and all 15 dimensions (normalised units)."""
    return float(((pred - target).abs() * valid).sum() / (valid.sum() * pred.shape[-1]))


@torch.no_grad()
def zu_mismatch(
    checkpoint: str | os.PathLike, dataset: str | os.PathLike, samples: int = 512, seed: int = 0
) -> dict:
    """Decode ``samples`` training samples (B, k, 15) with z_u as in training and at inference
    (512 by default: each figure is then a mean over 512 x k x 15 values, about 2 s per
    checkpoint on one core where 2048 took 10).

    Returns, in normalised action units (std of each dimension): ``l1_training`` (z sampled
    from the posterior, as the loss sees it), ``l1_zu_zero`` (z_c the posterior mean, z_u = 0),
    ``l1_inference`` (z_c the level's latent command, z_u = 0: a rollout's conditions),
    ``shift`` (mean |chunk with sampled z_u - chunk with z_u = 0|), and the posterior's z_u
    statistics ``zu_mean_abs`` (|mu_u|) and ``zu_sigma``. Configurations without z_u have a
    shift of exactly 0.
    """
    model, normalizer, state = load_policy(checkpoint)
    demos = load_dataset(dataset)
    data = ChunkDataset(demos, state["train_episodes"], model.config.chunk, normalizer)
    g = torch.Generator().manual_seed(seed)
    idx = torch.randperm(len(data), generator=g)[:samples]
    b = data.batch(idx)
    c = model.config
    mu, logvar = model.encode_posterior(b["state"], b["actions"], b["pad"])
    sigma = torch.exp(0.5 * logvar)
    kl = -0.5 * (1 + logvar - mu.pow(2) - logvar.exp())  # (B, latent_c + latent_u)
    z = mu + torch.randn(mu.shape, generator=g) * sigma
    mu_c, mu_u = mu[:, : c.latent_c], mu[:, c.latent_c :]
    zeros = torch.zeros_like(mu_u)
    commands = torch.as_tensor(np.asarray(state["latent_commands"]), dtype=torch.float32)
    z_cmd = commands_at_levels(commands, b["labels"])  # (B, S)
    valid = (~b["pad"]).unsqueeze(-1).float()
    trained = model.decode(b["state"], z[:, : c.latent_c], z[:, c.latent_c :])
    sampled_u = model.decode(b["state"], mu_c, z[:, c.latent_c :])
    zero_u = model.decode(b["state"], mu_c, zeros)
    inference = model.decode(b["state"], z_cmd, zeros)
    return {
        "configuration": c.name,
        "uses_zu": c.use_zu,
        "samples": len(idx),
        "l1_training": _l1(trained, b["actions"], valid),
        "l1_zu_zero": _l1(zero_u, b["actions"], valid),
        "l1_inference": _l1(inference, b["actions"], valid),
        "shift": _l1(sampled_u, zero_u, valid),
        "zu_mean_abs": float(mu_u.abs().mean()),
        "zu_sigma": float(sigma[:, c.latent_c :].mean()),
        # What z_u carries: its KL to the prior (0: the posterior is the prior, z_u collapsed),
        # and how far its posterior mean moves from sample to sample (0: the same for all).
        "kl_u": float(kl[:, c.latent_c :].sum(dim=1).mean()),
        "kl_c": float(kl[:, : c.latent_c].sum(dim=1).mean()),
        "zu_spread": float(mu_u.std(dim=0).mean()) if len(mu_u) > 1 else 0.0,
        # The same per dimension of z_u (latent_u entries; empty without z_u).
        "kl_u_per_dim": kl[:, c.latent_c :].mean(dim=0).tolist(),
        "zu_spread_per_dim": mu_u.std(dim=0).tolist() if len(mu_u) > 1 else [],
    }
