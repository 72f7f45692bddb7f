"""Networks and checkpoints: save/load, fp16 storage, bad checkpoints, attention grouping, encoder cost."""

from __future__ import annotations

import json

import pytest
import torch
import trimesh

from evograsp.errors import InputError
from evograsp.models import GraspModel, ModelConfig
from evograsp.models.denoiser import is_grouped
from evograsp.models.encoder import PointIndex, build_point_index, farthest_point_indices, knn_indices
from evograsp.models.grasp_model import ObjectBatch
from evograsp.objects import object_from_mesh
from evograsp.sampling import GraspSampler
from tiny import tiny_config, tiny_model


def _inputs(cfg: ModelConfig, n_obj: int = 2, per: int = 3, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    pts = torch.randn(n_obj, cfg.encoder.num_points, 3, generator=g) * 0.05
    nrm = torch.nn.functional.normalize(torch.randn(n_obj, cfg.encoder.num_points, 3, generator=g), dim=-1)
    index = PointIndex.stack([build_point_index(p, cfg.encoder) for p in pts])
    batch = ObjectBatch(torch.cat([pts, nrm], -1), torch.zeros(n_obj, 3), index)
    x = torch.randn(n_obj * per, 33, generator=g)
    t = torch.randint(0, 100, (n_obj * per,), generator=g)
    idx = torch.arange(n_obj).repeat_interleave(per)
    return batch, x, t, idx


def test_save_load_roundtrip_is_exact(tmp_path):
    m = tiny_model()
    batch, x, t, idx = _inputs(m.config)
    with torch.no_grad():
        ref = m(x, t, m.encode(batch), idx)
    m.save_pretrained(tmp_path / "m")
    assert json.loads((tmp_path / "m" / "config.json").read_text())["kind"] == "teacher"
    m2 = GraspModel.from_pretrained(tmp_path / "m")
    with torch.no_grad():
        out = m2(x, t, m2.encode(batch), idx)
    assert torch.equal(ref, out)


def test_fp16_storage_halves_size_and_stays_close(tmp_path):
    m = tiny_model()
    m.save_pretrained(tmp_path / "f32")
    m.save_pretrained(tmp_path / "f16", dtype=torch.float16)
    s32 = (tmp_path / "f32" / "model.safetensors").stat().st_size
    s16 = (tmp_path / "f16" / "model.safetensors").stat().st_size
    assert s16 < 0.6 * s32
    batch, x, t, idx = _inputs(m.config)
    m2 = GraspModel.from_pretrained(tmp_path / "f16")
    assert next(m2.parameters()).dtype == torch.float32
    with torch.no_grad():
        assert torch.allclose(m(x, t, m.encode(batch), idx), m2(x, t, m2.encode(batch), idx), atol=5e-3)


def test_checkpoint_of_another_config_is_refused(tmp_path):
    tiny_model().save_pretrained(tmp_path / "m")
    other = tiny_config().to_dict()
    other["denoiser"]["width"] = 48
    (tmp_path / "m" / "config.json").write_text(json.dumps(other))
    with pytest.raises(InputError, match=r"do not match config\.json"):
        GraspModel.from_pretrained(tmp_path / "m")


def test_truncated_safetensors_is_refused(tmp_path):
    tiny_model().save_pretrained(tmp_path / "m")
    w = tmp_path / "m" / "model.safetensors"
    w.write_bytes(w.read_bytes()[: w.stat().st_size // 2])
    with pytest.raises(InputError, match="truncated"):
        GraspModel.from_pretrained(tmp_path / "m")


def test_missing_folder_and_bad_config(tmp_path):
    with pytest.raises(InputError, match="not a model folder"):
        GraspModel.from_pretrained(tmp_path)
    tiny_model().save_pretrained(tmp_path / "m")
    (tmp_path / "m" / "config.json").write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        GraspModel.from_pretrained(tmp_path / "m")


def test_grouped_attention_equals_per_grasp_attention():
    m = tiny_model()
    batch, x, t, idx = _inputs(m.config, n_obj=3, per=4)
    assert is_grouped(idx, 3) and not is_grouped(idx.flip(0), 3)
    perm = torch.randperm(len(x), generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        tokens = m.encode(batch)
        a = m(x, t, tokens, idx)
        b = m(x[perm], t[perm], tokens, idx[perm])  # not grouped: per-grasp gather path
    assert torch.allclose(a[perm], b, atol=1e-5)


def test_point_index_is_rotation_invariant_and_fps_spreads():
    g = torch.Generator().manual_seed(0)
    pts = torch.randn(500, 3, generator=g)
    idx = farthest_point_indices(pts, 50)
    assert len(set(idx.tolist())) == 50
    q, _ = torch.linalg.qr(torch.randn(3, 3, generator=g))
    assert torch.equal(idx, farthest_point_indices(pts @ q.T, 50))
    nn = knn_indices(pts[:5], pts, 3)
    assert torch.equal(nn[:, 0], torch.arange(5))  # each point is its own nearest neighbour


def test_sampling_encodes_each_object_once_however_many_grasps_and_steps():
    # The object encoder is the costly part of conditioning: the real sampling path must run it once per
    # object per call, not once per grasp or per step; the denoiser runs once per step over all grasps.
    model = tiny_model("consistency")
    encoded, denoised = [], []
    model.encoder.register_forward_hook(lambda mod, inp, out: encoded.append(out.shape[0]))
    model.denoiser.register_forward_hook(lambda mod, inp, out: denoised.append(out.shape[0]))
    objs = [
        object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.08)), "box"),
        object_from_mesh(trimesh.creation.icosphere(3, 0.04), "ball"),
    ]
    result = GraspSampler.raw(model).sample(objs, 5, steps=4, guided=True, seed=0)
    assert len(result.poses) == 10
    assert sum(encoded) == 2 and denoised == [10] * 4


def test_every_hand_ships_a_teacher_and_a_consistency_model_of_that_hand():
    from evograsp.hand.registry import HAND_NAMES, get_hand
    from evograsp.models.shipped import SHIPPED, shipped_model_path

    for hand in HAND_NAMES:
        for kind in SHIPPED:
            path = shipped_model_path(kind, hand=hand)
            model = GraspModel.from_pretrained(path)
            assert (model.config.hand, model.config.kind) == (hand, kind)
            assert model.config.denoiser.pose_dim == get_hand(hand).pose_dim
            assert f"**Hand**: {hand}" in (path / "MODEL_CARD.md").read_text()
