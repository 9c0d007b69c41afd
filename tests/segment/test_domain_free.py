"""sl3.segment knows no domain: importing it loads nothing of ALFRED, the simulator or sl3.domains."""

from __future__ import annotations

import subprocess
import sys


def test_segment_imports_no_domain() -> None:
    code = (
        "import sys\n"
        "import sl3.segment.dp, sl3.segment.hmm, sl3.segment.io, sl3.segment.metrics, sl3.segment.semiring\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[:2] in (['sl3', 'alfred'], ['sl3', 'sim'], ['sl3', 'domains']))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"sl3.segment imported {out}"
