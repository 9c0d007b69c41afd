"""`sl3 data fetch --from` at full size, without internet: archives with ALFRED's layout are rebuilt from a compact
data directory (train and valid_seen; valid_unseen is never read), fetched from, and the result compared with the
directory they came from, file by file. Prints the figures and the time of each step.

    python benchmarks/fetch_rebuilt.py --data ../shared/data/alfred --constants-py PATH/gen/constants.py --work DIR

`--constants-py`: ALFRED's own gen/constants.py (not in this repository); without it one is written from the
data directory's constants.json, which checks the pipeline but not the reading of ALFRED's real file.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sl3.alfred.fetch import ALFRED_COMMIT, OFFICIAL  # noqa: E402
from tests.alfred.official_archives import (  # noqa: E402
    compact_lines,
    constants_py_from_json,
    write_repository_archive,
    write_trajectory_archive,
)

SPLITS = ("train", "valid_seen")


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, type=Path)
    ap.add_argument("--constants-py", type=Path, default=None)
    ap.add_argument("--work", required=True, type=Path)
    args = ap.parse_args()
    src: Path = args.data
    archives = args.work / "archives"
    archives.mkdir(parents=True, exist_ok=True)

    t0 = time.time()
    lines = {s: compact_lines(src, s) for s in SPLITS}
    traj = write_trajectory_archive(archives / OFFICIAL.trajectories.filename, lines)
    t1 = time.time()
    constants_py = (args.constants_py.read_text() if args.constants_py else
                    constants_py_from_json(json.loads((src / "constants.json").read_text())))
    repo = write_repository_archive(archives / OFFICIAL.repository.filename, ALFRED_COMMIT, src / "layouts",
                                    constants_py, licence=(src / "LICENSE").read_text())
    print(f"rebuilt {traj.name}: {traj.stat().st_size / 1e6:.1f} MB, "
          + ", ".join(f"{s} {len(v):,}" for s, v in lines.items()) + f" trajectories ({t1 - t0:.0f} s)")
    print(f"rebuilt {repo.name}: {repo.stat().st_size / 1e6:.1f} MB (constants.py: "
          f"{'ALFRED' if args.constants_py else 'written from constants.json'})")

    out = args.work / "alfred"
    sl3 = [sys.executable, "-m", "sl3.cli"]
    t2 = time.time()
    subprocess.run(sl3 + ["data", "fetch", "--to", str(out), "--splits", ",".join(SPLITS), "--from", str(archives),
                          "--downloads", str(args.work / "downloads"), "--force"], check=True)
    t3 = time.time()
    print(f"sl3 data fetch --from: {t3 - t2:.0f} s")
    for s in SPLITS:
        stats = json.loads(subprocess.run(sl3 + ["data", "stats", "--data", str(out), "--split", s, "--json"],
                                          check=True, capture_output=True, text=True).stdout)
        same = compact_lines(out, s) == lines[s]
        print(f"sl3 data stats --split {s} --json: trajectories {stats['trajectories']:,}; "
              f"lines identical to the source: {same}")
    print(f"constants.json identical: {digest(out / 'constants.json') == digest(src / 'constants.json')}")
    layouts = sorted(p.name for p in (src / "layouts").iterdir())
    same = all(digest(out / "layouts" / n) == digest(src / "layouts" / n) for n in layouts)
    print(f"layouts: {len(layouts)} files, identical: {same}")


if __name__ == "__main__":
    main()
