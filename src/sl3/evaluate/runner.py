"""`evaluate_run`: every figure of docs/design.md §5 for one trained run on one split."""

from __future__ import annotations

import hashlib
import json
import logging
import time
from pathlib import Path
from typing import Any, Sequence

import torch

from sl3.alfred.data import load_split
from sl3.alfred.demos import Demonstration, build_demonstrations
from sl3.alfred.paths import resolve_data_dir
from sl3.errors import UsageError
from sl3.io import cache_dir
from sl3.evaluate.agent import NAV_RETRIES, Agent, plan_cap
from sl3.evaluate.config import SECTIONS, EvalConfig
from sl3.logs import summary
from sl3.train.config import TrainConfig
from sl3.train.lock import live_writer, training_note
from sl3.interface.registry import make as make_domain
from sl3.policies import policy_class

log = logging.getLogger(__name__)

__all__ = ["DEV_SPLIT", "SECTIONS", "EvalConfig", "check_run_dir", "dev_demos", "eval_demos", "evaluate_run",
           "load_agent", "observation_cache_path"]

# `--split dev`: the run's own held-out train demonstrations (its manifest's "dev"), not a split of the data
DEV_SPLIT = "dev"


def load_agent(run_dir: Path, use_planner: bool = False, data: str | None = None,
               device: str = "cpu", compose: bool | None = None) -> tuple[Agent, TrainConfig]:
    """The run's trained policy (evaluation mode, its models on `device`) as an agent, and the run's
    config. `data`: the data directory of the domain (default: --data resolution); `compose`: (SL)^3 plans a
    goal of several clauses clause by clause (`SL3Policy.compose`; None: the domain's default, on for ALFRED, where
    it was measured, off elsewhere)."""
    run_dir = Path(run_dir)
    cpath = run_dir / "config.json"
    if not cpath.exists():
        raise UsageError(f"--run {run_dir}: not a run directory (no config.json)")
    cfg = TrainConfig.load(cpath)
    domain = make_domain(cfg.data.domain, **cfg.data.domain_settings(cfg.data.evaluation_data(data)))
    policy = policy_class(cfg.algorithm.policy).load(run_dir, domain.language)
    try:
        policy.require_trained(run_dir)
    except UsageError as exc:  # an unfinished run: say so, and who is training it now if anyone is
        raise UsageError(f"{exc}{training_note(run_dir)}") from None
    if device != "cpu":  # the models are read onto the cpu
        for _, model in policy.models():
            model.to(device)
    # the grounding mask (sl3.sim.grounding) and the retry's check read ALFRED's observation rows; other domains
    # act unmasked and never retry; composed plans were measured on ALFRED's goals only
    alfred = domain.name == "alfred"
    if hasattr(policy, "compose"):
        policy.compose = alfred if compose is None else compose
    return Agent(policy.eval(), use_planner, grounded=alfred, max_plan_len=plan_cap(domain),
                 nav_retries=NAV_RETRIES if alfred else 0), cfg


def check_run_dir(run: str | Path, data: str | None = None) -> None:
    """The run directory's files are whole before any of them is used (sl3.train.rundir), and the
    domain's observations, as `load_agent` builds it with `data`, are as wide as those the run trained on."""
    from sl3.train.rundir import check_observation_widths, check_run, is_finished, phases

    cfg, state = check_run(Path(run), logs=False)
    if not is_finished(Path(run), cfg, state) and live_writer(Path(run)) is not None:
        # read as it is now, never waited for: the models it holds are those of its last finished phase
        log.warning("%s has not finished training (phases done: %d of %d)%s; using the models it holds now",
                    run, len(state.done), len(phases(cfg)), training_note(Path(run)))
    check_observation_widths(Path(run), make_domain(cfg.data.domain,
                                                    **cfg.data.domain_settings(cfg.data.evaluation_data(data))).observation_spec)


def observation_cache_path(split: str, demos: Sequence[Demonstration], domain: Any = None) -> Path:
    """Where the observations of these demonstrations' episodes are cached (keyed by their episode ids, the
    simulator's world version, so a changed world model, e.g. of unseen scenes, is replayed again, and the
    domain's settings other than its data directory, e.g. the object memory)."""
    from sl3.sim.replay import world_version

    settings = {k: v for k, v in (domain.settings() if domain is not None else {}).items() if k != "data_dir"}
    ids = world_version() + (json.dumps(settings, sort_keys=True) if settings else "") + "".join(
        sorted({d.episode_id for d in demos}))
    return cache_dir() / f"obs-{split}-{hashlib.sha256(ids.encode()).hexdigest()[:12]}.npz"


def eval_demos(data_dir: Path, split: str, limit: int | None, all_annotations: bool) -> list[Demonstration]:
    """The demonstrations evaluated: any split present (valid_unseen included: evaluating on a held-out
    split is what it is for; its scenes are built the unseen way, see sl3.sim.scene)."""
    from sl3.alfred.splits import require_split

    require_split(data_dir, split)
    trajs = load_split(data_dir, split).trajectories
    if limit is not None and limit < len(trajs):
        # evenly spaced over the split (its file is grouped by task type), so every type is represented
        trajs = tuple(trajs[round(i * len(trajs) / limit)] for i in range(limit))
    demos = build_demonstrations(trajs)
    if not all_annotations:  # one (the first valid) annotation per trajectory
        seen: set[str] = set()
        demos = [d for d in demos if not (d.trajectory.task_id in seen or seen.add(d.trajectory.task_id))]
    return demos


def dev_demos(data_dir: Path, run_dir: Path, limit: int | None, all_annotations: bool) -> list[Demonstration]:
    """`--split dev`: the train trajectories of the run's dev demonstrations (`manifest.json` "dev": with the
    default dev split, the floor plans held out of its training), all of them or `limit` evenly spaced in the
    train file's order as `eval_demos` spaces a split; of each, only the annotations the manifest holds out
    (one, the first, unless `all_annotations`). UsageError for a run without a manifest, and for data that
    lacks some of the run's dev demonstrations (another data directory than the one it was trained on)."""
    from sl3.alfred.splits import require_split
    from sl3.train.manifest import Manifest

    mpath = Path(run_dir) / "manifest.json"
    if not mpath.exists():
        raise UsageError(f"--split dev: {run_dir} has no manifest.json, so it has no held-out dev demonstrations; "
                         "evaluate it on a split of the data (--split valid_seen)")
    dev = set(Manifest.load(mpath).dev)
    if not dev:
        raise UsageError(f"--split dev: {mpath} holds out no dev demonstration (trained with data.dev_fraction 0); "
                         "evaluate it on a split of the data (--split valid_seen)")
    require_split(data_dir, "train")
    # ALFRED's demo id is "TASK_ID:ANNOTATION" (sl3.alfred.demos): the trajectories are found before any is built
    episodes = {i.rsplit(":", 1)[0] for i in dev}
    trajs = [t for t in load_split(data_dir, "train").trajectories if t.task_id in episodes]
    found = {d.demo_id for d in build_demonstrations(trajs)} & dev
    if found != dev:
        raise UsageError(f"--split dev: {len(dev - found)} of the {len(dev)} dev demonstrations of {mpath} are not "
                         f"in {data_dir}'s train split (e.g. {sorted(dev - found)[0]}); evaluate with the data the "
                         "run was trained on (--data)")
    if limit is not None and limit < len(trajs):
        trajs = [trajs[round(i * len(trajs) / limit)] for i in range(limit)]
    demos = [d for d in build_demonstrations(trajs) if d.demo_id in dev]
    if not all_annotations:
        seen: set[str] = set()
        demos = [d for d in demos if not (d.trajectory.task_id in seen or seen.add(d.trajectory.task_id))]
    return demos


def evaluate_run(run_dir: Path, config: EvalConfig | None = None) -> dict[str, Any]:
    """Every section of `config` (default: `EvalConfig()`, every section on all of valid_seen) for one
    trained run: the result `sl3 evaluate --json` prints."""
    with torch.no_grad():
        return _evaluate(Path(run_dir), config if config is not None else EvalConfig())


def _evaluate(run_dir: Path, c: EvalConfig) -> dict[str, Any]:
    from sl3.evaluate import offline, online

    if TrainConfig.load(run_dir / "config.json").data.domain != "alfred":  # closed loop in the domain's own env
        if c.split == DEV_SPLIT:
            raise UsageError(f"--split dev: the held-out train demonstrations are evaluated for ALFRED runs only; "
                             f"{run_dir} is a {TrainConfig.load(run_dir / 'config.json').data.domain} run")
        if c.nav_retries:  # None: this domain's default, no retries
            raise UsageError(f"--nav-retries: the check reads ALFRED's object rows; {run_dir} is a "
                             f"{TrainConfig.load(run_dir / 'config.json').data.domain} run")
        from sl3.evaluate.closed_loop import evaluate_online_domain

        agent, cfg = load_agent(run_dir, data=c.data, device=c.device, compose=c.compose)
        return evaluate_online_domain(run_dir, c, agent.policy, cfg)
    data_dir = resolve_data_dir(c.data)
    agent, cfg = load_agent(run_dir, data=c.data, device=c.device, compose=c.compose)
    retries = NAV_RETRIES if c.nav_retries is None else c.nav_retries
    agent = Agent(agent.policy, descriptions=c.descriptions, grounded=c.grounded, nav_retries=retries)
    domain = make_domain(cfg.data.domain, **cfg.data.domain_settings(c.data))
    if c.split == DEV_SPLIT:
        demos = dev_demos(data_dir, run_dir, c.limit, c.all_annotations)
    else:
        demos = eval_demos(data_dir, c.split, c.limit, c.all_annotations)
    # the cache is named by the split the episodes are read from (dev episodes are train's)
    store = domain.observations(demos, observation_cache_path("train" if c.split == DEV_SPLIT else c.split,
                                                              demos, domain))
    policy = agent.policy
    out: dict[str, Any] = {"run": str(run_dir), "policy": cfg.algorithm.policy, "split": c.split,
                           "descriptions": c.descriptions, "grounded": c.grounded, "nav_retries": retries,
                           "compose": bool(getattr(agent.policy, "compose", False)),
                           "demonstrations": len(demos), "trajectories": len({d.trajectory.task_id for d in demos})}
    timing: dict[str, float] = {}
    steps, fails = c.max_subtask_steps, c.max_fails

    def timed(name: str, fn):  # noqa: ANN001, ANN202
        t0 = time.time()
        log.info("evaluating %s on %s ...", name, c.split)
        out[name] = fn()
        timing[name] = round(time.time() - t0, 1)
        summary(log, f"{name} on {c.split}: {_headline(out[name])} ({timing[name]:.1f} s)")

    if "offline" in c.sections:
        timed("offline", lambda: offline.offline_subtasks(agent, demos, store))
    if "plan" in c.sections:
        timed("plan", lambda: offline.plan_metrics(agent, demos))
    if "segmentation" in c.sections:
        if policy.segments:
            timed("segmentation", lambda: offline.dp_segmentation(agent.executor, demos, store, cfg.model.max_segment_len))
        else:
            out["segmentation"] = {"note": f"{cfg.algorithm.policy} does not segment"}
    env = domain.make_env(max_steps=1000) if c.online else None
    if "online" in c.sections:
        timed("online", lambda: online.online_subtasks(agent, env, demos, steps, fails))
    trajs = [d.trajectory for d in demos]
    goals = [d.goal for d in demos]
    if "end_to_end" in c.sections:
        timed("end_to_end", lambda: online.end_to_end(agent, env, trajs, goals, 1000, steps, fails))
    if "end_to_end_planner" in c.sections:
        if not policy.flat:
            planner_agent = Agent(policy, use_planner=True, grounded=c.grounded)
            timed("end_to_end_planner", lambda: online.end_to_end(planner_agent, env, trajs, goals, 1000, steps, fails))
        else:
            out["end_to_end_planner"] = {"note": "the planner variant applies to (SL)^3 only"}
    out["scene_sources"] = _scene_sources(cfg.data.domain, data_dir, [d.trajectory for d in demos])
    if "ladder" in c.sections:
        from sl3.evaluate.ladder import ladder

        seen_ids: set[str] = set()  # one demonstration (annotation) per episode
        one_per_episode = [d for d in demos if not (d.episode_id in seen_ids or seen_ids.add(d.episode_id))]
        timed("ladder", lambda: ladder(agent, env, one_per_episode, max_subtask_steps=steps, max_fails=fails))
    out["wall_s"] = timing
    return out


def _headline(section: dict[str, Any]) -> str:
    """A section's main figure for the log: its pooled rate, success rate or accuracy, else its note."""
    for key in ("mean", "success_rate", "step"):
        r = section.get(key)
        if isinstance(r, dict) and r.get("rate") is not None:
            return f"{100 * r['rate']:.1f}% of {r.get('n')}"
    if isinstance(section.get("accuracy"), float):
        return f"accuracy {100 * section['accuracy']:.1f}% over {section.get('n_demos')} demos"
    if isinstance(section.get("rows"), list):
        return f"{len(section['rows'])} rungs"
    return str(section.get("note", "done"))


def _scene_sources(domain: str, data_dir: Path, trajs: Sequence[Any]) -> dict[str, Any] | None:
    """What the simulator's scenes of these episodes were built from (seen floor plans vs unseen ones,
    which never use the evaluated episode's own expert route): sl3.sim.scene.scene_sources."""
    if domain != "alfred":
        return None
    from sl3.sim.scene import scene_sources

    return scene_sources(data_dir, trajs)
