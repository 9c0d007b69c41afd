"""Which navigation decisions pi_E gets wrong (issue 12: online GoTo): teacher-forced next-action accuracy of a
run's pi_E on the "Go to" segments of its own dev demonstrations (train floor plans the run held out; never an
evaluation split), per expert action, split by whether the agent had seen the step's target before the step
began (`World.seen`, what the object memory lists). Beside it, a rule that reads only the target's true
bearing and the free-space flag (rotate towards the target when it is more than 45 degrees off the heading or
the cell ahead is blocked, else MoveAhead): how much of the expert's choice the target's direction explains.
A second rule turns the same way towards the nearest instance of the step's class the agent knows of (in
view, or seen earlier in the episode: what the object memory and goal match give pi_E), and has no answer
where it knows of none: how much of the expert's choice the agent's own knowledge explains.

usage: python benchmarks/goto_decisions.py --run RUN [--data DIR]
"""

from __future__ import annotations

import argparse
from collections import Counter
from typing import Any

import numpy as np
import torch

from sl3.alfred.paths import resolve_data_dir
from sl3.alfred.skills import object_alternatives, parse_skill
from sl3.domain.registry import make as make_domain
from sl3.evaluate.runner import load_agent
from sl3.sim import observation as ob
from sl3.sim.env import to_act
from sl3.sim.tasks import goto_object
from sl3.train.manifest import Manifest

NAV = ("MoveAhead", "RotateLeft", "RotateRight", "LookDown", "LookUp")


def bearing_rule(world: Any, target: Any) -> str:
    b = float(world.view().bearing[target.idx])
    if abs(b) <= 45 and ob.free_space(world)[0] > 0.5:
        return "MoveAhead"
    return "RotateRight" if b > 0 else "RotateLeft"


def nearest_known(world: Any, classes: tuple[str, ...]) -> Any:
    """The nearest object of `classes` the agent sees now or has seen (`World.seen`), or None."""
    v = world.view()
    known = [i for i in set(world.seen) | set(np.flatnonzero(v.visible).tolist())
             if world.objects[i].cls in classes and not world.hidden(world.objects[i])]
    return world.objects[min(known, key=lambda i: float(v.dist[i]))] if known else None


def step_classes(description: str) -> tuple[str, ...]:
    """The classes a "Go to" step names (its navigation parse, with the classes the word may mean)."""
    sk = parse_skill(description)
    return object_alternatives(sk.object_class) if sk is not None and sk.object_class else ()


def measure(run: str, data: str) -> Counter[str]:
    agent, cfg = load_agent(run, data=data)
    ex = agent.executor
    domain = make_domain(cfg.data.domain, **cfg.data.domain_settings(data))
    dev = set(Manifest.load(f"{run}/manifest.json").dev)
    demos = [d for d in domain.demonstrations("train") if d.demo_id in dev]
    store = domain.observations(demos, f"{run}/observations.npz")  # the run's own cache holds its dev demos
    env = make_domain("alfred", data_dir=data, object_memory=True).make_env(max_steps=1000)
    c: Counter[str] = Counter()
    for d in demos:
        cuts = [0, *d.gold_boundaries, len(d.actions)]
        for k, sg in enumerate(d.trajectory.subgoals):
            acts = d.actions[cuts[k]:cuts[k + 1]]
            if sg.action != "GotoLocation" or k >= len(d.descriptions) or not acts:
                continue
            try:
                env.reset(options={"trajectory": d.trajectory, "expert_steps": cuts[k]})
            except Exception:  # noqa: BLE001 - the expert prefix fails in our simulator
                continue
            w = env.world
            target = goto_object(w, d.trajectory.subgoals, k)
            tag = "seen before" if target is not None and target.idx in w.seen else "not seen"
            memory = ex.encode_descriptions([d.descriptions[k]])
            obs_e = ex._segments_obs([store.segment(d.episode_id, cuts[k], len(acts))], [len(acts)], memory)
            logits, tgt, _, starts = ex.decode_windows(memory, [[ex.codec.step_tokens(a) for a in acts]], obs_e)
            pred = logits[0].argmax(-1)
            for i, st in enumerate(starts[0]):
                name = "STOP" if i == len(acts) else acts[i].action
                ok = bool(pred[st] == tgt[0, st])
                for key in (name, f"{tag}: {name}"):
                    c[f"n {key}"] += 1
                    c[f"model {key}"] += ok
                if i < len(acts) and target is not None and name in NAV[:3]:
                    c[f"rule {tag}: {name}"] += bearing_rule(w, target) == name
                    near = nearest_known(w, step_classes(d.descriptions[k]))
                    c[f"known n {tag}: {name}"] += near is not None
                    if near is not None:
                        c[f"known {tag}: {name}"] += bearing_rule(w, near) == name
                        c[f"known true {tag}: {name}"] += near.idx == target.idx
                if i < len(acts):
                    w.apply(to_act(d.trajectory.low_actions[cuts[k] + i]))
    return c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True)
    ap.add_argument("--data", default=None)
    args = ap.parse_args()
    with torch.no_grad():
        c = measure(args.run, str(resolve_data_dir(args.data)))
    print(f"{'expert action':28s} {'n':>6s} {'pi_E':>7s} {'bearing rule':>13s} {'known':>7s} "
          f"{'nearest-known rule':>19s} {'is the target':>14s}")
    for key in sorted(k[2:] for k in c if k.startswith("n ")):
        n = c[f"n {key}"]
        rule = f"{100 * c[f'rule {key}'] / n:12.1f}%" if f"rule {key}" in c else f"{'':13s}"
        known = c[f"known n {key}"]
        extra = (f" {100 * known / n:6.1f}% {100 * c[f'known {key}'] / known:18.1f}% "
                 f"{100 * c[f'known true {key}'] / known:13.1f}%") if known else ""
        print(f"{key:28s} {n:6d} {100 * c[f'model {key}'] / n:6.1f}% {rule}{extra}")


if __name__ == "__main__":
    main()
