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
from evograsp.data.table import Table, table_depth
from evograsp.errors import EvograspError, InputError
from evograsp.hand import load_hand
from evograsp.hand.registry import DEFAULT_HAND, HandDescription, get_hand
from evograsp.objects import GraspObject, load_object
from evograsp.physics import penetration_mm
from evograsp.pose import matrix_to_quat, rot6d_to_matrix
from evograsp.sim import worker
from evograsp.sim.parallel import default_workers, run_chunks
from evograsp.sim.pregrasp import fold_wrist, pregrasp, staged_waypoints
from evograsp.sim.protocol import DIRECTION_NAMES, Protocol, get_protocol, tabletop_protocol
from evograsp.sim.shake import ShakeBatch
from evograsp.sim.squeeze import squeeze_targets

#: A grasp set's per-grasp extras that carry its own pre-grasp and squeeze poses (e.g. converted from
#: DexGraspBench); a protocol that executes three waypoints uses them instead of its rule.
WAYPOINT_EXTRAS = ("pregrasp", "squeeze")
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
    #: (N,) MuJoCo's deepest hand-object contact (mm) at the grasp and at the pre-grasp (execution "staged")
    contact_pen_mm: np.ndarray = None
    pregrasp_contact_mm: np.ndarray = None
    blocked: np.ndarray = None  # (N,) bool, the pre-grasp overlapped the object (or itself) past the bound
    #: (N,) MuJoCo's deepest contact between two of the hand's own geoms at the pre-grasp (mm; execution "staged")
    pregrasp_self_mm: np.ndarray = None
    #: (N,) mm, how far the hand's lowest surface point went under the table over the pre-grasp, grasp and
    #: squeeze (tabletop protocols; None otherwise)
    table_pen_mm: np.ndarray | None = None
    table: float | None = None  # m, the table's height (tabletop protocols)
    error: str | None = None  # why the object could not be simulated (every grasp then fails)
    #: (N,) each grasp's position in the grasp set it came from (set by :func:`evaluate_set`)
    grasp_index: np.ndarray | None = None
    sim_seconds: float = 0.0  # worker CPU time spent simulating this object
    mass_kg: float = float("nan")
    volume_cm3: float = float("nan")

    def __len__(self) -> int:
        return len(self.suc6)

    @property
    def clamped(self) -> np.ndarray:
        return self.limit_violation_rad > 1e-6

    def reasons(self) -> list[str]:
        """Why each grasp passed or failed, in a few words (the first test it failed)."""
        p = self.protocol
        out = []
        for i in range(len(self)):
            if self.error:
                out.append("object not simulated")
            elif not self.valid[i]:
                out.append("invalid pose")
            elif self.blocked is not None and self.blocked[i]:
                bound = p.max_pregrasp_contact_depth
                if self.pregrasp_self_mm is None or (bound is not None and self.pregrasp_contact_mm[i] > bound * 1e3):
                    out.append(f"pre-grasp inside the object ({self.pregrasp_contact_mm[i]:.1f} mm)")
                else:
                    out.append(f"pre-grasp inside itself ({self.pregrasp_self_mm[i]:.1f} mm)")
            elif self.unstable[i]:
                out.append("unstable simulation")
            elif not self.squeeze_held[i]:
                out.append("object moved away during the execution")
            elif not self.sim_suc6[i] and p.tabletop:
                d, r = self.displacement_mm[i, 0], self.rotation_deg[i, 0]
                out.append(f"dropped in the lift ({d:.0f} mm / {r:.0f}° from its grasped pose in the hand)")
            elif not self.sim_suc6[i]:
                j = int(np.argmin(self.directions[i]))
                out.append(f"let go under the {DIRECTION_NAMES[j]} push")
            elif not self.admissible[i]:
                if p.max_penetration is not None and not self.pen_mm[i] <= p.max_penetration * 1e3:
                    out.append(f"penetration {self.pen_mm[i]:.1f} mm past {p.max_penetration * 1e3:g} mm")
                elif p.max_contact_depth is not None and not self.contact_pen_mm[i] <= p.max_contact_depth * 1e3:
                    out.append(f"contact depth {self.contact_pen_mm[i]:.1f} mm past {p.max_contact_depth * 1e3:g} mm")
                elif p.max_table_penetration is not None and not self.table_pen_mm[i] <= p.max_table_penetration * 1e3:
                    out.append(f"hand {self.table_pen_mm[i]:.1f} mm under the table")
                else:
                    out.append(f"pre-grasp penetration {self.pregrasp_pen_mm[i]:.1f} mm")
            else:
                out.append("held")
        return out

    def verdicts(self) -> list[dict]:
        """One record per grasp: index (in the grasp set), object, success (Suc.6), pen_mm, reason."""
        index = self.grasp_index if self.grasp_index is not None else np.arange(len(self))
        return [
            {
                "index": int(index[i]),
                "object": self.name,
                "success": bool(self.suc6[i]),
                "pen_mm": float(self.pen_mm[i]) if np.isfinite(self.pen_mm[i]) else None,
                "reason": why,
            }
            for i, why in enumerate(self.reasons())
        ]

    def summary(self) -> dict:
        out = _summary(self.protocol, [self])
        out["grasps_per_s"] = len(self) / self.sim_seconds if self.sim_seconds > 0 else float("nan")
        out.update(mass_kg=self.mass_kg, volume_cm3=self.volume_cm3, error=self.error)
        if self.protocol.tabletop:
            out["table"] = self.table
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

    def verdicts(self) -> list[dict]:
        """Every grasp's verdict (:meth:`ObjectResult.verdicts`), in the grasp set's order."""
        out = [v for r in self.objects.values() for v in r.verdicts()]
        return sorted(out, key=lambda v: v["index"])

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
        # execution "staged": MuJoCo's contact depth at the grasp (DexGraspBench's penetration), and the
        # share of grasps whose pre-grasp overlapped the object past the protocol's bound
        "contact_pen_mm": _mean(cat("contact_pen_mm")),
        "pregrasp_blocked": rate(cat("blocked")),
        **(_table_summary(results, rate) if protocol.tabletop else {}),
    }


def _table_summary(results: list[ObjectResult], rate) -> dict:
    """Tabletop protocols: the share of grasps whose hand went under the table, and their depth."""
    pen = np.concatenate([r.table_pen_mm for r in results]) if results else np.zeros(0)
    return {"under_table": rate(np.nan_to_num(pen) > 0), "table_pen_mm": _mean(pen)}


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
    waypoints: tuple | None = None  # execution "staged": the (pre-grasp, grasp, squeeze) poses simulated
    table_pen: np.ndarray | None = None  # (N,) mm under the table (tabletop protocols)
    table: float | None = None  # m, the table's height (tabletop protocols)
    spec: worker.SceneSpec | None = None
    chunks: list = field(default_factory=list)
    error: str | None = None
    mass: float = float("nan")
    volume: float = float("nan")


def valid_poses(poses: torch.Tensor) -> torch.Tensor:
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
def one_thread():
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


def _prepare(
    k: int,
    obj,
    poses: torch.Tensor,
    protocol: Protocol,
    desc: HandDescription,
    given: tuple | None = None,
    table: Table | None = None,
) -> _Prepared:
    # load_hand caches by description: a ShadowHand here is the model every other caller of it shares
    hand = load_hand(protocol.hand_points, protocol.hand_points_seed, torch.float64, hand=desc)
    if poses.ndim != 2 or poses.shape[1] != hand.pose_dim:
        raise InputError(f"grasp poses must have shape (N, {hand.pose_dim}), got {tuple(poses.shape)}")
    poses = poses.detach().to(torch.float64).cpu()
    n = len(poses)
    valid = valid_poses(poses)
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
    if protocol.tabletop:
        try:
            prep.table = (table or Table()).height_for(g)
        except EvograspError as e:
            prep.error = str(e)
            return prep
    prep.pen[prep.valid] = _penetration(hand, good, g.sdf)
    staged = protocol.execution == "staged"
    if staged:
        pre, sq = executed_waypoints(hand, good, g.sdf, protocol, given, valid)
        if protocol.tabletop:  # the hand as generated (before the wrist folds into the root), forearm included
            depth = torch.stack([table_depth(hand, w, prep.table) for w in (pre, good, sq)]).amax(0)
            prep.table_pen = np.full(n, np.nan)
            prep.table_pen[prep.valid] = depth.numpy() * 1e3
        if protocol.rigid_wrist:
            good, pre, sq = fold_wrist(hand, good), fold_wrist(hand, pre), fold_wrist(hand, sq)
        prep.waypoints = (pre, good, sq)
        prep.pre_pen[prep.valid] = _penetration(hand, pre, g.sdf)
        target = sq[:, 9:]
    else:
        target = squeeze_targets(hand, good, g.sdf, protocol.squeeze_offset, protocol.squeeze_distance)
    pre_pos = pre_q = None
    if protocol.execution == "approach":
        pos, q = pregrasp(hand, good, protocol.pregrasp_distance, protocol.pregrasp_open, protocol.pregrasp_open_max)
        prep.pre_pen[prep.valid] = _penetration(hand, torch.cat([pos, good[:, 3:9], q], 1), g.sdf)
        pre_pos, pre_q = pos.numpy(), q.numpy()
    # the scene's key within this process and its workers (never stored): object, protocol, hand
    ident = f"{g.key}:{protocol!r}:{desc.name}"
    if prep.table is not None:
        ident += f":table={prep.table!r}"
    key = hashlib.sha256(ident.encode()).hexdigest()[:24]
    xml = desc.benchmark_xml if protocol.hand_geometry == "benchmark" and desc.benchmark_xml is not None else desc.xml
    spec = worker.SceneSpec(
        key,
        xml(),
        hand.mjcf_joint_names,
        tuple(parts),
        protocol,
        desc.name,
        desc.root_body,
        desc.wrist_joints,
        desc.arm_bodies,
        desc.coupled_joints,
        prep.table,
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
    t, q0, qt = good[:, :3].numpy(), good[:, 9:].numpy(), target.numpy()
    extra = {}
    if staged:
        pre, _, sq = prep.waypoints
        extra = dict(
            pre_pos=pre[:, :3].numpy(),
            q_pre=pre[:, 9:].numpy(),
            pre_quat=matrix_to_quat(rot6d_to_matrix(pre[:, 3:9])).numpy(),
            sq_pos=sq[:, :3].numpy(),
            sq_quat=matrix_to_quat(rot6d_to_matrix(sq[:, 3:9])).numpy(),
        )
    elif pre_pos is not None:
        extra = dict(pre_pos=pre_pos, q_pre=pre_q)
    for s in range(0, len(idx), CHUNK):
        sl = slice(s, s + CHUNK)
        part = {key: v[sl] for key, v in extra.items()}
        prep.chunks.append(worker.Chunk(k, idx[sl], t[sl], quat[sl], q0[sl], qt[sl], **part))
    return prep


def executed_waypoints(hand, good: torch.Tensor, sdf, protocol: Protocol, given: tuple | None, valid: torch.Tensor):
    """The pre-grasp and squeeze poses of the valid grasps: the grasp's own (``given``, all N) or the rule's.

    A given pre-grasp is a state, clamped to the joint limits like the grasp; a given squeeze is a servo
    target and stays as it is (past a limit it presses the joint against it, as in DexGraspBench)."""
    if given is None:
        return staged_waypoints(hand, good, sdf, protocol)
    pre, sq = (torch.as_tensor(w, dtype=torch.float64)[valid].clone() for w in given)
    if not (bool(torch.isfinite(pre).all()) and bool(torch.isfinite(sq).all())):
        raise InputError("a grasp's pre-grasp or squeeze pose is not finite")
    pre[:, 9:] = hand.clamp_joints(pre[:, 9:])
    return pre, sq


def _assemble(prep: _Prepared, batch: ShakeBatch, seconds: float, protocol: Protocol) -> ObjectResult:
    sim6, sim1 = batch.passed.all(1), batch.passed.any(1)
    admissible = prep.valid.copy()
    if protocol.max_penetration is not None:
        admissible &= np.nan_to_num(prep.pen, nan=np.inf) <= protocol.max_penetration * 1e3
    if protocol.max_pregrasp_penetration is not None and protocol.execution in ("approach", "staged"):
        admissible &= np.nan_to_num(prep.pre_pen, nan=np.inf) <= protocol.max_pregrasp_penetration * 1e3
    if protocol.max_contact_depth is not None:
        admissible &= np.nan_to_num(batch.grasp_depth, nan=np.inf) <= protocol.max_contact_depth
    table_pen = prep.table_pen if prep.table_pen is not None else np.full(prep.n, np.nan)
    if protocol.tabletop and protocol.max_table_penetration is not None:
        admissible &= np.nan_to_num(table_pen, nan=np.inf) <= protocol.max_table_penetration * 1e3
    return ObjectResult(
        name=prep.name,
        protocol=protocol,
        suc6=sim6 & admissible,
        suc1=sim1 & admissible,
        sim_suc6=sim6,
        sim_suc1=sim1,
        admissible=admissible,
        pregrasp_pen_mm=prep.pre_pen,
        contact_pen_mm=batch.grasp_depth * 1e3,
        pregrasp_contact_mm=batch.pregrasp_depth * 1e3,
        pregrasp_self_mm=batch.pregrasp_self_depth * 1e3,
        blocked=batch.blocked,
        table_pen_mm=table_pen if protocol.tabletop else None,
        table=prep.table,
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
    table: Table | None = None,
) -> SetResult:
    desc = get_hand(hand)
    protocol = _with_table(protocol, table).for_hand(desc)  # the hand's own servo constants, where it has them
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise InputError(f"workers must be at least 1, got {workers}")
    t0 = time.perf_counter()
    with one_thread():
        preps = [_prepare(k, it[0], it[1], protocol, desc, *it[2:], table=table) for k, it in enumerate(items)]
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


def _with_table(protocol: Protocol | str | None, table: Table | None) -> Protocol:
    """The protocol that judges grasps on ``table``: a staged one's tabletop variant (a tabletop protocol
    without a table puts one at each object's lowest vertex)."""
    if table is None:
        return get_protocol(protocol)
    return tabletop_protocol(protocol)


def evaluate_object(
    obj: GraspObject | ObjectRef | str | Path,
    poses: torch.Tensor,
    protocol: Protocol | str | None = None,
    workers: int | None = None,
    progress: bool = True,
    backend: str = "process",
    hand: str | HandDescription = DEFAULT_HAND,
    waypoints: tuple[torch.Tensor, torch.Tensor] | None = None,
    table: Table | None = None,
) -> ObjectResult:
    """Shake-test ``poses`` (N, 9 + J) of one object for the hand named ``hand`` (default: the canonical
    ShadowHand, 33 numbers a pose). ``workers=None``: one per core. ``waypoints``: the grasps' own
    (pre-grasp, squeeze) poses, each (N, 9 + J), for a protocol that executes three waypoints (None: the
    protocol's rule makes them). ``table``: a :class:`~evograsp.data.table.Table` under the object, judged
    with the protocol's tabletop variant (``v3`` → ``v3-table``: rest on the table, execute, lift 10 cm).

    A missing or undecomposable mesh raises :class:`~evograsp.errors.InputError` here (a set
    evaluation reports it per object instead)."""
    item = (obj, torch.as_tensor(poses), waypoints)
    res = _run([item], protocol, workers, progress, backend, hand, table)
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
    table: Table | None = None,
) -> SetResult:
    """Shake-test every grasp of a :class:`GraspSet`, all objects sharing one pool of workers.

    ``hand``: the set's own (``grasps.hand``, the ShadowHand unless the set says otherwise) when None;
    naming another is an error. ``table``: the table under every object (None: the one the set's
    ``info["table"]`` records, if any), judged with the protocol's tabletop variant."""
    if hand is None:
        hand = grasps.hand
    if get_hand(hand).name != grasps.hand:
        raise InputError(f"these grasps are of the {grasps.hand} hand, not the {get_hand(hand).name} hand")
    own = WAYPOINT_EXTRAS[0] in grasps.extras and WAYPOINT_EXTRAS[1] in grasps.extras
    items, used = [], []
    for k, ref in enumerate(grasps.objects):
        idx = grasps.indices_of(k)
        if not len(idx):
            continue
        used.append(k)
        given = tuple(grasps.extras[e][idx] for e in WAYPOINT_EXTRAS) if own else None
        items.append((ref, grasps.poses[idx], given))
    if table is None:
        table = Table.from_info(grasps.info)
    res = _run(items, protocol, workers, progress, backend, hand, table)
    for r, k in zip(res.objects.values(), used):
        r.grasp_index = grasps.indices_of(k).numpy()
    res.skipped_objects = list(grasps.info.get("skipped_objects", []))
    return res


def waypoint_table_depth(
    obj: GraspObject,
    poses: torch.Tensor,
    height: float,
    protocol: Protocol | str | None = None,
    hand: str | HandDescription = DEFAULT_HAND,
) -> np.ndarray:
    """(N,) mm: how far each grasp's ``hand`` (its surface points, forearm included) goes under a table at
    ``height`` over the waypoints ``protocol`` (staged; default the current one) executes — the pre-grasp,
    the grasp and the squeeze of its rule, as :func:`_prepare` makes them; NaN for an invalid pose."""
    protocol = get_protocol(protocol).for_hand(get_hand(hand))
    if protocol.execution != "staged":
        raise InputError(f"protocol {protocol.version} has no staged waypoints to keep above a table")
    hand = load_hand(protocol.hand_points, protocol.hand_points_seed, torch.float64, hand=get_hand(hand))
    poses = torch.as_tensor(poses).detach().to(torch.float64).cpu()
    valid = valid_poses(poses)
    good = poses[valid].clone()
    good[:, 9:] = hand.clamp_joints(good[:, 9:])
    out = np.full(len(poses), np.nan)
    with one_thread():
        pre, sq = staged_waypoints(hand, good, obj.sdf, protocol)
        depth = torch.stack([table_depth(hand, w, height) for w in (pre, good, sq)]).amax(0)
    out[valid.numpy()] = depth.numpy() * 1e3
    return out
