"""Human preference labels for HPO, read from the labelling store.

A human labels whole sampled batches (in ``evograsp label``), so the store is a source of labelled
batches rather than a function of fresh poses: :class:`StoredPreference` lists the labelled batches not
yet used and :func:`learn_batch` turns one into one HPO round (``Evolver.learn``), recorded in the store.

A round goes open → closed (no more labels) → learnt and saved by the evolver → recorded, batch used.
If the process dies in between, :func:`recover` finds the batch closed and either records the round the
evolver had already saved (its record names the batch) or reopens the batch.
"""

from __future__ import annotations

import json
from pathlib import Path

from evograsp.hpo.lora import weights_digest
from evograsp.store.db import BatchInfo, Store, StoreError


def round_dir(run_dir: str | Path, r: int) -> Path:
    """Where :class:`~evograsp.hpo.Evolver` saves round ``r``."""
    return Path(run_dir) / "rounds" / f"round_{r:03d}"


class StoredPreference:
    """The labelled, not yet used batches of a store, for the objects an evolver works on."""

    name = "human"

    def __init__(self, store_path: str | Path, sources: tuple[str, ...] = ("human",)):
        self.store = Store(store_path, create=False)
        self.sources = sources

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

    def evolve(self, evolver, limit: int | None = None) -> list[dict]:
        """One round per pending batch (at most ``limit``), oldest first; returns the rounds' records."""
        recover(self.store, evolver.out)
        evolver.out.mkdir(parents=True, exist_ok=True)
        pending = self.pending(evolver.objects, evolver.base_path)[:limit]
        return [learn_batch(self.store, evolver, b.id, k, self.sources) for b, k in pending]


def learn_batch(
    store: Store, evolver, batch_id: int, object_index: int = 0, sources: tuple[str, ...] = ("human",)
) -> dict:
    """Close a labelled batch, run ``evolver.learn`` on it as the evolver's next round, record the round."""
    run_dir = Path(evolver.out).resolve()
    store.close_batch(batch_id, run_dir)
    try:
        res, labels = store.training_batch(batch_id, object_index, sources)
        if not labels.labels.any():
            raise StoreError(f"batch {batch_id} has no preferred / not preferred labels yet: label some grasps first")
        r = evolver.next_round
        record = evolver.learn(r, res, labels, {"store_batch": batch_id})
    except BaseException:
        store.reopen_batch(batch_id)
        raise
    store.record_round(batch_id, r, run_dir, round_dir(run_dir, r) / "adapter", record)
    return record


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
