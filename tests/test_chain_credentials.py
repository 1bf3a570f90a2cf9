"""Linked routers' credentials (etswarm.security.chain, `etswarm credentials --tls --routers K`), without
processes: each router's certificate and access control, the folder check, and bad input.
tests/test_netns_secure.py runs them as a chain of routers and attacks it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from cryptography import x509

from etswarm.cli.main import main
from etswarm.coordinator.launch import neighbour_ids
from etswarm.security.chain import add_routers, linked_files, run_router_file
from etswarm.security.credentials import access_control, check_folder
from etswarm.security.errors import CredentialsError
from etswarm.topology.load import load_topology
from tests.helpers import main_error

pytestmark = pytest.mark.pure

NEIGHBOURS = neighbour_ids(load_topology("paper-g1"))


def _made(out: Path, *more: str, run_id: str = "c") -> Path:
    assert main(["credentials", "paper-g1", "--run-id", run_id, "--tls", "--out", str(out), *more]) == 0
    return out


def _doc(path: Path) -> Any:
    return json.loads(path.read_text())


def _certificate(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def test_each_linked_router_has_its_own_certificate_and_the_members_rules_plus_the_routers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--routers 3: router-1..3 each with a certificate of the run CA (common name router-<n>, its
    own hosts only), presented on both sides of its links; every router's access control is the
    single router's, member for member, plus one subject naming the three routers."""
    out = _made(tmp_path / "c", "--routers", "3", "--router-host", "1=10.0.0.1", "--router-host",
                "2=r2.example", "--router-host", "2=10.0.0.2")  # fmt: skip
    assert "router-1.json5 ... router-3.json5" in capsys.readouterr().out
    assert not (out / "router.json5").exists() and not (out / "router.pem").exists()
    ca = _certificate(out / "ca.pem")
    sans = {}
    for n in (1, 2, 3):
        cert = _certificate(out / f"router-{n}.pem")
        assert cert.subject.rfc4514_string() == f"CN=router-{n}" and cert.issuer == ca.subject
        cert.verify_directly_issued_by(ca)
        sans[n] = [str(v) for v in cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value]
        doc = _doc(out / f"router-{n}.json5")
        tls, here = doc["transport"]["link"]["tls"], out.resolve()
        assert tls["listen_certificate"] == tls["connect_certificate"] == str(here / f"router-{n}.pem")
        assert tls["listen_private_key"] == tls["connect_private_key"] == str(here / f"router-{n}.key")
        assert tls["enable_mtls"] is True and tls["root_ca_certificate"] == str(here / "ca.pem")
        single = access_control("c", NEIGHBOURS, "cert_common_names")
        assert doc["access_control"] == add_routers(single, "c", ["router-1", "router-2", "router-3"])
        routers = [s for s in doc["access_control"]["subjects"] if s["id"] == "routers"]
        assert routers == [{"id": "routers", "cert_common_names": ["router-1", "router-2", "router-3"]}]
        rule = next(r for r in doc["access_control"]["rules"] if r["id"] == "routers-pass")
        assert rule["key_exprs"] == ["etswarm/c/**"] and rule["flows"] == ["ingress", "egress"]
    assert sans[1] == ["<DNSName(value='router-1')>", "<IPAddress(value=10.0.0.1)>"]
    assert sans[2] == ["<DNSName(value='router-2')>", "<DNSName(value='r2.example')>",
                       "<IPAddress(value=10.0.0.2)>"]  # fmt: skip
    assert sans[3] == ["<DNSName(value='router-3')>", "<IPAddress(value=127.0.0.1)>",
                       "<DNSName(value='localhost')>"]  # fmt: skip
    # the members' files are those of a single router's run
    single = _made(tmp_path / "one")
    for m in ("coordinator", "recorder", "agent-3"):
        assert _doc(out / f"{m}.json5") == json.loads(
            (single / f"{m}.json5").read_text().replace(str(single.resolve()), str(out.resolve()))
        )
    assert check_folder(out, "c", NEIGHBOURS) == []
    assert run_router_file(out) == out / "router-1.json5"  # `etswarm run` embeds router 1
    assert run_router_file(single) == single / "router.json5"


def test_a_chain_folder_is_checked_router_by_router(tmp_path: Path) -> None:
    """A router file missing in the middle, one of another chain beside them, or another
    topology's: refused, naming it."""
    out = _made(tmp_path / "c", "--routers", "3")
    four = _made(tmp_path / "four", "--routers", "4")
    (out / "router-2.json5").rename(tmp_path / "router-2.json5")
    with pytest.raises(CredentialsError, match=r"router-2\.json5 is missing"):
        check_folder(out, "c", NEIGHBOURS)
    shutil.copy(four / "router-2.json5", out / "router-2.json5")
    with pytest.raises(CredentialsError, match=r"router-2\.json5 was made for other routers than the 3"):
        check_folder(out, "c", NEIGHBOURS)
    (tmp_path / "router-2.json5").rename(out / "router-2.json5")
    with pytest.raises(CredentialsError, match="made for another topology"):
        check_folder(out, "c", neighbour_ids(load_topology("random-5")))
    with pytest.raises(CredentialsError, match="made for another run id than 'd'"):
        check_folder(out, "d", NEIGHBOURS)
    shutil.copy(_made(tmp_path / "one") / "router.json5", out / "router.json5")
    with pytest.raises(CredentialsError, match=r"holds both router\.json5 and router-1\.json5"):
        linked_files(out)


@pytest.mark.parametrize(
    ("more", "needle"),
    [
        (["--routers", "3"], "--routers 3: linked routers need --tls"),
        (["--tls", "--routers", "1"], "argument --routers: must be an integer from 2 to 100, got '1'"),
        (["--tls", "--routers", "101"], "must be an integer from 2 to 100, got '101'"),
        (["--tls", "--routers", "x"], "got 'x'"),
        (["--tls", "--routers", "3", "--router-host", "10.0.0.1"], "say which router it names: N=HOST"),
        (["--tls", "--routers", "3", "--router-host", "4=h"], "'4=h': no router '4' of --routers 3"),
        (["--tls", "--routers", "3", "--router-host", "0=h"], "no router '0'"),
        (["--tls", "--routers", "3", "--router-host", "2=*"], "--router-host '*': not a host name"),
        (["--tls", "--routers", "3", "--compose", "{tmp}/c.yml"], "--compose: a compose file has one router"),
    ],
)
def test_bad_chain_options_are_one_line_and_exit_2(
    more: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["credentials", "paper-g1", "--run-id", "c", "--out", str(tmp_path / "c")]
    main_error(capsys, [*argv, *(a.replace("{tmp}", str(tmp_path)) for a in more)], needle)
    assert not (tmp_path / "c").exists() and not (tmp_path / "c.yml").exists()


def test_a_router_links_only_with_a_linked_routers_file_over_tls(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`etswarm router --connect` with a user and password router's file, a single TLS router's
    file, or to a tcp/ endpoint: one line, exit 2, before anything listens."""
    assert main(["credentials", "paper-g1", "--run-id", "c", "--out", str(tmp_path / "pw")]) == 0
    single = _made(tmp_path / "one")
    chain = _made(tmp_path / "c", "--routers", "2")
    capsys.readouterr()
    router = ["router", "--listen", "tls/127.0.0.1:9", "--connect"]
    main_error(capsys, [*router, "tls/127.0.0.1:8", "--credentials", str(tmp_path / "pw" / "router.json5")],
               "is a user and password router's; linked routers need TLS")  # fmt: skip
    main_error(capsys, [*router, "tls/127.0.0.1:8", "--credentials", str(single / "router.json5")],
               "a single router's file, with no certificate to link with")  # fmt: skip
    main_error(capsys, [*router, "tcp/127.0.0.1:8", "--credentials", str(chain / "router-2.json5")],
               "--connect tcp/127.0.0.1:8: a TLS router links on tls/ endpoints only")  # fmt: skip
    (chain / "router-2.key").unlink()
    main_error(capsys, [*router, "tls/127.0.0.1:8", "--credentials", str(chain / "router-2.json5")],
               "router-2.key cannot be read")  # fmt: skip
