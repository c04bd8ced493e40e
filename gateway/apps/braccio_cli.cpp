// braccio: the command-line client of braccio-gateway.
//
//   braccio [--host H] [--port P] info | pick-place --pick X,Y,Z --place X,Y,Z [--object ball|box]
//           | trajectory FILE.csv [--interpolation cubic|linear|shape-preserving]
//           | move M1 M2 M3 M4 M5 M6 | home | gripper MM | jobs | cancel ID
//           | pose save NAME | pose list | pose go NAME | pose delete NAME
//           | estop [REASON] | reset-estop | monitor | record FILE.csv [--trajectory]
//           | replay JOURNAL [--job ID]... [--since UNIX_S] [--until UNIX_S]   (journal_replay.hpp)
//           | fault silence MS | fault noise CORRUPT DROP [MS] | fault stall M1..M6
//           | fault slip OBJECT FRICTION | fault clear
//
// Credentials and TLS (apply_credentials in client.hpp): --token-file, --ca-file, --tls, or the
// environment's BRACCIO_TOKEN / BRACCIO_TOKEN_FILE, BRACCIO_CA_FILE, BRACCIO_TLS=1; the command
// line wins. --token works too but shows the token to anyone running ps.
//
// Jobs are followed live (phase and a progress bar) until they end; the exit status is 0 when
// the job succeeds, 1 when it is refused or fails, 3 when there is no gateway.

#include <google/protobuf/util/json_util.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "braccio/client/client.hpp"
#include "braccio/common/version.hpp"

#include "calibrate.hpp"
#include "cli_csv.hpp"
#include "cli_input.hpp"
#include "journal_replay.hpp"

using namespace braccio;
using namespace std::chrono_literals;

namespace {

std::atomic<bool> g_interrupted{false};

v1::PointMm point_of(const std::string& s, const std::string& what) {
  const std::vector<double> v = cli::parse_numbers(s, what + " (X,Y,Z in millimetres)");
  if (v.size() != 3)
    throw cli::UsageError(what + ": '" + s + "': expected X,Y,Z (3 numbers, mm), got " +
                          std::to_string(v.size()));
  v1::PointMm p;
  p.set_x_mm(v[0]);
  p.set_y_mm(v[1]);
  p.set_z_mm(v[2]);
  return p;
}

// A message in protobuf's JSON mapping, with api.proto's field names.
std::string json_of(const google::protobuf::Message& m) {
  std::string out;
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  if (!google::protobuf::util::MessageToJsonString(m, &out, options).ok())
    throw ClientError("cannot write a " + m.GetTypeName() + " as JSON");
  return out;
}

std::string bar(double progress, int width = 30) {
  const int n = static_cast<int>(std::lround(std::clamp(progress, 0.0, 1.0) * width));
  return "[" + std::string(static_cast<std::size_t>(n), '#') +
         std::string(static_cast<std::size_t>(width - n), '.') + "]";
}

void print_objects(const google::protobuf::RepeatedPtrField<v1::ObjectTelemetry>& objects) {
  for (const auto& o : objects) {
    std::printf("  %-6s at (%7.1f, %7.1f, %6.1f) mm  %s%s\n", o.name().c_str(), o.pose().x_mm(),
                o.pose().y_mm(), o.pose().z_mm(), v1::GraspState_Name(o.grasp()).c_str() + 12,
                o.predicted() ? " (predicted)" : "");
  }
}

// The serial link's health in one line (the Mega's; the twin has no link).
std::string link_summary(const v1::LinkHealth& l) {
  char text[256];
  std::snprintf(text, sizeof text,
                "link %s, round trip %.1f ms, %u setpoints ahead, %llu of %llu blocks resent, bad "
                "blocks %llu in / %llu out, %u refused, %u late, %u reconnects",
                l.connected() ? "up" : "DOWN", l.round_trip_ms(), l.setpoints_ahead(),
                static_cast<unsigned long long>(l.retransmitted()),
                static_cast<unsigned long long>(l.blocks_sent()),
                static_cast<unsigned long long>(l.host_bad_blocks()),
                static_cast<unsigned long long>(l.firmware_bad_blocks()), l.refused_setpoints(),
                l.late_setpoints(), l.reconnects());
  return text;
}

// The job journal's line of `braccio info`.
std::string journal_summary(const v1::JournalHealth& j) {
  if (!j.enabled()) return "journal: none (jobs in memory, lost at exit)";
  char text[256];
  std::snprintf(
      text, sizeof text,
      "journal: %s; %.1f MiB free (journal.min_free_bytes %.1f MiB), WAL %.0f KiB%s",
      j.accepting() ? "accepting jobs" : "REFUSING JOBS",
      static_cast<double>(j.free_bytes()) / 1048576.0,
      static_cast<double>(j.min_free_bytes()) / 1048576.0,
      static_cast<double>(j.wal_bytes()) / 1024.0,
      j.unjournaled_jobs() > 0
          ? (", " + std::to_string(j.unjournaled_jobs()) + " job(s) not on record").c_str()
          : "");
  std::string out = text;
  if (!j.fault().empty()) {
    char retry[64];
    std::snprintf(retry, sizeof retry, " (retried every %.3g s)", j.retry_interval_s());
    out += "\n  " + j.fault() + retry;
  }
  return out;
}

// Follows a job until it ends, drawing its phase and progress; returns the final job.
v1::Job follow(Client& c, std::uint64_t id) {
  c.subscribe(20);
  std::string last_phase;
  while (!g_interrupted) {
    auto t = c.next_telemetry(200ms);
    v1::Job j;
    try {
      j = c.get_job(id);
    } catch (const ClientError&) {
      break;
    }
    if (is_final(j.state())) {
      std::printf("\r  job %llu %-10s %-10s %s %5.1f%%\n", static_cast<unsigned long long>(id),
                  v1::JobState_Name(j.state()).c_str() + 10, j.phase().c_str(),
                  bar(j.progress()).c_str(), 100.0 * j.progress());
      return j;
    }
    std::printf("\r  job %llu %-10s %-10s %s %5.1f%%", static_cast<unsigned long long>(id),
                v1::JobState_Name(j.state()).c_str() + 10, j.phase().c_str(),
                bar(j.progress()).c_str(), 100.0 * j.progress());
    std::fflush(stdout);
  }
  if (g_interrupted) {
    std::printf("\n  interrupted: cancelling job %llu\n", static_cast<unsigned long long>(id));
    return c.cancel(id);
  }
  throw ClientError("lost the gateway while following job " + std::to_string(id));
}

int run_job(Client& c, const v1::JobSpec& spec, bool wait, bool show_objects) {
  const v1::SubmitJobReply r = c.submit(spec);
  if (r.state() == v1::JOB_STATE_REJECTED) {
    std::fprintf(stderr, "braccio: job refused (%s): %s%s\n",
                 v1::ErrorCode_Name(r.error().code()).c_str(), r.error().message().c_str(),
                 r.error().field().empty() ? "" : (" [" + r.error().field() + "]").c_str());
    return 1;
  }
  std::printf("job %llu queued\n", static_cast<unsigned long long>(r.job_id()));
  if (!wait) return 0;
  const v1::Job j = follow(c, r.job_id());
  if (j.state() != v1::JOB_STATE_SUCCEEDED) {
    std::fprintf(stderr, "braccio: job %llu %s (%s): %s\n",
                 static_cast<unsigned long long>(j.job_id()),
                 v1::JobState_Name(j.state()).c_str() + 10,
                 v1::ErrorCode_Name(j.error().code()).c_str(), j.error().message().c_str());
    return 1;
  }
  std::printf("  %.2f s of motion (%.2f s on the arm's clock)\n", j.planned_duration_s(),
              j.finished_s() - j.started_s());
  if (j.has_place_error_mm())
    std::printf("  placed %.1f mm from the place point\n", j.place_error_mm());
  for (const std::string& warning : j.warnings()) std::printf("  warning: %s\n", warning.c_str());
  if (show_objects && j.final_objects_size() > 0) {
    std::printf("objects at the end:\n");
    print_objects(j.final_objects());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"braccio: drive the Braccio (or its twin) through braccio-gateway"};
  app.set_version_flag("--version", braccio::version::line("braccio"));
  app.require_subcommand(1);
  Client::Options options;
  options.client_name = "braccio-cli";
  app.add_option("--host", options.host, "the gateway's address (else $BRACCIO_HOST)")
      ->envname("BRACCIO_HOST")
      ->capture_default_str();
  app.add_option("--port", options.port, "the gateway's port (else $BRACCIO_PORT)")
      ->envname("BRACCIO_PORT")
      ->capture_default_str();
  CredentialFlags credentials;
  app.add_option("--token", credentials.token,
                 "a token of the gateway's auth.tokens (visible in ps: prefer --token-file or "
                 "BRACCIO_TOKEN)");
  app.add_option("--token-file", credentials.token_file,
                 "a file whose first line is the token, mode 0600 (else $BRACCIO_TOKEN_FILE, "
                 "or the token in $BRACCIO_TOKEN)");
  app.add_option("--ca-file", credentials.ca_file,
                 "PEM CA to verify the gateway's TLS certificate with; implies --tls (else "
                 "$BRACCIO_CA_FILE; none: the system's CA store)");
  app.add_flag("--tls", credentials.tls,
               "speak TLS to a gateway with listen.tls (else $BRACCIO_TLS=1)");
  bool no_wait = false;
  app.add_flag("--no-wait", no_wait, "return once the job is queued");

  auto* info = app.add_subcommand("info", "the gateway, its backend, limits and workspace");

  auto* pp = app.add_subcommand("pick-place", "pick an object and put it down");
  std::string pick, place, object = "none";
  double speed = 0.0, approach = 0.0;
  pp->add_option("--pick", pick, "gripper centre at the grasp, X,Y,Z mm")->required();
  pp->add_option("--place", place, "gripper centre at the release, X,Y,Z mm")->required();
  pp->add_option("--object", object, "ball, box or none")
      ->check(CLI::IsMember({"ball", "box", "none"}));
  pp->add_option("--speed", speed, "fraction of the servos' rated speed (0 = default)")
      ->check(cli::finite_number());
  pp->add_option("--approach", approach, "approach height, mm (0 = 60)")
      ->check(cli::finite_number());

  auto* tr = app.add_subcommand("trajectory",
                                "a path from a CSV: x_mm,y_mm,z_mm or time_s,M1..M6 per line");
  std::string csv;
  double max_speed = 0.0;
  tr->add_option("file", csv, "the CSV file")->required();
  tr->add_option("--speed", speed, "fraction of the servos' rated speed (0 = default)")
      ->check(cli::finite_number());
  tr->add_option("--max-speed", max_speed, "cap on the gripper's speed, mm/s")
      ->check(cli::finite_number());
  v1::Interpolation interpolation = v1::INTERPOLATION_UNSPECIFIED;
  tr->add_option("--interpolation", interpolation,
                 "how joint waypoints are joined: cubic (the default), linear, or "
                 "shape-preserving (no overshoot: for a recording)")
      ->transform(CLI::CheckedTransformer(
          std::map<std::string, v1::Interpolation>{
              {"cubic", v1::INTERPOLATION_CUBIC_SPLINE},
              {"linear", v1::INTERPOLATION_LINEAR},
              {"shape-preserving", v1::INTERPOLATION_SHAPE_PRESERVING}},
          CLI::ignore_case));

  auto* mv = app.add_subcommand("move", "move the servos to M1..M6 (servo degrees)");
  std::vector<double> servo;
  mv->add_option("servo_deg", servo, "M1 M2 M3 M4 M5 M6")
      ->required()
      ->expected(6)
      ->check(cli::finite_number());
  mv->add_option("--speed", speed, "fraction of the servos' rated speed (0 = default)")
      ->check(cli::finite_number());

  auto* hm = app.add_subcommand("home", "back to the home pose (straight up)");
  hm->add_option("--speed", speed, "fraction of the servos' rated speed (0 = default)")
      ->check(cli::finite_number());
  auto* gr = app.add_subcommand("gripper", "open the gripper to OPENING mm between the pads");
  double opening = 0.0;
  gr->add_option("opening_mm", opening, "0 (closed) to 90")
      ->required()
      ->check(cli::finite_number());

  auto* pose = app.add_subcommand("pose", "named poses: save, list, go, delete");
  pose->require_subcommand(1);
  std::string pose_name;
  auto* pose_save = pose->add_subcommand("save", "save the arm's commanded pose as NAME");
  pose_save->add_option("name", pose_name, "1..64 characters, no spaces")->required();
  auto* pose_list = pose->add_subcommand("list", "the saved poses");
  auto* pose_go = pose->add_subcommand("go", "move to the pose saved as NAME (a joint move)");
  pose_go->add_option("name", pose_name)->required();
  pose_go->add_option("--speed", speed, "fraction of the servos' rated speed (0 = default)")
      ->check(cli::finite_number());
  auto* pose_delete = pose->add_subcommand("delete", "forget the pose saved as NAME");
  pose_delete->add_option("name", pose_name)->required();

  auto* jobs = app.add_subcommand("jobs", "list the jobs");
  bool all = false;
  jobs->add_flag("--all", all, "include finished jobs");
  auto* job = app.add_subcommand("job", "one job: its state, phase, error, warnings, placement");
  std::uint64_t job_id = 0;
  job->add_option("id", job_id, "the job id")->required();
  // For scripts: the API's own messages in protobuf's JSON mapping (api.proto's field names).
  bool as_json = false;
  for (CLI::App* sub : {info, jobs, job})
    sub->add_flag("--json", as_json, "print the API's message as JSON (api.proto's names)");
  auto* cn = app.add_subcommand("cancel", "cancel a job");
  cn->add_option("id", job_id, "the job id")->required();
  auto* es = app.add_subcommand("estop", "stop the arm and refuse jobs until reset-estop");
  std::string reason;
  es->add_option("reason", reason, "why (shown in the jobs' errors)");
  auto* rs = app.add_subcommand("reset-estop", "release the e-stop");
  auto* mon = app.add_subcommand("monitor", "live view: job, phase, progress, arm, objects");
  std::uint32_t rate = 10;
  mon->add_option("--rate", rate, "telemetry rate, 1..100 Hz");
  auto* rec = app.add_subcommand("record", "telemetry to CSV until Ctrl-C (or --duration)");
  std::string out_path;
  double duration = 0.0;
  rec->add_option("file", out_path, "the CSV to write")->required();
  rec->add_option("--rate", rate, "telemetry rate, 1..100 Hz");
  rec->add_option("--duration", duration, "seconds to record (0 = until Ctrl-C)");
  bool as_trajectory = false;
  rec->add_flag("--trajectory", as_trajectory,
                "write time_s,M1..M6 (the backend's clock, the commanded servo angles), which "
                "`braccio trajectory FILE --interpolation shape-preserving` replays");

  auto* rp = app.add_subcommand(
      "replay", "run jobs recorded in a gateway's journal again on a twin gateway, and compare");
  ReplayOptions replay;
  rp->add_option("journal", replay.journal, "the journal file (journal.state_dir/journal.sqlite3)")
      ->required()
      ->check(CLI::ExistingFile);
  rp->add_option("--job", replay.job_ids, "a job's id (again for more)");
  rp->add_option("--since", replay.since_unix_s, "jobs submitted from this Unix time (s)");
  rp->add_option("--until", replay.until_unix_s, "and before this one (s)");
  rp->add_option("--tolerance", replay.tolerance_mm,
                 "an object ending farther than this (mm) from its record differs")
      ->capture_default_str();

  auto* cal = app.add_subcommand(
      "calibrate",
      "joint by joint, move each servo until the arm matches its reference, and write the "
      "offsets for the gateway's arm.calibration (operator)");
  CalibrateOptions calibration;
  cal->add_option("--write", calibration.output, "the calibration file to write")
      ->capture_default_str();
  cal->add_option("--joints", calibration.joints, "the servos to calibrate, in order")
      ->capture_default_str();
  cal->add_option("--speed", calibration.speed_fraction,
                  "fraction of the rated speed for each step")
      ->capture_default_str()
      ->check(cli::finite_number())
      ->check(CLI::Range(0.01, 1.0));

  auto* fault = app.add_subcommand(
      "fault",
      "inject a fault to test a client against it (admin; the gateway's config must enable it)");
  fault->require_subcommand(1);
  v1::InjectFault injected;
  auto* silence = fault->add_subcommand("silence", "the Mega's link says nothing for MS ms");
  std::uint32_t fault_ms = 0;
  silence->add_option("ms", fault_ms, "milliseconds, 1..60000")->required();
  auto* noise =
      fault->add_subcommand("noise", "the Mega's link corrupts and drops these fractions of bytes");
  double corrupt = 0.0, drop = 0.0;
  noise->add_option("corrupt", corrupt, "fraction of bytes corrupted each way, 0..0.5")
      ->required()
      ->check(cli::finite_number());
  noise->add_option("drop", drop, "fraction of bytes dropped each way, 0..0.5")
      ->required()
      ->check(cli::finite_number());
  noise->add_option("ms", fault_ms, "for how long, ms (0 or none: until 'fault clear')");
  auto* stall = fault->add_subcommand("stall", "a servo of the twin stops where it is");
  std::string channel;
  stall->add_option("channel", channel, "M1..M6")->required();
  auto* slip = fault->add_subcommand("slip", "an object of the twin gets this friction");
  std::string slip_object;
  double friction = 0.0;
  slip->add_option("object", slip_object, "a scene object (braccio info lists them)")->required();
  slip->add_option("friction", friction, "the new friction coefficient, 0..1")
      ->required()
      ->check(cli::finite_number());
  auto* clear = fault->add_subcommand("clear", "every injected fault undone");

  app.footer(
      "exit status: 0 done; 1 an error, or a job that did not succeed; 2 a usage error; 3 no "
      "gateway at the address");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) return app.exit(e);
    const std::string hint = cli::unknown_argument_hint(app, argc, argv);
    std::fprintf(stderr,
                 "braccio: %s\nusage: braccio [OPTIONS] SUBCOMMAND ...; braccio --help "
                 "lists them, braccio SUBCOMMAND --help its options\n",
                 hint.empty() ? e.what() : hint.c_str());
    return 2;
  }
  std::signal(SIGINT, [](int) { g_interrupted = true; });

  if (*fault) {
    if (*silence) {
      injected.set_kind(v1::FAULT_KIND_LINK_SILENCE);
      injected.set_duration_ms(fault_ms);
    } else if (*noise) {
      injected.set_kind(v1::FAULT_KIND_LINK_NOISE);
      injected.set_corrupt_rate(corrupt);
      injected.set_drop_rate(drop);
      injected.set_duration_ms(fault_ms);
    } else if (*stall) {
      injected.set_kind(v1::FAULT_KIND_SERVO_STALL);
      injected.set_channel(channel);
    } else if (*slip) {
      injected.set_kind(v1::FAULT_KIND_OBJECT_SLIP);
      injected.set_object(slip_object);
      injected.set_friction(friction);
    } else if (*clear) {
      injected.set_kind(v1::FAULT_KIND_CLEAR);
    }
  }

  try {
    // What the arguments mean is checked before anything connects: a usage error is one.
    v1::PointMm pick_point, place_point;
    if (*pp) {
      pick_point = point_of(pick, "--pick");
      place_point = point_of(place, "--place");
    }
    v1::JobSpec trajectory;
    if (*tr) trajectory = trajectory_from_csv(csv, speed, max_speed, interpolation);
    apply_credentials(options, credentials);
    if (*rp) return replay_journal(replay, options);
    auto c = Client::connect(options);
    const v1::Welcome& w = c->welcome();
    if (*cal) return calibrate(*c, calibration);
    if (*fault) {
      c->inject_fault(injected);
      std::printf("fault %s in place\n", v1::FaultKind_Name(injected.kind()).c_str() + 11);
      return 0;
    }
    if (*info && as_json) {
      c->subscribe(50);  // the link's health and the e-stop are in the telemetry
      const auto t = c->next_telemetry(1s);
      std::printf("{\"welcome\": %s, \"telemetry\": %s}\n", json_of(w).c_str(),
                  t ? json_of(*t).c_str() : "null");
      return 0;
    }
    if (*jobs && as_json) {
      std::printf("%s\n", json_of(c->list_jobs(all)).c_str());
      return 0;
    }
    if (*job) {
      const v1::Job j = c->get_job(job_id);
      if (as_json) {
        std::printf("%s\n", json_of(j).c_str());
        return 0;
      }
      std::printf("job %llu %s %s, phase %s, %.1f%%%s%s\n",
                  static_cast<unsigned long long>(j.job_id()),
                  v1::JobKind_Name(j.kind()).c_str() + 9, v1::JobState_Name(j.state()).c_str() + 10,
                  j.phase().empty() ? "-" : j.phase().c_str(), 100.0 * j.progress(),
                  j.label().empty() ? "" : (", " + j.label()).c_str(),
                  j.submitted_by().empty() ? "" : (", by " + j.submitted_by()).c_str());
      if (j.error().code() != v1::ERROR_CODE_UNSPECIFIED) {
        std::printf("  %s: %s\n", v1::ErrorCode_Name(j.error().code()).c_str(),
                    j.error().message().c_str());
      }
      if (j.has_place_error_mm())
        std::printf("  placed %.1f mm from the place point\n", j.place_error_mm());
      for (const std::string& warning : j.warnings())
        std::printf("  warning: %s\n", warning.c_str());
      return 0;
    }
    if (*info) {
      std::printf("%s, protocol %u, backend %s (%s)\n", w.server_version().c_str(),
                  w.protocol_version(), v1::BackendKind_Name(w.backend()).c_str() + 13,
                  w.backend_description().c_str());
      std::printf("session: %s as %s%s\n", w.identity().c_str(),
                  v1::Role_Name(w.role()).c_str() + 5, options.tls ? ", over TLS" : "");
      std::printf("measures: joints %s, object poses %s, grasp state %s\n",
                  w.capabilities().measured_joints() ? "yes" : "no",
                  w.capabilities().object_poses() ? "yes" : "no",
                  w.capabilities().grasp_state() ? "yes" : "no");
      for (const auto& j : w.limits().joints()) {
        std::printf(
            "  %s %-12s servo %5.1f..%5.1f deg (home %5.1f, calibrated %+5.2f), %6.1f deg/s, "
            "%6.0f deg/s^2\n",
            j.channel().c_str(), j.name().c_str(), j.min_servo_deg(), j.max_servo_deg(),
            j.home_servo_deg(), j.servo_offset_deg(), j.max_speed_deg_s(), j.max_accel_deg_s2());
      }
      std::printf(
          "workspace: radius %.0f mm minus a cylinder of %.0f mm radius, %.0f mm high; floor z >= "
          "%.1f mm\n",
          w.workspace().radius_mm(), w.workspace().cylinder_radius_mm(),
          w.workspace().cylinder_height_mm(), w.workspace().floor_z_mm());
      std::printf("queue depth %u, telemetry %u..%u Hz\n", w.limits().max_queue_depth(),
                  w.limits().min_telemetry_rate_hz(), w.limits().max_telemetry_rate_hz());
      if (w.objects_size() > 0) {
        std::printf("objects:");
        for (const auto& o : w.objects()) std::printf(" %s", o.c_str());
        std::printf("\n");
      }
      c->subscribe(50);  // the link's health is in the telemetry, not the Welcome
      const auto t = c->next_telemetry(1s);
      if (t && t->health().has_link())
        std::printf("%s\n", link_summary(t->health().link()).c_str());
      if (t && !t->health().ok()) std::printf("  %s\n", t->health().fault().c_str());
      if (t) {
        std::printf("%s\n", t->estop() ? "e-stop: SET, every job refused until reset-estop"
                                       : "e-stop: clear");
      }
      // The telemetry's is newer than the Welcome's.
      std::printf("%s\n", journal_summary(t ? t->journal() : w.journal()).c_str());
      return 0;
    }
    if (*pp) {
      v1::JobSpec spec;
      auto* m = spec.mutable_pick_place();
      *m->mutable_pick() = pick_point;
      *m->mutable_place() = place_point;
      m->set_object(object == "ball"  ? v1::OBJECT_KIND_BALL
                    : object == "box" ? v1::OBJECT_KIND_BOX
                                      : v1::OBJECT_KIND_NONE);
      m->set_speed_fraction(speed);
      m->set_approach_height_mm(approach);
      spec.set_label("pick-place " + object);
      return run_job(*c, spec, !no_wait, true);
    }
    if (*tr) return run_job(*c, trajectory, !no_wait, false);
    if (*mv) {
      v1::JobSpec spec;
      for (double d : servo) spec.mutable_joint_move()->add_servo_deg(d);
      spec.mutable_joint_move()->set_speed_fraction(speed);
      return run_job(*c, spec, !no_wait, false);
    }
    if (*hm) {
      v1::JobSpec spec;
      spec.mutable_home()->set_speed_fraction(speed);
      return run_job(*c, spec, !no_wait, false);
    }
    if (*gr) {
      v1::JobSpec spec;
      spec.mutable_gripper()->set_opening_mm(opening);
      return run_job(*c, spec, !no_wait, false);
    }
    if (*pose_save) {
      const v1::Pose p = c->save_pose(pose_name);
      std::printf("pose '%s' saved:", p.name().c_str());
      for (double d : p.servo_deg()) std::printf(" %.2f", d);
      std::printf("\n");
      return 0;
    }
    if (*pose_list) {
      const v1::PoseList l = c->list_poses();
      if (l.poses_size() == 0) std::printf("no saved poses (braccio pose save NAME)\n");
      for (const v1::Pose& p : l.poses()) {
        std::printf("%-20s", p.name().c_str());
        for (double d : p.servo_deg()) std::printf(" %7.2f", d);
        std::printf("  (by %s)\n", p.saved_by().c_str());
      }
      return 0;
    }
    if (*pose_go) {
      const v1::PoseList l = c->list_poses();
      const auto it = std::find_if(l.poses().begin(), l.poses().end(),
                                   [&](const v1::Pose& p) { return p.name() == pose_name; });
      if (it == l.poses().end())
        throw ClientError("no saved pose is named '" + pose_name + "' (braccio pose list)");
      v1::JobSpec spec;
      for (double d : it->servo_deg()) spec.mutable_joint_move()->add_servo_deg(d);
      spec.mutable_joint_move()->set_speed_fraction(speed);
      spec.set_label("pose " + pose_name);
      return run_job(*c, spec, !no_wait, false);
    }
    if (*pose_delete) {
      c->delete_pose(pose_name);
      std::printf("pose '%s' deleted\n", pose_name.c_str());
      return 0;
    }
    if (*jobs) {
      const v1::JobList l = c->list_jobs(all);
      if (l.jobs_size() == 0) std::printf("no jobs\n");
      for (const auto& j : l.jobs()) {
        std::printf("%4llu  %-11s %-10s %-10s %5.1f%%  %-14s %s\n",
                    static_cast<unsigned long long>(j.job_id()),
                    v1::JobKind_Name(j.kind()).c_str() + 9,
                    v1::JobState_Name(j.state()).c_str() + 10, j.phase().c_str(),
                    100.0 * j.progress(), j.submitted_by().c_str(), j.error().message().c_str());
      }
      return 0;
    }
    if (*cn) {
      const v1::Job j = c->cancel(job_id);
      std::printf("job %llu %s\n", static_cast<unsigned long long>(j.job_id()),
                  v1::JobState_Name(j.state()).c_str() + 10);
      return 0;
    }
    if (*es) {
      c->estop(reason);
      std::printf("e-stop engaged: jobs are refused until 'braccio reset-estop'\n");
      return 0;
    }
    if (*rs) {
      c->reset_estop();
      std::printf("e-stop released\n");
      return 0;
    }
    if (*mon) {
      c->subscribe(rate);
      while (!g_interrupted && c->connected()) {
        auto t = c->next_telemetry(1s);
        if (!t) continue;
        std::printf(
            "\r t=%8.2f s %s job %-3s %-9s %s %5.1f%%  gripper (%6.1f, %6.1f, %6.1f) mm open "
            "%4.1f mm%s ",
            t->sim_time_s(), t->estop() ? "ESTOP" : "ok   ",
            t->job_id() == 0 ? "-" : std::to_string(t->job_id()).c_str(), t->job_phase().c_str(),
            bar(t->job_progress(), 20).c_str(), 100.0 * t->job_progress(), t->gripper().x_mm(),
            t->gripper().y_mm(), t->gripper().z_mm(), t->gripper_opening_mm(),
            t->health().ok() ? "" : (" FAULT: " + t->health().fault()).c_str());
        if (t->health().has_link()) {
          const v1::LinkHealth& l = t->health().link();
          std::printf("link %s rtt %4.1f ms ahead %2u resent %llu ", l.connected() ? "up" : "DOWN",
                      l.round_trip_ms(), l.setpoints_ahead(),
                      static_cast<unsigned long long>(l.retransmitted()));
        }
        std::fflush(stdout);
      }
      std::printf("\n");
      if (auto g = c->goodbye(); g && !g_interrupted)
        std::fprintf(stderr, "braccio: %s\n", g->message().c_str());
      return 0;
    }
    if (*rec && as_trajectory) {
      std::ofstream out(out_path);
      if (!out) throw ClientError("cannot write " + out_path + ": " + std::strerror(errno));
      c->subscribe(rate);
      const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(duration);
      std::vector<std::pair<double, std::vector<double>>> poses;
      while (!g_interrupted && c->connected() &&
             (duration <= 0.0 || std::chrono::steady_clock::now() < end)) {
        auto t = c->next_telemetry(1s);
        if (!t || t->commanded_servo_deg_size() != 6) continue;
        poses.emplace_back(t->sim_time_s(), std::vector<double>(t->commanded_servo_deg().begin(),
                                                                t->commanded_servo_deg().end()));
      }
      const std::size_t rows =
          write_trajectory_csv(out, std::move(poses), c->welcome().limits().servo_frame_s());
      std::printf(
          "%zu poses written to %s (replay: braccio trajectory %s --interpolation "
          "shape-preserving)\n",
          rows, out_path.c_str(), out_path.c_str());
      return 0;
    }
    if (*rec) {
      std::ofstream out(out_path);
      if (!out) throw ClientError("cannot write " + out_path + ": " + std::strerror(errno));
      out << "seq,sim_time_s,wall_time_s,job_id,job_phase,job_progress,estop";
      for (int i = 1; i <= 6; ++i) out << ",cmd_M" << i << "_deg";
      for (int i = 1; i <= 6; ++i) out << ",meas_M" << i << "_deg";
      out << ",gripper_x_mm,gripper_y_mm,gripper_z_mm,gripper_opening_mm";
      for (const auto& o : w.objects())
        out << "," << o << "_x_mm," << o << "_y_mm," << o << "_z_mm," << o << "_grasp";
      out << "\n";
      c->subscribe(rate);
      const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(duration);
      std::size_t rows = 0;
      while (!g_interrupted && c->connected() &&
             (duration <= 0.0 || std::chrono::steady_clock::now() < end)) {
        auto t = c->next_telemetry(1s);
        if (!t) continue;
        out << t->seq() << "," << t->sim_time_s() << "," << std::fixed << t->wall_time_s()
            << std::defaultfloat << "," << t->job_id() << "," << t->job_phase() << ","
            << t->job_progress() << "," << t->estop();
        for (int i = 0; i < 6; ++i)
          out << ","
              << (i < t->commanded_servo_deg_size() ? t->commanded_servo_deg(i) : std::nan(""));
        for (int i = 0; i < 6; ++i)
          out << ","
              << (i < t->measured_servo_deg_size() ? t->measured_servo_deg(i) : std::nan(""));
        out << "," << t->gripper().x_mm() << "," << t->gripper().y_mm() << ","
            << t->gripper().z_mm() << "," << t->gripper_opening_mm();
        for (const auto& o : t->objects()) {
          out << "," << o.pose().x_mm() << "," << o.pose().y_mm() << "," << o.pose().z_mm() << ","
              << v1::GraspState_Name(o.grasp()).substr(12);
        }
        out << "\n";
        ++rows;
      }
      std::printf("%zu telemetry rows written to %s\n", rows, out_path.c_str());
      return 0;
    }
  } catch (const cli::UsageError& e) {
    std::fprintf(stderr, "braccio: %s\n", e.what());
    return 2;
  } catch (const ClientError& e) {
    const bool absent =
        e.code() == v1::ERROR_CODE_UNSPECIFIED && std::string(e.what()).rfind("no gateway", 0) == 0;
    std::fprintf(
        stderr, "braccio: %s%s\n",
        e.code() == v1::ERROR_CODE_UNSPECIFIED ? "" : (v1::ErrorCode_Name(e.code()) + ": ").c_str(),
        e.what());
    return absent ? 3 : 1;
  } catch (const std::exception& e) {  // nothing a user gives may abort the CLI
    std::fprintf(stderr, "braccio: %s\n", e.what());
    return 1;
  }
  return 0;
}
