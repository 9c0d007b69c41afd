"""`sl3 train`'s flags: the presets, aliases and rules are the training config's, and a run directory whose
config turns on a retired switch is refused with one line naming the commit that still has it."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from sl3.cli import build_parser
from sl3.cli.train import config_from_args, field_type
from sl3.train.config import RETIRED, RETIRED_IN, RETIRED_VALUES, preset_names
from tests.cli.support import assert_clean, run_cli

OLD_CONFIG = Path(__file__).parents[1] / "train" / "cf9768e_micro_config.json"


def test_a_flag_and_its_field_share_one_rule() -> None:
    parse = field_type("data.fraction")
    assert parse("0.5") == 0.5
    for bad in ("0", "1.5", "nan", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match="must be|expected"):
            parse(bad)


def test_the_presets_and_the_policy_flag(tmp_path: Path) -> None:
    for name in preset_names():
        assert build_parser().parse_known_args(["train", "--preset", name])[0].preset == name
    assert run_cli(["train", "--preset", "nope", "--out", str(tmp_path / "a")])[0] == 2
    args, _ = build_parser().parse_known_args(["train", "--policy", "seq2seq", "--fraction", "1"])
    cfg = config_from_args(args)
    assert (cfg.algorithm.policy, cfg.data.fraction) == ("seq2seq", 1.0)
    assert run_cli(["train", "--variant", "seq2seq", "--out", str(tmp_path / "b")])[0] == 2  # the old name is gone
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


# every retired switch turned on, and the retired values of kept fields
ON = {"algorithm.relabel_with_plans": True, "algorithm.nav_recovery": 2, "algorithm.replayed_runs": True,
      "algorithm.label_rerank": True, "algorithm.label_beam": 4, "optim.action_balance": 0.5,
      "model.goal_attention": True, "model.drop_features": "free_space,far_objects",
      "algorithm.hmm": "kind3", "algorithm.segment_count": "model_dp", "algorithm.boundary_observations": True,
      "model.executor_goal": True, "algorithm.first_segmentation": "marginal",
      "optim.marginal_epochs": 3, "model.executor_context": 8}


def test_every_retired_switch_is_covered() -> None:
    assert set(ON) == set(RETIRED) | set(RETIRED_VALUES)


@pytest.mark.parametrize("field", sorted(ON))
def test_resuming_a_run_with_a_retired_switch_on_exits_2_naming_the_commit(tmp_path: Path, field: str) -> None:
    cfg = json.loads(OLD_CONFIG.read_text())
    section, name = field.split(".")
    cfg[section][name] = ON[field]
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(cfg))
    argv = ["train", "--resume", str(run)]
    rc, out, err = run_cli(argv)
    assert rc == 2 and not out
    assert_clean(rc, err, argv)
    value = ON[field] if isinstance(ON[field], str) else json.dumps(ON[field])
    commit = RETIRED_IN.get(field, "cf9768e")
    assert err.strip().splitlines()[-1] == (
        f"sl3: error: {run / 'config.json'}: {field}={value} was retired (its last version is commit {commit}); "
        f"check out {commit} to resume or evaluate this run")


def test_resuming_a_run_written_before_the_retirement_with_them_off_goes_on(tmp_path: Path) -> None:
    from sl3.train.rundir import load_config

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(OLD_CONFIG.read_text())
    assert load_config(run).to_json() == config_from_args(
        build_parser().parse_known_args(["train", "--preset", "micro", "--out", str(run)])[0]).to_json()
