"""The canonical pose vector and the rotation helpers."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from evograsp.pose import (
    JOINT_NAMES,
    POSE_DIM,
    axis_angle_to_matrix,
    make_pose,
    matrix_to_quat,
    matrix_to_rot6d,
    quat_to_matrix,
    random_rotations,
    rot6d_to_matrix,
    split_pose,
)


def rotations(n=256, seed=0):
    return random_rotations(n, torch.Generator().manual_seed(seed), dtype=torch.float64)


def test_layout():
    assert POSE_DIM == 33 and len(JOINT_NAMES) == 24
    assert JOINT_NAMES[:2] == ("WRJ2", "WRJ1") and JOINT_NAMES[14] == "LFJ5" and JOINT_NAMES[-1] == "THJ1"


def test_random_rotations_are_rotations():
    r = rotations()
    eye = torch.eye(3, dtype=torch.float64).expand_as(r)
    assert torch.allclose(r @ r.transpose(1, 2), eye, atol=1e-12)
    assert torch.allclose(torch.linalg.det(r), torch.ones(len(r), dtype=torch.float64), atol=1e-12)
    assert torch.equal(r, rotations())  # seeded


def test_rot6d_round_trip_and_columns():
    r = rotations()
    r6 = matrix_to_rot6d(r)
    assert torch.equal(r6[:, :3], r[:, :, 0]) and torch.equal(r6[:, 3:], r[:, :, 1])
    assert torch.allclose(rot6d_to_matrix(r6), r, atol=1e-12)
    # Gram-Schmidt: a scaled, skewed 6D input maps to the rotation with the same first column.
    skew = torch.cat([r6[:, :3] * 3.0, r6[:, 3:] * 0.5 + r6[:, :3] * 0.2], 1)
    assert torch.allclose(rot6d_to_matrix(skew), r, atol=1e-12)


def test_quaternions_match_mujoco_and_scipy():
    r = rotations(64)
    q = matrix_to_quat(r)
    assert (q[:, 0] >= 0).all()
    assert torch.allclose(quat_to_matrix(q), r, atol=1e-12)
    for qi, ri in zip(q.numpy(), r.numpy()):
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, qi)
        assert np.allclose(m.reshape(3, 3), ri, atol=1e-12)
    xyzw = Rotation.from_matrix(r.numpy()).as_quat()
    ref = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], 1)
    ref *= np.where(ref[:, :1] < 0, -1, 1)
    assert np.allclose(q.numpy(), ref, atol=1e-12)


@pytest.mark.parametrize("axis", [(1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0), (1.0, 1.0, 0)])
def test_matrix_to_quat_near_half_turns(axis):
    """Trace ≈ -1 (180° turns) is where naive conversions lose precision."""
    a = torch.nn.functional.normalize(torch.tensor(axis, dtype=torch.float64), dim=0)
    angles = torch.tensor([np.pi, np.pi - 1e-7, np.pi - 1e-3], dtype=torch.float64)
    r = axis_angle_to_matrix(a.expand(3, 3), angles)
    assert torch.allclose(quat_to_matrix(matrix_to_quat(r)), r, atol=1e-10)


def test_axis_angle_matches_scipy():
    g = torch.Generator().manual_seed(1)
    axis = torch.nn.functional.normalize(torch.randn(32, 3, generator=g, dtype=torch.float64), dim=-1)
    angle = (torch.rand(32, generator=g, dtype=torch.float64) - 0.5) * 2 * np.pi
    ref = Rotation.from_rotvec((axis * angle[:, None]).numpy()).as_matrix()
    assert np.allclose(axis_angle_to_matrix(axis, angle).numpy(), ref, atol=1e-12)


def test_make_and_split_pose():
    r = rotations(8)
    t = torch.randn(8, 3, dtype=torch.float64)
    q = torch.randn(8, 24, dtype=torch.float64)
    pose = make_pose(t, r, q)
    assert pose.shape == (8, 33)
    t2, r2, q2 = split_pose(pose)
    assert torch.equal(t2, t) and torch.equal(q2, q) and torch.allclose(r2, r, atol=1e-12)
    # batch dimensions are free
    _, r3, _ = split_pose(pose.reshape(2, 4, 33))
    assert r3.shape == (2, 4, 3, 3)


def test_split_pose_refuses_wrong_shape():
    with pytest.raises(ValueError, match="33"):
        split_pose(torch.zeros(4, 32))
