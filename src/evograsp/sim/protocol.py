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
    (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0),
)  # fmt: skip
DIRECTION_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")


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
    # --- contact ------------------------------------------------------------------------------
    friction: float = 2.0  # sliding, hand and object
    torsional_friction: float = 0.005
    rolling_friction: float = 0.0001
    condim: int = 4
    max_hull_vertices: int = 64  # per convex piece of the object
    # --- object -------------------------------------------------------------------------------
    density: float = 1000.0  # kg/m³
    fixed_mass: float | None = None  # kg; None: density × volume of the convex pieces
    linear_damping: float = 10.0  # s⁻¹, velocity decay rate of the object
    angular_damping: float = 100.0  # s⁻¹
    # --- hand servos (one position actuator per joint) ----------------------------------------
    kp: float = 5.0  # N·m/rad
    force_limit: float = 3.0  # N·m
    joint_damping: float = 0.1  # N·m·s/rad
    joint_armature: float = 0.001  # kg·m²
    joint_frictionloss: float = 0.001  # N·m, dry friction of each joint
    # --- hand points (penetration metric and squeeze rule) ------------------------------------
    hand_points: int = 2048  # fixed surface points of the canonical hand ...
    hand_points_seed: int = 0  # ... sampled with this seed
    # --- squeeze ------------------------------------------------------------------------------
    squeeze_distance: float = 0.005  # a finger link with a surface point this close to the object squeezes
    squeeze_step: float = 0.5  # rad, one signed gradient step of each such finger joint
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

    def __post_init__(self):
        if not self.version:
            raise InputError("a protocol needs a version string")
        for f in ("timestep", "friction", "density", "kp", "force_limit", "push_duration", "max_displacement"):
            if not getattr(self, f) > 0:
                raise InputError(f"protocol {self.version}: {f} must be positive, got {getattr(self, f)}")
        if self.timestep > 0.01:
            raise InputError(f"protocol {self.version}: timestep {self.timestep} s is too coarse (≤ 0.01 s)")

    @property
    def acceleration(self) -> float:
        """Push acceleration (m/s²): force = acceleration × simulated object mass."""
        if self.push_acceleration is not None:
            return self.push_acceleration
        return self.push_per_volume / self.density

    def steps(self, seconds: float) -> int:
        return max(1, int(round(seconds / self.timestep)))

    def with_(self, **changes) -> "Protocol":
        """A variant (e.g. another timestep for a convergence study); give it a new ``version``."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


#: Protocol v1: the anchors' semantics with MuJoCo-style constants (docs/EVAL.md).
PROTOCOL_V1 = Protocol(version="v1")

#: A stricter test for model selection: a fixed 100 g object pushed at 1 g (9.81 m/s²), the state
#: reset before each direction, and the object must also turn less than 15° per direction.
PROTOCOL_V1_STRICT = Protocol(
    version="v1-strict", fixed_mass=0.1, push_acceleration=9.81, reset_per_direction=True,
    max_rotation=0.2618,
)  # fmt: skip

PROTOCOLS = {p.version: p for p in (PROTOCOL_V1, PROTOCOL_V1_STRICT)}

#: The protocol every command, label and benchmark uses unless told otherwise.
DEFAULT_PROTOCOL = PROTOCOL_V1


def get_protocol(name: str | Protocol | None = None) -> Protocol:
    """A protocol by version string (``None``: :data:`DEFAULT_PROTOCOL`)."""
    if name is None:
        return DEFAULT_PROTOCOL
    if isinstance(name, Protocol):
        return name
    if name not in PROTOCOLS:
        raise InputError(f"unknown protocol '{name}' (use one of {', '.join(PROTOCOLS)})")
    return PROTOCOLS[name]
