"""The pytest plugin (entry point pytest11 "braccio"): test your program against the twin, then
run the same tests on the emulator, the firmware in the loop and the real arm.

    def test_my_pick(braccio_client):
        job = braccio_client.run(braccio.jobs.pick_place((-130, -130, 20), (-130, 130, 20), "ball"))
        assert job.state == braccio.api_pb2.JOB_STATE_SUCCEEDED

    pytest --braccio-backends twin,mega-sim,mega-physics     # each test once per backend

Fixtures: `braccio_gateway`, a braccio-gateway process started for the test (on a free port,
no web port, a journal of its own if the config keeps one; its log is braccio-gateway.log in
the test's tmp_path) and stopped after it; `braccio_client`, a braccio.Client connected to it;
`braccio_backend`, which backend this run of the test is on (.name, .facts: what
braccio-gateway --describe says of it). The plugin builds nothing.

Markers:
  @pytest.mark.braccio_needs("object_poses", "grasp_state")   skipped, saying why, where the
      backend's Welcome.capabilities lacks one (the names are Capabilities' fields)
  @pytest.mark.braccio_web                                      the gateway serves its web port
      too (braccio_gateway.web_port)

A real arm's config is refused before any test starts unless --braccio-allow-hardware is given.

Options, each also an ini key (braccio_gateway, ...) and an environment variable:
  --braccio-gateway PATH   the executable (BRACCIO_GATEWAY; else braccio-gateway on PATH)
  --braccio-config C       one config: a shipped one's name (twin, mega-sim, mega-physics,
                           mega) or a path (BRACCIO_CONFIG; else twin)
  --braccio-backends A,B   several, each test run on each (BRACCIO_BACKENDS)
  --braccio-scene PATH     the cell's scene (BRACCIO_SCENE; else the config's)
  --braccio-pacing P       the twin's: max (default), realtime, or a factor (BRACCIO_PACING);
                           given explicitly, refused for a backend that has none
  --braccio-allow-hardware run on a config that drives a real arm (BRACCIO_ALLOW_HARDWARE=1)
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional

import pytest

from .client import Client
from .gateway import AUTO_PACING, GatewayProcess, GatewayStartError, describe, find_gateway
from .v1 import api_pb2

_OPTIONS = {
    # name: (environment variable, help)
    "gateway": ("BRACCIO_GATEWAY", "the braccio-gateway executable (else braccio-gateway on PATH)"),
    "config": ("BRACCIO_CONFIG", "the gateway's config: a shipped one's name or a path (twin)"),
    "backends": ("BRACCIO_BACKENDS", "configs to run each test on, comma-separated "
                                     "(twin,mega-sim,mega-physics)"),
    "scene": ("BRACCIO_SCENE", "the cell's scene file (else the config's)"),
    "pacing": (
        "BRACCIO_PACING",
        "the twin's pacing while a job runs: max (default), realtime, or a factor",
    ),
}
_PATH_OPTIONS = ("gateway", "config", "scene")
_CAPABILITIES = [
    f.name for f in api_pb2.Capabilities.DESCRIPTOR.fields if f.type == f.TYPE_BOOL
]


@dataclass(frozen=True)
class Backend:
    """One backend a test runs on: `name` as given, and as the gateway's --config takes it (a
    shipped config's name, twin, mega-sim, or a path), `facts` what braccio-gateway --describe
    said of it."""

    name: str
    facts: dict

    @property
    def id(self) -> str:
        return Path(self.name).stem if "/" in self.name else self.name


def pytest_addoption(parser):
    group = parser.getgroup("braccio", "a braccio-gateway for each test")
    for name, (env, text) in _OPTIONS.items():
        group.addoption(f"--braccio-{name}", dest=f"braccio_{name}", default=None,
                        help=f"{text}; also ${env} or the ini key braccio_{name}")
        parser.addini(f"braccio_{name}", text)
    group.addoption("--braccio-allow-hardware", dest="braccio_allow_hardware",
                    action="store_true", default=False,
                    help="run on a config that drives a real arm (else refused before any test "
                         "starts); also $BRACCIO_ALLOW_HARDWARE=1")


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
        candidate = (Path(config.inipath).parent / value).resolve()
        # A shipped config's name stays a name unless a file of that name is there.
        if name != "config" or candidate.exists():
            return str(candidate)
    return value or None


def _pacing(text: Optional[str]):
    if text is None:
        return AUTO_PACING
    if text in ("max", "realtime"):
        return text
    try:
        return float(text)
    except ValueError:
        raise pytest.UsageError(
            f"--braccio-pacing {text!r}: give max, realtime, or a factor such as 2.0"
        ) from None


def _allow_hardware(config) -> bool:
    return config.getoption("braccio_allow_hardware") or os.environ.get(
        "BRACCIO_ALLOW_HARDWARE") == "1"


def _backend_names(config) -> Optional[List[str]]:
    """The backends to parametrize over (--braccio-backends), or None: one, unparametrized."""
    several = _setting(config, "backends")
    if several and config.getoption("braccio_config"):
        raise pytest.UsageError("give --braccio-config or --braccio-backends, not both")
    if several:
        names = [n.strip() for n in several.split(",") if n.strip()]
        if not names:
            raise pytest.UsageError(f"--braccio-backends {several!r}: name at least one config")
        return names
    return None


def _describe_all(config, names: List[str]) -> List[Backend]:
    """Each backend asked of the gateway once, before any test starts: a bad name, a pacing
    for a backend without one or a real arm not allowed stops the run here."""
    exe = _setting(config, "gateway")
    pacing_given = _setting(config, "pacing") is not None
    backends = []
    for name in names:
        try:
            facts = describe(exe, name)
        except GatewayStartError as e:
            raise pytest.UsageError(f"braccio backend {name!r}: {e}") from None
        if facts["real_arm"] and not _allow_hardware(config):
            raise pytest.UsageError(
                f"braccio backend {name!r} ({facts['config']}) drives a real arm: a test suite "
                "must never move it by accident. Give --braccio-allow-hardware to run on it"
            )
        if pacing_given and facts["backend"] != "twin":
            raise pytest.UsageError(
                f"--braccio-pacing is the twin's, but braccio backend {name!r} is the Mega, "
                "which runs on the wall clock: leave it out, or run the twin alone"
            )
        backends.append(Backend(name, facts))
    return backends


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "braccio_needs(*capabilities): skip where the backend's Welcome.capabilities "
                   f"lacks one ({', '.join(_CAPABILITIES)})")
    config.addinivalue_line("markers", "braccio_web: the test's gateway serves its web port")
    # A bad pacing, an unknown config, a pacing for a backend without one or a real arm not
    # allowed stops the run here, before any test starts.
    _pacing(_setting(config, "pacing"))
    _backends(config)


def _backends(config) -> List[Backend]:
    """Described once per run (pytest_configure); none if the gateway is not found, and each
    test then errors saying where it looked."""
    cached = getattr(config, "_braccio_backends", None)
    if cached is None:
        names = _backend_names(config) or [_setting(config, "config") or "twin"]
        try:
            find_gateway(_setting(config, "gateway"))
        except GatewayStartError:
            cached = []
        else:
            cached = _describe_all(config, names)
        config._braccio_backends = cached
    return cached


def pytest_generate_tests(metafunc):
    for marker in metafunc.definition.iter_markers("braccio_needs"):
        unknown = [c for c in marker.args if c not in _CAPABILITIES]
        if unknown or not marker.args:
            raise pytest.UsageError(
                f"{metafunc.definition.nodeid}: braccio_needs({', '.join(map(repr, marker.args))}): "
                f"name capabilities among {', '.join(_CAPABILITIES)}"
            )
    if "braccio_backend" not in metafunc.fixturenames:
        return
    backends = _backends(metafunc.config)
    if _backend_names(metafunc.config) and backends:
        metafunc.parametrize("braccio_backend", backends, ids=[b.id for b in backends])


@pytest.fixture
def braccio_backend(request) -> Optional[Backend]:
    """The backend this run of the test is on (parametrized by --braccio-backends)."""
    backends = _backends(request.config)
    return backends[0] if backends else None


def _missing_capability(capabilities, needed: str, backend_name: str) -> Optional[str]:
    if getattr(capabilities, needed):
        return None
    predicted = f"predicted_{needed}"
    if predicted in _CAPABILITIES and getattr(capabilities, predicted):
        return (f"needs {needed}: {backend_name} does not measure it (it predicts it: "
                f"Capabilities.{predicted})")
    return f"needs {needed}: {backend_name} has none"


@pytest.fixture
def braccio_gateway(request, tmp_path, braccio_backend):
    """A braccio-gateway on this test's backend (the twin at full speed unless --braccio-pacing
    says otherwise), on a free port; stopped with SIGTERM after the test, which fails if it
    does not exit cleanly."""
    config = request.config
    gateway = GatewayProcess(
        executable=_setting(config, "gateway"),
        config=braccio_backend.name if braccio_backend else _setting(config, "config"),
        scene=_setting(config, "scene"),
        pacing=_pacing(_setting(config, "pacing")),
        log=tmp_path / "braccio-gateway.log",
        state_dir=tmp_path / "braccio-state",
        web=request.node.get_closest_marker("braccio_web") is not None,
        allow_hardware=_allow_hardware(config),
    )
    try:
        needs = [c for m in request.node.iter_markers("braccio_needs") for c in m.args]
        if needs:
            with Client(gateway.host, gateway.port, name="pytest-capabilities") as probe:
                capabilities = probe.welcome.capabilities
            name = braccio_backend.name if braccio_backend else gateway.config
            for needed in needs:
                reason = _missing_capability(capabilities, needed, name)
                if reason:
                    pytest.skip(reason)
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
