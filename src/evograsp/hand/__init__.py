"""Hands: the canonical ShadowHand (the OpenAI MJCF from gymnasium-robotics, the default) and the other
registered hands (:mod:`evograsp.hand.registry`: LEAP, Allegro), their kinematics and their point sets."""

from evograsp.hand.model import MJCF_JOINT_NAMES, HandModel, HandPoints, load_hand
from evograsp.hand.registry import DEFAULT_HAND, HAND_NAMES, HandDescription, get_hand

__all__ = [
    "DEFAULT_HAND",
    "HAND_NAMES",
    "MJCF_JOINT_NAMES",
    "HandDescription",
    "HandModel",
    "HandPoints",
    "get_hand",
    "load_hand",
]
