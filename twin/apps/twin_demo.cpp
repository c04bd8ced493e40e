// The twin's headless demo: the ball and the box are picked from their places in the scene and
// put down a quarter turn of the base away, by a scripted joint sequence computed with the
// model's IK. Prints each phase as it starts, the grasp states, and the final object poses.
//
//   braccio-twin-demo [--scene FILE] [--urdf FILE] [--paced [SPEED]]

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <string>

#include "braccio/common/build_paths.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/model/units.hpp"
#include "braccio/sim/scene.hpp"
#include "braccio/sim/scripted_pick_place.hpp"
#include "braccio/sim/twin_world.hpp"

using namespace braccio;

namespace {

void print_objects(const sim::TwinState& s) {
  for (const sim::ObjectState& o : s.objects) {
    const Eigen::Vector3d p = o.X_WO.translation() * 1e3;
    std::printf("      %-5s (%7.2f, %7.2f, %6.2f) mm  %-8s pads %c%c  squeeze %.2f N\n",
                o.name.c_str(), p.x(), p.y(), p.z(), to_string(o.grasp),
                o.contacts.left_finger ? 'L' : '-', o.contacts.right_finger ? 'R' : '-',
                o.contacts.finger_force_n);
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string scene_path = braccio::build_paths::scene().string();
  std::string urdf_path = braccio::build_paths::urdf().string();
  double pace = 0.0;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--scene") && i + 1 < argc) {
      scene_path = argv[++i];
    } else if (!std::strcmp(argv[i], "--urdf") && i + 1 < argc) {
      urdf_path = argv[++i];
    } else if (!std::strcmp(argv[i], "--paced")) {
      pace = (i + 1 < argc && argv[i + 1][0] != '-') ? std::atof(argv[++i]) : 1.0;
    } else {
      std::fprintf(stderr, "usage: %s [--scene FILE] [--urdf FILE] [--paced [SPEED]]\n", argv[0]);
      return 2;
    }
  }
  try {
    const model::ArmModel arm = model::ArmModel::load(urdf_path);
    const sim::Scene scene = sim::load_scene(scene_path);
    sim::TwinWorld world(arm, scene);
    if (pace > 0.0) world.set_pacing(sim::Pacing::kWallClock, pace);

    // Ball: from (-130, -130) to the lab report's place point (-130, 130) mm, base turning -90 deg;
    // box: from (160, -200) a quarter turn the other way, to (200, 160) mm.
    const std::vector<sim::PickPlaceTask> tasks = sim::quarter_turn_tasks(scene);
    std::vector<Eigen::Vector2d> targets;
    for (const sim::ObjectSpec& o : scene.objects) targets.push_back(sim::quarter_turn_target(o));
    auto script = sim::plan_pick_place(arm, tasks, world.state().commanded);
    if (!script) {
      std::fprintf(stderr, "braccio-twin-demo: cannot plan: %s\n", script.error().c_str());
      return 1;
    }
    std::printf("Braccio twin: %s, %s; %zu objects; %.1f s of script at %.0f Hz physics\n",
                urdf_path.c_str(), scene_path.c_str(), scene.objects.size(), script->duration_s(),
                1.0 / scene.physics.step_s);

    std::vector<double> peak_slip(scene.objects.size(), 0.0);
    std::size_t next_phase = 0;
    for (std::size_t f = 0; f < script->setpoints.size(); ++f) {
      if (next_phase < script->phases.size() &&
          script->phases[next_phase].first_frame == static_cast<int>(f)) {
        std::printf("  t = %6.2f s  %s\n", world.sim_time_s(),
                    script->phases[next_phase].name.c_str());
        print_objects(world.state());
        ++next_phase;
      }
      if (auto r = world.command(script->setpoints[f]); !r) {
        std::fprintf(stderr, "braccio-twin-demo: command refused (%s): %s\n",
                     sim::to_string(r.error().reason), r.error().message.c_str());
        return 1;
      }
      const sim::TwinState& s = world.advance_frame();
      if (!s.health.ok) {
        std::fprintf(stderr, "braccio-twin-demo: fault: %s\n", s.health.fault.c_str());
        return 1;
      }
      for (std::size_t i = 0; i < s.objects.size(); ++i) {
        peak_slip[i] = std::max(peak_slip[i], s.objects[i].slip_m);
      }
    }

    const sim::TwinState& s = world.state();
    std::printf("  t = %6.2f s  done\n\nFinal object poses:\n", s.sim_time_s);
    for (std::size_t i = 0; i < s.objects.size(); ++i) {
      const sim::ObjectState& o = s.objects[i];
      const Eigen::Vector3d p = o.X_WO.translation() * 1e3;
      const double yaw =
          model::rad_to_deg(std::atan2(o.X_WO.rotation()(1, 0), o.X_WO.rotation()(0, 0)));
      const double miss = (o.X_WO.translation().head<2>() - targets[i]).norm() * 1e3;
      std::printf(
          "  %-5s at (%7.2f, %7.2f, %6.2f) mm, yaw %6.1f deg, %s; target (%.0f, %.0f) mm,"
          " missed by %.2f mm; peak slip while held %.3f mm; peak penetration %.3f mm\n",
          o.name.c_str(), p.x(), p.y(), p.z(), yaw, to_string(o.grasp), targets[i].x() * 1e3,
          targets[i].y() * 1e3, miss, peak_slip[i] * 1e3, o.peak_penetration_m * 1e3);
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "braccio-twin-demo: %s\n", e.what());
    return 1;
  }
}
