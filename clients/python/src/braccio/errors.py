"""What the clients raise. Every error carries the API's code (an ErrorCode value: 0,
ERROR_CODE_UNSPECIFIED, for a failure of the connection rather than an answer of the gateway),
its message for a person, and the field at fault ("pick_place.pick.x_mm", or "")."""

from __future__ import annotations

from typing import Optional

from .v1 import api_pb2


def code_name(code: int) -> str:
    """"UNREACHABLE" for 9; the number itself for a code this client does not know."""
    try:
        return api_pb2.ErrorCode.Name(code)
    except ValueError:
        return str(code)


class BraccioError(Exception):
    def __init__(self, code: int, message: str, field: str = ""):
        super().__init__(message)
        self.code = code
        self.message = message
        self.field = field

    @classmethod
    def from_proto(cls, error: "api_pb2.Error", **extra) -> "BraccioError":
        return cls(error.code, error.message, error.field, **extra)

    @property
    def code_name(self) -> str:
        return code_name(self.code)

    def __str__(self) -> str:
        head = f"{self.code_name}: " if self.code else ""
        tail = f" (field {self.field})" if self.field else ""
        return f"{head}{self.message}{tail}"


class GatewayError(BraccioError):
    """The gateway answered a request with an Error."""


class JobRejected(GatewayError):
    """SubmitJob answered REJECTED: the job was never queued. `reply` is the SubmitJobReply."""

    def __init__(self, code, message, field="", reply: Optional["api_pb2.SubmitJobReply"] = None):
        super().__init__(code, message, field)
        self.reply = reply


class JobFailed(GatewayError):
    """A job ended other than SUCCEEDED (FAILED or CANCELLED); `job` is its final record."""

    def __init__(self, code, message, field="", job: Optional["api_pb2.Job"] = None):
        super().__init__(code, message, field)
        self.job = job

    def __str__(self) -> str:
        if self.job is None:
            return super().__str__()
        state = api_pb2.JobState.Name(self.job.state).removeprefix("JOB_STATE_")
        return f"job {self.job.job_id} {state} in '{self.job.phase}': {super().__str__()}"


class Disconnected(BraccioError):
    """The connection ended. `goodbye` is the gateway's Goodbye reason (an api_pb2.Error) when it
    said why; code and message are the Goodbye's then."""

    def __init__(self, code, message, field="", goodbye: Optional["api_pb2.Error"] = None):
        super().__init__(code, message, field)
        self.goodbye = goodbye


class ClientTimeout(BraccioError, TimeoutError):
    """Nothing came within the time allowed (the connection may still be fine)."""

    def __init__(self, message: str):
        super().__init__(api_pb2.ERROR_CODE_UNSPECIFIED, message)
