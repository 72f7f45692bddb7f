"""The canonical grasp pose and rotation utilities (pure, batched PyTorch).

A pose is a vector of 33 numbers, all in the object frame (see docs/FORMAT.md):

==========  =====  ===========================================================
slice       size   meaning
==========  =====  ===========================================================
``[0:3]``   3      translation of the hand root (MJCF ``robot0:forearm``), metres
``[3:9]``   6      rotation 6D: first column then second column of R
``[9:33]``  24     joint angles, radians, in :data:`JOINT_NAMES` order
==========  =====  ===========================================================

``R`` maps hand-root coordinates to object coordinates: ``p_obj = R @ p_root + t``.
"""

from __future__ import annotations

import torch

#: Shadow naming (J1 = distal), the order MultiDex / RealDex / DexGRAB use.
JOINT_NAMES: tuple[str, ...] = (
    "WRJ2", "WRJ1",
    "FFJ4", "FFJ3", "FFJ2", "FFJ1",
    "MFJ4", "MFJ3", "MFJ2", "MFJ1",
    "RFJ4", "RFJ3", "RFJ2", "RFJ1",
    "LFJ5", "LFJ4", "LFJ3", "LFJ2", "LFJ1",
    "THJ5", "THJ4", "THJ3", "THJ2", "THJ1",
)  # fmt: skip
NUM_JOINTS = len(JOINT_NAMES)
POSE_DIM = 3 + 6 + NUM_JOINTS
TRANS = slice(0, 3)
ROT = slice(3, 9)
JOINTS = slice(9, POSE_DIM)


def rot6d_to_matrix(r6: torch.Tensor) -> torch.Tensor:
    """(..., 6) first two columns of R → (..., 3, 3) rotation matrix (Gram–Schmidt)."""
    a1, a2 = r6[..., 0:3], r6[..., 3:6]
    b1 = torch.nn.functional.normalize(a1, dim=-1, eps=1e-8)
    a2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = torch.nn.functional.normalize(a2, dim=-1, eps=1e-8)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def matrix_to_rot6d(rot: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) → (..., 6): first column, then second column."""
    return torch.cat([rot[..., :, 0], rot[..., :, 1]], dim=-1)


def make_pose(trans: torch.Tensor, rot: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
    """Assemble (..., 9 + J) poses from translation (..., 3), rotation matrices (..., 3, 3), joints (..., J)
    (J = 24 for the ShadowHand)."""
    return torch.cat([trans, matrix_to_rot6d(rot), joints], dim=-1)


def split_pose(pose: torch.Tensor, num_joints: int = NUM_JOINTS) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(..., 9 + num_joints) → translation (..., 3), rotation matrix (..., 3, 3), joints (..., num_joints).

    ``num_joints`` defaults to the ShadowHand's 24 (a 33-number pose); another hand passes its own."""
    dim = 9 + num_joints
    if pose.shape[-1] != dim:
        raise ValueError(f"a pose has {dim} numbers, got shape {tuple(pose.shape)}")
    return pose[..., TRANS], rot6d_to_matrix(pose[..., ROT]), pose[..., JOINTS if dim == POSE_DIM else slice(9, None)]


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) unit quaternions (w, x, y, z), MuJoCo's order → (..., 3, 3)."""
    q = torch.nn.functional.normalize(q, dim=-1)
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(q.shape[:-1] + (3, 3))  # fmt: skip


def matrix_to_quat(rot: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) → (..., 4) unit quaternion (w, x, y, z) with w ≥ 0."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = (rot[..., i, :].unbind(-1) for i in range(3))
    tr = m00 + m11 + m22
    cand = torch.stack(
        [
            torch.stack([1 + tr, m21 - m12, m02 - m20, m10 - m01], -1),
            torch.stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], -1),
            torch.stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], -1),
            torch.stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], -1),
        ],
        dim=-2,
    )
    diag = torch.stack([tr, m00, m11, m22], -1)
    best = diag.argmax(-1)
    q = torch.gather(cand, -2, best[..., None, None].expand(best.shape + (1, 4))).squeeze(-2)
    q = torch.nn.functional.normalize(q, dim=-1)
    return torch.where(q[..., :1] < 0, -q, q)


def axis_angle_to_matrix(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rodrigues: unit axes (..., 3) and angles (...) → (..., 3, 3)."""
    x, y, z = axis.unbind(-1)
    c, s = torch.cos(angle), torch.sin(angle)
    C = 1 - c
    return torch.stack(
        [
            c + x * x * C, x * y * C - z * s, x * z * C + y * s,
            y * x * C + z * s, c + y * y * C, y * z * C - x * s,
            z * x * C - y * s, z * y * C + x * s, c + z * z * C,
        ],
        dim=-1,
    ).reshape(angle.shape + (3, 3))  # fmt: skip


def random_rotations(n: int, generator: torch.Generator | None = None, dtype=torch.float32) -> torch.Tensor:
    """(n, 3, 3) rotations uniform on SO(3)."""
    q = torch.randn(n, 4, generator=generator, dtype=dtype)
    return quat_to_matrix(q)
