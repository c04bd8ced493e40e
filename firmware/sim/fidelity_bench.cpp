// braccio-fidelity-bench: how closely the firmware in the loop reproduces the twin backend.
//
// The lab report's task as ./scripts/demo runs it (the ball from (-130, -130) to (-130, 130) mm,
// then the box from (160, -200) to (200, 60) mm), planned once by the gateway's planner, then
// played twice on the default scene:
//   twin:     each setpoint straight to the twin, one per servo frame (as TwinBackend does);
//   firmware: the same setpoints streamed over the link (HostLink, stamped frames ahead) to the
//             firmware ELF in simavr, whose pulses drive the twin (PhysicsCoupling).
// Prints per joint the largest difference between the two measured joint traces, frame by frame
// (each frame paired by the setpoint it played), the largest difference between what the pulses
// meant and the setpoint, where each object ended in both and how far apart, and the emulator's
// speed with physics. Exit 1 if either run fails to place both objects; with --check, exit 2 if
// the fidelity misses its goals (1 deg on M1..M5, 2 mm between the objects' ends), which is how
// CTest runs it (test fidelity_bench): the figures are deterministic, not timings.
//
//   braccio-fidelity-bench [--scene FILE] [--urdf FILE] [--check]

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>

#include "braccio/common/build_paths.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/planning/planner.hpp"
#include "braccio/sim/twin_world.hpp"
#include "braccio_fw/commands.h"
#include "mega_sim.hpp"
#include "physics_coupling.hpp"
#include "sim_host.hpp"

namespace {

using namespace braccio;
using gateway::HarnessRecord;

constexpr double kSettleS = 1.0;  // after the last setpoint, for the objects to come to rest
constexpr double kGoalDeg = 1.0;  // the goals: joint traces within 1 deg ...
constexpr double kGoalMm = 2.0;   // ... and the objects' ends within 2 mm

struct Trace {
  std::vector<model::ServoDegrees> measured;  // per setpoint played
  std::vector<model::ServoDegrees> pulsed;    // the firmware run only
  std::vector<std::pair<std::string, Eigen::Vector3d>> final_objects;
};

std::vector<model::ServoDegrees> plan_task(const model::ArmModel& arm, const sim::Scene& scene) {
  gateway::Planner::Options options;
  options.servo_frame_s = scene.physics.servo_frame_s;
  const gateway::Planner planner(arm, options);
  gateway::PickPlaceRequest ball;
  ball.p_pick_m = {-0.130, -0.130, 0.020};
  ball.p_place_m = {-0.130, 0.130, 0.020};
  ball.object = gateway::ObjectKind::kBall;
  gateway::PickPlaceRequest box;
  box.p_pick_m = {0.160, -0.200, 0.020};
  box.p_place_m = {0.200, 0.060, 0.020};
  box.object = gateway::ObjectKind::kBox;
  const Eigen::Matrix3d R_WB = scene.object("box").X_WO.rotation();
  const double box_yaw = std::atan2(R_WB(1, 0), R_WB(0, 0));  // as the gateway measures it

  std::vector<model::ServoDegrees> frames;
  model::ServoDegrees start = model::joints_to_servo(arm, arm.home());
  for (const auto& [request, yaw] :
       {std::pair{ball, std::optional<double>{}}, std::pair{box, std::optional<double>{box_yaw}}}) {
    auto plan = planner.pick_place(request, start, yaw);
    if (!plan) throw std::runtime_error("the planner refused the task: " + plan.error().message);
    frames.insert(frames.end(), plan->frames.begin(), plan->frames.end());
    start = plan->end;
  }
  return frames;
}

Trace run_on_twin(const model::ArmModel& arm, const sim::Scene& scene,
                  const std::vector<model::ServoDegrees>& setpoints) {
  sim::TwinWorld twin(arm, scene);
  Trace trace;
  for (const model::ServoDegrees& sp : setpoints) {
    if (auto r = twin.command_servo(sp); !r) throw std::runtime_error(r.error().message);
    trace.measured.push_back(model::joints_to_servo(arm, twin.advance_frame().measured));
  }
  twin.run_for(kSettleS);
  for (const sim::ObjectState& o : twin.state().objects)
    trace.final_objects.emplace_back(o.name, o.X_WO.translation());
  return trace;
}

Trace run_with_firmware(const model::ArmModel& arm, const sim::Scene& scene,
                        const std::vector<model::ServoDegrees>& setpoints, const char* elf,
                        double* avr_s_per_wall_s) {
  mega_sim::MegaSim::Options options;
  options.elf = elf;
  mega_sim::MegaSim sim(options);
  mega_sim::PhysicsCoupling physics(sim, arm, scene);
  std::vector<HarnessRecord> records;
  physics.on_frame([&](const HarnessRecord& r) { records.push_back(r); });
  fw::testing::SimHost host(sim);
  const auto wall_start = std::chrono::steady_clock::now();
  host.step(6.2);  // the firmware's soft start: the servos at full power from here on

  // The firmware's frame now, then every setpoint stamped 10..24 frames ahead of it, two a block.
  fw::Message status;
  host.send({{fw::kMsg_get_status}});
  if (!host.wait_for(fw::kMsg_status, 0.1, &status)) throw std::runtime_error("no status");
  const auto frame0 = static_cast<std::uint32_t>(status.args[fw::status_args::frame]);
  const double t0 = sim.time_s();
  const std::uint32_t first_stamp = frame0 + 10;
  std::size_t next = 0;
  while (next < setpoints.size()) {
    const auto frame_now = frame0 + static_cast<std::uint32_t>((sim.time_s() - t0) / 0.02);
    std::vector<std::vector<std::int32_t>> block;
    while (block.size() < 2 && next < setpoints.size() && first_stamp + next < frame_now + 24) {
      block.push_back(fw::queue_setpoint_message(first_stamp + static_cast<std::uint32_t>(next),
                                                 setpoints[next]));
      ++next;
    }
    if (!block.empty()) host.send(block);
    host.step(0.005);
  }
  host.step(0.6 + kSettleS);  // the queue plays out, then the objects settle
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  *avr_s_per_wall_s = sim.time_s() / wall_s;
  if (physics.refused_commands() > 0) {
    std::cerr << "the twin refused " << physics.refused_commands()
              << " pulsed poses; last: " << physics.last_refusal() << "\n";
  }
  for (const fw::Message& m : host.inbox()) {
    if (m.id == fw::kMsg_setpoint_refused) {
      throw std::runtime_error(
          "the firmware refused the setpoint for frame " +
          std::to_string(static_cast<std::uint32_t>(m.args[fw::setpoint_refused_args::frame])) +
          ", reason " + std::to_string(m.args[fw::setpoint_refused_args::reason]));
    }
  }

  // Pair each setpoint with the twin frame its pulses commanded: the first frame whose command
  // left the home pose belongs to the first setpoint that did, and the rest follow one a frame.
  const model::ServoDegrees rest = model::joints_to_servo(arm, arm.home());  // before the plan
  auto moved = [&](const model::ServoDegrees& a) {
    for (int i = 0; i < model::kJointCount; ++i) {
      if (std::abs(a[i] - rest[i]) > 0.1) return true;
    }
    return false;
  };
  std::size_t first_move = 0;
  while (first_move < setpoints.size() && !moved(setpoints[first_move])) ++first_move;
  std::size_t record = 0;
  while (record < records.size() && !(records[record].pulsed && moved(records[record].pulsed_deg)))
    ++record;
  if (first_move == setpoints.size() || record + setpoints.size() - first_move > records.size())
    throw std::runtime_error("the firmware's run is shorter than the plan");
  Trace trace;
  trace.measured.resize(setpoints.size());
  trace.pulsed.resize(setpoints.size());
  for (std::size_t i = 0; i < setpoints.size(); ++i) {
    // Setpoints before the first move all equal the rest pose: pair them backwards from it.
    const long index =
        static_cast<long>(record) + static_cast<long>(i) - static_cast<long>(first_move);
    if (index < 0) {
      trace.measured[i] = model::joints_to_servo(arm, records.front().measured);
      trace.pulsed[i] = rest;
      continue;
    }
    const HarnessRecord& r = records[static_cast<std::size_t>(index)];
    trace.measured[i] = model::joints_to_servo(arm, r.measured);
    trace.pulsed[i] = r.pulsed_deg;
  }
  for (const gateway::HarnessObject& o : records.back().objects)
    trace.final_objects.emplace_back(o.name, o.X_WO.translation());
  return trace;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"The lab report's task on the twin and with the firmware in the loop, compared"};
  std::string scene_path = braccio::build_paths::scene().string(),
              urdf_path = braccio::build_paths::urdf().string();
  app.add_option("--scene", scene_path, "the scene")->check(CLI::ExistingFile);
  app.add_option("--urdf", urdf_path, "the arm")->check(CLI::ExistingFile);
  bool check_goals = false;
  app.add_flag("--check", check_goals, "exit 2 when the fidelity misses its goals (1 deg, 2 mm)");
  CLI11_PARSE(app, argc, argv);
  try {
    const model::ArmModel arm = model::ArmModel::load(urdf_path);
    const sim::Scene scene = sim::load_scene(scene_path);
    const auto setpoints = plan_task(arm, scene);
    std::printf(
        "task: ball (-130,-130) -> (-130,130) mm, box (160,-200) -> (200,60) mm: %zu "
        "setpoints, %.2f s\n",
        setpoints.size(), static_cast<double>(setpoints.size()) * 0.02);
    const Trace twin = run_on_twin(arm, scene, setpoints);
    double speed = 0.0;
    const Trace firmware = run_with_firmware(arm, scene, setpoints,
                                             braccio::build_paths::firmware_elf().c_str(), &speed);

    std::printf(
        "\nper joint, largest |twin - firmware in the loop| over %zu frames (measured), and "
        "largest |pulsed - setpoint|:\n",
        setpoints.size());
    double worst = 0.0;
    for (int j = 0; j < model::kJointCount; ++j) {
      double measured = 0.0, pulsed = 0.0;
      std::size_t at = 0;
      for (std::size_t i = 0; i < setpoints.size(); ++i) {
        const double d = std::abs(twin.measured[i][j] - firmware.measured[i][j]);
        if (d > measured) {
          measured = d;
          at = i;
        }
        pulsed = std::max(pulsed, std::abs(firmware.pulsed[i][j] - setpoints[i][j]));
      }
      if (j < 5) worst = std::max(worst, measured);
      std::printf("  M%d  %7.3f deg (frame %4zu)   pulses %6.3f deg\n", j + 1, measured, at,
                  pulsed);
    }
    std::printf("\nfinal object positions (mm):\n");
    double worst_mm = 0.0;
    bool placed = true;
    const Eigen::Vector3d targets[] = {{-0.130, 0.130, 0.020}, {0.200, 0.060, 0.015}};
    for (std::size_t k = 0; k < twin.final_objects.size(); ++k) {
      const auto& [name, a] = twin.final_objects[k];
      const Eigen::Vector3d& b = firmware.final_objects[k].second;
      const double apart = (a - b).norm() * 1000.0;
      worst_mm = std::max(worst_mm, apart);
      std::printf("  %-5s twin (%7.2f, %7.2f, %6.2f)  firmware (%7.2f, %7.2f, %6.2f)  apart %.2f\n",
                  name.c_str(), a.x() * 1e3, a.y() * 1e3, a.z() * 1e3, b.x() * 1e3, b.y() * 1e3,
                  b.z() * 1e3, apart);
      if (k < 2) {
        for (const Eigen::Vector3d& p : {a, b}) {
          if ((p - targets[k]).head<2>().norm() > 0.005) placed = false;
        }
      }
    }
    std::printf("\nfidelity: %.3f deg (M1..M5; goal %.0f), %.2f mm (goal %.0f)\n", worst, kGoalDeg,
                worst_mm, kGoalMm);
    std::printf("emulator with physics: %.2f AVR s per wall s\n", speed);
    if (!placed) {
      std::printf("FAILED: an object did not end within 5 mm of its place point\n");
      return 1;
    }
    if (check_goals && (worst > kGoalDeg || worst_mm > kGoalMm)) {
      std::printf("FAILED: the goals are %.0f deg and %.0f mm\n", kGoalDeg, kGoalMm);
      return 2;
    }
  } catch (const std::exception& e) {
    std::cerr << "braccio-fidelity-bench: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
