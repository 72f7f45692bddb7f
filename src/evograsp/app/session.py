"""The labelling session behind the web app: one object, one evolve run folder, one store.

The current batch is the newest open batch of the object sampled in this run folder; Evolve learns one
HPO round from it (:func:`evograsp.evolution.human.learn_batch`) and samples the next batch with the
evolved adapter (``Evolver.propose``). One lock serialises Evolve; labelling goes on concurrently.

The hand is the base model's (:attr:`LabelSession.hand`): its batches are stored, judged (``sim``) and
drawn as that hand's grasps; a store holding another hand's grasps is refused before anything is written.
"""

from __future__ import annotations

import threading
from pathlib import Path

from evograsp.errors import EvograspError
from evograsp.evolution import EvolveConfig, Evolver
from evograsp.evolution.hands import model_hand
from evograsp.evolution.human import learn_batch, recover, round_dir
from evograsp.evolution.lora import weights_digest
from evograsp.store import BatchClosedError, Store
from evograsp.view.scene import grasp_scene, scene_payload


class Busy(EvograspError):
    """An Evolve is already running."""


class LabelSession:
    def __init__(
        self, store: Store, obj, base_path: str | Path, cfg: EvolveConfig, run_dir: str | Path, sim: bool = False
    ):
        self.store = store
        self.obj = obj
        self.base_path = Path(base_path).resolve()
        #: the hand whose grasps the base model makes, which this session stores, judges and draws
        self.hand = model_hand(self.base_path).name
        store.check_hand(self.hand)  # another hand's store: refused before the session writes to it
        self.cfg = cfg
        self.run_dir = Path(run_dir).resolve()
        self.sim = sim
        self.digest = weights_digest(self.base_path)
        self.object_id = store.add_object(obj)
        self._lock = threading.Lock()
        self._scenes: dict[int, dict] = {}
        self.busy = False
        recover(store, self.run_dir)
        self.evolver = Evolver(self.base_path, [obj], None, cfg, self.run_dir)
        #: m: the table under the object (``cfg.table``: its batches are sampled above it, drawn on it and
        #: judged on it with ``sim``); None: none
        self.table = None if self.evolver.table_heights is None else self.evolver.table_heights[0]
        current = self._open_batches()
        self.batch_id = current[-1].id if current else self._propose()

    def _open_batches(self):
        return [
            b
            for b in self.store.batches(self.object_id, "open")
            if b.run_dir == str(self.run_dir) and b.model_sha256 == self.digest
        ]

    def _propose(self) -> int:
        r = self.evolver.next_round
        res = self.evolver.propose(r)
        adapter = round_dir(self.run_dir, r - 1) / "adapter" if r > 1 else None
        batch_id = self.store.add_batch(
            self.object_id,
            res,
            model_path=self.base_path,
            model_sha256=self.digest,
            adapter_round=r - 1,
            seed=self.evolver.proposal_seed(r),  # the seed Evolver.propose drew round r with
            adapter_path=adapter,
            run_dir=self.run_dir,
            hand=self.hand,
        )
        if self.sim:
            from evograsp.data.table import Table
            from evograsp.sim import evaluate_object

            table = None if self.table is None else Table(self.table)
            verdict = evaluate_object(self.obj, res.poses, progress=False, table=table, hand=self.hand)
            self.store.set_verdicts(batch_id, verdict.suc6, verdict.pen_mm)
        return batch_id

    # ---- what the page asks ---------------------------------------------------------------------
    def state(self, labeller: str | None = None) -> dict:
        batch_id = self.batch_id
        info = self.store.batch(batch_id)
        grasps = self.store.grasps(batch_id)
        votes = {g.id: {"plus": 0, "minus": 0, "mine": 0} for g in grasps}
        for row in self.store.labels(batch_id):
            if row.source != "human":
                continue
            v = votes[row.grasp_id]
            v["plus" if row.value > 0 else "minus"] += 1
            if labeller is not None and row.labeller == labeller:
                v["mine"] = row.value
        out = []
        for g in grasps:
            v = votes[g.id]
            label = (v["plus"] > v["minus"]) - (v["plus"] < v["minus"])
            out.append({"id": g.id, "idx": g.idx, "label": label, **v, "suc6": g.sim_suc6, "pen_mm": g.sim_pen_mm})
        return {
            "batch": {"id": info.id, "round": info.round, "num": info.num, "status": info.status},
            "object": self.obj.name,
            "hand": self.hand,
            "grasps": out,
            "busy": self.busy,
            "rounds": len(self.store.rounds(self.run_dir)),
        }

    def scene(self, batch_id: int) -> dict:
        if batch_id not in self._scenes:
            info = self.store.batch(batch_id)
            if info.object_id != self.object_id:
                raise BatchClosedError(f"batch {batch_id} belongs to another object")
            grasps = self.store.grasps(batch_id)
            s = grasp_scene(
                self.obj,
                self.store.poses(batch_id),
                ids=[g.id for g in grasps],
                suc6=[g.sim_suc6 for g in grasps],
                pen_mm=[g.sim_pen_mm for g in grasps],
                table=self.table,
                hand=info.hand,
            )
            self._scenes = {batch_id: scene_payload(s, f"{self.obj.name}: batch {batch_id}")}
        return self._scenes[batch_id]

    def label(self, batch_id: int, grasp_id: int, value: int, labeller: str) -> None:
        self.store.set_label(grasp_id, value, labeller, "human", batch_id=batch_id)

    def evolve(self, batch_id: int) -> dict:
        """One HPO round on batch ``batch_id`` (which must be the current one), then the next batch."""
        if not self._lock.acquire(blocking=False):
            raise Busy("Evolve is already running: wait for the next batch")
        try:
            if batch_id != self.batch_id:
                raise BatchClosedError(f"batch {batch_id} is not the current batch ({self.batch_id})")
            self.busy = True
            if self.store.batch(batch_id).status == "used":  # learnt, but sampling the next batch failed
                record = next(r["record"] for r in self.store.rounds(self.run_dir) if r["batch_id"] == batch_id)
            else:
                record = learn_batch(self.store, self.evolver, batch_id)
            self.batch_id = self._propose()
            return {"round": record["round"], "learnt_batch": batch_id, "batch": self.batch_id, "record": record}
        finally:
            self.busy = False
            self._lock.release()
