#include "braccio/server/hub.hpp"

#include <chrono>

#include "braccio/api/wire_frame.hpp"

namespace braccio::gateway {

namespace asio = boost::asio;

WireFrame wire_frame_of(const v1::ServerMessage& m) {
  return std::make_shared<const std::string>(encode_wire_frame(m));
}

struct Hub::RateGroup {
  RateGroup(asio::io_context& io, std::uint32_t r) : rate_hz(r), timer(io) {}
  std::uint32_t rate_hz;
  asio::steady_timer timer;
  std::uint64_t seq = 0;
  struct Entry {
    std::weak_ptr<Peer> peer;
    std::uint64_t peer_id;
    std::uint64_t generation;  // the subscription it joined with; stale once it changes
  };
  std::vector<Entry> entries;
};

Hub::Hub(asio::io_context& io, FrameSource telemetry) : io_(io), telemetry_(std::move(telemetry)) {}

Hub::~Hub() = default;

void Hub::add(std::shared_ptr<Peer> peer) {
  const std::uint64_t id = peer->id();
  peers_[id] = Member{std::move(peer), 0, 0};
  peer_count_.store(peers_.size(), std::memory_order_relaxed);
}

void Hub::remove(std::uint64_t peer_id) {
  peers_.erase(peer_id);
  peer_count_.store(peers_.size(), std::memory_order_relaxed);
}

std::shared_ptr<Peer> Hub::find(std::uint64_t peer_id) const {
  auto it = peers_.find(peer_id);
  return it == peers_.end() ? nullptr : it->second.peer;
}

std::vector<std::shared_ptr<Peer>> Hub::peers() const {
  std::vector<std::shared_ptr<Peer>> out;
  out.reserve(peers_.size());
  for (const auto& [id, m] : peers_) out.push_back(m.peer);
  return out;
}

void Hub::subscribe(std::uint64_t peer_id, std::uint32_t rate_hz) {
  auto it = peers_.find(peer_id);
  if (it == peers_.end() || it->second.rate_hz == rate_hz) return;
  Member& m = it->second;
  m.rate_hz = rate_hz;
  ++m.generation;
  auto g = rate_groups_.find(rate_hz);
  const bool fresh = g == rate_groups_.end();
  if (fresh) g = rate_groups_.emplace(rate_hz, std::make_unique<RateGroup>(io_, rate_hz)).first;
  g->second->entries.push_back({m.peer, peer_id, m.generation});
  if (fresh) asio::co_spawn(io_, rate_loop(g->second.get()), asio::detached);
}

void Hub::unsubscribe(std::uint64_t peer_id) {
  auto it = peers_.find(peer_id);
  if (it == peers_.end()) return;
  it->second.rate_hz = 0;
  ++it->second.generation;
  it->second.peer->drop_telemetry();
}

bool Hub::subscribed(std::uint64_t peer_id) const {
  auto it = peers_.find(peer_id);
  return it != peers_.end() && it->second.rate_hz > 0;
}

std::vector<std::uint32_t> Hub::active_rates() const {
  std::vector<std::uint32_t> out;
  for (const auto& [rate, g] : rate_groups_) out.push_back(rate);
  return out;
}

asio::awaitable<void> Hub::rate_loop(RateGroup* g) {
  using clock = std::chrono::steady_clock;
  const auto period =
      std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(1.0 / g->rate_hz));
  auto next = clock::now();
  while (!stopped_) {
    next += period;
    const auto now = clock::now();
    if (next < now) next = now;
    g->timer.expires_at(next);
    boost::system::error_code ec;
    co_await g->timer.async_wait(asio::redirect_error(asio::use_awaitable, ec));
    if (stopped_) break;
    // Drop the peers that left (closed, removed, unsubscribed or at another rate now).
    std::erase_if(g->entries, [this, g](const RateGroup::Entry& e) {
      auto it = peers_.find(e.peer_id);
      const std::shared_ptr<Peer> p = e.peer.lock();
      return !p || p->closed() || it == peers_.end() || it->second.rate_hz != g->rate_hz ||
             it->second.generation != e.generation;
    });
    if (g->entries.empty()) break;
    const WireFrame frame = telemetry_(++g->seq);
    // By index: a failed write closes a peer, which only marks it (it leaves at the next beat).
    for (std::size_t i = 0; i < g->entries.size(); ++i) {
      if (const std::shared_ptr<Peer> p = g->entries[i].peer.lock()) p->push_telemetry(frame);
    }
  }
  rate_groups_.erase(g->rate_hz);  // g is gone from here on
}

void Hub::broadcast_job(const v1::Job& job, std::uint64_t owner) {
  v1::ServerMessage m;
  *m.mutable_job_event()->mutable_job() = job;
  m.mutable_job_event()->set_seq(++event_seq_);
  const WireFrame frame = wire_frame_of(m);
  // Copy: a slow consumer's disconnection changes the set.
  std::vector<Member> targets;
  targets.reserve(peers_.size());
  for (const auto& [id, member] : peers_) targets.push_back(member);
  for (const Member& t : targets) {
    if (t.peer->welcomed() && (t.rate_hz > 0 || t.peer->id() == owner)) t.peer->send(frame);
  }
}

void Hub::stop() {
  stopped_ = true;
  for (auto& [rate, g] : rate_groups_) g->timer.cancel();
}

}  // namespace braccio::gateway
