"""braccio.AsyncClient against a real gateway: the same calls as coroutines, several in flight
at once on one connection."""

import asyncio

import pytest

import braccio
from braccio import jobs
from braccio.v1 import api_pb2


def test_jobs_events_telemetry_and_errors_through_asyncio(braccio_gateway):
    async def main():
        async with await braccio.AsyncClient.connect(
            braccio_gateway.host, braccio_gateway.port, name="async"
        ) as arm:
            assert arm.welcome.backend == api_pb2.BACKEND_KIND_TWIN
            # Requests in flight together are each answered with their own reply.
            pongs = await asyncio.gather(*(arm.ping(bytes([i])) for i in range(20)))
            assert [p.payload for p in pongs] == [bytes([i]) for i in range(20)]

            events = []
            job = await arm.run(jobs.gripper(60), on_event=events.append)
            assert job.state == api_pb2.JOB_STATE_SUCCEEDED
            assert [e.job.state for e in events][0] == api_pb2.JOB_STATE_QUEUED
            assert events[-1].job.state == api_pb2.JOB_STATE_SUCCEEDED
            running = [e.job.phase for e in events if e.job.state == api_pb2.JOB_STATE_RUNNING]
            assert running == ["open"]

            with pytest.raises(braccio.JobRejected) as e:
                await arm.submit(jobs.joint_move([400, 90, 90, 90, 90, 73]))
            assert e.value.code == api_pb2.INVALID_ARGUMENT
            assert e.value.field.startswith("joint_move.servo_deg")

            seqs = []
            async for frame in arm.telemetry(rate_hz=50):
                seqs.append(frame.seq)
                if len(seqs) == 10:
                    break
            assert seqs == list(range(seqs[0], seqs[0] + 10))

            with pytest.raises(braccio.GatewayError) as e:
                await arm.get_job(424242)
            assert e.value.code == api_pb2.JOB_NOT_FOUND
        assert not arm.connected

    asyncio.run(main())


def test_an_async_wait_ends_with_a_disconnect_when_the_gateway_stops(braccio_gateway):
    async def main():
        arm = await braccio.AsyncClient.connect(braccio_gateway.host, braccio_gateway.port)
        job_id = await arm.submit(jobs.joint_move([20, 60, 120, 60, 90, 73], speed_fraction=0.02))
        waiting = asyncio.ensure_future(arm.wait(job_id, timeout=30))
        await asyncio.sleep(0.2)
        await asyncio.get_running_loop().run_in_executor(None, braccio_gateway.stop)
        job = await waiting  # the job's last event (SHUTTING_DOWN) comes before the Goodbye
        assert (job.state, job.error.code) == (api_pb2.JOB_STATE_FAILED, api_pb2.SHUTTING_DOWN)
        with pytest.raises(braccio.Disconnected) as e:
            for _ in range(100):
                await arm.ping()
                await asyncio.sleep(0.05)
        assert e.value.goodbye.code == api_pb2.SHUTTING_DOWN
        await arm.close()

    asyncio.run(main())
