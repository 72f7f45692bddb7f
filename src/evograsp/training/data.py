"""Training data: objects with their conditioning, canonical poses, and deterministic batches.

A batch is a pure function of (seed, step, rank): resuming at a step reproduces exactly the batches
an uninterrupted run would have drawn, and DDP ranks draw different ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from evograsp.console import progress
from evograsp.data import GraspSet
from evograsp.models import ModelConfig, ObjectBatch, batch_objects
from evograsp.objects import GraspObject, load_object
from evograsp.objects.sdf import SDFBank
from evograsp.pose import ROT, TRANS, make_pose, random_rotations, rot6d_to_matrix


def batch_generator(seed: int, step: int, rank: int = 0, salt: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed((seed * 1_000_003 + step * 7919 + rank * 104_729 + salt) % (2**63 - 1))


def rotate_poses(poses: torch.Tensor, rot: torch.Tensor) -> torch.Tensor:
    """Apply object-frame rotations rot (B, 3, 3) to canonical poses (B, 33) about the frame origin."""
    r = rot6d_to_matrix(poses[:, ROT])
    t = (rot @ poses[:, TRANS, None])[..., 0]
    return make_pose(t, rot @ r, poses[:, 9:])


@dataclass
class TrainBatch:
    poses: torch.Tensor  # (B, 33) canonical, in the (rotated) object frames
    obj_index: torch.Tensor  # (B,) into ``objects`` of this batch
    global_index: torch.Tensor  # (B,) into the dataset's objects (for the SDF bank)
    objects: ObjectBatch  # the batch's objects, rotated
    rotations: torch.Tensor  # (n_obj, 3, 3) per batch object
    object_ids: torch.Tensor  # (n_obj,) dataset object index of each batch object


class GraspTrainData:
    """Objects (loaded once, conditioning precomputed) and their grasps."""

    def __init__(self, grasps: GraspSet, model_cfg: ModelConfig, pose_noise: float = 0.0, noise_seed: int = 0):
        self.grasps = grasps
        self.objects: list[GraspObject] = [
            load_object(o.mesh, o.scale, name=o.name)
            for o in progress(grasps.objects, desc="loading objects", unit="obj")
        ]
        self.conditioning = batch_objects(self.objects, model_cfg)
        self.sdf = SDFBank([o.sdf for o in self.objects])
        self.poses = grasps.poses.clone()
        if pose_noise > 0:
            self.poses = degrade_poses(self.poses, pose_noise, noise_seed)
        self.members = [grasps.indices_of(k) for k in range(len(grasps.objects))]
        counts = torch.tensor([len(m) for m in self.members], dtype=torch.float64)
        # objects drawn ∝ sqrt(count): rare objects are seen, common ones not drowned out
        self.object_weights = counts.sqrt() / counts.sqrt().sum()

    def __len__(self) -> int:
        return len(self.poses)

    def centroids_of(self, global_index: torch.Tensor) -> torch.Tensor:
        return self.conditioning.centroids[global_index]

    def sample(self, gen: torch.Generator, n_objects: int, per_object: int, augment: bool = True) -> TrainBatch:
        n_objects = min(n_objects, len(self.objects))
        ids = torch.multinomial(self.object_weights, n_objects, replacement=False, generator=gen)
        rows, local, glob = [], [], []
        for j, k in enumerate(ids.tolist()):
            m = self.members[k]
            pick = m[torch.randint(len(m), (per_object,), generator=gen)]
            rows.append(pick)
            local.append(torch.full((per_object,), j))
            glob.append(torch.full((per_object,), k))
        rows, local, glob = torch.cat(rows), torch.cat(local), torch.cat(glob)
        rot = random_rotations(n_objects, gen) if augment else torch.eye(3).expand(n_objects, 3, 3).clone()
        poses = rotate_poses(self.poses[rows], rot[local])
        return TrainBatch(poses, local, glob, self.conditioning.select(ids).rotated(rot), rot, ids)

    def all_poses_rotated(self, gen: torch.Generator, copies: int = 4) -> tuple[torch.Tensor, torch.Tensor]:
        """Poses under ``copies`` random rotations each, with matching rotated centroids (normaliser fitting)."""
        idx = self.grasps.object_index
        ps, cs = [], []
        for _ in range(copies):
            rot = random_rotations(len(self.poses), gen)
            ps.append(rotate_poses(self.poses, rot))
            cs.append((rot @ self.conditioning.centroids[idx][..., None])[..., 0])
        return torch.cat(ps), torch.cat(cs)


def degrade_poses(
    poses: torch.Tensor, sigma: float, seed: int, pivot: tuple[float, float, float] = (0.01, -0.03, 0.35)
) -> torch.Tensor:
    """The paper's deliberately weak start: Gaussian noise on the hand poses — translation σ·5 cm,
    rotation σ·0.5 rad about a random axis through ``pivot`` (a point in front of the palm, in the
    root frame, so the hand turns in place rather than swinging on the forearm), joints σ·0.5 rad."""
    from evograsp.pose import axis_angle_to_matrix

    gen = torch.Generator().manual_seed(seed)
    n = len(poses)
    c = torch.tensor(pivot, dtype=poses.dtype)
    r0 = rot6d_to_matrix(poses[:, ROT])
    centre = poses[:, TRANS] + (r0 @ c[:, None])[..., 0]
    axis = torch.nn.functional.normalize(torch.randn(n, 3, generator=gen), dim=-1)
    ang = torch.randn(n, generator=gen) * 0.5 * sigma
    r = axis_angle_to_matrix(axis, ang) @ r0
    centre = centre + torch.randn(n, 3, generator=gen) * 0.05 * sigma
    q = poses[:, 9:] + torch.randn(n, 24, generator=gen) * 0.5 * sigma
    return make_pose(centre - (r @ c[:, None])[..., 0], r, q)
