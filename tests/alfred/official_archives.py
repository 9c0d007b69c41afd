"""Archives with the official layout, made from compact data, and a local HTTP server that serves them.

`official_from_compact` is the inverse of `sl3.alfred.official.compact_from_official` on the fields the compact
form keeps (images and smooth frames are dropped by the forward direction, so they are absent here too). The
archives it builds have ALFRED's layout: `json_2.1.0/<split>/<task>/<trial>/traj_data.json` in a 7z, and
`alfred-<commit>/gen/layouts/*`, `gen/constants.py`, `LICENSE` in a tar.gz.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import tarfile
import threading
from collections.abc import Iterable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import py7zr


def official_from_compact(o: dict[str, Any]) -> dict[str, Any]:
    """One compact trajectory as an official traj_data.json object."""
    low = []
    for a in o["low_actions"]:
        api = {k: a[k] for k in ("action", "objectId", "receptacleObjectId") if k in a}
        low.append({"api_action": api, "discrete_action": {"action": a["action"], "args": {}},
                    "high_idx": a["high_idx"]})
    high = [{"high_idx": h["high_idx"], "discrete_action": {"action": h["action"], "args": h["args"]},
             "planner_action": h["planner_action"]} for h in o["high_pddl"]]
    return {"images": [], "pddl_params": o["pddl_params"], "plan": {"high_pddl": high, "low_actions": low},
            "scene": o["scene"], "task_id": o["task_id"], "task_type": o["task_type"],
            "turk_annotations": {"anns": o["anns"]}}


def compact_lines(data_dir: Path, split: str) -> list[str]:
    with gzip.open(data_dir / f"{split}.jsonl.gz", "rt", encoding="utf-8") as f:
        return f.read().splitlines()


def write_trajectory_archive(path: Path, splits: dict[str, Iterable[str]], extra: dict[str, bytes] | None = None) -> Path:
    """A json_2.1.0.7z holding each compact line of `splits[split]` as
    json_2.1.0/<split>/<task>/<trial>/traj_data.json (the task folder taken from the line's own path)."""
    with py7zr.SevenZipFile(path, mode="w") as z:
        for split, lines in splits.items():
            for line in lines:
                o = json.loads(line)
                task_trial = "/".join(o["path"].split("/")[2:4])
                z.writestr(json.dumps(official_from_compact(o)), f"json_2.1.0/{split}/{task_trial}/traj_data.json")
        for name, data in (extra or {}).items():
            z.writestr(data, name)
    return path


def constants_py_from_json(constants: dict[str, Any]) -> str:
    """A constants.py in ALFRED's style that yields `constants` (sets where ALFRED writes sets), with statements
    around it that a reader must skip without running."""
    sets = {"RECEPTACLES"}
    out = ["import os", "from collections import OrderedDict", "", "os.system('touch PWNED')",
           "SCRATCH = open('PWNED2', 'w')", "def helper():", "    return 1", ""]
    for k, v in constants.items():
        if k in sets:
            out.append(f"{k} = {{{', '.join(repr(x) for x in v)}}}")
        elif k == "SCENE_TYPE":
            out.append("SCENE_TYPE = {" + ", ".join(f"{r!r}: range({v[r][0]}, {v[r][-1] + 1})" for r in v) + "}")
        elif isinstance(v, dict) and all(isinstance(x, list) for x in v.values()):
            out.append(f"{k} = {{" + ", ".join(f"{a!r}: set({b!r})" for a, b in v.items()) + "}")
        else:
            out.append(f"{k} = {v!r}")
    return "\n".join(out) + "\n"


def write_repository_archive(path: Path, commit: str, layouts: Path, constants_py: str,
                             licence: str = "MIT License\n") -> Path:
    """alfred-<commit>.tar.gz with gen/layouts/<files of `layouts`>, gen/constants.py, LICENSE and a file a
    reader must ignore."""
    def add(tar: tarfile.TarFile, name: str, data: bytes) -> None:
        info = tarfile.TarInfo(f"alfred-{commit}/{name}")
        info.size = len(data)
        tar.addfile(info, io.BytesIO(data))

    with tarfile.open(path, "w:gz") as tar:
        add(tar, "README.md", b"ALFRED\n")
        add(tar, "LICENSE", licence.encode())
        add(tar, "gen/constants.py", constants_py.encode())
        for f in sorted(layouts.iterdir()):
            add(tar, f"gen/layouts/{f.name}", f.read_bytes())
    return path


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class FileServer:
    """A threaded HTTP server on 127.0.0.1 serving `files` (url path -> bytes), with HTTP Range.

    `cut_first`: url path -> bytes after which the first response for that path is cut (the connection closes
    before Content-Length is reached). `ignore_range`: answer every request with the whole file (200).
    `requests` records (path, Range header) of every request."""

    def __init__(self, files: dict[str, bytes], cut_first: dict[str, int] | None = None,
                 ignore_range: bool = False) -> None:
        self.files = files
        self.cut_first = dict(cut_first or {})
        self.ignore_range = ignore_range
        self.requests: list[tuple[str, str | None]] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: Any) -> None:  # quiet test output
                pass

            def do_GET(self) -> None:  # noqa: N802 (http.server's name)
                rng = self.headers.get("Range")
                server.requests.append((self.path, rng))
                data = server.files.get(self.path)
                if data is None:
                    self.send_error(404)
                    return
                start = 0
                if rng and not server.ignore_range:
                    start = int(rng.removeprefix("bytes=").split("-")[0])
                    if start >= len(data):
                        self.send_response(416)
                        self.send_header("Content-Range", f"bytes */{len(data)}")
                        self.end_headers()
                        return
                    self.send_response(206)
                    self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
                else:
                    self.send_response(200)
                body = data[start:]
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                cut = server.cut_first.pop(self.path, None)
                self.wfile.write(body[:cut] if cut is not None else body)
                if cut is not None:
                    self.wfile.flush()
                    self.close_connection = True

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}"

    def __enter__(self) -> FileServer:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
