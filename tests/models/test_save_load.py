"""save_pretrained / from_pretrained: parameters and outputs bit-identical, for each model and backbone."""

from __future__ import annotations

import pytest
import torch

from sl3.models.config import BackboneConfig, ControllerConfig, ExecutorConfig, ProposalConfig
from sl3.models.controller import Controller
from sl3.models.executor import Executor
from sl3.models.proposal import Proposal

from .conftest import LANG, MATCH_LANG, OBS_DIM, SPECS, STATE_DIM, random_actions, synthetic_obs

TEXTS = ["Put a chilled apple on the table.", "Go to the fridge", "pick up the apple"]
GOAL = TEXTS[0]


def _kind(kind: str, t5_dir) -> BackboneConfig:
    if kind == "t5":
        return BackboneConfig(kind=f"hf:{t5_dir}")
    return BackboneConfig(kind=kind, d_model=32, n_heads=2, d_ff=64)


def _same_params(a: torch.nn.Module, b: torch.nn.Module) -> None:
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k


def _make(model: str, bb: BackboneConfig):
    torch.manual_seed(0)
    if model == "controller":
        return Controller(ControllerConfig(backbone=bb), texts=TEXTS)
    if model == "proposal":
        return Proposal(ProposalConfig(backbone=bb), texts=TEXTS, specs=SPECS, language=LANG)
    mode = model.split("-")[1]
    cfg = ExecutorConfig(backbone=bb, action_mode=mode, obs_dim=OBS_DIM, state_dim=STATE_DIM,
                         goal_match=model.endswith("-match"))
    return Executor(cfg, texts=TEXTS, specs=SPECS, language=MATCH_LANG if cfg.goal_match else LANG)


def _outputs(model) -> list[torch.Tensor]:
    with torch.no_grad():
        if isinstance(model, Controller):
            return [model.log_likelihood([GOAL], [TEXTS[1:]])]
        if isinstance(model, Proposal):
            return [model.log_likelihood([GOAL], [SPECS[:3]], [SPECS[3:5]], [TEXTS[1]])]
        acts = random_actions(5, 0)
        obs = synthetic_obs(6, 0)
        return [
            model.log_likelihood([TEXTS[1]], [acts], [obs]),
            model.score_segments(TEXTS[1:], acts, obs, 3),
        ]


@pytest.mark.parametrize("kind", ["tiny", "minilm", "t5"])
@pytest.mark.parametrize("model", ["controller", "proposal", "executor-text", "executor-compact",
                                   "executor-compact-match"])
def test_round_trip(model, kind, t5_dir, tmp_path):
    m = _make(model, _kind(kind, t5_dir)).eval()
    m.save_pretrained(tmp_path / "m")
    extra = {} if isinstance(m, Controller) else {"language": MATCH_LANG if model.endswith("-match") else LANG}
    loaded = type(m).from_pretrained(tmp_path / "m", **extra)
    assert loaded.config == m.config
    _same_params(m, loaded)
    for a, b in zip(_outputs(m), _outputs(loaded), strict=True):
        assert torch.equal(a, b)
    if isinstance(m, Controller):
        assert loaded.plan(GOAL, max_len=2) == m.plan(GOAL, max_len=2)


def test_a_config_saved_with_the_retired_switches_off_loads_and_one_with_them_on_names_them(tmp_path):
    """Models saved before the observation ablation, the goal attention and the context were removed carry
    their fields at the off value: they load as they were; a model trained with one on is refused, naming the field."""
    import json

    from sl3.errors import DataError

    m = _make("executor-compact", _kind("tiny", None)).eval()
    m.save_pretrained(tmp_path / "m")
    path = tmp_path / "m" / "config.json"
    meta = json.loads(path.read_text())
    meta["config"].update(zero_object_columns=[], zero_state_columns=[], drop_rows_where=None, ablated=[],
                          goal_attention=False, context_steps=0)
    path.write_text(json.dumps(meta))
    loaded = Executor.from_pretrained(tmp_path / "m", language=LANG)
    assert loaded.config == m.config
    for a, b in zip(_outputs(m), _outputs(loaded), strict=True):
        assert torch.equal(a, b)
    meta["config"]["goal_attention"] = True
    path.write_text(json.dumps(meta))
    with pytest.raises(DataError, match="goal_attention is set, a retired switch"):
        Executor.from_pretrained(tmp_path / "m", language=LANG)
    meta["config"].update(goal_attention=False, context_steps=8)  # pi_E's context (retired after e4681e3)
    path.write_text(json.dumps(meta))
    with pytest.raises(DataError, match="context_steps is set, a retired switch"):
        Executor.from_pretrained(tmp_path / "m", language=LANG)
