"""Where the ALFRED data lives, in this order: `--data DIR`, `$SL3_DATA`, `../shared/data/alfred` beside the
repository when present, then the user data directory that `sl3 data fetch` writes (platformdirs)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from sl3.errors import DataError

ENV_VAR = "SL3_DATA"
# The repository root is three levels above this file (src/sl3/alfred/paths.py).
REPO_ROOT = Path(__file__).resolve().parents[3]
DEFAULT_RELATIVE = Path("..") / "shared" / "data" / "alfred"

_HOW_TO_GET = (
    "Get ALFRED's expert demonstrations with `sl3 data fetch` (downloads ALFRED's public files into "
    "the user data directory, or --to DIR; --from PATH uses archives you already have), or point sl3 at a "
    f"directory in its compact form with --data DIR or ${ENV_VAR}. `sl3 data where` shows the lookup."
)


@dataclass(frozen=True)
class DataLocation:
    """A data directory and why it was chosen (`sl3 data where` prints both)."""

    path: Path
    why: str


def default_data_dir() -> Path:
    """`../shared/data/alfred` beside the repository (a workplace layout; absent in a plain clone)."""
    return (REPO_ROOT / DEFAULT_RELATIVE).resolve()


def user_data_dir() -> Path:
    """Where `sl3 data fetch` writes by default: the platform's user data directory (XDG on Linux)."""
    import platformdirs

    return platformdirs.user_data_path("sl3", appauthor=False) / "alfred"


def candidates(arg: str | os.PathLike[str] | None = None) -> list[DataLocation]:
    """Every place looked at, in order, whether or not it exists."""
    out = []
    if arg:
        out.append(DataLocation(Path(arg).expanduser(), "--data"))
    env = os.environ.get(ENV_VAR)
    if env:
        out.append(DataLocation(Path(env).expanduser(), f"${ENV_VAR}"))
    out.append(DataLocation(default_data_dir(), "../shared/data/alfred beside the repository"))
    out.append(DataLocation(user_data_dir(), "the user data directory (`sl3 data fetch` writes there)"))
    return out


def find_data_dir(arg: str | os.PathLike[str] | None = None) -> DataLocation | None:
    """The data directory to read, or None when nothing is found.

    An explicit choice (--data, $SL3_DATA) is final: it is returned even if missing, so that the caller can name
    it in an error instead of silently reading another directory.
    """
    for loc in candidates(arg):
        if loc.why == "--data" or loc.why == f"${ENV_VAR}" or loc.path.is_dir():
            return loc
    return None


def resolve_data_dir(arg: str | os.PathLike[str] | None = None) -> Path:
    """Return the data directory to read (see `find_data_dir`). Raises DataError with instructions when none is
    found or the chosen one does not exist."""
    loc = find_data_dir(arg)
    if loc is None:
        looked = "; ".join(str(c.path) for c in candidates(arg))
        raise DataError(f"no ALFRED data directory found (looked at: {looked}). {_HOW_TO_GET}")
    if loc.path.exists() and not loc.path.is_dir():
        raise DataError(f"data directory {loc.path} (from {loc.why}) is not a directory. {_HOW_TO_GET}")
    if not loc.path.is_dir():
        raise DataError(f"data directory {loc.path} (from {loc.why}) does not exist. {_HOW_TO_GET}")
    return loc.path
