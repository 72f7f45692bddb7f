"""The labelling store: round trips, label semantics, schema versions, errors, killed writers, HPO glue."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from evograsp.evolution.human import training_batch
from evograsp.sampling import SampleResult
from evograsp.store import BatchClosedError, NewerSchemaError, Store, StoreError, UnknownGraspError, schema

K = 3  # sampling steps of the synthetic batches


def fake_object(key: str = "k0", source: str = "/nonexistent/box.stl"):
    """What Store.add_object reads of a GraspObject."""
    return SimpleNamespace(name="box", source=source, scale=1.0, key=key)


def sample(n: int = 5, seed: int = 0) -> SampleResult:
    g = torch.Generator().manual_seed(seed)
    traj = torch.randn(K + 1, n, 33, generator=g)
    return SampleResult(
        traj[-1] * 0.1,
        torch.zeros(n, dtype=torch.long),
        traj,
        torch.randn(K, n, 33, generator=g),
        [99, 66, 33],
        0.1,
        True,
    )


def add_batch(store: Store, oid: int, n: int = 5, seed: int = 0) -> int:
    return store.add_batch(oid, sample(n, seed), model_path="/m", model_sha256="abc", adapter_round=0, seed=seed)


@pytest.fixture
def store(tmp_path) -> Store:
    return Store(tmp_path / "labels.sqlite")


def test_batch_round_trip_is_exact_and_feeds_hpo(store):
    oid = store.add_object(fake_object())
    assert store.add_object(fake_object()) == oid  # found again by its content key
    res = sample(6)
    bid = store.add_batch(oid, res, model_path="/m", model_sha256="abc", adapter_round=2, seed=7, run_dir="/r")
    info = store.batch(bid)
    assert (info.num, info.steps, info.timesteps, info.seed, info.guided, info.round, info.status) == (
        6,
        K,
        [99, 66, 33],
        7,
        True,
        3,
        "open",
    )
    store.set_label(store.grasps(bid)[1].id, 1, "ann")
    store.set_label(store.grasps(bid)[4].id, -1, "ann")
    got, labels = training_batch(store, bid, object_index=2)
    assert torch.equal(got.poses, res.poses) and torch.equal(got.trajectory, res.trajectory)
    assert torch.equal(got.noises, res.noises) and got.timesteps == res.timesteps and got.guided
    assert torch.equal(got.obj_index, torch.full((6,), 2))
    assert labels.labels.tolist() == [0, 1, 0, 0, -1, 0] and labels.success is None
    store.set_verdicts(bid, [True, False, True, False, False, True], [0.5, 1, 2, 3, 4, 5])
    _, labels = training_batch(store, bid)
    assert labels.success.tolist() == [True, False, True, False, False, True] and labels.info["pen_mm"][1] == 1.0
    assert store.grasps(bid)[0].sim_suc6 is True


def test_a_click_is_one_row_per_labeller_and_disagreement_is_a_tie(store):
    oid = store.add_object(fake_object())
    bid = add_batch(store, oid, n=3)
    g = [x.id for x in store.grasps(bid)]
    for _ in range(3):  # retried clicks
        store.set_label(g[0], 1, "ann")
    store.set_label(g[0], -1, "ann")  # a change of mind replaces
    store.set_label(g[0], 1, "bob")
    store.set_label(g[1], 1, "ann")
    store.set_label(g[1], 1, "bob")
    store.set_label(g[1], -1, "cid")
    store.set_label(g[2], 1, "ann")
    store.set_label(g[2], 0, "ann")  # cleared
    store.set_label(g[2], -1, "sim", source="sim")  # other sources do not count as human votes
    rows = {(r.grasp_id, r.labeller, r.source): r.value for r in store.labels(bid)}
    assert rows == {
        (g[0], "ann", "human"): -1,
        (g[0], "bob", "human"): 1,
        (g[1], "ann", "human"): 1,
        (g[1], "bob", "human"): 1,
        (g[1], "cid", "human"): -1,
        (g[2], "sim", "sim"): -1,
    }
    assert store.resolved_labels(bid).tolist() == [0, 1, 0]  # tie → unlabelled; majority wins
    assert store.resolved_labels(bid, ("sim",)).tolist() == [0, 0, -1]


def test_bad_requests_are_refused_with_clear_errors_and_change_nothing(store):
    oid = store.add_object(fake_object())
    b1, b2 = add_batch(store, oid), add_batch(store, oid, seed=1)
    g1, g2 = store.grasps(b1)[0].id, store.grasps(b2)[0].id
    before = store.counts()
    with pytest.raises(UnknownGraspError, match="no grasp 9999"):
        store.set_label(9999, 1, "ann")
    with pytest.raises(UnknownGraspError, match="not in batch"):
        store.set_label(g2, 1, "ann", batch_id=b1)
    for bad in (2, True, "1", 0.5, None):
        with pytest.raises(StoreError, match="a label is"):
            store.set_label(g1, bad, "ann")
    for bad in ("", "   ", "x" * 65, "a\nb", 3):
        with pytest.raises(StoreError, match="labeller"):
            store.set_label(g1, 1, bad)
    with pytest.raises(StoreError, match="source"):
        store.set_label(g1, 1, "ann", source="robot")
    bad = sample()
    bad.trajectory[1, 2, 3] = float("nan")
    with pytest.raises(StoreError, match="non-finite"):
        store.add_batch(oid, bad, model_path="/m", model_sha256="abc", adapter_round=0, seed=0)
    with pytest.raises(StoreError, match="timesteps"):
        store.add_batch(
            oid,
            SampleResult(bad.poses, bad.obj_index, bad.trajectory[:2], bad.noises, [1, 2, 3], 0, True),
            model_path="/m",
            model_sha256="abc",
            adapter_round=0,
            seed=0,
        )
    with pytest.raises(StoreError, match="3 verdicts"):
        store.set_verdicts(b1, [True] * 3, [0.0] * 3)
    store.close_batch(b1, "/run")
    with pytest.raises(BatchClosedError, match="no more labels"):
        store.set_label(g1, 1, "ann")
    with pytest.raises(BatchClosedError, match="not open"):
        store.close_batch(b1, "/run")
    assert store.counts() == before and store.integrity_check() == "ok"


def test_newer_schema_foreign_files_and_garbage_are_refused(tmp_path):
    path = tmp_path / "s.sqlite"
    Store(path)
    con = sqlite3.connect(path)
    con.execute("UPDATE schema_version SET version = ?", (schema.latest_version() + 1,))
    con.commit()
    con.close()
    with pytest.raises(NewerSchemaError, match=r"newer than this evograsp reads.*upgrade evograsp"):
        Store(path)
    assert (
        sqlite3.connect(path).execute("SELECT version FROM schema_version").fetchone()[0] == schema.latest_version() + 1
    )

    other = tmp_path / "other.sqlite"
    sqlite3.connect(other).execute("CREATE TABLE t (x)").connection.commit()
    with pytest.raises(StoreError, match="not an evograsp labelling store"):
        Store(other)
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is not a database at all, just some bytes" * 100)
    with pytest.raises(StoreError, match="not an evograsp labelling store"):
        Store(junk)
    with pytest.raises(StoreError, match="no labelling store"):
        Store(tmp_path / "missing.sqlite", create=False)
    from evograsp.cli import main

    assert main(["evolve", "--out", str(tmp_path / "run"), "--mesh", str(junk), "--preference", "human"]) == 2


def test_migrations_upgrade_old_files_and_a_failed_one_leaves_the_file_as_it_was(tmp_path, monkeypatch):
    path = tmp_path / "s.sqlite"
    s = Store(path)
    s.add_object(fake_object())
    real, latest = schema.MIGRATIONS, schema.latest_version()
    monkeypatch.setattr(
        schema,
        "MIGRATIONS",
        [*real, ("ALTER TABLE objects ADD COLUMN note TEXT", "SELECT no_such_function()")],
    )
    with pytest.raises(StoreError):
        Store(path)
    con = sqlite3.connect(path)
    assert con.execute("SELECT version FROM schema_version").fetchone()[0] == latest
    assert "note" not in [r[1] for r in con.execute("PRAGMA table_info(objects)")]
    con.close()
    monkeypatch.setattr(schema, "MIGRATIONS", [*real, ("ALTER TABLE objects ADD COLUMN note TEXT",)])
    s = Store(path)
    con = sqlite3.connect(path)
    assert con.execute("SELECT version FROM schema_version").fetchone()[0] == latest + 1
    assert "note" in [r[1] for r in con.execute("PRAGMA table_info(objects)")]
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert s.counts()["objects"] == 1


WRITER = textwrap.dedent(
    """
    import sys, time, torch
    from types import SimpleNamespace
    from evograsp.store import Store, db

    path, oid = sys.argv[1], int(sys.argv[2])
    store = Store(path)
    def batch(n=64):
        traj = torch.randn(5, n, 33)
        res = SimpleNamespace(poses=traj[-1], obj_index=torch.zeros(n, dtype=torch.long), trajectory=traj,
                              noises=torch.randn(4, n, 33), timesteps=[4, 3, 2, 1], guided=True)
        return store.add_batch(oid, res, model_path="/m", model_sha256="abc", adapter_round=0, seed=0)
    print("batch", batch(), flush=True)
    grasps = [g.id for g in store.grasps(1)]
    for i in range(40):
        store.set_label(grasps[i], 1 if i % 2 else -1, f"l{i % 3}")
        print("label", i, flush=True)
        if i % 10 == 9:
            print("batch", batch(), flush=True)
    rows = db._grasp_rows
    def slow(*args):  # the next batch's writer stops half-way through its transaction
        for i, row in enumerate(rows(*args)):
            if i == 32:
                print("mid", flush=True)
                time.sleep(120)
            yield row
    db._grasp_rows = slow
    batch()
    """
)


def test_a_writer_killed_mid_write_loses_nothing_committed_and_leaves_no_half_rows(tmp_path):
    path = tmp_path / "s.sqlite"
    oid = Store(path).add_object(fake_object())
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    proc = subprocess.Popen([sys.executable, str(script), str(path), str(oid)], stdout=subprocess.PIPE, text=True)
    batches, labels = [], 0
    try:
        for line in proc.stdout:
            word, *value = line.split()
            if word == "batch":
                batches.append(int(value[0]))
            labels += word == "label"
            if word == "mid":
                os.kill(proc.pid, signal.SIGKILL)
                break
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL and len(batches) == 5 and labels == 40
    assert (tmp_path / "s.sqlite-wal").exists()  # the kill left the WAL behind, with an open transaction's pages
    store = Store(path)
    assert store.integrity_check() == "ok"
    assert [b.id for b in store.batches()] == batches  # all committed batches, not the half-written one
    assert store.counts() == {"objects": 1, "batches": 5, "grasps": 5 * 64, "labels": 40, "rounds": 0}
    assert all(len(store.grasps(b)) == 64 for b in batches)


# ---- HPO glue -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from evograsp.objects import load_object
    from tiny import tiny_model, write_meshes

    d = tmp_path_factory.mktemp("hpo")
    tiny_model("consistency").save_pretrained(d / "model")
    mesh = write_meshes(d / "meshes")[0]
    return SimpleNamespace(dir=d, model=d / "model", mesh=mesh, obj=load_object(mesh))


def _labelled_batch(store: Store, run, evolver, run_dir) -> int:
    from evograsp.evolution.lora import weights_digest

    oid = store.add_object(run.obj)
    res = evolver.propose(evolver.next_round)
    bid = store.add_batch(
        oid, res, model_path=run.model, model_sha256=weights_digest(run.model), adapter_round=0, seed=0, run_dir=run_dir
    )
    for k, g in enumerate(store.grasps(bid)):
        store.set_label(g.id, 1 if k % 2 else -1, "ann")
    return bid


def test_learn_batch_records_a_round_and_recover_settles_a_crash(tiny_run, tmp_path):
    from evograsp.evolution import EvolveConfig, Evolver
    from evograsp.evolution.human import StoredPreference, learn_batch, recover

    store = Store(tmp_path / "s.sqlite")
    run_dir = (tmp_path / "run").resolve()
    ev = Evolver(tiny_run.model, [tiny_run.obj], None, EvolveConfig(steps=2, num=4), run_dir)
    empty = store.add_batch(
        store.add_object(tiny_run.obj),
        ev.propose(1),
        model_path=tiny_run.model,
        model_sha256="x",
        adapter_round=0,
        seed=0,
    )
    with pytest.raises(StoreError, match="no preferred"):
        learn_batch(store, ev, empty)
    assert store.batch(empty).status == "open"  # reopened after the failed round

    bid = _labelled_batch(store, tiny_run, ev, run_dir)
    assert [b.id for b, _ in StoredPreference(store.path).pending([tiny_run.obj], tiny_run.model)] == [bid]
    rec = learn_batch(store, ev, bid)
    assert rec["round"] == 1 and rec["store_batch"] == bid and (rec["preferred"], rec["not_preferred"]) == (2, 2)
    assert store.batch(bid).status == "used" and ev.next_round == 2
    (r,) = store.rounds(run_dir)
    assert r["round"] == 1 and Path(r["adapter_path"]).is_dir() and r["adapter_path"].endswith("round_001/adapter")

    # a crash after the evolver saved round 2 but before the store recorded it
    bid2 = _labelled_batch(store, tiny_run, ev, run_dir)
    store.close_batch(bid2, run_dir)
    res, labels = training_batch(store, bid2)
    ev.learn(2, res, labels, {"store_batch": bid2})
    bid3 = _labelled_batch(store, tiny_run, ev, run_dir)
    store.close_batch(bid3, run_dir)  # … and one closed whose round never ran
    recover(store, run_dir)
    assert [x["round"] for x in store.rounds(run_dir)] == [1, 2]
    assert store.batch(bid2).status == "used" and store.batch(bid3).status == "open"


@pytest.mark.slow
def test_evolve_preference_human_learns_the_stores_labelled_batches(tiny_run, tmp_path):
    from evograsp.cli import main
    from evograsp.evolution import EvolveConfig, Evolver

    db = tmp_path / "s.sqlite"
    store = Store(db)
    app_run = tmp_path / "app_run"
    ev = Evolver(tiny_run.model, [tiny_run.obj], None, EvolveConfig(steps=2, num=4), app_run)
    b1 = _labelled_batch(store, tiny_run, ev, app_run)
    b2 = _labelled_batch(store, tiny_run, ev, app_run)
    out = tmp_path / "cli_run"
    args = [
        "evolve",
        "--preference",
        "human",
        "--store",
        str(db),
        "--mesh",
        str(tiny_run.mesh),
        "--model",
        str(tiny_run.model),
        "--out",
        str(out),
        "--steps",
        "2",
        "--no-eval",
    ]
    assert main(args) == 0
    assert [(r["batch_id"], r["round"]) for r in store.rounds(out.resolve())] == [(b1, 1), (b2, 2)]
    assert (out / "rounds" / "round_002" / "adapter").is_dir() and (out / "evolution.png").is_file()
    assert main(args) == 2  # nothing left to learn: a clear error
