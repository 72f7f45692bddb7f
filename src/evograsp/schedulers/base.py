"""Shared noise-schedule arithmetic (diffusers-style schedulers carry the schedule, networks carry none)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from evograsp.models.config import ScheduleConfig


def make_betas(cfg: ScheduleConfig) -> torch.Tensor:
    """(T,) float64 betas. ``linear`` (anchors: 1e-4 → 1e-2 over 100 steps, ᾱ_T ≈ 0.60) or ``cosine``
    (Nichol & Dhariwal; ᾱ_T ≈ 0, i.e. the last step really is pure noise)."""
    T = cfg.num_train_timesteps
    if cfg.beta_schedule == "linear":
        return torch.linspace(cfg.beta_start, cfg.beta_end, T, dtype=torch.float64)
    if cfg.beta_schedule == "cosine":
        s = 0.008

        def f(t):
            return math.cos((t / T + s) / (1 + s) * math.pi / 2) ** 2

        return torch.tensor([min(1 - f(t + 1) / f(t), 0.999) for t in range(T)], dtype=torch.float64)
    raise ValueError(f"unknown beta_schedule {cfg.beta_schedule!r} (linear or cosine)")


@dataclass
class StepOutput:
    """``prev_sample`` = ``mean`` + ``std`` · noise; ``pred_original_sample`` is the denoised estimate x̂0."""

    prev_sample: torch.Tensor
    pred_original_sample: torch.Tensor
    mean: torch.Tensor
    std: torch.Tensor


class NoiseSchedule:
    """ᾱ_t of a schedule, with q(x_t | x_0) and the ε → x̂0 conversion."""

    def __init__(self, cfg: ScheduleConfig):
        self.config = cfg
        self.betas = make_betas(cfg)
        self.alphas_cumprod = torch.cumprod(1 - self.betas, 0)
        self.num_train_timesteps = cfg.num_train_timesteps
        self.timesteps = torch.arange(cfg.num_train_timesteps - 1, -1, -1)

    def set_timesteps(
        self, num_inference_steps: int | None = None, *, timesteps: Sequence[int] | torch.Tensor | None = None
    ) -> None:
        """The sampling timesteps, as diffusers sets them: ``num_inference_steps`` spaced as this scheduler
        spaces them, or the given ``timesteps`` (diffusers' custom timesteps: strictly descending training
        timesteps, e.g. those a recorded trajectory was sampled at)."""
        T = self.num_train_timesteps
        if timesteps is not None:
            if num_inference_steps is not None:
                raise ValueError("pass num_inference_steps or timesteps, not both")
            ts = torch.as_tensor(timesteps)
            if ts.ndim != 1 or len(ts) == 0 or ts.is_floating_point() or ts.dtype == torch.bool:
                raise ValueError(f"timesteps must be a non-empty sequence of integers, got {timesteps!r}")
            ts = ts.long()
            if bool((ts[1:] >= ts[:-1]).any()) or int(ts[-1]) < 0 or int(ts[0]) >= T:
                raise ValueError(f"timesteps must be strictly descending, within 0..{T - 1}, got {ts.tolist()}")
            self.timesteps = ts
            return
        n = self._default_inference_steps() if num_inference_steps is None else num_inference_steps
        if n is None:
            raise ValueError("pass num_inference_steps or timesteps")
        if not 1 <= n <= T:
            raise ValueError(f"num_inference_steps must be in 1..{T}")
        self.timesteps = self._spaced_timesteps(n)

    def _default_inference_steps(self) -> int | None:
        """The steps when :meth:`set_timesteps` is given neither a number nor timesteps (None: one is needed)."""
        return None

    def _spaced_timesteps(self, n: int) -> torch.Tensor:
        """``n`` timesteps evenly strided from the noisiest down to 0, descending."""
        T = self.num_train_timesteps
        return torch.linspace(T - 1, 0, n).round().long().unique_consecutive()

    def alpha_bar(self, t: torch.Tensor | int, like: torch.Tensor) -> torch.Tensor:
        """ᾱ_t broadcastable against ``like`` (B, D); t = -1 means the clean sample (ᾱ = 1)."""
        t = torch.as_tensor(t)
        a = torch.where(t >= 0, self.alphas_cumprod[t.clamp_min(0)], torch.ones((), dtype=torch.float64))
        a = a.to(like.dtype)
        return a.reshape(-1, *([1] * (like.ndim - 1))) if a.ndim else a

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        a = self.alpha_bar(t, x0)
        return a.sqrt() * x0 + (1 - a).sqrt() * noise

    def predict_original(self, eps: torch.Tensor, t, x_t: torch.Tensor) -> torch.Tensor:
        a = self.alpha_bar(t, x_t)
        return (x_t - (1 - a).sqrt() * eps) / a.sqrt()

    def denoised(self, model_output: torch.Tensor, t, x_t: torch.Tensor) -> torch.Tensor:
        """The step's denoised estimate x̂0 (what guidance reads)."""
        return self.predict_original(model_output, t, x_t)

    def previous(self, t: int) -> int:
        """The timestep after ``t`` in the current ``timesteps`` (-1 after the last)."""
        ts = self.timesteps.tolist()
        i = ts.index(int(t))
        return ts[i + 1] if i + 1 < len(ts) else -1
