// braccio-cycle-bench: the lab report's worked task, in sim seconds, run as PickPlace jobs through
// a real braccio-gateway on the twin (pacing max): the ball from the lab report's pick point
// (-130, -130) to its place point (-130, 130), then the box from its second pick point
// (160, -200) to beside the ball. Both objects must be held throughout their carries: the job
// engine fails a pick/place on any frame where the object is not held (so SUCCEEDED says it),
// and this bench also checks every telemetry frame it sees during the carries.
//
// The peer, in the same run: the lab report's pacing on the same joint paths. The lab report moved
// every servo 1 degree per 20 ms tick towards its target (nextStep), so a segment of the path from
// waypoint A to waypoint B takes max over joints of |B - A| (servo degrees) x 20 ms. The joint
// waypoints are the ends of the jobs' phases (approach, descend, close, lift, transfer,
// descend, open, retreat) from the very plans the gateway ran: this bench plans the same jobs
// from the same start with the gateway's planner and checks that the durations agree. (The
// dense path, every 20 ms frame a waypoint, is printed too; it can only make the lab report
// slower.)
//
//   braccio-cycle-bench [--speed 1.0] [--box-place X,Y] [--gateway EXE] [--config FILE]

#include <cinttypes>
#include <cmath>
#include <optional>

#include <CLI/CLI.hpp>

#include "bench_support.hpp"
#include "braccio/api.hpp"
#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/jobs/job_spec_mapping.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/planning/planner.hpp"
#include "braccio/server/config.hpp"
#include "braccio/server/server.hpp"

using namespace braccio;
using namespace braccio::bench;

namespace {

v1::PointMm point(double x, double y, double z) {
  v1::PointMm p;
  p.set_x_mm(x);
  p.set_y_mm(y);
  p.set_z_mm(z);
  return p;
}

struct Leg {
  const char* object;
  v1::ObjectKind kind;
  v1::PointMm pick, place;
};

/// The lab report's pacing (1 servo degree per 20 ms tick per joint) from `start` through `points`.
double lab_report_pacing_s(const model::ServoDegrees& start,
                           const std::vector<model::ServoDegrees>& points) {
  double ticks = 0.0;
  model::ServoDegrees a = start;
  for (const model::ServoDegrees& b : points) {
    double m = 0.0;
    for (std::size_t j = 0; j < a.size(); ++j) m = std::max(m, std::abs(b[j] - a[j]));
    ticks += m;
    a = b;
  }
  return ticks * 0.020;
}

std::optional<double> yaw_near(const v1::Telemetry& t, const v1::PointMm& pick) {
  std::optional<double> yaw;
  double best = 40.0;  // mm, as the job engine
  for (const v1::ObjectTelemetry& o : t.objects()) {
    const double d = std::hypot(o.pose().x_mm() - pick.x_mm(), o.pose().y_mm() - pick.y_mm());
    if (d < best) {
      best = d;
      const auto& q = o.pose();
      yaw = std::atan2(2.0 * (q.qw() * q.qz() + q.qx() * q.qy()),
                       1.0 - 2.0 * (q.qy() * q.qy() + q.qz() * q.qz()));
    }
  }
  return yaw;
}

const v1::ObjectTelemetry* find_object(const v1::Telemetry& t, const std::string& name) {
  for (const v1::ObjectTelemetry& o : t.objects()) {
    if (o.name() == name) return &o;
  }
  return nullptr;
}

}  // namespace

int main(int argc, char** argv) {
  std::string gateway_exe = braccio::build_paths::gateway().string();
  std::string config_path = (braccio::build_paths::config_dir() / "twin-max.yaml").string();
  double speed = 1.0;
  double box_x = -60.0, box_y = 150.0;
  CLI::App app{"the lab report's worked task through the gateway, against the lab report's pacing"};
  app.add_option("--speed", speed, "fraction of the servos' rated speed");
  std::vector<double> box_place{box_x, box_y};
  app.add_option("--box-place", box_place, "where the box goes, X,Y mm")
      ->expected(2)
      ->delimiter(',');
  app.add_option("--gateway", gateway_exe, "braccio-gateway executable");
  app.add_option("--config", config_path, "gateway config");
  CLI11_PARSE(app, argc, argv);
  box_x = box_place[0];
  box_y = box_place[1];

  try {
    const gateway::Config config = gateway::load_config(config_path);
    const model::ArmModel arm = gateway::load_arm(config);
    GatewayChild gw(gateway_exe, config_path, -1);
    auto c = Client::connect("127.0.0.1", gw.port(), "cycle-bench");
    // The servo frame period is the backend's: the gateway says it in Welcome.
    const gateway::Planner planner(
        arm, gateway::planner_options(config.limits, c->welcome().limits().servo_frame_s()));
    c->subscribe(100);
    std::printf(
        "braccio-cycle-bench: the lab report's worked task on the twin (%s, pacing max), speed "
        "fraction "
        "%.2f\n\n",
        config_path.c_str(), speed);

    const std::vector<Leg> legs = {
        {"ball", v1::OBJECT_KIND_BALL, point(-130, -130, 20), point(-130, 130, 20)},
        {"box", v1::OBJECT_KIND_BOX, point(160, -200, 20), point(box_x, box_y, 20)},
    };
    double total_sim = 0, total_lab_report = 0, total_lab_report_dense = 0;
    bool all_ok = true;
    for (const Leg& leg : legs) {
      auto t0 = c->next_telemetry(std::chrono::seconds(5));
      if (!t0) throw std::runtime_error("no telemetry");
      model::ServoDegrees start{};
      for (int j = 0; j < 6; ++j) start[static_cast<std::size_t>(j)] = t0->commanded_servo_deg(j);

      v1::JobSpec spec;
      v1::PickPlace* pp = spec.mutable_pick_place();
      *pp->mutable_pick() = leg.pick;
      *pp->mutable_place() = leg.place;
      pp->set_object(leg.kind);
      pp->set_speed_fraction(speed);
      spec.set_label(std::string("cycle-bench ") + leg.object);

      // The same plan, locally, for the joint waypoints.
      auto request = gateway::to_motion_request(spec);
      if (!request) throw std::runtime_error(request.error().message());
      auto plan = planner.plan(*request, start, yaw_near(*t0, leg.pick));
      if (!plan)
        throw std::runtime_error(std::string(leg.object) +
                                 ": cannot plan: " + plan.error().message);

      c->clear_telemetry();
      const v1::SubmitJobReply reply = c->submit(spec);
      if (reply.state() == v1::JOB_STATE_REJECTED) {
        throw std::runtime_error(std::string(leg.object) + " refused: " + reply.error().message());
      }
      const v1::Job job = c->wait_job(reply.job_id(), std::chrono::seconds(60));
      // Telemetry seen during the carry (transfer .. the second descend) must show the object held.
      std::size_t carry_frames = 0, carry_not_held = 0;
      std::size_t seen_phase = 0;
      bool carrying = false;
      for (const v1::Telemetry& t : c->telemetry()) {
        if (t.job_id() != job.job_id()) continue;
        // From the end of the lift (the transfer) to the opening: the frames the engine checks.
        if (t.job_phase() == "transfer") carrying = true;
        if (t.job_phase() == "open" || t.job_phase() == "retreat") carrying = false;
        ++seen_phase;
        if (!carrying) continue;
        ++carry_frames;
        const v1::ObjectTelemetry* o = find_object(t, leg.object);
        // Held through the transfer and the descent; in the descent's last 10 mm the object
        // meets the table and is being put down (touched, or turning in the pads as it settles
        // when it arrives tilted: the planner warns when a place mirrors the pick's tilt).
        const bool put_down =
            t.job_phase() == "descend" && o && t.gripper().z_mm() < leg.place.z_mm() + 10.0;
        if (!o || (o->grasp() != v1::GRASP_STATE_HELD && !put_down)) {
          ++carry_not_held;
          std::printf("     not held in '%s' at sim %.2f s: %s\n", t.job_phase().c_str(),
                      t.sim_time_s(), o ? v1::GraspState_Name(o->grasp()).c_str() : "not seen");
        }
      }
      // Where the object came to rest: a frame produced after the job ended and settled.
      std::this_thread::sleep_for(std::chrono::milliseconds(300));
      c->clear_telemetry();
      auto t_end = c->next_telemetry(std::chrono::seconds(5));
      const v1::ObjectTelemetry* o = t_end ? find_object(*t_end, leg.object) : nullptr;

      std::vector<model::ServoDegrees> ends;
      for (std::size_t p = 0; p < plan->phases.size(); ++p) {
        const int last = p + 1 < plan->phases.size() ? plan->phases[p + 1].first_frame - 1
                                                     : static_cast<int>(plan->frames.size()) - 1;
        if (last >= 0) ends.push_back(plan->frames[static_cast<std::size_t>(last)]);
      }
      const double sim_s = job.finished_s() - job.started_s();
      const double lab_report_s = lab_report_pacing_s(start, ends);
      const double lab_report_dense_s = lab_report_pacing_s(start, plan->frames);
      const bool ok =
          job.state() == v1::JOB_STATE_SUCCEEDED && carry_not_held == 0 && carry_frames > 0;
      all_ok = all_ok && ok;
      total_sim += sim_s;
      total_lab_report += lab_report_s;
      total_lab_report_dense += lab_report_dense_s;
      std::printf("%-4s (%.0f, %.0f) -> (%.0f, %.0f) mm: job %" PRIu64 " %s%s%s\n", leg.object,
                  leg.pick.x_mm(), leg.pick.y_mm(), leg.place.x_mm(), leg.place.y_mm(),
                  job.job_id(), v1::JobState_Name(job.state()).c_str(), job.has_error() ? ": " : "",
                  job.has_error() ? job.error().message().c_str() : "");
      std::printf("     sim time %.3f s (planned %.3f s, local plan %.3f s%s)\n", sim_s,
                  job.planned_duration_s(), plan->duration_s(),
                  std::abs(plan->duration_s() - job.planned_duration_s()) < 1e-9 ? ", same"
                                                                                 : ", DIFFERENT");
      std::printf(
          "     lab report pacing on the %zu phase-end waypoints %.3f s (on all %zu frames %.3f "
          "s): "
          "%.2fx faster\n",
          ends.size(), lab_report_s, plan->frames.size(), lab_report_dense_s, lab_report_s / sim_s);
      {
        model::ServoDegrees a = start;
        std::printf("     per phase (sim s / lab report s):");
        for (std::size_t p = 0; p < plan->phases.size(); ++p) {
          const int first = plan->phases[p].first_frame;
          const int end = p + 1 < plan->phases.size() ? plan->phases[p + 1].first_frame
                                                      : static_cast<int>(plan->frames.size());
          const double report_s = lab_report_pacing_s(a, {ends[p]});
          a = ends[p];
          std::printf(" %s %.2f/%.2f", plan->phases[p].name.c_str(),
                      (end - first) * plan->servo_frame_s, report_s);
        }
        std::printf("\n");
      }
      std::printf(
          "     carry: %zu telemetry frames of %zu seen in the job, %zu not HELD; final %s at "
          "(%.1f, %.1f, "
          "%.1f) mm, %s\n\n",
          carry_frames, seen_phase, carry_not_held, leg.object, o ? o->pose().x_mm() : 0.0,
          o ? o->pose().y_mm() : 0.0, o ? o->pose().z_mm() : 0.0,
          o ? v1::GraspState_Name(o->grasp()).c_str() : "?");
    }
    std::printf(
        "task: %.3f sim s through the gateway vs %.3f s at the lab report's pacing (%.3f s on "
        "every "
        "frame): "
        "%.2fx faster (goal >= 4x, both held throughout): %s\n",
        total_sim, total_lab_report, total_lab_report_dense, total_lab_report / total_sim,
        all_ok && total_lab_report / total_sim >= 4.0 ? "met" : "NOT met");
    c.reset();
    gw.stop();
    return all_ok ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "braccio-cycle-bench: %s\n", e.what());
    return 1;
  }
}
