"""``evograsp train teacher|distill``: train the DDPM teacher, distil the consistency model."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

train_app = typer.Typer(help="Train the teacher and distil the consistency model (resumable; torchrun for DDP).",
                        no_args_is_help=True)  # fmt: skip


def register(app: typer.Typer) -> None:
    app.add_typer(train_app, name="train")


def _data_root(root: Optional[Path]) -> str:
    from evograsp.errors import InputError
    from evograsp.paths import find_data

    if root is not None:
        return str(root)
    found = find_data("MultiDex_UR")
    if found is None:
        raise InputError("no --root given and no MultiDex_UR under the data roots (set EVOGRASP_DATA)")
    return str(found)


def _run(cfg, threads: Optional[int], fresh: bool) -> None:
    import torch

    from evograsp.training import Trainer

    if threads:
        torch.set_num_threads(threads)
    out = Trainer(cfg).train(resume=not fresh)
    print(f"model written to {out}")


@train_app.command("teacher")
def teacher(
    out: Path = typer.Option(..., "--out", help="run folder (checkpoints, metrics.jsonl, loss.png, model/)"),
    root: Optional[Path] = typer.Option(None, "--root", help="dataset folder (default: MultiDex_UR under the data roots)"),
    format: str = typer.Option("multidex", "--format", help="multidex, dexgraspnet, dga, or grasps (a canonical grasp file as --root)"),
    split: str = typer.Option("train", "--split"),
    steps: int = typer.Option(30000, "--steps"),
    lr: float = typer.Option(5e-4, "--lr"),
    width: int = typer.Option(256, "--width", help="denoiser width"),
    blocks: int = typer.Option(4, "--blocks"),
    encoder_width: int = typer.Option(256, "--encoder-width"),
    beta_schedule: str = typer.Option("linear", "--beta-schedule", help="linear (anchors) or cosine"),
    no_physics: bool = typer.Option(False, "--no-physics", help="train on the noise loss alone"),
    no_augment: bool = typer.Option(False, "--no-augment", help="no random object rotations"),
    pose_noise: float = typer.Option(0.0, "--pose-noise", help="σ of noise added to training poses (degraded model)"),
    seed: int = typer.Option(0, "--seed"),
    checkpoint_every: int = typer.Option(1000, "--checkpoint-every"),
    threads: Optional[int] = typer.Option(None, "--threads", help="torch CPU threads"),
    fresh: bool = typer.Option(False, "--fresh", help="ignore an existing checkpoint in --out"),
) -> None:
    """Train the DDPM teacher (noise loss + physics terms)."""
    from evograsp.models.config import DenoiserConfig, EncoderConfig, ModelConfig, ScheduleConfig
    from evograsp.training import PhysicsWeights, TrainConfig

    model = ModelConfig(encoder=EncoderConfig(width=encoder_width), denoiser=DenoiserConfig(width=width, blocks=blocks),
                        schedule=ScheduleConfig(beta_schedule=beta_schedule))  # fmt: skip
    cfg = TrainConfig(
        stage="teacher", data_format=format, data_root=_data_root(root), split=split, out=str(out), steps=steps, lr=lr,
        model=model,
        physics=PhysicsWeights(0, 0, 0) if no_physics else PhysicsWeights(), augment=not no_augment,
        pose_noise=pose_noise, seed=seed, checkpoint_every=checkpoint_every,
    )  # fmt: skip
    _run(cfg, threads, fresh)


@train_app.command("distill")
def distill(
    teacher: Path = typer.Option(..., "--teacher", help="teacher model folder"),
    out: Path = typer.Option(..., "--out"),
    root: Optional[Path] = typer.Option(None, "--root"),
    format: str = typer.Option("multidex", "--format"),
    split: str = typer.Option("train", "--split"),
    steps: int = typer.Option(10000, "--steps"),
    lr: float = typer.Option(1e-4, "--lr"),
    ema_decay: float = typer.Option(0.95, "--ema-decay"),
    skip: int = typer.Option(1, "--skip", help="teacher solver from t to t-skip"),
    no_physics: bool = typer.Option(False, "--no-physics", help="plain consistency distillation (no PGD)"),
    physics_scale: float = typer.Option(0.1, "--physics-scale", help="physics weights relative to the teacher's"),
    no_augment: bool = typer.Option(False, "--no-augment"),
    pose_noise: float = typer.Option(0.0, "--pose-noise"),
    seed: int = typer.Option(0, "--seed"),
    checkpoint_every: int = typer.Option(1000, "--checkpoint-every"),
    threads: Optional[int] = typer.Option(None, "--threads"),
    fresh: bool = typer.Option(False, "--fresh"),
) -> None:
    """Distil a consistency model from a teacher (L2 consistency + physics terms: L_PAD)."""
    from evograsp.training import PhysicsWeights, TrainConfig

    cfg = TrainConfig(
        stage="distill", teacher=str(teacher), data_format=format, data_root=_data_root(root), split=split,
        out=str(out), steps=steps, lr=lr, warmup=200, ema_decay=ema_decay, skip=skip,
        physics=PhysicsWeights(0, 0, 0) if no_physics else PhysicsWeights().scaled(physics_scale), augment=not no_augment,
        pose_noise=pose_noise, seed=seed, checkpoint_every=checkpoint_every,
    )  # fmt: skip
    _run(cfg, threads, fresh)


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
