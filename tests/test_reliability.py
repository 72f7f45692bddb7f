"""Bad input, faults and hostile requests (docs/RELIABILITY.md): one clean line and exit 2, nothing written,
nothing lost, no foreign origin served. One section per defect class; each case runs in a folder of its
own that must hold nothing new after the refusal."""

from __future__ import annotations

import http.client
import json
import os
import sqlite3
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
from safetensors.torch import save as st_save

from evograsp.cli import main
from evograsp.data import GraspSet, ObjectRef
from evograsp.errors import InputError
from evograsp.hand.registry import get_hand
from evograsp.jsonio import append_jsonl, read_jsonl, write_json
from evograsp.paths import FolderLock, atomic_write_text
from tiny import synthetic_grasps, tiny_model

ROOT = os.geteuid() == 0  # root writes through any permission bit


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def refused(capsys, monkeypatch, folder: Path, *argv: str) -> str:
    """Run ``evograsp argv`` in ``folder``; check: exit 2, one line, no traceback, nothing there created or
    changed. Returns the line."""
    monkeypatch.chdir(folder)
    before, names = snapshot(folder), sorted(p.name for p in folder.rglob("*"))
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, (argv, code, err)
    assert len(lines) == 1 and lines[0].startswith("evograsp: error:"), (argv, err)
    assert "Traceback" not in err and out == "", (argv, out)
    assert snapshot(folder) == before and sorted(p.name for p in folder.rglob("*")) == names, argv
    return lines[0]


@pytest.fixture
def work(tmp_path) -> Path:
    d = tmp_path / "work"
    d.mkdir()
    trimesh.creation.box((0.06, 0.05, 0.08)).export(d / "box.stl")
    return d


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> Path:
    """Model folders: a tiny consistency model and teacher, and damaged copies of the first."""
    d = tmp_path_factory.mktemp("models")
    tiny_model("consistency").save_pretrained(d / "cm")
    tiny_model("teacher").save_pretrained(d / "teacher")
    for name, edit in (
        ("string-width", lambda c: c["denoiser"].update(width="wide")),
        ("zero-heads", lambda c: c["encoder"].update(heads=0)),
        ("nan-beta", lambda c: c["schedule"].update(beta_end=float("nan"))),
    ):
        m = d / name
        tiny_model("consistency").save_pretrained(m)
        cfg = json.loads((m / "config.json").read_text())
        edit(cfg)
        (m / "config.json").write_text(json.dumps(cfg))
    nan = tiny_model("consistency")
    with torch.no_grad():
        nan.denoiser.out.weight[0, 0] = float("nan")
    nan.save_pretrained(d / "nan-weights")
    tiny_model("consistency").save_pretrained(d / "truncated")
    w = d / "truncated" / "model.safetensors"
    w.write_bytes(w.read_bytes()[: w.stat().st_size // 2])
    (d / "foreign").mkdir()
    (d / "foreign" / "config.json").write_text('{"architectures": ["BertModel"]}')
    (d / "foreign" / "model.safetensors").write_bytes(st_save({"x": torch.zeros(2)}))
    return d


# ---- 1. tracebacks become one line and exit 2 ------------------------------------------------------


def zero_area_mesh(path: Path) -> Path:
    v = np.array([[0, 0, 0], [0.05, 0, 0], [0.1, 0, 0], [0, 0.05, 0.05]], float)
    trimesh.Trimesh(v, [[0, 1, 2], [0, 0, 3]], process=False).export(path)
    return path


MESH_COMMANDS = {
    "grasp": ["grasp", "--out", "g.safetensors", "--num", "2", "--steps", "1", "--mesh"],
    "evolve": ["evolve", "--out", "run", "--rounds", "0", "--mesh"],
    "label": ["label", "--port", "0", "--mesh"],
}


@pytest.mark.parametrize("command", MESH_COMMANDS)
def test_a_mesh_of_zero_area_triangles_is_refused_in_one_line(work, capsys, monkeypatch, command):
    mesh = zero_area_mesh(work / "flat.obj")
    assert "degenerate (zero-area) faces" in refused(capsys, monkeypatch, work, *MESH_COMMANDS[command], mesh)


def test_a_zero_area_mesh_lands_in_skipped_rather_than_ending_a_synthesis(tmp_path):
    from evograsp.synth.engine import prepare_objects
    from evograsp.synth.sources import SynthObject

    bad = zero_area_mesh(tmp_path / "flat.obj")
    errors = prepare_objects([SynthObject("flat", str(bad))], workers=1)
    assert "zero-area" in errors["flat"]


def grasp_file_with_meta(path: Path, meta_text: str) -> Path:
    tensors = {"poses": torch.zeros(1, 33), "object_index": torch.zeros(1, dtype=torch.int64)}
    path.write_bytes(st_save(tensors, metadata={"evograsp": meta_text}))
    return path


def _meta(**objects_entry) -> str:
    from evograsp.pose import JOINT_NAMES

    return json.dumps({"format": "evograsp.grasps", "version": 1, "joint_names": list(JOINT_NAMES), **objects_entry})


BAD_META = {
    "not-json": "{objects: [",
    "no-objects": _meta(),
    "objects-as-strings": _meta(objects=["box"]),
    "a-list": "[1, 2]",
    "nan-scale": _meta(objects=[{"name": "box", "mesh": "box.stl", "scale": -1}]),
}


@pytest.mark.parametrize("case", BAD_META)
def test_a_grasp_file_with_malformed_metadata_is_refused_in_one_line(work, capsys, monkeypatch, case):
    bad = grasp_file_with_meta(work / "bad.safetensors", BAD_META[case])
    line = refused(capsys, monkeypatch, work, "view", bad, "--html", "v.html")
    assert "metadata of this grasp file is malformed" in line and "bad.safetensors" in line


def other_hand_grasps(folder: Path) -> Path:
    leap = get_hand("leap")
    src = GraspSet.load(synthetic_grasps(folder / "shadow"))
    poses = torch.zeros(len(src), leap.pose_dim)
    poses[:, :9] = src.poses[:, :9]
    return GraspSet(poses, src.object_index, src.objects, hand="leap").save(folder / "leap.safetensors")


@pytest.mark.parametrize("how", ["--root", "--extra-data"])
def test_another_hands_grasps_are_refused_as_shadowhand_training_data(work, tmp_path, capsys, monkeypatch, how):
    leap = other_hand_grasps(tmp_path / "leap")
    shadow = tmp_path / "leap" / "shadow" / "grasps.safetensors"
    root, extra = (leap, []) if how == "--root" else (shadow, ["--extra-data", leap])
    line = refused(
        capsys, monkeypatch, work, "train", "teacher", "--format", "grasps", "--root", root, *extra, "--out", "run"
    )
    assert "leap hand" in line and "not the shadow hand (--hand leap?)" in line


def test_a_dexgraspnet_file_whose_header_disagrees_with_its_payload_is_refused(work, capsys, monkeypatch):
    root = work / "dgn"
    (root / "dataset").mkdir(parents=True)
    (root / "meshdata" / "core-x" / "coacd").mkdir(parents=True)
    trimesh.creation.box((0.06, 0.05, 0.08)).export(root / "meshdata" / "core-x" / "coacd" / "decomposed.obj")
    arr = np.empty(2, dtype=object)
    arr[:] = [{"qpos": {}, "scale": 1.0}, {"qpos": {}, "scale": 1.0}]
    np.save(root / "dataset" / "core-x.npy", arr, allow_pickle=True)
    raw = (root / "dataset" / "core-x.npy").read_bytes().replace(b"(2,)", b"(5,)")
    (root / "dataset" / "core-x.npy").write_bytes(raw)
    line = refused(capsys, monkeypatch, work, "data", "check", "--format", "dexgraspnet", "--root", root)
    assert "header says shape (5,)" in line


@pytest.mark.parametrize(
    "model,words",
    [
        ("string-width", "width must be an integer"),
        ("zero-heads", "heads must be at least 1"),
        ("nan-beta", "beta_end"),
        ("nan-weights", "NaN or infinite"),
        ("truncated", "truncated"),
        ("foreign", "not an evograsp model config"),
    ],
)
def test_a_damaged_model_is_refused_on_load_in_one_line(work, models, capsys, monkeypatch, model, words):
    line = refused(
        capsys, monkeypatch, work, "grasp", "--mesh", "box.stl", "--out", "g.safetensors", "--model", models / model
    )
    assert words in line


SIZES = [
    ["grasp", "--mesh", "box.stl", "--out", "g.safetensors", "--num", "1000000000"],
    ["grasp", "--mesh", "box.stl", "--out", "g.safetensors", "--oversample", "100000000"],
    ["evolve", "--mesh", "box.stl", "--out", "run", "--num", "1000000000"],
    ["evolve", "--mesh", "box.stl", "--out", "run", "--eval-num", "1000000000"],
    ["data", "synth", "--procedural", "1", "--out", "run", "--num", "1000000000"],
]


@pytest.mark.parametrize("argv", SIZES, ids=[" ".join(a[:1] + a[-2:]) for a in SIZES])
def test_a_size_that_cannot_fit_in_memory_is_refused_with_the_bound(work, capsys, monkeypatch, argv):
    assert "65536" in refused(capsys, monkeypatch, work, *argv)


def _unwritable(work: Path, kind: str, name: str) -> Path:
    if kind == "a-folder-as-a-file":
        (work / name).mkdir()
        return work / name
    if kind == "under-a-file":
        (work / "file").write_text("x")
        return work / "file" / name
    ro = work / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    return ro / name


OUTPUTS = {
    "grasp --out": (["grasp", "--mesh", "box.stl", "--out"], "g.safetensors", False),
    "data convert --out": (["data", "convert", "--format", "grasps", "--root", "GRASPS", "--out"], "g.st", False),
    "data check --json": (["data", "check", "--format", "grasps", "--root", "GRASPS", "--json"], "c.json", False),
    "eval --json": (["eval", "GRASPS", "--json"], "e.json", False),
    "view --html": (["view", "GRASPS", "--html"], "v.html", False),
    "evolve --out": (["evolve", "--mesh", "box.stl", "--out"], "run", True),
    "label --out": (["label", "--port", "0", "--mesh", "box.stl", "--out"], "run", True),
    "data synth --out": (["data", "synth", "--procedural", "1", "--out"], "run", True),
    "train --out": (["train", "teacher", "--format", "grasps", "--root", "GRASPS", "--out"], "run", True),
    "bench --out": (["bench", "--out"], "results", True),
    "demo --out": (["demo", "--out"], "demo_out", True),
}
KINDS = ["a-folder-as-a-file", "under-a-file", "read-only-folder"]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("output", OUTPUTS)
def test_an_output_that_cannot_be_written_is_refused_before_any_work(work, tmp_path, capsys, monkeypatch, output, kind):
    argv, name, folder = OUTPUTS[output]
    if kind == "read-only-folder" and ROOT:
        pytest.skip("root writes into read-only folders")
    if kind == "a-folder-as-a-file" and folder:
        (work / "file").write_text("x")
        target = work / "file"  # a file where a folder belongs
    else:
        target = _unwritable(work, kind, name)
    grasps = str(synthetic_grasps(tmp_path / "data"))
    argv = [grasps if a == "GRASPS" else a for a in argv]
    line = refused(capsys, monkeypatch, work, *argv, target)
    assert str(target) in line and "choose another path" in line


def test_a_torn_last_line_of_a_log_is_left_out_and_cut_away_by_the_next_append(tmp_path):
    log = tmp_path / "evolve.jsonl"
    log.write_text('{"round": 0}\n{"round": 1}\n{"rou')
    assert read_jsonl(log) == [{"round": 0}, {"round": 1}]
    append_jsonl(log, {"round": 2})
    assert [r["round"] for r in read_jsonl(log)] == [0, 1, 2]
    log.write_text('{"round": 0}\nnot json\n{"round": 2}\n')
    with pytest.raises(InputError, match="line 2 is not valid JSON"):
        read_jsonl(log)


def test_a_damaged_training_checkpoint_says_how_to_start_over(tmp_path):
    from evograsp.training.checkpoint import load_training_checkpoint

    model = tiny_model()
    (tmp_path / "checkpoint").mkdir()
    (tmp_path / "checkpoint" / "model.safetensors").write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00{")
    (tmp_path / "checkpoint" / "train_state.pt").write_bytes(b"PK\x03\x04junk")
    opt = torch.optim.Adam(model.parameters())
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 1.0)
    with pytest.raises(InputError, match=r"damaged.*--fresh"):
        load_training_checkpoint(tmp_path, {"model": model}, opt, sched)


# ---- 2. no more exit 0 with garbage ------------------------------------------------------------------


NON_FINITE = [
    (["evolve", "--mesh", "box.stl", "--out", "run", "--lr", "inf"], "lr must be a finite number"),
    (["evolve", "--mesh", "box.stl", "--out", "run", "--beta", "inf"], "beta must be a finite number"),
    (["evolve", "--mesh", "box.stl", "--out", "run", "--preference", "region:sphere:nan,0,0,0.02"], "finite"),
    (["evolve", "--mesh", "box.stl", "--out", "run", "--preference", "region:box:0,0,0,inf,1,1"], "finite"),
    (["train", "teacher", "--format", "grasps", "--root", "GRASPS", "--out", "run", "--lr", "inf"], "lr must be"),
    (["data", "synth", "--meshes", ".", "--out", "run", "--scale", "nan"], "--scale must be a number"),
    (["data", "synth", "--meshes", ".", "--out", "run", "--scale", "inf"], "--scale must be a number"),
    (["grasp", "--mesh", "box.stl", "--out", "g.safetensors", "--scale", "nan"], "scale must be a positive"),
]


@pytest.mark.parametrize("argv,words", NON_FINITE, ids=[" ".join(a[:1] + a[-2:]) for a, _ in NON_FINITE])
def test_a_non_finite_number_is_refused_where_it_enters(work, tmp_path, capsys, monkeypatch, argv, words):
    grasps = str(synthetic_grasps(tmp_path / "data"))
    assert words in refused(capsys, monkeypatch, work, *[grasps if a == "GRASPS" else a for a in argv])


def test_a_consistency_model_is_refused_as_the_distillation_teacher(work, models, tmp_path, capsys, monkeypatch):
    grasps = synthetic_grasps(tmp_path / "data")
    line = refused(
        capsys, monkeypatch, work, "train", "distill", "--teacher", models / "cm", "--format", "grasps",
        "--root", grasps, "--out", "run",
    )  # fmt: skip
    assert "a consistency model; distillation needs a teacher" in line


def test_a_flat_open_mesh_is_refused_not_accepted_silently(work, capsys, monkeypatch):
    trimesh.creation.box((0.06, 0.05, 0.08)).export(work / "box.stl")
    sheet = trimesh.Trimesh([[0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0], [0, 0.05, 0]], [[0, 1, 2], [0, 2, 3]])
    sheet.export(work / "sheet.stl")
    line = refused(capsys, monkeypatch, work, "grasp", "--mesh", "sheet.stl", "--out", "g.safetensors")
    assert "the mesh is flat" in line


# ---- 3. nothing written or changed before a refusal ---------------------------------------------------


def test_data_synth_refuses_zero_workers_before_writing_its_config_or_meshes(work, capsys, monkeypatch):
    line = refused(capsys, monkeypatch, work, "data", "synth", "--procedural", "1", "--out", "run", "--workers", "0")
    assert "--workers must be at least 1" in line


def test_data_synth_refuses_a_folder_of_other_settings_before_writing_its_procedural_meshes(work, capsys, monkeypatch):
    from evograsp.synth.engine import CONFIG_FILE, SynthConfig

    (work / "run").mkdir()
    SynthConfig(num=8).save(work / "run" / CONFIG_FILE)
    line = refused(capsys, monkeypatch, work, "data", "synth", "--procedural", "1", "--out", "run", "--num", "16")
    assert "other settings (num" in line and not (work / "run" / "meshes").exists()


@pytest.mark.parametrize("model", ["foreign", "nan-weights", "truncated"])
def test_label_refuses_a_foreign_model_before_creating_its_store(work, models, capsys, monkeypatch, model):
    refused(capsys, monkeypatch, work, "label", "--mesh", "box.stl", "--port", "0", "--model", models / model)


def test_label_refuses_another_apps_sqlite_file_without_changing_it(work, capsys, monkeypatch):
    other = work / "other_app.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE notes (id INTEGER PRIMARY KEY, text TEXT)")
    con.execute("INSERT INTO notes (text) VALUES ('mine')")
    con.commit()
    con.close()
    line = refused(capsys, monkeypatch, work, "label", "--mesh", "box.stl", "--port", "0", "--store", other)
    assert "not an evograsp labelling store" in line  # and its journal mode is still the one it had


# ---- 4. resume and concurrency -----------------------------------------------------------------------

HOLDER = (
    "import sys, time; from evograsp.paths import FolderLock; lock = FolderLock(sys.argv[1]).acquire(); "
    "print('held', flush=True); time.sleep(60)"
)


@pytest.fixture
def held(tmp_path):
    """A run folder whose lock another process holds; yields (folder, that process)."""
    folder = tmp_path / "held"
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(folder)],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    try:
        assert proc.stdout.readline().strip() == "held"
        yield folder, proc
    finally:
        proc.kill()
        proc.wait()


def test_a_second_process_on_a_run_folder_is_refused_naming_the_holder(held, work, capsys, monkeypatch):
    folder, proc = held
    line = refused(capsys, monkeypatch, work, "evolve", "--mesh", "box.stl", "--out", folder, "--rounds", "0")
    assert f"in use by another evograsp process (pid {proc.pid})" in line


def test_a_second_synthesis_into_one_folder_is_refused(held):
    from evograsp.synth.engine import SynthConfig, synthesize

    folder, proc = held
    with pytest.raises(InputError, match=f"pid {proc.pid}"):
        synthesize([], folder, SynthConfig())


def test_a_second_relabelling_into_one_folder_is_refused(held, tmp_path):
    import torch
    import trimesh

    from evograsp.data.format import GraspSet, ObjectRef
    from evograsp.synth.relabel import relabel

    folder, proc = held
    trimesh.creation.box((0.05, 0.05, 0.05)).export(tmp_path / "box.stl")
    one = GraspSet(torch.zeros(1, 33), torch.zeros(1, dtype=torch.long), [ObjectRef("box", str(tmp_path / "box.stl"))])
    with pytest.raises(InputError, match=f"pid {proc.pid}"):
        relabel(one.save(tmp_path / "g.safetensors"), folder, workers=1, show_progress=False)
    assert not (folder / "relabel_config.json").exists()


def test_a_stale_lock_of_a_killed_process_is_taken_over(held):
    folder, proc = held
    proc.kill()
    proc.wait()
    with FolderLock(folder):
        assert (folder / ".lock").read_text().strip() == str(os.getpid())


@pytest.fixture(scope="module")
def one_round(models, tmp_path_factory):
    """A finished one-round evolve run (tiny model, unguided, no held-out evaluation)."""
    from evograsp.evolution import CallablePreference, EvolveConfig, Evolver
    from evograsp.objects import object_from_mesh

    obj = object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.08)), "box")
    pref = CallablePreference(lambda o, p: torch.where(p[:, 0] > 0, 1, -1))
    cfg = EvolveConfig(rounds=1, num=8, steps=2, guided=False, eval_num=4)
    out = tmp_path_factory.mktemp("run") / "run"
    ev = Evolver(models / "cm", [obj], pref, cfg, out)
    ev.run()
    ev.folder.unlock()
    return models / "cm", obj, pref, cfg, out


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".lock"))
    return dst


def test_a_kill_between_a_rounds_rename_and_its_log_append_loses_no_record(one_round, tmp_path):
    from evograsp.evolution import Evolver

    base, obj, pref, cfg, out = one_round
    run = _copy(out, tmp_path / "run")
    lines = (run / "evolve.jsonl").read_text().splitlines()
    (run / "evolve.jsonl").write_text(lines[0] + "\n")  # the kill: round 1 renamed, not yet logged
    ev = Evolver(base, [obj], pref, cfg, run)
    assert [r["round"] for r in ev.folder.read_log()] == [0, 1]
    ev.folder.append_log(json.loads(lines[1]))  # a resumed append of a logged round is not a duplicate
    assert [r["round"] for r in read_jsonl(run / "evolve.jsonl")] == [0, 1]


@pytest.mark.parametrize("damage", ["adapter", "state"])
def test_a_damaged_round_found_on_resume_says_how_to_start_over(one_round, tmp_path, damage):
    from evograsp.evolution import Evolver

    base, obj, pref, cfg, out = one_round
    run = _copy(out, tmp_path / "run")
    f = run / "rounds" / "round_001" / ("adapter/adapter_model.safetensors" if damage == "adapter" else "state.json")
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    with pytest.raises(InputError, match=r"damaged.*delete that round folder"):
        Evolver(base, [obj], pref, cfg, run)


def test_a_run_folder_holding_other_settings_is_refused_before_its_first_round(one_round, tmp_path):
    from evograsp.evolution import EvolveConfig, Evolver

    base, obj, *_ = one_round
    run = tmp_path / "labelling"
    Evolver(base, [obj], None, EvolveConfig(rounds=1, num=8, steps=2), run).folder.unlock()  # a label session
    settings = (run / "evolve_config.json").read_bytes()
    with pytest.raises(InputError, match="other settings"):
        Evolver(base, [obj], None, EvolveConfig(rounds=1, num=4, steps=2), run)
    assert (run / "evolve_config.json").read_bytes() == settings


# ---- 5. the servers ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def server():
    from evograsp.view.server import Request, Response, WebServer, page_routes

    seen = []

    def echo(req: Request) -> Response:
        seen.append(req.field("batch"))
        return Response.json({"ok": True})

    srv = WebServer({**page_routes("<p>hi</p>"), ("POST", "/api/echo"): echo}).start()
    yield srv, seen
    srv.stop()


def request(srv, method="GET", path="/", body=None, raw=None, headers=None):
    host, port = srv.httpd.server_address[:2]
    con = http.client.HTTPConnection(host, port, timeout=10)
    data = raw if raw is not None else (json.dumps(body).encode() if body is not None else None)
    hdrs = {"Content-Type": "application/json"} if data is not None else {}
    con.putrequest(method, path, skip_host=True)
    for k, v in {"Host": f"{host}:{port}", **hdrs, **(headers or {})}.items():
        if v is not None:
            con.putheader(k, v)
    if data is not None:
        con.putheader("Content-Length", str(len(data)))
    con.endheaders(data)
    resp = con.getresponse()
    status, text = resp.status, resp.read()
    con.close()
    return status, text


def test_the_servers_refuse_a_host_or_origin_not_their_own(server):
    srv, seen = server
    port = srv.httpd.server_address[1]
    own = f"http://127.0.0.1:{port}"
    assert request(srv)[0] == 200
    assert request(srv, headers={"Host": f"localhost:{port}"})[0] == 200
    assert request(srv, headers={"Origin": own})[0] == 200
    for headers in (
        {"Host": f"evil.example:{port}"},  # a DNS-rebinding page
        {"Host": f"127.0.0.1:{port + 1}"},
        {"Host": None},
        {"Origin": "http://evil.example"},
        {"Origin": "null"},
        {"Origin": f"https://127.0.0.1:{port}"},
    ):
        assert request(srv, headers=headers)[0] == 403, headers
        assert request(srv, "POST", "/api/echo", {"batch": 1}, headers=headers)[0] == 403, headers
    assert seen == []  # nothing a foreign origin sent reached a route


@pytest.mark.parametrize(
    "raw",
    [
        json.dumps({"batch": 10**30}).encode(),
        json.dumps({"batch": -(10**30)}).encode(),
        b"[" * 100_000 + b"]" * 100_000,
        b'{"batch": ' + b"[" * 50_000 + b"]" * 50_000 + b"}",
        b"\xff\xfe",
    ],
    ids=["huge-id", "huge-negative-id", "deep-array", "deep-field", "not-utf8"],
)
def test_a_malformed_request_is_a_4xx(server, raw):
    srv, _ = server
    status, text = request(srv, "POST", "/api/echo", raw=raw[:60_000])
    assert 400 <= status < 500 and b"error" in text, (status, text)


def test_the_label_server_is_the_checked_server():
    from evograsp.app import server as app_server
    from evograsp.view.server import WebServer

    assert app_server.label_server.__annotations__["return"] in ("WebServer", WebServer)


# ---- 6. files and logs ---------------------------------------------------------------------------------


@pytest.mark.parametrize("umask", [0o022, 0o002, 0o077])
def test_written_files_follow_the_umask(tmp_path, umask):
    old = os.umask(umask)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
        write_json(tmp_path / "b.json", {"x": 1})
        GraspSet(torch.zeros(1, 33), torch.zeros(1), [ObjectRef("o", "o.stl")]).save(tmp_path / "g.safetensors")
    finally:
        os.umask(old)
    for name in ("a.txt", "b.json", "g.safetensors"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o666 & ~umask, name


def _strict(text: str):
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def test_json_everywhere_is_strict_with_nan_and_infinities_as_null(tmp_path):
    record = {"round": 1, "loss": float("nan"), "lr": [float("inf"), 1.0], "x": {"y": -float("inf")}}
    append_jsonl(tmp_path / "log.jsonl", record)
    write_json(tmp_path / "r.json", record)
    expected = {"round": 1, "loss": None, "lr": [None, 1.0], "x": {"y": None}}
    assert _strict((tmp_path / "log.jsonl").read_text()) == expected
    assert _strict((tmp_path / "r.json").read_text()) == expected
    gs = GraspSet(torch.zeros(1, 33), torch.zeros(1), [ObjectRef("o", "o.stl")], info={"seconds": float("nan")})
    raw = gs.save(tmp_path / "g.safetensors").read_bytes()
    header = json.loads(raw[8 : 8 + int.from_bytes(raw[:8], "little")])
    assert _strict(header["__metadata__"]["evograsp"])["info"] == {"seconds": None}
    from evograsp.view.page import _script_json

    assert _strict(_script_json({"pen": float("nan"), "tag": "</script>"})) == {"pen": None, "tag": "</script>"}


def test_an_evolve_log_is_strict_json(one_round):
    *_, out = one_round
    for line in (out / "evolve.jsonl").read_text().splitlines():
        _strict(line)
    _strict((out / "evolve_config.json").read_text())


def test_a_lock_file_names_its_holder_in_text(tmp_path):
    with FolderLock(tmp_path / "run"):
        assert (tmp_path / "run" / ".lock").read_text().strip() == str(os.getpid())


def test_concurrent_lock_takers_in_threads_share_one_lock(tmp_path):
    errors = []

    def take():
        try:
            with FolderLock(tmp_path / "run"):
                pass
        except Exception as e:
            errors.append(e)

    threads = [threading.Thread(target=take) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
