// The generated header against the arm model it came from, and against the Braccio library's
// own clamps (which are the library's numbers, not the URDF's: the URDF must agree with them).

#include <gtest/gtest.h>

#include <cmath>

#include "braccio/common/build_paths.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio_fw/arm.h"

namespace braccio::fw {
namespace {

const model::ArmModel& arm() {
  static const model::ArmModel m = model::ArmModel::load(braccio::build_paths::urdf());
  return m;
}

TEST(ArmConstants, PinsAreTheUrdfs) {
  for (int i = 0; i < kServoCount; ++i) {
    EXPECT_EQ(kServoPin[i], arm().actuated_joint(i).servo->pin) << "M" << i + 1;
  }
  // The shield's wiring, as the Braccio library attaches it.
  const uint8_t shield[] = {11, 10, 9, 6, 5, 3};
  for (int i = 0; i < kServoCount; ++i) EXPECT_EQ(kServoPin[i], shield[i]);
}

TEST(ArmConstants, RangesAreTheBraccioLibrarysClamps) {
  // Braccio.ServoMovement: M1 0-180, M2 15-165, M3 0-180, M4 0-180, M5 0-180, M6 10-73.
  const int16_t low[] = {0, 1500, 0, 0, 0, 1000};
  const int16_t high[] = {18000, 16500, 18000, 18000, 18000, 7300};
  for (int i = 0; i < kServoCount; ++i) {
    EXPECT_EQ(kServoLowCdeg[i], low[i]) << "M" << i + 1;
    EXPECT_EQ(kServoHighCdeg[i], high[i]) << "M" << i + 1;
    const auto range = model::servo_range(arm(), i);
    EXPECT_NEAR(kServoLowCdeg[i], range.low_deg * 100, 1.0);
    EXPECT_NEAR(kServoHighCdeg[i], range.high_deg * 100, 1.0);
  }
}

TEST(ArmConstants, HomeSpeedAndCalibrationFollowTheModel) {
  const auto home = model::joints_to_servo(arm(), arm().home());
  for (int i = 0; i < kServoCount; ++i) {
    const auto& joint = arm().actuated_joint(i);
    EXPECT_NEAR(kServoHomeCdeg[i], home[static_cast<size_t>(i)] * 100, 0.5);
    EXPECT_NEAR(kServoMaxSpeedDegS[i], joint.velocity / joint.servo->unit_per_degree, 1e-3);
    EXPECT_FLOAT_EQ(kServoZeroDeg[i], static_cast<float>(joint.servo->zero_deg));
    EXPECT_FLOAT_EQ(kServoSign[i], static_cast<float>(joint.servo->sign));
    EXPECT_FLOAT_EQ(kServoUnitPerDeg[i], static_cast<float>(joint.servo->unit_per_degree));
  }
  // 300 deg/s at 20 ms is 6 deg a frame for the SR431s, plus the centidegree of rounding.
  EXPECT_EQ(max_step_cdeg(0), 601);
  EXPECT_FLOAT_EQ(BRACCIO_FLOOR_MARGIN_M, static_cast<float>(arm().floor_guard().margin));
  EXPECT_EQ(kWatchdogFrames, 25u);
}

}  // namespace
}  // namespace braccio::fw
