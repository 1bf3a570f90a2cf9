"""The member commands' words, in real processes: a router given a bad link endpoint refuses it in
one line naming --connect instead of saying "linked to ..." and retrying for ever (or blaming
--listen)."""

from __future__ import annotations

import pytest

from tests.helpers import assert_one_line_error
from tests.procs import fresh_endpoint, run_cli

pytestmark = pytest.mark.processes


@pytest.mark.parametrize("link", ["garbage", "tcp/127.0.0.1:notaport", "tcp/256.1.1.1:7447"])
def test_a_router_refuses_a_bad_link_endpoint_naming_connect(link: str) -> None:
    """Exit 2 at once, one line naming --connect and the endpoint, nothing about --listen."""
    proc = run_cli(["router", "--listen", fresh_endpoint(), "--connect", link], timeout=30)
    line = assert_one_line_error(proc, "--connect")
    assert link in line and "--listen" not in line
