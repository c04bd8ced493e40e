// braccio-load-bench: 200 mixed clients against one gateway on the twin for a minute, checked
// as well as measured. It exits 1 if a check fails, so CTest runs it (label slow) as the
// hardening issue's load test.
//
//   braccio-load-bench [--duration 60] [--clients 200] [--no-flood] [--gateway EXE] [--config FILE]
//
// --no-flood makes the flooders monitors instead, to see what the flood costs the others.
//
// The clients, in these shares of --clients: monitors (55 %, subscribed at 1..50 Hz, recording
// every job event), submitters (20 %, small jobs at random intervals), cancellers (10 %,
// cancelling unfinished jobs they find in ListJobs), e-stoppers (2 %, an e-stop every few
// seconds, timed, then a reset), clients that subscribe and never read (6.5 %) and clients that
// flood 64 KiB Pings without reading (6.5 %; reconnecting when dropped).
//
// Checks: the gateway survives and answers; no job is lost or duplicated (every accepted id is
// distinct, and a monitor subscribed throughout saw each one queued once and ended once, and no
// job nobody submitted); every monitor saw each job's events in lifecycle order, and the event
// numbers gapless and increasing; the gateway's resident memory stays under its baseline plus
// what the limits allow the misbehaving clients to hold (limits.max_pending_bytes each, plus
// 64 MiB). Reported: those figures, the jobs' outcomes, the rejections, the disconnects, and the
// e-stop's round trip under the load (the goal: p99 under 10 ms).

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "bench_support.hpp"
#include "braccio/api.hpp"
#include "braccio/api/wire_frame.hpp"
#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"

using namespace braccio;
using namespace braccio::bench;
using Clock = std::chrono::steady_clock;

namespace {

std::atomic<bool> g_failed{false};

void check(bool ok, const std::string& what) {
  if (ok) return;
  g_failed = true;
  std::fprintf(stderr, "CHECK FAILED: %s\n", what.c_str());
}

/// The gateway's resident set in bytes, from /proc (0 if unreadable).
std::uint64_t rss_bytes(pid_t pid) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string key;
  while (status >> key) {
    if (key == "VmRSS:") {
      std::uint64_t kib = 0;
      status >> kib;
      return kib * 1024;
    }
    status.ignore(4096, '\n');
  }
  return 0;
}

// The lifecycle rank of a state: events of one job never go down it, and nothing follows a
// final state.
int rank(v1::JobState s) {
  switch (s) {
    case v1::JOB_STATE_QUEUED:
      return 1;
    case v1::JOB_STATE_RUNNING:
      return 2;
    default:
      return is_final(s) ? 3 : 0;
  }
}

struct MonitorLog {
  std::mutex mutex;
  std::vector<v1::JobEvent> events;
};

// What one monitor saw, checked; returns the ids it saw queued and ended.
void check_monitor(int index, const std::vector<v1::JobEvent>& events,
                   std::map<std::uint64_t, int>& queued, std::map<std::uint64_t, int>& ended) {
  std::map<std::uint64_t, int> last_rank;
  std::uint64_t last_seq = 0;
  for (const v1::JobEvent& e : events) {
    const std::string who = "monitor " + std::to_string(index) + ", job " +
                            std::to_string(e.job().job_id()) + ", event " + std::to_string(e.seq());
    if (last_seq != 0) {
      check(e.seq() == last_seq + 1,
            who + ": event numbers not gapless (previous " + std::to_string(last_seq) + ")");
    }
    last_seq = e.seq();
    const int r = rank(e.job().state());
    check(r > 0, who + ": an event in state " + v1::JobState_Name(e.job().state()));
    auto [it, first] = last_rank.try_emplace(e.job().job_id(), r);
    if (!first) {
      check(it->second < 3, who + ": an event after the job had ended");
      check(r >= it->second, who + ": " + v1::JobState_Name(e.job().state()) +
                                 " after a later state of the lifecycle");
      it->second = r;
    }
    if (e.job().state() == v1::JOB_STATE_QUEUED) ++queued[e.job().job_id()];
    if (r == 3) ++ended[e.job().job_id()];
  }
}

v1::JobSpec random_small_job(std::mt19937& rng) {
  v1::JobSpec spec;
  std::uniform_real_distribution<double> deg(60.0, 120.0);
  switch (rng() % 3) {
    case 0: {
      v1::JointMove* m = spec.mutable_joint_move();
      for (int i = 0; i < 5; ++i) m->add_servo_deg(deg(rng));
      m->add_servo_deg(40.0);
      m->set_speed_fraction(1.0);
      break;
    }
    case 1:
      spec.mutable_home()->set_speed_fraction(1.0);
      break;
    default:
      spec.mutable_gripper()->set_opening_mm(static_cast<double>(rng() % 60));
      spec.mutable_gripper()->set_speed_fraction(1.0);
      break;
  }
  spec.set_label("load");
  return spec;
}

// A raw connection that says Hello (and optionally subscribes), then never reads.
int raw_client(std::uint16_t port, const std::string& name, std::uint32_t subscribe_hz) {
  const int fd = connect_loopback(port);
  if (fd < 0) return -1;
  timeval tv{1, 0};  // a send blocked by a full window returns after 1 s
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  v1::ClientMessage hello;
  hello.set_request_id(1);
  hello.mutable_hello()->set_protocol_version(1);
  hello.mutable_hello()->set_client_name(name);
  std::string bytes = gateway::encode_wire_frame(hello);
  if (subscribe_hz > 0) {
    v1::ClientMessage sub;
    sub.set_request_id(2);
    sub.mutable_subscribe()->set_rate_hz(subscribe_hz);
    bytes += gateway::encode_wire_frame(sub);
  }
  if (::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(bytes.size())) {
    close(fd);
    return -1;
  }
  return fd;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"200 mixed clients against the gateway on the twin, checked and measured"};
  double duration_s = 60.0;
  int clients = 200;
  std::string gateway_exe = braccio::build_paths::gateway().string();
  std::string config = (braccio::build_paths::config_dir() / "twin.yaml").string();
  app.add_option("--duration", duration_s, "seconds of load")->check(CLI::Range(1.0, 3600.0));
  app.add_option("--clients", clients, "clients in all")->check(CLI::Range(20, 2000));
  app.add_option("--gateway", gateway_exe, "braccio-gateway executable");
  app.add_option("--config", config, "gateway config");
  bool no_flood = false;
  app.add_flag("--no-flood", no_flood, "no flooders: monitors in their place");
  CLI11_PARSE(app, argc, argv);
  raise_nofile_limit();

  const int n_flooding = no_flood ? 0 : clients * 65 / 1000;
  const int n_monitors = clients * 55 / 100 + (clients * 65 / 1000 - n_flooding);
  const int n_submitters = clients * 20 / 100;
  const int n_cancellers = clients * 10 / 100;
  const int n_estoppers = std::max(1, clients * 2 / 100);
  const int n_silent = clients * 65 / 1000;
  const int n_flooders =
      clients - n_monitors - n_submitters - n_cancellers - n_estoppers - n_silent;

  try {
    GatewayChild gw(gateway_exe, config, -1, "error");
    const std::uint16_t port = gw.port();
    auto connect = [&](const std::string& name) {
      Client::Options o;
      o.port = port;
      o.client_name = name;
      o.timeout = std::chrono::seconds(30);
      o.telemetry_buffer = 16;
      return Client::connect(o);
    };

    // Monitors first, so that the first one sees every job from the start.
    std::vector<std::unique_ptr<Client>> monitors;
    std::vector<std::unique_ptr<MonitorLog>> logs;
    const std::uint32_t rates[] = {1, 5, 10, 20, 50};
    for (int i = 0; i < n_monitors; ++i) {
      monitors.push_back(connect("monitor-" + std::to_string(i)));
      logs.push_back(std::make_unique<MonitorLog>());
      MonitorLog* log = logs.back().get();
      monitors.back()->on_job_event([log](const v1::JobEvent& e) {
        std::lock_guard lock(log->mutex);
        log->events.push_back(e);
      });
      monitors.back()->subscribe(rates[i % 5]);
    }
    const pid_t pid = gw.pid();
    const std::uint64_t baseline_rss = rss_bytes(pid);
    const std::uint64_t pending_bytes = monitors.front()->welcome().limits().max_pending_bytes();

    const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                             std::chrono::duration<double>(duration_s));
    std::atomic<bool> stop_sampling{false};
    std::atomic<std::uint64_t> peak_rss{baseline_rss};
    std::thread sampler([&] {
      while (!stop_sampling) {
        const std::uint64_t r = rss_bytes(pid);
        if (r > peak_rss) peak_rss = r;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    });

    std::mutex results_mutex;
    std::vector<std::uint64_t> accepted;
    std::map<std::string, int> rejections;
    std::vector<double> estop_ms;
    std::atomic<int> cancels{0}, requests{0}, flood_drops{0}, silent_drops{0}, client_errors{0};
    std::vector<std::thread> threads;

    for (int i = 0; i < n_submitters; ++i) {
      threads.emplace_back([&, i] {
        std::mt19937 rng(1000u + static_cast<unsigned>(i));
        try {
          auto c = connect("submitter-" + std::to_string(i));
          while (Clock::now() < deadline) {
            const v1::SubmitJobReply r = c->submit(random_small_job(rng));
            ++requests;
            {
              std::lock_guard lock(results_mutex);
              if (r.job_id() != 0) {
                accepted.push_back(r.job_id());
              } else {
                ++rejections[v1::ErrorCode_Name(r.error().code())];
              }
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(50 + rng() % 400));
          }
        } catch (const ClientError& e) {
          ++client_errors;
          std::fprintf(stderr, "submitter %d: %s\n", i, e.what());
        }
      });
    }
    for (int i = 0; i < n_cancellers; ++i) {
      threads.emplace_back([&, i] {
        std::mt19937 rng(2000u + static_cast<unsigned>(i));
        try {
          auto c = connect("canceller-" + std::to_string(i));
          while (Clock::now() < deadline) {
            const v1::JobList list = c->list_jobs(false);
            ++requests;
            if (list.jobs_size() > 0) {
              const v1::Job& j = list.jobs(static_cast<int>(rng() % list.jobs_size()));
              try {
                c->cancel(j.job_id());
                ++cancels;
              } catch (const ClientError& e) {
                // Ended meanwhile: the one refusal a canceller may meet.
                check(e.code() == v1::JOB_FINISHED, std::string("cancel answered ") +
                                                        v1::ErrorCode_Name(e.code()) + ": " +
                                                        e.what());
              }
              ++requests;
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(200 + rng() % 800));
          }
        } catch (const ClientError& e) {
          ++client_errors;
          std::fprintf(stderr, "canceller %d: %s\n", i, e.what());
        }
      });
    }
    for (int i = 0; i < n_estoppers; ++i) {
      threads.emplace_back([&, i] {
        try {
          auto c = connect("estopper-" + std::to_string(i));
          std::this_thread::sleep_for(std::chrono::milliseconds(700 * (i + 1)));
          while (Clock::now() < deadline) {
            const std::uint64_t t0 = mono_ns();
            c->estop("load test");
            const double ms = static_cast<double>(mono_ns() - t0) * 1e-6;
            {
              std::lock_guard lock(results_mutex);
              estop_ms.push_back(ms);
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(200));
            c->reset_estop();
            requests += 2;
            std::this_thread::sleep_for(std::chrono::milliseconds(2500 + 300 * i));
          }
        } catch (const ClientError& e) {
          ++client_errors;
          std::fprintf(stderr, "e-stopper %d: %s\n", i, e.what());
        }
      });
    }
    for (int i = 0; i < n_silent; ++i) {
      threads.emplace_back([&, i] {
        const int fd = raw_client(port, "silent-" + std::to_string(i), 50);
        if (fd < 0) return ++client_errors, void();
        // Never reads; learns of a disconnect by a failing write of a Ping now and then.
        v1::ClientMessage ping;
        ping.set_request_id(3);
        ping.mutable_ping();
        const std::string frame = gateway::encode_wire_frame(ping);
        while (Clock::now() < deadline) {
          std::this_thread::sleep_for(std::chrono::milliseconds(500));
          if (::send(fd, frame.data(), frame.size(), MSG_NOSIGNAL) < 0 && errno != EAGAIN) {
            ++silent_drops;
            break;
          }
        }
        close(fd);
      });
    }
    for (int i = 0; i < n_flooders; ++i) {
      threads.emplace_back([&, i] {
        v1::ClientMessage ping;
        ping.mutable_ping()->set_payload(std::string(64 * 1024, 'x'));
        while (Clock::now() < deadline) {
          const int fd = raw_client(port, "flooder-" + std::to_string(i), 0);
          if (fd < 0) {
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
            continue;
          }
          std::uint64_t id = 10;
          while (Clock::now() < deadline) {
            ping.set_request_id(id++);
            const std::string frame = gateway::encode_wire_frame(ping);
            if (::send(fd, frame.data(), frame.size(), MSG_NOSIGNAL) < 0 && errno != EAGAIN) {
              ++flood_drops;  // dropped by the gateway: come back
              break;
            }
          }
          close(fd);
        }
      });
    }
    for (std::thread& t : threads) t.join();

    // End what is still queued or running, so that every accepted job has its final event.
    {
      auto closer = connect("load-closer");
      closer->estop("load test over");
      closer->reset_estop();
      const v1::Pong pong = closer->ping("alive?");
      check(pong.payload() == "alive?", "the gateway answers after the load");
      for (int i = 0; i < 100 && !closer->list_jobs(false).jobs().empty(); ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      check(closer->list_jobs(false).jobs().empty(), "jobs left unfinished after the final e-stop");
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the last events in flight
    stop_sampling = true;
    sampler.join();

    // Every monitor: order; the first (subscribed before any job): completeness.
    std::size_t events_seen = 0;
    int monitors_dropped = 0;
    std::map<std::uint64_t, int> queued0, ended0;
    for (int i = 0; i < n_monitors; ++i) {
      if (!monitors[i]->connected()) ++monitors_dropped;
      monitors[i]->close();
      std::lock_guard lock(logs[i]->mutex);
      std::map<std::uint64_t, int> queued, ended;
      check_monitor(i, logs[i]->events, queued, ended);
      events_seen += logs[i]->events.size();
      if (i == 0) queued0 = queued, ended0 = ended;
    }
    check(monitors_dropped == 0,
          std::to_string(monitors_dropped) + " monitors that read were disconnected");
    std::set<std::uint64_t> unique(accepted.begin(), accepted.end());
    check(unique.size() == accepted.size(), "a job id was given out twice");
    std::map<std::string, int> outcomes;
    for (std::uint64_t id : accepted) {
      check(queued0[id] == 1, "job " + std::to_string(id) + " seen queued " +
                                  std::to_string(queued0[id]) + " times by the first monitor");
      check(ended0[id] == 1, "job " + std::to_string(id) + " seen ending " +
                                 std::to_string(ended0[id]) + " times by the first monitor");
    }
    for (const auto& [id, n] : queued0)
      check(unique.count(id) == 1, "job " + std::to_string(id) + " that nobody submitted");
    {
      std::lock_guard lock(logs[0]->mutex);
      for (const v1::JobEvent& e : logs[0]->events)
        if (is_final(e.job().state())) ++outcomes[v1::JobState_Name(e.job().state())];
    }
    const std::uint64_t rss_bound =
        baseline_rss + static_cast<std::uint64_t>(n_silent + n_flooders) * pending_bytes +
        (64ull << 20);
    check(peak_rss <= rss_bound, "the gateway's memory grew past its bound");
    check(client_errors == 0,
          std::to_string(client_errors.load()) + " well-behaved clients failed");

    std::printf("braccio-load-bench: %d clients for %.0f s (%s)\n", clients, duration_s,
                config.c_str());
    std::printf(
        "  clients     %d monitors, %d submitters, %d cancellers, %d e-stoppers, %d silent, "
        "%d flooders\n",
        n_monitors, n_submitters, n_cancellers, n_estoppers, n_silent, n_flooders);
    std::printf("  requests    %d answered to well-behaved clients; %d cancels\n", requests.load(),
                cancels.load());
    std::printf("  jobs        %zu accepted:", accepted.size());
    for (const auto& [s, n] : outcomes) std::printf(" %s %d", s.c_str(), n);
    std::printf("\n  rejections ");
    for (const auto& [code, n] : rejections) std::printf(" %s %d", code.c_str(), n);
    std::printf("\n  events      %zu job events to %d monitors, in order and gapless\n",
                events_seen, n_monitors);
    std::printf("  dropped     flooders %d times, silent clients %d of %d, monitors %d\n",
                flood_drops.load(), silent_drops.load(), n_silent, monitors_dropped);
    std::printf("  memory      gateway RSS %.1f MiB at start, peak %.1f MiB (bound %.1f MiB)\n",
                static_cast<double>(baseline_rss) / 1048576.0,
                static_cast<double>(peak_rss) / 1048576.0,
                static_cast<double>(rss_bound) / 1048576.0);
    std::vector<double> e = estop_ms;
    const double worst = e.empty() ? 0.0 : *std::max_element(e.begin(), e.end());
    std::printf(
        "  e-stop      %zu round trips under load: p50 %.2f ms, p99 %.2f ms, max %.2f ms "
        "(goal: p99 < 10 ms)\n",
        e.size(), percentile(e, 50), percentile(e, 99), worst);
    std::printf("  result      %s\n",
                g_failed ? "FAILED (see CHECK FAILED above)" : "all checks passed");
    gw.stop();
    return g_failed ? 1 : 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "braccio-load-bench: %s\n", e.what());
    return 1;
  }
}
