#include "calibrate.hpp"

#include <termios.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <vector>

namespace braccio {
namespace {

using namespace std::chrono_literals;

// What each joint's zero looks like on the arm, checked by eye or with a square: the URDF's
// zero pose (every joint at 0: straight up, the fingers closed).
constexpr std::array<const char*, 6> kReference = {
    "the shoulder's axle is square to the table's x axis: leaning forward, the arm would pass "
    "straight over the x axis (a line on the table through the base's centre)",
    "the upper arm stands vertical: a square standing on the table touches it along its length",
    "the forearm is in line with the upper arm",
    "the hand is in line with the forearm",
    "the fingers close along the table's y axis: their faces parallel to the x axis",
    "the fingers just touch: a 0 mm gap (a sheet of paper between them drags); a gripper that "
    "cannot close at servo 73 wants its horn re-seated",
};

// One step of the user's: a move of the servo by `delta_deg`, or accept, skip, quit.
struct Step {
  enum class Kind { kMove, kAccept, kSkip, kQuit } kind = Kind::kQuit;
  double delta_deg = 0.0;
};

// Steps from the terminal's keys (raw mode, restored on destruction) or, when stdin is not a
// terminal, from words.
class StepSource {
 public:
  StepSource() : terminal_(isatty(STDIN_FILENO) == 1) {
    if (!terminal_ || tcgetattr(STDIN_FILENO, &saved_) != 0) {
      terminal_ = false;
      return;
    }
    termios raw = saved_;
    // ISIG off: Ctrl-C reaches the CLI as a key (quit, the terminal restored), not as the
    // SIGINT the CLI's handler would take while a step is running.
    raw.c_lflag &= ~static_cast<tcflag_t>(ICANON | ECHO | ISIG);
    raw.c_cc[VMIN] = 1;
    raw.c_cc[VTIME] = 0;
    tcsetattr(STDIN_FILENO, TCSANOW, &raw);
  }
  ~StepSource() {
    if (terminal_) tcsetattr(STDIN_FILENO, TCSANOW, &saved_);
  }
  StepSource(const StepSource&) = delete;
  StepSource& operator=(const StepSource&) = delete;

  bool terminal() const { return terminal_; }

  /// The next step; quit at the end of the input. An unknown word or key is said and skipped.
  Step next() {
    for (;;) {
      const std::optional<Step> step = terminal_ ? from_key() : from_word();
      if (step) return *step;
    }
  }

 private:
  std::optional<Step> from_key() {
    char keys[8] = {};
    const ssize_t n = read(STDIN_FILENO, keys, sizeof keys);
    if (n <= 0) return Step{};
    const std::string k(keys, static_cast<std::size_t>(n));
    if (k == "\x1b[C" || k == "+" || k == "=") return Step{Step::Kind::kMove, 1.0};
    if (k == "\x1b[D" || k == "-") return Step{Step::Kind::kMove, -1.0};
    if (k == "\x1b[A" || k == "]") return Step{Step::Kind::kMove, 0.1};
    if (k == "\x1b[B" || k == "[") return Step{Step::Kind::kMove, -0.1};
    if (k == "\n" || k == "\r") return Step{Step::Kind::kAccept};
    if (k == "s") return Step{Step::Kind::kSkip};
    if (k == "q" || k == "\x03" || k == "\x04") return Step{Step::Kind::kQuit};
    return std::nullopt;  // another key: nothing
  }

  std::optional<Step> from_word() {
    std::string word;
    if (!(std::cin >> word)) return Step{};
    if (word == "ok") return Step{Step::Kind::kAccept};
    if (word == "skip") return Step{Step::Kind::kSkip};
    if (word == "quit") return Step{Step::Kind::kQuit};
    if (word.size() > 1 && (word[0] == '+' || word[0] == '-')) {
      char* end = nullptr;
      const double deg = std::strtod(word.c_str(), &end);
      if (end == word.c_str() + word.size() && std::isfinite(deg) && std::abs(deg) <= 20.0)
        return Step{Step::Kind::kMove, deg};
    }
    std::fprintf(stderr,
                 "calibrate: '%s' is not a step: +D or -D (degrees, at most 20), ok, "
                 "skip or quit\n",
                 word.c_str());
    return std::nullopt;
  }

  bool terminal_ = false;
  termios saved_{};
};

// Moves the arm to `servo_deg` and waits; the refusal or failure if it did not get there.
std::optional<std::string> move_to(Client& c, const std::array<double, 6>& servo_deg,
                                   double speed_fraction) {
  v1::JobSpec spec;
  for (double d : servo_deg) spec.mutable_joint_move()->add_servo_deg(d);
  spec.mutable_joint_move()->set_speed_fraction(speed_fraction);
  spec.set_label("calibrate");
  const v1::SubmitJobReply r = c.submit(spec);
  if (r.state() == v1::JOB_STATE_REJECTED) return r.error().message();
  const v1::Job j = c.wait_job(r.job_id(), 60s);
  if (j.state() != v1::JOB_STATE_SUCCEEDED) return j.error().message();
  return std::nullopt;
}

std::vector<int> channels_of(const std::string& list) {
  std::vector<int> out;
  std::stringstream in(list);
  for (std::string item; std::getline(in, item, ',');) {
    if (item.size() != 2 || item[0] != 'M' || item[1] < '1' || item[1] > '6')
      throw ClientError("--joints: '" + item + "' is not a servo: M1..M6, comma-separated");
    out.push_back(item[1] - '1');
  }
  return out;
}

std::string utc_now() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

}  // namespace

int calibrate(Client& c, const CalibrateOptions& options) {
  const std::vector<int> order = channels_of(options.joints);
  const v1::Welcome& w = c.welcome();
  const auto& joints = w.limits().joints();
  if (joints.size() != 6) throw ClientError("the gateway's Welcome lists no six servos");
  std::array<double, 6> before{}, after{}, servo{};
  for (int i = 0; i < 6; ++i) {
    before[i] = after[i] = joints[i].servo_offset_deg();
    servo[i] = joints[i].home_servo_deg();
  }
  StepSource steps;
  std::printf("calibrating %s\nto the home pose: every joint at 0 on the present calibration\n",
              w.backend_description().c_str());
  if (auto failed = move_to(c, servo, options.speed_fraction)) {
    std::fprintf(stderr, "braccio: calibrate: the home pose: %s\n", failed->c_str());
    return 1;
  }
  const char* help = steps.terminal()
                         ? "  keys: right/left or +/- 1 degree, up/down or ]/[ 0.1 degree, "
                           "Enter when right, s to skip, q to quit"
                         : "  words: +D/-D degrees, ok, skip, quit";
  for (const int i : order) {
    const v1::JointLimit& j = joints[i];
    std::printf("\n%s %s: move it until %s\n%s\n", j.channel().c_str(), j.name().c_str(),
                kReference[static_cast<std::size_t>(i)], help);
    for (bool done = false; !done;) {
      std::printf("  %s at servo %.2f deg (offset %+.2f)\n", j.channel().c_str(), servo[i],
                  servo[i] - j.urdf_zero_servo_deg());
      std::fflush(stdout);
      const Step step = steps.next();
      switch (step.kind) {
        case Step::Kind::kQuit:
          std::printf("quit: nothing written\n");
          return 1;
        case Step::Kind::kSkip:
          done = true;
          break;
        case Step::Kind::kAccept:
          after[i] = std::round((servo[i] - j.urdf_zero_servo_deg()) * 100.0) / 100.0;
          done = true;
          break;
        case Step::Kind::kMove: {
          std::array<double, 6> target = servo;
          target[i] = std::round((servo[i] + step.delta_deg) * 100.0) / 100.0;
          if (auto refused = move_to(c, target, options.speed_fraction)) {
            std::printf("  not moved: %s\n", refused->c_str());
          } else {
            servo = target;
          }
          break;
        }
      }
    }
  }

  std::printf("\n     offset over the URDF's zero_deg (degrees)\n     before    after   change\n");
  for (int i = 0; i < 6; ++i) {
    std::printf("  %s %+7.2f  %+7.2f  %+7.2f\n", joints[i].channel().c_str(), before[i], after[i],
                after[i] - before[i]);
  }
  std::ofstream out(options.output);
  out << "# braccio calibrate, " << utc_now() << ", on " << w.backend_description() << "\n"
      << "# where each servo stands at its joint's zero, over the URDF's zero_deg; the gateway\n"
      << "# takes it as arm: {calibration: " << options.output.filename().string()
      << "} at its next start\n"
      << "servo_offsets_deg: {";
  char value[32];
  for (int i = 0; i < 6; ++i) {
    std::snprintf(value, sizeof value, "%.2f", after[i]);
    out << (i ? ", " : "") << joints[i].channel() << ": " << value;
  }
  out << "}\n";
  out.close();
  if (!out) {
    std::fprintf(stderr, "braccio: calibrate: cannot write %s: %s\n",
                 options.output.string().c_str(), std::strerror(errno));
    return 1;
  }
  std::printf(
      "written to %s: set arm.calibration to it in the gateway's config and restart the "
      "gateway\n",
      options.output.string().c_str());
  return 0;
}

}  // namespace braccio
