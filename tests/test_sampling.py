"""Guided and unguided sampling: determinism, shapes, joint limits, the guidance rule."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from evograsp.hand import load_hand
from evograsp.objects import object_from_mesh
from evograsp.sampling import GraspSampler, PhysicsGuidance
from tiny import tiny_model


def _obj():
    return object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.08)), "box")


def test_same_seed_same_grasps_and_limits_respected():
    obj = _obj()
    s = GraspSampler.raw(tiny_model("consistency"))
    a = s.sample(obj, 6, steps=4, guided=True, seed=3)
    b = s.sample(obj, 6, steps=4, guided=True, seed=3)
    c = s.sample(obj, 6, steps=4, guided=True, seed=4)
    assert torch.equal(a.poses, b.poses) and not torch.equal(a.poses, c.poses)
    assert a.poses.shape == (6, 33) and a.trajectory.shape == (5, 6, 33) and a.timesteps == [99, 74, 49, 24]
    hand = load_hand()
    assert (a.poses[:, 9:] >= hand.joint_lower - 1e-6).all() and (a.poses[:, 9:] <= hand.joint_upper + 1e-6).all()
    assert torch.isfinite(a.poses).all()


def test_teacher_samples_with_ddpm_and_ddim():
    obj = _obj()
    s = GraspSampler.raw(tiny_model("teacher"))
    r = s.sample(obj, 3, steps=10, guided=False, seed=0)
    assert len(r.timesteps) == 10 and r.trajectory.shape == (11, 3, 33)
    r2 = s.sample(obj, 3, steps=10, guided=False, seed=0, solver="ddim")
    assert not torch.equal(r.poses, r2.poses)


def test_several_objects_in_one_call_each_conditioned_on_its_own():
    s = GraspSampler.raw(tiny_model("consistency"))
    box, ball = _obj(), object_from_mesh(trimesh.creation.icosphere(3, 0.04), "ball")
    r = s.sample([box, ball], 4, steps=2, guided=True, seed=0)
    assert r.obj_index.tolist() == [0] * 4 + [1] * 4
    # unguided, the same seed draws the same noise: in model space (the trajectory, before the centroids)
    # only the network's conditioning tells the blocks apart, so a sampler that conditioned every grasp
    # on one object would give the ball the box's samples
    mixed = s.sample([box, ball], 4, steps=2, guided=False, seed=0).trajectory[-1]
    boxes = s.sample([box, box], 4, steps=2, guided=False, seed=0).trajectory[-1]
    assert torch.equal(mixed[:4], boxes[:4])
    assert not torch.allclose(mixed[4:], boxes[4:], atol=1e-4)


def test_guided_noise_keeps_the_norm_and_descends_the_energy():
    obj = _obj()
    model = tiny_model("consistency")
    hand = load_hand(n_surface=256)
    guide = PhysicsGuidance(hand)
    centroids = obj.points.mean(0).expand(8, 3)

    def to_pose(x):
        return model.normalizer.denormalize(x, centroids)

    x0 = torch.randn(8, 33, generator=torch.Generator().manual_seed(0)) * 0.3
    z = torch.randn(8, 33, generator=torch.Generator().manual_seed(1))
    u = guide.noise(x0, z, to_pose, obj.sdf)
    assert torch.allclose(u.norm(dim=-1), z.norm(dim=-1), atol=1e-4)
    e0 = guide.energy(to_pose(x0), obj.sdf)
    e1 = guide.energy(to_pose(x0 + 1e-3 * u), obj.sdf)
    moved = e0 > 0
    assert moved.any() and (e1[moved] <= e0[moved] + 1e-7).all()


def test_refinement_lowers_the_energy_and_applies_to_guided_sampling_only():
    obj = _obj()
    model = tiny_model("consistency")
    plain = GraspSampler.raw(model)
    polished = GraspSampler.raw(model, refine_steps=10, refine_size=0.01)
    a = plain.sample(obj, 8, steps=4, guided=True, seed=2)
    b = polished.sample(obj, 8, steps=4, guided=True, seed=2)
    # same trajectory up to the last sample, which the refinement moved downhill
    assert torch.equal(a.trajectory[:-1], b.trajectory[:-1]) and not torch.equal(a.poses, b.poses)
    e_a, e_b = (plain.guidance.energy(r.poses, obj.sdf) for r in (a, b))
    assert e_b.mean() < e_a.mean()
    u_a = plain.sample(obj, 8, steps=4, guided=False, seed=2)
    u_b = polished.sample(obj, 8, steps=4, guided=False, seed=2)
    assert torch.equal(u_a.poses, u_b.poses)


def test_oversampling_keeps_the_best_touching_grasps_of_each_object():
    from evograsp.errors import InputError
    from evograsp.objects.sdf import SDFBank
    from evograsp.sampling.projection import rank_key

    objs = [_obj(), object_from_mesh(trimesh.creation.icosphere(3, 0.04), "ball")]
    model = tiny_model("consistency")
    every = GraspSampler.raw(model, project_steps=3).sample(objs, 6, steps=2, seed=5)  # 6 drawn an object
    # the same draws, ranked by the contact gap (the critic's ranking: tests/test_critic.py)
    best = GraspSampler.raw(model, project_steps=3, oversample=2, ranking="contact").sample(objs, 3, steps=2, seed=5)
    assert best.obj_index.tolist() == [0] * 3 + [1] * 3
    assert best.poses.shape == (6, 33) and best.trajectory.shape == (3, 6, 33) and best.noises.shape == (2, 6, 33)
    gap = rank_key(load_hand(), every.poses, SDFBank([o.sdf for o in objs]).bind(every.obj_index))
    for k in range(2):
        rows = torch.arange(6 * k, 6 * k + 6)
        keep = rows[torch.argsort(gap[rows], stable=True)[:3]]  # least gap first
        assert torch.equal(best.poses[3 * k : 3 * k + 3], every.poses[keep])
        assert torch.equal(best.trajectory[:, 3 * k : 3 * k + 3], every.trajectory[:, keep])
    with pytest.raises(InputError, match="oversample"):
        GraspSampler.raw(model, oversample=0)


def test_projection_and_ranking_push_out_of_the_object_as_the_simulator_collides_it():
    from evograsp.objects.sdf import SDFBank
    from evograsp.sampling.projection import project_out, rank_key

    obj = _obj()
    # convex pieces 5 mm proud of the mesh on every side: the simulator would collide this larger box
    big = trimesh.creation.box(obj.mesh.extents + 0.01)
    big.apply_translation(obj.mesh.bounding_box.centroid)
    obj._parts = [(np.asarray(big.vertices), np.asarray(big.faces))]
    model = tiny_model("consistency")
    raw = GraspSampler.raw(model).sample(obj, 4, steps=2, seed=3)
    out = GraspSampler.raw(model, project_steps=5, oversample=2, ranking="contact").sample(obj, 2, steps=2, seed=3)
    drawn = GraspSampler.raw(model, project_steps=5).sample(obj, 4, steps=2, seed=3)
    collision = SDFBank([obj.collision_sdf]).bind(raw.obj_index)
    assert torch.equal(drawn.poses, project_out(load_hand(), raw.poses, collision, 5))
    assert (obj.collision_sdf.values < obj.sdf.values - 0.004).any()  # the pieces' box, not the mesh
    keep = torch.argsort(rank_key(load_hand(), drawn.poses, collision), stable=True)[:2]
    assert torch.equal(out.poses, drawn.poses[keep])


def test_the_default_sampler_is_the_shared_pipeline_and_raw_is_the_network_alone():
    from evograsp.sampling import RAW_SAMPLING, SAMPLING

    model, obj = tiny_model("consistency"), _obj()
    got = GraspSampler(model).sample(obj, 2, seed=4)  # steps, guidance, projection, over-sampling: SAMPLING's
    explicit = GraspSampler.raw(model, project_steps=SAMPLING.project_steps, oversample=SAMPLING.oversample)
    assert torch.equal(got.poses, explicit.sample(obj, 2, steps=SAMPLING.steps, guided=SAMPLING.guided, seed=4).poses)
    assert len(got.timesteps) == SAMPLING.steps and got.guided == SAMPLING.guided
    raw = GraspSampler.raw(model)
    assert raw.config == RAW_SAMPLING and raw.config.is_raw and not GraspSampler(model).config.is_raw
    assert (raw.project_steps, raw.oversample) == (0, 1)
    assert SAMPLING.label("CM") == "CM-4 guided + project 20, best of 3"
    assert RAW_SAMPLING.replace(steps=100).label("teacher DDPM") == "teacher DDPM-100 guided (raw)"
    assert RAW_SAMPLING.replace(steps=1, guided=False).label("CM") == "CM-1 (raw)"
