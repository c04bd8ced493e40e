"""The session core (braccio._session) alone, with no socket: fed encoded ServerMessages, it says
which requests they settled, keeps what was pushed, and makes the errors both clients raise."""

import pytest

import braccio
from braccio._session import Session, Step
from braccio.framing import FrameDecoder, encode_frame, encode_length
from braccio.v1 import api_pb2

QUEUED, RUNNING = api_pb2.JOB_STATE_QUEUED, api_pb2.JOB_STATE_RUNNING
SUCCEEDED, FAILED = api_pb2.JOB_STATE_SUCCEEDED, api_pb2.JOB_STATE_FAILED


def ping():
    m = api_pb2.ClientMessage()
    m.ping.payload = b"p"
    return m


def pong(request_id, payload=b"p"):
    m = api_pb2.ServerMessage(request_id=request_id)
    m.pong.payload = payload
    return m


def event(job_id, state, seq, phase=""):
    m = api_pb2.ServerMessage()
    m.job_event.seq = seq
    m.job_event.job.job_id = job_id
    m.job_event.job.state = state
    m.job_event.job.phase = phase
    return m


def pushed_error(code=api_pb2.MALFORMED_FRAME, message="not a ClientMessage"):
    m = api_pb2.ServerMessage()
    m.error.code = code
    m.error.message = message
    return m


def goodbye(code=api_pb2.SHUTTING_DOWN, message="the gateway stops"):
    m = api_pb2.ServerMessage()
    m.goodbye.reason.code = code
    m.goodbye.reason.message = message
    return m


def telemetry(seq):
    m = api_pb2.ServerMessage()
    m.telemetry.seq = seq
    return m


def wire(*messages) -> bytes:
    return b"".join(encode_frame(m) for m in messages)


def test_start_numbers_the_requests_and_gives_the_frame_to_send():
    s = Session()
    first, frame = s.start(ping())
    second, _ = s.start(ping())
    assert (first, second) == (1, 2)
    (body,) = FrameDecoder().feed(frame)
    sent = api_pb2.ClientMessage.FromString(body)
    assert sent.request_id == 1 and sent.ping.payload == b"p"
    assert s.pending == [1, 2]
    assert not s.settled(1) and not s.settled(2)


def test_answers_settle_their_own_request_by_id_whatever_the_order_and_the_byte_boundaries():
    s = Session()
    ids = [s.start(ping())[0] for _ in range(3)]
    data = wire(pong(3, b"c"), pong(1, b"a"))
    settled = []
    for i in range(len(data)):  # a byte at a time: frames split anywhere
        settled += s.receive_data(data[i:i + 1])
    assert settled == [3, 1]
    assert s.finish(3).pong.payload == b"c"
    assert s.finish(1).pong.payload == b"a"
    assert not s.settled(ids[1])
    assert s.pending == [2]


def test_a_pushed_error_is_kept_and_settles_nothing():
    s = Session()
    request_id, _ = s.start(ping())
    assert s.receive_data(wire(pushed_error(), pushed_error(message="again"))) == []
    assert [e.message for e in s.unsolicited_errors] == ["not a ClientMessage", "again"]
    assert s.unsolicited_errors[0].code == api_pb2.MALFORMED_FRAME
    assert not s.settled(request_id) and s.open


def test_an_error_answer_is_returned_as_it_came_for_the_caller_to_raise():
    s = Session()
    request_id, _ = s.start(ping())
    answer = api_pb2.ServerMessage(request_id=request_id)
    answer.error.code = api_pb2.JOB_NOT_FOUND
    assert s.receive(answer) == [request_id]
    assert s.finish(request_id).error.code == api_pb2.JOB_NOT_FOUND
    assert s.unsolicited_errors == []


def test_a_timed_out_request_is_forgotten_and_its_late_answer_dropped():
    s = Session()
    request_id, _ = s.start(ping())
    error = s.timed_out(request_id, 0.5)
    assert isinstance(error, braccio.ClientTimeout) and isinstance(error, TimeoutError)
    assert str(error) == "the gateway did not answer request 1 (ping) within 0.5 s"
    assert s.pending == []
    assert s.receive_data(wire(pong(request_id))) == []  # nobody waits for it any more
    assert s.pending == [] and s.open


def test_a_job_is_followed_to_its_final_event_in_order_skipping_other_jobs():
    s = Session()
    follower = s.follow(7)
    assert not follower.ready()
    s.receive_data(wire(event(7, QUEUED, 1), event(8, QUEUED, 2), event(7, RUNNING, 3, "open")))
    assert follower.ready()
    step = follower.step()
    assert [e.seq for e in step.events] == [1, 3] and step.job is None and not step.ask
    assert not follower.ready()
    s.receive_data(wire(event(7, SUCCEEDED, 4), event(7, SUCCEEDED, 5)))
    step = follower.step()
    assert [e.seq for e in step.events] == [4]  # up to the final one, not past it
    assert step.job.state == SUCCEEDED
    # Another wait() on the same job hands out every event from the first received.
    again = s.follow(7).step()
    assert [e.seq for e in again.events] == [1, 3, 4] and again.job.state == SUCCEEDED
    assert [e.seq for e in s.job_events_of(7)] == [1, 3, 4, 5]
    assert [e.seq for e in s.events.since(0)[0]] == [1, 2, 3, 4, 5]


def test_a_job_never_heard_of_is_asked_for_once():
    s = Session()
    follower = s.follow(9)
    assert follower.step().ask
    running = api_pb2.Job(job_id=9, state=RUNNING)
    follower.looked_up(running)  # not final: wait for its events
    assert follower.step() == Step()  # nothing to do but wait
    assert not follower.ready()
    follower.looked_up(api_pb2.Job(job_id=9, state=FAILED))
    assert follower.ready()
    step = follower.step()
    assert step.job.state == FAILED and step.events == []


def test_a_job_with_events_is_not_asked_for():
    s = Session()
    s.receive(event(7, QUEUED, 1))
    step = s.follow(7).step()
    assert not step.ask and len(step.events) == 1


def test_the_end_hands_out_the_events_received_then_says_the_job_did_not_end():
    s = Session()
    follower = s.follow(7)
    s.receive_data(wire(event(7, RUNNING, 1), goodbye()))
    assert follower.ready()
    assert [e.seq for e in follower.step().events] == [1]
    with pytest.raises(braccio.Disconnected) as e:
        follower.step()
    assert e.value.code == api_pb2.SHUTTING_DOWN  # the Goodbye's, which says more
    s2 = Session()
    follower2 = s2.follow(7)
    s2.end("the gateway closed the connection")
    with pytest.raises(braccio.Disconnected, match="the connection closed before job 7 ended"):
        follower2.step()


def test_a_goodbye_ends_every_pending_request_and_the_session():
    s = Session()
    ids = [s.start(ping())[0] for _ in range(3)]
    s.receive(pong(2))
    assert s.receive_data(wire(goodbye(), pong(1))) == [1, 3]  # nothing is read after it
    assert not s.open
    assert s.goodbye.code == api_pb2.SHUTTING_DOWN
    assert s.finish(2).pong.payload == b"p"  # answered before the Goodbye: kept
    for request_id in (ids[0], ids[2]):
        with pytest.raises(braccio.Disconnected) as e:
            s.finish(request_id)
        assert e.value.code == api_pb2.SHUTTING_DOWN
        assert e.value.goodbye.message == "the gateway stops"
        assert str(e.value) == "SHUTTING_DOWN: disconnected by the gateway: the gateway stops"
    with pytest.raises(braccio.Disconnected, match="disconnected by the gateway"):
        s.start(ping())
    assert s.receive_data(wire(event(7, QUEUED, 1))) == [] and s.job_events_of(7) == []


def test_the_first_cause_of_the_end_is_the_one_told():
    s = Session()
    request_id, _ = s.start(ping())
    assert s.end("this client closed the connection") == [request_id]
    assert s.end("the gateway closed the connection") == []
    with pytest.raises(braccio.Disconnected, match="this client closed the connection") as e:
        s.finish(request_id)
    assert e.value.code == api_pb2.ERROR_CODE_UNSPECIFIED and e.value.goodbye is None
    assert "lost: reset" in str(s.send_failed(request_id, ConnectionResetError("reset")))


def test_a_stream_that_is_not_the_gateways_ends_the_session_saying_why():
    s = Session()
    request_id, _ = s.start(ping())
    assert s.receive_data(b"\xff" * 6) == [request_id]
    assert "longer than 5 bytes" in s.why_ended
    with pytest.raises(braccio.Disconnected, match="length prefix"):
        s.finish(request_id)
    s = Session()
    s.receive_data(encode_length(3) + b"\xff\xff\xff")
    assert not s.open and "unreadable message" in s.why_ended


def test_telemetry_is_followed_from_the_cursors_start_and_the_oldest_skipped_past_the_buffer():
    s = Session(buffer=3)
    s.receive(telemetry(1))
    cursor = s.follow_telemetry()
    assert not cursor.ready() and cursor.take() == []
    s.receive_data(wire(*(telemetry(seq) for seq in range(2, 7))))
    assert [f.seq for f in cursor.take()] == [4, 5, 6]  # 2 and 3 fell out of the buffer
    assert s.telemetry.latest().seq == 6
    assert str(cursor.timed_out(0.3)) == (
        "no telemetry frame within 0.3 s (telemetry needs subscribe(rate_hz))"
    )
    s.receive(telemetry(7))
    s.end("the gateway closed the connection")
    assert [f.seq for f in cursor.take()] == [7]  # what came before the end first
    with pytest.raises(braccio.Disconnected, match="the gateway closed the connection"):
        cursor.take()


def test_only_the_latest_jobs_are_kept_and_a_follower_of_a_forgotten_one_starts_afresh():
    s = Session(kept_jobs=2)
    follower = s.follow(1)
    s.receive(event(1, RUNNING, 1))
    assert len(follower.step().events) == 1
    s.receive_data(wire(event(2, QUEUED, 2), event(3, QUEUED, 3)))
    assert s.job_events_of(1) == []  # forgotten: the oldest of three
    s.receive(event(1, SUCCEEDED, 4))
    step = follower.step()
    assert [e.seq for e in step.events] == [4] and step.job.state == SUCCEEDED


def test_pushed_kinds_it_does_not_know_are_ignored():
    s = Session()
    assert s.receive(api_pb2.ServerMessage()) == []
    assert s.open and s.unsolicited_errors == []
