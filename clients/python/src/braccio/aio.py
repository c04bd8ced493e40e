"""AsyncClient: the gateway's client for asyncio, with the blocking Client's calls as coroutines.

    async with await AsyncClient.connect("127.0.0.1", port) as arm:
        job = await arm.run(braccio.jobs.home())
        async for frame in arm.telemetry(rate_hz=20):
            ...

One reader task takes every wire frame: answers resolve the awaiting call, job events and
telemetry are kept (bounded) for wait(), job_events() and telemetry(). Errors are those of the
blocking Client (braccio.errors). Use it from one event loop.
"""

from __future__ import annotations

import asyncio
import socket
import ssl
from collections import OrderedDict
from typing import AsyncIterator, Callable, Dict, List, Optional

from . import _credentials
from . import _protocol as proto
from ._feed import Feed
from .errors import ClientTimeout, Disconnected
from .framing import FrameDecoder, FrameError, encode_frame
from .jobs import is_final
from .v1 import api_pb2

_KEPT_JOBS = 1000


class AsyncClient:
    def __init__(self, reader, writer, timeout: float, buffer: int):
        self.timeout = timeout  # for each request's answer, seconds
        self.welcome: Optional["api_pb2.Welcome"] = None
        self._reader = reader
        self._writer = writer
        self._next_id = 1
        self._answers: Dict[int, asyncio.Future] = {}
        self._jobs: "OrderedDict[int, List[api_pb2.JobEvent]]" = OrderedDict()
        self._events: Feed = Feed(buffer)
        self._telemetry: Feed = Feed(buffer)
        self._goodbye: Optional["api_pb2.Error"] = None
        self._why_closed = ""
        self._connected = True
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
        if not self._connected:
            raise self._disconnected()
        request_id = self._next_id
        self._next_id += 1
        message.request_id = request_id
        answer = asyncio.get_running_loop().create_future()
        self._answers[request_id] = answer
        try:
            self._writer.write(encode_frame(message))
            await self._writer.drain()
            return await asyncio.wait_for(asyncio.shield(answer), self.timeout)
        except asyncio.TimeoutError:
            raise ClientTimeout(
                f"the gateway did not answer request {request_id} "
                f"({message.WhichOneof('body')}) within {self.timeout} s"
            ) from None
        except OSError as e:
            raise self._disconnected(f"the connection to the gateway is lost: {e}") from None
        finally:
            self._answers.pop(request_id, None)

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
        seen = 0
        asked = False
        while True:
            events = self._jobs.get(job_id, [])
            fresh, seen = events[seen:], len(events)
            for event in fresh:
                if on_event:
                    on_event(event)
                if is_final(event.job.state):
                    return event.job
            if not self._connected:
                raise self._disconnected(f"the connection closed before job {job_id} ended")
            if not asked and seen == 0:
                asked = True
                job = await self.get_job(job_id)
                if is_final(job.state):
                    return job
                continue
            left = deadline - loop.time()
            if left <= 0:
                raise ClientTimeout(f"job {job_id} did not end within {timeout} s")
            changed = self._changed
            try:
                await asyncio.wait_for(changed.wait(), left)
            except asyncio.TimeoutError:
                pass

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
        position = self._telemetry.count
        if rate_hz is not None:
            await self.subscribe(rate_hz)
        while True:
            frames, position = await self._next(self._telemetry, position, timeout, "telemetry")
            for frame in frames:
                yield frame

    async def job_events(
        self, timeout: Optional[float] = None
    ) -> AsyncIterator["api_pb2.JobEvent"]:
        position = self._events.count
        while True:
            events, position = await self._next(self._events, position, timeout, "job event")
            for event in events:
                yield event

    async def _next(self, feed: Feed, position: int, timeout: Optional[float], what: str):
        loop = asyncio.get_running_loop()
        deadline = None if timeout is None else loop.time() + timeout
        while feed.count <= position:
            if not self._connected:
                raise self._disconnected()
            left = None if deadline is None else deadline - loop.time()
            if left is not None and left <= 0:
                raise ClientTimeout(
                    f"no {what} within {timeout} s (telemetry needs subscribe(rate_hz))"
                )
            try:
                await asyncio.wait_for(self._changed.wait(), left)
            except asyncio.TimeoutError:
                pass
        return feed.since(position)

    def latest_telemetry(self) -> Optional["api_pb2.Telemetry"]:
        return self._telemetry.latest()

    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def goodbye(self) -> Optional["api_pb2.Error"]:
        return self._goodbye

    # --- the connection ----------------------------------------------------------------------

    async def close(self) -> None:
        if self._connected:
            self._why_closed = "this client closed the connection"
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

    def _disconnected(self, why: str = "") -> Disconnected:
        return proto.disconnected(
            self._goodbye, why or self._why_closed or "the connection to the gateway closed"
        )

    def _wake(self) -> None:
        changed, self._changed = self._changed, asyncio.Event()
        changed.set()

    async def _read_loop(self) -> None:
        decoder = FrameDecoder()
        why = "the gateway closed the connection"
        try:
            while True:
                data = await self._reader.read(1 << 16)
                if not data:
                    break
                for body in decoder.feed(data):
                    message = api_pb2.ServerMessage()
                    message.ParseFromString(body)
                    self._dispatch(message)
                self._wake()
        except FrameError as e:
            why = str(e)
        except OSError as e:
            why = f"the connection to the gateway failed: {e}"
        except asyncio.CancelledError:
            why = self._why_closed or "this client closed the connection"
        except Exception as e:
            why = f"the gateway sent an unreadable message: {e}"
        finally:
            self._connected = False
            if not self._why_closed:
                self._why_closed = why
            for answer in self._answers.values():
                if not answer.done():
                    answer.set_exception(self._disconnected())
            self._wake()

    def _dispatch(self, m: "api_pb2.ServerMessage") -> None:
        kind = m.WhichOneof("body")
        if m.request_id != 0:
            answer = self._answers.get(m.request_id)
            if answer is not None and not answer.done():
                answer.set_result(m)
        elif kind == "job_event":
            self._events.append(m.job_event)
            job_id = m.job_event.job.job_id
            self._jobs.setdefault(job_id, []).append(m.job_event)
            self._jobs.move_to_end(job_id)
            while len(self._jobs) > _KEPT_JOBS:
                self._jobs.popitem(last=False)
        elif kind == "telemetry":
            self._telemetry.append(m.telemetry)
        elif kind == "goodbye":
            self._goodbye = m.goodbye.reason
