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


def shipped_critic_path(hand: str = "shadow") -> Path | None:
    """Folder of ``hand``'s shipped grasp critic (``checkpoints/<hand>/critic``), None where it ships none."""
    from evograsp.hand.registry import get_hand

    path = Path(str(resources.files("evograsp") / "checkpoints" / get_hand(hand).name / "critic"))
    return path if (path / "model.safetensors").is_file() else None


def load_critic(path: str | Path | None = None, hand: str = "shadow"):
    """A critic folder, or ``hand``'s shipped critic when ``path`` is None (an error where it ships none)."""
    from evograsp.models.critic import GraspCritic

    if path is None:
        path = shipped_critic_path(hand)
        if path is None:
            raise EvograspError(f"no grasp critic is shipped for the {hand} hand (rank by the contact gap instead)")
    return GraspCritic.from_pretrained(path)
