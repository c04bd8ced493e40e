#include "physics_coupling.hpp"

#include <cmath>
#include <cstdio>
#include <iostream>

#include "braccio/model/servo_calibration.hpp"
#include "braccio_fw/pulse_width.h"

namespace braccio::mega_sim {
namespace {

constexpr std::uint64_t kTickCycles = kCpuHz / 1000;  // the coupling looks every millisecond
constexpr std::uint64_t kAfterPulsesCycles = (fw::kPulseMaxUs + 300) * (kCpuHz / 1000000);
// A width this far outside its servo's range is not rounding: the twin refuses it.
constexpr double kRangeSlackDeg = 0.5;

}  // namespace

double PhysicsCoupling::servo_deg_of_width(double width_us) {
  return (width_us - fw::kPulseMinUs) * 180.0 / (fw::kPulseMaxUs - fw::kPulseMinUs);
}

PhysicsCoupling::PhysicsCoupling(MegaSim& sim, const model::ArmModel& model,
                                 const sim::Scene& scene)
    : sim_(sim), model_(model) {
  const double frame_ms = scene.physics.servo_frame_s * 1000.0;
  if (std::abs(frame_ms - std::round(frame_ms)) > 1e-9 || frame_ms < 1.0) {
    throw SimError(scene.source + ": the servo frame " + std::to_string(frame_ms) +
                   " ms must be a whole number of milliseconds to lock to the AVR's clock");
  }
  frame_cycles_ = static_cast<std::uint64_t>(std::lround(frame_ms)) * kTickCycles;
  twin_ = std::make_unique<sim::TwinWorld>(model, scene);  // home, as the firmware boots
  twin_->set_servo_power(0.0);  // pin 12 is low until the firmware's soft start drives it
  record_.servo_power = 0.0;
  first_tick_ = sim_.cycle() + kTickCycles;
  sim_.set_periodic_hook(first_tick_, kTickCycles, [this] { on_tick(); });
}

PhysicsCoupling::~PhysicsCoupling() { sim_.set_periodic_hook(0, 0, {}); }

std::optional<std::string> PhysicsCoupling::stall_servo(int index) {
  if (auto r = twin_->stall_servo(index); !r) return r.error().message;
  return std::nullopt;
}

std::optional<std::string> PhysicsCoupling::set_object_friction(const std::string& object,
                                                                double friction) {
  if (auto r = twin_->set_object_friction(object, friction); !r) return r.error().message;
  return std::nullopt;
}

void PhysicsCoupling::clear_faults() { twin_->clear_faults(); }

void PhysicsCoupling::on_tick() {
  // Frames are counted in the hook's own ticks: the cycle it is called at runs a few cycles past
  // its tick (an instruction's end), and by a varying amount.
  const std::uint64_t now = sim_.cycle();
  const std::uint64_t tick = first_tick_ + (now - first_tick_) / kTickCycles * kTickCycles;
  if (!locked_) {
    for (int c = 0; c < 6; ++c) {
      if (!sim_.servo(c).last_pulse) return;  // the firmware has not pulsed every pin yet
    }
    // Frames begin where every pulse has ended, however wide: M1's rises at the firmware's frame
    // start, the software pins' 100 us later, and none is longer than 2400 us.
    const std::uint64_t frame_rise = sim_.servo(0).last_pulse->rise_cycle;
    if (tick < frame_rise + kAfterPulsesCycles) return;
    locked_ = true;
    frame_start_ = tick;
    power_mark_cycle_ = now;
    power_high_at_mark_ = sim_.power().high_cycles_until(now);
    snapshot_command();
    return;
  }
  if (tick >= frame_start_ + frame_cycles_) step_frame();
}

void PhysicsCoupling::snapshot_command() {
  model::ServoDegrees command{};
  for (int c = 0; c < 6; ++c) {
    const auto& pulse = sim_.servo(c).last_pulse;
    const double deg = servo_deg_of_width(pulse->width_us());
    const model::ServoRange range = model::servo_range(model_, c);
    if (deg < range.low_deg - kRangeSlackDeg || deg > range.high_deg + kRangeSlackDeg) {
      ++refused_;
      char text[200];
      std::snprintf(text, sizeof text,
                    "M%d pulsed %.2f us = %.2f deg, outside its range %.1f..%.1f deg: the twin "
                    "keeps its previous command",
                    c + 1, pulse->width_us(), deg, range.low_deg, range.high_deg);
      if (last_refusal_ != text) std::cerr << "braccio-mega-sim: " << text << "\n";
      last_refusal_ = text;
      return;
    }
    // Rounding to the 0.5 us tick may land a range end's pulse a hair outside it.
    command[c] = std::clamp(deg, range.low_deg, range.high_deg);
  }
  command_ = command;
  have_command_ = true;
}

void PhysicsCoupling::step_frame() {
  const std::uint64_t end = frame_start_ + frame_cycles_;
  const std::uint64_t now = sim_.cycle();
  const std::uint64_t power_high = sim_.power().high_cycles_until(now);
  const double power = std::clamp(static_cast<double>(power_high - power_high_at_mark_) /
                                      static_cast<double>(now - power_mark_cycle_),
                                  0.0, 1.0);
  twin_->set_servo_power(power);
  if (have_command_) {
    auto accepted = twin_->command_servo(command_);
    if (!accepted) {
      ++refused_;
      const std::string text = std::string("the twin refused the pulsed pose (") +
                               sim::to_string(accepted.error().reason) +
                               "): " + accepted.error().message;
      if (last_refusal_ != text) std::cerr << "braccio-mega-sim: " << text << "\n";
      last_refusal_ = text;
    }
  }
  const sim::TwinState& state = twin_->advance_frame();

  record_.avr_cycle = end;
  record_.frame = static_cast<std::uint32_t>(state.frame);
  record_.servo_power = power;
  record_.pulsed = have_command_;
  record_.pulsed_deg = command_;
  record_.measured = state.measured;
  record_.gripper_opening_m = state.gripper_opening_m;
  record_.X_WG = state.X_WG;
  record_.twin_ok = state.health.ok;
  record_.twin_fault = state.health.fault;
  record_.objects.clear();
  for (const sim::ObjectState& o : state.objects)
    record_.objects.push_back({o.name, o.X_WO, o.grasp});

  frame_start_ = end;
  power_mark_cycle_ = now;
  power_high_at_mark_ = power_high;
  snapshot_command();
  if (on_frame_) on_frame_(record_);
}

}  // namespace braccio::mega_sim
