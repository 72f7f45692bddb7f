"""Grasps as robot trajectories: the waypoints the judge executes, timed as it executes them (docs/FORMAT.md).

A grasp file names poses; a robot needs a motion. For a protocol that executes three waypoints
(``execution="staged"``: v3, dexgraspbench) the motion is pre-grasp → grasp → squeeze, each stage
``stage_time`` long, and the waypoints are the judge's own: the grasp's extras ``pregrasp`` / ``squeeze``
where it has them, else :func:`evograsp.sim.pregrasp.staged_waypoints`, both through the judge's preparation
(:mod:`evograsp.sim.evaluate`), so what is written is what was judged. Written as JSON shaped like ROS
``trajectory_msgs/JointTrajectory`` (one per grasp, plus the hand root's pose at each point) or as the
same numbers in an ``.npz``; the JSON Schema ships in ``evograsp/data/schemas/trajectory.schema.json``.

On a table (the grasp file's ``info["table"]``, or ``table=``) the protocol is its tabletop variant (``v3`` →
``v3-table``), the file's ``table`` is ``{"height": z, "normal": [0, 0, 1]}``, and each grasp ends with a
``lift`` point: the squeeze's joints with the root ``lift_distance`` higher, ``lift_time`` after the squeeze.
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import torch

from evograsp.errors import InputError

TRAJECTORY_FORMAT = "evograsp.trajectory/1"
TRAJECTORY_FORMATS = ("json", "npz")
#: every name a point may have, in the order they happen; this version writes the middle three
POINT_NAMES = ("approach", "pregrasp", "grasp", "squeeze", "lift")
STAGED_POINTS = ("pregrasp", "grasp", "squeeze")
TABLE_POINTS = (*STAGED_POINTS, "lift")
UNITS = {"length": "m", "angle": "rad"}


def schema() -> dict:
    """The trajectory JSON's JSON Schema (draft 2020-12), as shipped with the package."""
    text = resources.files("evograsp.data").joinpath("schemas", "trajectory.schema.json").read_text()
    return json.loads(text)


@dataclass(frozen=True)
class Trajectories:
    """The trajectories of G grasps of one object, P points each, for a hand of J joints (float64)."""

    hand: str
    protocol: str
    waypoints: str  # where the pre-grasp and squeeze come from: "the grasps' own" or "protocol <v>'s rule"
    joint_names: tuple[str, ...]  # the hand's MJCF joints, in its pose order
    root_body: str
    object_name: str
    object_mesh: str  # as the grasp set gives it (absolute, or relative to the working folder)
    object_scale: float
    index: np.ndarray  # (G,) int64, each grasp's position in the grasp file
    point_names: tuple[str, ...]  # (P,)
    time_from_start: np.ndarray  # (P,) s, strictly increasing
    positions: np.ndarray  # (G, P, J) rad
    root_position: np.ndarray  # (G, P, 3) m, the root body's origin in the object frame
    root_quaternion: np.ndarray  # (G, P, 4) (w, x, y, z), w ≥ 0
    table: float | None = None  # m, the height of the table under the object (normal +z); None: none

    def __len__(self) -> int:
        return len(self.index)

    def mesh_relative_to(self, folder: str | os.PathLike) -> str:
        """The mesh path as a file in ``folder`` should name it: relative to that folder (results carry no
        absolute paths), absolute only where no relative path exists (another drive)."""
        mesh = Path(self.object_mesh).resolve()
        try:
            return Path(os.path.relpath(mesh, Path(folder).resolve())).as_posix()
        except ValueError:  # pragma: no cover - Windows, another drive
            return str(mesh)

    def to_json(self, mesh: str | None = None) -> dict:
        """The JSON document (docs/FORMAT.md, "Robot trajectories"); ``mesh``: the path to write for the object."""
        names, times = self.point_names, self.time_from_start
        grasps = []
        for g in range(len(self)):
            points = [
                {
                    "name": names[p],
                    "time_from_start": float(times[p]),
                    "positions": self.positions[g, p].tolist(),
                    "root": {
                        "position": self.root_position[g, p].tolist(),
                        "quaternion": self.root_quaternion[g, p].tolist(),
                    },
                }
                for p in range(len(names))
            ]
            grasps.append({"index": int(self.index[g]), "joint_names": list(self.joint_names), "points": points})
        return {
            "format": TRAJECTORY_FORMAT,
            "hand": self.hand,
            "root_body": self.root_body,
            "frame": "object",
            "units": dict(UNITS),
            "protocol": self.protocol,
            "waypoints": self.waypoints,
            "object": {
                "name": self.object_name,
                "mesh": self.object_mesh if mesh is None else mesh,
                "scale": self.object_scale,
            },
            "table": None if self.table is None else {"height": float(self.table), "normal": [0.0, 0.0, 1.0]},
            "grasps": grasps,
        }

    def arrays(self, mesh: str | None = None) -> dict[str, np.ndarray]:
        """The same content as plain arrays (strings as unicode arrays: ``np.load(allow_pickle=False)`` reads them);
        on a table also ``table_height`` (m) and ``table_normal`` (3,)."""
        table = (
            {}
            if self.table is None
            else {
                "table_height": np.array(self.table, dtype=np.float64),
                "table_normal": np.array([0.0, 0.0, 1.0]),
            }
        )
        return {
            **table,
            "format": np.array(TRAJECTORY_FORMAT),
            "hand": np.array(self.hand),
            "root_body": np.array(self.root_body),
            "frame": np.array("object"),
            "length_unit": np.array(UNITS["length"]),
            "angle_unit": np.array(UNITS["angle"]),
            "protocol": np.array(self.protocol),
            "waypoints": np.array(self.waypoints),
            "object_name": np.array(self.object_name),
            "object_mesh": np.array(self.object_mesh if mesh is None else mesh),
            "object_scale": np.array(self.object_scale, dtype=np.float64),
            "joint_names": np.array(self.joint_names),
            "point_names": np.array(self.point_names),
            "index": self.index.astype(np.int64),
            "time_from_start": self.time_from_start.astype(np.float64),
            "positions": self.positions.astype(np.float64),
            "root_position": self.root_position.astype(np.float64),
            "root_quaternion": self.root_quaternion.astype(np.float64),
        }


def stage_times(protocol) -> np.ndarray:
    """s: when a staged execution reaches each of pre-grasp, grasp, squeeze. The hand starts at the pre-grasp
    and each stage lasts ``stage_time`` (``stage_substeps`` jumps of ``stage_time / stage_substeps``; the judge
    sets each jump's target at the jump's start, so its steps lead the linear ramp by one jump)."""
    return np.array([0.0, protocol.stage_time, 2.0 * protocol.stage_time])


def _object_of(grasps, name: str | None) -> int:
    """The index of the grasp set's one object (or of the one named ``name``) that has grasps."""
    used = [k for k, n in enumerate(grasps.counts()) if n]
    if name is not None:
        match = [k for k in used if grasps.objects[k].name == name]
        if len(match) != 1:
            names = ", ".join(grasps.objects[k].name for k in used)
            what = "no grasps of" if not match else f"{len(match)} objects named"
            raise InputError(f"the grasp set has {what} '{name}' (its objects with grasps: {names})")
        return match[0]
    if len(used) != 1:
        names = ", ".join(grasps.objects[k].name for k in used[:6]) + (", …" if len(used) > 6 else "")
        if not used:
            raise InputError("the grasp set has no grasps")
        raise InputError(
            f"the grasp set holds grasps of {len(used)} objects ({names}): a trajectory file is of one object; "
            "choose it with --object NAME (one file per object)"
        )
    return used[0]


def trajectories(grasps, protocol=None, object_name: str | None = None, table=None) -> Trajectories:
    """The trajectories of a grasp set's grasps of one object (its only one, or ``object_name``) as
    ``protocol`` (default: the current one) executes them: pre-grasp, grasp, squeeze.

    The grasp point is the file's pose (root and joints, float32 → float64 exactly; joints past the hand's
    limits clamped, as the judge clamps them). The pre-grasp and squeeze are the judge's (see the module
    docstring), clamped to the limits (the judge's servo would press a squeeze target past a limit
    against the joint's stop; a robot's controller refuses one). With ``rigid_wrist`` the judge holds the
    wrist at 0 and moves the root instead; the grasps' wrist angles are constant along the trajectory, so the
    poses written here put every body past the wrist where the judge's do.

    ``table``: a :class:`~evograsp.data.table.Table` (None: the one the grasp file records, if any; see the
    module docstring)."""
    from evograsp.data.table import Table
    from evograsp.hand import load_hand
    from evograsp.hand.registry import get_hand
    from evograsp.objects import load_object
    from evograsp.pose import matrix_to_quat, rot6d_to_matrix

    # the judge's own preparation: one source of truth for what it executes
    from evograsp.sim.evaluate import WAYPOINT_EXTRAS, executed_waypoints, one_thread, valid_poses
    from evograsp.sim.protocol import get_protocol, tabletop_protocol

    if table is None:
        table = Table.from_info(grasps.info)
    proto = get_protocol(protocol) if table is None else tabletop_protocol(protocol)
    if proto.execution != "staged":
        raise InputError(
            f"protocol {proto.version} executes '{proto.execution}', not pre-grasp → grasp → squeeze: "
            "a trajectory is written for a staged protocol (v3, dexgraspbench)"
        )
    k = _object_of(grasps, object_name)
    ref = grasps.objects[k]
    if not ref.mesh:
        raise InputError(f"object '{ref.name}' has no mesh path: a trajectory names the object's mesh")
    desc = get_hand(grasps.hand)
    # the judge's hand (its surface points place the squeeze), as evaluate._prepare loads it
    args = (proto.hand_points, proto.hand_points_seed, torch.float64)
    hand = load_hand(*args, hand=desc.name)
    idx = grasps.indices_of(k)
    poses = grasps.poses[idx].to(torch.float64)
    valid = valid_poses(poses)
    if not bool(valid.all()):
        bad = int(idx[~valid][0])
        raise InputError(f"grasp {bad} has a pose that is not finite or whose rotation is degenerate: no trajectory")
    good = poses.clone()
    good[:, 9:] = hand.clamp_joints(poses[:, 9:])
    own = all(e in grasps.extras for e in WAYPOINT_EXTRAS)
    given = tuple(grasps.extras[e][idx] for e in WAYPOINT_EXTRAS) if own else None
    obj = load_object(ref.mesh, ref.scale, name=ref.name)
    height = table.height_for(obj) if table is not None else None
    with one_thread():  # as the judge prepares: bit-identical squeeze targets on any machine
        pre, sq = executed_waypoints(hand, good, obj.sdf, proto, given, valid)
    sq = sq.clone()
    sq[:, 9:] = hand.clamp_joints(sq[:, 9:])
    points = [pre, good, sq]
    times = stage_times(proto)
    if height is not None:  # straight up from the squeeze, the joints held, as the judge lifts
        lift = sq.clone()
        lift[:, 2] += proto.lift_distance
        points.append(lift)
        times = np.append(times, times[-1] + proto.lift_time)
    stacked = torch.stack(points, 1)  # (G, P, 9 + J)
    rot = rot6d_to_matrix(stacked[..., 3:9])
    return Trajectories(
        hand=desc.name,
        protocol=proto.version,
        waypoints="the grasps' own" if own else f"protocol {proto.version}'s rule",
        joint_names=tuple(desc.mjcf_joint_names),
        root_body=desc.root_body,
        object_name=ref.name,
        object_mesh=ref.mesh,
        object_scale=float(ref.scale),
        index=idx.numpy().astype(np.int64),
        point_names=STAGED_POINTS if height is None else TABLE_POINTS,
        time_from_start=times,
        positions=stacked[..., 9:].numpy(),
        root_position=stacked[..., :3].numpy(),
        root_quaternion=matrix_to_quat(rot).numpy(),
        table=height,
    )


def export_trajectories(
    grasps, out: str | os.PathLike, format: str = "json", protocol=None, object_name=None, table=None
):
    """Write :func:`trajectories` of ``grasps`` to the file ``out`` as ``format`` (json or npz), atomically;
    → the :class:`Trajectories` written. The object's mesh is named relative to ``out``'s folder."""
    from evograsp.jsonio import dumps
    from evograsp.paths import atomic_write_bytes, atomic_write_text

    if format not in TRAJECTORY_FORMATS:
        raise InputError(f"unknown trajectory format '{format}' (use one of {', '.join(TRAJECTORY_FORMATS)})")
    out = Path(out)
    traj = trajectories(grasps, protocol, object_name, table)
    mesh = traj.mesh_relative_to(out.parent)
    if format == "json":
        atomic_write_text(out, dumps(traj.to_json(mesh), indent=1) + "\n")
    else:
        buf = io.BytesIO()
        np.savez(buf, **traj.arrays(mesh))  # into memory: np.savez would add ".npz" to a path without it
        atomic_write_bytes(out, buf.getvalue())
    return traj
