"""braccio.Client against a real braccio-gateway on the twin (the plugin's fixtures: one gateway
process per test, at full speed, on a free port)."""

import math
import socket
import time

import pytest

import braccio
from braccio import jobs
from braccio.v1 import api_pb2

SLOW_MOVE = [20, 60, 120, 60, 90, 73]  # far from home: at 2 % of the rated speed it runs for long


@pytest.fixture
def realtime_client(request, tmp_path):
    """A client of a gateway whose twin runs at wall-clock pacing: a slow move then lasts its
    planned 12 s, where at full speed it may end within the few tenths of a second a test
    relies on it running."""
    gateway = braccio.GatewayProcess(
        executable=request.config.getoption("braccio_gateway"),  # None: $BRACCIO_GATEWAY or PATH
        pacing="realtime",
        log=tmp_path / "braccio-gateway.log",
    )
    client = braccio.Client(gateway.host, gateway.port, name="pytest-realtime")
    try:
        yield client
    finally:
        client.close()
        assert gateway.stop() == 0


def phases_of(events, job_id):
    return [e.job.phase for e in events if e.job.job_id == job_id
            and e.job.state == api_pb2.JOB_STATE_RUNNING]


def test_welcome_tells_the_backend_its_pacing_and_the_scenes_objects(braccio_client):
    w = braccio_client.welcome
    assert w.protocol_version == 1
    assert w.backend == api_pb2.BACKEND_KIND_TWIN
    assert w.pacing_factor == 0.0  # the fixture runs the twin as fast as the CPU allows
    assert len(w.limits.joints) == 6
    objects = {o.name: o for o in w.scene_objects}
    assert set(objects) == {"ball", "box"}
    assert list(w.objects) == [o.name for o in w.scene_objects]
    ball, box = objects["ball"], objects["box"]
    assert ball.kind == api_pb2.OBJECT_KIND_BALL
    assert box.kind == api_pb2.OBJECT_KIND_BOX
    assert (ball.size_x_mm, ball.size_y_mm, ball.size_z_mm) == pytest.approx((40, 40, 40))
    assert (box.size_x_mm, box.size_y_mm, box.size_z_mm) == pytest.approx((30, 30, 30))
    assert (ball.pose.x_mm, ball.pose.y_mm, ball.pose.z_mm) == pytest.approx((-130, -130, 20))
    assert (box.pose.x_mm, box.pose.y_mm, box.pose.z_mm) == pytest.approx((160, -200, 15))
    # The box's yaw (-51.34 deg in the scene) in its quaternion.
    yaw = 2 * math.degrees(math.atan2(box.pose.qz, box.pose.qw))
    assert yaw == pytest.approx(-51.34, abs=1e-6)
    assert ball.pick_z_mm == pytest.approx(20)
    assert box.pick_z_mm == pytest.approx(20)


def test_a_pick_and_place_runs_through_its_phases_and_the_ball_ends_where_placed(braccio_client):
    arm = braccio_client
    events = []
    ball = next(o for o in arm.welcome.scene_objects if o.name == "ball")
    pick = (ball.pose.x_mm, ball.pose.y_mm, ball.pick_z_mm)
    job = arm.run(
        jobs.pick_place(pick, (-130, 130, ball.pick_z_mm), "ball"), on_event=events.append
    )
    assert job.state == api_pb2.JOB_STATE_SUCCEEDED
    assert phases_of(events, job.job_id) == list(job.phases) == [
        "approach", "descend", "close", "lift", "transfer", "descend", "open", "retreat"]
    assert events[0].job.state == api_pb2.JOB_STATE_QUEUED
    assert [e.seq for e in events] == sorted(e.seq for e in events)
    frame = next(arm.telemetry(rate_hz=50))
    placed = next(o for o in frame.objects if o.name == "ball")
    assert math.hypot(placed.pose.x_mm + 130, placed.pose.y_mm - 130) < 5.0
    assert placed.pose.z_mm == pytest.approx(20, abs=1.0)


def test_a_job_out_of_reach_is_rejected_with_its_code_message_and_field(braccio_client):
    with pytest.raises(braccio.JobRejected) as e:
        braccio_client.submit(jobs.pick_place((500, 0, 0), (-130, 130, 20), "ball"))
    assert e.value.code == api_pb2.OUTSIDE_WORKSPACE
    assert e.value.code_name == "OUTSIDE_WORKSPACE"
    assert e.value.field == "pick_place.pick"
    assert "400" in e.value.message
    assert e.value.reply.state == api_pb2.JOB_STATE_REJECTED
    assert "OUTSIDE_WORKSPACE" in str(e.value) and "pick_place.pick" in str(e.value)
    assert braccio_client.jobs() == []


def test_an_unreachable_trajectory_names_the_segment_its_fault_lies_on(braccio_client):
    # waypoints[1] is 429 mm from the base's foot: the path leaves the workspace on its way there.
    spec = jobs.trajectory([(150, 0, 150), (380, 0, 200), (150, 60, 150)])
    with pytest.raises(braccio.JobRejected) as e:
        braccio_client.submit(spec)
    assert e.value.field == "trajectory.waypoints[0..1]", e.value.message
    assert "between waypoints[0] and waypoints[1]" in e.value.message


def test_cancel_ends_a_running_job_as_cancelled_and_run_raises_job_failed(realtime_client):
    arm = realtime_client
    job_id = arm.submit(jobs.joint_move(SLOW_MOVE, speed_fraction=0.02))
    assert arm.get_job(job_id).state in (api_pb2.JOB_STATE_QUEUED, api_pb2.JOB_STATE_RUNNING)
    cancelled = arm.cancel(job_id)
    assert cancelled.state == api_pb2.JOB_STATE_CANCELLED
    assert cancelled.error.code == api_pb2.CANCELLED_BY_CLIENT
    assert arm.wait(job_id, timeout=10).state == api_pb2.JOB_STATE_CANCELLED
    with pytest.raises(braccio.GatewayError) as e:
        arm.cancel(job_id)
    assert e.value.code == api_pb2.JOB_FINISHED
    with pytest.raises(braccio.GatewayError) as e:
        arm.get_job(987654)
    assert e.value.code == api_pb2.JOB_NOT_FOUND and e.value.field == "job_id"


def test_an_estop_fails_the_running_job_refuses_new_ones_until_reset(realtime_client):
    arm = realtime_client
    job_id = arm.submit(jobs.joint_move(SLOW_MOVE, speed_fraction=0.02))
    queued = arm.submit(jobs.home())
    time.sleep(0.2)
    arm.estop("test")
    job = arm.wait(job_id, timeout=10)
    assert job.state == api_pb2.JOB_STATE_FAILED
    assert job.error.code == api_pb2.ESTOPPED
    assert "test" in job.error.message
    after = arm.wait(queued, timeout=10)
    assert (after.state, after.error.code) == (api_pb2.JOB_STATE_CANCELLED, api_pb2.ESTOPPED)
    with pytest.raises(braccio.JobRejected) as e:
        arm.submit(jobs.home())
    assert e.value.code == api_pb2.ESTOP_ACTIVE
    arm.reset_estop()
    assert arm.run(jobs.home()).state == api_pb2.JOB_STATE_SUCCEEDED


def test_a_wait_that_outlasts_its_timeout_says_so(realtime_client):
    job_id = realtime_client.submit(jobs.joint_move(SLOW_MOVE, speed_fraction=0.02))
    with pytest.raises(braccio.ClientTimeout, match=f"job {job_id} did not end within 0.3 s"):
        realtime_client.wait(job_id, timeout=0.3)
    assert realtime_client.get_job(job_id).state == api_pb2.JOB_STATE_RUNNING


def test_run_raises_job_failed_with_the_jobs_error(braccio_client):
    # A pick where there is nothing: the gripper closes on air.
    with pytest.raises(braccio.JobFailed) as e:
        braccio_client.run(jobs.pick_place((150, 100, 20), (150, -100, 20), "ball"))
    assert e.value.code == api_pb2.GRASP_FAILED
    assert e.value.job.state == api_pb2.JOB_STATE_FAILED
    assert "nothing grasped" in e.value.message
    assert "FAILED" in str(e.value)


def test_telemetry_comes_at_the_rate_asked_with_consecutive_numbers(braccio_client):
    arm = braccio_client
    with pytest.raises(braccio.ClientTimeout, match="subscribe"):
        next(arm.telemetry(timeout=0.3))
    frames = []
    start = time.monotonic()
    for frame in arm.telemetry(rate_hz=20):
        frames.append(frame)
        if len(frames) == 20:
            break
    elapsed = time.monotonic() - start
    assert 0.7 < elapsed < 1.6, f"20 frames at 20 Hz took {elapsed:.2f} s"
    seqs = [f.seq for f in frames]
    assert seqs == list(range(seqs[0], seqs[0] + 20))
    assert len(frames[0].commanded_servo_deg) == 6
    assert arm.latest_telemetry().seq >= seqs[-1]


def test_jobs_lists_the_finished_ones_most_recent_first(braccio_client):
    arm = braccio_client
    first = arm.run(jobs.gripper(60)).job_id
    second = arm.run(jobs.gripper(0)).job_id
    assert [j.job_id for j in arm.jobs()] == [second, first]
    assert arm.jobs(include_finished=False) == []


def test_a_saved_pose_is_where_the_arm_was_listed_by_name_and_gone_back_to(braccio_client):
    arm = braccio_client
    arm.run(jobs.gripper(60))
    opened = list(arm.save_pose("opened").servo_deg)
    arm.run(jobs.gripper(0))
    arm.save_pose("closed")
    assert [p.name for p in arm.poses()] == ["closed", "opened"]
    arm.run(jobs.joint_move(opened))
    frame = next(arm.telemetry(rate_hz=20))
    assert list(frame.commanded_servo_deg) == pytest.approx(opened, abs=0.01)
    arm.delete_pose("closed")
    with pytest.raises(braccio.GatewayError) as e:
        arm.delete_pose("closed")
    assert e.value.code == api_pb2.POSE_NOT_FOUND
    assert [p.name for p in arm.poses()] == ["opened"]


def test_ping_echoes_and_stamps_the_gateways_wall_clock(braccio_client):
    before = time.time_ns()
    pong = braccio_client.ping(b"hello")
    after = time.time_ns()
    assert pong.payload == b"hello"
    assert before - 10**9 < pong.server_time_ns < after + 10**9


def test_the_gateway_stopping_is_a_disconnect_carrying_its_goodbye(braccio_gateway):
    arm = braccio.Client(braccio_gateway.host, braccio_gateway.port)
    assert braccio_gateway.stop() == 0
    with pytest.raises(braccio.Disconnected) as e:
        for _ in range(100):
            arm.ping()
            time.sleep(0.05)
    assert e.value.code == api_pb2.SHUTTING_DOWN
    assert e.value.goodbye.code == api_pb2.SHUTTING_DOWN
    assert not arm.connected
    arm.close()


def test_no_gateway_is_a_disconnect_that_says_where_it_looked():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, not listening: nothing answers there
        with pytest.raises(braccio.Disconnected, match=f"no gateway at 127.0.0.1:{port}"):
            braccio.Client("127.0.0.1", port, timeout=2)


def test_a_refused_hello_raises_its_error(tmp_path):
    # The gateway's Hello check through the client: a wrong protocol version cannot be sent by
    # Client, but a token can, so run a gateway that wants one.
    config = tmp_path / "token.yaml"
    config.write_text("auth:\n  token: secret\nlog:\n  level: warn\n")
    with braccio.GatewayProcess(config=config) as gateway:
        with pytest.raises(braccio.GatewayError) as e:
            braccio.Client(gateway.host, gateway.port, token="wrong")
        assert e.value.code == api_pb2.UNAUTHENTICATED
        assert e.value.field == "hello.token"
        with braccio.Client(gateway.host, gateway.port, token="secret") as ok:
            assert ok.welcome.protocol_version == 1
