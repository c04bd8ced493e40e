// The twin's benchmark: the real-time factor of the full pick/place scene (arm, ball, box: the
// demo's script) on one core, and the peak memory.
//
//   braccio-twin-bench [--scene FILE] [--repeat N]
//
// Real-time factor = simulated seconds / wall-clock seconds for the whole script, physics and
// state out included (script planning and world building excluded, and reported apart).

#include <sched.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <string>

#include "braccio/common/build_paths.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/sim/scene.hpp"
#include "braccio/sim/scripted_pick_place.hpp"
#include "braccio/sim/twin_world.hpp"

using namespace braccio;
using Clock = std::chrono::steady_clock;

int main(int argc, char** argv) {
  std::string scene_path = braccio::build_paths::scene().string();
  int repeat = 3;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--scene") && i + 1 < argc) {
      scene_path = argv[++i];
    } else if (!std::strcmp(argv[i], "--repeat") && i + 1 < argc) {
      repeat = std::max(1, std::atoi(argv[++i]));
    } else {
      std::fprintf(stderr, "usage: %s [--scene FILE] [--repeat N]\n", argv[0]);
      return 2;
    }
  }
  // One core: the twin is single-threaded, and pinning keeps the figure from wandering.
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(0, &one);
  const bool pinned = sched_setaffinity(0, sizeof one, &one) == 0;
  try {
    const model::ArmModel arm = model::ArmModel::load(braccio::build_paths::urdf());
    const sim::Scene scene = sim::load_scene(scene_path);
    const auto script = sim::plan_pick_place(arm, sim::quarter_turn_tasks(scene), arm.home());
    if (!script) {
      std::fprintf(stderr, "braccio-twin-bench: cannot plan: %s\n", script.error().c_str());
      return 1;
    }
    std::printf("scene %s: %zu objects, step %.1f ms, %d solver iterations, %s\n",
                scene_path.c_str(), scene.objects.size(), scene.physics.step_s * 1e3,
                scene.physics.solver_iterations, pinned ? "pinned to CPU 0" : "not pinned");
    double best = 0.0, worst = 1e300;
    for (int r = 0; r < repeat; ++r) {
      const auto t_build = Clock::now();
      sim::TwinWorld world(arm, scene);
      const auto t0 = Clock::now();
      for (const auto& q : script->setpoints) {
        if (!world.command(q)) return 1;
        world.advance_frame();
      }
      const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
      const double build = std::chrono::duration<double>(t0 - t_build).count();
      const double rtf = world.sim_time_s() / wall;
      best = std::max(best, rtf);
      worst = std::min(worst, rtf);
      const double steps = world.sim_time_s() / scene.physics.step_s;
      std::printf(
          "run %d: %.2f s simulated in %.3f s wall: %.1fx real time, %.0f steps/s "
          "(world built in %.1f ms)%s\n",
          r + 1, world.sim_time_s(), wall, rtf, steps / wall, build * 1e3,
          world.state().health.ok ? "" : " FAULT");
    }
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    std::printf("real-time factor: best %.1fx, worst %.1fx (goal 30x)\n", best, worst);
    std::printf("peak memory (ru_maxrss): %.1f MiB\n",
                static_cast<double>(usage.ru_maxrss) / 1024.0);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "braccio-twin-bench: %s\n", e.what());
    return 1;
  }
}
