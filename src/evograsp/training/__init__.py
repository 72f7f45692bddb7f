"""Training: the teacher and the physics-aware consistency distillation.

The names are imported on first use, so that a command's ``--help`` reads the training presets
(:mod:`evograsp.training.config`, torch-free) without loading the trainer."""

from evograsp.lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "PhysicsWeights": "evograsp.training.config",
        "TrainConfig": "evograsp.training.config",
        "Trainer": "evograsp.training.trainer",
    },
)
__all__ = ["PhysicsWeights", "TrainConfig", "Trainer"]
