"""Floor-plan reconstruction: navigation graph and static objects from the data."""

from __future__ import annotations

import numpy as np

from sl3.alfred.data import load_layout
from sl3.sim.scene import format_object_id, grid_index, parse_object_id, scenes_from_trajectories
from tests.sim.test_sim_support import data_dir, samples


def test_object_id_round_trip() -> None:
    cls, pos = parse_object_id("Fridge|-02.10|+00.00|+01.07")
    assert cls == "Fridge" and pos == (-2.10, 0.0, 1.07)
    assert format_object_id(cls, *pos) == "Fridge|-02.10|+00.00|+01.07"
    assert parse_object_id("Sink|-01.79|+00.90|-03.75|SinkBasin")[0] == "SinkBasin"


def test_navigation_graph_contains_layout_and_expert_positions() -> None:
    t = samples()[0]
    scene = scenes_from_trajectories(data_dir(), [t])[t.scene.floor_plan]
    layout = load_layout(data_dir(), t.scene.floor_plan)
    lay = {(grid_index(x), grid_index(z)) for x, z in layout.navigable}
    assert lay <= scene.navigable and scene.layout_points == len(lay)
    p = t.scene.init_pose
    assert (grid_index(p.x), grid_index(p.z)) in scene.navigable


def test_static_objects_from_ids_and_openables() -> None:
    t = samples()[0]
    scene = scenes_from_trajectories(data_dir(), [t])[t.scene.floor_plan]
    layout = load_layout(data_dir(), t.scene.floor_plan)
    for oid in layout.openable:
        assert oid in scene.statics and scene.statics[oid].interact_pose == layout.openable[oid]
    for a in t.low_actions:
        for oid in (a.object_id, a.receptacle_id):
            if oid and parse_object_id(oid)[0] not in scene.pickupable_classes:
                assert oid in scene.statics
    for s in scene.statics.values():
        assert s.points.shape[1] == 3 and np.allclose(s.points[0], s.position)
