"""GatewayProcess: a braccio-gateway process for tests and scripts. It builds nothing: it runs the
executable it is given on a config (a shipped one by name, or a file, used where it is) with
this run's changes on the command line (the twin at full speed unless told otherwise, no web
port, a journal of its own), on a port the OS chooses (--port 0), reads the port from the
"listening on ADDRESS:PORT" line the gateway prints once it listens, and stops it with
SIGTERM.

It imports nothing else of the package (the standard library and yaml only), so that a test
outside it (tests/web/conftest.py) loads this file alone, without the generated messages."""

from __future__ import annotations

import os
import selectors
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Optional, Sequence, Union

import yaml

PathLike = Union[str, "os.PathLike[str]"]

EXECUTABLE_ENV = "BRACCIO_GATEWAY"


class GatewayStartError(RuntimeError):
    """The gateway could not be found or did not start; the message says what it printed."""


def find_gateway(executable: Optional[PathLike] = None) -> Path:
    """`executable` if given, else $BRACCIO_GATEWAY, else braccio-gateway on PATH."""
    given = executable or os.environ.get(EXECUTABLE_ENV)
    if given:
        path = Path(given)
        if not (path.is_file() and os.access(path, os.X_OK)):
            raise GatewayStartError(
                f"braccio-gateway: {path} is not an executable file (from "
                f"{'--braccio-gateway' if executable else '$' + EXECUTABLE_ENV})"
            )
        return path.resolve()
    found = shutil.which("braccio-gateway")
    if not found:
        raise GatewayStartError(
            "braccio-gateway not found: give its path with --braccio-gateway or "
            f"${EXECUTABLE_ENV}, or put it on PATH (it is built as "
            "build/default/gateway/braccio-gateway)"
        )
    return Path(found)


# The default pacing: as fast as the CPU allows on the twin; the Mega has none (wall clock).
AUTO_PACING = "auto"


def describe(executable: Optional[PathLike] = None, config: PathLike = "twin") -> dict:
    """What `config` (a shipped config's name, twin, mega-sim, ..., or a path) runs, asked of the
    gateway (braccio-gateway --describe, which starts nothing): config (its absolute path),
    backend ("twin" or "mega"), real_arm, emulator, physics (the cell is measured), journal,
    web, tls, tokens."""
    exe = find_gateway(executable)
    done = subprocess.run(
        [str(exe), "--config", str(config), "--describe"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, timeout=30,
    )
    if done.returncode != 0:
        raise GatewayStartError(done.stderr.decode(errors="replace").strip()
                                or f"{exe} --describe exited with {done.returncode}")
    facts = yaml.safe_load(done.stdout)
    if not isinstance(facts, dict) or "backend" not in facts:
        raise GatewayStartError(f"{exe} --describe printed {done.stdout!r}: is it this version?")
    return facts


def _pacing_settings(facts: dict, pacing) -> list:
    if pacing is None:
        return []
    if facts["backend"] != "twin":
        if pacing == AUTO_PACING:
            return []
        raise GatewayStartError(
            f"pacing {pacing!r} is the twin's, but {facts['config']} is the Mega backend, "
            "which runs on the wall clock as a board does"
        )
    return ["--set", f"backend.twin.pacing={'max' if pacing == AUTO_PACING else pacing}"]


class GatewayProcess:
    """Starts the gateway at once; host and port are where it listens (web_host and web_port
    the web port's, when asked for). Use as a context manager, or call stop().

    config: a shipped config's name (twin, mega-sim, mega-physics, ...) or a path, used where
    it is (its relative paths stay its own); None is the twin. This run's changes go on the
    command line: scene (the cell, on every backend), pacing (the twin's: AUTO_PACING is max
    there and nothing on the Mega; None the config's own), state_dir (where a config with a
    journal keeps it this time), web (off unless True, then on a free port) and settings
    (more KEY=VALUE for --set). A config that drives a real arm is refused unless
    allow_hardware."""

    START_TIMEOUT_S = 30.0

    def __init__(
        self,
        executable: Optional[PathLike] = None,
        config: Optional[PathLike] = None,
        scene: Optional[PathLike] = None,
        pacing: Union[str, float, None] = AUTO_PACING,
        log: Optional[PathLike] = None,
        state_dir: Optional[PathLike] = None,
        web: bool = False,
        settings: Sequence[str] = (),
        allow_hardware: bool = False,
    ):
        self.executable = find_gateway(executable)
        self.config = str(config) if config is not None else "twin"
        self.facts = describe(self.executable, self.config)
        if self.facts["real_arm"] and not allow_hardware:
            raise GatewayStartError(
                f"{self.facts['config']} drives a real arm: refused unless allowed "
                "(allow_hardware=True; in pytest --braccio-allow-hardware)"
            )
        args = [str(self.executable), "--config", self.config, "--port", "0"]
        args += _pacing_settings(self.facts, pacing)
        if scene is not None:
            args += ["--scene", str(Path(scene).resolve())]
        self._state_dir = None
        if self.facts["journal"]:
            if state_dir is None:
                state_dir = self._state_dir = tempfile.mkdtemp(prefix="braccio-state-")
            args += ["--set", f"journal.state_dir={Path(state_dir).resolve()}"]
        args += ["--set", "web.port=0"] if web else ["--set", "web.enabled=false"]
        if web and not self.facts["web"]:
            args += ["--set", "web.enabled=true"]
        for setting in settings:
            args += ["--set", setting]
        self.args = args
        self.web_host: Optional[str] = None
        self.web_port: Optional[int] = None
        self._log = open(log, "a+b") if log else tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            args, stdout=subprocess.PIPE, stderr=self._log, stdin=subprocess.DEVNULL
        )
        try:
            self.host, self.port = self._read_listening_line("listening on ")
            if web:
                self.web_host, self.web_port = self._read_listening_line("web listening on ")
        except BaseException:
            self.stop(signal.SIGKILL)
            raise

    def _read_listening_line(self, prefix: str):
        line = b""
        deadline = time.monotonic() + self.START_TIMEOUT_S
        with selectors.DefaultSelector() as sel:
            sel.register(self.process.stdout, selectors.EVENT_READ)
            while not line.endswith(b"\n"):
                left = deadline - time.monotonic()
                if left <= 0 or not sel.select(left):
                    raise GatewayStartError(
                        f"{self.executable} printed no {prefix.strip()!r} line within "
                        f"{self.START_TIMEOUT_S} s; {self._printed(line)}"
                    )
                byte = os.read(self.process.stdout.fileno(), 1)
                if not byte:
                    self.process.wait(timeout=5)
                    raise GatewayStartError(
                        f"{self.executable} exited ({self.process.returncode}) before it "
                        f"listened; {self._printed(line)}"
                    )
                line += byte
        text = line.decode(errors="replace").strip()
        if not text.startswith(prefix) or ":" not in text:
            raise GatewayStartError(f"unexpected line from {self.executable}: {text!r}")
        host, _, port = text[len(prefix) :].rpartition(":")
        return host, int(port)

    def _printed(self, stdout: bytes) -> str:
        self._log.flush()
        self._log.seek(0)
        err = self._log.read()[-2000:].decode(errors="replace").strip()
        return f"{' '.join(self.args)}; stdout {stdout.decode(errors='replace')!r}; stderr {err!r}"

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self, signo: int = signal.SIGTERM, timeout: float = 10.0) -> Optional[int]:
        """Signals the gateway and waits for it; returns its exit status (killed if it outlives
        the timeout). Idempotent."""
        if self.process.poll() is None:
            self.process.send_signal(signo)
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.process.stdout:
            self.process.stdout.close()
        self._log.close()
        if self._state_dir is not None:
            shutil.rmtree(self._state_dir, ignore_errors=True)
            self._state_dir = None
        return self.process.returncode

    def __enter__(self) -> "GatewayProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
