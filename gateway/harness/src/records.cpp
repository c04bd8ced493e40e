#include "braccio/harness/records.hpp"

#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "braccio/harness/record_layout.hpp"

namespace braccio::gateway {
namespace {

static_assert(std::endian::native == std::endian::little,
              "the record is little-endian and copied as such");
static_assert(sizeof(double) == 8);

constexpr std::size_t kMaxNameBytes = 63;
// The sizes are the layout tables'; the fields below are written and read in their order.
constexpr std::size_t kFixedBytes = harness_layout::fixed_bytes(harness_layout::kRecordFields);
constexpr std::size_t kObjectFixedBytes =
    harness_layout::fixed_bytes(harness_layout::kObjectFields);
constexpr std::uint8_t kFlagPulsed = 1;
constexpr std::uint8_t kFlagTwinOk = 2;

class Writer {
 public:
  template <typename T>
  void put(T value) {
    const auto* p = reinterpret_cast<const std::uint8_t*>(&value);
    bytes.insert(bytes.end(), p, p + sizeof value);
  }
  void put_pose(const Eigen::Isometry3d& X) {
    const Eigen::Quaterniond q(X.rotation());
    for (double v : {X.translation().x(), X.translation().y(), X.translation().z(), q.w(), q.x(),
                     q.y(), q.z()})
      put(v);
  }
  std::vector<std::uint8_t> bytes;
};

class Reader {
 public:
  Reader(const std::uint8_t* bytes, std::size_t length) : p_(bytes), left_(length) {}
  template <typename T>
  bool get(T& value) {
    if (left_ < sizeof value) return false;
    std::memcpy(&value, p_, sizeof value);
    p_ += sizeof value;
    left_ -= sizeof value;
    return true;
  }
  bool get_text(std::size_t n, std::string& out) {
    if (left_ < n) return false;
    out.assign(reinterpret_cast<const char*>(p_), n);
    p_ += n;
    left_ -= n;
    return true;
  }
  bool get_pose(Eigen::Isometry3d& X) {
    double v[7];
    for (double& d : v) {
      if (!get(d) || !std::isfinite(d)) return false;
    }
    Eigen::Quaterniond q(v[3], v[4], v[5], v[6]);
    if (std::abs(q.norm() - 1.0) > 1e-6) return false;
    X = Eigen::Isometry3d::Identity();
    X.linear() = q.toRotationMatrix();
    X.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
    return true;
  }
  std::size_t left() const { return left_; }

 private:
  const std::uint8_t* p_;
  std::size_t left_;
};

bool fail(std::string* why, const std::string& text) {
  if (why) *why = text;
  return false;
}

}  // namespace

std::vector<std::uint8_t> encode_harness_record(const HarnessRecord& r) {
  if (r.objects.size() > HarnessRecord::kMaxObjects) {
    throw HarnessChannelError("a harness record holds at most " +
                              std::to_string(HarnessRecord::kMaxObjects) + " objects, not " +
                              std::to_string(r.objects.size()));
  }
  Writer w;
  w.put(HarnessRecord::kMagic);
  w.put(HarnessRecord::kVersion);
  w.put(static_cast<std::uint16_t>(r.objects.size()));
  w.put(r.avr_cycle);
  w.put(r.frame);
  w.put(static_cast<std::uint8_t>((r.pulsed ? kFlagPulsed : 0) | (r.twin_ok ? kFlagTwinOk : 0)));
  w.put(r.servo_power);
  for (double d : r.pulsed_deg) w.put(d);
  for (int i = 0; i < model::kJointCount; ++i) w.put(r.measured[i]);
  w.put(r.gripper_opening_m);
  w.put_pose(r.X_WG);
  const std::string fault = r.twin_fault.substr(0, HarnessRecord::kMaxFaultBytes);
  w.put(static_cast<std::uint16_t>(fault.size()));
  w.bytes.insert(w.bytes.end(), fault.begin(), fault.end());
  for (const HarnessObject& o : r.objects) {
    const std::string name = o.name.substr(0, kMaxNameBytes);
    w.put(static_cast<std::uint8_t>(name.size()));
    w.bytes.insert(w.bytes.end(), name.begin(), name.end());
    w.put_pose(o.X_WO);
    w.put(static_cast<std::uint8_t>(o.grasp));
  }
  return std::move(w.bytes);
}

std::optional<HarnessRecord> decode_harness_record(const std::uint8_t* bytes, std::size_t length,
                                                   std::string* why) {
  if (length < kFixedBytes) {
    fail(why, "record of " + std::to_string(length) + " bytes: expected at least " +
                  std::to_string(kFixedBytes));
    return std::nullopt;
  }
  Reader in(bytes, length);
  HarnessRecord r;
  std::uint32_t magic = 0;
  std::uint16_t version = 0, count = 0, fault_bytes = 0;
  std::uint8_t flags = 0;
  in.get(magic);
  in.get(version);
  in.get(count);
  if (magic != HarnessRecord::kMagic || version != HarnessRecord::kVersion) {
    char text[120];
    std::snprintf(text, sizeof text,
                  "magic 0x%08x version %u: expected 0x%08x version %u (braccio-mega-sim of "
                  "another build?)",
                  magic, version, HarnessRecord::kMagic, HarnessRecord::kVersion);
    fail(why, text);
    return std::nullopt;
  }
  if (count > HarnessRecord::kMaxObjects) {
    fail(why,
         std::to_string(count) + " objects: at most " + std::to_string(HarnessRecord::kMaxObjects));
    return std::nullopt;
  }
  in.get(r.avr_cycle);
  in.get(r.frame);
  in.get(flags);
  in.get(r.servo_power);
  for (double& d : r.pulsed_deg) in.get(d);
  for (int i = 0; i < model::kJointCount; ++i) in.get(r.measured[i]);
  in.get(r.gripper_opening_m);
  const bool numbers_ok = std::isfinite(r.servo_power) && r.servo_power >= 0.0 &&
                          r.servo_power <= 1.0 && r.measured.allFinite() &&
                          std::isfinite(r.gripper_opening_m);
  if (!numbers_ok || !in.get_pose(r.X_WG)) {
    fail(why, "a number is not finite or out of its range (power 0..1, a unit quaternion)");
    return std::nullopt;
  }
  r.pulsed = (flags & kFlagPulsed) != 0;
  r.twin_ok = (flags & kFlagTwinOk) != 0;
  in.get(fault_bytes);
  if (fault_bytes > HarnessRecord::kMaxFaultBytes || !in.get_text(fault_bytes, r.twin_fault)) {
    fail(why, "the fault text's length " + std::to_string(fault_bytes) + " is past the record");
    return std::nullopt;
  }
  if (in.left() < count * kObjectFixedBytes) {
    fail(why, std::to_string(count) + " objects need at least " +
                  std::to_string(count * kObjectFixedBytes) + " bytes, the record has " +
                  std::to_string(in.left()) + " left");
    return std::nullopt;
  }
  for (std::uint16_t i = 0; i < count; ++i) {
    HarnessObject o;
    std::uint8_t name_bytes = 0, grasp = 0;
    if (!in.get(name_bytes) || name_bytes > kMaxNameBytes || !in.get_text(name_bytes, o.name) ||
        !in.get_pose(o.X_WO) || !in.get(grasp) ||
        grasp > static_cast<std::uint8_t>(GraspState::kDropped)) {
      fail(why, "object " + std::to_string(i) + " of " + std::to_string(count) +
                    " is cut short or malformed");
      return std::nullopt;
    }
    o.grasp = static_cast<GraspState>(grasp);
    r.objects.push_back(std::move(o));
  }
  if (in.left() != 0) {
    fail(why, std::to_string(in.left()) + " bytes past the record's end");
    return std::nullopt;
  }
  return r;
}

namespace {
using harness_layout::fixed_bytes;
constexpr std::size_t kControlHeaderBytes = fixed_bytes(harness_layout::kControlHeaderFields);
constexpr std::size_t kLinkControlBytes =
    kControlHeaderBytes + fixed_bytes(harness_layout::kLinkControlFields);
constexpr std::size_t kStallControlBytes =
    kControlHeaderBytes + fixed_bytes(harness_layout::kStallControlFields);
// Then the object's name.
constexpr std::size_t kSlipControlFixedBytes =
    kControlHeaderBytes + fixed_bytes(harness_layout::kSlipControlFields);
}  // namespace

std::vector<std::uint8_t> encode_harness_control(const HarnessControl& c) {
  Writer w;
  w.put(HarnessControl::kMagic);
  w.put(HarnessControl::kVersion);
  w.put(static_cast<std::uint8_t>(c.kind));
  switch (c.kind) {
    case HarnessControl::Kind::kServoStall:
      if (c.servo_index < 0 || c.servo_index > 255) {
        throw HarnessChannelError("a servo stall's index " + std::to_string(c.servo_index) +
                                  " does not fit its byte");
      }
      w.put(static_cast<std::uint8_t>(c.servo_index));
      break;
    case HarnessControl::Kind::kObjectSlip:
      if (c.object.size() > HarnessControl::kMaxObjectNameBytes) {
        throw HarnessChannelError("an object slip's object name of " +
                                  std::to_string(c.object.size()) + " bytes: at most " +
                                  std::to_string(HarnessControl::kMaxObjectNameBytes));
      }
      w.put(c.friction);
      w.put(static_cast<std::uint8_t>(c.object.size()));
      w.bytes.insert(w.bytes.end(), c.object.begin(), c.object.end());
      break;
    default:  // the link kinds and clear, as version 1 has always written them
      w.put(c.duration_s);
      w.put(c.corrupt_rate);
      w.put(c.drop_rate);
      break;
  }
  return std::move(w.bytes);
}

std::optional<HarnessControl> decode_harness_control(const std::uint8_t* bytes, std::size_t length,
                                                     std::string* why) {
  if (length < kControlHeaderBytes) {
    fail(why, "control record of " + std::to_string(length) + " bytes: expected at least " +
                  std::to_string(kControlHeaderBytes));
    return std::nullopt;
  }
  Reader r(bytes, length);
  std::uint32_t magic = 0;
  std::uint16_t version = 0;
  std::uint8_t kind = 0;
  HarnessControl c;
  r.get(magic);
  r.get(version);
  r.get(kind);
  char buf[200];
  if (magic != HarnessControl::kMagic) {
    std::snprintf(buf, sizeof buf, "control magic 0x%08x: expected 0x%08x (\"BHK1\")", magic,
                  HarnessControl::kMagic);
    fail(why, buf);
    return std::nullopt;
  }
  if (version != HarnessControl::kVersion) {
    fail(why, "control version " + std::to_string(version) + ": this build reads " +
                  std::to_string(HarnessControl::kVersion));
    return std::nullopt;
  }
  if (kind < 1 || kind > 5) {
    fail(why, "control kind " + std::to_string(kind) +
                  ": expected 1 (silence), 2 (noise), 3 (clear), 4 (servo stall), 5 (object slip)");
    return std::nullopt;
  }
  c.kind = static_cast<HarnessControl::Kind>(kind);
  const auto wrong_length = [&](std::size_t expected) {
    fail(why, std::string("control record (") + to_string(c.kind) + ") of " +
                  std::to_string(length) + " bytes: expected " + std::to_string(expected));
    return std::nullopt;
  };

  if (c.kind == HarnessControl::Kind::kServoStall) {
    if (length != kStallControlBytes) return wrong_length(kStallControlBytes);
    std::uint8_t index = 0;
    r.get(index);
    if (index >= HarnessControl::kServoCount) {
      fail(why, "control servo index " + std::to_string(index) + ": expected 0..5 (M1..M6)");
      return std::nullopt;
    }
    c.servo_index = index;
    return c;
  }

  if (c.kind == HarnessControl::Kind::kObjectSlip) {
    if (length < kSlipControlFixedBytes) return wrong_length(kSlipControlFixedBytes);
    std::uint8_t name_bytes = 0;
    r.get(c.friction);
    r.get(name_bytes);
    if (length != kSlipControlFixedBytes + name_bytes)
      return wrong_length(kSlipControlFixedBytes + name_bytes);
    r.get_text(name_bytes, c.object);
    if (!slip_friction_ok(c.friction)) {
      std::snprintf(buf, sizeof buf, "control friction %g: expected 0..1", c.friction);
      fail(why, buf);
      return std::nullopt;
    }
    if (name_bytes == 0 || name_bytes > HarnessControl::kMaxObjectNameBytes) {
      fail(why, "control object name of " + std::to_string(name_bytes) +
                    " bytes: expected 1..63 (a scene object's name)");
      return std::nullopt;
    }
    return c;
  }

  if (length != kLinkControlBytes) return wrong_length(kLinkControlBytes);
  r.get(c.duration_s);
  r.get(c.corrupt_rate);
  r.get(c.drop_rate);
  const bool silence = c.kind == HarnessControl::Kind::kLinkSilence;
  if (!std::isfinite(c.duration_s) || c.duration_s < 0.0 ||
      c.duration_s > HarnessControl::kMaxDurationS || (silence && c.duration_s == 0.0)) {
    std::snprintf(buf, sizeof buf, "control duration %g s: expected %s..60 s", c.duration_s,
                  silence ? "above 0" : "0");
    fail(why, buf);
    return std::nullopt;
  }
  for (double rate : {c.corrupt_rate, c.drop_rate}) {
    if (!std::isfinite(rate) || rate < 0.0 || rate > HarnessControl::kMaxRate) {
      std::snprintf(buf, sizeof buf, "control rate %g: expected 0..0.5", rate);
      fail(why, buf);
      return std::nullopt;
    }
  }
  return c;
}

}  // namespace braccio::gateway
