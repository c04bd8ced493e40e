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


def test_the_object_keyword_still_works_with_a_deprecation_warning():
    with pytest.warns(DeprecationWarning, match="kind="):
        spec = jobs.pick_place((0, 0, 0), (0, 0, 0), object="ball")
    assert spec.pick_place.object == api_pb2.OBJECT_KIND_BALL
    assert jobs.pick_place((0, 0, 0), (0, 0, 0), kind="box").pick_place.object == api_pb2.OBJECT_KIND_BOX
    with pytest.raises(TypeError, match="'objekt'"):
        jobs.pick_place((0, 0, 0), (0, 0, 0), objekt="ball")


def test_every_enum_of_the_api_is_an_int_enum_of_its_values_without_its_prefix():
    import braccio
    from braccio.v1 import enums

    for descriptor in api_pb2.DESCRIPTOR.enum_types_by_name.values():
        python_enum = getattr(enums, descriptor.name)
        assert [m.value for m in python_enum] == [v.number for v in descriptor.values]
    assert braccio.JobState.SUCCEEDED == api_pb2.JOB_STATE_SUCCEEDED
    assert braccio.JobState(api_pb2.JOB_STATE_FAILED).name == "FAILED"
    assert braccio.ErrorCode.OUTSIDE_WORKSPACE == api_pb2.OUTSIDE_WORKSPACE
    assert braccio.ErrorCode.UNSPECIFIED == api_pb2.ERROR_CODE_UNSPECIFIED
    assert braccio.GraspState.FREE == api_pb2.GRASP_STATE_FREE


def test_the_package_is_typed_and_its_messages_have_stubs():
    from importlib import resources

    package = resources.files("braccio")
    assert package.joinpath("py.typed").is_file()
    stubs = package.joinpath("v1", "api_pb2.pyi").read_text()
    assert "class Job(_message.Message)" in stubs
    assert "job_id: int" in stubs
