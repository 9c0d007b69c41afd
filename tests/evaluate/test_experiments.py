"""The paper's experiments over seeds: the plan of runs, the statistics, the verdicts, and one small
end-to-end `sl3 reproduce --experiments` on micro runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sl3.cli import main
from sl3.evaluate.experiments import Claim, claims_for, experiments_for, judge, seed_stats, summarise, write_experiments_report


def test_the_plan_has_every_fraction_and_the_ablations():
    names = [e.name for e in experiments_for(False)]
    assert names[:7] == ["(SL)^3 (1%)", "(SL)^3 (2%)", "(SL)^3 (5%)", "(SL)^3 (10%)", "(SL)^3 (20%)",
                         "(SL)^3 (50%)", "(SL)^3 (100%)"]
    assert "no-latent" in names and "(SL)^3 (ground-truth alignments)" in names
    assert "no-pretrain" not in names  # the tiny backbone has nothing to pretrain
    assert "no-pretrain" in [e.name for e in experiments_for(True)]
    claims = {c.better + " > " + c.worse for c in claims_for(names)}
    assert claims == {"(SL)^3 (100%) > (SL)^3 (10%)", "(SL)^3 (ground-truth alignments) > (SL)^3 (10%)",
                      "(SL)^3 (10%) > no-latent", "(SL)^3 (10%) > (SL)^3 (1%)"}


def test_seed_statistics_and_verdicts():
    s = seed_stats([0.5, 0.6, 0.7])
    assert s["mean"] == pytest.approx(0.6) and s["sd"] == pytest.approx(0.1) and (s["min"], s["max"]) == (0.5, 0.7)
    assert seed_stats([0.4])["sd"] is None
    stats = {"a": seed_stats([0.6, 0.7]), "b": seed_stats([0.5, 0.65]), "c": seed_stats([0.1, 0.2])}
    v = judge(Claim("a", "b", "t"), stats)
    assert v["held"] and not v["clear"]  # means in order, seeds overlap
    assert judge(Claim("a", "c", "t"), stats)["clear"]
    assert not judge(Claim("c", "a", "t"), stats)["held"]


def test_a_partial_summary_has_the_finished_seeds_in_order_and_says_it_is_partial(tmp_path: Path):
    exps = experiments_for(False, (0.1, 1.0))
    found = {"(SL)^3 (10%)": {2: 0.3, 0: 0.5}, "(SL)^3 (100%)": {0: 0.7, 1: 0.6, 2: 0.8}}
    s = summarise("quick", "valid_seen", 60, 3, exps, found)
    assert not s["complete"] and list(s["rows"]) == ["(SL)^3 (10%)", "(SL)^3 (100%)"]
    assert s["rows"]["(SL)^3 (10%)"]["values"] == [0.5, 0.3]  # by seed, not by finishing order
    assert [c["claim"] for c in s["claims"]] == ["(SL)^3 (100%) > (SL)^3 (10%)"]  # only rows present
    assert "**Partial:**" in write_experiments_report(tmp_path, s).read_text()
    full = {e.name: {0: 0.5, 1: 0.5, 2: 0.5} for e in exps}
    assert summarise("quick", "valid_seen", 60, 3, exps, full)["complete"]


@pytest.mark.slow
def test_reproduce_experiments_on_micro(tmp_path: Path, data_dir: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "exp"
    args = ["reproduce", "--preset", "micro", "--experiments", "--fractions", "0.5", "--seeds", "1", "--epochs", "1",
            "--limit", "3", "--out", str(out), "--data", str(data_dir), "--json"]
    capsys.readouterr()
    assert main([*args, "--jobs", "2"]) == 0  # the three runs trained two at a time, in worker processes
    summary = json.loads(capsys.readouterr().out)
    assert summary["complete"]
    assert set(summary["rows"]) == {"(SL)^3 (50%)", "no-latent", "(SL)^3 (ground-truth alignments)"}
    assert all(r["seeds"] == 1 and 0.0 <= r["mean"] <= 1.0 for r in summary["rows"].values())
    assert (out / "experiments.md").read_text().count("|") > 10
    assert (out / "supervision_seeds.png").stat().st_size > 1000
    assert main(args) == 0  # everything reused, one job at a time: no run trained again
    assert json.loads(capsys.readouterr().out)["rows"] == summary["rows"]
    assert main(["reproduce", "--preset", "micro", "--experiments", "--fractions", "7", "--out", str(out)]) == 2


def test_no_latent_gets_the_update_budget_of_the_latent_rows():
    """It updates on the annotated tenth only: ten times the preset's epochs make the gradient steps equal."""
    from sl3.evaluate.report import no_latent_overrides
    from sl3.train.config import preset_config

    nl = next(e for e in experiments_for(False, (), (3, 8)) if e.name == "no-latent")
    assert nl.overrides["algorithm.no_latent"] and nl.overrides["data.fraction"] == 0.1
    assert (nl.overrides["optim.max_epochs"], nl.overrides["optim.controller_epochs"]) == (30, 80)
    assert nl.key != "no-latent"  # runs of the old, unmatched ablation are never reused for it
    o = preset_config("default").optim
    got = no_latent_overrides("default")
    assert (got["optim.max_epochs"], got["optim.controller_epochs"]) == (10 * o.max_epochs, 10 * o.controller_epochs)
    # and ten times pi_E's refit epochs where the preset caps them (the default's second iteration), none else
    assert o.refit_epochs is not None and got["optim.refit_epochs"] == 10 * o.refit_epochs
    assert "optim.refit_epochs" not in nl.overrides and "optim.refit_epochs" not in no_latent_overrides("quick")
