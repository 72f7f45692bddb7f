"""Grasp generation networks: point-cloud encoder, pose denoiser, normaliser, checkpoints.

The names are imported on first use, so that reading a model's or a training's configuration
(:mod:`evograsp.models.config`, torch-free) does not load torch."""

from evograsp.lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "ModelConfig": "evograsp.models.config",
        "GraspModel": "evograsp.models.grasp_model",
        "ObjectBatch": "evograsp.models.grasp_model",
        "batch_objects": "evograsp.models.grasp_model",
        "prepare_object": "evograsp.models.grasp_model",
    },
)
__all__ = ["GraspModel", "ModelConfig", "ObjectBatch", "batch_objects", "prepare_object"]
