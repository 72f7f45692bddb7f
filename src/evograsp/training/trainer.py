"""Teacher training and physics-aware consistency distillation, one loop for both.

* teacher: ε-MSE + ᾱ_t-weighted physics terms (SPF, ERF, SRF) of the x̂0 estimate.
* distill (the paper's L_PAD): the student f_θ (initialised from the teacher) matches the EMA target
  f_θ⁻ at the teacher's one-step DDIM solution x_{t-skip}, plus the physics terms of f_θ(x_t, t).

Runs on one process or under ``torchrun`` (DDP; gloo on CPU, nccl on GPU); only rank 0 writes.
Checkpoints every ``checkpoint_every`` steps resume exactly (see :mod:`checkpoint`).
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
import os
import time
from pathlib import Path

import torch
import torch.distributed as dist

from evograsp.console import progress
from evograsp.data import GraspSet, load_dataset
from evograsp.data.merge import concat_sets
from evograsp.errors import InputError
from evograsp.hand import load_hand
from evograsp.models import GraspModel, ModelConfig
from evograsp.paths import FolderLock
from evograsp.physics import physics_terms
from evograsp.resumable import ResumableFolder
from evograsp.schedulers import ConsistencyScheduler, DDIMScheduler
from evograsp.training.checkpoint import load_training_checkpoint, save_training_checkpoint
from evograsp.training.config import TrainConfig
from evograsp.training.data import GraspTrainData, batch_generator, rotate_poses
from evograsp.training.metrics import MetricsLog

MODEL_DIR = "model"
TRAIN_CONFIG = "train_config.json"


def _dist_info() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def init_distributed() -> tuple[int, int]:
    """Join the process group when launched by torchrun (WORLD_SIZE > 1)."""
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return _dist_info()


def load_training_grasps(cfg: TrainConfig) -> GraspSet:
    split = "all" if cfg.data_format == "grasps" else cfg.split
    main = load_dataset(cfg.data_format, cfg.data_root, split=split)
    sets = [(cfg.data_root, main), *((p, GraspSet.load(p)) for p in cfg.extra_data)]
    for where, gs in sets:
        # one model makes one hand's poses: another hand's joints would be read as its own
        if gs.hand != cfg.hand:
            raise InputError(f"{where}: grasps of the {gs.hand} hand, not the {cfg.hand} hand (--hand {gs.hand}?)")
    return concat_sets([gs for _, gs in sets])


def model_config_for(cfg: TrainConfig, hand: str) -> ModelConfig:
    """The architecture to train for ``hand``'s data: ``cfg.model``, sized for that hand when it was
    written for another (its pose length, and its anchor unless one was set for that hand)."""
    if cfg.model.hand == hand:
        return cfg.model
    d = cfg.model.to_dict()
    keep = d["anchor_offset"] if tuple(d["anchor_offset"]) != ModelConfig().anchor_offset else None
    parts = {k: d[k] for k in ("encoder", "schedule", "consistency")}
    parts["denoiser"] = {k: v for k, v in d["denoiser"].items() if k != "pose_dim"}
    out = ModelConfig.for_hand(hand, kind=d["kind"], **parts)
    return out if keep is None else ModelConfig.from_dict({**out.to_dict(), "anchor_offset": keep})


def lr_lambda(cfg: TrainConfig):
    def f(step: int) -> float:
        if step < cfg.warmup:
            return (step + 1) / cfg.warmup
        p = min(1.0, (step - cfg.warmup) / max(1, cfg.steps - cfg.warmup))
        floor = cfg.min_lr / cfg.lr
        return floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * p))

    return f


class Trainer:
    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.rank, self.world = init_distributed()
        self.out = Path(cfg.out)
        torch.manual_seed(cfg.seed)
        grasps = load_training_grasps(cfg)
        init = GraspModel.from_pretrained(cfg.init) if cfg.init else None
        if init is not None and init.config.hand != grasps.hand:
            raise InputError(f"--init {cfg.init}: a {init.config.hand} model; the data are {grasps.hand} grasps")
        if cfg.stage == "teacher":
            # a finetuned teacher keeps the architecture of the model it starts from
            base = init.config.to_dict() if init is not None else model_config_for(cfg, grasps.hand).to_dict()
            self.model = GraspModel(ModelConfig.from_dict({**base, "kind": "teacher"}))
            self.teacher = None
        else:
            self.teacher = GraspModel.from_pretrained(cfg.teacher).eval().requires_grad_(False)
            if self.teacher.config.kind != "teacher":
                raise InputError(
                    f"--teacher {cfg.teacher}: a {self.teacher.config.kind} model; distillation needs a teacher "
                    "(train one with 'evograsp train teacher')"
                )
            if self.teacher.config.hand != grasps.hand:
                raise InputError(
                    f"--teacher {cfg.teacher}: a {self.teacher.config.hand} model; the data are {grasps.hand} grasps"
                )
            student_cfg = ModelConfig.from_dict({**self.teacher.config.to_dict(), "kind": "consistency"})
            self.model = GraspModel(student_cfg)
            self.model.load_state_dict(self.teacher.state_dict())
        if init is not None:
            if init.config.to_dict() | {"kind": ""} != self.model.config.to_dict() | {"kind": ""}:
                raise InputError(f"--init {cfg.init}: its architecture differs from the model being trained")
            self.model.load_state_dict(init.state_dict())
        if cfg.init_encoder and cfg.stage == "teacher" and init is None:
            self._load_encoder(cfg.init_encoder)
        self.data = GraspTrainData(grasps, self.model.config, cfg.pose_noise, cfg.seed)
        if cfg.stage == "teacher" and init is None:
            poses, cents = (
                self.data.all_poses_rotated(torch.Generator().manual_seed(cfg.seed))
                if cfg.augment
                else (self.data.poses, self.data.centroids_of(grasps.object_index))
            )
            self.model.normalizer.fit(poses, cents)
        # 512 surface points suffice for the training loss (the Pen. metric uses 2048)
        self.hand = load_hand(n_surface=512, hand=grasps.hand)
        self.target = None
        if cfg.stage == "distill":
            self.target = copy.deepcopy(self.model).eval().requires_grad_(False)
            self.solver = DDIMScheduler(self.model.config.schedule)
            self.cm = ConsistencyScheduler(self.model.config.schedule, self.model.config.consistency)
        self.schedule = DDIMScheduler(self.model.config.schedule)
        params = [p for n, p in self.model.named_parameters() if not n.startswith("normalizer")]
        self.opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.lr_sched = torch.optim.lr_scheduler.LambdaLR(self.opt, lr_lambda(cfg))
        self.net = self.model
        if self.world > 1:
            self.net = torch.nn.parallel.DistributedDataParallel(self.model)
        self.step = 0

    def _load_encoder(self, path: str) -> None:
        """Start the object encoder from another model's (e.g. another hand's teacher: what an object looks
        like does not depend on the hand that grasps it); the denoiser starts fresh."""
        other = GraspModel.from_pretrained(path)
        if other.config.encoder != self.model.config.encoder:
            raise InputError(f"--init-encoder {path}: its encoder's architecture differs from the model's")
        self.model.encoder.load_state_dict(other.encoder.state_dict())

    # ---- losses --------------------------------------------------------------------------------
    def _physics(self, x0_hat: torch.Tensor, batch, t: torch.Tensor) -> tuple[torch.Tensor, dict]:
        w = self.cfg.physics
        if not w.enabled:
            return x0_hat.new_zeros(()), {}
        cents = batch.objects.centroids[batch.obj_index]
        pose = self.model.normalizer.denormalize(x0_hat, cents)
        # back to the dataset objects' own frames, where their SDFs live
        pose = rotate_poses(pose, batch.rotations[batch.obj_index].transpose(1, 2))
        terms = physics_terms(self.hand, pose, self.data.sdf.bind(batch.global_index))
        weight = self.schedule.alpha_bar(t, x0_hat)[:, 0].float()
        loss = (weight * (w.spf * terms.spf + w.erf * terms.erf + w.srf * terms.srf)).mean()
        return loss, {k: float(getattr(terms, k).detach().mean()) for k in ("spf", "erf", "srf")}

    def _loss(self, gen: torch.Generator) -> tuple[torch.Tensor, dict]:
        cfg = self.cfg
        batch = self.data.sample(gen, cfg.objects_per_batch, cfg.grasps_per_object, cfg.augment)
        cents = batch.objects.centroids[batch.obj_index]
        x0 = self.model.normalizer.normalize(batch.poses, cents)
        noise = torch.randn(x0.shape, generator=gen)
        T = self.model.config.schedule.num_train_timesteps
        if cfg.stage == "teacher":
            t = torch.randint(0, T, (len(x0),), generator=gen)
            x_t = self.schedule.add_noise(x0, noise, t)
            tokens = self.net.module.encode(batch.objects) if self.world > 1 else self.model.encode(batch.objects)
            eps = self.net(x_t, t, tokens, batch.obj_index)
            main = (eps - noise).pow(2).mean()
            phys, logs = self._physics(self.schedule.predict_original(eps, t, x_t), batch, t)
            return main + phys, {"loss_noise": float(main.detach()), "loss_physics": float(phys.detach()), **logs}
        # consistency distillation
        t = torch.randint(cfg.skip, T, (len(x0),), generator=gen)
        s = t - cfg.skip
        x_t = self.schedule.add_noise(x0, noise, t)
        with torch.no_grad():
            tok_teacher = self.teacher.encode(batch.objects)
            x_s = self.solver.step_to(self.teacher(x_t, t, tok_teacher, batch.obj_index), t, s, x_t).prev_sample
            tok_target = self.target.encode(batch.objects)
            target = self.cm.consistency_function(self.target(x_s, s, tok_target, batch.obj_index), s, x_s)
        tokens = self.net.module.encode(batch.objects) if self.world > 1 else self.model.encode(batch.objects)
        pred = self.cm.consistency_function(self.net(x_t, t, tokens, batch.obj_index), t, x_t)
        main = (pred - target).pow(2).mean()
        phys, logs = self._physics(pred, batch, t)
        return main + phys, {"loss_consistency": float(main.detach()), "loss_physics": float(phys.detach()), **logs}

    # ---- loop ----------------------------------------------------------------------------------
    def _modules(self) -> dict:
        mods = {"model": self.model}
        if self.target is not None:
            mods["target"] = self.target
        return mods

    def settings_folder(self) -> ResumableFolder:
        """The run folder bound to its :class:`TrainConfig` (how often it logs and checkpoints may change)."""
        return ResumableFolder(
            self.out,
            TRAIN_CONFIG,
            holds="a training",
            hint="resume it with the same options, start over with --fresh, or choose another --out",
            ignore=("checkpoint_every", "log_every", "out"),
            read=lambda d: TrainConfig.from_dict(d).to_dict(),
        )

    def resume(self) -> bool:
        state = load_training_checkpoint(self.out, self._modules(), self.opt, self.lr_sched)
        if state is None:
            return False
        self.step = int(state["step"])
        return True

    def train(self, resume: bool = True) -> Path:
        lock = FolderLock(self.out, "training folder") if self.rank == 0 else contextlib.nullcontext()
        with lock:  # two trainings never write one folder
            return self._train(resume)

    def _train(self, resume: bool) -> Path:
        cfg = self.cfg
        writer = self.rank == 0
        if writer:
            if resume:  # a checkpoint of other settings is never continued as if it were this run's
                self.settings_folder().check_settings(cfg.to_dict())
            self.out.mkdir(parents=True, exist_ok=True)
            cfg.save(self.out / TRAIN_CONFIG)
        resumed = self.resume() if resume else False
        log = MetricsLog(self.out / "metrics.jsonl", truncate_after=self.step) if writer else None
        bar = progress(total=cfg.steps, desc=f"train {cfg.stage}", unit="step", initial=self.step) if writer else None
        if writer and resumed:
            print(f"resumed from step {self.step}", flush=True)
        self.model.train()
        start, last = time.perf_counter(), self.step
        while self.step < cfg.steps:
            gen = batch_generator(cfg.seed, self.step, self.rank)
            loss, logs = self._loss(gen)
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            gnorm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
            self.opt.step()
            self.lr_sched.step()
            if self.target is not None:
                with torch.no_grad():
                    for pt, p in zip(self.target.parameters(), self.model.parameters()):
                        pt.lerp_(p, 1 - cfg.ema_decay)
            self.step += 1
            if writer:
                bar.update(1)
                if self.step % cfg.log_every == 0 or self.step == cfg.steps:
                    el = time.perf_counter() - start
                    log.write(
                        {
                            "step": self.step,
                            "loss": float(loss.detach()),
                            "grad_norm": float(gnorm),
                            "lr": self.lr_sched.get_last_lr()[0],
                            "steps_per_s": (self.step - last) / max(el, 1e-9),
                            **logs,
                        }
                    )
                    bar.set_postfix(loss=f"{float(loss.detach()):.4f}")
                    start, last = time.perf_counter(), self.step
                if self.step % cfg.checkpoint_every == 0 or self.step == cfg.steps:
                    save_training_checkpoint(
                        self.out, self.step, self._modules(), self.opt, self.lr_sched, {"stage": cfg.stage}
                    )
        if writer:
            bar.close()
            final = self.target if self.target is not None else self.model
            final.save_pretrained(self.out / MODEL_DIR)
            log.plot(self.out / "loss.png")
            (self.out / "done.json").write_text(json.dumps({"step": self.step}) + "\n")
        if self.world > 1:
            dist.barrier()
        return self.out / MODEL_DIR
