"""Polishing: a consistency model taught where the projection puts its own samples.

The network's raw grasps sink into the object (the MultiDex grasps it learnt from penetrate about 3 mm, and
its errors add more); the projection (:mod:`evograsp.sampling.projection`) moves each one out and onto
the surface, at most of the sampling's cost. Polishing moves that work into the network. Each round:

1. **draws** chains on the training objects with the default sampling's network steps (guided as the
   defaults are), for each of :attr:`PolishConfig.step_counts` (4 and 1: the 1-step output learns too),
   and projects every sample exactly as the default pipeline does;
2. keeps, per object and step count, the best :attr:`PolishConfig.keep` share of the projected samples by the
   over-sampling's ranking (:func:`~evograsp.sampling.projection.rank_key`: fingers on the surface, none deep);
3. **trains the chain's last step**, f(x_τ₁, τ₁), to land where the projection put its output. The last step
   is a function of its input alone (no noise follows it), so its target is a function of the input too; the
   earlier steps' outputs are re-noised, and regressing them onto a sample that later noise chose would
   teach them a blurred mean. The loss is the squared distance of the hand's surface points between the
   network's pose and the target's, in units of :attr:`PolishConfig.point_scale` (1 cm): a millimetre of a
   fingertip weighs the same whichever joint or the root moved it. In the model's normalised coordinates
   the ShadowHand's wrist joints, nearly fixed in MultiDex, would outweigh every other number of the pose.

Round r + 1 draws with round r's model, so each round starts from grasps nearer the surface.

Folder ``out``: ``polish_config.json`` (a resumed run must have the same settings; more rounds continue it),
``metrics.jsonl`` (every round's records, numbered by the run's global step), ``round<r>/pairs.safetensors``
(the drawn inputs and targets, written once and reused on resume), ``round<r>/checkpoint/`` (resumes the
round's training exactly), ``round<r>/model/``, and ``model/``: the last finished round's model.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from evograsp.console import progress
from evograsp.errors import InputError
from evograsp.models import GraspModel, ObjectBatch, batch_objects
from evograsp.objects import GraspObject, load_object
from evograsp.objects.sdf import SDFBank
from evograsp.resumable import ResumableFolder
from evograsp.schedulers import ConsistencyScheduler
from evograsp.training.checkpoint import load_training_checkpoint, save_training_checkpoint
from evograsp.training.config import PolishConfig
from evograsp.training.data import batch_generator
from evograsp.training.metrics import MetricsLog

CONFIG_FILE = "polish_config.json"
PAIRS_FILE = "pairs.safetensors"
MODEL_DIR = "model"
#: the normalised-coordinates error's weight beside the surface points' (it only fixes what moves no point)
NORMALISED_WEIGHT = 0.01


def training_objects(cfg: PolishConfig) -> list[GraspObject]:
    """The objects of ``cfg``'s dataset, loaded."""
    from evograsp.data import GraspSet, load_dataset

    if cfg.data_format == "grasps":
        refs = GraspSet.load(cfg.data_root).objects
    else:
        refs = load_dataset(cfg.data_format, cfg.data_root, split=cfg.split, limit=1).objects
    if not refs:
        raise InputError(f"{cfg.data_root}: no objects to polish on")
    return [load_object(r.mesh, r.scale, name=r.name) for r in progress(refs, desc="loading objects", unit="obj")]


def draw_pairs(model: GraspModel, objects: list[GraspObject], cfg: PolishConfig, round_: int) -> dict:
    """One round's training pairs: for every object and step count, ``cfg.draws`` chains of the default
    sampling (over-sampling aside); per kept sample the last step's input ``x`` (model space), its timestep
    ``t``, the projected sample ``y`` (model space), the object ``obj`` and its rank ``key``."""
    from evograsp.sampling import SAMPLING, GraspSampler
    from evograsp.sampling.projection import rank_key

    out: dict[str, list[torch.Tensor]] = {k: [] for k in ("x", "t", "y", "obj", "key")}
    samplers = {
        s: GraspSampler(model, SAMPLING.replace(steps=s, guided=SAMPLING.guided and s > 1, oversample=1))
        for s in cfg.step_counts
    }
    for k, obj in enumerate(progress(objects, desc=f"round {round_}: drawing", unit="obj")):
        for s, smp in samplers.items():
            seed = int(batch_generator(cfg.seed, round_, salt=k * 131 + s).initial_seed() % (2**31))
            res = smp.sample(obj, cfg.draws, seed=seed)
            centroids = smp.objects([obj]).centroids[res.obj_index]
            key = rank_key(smp.metric_hand, res.poses, SDFBank([obj.collision_sdf]).bind(res.obj_index))
            keep = torch.argsort(key, stable=True)[: max(1, round(cfg.keep * len(key)))]
            out["x"].append(res.trajectory[-2][keep])
            out["t"].append(torch.full((len(keep),), res.timesteps[-1], dtype=torch.long))
            out["y"].append(model.normalizer.normalize(res.poses, centroids)[keep])
            out["obj"].append(torch.full((len(keep),), k, dtype=torch.long))
            out["key"].append(key[keep])
    return {name: torch.cat(v).contiguous() for name, v in out.items()}


class Polisher:
    """Runs :class:`PolishConfig`'s rounds (module docstring); resumable at every checkpoint."""

    def __init__(self, cfg: PolishConfig):
        self.cfg = cfg
        self.out = Path(cfg.out)
        self.start = GraspModel.from_pretrained(cfg.model)
        if self.start.config.kind != "consistency":
            raise InputError(
                f"--model {cfg.model}: a {self.start.config.kind} model; polishing needs a consistency model"
            )
        self.folder = ResumableFolder(
            self.out,
            CONFIG_FILE,
            holds="a polishing",
            hint="resume it with the same options (more --rounds continue it), or choose another --out",
            ignore=("rounds", "checkpoint_every", "log_every", "out"),
            read=lambda d: PolishConfig.from_dict(d).to_dict(),
            lock_what="polishing folder",
        )
        self.scheduler = ConsistencyScheduler(self.start.config.schedule, self.start.config.consistency)
        self._hand = None

    @property
    def hand(self):
        if self._hand is None:
            from evograsp.hand import load_hand

            # 512 surface points measure where the hand is as well as 2048 for a loss (the trainer's choice)
            self._hand = load_hand(n_surface=512, hand=self.start.config.hand)
        return self._hand

    def run(self, fresh: bool = False) -> Path:
        with self.folder:
            if fresh:  # what a polishing writes, nothing else of the folder's
                for child in self.out.iterdir():
                    if child.name in (CONFIG_FILE, "metrics.jsonl", "loss.png", MODEL_DIR) or (
                        child.is_dir() and child.name.startswith("round")
                    ):
                        shutil.rmtree(child) if child.is_dir() else child.unlink()
            self.folder.check_settings(self.cfg.to_dict())
            self.folder.write_settings(self.cfg.to_dict())
            objects = training_objects(self.cfg)
            model = self.start
            for r in range(1, self.cfg.rounds + 1):
                model = self._round(r, model, objects)
            final = self.out / MODEL_DIR
            model.save_pretrained(final)
            MetricsLog(self.out / "metrics.jsonl").plot(self.out / "loss.png")
            return final

    def _round(self, r: int, model: GraspModel, objects: list[GraspObject]) -> GraspModel:
        folder = self.out / f"round{r}"
        done = folder / MODEL_DIR
        if (done / "model.safetensors").is_file():
            return GraspModel.from_pretrained(done)
        folder.mkdir(parents=True, exist_ok=True)
        pairs_path = folder / PAIRS_FILE
        if not pairs_path.is_file():
            pairs = draw_pairs(model.eval(), objects, self.cfg, r)
            tmp = folder / f".{PAIRS_FILE}.tmp"
            save_file(pairs, str(tmp))
            tmp.replace(pairs_path)
        pairs = load_file(str(pairs_path))
        trained = self._train(model, objects, pairs, folder, r)
        trained.save_pretrained(done)
        return trained

    def loss(self, model: GraspModel, cond: ObjectBatch, pairs: dict, rows: torch.Tensor, ids, local) -> tuple:
        """The polishing loss on ``pairs``' ``rows`` (objects ``ids`` of ``cond``, ``local`` each row's
        position among them): the surface points' mean squared distance (in ``point_scale`` units) plus
        :data:`NORMALISED_WEIGHT` × the normalised coordinates' mean squared error."""
        batch = cond.select(ids)
        x, t, y = pairs["x"][rows], pairs["t"][rows], pairs["y"][rows]
        pred = self.scheduler.consistency_function(model(x, t, model.encode(batch), local), t, x)
        centroids = batch.centroids[local]
        moved = self.hand.surface_points(model.normalizer.denormalize(pred, centroids)) - self.hand.surface_points(
            model.normalizer.denormalize(y, centroids)
        )
        points = moved.pow(2).sum(-1).mean() / self.cfg.point_scale**2
        normalised = (pred - y).pow(2).mean()
        logs = {"loss_points": float(points.detach()), "loss_normalised": float(normalised.detach())}
        return points + NORMALISED_WEIGHT * normalised, logs

    def _train(self, start: GraspModel, objects, pairs: dict, folder: Path, r: int) -> GraspModel:
        cfg = self.cfg
        model = GraspModel(start.config)
        model.load_state_dict(start.state_dict())
        model.train()
        cond = batch_objects(objects, model.config)
        members = [torch.nonzero(pairs["obj"] == k)[:, 0] for k in range(len(objects))]
        usable = [k for k, m in enumerate(members) if len(m)]
        params = [p for n, p in model.named_parameters() if not n.startswith("normalizer")]
        opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)

        def rate(step: int) -> float:
            if step < cfg.warmup:
                return (step + 1) / cfg.warmup
            return 0.5 * (1 + math.cos(math.pi * min(1.0, (step - cfg.warmup) / max(1, cfg.steps - cfg.warmup))))

        sched = torch.optim.lr_scheduler.LambdaLR(opt, rate)
        state = load_training_checkpoint(folder, {"model": model}, opt, sched)
        step = int(state["step"]) if state else 0
        base = (r - 1) * cfg.steps  # the run's global step numbers the metrics
        log = MetricsLog(self.out / "metrics.jsonl", truncate_after=base + step)
        bar = progress(total=cfg.steps, desc=f"round {r}: training", unit="step", initial=step)
        started, last = time.perf_counter(), step
        n_obj = min(cfg.objects_per_batch, len(usable))
        while step < cfg.steps:
            gen = batch_generator(cfg.seed, base + step)
            pick = torch.randperm(len(usable), generator=gen)[:n_obj]
            ids = torch.tensor([usable[i] for i in pick.tolist()])
            rows = torch.cat(
                [
                    members[k][torch.randint(len(members[k]), (cfg.grasps_per_object,), generator=gen)]
                    for k in ids.tolist()
                ]
            )
            local = torch.arange(n_obj).repeat_interleave(cfg.grasps_per_object)
            loss, logs = self.loss(model, cond, pairs, rows, ids, local)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            opt.step()
            sched.step()
            step += 1
            bar.update(1)
            if step % cfg.log_every == 0 or step == cfg.steps:
                el = time.perf_counter() - started
                log.write(
                    {
                        "step": base + step,
                        "round": r,
                        "loss": float(loss.detach()),
                        "lr": sched.get_last_lr()[0],
                        "steps_per_s": (step - last) / max(el, 1e-9),
                        **logs,
                    }
                )
                bar.set_postfix(loss=f"{float(loss.detach()):.4f}")
                started, last = time.perf_counter(), step
            if step % cfg.checkpoint_every == 0 or step == cfg.steps:
                save_training_checkpoint(folder, step, {"model": model}, opt, sched, {"round": r})
        bar.close()
        (folder / "done.json").write_text(json.dumps({"step": step}) + "\n")
        return model.eval()
