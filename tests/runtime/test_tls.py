"""zenoh's TLS under the team's signatures: what docs/live.md tells users to turn on.

Certificates are made for the test with the `openssl` command (skipped where there is none):
a CA, and one certificate for `localhost` signed by it. A process with the team's CA reaches
the team over `tls/` links and its signed messages are delivered; a process that trusts another
CA cannot even open a link, key or no key.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from bnmrta.mission.team import free_loopback_port
from bnmrta.runtime.base import Message, Performative
from bnmrta.runtime.live import LiveRuntime, TransportConfig
from tests.conftest import WALL_CLOCK

KEY = b"tls-test-team-key-0123456789abcdef"
pytestmark = [
    pytest.mark.timeout(60),
    WALL_CLOCK,
    pytest.mark.skipif(shutil.which("openssl") is None, reason="no openssl command"),
]


def openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("tls")
    for ca in ("ca", "other"):
        openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{ca}.key",
                "-out", f"{ca}.pem", "-days", "2", "-subj", f"/CN=bnmrta test {ca}", cwd=d)
    openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "node.key", "-out", "node.csr",
            "-subj", "/CN=localhost", cwd=d)
    (d / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n"
                               "basicConstraints=CA:FALSE\n"
                               "extendedKeyUsage=serverAuth,clientAuth\n")
    openssl("x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
            "-CAcreateserial", "-out", "node.pem", "-days", "2", "-extfile", "ext.cnf", cwd=d)
    return d


def config(d: Path, name: str, *, listen: str | None = None, connect: str | None = None,
           ca: str = "ca.pem") -> Path:
    """A zenoh JSON5 file as a user would write it (docs/live.md): TLS links only."""
    doc = {"mode": "peer",
           "listen": {"endpoints": [listen] if listen else []},
           "connect": {"endpoints": [connect] if connect else []},
           "scouting": {"multicast": {"enabled": False}},
           "transport": {"link": {"tls": {"root_ca_certificate": str(d / ca),
                                          "listen_private_key": str(d / "node.key"),
                                          "listen_certificate": str(d / "node.pem")}}}}
    path = d / f"{name}.json5"
    path.write_text(json.dumps(doc))
    return path


def exchange(d: Path, ca_of_b: str) -> tuple[list[dict[str, object]], int]:
    """A listens on TLS, B connects trusting `ca_of_b`; A publishes; what B got, B's peers."""
    ep = f"tls/localhost:{free_loopback_port()}"
    a = LiveRuntime("tls", "A", KEY, epoch=0.0,
                    transport=TransportConfig(zenoh_config=config(d, "a", listen=ep)))
    b = LiveRuntime("tls", "B", KEY, epoch=0.0,
                    transport=TransportConfig(zenoh_config=config(d, "b", connect=ep,
                                                                  ca=ca_of_b)))
    got: list[dict[str, object]] = []
    b.subscribe("B/inbox", "t", lambda m: got.append(dict(m.content)))
    try:
        a.start()
        b.start()
        deadline = time.monotonic() + 5.0
        while ca_of_b == "ca.pem" and "A" not in b.alive_nodes() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.3)
        a.publish(Message(Performative.INFORM, "A/x", "t", {"n": 1}))
        time.sleep(0.5)
        return got, b.peers()
    finally:
        a.close(timeout=3.0)
        b.close(timeout=3.0)


def test_signed_messages_cross_a_tls_link(certs: Path) -> None:
    got, peers = exchange(certs, "ca.pem")
    assert got == [{"n": 1}]
    assert peers == 1


def test_a_process_trusting_another_ca_gets_no_link(certs: Path) -> None:
    got, peers = exchange(certs, "other.pem")
    assert got == []
    assert peers == 0
