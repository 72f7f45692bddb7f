"""The evolve loop's settings, with no torch import: the command line's options are generated from them
(each field's default, type and ``metadata["help"]``: :mod:`evograsp.commands.options`), so that
``evograsp --help`` stays fast and each setting is written once."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

from evograsp.bounds import MAX_DRAWS, check_number
from evograsp.errors import InputError
from evograsp.sampling.defaults import SAMPLING, SamplingConfig

#: what each scored step's Gaussian is evaluated at: the step's next sample x_{n-1} (the paper's HPO), or the
#: trajectory's final grasp x_0 noised as the step would (√ᾱ_s x_0): see
#: :func:`evograsp.evolution.scoring.transition_terms`
TARGETS = ("next", "endpoint")
#: which policy the log-ratios are taken against: the base network (adapter disabled, the paper's), or
#: the policy as it was at the start of the round ("previous": the trust region moves with the policy)
REFERENCES = ("base", "previous")
#: what the pull pulls towards: the trajectories' final samples ("sample") or the poses that were judged
#: — the samples after the projection out of the object ("judged"; the same without a projection)
PULL_TARGETS = ("sample", "judged")


@dataclass(frozen=True)
class LoraSettings:
    """Anchor values: rank 16, dropout 0.01 (α = rank: scaling 1)."""

    rank: int = 16
    alpha: int = 16
    dropout: float = 0.01


#: how the shake test's outcomes become labels (``EvolveConfig.labels``; kept in step with
#: :data:`evograsp.evolution.preferences.LABEL_RULES`, which this module cannot import without torch)
LABEL_RULES = ("top-k", "graded")
#: one adapter per object, or one adapter on all the objects together
MODES = ("per-object", "dataset")
#: how the learning rate moves between rounds (``EvolveConfig.lr_rule``)
LR_RULES = ("headroom", "paper")
#: the largest seed any command takes (seeds are 0 … MAX_SEED: torch generators take 64-bit seeds)
MAX_SEED = 2**63 - 1


@dataclass(frozen=True)
class EvolveConfig:
    """Every setting of an evolution run, checked here and nowhere else: a bad value raises
    :class:`~evograsp.errors.InputError` (one line, exit 2 on the command line) before anything is written."""

    #: rounds after round 0 (the starting model's held-out evaluation); 0 evaluates the starting model only
    rounds: int = field(
        default=10,
        metadata={
            "help": (
                "rounds after round 0 (the starting model's held-out evaluation; 0: that alone); with human labels: "
                "at most this many labelled batches"
            )
        },
    )
    steps: int = field(default=4, metadata={"help": "K sampling steps (≥ 2)"})
    num: int = field(default=32, metadata={"help": "grasps sampled per object per round"})
    beta: float = field(
        default=1.0, metadata={"help": "β of the preference loss: the scale of the log-ratios to the reference"}
    )
    n_ft: int = field(default=3, metadata={"help": "finetuning passes per round"})
    #: round 1's learning rate; later rounds' follow ``lr_rule``
    lr: float = field(default=1.5e-3, metadata={"help": "round 1's learning rate (later rounds': the lr rule)"})
    lr_min: float = field(default=1e-5, metadata={"help": "the smallest learning rate the paper's rule gives"})
    lr_max: float = field(default=1.5e-3, metadata={"help": "the largest learning rate either rule gives"})
    #: how the learning rate moves between rounds (:data:`LR_RULES`): "headroom" — lr_max × the share of
    #: the last labelled batch that missed the goal (the source's goal rate: success, or for a region
    #: preference holding without touching), so the step shrinks as the goal is met and stays large while
    #: most of the batch misses it; "paper" — the paper's rule: ×lr_down when the goal rate improved, ×lr_up
    #: when it dropped (within ``lr_band``: no change). The paper's rule lowers the lr after every gain, so a
    #: preference that needs a long way to go (a region to leave) slows just as it begins to work; headroom
    #: keeps the step large while the goal is mostly missed (how it was chosen: docs/journal/evolution-tuning.md)
    lr_rule: str = field(
        default="headroom",
        metadata={
            "help": (
                "how the lr moves between rounds: headroom (lr-max × the share of the last batch that missed the "
                "goal) or paper (×lr-down after a gain, ×lr-up after a loss)"
            )
        },
    )
    #: the paper's rule: ×lr_down when the goal rate improves, ×lr_up when it drops
    lr_down: float = field(
        default=0.7,
        metadata={"help": "the adaptive lr's factor after a round whose goal rate rose (1: never lower it)"},
    )
    lr_up: float = field(default=1.4, metadata={"help": "the adaptive lr's factor after a round whose goal rate fell"})
    #: ... but only for a change beyond this many standard errors of the difference (0: any change)
    lr_band: float = field(
        default=1.0,
        metadata={
            "help": "the paper's rule changes the lr only for a change beyond this many standard errors (0: any)"
        },
    )
    loss: str = field(
        default="hpo", metadata={"help": "hpo or dpo (paired Diffusion-DPO)"}
    )  # or "dpo" (paired Diffusion-DPO)
    balance: bool = field(
        default=True,
        metadata={"help": "weigh the preferred and the non-preferred trajectories equally in the HPO loss"},
    )
    clip: float | None = field(default=2.0, metadata={"help": "clamp of each log-ratio to ±this (None: no clip)"})
    #: weight of the KL(πθ ‖ πref) penalty of each scored step: keeps the policy near the reference
    kl: float = field(
        default=0.25, metadata={"help": "weight of the KL penalty that keeps the policy near the reference (0: off)"}
    )
    guided: bool = field(default=True, metadata={"help": "physics-guided sampling of the training and held-out grasps"})
    #: what each scored step's Gaussian is evaluated at: "next" (the step's next sample, the paper's HPO)
    #: or "endpoint" (the trajectory's final grasp; see :func:`evograsp.evolution.scoring.transition_terms`)
    target: str = field(
        default="next",
        metadata={
            "help": (
                "what each scored step's Gaussian is evaluated at: next (the step's next sample, the paper's HPO) or "
                "endpoint (the trajectory's final grasp)"
            )
        },
    )
    #: what the log-ratios (and the clip and KL of the trust region) are taken against: "base" (the
    #: network with the adapter disabled, the paper's) or "previous" (the policy at the start of each
    #: round, as it was before that round's finetuning: each round is one trust-region step from the
    #: last, so the policy can keep moving round after round instead of settling at a fixed distance
    #: from the base). Either way no second copy of the network: the reference's means are computed
    #: once per round, before the first update. The moving policy needs a tether to the base: the depth
    #: tether below (or the anchor) (how it was chosen: docs/journal/evolution-tuning.md)
    reference: str = field(
        default="previous",
        metadata={
            "help": (
                "what the log-ratios are taken against: base (the network with the adapter disabled, the paper's) or "
                "previous (the policy at the start of each round)"
            )
        },
    )
    #: weight of a KL(πθ ‖ π_base) penalty to the base network (adapter disabled) besides the KL to the
    #: reference: with the moving reference ("previous") each round is one trust-region step from the
    #: last and nothing holds the policy near the base, so it can wander (in depth, with the shake-test
    #: labels); the anchor is a tether that holds the whole policy near the base (0: none; with the base
    #: reference it adds to ``kl``). Off by default: the depth tether below holds depth alone and leaves
    #: the policy free to move elsewhere (how it was chosen: docs/journal/evolution-tuning.md)
    anchor: float = field(
        default=0.0,
        metadata={
            "help": (
                "weight of a KL penalty to the base network besides the one to the reference (with the previous "
                "reference: a tether that keeps the moving policy near the base; 0: off)"
            )
        },
    )
    #: weight of the depth tether (0: off): each scored step's consistency estimate f_θ(x_n) is penalised,
    #: per mm, for penetrating the object deeper than the base network's estimate at the same state
    #: (hinge: max(0, depth_θ − depth_base), the hand's deepest surface point, the guidance's 512
    #: points). The anchor holds the whole policy near the base; the tether holds only depth there, the
    #: drift of a policy free to move, and leaves it free to move elsewhere — away from a forbidden region,
    #: say. Depth is never rewarded: a shallower estimate than the base's costs nothing and gains nothing
    #: (how it was chosen: docs/journal/evolution-tuning.md)
    depth_tether: float = field(
        default=1.0,
        metadata={
            "help": (
                "weight (per mm) of the penalty on each step's estimate for going deeper into the object than the "
                "base network's estimate at the same state (0: off)"
            )
        },
    )
    #: weight of the pull (0: off, the paper's HPO): each scored step's consistency estimate f_θ(x_n) of a
    #: labelled trajectory is pulled (squared distance, model space) towards a final grasp — its own if
    #: preferred, the nearest preferred one of the same object if not. The HPO gradient moves a step's
    #: mean only along the offset that step took, and pushes non-preferred grasps away from where they
    #: went without saying where to go instead; the pull gives them a direction: the nearest success
    #: (how it was chosen: docs/journal/evolution-tuning.md)
    pull: float = field(
        default=0.5,
        metadata={
            "help": (
                "weight of the pull of each step's consistency estimate towards a preferred grasp (its own, or the "
                "nearest one for a non-preferred trajectory; 0: off, the paper's loss alone)"
            )
        },
    )
    #: the pull's targets (:data:`PULL_TARGETS`): the preferred trajectories' final samples, or the poses
    #: the judge saw (after the projection out of the object, ``project``): "judged" by default — the
    #: labels were given to those poses, not to the raw samples
    pull_to: str = field(
        default="judged",
        metadata={
            "help": (
                "what the pull aims at: sample (the preferred trajectories' final samples) or judged (the poses the "
                "judge saw, after the projection)"
            )
        },
    )
    #: guidance strength λ of the training rounds' sampling (None: the same as the held-out sampling).
    #: Fully guided steps (λ = 1) replace the noise by the physics descent step, so a sample's deviation
    #: from the step's mean is set by its state, not drawn: the transitions then carry almost no
    #: information on what was preferred. λ < 1 keeps √(1−λ²) of the noise as exploration.
    explore: float | None = field(
        default=None,
        metadata={
            "help": (
                "guidance strength λ (0–1) of the training rounds' sampling; λ < 1 keeps part of each step's noise as"
                " exploration (default: as the held-out sampling)"
            )
        },
    )
    seed: int = field(
        default=0,
        metadata={
            "help": (
                "seed of the training samples, the adapter and its dropout (0 … 2^63 − 1; the held-out sample is the "
                "same whatever it is)"
            )
        },
    )
    #: also finetune on the labelled batches of up to this many earlier rounds: the log-ratio is taken
    #: against the fixed reference, so an old round's labels stay valid (DPO is off-policy)
    replay: int = field(
        default=9,
        metadata={"help": "also finetune on the labelled batches of this many earlier rounds (0: this round's only)"},
    )
    eval_num: int = field(
        default=32, metadata={"help": "held-out grasps per object each round (the same seeds every round)"}
    )
    #: held-out seeds: the same ones every round (False: round-to-round changes are the model's, not the
    #: draw's) or new ones each round (True); never a training seed either way
    eval_reseed: bool = field(
        default=False, metadata={"help": "new held-out seeds each round (default: the same ones every round)"}
    )
    #: held-out evaluation at round 0, every ``eval_every`` rounds and the last round (1: every round)
    eval_every: int = field(
        default=1, metadata={"help": "held-out evaluation at round 0, every N rounds and the last", "min": 1}
    )
    lora: LoraSettings = field(default_factory=LoraSettings, metadata={"help": "the adapter's rank, α and dropout"})
    #: how the shake test's outcomes become labels (:class:`~evograsp.evolution.preferences.SimPreference`):
    #: "top-k" (the anchor: the ≤ top_k successful grasps of least depth preferred, all others not) or
    #: "graded" (successful grasps ranked by the graded score of v2's measurements, the ≤ top_k best
    #: preferred, failures and the batch's lower half not, the rest left out)
    #: (how it was chosen: docs/journal/evolution-tuning.md)
    labels: str = field(
        default="graded",
        metadata={
            "help": (
                "how shake-test outcomes become labels: top-k (the anchor: least depth among the successes) or graded"
                " (successes ranked by v2's displacement, rotation and drift; depth never rewarded)"
            )
        },
    )
    #: the most grasps preferred per object and batch (the anchor's: 5)
    top_k: int = field(default=8, metadata={"help": "at most this many grasps preferred per object and batch"})
    #: the graded score's penalty for depth: this × the depth as a share of the judge's admissible bound
    #: (:func:`~evograsp.evolution.preferences.graded_scores`); depth only ever lowers a score
    depth_weight: float = field(
        default=0.1,
        metadata={"help": "graded labels: how much a grasp's depth (as a share of the judge's bound) lowers its score"},
    )
    #: projection steps out of the object (``GraspSampler(project_steps=…)``) applied to the poses that
    #: are labelled and judged held-out; the scored transitions are the raw sampled ones either way (0:
    #: judge the raw samples). Not the ``grasp`` command's post-processing
    #: (:data:`~evograsp.sampling.defaults.SAMPLING`: 20 steps, best of 3): evolution judges every grasp
    #: drawn, projected 30 steps, so that its recorded numbers stay comparable (:meth:`eval_sampling`)
    project: int = field(
        default=30,
        metadata={
            "help": (
                "projection steps out of the object of the labelled and held-out grasps (what `grasp` outputs; the "
                "scored transitions stay the raw samples; 0: judge the raw samples)"
            ),
            "min": 0,
        },
    )
    #: collapse of the training batches: a round whose batch's goal rate falls more than this many
    #: standard errors of the difference below the first round's (the starting model's sample) rolls the
    #: adapter back to the one before the last update, resets Adam and multiplies the lr by
    #: ``collapse_lr`` (0: never)
    collapse_band: float = field(
        default=2.0,
        metadata={
            "help": (
                "roll the adapter back and lower the lr when a training batch's goal rate falls this many standard "
                "errors below the first round's (0: never)"
            )
        },
    )
    collapse_lr: float = field(default=0.5, metadata={"help": "the lr's factor after such a roll-back"})
    #: how a set of objects is evolved: one adapter per object ("per-object") or one adapter on all of them
    #: ("dataset"); see :func:`evograsp.evolution.runs.plan_runs`. One object: the same either way.
    mode: str = field(
        default=MODES[0], metadata={"help": "per-object (one adapter each) or dataset (one adapter on all the objects)"}
    )
    #: a table under every object (normal +z of its frame, :class:`~evograsp.data.table.Table`): the
    #: training and held-out samples keep the hand above it (``GraspSampler.sample(table=…)``) and the shake
    #: test that labels them is the protocol's tabletop variant (v3 → v3-table: rest on it, lift 10 cm)
    table: bool = field(
        default=False,
        metadata={
            "help": (
                "a table under every object (normal +z of its frame): the samples keep the hand above it and the "
                "shake test that labels and evaluates them is the protocol's tabletop variant (v3-table: lift 10 cm)"
            )
        },
    )
    #: with ``table``: its height in the object frame, m (None: each object's lowest vertex)
    table_height: float | None = field(
        default=None,
        metadata={"help": "with the table: its height in the object frame, m (default: each mesh's lowest vertex)"},
    )

    def __post_init__(self):
        if self.rounds < 0:
            raise InputError(
                f"rounds must be 0 or more (0: only the starting model's held-out evaluation), got {self.rounds}"
            )
        if self.mode not in MODES:
            raise InputError(f"mode must be {' or '.join(MODES)}, got {self.mode!r}")
        if not 0 <= self.seed <= MAX_SEED:
            raise InputError(f"seed must be within 0 … 2^63 − 1, got {self.seed}")
        if self.steps < 2:
            raise InputError(
                f"HPO scores the stochastic sampling transitions: steps must be 2 or more, got {self.steps}"
            )
        if self.loss not in ("hpo", "dpo"):
            raise InputError(f"loss must be hpo or dpo, got {self.loss!r}")
        if not self.beta >= 0:  # `not ≥` also refuses NaN
            raise InputError(f"beta must be 0 or more, got {self.beta}")
        if not 0 <= self.lr_min <= self.lr_max:
            raise InputError(
                f"the learning rate's bounds must satisfy 0 ≤ lr_min ≤ lr_max, got {self.lr_min} and {self.lr_max}"
            )
        if not self.lr >= 0:
            raise InputError(f"lr must be 0 or more, got {self.lr}")
        if self.lr_rule not in LR_RULES:
            raise InputError(f"lr_rule must be {' or '.join(LR_RULES)}, got {self.lr_rule!r}")
        if not (self.lr_down > 0 and self.lr_up > 0 and self.lr_band >= 0):
            raise InputError("lr_down and lr_up must be positive, lr_band 0 or more")
        if self.clip is not None and not self.clip > 0:
            raise InputError(f"clip must be positive (None: no clip), got {self.clip}")
        if self.target not in TARGETS:
            raise InputError(f"target must be one of {', '.join(TARGETS)}, got {self.target!r}")
        if self.reference not in REFERENCES:
            raise InputError(f"reference must be one of {', '.join(REFERENCES)}, got {self.reference!r}")
        if self.pull_to not in PULL_TARGETS:
            raise InputError(f"pull_to must be one of {', '.join(PULL_TARGETS)}, got {self.pull_to!r}")
        if not self.pull >= 0:
            raise InputError("pull (the weight of the pull towards preferred grasps) must be 0 or more")
        if not self.anchor >= 0:
            raise InputError("anchor (the weight of the KL penalty to the base network) must be 0 or more")
        if not self.depth_tether >= 0:
            raise InputError(f"depth_tether must be 0 or more, got {self.depth_tether}")
        if not self.kl >= 0:
            raise InputError("kl (the weight of the KL penalty) must be 0 or more")
        if self.replay < 0:
            raise InputError("replay must be 0 or more rounds")
        if self.eval_every < 1:
            raise InputError(f"eval_every must be at least 1, got {self.eval_every}")
        if min(self.num, self.eval_num, self.n_ft) < 1:
            raise InputError("num, eval_num and n_ft must be at least 1")
        if self.labels not in LABEL_RULES:
            raise InputError(f"labels must be one of {', '.join(LABEL_RULES)}, got {self.labels!r}")
        if not self.depth_weight >= 0:
            raise InputError(f"depth_weight must be 0 or more (depth is never rewarded), got {self.depth_weight}")
        if self.top_k < 1:
            raise InputError(f"top_k (the most grasps preferred per batch) must be at least 1, got {self.top_k}")
        if self.project < 0:
            raise InputError(f"project (projection steps) must be 0 or more, got {self.project}")
        if not (self.collapse_band >= 0 and 0 < self.collapse_lr <= 1):
            raise InputError("collapse_band must be 0 or more and collapse_lr within (0, 1]")
        if self.explore is not None and not 0.0 <= self.explore <= 1.0:
            raise InputError("explore (the training rounds' guidance strength) must be within [0, 1]")
        if self.table_height is not None:
            if not self.table:
                raise InputError("table_height (--table-height) needs table (--table)")
            if isinstance(self.table_height, bool) or not isinstance(self.table_height, (int, float)):
                raise InputError(f"table_height must be a number of metres, got {self.table_height!r}")
        # the checks above bound each value from one side; an infinity passes them and trains to NaN
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise InputError(f"{f.name} must be a finite number, got {value}")
        for name in ("num", "eval_num"):
            check_number(
                getattr(self, name), name, low=1, high=MAX_DRAWS, integer=True, why=" (grasps that fit in memory)"
            )

    def round_sampling(self) -> SamplingConfig:
        """How the training rounds sample: the shared defaults (:data:`~evograsp.sampling.defaults.SAMPLING`)
        with this run's steps, guidance, exploration strength and projection, and no over-sampling — HPO
        scores the sampled transitions x_{n−1} | x_n, and a batch selected by its outcome is not a sample
        of the policy. The projection moves only the poses that are labelled (the trajectories stay raw)."""
        return SAMPLING.replace(
            steps=self.steps,
            guided=self.guided,
            strength=SAMPLING.strength if self.explore is None else self.explore,
            project_steps=self.project,
            oversample=1,
        )

    def eval_sampling(self) -> SamplingConfig:
        """How the held-out evaluation samples: the shared defaults (guidance weights, solver, refinement:
        :data:`~evograsp.sampling.defaults.SAMPLING`) with this run's steps, guidance and projection, and
        no over-sampling. Not the shared post-processing (20 projection steps, best of 3): evolution's
        recorded curves were measured with ``project`` steps and every grasp drawn, and a held-out number
        is only comparable with the same pipeline — the decision is to keep them (docs/GENERATION.md,
        "One set of sampling defaults")."""
        return SAMPLING.replace(steps=self.steps, guided=self.guided, project_steps=self.project, oversample=1)

    def to_dict(self) -> dict:
        return asdict(self)
