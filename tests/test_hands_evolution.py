"""Evolution on every hand: a tiny LEAP model evolves end to end (sampled, judged and trained as LEAP grasps),
its batches go into the labelling store as 25-number poses, the store and the commands refuse another hand's
batches and models in one line, and the labelling app serves, labels and evolves LEAP grasps."""

from __future__ import annotations

import json
import sqlite3
import urllib.error
import urllib.request
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from evograsp.cli import main
from evograsp.errors import InputError
from evograsp.evolution import EvolveConfig, Evolver, SimPreference
from evograsp.hand import get_hand
from evograsp.models import GraspModel
from evograsp.objects import load_object
from evograsp.sampling import SampleResult
from evograsp.store import Store, StoreError, schema
from tiny import one_line_error, tiny_model, write_meshes

LEAP = get_hand("leap")
NUM = 4


def tiny_leap_model(kind: str = "consistency", seed: int = 0) -> GraspModel:
    """tests/tiny.py's tiny model, for the LEAP hand (25-number poses)."""
    return tiny_model(kind, seed, hand="leap")


@pytest.fixture(scope="module")
def leap(tmp_path_factory):
    d = tmp_path_factory.mktemp("leap")
    tiny_leap_model().save_pretrained(d / "leap")
    tiny_leap_model("teacher").save_pretrained(d / "leap_teacher")
    tiny_model("consistency").save_pretrained(d / "shadow")
    mesh = write_meshes(d / "meshes")[0]
    return SimpleNamespace(
        model=d / "leap", teacher=d / "leap_teacher", shadow=d / "shadow", mesh=mesh, obj=load_object(mesh)
    )


def shadow_sample(n: int = 3, k: int = 2) -> SampleResult:
    """A ShadowHand batch (33-number poses) as a sampler returns it."""
    traj = torch.randn(k + 1, n, 33)
    return SampleResult(traj[-1], torch.zeros(n, dtype=torch.long), traj, torch.randn(k, n, 33), [9, 5], 0.1, True)


def test_one_evolution_round_on_a_leap_model_samples_judges_and_learns_leap_grasps(leap, tmp_path, monkeypatch):
    import evograsp.sim
    from evograsp.evolution.batch import Batch
    from evograsp.jsonio import read_json, read_jsonl

    real, judged = evograsp.sim.evaluate_object, []

    def spy(obj, poses, **kw):
        judged.append((kw.get("hand"), tuple(poses.shape)))
        return real(obj, poses, **kw)

    monkeypatch.setattr(evograsp.sim, "evaluate_object", spy)
    out = tmp_path / "run"
    args = ["evolve", "--hand", "leap", "--model", str(leap.model), "--mesh", str(leap.mesh), "--out", str(out)]
    opts = ["--rounds", "1", "--num", str(NUM), "--eval-num", "2", "--steps", "2", "--project", "2"]
    assert main([*args, *opts]) == 0
    # the shake test judged LEAP grasps: the held-out ones of rounds 0 and 1, and round 1's labels
    assert judged == [("leap", (2, 25)), ("leap", (NUM, 25)), ("leap", (2, 25))]
    assert read_json(out / "evolve_config.json")["hand"] == "leap"
    log = read_jsonl(out / "evolve.jsonl")
    assert [r["round"] for r in log] == [0, 1] and all(0.0 <= r["eval_suc6"] <= 1.0 for r in log)
    assert log[1]["preferred"] + log[1]["not_preferred"] <= NUM and np.isfinite(log[1]["loss"])
    batch = Batch.load(out / "rounds" / "round_001" / "batch.safetensors")
    assert batch.trajectory.shape == (3, NUM, LEAP.pose_dim) and batch.judged.shape == (NUM, LEAP.pose_dim)


def test_the_store_keeps_leap_batches_as_25_number_poses_and_feeds_a_leap_round(leap, tmp_path):
    from evograsp.evolution.human import StoredPreference, learn_batch, training_batch
    from evograsp.evolution.lora import weights_digest

    run = (tmp_path / "run").resolve()
    ev = Evolver(leap.model, [leap.obj], None, EvolveConfig(steps=2, num=NUM), run)
    assert ev.hand == "leap" and ev.sampler.hand.name == "leap"
    res = ev.propose(1)
    store = Store(tmp_path / "s.sqlite")
    oid = store.add_object(leap.obj)
    bid = store.add_batch(
        oid, res, model_path=leap.model, model_sha256=weights_digest(leap.model), adapter_round=0, seed=0, run_dir=run
    )
    assert store.hand == "leap" and store.batch(bid).hand == "leap" and store.batch(bid).pose_dim == 25
    stored = store.stored_batch(bid)
    assert stored.poses.shape == (NUM, 25) and stored.trajectory.shape == (3, NUM, 25)
    assert stored.noises.shape == (2, NUM, 25) and torch.equal(store.poses(bid), res.poses.float())
    assert training_batch(store, bid)[0].hand == "leap"
    for k, g in enumerate(store.grasps(bid)):
        store.set_label(g.id, 1 if k % 2 else -1, "ann")
    assert [b.id for b, _ in StoredPreference(store.path).pending([leap.obj], leap.model)] == [bid]
    rec = learn_batch(store, ev, bid)
    assert rec["round"] == 1 and (rec["preferred"], rec["not_preferred"]) == (2, 2)
    assert store.batch(bid).status == "used"


def test_the_store_refuses_a_batch_of_another_hand_in_one_line(leap, tmp_path, capsys):
    from evograsp.evolution.human import StoredPreference

    store = Store(tmp_path / "s.sqlite")
    oid = store.add_object(leap.obj)
    kw = dict(model_path="/m", model_sha256="abc", adapter_round=0, seed=0)
    leap_res = shadow_sample()
    leap_res = SampleResult(
        leap_res.poses[:, :25], leap_res.obj_index, leap_res.trajectory[..., :25], leap_res.noises[..., :25],
        leap_res.timesteps, 0.1, True, hand="leap",
    )  # fmt: skip
    store.add_batch(oid, leap_res, **kw)
    before = store.counts()
    refusals = [
        (lambda: store.add_batch(oid, shadow_sample(), **kw), "holds leap grasps, not shadow ones"),
        (lambda: store.add_batch(oid, leap_res, hand="allegro", **kw), "leap grasps cannot be stored as allegro"),
        (lambda: store.add_batch(oid, shadow_sample(), hand="shadow", **kw), "holds leap grasps"),
        # the poses of another hand's length under this hand's name
        (lambda: store.add_batch(oid, SimpleNamespace(**{**shadow_sample().__dict__, "hand": "leap"}), **kw), r"25\)"),
        (lambda: store.check_hand("shadow"), "holds leap grasps"),
        (lambda: StoredPreference(store.path).for_hand("shadow"), "holds leap grasps"),
        (lambda: store.check_hand("thumbless"), "unknown hand"),
    ]
    for call, message in refusals:
        with pytest.raises(StoreError, match=message) as e:
            call()
        assert "\n" not in str(e.value)
    assert store.counts() == before and store.integrity_check() == "ok"
    # a store of its own takes the ShadowHand's
    other = Store(tmp_path / "shadow.sqlite")
    other.add_batch(other.add_object(leap.obj), shadow_sample(), **kw)
    assert other.hand == "shadow" and other.poses(1).shape == (3, 33)
    # evolving a LEAP model on a ShadowHand store's labels: one line, no run folder
    out = tmp_path / "run"
    args = ["evolve", "--hand", "leap", "--model", str(leap.model), "--mesh", str(leap.mesh), "--out", str(out)]
    assert main([*args, "--preference", "human", "--store", str(other.path)]) == 2
    assert "holds shadow grasps, not leap ones" in one_line_error(capsys) and not out.exists()


def test_a_store_written_before_hands_were_recorded_reads_as_shadowhand_batches(tmp_path, monkeypatch):
    path = tmp_path / "old.sqlite"
    monkeypatch.setattr(schema, "MIGRATIONS", schema.MIGRATIONS[:1])
    Store(path)  # a file of schema v1, the last without hands
    monkeypatch.undo()
    pose = np.arange(33, dtype="<f4")
    con = sqlite3.connect(path)
    con.execute("INSERT INTO objects (name, mesh_path, scale, key, created) VALUES ('box', '/b.stl', 1, 'k', 0)")
    con.execute(
        "INSERT INTO batches (object_id, num, steps, timesteps, seed, guided, model_path, model_sha256,"
        " adapter_round, created) VALUES (1, 1, 1, '[5]', 0, 1, '/m', 'abc', 0, 0)"
    )
    con.execute(
        "INSERT INTO grasps (batch_id, idx, pose, trajectory, noises) VALUES (1, 0, ?, ?, ?)",
        (pose.tobytes(), np.tile(pose, 2).tobytes(), pose.tobytes()),
    )
    con.commit()
    con.close()
    store = Store(path)  # migrated
    assert sqlite3.connect(path).execute("SELECT version FROM schema_version").fetchone()[0] == schema.latest_version()
    assert store.hand == "shadow" and store.batch(1).hand == "shadow"
    assert torch.equal(store.poses(1)[0], torch.from_numpy(pose))
    assert store.stored_batch(1).trajectory.shape == (2, 1, 33)
    with pytest.raises(StoreError, match="holds shadow grasps, not leap ones"):
        store.check_hand("leap")


def test_commands_refuse_a_model_of_another_hand_in_one_line_and_write_nothing(leap, tmp_path, capsys):
    mesh = str(leap.mesh)
    runs = {
        "evolve": ["evolve", "--hand", "shadow", "--model", str(leap.model), "--mesh", mesh],
        "label": ["label", "--hand", "shadow", "--model", str(leap.model), "--mesh", mesh, "--port", "0"],
        "bench": ["bench", "--hand", "shadow", "--cm", str(leap.model), "--teacher", str(leap.shadow)],
        "evolve leap": ["evolve", "--hand", "leap", "--model", str(leap.shadow), "--mesh", mesh],
    }
    for name, args in runs.items():
        out = tmp_path / name.replace(" ", "_")
        assert main([*args, "--out", str(out)]) == 2, name
        err = one_line_error(capsys)
        assert "model, not a" in err and ("--hand leap" in err or "--hand shadow" in err), (name, err)
        assert not out.exists(), name
    assert main(["evolve", "--hand", "thumbless", "--mesh", mesh, "--out", str(tmp_path / "x")]) == 2
    assert "unknown hand 'thumbless'" in one_line_error(capsys) and not (tmp_path / "x").exists()
    # a preference or evaluator made for another hand is refused before the run folder is written
    with pytest.raises(InputError, match="judges shadow grasps, but the model makes leap grasps"):
        Evolver(leap.model, [leap.obj], SimPreference(hand="shadow"), EvolveConfig(steps=2), tmp_path / "bound")
    assert not (tmp_path / "bound").exists()


def test_a_benchmark_of_leap_models_judges_leap_grasps_and_records_the_hand(leap, tmp_path, monkeypatch):
    import evograsp.sim
    from evograsp.benchmarks import suite

    real, judged = evograsp.sim.evaluate_object, []

    def spy(obj, poses, **kw):
        judged.append((kw.get("hand"), poses.shape[-1]))
        return real(obj, poses, **kw)

    monkeypatch.setattr(evograsp.sim, "evaluate_object", spy)
    monkeypatch.setattr(suite, "multidex_test_objects", lambda root, limit: [leap.obj])
    monkeypatch.setattr(suite.Sizes, "of", staticmethod(lambda quick: suite.Sizes(1, 2, 1, 1, 1, 2, 3)))
    summary = suite.run(suite.Models(str(leap.teacher), str(leap.model)), tmp_path, only=("steps",), workers=1)
    data = json.loads((tmp_path / "steps_curve.json").read_text())
    assert summary["hand"] == data["hand"] == "leap" and all(r["hand"] == "leap" for r in data["rows"])
    assert judged and set(judged) == {("leap", 25)}
    # the benchmarks compare one hand's models: a ShadowHand teacher beside a LEAP generator is refused
    with pytest.raises(InputError, match="models of one hand"):
        suite.run(suite.Models(str(leap.shadow), str(leap.model)), tmp_path / "mixed", only=("steps",))
    assert not (tmp_path / "mixed").exists()


# ---- the labelling app on LEAP grasps -------------------------------------------------------------
def call(url: str, path: str, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url.rstrip("/") + path, data=data, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=120) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


@pytest.fixture
def leap_app(leap, tmp_path):
    from evograsp.app import LabelSession, label_server

    store = Store(tmp_path / "labels.sqlite")
    session = LabelSession(store, leap.obj, leap.model, EvolveConfig(steps=2, num=NUM), tmp_path / "run", sim=True)
    server = label_server(session).start()
    yield SimpleNamespace(url=server.url, session=session, store=store, db=tmp_path / "labels.sqlite")
    server.stop()


def test_the_labelling_app_serves_labels_and_evolves_leap_grasps(leap, leap_app, tmp_path):
    from evograsp.app import LabelSession
    from evograsp.commands.label_cmd import build_session

    app = leap_app
    status, state = call(app.url, "/api/state?labeller=ann")
    batch, grasps = state["batch"]["id"], [g["id"] for g in state["grasps"]]
    assert status == 200 and state["hand"] == "leap" and len(grasps) == NUM
    assert all(isinstance(g["suc6"], bool) and g["pen_mm"] >= 0 for g in state["grasps"])  # judged as LEAP grasps
    assert app.store.poses(batch).shape == (NUM, 25)
    assert call(app.url, "/api/label", {"batch": batch, "grasp": grasps[0], "label": 1, "labeller": "ann"})[0] == 200
    assert call(app.url, "/api/label", {"batch": batch, "grasp": grasps[1], "label": -1, "labeller": "ann"})[0] == 200
    status, evolved = call(app.url, "/api/evolve", {"batch": batch})
    assert status == 200 and evolved["round"] == 1 and evolved["batch"] == batch + 1
    (r,) = app.store.rounds()
    assert r["record"]["preferred"] == 1 and r["record"]["not_preferred"] == 1
    assert app.store.batch(batch + 1).hand == "leap" and app.store.stored_batch(batch + 1).poses.shape == (NUM, 25)
    assert app.store.counts() == {"objects": 1, "batches": 2, "grasps": 2 * NUM, "labels": 2, "rounds": 1}

    # the command carries on from the store with its hand, and refuses to label it as another hand's
    d = EvolveConfig()  # the session's settings: the run folder resumes with them only
    opts = dict(
        model=None, num=NUM, steps=2, scale=1.0, seed=0, guided=True, beta=d.beta, lr=d.lr, n_ft=d.n_ft, sim=False
    )
    again = build_session(None, app.db, None, **opts)
    assert again.hand == "leap" and again.batch_id == batch + 1
    with pytest.raises(InputError, match="a leap model, not a shadow one"):
        build_session(None, app.db, None, **opts, hand="shadow")
    # a ShadowHand model's session on this LEAP store: refused before it writes a thing
    before = app.store.counts()
    with pytest.raises(StoreError, match="holds leap grasps, not shadow ones"):
        LabelSession(app.store, leap.obj, leap.shadow, EvolveConfig(steps=2, num=NUM), tmp_path / "shadow_run")
    assert app.store.counts() == before and not (tmp_path / "shadow_run").exists()


def test_the_labelling_app_draws_leap_grasps(leap_app):
    batch = leap_app.session.batch_id
    status, payload = call(leap_app.url, f"/api/scene?batch={batch}")
    assert status == 200, payload
    (scene,) = payload["scenes"]
    import base64

    from evograsp.hand import load_hand
    from evograsp.view.scene import hand_parts

    assert [g["id"] for g in scene["grasps"]] == [g.id for g in leap_app.store.grasps(batch)]
    assert len(payload["hand"]) == len(hand_parts("leap"))  # the LEAP hand's parts, drawn once
    bodies = len(load_hand(hand="leap").body_names)
    assert all(len(base64.b64decode(g["frames"])) == bodies * 16 * 4 for g in scene["grasps"])  # a frame a body
