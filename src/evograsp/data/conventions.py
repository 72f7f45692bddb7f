"""How the benchmark datasets' hands map onto the canonical hand (derivations in docs/FORMAT.md).

MultiDex / DexGrasp-Anything poses are for the ``sr_grasp_description`` URDF (root ``forearm``,
Shadow naming, J1 = distal). Its joints map one-to-one, in order, onto ours; four point the other
way. Its wrist joint WRJ2 sits at (0, -0.010, 0.213) in its root frame, ours (MJCF WRJ1) at
(0, 0, 0.256); below the wrist the chains agree, so moving the root by the difference gives the same
palm for any wrist angle.

DexGraspNet poses are for the MJCF palm without forearm and wrist (wrist angles 0).
"""

from __future__ import annotations

import torch

from evograsp.pose import JOINT_NAMES

#: multiply URDF joint angles by this to get canonical ones (the URDF axes of these joints are flipped).
URDF_JOINT_SIGN = torch.tensor([-1.0 if n in ("FFJ4", "MFJ4", "THJ2", "THJ1") else 1.0 for n in JOINT_NAMES])
#: canonical root = URDF root + R @ this (metres, in the hand's root frame).
URDF_TO_CANONICAL_ROOT = torch.tensor([0.0, -0.010, 0.213 - 0.256])
#: the MJCF palm's origin in the canonical root frame when the wrist angles are 0.
PALM_IN_ROOT = torch.tensor([0.0, 0.0, 0.256 + 0.034])


def urdf_to_canonical(
    rot: torch.Tensor, trans: torch.Tensor, q_urdf: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """URDF-hand pose (rot (B, 3, 3), trans (B, 3), joints (B, 24)) → canonical (rot, trans, joints)."""
    t = trans + (rot @ URDF_TO_CANONICAL_ROOT.to(rot)[:, None])[..., 0]
    return rot, t, q_urdf * URDF_JOINT_SIGN.to(q_urdf)


def palm_to_canonical(rot: torch.Tensor, palm_pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """MJCF palm pose (wrist angles 0) → canonical root (rot, trans)."""
    return rot, palm_pos - (rot @ PALM_IN_ROOT.to(rot)[:, None])[..., 0]
