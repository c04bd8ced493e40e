#pragma once
// FakeBackend: the Backend contract without a thread, for the job engine's tests. Nothing
// happens until the test calls step(), which plays one servo frame exactly as the contract
// says (at most one setpoint, one BackendState, delivered to the callback and returned).
// Faults, refusals, measured joints and object reports are the test's to set.

#include <cstdint>
#include <deque>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "braccio/backends/backend.hpp"

namespace braccio::gateway::test_support {

class FakeBackend final : public Backend {
 public:
  static constexpr double kServoFrameS = 0.02;

  explicit FakeBackend(BackendCapabilities caps = {}, const model::ServoDegrees& start = {},
                       BackendKind kind = BackendKind::kTwin)
      : caps_(caps), kind_(kind), last_commanded_(start) {
    latest_ = make_state();
  }

  // --- The contract.
  BackendKind kind() const override { return kind_; }
  std::string description() const override { return "fake"; }
  BackendCapabilities capabilities() const override { return caps_; }
  std::vector<std::string> object_names() const override {
    std::vector<std::string> names;
    for (const ObjectReport& o : objects_) names.push_back(o.name);
    return names;
  }
  double servo_frame_s() const override { return kServoFrameS; }
  void start(StateCallback on_state) override { on_state_ = std::move(on_state); }
  void stop() override { on_state_ = nullptr; }
  void push(const std::vector<Setpoint>& setpoints) override {
    queue_.insert(queue_.end(), setpoints.begin(), setpoints.end());
    pushed_.insert(pushed_.end(), setpoints.begin(), setpoints.end());
  }
  void hold() override {
    queue_.clear();
    ++holds_;
  }
  std::size_t queued() const override { return queue_.size(); }
  model::ServoDegrees last_commanded() const override { return last_commanded_; }
  BackendState latest() const override { return latest_; }

  // --- The test's controls. Capabilities are read by the engine when it is built.
  void set_capabilities(BackendCapabilities caps) { caps_ = caps; }
  void set_kind(BackendKind kind) { kind_ = kind; }
  /// The objects reported from the next step on (grasp kUnknown unless grasp_state is on).
  void set_objects(std::vector<ObjectReport> objects) { objects_ = std::move(objects); }
  /// The grasp of one object from the next step on.
  void set_grasp(const std::string& name, ObjectGrasp grasp) {
    for (ObjectReport& o : objects_) {
      if (o.name == name) o.grasp = grasp;
    }
  }
  /// From the next step on: healthy = false with `fault`, and the arm holds (nothing plays).
  void report_fault(std::string fault) { fault_ = std::move(fault); }
  void clear_fault() { fault_.reset(); }
  /// The next step refuses the setpoint it was due to play (named in `refusal`).
  void refuse_next(std::string refusal) { refusal_ = std::move(refusal); }
  /// measured = commanded + offset (only with the measured_joints capability).
  void set_measured_offset(const model::ServoDegrees& offset) { measured_offset_ = offset; }

  /// One servo frame: plays at most one setpoint, reports the state to the callback and
  /// returns it.
  BackendState step() {
    std::string refusal;
    if (!fault_ && !queue_.empty()) {
      const Setpoint sp = queue_.front();
      queue_.pop_front();
      if (refusal_) {
        refusal = "setpoint " + std::to_string(sp.seq) + ": " + *refusal_;
        refusal_.reset();
      } else {
        last_commanded_ = sp.servo_deg;
        executed_seq_ = sp.seq;
        played_.push_back(sp);
      }
    }
    ++frame_;
    BackendState s = make_state();
    s.refusal = refusal;
    latest_ = s;
    if (on_state_) on_state_(s);
    return s;
  }

  // --- What the test can check.
  const std::vector<Setpoint>& pushed() const { return pushed_; }  // every push, in order
  const std::vector<Setpoint>& played() const { return played_; }  // every setpoint played
  int holds() const { return holds_; }
  std::int64_t frame() const { return frame_; }

 private:
  BackendState make_state() const {
    BackendState s;
    s.servo_frame = frame_;
    s.time_s = static_cast<double>(frame_) * kServoFrameS;
    s.commanded = last_commanded_;
    if (caps_.measured_joints) {
      model::ServoDegrees m = last_commanded_;
      for (std::size_t i = 0; i < m.size(); ++i) m[i] += measured_offset_[i];
      s.measured = m;
    }
    s.executed_seq = executed_seq_;
    s.queued = queue_.size();
    s.objects = objects_;
    if (!caps_.grasp_state) {
      for (ObjectReport& o : s.objects) o.grasp = ObjectGrasp::kUnknown;
    }
    if (fault_) {
      s.healthy = false;
      s.fault = *fault_;
    }
    return s;
  }

  BackendCapabilities caps_;
  BackendKind kind_;
  StateCallback on_state_;
  std::deque<Setpoint> queue_;
  std::vector<Setpoint> pushed_;
  std::vector<Setpoint> played_;
  model::ServoDegrees last_commanded_{};
  model::ServoDegrees measured_offset_{};
  std::vector<ObjectReport> objects_;
  std::optional<std::string> fault_;
  std::optional<std::string> refusal_;
  std::uint64_t executed_seq_ = 0;
  std::int64_t frame_ = 0;
  int holds_ = 0;
  BackendState latest_;
};

}  // namespace braccio::gateway::test_support
