#pragma once
// The braccio CLI's CSV formats: a trajectory file as `braccio trajectory` reads it (lines
// x_mm,y_mm,z_mm for Cartesian waypoints or time_s,M1..M6 for joint ones, a header line
// allowed), and a recording as `braccio record --trajectory` writes it.

#include <cstddef>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include "braccio/api.hpp"

namespace braccio {

/// The trajectory job in `path`; throws ClientError naming the file, the line and the cell.
v1::JobSpec trajectory_from_csv(const std::string& path, double speed, double max_speed_mm_s,
                                v1::Interpolation interpolation);

// A recording as `braccio trajectory` reads it: time_s,M1..M6, the times on the servo frame
// grid. Each pose is one frame's, but a backend may stamp it when it hears of it: a Mega's
// status arrives some milliseconds after its frame, by a varying amount, which would show as
// accelerations the arm never made. So each time goes to the nearest frame of the grid whose
// phase fits them all best (their circular mean modulo the frame), counted from the first; a
// pose whose frame is already taken, or a time that does not increase, is left out.
std::size_t write_trajectory_csv(std::ostream& out,
                                 std::vector<std::pair<double, std::vector<double>>> poses,
                                 double frame_s);

}  // namespace braccio
