"""The hand an evolution works on: its model's (``ModelConfig.hand``), never a constant.

The :class:`~evograsp.evolution.evolve.Evolver` reads the hand from its base model's folder and binds to it every
part that judges or measures grasps (:func:`bind_hand`): the shake-test labels, a region's contact test, the
held-out evaluator and the labelling store each take the hand they are bound to (or refuse, in one line,
when they were made for another). The commands pick a hand's model with :func:`hand_model`: the hand's
shipped one, or the one given, refused when it makes another hand's grasps.
"""

from __future__ import annotations

import copy
from pathlib import Path

from evograsp.errors import InputError
from evograsp.hand.registry import HandDescription, get_hand


def model_hand(path: str | Path) -> HandDescription:
    """The hand whose grasps the model in the folder ``path`` makes (read from its ``config.json``)."""
    from evograsp.models.config import ModelConfig
    from evograsp.models.grasp_model import CONFIG_NAME, WEIGHTS_NAME

    path = Path(path)
    if not (path / CONFIG_NAME).is_file() or not (path / WEIGHTS_NAME).is_file():
        raise InputError(f"{path} is not a model folder (needs {CONFIG_NAME} and {WEIGHTS_NAME})")
    return get_hand(ModelConfig.load(path / CONFIG_NAME).hand)


def check_hand(path: str | Path, hand: str | HandDescription, option: str = "--model") -> HandDescription:
    """The hand of the model at ``path``; an :class:`InputError` naming ``option`` when it is not ``hand``."""
    own, want = model_hand(path), get_hand(hand)
    if own.name != want.name:
        raise InputError(
            f"{option} {path}: a {own.name} model, not a {want.name} one "
            f"(pass --hand {own.name}, or a {want.name} model)"
        )
    return own


def hand_model(
    model: str | Path | None, hand: str | HandDescription, name: str = "consistency", option: str = "--model"
) -> Path:
    """The model folder a command runs for ``hand``: ``model`` when given (checked: it makes ``hand``'s
    grasps), else the hand's shipped ``name`` model."""
    from evograsp.models.shipped import shipped_model_path

    if model is None:
        return shipped_model_path(name, hand=get_hand(hand).name)
    check_hand(model, hand, option)
    return Path(model)


def bind_hand(part, hand: str | HandDescription):
    """``part`` (a preference source, a batch source or an evaluator) for the grasps of ``hand``: its
    ``for_hand(hand)`` where it has one, else ``part`` itself (a user's function sees the poses as they
    are). None stays None."""
    bind = getattr(part, "for_hand", None)
    return part if bind is None else bind(hand)


def bound(part, hand: str | HandDescription, what: str):
    """``part`` (with a ``hand`` attribute: a name, or None while unbound) for ``hand``: itself when it is
    that hand's already, a copy bound to it when unbound; refused when it was made for another hand."""
    desc = get_hand(hand)
    if part.hand is None:
        out = copy.copy(part)
        object.__setattr__(out, "hand", desc.name)  # a frozen dataclass's copy too
        return out
    if get_hand(part.hand).name != desc.name:
        raise InputError(f"{what} judges {part.hand} grasps, but the model makes {desc.name} grasps")
    return part
