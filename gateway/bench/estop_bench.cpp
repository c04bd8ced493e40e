// braccio-estop-bench: how long an e-stop waits while the gateway plans the largest job its
// limits allow, against the same e-stop on an idle gateway, in one run.
//
//   braccio-estop-bench [--rounds 20] [--gateway EXE] [--config FILE]
//
// Client A submits a Cartesian trajectory at the limits (limits.max_trajectory_waypoints
// waypoints on a circle, sampled finely enough to come close to limits.max_trajectory_samples);
// client B sends EStop 10 ms after A's request is on the wire and times B's Ack. The peer: B's
// e-stop with nothing being planned. Planning runs on the job engine's own thread, so the e-stop
// need not wait for the plan (goal: p99 under 10 ms whatever is being planned); it abandons the
// plan, and A's submission is answered REJECTED (ESTOP_ACTIVE).

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

#include "bench_support.hpp"
#include "braccio/api.hpp"
#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"

using namespace braccio;
using namespace braccio::bench;

namespace {

v1::JobSpec largest_trajectory(const v1::Welcome& w) {
  v1::JobSpec spec;
  v1::Trajectory* t = spec.mutable_trajectory();
  const int n = static_cast<int>(w.limits().max_trajectory_waypoints());
  // Five turns of a circle of 60 mm radius at (200, 0, 150) mm, about 1 885 mm long: at the
  // finest sample step (0.1 mm) 18 850 samples, under the default limit of 20 000.
  for (int i = 0; i < n; ++i) {
    const double a = 5.0 * 2.0 * M_PI * i / n;
    v1::PointMm* p = t->add_waypoints();
    p->set_x_mm(200.0 + 60.0 * std::cos(a));
    p->set_y_mm(60.0 * std::sin(a));
    p->set_z_mm(150.0);
  }
  t->set_sample_step_mm(0.1);
  t->set_speed_fraction(1.0);
  spec.set_label("estop-bench: the largest trajectory");
  return spec;
}

double estop_ms(Client& b) {
  const std::uint64_t t0 = mono_ns();
  b.estop("estop-bench");
  const double ms = static_cast<double>(mono_ns() - t0) * 1e-6;
  b.reset_estop();
  return ms;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"e-stop latency while the gateway plans the largest job, against an idle one"};
  int rounds = 20;
  std::string gateway_exe = braccio::build_paths::gateway().string();
  std::string config = (braccio::build_paths::config_dir() / "twin-max.yaml").string();
  app.add_option("--rounds", rounds, "e-stops of each kind");
  app.add_option("--gateway", gateway_exe, "braccio-gateway executable");
  app.add_option("--config", config, "gateway config");
  CLI11_PARSE(app, argc, argv);
  try {
    GatewayChild gw(gateway_exe, config, -1);
    auto a = Client::connect("127.0.0.1", gw.port(), "estop-bench-planner");
    auto b = Client::connect("127.0.0.1", gw.port(), "estop-bench-stopper");
    const v1::JobSpec spec = largest_trajectory(a->welcome());
    std::vector<double> idle, busy, plan, whole_plan;
    std::string outcome;
    for (int r = 0; r < rounds; ++r) {
      idle.push_back(estop_ms(*b));
      {  // the plan uninterrupted: how long an e-stop would have waited on the io thread
        const std::uint64_t t0 = mono_ns();
        const v1::SubmitJobReply reply = a->submit(spec);
        whole_plan.push_back(static_cast<double>(mono_ns() - t0) * 1e-6);
        if (reply.job_id() != 0) a->cancel(reply.job_id());
      }
      std::uint64_t submit_ns = 0;
      std::thread submitter([&] {
        const std::uint64_t t0 = mono_ns();
        const v1::SubmitJobReply reply = a->submit(spec);
        submit_ns = mono_ns() - t0;
        outcome = reply.state() == v1::JOB_STATE_REJECTED
                      ? "rejected: " + reply.error().message()
                      : "planned, " + std::to_string(reply.job_id());
      });
      // Long enough for the request to be written and read; the plan itself takes far longer.
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      busy.push_back(estop_ms(*b));
      submitter.join();
      plan.push_back(static_cast<double>(submit_ns) * 1e-6);
    }
    std::printf("braccio-estop-bench: %d rounds (%s); the job: %d waypoints at 0.1 mm (%s)\n",
                rounds, config.c_str(), spec.trajectory().waypoints_size(), outcome.c_str());
    std::printf("  submit of the largest job  p50 %8.2f ms  p99 %8.2f ms  (planned whole)\n",
                percentile(whole_plan, 50), percentile(whole_plan, 99));
    std::printf("  the same, e-stopped        p50 %8.2f ms  p99 %8.2f ms  (answered REJECTED)\n",
                percentile(plan, 50), percentile(plan, 99));
    std::printf("  e-stop, idle gateway       p50 %8.2f ms  p99 %8.2f ms\n", percentile(idle, 50),
                percentile(idle, 99));
    std::printf("  e-stop, while planning     p50 %8.2f ms  p99 %8.2f ms  (goal: p99 < 10 ms)\n",
                percentile(busy, 50), percentile(busy, 99));
    gw.stop();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "braccio-estop-bench: %s\n", e.what());
    return 1;
  }
}
