"""What a worker process runs: build (once) the scene of an object, shake a chunk of its grasps.

Imports only numpy and mujoco, so a spawned worker starts fast and stays small. Each worker keeps
the few scenes it built last, keyed by object, so a chunk of an object it has seen costs no compile.
"""

from __future__ import annotations

import os
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from evograsp.sim.protocol import Protocol
from evograsp.sim.scene import HAND_ROOT, WRIST_JOINTS, Scene, build_scene
from evograsp.sim.shake import ShakeBatch, shake, shake_staged

MAX_SCENES = 4


@dataclass(frozen=True)
class SceneSpec:
    """Everything needed to build an object's scene; ``key`` identifies it (object key + protocol + hand).

    The hand goes by its registry name with the little a scene needs of its description (root body,
    wrist joints): what crosses to a worker process is strings, numbers and arrays, never a hand model, and
    a worker imports neither torch nor the hand package."""

    key: str
    hand_xml: str
    joint_names: tuple[str, ...]
    parts: tuple[tuple[np.ndarray, np.ndarray], ...]
    protocol: Protocol
    hand: str  # its registry name; no default: reading the registry's DEFAULT_HAND would load torch here
    root_body: str = HAND_ROOT
    wrist_joints: int = WRIST_JOINTS
    arm_bodies: tuple[str, ...] = ()
    coupled_joints: tuple[tuple[int, int], ...] = ()
    table: float | None = None  # m, the table's height in the object frame (tabletop protocols)


@dataclass(frozen=True)
class Chunk:
    """Grasps ``index`` (positions in their object's batch) of one object, ready to simulate."""

    obj: int
    index: np.ndarray  # (K,)
    root_pos: np.ndarray  # (K, 3)
    root_quat: np.ndarray  # (K, 4)
    q0: np.ndarray  # (K, J)
    q_target: np.ndarray  # (K, J)
    pre_pos: np.ndarray | None = None  # (K, 3) pre-grasp root positions (executions "approach", "staged")
    q_pre: np.ndarray | None = None  # (K, J) pre-grasp joint angles
    pre_quat: np.ndarray | None = None  # (K, 4) pre-grasp root orientations (execution "staged")
    sq_pos: np.ndarray | None = None  # (K, 3) squeeze root positions (execution "staged")
    sq_quat: np.ndarray | None = None  # (K, 4)


_scenes: OrderedDict[str, Scene] = OrderedDict()


def scene_for(spec: SceneSpec) -> Scene:
    scene = _scenes.get(spec.key)
    if scene is None:
        scene = build_scene(
            spec.hand_xml,
            spec.joint_names,
            list(spec.parts),
            spec.protocol,
            spec.root_body,
            spec.wrist_joints,
            spec.arm_bodies,
            spec.coupled_joints,
            spec.table,
        )
        _scenes[spec.key] = scene
        while len(_scenes) > MAX_SCENES:
            _scenes.popitem(last=False)
    _scenes.move_to_end(spec.key)
    return scene


def run_chunk(spec: SceneSpec, chunk: Chunk) -> tuple[int, np.ndarray, ShakeBatch, float, int]:
    """→ (object, index, outcomes, CPU seconds spent, worker pid). CPU time, not wall time: it is the
    per-core cost, unaffected by other processes sharing the cores."""
    t0 = time.process_time()
    scene = scene_for(spec)
    c = chunk
    if spec.protocol.execution == "staged":
        out = shake_staged(
            scene, (c.pre_pos, c.pre_quat, c.q_pre), (c.root_pos, c.root_quat, c.q0), (c.sq_pos, c.sq_quat, c.q_target)
        )
    else:
        out = shake(scene, c.root_pos, c.root_quat, c.q0, c.q_target, c.pre_pos, c.q_pre)
    return chunk.obj, chunk.index, out, time.process_time() - t0, os.getpid()
