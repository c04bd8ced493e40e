"""Credentials and TLS settings, the same for both clients and the C++ ones (apply_credentials
in gateway/client/include/braccio/client/client.hpp): each from the first of

  1. the caller's arguments (token=, token_file=, tls=, ca_file=: as the CLI's options, said for
     this one connection), then
  2. the environment: BRACCIO_TOKEN or BRACCIO_TOKEN_FILE (not both), BRACCIO_CA_FILE,
     BRACCIO_TLS=1 (or 0): the shell's standing choice.

A token and a token file at the same level are refused rather than guessed. A CA file implies
TLS. A token file's first line is the token; the file must be a regular file that neither group
nor others may read or write (as ssh asks of a private key)."""

from __future__ import annotations

import os
import ssl
import stat
from dataclasses import dataclass
from typing import Mapping, Optional

from .errors import Disconnected
from .v1 import api_pb2


@dataclass
class Credentials:
    token: str = ""
    tls: bool = False
    ca_file: str = ""  # empty: the system's default CA store


def _refused(message: str) -> Disconnected:
    return Disconnected(api_pb2.ERROR_CODE_UNSPECIFIED, message)


def read_token_file(path: str, source: str) -> str:
    """The token on the first line of `path`; `source` names where the path came from."""
    try:
        st = os.stat(path)
    except OSError as e:
        raise _refused(f"{source} {path}: cannot read it: {e.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise _refused(f"{source} {path}: not a regular file")
    if st.st_mode & 0o077:
        raise _refused(
            f"{source} {path} is open to group or others (mode {stat.S_IMODE(st.st_mode):04o}): "
            f"a token there is not secret. Make it yours alone: chmod 600 {path}"
        )
    with open(path, encoding="utf-8") as f:
        token = f.readline().rstrip("\r\n")
    if not token:
        raise _refused(f"{source} {path}: its first line is empty (the token goes there)")
    return token


def resolve(
    token: Optional[str] = None,
    token_file: Optional[str] = None,
    tls: Optional[bool] = None,
    ca_file: Optional[str] = None,
    environ: Optional[Mapping[str, str]] = None,
) -> Credentials:
    env = os.environ if environ is None else environ

    def var(name: str) -> Optional[str]:
        return env.get(name) or None

    out = Credentials()
    if token is not None and token_file is not None:
        raise _refused("token and token_file are both given: give one")
    if token is not None:
        out.token = token
    elif token_file is not None:
        out.token = read_token_file(os.fspath(token_file), "token_file")
    else:
        env_token, env_file = var("BRACCIO_TOKEN"), var("BRACCIO_TOKEN_FILE")
        if env_token and env_file:
            raise _refused("BRACCIO_TOKEN and BRACCIO_TOKEN_FILE are both set: unset one")
        if env_token:
            out.token = env_token
        if env_file:
            out.token = read_token_file(env_file, "BRACCIO_TOKEN_FILE")
    out.ca_file = os.fspath(ca_file) if ca_file is not None else (var("BRACCIO_CA_FILE") or "")
    if tls is not None:
        out.tls = bool(tls)
    elif var("BRACCIO_TLS") is not None:
        value = var("BRACCIO_TLS")
        if value not in ("0", "1"):
            raise _refused(f"BRACCIO_TLS is {value!r}: expected 1 (speak TLS) or 0")
        out.tls = value == "1"
    if out.ca_file:
        out.tls = True
    return out


def tls_context(ca_file: str) -> ssl.SSLContext:
    """TLS 1.2 or later, the server's certificate verified against `ca_file` (else the system's
    store) and its host name or IP address checked."""
    try:
        context = ssl.create_default_context(cafile=ca_file or None)
    except (OSError, ssl.SSLError) as e:
        raise _refused(
            f"TLS: cannot load the CA file {ca_file}: {e} (a PEM file of CA certificates)"
        ) from None
    context.minimum_version = ssl.TLSVersion.TLSv1_2
    return context


def handshake_failure(host: str, port: int, ca_file: str, error: Exception) -> Disconnected:
    trusted = f"the CA file {ca_file}" if ca_file else "the system's default CA store"
    if isinstance(error, ssl.SSLCertVerificationError):
        return _refused(
            f"TLS: the gateway at {host}:{port} is not trusted: its certificate does not verify "
            f"({error.verify_message}) for host '{host}' against {trusted}. Give the CA that "
            "signed the gateway's certificate (ca_file= or BRACCIO_CA_FILE), and connect by a "
            "name the certificate holds"
        )
    return _refused(
        f"TLS: the handshake with the gateway at {host}:{port} failed: {error} (does its config "
        "set listen.tls? a plain gateway: leave out tls= and BRACCIO_TLS)"
    )
