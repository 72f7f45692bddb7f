"""Training: a tiny teacher and its distillation train, resume exactly after a kill, and run under DDP."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from evograsp.jsonio import read_jsonl
from evograsp.models import GraspModel
from evograsp.training import TrainConfig, Trainer
from tiny import synthetic_grasps, tiny_config

TESTS = Path(__file__).parent


def _cfg(data: Path, out: Path, **kw) -> TrainConfig:
    base = dict(
        stage="teacher",
        data_format="grasps",
        data_root=str(data),
        out=str(out),
        steps=8,
        objects_per_batch=2,
        grasps_per_object=6,
        warmup=2,
        checkpoint_every=4,
        log_every=2,
        model=tiny_config(),
    )
    base.update(kw)
    return TrainConfig(**base)


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    return synthetic_grasps(tmp_path_factory.mktemp("data"))


@pytest.fixture(scope="module")
def teacher(data, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("teacher")
    return Trainer(_cfg(data, out)).train()


def test_teacher_trains_and_writes_a_loadable_model(teacher):
    out = teacher.parent
    m = GraspModel.from_pretrained(teacher)
    assert m.config.kind == "teacher"
    recs = read_jsonl(out / "metrics.jsonl")
    assert [r["step"] for r in recs] == [2, 4, 6, 8]
    assert all(r["loss_noise"] > 0 and r["loss_physics"] >= 0 for r in recs)
    assert (out / "loss.png").stat().st_size > 1000
    assert not torch.equal(m.normalizer.std, torch.ones(33))  # statistics fitted and stored


def test_distillation_makes_a_consistency_model_that_lowers_its_loss_on_batches_it_never_saw(data, teacher, tmp_path):
    trainer = Trainer(_cfg(data, tmp_path, stage="distill", teacher=str(teacher), steps=4))

    def held_out_loss() -> float:
        # batches of seeds the training (seed 0, one generator) never draws, the same before and after
        with torch.no_grad():
            return sum(float(trainer._loss(torch.Generator().manual_seed(1000 + k))[0]) for k in range(4)) / 4

    before = held_out_loss()
    student = trainer.train()
    after = held_out_loss()
    m = GraspModel.from_pretrained(student)
    assert m.config.kind == "consistency"
    assert after < before  # it learnt: the student starts as the teacher, and its objective fell
    recs = read_jsonl(tmp_path / "metrics.jsonl")
    assert "loss_consistency" in recs[-1]
    teacher_weights = GraspModel.from_pretrained(teacher).state_dict()
    assert any(not torch.equal(v, teacher_weights[k]) for k, v in m.state_dict().items() if k in teacher_weights)


RUN = textwrap.dedent(
    """
    import sys, torch
    sys.path.insert(0, {tests!r})
    from tiny import tiny_config
    from evograsp.training import TrainConfig, Trainer
    cfg = TrainConfig(stage="teacher", data_format="grasps", data_root={data!r}, out={out!r}, steps={steps},
                      objects_per_batch=2, grasps_per_object=6, warmup=2, checkpoint_every=5, log_every=1,
                      model=tiny_config())
    torch.set_num_threads(1)
    Trainer(cfg).train()
    """
)


def _script(data, out, steps) -> str:
    return RUN.format(tests=str(TESTS), data=str(data), out=str(out), steps=steps)


@pytest.mark.slow
def test_killed_training_resumes_exactly(data, tmp_path):
    steps = 60
    ref_out, out = tmp_path / "ref", tmp_path / "killed"
    subprocess.run([sys.executable, "-c", _script(data, ref_out, steps)], check=True, capture_output=True)
    proc = subprocess.Popen(
        [sys.executable, "-c", _script(data, out, steps)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    state = out / "checkpoint" / "train_state.pt"
    deadline = time.time() + 120
    while not state.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "training finished before it could be killed"
    assert not (out / "done.json").exists()
    subprocess.run([sys.executable, "-c", _script(data, out, steps)], check=True, capture_output=True)
    a = load_file(str(ref_out / "model" / "model.safetensors"))
    b = load_file(str(out / "model" / "model.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    ref_log, log = read_jsonl(ref_out / "metrics.jsonl"), read_jsonl(out / "metrics.jsonl")
    assert [r["step"] for r in log] == list(range(1, steps + 1))
    assert [r["loss"] for r in log] == [r["loss"] for r in ref_log]


DDP = textwrap.dedent(
    """
    import os, sys, torch, hashlib
    sys.path.insert(0, {tests!r})
    from tiny import tiny_config
    from evograsp.training import TrainConfig, Trainer
    torch.set_num_threads(1)
    cfg = TrainConfig(stage="teacher", data_format="grasps", data_root={data!r}, out={out!r}, steps=4,
                      objects_per_batch=2, grasps_per_object=4, warmup=1, checkpoint_every=2, log_every=1,
                      model=tiny_config())
    tr = Trainer(cfg)
    tr.train()
    h = hashlib.sha256(b"".join(p.detach().numpy().tobytes() for p in tr.model.parameters())).hexdigest()
    open({out!r} + "-rank" + os.environ["RANK"], "w").write(h)
    """
)


@pytest.mark.slow
def test_ddp_two_cpu_processes_stay_in_sync_and_only_rank0_writes(data, tmp_path):
    out = tmp_path / "ddp"
    script = tmp_path / "ddp_train.py"
    script.write_text(DDP.format(tests=str(TESTS), data=str(data), out=str(out)))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", "29517", str(script)],
        check=True,
        capture_output=True,
        env=env,
        timeout=300,
    )
    h0 = (tmp_path / "ddp-rank0").read_text()
    h1 = (tmp_path / "ddp-rank1").read_text()
    assert h0 == h1
    recs = read_jsonl(out / "metrics.jsonl")
    assert [r["step"] for r in recs] == [1, 2, 3, 4]  # one writer: no duplicated records
    assert (out / "model" / "model.safetensors").is_file()


def test_a_training_folder_resumes_only_with_the_settings_it_was_started_with(data, tmp_path):
    from evograsp.errors import InputError

    out = tmp_path / "run"
    Trainer(_cfg(data, out, steps=4)).train()
    with pytest.raises(InputError, match=r"other settings \(lr 0\.0005 → 0\.001\)"):
        Trainer(_cfg(data, out, steps=4, lr=1e-3)).train()
    # how often it logs and checkpoints is not a setting of the result; a fresh start may change anything
    Trainer(_cfg(data, out, steps=4, log_every=1)).train()
    Trainer(_cfg(data, out, steps=4, lr=1e-3)).train(resume=False)
    assert read_jsonl(out / "metrics.jsonl")[-1]["step"] == 4


def test_a_leap_teacher_trains_on_leap_grasps_and_refuses_shadow_ones(data, tmp_path):
    from evograsp.data import GraspSet
    from evograsp.errors import InputError
    from evograsp.hand.registry import get_hand

    shadow = GraspSet.load(data)
    leap = get_hand("leap")
    poses = torch.zeros(len(shadow), leap.pose_dim)
    poses[:, :9] = shadow.poses[:, :9]
    poses[:, 9:] = torch.tensor(leap.open_joints)
    leap_file = tmp_path / "leap.safetensors"
    GraspSet(poses, shadow.object_index, shadow.objects, hand="leap").save(leap_file)
    small = tiny_config().to_dict()
    with pytest.raises(InputError, match="grasps of the leap hand, not the shadow hand"):
        Trainer(_cfg(leap_file, tmp_path / "refused")).train()
    assert not (tmp_path / "refused").exists()
    cfg = _cfg(leap_file, tmp_path / "leap", hand="leap", steps=2, checkpoint_every=2)
    model = GraspModel.from_pretrained(Trainer(cfg).train())
    assert model.config.hand == "leap" and model.config.denoiser.pose_dim == 25
    assert model.config.encoder.__dict__ == small["encoder"]  # the architecture asked for, sized for the hand


@pytest.mark.parametrize("stage", ["teacher", "distill"])
def test_train_option_defaults_are_the_stage_presets(stage):
    """A setting is written once: ``evograsp train STAGE``'s defaults are its preset's, and the config the
    command builds from them is the preset (what a library user gets from ``preset(stage)``)."""
    import typer.main

    from evograsp.commands.train_cmd import train_app
    from evograsp.training.config import PRESETS, preset

    command = typer.main.get_command(train_app).commands[stage]
    defaults = {p.name: p.default for p in command.params}
    for name, value in PRESETS[stage].items():
        if name in defaults:
            assert defaults[name] == value, name
    built = preset(stage, teacher="t" if stage == "distill" else "")
    assert built.warmup == PRESETS[stage].get("warmup", TrainConfig().warmup)
    if stage == "distill":
        assert built.physics == TrainConfig().physics.scaled(defaults["physics_scale"])
