"""Arguments several verbs share, defined once."""

from __future__ import annotations

import argparse


def add_data_arg(p: argparse.ArgumentParser) -> None:
    """--data DIR: where the domain's data is (ALFRED: else $SL3_DATA, else ../shared/data/alfred)."""
    p.add_argument("--data", metavar="DIR", default=None,
                   help="data directory (default: $SL3_DATA, else ../shared/data/alfred when it exists)")
