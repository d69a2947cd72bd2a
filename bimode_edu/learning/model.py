"""The Bi-MoDe policy: a CVAE action-chunking Transformer whose constrained latent z_c also
modulates every decoder layer through adaLN-Zero (paper, "Learning Model").

Shapes: B batch, k chunk, D model width; states and actions are 15-dimensional (angle, velocity,
torque of 5 joints), normalised.

* CVAE encoder: [CLS, state, action_1..action_k] -> mu, logvar of z = (z_c, z_u).
* Main encoder: [latent token, state token]; the latent token is proj(z_c), or proj(z_c, z_u) when
  ``use_zu`` (Factor B).
* Decoder (DETR style): k learned query (position) embeddings, one per chunk step; the residual
  stream starts from them rather than from zeros (a departure from DETR and ACT, see
  :meth:`BiModePolicy.decode`: with two memory tokens a zero start learns a flat chunk). Every
  layer's output is used by the next and the LAST layer's feeds the action head (a known pitfall
  of ACT's original code is to return the first layer's).
* adaLN-Zero (Factor A, ``decoder_conditioning``): one MLP maps z_c to a scale, shift and gate for
  each of the three sub-layers of every decoder layer; its output layer starts at zero, so at
  initialisation the modulated decoder computes exactly what the plain one does:
      h <- h + (1 + alpha) F((1 + gamma) LN(h) + beta)
  (the residual gate is 1 + alpha, not alpha: everything that depends on the observation enters
  the stream through the branches, and alpha alone would close every branch at initialisation,
  leaving the decoder's output the query embeddings, the same for every observation).
  Cross-attention modulates the queries only. Decoder LayerNorms carry no affine parameters in
  every configuration, so the ablation's configurations differ only in the two factors.
* Modifier heads: per constrained dimension s, an MLP (widths [3, 3]) maps z_c,s to a logit.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from ..runtime import presets

#: The 2 x 2 ablation (paper, "Ablation Design"): (decoder_conditioning, use_zu).
CONFIGURATIONS = {
    "baseline": (False, True),  # the action chunking baseline of Oishi et al.
    "no-zu": (False, False),
    "decoder-conditioned": (True, True),
    "bimode": (True, False),
}
#: Size presets (:mod:`~bimode_edu.runtime.presets`, where every preset setting lives).
PRESETS = presets.MODEL


def _check_field(name: str, kind: str, value) -> None:
    """One field against its annotation: whole numbers >= 1, finite numbers >= 0, booleans,
    texts, positive widths; ``None`` only where the annotation allows it."""
    if value is None and "None" in kind:
        return
    if kind == "bool":
        ok, want = isinstance(value, bool), "True or False"
    elif kind == "int":
        ok = isinstance(value, int) and not isinstance(value, bool) and value >= 1
        want = "a positive integer"
    elif kind.startswith("float"):
        ok = (
            isinstance(value, (int, float))
            and not isinstance(value, bool)
            and math.isfinite(value)
            and value >= 0
        )
        want = "a finite number >= 0"
    elif kind == "str":
        ok, want = isinstance(value, str), "a text"
    else:  # tuple[int, ...]
        ok = all(isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in value)
        want = "positive widths"
    if not ok:
        raise ValueError(f"{name} = {value!r}: expected {want}")


def _field(default, help: str, **kw):
    """A :class:`PolicyConfig` field with its one-line description (``help``, shown by
    :meth:`PolicyConfig.describe` and by the command line's options)."""
    if isinstance(default, (list, tuple, dict)):
        return field(default_factory=lambda: type(default)(default), metadata={"help": help, **kw})
    return field(default=default, metadata={"help": help, **kw})


@dataclass
class PolicyConfig:
    """Every setting of one policy and its training, in sections; each field has its one-line
    description (:meth:`describe`), and every one is checked on construction.

    * **the ablation**: ``decoder_conditioning`` (Factor A), ``use_zu`` (Factor B);
    * **architecture**: sizes of the CVAE encoder, main encoder and decoder, and of the latents;
    * **training inputs**: departures from the paper against copycat inputs (``torque_noise``,
      ``velocity_scale_noise``, ``radius_shift``; all 0: the paper's inputs);
    * **loss and optimiser**: the paper's loss weights, AdamW, batch, steps;
    * **identity**: the configuration's name and size preset.

    :meth:`named` builds one of the four configurations at a preset
    (:mod:`~bimode_edu.runtime.presets`)."""

    # --- the ablation ------------------------------------------------------------------------
    decoder_conditioning: bool = _field(
        True, "Factor A: z_c modulates every decoder layer through adaLN-Zero"
    )
    use_zu: bool = _field(False, "Factor B: z_u joins z_c in the encoder's latent token")
    # --- architecture ------------------------------------------------------------------------
    state_dim: int = _field(15, "follower state: angle, velocity, torque of 5 joints")
    action_dim: int = _field(15, "leader state predicted per chunk step (the same 15)")
    chunk: int = _field(20, "k: leader states predicted per step (100 Hz steps)")
    d_model: int = _field(64, "D: token width")
    n_heads: int = _field(4, "attention heads (they divide d_model)")
    ffn: int = _field(256, "feed-forward width")
    cvae_layers: int = _field(2, "layers of the CVAE encoder")
    enc_layers: int = _field(2, "layers of the main encoder")
    dec_layers: int = _field(3, "layers of the decoder (the last one's output is used)")
    latent_c: int = _field(2, "dimensions of z_c: one per modifier (temporal, physical)")
    latent_u: int = _field(1, "dimensions of z_u (inferred and KL-regularised even when unused)")
    head_widths: tuple[int, ...] = _field((3, 3), "hidden widths of each modifier head's MLP")
    dropout: float = _field(0.1, "residual dropout on every sub-layer output in training")
    gate: str = _field(
        "one_plus_alpha", "adaLN's residual gate: one_plus_alpha (ours) or alpha (DiT's)"
    )
    # --- training inputs: departures from the paper against copycat inputs ---------------------
    # The follower's own torque and pace tell the press and the pace mid-stroke, and its posture
    # names the demonstration, so a policy can copy them and ignore its command (notebook 06;
    # chosen on held-out start poses, never on the evaluation's: engineering notes).
    torque_noise: float = _field(
        2.0, "std of the Gaussian noise on the decoder's torque inputs in training (normalised)"
    )
    velocity_scale_noise: float = _field(
        0.5, "log-std of a per-sample scale on the decoder's velocity inputs in training"
    )
    radius_shift: float = _field(
        0.004, "std of the wiping radius a training sample is moved to (m; data.augment)"
    )
    # --- loss and optimiser (the paper's Table I, but lr) ------------------------------------
    w_rec: float = _field(1.0, "weight of the L1 reconstruction loss")
    w_kl: float = _field(0.3, "weight of the KL of z to N(0, I)")
    w_kl_u: float | None = _field(
        None, "weight of z_u's KL alone (unset: w_kl, the paper's one weight for all of z)"
    )
    w_modi: float = _field(2.5, "weight of the modifier heads' BCE")
    lr: float = _field(1e-4, "AdamW learning rate")
    weight_decay: float = _field(1e-4, "AdamW weight decay")
    batch_size: int = _field(64, "samples per optimisation step")
    steps: int = _field(6000, "optimisation steps of one training run")
    # --- identity ------------------------------------------------------------------------------
    name: str = _field("bimode", "the configuration: baseline, no-zu, decoder-conditioned, bimode")
    preset: str = _field("cpu", "the size preset: quick, cpu or paper")

    def __post_init__(self) -> None:
        self.head_widths = tuple(self.head_widths)
        for f in fields(self):
            _check_field(f.name, f.type, getattr(self, f.name))
        if self.d_model % self.n_heads:
            raise ValueError(
                f"d_model = {self.d_model} is not divisible by n_heads = {self.n_heads}"
            )
        if self.gate not in ("one_plus_alpha", "alpha"):
            raise ValueError(f"gate = {self.gate!r}: expected 'one_plus_alpha' or 'alpha'")
        if self.gate == "alpha" and not self.decoder_conditioning:
            raise ValueError(
                "gate = 'alpha' needs decoder_conditioning: nothing would open the gates"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout = {self.dropout!r}: expected 0 <= dropout < 1")
        if self.name not in CONFIGURATIONS:
            raise ValueError(f"name = {self.name!r}: expected one of {sorted(CONFIGURATIONS)}")
        presets.check(self.preset)

    @classmethod
    def describe(cls, name: str) -> str:
        """The one-line description of field ``name``, with its default at the cpu preset."""
        f = {f.name: f for f in fields(cls)}[name]
        default = presets.MODEL["cpu"].get(name, f.default)
        return f.metadata["help"] + ("" if default is None else f" (default {default})")

    @classmethod
    def named(cls, name: str = "bimode", preset: str = "cpu", **overrides) -> PolicyConfig:
        """One of the four configurations at one size preset, e.g. ``named("baseline", "cpu")``."""
        if name not in CONFIGURATIONS:
            raise ValueError(f"configuration {name!r}: expected one of {sorted(CONFIGURATIONS)}")
        presets.check(preset)
        conditioning, use_zu = CONFIGURATIONS[name]
        return cls(
            decoder_conditioning=conditioning,
            use_zu=use_zu,
            name=name,
            preset=preset,
            **{**PRESETS[preset], **overrides},
        )

    def to_dict(self) -> dict:
        """The configuration as stored in checkpoints and hashed into cache keys. It keeps the
        layout of the published runs: a field newer than them (``w_kl_u``) is written only when
        set, and the retired ``extra`` (an untyped escape hatch, always empty) is still written
        empty, so that every stored configuration and every key keeps its value."""
        d = asdict(self)
        d["head_widths"] = list(self.head_widths)
        if d["w_kl_u"] is None:
            del d["w_kl_u"]
        d["extra"] = {}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> PolicyConfig:
        """A stored configuration (:meth:`to_dict`), checked: unknown fields are refused."""
        d = dict(d)
        if d.pop("extra", {}) not in ({}, None):
            raise ValueError("policy config field 'extra' is retired: it must be empty")
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown policy config fields {sorted(unknown)}")
        return cls(**d)


class Modulation(NamedTuple):
    """adaLN-Zero's conditioning of one decoder sub-layer, each (B, D): the norm's output is
    scaled and shifted, the sub-layer's residual branch multiplied by its gate (DiT's names)."""

    shift: torch.Tensor
    scale: torch.Tensor
    gate: torch.Tensor


#: The decoder sub-layers adaLN-Zero conditions, in the order of their rows of the modulation.
MODULATED_SUBLAYERS = ("self_attention", "cross_attention", "ffn")
#: Modulation vectors per decoder layer: (shift, scale, gate) x 3 sub-layers = 9.
MODULATION_ROWS = len(Modulation._fields) * len(MODULATED_SUBLAYERS)


def split_modulation(mod: torch.Tensor) -> list[Modulation]:
    """One decoder layer's modulation (B, 9, D) -> a :class:`Modulation` per sub-layer of
    :data:`MODULATED_SUBLAYERS`: rows 3 i, 3 i + 1, 3 i + 2 are shift, scale and gate."""
    rows = len(Modulation._fields)
    return [
        Modulation(*mod[:, rows * i : rows * (i + 1)].unbind(1))
        for i in range(len(MODULATED_SUBLAYERS))
    ]


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """(1 + scale) x + shift, broadcast over the token axis: x (B, k, D), shift/scale (B, D)."""
    return x * (1 + scale[:, None]) + shift[:, None]


def _sinusoid(n: int, d: int) -> torch.Tensor:
    pos = torch.arange(n, dtype=torch.float32)[:, None]
    div = torch.exp(torch.arange(0, d, 2, dtype=torch.float32) * (-math.log(10000.0) / d))
    out = torch.zeros(n, d)
    out[:, 0::2] = torch.sin(pos * div)
    out[:, 1::2] = torch.cos(pos * div)[:, : d // 2]
    return out


class Attention(nn.Module):
    """Multi-head attention through ``F.scaled_dot_product_attention``: queries (B, Sq, D) attend
    to keys (B, Sk, D) and values (B, Sk, D); ``pad`` (B, Sk) True marks keys to ignore. Leaner
    than ``nn.MultiheadAttention`` on a CPU (fewer checks and copies per call)."""

    def __init__(self, d: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.q, self.k, self.v, self.out = (nn.Linear(d, d) for _ in range(4))

    def forward(self, q, k, v, pad=None):
        b, sq, d = q.shape

        def split(x):  # (B, S, D) -> (B, heads, S, D / heads)
            return x.view(b, x.shape[1], self.heads, d // self.heads).transpose(1, 2)

        mask = None if pad is None else ~pad[:, None, None, :]  # True = may attend
        y = F.scaled_dot_product_attention(
            split(self.q(q)), split(self.k(k)), split(self.v(v)), attn_mask=mask
        )
        return self.out(y.transpose(1, 2).reshape(b, sq, d))


class EncoderLayer(nn.Module):
    """Pre-norm Transformer encoder layer (affine LayerNorms, no modulation). Dropout acts on each
    sub-layer's output before the residual sum ("residual dropout", Vaswani et al. 2017, 5.4)."""

    def __init__(self, d: int, heads: int, ffn: int, dropout: float) -> None:
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.attn = Attention(d, heads)
        self.mlp = nn.Sequential(nn.Linear(d, ffn), nn.GELU(), nn.Linear(ffn, d))
        self.drop = nn.Dropout(dropout)

    def forward(self, x, pos, pad=None):  # x (B, S, D), pos (S, D), pad (B, S) True = ignore
        h = self.norm1(x)
        q = h + pos
        x = x + self.drop(self.attn(q, q, h, pad))
        return x + self.drop(self.mlp(self.norm2(x)))


class DecoderLayer(nn.Module):
    """DETR decoder layer with adaLN-Zero hooks: LayerNorms without affine parameters; each of the
    three sub-layers takes (shift, scale, gate) from the caller (zeros when unmodulated). Residual
    dropout as in :class:`EncoderLayer`."""

    def __init__(self, d: int, heads: int, ffn: int, dropout: float, gate: str) -> None:
        super().__init__()
        self.norms = nn.ModuleList(nn.LayerNorm(d, elementwise_affine=False) for _ in range(3))
        self.self_attn = Attention(d, heads)
        self.cross_attn = Attention(d, heads)
        self.mlp = nn.Sequential(nn.Linear(d, ffn), nn.GELU(), nn.Linear(ffn, d))
        self.drop = nn.Dropout(dropout)
        self.one_plus = gate == "one_plus_alpha"

    def _gate(self, alpha):  # (B, D) -> (B, 1, D)
        return (1 + alpha if self.one_plus else alpha)[:, None]

    def forward(self, h, query_pos, memory, memory_pos, mod):
        """h (B, k, D) -> (B, k, D); ``mod`` (B, 9, D): :func:`split_modulation`'s layout."""
        sa, ca, ffn = split_modulation(mod)
        x = modulate(self.norms[0](h), sa.shift, sa.scale)
        q = x + query_pos
        h = h + self._gate(sa.gate) * self.drop(self.self_attn(q, q, x))
        x = modulate(self.norms[1](h), ca.shift, ca.scale)  # the queries only are modulated
        attn = self.cross_attn(x + query_pos, memory + memory_pos, memory)
        h = h + self._gate(ca.gate) * self.drop(attn)
        x = modulate(self.norms[2](h), ffn.shift, ffn.scale)
        return h + self._gate(ffn.gate) * self.drop(self.mlp(x))


class ModifierHead(nn.Module):
    """z_c,s (B, 1) -> logit (B, 1) through hidden widths (tanh: tiny layers do not die)."""

    def __init__(self, widths: tuple[int, ...]) -> None:
        super().__init__()
        layers, width = [], 1
        for w in widths:
            layers += [nn.Linear(width, w), nn.Tanh()]
            width = w
        self.net = nn.Sequential(*layers, nn.Linear(width, 1))

    def forward(self, z):
        return self.net(z)


class BiModePolicy(nn.Module):
    """The policy of :mod:`bimode_edu.learning.model` (see the module docstring)."""

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        c = self.config = config
        d = c.d_model
        self.n_latent = c.latent_c + c.latent_u
        # CVAE encoder.
        self.cvae_cls = nn.Parameter(torch.zeros(1, 1, d))
        self.cvae_state = nn.Linear(c.state_dim, d)
        self.cvae_action = nn.Linear(c.action_dim, d)
        self.register_buffer("cvae_pos", _sinusoid(c.chunk + 2, d), persistent=False)
        self.cvae_layers = nn.ModuleList(
            EncoderLayer(d, c.n_heads, c.ffn, c.dropout) for _ in range(c.cvae_layers)
        )
        self.cvae_norm = nn.LayerNorm(d)
        self.to_latent = nn.Linear(d, 2 * self.n_latent)  # mu, logvar
        # Main encoder: latent token + state token.
        self.latent_proj = nn.Linear(c.latent_c + (c.latent_u if c.use_zu else 0), d)
        self.state_proj = nn.Linear(c.state_dim, d)
        self.enc_pos = nn.Parameter(torch.zeros(2, d))
        self.enc_layers = nn.ModuleList(
            EncoderLayer(d, c.n_heads, c.ffn, c.dropout) for _ in range(c.enc_layers)
        )
        self.enc_norm = nn.LayerNorm(d)
        # Decoder.
        self.query_pos = nn.Parameter(torch.zeros(c.chunk, d))
        self.dec_layers = nn.ModuleList(
            DecoderLayer(d, c.n_heads, c.ffn, c.dropout, c.gate) for _ in range(c.dec_layers)
        )
        self.dec_norm = nn.LayerNorm(d)
        self.action_head = nn.Linear(d, c.action_dim)
        # adaLN-Zero: one MLP from z_c to MODULATION_ROWS (9) vectors per decoder layer.
        self.adaln = (
            nn.Sequential(
                nn.Linear(c.latent_c, d),
                nn.SiLU(),
                nn.Linear(d, c.dec_layers * MODULATION_ROWS * d),
            )
            if c.decoder_conditioning
            else None
        )
        self.heads = nn.ModuleList(ModifierHead(c.head_widths) for _ in range(c.latent_c))
        self.modulation_enabled = True  # False: bypass adaLN (the "modulation removed" check)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """All initialisation in one place: Xavier for linear maps, small normal embeddings,
        and the adaLN MLP's output layer at exactly zero."""
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        for p in (self.cvae_cls, self.enc_pos, self.query_pos):
            nn.init.normal_(p, std=0.02)
        if self.adaln is not None:
            nn.init.zeros_(self.adaln[-1].weight)
            nn.init.zeros_(self.adaln[-1].bias)

    # ---------------------------------------------------------------------------------- parts
    def encode_posterior(self, state, actions, pad=None):
        """CVAE encoder: state (B, 15), actions (B, k, 15), pad (B, k) -> mu, logvar (B, L)."""
        b = state.shape[0]
        tokens = torch.cat(
            [
                self.cvae_cls.expand(b, -1, -1),
                self.cvae_state(state)[:, None],
                self.cvae_action(actions),
            ],
            dim=1,
        )  # (B, k + 2, D)
        mask = None
        if pad is not None:
            mask = torch.cat([torch.zeros(b, 2, dtype=torch.bool, device=pad.device), pad], dim=1)
        x = tokens
        for layer in self.cvae_layers:
            x = layer(x, self.cvae_pos, mask)
        mu, logvar = self.to_latent(self.cvae_norm(x[:, 0])).chunk(2, dim=-1)
        return mu, logvar

    def modulation(self, z_c):
        """(B, dec_layers, 9, D): shift, scale, gate of each modulated sub-layer
        (:func:`split_modulation`); zeros without adaLN."""
        b, c = z_c.shape[0], self.config
        if self.adaln is None or not self.modulation_enabled:
            return torch.zeros(b, c.dec_layers, MODULATION_ROWS, c.d_model, device=z_c.device)
        return self.adaln(z_c).view(b, c.dec_layers, MODULATION_ROWS, c.d_model)

    def decode(self, state, z_c, z_u=None, return_hidden: bool = False):
        """Main encoder + decoder: state (B, 15), z_c (B, S), z_u (B, U) -> actions (B, k, 15)."""
        c = self.config
        latent = torch.cat([z_c, z_u], dim=-1) if c.use_zu else z_c
        memory = torch.stack([self.latent_proj(latent), self.state_proj(state)], dim=1)  # (B, 2, D)
        for layer in self.enc_layers:
            memory = layer(memory, self.enc_pos)
        memory = self.enc_norm(memory)
        mod = self.modulation(z_c)
        # The stream starts from the query embeddings, not from zeros (DETR's and ACT's "zero
        # target", with the queries added only to the attention inputs). Departure measured: with
        # proprioception only the memory is two tokens (latent, state), so from zeros no
        # sub-layer has content that depends on the chunk step (self-attention averages
        # identical values, cross-attention mixes two), the step reaches the output only
        # through two attention weights per head, and the cpu preset learned a flat chunk, one
        # point per 0.5 s (fidelity.chunk_fidelity ~0.01; N(0, 1) queries as in ACT: ~0.07).
        h = self.query_pos.expand(state.shape[0], -1, -1)  # (B, k, D)
        for i, layer in enumerate(self.dec_layers):
            h = layer(h, self.query_pos, memory, self.enc_pos, mod[:, i])
        actions = self.action_head(self.dec_norm(h))
        return (actions, h) if return_hidden else actions

    def corrupt(self, state):
        """The decoder path's training input (see :class:`PolicyConfig`): state (B, 15) with its
        velocity dimensions (5:10) scaled by exp(N(0, velocity_scale_noise^2)) per sample and
        Gaussian noise of std ``torque_noise`` on its reaction-torque dimensions (10:15)."""
        c = self.config
        n = c.state_dim // 3
        if c.velocity_scale_noise:
            scale = torch.exp(c.velocity_scale_noise * torch.randn_like(state[:, :1]))  # (B, 1)
            state = torch.cat([state[:, :n], state[:, n : 2 * n] * scale, state[:, 2 * n :]], 1)
        if not c.torque_noise:
            return state
        std = torch.zeros(c.state_dim, device=state.device)
        std[2 * n :] = c.torque_noise
        return state + torch.randn_like(state) * std  # (B, 15) draws, as measured

    def modifier_logits(self, z_c):
        """(B, S) logits, one head per constrained dimension."""
        return torch.cat([head(z_c[:, s : s + 1]) for s, head in enumerate(self.heads)], dim=1)

    # ------------------------------------------------------------------------------- training
    def forward(self, state, actions, pad=None):
        """Training pass: the posterior's z (sampled) conditions the decoder. Returns a dict."""
        mu, logvar = self.encode_posterior(state, actions, pad)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar) if self.training else mu
        z_c, z_u = z[:, : self.config.latent_c], z[:, self.config.latent_c :]
        return {
            "actions": self.decode(self.corrupt(state) if self.training else state, z_c, z_u),
            "mu": mu,
            "logvar": logvar,
            "logits": self.modifier_logits(z_c),
        }

    @torch.no_grad()
    def act(self, state, z_c, z_u=None):
        """Inference: follower state (B, 15), latent command z_c (B, S) -> (B, k, 15); z_u = 0
        (the paper's inference, the prior's mean) unless given (B, latent_u)."""
        if z_u is None:
            z_u = torch.zeros(state.shape[0], self.config.latent_u, device=state.device)
        return self.decode(state, z_c, z_u)


def losses(model: BiModePolicy, batch: dict) -> dict[str, torch.Tensor]:
    """L1 over valid (non-padded) steps, KL of the whole z to N(0, I), BCE of the modifier heads."""
    c = model.config
    out = model(batch["state"], batch["actions"], batch["pad"])
    valid = (~batch["pad"]).unsqueeze(-1).float()  # (B, k, 1)
    rec = ((out["actions"] - batch["actions"]).abs() * valid).sum() / (
        valid.sum() * c.action_dim
    ).clamp(min=1.0)
    mu, logvar = out["mu"], out["logvar"]
    per_dim = -0.5 * (1 + logvar - mu.pow(2) - logvar.exp())  # (B, latent_c + latent_u)
    if c.w_kl_u is None:  # one weight for the whole z (the paper's)
        kl = per_dim.sum(dim=1).mean()
        kl_term = c.w_kl * kl
    else:  # z_c and z_u weighted apart
        kl_c = per_dim[:, : c.latent_c].sum(dim=1).mean()
        kl_u = per_dim[:, c.latent_c :].sum(dim=1).mean()
        kl, kl_term = kl_c + kl_u, c.w_kl * kl_c + c.w_kl_u * kl_u
    modi = F.binary_cross_entropy_with_logits(out["logits"], batch["labels"], reduction="none")
    modi = modi.sum(dim=1).mean()
    total = c.w_rec * rec + kl_term + c.w_modi * modi
    return {"loss": total, "rec": rec, "kl": kl, "modi": modi}


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
