"""A table under the object (`--table`): recorded in the grasp file, kept clear of the hand by the sampler at
every waypoint, judged by protocol v3-table (the object resting on it, the hand lifting it 10 cm), exported
with a lift point, and refused in one line where it makes no sense."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from evograsp.cli import main
from evograsp.data import GraspSet
from evograsp.data.table import Table, lowest_point, resolve_table, table_depth
from evograsp.errors import InputError
from evograsp.hand import load_hand
from evograsp.objects import load_object
from evograsp.pose import make_pose, quat_to_matrix
from evograsp.sim import PROTOCOL_V3, PROTOCOL_V3_TABLE, evaluate_object, get_protocol, tabletop_protocol
from evograsp.sim.pregrasp import staged_waypoints
from tiny import one_line_error

#: two grasps of the can below drawn by `evograsp grasp --table` (seed 0): the first lifts it; the second
#: holds against v3's six pushes in free space but lets the can slide out when it has to carry its weight up
HOLDS = [0.30558, -0.15494, 0.24122, -0.14489, -0.86197, -0.48581, -0.54229, -0.3415, 0.76766, -0.01944, -0.04941]
HOLDS += [0.24125, 0.31911, 0.84857, 0.3322, 0.18737, 0.24369, 0.50847, 0.26932, -0.24672, 0.6678, 0.65488, 0.50485]
HOLDS += [0.39407, -0.33869, 0.81624, 0.49791, 0.17496, 0.04261, 1.11266, 0.12498, -0.37293, -0.45151]
DROPS = [-0.16143, -0.07803, 0.37414, -0.8482, 0.37108, -0.37797, 0.18817, 0.87814, 0.43985, 0.00198, 0.00439, 0.349]
DROPS += [0.00606, 0.69937, 0.97968, -0.04903, 0.35675, 0.55313, 0.51842, -0.22825, 0.93307, 0.44125, 0.49555]
DROPS += [0.38861, -0.30535, 1.29598, 0.40377, 0.56539, 0.10933, 1.1115, 0.08933, -0.08903, -0.39924]


@pytest.fixture(scope="module")
def can(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("table") / "can.stl"
    trimesh.creation.cylinder(radius=0.033, height=0.11, sections=32).export(path)
    return path


def test_a_table_defaults_to_the_lowest_vertex_and_refuses_one_inside_the_object(can):
    obj = load_object(can)
    assert lowest_point(obj) == pytest.approx(-0.055) and Table().height_for(obj) == lowest_point(obj)
    assert Table(-0.06).height_for(obj) == -0.06  # lower: the object stands above it
    with pytest.raises(InputError, match="inside the table"):
        Table(-0.05).height_for(obj)
    assert Table.from_info({"table": Table().to_info(-0.055)}) == Table(-0.055) and Table.from_info({}) is None
    with pytest.raises(InputError, match="normal"):
        Table.from_info({"table": {"height": 0.0, "normal": [1, 0, 0]}})
    with pytest.raises(InputError, match="--table-height needs --table"):
        resolve_table({}, None, -0.06)
    # the flag overrides the file: --no-table drops it, --table re-places it
    info = {"table": Table(-0.07).to_info()}
    assert resolve_table(info, None, None) == Table(-0.07) and resolve_table(info, False, None) is None
    assert resolve_table(info, True, None) == Table()


def test_v3_table_is_v3_with_the_tabletop_lift_and_needs_a_staged_protocol():
    a, b = PROTOCOL_V3_TABLE.to_json(), PROTOCOL_V3.to_json()
    assert {k for k in a if a[k] != b[k]} == {"version", "tabletop", "max_table_penetration"}
    assert get_protocol("v3-table") is PROTOCOL_V3_TABLE and tabletop_protocol("v3") is PROTOCOL_V3_TABLE
    assert PROTOCOL_V3_TABLE.lift_distance == 0.10 and PROTOCOL_V3_TABLE.max_displacement == 0.05
    assert tabletop_protocol("dexgraspbench").version == "dexgraspbench-table"
    with pytest.raises(InputError, match="staged"):
        tabletop_protocol("v2")


def test_on_a_table_a_grasp_lifts_the_object_smoothly_and_a_jerky_lift_shakes_a_weaker_one_loose(can):
    obj = load_object(can)
    poses = torch.tensor([HOLDS, DROPS])
    free = evaluate_object(obj, poses, "v3", workers=1, progress=False)
    assert free.suc6.tolist() == [True, True]
    res = evaluate_object(obj, poses, workers=1, progress=False, table=Table())
    assert res.protocol.version == "v3-table" and res.table == pytest.approx(-0.055)
    assert res.suc6.tolist() == [True, True] and (res.table_pen_mm == 0).all()
    assert res.reasons() == ["held", "held"]
    # the same lift in the staged execution's 10 jumps (v3-table's first form) jerks the weaker grasp loose:
    # why the lift moves in 125 small jumps, as a robot's arm lifts
    jerky = PROTOCOL_V3_TABLE.with_(version="v3-table-jerky", lift_substeps=10)
    res = evaluate_object(obj, poses, jerky, workers=1, progress=False, table=Table())
    assert res.suc6.tolist() == [True, False] and res.reasons()[1].startswith("dropped in the lift")
    # an open hand far from the can: nothing lifts it (it stays on the table, 10 cm off its place in the hand)
    far = make_pose(torch.tensor([[0.3, 0.0, 0.0]]), torch.eye(3)[None], torch.zeros(1, 24))
    res = evaluate_object(obj, far, workers=1, progress=False, table=Table())
    assert not res.suc1[0] and res.displacement_mm[0, 0] == pytest.approx(100, abs=1)
    # the same hand 20 cm lower is under the table: inadmissible whatever the simulation says
    low = make_pose(torch.tensor([[0.3, 0.0, -0.2]]), torch.eye(3)[None], torch.zeros(1, 24))
    res = evaluate_object(obj, low, workers=1, progress=False, table=Table())
    assert res.table_pen_mm[0] > 1 and not res.admissible[0]


def _poses_of(grasp: dict) -> torch.Tensor:
    """The exported points of one grasp as poses (root position, rotation, joints)."""
    pts = grasp["points"]
    t = torch.tensor([p["root"]["position"] for p in pts], dtype=torch.float64)
    rot = quat_to_matrix(torch.tensor([p["root"]["quaternion"] for p in pts], dtype=torch.float64))
    return make_pose(t, rot, torch.tensor([p["positions"] for p in pts], dtype=torch.float64))


@pytest.mark.slow
def test_grasp_eval_export_round_trip_on_a_table_keeps_the_hand_above_it(can, tmp_path, capsys):
    out, ev, traj = tmp_path / "g.safetensors", tmp_path / "e.json", tmp_path / "t.json"
    assert main(["grasp", "--mesh", str(can), "--num", "6", "--table", "--out", str(out)]) == 0
    assert "dropped" in capsys.readouterr().out
    gs = GraspSet.load(out)
    table = gs.info["table"]
    assert table == {"height": pytest.approx(-0.055), "normal": [0.0, 0.0, 1.0]}
    assert len(gs) + gs.info["table_dropped"] == 6
    hand = load_hand(dtype=torch.float64)
    obj = load_object(can)
    poses = gs.poses.to(torch.float64)
    pre, sq = staged_waypoints(hand, poses, obj.sdf, PROTOCOL_V3)
    for w in (pre, poses, sq):  # every surface point, forearm included, above the plane by the project's FK
        assert (hand.surface_points(w)[..., 2] >= table["height"]).all()
    # eval picks the table up from the file: the tabletop protocol
    assert main(["eval", str(out), "--workers", "1", "--json", str(ev)]) == 0
    assert json.loads(ev.read_text())["protocol"] == "v3-table"
    assert main(["export", str(out), "--format", "json", "--out", str(traj)]) == 0
    doc = json.loads(traj.read_text())
    assert doc["table"] == table and doc["protocol"] == "v3-table"
    for g in doc["grasps"]:
        names = [p["name"] for p in g["points"]]
        assert names == ["pregrasp", "grasp", "squeeze", "lift"]
        exported = _poses_of(g)
        assert (table_depth(hand, exported, table["height"]) == 0).all()
        assert exported[3, 2] - exported[2, 2] == pytest.approx(0.10)  # straight up from the squeeze
        assert torch.equal(exported[3, 9:], exported[2, 9:])


def test_table_options_refuse_bad_input_in_one_line(can, tmp_path, capsys):
    out = tmp_path / "g.safetensors"
    assert main(["grasp", "--mesh", str(can), "--table-height", "-0.06", "--out", str(out)]) == 2
    assert "--table-height needs --table" in one_line_error(capsys)
    assert main(["grasp", "--mesh", str(can), "--table", "--table-height", "0.0", "--out", str(out)]) == 2
    assert "inside the table" in one_line_error(capsys) and not out.exists()
    poses = torch.tensor([HOLDS])
    GraspSet(poses, torch.zeros(1, dtype=torch.long), [_ref(can)], info={"table": Table().to_info(-0.055)}).save(out)
    assert main(["eval", str(out), "--table-height", "-0.06"]) == 2
    assert "--table-height needs --table" in one_line_error(capsys)
    assert main(["eval", str(out), "--protocol", "v2"]) == 2  # the file's table: v2 has no tabletop variant
    assert "staged protocol" in one_line_error(capsys)
    assert main(["export", str(out), "--out", str(tmp_path / "d"), "--table"]) == 2
    assert "--table is for --format json or npz" in one_line_error(capsys)


def _ref(can: Path):
    from evograsp.data.format import ObjectRef

    return ObjectRef("can", str(can))


def test_without_a_table_the_sampler_s_terms_are_untouched():
    """The table terms are additive: with no table the guidance and projection energies are v3's own."""
    from evograsp.sampling.guidance import PhysicsGuidance
    from evograsp.sampling.projection import projection_energy

    hand = load_hand(n_surface=128)
    pose = make_pose(torch.tensor([[0.0, 0.0, -0.05]]), torch.eye(3)[None], torch.zeros(1, 24))

    def distance(p):
        return p.norm(dim=-1) - 0.03

    g = PhysicsGuidance(hand)
    low = torch.tensor([0.5])  # a plane above the whole hand: every point under it
    assert torch.equal(g.energy(pose, distance), g.energy(pose, distance, None))
    assert g.energy(pose, distance, low) > g.energy(pose, distance)
    e0 = projection_energy(hand, pose, distance, sparse=False)
    assert torch.equal(e0, projection_energy(hand, pose, distance, sparse=False, table=None))
    assert projection_energy(hand, pose, distance, sparse=False, table=low) > e0
    assert np.isfinite(e0.item())
