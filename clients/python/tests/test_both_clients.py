"""The same scenarios through braccio.Client and braccio.AsyncClient (each test runs for both):
they share one session core, so they must keep, wait and fail alike. Most run against a fake
gateway on loopback that answers as the test says (a reply that never comes, a Goodbye with
requests in flight: what a real gateway does not do on demand); a job runs on the real one."""

from __future__ import annotations

import asyncio
import socket
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Callable, List, Optional

import pytest

import braccio
from braccio import jobs
from braccio.framing import FrameDecoder, encode_frame
from braccio.v1 import api_pb2

QUEUED, RUNNING = api_pb2.JOB_STATE_QUEUED, api_pb2.JOB_STATE_RUNNING
SUCCEEDED = api_pb2.JOB_STATE_SUCCEEDED


class FakeGateway:
    """Listens on loopback for one client: answers its Hello with a Welcome, then hands every
    other request to `on_request(gateway, message)`, which answers with send() or does not."""

    def __init__(self, on_request: Callable[["FakeGateway", api_pb2.ClientMessage], None]):
        self.on_request = on_request
        self.requests: List[api_pb2.ClientMessage] = []
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.host, self.port = self._listener.getsockname()[:2]
        self._conn: Optional[socket.socket] = None
        self._send_lock = threading.Lock()
        self._thread = threading.Thread(target=self._serve, name="fake-gateway", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        try:
            self._conn, _ = self._listener.accept()
            decoder = FrameDecoder()
            while data := self._conn.recv(1 << 16):
                for body in decoder.feed(data):
                    message = api_pb2.ClientMessage.FromString(body)
                    if message.HasField("hello"):
                        welcome = api_pb2.ServerMessage(request_id=message.request_id)
                        welcome.welcome.protocol_version = 1
                        self.send(welcome)
                    else:
                        self.requests.append(message)
                        self.on_request(self, message)
        except OSError:
            pass  # closed by close()

    def send(self, message: api_pb2.ServerMessage) -> None:
        with self._send_lock:
            self._conn.sendall(encode_frame(message))

    def close(self) -> None:
        for s in (self._conn, self._listener):
            if s is not None:
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                s.close()
        self._thread.join(timeout=5)


class SyncDriver:
    """A braccio.Client, its calls made on the test's thread or (start) on a pool's."""

    def __init__(self, host, port, **options):
        self.client = braccio.Client(host, port, **options)
        self._pool = ThreadPoolExecutor(8)

    def call(self, name, *args, **kwargs):
        return getattr(self.client, name)(*args, **kwargs)

    def start(self, name, *args, **kwargs) -> Future:
        return self._pool.submit(getattr(self.client, name), *args, **kwargs)

    def get(self, name):
        return getattr(self.client, name)

    def close(self):
        self.client.close()
        self._pool.shutdown(wait=True)


class AsyncDriver:
    """A braccio.AsyncClient on an event loop of its own thread: every call and property goes
    through the loop, so the test reads the same as for SyncDriver."""

    def __init__(self, host, port, **options):
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True)
        self._thread.start()
        self.client = self._run(braccio.AsyncClient.connect(host, port, **options)).result()

    def _run(self, coroutine) -> Future:
        return asyncio.run_coroutine_threadsafe(coroutine, self._loop)

    def call(self, name, *args, **kwargs):
        return self.start(name, *args, **kwargs).result()

    def start(self, name, *args, **kwargs) -> Future:
        async def go():
            return await getattr(self.client, name)(*args, **kwargs)
        return self._run(go())

    def get(self, name):
        async def go():
            return getattr(self.client, name)
        return self._run(go()).result()

    def close(self):
        self.call("close")
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5)
        self._loop.close()


@pytest.fixture(params=["sync", "async"])
def connect(request):
    """connect(host, port, **options): a driver of the client this run tests, closed after."""
    drivers = []

    def make(host, port, **options):
        driver = (SyncDriver if request.param == "sync" else AsyncDriver)(host, port, **options)
        drivers.append(driver)
        return driver

    yield make
    for driver in drivers:
        driver.close()


@pytest.fixture
def fake_gateway():
    """fake_gateway(on_request): a FakeGateway, closed after the test."""
    made = []

    def make(on_request):
        made.append(FakeGateway(on_request))
        return made[-1]

    yield make
    for gateway in made:
        gateway.close()


def pong(request: api_pb2.ClientMessage, payload: Optional[bytes] = None):
    m = api_pb2.ServerMessage(request_id=request.request_id)
    m.pong.payload = request.ping.payload if payload is None else payload
    return m


def test_a_pushed_error_is_kept(connect, fake_gateway):
    def on_request(gateway, request):
        pushed = api_pb2.ServerMessage()  # request_id 0: the gateway could not read an id
        pushed.error.code = api_pb2.MALFORMED_FRAME
        pushed.error.message = f"frame {len(gateway.requests)} is not a ClientMessage"
        gateway.send(pushed)
        gateway.send(pong(request))

    gateway = fake_gateway(on_request)
    arm = connect(gateway.host, gateway.port)
    assert arm.get("unsolicited_errors") == []
    assert arm.call("ping", b"one").payload == b"one"
    assert arm.call("ping", b"two").payload == b"two"  # the connection stays open
    errors = arm.get("unsolicited_errors")
    assert [(e.code, e.message) for e in errors] == [
        (api_pb2.MALFORMED_FRAME, "frame 1 is not a ClientMessage"),
        (api_pb2.MALFORMED_FRAME, "frame 2 is not a ClientMessage"),
    ]
    assert arm.get("connected")


def test_a_job_is_followed_to_its_end_with_its_events_in_order(connect, fake_gateway):
    def push(gateway, job_id, state, seq, phase=""):
        m = api_pb2.ServerMessage()
        m.job_event.seq = seq
        m.job_event.job.job_id, m.job_event.job.state, m.job_event.job.phase = job_id, state, phase
        gateway.send(m)

    def on_request(gateway, request):
        if request.HasField("get_job"):  # wait() asks when it has no event of the job yet
            reply = api_pb2.ServerMessage(request_id=request.request_id)
            reply.job.job_id, reply.job.state = request.get_job.job_id, QUEUED
            gateway.send(reply)
            return
        reply = api_pb2.ServerMessage(request_id=request.request_id)
        reply.submit_job_reply.job_id, reply.submit_job_reply.state = 7, QUEUED
        gateway.send(reply)
        # Some come before wait() starts, another job's are mixed in, one follows the end.
        push(gateway, 7, QUEUED, 1)
        push(gateway, 8, QUEUED, 2)
        push(gateway, 7, RUNNING, 3, "open")
        push(gateway, 8, RUNNING, 4, "approach")
        push(gateway, 7, RUNNING, 5, "close")
        push(gateway, 7, SUCCEEDED, 6, "close")
        push(gateway, 7, SUCCEEDED, 7, "after the end")

    gateway = fake_gateway(on_request)
    arm = connect(gateway.host, gateway.port)
    events = []
    job = arm.call("run", jobs.gripper(60), timeout=5, on_event=events.append)
    assert (job.job_id, job.state, job.phase) == (7, SUCCEEDED, "close")
    assert [(e.seq, e.job.phase) for e in events] == [(1, ""), (3, "open"), (5, "close"),
                                                      (6, "close")]


def test_a_job_on_the_twin_is_followed_to_its_end_with_its_events_in_order(
        connect, braccio_gateway):
    arm = connect(braccio_gateway.host, braccio_gateway.port)
    events = []
    job = arm.call("run", jobs.gripper(60), timeout=30, on_event=events.append)
    assert job.state == SUCCEEDED
    assert {e.job.job_id for e in events} == {job.job_id}
    assert events[0].job.state == QUEUED
    assert events[-1].job == job  # the final record is the last event's
    assert [e.seq for e in events] == sorted(e.seq for e in events)
    assert [e.job.phase for e in events if e.job.state == RUNNING] == ["open"]
    # Waited for again once ended: the same events, from the first received.
    again = []
    assert arm.call("wait", job.job_id, on_event=again.append) == job
    assert again == events


def test_a_reply_that_never_comes_times_out_and_a_late_one_is_dropped(connect, fake_gateway):
    held = []

    def on_request(gateway, request):
        if not held:
            held.append(request)  # the first ping: no answer, yet
            return
        gateway.send(pong(held[0], b"late"))
        gateway.send(pong(request))

    gateway = fake_gateway(on_request)
    arm = connect(gateway.host, gateway.port, timeout=0.5)
    with pytest.raises(braccio.ClientTimeout) as e:
        arm.call("ping", b"first")
    assert type(e.value) is braccio.ClientTimeout
    # Request 1 was the Hello.
    assert str(e.value) == "the gateway did not answer request 2 (ping) within 0.5 s"
    assert e.value.code == api_pb2.ERROR_CODE_UNSPECIFIED
    assert arm.get("connected")
    assert arm.call("ping", b"second").payload == b"second"  # not request 2's late answer
    assert arm.get("_session").pending == []


def test_a_goodbye_ends_the_pending_requests(connect, fake_gateway):
    def on_request(gateway, request):
        if request.HasField("get_job"):
            reply = api_pb2.ServerMessage(request_id=request.request_id)
            reply.job.job_id, reply.job.state = request.get_job.job_id, RUNNING
            gateway.send(reply)
        if len(gateway.requests) == 4:  # the GetJob of wait() and three pings
            bye = api_pb2.ServerMessage()
            bye.goodbye.reason.code = api_pb2.SHUTTING_DOWN
            bye.goodbye.reason.message = "the gateway stops"
            gateway.send(bye)
        # The pings are never answered, and the connection is left open: only the Goodbye
        # can end them before the client's timeout.

    gateway = fake_gateway(on_request)
    arm = connect(gateway.host, gateway.port, timeout=20)
    waiting = arm.start("wait", 42, timeout=20)
    pings = [arm.start("ping", bytes([i])) for i in range(3)]
    for call in [waiting] + pings:
        error = call.exception(timeout=5)  # well before their 20 s
        assert type(error) is braccio.Disconnected
        assert (error.code, error.goodbye.code) == (api_pb2.SHUTTING_DOWN, api_pb2.SHUTTING_DOWN)
        assert str(error) == "SHUTTING_DOWN: disconnected by the gateway: the gateway stops"
    assert not arm.get("connected")
    assert arm.get("goodbye").message == "the gateway stops"
    with pytest.raises(braccio.Disconnected, match="the gateway stops"):
        arm.call("ping")
