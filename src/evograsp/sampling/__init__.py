"""Grasp sampling: schedulers driven by a model, with optional physics guidance.

``from evograsp.sampling import GraspSampler, SamplingConfig, …``. The names are imported on first use,
so reading the sampling defaults (:mod:`evograsp.sampling.defaults`: the command line's option defaults,
evolution's settings) does not load torch.
"""

from __future__ import annotations

from evograsp.lazy import lazy_exports

_EXPORTS = {
    "DEFAULT_OVERSAMPLE": "evograsp.sampling.defaults",
    "DEFAULT_PROJECT_STEPS": "evograsp.sampling.defaults",
    "RAW_SAMPLING": "evograsp.sampling.defaults",
    "SAMPLING": "evograsp.sampling.defaults",
    "SOLVERS": "evograsp.sampling.defaults",
    "SamplingConfig": "evograsp.sampling.defaults",
    "sampling_defaults": "evograsp.sampling.defaults",
    "PhysicsGuidance": "evograsp.sampling.guidance",
    "GraspSampler": "evograsp.sampling.sampler",
    "SampleResult": "evograsp.sampling.sampler",
    "check_model_hand": "evograsp.sampling.sampler",
    "check_sampling": "evograsp.sampling.sampler",
    "make_scheduler": "evograsp.sampling.sampler",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
