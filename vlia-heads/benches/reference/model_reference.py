#!/usr/bin/env python3
"""PyTorch reference for `cargo bench -p vlia-heads --bench model` (vlia-heads/benches/model.rs).

The same VLIA model at the same sizes as the Rust presets, in eager PyTorch, float32, on
the CPU: a SigLIP vision tower, a linear projector and a Gemma decoder (PaliGemma), the
axis-bins intention head (2 tokens of 32 bins) decoded one token at a time after the
prefix, and the flow-matching action expert that attends, layer by layer, to the VLM's
keys and values. It times what the Rust bench times:

- one training step (the full loss, backward, AdamW with weight decay 0 at lr 1e-4) at
  batch 8 and 32;
- one inference call at batch 1 (the prefix, greedy decoding of the 2 intention tokens, 10
  Euler steps of the expert against the cached keys and values), split into prefix,
  intention and expert times;

with the same repetitions (one warm-up, then 10, or 3 for `small`'s training steps, or
`--reps N` as the bench's `-- --reps N`) and the same median (the upper one of an even
count, as the Rust bench's `v[len / 2]`); training steps also report their fastest
repetition, as the bench does.

Not part of CI. See README.md in this folder for the venv and the commands.

Every module below names the Rust source it mirrors; where the Rust code builds something
on the host (masks, random draws) the tensor shapes are the same, which is what costs.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import platform
import struct
import sys
import time
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

# Bench constants (vlia-heads/benches/model.rs).
HORIZON = 16
TEXT = 16
TEXT_VALID = 8
INTENTION_TOKENS = 2
BINS = 32
VOCAB = 64
EMBODIMENTS = 2
ACTION_DIM = 48  # vlia_core::UNIFIED_DIM
LR = 1e-4
EULER_STEPS = 10
LAMBDA_ACTION = 1.0
LAMBDA_INTENT = 0.1
INTENTION_DROPOUT = 0.1
# Burn's AdamWConfig defaults, which the bench keeps (the trainer uses b2 0.95, eps 1e-8;
# the cost is the same).
ADAM_BETAS = (0.9, 0.999)
ADAM_EPS = 1e-5

PRESETS = ["tiny", "tiny64", "base", "small"]

# Set from --sdpa: use F.scaled_dot_product_attention instead of the written-out
# attention of vlia-backbones/src/attention.rs.
USE_SDPA = False


# ---------------------------------------------------------------------------------------
# Sizes (vlia-backbones/src/paligemma.rs, siglip.rs, gemma.rs; vlia-heads/src/flow_expert.rs)


@dataclass
class SiglipConfig:
    image_size: int
    patch_size: int
    width: int
    depth: int
    mlp_dim: int
    num_heads: int
    layer_norm_eps: float = 1e-6

    def num_patches(self) -> int:
        return (self.image_size // self.patch_size) ** 2


@dataclass
class GemmaConfig:
    vocab_size: int
    width: int
    depth: int
    mlp_dim: int
    num_heads: int
    num_kv_heads: int
    head_dim: int
    rope_base: float = 10000.0
    norm_eps: float = 1e-6


@dataclass
class ExpertConfig:
    width: int
    depth: int
    mlp_dim: int
    num_heads: int
    num_kv_heads: int
    head_dim: int
    horizon: int
    num_embodiments: int
    action_dim: int = ACTION_DIM
    rope_base: float = 10000.0


@dataclass
class VliaConfig:
    vision: SiglipConfig
    decoder: GemmaConfig
    expert: ExpertConfig
    intention_tokens: int
    intention_classes: int
    text_len: int


def paligemma_preset(name: str, vocab: int) -> tuple[SiglipConfig, GemmaConfig]:
    """`PaliGemmaConfig::tiny/base/small` (positional arguments as in the Rust `new`)."""
    if name == "tiny":
        return SiglipConfig(32, 8, 48, 2, 96, 2), GemmaConfig(vocab, 64, 2, 128, 2, 1, 32)
    if name == "base":
        return SiglipConfig(64, 8, 96, 3, 384, 3), GemmaConfig(vocab, 128, 3, 512, 4, 1, 32)
    if name == "small":
        return SiglipConfig(64, 8, 192, 4, 768, 3), GemmaConfig(vocab, 256, 4, 1024, 4, 1, 64)
    raise ValueError(f"unknown preset {name}")


def expert_preset(name: str, horizon: int, embodiments: int) -> ExpertConfig:
    """`FlowExpertConfig::tiny/base/small`."""
    if name == "tiny":
        return ExpertConfig(32, 2, 64, 2, 1, 32, horizon, embodiments)
    if name == "base":
        return ExpertConfig(64, 3, 256, 4, 1, 32, horizon, embodiments)
    if name == "small":
        return ExpertConfig(128, 4, 512, 4, 1, 64, horizon, embodiments)
    raise ValueError(f"unknown preset {name}")


def bench_config(preset: str) -> VliaConfig:
    """`config` of benches/model.rs: `tiny64` is `tiny` at 64x64 images."""
    base = "tiny" if preset == "tiny64" else preset
    vision, decoder = paligemma_preset(base, VOCAB)
    if preset == "tiny64":
        vision.image_size = 64
    expert = expert_preset(base, HORIZON, EMBODIMENTS)
    return VliaConfig(vision, decoder, expert, INTENTION_TOKENS, BINS, TEXT)


# ---------------------------------------------------------------------------------------
# Pieces (vlia-backbones/src/attention.rs, rotary.rs, rms_norm.rs, activation.rs)


def split_heads(x: torch.Tensor, heads: int, head_dim: int) -> torch.Tensor:
    b, s, _ = x.shape
    return x.reshape(b, s, heads, head_dim).transpose(1, 2)


def merge_heads(x: torch.Tensor) -> torch.Tensor:
    b, h, s, d = x.shape
    return x.transpose(1, 2).reshape(b, s, h * d)


def repeat_kv(x: torch.Tensor, heads: int) -> torch.Tensor:
    """Grouped-query heads, materialised as Burn's `repeat_dim` does."""
    b, kv, s, d = x.shape
    if kv == heads:
        return x
    rep = heads // kv
    return x.reshape(b, kv, 1, s, d).expand(b, kv, rep, s, d).reshape(b, heads, s, d)


def attend(q, k, v, mask):
    """Scaled dot-product attention, `mask` `[b or 1, 1, q, k]` with True = may not attend.

    Written out as in attention.rs: the scale on the queries, the mask as an additive bias
    of f32::MIN built per call, a softmax over the keys, then the values.
    """
    if USE_SDPA:
        return F.scaled_dot_product_attention(q, k, v, attn_mask=None if mask is None else ~mask)
    scale = 1.0 / math.sqrt(q.shape[-1])
    scores = (q * scale) @ k.transpose(2, 3)
    if mask is not None:
        bias = torch.zeros(mask.shape, dtype=scores.dtype).masked_fill(
            mask, torch.finfo(scores.dtype).min
        )
        scores = scores + bias
    return torch.softmax(scores, dim=-1) @ v


def gelu_tanh(x):
    """`gelu_pytorch_tanh` (activation.rs computes the same function)."""
    return F.gelu(x, approximate="tanh")


class GemmaRmsNorm(nn.Module):
    """`x / sqrt(mean(x^2) + eps) * (1 + w)`, w initialised to 0 (rms_norm.rs)."""

    def __init__(self, d: int, eps: float = 1e-6):
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(d))
        self.eps = eps

    def forward(self, x):
        rms = (x.pow(2).mean(dim=-1, keepdim=True) + self.eps).sqrt()
        return x / rms * (self.weight + 1.0)


class Rotary:
    """Rotate-half RoPE: cos/sin of `position * base^(-2i/d)`, `[b, 1, s, d]`, computed once
    per forward pass and shared by every layer (rotary.rs)."""

    def __init__(self, positions: torch.Tensor, head_dim: int, base: float):
        b, s = positions.shape
        half = head_dim // 2
        inv_freq = torch.tensor(
            [base ** (-2.0 * i / head_dim) for i in range(half)], dtype=torch.float32
        ).reshape(1, 1, half)
        angles = positions.float().reshape(b, s, 1) * inv_freq
        angles = torch.cat([angles, angles], dim=2).reshape(b, 1, s, head_dim)
        self.cos = angles.cos()
        self.sin = angles.sin()

    def apply(self, x):
        half = x.shape[3] // 2
        x1 = x[..., :half]
        x2 = x[..., half:]
        rotated = torch.cat([-x2, x1], dim=3)
        return x * self.cos + rotated * self.sin


def positions(batch: int, start: int, length: int) -> torch.Tensor:
    """mask.rs `positions`: `start..start + length` per row, `[batch, length]`."""
    return torch.arange(start, start + length).reshape(1, length).repeat(batch, 1)


def embedding(n: int, width: int, std: float) -> nn.Embedding:
    e = nn.Embedding(n, width)
    nn.init.normal_(e.weight, 0.0, std)
    return e


# ---------------------------------------------------------------------------------------
# SigLIP (vlia-backbones/src/siglip.rs)


class SiglipLayer(nn.Module):
    def __init__(self, c: SiglipConfig):
        super().__init__()
        w = c.width
        self.layer_norm1 = nn.LayerNorm(w, eps=c.layer_norm_eps)
        self.q_proj = nn.Linear(w, w)
        self.k_proj = nn.Linear(w, w)
        self.v_proj = nn.Linear(w, w)
        self.out_proj = nn.Linear(w, w)
        self.layer_norm2 = nn.LayerNorm(w, eps=c.layer_norm_eps)
        self.fc1 = nn.Linear(w, c.mlp_dim)
        self.fc2 = nn.Linear(c.mlp_dim, w)
        self.num_heads = c.num_heads

    def forward(self, x):
        width = x.shape[2]
        hd = width // self.num_heads
        h = self.layer_norm1(x)
        q = split_heads(self.q_proj(h), self.num_heads, hd)
        k = split_heads(self.k_proj(h), self.num_heads, hd)
        v = split_heads(self.v_proj(h), self.num_heads, hd)
        x = x + self.out_proj(merge_heads(attend(q, k, v, None)))
        return x + self.fc2(gelu_tanh(self.fc1(self.layer_norm2(x))))


class Siglip(nn.Module):
    def __init__(self, c: SiglipConfig):
        super().__init__()
        p = c.patch_size
        self.patch_embedding = nn.Conv2d(3, c.width, kernel_size=p, stride=p)
        self.position_embedding = nn.Parameter(torch.randn(c.num_patches(), c.width) * 0.02)
        self.layers = nn.ModuleList([SiglipLayer(c) for _ in range(c.depth)])
        self.post_layernorm = nn.LayerNorm(c.width, eps=c.layer_norm_eps)

    def forward(self, pixels):
        patches = self.patch_embedding(pixels)  # [b, w, h', w']
        b, w, ph, pw = patches.shape
        x = patches.reshape(b, w, ph * pw).transpose(1, 2) + self.position_embedding.unsqueeze(0)
        for layer in self.layers:
            x = layer(x)
        return self.post_layernorm(x)


# ---------------------------------------------------------------------------------------
# Gemma (vlia-backbones/src/gemma.rs)


class GemmaAttention(nn.Module):
    def __init__(self, width, num_heads, num_kv_heads, head_dim):
        super().__init__()
        self.q_proj = nn.Linear(width, num_heads * head_dim, bias=False)
        self.k_proj = nn.Linear(width, num_kv_heads * head_dim, bias=False)
        self.v_proj = nn.Linear(width, num_kv_heads * head_dim, bias=False)
        self.o_proj = nn.Linear(num_heads * head_dim, width, bias=False)
        self.num_heads, self.num_kv_heads, self.head_dim = num_heads, num_kv_heads, head_dim

    def qkv(self, x, rotary: Rotary):
        q = split_heads(self.q_proj(x), self.num_heads, self.head_dim)
        k = split_heads(self.k_proj(x), self.num_kv_heads, self.head_dim)
        v = split_heads(self.v_proj(x), self.num_kv_heads, self.head_dim)
        return rotary.apply(q), rotary.apply(k), v

    def attend(self, q, k, v, mask):
        out = attend(q, repeat_kv(k, self.num_heads), repeat_kv(v, self.num_heads), mask)
        return self.o_proj(merge_heads(out))


class GemmaMlp(nn.Module):
    """GeGLU: `down(gelu_tanh(gate(x)) * up(x))`."""

    def __init__(self, width, mlp_dim):
        super().__init__()
        self.gate_proj = nn.Linear(width, mlp_dim, bias=False)
        self.up_proj = nn.Linear(width, mlp_dim, bias=False)
        self.down_proj = nn.Linear(mlp_dim, width, bias=False)

    def forward(self, x):
        return self.down_proj(gelu_tanh(self.gate_proj(x)) * self.up_proj(x))


class GemmaLayer(nn.Module):
    """A pre-norm block. The expert's `ExpertLayer` has the same four parts."""

    def __init__(self, width, mlp_dim, num_heads, num_kv_heads, head_dim, eps=1e-6):
        super().__init__()
        self.input_layernorm = GemmaRmsNorm(width, eps)
        self.attention = GemmaAttention(width, num_heads, num_kv_heads, head_dim)
        self.post_attention_layernorm = GemmaRmsNorm(width, eps)
        self.mlp = GemmaMlp(width, mlp_dim)

    def forward(self, x, rotary, mask, cache):
        q, k, v = self.attention.qkv(self.input_layernorm(x), rotary)
        if cache is not None:
            k = torch.cat([cache[0], k], dim=2)
            v = torch.cat([cache[1], v], dim=2)
        h = x + self.attention.attend(q, k, v, mask)
        out = h + self.mlp(self.post_attention_layernorm(h))
        return out, (k, v)


class Gemma(nn.Module):
    def __init__(self, c: GemmaConfig):
        super().__init__()
        # `embedding_initializer`: N(0, 1/sqrt(width)).
        self.embed_tokens = embedding(c.vocab_size, c.width, 1.0 / math.sqrt(c.width))
        self.layers = nn.ModuleList(
            [
                GemmaLayer(c.width, c.mlp_dim, c.num_heads, c.num_kv_heads, c.head_dim, c.norm_eps)
                for _ in range(c.depth)
            ]
        )
        self.norm = GemmaRmsNorm(c.width, c.norm_eps)
        self.width = c.width
        self.head_dim = c.head_dim
        self.rope_base = c.rope_base

    def embed(self, ids):
        return self.embed_tokens(ids)

    def forward(self, embeds, pos, mask, cache):
        """Final-normed hidden states and the extended cache (a list of (k, v) per layer)."""
        x = embeds * math.sqrt(self.width)
        rotary = Rotary(pos, self.head_dim, self.rope_base)
        new_cache = []
        for i, layer in enumerate(self.layers):
            x, c = layer(x, rotary, mask, None if cache is None else cache[i])
            new_cache.append(c)
        return self.norm(x), new_cache


def cache_len(cache) -> int:
    return 0 if not cache else cache[0][0].shape[2]


# ---------------------------------------------------------------------------------------
# PaliGemma (vlia-backbones/src/paligemma.rs)


class PaliGemma(nn.Module):
    def __init__(self, vision: SiglipConfig, decoder: GemmaConfig):
        super().__init__()
        self.vision = Siglip(vision)
        self.projector = nn.Linear(vision.width, decoder.width)
        self.decoder = Gemma(decoder)

    def image_embeddings(self, pixels):
        return self.projector(self.vision(pixels)) / math.sqrt(self.decoder.width)

    def encode_prefix(self, images, tokens, token_valid):
        """`[image tokens][text tokens]` in one bidirectional block, padded text masked as
        keys. Returns the cache and the validity of each prefix key, `[b, p]`."""
        embeds = torch.cat([self.image_embeddings(images), self.decoder.embed(tokens)], dim=1)
        b, p, _ = embeds.shape
        n_image = p - token_valid.shape[1]
        valid = torch.cat([torch.ones(b, n_image, dtype=torch.bool), token_valid], dim=1)
        masked = ~valid
        # Rust builds the full [b, 1, p, p] mask on the host; the bias it feeds is that size.
        mask = masked[:, None, None, :].expand(b, 1, p, p) if bool(masked.any()) else None
        _, kv = self.decoder(embeds, positions(b, 0, p), mask, None)
        return kv, valid


# ---------------------------------------------------------------------------------------
# The action expert (vlia-heads/src/flow_expert.rs, time_embedding.rs, flow_matching.rs)


def time_embedding(t: torch.Tensor, width: int) -> torch.Tensor:
    """`[sin(2 pi t / p_i), cos(2 pi t / p_i)]`, periods log-spaced in [4e-3, 4]."""
    half = width // 2
    lo, hi = 4e-3, 4.0
    scales = []
    for i in range(half):
        frac = i / (half - 1) if half > 1 else 0.0
        scales.append(2.0 * math.pi / (lo * (hi / lo) ** frac))
    angles = t.reshape(-1, 1) * torch.tensor(scales, dtype=torch.float32).reshape(1, half)
    return torch.cat([angles.sin(), angles.cos()], dim=1)


@dataclass
class ExpertContext:
    cache: list  # per layer (keys, values) `[b, kv_heads, P, head_dim]`
    mask: torch.Tensor | None  # `[b, 1, 1 + H, P + 1 + H]`
    positions: torch.Tensor  # `[b, 1 + H]`
    embodiments: torch.Tensor  # `[b]`
    action_dims: torch.Tensor  # `[b, 1, 48]`


class FlowExpert(nn.Module):
    def __init__(self, c: ExpertConfig):
        super().__init__()
        self.layers = nn.ModuleList(
            [
                GemmaLayer(c.width, c.mlp_dim, c.num_heads, c.num_kv_heads, c.head_dim)
                for _ in range(c.depth)
            ]
        )
        self.norm = GemmaRmsNorm(c.width)
        self.state_in = nn.Linear(c.action_dim, c.width)
        self.action_in = nn.Linear(c.action_dim, c.width)
        self.time_in = nn.Linear(2 * c.width, c.width)
        self.time_out = nn.Linear(c.width, c.width)
        self.action_out = nn.Linear(c.width, c.action_dim)
        # Burn's default embedding init, N(0, 1).
        self.embodiment = embedding(max(c.num_embodiments, 1), c.width, 1.0)
        self.width = c.width
        self.horizon = c.horizon
        self.head_dim = c.head_dim
        self.rope_base = c.rope_base

    def velocity(self, ctx: ExpertContext, state, noisy, t):
        b, h, _ = noisy.shape
        body = self.embodiment(ctx.embodiments.reshape(b, 1))  # [b, 1, w]
        state_token = self.state_in(state).reshape(b, 1, self.width) + body
        temb = time_embedding(t, self.width).reshape(b, 1, self.width).repeat(1, h, 1)
        actions = self.action_in(noisy)
        fused = self.time_out(F.silu(self.time_in(torch.cat([actions, temb], dim=2))))
        x = torch.cat([state_token, fused + body], dim=1)
        # No sqrt(width) scaling here: the expert's tokens are not embeddings.
        rotary = Rotary(ctx.positions, self.head_dim, self.rope_base)
        for layer, (ck, cv) in zip(self.layers, ctx.cache):
            q, k, v = layer.attention.qkv(layer.input_layernorm(x), rotary)
            keys = torch.cat([ck, k], dim=2)
            values = torch.cat([cv, v], dim=2)
            x = x + layer.attention.attend(q, keys, values, ctx.mask)
            x = x + layer.mlp(layer.post_attention_layernorm(x))
        return self.action_out(self.norm(x)[:, 1 : 1 + h])

    def loss(self, ctx, state, actions, loss_mask, noise, t):
        b = t.shape[0]
        tt = t.reshape(b, 1, 1)
        noisy = (actions * tt + noise * (1.0 - tt)) * ctx.action_dims
        target = actions - noise
        v = self.velocity(ctx, state, noisy, t)
        weight = loss_mask.sum().clamp_min(1.0)
        return ((v - target).pow(2) * loss_mask).sum() / weight

    def sample(self, ctx, state, noise, steps):
        b = noise.shape[0]
        steps = max(steps, 1)
        dt = 1.0 / steps
        x = noise * ctx.action_dims
        for i in range(steps):
            t = torch.full((b,), i * dt)
            v = self.velocity(ctx, state, x, t)
            x = (x + v * dt) * ctx.action_dims
        return x


# ---------------------------------------------------------------------------------------
# VLIA (vlia-heads/src/vlia.rs, intention/mod.rs)


@dataclass
class Inputs:
    images: torch.Tensor  # [b, 3, S, S]
    text: torch.Tensor  # [b, T] int64
    text_valid: torch.Tensor  # [b, T] bool
    states: torch.Tensor  # [b, 48]
    embodiments: torch.Tensor  # [b] int64
    action_dims: torch.Tensor  # [b, 48]


@dataclass
class Targets:
    actions: torch.Tensor  # [b, H, 48]
    action_mask: torch.Tensor  # [b, H, 48]
    intention: torch.Tensor  # [b, K] int64
    gaze_valid: torch.Tensor  # [b] bool
    # `given` is `None` for every sample in the bench and the soft targets are off.


def masked_cross_entropy(logits, targets, gaze_mask):
    """intention/mod.rs: token-mean cross-entropy, averaged over the gaze-valid samples."""
    b, t, _ = logits.shape
    picked = F.log_softmax(logits, dim=2).gather(2, targets.reshape(b, t, 1)).reshape(b, t)
    per_sample = -picked.mean(dim=1)
    weight = gaze_mask.sum().clamp_min(1.0)
    return (per_sample * gaze_mask).sum() / weight


class Vlia(nn.Module):
    def __init__(self, c: VliaConfig):
        super().__init__()
        e, d = c.expert, c.decoder
        if (e.depth, e.num_heads, e.num_kv_heads, e.head_dim) != (
            d.depth,
            d.num_heads,
            d.num_kv_heads,
            d.head_dim,
        ):
            raise ValueError("the expert must share the decoder's attention shape")
        w = d.width
        std = 1.0 / math.sqrt(w)
        self.vlm = PaliGemma(c.vision, c.decoder)
        self.intention_start = nn.Parameter(torch.randn(w) * std)
        self.intention_embed = embedding(max(c.intention_classes, 1), w, std)
        self.intention_classifier = nn.Linear(w, max(c.intention_classes, 1))
        self.expert = FlowExpert(c.expert)
        self.intention_tokens = c.intention_tokens
        self.width = w

    def slots(self) -> int:
        return 0 if self.intention_tokens == 0 else self.intention_tokens + 1

    def step(self, embed, position, cache, valid):
        """One token per sample at `position`; only prefix keys can be padding."""
        b = embed.shape[0]
        keys = cache_len(cache) + 1
        masked = torch.cat([~valid, torch.zeros(b, keys - valid.shape[1], dtype=torch.bool)], 1)
        mask = masked.reshape(b, 1, 1, keys) if bool(masked.any()) else None
        return self.vlm.decoder(embed, positions(b, position, 1), mask, cache)

    def intention(self, cache, valid, feed_last, choose):
        """Decodes the K intention tokens one at a time; with `feed_last` the last chosen
        token is fed too (only for its keys and values, which the expert reads)."""
        b = valid.shape[0]
        k = self.intention_tokens
        if k == 0:
            return None, None, cache
        p = cache_len(cache)
        inp = self.intention_start.reshape(1, 1, self.width).repeat(b, 1, 1)
        logits, tokens = [], []
        for step in range(k + int(feed_last)):
            hidden, cache = self.step(inp, p + step, cache, valid)
            if step == k:
                break
            step_logits = self.intention_classifier(hidden.reshape(b, self.width))
            chosen = choose(step, step_logits)
            tokens.append(chosen)
            logits.append(step_logits.reshape(b, 1, -1))
            inp = self.intention_embed(chosen.reshape(b, 1))
        return torch.cat(logits, dim=1), torch.stack(tokens, dim=1), cache

    def expert_mask(self, context_valid):
        """The state token sees the context and itself; action tokens see everything."""
        b, c = context_valid.shape
        h = self.expert.horizon
        own = torch.zeros(1 + h, 1 + h, dtype=torch.bool)
        own[0, 1:] = True
        masked = torch.cat(
            [(~context_valid)[:, None, :].expand(b, 1 + h, c), own.expand(b, 1 + h, 1 + h)], 2
        )
        return masked.reshape(b, 1, 1 + h, c + 1 + h) if bool(masked.any()) else None

    def expert_context(self, cache, context_valid, prefix_len, inputs):
        b = context_valid.shape[0]
        return ExpertContext(
            cache=cache,
            mask=self.expert_mask(context_valid),
            positions=positions(b, prefix_len + self.slots(), 1 + self.expert.horizon),
            embodiments=inputs.embodiments,
            action_dims=inputs.action_dims.reshape(b, 1, ACTION_DIM),
        )

    def loss(self, inputs: Inputs, targets: Targets, gen: torch.Generator):
        """`Vlia::loss` (= `loss_with` at share 1): the prefix, the intention tokens with
        teacher forcing on gaze-valid samples (the model's argmax elsewhere), the masked
        intention cross-entropy, and the flow-matching loss of the expert on the cache."""
        b, h, d = targets.actions.shape
        # LossDraws::draw: dropout flags, noise, times (drawn on the host in Rust).
        dropped = torch.rand(b, generator=gen) < INTENTION_DROPOUT
        noise = torch.randn(b, h, d, generator=gen)
        times = torch.rand(b, generator=gen)

        cache, valid = self.vlm.encode_prefix(inputs.images, inputs.text, inputs.text_valid)
        prefix_len = valid.shape[1]

        def choose(step, logits):
            predicted = logits.detach().argmax(dim=1)
            return torch.where(targets.gaze_valid, targets.intention[:, step], predicted)

        logits, _, cache = self.intention(cache, valid, True, choose)
        intent = masked_cross_entropy(logits, targets.intention, targets.gaze_valid.float())

        # robot_intention_predicted = true: every sample may see the intention tokens,
        # unless dropped.
        use_intention = ~dropped
        context_valid = torch.cat(
            [valid, use_intention[:, None].expand(b, self.slots())], dim=1
        )
        ctx = self.expert_context(cache, context_valid, prefix_len, inputs)
        action = self.expert.loss(
            ctx, inputs.states, targets.actions, targets.action_mask, noise, times
        )
        total = action * LAMBDA_ACTION + intent * LAMBDA_INTENT
        return total, action, intent

    def infer(self, inputs: Inputs, noise, steps=EULER_STEPS):
        """`Vlia::infer` with CoT on and greedy intention tokens; returns the actions and
        the prefix / intention / expert times in seconds."""
        t0 = time.perf_counter()
        cache, valid = self.vlm.encode_prefix(inputs.images, inputs.text, inputs.text_valid)
        t1 = time.perf_counter()
        p = cache_len(cache)
        logits, tokens, cache = self.intention(cache, valid, True, lambda s, l: l.argmax(dim=1))
        _probs = torch.softmax(logits, dim=2).tolist()  # returned to the host in Rust
        _tokens = tokens.tolist()
        b = valid.shape[0]
        context_valid = torch.cat([valid, torch.ones(b, self.slots(), dtype=torch.bool)], 1)
        t2 = time.perf_counter()
        ctx = self.expert_context(cache, context_valid, p, inputs)
        actions = self.expert.sample(ctx, inputs.states, noise, steps)
        t3 = time.perf_counter()
        return actions, (t1 - t0, t2 - t1, t3 - t2)


# ---------------------------------------------------------------------------------------
# The bench (vlia-heads/benches/model.rs)


def make_batch(b: int, image: int, seed: int = 0) -> tuple[Inputs, Targets]:
    g = torch.Generator().manual_seed(seed)
    inputs = Inputs(
        images=torch.randn(b, 3, image, image, generator=g).clamp(-1.0, 1.0),
        text=torch.ones(b, TEXT, dtype=torch.long),
        text_valid=(torch.arange(TEXT) < TEXT_VALID).reshape(1, TEXT).repeat(b, 1),
        states=torch.randn(b, ACTION_DIM, generator=g),
        embodiments=torch.zeros(b, dtype=torch.long),
        action_dims=torch.ones(b, ACTION_DIM),
    )
    targets = Targets(
        actions=torch.randn(b, HORIZON, ACTION_DIM, generator=g),
        action_mask=torch.ones(b, HORIZON, ACTION_DIM),
        intention=torch.tensor([[3, 7]] * b, dtype=torch.long),
        gaze_valid=torch.arange(b) % 2 == 0,
    )
    return inputs, targets


def median(v: list[float]) -> float:
    """The bench's median: `sorted[len / 2]` (the upper median of an even count)."""
    return sorted(v)[len(v) // 2]


def num_params(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def bench_preset(preset: str, clip: bool, reps_override: int | None) -> dict:
    cfg = bench_config(preset)
    image = cfg.vision.image_size
    torch.manual_seed(0)
    model = Vlia(cfg)
    params = list(model.parameters())
    optim = torch.optim.AdamW(params, lr=LR, betas=ADAM_BETAS, eps=ADAM_EPS, weight_decay=0.0)
    result = {
        "params": num_params(model),
        "train_ms": {},
        "train_fastest_ms": {},
        "inference_ms": {},
    }
    model.train()
    for b in (8, 32):
        inputs, targets = make_batch(b, image, seed=0)
        gen = torch.Generator().manual_seed(1)
        reps = reps_override or (3 if preset == "small" else 10)
        times = []
        for i in range(reps + 1):
            start = time.perf_counter()
            optim.zero_grad(set_to_none=True)
            total, _, _ = model.loss(inputs, targets, gen)
            total.backward()
            if clip:
                # The project's trainer clips by the global norm (vlia_core::grad_clip,
                # train.grad_clip_norm = 1.0); the Rust bench does not. --no-clip matches
                # the bench exactly.
                torch.nn.utils.clip_grad_norm_(params, 1.0)
            optim.step()
            if i > 0:
                times.append((time.perf_counter() - start) * 1e3)  # the first step warms up
        result["train_ms"][str(b)] = median(times)
        result["train_fastest_ms"][str(b)] = min(times)
        print(
            f"{preset:>6} train step, batch {b:>2}: {median(times):>9.1f} ms"
            f" (fastest {min(times):.1f})",
            flush=True,
        )

    model.eval()
    inputs, _ = make_batch(1, image, seed=0)
    gen = torch.Generator().manual_seed(2)
    total, prefix, intention, expert = [], [], [], []
    with torch.inference_mode():
        for i in range((reps_override or 10) + 1):
            noise = torch.randn(1, HORIZON, ACTION_DIM, generator=gen)
            start = time.perf_counter()
            _, (tp, ti, te) = model.infer(inputs, noise)
            elapsed = time.perf_counter() - start
            if i > 0:
                total.append(elapsed * 1e3)
                prefix.append(tp * 1e3)
                intention.append(ti * 1e3)
                expert.append(te * 1e3)
    inf = {
        "total": median(total),
        "prefix": median(prefix),
        "intention": median(intention),
        "expert": median(expert),
    }
    result["inference_ms"] = inf
    print(
        f"{preset:>6} inference (CoT + {EULER_STEPS} Euler steps, batch 1): {inf['total']:>7.1f} ms"
        f" = prefix {inf['prefix']:.1f} + intention {inf['intention']:.1f}"
        f" + expert {inf['expert']:.1f}",
        flush=True,
    )
    return result


# ---------------------------------------------------------------------------------------
# Parameter-count check against a Rust checkpoint (safetensors header only, no extra deps)


def read_safetensors_header(path: str) -> dict:
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        return json.loads(f.read(n))


def rust_names(model: nn.Module) -> dict:
    """Our parameters under the Rust record names and layouts: Burn's `Linear` stores its
    weight as `[in, out]`, its `LayerNorm` as `gamma`/`beta`."""
    out = {}
    modules = dict(model.named_modules())
    for name, p in model.named_parameters():
        owner, _, leaf = name.rpartition(".")
        mod = modules.get(owner)
        shape = list(p.shape)
        if isinstance(mod, nn.Linear) and leaf == "weight":
            shape = shape[::-1]
        if isinstance(mod, nn.LayerNorm):
            leaf = {"weight": "gamma", "bias": "beta"}[leaf]
        out[f"{owner}.{leaf}" if owner else leaf] = shape
    return out


def apply_size(size: dict, vision, decoder, expert) -> None:
    """`[model.size]` over a preset (vlia-heads/src/model_config.rs `apply_size`)."""
    fields = {
        "patch_size": (vision, "patch_size"),
        "vision_width": (vision, "width"),
        "vision_depth": (vision, "depth"),
        "vision_heads": (vision, "num_heads"),
        "vision_mlp": (vision, "mlp_dim"),
        "decoder_width": (decoder, "width"),
        "decoder_depth": (decoder, "depth"),
        "decoder_heads": (decoder, "num_heads"),
        "decoder_kv_heads": (decoder, "num_kv_heads"),
        "decoder_head_dim": (decoder, "head_dim"),
        "decoder_mlp": (decoder, "mlp_dim"),
        "expert_width": (expert, "width"),
        "expert_mlp": (expert, "mlp_dim"),
    }
    for key, value in size.items():
        if value is not None:
            obj, attr = fields[key]
            setattr(obj, attr, value)
    # The expert attends jointly with the decoder, layer by layer.
    expert.depth, expert.num_heads = decoder.depth, decoder.num_heads
    expert.num_kv_heads, expert.head_dim = decoder.num_kv_heads, decoder.head_dim


def check_checkpoint(path: str) -> bool:
    header = read_safetensors_header(path)
    meta = json.loads(header.pop("__metadata__")["meta"])
    model_cfg = meta["config"]["model"]
    theirs = {
        k[len("model.") :]: v["shape"] for k, v in header.items() if k.startswith("model.")
    }
    preset = model_cfg["preset"]
    vocab = theirs["vlm.decoder.embed_tokens.weight"][0]
    embodiments = theirs["expert.embodiment.weight"][0]
    classes = theirs["intention_classifier.bias"][0]
    vision, decoder = paligemma_preset(preset, vocab)
    expert = expert_preset(preset, model_cfg["horizon"], embodiments)
    size = model_cfg.get("size") or {}
    overrides = any(v is not None for v in size.values())
    apply_size(size, vision, decoder, expert)
    side = math.isqrt(theirs["vlm.vision.position_embedding"][0])
    vision.image_size = side * vision.patch_size
    cfg = VliaConfig(vision, decoder, expert, INTENTION_TOKENS, classes, TEXT)
    ours = rust_names(Vlia(cfg))
    n_ours = sum(math.prod(s) for s in ours.values())
    n_theirs = sum(math.prod(s) for s in theirs.values())
    same = ours == theirs
    print(
        f"{path}: preset {preset}{' with [model.size]' if overrides else ''}, vocab {vocab},"
        f" {vision.image_size}x{vision.image_size} images,"
        f" {embodiments} embodiments: Rust {n_theirs} parameters in {len(theirs)} tensors,"
        f" PyTorch {n_ours} in {len(ours)}; names and shapes "
        + ("identical" if same else "DIFFER")
    )
    if not same:
        for k in sorted(set(ours) | set(theirs)):
            if ours.get(k) != theirs.get(k):
                print(f"  {k}: ours {ours.get(k)} theirs {theirs.get(k)}")
    return same


# ---------------------------------------------------------------------------------------


def machine() -> str:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{platform.system()} {platform.release()} {platform.machine()}, {cpu}".strip(", ")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (default 1)")
    ap.add_argument(
        "--presets",
        default=",".join(PRESETS),
        help=f"comma-separated subset of {','.join(PRESETS)} (default all)",
    )
    ap.add_argument("--json", metavar="PATH", help="write the results as JSON")
    ap.add_argument(
        "--reps",
        type=int,
        help="timed repetitions of each step (default 10, 3 for small's training steps)",
    )
    ap.add_argument(
        "--clip",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="clip gradients by global norm 1.0 as the trainer does (default on; "
        "the Rust bench does not clip: --no-clip matches it)",
    )
    ap.add_argument(
        "--sdpa",
        action="store_true",
        help="F.scaled_dot_product_attention instead of the written-out attention",
    )
    ap.add_argument(
        "--params-only", action="store_true", help="print parameter counts and exit"
    )
    ap.add_argument(
        "--check-checkpoint",
        metavar="SAFETENSORS",
        nargs="+",
        help="compare parameter names and shapes with Rust checkpoints (runs/*/checkpoints)",
    )
    args = ap.parse_args(argv)
    presets = [p.strip() for p in args.presets.split(",") if p.strip()]
    unknown = [p for p in presets if p not in PRESETS]
    if unknown:
        ap.error(f"unknown presets {unknown}; choose from {PRESETS}")
    if args.reps is not None and args.reps < 1:
        ap.error("--reps takes a positive number of repetitions")
    global USE_SDPA
    USE_SDPA = args.sdpa
    torch.set_num_threads(args.threads)

    if args.check_checkpoint:
        ok = all([check_checkpoint(p) for p in args.check_checkpoint])
        return 0 if ok else 1

    for p in presets:
        print(f"{p:>6} parameters: {num_params(Vlia(bench_config(p))):,}")
    if args.params_only:
        return 0

    print(
        f"VLIA model benchmark, PyTorch {torch.__version__} eager CPU float32,"
        f" {torch.get_num_threads()} thread(s), clip {'on' if args.clip else 'off'},"
        f" attention {'sdpa' if args.sdpa else 'written out'}, median of timed repetitions",
        flush=True,
    )
    results = {}
    for p in presets:
        results[p] = bench_preset(p, args.clip, args.reps)
    if args.json:
        doc = {
            "torch_version": torch.__version__,
            "threads": torch.get_num_threads(),
            "machine": machine(),
            "date": datetime.date.today().isoformat(),
            "clip": args.clip,
            "sdpa": args.sdpa,
            "results": results,
        }
        with open(args.json, "w") as f:
            json.dump(doc, f, indent=2)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
