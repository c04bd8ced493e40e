#include "braccio/planning/plan_interrupt.hpp"

#include "plan_support.hpp"

namespace braccio::gateway {

PlanInterrupt::PlanInterrupt(std::stop_token stop, double time_limit_s, const char* limit_name)
    : stop_(std::move(stop)),
      deadline_(Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                   std::chrono::duration<double>(time_limit_s))),
      time_limit_s_(time_limit_s),
      limit_name_(limit_name) {}

std::optional<PlanError> PlanInterrupt::check() const {
  if (stop_.stop_requested())
    return PlanError{
        PlanFailure::kAbandoned, "planning abandoned: the job is no longer wanted", {}};
  if (deadline_ && Clock::now() >= *deadline_) {
    return PlanError{PlanFailure::kTimedOut,
                     "planning took longer than " + planning_detail::fmt(time_limit_s_, 1) +
                         " s (" + limit_name_ +
                         "): ask for fewer waypoints, a coarser sample_step_mm or a shorter "
                         "motion",
                     {}};
  }
  return std::nullopt;
}

}  // namespace braccio::gateway
