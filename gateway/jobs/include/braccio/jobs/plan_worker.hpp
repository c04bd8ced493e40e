#pragma once
// PlanWorker: plans on a thread of its own, so that the io thread never waits for a plan and an
// e-stop, a cancel or a signal is acted on at once whatever is being planned.
//
// Requests are planned one at a time, in the order given. Each has a time limit (the planner
// refuses it with kTimedOut past it) and a ticket; abandon(ticket) stops its planning within
// about a millisecond, or drops it before it starts. Every result, abandoned ones too, is
// handed to `deliver`, which must run the given function on the owner's thread (the io
// thread's post); the owner knows by the ticket whether it still wants it. A request's
// AfterPlan (the job engine's preflight) runs on the worker's thread once its plan is made,
// within the same time limit: past the limit, or abandoned meanwhile, the result is that
// refusal instead of the plan. It cannot be stopped midway; it is skipped when the planning
// failed.
//
// Thread-safe. The destructor abandons the plan in progress, joins the thread and drops the
// requests not yet started (their Done never comes).

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <stop_token>
#include <thread>

#include "braccio/common/expected.hpp"
#include "braccio/planning/planner.hpp"

namespace braccio::gateway {

class PlanWorker {
 public:
  using Result = Expected<Plan, PlanError>;
  using Ticket = std::uint64_t;
  /// Called on the owner's thread with the ticket and its result.
  using Done = std::function<void(Ticket, Result)>;
  using Deliver = std::function<void(std::function<void()>)>;

  struct Request {
    MotionRequest motion;
    model::ServoDegrees start{};
    std::optional<double> object_yaw_rad;
  };
  /// Run on the worker's thread with a plan once it is made (see above).
  using AfterPlan = std::function<void(const Plan&)>;

  /// The planner must outlive the worker. `time_limit_s` > 0.
  PlanWorker(const Planner& planner, double time_limit_s, Deliver deliver);
  ~PlanWorker();
  PlanWorker(const PlanWorker&) = delete;
  PlanWorker& operator=(const PlanWorker&) = delete;

  Ticket plan(Request request, Done done, AfterPlan after_plan = {});
  /// Stops (or never starts) the planning of `ticket`; its Done still comes, with kAbandoned.
  void abandon(Ticket ticket);

 private:
  struct Task {
    Ticket ticket = 0;
    Request request;
    Done done;
    AfterPlan after_plan;
    std::stop_source stop;
  };
  void run(std::stop_token worker_stop);

  const Planner& planner_;
  const double time_limit_s_;
  Deliver deliver_;
  std::mutex mutex_;
  std::condition_variable_any wake_;
  std::deque<Task> waiting_;
  std::optional<std::stop_source> current_stop_;  // of the task being planned
  Ticket current_ = 0;
  Ticket next_ticket_ = 1;
  std::jthread thread_;  // last: started after, and joined before, everything above
};

}  // namespace braccio::gateway
