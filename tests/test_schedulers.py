"""Schedulers, checked by what they do: where their timesteps go, and how they sample toy data whose exact
noise prediction is known in closed form (so a wrong posterior, stride or re-noising shows in the samples)."""

from __future__ import annotations

from itertools import pairwise

import pytest
import torch

from evograsp.models.config import ConsistencyConfig, ScheduleConfig
from evograsp.schedulers import ConsistencyScheduler, DDIMScheduler, DDPMScheduler

T = 100  # the anchors' training timesteps (ScheduleConfig's default)
SCHEDULERS = {
    "ddpm": lambda: DDPMScheduler(ScheduleConfig()),
    "ddim": lambda: DDIMScheduler(ScheduleConfig()),
    "consistency": lambda: ConsistencyScheduler(ScheduleConfig(), ConsistencyConfig()),
}


def abar(sch, t: int) -> float:
    return float(sch.alphas_cumprod[t])


def noised(sch, x0: torch.Tensor, t: int, gen: torch.Generator) -> torch.Tensor:
    """A draw of the forward process q(x_t | x0) = N(√ᾱ_t x0, (1 − ᾱ_t) I), written out here on purpose."""
    a = abar(sch, t)
    return a**0.5 * x0 + (1 - a) ** 0.5 * torch.randn(x0.shape, generator=gen)


def point_oracle(sch, x0: torch.Tensor):
    """The exact ε-prediction when all data is the single point x0: the noise that x_t carries."""
    return lambda x, t: (x - abar(sch, t) ** 0.5 * x0) / (1 - abar(sch, t)) ** 0.5


def gaussian_oracle(sch, m: float, s: float):
    """The exact ε-prediction E[ε | x_t] for data x0 ~ N(m, s²) in every dimension."""

    def eps(x, t):
        a = abar(sch, t)
        x0 = m + a**0.5 * s**2 / (a * s**2 + 1 - a) * (x - a**0.5 * m)  # E[x0 | x_t]
        return (x - a**0.5 * x0) / (1 - a) ** 0.5

    return eps


def test_anchor_schedule_ends_far_from_noise_and_cosine_does_not():
    lin = DDPMScheduler(ScheduleConfig())
    assert abs(float(lin.alphas_cumprod[-1]) - 0.60) < 0.01  # the anchors' ᾱ_T ≈ 0.60
    cos = DDPMScheduler(ScheduleConfig(beta_schedule="cosine"))
    assert float(cos.alphas_cumprod[-1]) < 1e-3


@pytest.mark.parametrize("kind", SCHEDULERS)
def test_timesteps_run_evenly_down_from_the_noisiest_and_the_walk_ends_clean(kind):
    sch = SCHEDULERS[kind]()
    for n in (1, 2, 3, 4, 8, 10, 16, T):
        sch.set_timesteps(n)
        ts = sch.timesteps.tolist()
        assert len(ts) == n and ts[0] == T - 1 and ts[-1] >= 0, (n, ts)
        gaps = [a - b for a, b in pairwise(ts)]
        if gaps:
            # strictly decreasing, evenly strided, and reaching to within two strides of t = 0
            assert min(gaps) > 0 and max(gaps) - min(gaps) <= 1 and ts[-1] < 2 * min(gaps), (n, ts)
        # each step hands over to the next timestep, the last one to the clean sample (-1)
        assert [sch.previous(t) for t in ts] == ts[1:] + [-1]
    for bad in (0, T + 1):
        with pytest.raises(ValueError):
            sch.set_timesteps(bad)


@pytest.mark.parametrize("kind", SCHEDULERS)
def test_given_timesteps_are_walked_as_given_and_anything_but_descending_training_timesteps_is_refused(kind):
    # diffusers' custom timesteps: how a recorded trajectory's steps are replayed (evolution.scoring)
    sch = SCHEDULERS[kind]()
    for given in ([99, 74, 49, 24], torch.tensor([90, 30, 5]), [0]):
        sch.set_timesteps(timesteps=given)
        ts = torch.as_tensor(given).tolist()
        assert sch.timesteps.dtype == torch.long and sch.timesteps.tolist() == ts
        assert [sch.previous(t) for t in ts] == ts[1:] + [-1]
    x, eps = torch.randn(4, 33), torch.randn(4, 33)
    sch.set_timesteps(timesteps=[99, 49])
    stepped = sch.step(eps, 99, x, noise=torch.zeros(4, 33)).prev_sample
    sch.set_timesteps(timesteps=[99, 49, 24])  # the step goes to the next given timestep, whatever the count
    assert torch.equal(stepped, sch.step(eps, 99, x, noise=torch.zeros(4, 33)).prev_sample)
    for bad in ([], [24, 49], [49, 49], [T, 10], [10, -1], [9.0, 3.0], [[9, 3]]):
        with pytest.raises(ValueError):
            sch.set_timesteps(timesteps=bad)
    with pytest.raises(ValueError, match="not both"):
        sch.set_timesteps(4, timesteps=[99, 49])


@pytest.mark.parametrize("steps", [T, 10, 4])
def test_a_ddpm_step_takes_data_noised_to_t_to_data_noised_to_the_next_timestep(steps):
    # With x0 known, the step must sample the posterior q(x_s | x_t, x0): a draw of q(x_t | x0) then comes
    # out as a draw of q(x_s | x0). A wrong mean or variance, or a stride ignored, shifts these statistics.
    sch = DDPMScheduler(ScheduleConfig())
    sch.set_timesteps(steps)
    gen = torch.Generator().manual_seed(0)
    x0 = torch.linspace(-1, 1, 33).expand(8000, 33)
    eps = point_oracle(sch, x0)
    ts = sch.timesteps.tolist()
    for t, s in list(pairwise(ts))[::3]:
        x_t = noised(sch, x0, t, gen)
        x_s = sch.step(eps(x_t, t), t, x_t, generator=gen).prev_sample
        mean, std = abar(sch, s) ** 0.5 * x0, (1 - abar(sch, s)) ** 0.5
        assert (x_s - mean).mean(0).abs().max() < 0.03, t
        assert abs((x_s - mean).std().item() - std) < 0.005, t


def test_the_last_ddpm_step_adds_no_noise():
    sch = DDPMScheduler(ScheduleConfig())
    sch.set_timesteps(4)
    x, eps = torch.randn(4, 33), torch.randn(4, 33)
    a = sch.step(eps, 0, x, noise=torch.zeros(4, 33)).prev_sample
    b = sch.step(eps, 0, x, noise=torch.ones(4, 33)).prev_sample
    assert torch.equal(a, b)
    assert not torch.equal(
        sch.step(eps, 33, x, noise=torch.zeros(4, 33)).prev_sample,
        sch.step(eps, 33, x, noise=torch.ones(4, 33)).prev_sample,
    )


@pytest.mark.parametrize("kind", ["ddpm", "ddim"])
def test_teacher_samplers_turn_noise_into_the_data_distribution(kind):
    # Data N(0.5, 0.3²) and its exact noise prediction: sampling from the marginal at the noisiest
    # timestep (the linear schedule keeps signal there) must give back that mean and spread.
    m, s = 0.5, 0.3
    sch = SCHEDULERS[kind]()
    sch.set_timesteps(T)
    gen = torch.Generator().manual_seed(0)
    a = abar(sch, T - 1)
    x = a**0.5 * m + (a * s**2 + 1 - a) ** 0.5 * torch.randn(8000, 33, generator=gen)
    eps = gaussian_oracle(sch, m, s)
    for t in sch.timesteps.tolist():
        x = sch.step(eps(x, t), t, x, generator=gen).prev_sample
    # (ancestral DDPM with the posterior variance runs ~3% narrow at 100 steps: its known discretisation error)
    assert abs(x.mean().item() - m) < 0.01 and abs(x.std().item() - s) < 0.015


def test_ddim_with_the_true_noise_recovers_x0():
    sch = DDIMScheduler(ScheduleConfig())
    sch.set_timesteps(10)
    g = torch.Generator().manual_seed(0)
    x0, eps = torch.randn(3, 33, generator=g), torch.randn(3, 33, generator=g)
    x = sch.add_noise(x0, eps, torch.full((3,), int(sch.timesteps[0])))
    for t in sch.timesteps.tolist():
        a = sch.alpha_bar(t, x)
        true_eps = (x - a.sqrt() * x0) / (1 - a).sqrt()
        x = sch.step(true_eps, t, x).prev_sample
    assert torch.allclose(x, x0, atol=1e-4)


def test_the_consistency_function_is_the_identity_at_t0():
    sch = ConsistencyScheduler(ScheduleConfig(), ConsistencyConfig())
    x = torch.randn(2, 33)
    assert torch.equal(sch.consistency_function(torch.randn(2, 33), 0, x), x)  # f(x, 0) = x


@pytest.mark.parametrize("steps", [1, 2, 4, 8])
def test_consistency_sampling_lands_on_the_data_and_renoises_to_the_next_timestep(steps):
    # All data is one point x0, so the exact model's consistency function maps any x_t to x0: every step
    # must denoise to x0, re-noise to a draw of q(x_s | x0) at the next timestep, and the last must end clean.
    sch = ConsistencyScheduler(ScheduleConfig(), ConsistencyConfig())
    sch.set_timesteps(steps)
    gen = torch.Generator().manual_seed(0)
    x0 = torch.linspace(-1, 1, 33).expand(8000, 33)
    eps = point_oracle(sch, x0)
    x = torch.randn(x0.shape, generator=gen)
    ts = sch.timesteps.tolist()
    for t, s in zip(ts, ts[1:] + [-1]):
        out = sch.step(eps(x, t), t, x, generator=gen)
        assert torch.allclose(out.pred_original_sample, x0, atol=1e-3), t
        x = out.prev_sample
        if s >= 0:
            mean, std = abar(sch, s) ** 0.5 * x0, (1 - abar(sch, s)) ** 0.5
            assert (x - mean).mean(0).abs().max() < 0.03 and abs((x - mean).std().item() - std) < 0.005, t
    assert torch.allclose(x, x0, atol=1e-3)
