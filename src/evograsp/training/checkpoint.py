"""Training checkpoints that resume exactly: weights (safetensors) + optimizer/LR/RNG/step
(``train_state.pt``, loaded with ``weights_only=True``; batches and noise come from generators
seeded by the step, so the global torch RNG is the only other state), written to a temporary folder and renamed."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from evograsp.data.safe_torch import load_pt
from evograsp.errors import InputError

CHECKPOINT_DIR = "checkpoint"


def save_training_checkpoint(
    out: Path, step: int, modules: dict[str, torch.nn.Module], optimizer, lr_sched, extra: dict
) -> Path:
    out = Path(out)
    tmp = out / f".{CHECKPOINT_DIR}.tmp"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    for name, m in modules.items():
        save_file(
            {k: v.detach().contiguous().clone() for k, v in m.state_dict().items()}, str(tmp / f"{name}.safetensors")
        )
    state = {
        "step": step,
        "optimizer": optimizer.state_dict(),
        "lr_scheduler": lr_sched.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "extra": extra,
    }
    torch.save(state, tmp / "train_state.pt")
    if hasattr(modules["model"], "config"):
        # the folder doubles as a loadable model (GraspModel.from_pretrained) for monitoring
        modules["model"].config.save(tmp / "config.json")
    final = out / CHECKPOINT_DIR
    old = out / f".{CHECKPOINT_DIR}.old"
    if final.exists():
        if old.exists():
            shutil.rmtree(old)
        os.replace(final, old)
    os.replace(tmp, final)
    if old.exists():
        shutil.rmtree(old)
    return final


def load_training_checkpoint(out: Path, modules: dict[str, torch.nn.Module], optimizer, lr_sched) -> dict | None:
    """Restore into ``modules``/``optimizer``/``lr_sched``; returns the saved state or None if there is none."""
    ckpt = Path(out) / CHECKPOINT_DIR
    if not (ckpt / "train_state.pt").is_file():
        old = Path(out) / f".{CHECKPOINT_DIR}.old"  # killed between the two renames
        if (old / "train_state.pt").is_file():
            ckpt = old
        else:
            return None
    try:
        for name, m in modules.items():
            m.load_state_dict(load_file(str(ckpt / f"{name}.safetensors")))
        state = load_pt(ckpt / "train_state.pt")
        optimizer.load_state_dict(state["optimizer"])
        lr_sched.load_state_dict(state["lr_scheduler"])
        torch.set_rng_state(state["torch_rng"])
        int(state["step"])
    except (InputError, SafetensorError, OSError, RuntimeError, KeyError, TypeError, ValueError) as e:
        detail = " ".join(str(e).split())[:160]
        raise InputError(
            f"{ckpt}: the checkpoint to resume from is damaged ({type(e).__name__}: {detail}); "
            "pass --fresh to start over, or restore the folder"
        ) from None
    return state
