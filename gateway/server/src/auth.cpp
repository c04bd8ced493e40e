#include "braccio/server/auth.hpp"

#include <openssl/crypto.h>
#include <openssl/evp.h>

#include <algorithm>
#include <stdexcept>

namespace braccio::gateway {
std::string_view role_name(Role role) {
  switch (role) {
    case Role::kObserver:
      return "observer";
    case Role::kOperator:
      return "operator";
    case Role::kAdmin:
      return "admin";
  }
  return "?";
}

std::optional<Role> parse_role(std::string_view name) {
  for (Role r : {Role::kObserver, Role::kOperator, Role::kAdmin}) {
    if (name == role_name(r)) return r;
  }
  return std::nullopt;
}

v1::Role to_wire(Role role) {
  switch (role) {
    case Role::kObserver:
      return v1::ROLE_OBSERVER;
    case Role::kOperator:
      return v1::ROLE_OPERATOR;
    case Role::kAdmin:
      return v1::ROLE_ADMIN;
  }
  return v1::ROLE_UNSPECIFIED;
}

std::optional<Role> from_wire(v1::Role role) {
  switch (role) {
    case v1::ROLE_OBSERVER:
      return Role::kObserver;
    case v1::ROLE_OPERATOR:
      return Role::kOperator;
    case v1::ROLE_ADMIN:
      return Role::kAdmin;
    default:
      return std::nullopt;
  }
}

TokenDigest sha256_of(std::string_view token) {
  TokenDigest digest{};
  unsigned int length = 0;
  if (EVP_Digest(token.data(), token.size(), digest.data(), &length, EVP_sha256(), nullptr) != 1 ||
      length != digest.size())
    throw std::runtime_error("OpenSSL's SHA-256 failed");
  return digest;
}

std::string hex_of(const TokenDigest& digest) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string hex;
  hex.reserve(2 * digest.size());
  for (unsigned char byte : digest) {
    hex += kDigits[byte >> 4];
    hex += kDigits[byte & 0x0f];
  }
  return hex;
}

std::optional<TokenDigest> digest_from_hex(std::string_view hex) {
  TokenDigest digest{};
  if (hex.size() != 2 * digest.size()) return std::nullopt;
  const auto nibble = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  for (std::size_t i = 0; i < digest.size(); ++i) {
    const int high = nibble(hex[2 * i]);
    const int low = nibble(hex[2 * i + 1]);
    if (high < 0 || low < 0) return std::nullopt;
    digest[i] = static_cast<unsigned char>(high * 16 + low);
  }
  return digest;
}

const AccessToken* find_token(const std::vector<AccessToken>& tokens, std::string_view presented) {
  const TokenDigest digest = sha256_of(presented);
  const AccessToken* found = nullptr;
  for (const AccessToken& t : tokens) {
    // No early exit: every digest is compared whatever the outcome.
    if (CRYPTO_memcmp(t.sha256.data(), digest.data(), digest.size()) == 0) found = &t;
  }
  return found;
}

HelloThrottle::Clock::duration HelloThrottle::delay_after(unsigned failures) const {
  if (failures == 0) return Clock::duration::zero();
  Clock::duration d = options_.first_delay;
  for (unsigned i = 1; i < failures && d < options_.max_delay; ++i) d *= 2;
  return std::min(d, options_.max_delay);
}

void HelloThrottle::forget(std::unordered_map<std::string, Record>::iterator it) {
  by_age_.erase(it->second.age);
  by_host_.erase(it);
}

HelloThrottle::Clock::time_point HelloThrottle::admit_at(const std::string& host,
                                                         Clock::time_point now) {
  const auto it = by_host_.find(host);
  if (it == by_host_.end()) return now;  // no failure to its name: nothing remembered
  const Record& r = it->second;
  if (now - r.last_failure >= options_.forget_after) {
    forget(it);
    return now;
  }
  return std::max(now, r.last_failure + delay_after(r.failures));
}

void HelloThrottle::failed(const std::string& host, Clock::time_point now) {
  // The oldest first: those past forget_after go, then the oldest if the table is full.
  while (!by_age_.empty()) {
    const auto oldest = by_host_.find(by_age_.front());
    const bool stale = now - oldest->second.last_failure >= options_.forget_after;
    const bool full = by_host_.size() >= options_.max_addresses && by_host_.count(host) == 0;
    if (!stale && !full) break;
    forget(oldest);
  }
  auto it = by_host_.find(host);
  if (it == by_host_.end()) {
    it = by_host_.emplace(host, Record{}).first;
    it->second.age = by_age_.insert(by_age_.end(), host);
  } else {
    by_age_.splice(by_age_.end(), by_age_, it->second.age);
  }
  Record& r = it->second;
  ++r.failures;
  r.last_failure = std::max(r.last_failure, now);
}

void HelloThrottle::succeeded(const std::string& host) {
  if (const auto it = by_host_.find(host); it != by_host_.end()) forget(it);
}

std::string host_of(const std::string& address) {
  const std::size_t colon = address.rfind(':');
  return colon == std::string::npos ? address : address.substr(0, colon);
}

}  // namespace braccio::gateway
