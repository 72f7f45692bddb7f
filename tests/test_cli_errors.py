"""Every bad input to every command: one line on stderr, exit status 2, nothing written.

Each case runs in a folder of its own (the current directory too, so that a command writing a
default path beside it would be caught) holding only its inputs; after the refusal the folder must
hold nothing else.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import trimesh

from evograsp.cli import main


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("inputs")
    trimesh.creation.box((0.06, 0.05, 0.08)).export(d / "box.stl")
    return d


@pytest.fixture
def busy_port():
    """A port something already listens on."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield s.getsockname()[1]


def refused(capsys, tmp_path, monkeypatch, *argv: str) -> str:
    """Run ``evograsp argv`` in an empty folder; check the refusal; return its one line."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    try:
        code = main(list(argv))
        out, err = capsys.readouterr()
        lines = [line for line in err.splitlines() if line.strip()]
        assert code == 2, (argv, code, err)
        assert len(lines) == 1 and lines[0].startswith("evograsp: error:"), (argv, err)
        assert "Traceback" not in err and out == "", (argv, out)
        assert not list(work.iterdir()), (argv, sorted(p.name for p in work.rglob("*")))  # nothing written
        return lines[0]
    finally:
        monkeypatch.chdir(tmp_path)
        work.rmdir()


GRASP = [
    (["--steps", "101"], "between 1 and 100"),
    (["--steps", "0"], "between 1 and 100"),
    (["--solver", "ddim"], "consistency model samples with its own"),
    (["--solver", "euler"], "unknown solver"),
    (["--num", "0"], "--num"),
    (["--num", "many"], "--num"),
    (["--refine", "-1"], "--refine"),
    (["--seed", "-1"], "--seed"),
    (["--seed", str(2**64)], "--seed"),
    (["--scale", "0"], "scale must be a positive number"),
]


@pytest.mark.parametrize("args,words", GRASP, ids=[" ".join(a) for a, _ in GRASP])
def test_grasp(inputs, capsys, tmp_path, monkeypatch, args, words):
    line = refused(
        capsys, tmp_path, monkeypatch, "grasp", "--mesh", str(inputs / "box.stl"), "--out", "g.safetensors", *args
    )
    assert words in line


EVOLVE = [
    (["--rounds", "-1"], "rounds must be 0 or more"),
    (["--steps", "1"], "steps must be 2 or more"),
    (["--seed", "-1"], "seed must be within"),
    (["--mode", "pooled"], "mode must be per-object or dataset"),
    (["--beta", "-1"], "beta must be 0 or more"),
    (["--lr", "-0.1"], "lr must be 0 or more"),
    (["--lr", "nan"], "lr must be 0 or more"),
    (["--lr-down", "0"], "lr_down and lr_up must be positive"),
    (["--lr-rule", "cosine"], "lr_rule must be headroom or paper"),
    (["--lr-max", "1e-6"], "lr_min ≤ lr_max"),
    (["--lr-up", "-1"], "lr_down and lr_up must be positive"),
    (["--kl", "-1"], "kl"),
    (["--pull", "-1"], "pull"),
    (["--anchor", "-1"], "anchor"),
    (["--depth-tether", "-1"], "depth_tether must be 0 or more"),
    (["--n-ft", "0"], "n_ft"),
    (["--num", "0"], "num"),
    (["--eval-num", "0"], "eval_num"),
    (["--replay", "-1"], "replay"),
    (["--explore", "1.5"], "explore"),
    (["--loss", "ipo"], "loss must be hpo or dpo"),
    (["--target", "final"], "target"),
    (["--reference", "ema"], "reference"),
    (["--top-k", "0"], "top_k"),
    (["--preference", "crowd"], "unknown preference"),
    (["--preference", "region:cone:1,2,3"], "region"),
    (["--preference", "human"], "--store"),
    (["--store", "labels.sqlite"], "--store"),
    (["--root", "."], "--root and --objects go with --dataset"),
    (["--dataset", "multidex"], "exactly one of --mesh"),
]


@pytest.mark.parametrize("args,words", EVOLVE, ids=[" ".join(a) for a, _ in EVOLVE])
def test_evolve(inputs, capsys, tmp_path, monkeypatch, args, words):
    line = refused(capsys, tmp_path, monkeypatch, "evolve", "--mesh", str(inputs / "box.stl"), "--out", "run", *args)
    assert words in line


def test_evolve_dataset_options(capsys, tmp_path, monkeypatch):
    assert "--dataset needs --root" in refused(
        capsys, tmp_path, monkeypatch, "evolve", "--dataset", "multidex", "--out", "run"
    )
    assert "--objects" in refused(
        capsys,
        tmp_path,
        monkeypatch,
        "evolve",
        "--dataset",
        "multidex",
        "--root",
        str(tmp_path),
        "--objects",
        "0",
        "--out",
        "run",
    )
    assert "data root not found" in refused(
        capsys,
        tmp_path,
        monkeypatch,
        "evolve",
        "--dataset",
        "multidex",
        "--root",
        str(tmp_path / "nowhere"),
        "--out",
        "run",
    )


LABEL = [
    (["--port", "70000"], "--port"),
    (["--port", "-1"], "--port"),
    (["--num", "1"], "--num must be at least 2"),
    (["--steps", "1"], "steps must be 2 or more"),
    (["--seed", "-1"], "seed must be within"),
    (["--lr", "-1"], "lr must be 0 or more"),
    (["--n-ft", "0"], "n_ft"),
]


@pytest.mark.parametrize("args,words", LABEL, ids=[" ".join(a) for a, _ in LABEL])
def test_label(inputs, capsys, tmp_path, monkeypatch, args, words):
    line = refused(capsys, tmp_path, monkeypatch, "label", "--mesh", str(inputs / "box.stl"), "--out", "run", *args)
    assert words in line


def test_label_and_view_refuse_a_busy_port_before_writing(inputs, capsys, tmp_path, monkeypatch, busy_port):
    line = refused(capsys, tmp_path, monkeypatch, "label", "--mesh", str(inputs / "box.stl"), "--port", str(busy_port))
    assert f"cannot serve on 127.0.0.1:{busy_port}" in line  # and no labelling/<object>/labels.sqlite
    grasps = tmp_path / "g.safetensors"
    assert (
        main(
            [
                "grasp",
                "--mesh",
                str(inputs / "box.stl"),
                "--num",
                "2",
                "--steps",
                "1",
                "--no-guidance",
                "--out",
                str(grasps),
            ]
        )
        == 0
    )
    capsys.readouterr()
    line = refused(
        capsys, tmp_path, monkeypatch, "view", str(grasps), "--serve", "--port", str(busy_port), "--html", "v.html"
    )
    assert "cannot serve" in line  # the HTML was not written first


def test_view(inputs, capsys, tmp_path, monkeypatch):
    grasps = tmp_path / "g.safetensors"
    assert (
        main(
            [
                "grasp",
                "--mesh",
                str(inputs / "box.stl"),
                "--num",
                "2",
                "--steps",
                "1",
                "--no-guidance",
                "--out",
                str(grasps),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert "--layout" in refused(
        capsys, tmp_path, monkeypatch, "view", str(grasps), "--html", "v.html", "--glb", "v.glb", "--layout", "diagonal"
    )
    assert "--limit" in refused(capsys, tmp_path, monkeypatch, "view", str(grasps), "--html", "v.html", "--limit", "0")
    assert "--port" in refused(capsys, tmp_path, monkeypatch, "view", str(grasps), "--serve", "--port", "65536")
    assert "no object 'teapot'" in refused(
        capsys, tmp_path, monkeypatch, "view", str(grasps), "--html", "v.html", "--object", "teapot"
    )


TRAIN = [
    (["teacher", "--lr", "0"], "--lr must be positive"),
    (["teacher", "--width", "30"], "--width must be a multiple"),
    (["teacher", "--encoder-width", "30"], "--encoder-width must be a multiple"),
    (["teacher", "--beta-schedule", "sigmoid"], "--beta-schedule"),
    (["teacher", "--steps", "0"], "--steps"),
    (["teacher", "--threads", "0"], "--threads"),
    (["teacher", "--checkpoint-every", "0"], "--checkpoint-every"),
    (["teacher", "--pose-noise", "-0.1"], "--pose-noise"),
    (["teacher", "--seed", "-1"], "--seed"),
    (["distill", "--teacher", "t", "--ema-decay", "1"], "--ema-decay"),
    (["distill", "--teacher", "t", "--skip", "0"], "--skip"),
    (["distill", "--teacher", "t", "--lr", "-1"], "--lr must be positive"),
    (["distill", "--teacher", "t", "--physics-scale", "-1"], "--physics-scale"),
]


@pytest.mark.parametrize("args,words", TRAIN, ids=[" ".join(a) for a, _ in TRAIN])
def test_train(capsys, tmp_path, monkeypatch, args, words):
    line = refused(capsys, tmp_path, monkeypatch, "train", *args, "--out", "run", "--root", str(tmp_path))
    assert words in line


def test_data(capsys, tmp_path, monkeypatch):
    for sub in ("check", "convert"):
        out = ["--out", "g.safetensors"] if sub == "convert" else ["--json", "c.json"]
        assert "--limit" in refused(
            capsys, tmp_path, monkeypatch, "data", sub, "--format", "dga", "--root", str(tmp_path), "--limit", "0", *out
        )
        assert "unknown dataset format" in refused(
            capsys, tmp_path, monkeypatch, "data", sub, "--format", "mano", "--root", str(tmp_path), *out
        )


def test_demo(capsys, tmp_path, monkeypatch):
    for args in (["--rounds", "-1"], ["--workers", "0"], ["--seed", "-1"]):
        assert args[0] in refused(capsys, tmp_path, monkeypatch, "demo", "--out", "demo_out", *args)


BENCH = [
    (["--rounds", "0"], "--rounds"),
    (["--workers", "0"], "--workers"),
    (["--only", "table9"], "unknown benchmark"),
    (["--evolution-steps", "1"], "steps must be 2 or more"),
    (["--evolution-seed", "-1"], "seed must be within"),
    (["--evolution-mode", "pooled"], "mode must be per-object or dataset"),
    (["--evolution-kl", "-1"], "kl"),
    (["--protocol", "v9"], "v9"),
    (["--cm-plain", "nowhere"], "--cm-plain nowhere: no such folder"),
    (["--cm-degraded", "nowhere"], "--cm-degraded nowhere: no such folder"),
    (["--teacher", "nowhere"], "--teacher nowhere: no such folder"),
    (["--root", "nowhere"], "--root nowhere: no such folder"),
]


@pytest.mark.parametrize("args,words", BENCH, ids=[" ".join(a) for a, _ in BENCH])
def test_bench(capsys, tmp_path, monkeypatch, args, words):
    line = refused(capsys, tmp_path, monkeypatch, "bench", "--out", "results", *args)
    assert words in line


def test_usage_errors(capsys, tmp_path, monkeypatch):
    assert "No such command 'nosuch'" in refused(capsys, tmp_path, monkeypatch, "nosuch")
    assert "Missing option '--mesh'" in refused(capsys, tmp_path, monkeypatch, "grasp", "--out", "g.safetensors")
    assert "--bogus" in refused(capsys, tmp_path, monkeypatch, "info", "--bogus")


def test_usage_error_in_a_real_process_is_one_line(tmp_path):
    """The entry point itself: typer's own usage errors too end in one line, exit 2, no traceback."""
    proc = subprocess.run(
        [sys.executable, "-m", "evograsp.cli", "grasp", "--mesh", "m.obj", "--out", "g.safetensors", "--num", "abc"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env={**os.environ, "EVOGRASP_NO_PROGRESS": "1"},
    )
    lines = proc.stderr.strip().splitlines()
    assert (
        proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("evograsp: error:") and "--num" in lines[0]
    ), proc.stderr
    assert "Traceback" not in proc.stderr and not list(tmp_path.iterdir())
