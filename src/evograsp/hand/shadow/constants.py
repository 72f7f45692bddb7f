"""The canonical ShadowHand's constants (the OpenAI MJCF of :mod:`evograsp.hand.assets`): its joints'
MJCF names, its palm normal, the joints that close it, its fingertips. Its description
(:func:`evograsp.hand.shadow.description`) reads them, and :mod:`evograsp.hand.model` re-exports them."""

from __future__ import annotations

from evograsp.pose import JOINT_NAMES

#: MJCF joint names (OpenAI naming, J0 = distal) in canonical order: canonical ``JOINT_NAMES[i]`` is
#: ``MJCF_JOINT_NAMES[i]``; the axes (and so the signs) are the MJCF's.
MJCF_JOINT_NAMES: tuple[str, ...] = tuple(
    "robot0:" + n
    for n in (
        "WRJ1", "WRJ0",
        "FFJ3", "FFJ2", "FFJ1", "FFJ0",
        "MFJ3", "MFJ2", "MFJ1", "MFJ0",
        "RFJ3", "RFJ2", "RFJ1", "RFJ0",
        "LFJ4", "LFJ3", "LFJ2", "LFJ1", "LFJ0",
        "THJ4", "THJ3", "THJ2", "THJ1", "THJ0",
    )
)  # fmt: skip

#: The palm's outward normal in the hand-root frame: the direction the hand approaches an object
#: along (the fingers flex towards −y of the OpenAI ShadowHand's forearm frame).
PALM_NORMAL: tuple[float, float, float] = (0.0, -1.0, 0.0)
#: Canonical indices of the joints that close the hand (finger J3–J1 flexion, the thumb's J4, J2,
#: J1): a pre-grasp opens them. Abduction (J4, LFJ5), THJ5's rotation and THJ3 keep the grasp's angle.
FLEXION_JOINTS: tuple[int, ...] = tuple(
    i for i, n in enumerate(JOINT_NAMES)
    if (n[:2] in ("FF", "MF", "RF", "LF") and n[2:] in ("J3", "J2", "J1")) or n in ("THJ4", "THJ2", "THJ1")
)  # fmt: skip

FINGERTIP_BODIES = ("robot0:ffdistal", "robot0:mfdistal", "robot0:rfdistal", "robot0:lfdistal", "robot0:thdistal")
