"""`sl3 sim replay` and `sl3 sim render`: the symbolic simulator's command line.

The lead wires `register_sim(subparsers)` into sl3.cli.data.
"""

from __future__ import annotations

import argparse
from typing import Any

from sl3.cli.common import add_data_arg, nonnegative_int, out_dir, out_file, positive_int
from sl3.errors import UsageError


def register_sim(subparsers: Any) -> None:
    p = subparsers.add_parser("sim", help="the symbolic ALFRED simulator: expert replay, pictures")
    sub = p.add_subparsers(dest="sim_verb", metavar="SUBVERB")

    r = sub.add_parser("replay", help="replay every expert trajectory; write the observation cache")
    r.add_argument("--split", required=True)
    add_data_arg(r)
    r.add_argument(
        "--out", default=None, type=out_dir, help="cache directory: writes OUT/SPLIT.npz (per-step observations)"
    )
    r.add_argument("--limit", type=positive_int, default=None, help="replay only the first N >= 1 trajectories")
    r.add_argument("--workers", type=positive_int, default=2, help="worker processes (>= 1, default 2)")
    r.add_argument("--json", action="store_true", help="print one JSON object")
    r.set_defaults(func=_replay)

    d = sub.add_parser("render", help="draw a state (PNG) or an expert episode (GIF) from above")
    d.add_argument("--split", required=True)
    add_data_arg(d)
    d.add_argument("--index", type=nonnegative_int, default=0, help="trajectory index in the split (>= 0)")
    d.add_argument("--step", type=nonnegative_int, default=0, help="draw the state after this many expert actions")
    d.add_argument("--out", required=True, type=out_file, help="PNG file")
    d.add_argument("--gif", default=None, type=out_file, help="also write the whole expert episode as an animated GIF")
    d.set_defaults(func=_render)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _render_replay(s: dict[str, Any]) -> str:
    lines = [
        (
            f"split {s['split']}: {s['trajectories']} trajectories, replay success {100 * s['success_rate']:.2f}%, "
            f"false-accept rate {100 * s['false_accept_rate']:.2f}% ({s.get('interactions_checked', 0)} interactions), "
            f"{s.get('wall_s', 0)} s"
        ),
    ]
    for k, v in s["by_task_type"].items():
        lines.append(f"  {k:36s} {100 * v:6.2f}%  ({s['by_task_type_count'][k]})")
    if s["failures"]:
        lines.append(f"failures ({len(s['failures'])}):")
        for f in s["failures"][:50]:
            lines.append(
                f"  {f['task_id']} step {f['step']} {f['action']} {f.get('object') or ''}: {f['reason']}"
            )
        if len(s["failures"]) > 50:
            lines.append(f"  ... and {len(s['failures']) - 50} more (use --json)")
    src = s.get("scene_sources")
    if src and src.get("unseen_floor_plans"):  # say when scenes were built without the episodes' own routes
        lines.append(
            f"scenes: {len(src['unseen_floor_plans'])} unseen floor plans ({src['unseen_trajectories']} trajectories) "
            f"built the unseen way: layout, other episodes (>= {src['other_episodes']}), own initial state, "
            "never the episode's own expert route"
        )
    if "cache" in s:
        lines.append(f"observation cache: {s['cache']}")
    return "\n".join(lines)


def _replay(args: argparse.Namespace) -> int:
    from sl3.alfred.paths import resolve_data_dir
    from sl3.sim.replay import replay_split
    from sl3.alfred.splits import require_split
    from sl3.cli import emit

    data = resolve_data_dir(args.data)
    require_split(data, args.split)  # any split present, valid_unseen included (scenes built the unseen way)
    if args.limit is not None and args.limit <= 0:
        raise UsageError("--limit must be positive")
    run = replay_split(data, args.split, limit=args.limit, out_dir=args.out,
                       workers=max(1, args.workers))  # fmt: skip
    emit(run.summary, args.json, _render_replay)
    return 0


def _render(args: argparse.Namespace) -> int:
    from sl3.alfred.data import load_split
    from sl3.alfred.paths import resolve_data_dir
    from sl3.sim.render import save_episode_gif, save_png
    from sl3.sim.scene import SceneLibrary
    from sl3.sim.world import World, to_act
    from sl3.alfred.splits import require_split

    data = resolve_data_dir(args.data)
    require_split(data, args.split)
    trajs = load_split(data, args.split, limit=args.index + 1).trajectories
    if args.index < 0 or args.index >= len(trajs):
        raise UsageError(
            f"--index {args.index} out of range: split {args.split} has {len(trajs)} usable trajectories there"
        )
    t = trajs[args.index]
    lib = SceneLibrary(data)
    world = World(lib.for_trajectory(t), t, lib.constants)
    if not 0 <= args.step <= len(t.low_actions):
        raise UsageError(f"--step must be in 0..{len(t.low_actions)}")
    for a in t.low_actions[: args.step]:
        world.apply(to_act(a))
    save_png(world, args.out, f"{t.task_id} ({t.scene.floor_plan}) after {args.step} actions")
    print(f"wrote {args.out}")
    if args.gif:
        world = World(lib.for_trajectory(t), t, lib.constants)
        save_episode_gif(world, t, args.gif)
        print(f"wrote {args.gif}")
    return 0
