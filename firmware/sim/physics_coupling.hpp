#pragma once
// PhysicsCoupling: the twin (braccio::sim::TwinWorld) behind the emulated Mega, driven by the
// firmware's own pulses and stepped in lock-step with the AVR's cycle clock.
//
// Once every servo pin has pulsed, the coupling locks its servo frames to the firmware's: the
// first frame starts at the first millisecond tick at least 2.7 ms after M1's pulse rose (the
// firmware's frame start; every pulse has ended by then, the widest, 2400 us, included), and
// every frame after it 20 ms (the scene's servo frame) of AVR cycles later.
// When the AVR reaches a frame's end, the twin steps that frame: its command is the six pulse
// widths last received before the frame began (widths -> servo degrees as the Servo library maps
// them, pulse_width.h, then the URDF's calibration in command_servo), and its servos' power is
// the share of the frame that pin 12 was high (soft start: 15 %; low: limp). So the physics never
// runs ahead of the AVR, 1 ms of physics per 16 000 cycles, and all timing is the firmware's.
//
// A width that is outside its servo's range by more than half a degree, or a pose the twin
// refuses (below the floor), leaves the twin on its previous command and is counted and kept in
// last_refusal(): the firmware's own limits should have stopped it, so it is a finding, not a
// crash. Runs on the thread that runs the MegaSim; the MegaSim must outlive it.

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "braccio/harness/records.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/sim/scene.hpp"
#include "braccio/sim/twin_world.hpp"
#include "mega_sim.hpp"

namespace braccio::mega_sim {

class PhysicsCoupling {
 public:
  using FrameCallback = std::function<void(const gateway::HarnessRecord&)>;

  /// Builds the twin (the arm at home, at rest, as the firmware boots) and hooks it into `sim`'s
  /// clock. Throws SimError if the scene's servo frame is not a whole number of milliseconds.
  PhysicsCoupling(MegaSim& sim, const model::ArmModel& model, const sim::Scene& scene);
  ~PhysicsCoupling();
  PhysicsCoupling(const PhysicsCoupling&) = delete;
  PhysicsCoupling& operator=(const PhysicsCoupling&) = delete;

  /// Called after every twin frame with what the twin measured (on the MegaSim's thread).
  void on_frame(FrameCallback callback) { on_frame_ = std::move(callback); }

  const sim::TwinWorld& twin() const { return *twin_; }
  /// The last frame's record (before the first frame: the twin at rest, unpowered).
  const gateway::HarnessRecord& last_record() const { return record_; }
  bool locked() const { return locked_; }
  std::uint64_t frames() const { return record_.frame; }
  std::uint64_t refused_commands() const { return refused_; }
  const std::string& last_refusal() const { return last_refusal_; }

  /// Faults on demand (the gateway's control records, HARNESS_CHANNEL.md): servo `index` (0..5)
  /// stalled where its joint is, an object's friction (0..1), both undone by clear_faults()
  /// (TwinWorld::stall_servo, set_object_friction, clear_faults). Call on the thread that runs
  /// the MegaSim, between two of its run_until calls and never from a frame callback: so a fault
  /// lands between two twin frames, never during one. The twin's reason for a person if it
  /// refuses (an index outside 0..5, an unknown object, a friction outside 0..1), else nothing.
  std::optional<std::string> stall_servo(int index);
  std::optional<std::string> set_object_friction(const std::string& object, double friction);
  void clear_faults();

  /// The servo degrees a pulse of `width_us` means (Servo library: 544..2400 us for 0..180).
  static double servo_deg_of_width(double width_us);

 private:
  void on_tick();
  void snapshot_command();
  void step_frame();

  MegaSim& sim_;
  const model::ArmModel& model_;
  std::unique_ptr<sim::TwinWorld> twin_;
  FrameCallback on_frame_;
  std::uint64_t frame_cycles_ = 0;
  bool locked_ = false;
  std::uint64_t first_tick_ = 0;
  std::uint64_t frame_start_ = 0;  // AVR cycle at which the frame being run began
  // Pin 12's high time at the last frame's step (a cycle just past its tick).
  std::uint64_t power_mark_cycle_ = 0;
  std::uint64_t power_high_at_mark_ = 0;
  bool have_command_ = false;
  model::ServoDegrees command_{};  // for the frame being run
  gateway::HarnessRecord record_;
  std::uint64_t refused_ = 0;
  std::string last_refusal_;
};

}  // namespace braccio::mega_sim
