#pragma once
// Who may do what on the gateway: roles, the tokens that grant them, and the brake on guessing.
//
// A token is a secret a client sends in Hello.token. The config names each one and keeps only
// its SHA-256 (auth.tokens: [{name, role, sha256}]), so the config file is no key to the arm;
// `braccio-gateway --hash-token` prints a token's hash. The token's name is the session's
// identity in every record (Job.submitted_by, the e-stop's log), never the client's own name.
// Roles, each allowed what the one before it is: observer < operator < admin. What each
// request needs is api.proto's needs_role on it (the Dispatcher's request_table()); beyond
// that, cancelling another's job needs admin.
// A gateway with no token at all is open (every session admin, named by its Hello): allowed on
// a loopback address only (the Server refuses to start otherwise).

#include <array>
#include <chrono>
#include <cstddef>
#include <list>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "braccio/api.hpp"

namespace braccio::gateway {

enum class Role { kObserver = 1, kOperator = 2, kAdmin = 3 };

/// "observer", "operator", "admin".
std::string_view role_name(Role role);
std::optional<Role> parse_role(std::string_view name);
v1::Role to_wire(Role role);
/// nullopt for ROLE_UNSPECIFIED (and any number that is no role).
std::optional<Role> from_wire(v1::Role role);

using TokenDigest = std::array<unsigned char, 32>;  // SHA-256

TokenDigest sha256_of(std::string_view token);
/// 64 lower-case hex digits.
std::string hex_of(const TokenDigest& digest);
/// From 64 hex digits (either case); nullopt for anything else.
std::optional<TokenDigest> digest_from_hex(std::string_view hex);

struct AccessToken {
  std::string name;  // the identity of the sessions it opens
  Role role = Role::kObserver;
  TokenDigest sha256{};
};

/// The token whose digest is `presented`'s, or nullptr. Every configured digest is compared, in
/// constant time, so how long it takes says nothing about how close a guess came.
const AccessToken* find_token(const std::vector<AccessToken>& tokens, std::string_view presented);

/// Slows down guessing: a Hello from an address that has sent wrong tokens is checked no
/// sooner than a delay after its last failure, the delay doubling with each failure from
/// first_delay up to max_delay, forgotten after forget_after without a failure. The caller
/// holds the Hello until then on a timer (the io thread never sleeps).
///
/// A Hello waits that address's present back-off and nothing else: never behind other held
/// Hellos (a stranger's wrong-and-close connections cannot push the right token's turn out),
/// so the right token is checked within max_delay of arriving whatever came before it. The
/// price: the Hellos an address holds at its turn are checked together, so a guesser gets as
/// many guesses per back-off as it holds connections (limits.max_connections bounds them): a
/// token must be a long random secret (docs/security.md), which no guessing reaches.
/// Addresses remembered are bounded by max_addresses: a failure from a new one past the bound
/// forgets the address whose last failure is the oldest.
class HelloThrottle {
 public:
  using Clock = std::chrono::steady_clock;
  struct Options {
    Clock::duration first_delay = std::chrono::milliseconds(250);
    Clock::duration max_delay = std::chrono::seconds(8);
    Clock::duration forget_after = std::chrono::minutes(10);
    std::size_t max_addresses = 65536;
  };

  HelloThrottle() : HelloThrottle(Options{}) {}
  explicit HelloThrottle(Options options) : options_(options) {}

  /// When a Hello from `host`, arriving at `now`, may be checked: `now` when it has no
  /// failures to its name, else its last failure plus the delay its failures earned.
  Clock::time_point admit_at(const std::string& host, Clock::time_point now);
  void failed(const std::string& host, Clock::time_point now);
  void succeeded(const std::string& host);
  std::size_t addresses() const { return by_host_.size(); }

 private:
  struct Record {
    unsigned failures = 0;
    Clock::time_point last_failure{};
    std::list<std::string>::iterator age;  // its place in by_age_
  };
  Clock::duration delay_after(unsigned failures) const;
  void forget(std::unordered_map<std::string, Record>::iterator it);

  Options options_;
  std::unordered_map<std::string, Record> by_host_;
  std::list<std::string> by_age_;  // the hosts, oldest last failure first
};

/// The host part of "host:port" ("::1" of "::1:5000").
std::string host_of(const std::string& address);

}  // namespace braccio::gateway
