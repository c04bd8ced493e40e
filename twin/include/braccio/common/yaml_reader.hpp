#pragma once
// YamlReader: typed reads of a YAML file's keys, every error naming the file and the key path
// ("default.yaml: objects[1].mass_kg: expected a positive number, got -1") and thrown as
// `Error` (the loader's own exception: sim::SceneError, gateway::ConfigError). One helper for
// every YAML file the project reads. Keys are read as (node, key, path), where `path` is the
// dotted prefix of `node` in the file ("physics.", "" at the top).

#include <yaml-cpp/yaml.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

namespace braccio {

template <class Error>
class YamlReader {
 public:
  explicit YamlReader(std::string source) : source_(std::move(source)) {}

  const std::string& source() const { return source_; }

  /// "FILE: KEY: WHAT"; for the file as a whole (key "(file)"), "FILE: WHAT".
  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    if (key == "(file)") throw Error(source_ + ": " + printable(what));
    throw Error(source_ + ": " + printable(key) + ": " + printable(what));
  }

  /// `text` with control bytes (but newlines and tabs) written as \xNN: a key or value echoed
  /// from the file may hold a NUL, which would end the message there, or a terminal escape.
  static std::string printable(const std::string& text) {
    std::string out;
    out.reserve(text.size());
    for (const char ch : text) {
      const auto byte = static_cast<unsigned char>(ch);
      if ((byte >= 0x20 && byte != 0x7f) || ch == '\n' || ch == '\t') {
        out += ch;
        continue;
      }
      constexpr char kHex[] = "0123456789abcdef";
      out += "\\x";
      out += kHex[byte >> 4];
      out += kHex[byte & 0xf];
    }
    return out;
  }

  /// Parses a whole file; an empty file is a null node.
  YAML::Node load(const std::string& text) const {
    try {
      return YAML::Load(text);
    } catch (const YAML::Exception& e) {
      fail("(file)", std::string("not valid YAML: ") + e.what());
    }
  }

  /// node[key] (undefined if absent). `node` is the mapping at `path`, or absent: a scalar or a
  /// list there fails naming it (yaml-cpp would throw its own BadSubscript for a scalar).
  YAML::Node at(const YAML::Node& node, const std::string& key, const std::string& path) const {
    if (node && !node.IsNull() && !node.IsMap()) {
      fail(path.empty() ? "(file)" : path.substr(0, path.size() - 1),
           "expected a mapping of keys, got '" + YAML::Dump(node) + "'");
    }
    return node[key];
  }

  /// A mapping (or nothing): anything else fails.
  YAML::Node section(const YAML::Node& node, const std::string& key,
                     const std::string& path) const {
    const YAML::Node value = at(node, key, path);
    if (value && !value.IsMap() && !value.IsNull()) fail(path + key, "expected a mapping of keys");
    return value;
  }

  /// Fails on a key of the mapping `node` that is not in `known` (a typo is never ignored).
  void only_keys(const YAML::Node& node, const std::string& path,
                 std::initializer_list<const char*> known) const {
    if (!node || !node.IsMap()) return;
    std::vector<std::string> seen;
    for (const auto& entry : node) {
      const std::string key = entry.first.Scalar();
      // yaml-cpp keeps both of a key given twice, and a lookup finds the first: refused.
      if (std::find(seen.begin(), seen.end(), key) != seen.end())
        fail(path + key, "given twice in one mapping: keep one");
      seen.push_back(key);
      bool ok = false;
      for (const char* k : known) ok = ok || key == k;
      if (ok) continue;
      std::string list;
      for (const char* k : known) list += (list.empty() ? "" : ", ") + std::string(k);
      fail(path + key, "is not a key here: use " + list);
    }
  }

  YAML::Node child(const YAML::Node& node, const std::string& key, const std::string& path) const {
    const YAML::Node value = at(node, key, path);
    if (!value) fail(path + key, "missing");
    return value;
  }

  double number(const YAML::Node& node, const std::string& key, const std::string& path) const {
    const YAML::Node value = child(node, key, path);
    double x = 0.0;
    try {
      x = value.as<double>();
    } catch (const YAML::Exception&) {
      fail(path + key, "expected a number, got '" + YAML::Dump(value) + "'");
    }
    if (!std::isfinite(x)) fail(path + key, "expected a finite number");
    return x;
  }

  double number_or(const YAML::Node& node, const std::string& key, const std::string& path,
                   double fallback) const {
    return at(node, key, path) ? number(node, key, path) : fallback;
  }

  double positive(const YAML::Node& node, const std::string& key, const std::string& path) const {
    const double x = number(node, key, path);
    if (!(x > 0.0)) fail(path + key, "expected a positive number, got " + std::to_string(x));
    return x;
  }

  double positive_or(const YAML::Node& node, const std::string& key, const std::string& path,
                     double fallback) const {
    return at(node, key, path) ? positive(node, key, path) : fallback;
  }

  /// A number in [low, high], `unit` naming its unit in the message ("m", "kg", "").
  double number_in(const YAML::Node& node, const std::string& key, const std::string& path,
                   double low, double high, const std::string& unit) const {
    const double x = number(node, key, path);
    if (!(x >= low && x <= high)) {
      fail(path + key, "expected " + shortest(low) + ".." + shortest(high) +
                           (unit.empty() ? "" : " " + unit) + ", got " + shortest(x));
    }
    return x;
  }

  double number_in_or(const YAML::Node& node, const std::string& key, const std::string& path,
                      double low, double high, const std::string& unit, double fallback) const {
    return at(node, key, path) ? number_in(node, key, path, low, high, unit) : fallback;
  }

  /// A mapping of servo channels to numbers in [low, high] ("{M2: 1.5, M4: -2}"), as an array
  /// M1..M6; channels not given are 0, and an absent key is all 0.
  std::array<double, 6> per_servo_in(const YAML::Node& node, const std::string& key,
                                     const std::string& path, double low, double high,
                                     const std::string& unit) const {
    std::array<double, 6> values{};
    const YAML::Node map = section(node, key, path);
    if (!map) return values;
    only_keys(map, path + key + ".", {"M1", "M2", "M3", "M4", "M5", "M6"});
    for (std::size_t i = 0; i < values.size(); ++i) {
      const std::string channel = "M" + std::to_string(i + 1);
      values[i] = number_in_or(map, channel, path + key + ".", low, high, unit, 0.0);
    }
    return values;
  }

  /// [x, y, z] with each in [low, high].
  Eigen::Vector3d vector3_in(const YAML::Node& node, const std::string& key,
                             const std::string& path, double low, double high,
                             const std::string& unit) const {
    const Eigen::Vector3d v = vector3(node, key, path);
    if (!(v.minCoeff() >= low && v.maxCoeff() <= high)) {
      fail(path + key, "expected each of x, y, z in " + shortest(low) + ".." + shortest(high) +
                           (unit.empty() ? "" : " " + unit));
    }
    return v;
  }

  /// A whole number in [low, high].
  long long integer_or(const YAML::Node& node, const std::string& key, const std::string& path,
                       long long fallback, long long low, long long high) const {
    const YAML::Node value = at(node, key, path);
    if (!value) return fallback;
    long long x = 0;
    try {
      x = value.as<long long>();
    } catch (const YAML::Exception&) {
      fail(path + key, "expected a whole number, got '" + YAML::Dump(value) + "'");
    }
    if (x < low || x > high) {
      fail(path + key, "expected " + std::to_string(low) + ".." + std::to_string(high) + ", got " +
                           std::to_string(x));
    }
    return x;
  }

  std::string text(const YAML::Node& node, const std::string& key, const std::string& path) const {
    const YAML::Node value = child(node, key, path);
    if (!value.IsScalar()) fail(path + key, "expected a string, got '" + YAML::Dump(value) + "'");
    return value.as<std::string>();
  }

  std::string text_or(const YAML::Node& node, const std::string& key, const std::string& path,
                      const std::string& fallback) const {
    return at(node, key, path) ? text(node, key, path) : fallback;
  }

  Eigen::Vector3d vector3(const YAML::Node& node, const std::string& key,
                          const std::string& path) const {
    const YAML::Node value = child(node, key, path);
    if (!value.IsSequence() || value.size() != 3) fail(path + key, "expected [x, y, z]");
    Eigen::Vector3d v;
    for (std::size_t i = 0; i < 3; ++i) {
      try {
        v[static_cast<Eigen::Index>(i)] = value[i].as<double>();
      } catch (const YAML::Exception&) {
        fail(path + key, "expected three numbers");
      }
    }
    if (!v.allFinite()) fail(path + key, "expected finite numbers");
    return v;
  }

  bool flag_or(const YAML::Node& node, const std::string& key, const std::string& path,
               bool fallback) const {
    const YAML::Node value = at(node, key, path);
    if (!value) return fallback;
    try {
      return value.as<bool>();
    } catch (const YAML::Exception&) {
      fail(path + key, "expected true or false");
    }
  }

 private:
  static std::string shortest(double x) {
    std::ostringstream out;
    out << x;
    return out.str();
  }

  std::string source_;
};

}  // namespace braccio
