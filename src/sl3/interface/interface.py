"""The domain interface: everything the (SL)^3 core (segment, models, policies, train) knows of a domain.

(SL)^3 is domain-independent (paper §3): it needs demonstrations (goal text, actions, per-step
observations, optional step descriptions), an action vocabulary with a text form, and the widths of the
observation tensors. Online evaluation additionally needs an environment and its subtask / goal tests.
ALFRED is one implementation (`sl3.domains.alfred`); the tests hold a toy corridor domain that trains
through the same entry point.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from sl3.interface.actions import ActionLanguage
from sl3.interface.demonstration import Demonstration
from sl3.interface.observations import ObservationSource, ObservationSpec


@runtime_checkable
class Domain(Protocol):
    """A source of demonstrations and the facts about them that the core needs (the protocol; ALFRED's
    implementation is `sl3.domains.alfred.AlfredDomain`).

    - ``name``: the registry name (saved in a run's config, so `--resume` and evaluation rebuild it);
    - ``language``: actions and their text form;
    - ``observation_spec``: F and S of the observation tensors;
    - ``demonstrations(split)``: every demonstration of a split (bad records are the domain's to report);
    - ``observations(demos, cache)``: the per-step observations of those demonstrations' episodes, built
      once and cached at ``cache`` (a file the domain owns; it must rebuild a cache it cannot trust);
    - ``settings()``: the JSON-able arguments that rebuild this domain with `sl3.interface.registry.make`.

    Optional: ``skill_of(text)``, a hashable skill a step description asks for (ALFRED: subgoal type and
    object class) or None, with which training reports how often q's labels name the right skill.
    Optional: ``data_source(split)``, {"path": str, "id": str}: where the split's demonstrations are read from
    and a digest of their content (equal for the same demonstrations wherever they lie), which the
    segmentations files a run writes record (`sl3.segmentation.io`; ALFRED: `sl3.alfred.data.split_digest`).
    """

    name: str
    language: ActionLanguage
    observation_spec: ObservationSpec

    def demonstrations(self, split: str) -> list[Demonstration]: ...

    def observations(self, demos: Sequence[Demonstration], cache: Path) -> ObservationSource: ...

    def settings(self) -> dict[str, Any]: ...


@runtime_checkable
class OnlineDomain(Domain, Protocol):
    """A domain whose policies can also be evaluated closed loop (paper Table 2).

    - ``make_env(max_steps)``: a gymnasium environment whose reset options name an episode and how many of
      its expert actions to replay first (the subtask protocol; ALFRED: {"trajectory": t, "expert_steps": n});
    - ``subtask_satisfied(env, demo, k)``: whether the condition of the demonstration's k-th subtask holds in
      the env's current state (ALFRED's subgoal tests);
    - ``goal_satisfied(env)``: whether the episode's goal holds.
    """

    def make_env(self, max_steps: int = 1000) -> Any: ...

    def subtask_satisfied(self, env: Any, demo: Demonstration, k: int) -> bool: ...

    def goal_satisfied(self, env: Any) -> bool: ...
