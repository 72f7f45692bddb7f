"""The evolution benchmarks' object sets (``evograsp bench --evolution-objects``): the evaluation set every
evolution result is judged on, and the tuning set the evolution defaults are chosen on, which never holds an
evaluation object."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from evograsp.objects import GraspObject

#: the evolution benchmarks' evaluation objects: fixed before any evolution run looked at them (two of
#: each evaluation set: MultiDex test, the DexGraspNet sample's mug at two of its five scales, the
#: held-out procedural stream); no evolution default was chosen on any of them
EVALUATION_SET = (
    ("multidex-test", "contactdb+camera"),
    ("dexgraspnet", 0),
    ("procedural-heldout", 10),
    ("multidex-test", "contactdb+rubber_duck"),
    ("dexgraspnet", 3),
    ("procedural-heldout", 11),
)
#: the objects the evolution defaults are chosen on: MultiDex training objects and procedural training
#: objects, never an evaluation object (checked when loaded); the first four are the tuning runs' set
TUNING_SET = (
    ("multidex-train", "contactdb+alarm_clock"),
    ("procedural-train", 10),
    ("multidex-train", "contactdb+elephant"),
    ("procedural-train", 4),
    ("multidex-train", "contactdb+hammer"),
    ("procedural-train", 9),
)
#: what ``evograsp bench --evolution-objects`` accepts
OBJECT_SETS = ("evaluation", "tuning", "multidex")


def evolution_objects(
    which: str = "evaluation", root=None, dexgraspnet_root=None, limit: int | None = None
) -> list[GraspObject]:
    """The objects of an evolution object set: ``evaluation`` (:data:`EVALUATION_SET`), ``tuning``
    (:data:`TUNING_SET`, refused if it ever held an evaluation object) or ``multidex`` (the first six
    MultiDex test objects, the benchmark's set before 2026-12-16); the first ``limit`` of them."""
    from evograsp.benchmarks.common import multidex_root, multidex_test_objects
    from evograsp.errors import InputError
    from evograsp.objects import load_object, object_from_mesh
    from evograsp.objects.procedural import procedural_mesh

    if which not in OBJECT_SETS:
        raise InputError(f"evolution objects must be one of {', '.join(OBJECT_SETS)}, got {which!r}")
    if which == "multidex":
        return multidex_test_objects(root, 6)[:limit]
    spec = (EVALUATION_SET if which == "evaluation" else TUNING_SET)[:limit]
    datasets: dict = {}

    def refs(kind: str):
        if kind not in datasets:
            from evograsp.data import load_dataset
            from evograsp.paths import find_data

            if kind == "dexgraspnet":
                dgn = dexgraspnet_root or find_data("dexgraspnet_sample")
                if dgn is None:
                    raise InputError("the evaluation objects need the DexGraspNet sample: pass --dexgraspnet-root")
                datasets[kind] = load_dataset("dexgraspnet", dgn).objects
            else:
                split = kind.split("-", 1)[1]
                datasets[kind] = {r.name: r for r in load_dataset("multidex", multidex_root(root), split=split).objects}
        return datasets[kind]

    out = []
    for kind, key in spec:
        if kind.startswith("procedural-"):
            ps, mesh = procedural_mesh(kind.split("-", 1)[1], key)
            out.append(object_from_mesh(mesh, ps.name))
        else:
            ref = refs(kind)[key]
            out.append(load_object(ref.mesh, ref.scale, name=ref.name))
    if which == "tuning":
        from evograsp.synth.sources import evaluation_object

        bad = [o.name for o in out if evaluation_object(o.name)]
        if bad:
            raise InputError(f"the tuning set holds evaluation objects: {bad}")
    return out
