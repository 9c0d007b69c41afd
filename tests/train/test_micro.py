"""End-to-end micro-runs of Algorithm 1 on real ALFRED: the latent inference improves the segmentation,
a killed run resumes to the same models, every policy and ablation flag runs, and torchrun with 2 processes works."""

from __future__ import annotations

import json
import math
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from sl3.segmentation.boundary_model import BoundarySettings
from sl3.segmentation.hmm import HMMConfig
from sl3.segmentation.io import read_segmentations
from sl3.train.config import epochs_overrides, preset_config
from sl3.train.rundir import RunState, phases, read_metrics
from sl3.train.run import resume, train
from sl3.train.sl3 import StopAfterPhase

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def obs_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One observation cache for every micro-run of this module (replayed once)."""
    return tmp_path_factory.mktemp("obs") / "observations.npz"


ONE_EPOCH = epochs_overrides(1)

def seg_accuracy(run_dir: Path, demos: str = "unannotated") -> dict[str, float]:
    """Segmentation accuracy against gold of the run's `demos` ("unannotated" or "annotated") per phase."""
    return {r["phase"]: r[demos]["accuracy"] for r in read_metrics(run_dir)
            if r.get("event") == "segmentation" and demos in r}


def params(run_dir: Path, name: str) -> dict[str, torch.Tensor]:
    from safetensors.torch import load_file

    files = list((run_dir / "models" / name).glob("*.safetensors"))
    if files:
        return load_file(str(files[0]))
    return torch.load(next((run_dir / "models" / name).glob("*.pt")), map_location="cpu")


def _weak_hmm_micro_run(out: Path, obs_cache: Path | None, monkeypatch: pytest.MonkeyPatch,
                        data: Path | None = None) -> tuple[Path, object]:
    """The micro preset from a weak first segmentation (3 free states, a boundary where navigation and
    interaction alternate) that Algorithm 1 must improve on; (the run, its config). (sl3's default HMM is
    already at 93% on train; the paper's plain one cuts at nearly every action, and with the number of
    segments of unannotated demos fixed by it the DP cannot recover.)"""
    import sl3.train.sl3 as sl3_train

    monkeypatch.setattr(sl3_train, "hmm_config",
                        lambda name, seed: HMMConfig(n_states=3, interaction_states=None, n_init=1, seed=seed))
    cfg = preset_config("micro", {"data.dir": str(data)} if data is not None else None)
    return train(cfg, out, obs_cache=obs_cache), cfg


def test_micro_run_improves_on_its_hmm_initialisation(tmp_path: Path, obs_cache: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """On the fixture the weak HMM finds no interaction state in the micro run's 15 episodes: it cuts no
    demo at all, so unannotated demos keep their one segment (their count is fixed by it) and only the
    annotated demos' alignment can improve. Those are cut into their K descriptions without gold (the HMM's
    cuts adjusted to K), and the DP of Algorithm 2 with the learned pi_E must align them better: 51.8% of
    actions in the right segment after the HMM, 76.5% after the first iteration's DP."""
    run, cfg = _weak_hmm_micro_run(tmp_path / "run", obs_cache, monkeypatch)
    acc = seg_accuracy(run, "annotated")
    assert set(acc) == {"it1.segment", "it2.segment"}
    assert acc["it2.segment"] > acc["it1.segment"] + 0.1, acc
    for p in ["config.json", "manifest.json", "metrics.jsonl", "state.json", "segmentations/it1.jsonl",
              "segmentations/it2.jsonl", "models/controller/config.json", "models/executor/config.json",
              "models/proposal/config.json"]:
        assert (run / p).exists(), p
    assert RunState.load(run).done == phases(cfg)  # the phases Algorithm 1 ran are those state.json checks
    epochs = [r for r in read_metrics(run) if "epoch" in r]
    assert {r["model"] for r in epochs} == {"q", "pi_C", "pi_E"}


def test_micro_run_improves_the_unannotated_segmentation_on_full_train(
        tmp_path: Path, full_data: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """On the full train split the micro run's 15 episodes (another draw) give the weak HMM an interaction
    state, and the unannotated demos' segmentation, whose segment counts it fixes, improves too (7.8% ->
    10.0%: the HMM's counts are often wrong, which the accuracy of index-matched segments punishes)."""
    run, _ = _weak_hmm_micro_run(tmp_path / "run", None, monkeypatch, data=full_data)  # its own replay
    acc = seg_accuracy(run)
    assert set(acc) == {"it1.segment", "it2.segment"}
    assert acc["it2.segment"] > acc["it1.segment"], acc


@pytest.fixture(scope="module")
def whole_one_epoch(tmp_path_factory: pytest.TempPathFactory, obs_cache: Path) -> Path:
    """An uninterrupted micro-run with one epoch per fit, that killed-and-resumed runs must reproduce."""
    return train(preset_config("micro", ONE_EPOCH), tmp_path_factory.mktemp("whole") / "run", obs_cache=obs_cache)


def test_resume_reaches_the_same_models(tmp_path: Path, obs_cache: Path, whole_one_epoch: Path) -> None:
    cfg = preset_config("micro", ONE_EPOCH)
    whole = whole_one_epoch
    with pytest.raises(StopAfterPhase):
        train(cfg, tmp_path / "killed", obs_cache=obs_cache, stop_after="it1.update")
    assert RunState.load(tmp_path / "killed").done[-1] == "it1.update"
    resume(tmp_path / "killed", obs_cache=obs_cache)
    for name in ("controller", "executor", "proposal"):
        a, b = params(whole, name), params(tmp_path / "killed", name)
        assert a.keys() == b.keys()
        for k in a:
            assert torch.equal(a[k], b[k]), f"{name}.{k} differs after resume"
    sa = (whole / "segmentations" / "it2.jsonl").read_text()
    assert sa == (tmp_path / "killed" / "segmentations" / "it2.jsonl").read_text()


class _Killed(Exception):
    pass


def test_killed_inside_an_update_phase_resumes_from_its_last_epoch(tmp_path: Path, obs_cache: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """A run killed during pi_E's second epoch of it1.update resumes after pi_E's first epoch (pi_C's finished
    fit restored, not retrained) and reaches the uninterrupted run's models exactly."""
    from sl3.train.rundir import MetricsLog

    cfg = preset_config("micro", {"algorithm.iterations": 1})
    whole = train(cfg, tmp_path / "whole", obs_cache=obs_cache)
    real_log = MetricsLog.log

    def dying_log(self, **record):  # noqa: ANN001, ANN003, ANN202
        if record.get("phase") == "it1.update" and record.get("model") == "pi_E" and record.get("epoch") == 2:
            raise _Killed
        return real_log(self, **record)

    monkeypatch.setattr(MetricsLog, "log", dying_log)
    with pytest.raises(_Killed):
        train(cfg, tmp_path / "killed", obs_cache=obs_cache)
    monkeypatch.setattr(MetricsLog, "log", real_log)
    ck = tmp_path / "killed" / "checkpoints" / "it1.update"
    assert sorted(p.name for p in ck.iterdir()) == ["pi_C.pt", "pi_E.pt"]
    resume(tmp_path / "killed", obs_cache=obs_cache)
    events = [(r.get("model"), r.get("event"), r.get("epoch")) for r in read_metrics(tmp_path / "killed")
              if r.get("event") in ("restored", "resumed")]
    assert events == [("pi_C", "restored", 3), ("pi_E", "resumed", 1)]
    assert not ck.exists()  # cleared with the phase's own checkpoint
    for name in ("controller", "executor", "proposal"):
        a, b = params(whole, name), params(tmp_path / "killed", name)
        for k in a:
            assert torch.equal(a[k], b[k]), f"{name}.{k} differs after resuming inside the phase"


def test_killed_inside_the_label_and_dp_phases_resumes_from_their_last_items(
        tmp_path: Path, obs_cache: Path, whole_one_epoch: Path, monkeypatch: pytest.MonkeyPatch,
        caplog: pytest.LogCaptureFixture) -> None:
    """Killed after q's first batch of it1.label, resumed, then killed after 5 demos of it2.segment's DP and
    resumed again: each resumed phase reuses what was recorded and the run ends as the uninterrupted one."""
    from sl3.train.rundir import PhaseProgress

    real_record = PhaseProgress.record

    def kill_after(unit: str, n: int):  # noqa: ANN202
        def record(self, key, value):  # noqa: ANN001, ANN202
            real_record(self, key, value)
            if self.unit == unit and len(self.done) >= n:
                raise _Killed
        return record

    run = tmp_path / "killed"
    monkeypatch.setattr(PhaseProgress, "record", kill_after("labels", 1))
    with pytest.raises(_Killed):
        train(preset_config("micro", ONE_EPOCH), run, obs_cache=obs_cache)
    assert RunState.load(run).done[-1] == "init_q"
    assert (run / "checkpoints" / "it1.label" / "labels.rank0.jsonl").exists()
    monkeypatch.setattr(PhaseProgress, "record", kill_after("dp", 5))
    with caplog.at_level(logging.INFO, logger="sl3.train.rundir"), pytest.raises(_Killed):
        resume(run, obs_cache=obs_cache)
    assert "1 items finished before the kill are reused" in caplog.text
    assert RunState.load(run).done[-1] == "it1.update"
    monkeypatch.setattr(PhaseProgress, "record", real_record)
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="sl3.train.rundir"):
        resume(run, obs_cache=obs_cache)
    assert "5 items finished before the kill are reused" in caplog.text
    assert not (run / "checkpoints" / "it2.segment").exists()
    for name in ("it1.jsonl", "it2.segment.jsonl", "it2.jsonl"):
        assert (whole_one_epoch / "segmentations" / name).read_text() == (run / "segmentations" / name).read_text()
    for name in ("controller", "executor", "proposal"):
        a, b = params(whole_one_epoch, name), params(run, name)
        for k in a:
            assert torch.equal(a[k], b[k]), f"{name}.{k} differs after resuming inside the label and DP phases"


def test_a_damaged_epoch_checkpoint_is_ignored_not_trusted(tmp_path: Path) -> None:
    from sl3.train.rundir import EpochCheckpoints

    ck = EpochCheckpoints(tmp_path / "checkpoints" / "it1.update")
    ck.directory.mkdir(parents=True)
    ck.path("pi_E").write_bytes(b"not a checkpoint")
    assert ck.load("pi_E") is None
    torch.save({"model": {}}, ck.path("q"))
    assert ck.load("q") is None  # another layout: not this version's state


@pytest.mark.parametrize("flags", [
    {"algorithm.policy": "seq2seq", "data.fraction": 1.0},
    {"algorithm.policy": "seq2seq2seq", "data.fraction": 1.0},
    # independent flags share a run: each micro run costs about a minute of the suite's 15
    {"algorithm.no_latent": True, "model.pretrained": False},
    {"algorithm.gold_alignments": True},
    {"algorithm.segment_count": "model", "data.object_memory": True, "model.goal_match": True, "model.q_view": True},
    {"model.q_view": True, "model.q_view_segments": "navigation"},
])
def test_policy_and_ablation_flags_run(flags: dict, tmp_path: Path, obs_cache: Path) -> None:
    cfg = preset_config("micro", {**ONE_EPOCH, "algorithm.iterations": 2, **flags})
    memory = flags.get("data.object_memory", False)
    # the shared cache holds observations without the object memory: a memory run replays its own
    run = train(cfg, tmp_path / "run", obs_cache=None if memory else obs_cache)
    saved = json.loads((run / "config.json").read_text())
    for k, v in flags.items():
        section, name = k.split(".")
        assert saved[section][name] == v
    assert (run / "models" / "executor" / "config.json").exists()
    if flags.get("algorithm.gold_alignments"):
        acc = seg_accuracy(run)
        assert acc and all(v == 1.0 for v in acc.values())
    if memory:
        from sl3.sim.replay import ObservationCache

        assert ObservationCache(run / "observations.npz").meta.get("object_memory")
        ex = json.loads((run / "models" / "executor" / "config.json").read_text())
        assert ex.get("config", ex)["goal_match"] is True
    if flags.get("model.q_view"):
        q = json.loads((run / "models" / "proposal" / "config.json").read_text())
        assert q.get("config", q)["view"] is True
        quality = [r for r in read_metrics(run) if r.get("event") == "label_quality"]
        assert [r["phase"] for r in quality] == ["it1.label", "it2.label"]
        assert all(r["unannotated"]["segments"] > 0 for r in quality)
    if "algorithm.segment_count" in flags:
        recs = read_metrics(run)
        fit = [r for r in recs if r.get("event") == "boundary_model"]
        seg = [r for r in recs if r.get("event") == "boundary_segmentation"]
        # the epochs, or more where the few annotated demos make too few updates (BoundarySettings.min_updates)
        b = BoundarySettings()
        epochs = max(b.epochs, math.ceil(b.min_updates / math.ceil(fit[0]["demos"] / b.batch_size)))
        assert [r["phase"] for r in fit] == ["it2.segment"] and len(fit[0]["epoch_loss"]) == epochs
        manifest = json.loads((run / "manifest.json").read_text())
        # dev demos are segmented with train's (micro has dp_dev on, as the default preset does)
        dev_annotated = max(1, round(cfg.data.fraction * len(manifest["dev"])))  # as sl3.train.setup draws them
        assert seg[0]["demos"] == len(manifest["unannotated"]) + len(manifest["dev"]) - dev_annotated
        labels = read_segmentations(run / "segmentations" / "it2.jsonl")
        # after the label phase every segment has a label, whatever count the boundary model chose
        assert all(s.labels is not None and len(s.labels) == s.num_segments for s in labels)


def epoch_nlls(run_dir: Path) -> list[tuple[str, str, int, float, float]]:
    return [(r["phase"], r["model"], r["epoch"], r["train_nll"], r["dev_nll"]) for r in read_metrics(run_dir)
            if "epoch" in r]


def test_torchrun_two_processes_match_one(tmp_path: Path, obs_cache: Path, data_dir: Path) -> None:
    """2 ranks (gloo) reach the single-process run up to floating-point noise (dropout off: its masks are
    drawn per rank)."""
    cfg = preset_config("micro", {**ONE_EPOCH, "algorithm.iterations": 1, "model.dropout": 0.0})
    single = train(cfg, tmp_path / "single", obs_cache=obs_cache)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_port=29533",
           "-m", "sl3.cli", "train", "--preset", "micro", "--epochs", "1", "--iterations", "1", "--dropout", "0",
           "--out", str(tmp_path / "ddp"), "--obs-cache", str(obs_cache), "--data", str(data_dir)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    ddp = tmp_path / "ddp"
    assert RunState.load(ddp).done[-1] == "it1.update"
    a, b = epoch_nlls(single), epoch_nlls(ddp)
    assert [x[:3] for x in a] == [x[:3] for x in b]
    for x, y in zip(a, b):
        assert x[3] == pytest.approx(y[3], rel=1e-3) and x[4] == pytest.approx(y[4], rel=1e-3), (x, y)
    assert (single / "segmentations" / "it1.jsonl").read_text() == (ddp / "segmentations" / "it1.jsonl").read_text()
    for name in ("controller", "executor", "proposal"):
        pa, pb = params(single, name), params(ddp, name)
        for k in pa:
            assert torch.allclose(pa[k], pb[k], atol=2e-2), f"{name}.{k}"


def test_a_run_with_nothing_to_label_trains_no_q_and_the_same_pi_c_and_pi_e(tmp_path: Path, obs_cache: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """Every demonstration annotated: q would label nothing, so it is neither initialised nor refit, and no q
    is saved; pi_C and pi_E are bitwise those of the same run with q trained (each phase reseeds every RNG
    and q is fit after them), every segment keeps its human description, and the run loads and segments."""
    from sl3.train.sl3 import SL3Trainer

    cfg = preset_config("micro", {**ONE_EPOCH, "algorithm.iterations": 2, "data.fraction": 1.0})
    lean = train(cfg, tmp_path / "lean", obs_cache=obs_cache)
    assert not (lean / "models" / "proposal").exists()
    skipped = [(r["phase"], r["reason"]) for r in read_metrics(lean) if r.get("model") == "q" and r.get("event") == "skipped"]
    assert [p for p, _ in skipped] == ["init_q", "it1.update", "it2.update"]
    assert not any(r.get("model") == "q" and "epoch" in r for r in read_metrics(lean))
    manifest = json.loads((lean / "manifest.json").read_text())
    for s in read_segmentations(lean / "segmentations" / "it2.jsonl"):
        assert s.labels is not None and len(s.labels) == s.num_segments
    assert not manifest["unannotated"]

    # the same run, q trained as before this rule: init_q and the updates see something to label
    init_q, update = SL3Trainer.init_q, SL3Trainer.update

    def with_q(step):  # noqa: ANN001, ANN202
        def run(self, phase):  # noqa: ANN001, ANN202
            self.__dict__["to_label"] = [None]  # the cached property's slot
            try:
                return step(self, phase)
            finally:
                self.__dict__["to_label"] = []
        return run

    monkeypatch.setattr(SL3Trainer, "init_q", with_q(init_q))
    monkeypatch.setattr(SL3Trainer, "update", with_q(update))
    full = train(cfg, tmp_path / "full", obs_cache=obs_cache)
    assert (full / "models" / "proposal").exists()
    for name in ("controller", "executor"):
        a, b = params(lean, name), params(full, name)
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), name

    from sl3.evaluate.segmenting import load_segmenter
    from sl3.interface.registry import make

    cfgj = json.loads((lean / "config.json").read_text())
    assert cfgj["data"]["fraction"] == 1.0
    demos = [d for d in make("alfred", data_dir=cfg.data.dir).demonstrations("train")
             if d.demo_id in set(manifest["dev"])][:2]
    bare = [d.__class__(**{**d.__dict__, "descriptions": ()}) for d in demos]
    segs = load_segmenter(lean, data=cfg.data.dir)(bare)
    assert all(s.labels is not None for s in segs)  # a run without q keeps pi_C's steps


def test_refit_epochs_caps_pi_e_after_the_first_update_only(tmp_path: Path, obs_cache: Path) -> None:
    """`optim.refit_epochs`: pi_E's fit in the first update runs max_epochs, in the later ones (warm from the
    previous iteration's pi_E) refit_epochs; pi_C's and q's epochs are their own."""
    cfg = preset_config("micro", {**ONE_EPOCH, "optim.max_epochs": 2, "optim.refit_epochs": 1,
                                  "algorithm.iterations": 3})
    run = train(cfg, tmp_path / "run", obs_cache=obs_cache)
    epochs: dict[str, int] = {}
    for r in read_metrics(run):
        if r.get("model") == "pi_E" and "epoch" in r and "train_nll" in r:
            epochs[r["phase"]] = max(epochs.get(r["phase"], 0), r["epoch"])
    assert epochs == {"it1.update": 2, "it2.update": 1, "it3.update": 1}
    assert json.loads((run / "config.json").read_text())["optim"]["refit_epochs"] == 1
