"""The evolve loop: rounds of sample K-step trajectories → label → N_ft finetuning passes over the steps.

Everything is logged to ``<out>/evolve.jsonl`` (one record per round, plus round 0 = the starting
model) and plotted to ``<out>/evolution.png``. Each finished round leaves ``<out>/rounds/round_XXX/``
with the adapter (peft format), the optimiser state and the loop state, so a killed run resumes at
the next round.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from evograsp.console import progress
from evograsp.data.safe_torch import load_pt
from evograsp.errors import InputError
from evograsp.hpo.config import EvolveConfig
from evograsp.hpo.loss import diffusion_dpo_loss, hpo_loss
from evograsp.hpo.lora import AdaptedModel, load_adapter
from evograsp.hpo.preferences import Labels
from evograsp.hpo.scoring import pull_distance, pull_targets, reference_means, transition_log_ratios, transition_terms
from evograsp.models import GraspModel
from evograsp.objects import GraspObject
from evograsp.paths import atomic_write_text
from evograsp.sampling import GraspSampler, SampleResult

HELD_OUT_SEED = 1_000_003


def adapt_lr(lr: float, success: float | None, previous: float | None, cfg: EvolveConfig, n: int | None = None) -> float:
    """The paper's adaptive learning rate: smaller steps once it improves, larger when it regresses.

    With ``n`` (grasps behind each rate), a change within ``cfg.lr_band`` standard errors of the
    difference of two such rates counts as no change: on 32 grasps a rate moves by ±12 points between
    two draws of the same model, and reacting to that is a random walk of the learning rate.
    """
    if success is None or previous is None or success == previous:
        return lr
    if n:
        p = (success + previous) / 2
        if abs(success - previous) <= cfg.lr_band * math.sqrt(2 * p * (1 - p) / n):
            return lr
    lr = lr * (cfg.lr_down if success > previous else cfg.lr_up)
    return min(max(lr, cfg.lr_min), cfg.lr_max)


@dataclass
class Batch:
    """One round's labelled trajectories: ``trajectory`` (K + 1, N, D), ``obj_index`` (N,), ``labels`` (N,)."""

    trajectory: torch.Tensor
    obj_index: torch.Tensor
    labels: torch.Tensor
    timesteps: list[int]

    def save(self, path: Path) -> None:
        from safetensors.torch import save_file

        path.parent.mkdir(parents=True, exist_ok=True)
        save_file({"trajectory": self.trajectory.contiguous(), "obj_index": self.obj_index.contiguous(),
                   "labels": self.labels.contiguous(), "timesteps": torch.tensor(self.timesteps)}, str(path))  # fmt: skip

    @staticmethod
    def load(path: Path) -> "Batch":
        from safetensors.torch import load_file

        t = load_file(str(path))
        return Batch(t["trajectory"], t["obj_index"], t["labels"], t["timesteps"].tolist())


class Evolver:
    """Evolves one adapter on a list of objects (one object = per-object mode)."""

    def __init__(self, base_path: str | Path, objects: list[GraspObject], source, cfg: EvolveConfig, out: str | Path,
                 evaluator=None):  # fmt: skip
        self.base_path = Path(base_path)
        self.objects = objects
        self.source = source
        self.cfg = cfg
        self.out = Path(out)
        self.evaluator = evaluator  # (obj, poses) -> {metric: (N,) per-grasp values} for held-out rounds
        self.state = {"round": 0, "lr": cfg.lr, "prev_success": None}
        last = self._last_round()
        if last is not None or (self.out / "evolve.jsonl").is_file():  # round 0's evaluation counts too
            self._check_resumable()
        if last is not None:
            self.model = load_adapter(self.base_path, last / "adapter", trainable=True)
            self.state = json.loads((last / "state.json").read_text())
        else:
            self.model = AdaptedModel(GraspModel.from_pretrained(self.base_path), self.base_path, cfg.lora, seed=cfg.seed)
        self.opt = torch.optim.Adam(self.model.trainable_parameters(), lr=self.state["lr"])
        if last is not None and (last / "optimizer.pt").is_file():
            self.opt.load_state_dict(load_pt(last / "optimizer.pt"))
        self.sampler = GraspSampler(self.model.model)
        self.explorer = self.sampler if cfg.explore is None else GraspSampler(self.model.model, self.sampler.hand, strength=cfg.explore)
        # every way of running rounds (run, learn from the label store) records what the run is
        self.out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.out / "evolve_config.json", json.dumps(self._settings(), indent=2))

    def _settings(self) -> dict:
        return {"base": str(self.base_path), **self.cfg.to_dict(), "objects": [o.name for o in self.objects],
                "preference": getattr(self.source, "name", "custom")}  # fmt: skip

    def _check_resumable(self) -> None:
        """A run resumes only with the settings it was started with (more rounds allowed): otherwise the
        rounds already in ``out`` would silently mix into a run of another configuration."""
        path = self.out / "evolve_config.json"
        if not path.is_file():
            return
        stored, now = json.loads(path.read_text()), json.loads(json.dumps(self._settings()))
        # a setting the stored record lacks (a run older than that setting) cannot be compared
        differ = [k for k in sorted(stored) if k != "rounds" and k in now and stored[k] != now[k]]
        if differ:
            shown = ", ".join(f"{k} {stored[k]!r} → {now[k]!r}" for k in differ[:3])
            raise InputError(f"{self.out} holds a run with other settings ({shown}{', …' if len(differ) > 3 else ''}): "
                             "resume it with the same options or choose another --out")  # fmt: skip

    def _last_round(self) -> Path | None:
        rounds = sorted((self.out / "rounds").glob("round_*/state.json")) if (self.out / "rounds").is_dir() else []
        return rounds[-1].parent if rounds else None

    # ---- one round ----------------------------------------------------------------------------
    def _held_out(self, r: int) -> dict:
        """Held-out evaluation on fresh seeds: ``eval_<metric>`` = mean of each per-grasp metric."""
        if self.evaluator is None:
            return {}
        with torch.no_grad():
            seed = HELD_OUT_SEED + (7919 * r if self.cfg.eval_reseed else 0)
            res = self.sampler.sample(self.objects, self.cfg.eval_num, self.cfg.steps, self.cfg.guided, seed=seed)
        metrics: dict[str, list] = {}
        per_object = {}
        for k, obj in enumerate(self.objects):
            got = {key: torch.as_tensor(v, dtype=torch.float32).reshape(-1)
                   for key, v in self.evaluator(obj, res.poses[res.obj_index == k]).items()}  # fmt: skip
            per_object[obj.name] = {key: float(v.mean()) for key, v in got.items()}
            for key, v in got.items():
                metrics.setdefault(key, []).append(v)
        out = {f"eval_{key}": float(torch.cat(v).mean()) for key, v in metrics.items()}
        if len(self.objects) > 1:  # one adapter on several objects: each object's means too
            out["eval_objects"] = per_object
        return out

    def _finetune(self, batches: list[Batch], gen: torch.Generator) -> dict:
        """N_ft passes over the K-1 scored transitions of this round's batch (the last) and the replayed
        ones; one Adam step per transition on the mean of the batches' losses. Returns the mean loss, the
        implicit preference accuracy on this round's batch, the largest mean |log-ratio|, the mean KL
        to the reference of the last update and, with a pull, its mean squared distance."""
        cfg = self.cfg
        n_steps = len(batches[-1].timesteps) - 1
        self.model.eval()
        with torch.no_grad():
            tokens = self.model.model.encode(self.sampler.objects(self.objects))
            # the reference is fixed during the round: its means once, before the first update
            refs = [[reference_means(self.model, tokens, b.obj_index, b.trajectory, b.timesteps, n, cfg.reference == "previous")
                     for n in range(n_steps)] for b in batches]  # fmt: skip
        pulls_to = [pull_targets(b.trajectory[-1], b.obj_index, b.labels) if cfg.pull else None for b in batches]
        self.model.train()
        for g in self.opt.param_groups:
            g["lr"] = self.state["lr"]
        losses, ratios, kls, pulls = [], [], [], []
        for _ in range(cfg.n_ft):
            for n in range(n_steps):
                loss = 0.0
                for b, ref, to in zip(batches, refs, pulls_to):
                    r, kl, estimate = transition_terms(self.model, tokens, b.obj_index, b.trajectory, b.timesteps, n, cfg.target, ref[n])
                    if cfg.loss == "hpo":
                        loss = loss + hpo_loss(r, b.labels, cfg.beta, cfg.clip, cfg.balance)
                    else:
                        loss = loss + diffusion_dpo_loss(r, b.labels, cfg.beta, cfg.clip, gen)
                    if cfg.kl:
                        loss = loss + cfg.kl * kl.mean()
                    if cfg.pull:
                        pull = pull_distance(estimate, to)
                        loss = loss + cfg.pull * pull
                        pulls.append(float(pull.detach()))
                    ratios.append(float(r.detach().abs().mean()))
                    kls.append(float(kl.detach().mean()))
                loss = loss / len(batches)
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                self.opt.step()
                losses.append(float(loss.detach()))
        # implicit reward after the update: Σ_n log-ratio per grasp; accuracy over (preferred, not) pairs
        self.model.eval()
        b = batches[-1]
        with torch.no_grad():
            reward = sum(transition_log_ratios(self.model, tokens, b.obj_index, b.trajectory, b.timesteps, n, cfg.target, refs[-1][n])
                         for n in range(n_steps))  # fmt: skip
        labels = b.labels
        pos, neg = reward[labels > 0], reward[labels < 0]
        acc = float((pos[:, None] > neg[None, :]).float().mean()) if len(pos) and len(neg) else float("nan")
        last = len(batches) * n_steps  # the KL terms of the last pass
        return {"loss": sum(losses) / max(len(losses), 1), "pref_accuracy": acc, "max_abs_log_ratio": max(ratios, default=0.0),
                "kl": sum(kls[-last:]) / max(len(kls[-last:]), 1),
                **({"pull": sum(pulls[-last:]) / max(len(pulls[-last:]), 1)} if cfg.pull else {})}  # fmt: skip

    def propose(self, r: int) -> SampleResult:
        """Round r's batch: ``num`` trajectories per object from the current (adapted) model."""
        self.model.eval()
        return self.explorer.sample(self.objects, self.cfg.num, self.cfg.steps, self.cfg.guided, seed=self.cfg.seed * 100_003 + r)

    def label(self, res: SampleResult) -> Labels:
        """Labels of a batch from the preference source, object by object."""
        labels, success, pens, goals = [], [], [], []
        for k, obj in enumerate(self.objects):
            lab = self.source(obj, res.poses[res.obj_index == k])
            labels.append(lab.labels)
            if lab.success is not None:
                success.append(lab.success)
            if "pen_mm" in lab.info:
                pens.append(lab.info["pen_mm"])
            if lab.goal is not None:
                goals.append(lab.goal)
        info = {"pen_mm": torch.cat(pens)} if pens else {}
        every = lambda parts: torch.cat(parts) if len(parts) == len(self.objects) else None  # noqa: E731
        return Labels(torch.cat(labels), every(success), info, every(goals))

    def learn(self, r: int, res: SampleResult, labels: Labels, timing: dict | None = None) -> dict:
        """Finetune on a labelled batch, evaluate on held-out seeds, save round r; returns its record."""
        t0 = time.perf_counter()
        gen = torch.Generator().manual_seed(self.cfg.seed * 7 + r)
        # LoRA dropout draws from torch's global generator: seed it per round (and restore it after), so a
        # round learns the same whether the run was resumed or not and whatever ran before in the process
        batch = Batch(res.trajectory, res.obj_index, labels.labels, list(res.timesteps))
        batches = [*self._replayed(r), batch]
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.cfg.seed * 7919 + r)
            fit = self._finetune(batches, gen)
        t1 = time.perf_counter()
        succ, goal = labels.success_rate, labels.goal_rate
        record = {
            "round": r, "suc6": succ, "pen_mm": float(labels.info["pen_mm"].mean()) if "pen_mm" in labels.info else None,
            "preferred": int((labels.labels > 0).sum()), "not_preferred": int((labels.labels < 0).sum()),
            **({"goal_rate": goal} if labels.goal is not None else {}),
            "replayed": len(batches) - 1, "lr": self.state["lr"], **fit,
            **(timing or {}), "time_finetuning_s": t1 - t0,
        }  # fmt: skip
        t2 = time.perf_counter()
        record.update(self._held_out(r))
        record["time_eval_s"] = time.perf_counter() - t2
        # the adaptive learning rate follows the source's goal (its success rate unless it sets one)
        self.state = {"round": r, "lr": adapt_lr(self.state["lr"], goal, self.state["prev_success"], self.cfg, len(labels.labels)),
                      "prev_success": goal if goal is not None else self.state["prev_success"]}  # fmt: skip
        self._save_round(r, record, batch)
        return record

    def _replayed(self, r: int) -> list[Batch]:
        """The labelled batches of the ``replay`` rounds before r that this run saved (same K only)."""
        out = []
        for q in range(max(1, r - self.cfg.replay), r):
            f = self.out / "rounds" / f"round_{q:03d}" / "batch.safetensors"
            if f.is_file():
                b = Batch.load(f)
                if len(b.timesteps) == self.cfg.steps:
                    out.append(b)
        return out

    def run_round(self, r: int) -> dict:
        t0 = time.perf_counter()
        res = self.propose(r)
        t1 = time.perf_counter()
        labels = self.label(res)
        t2 = time.perf_counter()
        return self.learn(r, res, labels, {"time_sampling_s": t1 - t0, "time_labelling_s": t2 - t1})

    def _save_round(self, r: int, record: dict, batch: Batch) -> None:
        d = self.out / "rounds" / f"round_{r:03d}"
        tmp = d.with_name(d.name + ".tmp")
        self.model.save(tmp / "adapter", {"round": r})
        batch.save(tmp / "batch.safetensors")
        torch.save(self.opt.state_dict(), tmp / "optimizer.pt")
        atomic_write_text(tmp / "record.json", json.dumps(record, indent=2) + "\n")
        atomic_write_text(tmp / "state.json", json.dumps(self.state) + "\n")  # written last: marks the round done
        if d.exists():
            import shutil

            shutil.rmtree(d)
        tmp.rename(d)
        with open(self.out / "evolve.jsonl", "a") as f:
            f.write(json.dumps(record) + "\n")

    @property
    def next_round(self) -> int:
        return self.state["round"] + 1

    def run(self) -> list[dict]:
        """Round 0 (held-out evaluation of the starting model, once) and rounds 1 … R; resumable."""
        log = self.out / "evolve.jsonl"
        if self.state["round"] == 0 and not log.exists():
            with open(log, "a") as f:
                f.write(json.dumps({"round": 0, "lr": self.state["lr"], **self._held_out(0)}) + "\n")
        for r in progress(range(self.state["round"] + 1, self.cfg.rounds + 1), desc="evolving", unit="round"):
            self.run_round(r)
        plot_evolution(log, self.out / "evolution.png")
        return read_log(log)


def read_log(path: Path) -> list[dict]:
    return [json.loads(l) for l in Path(path).read_text().splitlines() if l.strip()] if Path(path).exists() else []


def plot_evolution(log: Path, out: Path) -> Path | None:
    recs = read_log(log)
    if not recs:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    for key, lab in (("eval_suc6", "held-out Suc.6"), ("suc6", "training sample Suc.6")):
        pts = [(r["round"], r[key]) for r in recs if r.get(key) is not None]
        if pts:
            ax[0].plot(*zip(*pts), marker="o", label=lab)
    for key, lab in (("eval_pen_mm", "held-out Pen. (mm)"), ("pen_mm", "training sample Pen. (mm)")):
        pts = [(r["round"], r[key]) for r in recs if r.get(key) is not None]
        if pts:
            ax[1].plot(*zip(*pts), marker="o", label=lab)
    for a, t in zip(ax, ("success", "penetration")):
        a.set_xlabel("round")
        a.set_title(t)
        a.grid(alpha=0.3)
        if a.lines:
            a.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def sim_evaluator(protocol=None, workers: int | None = None):
    """Held-out evaluator for :class:`Evolver`: the shake test's Suc.6 verdicts and Pen. (mm)."""
    from evograsp.sim import evaluate_object, get_protocol

    protocol = get_protocol(protocol)

    def evaluate(obj: GraspObject, poses: torch.Tensor) -> dict:
        res = evaluate_object(obj, poses, protocol=protocol, workers=workers, progress=False)
        return {"suc6": res.suc6, "suc1": res.suc1, "pen_mm": res.pen_mm}

    return evaluate
