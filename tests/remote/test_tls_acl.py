"""The deployment recipe of the README, run: Zenoh TLS with client certificates (mTLS) and access control. An
operator's certificate may command; a viewer's may watch but not take the lease; no certificate, no connection.
Certificates are made here with openssl (the test skips without it)."""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from armctl.errors import RemoteError, ServerLost
from armctl.remote.client import ArmClient
from armctl.remote.server import ArmServer, ServeOptions, prepare
from armctl.twin.backend import MujocoBackend
from tests.helpers import load
from tests.remote.helpers import free_port

ARM = load("wx250s")

SERVER_CONFIG = """{
  mode: "peer",
  listen: { endpoints: ["tls/127.0.0.1:PORT"] },
  scouting: { multicast: { enabled: false } },
  transport: { link: { tls: {
    root_ca_certificate: "DIR/ca.pem",
    listen_private_key: "DIR/server.key",
    listen_certificate: "DIR/server.pem",
    enable_mtls: true,
  } } },
  access_control: {
    enabled: true,
    default_permission: "deny",
    rules: [
      { id: "watch", permission: "allow",
        messages: ["put", "declare_subscriber", "query", "declare_queryable", "reply",
                   "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"],
        key_exprs: ["0/joint_states/**", "0/tool_pose/**", "armctl/served/*", "armctl/*/status", "@ros2_lv/**"] },
      { id: "command", permission: "allow",
        messages: ["put", "query", "declare_queryable", "declare_subscriber", "reply"],
        key_exprs: ["armctl/*/**"] },
    ],
    subjects: [ { id: "operators", cert_common_names: ["operator"] }, { id: "everyone" } ],
    policies: [
      { rules: ["watch", "command"], subjects: ["operators"] },
      { rules: ["watch"], subjects: ["everyone"] },
    ],
  },
}"""

CLIENT_CONFIG = """{
  mode: "peer",
  connect: { endpoints: ["tls/127.0.0.1:PORT"] },
  scouting: { multicast: { enabled: false } },
  transport: { link: { tls: {
    root_ca_certificate: "DIR/ca.pem",
    connect_private_key: "DIR/NAME.key",
    connect_certificate: "DIR/NAME.pem",
    enable_mtls: true,
  } } },
}"""


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if shutil.which("openssl") is None:
        pytest.skip("openssl is needed to make the test certificates")
    d = tmp_path_factory.mktemp("pki")
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-days", "2", "-nodes", "-keyout", "ca.key", "-out", "ca.pem",
             "-subj", "/CN=armctl-test-ca", cwd=d)  # fmt: skip
    (d / "san.ext").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    for name in ("server", "operator", "viewer"):
        _openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.csr",
                 "-subj", f"/CN={name}", cwd=d)  # fmt: skip
        _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
                 "-out", f"{name}.pem", "-days", "2", "-extfile", "san.ext", cwd=d)  # fmt: skip
    return d


@pytest.fixture(scope="module")
def secured(pki: Path) -> Iterator[tuple[Path, int]]:
    port = free_port()
    config = pki / "server.json5"
    config.write_text(SERVER_CONFIG.replace("PORT", str(port)).replace("DIR", str(pki)))
    for name in ("operator", "viewer"):
        (pki / f"{name}.json5").write_text(
            CLIENT_CONFIG.replace("PORT", str(port)).replace("DIR", str(pki)).replace("NAME", name)
        )
    prepare(ARM)
    with MujocoBackend(ARM, realtime=True) as backend:
        with ArmServer(ARM, backend, ServeOptions(listen=(), zenoh_config=str(config)), log=lambda _: None):
            yield pki, port


def test_an_operator_certificate_commands(secured: tuple[Path, int]) -> None:
    pki, _ = secured
    with ArmClient((), config_file=str(pki / "operator.json5"), client_name="operator") as operator:
        operator.acquire()
        assert operator.jog(relative=[0.0, 0.0, 0.02])["pos_err_m"] <= 1e-3
        operator.release()


def test_a_viewer_certificate_watches_but_cannot_command(secured: tuple[Path, int]) -> None:
    pki, _ = secured
    with ArmClient((), config_file=str(pki / "viewer.json5"), client_name="viewer", timeout=2.0) as viewer:
        assert viewer.state().q.shape == (ARM.n,)
        assert viewer.status()["arm"] == "wx250s"
        with pytest.raises(ServerLost, match="access control"):
            viewer.acquire()


def test_no_certificate_no_connection(secured: tuple[Path, int]) -> None:
    _, port = secured
    with pytest.raises(RemoteError) as refused:
        ArmClient(f"tls/127.0.0.1:{port}", timeout=2.0).connect()
    assert refused.value.kind == "not_found"
