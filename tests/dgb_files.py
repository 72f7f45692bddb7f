"""DexGraspBench's hand files as MuJoCo compiles them, for the tests that check our hands against them
(an outside checkout named by EVOGRASP_DGB_ROOT; the tests skip without it)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco


def without_visual_meshes(path: Path) -> mujoco.MjModel:
    """The hand file at ``path`` compiled with its mesh geoms left out: they carry no joint, servo or
    placement constant (nor the links' mass, which the meshes' density gave), so a check of those needs
    only the file, not Menagerie's mesh assets."""
    root = ET.parse(path).getroot()
    root.find("compiler").attrib.pop("meshdir", None)
    for asset in root.iter("asset"):
        for m in asset.findall("mesh"):
            asset.remove(m)
    for parent in root.iter():
        for g in parent.findall("geom"):
            if "visual" in g.get("class", "") or g.get("mesh"):
                parent.remove(g)
    for d in root.iter("default"):
        for g in d.findall("geom"):
            g.attrib.pop("mass", None)
            if g.attrib.pop("mesh", None) is not None or g.get("type") == "mesh":
                g.set("type", "box")
                g.set("size", "0.001 0.001 0.001")
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
