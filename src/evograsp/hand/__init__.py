"""The canonical ShadowHand: the OpenAI MJCF (gymnasium-robotics), its kinematics and its point sets."""

from evograsp.hand.model import MJCF_JOINT_NAMES, HandModel, HandPoints, load_hand

__all__ = ["MJCF_JOINT_NAMES", "HandModel", "HandPoints", "load_hand"]
