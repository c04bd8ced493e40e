"""Python client for the Braccio Twin gateway (proto/braccio/v1/api.proto).

    import braccio
    from braccio import jobs

    with braccio.Client("127.0.0.1", 7447) as arm:
        job = arm.run(jobs.pick_place((-130, -130, 20), (-130, 130, 20), "ball"))

braccio.Client is blocking, braccio.AsyncClient the same for asyncio; braccio.jobs builds job
specs; braccio.v1.api_pb2 holds the API's messages (with type stubs) and braccio.JobState,
braccio.ErrorCode and the API's other enums are IntEnums of their values; braccio.errors what is
raised; braccio.find_object an object in a telemetry frame, measured. The pytest plugin (braccio.pytest) gives tests a
gateway on the twin or any other backend: the `braccio_client` fixture.
"""

from . import jobs
from .aio import AsyncClient
from .cell import NotMeasured, find_object
from .client import Client
from .errors import (
    BraccioError,
    ClientTimeout,
    Disconnected,
    GatewayError,
    JobFailed,
    JobRejected,
)
from .gateway import GatewayProcess
from .v1 import api_pb2
from .v1.enums import BackendKind, ErrorCode, GraspState, JobState, ObjectKind, Role

__all__ = [
    "AsyncClient",
    "BackendKind",
    "BraccioError",
    "Client",
    "ClientTimeout",
    "Disconnected",
    "ErrorCode",
    "GatewayError",
    "GatewayProcess",
    "GraspState",
    "JobFailed",
    "JobRejected",
    "JobState",
    "NotMeasured",
    "ObjectKind",
    "Role",
    "api_pb2",
    "find_object",
    "jobs",
]
