"""Controller (pi_C) size on the same data: retrain pi_C alone at several sizes on a finished run's final
plans (annotated demos' human steps, q's labels for the rest: segmentations/itN.jsonl), early-stopped on the
run's dev plans, and score each on the dev split's demonstrations (model selection) and on an evaluation
split, against ALFRED's subgoals (sl3.evaluate.metrics.subgoal_plan_accuracy). The run itself is not
changed; `--save-best DIR` copies the run with the best-on-dev controller swapped in.

usage: python benchmarks/controller_size.py --run RUN [--sizes 64x1,128x2,256x2] [--epochs 30]
       [--split valid_seen] [--limit N] [--save-best DIR]
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import torch

from sl3.domain.registry import make as make_domain
from sl3.evaluate.metrics import subgoal_plan_accuracy
from sl3.evaluate.runner import eval_demos
from sl3.alfred.paths import resolve_data_dir
from sl3.models.config import ControllerConfig
from sl3.models.controller import Controller
from sl3.segment.io import read_segmentations
from sl3.train.checkpoint import MetricsLog
from sl3.train.config import TrainConfig
from sl3.train.distributed import World
from sl3.train.examples import plan_example
from sl3.train.fit import FitSettings, fit
from sl3.train.likelihoods import controller_ll
from sl3.train.manifest import Manifest
from sl3.train.setup import backbone_config


def accuracy(ctl: Controller, demos: list) -> dict:
    with torch.no_grad():
        preds = []
        for i in range(0, len(demos), 64):
            preds += ctl.plans([d.goal for d in demos[i : i + 64]])
    acc = subgoal_plan_accuracy(preds, [[(s.action, tuple(s.args)) for s in d.trajectory.subgoals] for d in demos])
    return {k: v["rate"] for k, v in acc.items()} | {"n": acc["interaction_plan"]["n"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--run", required=True)
    ap.add_argument("--sizes", default="64x1,128x2,256x2", help="d_model x layers, comma-separated")
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--split", default="valid_seen")
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--save-best", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    run = Path(args.run)
    cfg = TrainConfig.load(run / "config.json")
    domain = make_domain(cfg.data.domain, data_dir=None)
    man = Manifest.load(run / "manifest.json")
    last = max((p for p in (run / "segmentations").glob("it*.jsonl") if ".segment" not in p.name),
               key=lambda p: int(p.stem[2:]))
    segs = {s.demo_id: s for s in read_segmentations(last)}
    by_id = {d.demo_id: d for d in domain.demonstrations("train")}
    dev_ids = set(man.dev)
    train = [plan_example(by_id[i], segs[i]) for i in segs if i not in dev_ids and segs[i].labels is not None]
    dev_plans = [plan_example(by_id[i], segs[i]) for i in segs if i in dev_ids and segs[i].labels is not None]
    dev_demos = [by_id[i] for i in sorted(dev_ids) if i in by_id]
    eval_split = eval_demos(resolve_data_dir(None), args.split, args.limit, False)
    goals = [d.goal for d in by_id.values() if d.demo_id in segs]
    descs = [t for i in man.annotated if i in by_id for t in by_id[i].descriptions]
    print(f"run {run}: {len(train)} train plans, {len(dev_plans)} dev plans ({last.name}); "
          f"dev demos {len(dev_demos)}, {args.split} {len(eval_split)}")
    rows, best = [], None
    for size in args.sizes.split(","):
        d_model, layers = (int(x) for x in size.split("x"))
        c = TrainConfig.load(run / "config.json")
        c.model.d_model, c.model.layers = d_model, layers
        torch.manual_seed(cfg.seed)
        ctl = Controller(ControllerConfig(backbone=backbone_config(c)), texts=goals + descs)
        t0 = time.time()
        o = cfg.optim
        summary = fit(ctl, controller_ll, train, dev_plans,
                      FitSettings(lr=o.lr, weight_decay=o.weight_decay, batch_size=o.batch_size,
                                  max_epochs=args.epochs, patience=o.patience, seed=cfg.seed + 1),
                      "pi_C", MetricsLog(Path("/dev/null"), enabled=False), World(), f"size{size}")
        ctl.eval()
        row = {"size": size, "params": sum(p.numel() for p in ctl.parameters()), "train_s": round(time.time() - t0, 1),
               "best_dev_nll": summary.get("best_dev"), "dev": accuracy(ctl, dev_demos),
               args.split: accuracy(ctl, eval_split)}
        print(json.dumps(row))
        rows.append(row)
        if best is None or row["dev"]["interaction_plan"] > best[0]["dev"]["interaction_plan"]:
            best = (row, ctl)
    assert best is not None
    print(f"best on dev: {best[0]['size']}")
    if args.save_best:
        out = Path(args.save_best)
        shutil.copytree(run, out, dirs_exist_ok=False)
        shutil.rmtree(out / "models" / "controller")
        best[1].save_pretrained(out / "models" / "controller")
        print(f"wrote {out} with the {best[0]['size']} controller")


if __name__ == "__main__":
    main()
