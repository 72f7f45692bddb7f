"""A small, independent URDF forward kinematics (test-only): the reference the canonical hand is checked against.

It reads ``<joint>`` elements (origin xyz/rpy, axis, limits, parent/child) of a URDF with revolute
and fixed joints and computes every link's frame with numpy in float64. It shares no code with
``evograsp.hand`` on purpose.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _axis_angle(axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Unit axis (3,), angles (B,) → (B, 3, 3)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s, c = np.sin(q)[:, None, None], np.cos(q)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    xyz: np.ndarray
    rot: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float


class UrdfChain:
    def __init__(self, path: str | Path):
        root = ET.parse(path).getroot()
        self.joints: list[UrdfJoint] = []
        for j in root.iter("joint"):
            origin = j.find("origin")
            xyz = np.array([float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()])
            rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
            axis_el = j.find("axis")
            axis = np.array([float(v) for v in axis_el.get("xyz").split()]) if axis_el is not None else np.zeros(3)
            if np.linalg.norm(axis) > 0:
                axis = axis / np.linalg.norm(axis)
            lim = j.find("limit")
            self.joints.append(
                UrdfJoint(
                    j.get("name"),
                    j.get("type"),
                    j.find("parent").get("link"),
                    j.find("child").get("link"),
                    xyz,
                    _rpy(*rpy),
                    axis,
                    float(lim.get("lower")) if lim is not None else 0.0,
                    float(lim.get("upper")) if lim is not None else 0.0,
                )
            )
        children = {j.child for j in self.joints}
        roots = {j.parent for j in self.joints} - children
        if len(roots) != 1:
            raise ValueError(f"expected one root link, found {roots}")
        self.root = roots.pop()
        self.movable = [j for j in self.joints if j.type == "revolute"]
        self.joint_names = tuple(j.name for j in self.movable)
        self.lower = np.array([j.lower for j in self.movable])
        self.upper = np.array([j.upper for j in self.movable])

    def link_frames(
        self, root_rot: np.ndarray, root_pos: np.ndarray, q: dict[str, np.ndarray]
    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World frames of every link: root (B, 3, 3), (B, 3), joint angles by name (B,) → {link: (rot, pos)}."""
        frames = {self.root: (root_rot, root_pos)}
        pending = list(self.joints)
        while pending:
            rest = []
            for j in pending:
                if j.parent not in frames:
                    rest.append(j)
                    continue
                r, p = frames[j.parent]
                pos = p + r @ j.xyz
                rot = r @ j.rot
                if j.type == "revolute":
                    rot = rot @ _axis_angle(j.axis, q[j.name])
                elif j.type != "fixed":
                    raise ValueError(f"joint type {j.type} of {j.name} not supported")
                frames[j.child] = (rot, pos)
            if len(rest) == len(pending):
                raise ValueError("URDF tree is not connected")
            pending = rest
        return frames
