"""Generates braccio/v1/api_pb2.py from the repository's proto/braccio/v1/api.proto with protoc
when the package is built (never checked in), so that the client and the gateway speak the same
file. The proto directory is found two levels up (the repository's proto/), or in
$BRACCIO_PROTO_DIR; protoc on PATH, or $PROTOC."""

import os
import shutil
import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
PROTO_FILE = Path("braccio") / "v1" / "api.proto"


def proto_dir() -> Path:
    candidates = [os.environ.get("BRACCIO_PROTO_DIR"), HERE.parent.parent / "proto"]
    for c in candidates:
        if c and (Path(c) / PROTO_FILE).is_file():
            return Path(c)
    raise SystemExit(
        f"braccio: cannot find {PROTO_FILE} in {HERE.parent.parent / 'proto'}: build from the "
        "repository's clients/python, or set BRACCIO_PROTO_DIR to the directory holding braccio/v1/"
    )


def protoc() -> str:
    exe = os.environ.get("PROTOC") or shutil.which("protoc")
    if not exe:
        raise SystemExit(
            "braccio: protoc not found on PATH (Debian: apt-get install protobuf-compiler), or "
            "set PROTOC"
        )
    return exe


class BuildPyWithProto(build_py):
    def run(self):
        super().run()
        out = Path(self.build_lib)
        src = proto_dir()
        subprocess.run(
            [protoc(), f"-I{src}", f"--python_out={out}", str(src / PROTO_FILE)], check=True
        )
        generated = out / "braccio" / "v1" / "api_pb2.py"
        if not generated.is_file():
            raise SystemExit(f"braccio: protoc did not write {generated}")


setup(cmdclass={"build_py": BuildPyWithProto})
