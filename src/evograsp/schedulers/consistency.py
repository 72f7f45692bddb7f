"""Multistep consistency sampling with LCM-style boundary scalings.

f(x_t, t) = c_skip(t) x_t + c_out(t) x̂0(ε_θ(x_t, t)); c_skip(0) = 1, c_out(0) = 0, so f is the
identity at the boundary. Each step denoises to f, then (except the last) re-noises to the next
timestep: x_s = √ᾱ_s f + √(1 − ᾱ_s) z, i.e. the transition is N(√ᾱ_s f, (1 − ᾱ_s) I) — the density
HPO scores.
"""

from __future__ import annotations

import torch

from evograsp.models.config import ConsistencyConfig, ScheduleConfig
from evograsp.schedulers.base import NoiseSchedule, StepOutput

#: the anchors' timesteps for 100 training steps
ANCHOR_TIMESTEPS = {
    1: (99,),
    2: (99, 49),
    4: (99, 74, 49, 24),
    8: (99, 87, 74, 62, 49, 37, 24, 12),
}


class ConsistencyScheduler(NoiseSchedule):
    def __init__(self, cfg: ScheduleConfig, consistency: ConsistencyConfig = ConsistencyConfig()):
        super().__init__(cfg)
        self.sigma_data = consistency.sigma_data
        self.timestep_scaling = consistency.timestep_scaling
        self.set_timesteps(4)

    def _spaced_timesteps(self, n: int) -> torch.Tensor:
        """The anchors' timesteps where they have ``n`` steps, else strided by T // n from the noisiest."""
        T = self.num_train_timesteps
        if T == 100 and n in ANCHOR_TIMESTEPS:
            ts = ANCHOR_TIMESTEPS[n]
        else:
            ts = [int(T - 1 - i * (T // n)) for i in range(n)]
        return torch.tensor(ts, dtype=torch.long)

    def boundary_scalings(self, t, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        t = torch.as_tensor(t, dtype=like.dtype)
        st = self.timestep_scaling * t
        c_skip = self.sigma_data**2 / (st**2 + self.sigma_data**2)
        c_out = st / (st**2 + self.sigma_data**2).sqrt()
        shape = (-1, *([1] * (like.ndim - 1))) if c_skip.ndim else ()
        return c_skip.reshape(shape), c_out.reshape(shape)

    def consistency_function(self, model_output: torch.Tensor, t, x_t: torch.Tensor) -> torch.Tensor:
        """f(x_t, t) from the network's ε prediction."""
        c_skip, c_out = self.boundary_scalings(t, x_t)
        return c_skip * x_t + c_out * self.predict_original(model_output, t, x_t)

    def denoised(self, model_output: torch.Tensor, t, x_t: torch.Tensor) -> torch.Tensor:
        return self.consistency_function(model_output, t, x_t)

    def step(
        self,
        model_output: torch.Tensor,
        t: int,
        x_t: torch.Tensor,
        noise: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> StepOutput:
        f = self.consistency_function(model_output, t, x_t)
        s = self.previous(t)
        if s < 0:
            zero = torch.zeros_like(f)
            return StepOutput(f, f, f, zero)
        a_s = self.alpha_bar(s, x_t)
        mean, std = a_s.sqrt() * f, (1 - a_s).sqrt().expand_as(f)
        if noise is None:
            noise = torch.randn(x_t.shape, generator=generator, dtype=x_t.dtype)
        return StepOutput(mean + std * noise, f, mean, std)
