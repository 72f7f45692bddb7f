"""The sampling defaults, written once (torch-free, so the CLI imports nothing heavy for its ``--help``).

:data:`SAMPLING` is what every user of the generator gets unless it says otherwise (a hand's description may
change some of it for that hand: :func:`sampling_defaults`, the one place that reads those changes):
``GraspSampler(model).sample(obj, n)`` in Python, ``evograsp grasp`` (its option defaults are read from
it), the demo and the held-out evaluation's settings that evolution does not fix itself
(:meth:`evograsp.evolution.config.EvolveConfig.eval_sampling`). :meth:`SamplingConfig.raw` is the network's own
output (no projection, no over-sampling): what evolution's training rounds sample, and the speed
reference of the benchmarks.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from evograsp.errors import InputError

#: the teacher's solvers ("auto": DDPM); a consistency model has one sampler of its own
SOLVERS = ("auto", "ddpm", "ddim")
#: how the guidance's ERF is reduced over the hand's penetrating points (the metric's is the max)
ERF_REDUCTIONS = ("sum", "max")
#: how the over-sampling chooses: "critic" (the hand's grasp critic, evograsp.models.critic), "contact" (the
#: fingers' gap to the surface, sampling.projection.rank_key), "auto" (the critic where the hand ships one)
RANKINGS = ("auto", "critic", "contact")


@dataclass(frozen=True)
class SamplingConfig:
    """Every setting of one sampling pipeline (network steps, guidance, post-processing)."""

    #: sampling steps (a consistency model: 1, 2, 4, 8 are its trained ones)
    steps: int = 4
    #: physics-guided steps (False: the real-time mode)
    guided: bool = True
    #: the teacher's solver (:data:`SOLVERS`); a consistency model takes "auto" only
    solver: str = "auto"
    #: the guidance energy's ERF weight (the anchors' 0.2) and its strength λ (1: the noise replaced)
    erf_weight: float = 0.2
    strength: float = 1.0
    erf_reduce: str = "sum"
    #: physics descent steps on the final guided sample (v1's default was 10) and their size
    refine_steps: int = 0
    refine_size: float = 0.05
    #: projection steps out of the object (sampling.projection): 30 chosen under protocol v2 on 10 MultiDex
    #: *training* objects (bench/bench_guidance.py), then, with the finger reach and over-sampling, 20 (with
    #: 3× over-sampling: more grasps that hold in less time than 30 steps with 2×, on procedural and MultiDex
    #: training objects, bench/bench_projection.py)
    project_steps: int = 20
    #: grasps drawn per grasp kept: the kept ones are those ``ranking`` puts first after the projection; k = 3
    #: chosen under protocol v2, with the contact gap's ranking (sampling.projection.rank_key), on procedural
    #: and MultiDex *training* objects (bench/bench_projection.py)
    oversample: int = 3
    #: how the over-sampling picks its grasps (:data:`RANKINGS`; grasps still deep in the object last either
    #: way): the ShadowHand's critic keeps, of the same candidates, grasps that hold more often by
    #: DexGraspBench's test than the contact gap does (docs/GENERATION.md, "The ranking: a critic")
    ranking: str = "auto"

    def __post_init__(self):
        if self.steps < 1:
            raise InputError(f"sampling steps must be at least 1, got {self.steps}")
        if self.solver not in SOLVERS:
            raise InputError(f"unknown solver '{self.solver}' (one of {', '.join(SOLVERS)})")
        if self.erf_reduce not in ERF_REDUCTIONS:
            raise InputError(f"erf_reduce must be one of {', '.join(ERF_REDUCTIONS)}, got {self.erf_reduce!r}")
        if self.refine_steps < 0 or self.project_steps < 0:
            raise InputError("refine_steps and project_steps must be 0 or more")
        if self.oversample < 1:
            raise InputError(f"oversample must be at least 1, got {self.oversample}")
        if self.ranking not in RANKINGS:
            raise InputError(f"unknown ranking '{self.ranking}' (one of {', '.join(RANKINGS)})")

    @classmethod
    def raw(cls, **settings) -> SamplingConfig:
        """The network's own output: the default settings without the post-processing (no projection,
        no over-sampling; ``settings`` may set any field)."""
        return cls(**{"project_steps": 0, "oversample": 1, **settings})

    @property
    def is_raw(self) -> bool:
        """Whether the output is the network's as sampled (no refinement, projection or over-sampling)."""
        return not (self.refine_steps and self.guided) and not self.project_steps and self.oversample == 1

    def label(self, model: str = "CM") -> str:
        """A pipeline's name in tables: ``model``-steps, guidance, then the post-processing, e.g.
        "CM-4 guided + project 20, best of 3" or "teacher DDPM-100 guided (raw)" (one step has no guidance)."""
        name = f"{model}-{self.steps}" + ("" if self.steps == 1 else " guided" if self.guided else " real-time")
        if self.refine_steps and self.guided:
            name += f" + refine {self.refine_steps}"
        if self.project_steps:
            name += f" + project {self.project_steps}"
        if self.oversample > 1:
            name += f", best of {self.oversample}"
        return name + (" (raw)" if self.is_raw else "")

    def replace(self, **settings) -> SamplingConfig:
        return replace(self, **settings)

    def to_dict(self) -> dict:
        return asdict(self)


#: the one set of sampling defaults (see the module's docstring)
SAMPLING = SamplingConfig()


#: what a hand's description may change: the post-processing only, so the network's own sampling (and
#: :data:`RAW_SAMPLING`, the benchmarks' raw rows) is every hand's
HAND_SETTINGS = ("project_steps", "oversample")


def sampling_defaults(hand: str | None = None) -> SamplingConfig:
    """The defaults a hand's grasps are sampled with: :data:`SAMPLING` with the changes its description makes
    (:attr:`~evograsp.hand.description.HandDescription.sampling`; ``hand``: a registry name or a description,
    None: the default hand). The ShadowHand makes none; LEAP's and Allegro's networks sink deeper into the object
    and take a longer projection (docs/GENERATION.md, "Per-hand defaults")."""
    from evograsp.hand.registry import get_hand  # lazily: this module stays light for the CLI's --help

    desc = get_hand() if hand is None else get_hand(hand)
    if not desc.sampling:
        return SAMPLING
    other = sorted(k for k, _ in desc.sampling if k not in HAND_SETTINGS)
    if other:
        only = ", ".join(HAND_SETTINGS)
        raise InputError(f"hand {desc.name}: a hand's sampling defaults change only {only}, not {', '.join(other)}")
    return SAMPLING.replace(**dict(desc.sampling))


#: the raw network (:meth:`SamplingConfig.raw`)
RAW_SAMPLING = SamplingConfig.raw()

# the names this module offered before SamplingConfig: the same values, read from it
DEFAULT_PROJECT_STEPS = SAMPLING.project_steps
DEFAULT_OVERSAMPLE = SAMPLING.oversample
