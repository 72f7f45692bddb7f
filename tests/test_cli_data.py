"""``evograsp data check|convert`` and ``evograsp info`` through the CLI: tables, JSON, one-line errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import trimesh

from evograsp.cli import main
from evograsp.data import GraspSet
from evograsp.data.conventions import URDF_JOINT_SIGN, URDF_TO_CANONICAL_ROOT
from evograsp.pose import random_rotations

JSON_KEYS = {"num_grasps", "num_objects", "penetration_mm_median", "contact_ratio", "objects"}
OBJECT_KEYS = {"num_grasps", "penetration_mm_median", "penetration_mm_p95", "contact_ratio", "limit_violations"}


class _Evil:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.mkdir, (str(self.marker),))


def dga_root(root: Path, per_object: int = 3, joints: int = 24) -> Path:
    """A small DexGrasp-Anything layout: two boxes (test) and one (train), random grasps."""
    (root / "meshes").mkdir(parents=True)
    names = {"cube": "test", "slab": "test", "bar": "train"}
    for (name, _), size in zip(names.items(), [(0.5, 0.5, 0.5), (0.8, 0.6, 0.2), (0.2, 0.2, 0.9)]):
        trimesh.creation.box(size).export(root / "meshes" / f"{name}.obj")
    g = torch.Generator().manual_seed(0)
    metadata = []
    for name in names:
        rot = random_rotations(per_object, g)
        root_pos = torch.randn(per_object, 3, generator=g) * 0.05 - (rot @ URDF_TO_CANONICAL_ROOT[:, None])[..., 0]
        for i in range(per_object):
            q = torch.rand(24, generator=g) * 0.3 * URDF_JOINT_SIGN
            metadata.append(
                {
                    "translations": rot[i].T @ root_pos[i],
                    "rotations": rot[i],
                    "joint_positions": q[:joints],
                    "scale": 0.1,
                    "object_name": name,
                }
            )
    torch.save({"info": {"num_per_object": dict.fromkeys(names, per_object)}, "metadata": metadata}, root / "grasps.pt")
    split = {"_test_split": [n for n, s in names.items() if s == "test"], "_train_split": ["bar"]}
    (root / "grasp.json").write_text(json.dumps(split))
    return root


def run_main(capsys, *argv) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str, *words: str) -> None:
    assert code == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("evograsp: error:"), err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_data_check_prints_a_table_and_writes_json(tmp_path, capsys):
    root = dga_root(tmp_path / "dga")
    out_json = tmp_path / "out" / "check.json"
    code, out, err = run_main(capsys, "data", "check", "--format", "dga", "--root", str(root), "--json", str(out_json))
    assert code == 0, err
    assert "| object" in out and "| ALL" in out and "cube" in out and "bar" in out
    res = json.loads(out_json.read_text())
    assert res.keys() >= JSON_KEYS
    assert res["num_grasps"] == 9 and res["num_objects"] == 3 and set(res["objects"]) == {"cube", "slab", "bar"}
    assert all(o.keys() >= OBJECT_KEYS and o["num_grasps"] == 3 for o in res["objects"].values())
    assert res["format"] == "dga" and res["split"] == "all"
    code, out, _ = run_main(capsys, "data", "check", "--format", "dga", "--root", str(root), "--split", "test")
    assert code == 0 and "dga test: 6 grasps, 2 objects" in out


def test_data_check_bad_input_is_one_line(tmp_path, capsys):
    root = dga_root(tmp_path / "dga")
    out_json = tmp_path / "never.json"
    cases = [
        (["--format", "mano", "--root", str(root)], ["unknown dataset format", "multidex, dexgraspnet, dga"]),
        (["--format", "dga", "--root", str(tmp_path / "missing")], ["data root not found"]),
        (["--format", "dga", "--root", str(root), "--split", "val"], ["unknown split"]),
        (["--format", "multidex", "--root", str(root)], ["no MultiDex annotation file"]),
    ]
    for args, words in cases:
        code, _, err = run_main(capsys, "data", "check", *args, "--json", str(out_json))
        assert_one_line_error(code, err, *words)
    assert not out_json.exists()


def test_data_check_refuses_unsafe_or_malformed_files(tmp_path, capsys):
    marker = tmp_path / "pwned"
    evil = tmp_path / "evil"
    evil.mkdir()
    torch.save({"info": {}, "metadata": [_Evil(marker)]}, evil / "grasps.pt")
    code, _, err = run_main(capsys, "data", "check", "--format", "dga", "--root", str(evil))
    assert_one_line_error(code, err, "refused to load")
    assert not marker.exists()
    wrong = dga_root(tmp_path / "wrong", joints=22)
    out = tmp_path / "wrong.safetensors"
    code, _, err = run_main(capsys, "data", "convert", "--format", "dga", "--root", str(wrong), "--out", str(out))
    assert_one_line_error(code, err, "'joint_positions' has shape (22,), expected (24,)")
    assert not out.exists() and not list(tmp_path.glob(".wrong.safetensors*"))


def test_data_convert_writes_a_canonical_file(tmp_path, capsys):
    root = dga_root(tmp_path / "dga")
    out = tmp_path / "grasps.safetensors"
    code, text, err = run_main(
        capsys, "data", "convert", "--format", "dga", "--root", str(root), "--out", str(out), "--split", "train"
    )
    assert code == 0, err
    assert "wrote 3 grasps of 1 objects" in text
    g = GraspSet.load(out)
    assert len(g) == 3 and [o.name for o in g.objects] == ["bar"] and g.objects[0].scale == pytest.approx(0.1)


@pytest.mark.shared
@pytest.mark.slow
def test_data_check_on_real_multidex(multidex_root, tmp_path, capsys):
    out_json = tmp_path / "multidex.json"
    code, out, err = run_main(
        capsys,
        "data",
        "check",
        "--format",
        "multidex",
        "--root",
        str(multidex_root),
        "--split",
        "test",
        "--limit",
        "5",
        "--json",
        str(out_json),
    )
    assert code == 0, err
    res = json.loads(out_json.read_text())
    assert res["num_grasps"] == 50 and res["num_objects"] == 10 and res.keys() >= JSON_KEYS
    assert res["penetration_mm_median"] < 3.0 and res["contact_ratio"] >= 0.9
    assert "contactdb+apple" in out


def test_info(capsys):
    code, out, err = run_main(capsys, "info")
    assert code == 0, err
    assert "evograsp" in out and "mujoco 4.0.0" in out and "24 joints" in out and "robot0:forearm" in out
    assert "data root" in out


def test_real_process_bad_input_exits_2_without_traceback(tmp_path):
    """The installed entry point, in a real process: one line on stderr, exit status 2, nothing written."""
    out_json = tmp_path / "never.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "evograsp.cli",
            "data",
            "check",
            "--format",
            "dga",
            "--root",
            str(tmp_path / "nope"),
            "--json",
            str(out_json),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "EVOGRASP_NO_PROGRESS": "1"},
    )
    assert_one_line_error(proc.returncode, proc.stderr, "data root not found")
    assert proc.stdout == "" and not out_json.exists()
