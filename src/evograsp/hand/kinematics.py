"""Batched, differentiable, stateless forward kinematics of a MuJoCo kinematic tree in PyTorch.

We read the tree from MuJoCo's *compiled* model (so defaults, ``euler``/``axisangle`` and mesh
re-centring are resolved exactly as MuJoCo resolves them) rather than re-parsing MJCF. We do not use
pytorch_kinematics: 0.10.0 fails to parse MJCF under MuJoCo 4 (its joint-type map is keyed by enums),
and the ~60 lines below are all a chain of hinges needs.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from evograsp.pose import axis_angle_to_matrix, quat_to_matrix


@dataclass(frozen=True)
class KinematicTree:
    """The bodies below the root, in topological order (parents before children).

    Index 0 is the root body; ``parent[i] < i`` for ``i > 0``. Each body has at most one hinge,
    ``joint[i]`` (index into the joint vector, -1 for a fixed body).
    """

    body_names: tuple[str, ...]
    parent: tuple[int, ...]
    offset_pos: torch.Tensor  # (nb, 3) body origin in the parent frame
    offset_rot: torch.Tensor  # (nb, 3, 3) body orientation in the parent frame
    joint: tuple[int, ...]
    joint_axis: torch.Tensor  # (nj, 3) hinge axis in its body frame
    joint_anchor: torch.Tensor  # (nj, 3) hinge anchor in its body frame

    @staticmethod
    def from_mujoco(model: mujoco.MjModel, root: str, dtype=torch.float64) -> KinematicTree:
        root_id = model.body(root).id
        ids = [root_id]
        for b in range(root_id + 1, model.nbody):
            if model.body_parentid[b] in ids:
                ids.append(b)
        index = {b: i for i, b in enumerate(ids)}
        for b in ids:
            if model.body_jntnum[b] > 1:
                raise ValueError(
                    f"body {model.body(b).name} has {model.body_jntnum[b]} joints; one hinge per body is supported"
                )
            if model.body_jntnum[b] == 1 and model.jnt_type[model.body_jntadr[b]] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"joint {model.joint(model.body_jntadr[b]).name} is not a hinge")
        # The tree's joint vector follows MuJoCo's joint order.
        sorted_j = sorted(int(model.body_jntadr[b]) for b in ids if model.body_jntnum[b] == 1)
        order = {j: k for k, j in enumerate(sorted_j)}
        joint = [order[int(model.body_jntadr[b])] if model.body_jntnum[b] == 1 else -1 for b in ids]
        return KinematicTree(
            body_names=tuple(model.body(b).name for b in ids),
            parent=tuple(-1 if b == root_id else index[model.body_parentid[b]] for b in ids),
            offset_pos=torch.tensor(np.array([model.body_pos[b] for b in ids]), dtype=dtype),
            offset_rot=quat_to_matrix(torch.tensor(np.array([model.body_quat[b] for b in ids]), dtype=dtype)),
            joint=tuple(joint),
            joint_axis=torch.tensor(np.array([model.jnt_axis[j] for j in sorted_j]), dtype=dtype),
            joint_anchor=torch.tensor(np.array([model.jnt_pos[j] for j in sorted_j]), dtype=dtype),
        )

    def to(self, dtype: torch.dtype | None = None, device: torch.device | str | None = None) -> KinematicTree:

        def conv(t):
            return t.to(device=device, dtype=dtype)

        return KinematicTree(
            self.body_names,
            self.parent,
            conv(self.offset_pos),
            conv(self.offset_rot),
            self.joint,
            conv(self.joint_axis),
            conv(self.joint_anchor),
        )


@functools.lru_cache(maxsize=16)
def _levels(parent: tuple[int, ...]) -> tuple[tuple[tuple[torch.Tensor, torch.Tensor | None], ...], torch.Tensor]:
    """The tree by depth: per level (its bodies, each one's parent's position in the level above), and
    the permutation from level order back to body order."""
    depth: list[int] = []
    for p in parent:
        depth.append(0 if p < 0 else depth[p] + 1)
    at: dict[int, int] = {}
    levels, order = [], []
    for d in range(max(depth) + 1):
        bodies = [i for i, di in enumerate(depth) if di == d]
        parents = None if d == 0 else torch.tensor([at[parent[i]] for i in bodies])
        at.update({b: k for k, b in enumerate(bodies)})
        levels.append((torch.tensor(bodies), parents))
        order += bodies
    return tuple(levels), torch.argsort(torch.tensor(order))


def forward_kinematics(
    tree: KinematicTree, root_rot: torch.Tensor, root_pos: torch.Tensor, q: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """World frames of every body of ``tree``.

    Args:
        root_rot: (B, 3, 3) orientation of the root body.
        root_pos: (B, 3) position of the root body.
        q: (B, nj) joint angles in the tree's joint order.

    Returns:
        rot (B, nb, 3, 3), pos (B, nb, 3).

    All bodies at one depth are computed together (8 levels for the hand instead of 25 bodies),
    which cuts the number of autograd operations, the main cost at a few hundred grasps.
    """
    levels, back = _levels(tree.parent)
    joint_rot = axis_angle_to_matrix(tree.joint_axis.expand(q.shape + (3,)), q)  # (B, nj, 3, 3)
    # a fixed body's "joint" is the identity, appended after the real ones
    eye = torch.eye(3, dtype=joint_rot.dtype, device=joint_rot.device).expand(q.shape[0], 1, 3, 3)
    joint_rot = torch.cat([joint_rot, eye], 1)
    joint_of = torch.tensor([j if j >= 0 else q.shape[-1] for j in tree.joint])
    anchors = torch.cat([tree.joint_anchor, tree.joint_anchor.new_zeros(1, 3)])
    with_anchor = bool((tree.joint_anchor != 0).any())
    rots, poss = [], []
    for bodies, parents in levels:
        pr = root_rot[:, None] if parents is None else rots[-1].index_select(1, parents)
        pt = root_pos[:, None] if parents is None else poss[-1].index_select(1, parents)
        r = pr @ tree.offset_rot[bodies]
        t = pt + (pr @ tree.offset_pos[bodies][..., None])[..., 0]
        j = joint_of[bodies]
        jr = joint_rot.index_select(1, j)
        if with_anchor:  # rotate about the anchor: x -> a + Rj (x - a)
            a = anchors[j]
            t = t + (r @ (a - (jr @ a[..., None])[..., 0])[..., None])[..., 0]
        rots.append(r @ jr)
        poss.append(t)
    return torch.cat(rots, 1).index_select(1, back), torch.cat(poss, 1).index_select(1, back)
