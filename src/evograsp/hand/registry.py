"""Which hands evograsp knows: one frozen :class:`HandDescription` per hand, looked up by name.

A hand is an input, not a constant: the kinematics and point sets (:func:`evograsp.hand.load_hand`), the
physics terms, the judge and the optimizer proposer all read what they need about a hand from its
description (:mod:`evograsp.hand.description`), never from its name.

The ShadowHand's description lives in its own folder (:mod:`evograsp.hand.shadow`: constants, point-set
rules, builder); LEAP and Allegro are the MuJoCo Menagerie models shipped in ``hand/menagerie/`` (see the
README there), described below with the generic point-set rules. docs/ARCHITECTURE.md ("Adding a hand")
shows how to add one.
"""

from __future__ import annotations

import copyreg
import functools
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

from evograsp.errors import InputError
from evograsp.hand import shadow
from evograsp.hand.description import HandDescription, HandDynamics

__all__ = ["DEFAULT_HAND", "HAND_NAMES", "MENAGERIE", "HandDescription", "get_hand", "menagerie_xml"]

MENAGERIE = Path(__file__).parent / "menagerie"


@functools.lru_cache(maxsize=8)
def menagerie_xml(folder: str, root: str) -> str:
    """A shipped Menagerie hand as the judge and the kinematics load it (a self-contained MJCF string).

    ``root`` becomes a mocap body at the origin (the pose places it); the actuators, sensors and
    ``<option>`` go (the judge adds one servo per joint and sets the options); solver parameters
    (``solref``/``solimp``) go from the defaults, so every hand meets the object under the protocol's
    contact model, not its own. Mesh paths are made absolute.
    """
    path = MENAGERIE / folder / "right_hand.xml"
    tree = ET.parse(path).getroot()
    compiler = tree.find("compiler")
    if compiler is None:  # pragma: no cover - both shipped files have one
        compiler = ET.SubElement(tree, "compiler")
    compiler.set("meshdir", str((path.parent / compiler.get("meshdir", ".")).resolve()))
    for tag in ("actuator", "sensor", "option", "keyframe"):
        for el in tree.findall(tag):
            tree.remove(el)
    for el in tree.iter("geom"):
        for attr in ("solref", "solimp"):
            el.attrib.pop(attr, None)
    body = tree.find(f"./worldbody/body[@name='{root}']")
    if body is None:  # pragma: no cover - guards an edited shipped file
        raise InputError(f"{path}: no top-level body '{root}'")
    for attr in ("pos", "quat", "euler", "axisangle", "xyaxes", "zaxis"):
        body.attrib.pop(attr, None)
    body.set("mocap", "true")
    return ET.tostring(tree, encoding="unicode")


_LEAP_JOINTS = tuple(f"{f}_{j}" for f in ("if", "mf", "rf") for j in ("mcp", "rot", "pip", "dip")) + (
    "th_cmc",
    "th_axl",
    "th_mcp",
    "th_ipl",
)
#: LEAP: each finger's mcp, pip and dip flex it (``rot`` spreads it sideways); the thumb's cmc swings it
#: over the palm and its mcp and ipl curl it (``axl`` turns it about its own axis and keeps its angle).
_LEAP_FLEXION = tuple(i for i, n in enumerate(_LEAP_JOINTS) if n.split("_")[1] in ("mcp", "pip", "dip", "cmc", "ipl"))


#: LEAP as DexGraspBench simulates it (docs/EVAL.md, "Per hand"): its hand file (assets/hand/leap/right_hand.xml)
#: is Menagerie's, whose defaults drive each joint with a position servo of kp 3, kv 0.01 and no force limit, its
#: target within the joint's range, the joint damped 0.03 with dry friction 0.001 and no armature; the hand hangs
#: on a weld to its mocap target (MuJoCo's default solref, 0.02 s) at the file's world frame, which puts the palm
#: 0.1 m away (src/util/hand_util.py MjHO._add_hand): 0.1 m along +z of our palm frame
_LEAP_DYNAMICS = HandDynamics(
    kp=3.0,
    kv=0.01,
    force_limited=False,
    ctrl_limited=True,
    joint_damping=0.03,
    joint_armature=0.0,
    joint_frictionloss=0.001,
    welded_root=True,
    root_weld_timeconst=0.02,
    root_mount=(0.0, 0.0, 0.1),
    source="DexGraspBench assets/hand/leap/right_hand.xml (Menagerie's <default>), src/util/hand_util.py _add_hand",
)


def _leap() -> HandDescription:
    return HandDescription(
        name="leap",
        xml=functools.partial(menagerie_xml, "leap_hand", "palm"),
        root_body="palm",
        mjcf_joint_names=_LEAP_JOINTS,
        joint_names=_LEAP_JOINTS,
        # the fingers point along +x of the palm frame and curl towards −z (measured with MuJoCo's FK; tests)
        palm_normal=(0.0, 0.0, -1.0),
        flexion_joints=_LEAP_FLEXION,
        closing_sign=(1.0,) * len(_LEAP_FLEXION),
        open_joints=(0.0,) * len(_LEAP_JOINTS),
        fingertip_bodies=("if_ds", "mf_ds", "rf_ds", "th_ds"),
        dynamics=_LEAP_DYNAMICS,
        # its network's grasps sink deeper than the ShadowHand's and it has no axis spheres: 20 steps leave a fifth
        # of its candidates over 5 mm deep; of 20, 40, 60 and 100 steps, 60 gave the critic's 32 of 96 that hold
        # most on the development set (docs/GENERATION.md, "Per-hand defaults")
        sampling=(("project_steps", 60),),
    )


_ALLEGRO_JOINTS = tuple(f"{f}j{k}" for f in ("ff", "mf", "rf", "th") for k in range(4))
#: Allegro: j1–j3 flex a finger (j0 spreads it); the thumb's j2 and j3 curl it, while j0 (opposition,
#: its range starts at 0.263) and j1 (its twist) keep the grasp's angle.
_ALLEGRO_FLEXION = tuple(i for i, n in enumerate(_ALLEGRO_JOINTS) if n[-1] in "123" and n not in ("thj1",))


#: Allegro as DexGraspBench simulates it (docs/EVAL.md, "Per hand"): its hand file (assets/hand/allegro/right_hand.xml,
#: Menagerie's wonik_allegro with its own gains) drives each joint with a position servo of kp 5 (``<position
#: kp="5"/>``), no kv and no force limit (no ``forcerange``), its target within the joint's range (each class's
#: ``ctrlrange`` is its ``range``), the joint damped 0.1 (``<joint damping=".1"/>``) with no dry friction and no
#: armature; the hand hangs on a weld to its mocap target (MuJoCo's default solref, 0.02 s) at the file's world
#: frame, where the palm sits (``<body name="palm" quat="0 1 0 1">``, no ``pos``; src/util/hand_util.py
#: MjHO._add_hand): at our palm frame's origin
_ALLEGRO_DYNAMICS = HandDynamics(
    kp=5.0,
    kv=0.0,
    force_limited=False,
    ctrl_limited=True,
    joint_damping=0.1,
    joint_armature=0.0,
    joint_frictionloss=0.0,
    welded_root=True,
    root_weld_timeconst=0.02,
    root_mount=(0.0, 0.0, 0.0),
    source="DexGraspBench assets/hand/allegro/right_hand.xml (its <default>), src/util/hand_util.py _add_hand",
)


def _allegro() -> HandDescription:
    return HandDescription(
        name="allegro",
        xml=functools.partial(menagerie_xml, "wonik_allegro", "palm"),
        root_body="palm",
        mjcf_joint_names=_ALLEGRO_JOINTS,
        joint_names=_ALLEGRO_JOINTS,
        # the fingers point along +z of the palm frame and curl towards +x
        palm_normal=(1.0, 0.0, 0.0),
        flexion_joints=_ALLEGRO_FLEXION,
        closing_sign=(1.0,) * len(_ALLEGRO_FLEXION),
        # the thumb's opposition joint cannot reach 0: its open angle is its lower limit
        open_joints=tuple(0.263 if n == "thj0" else 0.0 for n in _ALLEGRO_JOINTS),
        fingertip_bodies=("ff_tip", "mf_tip", "rf_tip", "th_tip"),
        dynamics=_ALLEGRO_DYNAMICS,
        # its network's grasps sink deeper than the ShadowHand's: 20 steps leave 15 % of its candidates over 5 mm
        # deep; of 20, 40 and 60 steps, 60 gave the critic's 32 of 96 that hold most on the development set
        # (docs/GENERATION.md, "Per-hand defaults")
        sampling=(("project_steps", 60),),
    )


_BUILDERS: dict[str, Callable[[], HandDescription]] = {
    "shadow": shadow.description,
    "leap": _leap,
    "allegro": _allegro,
}
HAND_NAMES: tuple[str, ...] = tuple(_BUILDERS)
DEFAULT_HAND = "shadow"


@functools.cache
def get_hand(name: str | HandDescription = DEFAULT_HAND) -> HandDescription:
    """The description of a hand by name (``shadow``, ``leap``, ``allegro``); a description passes through."""
    if isinstance(name, HandDescription):
        return name
    if name not in _BUILDERS:
        raise InputError(f"unknown hand '{name}' (use one of {', '.join(HAND_NAMES)})")
    return _BUILDERS[name]()


def _by_name(desc: HandDescription):
    # A description pickles (to a worker process) by name, so its xml builder need not be picklable: only a
    # registered hand crosses processes (unpickling looks the name up here).
    return (get_hand, (desc.name,))


copyreg.pickle(HandDescription, _by_name)
