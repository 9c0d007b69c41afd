"""Unit checks of the run directory's readers: a killed run's torn metrics line, the manifest's rules, the
devices that exist, the config's field rules."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sl3.errors import DataError, UsageError
from sl3.train.checkpoint import MetricsLog, read_metrics
from sl3.train.config import preset_config
from sl3.train.config_checks import RULES, check_fields
from sl3.train.devices import check_device
from sl3.train.run_files import manifest_problem


def test_a_torn_last_metrics_line_is_dropped_and_repaired(tmp_path: Path) -> None:
    p = tmp_path / "metrics.jsonl"
    p.write_text('{"a": 1}\n{"b": 2}\n{"c": ')  # killed while writing the third record
    assert read_metrics(tmp_path) == [{"a": 1}, {"b": 2}]
    MetricsLog(p).log(phase="x")
    lines = p.read_text().splitlines()
    assert len(lines) == 3 and json.loads(lines[2])["phase"] == "x"
    p.write_text('{"a": 1}\n{"b": \n{"c": 3}\n')  # a broken line in the middle is not a kill: named
    with pytest.raises(DataError, match=r"metrics.jsonl:2: not valid JSON"):
        read_metrics(tmp_path)


def test_manifest_rules() -> None:
    cfg = preset_config("micro")
    good = {"seed": cfg.seed, "fraction": cfg.data.fraction, "dev_fraction": cfg.data.dev_fraction,
            "dev_groups": ["p1"], "annotated": ["a"], "unannotated": ["b"], "dev": ["c"], "source_digest": "ab"}
    assert manifest_problem(good, cfg) is None
    for change, words in (({"annotated": "a"}, "list of non-empty strings"), ({"dev": ["a"]}, "disjoint"),
                          ({"fraction": 0.5}, "another run"), ({"seed": "0"}, "integer"), ({"annotated": []}, "no annotated"),
                          ({"dev_fraction": float("nan")}, "in [0, 1]")):
        assert words in manifest_problem({**good, **change}, cfg), change
    assert "missing" in manifest_problem({k: v for k, v in good.items() if k != "dev"}, cfg)
    assert "JSON object" in manifest_problem([good], cfg)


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
