// Planning off the io thread: the planner's interrupt, and the worker that plans in order,
// within a time limit, and stops a plan nobody wants.
#include "braccio/jobs/plan_worker.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <vector>

#include "braccio/model/servo_calibration.hpp"
#include "braccio/planning/planner.hpp"
#include "default_arm.hpp"

namespace braccio::gateway {
namespace {

using test_support::arm;
using test_support::home;
using test_support::planner;

// The largest trajectory the default limits allow: 2000 waypoints on five turns of a circle,
// sampled every 0.1 mm (about 18 850 IK samples; some 100 ms of planning on this machine).
TrajectoryRequest largest_trajectory() {
  TrajectoryRequest t;
  const int n = static_cast<int>(planner().options().max_waypoints);
  for (int i = 0; i < n; ++i) {
    const double a = 5.0 * 2.0 * M_PI * i / n;
    t.waypoints_m.emplace_back(0.200 + 0.060 * std::cos(a), 0.060 * std::sin(a), 0.150);
  }
  t.sample_step_m = 0.0001;
  t.speed_fraction = 1.0;
  return t;
}

JointMoveRequest joint_move(const model::ServoDegrees& target) { return {target, 0.5}; }

// Collects what the worker hands back, as the io thread's post would.
class Results {
 public:
  PlanWorker::Deliver deliver() {
    return [this](std::function<void()> f) {
      std::lock_guard lock(mutex_);
      f();  // the test's Done only records
      arrived_.notify_all();
    };
  }
  PlanWorker::Done record() {
    return [this](PlanWorker::Ticket t, PlanWorker::Result r) {
      tickets.push_back(t);
      results.push_back(std::move(r));
    };
  }
  /// Waits until `n` results have come (10 s at most).
  bool wait_for(std::size_t n) {
    std::unique_lock lock(mutex_);
    return arrived_.wait_for(lock, std::chrono::seconds(10), [&] { return results.size() >= n; });
  }
  std::vector<PlanWorker::Ticket> tickets;
  std::vector<PlanWorker::Result> results;

 private:
  std::mutex mutex_;
  std::condition_variable arrived_;
};

TEST(PlanInterrupt, ARequestedStopEndsAPlanAsAbandoned) {
  std::stop_source stop;
  stop.request_stop();
  const PlanInterrupt interrupt(stop.get_token(), 60.0, "limits.max_planning_s");
  auto plan = planner().trajectory(largest_trajectory(), home(), interrupt);
  ASSERT_FALSE(plan);
  EXPECT_EQ(plan.error().failure, PlanFailure::kAbandoned) << plan.error().message;
}

TEST(PlanInterrupt, APassedTimeLimitEndsAPlanNamingTheLimitAndItsKey) {
  std::stop_source stop;
  const PlanInterrupt interrupt(stop.get_token(), 0.0, "limits.max_planning_s");
  for (const MotionRequest& r : {MotionRequest(largest_trajectory()),
                                 MotionRequest(joint_move({60, 80, 110, 100, 90, 40}))}) {
    auto plan = planner().plan(r, home(), {}, interrupt);
    ASSERT_FALSE(plan);
    EXPECT_EQ(plan.error().failure, PlanFailure::kTimedOut);
    EXPECT_NE(plan.error().message.find("longer than 0.0 s (limits.max_planning_s)"),
              std::string::npos)
        << plan.error().message;
  }
}

TEST(PlanInterrupt, WithoutAStopOrALimitThePlanIsTheSameAsWithoutAnInterrupt) {
  std::stop_source stop;
  const PlanInterrupt interrupt(stop.get_token(), 60.0, "limits.max_planning_s");
  TrajectoryRequest t = largest_trajectory();
  t.sample_step_m = 0.002;
  auto with = planner().trajectory(t, home(), interrupt);
  auto without = planner().trajectory(t, home());
  ASSERT_TRUE(with) << with.error().message;
  ASSERT_TRUE(without) << without.error().message;
  ASSERT_EQ(with->frames.size(), without->frames.size());
  EXPECT_EQ(with->frames.back(), without->frames.back());
}

TEST(PlanWorker, PlansInTheOrderGivenAndHandsEachResultBackWithItsTicket) {
  Results got;
  PlanWorker worker(planner(), 5.0, got.deliver());
  const model::ServoDegrees a{60, 80, 110, 100, 90, 40};
  const model::ServoDegrees b{120, 100, 80, 80, 60, 60};
  const auto ta = worker.plan({joint_move(a), home(), {}}, got.record());
  const auto tb = worker.plan({joint_move(b), a, {}}, got.record());
  ASSERT_TRUE(got.wait_for(2));
  EXPECT_EQ(got.tickets, (std::vector<PlanWorker::Ticket>{ta, tb}));
  ASSERT_TRUE(got.results[0] && got.results[1]);
  EXPECT_EQ(got.results[0]->end, a);
  EXPECT_EQ(got.results[1]->end, b);
}

TEST(PlanWorker, AnAbandonedPlanStopsPartWayAndTheNextIsStillPlanned) {
  Results got;
  PlanWorker worker(planner(), 60.0, got.deliver());
  const auto big = worker.plan({largest_trajectory(), home(), {}}, got.record());
  const auto waiting = worker.plan({largest_trajectory(), home(), {}}, got.record());
  const auto small =
      worker.plan({joint_move({60, 80, 110, 100, 90, 40}), home(), {}}, got.record());
  // The big plan takes far longer than this; abandoned, it ends without its plan.
  std::this_thread::sleep_for(std::chrono::milliseconds(5));
  worker.abandon(big);
  worker.abandon(waiting);  // not started yet: never planned
  ASSERT_TRUE(got.wait_for(3));
  EXPECT_EQ(got.tickets, (std::vector<PlanWorker::Ticket>{big, waiting, small}));
  ASSERT_FALSE(got.results[0]);
  EXPECT_EQ(got.results[0].error().failure, PlanFailure::kAbandoned);
  ASSERT_FALSE(got.results[1]);
  EXPECT_EQ(got.results[1].error().failure, PlanFailure::kAbandoned);
  EXPECT_TRUE(got.results[2]) << got.results[2].error().message;
}

TEST(PlanWorker, APlanPastTheTimeLimitIsRefusedAsTimedOut) {
  Results got;
  PlanWorker worker(planner(), 0.001, got.deliver());
  worker.plan({largest_trajectory(), home(), {}}, got.record());
  ASSERT_TRUE(got.wait_for(1));
  ASSERT_FALSE(got.results[0]);
  EXPECT_EQ(got.results[0].error().failure, PlanFailure::kTimedOut);
}

TEST(PlanWorker, DestroyingTheWorkerMidPlanDoesNotWaitForThePlan) {
  Results got;
  {
    PlanWorker worker(planner(), 60.0, got.deliver());
    worker.plan({largest_trajectory(), home(), {}}, got.record());
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }  // joined here: the plan was interrupted, so it delivered an abandoned result
  ASSERT_EQ(got.results.size(), 1u);
  ASSERT_FALSE(got.results[0]);
  EXPECT_EQ(got.results[0].error().failure, PlanFailure::kAbandoned);
}

TEST(PlanWorker, RefusesATimeLimitThatIsNotPositive) {
  Results got;
  EXPECT_THROW(PlanWorker(planner(), 0.0, got.deliver()), std::invalid_argument);
}

}  // namespace
}  // namespace braccio::gateway
