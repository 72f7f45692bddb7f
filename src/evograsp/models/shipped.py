"""The checkpoints shipped inside the package, one folder per hand: ``evograsp/checkpoints/<hand>/<name>/``."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from evograsp.errors import EvograspError

SHIPPED = ("consistency", "teacher")


def shipped_model_path(name: str = "consistency", hand: str = "shadow") -> Path:
    """Folder of a shipped model of ``hand``: ``consistency`` (the default generator) or ``teacher``."""
    from evograsp.hand.registry import get_hand

    if name not in SHIPPED:
        raise EvograspError(f"no shipped model named {name!r} (one of {', '.join(SHIPPED)})")
    desc = get_hand(hand)
    root = resources.files("evograsp") / "checkpoints"
    path = Path(str(root / desc.name / name))
    if not (path / "model.safetensors").is_file():
        raise EvograspError(f"the shipped {desc.name} {name} model is missing from this installation ({path})")
    return path


def load_model(path: str | Path | None = None, hand: str = "shadow"):
    """A model folder, or ``hand``'s shipped consistency model when ``path`` is None."""
    from evograsp.models.grasp_model import GraspModel

    return GraspModel.from_pretrained(shipped_model_path(hand=hand) if path is None else path)
