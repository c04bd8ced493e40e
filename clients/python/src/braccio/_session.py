"""The client session without its I/O: what Client (a thread) and AsyncClient (a task) share.

A Session numbers the requests and keeps the table of those not yet settled, reads the bytes the
gateway sends (frames, then ServerMessages) and dispatches each: an answer to its request, a
job event to the job's record and the events feed, telemetry to its feed, an Error with
request_id 0 to `unsolicited_errors`, a Goodbye to `goodbye` (which ends the session: it is the
last message of a connection). It sends nothing, reads no socket, keeps no clock and takes no
lock: a client feeds it what it reads, sends the frames it is given, and waits (on a condition
variable or a future) until the session says a request is settled or a feed has news; the
clients hold their own lock or run on one event loop. Every error a client raises for what came
or did not come over the wire is made here, so that both raise the same.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Dict, Generic, List, Optional, Tuple, TypeVar

from . import _protocol as proto
from ._feed import Feed
from .errors import BraccioError, ClientTimeout, Disconnected
from .framing import FrameDecoder, FrameError, encode_frame
from .jobs import is_final
from .v1 import api_pb2

T = TypeVar("T")

# Jobs whose events are kept for wait(); the oldest are forgotten past this.
KEPT_JOBS = 1000


@dataclass
class _Pending:
    kind: str  # the request's body, for the timeout's message
    answer: Optional["api_pb2.ServerMessage"] = None
    error: Optional[BraccioError] = None

    @property
    def settled(self) -> bool:
        return self.answer is not None or self.error is not None


class Session:
    def __init__(self, buffer: int = 10000, kept_jobs: int = KEPT_JOBS):
        self.events: Feed["api_pb2.JobEvent"] = Feed(buffer)
        self.telemetry: Feed["api_pb2.Telemetry"] = Feed(buffer)
        self.unsolicited_errors: List["api_pb2.Error"] = []
        self.goodbye: Optional["api_pb2.Error"] = None
        self.why_ended = ""  # set once, by the first cause
        self._kept_jobs = kept_jobs
        self._next_id = 1
        self._pending: Dict[int, _Pending] = {}
        self._jobs: "OrderedDict[int, List[api_pb2.JobEvent]]" = OrderedDict()
        self._decoder = FrameDecoder()
        self._ended = False

    @property
    def open(self) -> bool:
        """True until the session ended: a Goodbye, the stream unreadable, or end() called."""
        return not self._ended

    # --- requests ----------------------------------------------------------------------------

    def start(self, message: "api_pb2.ClientMessage") -> Tuple[int, bytes]:
        """Gives `message` a fresh request id and returns it with the frame to send; the request
        is pending until answered (settled() then finish()) or abandoned. Raises Disconnected
        once the session has ended."""
        if self._ended:
            raise self.disconnected()
        request_id = self._next_id
        self._next_id += 1
        message.request_id = request_id
        self._pending[request_id] = _Pending(message.WhichOneof("body") or "an empty message")
        return request_id, encode_frame(message)

    def settled(self, request_id: int) -> bool:
        """True once finish() has something to return or raise (an unknown id too)."""
        pending = self._pending.get(request_id)
        return pending is None or pending.settled

    def finish(self, request_id: int) -> "api_pb2.ServerMessage":
        """The answer of a settled request, as it came; raises Disconnected if the session ended
        before it. The request is forgotten."""
        pending = self._pending.pop(request_id, None)
        if pending is None:
            raise KeyError(f"request {request_id} is not pending")
        if pending.answer is not None:
            return pending.answer
        if pending.error is not None:
            raise pending.error
        raise RuntimeError(f"request {request_id} is not settled yet")  # a client's mistake

    def abandon(self, request_id: int) -> None:
        """Forgets a request (no-op if already finished): an answer that comes later is
        dropped."""
        self._pending.pop(request_id, None)

    def timed_out(self, request_id: int, timeout: float) -> ClientTimeout:
        """Abandons a request whose answer did not come within `timeout` and returns what to
        raise."""
        pending = self._pending.pop(request_id, None)
        kind = pending.kind if pending else "?"
        return ClientTimeout(
            f"the gateway did not answer request {request_id} ({kind}) within {timeout} s"
        )

    def send_failed(self, request_id: int, error: OSError) -> Disconnected:
        """Abandons a request whose frame could not be sent and returns what to raise."""
        self.abandon(request_id)
        return self.disconnected(f"the connection to the gateway is lost: {error}")

    @property
    def pending(self) -> List[int]:
        """The requests started and not finished or abandoned, oldest first."""
        return list(self._pending)

    # --- what the gateway sends --------------------------------------------------------------

    def receive_data(self, data: bytes) -> List[int]:
        """Feeds bytes as read from the connection; returns the ids of the requests they
        settled. A stream that is not the gateway's (bad frame, unparsable body) ends the
        session, saying why; bytes after the end are ignored."""
        if self._ended:
            return []
        try:
            bodies = self._decoder.feed(data)
        except FrameError as e:
            return self.end(str(e))
        settled: List[int] = []
        for body in bodies:
            if self._ended:
                break  # a Goodbye is the last message: anything after it is not read
            message = api_pb2.ServerMessage()
            try:
                message.ParseFromString(body)
            except Exception as e:  # DecodeError, or what another protobuf runtime raises
                settled += self.end(f"the gateway sent an unreadable message: {e}")
                break
            settled += self.receive(message)
        return settled

    def receive(self, m: "api_pb2.ServerMessage") -> List[int]:
        """Dispatches one decoded ServerMessage; returns the ids of the requests it settled."""
        if self._ended:
            return []
        kind = m.WhichOneof("body")
        if m.request_id != 0:
            pending = self._pending.get(m.request_id)
            if pending is None or pending.settled:
                return []  # abandoned (timed out) or never asked: nobody waits for it
            pending.answer = m
            return [m.request_id]
        if kind == "job_event":
            self.events.append(m.job_event)
            job_id = m.job_event.job.job_id
            self._jobs.setdefault(job_id, []).append(m.job_event)
            self._jobs.move_to_end(job_id)
            while len(self._jobs) > self._kept_jobs:
                self._jobs.popitem(last=False)
        elif kind == "telemetry":
            self.telemetry.append(m.telemetry)
        elif kind == "error":
            self.unsolicited_errors.append(m.error)
        elif kind == "goodbye":
            self.goodbye = m.goodbye.reason
            return self.end(f"the gateway said goodbye: {m.goodbye.reason.message}")
        # Any other pushed kind is one a newer gateway sends: ignored, as protobuf would.
        return []

    def end(self, why: str) -> List[int]:
        """The session is over (the connection closed or failed, the client closes, a Goodbye):
        every pending request is settled with Disconnected. Returns their ids; the first call's
        `why` is kept, later calls do nothing."""
        if self._ended:
            return []
        self._ended = True
        self.why_ended = why
        settled = []
        for request_id, pending in self._pending.items():
            if not pending.settled:
                pending.error = self.disconnected()
                settled.append(request_id)
        return settled

    def disconnected(self, why: str = "") -> Disconnected:
        """What to raise for a session that ended: the Goodbye's reason if the gateway said one,
        else `why` or why it ended."""
        return proto.disconnected(
            self.goodbye, why or self.why_ended or "the connection to the gateway closed"
        )

    # --- following jobs and feeds ------------------------------------------------------------

    def job_events_of(self, job_id: int) -> List["api_pb2.JobEvent"]:
        """The events received of a job (of the latest KEPT_JOBS jobs), in order."""
        return list(self._jobs.get(job_id, ()))

    def follow(self, job_id: int) -> "JobFollower":
        return JobFollower(self, job_id)

    def follow_telemetry(self) -> "Cursor[api_pb2.Telemetry]":
        return Cursor(self, self.telemetry, "telemetry frame")

    def follow_job_events(self) -> "Cursor[api_pb2.JobEvent]":
        return Cursor(self, self.events, "job event")


class Cursor(Generic[T]):
    """One reader's place in a feed, from the message after the newest when it was made."""

    def __init__(self, session: Session, feed: Feed[T], what: str):
        self._session = session
        self._feed = feed
        self._what = what
        self._position = feed.count

    def ready(self) -> bool:
        """True when take() would not block: news, or the session ended."""
        return self._feed.count > self._position or not self._session.open

    def take(self) -> List[T]:
        """The messages since the last take() (none if there is nothing yet); raises
        Disconnected when there is nothing and the session has ended."""
        if self._feed.count <= self._position:
            if not self._session.open:
                raise self._session.disconnected()
            return []
        items, self._position = self._feed.since(self._position)
        return items

    def timed_out(self, timeout: Optional[float]) -> ClientTimeout:
        return ClientTimeout(
            f"no {self._what} within {timeout} s (telemetry needs subscribe(rate_hz))"
        )


@dataclass
class Step:
    """What wait() does next: hand `events` to on_event in order, then return `job` if set (the
    final record), or else ask the gateway for the job (GetJob) if `ask`, or else wait for
    news (JobFollower.ready)."""

    events: List["api_pb2.JobEvent"] = field(default_factory=list)
    job: Optional["api_pb2.Job"] = None
    ask: bool = False


class JobFollower:
    """wait()'s view of one job: the events it has not handed out yet, up to the final one."""

    def __init__(self, session: Session, job_id: int):
        self.job_id = job_id
        self._session = session
        self._events: Optional[List["api_pb2.JobEvent"]] = None  # the session's list for it
        self._seen = 0
        self._asked = False
        self._looked_up: Optional["api_pb2.Job"] = None

    def _current(self) -> Optional[List["api_pb2.JobEvent"]]:
        events = self._session._jobs.get(self.job_id)
        if events is not None and events is not self._events:
            # First events, or the job was forgotten (KEPT_JOBS) and came back: a new list.
            self._events, self._seen = events, 0
        return self._events

    def ready(self) -> bool:
        """True when step() has something new to say."""
        events = self._session._jobs.get(self.job_id)
        return (
            not self._session.open
            or self._looked_up is not None
            or (events is not None and (events is not self._events or len(events) > self._seen))
        )

    def step(self) -> Step:
        """Raises Disconnected when the session ended before the job did (once every event
        received was handed out)."""
        events = self._current() or []
        fresh = events[self._seen:]
        for i, event in enumerate(fresh):
            if is_final(event.job.state):
                self._seen += i + 1
                return Step(fresh[: i + 1], event.job)
        self._seen += len(fresh)
        if self._looked_up is not None:
            return Step(fresh, self._looked_up)
        if fresh:
            return Step(fresh)
        if not self._session.open:
            raise self._session.disconnected(
                f"the connection closed before job {self.job_id} ended"
            )
        if not self._asked and self._events is None:
            # No event of it yet (another client's job, or one ended long ago): ask once.
            self._asked = True
            return Step(ask=True)
        return Step()

    def looked_up(self, job: "api_pb2.Job") -> None:
        """The gateway's answer to the GetJob that step() asked for."""
        if is_final(job.state):
            self._looked_up = job

    def timed_out(self, timeout: float) -> ClientTimeout:
        return ClientTimeout(f"job {self.job_id} did not end within {timeout} s")
