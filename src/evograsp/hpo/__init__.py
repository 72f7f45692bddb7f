"""Evolution: Handpose-wise Preference Optimisation (HPO) with LoRA adapters.

``from evograsp.hpo import EvolveConfig, Evolver, SimPreference, …``. The names are imported on first
use, so reading the settings (:mod:`evograsp.hpo.config`, e.g. the command line's option defaults)
does not load torch.
"""

from __future__ import annotations

from evograsp.lazy import lazy_exports

_EXPORTS = {
    "EvolveConfig": "evograsp.hpo.config",
    "LoraSettings": "evograsp.hpo.config",
    "MODES": "evograsp.hpo.config",
    "Evolver": "evograsp.hpo.evolve",
    "Evaluator": "evograsp.hpo.evaluation",
    "SimEvaluator": "evograsp.hpo.evaluation",
    "sim_evaluator": "evograsp.hpo.evaluation",
    "hand_model": "evograsp.hpo.hands",
    "model_hand": "evograsp.hpo.hands",
    "RunPlan": "evograsp.hpo.runs",
    "RunResult": "evograsp.hpo.runs",
    "evolve_runs": "evograsp.hpo.runs",
    "plan_runs": "evograsp.hpo.runs",
    "BatchSource": "evograsp.hpo.sources",
    "PreferenceSource": "evograsp.hpo.sources",
    "AdaptedModel": "evograsp.hpo.lora",
    "load_adapter": "evograsp.hpo.lora",
    "diffusion_dpo_loss": "evograsp.hpo.loss",
    "gaussian_kl": "evograsp.hpo.loss",
    "gaussian_log_ratio": "evograsp.hpo.loss",
    "hpo_loss": "evograsp.hpo.loss",
    "CallablePreference": "evograsp.hpo.preferences",
    "Labels": "evograsp.hpo.preferences",
    "Region": "evograsp.hpo.preferences",
    "RegionPreference": "evograsp.hpo.preferences",
    "SimPreference": "evograsp.hpo.preferences",
    "top_k_preferred": "evograsp.hpo.preferences",
    "touches_region": "evograsp.hpo.preferences",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
