#pragma once
// The Mega's section of the gateway's config (backend.mega), parsed by parse_mega_config:
//
//   backend: {kind: mega, mega: {device: /dev/ttyACM0}}            a real board
//   backend: {kind: mega, mega: {emulator: {}}}                    the firmware in simavr
//   backend: {kind: mega, mega: {emulator: {scene: default}}}      ... with the twin behind it
//
// Exactly one of `device` and `emulator`. The emulator is a child process the backend starts
// (braccio-mega-sim with the firmware's ELF) and stops; the backend opens the pty it prints.
// It is a config choice rather than a device path so that one command runs the gateway on the
// emulator: a pty's path is only known once the emulator runs, and the backend can restart
// the emulator when its link is lost, as a real Mega resets when its port is opened again.
//
// Preflight (MegaBackend::dry_run, cell_twin.hpp): `preflight: true` (the default) runs every
// job first on a twin copy of the cell; `cell_scene:` is that cell, a scene file (relative to
// the config) or `default` (assets/scenes/default.yaml). Without it the cell is the emulator's
// scene when it has one, else the default scene's table alone (a board's cell is unknown: the
// job's object is put in for each run).
//
// The shadow twin (shadow_twin.hpp): `shadow: true` (the default) has a twin of the cell follow
// what the firmware plays when no physics is behind it (a board, or the emulator without a
// scene); telemetry then carries its objects and grasps as predicted. Its cell: cell_scene, or
// the default scene with its objects.

#include <filesystem>
#include <optional>
#include <string>

namespace braccio::gateway {

// Always paced to the wall clock: the link's timeouts and the firmware's watchdog are in
// wall time, as on a board.
struct MegaEmulatorConfig {
  std::filesystem::path program;  // default: the build's braccio-mega-sim
  std::filesystem::path elf;      // empty: braccio-mega-sim's own (this build's firmware)
  // Link faults the emulator injects, each way (its --corrupt and --drop): a fraction of the
  // bytes, 0..0.1. For tests of the link; a board's line has its own.
  double corrupt_rate = 0.0;
  double drop_rate = 0.0;
  // Every pulse the firmware makes on the six servo pins and pin 12, as the emulator's
  // --record CSV (time_s,pin,width_us); rewritten each time the emulator starts. Empty: none.
  std::filesystem::path record;
  // The twin's physics behind the firmware (braccio-mega-sim --scene): the pins' pulses drive
  // it, and its joints, objects and grasp reach the backend on the emulator's side channel.
  // Empty: no physics, the backend measures nothing (as on a board). In the config a path
  // (relative to the config file) or `default` (the repository's assets/scenes/default.yaml).
  std::filesystem::path scene;
};

struct MegaBackendConfig {
  std::string device;                          // the serial device, when no emulator
  std::optional<MegaEmulatorConfig> emulator;  // start braccio-mega-sim instead
  bool preflight = true;                       // dry-run every job on a twin copy of the cell
  std::filesystem::path cell_scene;            // empty: as the header says
  bool shadow = true;                          // a twin follows the played setpoints
};

}  // namespace braccio::gateway
