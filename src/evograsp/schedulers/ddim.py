"""DDIM sampling (η = 0: deterministic); also the one-step teacher solver of consistency distillation."""

from __future__ import annotations

import torch

from evograsp.schedulers.base import NoiseSchedule, StepOutput


class DDIMScheduler(NoiseSchedule):
    def __init__(self, cfg, eta: float = 0.0):
        super().__init__(cfg)
        self.eta = eta

    def step_to(
        self, model_output: torch.Tensor, t, s, x_t: torch.Tensor, noise: torch.Tensor | None = None
    ) -> StepOutput:
        """x_t → x_s for arbitrary (per-sample) t > s ≥ -1."""
        x0 = self.predict_original(model_output, t, x_t)
        a_t, a_s = self.alpha_bar(t, x_t), self.alpha_bar(s, x_t)
        sigma = self.eta * ((1 - a_s) / (1 - a_t) * (1 - a_t / a_s)).clamp_min(0).sqrt()
        mean = a_s.sqrt() * x0 + (1 - a_s - sigma**2).clamp_min(0).sqrt() * model_output
        if noise is None:
            noise = torch.randn_like(x_t) if self.eta > 0 else torch.zeros_like(x_t)
        return StepOutput(mean + sigma * noise, x0, mean, sigma.expand_as(mean))

    def step(
        self,
        model_output: torch.Tensor,
        t: int,
        x_t: torch.Tensor,
        noise: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> StepOutput:
        if noise is None and self.eta > 0:
            noise = torch.randn(x_t.shape, generator=generator, dtype=x_t.dtype)
        return self.step_to(model_output, t, self.previous(t), x_t, noise)
