"""The labelling store: one SQLite file (WAL) with objects, sampled batches, grasps, labels and rounds.

Every write is one ``BEGIN IMMEDIATE`` … ``COMMIT`` transaction, so a process killed in the middle of a
write leaves the file as it was before that write: nothing committed is lost and no half batch is seen.
Each call opens its own short-lived connection, which makes one :class:`Store` safe to share between
threads (the web app's request handlers) and processes (the app and ``evograsp evolve`` at once).

Labels: one row per (grasp, source, labeller). Clicking again replaces that labeller's value (an
upsert), so a click is stored exactly once however often a browser retries it; value 0 removes it.
When several labellers disagree, :meth:`Store.resolved_labels` takes the majority of their votes and a
tie counts as unlabelled (0), which HPO ignores.

Hands: a store holds one hand's grasps (:attr:`Store.hand`, that of its batches; schema v2 records it per
batch, and the batches of an older file are the ShadowHand's). A pose is 9 + that hand's joints numbers;
a batch of another hand is refused (:meth:`Store.check_hand`): its labels would train another model.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from evograsp.errors import InputError
from evograsp.hand.registry import DEFAULT_HAND, HandDescription, get_hand
from evograsp.jsonio import dumps
from evograsp.store import schema

SOURCES = ("human", "sim", "rule")
BATCH_STATUSES = ("open", "closed", "used")
MAX_LABELLER = 64


class StoreError(InputError):
    """The store file or a request to it is invalid."""


class UnknownGraspError(StoreError):
    """A grasp (or batch) id that the store does not hold."""


class BatchClosedError(StoreError):
    """The batch has been taken for a round: it takes no more labels."""


class NewerSchemaError(StoreError):
    """The file was written by a newer evograsp."""


@dataclass(frozen=True)
class ObjectInfo:
    id: int
    name: str
    mesh_path: str
    scale: float
    key: str


@dataclass(frozen=True)
class BatchInfo:
    id: int
    object_id: int
    num: int
    steps: int
    timesteps: list[int]
    seed: int
    guided: bool
    model_path: str
    model_sha256: str
    adapter_round: int
    adapter_path: str | None
    run_dir: str | None
    status: str
    created: float
    #: the hand whose grasps the batch holds (a registry name)
    hand: str = DEFAULT_HAND

    @property
    def pose_dim(self) -> int:
        """Numbers a pose of this batch: translation 3 + rot6d 6 + its hand's joints."""
        return pose_dim(self.hand)

    @property
    def round(self) -> int:
        """The round this batch feeds: sampled by round ``adapter_round``'s adapter, it trains the next."""
        return self.adapter_round + 1


@dataclass(frozen=True)
class StoredBatch:
    """A batch as the store holds it: ``poses`` (N, D), ``trajectory`` (K+1, N, D), ``noises`` (K, N, D)
    with D its hand's pose length (``info.pose_dim``; the ShadowHand's 33), the resolved ``labels`` (N,)
    in {+1, −1, 0}, and the sim verdicts ``sim_suc6`` (N,) bool and ``sim_pen_mm`` (N,) — None unless
    every grasp has one."""

    info: BatchInfo
    poses: torch.Tensor
    trajectory: torch.Tensor
    noises: torch.Tensor
    labels: torch.Tensor
    sim_suc6: torch.Tensor | None
    sim_pen_mm: torch.Tensor | None


@dataclass(frozen=True)
class GraspInfo:
    id: int
    idx: int
    sim_suc6: bool | None
    sim_pen_mm: float | None


@dataclass(frozen=True)
class LabelRow:
    grasp_id: int
    batch_id: int
    idx: int
    value: int
    source: str
    labeller: str
    created: float
    updated: float


def _f32(x: torch.Tensor) -> bytes:
    return np.ascontiguousarray(x.detach().cpu().numpy(), dtype="<f4").tobytes()


def _from_f32(blob: bytes, shape: tuple[int, ...], what: str) -> torch.Tensor:
    a = np.frombuffer(blob, dtype="<f4")
    if a.size != int(np.prod(shape)):
        raise StoreError(f"store holds a corrupt {what}: {a.size} values for shape {shape}")
    return torch.from_numpy(a.reshape(shape).copy())


def pose_dim(hand: str) -> int:
    """The pose length of the hand a store names; a name this evograsp does not know is a :class:`StoreError`."""
    try:
        return get_hand(hand).pose_dim
    except InputError:
        raise StoreError(f"the store holds grasps of a hand this evograsp does not know: {hand!r}") from None


def check_labeller(labeller: object) -> str:
    if not isinstance(labeller, str) or not labeller.strip():
        raise StoreError("labeller must be a non-empty name")
    labeller = labeller.strip()
    if len(labeller) > MAX_LABELLER or not labeller.isprintable():
        raise StoreError(f"labeller must be at most {MAX_LABELLER} printable characters")
    return labeller


class Store:
    """A labelling store file; created (and migrated to the latest schema) on first open."""

    def __init__(self, path: str | Path, create: bool = True, timeout: float = 30.0):
        self.path = Path(path)
        self.timeout = timeout
        if not self.path.exists():
            if not create:
                raise StoreError(f"no labelling store at {self.path}")
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise StoreError(f"cannot create the labelling store {self.path}: {e.strerror}") from None
        elif not self.path.is_file():
            raise StoreError(f"{self.path} is not a file")
        self._migrate()

    # ---- connections ----------------------------------------------------------------------------
    def _connect(self) -> sqlite3.Connection:
        con = sqlite3.connect(self.path, timeout=self.timeout, isolation_level=None)
        try:
            con.execute("PRAGMA foreign_keys = ON")
            con.execute(f"PRAGMA busy_timeout = {int(self.timeout * 1000)}")
            # FULL: a commit survives an OS crash too, not only a killed process
            con.execute("PRAGMA synchronous = FULL")
        except sqlite3.DatabaseError as e:
            con.close()
            raise StoreError(f"{self.path} is not an evograsp labelling store ({e})") from None
        return con

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """A write transaction: committed when the block ends, rolled back when it raises."""
        con = self._connect()
        try:
            con.execute("BEGIN IMMEDIATE")
            try:
                yield con
            except BaseException:
                con.execute("ROLLBACK")
                raise
            con.execute("COMMIT")
        finally:
            con.close()

    @contextlib.contextmanager
    def reading(self) -> Iterator[sqlite3.Connection]:
        """A read transaction: one consistent snapshot for all its queries."""
        con = self._connect()
        try:
            con.execute("BEGIN")
            yield con
            con.execute("COMMIT")
        finally:
            con.close()

    def _migrate(self) -> None:
        latest = schema.latest_version()
        try:
            con = self._connect()
            try:
                # WAL rewrites the file's header: switched on only once the file is known to be ours
                checked = False
                while True:
                    con.execute("BEGIN IMMEDIATE")
                    try:
                        found = schema.read_version(con)
                        if found is None and schema.user_tables(con):
                            raise StoreError(f"{self.path} is an SQLite file but not an evograsp labelling store")
                        app, version = found if found else (schema.APPLICATION, 0)
                        if app != schema.APPLICATION:
                            raise StoreError(f"{self.path} belongs to '{app}', not to evograsp")
                        if version > latest:
                            raise NewerSchemaError(
                                f"{self.path} has store schema v{version}, newer than this evograsp reads "
                                f"(up to v{latest}): upgrade evograsp to open it"
                            )
                        if not checked:
                            con.execute("COMMIT")
                        elif version == latest:
                            con.execute("COMMIT")
                            return
                        else:
                            schema.apply_migration(con, version + 1)
                            con.execute("COMMIT")
                    except BaseException:
                        con.execute("ROLLBACK")
                        raise
                    if not checked:
                        con.execute("PRAGMA journal_mode = WAL")
                        checked = True
            finally:
                con.close()
        except sqlite3.DatabaseError as e:
            if "not a database" in str(e):
                raise StoreError(f"{self.path} is not an evograsp labelling store ({e})") from None
            raise StoreError(f"cannot open the labelling store {self.path}: {e}") from None

    # ---- objects --------------------------------------------------------------------------------
    def add_object(self, obj) -> int:
        """The id of a :class:`~evograsp.objects.GraspObject` (added once, found again by its content key)."""
        if not obj.source:
            raise StoreError(f"object '{obj.name}' has no mesh file: the store records objects by their mesh path")
        mesh_path = str(Path(obj.source).resolve())
        with self.transaction() as con:
            con.execute(
                "INSERT INTO objects (name, mesh_path, scale, key, created) VALUES (?, ?, ?, ?, ?)"
                " ON CONFLICT(key) DO UPDATE SET mesh_path = excluded.mesh_path",
                (obj.name, mesh_path, float(obj.scale), obj.key, time.time()),
            )
            return int(con.execute("SELECT id FROM objects WHERE key = ?", (obj.key,)).fetchone()[0])

    def object(self, object_id: int) -> ObjectInfo:
        with self.reading() as con:
            row = con.execute(
                "SELECT id, name, mesh_path, scale, key FROM objects WHERE id = ?", (object_id,)
            ).fetchone()
        if row is None:
            raise UnknownGraspError(f"no object {object_id} in {self.path}")
        return ObjectInfo(int(row[0]), row[1], row[2], float(row[3]), row[4])

    def load_object(self, object_id: int):
        """The :class:`~evograsp.objects.GraspObject` of a stored object, checked against its content key."""
        from evograsp.objects import load_object

        info = self.object(object_id)
        if not Path(info.mesh_path).is_file():
            raise StoreError(f"the mesh of object '{info.name}' is gone: {info.mesh_path}")
        obj = load_object(info.mesh_path, info.scale, name=info.name)
        if obj.key != info.key:
            raise StoreError(f"the mesh {info.mesh_path} changed since its grasps were stored")
        return obj

    # ---- batches and grasps ---------------------------------------------------------------------
    def add_batch(
        self,
        object_id: int,
        res,
        *,
        model_path: str | Path,
        model_sha256: str,
        adapter_round: int,
        seed: int,
        adapter_path: str | Path | None = None,
        run_dir: str | Path | None = None,
        hand: str | HandDescription | None = None,
    ) -> int:
        """Store one object's sampled batch (a :class:`~evograsp.sampling.SampleResult`) with its
        trajectories; returns the batch id. All grasps are written in one transaction.

        ``hand``: whose grasps they are (default: the sample's ``hand``, else the default hand); the poses
        must be its length, and a store holding another hand's batches refuses it (:meth:`check_hand`)."""
        given = getattr(res, "hand", None)  # a SampleResult says whose grasps it holds
        try:
            desc = get_hand(hand if hand is not None else given or DEFAULT_HAND)
            own = None if given is None else get_hand(given)
        except InputError as e:
            raise StoreError(str(e)) from None
        if own is not None and own.name != desc.name:
            raise StoreError(f"a sample of {own.name} grasps cannot be stored as {desc.name} grasps")
        dim = desc.pose_dim
        poses, traj, noises = res.poses, res.trajectory, res.noises
        n, k = poses.shape[0], len(res.timesteps)
        if n == 0 or poses.shape != (n, dim):
            raise StoreError(f"a batch of {desc.name} grasps needs poses of shape (N, {dim}), got {tuple(poses.shape)}")
        if traj.shape != (k + 1, n, dim) or noises.shape != (k, n, dim):
            raise StoreError(
                f"trajectory {tuple(traj.shape)} / noises {tuple(noises.shape)} do not match "
                f"{k} timesteps and {n} grasps"
            )
        if len(torch.unique(res.obj_index)) != 1:
            raise StoreError("a stored batch holds the grasps of one object")
        for name, t in (("poses", poses), ("trajectory", traj), ("noises", noises)):
            if not torch.isfinite(t).all():
                raise StoreError(f"refusing a batch with non-finite {name}")
        with self.transaction() as con:
            self._check_hand(con, desc)
            cur = con.execute(
                "INSERT INTO batches (object_id, num, steps, timesteps, seed, guided, model_path, model_sha256,"
                " adapter_round, adapter_path, run_dir, created, hand) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    object_id,
                    n,
                    k,
                    json.dumps([int(t) for t in res.timesteps]),
                    int(seed),
                    int(bool(res.guided)),
                    str(model_path),
                    model_sha256,
                    int(adapter_round),
                    None if adapter_path is None else str(adapter_path),
                    None if run_dir is None else str(run_dir),
                    time.time(),
                    desc.name,
                ),
            )
            batch_id = int(cur.lastrowid)
            con.executemany(
                "INSERT INTO grasps (batch_id, idx, pose, trajectory, noises) VALUES (?, ?, ?, ?, ?)",
                _grasp_rows(batch_id, poses, traj, noises),
            )
        return batch_id

    # ---- the store's hand -----------------------------------------------------------------------
    @staticmethod
    def _hand_of(con: sqlite3.Connection) -> str | None:
        row = con.execute("SELECT hand FROM batches ORDER BY id LIMIT 1").fetchone()
        return None if row is None else row[0]

    @property
    def hand(self) -> str | None:
        """The hand whose grasps this store holds (that of its batches); None while it holds none."""
        with self.reading() as con:
            return self._hand_of(con)

    def _check_hand(self, con: sqlite3.Connection, desc: HandDescription) -> None:
        held = self._hand_of(con)
        if held is not None and held != desc.name:
            raise StoreError(
                f"{self.path} holds {held} grasps, not {desc.name} ones: label another hand's grasps in a store "
                "of its own (another --store)"
            )

    def check_hand(self, hand: str | HandDescription) -> None:
        """Refuse (one line) ``hand`` when this store holds another hand's batches."""
        try:
            desc = get_hand(hand)
        except InputError as e:
            raise StoreError(str(e)) from None
        with self.reading() as con:
            self._check_hand(con, desc)

    def set_verdicts(self, batch_id: int, suc6, pen_mm) -> None:
        """Simulator verdicts of a batch's grasps (in index order): Suc.6 (N,) bool and Pen. (N,) mm."""
        suc6 = np.asarray(suc6, dtype=bool).reshape(-1)
        pen = np.asarray(pen_mm, dtype=np.float64).reshape(-1)
        with self.transaction() as con:
            n = self._batch_row(con, batch_id)["num"]
            if suc6.shape != (n,) or pen.shape != (n,):
                raise StoreError(
                    f"batch {batch_id} has {n} grasps: got {suc6.size} verdicts and {pen.size} penetrations"
                )
            con.executemany(
                "UPDATE grasps SET sim_suc6 = ?, sim_pen_mm = ? WHERE batch_id = ? AND idx = ?",
                [(int(s), float(p), batch_id, i) for i, (s, p) in enumerate(zip(suc6, pen))],
            )

    _BATCH_COLUMNS = (
        "id, object_id, num, steps, timesteps, seed, guided, model_path, model_sha256, adapter_round,"
        " adapter_path, run_dir, status, created, hand"
    )

    @staticmethod
    def _batch_info(row) -> BatchInfo:
        return BatchInfo(
            int(row[0]),
            int(row[1]),
            int(row[2]),
            int(row[3]),
            json.loads(row[4]),
            int(row[5]),
            bool(row[6]),
            row[7],
            row[8],
            int(row[9]),
            row[10],
            row[11],
            row[12],
            float(row[13]),
            row[14],
        )

    def _batch_row(self, con: sqlite3.Connection, batch_id: int) -> dict:
        row = con.execute("SELECT id, num, status, hand FROM batches WHERE id = ?", (batch_id,)).fetchone()
        if row is None:
            raise UnknownGraspError(f"no batch {batch_id} in the store")
        return {"id": row[0], "num": row[1], "status": row[2], "hand": row[3]}

    def batch(self, batch_id: int) -> BatchInfo:
        with self.reading() as con:
            row = con.execute(f"SELECT {self._BATCH_COLUMNS} FROM batches WHERE id = ?", (batch_id,)).fetchone()
        if row is None:
            raise UnknownGraspError(f"no batch {batch_id} in the store")
        return self._batch_info(row)

    def batches(self, object_id: int | None = None, status: str | None = None) -> list[BatchInfo]:
        """Batches in the order they were stored, optionally of one object and/or one status."""
        where, args = [], []
        if object_id is not None:
            where.append("object_id = ?")
            args.append(object_id)
        if status is not None:
            if status not in BATCH_STATUSES:
                raise StoreError(f"batch status must be one of {BATCH_STATUSES}")
            where.append("status = ?")
            args.append(status)
        sql = f"SELECT {self._BATCH_COLUMNS} FROM batches" + (" WHERE " + " AND ".join(where) if where else "")
        with self.reading() as con:
            return [self._batch_info(r) for r in con.execute(sql + " ORDER BY id", args)]

    def grasps(self, batch_id: int) -> list[GraspInfo]:
        with self.reading() as con:
            self._batch_row(con, batch_id)
            rows = con.execute(
                "SELECT id, idx, sim_suc6, sim_pen_mm FROM grasps WHERE batch_id = ? ORDER BY idx", (batch_id,)
            ).fetchall()
        return [GraspInfo(int(r[0]), int(r[1]), None if r[2] is None else bool(r[2]), r[3]) for r in rows]

    def poses(self, batch_id: int) -> torch.Tensor:
        """(N, D) canonical poses of a batch in index order (D: its hand's pose length)."""
        with self.reading() as con:
            dim = pose_dim(self._batch_row(con, batch_id)["hand"])
            rows = con.execute("SELECT pose FROM grasps WHERE batch_id = ? ORDER BY idx", (batch_id,)).fetchall()
        return torch.stack([_from_f32(r[0], (dim,), "pose") for r in rows])

    # ---- labels ---------------------------------------------------------------------------------
    def set_label(
        self, grasp_id: int, value: int, labeller: str, source: str = "human", batch_id: int | None = None
    ) -> None:
        """Record ``labeller``'s +1 (preferred) / −1 (not preferred) for a grasp, replacing their earlier
        value; 0 removes it. With ``batch_id``, the grasp must belong to that batch."""
        if isinstance(value, bool) or not isinstance(value, int) or value not in (1, -1, 0):
            raise StoreError("a label is +1 (preferred), -1 (not preferred) or 0 (clear)")
        if source not in SOURCES:
            raise StoreError(f"label source must be one of {', '.join(SOURCES)}")
        labeller = check_labeller(labeller)
        if isinstance(grasp_id, bool) or not isinstance(grasp_id, int):
            raise StoreError("grasp must be an integer id")
        with self.transaction() as con:
            row = con.execute(
                "SELECT g.batch_id, b.status FROM grasps g JOIN batches b ON b.id = g.batch_id WHERE g.id = ?",
                (grasp_id,),
            ).fetchone()
            if row is None:
                raise UnknownGraspError(f"no grasp {grasp_id} in the store")
            if batch_id is not None and row[0] != batch_id:
                raise UnknownGraspError(f"grasp {grasp_id} is not in batch {batch_id}")
            if row[1] != "open":
                raise BatchClosedError(f"batch {row[0]} was taken for a round: it takes no more labels")
            if value == 0:
                con.execute(
                    "DELETE FROM labels WHERE grasp_id = ? AND source = ? AND labeller = ?",
                    (grasp_id, source, labeller),
                )
            else:
                now = time.time()
                con.execute(
                    "INSERT INTO labels (grasp_id, value, source, labeller, created, updated) VALUES (?, ?, ?, ?, ?, ?)"
                    " ON CONFLICT(grasp_id, source, labeller) DO UPDATE SET value = excluded.value,"
                    " updated = excluded.updated",
                    (grasp_id, value, source, labeller, now, now),
                )

    def labels(self, batch_id: int | None = None) -> list[LabelRow]:
        sql = (
            "SELECT l.grasp_id, g.batch_id, g.idx, l.value, l.source, l.labeller, l.created, l.updated"
            " FROM labels l JOIN grasps g ON g.id = l.grasp_id"
        )
        args: tuple = ()
        if batch_id is not None:
            sql += " WHERE g.batch_id = ?"
            args = (batch_id,)
        with self.reading() as con:
            return [LabelRow(*r) for r in con.execute(sql + " ORDER BY l.id", args)]

    def resolved_labels(self, batch_id: int, sources: tuple[str, ...] = ("human",)) -> torch.Tensor:
        """(N,) int64 in {+1, −1, 0} in index order: the sign of the sum of the labellers' votes."""
        marks = ",".join("?" * len(sources))
        with self.reading() as con:
            n = self._batch_row(con, batch_id)["num"]
            rows = con.execute(
                f"SELECT g.idx, SUM(l.value) FROM labels l JOIN grasps g ON g.id = l.grasp_id"
                f" WHERE g.batch_id = ? AND l.source IN ({marks}) GROUP BY g.idx",
                (batch_id, *sources),
            ).fetchall()
        out = torch.zeros(n, dtype=torch.long)
        for idx, total in rows:
            out[idx] = (total > 0) - (total < 0)
        return out

    # ---- rounds ---------------------------------------------------------------------------------
    def close_batch(self, batch_id: int, run_dir: str | Path) -> None:
        """open → closed: the run folder ``run_dir`` is learning a round from the batch, which takes no
        more labels."""
        with self.transaction() as con:
            status = self._batch_row(con, batch_id)["status"]
            if status != "open":
                raise BatchClosedError(f"batch {batch_id} is {status}, not open")
            con.execute("UPDATE batches SET status = 'closed', closed_by = ? WHERE id = ?", (str(run_dir), batch_id))

    def reopen_batch(self, batch_id: int) -> None:
        """closed → open, after a round that did not finish."""
        with self.transaction() as con:
            con.execute(
                "UPDATE batches SET status = 'open', closed_by = NULL WHERE id = ? AND status = 'closed'", (batch_id,)
            )

    def closed_by(self, run_dir: str | Path) -> list[int]:
        """Ids of the batches that ``run_dir`` closed and has not recorded a round for."""
        with self.reading() as con:
            rows = con.execute(
                "SELECT id FROM batches WHERE status = 'closed' AND closed_by = ? ORDER BY id", (str(run_dir),)
            ).fetchall()
        return [int(r[0]) for r in rows]

    def record_round(
        self, batch_id: int, round: int, run_dir: str | Path, adapter_path: str | Path, record: dict
    ) -> None:
        """The round learnt from a closed batch; marks the batch used."""
        with self.transaction() as con:
            status = self._batch_row(con, batch_id)["status"]
            if status != "closed":
                raise BatchClosedError(f"batch {batch_id} is {status}: close it before recording its round")
            con.execute(
                "INSERT INTO rounds (batch_id, run_dir, round, adapter_path, record, created)"
                " VALUES (?, ?, ?, ?, ?, ?)",
                (batch_id, str(run_dir), int(round), str(adapter_path), dumps(record), time.time()),
            )
            con.execute("UPDATE batches SET status = 'used' WHERE id = ?", (batch_id,))

    def rounds(self, run_dir: str | Path | None = None) -> list[dict]:
        sql = "SELECT batch_id, run_dir, round, adapter_path, record, created FROM rounds"
        args: tuple = ()
        if run_dir is not None:
            sql += " WHERE run_dir = ?"
            args = (str(run_dir),)
        with self.reading() as con:
            rows = con.execute(sql + " ORDER BY id", args).fetchall()
        return [
            {
                "batch_id": r[0],
                "run_dir": r[1],
                "round": r[2],
                "adapter_path": r[3],
                "record": json.loads(r[4]),
                "created": r[5],
            }
            for r in rows
        ]

    # ---- a batch as stored -----------------------------------------------------------------------
    def stored_batch(self, batch_id: int, sources: tuple[str, ...] = ("human",)) -> StoredBatch:
        """Everything the store holds of batch ``batch_id``: its sample, its resolved labels and, when every
        grasp has one, its sim verdicts (:func:`evograsp.evolution.human.training_batch` turns it into what
        ``Evolver.learn`` takes)."""
        info = self.batch(batch_id)
        n, k, dim = info.num, info.steps, info.pose_dim
        with self.reading() as con:
            rows = con.execute(
                "SELECT idx, pose, trajectory, noises, sim_suc6, sim_pen_mm FROM grasps"
                " WHERE batch_id = ? ORDER BY idx",
                (batch_id,),
            ).fetchall()
        if [r[0] for r in rows] != list(range(n)):
            raise StoreError(f"batch {batch_id} is incomplete in the store ({len(rows)} of {n} grasps)")
        judged = all(r[4] is not None for r in rows)
        return StoredBatch(
            info,
            torch.stack([_from_f32(r[1], (dim,), "pose") for r in rows]),
            torch.stack([_from_f32(r[2], (k + 1, dim), "trajectory") for r in rows], 1),
            torch.stack([_from_f32(r[3], (k, dim), "noise") for r in rows], 1),
            self.resolved_labels(batch_id, sources),
            torch.tensor([bool(r[4]) for r in rows]) if judged else None,
            torch.tensor([float(r[5]) for r in rows]) if judged else None,
        )

    # ---- health ---------------------------------------------------------------------------------
    def counts(self) -> dict[str, int]:
        with self.reading() as con:
            return {
                t: int(con.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0])
                for t in ("objects", "batches", "grasps", "labels", "rounds")
            }

    def integrity_check(self) -> str:
        """SQLite's ``PRAGMA integrity_check`` plus the foreign-key check: 'ok' when both pass."""
        with self.reading() as con:
            result = ", ".join(r[0] for r in con.execute("PRAGMA integrity_check"))
            bad = con.execute("PRAGMA foreign_key_check").fetchall()
        return result if not bad else f"{result}; {len(bad)} broken foreign keys"


def _grasp_rows(batch_id: int, poses: torch.Tensor, traj: torch.Tensor, noises: torch.Tensor):
    for i in range(poses.shape[0]):
        yield batch_id, i, _f32(poses[i]), _f32(traj[:, i]), _f32(noises[:, i])
