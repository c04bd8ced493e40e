// Independent oracles for the planner's speed and acceleration limits. The limits are read here
// from assets/braccio.urdf by plain text search (each actuated joint's <limit velocity> and its
// <braccio:servo acceleration> and unit), not through the planner, servo_limits() or
// measure_limits(), and every plan of every job kind is checked frame by frame against them:
// from rest, every frame-to-frame velocity within the job's speed fraction of the rated speed,
// every change of velocity from one frame to the next within the acceleration, and back to rest.

#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "braccio/common/build_paths.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/planning/planner.hpp"

namespace braccio::gateway {
namespace {

// --- The oracle: the URDF read as text ---------------------------------------------------------

struct ServoLimit {
  double speed_deg_s = 0.0;   // rated speed in servo degrees per second
  double accel_deg_s2 = 0.0;  // acceleration in servo degrees per second squared
};

/// The value of attribute `name` in the tag text `tag`, or NaN.
double attribute(const std::string& tag, const std::string& name) {
  const std::string key = " " + name + "=\"";
  const auto at = tag.find(key);
  if (at == std::string::npos) return std::nan("");
  const auto from = at + key.size();
  const auto to = tag.find('"', from);
  return std::stod(tag.substr(from, to - from));
}

std::string text_attribute(const std::string& tag, const std::string& name) {
  const std::string key = " " + name + "=\"";
  const auto at = tag.find(key);
  if (at == std::string::npos) return {};
  const auto from = at + key.size();
  return tag.substr(from, tag.find('"', from) - from);
}

/// The tag starting with `open` inside [from, to) of `xml`, up to its '>', or "".
std::string tag_in(const std::string& xml, const std::string& open, std::size_t from,
                   std::size_t to) {
  const auto at = xml.find(open, from);
  if (at == std::string::npos || at >= to) return {};
  return xml.substr(at, xml.find('>', at) - at + 1);
}

/// M1..M6 from the URDF's text: for every <joint> element with a <braccio:servo>, velocity and
/// acceleration divided by the servo's unit (pi/180 rad per degree for a revolute joint,
/// metres_per_degree for the gripper).
const std::array<ServoLimit, 6>& urdf_limits() {
  static const std::array<ServoLimit, 6> limits = [] {
    std::ifstream in(braccio::build_paths::urdf());
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string xml = ss.str();
    std::array<ServoLimit, 6> out{};
    std::array<bool, 6> seen{};
    for (std::size_t at = xml.find("<joint "); at != std::string::npos;
         at = xml.find("<joint ", at + 1)) {
      const std::size_t end = xml.find("</joint>", at);
      const std::string limit = tag_in(xml, "<limit ", at, end);
      const std::string servo = tag_in(xml, "<braccio:servo ", at, end);
      if (servo.empty()) continue;  // not actuated (a mimic or a fixed frame)
      const std::string channel = text_attribute(servo, "channel");
      const int index = channel.size() == 2 && channel[0] == 'M' ? channel[1] - '1' : -1;
      if (index < 0 || index > 5) {
        ADD_FAILURE() << "a braccio:servo with channel '" << channel << "'";
        continue;
      }
      const double metres_per_degree = attribute(servo, "metres_per_degree");
      const double unit =
          std::isnan(metres_per_degree) ? std::numbers::pi / 180.0 : metres_per_degree;
      out[index].speed_deg_s = attribute(limit, "velocity") / unit;
      out[index].accel_deg_s2 = attribute(servo, "acceleration") / unit;
      seen[index] = true;
    }
    for (int i = 0; i < 6; ++i) {
      if (!seen[i]) ADD_FAILURE() << "no braccio:servo for M" << i + 1 << " in the URDF";
    }
    return out;
  }();
  return limits;
}

// --- The planner under test ---------------------------------------------------------------------

constexpr double kFrameS = 0.02;

const model::ArmModel& arm() {
  static const model::ArmModel m = model::ArmModel::load(braccio::build_paths::urdf());
  return m;
}

const Planner& planner() {
  static const Planner p(arm(), Planner::Options{.servo_frame_s = kFrameS});
  return p;
}

const model::ServoDegrees kHome{90, 90, 90, 90, 90, 73};

/// Checks the plan's frames from rest at `start` back to rest against the URDF's limits at
/// `fraction` of the rated speed; each joint's first violation of each kind is reported.
void expect_within_urdf_limits(const Plan& plan, const model::ServoDegrees& start, double fraction,
                               const std::string& what) {
  SCOPED_TRACE(what + " at speed fraction " + std::to_string(fraction));
  ASSERT_DOUBLE_EQ(plan.servo_frame_s, kFrameS);
  ASSERT_FALSE(plan.frames.empty());
  const auto& limits = urdf_limits();
  std::array<bool, 6> reported_speed{}, reported_accel{};
  model::ServoDegrees previous = start;
  std::array<double, 6> v_previous{};  // from rest
  const std::size_t n = plan.frames.size();
  for (std::size_t k = 0; k <= n; ++k) {
    // k == n: the frame after the last holds it (back to rest).
    const model::ServoDegrees& frame = k < n ? plan.frames[k] : plan.frames.back();
    for (int i = 0; i < 6; ++i) {
      const double v = (frame[i] - previous[i]) / kFrameS;
      const double allowed_v = fraction * limits[i].speed_deg_s + 1e-6;
      if (std::abs(v) > allowed_v && !reported_speed[i]) {
        reported_speed[i] = true;
        ADD_FAILURE() << "M" << i + 1 << " at frame " << k << " of " << n << " (phase '"
                      << plan.phases[plan.phase_at(static_cast<int>(std::min(k, n - 1)))].name
                      << "'): " << v << " deg/s, allowed " << allowed_v;
      }
      const double dv = std::abs(v - v_previous[i]);
      const double allowed_dv = limits[i].accel_deg_s2 * kFrameS + 1e-6;
      if (dv > allowed_dv && !reported_accel[i]) {
        reported_accel[i] = true;
        ADD_FAILURE() << "M" << i + 1 << " at frame " << k << " of " << n << " (phase '"
                      << plan.phases[plan.phase_at(static_cast<int>(std::min(k, n - 1)))].name
                      << "'): velocity changes by " << dv << " deg/s in one frame, allowed "
                      << allowed_dv;
      }
      v_previous[i] = v;
    }
    previous = frame;
  }
}

const std::array<double, 3> kFractions{1.0, 0.5, 0.2};

TEST(PlannerLimits, TheUrdfReadAsTextGivesEachServosSpeedAndAcceleration) {
  const auto& l = urdf_limits();
  // SR431 (M1..M4): 300 deg/s, rated speed in 50 ms; SR311 (M5): 460 deg/s; the gripper's
  // 0.3286 m/s per finger at 0.714 mm per degree is 460 deg/s too.
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(l[i].speed_deg_s, 300.0, 1e-6) << "M" << i + 1;
    EXPECT_NEAR(l[i].accel_deg_s2, 6000.0, 1e-6) << "M" << i + 1;
  }
  EXPECT_NEAR(l[4].speed_deg_s, 460.0, 1e-6);
  EXPECT_NEAR(l[5].speed_deg_s, 460.0, 1e-6);
  EXPECT_NEAR(l[5].accel_deg_s2, 9200.0, 1e-6);
}

// The oracle can fail: a plan made at full speed is too fast for half of it, and a step of
// 3 deg in one frame from rest (150 deg/s, within the speed) is a change of velocity beyond
// 6000 deg/s^2 x 20 ms = 120 deg/s, both when it starts and when it stops.
TEST(PlannerLimits, TheOracleCatchesAPlanTooFastForItsFractionAndAStepTooAbrupt) {
  JointMoveRequest m;
  m.servo_deg = {20, 60, 120, 60, 90, 40};
  m.speed_fraction = 1.0;
  auto plan = planner().joint_move(m, kHome);
  ASSERT_TRUE(plan) << plan.error().message;
  EXPECT_NONFATAL_FAILURE(expect_within_urdf_limits(*plan, kHome, 0.5, "made at 1.0"),
                          "deg/s, allowed 150");
  Plan step = *plan;
  step.frames.assign(10, {93, 90, 90, 90, 90, 73});
  EXPECT_NONFATAL_FAILURE(expect_within_urdf_limits(step, kHome, 1.0, "a step"),
                          "velocity changes by 150");
}

TEST(PlannerLimits, JointMovesStayWithinTheUrdfsLimitsAtEveryFraction) {
  const std::vector<std::pair<model::ServoDegrees, model::ServoDegrees>> moves{
      {kHome, {20, 60, 120, 60, 90, 40}},
      {{20, 90, 90, 90, 90, 73}, {160, 90, 90, 90, 90, 73}},
      {{40, 70, 110, 70, 60, 40}, {140, 120, 50, 120, 150, 10}},
      {kHome, {90.5, 90, 90, 90, 90, 73}},  // tiny: a triangular profile of a frame or two
  };
  for (const auto& [from, to] : moves) {
    for (double f : kFractions) {
      JointMoveRequest m;
      m.servo_deg = to;
      m.speed_fraction = f;
      auto plan = planner().joint_move(m, from);
      ASSERT_TRUE(plan) << plan.error().message;
      expect_within_urdf_limits(*plan, from, f, "joint move");
      for (int i = 0; i < 6; ++i) EXPECT_DOUBLE_EQ(plan->frames.back()[i], to[i]);
    }
  }
}

TEST(PlannerLimits, HomeStaysWithinTheUrdfsLimitsAtEveryFraction) {
  const model::ServoDegrees from{40, 70, 110, 70, 60, 40};
  for (double f : kFractions) {
    HomeRequest m;
    m.speed_fraction = f;
    auto plan = planner().home(m, from);
    ASSERT_TRUE(plan) << plan.error().message;
    expect_within_urdf_limits(*plan, from, f, "home");
    for (int i = 0; i < 6; ++i) EXPECT_NEAR(plan->frames.back()[i], kHome[i], 1e-9);
  }
}

TEST(PlannerLimits, GripperJobsStayWithinTheUrdfsLimitsAtEveryFraction) {
  for (double opening : {0.090, 0.040, 0.0}) {
    const model::ServoDegrees from =
        opening == 0.0 ? model::ServoDegrees{90, 90, 90, 90, 90, 10} : kHome;
    for (double f : kFractions) {
      GripperRequest m;
      m.opening_m = opening;
      m.speed_fraction = f;
      auto plan = planner().gripper(m, from);
      ASSERT_TRUE(plan) << plan.error().message;
      expect_within_urdf_limits(*plan, from, f, "gripper to " + std::to_string(opening) + " m");
      // The pads end `opening` apart: M6 at 73 - opening / 2 / (0.714 mm per degree).
      EXPECT_NEAR(plan->frames.back()[5], 73.0 - opening / 2.0 / (0.005 / 7.0), 1e-6);
      for (int i = 0; i < 5; ++i) EXPECT_DOUBLE_EQ(plan->frames.back()[i], from[i]);
    }
  }
}

TEST(PlannerLimits, PickPlacesStayWithinTheUrdfsLimitsAtEveryFraction) {
  struct Case {
    Eigen::Vector3d pick, place;
    ObjectKind object;
    std::optional<double> yaw;
  };
  const std::vector<Case> cases{
      {{-0.130, -0.130, 0.020}, {-0.130, 0.130, 0.020}, ObjectKind::kBall, std::nullopt},
      {{0.160, -0.200, 0.020}, {0.200, 0.160, 0.020}, ObjectKind::kBox, -0.896},
      {{0.150, 0.100, 0.020}, {0.150, -0.100, 0.020}, ObjectKind::kUnknown, std::nullopt},
  };
  for (const Case& c : cases) {
    for (double f : kFractions) {
      PickPlaceRequest m;
      m.p_pick_m = c.pick;
      m.p_place_m = c.place;
      m.object = c.object;
      m.speed_fraction = f;
      auto plan = planner().pick_place(m, kHome, c.yaw);
      ASSERT_TRUE(plan) << plan.error().message;
      expect_within_urdf_limits(*plan, kHome, f,
                                std::string("pick and place of the ") + to_string(c.object));
    }
  }
}

TEST(PlannerLimits, CartesianTrajectoriesStayWithinTheUrdfsLimitsAtEveryFraction) {
  const std::vector<std::vector<Eigen::Vector3d>> paths{
      {{0.150, -0.080, 0.120},
       {0.200, -0.020, 0.090},
       {0.210, 0.040, 0.110},
       {0.160, 0.090, 0.140}},
      // A tight turn: the curvature, not the path's speed, bounds it.
      {{0.200, -0.050, 0.100}, {0.230, 0.000, 0.100}, {0.200, 0.050, 0.100}},
  };
  for (const auto& path : paths) {
    for (double cap : {0.0, 0.05}) {
      for (double f : kFractions) {
        TrajectoryRequest t;
        t.waypoints_m = path;
        t.speed_fraction = f;
        t.max_speed_m_s = cap;
        auto plan = planner().trajectory(t, kHome);
        ASSERT_TRUE(plan) << plan.error().message;
        expect_within_urdf_limits(*plan, kHome, f,
                                  "cartesian trajectory, gripper cap " + std::to_string(cap));
      }
    }
  }
}

TEST(PlannerLimits, JointWaypointTrajectoriesWithinEveryFractionStayWithinIt) {
  // Waypoints gentle enough for the slowest fraction asked of them: M1 40 deg in 1 s with a
  // clamped spline peaks near 1.5 x 40 = 60 deg/s, exactly 0.2 x 300; 30 deg in 1 s is safe.
  TrajectoryRequest t;
  t.joint_waypoints = {{0.0, {90, 90, 90, 90, 90, 73}},
                       {1.0, {110, 100, 80, 95, 90, 60}},
                       {2.0, {120, 110, 70, 100, 100, 50}},
                       {3.0, {100, 100, 80, 90, 90, 73}}};
  for (double f : kFractions) {
    t.speed_fraction = f;
    const model::ServoDegrees from{60, 80, 100, 80, 90, 73};  // an approach first
    auto plan = planner().trajectory(t, from);
    ASSERT_TRUE(plan) << plan.error().message;
    expect_within_urdf_limits(*plan, from, f, "joint-waypoint trajectory");
    for (int i = 0; i < 6; ++i)
      EXPECT_DOUBLE_EQ(plan->frames.back()[i], t.joint_waypoints.back().servo_deg[i]);
  }
}

// The planner's contract (planner.hpp): every plan within the rated speed times the job's
// speed fraction. Joint waypoints whose times need more than the fraction must be refused
// (LIMIT_EXCEEDED, naming the segment) or slowed; a plan that exceeds the fraction is neither.
TEST(PlannerLimits, JointWaypointsFasterThanTheFractionAreRefusedOrKeptToIt) {
  TrajectoryRequest t;
  // M1 60 deg in 0.5 s: about 180 deg/s at the peak, 0.6 of the rated 300.
  t.joint_waypoints = {{0.0, {90, 90, 90, 90, 90, 73}}, {0.5, {150, 90, 90, 90, 90, 73}}};
  for (double f : kFractions) {
    t.speed_fraction = f;
    auto plan = planner().trajectory(t, kHome);
    if (!plan) {
      EXPECT_LT(f, 0.6) << "refused at fraction " << f << ": " << plan.error().message;
      EXPECT_EQ(plan.error().failure, PlanFailure::kLimitExceeded) << plan.error().message;
      continue;
    }
    expect_within_urdf_limits(*plan, kHome, f, "fast joint-waypoint trajectory");
  }
}

// The speed fraction scales the speed, not the acceleration: a move the speed limit binds
// (M1 140 deg: 0.47 s of cruise at 300 deg/s against 0.05 s of ramp) takes the time-optimal
// trapezoid d / v + v / a at each fraction (to within a frame of rounding and stretch), so
// its cruise, the time less one ramp, doubles at half the fraction. (The whole time does not:
// 2 T(1) - T(0.5) = 1.5 v / a = 75 ms, almost four frames, whatever the distance.)
TEST(PlannerLimits, AMoveTheSpeedLimitBindsTakesTwiceTheCruiseAtHalfTheFraction) {
  const double d = 140.0;
  const double v = urdf_limits()[0].speed_deg_s, a = urdf_limits()[0].accel_deg_s2;
  const model::ServoDegrees from{20, 90, 90, 90, 90, 73};
  JointMoveRequest m;
  m.servo_deg = {160, 90, 90, 90, 90, 73};
  std::map<double, double> duration;
  for (double f : {1.0, 0.5}) {
    m.speed_fraction = f;
    auto plan = planner().joint_move(m, from);
    ASSERT_TRUE(plan) << plan.error().message;
    const double optimal = d / (f * v) + f * v / a;  // a trapezoid: d > (f v)^2 / a
    ASSERT_GT(d, f * v * f * v / a);
    EXPECT_GE(plan->duration_s(), optimal - 1e-9) << "faster than the limits allow at " << f;
    EXPECT_LE(plan->duration_s(), optimal + kFrameS + 1e-9) << "slower than needed at " << f;
    duration[f] = plan->duration_s();
  }
  const double cruise_full = duration[1.0] - v / a, cruise_half = duration[0.5] - 0.5 * v / a;
  // Each duration is within a frame of its optimum, so the doubling holds to two frames.
  EXPECT_GE(cruise_half, 2.0 * cruise_full - 2.0 * kFrameS)
      << "full " << duration[1.0] << " s, half " << duration[0.5] << " s";
  // At half speed the move cannot be shorter than the distance at half the rated speed.
  EXPECT_GE(duration[0.5], d / (0.5 * v));
}

}  // namespace
}  // namespace braccio::gateway
