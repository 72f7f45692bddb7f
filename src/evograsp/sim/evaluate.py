"""The judge: evaluate grasps with the shake test and report Suc.6, Suc.1, Pen., diversity, contacts.

Per object, this process validates the poses (a NaN or degenerate pose is a failure, reported, never a
crash), clamps joints to the canonical limits (flagged), measures penetration on the object's SDF,
computes the squeeze targets, and compiles the scene once to check it; the simulation itself runs in
workers (:mod:`evograsp.sim.parallel`). An object whose mesh is missing or cannot be decomposed or
simulated gets an ``error`` and failed verdicts; the other objects are evaluated as usual.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from evograsp.console import progress as progress_bar
from evograsp.data.format import GraspSet, ObjectRef
from evograsp.errors import EvograspError, InputError
from evograsp.hand import load_hand
from evograsp.hand.registry import DEFAULT_HAND, HandDescription, get_hand
from evograsp.objects import GraspObject, load_object
from evograsp.physics import penetration_mm
from evograsp.pose import matrix_to_quat, rot6d_to_matrix
from evograsp.sim import worker
from evograsp.sim.parallel import default_workers, run_chunks
from evograsp.sim.pregrasp import pregrasp
from evograsp.sim.protocol import DIRECTION_NAMES, Protocol, get_protocol
from evograsp.sim.shake import ShakeBatch
from evograsp.sim.squeeze import squeeze_targets

#: Grasps per work item: small enough to balance the workers, large enough to amortise a task.
CHUNK = 8
#: A rot6d whose columns are shorter than this, or nearly parallel, does not define a rotation.
MIN_ROT6D = 1e-6


@dataclass
class ObjectResult:
    """Per-grasp outcomes of one object (numpy arrays over its N grasps) and their summary."""

    name: str
    protocol: Protocol
    suc6: np.ndarray  # (N,) bool, all six directions held (and admissible)
    suc1: np.ndarray  # (N,) bool, at least one held (and admissible)
    directions: np.ndarray  # (N, 6) bool, +x, −x, +y, −y, +z, −z
    displacement_mm: np.ndarray  # (N, 6) object motion during each push (NaN: not simulated)
    rotation_deg: np.ndarray  # (N, 6) object rotation during each push
    pen_mm: np.ndarray  # (N,) max depth of the hand's surface points inside the object (NaN: invalid)
    contacts: np.ndarray  # (N,) hand links touching the object after the squeeze
    valid: np.ndarray  # (N,) bool, False for NaN / degenerate poses (they fail)
    squeeze_drift_mm: np.ndarray  # (N,) object motion during the squeeze, before the pushes
    squeeze_held: np.ndarray  # (N,) bool, the squeeze moved the object less than max_squeeze_drift
    limit_violation_rad: np.ndarray  # (N,) largest amount a joint was clamped by
    unstable: np.ndarray  # (N,) bool, the simulation blew up (fails)
    joints: np.ndarray  # (N, J) simulated joint angles (clamped), NaN where invalid (J = 24: ShadowHand)
    approach_drift_mm: np.ndarray  # (N,) object motion during the approach and close (0: placed hand)
    admissible: np.ndarray  # (N,) bool, penetration as generated within the protocol's bound
    sim_suc6: np.ndarray  # (N,) bool, what the simulation alone says (before the admissibility gate)
    sim_suc1: np.ndarray
    pregrasp_pen_mm: np.ndarray  # (N,) depth of the pre-grasp hand inside the object (NaN: placed hand)
    error: str | None = None  # why the object could not be simulated (every grasp then fails)
    sim_seconds: float = 0.0  # worker CPU time spent simulating this object
    mass_kg: float = float("nan")
    volume_cm3: float = float("nan")

    def __len__(self) -> int:
        return len(self.suc6)

    @property
    def clamped(self) -> np.ndarray:
        return self.limit_violation_rad > 1e-6

    def summary(self) -> dict:
        out = _summary(self.protocol, [self])
        out["grasps_per_s"] = len(self) / self.sim_seconds if self.sim_seconds > 0 else float("nan")
        out.update(mass_kg=self.mass_kg, volume_cm3=self.volume_cm3, error=self.error)
        return out


@dataclass
class SetResult:
    """Results of a grasp set: one :class:`ObjectResult` per object name, plus timing."""

    protocol: Protocol
    objects: dict[str, ObjectResult]
    seconds: float
    workers: int
    skipped_objects: list[str] = field(default_factory=list)

    @property
    def num_grasps(self) -> int:
        return sum(len(r) for r in self.objects.values())

    def summary(self) -> dict:
        res = list(self.objects.values())
        out = _summary(self.protocol, res)
        sim = sum(r.sim_seconds for r in res)
        out["grasps_per_s"] = self.num_grasps / self.seconds if self.seconds > 0 else float("nan")
        out["grasps_per_s_per_worker"] = self.num_grasps / sim if sim > 0 else float("nan")
        out.update(workers=self.workers, seconds=self.seconds, mujoco=_mujoco_version())
        out["errors"] = {r.name: r.error for r in res if r.error}
        out["skipped_objects"] = list(self.skipped_objects)
        out["objects"] = {n: r.summary() for n, r in self.objects.items()}
        return out


def _mujoco_version() -> str:
    import mujoco

    return mujoco.__version__


def _mean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if len(x) else float("nan")


def _summary(protocol: Protocol, results: list[ObjectResult]) -> dict:
    def cat(attr: str) -> np.ndarray:
        return np.concatenate([getattr(r, attr) for r in results]) if results else np.zeros(0)

    suc6, suc1, valid, pen = cat("suc6"), cat("suc1"), cat("valid"), cat("pen_mm")
    n = len(suc6)
    dirs = np.concatenate([r.directions for r in results]) if results else np.zeros((0, 6), bool)
    joints = np.concatenate([r.joints for r in results]) if results else np.zeros((0, 0))
    ok = joints[suc6]

    def rate(a: np.ndarray) -> float:
        return float(a.mean()) if n else float("nan")

    drift_all = cat("squeeze_drift_mm")
    drift = drift_all[np.isfinite(drift_all)]
    app = cat("approach_drift_mm")
    app = app[np.isfinite(app)]
    gate = protocol.max_penetration
    return {
        "protocol": protocol.version,
        "num_grasps": n,
        "suc6": rate(suc6),
        "suc1": rate(suc1),
        "directions": {name: rate(dirs[:, j]) for j, name in enumerate(DIRECTION_NAMES)},
        "pen_mm": _mean(pen),
        "pen_success_mm": _mean(pen[suc6]),
        # std of each joint over the successful grasps, averaged over the hand's joints (rad)
        "diversity": float(ok.std(0).mean()) if len(ok) >= 2 else float("nan"),
        "contacts": _mean(np.where(np.isfinite(drift_all), cat("contacts"), np.nan)),  # over simulated grasps
        "squeeze_drift_mm": float(np.median(drift)) if len(drift) else float("nan"),
        "squeeze_held": rate(cat("squeeze_held")),
        "approach_drift_mm": float(np.median(app)) if len(app) else float("nan"),
        # what the simulation alone says, before the admissibility gate: the gap is what penetration bought
        "suc6_ungated": rate(cat("sim_suc6")),
        "suc1_ungated": rate(cat("sim_suc1")),
        "admissible": rate(cat("admissible")),
        "max_penetration_mm": None if gate is None else gate * 1e3,
        "pen_median_mm": float(np.median(pen[np.isfinite(pen)])) if np.isfinite(pen).any() else float("nan"),
        "num_invalid": int((~valid).sum()),
        "num_clamped": int((cat("limit_violation_rad") > 1e-6).sum()),
        "num_unstable": int(cat("unstable").sum()),
    }


# --- preparation (this process) ------------------------------------------------------------------


@dataclass
class _Prepared:
    name: str
    n: int
    valid: np.ndarray
    violation: np.ndarray
    pen: np.ndarray
    joints: np.ndarray
    pre_pen: np.ndarray  # NaN unless the protocol executes from a pre-grasp
    spec: worker.SceneSpec | None = None
    chunks: list = field(default_factory=list)
    error: str | None = None
    mass: float = float("nan")
    volume: float = float("nan")


def _valid_poses(poses: torch.Tensor) -> torch.Tensor:
    finite = torch.isfinite(poses).all(1)
    a1, a2 = poses[:, 3:6], poses[:, 6:9]
    ok = (a1.norm(dim=1) > MIN_ROT6D) & (a2.norm(dim=1) > MIN_ROT6D)
    ok &= torch.linalg.cross(a1, a2, dim=1).norm(dim=1) > MIN_ROT6D * a1.norm(dim=1) * a2.norm(dim=1)
    return finite & ok


def _as_object(obj: GraspObject | ObjectRef | str | Path) -> GraspObject:
    if isinstance(obj, GraspObject):
        return obj
    if isinstance(obj, ObjectRef):
        if not obj.mesh:
            raise InputError(f"{obj.name}: no mesh path")
        return load_object(obj.mesh, obj.scale, name=obj.name)
    if isinstance(obj, (str, Path)):
        return load_object(obj)
    raise InputError(f"cannot evaluate grasps on a {type(obj).__name__}; give a GraspObject, ObjectRef or mesh path")


def _object_name(obj) -> str:
    if isinstance(obj, (GraspObject, ObjectRef)):
        return obj.name
    return Path(obj).stem if isinstance(obj, (str, Path)) else str(obj)


@contextlib.contextmanager
def _one_thread():
    """Torch on one thread while preparing: the batches are small, so threads buy nothing, and a
    fixed thread count keeps the reductions (squeeze gradients, penetration) bit-identical on any
    machine."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(n)


def _penetration(hand, poses: torch.Tensor, sdf) -> np.ndarray:
    """Max depth (mm) of the hand inside the object per pose, in batches (bounded memory)."""
    with torch.no_grad():
        pen = [penetration_mm(hand, poses[s : s + CHUNK * 32], sdf) for s in range(0, len(poses), CHUNK * 32)]
    return torch.cat(pen).numpy() if pen else np.zeros(0)


def _prepare(k: int, obj, poses: torch.Tensor, protocol: Protocol, desc: HandDescription) -> _Prepared:
    if desc.name == DEFAULT_HAND:  # the cache entry every other ShadowHand caller of load_hand shares
        hand = load_hand(protocol.hand_points, protocol.hand_points_seed, torch.float64)
    else:
        hand = load_hand(protocol.hand_points, protocol.hand_points_seed, torch.float64, hand=desc)
    if poses.ndim != 2 or poses.shape[1] != hand.pose_dim:
        raise InputError(f"grasp poses must have shape (N, {hand.pose_dim}), got {tuple(poses.shape)}")
    poses = poses.detach().to(torch.float64).cpu()
    n = len(poses)
    valid = _valid_poses(poses)
    good = poses[valid].clone()
    q = good[:, 9:].clone()
    qc = hand.clamp_joints(q)
    good[:, 9:] = qc
    violation = np.zeros(n)
    violation[valid.numpy()] = (q - qc).abs().amax(1).numpy() if len(q) else 0.0
    joints = np.full((n, hand.num_joints), np.nan)
    joints[valid.numpy()] = qc.numpy()
    prep = _Prepared(_object_name(obj), n, valid.numpy(), violation, np.full(n, np.nan), joints, np.full(n, np.nan))
    try:
        g = _as_object(obj)
        prep.name = g.name
        parts = g.convex_parts
    except EvograspError as e:
        prep.error = str(e)
        return prep
    prep.pen[prep.valid] = _penetration(hand, good, g.sdf)
    target = squeeze_targets(hand, good, g.sdf, protocol.squeeze_offset, protocol.squeeze_distance)
    pre_pos = pre_q = None
    if protocol.execution == "approach":
        pos, q = pregrasp(hand, good, protocol.pregrasp_distance, protocol.pregrasp_open, protocol.pregrasp_open_max)
        prep.pre_pen[prep.valid] = _penetration(hand, torch.cat([pos, good[:, 3:9], q], 1), g.sdf)
        pre_pos, pre_q = pos.numpy(), q.numpy()
    # the ShadowHand's key is what it was before hands were a parameter; another hand's adds its name
    ident = f"{g.key}:{protocol!r}" if desc.name == DEFAULT_HAND else f"{g.key}:{protocol!r}:{desc.name}"
    key = hashlib.sha256(ident.encode()).hexdigest()[:24]
    spec = worker.SceneSpec(
        key, desc.xml(), hand.mjcf_joint_names, tuple(parts), protocol, desc.name, desc.root_body, desc.wrist_joints
    )
    try:
        scene = worker.scene_for(spec)  # compiled here once: a broken mesh fails here, not in a worker
    except Exception as e:  # MuJoCo raises ValueError with its compiler message
        prep.error = (
            f"{prep.name}: cannot build the simulation: {str(e).splitlines()[0] if str(e) else type(e).__name__}"
        )
        return prep
    prep.spec, prep.mass, prep.volume = spec, scene.mass, scene.volume * 1e6
    rot = rot6d_to_matrix(good[:, 3:9])
    quat = matrix_to_quat(rot).numpy()
    idx = np.nonzero(prep.valid)[0]
    t, q0, qt = good[:, :3].numpy(), qc.numpy(), target.numpy()
    for s in range(0, len(idx), CHUNK):
        sl = slice(s, s + CHUNK)
        pre = (None, None) if pre_pos is None else (pre_pos[sl], pre_q[sl])
        prep.chunks.append(worker.Chunk(k, idx[sl], t[sl], quat[sl], q0[sl], qt[sl], *pre))
    return prep


def _assemble(prep: _Prepared, batch: ShakeBatch, seconds: float, protocol: Protocol) -> ObjectResult:
    sim6, sim1 = batch.passed.all(1), batch.passed.any(1)
    admissible = prep.valid.copy()
    if protocol.max_penetration is not None:
        admissible &= np.nan_to_num(prep.pen, nan=np.inf) <= protocol.max_penetration * 1e3
    if protocol.max_pregrasp_penetration is not None and protocol.execution == "approach":
        admissible &= np.nan_to_num(prep.pre_pen, nan=np.inf) <= protocol.max_pregrasp_penetration * 1e3
    return ObjectResult(
        name=prep.name,
        protocol=protocol,
        suc6=sim6 & admissible,
        suc1=sim1 & admissible,
        sim_suc6=sim6,
        sim_suc1=sim1,
        admissible=admissible,
        pregrasp_pen_mm=prep.pre_pen,
        approach_drift_mm=batch.approach_drift * 1e3,
        directions=batch.passed,
        displacement_mm=batch.displacement * 1e3,
        rotation_deg=np.degrees(batch.rotation),
        pen_mm=prep.pen,
        contacts=batch.contacts,
        valid=prep.valid,
        squeeze_drift_mm=batch.squeeze_drift * 1e3,
        squeeze_held=batch.held,
        limit_violation_rad=prep.violation,
        unstable=batch.unstable,
        joints=prep.joints,
        error=prep.error,
        sim_seconds=seconds,
        mass_kg=prep.mass,
        volume_cm3=prep.volume,
    )


def _run(
    items: list[tuple],
    protocol: Protocol | str,
    workers: int | None,
    progress: bool,
    backend: str,
    hand: str | HandDescription = DEFAULT_HAND,
) -> SetResult:
    protocol = get_protocol(protocol)
    desc = get_hand(hand)
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise InputError(f"workers must be at least 1, got {workers}")
    t0 = time.perf_counter()
    with _one_thread():
        preps = [_prepare(k, obj, poses, protocol, desc) for k, (obj, poses) in enumerate(items)]
    batches = [ShakeBatch.empty(p.n) for p in preps]
    seconds = [0.0] * len(preps)
    specs = [p.spec for p in preps]
    chunks = [c for p in preps for c in p.chunks]
    total = sum(len(c.index) for c in chunks)
    bar = progress_bar(total=total, desc=f"shake test {protocol.version}", unit="grasp") if progress else None
    try:
        for obj, index, out, secs, _ in run_chunks(specs, chunks, workers, backend, bar.update if bar else None):
            b = batches[obj]
            for f in dataclasses.fields(ShakeBatch):
                getattr(b, f.name)[index] = getattr(out, f.name)
            seconds[obj] += secs
    finally:
        if bar is not None:
            bar.close()
    results = [_assemble(p, b, s, protocol) for p, b, s in zip(preps, batches, seconds)]
    merged: dict[str, ObjectResult] = {}
    for k, r in enumerate(results):
        if r.name in merged:  # two entries named alike (e.g. one mesh at two scales): keep both
            r.name = f"{r.name}#{k}"
        merged[r.name] = r
    return SetResult(protocol, merged, time.perf_counter() - t0, workers)


def evaluate_object(
    obj: GraspObject | ObjectRef | str | Path,
    poses: torch.Tensor,
    protocol: Protocol | str | None = None,
    workers: int | None = None,
    progress: bool = True,
    backend: str = "process",
    hand: str | HandDescription = DEFAULT_HAND,
) -> ObjectResult:
    """Shake-test ``poses`` (N, 9 + J) of one object for the hand named ``hand`` (default: the canonical
    ShadowHand, 33 numbers a pose). ``workers=None``: one per core.

    A missing or undecomposable mesh raises :class:`~evograsp.errors.InputError` here (a set
    evaluation reports it per object instead)."""
    res = _run([(obj, torch.as_tensor(poses))], protocol, workers, progress, backend, hand)
    (out,) = res.objects.values()
    if out.error:
        raise InputError(out.error)
    return out


def evaluate_set(
    grasps: GraspSet,
    protocol: Protocol | str | None = None,
    workers: int | None = None,
    progress: bool = True,
    backend: str = "process",
    hand: str | HandDescription | None = None,
) -> SetResult:
    """Shake-test every grasp of a :class:`GraspSet`, all objects sharing one pool of workers.

    ``hand``: the set's own (``grasps.hand``, the ShadowHand unless the set says otherwise) when None;
    naming another is an error."""
    if hand is None:
        hand = grasps.hand
    if get_hand(hand).name != grasps.hand:
        raise InputError(f"these grasps are of the {grasps.hand} hand, not the {get_hand(hand).name} hand")
    items = [(ref, grasps.poses[grasps.indices_of(k)]) for k, ref in enumerate(grasps.objects)]
    items = [it for it in items if len(it[1])]
    res = _run(items, protocol, workers, progress, backend, hand)
    res.skipped_objects = list(grasps.info.get("skipped_objects", []))
    return res
