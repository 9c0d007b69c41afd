"""How much of the expert's next navigation action pi_E's own inputs determine (issue 12: online GoTo): a probe.

A small MLP is fitted, on the "Go to" segments of a run's training demonstrations, to predict the expert's
next action (MoveAhead, RotateLeft, RotateRight, LookDown, LookUp, STOP, other) from what pi_E is given at
that step with the object memory and goal match: the nearest listed object the step's words name (its whole
row, by the domain's reading `named_object_columns`; in view, far, or remembered), a flag that one is listed,
the state features (held object, horizon, free space) and the previous action. It is scored on the run's dev
demonstrations (train floor plans the run held out; never an evaluation split). Gold step descriptions and
boundaries are used on both sides: this asks what the inputs hold, not what q's labels give.

If the probe's per-action recall is no better than pi_E's teacher-forced accuracy
(`benchmarks/goto_decisions.py`), pi_E already reads what its input says about the expert's choice; the
rest is not in the input (e.g. which of several equally short paths the expert's planner took).

usage: python benchmarks/goto_probe.py --run RUN [--data DIR] [--max-train N] [--epochs E]
"""

from __future__ import annotations

import argparse
import time

import torch
from torch import Tensor, nn

from sl3.alfred.paths import resolve_data_dir
from sl3.domain.registry import make as make_domain
from sl3.sim import observation as ob
from sl3.train.manifest import Manifest

LABELS = ("MoveAhead", "RotateLeft", "RotateRight", "LookDown", "LookUp", "STOP", "other")
DIST = ob.GEOMETRY.index("dist") + ob.NUM_CLASSES  # the distance column of an object row


def goto_decisions(demo, obs, language) -> tuple[list[Tensor], list[int]]:
    """One input row (F + 1 + S + len(LABELS)) and the expert's label per decision of each "Go to" segment
    of a demonstration, STOP included; ``obs`` the demonstration's Observations (T rows)."""
    xs: list[Tensor] = []
    ys: list[int] = []
    cuts = [0, *demo.gold_boundaries, len(demo.actions)]
    last = obs.obs_feats.shape[0] - 1
    for k, sg in enumerate(demo.trajectory.subgoals):
        if sg.action != "GotoLocation" or k >= len(demo.descriptions):
            continue
        w = torch.zeros(obs.obs_feats.shape[-1])
        w[list(language.named_object_columns(demo.descriptions[k]))] = 1.0
        prev = len(LABELS) - 1
        for t in range(cuts[k], cuts[k + 1] + 1):
            f, m, s = obs.obs_feats[min(t, last)].float(), obs.obs_mask[min(t, last)].bool(), obs.state_feats[min(t, last)]
            named = torch.nonzero(m & ((f @ w) > 0.5)).flatten()
            near = torch.zeros(f.shape[-1] + 1)
            if len(named):
                near[:-1], near[-1] = f[named[f[named, DIST].argmin()]], 1.0
            name = "STOP" if t == cuts[k + 1] else demo.actions[t].action
            y = LABELS.index(name) if name in LABELS else len(LABELS) - 1
            xs.append(torch.cat([near, s.float(), nn.functional.one_hot(torch.tensor(prev), len(LABELS)).float()]))
            ys.append(y)
            prev = y
    return xs, ys


def fit_and_score(x: Tensor, y: Tensor, xd: Tensor, yd: Tensor, keep: Tensor, epochs: int) -> dict[str, float]:
    """Train an MLP on (x * keep, y), return the per-label recall (%) on (xd * keep, yd) and "all" (accuracy)."""
    torch.manual_seed(0)
    net = nn.Sequential(nn.Linear(x.shape[1], 128), nn.ReLU(), nn.Linear(128, 128), nn.ReLU(),
                        nn.Linear(128, len(LABELS)))
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    x = x * keep
    for _ in range(epochs):
        for b in torch.randperm(len(x)).split(256):
            loss = nn.functional.cross_entropy(net(x[b]), y[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        pred = net(xd * keep).argmax(-1)
    out = {lab: 100 * float((pred[yd == c] == c).float().mean()) for c, lab in enumerate(LABELS) if (yd == c).any()}
    out["all"] = 100 * float((pred == yd).float().mean())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True)
    ap.add_argument("--data", default=None)
    ap.add_argument("--max-train", type=int, default=4000, help="training demonstrations read at most")
    ap.add_argument("--epochs", type=int, default=15)
    args = ap.parse_args()
    t0 = time.time()
    data = str(resolve_data_dir(args.data))
    domain = make_domain("alfred", data_dir=data, object_memory=True)
    man = Manifest.load(f"{args.run}/manifest.json")
    train_ids = set((man.annotated + man.unannotated)[: args.max_train])
    dev_ids = set(man.dev)
    demos = [d for d in domain.demonstrations("train") if d.demo_id in train_ids or d.demo_id in dev_ids]
    store = domain.observations(demos, f"{args.run}/observations.npz")
    rows: dict[bool, tuple[list[Tensor], list[int]]] = {True: ([], []), False: ([], [])}
    for d in demos:
        xs, ys = goto_decisions(d, store.demo(d.episode_id), domain.language)
        rows[d.demo_id in dev_ids][0].extend(xs)
        rows[d.demo_id in dev_ids][1].extend(ys)
    x, y = torch.stack(rows[False][0]), torch.tensor(rows[False][1])
    xd, yd = torch.stack(rows[True][0]), torch.tensor(rows[True][1])
    f = ob.OBJECT_FEATURES + 1
    variants = {"all of it": torch.ones(x.shape[1])}
    variants["without the named row"] = variants["all of it"].clone()
    variants["without the named row"][:f] = 0
    variants["without the previous action"] = variants["all of it"].clone()
    variants["without the previous action"][-len(LABELS):] = 0
    listed = xd[:, f - 1] > 0.5
    print(f"decisions: train {len(x)} ({len(train_ids)} demos), dev {len(xd)} ({len(dev_ids)} demos); "
          f"a named object listed at {100 * float(listed.float().mean()):.1f}% of the dev decisions")
    print(f"{'probe inputs':30s} " + " ".join(f"{lab:>11s}" for lab in (*LABELS[:6], "all")))
    for name, keep in variants.items():
        r = fit_and_score(x, y, xd, yd, keep, args.epochs)
        print(f"{name:30s} " + " ".join(f"{r.get(lab, float('nan')):10.1f}%" for lab in (*LABELS[:6], "all")))
    print(f"{time.time() - t0:.1f} s")


if __name__ == "__main__":
    main()
