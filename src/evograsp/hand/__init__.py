"""Hands: each one frozen :class:`HandDescription` (:mod:`evograsp.hand.description`), registered by name
(:mod:`evograsp.hand.registry`): the canonical ShadowHand (the default, :mod:`evograsp.hand.shadow`), LEAP
and Allegro; :func:`load_hand` builds any of them (kinematics, joint limits, point sets) the same way."""

from evograsp.hand.description import HandDescription, HandDynamics, PointRules
from evograsp.hand.model import MJCF_JOINT_NAMES, HandModel, HandPoints, build_hand, load_hand
from evograsp.hand.registry import DEFAULT_HAND, HAND_NAMES, get_hand

__all__ = [
    "DEFAULT_HAND",
    "HAND_NAMES",
    "MJCF_JOINT_NAMES",
    "HandDescription",
    "HandDynamics",
    "HandModel",
    "HandPoints",
    "PointRules",
    "build_hand",
    "get_hand",
    "load_hand",
]
