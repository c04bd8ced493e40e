"""GatewayProcess: a braccio-gateway process for tests and scripts. It builds nothing: it runs the
executable it is given on a config written for the occasion (the twin at full speed unless told
otherwise), on a port the OS chooses (--port 0), reads the port from the "listening on
ADDRESS:PORT" line the gateway prints once it listens, and stops it with SIGTERM."""

from __future__ import annotations

import os
import selectors
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Optional, Union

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


def _absolute(node: dict, key: str, base: Path) -> None:
    if node and isinstance(node.get(key), str) and not Path(node[key]).is_absolute():
        node[key] = str((base / node[key]).resolve())


def write_config(
    config: Optional[PathLike] = None,
    scene: Optional[PathLike] = None,
    pacing: Union[str, float, None] = "max",
    directory: Optional[PathLike] = None,
) -> Path:
    """A config for one run: `config` (or the gateway's defaults: the twin, the repository's arm
    and scene) with `scene` as backend.twin.scene and `pacing` as backend.twin.pacing (None:
    the config's). Relative paths in `config` stay relative to its own directory."""
    root: dict = {}
    if config is not None:
        path = Path(config)
        try:
            root = yaml.safe_load(path.read_text()) or {}
        except OSError as e:
            raise GatewayStartError(f"braccio-gateway config {path}: {e.strerror}") from None
        if not isinstance(root, dict):
            raise GatewayStartError(f"braccio-gateway config {path}: not a YAML mapping")
        base = path.resolve().parent
        _absolute(root.get("arm") or {}, "urdf", base)
        _absolute((root.get("backend") or {}).get("twin") or {}, "scene", base)
    else:
        root = {"log": {"level": "warn"}, "backend": {"kind": "twin"}}
    if scene is not None or pacing is not None:
        backend = root.setdefault("backend", {"kind": "twin"})
        if backend.get("kind", "twin") != "twin":
            raise GatewayStartError(
                f"a scene or a pacing is for the twin, but the config's backend is "
                f"{backend.get('kind')!r}"
            )
        twin = backend.setdefault("twin", {})
        if scene is not None:
            twin["scene"] = str(Path(scene).resolve())
        if pacing is not None:
            twin["pacing"] = pacing
    fd, name = tempfile.mkstemp(prefix="braccio-gateway-", suffix=".yaml", dir=directory)
    with os.fdopen(fd, "w") as f:
        yaml.safe_dump(root, f)
    return Path(name)


class GatewayProcess:
    """Starts the gateway at once; port is where it listens. Use as a context manager, or call
    stop()."""

    START_TIMEOUT_S = 30.0

    def __init__(
        self,
        executable: Optional[PathLike] = None,
        config: Optional[PathLike] = None,
        scene: Optional[PathLike] = None,
        pacing: Union[str, float, None] = "max",
        log: Optional[PathLike] = None,
    ):
        self.executable = find_gateway(executable)
        self.config = write_config(config, scene, pacing)
        self._log = open(log, "a+b") if log else tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            [str(self.executable), "--config", str(self.config), "--port", "0"],
            stdout=subprocess.PIPE,
            stderr=self._log,
            stdin=subprocess.DEVNULL,
        )
        try:
            self.host, self.port = self._read_listening_line()
        except BaseException:
            self.stop(signal.SIGKILL)
            raise

    def _read_listening_line(self):
        line = b""
        deadline = time.monotonic() + self.START_TIMEOUT_S
        with selectors.DefaultSelector() as sel:
            sel.register(self.process.stdout, selectors.EVENT_READ)
            while not line.endswith(b"\n"):
                left = deadline - time.monotonic()
                if left <= 0 or not sel.select(left):
                    raise GatewayStartError(
                        f"{self.executable} printed no 'listening on' line within "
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
        if not text.startswith("listening on ") or ":" not in text:
            raise GatewayStartError(f"unexpected first line from {self.executable}: {text!r}")
        host, _, port = text[len("listening on ") :].rpartition(":")
        return host, int(port)

    def _printed(self, stdout: bytes) -> str:
        self._log.flush()
        self._log.seek(0)
        err = self._log.read()[-2000:].decode(errors="replace").strip()
        return f"config {self.config}; stdout {stdout.decode(errors='replace')!r}; stderr {err!r}"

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
        try:
            self.config.unlink()
        except FileNotFoundError:
            pass
        return self.process.returncode

    def __enter__(self) -> "GatewayProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
