"""The cell's objects in a telemetry frame, measured or predicted.

On the twin and the firmware in the loop the objects' poses and grasps are measured; on a Mega
with its shadow twin they are predicted (ObjectTelemetry.predicted): where the ball should be if
the arm did what it was told. A test that checks where the ball ended needs a measurement, so
find_object() refuses a prediction unless told it will do."""

from __future__ import annotations

from .v1 import api_pb2


class NotMeasured(AssertionError):
    """The frame's value is a prediction where a measurement was asked for; the message says
    which object and how to skip the test where the backend cannot measure it."""


def find_object(frame: "api_pb2.Telemetry", name: str, measured: bool = True
                ) -> "api_pb2.ObjectTelemetry":
    """The object `name` in `frame`. measured=True (the default) raises NotMeasured if the
    backend only predicts it, so that a test cannot pass on a prediction by mistake."""
    for obj in frame.objects:
        if obj.name == name:
            if measured and obj.predicted:
                raise NotMeasured(
                    f"{name}'s pose and grasp in this frame are predicted by the shadow twin "
                    "(ObjectTelemetry.predicted), not measured: mark the test "
                    "@pytest.mark.braccio_needs('object_poses') to skip it where the backend "
                    "cannot measure them, or pass measured=False if a prediction will do"
                )
            return obj
    names = ", ".join(o.name for o in frame.objects) or "none"
    raise LookupError(
        f"no object named {name!r} in the telemetry frame (its objects: {names}); a backend "
        "with nothing behind it reports none"
    )
