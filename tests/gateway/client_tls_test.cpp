// braccio::Client and the braccio CLI over TLS to a real Server on the twin, with certificates
// the test makes (test_certificates.hpp); credentials from the environment and token files.
#include <utility>

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <array>
#include <boost/asio.hpp>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>

#include "braccio/backends/backend_factory.hpp"
#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/server/auth.hpp"
#include "braccio/server/config.hpp"
#include "braccio/server/server.hpp"
#include "test_certificates.hpp"

namespace braccio::gateway {
namespace {

namespace asio = boost::asio;
using test_support::Certificates;
using namespace std::chrono_literals;

const model::ArmModel& arm() {
  static const model::ArmModel m = model::ArmModel::load(braccio::build_paths::urdf());
  return m;
}

const std::filesystem::path kConfigDir = braccio::build_paths::urdf().parent_path() / "config";

constexpr const char* kOperatorToken = "operator-secret-1";

// A gateway on the twin (as fast as the CPU allows), its TCP port over TLS with `cert`/`key`
// from `certs`, one operator token (kOperatorToken, named "alice") unless `open`.
class TlsTwinGateway {
 public:
  TlsTwinGateway(const Certificates& certs, const char* cert, const char* key, bool open = false,
                 bool tls = true)
      : config_(parse_config("backend: {kind: twin, twin: {scene: ../scenes/default.yaml, "
                             "pacing: max}}\nlisten: {port: 0}\nlog: {level: warn}\n",
                             kConfigDir)) {
    if (tls) {
      config_.tls.cert = certs.file(cert);
      config_.tls.key = certs.file(key);
    }
    if (!open) config_.tokens = {AccessToken{"alice", Role::kOperator, sha256_of(kOperatorToken)}};
    backend_ = make_backend(config_.backend, arm());
    server_ = std::make_unique<Server>(io_, config_, arm(), *backend_);
    server_->start();
    runner_ = std::thread([this] { io_.run(); });
  }
  ~TlsTwinGateway() {
    asio::post(io_, [this] { server_->shutdown("the test is over"); });
    runner_.join();
    backend_->stop();
  }
  std::uint16_t port() const { return server_->port(); }

 private:
  asio::io_context io_;
  Config config_;
  std::unique_ptr<Backend> backend_;
  std::unique_ptr<Server> server_;
  std::thread runner_;
};

Client::Options tls_options(std::uint16_t port, const std::filesystem::path& ca,
                            const std::string& host = "localhost") {
  Client::Options o;
  o.host = host;
  o.port = port;
  o.tls = true;
  o.ca_file = ca.string();
  o.token = kOperatorToken;
  o.timeout = 10s;
  return o;
}

// The message of the ClientError connect() throws, or fails the test.
std::string refusal(const Client::Options& o) {
  try {
    Client::connect(o);
  } catch (const ClientError& e) {
    return e.what();
  }
  ADD_FAILURE() << "connected to " << o.host << " though it should have been refused";
  return {};
}

bool has(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(ClientTls, VerifiesTheGatewayByNameAndByAddressAndRunsAJob) {
  Certificates certs;
  ASSERT_TRUE(certs.ok()) << "openssl could not make the test's certificates";
  TlsTwinGateway g(certs, "server.pem", "server.key");
  for (const char* host : {"localhost", "127.0.0.1"}) {
    auto c = Client::connect(tls_options(g.port(), certs.file("ca.pem"), host));
    EXPECT_EQ(c->welcome().role(), v1::ROLE_OPERATOR) << host;
    EXPECT_EQ(c->welcome().identity(), "alice");
    EXPECT_EQ(c->ping("over tls").payload(), "over tls");
  }
  auto c = Client::connect(tls_options(g.port(), certs.file("ca.pem")));
  v1::JobSpec spec;
  for (double d : {100.0, 100.0, 90.0, 90.0, 90.0, 40.0})
    spec.mutable_joint_move()->add_servo_deg(d);
  const v1::SubmitJobReply reply = c->submit(spec);
  ASSERT_EQ(reply.state(), v1::JOB_STATE_QUEUED) << reply.DebugString();
  const v1::Job job = c->wait_job(reply.job_id(), 30s);
  EXPECT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED) << job.DebugString();
  EXPECT_EQ(job.submitted_by(), "alice");
  // Telemetry is pushed through the same stream while requests are answered.
  c->subscribe(50);
  EXPECT_TRUE(c->next_telemetry(5s).has_value());
  EXPECT_TRUE(c->list_jobs().jobs_size() >= 1);
}

TEST(ClientTls, AGatewaySignedByAnotherCaIsRefusedNamingTheHostAndOpensslsReason) {
  Certificates certs;
  ASSERT_TRUE(certs.ok());
  TlsTwinGateway g(certs, "server.pem", "server.key");
  const std::string why = refusal(tls_options(g.port(), certs.file("other.pem")));
  EXPECT_TRUE(has(why, "localhost:" + std::to_string(g.port()))) << why;
  EXPECT_TRUE(has(why, "unable to get local issuer certificate")) << why;
  EXPECT_TRUE(has(why, certs.file("other.pem").string())) << why;
  EXPECT_TRUE(has(why, "BRACCIO_CA_FILE")) << why;
  // The system's store (no CA file) does not know the test's CA either.
  Client::Options system_store = tls_options(g.port(), {});
  system_store.ca_file.clear();
  const std::string why_system = refusal(system_store);
  EXPECT_TRUE(has(why_system, "the system's default CA store")) << why_system;
}

TEST(ClientTls, ACertificateForAnotherHostIsRefused) {
  Certificates certs;
  ASSERT_TRUE(certs.ok());
  TlsTwinGateway g(certs, "elsewhere.pem", "elsewhere.key");
  for (const char* host : {"localhost", "127.0.0.1"}) {
    const std::string why = refusal(tls_options(g.port(), certs.file("ca.pem"), host));
    EXPECT_TRUE(has(why, "mismatch")) << why;  // hostname / IP address mismatch
    EXPECT_TRUE(has(why, std::string("'") + host + "'")) << why;
  }
}

TEST(ClientTls, TlsToAPlainPortIsAClearErrorNotAFallback) {
  Certificates certs;
  ASSERT_TRUE(certs.ok());
  TlsTwinGateway g(certs, "", "", /*open=*/true, /*tls=*/false);
  const std::string why = refusal(tls_options(g.port(), certs.file("ca.pem")));
  EXPECT_TRUE(has(why, "handshake")) << why;
  EXPECT_TRUE(has(why, "listen.tls")) << why;
  // And a plain client to a TLS port is told so by the gateway.
  TlsTwinGateway t(certs, "server.pem", "server.key");
  Client::Options plain = tls_options(t.port(), {});
  plain.tls = false;
  plain.ca_file.clear();
  const std::string told = refusal(plain);
  EXPECT_TRUE(has(told, "speaks TLS")) << told;
}

// --- Credentials from the environment and files.

class Environment : public ::testing::Test {
 protected:
  void SetUp() override {
    for (const char* name : kNames) ::unsetenv(name);
  }
  void TearDown() override { SetUp(); }
  static constexpr std::array<const char*, 4> kNames = {"BRACCIO_TOKEN", "BRACCIO_TOKEN_FILE",
                                                        "BRACCIO_CA_FILE", "BRACCIO_TLS"};
};

std::filesystem::path token_file(const Certificates& dir, const std::string& text, mode_t mode) {
  const std::filesystem::path p = dir.dir() / "token";
  std::filesystem::remove(p);
  std::ofstream(p) << text;
  ::chmod(p.c_str(), mode);
  return p;
}

TEST_F(Environment, ATokenFileOpenToOthersIsRefusedAndAPrivateOneServes) {
  Certificates certs;
  ASSERT_TRUE(certs.ok());
  const std::filesystem::path file =
      token_file(certs, std::string(kOperatorToken) + "\r\nsecond line ignored\n", 0644);
  ::setenv("BRACCIO_TOKEN_FILE", file.c_str(), 1);
  Client::Options o;
  try {
    apply_credentials(o);
    ADD_FAILURE() << "a token file of mode 0644 was read";
  } catch (const ClientError& e) {
    EXPECT_TRUE(has(e.what(), "BRACCIO_TOKEN_FILE")) << e.what();
    EXPECT_TRUE(has(e.what(), "0644")) << e.what();
    EXPECT_TRUE(has(e.what(), "chmod 600 " + file.string())) << e.what();
  }
  ::chmod(file.c_str(), 0640);  // group-readable is refused too
  EXPECT_THROW(apply_credentials(o), ClientError);
  ::chmod(file.c_str(), 0600);
  apply_credentials(o);
  EXPECT_EQ(o.token, kOperatorToken);
  ::setenv("BRACCIO_CA_FILE", certs.file("ca.pem").c_str(), 1);
  TlsTwinGateway g(certs, "server.pem", "server.key");
  Client::Options from_env;
  from_env.host = "localhost";
  from_env.port = g.port();
  apply_credentials(from_env);
  EXPECT_TRUE(from_env.tls) << "a CA file implies TLS";
  EXPECT_EQ(Client::connect(from_env)->welcome().role(), v1::ROLE_OPERATOR);
}

TEST_F(Environment, TheCommandLineWinsAndAmbiguityIsRefused) {
  Certificates certs;
  ASSERT_TRUE(certs.ok());
  ::setenv("BRACCIO_TOKEN", "from-env", 1);
  ::setenv("BRACCIO_CA_FILE", "/env/ca.pem", 1);
  Client::Options o;
  apply_credentials(o);
  EXPECT_EQ(o.token, "from-env");
  EXPECT_EQ(o.ca_file, "/env/ca.pem");
  EXPECT_TRUE(o.tls);
  CredentialFlags flags;
  flags.token_file = token_file(certs, "from-file\n", 0600).string();
  flags.ca_file = "/flag/ca.pem";
  apply_credentials(o, flags);
  EXPECT_EQ(o.token, "from-file");
  EXPECT_EQ(o.ca_file, "/flag/ca.pem");
  ::setenv("BRACCIO_TOKEN_FILE", flags.token_file->c_str(), 1);
  try {
    apply_credentials(o);
    ADD_FAILURE() << "BRACCIO_TOKEN and BRACCIO_TOKEN_FILE together were accepted";
  } catch (const ClientError& e) {
    EXPECT_TRUE(has(e.what(), "both set")) << e.what();
  }
  ::unsetenv("BRACCIO_TOKEN");
  ::unsetenv("BRACCIO_TOKEN_FILE");
  ::unsetenv("BRACCIO_CA_FILE");
  ::setenv("BRACCIO_TLS", "yes", 1);
  Client::Options t;
  try {
    apply_credentials(t);
    ADD_FAILURE() << "BRACCIO_TLS=yes was accepted";
  } catch (const ClientError& e) {
    EXPECT_TRUE(has(e.what(), "expected 1")) << e.what();
  }
  ::setenv("BRACCIO_TLS", "1", 1);
  apply_credentials(t);
  EXPECT_TRUE(t.tls);
  EXPECT_TRUE(t.ca_file.empty()) << "no CA file: the system's store";
  const std::string missing = (certs.dir() / "missing").string();
  flags = {};
  flags.token_file = missing;
  try {
    apply_credentials(t, flags);
    ADD_FAILURE() << "a missing token file was accepted";
  } catch (const ClientError& e) {
    EXPECT_TRUE(has(e.what(), "--token-file " + missing)) << e.what();
  }
}

// --- The CLI, run as a user runs it.

struct CliRun {
  int status = -1;
  std::string output;  // stdout and stderr
};

CliRun run_cli(const std::string& environment, const std::string& arguments) {
  const std::string command =
      "env " + environment + " " + braccio::build_paths::cli().string() + " " + arguments + " 2>&1";
  CliRun r;
  FILE* p = ::popen(command.c_str(), "r");
  if (p == nullptr) return r;
  std::array<char, 4096> buffer{};
  for (std::size_t n; (n = std::fread(buffer.data(), 1, buffer.size(), p)) > 0;)
    r.output.append(buffer.data(), n);
  const int status = ::pclose(p);
  r.status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

TEST_F(Environment, TheCliSpeaksTlsWithItsCaAndTokenFromTheEnvironment) {
  Certificates certs;
  ASSERT_TRUE(certs.ok());
  TlsTwinGateway g(certs, "server.pem", "server.key");
  const std::string port = std::to_string(g.port());
  const std::string env =
      "BRACCIO_CA_FILE='" + certs.file("ca.pem").string() + "' BRACCIO_TOKEN=" + kOperatorToken;
  const CliRun info = run_cli(env, "--host localhost --port " + port + " info");
  EXPECT_EQ(info.status, 0) << info.output;
  EXPECT_TRUE(has(info.output, "session: alice as OPERATOR, over TLS")) << info.output;
  // A wrong CA: the verification error, exit 1.
  const CliRun wrong = run_cli(
      "BRACCIO_CA_FILE='" + certs.file("other.pem").string() + "' BRACCIO_TOKEN=" + kOperatorToken,
      "--host localhost --port " + port + " info");
  EXPECT_EQ(wrong.status, 1) << wrong.output;
  EXPECT_TRUE(has(wrong.output, "unable to get local issuer certificate")) << wrong.output;
  // The token file from the command line beats the environment's token (a wrong one here).
  const std::filesystem::path file = token_file(certs, kOperatorToken, 0600);
  const CliRun flag =
      run_cli("BRACCIO_TOKEN=wrong-token", "--host localhost --port " + port + " --ca-file '" +
                                               certs.file("ca.pem").string() + "' --token-file '" +
                                               file.string() + "' info");
  EXPECT_EQ(flag.status, 0) << flag.output;
  EXPECT_TRUE(has(flag.output, "alice as OPERATOR")) << flag.output;
  ::chmod(file.c_str(), 0644);
  const CliRun open_file = run_cli("", "--host localhost --port " + port + " --tls --ca-file '" +
                                           certs.file("ca.pem").string() + "' --token-file '" +
                                           file.string() + "' info");
  EXPECT_EQ(open_file.status, 1) << open_file.output;
  EXPECT_TRUE(has(open_file.output, "chmod 600")) << open_file.output;
}

TEST(Cli, AFaultOnAGatewayThatDoesNotEnableItIsRefusedAndExitsNonZero) {
  Certificates certs;
  ASSERT_TRUE(certs.ok());
  TlsTwinGateway g(certs, "", "", /*open=*/true, /*tls=*/false);
  const std::string port = "--port " + std::to_string(g.port()) + " ";
  for (const std::string fault : {"silence 500", "noise 0.02 0.02 300", "noise 0.02 0.02",
                                  "stall M2", "slip ball 0.05", "clear"}) {
    const CliRun r = run_cli("", port + "fault " + fault);
    EXPECT_EQ(r.status, 1) << fault << ": " << r.output;
    EXPECT_TRUE(has(r.output, "FAULT_INJECTION_DISABLED")) << fault << ": " << r.output;
  }
  const CliRun help = run_cli("", "fault --help");
  for (const char* kind : {"silence", "noise", "stall", "slip", "clear"})
    EXPECT_TRUE(has(help.output, kind)) << help.output;
  const CliRun bad = run_cli("", port + "fault silence soon");
  EXPECT_NE(bad.status, 0);
  EXPECT_TRUE(has(bad.output, "soon")) << bad.output;
}

}  // namespace
}  // namespace braccio::gateway
