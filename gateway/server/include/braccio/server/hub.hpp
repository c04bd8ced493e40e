#pragma once
// Hub: every connected peer, the telemetry rate groups and the job-event broadcast.
//
// Telemetry runs on one tick (timer) per subscribed rate, not one per peer: each beat asks the
// frame source for one wire frame (Telemetry.seq counts that rate's beats, so a client that
// keeps up sees consecutive numbers) and hands the same bytes to every peer at that rate. Job
// events go to every welcomed peer that is subscribed, and to the job's owner. Lives on the io
// thread.

// <utility> first, in its own block so that clang-format keeps it there: Asio 1.74's
// awaitable.hpp uses std::exchange without including it.
#include <utility>

#include <atomic>
#include <boost/asio.hpp>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <vector>

#include "braccio/server/peer.hpp"

namespace braccio::gateway {

class Hub {
 public:
  /// The telemetry wire frame of beat `seq` of a rate.
  using FrameSource = std::function<WireFrame(std::uint64_t seq)>;

  Hub(boost::asio::io_context& io, FrameSource telemetry);
  ~Hub();

  void add(std::shared_ptr<Peer> peer);
  /// Forgets the peer (it leaves its rate group at the group's next beat).
  void remove(std::uint64_t peer_id);
  /// Any thread may ask (a test's, a monitor's); the rest of the hub is the io thread's.
  std::size_t peer_count() const { return peer_count_.load(std::memory_order_relaxed); }
  std::vector<std::shared_ptr<Peer>> peers() const;
  /// The peer, or null if it has gone.
  std::shared_ptr<Peer> find(std::uint64_t peer_id) const;

  /// Joins the tick for `rate_hz` (creating it if needed); the same rate again changes nothing.
  void subscribe(std::uint64_t peer_id, std::uint32_t rate_hz);
  void unsubscribe(std::uint64_t peer_id);
  bool subscribed(std::uint64_t peer_id) const;
  /// The rates with a running tick (for tests and diagnostics).
  std::vector<std::uint32_t> active_rates() const;

  /// A job event to every subscribed peer and to `owner_peer`.
  void broadcast_job(const v1::Job& job, std::uint64_t owner_peer);

  /// Ends every tick at its next beat (shutdown).
  void stop();

 private:
  struct Member {
    std::shared_ptr<Peer> peer;
    std::uint32_t rate_hz = 0;     // 0: not subscribed
    std::uint64_t generation = 0;  // counts subscription changes
  };
  struct RateGroup;
  boost::asio::awaitable<void> rate_loop(RateGroup* group);

  boost::asio::io_context& io_;
  FrameSource telemetry_;
  std::map<std::uint64_t, Member> peers_;
  std::atomic<std::size_t> peer_count_{0};  // peers_.size(), for other threads
  std::map<std::uint32_t, std::unique_ptr<RateGroup>> rate_groups_;
  std::uint64_t event_seq_ = 0;
  bool stopped_ = false;
};

}  // namespace braccio::gateway
