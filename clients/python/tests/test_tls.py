"""TLS and credentials against a real braccio-gateway whose TCP port speaks TLS (listen.tls),
with certificates this file makes with the openssl command line; InjectFault on a default
gateway, which refuses it."""

import asyncio
import hashlib
import os
import subprocess

import pytest
import yaml

import braccio
from braccio import jobs
from braccio.v1 import api_pb2

TOKEN = "operator-secret-py"


@pytest.fixture
def certs(tmp_path):
    """ca.pem; server.pem/key signed by it for localhost and 127.0.0.1; other.pem, another CA."""
    ec = "-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes"
    script = f"""
        openssl req -x509 {ec} -keyout ca.key -out ca.pem -days 2 -subj /CN=py-test-ca
        openssl req -x509 {ec} -keyout other.key -out other.pem -days 2 -subj /CN=another-ca
        openssl req {ec} -keyout server.key -out server.csr -subj /CN=localhost
        printf 'subjectAltName=DNS:localhost,IP:127.0.0.1\\n' > san.ext
        openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial \
            -out server.pem -days 2 -extfile san.ext
    """
    subprocess.run(["sh", "-ec", script], cwd=tmp_path, check=True, capture_output=True)
    return tmp_path


@pytest.fixture
def tls_gateway(request, certs, tmp_path):
    config = tmp_path / "tls.yaml"
    config.write_text(yaml.safe_dump({
        "log": {"level": "warn"},
        "backend": {"kind": "twin"},
        "listen": {"tls": {"cert": str(certs / "server.pem"), "key": str(certs / "server.key")}},
        "auth": {"tokens": [{"name": "bob", "role": "operator",
                             "sha256": hashlib.sha256(TOKEN.encode()).hexdigest()}]},
    }))
    gateway = braccio.GatewayProcess(
        executable=request.config.getoption("braccio_gateway"),
        config=config,
        log=tmp_path / "braccio-gateway.log",
    )
    try:
        yield gateway
    finally:
        assert gateway.stop() == 0


@pytest.fixture(autouse=True)
def no_credentials_in_env(monkeypatch):
    for name in ("BRACCIO_TOKEN", "BRACCIO_TOKEN_FILE", "BRACCIO_CA_FILE", "BRACCIO_TLS"):
        monkeypatch.delenv(name, raising=False)


def test_tls_with_a_ca_file_runs_a_job(tls_gateway, certs):
    with braccio.Client(tls_gateway.host, tls_gateway.port, ca_file=certs / "ca.pem",
                        token=TOKEN) as arm:
        assert arm.welcome.role == api_pb2.ROLE_OPERATOR
        assert arm.welcome.identity == "bob"
        # Requests from several threads share the one TLS connection with its reader.
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(4) as pool:
            pongs = list(pool.map(lambda i: arm.ping(bytes([i])).payload, range(40)))
        assert pongs == [bytes([i]) for i in range(40)]
        job = arm.run(jobs.gripper(60), timeout=30)
        assert job.state == api_pb2.JOB_STATE_SUCCEEDED
        assert job.submitted_by == "bob"
        frames = arm.telemetry(rate_hz=50)
        assert next(frames).seq < next(frames).seq


def test_a_gateway_signed_by_another_ca_is_refused(tls_gateway, certs):
    with pytest.raises(braccio.Disconnected) as refused:
        braccio.Client(tls_gateway.host, tls_gateway.port, ca_file=certs / "other.pem",
                       token=TOKEN)
    text = str(refused.value)
    assert f"{tls_gateway.host}:{tls_gateway.port}" in text
    assert "unable to get local issuer certificate" in text
    assert "BRACCIO_CA_FILE" in text
    # Without a CA file the system's store is used, which does not know the test's CA.
    with pytest.raises(braccio.Disconnected, match="the system's default CA store"):
        braccio.Client(tls_gateway.host, tls_gateway.port, tls=True, token=TOKEN)


def test_token_and_ca_from_the_environment(tls_gateway, certs, monkeypatch):
    monkeypatch.setenv("BRACCIO_CA_FILE", str(certs / "ca.pem"))
    monkeypatch.setenv("BRACCIO_TOKEN", TOKEN)
    with braccio.Client(tls_gateway.host, tls_gateway.port) as arm:
        assert arm.welcome.role == api_pb2.ROLE_OPERATOR

    async def main():
        async with await braccio.AsyncClient.connect(tls_gateway.host, tls_gateway.port) as arm:
            assert arm.welcome.identity == "bob"
            assert (await arm.ping(b"async tls")).payload == b"async tls"

    asyncio.run(main())
    # An argument wins over the environment: a wrong token given is refused.
    with pytest.raises(braccio.GatewayError) as wrong:
        braccio.Client(tls_gateway.host, tls_gateway.port, token="not-it")
    assert wrong.value.code == api_pb2.UNAUTHENTICATED


def test_token_from_a_file_only_when_it_is_private(tls_gateway, certs, tmp_path, monkeypatch):
    token_file = tmp_path / "token"
    token_file.write_text(TOKEN + "\nignored\n")
    os.chmod(token_file, 0o644)
    monkeypatch.setenv("BRACCIO_TOKEN_FILE", str(token_file))
    monkeypatch.setenv("BRACCIO_CA_FILE", str(certs / "ca.pem"))
    with pytest.raises(braccio.Disconnected, match=f"mode 0644.*chmod 600 {token_file}"):
        braccio.Client(tls_gateway.host, tls_gateway.port)
    os.chmod(token_file, 0o600)
    with braccio.Client(tls_gateway.host, tls_gateway.port) as arm:
        assert arm.welcome.role == api_pb2.ROLE_OPERATOR
    monkeypatch.setenv("BRACCIO_TOKEN", TOKEN)
    with pytest.raises(braccio.Disconnected, match="both set"):
        braccio.Client(tls_gateway.host, tls_gateway.port)


def test_bad_tls_settings_are_refused_saying_what_is_allowed(monkeypatch):
    monkeypatch.setenv("BRACCIO_TLS", "yes")
    with pytest.raises(braccio.Disconnected, match="expected 1"):
        braccio.Client("127.0.0.1", 9)


def test_inject_fault_is_refused_by_a_default_gateway(braccio_client):
    with pytest.raises(braccio.GatewayError) as refused:
        braccio_client.inject_fault("stall", channel="M2")
    assert refused.value.code == api_pb2.FAULT_INJECTION_DISABLED
    with pytest.raises(ValueError, match="expected one of silence, noise"):
        braccio_client.inject_fault("melt")
    assert braccio_client.ping(b"still").payload == b"still"
