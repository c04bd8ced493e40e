// ShadowTwin (braccio/backends/mega/shadow_twin.hpp): a real TwinWorld of the default cell that
// follows, on its own thread, the poses a firmware reports played. Fed here as MegaBackend's io
// thread feeds it: one status per servo frame, with the pose of a pick and place the project's
// planner made; waits are for conditions, with generous bounds, never for a time.

#include "braccio/backends/mega/shadow_twin.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <future>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "braccio/common/build_paths.hpp"
#include "braccio/planning/planner.hpp"
#include "braccio/sim/scene.hpp"
#include "default_arm.hpp"

namespace braccio::gateway {
namespace {

using namespace std::chrono_literals;
using test_support::arm;
using test_support::home;
using test_support::planner;
using Clock = std::chrono::steady_clock;

sim::Scene default_cell() { return sim::load_scene(braccio::build_paths::scene()); }

// The lab report's first task: the ball from (-130, -130) to (-130, 130) mm, from home.
Plan ball_pick_place() {
  PickPlaceRequest r;
  r.p_pick_m = {-0.130, -0.130, 0.020};
  r.p_place_m = {-0.130, 0.130, 0.020};
  r.object = ObjectKind::kBall;
  auto plan = planner().pick_place(r, home(), std::nullopt);
  EXPECT_TRUE(plan) << plan.error().message;
  EXPECT_TRUE(plan && plan->grasp);
  return plan ? *plan : Plan{};
}

const ObjectReport* find(const std::vector<ObjectReport>& objects, const std::string& name) {
  for (const ObjectReport& o : objects) {
    if (o.name == name) return &o;
  }
  return nullptr;
}

double distance_xy_m(const ObjectReport& o, double x_m, double y_m) {
  const Eigen::Vector3d p = o.X_WO.translation();
  return std::hypot(p.x() - x_m, p.y() - y_m);
}

// Waits until the shadow has stepped `frames` servo frames in all; false if it has not within
// `timeout`.
bool stepped_to(const ShadowTwin& shadow, std::int64_t frames,
                std::chrono::milliseconds timeout = 30s) {
  const auto deadline = Clock::now() + timeout;
  while (shadow.frames_stepped() < frames) {
    if (Clock::now() >= deadline) return false;
    std::this_thread::sleep_for(100us);
  }
  return true;
}

// The frames stepped once the shadow has stopped stepping (no change for a second: a full
// queue's 50 statuses take a fraction of that each).
std::int64_t once_idle(const ShadowTwin& shadow) {
  std::int64_t last = shadow.frames_stepped();
  auto changed = Clock::now();
  const auto deadline = changed + 120s;
  while (Clock::now() - changed < 1s && Clock::now() < deadline) {
    std::this_thread::sleep_for(20ms);
    const std::int64_t now = shadow.frames_stepped();
    if (now != last) {
      last = now;
      changed = Clock::now();
    }
  }
  return last;
}

TEST(ShadowTwin, ThePlayedPosesOfAPickPredictTheBallHeldThroughTheCarryThenPlaced) {
  const Plan plan = ball_pick_place();
  ASSERT_TRUE(plan.grasp);
  const int close = plan.phases[2].first_frame;
  ASSERT_EQ(plan.phases[2].name, "close");
  ASSERT_GT(plan.grasp->held_until - plan.grasp->held_from, 20) << "a carry too short to judge";
  ShadowTwin shadow(arm(), default_cell());

  // One status per frame, each waited for as the io thread's 20 ms would let it be stepped;
  // then 25 more of the last pose (the firmware reports it while it holds).
  const int frames = static_cast<int>(plan.frames.size());
  for (int k = 0; k < frames + 25; ++k) {
    const model::ServoDegrees& pose =
        plan.frames[static_cast<std::size_t>(std::min(k, frames - 1))];
    shadow.follow(1, static_cast<std::uint32_t>(k + 1), pose);
    ASSERT_TRUE(stepped_to(shadow, k + 1)) << "frame " << k << " was not stepped";
    const std::vector<ObjectReport> objects = shadow.objects();
    ASSERT_EQ(objects.size(), 2u);
    for (const ObjectReport& o : objects) ASSERT_TRUE(o.predicted) << o.name << ", frame " << k;
    const ObjectReport* ball = find(objects, "ball");
    ASSERT_NE(ball, nullptr);
    if (k < close) {
      EXPECT_NE(ball->grasp, ObjectGrasp::kHeld) << "frame " << k;
      EXPECT_LT(distance_xy_m(*ball, -0.130, -0.130), 0.001) << "frame " << k;
    }
    if (k >= plan.grasp->held_from && k < plan.grasp->held_until) {
      EXPECT_EQ(ball->grasp, ObjectGrasp::kHeld)
          << "frame " << k << " (" << plan.phases[plan.phase_at(k)].name
          << "): " << to_string(ball->grasp);
    }
  }
  EXPECT_EQ(shadow.frames_stepped(), frames + 25);

  // Put down: at the place point, on the table, let go. The box was never touched.
  const std::vector<ObjectReport> end = shadow.objects();
  const ObjectReport* ball = find(end, "ball");
  ASSERT_NE(ball, nullptr);
  EXPECT_LT(distance_xy_m(*ball, -0.130, 0.130), 0.005) << ball->X_WO.translation().transpose();
  EXPECT_NEAR(ball->X_WO.translation().z(), 0.020, 0.002);
  EXPECT_NE(ball->grasp, ObjectGrasp::kHeld);
  const ObjectReport* box = find(end, "box");
  ASSERT_NE(box, nullptr);
  EXPECT_LT(distance_xy_m(*box, 0.160, -0.200), 0.001) << box->X_WO.translation().transpose();
}

TEST(ShadowTwin, ItsObjectsAreMarkedPredictedBeforeItStepsAndAfter) {
  const sim::Scene cell = default_cell();
  ShadowTwin shadow(arm(), cell);
  // Before any status: the cell as it starts.
  const std::vector<ObjectReport> before = shadow.objects();
  ASSERT_EQ(before.size(), cell.objects.size());
  for (std::size_t i = 0; i < before.size(); ++i) {
    EXPECT_EQ(before[i].name, cell.objects[i].name);
    EXPECT_TRUE(before[i].predicted) << before[i].name;
    EXPECT_EQ(before[i].grasp, ObjectGrasp::kFree) << before[i].name;
    EXPECT_TRUE(before[i].X_WO.isApprox(cell.objects[i].X_WO, 1e-12)) << before[i].name;
  }
  for (std::uint32_t f = 1; f <= 10; ++f) {
    shadow.follow(1, f, home());
    ASSERT_TRUE(stepped_to(shadow, f));
  }
  const std::vector<ObjectReport> after = shadow.objects();
  ASSERT_EQ(after.size(), cell.objects.size());
  for (const ObjectReport& o : after) {
    EXPECT_TRUE(o.predicted) << o.name;
    EXPECT_EQ(o.grasp, ObjectGrasp::kFree) << o.name << ": " << to_string(o.grasp);
  }
}

// follow() is called on the serial io thread: it never waits for the physics. A burst of 5000
// statuses (100 s of them) comes back long before the shadow could step them; what it keeps are
// the newest (the header's contract: the oldest are dropped).
TEST(ShadowTwin, AFullQueueDropsTheOldestStatusesWithoutBlockingTheCaller) {
  ShadowTwin shadow(arm(), default_cell());
  shadow.follow(1, 1, home());
  ASSERT_TRUE(stepped_to(shadow, 1)) << "the shadow never built its world";

  constexpr std::uint32_t kBurst = 5000;
  for (std::uint32_t f = 2; f <= kBurst + 1; ++f) shadow.follow(1, f, home());
  const std::int64_t after_burst = once_idle(shadow);
  // Followed one by one, each would have been a frame: most were dropped instead.
  EXPECT_LT(after_burst, kBurst / 2) << "the burst was stepped whole: follow() waited for it";

  // The last status stepped was the newest (frame kBurst + 1): the next frame is one step. Had
  // the newest been dropped, the gap from an old one would be stepped (10 frames at most).
  shadow.follow(1, kBurst + 2, home());
  ASSERT_TRUE(stepped_to(shadow, after_burst + 1));
  EXPECT_EQ(once_idle(shadow), after_burst + 1);
}

// Destroyed on another thread; true if the destructor returned within `timeout`. (If it never
// does, its thread is left behind: the test fails rather than hangs.)
bool destroyed_within(std::unique_ptr<ShadowTwin> shadow, std::chrono::seconds timeout) {
  auto gone = std::make_shared<std::promise<void>>();
  std::future<void> done = gone->get_future();
  std::thread([shadow = std::move(shadow), gone]() mutable {
    shadow.reset();
    gone->set_value();
  }).detach();
  return done.wait_for(timeout) == std::future_status::ready;
}

TEST(ShadowTwin, StoppingItMidRunJoinsItsThreadPromptly) {
  // Mid-run: a pick's poses queued faster than they are stepped, the physics busy.
  const Plan plan = ball_pick_place();
  auto busy = std::make_unique<ShadowTwin>(arm(), default_cell());
  for (std::size_t k = 0; k < plan.frames.size(); ++k)
    busy->follow(1, static_cast<std::uint32_t>(k + 1), plan.frames[k]);
  ASSERT_TRUE(stepped_to(*busy, 1));
  EXPECT_TRUE(destroyed_within(std::move(busy), 10s)) << "stopping it mid-run did not return";

  // Idle: waiting for a status that never comes.
  auto idle = std::make_unique<ShadowTwin>(arm(), default_cell());
  idle->follow(1, 1, home());
  ASSERT_TRUE(stepped_to(*idle, 1));
  EXPECT_TRUE(destroyed_within(std::move(idle), 10s)) << "stopping it idle did not return";
}

}  // namespace
}  // namespace braccio::gateway
