#include "braccio_fw/safety.h"

#include <gtest/gtest.h>

#include <random>

#include "braccio/common/build_paths.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/model/floor_guard.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio_fw/calibration.h"

namespace braccio::fw {
namespace {

const model::ArmModel& arm() {
  static const model::ArmModel m = model::ArmModel::load(braccio::build_paths::urdf());
  return m;
}

constexpr int16_t kUncalibrated[kServoCount] = {};

TEST(JointLimits, EachEndAllowedOneCentidegreeBeyondRefused) {
  for (uint8_t i = 0; i < kServoCount; ++i) {
    int16_t pose[kServoCount];
    for (uint8_t j = 0; j < kServoCount; ++j) pose[j] = kServoHomeCdeg[j];
    Refusal r;
    pose[i] = kServoLowCdeg[i];
    EXPECT_TRUE(within_joint_limits(pose, &r));
    pose[i] = kServoHighCdeg[i];
    EXPECT_TRUE(within_joint_limits(pose, &r));
    pose[i] = static_cast<int16_t>(kServoHighCdeg[i] + 1);
    ASSERT_FALSE(within_joint_limits(pose, &r));
    EXPECT_EQ(r.reason, kRefusedJointLimit);
    EXPECT_EQ(r.channel, i + 1);
    EXPECT_EQ(r.value, kServoHighCdeg[i] + 1);
    EXPECT_EQ(r.limit, kServoHighCdeg[i]);
    pose[i] = static_cast<int16_t>(kServoLowCdeg[i] - 1);
    ASSERT_FALSE(within_joint_limits(pose, &r));
    EXPECT_EQ(r.limit, kServoLowCdeg[i]);
  }
}

TEST(SpeedLimits, RatedStepPerFrameScalesWithTheFramesBetween) {
  const int16_t* from = kServoHomeCdeg;
  for (uint8_t i = 0; i < kServoCount; ++i) {
    int16_t to[kServoCount];
    for (uint8_t j = 0; j < kServoCount; ++j) to[j] = from[j];
    Refusal r;
    to[i] = static_cast<int16_t>(from[i] - max_step_cdeg(i));
    EXPECT_TRUE(within_speed_limits(from, 10, to, 11, &r)) << "M" << i + 1;
    to[i] = static_cast<int16_t>(from[i] - max_step_cdeg(i) - 1);
    ASSERT_FALSE(within_speed_limits(from, 10, to, 11, &r)) << "M" << i + 1;
    EXPECT_EQ(r.reason, kRefusedSpeedLimit);
    EXPECT_EQ(r.channel, i + 1);
    EXPECT_EQ(r.value, max_step_cdeg(i) + 1);
    EXPECT_TRUE(within_speed_limits(from, 10, to, 12, &r)) << "two frames allow twice the step";
  }
  // Across the wrap of the frame counter.
  int16_t to[kServoCount];
  for (uint8_t j = 0; j < kServoCount; ++j) to[j] = kServoHomeCdeg[j];
  to[0] = static_cast<int16_t>(to[0] + 2 * max_step_cdeg(0));
  Refusal r;
  EXPECT_TRUE(within_speed_limits(kServoHomeCdeg, 0xffffffffu, to, 1, &r));
  EXPECT_FALSE(within_speed_limits(kServoHomeCdeg, 0xffffffffu, to, 0, &r));
}

TEST(FloorGuard, RefusesTheForearmThroughTheTable) {
  // The model's own example: shoulder and elbow fully forward put the forearm under the table
  // while the gripper centre stays above it.
  const int16_t pose[] = {9000, 16500, 18000, 0, 9000, 7300};
  Refusal r;
  ASSERT_FALSE(above_floor(pose, kUncalibrated, &r));
  EXPECT_EQ(r.reason, kRefusedFloorGuard);
  EXPECT_LT(r.value, -180);  // 0.1 mm: below -18 mm
  EXPECT_EQ(r.limit, 30);    // table 0 + margin 3 mm
  EXPECT_TRUE(above_floor(kServoHomeCdeg, kUncalibrated, &r));
}

// The firmware's guard and the model's decide alike on random poses of random arms: offsets
// up to the URDF's bound on every servo (the firmware's through set_calibration, the model's
// through with_servo_offsets), and the URDF's own arm.
TEST(FloorGuard, AgreesWithTheModelsGuardOnRandomPosesOfCalibratedArms) {
  std::mt19937 rng(99);
  int refused = 0, compared = 0;
  constexpr int kArms = 10, kPosesPerArm = 2000;
  for (int a = 0; a < kArms; ++a) {
    int16_t offset_cdeg[kServoCount] = {};
    model::ServoDegrees offset_deg{};
    for (uint8_t i = 0; a > 0 && i < kServoCount; ++i) {
      offset_cdeg[i] = static_cast<int16_t>(
          static_cast<int>(rng() % (2 * kMaxServoOffsetCdeg + 1)) - kMaxServoOffsetCdeg);
      offset_deg[i] = offset_cdeg[i] / 100.0;
    }
    const model::ArmModel calibrated = arm().with_servo_offsets(offset_deg);
    for (int n = 0; n < kPosesPerArm; ++n) {
      int16_t pose[kServoCount];
      model::ServoDegrees servo{};
      for (uint8_t i = 0; i < kServoCount; ++i) {
        const int span = kServoHighCdeg[i] - kServoLowCdeg[i];
        pose[i] = static_cast<int16_t>(kServoLowCdeg[i] + static_cast<int>(rng() % (span + 1)));
        servo[i] = pose[i] / 100.0;
      }
      const auto q = model::servo_to_joints(calibrated, servo);
      ASSERT_TRUE(q) << q.error();
      const auto violation = model::check_floor(calibrated, *q);
      const double mine_z = static_cast<double>(floor_clearance(pose, offset_cdeg).lowest_z_m);
      const double allowed = arm().floor_guard().table_z + arm().floor_guard().margin;
      const bool model_refuses = violation.has_value();
      if (model_refuses) {
        EXPECT_NEAR(mine_z, violation->lowest_z, 2e-5) << "arm " << a << " pose " << n;
      }
      // Away from the boundary (float against double), both guards decide alike.
      if (std::abs(mine_z - allowed) > 2e-5) {
        Refusal r;
        EXPECT_EQ(!above_floor(pose, offset_cdeg, &r), model_refuses)
            << "arm " << a << " pose " << n;
        ++compared;
      }
      refused += model_refuses;
    }
  }
  EXPECT_GT(refused, 1000) << "the sample must reach under the table often";
  EXPECT_GT(compared, kArms * kPosesPerArm * 95 / 100);
}

}  // namespace
}  // namespace braccio::fw
