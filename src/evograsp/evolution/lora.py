"""LoRA adapters (peft) on the denoiser's attention projections.

The reference policy of HPO is the same network with the adapter disabled — no second copy. An
adapter folder is peft's (``adapter_config.json`` + ``adapter_model.safetensors``) plus
``evograsp_adapter.json`` recording the base checkpoint it belongs to (path and SHA-256 of its
weights), which :func:`load_adapter` checks.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

import torch
from peft import LoraConfig, PeftModel, get_peft_model

from evograsp.errors import InputError
from evograsp.evolution.config import LoraSettings
from evograsp.jsonio import dumps
from evograsp.models import GraspModel
from evograsp.models.grasp_model import WEIGHTS_NAME
from evograsp.paths import atomic_write_text

#: the denoiser's cross-attention projections
TARGET_MODULES = r".*denoiser\.cross\.\d+\.attn\.(to_q|to_k|to_v|to_out)"
RECORD = "evograsp_adapter.json"


def weights_digest(model_dir: str | Path) -> str:
    h = hashlib.sha256()
    with open(Path(model_dir) / WEIGHTS_NAME, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


class AdaptedModel:
    """A base :class:`GraspModel` with one LoRA adapter; ``policy`` is the adapted network,
    ``reference()`` a context in which the same network runs without the adapter."""

    def __init__(
        self,
        base: GraspModel,
        base_path: str | Path,
        settings: LoraSettings = LoraSettings(),
        peft_model: PeftModel | None = None,
        seed: int = 0,
    ):
        if base.config.kind != "consistency":
            raise InputError("HPO finetunes a consistency model (got a teacher)")
        self.base_path = str(base_path)
        self.settings = settings
        if peft_model is None:
            # peft draws A's initial weights from torch's global generator: seed it (and restore it after)
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                peft_model = get_peft_model(
                    base,
                    LoraConfig(
                        r=settings.rank,
                        lora_alpha=settings.alpha,
                        lora_dropout=settings.dropout,
                        target_modules=TARGET_MODULES,
                        init_lora_weights=True,
                    ),
                )
        self.peft = peft_model

    @property
    def model(self) -> GraspModel:
        """The wrapped base model (its Linear layers carry the adapter)."""
        return self.peft.get_base_model()

    def __call__(self, *args):
        return self.model(*args)

    def trainable_parameters(self) -> list[torch.nn.Parameter]:
        return [p for p in self.peft.parameters() if p.requires_grad]

    def reference(self):
        """Context manager: the base policy (adapter disabled)."""
        return self.peft.disable_adapter()

    def train(self, mode: bool = True):
        self.peft.train(mode)
        return self

    def eval(self):
        return self.train(False)

    def save(self, path: str | Path, info: dict | None = None) -> Path:
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        self.peft.save_pretrained(str(path))
        record = {
            "base_model": self.base_path,
            "base_sha256": weights_digest(self.base_path),
            "lora": asdict(self.settings),
            **(info or {}),
        }
        atomic_write_text(path / RECORD, dumps(record, indent=2) + "\n")
        return path

    def merged(self) -> GraspModel:
        """A plain :class:`GraspModel` with the adapter merged into its weights (a copy)."""
        import copy

        return copy.deepcopy(self.peft).merge_and_unload()

    def export_merged(self, out: str | Path, dtype: torch.dtype = torch.float32) -> Path:
        return self.merged().save_pretrained(out, dtype=dtype)


def load_adapter(base_path: str | Path, adapter_path: str | Path, trainable: bool = True) -> AdaptedModel:
    """Load a base model and one of its saved adapters (refusing an adapter of another base)."""
    adapter_path = Path(adapter_path)
    rec_file = adapter_path / RECORD
    if not rec_file.is_file():
        raise InputError(f"{adapter_path} is not an evograsp adapter folder (no {RECORD})")
    record = json.loads(rec_file.read_text())
    digest = weights_digest(base_path)
    if record.get("base_sha256") != digest:
        raise InputError(f"adapter {adapter_path} belongs to another base model ({record.get('base_model')})")
    base = GraspModel.from_pretrained(base_path)
    peft_model = PeftModel.from_pretrained(base, str(adapter_path), is_trainable=trainable)
    return AdaptedModel(base, base_path, LoraSettings(**record.get("lora", {})), peft_model)
