#pragma once
// MemoryBudget: the bytes the gateway holds for all its clients together, bounded by
// limits.max_total_pending_bytes. Each peer bounds its own (max_pending_bytes, max_frame_bytes);
// their sum, up to max_connections times that, was bounded by nothing but the machine.
//
// What counts, per peer (its Account): its output not yet written (responses and job events;
// the telemetry slot is one shared, conflated beat and is left out) and its input half read (a
// wire frame's or a WebSocket message's buffer). When an account grows the total past the bound,
// the accounts holding the most are shed, the largest first, until what is left fits: each is
// told SLOW_CONSUMER naming the bound and what it held, its pending output dropped (the peer's
// own slow-consumer road, then its close). A client that reads keeps its output near zero, so
// it is never the largest while others hoard.
//
// Shared (shared_ptr) by the peers' accounts, which may outlive the Server in the io context's
// handlers. Not thread-safe: the io thread's alone.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <unordered_set>

#include "braccio/api.hpp"

namespace braccio::gateway {

class MemoryBudget : public std::enable_shared_from_this<MemoryBudget> {
 public:
  /// One peer's share. `shed` is called at most once, on the io thread, from within a
  /// set_output or set_input of any account (this one too): it must drop the peer's pending
  /// output and say goodbye with the reason, and may not destroy the account.
  class Account {
   public:
    ~Account();
    Account(const Account&) = delete;
    Account& operator=(const Account&) = delete;
    void set_output(std::size_t bytes) { change(output_, bytes); }
    void set_input(std::size_t bytes) { change(input_, bytes); }
    std::size_t held() const { return output_ + input_; }
    bool shed() const { return shed_; }

   private:
    friend class MemoryBudget;
    Account(std::shared_ptr<MemoryBudget> budget, std::function<void(const v1::Error&)> shed)
        : budget_(std::move(budget)), on_shed_(std::move(shed)) {}
    void change(std::size_t& field, std::size_t bytes);

    std::shared_ptr<MemoryBudget> budget_;
    std::function<void(const v1::Error&)> on_shed_;
    std::size_t output_ = 0;
    std::size_t input_ = 0;
    bool shed_ = false;
  };

  static std::shared_ptr<MemoryBudget> make(std::uint64_t max_total_bytes) {
    return std::shared_ptr<MemoryBudget>(new MemoryBudget(max_total_bytes));
  }

  std::unique_ptr<Account> open(std::function<void(const v1::Error&)> shed);

  std::uint64_t total() const { return total_; }
  std::uint64_t max_total() const { return max_total_; }
  std::uint64_t peers_shed() const { return peers_shed_; }

 private:
  explicit MemoryBudget(std::uint64_t max_total_bytes) : max_total_(max_total_bytes) {}
  // What is held beyond the shed peers' (theirs goes with them: output now, input at close).
  std::uint64_t kept() const { return total_ - shed_held_; }
  void grew();

  std::uint64_t max_total_;
  std::uint64_t total_ = 0;
  std::uint64_t shed_held_ = 0;  // held by accounts already shed
  std::uint64_t peers_shed_ = 0;
  bool shedding_ = false;
  std::unordered_set<Account*> accounts_;
};

}  // namespace braccio::gateway
