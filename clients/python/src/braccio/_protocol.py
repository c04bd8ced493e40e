"""What both clients send and how they read the answers: one ClientMessage per call with the
ServerMessage body it must be answered with; an Error body raises GatewayError."""

from __future__ import annotations

import time
from typing import Tuple

from .errors import Disconnected, GatewayError, JobFailed, JobRejected
from .v1 import api_pb2

PROTOCOL_VERSION = 1
DEFAULT_PORT = 7447

Request = Tuple["api_pb2.ClientMessage", str]


def hello(client_name: str, token: str) -> Request:
    m = api_pb2.ClientMessage()
    m.hello.client_name = client_name
    m.hello.token = token
    m.hello.protocol_version = PROTOCOL_VERSION
    return m, "welcome"


def submit(spec: "api_pb2.JobSpec") -> Request:
    if not isinstance(spec, api_pb2.JobSpec):
        raise TypeError(
            f"submit takes an api_pb2.JobSpec (see braccio.jobs), not {type(spec).__name__}"
        )
    m = api_pb2.ClientMessage()
    m.submit_job.spec.CopyFrom(spec)
    return m, "submit_job_reply"


def cancel(job_id: int) -> Request:
    m = api_pb2.ClientMessage()
    m.cancel_job.job_id = job_id
    return m, "job"


def get_job(job_id: int) -> Request:
    m = api_pb2.ClientMessage()
    m.get_job.job_id = job_id
    return m, "job"


def list_jobs(include_finished: bool, max_jobs: int) -> Request:
    m = api_pb2.ClientMessage()
    m.list_jobs.include_finished = include_finished
    m.list_jobs.max_jobs = max_jobs
    return m, "job_list"


def save_pose(name: str) -> Request:
    m = api_pb2.ClientMessage()
    m.save_pose.name = name
    return m, "pose"


def list_poses() -> Request:
    m = api_pb2.ClientMessage()
    m.list_poses.SetInParent()
    return m, "pose_list"


def delete_pose(name: str) -> Request:
    m = api_pb2.ClientMessage()
    m.delete_pose.name = name
    return m, "ack"


def estop(reason: str) -> Request:
    m = api_pb2.ClientMessage()
    m.estop.reason = reason
    return m, "ack"


def reset_estop() -> Request:
    m = api_pb2.ClientMessage()
    m.reset_estop.SetInParent()
    return m, "ack"


def subscribe(rate_hz: int) -> Request:
    m = api_pb2.ClientMessage()
    m.subscribe.rate_hz = rate_hz
    return m, "ack"


def unsubscribe() -> Request:
    m = api_pb2.ClientMessage()
    m.unsubscribe.SetInParent()
    return m, "ack"


def ping(payload: bytes) -> Request:
    m = api_pb2.ClientMessage()
    m.ping.payload = payload
    m.ping.client_time_ns = time.time_ns()
    return m, "pong"


FAULT_KINDS = {
    "silence": api_pb2.FAULT_KIND_LINK_SILENCE,
    "noise": api_pb2.FAULT_KIND_LINK_NOISE,
    "stall": api_pb2.FAULT_KIND_SERVO_STALL,
    "slip": api_pb2.FAULT_KIND_OBJECT_SLIP,
    "clear": api_pb2.FAULT_KIND_CLEAR,
}


def inject_fault(kind, **fields) -> Request:
    """kind: a name of FAULT_KINDS or an api_pb2.FaultKind; fields: InjectFault's (duration_ms,
    corrupt_rate, drop_rate, channel, object, friction)."""
    m = api_pb2.ClientMessage()
    if isinstance(kind, str):
        if kind not in FAULT_KINDS:
            raise ValueError(
                f"fault kind {kind!r}: expected one of {', '.join(FAULT_KINDS)} (or a FaultKind)"
            )
        kind = FAULT_KINDS[kind]
    m.inject_fault.kind = kind
    for name, value in fields.items():
        if name not in ("duration_ms", "corrupt_rate", "drop_rate", "channel", "object",
                        "friction"):
            raise TypeError(f"inject_fault: no field {name!r} in InjectFault")
        setattr(m.inject_fault, name, value)
    return m, "ack"


def body_of(answer: "api_pb2.ServerMessage", expected: str):
    """The answer's body if it is `expected`; raises GatewayError for an Error answer."""
    kind = answer.WhichOneof("body")
    if kind == "error":
        raise GatewayError.from_proto(answer.error)
    if kind != expected:
        raise GatewayError(
            api_pb2.ERROR_CODE_UNSPECIFIED,
            f"the gateway answered with {kind or 'an empty message'} where {expected} was due",
        )
    return getattr(answer, expected)


def accepted_job_id(reply: "api_pb2.SubmitJobReply") -> int:
    if reply.state == api_pb2.JOB_STATE_REJECTED:
        raise JobRejected.from_proto(reply.error, reply=reply)
    return reply.job_id


def checked(job: "api_pb2.Job") -> "api_pb2.Job":
    """The job if it SUCCEEDED; JobFailed carrying its error otherwise."""
    if job.state != api_pb2.JOB_STATE_SUCCEEDED:
        raise JobFailed.from_proto(job.error, job=job)
    return job


def disconnected(goodbye, why: str) -> Disconnected:
    if goodbye is not None:
        return Disconnected(
            goodbye.code, f"disconnected by the gateway: {goodbye.message}", goodbye.field,
            goodbye=goodbye,
        )
    return Disconnected(api_pb2.ERROR_CODE_UNSPECIFIED, why)

