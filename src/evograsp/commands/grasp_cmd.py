"""``evograsp grasp``: generate grasps for any mesh."""

from __future__ import annotations

from pathlib import Path

import typer

from evograsp.hpo.config import MAX_SEED
from evograsp.sampling.defaults import DEFAULT_OVERSAMPLE, DEFAULT_PROJECT_STEPS


def register(app: typer.Typer) -> None:
    app.command("grasp", help="Generate grasps for a mesh and write a canonical grasp file.")(grasp)


def grasp(
    mesh: Path = typer.Option(..., "--mesh", help="object mesh (obj, stl, ply, glb, gltf, off), metres"),
    out: Path = typer.Option(..., "--out", help="grasp file to write (.safetensors)"),
    num: int = typer.Option(32, "--num", min=1, help="number of grasps"),
    steps: int = typer.Option(
        4,
        "--steps",
        help="sampling steps (consistency model: 1, 2, 4, 8 are its trained ones; "
        "up to the model's 100 training timesteps)",
    ),
    no_guidance: bool = typer.Option(False, "--no-guidance", help="real-time mode: no physics guidance"),
    model: Path | None = typer.Option(None, "--model", help="model folder (default: the shipped consistency model)"),
    scale: float = typer.Option(1.0, "--scale", help="multiply mesh vertices by this (e.g. 0.001 for millimetres)"),
    seed: int = typer.Option(0, "--seed", min=0, max=MAX_SEED),
    solver: str = typer.Option("auto", "--solver", help="teacher only: ddpm or ddim (auto: ddpm)"),
    refine: int = typer.Option(
        0, "--refine", min=0, help="physics descent steps on the final guided sample (v1's default was 10)"
    ),
    project: int = typer.Option(
        DEFAULT_PROJECT_STEPS,
        "--project",
        min=0,
        help="steps of the projection out of the object that ends sampling (0: the model's output as is)",
    ),
    oversample: int = typer.Option(
        DEFAULT_OVERSAMPLE,
        "--oversample",
        min=1,
        help="draw this many grasps per grasp written and keep those whose fingers touch the object best "
        "(1: every grasp drawn)",
    ),
) -> None:
    from evograsp.bounds import check_draws
    from evograsp.data import GraspSet, ObjectRef
    from evograsp.models.shipped import load_model
    from evograsp.objects import load_object
    from evograsp.paths import check_writable
    from evograsp.sampling import GraspSampler, check_sampling

    check_draws(num, oversample)
    check_writable(out, "--out")
    refine_steps = 0 if no_guidance else refine  # refinement polishes guided samples only
    net = load_model(model)
    check_sampling(net.config, steps, solver)  # before the (slower) mesh: a bad option fails at once
    obj = load_object(mesh, scale)
    res = GraspSampler(net, refine_steps=refine_steps, project_steps=project, oversample=oversample).sample(
        obj, num, steps=steps, guided=not no_guidance, seed=seed, solver=solver
    )
    gs = GraspSet(
        res.poses,
        res.obj_index,
        [ObjectRef(obj.name, str(mesh.resolve()), scale)],
        {"trajectory": res.trajectory.transpose(0, 1).contiguous()},
        {
            "model": str(model) if model else "shipped:consistency",
            "kind": net.config.kind,
            "steps": steps,
            "guided": not no_guidance,
            "refine_steps": refine_steps,
            "project_steps": project,
            "oversample": oversample,
            "seed": seed,
            "timesteps": res.timesteps,
            "seconds": res.seconds,
        },
    )
    gs.save(out)
    print(
        f"wrote {num} grasps for {obj.name} to {out} in {res.seconds:.2f} s "
        f"({net.config.kind}, {steps} steps, {'guided' if not no_guidance else 'unguided'}, project {project}"
        + (f", best {num} of {num * oversample})" if oversample > 1 else ")")
    )
