#include "cli_csv.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <numbers>

#include "braccio/client/client.hpp"
#include "cli_input.hpp"

namespace braccio {

v1::JobSpec trajectory_from_csv(const std::string& path, double speed, double max_speed_mm_s,
                                v1::Interpolation interpolation) {
  std::ifstream in(path);
  if (!in) throw ClientError("cannot open " + path + ": " + std::strerror(errno));
  v1::JobSpec spec;
  v1::Trajectory* t = spec.mutable_trajectory();
  t->set_interpolation(interpolation);
  t->set_speed_fraction(speed);
  t->set_max_speed_mm_s(max_speed_mm_s);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty() || line[0] == '#') continue;
    std::vector<double> v;
    try {
      v = cli::parse_numbers(line, path + ":" + std::to_string(number));
    } catch (const cli::UsageError& e) {
      // A header: the first line, whose first cell is not a number ("time_s,M1,..."); a first
      // line of numbers with a typo is an error like any other.
      const std::string first_cell = line.substr(0, line.find(','));
      const bool header =
          number == 1 && std::none_of(first_cell.begin(), first_cell.end(), [](char ch) {
            return std::isdigit(static_cast<unsigned char>(ch));
          });
      if (header) continue;
      throw ClientError(std::string(e.what()) + " (the line: " + line + ")");
    }
    if (v.size() == 3) {
      *t->add_waypoints() = [&] {
        v1::PointMm p;
        p.set_x_mm(v[0]);
        p.set_y_mm(v[1]);
        p.set_z_mm(v[2]);
        return p;
      }();
    } else if (v.size() == 7) {
      auto* w = t->add_joint_waypoints();
      w->set_time_s(v[0]);
      for (int i = 1; i < 7; ++i) w->add_servo_deg(v[static_cast<std::size_t>(i)]);
    } else {
      throw ClientError(path + ":" + std::to_string(number) +
                        ": expected x_mm,y_mm,z_mm (Cartesian) or time_s,M1..M6 (joint), got " +
                        std::to_string(v.size()) + " columns");
    }
  }
  return spec;
}

// A recording as `braccio trajectory` reads it: time_s,M1..M6, the times on the servo frame
// grid. Each pose is one frame's, but a backend may stamp it when it hears of it: a Mega's
// status arrives some milliseconds after its frame, by a varying amount, which would show as
// accelerations the arm never made. So each time goes to the nearest frame of the grid whose
// phase fits them all best (their circular mean modulo the frame), counted from the first; a
// pose whose frame is already taken, or a time that does not increase, is left out.
std::size_t write_trajectory_csv(std::ostream& out,
                                 std::vector<std::pair<double, std::vector<double>>> poses,
                                 double frame_s) {
  out << "time_s,M1,M2,M3,M4,M5,M6\n";
  out.precision(10);
  double phase = 0.0;
  if (frame_s > 0.0 && !poses.empty()) {
    double sin_sum = 0.0, cos_sum = 0.0;
    for (const auto& p : poses) {
      const double angle = 2.0 * std::numbers::pi * std::fmod(p.first, frame_s) / frame_s;
      sin_sum += std::sin(angle);
      cos_sum += std::cos(angle);
    }
    phase = std::atan2(sin_sum, cos_sum) / (2.0 * std::numbers::pi) * frame_s;
  }
  // From the first pose's frame on (a trajectory's times are relative to its first).
  std::size_t rows = 0;
  double first_s = 0.0, last_s = 0.0;
  for (const auto& [time_s, servo] : poses) {
    const double t =
        frame_s > 0.0 ? phase + frame_s * std::round((time_s - phase) / frame_s) : time_s;
    if (rows == 0) first_s = t;
    if (rows > 0 && t <= last_s + 1e-9) continue;
    last_s = t;
    out << t - first_s;
    for (double d : servo) out << "," << d;
    out << "\n";
    ++rows;
  }
  return rows;
}

}  // namespace braccio
