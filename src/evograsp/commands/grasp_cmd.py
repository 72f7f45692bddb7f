"""``evograsp grasp``: generate grasps for any mesh."""

from __future__ import annotations

from pathlib import Path

import typer

from evograsp.evolution.config import MAX_SEED
from evograsp.sampling.defaults import SAMPLING, sampling_defaults

_S = SAMPLING  # the option defaults are the library's own (GraspSampler(model), the demo)


def register(app: typer.Typer) -> None:
    app.command("grasp", help="Generate grasps for a mesh and write a canonical grasp file.")(grasp)


def grasp(
    mesh: Path = typer.Option(..., "--mesh", help="object mesh (obj, stl, ply, glb, gltf, off), metres"),
    out: Path = typer.Option(..., "--out", help="grasp file to write (.safetensors)"),
    num: int = typer.Option(32, "--num", min=1, help="number of grasps"),
    steps: int = typer.Option(
        _S.steps,
        "--steps",
        help="sampling steps (consistency model: 1, 2, 4, 8 are its trained ones; "
        "up to the model's 100 training timesteps)",
    ),
    no_guidance: bool = typer.Option(not _S.guided, "--no-guidance", help="real-time mode: no physics guidance"),
    hand: str = typer.Option(
        "shadow", "--hand", help="the hand to grasp with: shadow, leap or allegro (--model must be that hand's)"
    ),
    model: Path | None = typer.Option(
        None, "--model", help="model folder (default: the --hand's shipped consistency model)"
    ),
    scale: float = typer.Option(1.0, "--scale", help="multiply mesh vertices by this (e.g. 0.001 for millimetres)"),
    seed: int = typer.Option(0, "--seed", min=0, max=MAX_SEED),
    solver: str = typer.Option(_S.solver, "--solver", help="teacher only: ddpm or ddim (auto: ddpm)"),
    refine: int = typer.Option(
        _S.refine_steps,
        "--refine",
        min=0,
        help="physics descent steps on the final guided sample (v1's default was 10)",
    ),
    project: int | None = typer.Option(
        None,
        "--project",
        min=0,
        help=f"steps of the projection out of the object that ends sampling (0: the model's output as is; default: "
        f"the --hand's, {_S.project_steps} unless its description sets its own)",
        show_default=False,
    ),
    oversample: int | None = typer.Option(
        None,
        "--oversample",
        min=1,
        help=f"draw this many grasps per grasp written and keep those --ranking puts first (1: every grasp drawn; "
        f"default: the --hand's, {_S.oversample} unless its description sets its own)",
        show_default=False,
    ),
    ranking: str = typer.Option(
        _S.ranking,
        "--ranking",
        help="what picks the --num of the drawn grasps: critic (the hand's grasp critic), contact (the fingers' gap to "
        "the surface) or auto (the critic where the hand ships one)",
    ),
    critic: Path | None = typer.Option(
        None, "--critic", help="a critic folder (evograsp train critic) to rank with instead of the shipped one"
    ),
    verify: bool = typer.Option(
        False,
        "--verify",
        help="judge the drawn grasps in simulation, best ranked first, until --num have held, and write those that "
        "held first (their verdicts in the file; up to one simulation per drawn grasp: seconds, not a fraction of one)",
    ),
    verify_protocol: str | None = typer.Option(
        None, "--verify-protocol", help="with --verify: the judge's protocol (default: the current one)"
    ),
    workers: int | None = typer.Option(
        None, "--workers", help="with --verify: simulation worker processes (default: one per core)"
    ),
    table: bool = typer.Option(
        False,
        "--table",
        help="a table under the object (normal +z of its frame): the hand stays above it at the pre-grasp, grasp and "
        "squeeze, grasps that do not are dropped, and the file records it for eval, export and view",
    ),
    table_height: float | None = typer.Option(
        None,
        "--table-height",
        help="with --table: its height in the object frame, m (default: the mesh's lowest vertex)",
        show_default=False,
    ),
) -> None:
    import torch

    from evograsp.bounds import check_draws
    from evograsp.data import GraspSet, ObjectRef
    from evograsp.data.table import resolve_table
    from evograsp.hand.registry import get_hand
    from evograsp.models.shipped import load_critic, load_model
    from evograsp.objects import load_object
    from evograsp.paths import check_writable
    from evograsp.sampling import GraspSampler, check_model_hand, check_sampling

    desc = get_hand(hand)  # an unknown hand is one line, before the model loads
    own = sampling_defaults(desc)  # --project and --oversample default to the hand's own
    project = own.project_steps if project is None else project
    oversample = own.oversample if oversample is None else oversample
    check_draws(num, oversample)
    if critic is not None and ranking == "contact":
        from evograsp.errors import InputError

        raise InputError("--critic ranks by a critic: it does not go with --ranking contact")
    if verify or verify_protocol is not None or workers is not None:
        from evograsp.bounds import check_number
        from evograsp.errors import InputError
        from evograsp.sim import get_protocol

        if not verify:
            raise InputError("--verify-protocol and --workers go with --verify")
        verify_protocol = get_protocol(verify_protocol).version  # an unknown protocol is one line, now
        if workers is not None:
            check_number(workers, "--workers", low=1, integer=True)
    tab = resolve_table({}, table, table_height)
    check_writable(out, "--out")
    refine_steps = 0 if no_guidance else refine  # refinement polishes guided samples only
    net = load_model(model, hand=desc.name)
    check_model_hand(net.config, desc)  # another hand's model would write its poses as this hand's
    check_sampling(net.config, steps, solver)  # before the (slower) mesh: a bad option fails at once
    obj = load_object(mesh, scale)
    height = tab.height_for(obj) if tab is not None else None
    config = own.replace(
        steps=steps,
        guided=not no_guidance,
        solver=solver,
        refine_steps=refine_steps,
        project_steps=project,
        oversample=oversample,
        ranking="critic" if critic is not None else ranking,
    )
    judge = None if critic is None else load_critic(critic)
    if judge is not None and judge.config.hand != desc.name:
        from evograsp.errors import InputError

        raise InputError(f"--critic: a {judge.config.hand} critic cannot rank {desc.name} grasps")
    extras, extra_info, dropped = {}, {}, 0
    if verify:
        from evograsp.synth.verify import verified_sample

        v = verified_sample(
            net,
            obj,
            num,
            config,
            seed=seed,
            protocol=verify_protocol,
            table=tab,
            height=height,
            workers=workers,
            critic=judge,
        )
        poses, trajectory, extras = v.poses, v.trajectory.transpose(0, 1).contiguous(), dict(v.verdicts)
        obj_index = torch.zeros(len(poses), dtype=torch.long)
        timesteps, seconds, extra_info["verify"] = v.timesteps, v.sample_seconds, v.info
    else:
        sampler = GraspSampler(net, config, critic=judge)
        extra_info["ranking"] = sampler.ranking_name if oversample > 1 else None
        res = sampler.sample(obj, num, seed=seed, table=None if tab is None else [height])
        poses, obj_index, trajectory = res.poses, res.obj_index, res.trajectory.transpose(0, 1).contiguous()
        timesteps, seconds = res.timesteps, res.seconds
    if tab is not None:
        import numpy as np

        from evograsp.sim.evaluate import waypoint_table_depth

        # the final check: the hand above the table at every waypoint the judge (and a robot) executes
        keep = torch.from_numpy(~(np.nan_to_num(waypoint_table_depth(obj, poses, height, hand=desc), nan=np.inf) > 0))
        dropped = int((~keep).sum())
        poses, obj_index, trajectory = poses[keep], obj_index[keep], trajectory[keep]
        extras = {k: v[keep] for k, v in extras.items()}
        extra_info.update({"table": tab.to_info(height), "table_dropped": dropped})
    gs = GraspSet(
        poses,
        obj_index,
        [ObjectRef(obj.name, str(mesh.resolve()), scale)],
        {"trajectory": trajectory, **extras},
        {
            "model": str(model) if model else f"shipped:{desc.name}/consistency",
            "kind": net.config.kind,
            "steps": steps,
            "guided": not no_guidance,
            "refine_steps": refine_steps,
            "project_steps": project,
            "oversample": oversample,
            "seed": seed,
            "timesteps": timesteps,
            "seconds": seconds,
            **extra_info,
        },
        hand=desc.name,
    )
    gs.save(out)
    print(
        f"wrote {len(poses)} grasps for {obj.name} to {out} in {seconds:.2f} s "
        f"({desc.name} hand, {net.config.kind}, {steps} steps, {'guided' if not no_guidance else 'unguided'}, "
        f"project {project}"
        + (
            f", {num * oversample} drawn and judged)"
            if verify
            else f", best {num} of {num * oversample})"
            if oversample > 1
            else ")"
        )
    )
    if verify:
        i = extra_info["verify"]
        print(
            f"verified by {i['protocol']}: {i['held']} of the {i['judged']} judged of {i['candidates']} "
            "drawn grasps held; "
            f"{int(extras['suc6'].sum())} of the {len(poses)} written held ({i['seconds']:.1f} s in all)"
        )
    if tab is not None:
        print(
            f"table at z = {height:.4f} m: dropped {dropped} of {num} grasps whose hand went under it "
            "(at the pre-grasp, grasp or squeeze)"
        )
