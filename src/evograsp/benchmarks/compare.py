"""Side-by-side tables of two result folders (e.g. protocol v1 and v2), generated from their JSON.

    python -m evograsp.benchmarks.compare bench/archive/v1 bench/results [--seeds DIR ...] [--out FILE]

Every figure printed comes from a ``<name>.json`` in one of the folders, so a table in the docs can be
regenerated and checked rather than transcribed. ``--seeds`` adds folders holding more seeds of the
evolution benchmark (their ``evolution.json``) to the evolution table's mean and standard error.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from evograsp.console import format_table


def load_result(folder: Path, name: str) -> dict | None:
    path = Path(folder) / f"{name}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def fmt(x, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.{digits}f}"


def _protocol(data: dict | None, default: str) -> str:
    return (data or {}).get("protocol", default)


def rows_table(name: str, a: dict | None, b: dict | None, la: str, lb: str) -> str:
    """Table 1 / Table 2 / steps / cross-dataset: one line per row name, both folders' Suc.6 and Pen."""
    if not (a or b):
        return ""
    names = [r["name"] for r in (b or a)["rows"]]
    names += [r["name"] for r in (a or {}).get("rows", []) if r["name"] not in names]
    ra, rb = ({r["name"]: r for r in (d or {}).get("rows", [])} for d in (a, b))
    out = []
    for n in names:
        x, y = ra.get(n, {}), rb.get(n, {})
        out.append(
            [
                n,
                fmt(x.get("suc6")),
                fmt(y.get("suc6")),
                fmt(y.get("suc1")),
                fmt(x.get("pen_mm"), 2),
                fmt(y.get("pen_mm"), 2),
                fmt(y.get("diversity")),
                fmt(y.get("time_per_object_s")),
            ]
        )
    cols = [
        "row",
        f"Suc.6 {la}",
        f"Suc.6 {lb}",
        f"Suc.1 {lb}",
        f"Pen. mm {la}",
        f"Pen. mm {lb}",
        f"diversity {lb}",
        f"time / object s ({lb})",
    ]
    return format_table(cols, out, title=f"### {name}\n")


def _gain(d: dict) -> tuple[float, float, float, float]:
    s, p = d["suc6"], d["pen_mm"]
    return s[0], s[-1], s[-1] - s[0], p[-1] - p[0]


def evolution_table(a: dict | None, b: dict | None, la: str, lb: str, seeds: list[dict]) -> str:
    lines = []
    for label, d in ((la, a), (lb, b)):
        if d:
            s0, s1, g, dp = _gain(d)
            lines.append([f"{label} seed {d.get('config', {}).get('seed', 0)}", fmt(s0), fmt(s1), fmt(g), fmt(dp, 2)])
    runs = [d for d in [b, *seeds] if d]
    if len(runs) > 1:
        gains = [_gain(d)[2] for d in runs]
        mean = sum(gains) / len(gains)
        se = (sum((x - mean) ** 2 for x in gains) / (len(gains) - 1)) ** 0.5 / len(gains) ** 0.5
        for d in seeds:
            s0, s1, g, dp = _gain(d)
            lines.append([f"{lb} seed {d.get('config', {}).get('seed', '?')}", fmt(s0), fmt(s1), fmt(g), fmt(dp, 2)])
        lines.append([f"{lb} mean of {len(runs)} seeds ± s.e.", "", "", f"{mean:+.3f} ± {se:.3f}", ""])
    if not lines:
        return ""
    cols = ["run", "held-out Suc.6 round 0", "last round", "gain", "Pen. change mm"]
    return format_table(cols, lines, title="### evolution (6 MultiDex test objects, 10 rounds)\n")


def degraded_region_timing(a: dict, b: dict, la: str, lb: str) -> str:
    parts = []
    rows = []
    for label, d in ((la, a.get("degraded")), (lb, b.get("degraded"))):
        if d:
            rows.append(
                [
                    label,
                    fmt(d["suc6"][0]),
                    fmt(d["suc6"][-1]),
                    fmt(d.get("original_start")),
                    "yes" if d.get("ends_above_original_start") else "no",
                ]
            )
    if rows:
        cols = ["protocol", "degraded round 0", "last round", "original's line", "ends above"]
        parts.append(format_table(cols, rows, title="### degraded model\n"))
    rows = []
    for label, d in ((la, a.get("region")), (lb, b.get("region"))):
        if d:
            rows.append(
                [
                    label,
                    fmt(d["touching"][0]),
                    fmt(d["touching"][-1]),
                    fmt(-d["touching_drop_relative"]),
                    fmt(d["suc6"][0]),
                    fmt(d["suc6_change"]),
                ]
            )
    if rows:
        cols = ["protocol", "touching round 0", "last round", "relative change", "Suc.6 round 0", "Suc.6 change"]
        parts.append(format_table(cols, rows, title="### region preference (2 objects)\n"))
    rows = []
    for label, d in ((la, a.get("round_timing")), (lb, b.get("round_timing"))):
        if d:
            rows.append(
                [
                    label,
                    *(
                        fmt(d[k], 2)
                        for k in ("time_sampling_s", "time_labelling_s", "time_finetuning_s", "time_round_s")
                    ),
                ]
            )
    if rows:
        cols = ["protocol", "sampling s", "simulation s", "finetuning s", "round s"]
        parts.append(format_table(cols, rows, title="### one evolution round (32 grasps, K = 4)\n"))
    return "\n\n".join(parts)


def compare(first: Path, second: Path, seeds: list[Path] = ()) -> str:
    names = ("table1", "table2", "steps_curve", "cross_dataset", "evolution", "degraded", "region", "round_timing")
    a = {n: load_result(first, n) for n in names}
    b = {n: load_result(second, n) for n in names}
    la = next((_protocol(d, "") for d in a.values() if d and "protocol" in d), "") or "v1"
    lb = next((_protocol(d, "") for d in b.values() if d and "protocol" in d), "") or Path(second).name
    titles = {
        "table1": "Table 1 (MultiDex test objects × 32)",
        "table2": "Table 2 (ablation, CM-4)",
        "steps_curve": "Fig. 7 (steps)",
        "cross_dataset": "cross-dataset (DexGraspNet sample, unseen)",
    }
    parts = [rows_table(t, a[n], b[n], la, lb) for n, t in titles.items()]
    more = [d for s in seeds if (d := load_result(s, "evolution"))]
    parts.append(evolution_table(a["evolution"], b["evolution"], la, lb, more))
    parts.append(degraded_region_timing(a, b, la, lb))
    return "\n\n".join(p for p in parts if p) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("first", type=Path)
    ap.add_argument("second", type=Path)
    ap.add_argument("--seeds", type=Path, nargs="*", default=[], help="folders with more evolution seeds of SECOND")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    text = compare(args.first, args.second, args.seeds)
    if args.out:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
