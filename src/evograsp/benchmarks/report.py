"""docs/RESULTS.md, generated from the benchmarks' JSON: ``evograsp bench --report docs/RESULTS.md``.

Every number on the page is read from a ``<name>.json`` of the results folder (``bench/results``) and
every "met" / "missed" is computed here against the issue's target, so the page cannot drift from the
runs: a test regenerates it and compares it with the committed file. A section whose JSON is absent, or
was judged by a protocol other than the current one, is left out and listed under "Not rerun"; what
the numbers mean and how they were reached is discussed in docs/journal/, not here.

This module reads JSON only (no torch, no MuJoCo), so the page regenerates in a second.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from evograsp.benchmarks.compare import fmt as _f
from evograsp.benchmarks.compare import load_result as _load
from evograsp.console import format_table

#: the protocol the page reports (the default judge); JSON judged by another one is listed as not rerun
CURRENT_PROTOCOL = "v3"
#: the discussion of these numbers and the earlier protocols' measurements
JOURNAL = "docs/journal/results-notes.md"
ARCHIVE = "docs/journal/results-v1-v2.md"


def _se(p: float, n: int) -> float:
    """The binomial standard error of a success rate ``p`` over ``n`` grasps."""
    return math.sqrt(max(p * (1 - p), 0.0) / n) if n else float("nan")


def _ranking(row: dict) -> str | None:
    """What kept a pipelines row's grasps: its record, or, in a row from before the critic, the contact gap."""
    if "ranking" in row:
        return row["ranking"]
    return "contact gap" if row.get("config", {}).get("oversample", 1) > 1 else None


def _rate_at_depth(row: dict, n: int) -> str:
    """ "Suc.6 ± its SE at Pen. mm" of a pipeline row judged over ``n`` grasps."""
    return f"{row['suc6']:.3f} ± {_se(row['suc6'], n):.3f} at {row['pen_mm']:.2f} mm"


def _table(columns, rows) -> list[str]:
    return format_table(columns, rows).splitlines()


@dataclass(frozen=True)
class Target:
    """One target of an issue and what the results reach: ``met`` is computed, never written."""

    issue: int
    what: str
    reached: str
    met: bool | None  # None: not measured under the current protocol
    source: str


def _status(t: Target) -> str:
    return "not measured" if t.met is None else "**met**" if t.met else "missed"


# --- the judge against DexGraspBench (issue 27) --------------------------------------------------------

#: DexGraspBench result files in the order shown, with the set's description
DGB_SETS = {
    "dexgraspbench_bodex_examples": "BODex's 400 example grasps (DexGraspBench's 5 objects × 4 scales)",
    "dexgraspbench_bodex_examples_v3": "the same, judged by v3",
    "dexgraspbench_evograsp_dev": "`evograsp grasp` defaults on the same 5 objects × 4 scales (development set)",
    "dexgraspbench_evograsp_multidex_test": "`evograsp grasp` defaults on the 10 MultiDex test objects (held out)",
    "dexgraspbench_polished_multidex_test": "the same, `--model bench/checkpoints/cm_polished` (polished from the "
    "previously shipped model; not shipped)",
    "dexgraspbench_verified_dev": "`evograsp grasp --verify` on the development set (DexGraspBench's 5 objects × 4 "
    "scales; the candidates simulated by v3, those that held written first: not the default, ~10 s an object; "
    "made with the previously shipped model)",
    "dexgraspbench_verified_multidex_test": "the same on the 10 MultiDex test objects (held out)",
    "dexgraspbench_verified_dgb_multidex_test": "the same candidates judged by the rebuilt test instead of v3 "
    "(`grasp --verify --verify-protocol dexgraspbench`; held out)",
    "dexgraspbench_leap_synth": "LEAP grasps of the data engine (`--hand leap`)",
    "dexgraspbench_allegro_synth": "Allegro grasps of the data engine (`--hand allegro`)",
    "dexgraspbench_leap_multidex_test": "`evograsp grasp --hand leap` defaults (project 60) on the 10 MultiDex test "
    "objects (held out)",
    "dexgraspbench_leap_multidex_test_p20": "the same draws with `--project 20` (LEAP's previous default)",
}


def _dgb_rows(folder: Path) -> list[tuple[str, str, dict, dict]]:
    """(label, judge, the judge's ALL row, DexGraspBench's ALL row) of every current protocol."""
    out = []
    for name in DGB_SETS:
        d = _load(folder, name)
        if d is None:
            continue
        every = d["table"]["ALL"]
        for judge in d["protocols"]:
            if judge in (CURRENT_PROTOCOL, "dexgraspbench") and judge in every:
                out.append((d["label"], judge, every[judge], every))
    return out


def dgb_section(folder: Path) -> list[str]:
    rows = _dgb_rows(folder)
    if not rows:
        return []
    lines = [
        "## The judge against the field's benchmark (issue 27)",
        "",
        "DexGraspBench's own evaluator (github JYChen18/DexGraspBench, `task=eval` with its defaults, run",
        "unchanged in its own environment) beside evograsp's protocols on the same three waypoints of every",
        "grasp. `dexgraspbench` is its test rebuilt in evograsp's simulator, our ShadowHand touching with the",
        "collision shapes of its hand file (Menagerie's) and the object with its own convex pieces; v3 (the",
        "default judge) is that test with our hand's own shapes plus a 5 mm depth gate. Command: `python",
        "bench/bench_dexgraspbench.py --dgb-root DGB (--grasps F ... | --dgb-grasps DIR) --label L --protocols",
        "v3 dexgraspbench`; `--report FILE` prints",
        "the per-object tables. Pen.: ours by the SDF (hand points in the mesh) and by contact depth against",
        "the convex pieces; DexGraspBench's is its contact depth.",
        "",
    ]
    for name, what in DGB_SETS.items():
        d = _load(folder, name)
        if d is not None:
            lines.append(f"- **{d['label']}** (`{name}.json`): {what}.")
    table = []
    for label, judge, r, every in rows:
        table.append(
            [
                label,
                every["n"],
                judge,
                _f(r["success"]),
                _f(every["dgb_success"]),
                _f(r["agreement"]),
                _f(r["kappa"], 2),
                f"{r['ours_pass_dgb_fail']} / {r['ours_fail_dgb_pass']}",
                _f(r["pen_mm"], 2),
                _f(r.get("contact_pen_mm"), 2),
                _f(every["dgb_pen_mm"], 2),
            ]
        )
    cols = ["grasps", "n", "judge", "its success", "DexGraspBench's", "agreement", "κ"]
    cols += ["only ours / only its pass", "Pen. SDF", "contact Pen.", "DexGraspBench Pen."]
    return lines + [""] + _table(cols, table) + [""] + _tuning_tables(folder)


def _tuning_tables(folder: Path) -> list[str]:
    """The two choices made on the development set by DexGraspBench's verdicts."""
    out = []
    w = _load(folder, "dexgraspbench_waypoints_tuning")
    if w:
        rows = sorted(w["rows"], key=lambda r: -r["dexgraspbench_success"])[:5]
        table = [
            [
                _f(r["waypoints"]["pregrasp_distance"] * 1e3, 0),
                _f(r["waypoints"]["pregrasp_open_max"], 2),
                _f(r["waypoints"]["squeeze_offset_rad"], 2),
                _f(r["dexgraspbench_success"]),
            ]
            for r in rows
        ]
        out += [
            f"The waypoint rule (pre-grasp back-off, finger opening, squeeze past the grasp), chosen on "
            f"{w['rows'][0]['grasps']} development grasps by DexGraspBench's success; the five best of "
            f"{len(w['rows'])} (`dexgraspbench_waypoints_tuning.json`; chosen: back-off "
            f"{w['chosen']['pregrasp_distance'] * 1e3:.0f} mm, opening ≤ {w['chosen']['pregrasp_open_max']} rad, "
            f"squeeze {w['chosen']['squeeze_offset_rad']} rad):",
            "",
        ]
        out += _table(["back-off (mm)", "opening ≤ (rad)", "squeeze (rad)", "DexGraspBench success"], table) + [""]
    p = _load(folder, "dexgraspbench_projection_tuning")
    if p:
        table = [
            [r["variant"], r["grasps"], _f(r["dexgraspbench_success"]), _f(r["dexgraspbench_pen_mm"], 2)]
            for r in p["rows"]
        ]
        out += [
            f"The projection's distance and margin (`dexgraspbench_projection_tuning.json`; chosen: {p['chosen']}):"
        ]
        out += [""] + _table(["variant", "grasps", "DexGraspBench success", "DexGraspBench Pen. (mm)"], table) + [""]
    return out


def _dgb_targets(folder: Path) -> list[Target]:
    out = []
    ex = _load(folder, "dexgraspbench_bodex_examples")
    if ex and "dexgraspbench" in ex["table"]["ALL"]:
        a = ex["table"]["ALL"]["dexgraspbench"]["agreement"]
        out.append(
            Target(
                27,
                "the rebuilt test agrees with DexGraspBench on BODex's grasps ≥ 0.90",
                _f(a),
                a >= 0.90,
                "dexgraspbench_bodex_examples",
            )
        )
    ex3 = _load(folder, "dexgraspbench_bodex_examples_v3")
    if ex3:
        a = ex3["table"]["ALL"][CURRENT_PROTOCOL]["agreement"]
        out.append(
            Target(
                27,
                "v3 agrees with DexGraspBench on BODex's grasps ≥ 0.85",
                _f(a),
                a >= 0.85,
                "dexgraspbench_bodex_examples_v3",
            )
        )
    for name in ("dexgraspbench_evograsp_dev", "dexgraspbench_evograsp_multidex_test"):
        d = _load(folder, name)
        every = d["table"]["ALL"] if d else {}
        if CURRENT_PROTOCOL in every:
            a = every[CURRENT_PROTOCOL]["agreement"]
            out.append(
                Target(
                    27,
                    f"v3 agrees with DexGraspBench on ours ≥ 0.85 ({d['label']}, {every['n']} grasps)",
                    _f(a),
                    a >= 0.85,
                    name,
                )
            )
        # the rebuilt test's own target; where only v3 judged, v3's verdicts (the same test plus a gate)
        judge = "dexgraspbench" if "dexgraspbench" in every else CURRENT_PROTOCOL if CURRENT_PROTOCOL in every else None
        if judge:
            a = every[judge]["agreement"]
            by = "" if judge == "dexgraspbench" else f" (by {judge}'s verdicts)"
            out.append(
                Target(
                    27,
                    f"the rebuilt test agrees with DexGraspBench on ours ≥ 0.90 ({d['label']})",
                    _f(a) + by,
                    a >= 0.90,
                    name,
                )
            )
    held = _load(folder, "dexgraspbench_evograsp_multidex_test")
    if held:
        every = held["table"]["ALL"]
        s, n = every["dgb_success"], every["n"]
        out.append(
            Target(
                27,
                "`grasp` defaults pass DexGraspBench ≥ 0.70 on held-out objects (goal 0.80)",
                f"{s:.3f} ± {_se(s, n):.3f}",
                s >= 0.70,
                "dexgraspbench_evograsp_multidex_test",
            )
        )
        out.append(
            Target(
                27,
                "… at DexGraspBench's penetration ≤ 1.5 mm",
                f"{every['dgb_pen_mm']:.2f} mm",
                every["dgb_pen_mm"] <= 1.5,
                "dexgraspbench_evograsp_multidex_test",
            )
        )
    for name, how in (
        ("dexgraspbench_verified_multidex_test", "`grasp --verify` (candidates simulated by v3)"),
        ("dexgraspbench_verified_dgb_multidex_test", "`grasp --verify --verify-protocol dexgraspbench`"),
    ):
        verified = _load(folder, name)
        if not verified:
            continue
        # a slow post-hoc level, shown beside the defaults' (the issue's level), never in their place
        every = verified["table"]["ALL"]
        s, n, pen = every["dgb_success"], every["n"], every["dgb_pen_mm"]
        out.append(
            Target(
                27,
                f"not the defaults: {how} passes DexGraspBench ≥ 0.70 at ≤ 1.5 mm",
                f"{s:.3f} ± {_se(s, n):.3f} at {pen:.2f} mm (the previous model)",
                s >= 0.70 and pen <= 1.5,
                name,
            )
        )
    return out


# --- the judge's calibration (issues 27, 29) -----------------------------------------------------------

#: case name of bench/bench_protocol.py → what it is
CASES = {
    "real": "as given",
    "in2": "2 cm into the object",
    "away5": "5 cm away",
    "away10": "10 cm away",
    "open": "fingers opened",
    "random": "random pose",
}
BROKEN = ("in2", "away5", "away10", "open", "random")


def _protocol_rows(d: dict) -> list[dict]:
    return [r for r in d["rows"] if r["protocol"] == CURRENT_PROTOCOL]


def calibration_section(folder: Path) -> list[str]:
    d = _load(folder, "protocol_v3")
    hands = {h: _load(folder, f"protocol_{h}") for h in ("leap", "allegro")}
    if d is None and not any(hands.values()):
        return []
    lines = [
        "## The judge on real and broken grasps (issues 27, 29)",
        "",
        "Real grasps of the datasets and broken copies of them (`python bench/bench_protocol.py --protocols v3",
        "--cases real in2 away10 --per-object 8 --dexgraspnet 20`; for a hand, `--hand H --grasps",
        "synth_H/grasps.safetensors --per-object 2`). Broken copies should fail (target ≤ 0.10).",
        "",
    ]
    table = []
    for name, data in (("protocol_v3", d), *((f"protocol_{h}", x) for h, x in hands.items())):
        for r in _protocol_rows(data) if data else ():
            table.append(
                [
                    r["set"],
                    CASES.get(r["case"], r["case"]),
                    r["grasps"],
                    _f(r["suc6"]),
                    _f(r["admissible"], 2),
                    _f(r["pen_mm_median"], 1),
                    f"`{name}.json`",
                ]
            )
    cols = ["grasps", "case", "n", "Suc.6", "admissible", "Pen. median (mm)", "JSON"]
    return lines + _table(cols, table) + [""]


def _calibration_targets(folder: Path) -> list[Target]:
    out = []
    for name, label in (("protocol_v3", "ShadowHand"), ("protocol_leap", "LEAP"), ("protocol_allegro", "Allegro")):
        d = _load(folder, name)
        broken = [r for r in _protocol_rows(d) if r["case"] in BROKEN] if d else []
        if broken:
            worst = max(broken, key=lambda r: r["suc6"])
            out.append(
                Target(
                    29 if name != "protocol_v3" else 27,
                    f"{label}: broken copies fail (Suc.6 ≤ 0.10)",
                    f"worst {worst['suc6']:.3f} ({CASES[worst['case']]})",
                    worst["suc6"] <= 0.10,
                    name,
                )
            )
    return out


# --- the network, the default pipeline and the teacher (issues 28, 29) --------------------------------

RAW = "CM-4 guided (raw)"
TEACHER = "teacher DDPM-100 guided (raw)"


def _default_row(d: dict) -> dict | None:
    return next((r for r in d["rows"] if "(default)" in r["name"]), None)


def _row(d: dict, name: str) -> dict | None:
    return next((r for r in d["rows"] if r["name"] == name), None)


def pipelines_section(folder: Path) -> list[str]:
    files = [
        (h, _load(folder, n))
        for h, n in (("shadow", "pipelines"), ("leap", "pipelines_leap"), ("allegro", "pipelines_allegro"))
    ]
    files = [(h, d) for h, d in files if d and d.get("protocol") == CURRENT_PROTOCOL]
    if not files:
        return []
    sizes = ", ".join(f"{h}: {d['num_objects']} × {d['grasps_per_object']}" for h, d in files)
    lines = [
        "## The raw network, the default pipeline and the teacher (issues 28, 29)",
        "",
        "`evograsp bench --only pipelines [--hand H]`: one run per hand, interleaved object by object, the same",
        f"seeds for every pipeline, on the MultiDex test objects (objects × grasps: {sizes}), none trained or",
        "tuned on; each time is the sampler's own for the very call whose grasps were judged (one torch",
        "thread, conditioning cached). JSON: `pipelines.json`, `pipelines_<hand>.json`. Diversity: the",
        "joints' spread over the successful grasps (– under 2 of them).",
        "",
    ]
    table = []
    for hand, d in files:
        for r in d["rows"]:
            table.append(
                [
                    hand,
                    r["name"],
                    _f(r["suc6"]),
                    _f(r["pen_mm"], 2),
                    _f(r.get("diversity")),
                    _f(r["time_per_object_s"]),
                    f"{r['speed_vs_teacher']:.1f}×",
                ]
            )
    cols = ["hand", "pipeline", "Suc.6", "Pen. (mm)", "diversity", "s / object", "× teacher"]
    return lines + _table(cols, table) + [""]


def _pipeline_targets(folder: Path) -> list[Target]:
    out = []
    d = _load(folder, "pipelines")
    if d and d.get("protocol") == CURRENT_PROTOCOL:
        raw, default, teacher = _row(d, RAW), _default_row(d), _row(d, TEACHER)
        n = d["num_objects"] * d["grasps_per_object"]
        if raw:
            out.append(
                Target(
                    28,
                    "raw CM-4 Suc.6 ≥ 0.60 at Pen. ≤ 3 mm on unseen meshes",
                    _rate_at_depth(raw, n),
                    raw["suc6"] >= 0.60 and raw["pen_mm"] <= 3.0,
                    "pipelines",
                )
            )
        if default:
            out.append(
                Target(
                    28,
                    "default pipeline ≥ 20× the raw teacher",
                    f"{default['speed_vs_teacher']:.1f}×",
                    default["speed_vs_teacher"] >= 20,
                    "pipelines",
                )
            )
            out.append(
                Target(
                    28,
                    "default pipeline Suc.6 ≥ 0.85 at Pen. ≤ 2 mm",
                    _rate_at_depth(default, n),
                    default["suc6"] >= 0.85 and default["pen_mm"] <= 2.0,
                    "pipelines",
                )
            )
        if default:
            t32 = default["time_per_object_s"] * 32 / d["grasps_per_object"]
            out.append(
                Target(
                    28,
                    "default pipeline ≤ 0.15 s for 32 grasps (on 2 idle cores; here the run's own time)",
                    f"{t32:.3f} s",
                    t32 <= 0.15,
                    "pipelines",
                )
            )
        if default and teacher and default.get("diversity") is not None and teacher.get("diversity") is not None:
            ok = default["diversity"] >= teacher["diversity"]
            out.append(
                Target(
                    28,
                    "default diversity ≥ the teacher's",
                    f"{default['diversity']:.3f} vs {teacher['diversity']:.3f}",
                    ok,
                    "pipelines",
                )
            )
    si = _load(folder, "self_improvement")
    if si is None or si.get("protocol") != CURRENT_PROTOCOL:
        why = f"its last run was judged by {si['protocol']}" if si else "never run"
        out.append(Target(28, "`data improve`: 3 rounds rise ≥ 5 points, none falls", why, None, "self_improvement"))
    for hand in ("leap", "allegro"):
        d = _load(folder, f"pipelines_{hand}")
        default = _default_row(d) if d else None
        if default:
            n = d["num_objects"] * d["grasps_per_object"]
            out.append(
                Target(
                    29,
                    f"{hand}: `grasp --hand {hand}` defaults Suc.6 ≥ 0.75 at Pen. ≤ 3 mm",
                    _rate_at_depth(default, n),
                    default["suc6"] >= 0.75 and default["pen_mm"] <= 3.0,
                    f"pipelines_{hand}",
                )
            )
    return out


def polish_section(folder: Path) -> list[str]:
    d = _load(folder, "polish")
    if not d or d.get("protocol") != CURRENT_PROTOCOL:
        return []
    cfg = d["run_config"]
    lines = [
        "## Polishing: the network taught its projected samples (issue 28)",
        "",
        f"`evograsp train polish --rounds {cfg['rounds']} --keep {cfg['keep']:g}` (docs/GENERATION.md) on the MultiDex",
        "training objects, then `python bench/bench_polish.py --run RUN`: the raw network of the starting model",
        f"(round 0) and of the rounds on the {len(d['objects'])} MultiDex test objects × {d['grasps_per_object']},",
        "the same seeds for every round. ± is the 95 % interval over the objects. JSON: `polish.json`.",
        "",
    ]
    table = [
        [
            r["round"],
            r["name"],
            f"{_f(r['suc6'])} ± {_f(r['suc6_ci95'])}",
            _f(r["pen_mm"], 2),
            _f(r.get("diversity")),
        ]
        for r in sorted(d["rows"], key=lambda r: (r["name"], r["round"]))
    ]
    lines += _table(["round", "pipeline", "Suc.6", "Pen. (mm)", "diversity"], table) + [""]
    shipped, polished = _load(folder, "pipelines"), _load(folder, "pipelines_polished")
    if not (shipped and polished and shipped.get("protocol") == polished.get("protocol") == CURRENT_PROTOCOL):
        return lines
    lines += [
        "The polished model (`bench/checkpoints/cm_polished`, round 4, polished from the previously shipped model)",
        "beside the shipped one: the pipelines",
        "benchmark (`evograsp bench --only pipelines --cm bench/checkpoints/cm_polished`, `pipelines_polished.json`)",
        "and DexGraspBench's evaluator on the `grasp` defaults (the table above). Its raw output is better; through",
        "the default post-processing it holds less, so it is not the shipped model.",
        "",
    ]
    table, ranked = [], []
    for r in shipped["rows"]:
        other = _row(polished, r["name"])
        if other is None:
            continue
        n = shipped["num_objects"] * shipped["grasps_per_object"]
        table.append([r["name"], _rate_at_depth(r, n), _rate_at_depth(other, n)])
        if _ranking(r) != _ranking(other):
            ranked.append(
                f"{r['name']}: the shipped model's kept by the {_ranking(r)}, the polished's by the {_ranking(other)}"
            )
    if ranked:  # measured at different times: say what differs besides the model
        lines[-1:-1] = ["Not only the model differs: " + "; ".join(ranked) + "."]
    dgb = [_load(folder, f"dexgraspbench_{k}_multidex_test") for k in ("evograsp", "polished")]
    if all(dgb):
        every = [d["table"]["ALL"] for d in dgb]
        table.append(
            [
                "default pipeline, DexGraspBench's evaluator",
                *(f"{_f(e['dgb_success'])} at {_f(e['dgb_pen_mm'], 2)} mm" for e in every),
            ]
        )
    return lines + _table(["pipeline (10 MultiDex test objects × 32)", "shipped", "polished"], table) + [""]


# --- generalization (the default pipeline on three unseen sets) ----------------------------------------


def generalization_section(folder: Path) -> list[str]:
    d = _load(folder, "generalization")
    if d is None or d.get("protocol") != CURRENT_PROTOCOL:
        return []
    c = d["config"]
    lines = [
        "## The default pipeline on three unseen sets",
        "",
        "`evograsp bench --only generalization`: the `grasp` defaults "
        f"(CM-{c['steps']} guided + project {c['project']},",
        f"best {c['num']} of {c['num'] * c['oversample']}) on the DexGraspNet sample (one mug, 5 scales), "
        f"{c['heldout']} held-out procedural",
        "objects and the 10 MultiDex test objects, and the datasets' own grasps where a set has them, by v3.",
        "JSON: `generalization.json` (v2's and v1's verdicts on the same grasps are there too).",
        "",
    ]
    table = []
    for name, s in d["sets"].items():
        for who, key in (("`grasp` defaults", CURRENT_PROTOCOL), ("dataset grasps", "ground_truth")):
            r = s.get(key)
            if r:
                table.append([name, who, _f(r["suc6"]), _f(r["suc1"]), _f(r["pen_mm"], 2), _f(r.get("diversity"))])
    u = d["unseen"][CURRENT_PROTOCOL]
    table.append(["mean of the sets", "`grasp` defaults", _f(u["suc6"]), _f(u["suc1"]), _f(u["pen_mm"], 2), "–"])
    return lines + _table(["set", "grasps", "Suc.6", "Suc.1", "Pen. (mm)", "diversity"], table) + [""]


# --- every hand: data engine, DexGraspBench, evolution (issue 29) -------------------------------------


def hands_section(folder: Path) -> list[str]:
    engines = [d for d in (_load(folder, f"data_engine_{h}") for h in ("leap", "allegro")) if d]
    evo = _load(folder, "evolution_leap")
    if not engines and not evo:
        return []
    lines = ["## Every hand: data, evolution (issue 29)", ""]
    if engines:
        lines += [
            "Each hand's shipped models learnt from its own data-engine grasps (the runs marked), judged by v3",
            "when made, or, where the run says so, judged anew by today's v3 (`evograsp data relabel`: the kept",
            "grasps that still pass); model cards in `src/evograsp/checkpoints/<hand>/`. JSON:",
            "`data_engine_<hand>.json`, each run with its commands.",
            "",
        ]
        table = []
        for d in engines:
            for run in d["runs"]:
                c = run["config"]
                for prop, p in run["proposers"].items():
                    row = [d["hand"], run["objects"], c["num"], c["seed"], prop, p["proposed"], p["kept"]]
                    shipped = "yes" if run.get("trained_shipped_models") else "no"
                    rel = run.get("relabelled")
                    if rel and rel.get("protocol") == CURRENT_PROTOCOL:
                        shipped += f", relabelled: {rel['kept']} pass today's {rel['protocol']}"
                    table.append([*row, _f(p["success_rate"]), _f(run["kept_per_cpu_s"], 2), shipped])
        cols = ["hand", "objects", "proposals an object", "seed", "proposer", "proposed", "kept", "kept / proposed"]
        lines += _table([*cols, "kept per CPU-s", "the shipped models' data"], table) + [""]
    if evo and evo.get("protocol") == CURRENT_PROTOCOL:
        s, p = evo["suc6"], evo["pen_mm"]
        n = evo["config"]["eval_num"] * len(evo["objects"])
        lines += [
            f"Evolution on {evo['hand']} (`evograsp bench --only evolution --hand {evo['hand']} "
            f"--rounds {evo['config']['rounds']}",
            f"--evolution-seeds {','.join(str(x) for x in evo['seeds'])} "
            f"--evolution-eval-every {evo['config']['eval_every']}`; "
            f"`evolution_{evo['hand']}.json`): {len(evo['objects'])} evaluation objects none trained on,",
            f"{evo['config']['num']} grasps a round labelled by v3, held-out Suc.6 over {n} grasps.",
            "",
        ]
        se = evo.get("suc6_se") or [None] * len(s)
        rows = [[i, _f(x), _f(e), _f(y, 2)] for i, (x, e, y) in enumerate(zip(s, se, p)) if x is not None]
        lines += _table(["round", "held-out Suc.6", "± SE over seeds", "Pen. (mm)"], rows) + [""]
        per_seed = ", ".join(f"seed {k}: {g * 100:+.1f}" for k, g in zip(evo["seeds"], evo["suc6_gain_per_seed"]))
        lines += [f"Gain per seed (points): {per_seed}.", ""]
    return lines


def _hand_targets(folder: Path) -> list[Target]:
    out = []
    d = _load(folder, "dexgraspbench_leap_synth")
    if d and CURRENT_PROTOCOL in d["table"]["ALL"]:
        a = d["table"]["ALL"][CURRENT_PROTOCOL]
        out.append(
            Target(
                29,
                "LEAP: v3 agrees with DexGraspBench ≥ 0.85 (as for the ShadowHand)",
                f"{a['agreement']:.3f} (κ {a['kappa']:.2f})",
                a["agreement"] >= 0.85,
                "dexgraspbench_leap_synth",
            )
        )
    if _load(folder, "dexgraspbench_allegro_synth") is None:
        out.append(
            Target(29, "Allegro: v3 agrees with DexGraspBench ≥ 0.85", "not run", None, "dexgraspbench_allegro_synth")
        )
    else:
        a = _load(folder, "dexgraspbench_allegro_synth")["table"]["ALL"][CURRENT_PROTOCOL]
        out.append(
            Target(
                29,
                "Allegro: v3 agrees with DexGraspBench ≥ 0.85",
                f"{a['agreement']:.3f} (κ {a['kappa']:.2f})",
                a["agreement"] >= 0.85,
                "dexgraspbench_allegro_synth",
            )
        )
    evo = _load(folder, "evolution_leap")
    if evo and evo.get("protocol") == CURRENT_PROTOCOL:
        seeds = len(evo["seeds"])
        out.append(
            Target(
                29,
                "LEAP evolution gains ≥ 10 points in 10 rounds on unseen meshes",
                f"{evo['suc6_gain'] * 100:+.1f}"
                + (f" ± {evo['suc6_gain_se'] * 100:.1f}" if seeds > 1 else "")
                + f" points ({seeds} seed{'s' if seeds > 1 else ''})",
                evo["suc6_gain"] >= 0.10 and len(evo["suc6"]) >= 11,
                "evolution_leap",
            )
        )
    return out


# --- use on a robot (issue 30) -------------------------------------------------------------------------


def robot_section(folder: Path) -> list[str]:
    runs = [(n, _load(folder, n)) for n in ("replay_demo4", "replay_demo4_table")]
    runs = [(n, d) for n, d in runs if d]
    if not runs:
        return []
    lines = [
        "## Grasps a robot can execute (issue 30)",
        "",
        "`evograsp export --format json` writes the trajectories the judge executes; `bench/replay.py` plays",
        "them in a scene of its own (the hand welded to a moving target, gravity, a 10 cm lift) and compares",
        "its verdicts with `evograsp eval --json`'s. The demo's box, can, bottle and ring, 32 grasps each",
        "(`grasp --table` writes fewer where it drops grasps that reach under the table); bench/README.md",
        "has the commands.",
        "",
    ]
    table = []
    for name, d in runs:
        by: dict[str, list] = {}
        for g in d["grasps"]:
            by.setdefault(g["object"], []).append(g["eval"])
        s = d["summary"]
        judged = sum(sum(v) for v in by.values()) / max(sum(len(v) for v in by.values()), 1)
        per = " / ".join(f"{o} {sum(v) / len(v):.2f}" for o, v in by.items())
        table.append([f"`{name}.json`", s["grasps"], per, _f(judged), _f(s["agreement"]), _f(s["kappa"], 2)])
    return lines + _table(["run", "grasps", "judge's Suc.6 per object", "all", "replay = judge", "κ"], table) + [""]


# --- the page ------------------------------------------------------------------------------------------

#: the JSON each section reads (to list what was left out)
SECTION_FILES = (
    *DGB_SETS,
    "dexgraspbench_waypoints_tuning",
    "dexgraspbench_projection_tuning",
    "protocol_v3",
    "protocol_leap",
    "protocol_allegro",
    "pipelines",
    "pipelines_leap",
    "pipelines_allegro",
    "polish",
    "pipelines_polished",
    "generalization",
    "data_engine_leap",
    "data_engine_allegro",
    "evolution_leap",
    "replay_demo4",
    "replay_demo4_table",
)
SECTIONS: tuple[Callable[[Path], list[str]], ...] = (
    dgb_section,
    calibration_section,
    pipelines_section,
    polish_section,
    generalization_section,
    hands_section,
    robot_section,
)


def targets(folder: Path) -> list[Target]:
    """Every issue target the results measure, with what they reach."""
    return _dgb_targets(folder) + _calibration_targets(folder) + _pipeline_targets(folder) + _hand_targets(folder)


def _protocols(data) -> list[str]:
    """The protocols a result file was judged by: its ``protocol``, else its rows' or its ``protocols``."""
    if not isinstance(data, dict):
        return []
    if isinstance(data.get("protocol"), str):
        return [data["protocol"]]
    found = {r["protocol"] for r in data.get("rows", []) if isinstance(r, dict) and isinstance(r.get("protocol"), str)}
    found |= set(data.get("protocols") or ()) if isinstance(data.get("protocols"), (dict, list)) else set()
    return sorted(found)


def not_rerun(folder: Path) -> list[str]:
    """The result files of the folder this page does not report: judged by another protocol, or not read."""
    out = []
    for path in sorted(folder.glob("*.json")):
        if path.stem in SECTION_FILES or path.stem == "summary":
            continue
        protos = _protocols(json.loads(path.read_text()))
        out.append(f"`{path.name}`" + (f" ({', '.join(protos)})" if protos else ""))
    return out


def _machine(folder: Path) -> str:
    d = _load(folder, "pipelines") or _load(folder, "generalization") or {}
    m = d.get("machine", {})
    return ", ".join(f"{k} {m[k]}" for k in ("python", "torch", "mujoco") if k in m)


def render(folder: str | Path) -> str:
    """The results page of the results folder ``folder``, as markdown."""
    folder = Path(folder)
    lines = [
        "# Results",
        "",
        "<!-- generated by `evograsp bench --report docs/RESULTS.md --report-only` from bench/results; do not edit -->",
        "",
        "The current numbers, each read from the JSON of `bench/results/` named beside it; the default judge is",
        f"protocol {CURRENT_PROTOCOL} (docs/EVAL.md). Machine: 2 CPU cores, no GPU ({_machine(folder)}); times vary",
        "with its load. What the numbers mean, how they were reached and what was tried: "
        f"[{JOURNAL}]({JOURNAL.removeprefix('docs/')});",
        f"the measurements under protocols v1 and v2: [{ARCHIVE}]({ARCHIVE.removeprefix('docs/')}).",
        "",
        "## Targets",
        "",
        "Each target of the open issues that these results measure, with ± one binomial standard error.",
        "",
    ]
    ts = targets(folder)
    lines += _table(
        ["issue", "target", "reached", "", "JSON"],
        [[t.issue, t.what, t.reached, _status(t), f"`{t.source}`"] for t in ts],
    )
    lines.append("")
    for section in SECTIONS:
        lines += section(folder)
    stale = not_rerun(folder)
    if stale:
        lines += [
            f"## Not rerun under {CURRENT_PROTOCOL}",
            "",
            "These result files hold earlier runs (their protocol in brackets) or measurements this page does",
            f"not report (timings, tuning); their tables are in [{ARCHIVE}]({ARCHIVE.removeprefix('docs/')})",
            "and bench/README.md:",
            ", ".join(stale) + ".",
            "",
        ]
    return "\n".join(lines).rstrip() + "\n"


def write(folder: str | Path, path: str | Path) -> Path:
    """Write :func:`render` of ``folder`` to ``path`` (atomically)."""
    from evograsp.paths import atomic_write_text

    path = Path(path)
    atomic_write_text(path, render(folder))
    return path
