"""Issue 12 part 3: is pi_E better for also training on the planner's poses (`algorithm.replayed_runs`)?

Trains one preset and seed twice, the flag off then on, into OUT/off and OUT/on (a killed run resumes; a
finished one is reused), evaluates both on the same split and episodes with the sections the planner's
poses matter for (online subtasks, end to end with the planner, the ladder), cached in OUT/{off,on}.json,
and prints the figures side by side with the number of pi_E examples each update added.

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/replayed_runs.py --out OUT [--preset quick] [--seed 0]
        [--split valid_seen] [--limit 60] [--data DIR]

The split is for the final comparison only (valid_seen by default; never tuned on): both arms see the same
episodes, so their difference is the flag's, up to training noise (two trainings of one quick config differ
by several points, README).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SECTIONS = "online,end_to_end_planner,ladder"


def _sl3(*args: str) -> None:
    env = dict(os.environ, HF_HUB_OFFLINE="1")
    cmd = [sys.executable, "-m", "sl3.cli", *args]
    print("$ sl3", " ".join(args), flush=True)
    res = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if res.returncode != 0:
        sys.exit(f"sl3 {args[0]} failed (exit {res.returncode}):\n{res.stderr[-2000:]}")


def trained(run: Path, preset: str, seed: int, data: str, on: bool) -> Path:
    state = run / "state.json"
    if state.exists():
        done = json.loads(state.read_text())["done"]
        last = f"it{json.loads((run / 'config.json').read_text())['algorithm']['iterations']}.update"
        if last not in done:
            _sl3("train", "--resume", str(run))  # the run's own config.json holds its data directory
    else:
        _sl3("train", "--preset", preset, "--seed", str(seed), f"--algorithm.replayed_runs={str(on).lower()}",
             "--data", data, "--out", str(run))
    return run


def evaluated(run: Path, out: Path, split: str, limit: int, data: str) -> dict:
    if not out.exists():
        _sl3("evaluate", "--run", str(run), "--split", split, "--limit", str(limit), "--sections", SECTIONS,
             "--data", data, "--json", "--out", str(out))
    return json.loads(out.read_text())


def _rate(r: dict | None) -> str:
    if not r:
        return "-"
    lo, hi = r.get("ci95", (None, None))
    return f"{100 * r['rate']:.1f} [{100 * lo:.1f}-{100 * hi:.1f}] (n={r['n']})" if lo is not None else f"{100 * r['rate']:.1f}"


def rows(ev: dict) -> dict[str, str]:
    out: dict[str, str] = {}
    on = ev.get("online", {})
    out["online Avg"] = f"{100 * on['type_mean']['rate']:.1f}" if "type_mean" in on else "-"
    out["online GoTo"] = _rate(on.get("by_type", {}).get("GoTo"))
    out["end to end, planner"] = _rate(ev.get("end_to_end_planner", {}).get("success_rate"))
    for r in ev.get("ladder", {}).get("rows", []):
        out[f"ladder {r['controller']}/{r['navigation']}/{r['interactions']}"] = _rate(r.get("success_rate"))
    return out


def added_examples(run: Path) -> str:
    recs = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    got = [f"{r['phase']} {r['examples']}" for r in recs if r.get("event") == "replayed_runs"]
    return ", ".join(got) or "none"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--split", default="valid_seen")
    ap.add_argument("--limit", type=int, default=60)
    ap.add_argument("--data", default=os.environ.get("SL3_DATA", str(ROOT.parent / "shared" / "data" / "alfred")))
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    evals = {}
    for arm, on in (("off", False), ("on", True)):
        run = trained(a.out / arm, a.preset, a.seed, a.data, on)
        evals[arm] = evaluated(run, a.out / f"{arm}.json", a.split, a.limit, a.data)
    table = {arm: rows(ev) for arm, ev in evals.items()}
    keys = list(dict.fromkeys(k for t in table.values() for k in t))
    print(f"\n{a.preset} preset, seed {a.seed}, {a.split} --limit {a.limit}")
    print(f"pi_E examples added (on): {added_examples(a.out / 'on')}\n")
    print("| figure | replayed_runs off | on |\n| --- | --- | --- |")
    for k in keys:
        print(f"| {k} | {table['off'].get(k, '-')} | {table['on'].get(k, '-')} |")


if __name__ == "__main__":
    main()
