"""DexGraspBench's grasp layout, both ways, for each hand it has: the ShadowHand, LEAP and Allegro.

DexGraspBench (the BODex / Dexonomy papers' MuJoCo benchmark) reads one ``.npy`` file per grasp,
``<grasp_dir>/<object>/scaleXXX_pose000/<i>.npy``, each a pickled dict::

    obj_path       str, the object folder in its processed layout (info/simplified.json, urdf/meshes/*.obj)
    obj_scale      float, multiplies the folder's (normalised) meshes
    obj_pose       (7,) the object's pose, position + quaternion (w, x, y, z); identity for its force-closure test
    pregrasp_qpos  (7 + J,) the hand where the test starts: root position (3) + quaternion (w, x, y, z) (4) +
    grasp_qpos     (7 + J,) its J joints in its hand file's order (ShadowHand 22, LEAP and Allegro 16);
    squeeze_qpos   (7 + J,) the hand is driven pre-grasp → grasp → squeeze in two linear stages

Its root is the world frame of its hand file (``assets/hand/<hand>/right_hand.xml``, attached with a free
joint). How each of its hands maps onto ours is one :class:`DGBHand` in :data:`DGB_HANDS` (measured by forward
kinematics: ``tests/test_dexgraspbench.py``, ``tests/test_hands_judge.py``, docs/HANDS.md):

* ShadowHand (Menagerie's ``shadow_hand/right_hand.xml``): its root is our ``robot0:palm`` frame moved by
  (0, 0, −0.034) m in the palm frame, same rotation (it has no forearm or wrist, so our wrist angles fold
  into its root); its joints are ours by Shadow name, with the signs of FFJ4, MFJ4, THJ2 and THJ1 flipped
  (their axes point the other way in Menagerie's file).
* LEAP and Allegro: the same Menagerie models as ours (``evograsp/hand/menagerie``), so the joints are ours
  in the same order and sign, and its root is where the file places the palm: we drop that placement (our
  root is the palm), DexGraspBench keeps it (LEAP: palm at (0, 0, 0.1), turned 180° about x; Allegro: palm
  at the origin, turned 180° about (1, 0, 1)/√2).

Reading a DexGraspBench file unpickles: :func:`read_grasp_file` allows only numpy's reconstruction helpers,
builtin scalars, strings and dicts, and checks every value it returns.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from evograsp.data.safe_npy import load_object_npy
from evograsp.errors import InputError
from evograsp.hand.registry import DEFAULT_HAND, HandDescription, get_hand
from evograsp.pose import JOINT_NAMES, matrix_to_quat, quat_to_matrix

QPOS_KEYS = ("pregrasp_qpos", "grasp_qpos", "squeeze_qpos")
IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])

# --- the hand maps --------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DGBHand:
    """How one of DexGraspBench's hands maps onto ours.

    Its qpos is its root's pose (position, quaternion w x y z) in the object frame, then ``joint_names``.
    ``source[i]`` is the index (among our hand's joints) of its joint ``i`` and ``sign[i]`` the factor from
    its angle to ours (and back: ±1); our joints it lacks (the ShadowHand's wrist) fold into its root.
    Its root is fixed to our body ``frame_body``: at ``root_pos`` in that body's frame, turned by
    ``root_rot`` (None: not turned)."""

    hand: str  # our registry name
    config: str  # its hand config (config/hand/<config>.yaml; its command line's ``hand=<config>``)
    xml: str  # the hand file that config loads, relative to a DexGraspBench checkout
    joint_names: tuple[str, ...]
    source: tuple[int, ...]
    sign: np.ndarray
    frame_body: str
    root_pos: np.ndarray
    root_rot: np.ndarray | None = None

    @property
    def qpos_dim(self) -> int:
        return 7 + len(self.joint_names)


def _same_joints(name: str, config: str, root_pos, root_rot) -> DGBHand:
    """A DexGraspBench hand that is our Menagerie model: our joints, order and signs; its root where its file
    puts the palm (``root_pos``, ``root_rot``: the file's world frame in the palm frame)."""
    desc = get_hand(name)
    n = desc.num_joints
    xml = f"assets/hand/{config}/right_hand.xml"
    joints, source = desc.mjcf_joint_names, tuple(range(n))
    return DGBHand(name, config, xml, joints, source, np.ones(n), desc.root_body, np.array(root_pos), root_rot)


def _table() -> dict[str, DGBHand]:
    shadow = DGBHand(
        DEFAULT_HAND,
        "shadow",
        "assets/hand/shadow/right_hand.xml",
        tuple(f"rh_{n}" for n in JOINT_NAMES[2:]),
        tuple(range(2, len(JOINT_NAMES))),
        np.array([-1.0 if n in ("FFJ4", "MFJ4", "THJ2", "THJ1") else 1.0 for n in JOINT_NAMES[2:]]),
        "robot0:palm",
        np.array([0.0, 0.0, -0.034]),
    )
    # LEAP: <body name="palm" pos="0 0 0.1" quat="0 1 0 0">: its inverse (180° about x is its own inverse)
    leap = _same_joints(
        "leap",
        "leap",
        (0.0, 0.0, 0.1),
        np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]),
    )
    # Allegro: <body name="palm" quat="0 1 0 1">: 180° about (1, 0, 1)/√2, its own inverse too
    allegro = _same_joints(
        "allegro",
        "allegro",
        (0.0, 0.0, 0.0),
        np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]),
    )
    return {h.hand: h for h in (shadow, leap, allegro)}


#: DexGraspBench's hands by our registry name
DGB_HANDS: dict[str, DGBHand] = _table()
#: DexGraspBench's (Menagerie's) ShadowHand joints, in its qpos order; ``DGB_JOINT_NAMES[i]`` is canonical
#: ``JOINT_NAMES[i + 2]`` (the canonical hand's first two joints are its wrist).
DGB_JOINT_NAMES: tuple[str, ...] = DGB_HANDS[DEFAULT_HAND].joint_names
#: multiply DexGraspBench ShadowHand joint angles by this to get canonical ones (and back: the same).
DGB_JOINT_SIGN = DGB_HANDS[DEFAULT_HAND].sign
#: DexGraspBench's ShadowHand root in the canonical palm frame (metres).
ROOT_IN_PALM = DGB_HANDS[DEFAULT_HAND].root_pos
PALM_BODY = DGB_HANDS[DEFAULT_HAND].frame_body


def dgb_hand(hand: str | HandDescription = DEFAULT_HAND) -> DGBHand:
    """DexGraspBench's map of the hand ``hand`` (an :class:`InputError` for a hand it does not have)."""
    name = get_hand(hand).name
    if name not in DGB_HANDS:
        raise InputError(f"DexGraspBench has no {name} hand (it has {', '.join(DGB_HANDS)})")
    return DGB_HANDS[name]


def _hand(spec: DGBHand):
    from evograsp.hand import load_hand

    hand = load_hand(dtype=torch.float64, hand=spec.hand)
    return hand, hand.body_names.index(spec.frame_body)


def canonical_to_qpos(poses: torch.Tensor, hand: str | HandDescription = DEFAULT_HAND) -> np.ndarray:
    """Poses of the hand ``hand`` (N, 9 + J; the ShadowHand's: canonical, 33) → DexGraspBench qpos
    (N, 7 + its joints), float64."""
    spec = dgb_hand(hand)
    h, frame = _hand(spec)
    poses = torch.as_tensor(poses, dtype=torch.float64)
    if poses.ndim != 2 or poses.shape[1] != h.pose_dim:
        raise InputError(f"{h.name} hand poses must have shape (N, {h.pose_dim}), got {tuple(poses.shape)}")
    frames = h.link_frames(poses)
    rot, pos = frames[0][:, frame], frames[1][:, frame]
    root = pos + (rot @ torch.as_tensor(spec.root_pos)[:, None])[..., 0]
    if spec.root_rot is not None:
        rot = rot @ torch.as_tensor(spec.root_rot)
    quat = matrix_to_quat(rot)
    q = poses[:, 9:].numpy()[:, list(spec.source)] * spec.sign
    return np.concatenate([root.numpy(), quat.numpy(), q], 1)


def qpos_to_canonical(qpos: np.ndarray, hand: str | HandDescription = DEFAULT_HAND) -> torch.Tensor:
    """DexGraspBench qpos (N, 7 + its joints) → poses of the hand ``hand`` (N, 9 + J), float64; our joints
    it lacks (the ShadowHand's wrist) at 0."""
    spec = dgb_hand(hand)
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != spec.qpos_dim:
        raise InputError(f"DexGraspBench {spec.hand} qpos must have shape (N, {spec.qpos_dim}), got {qpos.shape}")
    quat = torch.as_tensor(qpos[:, 3:7])
    norm = quat.norm(dim=1, keepdim=True)
    if not bool((norm > 1e-6).all()):
        raise InputError("DexGraspBench qpos holds a zero quaternion")
    rot = quat_to_matrix(quat / norm)
    if spec.root_rot is not None:
        rot = rot @ torch.as_tensor(spec.root_rot).T
    palm = torch.as_tensor(qpos[:, :3]) - (rot @ torch.as_tensor(spec.root_pos)[:, None])[..., 0]
    # the frame body's pose in our root frame with the joints between at 0, measured by FK (not assumed)
    h, k = _hand(spec)
    root_rot, root_pos = h.root_placing(k, rot, palm)
    q = torch.zeros(len(qpos), h.num_joints, dtype=torch.float64)
    q[:, list(spec.source)] = torch.as_tensor(qpos[:, 7:] * spec.sign)
    return torch.cat([root_pos, root_rot[..., 0], root_rot[..., 1], q], 1)


# --- files ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GraspFile:
    """One DexGraspBench grasp, checked."""

    obj_path: str
    obj_scale: float
    obj_pose: np.ndarray
    qpos: dict[str, np.ndarray]  # the three QPOS_KEYS, each (7 + the hand's joints,): the ShadowHand's 29


def read_npy_dict(path: str | Path) -> dict:
    """One dict saved by ``np.save`` (DexGraspBench's grasp and evaluation files), unpickled with only numpy's
    reconstruction helpers, builtin scalars, strings and dicts allowed."""
    path = Path(path)
    item = load_object_npy(path, "DexGraspBench file", "a dict saved by numpy", {("builtins", "str")})
    if item.shape != ():
        raise InputError(f"{path}: expected one dict, got an array of shape {item.shape}")
    d = item.item()
    if not isinstance(d, dict):
        raise InputError(f"{path}: expected a dict, got {type(d).__name__}")
    return d


def read_grasp_file(path: str | Path, hand: str | HandDescription = DEFAULT_HAND) -> GraspFile:
    """Read one DexGraspBench ``.npy`` grasp dict of the hand ``hand`` (restricted unpickling, values checked)."""
    path = Path(path)
    spec = dgb_hand(hand)
    d = read_npy_dict(path)
    missing = [k for k in ("obj_path", "obj_scale", *QPOS_KEYS) if k not in d]
    if missing:
        raise InputError(f"{path}: lacks {', '.join(missing)}")
    qpos = {}
    for k in QPOS_KEYS:
        v = np.asarray(d[k], dtype=np.float64)
        if v.shape != (spec.qpos_dim,) or not np.isfinite(v).all():
            fits = [h.hand for h in DGB_HANDS.values() if v.shape == (h.qpos_dim,) != (spec.qpos_dim,)]
            hint = f"; {' or '.join(fits)} hand qpos have that length" if fits else ""
            need = f"{spec.qpos_dim} finite numbers (the {spec.hand} hand's)"
            raise InputError(f"{path}: {k} must be {need}, got shape {v.shape}{hint}")
        qpos[k] = v
    scale = float(d["obj_scale"])
    if not np.isfinite(scale) or scale <= 0:
        raise InputError(f"{path}: obj_scale must be positive, got {scale}")
    pose = np.asarray(d.get("obj_pose", IDENTITY_POSE), dtype=np.float64)
    if pose.shape != (7,) or not np.isfinite(pose).all():
        raise InputError(f"{path}: obj_pose must be 7 finite numbers")
    if not isinstance(d["obj_path"], str):
        raise InputError(f"{path}: obj_path must be a string")
    return GraspFile(d["obj_path"], scale, pose, qpos)


def scale_folder(scale: float) -> str:
    """DexGraspBench's folder name for an object scale: ``scale006_pose000`` for 0.06."""
    return f"scale{round(scale * 100):03d}_pose000"


def object_folder_info(folder: Path) -> dict | None:
    """The processed-object facts of a DexGraspBench object folder (None if ``folder`` is not one)."""
    info = folder / "info" / "simplified.json"
    if not info.is_file() or not (folder / "urdf" / "meshes").is_dir():
        return None
    try:
        return json.loads(info.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def processed_folder_of(mesh: str | Path) -> Path | None:
    """The DexGraspBench object folder a mesh file lies in (``<folder>/mesh/<file>``), if any."""
    p = Path(mesh).resolve()
    folder = p.parent.parent
    return folder if p.parent.name == "mesh" and object_folder_info(folder) is not None else None


def write_object_folder(folder: Path, parts: list[tuple[np.ndarray, np.ndarray]], volume: float) -> None:
    """Write an object in DexGraspBench's processed layout from its convex pieces (object frame, metres).

    The pieces are written at scale 1 (so ``obj_scale`` is 1); ``info/simplified.json`` says mass =
    volume at density 1, as its own files do, from which it sets the density that makes the test's mass."""
    (folder / "urdf" / "meshes").mkdir(parents=True, exist_ok=True)
    (folder / "info").mkdir(parents=True, exist_ok=True)
    lines_all = []
    offset = 0
    for i, (v, f) in enumerate(parts):
        lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(v, dtype=np.float64)]
        faces = [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(f, dtype=np.int64)]
        (folder / "urdf" / "meshes" / f"convex_piece_{i:03d}.obj").write_text("\n".join(lines + faces) + "\n")
        lines_all += [f"o convex_{i}", *lines]
        lines_all += [f"f {a + 1 + offset} {b + 1 + offset} {c + 1 + offset}" for a, b, c in np.asarray(f)]
        offset += len(v)
    (folder / "mesh").mkdir(parents=True, exist_ok=True)
    (folder / "mesh" / "coacd.obj").write_text("\n".join(lines_all) + "\n")
    info = {"scale": 1.0, "density": 1.0, "mass": float(volume)}
    (folder / "info" / "simplified.json").write_text(json.dumps(info, indent=1))


def grasp_dict(obj_path: str, scale: float, qpos: dict[str, np.ndarray]) -> dict:
    """The dict one DexGraspBench grasp file holds."""
    out = {"obj_pose": IDENTITY_POSE.copy(), "obj_scale": np.float64(scale), "obj_path": str(obj_path)}
    out.update({k: np.asarray(qpos[k], dtype=np.float64) for k in QPOS_KEYS})
    return out


def save_grasp_dict(path: Path, d: dict) -> None:
    """Write one grasp file the way DexGraspBench does (``np.save`` of a dict)."""
    buf = io.BytesIO()
    np.save(buf, np.asarray(d, dtype=object), allow_pickle=True)
    path.write_bytes(buf.getvalue())


# --- a grasp folder ↔ a grasp set ------------------------------------------------------------------


def _resolve_object(obj_path: str, grasp_dir: Path) -> Path | None:
    p = Path(obj_path)
    if p.is_absolute():
        return p if object_folder_info(p) is not None else None
    # DexGraspBench writes obj_path relative to its own checkout (where it runs): try the folders above
    for base in (grasp_dir, *grasp_dir.parents):
        if object_folder_info(base / p) is not None:
            return (base / p).resolve()
    return None


def load_dexgraspbench(
    root: str | Path, split: str = "all", limit: int | None = None, hand: str | HandDescription = DEFAULT_HAND
):
    """Read a DexGraspBench grasp folder (``<root>/<object>/scaleXXX_pose000/<i>.npy``) of the hand ``hand``
    (its files do not say which) into a grasp set of that hand.

    Each grasp keeps its own pre-grasp and squeeze as the extras ``pregrasp`` and ``squeeze`` (canonical
    poses), which a three-waypoint protocol executes; objects are ``<folder name>@<scale>`` whose mesh is
    the folder's ``mesh/coacd.obj`` (the convex pieces its simulator collides with). Files are read in
    (object, scale folder, grasp number) order."""
    from evograsp.data.format import GraspSet, ObjectRef

    root = Path(root)
    if split != "all":
        raise InputError("a DexGraspBench grasp folder has no splits (use --split all)")
    files = [f for f in root.glob("*/*/*.npy") if f.stem.isdigit()]
    files.sort(key=lambda f: (f.parent.parent.name, f.parent.name, int(f.stem)))
    if not files:
        raise InputError(f"{root}: no DexGraspBench grasps (expected <object>/scaleXXX_pose000/<i>.npy)")
    objects: dict[tuple[str, float], int] = {}
    refs, index, rows, skipped, kept = [], [], {k: [] for k in QPOS_KEYS}, [], []
    counts: dict[int, int] = {}
    for f in files:
        g = read_grasp_file(f, hand)
        if not np.allclose(g.obj_pose, IDENTITY_POSE, atol=1e-9):
            raise InputError(f"{f}: obj_pose is not the identity (only the force-closure layout is read)")
        folder = _resolve_object(g.obj_path, root)
        if folder is None:
            if g.obj_path not in skipped:
                skipped.append(g.obj_path)
            continue
        key = (str(folder), round(g.obj_scale, 9))
        if key not in objects:
            objects[key] = len(refs)
            refs.append(ObjectRef(f"{folder.name}@{g.obj_scale:g}", str(folder / "mesh" / "coacd.obj"), g.obj_scale))
        k = objects[key]
        if limit is not None and counts.get(k, 0) >= limit:
            continue
        counts[k] = counts.get(k, 0) + 1
        index.append(k)
        kept.append(str(f.relative_to(root)))
        for name in QPOS_KEYS:
            rows[name].append(g.qpos[name])
    if not index:
        raise InputError(f"{root}: no grasp whose object folder was found (looked for {skipped[:2]})")
    poses = {name: qpos_to_canonical(np.stack(v), hand) for name, v in rows.items()}
    extras = {"pregrasp": poses["pregrasp_qpos"].float(), "squeeze": poses["squeeze_qpos"].float()}
    # files: each grasp's file (relative to root), in grasp order
    info = {"source": "dexgraspbench", "root": str(root.resolve()), "skipped_objects": skipped, "files": kept}
    return GraspSet(poses["grasp_qpos"], torch.tensor(index), refs, extras, info, get_hand(hand).name)
