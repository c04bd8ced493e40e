#include "mega_sim.hpp"

#include <avr_extint.h>
#include <avr_ioport.h>
#include <avr_timer.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>

#include <cstdlib>
#include <cstring>

#include "braccio_arm_constants.h"

namespace braccio::mega_sim {
namespace {

// The Mega's pins the Braccio shield uses (ArduinoCore-avr variants/mega/pins_arduino.h):
// port, bit, and the timer compare output that drives the pin (timer 0: none, software).
struct MegaPin {
  int pin;
  char port;
  int bit;
  char timer;
  int comparator;
};
constexpr MegaPin kMegaPins[] = {
    {11, 'B', 5, '1', 0}, {10, 'B', 4, 0, 0},  {9, 'H', 6, 0, 0},
    {6, 'H', 3, '4', 0},  {5, 'E', 3, '3', 0}, {3, 'E', 5, '3', 2},
};
constexpr MegaPin kPowerPin = {12, 'B', 6, 0, 0};

const MegaPin& mega_pin(int pin) {
  for (const MegaPin& p : kMegaPins) {
    if (p.pin == pin) return p;
  }
  throw SimError("the URDF puts a servo on pin " + std::to_string(pin) +
                 "; the harness knows pins 11, 10, 9, 6, 5, 3");
}

void no_sleep(avr_t*, avr_cycle_count_t) {}  // run as fast as the host allows

}  // namespace

struct MegaSim::Watch {
  MegaSim* sim;
  PinTrace* trace;
  char port;
  int bit;
  bool gated_by_ddr;
};

void PinTrace::set(std::uint64_t cycle, bool level) {
  if (level == high) return;
  high = level;
  if (record_edges) edges.emplace_back(cycle, level);
  if (level) {
    rise_cycle = cycle;
  } else {
    high_cycles += cycle - rise_cycle;
    if (rise_cycle != 0) {
      pulses.push_back({rise_cycle, cycle - rise_cycle});
      last_pulse = pulses.back();
    }
  }
}

MegaSim::MegaSim(const Options& options) : options_(options), rng_(options.seed) {
  elf_firmware_t firmware;
  std::memset(&firmware, 0, sizeof firmware);
  if (elf_read_firmware(options.elf.c_str(), &firmware) != 0) {
    throw SimError("cannot read the firmware ELF " + options.elf.string());
  }
  std::strcpy(firmware.mmcu, "atmega2560");
  firmware.frequency = kCpuHz;
  avr_ = avr_make_mcu_by_name(firmware.mmcu);
  if (!avr_) throw SimError("this simavr has no atmega2560 core");
  avr_init(avr_);
  avr_load_firmware(avr_, &firmware);
  std::free(firmware.flash);  // avr_load_firmware copied it
  std::free(firmware.eeprom);
  avr_->sleep = no_sleep;
  for (std::uint8_t i = 0; i < 8; ++i) avr_extint_set_strict_lvl_trig(avr_, i, 0);

  std::uint32_t flags = 0;
  avr_ioctl(avr_, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
  flags &= ~static_cast<std::uint32_t>(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
  avr_ioctl(avr_, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  uart_input_ = avr_io_getirq(avr_, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
  avr_irq_register_notify(avr_io_getirq(avr_, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                          on_uart_output, this);
  avr_irq_register_notify(avr_io_getirq(avr_, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                          on_uart_xon, this);
  avr_irq_register_notify(avr_io_getirq(avr_, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                          on_uart_xoff, this);

  const int pins[] = BRACCIO_SERVO_PINS;
  for (int channel = 0; channel < 6; ++channel) {
    const MegaPin& p = mega_pin(pins[channel]);
    if (p.timer != 0) {
      watch_compare_output(p.timer, p.comparator, p.port, p.bit, &servo_[channel]);
    } else {
      watch_pin(p.port, p.bit, &servo_[channel]);
    }
  }
  power_.record_edges = true;
  watch_pin(kPowerPin.port, kPowerPin.bit, &power_);
}

MegaSim::~MegaSim() {
  avr_terminate(avr_);  // frees the IO modules, flash and data
  std::free(avr_);      // the core itself: avr_make_mcu_by_name malloc'ed it
  for (Watch* w : watches_) delete w;
}

std::uint64_t MegaSim::cycle() const { return avr_->cycle; }

void MegaSim::watch_compare_output(char timer, int comparator, char port, int bit,
                                   PinTrace* trace) {
  auto* w = new Watch{this, trace, port, bit, true};
  watches_.push_back(w);
  avr_irq_register_notify(
      avr_io_getirq(avr_, AVR_IOCTL_TIMER_GETIRQ(timer), TIMER_IRQ_OUT_COMP + comparator),
      [](avr_irq_t*, std::uint32_t value, void* param) {
        auto* watch = static_cast<Watch*>(param);
        avr_ioport_state_t state;
        std::memset(&state, 0, sizeof state);
        avr_ioctl(watch->sim->avr_, AVR_IOCTL_IOPORT_GETSTATE(watch->port), &state);
        const bool output = (state.ddr >> watch->bit) & 1;  // OC reaches the pin only then
        watch->trace->set(watch->sim->avr_->cycle, output && (value & 1));
      },
      w);
}

void MegaSim::watch_pin(char port, int bit, PinTrace* trace) {
  auto* w = new Watch{this, trace, port, bit, false};
  watches_.push_back(w);
  avr_irq_register_notify(
      avr_io_getirq(avr_, AVR_IOCTL_IOPORT_GETIRQ(port), IOPORT_IRQ_PIN0 + bit),
      [](avr_irq_t*, std::uint32_t value, void* param) {
        auto* watch = static_cast<Watch*>(param);
        watch->trace->set(watch->sim->avr_->cycle, value & 1);
      },
      w);
}

void MegaSim::on_uart_output(avr_irq_t*, std::uint32_t value, void* self) {
  auto* sim = static_cast<MegaSim*>(self);
  std::uint8_t byte = static_cast<std::uint8_t>(value);
  if (!sim->apply_faults(sim->options_.to_host, byte)) return;
  const auto delay = static_cast<std::uint64_t>(sim->options_.to_host.delay_s * kCpuHz);
  sim->to_host_.push_back({sim->avr_->cycle + delay, byte});
}
void MegaSim::on_uart_xon(avr_irq_t*, std::uint32_t, void* self) {
  static_cast<MegaSim*>(self)->xon_ = true;
}
void MegaSim::on_uart_xoff(avr_irq_t*, std::uint32_t, void* self) {
  static_cast<MegaSim*>(self)->xon_ = false;
}

bool MegaSim::apply_faults(const LinkFaults& faults, std::uint8_t& byte) {
  std::uniform_real_distribution<double> chance(0.0, 1.0);
  if (faults.drop_rate > 0.0 && chance(rng_) < faults.drop_rate) return false;
  if (faults.corrupt_rate > 0.0 && chance(rng_) < faults.corrupt_rate) {
    byte = static_cast<std::uint8_t>(byte ^ (1 + rng_() % 255));
  }
  return true;
}

void MegaSim::send(const std::uint8_t* bytes, std::size_t length) {
  const auto delay = static_cast<std::uint64_t>(options_.to_firmware.delay_s * kCpuHz);
  for (std::size_t i = 0; i < length; ++i) {
    std::uint8_t byte = bytes[i];
    if (!apply_faults(options_.to_firmware, byte)) continue;
    to_firmware_.push_back({cycle() + delay, byte});
  }
}

std::vector<std::uint8_t> MegaSim::take_received() {
  while (!to_host_.empty() && to_host_.front().due_cycle <= cycle()) {
    received_.push_back(to_host_.front().byte);
    to_host_.pop_front();
  }
  std::vector<std::uint8_t> out;
  out.swap(received_);
  return out;
}

void MegaSim::feed_input() {
  // One byte at a time while the UART's input FIFO has room.
  if (xon_ && !to_firmware_.empty() && to_firmware_.front().due_cycle <= cycle()) {
    avr_raise_irq(uart_input_, to_firmware_.front().byte);
    to_firmware_.pop_front();
  }
}

void MegaSim::set_periodic_hook(std::uint64_t first_cycle, std::uint64_t period_cycles,
                                std::function<void()> hook) {
  if (hook && period_cycles == 0) throw SimError("a periodic hook needs a period");
  hook_ = std::move(hook);
  hook_next_ = first_cycle;
  hook_period_ = period_cycles;
}

void MegaSim::run_until(std::uint64_t target) {
  while (avr_->cycle < target) {
    if (hook_ && avr_->cycle >= hook_next_) {
      hook_next_ += hook_period_;
      hook_();
    }
    feed_input();
    const int state = avr_run(avr_);
    if (state == cpu_Done || state == cpu_Crashed) {
      throw SimError("the AVR stopped (" + std::string(state == cpu_Crashed ? "crashed" : "done") +
                     ") at " + std::to_string(time_s()) + " s");
    }
  }
}

void MegaSim::clear_pulses() {
  for (PinTrace& t : servo_) t.pulses.clear();
  power_.pulses.clear();
  power_.edges.clear();
}

}  // namespace braccio::mega_sim
