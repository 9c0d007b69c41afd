"""What q reads of the observations (`model.q_view`): the view after each segment's last action, of every
segment or of navigation segments only, each segment end described once."""

from __future__ import annotations

import torch

from sl3.interface import ActionSpec, Demonstration, Observations
from sl3.segmentation.io import Segmentation


def _demo(n: int) -> Demonstration:
    acts = tuple(ActionSpec("MoveAhead" if i % 3 else "PickupObject", None, None) for i in range(n))
    return Demonstration(demo_id="d", episode_id="e", group="f", goal="g", descriptions=("a",), actions=acts,
                         gold_segments=())


class _DemoStore:
    """Observations of one 9-action episode whose step t shows exactly kind t % 3 of a 3-kind spec."""

    def demo(self, episode_id: str) -> Observations:
        feats = torch.zeros(10, 2, 4)
        for t in range(10):
            feats[t, 0, t % 3] = 1.0
        return Observations(feats, torch.tensor([[True, False]] * 10), torch.zeros(10, 0))


def test_q_sees_the_view_after_each_segments_last_action() -> None:
    from sl3.interface import ObservationSpec
    from sl3.train.examples import proposal_examples, proposal_inputs, store_views

    d = _demo(9)
    s = Segmentation("d", 9, (3, 4, 6), ("s0", "s1", "s2", "s3"), "dp")  # ends at 3, 4, 6, 9
    views = store_views(_DemoStore(), ObservationSpec(4, 0, row_words=("fridge", "sink", "apple"), distant_column=3))
    assert [x[3] for x in proposal_inputs(d, s, views)] == ["fridge", "sink", "fridge", "fridge"]
    assert [x[3] for x in proposal_inputs(d, s)] == [None] * 4
    got = proposal_examples(d, s, views)
    assert [(x.description, x.view, len(x.segment)) for x in got] == [
        ("s0", "fridge", 3), ("s1", "sink", 1), ("s2", "fridge", 2), ("s3", "fridge", 3)]


def test_q_views_of_navigation_segments_only() -> None:
    from types import SimpleNamespace

    from sl3.interface import ObservationSpec
    from sl3.train.config import ModelConfig
    from sl3.train.examples import proposal_inputs, q_views

    d = _demo(9)  # PickupObject at 0, 3, 6; MoveAhead elsewhere
    s = Segmentation("d", 9, (3, 4, 6), ("s0", "s1", "s2", "s3"), "dp")  # only [4,6) is all MoveAhead
    domain = SimpleNamespace(language=SimpleNamespace(navigation_actions=("MoveAhead", "RotateLeft")),
                             observation_spec=ObservationSpec(4, 0, row_words=("fridge", "sink", "apple"),
                                                              distant_column=3))
    assert q_views(ModelConfig(), _DemoStore(), domain) is None
    every = q_views(ModelConfig(q_view=True), _DemoStore(), domain)
    nav = q_views(ModelConfig(q_view=True, q_view_segments="navigation"), _DemoStore(), domain)
    assert [x[3] for x in proposal_inputs(d, s, every)] == ["fridge", "sink", "fridge", "fridge"]
    assert [x[3] for x in proposal_inputs(d, s, nav)] == [None, None, "fridge", None]


def test_each_segment_end_is_described_once() -> None:
    from sl3.interface import ObservationSpec
    from sl3.train.examples import proposal_inputs, store_views

    class Counting(_DemoStore):
        reads = 0

        def demo(self, episode_id: str) -> Observations:
            Counting.reads += 1
            return super().demo(episode_id)

    d = _demo(9)
    s = Segmentation("d", 9, (3, 4, 6), ("s0", "s1", "s2", "s3"), "dp")
    views = store_views(Counting(), ObservationSpec(4, 0, row_words=("fridge", "sink", "apple"), distant_column=3))
    first = [x[3] for x in proposal_inputs(d, s, views)]
    again = [x[3] for x in proposal_inputs(d, s, views)]  # every update phase asks for the same ends again
    assert first == again == ["fridge", "sink", "fridge", "fridge"] and Counting.reads == 1
    other = Segmentation("d", 9, (2,), ("s0", "s1"), "dp")  # a new segmentation: only its new end is read
    assert [x[3] for x in proposal_inputs(d, other, views)] == ["apple", "fridge"] and Counting.reads == 2
