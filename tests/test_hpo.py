"""HPO: the loss moves log-probabilities the right way, LoRA adapters are exact, the loop resumes."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch
import trimesh

from evograsp.errors import InputError
from evograsp.evolution import (
    AdaptedModel,
    CallablePreference,
    EvolveConfig,
    Evolver,
    LoraSettings,
    Region,
    RegionPreference,
    diffusion_dpo_loss,
    gaussian_kl,
    gaussian_log_ratio,
    hpo_loss,
    load_adapter,
    top_k_preferred,
)
from evograsp.evolution.evolve import adapt_lr
from evograsp.evolution.scoring import (
    pull_distance,
    pull_targets,
    reference_estimates,
    transition_terms,
)
from evograsp.jsonio import read_jsonl
from evograsp.objects import object_from_mesh
from evograsp.objects.sdf import SDFBank
from evograsp.physics.terms import penetration_mm
from evograsp.sampling import GraspSampler
from tiny import tiny_model


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    path = tmp_path_factory.mktemp("cm") / "cm"
    tiny_model("consistency").save_pretrained(path)
    return path


@pytest.fixture(scope="module")
def obj():
    return object_from_mesh(trimesh.creation.box((0.06, 0.05, 0.08)), "box")


def test_log_ratio_closed_form_matches_gaussian_densities():
    g = torch.Generator().manual_seed(0)
    x, m1, m2 = (torch.randn(5, 33, generator=g) for _ in range(3))
    std = torch.full((5, 33), 0.3)
    d1 = torch.distributions.Normal(m1, std).log_prob(x).sum(-1)
    d2 = torch.distributions.Normal(m2, std).log_prob(x).sum(-1)
    assert torch.allclose(gaussian_log_ratio(x, m1, m2, std), d1 - d2, atol=1e-4)


@pytest.mark.parametrize("kind", ["hpo", "hpo_literal", "dpo"])
def test_loss_gradient_raises_preferred_and_lowers_rejected_log_probs(kind):
    """Toy policy: a learnable mean shift; preferred samples lie on one side, rejected on the other."""
    g = torch.Generator().manual_seed(0)
    ref_mean = torch.zeros(8, 4)
    std = torch.ones(8, 4)
    x = torch.randn(8, 4, generator=g)
    labels = torch.tensor([1, 1, 1, -1, -1, -1, -1, -1])
    x[labels > 0] += 1.0
    x[labels < 0] -= 1.0
    shift = torch.zeros(4, requires_grad=True)
    opt = torch.optim.SGD([shift], lr=0.05)

    def logp():
        return torch.distributions.Normal(ref_mean + shift, std).log_prob(x).sum(-1)

    before = logp().detach()
    for _ in range(20):
        r = gaussian_log_ratio(x, ref_mean + shift, ref_mean, std)
        if kind == "dpo":
            loss = diffusion_dpo_loss(r, labels, beta=1.0, generator=torch.Generator().manual_seed(1))
        else:
            loss = hpo_loss(r, labels, beta=1.0, balance=kind == "hpo")
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = logp().detach()
    assert (after[labels > 0] > before[labels > 0]).all()
    assert (after[labels < 0] < before[labels < 0]).all()


def test_clip_is_a_trust_region():
    r = torch.tensor([5.0, -5.0], requires_grad=True)
    hpo_loss(r, torch.tensor([1, -1]), beta=1.0, clip=1.0).backward()
    assert torch.equal(r.grad, torch.zeros(2))  # beyond the clip: no push
    assert hpo_loss(torch.tensor([0.0]), torch.tensor([1]), beta=1.0) > 0


def test_kl_penalty_is_the_gaussian_kl_and_pulls_a_drifted_policy_back():
    g = torch.Generator().manual_seed(0)
    m, m_ref = torch.randn(4, 33, generator=g), torch.randn(4, 33, generator=g)
    std = torch.full((4, 33), 0.5)
    expected = torch.distributions.kl_divergence(
        torch.distributions.Normal(m, std), torch.distributions.Normal(m_ref, std)
    ).sum(-1)
    assert torch.allclose(gaussian_kl(m, m_ref, std), expected, atol=1e-4)
    assert torch.equal(gaussian_kl(m_ref, m_ref, std), torch.zeros(4))
    # far beyond the clip the preference term is silent, the penalty is not: it points back to the reference
    shift = torch.full((1, 33), 3.0, requires_grad=True)
    x = torch.zeros(1, 33)
    r = gaussian_log_ratio(x, shift, torch.zeros(1, 33), torch.ones(1, 33))
    (
        hpo_loss(r, torch.tensor([1]), beta=1.0, clip=2.0)
        + gaussian_kl(shift, torch.zeros(1, 33), torch.ones(1, 33)).mean()
    ).backward()
    assert (shift.grad > 0).all()  # gradient descent lowers the shift


def test_lora_with_b_zero_equals_base_and_adapter_roundtrip(base, obj, tmp_path):
    from evograsp.models import GraspModel

    plain = GraspModel.from_pretrained(base)
    adapted = AdaptedModel(GraspModel.from_pretrained(base), base, LoraSettings(rank=4, alpha=4, dropout=0.0))
    assert adapted.trainable_parameters()
    a = GraspSampler.raw(plain).sample(obj, 4, steps=2, guided=False, seed=0)
    b = GraspSampler.raw(adapted.model).sample(obj, 4, steps=2, guided=False, seed=0)
    assert torch.equal(a.poses, b.poses)  # B = 0 at init: exactly the base model
    with torch.no_grad():
        for p in adapted.trainable_parameters():
            p.add_(torch.randn_like(p) * 0.05)
    c = GraspSampler.raw(adapted.model).sample(obj, 4, steps=2, guided=False, seed=0)
    assert not torch.equal(a.poses, c.poses)
    with adapted.reference():
        d = GraspSampler.raw(adapted.model).sample(obj, 4, steps=2, guided=False, seed=0)
    assert torch.equal(a.poses, d.poses)  # adapter disabled = the reference policy
    adapted.save(tmp_path / "ad")
    assert (tmp_path / "ad" / "adapter_config.json").is_file() and (
        tmp_path / "ad" / "adapter_model.safetensors"
    ).is_file()
    loaded = load_adapter(base, tmp_path / "ad")
    e = GraspSampler.raw(loaded.model).sample(obj, 4, steps=2, guided=False, seed=0)
    assert torch.equal(c.poses, e.poses)
    merged = adapted.export_merged(tmp_path / "merged")
    f = GraspSampler.raw(GraspModel.from_pretrained(merged)).sample(obj, 4, steps=2, guided=False, seed=0)
    assert torch.allclose(c.poses, f.poses, atol=1e-4)


def test_adapter_of_another_base_is_refused(base, tmp_path):
    from evograsp.models import GraspModel

    adapted = AdaptedModel(GraspModel.from_pretrained(base), base)
    adapted.save(tmp_path / "ad")
    other = tmp_path / "other"
    tiny_model("consistency", seed=5).save_pretrained(other)
    with pytest.raises(InputError, match="another base model"):
        load_adapter(other, tmp_path / "ad")


def test_log_ratio_is_zero_at_the_reference_and_scores_the_next_sample(base, obj):
    from evograsp.models import GraspModel

    adapted = AdaptedModel(GraspModel.from_pretrained(base), base)
    res = GraspSampler.raw(adapted.model).sample(obj, 6, steps=4, guided=True, seed=0)
    tokens = adapted.model.encode(GraspSampler.raw(adapted.model).objects([obj]))
    r = transition_terms(adapted, tokens, res.obj_index, res.trajectory, res.timesteps, 1).log_ratio
    assert torch.allclose(r, torch.zeros_like(r))
    with torch.no_grad():
        for p in adapted.trainable_parameters():
            p.add_(torch.randn_like(p) * 0.05)
    r1 = transition_terms(adapted, tokens, res.obj_index, res.trajectory, res.timesteps, 1).log_ratio
    traj = res.trajectory.clone()
    traj[2] += 0.5  # changing the *next* sample changes the score
    r2 = transition_terms(adapted, tokens, res.obj_index, traj, res.timesteps, 1).log_ratio
    assert not torch.allclose(r1, r2)
    # the endpoint target scores √ᾱ_s x_0 under the same Gaussian: the next sample replaced by it
    from evograsp.schedulers import ConsistencyScheduler

    cfg = adapted.model.config
    a_s = ConsistencyScheduler(cfg.schedule, cfg.consistency).alpha_bar(res.timesteps[2], res.trajectory[1])
    moved = res.trajectory.clone()
    moved[2] = a_s.sqrt() * res.trajectory[-1]
    r_end = transition_terms(adapted, tokens, res.obj_index, res.trajectory, res.timesteps, 1, "endpoint").log_ratio
    assert torch.allclose(r_end, transition_terms(adapted, tokens, res.obj_index, moved, res.timesteps, 1).log_ratio)
    assert not torch.allclose(r_end, r1)
    with pytest.raises(InputError):
        EvolveConfig(target="final")


@pytest.mark.slow
def test_moving_reference_scores_against_the_policy_at_the_rounds_start(base, obj, tmp_path):
    from evograsp.models import GraspModel

    adapted = AdaptedModel(GraspModel.from_pretrained(base), base, LoraSettings(dropout=0.0))
    with torch.no_grad():
        for p in adapted.trainable_parameters():
            p.add_(torch.randn_like(p) * 0.05)  # an adapter that has already learnt something
    res = GraspSampler.raw(adapted.model).sample(obj, 6, steps=4, guided=True, seed=0)
    tokens = adapted.model.encode(GraspSampler.raw(adapted.model).objects([obj]))
    args = (adapted, tokens, res.obj_index, res.trajectory, res.timesteps, 1)
    base_r, base_kl = transition_terms(*args)[:2]
    assert base_kl.min() > 0 and not torch.allclose(base_r, torch.zeros_like(base_r))
    prev = reference_estimates(*args, adapted=True).mean
    r, kl = transition_terms(*args, "next", prev)[:2]
    assert torch.allclose(r, torch.zeros_like(r), atol=1e-6) and torch.allclose(kl, torch.zeros_like(kl), atol=1e-9)
    assert torch.allclose(transition_terms(*args, "next", reference_estimates(*args).mean).log_ratio, base_r)
    # in the loop: each round starts at zero KL from its reference, so the logged KL is that round's step
    pref = CallablePreference(lambda o, p: torch.where(p[:, 0] > 0, 1, -1))
    cfg = EvolveConfig(rounds=2, num=16, steps=2, lr=3e-3, lr_max=1e-2, guided=False, reference="previous", kl=0.0)
    recs = Evolver(base, [obj], pref, cfg, tmp_path / "prev").run()
    fixed = Evolver(
        base, [obj], pref, EvolveConfig(**{**cfg.to_dict(), "reference": "base", "lora": cfg.lora}), tmp_path / "base"
    ).run()
    assert recs[1]["loss"] == pytest.approx(fixed[1]["loss"])  # round 1: the policy at its start is the base
    assert recs[2]["loss"] != pytest.approx(fixed[2]["loss"])
    assert recs[1]["pref_accuracy"] > 0.8
    with pytest.raises(InputError):
        EvolveConfig(reference="ema")
    with pytest.raises(InputError):
        EvolveConfig(kl=-0.1)


def test_top_k_rule_and_region_parsing():
    success = torch.tensor([True, True, False, True, True, True, True])
    pen = torch.tensor([3.0, 1.0, 0.0, 2.0, 5.0, 0.5, 4.0])
    lab = top_k_preferred(success, pen, 3)
    assert lab.tolist() == [-1, 1, -1, 1, -1, 1, -1]
    # the other successful grasps left out of the loss: only the failure stays not preferred
    assert top_k_preferred(success, pen, 3, rest=0).tolist() == [0, 1, -1, 1, 0, 1, 0]
    assert Region.parse("sphere:0,0,0.05,0.02").contains(torch.tensor([[0.0, 0.0, 0.06]])).item()
    assert not Region.parse("box:0,0,0,0.1,0.1,0.1").contains(torch.tensor([[-0.01, 0.0, 0.0]])).item()
    for bad in ("sphere:1,2", "box:0,0,0,-1,1,1", "cone:1,2,3", "sphere:a,b,c,d"):
        with pytest.raises(InputError):
            Region.parse(bad)


def test_adaptive_lr():
    cfg = EvolveConfig(lr=1e-4, lr_min=1e-5, lr_max=2e-4, lr_rule="paper")
    assert adapt_lr(1e-4, 0.5, 0.4, cfg) == pytest.approx(1e-4 * cfg.lr_down)
    assert adapt_lr(1e-4, 0.3, 0.4, cfg) == pytest.approx(1.4e-4)
    assert adapt_lr(1.9e-4, 0.3, 0.4, cfg) == pytest.approx(2e-4)
    assert adapt_lr(1e-4, None, 0.4, cfg) == 1e-4
    # with n grasps behind each rate, a change within one standard error of the difference is noise
    assert adapt_lr(1e-4, 0.5, 0.4, cfg, n=32) == 1e-4  # ±0.12 on 32 grasps
    assert adapt_lr(1e-4, 0.5, 0.4, cfg, n=400) == pytest.approx(1e-4 * cfg.lr_down)  # ±0.035
    assert adapt_lr(1e-4, 0.2, 0.4, cfg, n=32) == pytest.approx(1.4e-4)
    # the headroom rule (the default): lr_max × the share of the batch that missed the goal, whatever
    # the previous rate, within [lr_min, lr_max]
    room = EvolveConfig(lr_min=1e-5, lr_max=2e-4)
    assert room.lr_rule == "headroom"
    assert adapt_lr(1e-4, 0.25, 0.9, room) == pytest.approx(1.5e-4)
    assert adapt_lr(1e-4, 0.25, None, room, n=32) == pytest.approx(1.5e-4)
    assert adapt_lr(1e-4, 1.0, 0.5, room) == pytest.approx(1e-5) and adapt_lr(1e-4, 0.0, 0.5, room) == 2e-4
    assert adapt_lr(1e-4, None, 0.4, room) == 1e-4  # no goal rate: unchanged
    assert adapt_lr(1e-4, 0.25, 0.9, room, scale=0.5) == pytest.approx(0.75e-4)  # after one collapse
    with pytest.raises(InputError, match="lr_rule"):
        EvolveConfig(lr_rule="cosine")
    with pytest.raises(InputError):
        EvolveConfig(steps=1)


def test_evolve_loop_learns_a_preference_and_resumes(base, obj, tmp_path):
    # prefer grasps whose hand root lies on the +x side: a learnable, cheap rule
    pref = CallablePreference(lambda o, p: torch.where(p[:, 0] > 0, 1, -1))
    cfg = EvolveConfig(rounds=2, num=16, steps=2, lr=3e-3, lr_max=1e-2, guided=False)
    recs = Evolver(base, [obj], pref, cfg, tmp_path).run()
    assert [r["round"] for r in recs] == [0, 1, 2]
    assert (tmp_path / "rounds" / "round_002" / "adapter" / "adapter_model.safetensors").is_file()
    assert (tmp_path / "evolution.png").is_file()
    # resume: a new Evolver continues at round 3 from the saved adapter
    ev = Evolver(
        base, [obj], pref, EvolveConfig(rounds=3, num=16, steps=2, lr=3e-3, lr_max=1e-2, guided=False), tmp_path
    )
    assert ev.next_round == 3
    ev.run()
    lines = read_jsonl(tmp_path / "evolve.jsonl")
    assert [r["round"] for r in lines] == [0, 1, 2, 3]
    # after the first update (θ = reference before it) the implicit reward ranks preferred grasps first
    assert lines[1]["pref_accuracy"] > 0.8
    # resuming with other settings would mix two configurations in one run: refused, nothing touched
    with pytest.raises(InputError, match=r"pull 0\.5 → 0\.0"):
        Evolver(
            base,
            [obj],
            pref,
            EvolveConfig(rounds=4, num=16, steps=2, lr=3e-3, lr_max=1e-2, guided=False, pull=0.0),
            tmp_path,
        )
    assert len((tmp_path / "evolve.jsonl").read_text().splitlines()) == 4
    # a run stopped after its round-0 evaluation, before any round finished, is held to its settings too
    Evolver(base, [obj], pref, EvolveConfig(rounds=0, num=16, steps=2, guided=False), tmp_path / "r0").run()
    with pytest.raises(InputError, match="eval_num 32 → 8"):
        Evolver(base, [obj], pref, EvolveConfig(rounds=1, num=16, steps=2, guided=False, eval_num=8), tmp_path / "r0")


def test_region_preference_never_prefers_touching_grasps(obj):
    class AllGood:
        name = "all"

        def __call__(self, o, poses):
            from evograsp.evolution.preferences import Labels

            return Labels(torch.ones(len(poses), dtype=torch.long))

    from evograsp.hand import load_hand
    from evograsp.pose import make_pose

    hand = load_hand()
    # hand far away vs hand wrapped through the object: only the second touches a region covering the box
    far = make_pose(torch.tensor([[0.0, 0.0, 1.0]]), torch.eye(3)[None], torch.zeros(1, 24))
    near = make_pose(-(torch.tensor([0.0, 0.0, 0.33]))[None], torch.eye(3)[None], torch.zeros(1, 24))
    poses = torch.cat([far, near])
    src = RegionPreference(Region.parse("box:-0.1,-0.1,-0.1,0.1,0.1,0.1"), AllGood())
    labels = src(obj, poses)
    assert labels.labels.tolist() == [1, -1] and labels.info["touching"].tolist() == [False, True]
    assert labels.goal.tolist() == [True, False] and labels.goal_rate == 0.5  # the goal: not touching
    assert hand.surface_points(near).shape[1] == 2048
    # with the shake test as the base (top 1 here), a touching grasp is not preferred even when it passes
    # and has the lowest penetration; a passing grasp that avoids the region beyond the top k is left
    # out by default (rest=0), whatever the base's own rule for the rest, or not preferred (rest=-1)
    from evograsp.evolution import SimPreference
    from evograsp.evolution.preferences import Labels

    class AllPass(SimPreference):
        def __call__(self, o, poses):
            return Labels(
                torch.zeros(len(poses), dtype=torch.long),
                torch.ones(len(poses), dtype=torch.bool),
                {"pen_mm": torch.tensor([1.0, 0.5, 2.0])},
            )

    far2 = make_pose(torch.tensor([[0.0, 0.0, 1.2]]), torch.eye(3)[None], torch.zeros(1, 24))
    poses = torch.cat([far, near, far2])
    box = Region.parse("box:-0.1,-0.1,-0.1,0.1,0.1,0.1")
    for base_rest in (-1, 0):
        assert RegionPreference(box, AllPass(top_k=1, rest=base_rest))(obj, poses).labels.tolist() == [1, -1, 0]
    got = RegionPreference(box, AllPass(top_k=1))(obj, poses)
    # all three hold, but the goal (what the adaptive learning rate follows) is holding without touching
    assert got.success_rate == 1.0 and got.goal.tolist() == [True, False, True]
    assert RegionPreference(box, AllPass(top_k=1), rest=-1)(obj, poses).labels.tolist() == [1, -1, -1]
    with pytest.raises(InputError):
        RegionPreference(box, rest=1)
    # a sample of two objects (interleaved): every per-grasp array is joined in sample order, the
    # touching share too (the round's log reports it)
    from types import SimpleNamespace

    from evograsp.evolution.feedback import label_sample

    sample = SimpleNamespace(poses=torch.cat([far, far, near, near]), obj_index=torch.tensor([0, 1, 0, 1]))
    joined = label_sample(RegionPreference(box, AllGood()), [obj, obj], sample)
    assert joined.info["touching"].tolist() == [False, False, True, True]
    assert joined.labels.tolist() == [1, 1, -1, -1] and joined.goal.tolist() == [True, True, False, False]


def test_evolution_is_reproducible_whatever_the_global_rng(base, obj, tmp_path):
    # LoRA's initial A and its dropout come from torch's global generator: the loop must seed them itself
    pref = CallablePreference(lambda o, p: torch.where(p[:, 0] > 0, 1, -1))
    cfg = EvolveConfig(rounds=2, num=8, steps=2, lr=3e-3, lr_max=1e-2, guided=False)
    logs = []
    for k in (1, 2):
        torch.manual_seed(k)
        Evolver(base, [obj], pref, cfg, tmp_path / str(k), evaluator=None).run()
        logs.append(
            [
                (r["loss"], r["max_abs_log_ratio"])
                for r in read_jsonl(tmp_path / str(k) / "evolve.jsonl")
                if r["round"] > 0
            ]
        )
    assert logs[0] == logs[1] and len(logs[0]) == 2
    state = torch.random.get_rng_state()
    torch.manual_seed(3)
    expected = torch.rand(1)
    torch.manual_seed(3)
    Evolver(base, [obj], pref, EvolveConfig(rounds=1, num=8, steps=2, guided=False), tmp_path / "3", evaluator=None)
    assert torch.equal(torch.rand(1), expected)  # and the caller's generator is left as it was
    torch.random.set_rng_state(state)


@pytest.mark.slow
def test_replay_reuses_earlier_rounds_and_resumes_exactly(base, obj, tmp_path):
    pref = CallablePreference(lambda o, p: torch.where(p[:, 0] > 0, 1, -1))
    cfg = EvolveConfig(rounds=3, num=8, steps=2, lr=3e-3, lr_max=1e-2, guided=False, replay=2)
    whole = Evolver(base, [obj], pref, cfg, tmp_path / "whole", evaluator=None).run()
    assert [r.get("replayed") for r in whole] == [None, 0, 1, 2]
    # interrupted after round 2, resumed: round 3 replays rounds 1 and 2 from disk and learns the same
    Evolver(
        base,
        [obj],
        pref,
        EvolveConfig(**{**cfg.to_dict(), "rounds": 2, "lora": cfg.lora}),
        tmp_path / "cut",
        evaluator=None,
    ).run()
    resumed = Evolver(base, [obj], pref, cfg, tmp_path / "cut", evaluator=None).run()
    assert resumed[-1]["replayed"] == 2
    assert [r["loss"] for r in resumed[1:]] == [r["loss"] for r in whole[1:]]
    for bad in ({"replay": -1}, {"eval_num": 0}, {"n_ft": 0}):
        with pytest.raises(InputError):
            EvolveConfig(**bad)


def test_held_out_seeds_are_fixed_unless_reseeded(base, obj, tmp_path):
    seen = []

    def evaluator(o, poses):
        seen.append(poses.clone())
        return {"suc6": torch.zeros(len(poses))}

    pref = CallablePreference(lambda o, p: torch.where(p[:, 0] > 0, 1, -1))
    for reseed in (False, True):
        seen.clear()
        cfg = EvolveConfig(rounds=1, num=4, eval_num=4, steps=2, lr=0.0, lr_min=0.0, guided=False, eval_reseed=reseed)
        Evolver(base, [obj], pref, cfg, tmp_path / str(reseed), evaluator).run()
        assert torch.allclose(seen[0], seen[1]) != reseed  # lr 0: only the seeds can change the sample


def test_seeds_never_collide_and_the_held_out_ones_ignore_the_run_seed():
    from evograsp.evolution.seeds import HELD_OUT_SEED, Draw, held_out_seed, seed_for

    # the arithmetic this replaced gave run seed 1's round 1 the seed of run seed 0's round 8
    drawn = [seed_for(s, d, r) for s in range(4) for d in Draw for r in range(12)]
    assert len(set(drawn)) == len(drawn) and all(0 <= x < 2**63 for x in drawn)
    # a function of (seed, draw, round) alone: the same in a fresh process, and pinned, since every
    # recorded run's grasps follow from these values
    code = "from evograsp.evolution.seeds import Draw, seed_for; print(seed_for(3, Draw.PROPOSAL, 2))"
    fresh = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert int(fresh) == seed_for(3, Draw.PROPOSAL, 2) == 6976576523560874081
    assert seed_for(0, Draw.ADAPTER) == 5769891174451087230
    assert HELD_OUT_SEED not in drawn
    assert held_out_seed(0) == held_out_seed(5) == HELD_OUT_SEED  # fixed: the same every round and every run
    reseeded = [held_out_seed(r, reseed=True) for r in range(12)]
    assert len(set(reseeded)) == 12 and not set(reseeded) & set(drawn)


def test_held_out_sample_is_the_same_whatever_the_run_seed(base, obj, tmp_path):
    seen = []

    def evaluator(o, poses):
        seen.append(poses.clone())
        return {"suc6": torch.zeros(len(poses))}

    pref = CallablePreference(lambda o, p: torch.where(p[:, 0] > 0, 1, -1))
    for seed in (0, 1):
        cfg = EvolveConfig(rounds=0, num=4, eval_num=4, steps=2, guided=False, seed=seed)
        Evolver(base, [obj], pref, cfg, tmp_path / str(seed), evaluator).run()
    assert len(seen) == 2 and torch.equal(
        seen[0], seen[1]
    )  # round 0: the base model (B = 0) on the held-out seed, whatever --seed
    ev = Evolver(base, [obj], pref, EvolveConfig(rounds=1, num=4, steps=2, seed=1), tmp_path / "p")
    assert ev.proposal_seed(1) != Evolver(
        base, [obj], pref, EvolveConfig(rounds=1, num=4, steps=2, seed=0), tmp_path / "q"
    ).proposal_seed(8)


def test_exploration_changes_only_the_training_rounds_sampling(base, obj, tmp_path):
    from evograsp.models import GraspModel
    from evograsp.sampling import GraspSampler

    pref = CallablePreference(lambda o, p: torch.where(p[:, 0] > 0, 1, -1))
    ev = Evolver(base, [obj], pref, EvolveConfig(rounds=1, num=4, steps=2, explore=0.0), tmp_path / "e")
    plain = GraspSampler.raw(GraspModel.from_pretrained(base))
    proposal = ev.propose(1).poses
    seed = ev.proposal_seed(1)
    # λ = 0 keeps all of each step's noise: the unguided sample of the same seed, not the guided one
    assert torch.equal(proposal, plain.sample(obj, 4, 2, guided=False, seed=seed).poses)
    assert not torch.allclose(proposal, plain.sample(obj, 4, 2, guided=True, seed=seed).poses)
    assert ev.sampler.guidance.strength == 1.0  # the held-out sampling stays guided as configured
    same = Evolver(base, [obj], pref, EvolveConfig(rounds=1, num=4, steps=2, explore=None), tmp_path / "g")
    assert same.explorer is same.sampler
    with pytest.raises(InputError):
        EvolveConfig(explore=1.5)


def test_adaptive_lr_follows_the_sources_goal(base, obj, tmp_path):
    from evograsp.evolution.preferences import Labels

    class Goal:  # every grasp holds; the share meeting the goal rises from round 1 to round 2
        name = "goal"
        calls = 0

        def __call__(self, o, poses):
            self.calls += 1
            n = len(poses)
            goal = torch.arange(n) < (n // 4 if self.calls == 1 else 3 * n // 4)
            return Labels(torch.where(goal, 1, -1), torch.ones(n, dtype=torch.bool), {}, goal=goal)

    cfg = EvolveConfig(rounds=2, num=8, steps=2, lr=1e-3, lr_max=1e-2, guided=False, lr_rule="paper")
    recs = Evolver(base, [obj], Goal(), cfg, tmp_path).run()
    assert [r["goal_rate"] for r in recs[1:]] == [0.25, 0.75] and [r["suc6"] for r in recs[1:]] == [1.0, 1.0]
    state = json.loads((tmp_path / "rounds" / "round_002" / "state.json").read_text())
    assert state["lr"] == pytest.approx(1e-3 * cfg.lr_down)  # success flat, goal up (beyond the band): lowered
    # the headroom rule: each round's next lr from its own batch's goal rate, not its success
    room = EvolveConfig(rounds=2, num=8, steps=2, lr=1e-3, lr_max=1e-2, guided=False)
    recs = Evolver(base, [obj], Goal(), room, tmp_path / "headroom").run()
    state = json.loads((tmp_path / "headroom" / "rounds" / "round_002" / "state.json").read_text())
    assert [r["lr"] for r in recs[1:]] == pytest.approx([1e-3, 1e-2 * 0.75])
    assert state["lr"] == pytest.approx(1e-2 * 0.25)


def test_command_line_defaults_are_the_settings_and_load_no_torch():
    import subprocess
    import sys

    code = (
        "import sys, evograsp.cli, evograsp.evolution.config\n"
        "from evograsp.commands import evolve_cmd\n"
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False"]  # the settings and the CLI's option table import without torch
    import inspect

    from evograsp.commands.evolve_cmd import evolve

    params = inspect.signature(evolve).parameters
    cfg = EvolveConfig()
    for opt in (
        "rounds",
        "steps",
        "num",
        "beta",
        "n_ft",
        "lr",
        "loss",
        "target",
        "reference",
        "kl",
        "replay",
        "eval_num",
        "seed",
        "mode",
    ):
        assert params[opt].default.default == getattr(cfg, opt), opt


def test_pull_targets_are_own_or_nearest_preferred_grasp_of_the_same_object():
    final = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.9, 0.1], [5.0, 5.0], [0.0, 0.1], [3.0, 3.0], [7.0, 7.0]])
    obj_index = torch.tensor([0, 0, 0, 0, 0, 1, 1])
    labels = torch.tensor([1, 1, -1, -1, 0, -1, -1])
    to = pull_targets(final, obj_index, labels)
    assert torch.equal(to[0], final[0]) and torch.equal(to[1], final[1])  # preferred: their own grasp
    assert torch.equal(to[2], final[1])  # not preferred: the nearest preferred one
    assert torch.equal(to[3], final[1])
    assert to[4].isnan().all()  # unlabelled
    assert to[5:].isnan().all()  # object 1 has no preferred grasp: nothing to pull towards
    est = torch.zeros(7, 2, requires_grad=True)
    d = pull_distance(est, to)
    assert d.item() == pytest.approx((0 + 1 + 1 + 1) / 4)
    d.backward()
    assert est.grad[4:].abs().sum() == 0 and est.grad[1, 0] < 0  # gradient descent moves row 1 towards its target
    assert pull_distance(est, torch.full((7, 2), float("nan"))).item() == 0.0


def test_pull_moves_the_consistency_estimates_towards_the_preferred_grasps(base, obj, tmp_path):
    pref = CallablePreference(lambda o, p: torch.where(p[:, 0] > p[:, 0].median(), 1, -1))
    cfg = EvolveConfig(rounds=1, num=16, steps=2, lr=3e-3, lr_max=1e-2, guided=False, kl=0.0, beta=0.0, pull=1.0)
    ev = Evolver(base, [obj], pref, cfg, tmp_path / "pull")
    res = ev.propose(1)
    labels = ev.label(res)
    tokens = ev.model.model.encode(ev.sampler.objects([obj]))
    to = pull_targets(res.trajectory[-1], res.obj_index, labels.labels)
    with torch.no_grad():
        before = pull_distance(
            transition_terms(ev.model, tokens, res.obj_index, res.trajectory, res.timesteps, 0).estimate, to
        )
    rec = ev.learn(1, res, labels)
    with torch.no_grad():
        after = pull_distance(
            transition_terms(ev.model, tokens, res.obj_index, res.trajectory, res.timesteps, 0).estimate, to
        )
    assert after < before  # β = 0: only the pull acts, and it pulls
    assert rec["pull"] == pytest.approx(float(after), rel=0.5)
    with pytest.raises(InputError):
        EvolveConfig(pull=-1.0)


def test_pull_to_judged_aims_at_the_projected_poses_and_the_batch_keeps_them(base, obj, tmp_path):
    from evograsp.evolution.batch import Batch

    pref = CallablePreference(lambda o, p: torch.where(p[:, 0] > p[:, 0].median(), 1, -1))
    cfg = EvolveConfig(
        rounds=1, num=16, steps=2, lr=3e-3, lr_max=1e-2, guided=False, kl=0.0, beta=0.0, pull=1.0, pull_to="judged"
    )
    ev = Evolver(base, [obj], pref, cfg, tmp_path / "judged")
    res = ev.propose(1)
    labels = ev.label(res)
    judged = ev._judged(res)
    # model space of the judged poses: they map back to the poses the labels were given to
    centroids = ev.sampler.objects([obj]).centroids[res.obj_index]
    back = ev.model.model.normalizer.denormalize(judged, centroids)
    assert torch.allclose(back[:, :3], res.poses[:, :3], atol=1e-5)
    assert torch.allclose(back[:, 9:], res.poses[:, 9:], atol=1e-5)
    tokens = ev.model.model.encode(ev.sampler.objects([obj]))
    to = pull_targets(judged, res.obj_index, labels.labels)

    def distance():
        with torch.no_grad():
            est = transition_terms(ev.model, tokens, res.obj_index, res.trajectory, res.timesteps, 0).estimate
            return float(pull_distance(est, to))

    before = distance()
    ev.learn(1, res, labels)
    assert distance() < before
    saved = Batch.load(ev.folder.round_dir(1) / "batch.safetensors")
    assert torch.equal(saved.judged, judged) and torch.equal(saved.final(judged=True), judged)
    assert torch.equal(saved.final(judged=False), res.trajectory[-1])
    old = Batch(res.trajectory, res.obj_index, labels.labels, list(res.timesteps))  # a batch saved before
    old.save(tmp_path / "old.safetensors")
    assert torch.equal(Batch.load(tmp_path / "old.safetensors").final(judged=True), res.trajectory[-1])
    with pytest.raises(InputError, match="pull_to"):
        EvolveConfig(pull_to="elsewhere")


def drifted_adapter(base) -> AdaptedModel:
    """An adapter moved away from the base network (random LoRA weights, no dropout)."""
    from evograsp.models import GraspModel

    m = AdaptedModel(GraspModel.from_pretrained(base), base, LoraSettings(dropout=0.0))
    with torch.no_grad():
        for i, p in enumerate(m.trainable_parameters()):
            p.copy_(torch.randn(p.shape, generator=torch.Generator().manual_seed(i)) * 0.05)
    return m


def drifted_batch(base, obj):
    """(sample, labelled batch) of 8 unguided 3-step trajectories of a drifted adapter, preferred / not alternating."""
    from evograsp.evolution.batch import Batch

    res = GraspSampler.raw(drifted_adapter(base).model).sample(obj, 8, steps=3, guided=False, seed=0)
    return res, Batch(res.trajectory, res.obj_index, torch.tensor([1, -1] * 4), list(res.timesteps))


def test_anchor_pulls_a_moving_reference_policy_back_to_the_base(base, obj, tmp_path):
    from evograsp.evolution.finetune import finetune

    res, batch = drifted_batch(base, obj)

    def kl_to_base_after(anchor: float) -> tuple[float, float]:
        m = drifted_adapter(base)
        tokens = m.model.encode(GraspSampler.raw(m.model).objects([obj]))
        args = (m, tokens, res.obj_index, res.trajectory, res.timesteps, 0)

        def kl() -> float:
            with torch.no_grad():
                return float(transition_terms(*args).kl.mean())  # against the base network

        before = kl()
        cfg = EvolveConfig(reference="previous", kl=0.0, pull=0.0, beta=0.0, anchor=anchor, depth_tether=0.0, n_ft=5)
        opt = torch.optim.Adam(m.trainable_parameters(), lr=1e-2)
        finetune(m, tokens, opt, [batch], cfg, 1e-2, torch.Generator().manual_seed(0))
        return before, kl()

    before, after = kl_to_base_after(1.0)
    assert after < 0.5 * before  # the tether pulls the drifted policy back towards the base
    assert kl_to_base_after(0.0)[1] == pytest.approx(before, rel=1e-4)  # nothing acts without it
    with pytest.raises(InputError, match="anchor"):
        EvolveConfig(anchor=-1.0)


def test_depth_tether_pulls_estimates_deeper_than_the_base_back(base, obj):
    """``depth_tether``: an estimate's depth beyond the base network's at the same state is penalised and
    falls; off, nothing moves."""
    from evograsp.evolution.finetune import finetune

    res, batch = drifted_batch(base, obj)

    def depth(x: torch.Tensor, obj_index: torch.Tensor) -> torch.Tensor:  # any smooth "depth" in mm
        return 1000.0 * x[:, :3].pow(2).sum(-1)

    def excess_after(tether: float) -> tuple[float, float, bool]:
        m = drifted_adapter(base)
        tokens = m.model.encode(GraspSampler.raw(m.model).objects([obj]))
        args = (m, tokens, res.obj_index, res.trajectory, res.timesteps, 0)

        def excess() -> float:
            with torch.no_grad():
                deep = depth(reference_estimates(*args).f, res.obj_index)
                return float(torch.relu(depth(transition_terms(*args).estimate, res.obj_index) - deep).mean())

        before, weights = excess(), [p.detach().clone() for p in m.trainable_parameters()]
        cfg = EvolveConfig(kl=0.0, pull=0.0, beta=0.0, anchor=0.0, depth_tether=tether, n_ft=5)
        opt = torch.optim.Adam(m.trainable_parameters(), lr=3e-3)
        fit = finetune(m, tokens, opt, [batch], cfg, 3e-3, torch.Generator().manual_seed(0), depth)
        moved = any(not torch.equal(w, p) for w, p in zip(weights, m.trainable_parameters()))
        assert ("depth_excess_mm" in fit) == bool(tether)
        return before, excess(), moved

    before, after, _ = excess_after(1.0)
    assert before > 1.0 and after < 0.5 * before  # the drifted adapter went deeper than the base; pulled back
    assert not excess_after(0.0)[2]  # off (and β = 0): nothing moves
    with pytest.raises(InputError, match="depth_tether"):
        EvolveConfig(depth_tether=-1.0)


def test_depth_measure_is_the_penetration_of_the_poses_it_is_given(base, obj, tmp_path):
    """The depth tether's measure: model-space poses → the physics module's penetration (mm) of the
    same poses, with a gradient."""
    pref = CallablePreference(lambda o, p: torch.where(p[:, 0] > p[:, 0].median(), 1, -1))
    ev = Evolver(base, [obj], pref, EvolveConfig(rounds=1, num=8, steps=2, guided=False), tmp_path / "depth")
    res = ev.propose(1)
    poses = res.poses.clone()
    poses[:, :3] = torch.linspace(-0.05, 0.05, len(poses))[:, None]  # some palms in the box, some beside it
    centroids = ev.sampler.objects([obj]).centroids[res.obj_index]
    x = ev.model.model.normalizer.normalize(poses, centroids).requires_grad_(True)
    d = ev.depth_measure()(x, res.obj_index)
    bound = SDFBank([obj.sdf]).bind(res.obj_index)
    expected = penetration_mm(ev.sampler.hand, ev.model.model.normalizer.denormalize(x.detach(), centroids), bound)
    assert torch.allclose(d.detach(), expected, atol=1e-3) and (expected > 1.0).any() and (expected == 0).any()
    d.sum().backward()
    assert x.grad is not None and x.grad.abs().sum() > 0
