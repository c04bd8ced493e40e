"""AsyncClient: the gateway's client for asyncio, with the blocking Client's calls as coroutines.

    async with await AsyncClient.connect("127.0.0.1", port) as arm:
        job = await arm.run(braccio.jobs.home())
        async for frame in arm.telemetry(rate_hz=20):
            ...

One reader task feeds what it reads to the session (braccio._session, shared with Client):
answers resolve the awaiting call, job events and telemetry are kept (bounded) for wait(),
job_events() and telemetry(), pushed errors in unsolicited_errors. Errors are those of the
blocking Client (braccio.errors), made by the same session. This module holds only the I/O: the
streams, the reader task, a future per request and an event for news. Use it from one event
loop.
"""

from __future__ import annotations

import asyncio
import socket
import ssl
from typing import AsyncIterator, Callable, Dict, Iterable, List, Optional

from . import _credentials
from . import _protocol as proto
from ._session import Cursor, Session
from .errors import Disconnected
from .v1 import api_pb2


class AsyncClient:
    def __init__(self, reader, writer, timeout: float, buffer: int):
        self.timeout = timeout  # for each request's answer, seconds
        self.welcome: Optional["api_pb2.Welcome"] = None
        self._reader = reader
        self._writer = writer
        self._session = Session(buffer)
        # One future per request in flight, resolved (to None) once the session settled it.
        self._settled: Dict[int, asyncio.Future] = {}
        self._changed = asyncio.Event()  # replaced on every message: set() wakes the waiters
        self._read_task = asyncio.get_running_loop().create_task(self._read_loop())

    @classmethod
    async def connect(
        cls,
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
    ) -> "AsyncClient":
        """Connects (over TLS as Client does) and says Hello (see Client)."""
        credentials = _credentials.resolve(token, token_file, tls, ca_file)
        context = _credentials.tls_context(credentials.ca_file) if credentials.tls else None
        try:
            reader, writer = await asyncio.wait_for(
                asyncio.open_connection(
                    host, port, ssl=context, server_hostname=host if context else None
                ),
                timeout,
            )
        except ssl.SSLError as e:
            raise _credentials.handshake_failure(host, port, credentials.ca_file, e) from None
        except (OSError, asyncio.TimeoutError) as e:
            raise Disconnected(
                api_pb2.ERROR_CODE_UNSPECIFIED,
                f"no gateway at {host}:{port}: {getattr(e, 'strerror', None) or e!r} (start one "
                "with: braccio-gateway --config assets/config/twin.yaml)",
            ) from None
        sock = writer.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        client = cls(reader, writer, timeout, buffer)
        try:
            client.welcome = await client._call(*proto.hello(name, credentials.token))
        except BaseException:
            await client.close()
            raise
        return client

    # --- requests ----------------------------------------------------------------------------

    async def request(self, message: "api_pb2.ClientMessage") -> "api_pb2.ServerMessage":
        """Sends `message` with a fresh request id and returns the answer as it came."""
        request_id, frame = self._session.start(message)
        settled = asyncio.get_running_loop().create_future()
        self._settled[request_id] = settled
        try:
            self._writer.write(frame)
            await self._writer.drain()
            await asyncio.wait_for(asyncio.shield(settled), self.timeout)
            return self._session.finish(request_id)
        except asyncio.TimeoutError:  # before OSError: it is one since Python 3.11
            raise self._session.timed_out(request_id, self.timeout) from None
        except OSError as e:
            raise self._session.send_failed(request_id, e) from None
        finally:
            self._settled.pop(request_id, None)
            self._session.abandon(request_id)  # a cancelled call leaves nothing behind

    async def _call(self, message, expected: str):
        return proto.body_of(await self.request(message), expected)

    async def submit(self, spec: "api_pb2.JobSpec") -> int:
        return proto.accepted_job_id(await self._call(*proto.submit(spec)))

    async def wait(
        self,
        job_id: int,
        timeout: float = 120.0,
        on_event: Optional[Callable[["api_pb2.JobEvent"], None]] = None,
    ) -> "api_pb2.Job":
        """As Client.wait."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        follower = self._session.follow(job_id)
        while True:
            step = follower.step()
            for event in step.events:
                if on_event:
                    on_event(event)
            if step.job is not None:
                return step.job
            if step.ask:
                follower.looked_up(await self.get_job(job_id))
                continue
            left = deadline - loop.time()
            if left <= 0:
                raise follower.timed_out(timeout)
            if not follower.ready():
                await self._news(left)

    async def run(self, spec, timeout: float = 120.0, on_event=None, check: bool = True):
        """submit() then wait(); with `check`, a job that does not succeed raises JobFailed."""
        job = await self.wait(await self.submit(spec), timeout, on_event)
        return proto.checked(job) if check else job

    async def cancel(self, job_id: int) -> "api_pb2.Job":
        return await self._call(*proto.cancel(job_id))

    async def get_job(self, job_id: int) -> "api_pb2.Job":
        return await self._call(*proto.get_job(job_id))

    async def jobs(self, include_finished: bool = True, max_jobs: int = 0) -> List["api_pb2.Job"]:
        return list((await self._call(*proto.list_jobs(include_finished, max_jobs))).jobs)

    async def save_pose(self, name: str) -> "api_pb2.Pose":
        return await self._call(*proto.save_pose(name))

    async def poses(self) -> List["api_pb2.Pose"]:
        return list((await self._call(*proto.list_poses())).poses)

    async def delete_pose(self, name: str) -> None:
        await self._call(*proto.delete_pose(name))

    async def estop(self, reason: str = "") -> None:
        await self._call(*proto.estop(reason))

    async def reset_estop(self) -> None:
        await self._call(*proto.reset_estop())

    async def subscribe(self, rate_hz: int) -> None:
        await self._call(*proto.subscribe(rate_hz))

    async def unsubscribe(self) -> None:
        await self._call(*proto.unsubscribe())

    async def inject_fault(self, kind, **fields) -> None:
        """See Client.inject_fault."""
        await self._call(*proto.inject_fault(kind, **fields))

    async def ping(self, payload: bytes = b"") -> "api_pb2.Pong":
        return await self._call(*proto.ping(payload))

    # --- pushed messages ---------------------------------------------------------------------

    async def telemetry(
        self, rate_hz: Optional[int] = None, timeout: float = 5.0
    ) -> AsyncIterator["api_pb2.Telemetry"]:
        """As Client.telemetry, as an async iterator."""
        cursor = self._session.follow_telemetry()
        if rate_hz is not None:
            await self.subscribe(rate_hz)
        while True:
            for frame in await self._next(cursor, timeout):
                yield frame

    async def job_events(
        self, timeout: Optional[float] = None
    ) -> AsyncIterator["api_pb2.JobEvent"]:
        """As Client.job_events, as an async iterator."""
        cursor = self._session.follow_job_events()
        while True:
            for event in await self._next(cursor, timeout):
                yield event

    async def _next(self, cursor: Cursor, timeout: Optional[float]) -> list:
        loop = asyncio.get_running_loop()
        deadline = None if timeout is None else loop.time() + timeout
        while not cursor.ready():
            left = None if deadline is None else deadline - loop.time()
            if left is not None and left <= 0:
                raise cursor.timed_out(timeout)
            await self._news(left)
        return cursor.take()

    def latest_telemetry(self) -> Optional["api_pb2.Telemetry"]:
        return self._session.telemetry.latest()

    @property
    def connected(self) -> bool:
        """As Client.connected."""
        return self._session.open

    @property
    def goodbye(self) -> Optional["api_pb2.Error"]:
        """The gateway's Goodbye reason, once it has said one."""
        return self._session.goodbye

    @property
    def unsolicited_errors(self) -> List["api_pb2.Error"]:
        """Errors with request_id 0 (a frame the gateway could not read as a ClientMessage)."""
        return list(self._session.unsolicited_errors)

    # --- the connection ----------------------------------------------------------------------

    async def close(self) -> None:
        self._resolve(self._session.end("this client closed the connection"))
        self._wake()
        self._writer.close()
        try:
            await self._writer.wait_closed()
        except OSError:
            pass
        self._read_task.cancel()
        try:
            await self._read_task
        except asyncio.CancelledError:
            pass

    async def __aenter__(self) -> "AsyncClient":
        return self

    async def __aexit__(self, *exc) -> None:
        await self.close()

    async def _news(self, timeout: Optional[float]) -> None:
        """Returns at the session's next change (a message, the end) or after `timeout`."""
        try:
            await asyncio.wait_for(self._changed.wait(), timeout)
        except asyncio.TimeoutError:
            pass

    def _wake(self) -> None:
        changed, self._changed = self._changed, asyncio.Event()
        changed.set()

    def _resolve(self, request_ids: Iterable[int]) -> None:
        for request_id in request_ids:
            settled = self._settled.get(request_id)
            if settled is not None and not settled.done():
                settled.set_result(None)

    async def _read_loop(self) -> None:
        why = "the gateway closed the connection"
        try:
            while self._session.open:  # until a Goodbye, or a stream that is not the gateway's
                data = await self._reader.read(1 << 16)
                if not data:
                    break
                self._resolve(self._session.receive_data(data))
                self._wake()
        except OSError as e:
            why = f"the connection to the gateway failed: {e}"
        except asyncio.CancelledError:
            why = "this client closed the connection"
        finally:
            self._resolve(self._session.end(why))
            self._wake()
