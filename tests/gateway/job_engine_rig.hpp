#pragma once
// The job engine's test rig: a real JobEngine on a FakeBackend (fake_backend.hpp) stepped by the
// test and a real JobStore, planning with the real planner on the engine's own plan worker
// thread. The plans' results are posted to an Inbox and run on the test's thread by settle(),
// so nothing reaches the engine behind the test's back. Every event is kept, with what the store
// held when it was announced. The arm, planner and home pose are default_arm.hpp's.
//
// A rig's backend and store must be built before its engine and outlive it: a test's rig derives
// first from a struct holding them, then from JobEngineRig, e.g.
//
//   struct Parts { FakeBackend backend; InMemoryJobStore store; };
//   struct Rig : Parts, JobEngineRig {
//     Rig() : Parts{FakeBackend({}, home()), InMemoryJobStore(100)}, JobEngineRig(backend, store)
//     {}
//   };
//
// Single-threaded: the rig's calls from the test's thread only (the plan worker only posts).
// A wait that runs out (settle(), a submit never answered) fails the test and returns.

#include <gtest/gtest.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "braccio/jobs/job_engine.hpp"
#include "braccio/jobs/job_store.hpp"
#include "default_arm.hpp"
#include "fake_backend.hpp"

namespace braccio::gateway::test_support {

static_assert(FakeBackend::kServoFrameS == kServoFrameS, "the planner plans for the fake's frame");

/// The lab report's ball pick and place as a client submits it: picked at the point given (mm),
/// put at (-130, 130, 20) mm.
inline v1::JobSpec ball_pick_place_spec(double pick_x_mm = -130, double pick_y_mm = -130,
                                        double pick_z_mm = 20) {
  v1::JobSpec spec;
  v1::PickPlace* m = spec.mutable_pick_place();
  m->mutable_pick()->set_x_mm(pick_x_mm);
  m->mutable_pick()->set_y_mm(pick_y_mm);
  m->mutable_pick()->set_z_mm(pick_z_mm);
  m->mutable_place()->set_x_mm(-130);
  m->mutable_place()->set_y_mm(130);
  m->mutable_place()->set_z_mm(20);
  m->set_object(v1::OBJECT_KIND_BALL);
  return spec;
}

/// What the engine's plan worker hands back, run on the test's thread when it asks.
class Inbox {
 public:
  void post(std::function<void()> f) {
    std::lock_guard lock(mutex_);
    items_.push_back(std::move(f));
    arrived_.notify_one();
  }
  /// Runs one item, waiting up to `timeout` for it; false if none came.
  bool run_one(std::chrono::milliseconds timeout) {
    std::unique_lock lock(mutex_);
    if (!arrived_.wait_for(lock, timeout, [this] { return !items_.empty(); })) return false;
    std::function<void()> f = std::move(items_.front());
    items_.pop_front();
    lock.unlock();
    f();
    return true;
  }

 private:
  std::mutex mutex_;
  std::condition_variable arrived_;
  std::deque<std::function<void()>> items_;
};

/// Who submits a job: its client key (empty: none), the client's name and session.
struct Submitter {
  std::string key;
  std::string client = "alice";
  std::uint64_t session = 7;
};

class JobEngineRig {
 private:
  // First: the engine's callbacks use them.
  FakeBackend& arm_;
  JobStore& store_;

 public:
  struct Event {
    v1::Job job;
    std::uint64_t session = 0;
    std::optional<v1::Job> on_record;  // what the store held when the event was announced
  };
  /// The engine drives `arm` itself.
  JobEngineRig(FakeBackend& arm, JobStore& store, JobEngine::Options options = {})
      : JobEngineRig(arm, arm, store, options) {}
  /// The engine drives `driven` (a Backend wrapped around `arm`); the test steps `arm`.
  JobEngineRig(FakeBackend& arm, Backend& driven, JobStore& store, JobEngine::Options options = {})
      : arm_(arm),
        store_(store),
        engine(
            planner(), driven, store, options,
            [this](const v1::Job& job, std::uint64_t session) {
              events.push_back({job, session, store_.get(job.job_id())});
            },
            [this](std::function<void()> f) { inbox.post(std::move(f)); }) {}
  JobEngineRig(const JobEngineRig&) = delete;
  JobEngineRig& operator=(const JobEngineRig&) = delete;

  /// Runs the plans' results until nothing is being planned (failing after plan_timeout).
  void settle() {
    while (engine.planning()) {
      if (!inbox.run_one(plan_timeout)) {
        ADD_FAILURE() << "no plan came back within " << plan_timeout.count() << " ms";
        return;
      }
    }
  }
  /// Submits and waits for the answer; keeps what the store held when it was answered.
  v1::SubmitJobReply submit_reply(const v1::JobSpec& spec, const Submitter& by = {}) {
    std::optional<v1::SubmitJobReply> reply;
    engine.submit(
        spec, by.client, by.session,
        [&](const v1::SubmitJobReply& r) {
          reply = r;
          if (r.job_id() != 0) answered_on_record = store_.get(r.job_id());
        },
        by.key);
    settle();
    EXPECT_TRUE(reply) << "submit was never answered";
    return reply.value_or(v1::SubmitJobReply());
  }
  /// Submits, expects the job QUEUED, and returns its id.
  std::uint64_t submit(const v1::JobSpec& spec, const Submitter& by = {}) {
    const v1::SubmitJobReply r = submit_reply(spec, by);
    EXPECT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
    return r.job_id();
  }
  v1::Job job(std::uint64_t id) const {
    auto j = engine.get(id);
    EXPECT_TRUE(j) << id;
    return j ? *j : v1::Job();
  }
  v1::JobState state(std::uint64_t id) const { return job(id).state(); }

  /// One servo frame of the fake arm, its state handed to the engine, then settle(): a job
  /// that ended may have started the next one's planning.
  BackendState step() {
    BackendState s = arm_.step();
    engine.on_state(s);
    settle();
    return s;
  }
  void steps(int n) {
    for (int i = 0; i < n; ++i) step();
  }
  /// Steps until every job has ended and the arm's queue is dry, then `extra` more frames;
  /// returns the frames stepped.
  int run_until_idle(int extra = 3, int max_frames = 20000) {
    int n = 0;
    while (n < max_frames && (arm_.queued() > 0 || engine.running() != nullptr ||
                              engine.queued() > 0 || engine.planning())) {
      step();
      ++n;
    }
    for (int i = 0; i < extra; ++i, ++n) step();
    return n;
  }

  std::vector<v1::Job> events_of(std::uint64_t id) const {
    std::vector<v1::Job> out;
    for (const Event& e : events) {
      if (e.job.job_id() == id) out.push_back(e.job);
    }
    return out;
  }
  /// The job's states as announced, each change once.
  std::vector<v1::JobState> states_of(std::uint64_t id) const {
    std::vector<v1::JobState> out;
    for (const v1::Job& j : events_of(id)) {
      if (out.empty() || out.back() != j.state()) out.push_back(j.state());
    }
    return out;
  }
  /// The setpoints pushed from the `index`-th push on (0-based, every push in order).
  std::vector<model::ServoDegrees> pushed_from(std::size_t index) const {
    std::vector<model::ServoDegrees> out;
    for (std::size_t i = index; i < arm_.pushed().size(); ++i)
      out.push_back(arm_.pushed()[i].servo_deg);
    return out;
  }

  std::chrono::milliseconds plan_timeout{10000};
  std::vector<Event> events;
  std::optional<v1::Job> answered_on_record;  // of the last submit_reply() answered with an id
  Inbox inbox;  // before the engine: its worker may post until the engine is gone
  JobEngine engine;
};

}  // namespace braccio::gateway::test_support
