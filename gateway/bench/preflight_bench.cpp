// braccio-preflight-bench: what preflight (backend.mega.preflight) adds to a job's submission on
// the Mega backend, against the job's motion time. For each job, planned from home with the
// gateway's planner (the Mega's 20 ms frame, default speed 0.6): the motion time (the plan's
// duration), the preflight (JobEngine's preflight(): MegaBackend::dry_run on a fresh twin of the
// cell, then the judging), and their ratio; and what building a TwinWorld of the default scene
// costs (a stepped dry run builds one; the rest is stepping, the profile's Bullet solver). A
// run clear of every object is judged on the kinematics (cell_twin.hpp): the trajectory here.
// Goal: preflight <= 5 % of the motion time.
//
// The jobs: the lab report's ball pick/place (-130, -130, 20) -> (-130, 130, 20) mm, its box
// pick/place (160, -200, 20) -> (200, 60, 20) mm, and a Cartesian trajectory through 6
// waypoints. The cell is a board's (the default scene's table alone, the job's object put in).
// Each figure is the median of --repeats runs, on this thread (the engine runs it on its
// PlanWorker thread).
//
//   braccio-preflight-bench [--repeats 7]

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "braccio/backends/mega/mega_backend.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/jobs/job_engine.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/planning/planner.hpp"
#include "braccio/sim/scene.hpp"
#include "braccio/sim/twin_world.hpp"

using namespace braccio;
using namespace braccio::gateway;

namespace {

using Clock = std::chrono::steady_clock;

template <class F>
double median_s(int repeats, F&& f) {
  std::vector<double> t;
  for (int i = 0; i < repeats; ++i) {
    const auto start = Clock::now();
    f();
    t.push_back(std::chrono::duration<double>(Clock::now() - start).count());
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

struct Job {
  std::string name;
  MotionRequest request;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"braccio-preflight-bench: preflight time against the job's motion time"};
  int repeats = 7;
  app.add_option("--repeats", repeats, "runs per figure (the median is printed)")
      ->check(CLI::Range(1, 1000));
  CLI11_PARSE(app, argc, argv);

  const model::ArmModel arm = model::ArmModel::load(braccio::build_paths::urdf());
  const Planner planner(arm, Planner::Options{.servo_frame_s = MegaBackend::kServoFrameS});
  MegaBackendConfig config;
  config.device = "/dev/braccio-bench-no-port";  // never opened: dry_run needs no link
  const MegaBackend mega(arm, config);
  const model::ServoDegrees home = model::joints_to_servo(arm, arm.home());
  const sim::Scene default_scene = sim::load_scene(braccio::build_paths::scene());

  PickPlaceRequest ball;
  ball.p_pick_m = {-0.130, -0.130, 0.020};
  ball.p_place_m = {-0.130, 0.130, 0.020};
  ball.object = ObjectKind::kBall;
  PickPlaceRequest box;
  box.p_pick_m = {0.160, -0.200, 0.020};
  box.p_place_m = {0.200, 0.060, 0.020};
  box.object = ObjectKind::kBox;
  TrajectoryRequest path;
  path.waypoints_m = {{0.150, -0.150, 0.100}, {0.200, -0.080, 0.080}, {0.220, 0.000, 0.120},
                      {0.200, 0.080, 0.100},  {0.150, 0.150, 0.150},  {0.100, 0.200, 0.100}};
  const std::vector<Job> jobs = {
      {"ball pick/place", ball}, {"box pick/place", box}, {"trajectory, 6 waypoints", path}};

  std::printf("%-24s %8s %7s %12s %10s %8s %s\n", "job", "motion_s", "frames", "preflight_s",
              "build_s", "ratio", "verdict");
  bool all_met = true;
  for (const Job& job : jobs) {
    const auto plan = planner.plan(job.request, home);
    if (!plan) {
      std::printf("%-24s not planned: %s\n", job.name.c_str(), plan.error().message.c_str());
      return 1;
    }
    std::optional<JobFailure> verdict;
    const double preflight_s = median_s(
        repeats, [&] { verdict = preflight(mega, job.request, *plan, home, std::nullopt); });
    // The world a stepped dry run builds first: the default scene's (the cell and the object).
    const double build_s =
        median_s(repeats, [&] { const sim::TwinWorld world(arm, default_scene); });
    const double motion_s = plan->duration_s();
    const double ratio = preflight_s / motion_s;
    all_met = all_met && ratio <= 0.05;
    std::printf("%-24s %8.2f %7zu %12.4f %10.4f %7.2f%% %s\n", job.name.c_str(), motion_s,
                plan->frames.size(), preflight_s, build_s, 100.0 * ratio,
                verdict ? verdict->message.c_str() : "passed");
  }
  std::printf("goal (preflight <= 5 %% of the motion time): %s\n", all_met ? "met" : "NOT met");
  return 0;
}
