#include "journal_replay.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

#include "braccio/jobs/sqlite_job_store.hpp"

namespace braccio {
namespace {

using namespace std::chrono_literals;
using gateway::JobRecord;

const char* state_name(v1::JobState s) { return gateway::to_string(s); }

std::string outcome(const v1::Job& j) {
  std::string out = state_name(j.state());
  if (j.has_error() && j.error().code() != v1::ERROR_CODE_UNSPECIFIED)
    out += " (" + v1::ErrorCode_Name(j.error().code()) + ": " + j.error().message() + ")";
  return out;
}

std::string where(const v1::ObjectTelemetry& o) {
  char text[96];
  std::snprintf(text, sizeof text, "(%.1f, %.1f, %.1f) mm", o.pose().x_mm(), o.pose().y_mm(),
                o.pose().z_mm());
  return text;
}

std::vector<JobRecord> chosen(const gateway::SqliteJobStore& journal, const ReplayOptions& o) {
  std::vector<JobRecord> out;
  for (std::uint64_t id : o.job_ids) {
    std::optional<JobRecord> r = journal.record(id);
    if (!r) throw ClientError("job " + std::to_string(id) + " is not in " + o.journal);
    out.push_back(std::move(*r));
  }
  if (o.job_ids.empty()) {
    v1::ListJobs page;
    page.set_include_finished(true);
    page.set_since_unix_s(o.since_unix_s);
    page.set_until_unix_s(o.until_unix_s);
    page.set_max_jobs(1000);
    for (;;) {
      const v1::JobList l = journal.list(page);
      for (const v1::Job& j : l.jobs()) out.push_back(*journal.record(j.job_id()));
      if (l.next_before_job_id() == 0) break;
      page.set_before_job_id(l.next_before_job_id());
    }
    if (out.empty())
      throw ClientError("no job in " + o.journal + " was submitted in the range given");
  }
  std::sort(out.begin(), out.end(),
            [](const JobRecord& a, const JobRecord& b) { return a.job.job_id() < b.job.job_id(); });
  return out;
}

// The objects after the job, once the twin has had a moment to settle them.
std::vector<v1::ObjectTelemetry> objects_now(Client& c) {
  std::this_thread::sleep_for(200ms);
  c.clear_telemetry();
  std::optional<v1::Telemetry> t = c.next_telemetry(2s);
  if (!t) throw ClientError("the twin sent no telemetry after the job");
  return {t->objects().begin(), t->objects().end()};
}

/// Runs one spec and waits for its end; a refusal comes back as a REJECTED job.
v1::Job run(Client& c, const v1::JobSpec& spec) {
  const v1::SubmitJobReply r = c.submit(spec);
  if (r.state() == v1::JOB_STATE_REJECTED) {
    v1::Job j;
    j.set_state(v1::JOB_STATE_REJECTED);
    *j.mutable_error() = r.error();
    return j;
  }
  return c.wait_job(r.job_id(), std::chrono::hours(1));
}

}  // namespace

int replay_journal(const ReplayOptions& o, const Client::Options& gateway_options) {
  gateway::SqliteJobStore::Options read_only;
  read_only.read_only = true;
  std::vector<JobRecord> records;
  try {
    const gateway::SqliteJobStore journal(o.journal, read_only);
    records = chosen(journal, o);
  } catch (const gateway::JournalError& e) {
    throw ClientError(e.what());
  }
  auto c = Client::connect(gateway_options);
  if (c->welcome().backend() != v1::BACKEND_KIND_TWIN) {
    throw ClientError("replay moves the arm: it runs only on a twin gateway, and this one drives " +
                      v1::BackendKind_Name(c->welcome().backend()));
  }
  c->subscribe(10);
  int differing = 0;
  for (const JobRecord& r : records) {
    const v1::Job& was = r.job;
    std::printf("job %llu (%s%s%s), recorded on %s\n",
                static_cast<unsigned long long>(was.job_id()),
                v1::JobKind_Name(was.kind()).c_str() + 9, was.label().empty() ? "" : ", ",
                was.label().c_str(), r.backend.c_str());
    std::printf("  recorded: %s\n", outcome(was).c_str());
    if (r.start_servo_deg.size() == 6) {
      v1::JobSpec to_start;
      for (double d : r.start_servo_deg) to_start.mutable_joint_move()->add_servo_deg(d);
      const v1::Job moved = run(*c, to_start);
      if (moved.state() != v1::JOB_STATE_SUCCEEDED) {
        std::printf("  replay:   cannot bring the twin to the recorded start pose: %s\n",
                    outcome(moved).c_str());
        ++differing;
        continue;
      }
    } else {
      std::printf("  (it never started: replayed from wherever the twin is)\n");
    }
    v1::JobSpec spec = r.spec;
    spec.set_label("replay of job " + std::to_string(was.job_id()) +
                   (was.label().empty() ? "" : ": " + was.label()));
    const v1::Job now = run(*c, spec);
    std::printf("  replay:   %s\n", outcome(now).c_str());
    std::vector<std::string> differences;
    if (now.state() != was.state()) {
      differences.push_back(std::string("state ") + state_name(was.state()) + " -> " +
                            state_name(now.state()));
    }
    if (now.error().code() != was.error().code()) {
      differences.push_back("error " + v1::ErrorCode_Name(was.error().code()) + " -> " +
                            v1::ErrorCode_Name(now.error().code()));
    }
    for (const v1::ObjectTelemetry& o_now : objects_now(*c)) {
      const auto& recorded = r.job.final_objects();
      const auto it = std::find_if(recorded.begin(), recorded.end(),
                                   [&](const auto& x) { return x.name() == o_now.name(); });
      if (it == recorded.end()) {
        std::printf("  %-6s the twin says it ends at %s (the recording has no pose of it)\n",
                    o_now.name().c_str(), where(o_now).c_str());
        continue;
      }
      const double d = std::hypot(o_now.pose().x_mm() - it->pose().x_mm(),
                                  o_now.pose().y_mm() - it->pose().y_mm(),
                                  o_now.pose().z_mm() - it->pose().z_mm());
      std::printf("  %-6s recorded at %s, replayed at %s: %.1f mm apart\n", o_now.name().c_str(),
                  where(*it).c_str(), where(o_now).c_str(), d);
      if (d > o.tolerance_mm) {
        char text[96];
        std::snprintf(text, sizeof text, "%s %.1f mm from its recorded end", o_now.name().c_str(),
                      d);
        differences.push_back(text);
      }
    }
    if (differences.empty()) {
      std::printf("  same outcome\n");
    } else {
      ++differing;
      std::string all;
      for (const std::string& d : differences) all += (all.empty() ? "" : "; ") + d;
      std::printf("  differs: %s\n", all.c_str());
    }
  }
  std::printf("%zu job(s) replayed: %zu as recorded, %d differ\n", records.size(),
              records.size() - static_cast<std::size_t>(differing), differing);
  return differing == 0 ? 0 : 2;
}

}  // namespace braccio
