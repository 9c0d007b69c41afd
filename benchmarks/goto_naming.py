"""Does pi_C's "Go to" step name the place the human step names? (issue 12: online GoTo, the controller's share)

In the online subtask protocol pi_E executes pi_C's description of step k, teacher-forced on the gold plan
prefix; a "Go to the X" step with the wrong X sends pi_E to the wrong place, however well it walks. This
scores pi_C's teacher-forced "Go to" steps on a run's own dev trajectories (one annotation each) (train floor plans the run held
out; never an evaluation split) against the human step: is it a navigation step, and does it name the same
object class (`sl3.alfred.skills.parse_skill`), or one the word may mean (`object_alternatives`: a desk or a
floor lamp)? Split by whether the human step's class is named in the
goal text at all: where it is not (typically the first leg, to wherever the object to pick up lies), a
controller that reads only the goal, as the paper's does, can only guess it.

usage: python benchmarks/goto_naming.py --run RUN [--data DIR] [--limit N] [--beam B]
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import torch

from sl3.alfred.paths import resolve_data_dir
from sl3.alfred.skills import mentioned_objects, object_alternatives, parse_skill
from sl3.domain.registry import make as make_domain
from sl3.evaluate.runner import load_agent

from goto_failures import dev_trajectories  # the sibling benchmark: the same dev trajectories


def score(run: str, data: str, limit: int, beam: int) -> tuple[Counter[str], Counter[tuple[str, str]]]:
    agent, cfg = load_agent(run, data=data)
    domain = make_domain(cfg.data.domain, **cfg.data.domain_settings(data))
    demos = dev_trajectories(domain, run, limit)
    c: Counter[str] = Counter()
    confusions: Counter[tuple[str, str]] = Counter()
    for d in demos:
        for k, sg in enumerate(d.trajectory.subgoals):
            if sg.action != "GotoLocation" or k >= len(d.descriptions):
                continue
            gold = parse_skill(d.descriptions[k])
            if gold is None or not gold.object_class:
                c["gold step not parsed"] += 1
                continue
            said = agent.controller.next_descriptions([d.goal], [list(d.descriptions[:k])], beam_size=beam)[0]
            pred = parse_skill(said)
            group = "named in the goal" if gold.object_class in mentioned_objects(d.goal) else "not in the goal"
            same = pred is not None and pred.object_class == gold.object_class
            # "lamp": a desk or a floor lamp, which pi_E's goal match reads as either
            alike = pred is not None and pred.object_class in object_alternatives(gold.object_class)
            for key in ("all", group):
                c[f"n {key}"] += 1
                c[f"nav {key}"] += pred is not None and pred.kind == gold.kind
                c[f"same {key}"] += same
                c[f"alike {key}"] += alike
            if not same:
                confusions[(gold.object_class, pred.object_class if pred and pred.object_class else said)] += 1
    return c, confusions


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True)
    ap.add_argument("--data", default=None)
    ap.add_argument("--limit", type=int, default=150, help="dev trajectories read at most (one annotation each, evenly spaced)")
    ap.add_argument("--beam", type=int, default=1, help="pi_C's beam size (1: greedy, the evaluation's)")
    args = ap.parse_args()
    t0 = time.time()
    with torch.no_grad():
        c, confusions = score(args.run, str(resolve_data_dir(args.data)), args.limit, args.beam)
    print(f"{'human Go to step':24s} {'n':>5s} {'pi_C: a Go to':>14s} {'same class':>11s} {'or alike':>9s}")
    for key in ("all", "named in the goal", "not in the goal"):
        n = c[f"n {key}"]
        if n:
            print(f"{key:24s} {n:5d} {100 * c[f'nav {key}'] / n:13.1f}% {100 * c[f'same {key}'] / n:10.1f}% "
                  f"{100 * c[f'alike {key}'] / n:8.1f}%")
    if c["gold step not parsed"]:
        print(f"human steps without a parsed class (not scored): {c['gold step not parsed']}")
    print("most frequent confusions (human -> pi_C):",
          ", ".join(f"{g} -> {p} ({n})" for (g, p), n in confusions.most_common(8)))
    print(f"{time.time() - t0:.1f} s")


if __name__ == "__main__":
    main()
