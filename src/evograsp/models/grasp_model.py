"""A grasp generation model: object encoder + pose denoiser + pose normaliser, saved as a folder
with ``config.json`` and ``model.safetensors`` (:meth:`GraspModel.save_pretrained` /
:meth:`GraspModel.from_pretrained`). Teacher and consistency model share the architecture; the
config's ``kind`` says which one a checkpoint is.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save
from torch import nn

from evograsp.errors import InputError
from evograsp.models.config import ModelConfig
from evograsp.models.denoiser import Denoiser
from evograsp.models.encoder import PointEncoder, PointIndex, build_point_index
from evograsp.models.normalizer import PoseNormalizer
from evograsp.objects import GraspObject
from evograsp.paths import atomic_write_bytes

CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"


@dataclass
class ObjectBatch:
    """Conditioning for a set of objects: centred clouds (n, N, 6), centroids (n, 3), gather indices."""

    clouds: torch.Tensor
    centroids: torch.Tensor
    index: PointIndex

    def select(self, ids: torch.Tensor) -> ObjectBatch:
        """The objects ``ids`` of this batch, in that order."""
        return ObjectBatch(self.clouds[ids], self.centroids[ids], self.index.select(ids))

    def rotated(self, rot: torch.Tensor) -> ObjectBatch:
        """The same objects rotated by rot (n, 3, 3) about their centroids (augmentation)."""
        xyz = self.clouds[..., :3] @ rot.transpose(1, 2)
        nrm = self.clouds[..., 3:] @ rot.transpose(1, 2)
        return ObjectBatch(torch.cat([xyz, nrm], -1), (rot @ self.centroids[..., None])[..., 0], self.index)


def prepare_object(obj: GraspObject, model_cfg: ModelConfig) -> tuple[torch.Tensor, torch.Tensor, PointIndex]:
    """(centred cloud (N, 6), centroid (3,), index) of one object."""
    pts = obj.points[: model_cfg.encoder.num_points]
    if len(pts) < model_cfg.encoder.num_points:
        raise InputError(f"{obj.name}: {len(pts)} points, the model needs {model_cfg.encoder.num_points}")
    centroid = pts.mean(0)
    cloud = torch.cat([pts - centroid, obj.normals[: len(pts)]], -1)
    return cloud, centroid, build_point_index(cloud[:, :3], model_cfg.encoder)


def batch_objects(objs: list[GraspObject], model_cfg: ModelConfig, cache: dict | None = None) -> ObjectBatch:
    """Stack objects' conditioning; ``cache`` (keyed by object key) avoids recomputing FPS/kNN."""
    items = []
    for o in objs:
        if cache is not None and o.key in cache:
            items.append(cache[o.key])
            continue
        item = prepare_object(o, model_cfg)
        if cache is not None:
            cache[o.key] = item
        items.append(item)
    return ObjectBatch(
        torch.stack([i[0] for i in items]), torch.stack([i[1] for i in items]), PointIndex.stack([i[2] for i in items])
    )


class GraspModel(nn.Module):
    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        self.encoder = PointEncoder(config.encoder)
        self.denoiser = Denoiser(config.denoiser)
        self.normalizer = PoseNormalizer(config.anchor_offset, config.denoiser.pose_dim)

    def encode(self, objects: ObjectBatch) -> torch.Tensor:
        """Object tokens (n_obj, M, width)."""
        return self.encoder(objects.clouds, objects.index)

    def forward(self, x: torch.Tensor, t: torch.Tensor, tokens: torch.Tensor, obj_index: torch.Tensor) -> torch.Tensor:
        """Predicted noise ε for normalised noisy poses x (B, 33) at timesteps t (B,)."""
        return self.denoiser(x, t, tokens, obj_index)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    # ---- checkpoints -------------------------------------------------------------------------
    def save_pretrained(self, path: str | Path, dtype: torch.dtype = torch.float32) -> Path:
        """Write ``config.json`` + ``model.safetensors`` (``dtype=torch.float16`` halves the size)."""
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        state = {
            k: v.detach().to(dtype if v.is_floating_point() else v.dtype).contiguous().clone()
            for k, v in self.state_dict().items()
        }
        data = save(state, metadata={"format": "evograsp.model", "kind": self.config.kind})
        atomic_write_bytes(path / WEIGHTS_NAME, data)
        self.config.save(path / CONFIG_NAME)
        return path

    @staticmethod
    def from_pretrained(path: str | Path, map_location: str | torch.device = "cpu") -> GraspModel:
        path = Path(path)
        if not (path / CONFIG_NAME).is_file() or not (path / WEIGHTS_NAME).is_file():
            raise InputError(f"{path} is not a model folder (needs {CONFIG_NAME} and {WEIGHTS_NAME})")
        config = ModelConfig.load(path / CONFIG_NAME)
        with torch.random.fork_rng(devices=[]):  # the initial weights are overwritten: leave the caller's RNG alone
            model = GraspModel(config)
        try:
            state = load_file(str(path / WEIGHTS_NAME), device=str(map_location))
        except (SafetensorError, OSError, ValueError) as e:
            raise InputError(
                f"{path / WEIGHTS_NAME}: unreadable or truncated safetensors file ({str(e).splitlines()[0]})"
            ) from None
        own = model.state_dict()
        missing = sorted(set(own) - set(state))
        unexpected = sorted(set(state) - set(own))
        wrong = sorted(k for k in set(own) & set(state) if own[k].shape != state[k].shape)
        if missing or unexpected or wrong:
            detail = (
                f"{len(missing)} missing, {len(unexpected)} unexpected, {len(wrong)} with other shapes"
                f" (e.g. {(missing + unexpected + wrong)[0]})"
            )
            raise InputError(
                f"{path}: weights do not match config.json ({detail}): a checkpoint of another model config?"
            )
        bad = sorted(k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all())
        if bad:
            raise InputError(
                f"{path / WEIGHTS_NAME}: {len(bad)} weight tensors hold NaN or infinite values (e.g. {bad[0]}): "
                "the model diverged or the file is damaged; use an earlier checkpoint or retrain"
            )
        model.load_state_dict({k: v.to(own[k].dtype) for k, v in state.items()})
        return model.eval()
