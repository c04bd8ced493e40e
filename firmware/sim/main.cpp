// braccio-mega-sim: the Braccio firmware's ELF in simavr, its UART0 on a pseudo-terminal, so
// a gateway (or any serial program) talks to it as to a Mega on /dev/ttyACM0. Prints
// "pty /dev/pts/N" first. Paced to the wall clock by default.
//
// With --scene, the twin's physics runs behind the firmware (physics_coupling.hpp): the pins'
// pulses drive it in lock-step with the AVR's clock, and what it measures goes out on a side
// channel (HARNESS_CHANNEL.md) whose socket's path is printed as "channel PATH" after the pty
// line. --fast-boot runs the firmware's boot as fast as it goes until the servos are powered
// for good (the soft start, 6 s of AVR time), before the pty line: a gateway then finds an arm
// that has powered up, as if the board had been on for a while (a real board resets on open).
//
// --control PATH opens the control socket (HARNESS_CHANNEL.md), with or without a scene: the
// gateway's faults on demand at run time, link silence (nothing crosses the link either way for
// a while) and link noise (corrupt and drop rates as --corrupt and --drop give them at start,
// for a while or until cleared); with --scene also a servo stalled where it is and an object's
// friction lowered until it slips, applied to the twin between two of its frames. Never over the
// serial link.
//
//   braccio-mega-sim [--elf FILE] [--pacing realtime|max|FACTOR] [--link PATH]
//                    [--corrupt RATE] [--drop RATE] [--delay-ms MS] [--seed N]
//                    [--record FILE.csv] [--duration SECONDS]
//                    [--scene FILE.yaml [--urdf FILE] [--channel PATH] [--fast-boot]]
//                    [--control PATH]

#include <fcntl.h>
#include <termios.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "braccio/common/build_paths.hpp"
#include "braccio/common/version.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/sim/scene.hpp"
#include "harness_channel_server.hpp"
#include "mega_sim.hpp"
#include "physics_coupling.hpp"

namespace {

using braccio::mega_sim::MegaSim;

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

// The speed factor for `pacing`: 0 for as fast as possible.
double parse_pacing(const std::string& pacing) {
  if (pacing == "realtime") return 1.0;
  if (pacing == "max") return 0.0;
  char* end = nullptr;
  const double factor = std::strtod(pacing.c_str(), &end);
  if (end == pacing.c_str() || *end != 0 || !(factor >= 0.01 && factor <= 1000.0)) {
    throw CLI::ValidationError("--pacing", "'" + pacing +
                                               "' is not a pacing: use realtime, max, or a "
                                               "speed factor 0.01..1000");
  }
  return factor;
}

// A pseudo-terminal in raw mode; the slave end is kept open here so that the master never
// reads EOF while no client has it open.
struct Pty {
  int master = -1;
  int slave = -1;
  std::string path;
  Pty() {
    master = posix_openpt(O_RDWR | O_NOCTTY);
    if (master < 0 || grantpt(master) != 0 || unlockpt(master) != 0) {
      throw std::runtime_error("cannot create a pseudo-terminal");
    }
    path = ptsname(master);
    slave = open(path.c_str(), O_RDWR | O_NOCTTY);
    termios tio{};
    tcgetattr(slave, &tio);
    cfmakeraw(&tio);
    tcsetattr(slave, TCSANOW, &tio);
    fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);
  }
  ~Pty() {
    if (slave >= 0) close(slave);
    if (master >= 0) close(master);
  }
};

void write_pulses(std::ofstream& csv, MegaSim& sim) {
  const char* names[] = {"M1", "M2", "M3", "M4", "M5", "M6"};
  for (int c = 0; c < 6; ++c) {
    for (const auto& p : sim.servo(c).pulses) {
      csv << braccio::mega_sim::cycles_to_s(p.rise_cycle) << ',' << names[c] << ',' << p.width_us()
          << '\n';
    }
  }
  for (const auto& p : sim.power().pulses) {
    csv << braccio::mega_sim::cycles_to_s(p.rise_cycle) << ",power," << p.width_us() << '\n';
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"The Braccio firmware in simavr, its serial port on a pseudo-terminal"};
  app.set_version_flag("--version", braccio::version::line("braccio-mega-sim"));
  MegaSim::Options options;
  options.elf = braccio::build_paths::firmware_elf().string();
  std::string pacing = "realtime", link, record;
  double corrupt = 0.0, drop = 0.0, delay_ms = 0.0, duration = 0.0;
  app.add_option("--elf", options.elf, "the firmware ELF")->check(CLI::ExistingFile);
  app.add_option("--pacing", pacing, "realtime, max, or a speed factor 0.01..1000");
  app.add_option("--link", link, "also make a symlink to the pty here");
  app.add_option("--corrupt", corrupt, "fraction of link bytes corrupted, each way")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--drop", drop, "fraction of link bytes dropped, each way")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--delay-ms", delay_ms, "delay of every link byte, each way")
      ->check(CLI::Range(0.0, 10000.0));
  app.add_option("--seed", options.seed, "seed of the fault injection");
  app.add_option("--record", record, "write every pulse (time_s,pin,width_us) to this CSV");
  app.add_option("--duration", duration, "stop after this many simulated seconds (0: never)")
      ->check(CLI::Range(0.0, 1e9));
  std::string scene_path, urdf_path = braccio::build_paths::urdf().string(), channel_path;
  bool fast_boot = false;
  app.add_option("--scene", scene_path, "run the twin's physics behind the firmware, in this scene")
      ->check(CLI::ExistingFile);
  app.add_option("--urdf", urdf_path, "the arm, with --scene")->check(CLI::ExistingFile);
  app.add_option("--channel", channel_path,
                 "the side channel's socket, with --scene (default: one in the temp directory)");
  app.add_flag("--fast-boot", fast_boot,
               "with --scene: run the boot as fast as possible until the servos are powered");
  std::string control_path;
  app.add_option("--control", control_path,
                 "listen for the gateway's control records (faults on demand) on this socket");
  CLI11_PARSE(app, argc, argv);
  if (scene_path.empty() && (!channel_path.empty() || fast_boot)) {
    std::cerr << "braccio-mega-sim: --channel and --fast-boot need --scene (the twin's physics)\n";
    return 2;
  }

  try {
    const double factor = parse_pacing(pacing);
    options.to_firmware = options.to_host = {corrupt, drop, delay_ms / 1000.0};
    // libsimavr prints its loading chatter on stdout; keep stdout for the pty line.
    std::fflush(stdout);
    const int saved_stdout = dup(STDOUT_FILENO);
    dup2(STDERR_FILENO, STDOUT_FILENO);
    MegaSim sim(options);
    std::fflush(stdout);
    dup2(saved_stdout, STDOUT_FILENO);
    close(saved_stdout);
    Pty pty;
    if (!link.empty()) {
      std::filesystem::remove(link);
      std::filesystem::create_symlink(pty.path, link);
    }
    // The physics behind the firmware, and its side channel.
    std::optional<braccio::model::ArmModel> arm;
    std::optional<braccio::sim::Scene> scene;
    std::unique_ptr<braccio::mega_sim::PhysicsCoupling> physics;
    std::unique_ptr<braccio::mega_sim::HarnessChannelServer> channel;
    if (!scene_path.empty()) {
      scene = braccio::sim::load_scene(scene_path);
      // The arm as built: the scene's servo offsets are its error, which pulses drive.
      arm = braccio::model::ArmModel::load(urdf_path).with_servo_offsets(
          scene->arm.servo_offsets_deg);
      physics = std::make_unique<braccio::mega_sim::PhysicsCoupling>(sim, *arm, *scene);
      if (channel_path.empty()) {
        channel_path = (std::filesystem::temp_directory_path() /
                        ("braccio-mega-sim-" + std::to_string(getpid()) + ".sock"))
                           .string();
      }
      channel = std::make_unique<braccio::mega_sim::HarnessChannelServer>(channel_path);
      physics->on_frame([&](const braccio::gateway::HarnessRecord& r) { channel->publish(r); });
    }
    if (fast_boot) {
      // Until pin 12 has been high for a whole frame (the soft start ends at 6 s), at most 10 s;
      // the firmware's banner waits in the pty for the gateway.
      while (!g_stop && sim.time_s() < 10.0 && physics->last_record().servo_power < 1.0) {
        sim.run_until(sim.cycle() + braccio::mega_sim::kCpuHz / 1000);
        const auto out = sim.take_received();
        if (!out.empty() && write(pty.master, out.data(), out.size()) < 0) break;
        sim.clear_pulses();
      }
    }
    std::ofstream csv;
    if (!record.empty()) {
      csv.open(record);
      if (!csv) throw std::runtime_error("cannot write " + record);
      csv << "time_s,pin,width_us\n";
    }
    std::unique_ptr<braccio::mega_sim::HarnessControlServer> control;
    if (!control_path.empty())
      control = std::make_unique<braccio::mega_sim::HarnessControlServer>(control_path);
    std::cout << "pty " << pty.path << std::endl;
    if (channel) std::cout << "channel " << channel->path().string() << std::endl;
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);

    const auto wall_start = std::chrono::steady_clock::now();
    const double sim_start_s = sim.time_s();  // after a fast boot: paced from here
    constexpr std::uint64_t kSlice = braccio::mega_sim::kCpuHz / 2000;  // 0.5 ms
    std::uint8_t buffer[512];
    // Faults on demand, in simulated seconds: a silent link until silent_until; noise until
    // noisy_until (infinity: until cleared), then the link as it was started.
    const braccio::mega_sim::LinkFaults started_to_firmware = options.to_firmware;
    const braccio::mega_sim::LinkFaults started_to_host = options.to_host;
    double silent_until = 0.0, noisy_until = 0.0;
    bool noisy = false;
    while (!g_stop && (duration <= 0.0 || sim.time_s() < duration)) {
      if (control) {
        for (const braccio::gateway::HarnessControl& c : control->take()) {
          using Kind = braccio::gateway::HarnessControl::Kind;
          if (c.kind == Kind::kLinkSilence) {
            silent_until = sim.time_s() + c.duration_s;
            std::cerr << "braccio-mega-sim: link silent for " << c.duration_s << " s\n";
          } else if (c.kind == Kind::kLinkNoise) {
            braccio::mega_sim::LinkFaults to_firmware = started_to_firmware,
                                          to_host = started_to_host;
            to_firmware.corrupt_rate = to_host.corrupt_rate = c.corrupt_rate;
            to_firmware.drop_rate = to_host.drop_rate = c.drop_rate;
            sim.set_link_faults(to_firmware, to_host);
            noisy = true;
            noisy_until = c.duration_s > 0.0 ? sim.time_s() + c.duration_s
                                             : std::numeric_limits<double>::infinity();
            std::cerr << "braccio-mega-sim: link noise, corrupt " << c.corrupt_rate << " drop "
                      << c.drop_rate << " each way\n";
          } else if (c.kind == Kind::kServoStall || c.kind == Kind::kObjectSlip) {
            // Between two slices of AVR time, so between two twin frames (they step inside
            // run_until, on this thread).
            if (!physics) {
              std::cerr << "braccio-mega-sim: a " << to_string(c.kind)
                        << " needs the twin's physics (--scene): ignored\n";
              continue;
            }
            const std::optional<std::string> refused =
                c.kind == Kind::kServoStall ? physics->stall_servo(c.servo_index)
                                            : physics->set_object_friction(c.object, c.friction);
            if (refused) {
              std::cerr << "braccio-mega-sim: the twin refused a " << to_string(c.kind) << ": "
                        << *refused << "\n";
            } else if (c.kind == Kind::kServoStall) {
              std::cerr << "braccio-mega-sim: M" << c.servo_index + 1 << " stalled\n";
            } else {
              std::cerr << "braccio-mega-sim: the " << c.object << "'s friction is now "
                        << c.friction << "\n";
            }
          } else {
            silent_until = 0.0;
            noisy_until = 0.0;
            if (physics) physics->clear_faults();
            std::cerr << "braccio-mega-sim: faults cleared\n";
          }
        }
      }
      if (noisy && sim.time_s() >= noisy_until) {
        sim.set_link_faults(started_to_firmware, started_to_host);
        noisy = false;
      }
      const bool silent = sim.time_s() < silent_until;
      const ssize_t n = read(pty.master, buffer, sizeof buffer);
      if (n > 0 && !silent) sim.send(buffer, static_cast<std::size_t>(n));
      sim.run_until(sim.cycle() + kSlice);
      auto out = sim.take_received();
      if (silent) out.clear();  // lost on the line, as the host's bytes were
      for (std::size_t done = 0; done < out.size();) {
        const ssize_t w = write(pty.master, out.data() + done, out.size() - done);
        if (w <= 0) break;  // nobody reads: the bytes are lost, as on a real line
        done += static_cast<std::size_t>(w);
      }
      if (csv.is_open()) write_pulses(csv, sim);
      sim.clear_pulses();  // bounded memory however long it runs
      if (factor > 0.0) {
        const auto due =
            wall_start + std::chrono::duration<double>((sim.time_s() - sim_start_s) / factor);
        std::this_thread::sleep_until(due);
      }
    }
    if (!link.empty()) std::filesystem::remove(link);
    if (physics) {
      std::cerr << "braccio-mega-sim: " << physics->frames() << " twin frames, "
                << physics->refused_commands() << " pulsed poses refused, " << channel->sent()
                << " records sent, " << channel->dropped() << " dropped\n";
    }
  } catch (const std::exception& e) {
    std::cerr << "braccio-mega-sim: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
