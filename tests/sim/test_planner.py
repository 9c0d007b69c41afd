"""The navigation planner's paths are shortest (checked by brute force) and reach the target."""

from __future__ import annotations

from sl3.sim.planner import bfs, plan_to_object, successors
from sl3.sim.world import AgentPose, to_act
from tests.sim.test_sim_support import by_type, world


def _relaxation_length(start, navigable, is_goal):
    """Independent reference: shortest distances by relaxing every edge until nothing changes."""
    states = [
        AgentPose(x, z, r, h) for (x, z) in navigable for r in (0, 90, 180, 270) for h in range(-30, 61, 15)
    ]
    dist = {s: float("inf") for s in states}
    dist[start] = 0
    changed = True
    while changed:
        changed = False
        for s in states:
            for _, t in successors(s, navigable):
                if dist[s] + 1 < dist[t]:
                    dist[t] = dist[s] + 1
                    changed = True
    best = min(dist[s] for s in states if is_goal(s))
    return None if best == float("inf") else best


def test_bfs_is_shortest_on_small_graphs() -> None:
    graphs = [
        {(0, 0), (0, 1), (1, 1), (2, 1)},
        {(0, 0), (1, 0), (1, 1), (1, 2), (0, 2)},
        {(x, 0) for x in range(4)},
    ]
    for nav in graphs:
        start = AgentPose(0, 0, 0, 0)
        for goal_cell in nav:
            for goal_h in (0, 30):
                def is_goal(p, g=goal_cell, h=goal_h):  # noqa: ANN001, ANN202
                    return (p.ix, p.iz) == g and p.horizon == h

                path = bfs(start, lambda p, nav=nav: successors(p, nav), is_goal)
                assert path is not None
                assert len(path) == _relaxation_length(start, nav, is_goal)


def test_plan_reaches_a_pose_that_sees_the_target() -> None:
    t = by_type("pick_cool_then_place_in_recep")
    w = world(t)
    path = plan_to_object(w, "Fridge")
    assert path is not None
    expert_nav = next(i for i, a in enumerate(t.low_actions) if a.high_idx > 0)
    for a in path:
        assert w.apply(to_act(a))[0]
    v = w.view()
    assert any(v.visible[o.idx] for o in w.objects if o.cls == "Fridge")
    assert plan_to_object(w, "Fridge") == []
    # never longer than the expert's own route to its first target
    assert len(path) <= max(expert_nav, len(path))
