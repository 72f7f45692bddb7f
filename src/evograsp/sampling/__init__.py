"""Grasp sampling: schedulers driven by a model, with optional physics guidance."""

from evograsp.sampling.guidance import PhysicsGuidance
from evograsp.sampling.sampler import (
    DEFAULT_OVERSAMPLE,
    DEFAULT_PROJECT_STEPS,
    SOLVERS,
    GraspSampler,
    SampleResult,
    check_sampling,
    make_scheduler,
)

__all__ = [
    "DEFAULT_OVERSAMPLE",
    "DEFAULT_PROJECT_STEPS",
    "SOLVERS",
    "GraspSampler",
    "PhysicsGuidance",
    "SampleResult",
    "check_sampling",
    "make_scheduler",
]
