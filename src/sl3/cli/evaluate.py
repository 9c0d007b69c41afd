"""`sl3 evaluate`, `sl3 plan` and `sl3 reproduce`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from sl3.cli.common import add_data_arg, device, nonempty_text, nonnegative_int, out_dir, out_file, positive_int, run_dir
from sl3.errors import UsageError
from sl3.evaluate.agent import NAV_RETRIES


def register(sub: Any) -> None:
    ev = sub.add_parser("evaluate", help="every figure of a trained run on a split (offline, plans, online, end-to-end)")
    ev.add_argument("--run", required=True, metavar="RUN", type=run_dir, help="run directory written by `sl3 train`")
    add_data_arg(ev)
    ev.add_argument("--split", default="valid_seen", help="split to evaluate on: any split the data has, or dev (the run's held-out train "
                    "demonstrations, its manifest's dev)")
    ev.add_argument("--limit", type=positive_int, default=None, metavar="N",
                    help="N >= 1 trajectories evenly spaced over the split")
    ev.add_argument("--all-annotations", action="store_true", help="every (trajectory, annotation) pair, not one per trajectory")
    ev.add_argument("--sections", default=",".join(_sections()), help="comma-separated subset of the evaluations")
    ev.add_argument("--ood", action="store_true",
                    help="only the built-in out-of-distribution goals (paper Appendix A): pi_C's plans judged per "
                         "category (docs/evaluation.md)")
    ev.add_argument("--max-fails", type=_max_fails, default=10, metavar="N",
                    help="end an online episode at its N-th action the simulator refuses (ALFRED's rule, default 10; "
                         "'none': never)")
    ev.add_argument("--descriptions", choices=["controller", "gold"], default="controller",
                    help="what pi_E executes in the offline and online subtask protocols: pi_C's step teacher-forced "
                         "on the gold plan prefix (default, the paper's) or the human step (gold), to separate "
                         "controller from executor errors")
    ev.add_argument("--no-grounding", dest="grounded", action="store_false",
                    help="online, let pi_E take its raw argmax action, even on objects out of view (the ablation of "
                         "sl3.sim.grounding; default: only actions on what it can point at)")
    ev.add_argument("--nav-retries", type=nonnegative_int, default=None, metavar="N",
                    help="online and end to end: run a navigation step again, at most N times, where pi_E stopped it "
                         "and nothing the plan's next step names is in view (re-planning after a failed step; "
                         f"default {NAV_RETRIES} for ALFRED runs; 0: the paper's protocol)")
    ev.add_argument("--compose", action=argparse.BooleanOptionalAction, default=None,
                    help="(SL)^3: --no-compose plans every goal whole, as the paper's pi_C (default for ALFRED runs, "
                         "off for other domains: a goal of several clauses is "
                         "planned clause by clause and the plans joined where no training goal has its clause structure; "
                         "docs/models.md, 'Goals of several clauses')")
    ev.add_argument("--device", default="cpu", type=device, help="where the models run: cpu | cuda | cuda:N (default: cpu)")
    ev.add_argument("--num_threads", "--num-threads", type=positive_int, default=None, metavar="N",
                    help="torch's CPU threads (default: torch's own, one a core). An evaluation runs one step of "
                         "one episode at a time, ops too small to share: beside other work, 1 was 3.9x faster")
    ev.add_argument("--out", metavar="PATH", type=out_file, help="also write the JSON result here (a file)")
    ev.add_argument("--json", action="store_true")
    ev.set_defaults(func=_evaluate)

    pl = sub.add_parser("plan", help="the controller's plan for any goal text")
    pl.add_argument("goal", metavar="GOAL", type=nonempty_text, help="the goal text (not empty)")
    pl.add_argument("--run", required=True, metavar="RUN", type=run_dir)
    pl.add_argument("--beam", type=positive_int, default=1, help="beam size (>= 1)")
    pl.add_argument("--compose", action=argparse.BooleanOptionalAction, default=None,
                    help="(SL)^3: --no-compose plans the goal whole (default for ALFRED runs, off for other domains: a "
                         "goal of several clauses in a structure no training goal has, clause by clause)")
    pl.add_argument("--device", default="cpu", type=device, help="where the models run (default: cpu)")
    pl.add_argument("--json", action="store_true")
    pl.set_defaults(func=_plan)

    cu = sub.add_parser("curves", help="a run's training curves: NLL per epoch, segmentation and label quality per iteration")
    cu.add_argument("--run", required=True, metavar="RUN", type=run_dir, help="run directory written by `sl3 train`")
    cu.add_argument("--out", metavar="PNG", type=out_file, help="also draw the curves into this PNG file")
    cu.add_argument("--json", action="store_true")
    cu.set_defaults(func=_curves)

    rp = sub.add_parser("reproduce", help="train the variants and write report.md with the paper's figures beside ours",
                        epilog="With --domain babyai: (SL)^3 (10% annotated), seq2seq and seq2seq2seq trained on the "
                               "same --demos N demonstrations of --level, each evaluated closed loop in Minigrid on the "
                               "same --limit fresh episodes; every field of the runs' config can be set as "
                               "--section.field=value (e.g. --num_threads=1).")
    rp.add_argument("--preset", default="quick", choices=_preset_names())
    rp.add_argument("--out", default=None, metavar="DIR", type=out_dir,
                    help="default: runs/reproduce-PRESET (with --domain babyai: runs/reproduce-babyai-LEVEL-PRESET)")
    add_data_arg(rp)
    rp.add_argument("--domain", default=None, type=nonempty_text, metavar="NAME",
                    help="alfred (default) | babyai: the report of a domain evaluated closed loop in its own env")
    rp.add_argument("--level", default=None, type=nonempty_text, metavar="LEVEL",
                    help="BabyAI level, e.g. GoToLocal, GoToSeq, SynthSeq, BossLevel (with --domain babyai)")
    rp.add_argument("--demos", type=positive_int, default=None, metavar="N",
                    help="BabyAI: N bot demonstrations, all of them trained on (with --domain babyai; default 1000)")
    rp.add_argument("--split", default=None, type=_splits, metavar="SPLIT[,SPLIT...]",
                    help="ALFRED: the split every table is computed on (default valid_seen); more splits after a "
                         "comma (e.g. valid_seen,dev or valid_seen,dev:250) are evaluated for the side by side of "
                         "(SL)^3 and the flat policies on every split, each on --limit trajectories or its own :N")
    rp.add_argument("--limit", type=positive_int, default=None,
                    help="evaluate on N trajectories evenly spaced over the split (quick: 60, micro: 8); with "
                         "--domain babyai on N fresh episodes (micro: 20, else 100)")
    rp.add_argument("--seeds", type=positive_int, default=1, help="seeds per variant (>= 1)")
    rp.add_argument("--epochs", type=positive_int, default=None, help="max epochs of every model (default: the preset's)")
    rp.add_argument("--experiments", action="store_true",
                    help="the supervision curve and the ablations over --seeds seeds instead of the report's variants")
    rp.add_argument("--fractions", type=_fractions, default=None, metavar="F,F,...",
                    help="annotated fractions of the supervision curve (default 0.01,0.02,0.05,0.1,0.2,0.5,1)")
    rp.add_argument("--jobs", type=positive_int, default=1,
                    help="runs trained and evaluated at once, each in its own process with cores/N torch threads "
                         "(default 1; `make reproduce` uses 2)")
    rp.add_argument("--runs", type=lambda v: [k.strip() for k in v.split(",") if k.strip()], default=None,
                    metavar="KEY,KEY,...",
                    help="ALFRED: only these of the report's runs, by key (e.g. sl3-10,seq2seq,seq2seq2seq: the "
                         "side by side without the default preset's ablations and supervision curve)")
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=_reproduce, accepts_config_flags=True)


def _splits(text: str) -> tuple[tuple[str, int | None], ...]:
    """SPLIT[,SPLIT[:N]...]: the report's split, then the comparison's, each of those with its own limit N."""
    items = [x.strip() for x in text.split(",")]
    out: list[tuple[str, int | None]] = []
    for i, item in enumerate(items):
        name, colon, n = item.partition(":")
        name = name.strip()
        if not name:
            raise argparse.ArgumentTypeError(f"{text!r}: expected split names separated by commas, e.g. valid_seen,dev")
        if colon and i == 0:
            raise argparse.ArgumentTypeError(f"{text!r}: the first split's trajectories are --limit's; a later split "
                                             "may take its own (e.g. valid_seen,dev:250)")
        if colon and not (n.strip().isdigit() and int(n) >= 1):
            raise argparse.ArgumentTypeError(f"{text!r}: {item!r}: N in SPLIT:N must be an integer >= 1")
        out.append((name, int(n) if colon else None))
    if len({name for name, _ in out}) != len(out):
        raise argparse.ArgumentTypeError(f"{text!r}: a split is named twice")
    return tuple(out)


def _fractions(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated fractions such as 0.1,0.5,1") from None
    if not vals or not all(0.01 <= v <= 1.0 for v in vals):
        raise argparse.ArgumentTypeError(f"{text!r}: every fraction must be in [0.01, 1]")
    return vals


def _max_fails(text: str) -> int | None:
    if text.lower() == "none":
        return None
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer or 'none', got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer or 'none', got {value}")
    return value


def _sections() -> tuple[str, ...]:
    from sl3.evaluate.config import SECTIONS

    return SECTIONS


def _preset_names() -> tuple[str, ...]:
    from sl3.train.config import PRESETS

    return tuple(PRESETS)


def _evaluate(args: argparse.Namespace) -> int:
    from sl3.cli import emit
    from sl3.evaluate.runner import check_run_dir

    if args.num_threads:
        import torch

        torch.set_num_threads(args.num_threads)

    if args.ood:
        from sl3.evaluate.ood import heldout_goals, ood_report, render_ood
        from sl3.evaluate.runner import load_agent

        check_run_dir(args.run)
        agent, cfg = load_agent(Path(args.run), device=args.device, compose=args.compose)
        if agent.controller is None:
            raise UsageError(f"--ood needs a controller; the {cfg.algorithm.policy} run has none")
        res = ood_report(agent.policy)
        res["held_out"] = {"set": "held-out", **ood_report(agent.policy, heldout_goals())}
        _write(args.out, res)
        emit(res, args.json, render_ood)
        return 0
    from sl3.evaluate.config import EvalConfig
    from sl3.evaluate.runner import evaluate_run
    from sl3.evaluate.tables import render_evaluation

    config = EvalConfig(split=args.split, data=args.data, limit=args.limit, sections=args.sections,
                        all_annotations=args.all_annotations, descriptions=args.descriptions,
                        grounded=args.grounded, nav_retries=args.nav_retries, compose=args.compose,
                        max_fails=args.max_fails,
                        device=args.device)
    check_run_dir(args.run, args.data)
    res = evaluate_run(Path(args.run), config)
    _write(args.out, res)
    emit(res, args.json, render_evaluation)
    return 0


def _write(path: str | None, res: dict[str, Any]) -> None:
    from sl3.io import atomic_write_text

    if path:  # atomically: an earlier result at PATH stays whole if this write fails
        atomic_write_text(path, json.dumps(res, indent=1))


def _plan(args: argparse.Namespace) -> int:
    from sl3.cli import emit
    from sl3.evaluate.ood import well_formed
    from sl3.evaluate.runner import check_run_dir, load_agent

    check_run_dir(args.run)
    agent, cfg = load_agent(Path(args.run), device=args.device, compose=args.compose)
    plan = agent.plan(args.goal, beam_size=args.beam)
    res: dict = {"goal": args.goal, "plan": plan}
    if hasattr(agent.policy, "composes") and agent.policy.composes(args.goal):  # the clauses it was planned by
        res["clauses"] = agent.controller.clauses(args.goal)
    if cfg.data.domain == "alfred":  # ALFRED's skill reading of the steps (sl3.evaluate.ood)
        ok, skills = well_formed(plan)
        res.update(skills=skills, well_formed=ok)
    emit(res, args.json, lambda r: "\n".join([f"goal: {r['goal']}"] + [f"{i + 1}. {s}" for i, s in enumerate(r["plan"])]))
    return 0


def _curves(args: argparse.Namespace) -> int:
    from sl3.cli import emit
    from sl3.evaluate.training_curves import render_curves, training_curves, write_curves
    from sl3.train.rundir import check_run

    check_run(Path(args.run), logs=False)
    res = training_curves(Path(args.run))
    if args.out:
        drawn = write_curves(Path(args.run), Path(args.out))
        res["figure"] = None if drawn is None else str(drawn)
    emit(res, args.json, render_curves)
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    import signal

    from sl3.errors import Stopped
    from sl3.train.stop import stop_on_signals

    domain = args.domain or "alfred"
    if domain == "alfred":
        if args.level is not None or args.demos is not None:
            raise UsageError("--level and --demos are BabyAI's settings: add --domain babyai")
        if getattr(args, "config_flags", None):
            raise UsageError(f"{args.config_flags[0]}: ALFRED's reproduce sets its runs' configs itself (--preset, "
                             "--epochs); --section.field=value flags go with --domain babyai")
        out = Path(args.out or f"runs/reproduce-{args.preset}")
        hint = f"resume with `sl3 reproduce --preset {args.preset} --out {out}` and the same other flags"
        run = _reproduce_in
    else:
        out, hint = _domain_out(args)
        run = _reproduce_domain
    # a stop anywhere (each run's training stops at a safe point, sl3.train.stop) resumes by running this again
    try:
        with stop_on_signals(hint):
            return run(args, out)
    except Stopped as exc:  # a run's own line says `sl3 train --resume RUN`: the whole reproduce resumes instead
        raise Stopped(f"stopped by {signal.Signals(exc.signum).name}; {hint}", exc.signum) from None


def _reproduce_in(args: argparse.Namespace, out: Path) -> int:
    from sl3.cli import emit
    from sl3.evaluate.report import reproduce

    from sl3.evaluate.report_inputs import check_runs, drop_damaged_results
    from sl3.train.config import epochs_overrides

    (split, _), *also = args.split or (("valid_seen", None),)
    if args.experiments and also:
        raise UsageError(f"--split: --experiments evaluates on one split ({split}; the side by side on several is "
                         "the report's)")
    check_runs(out)  # a damaged trained run stops here, with what to do
    drop_damaged_results(out, split)  # a damaged cached evaluation is computed again

    extra = epochs_overrides(args.epochs)
    if args.experiments and args.runs is not None:
        raise UsageError("--runs chooses among the report's runs; --experiments trains the supervision curve and the "
                         "ablations (--fractions, --seeds choose there)")
    if args.experiments:
        from sl3.evaluate.experiments import FRACTIONS, run_experiments

        from sl3.evaluate.report import default_limit

        limit = args.limit if args.limit is not None else default_limit(args.preset)
        summary = run_experiments(args.preset, out, args.data, split, limit, args.seeds, extra,
                                  args.fractions or FRACTIONS, jobs=args.jobs)
        emit(summary, args.json, lambda r: f"report: {out / 'experiments.md'}\n" + "\n".join(
            f"{c['claim']}: {'held' if c['held'] else 'not held'}" for c in r["claims"]))
        return 0
    res = reproduce(args.preset, out, data=args.data, split=split, limit=args.limit,
                    seeds=args.seeds, extra=extra, jobs=args.jobs, runs=args.runs, also=also)
    emit(res, args.json, lambda r: f"report: {r['report']}")
    return 0


DEFAULT_BABYAI_DEMOS = 1000  # the GoToLocal figures of docs/babyai.md


def _domain_out(args: argparse.Namespace) -> tuple[Path, str]:
    """The report directory of a domain's reproduce and the line that says how to resume it; its flags checked."""
    if args.domain != "babyai":
        raise UsageError(f"--domain {args.domain}: `sl3 reproduce` reports on alfred and babyai (a domain evaluated "
                         "closed loop in its own environment)")
    if args.level is None:
        raise UsageError("--domain babyai needs --level LEVEL (e.g. GoToLocal, GoToSeq, SynthSeq, BossLevel)")
    for flag, given in (("--split", args.split is not None), ("--experiments", args.experiments),
                        ("--fractions", args.fractions is not None), ("--seeds", args.seeds != 1),
                        ("--runs", args.runs is not None)):
        if given:
            raise UsageError(f"{flag} is ALFRED's reproduce; with --domain babyai the report has one seed of "
                             "(SL)^3, seq2seq and seq2seq2seq, evaluated on fresh episodes (--limit)")
    from sl3.domains.babyai.domain import level_name

    level = level_name(args.level)
    out = Path(args.out or f"runs/reproduce-babyai-{level}-{args.preset}")
    demos = args.demos or DEFAULT_BABYAI_DEMOS
    flags = " ".join(getattr(args, "config_flags", None) or [])
    hint = (f"resume with `sl3 reproduce --domain babyai --level {level} --demos {demos} --preset {args.preset} "
            f"--out {out}{' ' + flags if flags else ''}` and the same other flags")
    return out, hint


def _reproduce_domain(args: argparse.Namespace, out: Path) -> int:
    from sl3.cli import emit
    from sl3.evaluate.closed_loop import EVAL_SPLIT
    from sl3.evaluate.report_domain import babyai_settings, reproduce_domain
    from sl3.evaluate.report_inputs import check_runs, drop_damaged_results
    from sl3.train.config import epochs_overrides

    check_runs(out)  # a damaged trained run stops here, with what to do
    drop_damaged_results(out, EVAL_SPLIT)  # a damaged cached evaluation is computed again
    res = reproduce_domain(args.preset, out, babyai_settings(args.level, args.demos or DEFAULT_BABYAI_DEMOS),
                           data=args.data, limit=args.limit, extra=epochs_overrides(args.epochs),
                           flags=tuple(getattr(args, "config_flags", None) or ()), jobs=args.jobs)
    emit(res, args.json, lambda r: f"report: {r['report']}")
    return 0
