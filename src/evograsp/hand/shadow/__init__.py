"""The canonical ShadowHand, in one folder: its constants (:mod:`.constants`), its point-set rules
(:mod:`.points`) and its description (:func:`description`), which :mod:`evograsp.hand.registry` registers
as ``shadow``, the default hand. Its MJCF is built from gymnasium-robotics' files by
:mod:`evograsp.hand.assets`.

Everything the pipeline knows of the ShadowHand in particular is here: nothing outside this folder tests a
hand's name (``tests/test_architecture.py``).
"""

from __future__ import annotations

from evograsp.hand.assets import ROOT_BODY, canonical_hand_xml
from evograsp.hand.description import HandDescription
from evograsp.hand.shadow.benchmark import benchmark_xml
from evograsp.hand.shadow.constants import FINGERTIP_BODIES, FLEXION_JOINTS, MJCF_JOINT_NAMES, PALM_NORMAL
from evograsp.hand.shadow.points import ShadowPointRules
from evograsp.pose import JOINT_NAMES

__all__ = [
    "FINGERTIP_BODIES",
    "FLEXION_JOINTS",
    "MJCF_JOINT_NAMES",
    "PALM_NORMAL",
    "ShadowPointRules",
    "description",
]


def _xml() -> str:
    return canonical_hand_xml(visual_meshes=False)


def description() -> HandDescription:
    """The ShadowHand's description (the registry builds it once: ``get_hand("shadow")``)."""
    return HandDescription(
        name="shadow",
        xml=_xml,
        root_body=ROOT_BODY,
        mjcf_joint_names=MJCF_JOINT_NAMES,
        joint_names=JOINT_NAMES,
        palm_normal=PALM_NORMAL,
        flexion_joints=FLEXION_JOINTS,
        closing_sign=(1.0,) * len(FLEXION_JOINTS),
        open_joints=(0.0,) * len(MJCF_JOINT_NAMES),
        fingertip_bodies=FINGERTIP_BODIES,
        wrist_joints=2,
        arm_bodies=("robot0:forearm", "robot0:wrist"),
        # J2 and J1 of each finger (Shadow naming; J1 distal): one tendon in the real hand
        coupled_joints=tuple(
            (JOINT_NAMES.index(f + "J2"), JOINT_NAMES.index(f + "J1")) for f in ("FF", "MF", "RF", "LF")
        ),
        point_rules=ShadowPointRules(),
        # near the grasp centre in front of the palm (the shipped models' anchor)
        grasp_anchor=(0.01, -0.03, 0.35),
        benchmark_xml=benchmark_xml,
    )
