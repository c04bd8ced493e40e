"""Client: the gateway's blocking Python client, over one TCP connection.

A reader thread takes the bytes as they arrive and feeds them to the session (braccio._session,
shared with AsyncClient): answers go to the call waiting for them, pushed job events and
telemetry are kept (bounded) for wait(), job_events() and telemetry(). This module holds only
the I/O: the socket, the thread, and one condition variable that guards the session.
Every call that fails raises a BraccioError (GatewayError for an Error answer, JobRejected,
JobFailed, Disconnected, ClientTimeout), with the API's code, message and field. Calls may come
from several threads.
"""

from __future__ import annotations

import select
import socket
import ssl
import threading
import time
from typing import Callable, Iterator, List, Optional

from . import _credentials
from . import _protocol as proto
from ._session import Cursor, Session
from .errors import Disconnected
from .v1 import api_pb2

JobCallback = Callable[["api_pb2.JobEvent"], None]


class _TlsChannel:
    """An SSL socket shared by the reader thread and the writers: OpenSSL takes one thread at a
    time on a connection, so each call holds a lock, the socket is non-blocking, and a call that
    must wait for the network waits outside the lock."""

    def __init__(self, sock: ssl.SSLSocket):
        sock.setblocking(False)
        self._sock = sock
        self._lock = threading.Lock()

    def _wait(self, want_read: bool) -> None:
        try:
            if want_read:
                select.select([self._sock], [], [])
            else:
                select.select([], [self._sock], [])
        except (OSError, ValueError) as e:  # closed under us
            raise OSError(f"the connection closed: {e}") from None

    def recv(self, n: int) -> bytes:
        while True:
            with self._lock:
                try:
                    return self._sock.recv(n)
                except ssl.SSLWantReadError:
                    want_read = True
                except ssl.SSLWantWriteError:
                    want_read = False
                except ssl.SSLZeroReturnError:
                    return b""
            self._wait(want_read)

    def sendall(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            with self._lock:
                try:
                    view = view[self._sock.send(view):]
                    continue
                except ssl.SSLWantWriteError:
                    want_read = False
                except ssl.SSLWantReadError:
                    want_read = True
            self._wait(want_read)

    def shutdown(self, how: int) -> None:
        with self._lock:
            self._sock.shutdown(how)

    def close(self) -> None:
        self._sock.close()


class Client:
    """Connects to the gateway at host:port (over TLS with tls=True or a ca_file, verifying the
    gateway's certificate and host name) and says Hello; raises Disconnected if no gateway
    answers or its certificate does not verify, GatewayError if it refuses the Hello (wrong
    token, protocol version). token, token_file, tls and ca_file left None are taken from the
    environment (BRACCIO_TOKEN, BRACCIO_TOKEN_FILE, BRACCIO_TLS, BRACCIO_CA_FILE): see
    braccio._credentials for the rules."""

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = proto.DEFAULT_PORT,
        *,
        name: str = "braccio-python",
        token: Optional[str] = None,
        timeout: float = 10.0,
        buffer: int = 10000,
        token_file: Optional[str] = None,
        tls: Optional[bool] = None,
        ca_file: Optional[str] = None,
    ):
        self.timeout = timeout  # for each request's answer, seconds
        # Guards the session; notified whenever it changed (a message, the end).
        self._lock = threading.Condition()
        self._write_lock = threading.Lock()  # one frame at a time on the socket
        self._session = Session(buffer)
        credentials = _credentials.resolve(token, token_file, tls, ca_file)
        context = _credentials.tls_context(credentials.ca_file) if credentials.tls else None
        try:
            raw = socket.create_connection((host, port), timeout=timeout)
        except OSError as e:
            raise Disconnected(
                api_pb2.ERROR_CODE_UNSPECIFIED,
                f"no gateway at {host}:{port}: {e.strerror or e} (start one with: "
                "braccio-gateway --config assets/config/twin.yaml)",
            ) from None
        raw.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        if context is not None:
            try:
                tls_sock = context.wrap_socket(raw, server_hostname=host)  # handshakes, verifies
            except (ssl.SSLError, OSError) as e:
                raw.close()
                raise _credentials.handshake_failure(host, port, credentials.ca_file, e) from None
            self._sock = _TlsChannel(tls_sock)
        else:
            raw.settimeout(None)
            self._sock = raw
        self._reader = threading.Thread(target=self._read_loop, name="braccio-reader", daemon=True)
        self._reader.start()
        try:
            self.welcome: "api_pb2.Welcome" = self._call(*proto.hello(name, credentials.token))
        except BaseException:
            self.close()
            raise

    # --- requests ----------------------------------------------------------------------------

    def request(self, message: "api_pb2.ClientMessage") -> "api_pb2.ServerMessage":
        """Sends `message` with a fresh request id and returns the answer as it came (an Error
        answer is returned, not raised)."""
        with self._lock:
            request_id, frame = self._session.start(message)
        try:
            with self._write_lock:
                self._sock.sendall(frame)
        except OSError as e:
            with self._lock:
                raise self._session.send_failed(request_id, e) from None
        deadline = time.monotonic() + self.timeout
        with self._lock:
            try:
                while not self._session.settled(request_id):
                    left = deadline - time.monotonic()
                    if left <= 0:
                        raise self._session.timed_out(request_id, self.timeout)
                    self._lock.wait(left)
                return self._session.finish(request_id)
            finally:
                self._session.abandon(request_id)  # an interrupted wait leaves nothing behind

    def _call(self, message, expected: str):
        return proto.body_of(self.request(message), expected)

    def submit(self, spec: "api_pb2.JobSpec") -> int:
        """Queues a job (see braccio.jobs) and returns its id; raises JobRejected (code, message,
        field) if the gateway refuses it."""
        return proto.accepted_job_id(self._call(*proto.submit(spec)))

    def wait(
        self, job_id: int, timeout: float = 120.0, on_event: Optional[JobCallback] = None
    ) -> "api_pb2.Job":
        """Waits until the job ends and returns its final record, whatever the state.
        `on_event` is called (on this thread) with each of its events, from the first this
        client received. Raises ClientTimeout, or Disconnected if the connection ends first."""
        deadline = time.monotonic() + timeout
        with self._lock:
            follower = self._session.follow(job_id)
        while True:
            with self._lock:
                step = follower.step()
            for event in step.events:  # outside the lock: on_event may call this client
                if on_event:
                    on_event(event)
            if step.job is not None:
                return step.job
            if step.ask:
                follower.looked_up(self.get_job(job_id))
                continue
            with self._lock:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise follower.timed_out(timeout)
                if not follower.ready():
                    self._lock.wait(left)

    def run(
        self,
        spec: "api_pb2.JobSpec",
        timeout: float = 120.0,
        on_event: Optional[JobCallback] = None,
        check: bool = True,
    ) -> "api_pb2.Job":
        """submit() then wait(); with `check`, a job that does not succeed raises JobFailed
        carrying its error and its final record."""
        job = self.wait(self.submit(spec), timeout, on_event)
        return proto.checked(job) if check else job

    def cancel(self, job_id: int) -> "api_pb2.Job":
        return self._call(*proto.cancel(job_id))

    def get_job(self, job_id: int) -> "api_pb2.Job":
        return self._call(*proto.get_job(job_id))

    def jobs(self, include_finished: bool = True, max_jobs: int = 0) -> List["api_pb2.Job"]:
        """Most recent first; max_jobs 0 = the gateway's default (100)."""
        return list(self._call(*proto.list_jobs(include_finished, max_jobs)).jobs)

    def save_pose(self, name: str) -> "api_pb2.Pose":
        """The arm's commanded pose, saved as `name` (kept in the gateway's journal)."""
        return self._call(*proto.save_pose(name))

    def poses(self) -> List["api_pb2.Pose"]:
        """Every saved pose, by name."""
        return list(self._call(*proto.list_poses()).poses)

    def delete_pose(self, name: str) -> None:
        self._call(*proto.delete_pose(name))

    def estop(self, reason: str = "") -> None:
        self._call(*proto.estop(reason))

    def reset_estop(self) -> None:
        self._call(*proto.reset_estop())

    def subscribe(self, rate_hz: int) -> None:
        """Telemetry at rate_hz (wall-clock hertz, Welcome.limits' range) and every job's events."""
        self._call(*proto.subscribe(rate_hz))

    def unsubscribe(self) -> None:
        self._call(*proto.unsubscribe())

    def ping(self, payload: bytes = b"") -> "api_pb2.Pong":
        return self._call(*proto.ping(payload))

    def inject_fault(self, kind, **fields) -> None:
        """Makes a fault on the gateway (admin, and only where its config enables it: else
        GatewayError FAULT_INJECTION_DISABLED). `kind`: "silence" (duration_ms), "noise"
        (corrupt_rate, drop_rate, duration_ms), "stall" (channel "M1".."M6"), "slip" (object,
        friction), "clear", or an api_pb2.FaultKind. Returns once the fault is in place."""
        self._call(*proto.inject_fault(kind, **fields))

    # --- pushed messages ---------------------------------------------------------------------

    def telemetry(
        self, rate_hz: Optional[int] = None, timeout: float = 5.0
    ) -> Iterator["api_pb2.Telemetry"]:
        """The telemetry frames received from now on, as they come; subscribes first at rate_hz
        if given. Raises ClientTimeout if none comes within `timeout` (not subscribed?) and
        Disconnected when the connection ends. A reader that falls behind by more than the
        buffer skips the oldest (Telemetry.seq shows the gap)."""
        with self._lock:
            cursor = self._session.follow_telemetry()
        if rate_hz is not None:
            self.subscribe(rate_hz)
        while True:
            yield from self._next(cursor, timeout)

    def job_events(self, timeout: Optional[float] = None) -> Iterator["api_pb2.JobEvent"]:
        """Every job event received from now on (this client's jobs, or every job while
        subscribed); `timeout` (None: none) bounds the wait for each."""
        with self._lock:
            cursor = self._session.follow_job_events()
        while True:
            yield from self._next(cursor, timeout)

    def _next(self, cursor: Cursor, timeout: Optional[float]) -> list:
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._lock:
            while not cursor.ready():
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    raise cursor.timed_out(timeout)
                self._lock.wait(left)
            return cursor.take()

    def latest_telemetry(self) -> Optional["api_pb2.Telemetry"]:
        with self._lock:
            return self._session.telemetry.latest()

    @property
    def connected(self) -> bool:
        """True until the connection ends (or the gateway says Goodbye, its last message)."""
        with self._lock:
            return self._session.open

    @property
    def goodbye(self) -> Optional["api_pb2.Error"]:
        """The gateway's Goodbye reason, once it has said one."""
        with self._lock:
            return self._session.goodbye

    @property
    def unsolicited_errors(self) -> List["api_pb2.Error"]:
        """Errors with request_id 0 (a frame the gateway could not read as a ClientMessage)."""
        with self._lock:
            return list(self._session.unsolicited_errors)

    # --- the connection ----------------------------------------------------------------------

    def close(self) -> None:
        with self._lock:
            self._session.end("this client closed the connection")
            self._lock.notify_all()
        try:
            self._sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        if self._reader is not threading.current_thread():
            self._reader.join(timeout=5)
        self._sock.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _read_loop(self) -> None:
        why = "the gateway closed the connection"
        try:
            while True:
                data = self._sock.recv(1 << 16)
                if not data:
                    break
                with self._lock:
                    self._session.receive_data(data)
                    self._lock.notify_all()
                    if not self._session.open:
                        break  # a Goodbye, or a stream that is not the gateway's
        except OSError as e:
            why = f"the connection to the gateway failed: {e}"
        with self._lock:
            self._session.end(why)
            self._lock.notify_all()
