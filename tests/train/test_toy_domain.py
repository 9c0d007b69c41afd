"""The (SL)^3 core on a domain that is not ALFRED: a toy corridor (tests/train/toy_domain.py) trained by
the whole of Algorithm 1 through `sl3.train.run.train`, the entry point `sl3 train` uses."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from sl3.interface import registry
from sl3.policies import policy_class
from sl3.segmentation.io import SegmentationsHeader, read_header
from sl3.segmentation.metrics import segmentation_metrics
from sl3.train.config import preset_config
from sl3.train.run import resume, train
from sl3.train.sl3 import StopAfterPhase, dp_align
from tests.train.toy_domain import CorridorDomain

registry.register("toy", "tests.train.toy_domain:CorridorDomain")


def toy_config():  # noqa: ANN201
    return preset_config("micro", {
        "data.domain": "toy", "data.fraction": 0.2, "algorithm.iterations": 2,
        "optim.max_epochs": 6, "optim.q_epochs": 4, "optim.q_init_epochs": 10, "optim.controller_epochs": 2,
        "model.d_model": 32, "model.layers": 1, "model.dropout": 0.0, "model.max_segment_len": 12, "seed": 0},
        extra_args=["--data.max_demos=null"])  # all 400 corridor demonstrations


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("toy") / "run"
    torch.set_num_threads(1)
    # stop after the first update, then resume: the resumed run must finish through the same entry point
    with pytest.raises(StopAfterPhase):
        train(toy_config(), run, domain=CorridorDomain(), stop_after="it1.update")
    resume(run)
    return run


def test_toy_domain_runs_algorithm_1(toy_run: Path) -> None:
    records = [json.loads(x) for x in (toy_run / "metrics.jsonl").read_text().splitlines()]
    done = [r["phase"] for r in records if r.get("event") == "done"]
    assert done[-1] == "end" and "it2.segment" in done and "it2.update" in done
    seg = {r["phase"]: r for r in records if r.get("event") == "segmentation"}
    # the DP iteration segments the unannotated training demos at least as well as the HMM started
    assert seg["it2.segment"]["unannotated"]["accuracy"] >= 0.9
    cfg = json.loads((toy_run / "config.json").read_text())
    assert cfg["data"]["domain"] == "toy"
    # a domain without `data_source`: the segmentations record their split and no data
    assert read_header(toy_run / "segmentations" / "it2.jsonl") == SegmentationsHeader("train", None)


def test_toy_domain_segments_held_out_demos(toy_run: Path) -> None:
    domain = CorridorDomain()
    policy = policy_class("sl3").load(toy_run, domain.language).eval()
    demos = domain.demonstrations("test")  # layouts never seen in training
    store = domain.observations(demos, toy_run / "unused.npz")
    pred, gold, ns = [], [], []
    with torch.no_grad():
        for d in demos:
            _, b = dp_align(policy.executor, d, d.descriptions, store.demo(d.episode_id), 12)
            assert b is not None
            pred.append(list(b))
            gold.append(list(d.gold_boundaries))
            ns.append(len(d.actions))
    acc = segmentation_metrics(pred, gold, ns)["accuracy"]
    assert acc >= 0.95, acc


def test_q_reading_views_of_a_domain_that_names_no_objects_is_a_usage_error(tmp_path: Path) -> None:
    from sl3.errors import UsageError

    cfg = toy_config()
    cfg.model.q_view = True
    with pytest.raises(UsageError, match=r"--model.q_view: .* names no objects \(row_words\)"):
        train(cfg, tmp_path / "run", domain=CorridorDomain())
