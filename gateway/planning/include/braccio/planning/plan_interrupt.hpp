#pragma once
// PlanInterrupt: when a plan being made must end early. The planner asks it between IK samples
// and between frames (microseconds of work apart), so a plan ends soon after it is abandoned
// (an e-stop, a cancel, a shutdown: nobody wants it any more) or passes its time limit: within
// a millisecond, but for a long trajectory's spline, which is solved in one piece first (some
// 25 ms for the largest the default limits allow). Cheap to ask: an atomic load, a clock read.

#include <chrono>
#include <optional>
#include <stop_token>

#include "braccio/planning/plan.hpp"

namespace braccio::gateway {

class PlanInterrupt {
 public:
  using Clock = std::chrono::steady_clock;

  /// Never interrupts.
  PlanInterrupt() = default;
  /// Interrupts once `stop` is requested (kAbandoned) or `time_limit_s` from now (kTimedOut;
  /// the message names the limit and `limit_name`, the config key that sets it).
  PlanInterrupt(std::stop_token stop, double time_limit_s, const char* limit_name);

  /// The refusal that ends the plan now, or nothing.
  std::optional<PlanError> check() const;

 private:
  std::stop_token stop_;
  std::optional<Clock::time_point> deadline_;
  double time_limit_s_ = 0.0;
  const char* limit_name_ = "";
};

}  // namespace braccio::gateway
