"""Kill a micro training at random moments, resume it, and check that the final models are bit-identical to an
uninterrupted run's. Prints one row per trial and the count of identical ones.

    python benchmarks/soak_resume.py --trials 20 --work DIR [--data DIR] [--signal KILL|TERM] [--seed 0]

Every run uses one thread, PYTHONHASHSEED=0 and one shared observation cache, the conditions under which a
training is reproducible bit for bit. A kill lands at a uniform random time between the first state file and
the end of the uninterrupted run's duration; `--signal TERM` sends SIGTERM instead (the run then stops itself
with exit 143). Compared: every file under models/ and segmentations/ (sha256).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "tests" / "fixtures" / "alfred"


def digests(run: Path) -> dict[str, str]:
    out = {}
    for sub in ("models", "segmentations"):
        for p in sorted((run / sub).rglob("*")):
            if p.is_file():
                out[p.relative_to(run).as_posix()] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def last_phase(run: Path) -> str:
    try:
        done = json.loads((run / "state.json").read_text()).get("done", [])
    except (OSError, ValueError):
        return "(no state yet)"
    return done[-1] if done else "(none finished)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--work", type=Path, required=True)
    ap.add_argument("--data", type=Path, default=FIXTURE, help="data directory (default: the test fixture)")
    ap.add_argument("--signal", choices=("KILL", "TERM"), default="KILL")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    work: Path = args.work
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    env = {**os.environ, "PYTHONHASHSEED": "0", "HF_HUB_OFFLINE": "1"}
    sl3 = [sys.executable, "-m", "sl3.cli"]
    common = ["--obs-cache", str(work / "obs_cache.npz")]
    train = sl3 + ["train", "--preset", "micro", "--num_threads=1", "--data", str(args.data)] + common

    t0 = time.time()
    subprocess.run(train + ["--out", str(work / "reference")], env=env, check=True, capture_output=True)
    duration = time.time() - t0  # the first run also fills the observation cache: an upper bound
    t0 = time.time()
    subprocess.run(train + ["--out", str(work / "reference2")], env=env, check=True, capture_output=True)
    duration = time.time() - t0
    ref = digests(work / "reference")
    assert ref == digests(work / "reference2"), "two uninterrupted runs differ: the soak cannot compare"
    print(f"uninterrupted micro run: {duration:.0f} s, {len(ref)} files under models/ and segmentations/; "
          "two runs identical")

    rng = random.Random(args.seed)
    sig = signal.SIGKILL if args.signal == "KILL" else signal.SIGTERM
    identical = redraws = 0
    print(f"{'trial':>5} {'kill at':>8} {'rc':>5} {'last phase done':<18} {'resumes':>7} identical")
    i = 0
    while i < args.trials:
        run = work / f"trial{i + 1:02d}"
        proc = subprocess.Popen(train + ["--out", str(run)], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        # wait for the run directory, so that every kill hits a training rather than Python's start-up
        while not (run / "state.json").exists() and proc.poll() is None:
            time.sleep(0.05)
        start = time.time()
        at = rng.uniform(0.0, duration * 0.9)
        while time.time() - start < at and proc.poll() is None:
            time.sleep(0.02)
        if proc.poll() is not None:  # finished before the kill: not a trial; draw again
            shutil.rmtree(run)
            redraws += 1
            continue
        i += 1
        proc.send_signal(sig)
        err = proc.communicate()[1]
        rc, phase = proc.returncode, last_phase(run)
        resumes = 0
        while rc != 0 and resumes < 3:
            resumes += 1
            r = subprocess.run(sl3 + ["train", "--resume", str(run)] + common, env=env, capture_output=True, text=True)
            rc, err = r.returncode, r.stderr
        same = rc == 0 and digests(run) == ref
        identical += same
        note = "" if rc == 0 else f"  resume failed: {err.strip().splitlines()[-1] if err.strip() else rc}"
        print(f"{i:>5} {at:>7.1f}s {proc.returncode:>5} {phase:<18} {resumes:>7} {'yes' if same else 'NO'}{note}")
    print(f"{identical} of {args.trials} identical to the uninterrupted run (SIG{args.signal}; "
          f"{redraws} draws fell after the run's end and were drawn again)")
    sys.exit(0 if identical == args.trials else 1)


if __name__ == "__main__":
    main()
