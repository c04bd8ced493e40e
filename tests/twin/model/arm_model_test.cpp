#include "braccio/model/arm_model.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <regex>
#include <sstream>

#include "braccio/common/build_paths.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/model/units.hpp"
#include "test_model.hpp"

namespace braccio::model {
namespace {

using testing::braccio;

std::string urdf_text() {
  std::ifstream in(braccio::build_paths::urdf());
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

TEST(ArmModel, LinkLengthsAreTheLabReportsFromTheUrdf) {
  const PlanarChain& chain = braccio().planar_chain();
  EXPECT_NEAR(m_to_mm(chain.shoulder_height), 70.0, 1e-12);
  EXPECT_NEAR(m_to_mm(chain.upper_arm), 125.0, 1e-12);
  EXPECT_NEAR(m_to_mm(chain.forearm), 125.0, 1e-12);
  EXPECT_NEAR(m_to_mm(chain.hand), 185.0, 1e-12);
}

TEST(ArmModel, MassIsTheSeeds792Grams) { EXPECT_NEAR(braccio().total_mass(), 0.792, 1e-12); }

TEST(ArmModel, ServoChannelsPinsAndRatings) {
  const ArmModel& model = braccio();
  const char* names[kJointCount] = {"base",        "shoulder",   "elbow",
                                    "wrist_pitch", "wrist_roll", "gripper"};
  const int pins[kJointCount] = {11, 10, 9, 6, 5, 3};
  for (int i = 0; i < kJointCount; ++i) {
    const Joint& joint = model.actuated_joint(i);
    EXPECT_EQ(joint.name, names[i]);
    ASSERT_TRUE(joint.servo);
    EXPECT_EQ(joint.servo->channel, "M" + std::to_string(i + 1));
    EXPECT_EQ(joint.servo->pin, pins[i]);
    EXPECT_EQ(joint.servo->servo_model, i < 4 ? "SR431" : "SR311");
  }
  // SR431: about 300 deg/s and 13 kg cm; SR311 about 460 deg/s and 3.5 kg cm.
  EXPECT_NEAR(rad_to_deg(model.actuated_joint(kShoulder).velocity), 300.0, 1e-9);
  EXPECT_NEAR(model.actuated_joint(kShoulder).effort, 13.0 * 9.80665 / 100, 1e-6);
  EXPECT_NEAR(rad_to_deg(model.actuated_joint(kWristRoll).velocity), 460.0, 1e-9);
  EXPECT_NEAR(model.actuated_joint(kWristRoll).effort, 3.5 * 9.80665 / 100, 1e-6);
  // Rated speed reached in 50 ms from rest.
  for (int i = 0; i < kJointCount; ++i) {
    const Joint& joint = model.actuated_joint(i);
    EXPECT_NEAR(joint.velocity / joint.servo->max_acceleration, 0.05, 1e-12) << joint.name;
  }
}

TEST(ArmModel, ServoRangesAreTheLibrarysLimits) {
  // Braccio library / AD: base 0-180, shoulder 15-165, elbow, wrist pitch and roll 0-180,
  // gripper 10 (open) - 73 (closed).
  const double expected[kJointCount][2] = {{0, 180}, {15, 165}, {0, 180},
                                           {0, 180}, {0, 180},  {10, 73}};
  for (int i = 0; i < kJointCount; ++i) {
    const ServoRange range = servo_range(braccio(), i);
    EXPECT_NEAR(range.low_deg, expected[i][0], 1e-9) << "M" << i + 1;
    EXPECT_NEAR(range.high_deg, expected[i][1], 1e-9) << "M" << i + 1;
  }
}

// One arm's calibration: its servos' zeros move, their ranges do not, and what the closed-form
// IK is derived from follows the joint limits.
TEST(ArmModel, ServoOffsetsMoveTheZerosAndKeepTheServoRanges) {
  const ArmModel& urdf = braccio();
  const ServoDegrees offsets{2.0, -3.456, 8.0, -20.0, 0.5, 1.0};
  const ArmModel arm = urdf.with_servo_offsets(offsets);
  EXPECT_DOUBLE_EQ(arm.servo_offsets_deg()[1], -3.46) << "to the centidegree the firmware takes";
  for (int i = 0; i < kJointCount; ++i) {
    const ServoRange before = servo_range(urdf, i), after = servo_range(arm, i);
    EXPECT_NEAR(after.low_deg, before.low_deg, 1e-9) << "M" << i + 1;
    EXPECT_NEAR(after.high_deg, before.high_deg, 1e-9) << "M" << i + 1;
    const ServoCalibration& servo = *arm.actuated_joint(i).servo;
    EXPECT_DOUBLE_EQ(servo.zero_deg, servo.urdf_zero_deg + arm.servo_offsets_deg()[i]);
    // The joint's zero is where this arm's servo stands at its URDF zero plus the offset.
    EXPECT_NEAR(servo.to_joint(servo.urdf_zero_deg + arm.servo_offsets_deg()[i]), 0.0, 1e-12);
  }
  // Shoulder: servo 100 is 10 degrees forward on the URDF's arm, 13.46 on this one.
  const double shoulder = arm.actuated_joint(kShoulder).servo->to_joint(100.0);
  EXPECT_NEAR(rad_to_deg(shoulder), 13.46, 1e-9);
  EXPECT_NEAR(rad_to_deg(arm.actuated_joint(kShoulder).upper), 78.46, 1e-9) << "165 - 86.54";
  EXPECT_NEAR(arm.planar_chain().dh_range[1].lo, kPi / 2 - arm.actuated_joint(kShoulder).upper,
              1e-12);
  // Offsets are absolute: applied to a calibrated model they replace its own.
  const ArmModel again = arm.with_servo_offsets({});
  for (int i = 0; i < kJointCount; ++i) {
    EXPECT_DOUBLE_EQ(again.actuated_joint(i).servo->zero_deg,
                     urdf.actuated_joint(i).servo->zero_deg);
    EXPECT_DOUBLE_EQ(again.actuated_joint(i).lower, urdf.actuated_joint(i).lower);
  }
  // The gripper's 0 (closed) past its servo's end on this arm: home stays within the limits.
  EXPECT_FALSE(check_joint_limits(arm, arm.home())) << *check_joint_limits(arm, arm.home());
}

TEST(ArmModel, ServoOffsetsPastTheUrdfsBoundOrNotFiniteAreRefusedNamingTheChannel) {
  EXPECT_EQ(braccio().max_servo_offset_deg(), 20.0);
  const auto refusal = [](const ServoDegrees& offsets) {
    try {
      (void)braccio().with_servo_offsets(offsets);
    } catch (const ModelError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(refusal({0, 0, 20.004, 0, 0, 0}), "accepted") << "20.00 to the centidegree";
  EXPECT_EQ(refusal({0, 0, 0, -20.01, 0, 0}),
            "M4's servo offset -20.01 deg is outside -20..20 deg (past that, seat the servo's "
            "horn a tooth closer to its zero)");
  EXPECT_NE(refusal({std::nan(""), 0, 0, 0, 0, 0}).find("M1's servo offset nan"),
            std::string::npos);
}

TEST(ArmModel, FingersAreGearedToEachOther) {
  const ArmModel& model = braccio();
  const Joint& mirror = model.joints()[static_cast<size_t>(model.joint_index("gripper_mirror"))];
  EXPECT_EQ(mirror.mimic_of, model.joint_index("gripper"));
  EXPECT_EQ(mirror.mimic_multiplier, 1.0);
}

TEST(ArmModel, JointsAreInTopologicalOrder) {
  const ArmModel& model = braccio();
  std::vector<bool> placed(model.links().size(), false);
  placed[static_cast<size_t>(model.root_link())] = true;
  for (const Joint& joint : model.joints()) {
    EXPECT_TRUE(placed[static_cast<size_t>(joint.parent_link)]) << joint.name;
    placed[static_cast<size_t>(joint.child_link)] = true;
  }
}

TEST(ArmModel, MissingFileIsAClearError) {
  try {
    ArmModel::load("/nonexistent/braccio.urdf");
    FAIL() << "expected ModelError";
  } catch (const ModelError& error) {
    EXPECT_NE(std::string(error.what()).find("/nonexistent/braccio.urdf"), std::string::npos);
  }
}

void expect_parse_error(const std::string& xml, const std::string& expected_part) {
  try {
    ArmModel::parse(xml, "edited.urdf");
    FAIL() << "expected ModelError containing \"" << expected_part << "\"";
  } catch (const ModelError& error) {
    EXPECT_NE(std::string(error.what()).find(expected_part), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find("edited.urdf"), std::string::npos) << error.what();
  }
}

TEST(ArmModel, MalformedDescriptionsNameWhatIsWrong) {
  const std::string good = urdf_text();
  expect_parse_error("<robot name='x'><link", "not a valid URDF");
  expect_parse_error(std::regex_replace(good, std::regex("channel=\"M3\""), "channel=\"M9\""),
                     "must be M1..M6");
  expect_parse_error(std::regex_replace(good, std::regex("channel=\"M3\""), "channel=\"M2\""),
                     "used twice");
  expect_parse_error(std::regex_replace(good, std::regex(" zero_deg=\"73\""), ""),
                     "needs the attribute zero_deg");
  expect_parse_error(std::regex_replace(good, std::regex("zero_deg=\"73\""), "zero_deg=\"x\""),
                     "is not a finite number");
  expect_parse_error(std::regex_replace(good, std::regex("<braccio:workspace[^>]*>"), ""),
                     "missing <braccio:workspace>");
  // An elbow offset sideways breaks the closed form's planar assumption.
  expect_parse_error(
      std::regex_replace(good, std::regex("<origin xyz=\"0 0 0.125\" rpy=\"0 0 0\"/>\n    <axis"),
                         "<origin xyz=\"0.01 0 0.125\" rpy=\"0 0 0\"/>\n    <axis",
                         std::regex_constants::format_first_only),
      "the closed-form IK needs");
}

}  // namespace
}  // namespace braccio::model
