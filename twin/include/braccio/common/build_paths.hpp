#pragma once
// Where this build keeps the files and programs that code finds without being told: the arm's
// URDF, the twin's scene, the shipped gateway configs, the dashboard's files, the executables
// and the firmware. They are compiled into one generated source (cmake/BraccioBuildPaths.cmake),
// not passed as -D flags to every file, so that a checkout at another path recompiles only that
// file (ccache hits the rest).
#include <filesystem>

namespace braccio::build_paths {

const std::filesystem::path& source_dir();  // the top of the source tree
const std::filesystem::path& assets();      // assets/
const std::filesystem::path& urdf();        // assets/braccio.urdf
const std::filesystem::path& scene();       // assets/scenes/default.yaml
const std::filesystem::path& config_dir();  // assets/config (twin.yaml, mega-sim.yaml, ...)
const std::filesystem::path& web_root();    // web/ (the dashboard)

// The build's programs. An empty path where this build has none (braccio-mega-sim and the
// firmware need gcc-avr and simavr).
const std::filesystem::path& gateway();       // braccio-gateway
const std::filesystem::path& cli();           // braccio
const std::filesystem::path& mega_sim();      // braccio-mega-sim
const std::filesystem::path& firmware_elf();  // the Mega's firmware
// A test build of the firmware whose shoulder (M1) stops at 120 degrees, for a refusal.
const std::filesystem::path& firmware_elf_m1_120();

}  // namespace braccio::build_paths
