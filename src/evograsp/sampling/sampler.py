"""Sampling grasps from a teacher (DDPM / DDIM) or a consistency model, guided or real-time."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch

from evograsp.bounds import check_draws
from evograsp.data.table import table_depth
from evograsp.errors import InputError
from evograsp.hand import DEFAULT_HAND, HandDescription, HandModel, get_hand, load_hand
from evograsp.models import GraspModel, ModelConfig, ObjectBatch, batch_objects
from evograsp.models.critic import GraspCritic, object_centre
from evograsp.objects import GraspObject
from evograsp.objects.sdf import SDFBank
from evograsp.sampling.defaults import (  # noqa: F401 (re-exported)
    DEFAULT_OVERSAMPLE,
    DEFAULT_PROJECT_STEPS,
    RAW_SAMPLING,
    SAMPLING,
    SOLVERS,
    SamplingConfig,
    sampling_defaults,
)
from evograsp.sampling.guidance import PhysicsGuidance
from evograsp.sampling.projection import DEEP_RANK, UNDER_TABLE_RANK, project_out, rank_key, too_deep
from evograsp.schedulers import ConsistencyScheduler, DDIMScheduler, DDPMScheduler


@dataclass
class SampleResult:
    """``poses`` (N, D) canonical, object frames, joints clamped to the limits (D: the hand's pose length,
    9 + its joints; the ShadowHand's 33); ``obj_index`` (N,); ``trajectory`` (K + 1, N, D) in model space:
    x at τ_K (the initial noise) … x after the last step; ``noises`` (K, N, D) the noise actually added at
    each step (guided or not); ``timesteps`` (K,); ``hand``: the hand the poses are of (the model's)."""

    poses: torch.Tensor
    obj_index: torch.Tensor
    trajectory: torch.Tensor
    noises: torch.Tensor
    timesteps: list[int]
    seconds: float
    guided: bool
    info: dict = field(default_factory=dict)
    hand: str = DEFAULT_HAND


def check_sampling(config: ModelConfig, steps: int, solver: str = "auto") -> None:
    """Raise :class:`InputError` for sampling settings the model cannot use: a step count outside
    1 … its training timesteps, an unknown solver, or a solver for a consistency model (it would be
    silently ignored: a consistency model always samples with its multistep scheduler)."""
    if solver not in SOLVERS:
        raise InputError(f"unknown solver '{solver}' (one of {', '.join(SOLVERS)})")
    if config.kind == "consistency" and solver != "auto":
        raise InputError(
            f"the {solver} solver is the teacher's: a consistency model samples with its own multistep scheduler"
        )
    limit = config.schedule.num_train_timesteps
    if not 1 <= steps <= limit:
        raise InputError(f"sampling steps must be between 1 and {limit} (this model's training timesteps), got {steps}")


def check_model_hand(config: ModelConfig, hand: str | HandDescription, what: str = "--model") -> HandDescription:
    """The description of ``hand``; an :class:`InputError` (one line, naming ``what``) when the model of
    ``config`` makes another hand's grasps (its poses would be read as the wrong hand's joints)."""
    desc, own = get_hand(hand), get_hand(config.hand)
    if own.name != desc.name:
        raise InputError(f"{what}: a model of the {own.name} hand, not the {desc.name} hand (--hand {own.name}?)")
    return desc


def make_scheduler(model: GraspModel, steps: int, solver: str = "auto"):
    """The sampler for a model: consistency multistep for a consistency model; DDPM (or DDIM) for a teacher."""
    cfg = model.config
    check_sampling(cfg, steps, solver)
    if cfg.kind == "consistency":
        sch = ConsistencyScheduler(cfg.schedule, cfg.consistency)
    elif solver == "ddim":
        sch = DDIMScheduler(cfg.schedule)
    else:
        sch = DDPMScheduler(cfg.schedule)
    sch.set_timesteps(steps)
    return sch


class GraspSampler:
    """Generates grasps for objects. Object conditioning (FPS/kNN) is cached per object key.

    ``config`` (default: the model's hand's, :func:`~evograsp.sampling.defaults.sampling_defaults` — the one set
    of defaults that ``evograsp grasp`` and the demo share, with that hand's own changes) says how: network
    steps and guidance (the defaults of :meth:`sample`), then the post-processing — the projection out of the
    object and best-of-k over-sampling. ``settings`` override single fields of it
    (``GraspSampler(model, oversample=1)``).
    :meth:`raw` is the network's own output, without post-processing (the benchmarks' raw rows). Evolution
    builds its samplers from its own settings (:meth:`~evograsp.evolution.config.EvolveConfig.round_sampling`):
    its training rounds never over-sample, since HPO scores the sampled transitions x_{n−1} | x_n and a
    sample selected by its outcome is not one of them.

    The grasps are of the model's hand (``model.config.hand``): the guidance, the projection, the ranking and
    the table check use that hand's kinematics; ``hand`` (the guidance's hand model, 512 surface points by
    default) must be that hand's too."""

    def __init__(
        self,
        model: GraspModel,
        config: SamplingConfig | None = None,
        *,
        hand: HandModel | None = None,
        critic: GraspCritic | None = None,
        **settings,
    ):
        if config is not None and not isinstance(config, SamplingConfig):
            raise TypeError(f"config must be a SamplingConfig, got {type(config).__name__} (hand= is keyword-only)")
        self.model = model.eval()
        #: the hand the model makes grasps of (its config's): every hand model below is this hand's
        self.description = get_hand(model.config.hand)
        base = config or sampling_defaults(self.description)
        self.config = base.replace(**settings) if settings else base
        cfg = self.config
        if hand is not None:
            check_model_hand(model.config, hand.description, "the sampler's hand")
        # 512 surface points suffice for guidance (the Pen. metric uses the default 2048)
        self.hand = hand or load_hand(n_surface=512, hand=self.description.name)
        self._metric_hand: HandModel | None = None
        self.guidance = PhysicsGuidance(self.hand, cfg.erf_weight, cfg.strength, cfg.erf_reduce)
        self.refine_steps, self.refine_size = cfg.refine_steps, cfg.refine_size
        self.project_steps = cfg.project_steps
        # draw oversample × num grasps an object and keep the num the ranking puts first (critic or contact gap)
        self.oversample = cfg.oversample
        self._critic = self._check_critic(cfg.ranking, critic)
        self._cache: dict = {}

    def _check_critic(self, ranking: str, critic: GraspCritic | None) -> GraspCritic | None:
        if critic is None:
            if ranking == "critic":
                from evograsp.models.shipped import shipped_critic_path

                if shipped_critic_path(self.description.name) is None:
                    raise InputError(f"ranking 'critic': no critic is shipped for the {self.description.name} hand")
            return None
        if ranking == "contact":
            raise InputError("a critic was given with ranking 'contact'")
        if critic.config.hand != self.description.name:
            raise InputError(f"a {critic.config.hand} critic cannot rank {self.description.name} grasps")
        return critic.eval()

    @property
    def critic(self) -> GraspCritic | None:
        """The over-sampling's critic: the one given, else the hand's shipped one where ``config.ranking`` is
        "critic", or "auto" and the hand ships one (loaded on first use); None: the contact gap ranks."""
        if self._critic is None and self.config.ranking != "contact":
            from evograsp.models.shipped import load_critic, shipped_critic_path

            if shipped_critic_path(self.description.name) is not None:
                self._critic = load_critic(hand=self.description.name)
        return self._critic

    @property
    def ranking_name(self) -> str:
        """What ranks the over-sampled grasps: "critic" or "contact gap"."""
        return "critic" if self.critic is not None else "contact gap"

    @property
    def metric_hand(self) -> HandModel:
        """The model's hand on the metric's 2048 surface points (the projection, the ranking and the table
        check use it: the guidance's 512 miss the points Pen. finds inside); built on first use."""
        if self._metric_hand is None:
            self._metric_hand = load_hand(hand=self.description.name)
        return self._metric_hand

    def ranking(
        self,
        poses: torch.Tensor,
        collision: Callable[[torch.Tensor], torch.Tensor],
        heights: torch.Tensor | None = None,
        centres: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(B,) the over-sampling's ranking of ``poses``, least first: :func:`~evograsp.sampling.projection.rank_key`
        on the metric's hand against ``collision`` (each pose's object as the simulator collides it) — or, with a
        critic, its logit negated, after every grasp that is not deeper than ``RANK_DEPTH`` for those that are
        (``centres`` (B, 3): each pose's object centre, the mean of its points) — and, given ``heights`` (B,) of
        tables, a hand under its table after every one that is not (it cannot be executed)."""
        if self.critic is None:
            key = rank_key(self.metric_hand, poses, collision)
        else:
            if centres is None:
                raise InputError("the critic's ranking needs each pose's object centre")
            key = critic_key(self.critic, self.metric_hand, poses, collision, centres)
        if heights is not None:
            key = key + UNDER_TABLE_RANK * (table_depth(self.metric_hand, poses, heights) > 0)
        return key

    @classmethod
    def raw(cls, model: GraspModel, *, hand: HandModel | None = None, **settings) -> GraspSampler:
        """The raw network: :data:`~evograsp.sampling.defaults.RAW_SAMPLING` (no projection, no over-sampling)."""
        return cls(model, RAW_SAMPLING, hand=hand, **settings)

    def objects(self, objs: list[GraspObject]) -> ObjectBatch:
        return batch_objects(objs, self.model.config, self._cache)

    @torch.no_grad()
    def sample(
        self,
        objs: GraspObject | list[GraspObject],
        num: int,
        steps: int | None = None,
        guided: bool | None = None,
        seed: int = 0,
        solver: str | None = None,
        table: list[float] | None = None,
    ) -> SampleResult:
        """``num`` grasps for each object; the same seed gives the same grasps. ``steps``, ``guided`` and
        ``solver`` default to the sampler's config's. With ``oversample`` k > 1,
        k × ``num`` are drawn and the ``num`` first by :func:`~evograsp.sampling.projection.rank_key`
        (fingers on the surface, none too deep) kept, best first (trajectories and noises are those of
        the kept grasps). ``table``: the height of a table under each object (m, object frame, normal +z):
        the guidance and the projection then keep the hand above it, and the over-sampling ranks a hand under
        it last."""
        objs = [objs] if isinstance(objs, GraspObject) else list(objs)
        steps = self.config.steps if steps is None else steps
        guided = self.config.guided if guided is None else guided
        solver = self.config.solver if solver is None else solver
        check_draws(num, self.oversample)
        start = time.perf_counter()
        gen = torch.Generator().manual_seed(seed)
        batch = self.objects(objs)
        tokens = self.model.encode(batch)
        drawn = num * self.oversample
        obj_index = torch.arange(len(objs)).repeat_interleave(drawn)
        centroids = batch.centroids[obj_index]
        bank = SDFBank([o.sdf for o in objs])
        distance = bank.bind(obj_index)
        heights = None
        if table is not None:
            if len(table) != len(objs):
                raise InputError(f"{len(table)} table heights for {len(objs)} objects")
            heights = torch.as_tensor(table, dtype=torch.float32)[obj_index]

        def to_pose(x):
            return self.model.normalizer.denormalize(x, centroids)

        sch = make_scheduler(self.model, steps, solver)
        x = torch.randn(len(obj_index), self.model.config.denoiser.pose_dim, generator=gen)
        traj, noises = [x], []
        ts = sch.timesteps.tolist()
        for i, t in enumerate(ts):
            tt = torch.full((len(x),), t, dtype=torch.long)
            eps = self.model(x, tt, tokens, obj_index)
            noise = torch.randn(x.shape, generator=gen)
            if guided and i < len(ts) - 1:
                noise = self.guidance.noise(sch.denoised(eps, t, x), noise, to_pose, distance, heights)
            out = sch.step(eps, t, x, noise=noise)
            x = out.prev_sample
            traj.append(x)
            noises.append(noise if i < len(ts) - 1 or sch.previous(t) >= 0 else torch.zeros_like(noise))
        if guided and self.refine_steps:
            x = self.guidance.refine(x, to_pose, distance, self.refine_steps, self.refine_size, heights)
            traj[-1] = x
        poses = to_pose(x)
        poses = torch.cat([poses[:, :9], self.hand.clamp_joints(poses[:, 9:])], -1)
        if self.project_steps or self.oversample > 1:
            # out of the object as the simulator collides it (mesh and convex pieces), which is what a
            # judge penetrates; the guidance keeps the mesh's distance, the one the network learnt with
            collision = SDFBank([o.collision_sdf for o in objs]).bind(obj_index)
        if self.project_steps:
            # on the metric's 2048 points (the guidance's 512 miss the points Pen. finds inside)
            poses = project_out(self.metric_hand, poses, collision, self.project_steps, table=heights)
        traj, noises = torch.stack(traj), torch.stack(noises)
        if self.oversample > 1:
            centres = torch.stack([object_centre(o) for o in objs])[obj_index]
            keep = _best_per_object(self.ranking(poses, collision, heights, centres), len(objs), num)
            poses, obj_index, traj, noises = poses[keep], obj_index[keep], traj[:, keep], noises[:, keep]
        seconds = time.perf_counter() - start
        return SampleResult(poses, obj_index, traj, noises, ts, seconds, guided, hand=self.description.name)


def critic_key(
    critic: GraspCritic,
    hand: HandModel,
    poses: torch.Tensor,
    collision: Callable[[torch.Tensor], torch.Tensor],
    centres: torch.Tensor,
) -> torch.Tensor:
    """(B,) the critic's ranking key, least first: −logit (clipped to ±DEEP_RANK / 2), plus ``DEEP_RANK`` for a
    grasp deeper than ``RANK_DEPTH`` (as :func:`~evograsp.sampling.projection.rank_key` has them)."""
    logit = critic.score(hand, poses, collision, centres).clamp(-DEEP_RANK / 2, DEEP_RANK / 2)
    return -logit + too_deep(hand, poses, collision) * DEEP_RANK


def _best_per_object(score: torch.Tensor, num_objects: int, num: int) -> torch.Tensor:
    """Indices of the ``num`` least scores in each object's block of ``score`` (objects in order, each
    its grasps contiguous and equally many), best first within an object."""
    blocks = score.reshape(num_objects, -1)
    order = torch.argsort(blocks, dim=1, stable=True)[:, :num]
    return (order + torch.arange(num_objects)[:, None] * blocks.shape[1]).reshape(-1)
