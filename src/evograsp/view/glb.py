"""GLB export: the object and its hands as a glTF binary scene (any 3D viewer, Blender, a web page).

Each hand part is one mesh per label colour, placed by one node per grasp, so the file holds the hand
geometry once per colour rather than once per grasp. A scene with a table adds one translucent box per object
(``table_<row>``, material alpha-blended), under each of its copies.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from evograsp.errors import InputError
from evograsp.paths import atomic_write_bytes
from evograsp.view.scene import GraspScene, hand_parts, scene_hand

LAYOUTS = ("grid", "overlay")
OBJECT_RGBA = (219, 199, 158, 255)
HAND_RGBA = {1: (61, 179, 112, 255), -1: (217, 84, 79, 255), 0: (140, 160, 189, 255)}
TABLE_RGBA = (120, 130, 145, 90)


def _coloured(vertices, faces, rgba) -> trimesh.Trimesh:
    m = trimesh.Trimesh(vertices, faces, process=False)
    m.visual = trimesh.visual.ColorVisuals(m, vertex_colors=np.tile(np.array(rgba, dtype=np.uint8), (len(vertices), 1)))
    return m


def _translucent(mesh: trimesh.Trimesh, rgba) -> trimesh.Trimesh:
    from trimesh.visual.material import PBRMaterial

    mesh = mesh.copy()
    mesh.visual = trimesh.visual.TextureVisuals(
        material=PBRMaterial(baseColorFactor=list(rgba), alphaMode="BLEND", doubleSided=True)
    )
    return mesh


def build_glb_scene(scenes: GraspScene | list[GraspScene], layout: str = "grid") -> trimesh.Scene:
    """``grid``: one cell (object + one hand) per grasp, a row per object; ``overlay``: every grasp of an
    object on one copy of it, objects side by side."""
    if layout not in LAYOUTS:
        raise InputError(f"layout must be one of {', '.join(LAYOUTS)}")
    scenes = [scenes] if isinstance(scenes, GraspScene) else list(scenes)
    out = trimesh.Scene()
    parts = hand_parts(scene_hand(scenes))  # the scenes' one hand
    used: set[str] = set()
    # a cell fits the object and the hand with its forearm around it
    extent = max(float(np.ptp(s.vertices, axis=0).max()) for s in scenes) if scenes else 0.1
    spacing = extent + 0.8
    for row, s in enumerate(scenes):
        obj_geom = f"object_{row}"
        out.geometry[obj_geom] = _coloured(s.vertices, s.faces, OBJECT_RGBA)
        table = s.table_mesh()
        if table is not None:
            out.geometry[f"table_{row}"] = _translucent(table, TABLE_RGBA)
        cells = [[k] for k in range(len(s.grasps))] if layout == "grid" else [list(range(len(s.grasps)))]
        for c, grasps in enumerate(cells):
            offset = np.eye(4)
            offset[:3, 3] = (c * spacing, -row * spacing, 0.0) if layout == "grid" else (row * spacing, 0.0, 0.0)
            out.graph.update(frame_to=f"{s.name}_{row}_cell{c}", matrix=offset, geometry=obj_geom)
            if table is not None:
                out.graph.update(frame_to=f"{s.name}_{row}_table{c}", matrix=offset, geometry=f"table_{row}")
            for k in grasps:
                g = s.grasps[k]
                colour = int(np.sign(g.label or 0))
                for p in parts:
                    name = f"hand_{p.name}_{colour}"
                    if name not in used:
                        out.geometry[name] = _coloured(p.vertices, p.faces, HAND_RGBA[colour])
                        used.add(name)
                    out.graph.update(
                        frame_to=f"{s.name}_{row}_grasp{k}_{p.name}", matrix=offset @ g.frames[p.body], geometry=name
                    )
    return out


def write_glb(scenes: GraspScene | list[GraspScene], path: str | Path, layout: str = "grid") -> Path:
    path = Path(path)
    data = build_glb_scene(scenes, layout).export(file_type="glb")
    atomic_write_bytes(path, data)
    return path
