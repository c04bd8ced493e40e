#include "braccio/server/metrics.hpp"

#include <cstdio>

namespace braccio::gateway {
namespace {

class Exposition {
 public:
  // One metric's HELP and TYPE lines, then its samples.
  Exposition& family(const char* name, const char* type, const char* help) {
    text_ += std::string("# HELP braccio_") + name + " " + help + "\n# TYPE braccio_" + name + " " +
             type + "\n";
    name_ = name;
    return *this;
  }
  Exposition& sample(double value, const std::string& labels = "") {
    char number[32];
    std::snprintf(number, sizeof number, "%.17g", value);
    text_ += "braccio_" + name_ + (labels.empty() ? "" : "{" + labels + "}") + " " + number + "\n";
    return *this;
  }
  std::string text() && { return std::move(text_); }

 private:
  std::string text_;
  std::string name_;
};

}  // namespace

std::string prometheus_text(const GatewayMetrics& m) {
  Exposition e;
  e.family("up_seconds", "gauge", "Seconds since the gateway started.").sample(m.uptime_s);
  e.family("backend_healthy", "gauge", "1 while the backend reports no fault.")
      .sample(m.backend_healthy ? 1 : 0);
  e.family("estop_engaged", "gauge", "1 while the e-stop holds the arm.")
      .sample(m.estop_engaged ? 1 : 0);
  e.family("estops_total", "counter", "E-stops engaged since the gateway started.")
      .sample(static_cast<double>(m.estops));
  e.family("jobs_submitted_total", "counter", "Jobs accepted into the queue.")
      .sample(static_cast<double>(m.jobs_submitted));
  // A rejected job is never queued (SubmitJobReply says why): not among these.
  e.family("jobs_finished_total", "counter", "Jobs that ended, by their final state.");
  for (const char* state : {"SUCCEEDED", "FAILED", "CANCELLED", "INTERRUPTED"}) {
    const auto found = m.jobs_finished.find(state);
    e.sample(found == m.jobs_finished.end() ? 0.0 : static_cast<double>(found->second),
             std::string("state=\"") + state + "\"");
  }
  e.family("jobs_queued", "gauge", "Jobs waiting behind the running one.")
      .sample(static_cast<double>(m.queued_jobs));
  e.family("clients", "gauge", "API sessions open (TCP and WebSocket).")
      .sample(static_cast<double>(m.clients));
  e.family("http_connections", "gauge", "Web port connections not upgraded to the API.")
      .sample(static_cast<double>(m.http_connections));
  e.family("telemetry_frames_total", "counter", "Telemetry frames made for the subscribers.")
      .sample(static_cast<double>(m.telemetry_frames));
  if (m.link) {
    const LinkHealth& l = *m.link;
    e.family("link_connected", "gauge", "1 while the Mega's firmware is identified and streaming.")
        .sample(l.connected ? 1 : 0);
    e.family("link_round_trip_seconds", "gauge", "The last block's send to its acknowledgement.")
        .sample(l.round_trip_s);
    e.family("link_blocks_sent_total", "counter", "Blocks sent to the firmware on this connection.")
        .sample(static_cast<double>(l.blocks_sent));
    e.family("link_retransmitted_total", "counter", "Blocks sent again after a NAK or a timeout.")
        .sample(static_cast<double>(l.retransmitted));
    e.family("link_reconnects_total", "counter", "Links to the firmware lost since start.")
        .sample(static_cast<double>(l.reconnects));
    e.family("link_refused_setpoints", "gauge", "Setpoints the firmware refused since its boot.")
        .sample(static_cast<double>(l.refused_setpoints));
  }
  e.family("journal_accepting", "gauge",
           "1 while the job journal takes new jobs (and when there is no journal).")
      .sample(m.journal_accepting ? 1 : 0);
  if (m.journal_enabled) {
    e.family("journal_free_bytes", "gauge", "Free bytes on the journal's filesystem.")
        .sample(static_cast<double>(m.journal_free_bytes));
  }
  return std::move(e).text();
}

GatewayHealth health_of(const GatewayMetrics& m) {
  if (!m.backend_healthy) return {false, "the backend reports a fault: " + m.backend_fault};
  if (!m.journal_accepting) return {false, "the journal refuses new jobs: " + m.journal_fault};
  return {};
}

}  // namespace braccio::gateway
