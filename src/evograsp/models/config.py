"""Configuration of a grasp generation model (saved as ``config.json`` beside ``model.safetensors``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from evograsp.errors import InputError
from evograsp.jsonio import JsonConfig

MODEL_KINDS = ("teacher", "consistency")


@dataclass(frozen=True)
class EncoderConfig:
    """Point-cloud encoder: two set-abstraction levels (FPS + kNN + shared MLP + max-pool), then
    ``self_attention_layers`` transformer layers over the ``num_tokens`` level-2 centres."""

    num_points: int = 2048
    level1_centres: int = 256
    level1_neighbours: int = 16
    level1_width: int = 64
    num_tokens: int = 64
    level2_neighbours: int = 8
    level2_width: int = 128
    width: int = 256
    self_attention_layers: int = 1
    heads: int = 4


@dataclass(frozen=True)
class DenoiserConfig:
    """The pose denoiser: the pose as one token, ``blocks`` × (ResBlock + cross-attention to the object tokens)."""

    pose_dim: int = 33
    width: int = 256
    blocks: int = 4
    heads: int = 4
    mlp_ratio: int = 2
    time_embedding: int = 128
    dropout: float = 0.0


@dataclass(frozen=True)
class ScheduleConfig:
    """The diffusion schedule the model was trained with (the anchors': 100 steps, linear 1e-4 → 1e-2)."""

    num_train_timesteps: int = 100
    beta_start: float = 1e-4
    beta_end: float = 1e-2
    beta_schedule: str = "linear"


@dataclass(frozen=True)
class ConsistencyConfig:
    """LCM-style boundary scalings: c_skip = σ²/((s t)² + σ²), c_out = s t / sqrt((s t)² + σ²)."""

    sigma_data: float = 0.5
    timestep_scaling: float = 10.0


@dataclass(frozen=True)
class ModelConfig(JsonConfig):
    kind: str = "teacher"
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    denoiser: DenoiserConfig = field(default_factory=DenoiserConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    consistency: ConsistencyConfig = field(default_factory=ConsistencyConfig)
    #: hand-root → anchor offset (root frame): the model's translation is this point, near the grasp
    #: centre in front of the palm, so that rotation errors do not swing the hand by the forearm's length.
    anchor_offset: tuple[float, float, float] = (0.01, -0.03, 0.35)

    def __post_init__(self):
        if self.kind not in MODEL_KINDS:
            raise InputError(f"model kind must be one of {MODEL_KINDS}, got {self.kind!r}")

    @staticmethod
    def from_dict(d: dict) -> ModelConfig:
        try:
            return ModelConfig(
                kind=d.get("kind", "teacher"),
                encoder=EncoderConfig(**d.get("encoder", {})),
                denoiser=DenoiserConfig(**d.get("denoiser", {})),
                schedule=ScheduleConfig(**d.get("schedule", {})),
                consistency=ConsistencyConfig(**d.get("consistency", {})),
                anchor_offset=tuple(d.get("anchor_offset", (0.01, -0.03, 0.35))),
            )
        except TypeError as e:
            raise InputError(f"model config has unknown or missing fields: {e}") from None
