// GET /metrics and /healthz on the web port (issue 24): a real gateway process, scraped over a
// real socket as Prometheus would, behind a token where auth.tokens is set.

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"
#include "gateway_process.hpp"
#include "test_support.hpp"

using namespace braccio;
using namespace braccio::testing;
using namespace std::chrono_literals;

namespace {

constexpr const char* kToken = "monitoring-test-token-0123456789abcdef";

struct HttpReply {
  int status = 0;
  std::string text;  // headers and body
};

// One GET over a fresh connection (Connection: close), read to its end.
HttpReply get(std::uint16_t port, const std::string& path, const std::string& token = "") {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd);
    return {};
  }
  timeval timeout{5, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  std::string request = "GET " + path + " HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) +
                        "\r\nConnection: close\r\n";
  if (!token.empty()) request += "Authorization: Bearer " + token + "\r\n";
  request += "\r\n";
  (void)!write(fd, request.data(), request.size());
  HttpReply reply;
  char buffer[4096];
  for (ssize_t n; (n = read(fd, buffer, sizeof buffer)) > 0;)
    reply.text.append(buffer, static_cast<std::size_t>(n));
  close(fd);
  if (reply.text.rfind("HTTP/1.1 ", 0) == 0) reply.status = std::stoi(reply.text.substr(9, 3));
  return reply;
}

// A twin gateway with the web port on, one token (an operator's: it runs a job too; any
// role may scrape), and a journal in `dir`.
std::string write_config(const std::filesystem::path& dir, std::uint64_t min_free_bytes) {
  std::filesystem::create_directories(dir);
  const auto [status, hash] = run_command("printf '%s\\n' " + std::string(kToken) + " | " +
                                          build_paths::gateway().string() + " --hash-token");
  EXPECT_EQ(status, 0) << hash;
  const std::string config = (dir / "gateway.yaml").string();
  std::ofstream(config) << "backend: {kind: twin, twin: {pacing: max}}\n"
                        << "log: {level: warn}\n"
                        << "web: {enabled: true, port: 0}\n"
                        << "auth: {tokens: [{name: lab, role: operator, sha256: "
                        << hash.substr(0, 64) << "}]}\n"
                        << "journal: {state_dir: " << dir.string()
                        << ", min_free_bytes: " << min_free_bytes << "}\n";
  return config;
}

TEST(Monitoring, MetricsAndHealthNeedATokenAndCountTheJobsAndEStops) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("braccio-metrics-" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  GatewayProcess gateway(build_paths::gateway(), write_config(dir, 1 << 20));
  const std::uint16_t web = gateway.web_port();

  EXPECT_EQ(get(web, "/metrics").status, 401);
  const HttpReply wrong = get(web, "/healthz", "not-the-token");
  EXPECT_EQ(wrong.status, 401);
  EXPECT_NE(wrong.text.find("WWW-Authenticate: Bearer"), std::string::npos) << wrong.text;

  Client::Options options;
  options.port = gateway.port();
  options.token = kToken;
  options.client_name = "metrics";
  auto c = Client::connect(options);
  ASSERT_EQ(c->wait_job(c->submit(home(0.5)).job_id(), 60s).state(), v1::JOB_STATE_SUCCEEDED);
  c->estop("monitoring test");
  const HttpReply metrics = get(web, "/metrics", kToken);
  ASSERT_EQ(metrics.status, 200) << metrics.text;
  EXPECT_NE(metrics.text.find("Content-Type: text/plain; version=0.0.4"), std::string::npos)
      << metrics.text;
  for (const char* line :
       {"\nbraccio_backend_healthy 1\n", "\nbraccio_jobs_finished_total{state=\"SUCCEEDED\"} 1\n",
        "\nbraccio_jobs_submitted_total 1\n", "\nbraccio_estop_engaged 1\n",
        "\nbraccio_estops_total 1\n", "\nbraccio_clients 1\n", "\nbraccio_journal_accepting 1\n",
        "# TYPE braccio_jobs_finished_total counter\n"}) {
    EXPECT_NE(metrics.text.find(line), std::string::npos) << line << " in:\n" << metrics.text;
  }
  const HttpReply health = get(web, "/healthz", kToken);
  EXPECT_EQ(health.status, 200) << health.text;
  EXPECT_EQ(health.text.substr(health.text.size() - 3), "ok\n") << "an e-stop is not a fault";
  std::filesystem::remove_all(dir);
}

TEST(Monitoring, HealthIs503WithTheReasonWhileTheJournalRefusesJobs) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("braccio-healthz-" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  // More free bytes asked for than any disk here has: the journal refuses new jobs.
  GatewayProcess gateway(build_paths::gateway(), write_config(dir, 1ull << 40));
  const HttpReply health = get(gateway.web_port(), "/healthz", kToken);
  EXPECT_EQ(health.status, 503) << health.text;
  EXPECT_NE(health.text.find("the journal refuses new jobs: "), std::string::npos) << health.text;
  std::filesystem::remove_all(dir);
}

}  // namespace
