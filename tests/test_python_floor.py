"""The install tells the truth: every module imports under the oldest Python that pyproject.toml declares.

The floor's interpreter is looked for on PATH (`python3.10`), in pyenv's versions, or named by $SL3_PYTHON_FLOOR;
the test is skipped, saying so, where none is found. Third-party packages are stubbed there (they need not be
installed for that interpreter), so what it checks is sl3's own import-time code: syntax, stdlib names
(`from typing import Self` fails on 3.10), class bodies and module-level calls."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def declared_floor() -> tuple[int, int]:
    text = (ROOT / "pyproject.toml").read_text()
    m = re.search(r'^requires-python\s*=\s*">=\s*(\d+)\.(\d+)"', text, re.M)
    assert m, "pyproject.toml declares requires-python as '>=X.Y'"
    return int(m.group(1)), int(m.group(2))


def floor_interpreter(version: tuple[int, int]) -> str | None:
    name = f"python{version[0]}.{version[1]}"
    found = [os.environ.get("SL3_PYTHON_FLOOR"), shutil.which(name)]
    found += sorted(str(p) for p in (Path.home() / ".pyenv" / "versions").glob(f"{version[0]}.{version[1]}.*/bin/python"))
    for exe in filter(None, found):
        try:
            out = subprocess.run([exe, "-c", "import sys; print(*sys.version_info[:2])"], capture_output=True,
                                 text=True, timeout=60)
        except OSError:
            continue
        if out.returncode == 0 and tuple(map(int, out.stdout.split())) == version:
            return exe
    return None


def test_requires_python_matches_the_interpreters_we_support() -> None:
    assert declared_floor() <= sys.version_info[:2]


def test_every_module_imports_under_the_declared_floor() -> None:
    version = declared_floor()
    exe = floor_interpreter(version)
    if exe is None:
        pytest.skip(f"no Python {version[0]}.{version[1]} found (PATH, ~/.pyenv, $SL3_PYTHON_FLOOR)")
    out = subprocess.run([exe, str(ROOT / "tests" / "python_floor_import.py"), str(ROOT / "src")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert re.search(rf"imported (\d+) of \1 modules under Python {version[0]}\.{version[1]}", out.stdout), out.stdout
