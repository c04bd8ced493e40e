#pragma once
// braccio calibrate: finds where this arm's servos stand at each joint's zero, by eye, and
// writes them as a calibration file for the gateway's arm.calibration.
//
// The arm goes to its home pose (every joint at 0 on the gateway's present calibration), then,
// joint by joint, the user moves that one servo until the arm matches the joint's reference
// (said on screen: the upper arm vertical, the forearm in line with it, ...) and accepts. The
// servo's angle there, less the URDF's zero_deg, is the joint's offset. At the end the offsets
// before and after are shown and written as YAML ({servo_offsets_deg: {M1..M6}}); the gateway
// takes them at its next start (the Mega's firmware at connect).
//
// Steps come from the terminal's keys (arrows, +/-, [ ], Enter, s, q: a help line says which)
// or, when stdin is not a terminal, as words: +D or -D (degrees, e.g. +1, -0.1), ok, skip,
// quit. Exit status: 0 written, 1 an error or quit, 3 no gateway.

#include <filesystem>
#include <string>

#include "braccio/client/client.hpp"

namespace braccio {

struct CalibrateOptions {
  std::filesystem::path output = "calibration.yaml";
  std::string joints = "M1,M2,M3,M4,M5,M6";  // the ones to calibrate, in this order
  double speed_fraction = 0.2;               // of the rated speed, for each step
};

int calibrate(Client& c, const CalibrateOptions& options);

}  // namespace braccio
