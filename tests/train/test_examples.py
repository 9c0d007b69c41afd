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


def test_pi_e_examples_with_a_context_score_as_the_dp_does() -> None:
    """With `context_steps` C, each pi_E example carries the C actions before its segment (fewer at the
    start), and its training log-likelihood (`executor_ll`, observations from the context's first step) is
    the DP's score of that segment under its label, batched as one at a time."""
    from sl3.domains.alfred_language import AlfredLanguage
    from sl3.models.config import BackboneConfig, ExecutorConfig
    from sl3.models.executor import Executor
    from sl3.train.examples import executor_ll, segment_examples

    class Store:
        def __init__(self) -> None:
            g = torch.Generator().manual_seed(0)
            self.rows = Observations(torch.randn(10, 2, 4, generator=g), torch.tensor([[True, False]] * 10),
                                     torch.randn(10, 3, generator=g))

        def demo(self, episode_id: str) -> Observations:
            return self.rows

        def segment(self, episode_id: str, start: int, n_actions: int) -> Observations:
            return self.rows.segment(start, n_actions)

    acts = tuple(ActionSpec("MoveAhead") if i % 3 else ActionSpec("PickupObject", "Apple") for i in range(9))
    d = Demonstration(demo_id="d", episode_id="e", group="f", goal="g", descriptions=("a",), actions=acts,
                      gold_segments=())
    s = Segmentation("d", 9, (3, 4, 6), ("go to the fridge", "pick", "go", "put"), "dp")
    ex = segment_examples(d, s, context_steps=2)
    assert [(x.start, x.context) for x in ex] == [(0, ()), (3, d.actions[1:3]), (4, d.actions[2:4]),
                                                  (6, d.actions[4:6])]
    assert all(x.context == () for x in segment_examples(d, s))
    torch.manual_seed(0)
    cfg = ExecutorConfig(backbone=BackboneConfig(d_model=16, n_heads=2, d_ff=32), action_mode="compact", obs_dim=4,
                         state_dim=3, context_steps=2)
    model = Executor(cfg, texts=list(s.labels or ()), specs=d.actions, language=AlfredLanguage()).eval()
    store = Store()
    with torch.no_grad():
        batched = executor_ll(store)(model, ex)
        one = torch.cat([executor_ll(store)(model, [x]) for x in ex])
        scores = model.score_segments(list(s.labels or ()), list(d.actions), store.rows, max_len=4)
    torch.testing.assert_close(batched, one, atol=1e-5, rtol=1e-5)
    for j, x in enumerate(ex):
        assert abs(float(batched[j]) - float(scores[x.start, len(x.actions) - 1, j])) < 1e-4
