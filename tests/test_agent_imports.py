"""What an agent process imports: none of the libraries whose memory every agent would pay.

numpy, pydantic (with the models), YAML, matplotlib and ``dataclasses`` (which imports
``inspect``, ``ast``, ``dis`` and ``tokenize``: 1.3 MiB of a process's own memory) stay out of
``python -m etswarm.agents.process`` (docs/architecture.md, "Swarms of a thousand").
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.processes

ROOT = Path(__file__).resolve().parents[1]
KEPT_OUT = ("numpy", "pydantic", "etswarm.bus.messages", "yaml", "matplotlib", "dataclasses", "inspect")


def test_an_agent_process_imports_none_of_the_dear_libraries() -> None:
    """The agent's entry point, zenoh and the way a member joins load none of KEPT_OUT."""
    imports = "import json, sys, etswarm.agents.process, zenoh, etswarm.bus.session, etswarm.security.member"
    code = f"{imports}; print(json.dumps([m for m in {KEPT_OUT} if m in sys.modules]))"
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60, check=False
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout) == []
