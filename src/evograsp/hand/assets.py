"""Build the canonical ShadowHand MJCF from the files shipped in the pip package ``gymnasium-robotics``.

The files are read in place (never copied into this repository) and never imported as Python:
``importlib.util.find_spec`` locates the package folder without importing ``gymnasium``.

From the OpenAI model (``envs/assets/hand/robot.xml`` + ``shared.xml`` + ``shared_asset.xml``) we keep
the bodies from ``robot0:forearm`` down, the geometry, the joint axes and ranges and the defaults; we
drop the mount body, the tendons that couple the distal joints (MultiDex and DexGraspNet poses move
J1 and J2 independently), the OpenAI actuators and sensors, the touch sites and the self-contact pairs.
The forearm becomes a mocap body placed at the grasp pose, so its frame is the canonical hand root.
"""

from __future__ import annotations

import functools
import importlib.util
import xml.etree.ElementTree as ET
from pathlib import Path

from evograsp.errors import EvograspError

ROOT_BODY = "robot0:forearm"


@functools.lru_cache(maxsize=1)
def asset_root() -> Path:
    """``gymnasium_robotics/envs/assets`` of the installed package."""
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise EvograspError("the ShadowHand model needs the pip package gymnasium-robotics==1.4.2")
    root = Path(next(iter(spec.submodule_search_locations))) / "envs" / "assets"
    if not (root / "hand" / "robot.xml").is_file():
        raise EvograspError(f"gymnasium-robotics is installed but {root / 'hand' / 'robot.xml'} is missing")
    return root


def mesh_dir() -> Path:
    return asset_root() / "stls" / "hand"


def _parse(name: str) -> ET.Element:
    return ET.parse(asset_root() / "hand" / name).getroot()


@functools.lru_cache(maxsize=4)
def canonical_hand_xml(visual_meshes: bool = True) -> str:
    """The canonical hand as a self-contained MJCF string (absolute mesh paths).

    ``visual_meshes=False`` drops the STL visual geoms (collision geometry only), which is what the
    simulator and the kinematics need.
    """
    shared = _parse("shared.xml")
    assets = _parse("shared_asset.xml")
    robot = _parse("robot.xml")

    forearm = robot.find(".//body[@name='robot0:forearm']")
    if forearm is None:  # pragma: no cover - guards a changed upstream layout
        raise EvograspError("robot0:forearm not found in gymnasium-robotics' hand/robot.xml")
    forearm.set("pos", "0 0 0")
    forearm.set("euler", "0 0 0")
    forearm.set("mocap", "true")

    for body in forearm.iter("body"):
        for child in list(body):
            if child.tag == "site" and child.get("class") == "robot0:D_Touch":
                body.remove(child)
            elif child.tag == "geom" and child.get("name", "").startswith("robot0:V_"):
                if not visual_meshes:
                    body.remove(child)
                else:
                    # V_thbase / V_thhub are tiny boxes that inherit collision flags: make all visuals inert.
                    child.set("contype", "0")
                    child.set("conaffinity", "0")
                    child.set("group", "1")

    root = ET.Element("mujoco", model="evograsp_shadowhand")
    ET.SubElement(root, "compiler", angle="radian", coordinate="local", meshdir=str(mesh_dir()))
    root.append(shared.find("default"))
    asset = ET.SubElement(root, "asset")
    for el in assets:
        if (el.tag == "material" and el.get("name") in ("robot0:MatColl", "robot0:MatViz")) or (
            el.tag == "mesh" and (visual_meshes or el.get("name") == "robot0:forearm_cvx")
        ):
            asset.append(el)
    world = ET.SubElement(root, "worldbody")
    world.append(forearm)
    return ET.tostring(root, encoding="unicode")
