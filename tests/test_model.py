"""The policy: adaLN-Zero's identity at initialisation, the gate, shapes, the loss mask, gradients
reaching every decoder layer, and the configuration switches."""

from __future__ import annotations

import pytest
import torch

from bimode_edu.learning.model import CONFIGURATIONS, PRESETS, BiModePolicy, PolicyConfig, losses

B = 5


def _batch(c: PolicyConfig, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    pad = torch.zeros(B, c.chunk, dtype=torch.bool)
    pad[0, c.chunk // 2 :] = True
    return {
        "state": torch.randn(B, 15, generator=g),
        "actions": torch.randn(B, c.chunk, 15, generator=g),
        "pad": pad,
        "labels": torch.tensor([[0.0, 0.5], [1.0, 0.0], [0.5, 1.0], [0.0, 0.0], [1.0, 1.0]]),
    }


@pytest.mark.parametrize("name", sorted(CONFIGURATIONS))
def test_named_configurations_set_the_two_factors(name):
    c = PolicyConfig.named(name, "quick")
    assert (c.decoder_conditioning, c.use_zu) == CONFIGURATIONS[name]
    model = BiModePolicy(c)
    assert (model.adaln is not None) == c.decoder_conditioning
    assert model.latent_proj.in_features == c.latent_c + (c.latent_u if c.use_zu else 0)


def test_paper_preset_matches_the_papers_table():
    c = PolicyConfig.named("bimode", "paper")
    assert (c.enc_layers, c.dec_layers, c.d_model, c.ffn, c.n_heads) == (4, 4, 512, 2048, 8)
    assert (c.latent_c, c.latent_u, c.head_widths) == (2, 1, (3, 3))
    assert (c.w_rec, c.w_kl, c.w_modi, c.lr) == (1.0, 0.3, 2.5, 1e-4)


def test_bad_configs_are_named():
    with pytest.raises(ValueError, match="configuration 'bimodal'"):
        PolicyConfig.named("bimodal")
    with pytest.raises(ValueError, match="preset 'gpu'"):
        PolicyConfig.named("bimode", "gpu")
    with pytest.raises(ValueError, match="d_model = 30 is not divisible by n_heads = 4"):
        PolicyConfig(d_model=30, n_heads=4)
    with pytest.raises(ValueError, match="chunk = 0"):
        PolicyConfig(chunk=0)
    with pytest.raises(ValueError, match="unknown policy config fields"):
        PolicyConfig.from_dict({"d_model": 32, "layers": 3})


@pytest.mark.parametrize("preset", ["quick", "cpu"])
def test_adaln_zero_is_the_plain_decoder_at_initialisation_for_any_zc(preset):
    torch.manual_seed(0)
    model = BiModePolicy(PolicyConfig.named("bimode", preset)).eval()
    state = torch.randn(B, 15)
    for scale in (0.1, 1.0, 10.0):
        z_c = scale * torch.randn(B, 2)
        model.modulation_enabled = True
        with_mod = model.act(state, z_c)
        model.modulation_enabled = False
        without = model.act(state, z_c)
        assert torch.allclose(with_mod, without, atol=1e-6)
        assert with_mod.abs().max() > 1e-3  # and the decoder does compute something
    model.modulation_enabled = True


def test_alpha_gating_closes_the_decoder_at_initialisation():
    torch.manual_seed(0)
    c = PolicyConfig.named("bimode", "quick", gate="alpha")
    model = BiModePolicy(c).eval()
    state, z_c = torch.randn(B, 15), torch.randn(B, 2)
    z_u = torch.zeros(B, 1)
    actions, hidden = model.decode(state, z_c, z_u, return_hidden=True)
    # Every branch is closed: the stream holds only the query embeddings, whatever it is shown.
    assert torch.equal(hidden, model.query_pos.expand_as(hidden))
    other, _ = model.decode(torch.randn(B, 15), torch.randn(B, 2), z_u, return_hidden=True)
    assert torch.equal(actions, other)
    ours = BiModePolicy(PolicyConfig.named("bimode", "quick")).eval()
    mine, hidden = ours.decode(state, z_c, z_u, return_hidden=True)
    assert (hidden - ours.query_pos).abs().max() > 1e-3
    theirs, _ = ours.decode(torch.randn(B, 15), z_c, z_u, return_hidden=True)
    assert (mine - theirs).abs().max() > 1e-3  # the observation reaches the output
    with pytest.raises(ValueError, match="gate = 'alpha' needs decoder_conditioning"):
        PolicyConfig.named("baseline", "quick", gate="alpha")


@pytest.mark.parametrize("preset", ["quick", "cpu"])
def test_chunk_steps_differ_from_initialisation(preset):
    """The decoder's output varies along the chunk from the start, not only across inputs: its
    stream starts from the per-step query embeddings. From a zero stream (DETR, ACT) with two
    memory tokens the spread along the chunk is about 0.2-0.5 % of that across samples, and the
    cpu preset trained into a flat chunk."""
    torch.manual_seed(0)
    model = BiModePolicy(PolicyConfig.named("bimode", preset)).eval()
    with torch.no_grad():
        actions = model.act(torch.randn(64, 15), torch.randn(64, 2))  # (B, k, 15)
    along_chunk = actions.std(dim=1).mean()
    across_samples = actions.std(dim=0).mean()
    assert along_chunk > 0.05 * across_samples


def test_shapes():
    c = PolicyConfig.named("bimode", "quick")
    model = BiModePolicy(c)
    b = _batch(c)
    out = model(b["state"], b["actions"], b["pad"])
    assert out["actions"].shape == (B, c.chunk, 15)
    assert out["mu"].shape == out["logvar"].shape == (B, c.latent_c + c.latent_u)
    assert out["logits"].shape == (B, c.latent_c)
    assert model.act(b["state"], torch.zeros(B, 2)).shape == (B, c.chunk, 15)


def test_loss_ignores_padded_steps():
    c = PolicyConfig.named("bimode", "quick", dropout=0.0)
    model = BiModePolicy(c).eval()
    b = _batch(c)
    base = losses(model, b)["rec"]
    changed = {**b, "actions": b["actions"].clone()}
    changed["actions"][0, c.chunk // 2 :] += 100.0  # only padded steps of sample 0
    # The CVAE encoder masks padded tokens, so the posterior and the prediction are unchanged too.
    assert torch.allclose(losses(model, changed)["rec"], base, atol=1e-5)
    changed["actions"][0, 0] += 100.0  # a valid step
    assert losses(model, changed)["rec"] > base + 1.0


@pytest.mark.parametrize("name", ["bimode", "baseline"])
def test_every_decoder_layer_gets_a_gradient(name):
    torch.manual_seed(0)
    c = PolicyConfig.named(name, "quick")
    model = BiModePolicy(c)
    losses(model, _batch(c))["loss"].backward()
    for i, layer in enumerate(model.dec_layers):
        grads = [p.grad.abs().sum() for p in layer.parameters() if p.grad is not None]
        assert grads and sum(grads) > 0, f"decoder layer {i} receives no gradient"
    if model.adaln is not None:  # the zero-initialised output layer learns from the first step
        assert model.adaln[-1].weight.grad.abs().sum() > 0


def test_zu_is_inferred_and_kl_regularised_even_when_left_out_of_the_token():
    c = PolicyConfig.named("bimode", "quick")
    assert not c.use_zu
    model = BiModePolicy(c)
    b = _batch(c)
    out = model(b["state"], b["actions"], b["pad"])
    z_u_mu, z_u_logvar = out["mu"][:, 2:], out["logvar"][:, 2:]
    assert z_u_mu.shape == (B, 1)
    # The KL term holds z_u's share: it pulls z_u's posterior, so its parameters get a gradient.
    kl_u = (-0.5 * (1 + z_u_logvar - z_u_mu.pow(2) - z_u_logvar.exp())).sum(1).mean()
    total_kl = losses(model, b)["kl"]
    assert kl_u > 0 and total_kl >= kl_u - 1e-6
    model.zero_grad()
    losses(model, b)["kl"].backward()
    assert model.to_latent.weight.grad[2].abs().sum() > 0  # the z_u mean row
    assert model.to_latent.weight.grad[5].abs().sum() > 0  # the z_u log-variance row


def test_the_presets_grow_in_size_and_each_runs_a_training_step():
    sizes = {}
    for preset in PRESETS:
        config = PolicyConfig.named("bimode", preset)
        model = BiModePolicy(config)
        sizes[preset] = sum(p.numel() for p in model.parameters())
        if preset != "paper":  # a step of each small preset: shapes and a finite loss
            out = losses(model, _batch(config))
            assert torch.isfinite(out["loss"]), preset
    assert sizes["quick"] < sizes["cpu"] < sizes["paper"]
    assert 1e5 < sizes["cpu"] < 2e6  # "sized to train in minutes on two cores"
