"""The architecture of docs/architecture.md, checked: one-way layers, a domain-free core, small rooms."""

from __future__ import annotations

import re
from pathlib import Path

from importlinter.cli import lint_imports

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "sl3"
MAX_LINES = 450


def test_import_contracts_hold() -> None:
    # the contracts live in pyproject.toml ([tool.importlinter]); 0 = every contract kept
    assert lint_imports(config_filename=str(ROOT / "pyproject.toml"), no_cache=True) == 0


def test_no_source_file_over_the_limit() -> None:
    sizes = {str(p.relative_to(SRC)): len(p.read_text().splitlines()) for p in SRC.rglob("*.py")}
    big = {k: v for k, v in sizes.items() if v > MAX_LINES}
    assert not big, f"files over {MAX_LINES} lines: {big}"


def test_variants_are_compared_only_in_the_registry() -> None:
    # Policies differ by class (sl3.policies); nothing else branches on a variant's name.
    pattern = re.compile(r"variant\s*(==|!=|\bin\b)|\.variant\s*(==|!=)")
    hits = [f"{p.relative_to(SRC)}:{i}" for p in SRC.rglob("*.py") if "policies" not in p.parts
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not hits, f"variant string checks outside sl3.policies: {hits}"
