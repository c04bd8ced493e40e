"""An example to copy into your own project: your program's pick and place, tested against the
Braccio twin, then the same tests against the firmware in the emulator, before it moves the
real arm.

    pip install ./clients/python            # in a venv made with --system-site-packages
    pytest examples/ --braccio-gateway build/default/gateway/braccio-gateway
    pytest examples/ --braccio-backends twin,mega-sim,mega-physics    # each test on each

The plugin (installed with the package) gives each test a fresh gateway, on the twin running as
fast as the CPU allows unless told another backend, and `braccio_client`, a braccio.Client
connected to it. Where the ball ended is measured on the twin and on the firmware in the loop
(mega-physics); mega-sim only predicts it, so that test is skipped there and says why.
"""

import math

import pytest

import braccio
from braccio import jobs


def my_program(arm: braccio.Client, place_xy):
    """What you want to test: here, put the ball at place_xy, at the servos' full rated speed."""
    ball = next(o for o in arm.welcome.scene_objects if o.name == "ball")
    pick = (ball.pose.x_mm, ball.pose.y_mm, ball.pick_z_mm)
    place = (place_xy[0], place_xy[1], ball.pick_z_mm)
    return arm.run(jobs.pick_place(pick, place, "ball", speed_fraction=1.0), timeout=60)


@pytest.mark.braccio_needs("object_poses", "grasp_state")
def test_the_ball_ends_where_my_program_puts_it(braccio_client):
    job = my_program(braccio_client, (-130, 130))
    assert job.state == braccio.JobState.SUCCEEDED

    frame = next(braccio_client.telemetry(rate_hz=10))
    ball = braccio.find_object(frame, "ball")  # measured: a prediction would fail the test
    assert math.hypot(ball.pose.x_mm + 130, ball.pose.y_mm - 130) < 5, ball.pose
    assert ball.grasp == braccio.GraspState.FREE  # put down, not still in the hand


def test_a_place_out_of_reach_is_refused_before_anything_moves(braccio_client):
    with pytest.raises(braccio.JobRejected) as refused:
        my_program(braccio_client, (450, 0))
    assert refused.value.code == braccio.ErrorCode.OUTSIDE_WORKSPACE
    assert refused.value.field == "pick_place.place"
