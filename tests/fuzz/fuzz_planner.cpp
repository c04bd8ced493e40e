// fuzz_planner: bytes as a braccio.v1 JobSpec (as SubmitJob carries it), through the job-spec
// mapping and the planner, from the arm at home, with the planner the gateway builds from the
// default limits. A returned plan must hold what the planner promises: finite frames within
// every servo's range, speed and acceleration, above the floor, no longer than the maximum job
// duration, with consistent phases and grasp checks. A refusal must say why.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "braccio/api.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/jobs/job_spec_mapping.hpp"
#include "braccio/model/floor_guard.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/planning/planner.hpp"
#include "braccio/server/server.hpp"
#include "fuzz_check.hpp"

namespace {

using braccio::gateway::Plan;
using braccio::gateway::Planner;
using braccio::model::kJointCount;
using braccio::model::ServoDegrees;

constexpr double kServoFrameS = 0.02;  // the twin's and the Mega's
// Rounding in the planner's own checks (it compares against 1 + 1e-9); more is a real excess.
constexpr double kTolerance = 1e-6;

const braccio::model::ArmModel& arm() {
  static const braccio::model::ArmModel m =
      braccio::model::ArmModel::load(braccio::build_paths::urdf());
  return m;
}

const Planner& planner() {
  static const Planner p(
      arm(), braccio::gateway::planner_options(braccio::gateway::LimitsConfig{}, kServoFrameS));
  return p;
}

std::string describe(const ServoDegrees& s) {
  std::ostringstream out;
  out.precision(17);
  for (int i = 0; i < kJointCount; ++i) out << (i ? ", " : "") << s[static_cast<std::size_t>(i)];
  return out.str();
}

void check_plan(const Plan& plan, const ServoDegrees& start) {
  const Planner& p = planner();
  const std::string at = " (plan of " + std::to_string(plan.frames.size()) + " frames)";
  FUZZ_CHECK(plan.servo_frame_s == kServoFrameS,
             "servo_frame_s = " + std::to_string(plan.servo_frame_s) + at);
  FUZZ_CHECK(plan.duration_s() <= p.options().max_job_duration_s + 1e-9,
             "the plan lasts " + std::to_string(plan.duration_s()) + " s, more than " +
                 std::to_string(p.options().max_job_duration_s) + at);
  for (std::size_t k = 0; k < plan.frames.size(); ++k) {
    const ServoDegrees& f = plan.frames[k];
    for (int j = 0; j < kJointCount; ++j) {
      const double v = f[static_cast<std::size_t>(j)];
      const braccio::model::ServoRange r =
          braccio::model::servo_range(arm(), arm().actuated_joint_id(j));
      FUZZ_CHECK(std::isfinite(v) && v >= r.low_deg - kTolerance && v <= r.high_deg + kTolerance,
                 "frame " + std::to_string(k) + " M" + std::to_string(j + 1) + " = " +
                     std::to_string(v) + " is outside " + std::to_string(r.low_deg) + ".." +
                     std::to_string(r.high_deg) + at);
    }
    const auto q = braccio::model::servo_to_joints(arm(), f);
    FUZZ_CHECK(q.has_value(), "frame " + std::to_string(k) + ": " + q.error() + at);
    const auto below = braccio::model::check_floor(arm(), *q);
    FUZZ_CHECK(!below, "frame " + std::to_string(k) + " [" + describe(f) +
                           "] is below the floor: " + (below ? below->message : "") + at);
  }
  // At the rated speed (fraction 1): whatever fraction the job asked for, no plan is faster.
  const braccio::gateway::LimitUsage u = braccio::gateway::measure_limits(
      start, plan.frames, p.timing().speed_at(1.0), p.limits().max_accel_deg_s2, kServoFrameS);
  FUZZ_CHECK(u.speed <= 1.0 + kTolerance && u.accel <= 1.0 + kTolerance,
             "speed " + std::to_string(u.speed) + " and acceleration " + std::to_string(u.accel) +
                 " of the limits, worst M" + std::to_string(u.worst_joint + 1) + " at frame " +
                 std::to_string(u.worst_frame) + at);
  FUZZ_CHECK(plan.end == (plan.frames.empty() ? start : plan.frames.back()),
             "plan.end [" + describe(plan.end) + "] is not where the frames end" + at);
  const int count = static_cast<int>(plan.frames.size());
  FUZZ_CHECK(!plan.phases.empty() && plan.phases.front().first_frame == 0,
             "the first phase does not start at frame 0" + at);
  for (std::size_t i = 0; i < plan.phases.size(); ++i) {
    const auto& ph = plan.phases[i];
    FUZZ_CHECK(!ph.name.empty(), "phase " + std::to_string(i) + " has no name" + at);
    FUZZ_CHECK(ph.first_frame >= 0 && ph.first_frame <= count &&
                   (i == 0 || ph.first_frame >= plan.phases[i - 1].first_frame),
               "phase '" + ph.name + "' starts at frame " + std::to_string(ph.first_frame) + at);
  }
  if (plan.grasp) {
    const auto& g = *plan.grasp;
    FUZZ_CHECK(0 <= g.lift_from && g.lift_from <= g.held_from && g.held_from <= g.held_until &&
                   g.held_until <= count,
               "grasp check frames " + std::to_string(g.lift_from) + ", " +
                   std::to_string(g.held_from) + ", " + std::to_string(g.held_until) + at);
  }
  for (const std::string& w : plan.warnings) FUZZ_CHECK(!w.empty(), "an empty warning" + at);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  braccio::v1::JobSpec spec;
  if (!spec.ParseFromArray(data, static_cast<int>(size))) return 0;  // the session answers these
  const auto request = braccio::gateway::to_motion_request(spec);
  if (!request) {
    braccio::fuzz::trace("mapping refused: " + request.error().message());
    FUZZ_CHECK(
        request.error().code() != braccio::v1::ERROR_CODE_UNSPECIFIED &&
            !request.error().message().empty(),
        "a refused JobSpec without a code or a message: '" + request.error().message() + "'");
    return 0;
  }
  const ServoDegrees start = braccio::model::joints_to_servo(arm(), arm().home());
  const auto plan = planner().plan(*request, start);
  if (!plan) {
    braccio::fuzz::trace("plan refused: " + plan.error().message);
    FUZZ_CHECK(!plan.error().message.empty(), "a refused plan without a message");
    FUZZ_CHECK(
        braccio::gateway::to_error(plan.error()).code() != braccio::v1::ERROR_CODE_UNSPECIFIED,
        "a refused plan without an error code: " + plan.error().message);
    return 0;
  }
  braccio::fuzz::trace("planned " + std::to_string(plan->frames.size()) + " frames, " +
                       std::to_string(plan->phases.size()) + " phases, " +
                       std::to_string(plan->warnings.size()) + " warnings");
  check_plan(*plan, start);
  return 0;
}
