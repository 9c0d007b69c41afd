"""`sl3 train --preset P --out RUN [flags]` and `sl3 train --resume RUN`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from sl3.errors import UsageError


def register(sub: Any) -> None:
    p = sub.add_parser("train", help="train (SL)^3 or a baseline (paper Algorithm 1)",
                       description="Train (SL)^3, its ablations or a baseline. The run directory holds the "
                                   "resolved config, metrics log, segmentations after every iteration and "
                                   "checkpoints; --resume RUN continues a killed run.")
    p.add_argument("--preset", default="quick", help="quick | default | paper | micro (default: quick)")
    p.add_argument("--out", metavar="RUN", help="run directory to create")
    p.add_argument("--resume", metavar="RUN", help="continue the run in RUN from its last checkpoint")
    p.add_argument("--data", metavar="DIR", help="ALFRED data directory")
    p.add_argument("--fraction", type=float, default=None,
                   help="annotated fraction 0.01..1.0 (default 0.1; 1.0 for the seq2seq baselines, as in the paper)")
    p.add_argument("--variant", default="sl3", choices=_policy_names(), help="the policy (default: sl3)")
    p.add_argument("--no-pretrain", action="store_true", help="randomly initialised backbones")
    p.add_argument("--no-latent", action="store_true", help="update only on annotated demonstrations")
    p.add_argument("--gold-alignments", action="store_true", help="segment with ALFRED's gold high_idx")
    p.add_argument("--backbone", default=None, help="tiny | minilm | hf:PATH")
    p.add_argument("--iterations", type=int, default=None, help="T of Algorithm 1")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--max-demos", type=int, default=None, help="subset of train demonstrations")
    p.add_argument("--epochs", type=int, default=None, help="max epochs of every model in every update phase")
    p.add_argument("--device", default=None, help="cpu | cuda | cuda:N")
    p.add_argument("--hmm", default=None, choices=["default", "paper", "kind3"],
                   help="first segmentation: sl3's tuned HMM (default), the paper's plain 3-state HMM, or a "
                        "weaker 3-state HMM cut where navigation and interaction alternate (kind3)")
    p.add_argument("--dropout", type=float, default=None, help="dropout of every model (default: the preset's)")
    p.add_argument("--obs-cache", default=None, metavar="PATH", help="observation cache (.npz) to read/write")
    p.add_argument("--stop-after", default=None, metavar="PHASE", help=argparse.SUPPRESS)
    p.set_defaults(func=_train)


def _policy_names() -> tuple[str, ...]:
    from sl3.policies import policy_names

    return policy_names()


def config_from_args(args: argparse.Namespace):  # noqa: ANN201
    from sl3.train.config import preset_config

    from sl3.policies import policy_class

    fraction = args.fraction
    if fraction is None:
        fraction = policy_class(args.variant).default_fraction
    over = dict(variant=args.variant, backbone=args.backbone, iterations=args.iterations, seed=args.seed,
                max_demos=args.max_demos, fraction=fraction, data=args.data, device=args.device,
                max_epochs=args.epochs, q_epochs=args.epochs, controller_epochs=args.epochs, hmm_config=args.hmm, dropout=args.dropout)
    if args.no_pretrain:
        over["pretrained"] = False
    if args.no_latent:
        over["no_latent"] = True
    if args.gold_alignments:
        over["gold_alignments"] = True
    if args.backbone and args.backbone != "tiny" and args.preset in ("quick", "default", "micro"):
        over.setdefault("action_mode", "text")
        over["lr"] = 1e-4
    return preset_config(args.preset, **over)


def _train(args: argparse.Namespace) -> int:
    from sl3.train.run import resume, train
    from sl3.train.sl3 import StopAfterPhase

    cache = Path(args.obs_cache) if args.obs_cache else None
    try:
        if args.resume:
            resume(Path(args.resume), stop_after=args.stop_after, obs_cache=cache)
        else:
            if not args.out:
                raise UsageError("sl3 train needs --out RUN (or --resume RUN)")
            train(config_from_args(args), Path(args.out), stop_after=args.stop_after, obs_cache=cache)
    except StopAfterPhase as stop:
        print(f"stopped after phase {stop}", flush=True)
        return 0
    return 0
