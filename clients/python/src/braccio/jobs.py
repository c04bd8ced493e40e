"""JobSpec builders: the API's job kinds with Python arguments (points as (x, y, z) tuples in mm,
servo angles as sequences of six degrees). Anything left at 0 takes the gateway's default, as
api.proto says; the gateway checks every number and names the field at fault when it refuses."""

from __future__ import annotations

import warnings
from typing import Iterable, Sequence, Tuple, Union

from .v1 import api_pb2

Point = Union[Tuple[float, float, float], Sequence[float], "api_pb2.PointMm"]

_OBJECTS = {
    None: api_pb2.OBJECT_KIND_NONE,
    "none": api_pb2.OBJECT_KIND_NONE,
    "ball": api_pb2.OBJECT_KIND_BALL,
    "box": api_pb2.OBJECT_KIND_BOX,
}


def point(p: Point) -> "api_pb2.PointMm":
    if isinstance(p, api_pb2.PointMm):
        return p
    values = list(p)
    if len(values) != 3:
        raise ValueError(f"a point is (x_mm, y_mm, z_mm): expected 3 numbers, got {len(values)}")
    return api_pb2.PointMm(x_mm=values[0], y_mm=values[1], z_mm=values[2])


def object_kind(kind: Union[str, int, None]) -> int:
    """"ball", "box", "none" or None, or an ObjectKind value."""
    if isinstance(kind, int):
        return kind
    key = kind.lower() if isinstance(kind, str) else kind
    if key not in _OBJECTS:
        raise ValueError(f"object {kind!r}: give 'ball', 'box', 'none' (or None), or an ObjectKind")
    return _OBJECTS[key]


def _servo(angles: Sequence[float], what: str) -> list:
    values = list(angles)
    if len(values) != 6:
        raise ValueError(f"{what}: expected 6 servo angles (M1..M6, degrees), got {len(values)}")
    return values


def pick_place(
    pick: Point,
    place: Point,
    kind: Union[str, int, None] = None,
    *,
    speed_fraction: float = 0.0,
    approach_height_mm: float = 0.0,
    grip_servo_deg: float = 0.0,
    open_width_mm: float = 0.0,
    object_yaw_deg: Union[float, None] = None,
    label: str = "",
    **deprecated: Union[str, int, None],
) -> "api_pb2.JobSpec":
    """`kind`: the object picked, "ball", "box", "none"/None, or an ObjectKind (PickPlace.object).
    The keyword `object=` (which shadowed the builtin) still works, with a DeprecationWarning."""
    if deprecated:
        unknown = sorted(set(deprecated) - {"object"})
        if unknown:
            raise TypeError(f"pick_place() got an unexpected keyword argument {unknown[0]!r}")
        warnings.warn(
            "jobs.pick_place(object=...) is deprecated: give kind=... (or the third argument)",
            DeprecationWarning,
            stacklevel=2,
        )
        kind = deprecated["object"]
    spec = api_pb2.JobSpec(label=label)
    pp = spec.pick_place
    pp.SetInParent()  # the oneof is set even when every field is left at its default
    pp.pick.CopyFrom(point(pick))
    pp.place.CopyFrom(point(place))
    pp.object = object_kind(kind)
    pp.speed_fraction = speed_fraction
    pp.approach_height_mm = approach_height_mm
    pp.grip_servo_deg = grip_servo_deg
    pp.open_width_mm = open_width_mm
    if object_yaw_deg is not None:
        pp.object_yaw_deg = object_yaw_deg
    return spec


def trajectory(
    waypoints: Iterable[Point],
    *,
    max_speed_mm_s: float = 0.0,
    sample_step_mm: float = 0.0,
    wrist_roll_deg: float = 0.0,
    gripper_servo_deg: float = 0.0,
    speed_fraction: float = 0.0,
    label: str = "",
) -> "api_pb2.JobSpec":
    """A Cartesian path of the gripper centre through `waypoints` (mm)."""
    spec = api_pb2.JobSpec(label=label)
    t = spec.trajectory
    t.SetInParent()
    for w in waypoints:
        t.waypoints.append(point(w))
    t.max_speed_mm_s = max_speed_mm_s
    t.sample_step_mm = sample_step_mm
    t.wrist_roll_deg = wrist_roll_deg
    t.gripper_servo_deg = gripper_servo_deg
    t.speed_fraction = speed_fraction
    return spec


def joint_trajectory(
    waypoints: Iterable[Tuple[float, Sequence[float]]],
    *,
    speed_fraction: float = 0.0,
    label: str = "",
) -> "api_pb2.JobSpec":
    """Joint waypoints as (time_s, (M1..M6)); times count from the first waypoint."""
    spec = api_pb2.JobSpec(label=label)
    t = spec.trajectory
    t.SetInParent()
    for i, (time_s, angles) in enumerate(waypoints):
        t.joint_waypoints.append(
            api_pb2.JointWaypoint(
                time_s=time_s, servo_deg=_servo(angles, f"joint waypoint [{i}]")
            )
        )
    t.speed_fraction = speed_fraction
    return spec


def joint_move(
    servo_deg: Sequence[float], *, speed_fraction: float = 0.0, label: str = ""
) -> "api_pb2.JobSpec":
    spec = api_pb2.JobSpec(label=label)
    spec.joint_move.SetInParent()
    spec.joint_move.servo_deg.extend(_servo(servo_deg, "joint_move"))
    spec.joint_move.speed_fraction = speed_fraction
    return spec


def home(*, speed_fraction: float = 0.0, label: str = "") -> "api_pb2.JobSpec":
    spec = api_pb2.JobSpec(label=label)
    spec.home.SetInParent()
    spec.home.speed_fraction = speed_fraction
    return spec


def gripper(
    opening_mm: float, *, speed_fraction: float = 0.0, label: str = ""
) -> "api_pb2.JobSpec":
    spec = api_pb2.JobSpec(label=label)
    spec.gripper.SetInParent()
    spec.gripper.opening_mm = opening_mm
    spec.gripper.speed_fraction = speed_fraction
    return spec


FINAL_STATES = frozenset(
    {
        api_pb2.JOB_STATE_SUCCEEDED,
        api_pb2.JOB_STATE_FAILED,
        api_pb2.JOB_STATE_CANCELLED,
        api_pb2.JOB_STATE_REJECTED,
        api_pb2.JOB_STATE_INTERRUPTED,
    }
)


def is_final(state: int) -> bool:
    """True for SUCCEEDED, FAILED, CANCELLED, REJECTED, INTERRUPTED: final, it won't change."""
    return state in FINAL_STATES
