"""The pytest plugin (entry point pytest11 "braccio"): test your program against the twin.

    def test_my_pick(braccio_client):
        job = braccio_client.run(braccio.jobs.pick_place((-130, -130, 20), (-130, 130, 20), "ball"))
        assert job.state == braccio.api_pb2.JOB_STATE_SUCCEEDED

Fixtures: `braccio_gateway`, a braccio-gateway process started for the test (on the twin, at
full speed, on a free port; its log is braccio-gateway.log in the test's tmp_path) and stopped
after it, and `braccio_client`, a braccio.Client connected to it. The plugin builds nothing.

Options, each also an ini key (braccio_gateway, ...) and an environment variable:
  --braccio-gateway PATH   the executable (BRACCIO_GATEWAY; else braccio-gateway on PATH)
  --braccio-config PATH    a gateway config (BRACCIO_CONFIG; else the twin with the gateway's
                           built-in arm and scene)
  --braccio-scene PATH     the twin's scene (BRACCIO_SCENE; else the config's)
  --braccio-pacing P       max (default), realtime, or a factor (BRACCIO_PACING)
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional

import pytest

from .client import Client
from .gateway import GatewayProcess

_OPTIONS = {
    # name: (environment variable, help)
    "gateway": ("BRACCIO_GATEWAY", "the braccio-gateway executable (else braccio-gateway on PATH)"),
    "config": ("BRACCIO_CONFIG", "the gateway's config (else the twin with its built-in assets)"),
    "scene": ("BRACCIO_SCENE", "the twin's scene file (else the config's)"),
    "pacing": (
        "BRACCIO_PACING",
        "the twin's pacing while a job runs: max (default), realtime, or a factor",
    ),
}
_PATH_OPTIONS = ("gateway", "config", "scene")


def pytest_addoption(parser):
    group = parser.getgroup("braccio", "a braccio-gateway on the twin for each test")
    for name, (env, text) in _OPTIONS.items():
        group.addoption(f"--braccio-{name}", dest=f"braccio_{name}", default=None,
                        help=f"{text}; also ${env} or the ini key braccio_{name}")
        parser.addini(f"braccio_{name}", text)


def _setting(config, name: str) -> Optional[str]:
    """The command line's value, else the environment's, else the ini file's (ini paths are
    taken relative to the ini file)."""
    value = config.getoption(f"braccio_{name}")
    if value:
        return value
    value = os.environ.get(_OPTIONS[name][0])
    if value:
        return value
    value = config.getini(f"braccio_{name}")
    if value and name in _PATH_OPTIONS and config.inipath is not None:
        return str((Path(config.inipath).parent / value).resolve())
    return value or None


def _pacing(text: Optional[str]):
    if text is None or text in ("max", "realtime"):
        return text or "max"
    try:
        return float(text)
    except ValueError:
        raise pytest.UsageError(
            f"--braccio-pacing {text!r}: give max, realtime, or a factor such as 2.0"
        ) from None


def pytest_configure(config):
    _pacing(_setting(config, "pacing"))  # a bad value stops the run before any test


@pytest.fixture
def braccio_gateway(request, tmp_path):
    """A braccio-gateway on the twin (full speed unless --braccio-pacing says otherwise), on a
    free port; stopped with SIGTERM after the test, which fails if it does not exit cleanly."""
    config = request.config
    gateway = GatewayProcess(
        executable=_setting(config, "gateway"),
        config=_setting(config, "config"),
        scene=_setting(config, "scene"),
        pacing=_pacing(_setting(config, "pacing")),
        log=tmp_path / "braccio-gateway.log",
    )
    try:
        yield gateway
    finally:
        status = gateway.stop()
    assert status == 0, (
        f"braccio-gateway exited with status {status} when stopped "
        f"(its log: {tmp_path / 'braccio-gateway.log'})"
    )


@pytest.fixture
def braccio_client(braccio_gateway):
    """A braccio.Client connected to this test's gateway (Hello done), closed after the test."""
    client = Client(braccio_gateway.host, braccio_gateway.port, name="pytest")
    try:
        yield client
    finally:
        client.close()
