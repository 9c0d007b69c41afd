"""`sl3 train --preset P --out RUN [flags]` and `sl3 train --resume RUN`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from sl3.cli.common import (
    add_data_arg,
    device,
    float_in,
    int_at_least,
    nonempty_text,
    nonnegative_int,
    out_dir,
    out_file,
    positive_int,
    run_dir,
)
from sl3.errors import UsageError

PRESETS = ("quick", "default", "paper", "micro")  # sl3.train.config.PRESETS (not imported: parse stays light)


def register(sub: Any) -> None:
    p = sub.add_parser("train", help="train (SL)^3 or a baseline (paper Algorithm 1)",
                       description="Train (SL)^3, its ablations or a baseline. The run directory holds the "
                                   "resolved config, metrics log, segmentations after every iteration and "
                                   "checkpoints; --resume RUN continues a killed run.")
    p.add_argument("--preset", default="quick", choices=PRESETS, help="quick | default | paper | micro (default: quick)")
    p.add_argument("--out", metavar="RUN", type=out_dir, help="run directory to create")
    p.add_argument("--resume", metavar="RUN", type=run_dir, help="continue the run in RUN from its last checkpoint")
    add_data_arg(p)
    p.add_argument("--fraction", type=float_in(0.01, 1.0), default=None,
                   help="annotated fraction 0.01..1.0 (default 0.1; 1.0 for the seq2seq baselines, as in the paper)")
    p.add_argument("--variant", default=None, choices=_policy_names(), help="the policy (default: sl3)")
    p.add_argument("--no-pretrain", action="store_true", help="randomly initialised backbones")
    p.add_argument("--no-latent", action="store_true", help="update only on annotated demonstrations")
    p.add_argument("--gold-alignments", action="store_true", help="segment with ALFRED's gold high_idx")
    p.add_argument("--backbone", default=None, type=nonempty_text, help="tiny | minilm | hf:PATH")
    p.add_argument("--iterations", type=positive_int, default=None, help="T of Algorithm 1 (>= 1)")
    p.add_argument("--seed", type=nonnegative_int, default=None)
    p.add_argument("--max-demos", type=int_at_least(10), default=None, help="subset of train demonstrations (>= 10)")
    p.add_argument("--epochs", type=positive_int, default=None,
                   help="max epochs of every model in every update phase (>= 1)")
    p.add_argument("--device", default=None, type=device,
                   help="cpu | cuda | cuda:N (a device this machine has)")
    p.add_argument("--hmm", default=None, choices=["default", "paper", "kind3"],
                   help="first segmentation: sl3's tuned HMM (default), the paper's plain 3-state HMM, or a "
                        "weaker 3-state HMM cut where navigation and interaction alternate (kind3)")
    p.add_argument("--dropout", type=float_in(0.0, 1.0, high_open=True), default=None,
                   help="dropout of every model in [0, 1) (default: the preset's)")
    p.add_argument("--obs-cache", default=None, metavar="PATH", type=out_file,
                   help="observation cache (.npz) to read/write (a damaged one is rebuilt)")
    p.add_argument("--stop-after", default=None, metavar="PHASE", help=argparse.SUPPRESS)
    p.epilog = ("Every field of the run's config.json can be set as --section.field=value, e.g. --model.d_model=64 "
                "--optim.lr=1e-4 --algorithm.dp_dev=false; the flags above are aliases of such fields.")
    p.set_defaults(func=_train, accepts_config_flags=True)


def _policy_names() -> tuple[str, ...]:
    from sl3.policies import policy_names

    return policy_names()


# The short flags are aliases of config fields (sl3.train.config); any other field is set with
# --section.field=value (draccus), e.g. --model.d_model=64 --optim.lr=1e-4 --algorithm.dp_dev=false.
ALIASES: dict[str, str] = {
    "data": "data.dir", "fraction": "data.fraction", "max_demos": "data.max_demos", "variant": "algorithm.policy",
    "iterations": "algorithm.iterations", "hmm": "algorithm.hmm", "backbone": "model.backbone",
    "dropout": "model.dropout", "seed": "seed", "device": "device",
}
SWITCHES: dict[str, tuple[str, bool]] = {
    "no_pretrain": ("model.pretrained", False), "no_latent": ("algorithm.no_latent", True),
    "gold_alignments": ("algorithm.gold_alignments", True),
}


def config_from_args(args: argparse.Namespace):  # noqa: ANN201
    from sl3.train.config import epochs_overrides, preset_config

    over: dict[str, Any] = {field: getattr(args, dest) for dest, field in ALIASES.items()}
    over.update({field: value for dest, (field, value) in SWITCHES.items() if getattr(args, dest)})
    over.update(epochs_overrides(args.epochs))
    return preset_config(args.preset, over, extra_args=list(getattr(args, "config_flags", None) or []))


def _train(args: argparse.Namespace) -> int:
    from sl3.train.run import resume, train
    from sl3.train.sl3 import StopAfterPhase

    cache = Path(args.obs_cache) if args.obs_cache else None
    try:
        if args.resume:
            if getattr(args, "config_flags", None):
                raise UsageError(f"--resume continues a run with its own config.json; drop {args.config_flags[0]}")
            if args.out:
                raise UsageError("give --out RUN (a new run) or --resume RUN (an existing one), not both")
            resume(Path(args.resume), stop_after=args.stop_after, obs_cache=cache)
        else:
            if not args.out:
                raise UsageError("sl3 train needs --out RUN (or --resume RUN)")
            _check_new_run_dir(Path(args.out))
            train(config_from_args(args), Path(args.out), stop_after=args.stop_after, obs_cache=cache)
    except StopAfterPhase as stop:
        print(f"stopped after phase {stop}", flush=True)
        return 0
    return 0


def _check_new_run_dir(out: Path) -> None:
    """--out must be new, empty or a run directory (which train() resumes or refuses): sl3 never scatters a
    run's files among someone else's."""
    if out.is_dir() and not (out / "config.json").exists() and any(out.iterdir()):
        raise UsageError(f"--out {out}: the directory exists, is not empty and holds no run; choose a new --out")
