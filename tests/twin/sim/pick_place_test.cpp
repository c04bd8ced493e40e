// Grasping by contact: the ball and the box are each grasped, lifted 80 mm, carried through a
// 90-degree base turn at full servo speed and put down; and objects left alone stay put.

#include <gtest/gtest.h>

#include <cmath>
#include <ostream>
#include <string>

#include "braccio/common/build_paths.hpp"
#include "braccio/model/units.hpp"
#include "braccio/sim/scripted_pick_place.hpp"
#include "braccio/sim/twin_world.hpp"

namespace braccio::sim {
namespace {

using model::deg_to_rad;

struct PickPlaceCase {
  std::string object;
  double turn_sign;      // the base turns +90 or -90 degrees
  double grasp_raise_m;  // grasp above the centre (the box: fingertips over the floor guard)
};

void PrintTo(const PickPlaceCase& c, std::ostream* os) { *os << c.object; }

class PickPlaceTest : public ::testing::TestWithParam<PickPlaceCase> {};

TEST_P(PickPlaceTest, GraspedLiftedCarriedThroughAQuarterTurnAndPutDown) {
  const PickPlaceCase& c = GetParam();
  const model::ArmModel arm = model::ArmModel::load(braccio::build_paths::urdf());
  const Scene scene = load_scene(braccio::build_paths::scene());
  const ObjectSpec& spec = scene.object(c.object);
  const Eigen::Vector3d start = spec.X_WO.translation();
  const Eigen::Vector2d target(-c.turn_sign * start.y(), c.turn_sign * start.x());
  const auto script = plan_pick_place(arm, {task_for(spec, target, c.grasp_raise_m)}, arm.home());
  ASSERT_TRUE(script) << script.error();

  TwinWorld world(arm, scene);
  std::size_t index = 0;
  while (scene.objects[index].name != c.object) ++index;
  double peak_z = start.z(), max_slip = 0.0, peak_base_rate = 0.0, base_turned = 0.0;
  double base_at_carry = 0.0;
  bool held_through_carry = true, lifted_held = false;
  for (std::size_t f = 0; f < script->setpoints.size(); ++f) {
    const std::string& phase = script->phase_at(static_cast<int>(f)).name;
    ASSERT_TRUE(world.command(script->setpoints[f])) << phase;
    const TwinState& s = world.advance_frame();
    ASSERT_TRUE(s.health.ok) << s.health.fault;
    const ObjectState& o = s.objects[index];
    const bool carrying = phase.ends_with("lift") || phase.ends_with("carry");
    if (phase.ends_with("close")) base_at_carry = s.measured[model::kBase];
    if (carrying || phase.ends_with("lower")) {
      // Held from the moment it leaves the table; "touched" only at the first lift frame.
      if (o.grasp == GraspState::kHeld || o.grasp == GraspState::kSlipping) {
        max_slip = std::max(max_slip, o.slip_m);
        lifted_held = true;
      } else if (lifted_held && !phase.ends_with("lower")) {
        held_through_carry = false;
      }
    }
    if (phase.ends_with("carry")) {
      EXPECT_NE(o.grasp, GraspState::kDropped);
      peak_base_rate = std::max(peak_base_rate, std::abs(s.measured_velocity[model::kBase]));
      base_turned = s.measured[model::kBase] - base_at_carry;
    }
    peak_z = std::max(peak_z, o.X_WO.translation().z());
  }
  const ObjectState& o = world.state().objects[index];
  const double rated = arm.actuated_joint(model::kBase).velocity;
  RecordProperty("slip_mm", std::to_string(max_slip * 1e3));
  RecordProperty("penetration_mm", std::to_string(o.peak_penetration_m * 1e3));

  EXPECT_TRUE(lifted_held);
  EXPECT_TRUE(held_through_carry);
  EXPECT_GE(peak_z - start.z(), 0.0795) << "lifted by " << (peak_z - start.z()) * 1e3 << " mm";
  EXPECT_NEAR(std::abs(base_turned), deg_to_rad(90), deg_to_rad(0.5));
  EXPECT_GT(peak_base_rate, 0.99 * rated) << "the turn is at full servo speed";
  EXPECT_LT(max_slip, 0.001) << "slip " << max_slip * 1e3 << " mm";
  EXPECT_LT(o.peak_penetration_m, 0.0005) << "penetration " << o.peak_penetration_m * 1e3 << " mm";
  const double miss = (o.X_WO.translation().head<2>() - target).norm();
  EXPECT_LT(miss, 0.005) << "put down " << miss * 1e3 << " mm from the target";
  EXPECT_NEAR(o.X_WO.translation().z(), spec.half_height(), 0.0005) << "resting on the table";
  EXPECT_EQ(o.grasp, GraspState::kFree);
  std::printf("%s: slip %.3f mm, penetration %.3f mm, placed %.2f mm from the target\n",
              c.object.c_str(), max_slip * 1e3, o.peak_penetration_m * 1e3, miss * 1e3);
}

INSTANTIATE_TEST_SUITE_P(DefaultScene, PickPlaceTest,
                         ::testing::Values(PickPlaceCase{"ball", -1.0, 0.0},
                                           PickPlaceCase{"box", 1.0, 0.005}),
                         [](const auto& test_case) { return test_case.param.object; });

TEST(ObjectsAtRest, DriftUnderATenthOfAMicrometrePerSecond) {
  const model::ArmModel arm = model::ArmModel::load(braccio::build_paths::urdf());
  const Scene scene = load_scene(braccio::build_paths::scene());
  TwinWorld world(arm, scene);
  world.run_for(0.2);  // settle the first contact
  std::vector<Eigen::Vector3d> before;
  for (const ObjectState& o : world.state().objects) before.push_back(o.X_WO.translation());
  world.run_for(10.0);
  ASSERT_TRUE(world.state().health.ok);
  for (std::size_t i = 0; i < before.size(); ++i) {
    const ObjectState& o = world.state().objects[i];
    const double drift = (o.X_WO.translation() - before[i]).norm();
    EXPECT_LT(drift, 1e-5) << o.name << " drifted " << drift * 1e3 << " mm in 10 s";
    EXPECT_EQ(o.grasp, GraspState::kFree);
    EXPECT_TRUE(o.contacts.table);
  }
}

}  // namespace
}  // namespace braccio::sim
