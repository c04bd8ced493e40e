"""The JobSpec builders set the oneof even when every field is at its default, and refuse
arguments of the wrong shape with what is expected."""

import pytest

from braccio import jobs
from braccio.v1 import api_pb2


def test_every_builder_sets_its_kind_with_defaults_only():
    assert jobs.home().WhichOneof("kind") == "home"
    assert jobs.gripper(0).WhichOneof("kind") == "gripper"
    assert jobs.joint_move([90, 90, 90, 90, 90, 73]).WhichOneof("kind") == "joint_move"
    assert jobs.pick_place((0, 0, 0), (0, 0, 0)).WhichOneof("kind") == "pick_place"
    assert jobs.trajectory([]).WhichOneof("kind") == "trajectory"


def test_pick_place_maps_points_objects_and_options():
    spec = jobs.pick_place((-130, -130, 20), (-130, 130, 20), "ball", speed_fraction=0.5,
                           object_yaw_deg=0.0, label="mine")
    assert spec.label == "mine"
    pp = spec.pick_place
    assert (pp.pick.x_mm, pp.pick.y_mm, pp.pick.z_mm) == (-130, -130, 20)
    assert pp.object == api_pb2.OBJECT_KIND_BALL
    assert pp.speed_fraction == 0.5
    assert pp.HasField("object_yaw_deg")
    assert not jobs.pick_place((0, 0, 0), (0, 0, 0)).pick_place.HasField("object_yaw_deg")
    assert jobs.pick_place((0, 0, 0), (0, 0, 0), "BOX").pick_place.object == api_pb2.OBJECT_KIND_BOX


def test_wrong_shapes_are_refused_naming_what_is_expected():
    with pytest.raises(ValueError, match="expected 6 servo angles"):
        jobs.joint_move([90, 90])
    with pytest.raises(ValueError, match="expected 3 numbers"):
        jobs.pick_place((1, 2), (0, 0, 0))
    with pytest.raises(ValueError, match="'ball', 'box', 'none'"):
        jobs.pick_place((0, 0, 0), (0, 0, 0), "cup")
    with pytest.raises(ValueError, match=r"joint waypoint \[1\]"):
        jobs.joint_trajectory([(0, [90] * 6), (1, [90] * 5)])


def test_final_states():
    assert jobs.is_final(api_pb2.JOB_STATE_SUCCEEDED)
    assert jobs.is_final(api_pb2.JOB_STATE_REJECTED)
    assert not jobs.is_final(api_pb2.JOB_STATE_RUNNING)
    assert not jobs.is_final(api_pb2.JOB_STATE_QUEUED)
