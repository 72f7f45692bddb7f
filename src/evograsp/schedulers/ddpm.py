"""Ancestral DDPM sampling (ε-prediction), optionally strided."""

from __future__ import annotations

import torch

from evograsp.schedulers.base import NoiseSchedule, StepOutput


class DDPMScheduler(NoiseSchedule):
    def _default_inference_steps(self) -> int:
        return self.num_train_timesteps  # every training timestep: the full ancestral chain

    def step(
        self,
        model_output: torch.Tensor,
        t: int,
        x_t: torch.Tensor,
        noise: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> StepOutput:
        """One step t → s (the next timestep): the posterior q(x_s | x_t, x̂0)."""
        s = self.previous(t)
        x0 = self.predict_original(model_output, t, x_t)
        a_t, a_s = self.alpha_bar(t, x_t), self.alpha_bar(s, x_t)
        alpha_ts = a_t / a_s
        beta_ts = 1 - alpha_ts
        mean = (a_s.sqrt() * beta_ts / (1 - a_t)) * x0 + (alpha_ts.sqrt() * (1 - a_s) / (1 - a_t)) * x_t
        std = (beta_ts * (1 - a_s) / (1 - a_t)).clamp_min(0).sqrt() * (s >= 0)
        if noise is None:
            noise = torch.randn(x_t.shape, generator=generator, dtype=x_t.dtype)
        return StepOutput(mean + std * noise, x0, mean, std.expand_as(mean))
