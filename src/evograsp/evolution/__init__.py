"""Evolution: Handpose-wise Preference Optimisation (HPO) with LoRA adapters.

``from evograsp.evolution import EvolveConfig, Evolver, SimPreference, …``. The names are imported on first
use, so reading the settings (:mod:`evograsp.evolution.config`, e.g. the command line's option defaults)
does not load torch.
"""

from __future__ import annotations

from evograsp.lazy import lazy_exports

_EXPORTS = {
    "EvolveConfig": "evograsp.evolution.config",
    "LoraSettings": "evograsp.evolution.config",
    "MODES": "evograsp.evolution.config",
    "Evolver": "evograsp.evolution.evolve",
    "Evaluator": "evograsp.evolution.evaluation",
    "SimEvaluator": "evograsp.evolution.evaluation",
    "sim_evaluator": "evograsp.evolution.evaluation",
    "hand_model": "evograsp.evolution.hands",
    "model_hand": "evograsp.evolution.hands",
    "RunPlan": "evograsp.evolution.runs",
    "RunResult": "evograsp.evolution.runs",
    "evolve_runs": "evograsp.evolution.runs",
    "plan_runs": "evograsp.evolution.runs",
    "BatchSource": "evograsp.evolution.feedback",
    "PreferenceSource": "evograsp.evolution.feedback",
    "AdaptedModel": "evograsp.evolution.lora",
    "load_adapter": "evograsp.evolution.lora",
    "diffusion_dpo_loss": "evograsp.evolution.loss",
    "gaussian_kl": "evograsp.evolution.loss",
    "gaussian_log_ratio": "evograsp.evolution.loss",
    "hpo_loss": "evograsp.evolution.loss",
    "CallablePreference": "evograsp.evolution.preferences",
    "Labels": "evograsp.evolution.preferences",
    "Region": "evograsp.evolution.preferences",
    "RegionPreference": "evograsp.evolution.preferences",
    "SimPreference": "evograsp.evolution.preferences",
    "top_k_preferred": "evograsp.evolution.preferences",
    "touches_region": "evograsp.evolution.preferences",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
