"""Evolution: Handpose-wise Preference Optimisation (HPO) with LoRA adapters."""

from evograsp.hpo.evolve import EvolveConfig, Evolver, sim_evaluator
from evograsp.hpo.lora import AdaptedModel, LoraSettings, load_adapter
from evograsp.hpo.loss import diffusion_dpo_loss, gaussian_kl, gaussian_log_ratio, hpo_loss
from evograsp.hpo.preferences import (
    CallablePreference, Labels, Region, RegionPreference, SimPreference, top_k_preferred, touches_region,
)  # fmt: skip

__all__ = [
    "AdaptedModel", "CallablePreference", "EvolveConfig", "Evolver", "Labels", "LoraSettings", "Region",
    "RegionPreference", "SimPreference", "diffusion_dpo_loss", "gaussian_kl", "gaussian_log_ratio", "hpo_loss", "load_adapter",
    "sim_evaluator", "top_k_preferred", "touches_region",
]  # fmt: skip
