"""What the CLI writes: whole files (a temporary name, then a rename) into checked folders."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from coordinator.summary import Summary

from bus.data import JSONObject
from cli.options import UsageError


def write_atomic(path: Path, text: str) -> None:
    """Write ``path`` whole (temp file, then rename), or leave nothing and raise a UsageError."""
    if path.is_dir():
        raise UsageError(f"{path}: cannot write (is a directory)")
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text)
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise UsageError(f"{path}: cannot write ({exc.strerror or exc.__class__.__name__})") from None


def check_out_dir(out: Path | None) -> None:
    if out is not None and out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")


def write_run_outputs(out: Path, summary: Summary, events: list[JSONObject]) -> None:
    """summary.json and events.jsonl, each written whole."""
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    write_atomic(out / "events.jsonl", "".join(json.dumps(e) + "\n" for e in events))
