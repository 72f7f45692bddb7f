"""The evolve loop: rounds of sample K-step trajectories → label → N_ft finetuning passes over the steps.

:class:`Evolver` runs the rounds of one adapter and keeps its run folder
(:class:`~evograsp.evolution.run_folder.RunFolder`: settings, ``evolve.jsonl``, one folder per finished round,
so a killed run resumes at the next round). The pieces it strings together live beside it: labelling
(:mod:`evograsp.evolution.feedback`), learning (:mod:`evograsp.evolution.finetune`), the held-out evaluation
(:mod:`evograsp.evolution.evaluation`) and the plot (:mod:`evograsp.evolution.plots`); every seed comes from
:mod:`evograsp.evolution.seeds`. Several objects or run folders at once: :mod:`evograsp.evolution.runs`.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import torch

from evograsp.console import progress
from evograsp.data.safe_torch import load_pt
from evograsp.data.table import Table
from evograsp.errors import InputError
from evograsp.evolution.batch import Batch
from evograsp.evolution.config import EvolveConfig
from evograsp.evolution.evaluation import Evaluator, held_out, sim_evaluator
from evograsp.evolution.feedback import BatchSource, LabelledBatch, PreferenceSource, label_sample
from evograsp.evolution.finetune import DepthFn, adapt_lr, finetune
from evograsp.evolution.hands import bind_hand, model_hand
from evograsp.evolution.lora import AdaptedModel, load_adapter
from evograsp.evolution.plots import plot_run_log
from evograsp.evolution.preferences import Labels
from evograsp.evolution.run_folder import RunFolder, read_log
from evograsp.evolution.seeds import HELD_OUT_SEED, Draw, held_out_seed, seed_for
from evograsp.hand import get_hand
from evograsp.models import GraspModel
from evograsp.objects import GraspObject
from evograsp.objects.sdf import SDFBank
from evograsp.physics.terms import erf
from evograsp.sampling import GraspSampler, SampleResult

# the names this module has always offered, now defined beside it
__all__ = ["HELD_OUT_SEED", "Batch", "Evolver", "adapt_lr", "plot_run_log", "read_log", "sim_evaluator"]


def _adapter_state(model: AdaptedModel) -> dict:
    from peft import get_peft_model_state_dict

    return get_peft_model_state_dict(model.peft)


def table_of(cfg: EvolveConfig) -> Table | None:
    """The table ``cfg`` puts under every object (``cfg.table``, at ``cfg.table_height``), or None: what a
    run's sim labels and held-out evaluation are judged on (:func:`~evograsp.evolution.preferences.parse_preference`,
    :func:`~evograsp.evolution.evaluation.sim_evaluator`)."""
    return Table(cfg.table_height) if cfg.table else None


def table_heights(cfg: EvolveConfig, objects: list[GraspObject]) -> list[float] | None:
    """Each object's table height (m, its frame) under ``cfg``'s table; an ``InputError`` for an object that
    would stand inside it. None without a table."""
    table = table_of(cfg)
    return None if table is None else [table.height_for(o) for o in objects]


class Evolver:
    """Evolves one adapter on a list of objects (one object = per-object mode).

    ``source`` labels each round's sample (a :class:`~evograsp.evolution.feedback.PreferenceSource`), or is the
    label store whose labelled batches :meth:`learn_from` learns (a
    :class:`~evograsp.evolution.feedback.BatchSource`), or None when the caller labels (the labelling app).
    ``evaluator`` judges each round's held-out sample (None: no held-out evaluation).

    The hand is the base model's (:attr:`hand`, recorded with the run's settings): the source and the
    evaluator are bound to it (:func:`~evograsp.evolution.hands.bind_hand`; one made for another hand is refused
    before anything is written), and the samplers, the depth measure and the judge all use it.
    """

    def __init__(
        self,
        base_path: str | Path,
        objects: list[GraspObject],
        source: PreferenceSource | BatchSource | None,
        cfg: EvolveConfig,
        out: str | Path,
        evaluator: Evaluator | None = None,
    ):
        self.base_path = Path(base_path)
        #: the hand whose grasps the base model makes (a registry name)
        self.hand = model_hand(self.base_path).name
        self.objects = objects
        self.source = bind_hand(source, self.hand)
        self.cfg = cfg
        self.folder = RunFolder(out)
        self.out = self.folder.path
        self.evaluator = bind_hand(evaluator, self.hand)
        #: each object's table height (m; ``cfg.table``), checked before anything is written; None: no table
        self.table_heights = table_heights(cfg, objects)
        self.state = {"round": 0, "lr": cfg.lr, "prev_goal": None}
        if self.out.is_dir():  # another process's run is refused before anything here is read or written
            self.folder.lock()
        # before anything is written: a folder holding other settings (a run, or a labelling session
        # before its first round) is refused
        self.folder.check_settings(self._settings())
        last = self.folder.last_round()
        if last is not None:
            try:
                self.model = load_adapter(self.base_path, last / "adapter", trainable=True)
                self.state = json.loads((last / "state.json").read_text())
                int(self.state["round"]), float(self.state["lr"])
            except InputError:
                raise
            except Exception as e:  # a truncated adapter or state: peft, safetensors and json raise many types
                raise self.folder.damaged(last, e) from None
        else:
            self.model = AdaptedModel(
                GraspModel.from_pretrained(self.base_path),
                self.base_path,
                cfg.lora,
                seed=seed_for(cfg.seed, Draw.ADAPTER),
            )
        self.opt = torch.optim.Adam(self.model.trainable_parameters(), lr=self.state["lr"])
        if last is not None and (last / "optimizer.pt").is_file():
            try:
                self.opt.load_state_dict(load_pt(last / "optimizer.pt"))
            except (InputError, ValueError, KeyError, RuntimeError) as e:
                raise self.folder.damaged(last / "optimizer.pt", e) from None
        self._make_samplers()
        # every way of running rounds (run, learn from the label store) records what the run is
        self.folder.write_settings(self._settings())
        self.folder.reconcile_log()

    def _make_samplers(self) -> None:
        # the held-out evaluation's pipeline and the training rounds' (which never over-sample: the rounds
        # score the transitions they sampled); both from the shared defaults, see EvolveConfig
        self.sampler = GraspSampler(self.model.model, self.cfg.eval_sampling())
        rounds = self.cfg.round_sampling()
        self.explorer = (
            self.sampler
            if rounds == self.sampler.config
            else GraspSampler(self.model.model, rounds, hand=self.sampler.hand)
        )

    def _settings(self) -> dict:
        return {
            "base": str(self.base_path),
            "hand": self.hand,
            **self.cfg.to_dict(),
            "objects": [o.name for o in self.objects],
            "preference": getattr(self.source, "name", "custom"),
        }

    @property
    def next_round(self) -> int:
        return self.state["round"] + 1

    # ---- one round ----------------------------------------------------------------------------
    def proposal_seed(self, r: int) -> int:
        """The seed of round r's training sample (:meth:`propose`)."""
        return seed_for(self.cfg.seed, Draw.PROPOSAL, r)

    def propose(self, r: int) -> SampleResult:
        """Round r's batch: ``num`` trajectories per object from the current (adapted) model."""
        self.model.eval()
        return self.explorer.sample(
            self.objects,
            self.cfg.num,
            self.cfg.steps,
            self.cfg.guided,
            seed=self.proposal_seed(r),
            table=self.table_heights,
        )

    def label(self, res: SampleResult) -> Labels:
        """Labels of a batch from the preference source, object by object."""
        return label_sample(self.source, self.objects, res)

    # ---- collapse of the training batches -----------------------------------------------------
    def collapsed(self, r: int, goal: float | None, n: int) -> bool:
        """Whether round r's batch (sampled by the adapter of round r − 1) shows a collapse: its goal
        rate more than ``collapse_band`` standard errors of the difference below the first round's
        batch (the starting model's own sample). Round 1 has nothing to compare with."""
        first = self.state.get("first_goal")
        if not self.cfg.collapse_band or goal is None or first is None or r < 2 or not n:
            return False
        p = (goal + first) / 2
        se = math.sqrt(max(2 * p * (1 - p), 1.0 / n) / n)  # never zero: one grasp's worth at least
        return first - goal > self.cfg.collapse_band * se

    def roll_back(self, r: int) -> int:
        """Put back the adapter that sampled round r − 1 (the one before the last update; round 0:
        the starting adapter), with a fresh optimiser; returns the round it came from."""
        from peft import set_peft_model_state_dict
        from peft.utils import load_peft_weights

        back = max(r - 2, 0)
        if back == 0:
            fresh = AdaptedModel(
                GraspModel.from_pretrained(self.base_path),
                self.base_path,
                self.cfg.lora,
                seed=seed_for(self.cfg.seed, Draw.ADAPTER),
            )
            weights = {k: v.detach().clone() for k, v in _adapter_state(fresh).items()}
        else:
            weights = load_peft_weights(str(self.folder.round_dir(back) / "adapter"))
        set_peft_model_state_dict(self.model.peft, weights)
        self.opt = torch.optim.Adam(self.model.trainable_parameters(), lr=self.state["lr"])
        return back

    def learn(self, r: int, res: SampleResult, labels: Labels, timing: dict | None = None) -> dict:
        """Finetune on a labelled batch, evaluate on held-out seeds, save round r; returns its record.

        A collapsed batch (:meth:`collapsed`) first rolls the adapter back (:meth:`roll_back`) and lowers
        the learning rate; the record says so (``collapse``, ``rolled_back_to``). Its labels are still
        learnt from: they are valid against the fixed reference whatever policy drew them."""
        t0 = time.perf_counter()
        self._check_hand(res)
        collapse = {}
        if self.collapsed(r, labels.goal_rate, len(labels.labels)):
            back = self.roll_back(r)
            lr = max(self.state["lr"] * self.cfg.collapse_lr, self.cfg.lr_min)
            # the headroom rule recomputes the lr each round: the collapse lowers its ceiling for good
            self.state = {**self.state, "lr": lr, "lr_scale": self.state.get("lr_scale", 1.0) * self.cfg.collapse_lr}
            collapse = {"collapse": True, "rolled_back_to": back, "first_goal": self.state["first_goal"]}
        gen = torch.Generator().manual_seed(seed_for(self.cfg.seed, Draw.PAIRING, r))
        batch = Batch(res.trajectory, res.obj_index, labels.labels, list(res.timesteps), self._judged(res))
        batches = [*self.folder.replayed(r, self.cfg.replay, self.cfg.steps), batch]
        # LoRA dropout draws from torch's global generator: seed it per round (and restore it after), so a
        # round learns the same whether the run was resumed or not and whatever ran before in the process
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed_for(self.cfg.seed, Draw.DROPOUT, r))
            fit = self._finetune(batches, gen)
        t1 = time.perf_counter()
        succ, goal = labels.success_rate, labels.goal_rate
        record = {
            "round": r,
            "suc6": succ,
            "pen_mm": float(labels.info["pen_mm"].mean()) if "pen_mm" in labels.info else None,
            "preferred": int((labels.labels > 0).sum()),
            "not_preferred": int((labels.labels < 0).sum()),
            **({"goal_rate": goal} if labels.goal is not None else {}),
            "replayed": len(batches) - 1,
            "lr": self.state["lr"],
            "collapse": bool(collapse),
            **{k: v for k, v in collapse.items() if k != "collapse"},
            **({"score": float(labels.info["score"].mean())} if "score" in labels.info else {}),
            # a region preference's training batch: the share touching the region, beside its goal rate
            **({"touching": float(labels.info["touching"].float().mean())} if "touching" in labels.info else {}),
            **fit,
            **(timing or {}),
            "time_finetuning_s": t1 - t0,
        }
        t2 = time.perf_counter()
        record.update(self._held_out(r))
        record["time_eval_s"] = time.perf_counter() - t2
        # the adaptive learning rate follows the source's goal (its success rate unless it sets one)
        # after a collapse the lowered lr stands and the collapsed rate is not the next round's yardstick
        # "prev_success": the key a run written before the rename holds the same rate under
        prev = self.state.get("prev_goal", self.state.get("prev_success"))
        first, lr = self.state.get("first_goal"), self.state["lr"]
        scale = self.state.get("lr_scale", 1.0)
        self.state = {
            "round": r,
            "lr": lr if collapse else adapt_lr(lr, goal, prev, self.cfg, len(labels.labels), scale),
            "prev_goal": prev if collapse or goal is None else goal,
            "first_goal": goal if first is None else first,
            "lr_scale": scale,
        }
        self.folder.save_round(r, self.model, self.opt, record, self.state, batch)
        return record

    def learn_batch(self, batch: LabelledBatch) -> dict:
        """Learn a batch labelled elsewhere as the next round; tells the batch how it went."""
        r = self.next_round
        try:
            record = self.learn(r, batch.sample, batch.labels, batch.tags)
        except BaseException:
            batch.failed()
            raise
        batch.learnt(r, record)
        return record

    def learn_from(self, source: BatchSource, limit: int | None = None) -> list[dict]:
        """One round per batch ``source`` yields (at most ``limit``); returns the rounds' records."""
        return [self.learn_batch(b) for b in source.batches(self.objects, self.base_path, self.out, limit)]

    def _check_hand(self, res: SampleResult) -> None:
        """Refuse a batch of another hand's grasps (one labelled elsewhere, say): its poses would be read
        as this hand's joints."""
        desc = get_hand(self.hand)
        hand = getattr(res, "hand", None) or desc.name
        if get_hand(hand).name != desc.name or res.poses.shape[-1] != desc.pose_dim:
            raise InputError(
                f"a batch of {hand} grasps ({res.poses.shape[-1]} numbers a pose) cannot train this run's "
                f"{desc.name} model ({desc.pose_dim})"
            )

    def _judged(self, res: SampleResult) -> torch.Tensor:
        """The judged poses of a batch in model space (what the pull can aim at: ``cfg.pull_to``)."""
        centroids = self.sampler.objects(self.objects).centroids[res.obj_index]
        return self.model.model.normalizer.normalize(res.poses, centroids).detach()

    def depth_measure(self) -> DepthFn:
        """The depth tether's measure: (model-space poses x (N, D), their objects' indices (N,)) → the
        depth (mm) of the hand's deepest surface point (the guidance's points) in the object (N,),
        differentiable in x."""
        centroids = self.sampler.objects(self.objects).centroids
        bank = SDFBank([o.sdf for o in self.objects])
        hand, normalizer = self.sampler.hand, self.model.model.normalizer

        def depth(x: torch.Tensor, obj_index: torch.Tensor) -> torch.Tensor:
            poses = normalizer.denormalize(x, centroids[obj_index])
            return erf(hand, poses, bank.bind(obj_index)) * 1000.0

        return depth

    def _finetune(self, batches: list[Batch], gen: torch.Generator) -> dict:
        self.model.eval()
        with torch.no_grad():
            tokens = self.model.model.encode(self.sampler.objects(self.objects))
        depth = self.depth_measure() if self.cfg.depth_tether else None  # only the tether measures depth
        return finetune(self.model, tokens, self.opt, batches, self.cfg, self.state["lr"], gen, depth)

    def _held_out(self, r: int) -> dict:
        """Round r's held-out evaluation (nothing without an evaluator)."""
        if self.evaluator is None or (r % self.cfg.eval_every and r != self.cfg.rounds):
            return {}
        return held_out(
            self.sampler,
            self.objects,
            self.evaluator,
            self.cfg.eval_num,
            self.cfg.steps,
            self.cfg.guided,
            held_out_seed(r, self.cfg.eval_reseed),
            self.table_heights,
        )

    def run_round(self, r: int) -> dict:
        t0 = time.perf_counter()
        res = self.propose(r)
        t1 = time.perf_counter()
        labels = self.label(res)
        t2 = time.perf_counter()
        return self.learn(r, res, labels, {"time_sampling_s": t1 - t0, "time_labelling_s": t2 - t1})

    # ---- the run ------------------------------------------------------------------------------
    def run(self) -> list[dict]:
        """Round 0 (held-out evaluation of the starting model, once) and rounds 1 … R; resumable."""
        if self.state["round"] == 0 and not self.folder.log.exists():
            self.folder.append_log({"round": 0, "lr": self.state["lr"], **self._held_out(0)})
        for r in progress(range(self.state["round"] + 1, self.cfg.rounds + 1), desc="evolving", unit="round"):
            self.run_round(r)
        self.plot()
        return self.folder.read_log()

    def plot(self) -> Path | None:
        """``evolution.png`` from the run's log."""
        return plot_run_log(self.folder.log, self.out / "evolution.png")
