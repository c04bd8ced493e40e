#pragma once
// The host's end of the link for the tests under simavr: HostLink (the gateway's own link
// code) driven on simulated time, so the tests wait on the firmware's clock, not the wall's.

#include <cstdint>
#include <vector>

#include "braccio_fw/commands.h"
#include "braccio_fw/host_link.h"
#include "mega_sim.hpp"

namespace braccio::fw::testing {

class SimHost {
 public:
  explicit SimHost(mega_sim::MegaSim& sim) : sim_(sim) {}

  /// Sends one block of messages (each {id, args...}) within the window, running the AVR
  /// while the window is full.
  void send(const std::vector<std::vector<int32_t>>& messages) {
    const double give_up = sim_.time_s() + 2.0;
    while (!link_.can_send(payload_bytes(messages))) {
      if (sim_.time_s() > give_up) {
        throw mega_sim::SimError("the firmware acknowledged nothing for 2 s");
      }
      step(0.001);
    }
    sim_.send(link_.send(messages, sim_.time_s()));
  }

  /// Runs the AVR for `seconds`, reading replies and retransmitting as needed.
  void step(double seconds) {
    const uint64_t end = sim_.cycle() + static_cast<uint64_t>(seconds * mega_sim::kCpuHz);
    while (sim_.cycle() < end) {
      sim_.run_until(std::min(end, sim_.cycle() + 1600));  // 100 us slices
      const auto bytes = sim_.take_received();
      link_.receive(bytes.data(), bytes.size(), sim_.time_s(), &inbox_);
      sim_.send(link_.poll(sim_.time_s()));
    }
  }

  /// Runs until a message with `id` arrives (or `timeout_s` of simulated time passes).
  bool wait_for(uint8_t id, double timeout_s, Message* out = nullptr) {
    const double end = sim_.time_s() + timeout_s;
    while (sim_.time_s() < end) {
      for (size_t i = 0; i < inbox_.size(); ++i) {
        if (inbox_[i].id == id) {
          if (out) *out = inbox_[i];
          inbox_.erase(inbox_.begin() + static_cast<long>(i));
          return true;
        }
      }
      step(0.0005);
    }
    return false;
  }

  bool idle() const { return link_.unacked() == 0; }
  std::vector<Message>& inbox() { return inbox_; }
  const HostLink::Health& health() const { return link_.health(); }

 private:
  static size_t payload_bytes(const std::vector<std::vector<int32_t>>& messages) {
    size_t n = 0;
    for (const auto& m : messages) {
      for (int32_t v : m) {
        uint8_t bytes[kVlqMaxBytes];
        n += vlq_encode(v, bytes);
      }
    }
    return n;
  }

  mega_sim::MegaSim& sim_;
  HostLink link_;
  std::vector<Message> inbox_;
};

}  // namespace braccio::fw::testing
