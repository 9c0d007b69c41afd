"""Where the ALFRED data lives: `--data DIR`, else `$SL3_DATA`, else `../shared/data/alfred`."""

from __future__ import annotations

import os
from pathlib import Path

from sl3.errors import DataError

ENV_VAR = "SL3_DATA"
# The repository root is three levels above this file (src/sl3/alfred/paths.py).
REPO_ROOT = Path(__file__).resolve().parents[3]
DEFAULT_RELATIVE = Path("..") / "shared" / "data" / "alfred"

_HOW_TO_GET = (
    "sl3 needs ALFRED's expert demonstrations. Either point it at a directory in sl3's compact form "
    "(train.jsonl.gz, valid_seen.jsonl.gz, layouts/, constants.json) with --data DIR or the environment "
    f"variable {ENV_VAR}, or download ALFRED's official json_2.1.0 trajectories "
    "(https://github.com/askforalfred/alfred, data/download_data.sh json) and convert them with "
    "`sl3 data convert OFFICIAL_DIR OUT_DIR`."
)


def default_data_dir() -> Path:
    return (REPO_ROOT / DEFAULT_RELATIVE).resolve()


def resolve_data_dir(arg: str | os.PathLike[str] | None = None) -> Path:
    """Return the data directory to read: the argument, else $SL3_DATA, else the default if it exists.

    Raises DataError with instructions when none is found.
    """
    if arg:
        path = Path(arg).expanduser()
        if not path.is_dir():
            raise DataError(f"data directory {path} (from --data) does not exist. {_HOW_TO_GET}")
        return path
    env = os.environ.get(ENV_VAR)
    if env:
        path = Path(env).expanduser()
        if not path.is_dir():
            raise DataError(f"data directory {path} (from ${ENV_VAR}) does not exist. {_HOW_TO_GET}")
        return path
    path = default_data_dir()
    if path.is_dir():
        return path
    raise DataError(f"no data directory given and the default {path} does not exist. {_HOW_TO_GET}")
