"""Every check of an id, a run id, a name or an endpoint is a full match: a value with a trailing
line break (which ``$`` matches before) is refused by each, and no pattern in the sources ends in
a bare ``$``."""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from etswarm.bus.keys import check_chunk
from etswarm.cli.checks import check_router_host, listen_endpoint
from etswarm.cli.compose import compose_text
from etswarm.cli.options import UsageError
from etswarm.security.chain import linked_files
from etswarm.security.compose import service_name_problem
from etswarm.security.ids import check_agent_id, check_run_id
from etswarm.topology.load import is_builtin

pytestmark = pytest.mark.pure
ROOT = Path(__file__).resolve().parents[1]


def _refuses(check: Callable[[str], Any], value: str) -> bool:
    try:
        return check(value) is None or check(value) is False
    except (ValueError, UsageError):
        return True


@pytest.mark.parametrize(
    ("name", "check", "good"),
    [
        ("key chunk", lambda v: check_chunk("agent id", v), "r1"),
        ("run id", check_run_id, "r1"),
        ("agent id", check_agent_id, "7"),
        ("router host", check_router_host, "router.example"),
        ("compose service", lambda v: service_name_problem(v) is None or None, "a1"),
        ("random topology", lambda v: is_builtin(v) or None, "random-5"),
        ("port 0 endpoint", lambda v: listen_endpoint("--listen", v) != v or None, "tcp/127.0.0.1:0"),
    ],
)
@pytest.mark.parametrize("tail", ["\n", "\r\n", "\n\n"])
def test_a_trailing_line_break_is_refused_by_every_validator(
    name: str, check: Callable[[str], Any], good: str, tail: str
) -> None:
    """The value itself passes; the same value with a line break after it does not."""
    assert not _refuses(check, good)
    assert _refuses(check, good + tail)


def test_a_router_file_name_with_a_line_break_is_no_linked_router(tmp_path: Path) -> None:
    """router-1.json5 names router 1; 'router-2.json5\\n' names no router."""
    (tmp_path / "router-1.json5").write_text("{}")
    (tmp_path / "router-2.json5\n").write_text("{}")
    assert linked_files(tmp_path) == [tmp_path / "router-1.json5"]


def test_no_pattern_in_the_sources_ends_in_a_bare_dollar() -> None:
    """A regex ending in ``$`` matches before a trailing newline: validators use fullmatch."""
    found = []
    for part in ("agents", "bus", "cli", "coordinator", "faults", "recorder", "security", "topology"):
        for path in (ROOT / part).rglob("*.py"):
            for k, line in enumerate(path.read_text().splitlines(), 1):
                if re.search(r"re\.(compile|match|search|fullmatch)\(r?[\"'].*\$[\"']", line):
                    found.append(f"{path.relative_to(ROOT)}:{k}")
    assert found == []


def _compose(tmp_path: Path, out: Path, run_id: str = "compose") -> dict[str, Any]:
    args = argparse.Namespace(
        topology="random-2", run_id=run_id, out=out, compose=tmp_path / "c.yml", tls=False,
        router_host=None, mount=None,
    )  # fmt: skip
    text = compose_text(args, ["1", "2"])
    return {"text": text, "doc": yaml.safe_load(text)}


def test_a_folder_name_with_yaml_in_it_stays_a_string_of_the_compose_file(tmp_path: Path) -> None:
    """An --out folder named with a line break and YAML becomes no key of the compose file, and
    its '$' reaches compose as '$$' (no interpolation); comments hold no user text."""
    out = tmp_path / "s\nevil: {image: x}\n$HOME"
    got = _compose(tmp_path, out)
    doc, text = got["doc"], got["text"]
    assert set(doc) <= {"x-member", "services", "secrets", "x-written-by"}
    files = [s["file"] for s in doc["secrets"].values()]
    assert all(f.startswith("./s\nevil: {image: x}\n$$HOME/") for f in files)
    assert all("evil" not in line and "$" not in line for line in text.splitlines() if line.startswith("#"))
