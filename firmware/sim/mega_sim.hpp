#pragma once
// MegaSim: the firmware ELF running in simavr (Debian's libsimavr 1.6) on an ATmega2560 at
// 16 MHz, with its UART0 as two byte queues and its servo pins and pin 12 recorded in
// simulated time. braccio-mega-sim bridges the queues to a pseudo-terminal; the firmware's
// tests drive them directly.
//
// simavr 1.6's traps it works around (see shared/reference/mega-facts.md): MCU and clock set
// here (the ELF has no .mmcu section); a no-op sleep callback, so the AVR runs as fast as the
// host allows and pacing is ours; external interrupts not strictly level-triggered (pin 3 is
// INT5 and idles low); the UART's stdio and poll-sleep flags off; input bytes fed only while
// the UART says XON; and the four pins driven by timer compare outputs are recorded from the
// timers' compare-output signals (gated by the DDR bit), not from the port's pin signal,
// which simavr re-raises from PORTx on every write to the port.

#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

struct avr_t;
struct avr_irq_t;

namespace braccio::mega_sim {

class SimError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

constexpr std::uint64_t kCpuHz = 16'000'000;
inline double cycles_to_s(std::uint64_t cycles) {
  return static_cast<double>(cycles) / static_cast<double>(kCpuHz);
}

/// Faults injected on the link, per byte, in each direction.
struct LinkFaults {
  double corrupt_rate = 0.0;  // probability a byte has a random bit pattern xor'ed in
  double drop_rate = 0.0;     // probability a byte is lost
  double delay_s = 0.0;       // every byte reaches the other side this much later
};

/// One pulse: where it rose and how long it was high, in CPU cycles (62.5 ns).
struct Pulse {
  std::uint64_t rise_cycle = 0;
  std::uint64_t width_cycles = 0;
  double width_us() const { return static_cast<double>(width_cycles) / 16.0; }
};

/// The level changes of one pin.
struct PinTrace {
  std::vector<Pulse> pulses;
  std::vector<std::pair<std::uint64_t, bool>> edges;  // (cycle, level), kept if record_edges
  bool record_edges = false;
  bool high = false;
  std::uint64_t rise_cycle = 0;
  // Kept however often `pulses` is cleared: what a servo (or the physics) last received.
  std::optional<Pulse> last_pulse;
  std::uint64_t high_cycles = 0;  // total time high, up to the last falling edge
  void set(std::uint64_t cycle, bool level);
  /// Total time high up to `cycle` (>= the last edge).
  std::uint64_t high_cycles_until(std::uint64_t cycle) const {
    return high_cycles + (high ? cycle - rise_cycle : 0);
  }
};

class MegaSim {
 public:
  struct Options {
    std::filesystem::path elf;
    LinkFaults to_firmware;  // faults on bytes the host sends
    LinkFaults to_host;      // faults on bytes the firmware sends
    std::uint32_t seed = 1;
  };

  /// Loads the ELF and resets the AVR; throws SimError naming the file and what failed.
  explicit MegaSim(const Options& options);
  ~MegaSim();
  MegaSim(const MegaSim&) = delete;
  MegaSim& operator=(const MegaSim&) = delete;

  /// Runs the AVR until `cycle` (simulated), feeding queued input as the UART takes it.
  void run_until(std::uint64_t cycle);
  void run_for_s(double seconds) {
    run_until(cycle() + static_cast<std::uint64_t>(seconds * kCpuHz));
  }
  std::uint64_t cycle() const;
  double time_s() const { return cycles_to_s(cycle()); }

  /// Calls `hook` every `period_cycles` of simulated time from `first_cycle` on, between two
  /// instructions, from inside run_until (an empty hook removes it). The physics behind the
  /// emulator steps from here, so whoever runs the AVR runs the twin in lock-step with it.
  void set_periodic_hook(std::uint64_t first_cycle, std::uint64_t period_cycles,
                         std::function<void()> hook);

  /// The link's faults from now on (at start: the options'), for bytes not yet sent or received.
  void set_link_faults(const LinkFaults& to_firmware, const LinkFaults& to_host) {
    options_.to_firmware = to_firmware;
    options_.to_host = to_host;
  }
  const Options& options() const { return options_; }

  /// Queues bytes for UART0's receiver (through the to_firmware faults).
  void send(const std::uint8_t* bytes, std::size_t length);
  void send(const std::vector<std::uint8_t>& bytes) { send(bytes.data(), bytes.size()); }
  /// The bytes the firmware sent since the last call (through the to_host faults).
  std::vector<std::uint8_t> take_received();

  /// Servo channel 0..5 (M1..M6, on the URDF's pins) and pin 12.
  const PinTrace& servo(int channel) const { return servo_[static_cast<std::size_t>(channel)]; }
  const PinTrace& power() const { return power_; }
  void clear_pulses();

 private:
  struct Pending {
    std::uint64_t due_cycle;
    std::uint8_t byte;
  };
  static void on_uart_output(avr_irq_t* irq, std::uint32_t value, void* self);
  static void on_uart_xon(avr_irq_t* irq, std::uint32_t value, void* self);
  static void on_uart_xoff(avr_irq_t* irq, std::uint32_t value, void* self);
  void watch_compare_output(char timer, int comparator, char port, int bit, PinTrace* trace);
  void watch_pin(char port, int bit, PinTrace* trace);
  bool apply_faults(const LinkFaults& faults, std::uint8_t& byte);
  void feed_input();

  Options options_;
  avr_t* avr_ = nullptr;
  avr_irq_t* uart_input_ = nullptr;
  bool xon_ = true;
  std::deque<Pending> to_firmware_;
  std::deque<Pending> to_host_;
  std::vector<std::uint8_t> received_;
  std::mt19937 rng_;
  PinTrace servo_[6];
  PinTrace power_;
  struct Watch;
  std::vector<Watch*> watches_;
  std::function<void()> hook_;
  std::uint64_t hook_next_ = 0;
  std::uint64_t hook_period_ = 0;
};

}  // namespace braccio::mega_sim
