"""Replay exported robot trajectories in a MuJoCo scene of our own, lift, and compare with `evograsp eval`.

    python bench/replay.py TRAJ.json [TRAJ.json ...] [--eval EVAL.json ...] [--protocol NAME]
        [--lift 0.10] [--limit N] [--label NAME] [--out FILE]

``TRAJ.json``: ``evograsp export GRASPS --format json --out TRAJ.json`` (docs/FORMAT.md, "Robot trajectories").
``--eval``: ``evograsp eval GRASPS --json EVAL.json`` of the same grasp files, one per trajectory file and in
the same order; each grasp's verdict is found by its ``index`` in the grasp file.

This is a second, independent execution of what the judge executes, as a robot would run it: the scene and
the stepping are built here from the hand's MJCF and the object's convex pieces (evograsp loads only those
two), not by ``evograsp.sim``. What it does, and where it differs from the judge (protocol v3):

* the hand root is a free body welded to a mocap target (an arm's flange: it moves with a velocity, so
  friction carries the object along; the judge's root is the mocap body itself, which never has to lift
  anything), the hand's weight carried by the arm; one position servo per joint, the wrist's stiff, except the hand's
  coupled pairs (the ShadowHand's J2/J1, one tendon on the real hand), which share one servo on their sum
  when the protocol couples them (the judge also folds the wrist into the root);
* the trajectory is played as written: root and joint targets interpolated linearly between the points at
  their ``time_from_start`` (quaternions by slerp), every 2 ms step (the judge: 10 jumps a stage, 4 ms steps);
* a trajectory whose first point overlaps the object deeper than ``START_DEPTH`` (1 cm) fails: it cannot
  start there (the judge's pre-grasp gate, measured here on this scene's contacts);
* the object floats weightless during the execution (as the judge's, which never has weight), then its
  weight (−z of the object frame, 9.81 m/s²) comes in over 0.2 s, the hand lifts ``--lift`` m along +z with
  a cosine ease (or plays the trajectory's ``lift`` point) and holds 0.5 s;
* the grasp holds if the object ends within ``max_displacement`` and ``max_rotation`` (5 cm, 15° for v3) of
  where the trajectory put it *in the hand* (the object frame seen from the root's last execution point):
  what the closing moved it and what the lift let slip both count. The judge instead pushes the weightless
  object with 1 N along ±x, ±y, ±z for 2 s each from the same closed hand and needs all six, measured from
  where it stood before the execution; the lift is its −z push alone (a 100 g object weighs 0.98 N), plus
  the lift's acceleration. On a table (the file's ``table``, written by ``evograsp export`` from a grasp file
  made with ``--table``): a static plane at its height (normal +z) under the object, which has its weight from
  the start and rests on the plane, as the judge's tabletop protocol (v3-table) has it, and the trajectory's
  own ``lift`` point is played. The judge's admissibility gate (the grasp's hand ≤ 5 mm inside the object on the
  SDF) is not repeated: the agreement is also reported without the grasps only that gate failed.

``--protocol`` (default: each trajectory's own) gives the physical constants shared with the judge:
friction, the object's mass, the finger servos' gain and force limit, the joints' damping, armature and
friction, and the hold thresholds. Writes ``bench/results/replay_<label>.json`` (``--out``): settings, every
grasp's replay and judge verdict, the agreement.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parents[1]

TIMESTEP = 0.002  # s: half the judge's 4 ms, so the replay is also a check of the judge's step
GRAVITY = 9.81  # m/s², along −z of the object frame (the trajectory format's "up" is +z)
LIFT_SPEED = 0.1  # m/s: a 10 cm lift takes 1 s
HOLD_TIME = 0.5  # s after the lift, before the verdict
WEIGH_TIME = 0.2  # s: the object's weight brought in before the lift
WRIST_KP, WRIST_FORCE = 100.0, 20.0  # N·m/rad, N·m: a wrist an arm drives, far stiffer than a finger
WELD_TIMECONST = 0.01  # s: how stiffly the hand root follows its target (MuJoCo solref)
START_DEPTH = 0.01  # m: deepest hand-object overlap allowed at the first point
_UNSTABLE = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)


def kappa(a: np.ndarray, b: np.ndarray) -> float:
    """Cohen's κ of two boolean verdict vectors (NaN when chance agreement is total)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if not len(a):
        return float("nan")
    po = float((a == b).mean())
    pe = float(a.mean() * b.mean() + (1 - a.mean()) * (1 - b.mean()))
    return float("nan") if pe >= 1.0 else (po - pe) / (1.0 - pe)


def _check(doc: dict, path: Path) -> None:
    """The file against the shipped JSON Schema (when jsonschema is installed), then what the replay needs."""
    try:
        import jsonschema
    except ImportError:  # pragma: no cover - the test extra installs it
        jsonschema = None
    if jsonschema is not None:
        from importlib import resources

        schema = json.loads(resources.files("evograsp.data").joinpath("schemas", "trajectory.schema.json").read_text())
        try:
            jsonschema.validate(doc, schema)
        except jsonschema.ValidationError as e:
            sys.exit(f"{path}: not an evograsp trajectory file: {e.message}")
    if not doc.get("grasps"):
        sys.exit(f"{path}: no grasps")


class Replay:
    """The scene of one trajectory file: the hand welded to a mocap target, a servo per joint, the object free."""

    def __init__(self, doc: dict, folder: Path, protocol):
        from evograsp.hand.registry import get_hand
        from evograsp.objects import load_object

        p = protocol
        desc = get_hand(doc["hand"])
        self.names = tuple(doc["grasps"][0]["joint_names"])
        mesh = Path(doc["object"]["mesh"])
        obj = load_object(mesh if mesh.is_absolute() else folder / mesh, float(doc["object"]["scale"]))
        spec = mujoco.MjSpec.from_string(desc.xml())
        o = spec.option
        o.timestep, o.gravity = TIMESTEP, [0.0, 0.0, -GRAVITY]
        o.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        o.cone, o.impratio = mujoco.mjtCone.mjCONE_ELLIPTIC, 10.0
        o.iterations, o.tolerance = 100, 1e-8
        o.noslip_iterations = p.noslip_iterations
        friction = [p.friction, p.torsional_friction, p.rolling_friction]
        # the forearm and wrist are the arm's: out of contact, as in the judge's staged protocols
        arm = set(desc.arm_bodies)
        for g in spec.geoms:
            if g.contype or g.conaffinity:
                if g.parent.name in arm:
                    g.contype = g.conaffinity = 0
                    continue
                g.friction, g.condim = friction, 4
                if p.hand_solref is not None:  # the protocol's softer hand contact (v3: DexGraspBench's)
                    g.solref = list(p.hand_solref)
                if p.hand_solimp is not None:
                    g.solimp = [*p.hand_solimp, 0.5, 2.0]
        wrist = set(desc.mjcf_joint_names[: desc.wrist_joints])
        # the hand's coupled pairs (the ShadowHand's distal J1/J2, one tendon-driven motor each on the real
        # hand): one servo on the pair's sum when the protocol couples them
        pairs = (
            [(desc.mjcf_joint_names[a], desc.mjcf_joint_names[b]) for a, b in desc.coupled_joints]
            if p.couple_joints
            else []
        )
        second = {b: a for a, b in pairs}
        first = dict(pairs)
        self.ctrl_rows = []
        for name in self.names:
            j = spec.joint(name)
            j.damping = [p.joint_damping, 0.0, 0.0]
            j.armature, j.frictionloss = p.joint_armature, p.joint_frictionloss
            if name in second:
                continue
            kp, limit = (WRIST_KP, WRIST_FORCE) if name in wrist else (p.kp, p.force_limit)
            if name in first:
                t = spec.add_tendon(name=f"pair:{name}")
                t.wrap_joint(name, 1.0)
                t.wrap_joint(first[name], 1.0)
                a = spec.add_actuator(name=f"pos:{name}", target=t.name, trntype=mujoco.mjtTrn.mjTRN_TENDON)
                lo = j.range[0] + spec.joint(first[name]).range[0]
                hi = j.range[1] + spec.joint(first[name]).range[1]
                self.ctrl_rows.append((name, first[name]))
            else:
                a = spec.add_actuator(name=f"pos:{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
                lo, hi = j.range
                self.ctrl_rows.append((name,))
            a.set_to_position(kp=kp)
            a.ctrllimited, a.ctrlrange = mujoco.mjtLimited.mjLIMITED_TRUE, [lo, hi]
            a.forcelimited, a.forcerange = mujoco.mjtLimited.mjLIMITED_TRUE, [-limit, limit]
        # The hand root is a free body welded to a mocap target, not the mocap body itself: a mocap body jumps
        # from step to step with no velocity, so friction would hold back an object it lifts; a welded body
        # moves with a velocity, as an arm's flange does. The arm carries the hand's weight (gravity compensated).
        root = spec.body(desc.root_body)
        root.mocap = False
        root.add_freejoint(name="replay_root_free")
        spec.worldbody.add_body(name="replay_target", mocap=True)
        weld = spec.add_equality(
            type=mujoco.mjtEq.mjEQ_WELD, name1="replay_target", name2=desc.root_body, objtype=mujoco.mjtObj.mjOBJ_BODY
        )
        # anchor, relative pose (none), torque scale; as MJCF writes relpose="0 0 0 1 0 0 0"
        weld.data = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        weld.solref = [WELD_TIMECONST, 1.0]
        for b in spec.bodies:
            b.gravcomp = 1.0  # set before compiling: MuJoCo applies gravity compensation only if some body has it
        body = spec.worldbody.add_body(name="replay_object", gravcomp=1.0)
        body.add_freejoint(name="replay_object_free")
        for i, (v, f) in enumerate(obj.convex_parts):
            m = spec.add_mesh(name=f"replay_part{i}")
            m.uservert = np.asarray(v, np.float64).ravel().tolist()
            m.userface = np.asarray(f, np.int32).ravel().tolist()
            m.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
            g = body.add_geom(name=f"replay_part{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=m.name)
            g.friction, g.condim, g.contype, g.conaffinity = friction, 4, 1, 1
            g.density = p.density
        self.table = None
        if doc.get("table") is not None:
            # never above the convex pieces' lowest vertex (they may reach a fraction of a mm under the mesh):
            # the object starts resting on the plane, not sunk into it
            lowest = min(float(np.asarray(v)[:, 2].min()) for v, _ in obj.convex_parts)
            self.table = min(float(doc["table"]["height"]), lowest)
            plane = spec.worldbody.add_geom(name="replay_table", type=mujoco.mjtGeom.mjGEOM_PLANE)
            plane.pos, plane.size = [0.0, 0.0, self.table], [0.0, 0.0, 0.01]
            plane.friction, plane.condim, plane.contype, plane.conaffinity = friction, 4, 1, 1
        self.model = model = spec.compile()
        self.data = mujoco.MjData(model)
        self.obj = model.body("replay_object").id
        if p.fixed_mass is not None:  # the judge's 100 g: the lift then tests the weight its pushes apply
            model.body_inertia[self.obj] *= p.fixed_mass / model.body_mass[self.obj]
            model.body_mass[self.obj] = p.fixed_mass
        self.mass = float(model.body_mass[self.obj])
        self.root = model.body(desc.root_body).id
        self.qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in self.names])
        self.act = np.array([model.actuator(f"pos:{r[0]}").id for r in self.ctrl_rows])
        col = {n: i for i, n in enumerate(self.names)}
        self.ctrl_map = np.zeros((len(self.ctrl_rows), len(self.names)))
        for k, r in enumerate(self.ctrl_rows):
            self.ctrl_map[k, [col[n] for n in r]] = 1.0
        self.oadr = int(model.jnt_qposadr[model.body_jntadr[self.obj]])
        under = np.zeros(model.nbody, bool)
        for b in range(model.nbody):
            r = b
            while r not in (0, self.root):
                r = model.body_parentid[r]
            under[b] = r == self.root
        self.hand_body = under
        model.body_gravcomp[~under] = 0.0  # the hand alone stays compensated; the object's is set per phase
        self.root_qadr = int(model.jnt_qposadr[model.joint("replay_root_free").id])
        self.max_disp = p.max_displacement
        self.max_rot = p.max_rotation if p.max_rotation is not None else np.radians(15.0)

    def _depth(self) -> float:
        m, d = self.model, self.data
        deepest = 0.0
        for c in d.contact[: d.ncon]:
            b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
            if (b1 == self.obj and self.hand_body[b2]) or (b2 == self.obj and self.hand_body[b1]):
                deepest = max(deepest, -float(c.dist))
        return deepest

    def _set(self, pos, quat, q) -> None:
        d = self.data
        d.mocap_pos[0], d.mocap_quat[0] = pos, quat
        d.ctrl[self.act] = self.ctrl_map @ q

    def _play(self, pts: list[dict], t0: float, t1: float, smooth: bool = False) -> bool:
        """Step from ``t0`` to ``t1`` with the targets interpolated linearly between ``pts`` (``smooth``: along
        each segment by a cosine ease, whose acceleration is bounded, as a robot arm's lift is); → False if
        the simulation blew up."""
        times = np.array([p["time_from_start"] for p in pts])
        pos = np.array([p["root"]["position"] for p in pts])
        quat = np.array([p["root"]["quaternion"] for p in pts])
        q = np.array([p["positions"] for p in pts])
        n = max(1, round((t1 - t0) / TIMESTEP))
        m, d = self.model, self.data
        for k in range(1, n + 1):
            t = t0 + (t1 - t0) * k / n
            i = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, max(len(times) - 2, 0)))
            j = min(i + 1, len(times) - 1)
            span = times[j] - times[i]
            s = float(np.clip((t - times[i]) / span, 0.0, 1.0)) if span > 0 else 1.0
            if smooth:
                s = 0.5 - 0.5 * np.cos(np.pi * s)
            self._set(pos[i] + s * (pos[j] - pos[i]), _slerp(quat[i], quat[j], s), q[i] + s * (q[j] - q[i]))
            mujoco.mj_step(m, d)
            if any(d.warning[w].number > 0 for w in _UNSTABLE) or not np.isfinite(d.qpos).all():
                return False
        return True

    def _weigh(self) -> bool:
        """Hand still at its last targets, the object's weight brought in linearly over ``WEIGH_TIME`` (a support
        lowered away, not pulled); → False if the simulation blew up."""
        m, d = self.model, self.data
        n = max(1, round(WEIGH_TIME / TIMESTEP))
        for k in range(1, n + 1):
            m.body_gravcomp[self.obj] = 1.0 - k / n
            mujoco.mj_step(m, d)
            if any(d.warning[w].number > 0 for w in _UNSTABLE) or not np.isfinite(d.qpos).all():
                return False
        return True

    def _in_hand(self) -> tuple[np.ndarray, np.ndarray]:
        """The object's origin and orientation in the hand root's frame."""
        d = self.data
        rot_h = d.xmat[self.root].reshape(3, 3)
        a = self.oadr
        rot_o = np.empty(9)
        mujoco.mju_quat2Mat(rot_o, d.qpos[a + 3 : a + 7])
        return rot_h.T @ (d.qpos[a : a + 3] - d.xpos[self.root]), rot_h.T @ rot_o.reshape(3, 3)

    def run(self, grasp: dict, lift: float) -> dict:
        """One grasp: the execution with the object weightless, then its weight, the lift and a hold; → its record.

        The verdict compares where the object ends in the hand with where the trajectory put it there (the
        object at the frame's origin, the hand at the last point before the lift): what the closing moved and
        what the lift let slip both count, as a robot's planned hold of the object is lost either way."""
        m, d = self.model, self.data
        order = {n: k for k, n in enumerate(grasp["joint_names"])}
        cols = [order[n] for n in self.names]
        pts = [dict(p, positions=[p["positions"][c] for c in cols]) for p in grasp["points"]]
        names = [p["name"] for p in pts]
        cut = names.index("lift") if "lift" in names else len(pts)
        execution, lifting = pts[:cut], pts[max(cut - 1, 0) :]
        if cut == len(pts):  # no lift point: straight up, the joints held
            last = pts[-1]
            up = dict(last, name="lift", time_from_start=last["time_from_start"] + lift / LIFT_SPEED)
            up["root"] = dict(last["root"], position=(np.asarray(last["root"]["position"]) + [0, 0, lift]).tolist())
            lifting = [last, up]
        mujoco.mj_resetData(m, d)
        first = execution[0]
        self._set(first["root"]["position"], first["root"]["quaternion"], first["positions"])
        d.qpos[self.qadr] = first["positions"]
        a = self.root_qadr
        d.qpos[a : a + 3], d.qpos[a + 3 : a + 7] = first["root"]["position"], first["root"]["quaternion"]
        mujoco.mj_forward(m, d)
        rec = {"index": int(grasp["index"]), "start_depth_mm": 1e3 * self._depth()}
        if rec["start_depth_mm"] > START_DEPTH * 1e3:
            return dict(rec, held=False, reason=f"starts inside the object ({rec['start_depth_mm']:.1f} mm)")
        # weightless while the hand takes it, as the judge's free-floating object is; on a table it rests there
        m.body_gravcomp[self.obj] = 1.0 if self.table is None else 0.0
        t_exec = execution[-1]["time_from_start"]
        ok = self._play(execution, execution[0]["time_from_start"], t_exec)
        closed = self._in_hand()
        ok = ok and (self.table is not None or self._weigh())
        t_lift = lifting[-1]["time_from_start"]
        ok = ok and self._play(lifting, t_exec, t_lift, smooth=True)
        ok = ok and self._play(lifting[-1:], t_lift, t_lift + HOLD_TIME)
        if not ok:
            return dict(rec, held=False, reason="unstable simulation")
        end = self._in_hand()
        # planned: the object frame (origin, identity) seen from the hand root at the last execution point
        rot_plan = np.empty(9)
        mujoco.mju_quat2Mat(rot_plan, np.asarray(execution[-1]["root"]["quaternion"], np.float64))
        rot_plan = rot_plan.reshape(3, 3)
        plan = (-rot_plan.T @ np.asarray(execution[-1]["root"]["position"]), rot_plan.T)
        disp, rot = _apart(plan, end)
        slip, turn = _apart(closed, end)
        held = disp < self.max_disp and rot < self.max_rot
        if held:
            why = "held"
        else:
            # which part lost it: the closing (where the object lay in the hand before the lift) or the lift
            closing = _apart(plan, closed)
            during = "the closing" if closing[0] >= self.max_disp or closing[1] >= self.max_rot else "the lift"
            why = f"{disp * 1e3:.0f} mm / {np.degrees(rot):.0f}° off its planned place in the hand (lost in {during})"
        return dict(
            rec,
            held=bool(held),
            drift_mm=disp * 1e3,
            rotation_deg=float(np.degrees(rot)),
            lift_slip_mm=slip * 1e3,
            lift_rotation_deg=float(np.degrees(turn)),
            reason=why,
        )


def _apart(a: tuple, b: tuple) -> tuple[float, float]:
    """Distance (m) and angle (rad) between two poses (position, rotation matrix)."""
    cos = (np.trace(a[1].T @ b[1]) - 1.0) / 2.0
    return float(np.linalg.norm(b[0] - a[0])), float(np.arccos(np.clip(cos, -1.0, 1.0)))


def _slerp(q0, q1, s: float) -> np.ndarray:
    q0, q1 = np.asarray(q0, np.float64), np.asarray(q1, np.float64)
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        out = q0 + s * (q1 - q0)
    else:
        th = np.arccos(dot)
        out = (np.sin((1 - s) * th) * q0 + np.sin(s * th) * q1) / np.sin(th)
    return out / np.linalg.norm(out)


def _agreement(rows: list[dict]) -> dict:
    judged = [r for r in rows if r.get("eval") is not None]
    if not judged:
        return {}
    a = np.array([r["held"] for r in judged])
    b = np.array([r["eval"] for r in judged])
    # the judge's admissibility gate fails grasps whatever the simulation says; without them, physics alone
    phys = [r for r in judged if not str(r.get("eval_reason", "")).startswith("penetration")]
    pa, pb = np.array([r["held"] for r in phys], bool), np.array([r["eval"] for r in phys], bool)
    return {
        "grasps": len(judged),
        "agreement": float((a == b).mean()),
        "kappa": kappa(a, b),
        "both_hold": int((a & b).sum()),
        "replay_only": int((a & ~b).sum()),
        "eval_only": int((~a & b).sum()),
        "neither": int((~a & ~b).sum()),
        "grasps_without_penetration_gate": len(phys),
        "agreement_without_penetration_gate": float((pa == pb).mean()) if len(phys) else float("nan"),
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("trajectories", nargs="+", type=Path, help="trajectory JSON files (evograsp export --format json)")
    ap.add_argument("--eval", nargs="+", type=Path, default=None, help="evograsp eval --json files, one per trajectory")
    ap.add_argument("--protocol", default=None, help="the physical constants' protocol (default: the trajectory's)")
    ap.add_argument("--lift", type=float, default=0.10, help="m, how far the hand lifts without a lift point")
    ap.add_argument("--limit", type=int, default=None, help="at most N grasps per file")
    ap.add_argument("--label", default=None, help="results name (default: the first file's stem)")
    ap.add_argument("--out", type=Path, default=None, help="JSON to write (default bench/results/replay_<label>.json)")
    args = ap.parse_args(argv)
    from evograsp.sim.protocol import get_protocol

    if args.eval is not None and len(args.eval) != len(args.trajectories):
        sys.exit(f"--eval: {len(args.eval)} files for {len(args.trajectories)} trajectory files (one each, in order)")
    if not 0 < args.lift <= 1.0:
        sys.exit(f"--lift must be in (0, 1] m, got {args.lift}")
    label = args.label or args.trajectories[0].stem
    out = args.out or RESULTS / f"replay_{label}.json"
    rows, t0 = [], time.perf_counter()
    used = set()
    for k, path in enumerate(args.trajectories):
        try:
            doc = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            sys.exit(f"{path}: cannot read it ({e})")
        _check(doc, path)
        proto = get_protocol(args.protocol or doc.get("protocol"))
        used.add(proto.version)
        verdicts = {}
        if args.eval is not None:
            ev = json.loads(args.eval[k].read_text())
            if ev.get("protocol") != doc.get("protocol"):
                judged, made = ev.get("protocol"), doc.get("protocol")
                print(f"note: {args.eval[k].name} was judged with {judged}, {path.name} is {made}'s trajectory")
            verdicts = {g["index"]: g for g in ev["grasps"]}
        scene = Replay(doc, path.parent, proto)
        for grasp in doc["grasps"][: args.limit]:
            rec = scene.run(grasp, args.lift)
            v = verdicts.get(rec["index"])
            rec.update(file=path.name, object=doc["object"]["name"])
            if v is not None:
                rec.update(eval=bool(v["success"]), eval_reason=v["reason"])
            rows.append(rec)
    seconds = time.perf_counter() - t0
    _print(rows, args.lift)
    summary = {"grasps": len(rows), "held": int(sum(r["held"] for r in rows)), **_agreement(rows)}
    if "agreement" in summary:
        s = summary
        print(
            f"agreement with evograsp eval: {s['agreement']:.3f} on {s['grasps']} grasps (κ {s['kappa']:.2f}; "
            f"held by the replay only {s['replay_only']}, by eval only {s['eval_only']}); without the grasps only "
            f"the penetration gate failed: {s['agreement_without_penetration_gate']:.3f} on "
            f"{s['grasps_without_penetration_gate']}"
        )
    result = {
        "trajectories": [p.name for p in args.trajectories],
        "eval": [p.name for p in args.eval] if args.eval else None,
        "protocol_constants": {v: _constants(get_protocol(v)) for v in sorted(used)},
        "settings": {
            "timestep": TIMESTEP,
            "gravity": GRAVITY,
            "lift_m": args.lift,
            "lift_speed": LIFT_SPEED,
            "hold_s": HOLD_TIME,
            "wrist_kp": WRIST_KP,
            "wrist_force_limit": WRIST_FORCE,
            "start_depth_m": START_DEPTH,
        },
        "mujoco": mujoco.__version__,
        "seconds": seconds,
        "load_average": list(os.getloadavg()),
        "summary": summary,
        "grasps": rows,
    }
    from evograsp.jsonio import write_json

    write_json(out, result)
    shown = out.relative_to(REPO) if out.resolve().is_relative_to(REPO) else out
    print(f"replayed {len(rows)} grasps in {seconds:.1f} s; wrote {shown}")
    return result


def _constants(p) -> dict:
    """What the replay takes from a protocol (its physics shared with the judge; the rest is the replay's own)."""
    keys = ("friction", "torsional_friction", "rolling_friction", "noslip_iterations", "hand_solref", "hand_solimp")
    keys += ("density", "fixed_mass", "kp", "force_limit", "joint_damping", "joint_armature", "joint_frictionloss")
    return {k: getattr(p, k) for k in (*keys, "max_displacement", "max_rotation")}


def _print(rows: list[dict], lift: float) -> None:
    from evograsp.console import print_table

    by: dict[str, list[dict]] = {}
    for r in rows:
        by.setdefault(r["object"], []).append(r)

    def line(name, rs):
        judged = [r for r in rs if "eval" in r]
        agree = np.mean([r["held"] == r["eval"] for r in judged]) if judged else float("nan")
        ev = np.mean([r["eval"] for r in judged]) if judged else float("nan")
        return [name, len(rs), int(sum(r["held"] for r in rs)), float(np.mean([r["held"] for r in rs])), ev, agree]

    table = [line(n, rs) for n, rs in by.items()] + [line("ALL", rows)]
    print_table(
        ["object", "grasps", "held", "replay", "eval Suc.6", "agreement"],
        table,
        title=f"replay: lift {lift * 100:g} cm",
    )


if __name__ == "__main__":
    main()
