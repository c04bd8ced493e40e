// The twin's world: the arm matches the model, servos move at their rating and hold under
// load, the gripper closes, refused commands never reach the physics, faults are reported,
// and the same commands give the same trace bit for bit.

#include "braccio/sim/twin_world.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "braccio/common/build_paths.hpp"
#include "braccio/model/floor_guard.hpp"
#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/units.hpp"
#include "braccio/sim/scripted_pick_place.hpp"

namespace braccio::sim {
namespace {

using model::deg_to_rad;
using model::JointPositions;

class TwinWorldTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    model_ = new model::ArmModel(model::ArmModel::load(braccio::build_paths::urdf()));
    scene_ = new Scene(load_scene(braccio::build_paths::scene()));
  }
  static void TearDownTestSuite() {
    delete model_;
    delete scene_;
  }
  static const model::ArmModel& arm() { return *model_; }
  static const Scene& scene() { return *scene_; }

 private:
  static inline model::ArmModel* model_ = nullptr;
  static inline Scene* scene_ = nullptr;
};

TEST_F(TwinWorldTest, ArmMatchesTheModelsKinematics) {
  JointPositions q;
  q << deg_to_rad(30), deg_to_rad(20), deg_to_rad(40), deg_to_rad(30), deg_to_rad(-45), 0.02;
  TwinWorld world(arm(), scene(), q);
  const TwinState& s = world.state();
  for (int i = 0; i < model::kJointCount; ++i) EXPECT_NEAR(s.measured[i], q[i], 1e-12) << i;
  EXPECT_NEAR(s.gripper_opening_m, 0.04, 1e-12);
  const Eigen::Isometry3d X_WG = model::gripper_centre_pose(arm(), q);
  EXPECT_LT((s.X_WG.translation() - X_WG.translation()).norm(), 1e-9);
  EXPECT_TRUE(s.X_WG.linear().isApprox(X_WG.linear(), 1e-9));

  // And after moving there by physics, from home: the Bullet chain turns the way the URDF does.
  TwinWorld moved(arm(), scene());
  ASSERT_TRUE(moved.command(q));
  moved.run_for(1.5);
  const TwinState& m = moved.state();
  ASSERT_TRUE(m.health.ok) << m.health.fault;
  const Eigen::Isometry3d X_WG_measured = model::gripper_centre_pose(arm(), m.measured);
  EXPECT_LT((m.X_WG.translation() - X_WG_measured.translation()).norm(), 1e-6);
  EXPECT_LT((m.X_WG.translation() - X_WG.translation()).norm(), 1e-3);
}

TEST_F(TwinWorldTest, HoldsPositionUnderGravityWithTheArmStretchedOut) {
  JointPositions q;  // the shoulder and elbow carry the whole forearm and hand sideways
  q << 0.0, deg_to_rad(60), deg_to_rad(30), 0.0, 0.0, 0.0;
  TwinWorld world(arm(), scene(), q);
  world.run_for(2.0);
  const TwinState& s = world.state();
  ASSERT_TRUE(s.health.ok) << s.health.fault;
  for (int i = 0; i < model::kArmJointCount; ++i) {
    EXPECT_LT(std::abs(s.measured[i] - q[i]), deg_to_rad(0.05)) << "joint " << i;
    EXPECT_LT(std::abs(s.measured_velocity[i]), 1e-4) << "joint " << i;
  }
}

// Commanded as a single step, each servo runs at its rated speed, never faster.
TEST_F(TwinWorldTest, ServoCommandedFasterThanItsRatingMovesAtItsRating) {
  for (const int joint : {model::kBase, model::kWristRoll}) {
    TwinWorld world(arm(), scene());
    const double rated = arm().actuated_joint(joint).velocity;
    JointPositions q = arm().home();
    q[joint] = deg_to_rad(80);
    ASSERT_TRUE(world.command(q));
    double peak = 0.0;
    // The first and last frames inside 10..70 degrees: the run between them is at full speed.
    double t_first = -1.0, q_first = 0.0, t_last = -1.0, q_last = 0.0;
    world.run_for(1.0, [&](const TwinState& s) {
      peak = std::max(peak, std::abs(s.measured_velocity[joint]));
      const double at = s.measured[joint];
      if (at < deg_to_rad(10) || at > deg_to_rad(70)) return;
      if (t_first < 0) t_first = s.sim_time_s, q_first = at;
      t_last = s.sim_time_s, q_last = at;
    });
    ASSERT_GT(t_last, t_first);
    const double mean_rate = (q_last - q_first) / (t_last - t_first);
    EXPECT_LE(peak, rated * 1.001) << "joint " << joint;
    EXPECT_NEAR(mean_rate, rated, rated * 0.01) << "joint " << joint;
    EXPECT_NEAR(world.state().measured[joint], deg_to_rad(80), deg_to_rad(0.05));
  }
}

TEST_F(TwinWorldTest, GripperClosingOnNothingClosesFully) {
  JointPositions q = arm().home();
  q[model::kGripper] = 0.035;
  TwinWorld world(arm(), scene(), q);
  q[model::kGripper] = 0.0;
  ASSERT_TRUE(world.command(q));
  world.run_for(0.5);
  const TwinState& s = world.state();
  EXPECT_LT(s.measured[model::kGripper], 1e-4);
  EXPECT_LT(s.gripper_opening_m, 2e-4);
}

TEST_F(TwinWorldTest, PoseBelowTheTableIsRefusedByTheFloorGuardBeforeThePhysics) {
  TwinWorld world(arm(), scene());
  JointPositions q = arm().home();
  q[model::kShoulder] = deg_to_rad(75);  // reaching out and down through the table top
  q[model::kElbow] = deg_to_rad(60);
  ASSERT_TRUE(model::check_floor(arm(), q).has_value());  // the model says it is under

  const auto result = world.command(q);
  ASSERT_FALSE(result);
  EXPECT_EQ(result.error().reason, CommandRefusal::Reason::kBelowFloor);
  EXPECT_NE(result.error().message.find("floor guard"), std::string::npos)
      << result.error().message;
  world.run_for(0.5);
  const TwinState& s = world.state();
  EXPECT_EQ(s.commanded, arm().home());
  EXPECT_LT(std::abs(s.measured[model::kShoulder]), deg_to_rad(0.01));
  EXPECT_TRUE(s.health.ok);
}

TEST_F(TwinWorldTest, NanCommandIsRefused) {
  TwinWorld world(arm(), scene());
  JointPositions q = arm().home();
  q[model::kElbow] = std::numeric_limits<double>::quiet_NaN();
  const auto result = world.command(q);
  ASSERT_FALSE(result);
  EXPECT_EQ(result.error().reason, CommandRefusal::Reason::kNonFinite);
  EXPECT_NE(result.error().message.find("M3 (elbow) is NaN"), std::string::npos)
      << result.error().message;

  model::ServoDegrees servo{90, 90, 90, 90, 90, 73};
  servo[1] = std::numeric_limits<double>::infinity();
  const auto servo_result = world.command_servo(servo);
  ASSERT_FALSE(servo_result);
  EXPECT_EQ(servo_result.error().reason, CommandRefusal::Reason::kNonFinite);

  world.run_for(0.2);
  EXPECT_TRUE(world.state().health.ok);
  EXPECT_EQ(world.state().commanded, arm().home());
  EXPECT_TRUE(world.state().measured.allFinite());
}

TEST_F(TwinWorldTest, JointOutsideItsLimitsIsRefused) {
  TwinWorld world(arm(), scene());
  model::ServoDegrees servo{90, 170, 90, 90, 90, 73};  // M2 is 15..165
  const auto result = world.command_servo(servo);
  ASSERT_FALSE(result);
  EXPECT_EQ(result.error().reason, CommandRefusal::Reason::kJointLimit);
  EXPECT_NE(result.error().message.find("M2"), std::string::npos) << result.error().message;
}

TEST_F(TwinWorldTest, CommandsTakeEffectAtTheNextServoFrame) {
  TwinWorld world(arm(), scene());
  world.advance_frame();
  JointPositions q = arm().home();
  q[model::kBase] = deg_to_rad(10);
  const auto t = world.command(q);
  ASSERT_TRUE(t);
  EXPECT_DOUBLE_EQ(*t, 0.02);
  EXPECT_EQ(world.state().commanded, arm().home());  // not yet latched
  const TwinState& s = world.advance_frame();
  EXPECT_EQ(s.commanded, q);
  EXPECT_DOUBLE_EQ(s.sim_time_s, 0.04);
  EXPECT_EQ(s.frame, 2);
  EXPECT_GT(s.measured[model::kBase], 0.0);
}

TEST_F(TwinWorldTest, BlownUpBodyIsReportedAsAFaultNotACrash) {
  TwinWorld world(arm(), scene());
  world.advance_frame();
  const Eigen::Vector3d ball_before = world.state().objects[0].X_WO.translation();
  ASSERT_TRUE(world.apply_object_impulse("ball", Eigen::Vector3d(0, 0, 1e6)));
  const TwinState& s = world.advance_frame();
  ASSERT_FALSE(s.health.ok);
  EXPECT_NE(s.health.fault.find("ball blew up"), std::string::npos) << s.health.fault;
  EXPECT_NEAR(s.health.fault_time_s, 0.021, 1e-9);
  // The state keeps the last sound values; the clock goes on; commands are refused.
  EXPECT_TRUE(s.objects[0].X_WO.translation().isApprox(ball_before, 1e-9));
  world.run_for(0.1);
  EXPECT_NEAR(world.sim_time_s(), 0.14, 1e-9);
  EXPECT_TRUE(world.state().measured.allFinite());
  const auto refused = world.command(arm().home());
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().reason, CommandRefusal::Reason::kFaulted);
}

TEST_F(TwinWorldTest, NonFiniteOrMisaddressedImpulseIsRefused) {
  TwinWorld world(arm(), scene());
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(world.apply_object_impulse("ball", Eigen::Vector3d(nan, 0, 0)).error().reason,
            CommandRefusal::Reason::kNonFinite);
  EXPECT_EQ(world.apply_object_impulse("cube", Eigen::Vector3d::Zero()).error().reason,
            CommandRefusal::Reason::kUnknownObject);
  world.advance_frame();
  EXPECT_TRUE(world.state().health.ok);
}

TEST_F(TwinWorldTest, PacedToTheWallClockOrAsFastAsItCan) {
  TwinWorld world(arm(), scene());
  const auto t0 = std::chrono::steady_clock::now();
  world.run_for(0.5);
  const double fast = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  world.set_pacing(Pacing::kWallClock, 5.0);  // five times real time: 0.1 s of wall clock
  const auto t1 = std::chrono::steady_clock::now();
  world.run_for(0.5);
  const double paced = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  // Bounds that hold on a loaded machine (speed itself is braccio-twin-bench's to measure):
  // paced, 0.5 s of sim at 5x can never take less than 0.1 s of wall clock; unpaced, it does
  // not wait for the clock (even a sanitizer build runs faster than real time).
  EXPECT_GE(paced, 0.099);
  EXPECT_LT(fast, 0.5);
  EXPECT_NEAR(world.sim_time_s(), 1.0, 1e-9);
}

// Every double of every frame's state, for a bitwise comparison.
std::vector<double> flatten(const TwinState& s) {
  std::vector<double> v{s.sim_time_s, s.gripper_opening_m};
  for (int i = 0; i < model::kJointCount; ++i) {
    v.insert(v.end(), {s.commanded[i], s.measured[i], s.measured_velocity[i]});
  }
  v.insert(v.end(), s.X_WG.matrix().data(), s.X_WG.matrix().data() + 16);
  for (const ObjectState& o : s.objects) {
    v.insert(v.end(), o.X_WO.matrix().data(), o.X_WO.matrix().data() + 16);
    v.insert(v.end(), {o.v_WO.x(), o.v_WO.y(), o.v_WO.z(), o.slip_m, o.peak_penetration_m,
                       o.contacts.finger_force_n, static_cast<double>(o.grasp)});
  }
  return v;
}

TEST_F(TwinWorldTest, TwoRunsOfTheSameScriptGiveIdenticalTraces) {
  const ObjectSpec& ball = scene().object("ball");
  const auto script = plan_pick_place(arm(), {task_for(ball, {-0.13, 0.13})}, arm().home());
  ASSERT_TRUE(script) << script.error();
  const std::size_t frames = std::min<std::size_t>(script->setpoints.size(), 250);  // to the carry
  std::vector<std::vector<double>> traces[2];
  for (auto& trace : traces) {
    TwinWorld world(arm(), scene());
    for (std::size_t f = 0; f < frames; ++f) {
      ASSERT_TRUE(world.command(script->setpoints[f]));
      trace.push_back(flatten(world.advance_frame()));
    }
    ASSERT_EQ(world.state().objects[0].grasp, GraspState::kHeld);  // contacts were in play
  }
  ASSERT_EQ(traces[0].size(), traces[1].size());
  for (std::size_t f = 0; f < traces[0].size(); ++f) {
    ASSERT_EQ(traces[0][f].size(), traces[1][f].size());
    ASSERT_EQ(
        std::memcmp(traces[0][f].data(), traces[1][f].data(), traces[0][f].size() * sizeof(double)),
        0)
        << "the traces part at frame " << f;
  }
}

}  // namespace
}  // namespace braccio::sim
