#pragma once
// What a lab's monitoring reads off a running gateway, on the web port: GET /metrics in
// Prometheus' text format (version 0.0.4) and GET /healthz (200 while the backend is healthy
// and the journal takes jobs, 503 with the reason otherwise). Both behind the web port's Host
// check, and, where auth.tokens is set, a token of any role (Authorization: Bearer TOKEN).
//
// GatewayMetrics is the snapshot the server fills on its io thread; the text is made from it
// alone, so that its format is tested without a server.

#include <cstdint>
#include <map>
#include <optional>
#include <string>

#include "braccio/backends/backend.hpp"

namespace braccio::gateway {

struct GatewayMetrics {
  std::map<std::string, std::uint64_t> jobs_finished;  // by final state: SUCCEEDED, FAILED, ...
  // (a job the gateway refused was never queued: not among them)
  std::uint64_t jobs_submitted = 0;  // accepted into the queue
  std::uint64_t estops = 0;          // e-stops engaged since the gateway started
  bool estop_engaged = false;
  std::size_t queued_jobs = 0;
  std::size_t clients = 0;             // API sessions, TCP and WebSocket
  std::size_t http_connections = 0;    // the web port's, not (yet) upgraded
  std::uint64_t telemetry_frames = 0;  // telemetry frames made since start (every rate's beats)
  bool backend_healthy = true;
  std::string backend_fault;
  std::optional<LinkHealth> link;  // the Mega's serial link
  bool journal_enabled = false;
  bool journal_accepting = true;
  std::string journal_fault;
  std::uint64_t journal_free_bytes = 0;
  double uptime_s = 0.0;
};

/// The snapshot in Prometheus' text exposition format, every name prefixed braccio_.
std::string prometheus_text(const GatewayMetrics& m);

struct GatewayHealth {
  bool ok = true;
  std::string reason;  // why not, for a person: the backend's fault, the journal's
};
GatewayHealth health_of(const GatewayMetrics& m);

}  // namespace braccio::gateway
