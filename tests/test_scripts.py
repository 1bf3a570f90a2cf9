"""Every script in tools/ and bench/ answers --help with its usage and writes nothing (issue 27:
tools/foxglove_layout.py once took --help for an agent id and rewrote docs/foxglove-layout.json)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.processes

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p.relative_to(ROOT) for folder in ("tools", "bench") for p in (ROOT / folder).glob("*.py"))


def _tree() -> dict[Path, int]:
    """The modification time of every file a script could write by mistake: docs/ (the committed
    layout, figures), tools/, bench/ and the checkout's top level."""
    out = {p: p.stat().st_mtime_ns for p in ROOT.iterdir() if p.is_file()}
    for folder in ("docs", "tools", "bench"):
        for dirpath, dirs, files in os.walk(ROOT / folder):
            dirs[:] = [d for d in dirs if d not in ("__pycache__", "_build")]
            out.update({Path(dirpath, f): Path(dirpath, f).stat().st_mtime_ns for f in files})
    return out


@pytest.mark.parametrize("script", SCRIPTS, ids=str)
def test_help_prints_usage_and_writes_nothing(script: Path, tmp_path: Path) -> None:
    """`python SCRIPT --help`: exit 0, a usage line, no file written (in the checkout or the cwd)."""
    before = _tree()
    out = subprocess.run([sys.executable, str(ROOT / script), "--help"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert out.returncode == 0, out.stderr[-1000:]
    assert out.stdout.startswith("usage:"), out.stdout[:200]
    assert list(tmp_path.iterdir()) == [] and _tree() == before
