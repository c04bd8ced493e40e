#include "braccio/jobs/plan_worker.hpp"

#include <stdexcept>

namespace braccio::gateway {

PlanWorker::PlanWorker(const Planner& planner, double time_limit_s, Deliver deliver)
    : planner_(planner), time_limit_s_(time_limit_s), deliver_(std::move(deliver)) {
  if (!(time_limit_s > 0.0)) throw std::invalid_argument("plan worker: the time limit must be > 0");
  thread_ = std::jthread([this](std::stop_token stop) { run(stop); });
}

PlanWorker::~PlanWorker() {
  {
    std::lock_guard lock(mutex_);
    if (current_stop_) current_stop_->request_stop();
  }
  thread_.request_stop();
  if (thread_.joinable()) thread_.join();
}

PlanWorker::Ticket PlanWorker::plan(Request request, Done done, AfterPlan after_plan) {
  std::lock_guard lock(mutex_);
  const Ticket ticket = next_ticket_++;
  waiting_.push_back({ticket, std::move(request), std::move(done), std::move(after_plan), {}});
  wake_.notify_one();
  return ticket;
}

void PlanWorker::abandon(Ticket ticket) {
  std::lock_guard lock(mutex_);
  if (ticket == current_ && current_stop_) current_stop_->request_stop();
  for (Task& t : waiting_) {
    if (t.ticket == ticket) t.stop.request_stop();
  }
}

void PlanWorker::run(std::stop_token worker_stop) {
  for (;;) {
    Task task;
    {
      std::unique_lock lock(mutex_);
      if (!wake_.wait(lock, worker_stop, [this] { return !waiting_.empty(); })) return;
      task = std::move(waiting_.front());
      waiting_.pop_front();
      current_ = task.ticket;
      current_stop_ = task.stop;
    }
    const PlanInterrupt interrupt(task.stop.get_token(), time_limit_s_, "limits.max_planning_s");
    // Abandoned while waiting: not planned at all.
    Result result = interrupt.check() ? Result(unexpected(*interrupt.check()))
                                      : planner_.plan(task.request.motion, task.request.start,
                                                      task.request.object_yaw_rad, interrupt);
    if (result && task.after_plan) {
      task.after_plan(*result);
      if (auto stop = interrupt.check()) result = unexpected(*stop);
    }
    {
      std::lock_guard lock(mutex_);
      current_ = 0;
      current_stop_.reset();
    }
    deliver_([done = std::move(task.done), ticket = task.ticket,
              result = std::move(result)]() mutable { done(ticket, std::move(result)); });
  }
}

}  // namespace braccio::gateway
