// A dropped object, made honestly: nothing pushes the ball out of the gripper. The scenes
// assets/scenes/test-slips-out.yaml and test-slippery.yaml are the default one with a
// slippery, heavy ball, and the twin's scripted pick of the ball (the one the default scene's
// ball survives, see pick_place_test.cpp) loses it during the lift by friction and weight alone.

#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include "braccio/common/build_paths.hpp"
#include "braccio/sim/scripted_pick_place.hpp"
#include "braccio/sim/twin_world.hpp"

namespace braccio::sim {
namespace {

std::string scene_file(const std::string& name) {
  return (braccio::build_paths::scene().parent_path() / name).string();
}

bool held(GraspState g) { return g == GraspState::kHeld || g == GraspState::kSlipping; }

/// The scripted pick of the ball and its quarter turn, run in `scene`: the ball's grasp state
/// at every frame of the lift, its height when the lift ends, and the highest it got.
struct LiftRecord {
  std::vector<GraspState> lift;  // one per servo frame of "ball: lift"
  GraspState after_lift = GraspState::kFree;
  double z_after_lift = 0.0;
  double peak_z = 0.0;
  double lift_height = 0.0;  // the gripper's rise in the lift
  double rest_z = 0.0;       // the ball's centre at rest on the table
  GraspState end = GraspState::kFree;
};

LiftRecord run_pick(const std::string& scene_path) {
  const model::ArmModel arm = model::ArmModel::load(braccio::build_paths::urdf());
  const Scene scene = load_scene(scene_path);
  const ObjectSpec& spec = scene.object("ball");
  const auto script = plan_pick_place(arm, {task_for(spec, quarter_turn_target(spec))}, arm.home());
  LiftRecord r;
  EXPECT_TRUE(script) << script.error();
  if (!script) return r;
  r.lift_height = ScriptOptions{}.lift_height_m;
  r.rest_z = spec.half_height();
  TwinWorld world(arm, scene);
  std::size_t index = 0;
  while (scene.objects[index].name != "ball") ++index;
  bool lifting = false;
  for (std::size_t f = 0; f < script->setpoints.size(); ++f) {
    const std::string& phase = script->phase_at(static_cast<int>(f)).name;
    EXPECT_TRUE(world.command(script->setpoints[f])) << phase;
    const TwinState& s = world.advance_frame();
    EXPECT_TRUE(s.health.ok) << s.health.fault;
    const ObjectState& o = s.objects[index];
    r.peak_z = std::max(r.peak_z, o.X_WO.translation().z());
    if (phase == "ball: lift") {
      lifting = true;
      r.lift.push_back(o.grasp);
    } else if (lifting) {  // the first frame after the lift
      lifting = false;
      r.after_lift = o.grasp;
      r.z_after_lift = o.X_WO.translation().z();
    }
  }
  r.end = world.state().objects[index].grasp;
  return r;
}

std::string states(const std::vector<GraspState>& v) {
  std::string out;
  for (GraspState g : v) {
    const std::string name = to_string(g);
    if (out.empty() || out.substr(out.rfind(' ') + 1) != name) out += " " + name;
  }
  return out;
}

/// What the issue asks of a ball the gripper cannot hold: during the lift its grasp state goes
/// held or slipping, then dropped, or it is never held; either way it is not in the pads when
/// the lift ends, and it was never carried up.
void expect_lost_in_the_lift(const LiftRecord& r, std::size_t first_held, std::size_t dropped_at) {
  const bool never_held = first_held == r.lift.size();
  EXPECT_TRUE(never_held || dropped_at < r.lift.size())
      << "grasp states during the lift:" << states(r.lift);
  EXPECT_FALSE(held(r.after_lift)) << "still in the pads after the lift:" << states(r.lift);
  EXPECT_LT(r.z_after_lift - r.rest_z, 0.5 * r.lift_height) << r.z_after_lift;
  EXPECT_LT(r.peak_z - r.rest_z, 0.5 * r.lift_height) << r.peak_z;
  EXPECT_NE(r.end, GraspState::kHeld);
}

/// The first lift frame held or slipping, and the first dropped after it (r.lift.size(): none).
std::pair<std::size_t, std::size_t> held_then_dropped(const LiftRecord& r) {
  std::size_t first_held = r.lift.size(), dropped_at = r.lift.size();
  for (std::size_t k = 0; k < r.lift.size(); ++k) {
    if (held(r.lift[k]) && first_held == r.lift.size()) first_held = k;
    if (r.lift[k] == GraspState::kDropped && k > first_held && dropped_at == r.lift.size())
      dropped_at = k;
  }
  return {first_held, dropped_at};
}

TEST(Drop, ASlipperyBallSlipsOutOfThePadsDuringTheLiftAndIsDropped) {
  const LiftRecord r = run_pick(scene_file("test-slips-out.yaml"));
  ASSERT_FALSE(r.lift.empty()) << "the script has no lift";
  const auto [first_held, dropped_at] = held_then_dropped(r);
  expect_lost_in_the_lift(r, first_held, dropped_at);
  // This scene: off the table in the pads (slipping), then out of them, above the table.
  EXPECT_LT(first_held, r.lift.size()) << "never held:" << states(r.lift);
  EXPECT_LT(dropped_at, r.lift.size()) << "never dropped:" << states(r.lift);
  EXPECT_GT(r.peak_z - r.rest_z, 0.002) << "it never left the table";
}

TEST(Drop, ABallTooHeavyForItsFrictionIsNeverHeld) {
  const LiftRecord r = run_pick(scene_file("test-slippery.yaml"));
  ASSERT_FALSE(r.lift.empty()) << "the script has no lift";
  const auto [first_held, dropped_at] = held_then_dropped(r);
  expect_lost_in_the_lift(r, first_held, dropped_at);
  // This scene: the pads touch it and slide up it; it never leaves the table.
  EXPECT_EQ(first_held, r.lift.size()) << "held at some frame:" << states(r.lift);
  EXPECT_NE(std::find(r.lift.begin(), r.lift.end(), GraspState::kTouched), r.lift.end())
      << "the pads never touched it:" << states(r.lift);
  EXPECT_LT(r.peak_z - r.rest_z, 0.001) << r.peak_z;
}

// The same script on the default scene's ball: held all through the lift, so what the tests
// above see is the ball's doing, not the script's.
TEST(Drop, TheDefaultBallIsHeldThroughTheSameLift) {
  const LiftRecord r = run_pick(braccio::build_paths::scene());
  ASSERT_FALSE(r.lift.empty());
  for (std::size_t k = 0; k < r.lift.size(); ++k)
    EXPECT_NE(r.lift[k], GraspState::kDropped) << "frame " << k << ":" << states(r.lift);
  EXPECT_TRUE(held(r.after_lift)) << states(r.lift);
  EXPECT_GT(r.z_after_lift - r.rest_z, 0.9 * r.lift_height) << r.z_after_lift;
  // The checks the slippery balls pass fail on it, every one of them.
  const auto [first_held, dropped_at] = held_then_dropped(r);
  ::testing::TestPartResultArray failures;
  {
    ::testing::ScopedFakeTestPartResultReporter reporter(
        ::testing::ScopedFakeTestPartResultReporter::INTERCEPT_ONLY_CURRENT_THREAD, &failures);
    expect_lost_in_the_lift(r, first_held, dropped_at);
  }
  EXPECT_EQ(failures.size(), 4) << "of the 5 checks (its end state is free, not held)";
}

}  // namespace
}  // namespace braccio::sim
