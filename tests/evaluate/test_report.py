"""The report's tables: every rate with Avg (per-type mean) beside pooled, a 95% interval and n; the
figures it links exist. Synthetic evaluation results, no training."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from sl3.evaluate.metrics import Rate
from sl3.evaluate.report import write_report
from sl3.evaluate.tables import COLUMNS, avg_rate, pct, with_ci

RATE = r"\d+\.\d \[\d+\.\d–\d+\.\d\] \(n=\d+\)"  # '57.7 [48.9–63.5] (n=380)'


def _section(k: int, n: int) -> dict:
    by = {c: Rate(min(n, k + i), n).to_json() for i, c in enumerate(COLUMNS)}
    pooled = Rate(sum(min(n, k + i) for i in range(len(COLUMNS))), n * len(COLUMNS)).to_json()
    return {"mean": pooled, "by_type": by}


def _evaluation(k: int) -> dict:
    e2e = {"success_rate": Rate(k, 40).to_json(), "by_task_type": {"pick": Rate(k // 2, 20).to_json(),
                                                                   "heat": Rate(k - k // 2, 20).to_json()}}
    return {"trajectories": 40, "online": _section(k, 12), "offline": _section(k // 2, 12), "end_to_end": e2e,
            "end_to_end_planner": e2e, "plan": {"step": Rate(k, 90).to_json(), "plan": Rate(1, 40).to_json(),
                                                "skill_step": Rate(k, 90).to_json(), "skill_plan": Rate(2, 40).to_json()}}


def test_every_table_gives_avg_beside_pooled_with_intervals_and_n(tmp_path: Path) -> None:
    results = {"(SL)^3 (10%)": [_evaluation(6)], "seq2seq": [_evaluation(2)]}
    report = write_report(tmp_path, "quick", "valid_seen", results, {}, {}, {}, 1.0, 1).read_text()
    for title in ("Table 2a", "Table 2b", "Table 3"):
        block = report.split(f"## {title}")[1].split("\n## ")[0]
        header = next(line for line in block.splitlines() if line.startswith("| model"))
        assert "Avg [95% CI] (n)" in header and "pooled [95% CI] (n)" in header, title
        cols = [c.strip() for c in header.strip("|").split("|")]
        ia, ip = (next(i for i, c in enumerate(cols) if key in c) for key in ("Avg [", "pooled ["))
        ours = [line for line in block.splitlines() if line.startswith("| ours") or line.startswith("| (SL)")
                or line.startswith("| seq2seq")]
        assert ours, title
        for line in ours:
            cells = [c.strip() for c in line.strip("|").split("|")]
            assert re.fullmatch(RATE, cells[ia]) and re.fullmatch(RATE, cells[ip]), (title, line)
    # Table 2a keeps the paper's rows beside ours, and every type's cell carries its interval
    assert "| paper: (SL)^3 (10%) | 50 |" in report and "| paper: seq2seq | 25 |" in report
    row = next(line for line in report.splitlines() if line.startswith("| ours: seq2seq"))
    assert len(re.findall(r"\d+ \[\d+–\d+\]", row)) == len(COLUMNS)
    assert "Subtask episodes per type: Clean 12" in report
    # the bar chart is written, linked and captioned
    assert (tmp_path / "subtask_success.png").exists() and "](subtask_success.png)" in report
    assert "white diamonds: the paper's figure" in report
    assert "--runs" not in report
    chosen = write_report(tmp_path, "default", "valid_seen", results, {}, {}, {}, 1.0, 1,
                          runs=["sl3-10", "seq2seq"]).read_text()
    assert "Only these runs of the `default` report (`--runs`): sl3-10, seq2seq." in chosen


def test_avg_interval_recombines_the_per_type_wilson_intervals() -> None:
    by = {"Pick": Rate(0, 9).to_json(), "Put": Rate(9, 9).to_json(), "GoTo": Rate(30, 60).to_json()}
    a = avg_rate(by)
    assert a["rate"] == pytest.approx(1.5 / 3) and a["n"] == 78 and a["types"] == 3
    lo, hi = a["ci95"]
    # MOVER: Avg -/+ the root sum of squares of the per-type half-widths on each side, over K
    down = sum((v["rate"] - v["ci95"][0]) ** 2 for v in by.values()) ** 0.5 / 3
    up = sum((v["ci95"][1] - v["rate"]) ** 2 for v in by.values()) ** 0.5 / 3
    assert lo == pytest.approx(a["rate"] - down, abs=1e-4) and hi == pytest.approx(a["rate"] + up, abs=1e-4)
    assert 0 <= lo < a["rate"] < hi <= 1
    # an average is surer than any one of its types
    assert hi - lo < min(v["ci95"][1] - v["ci95"][0] for v in by.values())


def test_old_evaluations_without_intervals_get_them() -> None:
    r = {"rate": 0.3079, "n": 380}  # as written before intervals were recorded
    assert with_ci(r)["ci95"] == Rate(117, 380).to_json()["ci95"]
    assert pct(r) == "30.8 [26.4–35.6] (n=380)"
    # a per-type mean, or a mean over seeds, is not one binomial: no Wilson interval invented for it
    assert with_ci({"rate": 0.5, "n": 80, "types": 8}).get("ci95") is None
    assert with_ci({"rate": 0.5, "n": 80, "spread": 0.1}).get("ci95") is None
    assert pct(None) == "–" and pct({"rate": None, "n": 0}) == "–"


def test_an_evaluation_cache_of_another_online_protocol_is_not_reused(tmp_path: Path,
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    import json

    import sl3.evaluate.runner as runner
    import sl3.train.rundir as run_files
    from sl3.evaluate.config import EvalConfig
    from sl3.evaluate.report import evaluate_variant

    calls: list[EvalConfig] = []

    def fake_evaluate(run_dir, config):  # noqa: ANN001, ANN202
        calls.append(config)
        return {**_evaluation(7), "online": _section(7, 12), "split": config.split}

    monkeypatch.setattr(runner, "evaluate_run", fake_evaluate)
    monkeypatch.setattr(run_files, "models_fingerprint", lambda run_dir: "fp")
    cache = tmp_path / "eval" / "sl3-10.json"
    cache.parent.mkdir()
    # written before the online protocol was part of the cache's key (its online rollouts ended at pi_E's STOP),
    # and with the retired protocol named
    for made_of in ({"models": "fp", "limit": 60, "sections": ["online"]},
                    {"models": "fp", "limit": 60, "online_until": "step", "sections": ["online"]}):
        cache.write_text(json.dumps({**_evaluation(3), "made_of": made_of}))
        res = evaluate_variant(tmp_path / "run", tmp_path, "sl3-10", "valid_seen", None, 60, ("online",))
        assert res["made_of"]["online_until"] == "plan" and res["online"] == _section(7, 12)
    assert [(c.split, c.limit, c.sections) for c in calls] == [("valid_seen", 60, ("online",))] * 2
    again = evaluate_variant(tmp_path / "run", tmp_path, "sl3-10", "valid_seen", None, 60, ("online",))
    assert len(calls) == 2 and again == json.loads(cache.read_text())  # the new cache is reused


def test_a_cache_of_another_retry_count_is_evaluated_again_for_sl3_and_kept_for_a_flat_policy(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The navigation retries are part of a cached evaluation's key (`made_of`), where they apply: an (SL)^3 run's
    cache from before the retries (none named) is evaluated again; a flat policy, which has no navigation step
    to run again, keeps its cache."""
    import json

    import sl3.evaluate.runner as runner
    import sl3.train.rundir as run_files
    from sl3.evaluate.agent import NAV_RETRIES
    from sl3.evaluate.report import evaluate_variant
    from sl3.train.config import preset_config

    calls: list[str] = []

    def fake_evaluate(run_dir, config):  # noqa: ANN001, ANN202
        calls.append(run_dir.name)
        return {**_evaluation(7), "online": _section(7, 12), "split": config.split}

    monkeypatch.setattr(runner, "evaluate_run", fake_evaluate)
    monkeypatch.setattr(run_files, "models_fingerprint", lambda run_dir: "fp")
    before = {"models": "fp", "limit": 60, "online_until": "plan", "sections": ["online"]}
    for key, policy in (("sl3-10", "sl3"), ("seq2seq2seq", "seq2seq2seq")):
        run = tmp_path / key
        run.mkdir()
        preset_config("micro", {"algorithm.policy": policy}).save(run / "config.json")
        cache = tmp_path / "eval" / f"{key}.json"
        cache.parent.mkdir(exist_ok=True)
        cache.write_text(json.dumps({**_evaluation(3), "split": "valid_seen", "made_of": before}))
        res = evaluate_variant(run, tmp_path, key, "valid_seen", None, 60, ("online",))
        assert res["made_of"].get("nav_retries") == (NAV_RETRIES if policy == "sl3" else None)
    assert calls == ["sl3-10"]


def test_table_2a_says_how_the_online_rollouts_ended(tmp_path: Path) -> None:
    from sl3.evaluate.tables import PLAN_NOTE, STEP_NOTE

    for until, note in ((None, PLAN_NOTE), ("step", STEP_NOTE)):  # results of the retired protocol say so
        ev = _evaluation(6)
        if until:
            ev["online"] = {**ev["online"], "until": until}
        report = write_report(tmp_path, "quick", "valid_seen", {"(SL)^3 (10%)": [ev]}, {}, {}, {}, 1.0, 1).read_text()
        block = report.split("## Table 2a")[1].split("\n## ")[0]
        assert note in block and (PLAN_NOTE if until else STEP_NOTE) not in block


def test_each_run_of_a_reproduce_reports_its_own_evaluation(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """At the default preset the supervision curve's 10% and 100% runs bear the names of two report variants
    ("(SL)^3 (10%)", "(SL)^3 (100%)"): each row and each point of the curve must still be its own run's."""
    from sl3.evaluate import report

    def fake_run(preset, v, seed, out, data, split, limit, extra, sections):  # noqa: ANN001, ANN202
        key = report.seeded_key(v.key, seed)
        return key, tmp_path / key, {"run": key, "sections": sections, "offline": {"run": key}}

    seen: dict = {}

    def fake_write(out, preset, split, results, curves, supervision, run_dirs, wall, seeds, data, jobs,  # noqa: ANN001, ANN202
                   runs=None, compared=None):
        seen.update(results=results, supervision=supervision, run_dirs=run_dirs)
        return out / "report.md"

    monkeypatch.setattr(report, "train_and_evaluate", fake_run)
    monkeypatch.setattr(report, "write_report", fake_write)
    monkeypatch.setattr(report, "segmentation_curve", lambda run_dir: [])
    report.reproduce("default", tmp_path / "out")
    keys = {v.name: v.key for v in report.variants_for("default")}
    assert {name: [r["run"] for r in rs] for name, rs in seen["results"].items()} == {n: [k] for n, k in keys.items()}
    assert all(r[0]["sections"] == report.SECTIONS for r in seen["results"].values())
    assert {f: s["run"] for f, s in seen["supervision"].items()} == {f: f"sup-{f:g}"
                                                                      for f in report.SUPERVISION_FRACTIONS}
    assert seen["run_dirs"]["(SL)^3 (10%)"] == tmp_path / "sl3-10"


def test_runs_chooses_the_reports_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """`--runs`: the default preset's side by side without its ablations and supervision curve; a key the report
    does not have is one line, before anything is trained."""
    from sl3.cli import main
    from sl3.evaluate import report

    trained: list[str] = []

    def fake_run(preset, v, seed, out, data, split, limit, extra, sections):  # noqa: ANN001, ANN202
        key = report.seeded_key(v.key, seed)
        trained.append(key)
        return key, tmp_path / key, {"run": key}

    seen: dict = {}
    monkeypatch.setattr(report, "train_and_evaluate", fake_run)
    monkeypatch.setattr(report, "write_report", lambda *a, **k: seen.update(a=a, k=k) or tmp_path / "report.md")
    monkeypatch.setattr(report, "segmentation_curve", lambda run_dir: [])
    report.reproduce("default", tmp_path / "out", seeds=2, runs=["sl3-10", "seq2seq", "seq2seq2seq"])
    assert sorted(trained) == sorted(["sl3-10", "sl3-10-seed1", "seq2seq", "seq2seq-seed1", "seq2seq2seq",
                                      "seq2seq2seq-seed1"])
    results, supervision = seen["a"][3], seen["a"][5]
    assert set(results) == {"(SL)^3 (10%)", "seq2seq", "seq2seq2seq"} and supervision == {}
    assert seen["k"]["runs"] == ["sl3-10", "seq2seq", "seq2seq2seq"]
    trained.clear()
    for argv, words in ((["--runs", "sl3-10,nope"], "--runs nope"), (["--runs", "sup-0.01"], "at least one"),
                        (["--runs", "sl3-10", "--experiments"], "--runs")):
        assert main(["reproduce", "--preset", "default", *argv, "--out", str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
    assert not trained and not (tmp_path / "r").exists()


def test_a_resumed_runs_training_time_is_that_of_all_its_invocations(tmp_path: Path) -> None:
    import json

    def run(name: str, killed: int) -> Path:
        d = tmp_path / name
        d.mkdir()
        # `killed` invocations stopped after 60 s of records each, then one that finished in 120 s
        recs = [{"time_s": 0.0, "phase": "setup", "event": "start", "resumed": False},
                {"time_s": 60.0, "phase": "it1.update", "event": "start"}] * killed
        recs += [{"time_s": 0.0, "phase": "setup", "event": "start", "resumed": False},
                 {"time_s": 120.0, "phase": "end", "event": "done", "wall_s": 120.0}]
        (d / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
        return d

    results = {"(SL)^3 (10%)": [_evaluation(6)], "seq2seq": [_evaluation(2)]}
    dirs = {"(SL)^3 (10%)": run("a", 1), "seq2seq": run("b", 0)}
    text = write_report(tmp_path / "out", "quick", "valid_seen", results, {}, {}, dirs, 1.0, 1).read_text()
    assert "| (SL)^3 (10%) | 3.0 (2 invocations, a killed one to its last record) |" in text
    assert "| seq2seq | 2.0 |" in text
