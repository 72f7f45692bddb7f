"""The ShadowHand with the collision geometry DexGraspBench simulates: Menagerie's, on our kinematics.

DexGraspBench's ShadowHand is MuJoCo Menagerie's ``shadow_hand/right_hand.xml`` (shipped, reduced to its
collision geometry, in ``hand/menagerie/shadow_hand/``). Its kinematics are ours up to joint signs (fingertips
agree to 0–1.8 mm, ``docs/HANDS.md``), but its collision shapes are not: fingertip meshes where ours has
capsules, thinner phalanges, a palm of eight boxes where ours has two. On grasps where the two simulations
part, the object turns 3–14° in ours and 15–100° in DexGraspBench's, so a judge that means to agree with that
benchmark has to touch the object with that benchmark's shapes.

:func:`benchmark_xml` builds our canonical MJCF (same bodies, joints and inertias, so forward kinematics,
point sets and poses are unchanged) with each hand body's collision geoms replaced by Menagerie's geoms of
the matching body, placed by the relative pose of the two bodies' frames at the zero configuration (computed
here by compiling both files, and checked by ``tests/test_hand_benchmark_geometry.py`` over random
configurations). The arm bodies (forearm, wrist) keep ours: DexGraspBench's hand has neither, and the
judges that use this geometry take the arm out of contact. The Menagerie file's hand-hand contact
exclusions are returned by name in our bodies (:func:`benchmark_self_excludes`) for a protocol that lets the
hand touch itself.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from evograsp.errors import EvograspError
from evograsp.hand.assets import canonical_hand_xml

MENAGERIE_SHADOW = Path(__file__).resolve().parent.parent / "menagerie" / "shadow_hand"
#: Menagerie's hand body (prefix ``rh_``) ↔ ours (prefix ``robot0:``): the same names below the wrist
HAND_BODIES = tuple(
    f"{f}{part}" for f in ("ff", "mf", "rf") for part in ("knuckle", "proximal", "middle", "distal")
) + (
    "palm",
    "lfmetacarpal",
    "lfknuckle",
    "lfproximal",
    "lfmiddle",
    "lfdistal",
    "thbase",
    "thproximal",
    "thhub",
    "thmiddle",
    "thdistal",
)
_PREFIX = "bench:"  # names of what this module adds


def _ours(name: str) -> str:
    return "robot0:" + name


def _theirs(name: str) -> str:
    return "rh_" + name


def _frames(model: mujoco.MjModel, palm: str, names: list[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each body's pose (position, rotation matrix) in the palm's frame at the zero configuration."""
    data = mujoco.MjData(model)
    data.qpos[:] = 0.0
    mujoco.mj_kinematics(model, data)
    p = model.body(palm).id
    rp, tp = data.xmat[p].reshape(3, 3), data.xpos[p]
    out = {}
    for n in names:
        b = model.body(n).id
        out[n] = (rp.T @ (data.xpos[b] - tp), rp.T @ data.xmat[b].reshape(3, 3))
    return out


def _floats(text: str | None, default: list[float]) -> np.ndarray:
    return np.asarray([float(x) for x in text.split()] if text else default, dtype=np.float64)


def _mat_to_quat(r: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r).ravel())
    return q


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, q / np.linalg.norm(q))
    return r.reshape(3, 3)


@functools.lru_cache(maxsize=1)
def _menagerie() -> ET.Element:
    path = MENAGERIE_SHADOW / "right_hand.xml"
    if not path.is_file():  # pragma: no cover - guards a broken install
        raise EvograspError(f"the shipped Menagerie ShadowHand is missing: {path}")
    return ET.parse(path).getroot()


def _menagerie_model() -> mujoco.MjModel:
    root = _menagerie()
    tree = ET.fromstring(ET.tostring(root))
    tree.find("compiler").set("meshdir", str(MENAGERIE_SHADOW / "assets"))
    return mujoco.MjModel.from_xml_string(ET.tostring(tree, encoding="unicode"))


def _geom_defaults(root: ET.Element) -> dict[str, dict[str, str]]:
    """Each default class's geom attributes, inherited down the class tree (Menagerie's file nests them)."""
    out: dict[str, dict[str, str]] = {}

    def walk(el: ET.Element, inherited: dict[str, str]) -> None:
        for d in el.findall("default"):
            attrs = dict(inherited)
            g = d.find("geom")
            if g is not None:
                attrs.update(g.attrib)
            out[d.get("class", "main")] = attrs
            walk(d, attrs)

    top = root.find("default")
    if top is not None:
        walk(top, {})
    return out


@functools.lru_cache(maxsize=2)
def benchmark_xml(self_collision: bool = True) -> str:
    """Our canonical ShadowHand MJCF (collision geometry only) with Menagerie's collision shapes on its hand
    bodies, as a self-contained string. ``self_collision``: as in Menagerie's file (and so DexGraspBench's),
    the hand's geoms touch each other too, but for a body and its parent and the file's excluded pairs."""
    ours_xml = canonical_hand_xml(visual_meshes=False)
    ours_model = mujoco.MjModel.from_xml_string(ours_xml)
    theirs_model = _menagerie_model()
    ours = _frames(ours_model, _ours("palm"), [_ours(b) for b in HAND_BODIES])
    theirs = _frames(theirs_model, _theirs("palm"), [_theirs(b) for b in HAND_BODIES])

    root = _menagerie()
    defaults = _geom_defaults(root)
    mesh_el = root.find("./default/default[@class='right_hand']/mesh")
    mesh_scale = mesh_el.get("scale") if mesh_el is not None else "1 1 1"

    tree = ET.fromstring(ours_xml)
    asset = tree.find("asset")
    for m in root.iter("mesh"):
        if m.get("file"):
            name = _PREFIX + Path(m.get("file")).stem
            ET.SubElement(
                asset, "mesh", name=name, file=str(MENAGERIE_SHADOW / "assets" / m.get("file")), scale=mesh_scale
            )

    def body_class(el: ET.Element, parents: dict) -> str:
        while el is not None:
            if el.get("childclass"):
                return el.get("childclass")
            el = parents.get(el)
        return "main"

    parents = {c: p for p in root.iter() for c in p}
    for b in HAND_BODIES:
        mine = tree.find(f".//body[@name='{_ours(b)}']")
        src = root.find(f".//body[@name='{_theirs(b)}']")
        if mine is None or src is None:  # pragma: no cover - guards a changed upstream layout
            raise EvograspError(f"body {b} is missing from one of the two ShadowHand files")
        for g in [g for g in mine.findall("geom") if g.get("name", "").startswith("robot0:C_")]:
            mine.remove(g)
        # Menagerie body frame → ours: x_ours = R·x_theirs + t
        t_o, r_o = ours[_ours(b)]
        t_m, r_m = theirs[_theirs(b)]
        rot = r_o.T @ r_m
        shift = r_o.T @ (t_m - t_o)
        cls = body_class(src, parents)
        k = 0
        for g in src.findall("geom"):
            attrs = dict(defaults.get(cls, {}))
            attrs.update(defaults.get(g.get("class", ""), {}) if g.get("class") else {})
            attrs.update(g.attrib)
            if attrs.get("contype") == "0" and attrs.get("conaffinity") == "0":
                continue  # visual
            if any(k in attrs for k in ("euler", "axisangle", "xyaxes", "zaxis", "fromto")):  # pragma: no cover
                raise EvograspError(f"{_theirs(b)}: a geom placed other than by pos/quat, which this reader does not")
            pos = _floats(attrs.get("pos"), [0.0, 0.0, 0.0])
            quat = _floats(attrs.get("quat"), [1.0, 0.0, 0.0, 0.0])
            new = {
                "name": f"{_PREFIX}{b}{k}",
                "class": "robot0:DC_Hand",
                "type": attrs.get("type", "sphere"),
                "pos": " ".join(f"{x:.9g}" for x in rot @ pos + shift),
                "quat": " ".join(f"{x:.9g}" for x in _mat_to_quat(rot @ _quat_to_mat(quat))),
            }
            if "size" in attrs:
                new["size"] = attrs["size"]
            if "mesh" in attrs:
                new["mesh"] = _PREFIX + attrs["mesh"]
            if self_collision:
                new["conaffinity"] = "1"
            mine.append(ET.Element("geom", new))
            k += 1
    if self_collision:
        contact = tree.find("contact")
        if contact is None:
            contact = ET.SubElement(tree, "contact")
        for a, b in benchmark_self_excludes():
            ET.SubElement(contact, "exclude", body1=a, body2=b)
    return ET.tostring(tree, encoding="unicode")


#: hand-hand pairs DexGraspBench's hand file (assets/hand/shadow/right_hand.xml, ``<contact>``) excludes besides
#: Menagerie's own: neighbours whose shapes overlap at rest
DEXGRASPBENCH_EXCLUDES = (
    ("palm", "ffproximal"),
    ("palm", "mfproximal"),
    ("palm", "rfproximal"),
    ("lfmetacarpal", "lfproximal"),
    ("ffknuckle", "mfknuckle"),
    ("mfknuckle", "rfknuckle"),
)


def benchmark_self_excludes() -> tuple[tuple[str, str], ...]:
    """The hand-hand contact exclusions of DexGraspBench's hand file, by our body names: Menagerie's (those
    between two hand bodies) and :data:`DEXGRASPBENCH_EXCLUDES`."""
    out = [(_ours(a), _ours(b)) for a, b in DEXGRASPBENCH_EXCLUDES]
    for e in _menagerie().iter("exclude"):
        a, b = e.get("body1", ""), e.get("body2", "")
        if a.startswith("rh_") and b.startswith("rh_") and a[3:] in HAND_BODIES and b[3:] in HAND_BODIES:
            out.append((_ours(a[3:]), _ours(b[3:])))
    return tuple(out)
