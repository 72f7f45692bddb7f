"""Human preference labels for HPO, read from the labelling store.

A human labels whole sampled batches (in ``evograsp label``), so the store is a source of labelled
batches rather than a function of fresh poses: :class:`StoredPreference` yields the labelled batches not
yet used (a :class:`~evograsp.evolution.feedback.BatchSource`), :func:`training_batch` turns a stored batch
into what ``Evolver.learn`` takes, and :func:`learn_batch` learns one chosen batch (the labelling app).
This is the adapter between the store, which holds plain records and knows nothing of learning, and
the loop.

A round goes open → closed (no more labels) → learnt and saved by the evolver → recorded, batch used.
If the process dies in between, :func:`recover` finds the batch closed and either records the round the
evolver had already saved (its record names the batch) or reopens the batch.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path

import torch

from evograsp.evolution.feedback import LabelledBatch
from evograsp.evolution.labels import Labels
from evograsp.evolution.lora import weights_digest
from evograsp.evolution.run_folder import round_path
from evograsp.objects import GraspObject
from evograsp.sampling import SampleResult
from evograsp.store.db import BatchInfo, Store, StoreError

#: where :class:`~evograsp.evolution.Evolver` saves round ``r`` of the run in ``run_dir``
round_dir = round_path


def training_batch(
    store: Store, batch_id: int, object_index: int = 0, sources: tuple[str, ...] = ("human",)
) -> tuple[SampleResult, Labels]:
    """A stored batch as :meth:`Evolver.learn` takes it: (SampleResult, Labels).

    ``object_index`` is the object's position in the evolver's object list. Sim verdicts, when every
    grasp has one, become the labels' ``success`` and ``pen_mm``.
    """
    b = store.stored_batch(batch_id, sources)
    n = b.info.num
    res = SampleResult(
        b.poses,
        torch.full((n,), object_index, dtype=torch.long),
        b.trajectory,
        b.noises,
        list(b.info.timesteps),
        0.0,
        b.info.guided,
        {"store_batch": batch_id},
        hand=b.info.hand,
    )
    if b.sim_suc6 is None:
        return res, Labels(b.labels)
    return res, Labels(b.labels, b.sim_suc6, {"pen_mm": b.sim_pen_mm})


class StoredPreference:
    """The labelled, not yet used batches of a store, for the objects an evolver works on."""

    name = "human"

    def __init__(self, store_path: str | Path, sources: tuple[str, ...] = ("human",)):
        self.store = Store(store_path, create=False)
        self.sources = sources

    def for_hand(self, hand) -> StoredPreference:
        """This source for a model of ``hand``: refused (one line) when the store holds another hand's grasps."""
        self.store.check_hand(hand)
        return self

    def pending(self, objects, base_path: str | Path) -> list[tuple[BatchInfo, int]]:
        """(batch, object index) for each open batch of one of ``objects`` sampled from the base model at
        ``base_path`` that has at least one resolved label, oldest first."""
        digest = weights_digest(base_path)
        keys = {o.key: k for k, o in enumerate(objects)}
        ids = {}
        for oid in {b.object_id for b in self.store.batches(status="open")}:
            key = self.store.object(oid).key
            if key in keys:
                ids[oid] = keys[key]
        out = []
        for b in self.store.batches(status="open"):
            if b.object_id in ids and b.model_sha256 == digest and self.store.resolved_labels(b.id, self.sources).any():
                out.append((b, ids[b.object_id]))
        return out

    def batches(
        self, objects: Sequence[GraspObject], base_path: str | Path, run_dir: str | Path, limit: int | None = None
    ) -> Iterator[LabelledBatch]:
        """Each pending batch (at most ``limit``), oldest first, closed as it is handed out."""
        recover(self.store, run_dir)
        Path(run_dir).mkdir(parents=True, exist_ok=True)
        for b, k in self.pending(objects, base_path)[:limit]:
            yield closed_batch(self.store, run_dir, b.id, k, self.sources)


def closed_batch(
    store: Store, run_dir: str | Path, batch_id: int, object_index: int = 0, sources: tuple[str, ...] = ("human",)
) -> LabelledBatch:
    """Close a labelled batch for a round of the run in ``run_dir``: once learnt, the round is recorded in
    the store and the batch used; if the round fails, the batch is reopened."""
    run_dir = Path(run_dir).resolve()
    store.close_batch(batch_id, run_dir)
    try:
        res, labels = training_batch(store, batch_id, object_index, sources)
        if not labels.labels.any():
            raise StoreError(f"batch {batch_id} has no preferred / not preferred labels yet: label some grasps first")
    except BaseException:
        store.reopen_batch(batch_id)
        raise

    def learnt(r: int, record: dict) -> None:
        store.record_round(batch_id, r, run_dir, round_dir(run_dir, r) / "adapter", record)

    return LabelledBatch(res, labels, {"store_batch": batch_id}, learnt, lambda: store.reopen_batch(batch_id))


def learn_batch(
    store: Store, evolver, batch_id: int, object_index: int = 0, sources: tuple[str, ...] = ("human",)
) -> dict:
    """Learn batch ``batch_id`` as the evolver's next round and record the round in the store."""
    return evolver.learn_batch(closed_batch(store, evolver.out, batch_id, object_index, sources))


def recover(store: Store, run_dir: str | Path) -> None:
    """Settle batches left closed by a process that died during a round of this run folder."""
    run_dir = Path(run_dir).resolve()
    saved = {}
    rounds = run_dir / "rounds"
    if rounds.is_dir():
        for rec in rounds.glob("round_*/record.json"):
            try:
                data = json.loads(rec.read_text())
            except (OSError, json.JSONDecodeError):
                continue
            if isinstance(data.get("store_batch"), int) and (rec.parent / "state.json").is_file():
                saved[data["store_batch"]] = data
    for batch_id in store.closed_by(run_dir):
        if batch_id in saved:
            r = saved[batch_id]["round"]
            store.record_round(batch_id, r, run_dir, round_dir(run_dir, r) / "adapter", saved[batch_id])
        else:
            store.reopen_batch(batch_id)
