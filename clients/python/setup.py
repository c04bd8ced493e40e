"""Generates braccio/v1/api_pb2.py (and its stubs and enums) from the repository's
proto/braccio/v1/api.proto with protoc when the package is built (never checked in), so that
the client and the gateway speak the same file; the version is the project's (CMakeLists.txt
beside proto/). The proto directory is found two levels up (the repository's proto/), or in
$BRACCIO_PROTO_DIR; protoc on PATH, or $PROTOC."""

import os
import re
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
        # The messages, and their type stubs (api_pb2.pyi) for IDEs and type checkers.
        subprocess.run(
            [protoc(), f"-I{src}", f"--python_out={out}", f"--pyi_out={out}", str(src / PROTO_FILE)],
            check=True,
        )
        generated = out / "braccio" / "v1" / "api_pb2.py"
        if not generated.is_file():
            raise SystemExit(f"braccio: protoc did not write {generated}")
        write_enums(generated, out / "braccio" / "v1" / "enums.py")


def write_enums(api_pb2: Path, out: Path) -> None:
    """braccio/v1/enums.py: each of the API's enums as a Python IntEnum (JobState.SUCCEEDED), its
    members the proto's values with the enum's own prefix left off, written from the generated
    module's descriptors so that the proto stays the one place they are said."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("_braccio_api_pb2", api_pb2)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    lines = [
        '"""The API\'s enums as IntEnums, generated from proto/braccio/v1/api.proto when the package',
        'is built. Each compares equal to the int the messages carry: job.state == JobState.SUCCEEDED."""',
        "",
        "import enum",
    ]
    for enum_type in module.DESCRIPTOR.enum_types_by_name.values():
        prefix = "".join("_" + c if c.isupper() and i else c for i, c in enumerate(enum_type.name))
        prefix = prefix.upper() + "_"
        lines += ["", "", f"class {enum_type.name}(enum.IntEnum):"]
        for value in enum_type.values:
            name = value.name[len(prefix):] if value.name.startswith(prefix) else value.name
            lines.append(f"    {name} = {value.number}")
    out.write_text("\n".join(lines) + "\n")


def version() -> str:
    """The project's version: CMakeLists.txt's project(... VERSION x.y.z), beside proto/."""
    cmake = proto_dir().parent / "CMakeLists.txt"
    if not cmake.is_file():
        raise SystemExit(
            f"braccio: no {cmake} beside the proto directory for the project's version: build "
            "from the repository's clients/python, or point BRACCIO_PROTO_DIR at its proto/"
        )
    found = re.search(r"project\(\s*\w+\s+VERSION\s+([0-9][0-9.]*)", cmake.read_text())
    if not found:
        raise SystemExit(f"braccio: no project(... VERSION x.y.z) in {cmake}")
    return found.group(1)


setup(version=version(), cmdclass={"build_py": BuildPyWithProto})
