"""The MuJoCo scene of one object: the canonical hand on a mocap root plus the object as a free body.

Built once per object (and per worker process); grasps are swapped by resetting ``MjData``, never
by recompiling. This module needs only numpy and mujoco, so worker processes stay light.

* Hand: a hand's simulation MJCF (the canonical ``canonical_hand_xml(visual_meshes=False)`` by default,
  any registered hand's ``HandDescription.xml()``) with its collision geoms; its root (``robot0:forearm``
  for the ShadowHand) is a mocap body put at the grasp pose; one position servo per joint (gain ``kp``,
  velocity gain ``kv``, force limit ±``force_limit`` unless unlimited, target range = joint range; the
  wrist's joints take the wrist servo). The protocol given is the one the hand is judged with
  (``Protocol.for_hand``: its own servo constants where it has them).
* Object: one free body made of the convex pieces (MuJoCo collides the convex hull of each mesh geom,
  so a non-convex object must be decomposed); mass from ``density`` before compiling (or
  ``fixed_mass``); the body frame is aligned with the principal axes of inertia (``alignfree``) so that
  the free joint's diagonal damping gives every axis the same decay rate; a site marks the object
  frame's origin, whose motion is what the test measures.
* Table (protocols with ``tabletop``): a static plane under the object (normal +z of the object frame) at the
  given height, or at the convex pieces' lowest vertex where that is lower (the pieces may reach a fraction of a
  millimetre below the mesh: the object then starts resting on the plane, not sunk into it); gravity along −z;
  the hand root a free body welded to the mocap target (a mocap body moves without a velocity, so friction
  would not carry an object it lifts), its weight carried as an arm carries it (gravity compensation).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

from evograsp.sim.protocol import Protocol

HAND_ROOT = "robot0:forearm"  # the ShadowHand's root (another hand names its own)
MOUNT_BODY = "hand_mount"  # the frame a mounted hand's root is fixed to (protocol ``root_mount``)
OBJECT_BODY = "object"
OBJECT_ORIGIN_SITE = "object_origin"
#: the first joints in the ShadowHand's order are the wrist's (WRJ2, WRJ1)
WRIST_JOINTS = 2


@dataclass
class Scene:
    """A compiled scene and the indices the shake test needs."""

    model: mujoco.MjModel
    data: mujoco.MjData
    protocol: Protocol
    hand_qadr: np.ndarray  # (J,) qpos addresses of the hand joints, in pose order
    obj_qadr: int  # qpos address of the object's free joint (7 numbers)
    obj_dofadr: int  # its qvel address (6 numbers)
    obj_body: int
    origin_site: int
    hand_bodies: np.ndarray  # (nbody,) True for bodies of the hand
    mass: float
    volume: float
    joint_lower: np.ndarray  # (J,)
    joint_upper: np.ndarray  # (J,)
    #: (nu, J) servo targets from joint angles (ctrl = ctrl_map @ q): the identity unless joints are coupled
    ctrl_map: np.ndarray | None = None
    table: float | None = None  # m, the plane's height in the object frame (None: no table)
    root_qadr: int | None = None  # qpos address of the welded hand root's free joint (tabletop), else None
    #: m, root frame: where a welded hand is mounted (its free body and weld's frame); None: at the root
    mount: np.ndarray | None = None

    def mount_pose(self, pos: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pose of the body the mocap target holds for a hand root at (pos, quat): the root's own, or
        its mount's (the mount point of the root frame, same orientation)."""
        return pos + self._mount_offset(quat), quat

    def root_pose(self, pos: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The inverse of :meth:`mount_pose`: the hand root's pose for a mocap target at (pos, quat)."""
        return pos - self._mount_offset(quat), quat

    def _mount_offset(self, quat: np.ndarray) -> np.ndarray:
        """The mount point in the world frame, relative to the root, for a root turned by ``quat``."""
        out = np.zeros(3)
        if self.mount is not None:
            mujoco.mju_rotVecQuat(out, self.mount, np.asarray(quat, dtype=np.float64))
        return out


def _options(spec: mujoco.MjSpec, p: Protocol) -> None:
    o = spec.option
    o.timestep = p.timestep
    o.gravity = [0.0, 0.0, -p.gravity if p.tabletop else 0.0]
    # joint and free-body damping are implicit in Euler; implicitfast adds the actuators' velocity terms
    o.integrator = {"euler": mujoco.mjtIntegrator.mjINT_EULER, "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}[
        p.integrator
    ]
    o.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if p.cone_elliptic else mujoco.mjtCone.mjCONE_PYRAMIDAL
    o.impratio = p.impratio
    o.noslip_iterations = p.noslip_iterations
    o.iterations = p.solver_iterations
    o.tolerance = p.solver_tolerance
    o.solver = mujoco.mjtSolver.mjSOL_NEWTON
    o.ccd_tolerance = p.ccd_tolerance


def build_scene(
    hand_xml: str,
    joint_names: tuple[str, ...],
    parts: list[tuple[np.ndarray, np.ndarray]],
    protocol: Protocol,
    root_body: str = HAND_ROOT,
    wrist_joints: int = WRIST_JOINTS,
    arm_bodies: tuple[str, ...] = (),
    coupled_joints: tuple[tuple[int, int], ...] = (),
    table: float | None = None,
) -> Scene:
    """Compile the scene. ``parts``: convex pieces (V (n, 3) metres, F (m, 3)) in the object frame;
    ``joint_names``: the MJCF joints in pose order; ``root_body``: the hand's mocap root; the first
    ``wrist_joints`` joints take the protocol's wrist servo; ``arm_bodies`` leave contact when the protocol
    says so; ``coupled_joints`` (pairs of pose indices) share one servo on their sum when it says so; ``table``:
    the table's height (m, object frame), which a tabletop protocol needs and any other refuses."""
    p = protocol
    if p.tabletop != (table is not None):
        raise ValueError(f"protocol {p.version} {'needs' if p.tabletop else 'has no'} table height")
    hand_root = root_body
    mount = None
    if (p.tabletop or p.welded_root) and any(p.root_mount):
        mount = np.asarray(p.root_mount, dtype=np.float64)
        hand_xml, root_body = _mounted(hand_xml, root_body, mount), MOUNT_BODY
    spec = mujoco.MjSpec.from_string(hand_xml)
    _options(spec, p)
    spec.compiler.alignfree = True
    friction = [p.friction, p.torsional_friction, p.rolling_friction]

    arm = set(arm_bodies) if not p.arm_collisions else set()
    for g in spec.geoms:
        if g.contype or g.conaffinity:  # collision geoms of the hand (visual ones are inert)
            if g.parent.name in arm:
                g.contype = g.conaffinity = 0
                continue
            g.friction = friction
            g.condim = p.condim
            if p.hand_solref is not None:
                g.solref = list(p.hand_solref)
            if p.hand_solimp is not None:
                g.solimp = list(p.hand_solimp) + [0.5, 2.0]
    pairs = coupled_joints if p.couple_joints else ()
    paired = {i: pair for pair in pairs for i in pair}
    n = len(joint_names)
    rows = []
    for k, name in enumerate(joint_names):
        wrist = k < wrist_joints
        j = spec.joint(name)
        j.damping = [p.joint_damping, 0.0, 0.0]  # MuJoCo 4: linear, quadratic, cubic coefficients
        j.armature = p.joint_armature
        j.frictionloss = p.joint_frictionloss
        if wrist and p.rigid_wrist:
            e = spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1=name)
            e.data = [0.0] * len(e.data)  # polycoef: the joint held at 0
            continue
        if k in paired and paired[k][0] != k:
            continue  # the pair's servo is added with its first joint
        kp = p.wrist_kp if wrist and p.wrist_kp is not None else p.kp
        limit = p.wrist_force_limit if wrist and p.wrist_force_limit is not None else p.force_limit
        row = np.zeros(n)
        if k in paired:
            a_, b_ = paired[k]
            t = spec.add_tendon(name=f"couple:{name}")
            t.wrap_joint(joint_names[a_], 1.0)
            t.wrap_joint(joint_names[b_], 1.0)
            a = spec.add_actuator(name=f"servo:{name}", target=t.name, trntype=mujoco.mjtTrn.mjTRN_TENDON)
            row[[a_, b_]] = 1.0
            lo = spec.joint(joint_names[a_]).range[0] + spec.joint(joint_names[b_]).range[0]
            hi = spec.joint(joint_names[a_]).range[1] + spec.joint(joint_names[b_]).range[1]
        else:
            a = spec.add_actuator(name=f"servo:{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            row[k] = 1.0
            lo, hi = j.range
        rows.append(row)
        if p.kv > 0:
            a.set_to_position(kp=kp, kv=p.kv)
        else:
            a.set_to_position(kp=kp)
        if p.servo_ctrl_limited:
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            a.ctrlrange = [lo, hi]
        else:
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if p.servo_force_limited or (wrist and p.wrist_force_limit is not None):
            a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            a.forcerange = [-limit, limit]
        else:
            a.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE

    body = spec.worldbody.add_body(name=OBJECT_BODY)
    body.add_freejoint(name="object_free")
    body.add_site(name=OBJECT_ORIGIN_SITE, pos=[0.0, 0.0, 0.0], size=[0.002, 0, 0])
    for i, (v, f) in enumerate(parts):
        mesh = spec.add_mesh(name=f"object_part{i}")
        mesh.uservert = np.asarray(v, dtype=np.float64).ravel().tolist()
        mesh.userface = np.asarray(f, dtype=np.int32).ravel().tolist()
        if p.max_hull_vertices > 0:
            mesh.maxhullvert = p.max_hull_vertices
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
        g = body.add_geom(name=f"object_part{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh.name)
        g.density = p.density
        g.friction = friction
        g.condim = p.condim
        g.contype, g.conaffinity = 1, 1

    root_free = None
    if p.tabletop:
        lowest = min(float(np.asarray(v)[:, 2].min()) for v, _ in parts)
        table = min(float(table), lowest)
        plane = spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0.0, 0.0, table])
        plane.size = [0.0, 0.0, 0.01]  # infinite
        plane.friction, plane.condim = friction, p.condim
        plane.contype, plane.conaffinity = 1, 1  # the hand's geoms (contype 1) and the object's both touch it
    if p.tabletop or p.welded_root:
        root = spec.body(root_body)
        root.mocap = False
        root_free = root.add_freejoint(name="hand_root_free")
        spec.worldbody.add_body(name="hand_target", mocap=True)
        weld = spec.add_equality(
            type=mujoco.mjtEq.mjEQ_WELD, name1="hand_target", name2=root_body, objtype=mujoco.mjtObj.mjOBJ_BODY
        )
        # anchor, relative pose (none: the root sits on its target), torque scale
        weld.data = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        weld.solref = [p.root_weld_timeconst, 1.0]
    if p.tabletop:
        for b in spec.bodies:
            b.gravcomp = 1.0  # before compiling: MuJoCo compensates gravity only if some body asks for it

    model = spec.compile()
    obj = model.body(OBJECT_BODY).id
    mass = float(model.body_mass[obj])
    volume = mass / p.density
    if p.fixed_mass is not None:
        model.body_inertia[obj] *= p.fixed_mass / mass
        model.body_mass[obj] = p.fixed_mass
        mass = p.fixed_mass
    jnt = model.body_jntadr[obj]
    dof = model.jnt_dofadr[jnt]
    # Damping force −b·v on the principal axes: b = rate × mass (linear), rate × inertia (angular).
    model.dof_damping[dof : dof + 3] = p.linear_damping * mass
    model.dof_damping[dof + 3 : dof + 6] = p.angular_damping * model.body_inertia[obj]
    model.dof_armature[dof : dof + 6] = 0.0

    hand_root = model.body(hand_root).id
    hand_bodies = np.zeros(model.nbody, dtype=bool)
    for b in range(model.nbody):
        r = b
        while r not in (0, hand_root):
            r = model.body_parentid[r]
        hand_bodies[b] = r == hand_root
    if p.tabletop:
        model.body_gravcomp[~hand_bodies] = 0.0  # the arm carries the hand; the object has its weight
    jids = [model.joint(n).id for n in joint_names]
    return Scene(
        model=model,
        data=mujoco.MjData(model),
        protocol=p,
        hand_qadr=np.asarray(model.jnt_qposadr[jids]),
        obj_qadr=int(model.jnt_qposadr[jnt]),
        obj_dofadr=int(dof),
        obj_body=obj,
        origin_site=model.site(OBJECT_ORIGIN_SITE).id,
        hand_bodies=hand_bodies,
        mass=mass,
        volume=volume,
        joint_lower=model.jnt_range[jids, 0].copy(),
        joint_upper=model.jnt_range[jids, 1].copy(),
        ctrl_map=np.stack(rows) if rows else np.zeros((0, n)),
        table=table,
        root_qadr=int(model.jnt_qposadr[model.joint(root_free.name).id]) if root_free is not None else None,
        mount=mount,
    )


def _mounted(hand_xml: str, root_body: str, point: np.ndarray) -> str:
    """The hand MJCF with its root fixed to a new top-level body (:data:`MOUNT_BODY`, a mocap body at the
    origin like the root it replaces) at ``point`` of the root frame: the body a welded root's free joint and
    weld then hold, as a hand mounted there is held."""
    tree = ET.fromstring(hand_xml)
    world = tree.find("worldbody")
    root = world.find(f"./body[@name='{root_body}']") if world is not None else None
    if root is None:
        raise ValueError(f"the hand MJCF has no top-level body '{root_body}' to mount")
    world.remove(root)
    root.attrib.pop("mocap", None)
    root.set("pos", " ".join(repr(float(-x)) for x in point))
    frame = ET.SubElement(world, "body", name=MOUNT_BODY, mocap="true")
    frame.append(root)
    return ET.tostring(tree, encoding="unicode")
