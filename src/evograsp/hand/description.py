"""What a hand is to the pipeline: one frozen :class:`HandDescription`, and the :class:`PointRules` its point
sets follow.

A description carries everything generic code asks about a hand: its MJCF, root body, joints, palm normal,
flexion joints, fingertips, wrist and arm, coupled joints, and (``point_rules``) how its surface points,
contact candidates, self-penetration keypoints and fingers come from its compiled MJCF. Nothing outside a
hand's own description tests its name: :func:`~evograsp.hand.load_hand` builds every hand one way, from
the description alone.

:class:`PointRules` is the generic rule set and every description's default (the Menagerie hands, LEAP and
Allegro): the sets follow from the geometry and the kinematics (:mod:`evograsp.hand.geometry`, ``*_any``).
A hand with hand-made sets subclasses it and overrides what differs (the ShadowHand's capsule patches and
palm grid: :class:`evograsp.hand.shadow.points.ShadowPointRules`). Registered descriptions are in
:mod:`evograsp.hand.registry`; docs/ARCHITECTURE.md ("Adding a hand") shows how to write one.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from evograsp.errors import InputError
from evograsp.hand import geometry

if TYPE_CHECKING:
    from evograsp.hand.kinematics import KinematicTree

#: dense surface sample the generic contact candidates and keypoints are chosen from
CANDIDATE_SAMPLE = 8192


@dataclass(frozen=True)
class PointSets:
    """A hand's collision geoms and its link-fixed point sets, in tree body indices and body frames."""

    geoms: list[geometry.Geom]
    surface: tuple[np.ndarray, np.ndarray, np.ndarray]  # body (N,), local (N, 3), outward normal (N, 3)
    contacts: tuple[np.ndarray, np.ndarray]  # body (C,), local (C, 3)
    #: body (K,) sorted by body, local (K, 3), and the (K, K) mask of the pairs SRF compares
    keypoints: tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class PointRules:
    """The generic rules (docs/HANDS.md): meshes collide as their convex hulls; the surface spreads over
    every collision geom by area; the contact candidates are the palmar side of each finger link (the side
    that moves into an object as the hand closes) and the front of the palm; a finger is a subtree hanging
    from the root. Field-less and frozen, so descriptions compare and hash by value (``load_hand``'s cache)."""

    def fingers(self, body_names: tuple[str, ...], parent: tuple[int, ...]) -> tuple[Hashable | None, ...]:
        """The finger of each tree body (a hashable key; None: the palm, the wrist or the forearm). Here: the
        index of the root's child whose subtree holds it."""
        finger: list[int | None] = []
        for i, p in enumerate(parent):
            finger.append(None if p < 0 else (i if p == 0 else finger[p]))
        return tuple(finger)

    def point_sets(
        self, desc: HandDescription, model: mujoco.MjModel, tree: KinematicTree, n_surface: int, seed: int
    ) -> PointSets:
        """The geoms and point sets of ``desc``'s compiled MJCF ``model``: ``n_surface`` surface points sampled
        with ``seed``; the contact candidates and keypoints are fixed (they do not depend on the seed)."""
        index = {model.body(n).id: i for i, n in enumerate(tree.body_names)}
        geoms = geometry.hull_geoms(geometry.collision_geoms(model, index))
        surface = geometry.sample_surface_any(geoms, n_surface, seed)
        db, dp, dn = geometry.sample_surface_any(geoms, CANDIDATE_SAMPLE, seed=0)
        closing = closing_velocity(model, mujoco.MjData(model), desc, tree, db, dp)
        contacts = geometry.contact_candidates_any(db, dp, dn, closing, np.asarray(desc.palm_normal))
        finger = tuple(-1 if f is None else f for f in self.fingers(tree.body_names, tree.parent))
        keypoints = geometry.keypoints_any(db, dp, finger)  # emitted by body already
        return PointSets(geoms, surface, contacts, keypoints)


#: the rules a description follows unless it names its own
GENERIC_POINTS = PointRules()


@dataclass(frozen=True)
class HandDynamics:
    """A hand's own servo, joint and mount constants, as its benchmark simulates it (e.g. the gains in
    DexGraspBench's hand file and where its mocap weld holds it): a protocol that judges each hand with its own
    (``Protocol.hand_dynamics``, v3) takes every value set here instead of its own; None keeps the protocol's.
    SI units (N·m/rad, N·m·s/rad, N·m, kg·m², s, m)."""

    kp: float | None = None  # the position servo's stiffness
    kv: float | None = None  # its velocity gain (the protocol's default: none)
    #: False: the servo's force is unlimited (no ``forcerange``); True: limited to ±``force_limit``
    force_limited: bool | None = None
    force_limit: float | None = None
    #: True: a servo target past its joint's range is clamped to the range (a ``ctrlrange`` as the joint's)
    ctrl_limited: bool | None = None
    joint_damping: float | None = None
    joint_armature: float | None = None
    joint_frictionloss: float | None = None
    #: True: the hand is held by a weld to its mocap target (a mount that gives a little), not moved rigidly
    welded_root: bool | None = None
    root_weld_timeconst: float | None = None  # s, the weld's stiffness (MuJoCo solref time constant)
    #: m, root frame: the point the weld holds the hand at (its benchmark's hand frame; the root's origin: None)
    root_mount: tuple[float, float, float] | None = None
    #: where the values come from (docs/EVAL.md lists each)
    source: str = ""

    def __post_init__(self):
        for f in ("kp", "force_limit"):
            v = getattr(self, f)
            if v is not None and not v > 0:
                raise InputError(f"hand dynamics: {f} must be positive or None, got {v}")
        for f in ("kv", "joint_damping", "joint_armature", "joint_frictionloss"):
            v = getattr(self, f)
            if v is not None and not v >= 0:
                raise InputError(f"hand dynamics: {f} must be non-negative or None, got {v}")
        if self.root_weld_timeconst is not None and not self.root_weld_timeconst > 0:
            raise InputError(f"hand dynamics: root_weld_timeconst must be positive, got {self.root_weld_timeconst}")
        if self.root_mount is not None and len(self.root_mount) != 3:
            raise InputError("hand dynamics: root_mount must be 3 numbers")


def closing_velocity(model, data, desc: HandDescription, tree: KinematicTree, body, local) -> np.ndarray:
    """Body-frame velocity (N, 3) of each point when every flexion joint closes at 1 rad/s, at the open hand."""
    data.qpos[:] = desc.open_joints
    mujoco.mj_kinematics(model, data)
    mids = [model.body(n).id for n in tree.body_names]
    jids = [model.joint(n).id for n in desc.mjcf_joint_names]
    sign = dict(zip(desc.flexion_joints, desc.closing_sign))
    out = np.zeros_like(local)
    for b in np.unique(body):
        sel = body == b
        rot, pos = data.xmat[mids[b]].reshape(3, 3), data.xpos[mids[b]]
        world = local[sel] @ rot.T + pos
        vel = np.zeros_like(world)
        i = b
        while i > 0:  # the hinges between this body and the root
            j = tree.joint[i]
            if j >= 0 and j in sign:
                jid = jids[j]
                vel += sign[j] * np.cross(data.xaxis[jid], world - data.xanchor[jid])
            i = tree.parent[i]
        out[sel] = vel @ rot
    return out


@dataclass(frozen=True)
class HandDescription:
    """Everything the pipeline needs to know about one hand:

    * its MJCF (a function of no arguments, so the description stays small and picklable by name),
    * its root body (the body a pose places; the judge drives it as a mocap body),
    * its joints in pose order (a pose is translation 3 + rot6d 6 + these joints),
    * the palm's outward normal in the root frame (the approach direction of the pre-grasp),
    * its flexion joints, the sign that closes each, and the open configuration a pre-grasp opens them to,
    * its fingertip bodies, and how many leading joints are a wrist (driven by a stiffer servo),
    * the rules its point sets and fingers follow (:class:`PointRules`; the generic ones by default),
    * its own servo and joint constants, where it is simulated with other ones than the protocol's
      (:class:`HandDynamics`; None: the protocol's),
    * its own sampling defaults, where its shipped model wants other ones than the shared defaults.

    A registered description pickles by name (:mod:`evograsp.hand.registry` registers that), so its xml
    builder need not be picklable.
    """

    name: str
    xml: Callable[[], str]  # the simulation MJCF: collision geometry only, root a mocap body, no actuators
    root_body: str
    mjcf_joint_names: tuple[str, ...]  # MJCF joint names, in pose order (= MuJoCo's joint order)
    joint_names: tuple[str, ...]  # the names a pose's joints go by (e.g. in data files)
    palm_normal: tuple[float, float, float]  # unit, root frame
    flexion_joints: tuple[int, ...]  # pose indices of the joints that close the hand
    closing_sign: tuple[float, ...]  # per flexion joint: +1 if increasing the angle closes it, −1 otherwise
    open_joints: tuple[float, ...]  # per joint: the open hand (a pre-grasp opens flexion joints towards it)
    fingertip_bodies: tuple[str, ...]
    wrist_joints: int = 0  # the first this many joints are a wrist (the judge's wrist servo drives them)
    #: bodies that are the arm's rather than the hand's (a protocol may take them out of contact)
    arm_bodies: tuple[str, ...] = ()
    #: pairs of joint indices a real hand drives together (one tendon, one actuator on their sum)
    coupled_joints: tuple[tuple[int, int], ...] = ()
    #: how the surface points, contact candidates, keypoints and fingers come from the MJCF
    point_rules: PointRules = GENERIC_POINTS
    #: a point in the root frame where the hand's grasps close: a generation model's translation anchor
    #: (None: :func:`evograsp.models.config.grasp_centre` computes one from the fingertips)
    grasp_anchor: tuple[float, float, float] | None = None
    #: its own servo and joint constants, which a protocol with ``hand_dynamics`` (v3) judges it with
    #: (None: the protocol's; :class:`HandDynamics`)
    dynamics: HandDynamics | None = None
    #: the MJCF with the collision shapes (and self-contacts) of the hand file the field's benchmark simulates,
    #: on this description's kinematics, where they differ from ``xml``'s (a protocol with ``hand_geometry``
    #: "benchmark" judges with it); None: ``xml`` is already that file's
    benchmark_xml: Callable[[], str] | None = None
    #: this hand's own sampling defaults, as (field, value) pairs of
    #: :class:`~evograsp.sampling.defaults.SamplingConfig`, where they differ from the shared ones; chosen for the
    #: hand's shipped model on training and development objects (docs/GENERATION.md, "Per-hand defaults").
    #: :func:`~evograsp.sampling.defaults.sampling_defaults` applies them
    sampling: tuple[tuple[str, bool | int | float | str], ...] = ()

    def __post_init__(self):
        n = len(self.mjcf_joint_names)
        if not self.name or n == 0:
            raise InputError("a hand description needs a name and at least one joint")
        if len(self.joint_names) != n or len(self.open_joints) != n:
            raise InputError(f"hand {self.name}: joint_names and open_joints must have one entry per joint ({n})")
        if len(set(self.mjcf_joint_names)) != n:
            raise InputError(f"hand {self.name}: joint names repeat")
        if len(self.closing_sign) != len(self.flexion_joints) or any(s not in (1.0, -1.0) for s in self.closing_sign):
            raise InputError(f"hand {self.name}: one closing sign (±1) per flexion joint")
        if any(not 0 <= i < n for i in self.flexion_joints) or len(set(self.flexion_joints)) != len(
            self.flexion_joints
        ):
            raise InputError(f"hand {self.name}: flexion joints must be distinct indices below {n}")
        if abs(sum(c * c for c in self.palm_normal) - 1.0) > 1e-6:
            raise InputError(f"hand {self.name}: the palm normal must be a unit vector")
        if not 0 <= self.wrist_joints <= n:
            raise InputError(f"hand {self.name}: wrist_joints must be between 0 and {n}")
        if not self.fingertip_bodies:
            raise InputError(f"hand {self.name}: no fingertip bodies")
        flat = [i for pair in self.coupled_joints for i in pair]
        if any(len(pair) != 2 for pair in self.coupled_joints) or len(set(flat)) != len(flat):
            raise InputError(f"hand {self.name}: coupled joints must be disjoint pairs")
        if any(not self.wrist_joints <= i < n for i in flat):
            raise InputError(f"hand {self.name}: coupled joints must be finger joints")
        if not isinstance(self.point_rules, PointRules):
            raise InputError(f"hand {self.name}: point_rules must be a PointRules")
        if self.grasp_anchor is not None and len(self.grasp_anchor) != 3:
            raise InputError(f"hand {self.name}: grasp_anchor must be 3 numbers")
        if self.dynamics is not None and not isinstance(self.dynamics, HandDynamics):
            raise InputError(f"hand {self.name}: dynamics must be a HandDynamics")
        names = [pair[0] if isinstance(pair, tuple) and len(pair) == 2 else None for pair in self.sampling]
        if None in names or len(set(names)) != len(names):
            raise InputError(f"hand {self.name}: sampling must be distinct (field, value) pairs")

    @property
    def num_joints(self) -> int:
        return len(self.mjcf_joint_names)

    @property
    def pose_dim(self) -> int:
        return 9 + self.num_joints
