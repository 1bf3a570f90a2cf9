"""A run's certificate authority and one certificate per member, for mutual TLS (``--tls``).

Generated with the maintained ``cryptography`` library: a run CA (EC P-256, self-signed) and,
per member, a key and a certificate whose common name is the member (``coordinator``,
``recorder``, ``agent-<id>``, and ``router`` for the router's listening side, with the host
names and addresses the members will connect to as subject alternative names; or, for linked
routers, ``router-<n>`` for each, on both sides of its links). The router's
access control then names members by their certificates' common names; no password is used.
Files: ``ca.pem``, ``<member>.pem``, ``<member>.key``, returned as bytes for
:mod:`etswarm.security.write` to write (mode 0600, never through a link).
"""

from __future__ import annotations

import datetime
import ipaddress
from collections.abc import Mapping, Sequence

VALID_DAYS = 30


def certificates(
    members: Sequence[str], router_hosts: Sequence[str], linked: Mapping[str, Sequence[str]] | None = None
) -> dict[str, bytes]:
    """``ca.pem`` and a key and certificate per member and for the router, by file name; with
    ``linked`` (router name -> its hosts, :mod:`etswarm.security.chain`) one for each of those routers
    instead, naming its own hosts only."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.UTC)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "etswarm run CA")])

    def issued(subject: str, public_key: ec.EllipticCurvePublicKey) -> x509.CertificateBuilder:
        """A certificate of the run CA for ``subject``, valid from a few minutes ago (clock skew)."""
        return (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject)]))
            .issuer_name(ca_name)
            .public_key(public_key)
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
        )

    ca = (
        issued("etswarm run CA", ca_key.public_key())
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                key_cert_sign=True,
                crl_sign=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .sign(ca_key, hashes.SHA256())
    )
    files = {"ca.pem": ca.public_bytes(serialization.Encoding.PEM)}
    routers = dict(linked) if linked is not None else {"router": router_hosts}
    for member in [*members, *routers]:
        key = ec.generate_private_key(ec.SECP256R1())
        names: list[x509.GeneralName] = [x509.DNSName(member)]
        if member in routers:
            for host in routers[member]:
                try:
                    names.append(x509.IPAddress(ipaddress.ip_address(host)))
                except ValueError:
                    names.append(x509.DNSName(host))
        cert = (
            issued(member, key.public_key())
            .add_extension(x509.SubjectAlternativeName(names), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(
                x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                critical=False,
            )
            .sign(ca_key, hashes.SHA256())
        )
        files[f"{member}.key"] = key.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
        )
        files[f"{member}.pem"] = cert.public_bytes(serialization.Encoding.PEM)
    return files
