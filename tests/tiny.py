"""Tiny models, primitive objects and synthetic grasp files for fast tests (no real data needed)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch
import trimesh

from evograsp.data import GraspSet, ObjectRef
from evograsp.hand import load_hand
from evograsp.models import GraspModel, ModelConfig
from evograsp.pose import make_pose, random_rotations

#: the tiny models' widths (any hand's: the pose length comes from the hand)
TINY_ENCODER = dict(
    level1_centres=32,
    level1_neighbours=8,
    level1_width=16,
    num_tokens=8,
    level2_neighbours=4,
    level2_width=16,
    width=32,
    self_attention_layers=1,
    heads=2,
)
TINY_DENOISER = dict(width=32, blocks=2, heads=2, mlp_ratio=2, time_embedding=16)


def tiny_config(kind: str = "teacher", hand: str = "shadow") -> ModelConfig:
    return ModelConfig.for_hand(hand, kind=kind, encoder=TINY_ENCODER, denoiser=TINY_DENOISER)


def tiny_model(kind: str = "teacher", seed: int = 0, hand: str = "shadow") -> GraspModel:
    torch.manual_seed(seed)
    m = GraspModel(tiny_config(kind, hand))
    torch.nn.init.normal_(m.denoiser.out.weight, std=0.02)  # zero-init output would make every test trivial
    return m


def write_meshes(folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, mesh in (
        ("box", trimesh.creation.box((0.06, 0.05, 0.08))),
        ("cylinder", trimesh.creation.cylinder(radius=0.03, height=0.1, sections=24)),
    ):
        p = folder / f"{name}.stl"
        mesh.export(p)
        paths.append(p)
    return paths


def synthetic_grasps(folder: Path, per_object: int = 12, seed: int = 0) -> Path:
    """A canonical grasp file with random (not physically good) hand poses around two primitives."""
    meshes = write_meshes(folder / "meshes")
    hand = load_hand()
    gen = torch.Generator().manual_seed(seed)
    poses, index = [], []
    for k, _ in enumerate(meshes):
        rot = random_rotations(per_object, gen)
        anchor = torch.randn(per_object, 3, generator=gen) * 0.01
        trans = anchor - (rot @ torch.tensor([0.01, -0.03, 0.35])[:, None])[..., 0]
        q = hand.joint_lower + (hand.joint_upper - hand.joint_lower) * torch.rand(per_object, 24, generator=gen)
        poses.append(make_pose(trans, rot, q))
        index.append(torch.full((per_object,), k))
    gs = GraspSet(torch.cat(poses), torch.cat(index), [ObjectRef(m.stem, str(m), 1.0) for m in meshes])
    return gs.save(folder / "grasps.safetensors")


def judged(n: int, **over) -> SimpleNamespace:
    """A stand-in for an ObjectResult of n grasps that all hold still, touch lightly, are admissible."""
    from evograsp.sim import get_protocol

    res = dict(
        protocol=get_protocol("v2"),
        suc6=np.ones(n, bool),
        suc1=np.ones(n, bool),
        directions=np.ones((n, 6), bool),
        displacement_mm=np.full((n, 6), 1.0),
        rotation_deg=np.full((n, 6), 1.0),
        pen_mm=np.full(n, 1.0),
        squeeze_drift_mm=np.zeros(n),
        approach_drift_mm=np.zeros(n),
        admissible=np.ones(n, bool),
        valid=np.ones(n, bool),
        unstable=np.zeros(n, bool),
    )
    for k, v in over.items():
        res[k] = np.asarray(v)
    return SimpleNamespace(**res)


def one_line_error(capsys) -> str:
    """The command's stderr, asserted to be one line with no traceback (how bad input is refused)."""
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err and "Traceback" not in err, err
    return err
