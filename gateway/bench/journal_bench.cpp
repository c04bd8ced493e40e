// braccio-journal-bench: what the job journal costs per job, side by side in one run.
//
//   braccio-journal-bench [--jobs N] [--pick-places M]
//
// Three braccio-gateway processes on the twin at full speed (twin-max), one after the other,
// the same jobs on each: jobs in memory (no journal), the journal with synchronous=NORMAL, and
// with synchronous=FULL (the default). For each: the SubmitJob round trip (request sent to
// SubmitJobReply read, so planning and the QUEUED record's commit included) p50/p99 over N
// joint moves, each submitted once the one before has ended (so that no queue is in the
// figure), and the journal's bytes on disk per job after a clean stop (the WAL checkpointed
// into the file), for the joint moves and for M pick/places (10 records each: queued,
// 8 phases, the end). And the WAL's largest size, sampled after each job, against its bound
// (SqliteJobStore::kWalCheckpointPages pages checkpointed, truncated to kWalLimitBytes).

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "bench_support.hpp"
#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/jobs/sqlite_job_store.hpp"

using namespace braccio;
using namespace std::chrono_literals;

namespace {

struct Figures {
  std::string name;
  double p50_us = 0.0;
  double p99_us = 0.0;
  double max_us = 0.0;
  double bytes_per_joint_move = 0.0;
  double bytes_per_pick_place = 0.0;
  std::uintmax_t wal_peak_bytes = 0;
};

std::uintmax_t wal_bytes(const std::filesystem::path& state_dir) {
  std::error_code ec;
  const auto n = std::filesystem::file_size(state_dir / "journal.sqlite3-wal", ec);
  return ec ? 0 : n;
}

std::string write_config(const std::filesystem::path& dir, const std::string& name,
                         const std::string& synchronous) {
  const auto file = dir / (name + ".yaml");
  std::ifstream base(braccio::build_paths::config_dir() / "twin-max.yaml");
  std::ofstream out(file);
  // twin-max.yaml's paths made absolute: the config now lives elsewhere.
  const std::string assets = braccio::build_paths::config_dir().string();
  out << "log: {level: warn}\n"
      << "arm: {urdf: " << assets << "/../braccio.urdf}\n"
      << "backend:\n  kind: twin\n  twin: {scene: " << assets
      << "/../scenes/default.yaml, pacing: max}\n";
  if (!synchronous.empty())
    out << "journal: {state_dir: " << name << "-state, synchronous: " << synchronous << "}\n";
  return file.string();
}

std::uintmax_t journal_bytes(const std::filesystem::path& state_dir) {
  std::uintmax_t total = 0;
  std::error_code ec;
  for (const char* f : {"journal.sqlite3", "journal.sqlite3-wal"}) {
    const auto n = std::filesystem::file_size(state_dir / f, ec);
    if (!ec) total += n;
  }
  return total;
}

v1::JobSpec joint_move(int i) {
  v1::JobSpec s;
  for (double d : {80.0 + (i % 2) * 20.0, 100.0, 90.0, 90.0, 90.0, 40.0})
    s.mutable_joint_move()->add_servo_deg(d);
  s.set_label("bench move " + std::to_string(i));
  return s;
}

v1::JobSpec pick_place(int i) {
  v1::JobSpec s;
  auto* p = s.mutable_pick_place();
  const double y = i % 2 == 0 ? -130.0 : 130.0;
  p->mutable_pick()->set_x_mm(-130);
  p->mutable_pick()->set_y_mm(y);
  p->mutable_pick()->set_z_mm(20);
  p->mutable_place()->set_x_mm(-130);
  p->mutable_place()->set_y_mm(-y);
  p->mutable_place()->set_z_mm(20);
  p->set_object(v1::OBJECT_KIND_BALL);
  s.set_label("bench pick-place " + std::to_string(i));
  return s;
}

/// Runs `specs` one after the other; the SubmitJob round trips in microseconds. With a
/// `state_dir`, the WAL's size after each job raises `wal_peak`.
std::vector<double> run(Client& c, int n, v1::JobSpec (*make)(int),
                        const std::filesystem::path& state_dir = {},
                        std::uintmax_t* wal_peak = nullptr) {
  std::vector<double> us;
  for (int i = 0; i < n; ++i) {
    const v1::JobSpec spec = make(i);
    const auto t0 = std::chrono::steady_clock::now();
    const v1::SubmitJobReply r = c.submit(spec);
    us.push_back(
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    if (r.state() == v1::JOB_STATE_REJECTED)
      throw std::runtime_error("job refused: " + r.error().message());
    const v1::Job j = c.wait_job(r.job_id(), 120s);
    if (j.state() != v1::JOB_STATE_SUCCEEDED)
      throw std::runtime_error("job " + std::to_string(j.job_id()) + " " +
                               v1::JobState_Name(j.state()) + ": " + j.error().message());
    if (wal_peak) *wal_peak = std::max(*wal_peak, wal_bytes(state_dir));
  }
  return us;
}

Figures measure(const std::filesystem::path& dir, const std::string& name,
                const std::string& synchronous, int jobs, int pick_places) {
  Figures f;
  f.name = name;
  const std::string config = write_config(dir, name, synchronous);
  const auto state_dir = dir / (name + "-state");
  std::vector<double> us;
  {
    bench::GatewayChild gateway(braccio::build_paths::gateway().string(), config, -1);
    Client::Options o;
    o.port = gateway.port();
    o.client_name = "journal-bench";
    auto c = Client::connect(o);
    run(*c, 5, joint_move);  // warm up: the first plans and the first pages
    us = run(*c, jobs, joint_move, state_dir, &f.wal_peak_bytes);
    c->close();
    gateway.stop();
  }
  const std::uintmax_t after_moves = journal_bytes(state_dir);
  if (!synchronous.empty()) {
    bench::GatewayChild gateway(braccio::build_paths::gateway().string(), config, -1);
    Client::Options o;
    o.port = gateway.port();
    o.client_name = "journal-bench";
    auto c = Client::connect(o);
    run(*c, pick_places, pick_place, state_dir, &f.wal_peak_bytes);
    c->close();
    gateway.stop();
    const std::uintmax_t after_pick_places = journal_bytes(state_dir);
    f.bytes_per_joint_move = static_cast<double>(after_moves) / (jobs + 5);
    f.bytes_per_pick_place =
        static_cast<double>(after_pick_places - after_moves) / std::max(pick_places, 1);
  }
  f.max_us = *std::max_element(us.begin(), us.end());
  f.p50_us = bench::percentile(us, 50);
  f.p99_us = bench::percentile(us, 99);
  return f;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"braccio-journal-bench: the job journal's cost per job (latency, bytes)"};
  int jobs = 300;
  int pick_places = 20;
  app.add_option("--jobs", jobs, "joint moves per store")->capture_default_str();
  app.add_option("--pick-places", pick_places, "pick/places per journal")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  std::string pattern = (std::filesystem::temp_directory_path() / "braccio-journal-bench-XXXXXX");
  if (!mkdtemp(pattern.data())) {
    std::perror("mkdtemp");
    return 1;
  }
  const std::filesystem::path dir = pattern;
  std::printf(
      "journal bench: %d joint moves per store (one at a time), %d pick/places per "
      "journal, in %s\n",
      jobs, pick_places, dir.c_str());
  std::vector<Figures> all;
  try {
    all.push_back(measure(dir, "memory", "", jobs, pick_places));
    all.push_back(measure(dir, "sqlite-normal", "normal", jobs, pick_places));
    all.push_back(measure(dir, "sqlite-full", "full", jobs, pick_places));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "journal bench: %s\n", e.what());
    return 1;
  }
  std::printf("\n%-14s %14s %14s %14s %18s %18s %14s\n", "store", "submit p50 us", "submit p99 us",
              "submit max us", "bytes/joint move", "bytes/pick-place", "WAL peak KiB");
  for (const Figures& f : all) {
    std::printf("%-14s %14.0f %14.0f %14.0f %18.0f %18.0f %14.1f\n", f.name.c_str(), f.p50_us,
                f.p99_us, f.max_us, f.bytes_per_joint_move, f.bytes_per_pick_place,
                static_cast<double>(f.wal_peak_bytes) / 1024.0);
  }
  std::printf(
      "WAL bound: a checkpoint every %d pages (%.0f KiB of 4 KiB frames), truncated to "
      "%lld KiB after it\n",
      gateway::SqliteJobStore::kWalCheckpointPages,
      gateway::SqliteJobStore::kWalCheckpointPages * (4096.0 + 24.0) / 1024.0,
      static_cast<long long>(gateway::SqliteJobStore::kWalLimitBytes / 1024));
  const Figures& memory = all[0];
  for (std::size_t i = 1; i < all.size(); ++i) {
    std::printf("%s adds %.0f us at p50, %.0f us at p99 to a submission\n", all[i].name.c_str(),
                all[i].p50_us - memory.p50_us, all[i].p99_us - memory.p99_us);
  }
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  return 0;
}
