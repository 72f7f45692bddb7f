"""One grasp through the shake test on a compiled :class:`~evograsp.sim.scene.Scene`.

Sequence (all in the object frame, gravity off, hand root fixed):

1. reset the data; object at rest. ``execution="place"`` (v1): hand joints and servo targets at the
   grasp. ``execution="approach"`` (v2): the hand starts at its pre-grasp (root backed off, flexion
   joints opened), its mocap root moves in a straight line to the grasp over ``approach_time``, then
   the servo targets ramp to the grasp's angles over ``close_time``; a hand that would have to start
   inside the object instead meets its surface and shoves it (the *approach drift*);
2. squeeze: the servo targets ramp linearly to the squeeze targets over ``squeeze_ramp`` seconds and
   are held ``squeeze_hold`` seconds; the object's motion meanwhile is the *squeeze drift*;
3. push: a force of ``acceleration × mass`` at the object's centre of mass along +x, −x, +y, −y, +z,
   −z in turn, ``push_duration`` each, with no reset between directions (unless
   ``reset_per_direction``); a direction passes if the object's origin moved less than
   ``max_displacement`` during it (and, when set, turned less than ``max_rotation``); with
   ``push_check_interval`` the largest motion over the push counts, and a push stops at the first
   check past a limit.

If the execution (approach, close and squeeze together) moved the object ``max_squeeze_drift`` or more,
the grasp did not hold the object
where it put it (the squeeze dragged or shoved it into some other hold): every direction fails and
the pushes are skipped.
Tabletop (``protocol.tabletop``, execution "staged" only): the object starts resting on the table under its
weight; after the squeeze the hand lifts ``lift_distance`` straight up (+z) in ``lift_substeps`` jumps over
``lift_time``, holds ``lift_hold``, and the grasp holds if the object then lies within ``max_displacement`` and
``max_rotation`` of its pose in the hand at the grasp (the object at the frame's origin seen from the grasp's
root): what the execution moved it and what the lift let slip both count. The lift replaces the pushes; its
verdict fills all six directions' columns.

A simulation that MuJoCo flags as unstable (it resets the data by itself) fails every direction.
Everything is a pure function of the inputs and the model: the result of a grasp does not depend on
the grasps simulated before it.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from evograsp.sim.protocol import DIRECTIONS
from evograsp.sim.scene import Scene

_UNSTABLE = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass
class ShakeBatch:
    """Raw per-grasp outcomes for K grasps."""

    displacement: np.ndarray  # (K, 6) m
    rotation: np.ndarray  # (K, 6) rad
    passed: np.ndarray  # (K, 6) bool
    squeeze_drift: np.ndarray  # (K,) m, object motion during the squeeze (and hold)
    approach_drift: np.ndarray  # (K,) m, during the approach and close (0 when the hand is placed)
    contacts: np.ndarray  # (K,) int, hand links touching the object after the squeeze
    held: np.ndarray  # (K,) bool, the squeeze moved the object less than max_squeeze_drift
    unstable: np.ndarray  # (K,) bool
    #: (K,) m, MuJoCo's deepest hand-object contact with the hand placed at the pre-grasp / the grasp
    #: (execution "staged"; NaN otherwise)
    pregrasp_depth: np.ndarray
    grasp_depth: np.ndarray
    blocked: np.ndarray  # (K,) bool, the pre-grasp overlapped the object (or the hand itself) past the bound
    #: (K,) m, MuJoCo's deepest contact between two of the hand's own geoms at the pre-grasp (execution
    #: "staged"; NaN otherwise)
    pregrasp_self_depth: np.ndarray = None

    @staticmethod
    def empty(k: int) -> ShakeBatch:
        return ShakeBatch(
            np.full((k, 6), np.nan),
            np.full((k, 6), np.nan),
            np.zeros((k, 6), bool),
            np.full(k, np.nan),
            np.full(k, np.nan),
            np.zeros(k, np.int64),
            np.zeros(k, bool),
            np.zeros(k, bool),
            np.full(k, np.nan),
            np.full(k, np.nan),
            np.zeros(k, bool),
            np.full(k, np.nan),
        )


def _quat(scene: Scene) -> np.ndarray:
    a = scene.obj_qadr
    return scene.data.qpos[a + 3 : a + 7].copy()


def _origin(scene: Scene) -> np.ndarray:
    """The object frame's origin from the current qpos (``site_xpos`` lags one step behind mj_step)."""
    a = scene.obj_qadr
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, scene.model.site_pos[scene.origin_site], scene.data.qpos[a + 3 : a + 7])
    return out + scene.data.qpos[a : a + 3]


def _angle(q0: np.ndarray, q1: np.ndarray) -> float:
    """Rotation angle (rad) between two unit quaternions."""
    return float(2.0 * np.arccos(min(1.0, abs(float(np.dot(q0, q1))))))


def _unstable(data: mujoco.MjData) -> bool:
    return any(data.warning[w].number > 0 for w in _UNSTABLE) or not np.isfinite(data.qpos).all()


def _touching_links(scene: Scene) -> int:
    m, d = scene.model, scene.data
    links = set()
    for c in d.contact[: d.ncon]:
        if c.exclude != 0 or c.efc_address < 0 or c.dist > 0:
            continue
        for a, b in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
            ba, bb = m.geom_bodyid[a], m.geom_bodyid[b]
            if bb == scene.obj_body and scene.hand_bodies[ba]:
                links.add(int(ba))
    return len(links)


def _push(scene: Scene, n_push: int, n_check: int, ref: tuple | None = None) -> tuple[float, float, bool]:
    """Step one push; → (displacement, rotation, unstable), measured from ``ref`` (position, quaternion) or
    from where the push began. With ``n_check < n_push`` the largest motion over the checks counts and the
    push ends at the first check past a limit."""
    m, d, p = scene.model, scene.data, scene.protocol
    pos, quat = ref if ref is not None else (_origin(scene), _quat(scene))
    disp = rot = 0.0
    done = 0
    while done < n_push:
        n = min(n_check, n_push - done)
        mujoco.mj_step(m, d, nstep=n)
        done += n
        if _unstable(d):
            return np.nan, np.nan, True
        disp = max(disp, float(np.linalg.norm(_origin(scene) - pos)))
        rot = max(rot, _angle(quat, _quat(scene)))
        if disp >= p.max_displacement or (p.max_rotation is not None and rot >= p.max_rotation):
            break
    return disp, rot, False


def shake(
    scene: Scene,
    root_pos: np.ndarray,
    root_quat: np.ndarray,
    q0: np.ndarray,
    q_target: np.ndarray,
    pre_pos: np.ndarray | None = None,
    q_pre: np.ndarray | None = None,
) -> ShakeBatch:
    """Run K grasps: root_pos (K, 3), root_quat (K, 4) (w, x, y, z), q0 / q_target (K, J) in
    the hand's pose order (within the joint limits); with ``execution="approach"`` also the
    pre-grasp root positions ``pre_pos`` (K, 3) and joint angles ``q_pre`` (K, J)."""
    m, d, p = scene.model, scene.data, scene.protocol
    k = len(q0)
    out = ShakeBatch.empty(k)
    approach = p.execution == "approach"
    if approach and (pre_pos is None or q_pre is None):
        raise ValueError("execution 'approach' needs the pre-grasp (pre_pos, q_pre)")
    n_ramp, n_hold = p.steps(p.squeeze_ramp), p.steps(p.squeeze_hold)
    state = np.empty(mujoco.mj_stateSize(m, _STATE))
    ramp = np.arange(1, n_ramp + 1, dtype=np.float64) / n_ramp
    if approach:
        n_app, n_close = p.steps(p.approach_time), p.steps(p.close_time)
        app = np.arange(1, n_app + 1, dtype=np.float64) / n_app
        close = np.arange(1, n_close + 1, dtype=np.float64) / n_close
    for i in range(k):
        mujoco.mj_resetData(m, d)
        d.mocap_quat[0] = root_quat[i]
        start_q = q_pre[i] if approach else q0[i]
        d.mocap_pos[0] = pre_pos[i] if approach else root_pos[i]
        d.qpos[scene.hand_qadr] = start_q
        d.ctrl[:] = start_q
        start = _origin(scene)
        if approach:
            move = root_pos[i] - pre_pos[i]
            for s in app:
                d.mocap_pos[0] = pre_pos[i] + s * move
                mujoco.mj_step(m, d)
            a, dof = scene.obj_qadr, scene.obj_dofadr
            rest = d.qpos[a : a + 7].copy()
            shut = q0[i] - q_pre[i]
            for s in close:
                d.ctrl[:] = q_pre[i] + s * shut
                mujoco.mj_step(m, d)
                if p.support_while_closing:
                    d.qpos[a : a + 7], d.qvel[dof : dof + 6] = rest, 0.0
        closed = _origin(scene)
        delta = q_target[i] - q0[i]
        base = d.qpos[scene.hand_qadr].copy() if p.squeeze_from_reached else q0[i]
        for s in ramp:
            d.ctrl[:] = base + s * delta
            mujoco.mj_step(m, d)
        mujoco.mj_step(m, d, nstep=n_hold)
        _hold_and_push(scene, out, i, start, closed, state, p.reset_per_direction)
    return out


def _hold_and_push(
    scene: Scene,
    out: ShakeBatch,
    i: int,
    start: np.ndarray,
    closed: np.ndarray,
    state: np.ndarray,
    reset: bool,
    ref: tuple | None = None,
) -> None:
    """After grasp ``i``'s execution: record its drifts and contacts, apply the execution gate, then push
    along each direction (from the same post-execution state when ``reset``; motion measured from ``ref``
    or from each push's start) and write the verdicts into ``out``. ``start``/``closed``: the object's
    origin before the execution and when the hand had closed."""
    m, d, p = scene.model, scene.data, scene.protocol
    if _unstable(d):
        out.unstable[i] = True
        return
    end = _origin(scene)
    out.approach_drift[i] = float(np.linalg.norm(closed - start))
    out.squeeze_drift[i] = float(np.linalg.norm(end - closed))
    out.contacts[i] = _touching_links(scene)
    out.held[i] = p.max_squeeze_drift is None or float(np.linalg.norm(end - start)) < p.max_squeeze_drift
    if not out.held[i]:
        return
    n_push = p.steps(p.push_duration)
    n_check = p.steps(p.push_check_interval) if p.push_check_interval else n_push
    force = p.acceleration * scene.mass
    if reset:
        mujoco.mj_getState(m, d, state, _STATE)
    for j, direction in enumerate(DIRECTIONS):
        if reset and j:
            mujoco.mj_setState(m, d, state, _STATE)  # also clears the previous push force
        d.xfrc_applied[scene.obj_body, :3] = force * np.asarray(direction)
        disp, rot, bad = _push(scene, n_push, n_check, ref)
        if bad:
            out.unstable[i] = True
            out.displacement[i] = np.nan
            out.rotation[i] = np.nan
            return
        out.displacement[i, j], out.rotation[i, j] = disp, rot
    ok = out.displacement[i] < p.max_displacement
    if p.max_rotation is not None:
        ok &= out.rotation[i] < p.max_rotation
    out.passed[i] = ok


def _set_ctrl(scene: Scene, q: np.ndarray) -> None:
    scene.data.ctrl[:] = scene.ctrl_map @ q


def _deepest(scene: Scene, between) -> float:
    """m: the deepest overlap among the current contacts whose two bodies satisfy ``between(b1, b2)`` (0: none)."""
    m, d = scene.model, scene.data
    deepest = 0.0
    for c in d.contact[: d.ncon]:
        if between(m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]):
            deepest = max(deepest, -float(c.dist))
    return deepest


def contact_depth(scene: Scene) -> float:
    """m: the deepest overlap of a hand geom with the object in the current state (0: none)."""
    hand, obj = scene.hand_bodies, scene.obj_body
    return _deepest(scene, lambda b1, b2: (b1 == obj and hand[b2]) or (b2 == obj and hand[b1]))


def self_contact_depth(scene: Scene) -> float:
    """m: the deepest overlap of two of the hand's own geoms in the current state (0: none; a hand model
    whose geoms do not collide with each other never has one)."""
    hand = scene.hand_bodies
    return _deepest(scene, lambda b1, b2: hand[b1] and hand[b2])


def _place(scene: Scene, pos: np.ndarray, quat: np.ndarray, q: np.ndarray) -> None:
    m, d = scene.model, scene.data
    mujoco.mj_resetData(m, d)
    pos, quat = scene.mount_pose(pos, quat)
    d.mocap_pos[0], d.mocap_quat[0] = pos, quat
    if scene.root_qadr is not None:  # a welded root starts on its target
        a = scene.root_qadr
        d.qpos[a : a + 3], d.qpos[a + 3 : a + 7] = pos, quat
    d.qpos[scene.hand_qadr] = q
    _set_ctrl(scene, q)
    mujoco.mj_forward(m, d)


def _slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        out = q0 + s * (q1 - q0)
        return out / np.linalg.norm(out)
    theta = np.arccos(dot)
    return (np.sin((1 - s) * theta) * q0 + np.sin(s * theta) * q1) / np.sin(theta)


def _stage(scene: Scene, a: tuple, b: tuple, jumps: int, steps: int) -> None:
    """Move root and servo targets from waypoint ``a`` to ``b`` (pos, quat, q) in ``jumps`` equal jumps,
    ``steps`` simulation steps after each (DexGraspBench's ``control_hand_with_interp``)."""
    m, d = scene.model, scene.data
    a0, a1 = scene.mount_pose(a[0], a[1])  # the mocap target moves the mount, where the hand has one
    b0, b1 = scene.mount_pose(b[0], b[1])
    for j in range(1, jumps + 1):
        s = j / jumps
        d.mocap_pos[0] = a0 + s * (b0 - a0)
        d.mocap_quat[0] = _slerp(a1, b1, s)
        _set_ctrl(scene, a[2] + s * (b[2] - a[2]))
        mujoco.mj_step(m, d, nstep=steps)


def shake_staged(scene: Scene, pre: tuple, grasp: tuple, squeeze: tuple) -> ShakeBatch:
    """Run K grasps given as three waypoints each, (pos (K, 3), quat (K, 4), q (K, J)): the hand starts at
    the pre-grasp (which must not overlap the object deeper than ``max_pregrasp_contact_depth``, nor itself
    deeper than ``max_pregrasp_self_depth``), is driven
    to the grasp, then to the squeeze, in two linear stages; then each direction's push runs from the same
    post-squeeze state (the execution is deterministic, so this equals re-executing it per direction)."""
    m, p = scene.model, scene.protocol
    k = len(grasp[2])
    out = ShakeBatch.empty(k)
    steps = p.steps(p.stage_time / p.stage_substeps)
    state = np.empty(mujoco.mj_stateSize(m, _STATE))
    for i in range(k):
        w_pre = (pre[0][i], pre[1][i], pre[2][i])
        w_grasp = (grasp[0][i], grasp[1][i], grasp[2][i])
        w_sq = (squeeze[0][i], squeeze[1][i], squeeze[2][i])
        _place(scene, *w_grasp)
        out.grasp_depth[i] = contact_depth(scene)
        _place(scene, *w_pre)
        out.pregrasp_depth[i] = contact_depth(scene)
        out.pregrasp_self_depth[i] = self_contact_depth(scene)
        if p.max_pregrasp_contact_depth is not None and out.pregrasp_depth[i] > p.max_pregrasp_contact_depth:
            out.blocked[i] = True
            continue
        if p.max_pregrasp_self_depth is not None and out.pregrasp_self_depth[i] > p.max_pregrasp_self_depth:
            out.blocked[i] = True
            continue
        start_pos, start_quat = _origin(scene), _quat(scene)
        _stage(scene, w_pre, w_grasp, p.stage_substeps, steps)
        closed = _origin(scene)
        _stage(scene, w_grasp, w_sq, p.stage_substeps, steps)
        if p.tabletop:
            _lift(scene, out, i, w_grasp, w_sq, (start_pos, start_quat), closed)
            continue
        ref = (start_pos, start_quat) if p.motion_from_start else None
        _hold_and_push(scene, out, i, start_pos, closed, state, True, ref)
    return out


def _in_hand(pos: np.ndarray, quat: np.ndarray, obj_pos: np.ndarray, obj_quat: np.ndarray) -> tuple:
    """The object's pose (position, quaternion) in the frame of a hand root at (pos, quat)."""
    inv = np.empty(4)
    mujoco.mju_negQuat(inv, quat)
    p, q = np.empty(3), np.empty(4)
    mujoco.mju_rotVecQuat(p, obj_pos - pos, inv)
    mujoco.mju_mulQuat(q, inv, obj_quat)
    return p, q


def _lift(scene: Scene, out: ShakeBatch, i: int, grasp: tuple, squeeze: tuple, start: tuple, closed) -> None:
    """Tabletop: after grasp ``i``'s execution, lift the hand and judge whether the object came with it.
    ``start``: the object's origin and body quaternion before the execution (the body frame is the principal
    axes', not the object frame: only its rotation since the start is compared)."""
    m, d, p = scene.model, scene.data, scene.protocol
    if _unstable(d):
        out.unstable[i] = True
        return
    end = _origin(scene)
    out.approach_drift[i] = float(np.linalg.norm(closed - start[0]))
    out.squeeze_drift[i] = float(np.linalg.norm(end - closed))
    out.contacts[i] = _touching_links(scene)
    out.held[i] = True  # the lift is the test: what the execution moved counts in its verdict
    up = (squeeze[0] + np.array([0.0, 0.0, p.lift_distance]), squeeze[1], squeeze[2])
    _stage(scene, squeeze, up, p.lift_substeps, p.steps(p.lift_time / p.lift_substeps))
    mujoco.mj_step(m, d, nstep=p.steps(p.lift_hold))
    if _unstable(d):
        out.unstable[i] = True
        return
    # planned: the object at rest at the origin seen from the grasp's root; now: seen from the lifted target
    plan = _in_hand(grasp[0], grasp[1], *start)
    now = _in_hand(*scene.root_pose(d.mocap_pos[0].copy(), d.mocap_quat[0].copy()), _origin(scene), _quat(scene))
    out.displacement[i] = float(np.linalg.norm(now[0] - plan[0]))
    out.rotation[i] = _angle(plan[1], now[1])
    ok = out.displacement[i, 0] < p.max_displacement
    if p.max_rotation is not None:
        ok = ok and out.rotation[i, 0] < p.max_rotation
    out.passed[i] = ok
