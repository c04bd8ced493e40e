#pragma once
// Certificates for the TLS tests, made with the openssl command line in a temporary directory
// (removed at the end): a CA (ca.pem), a server certificate it signs for localhost and
// 127.0.0.1 (server.pem, server.key), one it signs for another host only (elsewhere.pem,
// elsewhere.key: arm.example.org), and a second, unrelated CA (other.pem, other.key).
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <string>

namespace braccio::gateway::test_support {

class Certificates {
 public:
  Certificates() {
    dir_ = std::filesystem::temp_directory_path() /
           ("braccio-tls-" + std::to_string(::getpid()) + "-" +
            std::to_string(reinterpret_cast<std::uintptr_t>(this)));
    std::filesystem::create_directories(dir_);
    const std::string d = dir_.string();
    const std::string ec = " -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes ";
    const auto signed_for = [&](const std::string& name, const std::string& cn,
                                const std::string& san) {
      return "openssl req" + ec + "-keyout " + name + ".key -out " + name + ".csr -subj /CN=" + cn +
             " && printf 'subjectAltName=" + san + "\\n' > " + name +
             ".ext && openssl x509 -req -in " + name +
             ".csr -CA ca.pem -CAkey ca.key -CAcreateserial -out " + name +
             ".pem -days 2 -extfile " + name + ".ext";
    };
    const std::string script =
        "cd '" + d + "' && " + "openssl req -x509" + ec +
        "-keyout ca.key -out ca.pem -days 2 -subj /CN=braccio-test-ca && " + "openssl req -x509" +
        ec + "-keyout other.key -out other.pem -days 2 -subj /CN=another-ca && " +
        signed_for("server", "localhost", "DNS:localhost,IP:127.0.0.1") + " && " +
        signed_for("elsewhere", "arm.example.org", "DNS:arm.example.org");
    ok_ = std::system(("(" + script + ") > '" + d + "/openssl.log' 2>&1").c_str()) == 0;
  }
  ~Certificates() {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  Certificates(const Certificates&) = delete;
  Certificates& operator=(const Certificates&) = delete;
  bool ok() const { return ok_; }
  std::filesystem::path file(const char* name) const { return dir_ / name; }
  const std::filesystem::path& dir() const { return dir_; }

 private:
  std::filesystem::path dir_;
  bool ok_ = false;
};

}  // namespace braccio::gateway::test_support
