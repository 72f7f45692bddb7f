"""The shake-test protocol: every constant of the simulated grasp test, frozen and versioned.

The semantics follow the anchors' IsaacGym test (SceneDiffuser → DexGrasp Anything → EvolvingGrasp);
the constants are MuJoCo's, chosen and measured as documented in ``docs/EVAL.md`` (each field there has
the anchor's value beside it). A result is only comparable with another of the same ``version``:
changing any value here means a new version string.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from evograsp.errors import InputError

#: Push directions in the anchor's order: +x, −x, +y, −y, +z, −z (object frame).
DIRECTIONS: tuple[tuple[float, float, float], ...] = (
    (1.0, 0.0, 0.0),
    (-1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (0.0, -1.0, 0.0),
    (0.0, 0.0, 1.0),
    (0.0, 0.0, -1.0),
)
DIRECTION_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")
EXECUTIONS = ("place", "approach", "staged")
#: "own": each hand's own collision model (``HandDescription.xml``); "benchmark": the collision shapes of the
#: hand file DexGraspBench simulates, on the same kinematics (``HandDescription.benchmark_xml``, where it has one)
HAND_GEOMETRIES = ("own", "benchmark")
INTEGRATORS = ("euler", "implicitfast")


#: each field of a hand's own dynamics (:class:`~evograsp.hand.description.HandDynamics`) → the protocol field
#: it replaces (:meth:`Protocol.for_hand`)
HAND_DYNAMICS_FIELDS = {
    "kp": "kp",
    "kv": "kv",
    "force_limited": "servo_force_limited",
    "force_limit": "force_limit",
    "ctrl_limited": "servo_ctrl_limited",
    "joint_damping": "joint_damping",
    "joint_armature": "joint_armature",
    "joint_frictionloss": "joint_frictionloss",
    "welded_root": "welded_root",
    "root_weld_timeconst": "root_weld_timeconst",
    "root_mount": "root_mount",
}


@dataclass(frozen=True)
class Protocol:
    """One version of the shake test (SI units: m, s, kg, rad, N, N·m)."""

    version: str
    # --- simulation ---------------------------------------------------------------------------
    timestep: float = 0.002
    solver_iterations: int = 50
    solver_tolerance: float = 1e-8
    cone_elliptic: bool = True
    impratio: float = 100.0
    noslip_iterations: int = 0
    ccd_tolerance: float = 1e-6  # m, convex collision (GJK/EPA) tolerance
    #: "euler" (joint and free-body damping implicit) or "implicitfast" (also the actuators' velocity terms)
    integrator: str = "euler"
    # --- contact ------------------------------------------------------------------------------
    friction: float = 2.0  # sliding, hand and object
    torsional_friction: float = 0.005
    rolling_friction: float = 0.0001
    condim: int = 4
    max_hull_vertices: int = 64  # per convex piece of the object (-1: the whole hull)
    #: the hand's contact softness (MuJoCo solref, solimp); None: MuJoCo's defaults. A contact mixes both geoms'
    hand_solref: tuple[float, float] | None = None
    hand_solimp: tuple[float, float, float] | None = None
    #: False: the bodies the hand's description calls its arm (the ShadowHand's forearm and wrist) touch nothing
    arm_collisions: bool = True
    #: which collision shapes the hand touches with (:data:`HAND_GEOMETRIES`)
    hand_geometry: str = "own"
    # --- object -------------------------------------------------------------------------------
    density: float = 1000.0  # kg/m³
    fixed_mass: float | None = None  # kg; None: density × volume of the convex pieces
    linear_damping: float = 10.0  # s⁻¹, velocity decay rate of the object
    angular_damping: float = 100.0  # s⁻¹
    # --- hand servos (one position actuator per joint) ----------------------------------------
    kp: float = 5.0  # N·m/rad
    kv: float = 0.0  # N·m·s/rad, the servo's velocity gain (0: none)
    force_limit: float = 3.0  # N·m
    servo_force_limited: bool = True  # False: the servos' force is unlimited (force_limit unused)
    #: the two wrist joints' servo (None: as the fingers'): a wrist driven by an arm holds far more
    #: than a finger joint, and a weak one lets the fingers' reaction turn the whole hand away
    wrist_kp: float | None = None  # N·m/rad
    wrist_force_limit: float | None = None  # N·m
    #: False: a servo's target may lie past its joint's range (the joint's limit then stops the joint)
    servo_ctrl_limited: bool = True
    #: drive each pair of the description's coupled joints (the ShadowHand's two distal joints of a finger)
    #: with one servo on their sum, as the real hand's tendon does
    couple_joints: bool = False
    #: hold the wrist joints at 0 by equality constraints, the poses re-expressed so that the palm is where
    #: it was (a wrist mounted on an arm is not a compliant finger joint)
    rigid_wrist: bool = False
    joint_damping: float = 0.1  # N·m·s/rad
    joint_armature: float = 0.001  # kg·m²
    joint_frictionloss: float = 0.001  # N·m, dry friction of each joint
    #: True: a hand whose description brings its own servo and joint constants (``HandDescription.dynamics``:
    #: its benchmark's gains) is simulated with those instead of the servo and joint fields above
    #: (:meth:`for_hand`); a hand without them takes these
    hand_dynamics: bool = False
    # --- hand points (penetration metric and squeeze rule) ------------------------------------
    hand_points: int = 2048  # fixed surface points of the canonical hand ...
    hand_points_seed: int = 0  # ... sampled with this seed
    # --- execution (v2): pre-grasp → approach → close, before the squeeze ------------------------
    #: "place": the hand is put at the grasp (v1). "approach": it starts at a pre-grasp, backed off
    #: ``pregrasp_distance`` against the palm normal with its flexion joints opened, moves in over
    #: ``approach_time``, then closes its fingers to the grasp's angles over ``close_time``.
    execution: str = "place"
    pregrasp_distance: float = 0.05  # m
    pregrasp_open: float = 1.0  # share of each flexion joint's angle opened at the pre-grasp ...
    pregrasp_open_max: float | None = None  # ... but at most this many rad (None: no cap)
    #: m; a pre-grasp whose hand is deeper than this inside the object cannot be reached from outside:
    #: the grasp fails (a hand cannot begin inside the object). None: not tested
    max_pregrasp_penetration: float | None = None
    approach_time: float = 0.2  # s
    close_time: float = 0.3  # s
    #: while the fingers close, the object is held where the approach left it (as on a support),
    #: then released for the squeeze: a finger that arrives first does not push it away
    support_while_closing: bool = False
    #: the squeeze starts from the angles the fingers reached (a finger the surface stopped short of
    #: its grasp angle presses with the squeeze torque only, not with kp × the shortfall)
    squeeze_from_reached: bool = False
    # --- execution "staged": pre-grasp → grasp → squeeze, three full hand poses ---------------------
    #: s per stage; each stage moves root and servo targets linearly in ``stage_substeps`` equal jumps
    stage_time: float = 0.4
    stage_substeps: int = 10
    #: m; a grasp whose pre-grasp hand overlaps the object deeper than this (MuJoCo contact depth on the
    #: convex pieces) fails before it starts. None: not tested
    max_pregrasp_contact_depth: float | None = None
    #: m; the same bound on the hand's overlap with itself at the pre-grasp (MuJoCo's deepest contact between
    #: two of its geoms; a hand model without self-collisions never meets it). None: not tested
    max_pregrasp_self_depth: float | None = None
    # --- squeeze ------------------------------------------------------------------------------
    squeeze_distance: float = 0.005  # a finger link with a surface point this close to the object squeezes
    squeeze_step: float = 0.5  # rad, one signed gradient step of each such finger joint
    #: N·m; when set, the squeeze offsets each squeezing joint's servo target by squeeze_torque / kp
    #: (a blocked finger presses with this torque) instead of squeeze_step.
    squeeze_torque: float | None = None
    squeeze_ramp: float = 1.0  # s, linear ramp of the servo targets from the grasp to the squeeze
    squeeze_hold: float = 0.5  # s, then held before the first push
    max_squeeze_drift: float | None = 0.02  # m; an object the squeeze moved this far is not held: all fail
    # --- push ---------------------------------------------------------------------------------
    push_per_volume: float = 500.0  # N/m³ × object volume; with 1000 kg/m³ an acceleration of 0.5 m/s²
    push_acceleration: float | None = None  # m/s², overrides push_per_volume (strict mode)
    push_duration: float = 0.8333  # s per direction
    reset_per_direction: bool = False  # restore the post-squeeze state before each direction
    max_displacement: float = 0.02  # m, object origin motion during one direction
    max_rotation: float | None = None  # rad, object rotation during one direction (None: not tested)
    #: s; when set, a push is watched at this interval and fails as soon as the object has moved (or
    #: turned) past the limit: the verdict is on the largest motion, not only the final one.
    push_check_interval: float | None = None
    #: True: a push's motion is measured from where the object stood before the execution began (so what
    #: the execution moved it counts), False: from where the push began
    motion_from_start: bool = False
    # --- admissibility (v2) -------------------------------------------------------------------
    #: m; a grasp whose hand, as generated, sinks deeper than this into the object is not a grasp a
    #: hand can take: it fails whatever the simulation says (None: not tested).
    max_penetration: float | None = None
    #: m; the same bound on MuJoCo's deepest hand-object contact with the hand placed at the grasp
    #: (DexGraspBench's penetration measure; execution "staged"). None: not tested
    max_contact_depth: float | None = None
    # --- tabletop (execution "staged" on a table; docs/EVAL.md, "Tabletop") ---------------------------
    #: True: the object rests on a table (a static plane under it, normal +z of the object frame, its height
    #: given per object), gravity pulls along −z, the hand root follows its waypoints welded to an arm's target,
    #: and after the squeeze the hand lifts ``lift_distance`` along +z instead of the pushes: the grasp holds if
    #: the object then lies within ``max_displacement`` / ``max_rotation`` of where the grasp held it in the hand
    tabletop: bool = False
    gravity: float = 9.81  # m/s², tabletop only (the free-floating tests have no weight but their pushes)
    lift_distance: float = 0.10  # m
    lift_time: float = 1.0  # s, in ``lift_substeps`` equal jumps
    #: the lift's target moves in this many equal jumps (125: every 8 ms, two 4 ms steps, smooth against the
    #: servos' and the weld's response; the staged execution's 10 jumps jerk the object and let go grasps that a
    #: robot's smooth lift keeps: bench/replay.py's continuous lift agreed with 0.84 of the 10-jump verdicts)
    lift_substeps: int = 125
    lift_hold: float = 0.5  # s, held up before the verdict
    #: m; a grasp whose hand (its surface points, forearm included) goes deeper than this under the table at
    #: the pre-grasp, the grasp or the squeeze fails whatever the simulation says (a robot's hand cannot).
    #: None: not tested
    max_table_penetration: float | None = None
    #: True: the hand root is a free body welded to its mocap target (a mount that gives a little under load, as
    #: DexGraspBench's), not the mocap body itself; a tabletop test always welds it
    welded_root: bool = False
    #: how stiffly the welded hand root follows its target (MuJoCo weld solref time constant, s)
    root_weld_timeconst: float = 0.01
    #: m, root frame: where the welded hand is mounted (the free body the weld holds is a frame at this point,
    #: the hand's root fixed to it); the origin: the root itself
    root_mount: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if not self.version:
            raise InputError("a protocol needs a version string")
        for f in ("timestep", "friction", "density", "kp", "force_limit", "push_duration", "max_displacement"):
            if not getattr(self, f) > 0:
                raise InputError(f"protocol {self.version}: {f} must be positive, got {getattr(self, f)}")
        if self.timestep > 0.01:
            raise InputError(f"protocol {self.version}: timestep {self.timestep} s is too coarse (≤ 0.01 s)")
        if self.execution not in EXECUTIONS:
            raise InputError(f"protocol {self.version}: execution must be one of {', '.join(EXECUTIONS)}")
        if not self.kv >= 0:
            raise InputError(f"protocol {self.version}: kv must be non-negative, got {self.kv}")
        if self.hand_geometry not in HAND_GEOMETRIES:
            raise InputError(f"protocol {self.version}: hand_geometry must be one of {', '.join(HAND_GEOMETRIES)}")
        if self.integrator not in INTEGRATORS:
            raise InputError(f"protocol {self.version}: integrator must be one of {', '.join(INTEGRATORS)}")
        if not self.stage_time > 0 or self.stage_substeps < 1:
            raise InputError(f"protocol {self.version}: stage_time must be positive and stage_substeps ≥ 1")
        if self.tabletop:
            if self.execution != "staged":
                raise InputError(f"protocol {self.version}: a tabletop test executes 'staged', not '{self.execution}'")
            for f in ("gravity", "lift_distance", "lift_time", "lift_hold", "root_weld_timeconst"):
                if not getattr(self, f) > 0:
                    raise InputError(f"protocol {self.version}: {f} must be positive, got {getattr(self, f)}")
            if self.lift_substeps < 1:
                raise InputError(f"protocol {self.version}: lift_substeps must be at least 1, got {self.lift_substeps}")
        for f in (
            "squeeze_torque",
            "push_check_interval",
            "max_penetration",
            "max_squeeze_drift",
            "max_pregrasp_penetration",
            "max_pregrasp_contact_depth",
            "max_pregrasp_self_depth",
            "max_contact_depth",
            "max_table_penetration",
        ):
            v = getattr(self, f)
            if v is not None and not v > 0:
                raise InputError(f"protocol {self.version}: {f} must be positive or None, got {v}")

    @property
    def squeeze_offset(self) -> float:
        """rad: how far past the grasp each squeezing joint's servo target is set."""
        return self.squeeze_step if self.squeeze_torque is None else self.squeeze_torque / self.kp

    @property
    def acceleration(self) -> float:
        """Push acceleration (m/s²): force = acceleration × simulated object mass."""
        if self.push_acceleration is not None:
            return self.push_acceleration
        return self.push_per_volume / self.density

    def steps(self, seconds: float) -> int:
        return max(1, round(seconds / self.timestep))

    def for_hand(self, desc) -> Protocol:
        """The protocol a hand is judged with: with ``hand_dynamics``, the servo and joint constants its
        description sets (``desc.dynamics``, a :class:`~evograsp.hand.description.HandDynamics`) replace this
        protocol's; otherwise, or for a hand that sets none, this protocol itself. The version stays: a
        result compares with another of the same version and the same hand."""
        dyn = getattr(desc, "dynamics", None)
        if not self.hand_dynamics or dyn is None:
            return self
        changes = {}
        for name, field in HAND_DYNAMICS_FIELDS.items():
            v = getattr(dyn, name)
            if v is not None:
                v = tuple(float(x) for x in v) if isinstance(v, tuple) else v
                if v != getattr(self, field):
                    changes[field] = v
        return dataclasses.replace(self, **changes) if changes else self

    def with_(self, **changes) -> Protocol:
        """A variant (e.g. another timestep for a convergence study); give it a new ``version``."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


#: Protocol v1: the anchors' semantics with MuJoCo-style constants (docs/EVAL.md).
PROTOCOL_V1 = Protocol(version="v1")

#: A stricter test for model selection: a fixed 100 g object pushed at 1 g (9.81 m/s²), the state
#: reset before each direction, and the object must also turn less than 15° per direction.
PROTOCOL_V1_STRICT = Protocol(
    version="v1-strict",
    fixed_mass=0.1,
    push_acceleration=9.81,
    reset_per_direction=True,
    max_rotation=0.2618,
)

#: Protocol v2: executed like a robot (pre-grasp → approach → close → a bounded squeeze), held
#: against the object's weight in each direction from the same settled grasp, and admissible only
#: below a penetration depth as generated (docs/EVAL.md, "Protocol v2").
PROTOCOL_V2 = Protocol(
    version="v2",
    execution="approach",
    pregrasp_distance=0.05,
    pregrasp_open=1.0,
    approach_time=0.2,
    close_time=0.6,
    support_while_closing=True,
    squeeze_from_reached=True,
    kp=20.0,
    force_limit=1.5,
    wrist_kp=50.0,
    wrist_force_limit=10.0,
    squeeze_torque=1.0,
    squeeze_ramp=0.2,
    squeeze_hold=0.2,
    max_squeeze_drift=0.02,
    fixed_mass=0.1,
    push_acceleration=9.81,
    reset_per_direction=True,
    push_duration=0.3,
    push_check_interval=0.02,
    max_rotation=0.2618,
    max_penetration=0.005,
    max_pregrasp_penetration=0.002,
)

#: DexGraspBench's force-closure test (github JYChen18/DexGraspBench, ``task=eval``, ``setting=fc``) rebuilt on
#: our simulator and hand; every constant's source file is in docs/EVAL.md ("Protocol dexgraspbench").
PROTOCOL_DEXGRASPBENCH = Protocol(
    version="dexgraspbench",
    timestep=0.004,  # src/util/hand_util.py MjHO.__init__
    integrator="implicitfast",
    solver_iterations=100,  # MuJoCo's defaults (not set there)
    solver_tolerance=1e-8,
    impratio=10.0,  # hand_util.py _set_friction
    noslip_iterations=2,
    friction=0.6,  # config/task/eval.yaml miu_coef
    torsional_friction=0.02,
    rolling_friction=0.0001,  # MuJoCo's default (only the first two are set)
    condim=4,
    max_hull_vertices=-1,
    hand_solref=(0.005, 1.0),  # hand_util.py _add_hand
    hand_solimp=(0.5, 0.99, 0.0001),
    arm_collisions=False,  # assets/hand/README.md: forearm and wrist removed
    hand_geometry="benchmark",  # assets/hand/<hand>/right_hand.xml's collision shapes (the ShadowHand's: Menagerie's)
    fixed_mass=0.1,  # eval.yaml obj_mass
    linear_damping=0.0,
    angular_damping=0.0,
    kp=5.0,  # assets/hand/shadow/right_hand.xml, class right_hand
    force_limit=3.0,
    joint_damping=0.05,
    joint_armature=0.0002,
    joint_frictionloss=0.01,
    servo_ctrl_limited=False,
    couple_joints=True,  # its tendons rh_FFJ0 … rh_LFJ0
    rigid_wrist=True,
    execution="staged",  # src/task/eval_func/fc_mocap.py
    stage_time=0.4,  # hand_util.py control_hand_with_interp: 10 jumps × 10 steps × 4 ms
    stage_substeps=10,
    max_pregrasp_contact_depth=0.01,  # eval.yaml simulation_metrics.max_pene
    max_pregrasp_self_depth=0.01,  # base.py _eval_simulate_under_extforce: the same bound on hand-hand contacts
    hand_dynamics=True,  # each hand with its own file's gains (assets/hand/<hand>/right_hand.xml)
    # the waypoints of a grasp that brings none of its own: evograsp's rule, chosen on DexGraspBench's own
    # example objects (docs/EVAL.md, "Protocol dexgraspbench")
    pregrasp_distance=0.005,
    pregrasp_open=1.0,
    pregrasp_open_max=0.02,
    squeeze_torque=0.5,
    max_squeeze_drift=None,
    push_acceleration=10.0,  # fc_mocap.py: 10 × obj_mass along ±x, ±y, ±z
    push_duration=2.0,  # fc_mocap.py: 10 × 50 steps
    push_check_interval=0.2,
    reset_per_direction=True,  # each direction re-executes the grasp from the pre-grasp
    motion_from_start=True,  # base.py: compared with the object's pose before the execution
    max_displacement=0.05,  # eval.yaml trans_thre
    max_rotation=0.2617994,  # eval.yaml angle_thre, 15°
)

#: Protocol v3: the field's test (DexGraspBench's, as ``dexgraspbench`` above: 100 g, friction 0.6, 1 N pushes
#: for 2 s along ±x, ±y, ±z, 5 cm / 15° from where the object stood, a pre-grasp that must start outside)
#: and v2's admissibility: a grasp whose hand, as generated, is more than 5 mm inside the object fails,
#: so that depth never buys a label (docs/EVAL.md, "Protocol v3").
PROTOCOL_V3 = dataclasses.replace(PROTOCOL_DEXGRASPBENCH, version="v3", max_penetration=0.005, hand_geometry="own")

#: Protocol v3 on a table (DexGraspBench's tabletop idea: the object on a floor, lift the hand, the object must
#: follow): v3's execution and thresholds, the object resting on a plane under its weight, then a 10 cm lift
#: instead of the six pushes; a hand under the table (> 1 mm) fails (docs/EVAL.md, "Tabletop").
PROTOCOL_V3_TABLE = dataclasses.replace(PROTOCOL_V3, version="v3-table", tabletop=True, max_table_penetration=0.001)

PROTOCOLS = {
    p.version: p
    for p in (PROTOCOL_V1, PROTOCOL_V1_STRICT, PROTOCOL_V2, PROTOCOL_DEXGRASPBENCH, PROTOCOL_V3, PROTOCOL_V3_TABLE)
}

#: The protocol every command, label and benchmark uses unless told otherwise.
DEFAULT_PROTOCOL = PROTOCOL_V3


def get_protocol(name: str | Protocol | None = None) -> Protocol:
    """A protocol by version string (``None``: :data:`DEFAULT_PROTOCOL`)."""
    if name is None:
        return DEFAULT_PROTOCOL
    if isinstance(name, Protocol):
        return name
    if name not in PROTOCOLS:
        raise InputError(f"unknown protocol '{name}' (use one of {', '.join(PROTOCOLS)})")
    return PROTOCOLS[name]


def tabletop_protocol(protocol: str | Protocol | None = None) -> Protocol:
    """The tabletop test of a staged protocol: ``v3`` → ``v3-table``; another staged one gets ``<version>-table``
    with v3-table's tabletop settings; a tabletop protocol is its own."""
    p = get_protocol(protocol)
    if p.tabletop:
        return p
    if p.execution != "staged":
        raise InputError(f"a table needs a staged protocol (v3, dexgraspbench), not {p.version} ('{p.execution}')")
    named = PROTOCOLS.get(f"{p.version}-table")
    if named is not None:
        return named
    t = PROTOCOL_V3_TABLE
    return p.with_(version=f"{p.version}-table", tabletop=True, max_table_penetration=t.max_table_penetration)


def protocol_variant(spec: str | None) -> Protocol:
    """A protocol by name, or a variant of one: ``"v2"``, ``"dexgraspbench:squeeze_torque=1.0,pregrasp_distance=0.02"``
    (each value parsed as the field's type, ``None`` for none). A variant's version is the spec itself;
    ``None``: the default protocol."""
    if spec is None:
        return get_protocol(None)
    name, _, assigns = spec.partition(":")
    base = get_protocol(name)
    if not assigns:
        return base
    changes = {}
    for assign in assigns.split(","):
        field, _, value = assign.partition("=")
        if field not in {f.name for f in dataclasses.fields(Protocol)} or field == "version":
            raise InputError(f"protocol variant '{spec}': no setting '{field}'")
        cur = getattr(base, field)
        try:
            if value == "None":
                changes[field] = None
            elif isinstance(cur, bool):
                changes[field] = value.lower() in ("1", "true", "yes")
            elif isinstance(cur, tuple):
                changes[field] = tuple(float(v) for v in value.split("/"))
            else:
                changes[field] = type(cur)(value) if cur is not None else float(value)
        except ValueError:
            raise InputError(f"protocol variant '{spec}': '{value}' is not a value of {field}") from None
    return base.with_(version=f"{name}[{assigns}]", **changes)
