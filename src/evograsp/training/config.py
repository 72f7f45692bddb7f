"""Training configuration (saved beside every checkpoint as ``train_config.json``)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from evograsp.bounds import check_number
from evograsp.errors import InputError
from evograsp.jsonio import JsonConfig
from evograsp.models.config import ModelConfig

STAGES = ("teacher", "distill")
#: the distillation's physics weights relative to the teacher's (its consistency loss is ~100× smaller)
DISTILL_PHYSICS_SCALE = 0.1


@dataclass(frozen=True)
class PhysicsWeights:
    """Weights of SPF, ERF, SRF in the training loss (each term weighted by ᾱ_t of the sample)."""

    spf: float = 0.05
    erf: float = 10.0
    srf: float = 1.0

    def scaled(self, factor: float) -> PhysicsWeights:
        return PhysicsWeights(self.spf * factor, self.erf * factor, self.srf * factor)

    @property
    def enabled(self) -> bool:
        return self.spf > 0 or self.erf > 0 or self.srf > 0


@dataclass(frozen=True)
class TrainConfig(JsonConfig):
    stage: str = "teacher"
    #: a dataset format of :func:`evograsp.data.load_dataset`, or "grasps" for a canonical grasp file
    data_format: str = "multidex"
    data_root: str = ""
    split: str = "train"
    out: str = "runs/teacher"
    steps: int = 30000
    objects_per_batch: int = 8
    grasps_per_object: int = 32
    lr: float = 5e-4
    min_lr: float = 2e-5
    warmup: int = 500
    weight_decay: float = 1e-4
    grad_clip: float = 1.0
    physics: PhysicsWeights = field(default_factory=PhysicsWeights)
    augment: bool = True
    seed: int = 0
    checkpoint_every: int = 1000
    log_every: int = 50
    #: noise (σ) added to the training poses: the paper's deliberately weak model (0 = clean data)
    pose_noise: float = 0.0
    # distillation
    teacher: str = ""
    ema_decay: float = 0.95
    #: teacher solver from t to t - skip (the issue: one step, t → t-1)
    skip: int = 1
    #: the teacher's architecture and schedule (a student copies its teacher's)
    model: ModelConfig = field(default_factory=ModelConfig)
    #: canonical grasp files trained on beside the dataset (e.g. ``data synth``'s grasps.safetensors)
    extra_data: tuple[str, ...] = ()
    #: a model folder to start from (finetuning): its weights and normaliser, instead of a fresh
    #: network (teacher) or the teacher's weights (distill)
    init: str = ""
    #: a model folder whose object encoder a new teacher starts from (any hand's; the denoiser is fresh)
    init_encoder: str = ""
    #: the hand whose grasps the data must be (a registry name); the model is made for it
    hand: str = "shadow"

    def __post_init__(self):
        from evograsp.hand.registry import get_hand

        get_hand(self.hand)  # an unknown hand is one line, before anything loads
        object.__setattr__(self, "extra_data", tuple(self.extra_data))
        if self.stage not in STAGES:
            raise InputError(f"stage must be one of {STAGES}")
        if self.stage == "distill" and not self.teacher:
            raise InputError("distillation needs --teacher PATH (a teacher model folder)")
        # an infinite rate or weight passes the commands' sign checks and trains to non-finite weights
        for part in (self, self.physics):
            for f in dataclasses.fields(part):
                value = getattr(part, f.name)
                if isinstance(value, float) and not math.isfinite(value):
                    raise InputError(f"{f.name} must be a finite number, got {value}")

    @staticmethod
    def from_dict(d: dict) -> TrainConfig:
        d = dict(d)
        d["physics"] = PhysicsWeights(**d.get("physics", {}))
        d["model"] = ModelConfig.from_dict(d.get("model", {}))
        try:
            return TrainConfig(**d)
        except TypeError as e:
            raise InputError(f"train config: {e}") from None


#: what each stage trains with unless told otherwise (``evograsp train``'s option defaults are read here)
PRESETS: dict[str, dict] = {
    "teacher": {"steps": 30000, "lr": 5e-4},
    "distill": {"steps": 10000, "lr": 1e-4, "warmup": 200, "physics": PhysicsWeights().scaled(DISTILL_PHYSICS_SCALE)},
}


def preset(stage: str, **settings) -> TrainConfig:
    """The :class:`TrainConfig` of ``stage``'s preset with ``settings`` over it."""
    if stage not in PRESETS:
        raise InputError(f"stage must be one of {STAGES}")
    return TrainConfig(stage=stage, **{**PRESETS[stage], **settings})


@dataclass(frozen=True)
class PolishConfig(JsonConfig):
    #: the consistency model folder to polish
    model: str = ""
    out: str = "runs/polish"
    #: the training objects: a dataset of :func:`evograsp.data.load_dataset` (its grasps are not used), or
    #: "grasps" for a canonical grasp file's objects
    data_format: str = "multidex"
    data_root: str = ""
    split: str = "train"
    rounds: int = 2
    #: chains drawn per object, step count and round
    draws: int = 256
    #: the network step counts drawn (each its own chains; the targets of all are trained together)
    step_counts: tuple[int, ...] = (4, 1)
    #: share of each object's projected samples trained on, best first by rank_key (1: all)
    keep: float = 1.0
    #: training steps per round
    steps: int = 600
    lr: float = 5e-5
    warmup: int = 50
    weight_decay: float = 1e-4
    grad_clip: float = 1.0
    objects_per_batch: int = 8
    grasps_per_object: int = 48
    #: m: the surface points' distance is measured in these units
    point_scale: float = 0.01
    seed: int = 0
    checkpoint_every: int = 200
    log_every: int = 50

    def __post_init__(self):
        object.__setattr__(self, "step_counts", tuple(int(s) for s in self.step_counts))
        if not self.model:
            raise InputError("polishing needs --model PATH (a consistency model folder)")
        for name in ("rounds", "draws", "steps", "objects_per_batch", "grasps_per_object", "checkpoint_every"):
            check_number(getattr(self, name), name, low=1, integer=True)
        if not self.step_counts or any(s < 1 for s in self.step_counts):
            raise InputError(f"step counts must be 1 or more, got {list(self.step_counts)}")
        check_number(self.keep, "keep", low=0, high=1, low_open=True)
        for name in ("lr", "grad_clip", "point_scale"):
            check_number(getattr(self, name), name, low=0, low_open=True)
        check_number(self.weight_decay, "weight_decay", low=0)

    @staticmethod
    def from_dict(d: dict) -> PolishConfig:
        try:
            return PolishConfig(**d)
        except TypeError as e:
            raise InputError(f"polish config: {e}") from None


#: what ``evograsp train polish`` does unless told otherwise
POLISH_DEFAULTS = PolishConfig(model="(the model)")
