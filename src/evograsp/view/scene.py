"""One scene description of an object and hand poses, shared by the HTML page, the GLB and the apps.

A scene is of one hand (the grasps' own: ``GraspScene.hand``, a registry name). The hand's meshes are read
once, each in the frame of its body: the ShadowHand's visual meshes (the ``robot0:V_*`` geoms of the
canonical MJCF), any other hand's collision geometry (the shipped Menagerie hands have no visual meshes);
a grasp is then just its body frames (from :meth:`HandModel.link_frames`), so a page carries the hand
geometry once however many grasps it shows.
"""

from __future__ import annotations

import base64
import functools
from dataclasses import dataclass, field

import mujoco
import numpy as np
import torch
import trimesh

from evograsp.errors import InputError
from evograsp.hand import load_hand
from evograsp.hand.assets import canonical_hand_xml
from evograsp.hand.registry import DEFAULT_HAND, HandDescription, get_hand

SCENE_FORMAT = "evograsp.scene"
SCENE_VERSION = 1
#: m: the drawn table's thickness (its top face is the table), and how far it reaches beyond the object's
#: footprint on every side (at least ``TABLE_MARGIN``, else half the footprint's larger side)
TABLE_THICKNESS = 0.005
TABLE_MARGIN = 0.05


@dataclass(frozen=True)
class HandPart:
    """One visual mesh of the hand: ``vertices`` (V, 3) float32 in the frame of body ``body`` (an index
    into its hand's ``load_hand(hand=...).body_names``), ``faces`` (F, 3) int32."""

    name: str
    body: int
    vertices: np.ndarray
    faces: np.ndarray


def _visual_parts(bodies: tuple[str, ...]) -> tuple[HandPart, ...]:
    """The ShadowHand's visual meshes (the canonical MJCF's ``robot0:V_*`` geoms), in their bodies' frames."""
    model = mujoco.MjModel.from_xml_string(canonical_hand_xml(visual_meshes=True))
    parts = []
    for g in range(model.ngeom):
        name = model.geom(g).name
        if not name.startswith("robot0:V_") or model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            continue  # the two 1 mm visual boxes (thbase, thhub) are not worth drawing
        mid = model.geom_dataid[g]
        v0, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        f0, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        local = model.mesh_vert[v0 : v0 + nv] @ rot.reshape(3, 3).T + model.geom_pos[g]
        body = bodies.index(model.body(model.geom_bodyid[g]).name)
        parts.append(
            HandPart(
                name[len("robot0:V_") :], body, local.astype(np.float32), model.mesh_face[f0 : f0 + nf].astype(np.int32)
            )
        )
    return tuple(parts)


def _geom_mesh(g) -> trimesh.Trimesh:
    """One collision geom (:class:`evograsp.hand.geometry.Geom`) as a mesh in its own frame."""
    if g.type == int(mujoco.mjtGeom.mjGEOM_BOX):
        return trimesh.creation.box(2 * np.asarray(g.size[:3]))
    if g.type == int(mujoco.mjtGeom.mjGEOM_CAPSULE):  # along z, half-length size[1], as MuJoCo's
        return trimesh.creation.capsule(height=2 * float(g.size[1]), radius=float(g.size[0]), count=[12, 12])
    return trimesh.Trimesh(g.vertices, g.faces, process=False)


def _collision_parts(hand: HandDescription) -> tuple[HandPart, ...]:
    """A hand's collision geometry (its model's geoms, meshes as their hulls), in their bodies' frames."""
    model = load_hand(hand=hand.name)
    parts = []
    for i, g in enumerate(model.geoms):
        mesh = _geom_mesh(g)
        local = g.to_body(np.asarray(mesh.vertices, dtype=np.float64))
        name = g.name or f"{model.body_names[g.body]}_{i}"
        parts.append(HandPart(name, g.body, local.astype(np.float32), np.asarray(mesh.faces, dtype=np.int32)))
    return tuple(parts)


#: the hands drawn with visual meshes of their own (a builder from the tree's body names); any other hand is
#: drawn as its collision geometry
VISUAL_PARTS = {DEFAULT_HAND: _visual_parts}


@functools.lru_cache(maxsize=4)
def hand_parts(hand: str | HandDescription = DEFAULT_HAND) -> tuple[HandPart, ...]:
    """The meshes a viewer draws of the hand ``hand``, in their bodies' frames."""
    desc = get_hand(hand)
    if desc.name in VISUAL_PARTS:
        return VISUAL_PARTS[desc.name](load_hand(hand=desc.name).body_names)
    return _collision_parts(desc)


def body_frames(poses: torch.Tensor, hand: str | HandDescription = DEFAULT_HAND) -> np.ndarray:
    """(N, 9 + J) poses of the hand ``hand`` (the ShadowHand's: canonical, 33) → (N, nb, 4, 4) float32
    body-to-object transforms."""
    model = load_hand(hand=get_hand(hand).name)
    poses = torch.as_tensor(poses, dtype=torch.float32)
    if poses.ndim != 2 or poses.shape[1] != model.pose_dim:
        raise InputError(f"{model.name} hand poses must have shape (N, {model.pose_dim}), got {tuple(poses.shape)}")
    with torch.no_grad():
        rot, pos = model.link_frames(poses)
    out = np.zeros((*rot.shape[:2], 4, 4), dtype=np.float32)
    out[..., :3, :3] = rot.numpy()
    out[..., :3, 3] = pos.numpy()
    out[..., 3, 3] = 1.0
    return out


@dataclass
class GraspView:
    """One grasp as shown: its body frames (nb, 4, 4) and what a viewer prints about it."""

    frames: np.ndarray
    title: str
    label: int | None = None  # +1 preferred, −1 not preferred, 0 / None unlabelled
    suc6: bool | None = None
    pen_mm: float | None = None
    id: int | None = None


@dataclass
class GraspScene:
    """An object (mesh in its own frame, metres) and hand poses around it."""

    name: str
    vertices: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) int32
    grasps: list[GraspView] = field(default_factory=list)
    #: m: the height of a table under the object (normal +z of its frame; None: no table)
    table: float | None = None
    #: the grasps' hand (a registry name): its meshes are drawn at the frames
    hand: str = DEFAULT_HAND

    def table_mesh(self) -> trimesh.Trimesh | None:
        """The table as drawn: a thin box whose top face lies at the table's height, spanning the object's
        footprint and a margin around it (None without a table)."""
        if self.table is None:
            return None
        lo, hi = self.vertices[:, :2].min(0), self.vertices[:, :2].max(0)
        margin = max(TABLE_MARGIN, 0.5 * float((hi - lo).max()))
        size = (*(hi - lo + 2 * margin), TABLE_THICKNESS)
        centre = (*((lo + hi) / 2), self.table - TABLE_THICKNESS / 2)
        box = trimesh.creation.box(size, trimesh.transformations.translation_matrix(centre))
        return trimesh.Trimesh(box.vertices.astype(np.float32), box.faces.astype(np.int32), process=False)

    def hand_mesh(self, k: int) -> trimesh.Trimesh:
        """Grasp ``k``'s hand as one mesh in the object frame."""
        vs, fs, n = [], [], 0
        for p in hand_parts(self.hand):
            m = self.grasps[k].frames[p.body]
            vs.append(p.vertices @ m[:3, :3].T + m[:3, 3])
            fs.append(p.faces + n)
            n += len(p.vertices)
        return trimesh.Trimesh(np.concatenate(vs), np.concatenate(fs), process=False)


def _optional(values, n: int, what: str, cast):
    if values is None:
        return [None] * n
    values = [None if v is None else cast(v) for v in (values.tolist() if hasattr(values, "tolist") else values)]
    if len(values) != n:
        raise InputError(f"{len(values)} {what} for {n} grasps")
    return values


def grasp_scene(
    obj,
    poses: torch.Tensor,
    labels=None,
    suc6=None,
    pen_mm=None,
    titles=None,
    ids=None,
    name: str | None = None,
    table: float | None = None,
    hand: str | HandDescription = DEFAULT_HAND,
) -> GraspScene:
    """A scene of one object and its grasps.

    ``obj``: a :class:`~evograsp.objects.GraspObject` or a ``trimesh.Trimesh`` (object frame, metres);
    ``poses`` (N, 9 + J) of the hand ``hand`` (the ShadowHand's: canonical, 33); optional per-grasp ``labels``
    (+1/−1/0), Suc.6 verdicts, penetrations (mm), titles and ids; ``table``: the height (m, object frame) of a
    table under the object (normal +z).
    """
    mesh = obj.mesh if hasattr(obj, "mesh") else obj
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError("a scene needs an object mesh with faces")
    hand = get_hand(hand).name
    frames = body_frames(poses, hand)
    n = len(frames)
    labels = _optional(labels, n, "labels", int)
    suc6 = _optional(suc6, n, "verdicts", bool)
    pen_mm = _optional(pen_mm, n, "penetrations", float)
    ids = _optional(ids, n, "ids", int)
    titles = _optional(titles, n, "titles", str)
    if table is not None:
        table = float(table)
        if not np.isfinite(table):
            raise InputError(f"a table height must be a finite number of metres, got {table}")
    grasps = [
        GraspView(frames[k], titles[k] or f"grasp {k + 1}", labels[k], suc6[k], pen_mm[k], ids[k]) for k in range(n)
    ]
    return GraspScene(
        name or getattr(obj, "name", "object"),
        np.asarray(mesh.vertices, dtype=np.float32),
        np.asarray(mesh.faces, dtype=np.int32),
        grasps,
        table,
        hand,
    )


def _b64(a: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def scene_payload(scenes: GraspScene | list[GraspScene], title: str = "evograsp") -> dict:
    """The JSON the viewer page draws: the hand parts once, then each scene's object and grasp frames
    (little-endian float32 / uint32 arrays in base64; 4×4 matrices column-major, as WebGL takes them).
    A scene with a table adds ``table``: its ``height``, ``normal`` and the box drawn
    (:meth:`GraspScene.table_mesh`)."""
    scenes = [scenes] if isinstance(scenes, GraspScene) else list(scenes)
    hand = [
        {"name": p.name, "body": p.body, "positions": _b64(p.vertices, "<f4"), "indices": _b64(p.faces, "<u4")}
        for p in hand_parts(scene_hand(scenes))
    ]
    out = []
    for s in scenes:
        grasps = [
            {
                "title": g.title,
                "label": g.label,
                "suc6": g.suc6,
                "pen_mm": g.pen_mm,
                "id": g.id,
                "frames": _b64(np.transpose(g.frames, (0, 2, 1)), "<f4"),
            }
            for g in s.grasps
        ]
        entry = {
            "name": s.name,
            "object": {"positions": _b64(s.vertices, "<f4"), "indices": _b64(s.faces, "<u4")},
            "grasps": grasps,
        }
        table = s.table_mesh()
        if table is not None:  # only then: a scene without a table is what it always was
            entry["table"] = {
                "height": s.table,
                "normal": [0.0, 0.0, 1.0],
                "positions": _b64(table.vertices, "<f4"),
                "indices": _b64(table.faces, "<u4"),
            }
        out.append(entry)
    return {"format": SCENE_FORMAT, "version": SCENE_VERSION, "title": title, "hand": hand, "scenes": out}


def scene_hand(scenes: list[GraspScene]) -> str:
    """The one hand of ``scenes`` (a page and a GLB draw one hand's meshes; the ShadowHand's for none)."""
    hands = sorted({s.hand for s in scenes})
    if len(hands) > 1:
        raise InputError(f"scenes of different hands ({', '.join(hands)}) cannot share one page or GLB")
    return hands[0] if hands else DEFAULT_HAND
