"""Presets and flags resolve to validated configs; bad flags are usage errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sl3.errors import UsageError
from sl3.train.config import (RETIRED, RETIRED_IN, RULES, TrainConfig, check_device, check_fields, epochs_overrides,
                              parse_config, preset_config, with_defaults)
from sl3.train.setup import subset_demos

HERE = Path(__file__).parent


def test_presets() -> None:
    q = preset_config("quick")
    assert (q.model.backbone, q.data.max_demos, q.algorithm.iterations) == ("tiny", 4000, 2)
    assert preset_config("default").data.max_demos is None
    p = preset_config("paper")
    assert p.model.backbone == "minilm" and p.data.max_demos is None
    # the boundary model sets the unannotated demos' count in every preset but micro (the paper's count there)
    assert {preset_config(n).algorithm.segment_count for n in ("quick", "default", "paper")} == {"model"}
    assert preset_config("micro").algorithm.segment_count == "labels"
    # pi_E's second-iteration refit is one epoch at the default scale only (its best there on two seeds)
    assert preset_config("default").optim.refit_epochs == 1
    assert {preset_config(n).optim.refit_epochs for n in ("quick", "paper", "micro")} == {None}
    # --epochs N sets every model's epochs
    two = preset_config("quick", epochs_overrides(2)).optim
    assert (two.max_epochs, two.refit_epochs, two.q_epochs, two.controller_epochs) == (2, 2, 2, 2)
    # the object memory and goal match are on in the quick and default presets, off in the paper's
    d = preset_config("default")
    assert (d.data.object_memory, d.model.goal_match) == (True, True)
    assert (q.data.object_memory, q.model.goal_match) == (True, True)
    assert (p.data.object_memory, p.model.goal_match) == (False, False)
    off = parse_config("default", ["--data.object_memory=false", "--model.goal_match=false"])
    assert (off.data.object_memory, off.model.goal_match) == (False, False)


def test_derived_values_are_resolved_and_visible() -> None:
    q = preset_config("quick")
    # every rule that once lived in code is a field of the saved config
    assert (q.model.n_heads, q.model.d_ff, q.model.action_mode, q.optim.lr) == (4, 256, "compact", 3e-3)
    assert (q.model.max_description_len, q.model.executor_max_steps, q.data.fraction) == (64, 100, 0.1)
    s2s = preset_config("quick", {"algorithm.policy": "seq2seq"})
    assert (s2s.model.max_description_len, s2s.model.executor_max_steps) == (128, 300)
    assert (s2s.data.fraction, s2s.optim.whole_demo_batch_size) == (1.0, 8)  # the paper's baselines: 100%
    mini = preset_config("quick", {"model.backbone": "minilm"})
    assert (mini.model.action_mode, mini.optim.lr) == ("text", 1e-4)  # pretrained backbones (Appendix C)
    odd = preset_config("quick", extra_args=["--model.d_model=30"])
    assert (odd.model.n_heads, odd.model.d_ff) == (1, 120)
    assert None not in _leaves(q.to_json()) - {q.num_threads}


def _leaves(d: dict) -> set:
    out = set()
    for v in d.values():
        out |= _leaves(v) if isinstance(v, dict) else {v} if not isinstance(v, (list, dict)) else set()
    return out


@pytest.mark.parametrize("bad", [{"data.fraction": 0.0}, {"algorithm.policy": "x"}, {"algorithm.iterations": 0},
                                 {"model.backbone": "gpt"}, {"algorithm.hmm": "x"},
                                 {"algorithm.segment_count": "hmm"}, {"model.q_view_segments": "pickups"},
                                 {"algorithm.hmm": "kind3"}, {"algorithm.segment_count": "model_dp"},  # retired
                                 {"model.q_view_segments": "navigation"}])  # the second: without q_view
def test_bad_values(bad: dict) -> None:
    with pytest.raises(UsageError):
        preset_config("quick", bad)


@pytest.mark.parametrize("flag", ["--model.d_model=abc", "--model.nope=1", "--optim=3",
                                  "--algorithm.label_beam=1", "--model.goal_attention=false"])  # retired fields
def test_bad_flags_are_usage_errors(flag: str) -> None:
    with pytest.raises(UsageError):
        preset_config("quick", extra_args=[flag])


def test_save_load(tmp_path: Path) -> None:
    c = preset_config("quick", {"data.fraction": 0.2, "seed": 3})
    c.save(tmp_path / "c.json")
    assert TrainConfig.load(tmp_path / "c.json") == c


def test_flat_config_of_an_older_run_loads(tmp_path: Path) -> None:
    # run directories written before the sections: a flat config.json
    flat = {"preset": "quick", "variant": "sl3", "backbone": "tiny", "fraction": 0.1, "iterations": 2, "seed": 0,
            "max_demos": 2000, "d_model": 64, "layers": 1, "lr": 0.003, "hmm_config": "default"}
    (tmp_path / "c.json").write_text(json.dumps(flat))
    c = TrainConfig.load(tmp_path / "c.json")
    assert (c.model.d_model, c.optim.lr, c.algorithm.hmm, c.model.n_heads) == (64, 0.003, "default", 4)
    assert c.algorithm.segment_count == "labels"  # a run from before the boundary model resumes as it was trained


def test_subset_whole_trajectories(train_lines: list[str]) -> None:
    from sl3.alfred.demos import build_demonstrations
    from sl3.alfred.records import trajectory_from_dict

    demos = build_demonstrations(trajectory_from_dict(json.loads(x)) for x in train_lines)
    sub = subset_demos(demos, 50, seed=1)
    assert len(sub) == 50 and sub == subset_demos(demos, 50, seed=1)
    trajs = {d.trajectory.task_id for d in sub}
    full = [d for d in demos if d.trajectory.task_id in trajs]
    assert len(full) - len(sub) < 6  # whole trajectories, except perhaps the last one taken


def test_a_config_written_before_the_switches_were_retired_loads_as_today(tmp_path: Path) -> None:
    # the micro preset's config.json as commit cf9768e wrote it: every retired switch at its off value
    old = json.loads((HERE / "cf9768e_micro_config.json").read_text())
    assert {f"{s}.{k}" for s, v in old.items() if isinstance(v, dict) for k in v} >= set(RETIRED) - set(RETIRED_IN)
    assert TrainConfig.load(HERE / "cf9768e_micro_config.json") == preset_config("micro")


@pytest.mark.parametrize("field,value", [("algorithm.label_beam", 4), ("model.drop_features", "free_space"),
                                         ("algorithm.hmm", "kind3"), ("optim.action_balance", 0.5)])
def test_a_config_with_a_retired_switch_on_names_the_commit_to_check_out(tmp_path: Path, field: str,
                                                                         value: object) -> None:
    old = json.loads((HERE / "cf9768e_micro_config.json").read_text())
    section, name = field.split(".")
    old[section][name] = value
    (tmp_path / "config.json").write_text(json.dumps(old))
    shown = value if isinstance(value, str) else json.dumps(value)
    with pytest.raises(UsageError) as err:
        TrainConfig.load(tmp_path / "config.json")
    assert str(err.value) == (f"{tmp_path / 'config.json'}: {field}={shown} was retired (its last version is "
                              "commit cf9768e); check out cf9768e to resume or evaluate this run")


def test_devices() -> None:
    import torch

    assert check_device("cpu") == "cpu"
    for bad in ("tpu9", "", "cuda:x", "CPU", 3):
        with pytest.raises(ValueError):
            check_device(bad)
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA GPU"):
            check_device("cuda")
    else:  # pragma: no cover - on a GPU machine
        assert check_device("cuda:0") == "cuda:0"
        with pytest.raises(ValueError, match="CUDA GPU"):
            check_device(f"cuda:{torch.cuda.device_count()}")


def test_every_rule_rejects_a_wrong_type_and_the_presets_pass() -> None:
    for name in ("quick", "default", "paper", "micro"):
        check_fields(preset_config(name))
    for rule in RULES:
        cfg = preset_config("micro")
        *path, last = rule.field.split(".")
        node = cfg
        for part in path:
            node = getattr(node, part)
        setattr(node, last, "12")
        with pytest.raises(UsageError, match=rule.field):
            check_fields(cfg)


def test_with_defaults_takes_a_group_whole_or_not_at_all() -> None:
    groups = (("--a.x=1",), ("--b.y=2", "--b.z=3"))
    assert with_defaults([], groups) == ["--a.x=1", "--b.y=2", "--b.z=3"]
    assert with_defaults(["--b.z=0"], groups) == ["--a.x=1", "--b.z=0"]  # the user's b.z drops b.y too
    assert with_defaults(["--a.x=5", "--c=1"], groups) == ["--b.y=2", "--b.z=3", "--a.x=5", "--c=1"]
