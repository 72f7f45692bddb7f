"""The grasp critic: a small network that reads a grasp's contact geometry and predicts whether it holds.

The default pipeline draws three grasps for each one it writes and keeps the best third
(:class:`~evograsp.sampling.GraspSampler`, ``oversample``). Which third is kept decides much of the output's
quality: on DexGraspBench's example objects, of 96 candidates an object, the best possible 32 hold 0.79 of
the time by the rebuilt DexGraspBench test, the 32 first drawn 0.43 and the 32 of least contact gap (how far
each finger is from the surface) 0.53 (docs/GENERATION.md, "The ranking: a critic"). What holds under the
benchmark's pushes depends on where the fingers touch and which way the surface faces there; the critic
reads exactly that, cheaply, from the distance field the projection already has:

- for each of the hand's palmar contact candidates (156 on the ShadowHand): its signed distance to the
  object (clipped to [−1, 3] cm) and the object's surface normal there (the distance's gradient), in the
  hand's root frame (zero beyond 3 cm);
- for each axis sphere of the hand's capsules: its clearance (distance minus radius, clipped the same);
- the joint angles, scaled to [−1, 1] over their limits;
- the object's centre (the mean of its surface points) in the hand's root frame.

An MLP on those (standardised by the training set's statistics, which the checkpoint carries) gives a logit
of "holds by the judge it was trained on". It is trained on candidates of the default pipeline judged in
simulation (:func:`evograsp.training.critic.train_critic`); it knows nothing of the generator, so it ranks
any grasps of its hand. Stateless apart from its weights; batched; no simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from evograsp.bounds import check_number
from evograsp.errors import InputError
from evograsp.hand import HandModel
from evograsp.jsonio import JsonConfig
from evograsp.paths import atomic_write_bytes
from evograsp.pose import rot6d_to_matrix

CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"
#: m: distances are clipped to this range before scaling (further out or deeper carries no more signal)
CLIP = (-0.01, 0.03)


@dataclass(frozen=True)
class CriticConfig(JsonConfig):
    """A critic's shape and what it was trained to predict."""

    hand: str = "shadow"
    #: the feature vector's length (:func:`critic_features` on this hand)
    features: int = 797
    width: int = 256
    dropout: float = 0.2
    #: MLPs trained alike from other seeds, their logits averaged (an ensemble ranks steadier than one)
    members: int = 4
    #: the judge whose verdict (Suc.6) the critic predicts
    protocol: str = "dexgraspbench"

    def __post_init__(self):
        check_number(self.features, "critic features", low=1, integer=True)
        check_number(self.width, "critic width", low=1, integer=True)
        check_number(self.dropout, "critic dropout", low=0.0, high=0.99)
        check_number(self.members, "critic members", low=1, integer=True)


def feature_count(hand: HandModel) -> int:
    """Length of :func:`critic_features` for ``hand``."""
    return 4 * len(hand.contacts) + len(hand.sphere_radius) + hand.num_joints + 3


def object_centre(obj) -> torch.Tensor:
    """(3,) an object's centre as the critic reads it (:func:`critic_features`' ``centres``): the mean of its
    surface points. Training and every ranking take it from here, so the two cannot drift apart."""
    return obj.points.mean(0)


def critic_features(hand: HandModel, poses: torch.Tensor, distance, centres: torch.Tensor) -> torch.Tensor:
    """(B, F) the critic's features (module docstring) of ``poses`` (B, pose_dim) against ``distance`` (a
    signed distance (B, P, 3) → (B, P), differentiable in the points: its gradient gives the normals) and
    ``centres`` (B, 3), each pose's object centre in the object frame."""
    with torch.no_grad():
        frames = hand.link_frames(poses)
        contacts = hand.contact_points(poses, frames)
        spheres = hand.sphere_centres(poses, frames)
    with torch.enable_grad():
        c = contacts.detach().requires_grad_(True)
        d = distance(c)
        (g,) = torch.autograd.grad(d.sum(), c)
    with torch.no_grad():
        normals = g / g.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        # beyond the clip a contact is far from the object: the direction to it carries no grasp
        normals = normals * (d.detach() < CLIP[1])[..., None]
        rot = rot6d_to_matrix(poses[:, 3:9])  # the root's rotation: hand frame → object frame
        normals = torch.einsum("bij,bpi->bpj", rot, normals)  # Rᵀ n
        clearance = distance(spheres) - hand.sphere_radius
        q = poses[:, 9:]
        span = (hand.joint_upper - hand.joint_lower).clamp_min(1e-6)
        joints = 2 * (q - hand.joint_lower) / span - 1
        centre = torch.einsum("bij,bi->bj", rot, centres - poses[:, :3]) * 10  # decimetres: order one
        per_contact = torch.cat([(d.detach().clamp(*CLIP) * 100)[..., None], normals], -1)
        return torch.cat([per_contact.flatten(1), clearance.clamp(*CLIP) * 100, joints, centre], -1).float()


def _mlp(features: int, width: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(features, width),
        nn.GELU(),
        nn.Dropout(dropout),
        nn.Linear(width, width),
        nn.GELU(),
        nn.Dropout(dropout),
        nn.Linear(width, 1),
    )


class GraspCritic(nn.Module):
    """``config.members`` MLPs on :func:`critic_features`; ``forward`` gives their mean logit (B,) (one
    member's with ``member=i``), higher: more likely to hold."""

    def __init__(self, config: CriticConfig):
        super().__init__()
        self.config = config
        self.register_buffer("mean", torch.zeros(config.features))
        self.register_buffer("std", torch.ones(config.features))
        self.members = nn.ModuleList(_mlp(config.features, config.width, config.dropout) for _ in range(config.members))

    def forward(self, features: torch.Tensor, member: int | None = None) -> torch.Tensor:
        x = (features - self.mean) / self.std
        if member is not None:
            return self.members[member](x).squeeze(-1)
        return torch.stack([m(x).squeeze(-1) for m in self.members]).mean(0)

    @torch.no_grad()
    def score(self, hand: HandModel, poses: torch.Tensor, distance, centres: torch.Tensor) -> torch.Tensor:
        """(B,) logits of ``poses`` (see :func:`critic_features` for the arguments); eval mode, no gradient."""
        if hand.name != self.config.hand:
            raise InputError(f"a {self.config.hand} critic cannot rank {hand.name} grasps")
        x = critic_features(hand, poses, distance, centres)
        if x.shape[1] != self.config.features:
            raise InputError(f"the critic reads {self.config.features} features, this hand gives {x.shape[1]}")
        was = self.training
        self.eval()
        try:
            return self(x)
        finally:
            self.train(was)

    def save_pretrained(self, path: str | Path) -> Path:
        from safetensors.torch import save

        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().contiguous().clone() for k, v in self.state_dict().items()}
        atomic_write_bytes(path / WEIGHTS_NAME, save(state, metadata={"format": "evograsp.critic"}))
        self.config.save(path / CONFIG_NAME)
        return path

    @staticmethod
    def from_pretrained(path: str | Path) -> GraspCritic:
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        path = Path(path)
        if not (path / CONFIG_NAME).is_file() or not (path / WEIGHTS_NAME).is_file():
            raise InputError(f"{path} is not a critic folder (needs {CONFIG_NAME} and {WEIGHTS_NAME})")
        config = CriticConfig.load(path / CONFIG_NAME)
        with torch.random.fork_rng(devices=[]):
            critic = GraspCritic(config)
        try:
            state = load_file(str(path / WEIGHTS_NAME))
        except (SafetensorError, OSError, ValueError) as e:
            raise InputError(f"{path / WEIGHTS_NAME}: unreadable safetensors file ({str(e).splitlines()[0]})") from None
        own = critic.state_dict()
        if set(state) != set(own) or any(state[k].shape != own[k].shape for k in own):
            raise InputError(f"{path}: weights do not match config.json (a checkpoint of another critic config?)")
        if any(not torch.isfinite(v).all() for v in state.values()):
            raise InputError(f"{path}: the critic's weights hold NaN or infinite values")
        critic.load_state_dict(state)
        return critic.eval()
