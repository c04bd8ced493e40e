// An example to copy into your own project: your program's pick and place, tested against the
// Braccio twin before it moves the real arm, then the same tests on the firmware in the emulator.
//
//   BRACCIO_GATEWAY=build/default/gateway/braccio-gateway ./pick_place_test
//   BRACCIO_BACKENDS=twin,mega-sim,mega-physics ./pick_place_test
//
// braccio::testing::GatewayTest gives each test a fresh gateway on its backend (the twin at full
// speed) and client(), a braccio::Client connected to it. Link braccio::client and
// GTest::gtest_main. The Python twin of this file: clients/python/examples/test_pick_and_place.py.

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <thread>

#include "braccio/client/client.hpp"
#include "braccio/client/testing.hpp"

using namespace std::chrono_literals;
namespace v1 = braccio::v1;

namespace {

// What you want to test: your program. Here it puts the ball at (x, y) on the table.
struct Outcome {
  v1::SubmitJobReply reply;    // REJECTED: reply.error() says why, and nothing moved
  std::optional<v1::Job> job;  // the job at its end, if it was accepted
};

Outcome put_the_ball_at(braccio::Client& arm, double x_mm, double y_mm) {
  // Where the ball rests when the gateway starts, and the gripper's height to grasp it at.
  const v1::SceneObject* ball = nullptr;
  for (const auto& o : arm.welcome().scene_objects()) {
    if (o.name() == "ball") ball = &o;
  }
  if (ball == nullptr) throw std::runtime_error("the gateway's scene has no ball");

  v1::JobSpec spec;
  spec.set_label("put the ball down");
  v1::PickPlace* pick_place = spec.mutable_pick_place();
  pick_place->mutable_pick()->set_x_mm(ball->pose().x_mm());
  pick_place->mutable_pick()->set_y_mm(ball->pose().y_mm());
  pick_place->mutable_pick()->set_z_mm(ball->pick_z_mm());
  pick_place->mutable_place()->set_x_mm(x_mm);
  pick_place->mutable_place()->set_y_mm(y_mm);
  pick_place->mutable_place()->set_z_mm(ball->pick_z_mm());
  pick_place->set_object(v1::OBJECT_KIND_BALL);

  Outcome out;
  out.reply = arm.submit(spec);
  if (out.reply.state() != v1::JOB_STATE_REJECTED)
    out.job = arm.wait_job(out.reply.job_id(), 120s);  // the emulator runs on the wall clock
  return out;
}

class PickPlace : public braccio::testing::GatewayTest {};

TEST_P(PickPlace, TheBallIsPutDownWhereMyProgramSays) {
  const Outcome out = put_the_ball_at(client(), -130, 130);
  ASSERT_EQ(out.reply.state(), v1::JOB_STATE_QUEUED) << out.reply.error().message();
  ASSERT_TRUE(out.job);
  EXPECT_EQ(out.job->state(), v1::JOB_STATE_SUCCEEDED) << out.job->error().message();
}

TEST_P(PickPlace, APlaceOutOfReachIsRefusedBeforeAnythingMoves) {
  const Outcome out = put_the_ball_at(client(), 450, 0);
  EXPECT_EQ(out.reply.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(out.reply.error().code(), v1::OUTSIDE_WORKSPACE) << out.reply.error().message();
  EXPECT_EQ(out.reply.error().field(), "pick_place.place");
  EXPECT_FALSE(out.job);
}

TEST_P(PickPlace, TheBallEndsWhereItWasPut) {
  // Only a backend that sees the objects can say where the ball is (the twin; the firmware with
  // the twin's physics behind it): elsewhere this test is skipped, saying why.
  BRACCIO_NEEDS(object_poses);
  const Outcome out = put_the_ball_at(client(), -130, 130);
  ASSERT_TRUE(out.job) << out.reply.error().message();
  ASSERT_EQ(out.job->state(), v1::JOB_STATE_SUCCEEDED) << out.job->error().message();

  client().subscribe(10);
  std::this_thread::sleep_for(300ms);  // let it settle on the table
  client().next_telemetry(0ms);
  const std::optional<v1::Telemetry> frame = client().next_telemetry(2s);
  ASSERT_TRUE(frame) << "no telemetry within 2 s";
  const v1::ObjectTelemetry* ball = nullptr;
  for (const auto& o : frame->objects()) {
    if (o.name() == "ball") ball = &o;
  }
  ASSERT_NE(ball, nullptr) << frame->DebugString();
  EXPECT_LT(std::hypot(ball->pose().x_mm() + 130, ball->pose().y_mm() - 130), 5.0)
      << ball->pose().DebugString();
  if (client().welcome().capabilities().grasp_state()) {
    EXPECT_EQ(ball->grasp(), v1::GRASP_STATE_FREE);  // put down, not still in the hand
  }
}

BRACCIO_INSTANTIATE_BACKENDS(PickPlace);

}  // namespace
