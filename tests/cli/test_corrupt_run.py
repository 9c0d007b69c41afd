"""Every file of a run directory, corrupted by hypothesis (truncated at a random byte, bytes flipped, keys
dropped, values of the wrong type, files swapped): the command that reads it exits 0 or exits 2 with one
line naming the file, never a traceback, and a failed command leaves the run exactly as it was."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.cli.support import assert_clean, copy_run, corrupt_bytes, corrupt_json, corrupt_jsonl, run_cli, snapshot

EXAMPLES = 20
FAST = settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
COUNTS: dict[str, dict[str, int]] = {}  # file kind -> outcome -> examples (printed by the last test)


def _record(kind: str, rc: int) -> None:
    c = COUNTS.setdefault(kind, {"exit 2": 0, "success": 0})
    c["exit 2" if rc == 2 else "success"] += 1


def _try(tiny_run: Path, kind: str, rel: str, corrupted: bytes, argv_of, must_fail: bool = False) -> None:
    """Copy the run, write `corrupted` at RUN/rel, run the command, check the outcome and that a failure
    changed nothing."""
    with tempfile.TemporaryDirectory() as tmp:
        run = copy_run(tiny_run, Path(tmp) / "run")
        (run / rel).write_bytes(corrupted)
        before = snapshot(run)
        argv = argv_of(run)
        rc, _, err = run_cli(argv)
        assert_clean(rc, err, argv)
        _record(kind, rc)
        if must_fail:
            assert rc == 2, (rel, err)
        if rc == 2:
            assert rel.split("/")[-1] in err or rel.split("/")[-2] in err, err  # names the file (or its model)
            assert snapshot(run) == before, "a failed command changed the run directory"


def _resume(run: Path) -> list[str]:
    return ["train", "--resume", str(run)]


def _show(model: str):
    return lambda run: ["models", "show", str(run / "models" / model), "--json"]


@pytest.mark.parametrize("rel", ["config.json", "state.json", "manifest.json"])
def test_run_json_files(tiny_run: Path, rel: str) -> None:
    data = (tiny_run / rel).read_bytes()

    @FAST
    @given(c=corrupt_json(data))
    def check(c: tuple[str, bytes]) -> None:
        _try(tiny_run, rel, rel, c[1], _resume)

    check()


@pytest.mark.parametrize("rel", ["metrics.jsonl", "segmentations/it1.jsonl", "segmentations/it1.segment.jsonl"])
def test_run_jsonl_files(tiny_run: Path, rel: str) -> None:
    data = (tiny_run / rel).read_bytes()

    @FAST
    @given(c=corrupt_jsonl(data))
    def check(c: tuple[str, bytes]) -> None:
        _try(tiny_run, rel.split("/")[0] if "/" in rel else rel, rel, c[1], _resume)

    check()


@pytest.mark.parametrize("model", ["controller", "executor", "proposal"])
def test_model_weights_always_fail(tiny_run: Path, model: str) -> None:
    """The weights' digest in config.json catches every damage, even a flip inside a tensor."""
    rel = f"models/{model}/model.safetensors"
    data = (tiny_run / rel).read_bytes()

    @FAST
    @given(c=corrupt_bytes(data), via=st.sampled_from(["show", "resume"]))
    def check(c: tuple[str, bytes], via: str) -> None:
        _try(tiny_run, "model.safetensors", rel, c[1], _show(model) if via == "show" else _resume, must_fail=True)

    check()


@pytest.mark.parametrize("rel", ["models/executor/config.json", "models/controller/config.json",
                                 "models/executor/actions.json", "models/proposal/vocab.json"])
def test_model_side_files(tiny_run: Path, rel: str) -> None:
    data = (tiny_run / rel).read_bytes()
    model = rel.split("/")[1]

    @FAST
    @given(c=corrupt_json(data))
    def check(c: tuple[str, bytes]) -> None:
        _try(tiny_run, "models/*/" + rel.split("/")[-1], rel, c[1], _show(model))

    check()


SWAPS = [("config.json", "manifest.json"), ("state.json", "manifest.json"), ("state.json", "config.json"),
         ("models/controller/model.safetensors", "models/executor/model.safetensors"),
         ("models/controller/config.json", "models/proposal/config.json"),
         ("segmentations/it1.jsonl", "metrics.jsonl"), ("models/executor/vocab.json", "models/proposal/vocab.json")]


@pytest.mark.parametrize("a,b", SWAPS)
def test_swapped_files_fail_cleanly(tiny_run: Path, a: str, b: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        run = copy_run(tiny_run, Path(tmp) / "run")
        (run / a).write_bytes((tiny_run / b).read_bytes())
        (run / b).write_bytes((tiny_run / a).read_bytes())
        before = snapshot(run)
        for argv in (_resume(run), ["models", "show", str(run / "models" / "executor")],
                     ["models", "show", str(run / "models" / "controller")]):
            rc, _, err = run_cli(argv)
            assert_clean(rc, err, argv)
            _record("swapped", rc)
        rc, _, err = run_cli(_resume(run))
        assert rc == 2 and snapshot(run) == before, err


def test_swapped_model_directories(tiny_run: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        run = copy_run(tiny_run, Path(tmp) / "run")
        m = run / "models"
        shutil.move(m / "controller", m / "x")
        shutil.move(m / "executor", m / "controller")
        shutil.move(m / "x", m / "executor")
        for argv in (_resume(run), ["evaluate", "--run", str(run), "--sections", "plan", "--limit", "1"]):
            rc, _, err = run_cli(argv)
            assert rc == 2 and "swapped model directories" in err, err
            assert_clean(rc, err, argv)


def test_zz_report_counts(capsys: pytest.CaptureFixture[str]) -> None:
    """Print how many generated cases ended how (pytest -s shows it; the closing note quotes it)."""
    with capsys.disabled():
        for kind, c in sorted(COUNTS.items()):
            print(f"\n  {kind:32s} exit 2: {c['exit 2']:3d}  success: {c['success']:3d}", end="")
        print()
