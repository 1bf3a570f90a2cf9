"""The secure compose file's generator (etswarm.security.compose, etswarm.cli.compose), without processes:
the committed docker-compose.secure.yml is its output, and each service holds only its own files."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import pytest
import yaml

from etswarm.cli.compose import compose_text
from etswarm.cli.options import UsageError

pytestmark = pytest.mark.pure
ROOT = Path(__file__).resolve().parents[1]


def _args(topology: str, out: Path, compose: Path, tls: bool = True, **more: Any) -> argparse.Namespace:
    return argparse.Namespace(
        topology=topology, run_id="compose", out=out, compose=compose, tls=tls,
        router_host=more.get("router_host"), mount=more.get("mount"),
    )  # fmt: skip


def _secrets_of(services: dict[str, Any]) -> dict[str, set[str]]:
    return {name: set(spec.get("secrets", [])) for name, spec in services.items()}


def test_the_committed_secure_compose_file_is_the_generators_output_for_paper_g1() -> None:
    """docker-compose.secure.yml equals what `credentials paper-g1 --tls --compose` writes, so the
    two never drift."""
    compose = ROOT / "docker-compose.secure.yml"
    text = compose_text(_args("paper-g1", ROOT / "secrets", compose), ["1", "2", "3", "4", "5"])
    assert compose.read_text() == text


@pytest.mark.parametrize("tls", [True, False])
def test_every_generated_service_holds_only_its_own_secrets(tls: bool, tmp_path: Path) -> None:
    """Each agent service gets exactly its own fragment (with TLS its certificate, key and the
    CA), the router its own files, and every secret points into the credentials folder."""
    agents = [str(i) for i in range(1, 13)]
    doc = yaml.safe_load(
        compose_text(_args("random-12", tmp_path / "creds", tmp_path / "c.yml", tls), agents)
    )
    own = _secrets_of(doc["services"])
    for a in agents:
        m = f"agent-{a}"
        assert own[m] == ({f"{m}.json5", f"{m}.pem", f"{m}.key", "ca.pem"} if tls else {f"{m}.json5"})
        assert doc["services"][m]["command"][doc["services"][m]["command"].index("--id") + 1] == a
    assert own["router"] == ({"router.json5", "router.pem", "router.key", "ca.pem"} if tls else
                             {"router.json5", "users.txt"})  # fmt: skip
    assert set(doc["secrets"]) == set().union(*own.values())
    assert all(s["file"].startswith("./creds/") for s in doc["secrets"].values())


def test_a_topology_file_is_mounted_into_the_coordinator(tmp_path: Path) -> None:
    """A topology given as a file is mounted read-only and named by its path in the container."""
    (tmp_path / "nets").mkdir()
    net = tmp_path / "nets" / "net.yaml"
    text = compose_text(_args(str(net), tmp_path / "s", tmp_path / "c.yml"), ["a", "b"])
    coordinator = yaml.safe_load(text)["services"]["coordinator"]
    assert coordinator["command"][2] == "/topologies/net.yaml"
    assert "./nets/net.yaml:/topologies/net.yaml:ro" in coordinator["volumes"]


def test_a_thousand_agent_compose_file_is_bounded() -> None:
    """n = 1000: one line per agent plus its secrets."""
    agents = [str(i) for i in range(1, 1001)]
    text = compose_text(_args("random-1000", ROOT / "s", ROOT / "c.yml"), agents)
    assert len(text.splitlines()) < 4 * 1000 + 80
    assert len(yaml.safe_load(text)["services"]) == 1003


@pytest.mark.parametrize(
    ("agents", "mount", "needle"),
    [
        (["a:b"], None, "cannot name a compose service"),
        (["1"], Path("/etc"), "find their secrets in /run/secrets"),
    ],
)
def test_bad_compose_input_is_one_usage_error(
    agents: list[str], mount: Path | None, needle: str, tmp_path: Path
) -> None:
    """An agent id that cannot name a service, or a --mount other than /run/secrets, is refused."""
    with pytest.raises(UsageError, match=needle):
        compose_text(_args("random-2", tmp_path / "s", tmp_path / "c.yml", mount=mount), agents)
