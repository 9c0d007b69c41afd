"""The agent's STOP gate: only a navigation step, and only with the gate on and grounded acting, names the
classes that must be in view before pi_E may STOP."""

from __future__ import annotations

from types import SimpleNamespace

from sl3.evaluate.agent import Agent


def test_stop_classes_are_a_go_to_steps_target_and_its_alternatives() -> None:
    policy = SimpleNamespace(flat=False)
    gated = Agent(policy, stop_gate=True)  # type: ignore[arg-type]
    assert gated.stop_classes("go to the desk lamp")[0] == "DeskLamp"
    assert "FloorLamp" in gated.stop_classes("go to the lamp")  # "lamp" may mean either
    assert gated.stop_classes("pick up the apple") == ()  # not a navigation step
    assert Agent(policy).stop_classes("go to the desk lamp") == ()  # the gate is off by default
    assert Agent(policy, stop_gate=True, grounded=False).stop_classes("go to the desk lamp") == ()
