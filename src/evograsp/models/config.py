"""Configuration of a grasp generation model (saved as ``config.json`` beside ``model.safetensors``)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

from evograsp.bounds import check_number
from evograsp.errors import InputError
from evograsp.jsonio import JsonConfig

MODEL_KINDS = ("teacher", "consistency")
BETA_SCHEDULES = ("linear", "cosine")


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
    #: the hand whose poses the model makes (a registry name, :mod:`evograsp.hand.registry`); its pose is
    #: translation 3 + rot6d 6 + that hand's joints, so ``denoiser.pose_dim`` must be its ``pose_dim``
    hand: str = "shadow"

    def __post_init__(self):
        if self.kind not in MODEL_KINDS:
            raise InputError(f"model kind must be one of {MODEL_KINDS}, got {self.kind!r}")
        from evograsp.hand.registry import get_hand

        dim = get_hand(self.hand).pose_dim  # an unknown hand is one line here
        if self.denoiser.pose_dim != dim:
            raise InputError(
                f"model config: pose_dim {self.denoiser.pose_dim} is not the {self.hand} hand's ({dim}: "
                "translation 3 + rot6d 6 + its joints)"
            )
        # a hand-edited or foreign config.json: every size a positive integer, every rate finite and in
        # range, so that a bad one is refused here rather than building a network that samples NaN
        for part in (self.encoder, self.denoiser):
            for f in fields(part):
                if f.name != "dropout":
                    check_number(getattr(part, f.name), f"model config {f.name}", low=1, integer=True)
        e, d, sch, c = self.encoder, self.denoiser, self.schedule, self.consistency
        check_number(d.dropout, "model config dropout", low=0, high=0.99)
        for width, heads in ((e.width, e.heads), (d.width, d.heads)):
            if width % heads:
                raise InputError(f"model config: width {width} is not a multiple of its {heads} attention heads")
        check_number(sch.num_train_timesteps, "model config num_train_timesteps", low=1, integer=True)
        check_number(sch.beta_start, "model config beta_start", low=0, high=1, low_open=True)
        check_number(sch.beta_end, "model config beta_end", low=0, high=1, low_open=True)
        if not sch.beta_start <= sch.beta_end:
            raise InputError(f"model config: beta_start {sch.beta_start} must not exceed beta_end {sch.beta_end}")
        if sch.beta_schedule not in BETA_SCHEDULES:
            raise InputError(f"model config beta_schedule must be one of {BETA_SCHEDULES}, got {sch.beta_schedule!r}")
        check_number(c.sigma_data, "model config sigma_data", low=0, low_open=True)
        check_number(c.timestep_scaling, "model config timestep_scaling", low=0, low_open=True)
        if len(self.anchor_offset) != 3:
            raise InputError(f"model config anchor_offset must be 3 numbers, got {self.anchor_offset!r}")
        for x in self.anchor_offset:
            check_number(x, "model config anchor_offset", low=-1, high=1)

    @staticmethod
    def for_hand(hand: str, **overrides) -> ModelConfig:
        """The default architecture sized for ``hand``'s poses, its anchor in front of that hand's palm."""
        from evograsp.hand.registry import get_hand

        desc = get_hand(hand)
        d = ModelConfig().to_dict()
        d["hand"] = desc.name
        d["denoiser"] = {**d["denoiser"], "pose_dim": desc.pose_dim}
        d["anchor_offset"] = list(desc.grasp_anchor or grasp_centre(desc.name))
        for k, v in overrides.items():
            d[k] = {**d[k], **v} if isinstance(v, dict) else v
        return ModelConfig.from_dict(d)

    @staticmethod
    def from_dict(d: dict) -> ModelConfig:
        known = {f.name for f in fields(ModelConfig)}
        if not isinstance(d, dict) or set(d) - known:
            extra = sorted(set(d) - known) if isinstance(d, dict) else []
            raise InputError(
                f"not an evograsp model config (unknown fields {', '.join(extra[:4]) or type(d).__name__}): "
                "give a folder written by evograsp (config.json + model.safetensors)"
            )
        try:
            return ModelConfig(
                kind=d.get("kind", "teacher"),
                encoder=EncoderConfig(**d.get("encoder", {})),
                denoiser=DenoiserConfig(**d.get("denoiser", {})),
                schedule=ScheduleConfig(**d.get("schedule", {})),
                consistency=ConsistencyConfig(**d.get("consistency", {})),
                anchor_offset=tuple(d.get("anchor_offset", (0.01, -0.03, 0.35))),
                hand=d.get("hand", "shadow"),
            )
        except (TypeError, AttributeError) as e:
            raise InputError(f"model config has unknown, missing or malformed fields: {e}") from None


def grasp_centre(hand: str) -> tuple[float, float, float]:
    """A point in the hand-root frame where the hand's grasps close (the model's translation anchor):
    the mean of the fingertips at the open hand, moved 3 cm out along the palm normal."""
    import torch

    from evograsp.hand import load_hand
    from evograsp.hand.registry import get_hand

    desc = get_hand(hand)
    model = load_hand(n_surface=512, hand=desc, dtype=torch.float64)
    pose = torch.zeros(1, desc.pose_dim, dtype=torch.float64)
    pose[0, 3] = pose[0, 7] = 1.0
    pose[0, 9:] = torch.tensor(desc.open_joints, dtype=torch.float64)
    tips = model.fingertips(pose)[0].mean(0) + 0.03 * torch.tensor(desc.palm_normal, dtype=torch.float64)
    return tuple(round(float(x), 4) for x in tips)
