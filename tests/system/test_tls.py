"""TLS endpoints with certificates given by path: a put crosses; a client without the CA cannot open."""

import shutil
import subprocess

import pytest
import zenoh

from transport.settings import tls
from transport.config import free_port, make_config
from tests.lib.runs import wait_for

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed")


def _certs(d):
    def run(*args):
        subprocess.run(["openssl", *args], cwd=d, check=True, capture_output=True, timeout=60)

    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem",
        "-days", "2", "-subj", "/CN=etcnet-test-ca")
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "srv.key", "-out", "srv.csr",
        "-subj", "/CN=localhost")
    (d / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    run("x509", "-req", "-in", "srv.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
        "-out", "srv.pem", "-days", "2", "-extfile", "ext.cnf")
    return str(d / "ca.pem"), str(d / "srv.pem"), str(d / "srv.key")


def test_tls_endpoint_carries_a_put_and_refuses_an_unknown_ca(tmp_path):
    ca, cert, key = _certs(tmp_path)
    endpoint = f"tls/localhost:{free_port()}"
    router = make_config("router", [], [endpoint], None, [], tls(ca, cert, key))
    client = make_config("client", [endpoint], [], None, [], tls(ca, None, None))
    stranger = make_config("client", [endpoint], [], None, [])
    stranger.insert_json5("connect/timeout_ms", "2000")
    with zenoh.open(router) as rs:
        sub = rs.declare_subscriber("etcnet/tls/test")
        with zenoh.open(client) as cs:
            assert all(str(link.src).startswith("tls/") for link in cs.info.links())
            pub = cs.declare_publisher("etcnet/tls/test")
            wait_for(lambda: pub.matching_status.matching, 5, "the router's subscriber")
            pub.put(b"over tls")
            pub.undeclare()
        sample = wait_for(sub.try_recv, 5, "the put over TLS")
        assert sample.payload.to_bytes() == b"over tls"
        with pytest.raises(zenoh.ZError):
            zenoh.open(stranger).close()
        sub.undeclare()
