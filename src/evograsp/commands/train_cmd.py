"""``evograsp train teacher|distill``: train the DDPM teacher, distil the consistency model."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from evograsp.evolution.config import MAX_SEED
from evograsp.training.config import DISTILL_PHYSICS_SCALE, POLISH_DEFAULTS, PRESETS

TEACHER, DISTILL, POLISH = PRESETS["teacher"], PRESETS["distill"], POLISH_DEFAULTS

train_app = typer.Typer(
    help="Train the teacher and distil the consistency model (resumable; torchrun for DDP).", no_args_is_help=True
)


#: the noise schedules of :func:`evograsp.schedulers.base.make_betas`
BETA_SCHEDULES = ("linear", "cosine")


def register(app: typer.Typer) -> None:
    app.add_typer(train_app, name="train")


def _data_root(root: Path | None) -> str:
    from evograsp.errors import InputError
    from evograsp.paths import find_data

    if root is not None:
        return str(root)
    found = find_data("MultiDex_UR")
    if found is None:
        raise InputError("no --root given and no MultiDex_UR under the data roots (set EVOGRASP_DATA)")
    return str(found)


def _check_learning_rate(lr: float) -> None:
    from evograsp.errors import InputError

    if not lr > 0:
        raise InputError(f"--lr must be positive, got {lr}")


def _check_architecture(width: int, encoder_width: int, beta_schedule: str) -> None:
    """What the networks and the schedule would otherwise refuse with a traceback, once the data is loaded."""
    from evograsp.errors import InputError
    from evograsp.models.config import DenoiserConfig, EncoderConfig

    for option, value, heads in (
        ("--width", width, DenoiserConfig().heads),
        ("--encoder-width", encoder_width, EncoderConfig().heads),
    ):
        if value % heads:
            raise InputError(f"{option} must be a multiple of the {heads} attention heads, got {value}")
    if beta_schedule not in BETA_SCHEDULES:
        raise InputError(f"--beta-schedule must be {' or '.join(BETA_SCHEDULES)}, got '{beta_schedule}'")


# The options both stages share (the defaults that differ are given in each command).
Out = Annotated[Path, typer.Option("--out", help="run folder (checkpoints, metrics.jsonl, loss.png, model/)")]
Root = Annotated[Path | None, typer.Option("--root", help="dataset folder (default: MultiDex_UR under the data roots)")]
Format = Annotated[
    str, typer.Option("--format", help="multidex, dexgraspnet, dga, or grasps (a canonical grasp file as --root)")
]
Split = Annotated[str, typer.Option("--split")]
Steps = Annotated[int, typer.Option("--steps", min=1)]
LearningRate = Annotated[float, typer.Option("--lr", help="peak learning rate (> 0)")]
NoAugment = Annotated[bool, typer.Option("--no-augment", help="no random object rotations")]
PoseNoise = Annotated[
    float, typer.Option("--pose-noise", min=0.0, help="σ of noise added to training poses (degraded model)")
]
Seed = Annotated[int, typer.Option("--seed", min=0, max=MAX_SEED)]
CheckpointEvery = Annotated[int, typer.Option("--checkpoint-every", min=1)]
Threads = Annotated[int | None, typer.Option("--threads", min=1, help="torch CPU threads")]
Fresh = Annotated[bool, typer.Option("--fresh", help="ignore an existing checkpoint in --out")]
ExtraData = Annotated[
    list[Path] | None,
    typer.Option("--extra-data", help="a canonical grasp file trained on beside --root (repeatable; data synth's)"),
]
Init = Annotated[Path | None, typer.Option("--init", help="model folder to start from (finetune) instead of scratch")]
Hand = Annotated[str, typer.Option("--hand", help="shadow, leap or allegro: the hand of the data and the model")]
InitEncoder = Annotated[
    Path | None,
    typer.Option("--init-encoder", help="a model folder (any hand's) whose object encoder the teacher starts from"),
]


def _train(
    threads: int | None,
    fresh: bool,
    *,
    root: Path | None,
    out: Path,
    format: str,
    no_augment: bool,
    extra_data: list[Path] | None,
    init: Path | None,
    init_encoder: Path | None = None,
    **cfg,
):
    """Train with the :class:`~evograsp.training.TrainConfig` of the shared options and ``cfg``."""
    import torch

    from evograsp.errors import InputError
    from evograsp.paths import check_writable
    from evograsp.training import Trainer
    from evograsp.training.config import preset

    folders = [f / "model.safetensors" for f in (init, init_encoder) if f]
    for p in [*(extra_data or []), *folders]:
        if not p.is_file():
            raise InputError(f"not found: {p}")
    check_writable(out, "--out", folder=True)
    config = preset(
        data_format=format,
        data_root=_data_root(root),
        out=str(out),
        augment=not no_augment,
        extra_data=tuple(str(p) for p in extra_data or ()),
        init=str(init) if init else "",
        init_encoder=str(init_encoder) if init_encoder else "",
        **cfg,
    )
    if threads:
        torch.set_num_threads(threads)
    print(f"model written to {Trainer(config).train(resume=not fresh)}")


@train_app.command("teacher")
def teacher(
    out: Out,
    root: Root = None,
    format: Format = "multidex",
    split: Split = "train",
    steps: Steps = TEACHER["steps"],
    lr: LearningRate = TEACHER["lr"],
    width: int = typer.Option(256, "--width", min=1, help="denoiser width (a multiple of its attention heads, 4)"),
    blocks: int = typer.Option(4, "--blocks", min=1),
    encoder_width: int = typer.Option(
        256, "--encoder-width", min=1, help="encoder width (a multiple of its attention heads, 4)"
    ),
    beta_schedule: str = typer.Option("linear", "--beta-schedule", help="linear (anchors) or cosine"),
    no_physics: bool = typer.Option(False, "--no-physics", help="train on the noise loss alone"),
    no_augment: NoAugment = False,
    pose_noise: PoseNoise = 0.0,
    seed: Seed = 0,
    checkpoint_every: CheckpointEvery = 1000,
    threads: Threads = None,
    fresh: Fresh = False,
    extra_data: ExtraData = None,
    init: Init = None,
    init_encoder: InitEncoder = None,
    hand: Hand = "shadow",
) -> None:
    """Train the DDPM teacher (noise loss + physics terms)."""
    from evograsp.models.config import ModelConfig
    from evograsp.training import PhysicsWeights

    _check_learning_rate(lr)
    _check_architecture(width, encoder_width, beta_schedule)
    model = ModelConfig.for_hand(
        hand,
        encoder={"width": encoder_width},
        denoiser={"width": width, "blocks": blocks},
        schedule={"beta_schedule": beta_schedule},
    )
    _train(
        threads,
        fresh,
        root=root,
        out=out,
        format=format,
        no_augment=no_augment,
        extra_data=extra_data,
        init=init,
        init_encoder=init_encoder,
        hand=hand,
        stage="teacher",
        split=split,
        steps=steps,
        lr=lr,
        model=model,
        physics=PhysicsWeights(0, 0, 0) if no_physics else PhysicsWeights(),
        pose_noise=pose_noise,
        seed=seed,
        checkpoint_every=checkpoint_every,
    )


@train_app.command("distill")
def distill(
    teacher: Annotated[Path, typer.Option("--teacher", help="teacher model folder")],
    out: Out,
    root: Root = None,
    format: Format = "multidex",
    split: Split = "train",
    steps: Steps = DISTILL["steps"],
    lr: LearningRate = DISTILL["lr"],
    ema_decay: float = typer.Option(0.95, "--ema-decay", help="EMA decay of the target network, within [0, 1)"),
    skip: int = typer.Option(1, "--skip", min=1, help="teacher solver from t to t-skip"),
    no_physics: bool = typer.Option(False, "--no-physics", help="plain consistency distillation (no PGD)"),
    physics_scale: float = typer.Option(
        DISTILL_PHYSICS_SCALE, "--physics-scale", min=0.0, help="physics weights relative to the teacher's"
    ),
    no_augment: NoAugment = False,
    pose_noise: PoseNoise = 0.0,
    seed: Seed = 0,
    checkpoint_every: CheckpointEvery = 1000,
    threads: Threads = None,
    fresh: Fresh = False,
    extra_data: ExtraData = None,
    init: Init = None,
    hand: Hand = "shadow",
) -> None:
    """Distil a consistency model from a teacher (L2 consistency + physics terms: L_PAD)."""
    from evograsp.errors import InputError
    from evograsp.training import PhysicsWeights

    _check_learning_rate(lr)
    if not 0.0 <= ema_decay < 1.0:
        raise InputError(f"--ema-decay must be within [0, 1) (1 would freeze the target network), got {ema_decay}")
    _train(
        threads,
        fresh,
        root=root,
        out=out,
        format=format,
        no_augment=no_augment,
        extra_data=extra_data,
        init=init,
        hand=hand,
        stage="distill",
        teacher=str(teacher),
        split=split,
        steps=steps,
        lr=lr,
        ema_decay=ema_decay,
        skip=skip,
        physics=PhysicsWeights(0, 0, 0) if no_physics else PhysicsWeights().scaled(physics_scale),
        pose_noise=pose_noise,
        seed=seed,
        checkpoint_every=checkpoint_every,
    )


@train_app.command("polish")
def polish(
    model: Annotated[Path, typer.Option("--model", help="the consistency model folder to polish")],
    out: Out,
    root: Root = None,
    format: Format = "multidex",
    split: Split = "train",
    rounds: int = typer.Option(POLISH.rounds, "--rounds", min=1, help="draw-and-train rounds (more continue a run)"),
    draws: int = typer.Option(POLISH.draws, "--draws", min=1, help="chains drawn per object and step count a round"),
    step_counts: str = typer.Option(
        ",".join(map(str, POLISH.step_counts)), "--step-counts", help="network step counts drawn, comma-separated"
    ),
    keep: float = typer.Option(
        POLISH.keep, "--keep", help="share of each object's projected samples trained on, best first"
    ),
    steps: Steps = POLISH.steps,
    lr: LearningRate = POLISH.lr,
    seed: Seed = 0,
    checkpoint_every: CheckpointEvery = POLISH.checkpoint_every,
    threads: Threads = None,
    fresh: Fresh = False,
) -> None:
    """Teach a consistency model where the projection puts its own samples (rounds of draw, project, train)."""
    import torch

    from evograsp.errors import InputError
    from evograsp.paths import check_writable
    from evograsp.training.config import PolishConfig
    from evograsp.training.polish import Polisher

    _check_learning_rate(lr)
    if not (model / "model.safetensors").is_file():
        raise InputError(f"not found: {model / 'model.safetensors'}")
    try:
        counts = tuple(int(s) for s in step_counts.split(","))
    except ValueError:
        raise InputError(f"--step-counts must be whole numbers separated by commas, got '{step_counts}'") from None
    check_writable(out, "--out", folder=True)
    config = PolishConfig(
        model=str(model),
        out=str(out),
        data_format=format,
        data_root=_data_root(root),
        split=split,
        rounds=rounds,
        draws=draws,
        step_counts=counts,
        keep=keep,
        steps=steps,
        lr=lr,
        seed=seed,
        checkpoint_every=checkpoint_every,
    )
    if threads:
        torch.set_num_threads(threads)
    print(f"model written to {Polisher(config).run(fresh=fresh)}")


@train_app.command("critic")
def critic(
    grasps: list[Path] = typer.Argument(
        ..., help="judged grasp files, or data relabel / synth run folders (their objects/*.safetensors shards)"
    ),
    out: Path = typer.Option(
        ..., "--out", help="critic folder to write (config.json, model.safetensors, MODEL_CARD.md)"
    ),
    hand: str = typer.Option("shadow", "--hand", help="the hand of the grasps: shadow, leap or allegro"),
    epochs: int = typer.Option(30, "--epochs", min=1, help="passes over the judged grasps, for each member"),
    members: int = typer.Option(4, "--members", min=1, help="MLPs trained from other seeds, their logits averaged"),
    lr: float = typer.Option(1e-3, "--lr", help="AdamW learning rate"),
    weight_decay: float = typer.Option(1e-3, "--weight-decay", min=0.0, help="AdamW weight decay"),
    folds: int = typer.Option(
        5, "--folds", min=0, help="first measure it on unseen objects: folds over the objects (0: skip)"
    ),
    seed: Seed = 0,
    notes: str = typer.Option("", "--notes", help="a paragraph for the model card (e.g. how the grasps were made)"),
) -> None:
    """Train the grasp critic that ranks the over-sampled grasps, on grasps judged in simulation."""
    import sys

    from evograsp.hand.registry import get_hand
    from evograsp.paths import check_writable
    from evograsp.training.critic import KEEP, train_critic

    _check_learning_rate(lr)
    desc = get_hand(hand)
    check_writable(out, "--out", folder=True)
    command = ""
    if sys.argv[1:3] == ["train", "critic"]:  # the card shows the notes once, not inside the command too
        args = sys.argv[3:]
        if "--notes" in args:
            k = args.index("--notes")
            args = [*args[:k], "--notes …", *args[k + 2 :]]
        command = "evograsp train critic " + " ".join(args)
    s = train_critic(
        grasps,
        out,
        hand=desc.name,
        epochs=epochs,
        lr=lr,
        weight_decay=weight_decay,
        members=members,
        folds=folds,
        seed=seed,
        command=command,
        notes=notes,
    )
    print(f"critic written to {out}: {s['grasps']} grasps on {s['objects']} objects (success {s['success_rate']:.3f})")
    cv = s.get("cross_validation")
    if cv:
        print(
            f"on unseen objects ({cv['folds']} folds): within-object AUC {cv['within_object_auc']:.3f}; the {KEEP} "
            f"first of each object hold {cv[f'top{KEEP}_critic']:.3f} (contact gap {cv[f'top{KEEP}_contact_gap']:.3f}, "
            f"best possible {cv[f'top{KEEP}_best_possible']:.3f})"
        )


@train_app.command("export")
def export(
    run: Path = typer.Option(..., "--run", help="a finished run folder (train_config.json, metrics.jsonl, model/)"),
    out: Path = typer.Option(..., "--out", help="model folder to write"),
    command: str = typer.Option("", "--command", help="the command that trained it (for the model card)"),
    fp32: bool = typer.Option(False, "--fp32", help="keep fp32 weights (default: fp16)"),
) -> None:
    """Write a trained model as a shippable folder (fp16 weights + MODEL_CARD.md)."""
    from evograsp.training.export import export_model

    path = export_model(run, out, command, fp16=not fp32)
    print(f"exported {path}")
