// Faults on demand in the twin (TwinWorld::stall_servo, set_object_friction, clear_faults): a
// stalled servo stays where it was whatever it is commanded, and follows again once cleared; a
// held ball whose friction is lowered slips out of the pads and is dropped; bad arguments are
// refused and change nothing.

#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <string>

#include "braccio/common/build_paths.hpp"
#include "braccio/model/units.hpp"
#include "braccio/sim/scripted_pick_place.hpp"
#include "braccio/sim/twin_world.hpp"

namespace braccio::sim {
namespace {

using model::deg_to_rad;

const model::ArmModel& arm() {
  static const model::ArmModel m = model::ArmModel::load(braccio::build_paths::urdf());
  return m;
}
const Scene& scene() {
  static const Scene s = load_scene(braccio::build_paths::scene());
  return s;
}

TEST(TwinFaults, AStalledServoStaysWhereItIsWhateverItIsCommandedUntilCleared) {
  TwinWorld world(arm(), scene());
  model::JointPositions q = arm().home();
  q[model::kShoulder] += deg_to_rad(30);
  q[model::kBase] += deg_to_rad(20);
  ASSERT_TRUE(world.command(q));
  world.run_for(0.1);  // on its way: M2 moving
  const double stalled_at = world.state().measured[model::kShoulder];
  ASSERT_GT(std::abs(world.state().measured_velocity[model::kShoulder]), 0.5) << "not moving";
  ASSERT_TRUE(world.stall_servo(model::kShoulder));
  EXPECT_TRUE(world.servo_stalled(model::kShoulder));
  EXPECT_FALSE(world.servo_stalled(model::kBase));
  world.run_for(0.5);
  const double stopped_at = world.state().measured[model::kShoulder];
  world.run_for(1.5);
  TwinState s = world.state();
  ASSERT_TRUE(s.health.ok) << s.health.fault;
  // Stopped where it was (within what one step's motor impulse takes to brake it), and there it
  // stays, far from the commanded 30 degrees.
  EXPECT_NEAR(stopped_at, stalled_at, deg_to_rad(1.0));
  EXPECT_NEAR(s.measured[model::kShoulder], stopped_at, deg_to_rad(0.1));
  EXPECT_NEAR(s.commanded[model::kShoulder], q[model::kShoulder], 1e-12);
  EXPECT_GT(std::abs(s.measured[model::kShoulder] - q[model::kShoulder]), deg_to_rad(10));
  // The other servos go on following.
  EXPECT_NEAR(s.measured[model::kBase], q[model::kBase], deg_to_rad(0.2));
  // A new command does not move it either.
  model::JointPositions back = q;
  back[model::kShoulder] = arm().home()[model::kShoulder] - deg_to_rad(10);
  ASSERT_TRUE(world.command(back));
  world.run_for(1.0);
  EXPECT_NEAR(world.state().measured[model::kShoulder], stopped_at, deg_to_rad(0.1));

  world.clear_faults();
  EXPECT_FALSE(world.servo_stalled(model::kShoulder));
  world.run_for(2.0);
  s = world.state();
  EXPECT_NEAR(s.measured[model::kShoulder], back[model::kShoulder], deg_to_rad(0.2));
}

TEST(TwinFaults, AStalledGripperStaysShutWhileCommandedOpen) {
  TwinWorld world(arm(), scene());
  const double opening = world.state().gripper_opening_m;
  ASSERT_TRUE(world.stall_servo(model::kGripper));
  model::JointPositions q = arm().home();
  q[model::kGripper] = arm().upper_limits()[model::kGripper];
  ASSERT_TRUE(world.command(q));
  world.run_for(1.0);
  EXPECT_NEAR(world.state().gripper_opening_m, opening, 0.0005);
  world.clear_faults();
  world.run_for(1.0);
  EXPECT_GT(std::abs(world.state().gripper_opening_m - opening), 0.005);
}

TEST(TwinFaults, RefusesAServoOutsideM1ToM6AndABadFrictionOrObject) {
  TwinWorld world(arm(), scene());
  for (int bad : {-1, 6}) {
    auto r = world.stall_servo(bad);
    ASSERT_FALSE(r);
    EXPECT_EQ(r.error().reason, CommandRefusal::Reason::kOutOfRange);
    EXPECT_NE(r.error().message.find("0..5"), std::string::npos) << r.error().message;
  }
  for (double bad : {-0.1, 1.5, std::nan("")}) {
    auto r = world.set_object_friction("ball", bad);
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message.find("0..1"), std::string::npos) << r.error().message;
  }
  auto r = world.set_object_friction("anvil", 0.1);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().reason, CommandRefusal::Reason::kUnknownObject);
}

// The scripted pick of the ball, its friction lowered once the lift has begun (held in the
// pads): the ball slips out and is dropped, never reaching the lift's height. The same script
// with the scene's friction carries it (drop_test.cpp's TheDefaultBallIsHeldThroughTheSameLift).
struct LiftOutcome {
  bool held_in_lift = false;
  bool dropped = false;
  double end_z = 0.0;
  double rest_z = 0.0;
};

LiftOutcome pick_with_friction_at_lift(std::optional<double> friction) {
  const ObjectSpec& spec = scene().object("ball");
  const auto script =
      plan_pick_place(arm(), {task_for(spec, quarter_turn_target(spec))}, arm().home());
  EXPECT_TRUE(script) << script.error();
  LiftOutcome out;
  out.rest_z = spec.half_height();
  if (!script) return out;
  TwinWorld world(arm(), scene());
  std::size_t ball = 0;
  while (scene().objects[ball].name != "ball") ++ball;
  int lift_frames = 0;
  for (std::size_t f = 0; f < script->setpoints.size(); ++f) {
    const std::string& phase = script->phase_at(static_cast<int>(f)).name;
    EXPECT_TRUE(world.command(script->setpoints[f])) << phase;
    const TwinState& s = world.advance_frame();
    const GraspState g = s.objects[ball].grasp;
    if (phase == "ball: lift") {
      if (g == GraspState::kHeld) out.held_in_lift = true;
      if (++lift_frames == 60 && friction) {
        EXPECT_TRUE(world.set_object_friction("ball", *friction));
      }
    }
    if (g == GraspState::kDropped) out.dropped = true;
    if (phase == "ball: carry") break;
  }
  out.end_z = world.state().objects[ball].X_WO.translation().z();
  return out;
}

TEST(TwinFaults, AHeldBallWhoseFrictionIsLoweredSlipsOutAndIsDropped) {
  const LiftOutcome slipped = pick_with_friction_at_lift(0.02);
  EXPECT_TRUE(slipped.held_in_lift);
  EXPECT_TRUE(slipped.dropped);
  EXPECT_LT(slipped.end_z - slipped.rest_z, 0.01) << "still up in the pads";
  const LiftOutcome kept = pick_with_friction_at_lift(std::nullopt);
  EXPECT_TRUE(kept.held_in_lift);
  EXPECT_FALSE(kept.dropped);
  EXPECT_GT(kept.end_z - kept.rest_z, 0.05);
}

TEST(TwinFaults, ClearGivesTheObjectItsFrictionBack) {
  const ObjectSpec& spec = scene().object("ball");
  const auto script =
      plan_pick_place(arm(), {task_for(spec, quarter_turn_target(spec))}, arm().home());
  ASSERT_TRUE(script) << script.error();
  TwinWorld world(arm(), scene());
  ASSERT_TRUE(world.set_object_friction("ball", 0.02));
  world.clear_faults();  // before the grasp: the scene's friction holds it through the lift
  std::size_t ball = 0;
  while (scene().objects[ball].name != "ball") ++ball;
  bool dropped = false;
  for (std::size_t f = 0; f < script->setpoints.size(); ++f) {
    if (script->phase_at(static_cast<int>(f)).name == "ball: carry") break;
    ASSERT_TRUE(world.command(script->setpoints[f]));
    dropped |= world.advance_frame().objects[ball].grasp == GraspState::kDropped;
  }
  EXPECT_FALSE(dropped);
  EXPECT_GT(world.state().objects[ball].X_WO.translation().z() - spec.half_height(), 0.05);
}

}  // namespace
}  // namespace braccio::sim
