"""A hand as a batched PyTorch module-free object: FK, joint limits, point sets.

:func:`load_hand` builds the canonical ShadowHand by default and any registered hand by name
(:mod:`evograsp.hand.registry`); the ShadowHand's constants are in :mod:`evograsp.hand.shadow` (and
importable from here too).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import mujoco
import numpy as np
import torch

from evograsp.errors import InputError
from evograsp.hand import geometry
from evograsp.hand.description import CANDIDATE_SAMPLE  # noqa: F401 (read here too)
from evograsp.hand.kinematics import KinematicTree, forward_kinematics
from evograsp.hand.registry import DEFAULT_HAND, HandDescription, get_hand
from evograsp.hand.shadow import FINGERTIP_BODIES, FLEXION_JOINTS, MJCF_JOINT_NAMES, PALM_NORMAL  # noqa: F401 (read here too)
from evograsp.pose import JOINT_NAMES, split_pose


@dataclass(frozen=True)
class HandPoints:
    """Points fixed to links, sorted by body: ``body`` (N,) tree index of each point, ``local`` (N, 3)
    in its body frame, optional ``normal`` (N, 3).

    Keeping each body's points contiguous lets :meth:`apply` transform a block with one batched matmul
    per body, several times faster (forward and backward) than gathering a 3×3 matrix per point.
    """

    body: torch.Tensor
    local: torch.Tensor
    normal: torch.Tensor | None
    blocks: tuple[tuple[int, int], ...]  # (body, count) in storage order

    @staticmethod
    def build(body, local, normal=None, dtype=torch.float32) -> HandPoints:
        body = torch.as_tensor(np.asarray(body), dtype=torch.long)
        order = torch.argsort(body, stable=True)
        body = body[order]
        local = torch.as_tensor(np.asarray(local), dtype=dtype)[order]
        normal = None if normal is None else torch.as_tensor(np.asarray(normal), dtype=dtype)[order]
        counts = torch.bincount(body).tolist()
        return HandPoints(body, local, normal, tuple((b, c) for b, c in enumerate(counts) if c))

    def __len__(self) -> int:
        return int(self.body.shape[0])

    def to(self, dtype=None, device=None) -> HandPoints:
        conv = lambda t: None if t is None else t.to(device=device, dtype=dtype)  # noqa: E731
        return HandPoints(self.body.to(device), conv(self.local), conv(self.normal), self.blocks)

    def apply(self, rot: torch.Tensor, pos: torch.Tensor | None, normals: bool = False) -> torch.Tensor:
        """Points (or normals) under body frames rot (B, nb, 3, 3), pos (B, nb, 3) → (B, N, 3)."""
        src = self.normal if normals else self.local
        if not self.blocks:  # an empty set (a hand with no capsules has no axis spheres)
            return rot.new_zeros(rot.shape[0], 0, 3)
        parts = torch.split(src, [c for _, c in self.blocks])
        # unbind once: one backward op, where a select per block would each build a full zero gradient
        rots = rot.unbind(1)
        poss = None if pos is None else pos.unbind(1)
        out = []
        for (b, _), p in zip(self.blocks, parts):
            x = p @ rots[b].transpose(-1, -2)
            out.append(x if poss is None else x + poss[b][:, None])
        return torch.cat(out, 1)

    def apply_at(self, rot: torch.Tensor, pos: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor) -> torch.Tensor:
        """Object-frame positions (M, 3) of the points ``cols`` (M,) of the grasps ``rows`` (M,) under body
        frames rot (B, nb, 3, 3), pos (B, nb, 3): :meth:`apply` for a sparse set of (grasp, point) pairs,
        so that work and gradients scale with the pairs asked for, not with B × N."""
        body = self.body[cols]
        local = self.local[cols].unsqueeze(-1)
        return (rot[rows, body] @ local).squeeze(-1) + pos[rows, body]


@dataclass(frozen=True)
class HandModel:
    """A hand (the canonical ShadowHand unless built for another). Stateless: every method is a pure
    function of its arguments. Poses are (B, :attr:`pose_dim`): translation 3, rot6d 6, the joints.

    Build it with :func:`load_hand`; move it with :meth:`to`.
    """

    tree: KinematicTree
    joint_lower: torch.Tensor  # (num_joints,)
    joint_upper: torch.Tensor  # (num_joints,)
    surface: HandPoints
    contacts: HandPoints
    keypoints: HandPoints
    keypoint_pairs: torch.Tensor  # (P, 2) index pairs compared by SRF
    spheres: HandPoints  # the centres of the capsules' axis spheres (geometry.capsule_spheres)
    sphere_radius: torch.Tensor  # (S,) their radii, in the order of ``spheres``
    #: the surface points off the capsules (on boxes and meshes): with the spheres, the whole collision
    #: surface, as the projection pushes it out
    uncovered: HandPoints
    geoms: tuple[geometry.Geom, ...] = field(repr=False)

    joint_names: tuple[str, ...] = JOINT_NAMES
    mjcf_joint_names: tuple[str, ...] = MJCF_JOINT_NAMES
    description: HandDescription | None = field(default=None, repr=False)  # None: the ShadowHand's

    def __post_init__(self):
        if self.description is None:
            object.__setattr__(self, "description", get_hand(DEFAULT_HAND))

    @property
    def name(self) -> str:
        return self.description.name

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def pose_dim(self) -> int:
        return 9 + self.num_joints

    @property
    def body_names(self) -> tuple[str, ...]:
        return self.tree.body_names

    @property
    def dtype(self) -> torch.dtype:
        return self.joint_lower.dtype

    @property
    def device(self) -> torch.device:
        return self.joint_lower.device

    def to(self, dtype: torch.dtype | None = None, device: torch.device | str | None = None) -> HandModel:
        return HandModel(
            self.tree.to(dtype, device),
            self.joint_lower.to(device, dtype),
            self.joint_upper.to(device, dtype),
            self.surface.to(dtype, device),
            self.contacts.to(dtype, device),
            self.keypoints.to(dtype, device),
            self.keypoint_pairs.to(device),
            self.spheres.to(dtype, device),
            self.sphere_radius.to(device, dtype),
            self.uncovered.to(dtype, device),
            self.geoms,
            self.joint_names,
            self.mjcf_joint_names,
            self.description,
        )

    def clamp_joints(self, q: torch.Tensor) -> torch.Tensor:
        return torch.minimum(torch.maximum(q, self.joint_lower), self.joint_upper)

    def link_frames(self, pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Frames of all bodies in the object frame: pose (B, pose_dim) → rot (B, nb, 3, 3), pos (B, nb, 3)."""
        t, r, q = split_pose(pose, self.num_joints)
        return forward_kinematics(self.tree, r, t, q)

    def root_placing(self, body: int, rot: torch.Tensor, pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The root pose (rot (B, 3, 3), pos (B, 3)) that puts body ``body`` (a tree index) at ``rot``, ``pos``
        when every joint between the root and that body is at 0 (e.g. a palm pose with the wrist straight)."""
        zero = torch.zeros(1, self.pose_dim, dtype=rot.dtype, device=rot.device)
        zero[0, 3] = zero[0, 7] = 1.0  # identity rot6d
        r0, p0 = self.link_frames(zero)
        root_rot = rot @ r0[0, body].T
        return root_rot, pos - (root_rot @ p0[0, body][:, None])[..., 0]

    def transform(self, pose: torch.Tensor, points: HandPoints, frames=None) -> torch.Tensor:
        """Object-frame positions of link-fixed ``points``: (B, pose_dim) → (B, N, 3)."""
        rot, pos = self.link_frames(pose) if frames is None else frames
        return points.apply(rot, pos)

    def transform_normals(self, pose: torch.Tensor, points: HandPoints, frames=None) -> torch.Tensor:
        rot, _ = self.link_frames(pose) if frames is None else frames
        return points.apply(rot, None, normals=True)

    def surface_points(self, pose: torch.Tensor, frames=None) -> torch.Tensor:
        return self.transform(pose, self.surface, frames)

    def contact_points(self, pose: torch.Tensor, frames=None) -> torch.Tensor:
        return self.transform(pose, self.contacts, frames)

    def sphere_centres(self, pose: torch.Tensor, frames=None) -> torch.Tensor:
        """(B, S, 3) the capsules' axis-sphere centres; their radii are :attr:`sphere_radius`."""
        return self.transform(pose, self.spheres, frames)

    def keypoint_positions(self, pose: torch.Tensor, frames=None) -> torch.Tensor:
        return self.transform(pose, self.keypoints, frames)

    def fingertips(self, pose: torch.Tensor, frames=None) -> torch.Tensor:
        """(B, F, 3) origins of the hand's fingertip bodies (the ShadowHand: its five distal links)."""
        _, pos = self.link_frames(pose) if frames is None else frames
        idx = [self.body_names.index(b) for b in self.description.fingertip_bodies]
        return pos[:, idx]


def finger_groups(hand: HandModel) -> list[torch.Tensor]:
    """Indices of the contact candidates on each finger (the palm's excluded), fingers as the hand's point
    rules tell them (:meth:`~evograsp.hand.description.PointRules.fingers`; the ShadowHand's go by body name,
    ff, lf, mf, rf, th, any other hand's are the subtrees hanging from its root), in the order of their keys."""
    finger = hand.description.point_rules.fingers(hand.body_names, hand.tree.parent)
    of = [finger[b] for b in hand.contacts.body.tolist()]
    keys = sorted({f for f in of if f is not None}, key=str)
    return [torch.tensor([k for k, f in enumerate(of) if f == key]) for key in keys]


def load_hand(
    n_surface: int = 2048, seed: int = 0, dtype: torch.dtype = torch.float32, hand: str | HandDescription = DEFAULT_HAND
) -> HandModel:
    """The hand named ``hand`` (default: the canonical ShadowHand; a :class:`HandDescription` is used as
    given) with ``n_surface`` surface points sampled with ``seed``. Cached by description: however it is
    named (``load_hand()``, ``load_hand(hand="shadow")``, ``hand=get_hand("shadow")``) one hand with the
    same arguments is one model; :func:`build_hand` builds a fresh one."""
    return _cached(n_surface, seed, dtype, get_hand(hand))


@functools.lru_cache(maxsize=16)
def _cached(n_surface: int, seed: int, dtype: torch.dtype, desc: HandDescription) -> HandModel:
    return build_hand(desc, n_surface, seed, dtype)


def build_hand(
    hand: str | HandDescription = DEFAULT_HAND, n_surface: int = 2048, seed: int = 0, dtype: torch.dtype = torch.float32
) -> HandModel:
    """:func:`load_hand` without the cache: the description's MJCF compiled, its tree and joint ranges read,
    its point sets made by its ``point_rules``."""
    desc = get_hand(hand)
    model = mujoco.MjModel.from_xml_string(desc.xml())
    tree = KinematicTree.from_mujoco(model, desc.root_body)
    jids = [model.joint(n).id for n in desc.mjcf_joint_names]
    if sorted(jids) != jids or len(jids) != model.njnt:
        raise InputError(f"hand {desc.name}: the pose's joint order must be the MJCF's and name every joint")
    sets = desc.point_rules.point_sets(desc, model, tree, n_surface, seed)
    kb, kp, mask = sets.keypoints
    kpts = HandPoints.build(kb, kp, None, dtype)
    # the pair mask indexes the keypoints as given: the rules must emit them sorted by body
    assert torch.equal(kpts.body, torch.as_tensor(kb))
    ranges = model.jnt_range[jids]
    sb, sc, sr = geometry.capsule_spheres(sets.geoms)
    order = np.argsort(sb, kind="stable")  # HandPoints sorts by body: the radii follow the same order
    off = ~geometry.on_spheres(*sets.surface[:2], sb, sc, sr)
    return HandModel(
        tree=tree.to(dtype),
        joint_lower=torch.tensor(ranges[:, 0], dtype=dtype),
        joint_upper=torch.tensor(ranges[:, 1], dtype=dtype),
        surface=HandPoints.build(*sets.surface, dtype),
        contacts=HandPoints.build(*sets.contacts, None, dtype),
        keypoints=kpts,
        keypoint_pairs=torch.as_tensor(np.argwhere(mask), dtype=torch.long),
        spheres=HandPoints.build(sb[order], sc[order], None, dtype),
        sphere_radius=torch.as_tensor(sr[order], dtype=dtype),
        uncovered=HandPoints.build(*(np.asarray(a)[off] for a in sets.surface), dtype),
        geoms=tuple(sets.geoms),
        joint_names=desc.joint_names,
        mjcf_joint_names=desc.mjcf_joint_names,
        description=desc,
    )
