"""Which hands evograsp knows: one frozen :class:`HandDescription` per hand, looked up by name.

A hand is an input, not a constant: the kinematics (:func:`evograsp.hand.load_hand`), the physics terms,
the judge and the optimizer proposer all read what they need about a hand from its description:

* its MJCF (a function of no arguments, so the description stays small and picklable by name),
* its root body (the body a pose places; the judge drives it as a mocap body),
* its joints in pose order (a pose is translation 3 + rot6d 6 + these joints),
* the palm's outward normal in the root frame (the approach direction of the pre-grasp),
* its flexion joints, the sign that closes each, and the open configuration a pre-grasp opens them to,
* its fingertip bodies, and how many leading joints are a wrist (driven by a stiffer servo).

The ShadowHand's description repeats the constants of :mod:`evograsp.hand.model` (which stay its public
names); LEAP and Allegro are the MuJoCo Menagerie models shipped in ``hand/menagerie/`` (see the README
there). docs/HANDS.md explains how to add a hand.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from evograsp.errors import InputError

MENAGERIE = Path(__file__).parent / "menagerie"


@dataclass(frozen=True)
class HandDescription:
    """Everything the pipeline needs to know about one hand (see the module docstring)."""

    name: str
    xml: Callable[[], str]  # the simulation MJCF: collision geometry only, root a mocap body, no actuators
    root_body: str
    mjcf_joint_names: tuple[str, ...]  # MJCF joint names, in pose order (= MuJoCo's joint order)
    joint_names: tuple[str, ...]  # the names a pose's joints go by (e.g. in data files)
    palm_normal: tuple[float, float, float]  # unit, root frame
    flexion_joints: tuple[int, ...]  # pose indices of the joints that close the hand
    closing_sign: tuple[float, ...]  # per flexion joint: +1 if increasing the angle closes it, −1 otherwise
    open_joints: tuple[float, ...]  # per joint: the open hand (a pre-grasp opens flexion joints towards it)
    fingertip_bodies: tuple[str, ...]
    wrist_joints: int = 0  # the first this many joints are a wrist (the judge's wrist servo drives them)
    #: bodies that are the arm's rather than the hand's (a protocol may take them out of contact)
    arm_bodies: tuple[str, ...] = ()
    #: pairs of joint indices a real hand drives together (one tendon, one actuator on their sum)
    coupled_joints: tuple[tuple[int, int], ...] = ()

    def __post_init__(self):
        n = len(self.mjcf_joint_names)
        if not self.name or n == 0:
            raise InputError("a hand description needs a name and at least one joint")
        if len(self.joint_names) != n or len(self.open_joints) != n:
            raise InputError(f"hand {self.name}: joint_names and open_joints must have one entry per joint ({n})")
        if len(set(self.mjcf_joint_names)) != n:
            raise InputError(f"hand {self.name}: joint names repeat")
        if len(self.closing_sign) != len(self.flexion_joints) or any(s not in (1.0, -1.0) for s in self.closing_sign):
            raise InputError(f"hand {self.name}: one closing sign (±1) per flexion joint")
        if any(not 0 <= i < n for i in self.flexion_joints) or len(set(self.flexion_joints)) != len(
            self.flexion_joints
        ):
            raise InputError(f"hand {self.name}: flexion joints must be distinct indices below {n}")
        if abs(sum(c * c for c in self.palm_normal) - 1.0) > 1e-6:
            raise InputError(f"hand {self.name}: the palm normal must be a unit vector")
        if not 0 <= self.wrist_joints <= n:
            raise InputError(f"hand {self.name}: wrist_joints must be between 0 and {n}")
        if not self.fingertip_bodies:
            raise InputError(f"hand {self.name}: no fingertip bodies")
        flat = [i for pair in self.coupled_joints for i in pair]
        if any(len(pair) != 2 for pair in self.coupled_joints) or len(set(flat)) != len(flat):
            raise InputError(f"hand {self.name}: coupled joints must be disjoint pairs")
        if any(not self.wrist_joints <= i < n for i in flat):
            raise InputError(f"hand {self.name}: coupled joints must be finger joints")

    @property
    def num_joints(self) -> int:
        return len(self.mjcf_joint_names)

    @property
    def pose_dim(self) -> int:
        return 9 + self.num_joints

    def __reduce__(self):
        # Pickled (to a worker process) by name, so the xml builder need not be picklable: only a
        # registered hand crosses processes (unpickling looks the name up in the registry).
        return (get_hand, (self.name,))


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


def _shadow_xml() -> str:
    from evograsp.hand.assets import canonical_hand_xml

    return canonical_hand_xml(visual_meshes=False)


def _shadow() -> HandDescription:
    from evograsp.hand import shadow as m

    return HandDescription(
        name="shadow",
        xml=_shadow_xml,
        root_body="robot0:forearm",
        mjcf_joint_names=m.MJCF_JOINT_NAMES,
        joint_names=m.JOINT_NAMES,
        palm_normal=m.PALM_NORMAL,
        flexion_joints=m.FLEXION_JOINTS,
        closing_sign=(1.0,) * len(m.FLEXION_JOINTS),
        open_joints=(0.0,) * len(m.MJCF_JOINT_NAMES),
        fingertip_bodies=m.FINGERTIP_BODIES,
        wrist_joints=2,
        arm_bodies=("robot0:forearm", "robot0:wrist"),
        # J2 and J1 of each finger (Shadow naming; J1 distal): one tendon in the real hand
        coupled_joints=tuple(
            (m.JOINT_NAMES.index(f + "J2"), m.JOINT_NAMES.index(f + "J1")) for f in ("FF", "MF", "RF", "LF")
        ),
    )


_LEAP_JOINTS = tuple(f"{f}_{j}" for f in ("if", "mf", "rf") for j in ("mcp", "rot", "pip", "dip")) + (
    "th_cmc",
    "th_axl",
    "th_mcp",
    "th_ipl",
)
#: LEAP: each finger's mcp, pip and dip flex it (``rot`` spreads it sideways); the thumb's cmc swings it
#: over the palm and its mcp and ipl curl it (``axl`` turns it about its own axis and keeps its angle).
_LEAP_FLEXION = tuple(i for i, n in enumerate(_LEAP_JOINTS) if n.split("_")[1] in ("mcp", "pip", "dip", "cmc", "ipl"))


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
    )


_ALLEGRO_JOINTS = tuple(f"{f}j{k}" for f in ("ff", "mf", "rf", "th") for k in range(4))
#: Allegro: j1–j3 flex a finger (j0 spreads it); the thumb's j2 and j3 curl it, while j0 (opposition,
#: its range starts at 0.263) and j1 (its twist) keep the grasp's angle.
_ALLEGRO_FLEXION = tuple(i for i, n in enumerate(_ALLEGRO_JOINTS) if n[-1] in "123" and n not in ("thj1",))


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
    )


_BUILDERS: dict[str, Callable[[], HandDescription]] = {"shadow": _shadow, "leap": _leap, "allegro": _allegro}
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
