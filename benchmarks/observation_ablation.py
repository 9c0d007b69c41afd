"""The observation ablation of issue 12 part 2: what each navigation feature group is worth when a run is
trained without it (`--model.drop_features=GROUP`), against the same preset and seed with everything.

Each run trains into OUT/runs/KEY (finished runs are reused, unfinished ones resume) and is evaluated on the
split (cached in OUT/eval/KEY.json): online subtasks (Avg, GoTo under ALFRED's test) and end to end with and
without the planner. Prints one row per run and writes OUT/observation_ablation.json.

usage: python benchmarks/observation_ablation.py --out OUT [--groups free_space,far_objects,horizon]
       [--preset quick] [--seed 0] [--split valid_seen] [--limit 60] [--data DIR]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from sl3.evaluate.report import Variant, evaluate_variant, seeded_key, train_variant
from sl3.evaluate.tables import avg_rate
from sl3.logs import setup_logging

SECTIONS = ("online", "end_to_end", "end_to_end_planner")


def row(name: str, res: dict[str, Any]) -> dict[str, Any]:
    on = res["online"]
    goto = on["by_type"].get("GoTo", {})
    return {"run": name, "online_avg": avg_rate(on["by_type"]).get("rate"), "goto": goto.get("rate"),
            "goto_n": goto.get("n"), "end_to_end": res["end_to_end"]["success_rate"]["rate"],
            "end_to_end_planner": res["end_to_end_planner"]["success_rate"]["rate"],
            "episodes": res["end_to_end"]["success_rate"]["n"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--groups", default="free_space,far_objects,horizon")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--split", default="valid_seen")
    ap.add_argument("--limit", type=int, default=60)
    ap.add_argument("--data", default=None)
    args = ap.parse_args()
    setup_logging()
    runs = [Variant("everything", "all-features", {})]
    runs += [Variant(f"without {g}", f"drop-{g}", {"model.drop_features": g})
             for g in (x.strip() for x in args.groups.split(",")) if g]
    rows = []
    for v in runs:
        run_dir = train_variant(args.preset, v, args.out, args.data, args.seed)
        key = seeded_key(v.key, args.seed)
        rows.append(row(v.name, evaluate_variant(run_dir, args.out, key, args.split, args.data, args.limit,
                                                 SECTIONS)))
    (args.out / "observation_ablation.json").write_text(json.dumps(rows, indent=1))

    def pct(x: float | None) -> str:
        return "-" if x is None else f"{100 * x:.1f}"

    print(f"{args.preset} preset, seed {args.seed}, {args.split} --limit {args.limit}")
    print("| run | online Avg | GoTo (n) | end to end | + planner |")
    print("| --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['run']} | {pct(r['online_avg'])} | {pct(r['goto'])} ({r['goto_n']}) | {pct(r['end_to_end'])} "
              f"| {pct(r['end_to_end_planner'])} |")


if __name__ == "__main__":
    main()
